"""
A global controller: model-predictive path integral control (MPPI) with an LQR at the top.

ROS-free, numpy only. From any state (hanging, mid-swing, after a knock) it swings the
pendulum up and hands over to the upright LQR of :mod:`.swingup` where that is safe.

The plan. The actuated joint's torque is held over knots of ``knot_periods`` control
periods. Every knot the controller samples ``samples`` torque sequences of ``horizon``
knots around its current one (Gaussian, ``sigma`` N m, clamped to the limit; the first
sample is the current sequence itself), rolls each out on the nominal plant (RK4 on the
joint state, ``substeps`` steps a knot, every sample a column of numpy's arrays), costs
it, and takes the average of the sequences weighted by exp(-(S - S_min) / temperature)
(Williams et al. 2017). The cost of a rollout, summed over its knots:

    w_up1 (1 + cos q1) + w_up2 (1 + cos(q1 + q2)) + w_speed (dq1^2 + dq2^2) + w_torque u^2

with q1, q1 + q2 the absolute angles of the rods from hanging (rad; 0 at the top is
cos = -1) and dq the joint speeds (rad/s), plus ``w_final`` times the LQR's cost-to-go at
the horizon's end over ``catch_cost`` (capped at 10): the plan steers into the LQR's
basin, so a short horizon suffices.

Real time. A plan made from the state at the start of knot k is applied during knot k +
1: the state that knot starts from is predicted from the measurement with the torque
already decided (the nominal model, one knot). So the command of every period is known
before it is asked for, and a node can answer at once and plan afterwards, in the time
of a knot (:meth:`Controller.think`); in process, :meth:`Controller.torques` thinks when
the node has not. Either way the same plans, bit for bit.

The top. When the LQR's cost-to-go x' S x (canonical x, :func:`.swingup.upright_error`)
falls below ``catch_cost`` the LQR balances; it lets go above ``release_cost`` (after a
push or a knock), and the planner takes over from rest torques.

Everything is deterministic: the samples come from numpy's PCG64 seeded by ``seed`` at
each reset, the exponentials are the C library's (math.exp) and every sum runs in a fixed
order, so a run is the same on every machine. The rollouts run compiled where numba is
installed (:mod:`.mppi_numba`, about ten times faster) and in numpy otherwise: the same
costs, bit for bit.

Units: rad, rad/s, kg m^2/s, N m, s.
"""

from dataclasses import dataclass
import math

from dpend_ros.core.control import mppi_numba, swingup
from dpend_ros.core.model import physics
from dpend_ros.core.model.ensemble import libm
from dpend_ros.core.validate import (
    check_choice, check_integer_within, check_nonnegative, check_nonnegative_list,
    check_positive, check_seed)
import numpy as np

MODES = ('pendubot', 'acrobot')
#: Where the rollouts run: numba's compiled loop or numpy's columns (the same costs).
BACKENDS = ('numba', 'numpy')
#: The joint each mode drives: 0 the shoulder, 1 the elbow.
JOINT = {'pendubot': 0, 'acrobot': 1}
#: The cap of the terminal cost, in units of catch_cost.
FINAL_CAP = 10.0


