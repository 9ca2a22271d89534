"""
Planar double pendulum: Hamiltonian, Hamilton's equations and fixed-step integrators.

The single source of truth for the physics of dpend_ros. numpy-free and ROS-free; the
ensemble core (:mod:`dpend_ros.core.ensemble`) runs these same functions over arrays.

Model: point masses m1 and m2 (kg) on massless rigid rods of lengths l1 and l2 (m),
gravity g (m/s^2), viscous damping b (N m s/rad) and smoothed Coulomb friction cf (N m)
at the joints, motor torques tau (N m) held over each step. The angles phi1 and phi2
(rad) are absolute, from the downward vertical, counter-clockwise positive. The canonical
state is ``(phi1, phi2, p1, p2)`` with p1 and p2 (kg m^2/s) the momenta conjugate to them.

The derivation (the mass matrix and its inverse, Hamilton's equations, the generalised
forces of joint torques and losses, why W balances H - H0 exactly, and why friction is
smoothed) is in docs/physics.md, and each function below names the equation it computes.
"""

from dataclasses import dataclass
import math
from typing import NamedTuple

from dpend_ros.core.validate import (
    check_choice, check_dt, check_nonnegative, check_positive, check_state, check_within)

#: Default bob masses (kg), rod lengths (m) and gravity (m/s^2).
DEFAULT_M1 = 1.0
DEFAULT_M2 = 1.0
DEFAULT_L1 = 1.0
DEFAULT_L2 = 1.0
DEFAULT_G = 9.80665

#: Default viscous damping (N m s/rad), Coulomb friction (N m) and the friction smoothing
#: velocity (rad/s).
DEFAULT_DAMPING = 0.0
DEFAULT_FRICTION = 0.0
DEFAULT_FRICTION_VELOCITY = 0.01

#: Name of the default integrator.
DEFAULT_INTEGRATOR = 'rk4'

#: Nodes of the 2-stage Gauss-Legendre method (fractions of the step).
_GL4_SQRT3_6 = math.sqrt(3.0) / 6.0
GL4_C = (0.5 - _GL4_SQRT3_6, 0.5 + _GL4_SQRT3_6)
#: Butcher matrix of the 2-stage Gauss-Legendre method.
GL4_A = ((0.25, 0.25 - _GL4_SQRT3_6), (0.25 + _GL4_SQRT3_6, 0.25))

#: The Gauss-Legendre fixed-point iteration stops when an update is this many ulps of the
#: state's scale, or when it stops shrinking (round-off reached).
GL4_TOLERANCE_ULPS = 4.0
#: An iteration that has not converged after this many sweeps means dt is too large.
GL4_MAX_ITERATIONS = 100


#: The parameters that H depends on, and those of the losses, in Params' field order.
CONSERVATIVE_NAMES = ('m1', 'm2', 'l1', 'l2', 'g')
LOSS_NAMES = ('b1', 'b2', 'cf1', 'cf2')
PARAM_NAMES = CONSERVATIVE_NAMES + LOSS_NAMES + ('friction_velocity',)
#: The parameters that may be 0; the others must be > 0.
NONNEGATIVE_NAMES = ('g',) + LOSS_NAMES
#: The range (in each parameter's unit) that the equations are computed soundly within:
#: beyond it, the inverse mass matrix or the energy leave the floating-point numbers
#: (1e-171 m rods divide by zero; 1e153 m ones overflow). The sim's parameter descriptors
#: take their upper bounds from here.
PARAM_BOUNDS = {
    'm1': (1e-6, 1e3), 'm2': (1e-6, 1e3), 'l1': (1e-6, 1e3), 'l2': (1e-6, 1e3),
    'g': (0.0, 1e3), 'b1': (0.0, 1e3), 'b2': (0.0, 1e3), 'cf1': (0.0, 1e3), 'cf2': (0.0, 1e3),
    'friction_velocity': (1e-9, 1e3),
}
#: Each parameter's unit, for messages and docs.
PARAM_UNITS = {'m1': 'kg', 'm2': 'kg', 'l1': 'm', 'l2': 'm', 'g': 'm/s^2', 'b1': 'N m s/rad',
               'b2': 'N m s/rad', 'cf1': 'N m', 'cf2': 'N m', 'friction_velocity': 'rad/s'}


class ConvergenceError(ArithmeticError):
    """The implicit solve of a symplectic step did not converge (dt too large)."""


