"""
core.model.physics's rk4_joint, the RealAIGym protocol's RK4, against a transcription.

The reference is test/unit/dfki_reference.py's plant (written from the dfki plant's
equations, on their joint state; test/realaigym_battery.py's plant_of gives it our
parameters' values) stepped by their simulator's RK4 as test/realaigym_battery.py
transcribes it: x + dt (k1 + 2 (k2 + k3) + k4) / 6.
"""

import functools
import math

from dpend_ros.core import entries
from dpend_ros.core.benchmark import protocols
from dpend_ros.core.model import physics, plant
from dpend_ros.core.simulation import hardware
import numpy as np
import pytest
from realaigym_battery import plant_of, rk4_step

#: The identified design with its motor inertia, damping and friction: every term.
LOSSY = plant.load_params('design_C.1/model_1.0')


def joint(state, params):
    return np.array(hardware.to_joint(state[0], state[1],
                                      *physics.momentum_to_omega(state, params)))


def canonical(x, params):
    return physics.state_from_omega(*hardware.to_absolute(*x), params)


@functools.lru_cache
def swing_up(robot):
    """Return the shipped controller's v2 run, once for the tests that take its states."""
    proto = protocols.protocol('v2', robot)
    return protocols.run_trial(entries.shipped_controller(proto), proto)


@pytest.mark.parametrize('robot, params', [('pendubot', None), ('acrobot', None),
                                           ('pendubot', LOSSY)], ids=['pendubot', 'acrobot',
                                                                      'lossy'])
def test_one_step_from_each_state_of_a_swing_up_is_the_protocols(robot, params):
    proto = protocols.protocol('v2', robot)
    params = params or proto.params
    traj = swing_up(robot)
    dfki = plant_of(params)
    dt = proto.dt
    ours = physics.make_forced_step('rk4_joint', params, dt)
    rk4 = physics.make_forced_step('rk4', params, dt)
    worst = worst_rk4 = 0.0
    for x, tau in zip(traj.x[::8], traj.u[::8]):
        want = rk4_step(dfki, x, tau, dt)
        # A fresh closure each time: the step starts from the canonical state given.
        worst = max(worst, np.max(np.abs(joint(ours(canonical(x, params), *tau)[0], params)
                                         - want)))
        worst_rk4 = max(worst_rk4, np.max(np.abs(
            joint(rk4(canonical(x, params), *tau)[0], params) - want)))
    assert worst < 1e-13
    # The canonical RK4 is the same plant by other local errors: far from it.
    assert worst_rk4 > 1e-9


def test_a_stepped_state_carries_its_joint_state_and_a_set_one_starts_afresh():
    params, dt = LOSSY, 0.002
    free, forced = physics.make_steps('rk4_joint', params, dt)
    core = physics.JointRK4(params, dt)
    start = physics.state_from_omega(0.3, 2.0, 1.0, -2.0, params)
    x = core.to_joint(start)
    state = start
    for k in range(300):
        # Free and forced in turn share the joint state, as a simulation steps them.
        if k % 3:
            state, work = forced(state, 0.5, -0.2)
            x, done = core.advance(x, 0.5, -0.2)
            assert work == done
        else:
            state = free(state)
            x, _done = core.advance(x, 0.0, 0.0, forced=False)
        assert state == core.to_canonical(x)
    # A state equal to the last one made continues from its joint state, whatever object
    # holds it; another state is turned into a joint state of its own.
    assert forced(list(state), 0.0, 0.0)[0] == core.to_canonical(core.advance(x)[0])
    other = physics.state_from_omega(1.0, 1.0, 0.0, 0.0, params)
    assert forced(other, 0.0, 0.0)[0] == core.to_canonical(
        core.advance(core.to_joint(other))[0])


def test_the_free_step_leaves_the_losses_out_and_the_work_balances_the_energy():
    params, dt = LOSSY, 0.002
    lossless = plant.load_params('design_C.1/model_1.0', b1=0.0, b2=0.0, cf1=0.0, cf2=0.0)
    start = physics.state_from_omega(2.0, 2.5, 0.0, 0.0, params)
    assert physics.integrate(start, params, dt, 500, 'rk4_joint') == physics.integrate(
        start, lossless, dt, 500, 'rk4_joint')
    # W, from the same stages, balances H - H0 to RK4's error, as rk4's does (the
    # friction cf atan(100 w) is stiff near w = 0: the error is rk4's order, not round-off).
    errors = {}
    for name in ('rk4', 'rk4_joint'):
        state, work = physics.integrate_forced(start, params, dt, 500, (0.3, 0.1),
                                               integrator=name)
        change = physics.hamiltonian(state, params) - physics.hamiltonian(start, params)
        assert work < 0.0, 'the losses take energy out'
        errors[name] = abs(change - work)
    assert errors['rk4_joint'] < 1e-5 and errors['rk4_joint'] < 10.0 * errors['rk4']
    free_h = physics.hamiltonian(physics.integrate(start, lossless, dt, 500, 'rk4_joint'),
                                 lossless)
    assert math.isclose(free_h, physics.hamiltonian(start, lossless), rel_tol=1e-9)
