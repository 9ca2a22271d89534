"""dpend_ros.ros.node: the rclpy internals it relies on, and the one main() of every node."""

import subprocess
import sys
import threading
import time

from dpend_ros.ros import node as node_module
from dpend_ros.ros.node import (
    accept_integers_for, OVERRIDES_ATTRIBUTE, PolledReaders, queue_taking, take_pending,
    WaitingReader)
from processes import run_tool
import pytest
import rclpy
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from sim_helpers import wait_until
from std_msgs.msg import Float64MultiArray


def test_parameter_overrides_are_still_a_dict_that_declare_parameter_reads(ros):
    """If rclpy moves this, integers on the command line would silently stop working."""
    node = rclpy.create_node(
        'dpend_overrides_probe', context=ros.context,
        parameter_overrides=[Parameter('m2', value=2), Parameter('max_effort', value=[0, 5])])
    try:
        overrides = getattr(node, OVERRIDES_ATTRIBUTE, None)
        assert isinstance(overrides, dict), f'rclpy Node has no dict {OVERRIDES_ATTRIBUTE}'
        assert overrides['m2'].type_ == Parameter.Type.INTEGER
        accept_integers_for(node, ('m2', 'max_effort'))
        assert node.declare_parameter('m2', 1.0).value == 2.0
        assert node.declare_parameter('max_effort', [10.0, 10.0]).value == [0.0, 5.0]
        assert node.get_parameter('m2').type_ == Parameter.Type.DOUBLE
        # And at runtime, through the pre-set callback.
        assert node.set_parameters([Parameter('m2', value=3)])[0].successful
        assert node.get_parameter('m2').value == 3.0
    finally:
        node.destroy_node()


@pytest.fixture
def spun(ros):
    """Yield a probe node and an executor of it alone, which the test spins by hand."""
    node = rclpy.create_node('dpend_probe', context=ros.context)
    executor = SingleThreadedExecutor(context=ros.context)
    executor.add_node(node)
    try:
        yield node, executor
    finally:
        try:
            executor.shutdown()
        finally:
            node.destroy_node()


def publish_acked(node, topic, count):
    """Publish 0.0, 1.0, ... on ``node``'s own topic; return once its reader holds them all."""
    publisher = node.create_publisher(Float64MultiArray, topic, 100)
    wait_until(lambda: publisher.get_subscription_count() >= 1,
               what='the probe to match itself')
    for k in range(count):
        publisher.publish(Float64MultiArray(data=[float(k)]))
    assert publisher.wait_for_all_acked(Duration(seconds=20))


@pytest.mark.parametrize('raw', [True, False])
def test_a_callback_takes_the_queue_behind_its_message_in_one_wait(spun, raw):
    """If rclpy moves Subscription.handle.take_message, a lagging recorder falls behind."""
    node, executor = spun
    taken, waits = [], []
    take = queue_taking(lambda: subscription, lambda msg, info: taken.append((msg, info)))
    subscription = node.create_subscription(
        Float64MultiArray, 'queue_probe',
        lambda msg, info: (waits.append(len(taken)), take(msg, info)), 100, raw=raw)
    # Every message in the reader's queue (acknowledged): one wait takes them all.
    publish_acked(node, 'queue_probe', 50)
    executor.spin_once(timeout_sec=5)
    assert waits == [0] and len(taken) == 50
    if raw:
        assert all(isinstance(msg, bytes) for msg, _info in taken)
    else:
        assert [msg.data[0] for msg, _info in taken] == [float(k) for k in range(50)]
    assert all(info['source_timestamp'] > 0 for _msg, info in taken)