@dataclass(frozen=True)
class Params:
    """
    Physical parameters, validated when built.

    :param m1: mass of the upper bob (kg), > 0
    :param m2: mass of the lower bob (kg), > 0
    :param l1: length of the upper rod (m), > 0
    :param l2: length of the lower rod (m), > 0
    :param g: gravitational acceleration (m/s^2), >= 0
    :param b1: viscous damping at the shoulder (N m s/rad), >= 0
    :param b2: viscous damping at the elbow (N m s/rad), >= 0
    :param cf1: Coulomb friction torque at the shoulder (N m), >= 0
    :param cf2: Coulomb friction torque at the elbow (N m), >= 0
    :param friction_velocity: joint speed (rad/s) over which friction is smoothed, > 0
    :raises ValueError: naming the offending quantity and its value; each must also lie
        within :data:`PARAM_BOUNDS`
    """

    m1: float = DEFAULT_M1
    m2: float = DEFAULT_M2
    l1: float = DEFAULT_L1
    l2: float = DEFAULT_L2
    g: float = DEFAULT_G
    b1: float = DEFAULT_DAMPING
    b2: float = DEFAULT_DAMPING
    cf1: float = DEFAULT_FRICTION
    cf2: float = DEFAULT_FRICTION
    friction_velocity: float = DEFAULT_FRICTION_VELOCITY

    def __post_init__(self):
        for name in PARAM_NAMES:
            check = check_nonnegative if name in NONNEGATIVE_NAMES else check_positive
            value = check(name, getattr(self, name))
            object.__setattr__(self, name, check_within(name, value, *PARAM_BOUNDS[name],
                                                        PARAM_UNITS[name]))

    @property
    def conservative(self):
        """Return (m1, m2, l1, l2, g): the parameters that H depends on."""
        return tuple(getattr(self, name) for name in CONSERVATIVE_NAMES)

    @property
    def lossless(self):
        """Return True when there is no damping and no friction."""
        return not (self.b1 or self.b2 or self.cf1 or self.cf2)


def momentum_to_omega(state, params, lib=math):
    """
    Angular velocities (rad/s) ``(omega1, omega2)`` of a canonical state.

    ``lib`` gives sin and cos: numpy's make this (and the functions below that take it)
    the ensemble core's, over arrays, operation for operation.
    """
    phi1, phi2, p1, p2 = state
    m2, l1, l2 = params.m2, params.l1, params.l2
    d = phi1 - phi2
    c = lib.cos(d)
    s = lib.sin(d)
    den = params.m1 + m2 * s * s
    omega1 = (l2 * p1 - l1 * c * p2) / (l1 * l1 * l2 * den)
    omega2 = ((params.m1 + m2) * l1 * p2 - m2 * l2 * c * p1) / (m2 * l1 * l2 * l2 * den)
    return omega1, omega2


def omega_to_momentum(phi1, phi2, omega1, omega2, params, lib=math):
    """Canonical momenta (kg m^2/s) ``(p1, p2)`` for angles (rad) and velocities (rad/s)."""
    m2, l1, l2 = params.m2, params.l1, params.l2
    coupling = m2 * l1 * l2 * lib.cos(phi1 - phi2)
    p1 = (params.m1 + m2) * l1 * l1 * omega1 + coupling * omega2
    p2 = m2 * l2 * l2 * omega2 + coupling * omega1
    return p1, p2


def state_from_omega(phi1, phi2, omega1, omega2, params):
    """Canonical state ``(phi1, phi2, p1, p2)`` from angles (rad) and velocities (rad/s)."""
    return (float(phi1), float(phi2)) + omega_to_momentum(phi1, phi2, omega1, omega2, params)


def kinetic_energy_omega(phi1, phi2, omega1, omega2, params):
    """Kinetic energy T (J) from angles (rad) and angular velocities (rad/s)."""
    m2, l1, l2 = params.m2, params.l1, params.l2
    return (0.5 * (params.m1 + m2) * l1 * l1 * omega1 * omega1
            + 0.5 * m2 * l2 * l2 * omega2 * omega2
            + m2 * l1 * l2 * omega1 * omega2 * math.cos(phi1 - phi2))


def potential_energy(phi1, phi2, params, lib=math):
    """Potential energy U (J), zero with both rods horizontal at the pivot's height."""
    return -params.g * ((params.m1 + params.m2) * params.l1 * lib.cos(phi1)
                        + params.m2 * params.l2 * lib.cos(phi2))


def kinetic_energy(state, params, lib=math):
    """Kinetic energy T (J) of a canonical state, 1/2 p.omega."""
    omega1, omega2 = momentum_to_omega(state, params, lib)
    return 0.5 * (state[2] * omega1 + state[3] * omega2)


