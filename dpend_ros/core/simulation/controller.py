"""
What a simulation asks of a controller: the interface that the protocols run.

A controller answers each measured sample with joint torques. The protocols
(:mod:`dpend_ros.core.benchmark`) and the envs run any object of this shape and know no
controller by name; the shipped ones (:mod:`dpend_ros.core.control`) have it, and
:mod:`dpend_ros.core.entries` builds them for a protocol. These classes only describe
the shape (``typing.Protocol``): nothing needs to derive from them.

Units: absolute angles phi1, phi2 in rad, angular velocities omega1, omega2 in rad/s,
torques tau1, tau2 in N m.
"""

from typing import Protocol


class RowLaw(Protocol):
    """A controller's law over N rows at once (the batched battery's)."""

    def torques(self, phi1, phi2, omega1, omega2):
        """Return (tau1, tau2), arrays (N,) in N m, for arrays (N,) of rad and rad/s."""


class Controller(Protocol):
    """
    A controller of one pendulum, one control period a call.

    ``reset`` starts it with no past (a run's start); ``batch`` is optional: a controller
    that offers it runs in the batched battery
    (:func:`dpend_ros.core.benchmark.battery.run_batch`), each row as a fresh copy of it.
    """

    def torques(self, phi1, phi2, omega1, omega2):
        """Return (tau1, tau2) in N m for the measured state (rad, rad/s)."""

    def reset(self):
        """Forget the past: the next call is a run's first."""

    def batch(self, n):
        """Return a :class:`RowLaw` over ``n`` rows, each starting as this controller."""
