"""
Compile the package's numba kernels into numba's cache: ``python -m dpend_ros.envs.numba_cache``.

The kernels of the ensemble (:mod:`dpend_ros.core.model.ensemble_numba`) and of the
vector env (:mod:`dpend_ros.envs.vector_numba`) compile at their first call, some 15 s of
a core in all, and are then loaded from the cache that numba keeps beside their modules
(``cache=True``). make runs this once after an install, so that each test worker, and the
first run of an ensemble or a training, loads them instead. It makes each one through the
calls the package itself makes, so that each kernel is compiled for the argument types
those calls pass: with two rows, and with :data:`~.ensemble_numba.PARALLEL_WORK` rows,
which a machine of several cores splits between threads (the loops' split twins).
"""

import sys

from dpend_ros.core.model import ensemble, ensemble_numba, physics
import numpy as np


def compile_kernels():
    """Compile (or load) every numba kernel of the package; return False without numba."""
    if not ensemble_numba.available():
        return False
    params = physics.Params(b1=0.01, b2=0.02)
    for n in (2, ensemble_numba.PARALLEL_WORK):
        states = [physics.state_from_omega(0.1 * (k % 3), -0.2, 0.3, 0.0, params)
                  for k in range(n)]
        crowd = ensemble.Ensemble(states, params, 1e-3, backend='numba')
        crowd.step(np.full(n, 0.1), 0.05)
        crowd.step()
        mode = np.arange(n, dtype=np.int8) % 3
        tau = np.linspace(-0.3, 0.3, n)
        for integrator in ('rk4', 'rk4_joint'):
            y = np.array(states)
            ensemble.RowStepper(params, 1e-3, integrator).step(y, mode, tau, -tau)
            _vector_env(integrator, n)
    return True


def _vector_env(integrator, n):
    import gymnasium  # the ids are registered: this module is in dpend_ros.envs
    venv = gymnasium.make_vec('dpend_ros/Pendubot-v0', num_envs=n,
                              vectorization_mode='vector_entry_point', episode_time=0.01,
                              control_period=0.004, integrator=integrator)
    venv.reset(seed=0)
    for _ in range(4):  # past the episode's end: an autoreset
        venv.step(np.zeros((n, 1)))
    venv.close()


def main():
    """Compile the kernels; say so, or that numba is not installed (exit 0 either way)."""
    if compile_kernels():
        print('numba kernels compiled into its cache')
    else:
        print('numba is not installed: nothing to compile')
    return 0


if __name__ == '__main__':
    sys.exit(main())
