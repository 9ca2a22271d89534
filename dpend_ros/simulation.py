"""
Simulated time and the schedule of published samples of the double pendulum, free of ROS.

:class:`Simulation` says what the state is at which simulated time, and which steps are
published samples. It reads no clock: :mod:`dpend_ros.stepper` paces it to wall time.
"""

from dataclasses import dataclass
import math

from dpend_ros import ensemble, physics
import numpy as np

#: Sample k of an epoch is published at the first step whose index reaches k times the
#: steps per sample, less this slack, so that 1 / (publish_rate * dt) = 10.000000000000002
#: still samples every 10 steps.
_SCHEDULE_SLACK = 1e-9

#: Joint torque limits (N m) when none are given.
DEFAULT_MAX_EFFORT = (10.0, 10.0)
#: Simulated time (s) a command holds without a new one; 0 holds it forever.
DEFAULT_COMMAND_TIMEOUT = 0.5
#: Ghost pendulums at most, and the default offset (rad) in phi2 between two of them.
MAX_GHOSTS = 1000
DEFAULT_GHOST_OFFSET = 1e-6
NO_EFFORT = (0.0, 0.0)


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
    :param tau: joint torques (tau1, tau2) in N m applied over the step that follows
    :param work: W (J), the work of torques, damping and friction since the energy
        baseline H0 was set (the last reset or change of m, l or g)
    :param ghosts: angles (phi1, phi2) in rad of each ghost pendulum at the same time
    """

    t: float
    state: tuple
    omega: tuple
    hamiltonian: float
    episode: int
    index: int
    params: physics.Params
    tau: tuple = NO_EFFORT
    work: float = 0.0
    ghosts: tuple = ()


class Simulation:
    """
    The state of one double pendulum and its schedule of published samples.

    Simulated time is ``epoch_time + steps * dt``: counting whole steps from the last
    change of dt (an epoch) keeps the stamps free of accumulated round-off, and makes them
    depend only on the parameters.
    """

    def __init__(self, params, initial, dt=1e-3, publish_rate=100.0,
                 integrator=physics.DEFAULT_INTEGRATOR, max_effort=DEFAULT_MAX_EFFORT,
                 command_timeout=DEFAULT_COMMAND_TIMEOUT):
        self.params = params
        self.initial = initial
        self.integrator = integrator
        self.dt = physics.check_dt(dt)
        self.publish_rate = check_publish_rate(publish_rate, self.dt)
        self.max_effort = check_max_effort(max_effort)
        self.command_timeout = check_command_timeout(command_timeout)
        #: The torques in force (N m), the command they came from, and its arrival time.
        self.tau = NO_EFFORT
        self._command = NO_EFFORT
        self._command_time = 0.0
        self._hold_until = math.inf
        self._pending = None
        self._hold_forever = False
        #: How many times a command has lapsed after command_timeout.
        self.timeouts = 0
        #: Ghosts: extra pendulums offset in phi2, stepped with this one (None: none).
        self.ghost_count = 0
        self.ghost_offset = DEFAULT_GHOST_OFFSET
        self._ghosts = None
        self._build_steps()
        self._start_from_initial()
        self.episode = 0
        self._samples_made = 0
        self._sampled_at = None
        self._start_epoch(0.0)

    def _build_steps(self, dt=None):
        dt = self.dt if dt is None else dt
        self._step = physics.make_stepper(self.integrator, self.params, dt)
        self._forced_step = physics.make_forced_stepper(self.integrator, self.params, dt)
        if self._ghosts is not None:
            self._ghosts.configure(dt=dt, integrator=self.integrator)
        self._update_forced()

    def _update_forced(self):
        # The free step is the fast path; it is exact only with no input and no loss.
        self._forced = self.tau != NO_EFFORT or not self.params.lossless

    def _start_from_initial(self):
        i = self.initial
        self.state = physics.check_state(
            physics.state_from_omega(i.phi1, i.phi2, i.omega1, i.omega2, self.params))
        self._start_ghosts()
        self._restart_energy_baseline()

    def set_ghosts(self, count, offset=DEFAULT_GHOST_OFFSET):
        """
        Follow ``count`` ghost pendulums, starting from the current state.

        Ghost k starts offset by k * ``offset`` (rad) in phi2, with the same angular
        velocities.

        They are stepped with this pendulum, with the same torques and losses, by the
        ensemble core; resets restart them from the initial conditions, and parameter
        changes apply to them as to this one.
        """
        self.ghost_count = check_ghosts(count)
        self.ghost_offset = check_ghost_offset(offset)
        self._start_ghosts()

    def _start_ghosts(self):
        if self.ghost_count == 0:
            self._ghosts = None
            return
        phi1, phi2 = self.state[:2]
        omega = physics.momentum_to_omega(self.state, self.params)
        starts = [physics.state_from_omega(phi1, phi2 + k * self.ghost_offset, *omega,
                                           self.params)
                  for k in range(1, self.ghost_count + 1)]
        self._ghosts = ensemble.Ensemble(starts, self.params, self.dt, self.integrator)

    def ghost_states(self):
        """Return the ghosts' canonical states, shape (ghost_count, 4)."""
        if self._ghosts is None:
            return np.empty((0, 4))
        return self._ghosts.states

    def _restart_energy_baseline(self):
        self.h0 = physics.hamiltonian(self.state, self.params)
        self.work = 0.0

    def energy_error(self):
        """Return H - H0 - W (J): the integrator's error in the energy balance."""
        return physics.hamiltonian(self.state, self.params) - self.h0 - self.work

    def input_power(self):
        """Return the power (W) that the torques in force put in at the current state."""
        omega = physics.momentum_to_omega(self.state, self.params)
        return physics.input_power(*omega, *self.tau)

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
        t = self.time
        ghosts = () if self._ghosts is None else tuple(map(tuple, self._ghosts.angles()))
        sample = Sample(t, self.state, omega, physics.hamiltonian(self.state, self.params),
                        self.episode, self._samples_made, self.params, self.tau, self.work,
                        ghosts)
        self._samples_made += 1
        self._sampled_at = t
        return sample

    def at_published_sample(self):
        """Return True when the current state has gone out as a sample."""
        return self._sampled_at == self.time

    def advance(self, until_time, max_steps):
        """
        Step while the next step ends at or before ``until_time`` (s).

        Stops early after ``max_steps`` steps, so that a caller can keep its executor
        responsive. Returns the samples due on the way, oldest first.
        """
        samples = []
        if self._pending is not None:
            # The current state went out with the torque in force for its next step.
            if not self._run(until_time, 1, samples):
                return samples
            self._take_command(self._pending)
            self._pending = None
            max_steps -= 1
        self._run(until_time, max_steps, samples)
        return samples

    def _run(self, until_time, max_steps, samples):
        """Take up to ``max_steps`` steps ending by ``until_time``; return how many."""
        step = self._step
        forced_step = self._forced_step
        dt = self.dt
        slack = 1e-9 * dt
        taken = 0
        ghosts = self._ghosts
        while taken < max_steps and self._epoch_time + (self._steps + 1) * dt <= \
                until_time + slack:
            if ghosts is not None:
                # The same step as this pendulum's: forced with its torque, or free.
                if self._forced:
                    ghosts.step(*self.tau)
                else:
                    ghosts.step()
            if self._forced:
                self.state, done = forced_step(self.state, *self.tau)
                self.work += done
                self._steps += 1
                # Lapse before a sample is taken, so the sample tells the torque to come.
                if self._epoch_time + self._steps * dt >= self._hold_until - slack:
                    self._lapse()
            else:
                self.state = step(self.state)
                self._steps += 1
            taken += 1
            if self._steps >= self._next_sample_step:
                self._samples_in_epoch += 1
                self._next_sample_step = self._due_step(self._samples_in_epoch + 1)
                samples.append(self.sample())
        return taken

    def _lapse(self):
        """Drop a command that timed out: the torque returns to zero, as turtlesim does."""
        self.timeouts += 1
        self._command = NO_EFFORT
        self.tau = NO_EFFORT
        self._hold_until = math.inf
        self._update_forced()

    def set_effort(self, tau):
        """
        Apply the joint torques tau = (tau1, tau2), N m, from the next step on.

        They are clamped to max_effort and held until the next command, or for
        command_timeout s of simulated time. When the current state has been published
        already, with the torque in force then, the command waits one step, so that
        every sample tells the torque applied over the step that follows it.
        Returns the torques as clamped and whether the clamp changed them.
        """
        tau = (float(tau[0]), float(tau[1]))
        if self.at_published_sample():
            self._pending = tau
        else:
            self._take_command(tau)
        return physics.clamp_effort(tau, self.max_effort)

    def _take_command(self, tau):
        self._command = tau
        self._command_time = self.time
        self._hold()
        self.tau = physics.clamp_effort(tau, self.max_effort)[0]
        self._update_forced()

    def apply_effort(self, tau):
        """
        Apply the torques tau (N m) from the current state on, at once (lockstep).

        Unlike :meth:`set_effort` there is no wait for a published state: in lockstep the
        command answers the sample at the current state and drives the period after it.
        """
        self._pending = None
        self._take_command((float(tau[0]), float(tau[1])))

    def hold_commands(self, forever):
        """Hold each command until the next one (lockstep), or honour command_timeout."""
        self._hold_forever = bool(forever)
        self._hold()

    def _hold(self):
        timeout = self.command_timeout
        held = not self._hold_forever and timeout > 0.0 and self._command != NO_EFFORT
        self._hold_until = self._command_time + timeout if held else math.inf

    def set_max_effort(self, max_effort):
        """Change the torque limits (N m, >= 0); the torque in force is clamped again."""
        self.max_effort = check_max_effort(max_effort)
        if self.time >= self._hold_until:
            self._lapse()  # the free path does not watch a command clamped to zero
        self.tau = physics.clamp_effort(self._command, self.max_effort)[0]
        self._update_forced()

    def set_command_timeout(self, timeout):
        """Change how long (s of simulated time, 0 = forever) a command holds."""
        self.command_timeout = check_command_timeout(timeout)
        self._hold()

    def next_sample_time(self):
        """Return the simulated time (s) of the next sample to be published."""
        return self._epoch_time + self._next_sample_step * self.dt

    def set_params(self, params):
        """
        Change the physical parameters from the next step on.

        The angles and angular velocities stay continuous: the momenta are recomputed for
        the new parameters. When H itself changes (m, l or g), the energy baseline H0
        restarts at the new H and W at 0; a change of damping or friction keeps both.
        """
        omega = physics.momentum_to_omega(self.state, self.params)
        self.state = physics.state_from_omega(*self.state[:2], *omega, params)
        baseline_moves = params.conservative != self.params.conservative
        if self._ghosts is not None:
            self._ghosts.configure(params=params)
        self.params = params
        self._build_steps()
        if baseline_moves:
            self._restart_energy_baseline()

    def set_integrator(self, name):
        """Switch the integrator by name (see :data:`physics.INTEGRATORS`)."""
        physics.make_stepper(name, self.params, self.dt)  # refuses an unknown name
        self.integrator = name
        self._build_steps()

    def set_initial(self, initial):
        """Store the :class:`InitialConditions` that the next reset starts from."""
        self.initial = initial

    def retime(self, dt, publish_rate):
        """Change the step dt (s) and publish_rate (samples per simulated second)."""
        dt = physics.check_dt(dt)
        publish_rate = check_publish_rate(publish_rate, dt)
        t = self.time
        self._build_steps(dt)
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


