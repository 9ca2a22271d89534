"""
Knocks: the pendulum driven to a target for a moment, as RealAIGym simulation v3 does.

The v3 protocol (the dfki double_pendulum project's leaderboard/{robot}/simulation_v3/,
its controller/global_policy_testing_controller.py, GlobalPolicyTestingControllerV2)
knocks the pendulum to random states while a controller tries to keep it up: from each
knock's time, a PID with gravity compensation drives both joints to the knock's target,
for at least ``length`` s, and the controller under test is in charge in between.
:class:`Knocker` is that schedule and that PID as a state machine of one run, called
once a control step; the sim's ``knock`` topic and the v3 benchmark both use it, so the
two give the same torques bit for bit. Nothing here is their code: the rules and numbers
are theirs, with their source named.

The rules, as theirs:

- a knock starts at the first step whose time is at or after the next scheduled time
  (or at once, on a limit violation: the state beyond ``pos_limit`` or ``vel_limit``;
  the later times then move by the delay), never while another knock runs;
- it ends at the first step at which it has run more than ``length`` s (the sum of the
  steps' times since it began) and none of the last 10 steps violated a limit;
- the PID is one for the whole run: u = kp e + ki dt_pid sum(e) + kd (e - e_last) /
  dt_pid on each joint, e = target - q with no wrapping, its errors summed over every
  knock so far (numpy's sum), no derivative for its first two errors, clamped to
  ``effort``; then the gravity torque of the nominal plant is added. That sum is the
  knock's command (as their wrapper's output is recorded); whoever applies it clamps it
  to ``effort`` again (their simulator's clamp to the plant's limits).

Coordinates: the joint (encoder) state (q1, q2, dq1, dq2), q2 relative to link 1, rad
and rad/s, as the protocol's; torques in N m; times in s.
"""

from dataclasses import dataclass
import math

import numpy as np

#: The PID gains of the v3 protocol (GlobalPolicyTestingControllerV2's defaults).
KP, KI, KD = 10.0, 0.1, 1.0
#: The PID's own time step (s): the wrapper's default, which the leaderboard keeps (not
#: the simulation's 0.002 s).
PID_DT = 0.001
#: How long a knock drives the pendulum at least (s): the leaderboard's reset_length.
LENGTH = 0.2
#: The knock's torque limit on each joint (N m): the plant's limits in v3 (mpar_nolim).
EFFORT = 6.0
#: How many of the last steps must be free of a limit violation for a knock to end.
QUIET_STEPS = 10


@dataclass(frozen=True)
class Knock:
    """One knock: its target joint angles (q1, q2) in rad and when it is due (s)."""

    q1: float
    q2: float
    time: float


def gravity_torque(params, q1, q2):
    """
    Return the joint torques (N m) that hold the plant ``params`` against gravity at (q1, q2).

    -G(q) of the equations of motion: G1 = -m1 g r1 sin q1 - m2 g (l1 sin q1 + r2 sin(q1 +
    q2)), G2 = -m2 g r2 sin(q1 + q2), in that order of operations.
    """
    m1, m2, g, l1 = params.m1, params.m2, params.g, params.l1
    r1, r2 = params.com1, params.com2
    s12 = math.sin(q1 + q2)
    g1 = -m1 * g * r1 * math.sin(q1) - m2 * g * (l1 * math.sin(q1) + r2 * s12)
    g2 = -m2 * g * r2 * s12
    return -g1, -g2


