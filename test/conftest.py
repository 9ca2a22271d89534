"""Fixtures that run the installed executables and talk to them over DDS."""

import fcntl
import itertools
import os
import signal
import subprocess
import tempfile
import threading
import time

import pytest

#: Domains tried for this run; a run locks one so that concurrent runs never share it.
_DOMAINS = range(1, 101)


def _lock_domain():
    hint = int(os.environ.get('ROS_DOMAIN_ID', '0') or 0)
    start = hint if hint in _DOMAINS else os.getpid()
    for offset in range(len(_DOMAINS)):
        domain = _DOMAINS[(start + offset) % len(_DOMAINS)]
        handle = open(os.path.join(tempfile.gettempdir(), f'dpend_ros_domain_{domain}.lock'),
                      'w')
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        return domain, handle
    raise RuntimeError('no free ROS_DOMAIN_ID in 1..100')


# Set before rclpy is imported anywhere, so this process and every child use them.
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
DOMAIN_ID, _DOMAIN_LOCK = _lock_domain()
os.environ['ROS_DOMAIN_ID'] = str(DOMAIN_ID)
os.environ.setdefault('RCUTILS_LOGGING_BUFFERED_STREAM', '0')
os.environ['PYTHONUNBUFFERED'] = '1'

import rclpy  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402

_names = itertools.count()


def executable(name):
    """Path of an executable of dpend_ros, found the way `ros2 run` finds it."""
    from ament_index_python.packages import get_package_prefix
    path = os.path.join(get_package_prefix('dpend_ros'), 'lib', 'dpend_ros', name)
    assert os.access(path, os.X_OK), f'{path} is not an installed executable'
    return path


class RosProcess:
    """One of the package's executables, run as a subprocess with its output in a file."""

    def __init__(self, name, *args, cwd=None, prefix=()):
        """Run ``name`` with ``args``; ``prefix`` (such as `ip netns exec A env ...`) execs it."""
        self.log = tempfile.NamedTemporaryFile('w+', prefix=f'dpend_{name}_', suffix='.log')
        self.popen = subprocess.Popen(
            [*prefix, executable(name), *args], stdout=self.log, stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL, cwd=cwd)

    def output(self):
        self.log.flush()
        with open(self.log.name) as f:
            return f.read()

    def wait_for_output(self, text, timeout=20.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if text in self.output():
                return
            if self.popen.poll() is not None:
                break
            time.sleep(0.05)
        raise AssertionError(f'{text!r} not printed; output:\n{self.output()}')

    def rss(self):
        """Return the resident set size (bytes) of the running process, from /proc."""
        with open(f'/proc/{self.popen.pid}/status') as f:
            for line in f:
                if line.startswith('VmRSS:'):
                    return int(line.split()[1]) * 1024
        raise AssertionError(f'no VmRSS for pid {self.popen.pid}')

    def stop(self, sig=signal.SIGINT, timeout=15.0):
        """Send ``sig`` and return the exit code."""
        if self.popen.poll() is None:
            self.popen.send_signal(sig)
        try:
            return self.popen.wait(timeout)
        except subprocess.TimeoutExpired:
            self.popen.kill()
            self.popen.wait()
            raise AssertionError(f'did not exit on {sig!r}; output:\n{self.output()}')


@pytest.fixture
def launch():
    """Start executables; every one still running at the end is stopped with SIGINT."""
    started = []

    def start(name, *args, **kwargs):
        process = RosProcess(name, *args, **kwargs)
        started.append(process)
        return process

    yield start
    # Every process is stopped even when stopping one of them fails.
    failures = []
    for process in started:
        if process.popen.poll() is None:
            try:
                process.stop()
            except AssertionError as error:
                failures.append(str(error))
    assert not failures, '\n'.join(failures)


@pytest.fixture
def namespace():
    """Give each test a namespace, so a late message of another test cannot leak in."""
    return f'/t{os.getpid()}_{next(_names)}'


class Collector:
    """Messages of one topic, appended from the executor thread."""

    def __init__(self):
        self.messages = []
        self.sent = []
        self._lock = threading.Lock()

    def __call__(self, msg, info):
        with self._lock:
            self.messages.append(msg)
            # The publisher's wall time: unlike the arrival time, it does not depend on how
            # fast this process takes messages.
            self.sent.append(info['source_timestamp'] * 1e-9)

    def snapshot(self):
        with self._lock:
            return list(self.messages)

    def wait_for(self, count, timeout=20.0):
        deadline = time.monotonic() + timeout
        while len(self.messages) < count:
            assert time.monotonic() < deadline, f'only {len(self.messages)} of {count} messages'
            time.sleep(0.01)
        return self.snapshot()


class TestNode:
    """
    The test's own rclpy node, spun in a background thread.

    A SingleThreadedExecutor: rclpy's MultiThreadedExecutor took a whole core here and fell
    a second behind a 100 Hz topic.
    """

    def __init__(self):
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(f'dpend_test_{os.getpid()}', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()
        self._subscriptions = []

    def subscribe(self, msg_type, topic, qos=1000):
        collector = Collector()
        self._subscriptions.append(
            self.node.create_subscription(msg_type, topic, collector, qos))
        return collector

    def unsubscribe_all(self):
        # Left over, they would keep this process busy with topics of tests long done.
        for subscription in self._subscriptions:
            self.node.destroy_subscription(subscription)
        self._subscriptions.clear()

    def call(self, srv_type, name, request, timeout=20.0):
        client = self.node.create_client(srv_type, name)
        try:
            assert client.wait_for_service(timeout_sec=timeout), f'no service {name}'
            done = threading.Event()
            future = client.call_async(request)
            future.add_done_callback(lambda _f: done.set())
            assert done.wait(timeout), f'{name} did not answer'
            return future.result()
        finally:
            self.node.destroy_client(client)

    def close(self):
        self.executor.shutdown()
        self.thread.join(10.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.fixture(scope='session')
def ros_session():
    node = TestNode()
    yield node
    node.close()


@pytest.fixture
def ros(ros_session):
    """Yield the test process's node; what a test subscribes to ends with the test."""
    yield ros_session
    ros_session.unsubscribe_all()
