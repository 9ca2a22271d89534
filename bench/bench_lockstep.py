"""
Benchmark of the closed loop: lockstep periods per second with `swingup`, and CPU.

Run with `make bench`, or in the built environment `python bench/bench_lockstep.py`.
The floor is a bare rclpy ping-pong between two processes (publish, receive, reply),
measured in the same run: a lockstep period is one such exchange plus the stepping.

The loop's rate is timed over the same window of :data:`SECONDS` that the table
reports: the sim's simulated time, read from its 1 Hz /diagnostics at the window's two
ends, divided by the control period and by the wall time between the two messages. The
floor and the loop are measured in turn, :data:`ROUNDS` times, and the median share is
the figure.

``--before REV`` builds the tree of commit REV (git archive, colcon build) and measures
its loop in the same rounds, so that a change is judged against the commit before it in
one run.
"""

import argparse
import os
import subprocess
import sys
import tempfile
import time

import benchlib  # noqa: E402, I100  (first: it puts the test helpers on sys.path)
from bench_sim import cpu_seconds  # noqa: E402, I100
from processes import RosProcess  # noqa: E402
import yaml  # noqa: E402

#: The measurement window (wall s), the same for the floor and the loop.
SECONDS = 20.0
#: Rounds of the floor and the loop(s), measured in turn: the floor moves by a third
#: from one measurement to the next on this machine.
ROUNDS = 7
CONFIG = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', 'config',
                      'swingup_pendubot.yaml')
NAMESPACE = '/bench_lockstep'

PING_PONG = """
import sys, time
import rclpy
from std_msgs.msg import Float64MultiArray
role, seconds = sys.argv[1], float(sys.argv[2])
rclpy.init()
node = rclpy.create_node('bench_' + role)
out = node.create_publisher(Float64MultiArray, '/bench_pp/' + role, 10)
other = 'pong' if role == 'ping' else 'ping'
count = [0]
def reply(msg):
    count[0] += 1
    out.publish(msg)
node.create_subscription(Float64MultiArray, '/bench_pp/' + other, reply, 10)
if role == 'ping':
    while out.get_subscription_count() == 0:
        rclpy.spin_once(node, timeout_sec=0.05)
    time.sleep(1.0)
    began = time.monotonic()
    out.publish(Float64MultiArray(data=[0.0] * 2))
    while time.monotonic() - began < seconds:
        rclpy.spin_once(node, timeout_sec=0.1)
    print(count[0] / (time.monotonic() - began))
else:
    end = time.monotonic() + seconds + 30
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.1)
"""


def ping_pong():
    """Return round trips per second between two rclpy processes, over SECONDS."""
    pong = subprocess.Popen([sys.executable, '-c', PING_PONG, 'pong', str(SECONDS)])
    try:
        out = subprocess.run([sys.executable, '-c', PING_PONG, 'ping', str(SECONDS)],
                             capture_output=True, text=True, check=True, timeout=120)
    finally:
        pong.kill()
        pong.wait()
    return float(out.stdout.strip().splitlines()[-1])


def control_period():
    """Return the control period (s) of the pendubot config: 1 / its publish_rate."""
    with open(CONFIG) as f:
        config = yaml.safe_load(f)
    return 1.0 / config['/**/dpend_sim']['ros__parameters']['publish_rate']


class SimClock:
    """The sim's simulated time as its /diagnostics tell it, with the wall time heard."""

    def __init__(self):
        import rclpy
        from dpend_ros.ros.topics import diagnostics
        self._rclpy = rclpy
        self._context = rclpy.Context()
        rclpy.init(context=self._context, args=[])
        self._node = rclpy.create_node('bench_lockstep_clock', context=self._context)
        self._heard = []
        self._node.create_subscription(diagnostics.TYPE, diagnostics.TOPIC, self._on_status,
                                       diagnostics.qos())
        self._executor = rclpy.executors.SingleThreadedExecutor(context=self._context)
        self._executor.add_node(self._node)

    def _on_status(self, msg):
        for status in msg.status:
            if status.name.startswith(f'{NAMESPACE}/dpend_sim'):
                values = {v.key: v.value for v in status.values}
                self._heard.append((time.monotonic(), float(values['simulated time (s)'])))

    def next_after(self, wall, timeout=10.0):
        """Return the first (wall s, sim s) heard after monotonic time ``wall``."""
        deadline = max(time.monotonic(), wall) + timeout
        while time.monotonic() < deadline:
            for heard in self._heard:
                if heard[0] > wall:
                    return heard
            self._executor.spin_once(timeout_sec=0.1)
        raise RuntimeError('the sim published no /diagnostics')

    def close(self):
        self._executor.shutdown()
        self._node.destroy_node()
        self._rclpy.try_shutdown(context=self._context)