def test_a_polled_reader_is_never_waited_on_and_its_poll_takes_the_queue(spun):
    """If rclpy stops asking a group's can_execute, the recorder wakes for every message."""
    node, executor = spun
    taken, incompatible = [], []
    readers = PolledReaders(node, 3600.0, lambda *told: incompatible.append(told))
    reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    subscription = readers.subscribe(
        Float64MultiArray, 'poll_probe', lambda msg, info: taken.append((msg, info)),
        reliable, raw=True)
    publish_acked(node, 'poll_probe', 50)
    # 50 messages wait in the reader's queue; the executor does not wake for them.
    began = time.monotonic()
    executor.spin_once(timeout_sec=0.5)
    assert taken == [] and time.monotonic() - began >= 0.4
    readers.poll()
    values = [deserialize_message(msg, Float64MultiArray).data[0] for msg, _i in taken]
    assert values == [float(k) for k in range(50)]
    assert all(info['received_timestamp'] >= info['source_timestamp'] > 0
               for _msg, info in taken)
    # Nor does the executor spin while they wait: Fast DDS wakes a wait set on a
    # reader's QoS events while its queue holds data (and rclpy waits again, finding
    # nothing ready), so a polled reader has none.
    publish_acked(node, 'poll_probe', 5)
    began, cpu = time.monotonic(), time.thread_time()
    executor.spin_once(timeout_sec=0.5)
    assert time.monotonic() - began >= 0.4 and len(taken) == 50
    assert time.thread_time() - cpu < 0.1, 'the executor spun on a polled reader'
    # A publisher whose QoS the reader does not match is told of, once.
    best_effort = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
    node.create_publisher(Float64MultiArray, 'poll_probe', best_effort)
    wait_until(lambda: any(
        i.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT
        for i in node.get_publishers_info_by_topic('poll_probe')),
        what='the best-effort publisher on the graph')
    readers.check_publishers()
    readers.check_publishers()
    assert [(t, reason.startswith('ERROR')) for t, _i, reason in incompatible] == [
        (subscription.topic_name, True)]


def test_a_seldom_reader_is_taken_only_while_a_publisher_is_matched(spun, monkeypatch):
    """A view's ghosts: no empty take each frame, and nothing lost once they come."""
    node, _executor = spun
    monkeypatch.setattr(node_module, 'QOS_CHECK_PERIOD', 3600.0)  # looks only by hand
    taken = []
    readers = PolledReaders(node, None)
    subscription = readers.subscribe(
        Float64MultiArray, 'seldom_probe', lambda msg, info: taken.append(msg.data[0]),
        QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE), seldom=True)
    readers.poll()  # the first poll looks: no publisher
    publish_acked(node, 'seldom_probe', 5)
    readers.poll()
    assert taken == [], 'taken before a look found its publisher'
    readers.check_publishers()
    readers.poll()
    assert taken == [0.0, 1.0, 2.0, 3.0, 4.0], 'what waited in its queue is all taken'
    # Without the publisher, idle again at the next look: a new one's messages wait for
    # the look after.
    publisher = [p for p in node.publishers if p.topic_name.endswith('/seldom_probe')][0]
    node.destroy_publisher(publisher)
    wait_until(lambda: subscription.get_publisher_count() == 0, what='the publisher to go')
    readers.check_publishers()
    publish_acked(node, 'seldom_probe', 2)
    readers.poll()
    assert len(taken) == 5


def test_a_waiting_reader_answers_on_its_own_thread_and_its_failure_reaches_the_executor(spun):
    """If rclpy moves _rclpy.WaitSet (as wait_for_message uses it), controllers stop."""
    node, executor = spun
    taken = []

    def answer(msg, info):
        if msg.data[0] < 0:
            raise ZeroDivisionError('a bug in the callback')
        taken.append((msg.data[0], threading.current_thread().name, info['source_timestamp']))

    reader = WaitingReader(node, Float64MultiArray, 'waiting_probe', answer, 100,
                           name='probe_reader')
    try:
        publish_acked(node, 'waiting_probe', 20)
        wait_until(lambda: len(taken) == 20, what='the reader to take all 20')
        assert [v for v, _n, _s in taken] == [float(k) for k in range(20)]
        assert {n for _v, n, _s in taken} == {'probe_reader'} and all(s > 0 for *_x, s in taken)
        # The executor is not woken for them: nothing of the node's runs.
        began = time.monotonic()
        executor.spin_once(timeout_sec=0.3)
        assert time.monotonic() - began >= 0.25
        # A bug in the callback fails the node where the executor runs, as it would have.
        node.create_publisher(Float64MultiArray, 'waiting_probe', 10).publish(
            Float64MultiArray(data=[-1.0]))
        with pytest.raises(ZeroDivisionError):
            deadline = time.monotonic() + 20
            while time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.1)
    finally:
        reader.stop()
        assert not reader.running()


def test_a_take_is_bounded_so_a_slow_reader_returns_to_its_executor(ros):
    """A reader slower than its stream would otherwise take for ever: stops never land."""
    node = rclpy.create_node('dpend_take_probe', context=ros.context)
    try:
        subscription = node.create_subscription(
            Float64MultiArray, 'take_probe', lambda _msg: None, 100)
        publish_acked(node, 'take_probe', 50)
        first = [msg.data[0] for msg, _info in take_pending(subscription, most=10)]
        rest = [msg.data[0] for msg, _info in take_pending(subscription)]
        assert first == [float(k) for k in range(10)]
        assert rest == [float(k) for k in range(10, 50)]
    finally:
        node.destroy_node()


