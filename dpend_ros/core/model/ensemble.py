"""
Many double pendulums at once: the RK4 and GL4 of :mod:`dpend_ros.core.model.physics` over arrays.

Pure functions, no ROS, numpy only. A state array has shape (N, 4): row k is pendulum
k's canonical state (phi1, phi2, p1, p2) in rad and kg m^2/s. Parameters are shared (a
:class:`dpend_ros.core.model.physics.Params`) or per pendulum (:class:`EnsembleParams`, arrays of
shape (N,)).

Every arithmetic operation is the scalar core's, in the same order, so that a pendulum of
an ensemble follows exactly the trajectory that :mod:`dpend_ros.core.model.physics` gives it: IEEE
754 makes each operation exact to the same rounding; numpy's float64 sin and cos are the C
library's, as math's are, and tanh and atan are taken from math element by element, since
numpy's own (SIMD, on AVX-512 machines) differ from the C library's in the last bit for
some arguments (test_ensemble checks it all bit for bit).

Internally the state is kept as four contiguous columns (q1, q2, p1, p2), since numpy's
loops run fastest over contiguous memory; the (N, 4) arrays are the interface.
"""

from dataclasses import dataclass
import math

from dpend_ros.core.model import ensemble_numba, physics
from dpend_ros.core.validate import check_choice, check_dt, check_states
import numpy as np


@dataclass(frozen=True)
class EnsembleParams:
    """
    Per-pendulum physical parameters.

    Each field is an array of shape (N,), in the units of
    :class:`dpend_ros.core.model.physics.Params`, and validated as it is (build with :meth:`of`).
    """

    m1: np.ndarray
    m2: np.ndarray
    l1: np.ndarray
    l2: np.ndarray
    g: np.ndarray
    b1: np.ndarray
    b2: np.ndarray
    cf1: np.ndarray
    cf2: np.ndarray
    friction_velocity: np.ndarray
    r1: np.ndarray
    r2: np.ndarray
    I1: np.ndarray
    I2: np.ndarray
    Ir: np.ndarray
    gr: np.ndarray
    friction_shape: np.ndarray  #: the index of each one's shape in physics.FRICTION_SHAPES

    @classmethod
    def of(cls, params_list):
        """Build from a sequence of :class:`~.physics.Params` (validated each)."""
        params_list = list(params_list)
        if not params_list:
            raise ValueError('an ensemble needs at least one pendulum')
        for params in params_list:
            if not isinstance(params, physics.Params):
                raise ValueError(f'expected physics.Params, got {params!r}')
        shapes = {p.friction_shape for p in params_list}
        if len(shapes) > 1:
            raise ValueError('the pendulums of an ensemble share one friction_shape, got '
                             + ', '.join(sorted(shapes)))
        return cls(*(np.array([_number(p, name) for p in params_list], dtype=float)
                     for name in physics.PARAM_NAMES))

    def __len__(self):
        return len(self.m1)

    # The properties of physics.Params, over arrays (physics.field_constants reads them).
    @property
    def com1(self):
        """Return each link 1's centre-of-mass distance from the shoulder (m)."""
        return np.where(self.r1 != 0.0, self.r1, self.l1)

    @property
    def com2(self):
        """Return each link 2's centre-of-mass distance from the elbow (m)."""
        return np.where(self.r2 != 0.0, self.r2, self.l2)

    @property
    def inertia1(self):
        """Return each link 1's inertia about the shoulder (kg m^2)."""
        com = self.com1
        return np.where(self.I1 != 0.0, self.I1, self.m1 * com * com)

    @property
    def inertia2(self):
        """Return each link 2's inertia about the elbow (kg m^2)."""
        com = self.com2
        return np.where(self.I2 != 0.0, self.I2, self.m2 * com * com)

    @property
    def shape_index(self):
        """Return the index of the friction shape the pendulums share."""
        return int(self.friction_shape[0])

    def part(self, index):
        """Return the parameters of the pendulums ``index`` (a slice) selects."""
        return EnsembleParams(*(getattr(self, name)[index] for name in physics.PARAM_NAMES))

    def __getitem__(self, k):
        """Return pendulum k's parameters as a :class:`dpend_ros.core.model.physics.Params`."""
        return physics.Params(*(float(getattr(self, name)[k]) for name in physics.PARAM_NAMES))


def _number(params, name):
    """Return a parameter as a number: the friction shape as its index."""
    return params.shape_index if name == 'friction_shape' else getattr(params, name)


