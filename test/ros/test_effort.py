"""The real `sim` as a control plant: effort_commands over DDS, limits, timeout, a closed loop."""

import math
import os
import struct
import threading
import time

from ament_index_python.packages import get_package_share_directory
from dpend_ros.core.model import physics
from dpend_ros.ros.topics.effort import make_command
from hypothesis import given, settings, strategies as st
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from sim_helpers import (
    check_consecutive, check_row_consistent, phase_rows, row_params, set_parameters,
    sim_args, wait_until)
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

LOSSY = {'m1': 1.0, 'm2': 2.0, 'l1': 1.0, 'l2': 0.7, 'b1': 0.3, 'b2': 0.2, 'cf1': 0.1,
         'cf2': 0.05}
START = {'initial_phi1': 0.4, 'initial_phi2': -0.3}
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
BEST_EFFORT = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)


class Commander:
    """A publisher of effort_commands in the test's node."""

    def __init__(self, ros, namespace, qos=RELIABLE):
        self.ros = ros
        self.publisher = ros.node.create_publisher(
            Float64MultiArray, f'{namespace}/effort_commands', qos)
        wait_until(lambda: self.publisher.get_subscription_count() > 0,
                   what='the sim to subscribe to effort_commands')

    def send(self, tau1, tau2):
        self.publisher.publish(make_command(tau1, tau2))

    def close(self):
        self.ros.node.destroy_publisher(self.publisher)


def last_row(phases):
    return phase_rows(phases.snapshot()[-1:])[0]


def wait_for_tau(phases, tau, what='the torque'):
    wait_until(lambda: (last_row(phases)['tau1'], last_row(phases)['tau2']) == tau,
               what=f'{what} {tau}')


def start(ros, launch, namespace, *extra, **params):
    phases = ros.subscribe(Float64MultiArray, f'{namespace}/phase_state')
    joints = ros.subscribe(JointState, f'{namespace}/joint_states')
    sim = launch('sim', *sim_args(namespace, **params), *extra)
    phases.wait_for(5)
    return sim, phases, joints


def test_constant_torque_matches_the_physics_and_balances_energy(ros, launch, namespace):
    _sim, phases, joints = start(ros, launch, namespace, command_timeout=0.0, **LOSSY,
                                 **START)
    commander = Commander(ros, namespace)
    commander.send(2.0, -1.0)
    wait_for_tau(phases, (2.0, -1.0))
    phases.wait_for(len(phases.messages) + 150)
    rows = phase_rows(phases.snapshot())
    forced = [r for r in rows if (r['tau1'], r['tau2']) == (2.0, -1.0)]
    assert len(forced) > 100
    first = forced[0]
    for a, b in zip(forced, forced[1:]):
        check_row_consistent(b)
        check_consecutive(a, b, 1e-3)
        # H - H0 - W stays at the integrator's error while the torque does real work.
        assert abs((b['H'] - first['H']) - (b['W'] - first['W'])) < 1e-9
    assert abs(forced[-1]['W'] - first['W']) > 1e-3
    assert row_params(first) == physics.Params(**LOSSY)
    efforts = [tuple(m.effort) for m in joints.snapshot()]
    assert (2.0, -1.0) in efforts and all(len(e) == 2 for e in efforts)
    commander.close()


def test_clamp_timeout_and_the_acrobot_config(ros, launch, namespace):
    acrobot = os.path.join(get_package_share_directory('dpend_ros'), 'config', 'acrobot.yaml')
    sim, phases, joints = start(ros, launch, namespace, '--params-file', acrobot)
    commander = Commander(ros, namespace)
    commander.send(5.0, 12.0)
    wait_for_tau(phases, (0.0, 10.0), 'the clamped torque of the passive shoulder')
    sim.wait_for_output('clamped to [0.0, 10.0] by max_effort [0.0, 10.0]')
    # No further command: after command_timeout (0.5 s simulated) the torque is zero.
    wait_for_tau(phases, (0.0, 0.0), 'the torque after the timeout')
    sim.wait_for_output('no effort command for 0.5 s of simulated time')
    rows = phase_rows(phases.snapshot())
    held = [r['t'] for r in rows if r['tau2'] == 10.0]
    assert 0.5 - 0.011 <= held[-1] - held[0] <= 0.5, 'held for command_timeout'
    assert all(r['tau1'] == 0.0 for r in rows), 'the acrobot shoulder stays passive'
    # max_effort set at runtime, with integers as people type them.
    results = set_parameters(ros, f'{namespace}/dpend_sim', max_effort=[1, 2],
                             command_timeout=0)
    assert all(r.successful for r in results), [r.reason for r in results]
    commander.send(5.0, -5.0)
    wait_for_tau(phases, (1.0, -2.0))
    # And as floats, which reach the node as array('d') (`ros2 param set ... "[1.5, 2.5]"`).
    results = set_parameters(ros, f'{namespace}/dpend_sim', max_effort=[1.5, 2.5])
    assert all(r.successful for r in results), [r.reason for r in results]
    commander.send(5.0, -5.0)
    wait_for_tau(phases, (1.5, -2.5))
    assert all(tuple(m.effort) in {(0.0, 0.0), (0.0, 10.0), (1.0, -2.0), (1.5, -2.5)}
               for m in joints.snapshot())
    for values, reason in (({'max_effort': [1.0]}, 'max_effort must be two'),
                           ({'max_effort': [1.0, -2.0]}, 'max_effort must be two'),
                           ({'max_effort': [1.0, math.nan]}, 'max_effort must be two'),
                           ({'command_timeout': -1.0}, 'command_timeout'),
                           ({'b1': -0.1}, 'b1'), ({'cf2': math.nan}, 'cf2'),
                           ({'friction_velocity': 0.0}, 'friction_velocity')):
        result, = set_parameters(ros, f'{namespace}/dpend_sim', **values)
        assert not result.successful and reason in result.reason, (values, result.reason)
    commander.close()


