"""
Planar double pendulum: Hamiltonian, Hamilton's equations and fixed-step integrators.

The single source of truth for the physics of dpend_ros. numpy-free and ROS-free; the
ensemble core (:mod:`dpend_ros.core.model.ensemble`) runs these same functions over arrays.

Model: two rigid links of masses m1 and m2 (kg) and lengths l1 and l2 (m), the joint to
centre-of-mass distances r1 and r2 (m), inertias I1 and I2 about their joints (kg m^2),
a motor inertia Ir (kg m^2) behind a gear ratio gr entering the mass matrix as the dfki
double_pendulum plant has it, gravity g (m/s^2), viscous damping b (N m s/rad) and
smoothed Coulomb friction cf (N m) at the joints, motor torques tau (N m) held over each
step. The defaults are point masses at the rods' ends (r = l, I = m r^2, Ir = 0). The
angles phi1 and phi2 (rad) are absolute, from the downward vertical, counter-clockwise
positive. The canonical state is ``(phi1, phi2, p1, p2)`` with p1 and p2 (kg m^2/s) the
momenta conjugate to them, and H = 1/2 p^T M(phi1 - phi2)^-1 p + V(phi1, phi2).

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

#: Link geometry: 0 stands for the point mass's value, r = l (m) and I = m r^2 (kg m^2).
DEFAULT_COM = 0.0
DEFAULT_INERTIA = 0.0
#: Motor inertia (kg m^2) and gear ratio, as the dfki plant's defaults (Ir = 0: no motor).
DEFAULT_MOTOR_INERTIA = 0.0
DEFAULT_GEAR_RATIO = 6.0
#: The shapes of smoothed Coulomb friction, cf shape(w / friction_velocity): tanh (ours,
#: saturating at cf) and atan (the dfki plant's cf atan(100 w) at friction_velocity 0.01,
#: saturating at cf pi / 2). A phase_state sample carries a shape as its index here.
FRICTION_SHAPES = ('tanh', 'atan')
DEFAULT_FRICTION_SHAPE = 'tanh'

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


#: The parameters that H depends on (the point-mass model's, then the rigid links'), and
#: those of the losses.
POINT_MASS_NAMES = ('m1', 'm2', 'l1', 'l2', 'g')
LINK_NAMES = ('r1', 'r2', 'I1', 'I2', 'Ir', 'gr')
CONSERVATIVE_NAMES = POINT_MASS_NAMES + LINK_NAMES
LOSS_NAMES = ('b1', 'b2', 'cf1', 'cf2')
#: Every parameter, in Params' field order: the point-mass model's ten first, as they
#: were, and the rigid links' appended, so that positional Params(...) calls still hold.
PARAM_NAMES = (POINT_MASS_NAMES + LOSS_NAMES + ('friction_velocity',) + LINK_NAMES
               + ('friction_shape',))
#: The numeric parameters that may be 0; the others must be > 0.
NONNEGATIVE_NAMES = ('g',) + LOSS_NAMES + LINK_NAMES
#: Damping and friction may be negative in Params (they then put energy in, and W still
#: balances H - H0), as the robustness leaderboards vary them through 0. The sim refuses
#: them (core.config): PARAM_BOUNDS holds the sim's ranges.
SIGNED_NAMES = LOSS_NAMES
#: The range (in each parameter's unit) that the equations are computed soundly within:
#: beyond it, the inverse mass matrix or the energy leave the floating-point numbers
#: (1e-171 m rods divide by zero; 1e153 m ones overflow). The sim's parameter descriptors
#: take their upper bounds from here.
PARAM_BOUNDS = {
    'm1': (1e-6, 1e3), 'm2': (1e-6, 1e3), 'l1': (1e-6, 1e3), 'l2': (1e-6, 1e3),
    'g': (0.0, 1e3), 'b1': (0.0, 1e3), 'b2': (0.0, 1e3), 'cf1': (0.0, 1e3), 'cf2': (0.0, 1e3),
    'friction_velocity': (1e-9, 1e3),
    'r1': (0.0, 1e3), 'r2': (0.0, 1e3), 'I1': (0.0, 1e9), 'I2': (0.0, 1e9),
    'Ir': (0.0, 1e3), 'gr': (0.0, 1e3),
}
#: Each parameter's unit, for messages and docs.
PARAM_UNITS = {'m1': 'kg', 'm2': 'kg', 'l1': 'm', 'l2': 'm', 'g': 'm/s^2', 'b1': 'N m s/rad',
               'b2': 'N m s/rad', 'cf1': 'N m', 'cf2': 'N m', 'friction_velocity': 'rad/s',
               'r1': 'm', 'r2': 'm', 'I1': 'kg m^2', 'I2': 'kg m^2', 'Ir': 'kg m^2', 'gr': ''}
#: The least determinant of the mass matrix over all angles, relative to the product of
#: its diagonal: below it the plant is not a body (I2 far below m2 r2^2, say), and its
#: inverse would amplify round-off without bound.
MIN_DETERMINANT = 1e-9


class ConvergenceError(ArithmeticError):
    """The implicit solve of a symplectic step did not converge (dt too large)."""


@dataclass(frozen=True, eq=False)
class Params:
    """
    Physical parameters, validated when built; equal when they describe the same plant.

    :param m1: mass of the upper bob (kg), > 0
    :param m2: mass of the lower bob (kg), > 0
    :param l1: length of the upper rod (m), > 0
    :param l2: length of the lower rod (m), > 0
    :param g: gravitational acceleration (m/s^2), >= 0
    :param b1: viscous damping at the shoulder (N m s/rad); < 0 puts energy in
    :param b2: viscous damping at the elbow (N m s/rad)
    :param cf1: Coulomb friction torque at the shoulder (N m); < 0 puts energy in
    :param cf2: Coulomb friction torque at the elbow (N m)
    :param friction_velocity: joint speed (rad/s) over which friction is smoothed, > 0
    :param r1: distance from the shoulder to link 1's centre of mass (m), >= 0; 0 for l1
    :param r2: distance from the elbow to link 2's centre of mass (m), >= 0; 0 for l2
    :param I1: inertia of link 1 about the shoulder (kg m^2), >= 0; 0 for m1 r1^2
    :param I2: inertia of link 2 about the elbow (kg m^2), >= 0; 0 for m2 r2^2
    :param Ir: motor (rotor) inertia (kg m^2), >= 0
    :param gr: gear ratio between each motor and its joint, >= 0
    :param friction_shape: a name of :data:`FRICTION_SHAPES`, or its index
    :raises ValueError: naming the offending quantity and its value; each must also lie
        within :data:`PARAM_BOUNDS`, and the mass matrix must be positive definite at
        every angle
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
    r1: float = DEFAULT_COM
    r2: float = DEFAULT_COM
    I1: float = DEFAULT_INERTIA
    I2: float = DEFAULT_INERTIA
    Ir: float = DEFAULT_MOTOR_INERTIA
    gr: float = DEFAULT_GEAR_RATIO
    friction_shape: str = DEFAULT_FRICTION_SHAPE

    def __post_init__(self):
        for name in PARAM_BOUNDS:
            low, high = PARAM_BOUNDS[name]
            if name in SIGNED_NAMES:
                value = check_within(name, getattr(self, name), -high, high,
                                     PARAM_UNITS[name])
            else:
                check = check_nonnegative if name in NONNEGATIVE_NAMES else check_positive
                value = check_within(name, check(name, getattr(self, name)), low, high,
                                     PARAM_UNITS[name])
            object.__setattr__(self, name, value)
        object.__setattr__(self, 'friction_shape', check_friction_shape(self.friction_shape))
        # Computed once: the energies and conversions of every sample need them.
        object.__setattr__(self, '_constants', _field_constants(self))
        check_mass_matrix(self)

    @property
    def com1(self):
        """Return link 1's centre-of-mass distance from the shoulder (m), r1 or l1."""
        return self.r1 or self.l1

    @property
    def com2(self):
        """Return link 2's centre-of-mass distance from the elbow (m), r2 or l2."""
        return self.r2 or self.l2

    @property
    def inertia1(self):
        """Return link 1's inertia about the shoulder (kg m^2), I1 or m1 com1^2."""
        return self.I1 or self.m1 * self.com1 * self.com1

    @property
    def inertia2(self):
        """Return link 2's inertia about the elbow (kg m^2), I2 or m2 com2^2."""
        return self.I2 or self.m2 * self.com2 * self.com2

    @property
    def shape_index(self):
        """Return the friction shape's index in :data:`FRICTION_SHAPES`."""
        return FRICTION_SHAPES.index(self.friction_shape)

    @property
    def conservative(self):
        """
        Return the values of :data:`CONSERVATIVE_NAMES`, those that H depends on.

        The link values are those in force: r1 = 0 reads as l1, and so on.
        """
        return (self.m1, self.m2, self.l1, self.l2, self.g, self.com1, self.com2,
                self.inertia1, self.inertia2, self.Ir, self.gr)

    def _key(self):
        return self.conservative + (self.b1, self.b2, self.cf1, self.cf2,
                                    self.friction_velocity, self.friction_shape)

    def __eq__(self, other):
        """Return True when ``other`` is the same plant (r1 = 0 equals r1 = l1, ...)."""
        if not isinstance(other, Params):
            return NotImplemented
        return self._key() == other._key()

    def __hash__(self):
        return hash(self._key())

    @property
    def lossless(self):
        """Return True when there is no damping and no friction."""
        return not (self.b1 or self.b2 or self.cf1 or self.cf2)


