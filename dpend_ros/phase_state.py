"""
The `phase_state` contract: topic name, field list, QoS, encode and decode, in one place.

`phase_state` (std_msgs/Float64MultiArray) carries one whole sample of dpend_sim per
message. Its single layout dimension's label names the fields, comma-separated, so that a
reader checks what it reads instead of trusting an index. The recorder's CSV columns are
these fields in this order: the first eight are the original contract, and new fields are
only ever appended.
"""

import math

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

#: Topic name, relative so that it follows the node's namespace.
TOPIC = 'phase_state'

#: Field names in message order; each one's unit is in the README's table.
FIELDS = ('t', 'phi1', 'phi2', 'omega1', 'omega2', 'p1', 'p2', 'H',
          'episode', 'sample', 'm1', 'm2', 'l1', 'l2', 'g',
          'tau1', 'tau2', 'W', 'b1', 'b2', 'cf1', 'cf2', 'friction_velocity')
#: Fields that count things; the message carries them as float64 like the rest.
INTEGER_FIELDS = frozenset(('episode', 'sample'))
LABEL = ','.join(FIELDS)

#: History kept by the publisher: 2 s at 1 kHz, 20 s at the default 100 Hz. A reliable
#: reader that stalls for less still gets every sample resent, and a reader that joins
#: late (or matches slowly on a lossy network) still gets the run from sample 0.
DEPTH = 2000


def qos(depth=DEPTH):
    """
    Return the QoS of phase_state: reliable, transient local, keep the last ``depth``.

    Transient local makes the publisher keep its history for late-joining readers that
    ask for it, as the recorder does. Readers with the default QoS (volatile) still
    match; they get only what is published after they join.
    """
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def row(sample):
    """Return the values of a :class:`dpend_ros.simulation.Sample` in FIELDS order."""
    p = sample.params
    return ((sample.t,) + sample.state[:2] + sample.omega + sample.state[2:]
            + (sample.hamiltonian, float(sample.episode), float(sample.index),
               p.m1, p.m2, p.l1, p.l2, p.g)
            + sample.tau + (sample.work, p.b1, p.b2, p.cf1, p.cf2, p.friction_velocity))


def make_message():
    """Return a Float64MultiArray whose layout names FIELDS, to be filled by encode."""
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=LABEL, size=len(FIELDS), stride=len(FIELDS))]
    return msg


def encode(msg, sample):
    """Fill ``msg`` (from :func:`make_message`) with ``sample``; return it."""
    msg.data = row(sample)
    return msg


def decode(msg):
    """
    Return ``{field: value}`` of a phase_state message, integers for INTEGER_FIELDS.

    Fields beyond FIELDS (from a newer sim) are kept; any missing one is an error.

    :raises ValueError: naming what does not fit
    """
    fields = msg.layout.dim[0].label.split(',') if msg.layout.dim else []
    if len(fields) != len(msg.data):
        raise ValueError(f'the layout names {len(fields)} fields but the message has '
                         f'{len(msg.data)} values')
    missing = [f for f in FIELDS if f not in fields]
    if missing:
        raise ValueError(f"the layout lacks the field(s) {', '.join(missing)}")
    values = dict(zip(fields, msg.data))
    for name in INTEGER_FIELDS:
        if not math.isfinite(values[name]):
            raise ValueError(f'{name} is {values[name]!r}, not a count')
        values[name] = int(values[name])
    return values
