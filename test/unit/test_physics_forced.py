"""Torques, damping and friction in core.physics, against Pinocchio's rigid-body dynamics."""

import math

from dpend_ros.core.model import physics
from dpend_ros.core.simulation.config import DEFAULT_VALUES, SimConfig
import numpy as np
from pinocchio_reference import Reference
import pytest

LOSSY = physics.Params(m1=1.0, m2=2.0, l1=1.0, l2=0.7, b1=0.3, b2=0.2, cf1=0.1, cf2=0.05,
                       friction_velocity=0.05)


def reference(params):
    return Reference(*params.conservative[:5], r=(params.com1, params.com2),
                     inertia=(params.inertia1, params.inertia2), ir=params.Ir, gr=params.gr,
                     b=(params.b1, params.b2), cf=(params.cf1, params.cf2),
                     v_f=params.friction_velocity,
                     shape=np.arctan if params.friction_shape == 'atan' else np.tanh)


def test_generalised_forces_are_the_documented_ones():
    p = LOSSY
    w1, w2, tau1, tau2 = 0.7, -1.3, 2.0, -0.5
    f1 = p.cf1 * math.tanh(w1 / p.friction_velocity)
    f2 = p.cf2 * math.tanh((w2 - w1) / p.friction_velocity)
    q1 = tau1 - tau2 - p.b1 * w1 + p.b2 * (w2 - w1) - f1 + f2
    q2 = tau2 - p.b2 * (w2 - w1) - f2
    assert physics.generalised_forces(w1, w2, tau1, tau2, p) == pytest.approx((q1, q2),
                                                                              abs=1e-15)


@pytest.mark.parametrize('params', [LOSSY, physics.Params(m1=0.4, m2=1.7, l1=0.5, l2=1.3)])
def test_vector_field_matches_pinocchio_at_random_states_and_torques(params):
    ref = reference(params)
    f = physics.make_forced_vector_field(params)
    rng = np.random.default_rng(7)
    for _ in range(200):
        phi = rng.uniform(-math.pi, math.pi, 2)
        omega = rng.uniform(-4.0, 4.0, 2)
        tau = rng.uniform(-5.0, 5.0, 2)
        state = physics.state_from_omega(*phi, *omega, params)
        ours = np.array(f(*state, *tau))
        dphi, dp = ref.canonical_rates(phi, np.array(state[2:]), tau)
        scale = 1.0 + np.max(np.abs(dp))
        assert np.max(np.abs(ours[:2] - dphi)) < 1e-10
        assert np.max(np.abs(ours[2:4] - dp)) < 1e-10 * scale
        # dW/dt = Q . omega, the power of the generalised forces.
        q = physics.generalised_forces(*omega, *tau, params)
        assert ours[4] == pytest.approx(q[0] * omega[0] + q[1] * omega[1], abs=1e-12)


@pytest.mark.parametrize('integrator', ['rk4', 'gl4'])
def test_trajectory_matches_pinocchio_with_torques_and_losses(integrator):
    phi0, omega0, tau = (0.4, -0.3), (0.5, -0.2), (1.5, -0.8)
    dt, t_end, every = 1e-3, 5.0, 50
    state = physics.state_from_omega(*phi0, *omega0, LOSSY)
    step = physics.make_forced_step(integrator, LOSSY, dt)
    ours = []
    for i in range(int(round(t_end / dt)) + 1):
        if i % every == 0:
            ours.append(state[:2])
        state, _ = step(state, *tau)
    times = np.arange(len(ours)) * dt * every
    ref = reference(LOSSY).trajectory(np.array(phi0), np.array(omega0), tau, times)
    assert np.max(np.abs(np.array(ours).T - ref)) < 1e-6


