"""core.model.physics against an independent Lagrange/DOP853 reference, and its invariants."""

import math

from dpend_ros.core.model import physics
from dpend_ros.core.model.physics import Params
from hypothesis import given, settings, strategies as st
from lagrange_reference import lagrange_energy, reference_solution
import numpy as np
import pytest

UNEQUAL = Params(m1=1.0, m2=2.0, l1=1.0, l2=0.7)
G = UNEQUAL.g

#: |H - H0| / |H0| for RK4 at dt = 1e-3 over 100 s from (1.0, -0.5) rad at rest, with the
#: parameters above. Measured: 4.0e-9; RK4's drift is secular, so this bound is for 100 s.
RK4_ENERGY_BOUND_100S = 1e-8


def trajectory(y0_omega, params, dt, t_end, integrator='rk4', every=1):
    """Angles and velocities (rows phi1, phi2, omega1, omega2) every ``every`` steps."""
    state = physics.state_from_omega(*y0_omega, params)
    step = physics.make_step(integrator, params, dt)
    rows = []
    for i in range(int(round(t_end / dt)) + 1):
        if i % every == 0:
            rows.append(state[:2] + physics.momentum_to_omega(state, params))
        state = step(state)
    return np.array(rows).T


@pytest.mark.full
@pytest.mark.parametrize('y0, t_end', [
    ((1.0, -0.5, 0.0, 0.0), 10.0),
    ((2.0, 2.5, 0.0, 0.0), 3.0),
    ((0.3, -0.2, 1.5, -2.0), 10.0),
    ((-1.2, 0.4, -3.0, 4.0), 5.0),
])
def test_rk4_matches_lagrange_reference(y0, t_end):
    ours = trajectory(y0, UNEQUAL, 1e-3, t_end, every=10)
    times = np.arange(ours.shape[1]) * 1e-2
    ref = reference_solution(list(y0), times, 1.0, 2.0, 1.0, 0.7, G)
    assert np.max(np.abs(ours[:2] - ref[:2])) < 1e-6


def final_error(integrator, dt, y0=(0.3, -0.2, 1.5, -2.0), t_end=1.0):
    ref = reference_solution(list(y0), [t_end], 1.0, 2.0, 1.0, 0.7, G)[:, -1]
    ours = trajectory(y0, UNEQUAL, dt, t_end, integrator)[:, -1]
    return np.max(np.abs(ours - ref))


@pytest.mark.parametrize('integrator', ['rk4', 'gl4'])
def test_fourth_order_convergence(integrator):
    coarse = final_error(integrator, 0.005)
    fine = final_error(integrator, 0.0025)
    assert 16.0 * 0.75 <= coarse / fine <= 16.0 * 1.25


def energy_errors(integrator, dt, t_end, params=UNEQUAL, y0=(1.0, -0.5, 0.0, 0.0)):
    state = physics.state_from_omega(*y0, params)
    h0 = physics.hamiltonian(state, params)
    step = physics.make_step(integrator, params, dt)
    errors = np.empty(int(round(t_end / dt)))
    for i in range(errors.size):
        state = step(state)
        errors[i] = physics.hamiltonian(state, params) - h0
    return np.abs(errors) / abs(h0)


@pytest.mark.full
def test_rk4_energy_error_bound():
    assert energy_errors('rk4', 1e-3, 100.0).max() < RK4_ENERGY_BOUND_100S


@pytest.mark.full
def test_gl4_energy_error_has_no_secular_drift():
    # 300 s: RK4's error grows threefold from the first 100 s to the last at this dt.
    errors = energy_errors('gl4', 1e-2, 300.0)
    first, last = errors[:10000].max(), errors[-10000:].max()
    # Bounded oscillation: the late maximum is no larger than the early one, give or take
    # the sampling of the oscillation, while RK4 at the same dt grows without bound.
    assert last < 1.2 * first
    assert first < 1e-5


@pytest.mark.full
def test_rk4_drifts_where_gl4_does_not():
    rk4 = energy_errors('rk4', 1e-2, 1000.0)
    assert rk4[-10000:].max() > 3.0 * rk4[:10000].max()


finite = st.floats(-3.0, 3.0)
positive = st.floats(0.2, 5.0)


@settings(max_examples=200, deadline=None)
@given(phi1=finite, phi2=finite, p1=finite, p2=finite,
       m1=positive, m2=positive, l1=positive, l2=positive, g=st.floats(0.0, 20.0))
def test_vector_field_is_hamiltons_equations(phi1, phi2, p1, p2, m1, m2, l1, l2, g):
    params = Params(m1, m2, l1, l2, g)
    state = (phi1, phi2, p1, p2)
    h = 1e-6

    def partial(i):
        up, down = list(state), list(state)
        up[i] += h
        down[i] -= h
        return (physics.hamiltonian(up, params) - physics.hamiltonian(down, params)) / (2 * h)

    expected = (partial(2), partial(3), -partial(0), -partial(1))
    got = physics.vector_field(state, params)
    scale = 1.0 + max(abs(v) for v in expected)
    assert np.allclose(got, expected, rtol=0.0, atol=1e-6 * scale)


