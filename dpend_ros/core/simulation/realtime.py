"""
The real-time loop: a :class:`~dpend_ros.core.simulation.simulation.Simulation` paced to wall time.

ROS-free: the node hands in a ``publish(sample)`` and a ``log(level, text)`` function.
:class:`RealTimeLoop` owns the simulation, and its thread is the only one that touches
it. Anything else (a parameter change, a reset, a command) is passed to that thread with
:meth:`RealTimeLoop.call` and runs there, between two steps, so no lock is needed and
nothing waits on an executor's timer. The loop also holds the lockstep gate: in lockstep
it stops at each published sample until one command releases the period to the next.
Times are in s: wall time from ``clock``, simulated time from the simulation.
"""

import collections
from concurrent.futures import Future
import logging
import math
import queue
import threading
import time
from typing import NamedTuple

from dpend_ros.core.model import physics
from dpend_ros.core.simulation.config import (
    ACTUATOR_NAMES, DEFAULT_LOCKSTEP_TIMEOUT, SENSOR_NAMES, TIMING_NAMES
)
from dpend_ros.core.simulation.simulation import COARSE_STEP, Simulation
from dpend_ros.core.validate import check_lockstep_timeout, check_real_time_factor

#: Wall time (s) the thread steps in one go before it looks for calls, so that parameter
#: sets and resets are served promptly even at real_time_factor 0.
BUDGET = 0.005
#: Steps between two looks at the wall clock.
CHUNK_STEPS = 50
#: A backlog longer than this (s of wall time) means the machine is not keeping up; a
#: shorter stall (this VM shows 100 ms ones under load) is caught up without a word.
LAG_WARNING = 0.25
#: A backlog longer than this (s of wall time) is dropped rather than caught up in a burst.
MAX_LAG = 0.5
#: Period (s) of the status line and of the can't-keep-up warning.
STATUS_PERIOD = 5.0
#: Commands that may wait in lockstep, each for a period of its own. One controller
#: answers each sample with one command, so a longer queue means a second publisher; its
#: oldest commands are dropped rather than delaying every answer for good.
LOCKSTEP_QUEUE = 4
#: Period (s) of the health report (/diagnostics).
HEALTH_PERIOD = 1.0
#: Wall time (s) between two warnings that dt is coarse for the motion.
COARSE_WARNING_PERIOD = 10.0
#: Least wall time (s) between two warnings about clamped commands.
CLAMP_WARNING_PERIOD = 2.0


class Health(NamedTuple):
    """
    How the loop did over the last HEALTH_PERIOD: what /diagnostics reports.

    :param level: 'OK', 'WARN' or 'ERROR'
    :param message: why, in a few words
    :param real_time_factor: achieved simulated s per wall s over the period
    :param requested: the real_time_factor asked for (0: as fast as possible)
    :param jitter_us: the wake-ups' lateness against their deadlines, (mean, p50, p99,
        max) in microseconds, or None when the loop slept to no deadline
    :param missed: samples published more than one period after their due wall time, in
        the period, and in all
    :param energy_error: H - H0 - W (J) at the end of the period
    :param clamps: commands the clamp changed, in all
    :param timeouts: commands that lapsed after command_timeout, in all
    :param lockstep_waits: periods that lockstep waited for their command, in all
    :param dropped: lockstep commands dropped from a full queue, in all
    :param queued: lockstep commands waiting for a period of their own, now
    :param sim_time: simulated time (s) at the end of the period
    """

    level: str
    message: str
    real_time_factor: float
    requested: float
    jitter_us: tuple
    missed: tuple
    energy_error: float
    clamps: int
    timeouts: int
    lockstep_waits: int
    dropped: int
    queued: int
    sim_time: float


