"""
An independent reference: the RealAIGym robustness battery, its loop and its rules.

Written here from reading the dfki-ric-underactuated-lab double_pendulum project:
src/python/double_pendulum/simulation/simulation.py (controller_step: get_measurement,
get_control_u, get_real_applied_u, then step, whose plant multiplies the torques by its
B), simulation/perturbations.py (the Gaussian pulses as an array over the run),
analysis/benchmark.py (check_goal_success with wrap_angles_top), analysis/
benchmark_scores.py (each criterion's fraction, a noisy point passing above half) and
leaderboard/*/robustness_v2/benchmark_controller.py (the criteria's values). Its plant
is test/unit/dfki_reference.py's, in joint coordinates (q1, q2 relative, dq1, dq2),
stepped by their RK4. Nothing here comes from dpend_ros except the controller under test.

Where the random draws come from: dfki draws from numpy's global generator; this
reference is handed the generators of the run (one for the measurement, one for the
torque), so that a run can be compared with another loop's run draw for draw.
"""

import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), 'unit'))
from dfki_reference import DfkiPlant  # noqa: E402, I100


def pulse_array(t_final, dt, pulses):
    """Return their perturbation array (2, N): sum of a exp(-(t - mu)^2 / (2 s^2)) a joint."""
    t = np.arange(0, t_final, dt)
    out = np.zeros((2, len(t)))
    for mu, sigma, amplitude, joint in pulses:
        out[joint] += amplitude * np.exp(-np.power(t - mu, 2.0) / (2 * sigma ** 2.0))
    return out


class Measurement:
    """Their get_measurement: the state delay periods ago, then Gaussian noise."""

    def __init__(self, dt, delay=0.0, sigmas=(0.0, 0.0, 0.0, 0.0), rng=None):
        self.dt, self.delay, self.sigmas, self.rng = dt, delay, sigmas, rng

    def measure(self, x_values):
        """Return the measured joint state, from the states so far (the current last)."""
        x_meas = np.copy(x_values[-1])
        n_delay = int(self.delay / self.dt) + 1
        if n_delay > 1:
            x_meas = np.copy(x_values[max(-n_delay, -len(x_values))])
        if any(self.sigmas):
            x_meas = self.rng.normal(x_meas, self.sigmas)
        return x_meas


class Motor:
    """Their get_real_applied_u, then the plant's B: the torque the plant takes."""

    def __init__(self, dt, limits, t_final, response=1.0, sigmas=(0.0, 0.0), rng=None,
                 pulses=()):
        self.dt, self.limits, self.response = dt, limits, response
        self.sigmas, self.rng = sigmas, rng
        self.perturbation = pulse_array(t_final, dt, pulses) if pulses else [[], []]
        self.b = np.diag([1.0 if lim != 0.0 else 0.0 for lim in limits])
        self.tau_values = []

    def apply(self, u, t, index=None):
        """
        Return (what the simulator records, B times it) for the command u at time t (s).

        The pulse array is read at int(t / dt), theirs, with their t summed step by step:
        at some steps that is the step before. ``index`` reads it at a given step instead.
        """
        last = np.asarray(self.tau_values[-1]) if self.tau_values else np.zeros(2)
        nu = last + self.response * (np.asarray(u, dtype=float) - last)
        if any(self.sigmas):
            nu = self.rng.normal(nu, self.sigmas)
        nu[0] = np.clip(nu[0], -self.limits[0], self.limits[0])
        nu[1] = np.clip(nu[1], -self.limits[1], self.limits[1])
        index = int(t / self.dt) if index is None else index
        for j in (0, 1):
            if index < len(self.perturbation[j]):
                nu[j] += self.perturbation[j][index]
        self.tau_values.append(nu.copy())
        return nu, self.b.dot(nu)


def run(plant, controller, limits, t_final=10.0, dt=0.002, delay=0.0,
        meas_sigmas=(0.0, 0.0, 0.0, 0.0), meas_rng=None, response=1.0,
        u_sigmas=(0.0, 0.0), u_rng=None, pulses=()):
    """
    Run their controller_step loop from hanging at rest; return the states (N + 1, 4).

    :param plant: a DfkiPlant
    :param controller: ``u = controller(x_meas)`` on joint coordinates, N m
    :param limits: their torque_limit; B is diag(limit != 0)
    :param pulses: (mu, sigma, amplitude, joint) of each Gaussian pulse
    """
    sensor = Measurement(dt, delay, meas_sigmas, meas_rng)
    motor = Motor(dt, limits, t_final, response, u_sigmas, u_rng, pulses)
    x = np.zeros(4)
    t = 0.0
    x_values = [x.copy()]

    for _ in range(round(t_final / dt)):
        u = controller(sensor.measure(x_values))
        _nu, tau = motor.apply(u, t)
        x = rk4_step(plant, x, tau, dt)
        t += dt
        x_values.append(x.copy())
    return np.array(x_values)


def rk4_step(plant, x, tau, dt):
    """Their step: RK4, the state advanced by dt times the weighted mean slope."""
    def rhs(y):
        return np.concatenate([y[2:], plant.acceleration(y[:2], y[2:], tau)])
    k1 = rhs(x)
    k2 = rhs(x + 0.5 * dt * k1)
    k3 = rhs(x + 0.5 * dt * k2)
    k4 = rhs(x + dt * k3)
    return x + dt * (k1 + 2.0 * (k2 + k3) + k4) / 6.0


def wrap_angles_top(x):
    y = np.copy(x)
    y[0] = x[0] % (2 * np.pi)
    y[1] = (x[1] + np.pi) % (2 * np.pi) - np.pi
    return y


def succeeded(x_traj, only_final):
    """Their check_goal_success, method epsilon: v2 (only_final) or v1 (any state)."""
    goal = (np.pi, 0.0, 0.0, 0.0)
    eps = (0.35, 0.35, 1.0, 1.0) if only_final else (0.1, 0.1, 0.5, 0.5)
    for x in (x_traj[-1:] if only_final else x_traj):
        lp = wrap_angles_top(x)
        if all(abs(lp[i] - goal[i]) < eps[i] for i in range(4)):
            return True
    return False


def criterion_score(successes, noisy):
    """
    Return benchmark_scores' score of one criterion.

    :param successes: ``{point: [success of each repetition]}``
    :param noisy: a point passes when more than half of its repetitions succeed
        (get_measurement_noise_score, get_unoise_score); else each run counts
    """
    if noisy:
        passed = [np.average(s) > 0.5 for s in successes.values()]
        return float(np.sum(passed) / len(passed))
    runs = [v for s in successes.values() for v in s]
    return float(np.sum(runs) / len(runs))


def joint_controller(controller):
    """Wrap a controller on absolute angles (dpend_ros's) as one on their joint state."""
    def answer(x):
        q1, q2, dq1, dq2 = (float(v) for v in x)
        return controller.torques(q1, q1 + q2, dq1, dq1 + dq2)
    return answer


def plant_of(params):
    """Return their plant for a dpend_ros physics.Params (its values, not its code)."""
    shape = np.arctan if params.friction_shape == 'atan' else np.tanh
    inv_v = 1.0 / params.friction_velocity
    return DfkiPlant((params.m1, params.m2), (params.l1, params.l2),
                     (params.com1, params.com2), (params.inertia1, params.inertia2),
                     params.Ir, params.gr, (params.b1, params.b2), (params.cf1, params.cf2),
                     params.g, lambda v: shape(v * inv_v))
