"""
core.benchmark.protocols at full size: a whole run against the transcribed protocol.

Their loop, plant and RK4 (test/realaigym_battery.py, test/unit/dfki_reference.py) with
our TVLQR as the controller, 10 s of a swing-up and its balance, beside run_trial on the
protocol's integration (rk4_joint).
"""

from dpend_ros.core import entries
from dpend_ros.core.benchmark import protocols
import numpy as np
import pytest
import realaigym_battery


@pytest.mark.parametrize('robot', ['pendubot', 'acrobot'])
def test_the_tvlqr_run_is_the_transcribed_protocols_run(robot):
    proto = protocols.protocol('v2', robot)
    theirs = realaigym_battery.run(realaigym_battery.plant_of(proto.params),
                                   realaigym_battery.joint_controller(
                                       entries.shipped_controller(proto)),
                                   proto.limits, proto.t_final, proto.dt)
    ours = protocols.run_trial(entries.shipped_controller(proto), proto)
    states = np.vstack([ours.x, ours.x_final])
    # (rk4's run is 1e-7 away at once: test_physics_joint compares their steps.)
    assert np.max(np.abs(states - theirs)) < 1e-9


@pytest.mark.parametrize('robot', ['pendubot', 'acrobot'])
def test_a_whole_v3_run_is_the_transcribed_protocols_run(robot):
    import realaigym_v3
    from dpend_ros.core.benchmark import scores
    proto = protocols.protocol('v3', robot)
    ours = protocols.run_trial(realaigym_v3.Damper(robot), proto, seed=11)
    policy = realaigym_v3.GlobalPolicy(realaigym_v3.theirs_controller(robot),
                                       realaigym_v3.plant_of(proto.params), 11)
    theirs = realaigym_v3.run(realaigym_v3.plant_of(proto.params), policy)
    assert len(theirs[0]) == proto.steps + 1, "their loop's 60 s are 30,000 steps"
    assert len(ours.intervals) == 15
    # 60 s of free swings between the knocks grow the round-off to 1e-8 to 2e-7.
    realaigym_v3.assert_same_run(np.vstack([ours.x, ours.x_final]), ours.u_con,
                                 ours.intervals,
                                 scores.v3_result(ours, proto.params, proto.t_final), policy,
                                 theirs, (proto.params.l1, proto.params.l2),
                                 (1e-6, 1e-5, 1e-6))
