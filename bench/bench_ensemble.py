"""
Benchmark of the ensemble core against a plain C loop of the same RK4, in the same run.

Run with `make bench`, or in the built environment `python bench/bench_ensemble.py`. The C
loop is compiled here with `cc -O2` (no -ffast-math, no -march, so no FMA contraction):
the same operations in the same order as dpend_ros.core.model.physics, one pendulum after another.
Both run on one core; the final states are compared bit for bit. The ensemble core is
measured twice: with numpy alone (the scalar core below ensemble.SMALL pendulums), and
with the optional numba backend where it is installed; then the numba backend on one
thread against every core the process may use.
"""

import ctypes
import multiprocessing
import os
import subprocess
import sys
import tempfile
import time

import benchlib
from dpend_ros.core.model import ensemble, ensemble_numba, physics
import numpy as np

C_SOURCE = r"""
#include <math.h>
static void f(const double *k, double q1, double q2, double p1, double p2, double *o) {
    /* k: m1, m2, l1, l2, k_w1, k_w2, k_a, total_l1, m2_l2, -grav1, -grav2 */
    double d = q1 - q2, s = sin(d), c = cos(d);
    double m12 = k[2] * c + k[3];
    double inv = 1.0 / (k[4] + k[5] * s * s - k[6] * c);
    double w1 = (k[1] * p1 - m12 * p2) * inv;
    double w2 = (k[0] * p2 - m12 * p1) * inv;
    double coupling = k[2] * s * w1 * w2;
    o[0] = w1; o[1] = w2; o[2] = k[7] * sin(q1) - coupling; o[3] = k[8] * sin(q2) + coupling;
}
void rk4(double *y, long n, long steps, double dt, const double *k) {
    double half = 0.5 * dt, sixth = dt / 6.0;
    for (long i = 0; i < n; i++) {
        double *s = y + 4 * i, q1 = s[0], q2 = s[1], p1 = s[2], p2 = s[3];
        double a[4], b[4], c[4], d[4];
        for (long t = 0; t < steps; t++) {
            f(k, q1, q2, p1, p2, a);
            f(k, q1 + half * a[0], q2 + half * a[1], p1 + half * a[2], p2 + half * a[3], b);
            f(k, q1 + half * b[0], q2 + half * b[1], p1 + half * b[2], p2 + half * b[3], c);
            f(k, q1 + dt * c[0], q2 + dt * c[1], p1 + dt * c[2], p2 + dt * c[3], d);
            q1 = q1 + sixth * (a[0] + 2.0 * (b[0] + c[0]) + d[0]);
            q2 = q2 + sixth * (a[1] + 2.0 * (b[1] + c[1]) + d[1]);
            p1 = p1 + sixth * (a[2] + 2.0 * (b[2] + c[2]) + d[2]);
            p2 = p2 + sixth * (a[3] + 2.0 * (b[3] + c[3]) + d[3]);
        }
        s[0] = q1; s[1] = q2; s[2] = p1; s[3] = p2;
    }
}
/* The same loop split as the package splits a call: rows in one block a thread, and
   after each call (one step of every row) all wait for all. The waiters spin, as
   OpenMP's do between loops, so that no call waits for a sleeping thread to wake. */
#include <pthread.h>
#include <stdatomic.h>
#include <stdlib.h>
typedef struct { double *y; long lo, hi, calls; double dt; const double *k;
                 atomic_long *arrived; long threads; } block;
static void *run_block(void *arg) {
    block *b = arg;
    for (long c = 0; c < b->calls; c++) {
        rk4(b->y + 4 * b->lo, b->hi - b->lo, 1, b->dt, b->k);
        atomic_fetch_add(b->arrived, 1);
        while (atomic_load(b->arrived) < (c + 1) * b->threads) { }
    }
    return 0;
}
void rk4_split(double *y, long n, long calls, double dt, const double *k, long threads) {
    pthread_t *ids = malloc(threads * sizeof *ids);
    block *blocks = malloc(threads * sizeof *blocks);
    atomic_long arrived = 0;
    for (long t = 0; t < threads; t++) {
        blocks[t] = (block){y, n * t / threads, n * (t + 1) / threads, calls, dt, k,
                            &arrived, threads};
        if (t) pthread_create(&ids[t], 0, run_block, &blocks[t]);
    }
    run_block(&blocks[0]);
    for (long t = 1; t < threads; t++) pthread_join(ids[t], 0);
    free(ids);
    free(blocks);
}
"""
#: A hand-over alone: one call of RowStepper.step over 4,096 rows that takes none of
#: their steps (every mode 0), timed on the path that DPEND_ROS_THREADS and numba's
#: threading layer make, in a process of its own (the layer is the process's).
HANDOVER = r"""
import statistics, sys, time
import numpy as np
from dpend_ros.core.model import ensemble, ensemble_numba, physics
n = 4096
stepper = ensemble.RowStepper(physics.Params(), 1e-3, 'rk4')
y, mode, tau = np.zeros((n, 4)), np.zeros(n, dtype=np.int8), np.zeros(n)
stepper.step(y, mode, tau, tau)
times = []
for _ in range(3000):
    began = time.perf_counter()
    stepper.step(y, mode, tau, tau)
    times.append(time.perf_counter() - began)
print(ensemble_numba.threads_path(n, n), statistics.median(times) * 1e6)
"""
#: Rounds of one thread against every core, each timed in turn.
ROUNDS = 7
#: Pendulum-steps per measurement: enough for a second or so of work.
WORK = 4_000_000
DT = 1e-3