def check_friction_shape(value):
    """Return the name of a friction shape given by name or by index (a phase_state field)."""
    if isinstance(value, (int, float)) and not isinstance(value, bool) and value in (0, 1):
        return FRICTION_SHAPES[int(value)]
    return check_choice('friction_shape', value, FRICTION_SHAPES)


def check_mass_matrix(params):
    """
    Raise ValueError unless the mass matrix of ``params`` is positive definite at every angle.

    Its determinant, det0 + beta^2 sin^2 d - 2 beta gamma cos d (:class:`FieldConstants`),
    is least at cos d = sign(beta gamma).
    """
    k = field_constants(params)
    least = k.det0 - abs(k.two_beta_gamma)
    # Relative to alpha delta; and its reciprocal finite, which a determinant of
    # subnormal inertias (5e-324 kg m^2) is not, whatever its sign.
    if not (least > MIN_DETERMINANT * k.alpha * k.delta and math.isfinite(1.0 / least)):
        raise ValueError(
            f'the mass matrix of r1 = {params.com1!r} m, r2 = {params.com2!r} m, '
            f'I1 = {params.inertia1!r} kg m^2, I2 = {params.inertia2!r} kg m^2, Ir = '
            f'{params.Ir!r} kg m^2 and gr = {params.gr!r} (with m2 = {params.m2!r} kg, '
            f'l1 = {params.l1!r} m) is not positive definite at every angle, or too near '
            'singular to invert: no rigid body has these (I2 below about m2 r2^2?)')


