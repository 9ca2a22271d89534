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

from dpend_ros.core.simulation.fields import EFFORT_LABEL as LABEL
from dpend_ros.ros import cdr
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

#: Relative, so that it follows the namespace.
TOPIC = 'effort_commands'
#: Publications remembered to drop the second copy of a command.
_REMEMBERED = 64


def subscribe(node, callback, depth=10):
    """
    Subscribe ``callback(msg)`` to effort_commands so that every publisher is heard once.

    A best-effort subscription matches best-effort and reliable publishers alike, but
    drops what a reliable publisher sends before the reader has matched it: the one
    message of `ros2 topic pub --once` is often lost that way. A reliable subscription
    gets that message resent, but refuses best-effort publishers. So there are both, and
    the copy that a reliable publisher sends to each is dropped by its publication
    (source timestamp and sequence number). A best-effort publisher is expected not to
    match the reliable subscription, so rclpy's incompatible-QoS warning is silenced: the
    subscriptions take no QoS event handlers.

    Returns the two subscriptions.
    """
    seen = collections.deque(maxlen=_REMEMBERED)
    # No QoS event handlers at all: the reliable one's incompatible-QoS warning is the one
    # to silence, and the best-effort one matches every publisher. Handlers are waitables,
    # rebuilt into the executor's wait set at every lockstep period.
    quiet = SubscriptionEventCallbacks(use_default_callbacks=False)

    def once(msg, info):
        key = (info['source_timestamp'], info['publication_sequence_number'])
        if key in seen:
            return
        seen.append(key)
        callback(msg)

    return [
        node.create_subscription(
            Float64MultiArray, TOPIC, once,
            QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                       reliability=ReliabilityPolicy.RELIABLE), event_callbacks=quiet),
        node.create_subscription(
            Float64MultiArray, TOPIC, once,
            QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                       reliability=ReliabilityPolicy.BEST_EFFORT), event_callbacks=quiet),
    ]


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
        event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False))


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
    data = msg.data
    if len(data) != 2:
        raise ValueError(f'data must be [tau1, tau2] in N m, got {len(data)} value(s)')
    layout = msg.layout
    if layout.data_offset != 0:
        raise ValueError(f'layout.data_offset must be 0, got {layout.data_offset}')
    if layout.dim:
        if len(layout.dim) != 1:
            raise ValueError(f'layout must have one dimension, got {len(layout.dim)}')
        dim = layout.dim[0]
        if dim.size != 2:
            raise ValueError(f'layout.dim[0].size is {dim.size}, but data has 2 values')
        if ',' in dim.label and dim.label.replace(' ', '') != LABEL:
            raise ValueError(f'layout label {dim.label!r} does not name {LABEL}')
    tau = (float(data[0]), float(data[1]))
    for name, value in zip(('tau1', 'tau2'), tau):
        if not math.isfinite(value):
            raise ValueError(f'{name} is {value!r}')
    return tau
