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


def bare_loop(rate, seconds=SECONDS):
    """Return the bare loop's lateness (us): the median mean and p50, largest p99, max."""
    import numpy as np
    due, woke, _cpu = benchlib.bare_loop(1.0 / rate, seconds)
    late = np.maximum(0.0, np.array(woke) - np.array(due)) * 1e6
    per_second = np.array_split(late, int(seconds))
    return (statistics.median(float(np.mean(x)) for x in per_second),
            statistics.median(float(np.percentile(x, 50)) for x in per_second),
            max(float(np.percentile(x, 99)) for x in per_second),
            max(float(np.max(x)) for x in per_second), len(per_second))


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
            if rate == 1000.0 and not hogs:
                sim_p99, sim_max = p99, most
        if rate == 1000.0:
            # The floor: a bare Python loop sleeping to the same deadlines, idle, same run.
            mean, p50, p99, most, count = bare_loop(rate)
            print(f'| {rate:g} Hz | idle: a bare Python loop sleeping to the same deadlines '
                  f'(the floor) | {mean:.1f} | {p50:.1f} | {p99:.1f} | {most:.1f} | {count} |')
            bare_p99 = p99
    print(f"| 1000 Hz | ROS 2 pendulum demo, stock kernel (its authors' figures) | "
          f"{DEMO['mean']} | | | {DEMO['max']} | |")
    print()
    print('The sim runs on a stock kernel as an ordinary process (no real-time priority, '
          'no memory locking), in CPython; the demo is C++ with its own real-time setup.')
    print()
    print(f'At 1 kHz, idle: the p99 is {sim_p99 / bare_p99:.2f} times the bare loop in the '
          f'same run (goal: within 1.5), and the max {sim_max / 1e3:.2f} ms (goal: under '
          '2 ms).')
    benchlib.figure('p99_ratio', f'{sim_p99 / bare_p99:.2f}')
    benchlib.figure('max_ms', f'{sim_max / 1e3:.2f}')
    ros.close()


if __name__ == '__main__':
    with benchlib.report('jitter'):
        main()