def test_a_take_from_a_destroyed_subscription_takes_nothing(ros):
    """A test's unsubscribe may come while the executor runs that subscription's callback."""
    node = rclpy.create_node('dpend_gone_probe', context=ros.context)
    try:
        subscription = node.create_subscription(
            Float64MultiArray, 'gone_probe', lambda _msg: None, 10)
        node.destroy_subscription(subscription)
        assert list(take_pending(subscription)) == []
    finally:
        node.destroy_node()


def test_a_reader_slower_than_its_stream_still_returns_to_its_executor(ros):
    """A take of the whole queue, refilled faster than read, was a wait that never ended."""
    node = rclpy.create_node('dpend_slow_probe', context=ros.context)
    executor = SingleThreadedExecutor(context=ros.context)
    executor.add_node(node)
    done = threading.Event()
    try:
        taken = []

        def slow(msg, _info):
            taken.append(msg)
            time.sleep(0.002)  # a reader of 500 messages a second at most

        take = queue_taking(lambda: subscription, slow)
        subscription = node.create_subscription(
            Float64MultiArray, 'slow_probe', take, 10000)
        publisher = node.create_publisher(Float64MultiArray, 'slow_probe', 10000)
        wait_until(lambda: publisher.get_subscription_count() >= 1,
                   what='the probe to match itself')

        def stream():  # about 1 kHz for 10 s: faster than the reader, all along
            end = time.monotonic() + 10.0
            while time.monotonic() < end and not done.is_set():
                publisher.publish(Float64MultiArray(data=[0.0]))
                time.sleep(0.001)
        threading.Thread(target=stream, daemon=True).start()
        wait_until(lambda: publisher.get_subscription_count() >= 1)
        began = time.monotonic()
        executor.spin_once(timeout_sec=5)
        # TAKE_MOST (1000) messages of 2 ms at the most, and the stream still running.
        assert time.monotonic() - began < 7.0 and len(taken) <= 1001
    finally:
        done.set()
        executor.shutdown()
        node.destroy_node()


@pytest.mark.parametrize('executable, node, parameter', [
    ('sim', 'dpend_sim', 'real_time_factor'), ('recorder', 'dpend_recorder', 'output_path'),
    ('view', 'dpend_view', 'token'), ('swingup', 'dpend_swingup', 'energy_gain')])
@pytest.mark.parametrize('flag', ['-h', '--help'])
def test_help_prints_the_usage_and_starts_nothing(tmp_path, executable, node, parameter,
                                                  flag):
    done = run_tool(executable, flag, cwd=tmp_path, timeout=60)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith(f'usage: ros2 run dpend_ros {executable} ')
    assert f'parameters of {node}' in done.stdout and f'\n  {parameter} (' in done.stdout
    assert list(tmp_path.iterdir()) == [], 'no node ran: the recorder wrote no CSV'
    assert done.stderr == ''


PROBE = """
import os, signal, sys
from dpend_ros.ros import node

class Probe(node.DpendNode):
    def __init__(self):
        super().__init__('dpend_probe')

    def spin(self):
        if sys.argv[1] == 'signalled':
            os.kill(os.getpid(), signal.SIGINT)  # the handler raises KeyboardInterrupt
            try:
                while True:
                    pass
            except KeyboardInterrupt:
                pass
        # What rclpy's pybind11 layer raises when a KeyboardInterrupt meets a take.
        raise RuntimeError(node.PYBIND_INTERRUPTED + ' to Python object')

node.main(Probe, 'dpend_probe', [sys.argv[0], '--ros-args'])
print('clean exit')
"""


@pytest.mark.parametrize('how, clean', [('signalled', True), ('not', False)])
def test_an_interrupt_that_surfaces_as_pybinds_runtime_error_is_a_clean_stop(
        tmp_path, how, clean):
    """A KeyboardInterrupt raised inside a take reaches main as a RuntimeError."""
    script = tmp_path / 'probe.py'
    script.write_text(PROBE)
    done = subprocess.run([sys.executable, str(script), how], capture_output=True,
                          text=True, timeout=60)
    if clean:
        assert done.returncode == 0 and 'clean exit' in done.stdout, done.stderr
        assert 'Traceback' not in done.stderr
    else:
        # Without a signal it is a real error, and main does not hide it.
        assert done.returncode != 0 and 'RuntimeError' in done.stderr


