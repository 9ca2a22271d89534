"""
The `ghost_states` topic: its name, QoS and message encoding (the layout is core).

std_msgs/Float64MultiArray with the angles of dpend_sim's ghost pendulums at one sample,
published right after that sample's phase_state. Two labelled dimensions: ``ghost``
(one row per ghost, k = 1..ghosts, offset by k * ghost_offset in phi2 at their start)
and ``t,phi1,phi2``: the sample's simulated time (s, equal to phase_state's t, for
matching the two) and the ghost's absolute angles (rad, from the downward vertical).
"""

from dpend_ros.core.simulation.fields import GHOST_COLUMNS as COLUMNS, GHOST_ROWS as ROWS
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

TOPIC = 'ghost_states'


def qos():
    """Return the QoS: reliable, volatile, a few samples deep (a display's topic)."""
    return QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)


def encode(msg, t, ghosts):
    """Fill ``msg`` with the time t (s) and ``ghosts``, (phi1, phi2) pairs; return it."""
    count = len(ghosts)
    if len(msg.layout.dim) != 2 or msg.layout.dim[0].size != count:
        msg.layout.dim = [MultiArrayDimension(label=ROWS, size=count, stride=3 * count),
                          MultiArrayDimension(label=COLUMNS, size=3, stride=3)]
    msg.data = [value for phi1, phi2 in ghosts for value in (t, phi1, phi2)]
    return msg


def make_message():
    """Return an empty Float64MultiArray for :func:`encode`."""
    return Float64MultiArray()


def decode(msg):
    """
    Return ``(t, [(phi1, phi2), ...])`` of a ghost_states message (t None if empty).

    :raises ValueError: when the layout is not this contract's
    """
    dims = msg.layout.dim
    if len(dims) != 2 or dims[0].label != ROWS or dims[1].label != COLUMNS \
            or dims[1].size != 3:
        raise ValueError(f'expected dimensions {ROWS!r} and {COLUMNS!r}')
    if len(msg.data) != 3 * dims[0].size:
        raise ValueError(f'{dims[0].size} ghosts but {len(msg.data)} values')
    data = list(msg.data)
    return (data[0] if data else None), list(zip(data[1::3], data[2::3]))
