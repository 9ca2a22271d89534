"""
Small dense linear algebra in a fixed order of operations: the same bits on every machine.

The controllers' gains come from a few 4 x 4 products, solves, one matrix exponential and
a discrete Riccati equation. Through LAPACK and a BLAS, their last bits move with the CPU
kernel, the thread count and the library's version (a BLAS sums in its own order, with
or without fused multiply-adds), and a swing-up near its catch amplifies them. Here every
sum is taken in index order, each product and sum rounded on its own (IEEE 754 multiply
and add, elementwise in numpy, never fused), so that a gain is a fact about the method:

- :func:`matmul` sums over the inner index from first to last;
- :func:`solve` is Gaussian elimination with partial pivoting (the first largest pivot);
- :func:`expm` is scaling and squaring of a Taylor polynomial of fixed degree;
- :func:`dare` is the structure-preserving doubling algorithm for the discrete algebraic
  Riccati equation, to a fixed point.

Arrays are float64, of shape (n, m); the functions accept nested lists too.
"""

import numpy as np


def matmul(a, b):
    """Return A B, the sum over the inner index taken from first to last."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.ndim != 2 or b.ndim != 2 or a.shape[1] != b.shape[0]:
        raise ValueError(f'cannot multiply shapes {a.shape} and {b.shape}')
    out = a[:, :1] * b[:1, :]
    for k in range(1, a.shape[1]):
        out = out + a[:, k:k + 1] * b[k:k + 1, :]
    return out


def solve(a, b):
    """
    Return X with A X = B (A square, B (n, m)), by Gaussian elimination in a fixed order.

    Partial pivoting takes the first row of the largest magnitude.

    :raises ValueError: when A is singular (a zero pivot)
    """
    a = np.array(a, dtype=float)
    x = np.array(b, dtype=float)
    n = a.shape[0]
    if a.shape != (n, n) or x.ndim != 2 or x.shape[0] != n:
        raise ValueError(f'cannot solve shapes {a.shape} and {x.shape}')
    for col in range(n):
        pivot = col + int(np.argmax(np.abs(a[col:, col])))
        if a[pivot, col] == 0.0:
            raise ValueError('the matrix is singular')
        if pivot != col:
            a[[col, pivot]] = a[[pivot, col]]
            x[[col, pivot]] = x[[pivot, col]]
        for row in range(col + 1, n):
            factor = a[row, col] / a[col, col]
            a[row, col:] = a[row, col:] - factor * a[col, col:]
            x[row] = x[row] - factor * x[col]
    for col in range(n - 1, -1, -1):
        for row in range(col + 1, n):
            x[col] = x[col] - a[col, row] * x[row]
        x[col] = x[col] / a[col, col]
    return x


#: Taylor terms of :func:`expm`, and the norm its scaled argument stays below: the
#: remainder of degree 18 at norm 1/2 is below 1e-22, far under a float64 ulp.
EXPM_DEGREE = 18
EXPM_NORM = 0.5


def expm(m):
    """
    Return exp(M) by scaling and squaring: exp(M / 2^s)^(2^s), the Taylor sum in Horner form.

    s is the least whole number with max row sum |M| / 2^s <= 1/2 (a power of two: the
    scaling is exact).
    """
    m = np.asarray(m, dtype=float)
    n = m.shape[0]
    norm = float(np.max(np.sum(np.abs(m), axis=1))) if n else 0.0
    s = 0
    while norm > EXPM_NORM:
        norm /= 2.0
        s += 1
    scaled = m / 2.0 ** s
    eye = np.eye(n)
    # Horner: I + X (I + X/2 (I + X/3 (... (I + X/d)))).
    out = eye + scaled / EXPM_DEGREE
    for k in range(EXPM_DEGREE - 1, 0, -1):
        out = eye + matmul(scaled, out) / k
    for _ in range(s):
        out = matmul(out, out)
    return out


def transpose(a):
    """Return A' as a contiguous array (the transpose moves no value, so no bits change)."""
    return np.ascontiguousarray(np.asarray(a, dtype=float).T)


#: Iterations of :func:`dare` at the most (doubling: each doubles the horizon).
DARE_ITERATIONS = 100


def dare(a, b, q, r):
    """
    Return the stabilising solution S of the discrete algebraic Riccati equation.

    S = A' S A - A' S B (R + B' S B)^-1 B' S A + Q, by the structure-preserving doubling
    algorithm (Chu, Fan, Lin and Wang, 2004): A_0 = A, G_0 = B R^-1 B', H_0 = Q, and

        W = I + G_k H_k,  A_k+1 = A_k W^-1 A_k,  G_k+1 = G_k + A_k W^-1 G_k A_k',
        H_k+1 = H_k + A_k' H_k W^-1 A_k,

    whose H_k is the Riccati recursion's S after 2^k steps. It stops when H repeats to
    the bit, or after :data:`DARE_ITERATIONS`; the result is symmetrised.

    :raises ValueError: when it does not settle (no stabilising solution)
    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    q, r = np.asarray(q, dtype=float), np.asarray(r, dtype=float)
    n = a.shape[0]
    eye = np.eye(n)
    g = matmul(b, solve(r, transpose(b)))
    h = q.copy()
    ak = a.copy()
    for _ in range(DARE_ITERATIONS):
        w = eye + matmul(g, h)
        w_a = solve(w, ak)  # W^-1 A_k
        w_g = solve(w, g)  # W^-1 G_k
        h_next = h + matmul(matmul(transpose(ak), h), w_a)
        g_next = g + matmul(matmul(ak, w_g), transpose(ak))
        ak = matmul(ak, w_a)
        settled = np.array_equal(h_next, h)
        g, h = g_next, h_next
        if settled or not np.all(np.isfinite(h)):
            break
    if not np.all(np.isfinite(h)) or not settled and not _near(h, q, a, b, r):
        raise ValueError('the Riccati equation has no stabilising solution here')
    return 0.5 * (h + transpose(h))


def _near(s, q, a, b, r):
    """Return whether S solves the Riccati equation to 1e-9 of its size."""
    bs = matmul(transpose(b), s)
    gain = solve(r + matmul(bs, b), matmul(bs, a))
    residual = q + matmul(matmul(transpose(a), s), a - matmul(b, gain)) - s
    return float(np.max(np.abs(residual))) <= 1e-9 * max(1.0, float(np.max(np.abs(s))))