@dataclass(frozen=True)
class Gains:
    """
    The tuning of the controller; each has a ROS parameter of the same name.

    :param samples: torque sequences sampled a plan, >= 2
    :param horizon: knots a sequence spans, >= 1
    :param knot_periods: control periods a knot holds its torque, >= 1
    :param substeps: RK4 steps of a rollout a knot, >= 1
    :param sigma: standard deviation of the sampled torques, N m, > 0
    :param temperature: of the weights exp(-(S - S_min) / temperature), > 0 (cost units)
    :param w_up1: weight of 1 + cos q1 (the upper rod's height), per knot, >= 0
    :param w_up2: weight of 1 + cos(q1 + q2) (the lower rod's), per knot, >= 0
    :param w_speed: weight of dq1^2 + dq2^2, per (rad/s)^2 a knot, >= 0
    :param w_torque: weight of u^2, per (N m)^2 a knot, >= 0
    :param w_final: weight of the LQR's cost-to-go at the end, over catch_cost, >= 0
    :param catch_cost: LQR cost-to-go below which the LQR balances, > 0
    :param release_cost: LQR cost-to-go above which the planner takes over, >= catch_cost
    :param lqr_q: weights of (phi1 - pi, phi2 - pi, p1, p2) in the LQR cost, >= 0
    :param lqr_r: weight of the torque (per N m squared) in the LQR cost, > 0
    :param seed: of the samples' generator, restarted at each reset
    """

    samples: int = 128
    horizon: int = 40
    knot_periods: int = 10
    substeps: int = 1
    sigma: float = 3.0
    temperature: float = 0.05
    w_up1: float = 1.0
    w_up2: float = 1.0
    w_speed: float = 0.01
    w_torque: float = 1e-4
    w_final: float = 5.0
    catch_cost: float = 1e5
    release_cost: float = 1e6
    lqr_q: tuple = (10.0, 10.0, 1.0, 1.0)
    lqr_r: float = 10.0
    seed: int = 0

    def __post_init__(self):
        check_integer_within('samples', self.samples, 2, 100_000)
        check_integer_within('horizon', self.horizon, 1, 10_000)
        check_integer_within('knot_periods', self.knot_periods, 1, 10_000)
        check_integer_within('substeps', self.substeps, 1, 1000)
        for name in ('sigma', 'temperature', 'catch_cost', 'lqr_r'):
            check_positive(name, getattr(self, name))
        for name in ('w_up1', 'w_up2', 'w_speed', 'w_torque', 'w_final'):
            check_nonnegative(name, getattr(self, name))
        check_positive('release_cost', self.release_cost)
        if self.release_cost < self.catch_cost:
            raise ValueError(f'release_cost must be >= catch_cost ({self.catch_cost:g}), '
                             f'got {self.release_cost!r}')
        object.__setattr__(self, 'lqr_q', check_nonnegative_list(
            'lqr_q', self.lqr_q, 4, '', '(phi1 - pi, phi2 - pi, p1, p2)'))
        check_seed('seed', self.seed)


def check_mode(mode):
    """Return ``mode`` if the controller drives one joint of it (pendubot or acrobot)."""
    return check_choice('mode', mode, MODES)


