"""
RealAIGym simulation v3 (ICRA 2025): the shipped controllers knocked 15 times in 60 s.

Each shipped controller (swingup, tvlqr, mppi) runs the v3 protocol in process
(dpend_ros.core.benchmark, ``benchmark simulation --version v3``) on five knock seeds,
all held out: the swing-up and the TVLQR keep their v2 gains and plans (v3's plant is
v2's), and the global controller's v3 gains were tuned on other seeds (1001 and up,
entries.MPPI_GAINS). The score is the uptime over 60 s; the table gives its mean and
range over the seeds, the swing-ups, and the CPU a run takes, beside the published v3
entries (real_ai_gym_leaderboard, ICRA_2025 simulation results, as quoted in this
project's issue). One run of each node goes over ROS (the benchmark's --node mode with
--start) and must equal the in-process trajectory.

Run with `make bench`, or in the built environment `python bench/bench_v3.py`.
"""

import os
import statistics
import subprocess
import tempfile
import time

import benchlib
from dpend_ros.core import entries
from dpend_ros.core.benchmark import protocols, scores
from dpend_ros.core.control import mppi_numba

#: The knock seeds reported (numpy RandomState seeds, as ``--seed``).
SEEDS = (1, 2, 3, 4, 5)


def run(name, proto, seed):
    controller = entries.make_controller(name, proto)
    began = time.process_time()
    traj = protocols.run_trial(controller, proto, seed=seed)
    cpu = time.process_time() - began
    return scores.v3_result(traj, proto.params, proto.t_final), cpu


def over_ros(robot, seed, out, controller):
    """Return True when --node gives the in-process run's sim_swingup.csv, byte for byte."""
    common = ['simulation', '--version', 'v3', '--robot', robot, '--seed', str(seed),
              '--controller', controller]
    from ament_index_python.packages import get_package_prefix
    exe = os.path.join(get_package_prefix('dpend_ros'), 'lib', 'dpend_ros', 'benchmark')
    subprocess.run([exe, *common, '--output', os.path.join(out, 'in')], check=True,
                   capture_output=True)
    began = time.monotonic()
    subprocess.run([exe, *common, '--output', os.path.join(out, 'ros'), '--node',
                    f'dpend_{controller}', '--start', '--namespace',
                    f'/bench_v3_{os.getpid()}'],
                   check=True, capture_output=True)
    wall = time.monotonic() - began

    def read(kind):
        with open(os.path.join(out, kind, 'sim_swingup.csv'), 'rb') as f:
            return f.read()
    return read('in') == read('ros'), wall


def main():
    if mppi_numba.available():
        mppi_numba.warm_up()  # numba's compilation (or its cache's load) is not a run's CPU
    print('## Simulation v3: 60 s, 15 knocks, scored by the time up')
    print()
    print(f'Five knock seeds ({", ".join(map(str, SEEDS))}), none tuned on; the score is '
          'the uptime / 60 s.')
    print()
    print('| robot | controller | score, mean (range) | uptime, mean | swing-ups, mean | '
          'CPU a run | published best |')
    print('|---|---|---:|---:|---:|---:|---|')
    for robot in protocols.ROBOTS:
        proto = protocols.protocol('v3', robot)
        published = ', '.join(f'{k} {v:.3f}' for k, v in protocols.PUBLISHED_V3[robot].items())
        for name in [c for c in entries.CONTROLLERS if entries.offers(c, proto)]:
            results = [run(name, proto, seed) for seed in SEEDS]
            values = [r['score'] for r, _cpu in results]
            mean = statistics.fmean(values)
            uptime = statistics.fmean(r['uptime'] for r, _cpu in results)
            ups = statistics.fmean(r['swingups'] for r, _cpu in results)
            cpu = statistics.fmean(c for _r, c in results)
            print(f'| {robot} | {name} | {mean:.3f} ({min(values):.3f} to '
                  f'{max(values):.3f}) | {uptime:.1f} s | {ups:.1f} | {cpu:.1f} s | '
                  f'{published} |')
            benchlib.figure(f'{name}_{robot}', f'{mean:.3f}')
    print()
    for controller in entries.NODES:
        with tempfile.TemporaryDirectory() as out:
            same, wall = over_ros('pendubot', SEEDS[0], out, controller)
        print(f'Over ROS (`--controller {controller} --node dpend_{controller} --start`, '
              f'pendubot, seed {SEEDS[0]}): the trajectory is the in-process one bit for '
              f'bit: {"yes" if same else "NO"}; the 60 s run in lockstep took {wall:.0f} s '
              'of wall time.')
        print()
    print('The swing-up and the TVLQR are not global: both swing up from hanging and catch '
          'at the top, and after a knock the energy pumping starts again from wherever it '
          'leaves the pendulum, which often takes longer than the next knock allows (the '
          'TVLQR hands over to that same law once its 2 s plan is done). The global '
          'controller (mppi) plans from wherever the knock leaves it '
          '(docs/control.md).')


if __name__ == '__main__':
    with benchlib.report('v3'):
        main()
