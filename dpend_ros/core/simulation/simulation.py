"""
Simulated time and the schedule of published samples of the double pendulum, free of ROS.

:class:`Simulation` says what the state is at which simulated time, and which steps are
published samples; the torques come from its :class:`~.commands.CommandHold`
and the ghosts from an :class:`~dpend_ros.core.model.ensemble.Ensemble`. It reads no clock:
:mod:`dpend_ros.core.simulation.realtime` paces it to wall time. Units: s, rad, rad/s, kg m^2/s,
N m, J.
"""

from dataclasses import dataclass
import math
from typing import NamedTuple

from dpend_ros.core.model import ensemble, physics
from dpend_ros.core.simulation import hardware, knocks
from dpend_ros.core.simulation.commands import (
    clamp, CommandHold, DEFAULT_COMMAND_TIMEOUT, DEFAULT_MAX_EFFORT, NO_EFFORT
)
from dpend_ros.core.validate import (
    check_dt, check_ghost_offset, check_ghosts, check_publish_rate, check_state)
import numpy as np

#: Sample k of an epoch is published at the first step whose index reaches k times the
#: steps per sample, less this slack, so that 1 / (publish_rate * dt) = 10.000000000000002
#: still samples every 10 steps.
_SCHEDULE_SLACK = 1e-9

#: The default offset (rad) in phi2 between two ghost pendulums.
DEFAULT_GHOST_OFFSET = 1e-6
#: A step that turns either rod by more than this (rad) is coarse for RK4 and GL4: their
#: error is of order (omega dt)^5 per step, and beyond about 0.2 rad it stops being small.
COARSE_STEP = 0.2


class BlowUpError(ArithmeticError):
    """The state is no longer finite, or its energy balance is lost: dt is too large."""


@dataclass(frozen=True)
class InitialConditions:
    """Initial angles (rad) and angular velocities (rad/s)."""

    phi1: float = 0.0
    phi2: float = 0.0
    omega1: float = 0.0
    omega2: float = 0.0


