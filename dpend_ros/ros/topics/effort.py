"""
The `effort_commands` topic: its name, QoS, and the encoding and decoding of a command.

A command is std_msgs/Float64MultiArray with data = [tau1, tau2] in N m: tau1 at the
shoulder, tau2 at the elbow. It is what ros2_control's JointGroupEffortController takes
on its `~/commands`, so a remap connects existing tools. That controller ignores the
layout; here an empty layout is the usual case, and a layout that is given must describe
two values in one dimension.
"""

import collections
import functools
import math
import struct
import threading

from dpend_ros.core.simulation.fields import EFFORT_LABEL as LABEL
from dpend_ros.ros import cdr
from dpend_ros.ros.node import (
    has_unmatched_publisher, InvalidHandle, QUIET_SUBSCRIPTION, WaitingReader)
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

#: Relative, so that it follows the namespace.
TOPIC = 'effort_commands'
#: Publications remembered to drop the second copy of a command.
_REMEMBERED = 64


#: s between two looks at the graph for a best-effort publisher (:class:`Listener`).
GRAPH_PERIOD = 0.5


class Listener:
    """
    ``callback(data)`` on effort_commands, so that every publisher is heard once.

    ``data`` is the command's serialized bytes, for :func:`parse_effort_bytes`.

    A best-effort subscription matches best-effort and reliable publishers alike, but
    drops what a reliable publisher sends before the reader has matched it: the one
    message of `ros2 topic pub --once` is often lost that way. A reliable subscription
    gets that message resent, but refuses best-effort publishers. So the reliable one is
    made at once, and the best-effort one when a best-effort publisher is on the graph
    (looked for every :data:`GRAPH_PERIOD` s, which replaces rclpy's incompatible-QoS
    warning). The look is a thread's, not an executor timer's: each wake of a timer
    rebuilt the executor's wait set, some 0.2 % of a core in all (per thread, from
    /proc), a thirtieth of the sim's CPU at its defaults. The thread counts the topic's
    publishers against those that the reliable subscription matched
    (:func:`~dpend_ros.ros.node.has_unmatched_publisher`), and only one that it has not
    matched sends the executor to look at their QoS. From then on a reliable publisher's
    commands reach both, and the second copy is dropped by its publication (source
    timestamp and sequence number). Until then, as in lockstep with one controller, each
    command is taken once. A best-effort publisher may lose what it sends before the
    second subscription matches it, as best effort may anyway.

    The reliable subscription is waited on by a thread of its own
    (:class:`dpend_ros.ros.node.WaitingReader`), the best-effort one by the executor:
    in lockstep the executor's wake, a rebuild of its wait set from all of the node's
    entities, was much of a period. So ``callback`` runs on either thread and must be
    safe on both; a command is handed on once whichever thread takes it first.
    :attr:`subscriptions` lists the reliable subscription, then the best-effort one once
    it is made. Call :meth:`stop` before the node is destroyed.
    """

    def __init__(self, node, callback, depth=10):
        """Subscribe ``callback`` on ``node``, keeping ``depth`` commands in each queue."""
        self._node = node
        self._callback = callback
        self._depth = depth
        self._seen = collections.deque(maxlen=_REMEMBERED)
        self._lock = threading.Lock()
        self._reader = WaitingReader(
            node, Float64MultiArray, TOPIC, self._once,
            QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                       reliability=ReliabilityPolicy.RELIABLE), raw=True,
            name='effort_commands')
        self.subscriptions = [self._reader.subscription]
        self._looking = node.create_guard_condition(self._look)
        self._done = threading.Event()
        self._watcher = threading.Thread(target=self._watch, name='effort_graph',
                                         daemon=True)
        self._watcher.start()

    def _once(self, data, info):
        key = (info['source_timestamp'], info['publication_sequence_number'])
        with self._lock:
            if key in self._seen:
                return
            self._seen.append(key)
        self._callback(data)

    def _watch(self):
        # On a thread of its own: a publisher that the reliable subscription has not
        # matched may be a best-effort one (or one not matched yet), for _look to tell.
        reliable = self.subscriptions[0]
        try:
            while not self._done.wait(GRAPH_PERIOD):
                if has_unmatched_publisher(self._node, reliable):
                    self._looking.trigger()
        except InvalidHandle:
            return  # the node is going

    def _look(self):
        # On the executor's thread.
        if self._done.is_set():
            return
        topic = self.subscriptions[0].topic_name
        if any(i.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT
               for i in self._node.get_publishers_info_by_topic(topic)):
            self._done.set()
            self.subscriptions.append(self._node.create_subscription(
                Float64MultiArray, TOPIC, self._once,
                QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=self._depth,
                           reliability=ReliabilityPolicy.BEST_EFFORT),
                event_callbacks=QUIET_SUBSCRIPTION, raw=True))

    def stop(self):
        """Stop the reliable subscription's thread and the look at the graph."""
        self._done.set()
        self._watcher.join(timeout=5.0)
        self._reader.stop()