class Knocker:
    """
    The knocks of one run: call :meth:`torques` once a control step, from the run's start.

    :param params: the nominal plant (:class:`~dpend_ros.core.model.physics.Params`),
        whose gravity the knock compensates
    :param dt: the control step (s): the knocker keeps the run's clock as the protocol's
        simulator does, t += dt a step from ``t0``, so that its decisions (a knock's
        start, its length) are theirs to the last bit
    :param t0: the time of the first step (s)
    :param knocks: the scheduled :class:`Knock` s, in time order; more can be added
    :param spares: further targets (q1, q2) for the knocks that limit violations insert,
        taken in order after the scheduled ones' (the protocol draws 10 n + 1 targets)
    :param effort: the torque limit on each joint (N m)
    :param length: a knock's least duration (s)
    :param gains: (kp, ki, kd) of the PID, and ``pid_dt`` its time step (s)
    :param pos_limit: |q| beyond which a knock starts at once (rad); inf: never
    :param vel_limit: |dq| beyond which a knock starts at once (rad/s); inf: never
    """

    def __init__(self, params, dt, knocks=(), spares=(), t0=0.0, effort=EFFORT,
                 length=LENGTH, gains=(KP, KI, KD), pid_dt=PID_DT, pos_limit=math.inf,
                 vel_limit=math.inf):
        self.params = params
        self.dt = float(dt)
        self._t = float(t0)
        self.effort = float(effort)
        self.length = float(length)
        self.kp, self.ki, self.kd = (float(g) for g in gains)
        self.pid_dt = float(pid_dt)
        self.pos_limit = float(pos_limit)
        self.vel_limit = float(vel_limit)
        self._targets = [(k.q1, k.q2) for k in knocks] + [tuple(s) for s in spares]
        self._times = [k.time for k in knocks]
        self._counter = 0
        self._active = False
        self._timer = 0.0
        self._goal = None
        self._began = None
        self._last_t = float(t0)
        self._errors = ([], [])
        self._violations = []
        #: The knocks so far, (start, end) in s: the intervals the timeseries shades.
        self.intervals = []

    def add(self, knock):
        """
        Schedule one more :class:`Knock`, after those scheduled so far (in their order).

        A knock at once (time -inf) goes before them: it starts at the next step that no
        other knock runs. A knock whose time has passed starts when its turn comes.
        """
        at = self._counter if knock.time == -math.inf else len(self._times)
        self._targets.insert(at, (knock.q1, knock.q2))
        self._times.insert(at, knock.time)

    @property
    def time(self):
        """Return the knocker's clock (s): the time of the next step."""
        return self._t

    @property
    def knocking(self):
        """Return True while a knock drives the pendulum."""
        return self._active

    @property
    def pending(self):
        """Return the number of scheduled knocks that have not begun."""
        return len(self._times) - self._counter

    def torques(self, x):
        """
        Return the knock's (tau1, tau2) in N m for joint state ``x``, or None.

        None: the controller under test is in charge of this step. The clock moves on a
        step.
        """
        t = self._t
        self._t = t + self.dt
        q1, q2, dq1, dq2 = x
        violation = (abs(q1) > self.pos_limit or abs(q2) > self.pos_limit
                     or abs(dq1) > self.vel_limit or abs(dq2) > self.vel_limit)
        self._violations.append(violation)
        due = self._times[self._counter] if self._counter < len(self._times) else math.inf
        if (violation or t >= due) and not self._active and \
                self._counter < len(self._targets):
            self._active = True
            self._goal = self._targets[self._counter]
            self._timer = 0.0
            self._began = t
            if violation:
                # A knock now, and every later one as much later as this one is early.
                previous = self._times[self._counter - 1] if self._counter else 0.0
                delay = t - previous
                self._times.insert(self._counter, t)
                for i in range(self._counter + 1, len(self._times)):
                    self._times[i] += delay
            self._counter += 1
        if self._active and self._timer > self.length and \
                not any(self._violations[-QUIET_STEPS:]):
            self._active = False
            self.intervals.append((self._began, t))
        u = None
        if self._active:
            u = self._push(q1, q2)
            self._timer += t - self._last_t
        self._last_t = t
        del self._violations[:-QUIET_STEPS]
        return u

    def _push(self, q1, q2):
        """Return the PID's torques (clamped) and the gravity torque, one step of the knock."""
        limit = self.effort
        out = []
        hold = gravity_torque(self.params, q1, q2)
        for joint, (target, q) in enumerate(zip(self._goal, (q1, q2))):
            errors = self._errors[joint]
            e = target - q
            errors.append(e)
            p = self.kp * e
            i = self.ki * float(np.sum(np.asarray(errors))) * self.pid_dt
            d = self.kd * (errors[-1] - errors[-2]) / self.pid_dt if len(errors) > 2 else 0.0
            u = min(limit, max(-limit, p + i + d))
            out.append(u + hold[joint])
        return tuple(out)