def mass_matrix(phi1, phi2, params, lib=math):
    """
    Return the mass matrix ((M11, M12), (M12, M22)) in kg m^2 on the absolute angles (rad).

    T = 1/2 omega^T M omega. M11 and M22 are constant; M12 = beta cos(phi1 - phi2) + gamma
    (:class:`FieldConstants`). ``lib`` gives cos.
    """
    k = field_constants(params)
    m12 = k.beta * lib.cos(phi1 - phi2) + k.gamma
    return (k.alpha, m12), (m12, k.delta)


def momentum_to_omega(state, params, lib=math):
    """
    Angular velocities (rad/s) ``(omega1, omega2)`` of a canonical state: M^-1 p.

    ``lib`` gives sin and cos: numpy's make this (and the functions below that take it)
    the ensemble core's, over arrays, operation for operation.
    """
    phi1, phi2, p1, p2 = state
    k = field_constants(params)
    d = phi1 - phi2
    c = lib.cos(d)
    s = lib.sin(d)
    m12 = k.beta * c + k.gamma
    inv = 1.0 / (k.det0 + k.beta2 * s * s - k.two_beta_gamma * c)
    return (k.delta * p1 - m12 * p2) * inv, (k.alpha * p2 - m12 * p1) * inv


def omega_to_momentum(phi1, phi2, omega1, omega2, params, lib=math):
    """Canonical momenta (kg m^2/s) ``(p1, p2)`` = M omega for angles (rad) and rad/s."""
    k = field_constants(params)
    m12 = k.beta * lib.cos(phi1 - phi2) + k.gamma
    return k.alpha * omega1 + m12 * omega2, m12 * omega1 + k.delta * omega2


