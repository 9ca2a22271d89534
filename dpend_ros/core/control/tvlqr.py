"""
Swing-up by trajectory optimisation, tracked by a time-varying LQR. numpy and scipy only.

:func:`plan_swingup` finds torques and states from hanging at rest to the upright by
direct multiple shooting: K segments of h = steps x dt (s), the torque linear over each
(so smooth), the states at the knots free, and each segment's RK4 end (the plant's own
step, dt) equal to the next knot. scipy's SLSQP minimises a cost shaped like the
RealAIGym v2 criteria (the torque, its changes and the joint speeds, squared) under the
torque limits. :func:`make_plan` starts it from a rod rising smoothly
(:func:`straight_guess`), from which it finds a swing back and up.

:class:`TvlqrController` tracks the plan, one control period a call: the plan's torque
plus a time-varying LQR on the error (the discrete Riccati equation backwards along the
plan, linearised step by step), and after the plan the swing-up's LQR at the top
(:func:`dpend_ros.core.control.swingup.lqr`). It counts its periods; :meth:`reset`
starts again.

Units: rad, kg m^2/s, N m, s. States are canonical (phi1, phi2, p1, p2), absolute.
"""

import copy
from dataclasses import dataclass
import math
import os

from dpend_ros.core.control import linalg, swingup
from dpend_ros.core.model import ensemble, physics
from dpend_ros.core.simulation import commands
import numpy as np

#: The upright, canonical.
UPRIGHT = np.array([math.pi, math.pi, 0.0, 0.0])
#: Finite-difference step of the linearisations (state units and N m).
_EPS = 1e-6


@dataclass(frozen=True)
class Plan:
    """
    A planned swing-up: knots every ``h`` s.

    :param h: the segment length (s), ``steps`` plant steps of ``dt``
    :param x: the knot states (K + 1, 4), canonical
    :param u: the actuated joint's torque at the knots (K + 1,), N m, linear between
    """

    dt: float
    steps: int
    x: np.ndarray
    u: np.ndarray

    @property
    def h(self):
        """Return the length of a segment (s)."""
        return self.steps * self.dt


#: The shipped plans (:func:`plan_path`), written by ``python -m dpend_ros.core.tvlqr``
#: (:func:`dpend_ros.core.entries.make_plans`).
PLANS = os.path.join(os.path.dirname(os.path.abspath(__file__)), 'plans')
#: A plan file's columns: the knot's time (s), canonical state and torque (N m).
PLAN_COLUMNS = ('time', 'phi1', 'phi2', 'p1', 'p2', 'tau')


def plan_path(version, robot):
    """Return the file of the shipped plan of a leaderboard (version, robot)."""
    return os.path.join(PLANS, f'tvlqr_{version}_{robot}.csv')


def save_plan(plan, path):
    """Write ``plan`` as CSV, every float exactly (%.17g), the dt and steps in the header."""
    t = np.arange(len(plan.u)) * plan.h
    np.savetxt(path, np.column_stack([t, plan.x, plan.u]), delimiter=',', fmt='%.17g',
               header=f'dt={plan.dt!r},steps={plan.steps}\n' + ','.join(PLAN_COLUMNS))


def load_plan(path):
    """
    Read a plan that :func:`save_plan` wrote.

    :raises ValueError: naming the file and what is wrong
    """
    try:
        with open(path, encoding='utf-8') as f:
            meta = dict(item.split('=') for item in f.readline().lstrip('# ').strip()
                        .split(','))
            columns = f.readline().lstrip('# ').strip().split(',')
        data = np.loadtxt(path, delimiter=',', comments='#', ndmin=2)
        dt, steps = float(meta['dt']), int(meta['steps'])
    except (OSError, KeyError, ValueError) as error:
        raise ValueError(f'{path} is no TVLQR plan: {error}') from None
    if tuple(columns) != PLAN_COLUMNS or data.shape[1] != len(PLAN_COLUMNS):
        raise ValueError(f'{path} is no TVLQR plan: its columns are not '
                         f"{','.join(PLAN_COLUMNS)}")
    return Plan(dt, steps, data[:, 1:5], data[:, 5])


