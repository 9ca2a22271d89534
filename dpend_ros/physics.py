"""
Planar double pendulum: Hamiltonian, Hamilton's equations and fixed-step integrators.

This module is the single source of truth for the physics of dpend_ros. It imports
nothing from ROS, so it can be tested and benchmarked alone.

Model: point masses m1 and m2 (kg) on massless rigid rods of lengths l1 and l2 (m),
gravity g (m/s^2). The angles phi1 and phi2 (rad) are absolute, measured from the
downward vertical, counter-clockwise positive. The canonical state is the tuple
``(phi1, phi2, p1, p2)`` where p1 and p2 (kg m^2/s) are the generalised momenta
conjugate to phi1 and phi2.

Derivation (d = phi1 - phi2, M = m1 + m2)::

    T = 1/2 M l1^2 w1^2 + 1/2 m2 l2^2 w2^2 + m2 l1 l2 w1 w2 cos(d)
    U = -M g l1 cos(phi1) - m2 g l2 cos(phi2)

The momenta are p = K w with the mass matrix
``K = [[M l1^2, m2 l1 l2 cos d], [m2 l1 l2 cos d, m2 l2^2]]`` whose determinant is
``m2 l1^2 l2^2 (m1 + m2 sin^2 d)``. Inverting K::

    w1 = (l2 p1 - l1 p2 cos d) / (l1^2 l2 (m1 + m2 sin^2 d))
    w2 = (M l1 p2 - m2 l2 p1 cos d) / (m2 l1 l2^2 (m1 + m2 sin^2 d))

H = 1/2 p.w + U. Differentiating the kinetic part with respect to d at fixed p gives
A - B with::

    A = p1 p2 sin d / (l1 l2 (m1 + m2 sin^2 d))
    B = m2 sin d cos d (p1 w1 + p2 w2) / (m1 + m2 sin^2 d)

so that::

    dp1/dt = -M g l1 sin(phi1) - A + B
    dp2/dt = -m2 g l2 sin(phi2) + A - B

With l1 = l2 = l and mu = m2/m1 these reduce to the seed's eqs. (11)-(17) after its
corrections (../shared/seed/README.md): in particular dphi2/dt has mu in its denominator.
"""

from dataclasses import dataclass
import math

#: Default bob masses (kg), rod lengths (m) and gravity (m/s^2).
DEFAULT_M1 = 1.0
DEFAULT_M2 = 1.0
DEFAULT_L1 = 1.0
DEFAULT_L2 = 1.0
DEFAULT_G = 9.80665

#: Name of the default integrator.
DEFAULT_INTEGRATOR = 'rk4'

#: Nodes of the 2-stage Gauss-Legendre method (fractions of the step).
_GL4_SQRT3_6 = math.sqrt(3.0) / 6.0
GL4_C = (0.5 - _GL4_SQRT3_6, 0.5 + _GL4_SQRT3_6)
#: Butcher matrix of the 2-stage Gauss-Legendre method.
GL4_A = ((0.25, 0.25 - _GL4_SQRT3_6), (0.25 + _GL4_SQRT3_6, 0.25))

#: The Gauss-Legendre fixed-point iteration stops when an update is this many ulps of the
#: state's scale, or when it stops shrinking (round-off reached).
_GL4_TOLERANCE_ULPS = 4.0
#: An iteration that has not converged after this many sweeps means dt is too large.
GL4_MAX_ITERATIONS = 100


class ConvergenceError(ArithmeticError):
    """The implicit solve of a symplectic step did not converge (dt too large)."""


def _check_positive(name, value):
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0):
        raise ValueError(f'{name} must be a finite number > 0, got {value!r}')


def _check_finite(name, value):
    if not (isinstance(value, (int, float)) and math.isfinite(value)):
        raise ValueError(f'{name} must be a finite number, got {value!r}')


