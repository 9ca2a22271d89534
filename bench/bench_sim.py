"""
Benchmark of the dpend_sim node: real-time factor, publish jitter, CPU share, speed-up.

Run with `make bench`, or in the built environment `python bench/bench_sim.py`. It starts
the installed `sim` executable and measures it over DDS on loopback, in a domain of its
own (the test suite's fixtures lock one).
"""

import contextlib
import os
import subprocess
import sys
import time

import numpy as np

import benchlib  # noqa: E402, I100  (first: it puts the test helpers on sys.path)
from dds import TestNode  # noqa: E402
from dpend_ros.core.model import physics  # noqa: E402
from processes import RosProcess  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

CLOCK_TICKS = os.sysconf('SC_CLK_TCK')


def _cpu_of(stat):
    """Return the user + system CPU time (s) in a /proc stat file."""
    with open(stat) as f:
        fields = f.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLOCK_TICKS


def cpu_seconds(pid):
    """Return the user + system CPU time (s) that process ``pid`` has used."""
    return _cpu_of(f'/proc/{pid}/stat')


def dds_cpu_seconds(pid):
    """Return the CPU time (s) of process ``pid``'s Fast DDS threads (named dds.*)."""
    total = 0.0
    for task in os.listdir(f'/proc/{pid}/task'):
        try:
            with open(f'/proc/{pid}/task/{task}/comm') as f:
                if f.read().startswith('dds.'):
                    total += _cpu_of(f'/proc/{pid}/task/{task}/stat')
        except OSError:
            continue  # a thread that ended
    return total


def stamp(msg):
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def run(ros, namespace, seconds, beside=(), **params):
    """
    Run sim for ``seconds`` after it first publishes.

    Returns its messages, when each was sent, its CPU share of a core, the part of that
    CPU which Fast DDS's own threads used, and the CPU shares over the same time of the
    processes ``beside`` (pids), in their order.
    """
    joints = ros.subscribe(JointState, f'{namespace}/joint_states', qos=100000)
    args = ['--ros-args', '-r', f'__ns:={namespace}']
    for name, value in params.items():
        args += ['-p', f'{name}:={value}']
    sim = RosProcess('sim', *args)
    joints.wait_for(10, timeout=30)
    pid = sim.popen.pid
    began_beside = [cpu_seconds(other) for other in beside]
    began_cpu, began_dds, began = cpu_seconds(pid), dds_cpu_seconds(pid), time.monotonic()
    time.sleep(seconds)
    used = cpu_seconds(pid) - began_cpu
    beside_used = [cpu_seconds(other) - b for other, b in zip(beside, began_beside)]
    wall = time.monotonic() - began
    dds_part = (dds_cpu_seconds(pid) - began_dds) / used if used else 0.0
    messages, sent = joints.snapshot(), list(joints.sent)
    assert sim.stop() == 0
    return (messages, np.array(sent[:len(messages)]), used / wall, dds_part,
            [b / wall for b in beside_used])


def unwatched_speedup(windows=2):
    """
    Return the speed-up the sim reports in its own status lines, with no subscriber.

    The mean of ``windows`` whole status windows (5 s each) after the first, which covers
    start-up.
    """
    sim = RosProcess('sim', '--ros-args', '-r', '__ns:=/bench_alone', '-p',
                     'real_time_factor:=0.0')
    deadline = time.monotonic() + 30 + 6 * windows
    while sim.output().count('real-time factor') < windows + 1:
        assert time.monotonic() < deadline, sim.output()
        time.sleep(0.2)
    assert sim.stop() == 0
    lines = [x for x in sim.output().splitlines() if 'real-time factor' in x][1:windows + 1]
    return float(np.mean([float(x.split('real-time factor ')[1].split(',')[0])
                          for x in lines]))


