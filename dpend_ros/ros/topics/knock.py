"""
The `knock` topic: a knock of the sim towards a target, now or at a simulated time.

std_msgs/Float64MultiArray, reliable, subscribed by dpend_sim. ``data`` is the target's
two angles, then optionally the time of the knock, in simulated s since the episode
began (the last reset, as the perturbations' times); without it, the knock is at once.
The layout's label says which angles: ``phi1,phi2`` (the default, and an empty
label: absolute angles, as joint_states carries them) or ``q1,q2`` (the joint angles of
the RealAIGym protocols, q2 relative to link 1), with ``,t`` when the time is given.
The sim then drives both joints towards the target for ``knock_length`` s
(:mod:`dpend_ros.core.simulation.knocks`).

Units: rad, s.
"""

import math

from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout

#: Topic name, relative so that it follows the node's namespace.
TOPIC = 'knock'
#: The labels a knock may carry, and whether their angles are the joint ones.
LABELS = {'': False, 'phi1,phi2': False, 'phi1,phi2,t': False, 'q1,q2': True,
          'q1,q2,t': True}


def qos():
    """Return the QoS: reliable, keep the last 100 (a schedule of knocks sent at once)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                      reliability=ReliabilityPolicy.RELIABLE)


def parse(msg):
    """
    Return (q1, q2, t) of a knock: joint angles (rad) and its time (s; -inf: at once).

    :raises ValueError: naming what does not fit
    """
    label = msg.layout.dim[0].label if msg.layout.dim else ''
    if label not in LABELS:
        raise ValueError(f"label {label!r} is none of {', '.join(map(repr, LABELS))}")
    data = [float(v) for v in msg.data]
    timed = label.endswith(',t') or (not label and len(data) == 3)
    if len(data) != (3 if timed else 2):
        raise ValueError(f'expected {3 if timed else 2} values (two angles in rad'
                         f"{' and a time in s' if timed else ', and a time in s or none'}),"
                         f' got {len(data)}')
    if not all(math.isfinite(v) for v in data):
        raise ValueError(f'the values must be finite, got {data}')
    a, b = data[:2]
    q1, q2 = (a, b) if LABELS[label] else (a, b - a)
    return q1, q2, data[2] if timed else -math.inf


def make_absolute(phi1, phi2):
    """Return a knock at once towards the absolute angles (phi1, phi2), rad."""
    layout = MultiArrayLayout(dim=[MultiArrayDimension(label='phi1,phi2', size=2, stride=2)])
    return Float64MultiArray(layout=layout, data=[float(phi1), float(phi2)])


def make_message(q1, q2, t=None):
    """Return a knock in joint angles (rad), at simulated time t (s) or at once (None)."""
    values = [float(q1), float(q2)] + ([] if t is None else [float(t)])
    label = 'q1,q2' + ('' if t is None else ',t')
    size = len(values)
    layout = MultiArrayLayout(dim=[MultiArrayDimension(label=label, size=size, stride=size)])
    return Float64MultiArray(layout=layout, data=values)