def compile_c(directory):
    source = os.path.join(directory, 'rk4.c')
    library = os.path.join(directory, 'librk4.so')
    with open(source, 'w') as f:
        f.write(C_SOURCE)
    subprocess.run(['cc', '-O2', '-shared', '-fPIC', '-pthread', '-o', library, source,
                    '-lm'], check=True)
    lib = ctypes.CDLL(library)
    lib.rk4.argtypes = [ctypes.c_void_p, ctypes.c_long, ctypes.c_long, ctypes.c_double,
                        ctypes.c_void_p]
    lib.rk4_split.argtypes = [ctypes.c_void_p, ctypes.c_long, ctypes.c_long, ctypes.c_double,
                              ctypes.c_void_p, ctypes.c_long]
    return lib


def c_split_speedup(lib, k, threads, n=4096, calls=400):
    """
    Return the C loop's speed-up split on ``threads`` threads, against one, in one process.

    One step of every row a call, all waiting for all after each: the least that a split
    call of n rows costs on these cores, with no Python and no numba.
    """
    y0 = np.ascontiguousarray(starts(n, physics.Params()))

    def timed(count):
        y = y0.copy()
        began = time.perf_counter()
        lib.rk4_split(y.ctypes.data, n, calls, DT, k.ctypes.data, count)
        return time.perf_counter() - began, y
    one, y_one = timed(1)
    every, y_every = timed(threads)
    if not np.array_equal(y_one, y_every):
        sys.exit('the split C loop disagrees with itself on one thread')
    return one / every


def starts(n, params):
    phi2 = 2.5 + np.linspace(0.0, 1e-3, n)
    return ensemble.states_from_omega(np.full(n, 2.0), phi2, 0.0, 0.0, params)


def best_of(repeats, run):
    return min(run() for _ in range(repeats))