def state_from_omega(phi1, phi2, omega1, omega2, params):
    """Canonical state ``(phi1, phi2, p1, p2)`` from angles (rad) and velocities (rad/s)."""
    return (float(phi1), float(phi2)) + omega_to_momentum(phi1, phi2, omega1, omega2, params)


def kinetic_energy_omega(phi1, phi2, omega1, omega2, params):
    """Kinetic energy T = 1/2 omega^T M omega (J) from angles (rad) and velocities (rad/s)."""
    k = field_constants(params)
    return (0.5 * k.alpha * omega1 * omega1 + 0.5 * k.delta * omega2 * omega2
            + (k.beta * math.cos(phi1 - phi2) + k.gamma) * omega1 * omega2)


def potential_energy(phi1, phi2, params, lib=math):
    """Potential energy V (J), zero with both links horizontal at the pivot's height."""
    k = field_constants(params)
    return k.neg_grav1 * lib.cos(phi1) + k.neg_grav2 * lib.cos(phi2)


def kinetic_energy(state, params, lib=math):
    """Kinetic energy T (J) of a canonical state, 1/2 p.omega."""
    omega1, omega2 = momentum_to_omega(state, params, lib)
    return 0.5 * (state[2] * omega1 + state[3] * omega2)


def hamiltonian(state, params, lib=math):
    """Hamiltonian H = T + V (J) of a canonical state."""
    return hamiltonian_at(state, momentum_to_omega(state, params, lib), params, lib)


def hamiltonian_at(state, omega, params, lib=math):
    """
    Hamiltonian H = T + V (J) of a canonical state whose velocities are known.

    :param omega: (omega1, omega2) in rad/s, :func:`momentum_to_omega` of ``state``: H is
        then :func:`hamiltonian`'s, bit for bit, without making them again
    """
    return (0.5 * (state[2] * omega[0] + state[3] * omega[1])
            + potential_energy(state[0], state[1], params, lib))


def positions(phi1, phi2, params):
    """Return the bob coordinates ``(x1, y1, x2, y2)`` in m, pivot at the origin, y up."""
    x1 = params.l1 * math.sin(phi1)
    y1 = -params.l1 * math.cos(phi1)
    return x1, y1, x1 + params.l2 * math.sin(phi2), y1 - params.l2 * math.cos(phi2)


