"""
The MPPI controller's optional accelerator: its rollouts compiled by numba.

A plan rolls out every sample over the horizon on the nominal plant; in numpy each RK4
stage is some sixty array operations on short columns, so a plan costs numpy's overhead
per call rather than arithmetic (about 25 ms for the shipped 128 samples x 40 knots, a
knot's 20 ms or more). Compiled, a sample at a time, the same plan takes a few ms
(bench_mppi has both, measured in one run).

The same operations in the same order as :meth:`.mppi.Controller._rollouts` and
:func:`~dpend_ros.core.model.physics.make_joint_vector_field`: numba's strict floating
point (no fast-math, so no reassociation and no fused multiply-add), the C library's
sin, cos, tanh and atan, and numpy's error model (a rollout that blows up gives inf or
NaN, as numpy's columns do, rather than raising), so the costs are numpy's bit for bit
(test_mppi checks it). numba is the optional ``fast`` extra; without it, or with
DPEND_ROS_NUMBA=0 (:data:`.ensemble_numba.SWITCH`), the controller uses numpy.

Units: rad, rad/s, N m, s; costs in the controller's units.
"""

import functools
import math

from dpend_ros.core.model import ensemble_numba, physics
import numpy as np


def available():
    """Return True when the compiled rollouts can be used (numba, DPEND_ROS_NUMBA not 0)."""
    return ensemble_numba.available()


#: The ensemble core's compiled joint-state RK4 step, as mppi._rk4 writes its stages
#: (:func:`.ensemble_numba.joint_kernels`): bound by :func:`_compiled`, for the rollouts.
_rk4 = None


def _remainder(x, y):
    # swingup.remainder on one number: math.remainder's, from fmod (exact).
    r = np.fmod(x, y)
    half = 0.5 * y
    odd = abs(np.fmod(x, 2.0 * y)) > y
    if abs(r) > half or (abs(r) == half and odd):
        return r - math.copysign(y, r)
    return r


def _rollouts(x, sequences, h, substeps, joint, k, w, s, out):
    """Write the cost of each row of ``sequences`` (N, horizon) from joint state x to out."""
    w_up1, w_up2, w_speed, w_torque, w_final, catch_cost, cap = (
        w[0], w[1], w[2], w[3], w[4], w[5], w[6])
    alpha, gamma = k[15], k[16]
    delta, beta = k[2], k[3]
    for i in range(sequences.shape[0]):
        q1, q2, dq1, dq2 = x[0], x[1], x[2], x[3]
        total = 0.0
        for j in range(sequences.shape[1]):
            u = sequences[i, j]
            tau1 = u if joint == 0 else 0.0
            tau2 = 0.0 if joint == 0 else u
            for _ in range(substeps):
                q1, q2, dq1, dq2 = _rk4(q1, q2, dq1, dq2, tau1, tau2, h, k)
            total = total + (w_up1 * (1.0 + math.cos(q1)) + w_up2 * (1.0 + math.cos(q1 + q2))
                             + w_speed * (dq1 * dq1 + dq2 * dq2) + w_torque * (u * u))
        phi2 = q1 + q2
        # physics.omega_to_momentum(q1, phi2, dq1, dq1 + dq2)
        omega2 = dq1 + dq2
        m12 = beta * math.cos(q1 - phi2) + gamma
        p1 = alpha * dq1 + m12 * omega2
        p2 = m12 * dq1 + delta * omega2
        e0 = _remainder(q1 - math.pi, 2.0 * math.pi)
        e1 = _remainder(phi2 - math.pi, 2.0 * math.pi)
        error = (e0, e1, p1, p2)
        # swingup.quadratic, in its order.
        quad = 0.0
        for r in range(4):
            row = (s[r, 0] * error[0] + s[r, 1] * error[1] + s[r, 2] * error[2]
                   + s[r, 3] * error[3])
            quad = quad + error[r] * row
        ratio = quad / catch_cost
        final = ratio if (ratio != ratio or ratio < cap) else cap  # np.minimum keeps NaN
        out[i] = total + w_final * final


@functools.lru_cache(maxsize=None)
def _compiled():
    numba = ensemble_numba.import_numba()
    # Compiled once per machine (cache=True keeps the machine code beside this module);
    # numpy's error model: 1/0 is inf and a NaN goes on, as in numpy's columns.
    options = {'cache': True, 'error_model': 'numpy'}
    globals()['_rk4'] = ensemble_numba.joint_kernels()[0]
    globals()['_remainder'] = numba.njit(inline='always', **options)(_remainder)
    compiled = numba.njit(nogil=True, **options)(_rollouts)
    # Compiled (or loaded) here, at the controller's making, not in its first plan.
    compiled(np.zeros(4), np.zeros((1, 1)), 0.01, 1, 0, constants(physics.Params(), False),
             (1.0,) * 7, np.zeros((4, 4)), np.zeros(1))
    return compiled


def warm_up():
    """Compile the rollouts (or load them from numba's cache), once a process."""
    _compiled()


def constants(params, losses):
    """
    Return the plant's constants as the compiled field takes them (a tuple of floats).

    :param params: physics.Params of the nominal plant
    :param losses: False leaves friction out, as the numpy field without losses
    """
    return ensemble_numba.joint_constants(params, losses)


def rollouts(x, sequences, h, substeps, joint, k, weights, cost_rows):
    """
    Return the cost of each row of ``sequences`` (N, horizon; N m) from joint state x.

    :param h: RK4 step (s); ``substeps`` of them a knot
    :param joint: the driven joint (0 shoulder, 1 elbow)
    :param k: :func:`constants`
    :param weights: (w_up1, w_up2, w_speed, w_torque, w_final, catch_cost, cap)
    :param cost_rows: the LQR's cost-to-go, 4 x 4
    """
    out = np.empty(len(sequences))
    _compiled()(np.asarray(x, dtype=float), np.ascontiguousarray(sequences, dtype=float),
                float(h), int(substeps), int(joint), k, tuple(map(float, weights)),
                np.ascontiguousarray(cost_rows, dtype=float), out)
    return out
