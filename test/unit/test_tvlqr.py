"""core.control.tvlqr: the planned swing-up, its shipped plans, and its tracking controller."""

import math

from batteries import assert_rows_are_the_loops, battery_cases, protocol, tvlqr_maker
from dpend_ros.core import entries
from dpend_ros.core.benchmark import protocols, scores
from dpend_ros.core.control import tvlqr
from dpend_ros.core.model import physics
import numpy as np
import pytest

SPECS = sorted(entries.TVLQR_SPECS)


def controller(version, robot):
    proto = protocols.protocol(version, robot)
    return tvlqr.TvlqrController(proto.params, robot,
                                 tvlqr.load_plan(tvlqr.plan_path(version, robot)),
                                 proto.limits,
                                 entries.TVLQR_SPECS[(version, robot)].gains(version, robot))


def score(version, robot, ctrl):
    proto = protocols.protocol(version, robot)
    traj = protocols.run_trial(ctrl, proto)
    values = scores.criteria(traj, proto.params, proto.t_final)
    return scores.score(values, scores.success(traj, values), version)


@pytest.mark.parametrize('version, robot', SPECS)
def test_a_shipped_plan_goes_from_hanging_to_the_top_through_the_plants_own_steps(
        version, robot):
    proto = protocols.protocol(version, robot)
    plan = tvlqr.load_plan(tvlqr.plan_path(version, robot))
    assert plan.dt == proto.dt and np.all(plan.x[0] == 0.0)
    assert abs(math.remainder(plan.x[-1, 0] - math.pi, 2 * math.pi)) < 1e-12
    assert abs(math.remainder(plan.x[-1, 1] - math.pi, 2 * math.pi)) < 1e-12
    assert np.all(np.abs(plan.u) <= max(proto.limits))
    # Each segment, stepped by the plant's RK4 at dt with the torque linear, ends at the
    # next knot: the plan is a motion of this plant, not a curve.
    step = physics.make_forced_step('rk4', proto.params, proto.dt)
    joint = 0 if robot == 'pendubot' else 1
    for k in range(len(plan.u) - 1):
        state = tuple(plan.x[k])
        for j in range(plan.steps):
            u = plan.u[k] + (plan.u[k + 1] - plan.u[k]) * (j / plan.steps)
            state = step(state, *((u, 0.0) if joint == 0 else (0.0, u)))[0]
        assert np.max(np.abs(np.array(state) - plan.x[k + 1])) < 1e-5, k


@pytest.mark.parametrize('robot, published', [('pendubot', 0.526), ('acrobot', 0.504)])
def test_the_tvlqr_swing_up_scores_above_the_published_tvlqr_on_simulation_v2(
        robot, published):
    assert score('v2', robot, controller('v2', robot)) > published


def test_a_plan_file_round_trips_exactly_and_a_bad_one_is_named(tmp_path):
    plan = tvlqr.load_plan(tvlqr.plan_path('v2', 'acrobot'))
    path = tmp_path / 'plan.csv'
    tvlqr.save_plan(plan, str(path))
    again = tvlqr.load_plan(str(path))
    assert again.dt == plan.dt and again.steps == plan.steps
    assert np.array_equal(again.x, plan.x) and np.array_equal(again.u, plan.u)
    bad = tmp_path / 'bad.csv'
    bad.write_text('# dt=0.002,steps=20\n# time,phi1\n0,0\n')
    with pytest.raises(ValueError, match='bad.csv is no TVLQR plan'):
        tvlqr.load_plan(str(bad))
    with pytest.raises(ValueError, match='is no TVLQR plan'):
        tvlqr.load_plan(str(tmp_path / 'missing.csv'))


def test_a_fresh_controller_starts_the_plan_again():
    first = controller('v2', 'acrobot')
    torques = [first.torques(0.0, 0.0, 0.0, 0.0) for _ in range(5)]
    twin = first.fresh()
    assert [twin.torques(0.0, 0.0, 0.0, 0.0) for _ in range(5)] == torques
    first.reset()
    assert first.torques(0.0, 0.0, 0.0, 0.0) == torques[0]


@pytest.mark.full
@pytest.mark.parametrize('robot', ['pendubot', 'acrobot'])
def test_the_tvlqr_batched_gives_each_run_the_per_step_loops_result_bit_for_bit(robot):
    # Through the 2 s plan and past it, on short runs (the full-size battery:
    # test/package/test_battery_full.py).
    # The model's losses and a mass, of its ten parameters (all ten at full size).
    proto = protocol('v2', robot, t_final=2.5)
    assert_rows_are_the_loops(tvlqr_maker('v2', robot), proto, battery_cases(
        proto, 1, 2, seed=3, model=('b1', 'cf2', 'm2', 'Ir')))
