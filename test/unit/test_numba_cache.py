"""
dpend_ros.envs.numba_cache: every kernel lands in numba's cache, for the types the package passes.

Run as make runs it, in a subprocess with a cache directory of its own; then numba tests
of the ensemble's rows and of the vector env, in another, add no kernel and no signature
to it: the cache holds what the package's own calls compile.
"""

import importlib.util
import os
import subprocess
import sys

from dpend_ros.core.model import ensemble_numba
from needs import need
import pytest

pytestmark = pytest.mark.full
ROOT = os.path.join(os.path.dirname(__file__), '..', '..')
#: The kernels: the ensemble's RK4 loops and the joint-state ones, the vector env's passes.
KERNELS = {'ensemble_numba._rk4_steps', 'ensemble_numba._rk4_rows', 'ensemble_numba._joint_rows',
           'ensemble_numba._changed', 'vector_numba._prepare', 'vector_numba._modes',
           'vector_numba._finish', 'vector_numba._observe'}
#: Their split twins, where numba's threads take large calls, and the look at its layer.
SPLIT = {'ensemble_numba._rk4_steps_split', 'ensemble_numba._rk4_rows_split',
         'ensemble_numba._joint_rows_split', 'vector_numba._finish_split',
         'vector_numba._observe_split'}
PROBE = 'ensemble_numba._probe'


def compiled(cache):
    """Return the cache's compiled entries: (kernel, its signature's file number)."""
    found = set()
    for _dirpath, _dirnames, names in os.walk(cache):
        for name in names:
            if name.endswith('.nbc'):
                kernel, _line, _py, number, _ext = name.replace('-', '.', 1).rsplit('.', 4)
                found.add((kernel, number))
    return found


def test_every_kernel_is_compiled_for_the_calls_the_tests_make(tmp_path):
    need(ensemble_numba.available(), 'numba is not installed')
    need(importlib.util.find_spec('gymnasium') is not None, 'gymnasium is not installed')
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path), PYTHONPATH=os.path.abspath(ROOT))
    done = subprocess.run([sys.executable, '-m', 'dpend_ros.envs.numba_cache'], env=env,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stdout == 'numba kernels compiled into its cache\n'
    made = compiled(tmp_path)
    work = ensemble_numba.PARALLEL_WORK
    path = ensemble_numba.threads_path(work, work)
    expected = KERNELS | ({PROBE} if path != 'caller' else set()) | (
        SPLIT if path == 'numba' else set())
    assert {kernel for kernel, _n in made} == expected
    tests = [os.path.join(os.path.dirname(__file__), name)
             for name in ('test_ensemble_numba.py', 'test_vector_numba.py')]
    # Those that step rows of both integrators and run the vector env's passes (the
    # threads' and forks' checks only call the same kernels again).
    ran = subprocess.run([sys.executable, '-m', 'pytest', '-p', 'no:cacheprovider', '-q',
                          '-p', 'no:xdist', '-k', 'every_row_is_stepped or compiled_passes',
                          *tests], env=env, capture_output=True, text=True,
                         timeout=600, cwd=os.path.dirname(os.path.dirname(__file__)))
    assert ran.returncode == 0, ran.stdout[-3000:]
    assert ' passed' in ran.stdout and 'deselected' in ran.stdout
    assert compiled(tmp_path) == made
