"""Rigid links, motor inertia and atan friction in core.physics, against two references."""

import math

from dfki_reference import DfkiPlant
from dpend_ros.core.model import physics, plant
from hypothesis import given, settings, strategies as st
import numpy as np
from pinocchio_reference import Reference
import pytest

#: The relative joint angles and velocities from the absolute ones: q = (phi1, phi2 - phi1).
TO_JOINT = np.array([[1.0, 0.0], [-1.0, 1.0]])


def random_params(rng, motor=True, atan=True, physical=True):
    """Return a random rigid design: I2 >= m2 r2^2 when ``physical`` (Pinocchio needs it)."""
    m1, m2 = rng.uniform(0.2, 3.0, 2)
    l1, l2 = rng.uniform(0.1, 1.5, 2)
    r1, r2 = l1 * rng.uniform(0.1, 1.0), l2 * rng.uniform(0.1, 1.0)
    i1 = m1 * r1 * r1 * rng.uniform(1.0, 2.0)
    i2 = m2 * r2 * r2 * (rng.uniform(1.0, 2.0) if physical else rng.uniform(0.7, 1.0))
    return physics.Params(
        m1=m1, m2=m2, l1=l1, l2=l2, r1=r1, r2=r2, I1=i1, I2=i2,
        Ir=rng.uniform(0.0, 2e-3) if motor else 0.0, gr=rng.uniform(1.0, 10.0),
        b1=rng.uniform(0.0, 0.5), b2=rng.uniform(0.0, 0.5), cf1=rng.uniform(0.0, 0.3),
        cf2=rng.uniform(0.0, 0.3), friction_velocity=rng.uniform(0.005, 0.1),
        friction_shape='atan' if atan else 'tanh', g=rng.uniform(1.0, 12.0))


def pinocchio_of(params):
    return Reference(*params.conservative[:5], r=(params.com1, params.com2),
                     inertia=(params.inertia1, params.inertia2), ir=params.Ir, gr=params.gr,
                     b=(params.b1, params.b2), cf=(params.cf1, params.cf2),
                     v_f=params.friction_velocity,
                     shape=np.arctan if params.friction_shape == 'atan' else np.tanh)


def dfki_of(params):
    shape = np.arctan if params.friction_shape == 'atan' else np.tanh
    inv_v = 1.0 / params.friction_velocity
    return DfkiPlant((params.m1, params.m2), (params.l1, params.l2), (params.com1, params.com2),
                     (params.inertia1, params.inertia2), params.Ir, params.gr,
                     (params.b1, params.b2), (params.cf1, params.cf2), params.g,
                     lambda v: shape(v * inv_v))


def joint_acceleration(params, phi, omega, tau):
    """Our ddq (rad/s^2), from Hamilton's equations: d/dt (M^-1 p) on the joint angles."""
    state = physics.state_from_omega(*phi, *omega, params)
    rates = physics.make_forced_vector_field(params)(*state, *tau)
    dp = np.array(rates[2:4])
    mass = np.array(physics.mass_matrix(*phi, params))
    d_rate = omega[0] - omega[1]
    beta = physics.field_constants(params).beta
    mass_rate = -beta * math.sin(phi[0] - phi[1]) * d_rate * np.array([[0.0, 1.0], [1.0, 0.0]])
    ddphi = np.linalg.solve(mass, dp - mass_rate @ omega)
    return TO_JOINT @ ddphi


def test_defaults_are_the_point_masses_of_the_previous_release_to_round_off():
    # The point-mass field as the previous release computed it (its closed form).
    params = physics.Params(m1=1.3, m2=0.7, l1=0.9, l2=1.2)
    m1, m2, l1, l2, g = params.conservative[:5]
    rng = np.random.default_rng(5)
    f = physics.make_vector_field(params)
    for _ in range(500):
        q1, q2 = rng.uniform(-4.0, 4.0, 2)
        p1, p2 = rng.uniform(-5.0, 5.0, 2)
        s, c = math.sin(q1 - q2), math.cos(q1 - q2)
        den = m1 + m2 * s * s
        w1 = (l2 * p1 - l1 * c * p2) / (l1 * l1 * l2 * den)
        w2 = ((m1 + m2) * l1 * p2 - m2 * l2 * c * p1) / (m2 * l1 * l2 * l2 * den)
        a_b = (p1 * p2 / (l1 * l2) - m2 * c * (p1 * w1 + p2 * w2)) * s / den
        old = (w1, w2, -(m1 + m2) * g * l1 * math.sin(q1) - a_b, -m2 * g * l2 * math.sin(q2) + a_b)
        new = f(q1, q2, p1, p2)
        scale = 1.0 + max(map(abs, old))
        assert max(abs(a - b) for a, b in zip(old, new)) <= 1e-14 * scale


