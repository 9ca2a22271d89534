"""
Benchmark of the closed loop: lockstep periods per second with `swingup`, and CPU.

Run with `make bench`, or in the built environment `python bench/bench_lockstep.py`.
The floor is a bare rclpy ping-pong between two processes (publish, receive, reply),
measured in the same run: a lockstep period is one such exchange plus the stepping.
"""

import os
import re
import subprocess
import sys
import time

import benchlib  # noqa: E402, I100  (first: it puts the test helpers on sys.path)
from bench_sim import cpu_seconds  # noqa: E402, I100
from dpend_ros.core import physics  # noqa: E402, F401
from processes import RosProcess  # noqa: E402

SECONDS = 20.0
CONFIG = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', 'config',
                      'swingup_pendubot.yaml')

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
    """Return round trips per second between two rclpy processes."""
    pong = subprocess.Popen([sys.executable, '-c', PING_PONG, 'pong', str(SECONDS)])
    try:
        out = subprocess.run([sys.executable, '-c', PING_PONG, 'ping', str(SECONDS)],
                             capture_output=True, text=True, check=True, timeout=120)
    finally:
        pong.kill()
        pong.wait()
    return float(out.stdout.strip().splitlines()[-1])


def closed_loop(*sim_args):
    """Run sim + swingup from the pendubot config; return factor, sim CPU, controller CPU."""
    args = ['--ros-args', '-r', '__ns:=/bench_lockstep', '--params-file', CONFIG]
    sim = RosProcess('sim', *args, *sim_args)
    controller = RosProcess('swingup', *args)
    try:
        controller.wait_for_output('LQR designed', timeout=30)
        time.sleep(2.0)  # past start-up
        cpu = cpu_seconds(sim.popen.pid), cpu_seconds(controller.popen.pid)
        began = time.monotonic()
        time.sleep(SECONDS)  # the measurement window
        wall = time.monotonic() - began
        shares = ((cpu_seconds(sim.popen.pid) - cpu[0]) / wall,
                  (cpu_seconds(controller.popen.pid) - cpu[1]) / wall)
    finally:
        controller.stop()
        sim.stop()
    factors = [float(f) for f in re.findall(r'real-time factor ([0-9.]+)', sim.output())]
    return factors[-1], shares


#: Rounds of the floor and a loop, measured in turn: the floor moves by a third from one
#: measurement to the next on this machine.
ROUNDS = 3


def share_of_floor(label, measure, rounds=ROUNDS):
    """
    Print ``rounds`` rows of the floor and then ``measure()`` (per s); return the median share.

    :param label: the column heading of what ``measure`` counts
    """
    print(f'| round | bare rclpy ping-pong between two processes (floor), round trips/s | '
          f'{label} | share of the floor |')
    print('|---|---|---|---|')
    shares = []
    for round_ in range(1, rounds + 1):
        floor = ping_pong()
        value = measure()
        shares.append(value / floor)
        print(f'| {round_} | {floor:,.0f} | {value:,.0f} | {value / floor:.0%} |')
    return sorted(shares)[len(shares) // 2]


def main():
    print('## Lockstep closed loop (pendubot swing-up and balance, 100 Hz control)')
    median = share_of_floor(
        'lockstep periods per wall second with swingup, real_time_factor 0',
        lambda: closed_loop('-p', 'real_time_factor:=0.0')[0] * 100.0)
    benchlib.figure('share', f'{median:.0%}')
    _, (sim_cpu, controller_cpu) = closed_loop('-p', 'real_time_factor:=1.0')
    print()
    print(f'Median share of the floor: {median:.0%}.')
    print()
    print('| measurement | value |')
    print('|---|---|')
    print(f'| CPU of the sim at real time, lockstep, 100 Hz | {sim_cpu:.1%} of a core |')
    print(f'| CPU of the controller at real time, 100 Hz | {controller_cpu:.1%} of a core |')


if __name__ == '__main__':
    with benchlib.report('lockstep'):
        main()
