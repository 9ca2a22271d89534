"""
A pool of worker processes for the full-size checks: both cores, one BLAS thread each.

Spawned afresh (the test process may hold ROS threads that a fork would copy), with one
BLAS thread in their environment (the benchmark's own rule for its workers,
:func:`dpend_ros.ros.harness.benchmark.one_blas_thread`): a worker's BLAS then starts no
threads of its own, which beside the other worker would contend for the two cores
(seen: a BLAS thread spinning at half a core in each worker, ten times the wall time).
"""

from concurrent.futures import ProcessPoolExecutor
import contextlib
import multiprocessing

from dpend_ros.ros.harness.benchmark import one_blas_thread


@contextlib.contextmanager
def worker_pool(workers=2):
    """Yield a ProcessPoolExecutor of ``workers`` spawned processes with one BLAS thread."""
    with one_blas_thread(), ProcessPoolExecutor(
            workers, mp_context=multiprocessing.get_context('spawn')) as pool:
        yield pool
