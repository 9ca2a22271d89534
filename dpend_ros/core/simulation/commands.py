"""
Joint torque commands: the clamp to max_effort, the hold and the timeout. ROS-free.

A command (tau1, tau2) in N m is clamped once, when it arrives, to +-max_effort (N m, a
limit of 0 makes a joint passive); the result says whether the clamp changed it, and that
is what a node warns about. The torques in force are then held, as a zero-order hold,
until the next command or for command_timeout s of simulated time, after which they
return to zero as turtlesim's velocity does (0 holds a command forever; lockstep holds
each until the next).
"""

import math
from typing import NamedTuple

from dpend_ros.core.validate import check_command_timeout, check_max_effort
import numpy as np

#: Joint torque limits (N m) when none are given.
DEFAULT_MAX_EFFORT = (10.0, 10.0)
#: Simulated time (s) a command holds without a new one; 0 holds it forever.
DEFAULT_COMMAND_TIMEOUT = 0.5
NO_EFFORT = (0.0, 0.0)


class Command(NamedTuple):
    """
    One command as received and as clamped.

    :param received: the torques asked for (tau1, tau2), N m
    :param tau: the torques to apply, clamped to ``limits``, N m
    :param limits: the max_effort (N m) it was clamped to
    """

    received: tuple
    tau: tuple
    limits: tuple

    @property
    def clamped(self):
        """Return True when the clamp changed the command."""
        return self.tau != self.received


def clamp(tau, limits):
    """Return the :class:`Command` of torques tau (N m) clamped to +-limits (N m)."""
    received = (float(tau[0]), float(tau[1]))
    clamped = tuple(min(limit, max(-limit, value)) for value, limit in zip(received, limits))
    return Command(received, clamped, tuple(limits))


def clamp_rows(tau, limits):
    """
    Return :func:`clamp`'s torques over rows: arrays (N,) tau1, tau2 in N m.

    The same min(limit, max(-limit, v)) for each element, with Python's choice between
    equal values (a -0.0 against a 0.0 limit), so that a row equals its scalar clamp.
    """
    out = []
    for values, limit in zip(tau, limits):
        low = np.where(values > -limit, values, -limit)
        out.append(np.where(low < limit, low, limit))
    return tuple(out)


class CommandHold:
    """The command in force, its clamp to max_effort and its timeout."""

    def __init__(self, max_effort=DEFAULT_MAX_EFFORT, command_timeout=DEFAULT_COMMAND_TIMEOUT):
        self.max_effort = check_max_effort(max_effort)
        self.command_timeout = check_command_timeout(command_timeout)
        #: The command in force, and the simulated time (s) it arrived at.
        self.command = clamp(NO_EFFORT, self.max_effort)
        self._since = 0.0
        self._forever = False
        #: Simulated time (s) at which the command in force lapses (inf: never).
        self.lapses_at = math.inf
        #: How many times a command has lapsed after command_timeout.
        self.timeouts = 0

    @property
    def tau(self):
        """Return the torques in force (N m)."""
        return self.command.tau

    def clamp(self, tau):
        """Return the :class:`Command` of tau (N m) under the limits in force."""
        return clamp(tau, self.max_effort)

    def take(self, command, now):
        """Put ``command`` (a :class:`Command`) in force from simulated time ``now`` (s)."""
        self.command = command
        self._since = now
        self._schedule()

    def lapse(self):
        """Drop a command that timed out: the torques return to zero."""
        self.timeouts += 1
        self.command = clamp(NO_EFFORT, self.max_effort)
        self.lapses_at = math.inf

    def hold_forever(self, forever):
        """Hold each command until the next one (lockstep), or honour command_timeout."""
        self._forever = bool(forever)
        self._schedule()

    def set_max_effort(self, max_effort, now):
        """Change the limits (N m); the command in force is clamped again from its request."""
        self.max_effort = check_max_effort(max_effort)
        if now >= self.lapses_at:
            self.lapse()  # the free path does not watch a command clamped to zero
        self.command = clamp(self.command.received, self.max_effort)

    def set_command_timeout(self, timeout):
        """Change how long (s of simulated time, 0 = forever) a command holds."""
        self.command_timeout = check_command_timeout(timeout)
        self._schedule()

    def _schedule(self):
        timeout = self.command_timeout
        held = (not self._forever and timeout > 0.0
                and self.command.received != NO_EFFORT)
        self.lapses_at = self._since + timeout if held else math.inf
