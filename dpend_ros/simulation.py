"""
Simulated time and the schedule of published samples of the double pendulum, free of ROS.

:class:`Simulation` says what the state is at which simulated time, and which steps are
published samples. It reads no clock: :mod:`dpend_ros.stepper` paces it to wall time.
"""

from dataclasses import dataclass
import math

from dpend_ros import physics

#: Sample k of an epoch is published at the first step whose index reaches k times the
#: steps per sample, less this slack, so that 1 / (publish_rate * dt) = 10.000000000000002
#: still samples every 10 steps.
_SCHEDULE_SLACK = 1e-9

#: Names of the phase-state fields, in the order of :meth:`Sample.as_row`.
SAMPLE_FIELDS = ('t', 'phi1', 'phi2', 'omega1', 'omega2', 'p1', 'p2', 'H',
                 'episode', 'sample', 'm1', 'm2', 'l1', 'l2', 'g')


@dataclass(frozen=True)
class InitialConditions:
    """Initial angles (rad) and angular velocities (rad/s)."""

    phi1: float = 0.0
    phi2: float = 0.0
    omega1: float = 0.0
    omega2: float = 0.0


@dataclass(frozen=True)
class Sample:
    """
    One published state: all of it belongs to the same integration step.

    :param t: simulated time (s)
    :param state: canonical state (phi1, phi2, p1, p2) in rad and kg m^2/s
    :param omega: angular velocities (omega1, omega2) in rad/s
    :param hamiltonian: H (J) of ``state`` under ``params``
    :param episode: number of resets before this sample
    :param index: running sample count since start, never reset, for gap detection
    :param params: physical parameters in force for this state
    """

    t: float
    state: tuple
    omega: tuple
    hamiltonian: float
    episode: int
    index: int
    params: physics.Params

    def as_row(self):
        """Values in :data:`SAMPLE_FIELDS` order, all as floats."""
        p = self.params
        return ((self.t,) + self.state[:2] + self.omega + self.state[2:]
                + (self.hamiltonian, float(self.episode), float(self.index),
                   p.m1, p.m2, p.l1, p.l2, p.g))


class Simulation:
    """
    The state of one double pendulum and its schedule of published samples.

    Simulated time is ``epoch_time + steps * dt``: counting whole steps from the last
    change of dt (an epoch) keeps the stamps free of accumulated round-off, and makes them
    depend only on the parameters.
    """

    def __init__(self, params, initial, dt=1e-3, publish_rate=100.0,
                 integrator=physics.DEFAULT_INTEGRATOR):
        self.params = params
        self.initial = initial
        self.integrator = integrator
        self.dt = physics.check_dt(dt)
        self.publish_rate = check_publish_rate(publish_rate, self.dt)
        self._step = physics.make_stepper(integrator, params, self.dt)
        self._start_from_initial()
        self.episode = 0
        self._samples_made = 0
        self._start_epoch(0.0)

    def _start_from_initial(self):
        i = self.initial
        self.state = physics.check_state(
            physics.state_from_omega(i.phi1, i.phi2, i.omega1, i.omega2, self.params))
        self.h0 = physics.hamiltonian(self.state, self.params)

    @property
    def time(self):
        """Return the simulated time, in s, of the current state."""
        return self._epoch_time + self._steps * self.dt

    def _start_epoch(self, t):
        self._epoch_time = t
        self._steps = 0
        self._steps_per_sample = 1.0 / (self.publish_rate * self.dt)
        self._samples_in_epoch = 0
        self._next_sample_step = self._due_step(1)

    def _due_step(self, k):
        return math.ceil(k * self._steps_per_sample - _SCHEDULE_SLACK)

    def sample(self):
        """Return the current state as a :class:`Sample`, counted as published."""
        omega = physics.momentum_to_omega(self.state, self.params)
        sample = Sample(self.time, self.state, omega,
                        physics.hamiltonian(self.state, self.params),
                        self.episode, self._samples_made, self.params)
        self._samples_made += 1
        return sample

    def advance(self, until_time, max_steps):
        """
        Step while the next step ends at or before ``until_time`` (s).

        Stops early after ``max_steps`` steps, so that a caller can keep its executor
        responsive. Returns the samples due on the way, oldest first.
        """
        samples = []
        step = self._step
        slack = 1e-9 * self.dt
        steps_left = max_steps
        while steps_left > 0 and self._epoch_time + (self._steps + 1) * self.dt <= \
                until_time + slack:
            self.state = step(self.state)
            self._steps += 1
            steps_left -= 1
            if self._steps >= self._next_sample_step:
                self._samples_in_epoch += 1
                self._next_sample_step = self._due_step(self._samples_in_epoch + 1)
                samples.append(self.sample())
        return samples

    def next_sample_time(self):
        """Return the simulated time (s) of the next sample to be published."""
        return self._epoch_time + self._next_sample_step * self.dt

    def set_params(self, params):
        """
        Change the physical parameters from the next step on.

        The angles and angular velocities stay continuous: the momenta are recomputed for
        the new parameters, and the energy baseline H0 restarts at the new H.
        """
        omega = physics.momentum_to_omega(self.state, self.params)
        self.state = physics.state_from_omega(*self.state[:2], *omega, params)
        self.params = params
        self._step = physics.make_stepper(self.integrator, params, self.dt)
        self.h0 = physics.hamiltonian(self.state, params)

    def set_integrator(self, name):
        """Switch the integrator by name (see :data:`physics.INTEGRATORS`)."""
        self._step = physics.make_stepper(name, self.params, self.dt)
        self.integrator = name

    def retime(self, dt, publish_rate):
        """Change the step dt (s) and publish_rate (samples per simulated second)."""
        dt = physics.check_dt(dt)
        publish_rate = check_publish_rate(publish_rate, dt)
        t = self.time
        self._step = physics.make_stepper(self.integrator, self.params, dt)
        self.dt = dt
        self.publish_rate = publish_rate
        self._start_epoch(t)

    def reset(self, initial=None):
        """
        Restart from ``initial`` (default: the stored one), keeping simulated time.

        Starts a new episode and returns its first sample, which the caller publishes.
        """
        if initial is not None:
            self.initial = initial
        self._start_from_initial()
        self.episode += 1
        self._start_epoch(self.time)
        return self.sample()


def check_publish_rate(publish_rate, dt):
    """Return publish_rate (Hz) as a float if it is > 0 and at most one sample per step."""
    if not (math.isfinite(publish_rate) and publish_rate > 0.0):
        raise ValueError(f'publish_rate must be a finite number > 0 Hz, got {publish_rate!r}')
    if publish_rate * dt > 1.0 + 1e-12:
        raise ValueError(
            f'publish_rate {publish_rate!r} Hz exceeds one sample per step, '
            f'1/dt = {1.0 / dt!r} Hz')
    return float(publish_rate)