class Controller:
    """
    MPPI swing-up with an LQR at the top, for one plant, mode and control period.

    :param params: physics.Params of the nominal plant
    :param mode: pendubot or acrobot
    :param period: control period (s)
    :param max_effort: torque limits (N m) of the shoulder and the elbow
    :param gains: :class:`Gains`
    :param backend: one of BACKENDS; None takes numba where it is available
    """

    def __init__(self, params, mode, period, max_effort, gains=Gains(), backend=None):
        self.mode = check_mode(mode)
        if backend is None:
            backend = 'numba' if mppi_numba.available() else 'numpy'
        #: Where the rollouts run (BACKENDS).
        self.backend = check_choice('backend', backend, BACKENDS)
        if backend == 'numba' and not mppi_numba.available():
            raise ValueError('the numba backend needs numba (pip install numba), '
                             'and DPEND_ROS_NUMBA not 0')
        self.params = params
        self.period = check_positive('period', period, 's')
        self.gains = gains
        self.joint = JOINT[mode]
        self.limit = float(max_effort[self.joint])
        self.limits = tuple(self.limit if i == self.joint else 0.0 for i in range(2))
        k, s = swingup.lqr(params, mode, period, swingup.Gains(
            catch_cost=gains.catch_cost, lqr_q=gains.lqr_q, lqr_r=gains.lqr_r))
        #: The LQR's gain and cost-to-go, nested lists for swingup's fixed-order sums.
        self.gain_rows, self.cost_rows = k.tolist(), s.tolist()
        lossless = all(getattr(params, n) == 0.0 for n in ('b1', 'b2', 'cf1', 'cf2'))
        # Without losses the plant's field leaves out friction's operations: a third
        # fewer numpy calls a stage, and the same values (a loss of 0 subtracts 0).
        self._one = physics.make_joint_vector_field(params, not lossless)
        if self.backend == 'numba':
            self._constants = mppi_numba.constants(params, not lossless)
            self._cost_array = np.array(self.cost_rows)
            mppi_numba.warm_up()
        else:
            self._field = physics.make_joint_vector_field(
                params, not lossless, np.sin, np.cos, (libm(math.tanh), libm(math.atan)))
        self.knot = gains.knot_periods * self.period
        self.reset()

    def reset(self):
        """Start as a new controller: no plan, the samples' generator at its seed."""
        g = self.gains
        self._rng = np.random.default_rng(g.seed)
        self._mean = np.zeros(g.horizon)
        self._tick = None  # control periods since the swing began; None: it begins now
        self._knot_index = 0
        self._command = 0.0  # the torque of the knot under way (N m)
        self._next = None  # the next knot's torque once planned
        self._pending = None  # the predicted state the next plan starts from
        #: True while the LQR balances (for the log).
        self.balancing = False
        #: How many plans were made since the reset.
        self.plans = 0

    # One control period --------------------------------------------------------------

    def torques(self, phi1, phi2, omega1, omega2, periods=1):
        """
        Return (tau1, tau2), N m, for angles phi (rad) and velocities omega (rad/s).

        :param periods: control periods since the last call: 1 in process and in lockstep;
            in real time a node that missed samples says how many passed, so that the
            knots keep to time
        """
        if not (isinstance(periods, int) and periods >= 1):
            raise ValueError(f'periods must be a whole number >= 1, got {periods!r}')
        self.think()
        state = physics.state_from_omega(phi1, phi2, omega1, omega2, self.params)
        x = swingup.upright_error(state).tolist()
        cost = swingup.quadratic(x, self.cost_rows)
        g = self.gains
        if self.balancing and not cost < g.release_cost:
            self.balancing = False
            self._start_swing()
        elif not self.balancing and cost < g.catch_cost:
            self.balancing = True
        if self.balancing:
            tau = [0.0, 0.0]
            tau[self.joint] = swingup.feedback(self.gain_rows, x)[0]
            return tuple(_clamp(t, lim) for t, lim in zip(tau, self.limits))
        if self._tick is None:
            self._tick, began = 0, True
        else:
            self._tick += periods
            began = self._tick // g.knot_periods != self._knot_index
        if began:
            self._knot_index = self._tick // g.knot_periods
            if self._next is not None:
                self._command, self._next = self._next, None
            # The next knot starts where this one's torque takes the nominal plant.
            left = (self._knot_index + 1) * g.knot_periods - self._tick
            self._pending = self._predict(
                (phi1, phi2 - phi1, omega1, omega2 - omega1), self._command,
                left * self.period)
        tau = [0.0, 0.0]
        tau[self.joint] = self._command
        return tuple(tau)

    def think(self):
        """Make the plan that is due (the next knot's torque), if one is; else nothing."""
        if self._pending is None:
            return
        start, self._pending = self._pending, None
        self._next = self.plan(start)

    def _start_swing(self):
        # From the LQR's hold: the planner's sequence starts again from no torque.
        self._mean[:] = 0.0
        self._tick = None
        self._command = 0.0
        self._next = None

    def _predict(self, x, u, duration):
        """Return the joint state ``duration`` s after ``x`` with ``u`` held (nominal)."""
        tau = (u, 0.0) if self.joint == 0 else (0.0, u)
        h = duration / self.gains.substeps
        for _ in range(self.gains.substeps):
            x = _rk4(self._one, x, tau, h)
        return x

    # The plan ------------------------------------------------------------------------

    def plan(self, x):
        """
        Plan from the joint state ``x`` (q1, q2, dq1, dq2); return its first knot's torque.

        The sequence is kept, shifted by a knot, as the next plan's centre.
        """
        g = self.gains
        n, steps = g.samples, g.horizon
        noise = self._rng.standard_normal((n, steps)) * g.sigma
        noise[0] = 0.0
        sequences = np.clip(self._mean[np.newaxis, :] + noise, -self.limit, self.limit)
        with np.errstate(all='ignore'):  # a rollout that blows up costs inf, below
            costs = self._rollouts(x, sequences)
        self.plans += 1
        if not np.isfinite(costs).any():
            weights = np.zeros(n)
            weights[0] = 1.0
        else:
            costs = np.where(np.isfinite(costs), costs, np.inf)
            least = float(costs.min())
            exps = [math.exp(-(c - least) / g.temperature) for c in costs.tolist()]
            total = math.fsum(exps)
            weights = np.array([e / total for e in exps])
        mean = np.zeros(steps)
        for k in np.flatnonzero(weights).tolist():  # row by row: a fixed order
            mean = mean + weights[k] * sequences[k]
        first = _clamp(float(mean[0]), self.limit)
        self._mean = np.concatenate([mean[1:], mean[-1:]])
        return first

    def _rollouts(self, x, sequences):
        """Return the cost of each row of ``sequences`` (N, horizon) from joint state x."""
        g = self.gains
        if self.backend == 'numba':
            return mppi_numba.rollouts(
                x, sequences, self.knot / g.substeps, g.substeps, self.joint,
                self._constants, (g.w_up1, g.w_up2, g.w_speed, g.w_torque, g.w_final,
                                  g.catch_cost, FINAL_CAP), self._cost_array)
        n = len(sequences)
        q1, q2, dq1, dq2 = (np.full(n, float(v)) for v in x)
        zero = np.zeros(n)
        h = self.knot / g.substeps
        total = np.zeros(n)
        for j in range(g.horizon):
            u = np.ascontiguousarray(sequences[:, j])
            tau = (u, zero) if self.joint == 0 else (zero, u)
            for _ in range(g.substeps):
                q1, q2, dq1, dq2 = _rk4(self._field, (q1, q2, dq1, dq2), tau, h)
            total = total + (g.w_up1 * (1.0 + np.cos(q1)) + g.w_up2 * (1.0 + np.cos(q1 + q2))
                             + g.w_speed * (dq1 * dq1 + dq2 * dq2) + g.w_torque * (u * u))
        phi2 = q1 + q2
        p1, p2 = physics.omega_to_momentum(q1, phi2, dq1, dq1 + dq2, self.params, np)
        error = [swingup.remainder(q1 - math.pi, 2.0 * math.pi),
                 swingup.remainder(phi2 - math.pi, 2.0 * math.pi), p1, p2]
        final = np.minimum(swingup.quadratic(error, self.cost_rows) / g.catch_cost, FINAL_CAP)
        return total + g.w_final * final


def _rk4(f, x, tau, h):
    """One classical RK4 step of h (s) of the joint field ``f`` with the torques held."""
    q1, q2, dq1, dq2 = x
    half = 0.5 * h
    a = f(q1, q2, dq1, dq2, *tau)
    b = f(q1 + half * a[0], q2 + half * a[1], dq1 + half * a[2], dq2 + half * a[3], *tau)
    c = f(q1 + half * b[0], q2 + half * b[1], dq1 + half * b[2], dq2 + half * b[3], *tau)
    d = f(q1 + h * c[0], q2 + h * c[1], dq1 + h * c[2], dq2 + h * c[3], *tau)
    return tuple(x[i] + h * ((a[i] + 2.0 * (b[i] + c[i]) + d[i]) / 6.0) for i in range(4))


def _clamp(value, limit):
    """Return ``value`` within [-limit, limit] (N m); NaN becomes 0."""
    if not value == value:
        return 0.0
    return min(max(value, -limit), limit)