def integrator_speedup(steps=300000):
    """Return the speed-up of physics' RK4 step alone, dt 1 ms, in this process."""
    params = physics.Params()
    step = physics.make_rk4_step(params, 1e-3)
    state = physics.state_from_omega(2.0, 2.5, 0.0, 0.0, params)
    began = time.perf_counter()
    for _ in range(steps):
        state = step(state)
    return steps * 1e-3 / (time.perf_counter() - began)


#: Rounds of the sim at real_time_factor 0 against its integrator: with five, one run's
#: rounds spanned 53 to 95 % in two groups, and the median moved from run to run.
RTF0_ROUNDS = 9


def rtf0_rounds(rounds=RTF0_ROUNDS):
    """
    Return the sim's speed-ups at real_time_factor 0 and the integrator's, round by round.

    Each round times the integrator, a sim of its own, and the integrator again, and
    takes the integrator's mean: the VM's speed drifts over minutes, so each ratio is of
    figures taken within seconds of each other.
    """
    sims, alone = [], []
    before = integrator_speedup()
    for _ in range(rounds):
        sims.append(unwatched_speedup())
        after = integrator_speedup()
        alone.append((before + after) / 2)
        before = after
    return np.array(sims), np.array(alone)


#: The start of the floors below: a bare rclpy node (in the namespace argv[1]) with the
#: sim's two publishers, with their QoS, and the bytes of one message of each.
PUBLISHER = r"""
import sys, threading, time
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.serialization import serialize_message
from dpend_ros.core.model import physics
from dpend_ros.core.simulation.fields import PHASE_FIELDS
from dpend_ros.ros.nodes.sim_node import JOINT_STATES_QOS
from dpend_ros.ros.topics import phase_state
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
rclpy.init()
node = rclpy.create_node('dpend_floor', namespace=sys.argv[1])
joints = node.create_publisher(JointState, 'joint_states', JOINT_STATES_QOS)
phases = node.create_publisher(Float64MultiArray, phase_state.TOPIC, phase_state.qos())
joint = JointState(name=['joint1', 'joint2'], position=[0.1, 0.2], velocity=[0.3, 0.4],
                   effort=[0.0, 0.0])
joint.header.frame_id = 'world'
phase = phase_state.make_message(phase_state.source_name(node))
phase.data = [0.5] * len(PHASE_FIELDS)
joint_bytes, phase_bytes = serialize_message(joint), serialize_message(phase)
"""

#: The floor of the sim's CPU at 100 Hz: a bare rclpy node whose one thread sleeps to the
#: same deadlines (argv[2] apart) and publishes what the sim publishes there, as the sim
#: does (its messages' bytes, with its QoS), to the same subscriber: no physics, no schedule.
#: With argv[3] > 0 it first takes that many of physics' RK4 steps (dt 1 ms), as the sim
#: takes between two samples at its defaults: the floor with the physics.
FLOOR = PUBLISHER + r"""
period, steps = float(sys.argv[2]), int(sys.argv[3])
params = physics.Params()
step = physics.make_rk4_step(params, 1e-3)
state = physics.state_from_omega(2.0, 2.5, 0.0, 0.0, params)


def loop():
    global state
    deadline = time.monotonic()
    while rclpy.ok():
        deadline += period
        delay = deadline - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        for _ in range(steps):
            state = step(state)
        joints.publish(joint_bytes)
        phases.publish(phase_bytes)


threading.Thread(target=loop, daemon=True).start()
print('publishing', flush=True)
try:
    rclpy.spin(node)
except (KeyboardInterrupt, ExternalShutdownException):
    pass  # the bench's terminate()
"""