def main():
    params = physics.Params()
    # The first 9 field constants (the conservative ones), as the C loop's k[] takes them.
    k = np.array(physics.field_constants(params)[:9])
    os.environ[ensemble_numba.THREADS] = '1'  # one core, as the C loop
    with tempfile.TemporaryDirectory() as directory:
        lib = compile_c(directory)
        print(f'RK4 pendulum-steps per second, one core, dt {DT} s '
              f'(numpy {np.__version__}, {os.cpu_count()} cores, best of 3):')
        print('| N | C loop (cc -O2) | numpy fallback | fallback / C | numba | numba / C |')
        print('|---:|---:|---:|---:|---:|---:|')
        for n in (1, 100, 10_000, 100_000):
            steps = max(20, WORK // n // (20 if n < ensemble.SMALL else 1))
            states = starts(n, params)

            def run_c():
                y = np.ascontiguousarray(states.copy())
                began = time.perf_counter()
                lib.rk4(y.ctypes.data, n, steps, DT, k.ctypes.data)
                run_c.result = y
                return time.perf_counter() - began

            def run_ensemble(backend):
                crowd = ensemble.Ensemble(states, params, DT, backend=backend)
                crowd.step()  # numba compiles (or loads its cache) on the first call
                crowd.set_states(states)
                began = time.perf_counter()
                for _ in range(steps):
                    crowd.step()
                elapsed = time.perf_counter() - began
                run_ensemble.result = crowd.states
                return elapsed

            c_time = best_of(3, run_c)
            cells = [f'{n:,}', f'{n * steps / c_time / 1e6:.2f} M/s']
            fallback = 'scalar' if n < ensemble.SMALL else 'numpy'
            for backend in (fallback, 'numba'):
                if backend == 'numba' and not ensemble_numba.available():
                    cells += ['not installed', '']
                    continue
                e_time = best_of(3, lambda: run_ensemble(backend))
                if not np.array_equal(run_c.result, run_ensemble.result):
                    sys.exit(f'N={n}: C and the {backend} backend disagree')
                cells += [f'{n * steps / e_time / 1e6:.2f} M/s', f'{c_time / e_time:.0%}']
            print('| ' + ' | '.join(cells) + ' |')
        print('C and the ensemble core agree bit for bit at every N.')
        print()
        del os.environ[ensemble_numba.THREADS]
        threads(params, lib, k)


def c_rate(lib, k, n, steps, core, out):
    """Run the C loop over n pendulums pinned to ``core``; put its rate (1/s) in ``out``."""
    os.sched_setaffinity(0, {core})
    y = np.ascontiguousarray(starts(n, physics.Params()))
    began = time.perf_counter()
    lib.rk4(y.ctypes.data, n, steps, DT, k.ctypes.data)
    out.put(n * steps / (time.perf_counter() - began))


def c_on_cores(lib, k, cores, n=100_000, steps=40):
    """Return the C loop's pendulum-steps/s summed over one process a core, at once."""
    context = multiprocessing.get_context('fork')
    out = context.Queue()
    workers = [context.Process(target=c_rate, args=(lib, k, n, steps, core, out))
               for core in cores]
    for w in workers:
        w.start()
    rates = [out.get(timeout=300) for _ in workers]
    for w in workers:
        w.join(timeout=60)
    return sum(rates)


def cores_ceiling(lib, k, cores):
    """
    Return what the cores give the C loop together: one process a core at once, summed.

    Against one process alone, on each core in turn (the mean): the VM's cores are not
    alike, and one alone on the slower would make two seem more than twice one.
    """
    alone = np.mean([c_on_cores(lib, k, [core]) for core in cores])
    return c_on_cores(lib, k, cores) / alone


def threads(params, lib, k):
    """Time the numba backend on one thread and on every core, in turn (best of 5 each)."""
    cores = sorted(os.sched_getaffinity(0))
    if not ensemble_numba.available() or len(cores) < 2:
        print('Every core: not measured (numba is not installed, or one core).')
        return
    # The machine's own ceiling: the C loop in one process a core at once, against one.
    ups = [cores_ceiling(lib, k, cores) for _ in range(3)]
    ceiling = float(np.median(ups))
    print(f'The machine: the C loop at N = 100,000 in {len(cores)} processes at once, one a '
          f'core, sums to {ceiling:.2f} times one process alone on each core in turn (the '
          'median of 3): what its cores give together.')
    print()
    benchlib.figure('cores_ceiling', f'{ceiling:.2f}')
    handover(len(cores))
    print(f'The numba backend on one thread (`{ensemble_numba.THREADS}=1`) and on the '
          f'{len(cores)} cores (the default), timed in turn in each of {ROUNDS} rounds (the '
          "VM's speed drifts: a ratio of one round's two is sound, one of figures taken "
          'minutes apart is not); the results are the same bits:')
    print()
    print('| N | one thread, median | every core, median | speed-up (rounds) | median |')
    print('|---:|---:|---:|---|---:|')
    for n in (2_048, 10_000, 100_000):
        steps = max(20, WORK // n)
        states = starts(n, params)
        crowds = {}
        for setting in ('1', str(len(cores))):
            os.environ[ensemble_numba.THREADS] = setting
            crowds[setting] = ensemble.Ensemble(states, params, DT, backend='numba')
            crowds[setting].step()  # compiled, or loaded from the cache
        rounds = []
        for _ in range(ROUNDS):
            rates = []
            for setting, crowd in crowds.items():
                os.environ[ensemble_numba.THREADS] = setting
                crowd.set_states(states)
                began = time.perf_counter()
                for _ in range(steps):
                    crowd.step()
                rates.append(n * steps / (time.perf_counter() - began))
            rounds.append(rates)
        del os.environ[ensemble_numba.THREADS]
        one, every = (crowd.states for crowd in crowds.values())
        if not np.array_equal(one, every):
            sys.exit(f'N={n}: one thread and every core disagree')
        ups = [b / a for a, b in rounds]
        speedup = float(np.median(ups))
        one_rate, every_rate = np.median(np.array(rounds), axis=0)
        print(f'| {n:,} | {one_rate / 1e6:.2f} M/s | {every_rate / 1e6:.2f} M/s | '
              f"{', '.join(f'{u:.2f}' for u in ups)} | {speedup:.2f}x |")
        if n == 100_000:
            benchlib.figure('threads_speedup', f'{speedup:.2f}')


def handover(cores):
    """Time a call that hands its rows to threads and takes no steps, on each path."""
    print('A hand-over: one call of the row stepper over 4,096 rows that takes none of '
          'their steps, the median of 3,000, in a process of its own for each path, '
          '3 rounds in turn:')
    print()
    settings = (('its calling thread alone', {ensemble_numba.THREADS: '1'}),
                ("numba's threads (its OpenMP layer)", {ensemble_numba.THREADS: str(cores)}),
                ("the pool of Python threads (numba's workqueue layer, not thread-safe)",
                 {ensemble_numba.THREADS: str(cores), 'NUMBA_THREADING_LAYER': 'workqueue'}))
    times = {name: [] for name, _env in settings}
    for _ in range(3):
        for name, env in settings:
            out = subprocess.run([sys.executable, '-c', HANDOVER], check=True,
                                 capture_output=True, text=True,
                                 env={**os.environ, **env}).stdout.split()
            times[name].append((out[0], float(out[1])))
    print('| the blocks run on | path | us a call (rounds) | median |')
    print('|---|---|---:|---:|')
    medians = {}
    for name, _env in settings:
        paths = {path for path, _t in times[name]}
        values = [t for _p, t in times[name]]
        medians[name] = float(np.median(values))
        print(f"| {name} | {', '.join(sorted(paths))} | "
              f"{', '.join(f'{t:.1f}' for t in values)} | {medians[name]:.1f} |")
    alone, numba_us, pool_us = (medians[name] for name, _env in settings)
    print()
    print(f'Less the call on its calling thread alone, a hand-over takes {numba_us - alone:.0f}'
          f" us on numba's threads and {pool_us - alone:.0f} us on the pool: numba's stay "
          "awake a while after each call, the pool's sleep, and this VM takes tens of "
          'microseconds to wake one.')
    print()
    benchlib.figure('handover_numba_us', f'{numba_us - alone:.0f}')
    benchlib.figure('handover_pool_us', f'{pool_us - alone:.0f}')


if __name__ == '__main__':
    with benchlib.report('ensemble'):
        main()