def test_free_inputs_give_the_free_step_bit_for_bit():
    params = physics.Params(m1=1.0, m2=2.0, l1=1.0, l2=0.7)
    state = physics.state_from_omega(2.0, 2.5, 0.1, -0.3, params)
    for name in ('rk4', 'gl4'):
        free = physics.make_step(name, params, 1e-3)
        forced = physics.make_forced_step(name, params, 1e-3)
        a = b = state
        work = 0.0
        for _ in range(500):
            a = free(a)
            b, done = forced(b, 0.0, 0.0)
            work += done
        assert a == b and work == 0.0


def test_damped_free_pendulum_loses_energy_monotonically():
    params = physics.Params(m1=1.0, m2=2.0, l1=1.0, l2=0.7, b1=0.05, b2=0.05, cf1=0.02,
                            cf2=0.02)
    state = physics.state_from_omega(2.0, 2.5, 0.0, 0.0, params)
    step = physics.make_forced_step('rk4', params, 1e-3)
    energy = [physics.hamiltonian(state, params)]
    for _ in range(20000):
        state, _ = step(state, 0.0, 0.0)
        energy.append(physics.hamiltonian(state, params))
    drops = np.diff(energy)
    assert np.all(drops <= 1e-12), f'H rose by {drops.max()} J'
    assert energy[-1] < energy[0] - 1.0


@pytest.mark.full
def test_energy_balance_holds_to_1e8_joule_over_100_s():
    params = LOSSY
    state = physics.state_from_omega(1.0, -0.5, 0.0, 0.0, params)
    h0 = physics.hamiltonian(state, params)
    step = physics.make_forced_step('rk4', params, 1e-3)
    work = 0.0
    worst = 0.0
    for i in range(100000):
        # Torques that change every 10 ms, held over each step.
        t = i * 1e-3
        tau = (2.0 * math.sin(1.3 * round(t, 2)), -1.0 * math.cos(0.7 * round(t, 2)))
        state, done = step(state, *tau)
        work += done
        if i % 100 == 99:
            worst = max(worst, abs(physics.hamiltonian(state, params) - h0 - work))
    assert worst < 1e-8
    assert abs(work) > 1.0, 'the torques and losses did real work'


def test_losses_that_put_energy_in_are_a_plant_but_not_the_sims():
    # The robustness leaderboards vary b and cf through 0; the sim's parameters refuse it.
    params = physics.Params(b1=-0.1, cf2=-0.2)
    state = physics.state_from_omega(0.3, 0.2, 1.0, -1.0, params)
    step = physics.make_forced_step('rk4', params, 1e-3)
    h0, work = physics.hamiltonian(state, params), 0.0
    for _ in range(2000):
        state, done = step(state, 0.0, 0.0)
        work += done
    assert work > 0.0, 'negative damping and friction put energy in'
    assert abs(physics.hamiltonian(state, params) - h0 - work) < 1e-9
    for name in ('b1', 'cf2'):
        values = dict(DEFAULT_VALUES, **{name: -0.1})
        with pytest.raises(ValueError, match=f'{name} must be a finite number >= 0.*'
                                             'allow_negative_losses'):
            SimConfig.from_values(values)
        # The robustness batteries' negative losses, on request: the same Params.
        config = SimConfig.from_values(dict(values, allow_negative_losses=True))
        assert getattr(config.params, name) == -0.1
        with pytest.raises(ValueError, match=f'{name} must be a finite number'):
            SimConfig.from_values(dict(values, allow_negative_losses=True,
                                       **{name: math.nan}))


@pytest.mark.parametrize('kwargs, text', [
    ({'b1': -2e3}, 'b1 must be a finite number within'),
    ({'b2': math.nan}, 'b2 must be a finite number'),
    ({'cf2': math.inf}, 'cf2 must be a finite number'),
    ({'friction_velocity': 0.0}, 'friction_velocity must be a finite number > 0'),
])
def test_bad_loss_parameters_are_named(kwargs, text):
    with pytest.raises(ValueError, match=text):
        physics.Params(**kwargs)