def _summary(values):
    """Return (mean, p50, p99, max) of ``values`` (nearest-rank percentiles)."""
    ordered = sorted(values)
    n = len(ordered)
    return (sum(ordered) / n, ordered[(n - 1) // 2],
            ordered[min(n - 1, math.ceil(0.99 * n) - 1)], ordered[-1])


class Pacer:
    """
    Map wall-clock time to the simulated time that real_time_factor asks for.

    Anchored at a (wall, sim) pair, the target is ``sim0 + (wall - wall0) * factor``: it is
    computed from the anchor, not accumulated per wake-up, so that sleep jitter cannot make
    the simulation drift.
    """

    def __init__(self, real_time_factor, wall, sim_time):
        self.real_time_factor = check_real_time_factor(real_time_factor)
        self.anchor(wall, sim_time)

    def anchor(self, wall, sim_time):
        """Start counting from wall time ``wall`` (s) at simulated time ``sim_time`` (s)."""
        self._wall0 = wall
        self._sim0 = sim_time

    def target(self, wall):
        """Return the simulated time (s) due at wall time ``wall`` (s); inf when unpaced."""
        if self.real_time_factor == 0.0:
            return math.inf
        return self._sim0 + (wall - self._wall0) * self.real_time_factor

    def wall_at(self, sim_time):
        """Return the wall time (s) at which simulated time ``sim_time`` (s) is due."""
        if self.real_time_factor == 0.0:
            return -math.inf
        return self._wall0 + (sim_time - self._sim0) / self.real_time_factor


class RealTimeLoop:
    """Step a simulation in a thread, on time, publishing each sample as it falls due."""

    @classmethod
    def from_config(cls, config, publish, log, clock=time.monotonic):
        """Build the simulation that a :class:`~.config.SimConfig` describes."""
        sim = Simulation(config.params, config.initial, config.dt, config.publish_rate,
                         config.integrator, config.max_effort, config.command_timeout)
        sim.set_ghosts(config.ghosts, config.ghost_offset)
        sim.set_sensor(*config.sensor)
        sim.set_actuator(*config.actuator)
        loop = cls(sim, config.real_time_factor, publish, log, clock)
        loop.set_lockstep(config.lockstep, config.lockstep_timeout)
        loop.set_paused(config.paused)
        return loop

    def __init__(self, sim, real_time_factor, publish, log, clock=time.monotonic):
        """
        Pace ``sim``, which the loop owns from now on.

        :param real_time_factor: simulated s per wall s, 0 for as fast as possible
        :param publish: ``publish(sample)``, called on the loop's thread
        :param log: ``log(level, text)`` with a :mod:`logging` level
        :param clock: wall time in s
        """
        self._sim = sim
        self._publish = publish
        self._log = log
        self._clock = clock
        now = clock()
        self.pacer = Pacer(real_time_factor, now, sim.time)
        self._window = (now, sim.time)
        self._next_status = now + STATUS_PERIOD
        self._last_warning = -math.inf
        self._timeouts_seen = sim.timeouts
        # _stalled: stopped by a failed step until a parameter changes; _paused: paused by
        # the user (the paused parameter).
        self._stalled = False
        self._stall_reason = ''
        self._paused = False
        # Lockstep: the commands not yet used (clamped as they came), the simulated time
        # stepping is released to, and since when (wall) the thread has waited for one.
        self._lockstep = False
        self.lockstep_timeout = DEFAULT_LOCKSTEP_TIMEOUT
        self._commands = collections.deque(maxlen=LOCKSTEP_QUEUE)
        self._release = sim.time
        self._waiting_since = None
        self._next_wait_log = math.inf
        self._calls = queue.SimpleQueue()
        # Held while a call is queued and while stop() drains the queue: no call is left
        # with a future that never completes.
        self._call_lock = threading.Lock()
        self._stopped = False
        # For /diagnostics: the counts, and this period's wake-up lateness (s).
        self._on_health = None
        self._next_health = now + HEALTH_PERIOD
        self._health_window = (now, sim.time)
        self._lateness = []
        self._missed = 0
        self._missed_total = 0
        self._clamps = 0
        self._lockstep_waits = 0
        self._dropped = 0
        self._last_coarse_warning = -math.inf
        self._last_clamp_warning = -math.inf
        # A plain lock as a binary semaphore: held while the thread sleeps on it, released
        # to wake it. An Event costs twice the CPU per wake-up here, at 100 wake-ups a second.
        self._wake = threading.Lock()
        self._wake.acquire()
        # Held by whichever thread steps or changes the simulation: the loop's, or the
        # caller of effort_inline.
        self._state_lock = threading.Lock()
        self._stopping = False
        self.error = None
        self._thread = threading.Thread(target=self._run, name='dpend_loop', daemon=True)

    def start(self, on_crash, on_health=None):
        """
        Publish sample 0 and start the thread; ``on_crash(error)`` runs in it on failure.

        ``on_health(health)`` gets a :class:`Health` every HEALTH_PERIOD s, in the thread.

        Sample 0 is the initial state: published first, it is the start of the run in
        phase_state's history, and in lockstep the first sample to be answered.
        """
        self._on_crash = on_crash
        self._on_health = on_health
        self._publish(self._sim.sample())
        if self._lockstep:
            self._release_at_next_sample()
        self._thread.start()

    def stop(self):
        """Stop the thread and wait for it; calls not yet run are cancelled."""
        self._stopping = True
        self._wake_up()
        if self._thread.is_alive():
            self._thread.join()
        with self._call_lock:
            self._stopped = True
            while not self._calls.empty():
                _function, future = self._calls.get()
                future.cancel()

    def call(self, function):
        """
        Run ``function()`` on the stepping thread, after it has caught up with now.

        Returns its Future; after :meth:`stop` the future is already cancelled.
        """
        future = Future()
        with self._call_lock:
            if self._stopped:
                future.cancel()
                return future
            self._calls.put((function, future))
        self._wake_up()
        return future

    def _wake_up(self):
        try:
            self._wake.release()
        except RuntimeError:
            pass  # already released: the thread will not sleep before it serves the call

    def set_lockstep(self, on, timeout=DEFAULT_LOCKSTEP_TIMEOUT):
        """
        Switch lockstep on or off; call it on the stepping thread (through :meth:`call`).

        In lockstep the simulation stops at each published sample until a command comes,
        applies it over the period to the next sample, and stops again: each command
        releases exactly one period. Switching on lets the period under way finish with
        the torque in force; switching off goes on from where it stands. Simulated time
        does not jump either way.
        """
        self.lockstep_timeout = check_lockstep_timeout(timeout)
        if bool(on) != self._lockstep:
            self._commands.clear()  # commands for the other mode answer no sample
        if on and not self._lockstep:
            self._release_at_next_sample()
        if not on and self._lockstep:
            self.restart_pacing()
        self._lockstep = bool(on)
        self._waiting_since = None
        self._sim.hold_commands(self._lockstep)

    @property
    def lockstep(self):
        """Return True while the simulation waits for a command at each sample."""
        return self._lockstep

    def _release_at_next_sample(self):
        # A state already published waits for its answer; otherwise the period under way
        # finishes first.
        sim = self._sim
        self._release = sim.time if sim.at_published_sample() else sim.next_sample_time()

    def reset(self):
        """
        Reset the simulation (on the stepping thread).

        Returns the episode's first sample and the initial conditions it started from.
        """
        sample = self._sim.reset()
        self._unstall()
        # Commands sent for the last episode answer none of this one's samples.
        self._commands.clear()
        if self._lockstep:
            self._release_at_next_sample()
        return sample, self._sim.initial

    def effort(self, tau):
        """
        Take an effort command (tau1, tau2) in N m; call it on the stepping thread.

        Outside lockstep it applies from the next step (Simulation.set_effort). In
        lockstep it is queued and released one period at a time. Either way it is
        clamped once, now; the :class:`~dpend_ros.core.simulation.commands.Command` returned says
        whether the clamp changed it, and a clamp is warned about (every 2 s at most).
        """
        if not self._lockstep:
            command = self._sim.set_effort(tau)
        else:
            command = self._sim.clamp(tau)
            if len(self._commands) == LOCKSTEP_QUEUE:
                self._dropped += 1
                if self._dropped == 1:
                    self._log(logging.WARNING, (
                        f'lockstep: {LOCKSTEP_QUEUE} effort commands are waiting for the '
                        'sim, so more than one node publishes on effort_commands; the '
                        'oldest are dropped (logged once, counted on /diagnostics)'))
            self._commands.append(command)
        if command.clamped:
            self._clamps += 1
            wall = self._clock()
            if wall - self._last_clamp_warning >= CLAMP_WARNING_PERIOD:
                self._last_clamp_warning = wall
                self._log(logging.WARNING, (
                    f'effort command {list(command.received)} N m clamped to '
                    f'{list(command.tau)} by max_effort {list(command.limits)} '
                    f'({self._clamps} clamped so far, counted on /diagnostics)'))
        return command

    def knock(self, q1, q2, at, effort, length):
        """
        Knock the pendulum (on the stepping thread): see Simulation.knock.

        :param q1: target shoulder angle (rad); ``q2`` the elbow's, relative (rad)
        :param at: simulated time of the knock (s; -inf: the next step)
        :param effort: the knock's torque limit on each joint (N m)
        :param length: how long the knock drives the pendulum at least (s)
        """
        self._sim.knock_effort = effort
        self._sim.knock_length = length
        self._sim.knock(q1, q2, at)

    def effort_inline(self, tau):
        """
        In lockstep, take ``tau`` and step its period now, on the caller's thread.

        This is the fast path of a lockstep period: when the simulation waits at a
        released sample with nothing queued (no command, no call), and the period is due
        now (real_time_factor 0, or the pacer is behind), the command is clamped and
        applied and the period stepped and published right here, with no hand-over to
        the loop's thread. Otherwise nothing happens, and None is returned: hand the
        command over with ``call(functools.partial(loop.effort, tau))``, which keeps
        its order behind what is queued. The trajectory is the same either way.

        :returns: the :class:`~dpend_ros.core.simulation.commands.Command` when stepped, else None
        """
        if not self._lockstep or not self._state_lock.acquire(blocking=False):
            return None
        try:
            if (not self._lockstep or self._stopping or self._stalled or self._paused
                    or self._commands or not self._calls.empty() or not self._at_release()
                    or self.pacer.target(self._clock()) < self._sim.next_sample_time()):
                return None
            command = self.effort(tau)
            if self._waiting_since is None:
                self._lockstep_waits += 1  # the sample waited for it, as on the thread
            self._advance()
            return command
        finally:
            self._state_lock.release()

    def queued(self):
        """Return how many lockstep commands wait for a period of their own."""
        return len(self._commands)

    def configure(self, config, changed):
        """
        Apply the values of a :class:`~.config.SimConfig` named in ``changed``.

        Call it on the stepping thread (through :meth:`call`); everything applies from the
        next step on, in an order that keeps each change's meaning (the schedule last).
        """
        sim = self._sim
        if changed & set(physics.PARAM_NAMES):
            sim.set_params(config.params)
        if 'integrator' in changed:
            sim.set_integrator(config.integrator)
        sim.set_initial(config.initial)
        if 'max_effort' in changed:
            sim.set_max_effort(config.max_effort)
            # Queued commands were clamped to the old limits: clamp their requests anew.
            self._commands = collections.deque(
                sim.clamp(c.received) for c in self._commands)
        if 'command_timeout' in changed:
            sim.set_command_timeout(config.command_timeout)
        if changed & {'ghosts', 'ghost_offset'}:
            sim.set_ghosts(config.ghosts, config.ghost_offset)
        if changed & {'lockstep', 'lockstep_timeout'}:
            self.set_lockstep(config.lockstep, config.lockstep_timeout)
        if 'paused' in changed:
            self.set_paused(config.paused)
        if changed & {'dt', 'publish_rate'}:
            sim.retime(config.dt, config.publish_rate)
        if changed & set(SENSOR_NAMES):
            sim.set_sensor(*config.sensor)
        if changed & set(ACTUATOR_NAMES):
            sim.set_actuator(*config.actuator)
        if changed & set(TIMING_NAMES):
            self.set_real_time_factor(config.real_time_factor)
        self._unstall()

    def set_paused(self, on):
        """
        Freeze or resume simulated time and publishing; call it on the stepping thread.

        Resuming counts real time afresh from now, so the pacer does not catch up the
        pause in a burst. Calls (parameter sets, resets) are still served while paused.
        """
        on = bool(on)
        if on == self._paused:
            return
        self._paused = on
        if not on:
            self.restart_pacing()

    @property
    def paused(self):
        """Return True while the user holds the simulation (the paused parameter)."""
        return self._paused

    def set_real_time_factor(self, value):
        """Change real_time_factor (0 = as fast as possible), counting afresh from now."""
        self.pacer.real_time_factor = check_real_time_factor(value)
        self.restart_pacing()

    def restart_pacing(self):
        """Count real time afresh from now (after a reset or a change of timing)."""
        if self._lockstep and self._sim.time < self._release:
            self._release_at_next_sample()  # the schedule may have changed (dt, rate)
        now = self._clock()
        self.pacer.anchor(now, self._sim.time)
        self._window = (now, self._sim.time)
        self._health_window = (now, self._sim.time)
        self._stalled = False

    def achieved(self, wall):
        """Return the real-time factor achieved since the last status line."""
        wall0, sim0 = self._window
        return (self._sim.time - sim0) / (wall - wall0) if wall > wall0 else 0.0

    # The thread ---------------------------------------------------------------------

    def _run(self):
        try:
            while not self._stopping:
                # The state lock: the thread holds it whenever it touches the simulation,
                # so that effort_inline can step a lockstep period on another thread.
                with self._state_lock:
                    self._advance()
                    self._serve_calls()
                    self._report()
                    self._report_health()
                    due, deadline = self._next_wake()
                self._sleep(due, deadline)
        except Exception as error:  # a bug: say so, and let the node shut down
            self.error = error
            self._on_crash(error)

    def _serve_calls(self):
        while not self._calls.empty():
            function, future = self._calls.get()
            if future.set_running_or_notify_cancel():
                try:
                    future.set_result(function())
                except Exception as error:
                    future.set_exception(error)

    def _unstall(self):
        """Try stepping again after a failure: a parameter or a reset may have fixed it."""
        if self._stalled:
            self.restart_pacing()

    def _at_release(self):
        """Return True when lockstep has stepped the simulation as far as it was released."""
        return self._lockstep and self._sim.time >= self._release - 1e-9 * self._sim.dt

    def _take_lockstep_command(self, wall):
        """At a released sample, use the next command for the period that follows."""
        sim = self._sim
        if not self._at_release():
            return
        if not self._commands:
            if self._waiting_since is None:
                self._waiting_since = wall
                self._lockstep_waits += 1
                self._next_wait_log = wall + self.lockstep_timeout
            elif wall >= self._next_wait_log:
                self._next_wait_log = wall + max(self.lockstep_timeout, STATUS_PERIOD)
                self._log(logging.WARNING, (
                    f'lockstep: waiting for effort_commands at t = {sim.time:.3f} s '
                    f'({wall - self._waiting_since:.1f} s so far); no torque is guessed'))
            return
        sim.apply_effort(self._commands.popleft())
        self._release = sim.next_sample_time()
        self._waiting_since = None
        # The controller set the pace while the sim waited: count real time from now, so
        # that this period is not run faster than real time to catch up.
        if self.pacer.target(wall) > sim.time:
            self.pacer.anchor(wall, sim.time)

    def _advance(self):
        if self._stalled or self._paused:
            return
        wall = self._clock()
        target = self.pacer.target(wall)
        if self._lockstep:
            self._take_lockstep_command(wall)
            target = min(target, self._release)
        elif math.isfinite(target) and self._behind(target, wall):
            target = self._sim.time
        deadline = wall + BUDGET
        paced = math.isfinite(self.pacer.target(wall)) and not self._lockstep
        period = 1.0 / self._sim.publish_rate
        last = None
        try:
            while True:
                for sample in self._sim.advance(target, CHUNK_STEPS):
                    self._publish(sample)
                    last = sample
                    if paced and self._clock() - self.pacer.wall_at(sample.t) > period:
                        self._missed += 1
                if self._sim.time + self._sim.dt > target or self._clock() > deadline:
                    break
        except ArithmeticError as error:
            # A step that did not converge, or a state that blew up: the last sound state
            # is kept, and nothing unsound is published. Wait for the user to change it.
            for sample in getattr(error, 'samples', ()):
                self._publish(sample)
                last = sample
            self._stalled = True
            self._stall_reason = str(error)
            self._log(logging.ERROR, f'{error}; the simulation is paused until a parameter '
                      'changes or a reset')
        if last is not None:
            self._watch_coarseness(last, wall)
        self._watch_timeouts()

    def _watch_coarseness(self, sample, wall):
        """Warn, now and then, when dt is large for the motion (before it blows up)."""
        turn = self._sim.coarseness(sample)
        if turn > COARSE_STEP and wall - self._last_coarse_warning >= COARSE_WARNING_PERIOD:
            self._last_coarse_warning = wall
            self._log(logging.WARNING, (
                f'dt = {self._sim.dt!r} s is large for this motion: a rod turns '
                f'{turn:.2f} rad in one step at t = {sample.t:.3f} s (more than '
                f'{COARSE_STEP} rad loses accuracy); set a smaller dt'))

    def _watch_timeouts(self):
        timeouts = self._sim.timeouts
        if timeouts != self._timeouts_seen:
            if self._timeouts_seen == 0:
                # The documented behaviour (as turtlesim's), not a problem: INFO.
                self._log(logging.INFO, (
                    f'no effort command for {self._sim.command_timeout} s of simulated time: '
                    'the torques are back to zero (logged once; later timeouts are counted '
                    'in the status line)'))
            self._timeouts_seen = timeouts

    def _behind(self, target, wall):
        """Warn when past due; drop a backlog too long to catch up (return True then)."""
        rtf = self.pacer.real_time_factor
        lag = (target - self._sim.next_sample_time()) / rtf
        if lag <= LAG_WARNING:
            return False
        if wall - self._last_warning >= STATUS_PERIOD:
            self._last_warning = wall
            self._log(logging.WARNING, f'cannot keep up: achieved real-time factor '
                      f'{self.achieved(wall):.3f} of {rtf} requested, {lag:.3f} s behind')
        if lag <= MAX_LAG:
            return False
        # Catching up a long stall in one burst would publish a flood of samples.
        self.pacer.anchor(wall, self._sim.time)
        return True

    def _report(self):
        wall = self._clock()
        if wall < self._next_status:
            return
        sim = self._sim
        timeouts = f', {sim.timeouts} command timeouts' if sim.timeouts else ''
        pace = 'paused' if self._paused else f'real-time factor {self.achieved(wall):.3f}'
        self._log(logging.INFO,
                  f'sim time {sim.time:.3f} s, {pace}, '
                  f'H - H0 - W = {sim.energy_error() + 0.0:.3e} J, '
                  f'input power {sim.input_power() + 0.0:.3e} W '
                  f'(episode {sim.episode}{timeouts})')
        self._window = (wall, sim.time)
        self._next_status = wall + STATUS_PERIOD

    def _report_health(self):
        """Every HEALTH_PERIOD, hand a :class:`Health` to ``on_health``, and start anew."""
        wall = self._clock()
        if wall < self._next_health:
            return
        self._missed_total += self._missed
        if self._on_health is not None:
            self._on_health(self._health(wall))
        self._health_window = (wall, self._sim.time)
        self._lateness = []
        self._missed = 0
        self._next_health = wall + HEALTH_PERIOD

    def _health(self, wall):
        """Return the :class:`Health` of the period that ends at wall time ``wall``."""
        sim = self._sim
        wall0, sim0 = self._health_window
        achieved = (sim.time - sim0) / (wall - wall0) if wall > wall0 else 0.0
        requested = self.pacer.real_time_factor
        missed = self._missed
        jitter = (tuple(round(v * 1e6, 1) for v in _summary(self._lateness))
                  if self._lateness else None)
        waiting = self._waiting_since is not None and wall - self._waiting_since >= \
            self.lockstep_timeout
        if self._stalled:
            level, message = 'ERROR', 'stopped: ' + self._stall_reason.split(':')[0]
        elif self._paused:
            level, message = 'OK', 'paused'
        elif waiting:
            level, message = 'WARN', (f'lockstep: waiting {wall - self._waiting_since:.1f} s '
                                      'for effort_commands')
        elif self._lockstep:
            level, message = 'OK', 'lockstep'
        elif missed:
            level, message = 'WARN', f'{missed} sample(s) published late by over a period'
        elif requested > 0.0 and achieved < 0.9 * requested:
            level, message = 'WARN', (f'real-time factor {achieved:.3f} of {requested:g} '
                                      'requested')
        else:
            level, message = 'OK', 'running'
        return Health(
            level, message, achieved, requested, jitter, (missed, self._missed_total),
            sim.energy_error(), self._clamps, sim.timeouts, self._lockstep_waits,
            self._dropped, len(self._commands), sim.time)

    def _next_wake(self):
        """Return (due, deadline): when to wake (wall s), and the sample's own deadline."""
        if self._at_release() and self._commands:
            return -math.inf, None  # a command is here for the period to come
        wake_for_health = self._next_health
        deadline = None
        if self._stalled or self._paused:
            due = min(self._next_status, wake_for_health)
        elif self._at_release():
            due = min(self._next_wait_log, self._next_status, wake_for_health)
        else:
            deadline = self.pacer.wall_at(self._sim.next_sample_time())
            due = min(deadline, self._next_status, wake_for_health)
        return due, deadline

    def _sleep(self, due, deadline):
        wall = self._clock()
        if due > wall:
            # Returns early, holding the lock again, when a call or stop() releases it.
            woken = self._wake.acquire(timeout=due - wall)
            if not woken and deadline is not None and due == deadline:
                # How late the thread woke for its sample: the jitter on /diagnostics.
                self._lateness.append(max(0.0, self._clock() - deadline))
