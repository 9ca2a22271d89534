"""core.control.mppi: the global controller's rules, its plan ahead and its swing-ups."""

import dataclasses
import math

from dpend_ros.core import entries
from dpend_ros.core.benchmark import protocols, scores
from dpend_ros.core.control import mppi, mppi_numba, swingup
from dpend_ros.core.model import physics
from needs import need
import numpy as np
import pytest

PROTO = protocols.protocol('v2', 'pendubot')
#: A smaller plan than the shipped one, for the unit suite's minute.
SMALL = mppi.Gains(samples=32, horizon=30)


def controller(robot='pendubot', gains=SMALL):
    proto = protocols.protocol('v2', robot)
    return mppi.Controller(proto.params, robot, proto.dt, proto.limits, gains)


def run(c, start, steps, think_between=False, robot='pendubot'):
    """Step the nominal plant (the protocol's RK4) with ``c``; return states and torques."""
    proto = protocols.protocol('v2', robot)
    step = physics.make_forced_step(proto.integrator, proto.params, proto.dt)
    state = physics.state_from_omega(*start, proto.params)
    states, torques = [], []
    for _ in range(steps):
        omega = physics.momentum_to_omega(state, proto.params)
        tau = c.torques(state[0], state[1], *omega)
        if think_between:
            c.think()
        states.append((state[0], state[1]) + tuple(omega))
        torques.append(tau)
        state, _work = step(state, *tau)
    return np.array(states), np.array(torques)


@pytest.mark.parametrize('name, value, says', [
    ('samples', 1, 'samples must be a whole number within [2, 100000]'),
    ('horizon', 2.5, 'horizon must be a whole number'),
    ('sigma', 0.0, 'sigma must be a finite number > 0'),
    ('w_speed', -1.0, 'w_speed must be a finite number >= 0'),
    ('release_cost', 10.0, 'release_cost must be >= catch_cost'),
    ('lqr_q', (1.0, 2.0), 'lqr_q'),
    ('seed', -1, 'seed must be a whole number'),
])
def test_a_bad_gain_is_refused_by_name(name, value, says):
    with pytest.raises(ValueError, match=says.replace('[', r'\[').replace('(', r'\(')):
        mppi.Gains(**{name: value})


def test_a_mode_with_two_motors_is_refused():
    with pytest.raises(ValueError, match='mode must be one of pendubot, acrobot'):
        mppi.Controller(PROTO.params, 'full', PROTO.dt, (6.0, 6.0))


def test_only_the_actuated_joint_is_driven_within_its_limit():
    for robot, joint in (('pendubot', 0), ('acrobot', 1)):
        _states, torques = run(controller(robot), (0.3, 0.2, 0.0, 0.0), 60, robot=robot)
        assert np.all(torques[:, 1 - joint] == 0.0)
        assert np.all(np.abs(torques[:, joint]) <= 6.0)
        assert np.any(torques[:, joint] != 0.0)


def test_a_knots_torque_is_decided_before_it_starts_and_held():
    c = controller()
    _states, torques = run(c, (0.3, 0.2, 0.0, 0.0), 100)
    knot = SMALL.knot_periods
    for k in range(0, 100, knot):
        assert np.all(torques[k:k + knot, 0] == torques[k, 0])
    # The first knot's torque is the one of no plan (0); the plan made at its start
    # drives the second.
    assert np.all(torques[:knot, 0] == 0.0) and torques[knot, 0] != 0.0
    assert c.plans == 10


def test_thinking_between_periods_changes_nothing():
    """The node's order (answer, then plan) gives the in-process controller's torques."""
    lazy, eager = controller(), controller()
    start = (2.0, 1.0, 3.0, -2.0)
    a = run(lazy, start, 400)
    b = run(eager, start, 400, think_between=True)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])