def hear(node, callback, depth):
    """
    Subscribe ``callback(msg)`` to effort_commands with one reliable subscription.

    For a reader that must keep every command and their order (the benchmark's record of
    a controller), with ``depth`` as deep as the commands it may fall behind by. Two
    subscriptions (:func:`subscribe`) would deliver a reliable publisher's commands
    twice, from two queues that a reader behind drains at different paces, so out of
    order. A best-effort publisher does not match it.

    Returns the subscription.
    """
    return node.create_subscription(
        Float64MultiArray, TOPIC, callback,
        QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                   reliability=ReliabilityPolicy.RELIABLE),
        event_callbacks=QUIET_SUBSCRIPTION)


def make_command(tau1, tau2, labelled=False):
    """Return a command message for torques tau1, tau2 (N m)."""
    msg = Float64MultiArray()
    if labelled:
        msg.layout.dim = [MultiArrayDimension(label=LABEL, size=2, stride=2)]
    msg.data = [float(tau1), float(tau2)]
    return msg


def command_bytes(tau1, tau2):
    """
    Return the bytes of ``make_command(tau1, tau2)``, for ``Publisher.publish(bytes)``.

    Spliced (:class:`dpend_ros.ros.cdr.Splice`): a lockstep controller answers every
    period, and rclpy's conversion of the message is most of a publish.
    """
    return _command_splice().encode((tau1, tau2))


@functools.cache
def _command_splice():
    return cdr.Splice(make_command(0.0, 0.0), [(cdr.setter('data'), '2d')])


def parse_effort(msg):
    """
    Return (tau1, tau2) in N m from a command, or raise ValueError saying what is wrong.

    Wrong: not two values, a value that is NaN or infinite, or a layout that does not
    describe two values (more than one dimension, a size or a data_offset that disagrees
    with the data, or a label naming fields other than tau1,tau2).
    """
    layout = msg.layout
    return _checked(msg.data, layout.data_offset, [(d.label, d.size) for d in layout.dim])


def parse_effort_bytes(data):
    """
    Return :func:`parse_effort` of a command's serialized bytes, read from the bytes.

    rclpy's conversion of the message from C to Python at each take cost about 10 us a
    command, of a lockstep period near 250 us (docs/control.md).

    :raises ValueError: as :func:`parse_effort`, or naming bytes that are no command
    """
    if data[:16] == _PLAIN and len(data) >= 36:
        # [tau1, tau2] with no layout, little endian, as command_bytes makes it.
        return _checked(_TWO.unpack_from(data, 20), 0, ())
    reader = cdr.Reader(data)
    dims, offset = reader.multi_array_layout()
    return _checked(reader.doubles(), offset, [(label, size) for label, size, _ in dims])


#: The bytes before the doubles of a command with no layout: the encapsulation (XCDR1,
#: little endian), no dimension, data_offset 0, two values; they start at byte 20.
_PLAIN = struct.pack('<4sIII', b'\x00\x01\x00\x00', 0, 0, 2)
_TWO = struct.Struct('<2d')


def _checked(data, data_offset, dims):
    """Return (tau1, tau2) of a command's data, layout.data_offset and (label, size)s."""
    if len(data) != 2:
        raise ValueError(f'data must be [tau1, tau2] in N m, got {len(data)} value(s)')
    if data_offset != 0:
        raise ValueError(f'layout.data_offset must be 0, got {data_offset}')
    if dims:
        if len(dims) != 1:
            raise ValueError(f'layout must have one dimension, got {len(dims)}')
        label, size = dims[0]
        if size != 2:
            raise ValueError(f'layout.dim[0].size is {size}, but data has 2 values')
        if ',' in label and label.replace(' ', '') != LABEL:
            raise ValueError(f'layout label {label!r} does not name {LABEL}')
    tau = (float(data[0]), float(data[1]))
    for name, value in zip(('tau1', 'tau2'), tau):
        if not math.isfinite(value):
            raise ValueError(f'{name} is {value!r}')
    return tau
