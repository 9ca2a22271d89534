"""
Swing-up and balance of the double pendulum: energy pumping, then LQR at the top. ROS-free.

Modes: ``full`` (both joints actuated), ``pendubot`` (shoulder only) and ``acrobot``
(elbow only). The joint angles are q1 = phi1 at the shoulder and q2 = phi2 - phi1 at the
elbow, as in physics.py.

Swing-up. The energy H rises at the rate of the input power, dH/dt = tau . w (no losses),
where w are the joint speeds. So a torque ``tau_a = k_E (H_top - H) w_a`` on each actuated
joint a is passivity-based energy pumping: it feeds energy in while H < H_top, takes it
out above, and drives H to the energy of the upright, H_top = (m1 + m2) g l1 + m2 g l2
(Spong 1995 for the acrobot; Fantoni and Lozano 2002 for the pendubot's energy shaping).
For the acrobot an elbow stiffness ``-k_q q2`` keeps the rods aligned, so that the
pendulum with H = H_top swings through the upright as one rod. The forms with partial
feedback linearisation were tried too: from rest they hold the actuated joint still
(its acceleration is imposed to be zero when w_a = 0), and they were less robust here.

Balance. The LQR gain comes from this package's own physics: the forced vector field of
physics.py is linearised at the upright (pi, pi, 0, 0) by central differences, in the
canonical coordinates x = (phi1 - pi, phi2 - pi, p1, p2), discretised for a zero-order
hold over the control period (matrix exponential), and the discrete Riccati equation is
solved, all in a fixed order of operations (:mod:`.linalg`), so that the gains are the
same bits on every machine, whatever its BLAS. The LQR takes over when its cost-to-go
x' S x falls below ``catch_cost``.

Every torque is clamped to the limits of the mode's actuated joints.
"""

from dataclasses import dataclass
import math

from dpend_ros.core.control import linalg
from dpend_ros.core.model import physics
from dpend_ros.core.simulation import commands
from dpend_ros.core.validate import (
    check_choice, check_factor, check_nonnegative, check_nonnegative_list, check_positive)
import numpy as np

MODES = ('full', 'pendubot', 'acrobot')
#: Actuated joints (0 = shoulder, 1 = elbow) of each mode.
ACTUATED = {'full': (0, 1), 'pendubot': (0,), 'acrobot': (1,)}
UPRIGHT = (math.pi, math.pi, 0.0, 0.0)
#: Central-difference step of the linearisation (rad, kg m^2/s, N m).
_STEP = 1e-6


@dataclass(frozen=True)
class Gains:
    """
    The tuning of the controller; each has a ROS parameter of the same name.

    :param energy_gain: k_E, N m per (J rad/s), > 0
    :param elbow_stiffness: k_q of the acrobot's elbow, N m/rad, >= 0
    :param catch_cost: LQR cost-to-go below which the LQR balances, > 0
    :param lqr_q: weights of (phi1 - pi, phi2 - pi, p1, p2) in the LQR cost, >= 0
    :param lqr_r: weight of each torque (per N m squared) in the LQR cost, > 0
    :param start_torque: least torque (N m) of the pump below the top's energy, >= 0;
        from rest the pump's torque k_E (H_top - H) w is 0, and this starts the swing
    :param smoothing: a in (0, 1] of the command's low-pass u <- u_last + a (u - u_last),
        once a control period; 1 for none. Smooth torques cost less on the hardware (and
        in the RealAIGym score's smoothness criterion)
    """

    energy_gain: float = 1.0
    elbow_stiffness: float = 2.0
    catch_cost: float = 1e5
    lqr_q: tuple = (10.0, 10.0, 1.0, 1.0)
    lqr_r: float = 1.0
    start_torque: float = 0.0
    smoothing: float = 1.0

    def __post_init__(self):
        for name in ('energy_gain', 'catch_cost', 'lqr_r'):
            check_positive(name, getattr(self, name))
        check_nonnegative('elbow_stiffness', self.elbow_stiffness, 'N m/rad')
        check_nonnegative('start_torque', self.start_torque, 'N m')
        check_factor('smoothing', self.smoothing, 1.0)
        object.__setattr__(self, 'lqr_q', check_nonnegative_list(
            'lqr_q', self.lqr_q, 4, '', '(phi1 - pi, phi2 - pi, p1, p2)'))


def check_mode(mode):
    """Return ``mode`` if it is one of MODES, else raise ValueError naming them."""
    return check_choice('mode', mode, MODES)