def _segments(params, dt, steps, joint, x0, u0, u1, visit=None):
    """
    Return each row's state after a segment from x0 (N, 4) with u linear u0 -> u1.

    ``visit(j, states, u)``, when given, sees the rows' states (N, 4) and torques (N,) at
    the start of each step j.
    """
    plants = ensemble.Ensemble(x0, params, dt, 'rk4', backend='numpy')
    zero = np.zeros(len(x0))
    for j in range(steps):
        u = u0 + (u1 - u0) * (j / steps)
        if visit is not None:
            visit(j, plants.states, u)
        plants.step(*((u, zero) if joint == 0 else (zero, u)))
    return plants.states


def _joint_speeds(x, params):
    """Return the joint speeds (dq1, dq2) of canonical states (N, 4), rad/s."""
    w = ensemble.omegas(x, params)
    return w[:, 0], w[:, 1] - w[:, 0]


def plan_swingup(params, mode, dt, limit, initial, steps=20, weights=(1.0, 0.05, 30.0),
                 iterations=300):
    """
    Return the optimised :class:`Plan` from ``initial`` (a first guess of the same shape).

    :param mode: 'pendubot' or 'acrobot' (the actuated joint)
    :param limit: the actuated joint's torque limit (N m)
    :param weights: (torque, joint speed, torque change): the cost h (w_u u^2 +
        w_v |dq|^2) a knot plus w_s (du / h)^2 h a segment
    """
    from scipy.optimize import minimize
    joint = swingup.ACTUATED[mode][0]
    k = len(initial.u) - 1
    h = steps * dt
    w_u, w_v, w_s = weights
    x0, goal = initial.x[0], initial.x[-1]

    def split(z):
        u = z[:k + 1]
        x = np.vstack([x0, z[k + 1:].reshape(k - 1, 4), goal])
        return u, x

    def cost(z):
        u, x = split(z)
        d1, d2 = _joint_speeds(x, params)
        du = np.diff(u)
        # Sums exactly rounded (fsum), in no order that a BLAS or the CPU chooses.
        value = h * (w_u * _sum(u * u) + w_v * (_sum(d1 * d1) + _sum(d2 * d2))) \
            + w_s * _sum(du * du) / h
        grad_u = 2.0 * h * w_u * u
        grad_u[:-1] -= 2.0 * w_s * du / h
        grad_u[1:] += 2.0 * w_s * du / h
        # The speeds' gradient by central differences over each knot's state.
        grad_x = np.zeros((k - 1, 4))
        for c in range(4):
            e = np.zeros(4)
            e[c] = _EPS
            p1, p2 = _joint_speeds(x[1:-1] + e, params)
            m1, m2 = _joint_speeds(x[1:-1] - e, params)
            grad_x[:, c] = h * w_v * ((p1 * p1 + p2 * p2) - (m1 * m1 + m2 * m2)) / (2 * _EPS)
        return value, np.concatenate([grad_u, grad_x.ravel()])

    def defects(z):
        u, x = split(z)
        return (_segments(params, dt, steps, joint, x[:-1], u[:-1], u[1:]) - x[1:]).ravel()

    def jacobian(z):
        u, x = split(z)
        # Each segment and its 6 perturbations (4 of the start, 2 of the torques) at once.
        starts = np.repeat(x[:-1], 7, axis=0)
        u0, u1 = np.repeat(u[:-1], 7), np.repeat(u[1:], 7)
        for c in range(4):
            starts[1 + c::7, c] += _EPS
        u0[5::7] += _EPS
        u1[6::7] += _EPS
        ends = _segments(params, dt, steps, joint, starts, u0, u1).reshape(k, 7, 4)
        d = (ends[:, 1:] - ends[:, :1]) / _EPS  # (k, 6, 4)
        jac = np.zeros((4 * k, len(z)))
        for s in range(k):
            rows = slice(4 * s, 4 * s + 4)
            jac[rows, s] = d[s, 4]
            jac[rows, s + 1] = d[s, 5]
            if s > 0:
                col = k + 1 + 4 * (s - 1)
                jac[rows, col:col + 4] = d[s, :4].T
            if s < k - 1:
                col = k + 1 + 4 * s
                jac[rows, col:col + 4] -= np.eye(4)
        return jac

    z0 = np.concatenate([initial.u, initial.x[1:-1].ravel()])
    bounds = [(-limit, limit)] * (k + 1) + [(None, None)] * (4 * (k - 1))
    result = minimize(cost, z0, jac=True, method='SLSQP', bounds=bounds,
                      constraints=[{'type': 'eq', 'fun': defects, 'jac': jacobian}],
                      options={'maxiter': iterations, 'ftol': 1e-9})
    u, x = split(result.x)
    return Plan(dt, steps, x, u), result


