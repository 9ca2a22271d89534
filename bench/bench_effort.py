"""
Benchmark of the control path: a command's publish to the first joint_states carrying it.

Run with `make bench`, or in the built environment `python bench/bench_effort.py`. The
sim runs at publish_rate 1000. The floor is rclpy's own round trip between two processes
(publish, echo, receive), measured in the same run, since a command's latency can be no
less than one hop out and one hop back. A second floor answers on a 1 kHz grid, as the
sim's samples go out: a command waits for the next sample, half a period on average.
"""

import subprocess
import sys
import threading
import time

import numpy as np

import benchlib  # noqa: E402, I100  (first: it puts the test helpers on sys.path)
from dds import TestNode  # noqa: E402
from dpend_ros.ros.topics.effort import make_command  # noqa: E402
from processes import RosProcess  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

COMMANDS = 400
SPACING = 0.02

ECHO = """
import rclpy
from rclpy.executors import ExternalShutdownException
from std_msgs.msg import Float64MultiArray
rclpy.init()
node = rclpy.create_node('dpend_bench_echo')
pub = node.create_publisher(Float64MultiArray, '/bench_effort/pong', 10)
node.create_subscription(Float64MultiArray, '/bench_effort/ping', pub.publish, 10)
try:
    rclpy.spin(node)
except (KeyboardInterrupt, ExternalShutdownException):
    pass
"""

#: The floor of any sim that publishes on a 1 kHz grid: the same echo, but its answer
#: goes out on the grid. A bare rclpy node keeps the last value it heard, and a thread
#: sleeping to deadlines 1 ms apart (as the sim's stepping thread) publishes it at each
#: one; so a value waits for the next deadline after it came, as a command waits for the
#: sim's next sample.
GRID_ECHO = """
import threading, time
import rclpy
from rclpy.executors import ExternalShutdownException
from std_msgs.msg import Float64MultiArray
rclpy.init()
node = rclpy.create_node('dpend_bench_grid_echo')
pub = node.create_publisher(Float64MultiArray, '/bench_effort/grid_pong', 10)
last = [Float64MultiArray(data=[0.0])]
node.create_subscription(Float64MultiArray, '/bench_effort/grid_ping',
                         lambda msg: last.__setitem__(0, msg), 10)


def grid():
    deadline = time.monotonic()
    while rclpy.ok():
        deadline += 1e-3
        delay = deadline - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        pub.publish(last[0])


threading.Thread(target=grid, daemon=True).start()
try:
    rclpy.spin(node)
except (KeyboardInterrupt, ExternalShutdownException):
    pass
"""


class Stopwatch:
    """Times from a publish to the first message that carries its value."""

    def __init__(self):
        self.sent = {}
        self.delays = {}
        self.lock = threading.Lock()

    def start(self, key):
        with self.lock:
            self.sent[key] = time.perf_counter()

    def seen(self, key):
        now = time.perf_counter()
        with self.lock:
            if key in self.sent and key not in self.delays:
                self.delays[key] = now - self.sent[key]

    def wait(self, key, timeout=2.0):
        deadline = time.monotonic() + timeout
        while key not in self.delays and time.monotonic() < deadline:
            time.sleep(0.0005)


def measure(ros, publisher, watch, make):
    for i in range(1, COMMANDS + 1):
        key = i * 1e-3
        watch.start(key)
        publisher.publish(make(key))
        watch.wait(key)
        time.sleep(SPACING)
    return np.array(sorted(watch.delays.values())) * 1e3


def summary(name, delays):
    p50, p99 = np.percentile(delays, [50, 99])
    print(f'| {name} | {len(delays)} | {p50:.2f} | {p99:.2f} |')
    return p50, p99


def main():
    ros = TestNode()
    echo = subprocess.Popen([sys.executable, '-c', ECHO], stdin=subprocess.DEVNULL)
    grid_echo = subprocess.Popen([sys.executable, '-c', GRID_ECHO], stdin=subprocess.DEVNULL)
    sim = RosProcess('sim', '--ros-args', '-r', '__ns:=/bench_effort', '-p',
                     'publish_rate:=1000.0', '-p', 'command_timeout:=0.0')
    try:
        floor_watch, grid_watch, sim_watch = Stopwatch(), Stopwatch(), Stopwatch()
        ros.node.create_subscription(Float64MultiArray, '/bench_effort/pong',
                                     lambda m: floor_watch.seen(m.data[0]), 10)
        ros.node.create_subscription(Float64MultiArray, '/bench_effort/grid_pong',
                                     lambda m: grid_watch.seen(m.data[0]), 100)
        ros.node.create_subscription(JointState, '/bench_effort/joint_states',
                                     lambda m: sim_watch.seen(m.effort[0]), 100)
        ping = ros.node.create_publisher(Float64MultiArray, '/bench_effort/ping', 10)
        grid_ping = ros.node.create_publisher(Float64MultiArray, '/bench_effort/grid_ping', 10)
        command = ros.node.create_publisher(Float64MultiArray, '/bench_effort/effort_commands',
                                            10)
        deadline = time.monotonic() + 30
        while min(p.get_subscription_count() for p in (ping, grid_ping, command)) == 0:
            assert time.monotonic() < deadline, 'an echo or the sim did not match'
            time.sleep(0.05)
        time.sleep(1.0)  # let both directions of discovery settle
        floor = measure(ros, ping, floor_watch, lambda v: Float64MultiArray(data=[v]))
        grid = measure(ros, grid_ping, grid_watch, lambda v: Float64MultiArray(data=[v]))
        delays = measure(ros, command, sim_watch, lambda v: make_command(v, 0.0))
        print('## Effort command latency (publish_rate 1000, one core, loopback)')
        print('| path | commands | p50 (ms) | p99 (ms) |')
        print('|---|---|---|---|')
        f50, f99 = summary('rclpy round trip between two processes (floor)', floor)
        g50, g99 = summary('the same round trip, answered on a 1 kHz grid (the grid floor)',
                           grid)
        s50, s99 = summary('effort_commands publish to first joint_states with it', delays)
        print(f'\nratio to the floor: p50 {s50 / f50:.2f}, p99 {s99 / f99:.2f}')
        print(f'ratio to the grid floor: p50 {s50 / g50:.2f}, p99 {s99 / g99:.2f}; the grid '
              f'floor to the floor: p50 {g50 / f50:.2f}')
        benchlib.figure('p50_ratio', f'{s50 / f50:.2f}')
        benchlib.figure('p50_grid_ratio', f'{s50 / g50:.2f}')
        benchlib.figure('grid_floor_ratio', f'{g50 / f50:.2f}')
    finally:
        sim.stop()
        for process in (echo, grid_echo):
            process.terminate()
            process.wait(10)
        ros.close()


if __name__ == '__main__':
    with benchlib.report('effort'):
        main()