def linearise(params):
    """
    Return (A, B): d(dx/dt)/dx (4 x 4) and d(dx/dt)/dtau (4 x 2) at the upright.

    x = (phi1 - pi, phi2 - pi, p1, p2) in rad and kg m^2/s; tau in N m. From the forced
    vector field of physics.py, damping and friction included, by central differences.
    """
    f = physics.make_forced_vector_field(params)
    x0 = np.array(UPRIGHT)

    def rate(x, tau):
        return np.array(f(*x, *tau)[:4])

    a = np.empty((4, 4))
    for j in range(4):
        e = np.zeros(4)
        e[j] = _STEP
        a[:, j] = (rate(x0 + e, (0.0, 0.0)) - rate(x0 - e, (0.0, 0.0))) / (2.0 * _STEP)
    b = np.empty((4, 2))
    for j in range(2):
        e = np.zeros(2)
        e[j] = _STEP
        b[:, j] = (rate(x0, e) - rate(x0, -e)) / (2.0 * _STEP)
    return a, b


def discretise(a, b, period):
    """Return (Ad, Bd) of dx/dt = A x + B u with u held over ``period`` (s)."""
    n, m = b.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n] = a
    block[:n, n:] = b
    exp = linalg.expm(block * period)
    return exp[:n, :n], exp[:n, n:]


def lqr(params, mode, period, gains):
    """
    Return (K, S): the discrete LQR gain for the actuated joints and the Riccati solution.

    u = -K x, with u the torques (N m) of ACTUATED[mode], held over ``period`` (s). In a
    fixed order of operations (:mod:`.linalg`): the same bits on every machine.

    :raises ValueError: when the Riccati equation has no stabilising solution
    """
    a, b = linearise(params)
    ad, bd = discretise(a, b[:, list(ACTUATED[mode])], period)
    q = np.diag(gains.lqr_q)
    r = np.eye(bd.shape[1]) * gains.lqr_r
    s = linalg.dare(ad, bd, q, r)
    bs = linalg.matmul(linalg.transpose(bd), s)
    k = linalg.solve(r + linalg.matmul(bs, bd), linalg.matmul(bs, ad))
    return k, s


def upright_error(state):
    """Return x = (phi1 - pi, phi2 - pi, p1, p2), angles wrapped to (-pi, pi]."""
    return np.array([math.remainder(state[0] - math.pi, 2.0 * math.pi),
                     math.remainder(state[1] - math.pi, 2.0 * math.pi), state[2], state[3]])


def quadratic(x, s):
    """
    Return x' S x for a 4-vector x and a 4 x 4 S (nested lists), summed in a fixed order.

    The same operations on floats and on arrays of rows: :class:`Controller` and
    :class:`BatchController` agree bit for bit (a BLAS product sums in its own order).
    """
    total = 0.0
    for i in range(4):
        row = s[i][0] * x[0] + s[i][1] * x[1] + s[i][2] * x[2] + s[i][3] * x[3]
        total = total + x[i] * row
    return total


def feedback(k, x):
    """Return -K x for the gain rows ``k`` (nested lists), in :func:`quadratic`'s order."""
    return [-(r[0] * x[0] + r[1] * x[1] + r[2] * x[2] + r[3] * x[3]) for r in k]