def _count(params):
    """Return how many pendulums per-pendulum ``params`` describe; None when shared."""
    return len(params) if isinstance(params, EnsembleParams) else None


def columns(states):
    """Return the four columns of an (N, 4) array as contiguous arrays (q1, q2, p1, p2)."""
    return tuple(np.ascontiguousarray(states[:, i]) for i in range(4))


def stack(cols):
    """Return the (N, 4) array of four columns."""
    return np.stack(cols, axis=1)


def states_from_omega(phi1, phi2, omega1, omega2, params):
    """
    Return the (N, 4) canonical states for angles (rad) and angular velocities (rad/s).

    The arguments are arrays of shape (N,) (or scalars, broadcast); the momenta are
    :func:`dpend_ros.core.model.physics.omega_to_momentum`'s, over arrays.
    """
    phi1, phi2, omega1, omega2 = np.broadcast_arrays(
        *(np.asarray(v, dtype=float) for v in (phi1, phi2, omega1, omega2)))
    p1, p2 = physics.omega_to_momentum(phi1, phi2, omega1, omega2, params, np)
    return stack((phi1, phi2, p1, p2))


def omegas(states, params):
    """Return the angular velocities (rad/s), shape (N, 2), of (N, 4) canonical states."""
    return np.stack(physics.momentum_to_omega(columns(states), params, np), axis=1)


def hamiltonians(states, params):
    """Return H (J), shape (N,), of (N, 4) canonical states."""
    return physics.hamiltonian(columns(np.asarray(states, dtype=float)), params, np)


def make_vector_field(params):
    """
    Return ``f(q1, q2, p1, p2) -> (dq1, dq2, dp1, dp2)`` over columns of shape (N,).

    Hamilton's equations: the scalar core's own function (rad/s and kg m^2/s^2), with
    numpy's sin and cos, so that it is the same operations by construction.
    """
    return physics.make_vector_field(params, np.sin, np.cos)


def libm(function):
    """Return ``function`` of math (the C library's) applied elementwise to an array."""
    def over(x):
        x = np.asarray(x, dtype=float)
        return np.array(list(map(function, x.ravel().tolist()))).reshape(x.shape)
    return over


def make_forced_vector_field(params):
    """
    Return ``f(q1, q2, p1, p2, tau1, tau2) -> (dq1, dq2, dp1, dp2)`` with torques and losses.

    The scalar core's forced field over columns, without the work rate: tau1 and tau2
    (N m) are scalars or arrays of shape (N,).
    """
    forced = physics.make_forced_vector_field(params, np.sin, np.cos, libm(math.tanh),
                                              libm(math.atan))

    def f(phi1, phi2, p1, p2, tau1, tau2):
        return forced(phi1, phi2, p1, p2, tau1, tau2)[:4]

    return f


