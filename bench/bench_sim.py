"""
Benchmark of the dpend_sim node: real-time factor, publish jitter, CPU share, speed-up.

Run with `make bench`, or in the built environment `python bench/bench_sim.py`. It starts
the installed `sim` executable and measures it over DDS on loopback, in a domain of its
own (the test suite's fixtures lock one).
"""

import os
import time

import numpy as np

import benchlib  # noqa: E402, I100  (first: it puts the test helpers on sys.path)
from dds import TestNode  # noqa: E402
from dpend_ros.core.model import physics  # noqa: E402
from processes import RosProcess  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

CLOCK_TICKS = os.sysconf('SC_CLK_TCK')


def cpu_seconds(pid):
    """Return the user + system CPU time (s) that process ``pid`` has used."""
    with open(f'/proc/{pid}/stat') as f:
        fields = f.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLOCK_TICKS


def stamp(msg):
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def run(ros, namespace, seconds, **params):
    """Run sim for ``seconds`` after it first publishes; return messages and CPU share."""
    joints = ros.subscribe(JointState, f'{namespace}/joint_states', qos=100000)
    args = ['--ros-args', '-r', f'__ns:={namespace}']
    for name, value in params.items():
        args += ['-p', f'{name}:={value}']
    sim = RosProcess('sim', *args)
    joints.wait_for(10, timeout=30)
    began_cpu, began = cpu_seconds(sim.popen.pid), time.monotonic()
    time.sleep(seconds)
    share = (cpu_seconds(sim.popen.pid) - began_cpu) / (time.monotonic() - began)
    messages, sent = joints.snapshot(), list(joints.sent)
    assert sim.stop() == 0
    return messages, np.array(sent[:len(messages)]), share


def unwatched_speedup():
    """Return the speed-up the sim reports in its own status line, with no subscriber."""
    sim = RosProcess('sim', '--ros-args', '-r', '__ns:=/bench_alone', '-p',
                     'real_time_factor:=0.0')
    # The second status line covers a whole window after start-up.
    deadline = time.monotonic() + 30
    while sim.output().count('real-time factor') < 2:
        assert time.monotonic() < deadline, sim.output()
        time.sleep(0.2)
    assert sim.stop() == 0
    line = [x for x in sim.output().splitlines() if 'real-time factor' in x][1]
    return float(line.split('real-time factor ')[1].split(',')[0])


def baseline_jitter(period, seconds=10.0):
    """Jitter and CPU share of a bare Python loop sleeping to the same deadlines."""
    _due, woke, cpu = benchlib.bare_loop(period, seconds)
    return jitter(np.array(woke), period) + (cpu / seconds,)


def jitter(sent, period):
    deviation = np.abs(np.diff(sent) - period)
    return np.percentile(deviation, 50), np.percentile(deviation, 99)


def main():
    ros = TestNode()
    print('# bench_sim (dpend_sim over DDS on loopback)')
    print()

    messages, sent, share = run(ros, '/bench_rt', 60.0)
    stamps = np.array([stamp(m) for m in messages])
    factor = (stamps[-1] - stamps[10]) / (sent[-1] - sent[10])
    p50, p99 = jitter(sent[10:], 0.01)
    print('| measurement | value | target |')
    print('|---|---|---|')
    print(f'| real-time factor error over {sent[-1] - sent[10]:.0f} s (defaults, dt 1 ms) | '
          f'{abs(factor - 1.0) * 100:.3f} % | < 0.5 % |')
    print(f'| CPU share of one core at the defaults (100 Hz) | {share * 100:.1f} % | < 5 % |')
    benchlib.figure('cpu_100hz', f'{share * 100:.1f} %')
    print(f'| publish-period jitter at 100 Hz, p50 / p99 | {p50 * 1e3:.3f} / {p99 * 1e3:.3f} ms '
          '| |')

    p50, p99, bare_share = baseline_jitter(0.01)
    print(f'| the same for a bare Python loop sleeping to 100 Hz deadlines | {p50 * 1e3:.3f} / '
          f'{p99 * 1e3:.3f} ms | |')
    print(f'| CPU share of that bare loop, which only sleeps and wakes | '
          f'{bare_share * 100:.1f} % | |')

    messages, sent, _ = run(ros, '/bench_khz', 15.0, publish_rate=1000.0)
    p50, p99 = jitter(sent[10:], 0.001)
    print(f'| publish-period jitter at 1 kHz, p50 / p99 | {p50 * 1e3:.3f} / {p99 * 1e3:.3f} ms '
          '| |')
    p50, p99, _ = baseline_jitter(0.001)
    print(f'| the same for a bare Python loop sleeping to 1 kHz deadlines | {p50 * 1e3:.3f} / '
          f'{p99 * 1e3:.3f} ms | |')

    messages, sent, _ = run(ros, '/bench_fast', 10.0, real_time_factor=0.0)
    stamps = np.array([stamp(m) for m in messages])
    speedup_watched = (stamps[-1] - stamps[10]) / (sent[-1] - sent[10])
    speedup = unwatched_speedup()
    state = physics.state_from_omega(2.0, 2.5, 0.0, 0.0, physics.Params())
    step = physics.make_rk4_step(physics.Params(), 1e-3)
    began = time.perf_counter()
    for _ in range(200000):
        state = step(state)
    integrator_only = 200000 * 1e-3 / (time.perf_counter() - began)
    print('| simulated-time speed-up at real_time_factor 0, publishing every 10 steps, '
          f'no subscriber | {speedup:.1f}x | |')
    print('| the same, with a joint_states subscriber in another process | '
          f'{speedup_watched:.1f}x | |')
    print(f'| integrator-only speed-up, same run | {integrator_only:.1f}x | |')
    print(f'| node / integrator-only, no subscriber | {speedup / integrator_only * 100:.0f} % '
          '| >= 65 % |')
    benchlib.figure('rtf0_share', f'{speedup / integrator_only * 100:.0f} %')
    print(f'| node / integrator-only, one subscriber | '
          f'{speedup_watched / integrator_only * 100:.0f} % | |')
    ros.close()


if __name__ == '__main__':
    with benchlib.report('sim'):
        main()
