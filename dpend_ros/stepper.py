"""
Real-time pacing of a :class:`~dpend_ros.simulation.Simulation` in a thread of its own.

ROS-free: the node hands in a ``publish(sample)`` and a ``log(level, text)`` function.
The stepping thread is the only one that touches the simulation. Anything else (a
parameter change, a reset) is passed to it with :meth:`Stepper.call` and runs there,
between two steps, so no lock is needed and nothing waits on an executor's timer.
"""

import collections
from concurrent.futures import Future
import logging
import math
import queue
import threading
import time

from dpend_ros import physics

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
#: Wall time (s) without a command, in lockstep, before "waiting for effort_commands".
DEFAULT_LOCKSTEP_TIMEOUT = 1.0


def check_lockstep_timeout(value):
    """Return lockstep_timeout (s of wall time) as a float if finite and > 0."""
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f'lockstep_timeout must be a finite number > 0 s, got {value!r}')
    return float(value)


def check_real_time_factor(value):
    """Return real_time_factor as a float if finite and >= 0 (0 = as fast as possible)."""
    if not (math.isfinite(value) and value >= 0.0):
        raise ValueError(f'real_time_factor must be a finite number >= 0, got {value!r}')
    return float(value)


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


class Stepper:
    """Step ``sim`` in a thread, on time, publishing each sample as it falls due."""

    def __init__(self, sim, real_time_factor, publish, log, clock=time.monotonic):
        self.sim = sim
        self._publish = publish
        self._log = log
        self._clock = clock
        now = clock()
        self.pacer = Pacer(real_time_factor, now, sim.time)
        self._window = (now, sim.time)
        self._next_status = now + STATUS_PERIOD
        self._last_warning = -math.inf
        self._timeouts_seen = sim.timeouts
        # _paused: stopped by a failed step until a parameter changes; _held: paused by the
        # user (the paused parameter).
        self._paused = False
        self._held = False
        # Lockstep: the commands not yet used, the simulated time stepping is released to,
        # and since when (wall) the thread has waited for a command.
        self._lockstep = False
        self.lockstep_timeout = DEFAULT_LOCKSTEP_TIMEOUT
        self._commands = collections.deque()
        self._release = sim.time
        self._waiting_since = None
        self._next_wait_log = math.inf
        self._calls = queue.SimpleQueue()
        # A plain lock as a binary semaphore: held while the thread sleeps on it, released
        # to wake it. An Event costs twice the CPU per wake-up here, at 100 wake-ups a second.
        self._wake = threading.Lock()
        self._wake.acquire()
        self._stopping = False
        self.error = None
        self._thread = threading.Thread(target=self._run, name='dpend_stepper', daemon=True)

    def start(self, on_crash):
        """
        Publish sample 0 and start the thread; ``on_crash(error)`` runs in it on failure.

        Sample 0 is the initial state: published first, it is the start of the run in
        phase_state's history, and in lockstep the first sample to be answered.
        """
        self._on_crash = on_crash
        self._publish(self.sim.sample())
        if self._lockstep:
            self._release_at_next_sample()
        self._thread.start()

    def stop(self):
        """Stop the thread and wait for it; calls not yet run are cancelled."""
        self._stopping = True
        self._wake_up()
        if self._thread.is_alive():
            self._thread.join()
        while not self._calls.empty():
            _function, future = self._calls.get()
            future.cancel()

    def call(self, function):
        """Run ``function()`` on the stepping thread, after it has caught up with now."""
        future = Future()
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
        if on and not self._lockstep:
            self._commands.clear()
            self._release_at_next_sample()
        if not on and self._lockstep:
            self.restart_pacing()
        self._lockstep = bool(on)
        self._waiting_since = None
        self.sim.hold_commands(self._lockstep)

    @property
    def lockstep(self):
        """Return True while the simulation waits for a command at each sample."""
        return self._lockstep

    def _release_at_next_sample(self):
        # A state already published waits for its answer; otherwise the period under way
        # finishes first.
        sim = self.sim
        self._release = sim.time if sim.at_published_sample() else sim.next_sample_time()

    def reset(self):
        """Reset the simulation (on the stepping thread); return the episode's first sample."""
        sample = self.sim.reset()
        if self._lockstep:
            self._release_at_next_sample()
        return sample

    def effort(self, tau):
        """
        Take an effort command (tau1, tau2) in N m; call it on the stepping thread.

        Outside lockstep it applies from the next step (Simulation.set_effort). In
        lockstep it is queued and released one period at a time.
        """
        if self._lockstep:
            self._commands.append(tau)
        else:
            self.sim.set_effort(tau)

    def set_paused(self, on):
        """
        Freeze or resume simulated time and publishing; call it on the stepping thread.

        Resuming counts real time afresh from now, so the pacer does not catch up the
        pause in a burst. Calls (parameter sets, resets) are still served while paused.
        """
        on = bool(on)
        if on == self._held:
            return
        self._held = on
        if not on:
            self.restart_pacing()

    @property
    def paused(self):
        """Return True while the user holds the simulation (the paused parameter)."""
        return self._held

    def set_real_time_factor(self, value):
        """Change real_time_factor (0 = as fast as possible), counting afresh from now."""
        self.pacer.real_time_factor = check_real_time_factor(value)
        self.restart_pacing()

    def restart_pacing(self):
        """Count real time afresh from now (after a reset or a change of timing)."""
        if self._lockstep and self.sim.time < self._release:
            self._release_at_next_sample()  # the schedule may have changed (dt, rate)
        now = self._clock()
        self.pacer.anchor(now, self.sim.time)
        self._window = (now, self.sim.time)
        self._paused = False

    def achieved(self, wall):
        """Return the real-time factor achieved since the last status line."""
        wall0, sim0 = self._window
        return (self.sim.time - sim0) / (wall - wall0) if wall > wall0 else 0.0

    # The thread ---------------------------------------------------------------------

    def _run(self):
        try:
            while not self._stopping:
                self._advance()
                self._serve_calls()
                self._report()
                self._sleep()
        except Exception as error:  # a bug: say so, and let the node shut down
            self.error = error
            self._on_crash(error)

    def _serve_calls(self):
        served = False
        while not self._calls.empty():
            function, future = self._calls.get()
            served = True
            if future.set_running_or_notify_cancel():
                try:
                    future.set_result(function())
                except Exception as error:
                    future.set_exception(error)
        if served and self._paused and not self._held:
            # The call may have fixed what stopped the integrator (dt, the integrator).
            self.restart_pacing()

    def _at_release(self):
        """Return True when lockstep has stepped the simulation as far as it was released."""
        return self._lockstep and self.sim.time >= self._release - 1e-9 * self.sim.dt

    def _take_lockstep_command(self, wall):
        """At a released sample, use the next command for the period that follows."""
        sim = self.sim
        if not self._at_release():
            return
        if not self._commands:
            if self._waiting_since is None:
                self._waiting_since = wall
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
        if self._paused or self._held:
            return
        wall = self._clock()
        target = self.pacer.target(wall)
        if self._lockstep:
            self._take_lockstep_command(wall)
            target = min(target, self._release)
        elif math.isfinite(target) and self._behind(target, wall):
            target = self.sim.time
        deadline = wall + BUDGET
        try:
            while True:
                for sample in self.sim.advance(target, CHUNK_STEPS):
                    self._publish(sample)
                if self.sim.time + self.sim.dt > target or self._clock() > deadline:
                    break
        except physics.ConvergenceError as error:
            # Keep the last good state and wait for the user to lower dt.
            self._paused = True
            self._log(logging.ERROR, f'{error}; the simulation is paused until a parameter '
                      'changes')
        self._watch_timeouts()

    def _watch_timeouts(self):
        timeouts = self.sim.timeouts
        if timeouts != self._timeouts_seen:
            if self._timeouts_seen == 0:
                self._log(logging.WARNING, (
                    f'no effort command for {self.sim.command_timeout} s of simulated time: '
                    'the torques are back to zero (logged once; later timeouts are counted '
                    'in the status line)'))
            self._timeouts_seen = timeouts

    def _behind(self, target, wall):
        """Warn when past due; drop a backlog too long to catch up (return True then)."""
        rtf = self.pacer.real_time_factor
        lag = (target - self.sim.next_sample_time()) / rtf
        if lag <= LAG_WARNING:
            return False
        if wall - self._last_warning >= STATUS_PERIOD:
            self._last_warning = wall
            self._log(logging.WARNING, f'cannot keep up: achieved real-time factor '
                      f'{self.achieved(wall):.3f} of {rtf} requested, {lag:.3f} s behind')
        if lag <= MAX_LAG:
            return False
        # Catching up a long stall in one burst would publish a flood of samples.
        self.pacer.anchor(wall, self.sim.time)
        return True

    def _report(self):
        wall = self._clock()
        if wall < self._next_status:
            return
        sim = self.sim
        timeouts = f', {sim.timeouts} command timeouts' if sim.timeouts else ''
        pace = 'paused' if self._held else f'real-time factor {self.achieved(wall):.3f}'
        self._log(logging.INFO,
                  f'sim time {sim.time:.3f} s, {pace}, '
                  f'H - H0 - W = {sim.energy_error():.3e} J, '
                  f'input power {sim.input_power():.3e} W (episode {sim.episode}{timeouts})')
        self._window = (wall, sim.time)
        self._next_status = wall + STATUS_PERIOD

    def _sleep(self):
        wall = self._clock()
        if self._at_release() and self._commands:
            return  # a command is here for the period to come
        if self._paused or self._held:
            due = self._next_status
        elif self._at_release():
            due = min(self._next_wait_log, self._next_status)
        else:
            due = min(self.pacer.wall_at(self.sim.next_sample_time()), self._next_status)
        if due > wall:
            # Returns early, holding the lock again, when a call or stop() releases it.
            self._wake.acquire(timeout=due - wall)