def test_told_of_missed_periods_it_keeps_its_knots_to_time():
    """Answering every other sample, told so, it drives the plant as answering each."""
    proto = PROTO
    step = physics.make_forced_step(proto.integrator, proto.params, proto.dt)
    runs = []
    for every in (1, 2):
        c = controller()
        state = physics.state_from_omega(2.0, 1.0, 3.0, -2.0, proto.params)
        torques = []
        # While it plans (the LQR's feedback changes every period, and would not be held).
        while not c.balancing and len(torques) < 2000:
            if len(torques) % every == 0:
                omega = physics.momentum_to_omega(state, proto.params)
                tau = c.torques(state[0], state[1], *omega,
                                periods=1 if not torques else every)
            torques.append(tau)  # a sim holds the last command
            state, _work = step(state, *tau)
        runs.append(np.array(torques))
    shared = min(map(len, runs)) - 2
    assert shared > 200
    assert np.array_equal(runs[0][:shared], runs[1][:shared])
    with pytest.raises(ValueError, match='periods must be a whole number >= 1'):
        controller().torques(0.0, 0.0, 0.0, 0.0, periods=0)


def test_a_reset_starts_the_same_controller_again():
    c = controller()
    first = run(c, (1.0, 0.5, 0.0, 0.0), 200)[1]
    c.reset()
    again = run(c, (1.0, 0.5, 0.0, 0.0), 200)[1]
    assert np.array_equal(first, again)
    other = run(controller(gains=dataclasses.replace(SMALL, seed=1)), (1.0, 0.5, 0.0, 0.0),
                200)[1]
    assert not np.array_equal(first, other), 'the seed draws the samples'


def test_the_plan_is_the_weighted_mean_of_its_samples():
    """One plan against the rule written out: exp(-(S - S_min) / T) over the rollouts."""
    c = controller()
    x = (1.0, 0.5, 0.2, -0.1)
    g = c.gains
    rng = np.random.default_rng(g.seed)
    noise = rng.standard_normal((g.samples, g.horizon)) * g.sigma
    noise[0] = 0.0
    sequences = np.clip(noise, -6.0, 6.0)
    # Each rollout again, a sample at a time, with the scalar joint field.
    f = physics.make_joint_vector_field(PROTO.params, False)
    h = c.knot
    costs = []
    for u in sequences:
        y = x
        total = 0.0
        for j in range(g.horizon):
            y = mppi._rk4(f, y, (u[j], 0.0), h)
            q1, q2, dq1, dq2 = y
            total += (g.w_up1 * (1 + math.cos(q1)) + g.w_up2 * (1 + math.cos(q1 + q2))
                      + g.w_speed * (dq1 ** 2 + dq2 ** 2) + g.w_torque * u[j] ** 2)
        state = (y[0], y[0] + y[1]) + physics.omega_to_momentum(
            y[0], y[0] + y[1], y[2], y[2] + y[3], PROTO.params)
        final = swingup.quadratic(swingup.upright_error(state).tolist(), c.cost_rows)
        costs.append(total + g.w_final * min(final / g.catch_cost, mppi.FINAL_CAP))
    costs = np.array(costs)
    weights = np.exp(-(costs - costs.min()) / g.temperature)
    want = (weights / weights.sum()) @ sequences
    got = c.plan(x)
    assert got == pytest.approx(float(np.clip(want[0], -6, 6)), abs=1e-9)
    # The rest of the sequence is the next plan's centre.
    np.testing.assert_allclose(c._mean[:-1], want[1:], atol=1e-9)


