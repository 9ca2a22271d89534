"""The ROS-free swing-up controller: its linearisation, its LQR and its limits."""

import math

from dpend_ros.core.control.swingup import (
    ACTUATED, check_mode, Controller, discretise, Gains, linearise, lqr
)
from dpend_ros.core.model import physics
import numpy as np
import pytest

PLANT = physics.Params(m1=1.0, m2=1.0, l1=1.0, l2=1.0)


@pytest.mark.parametrize('params, i1, i2, r1, r2', [
    (physics.Params(m1=1.0, m2=2.0, l1=1.0, l2=0.7, b1=0.3, b2=0.1), 1.0, 0.98, 1.0, 0.7),
    (physics.Params(m1=0.5, m2=0.6, l1=0.2, l2=0.3, r1=0.15, r2=0.25, I1=0.02, I2=0.05,
                    b1=0.3, b2=0.1), 0.02, 0.05, 0.15, 0.25),
])
def test_linearisation_matches_the_hand_derived_one_at_the_top(params, i1, i2, r1, r2):
    a, b = linearise(params)
    m1, m2, l1, l2, g = params.conservative[:5]
    # On the absolute angles: T = 1/2 (I1 + m2 l1^2) w1^2 + m2 l1 r2 cos(d) w1 w2
    # + 1/2 I2 w2^2, with cos(d) = 1 at the top.
    mass = np.array([[i1 + m2 * l1 ** 2, m2 * l1 * r2], [m2 * l1 * r2, i2]])
    inverse = np.linalg.inv(mass)
    # dphi/dt = K^-1 p; dp/dt = -dU/dphi linearised (+ at the top) + Q, with
    # Q = (tau1 - tau2 - b1 w1 + b2 (w2 - w1), tau2 - b2 (w2 - w1)) and w = K^-1 p.
    damping = np.array([[-(params.b1 + params.b2), params.b2], [params.b2, -params.b2]])
    want = np.zeros((4, 4))
    want[:2, 2:] = inverse
    want[2:, :2] = np.diag([(m1 * r1 + m2 * l1) * g, m2 * g * r2])
    want[2:, 2:] = damping @ inverse
    assert np.allclose(a, want, atol=1e-7)
    assert np.allclose(b[2:], [[1.0, -1.0], [0.0, 1.0]], atol=1e-9)
    assert np.allclose(b[:2], 0.0, atol=1e-9)


@pytest.mark.parametrize('mode', ['full', 'pendubot', 'acrobot'])
def test_the_lqr_stabilises_the_discretised_upright(mode):
    k, s = lqr(PLANT, mode, 0.01, Gains())
    a, b = linearise(PLANT)
    ad, bd = discretise(a, b[:, list(ACTUATED[mode])], 0.01)
    assert np.max(np.abs(np.linalg.eigvals(ad))) > 1.0, 'the top is unstable alone'
    assert np.max(np.abs(np.linalg.eigvals(ad - bd @ k))) < 1.0
    assert np.all(np.linalg.eigvalsh(s) > 0.0)


def test_torques_respect_the_limits_and_the_passive_joint():
    for mode, limits in (('pendubot', (30.0, 0.0)), ('acrobot', (0.0, 30.0)),
                         ('full', (5.0, 3.0))):
        controller = Controller(PLANT, mode, 0.01, (30.0, 30.0) if mode != 'full' else limits)
        rng = np.random.default_rng(3)
        for _ in range(200):
            tau = controller.torques(*rng.uniform(-4.0, 4.0, 4))
            assert all(abs(t) <= lim for t, lim in zip(tau, limits)), (mode, tau)


@pytest.mark.parametrize('mode, limits, catch', [
    ('pendubot', (30.0, 0.0), 1e5), ('acrobot', (0.0, 30.0), 1e4), ('full', (10.0, 10.0), 1e4)])
def test_swings_up_from_hanging_and_holds_in_the_physics_alone(mode, limits, catch):
    controller = Controller(PLANT, mode, 0.01, limits, Gains(catch_cost=catch))
    state = physics.state_from_omega(0.01, 0.0, 0.0, 0.0, PLANT)
    step = physics.make_forced_step('rk4', PLANT, 1e-3)
    upright_since = None
    for k in range(4000):
        tau = controller.torques(*state[:2], *physics.momentum_to_omega(state, PLANT))
        for _ in range(10):
            state, _ = step(state, *tau)
        w = physics.momentum_to_omega(state, PLANT)
        up = (max(abs(math.remainder(v - math.pi, 2 * math.pi)) for v in state[:2]) < 0.05
              and max(abs(v) for v in w) < 0.1)
        t = (k + 1) * 0.01
        upright_since = (upright_since or t) if up else None
        if upright_since is not None and t - upright_since >= 10.0:
            break
    assert upright_since is not None and upright_since < 30.0


def test_bad_modes_and_gains_are_named():
    with pytest.raises(ValueError, match='mode must be one of full, pendubot, acrobot'):
        check_mode('rocket')
    with pytest.raises(ValueError, match='energy_gain'):
        Gains(energy_gain=-1.0)
    with pytest.raises(ValueError, match='lqr_q must be four'):
        Gains(lqr_q=(1.0, 1.0))


def test_a_reset_controller_answers_as_a_new_one():
    gains = Gains(smoothing=0.2)
    used = Controller(PLANT, 'pendubot', 0.01, (5.0, 5.0), gains)
    for k in range(30):
        used.torques(0.1 * k, 0.0, 1.0, 0.5)
    assert used.torques(0.3, 0.2, 0.1, 0.0) != \
        Controller(PLANT, 'pendubot', 0.01, (5.0, 5.0), gains).torques(0.3, 0.2, 0.1, 0.0)
    used.reset()
    fresh = Controller(PLANT, 'pendubot', 0.01, (5.0, 5.0), gains)
    assert [used.torques(0.1 * k, 0.0, 1.0, 0.5) for k in range(5)] == \
        [fresh.torques(0.1 * k, 0.0, 1.0, 0.5) for k in range(5)]