def check_max_effort(max_effort):
    """Return the torque limits (N m) as a pair of finite floats >= 0."""
    limits = tuple(max_effort)
    if len(limits) != 2 or not all(
            isinstance(v, (int, float)) and math.isfinite(v) and v >= 0.0 for v in limits):
        raise ValueError('max_effort must be two finite numbers >= 0 N m '
                         f'[tau1_max, tau2_max], got {list(limits)!r}')
    return tuple(float(v) for v in limits)


def check_ghosts(count):
    """Return the number of ghost pendulums if it is an integer in [0, MAX_GHOSTS]."""
    if isinstance(count, bool) or not isinstance(count, int) or not 0 <= count <= MAX_GHOSTS:
        raise ValueError(f'ghosts must be a whole number from 0 to {MAX_GHOSTS}, got '
                         f'{count!r}')
    return count


def check_ghost_offset(offset):
    """Return ghost_offset (rad) as a float if finite and |offset| <= 1 rad."""
    if not (isinstance(offset, (int, float)) and math.isfinite(offset) and abs(offset) <= 1.0):
        raise ValueError(f'ghost_offset must be a finite number within [-1, 1] rad, got '
                         f'{offset!r}')
    return float(offset)


def check_command_timeout(timeout):
    """Return command_timeout (s) as a float if finite and >= 0 (0 = hold forever)."""
    if not (math.isfinite(timeout) and timeout >= 0.0):
        raise ValueError(f'command_timeout must be a finite number >= 0 s, got {timeout!r}')
    return float(timeout)


def check_publish_rate(publish_rate, dt):
    """Return publish_rate (Hz) as a float if it is > 0 and at most one sample per step."""
    if not (math.isfinite(publish_rate) and publish_rate > 0.0):
        raise ValueError(f'publish_rate must be a finite number > 0 Hz, got {publish_rate!r}')
    if publish_rate * dt > 1.0 + 1e-12:
        raise ValueError(
            f'publish_rate {publish_rate!r} Hz exceeds one sample per step, '
            f'1/dt = {1.0 / dt!r} Hz')
    return float(publish_rate)
