"""
Observations and rewards, on arrays: one env's (4,) state and a vector env's (N, 4) alike.

Every function here takes ``lib``: numpy over a vector env's arrays, or math (and plain
floats) for one env, which is five times faster there. The operations are the same, in
the same order, elementwise, so that env i of a vector env gets exactly the numbers of a
single env (tested bit for bit), as the physics does with its ``lib``.

The observation of a measured absolute state (phi1, phi2, omega1, omega2) is
``[cos phi1, sin phi1, cos phi2, sin phi2, omega1, omega2]``: rad-free, continuous
through the upright, the velocities (rad/s) clipped to +- max_velocity. phi1 is the
upper rod's angle from hanging down and phi2 the lower rod's, both absolute.

Rewards (per action, from the measured state after it and the command that led to it):

- ``quadratic``: -(sum_i Q_i e_i^2 + R |tau|^2), with e = (q1 - pi, q2, dq1, dq2) the
  joint coordinates' error to the upright (angles wrapped to [-pi, pi), q2 relative as
  on the robots), Q per rad^2 and (rad/s)^2, R per (N m)^2;
- ``energy``: -|E - E_up| / (E_up - E_down) - R |tau|^2: the distance to the upright's
  energy, in units of the swing's height, with E the measured state's energy (J);
- ``reward_fn(measured, tau, params)``: a user's, on (..., 4) and (..., 2) arrays.
"""

import math

from dpend_ros.core.model import physics
import numpy as np

OBSERVATION_SIZE = 6
TWO_PI = 2.0 * math.pi


def observe(measured, max_velocity):
    """Return the observations (N, 6) of measured absolute states (N, 4)."""
    m = np.asarray(measured, dtype=float)
    out = np.empty(m.shape[:-1] + (OBSERVATION_SIZE,))
    out[..., 0] = np.cos(m[..., 0])
    out[..., 1] = np.sin(m[..., 0])
    out[..., 2] = np.cos(m[..., 1])
    out[..., 3] = np.sin(m[..., 1])
    np.minimum(max_velocity, np.maximum(-max_velocity, m[..., 2:]), out=out[..., 4:])
    return out


def observe_one(measured, max_velocity):
    """Return the observation (6,) of one measured absolute state, as :func:`observe`."""
    phi1, phi2, omega1, omega2 = measured
    return np.array([math.cos(phi1), math.sin(phi1), math.cos(phi2), math.sin(phi2),
                     min(max_velocity, max(-max_velocity, omega1)),
                     min(max_velocity, max(-max_velocity, omega2))])


def _wrap(angle, lib):
    """Return ``angle`` (rad) in [-pi, pi): one floor, the same in math and numpy."""
    return angle - TWO_PI * lib.floor((angle + math.pi) / TWO_PI)


def quadratic(measured, tau, weights, r, lib=np):
    """Return the quadratic reward of measured states (..., 4) and torques (..., 2)."""
    phi1, phi2, omega1, omega2 = measured
    tau1, tau2 = tau
    e1 = _wrap(phi1 - math.pi, lib)
    e2 = _wrap(phi2 - phi1, lib)
    e4 = omega2 - omega1
    cost = (weights[0] * e1 * e1 + weights[1] * e2 * e2 + weights[2] * omega1 * omega1
            + weights[3] * e4 * e4)
    return -(cost + r * (tau1 * tau1 + tau2 * tau2))


def energy_of(measured, params, lib=np):
    """Return the energy (J) of measured states (..., 4): T + V, from the velocities."""
    k = physics.field_constants(params)
    phi1, phi2, w1, w2 = measured
    kinetic = (0.5 * k.alpha * w1 * w1 + 0.5 * k.delta * w2 * w2
               + (k.beta * lib.cos(phi1 - phi2) + k.gamma) * w1 * w2)
    return kinetic + k.neg_grav1 * lib.cos(phi1) + k.neg_grav2 * lib.cos(phi2)


def energy(measured, tau, params, r, lib=np):
    """Return the energy reward of measured states (..., 4) and torques (..., 2)."""
    k = physics.field_constants(params)
    up = -k.neg_grav1 - k.neg_grav2  # V at the upright, at rest
    down = k.neg_grav1 + k.neg_grav2
    tau1, tau2 = tau
    distance = abs(energy_of(measured, params, lib) - up) / (up - down)
    return -(distance + r * (tau1 * tau1 + tau2 * tau2))


def reward(options, measured, tau, lib=np):
    """
    Return the reward that ``options`` name.

    :param measured: (phi1, phi2, omega1, omega2): four floats with ``lib`` math, or
        four (N,) arrays with numpy
    :param tau: (tau1, tau2) likewise, N m
    """
    if options.reward_fn is not None:
        # The user's function sees (..., 4) and (..., 2) arrays: rows of a vector env.
        m, u = np.asarray(measured, dtype=float), np.asarray(tau, dtype=float)
        return options.reward_fn(m.T, u.T, options.params)
    if options.reward == 'energy':
        return energy(measured, tau, options.params, options.reward_r, lib)
    return quadratic(measured, tau, options.reward_q, options.reward_r, lib)