class FieldConstants(NamedTuple):
    """
    The constants of Hamilton's equations for one set of parameters, computed once.

    The mass matrix on the absolute angles is ((alpha, m12), (m12, delta)) with
    m12 = beta cos d + gamma and d = phi1 - phi2 (docs/physics.md derives it from the dfki
    plant's matrix on the relative angle). Its determinant is
    det0 + beta^2 sin^2 d - 2 beta gamma cos d, with det0 = alpha delta - beta^2 - gamma^2
    computed without the cancellation that alpha delta - beta^2 suffers for point masses.
    Every integrator of the package (this module's, the ensemble core's numpy and numba
    loops) takes them from :func:`field_constants`, so that all compute the same numbers.
    """

    alpha: float  #: I1 + m2 l1^2 + (2 gr^2 + 2 gr + 1) Ir, kg m^2
    delta: float  #: I2 + gr^2 Ir, kg m^2
    beta: float  #: m2 l1 r2, kg m^2
    gamma: float  #: -gr (gr + 1) Ir, kg m^2
    det0: float  #: alpha delta - beta^2 - gamma^2, kg^2 m^4
    beta2: float  #: beta^2, kg^2 m^4
    two_beta_gamma: float  #: 2 beta gamma, kg^2 m^4
    neg_grav1: float  #: -(m1 r1 + m2 l1) g, N m
    neg_grav2: float  #: -m2 r2 g, N m
    b1: float
    b2: float
    cf1: float
    cf2: float
    inv_v: float  #: 1 / friction_velocity, s/rad
    atan: float  #: 1.0 when friction is cf atan(w / v), 0.0 when cf tanh(w / v)


def field_constants(params):
    """
    Return the :class:`FieldConstants` of ``params``.

    :param params: a :class:`Params`, or anything with its fields and properties as
        per-pendulum arrays (:class:`dpend_ros.core.model.ensemble.EnsembleParams`)
    """
    if isinstance(params, Params):
        return params._constants
    return _field_constants(params)


def _field_constants(params):
    m1, m2, l1, g, ir, gr = params.m1, params.m2, params.l1, params.g, params.Ir, params.gr
    r1, r2, i1, i2 = params.com1, params.com2, params.inertia1, params.inertia2
    motor1 = ir * (2.0 * gr * gr + 2.0 * gr + 1.0)
    motor2 = gr * gr * ir
    alpha = i1 + m2 * l1 * l1 + motor1
    delta = i2 + motor2
    beta = m2 * l1 * r2
    gamma = -(gr * (gr + 1.0) * ir)
    # alpha delta - beta^2 = (I1 + motor1) delta + m2 l1^2 (I2 - m2 r2^2 + motor2): the
    # second term is exactly 0 for a point mass rather than a difference of near equals.
    det0 = ((i1 + motor1) * delta + m2 * l1 * l1 * ((i2 - m2 * r2 * r2) + motor2)
            - gamma * gamma)
    return FieldConstants(
        alpha, delta, beta, gamma, det0, beta * beta, 2.0 * beta * gamma,
        -((m1 * r1 + m2 * l1) * g), -(m2 * r2 * g), params.b1, params.b2, params.cf1,
        params.cf2, 1.0 / params.friction_velocity, params.shape_index * 1.0)


def make_vector_field(params, sin=math.sin, cos=math.cos):
    """
    Return ``f(phi1, phi2, p1, p2) -> (dphi1, dphi2, dp1, dp2)`` for ``params``.

    omega = M^-1 p, and dp/dt = -dV/dphi -+ beta sin(d) omega1 omega2 (the derivative of
    1/2 p^T M^-1 p in d = phi1 - phi2). The constants are bound once, because the
    integrators call f millions of times. ``sin`` and ``cos`` may be numpy's: f is then
    the ensemble core's, over arrays, with the same operations in the same order
    (:mod:`dpend_ros.core.model.ensemble`).
    """
    k = field_constants(params)
    alpha, delta, beta, gamma, det0, beta2, two_bg, neg_grav1, neg_grav2 = k[:9]

    def f(phi1, phi2, p1, p2):
        d = phi1 - phi2
        s = sin(d)
        c = cos(d)
        m12 = beta * c + gamma
        inv = 1.0 / (det0 + beta2 * s * s - two_bg * c)
        w1 = (delta * p1 - m12 * p2) * inv
        w2 = (alpha * p2 - m12 * p1) * inv
        coupling = beta * s * w1 * w2
        return w1, w2, neg_grav1 * sin(phi1) - coupling, neg_grav2 * sin(phi2) + coupling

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
    inv_v = 1.0 / params.friction_velocity
    shape = math.atan if params.friction_shape == 'atan' else math.tanh
    return (tau1 - params.b1 * omega1 - params.cf1 * shape(omega1 * inv_v),
            tau2 - params.b2 * elbow - params.cf2 * shape(elbow * inv_v))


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