class TvlqrController:
    """
    Tracks a :class:`Plan` with a time-varying LQR, then balances with the upright LQR.

    :param params: the plant it is designed from (physics.Params)
    :param mode: 'pendubot' or 'acrobot'
    :param plan: the :class:`Plan`, at the control period ``plan.dt``
    :param limits: torque limits (N m), (tau1, tau2)
    :param gains: :class:`~dpend_ros.core.control.swingup.Gains` of the upright LQR
    :param q, r: the tracking LQR's weights of the state error and the torque
    """

    def __init__(self, params, mode, plan, limits, gains, q=(10.0, 10.0, 1.0, 1.0), r=1.0):
        """Design the tracking gains along ``plan`` (the Riccati equation, backwards)."""
        self.params, self.mode, self.plan = params, mode, plan
        self.period = plan.dt
        self.limits = tuple(float(v) if i in swingup.ACTUATED[mode] else 0.0
                            for i, v in enumerate(limits))
        self._joint = swingup.ACTUATED[mode][0]
        #: The upright's LQR (and swing-up, were it to fall), after the plan.
        self.top = swingup.Controller(params, mode, plan.dt, limits, gains)
        self._nominal()
        self._gains(np.diag(q), np.array([[r]]))
        self.reset()

    def _nominal(self):
        """Integrate each segment from its knot: the plan at each control period."""
        p, n = self.plan, self.plan.steps
        k = len(p.u) - 1
        # Period j of segment s is row s * n + j: all segments stepped together.
        x, u = np.empty((k, n, 4)), np.empty((k, n))

        def keep(j, states, torque):
            x[:, j], u[:, j] = states, torque
        _segments(self.params, p.dt, n, self._joint, p.x[:-1], p.u[:-1], p.u[1:], keep)
        self.x_nominal, self.u_nominal = x.reshape(k * n, 4), u.reshape(k * n)

    def _gains(self, q, r):
        """Solve the discrete Riccati equation backwards along the plan, from the top's S."""
        n, dt = len(self.u_nominal), self.period
        x, u = self.x_nominal, self.u_nominal
        # A and B of each period by central differences, all periods at once.
        rows = np.repeat(x, 10, axis=0)
        torque = np.repeat(u, 10)
        for c in range(4):
            rows[2 * c::10, c] += _EPS
            rows[2 * c + 1::10, c] -= _EPS
        torque[8::10] += _EPS
        torque[9::10] -= _EPS
        ends = _segments(self.params, dt, 1, self._joint, rows, torque, torque)
        ends = ends.reshape(n, 10, 4)
        a = np.stack([(ends[:, 2 * c] - ends[:, 2 * c + 1]) / (2 * _EPS) for c in range(4)],
                     axis=2)
        b = ((ends[:, 8] - ends[:, 9]) / (2 * _EPS))[:, :, None]
        s = np.array(self.top.cost_rows)
        gains = np.empty((n, 4))
        # In a fixed order of operations (linalg): the same gains on every machine.
        matmul, transpose = linalg.matmul, linalg.transpose
        for i in range(n - 1, -1, -1):
            ai, bi = a[i], b[i]
            bs = matmul(transpose(bi), s)
            gain = linalg.solve(r + matmul(bs, bi), matmul(bs, ai))
            s = q + matmul(matmul(transpose(ai), s), ai - matmul(bi, gain))
            s = 0.5 * (s + transpose(s))
            gains[i] = gain[0]
        # Each period's gain row, nominal state and torque as floats: [K (4), x (4), u],
        # for the fixed order of swingup.feedback (a BLAS product sums in its own).
        self.gain_rows = np.column_stack([gains, self.x_nominal, self.u_nominal]).tolist()

    def reset(self):
        """Start the plan again (a new episode)."""
        self._i = 0
        self.top.reset()

    def torques(self, phi1, phi2, omega1, omega2):
        """Return (tau1, tau2), N m, for angles (rad) and velocities (rad/s)."""
        i = self._i
        self._i += 1
        if i >= len(self.u_nominal):
            return self.top.torques(phi1, phi2, omega1, omega2)
        state = physics.state_from_omega(phi1, phi2, omega1, omega2, self.params)
        nominal = self.gain_rows[i]
        error = [math.remainder(state[0] - nominal[4], 2.0 * math.pi),
                 math.remainder(state[1] - nominal[5], 2.0 * math.pi),
                 state[2] - nominal[6], state[3] - nominal[7]]
        tau = [0.0, 0.0]
        tau[self._joint] = nominal[8] + swingup.feedback([nominal[:4]], error)[0]
        return commands.clamp(tau, self.limits).tau

    def batch(self, n):
        """Return this controller's law over n rows (:class:`BatchTvlqr`)."""
        return BatchTvlqr(self, n)

    def fresh(self):
        """Return a new controller with this one's design (plan, gains), from its start."""
        twin = copy.copy(self)
        twin.top = copy.copy(self.top)
        twin.reset()
        return twin