class InPlaceRK4:
    """
    RK4 over a (4, N) array, updated in place with preallocated buffers.

    The same operations as the scalar core's RK4, in the same order (x + y and
    x * y are exact to the same rounding either way round, so ``a += b`` stands for
    ``b + a``), without a new array per operation: the fast path for large N, where
    numpy's allocations and memory traffic would otherwise cost as much as the work.
    """

    def __init__(self, params, dt, n, forced=False):
        self.dt = check_dt(dt)
        self._forced = forced
        self._k = np.empty((4, 4, n))  # the four stage slopes
        self._stage = np.empty((4, n))
        self._t = np.empty((6, n))  # scratch
        self._c = physics.field_constants(params)
        # The C library's tanh and atan, as the scalar core's: numpy's own (SIMD) differ
        # from them in the last bit for some arguments.
        self._shape = libm(math.atan if self._c.atan else math.tanh)

    def _f(self, y, out, tau1=0.0, tau2=0.0):
        k = self._c
        mul, sub, sin = np.multiply, np.subtract, np.sin
        q1, q2, p1, p2 = y
        w1, w2, dp1, dp2 = out
        d, s, c, inv, m12, t0 = self._t
        sub(q1, q2, out=d)
        sin(d, out=s)
        np.cos(d, out=c)
        mul(k.beta, c, out=m12)
        m12 += k.gamma
        mul(k.beta2, s, out=t0)
        t0 *= s
        t0 += k.det0
        mul(k.two_beta_gamma, c, out=inv)
        t0 -= inv
        np.divide(1.0, t0, out=inv)
        mul(k.delta, p1, out=w1)
        mul(m12, p2, out=t0)
        w1 -= t0
        w1 *= inv
        mul(k.alpha, p2, out=w2)
        mul(m12, p1, out=t0)
        w2 -= t0
        w2 *= inv
        mul(k.beta, s, out=d)  # d is free again: the coupling builds up in it
        d *= w1
        d *= w2
        sin(q1, out=dp1)
        dp1 *= k.neg_grav1
        dp1 -= d
        sin(q2, out=dp2)
        dp2 *= k.neg_grav2
        dp2 += d
        if self._forced:
            self._losses(w1, w2, dp1, dp2, tau1, tau2)

    def _losses(self, w1, w2, dp1, dp2, tau1, tau2):
        # e1 = tau1 - b1 w1 - cf1 shape(w1 / v); e2 likewise at the elbow; dp += (e1 - e2, e2)
        k = self._c
        elbow, e1, e2, t = self._t[0], self._t[1], self._t[2], self._t[3]
        np.subtract(w2, w1, out=elbow)
        for e, tau, b, cf, w in ((e1, tau1, k.b1, k.cf1, w1), (e2, tau2, k.b2, k.cf2, elbow)):
            np.multiply(b, w, out=t)
            np.subtract(tau, t, out=e)
            if np.ndim(cf) == 0:
                if cf == 0.0:
                    continue  # exact: e - 0 cf shape(w / v) is e
                np.multiply(w, k.inv_v, out=t)
                t[:] = self._shape(t)
                t *= cf
                e -= t
                continue
            # Per pendulum: the C library's shape (element by element, the costly part)
            # only where cf is not 0, the same operations there.
            rows = np.flatnonzero(cf)
            if len(rows):
                inv_v = k.inv_v[rows] if np.ndim(k.inv_v) else k.inv_v
                e[rows] -= self._shape(w[rows] * inv_v) * cf[rows]
        dp1 += e1
        dp1 -= e2
        dp2 += e2

    def step(self, y, tau1=0.0, tau2=0.0):
        """Advance the (4, N) array ``y`` by dt in place (torques in N m when forced)."""
        dt = self.dt
        half = 0.5 * dt
        a, b, c, d = self._k
        stage = self._stage
        self._f(y, a, tau1, tau2)
        for src, dst, h in ((a, b, half), (b, c, half), (c, d, dt)):
            np.multiply(h, src, out=stage)
            stage += y
            self._f(stage, dst, tau1, tau2)
        np.add(b, c, out=stage)
        stage *= 2.0
        stage += a
        stage += d
        stage *= dt / 6.0
        y += stage


def _gl4(f, dt):
    """
    Gauss-Legendre over columns, each pendulum iterated exactly as the scalar core does.

    A pendulum whose stages have converged keeps them while the others go on, so that
    each stops at the iteration the scalar core would stop at.
    """
    (a11, a12), (a21, a22) = ((dt * a for a in row) for row in physics.GL4_A)
    eps = physics.GL4_TOLERANCE_ULPS * 2.0 ** -52
    half = 0.5 * dt

    def step(y, *inputs):
        # A step that diverges overflows on the way to its ConvergenceError: that error,
        # not numpy's warnings, is the message.
        with np.errstate(over='ignore', invalid='ignore'):
            return solve(y, *inputs)

    def solve(y, *inputs):
        k1 = np.array(f(*y, *inputs))
        k2 = k1.copy()
        y = np.array(y)
        scale = 1.0 + np.max(np.abs(y), axis=0)
        previous = np.full(y.shape[1], np.inf)
        active = np.ones(y.shape[1], dtype=bool)
        for _ in range(physics.GL4_MAX_ITERATIONS):
            new1 = np.array(f(*(y + a11 * k1 + a12 * k2), *inputs))
            new2 = np.array(f(*(y + a21 * k1 + a22 * k2), *inputs))
            change = dt * np.max(np.maximum(np.abs(new1 - k1), np.abs(new2 - k2)), axis=0)
            k1[:, active] = new1[:, active]
            k2[:, active] = new2[:, active]
            done = (change <= eps * scale) | ((change >= previous) & (change < 1e-10 * scale))
            previous = np.where(active, change, previous)
            active &= ~done
            if not active.any():
                return tuple(y + half * (k1 + k2))
        raise physics.ConvergenceError(
            f'gl4 did not converge in {physics.GL4_MAX_ITERATIONS} iterations at dt={dt!r} s '
            f'for {int(active.sum())} pendulum(s); use a smaller dt')

    return step