@settings(max_examples=200, deadline=None)
@given(phi1=finite, phi2=finite, w1=st.floats(-20, 20), w2=st.floats(-20, 20),
       m1=positive, m2=positive, l1=positive, l2=positive)
def test_omega_momentum_round_trip_and_energy(phi1, phi2, w1, w2, m1, m2, l1, l2):
    params = Params(m1, m2, l1, l2)
    state = physics.state_from_omega(phi1, phi2, w1, w2, params)
    back = physics.momentum_to_omega(state, params)
    assert back == pytest.approx((w1, w2), rel=1e-12, abs=1e-12)
    y = (phi1, phi2, w1, w2)
    energy = lagrange_energy(y, m1, m2, l1, l2, params.g)
    assert physics.hamiltonian(state, params) == pytest.approx(energy, rel=1e-12, abs=1e-11)
    t_plus_u = (physics.kinetic_energy_omega(*y, params)
                + physics.potential_energy(phi1, phi2, params))
    assert physics.hamiltonian(state, params) == pytest.approx(t_plus_u, rel=1e-12, abs=1e-11)
    assert physics.kinetic_energy(state, params) == pytest.approx(
        physics.kinetic_energy_omega(*y, params), rel=1e-12, abs=1e-11)


@pytest.mark.parametrize('integrator', ['gl4', 'rk4'])
def test_time_reversibility(integrator):
    """Step, flip the momenta, step again, flip back: a symmetric method returns home."""
    state = physics.state_from_omega(2.0, 2.5, 0.7, -1.1, UNEQUAL)
    step = physics.make_step(integrator, UNEQUAL, 1e-2)
    phi1, phi2, p1, p2 = step(state)
    back = step((phi1, phi2, -p1, -p2))
    returned = (back[0], back[1], -back[2], -back[3])
    error = max(abs(a - b) for a, b in zip(returned, state))
    if integrator == 'gl4':
        assert error < 1e-14
    else:
        # RK4 is not symmetric: the check itself must be able to fail.
        assert error > 1e-12


def test_positions():
    x1, y1, x2, y2 = physics.positions(math.pi / 2, 0.0, UNEQUAL)
    assert (x1, y1, x2, y2) == pytest.approx((1.0, 0.0, 1.0, -0.7), abs=1e-15)


def test_integrate_matches_stepping():
    state = physics.state_from_omega(1.0, -0.5, 0.0, 0.0, UNEQUAL)
    step = physics.make_rk4_step(UNEQUAL, 1e-3)
    by_hand = state
    for _ in range(50):
        by_hand = step(by_hand)
    assert physics.integrate(state, UNEQUAL, 1e-3, 50) == by_hand


@pytest.mark.parametrize('kwargs, names', [
    ({'m1': 0.0}, 'm1'), ({'m1': -1.0}, 'm1'), ({'m1': math.nan}, 'm1'),
    ({'m2': 0.0}, 'm2'), ({'m2': math.inf}, 'm2'),
    ({'l1': -0.1}, 'l1'), ({'l1': math.nan}, 'l1'),
    ({'l2': 0.0}, 'l2'), ({'l2': -math.inf}, 'l2'),
    ({'g': -9.8}, 'g'), ({'g': math.nan}, 'g'), ({'g': math.inf}, 'g'),
    ({'m1': '1'}, 'm1'),
])
def test_bad_params_raise(kwargs, names):
    with pytest.raises(ValueError, match=names):
        Params(**kwargs)


@pytest.mark.parametrize('dt', [0.0, -1e-3, math.nan, math.inf])
@pytest.mark.parametrize('integrator', ['rk4', 'gl4'])
def test_bad_dt_raises(dt, integrator):
    with pytest.raises(ValueError, match='dt'):
        physics.make_step(integrator, UNEQUAL, dt)


@pytest.mark.parametrize('state, name', [
    ((math.nan, 0.0, 0.0, 0.0), 'phi1'), ((0.0, math.inf, 0.0, 0.0), 'phi2'),
    ((0.0, 0.0, -math.inf, 0.0), 'p1'), ((0.0, 0.0, 0.0, math.nan), 'p2'),
    ((0.0, 0.0, 0.0), '4 entries'),
])
def test_bad_state_raises(state, name):
    with pytest.raises(ValueError, match=name):
        physics.integrate(state, UNEQUAL, 1e-3, 1)


def test_unknown_integrator_raises():
    with pytest.raises(ValueError,
                       match="integrator must be one of gl4, rk4, rk4_joint, got 'euler'"):
        physics.make_step('euler', UNEQUAL, 1e-3)


def test_gl4_reports_non_convergence():
    step = physics.make_gl4_step(UNEQUAL, 2.0)
    with pytest.raises(physics.ConvergenceError, match='dt'):
        step(physics.state_from_omega(2.0, 2.5, 5.0, -5.0, UNEQUAL))