def make_forced_vector_field(params, sin=math.sin, cos=math.cos, tanh=math.tanh,
                             atan=math.atan):
    """
    Return ``f(phi1, phi2, p1, p2, tau1, tau2) -> (dphi1, dphi2, dp1, dp2, dW)``.

    Hamilton's equations with the generalised forces Q of the motor torques tau (N m),
    damping and friction added to dp/dt (kg m^2/s^2); dW = Q . omega (W) is the power
    that W, the work of those forces, integrates. As :func:`make_vector_field`, the
    functions may be numpy's.
    """
    conservative = make_vector_field(params, sin, cos)
    b1, b2, cf1, cf2, inv_v, use_atan = field_constants(params)[9:]
    shape = atan if use_atan else tanh

    def f(phi1, phi2, p1, p2, tau1, tau2):
        w1, w2, dp1, dp2 = conservative(phi1, phi2, p1, p2)
        elbow = w2 - w1
        e1 = tau1 - b1 * w1 - cf1 * shape(w1 * inv_v)
        e2 = tau2 - b2 * elbow - cf2 * shape(elbow * inv_v)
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


class JointConstants(NamedTuple):
    """
    The constants of the equations of motion on the joint coordinates, computed once.

    On (q1, q2) = (phi1, phi2 - phi1), the angles of the dfki plant and of the RealAIGym
    protocol's simulator, the mass matrix is ((k11 + 2 beta cos q2, k12 + beta cos q2),
    (k12 + beta cos q2, delta)): S^T M S for the absolute one M and S = ((1, 0), (1, 1)),
    so its determinant is M's, computed as :class:`FieldConstants` has it.
    """

    k11: float  #: I1 + I2 + m2 l1^2 + (gr^2 + 1) Ir, kg m^2
    k12: float  #: I2 - gr Ir, kg m^2


def joint_constants(params):
    """Return the :class:`JointConstants` of ``params`` (a Params or per-pendulum arrays)."""
    ir, gr = params.Ir, params.gr
    i2 = params.inertia2
    return JointConstants(params.inertia1 + i2 + params.m2 * params.l1 * params.l1
                          + (gr * gr + 1.0) * ir, i2 - gr * ir)


def subtract_friction(e, cf, x, shape):
    """
    Return e - cf shape(x) (N m), and e itself where cf is 0 (exactly as the subtraction).

    Scalars, or arrays over pendulums (cf per pendulum or shared), where ``shape`` is
    only called on the rows whose cf is not 0: the C library's shape, element by element,
    is the costly part of a step.
    """
    if isinstance(cf, float) or not hasattr(cf, 'ndim') or cf.ndim == 0:
        return e if cf == 0.0 else e - cf * shape(x)
    rows = cf.nonzero()[0]
    if len(rows):  # e is a new array (its operands are columns): changed in place
        e[rows] = e[rows] - cf[rows] * shape(x[rows])
    return e


