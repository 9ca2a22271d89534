"""The compiled loops on several threads: the same bits on one thread or two, safe to share."""

import hashlib
import multiprocessing
import os
import subprocess
import sys
import threading

from dpend_ros.core.model import ensemble, ensemble_numba, physics
from needs import need
import numpy as np
import pytest

need(ensemble_numba.available(), 'numba is not installed')
need(len(os.sched_getaffinity(0)) >= 2, 'the threaded calls need two cores')

HERE = os.path.dirname(os.path.abspath(__file__))
N = 5000  # rows: above PARALLEL_WORK, and not a multiple of the thread count

# Every large call, as a fingerprint of its results: the ensemble's free and forced
# steps, the row stepper's rk4 and rk4_joint with every mode, and the vector env.
PROGRAM = r"""
import hashlib, sys
import numpy as np
from dpend_ros.core.model import ensemble, ensemble_numba, physics
params = physics.Params()
n = int(sys.argv[1])
rng = np.random.default_rng(4)
start = ensemble.states_from_omega(rng.uniform(-3, 3, n), rng.uniform(-3, 3, n),
                                   rng.uniform(-5, 5, n), rng.uniform(-5, 5, n), params)
digest = hashlib.sha256()
crowd = ensemble.Ensemble(start, params, 1e-3, backend='numba')
for k in range(30):
    crowd.step(*((0.5, -0.25) if k % 2 else ()))
digest.update(crowd.states.tobytes())
mode = rng.integers(0, 3, n).astype(np.int8)
tau1, tau2 = rng.uniform(-4, 4, n), rng.uniform(-4, 4, n)
for integrator in ('rk4', 'rk4_joint'):
    stepper = ensemble.RowStepper(params, 2e-3, integrator)
    assert stepper.backend == 'numba'
    y = np.ascontiguousarray(start.copy())
    for _ in range(30):
        stepper.step(y, mode, tau1, tau2)
    digest.update(y.tobytes())
try:
    import dpend_ros.envs.vector as vector
except ImportError:  # no gymnasium: the core's calls alone
    pass
else:
    env = vector.PendulumVectorEnv(num_envs=n, start_spread=(0.4, 0.4, 1.0, 1.0))
    obs, _ = env.reset(seed=2)
    digest.update(obs.tobytes())
    for _ in range(20):
        out = env.step(rng.uniform(-6, 6, (n, 1)))
        for part in out[:4]:
            digest.update(np.ascontiguousarray(part).tobytes())
print(ensemble_numba._parts(n, n), ensemble_numba.threads_path(n, n), digest.hexdigest())
"""


