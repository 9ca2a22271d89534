"""
A pool of worker processes for the full-size checks: both cores, one BLAS thread each.

Spawned afresh (the test process may hold ROS threads that a fork would copy), with
OPENBLAS_NUM_THREADS=1 in their environment: a worker's BLAS then starts no threads of
its own, which beside the other worker would contend for the two cores (seen: a BLAS
thread spinning at half a core in each worker, ten times the wall time).
"""

from concurrent.futures import ProcessPoolExecutor
import contextlib
import multiprocessing
import os

#: One thread for each BLAS library the workers load (numpy's and scipy's OpenBLAS).
ONE_THREAD = {'OPENBLAS_NUM_THREADS': '1', 'OMP_NUM_THREADS': '1', 'MKL_NUM_THREADS': '1'}


@contextlib.contextmanager
def worker_pool(workers=2):
    """Yield a ProcessPoolExecutor of ``workers`` spawned processes with one BLAS thread."""
    saved = {name: os.environ.get(name) for name in ONE_THREAD}
    os.environ.update(ONE_THREAD)
    try:
        with ProcessPoolExecutor(workers,
                                 mp_context=multiprocessing.get_context('spawn')) as pool:
            yield pool
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value