#: The floor of the sim at real_time_factor 0: a bare rclpy node that takes the sim's
#: steps (physics' RK4 step, 10 a sample at the defaults) and after each 10 publishes the
#: sim's two messages (their bytes, with their QoS), with no subscriber: no schedule, no
#: sample, no check. For argv[3] rounds of argv[2] s each, it prints the integrator
#: alone's speed-up and then its own.
RTF0_FLOOR = PUBLISHER + r"""
seconds, rounds = float(sys.argv[2]), int(sys.argv[3])
params = physics.Params()
step = physics.make_rk4_step(params, 1e-3)


def run(publish):
    state = physics.state_from_omega(2.0, 2.5, 0.0, 0.0, params)
    steps = 0
    began = time.perf_counter()
    while time.perf_counter() - began < seconds:
        for _ in range(10):
            state = step(state)
        steps += 10
        if publish:
            joints.publish(joint_bytes)
            phases.publish(phase_bytes)
    return steps * 1e-3 / (time.perf_counter() - began)


for _ in range(rounds):
    print(run(False), run(True), flush=True)
node.destroy_node()
rclpy.shutdown()
"""


#: The sim's RealTimeLoop and its ``encode(sample)``, which makes the two messages' bytes
#: at a sample as the sim does: the start of the scripts below.
ENCODE = r"""
import sys, time
from dpend_ros.core.simulation.config import DEFAULT_VALUES, SimConfig
from dpend_ros.core.simulation.realtime import RealTimeLoop
from dpend_ros.ros.nodes.sim_node import joint_states_splice, stamp_parts
from dpend_ros.ros.topics import phase_state
joint = joint_states_splice(['joint1', 'joint2'], '')
phase = phase_state.RawEncoder('/bench/dpend_sim#0')


def encode(sample):
    measured = sample.measured
    joint.encode(stamp_parts(sample.t), measured[:2], measured[2:], sample.tau)
    phase.encode(sample)
"""


#: The sim's stepping thread without ROS: dpend_sim's RealTimeLoop at its defaults (100
#: samples/s, dt 1 ms, real time), whose publish only makes the two messages' bytes as the
#: sim does (argv[1] "encode") or does nothing ("none"). What it costs beside the floor
#: with the physics is the sim's own Python: its schedule, its sample and its checks.
LOOP_ALONE = ENCODE + r"""


publish = encode if sys.argv[1] == 'encode' else (lambda sample: None)
loop = RealTimeLoop.from_config(SimConfig.from_values(dict(DEFAULT_VALUES)), publish,
                                lambda level, text: None)
loop.start(on_crash=lambda error: print(error, flush=True))
print('running', flush=True)
while True:
    time.sleep(1.0)
"""