@pytest.mark.parametrize('seed', range(6))
def test_vector_field_matches_pinocchio_at_random_designs_states_and_torques(seed):
    rng = np.random.default_rng(seed)
    params = random_params(rng, motor=seed % 2 == 0, atan=seed % 3 != 0)
    ref = pinocchio_of(params)
    f = physics.make_forced_vector_field(params)
    for _ in range(100):
        phi = rng.uniform(-math.pi, math.pi, 2)
        omega = rng.uniform(-6.0, 6.0, 2)
        tau = rng.uniform(-6.0, 6.0, 2)
        state = physics.state_from_omega(*phi, *omega, params)
        ours = np.array(f(*state, *tau))
        dphi, dp = ref.canonical_rates(phi, np.array(state[2:]), tau)
        scale = 1.0 + np.max(np.abs(dp))
        assert np.max(np.abs(ours[:2] - dphi)) < 1e-10
        assert np.max(np.abs(ours[2:4] - dp)) < 1e-10 * scale
        # and the mass matrix itself, on the joint angles: M_q = A^T M A.
        q = TO_JOINT @ phi
        ours_q = np.linalg.inv(TO_JOINT).T @ np.array(physics.mass_matrix(*phi, params)) \
            @ np.linalg.inv(TO_JOINT)
        np.testing.assert_allclose(ours_q, ref.mass_matrix(q), rtol=0, atol=1e-12)


@pytest.mark.parametrize('design', plant.DESIGNS)
def test_identified_designs_match_the_dfki_equations(design):
    params = plant.load_params(design)
    ref = dfki_of(params)
    rng = np.random.default_rng(11)
    for _ in range(200):
        phi = rng.uniform(-math.pi, math.pi, 2)
        omega = rng.uniform(-10.0, 10.0, 2)
        tau = rng.uniform(-6.0, 6.0, 2)
        q, dq = TO_JOINT @ phi, TO_JOINT @ omega
        want = ref.acceleration(q, dq, tau)
        got = joint_acceleration(params, phi, omega, tau)
        assert np.max(np.abs(got - want)) < 1e-10 * (1.0 + np.max(np.abs(want)))
        state = physics.state_from_omega(*phi, *omega, params)
        assert physics.hamiltonian(state, params) == pytest.approx(ref.energy(q, dq),
                                                                   abs=1e-12)


@pytest.mark.parametrize('seed', range(4))
def test_random_designs_match_the_dfki_equations_even_below_the_parallel_axis(seed):
    # I2 < m2 r2^2 is not a body, but the identified design C.0 has it: the equations
    # still hold while the mass matrix stays positive definite.
    rng = np.random.default_rng(100 + seed)
    params = random_params(rng, physical=False)
    ref = dfki_of(params)
    for _ in range(100):
        phi = rng.uniform(-math.pi, math.pi, 2)
        omega = rng.uniform(-6.0, 6.0, 2)
        tau = rng.uniform(-6.0, 6.0, 2)
        want = ref.acceleration(TO_JOINT @ phi, TO_JOINT @ omega, tau)
        got = joint_acceleration(params, phi, omega, tau)
        assert np.max(np.abs(got - want)) < 1e-10 * (1.0 + np.max(np.abs(want)))


@settings(max_examples=200, deadline=None)
@given(st.floats(-10.0, 10.0), st.floats(-10.0, 10.0), st.floats(-3.0, 3.0),
       st.floats(-3.0, 3.0), st.integers(0, 2**32 - 1))
def test_vector_field_is_hamiltons_equations_for_rigid_links(phi1, phi2, p1, p2, seed):
    params = random_params(np.random.default_rng(seed))
    f = physics.make_vector_field(params)
    state = (phi1, phi2, p1, p2)
    h = 1e-6
    for i, sign in ((2, 1.0), (3, 1.0), (0, -1.0), (1, -1.0)):
        up, down = list(state), list(state)
        up[i] += h
        down[i] -= h
        partial = (physics.hamiltonian(up, params) - physics.hamiltonian(down, params)) / (2 * h)
        index = {2: 0, 3: 1, 0: 2, 1: 3}[i]
        assert f(*state)[index] == pytest.approx(sign * partial, rel=1e-6, abs=1e-6)


