"""
The `phase_state` topic: its name, QoS and message encoding (the fields are core).

std_msgs/Float64MultiArray carries one whole sample of dpend_sim per message, with
:data:`dpend_ros.core.simulation.fields.PHASE_FIELDS` as its values. Its single layout dimension's
label names the fields, comma-separated, so that a reader checks what it reads instead
of trusting an index. A second dimension, of size 1, names the publisher in its label,
``source=NODE#RUN`` (NODE its fully qualified name, RUN a token of that run), so that a
reader follows one sim (:mod:`dpend_ros.ros.follow`) where rclpy cannot say who sent a
message.
"""

import functools
import os
import struct
import time
from typing import NamedTuple

from dpend_ros.core.simulation.fields import PHASE_FIELDS, PHASE_LABEL, phase_row, phase_values
from dpend_ros.ros import cdr
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

#: Topic name, relative so that it follows the node's namespace.
TOPIC = 'phase_state'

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


#: The label prefix of the dimension that names the publisher.
SOURCE_PREFIX = 'source='


def source_name(node):
    """Return the source of a publishing node's run: ``NODE#RUN``, new for each run."""
    return f'{node.get_fully_qualified_name()}#{os.getpid():x}.{time.time_ns():x}'


def make_message(source=''):
    """Return a Float64MultiArray whose layout names the fields (and ``source``)."""
    msg = Float64MultiArray()
    size = len(PHASE_FIELDS)
    msg.layout.dim = [MultiArrayDimension(label=PHASE_LABEL, size=size, stride=size)]
    set_source(msg, source)
    return msg


def set_source(msg, source):
    """Name ``source`` as the publisher of ``msg`` (none for an empty source)."""
    msg.layout.dim = msg.layout.dim[:1]
    if source:
        msg.layout.dim.append(MultiArrayDimension(label=SOURCE_PREFIX + source, size=1,
                                                  stride=1))


def source_of(msg):
    """Return the source that ``msg`` names, or '' (a publisher that names none)."""
    for dim in msg.layout.dim[1:]:
        if dim.label.startswith(SOURCE_PREFIX):
            return dim.label[len(SOURCE_PREFIX):]
    return ''


def encode(msg, sample):
    """Fill ``msg`` (from :func:`make_message`) with ``sample``; return it."""
    msg.data = phase_row(sample)
    return msg


class RawEncoder:
    """
    phase_state messages of one source as their bytes, for ``Publisher.publish(bytes)``.

    The bytes of :func:`encode`'s message, made without rclpy's conversion of it at each
    publish (:class:`dpend_ros.ros.cdr.Splice`): a third of the cost of a sample.
    """

    def __init__(self, source=''):
        self._splice = cdr.Splice(make_message(source),
                                  [(cdr.setter('data'), f'{len(PHASE_FIELDS)}d')])

    def encode(self, sample):
        """Return the serialized message of ``sample`` (bytes)."""
        return self._splice.encode(phase_row(sample))


def decode(msg):
    """
    Return ``{field: value}`` of a phase_state message (see core.fields.phase_values).

    :raises ValueError: naming what does not fit
    """
    return phase_values(_names(msg.layout.dim[0].label) if msg.layout.dim else (), msg.data)


def decode_bytes(data):
    """
    Return ``({field: value}, source)`` of a phase_state message's serialized bytes.

    The values are :func:`decode`'s and the source :func:`source_of`'s, read straight
    from the bytes (:class:`dpend_ros.ros.cdr.Reader`): about half the cost of having
    rclpy make the message and decoding that, for a reader at 1 kHz (the recorder).

    :raises ValueError: naming what does not fit, bytes of another type among it

    A sim's every message has the same bytes before its doubles (the layout, their
    count): those are read once, and a message after that with the same bytes there is
    one ``struct`` unpack of its doubles.
    """
    layout = _remembered(data)
    if layout is not None:
        return phase_values(layout.names, layout.unpack(data, layout.start)), layout.source
    reader = cdr.Reader(data)
    dims, _offset = reader.multi_array_layout()
    values = reader.doubles()
    labels = [label for label, _size, _stride in dims]
    source = ''
    for label in labels[1:]:
        if label.startswith(SOURCE_PREFIX):
            source = label[len(SOURCE_PREFIX):]
            break
    names = _names(labels[0]) if labels else ()
    decoded = phase_values(names, values)
    if values and data[1] == 1:  # little endian, as the unpack reads
        start = reader.tell() - 8 * len(values)
        if len(_layouts) >= MAX_LAYOUTS:
            _layouts.clear()
        _layouts[len(data)] = _Layout(
            start, bytes(data[:start]), struct.Struct(f'<{len(values)}d').unpack_from, names,
            source, names == PHASE_FIELDS)
    return decoded, source


class _Layout(NamedTuple):
    """What :func:`decode_bytes` remembers of a sim's messages of one length."""

    start: int  #: where the doubles start
    prefix: bytes  #: the bytes before them
    unpack: object  #: ``unpack(data, start)`` of the doubles
    names: tuple  #: the fields' names, in order
    source: str
    canonical: bool  #: whether the names are PHASE_FIELDS in their order


#: Layouts remembered by :func:`decode_bytes`, by message length: a few sims' worth.
MAX_LAYOUTS = 8
#: length: :class:`_Layout`
_layouts = {}


def _remembered(data):
    """Return the :class:`_Layout` that ``data`` has, if one is remembered, else None."""
    layout = _layouts.get(len(data))
    if layout is not None and data[:layout.start] == layout.prefix:
        return layout
    return None


def decode_row(data):
    """
    Return ``(row, source)`` of a phase_state message's serialized bytes.

    ``row`` is the sample's values in :data:`PHASE_FIELDS` order, a tuple: for a reader
    that wants a few fields of each sample at 100 Hz, cold (the view), for which the dict
    of :func:`decode_bytes` was most of a sample's cost. A message in the sim's own layout
    is one unpack; one in another (an older or a newer sim's) is read as decode_bytes
    reads it. The values are floats as sent, the counts (episode, sample) too: unlike
    decode_bytes's, they are not checked to be finite, which is the caller's to do.

    :raises ValueError: as :func:`decode_bytes`, for what the layout does not fit
    """
    layout = _remembered(data)
    if layout is not None and layout.canonical:
        return layout.unpack(data, layout.start), layout.source
    values, source = decode_bytes(data)
    return tuple(float(values[name]) for name in PHASE_FIELDS), source


@functools.lru_cache(maxsize=16)
def _names(label):
    # One sim's every message has the same label.
    return tuple(label.split(','))