def make_joint_vector_field(params, losses=True, sin=math.sin, cos=math.cos,
                            shapes=(math.tanh, math.atan)):
    """
    Return ``f(q1, q2, dq1, dq2, tau1, tau2) -> (dq1, dq2, ddq1, ddq2, dW)`` on joint angles.

    The dfki plant's M(q) ddq + C(q, dq) dq = G(q) + tau - F(dq) with F_i = b_i dq_i +
    cf_i shape(dq_i / v): q1 and q2 (rad) the shoulder and the elbow, dq (rad/s), ddq
    (rad/s^2), torques (N m) and dW = (tau - F) . dq (W). The same plant as
    :func:`make_forced_vector_field`, on the coordinates that the protocol's RK4 steps;
    ``losses`` False leaves F out (the free step's field). The functions may be numpy's,
    with the shapes (tanh, atan) elementwise from the C library as the scalar core's.
    """
    k = field_constants(params)
    k11, k12 = joint_constants(params)
    delta, beta, det0, beta2, two_bg, neg_grav1, neg_grav2 = (
        k.delta, k.beta, k.det0, k.beta2, k.two_beta_gamma, k.neg_grav1, k.neg_grav2)
    b1, b2, cf1, cf2, inv_v = (k.b1, k.b2, k.cf1, k.cf2, k.inv_v) if losses else \
        (0.0, 0.0, 0.0, 0.0, 1.0)
    shape = shapes[1] if k.atan else shapes[0]
    if not losses:
        shape = None

    def f(q1, q2, dq1, dq2, tau1, tau2):
        s = sin(q2)
        c = cos(q2)
        m12 = k12 + beta * c
        m11 = k11 + 2.0 * beta * c
        inv = 1.0 / (det0 + beta2 * s * s - two_bg * c)
        h = beta * s
        gravity2 = neg_grav2 * sin(q1 + q2)
        e1 = subtract_friction(tau1 - b1 * dq1, cf1, dq1 * inv_v, shape)
        e2 = subtract_friction(tau2 - b2 * dq2, cf2, dq2 * inv_v, shape)
        # G + tau - F - C dq, with C dq = (-h dq2 (2 dq1 + dq2), h dq1^2).
        f1 = neg_grav1 * sin(q1) + gravity2 + e1 + h * dq2 * (2.0 * dq1 + dq2)
        f2 = gravity2 + e2 - h * dq1 * dq1
        return (dq1, dq2, (delta * f1 - m12 * f2) * inv, (m11 * f2 - m12 * f1) * inv,
                e1 * dq1 + e2 * dq2)

    return f


class JointRK4:
    """
    The RealAIGym protocol's RK4: classical RK4 on the joint state (q1, q2, dq1, dq2).

    q2 = phi2 - phi1 is the elbow's angle (rad), dq the joint velocities (rad/s), as the
    dfki double_pendulum simulator holds its state: :meth:`advance` steps it as that
    simulator does, x + dt (k1 + 2 (k2 + k3) + k4) / 6 with the torques held. The
    canonical state is a view of it (:meth:`to_canonical`); a joint state is carried
    from step to step rather than made again from the canonical one, because p = M omega
    and back rounds the velocities (by about 1e-16 relative a step, which a swing-up
    grows to 1e-9). Scalars with math's functions, or columns over pendulums with
    ``lib`` numpy's: the same operations either way.
    """

    def __init__(self, params, dt, lib=math, shapes=(math.tanh, math.atan)):
        """Build for ``params`` (a Params or per-pendulum arrays) and dt (s)."""
        self.params = params
        self.dt = check_dt(dt)
        self._lib = lib
        self._forced = make_joint_vector_field(params, True, lib.sin, lib.cos, shapes)
        self._free = make_joint_vector_field(params, False, lib.sin, lib.cos, shapes)

    def to_joint(self, state):
        """Return the joint state (rad, rad/s) of a canonical one (rad, kg m^2/s)."""
        phi1, phi2 = state[0], state[1]
        w1, w2 = momentum_to_omega(state, self.params, self._lib)
        return phi1, phi2 - phi1, w1, w2 - w1

    def to_canonical(self, x):
        """Return the canonical state of a joint one."""
        q1, q2, dq1, dq2 = x
        phi2 = q1 + q2
        return (q1, phi2) + omega_to_momentum(q1, phi2, dq1, dq1 + dq2, self.params,
                                              self._lib)

    def advance(self, x, tau1=0.0, tau2=0.0, forced=True):
        """
        Return the joint state dt later and the work (J) done over the step.

        ``forced`` False steps the free field (no losses; the torques should be 0).
        """
        f = self._forced if forced else self._free
        dt = self.dt
        half = 0.5 * dt
        k1 = f(*x, tau1, tau2)
        k2 = f(*(x[i] + half * k1[i] for i in range(4)), tau1, tau2)
        k3 = f(*(x[i] + half * k2[i] for i in range(4)), tau1, tau2)
        k4 = f(*(x[i] + dt * k3[i] for i in range(4)), tau1, tau2)
        y = tuple(x[i] + dt * ((k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]) / 6.0)
                  for i in range(4))
        return y, dt * ((k1[4] + 2.0 * (k2[4] + k3[4]) + k4[4]) / 6.0)