def hamiltonian(state, params, lib=math):
    """Hamiltonian H = T + U (J) of a canonical state."""
    return (kinetic_energy(state, params, lib)
            + potential_energy(state[0], state[1], params, lib))


def positions(phi1, phi2, params):
    """Return the bob coordinates ``(x1, y1, x2, y2)`` in m, pivot at the origin, y up."""
    x1 = params.l1 * math.sin(phi1)
    y1 = -params.l1 * math.cos(phi1)
    return x1, y1, x1 + params.l2 * math.sin(phi2), y1 - params.l2 * math.cos(phi2)


class FieldConstants(NamedTuple):
    """
    The constants of Hamilton's equations for one set of parameters, computed once.

    Every integrator of the package (this module's, the ensemble core's numpy and numba
    loops) takes them from :func:`field_constants`, so that all compute the same numbers.
    """

    m1: float
    m2: float
    l1: float
    l2: float
    k_w1: float  #: 1 / (l1^2 l2), 1/m^3
    k_w2: float  #: 1 / (m2 l1 l2^2), 1/(kg m^3)
    k_a: float  #: 1 / (l1 l2), 1/m^2
    total_l1: float  #: (m1 + m2) l1, kg m
    m2_l2: float  #: m2 l2, kg m
    neg_grav1: float  #: -(m1 + m2) g l1, N m
    neg_grav2: float  #: -m2 g l2, N m
    b1: float
    b2: float
    cf1: float
    cf2: float
    inv_v: float  #: 1 / friction_velocity, s/rad


def field_constants(params):
    """Return the :class:`FieldConstants` of ``params`` (Params, or per-pendulum arrays)."""
    m1, m2, l1, l2, g = params.m1, params.m2, params.l1, params.l2, params.g
    total = m1 + m2
    return FieldConstants(
        m1, m2, l1, l2, 1.0 / (l1 * l1 * l2), 1.0 / (m2 * l1 * l2 * l2), 1.0 / (l1 * l2),
        total * l1, m2 * l2, -(total * g * l1), -(m2 * g * l2), params.b1, params.b2,
        params.cf1, params.cf2, 1.0 / params.friction_velocity)


def make_vector_field(params, sin=math.sin, cos=math.cos):
    """
    Return ``f(phi1, phi2, p1, p2) -> (dphi1, dphi2, dp1, dp2)`` for ``params``.

    The constants are bound once, because the integrators call f millions of times.
    ``sin`` and ``cos`` may be numpy's: f is then the ensemble core's, over arrays, with
    the same operations in the same order (:mod:`dpend_ros.core.ensemble`).
    """
    k = field_constants(params)
    m1, m2, l1, l2, k_w1, k_w2, k_a, total_l1, m2_l2, neg_grav1, neg_grav2 = k[:11]

    def f(phi1, phi2, p1, p2):
        d = phi1 - phi2
        s = sin(d)
        c = cos(d)
        inv = 1.0 / (m1 + m2 * s * s)
        w1 = (l2 * p1 - l1 * c * p2) * k_w1 * inv
        w2 = (total_l1 * p2 - m2_l2 * c * p1) * k_w2 * inv
        a_minus_b = (p1 * p2 * k_a - m2 * c * (p1 * w1 + p2 * w2)) * s * inv
        return w1, w2, neg_grav1 * sin(phi1) - a_minus_b, neg_grav2 * sin(phi2) + a_minus_b

    return f


def joint_torques(omega1, omega2, tau1, tau2, params):
    """
    Net torques (N m) ``(e1, e2)`` at the shoulder and the elbow: motor less losses.

    :param omega1: absolute angular velocity of rod 1 (rad/s), the shoulder's speed
    :param omega2: absolute angular velocity of rod 2 (rad/s); the elbow turns at
        omega2 - omega1
    :param tau1: motor torque at the shoulder (N m)
    :param tau2: motor torque at the elbow (N m)
    """
    elbow = omega2 - omega1
    v = params.friction_velocity
    return (tau1 - params.b1 * omega1 - params.cf1 * math.tanh(omega1 / v),
            tau2 - params.b2 * elbow - params.cf2 * math.tanh(elbow / v))


def generalised_forces(omega1, omega2, tau1, tau2, params):
    """
    Generalised forces (N m) ``(Q1, Q2)`` on the absolute angles phi1 and phi2.

    Q1 = e1 - e2 and Q2 = e2 for the net joint torques of :func:`joint_torques`.
    """
    e1, e2 = joint_torques(omega1, omega2, tau1, tau2, params)
    return e1 - e2, e2


def input_power(omega1, omega2, tau1, tau2):
    """Mechanical power (W) of the motor torques (N m) at velocities omega (rad/s)."""
    return tau1 * omega1 + tau2 * (omega2 - omega1)