def closed_loop(*sim_args, install=None):
    """
    Run sim + swingup from the pendubot config over one window of SECONDS.

    Return the lockstep periods per wall second in the window, the wall s it lasted, and
    the CPU shares of the sim and of the controller over it.

    :param install: another build of the package to run (its install prefix)
    """
    args = ['--ros-args', '-r', f'__ns:={NAMESPACE}', '--params-file', CONFIG]
    clock = SimClock()
    sim = RosProcess('sim', *args, *sim_args, install=install)
    controller = RosProcess('swingup', *args, install=install)
    try:
        controller.wait_for_output('LQR designed', timeout=30)
        time.sleep(2.0)  # past start-up, before the window's first status
        first = clock.next_after(time.monotonic())
        cpu = cpu_seconds(sim.popen.pid), cpu_seconds(controller.popen.pid)
        last = clock.next_after(first[0] + SECONDS - 0.5)
        wall = last[0] - first[0]
        shares = ((cpu_seconds(sim.popen.pid) - cpu[0]) / wall,
                  (cpu_seconds(controller.popen.pid) - cpu[1]) / wall)
    finally:
        controller.stop()
        sim.stop()
        clock.close()
    return (last[1] - first[1]) / control_period() / wall, wall, shares


def median(values):
    """Return the median of ``values`` (the middle one, or the mean of the middle two)."""
    ordered = sorted(values)
    middle = len(ordered) // 2
    return ordered[middle] if len(ordered) % 2 else (ordered[middle - 1] + ordered[middle]) / 2


def rounds_of_floor(measures, rounds=ROUNDS):
    """
    Measure the floor and each of ``measures`` in turn, ``rounds`` times; print a row each.

    The measures take turns in alternating order (A B, then B A), so that neither always
    runs right after the floor.

    :param measures: ``{label: measure}``, each ``measure()`` returning its rate (per s)
        and the text of its table cell
    :returns: ``{label: [share of the floor, ...]}``
    """
    labels = list(measures)
    print('| round | bare rclpy ping-pong between two processes (floor), round trips/s | '
          + ' | '.join(f'{label} | share of the floor' for label in labels) + ' |')
    print('|---|---|' + '---|---|' * len(labels))
    shares = {label: [] for label in labels}
    for round_ in range(1, rounds + 1):
        floor = ping_pong()
        cells = {}
        for label in labels if round_ % 2 else labels[::-1]:
            rate, text = measures[label]()
            shares[label].append(rate / floor)
            cells[label] = f'{text} | {rate / floor:.0%}'
        print(f'| {round_} | {floor:,.0f} | ' + ' | '.join(cells[k] for k in labels) + ' |')
    return shares


def share_of_floor(label, measure, rounds=ROUNDS):
    """Measure ``measure()`` (per s) against the floor in ``rounds``; return the median share."""
    def cell():
        value = measure()
        return value, f'{value:,.0f}'
    return median(rounds_of_floor({label: cell}, rounds)[label])


def lockstep(install=None):
    """Return a measure of the lockstep loop (of the build at ``install``, else this one)."""
    def measure():
        rate, wall, _cpu = closed_loop('-p', 'real_time_factor:=0.0', install=install)
        return rate, f'{rate:,.0f} ({wall:.1f} s)'
    return measure


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--before', metavar='REV',
                        help='a commit whose tree is built and measured in the same rounds, '
                             'as the anchor of this one')
    parser.add_argument('--rounds', type=int, default=ROUNDS)
    options = parser.parse_args()
    print('## Lockstep closed loop (pendubot swing-up and balance, 100 Hz control)')
    print()
    print(f'Each loop is timed over a window of {SECONDS:g} s between two of the sim '
          'status messages on /diagnostics (its simulated time over the control period, '
          'per wall second), beside the floor over the same length; '
          f'{options.rounds} rounds in turn.')
    print()
    label = 'lockstep periods/s with swingup, real_time_factor 0 (window)'
    with tempfile.TemporaryDirectory() as work:
        measures = {label: lockstep()}
        if options.before:
            # A commit, not a name that moves (HEAD): the table stays true after it.
            options.before = subprocess.run(
                ['git', 'rev-parse', '--short', options.before], capture_output=True,
                text=True, check=True, cwd=benchlib.SOURCE).stdout.strip()
            root = benchlib.build(options.before, work)
            before = f'the same, the tree of {options.before}'
            measures[before] = lockstep(os.path.join(root, 'install', 'dpend_ros'))
        shares = rounds_of_floor(measures, options.rounds)
    share = median(shares[label])
    benchlib.figure('share', f'{share:.0%}')
    print()
    print(f'Median share of the floor: {share:.0%} (rounds from {min(shares[label]):.0%} '
          f'to {max(shares[label]):.0%}).')
    if options.before:
        anchor = median(shares[before])
        print(f'The tree of {options.before}, in the same rounds: {anchor:.0%}; this tree '
              f'is {share / anchor:.2f} times it.')
    _, _, (sim_cpu, controller_cpu) = closed_loop('-p', 'real_time_factor:=1.0')
    print()
    print('| measurement | value |')
    print('|---|---|')
    print(f'| CPU of the sim at real time, lockstep, 100 Hz | {sim_cpu:.1%} of a core |')
    print(f'| CPU of the controller at real time, 100 Hz | {controller_cpu:.1%} of a core |')


if __name__ == '__main__':
    with benchlib.report('lockstep'):
        main()
