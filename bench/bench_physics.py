"""
Benchmark of dpend_ros.core.model.physics: speed, work-precision and long-run energy drift.

Run with `make bench` or, in the built environment, `python bench/bench_physics.py`.
Ratios are measured in the same run, so they hold on a noisy machine better than the
absolute figures.
"""

import math
import os
import sys
import time

from dpend_ros.core.model import physics
import numpy as np
from scipy.integrate import solve_ivp

import benchlib  # noqa: E402, I100  (first: it puts the test helpers on sys.path)
from lagrange_reference import reference_solution  # noqa: E402

REGULAR = physics.Params(m1=1.0, m2=2.0, l1=1.0, l2=0.7)
REGULAR_START = (1.0, -0.5, 0.0, 0.0)
CHAOTIC_START = (2.0, 2.5, 0.0, 0.0)
LOSSY = physics.Params(m1=1.0, m2=2.0, l1=1.0, l2=0.7, b1=0.3, b2=0.2, cf1=0.1, cf2=0.05)


def best_rate(function, repeats=5):
    """Return the best of ``repeats`` calls/s of ``function`` (which returns its count)."""
    best = 0.0
    for _ in range(repeats):
        began = time.perf_counter()
        count = function()
        best = max(best, count / (time.perf_counter() - began))
    return best


def numpy_rk4_step(params, dt):
    """Return a straightforward numpy-array RK4 of the same equations, for comparison."""
    m1, m2, l1, l2, g = params.m1, params.m2, params.l1, params.l2, params.g

    def f(y):
        d = y[0] - y[1]
        s, c = np.sin(d), np.cos(d)
        den = m1 + m2 * s * s
        w1 = (l2 * y[2] - l1 * c * y[3]) / (l1 * l1 * l2 * den)
        w2 = ((m1 + m2) * l1 * y[3] - m2 * l2 * c * y[2]) / (m2 * l1 * l2 * l2 * den)
        a = y[2] * y[3] * s / (l1 * l2 * den)
        b = m2 * s * c * (y[2] * w1 + y[3] * w2) / den
        return np.array([w1, w2, -(m1 + m2) * g * l1 * np.sin(y[0]) - a + b,
                         -m2 * g * l2 * np.sin(y[1]) + a - b])

    def step(y):
        k1 = f(y)
        k2 = f(y + 0.5 * dt * k1)
        k3 = f(y + 0.5 * dt * k2)
        k4 = f(y + dt * k3)
        return y + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)

    return step


def speed():
    state = physics.state_from_omega(*CHAOTIC_START, REGULAR)
    rk4 = physics.make_rk4_step(REGULAR, 1e-3)
    gl4 = physics.make_gl4_step(REGULAR, 1e-3)
    vectorised = numpy_rk4_step(REGULAR, 1e-3)

    def run(step, n, y):
        def go():
            s = y
            for _ in range(n):
                s = step(s)
            return n
        return go

    forced = physics.make_forced_rk4_step(LOSSY, 1e-3)

    def run_forced(n):
        def go():
            s = state
            for _ in range(n):
                s, _work = forced(s, 1.0, -0.5)
            return n
        return go

    rk4_rate = best_rate(run(rk4, 100000, state))
    forced_rate = best_rate(run_forced(100000))
    gl4_rate = best_rate(run(gl4, 20000, state))
    np_rate = best_rate(run(vectorised, 10000, np.array(state)))
    print('## Speed (single state, one core)')
    print('| integrator | steps/s | relative |')
    print('|---|---|---|')
    print(f'| rk4, pure CPython | {rk4_rate:,.0f} | 1 |')
    print(f'| rk4 forced (torques, damping, friction, work W), pure CPython | '
          f'{forced_rate:,.0f} | {forced_rate / rk4_rate:.3f} |')
    print(f'| rk4, numpy arrays | {np_rate:,.0f} | {np_rate / rk4_rate:.3f} '
          f'(pure Python is {rk4_rate / np_rate:.1f}x faster) |')
    print(f'| gl4, pure CPython | {gl4_rate:,.0f} | {gl4_rate / rk4_rate:.3f} '
          f'(one gl4 step costs {rk4_rate / gl4_rate:.1f} rk4 steps) |')
    print()
    return rk4_rate