@pytest.mark.parametrize('plant', ['v2', 'viscous and tanh', 'coulomb and atan'])
def test_the_compiled_rollouts_cost_what_numpy_costs_bit_for_bit(plant):
    """The compiled loop, a sample at a time, against numpy's columns, blow-ups too."""
    need(mppi_numba.available(), 'numba is not installed (pip install numba), or '
         'DPEND_ROS_NUMBA=0')
    params = {'v2': PROTO.params,
              'viscous and tanh': dataclasses.replace(PROTO.params, b1=0.01, b2=0.02,
                                                      cf1=0.1, cf2=0.05),
              'coulomb and atan': dataclasses.replace(PROTO.params, cf1=0.2, cf2=0.1,
                                                      friction_shape='atan')}[plant]
    rng = np.random.default_rng(3)
    for robot in mppi.MODES:
        gains = dataclasses.replace(SMALL, substeps=2)
        pair = [mppi.Controller(params, robot, PROTO.dt, PROTO.limits, gains, backend=b)
                for b in mppi.BACKENDS]
        for _ in range(5):
            x = tuple(rng.uniform(-4.0, 4.0, 4) * (1.0, 1.0, 3.0, 3.0))
            sequences = np.clip(rng.standard_normal((gains.samples, gains.horizon)) * 3.0,
                                -6.0, 6.0)
            got, want = (c._rollouts(x, sequences) for c in pair)
            assert got.tobytes() == want.tobytes(), (plant, robot, x)
        with np.errstate(all='ignore'):  # numpy's error model: inf and NaN, no exception
            got, want = (c._rollouts((1e200, 1.0, 1e300, -1e300), sequences) for c in pair)
        assert not np.isfinite(want).any() and np.array_equal(got, want, equal_nan=True)
    with pytest.raises(ValueError, match='backend must be one of numba, numpy'):
        mppi.Controller(PROTO.params, 'pendubot', PROTO.dt, PROTO.limits, backend='cuda')


def test_without_numba_the_controller_runs_numpy(monkeypatch):
    monkeypatch.setenv('DPEND_ROS_NUMBA', '0')
    assert controller().backend == 'numpy'
    with pytest.raises(ValueError, match='the numba backend needs numba'):
        mppi.Controller(PROTO.params, 'pendubot', PROTO.dt, PROTO.limits, backend='numba')


def test_balances_where_the_lqr_catches_and_plans_again_after_a_push():
    c = controller()
    states, _ = run(c, (math.pi - 0.05, math.pi + 0.05, 0.0, 0.0), 1500)
    assert c.balancing and c.plans == 0
    up = states[-1]
    assert abs(up[0] - math.pi) < 0.01 and abs(up[1] - math.pi) < 0.01
    # A knock far from the top: the LQR lets go, the planner takes over.
    c.torques(0.5, 0.5, 0.0, 0.0)
    assert not c.balancing


@pytest.mark.full
@pytest.mark.parametrize('robot', ['pendubot', 'acrobot'])
def test_swings_up_from_hanging_and_from_a_knock(robot):
    c = controller(robot)
    for start in ((0.0, 0.0, 0.0, 0.0), (2.5, -1.0, 6.0, -9.0)):
        c.reset()
        states, _ = run(c, start, 3000, robot=robot)  # 6 s
        assert c.balancing, (robot, start)
        last = states[-500:]
        assert np.all(np.abs(np.cos(last[:, 0]) + 1.0) < 1e-3)


@pytest.mark.full
def test_the_shipped_controller_scores_on_simulation_v2_and_v3():
    for robot in ('pendubot', 'acrobot'):
        proto = protocols.protocol('v2', robot)
        traj = protocols.run_trial(entries.make_controller('mppi', proto), proto)
        values = scores.criteria(traj, proto.params, proto.t_final)
        assert scores.success(traj, values), robot
        # v3's knocks as often as in its 60 s (one in 3.75 s on average), in 15 s.
        v3 = dataclasses.replace(protocols.protocol('v3', robot).shortened(15.0),
                                 disturbances=protocols.Disturbances(count=3))
        traj = protocols.run_trial(entries.make_controller('mppi', v3), v3, seed=7)
        assert len(traj.intervals) == 3
        assert scores.v3_result(traj, v3.params, v3.t_final)['score'] > 0.4, robot
