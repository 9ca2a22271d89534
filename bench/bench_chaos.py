"""
Benchmark of `chaos flipmap` at 200 x 200, in this process and on a Dask LocalCluster.

The real command, in the same run: in this process (numba, and the numpy fallback)
against a 2-worker LocalCluster.

Run with `make bench`, or in the built environment `python bench/bench_chaos.py
[--figures docs]`; with --figures it also writes the docs' flip map and Poincare
section there. "command" is the whole command's wall time (Python start-up, cluster
start and stop, figure); "tiles" is from the first tile sent to the last result. The
grids are compared exactly.
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

import benchlib  # noqa: E402, I100  (first: it puts the test helpers on sys.path)
from processes import executable  # noqa: E402

FLIPMAP = ['flipmap', '--grid', '200', '--dt', '0.01']


def timed(args, cwd, env=None):
    """Run chaos; return wall times (s): the command, its tiles, the cluster's start-up."""
    began = time.monotonic()
    run = subprocess.run([executable('chaos'), *args], cwd=cwd, capture_output=True,
                         text=True, env=env)
    wall = time.monotonic() - began
    if run.returncode != 0:
        sys.exit(f'chaos {" ".join(args)} failed:\n{run.stderr}')
    meta_path = os.path.join(cwd, args[args.index('--output') + 1] + '.json')
    if not os.path.exists(meta_path):
        return wall, wall, 0.0
    with open(meta_path) as f:
        meta = json.load(f)
    return wall, meta['tiles_s'], meta['cluster_start_up_s']


def compare(t_max, work):
    args = FLIPMAP + ['--t-max', str(t_max)]
    fallback = dict(os.environ, DPEND_ROS_NUMBA='0')
    rows = [('in-process, numba', timed(args + ['--output', 'a'], work)),
            ('in-process, numpy fallback', timed(args + ['--output', 'b'], work, fallback)),
            ('LocalCluster, 2 workers, numba',
             timed(args + ['--workers', '2', '--output', 'c'], work))]
    grids = [np.load(os.path.join(work, f'{x}.npy')) for x in 'abc']
    if not all(np.array_equal(grids[0], g) for g in grids[1:]):
        sys.exit('the grids differ')
    print(f'chaos {" ".join(args)} ({os.cpu_count()} cores; the three grids are identical):')
    print('| where | command | tiles | cluster start-up | speed-up, tiles | '
          'speed-up, command |')
    print('|---|---:|---:|---:|---:|---:|')
    base_wall, base_grid, _ = rows[0][1]
    for name, (wall, grid, start_up) in rows:
        print(f'| {name} | {wall:.1f} s | {grid:.1f} s | {start_up:.1f} s | '
              f'{base_grid / grid:.2f} | {base_wall / wall:.2f} |')


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--figures', help='write flipmap.png and poincare.png here')
    options = parser.parse_args()
    with tempfile.TemporaryDirectory() as work:
        for t_max in (20, 100):
            compare(t_max, work)
    if options.figures:
        out = os.path.abspath(options.figures)
        for args in (['flipmap', '--grid', '400', '--t-max', '30', '--workers', '2',
                      '--output', os.path.join(out, 'flipmap')],
                     ['poincare', '--t-max', '1000', '--output', os.path.join(out, 'poincare')]):
            print(f'chaos {" ".join(args)}: {timed(args, out)[0]:.1f} s')


if __name__ == '__main__':
    with benchlib.report('chaos'):
        main()