def work_precision():
    t_end = 10.0
    ref = reference_solution(list(REGULAR_START), [t_end], 1.0, 2.0, 1.0, 0.7, REGULAR.g,
                             rtol=1e-13, atol=1e-13)[:2, -1]
    print(f'## Work-precision at t = {t_end} s, start {REGULAR_START[:2]} rad at rest,'
          ' m1 = 1, m2 = 2 kg, l1 = 1, l2 = 0.7 m')
    print('Error: max |phi - phi_ref| (rad); reference: Lagrange form, DOP853 at 1e-13.')
    print()
    print('| method | setting | error (rad) | wall time (s) |')
    print('|---|---|---|---|')
    state0 = physics.state_from_omega(*REGULAR_START, REGULAR)
    for dt in (1e-2, 1e-3, 1e-4):
        began = time.perf_counter()
        state = physics.integrate(state0, REGULAR, dt, int(round(t_end / dt)))
        wall = time.perf_counter() - began
        error = max(abs(state[0] - ref[0]), abs(state[1] - ref[1]))
        print(f'| rk4 | dt = {dt:g} s | {error:.2e} | {wall:.3f} |')
    field = physics.make_vector_field(REGULAR)
    for rtol in (1e-6, 1e-9, 1e-12):
        began = time.perf_counter()
        sol = solve_ivp(lambda _t, y: field(*y), (0.0, t_end), state0, method='DOP853',
                        rtol=rtol, atol=rtol)
        wall = time.perf_counter() - began
        error = max(abs(sol.y[0, -1] - ref[0]), abs(sol.y[1, -1] - ref[1]))
        print(f'| scipy DOP853 (same equations) | rtol = atol = {rtol:g} | {error:.2e} | '
              f'{wall:.3f} |')
    print()


def drift(integrator, dt, start, t_end=1000.0):
    state = physics.state_from_omega(*start, REGULAR)
    h0 = physics.hamiltonian(state, REGULAR)
    step = physics.make_step(integrator, REGULAR, dt)
    worst = 0.0
    every = max(1, int(round(0.1 / dt)))
    for i in range(int(round(t_end / dt))):
        state = step(state)
        if i % every == 0:
            worst = max(worst, abs(physics.hamiltonian(state, REGULAR) - h0))
    final = abs(physics.hamiltonian(state, REGULAR) - h0)
    return final / abs(h0), worst / abs(h0)


def energy():
    print('## Energy error after 1000 s, |H - H0| / |H0| (final; max sampled every 0.1 s)')
    print('| start | dt (s) | rk4 final | rk4 max | gl4 final | gl4 max |')
    print('|---|---|---|---|---|---|')
    for name, start in (('regular (1.0, -0.5)', REGULAR_START),
                        ('chaotic (2.0, 2.5)', CHAOTIC_START)):
        for dt in (1e-2, 1e-3):
            rk4 = drift('rk4', dt, start)
            gl4 = drift('gl4', dt, start)
            print(f'| {name} | {dt:g} | {rk4[0]:.2e} | {rk4[1]:.2e} | {gl4[0]:.2e} | '
                  f'{gl4[1]:.2e} |')
    print()


def main():
    print(f'# bench_physics ({sys.implementation.name} {sys.version.split()[0]}, '
          f'{os.cpu_count()} cores)')
    print()
    rk4_rate = speed()
    work_precision()
    energy()
    for target in (100000, 400000):
        print(f'free rk4 target >= {target:,} steps/s: '
              f'{"met" if rk4_rate >= target else "MISSED"}')
    assert math.isfinite(rk4_rate)


if __name__ == '__main__':
    with benchlib.report('physics'):
        main()
