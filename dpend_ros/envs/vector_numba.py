"""
The vector env's own work around the row stepper, compiled by numba: two passes a step.

:class:`~dpend_ros.envs.vector.PendulumVectorEnv` spends most of a step outside the
physics when each of its numpy operations walks all N rows: the torques, the schedule,
the velocities, the rewards, the observations (bench_gym). With numba installed (and
DPEND_ROS_NUMBA not 0), on ideal hardware, a step makes two passes over the rows
instead, before and after the row stepper: the same operations in the same order as the
single env (:mod:`dpend_ros.envs.rewards`' math path, :func:`~.physics.momentum_to_omega`)
with the C library's sin, cos and floor and no fast-math, so that env i still gets
exactly the single env's numbers (test_vector_numba checks it against both the single
env and the numpy path).

Units: rad, rad/s, kg m^2/s, N m.
"""

import functools
import math

from dpend_ros.core.model import ensemble_numba, physics
from dpend_ros.envs import rewards
import numpy as np

#: The rewards the compiled pass computes (a user's reward_fn takes the numpy path).
KINDS = {'quadratic': 0, 'energy': 1}


def available(options):
    """Return True when numba may take a step of envs with these options."""
    return (ensemble_numba.available() and options.ideal_hardware
            and options.reward_fn is None and not options.score)


def _clip(value, limit):
    """Return np.minimum(limit, np.maximum(-limit, value)): numpy's order of ties."""
    low = -limit
    value = low if low >= value else value
    return limit if limit <= value else value


def _prepare(actions, actuated, normalize, scale, limits, forced_always, autoreset, samples,
             actions_taken, steps, steps_per_sample, slack, tau1, tau2, forced, counts, mode):
    """
    Check the actions, then make the torques, the schedule and the first step's modes.

    Returns the most integration steps a row takes, or -1 (nothing changed) when an
    action is not finite.
    """
    n = actions.shape[0]
    for i in range(n):
        for k in range(actions.shape[1]):
            if not math.isfinite(actions[i, k]):
                return -1
    most = 0
    for i in range(n):
        t1 = t2 = 0.0
        for k in range(actuated.shape[0]):
            # PendulumVectorEnv._torques: the action, times the limit when normalized.
            t = actions[i, k] * scale[k] if normalize else actions[i, k]
            if actuated[k] == 0:
                t1 = t
            else:
                t2 = t
        tau1[i] = _clip(t1, limits[0])
        tau2[i] = _clip(t2, limits[1])
        forced[i] = forced_always[i] or tau1[i] != 0.0 or tau2[i] != 0.0
        if autoreset[i]:
            counts[i] = 0
        else:
            k = samples[i]
            counts[i] = (math.ceil((k + 1) * steps_per_sample - slack)
                         - math.ceil(k * steps_per_sample - slack))
            samples[i] = k + 1
            actions_taken[i] += 1
        steps[i] += counts[i]
        mode[i] = 0 if counts[i] <= 0 else (2 if forced[i] else 1)
        if counts[i] > most:
            most = counts[i]
    return most


def _modes(forced, counts, s, mode):
    """Set the modes of integration step s: 0 for a row whose steps are done."""
    for i in range(counts.shape[0]):
        mode[i] = 0 if counts[i] <= s else (2 if forced[i] else 1)


def _reward_of(m1, m2, w1, w2, u1, u2, kind, weights, r, energy_k):
    """Return the reward of one measured state (rad, rad/s) under torques u1, u2 (N m)."""
    if kind == 0:
        # rewards.quadratic, with rewards._wrap's one floor.
        a = m1 - math.pi
        e1 = a - rewards.TWO_PI * math.floor((a + math.pi) / rewards.TWO_PI)
        b = m2 - m1
        e2 = b - rewards.TWO_PI * math.floor((b + math.pi) / rewards.TWO_PI)
        e4 = w2 - w1
        cost = (weights[0] * e1 * e1 + weights[1] * e2 * e2 + weights[2] * w1 * w1
                + weights[3] * e4 * e4)
        return -(cost + r * (u1 * u1 + u2 * u2))
    # rewards.energy_of and rewards.energy.
    kinetic = (0.5 * energy_k[0] * w1 * w1 + 0.5 * energy_k[1] * w2 * w2
               + (energy_k[2] * math.cos(m1 - m2) + energy_k[3]) * w1 * w2)
    e = kinetic + energy_k[4] * math.cos(m1) + energy_k[5] * math.cos(m2)
    distance = abs(e - energy_k[6]) / (energy_k[6] - energy_k[7])
    return -(distance + r * (u1 * u1 + u2 * u2))


