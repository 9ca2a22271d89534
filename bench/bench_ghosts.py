"""
Benchmark of ghost pendulums: the sim's CPU with 10 ghosts against none, in the same run.

Run with `make bench`, or in the built environment `python bench/bench_ghosts.py`. Both
sims run at the defaults (dt 1 ms, 100 samples/s, real time) for the same wall time, one
after the other, with a subscriber on phase_state and ghost_states.
"""

import os
import time

import benchlib  # noqa: E402, I100  (first: it puts the test helpers on sys.path)
from bench_sim import cpu_seconds  # noqa: E402, I100
from dds import TestNode  # noqa: E402
from dpend_ros.core.model import ensemble_numba  # noqa: E402
from dpend_ros.ros.topics import ghost_states  # noqa: E402
from processes import RosProcess  # noqa: E402
from sim_helpers import sim_args  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

WINDOW = 20.0


def measure(ros, ghosts, numba=True):
    namespace = f'/bench_ghosts_{ghosts}_{int(numba)}'
    os.environ[ensemble_numba.SWITCH] = '1' if numba else '0'
    phases = ros.subscribe(Float64MultiArray, f'{namespace}/phase_state')
    ros.subscribe(Float64MultiArray, f'{namespace}/{ghost_states.TOPIC}')
    sim = RosProcess('sim', *sim_args(namespace, ghosts=ghosts, publish_clock=False))
    try:
        phases.wait_for(100)
        cpu0, wall0 = cpu_seconds(sim.popen.pid), time.monotonic()
        time.sleep(WINDOW)
        return (cpu_seconds(sim.popen.pid) - cpu0) / (time.monotonic() - wall0)
    finally:
        sim.stop()
        ros.unsubscribe_all()


def main():
    os.environ.setdefault('ROS_DOMAIN_ID', str(os.getpid() % 100 + 1))
    ros = TestNode()
    try:
        alone = measure(ros, 0)
        runs = [('numba' if ensemble_numba.available() else 'numba not installed',
                 measure(ros, 10)), ('numpy fallback (DPEND_ROS_NUMBA=0)',
                                     measure(ros, 10, numba=False))]
    finally:
        ros.close()
    print(f'sim CPU at the defaults, {WINDOW:.0f} s each, same run:')
    print('| ghosts | stepped by | CPU of the sim | ratio |')
    print('|---:|---|---:|---:|')
    print(f'| 0 | | {alone:.1%} of a core | 1.00 |')
    for how, cpu in runs:
        print(f'| 10 | {how} | {cpu:.1%} of a core | {cpu / alone:.2f} |')


if __name__ == '__main__':
    with benchlib.report('ghosts'):
        main()