def balance_error(integrator, dt, params, t_end=10.0):
    """Return the worst |H - H0 - W| and the sum of |dW| (J), torques held 10 ms each."""
    state = physics.state_from_omega(0.3, 0.8, 0.0, 0.0, params)
    h0 = physics.hamiltonian(state, params)
    step = physics.make_forced_step(integrator, params, dt)
    per_block = round(0.01 / dt)
    work = worst = moved = 0.0
    for i in range(round(t_end / dt)):
        block = i // per_block
        tau = (1.5 * math.sin(0.7 * block * 0.01), -0.8 * math.cos(1.3 * block * 0.01))
        state, done = step(state, *tau)
        work += done
        moved += abs(done)
        worst = max(worst, abs(physics.hamiltonian(state, params) - h0 - work))
    return worst, moved


@pytest.mark.full
@pytest.mark.parametrize('integrator', ['rk4', 'gl4'])
@pytest.mark.parametrize('shape', physics.FRICTION_SHAPES)
def test_energy_balance_is_the_integrators_own_fourth_order_error(integrator, shape):
    # W comes from the same stages as the state, so H - H0 - W is the integrator's error:
    # it falls at the method's order (16 times per halving of dt at order 4).
    params = plant.load_params('design_C.1/model_1.0', b1=0.01, b2=0.01,
                               friction_shape=shape)
    coarse, moved = balance_error(integrator, 1e-3, params)
    fine, _ = balance_error(integrator, 5e-4, params)
    assert moved > 1.0, 'the torques and losses did real work'
    assert fine < 1e-7 and coarse / fine > 8.0, (coarse, fine)


@pytest.mark.full
def test_gl4_keeps_a_rigid_plants_energy_without_drift():
    params = plant.load_params('design_A.0/model_2.0', b1=0.0, b2=0.0, cf1=0.0, cf2=0.0)
    state = physics.state_from_omega(2.0, 2.5, 0.0, 0.0, params)
    h0 = physics.hamiltonian(state, params)
    step = physics.make_step('gl4', params, 2e-3)
    errors = []
    for i in range(20000):
        state = step(state)
        if i % 1000 == 999:
            errors.append(abs(physics.hamiltonian(state, params) - h0))
    # Bounded, not growing: the second half's worst is no worse than twice the first's.
    assert max(errors) < 1e-6
    assert max(errors[10:]) <= 2.0 * max(errors[:10]) + 1e-15


@pytest.mark.parametrize('kwargs, text', [
    ({'r1': -0.1}, 'r1 must be a finite number >= 0'),
    ({'I2': math.nan}, 'I2 must be a finite number'),
    ({'Ir': -1e-5}, 'Ir must be a finite number >= 0'),
    ({'gr': math.inf}, 'gr must be a finite number'),
    ({'friction_shape': 'coulomb'}, 'friction_shape must be one of tanh, atan'),
    ({'friction_shape': 2}, 'friction_shape must be one of tanh, atan'),
    ({'m2': 1.0, 'r2': 1.0, 'I2': 0.5, 'I1': 1e-6, 'l1': 1.0},
     'the mass matrix .* is not positive definite'),
])
def test_bad_link_parameters_are_named(kwargs, text):
    with pytest.raises(ValueError, match=text):
        physics.Params(**kwargs)


def test_the_shape_index_names_the_shape():
    assert physics.Params(friction_shape=1).friction_shape == 'atan'
    assert physics.Params(friction_shape=0.0).friction_shape == 'tanh'
    assert physics.Params(friction_shape='atan').shape_index == 1


def test_zero_link_values_stand_for_the_point_mass():
    point = physics.Params(m1=1.3, m2=0.7, l1=0.9, l2=1.2)
    explicit = physics.Params(m1=1.3, m2=0.7, l1=0.9, l2=1.2, r1=0.9, r2=1.2,
                              I1=1.3 * 0.9 * 0.9, I2=0.7 * 1.2 * 1.2)
    assert physics.field_constants(point) == physics.field_constants(explicit)
    assert point == explicit and hash(point) == hash(explicit)
    assert point != physics.Params(m1=1.3, m2=0.7, l1=0.9, l2=1.2, r2=1.0)
    assert (point.com1, point.inertia2) == (0.9, 0.7 * 1.2 * 1.2)