class Controller:
    """
    Energy-pumping swing-up with an LQR catch, for one plant, mode and control period.

    :param params: physics.Params of the plant
    :param mode: one of MODES
    :param period: control period (s), the sim's 1 / publish_rate
    :param max_effort: torque limits (N m) of the shoulder and the elbow
    :param gains: :class:`Gains`
    """

    def __init__(self, params, mode, period, max_effort, gains=Gains()):
        self.mode = check_mode(mode)
        self.params = params
        self.period = period
        self.gains = gains
        self.limits = tuple(float(v) if i in ACTUATED[mode] else 0.0
                            for i, v in enumerate(max_effort))
        self.h_top = physics.hamiltonian(UPRIGHT, params)
        k, s = lqr(params, mode, period, gains)
        #: The LQR's gain K and cost-to-go S as nested lists of floats, for quadratic()
        #: and feedback() in their fixed order.
        self.gain_rows, self.cost_rows = k.tolist(), s.tolist()
        self.reset()

    def batch(self, n):
        """Return this controller's law over n rows (:class:`BatchController`)."""
        return BatchController(self, n)

    def reset(self):
        """Forget the past (the command filter's last torque): start as a new controller."""
        #: True while the LQR balances (for the log).
        self.balancing = False
        self._last = (0.0, 0.0)

    def torques(self, phi1, phi2, omega1, omega2):
        """Return (tau1, tau2), N m, for angles phi (rad) and velocities omega (rad/s)."""
        state = physics.state_from_omega(phi1, phi2, omega1, omega2, self.params)
        x = upright_error(state).tolist()
        tau = [0.0, 0.0]
        self.balancing = quadratic(x, self.cost_rows) < self.gains.catch_cost
        if self.balancing:
            for joint, value in zip(ACTUATED[self.mode], feedback(self.gain_rows, x)):
                tau[joint] = value
        else:
            gap = self.h_top - physics.hamiltonian(state, self.params)
            pump = self.gains.energy_gain * gap
            speeds = (omega1, omega2 - omega1)
            least = self.gains.start_torque if gap > 0.0 else 0.0
            for joint in ACTUATED[self.mode]:
                tau[joint] = pump * speeds[joint]
                if abs(tau[joint]) < least:
                    # From rest the pump's torque is 0: push with the motion (or forward).
                    tau[joint] = math.copysign(least, speeds[joint])
            if self.mode == 'acrobot':
                elbow = math.remainder(phi2 - phi1, 2.0 * math.pi)
                tau[1] -= self.gains.elbow_stiffness * elbow
        tau = commands.clamp(tau, self.limits).tau
        a = self.gains.smoothing
        if a != 1.0:
            # Between two torques within the limits, so within them too.
            tau = tuple(last + a * (new - last) for last, new in zip(self._last, tau))
        self._last = tau
        return tau


def remainder(x, y):
    """
    Return the IEEE remainder of each element of x by a finite y > 0, exactly.

    As math.remainder, elementwise over an array.

    numpy's remainder floors; the IEEE one rounds the quotient to the nearest (ties to
    even). fmod is exact, and so is its step to the nearest multiple (Sterbenz: y/2 <=
    |r| <= y), so each element equals math.remainder's, bit for bit (NaN for inf).
    """
    with np.errstate(invalid='ignore'):
        r = np.fmod(x, y)
        half = 0.5 * y
        # A tie goes to the even quotient: |fmod(x, 2y)| > y when the quotient is odd.
        odd = np.abs(np.fmod(x, 2.0 * y)) > y
        step = (np.abs(r) > half) | ((np.abs(r) == half) & odd)
    return np.where(step, r - np.copysign(y, r), r)


class BatchController:
    """
    :class:`Controller`'s law over N rows at once: arrays in, arrays out, bit for bit.

    Row i answers as a :class:`Controller` of its own would (the same design, each row
    with its own command filter), so that N runs step together on the ensemble core.

    :param controller: the :class:`Controller` whose design every row uses
    :param n: the number of rows
    """

    def __init__(self, controller, n):
        self.controller = controller
        self._last = (np.zeros(n), np.zeros(n))

    def torques(self, phi1, phi2, omega1, omega2):
        """Return (tau1, tau2), arrays (N,) in N m, for arrays (N,) of rad and rad/s."""
        c = self.controller
        p1, p2 = physics.omega_to_momentum(phi1, phi2, omega1, omega2, c.params, np)
        x = [remainder(phi1 - math.pi, 2.0 * math.pi),
             remainder(phi2 - math.pi, 2.0 * math.pi), p1, p2]
        balancing = quadratic(x, c.cost_rows) < c.gains.catch_cost
        caught = feedback(c.gain_rows, x)
        gap = c.h_top - physics.hamiltonian((phi1, phi2, p1, p2), c.params, np)
        pump = c.gains.energy_gain * gap
        least = np.where(gap > 0.0, c.gains.start_torque, 0.0)
        speeds = (omega1, omega2 - omega1)
        tau = [np.zeros_like(phi1), np.zeros_like(phi1)]
        for row, joint in enumerate(ACTUATED[c.mode]):
            swing = pump * speeds[joint]
            swing = np.where(np.abs(swing) < least, np.copysign(least, speeds[joint]), swing)
            if c.mode == 'acrobot' and joint == 1:
                elbow = remainder(phi2 - phi1, 2.0 * math.pi)
                swing = swing - c.gains.elbow_stiffness * elbow
            tau[joint] = np.where(balancing, caught[row], swing)
        tau = list(commands.clamp_rows(tau, c.limits))
        a = c.gains.smoothing
        if a != 1.0:
            tau = [last + a * (new - last) for last, new in zip(self._last, tau)]
        self._last = tuple(tau)
        return tau[0], tau[1]