@dataclass(frozen=True)
class Params:
    """
    Physical parameters, validated when built.

    :param m1: mass of the upper bob (kg), > 0
    :param m2: mass of the lower bob (kg), > 0
    :param l1: length of the upper rod (m), > 0
    :param l2: length of the lower rod (m), > 0
    :param g: gravitational acceleration (m/s^2), >= 0
    :raises ValueError: naming the offending quantity and its value
    """

    m1: float = DEFAULT_M1
    m2: float = DEFAULT_M2
    l1: float = DEFAULT_L1
    l2: float = DEFAULT_L2
    g: float = DEFAULT_G

    def __post_init__(self):
        for name in ('m1', 'm2', 'l1', 'l2'):
            _check_positive(name, getattr(self, name))
        _check_finite('g', self.g)
        if self.g < 0.0:
            raise ValueError(f'g must be >= 0, got {self.g!r}')
        for name in ('m1', 'm2', 'l1', 'l2', 'g'):
            object.__setattr__(self, name, float(getattr(self, name)))


def check_state(state):
    """Return ``state`` as a tuple of 4 floats, or raise ValueError naming the bad entry."""
    if len(state) != 4:
        raise ValueError(f'state must have 4 entries (phi1, phi2, p1, p2), got {len(state)}')
    for name, value in zip(('phi1', 'phi2', 'p1', 'p2'), state):
        _check_finite(name, value)
    return tuple(float(v) for v in state)


def check_dt(dt):
    """Return ``dt`` (s) as a float, or raise ValueError unless it is finite and > 0."""
    _check_positive('dt', dt)
    return float(dt)


def momentum_to_omega(state, params):
    """Angular velocities (rad/s) ``(omega1, omega2)`` of a canonical state."""
    phi1, phi2, p1, p2 = state
    m2, l1, l2 = params.m2, params.l1, params.l2
    d = phi1 - phi2
    c = math.cos(d)
    s = math.sin(d)
    den = params.m1 + m2 * s * s
    omega1 = (l2 * p1 - l1 * c * p2) / (l1 * l1 * l2 * den)
    omega2 = ((params.m1 + m2) * l1 * p2 - m2 * l2 * c * p1) / (m2 * l1 * l2 * l2 * den)
    return omega1, omega2


def omega_to_momentum(phi1, phi2, omega1, omega2, params):
    """Canonical momenta (kg m^2/s) ``(p1, p2)`` for angles (rad) and velocities (rad/s)."""
    m2, l1, l2 = params.m2, params.l1, params.l2
    coupling = m2 * l1 * l2 * math.cos(phi1 - phi2)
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


def potential_energy(phi1, phi2, params):
    """Potential energy U (J), zero with both rods horizontal at the pivot's height."""
    return -params.g * ((params.m1 + params.m2) * params.l1 * math.cos(phi1)
                        + params.m2 * params.l2 * math.cos(phi2))


def kinetic_energy(state, params):
    """Kinetic energy T (J) of a canonical state, 1/2 p.omega."""
    omega1, omega2 = momentum_to_omega(state, params)
    return 0.5 * (state[2] * omega1 + state[3] * omega2)


def hamiltonian(state, params):
    """Hamiltonian H = T + U (J) of a canonical state."""
    return kinetic_energy(state, params) + potential_energy(state[0], state[1], params)


def positions(phi1, phi2, params):
    """Return the bob coordinates ``(x1, y1, x2, y2)`` in m, pivot at the origin, y up."""
    x1 = params.l1 * math.sin(phi1)
    y1 = -params.l1 * math.cos(phi1)
    return x1, y1, x1 + params.l2 * math.sin(phi2), y1 - params.l2 * math.cos(phi2)


