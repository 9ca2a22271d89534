"""
core.control.linalg: small linear algebra in a fixed order, the same bits on every machine.

Each function is checked against an independent reference (exact rational arithmetic,
or scipy), and the controllers' gains are computed in subprocesses under every OpenBLAS
kernel, one and two BLAS threads and numpy's SIMD paths switched off, and compared bit
for bit.
"""

from fractions import Fraction
import os
import subprocess
import sys

from dpend_ros.core import entries
from dpend_ros.core.benchmark import protocols
from dpend_ros.core.control import linalg, swingup
import numpy as np
import pytest

SOURCE = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def exact(m):
    """Return a matrix of floats as exact fractions (nested lists)."""
    return [[Fraction(float(v)) for v in row] for row in np.atleast_2d(m)]


def exact_matmul(a, b):
    return [[sum(a[i][k] * b[k][j] for k in range(len(b))) for j in range(len(b[0]))]
            for i in range(len(a))]


def test_a_product_is_the_exact_one_rounded_at_each_step_in_index_order():
    rng = np.random.default_rng(1)
    a, b = rng.normal(size=(4, 4)), rng.normal(size=(4, 3))
    got = linalg.matmul(a, b)
    for i in range(4):
        for j in range(3):
            total = a[i, 0] * b[0, j]
            for k in range(1, 4):
                total = total + a[i, k] * b[k, j]
            assert got[i, j] == total  # the fixed order, to the bit
    assert np.allclose(got, a @ b, rtol=1e-15, atol=1e-15)
    with pytest.raises(ValueError, match='cannot multiply'):
        linalg.matmul(a, a[:3])


def test_solve_and_expm_agree_with_the_references():
    from scipy.linalg import expm
    rng = np.random.default_rng(2)
    a, b = rng.normal(size=(4, 4)), rng.normal(size=(4, 2))
    x = linalg.solve(a, b)
    residual = [[float(v) for v in row] for row in (np.array(exact_matmul(exact(a), exact(x)))
                                                    - np.array(exact(b)))]
    assert np.max(np.abs(residual)) < 1e-14
    with pytest.raises(ValueError, match='singular'):
        linalg.solve([[1.0, 2.0], [2.0, 4.0]], [[1.0], [1.0]])
    for scale in (1e-3, 0.3, 4.0):
        m = rng.normal(size=(5, 5)) * scale
        reference = expm(m)
        # Both to their accuracy: a few ulps of the result's size times its squarings.
        assert np.max(np.abs(linalg.expm(m) - reference)) < 1e-13 * np.max(np.abs(reference))
    assert np.array_equal(linalg.expm(np.zeros((3, 3))), np.eye(3))


@pytest.mark.parametrize('key', sorted(entries.SWINGUP_GAINS))  # v3 is v2's plant
def test_the_riccati_solution_solves_its_equation_in_exact_arithmetic(key):
    proto = protocols.PROTOCOLS[key]
    gains = entries.SWINGUP_GAINS[key]
    a, b = swingup.linearise(proto.params)
    ad, bd = swingup.discretise(a, b[:, list(swingup.ACTUATED[proto.robot])], proto.dt)
    q, r = np.diag(gains.lqr_q), np.eye(1) * gains.lqr_r
    s = linalg.dare(ad, bd, q, r)
    # Q + A'S(A - B K) - S, K = (R + B'SB)^-1 B'SA, in fractions: no rounding at all.
    A, B, Q, R, S = map(exact, (ad, bd, q, r, s))
    At, Bt = [list(c) for c in zip(*A)], [list(c) for c in zip(*B)]
    bs = exact_matmul(Bt, S)
    den = R[0][0] + exact_matmul(bs, B)[0][0]
    k = [[v / den for v in exact_matmul(bs, A)[0]]]
    closed = [[x - y for x, y in zip(ra, rb)] for ra, rb in zip(A, exact_matmul(B, k))]
    e = exact_matmul(exact_matmul(At, S), closed)
    worst = max(abs(Q[i][j] + e[i][j] - S[i][j]) for i in range(4) for j in range(4))
    assert worst / max(abs(v) for row in S for v in row) < 1e-14
    # scipy's QZ solution is the same one, to its own accuracy.
    from scipy.linalg import solve_discrete_are
    assert np.allclose(s, solve_discrete_are(ad, bd, q, r), rtol=1e-9, atol=0.0)


GAINS = """
from dpend_ros.core import entries
from dpend_ros.core.benchmark import protocols
out = {}
for key, proto in sorted(protocols.PROTOCOLS.items()):
    if key not in entries.SWINGUP_GAINS:
        continue  # v3: v2's plant, gains and plans
    name = ' '.join(key)
    swing = entries.make_controller('swingup', proto)
    out[name + ' swingup'] = [swing.gain_rows, swing.cost_rows]
    plan = entries.make_controller('tvlqr', proto)
    out[name + ' tvlqr'] = [plan.gain_rows[::50], plan.top.gain_rows]
print(repr(out))  # every float as its shortest exact repr
from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__
print(' '.join(f for f in __cpu_dispatch__ if __cpu_features__[f]))
"""

#: The machines a gain must not depend on: OpenBLAS's kernels, its threads, and numpy's
#: SIMD dispatch (NPY_DISABLE_CPU_FEATURES switches its AVX2, FMA and AVX-512 paths off:
#: numpy 2.4's feature groups X86_V3 and X86_V4).
#: (test_benchmark runs the benchmark's files under SandyBridge too.)
MACHINES = [
    {'OPENBLAS_CORETYPE': 'Haswell', 'OPENBLAS_NUM_THREADS': '1'},
    {'OPENBLAS_CORETYPE': 'Nehalem', 'OPENBLAS_NUM_THREADS': '2'},
    {'NPY_DISABLE_CPU_FEATURES': 'X86_V3 X86_V4', 'OPENBLAS_NUM_THREADS': '2'},
]


def gains_on(machine):
    env = dict(os.environ, PYTHONPATH=SOURCE, **machine)
    run = subprocess.run([sys.executable, '-c', GAINS], env=env, capture_output=True,
                         text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    gains, dispatch = run.stdout.splitlines()
    if 'NPY_DISABLE_CPU_FEATURES' in machine:
        # A rename of numpy's feature groups would leave its SIMD paths on unseen.
        assert not set(machine['NPY_DISABLE_CPU_FEATURES'].split()) & set(dispatch.split())
    return gains


@pytest.mark.full
def test_the_controllers_gains_are_the_same_bits_under_every_kernel_and_thread_count():
    results = [gains_on(machine) for machine in MACHINES]
    for machine, result in zip(MACHINES[1:], results[1:]):
        assert result == results[0], machine