def _finish(lo, hi, y, y_before, autoreset, k, kind, weights, r, energy_k, tau1, tau2,
            actions_taken, max_steps, measured, reward, terminated, truncated):
    """
    After the steps, rows lo to hi: velocities, a lost row's last sound state, rewards, ends.

    A row is lost when its state, its velocities or its reward is not finite.

    k: (alpha, delta, beta, gamma, det0, beta2, two_beta_gamma) of the plant;
    energy_k: (alpha, delta, beta, gamma, neg_grav1, neg_grav2, up, down).
    """
    for i in range(lo, hi):
        live = not autoreset[i]
        lost = False
        u1, u2 = tau1[i], tau2[i]
        if live:
            phi1, phi2, p1, p2 = y[i, 0], y[i, 1], y[i, 2], y[i, 3]
            sound = (math.isfinite(phi1) and math.isfinite(phi2) and math.isfinite(p1)
                     and math.isfinite(p2))
            if sound:
                # physics.momentum_to_omega, in its order.
                d = phi1 - phi2
                c = math.cos(d)
                s = math.sin(d)
                m12 = k[2] * c + k[3]
                inv = 1.0 / (k[4] + k[5] * s * s - k[6] * c)
                w1 = (k[1] * p1 - m12 * p2) * inv
                w2 = (k[0] * p2 - m12 * p1) * inv
                value = _reward_of(phi1, phi2, w1, w2, u1, u2, kind, weights, r, energy_k)
                sound = math.isfinite(w1) and math.isfinite(w2) and math.isfinite(value)
            if sound:
                measured[i, 0] = phi1
                measured[i, 1] = phi2
                measured[i, 2] = w1
                measured[i, 3] = w2
                reward[i] = value
            else:
                # The last sound state is kept, as the simulation keeps it, and the step
                # costs its reward at that state, as the single env's step that blows up.
                lost = True
                for j in range(4):
                    y[i, j] = y_before[i, j]
                reward[i] = _reward_of(measured[i, 0], measured[i, 1], measured[i, 2],
                                       measured[i, 3], u1, u2, kind, weights, r, energy_k)
        else:
            reward[i] = 0.0
        terminated[i] = lost
        truncated[i] = live and actions_taken[i] >= max_steps


def _observe(lo, hi, measured, max_velocity, out):
    """rewards.observe, rows lo to hi, into out (N, 6)."""
    for i in range(lo, hi):
        out[i, 0] = math.cos(measured[i, 0])
        out[i, 1] = math.sin(measured[i, 0])
        out[i, 2] = math.cos(measured[i, 1])
        out[i, 3] = math.sin(measured[i, 1])
        out[i, 4] = _clip(measured[i, 2], max_velocity)
        out[i, 5] = _clip(measured[i, 3], max_velocity)


_prange = range  # numba.prange, once the twins are compiled (ensemble_numba.RowLoop)


def _finish_split(parts, n, y, y_before, autoreset, k, kind, weights, r, energy_k, tau1,
                  tau2, actions_taken, max_steps, measured, reward, terminated, truncated):
    # _finish in blocks on numba's threads.
    for j in _prange(parts):
        _finish(n * j // parts, n * (j + 1) // parts, y, y_before, autoreset, k, kind,
                weights, r, energy_k, tau1, tau2, actions_taken, max_steps, measured, reward,
                terminated, truncated)


def _observe_split(parts, n, measured, max_velocity, out):
    for j in _prange(parts):
        _observe(n * j // parts, n * (j + 1) // parts, measured, max_velocity, out)


@functools.lru_cache(maxsize=None)
def kernels():
    """Compile the passes (or load them from numba's cache), once a process."""
    numba = ensemble_numba.import_numba()
    options = {'cache': True, 'error_model': 'numpy'}
    for name in ('_clip', '_reward_of'):  # what they call
        globals()[name] = numba.njit(inline='always', **options)(globals()[name])
    # The passes over rows release the GIL: large vector envs split them between threads
    # as the row stepper's (ensemble_numba.run_rows).
    return (numba.njit(**options)(_prepare), numba.njit(**options)(_modes),
            ensemble_numba.RowLoop(_finish, _finish_split, options),
            ensemble_numba.RowLoop(_observe, _observe_split, options))


class Passes:
    """The compiled passes of one vector env, with its options bound."""

    def __init__(self, options):
        """Bind the options' constants (a plant that no env varies: ideal hardware)."""
        o = options
        self.prepare, self.modes, self._finish, self._observe = kernels()
        self.actuated = np.array(o.actuated, dtype=np.int64)
        self.normalize = bool(o.normalize_actions)
        self.scale = np.array([o.limits[j] for j in o.actuated], dtype=float)
        self.limits = np.array(o.limits, dtype=float)
        f = physics.field_constants(o.params)
        self.k = np.array([f.alpha, f.delta, f.beta, f.gamma, f.det0, f.beta2,
                           f.two_beta_gamma])
        up = -f.neg_grav1 - f.neg_grav2
        down = f.neg_grav1 + f.neg_grav2
        self.energy_k = np.array([f.alpha, f.delta, f.beta, f.gamma, f.neg_grav1,
                                  f.neg_grav2, up, down])
        self.kind = KINDS[o.reward]
        self.weights = np.array(o.reward_q, dtype=float)
        self.r = float(o.reward_r)
        self.max_steps = int(o.max_steps)
        self.max_velocity = float(o.max_velocity)

    def finish(self, y, y_before, autoreset, tau1, tau2, actions_taken, measured, reward,
               terminated, truncated):
        """Run the pass after the steps (see :func:`_finish`)."""
        n = y.shape[0]
        ensemble_numba.run_rows(self._finish, n, n, y, y_before, autoreset, self.k, self.kind,
                                self.weights, self.r, self.energy_k, tau1, tau2,
                                actions_taken, self.max_steps, measured, reward, terminated,
                                truncated)

    def observe(self, measured):
        """Return the observations (N, 6) of measured states (N, 4)."""
        n = measured.shape[0]
        out = np.empty((n, rewards.OBSERVATION_SIZE))
        ensemble_numba.run_rows(self._observe, n, n, measured, self.max_velocity, out)
        return out