def make_vector_field(params):
    """
    Return ``f(phi1, phi2, p1, p2) -> (dphi1, dphi2, dp1, dp2)`` for ``params``.

    The constants are bound once, because the integrators call f millions of times.
    """
    m1, m2, l1, l2, g = params.m1, params.m2, params.l1, params.l2, params.g
    total = m1 + m2
    k_w1 = 1.0 / (l1 * l1 * l2)
    k_w2 = 1.0 / (m2 * l1 * l2 * l2)
    k_a = 1.0 / (l1 * l2)
    total_l1 = total * l1
    m2_l2 = m2 * l2
    grav1 = total * g * l1
    grav2 = m2 * g * l2
    sin = math.sin
    cos = math.cos

    def f(phi1, phi2, p1, p2):
        d = phi1 - phi2
        s = sin(d)
        c = cos(d)
        inv = 1.0 / (m1 + m2 * s * s)
        w1 = (l2 * p1 - l1 * c * p2) * k_w1 * inv
        w2 = (total_l1 * p2 - m2_l2 * c * p1) * k_w2 * inv
        a_minus_b = (p1 * p2 * k_a - m2 * c * (p1 * w1 + p2 * w2)) * s * inv
        return w1, w2, -grav1 * sin(phi1) - a_minus_b, -grav2 * sin(phi2) + a_minus_b

    return f


def vector_field(state, params):
    """Hamilton's equations (dH/dp, -dH/dphi) at ``state``: rad/s and kg m^2/s^2."""
    return make_vector_field(params)(*state)


def make_rk4_step(params, dt):
    """
    Return ``step(state) -> state`` advancing by dt (s) with classical RK4.

    This is the seed's Y1..Y4 scheme, eqs. (19)-(23).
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


def make_gl4_step(params, dt):
    """
    Return ``step(state) -> state`` advancing by dt (s) with 2-stage Gauss-Legendre.

    The method is implicit, symplectic, symmetric and of order 4. Its stage equations are
    solved by fixed-point iteration to round-off at every step.

    :raises ConvergenceError: from ``step`` when dt is too large for the iteration.
    """
    dt = check_dt(dt)
    f = make_vector_field(params)
    (a11, a12), (a21, a22) = ((dt * a for a in row) for row in GL4_A)
    half = 0.5 * dt
    eps = _GL4_TOLERANCE_ULPS * 2.0 ** -52

    def step(state):
        y = state
        k1 = k2 = f(*y)
        scale = 1.0 + max(abs(v) for v in y)
        previous = math.inf
        for _ in range(GL4_MAX_ITERATIONS):
            y1 = [y[i] + a11 * k1[i] + a12 * k2[i] for i in range(4)]
            y2 = [y[i] + a21 * k1[i] + a22 * k2[i] for i in range(4)]
            new1 = f(*y1)
            new2 = f(*y2)
            change = dt * max(max(abs(new1[i] - k1[i]), abs(new2[i] - k2[i]))
                              for i in range(4))
            k1, k2 = new1, new2
            if change <= eps * scale or (change >= previous and change < 1e-10 * scale):
                break
            previous = change
        else:
            raise ConvergenceError(
                f'gl4 did not converge in {GL4_MAX_ITERATIONS} iterations at dt={dt!r} s; '
                'use a smaller dt')
        return tuple(y[i] + half * (k1[i] + k2[i]) for i in range(4))

    return step


#: Integrators by name: each maps (params, dt) to a step function.
INTEGRATORS = {
    'rk4': make_rk4_step,
    'gl4': make_gl4_step,
}


def make_stepper(name, params, dt):
    """
    Return the step function of integrator ``name`` for ``params`` and dt (s).

    :raises ValueError: for an unknown name or an invalid dt
    """
    try:
        factory = INTEGRATORS[name]
    except (KeyError, TypeError):
        raise ValueError(
            f"integrator must be one of {', '.join(sorted(INTEGRATORS))}, got {name!r}"
        ) from None
    return factory(params, dt)


def integrate(state, params, dt, n_steps, integrator=DEFAULT_INTEGRATOR):
    """Advance ``state`` by ``n_steps`` steps of dt (s) and return the final state."""
    state = check_state(state)
    step = make_stepper(integrator, params, dt)
    for _ in range(n_steps):
        state = step(state)
    return state