#: Where the time of a period at 100 Hz goes, in a process of its own, for argv[1] rounds:
#: the sim's period (its RealTimeLoop at the defaults on a clock that steps 10 ms a period,
#: as its thread runs one between two sleeps, making the two messages' bytes as the sim
#: does), and the least period (the same 10 RK4 steps, omega and H, one finiteness check
#: and both messages' bytes, in one function). Each is timed just after a 10 ms sleep, as
#: the sim's thread wakes, and back to back. Prints per round the medians (us) of: the
#: sim's after a sleep, back to back, after a 1 ms sleep, after a sleep and 100 us of
#: spinning; the least one's after a sleep, back to back.
COLD_PERIODS = ENCODE + r"""
import math, statistics
from dpend_ros.core.model import physics
from dpend_ros.core.simulation.fields import PHASE_FIELDS
from dpend_ros.ros import cdr


now = [0.0]
loop = RealTimeLoop.from_config(SimConfig.from_values(dict(DEFAULT_VALUES)), encode,
                                lambda level, text: None, clock=lambda: now[0])


def sims_period():
    # What the thread runs between two sleeps (RealTimeLoop._run), 10 ms on.
    now[0] += 0.01
    with loop._state_lock:
        loop._advance()
        loop._serve_calls()
        loop._report()
        loop._report_health()
        loop._next_wake()


params = physics.Params()
step = physics.make_rk4_step(params, 1e-3)
k = physics.field_constants(params)
pack = cdr.Splice(phase_state.make_message('/bench/dpend_sim#0'),
                  [(cdr.setter('data'), f'{len(PHASE_FIELDS)}d')]).encode
fixed = (1.0,) * (len(PHASE_FIELDS) - 16)  # the rest of the 36, which the sim holds fixed
least = [physics.state_from_omega(2.0, 2.5, 0.0, 0.0, params), 0.0]


def least_period():
    s, t = least
    for _ in range(10):
        s = step(s)
    t += 0.01
    q1, q2, p1, p2 = s
    c, sn = math.cos(q1 - q2), math.sin(q1 - q2)
    m12 = k.beta * c + k.gamma
    inv = 1.0 / (k.det0 + k.beta2 * sn * sn - k.two_beta_gamma * c)
    w1, w2 = (k.delta * p1 - m12 * p2) * inv, (k.alpha * p2 - m12 * p1) * inv
    h = 0.5 * (p1 * w1 + p2 * w2) + (k.neg_grav1 * math.cos(q1) + k.neg_grav2 * math.cos(q2))
    if not math.isfinite(q1 + q2 + p1 + p2 + h):
        raise ArithmeticError('not finite')
    least[0], least[1] = s, t
    joint.encode(divmod(round(t * 1e9), 1_000_000_000), (q1, q2), (w1, w2), (0.0, 0.0))
    pack((t, q1, q2, w1, w2, p1, p2, h, 0.0, 0.0) + fixed + (q1, q2, w1, w2, 0.0, 0.0))


def timed(period, sleep, spin=0.0, n=100):
    out = []
    for _ in range(n):
        time.sleep(sleep)
        spun = time.perf_counter() + spin
        while time.perf_counter() < spun:
            pass
        began = time.perf_counter_ns()
        period()
        out.append(time.perf_counter_ns() - began)
    return statistics.median(out) / 1000


for _ in range(int(sys.argv[1])):
    print(timed(sims_period, 0.01), timed(sims_period, 0.0), timed(sims_period, 0.001),
          timed(sims_period, 0.01, spin=1e-4), timed(least_period, 0.01),
          timed(least_period, 0.0), flush=True)
"""


def cold_periods(rounds=5):
    """Return COLD_PERIODS' six medians of ``rounds`` rounds (us), in its order."""
    out = subprocess.run([sys.executable, '-c', COLD_PERIODS, str(rounds)],
                         capture_output=True, text=True, check=True,
                         timeout=60 + 10 * rounds).stdout
    return np.median(np.array([[float(v) for v in line.split()]
                               for line in out.splitlines()]), axis=0)


@contextlib.contextmanager
def loop_running(publish):
    """Run LOOP_ALONE with ``publish`` ("encode" or "none"); yield its pid."""
    loop = subprocess.Popen([sys.executable, '-c', LOOP_ALONE, publish],
                            stdout=subprocess.PIPE, text=True)
    try:
        assert loop.stdout.readline() == 'running\n'
        yield loop.pid
    finally:
        loop.kill()
        loop.wait(30)


def rtf0_floor(rounds=5, seconds=2.0):
    """Return the median speed-ups of the integrator alone and of RTF0_FLOOR, in turn."""
    out = subprocess.run([sys.executable, '-c', RTF0_FLOOR, '/bench_rtf0_floor',
                          str(seconds), str(rounds)], capture_output=True, text=True,
                         check=True, timeout=60 + 4 * rounds * seconds).stdout
    pairs = np.array([[float(v) for v in line.split()] for line in out.splitlines()])
    return np.median(pairs[:, 0]), np.median(pairs[:, 1])