class Sample(NamedTuple):
    """
    One published state: all of it belongs to the same integration step.

    A named tuple, not a frozen dataclass: the sim makes one a sample, and a frozen
    dataclass's ``__init__`` took a third of the core's own cost of a sample.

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
    :param measured: what the sensor reads at this sample, (phi1, phi2, omega1, omega2)
        in rad and rad/s: the true angles and velocities with an ideal sensor
    :param applied: the torques (N m) applied to the plant over the step before this
        sample: ``tau`` of that step, through the actuator model when one is set (its
        response, noise, clamp and perturbations); zero at an episode's first sample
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
    measured: tuple = None
    applied: tuple = NO_EFFORT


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
        self.integrator = physics.check_integrator(integrator)
        self.dt = check_dt(dt)
        self.publish_rate = check_publish_rate(publish_rate, self.dt)
        self.commands = CommandHold(max_effort, command_timeout)
        #: A command that waits for the step after a published state (see set_effort).
        self._pending = None
        #: Ghosts: extra pendulums offset in phi2, stepped with this one (None: none).
        self.ghost_count = 0
        self.ghost_offset = DEFAULT_GHOST_OFFSET
        self._ghosts = None
        self._actuator_setting = (1.0, (0.0, 0.0), (), 0)
        self._actuator = None
        #: The torques (N m) applied over the last step, and when the episode began (s).
        self._applied = NO_EFFORT
        self._episode_start = 0.0
        #: Knocks in this episode (a knocks.Knocker), None while there are none.
        self._knocker = None
        self.knock_effort = knocks.EFFORT
        self.knock_length = knocks.LENGTH
        self._build_steps()
        self._start_from_initial()
        self.episode = 0
        self._samples_made = 0
        self._sampled_at = None
        self._sensor_setting = ((0.0, 0.0, 0.0, 0.0), 0.0, 0)
        self._sensor = None
        self._start_epoch(0.0)
        self._mark_good()

    def _build_steps(self, dt=None):
        dt = self.dt if dt is None else dt
        self._step, self._forced_step = physics.make_steps(self.integrator, self.params, dt)
        #: The energy (J) of lifting both bobs from rest through their rods' lengths, -U at
        #: rest: a scale that a sound run's energy balance error stays far below.
        self._energy_scale = -physics.potential_energy(0.0, 0.0, self.params)
        if self._ghosts is not None:
            self._ghosts.configure(dt=dt, integrator=self.integrator)
        self._update_forced()

    def _update_forced(self):
        # The free step is the fast path; it is exact only with no input and no loss.
        self._forced = (self.commands.tau != NO_EFFORT or not self.params.lossless
                        or self._actuator is not None)

    def _start_from_initial(self):
        i = self.initial
        self.state = check_state(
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
        self._mark_good()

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

    @property
    def ghost_backend(self):
        """Return the ensemble backend that steps the ghosts, or None without ghosts."""
        return None if self._ghosts is None else self._ghosts.backend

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
        return physics.input_power(*omega, *self.commands.tau)

    @property
    def tau(self):
        """Return the torques in force (N m)."""
        return self.commands.tau

    @property
    def max_effort(self):
        """Return the torque limits (N m) in force."""
        return self.commands.max_effort

    @property
    def command_timeout(self):
        """Return how long (s of simulated time, 0 = forever) a command holds."""
        return self.commands.command_timeout

    def clamp(self, tau):
        """Return the :class:`~.commands.Command` of tau (N m), clamped."""
        return self.commands.clamp(tau)

    @property
    def timeouts(self):
        """Return how many times a command has lapsed after command_timeout."""
        return self.commands.timeouts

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
        state, params = self.state, self.params
        omega = physics.momentum_to_omega(state, params)
        t = self.time
        ghosts = () if self._ghosts is None else tuple(map(tuple, self._ghosts.angles()))
        true = state[:2] + omega
        measured = true if self._sensor is None else self._sensor.measure(*true)
        sample = Sample(t, state, omega, physics.hamiltonian_at(state, omega, params),
                        self.episode, self._samples_made, params, self.commands.tau,
                        self.work, ghosts, measured, self._applied)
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

        :raises ArithmeticError: a :class:`BlowUpError`, or physics.ConvergenceError, when
            a step fails; the state is then the last sound one, and the error's
            ``samples`` are the sound samples due before the failure, to be published
        """
        samples = []
        try:
            if self._pending is not None:
                # The current state went out with the torque in force for its next step.
                if not self._run(until_time, 1, samples):
                    return samples
                self._take(self._pending)
                self._pending = None
                max_steps -= 1
                if samples and samples[-1].t == self.time:
                    # A sample at every step: the one that step made tells the command
                    # from now, as the step after it is taken with it. No other field
                    # of a sample depends on the command in force.
                    samples[-1] = samples[-1]._replace(tau=self.commands.tau)
            self._run(until_time, max_steps, samples)
        except ArithmeticError as error:
            error.samples = samples
            raise
        return samples

    def _run(self, until_time, max_steps, samples):
        """Take up to ``max_steps`` steps ending by ``until_time``; return how many."""
        try:
            return self._steps_to(until_time, max_steps, samples)
        except (OverflowError, ValueError, ZeroDivisionError) as error:
            # math.sin(inf) and the like: the state has left the finite numbers.
            raise self._blown_up(f'a step failed ({error})') from None

    def _steps_to(self, until_time, max_steps, samples):
        step = self._step
        forced_step = self._forced_step
        dt = self.dt
        slack = 1e-9 * dt
        taken = 0
        ghosts = self._ghosts
        commands = self.commands
        actuator = self._actuator
        while taken < max_steps and self._epoch_time + (self._steps + 1) * dt <= \
                until_time + slack:
            if not self._forced and ghosts is None and self._knocker is None:
                # Free steps up to the next sample in one tight loop, when they all end in
                # time (the time test is monotone in the steps): the per-step loop's steps
                # and stamps, without its bookkeeping (a twentieth of a free RK4 step).
                n = min(max_steps - taken, max(1, self._next_sample_step - self._steps))
                if n > 1 and self._epoch_time + (self._steps + n) * dt <= until_time + slack:
                    self._free_steps(step, n)
                    taken += n
                    if self._steps >= self._next_sample_step:
                        self._take_sample(samples)
                    continue
            before = self.state
            forced = self._forced
            pushed = self._knocker is not None and self._knock_step(before)
            if pushed:
                forced = True
                tau = pushed
                if actuator is not None:
                    tau = actuator.apply(tau, self._epoch_time - self._episode_start
                                         + self._steps * dt)
                self.state, done = forced_step(before, *tau)
                self._applied = tau
            elif forced:
                tau = commands.tau
                if actuator is not None:
                    # Time since the episode began: whole steps, exactly, after a reset.
                    tau = actuator.apply(tau, self._epoch_time - self._episode_start
                                         + self._steps * dt)
                self.state, done = forced_step(before, *tau)
                self._applied = tau
            else:
                self.state = step(before)
                self._applied = NO_EFFORT
            if ghosts is not None:
                # The same step as this pendulum's, forced with its torque or free; if it
                # fails, neither has moved, so the ghosts never fall out of step.
                try:
                    if forced:
                        ghosts.step(*tau)
                    else:
                        ghosts.step()
                except physics.ConvergenceError:
                    self.state = before
                    raise
            self._steps += 1
            if forced:
                self.work += done
                # Lapse before a sample is taken, so the sample tells the torque to come.
                if self._epoch_time + self._steps * dt >= commands.lapses_at - slack:
                    commands.lapse()
                    self._update_forced()
            taken += 1
            if self._steps >= self._next_sample_step:
                self._take_sample(samples)
        return taken

    def _free_steps(self, step, n):
        """Take ``n`` free steps (no torque, no loss, no ghost, no knock) in one loop."""
        state = self.state
        done = 0
        try:
            for done in range(n):
                state = step(state)
        except BaseException:
            # As in the per-step loop: the state before the failing step, steps counted.
            self.state = state
            self._steps += done
            if done:
                self._applied = NO_EFFORT
            raise
        self.state = state
        self._steps += n
        self._applied = NO_EFFORT

    def _take_sample(self, samples):
        """At a sample step: check the state, remember it as sound, append its sample."""
        self._samples_in_epoch += 1
        self._next_sample_step = self._due_step(self._samples_in_epoch + 1)
        sample = self.sample()
        problem = self._problem(sample)
        if problem is not None:
            raise self._blown_up(problem)
        self._mark_good()
        samples.append(sample)

    def _knock_step(self, state):
        """Return the knock's torques (N m, clamped) for the step from ``state``, or None."""
        knocker = self._knocker
        omega = physics.momentum_to_omega(state, self.params)
        pushed = knocker.torques(hardware.to_joint(state[0], state[1], *omega))
        if pushed is None:
            if not knocker.pending and not knocker.knocking:
                self._knocker = None  # done: the next knock starts a PID afresh
            return None
        limit = self.knock_effort
        return clamp(pushed, (limit, limit)).tau

    def knock(self, q1, q2, at=-math.inf):
        """
        Knock the pendulum towards the joint angles (q1, q2), rad (q2 relative to link 1).

        From the first step at or after ``at`` s since the episode began (the last reset,
        as the perturbations' times; -inf: the next step) a PID with gravity compensation
        drives both joints there for ``knock_length`` s, up to ``knock_effort`` N m each,
        whatever the commands (:mod:`~dpend_ros.core.simulation.knocks`); knocks queue in
        the order given. A reset forgets them.
        """
        knock = knocks.Knock(float(q1), float(q2), float(at))
        if self._knocker is None:
            self._knocker = knocks.Knocker(self.params, self.dt,
                                           t0=self.time - self._episode_start,
                                           effort=self.knock_effort,
                                           length=self.knock_length)
        self._knocker.add(knock)

    @property
    def knocking(self):
        """Return True while a knock drives the pendulum."""
        return self._knocker is not None and self._knocker.knocking

    def _problem(self, sample):
        """Return what makes ``sample`` unfit to publish, or None when it is sound."""
        if not (all(map(math.isfinite, sample.state)) and math.isfinite(sample.hamiltonian)
                and math.isfinite(self.work)):
            return 'the state is no longer finite'
        if self._ghosts is not None and not np.isfinite(self._ghosts.states).all():
            return "a ghost's state is no longer finite"
        error = sample.hamiltonian - self.h0 - self.work
        scale = max(1.0, abs(self.h0), abs(self.work), self._energy_scale)
        if abs(error) > scale:
            return (f'the energy balance is lost: H - H0 - W = {error:.3g} J, beyond the '
                    f'energy scale of {scale:.3g} J')
        return None

    def _mark_good(self):
        """Remember the current state as sound: a blow-up returns to it."""
        ghosts = None if self._ghosts is None else self._ghosts.states
        actuator = None if self._actuator is None else self._actuator.snapshot()
        self._good = (self.state, self.work, self._epoch_time, self._steps,
                      self._samples_in_epoch, self._next_sample_step, self._samples_made,
                      self._sampled_at, ghosts, actuator, self._applied)

    def _blown_up(self, problem):
        """Go back to the last sound state; return the BlowUpError that says why."""
        p = self.params
        phi1, phi2, p1, p2 = self.state
        t = self.time
        (self.state, self.work, self._epoch_time, self._steps, self._samples_in_epoch,
         self._next_sample_step, self._samples_made, self._sampled_at, ghosts, actuator,
         self._applied) = self._good
        if ghosts is not None:
            self._ghosts.set_states(ghosts)
        if actuator is not None:
            self._actuator.restore(actuator)
        return BlowUpError(
            f'{problem} at t = {t:.6g} s (phi1 = {phi1:.6g} rad, phi2 = {phi2:.6g} rad, '
            f'p1 = {p1:.6g}, p2 = {p2:.6g} kg m^2/s) with {self.integrator} at dt = '
            f'{self.dt!r} s, m1 = {p.m1!r} kg, m2 = {p.m2!r} kg, l1 = {p.l1!r} m, l2 = '
            f'{p.l2!r} m, g = {p.g!r} m/s^2: the step is too large for this motion. The '
            f'last sound state, at t = {self.time:.6g} s, is kept; set a smaller dt, or '
            'reset')

    def coarseness(self, sample):
        """Return the largest angle (rad) either rod turns in one step at ``sample``."""
        return max(abs(sample.omega[0]), abs(sample.omega[1])) * self.dt

    def set_effort(self, tau):
        """
        Apply the joint torques tau = (tau1, tau2), N m, from the next step on.

        They are clamped to max_effort and held until the next command, or for
        command_timeout s of simulated time. When the current state has been published
        already, with the torque in force then, the command waits one step, so that
        every sample tells the torque applied over the step that follows it.
        Returns the :class:`~dpend_ros.core.simulation.commands.Command`, which says whether the
        clamp changed it.
        """
        command = self.clamp(tau)
        if self.at_published_sample():
            self._pending = command
        else:
            self._take(command)
        return command

    def apply_effort(self, command):
        """
        Apply a :class:`~.commands.Command` from the current state (lockstep).

        Unlike :meth:`set_effort` there is no wait for a published state: in lockstep the
        command answers the sample at the current state and drives the period after it.
        """
        self._pending = None
        self._take(command)

    def _take(self, command):
        self.commands.take(command, self.time)
        self._update_forced()

    def hold_commands(self, forever):
        """Hold each command until the next one (lockstep), or honour command_timeout."""
        self.commands.hold_forever(forever)

    def set_max_effort(self, max_effort):
        """Change the torque limits (N m, >= 0); the torque in force is clamped again."""
        self.commands.set_max_effort(max_effort, self.time)
        if self._actuator is not None:
            self._actuator.set_limits(self.commands.max_effort)
        self._update_forced()

    def set_command_timeout(self, timeout):
        """Change how long (s of simulated time, 0 = forever) a command holds."""
        self.commands.set_command_timeout(timeout)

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
        self._mark_good()

    def set_integrator(self, name):
        """Switch the integrator by name (see :data:`physics.INTEGRATORS`)."""
        self.integrator = physics.check_integrator(name)
        self._build_steps()

    def set_sensor(self, noise=(0.0, 0.0, 0.0, 0.0), delay=0.0, seed=0):
        """
        Measure each sample with a :class:`~dpend_ros.core.simulation.hardware.Sensor`.

        :param noise: sigmas on (q1, q2, dq1, dq2), the encoders', in rad and rad/s
        :param delay: s, in whole sample periods (1 / publish_rate)
        :param seed: the noise's seed; episode k draws from seed + k, so that a run
            repeats exactly
        :raises ValueError: naming a bad value; the sensor in force stays
        """
        setting = (tuple(noise), delay, seed)
        sensor = hardware.episode_sensor(noise, delay, 1.0 / self.publish_rate, seed,
                                         self.episode)
        self._sensor_setting = setting
        self._sensor = None if sensor.ideal else sensor

    def set_actuator(self, response=1.0, noise=(0.0, 0.0), pulses=(), seed=0):
        """
        Apply the torques through a :class:`~.hardware.Actuator`, once a step.

        Each step, the command in force passes the first-order response
        u <- u_last + k (u - u_last), Gaussian noise, the clamp to max_effort, and then
        the perturbation pulses, whose times count from the episode's start. The
        samples' ``applied`` tell the result, and W its work.

        :param response: k in (0, 2]; 1 is ideal
        :param noise: sigmas (N m) on (tau1, tau2)
        :param pulses: :class:`~dpend_ros.core.simulation.hardware.Pulse` or flat groups of four
            (time s, width s, amplitude N m, joint 0 or 1)
        :param seed: the noise's seed; episode k draws from the stream (seed + k, 1),
            apart from the sensor's, so that a run repeats exactly
        :raises ValueError: naming a bad value; the actuator in force stays
        """
        actuator = hardware.episode_actuator(self.commands.max_effort, response, noise,
                                             pulses, seed, self.episode)
        self._actuator_setting = (response, tuple(noise), actuator.pulses, seed)
        self._actuator = None if actuator.ideal else actuator
        self._update_forced()
        self._mark_good()

    def _restart_actuator(self):
        if self._actuator is not None:
            self.set_actuator(*self._actuator_setting)

    def _restart_sensor(self):
        if self._sensor is not None:
            self.set_sensor(*self._sensor_setting)

    def set_initial(self, initial):
        """Store the :class:`InitialConditions` that the next reset starts from."""
        self.initial = initial

    def retime(self, dt, publish_rate):
        """Change the step dt (s) and publish_rate (samples per simulated second)."""
        dt = check_dt(dt)
        publish_rate = check_publish_rate(publish_rate, dt)
        t = self.time
        self._build_steps(dt)
        self.dt = dt
        self.publish_rate = publish_rate
        self._restart_sensor()  # its delay counts sample periods
        self._start_epoch(t)
        self._mark_good()

    def reset(self, initial=None):
        """
        Restart from ``initial`` (default: the stored one), keeping simulated time.

        Starts a new episode and returns its first sample, which the caller publishes.
        """
        if initial is not None:
            self.initial = initial
        self._start_from_initial()
        self.episode += 1
        self._restart_sensor()  # no history across a reset, and the episode's own noise
        self._applied = NO_EFFORT
        self._knocker = None
        self._episode_start = self.time
        self._restart_actuator()
        self._start_epoch(self.time)
        sample = self.sample()
        self._mark_good()
        return sample
