"""
Recordings opened for a replay: a rosbag2 bag (a directory or an .mcap file) or a CSV.

:func:`open_run` returns a :class:`Run`: its topics (recorded name, type, offered QoS)
and its messages as serialized bytes in log-time order, read with the `mcap` library.
A recorder CSV becomes the phase_state, joint_states and hamiltonian messages that the
sim published for its rows, timed by their simulated time.
"""

from dataclasses import dataclass
import os
import re

from dpend_ros.core.simulation.fields import PHASE_FIELDS, PHASE_LABEL
from dpend_ros.ros.bag import BagError
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension


@dataclass
class Topic:
    """A recorded topic: its name as recorded, ``pkg/msg/Type``, and its offered QoS."""

    name: str
    type_name: str
    qos: QoSProfile


@dataclass
class Run:
    """
    A recording: its topics, and (log time ns, topic name, data) in log-time order.

    The data are the serialized bytes of a bag, or the messages made from a CSV's rows.
    """

    path: str
    topics: dict
    messages: list

    @property
    def duration(self):
        """Return the recording's length (s), from its first message to its last."""
        if not self.messages:
            return 0.0
        return (self.messages[-1][0] - self.messages[0][0]) / 1e9


def _policy(text, key, default):
    match = re.search(rf'^\s*-?\s*{key}:\s*(\S+)', text, re.MULTILINE)
    return match.group(1) if match else default


def qos_of(text):
    """
    Return the QoSProfile of a channel's ``offered_qos_profiles`` YAML (its first profile).

    Only what a publisher needs is read: history, depth, reliability and durability.
    """
    history = _policy(text, 'history', 'keep_last')
    depth = int(_policy(text, 'depth', '10'))
    reliability = _policy(text, 'reliability', 'reliable')
    durability = _policy(text, 'durability', 'volatile')
    return QoSProfile(
        history=HistoryPolicy.KEEP_ALL if history == 'keep_all' else HistoryPolicy.KEEP_LAST,
        depth=max(1, depth),
        reliability=(ReliabilityPolicy.BEST_EFFORT if reliability == 'best_effort'
                     else ReliabilityPolicy.RELIABLE),
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if durability == 'transient_local'
                    else DurabilityPolicy.VOLATILE))


def _mcap_path(path):
    if os.path.isdir(path):
        names = sorted(n for n in os.listdir(path) if n.endswith('.mcap'))
        if not names:
            raise BagError(f'{path} holds no .mcap file: not a bag in MCAP')
        return [os.path.join(path, n) for n in names]
    return [path]


def _read_bag(path):
    from mcap.exceptions import McapError
    from mcap.reader import make_reader, NonSeekingReader
    topics, messages = {}, []
    for name in _mcap_path(path):
        with open(name, 'rb') as f:
            try:
                records = list(make_reader(f).iter_messages(log_time_order=True))
            except (McapError, EOFError, ValueError, KeyError, AssertionError):
                # No summary (a bag cut off by SIGKILL): read what is there, in order.
                f.seek(0)
                records = []
                try:
                    records.extend(NonSeekingReader(f).iter_messages(log_time_order=False))
                except (McapError, EOFError, ValueError):
                    pass  # the truncated tail; the messages are put in order below
        for schema, channel, message in records:
            if channel.topic not in topics:
                topics[channel.topic] = Topic(
                    channel.topic, schema.name if schema else '',
                    qos_of(channel.metadata.get('offered_qos_profiles', '')))
            messages.append((message.log_time, channel.topic, message.data))
    messages.sort(key=lambda m: m[0])
    return topics, messages


def _read_csv(path):
    import csv
    with open(path, newline='') as f:
        reader = csv.reader(f)
        header = next(reader, None)
        if header is None or header[:8] != list(PHASE_FIELDS[:8]):
            raise BagError(f'{path} is not a recorder CSV: its header is {header!r}')
        rows = []
        for line_number, line in enumerate(reader, start=2):
            try:
                rows.append(dict(zip(header, map(float, line))))
            except ValueError as error:
                raise BagError(f'{path}:{line_number}: {error}') from None
    missing = [f for f in PHASE_FIELDS if f not in header]
    if missing:
        raise BagError(f"{path} lacks the column(s) {', '.join(missing)}: record it with "
                       'the recorder of this version')
    from dpend_ros.ros.topics import phase_state
    topics = {
        'phase_state': Topic('phase_state', 'std_msgs/msg/Float64MultiArray',
                             phase_state.qos()),
        'joint_states': Topic('joint_states', 'sensor_msgs/msg/JointState',
                              QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                         durability=DurabilityPolicy.TRANSIENT_LOCAL)),
        'hamiltonian': Topic('hamiltonian', 'std_msgs/msg/Float64', QoSProfile(depth=10)),
    }
    messages = []
    size = len(PHASE_FIELDS)
    for row in rows:
        stamp = round(row['t'] * 1e9)
        phase = Float64MultiArray(data=[row[f] for f in PHASE_FIELDS])
        phase.layout.dim = [MultiArrayDimension(label=PHASE_LABEL, size=size, stride=size)]
        joints = JointState(position=[row['phi1_measured'], row['phi2_measured']],
                            velocity=[row['omega1_measured'], row['omega2_measured']],
                            effort=[row['tau1'], row['tau2']], name=['shoulder', 'elbow'])
        joints.header.stamp.sec, joints.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
        for name, msg in (('joint_states', joints), ('hamiltonian', Float64(data=row['H'])),
                          ('phase_state', phase)):
            messages.append((stamp, name, msg))  # published as messages, not bytes
    return topics, messages


def open_run(path):
    """
    Open the recording at ``path``: a bag directory, an .mcap file or a recorder CSV.

    :raises BagError: naming the path and what is wrong with it
    """
    if not os.path.exists(path):
        raise BagError(f'{path} does not exist')
    try:
        if path.endswith('.csv') and os.path.isfile(path):
            topics, messages = _read_csv(path)
        else:
            topics, messages = _read_bag(path)
    except OSError as error:
        raise BagError(f'cannot read {path}: {error.strerror}') from None
    except BagError:
        raise
    except Exception as error:  # the mcap library's own errors name the problem
        raise BagError(f'cannot read {path} as a bag: {error}') from None
    if not messages:
        raise BagError(f'{path} holds no messages')
    return Run(os.path.abspath(path), topics, messages)
