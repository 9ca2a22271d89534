"""Bags read back by two independent readers: mcap with mcap-ros2-support, and rosbags."""

import os
import struct

from dpend_ros.core.simulation import fields


def mcap_file(bag):
    """Return the one .mcap file of a bag directory."""
    names = [n for n in os.listdir(bag) if n.endswith('.mcap')]
    assert len(names) == 1, names
    return os.path.join(bag, names[0])


def read_with_mcap(bag):
    """
    Return [(topic, decoded message, log_time ns, raw bytes)] with the mcap library.

    The records are read one after the other (its NonSeekingReader), which needs no
    summary: a bag cut off by SIGKILL reads to its last complete chunk, where the reader
    stops on the truncated tail.
    """
    from mcap.exceptions import McapError
    from mcap.reader import NonSeekingReader
    from mcap_ros2.decoder import DecoderFactory
    out = []
    with open(mcap_file(bag), 'rb') as f:
        reader = NonSeekingReader(f, decoder_factories=[DecoderFactory()])
        try:
            for schema, channel, message, decoded in reader.iter_decoded_messages(
                    log_time_order=False):
                assert schema.encoding == 'ros2msg' and channel.message_encoding == 'cdr'
                out.append((channel.topic, decoded, message.log_time, message.data))
        except (McapError, EOFError, ValueError, struct.error) as error:
            # A chunk cut short: by SIGKILL, or by a full disk.
            out.append(('<truncated>', str(error), None, None))
    return out


def read_with_rosbags(bag):
    """Return {topic: [(decoded message, log_time ns, raw bytes)]} and the connections."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import get_typestore, Stores
    store = get_typestore(Stores.ROS2_JAZZY)
    out = {}
    with Reader(bag) as reader:
        connections = {c.topic: c for c in reader.connections}
        for connection, stamp, raw in reader.messages():
            out.setdefault(connection.topic, []).append(
                (store.deserialize_cdr(raw, connection.msgtype), stamp, raw))
    return out, connections


def phase_rows_of(messages):
    """Return the {field: value} rows of decoded phase_state messages (either reader's)."""
    rows = []
    for msg in messages:
        names = msg.layout.dim[0].label.split(',')
        rows.append(fields.phase_values(names, list(msg.data)))
    return rows
