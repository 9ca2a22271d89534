"""
Wake-up jitter of the sim's stepping thread, from its own /diagnostics, idle and loaded.

The sim reports each second how late its thread woke against the deadline of each
sample (mean, p50, p99 and max, in microseconds). This runs the sim at 100 Hz and at
1 kHz, on an idle machine and with a CPU hog on every core (busy Python loops), for
SECONDS each, and summarises the seconds: the median of the means and of the p50s, the
largest p99 and the largest max.

Beside it, the ROS 2 pendulum demo's figures on a stock kernel at 1 kHz (mean 70.7 us,
max 243 us; ros2/demos pendulum_control, "Real-time programming in ROS 2", measured by
that demo's authors on their machine with its own real-time setup, not here).

Run with `make bench`, or in the built environment `python bench/bench_jitter.py`.
"""

import os
import statistics
import subprocess
import sys
import time

import benchlib  # noqa: I100  (first: it puts the test helpers on sys.path)
from dds import TestNode
from diagnostic_msgs.msg import DiagnosticArray
from processes import RosProcess

SECONDS = 20.0
HOG = 'while True: pass'
#: The ROS 2 pendulum demo on a stock kernel at 1 kHz (us), as its authors report it.
DEMO = {'mean': 70.7, 'max': 243.0}


def run(ros, rate, hogs):
    namespace = f'/bench_jitter_{int(rate)}_{hogs}'
    health = ros.subscribe(DiagnosticArray, '/diagnostics')
    name = f'{namespace}/dpend_sim: simulation'
    burners = [subprocess.Popen([sys.executable, '-c', HOG]) for _ in range(hogs)]
    sim = RosProcess('sim', '--ros-args', '-r', f'__ns:={namespace}', '-p',
                     f'publish_rate:={rate}', '-p', 'publish_clock:=false')
    try:
        deadline = time.monotonic() + SECONDS + 30.0
        seconds = []
        while len(seconds) < SECONDS + 2 and time.monotonic() < deadline:
            time.sleep(0.5)
            seconds = [s for m in health.snapshot() for s in m.status if s.name == name]
    finally:
        sim.stop()
        for burner in burners:
            burner.kill()
            burner.wait()
        ros.unsubscribe(health)
    figures = []
    for status in seconds[2:]:  # the first seconds hold the start-up
        values = {kv.key: kv.value for kv in status.values}
        figures.append([float(values[f'wake-up jitter {k} (us)'])
                        for k in ('mean', 'p50', 'p99', 'max')])
    means, p50s, p99s, maxes = zip(*figures)
    return (statistics.median(means), statistics.median(p50s), max(p99s), max(maxes),
            len(figures))


def main():
    ros = TestNode()
    cores = os.cpu_count()
    print(f'## Wake-up jitter of the stepping thread, {SECONDS:g} s each (us)')
    print()
    print('| rate | load | mean | p50 | p99 (largest second) | max | seconds |')
    print('|---|---|---:|---:|---:|---:|---:|')
    for rate in (100.0, 1000.0):
        for hogs in (0, cores):
            mean, p50, p99, most, count = run(ros, rate, hogs)
            load = 'idle' if not hogs else f'{hogs} CPU hogs'
            print(f'| {rate:g} Hz | {load} | {mean:.1f} | {p50:.1f} | {p99:.1f} | '
                  f'{most:.1f} | {count} |')
    print(f"| 1000 Hz | ROS 2 pendulum demo, stock kernel (its authors' figures) | "
          f"{DEMO['mean']} | | | {DEMO['max']} | |")
    print()
    print('The sim runs on a stock kernel as an ordinary process (no real-time priority, '
          'no memory locking), in CPython; the demo is C++ with its own real-time setup.')
    ros.close()


if __name__ == '__main__':
    with benchlib.report('jitter'):
        main()
