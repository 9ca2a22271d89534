"""
Sensors and actuators that are not ideal: what a controller sees, and what the motors do.

Models of the dfki double_pendulum simulator's non-ideal hardware, written for this
package's absolute angles. All are off by default, and each draws from its own seeded
numpy Generator, so that a run is reproducible bit for bit.

- :class:`Sensor`: Gaussian noise (sigma in rad and rad/s) and a delay (s) on the
  measured state. The noise is the encoders': on the shoulder angle q1 = phi1 and on the
  elbow's relative angle q2 = phi2 - phi1 (and their rates), as on the robots and in the
  dfki simulator. The delay returns the state of ``round down(delay / period)`` control
  periods ago (the state at the start until then), as the dfki simulator does.
- :class:`Actuator`: the first-order torque response u <- u_last + k (u - u_last) of
  the dfki simulator (k = 1: ideal), Gaussian torque noise (N m), the clamp to the
  torque limits, and then perturbation torques (:class:`Pulse`), added after the clamp
  as the dfki simulator adds its perturbations.

Units: rad, rad/s, N m, s.
"""

from collections import deque
import math
from typing import NamedTuple

from dpend_ros.core.validate import (
    check_factor, check_finite, check_measurement_delay, check_nonnegative_list,
    check_positive, check_within, MAX_SEED)
import numpy as np


class Pulse(NamedTuple):
    """
    A Gaussian torque pulse, amplitude exp(-(t - time)^2 / (2 width^2)).

    :param time: the pulse's centre (s)
    :param width: its standard deviation in time (s), > 0
    :param amplitude: its peak torque (N m), either sign
    :param joint: 0 for the shoulder, 1 for the elbow
    """

    time: float
    width: float
    amplitude: float
    joint: int


def check_pulses(pulses):
    """
    Return ``pulses`` as a tuple of :class:`Pulse`: from Pulses or flat (t, w, a, j) lists.

    :raises ValueError: naming the pulse and what is wrong
    """
    if isinstance(pulses, (str, bytes)) or not hasattr(pulses, '__iter__'):
        raise ValueError('perturbations must be a list of groups of four numbers (time s, '
                         f'width s, amplitude N m, joint 0 or 1), got {pulses!r}')
    flat = list(pulses)
    if flat and not isinstance(flat[0], (tuple, list, Pulse)):
        if len(flat) % 4:
            raise ValueError('perturbations must be groups of four numbers (time s, width '
                             f's, amplitude N m, joint 0 or 1), got {len(flat)} numbers')
        flat = [flat[i:i + 4] for i in range(0, len(flat), 4)]
    out = []
    for k, pulse in enumerate(flat):
        if not isinstance(pulse, (tuple, list)) or len(pulse) != 4:
            raise ValueError(f'perturbation {k} must be (time, width, amplitude, joint), '
                             f'got {pulse!r}')
        time, width, amplitude, joint = pulse
        name = f'perturbation {k}'
        check_finite(f'{name} time', time, 's')
        check_positive(f'{name} width', width, 's')
        check_finite(f'{name} amplitude', amplitude, 'N m')
        if joint not in (0, 1):
            raise ValueError(f'{name} joint must be 0 (shoulder) or 1 (elbow), got {joint!r}')
        out.append(Pulse(float(time), float(width), float(amplitude), int(joint)))
    return tuple(out)


def pulse_torques(pulses, t):
    """Return the perturbation torques (N m) of ``pulses`` at time t (s), beyond 6 widths 0."""
    tau = [0.0, 0.0]
    for pulse in pulses:
        x = (t - pulse.time) / pulse.width
        if -6.0 < x < 6.0:
            tau[pulse.joint] += pulse.amplitude * math.exp(-0.5 * x * x)
    return tuple(tau)


def episode_seed(seed, episode):
    """
    Return the seed of episode ``episode``'s noise: (seed + episode) mod 2^31.

    Modulo the seeds' range, so that any seed in [0, MAX_SEED] gives an episode the
    seed s it wants: ``seed = (s - episode) mod 2^31`` (the benchmark over ROS does so).
    """
    return (seed + episode) % (MAX_SEED + 1)


def episode_sensor(noise, delay, period, seed, episode):
    """Return episode ``episode``'s :class:`Sensor`: its noise draws from its episode_seed."""
    return Sensor(noise, delay, period, episode_seed(seed, episode))


def episode_actuator(limits, response, noise, pulses, seed, episode):
    """
    Return episode ``episode``'s :class:`Actuator`: it draws from (episode_seed, 1).

    A stream apart from the sensor's of the same seed. The sim, the Gymnasium envs, the
    env over ROS and the robustness battery all make their models here, so that their
    runs agree.
    """
    return Actuator(limits, response, noise, pulses, (episode_seed(seed, episode), 1))


def to_joint(phi1, phi2, omega1, omega2):
    """Return the joint (encoder) coordinates (q1, q2, dq1, dq2) of an absolute state."""
    return phi1, phi2 - phi1, omega1, omega2 - omega1


