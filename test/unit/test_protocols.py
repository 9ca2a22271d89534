"""core.benchmark.protocols and trajectory: the protocols, the dfki-style loop, the CSV."""

import dataclasses

from dpend_ros.core import entries
from dpend_ros.core.benchmark import protocols, trajectory
from dpend_ros.core.control import swingup
from dpend_ros.core.model import physics
from dpend_ros.core.simulation import hardware
import numpy as np
import pytest


def controller(proto):
    return swingup.Controller(proto.params, proto.robot, proto.dt, proto.limits,
                              entries.SWINGUP_GAINS[(proto.version, proto.robot)])


def test_the_protocols_are_the_leaderboards():
    v2 = protocols.protocol('v2', 'pendubot')
    assert (v2.design, v2.dt, v2.t_final, v2.steps, v2.limits) == (
        'design_C.1/model_1.0', 0.002, 10.0, 5000, (6.0, 0.0))
    params = v2.params
    assert (params.Ir, params.b1, params.b2, params.cf1, params.cf2) == (0.0,) * 5
    assert params.m1 == 0.5234602302310271 and params.friction_shape == 'atan'
    assert protocols.protocol('v1', 'acrobot').design == 'design_C.0/model_3.0'
    assert protocols.protocol('v1', 'acrobot').limits == (0.0, 6.0)
    with pytest.raises(ValueError, match="no simulation leaderboard v4 for 'pendubot'"):
        protocols.protocol('v4', 'pendubot')
    # v3 (ICRA 2025): design C.1 model 1.1, 60 s, 15 knocks; its plant is v2's.
    v3 = protocols.protocol('v3', 'pendubot')
    assert v3.design == 'design_C.1/model_1.1' and v3.t_final == 60.0 and v3.steps == 30000
    assert v3.disturbances.count == 15 and v3.disturbances.length == 0.2
    assert v3.params == protocols.protocol('v2', 'pendubot').params
    assert entries.tuned_on('v3') == 'v2'
    assert entries.swingup_gains(v3) == entries.SWINGUP_GAINS[('v2', 'pendubot')]


def test_the_trajectory_follows_the_physics_and_the_dfki_row_convention():
    proto = protocols.protocol('v2', 'acrobot')
    traj = protocols.run_trial(controller(proto), proto)
    assert len(traj.t) == 5000 and traj.t[0] == 0.0 and traj.t[-1] == pytest.approx(9.998)
    assert np.all(traj.u[:, 0] == 0.0), 'the acrobot shoulder is passive'
    assert np.max(np.abs(traj.u[:, 1])) <= 6.0
    # Row i's state, held torque i, and one step of the protocol's RK4 give row i + 1.
    params = proto.params
    step = physics.make_forced_step(proto.integrator, params, proto.dt)
    for i in (0, 1234, 4998):
        state = physics.state_from_omega(*hardware.to_absolute(*traj.x[i]), params)
        after, _ = step(state, *traj.u[i])
        omega = physics.momentum_to_omega(after, params)
        np.testing.assert_allclose(hardware.to_joint(after[0], after[1], *omega),
                                   traj.x[i + 1], rtol=0, atol=1e-12)
    # With an ideal sensor the measurement is the state; the controller's torque is applied.
    np.testing.assert_array_equal(traj.x_meas, traj.x)
    np.testing.assert_array_equal(traj.u_con, traj.u)


def test_a_protocol_names_its_integrator():
    assert {p.integrator for p in protocols.PROTOCOLS.values()} == {'rk4_joint'}
    with pytest.raises(ValueError, match='integrator must be one of gl4, rk4, rk4_joint'):
        dataclasses.replace(protocols.protocol('v2', 'acrobot'), integrator='euler')


def test_a_noisy_delayed_run_is_reproducible_bit_for_bit():
    # 3 s of the protocol's 10: the pulse at 2 s, and every model's draw, fall in it.
    proto = dataclasses.replace(protocols.protocol('v2', 'pendubot'), t_final=3.0)

    def run(seed):
        sensor = hardware.Sensor((0.0, 0.0, 0.2, 0.2), delay=0.01, period=proto.dt, seed=seed)
        actuator = hardware.Actuator(proto.limits, response=0.7, noise=(0.1, 0.0),
                                     pulses=[(2.0, 0.05, 1.0, 0)], seed=seed + 1)
        return protocols.run_trial(controller(proto), proto, sensor, actuator)
    a, b, c = run(3), run(3), run(4)
    assert np.array_equal(a.rows(), b.rows())
    assert not np.array_equal(a.rows(), c.rows())
    # The measurement lags the truth by 5 control periods (0.01 s at 0.002 s).
    assert np.all(a.x_meas[10:, :2] != a.x[10:, :2])


def test_a_trajectory_csv_lacking_columns_is_named(tmp_path):
    path = tmp_path / 'short.csv'
    path.write_text('time,pos1,pos2\n0,0,0\n')
    with pytest.raises(ValueError, match='lacks the column.*vel1'):
        trajectory.Trajectory.load(path)
