"""
The ensemble core's optional accelerator: the free and forced RK4 compiled by numba.

numba is an optional extra (``pip install numba``); without it, or with the environment
variable DPEND_ROS_NUMBA=0, :mod:`dpend_ros.core.model.ensemble` uses numpy and the scalar core,
which give the same numbers.
With it, RK4 over pendulums that share their parameters runs as one compiled loop: the
same operations in the same order as :mod:`dpend_ros.core.model.physics`, with numba's default
strict floating point (no fast-math, so no reassociation and no fused multiply-add) and
the C library's sin, cos, tanh and atan, so that the results stay bit for bit the scalar
core's (test_ensemble checks it). It pays where numpy's cost per call dominates: a few
pendulums stepped every millisecond (the sim's ghosts), and large grids.

Units as in :mod:`dpend_ros.core.model.physics`: rad, kg m^2/s, s, N m.
"""

import functools
import importlib.util
import math
import os

#: Set to 0 to use the numpy fallback even where numba is installed (to compare them).
SWITCH = 'DPEND_ROS_NUMBA'


@functools.lru_cache(maxsize=None)
def _installed():
    # Looked up, not imported: importing numba costs 0.4 s and tens of MB, which a sim
    # without ghosts should not pay.
    return importlib.util.find_spec('numba') is not None


def available():
    """Return True when numba is installed and DPEND_ROS_NUMBA is not 0."""
    return _installed() and os.environ.get(SWITCH, '1') != '0'


def _field(q1, q2, p1, p2, c, forced, tau1, tau2):
    d = q1 - q2
    s = math.sin(d)
    co = math.cos(d)
    m12 = c[2] * co + c[3]
    inv = 1.0 / (c[4] + c[5] * s * s - c[6] * co)
    w1 = (c[1] * p1 - m12 * p2) * inv
    w2 = (c[0] * p2 - m12 * p1) * inv
    coupling = c[2] * s * w1 * w2
    dp1 = c[7] * math.sin(q1) - coupling
    dp2 = c[8] * math.sin(q2) + coupling
    if forced:
        elbow = w2 - w1
        if c[14]:
            e1 = tau1 - c[9] * w1 - c[11] * math.atan(w1 * c[13])
            e2 = tau2 - c[10] * elbow - c[12] * math.atan(elbow * c[13])
        else:
            e1 = tau1 - c[9] * w1 - c[11] * math.tanh(w1 * c[13])
            e2 = tau2 - c[10] * elbow - c[12] * math.tanh(elbow * c[13])
        return w1, w2, dp1 + e1 - e2, dp2 + e2
    return w1, w2, dp1, dp2


def _rk4(q1, q2, p1, p2, dt, c, forced, tau1, tau2):
    """Return one RK4 step of dt from (q1, q2, p1, p2): the scalar core's, in its order."""
    half = 0.5 * dt
    sixth = dt / 6.0
    a1, a2, a3, a4 = _field(q1, q2, p1, p2, c, forced, tau1, tau2)
    b1, b2, b3, b4 = _field(q1 + half * a1, q2 + half * a2, p1 + half * a3,
                            p2 + half * a4, c, forced, tau1, tau2)
    c1, c2, c3, c4 = _field(q1 + half * b1, q2 + half * b2, p1 + half * b3,
                            p2 + half * b4, c, forced, tau1, tau2)
    d1, d2, d3, d4 = _field(q1 + dt * c1, q2 + dt * c2, p1 + dt * c3,
                            p2 + dt * c4, c, forced, tau1, tau2)
    return (q1 + sixth * (a1 + 2.0 * (b1 + c1) + d1),
            q2 + sixth * (a2 + 2.0 * (b2 + c2) + d2),
            p1 + sixth * (a3 + 2.0 * (b3 + c3) + d3),
            p2 + sixth * (a4 + 2.0 * (b4 + c4) + d4))


def _rk4_steps(y, steps, dt, c, forced, tau1, tau2):
    """Advance each row of y (N, 4) by ``steps`` RK4 steps of dt, in place."""
    for i in range(y.shape[0]):
        q1, q2, p1, p2 = y[i, 0], y[i, 1], y[i, 2], y[i, 3]
        for _ in range(steps):
            q1, q2, p1, p2 = _rk4(q1, q2, p1, p2, dt, c, forced, tau1, tau2)
        y[i, 0], y[i, 1], y[i, 2], y[i, 3] = q1, q2, p1, p2


def _rk4_rows(y, dt, c, mode, tau1, tau2):
    """One RK4 step of dt for each row of y (N, 4) in place: mode 0 none, 1 free, 2 forced."""
    for i in range(y.shape[0]):
        if mode[i] != 0:
            y[i, 0], y[i, 1], y[i, 2], y[i, 3] = _rk4(
                y[i, 0], y[i, 1], y[i, 2], y[i, 3], dt, c, mode[i] == 2, tau1[i], tau2[i])


def import_numba():
    """
    Import and return numba, with Intel's SVML off for the package's kernels.

    Where SVML is installed, numba vectorises sin and cos with it, whose results are not
    the C library's; off, a compiled loop gives the same bits on every machine.
    """
    os.environ.setdefault('NUMBA_DISABLE_INTEL_SVML', '1')
    import numba as module
    return module


@functools.lru_cache(maxsize=None)
def _compiled():
    numba = import_numba()
    # Compiled once per machine: cache=True keeps the machine code beside this module.
    field = numba.njit(cache=True, inline='always')(_field)
    globals()['_field'] = field  # what the compiled step calls
    step = numba.njit(cache=True, inline='always')(_rk4)
    globals()['_rk4'] = step  # what the compiled loops call
    return numba.njit(cache=True)(_rk4_steps), numba.njit(cache=True)(_rk4_rows)


def rk4_steps(y, steps, dt, c, forced, tau1, tau2):
    """
    Advance each row of y (N, 4) by ``steps`` RK4 steps of dt (s), in place.

    :param c: :func:`~.physics.field_constants` of the shared parameters, as a tuple
    :param forced: apply the torques tau1, tau2 (N m) and the losses
    """
    return _compiled()[0](y, steps, dt, c, forced, tau1, tau2)


def rk4_rows(y, dt, c, mode, tau1, tau2):
    """
    Advance each row of y (N, 4) by one RK4 step of dt (s) in place, row by row.

    :param mode: (N,) int8: 0 leaves the row, 1 takes the free step, 2 the forced one
        with the row's torques tau1[i], tau2[i] (N m) and the losses
    """
    return _compiled()[1](y, dt, c, mode, tau1, tau2)