def make_rk4_joint_steps(params, dt):
    """
    Return the free and the forced steps of :class:`JointRK4`, sharing its joint state.

    ``free(state) -> state`` and ``forced(state, tau1, tau2) -> (state, dW)``, as the
    other integrators' (the free step without losses). A state that is the last one
    either returned continues from the joint state it was made of; any other is turned
    into one. So a pendulum stepped on carries the protocol's joint state, and a state
    set from outside starts from its own.
    """
    core = JointRK4(params, dt)
    last = [None, None]  # the canonical state last returned, and its joint state

    def joint(state):
        made = last[0]
        if made is not None and tuple(state) == made:
            return last[1]
        return core.to_joint(tuple(state))

    def forced(state, tau1, tau2):
        x, work = core.advance(joint(state), tau1, tau2)
        out = core.to_canonical(x)
        last[0], last[1] = out, x
        return out, work

    def free(state):
        x, _work = core.advance(joint(state), 0.0, 0.0, forced=False)
        out = core.to_canonical(x)
        last[0], last[1] = out, x
        return out

    return free, forced


def make_forced_rk4_joint_step(params, dt):
    """
    Return ``step(state, tau1, tau2) -> (state, dW)``: the RealAIGym protocol's RK4.

    Classical RK4 on the joint coordinates (q1, q2 relative, dq1, dq2), as the dfki
    double_pendulum simulator steps its plant (:class:`JointRK4`), with the torques tau
    (N m) held over dt (s) and the losses of ``params``. The same plant as rk4's; only
    the coordinates that its stages are taken in differ, and with them the local errors
    (about 1e-7 rad/s a step of 2 ms in a swing-up): a controller is scored on the
    protocol's own numbers. dW (J) is the work of the torques and losses.
    """
    return make_rk4_joint_steps(params, dt)[1]


def make_rk4_joint_step(params, dt):
    """Return ``step(state) -> state``: :class:`JointRK4` free (no input, no losses)."""
    return make_rk4_joint_steps(params, dt)[0]


#: Integrators by name: each maps (params, dt) to a free step function ``step(state)``,
#: which ignores damping and friction. rk4 and gl4 step the canonical state; rk4_joint is
#: the RealAIGym protocol's RK4 on the joint state (:class:`JointRK4`).
INTEGRATORS = {
    'rk4': make_rk4_step,
    'gl4': make_gl4_step,
    'rk4_joint': make_rk4_joint_step,
}
#: The same integrators with inputs and losses: ``step(state, tau1, tau2) -> (state, dW)``.
FORCED_INTEGRATORS = {
    'rk4': make_forced_rk4_step,
    'gl4': make_forced_gl4_step,
    'rk4_joint': make_forced_rk4_joint_step,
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


def make_steps(name, params, dt):
    """
    Return the free and the forced step functions of integrator ``name``, as a pair.

    For rk4_joint the two share the joint state that they carry
    (:func:`make_rk4_joint_steps`), as a simulation that steps free and forced in turn
    needs; for the others they are :func:`make_step`'s and :func:`make_forced_step`'s.

    :raises ValueError: for an unknown name or an invalid dt
    """
    if check_integrator(name) == 'rk4_joint':
        return make_rk4_joint_steps(params, dt)
    return make_step(name, params, dt), make_forced_step(name, params, dt)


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
