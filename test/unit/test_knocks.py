"""core.simulation.knocks and simulation v3's protocol against the transcribed rules."""

import dataclasses
import math

from dpend_ros.core import entries
from dpend_ros.core.benchmark import protocols, scores
from dpend_ros.core.simulation import knocks
import numpy as np
import pytest
from realaigym_reference import read_trajectory
import realaigym_v3
from realaigym_v3 import Damper, theirs_controller


def short(robot, count=2, t_final=4.0, **limits):
    proto = protocols.protocol('v3', robot)
    return dataclasses.replace(proto, t_final=t_final, disturbances=dataclasses.replace(
        proto.disturbances, count=count, **limits))


def test_the_draws_are_numpys_global_generator_seeded_in_their_order():
    proto = protocols.protocol('v3', 'pendubot')
    scheduled, spares = proto.disturbances.draw(7, 60.0)
    theirs = realaigym_v3.GlobalPolicy(None, None, 7)
    assert [k.time for k in scheduled] == list(theirs.times[:-1])
    targets = [(k.q1, k.q2) for k in scheduled] + list(spares)
    assert targets == [tuple(s[:2]) for s in theirs.states]
    assert len(spares) == 10 * 15 + 1 - 15


@pytest.mark.full
@pytest.mark.parametrize('robot', ['pendubot', 'acrobot'])
def test_a_short_v3_run_is_the_transcribed_protocols_run(robot):
    proto = short(robot)
    ours = protocols.run_trial(Damper(robot), proto, seed=3)
    policy = realaigym_v3.GlobalPolicy(theirs_controller(robot),
                                       realaigym_v3.plant_of(proto.params), 3, n=2,
                                       t_max=proto.t_final)
    theirs = realaigym_v3.run(realaigym_v3.plant_of(proto.params), policy, proto.t_final,
                              steps=proto.steps)
    assert len(theirs[0]) == proto.steps + 1
    assert len(ours.intervals) == len(policy.intervals) == 2
    result = scores.v3_result(ours, proto.params, proto.t_final)
    realaigym_v3.assert_same_run(np.vstack([ours.x, ours.x_final]), ours.u_con,
                                 ours.intervals, result, policy, theirs,
                                 (proto.params.l1, proto.params.l2), (1e-9, 1e-7, 1e-9))
    assert result['score'] == pytest.approx(result['uptime'] / proto.t_final)


def test_our_sim_swingup_csv_scores_by_their_rules_as_we_score_it(tmp_path):
    proto = short('pendubot', count=2, t_final=8.0)
    traj = protocols.run_trial(entries.shipped_controller(proto), proto, seed=8)
    path = tmp_path / 'sim_swingup.csv'
    traj.save(path)
    columns = read_trajectory(path)
    x = np.column_stack([columns[c] for c in ('pos_meas1', 'pos_meas2', 'vel_meas1',
                                              'vel_meas2')])
    l1, l2 = proto.params.l1, proto.params.l2
    result = scores.v3_result(traj, proto.params, proto.t_final)
    assert abs(result['uptime'] - realaigym_v3.uptime(columns['time'], x, l1, l2)) < 1e-9
    assert result['swingups'] == realaigym_v3.swingups(columns['time'], x, l1, l2)
    assert result['uptime'] > 0.0 and result['swingups'] >= 1


@pytest.mark.full
def test_a_limit_violation_knocks_at_once_and_moves_the_later_knocks():
    proto = short('pendubot', vel_limit=8.0)
    ours = protocols.run_trial(Damper('pendubot'), proto, seed=5)
    policy = realaigym_v3.GlobalPolicy(theirs_controller('pendubot'),
                                       realaigym_v3.plant_of(proto.params), 5, n=2,
                                       t_max=proto.t_final, vel_limit=8.0)
    _t, x, _u = realaigym_v3.run(realaigym_v3.plant_of(proto.params), policy,
                                 proto.t_final, steps=proto.steps)
    assert len(policy.intervals) > 2, 'the limit made more knocks than the schedule'
    assert np.allclose(ours.intervals, policy.intervals, atol=1e-9)
    assert np.max(np.abs(np.vstack([ours.x, ours.x_final]) - x)) < 1e-9


def test_a_knock_drives_both_joints_within_the_effort_and_ends_after_its_length():
    from dpend_ros.core.model import physics
    params = physics.Params()
    knocker = knocks.Knocker(params, 0.002, [knocks.Knock(1.0, -0.5, 0.01)])
    assert knocker.torques((0.0, 0.0, 0.0, 0.0)) is None  # t = 0: before its time
    pushes = [knocker.torques((0.0, 0.0, 0.0, 0.0)) for _ in range(200)]
    during = [p for p in pushes if p is not None]
    # From t = 0.002 (not yet 0.01) to the first step past 0.2 s of knocking.
    assert pushes[0] is None and pushes[4] is not None
    assert all(abs(v) <= knocks.EFFORT for p in during for v in p)
    assert during[0][0] > 0 and during[0][1] < 0, 'towards the target on each joint'
    assert knocker.intervals and knocker.intervals[0][0] == pytest.approx(0.01)
    assert not knocker.knocking and knocker.pending == 0
    # 0.2 s of 0.002 s steps (the clock's sums decide whether one more).
    assert len(during) in (100, 101)
    # One knocked at once (-inf) comes before the later scheduled ones.
    knocker.add(knocks.Knock(0.0, 0.0, 100.0))
    knocker.add(knocks.Knock(0.5, 0.5, -math.inf))
    assert knocker.torques((0.0, 0.0, 0.0, 0.0)) is not None and knocker.pending == 1


def test_gravity_torque_holds_the_plant_still():
    from dpend_ros.core.model import physics
    params = physics.Params(m1=0.5, m2=0.7, l1=0.2, l2=0.3, r1=0.15, r2=0.25)
    state = physics.state_from_omega(1.1, 0.4, 0.0, 0.0, params)
    hold = knocks.gravity_torque(params, 1.1, 0.4 - 1.1)
    # tau on the joints: tau1 at the shoulder, tau2 at the elbow (absolute frame: the
    # forced step takes joint torques).
    step = physics.make_forced_step('rk4', params, 1e-4)
    after, _work = step(state, *hold)
    assert np.allclose(after[:2], state[:2], atol=1e-12)