class BatchTvlqr:
    """
    The law of a :class:`TvlqrController` over N rows at once, bit for bit.

    All rows at the same period; the same operations, in the same order.
    """

    def __init__(self, controller, n):
        self.controller = controller
        self._i = 0
        self._top = swingup.BatchController(controller.top, n)

    def torques(self, phi1, phi2, omega1, omega2):
        """Return (tau1, tau2), arrays (N,) in N m, for arrays (N,) of rad and rad/s."""
        c, i = self.controller, self._i
        self._i += 1
        if i >= len(c.gain_rows):
            return self._top.torques(phi1, phi2, omega1, omega2)
        p1, p2 = physics.omega_to_momentum(phi1, phi2, omega1, omega2, c.params, np)
        nominal = c.gain_rows[i]
        error = [swingup.remainder(phi1 - nominal[4], 2.0 * math.pi),
                 swingup.remainder(phi2 - nominal[5], 2.0 * math.pi),
                 p1 - nominal[6], p2 - nominal[7]]
        tau = [np.zeros_like(phi1), np.zeros_like(phi1)]
        tau[c._joint] = nominal[8] + swingup.feedback([nominal[:4]], error)[0]
        return commands.clamp_rows(tau, c.limits)


def _sum(values):
    """Return the sum of an array, exactly rounded (math.fsum): the same on every machine."""
    return math.fsum(values.tolist())


def straight_guess(params, dt, duration, steps=20, swing=0.0):
    """
    Return a :class:`Plan` that rises as one straight rod, smoothly, with no torque.

    Angles phi1 = phi2 = pi (1 - cos(pi s)) / 2 + swing sin^2(pi s) sin(2 pi s) over
    s = t / duration in [0, 1] (``swing`` in rad: a swing back and forth on the way up,
    0 none), momenta from their rates: a guess for the optimiser, not a motion.
    """
    knots = int(round(duration / (steps * dt)))
    s = np.linspace(0.0, 1.0, knots + 1)
    sin, cos = np.sin(math.pi * s), np.cos(math.pi * s)
    sin2, cos2 = np.sin(2.0 * math.pi * s), np.cos(2.0 * math.pi * s)
    phi = math.pi * (1.0 - cos) / 2.0 + swing * sin * sin * sin2
    # d phi / ds, over the duration: rad/s.
    rate = (math.pi * math.pi / 2.0 * sin + swing * 2.0 * math.pi
            * (sin * cos * sin2 + sin * sin * cos2)) / duration
    x = ensemble.states_from_omega(phi, phi, rate, rate, params)
    x[0] = physics.state_from_omega(0.0, 0.0, 0.0, 0.0, params)
    x[-1] = UPRIGHT
    return Plan(dt, steps, x, np.zeros(knots + 1))


def make_plan(params, mode, dt, limits, duration, weights, swing=0.0):
    """
    Return the optimised :class:`Plan` of ``duration`` s from hanging at rest to the top.

    From :func:`straight_guess` (a rod rising smoothly, with a swing of ``swing`` rad on
    the way), the optimiser finds the swing back and up that this start leads to. Its
    cost sums exactly rounded, but SLSQP's own products go through a BLAS whose last bits
    move with the CPU kernel, the threads and memory alignment: its iterates differ, and
    end at the same optimum to about 1e-8 (or, from some starts, at another optimum).
    :func:`dpend_ros.core.entries.make_plan` keeps the best of several starts; the plans
    that the controllers use are shipped as data (:func:`plan_path`).

    :raises ValueError: when the optimiser does not converge, with its message
    """
    from threadpoolctl import threadpool_limits
    guess = straight_guess(params, dt, duration, swing=swing)
    with threadpool_limits(1):
        plan, result = plan_swingup(params, mode, dt, max(limits), guess, weights=weights,
                                    iterations=500)
    if not result.success:
        raise ValueError(f'the swing-up plan did not converge: {result.message}')
    return plan
