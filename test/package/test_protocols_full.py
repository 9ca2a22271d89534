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