def to_absolute(q1, q2, dq1, dq2):
    """Return the absolute (phi1, phi2, omega1, omega2) of joint coordinates."""
    return q1, q1 + q2, dq1, dq1 + dq2


class Sensor:
    """
    The measured state: delayed, then noisy on the joint (encoder) coordinates.

    :param noise: sigmas (sigma_q1, sigma_q2, sigma_dq1, sigma_dq2) in rad and rad/s
    :param delay: measurement delay (s), >= 0
    :param period: control period (s) at which :meth:`measure` is called
    :param seed: seed of the noise's Generator
    """

    def __init__(self, noise=(0.0, 0.0, 0.0, 0.0), delay=0.0, period=1e-3, seed=0):
        self.noise = check_nonnegative_list('measurement_noise', noise, 4, 'rad, rad/s',
                                            '[q1, q2, dq1, dq2]')
        self.delay = check_measurement_delay(delay)
        self.period = check_within('control period', period, 1e-9, 1e3, 's')
        # The dfki simulator's int(delay / dt): a delay of a whole number of periods, with
        # a tolerance for delays given as multiples whose quotient rounds just below.
        self.lag = int(math.floor(self.delay / self.period + 1e-9))
        self._history = deque(maxlen=self.lag + 1)
        self._rng = np.random.default_rng(seed)
        self.ideal = not any(self.noise) and self.lag == 0

    def reset(self, seed=None):
        """Forget the history; reseed the noise when ``seed`` is given."""
        self._history.clear()
        if seed is not None:
            self._rng = np.random.default_rng(seed)

    def measure(self, phi1, phi2, omega1, omega2):
        """Return the measured (phi1, phi2, omega1, omega2) for the true state now."""
        self._history.append((phi1, phi2, omega1, omega2))
        if self.ideal:
            return phi1, phi2, omega1, omega2
        state = self._history[0]  # lag periods ago, or the oldest kept
        if not any(self.noise):
            return state
        q = to_joint(*state)
        noisy = tuple(float(v) for v in self._rng.normal(q, self.noise))
        return to_absolute(*noisy)


class Actuator:
    """
    The applied torques: the response filter, noise, the clamp, then perturbations.

    :param limits: torque limits (tau1_max, tau2_max), N m, >= 0
    :param response: k in (0, 2]: u <- u_last + k (u - u_last) once a control period;
        1 is ideal, below 1 slow, above 1 overshooting (the robustness leaderboards go to 2)
    :param noise: sigmas (N m) of the torque noise on each joint
    :param pulses: perturbation pulses (:class:`Pulse`), added after the clamp
    :param seed: seed of the noise's Generator
    """

    def __init__(self, limits, response=1.0, noise=(0.0, 0.0), pulses=(), seed=0):
        self.limits = check_nonnegative_list('max_effort', limits, 2, 'N m',
                                             '[tau1_max, tau2_max]')
        self.response = check_factor('torque_response', response, 2.0)
        self.noise = check_nonnegative_list('torque_noise', noise, 2, 'N m', '[tau1, tau2]')
        self.pulses = check_pulses(pulses)
        self._rng = np.random.default_rng(seed)
        self._last = (0.0, 0.0)

    @property
    def ideal(self):
        """Return True when the actuator applies the clamped command as it is."""
        return self.response == 1.0 and not any(self.noise) and not self.pulses

    def reset(self, seed=None):
        """Forget the last applied torque; reseed the noise when ``seed`` is given."""
        self._last = (0.0, 0.0)
        if seed is not None:
            self._rng = np.random.default_rng(seed)

    def set_limits(self, limits):
        """Change the torque limits (tau1_max, tau2_max), N m, keeping the filter's state."""
        self.limits = check_nonnegative_list('max_effort', limits, 2, 'N m',
                                             '[tau1_max, tau2_max]')

    def snapshot(self):
        """Return the filter's and the noise's state, for :meth:`restore`."""
        return self._last, self._rng.bit_generator.state

    def restore(self, snapshot):
        """Go back to a state that :meth:`snapshot` returned."""
        self._last, self._rng.bit_generator.state = snapshot

    def apply(self, tau, t):
        """
        Return the torques (N m) applied to the plant for the command ``tau`` at time t (s).

        The filter's u_last is the torque applied before, perturbations included, as in
        the dfki simulator.
        """
        last = self._last
        k = self.response
        u = tuple(a + k * (b - a) for a, b in zip(last, tau)) if k != 1.0 else tuple(tau)
        if any(self.noise):
            u = tuple(float(v) for v in self._rng.normal(u, self.noise))
        # + 0.0: a passive joint clamps a negative torque to 0.0, not -0.0.
        applied = tuple(max(-lim, min(lim, v)) + 0.0 for v, lim in zip(u, self.limits))
        if self.pulses:
            extra = pulse_torques(self.pulses, t)
            applied = (applied[0] + extra[0], applied[1] + extra[1])
        self._last = applied
        return applied