#: A node whose callback drops an object whose __del__ is running when SIGINT comes.
FINALIZED = """
import os, signal, sys, time
from dpend_ros.ros import node

class Finalized:
    def __del__(self):
        os.kill(os.getpid(), signal.SIGINT)
        end = time.monotonic() + 0.3
        while time.monotonic() < end:  # the handler runs here, inside __del__
            pass

class Probe(node.DpendNode):
    def __init__(self):
        super().__init__('dpend_finalized_probe')
        self.create_timer(0.05, lambda: Finalized())  # collected at once

node.main(Probe, 'dpend_finalized_probe', [sys.argv[0], '--ros-args'])
print('clean exit')
"""


def test_a_signal_that_comes_inside_a_finalizer_still_stops_the_node_cleanly(tmp_path):
    # Seen in a loaded run: a KeyboardInterrupt raised inside a Future's __del__ was
    # printed as "Exception ignored" with a traceback, and dropped: the sim ran on.
    script = tmp_path / 'finalized.py'
    script.write_text(FINALIZED)
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 0 and 'clean exit' in done.stdout, done.stderr
    assert 'Traceback' not in done.stderr and 'Exception ignored' not in done.stderr, \
        done.stderr


@pytest.mark.parametrize('source', ['command line', 'params file'])
def test_a_misspelt_parameter_is_refused_with_the_closest_names(tmp_path, source):
    # rclpy ignores a parameter that no node declares: the defaults would run silently.
    if source == 'command line':
        args = ['-p', 'm11:=2.0', '-p', 'publish_rat:=50.0']
        where = '-p m11:=2.0'
    else:
        path = tmp_path / 'params.yaml'
        path.write_text('/**/dpend_sim:\n  ros__parameters:\n    m11: 2.0\n'
                        '    publish_rat: 50.0\n')
        args = ['--params-file', str(path)]
        where = f'{path} (**/dpend_sim)'
    done = run_tool('sim', '--ros-args', *args, cwd=tmp_path, timeout=60)
    assert done.returncode == 1, done.stderr
    assert 'Traceback' not in done.stderr
    line, = [line for line in done.stderr.splitlines() if 'no parameter' in line]
    assert line.startswith("dpend_sim: no parameter 'm11'")
    assert f"'m11' (given as {where}); did you mean m1?" in line
    assert "'publish_rat'" in line and 'did you mean publish_rate' in line
    assert line.endswith('(ros2 run dpend_ros sim --help lists them)')


def test_a_shared_params_file_may_hold_other_nodes_parameters(launch, tmp_path, namespace):
    # A /** section is every node's: names that are not the sim's belong to another node.
    path = tmp_path / 'shared.yaml'
    path.write_text('/**:\n  ros__parameters:\n    my_gain: 3.0\n    m1: 2.0\n')
    sim = launch('sim', '--ros-args', '-r', f'__ns:={namespace}', '--params-file', str(path))
    sim.wait_for_output('simulating m1=2.0 kg', timeout=60.0)


@pytest.mark.parametrize('content, message', [
    (None, 'cannot read the params file {path}: No such file or directory'),
    ('/**/dpend_sim:\n  ros__parameters: [1, 2\n', 'the params file {path} is not YAML at '
     "line 3: expected ',' or ']', but got '<stream end>'"),
    ('- 1\n- 2\n', 'the params file {path} is no mapping of node names to ros__parameters')])
def test_a_missing_or_broken_params_file_is_one_line(tmp_path, content, message):
    path = tmp_path / 'params.yaml'
    if content is not None:
        path.write_text(content)
    done = run_tool('sim', '--ros-args', '--params-file', str(path), cwd=tmp_path, timeout=60)
    assert done.returncode == 1
    assert done.stderr.splitlines() == [f'dpend_sim: {message.format(path=path)}']


HUNG = """
import time
from dpend_ros.ros import node

node.exit_within(3, limit=0.5)
node.exit_within(4, limit=0.1)  # the first arming counts
time.sleep(60)  # a teardown that does not return
"""


def test_a_teardown_that_hangs_exits_with_its_code_and_its_threads_stacks(tmp_path):
    """exit_within: what main arms once the node's own clean-up is done."""
    script = tmp_path / 'hung.py'
    script.write_text(HUNG)
    began = time.monotonic()
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                          timeout=30)
    assert done.returncode == 3, done.stderr
    assert time.monotonic() - began < 20.0
    assert 'the middleware did not shut down within 0.5 s; exiting with code 3' in done.stderr
    assert 'File "' in done.stderr and 'hung.py' in done.stderr, 'the stacks follow'
