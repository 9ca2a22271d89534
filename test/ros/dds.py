"""The test process's own rclpy node, spun in a thread, and what it collects."""

import os
import threading
import time

import domain  # noqa: F401  (sets the domain before rclpy is imported)
from dpend_ros.ros.node import InvalidHandle, queue_taking  # noqa: I100
import rclpy
from rclpy.executors import ShutdownException, SingleThreadedExecutor


#: s before a parameter service's unanswered request is sent again.
RESEND = 3.0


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

    def wait_for(self, count, timeout=60.0):
        """Wait for ``count`` messages: deadlines for a loaded machine (a start can take 20 s)."""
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
        self._closed = threading.Event()
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()
        self._subscriptions = {}  # collector: its subscription
        self._clients = {}  # (service type, name): its client

    def subscribe(self, msg_type, topic, qos=1000):
        collector = Collector()
        made = []  # the subscription itself, not a look-up that its unsubscribe undoes
        # The queue in one wait: at 1 kHz on a loaded machine, one a wait falls behind.
        made.append(self.node.create_subscription(
            msg_type, topic, queue_taking(lambda: made[0], collector), qos))
        self._subscriptions[collector] = made[0]
        return collector

    def unsubscribe(self, collector):
        """End the subscription that fills ``collector``."""
        self.node.destroy_subscription(self._subscriptions.pop(collector))

    def unsubscribe_all(self):
        # Left over, they would keep this process busy with topics of tests long done.
        for subscription in self._subscriptions.values():
            self.node.destroy_subscription(subscription)
        self._subscriptions.clear()

    def call(self, srv_type, name, request, timeout=60.0):
        """
        Call a service; a parameter service's request is sent again until it is answered.

        Fast DDS drops a response when the server has not yet matched the client's reader
        (ros2/ros2#1017), which a new client meets on a loaded machine although
        wait_for_service said yes: an idempotent request is sent again every RESEND s.
        Clients are kept for the test, as a node keeps its own.
        """
        key = (srv_type, name)
        if key not in self._clients:
            self._clients[key] = self.node.create_client(srv_type, name)
        client = self._clients[key]
        assert client.wait_for_service(timeout_sec=timeout), f'no service {name}'
        deadline = time.monotonic() + timeout
        resend = srv_type.__module__.startswith('rcl_interfaces.')
        while True:
            done = threading.Event()
            future = client.call_async(request)
            future.add_done_callback(lambda _f: done.set())
            left = deadline - time.monotonic()
            if done.wait(min(RESEND, left) if resend else left):
                return future.result()
            client.remove_pending_request(future)
            assert resend and time.monotonic() < deadline, f'{name} did not answer'

    def close_clients(self):
        for client in self._clients.values():
            self.node.destroy_client(client)
        self._clients.clear()

    def _spin(self):
        while not self._closed.is_set():
            try:
                self.executor.spin_once(timeout_sec=0.1)
            except InvalidHandle:
                # An entity the test thread destroyed as this thread built its wait set
                # (rclpy's executor is not safe for that; CI saw it end this thread, and
                # every call after it went unanswered): the next wait leaves it out.
                continue
            except ShutdownException:
                return

    def close(self):
        self._closed.set()
        self.executor.shutdown()
        self.thread.join(10.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