#: Below this many pendulums, the scalar core stepped once per pendulum beats numpy, whose
#: cost per call (about 0.4 us, some 180 calls per RK4 step) does not shrink with N:
#: 3 us per pendulum against 65 us per step here (bench_ensemble).
SMALL = 24
#: Pendulums numpy steps at a time: blocks whose buffers stay in the cache (about 2 MB
#: here) instead of streaming every operand through memory at large N.
BLOCK = 8192


#: The ways an ensemble can be stepped; all give the same numbers bit for bit.
BACKENDS = ('scalar', 'numpy', 'numba')


def default_backend(n, params, integrator):
    """
    Return the fastest backend for n pendulums.

    numba (when installed) for RK4 with shared parameters; otherwise the scalar core
    below :data:`SMALL` pendulums with shared parameters, and numpy above.
    """
    shared = isinstance(params, physics.Params)
    if shared and integrator == 'rk4' and ensemble_numba.available():
        return 'numba'
    return 'scalar' if shared and n < SMALL else 'numpy'


class Ensemble:
    """
    N pendulums with shared or per-pendulum parameters, stepped together by dt (s).

    The backend (:data:`BACKENDS`, :func:`default_backend`) decides how; they give the
    same numbers bit for bit. ``step()`` is the free step (losses ignored, as the scalar
    free step); ``step(tau1, tau2)`` the forced one with torques in N m and the losses
    of ``params``.
    """

    def __init__(self, states, params, dt, integrator=physics.DEFAULT_INTEGRATOR,
                 backend=None):
        """
        Hold (N, 4) ``states``; ``backend`` None picks the fastest for N.

        :raises ValueError: for a backend that cannot serve these parameters or this
            integrator (scalar and numba need shared parameters, numba needs rk4 and
            numba installed)
        """
        self._params = params
        self.dt = check_dt(dt)
        self.integrator = physics.check_integrator(integrator)
        if backend is not None:
            check_choice('backend', backend, BACKENDS)
        self._backend = backend
        self._set(check_states(states, _count(params)))

    @property
    def backend(self):
        """Return the backend that steps this ensemble: scalar, numpy or numba."""
        return self._kind

    @property
    def states(self):
        """Return a copy of the canonical states, shape (N, 4)."""
        if self._kind == 'scalar':
            return np.array(self._y, dtype=float)
        if self._kind == 'numba':
            return self._y.copy()
        return np.ascontiguousarray(self._y.T)

    def set_states(self, states):
        """Replace the (N, 4) states; N may change."""
        self._set(check_states(states, _count(self._params)))

    def _set(self, states):
        self._n = len(states)
        shared = isinstance(self._params, physics.Params)
        kind = self._backend or default_backend(self._n, self._params, self.integrator)
        if kind in ('scalar', 'numba') and not shared:
            raise ValueError(f'the {kind} backend takes shared parameters only')
        if kind == 'numba' and not ensemble_numba.available():
            raise ValueError('the numba backend needs numba (pip install numba)')
        if kind == 'numba' and self.integrator != 'rk4':
            raise ValueError('the numba backend steps rk4 only')
        self._kind = kind
        self._build()
        if kind == 'scalar':
            self._y = [tuple(map(float, row)) for row in states]
        elif kind == 'numba':
            self._y = np.array(states, dtype=float, order='C')
        else:
            self._y = np.ascontiguousarray(states.T)
            if self.integrator == 'rk4_joint':
                self._x = self._joint.to_joint(tuple(self._y))

    def _build(self):
        name, params, dt = self.integrator, self._params, self.dt
        if self._kind == 'numba':
            self._constants = tuple(physics.field_constants(params))
        elif self._kind == 'scalar' and name == 'rk4_joint':
            # A free and forced pair per pendulum: each carries its own joint state.
            self._pairs = [physics.make_rk4_joint_steps(params, dt) for _ in range(self._n)]
        elif self._kind == 'scalar':
            self._free = physics.make_step(name, params, dt)
            self._forced = physics.make_forced_step(name, params, dt)
        elif name == 'rk4_joint':
            self._joint = physics.JointRK4(params, dt, np, (libm(math.tanh), libm(math.atan)))
        elif name == 'rk4':
            self._blocks = []
            for start in range(0, self._n, BLOCK):
                index = slice(start, min(start + BLOCK, self._n))
                part = params if isinstance(params, physics.Params) else params.part(index)
                size = index.stop - index.start
                self._blocks.append((index, InPlaceRK4(part, dt, size),
                                     InPlaceRK4(part, dt, size, forced=True)))
        else:  # gl4 over columns
            self._free = _gl4(make_vector_field(params), dt)
            self._forced = _gl4(make_forced_vector_field(params), dt)

    def configure(self, params=None, dt=None, integrator=None):
        """
        Change parameters, dt (s) or integrator from the next step on.

        New parameters keep each pendulum's angles and angular velocities: the momenta
        are recomputed, as :meth:`dpend_ros.core.simulation.simulation.Simulation.set_params` does.
        """
        states = self.states
        if params is not None:
            # The scalar core's conversion over arrays: bit-equal ghosts on every backend.
            w = omegas(states, self._params)
            states = states_from_omega(states[:, 0], states[:, 1], w[:, 0], w[:, 1], params)
            self._params = params
        if dt is not None:
            self.dt = check_dt(dt)
        if integrator is not None:
            self.integrator = physics.check_integrator(integrator)
        self._set(states)

    def omegas(self):
        """Return the angular velocities (rad/s), shape (N, 2)."""
        return omegas(self.states, self._params)

    def angles(self):
        """Return (phi1, phi2) in rad, shape (N, 2)."""
        if self._kind == 'scalar':
            return np.array([y[:2] for y in self._y], dtype=float).reshape(-1, 2)
        if self._kind == 'numba':
            return self._y[:, :2].copy()
        return np.ascontiguousarray(self._y[:2].T)

    def step(self, tau1=None, tau2=None):
        """Advance every pendulum by dt: free, or forced when torques (N m) are given."""
        forced = tau1 is not None
        if self._kind == 'numba':
            self._numba_step(forced, tau1, tau2)
        elif self._kind == 'scalar' and self.integrator == 'rk4_joint':
            if forced:
                self._y = [pair[1](y, tau1, tau2)[0] for pair, y in zip(self._pairs, self._y)]
            else:
                self._y = [pair[0](y) for pair, y in zip(self._pairs, self._y)]
        elif self._kind == 'scalar':
            if forced:
                step = self._forced
                self._y = [step(y, tau1, tau2)[0] for y in self._y]
            else:
                step = self._free
                self._y = [step(y) for y in self._y]
        elif self.integrator == 'rk4_joint':
            self._x, _work = self._joint.advance(self._x, tau1 if forced else 0.0,
                                                 tau2 if forced else 0.0, forced)
            self._y = np.array(self._joint.to_canonical(self._x))
        elif self.integrator == 'rk4':
            for index, free, with_inputs in self._blocks:
                y = self._y[:, index]  # a view: each block is stepped in place
                if forced:
                    with_inputs.step(y, _part(tau1, index), _part(tau2, index))
                else:
                    free.step(y)
        else:
            inputs = (tau1, tau2) if forced else ()
            step = self._forced if forced else self._free
            self._y = np.array(step(tuple(self._y), *inputs))

    def _numba_step(self, forced, tau1, tau2):
        if not forced:
            ensemble_numba.rk4_steps(self._y, 1, self.dt, self._constants, False, 0.0, 0.0)
        elif np.ndim(tau1) or np.ndim(tau2):
            # Torques per pendulum: one compiled call per pendulum.
            t1, t2 = np.broadcast_to(tau1, self._n), np.broadcast_to(tau2, self._n)
            for k in range(self._n):
                ensemble_numba.rk4_steps(self._y[k:k + 1], 1, self.dt, self._constants, True,
                                         float(t1[k]), float(t2[k]))
        else:
            ensemble_numba.rk4_steps(self._y, 1, self.dt, self._constants, True,
                                     float(tau1), float(tau2))