def make_forced_vector_field(params, sin=math.sin, cos=math.cos, tanh=math.tanh):
    """
    Return ``f(phi1, phi2, p1, p2, tau1, tau2) -> (dphi1, dphi2, dp1, dp2, dW)``.

    Hamilton's equations with the generalised forces Q of the motor torques tau (N m),
    damping and friction added to dp/dt (kg m^2/s^2); dW = Q . omega (W) is the power
    that W, the work of those forces, integrates. As :func:`make_vector_field`, the
    functions may be numpy's.
    """
    conservative = make_vector_field(params, sin, cos)
    b1, b2, cf1, cf2, inv_v = field_constants(params)[11:]

    def f(phi1, phi2, p1, p2, tau1, tau2):
        w1, w2, dp1, dp2 = conservative(phi1, phi2, p1, p2)
        elbow = w2 - w1
        e1 = tau1 - b1 * w1 - cf1 * tanh(w1 * inv_v)
        e2 = tau2 - b2 * elbow - cf2 * tanh(elbow * inv_v)
        return w1, w2, dp1 + e1 - e2, dp2 + e2, e1 * w1 + e2 * elbow

    return f


def vector_field(state, params):
    """Hamilton's equations (dH/dp, -dH/dphi) at ``state``: rad/s and kg m^2/s^2."""
    return make_vector_field(params)(*state)


def make_rk4_step(params, dt):
    """
    Return ``step(state) -> state`` advancing by dt (s) with classical RK4.

    The write-up's Y1..Y4 scheme, its eqs. (19)-(23) (docs/physics.md).
    """
    dt = check_dt(dt)
    f = make_vector_field(params)
    half = 0.5 * dt
    sixth = dt / 6.0

    def step(state):
        q1, q2, p1, p2 = state
        a1, a2, a3, a4 = f(q1, q2, p1, p2)
        b1, b2, b3, b4 = f(q1 + half * a1, q2 + half * a2, p1 + half * a3, p2 + half * a4)
        c1, c2, c3, c4 = f(q1 + half * b1, q2 + half * b2, p1 + half * b3, p2 + half * b4)
        d1, d2, d3, d4 = f(q1 + dt * c1, q2 + dt * c2, p1 + dt * c3, p2 + dt * c4)
        return (q1 + sixth * (a1 + 2.0 * (b1 + c1) + d1),
                q2 + sixth * (a2 + 2.0 * (b2 + c2) + d2),
                p1 + sixth * (a3 + 2.0 * (b3 + c3) + d3),
                p2 + sixth * (a4 + 2.0 * (b4 + c4) + d4))

    return step


def make_forced_rk4_step(params, dt):
    """
    Return ``step(state, tau1, tau2) -> (state, dW)``: RK4 with torques held over dt (s).

    tau1 and tau2 (N m) stay constant over the step. dW (J) is the work of the
    generalised forces over the step, from the same four stages as the state.
    """
    dt = check_dt(dt)
    f = make_forced_vector_field(params)
    half = 0.5 * dt
    sixth = dt / 6.0

    def step(state, tau1, tau2):
        q1, q2, p1, p2 = state
        a1, a2, a3, a4, a5 = f(q1, q2, p1, p2, tau1, tau2)
        b1, b2, b3, b4, b5 = f(q1 + half * a1, q2 + half * a2, p1 + half * a3,
                               p2 + half * a4, tau1, tau2)
        c1, c2, c3, c4, c5 = f(q1 + half * b1, q2 + half * b2, p1 + half * b3,
                               p2 + half * b4, tau1, tau2)
        d1, d2, d3, d4, d5 = f(q1 + dt * c1, q2 + dt * c2, p1 + dt * c3, p2 + dt * c4,
                               tau1, tau2)
        return ((q1 + sixth * (a1 + 2.0 * (b1 + c1) + d1),
                 q2 + sixth * (a2 + 2.0 * (b2 + c2) + d2),
                 p1 + sixth * (a3 + 2.0 * (b3 + c3) + d3),
                 p2 + sixth * (a4 + 2.0 * (b4 + c4) + d4)),
                sixth * (a5 + 2.0 * (b5 + c5) + d5))

    return step