@contextlib.contextmanager
def floor_running(ros, namespace, steps=0):
    """
    Run FLOOR at 100 Hz with a joint_states subscriber, as run() the sim; yield its pid.

    :param steps: physics steps a period, as FLOOR's argv[3]
    """
    joints = ros.subscribe(JointState, f'{namespace}/joint_states', qos=100000)
    floor = subprocess.Popen([sys.executable, '-c', FLOOR, namespace, '0.01', str(steps)],
                             stdout=subprocess.PIPE, text=True)
    try:
        assert floor.stdout.readline() == 'publishing\n'
        joints.wait_for(10, timeout=30)
        yield floor.pid
    finally:
        ros.unsubscribe(joints)
        floor.terminate()
        try:
            floor.wait(30)
        except subprocess.TimeoutExpired:  # Fast DDS's teardown has hung here once
            floor.kill()
            floor.wait(30)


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

    # The floor runs beside the sim, over the same 60 s: the VM's speed drifts.
    with floor_running(ros, '/bench_floor') as floor_pid, \
            floor_running(ros, '/bench_floor_steps', steps=10) as stepping_pid, \
            loop_running('none') as alone_pid, loop_running('encode') as encoding_pid:
        messages, sent, share, dds_part, (floor, stepping, alone, encoding) = run(
            ros, '/bench_rt', 60.0, beside=(floor_pid, stepping_pid, alone_pid, encoding_pid))
    stamps = np.array([stamp(m) for m in messages])
    factor = (stamps[-1] - stamps[10]) / (sent[-1] - sent[10])
    p50, p99 = jitter(sent[10:], 0.01)
    print('| measurement | value | target |')
    print('|---|---|---|')
    print(f'| real-time factor error over {sent[-1] - sent[10]:.0f} s (defaults, dt 1 ms) | '
          f'{abs(factor - 1.0) * 100:.3f} % | < 0.5 % |')
    print(f'| CPU share of one core at the defaults (100 Hz) | {share * 100:.1f} % | < 5 % |')
    benchlib.figure('cpu_100hz', f'{share * 100:.1f} %')
    print(f"| of which Fast DDS's own threads (dds.*) | {dds_part:.0%} | |")
    benchlib.figure('cpu_dds_part', f'{dds_part:.0%}')
    print(f'| publish-period jitter at 100 Hz, p50 / p99 | {p50 * 1e3:.3f} / {p99 * 1e3:.3f} ms '
          '| |')

    p50, p99, bare_share = baseline_jitter(0.01)
    print(f'| the same for a bare Python loop sleeping to 100 Hz deadlines | {p50 * 1e3:.3f} / '
          f'{p99 * 1e3:.3f} ms | |')
    print(f'| CPU share of that bare loop, which only sleeps and wakes | '
          f'{bare_share * 100:.1f} % | |')
    print('| CPU share of a bare rclpy node that wakes at 100 Hz and publishes the same two '
          'messages (their bytes, with their QoS) to the same subscriber, beside the sim over '
          'the same 60 s: the floor | '
          f'{floor * 100:.1f} % | |')
    print(f"| the sim's CPU share, over that floor's | {share / floor:.2f}x | |")
    benchlib.figure('cpu_floor', f'{floor * 100:.1f} %')
    benchlib.figure('cpu_over_floor', f'{share / floor:.2f}')
    print("| the same bare node taking the sim's 10 RK4 steps (dt 1 ms) before each publish, "
          f'beside them over the same 60 s: the floor with the physics | {stepping * 100:.1f} % '
          '| |')
    print(f"| the sim's CPU share, over that floor's | {share / stepping:.2f}x | |")
    benchlib.figure('cpu_floor_steps', f'{stepping * 100:.1f} %')
    print("| the sim's stepping loop (RealTimeLoop) alone at the defaults, no ROS, publishing "
          f'nothing, beside them over the same 60 s | {alone * 100:.1f} % | |')
    print("| the same, making the two messages' bytes at each sample as the sim does | "
          f'{encoding * 100:.1f} % | |')
    benchlib.figure('cpu_loop_alone', f'{alone * 100:.1f} %')
    benchlib.figure('cpu_loop_encoding', f'{encoding * 100:.1f} %')
    sim_cold, sim_warm, sim_1ms, sim_spun, least_cold, least_warm = cold_periods()
    print("| a period of the sim's stepping loop at the defaults (10 RK4 steps, the sample and "
          "its checks, both messages' bytes, the schedule), timed just after a 10 ms sleep, "
          'as its thread wakes / back to back, in a process of its own (the median of 5 '
          f'rounds of 100) | {sim_cold:.0f} / {sim_warm:.0f} us | |')
    print('| the least such period: the same steps, omega and H, one finiteness check and '
          "both messages' bytes, in one function, after a 10 ms sleep / back to back | "
          f'{least_cold:.0f} / {least_warm:.0f} us | |')
    print("| the sim's period after a sleep, over its period back to back | "
          f'{sim_cold / sim_warm:.1f}x | |')
    print("| the sim's period after a 1 ms sleep / after a 10 ms sleep and then 100 us of "
          f'spinning | {sim_1ms:.0f} / {sim_spun:.0f} us | |')
    benchlib.figure('period_1ms', f'{sim_1ms:.0f} us')
    benchlib.figure('period_spun', f'{sim_spun:.0f} us')
    least_share = floor + least_cold * 1e-6 * 100  # 100 periods a second
    print('| the floor plus the least period after a sleep, 100 times a second: the least CPU '
          'share of a sim in Python on this machine, same run | '
          f'{least_share * 100:.1f} % | |')
    benchlib.figure('cpu_least', f'{least_share * 100:.1f} %')
    benchlib.figure('period_cold', f'{sim_cold:.0f} us')
    benchlib.figure('period_warm', f'{sim_warm:.0f} us')
    benchlib.figure('period_least_cold', f'{least_cold:.0f} us')
    benchlib.figure('period_least_warm', f'{least_warm:.0f} us')
    benchlib.figure('period_cold_ratio', f'{sim_cold / sim_warm:.1f}x')

    messages, sent, _, _, _ = run(ros, '/bench_khz', 15.0, publish_rate=1000.0)
    p50, p99 = jitter(sent[10:], 0.001)
    print(f'| publish-period jitter at 1 kHz, p50 / p99 | {p50 * 1e3:.3f} / {p99 * 1e3:.3f} ms '
          '| |')
    p50, p99, _ = baseline_jitter(0.001)
    print(f'| the same for a bare Python loop sleeping to 1 kHz deadlines | {p50 * 1e3:.3f} / '
          f'{p99 * 1e3:.3f} ms | |')

    messages, sent, _, _, _ = run(ros, '/bench_fast', 10.0, real_time_factor=0.0)
    stamps = np.array([stamp(m) for m in messages])
    speedup_watched = (stamps[-1] - stamps[10]) / (sent[-1] - sent[10])
    reported, alone = rtf0_rounds()
    speedup, integrator_only = np.median(reported), np.median(alone)
    ratios = ', '.join(f'{r * 100:.0f}' for r in reported / alone)
    share = np.median(reported / alone)
    print('| simulated-time speed-up at real_time_factor 0, publishing every 10 steps, '
          f'no subscriber (the median of {RTF0_ROUNDS} rounds, each the mean of 2 status '
          'windows of 5 s) '
          f'| {speedup:.1f}x | |')
    print('| the same, with a joint_states subscriber in another process | '
          f'{speedup_watched:.1f}x | |')
    print('| integrator-only speed-up, same run (the median of the rounds, each timed just '
          f'before and after its sim) | {integrator_only:.1f}x | |')
    print(f'| node / integrator-only, no subscriber (the median of the rounds: {ratios} %) '
          f'| {share * 100:.0f} % | >= 65 % |')
    benchlib.figure('rtf0_share', f'{share * 100:.0f} %')
    print(f'| node / integrator-only, one subscriber | '
          f'{speedup_watched / integrator_only * 100:.0f} % | |')
    alone, floor = rtf0_floor()
    print('| the floor: a bare rclpy node taking the same steps and publishing the same two '
          f'messages (their bytes) every 10 steps, no subscriber, over its own integrator '
          f'(the median of 5 rounds) | {floor / alone * 100:.0f} % | |')
    benchlib.figure('rtf0_floor', f'{floor / alone * 100:.0f} %')
    ros.close()


if __name__ == '__main__':
    with benchlib.report('sim'):
        main()