def start(threads, n=N, layer=None):
    """Start PROGRAM in a fresh process with DPEND_ROS_THREADS (and numba's layer) set."""
    env = dict(os.environ, PYTHONPATH=os.path.dirname(HERE) + '/..')
    env[ensemble_numba.THREADS] = str(threads)
    env.pop('NUMBA_THREADING_LAYER', None)
    if layer is not None:
        env['NUMBA_THREADING_LAYER'] = layer
    return subprocess.Popen([sys.executable, '-c', PROGRAM, str(n)], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def result(process):
    """Return (parts, path, digest) of a started PROGRAM, which must end in its deadline."""
    try:
        out, err = process.communicate(timeout=300)
    finally:
        process.kill()
    assert process.returncode == 0, err
    parts, path, digest = out.split()
    return int(parts), path, digest


def test_one_thread_or_two_on_either_path_give_the_same_bits():
    # Side by side: each uses the cores only part of the time. numba's workqueue layer is
    # not thread-safe: with it, the blocks go to the pool.
    runs = [start(1), start(2), start(2, layer='workqueue')]
    one, two, pooled = (result(run) for run in runs)
    assert (one[0], two[0], pooled[0]) == (1, 2, 2), 'the calls were split as set'
    assert one[1] == 'caller' and pooled[1] == 'pool'
    assert one[2] == pooled[2]
    need(two[1] == 'numba', "numba has no thread-safe threading layer here (Debian's "
         'libgomp1 gives it OpenMP)')
    assert two[2] == one[2]


def test_a_small_call_stays_on_its_thread_and_a_bad_setting_is_every_core(monkeypatch):
    monkeypatch.delenv(ensemble_numba.THREADS, raising=False)
    assert ensemble_numba._parts(ensemble_numba.PARALLEL_WORK - 1, 10 ** 6) == 1
    assert ensemble_numba._parts(10 ** 6, 1) == 1
    assert ensemble_numba._parts(10 ** 6, 10 ** 6) == len(os.sched_getaffinity(0))
    monkeypatch.setenv(ensemble_numba.THREADS, 'many')
    assert ensemble_numba._parts(10 ** 6, 10 ** 6) == len(os.sched_getaffinity(0))
    monkeypatch.setenv(ensemble_numba.THREADS, '0')
    assert ensemble_numba._parts(10 ** 6, 10 ** 6) == 1


def _steps(start, params, out, key):
    crowd = ensemble.Ensemble(start, params, 1e-3, backend='numba')
    for _ in range(40):
        crowd.step(0.3, 0.0)
    out[key] = crowd.states


def test_calls_from_several_threads_at_once_each_give_their_own_numbers():
    params = physics.Params()
    starts = [ensemble.states_from_omega(np.full(N, 1.0 + k), np.full(N, 2.0), 0.0, 0.0,
                                         params) for k in range(3)]
    alone = {}
    for k, start in enumerate(starts):
        _steps(start, params, alone, k)
    together = {}
    threads = [threading.Thread(target=_steps, args=(s, params, together, k))
               for k, s in enumerate(starts)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=120)
    assert not any(t.is_alive() for t in threads)
    for k in alone:
        np.testing.assert_array_equal(alone[k], together[k])


def _large_call():
    """Return the digest of one large free rk4_steps call (split between threads)."""
    y = np.zeros((N, 4))
    y[:, 0] = 0.5
    ensemble_numba.rk4_steps(y, 3, 1e-3, tuple(physics.field_constants(physics.Params())),
                             False, 0.0, 0.0)
    return hashlib.sha256(y.tobytes()).hexdigest()


def _child(queue):
    queue.put(_large_call())


def test_a_forked_child_runs_large_calls_on_a_pool_of_its_own():
    parent = _large_call()  # the parent's pool exists before the fork
    context = multiprocessing.get_context('fork')
    queue = context.Queue()
    child = context.Process(target=_child, args=(queue,))
    child.start()
    try:
        digest = queue.get(timeout=120)
    finally:
        child.join(timeout=30)
        if child.is_alive():
            child.kill()
    assert digest == parent


@pytest.mark.parametrize('n', [1, 2, 3, 2049])
def test_every_row_is_stepped_once_however_the_rows_are_split(n, monkeypatch):
    monkeypatch.setenv(ensemble_numba.THREADS, '2')
    params = physics.Params()
    start = ensemble.states_from_omega(np.linspace(0, 1, n), np.full(n, 2.0), 0.0, 0.0,
                                       params)
    steps = ensemble_numba.PARALLEL_WORK // n + 1  # just enough work to be split
    assert ensemble_numba._parts(n * steps, n) == min(n, 2)
    y = np.ascontiguousarray(start.copy())
    ensemble_numba.rk4_steps(y, steps, 1e-3, tuple(physics.field_constants(params)), False,
                             0.0, 0.0)
    monkeypatch.setenv(ensemble_numba.THREADS, '1')
    z = np.ascontiguousarray(start.copy())
    ensemble_numba.rk4_steps(z, steps, 1e-3, tuple(physics.field_constants(params)), False,
                             0.0, 0.0)
    np.testing.assert_array_equal(y, z)
    assert not np.array_equal(y, start)
