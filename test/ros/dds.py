"""The test process's own rclpy node, spun in a thread, and what it collects."""

import os
import threading
import time

import domain  # noqa: F401  (sets the domain before rclpy is imported)
import rclpy  # noqa: I100
from rclpy.executors import SingleThreadedExecutor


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
        self._subscriptions = {}  # collector: its subscription

    def subscribe(self, msg_type, topic, qos=1000):
        collector = Collector()
        self._subscriptions[collector] = self.node.create_subscription(
            msg_type, topic, collector, qos)
        return collector

    def unsubscribe(self, collector):
        """End the subscription that fills ``collector``."""
        self.node.destroy_subscription(self._subscriptions.pop(collector))

    def unsubscribe_all(self):
        # Left over, they would keep this process busy with topics of tests long done.
        for subscription in self._subscriptions.values():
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