def test_bad_commands_leave_the_torque_in_force(ros, launch, namespace):
    sim, phases, _joints = start(ros, launch, namespace, command_timeout=0.0)
    commander = Commander(ros, namespace)
    commander.send(1.0, 0.5)
    wait_for_tau(phases, (1.0, 0.5))
    bad = [Float64MultiArray(data=[1.0, 2.0, 3.0]), Float64MultiArray(data=[]),
           Float64MultiArray(data=[math.nan, 0.0]), Float64MultiArray(data=[0.0, math.inf])]
    labelled = Float64MultiArray(data=[3.0, 3.0])
    labelled.layout.dim = [MultiArrayDimension(label='phi1,phi2', size=2, stride=2)]
    oversized = Float64MultiArray(data=[3.0, 3.0])
    oversized.layout.dim = [MultiArrayDimension(label='', size=4, stride=4)]
    for msg in bad + [labelled, oversized]:
        commander.publisher.publish(msg)
    for text in ('got 3 value(s)', 'got 0 value(s)', 'tau1 is nan', 'tau2 is inf',
                 "layout label 'phi1,phi2' does not name tau1,tau2",
                 'layout.dim[0].size is 4'):
        sim.wait_for_output(text)
    count = len(phases.messages)
    rows = phase_rows(phases.wait_for(count + 30))[count - 1:]
    assert all((r['tau1'], r['tau2']) == (1.0, 0.5) for r in rows)
    assert sim.popen.poll() is None and 'Traceback' not in sim.output()
    # A good command still works after all that, labelled as the contract allows.
    commander.publisher.publish(make_command(-1.0, 0.0, labelled=True))
    wait_for_tau(phases, (-1.0, 0.0))
    commander.close()


@pytest.mark.parametrize('qos', [RELIABLE, BEST_EFFORT], ids=['reliable', 'best_effort'])
def test_reliable_and_best_effort_publishers_both_drive_it(ros, launch, namespace, qos):
    _sim, phases, _joints = start(ros, launch, namespace, command_timeout=0.0,
                                  initial_phi1=0.0, initial_phi2=0.0)
    commander = Commander(ros, namespace, qos)
    if qos is RELIABLE:
        # One message is enough, as with `ros2 topic pub --once`.
        commander.send(2.0, 0.0)
    else:
        # Best effort may drop what it sends before the sim's reader has matched it, so
        # a best-effort controller sends every period; this one at 20 Hz.
        def resend():
            commander.send(2.0, 0.0)
            return (last_row(phases)['tau1'], last_row(phases)['tau2']) == (2.0, 0.0)
        wait_until(lambda: resend() or time.sleep(0.05), what='a best-effort command')
    wait_for_tau(phases, (2.0, 0.0))
    # From rest at the bottom, a shoulder torque moves the pendulum.
    wait_until(lambda: last_row(phases)['phi1'] > 0.05, what='the pendulum to move')
    commander.close()


class UprightController:
    """
    PD plus gravity compensation around (pi, pi), run on every joint_states sample.

    Transient local, depth 1, as a lockstep controller subscribes: it gets the sample the
    sim waits on even when it matches after the sim has started.
    """

    KP = 60.0
    KD = 12.0

    def __init__(self, ros, namespace, params):
        self.params = params
        self.publisher = ros.node.create_publisher(
            Float64MultiArray, f'{namespace}/effort_commands', RELIABLE)
        self.commands = 0
        self._lock = threading.Lock()
        self.subscription = ros.node.create_subscription(
            JointState, f'{namespace}/joint_states', self.on_state, QoSProfile(
                depth=1, reliability=ReliabilityPolicy.RELIABLE,
                durability=DurabilityPolicy.TRANSIENT_LOCAL))

    def torques(self, phi, omega):
        p = self.params
        # Generalised forces on the absolute angles: gravity compensation plus PD.
        q1 = (p.m1 + p.m2) * p.g * p.l1 * math.sin(phi[0])
        q2 = p.m2 * p.g * p.l2 * math.sin(phi[1])
        q1 -= self.KP * (phi[0] - math.pi) + self.KD * omega[0]
        q2 -= self.KP * (phi[1] - math.pi) + self.KD * omega[1]
        # Q = (tau1 - tau2, tau2).
        return q1 + q2, q2

    def on_state(self, msg):
        tau = self.torques(msg.position, msg.velocity)
        self.publisher.publish(make_command(*tau))
        with self._lock:
            self.commands += 1


