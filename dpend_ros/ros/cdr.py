"""
A message's CDR bytes as rclpy serializes them, made by splicing numbers into fixed bytes.

rclpy's ``Publisher.publish(msg)`` converts the Python message to C and serializes it at
every call: for the sim's phase_state (36 doubles and a label) and joint_states that is
most of a publish (docs/benchmarks.md). ``Publisher.publish(data)`` with ``bytes`` sends
them as they are. A :class:`Splice` serializes a template message once, with rclpy, and
locates in its bytes the fields that change (runs of doubles, a stamp); each message
after that is one ``struct`` pack of the fixed bytes and the new numbers. The bytes are
rclpy's for the same values: test/ros/test_cdr.py checks them against
``rclpy.serialization.serialize_message``.

Taking a message converts it from C to Python the same way. A :class:`Reader` reads the
fields of a raw message's bytes in order instead, for the few types a 1 kHz reader needs
(the recorder's phase_state, a controller's joint_states, the sim's effort_commands);
test_cdr checks it against rclpy's deserializer.
"""

import functools
import struct

from rclpy.serialization import serialize_message

#: The first sentinel value of a slot of doubles; each value after it is the next double.
_DOUBLE_SENTINEL = 1.2345678901234567e-299
#: The first sentinel of a slot of 32-bit integers (``i`` or ``I``).
_INT_SENTINEL = 0x1A2B3C00


class Splice:
    """
    The CDR bytes of messages that differ from a template only in fixed-size slots.

    :param message: the template, filled in but for the slots; it is changed (the
        slots are set to sentinels), so pass one of its own
    :param slots: ``[(assign, fmt)]``: ``assign(message, values)`` sets one slot to the
        tuple ``values``, whose ``struct`` format (without byte order) is ``fmt``, such as
        ``'36d'`` for 36 doubles or ``'iI'`` for a stamp's sec and nanosec
    :raises ValueError: when a slot cannot be located, once, in the template's bytes
    """

    def __init__(self, message, slots):
        sentinels = []
        for k, (assign, fmt) in enumerate(slots):
            values = _sentinels(fmt, k)
            assign(message, values)
            sentinels.append(values)
        raw = serialize_message(message)
        # The encapsulation header's second byte: 1 for little-endian CDR.
        order = '<' if raw[1] & 1 else '>'
        found = []
        for k, (_assign, fmt) in enumerate(slots):
            packed = struct.pack(order + fmt, *sentinels[k])
            at = raw.find(packed)
            if at < 0 or raw.find(packed, at + 1) >= 0:
                raise ValueError(f'slot {k} ({fmt}) is not once in the serialized template')
            found.append((at, len(packed), k, fmt))
        found.sort()
        layout, fixed, cut = [order], [], 0
        self._order = []  # the slot of each position in the pack, in byte order
        for at, size, k, fmt in found:
            if at < cut:
                raise ValueError(f'slot {k} ({fmt}) overlaps another')
            layout.append(f'{at - cut}s{fmt}')
            fixed.append(raw[cut:at])
            self._order.append(k)
            cut = at + size
        layout.append(f'{len(raw) - cut}s')
        fixed.append(raw[cut:])
        self._fixed = fixed
        self._struct = struct.Struct(''.join(layout))
        # One pack call with the slots unpacked in byte order, made once, as namedtuple
        # makes its methods: a loop over the slots at each encode cost half the pack.
        parts = [f'fixed[{i}], *values[{k}]' for i, k in enumerate(self._order)]
        source = (f'def encode(*values):\n'
                  f'    return pack({", ".join(parts + [f"fixed[{len(fixed) - 1}]"])})\n')
        scope = {'pack': self._struct.pack, 'fixed': tuple(fixed)}
        exec(source, scope)  # noqa: S102 (the source is made here, of integers only)
        self._encode = scope['encode']

    def encode(self, *values):
        """
        Return the message's bytes with slot ``k`` set to ``values[k]`` (a tuple each).

        :raises struct.error: when a slot's values do not fit its format
        """
        return self._encode(*values)


def setter(name):
    """Return ``assign(message, values)`` for a slot that is the field ``name`` whole."""
    return lambda message, values: setattr(message, name, values)


def _sentinels(fmt, k):
    """Return distinct values for slot ``k`` of format ``fmt``, none of another slot's."""
    # One value per item of the format (its zeros tell doubles from integers), numbered
    # across the slots.
    zeros = struct.unpack('=' + fmt, bytes(struct.calcsize('=' + fmt)))
    return tuple(_DOUBLE_SENTINEL * (1.0 + (k * 1000 + i) / 4096.0) if isinstance(zero, float)
                 else _INT_SENTINEL + k * 1000 + i for i, zero in enumerate(zeros))


class Reader:
    """
    The fields of a message's CDR bytes (XCDR1, either byte order), read in their order.

    Each read aligns as CDR does, from the end of the 4-byte encapsulation header, and
    checks that the bytes hold what it reads.

    :param data: a serialized message, as a raw subscription takes it (``bytes``)
    :raises ValueError: naming the fault, here and at any read past the end
    """

    def __init__(self, data):
        if len(data) < 4 or data[0] != 0 or data[1] > 1:
            raise ValueError(f'not a CDR message: its header is {bytes(data[:4])!r}')
        self._data = data
        self._order = '<' if data[1] else '>'
        self._at = 4

    def _take(self, size, align):
        at = self._at + (-(self._at - 4)) % align
        if at + size > len(self._data):
            raise ValueError(f'the message ends at byte {len(self._data)}, within a field '
                             f'of {size} bytes at byte {at}')
        self._at = at + size
        return at

    def tell(self):
        """Return the offset (bytes from the start of ``data``) where the next read begins."""
        return self._at

    def uint32(self):
        """Return the next uint32."""
        return _UINT32[self._order].unpack_from(self._data, self._take(4, 4))[0]

    def int32(self):
        """Return the next int32."""
        return _INT32[self._order].unpack_from(self._data, self._take(4, 4))[0]

    def string(self):
        """Return the next text: UTF-8 and its terminating NUL, as CDR keeps a string."""
        size = self.uint32()
        if size == 0:
            return ''
        at = self._take(size, 1)
        text = self._data[at:at + size]
        if text[-1] != 0:
            raise ValueError(f'a string at byte {at} does not end in NUL')
        try:
            return text[:-1].decode('utf-8')
        except UnicodeDecodeError as error:
            raise ValueError(f'a string at byte {at} is not UTF-8: {error}') from None

    def multi_array_layout(self):
        """Return std_msgs/MultiArrayLayout next: ([(label, size, stride)], data_offset)."""
        dims = [(self.string(), self.uint32(), self.uint32()) for _ in range(self.uint32())]
        return dims, self.uint32()

    def doubles(self):
        """Return the next sequence of float64, as a tuple of floats."""
        count = self.uint32()
        if count == 0:
            return ()
        return _unpacker(self._order, f'{count}d').unpack_from(
            self._data, self._take(8 * count, 8))


_UINT32 = {order: struct.Struct(order + 'I') for order in '<>'}
_INT32 = {order: struct.Struct(order + 'i') for order in '<>'}


@functools.lru_cache(maxsize=64)
def _unpacker(order, fmt):
    return struct.Struct(order + fmt)