def _part(value, index):
    """Return the block ``index`` of a per-pendulum array, or a shared scalar as it is."""
    return value[index] if np.ndim(value) else value


class RowStepper:
    """
    One step of dt (s) for each row of an (N, 4) array: free, forced, or none.

    Each row is forced with its own torques, or free, or left as it is, as a vector of
    independent simulations needs. Row i gets exactly the scalar core's step of its
    state, forced or free as given (bit for bit: test_ensemble): numba's compiled loop
    for rk4 and rk4_joint where it is installed, else numpy over the rows of each kind,
    and the scalar core for gl4 (a row whose iteration fails becomes NaN, for the caller
    to refuse). rk4_joint's rows carry their joint states as the scalar core's steps do
    (:func:`~dpend_ros.core.model.physics.make_rk4_joint_steps`).
    """

    def __init__(self, params, dt, integrator=physics.DEFAULT_INTEGRATOR):
        self._params = params
        self.dt = check_dt(dt)
        self.integrator = physics.check_integrator(integrator)
        if self.integrator == 'rk4_joint':
            self._joint = physics.JointRK4(params, self.dt, np,
                                           (libm(math.tanh), libm(math.atan)))
            # Each row's joint state, and the canonical state it was last turned into.
            self._made = self._x = None
            self.backend = 'numba' if ensemble_numba.available() else 'numpy'
            if self.backend == 'numba':
                self._joint_k = (ensemble_numba.joint_constants(params, True),
                                 ensemble_numba.joint_constants(params, False))
        elif self.integrator != 'rk4':
            self.backend = 'scalar'
            self._free = physics.make_step(self.integrator, params, self.dt)
            self._forced = physics.make_forced_step(self.integrator, params, self.dt)
        elif ensemble_numba.available():
            self.backend = 'numba'
            self._c = tuple(physics.field_constants(params))
        else:
            self.backend = 'numpy'
            # InPlaceRK4 preallocates for its row count, mostly the same step after step:
            # the last one of each kind is kept.
            self._inplace = {}

    def step(self, y, mode, tau1, tau2):
        """
        Step the rows of ``y`` (N, 4), C-ordered float64, in place.

        :param mode: (N,) int8: 0 leave the row, 1 free step, 2 forced step
        :param tau1: (N,) torques at the shoulder, N m; tau2 likewise at the elbow
        """
        if self.integrator == 'rk4_joint':
            self._step_joint(y, mode, tau1, tau2)
            return
        if self.backend == 'numba':
            ensemble_numba.rk4_rows(y, self.dt, self._c, mode, tau1, tau2)
            return
        for kind in (1, 2):
            rows = np.flatnonzero(mode == kind)
            if len(rows) == 0:
                continue
            if self.backend == 'numpy':
                count, stepper = self._inplace.get(kind, (0, None))
                if count != len(rows):
                    stepper = InPlaceRK4(self._params, self.dt, len(rows), forced=kind == 2)
                    self._inplace[kind] = (len(rows), stepper)
                part = np.ascontiguousarray(y[rows].T)
                stepper.step(part, tau1[rows], tau2[rows])
                y[rows] = part.T
                continue
            for i in rows:
                state = tuple(y[i])
                try:
                    y[i] = (self._forced(state, tau1[i], tau2[i])[0] if kind == 2
                            else self._free(state))
                except (physics.ConvergenceError, OverflowError, ValueError):
                    y[i] = math.nan

    def _step_joint(self, y, mode, tau1, tau2):
        # As make_rk4_joint_steps per row: a row that is still the state this stepper
        # made continues from its joint state; any other (a reset) is turned into one.
        if self._made is None or self._made.shape != y.shape:
            self._made = np.full(y.shape, np.nan)
            self._x = np.zeros((4, len(y)))
        if self.backend == 'numba':
            fresh = np.empty(len(y), dtype=bool)
            any_fresh = ensemble_numba.changed_rows(y, self._made, fresh) > 0
        else:
            fresh = ~(y == self._made).all(axis=1)
            any_fresh = fresh.any()
        if any_fresh:
            x = self._joint.to_joint(tuple(np.ascontiguousarray(y[fresh].T)))
            self._x[:, fresh] = np.array(x)
        if self.backend == 'numba':
            ensemble_numba.joint_rows(self._x, y, self._made, self.dt, *self._joint_k, mode,
                                      tau1, tau2)
            return
        for kind in (1, 2):
            rows = np.flatnonzero(mode == kind)
            if len(rows) == 0:
                continue
            forced = kind == 2
            x, _work = self._joint.advance(tuple(self._x[:, rows]),
                                           tau1[rows] if forced else 0.0,
                                           tau2[rows] if forced else 0.0, forced)
            self._x[:, rows] = np.array(x)
            y[rows] = np.array(self._joint.to_canonical(x)).T
            self._made[rows] = y[rows]