def test_closed_loop_pd_holds_the_pendulum_upright(ros, launch, namespace):
    params = physics.Params(m1=1.0, m2=1.0, l1=1.0, l2=1.0)
    controller = UprightController(ros, namespace, params)
    phases = ros.subscribe(Float64MultiArray, f'{namespace}/phase_state')
    # In lockstep the loop closes over DDS whatever the machine's load: the sim waits for
    # every answer (a real-time loop in this process lost samples under load).
    launch('sim', *sim_args(namespace, publish_rate=200.0, initial_phi1=math.pi - 0.03,
                            initial_phi2=math.pi + 0.03, max_effort=[40.0, 40.0],
                            lockstep=True, real_time_factor=2.0))
    wait_until(lambda: phases.messages and last_row(phases)['t'] > 10.5, timeout=60.0,
               what='10 s of simulated time under control')
    rows = [r for r in phase_rows(phases.snapshot()) if r['t'] > 0.5]
    worst = max(max(abs(r['phi1'] - math.pi), abs(r['phi2'] - math.pi)) for r in rows)
    assert worst < 0.05, f'{worst} rad from upright'
    assert rows[-1]['t'] - rows[0]['t'] >= 10.0
    assert any(r['tau1'] != 0.0 for r in rows), 'the controller did the work'
    assert controller.commands > 1500
    ros.node.destroy_subscription(controller.subscription)
    ros.node.destroy_publisher(controller.publisher)


@pytest.mark.parametrize('kind', ['reliable', 'best_effort', 'reliable_beside_best_effort'])
def test_effort_subscription_hears_each_command_once(ros, namespace, kind):
    from dpend_ros.ros.topics import effort
    heard = []
    listener = effort.Listener(
        ros.node, lambda data: heard.append(effort.parse_effort_bytes(data)[0]))
    subscriptions = listener.subscriptions
    publishers = []
    try:
        if kind != 'reliable':
            # The reliable subscription refuses it: the best-effort one is made (when the
            # graph shows it), and matches it.
            publishers.append(ros.node.create_publisher(
                Float64MultiArray, 'effort_commands', BEST_EFFORT))
            # The list gains it once create_subscription returns, on the executor's thread:
            # after DDS has matched it, which the publisher may see first.
            wait_until(lambda: publishers[0].get_subscription_count() == 1
                       and len(subscriptions) == 2,
                       what='the best-effort subscription, made and matched')
        else:
            assert len(subscriptions) == 1
        for subscription in subscriptions:
            assert subscription.topic_name == 'effort_commands' or \
                subscription.topic_name.endswith('/effort_commands')
        if kind != 'best_effort':
            # A reliable publisher meets every subscription there is: one or both.
            publishers.append(ros.node.create_publisher(
                Float64MultiArray, 'effort_commands', RELIABLE))
            wait_until(lambda: publishers[-1].get_subscription_count() == len(subscriptions))
        publisher = publishers[-1]
        for i in range(20):
            publisher.publish(make_command(float(i), 0.0))
            wait_until(lambda: i in heard, what=f'command {i}')
        # A duplicate would have arrived by the time the next command did.
        publisher.publish(make_command(-1.0, 0.0))
        wait_until(lambda: -1.0 in heard, what='the last command')
        assert heard == [float(i) for i in range(20)] + [-1.0]
    finally:
        listener.stop()
        for publisher in publishers:
            ros.node.destroy_publisher(publisher)
        for subscription in subscriptions:
            ros.node.destroy_subscription(subscription)


@settings(max_examples=300, deadline=None)
@given(st.lists(st.floats() | st.sampled_from([1e308, -1e308, 5e-324]), max_size=5),
       st.integers(0, 3), st.integers(0, 3), st.text(max_size=12), st.integers(0, 2))
def test_any_command_is_two_finite_torques_or_a_reason(data, dims, size, label, offset):
    """
    Arbitrary lengths, NaN, inf and huge values: parse_effort passes or names why.

    Read from the command's bytes (the sim's way), as rclpy serializes them, it passes or
    names the same reason.
    """
    from dpend_ros.ros.topics import effort
    msg = Float64MultiArray(data=data)
    msg.layout.data_offset = offset
    msg.layout.dim = [MultiArrayDimension(label=label, size=size, stride=size)
                      for _ in range(dims)]
    data = serialize_message(msg)
    try:
        tau = effort.parse_effort(msg)
    except ValueError as error:
        assert str(error)
        with pytest.raises(ValueError) as from_bytes:
            effort.parse_effort_bytes(data)
        assert str(from_bytes.value) == str(error)
        return
    assert len(tau) == 2 and all(map(math.isfinite, tau))
    assert [struct.pack('<d', v) for v in effort.parse_effort_bytes(data)] == \
        [struct.pack('<d', v) for v in tau]
