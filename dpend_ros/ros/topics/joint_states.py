"""
The `joint_states` topic as dpend_sim publishes it: its name, QoS and bytes.

sensor_msgs/JointState, two joints: their positions (rad), velocities (rad/s) and
torques (N m) as docs/interfaces.md gives them, stamped with the simulated time. The
sim splices each message's bytes (:func:`splice`), and its readers that answer every
sample (a controller, the env over ROS) read them from their bytes (:func:`decode_bytes`):
rclpy's conversion of the message from C to Python at each take cost about 18 us, of a
lockstep period near 250 us (docs/control.md).
"""

import struct
from typing import NamedTuple

from dpend_ros.ros import cdr
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

#: Relative, so that it follows the namespace.
TOPIC = 'joint_states'
#: The sim's and its answering readers': reliable, transient local, depth 1. Published at
#: every sample whoever listens, a reader that joins late gets the current sample and
#: nothing older (a controller joining a sim that waits in lockstep gets the sample it is
#: to answer). The whole run, every sample, is phase_state's job.
QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                 durability=DurabilityPolicy.TRANSIENT_LOCAL)


def splice(names, frame_id):
    """
    Return the :class:`~dpend_ros.ros.cdr.Splice` of the sim's joint_states.

    ``encode((sec, nanosec), position, velocity, effort)``, two values each: the bytes
    that rclpy makes of that JointState, without its conversion at each publish.
    """
    msg = JointState()
    msg.name = list(names)
    msg.header.frame_id = frame_id
    return cdr.Splice(msg, [(_set_stamp, 'iI'), (cdr.setter('position'), '2d'),
                            (cdr.setter('velocity'), '2d'), (cdr.setter('effort'), '2d')])


def _set_stamp(msg, values):
    msg.header.stamp.sec, msg.header.stamp.nanosec = values


class Reading(NamedTuple):
    """A JointState's fields, as read from its bytes by :func:`decode_bytes`."""

    #: header.stamp: whole s and ns
    sec: int
    nanosec: int
    frame_id: str
    name: tuple
    #: rad, rad/s and N m, a float per joint
    position: tuple
    velocity: tuple
    effort: tuple

    @property
    def stamp(self):
        """header.stamp in s, as ``stamp.sec + stamp.nanosec * 1e-9``."""
        return self.sec + self.nanosec * 1e-9

    @property
    def stamp_ns(self):
        """header.stamp in whole ns."""
        return self.sec * 1_000_000_000 + self.nanosec


def decode_bytes(data):
    """
    Return the :class:`Reading` of a JointState's serialized bytes (any JointState).

    A sim's messages differ only in their stamp and their doubles: the bytes around them
    are read once, and each message after that of the same layout is one ``struct``
    unpack and a comparison of those bytes (:class:`_Layout`).

    :raises ValueError: naming what does not fit, bytes of another type among it
    """
    layout = _layouts.get(len(data))
    if layout is not None:
        reading = layout.read(data)
        if reading is not None:
            return reading
    reader = cdr.Reader(data)
    sec, nanosec, frame_id = reader.int32(), reader.uint32(), reader.string()
    name = tuple(reader.string() for _ in range(reader.uint32()))
    runs = []
    for _ in range(3):
        values = reader.doubles()
        runs.append((reader.tell() - 8 * len(values), values))
    if data[1] == 1:  # little endian, as the layout's unpack reads
        if len(_layouts) >= MAX_LAYOUTS:
            _layouts.clear()
        _layouts[len(data)] = _Layout(data, frame_id, name, runs, reader.tell())
    return Reading(sec, nanosec, frame_id, name, *(values for _at, values in runs))


#: Layouts remembered, by message length: a few publishers' worth.
MAX_LAYOUTS = 8
_layouts = {}


class _Layout:
    """
    Where a JointState's stamp and doubles lie in its bytes, and the bytes around them.

    A message whose bytes between the stamp and the doubles (frame_id, names, the
    sequences' lengths and their padding, up to ``end``, where the last field ends), and
    whose encapsulation, are those of the message that this layout was made of is read
    with one unpack; any other is not (:meth:`read`).
    """

    def __init__(self, data, frame_id, name, runs, end):
        fmt, at, self._fixed = ['<4siI'], 12, []
        self._runs = []  # (index of the first double in the unpacked values, count)
        index = 3
        for start, values in runs:
            if values:
                fmt.append(f'{start - at}s{len(values)}d')
                self._fixed.append((index, data[at:start]))
                self._runs.append((index + 1, len(values)))
                index += 1 + len(values)
                at = start + 8 * len(values)
            else:
                self._runs.append((0, 0))
        # What follows the last field is no field (rclpy's own bytes may end in unused
        # bytes): it is not compared.
        fmt.append(f'{end - at}s{len(data) - end}x')
        self._fixed.append((index, data[at:end]))
        self._fixed.append((0, data[:4]))
        self._struct = struct.Struct(''.join(fmt))
        self._size = len(data)
        self._labels = (frame_id, name)

    def read(self, data):
        """Return the :class:`Reading` of ``data``, or None when it is not of this layout."""
        if len(data) != self._size:
            return None
        values = self._struct.unpack(data)
        for index, fixed in self._fixed:
            if values[index] != fixed:
                return None
        return Reading(values[1], values[2], *self._labels,
                       *(values[first:first + count] for first, count in self._runs))