def _gl4_stages(f, dt):
    """
    Return ``solve(y, *inputs) -> (k1, k2)``: the converged Gauss-Legendre stage slopes.

    Only the first four slopes (the state's) enter the implicit equations; any further
    ones (the work) are carried along at the converged stages.
    """
    (a11, a12), (a21, a22) = ((dt * a for a in row) for row in GL4_A)
    eps = GL4_TOLERANCE_ULPS * 2.0 ** -52

    def solve(y, *inputs):
        k1 = k2 = f(*y, *inputs)
        scale = 1.0 + max(abs(v) for v in y)
        previous = math.inf
        for _ in range(GL4_MAX_ITERATIONS):
            y1 = [y[i] + a11 * k1[i] + a12 * k2[i] for i in range(4)]
            y2 = [y[i] + a21 * k1[i] + a22 * k2[i] for i in range(4)]
            new1 = f(*y1, *inputs)
            new2 = f(*y2, *inputs)
            change = dt * max(max(abs(new1[i] - k1[i]), abs(new2[i] - k2[i]))
                              for i in range(4))
            k1, k2 = new1, new2
            if change <= eps * scale or (change >= previous and change < 1e-10 * scale):
                return k1, k2
            previous = change
        raise ConvergenceError(
            f'gl4 did not converge in {GL4_MAX_ITERATIONS} iterations at dt={dt!r} s; '
            'use a smaller dt')

    return solve


def make_gl4_step(params, dt):
    """
    Return ``step(state) -> state`` advancing by dt (s) with 2-stage Gauss-Legendre.

    The method is implicit, symplectic, symmetric and of order 4. Its stage equations are
    solved by fixed-point iteration to round-off at every step.

    :raises ConvergenceError: from ``step`` when dt is too large for the iteration.
    """
    dt = check_dt(dt)
    solve = _gl4_stages(make_vector_field(params), dt)
    half = 0.5 * dt

    def step(state):
        k1, k2 = solve(state)
        return tuple(state[i] + half * (k1[i] + k2[i]) for i in range(4))

    return step


def make_forced_gl4_step(params, dt):
    """
    Return ``step(state, tau1, tau2) -> (state, dW)``: Gauss-Legendre with held torques.

    As :func:`make_forced_rk4_step`, with the stages of :func:`make_gl4_step`. With
    damping or friction the method is no longer symplectic, but stays of order 4.

    :raises ConvergenceError: from ``step`` when dt is too large for the iteration.
    """
    dt = check_dt(dt)
    solve = _gl4_stages(make_forced_vector_field(params), dt)
    half = 0.5 * dt

    def step(state, tau1, tau2):
        k1, k2 = solve(state, tau1, tau2)
        return (tuple(state[i] + half * (k1[i] + k2[i]) for i in range(4)),
                half * (k1[4] + k2[4]))

    return step


#: Integrators by name: each maps (params, dt) to a free step function ``step(state)``,
#: which ignores damping and friction.
INTEGRATORS = {
    'rk4': make_rk4_step,
    'gl4': make_gl4_step,
}
#: The same integrators with inputs and losses: ``step(state, tau1, tau2) -> (state, dW)``.
FORCED_INTEGRATORS = {
    'rk4': make_forced_rk4_step,
    'gl4': make_forced_gl4_step,
}


#: The integrators' names, in the order messages list them.
INTEGRATOR_NAMES = tuple(sorted(INTEGRATORS))


def check_integrator(name):
    """Return ``name`` if it names an integrator, else raise ValueError listing them."""
    return check_choice('integrator', name, INTEGRATOR_NAMES)


def make_step(name, params, dt):
    """
    Return the free step function of integrator ``name`` for ``params`` and dt (s).

    :raises ValueError: for an unknown name or an invalid dt
    """
    return INTEGRATORS[check_integrator(name)](params, dt)


def make_forced_step(name, params, dt):
    """
    Return the forced step function (torques, damping, friction) of integrator ``name``.

    :raises ValueError: for an unknown name or an invalid dt
    """
    return FORCED_INTEGRATORS[check_integrator(name)](params, dt)


def integrate(state, params, dt, n_steps, integrator=DEFAULT_INTEGRATOR):
    """Advance ``state`` by ``n_steps`` free steps of dt (s) and return the final state."""
    state = check_state(state)
    step = make_step(integrator, params, dt)
    for _ in range(n_steps):
        state = step(state)
    return state


def integrate_forced(state, params, dt, n_steps, tau=(0.0, 0.0), work=0.0,
                     integrator=DEFAULT_INTEGRATOR):
    """
    Advance ``state`` by ``n_steps`` forced steps of dt (s) under constant torques tau.

    Returns the final state and the work W (J) accumulated on top of ``work``.
    """
    state = check_state(state)
    step = make_forced_step(integrator, params, dt)
    tau1, tau2 = tau
    for _ in range(n_steps):
        state, done = step(state, tau1, tau2)
        work += done
    return state, work
