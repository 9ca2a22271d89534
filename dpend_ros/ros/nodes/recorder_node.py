"""
The dpend_recorder node: the sim's samples, none lost, as a CSV and as a rosbag2 bag.

``format`` csv (the default) writes one CSV row per phase_state sample; bag writes a
rosbag2 bag in MCAP (:mod:`dpend_ros.ros.bag`) of the ``topics``, the serialized bytes
as they came; both writes the CSV at output_path and the bag beside it. The same rules
hold for both: phase_state from sample 0 (transient local), exact gap reporting, a clean
close on SIGINT and SIGTERM, one error and exit 1 on a full disk, an existing output
refused unless ``if_exists`` allows it, and at most ``flush_period`` lost to a SIGKILL.
It follows one sim (:mod:`dpend_ros.ros.follow`): a replay or a second sim on the same
topics is named once and its messages are dropped, never mixed in.
"""

import csv
from datetime import datetime
import functools
import io
import os
import time

from diagnostic_msgs.msg import DiagnosticArray
from dpend_ros.core.simulation.fields import PHASE_FIELDS
from dpend_ros.ros import bag, node
from dpend_ros.ros.bag import BagError, BagWriter
from dpend_ros.ros.follow import endpoint_node, node_of, SourceFollower, WriterFollower
from dpend_ros.ros.node import declare_all, descriptor, StartupError
from dpend_ros.ros.topics import diagnostics, effort, phase_state, recorded
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from std_msgs.msg import Float64MultiArray

NODE_NAME = 'dpend_recorder'

#: The CSV header: the phase_state fields, in their order. The first eight are the
#: original contract; later fields are only ever appended.
COLUMNS = PHASE_FIELDS
#: Buffered rows are written in one os.write once they pass this size (bytes), so that
#: even a hard kill leaves the file ending on a complete line.
WRITE_CHUNK = 1 << 16
#: After SIGINT or SIGTERM: every sample sent before it is taken (on a loaded machine the
#: recorder can lag by more than a second), for at least DRAIN_TIME s; the wait ends when
#: none came for DRAIN_QUIET s (the sim stopped too) and at DRAIN_LIMIT s in any case.
DRAIN_TIME = 0.2
DRAIN_QUIET = 1.0
DRAIN_LIMIT = 10.0
#: Wall time between takes of the readers' queues, s (node.PolledReaders): at 1 kHz a
#: poll takes 20 samples of each topic, for one wake of the executor instead of 20 each.
POLL_PERIOD = 0.02
#: s that a second reader of phase_state has to deliver its first sample (see
#: ``RecorderNode._start_probe``); the samples of the first are held meanwhile.
PROBE_WAIT = 10.0

IF_EXISTS = ('error', 'overwrite', 'append')
FORMATS = ('csv', 'bag', 'both')

PARAMETERS = {
    'output_path': ('', descriptor(
        'CSV file to write (the bag directory with format bag); empty for '
        'dpend_YYYY_MM_DD-HH_MM_SS.csv (or the directory of that name less .csv) in the '
        'working directory', read_only=True)),
    'format': ('csv', descriptor(
        'csv: the phase-space CSV at output_path; bag: a rosbag2 bag in MCAP, the '
        'directory output_path; both: the CSV at output_path and the bag beside it, the '
        'same name less .csv', read_only=True, additional='one of: ' + ', '.join(FORMATS))),
    'topics': (list(recorded.DEFAULT), descriptor(
        'Topics the bag records, relative names in the namespace; any of: '
        + ', '.join(recorded.TYPES), read_only=True)),
    'if_exists': ('error', descriptor(
        'What to do when output_path exists: error (never truncate), overwrite or append',
        read_only=True, additional='one of: ' + ', '.join(IF_EXISTS))),
    'topic': (phase_state.TOPIC, descriptor(
        'Full-state topic of dpend_sim (std_msgs/Float64MultiArray)', read_only=True)),
    'flush_period': (0.5, descriptor(
        'Wall time between writes to the OS, s; a hard kill loses at most this much',
        0.01, 10.0, read_only=True)),
    'queue_depth': (10000, descriptor(
        'Depth of each reliable subscription, messages (10 s at 1 kHz); its queue is '
        f'taken every {POLL_PERIOD} s, so it must hold at least that long', read_only=True)),
}


def default_path(now=None):
    """Return a rosbag2-style timestamped file name in the working directory."""
    stamp = (now or datetime.now()).strftime('%Y_%m_%d-%H_%M_%S')
    return os.path.abspath(f'dpend_{stamp}.csv')


def bag_path_of(path, fmt):
    """Return the bag directory for ``path`` (the output_path in force) and the format."""
    if fmt == 'both':
        return path[:-4] if path.endswith('.csv') else path + '_bag'
    return path[:-4] if path.endswith('.csv') and not os.path.exists(path) else path


def header_line():
    return ','.join(COLUMNS) + '\n'


def open_output(path, if_exists):
    """
    Open ``path`` for appending rows, following ``if_exists``, and return its fd.

    :raises StartupError: naming the path, for an existing file under 'error', a foreign
        or damaged file under 'append', or any OS error (missing directory, permission,
        full disk).
    """
    if if_exists not in IF_EXISTS:
        raise StartupError(f"if_exists must be one of {', '.join(IF_EXISTS)}, "
                           f'got {if_exists!r}')
    exists = os.path.exists(path)
    if exists and os.path.isdir(path):
        raise StartupError(f'output_path {path} is a directory')
    if exists and if_exists == 'error':
        raise StartupError(f'output_path {path} exists; refusing to overwrite it '
                           '(set if_exists to overwrite or append)')
    try:
        if exists and if_exists == 'append' and os.path.getsize(path) > 0:
            check_appendable(path)
            return os.open(path, os.O_WRONLY | os.O_APPEND)
        flags = os.O_WRONLY | os.O_CREAT | (os.O_TRUNC if if_exists == 'overwrite' else 0)
        fd = os.open(path, flags | (0 if exists else os.O_EXCL), 0o644)
        write_all(fd, header_line().encode())
        return fd
    except OSError as error:
        raise StartupError(f'cannot write {path}: {error.strerror}') from None


def check_appendable(path):
    with open(path, newline='') as f:
        first = f.readline()
        f.seek(0, os.SEEK_END)
        size = f.tell()
    if first != header_line():
        raise StartupError(f'cannot append to {path}: its header is not {header_line()!r}')
    with open(path, 'rb') as f:
        f.seek(size - 1)
        if f.read(1) != b'\n':
            raise StartupError(f'cannot append to {path}: its last line is incomplete')


def write_all(fd, data):
    view = memoryview(data)
    while view:
        written = os.write(fd, view)
        view = view[written:]


class RecorderNode(node.DpendNode):
    """Subscribes to the sim's phase_state and appends each sample to the CSV file."""

    EXECUTABLE = 'recorder'
    PARAMETERS = PARAMETERS

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        values = declare_all(self, PARAMETERS)
        depth = values['queue_depth']
        if depth < 1:
            raise StartupError(f'queue_depth must be >= 1, got {depth}')
        fmt = values['format']
        if fmt not in FORMATS:
            raise StartupError(f"format must be one of {', '.join(FORMATS)}, got {fmt!r}")
        topics = list(values['topics'])
        unknown = [t for t in topics if t not in recorded.TYPES]
        if unknown:
            raise StartupError(f"topics: no topic {', '.join(unknown)} to record; the "
                               f"sim's are {', '.join(recorded.TYPES)}")
        path = os.path.abspath(values['output_path'] or default_path())
        self.path = path if fmt != 'bag' else None
        self.bag_path = bag_path_of(path, fmt) if fmt != 'csv' else None
        if self.bag_path is not None and values['if_exists'] == 'append':
            raise StartupError('if_exists append is for a CSV; a bag is written whole (use '
                               'error or overwrite)')
        self._fd = None
        self._bag = None
        if self.bag_path is not None and values['if_exists'] != 'overwrite':
            self._recover(self.bag_path)
        if self.path is not None:
            self._fd = open_output(self.path, values['if_exists'])
        if self.bag_path is not None:
            try:
                self._bag = BagWriter(self.bag_path, values['if_exists'])
            except BagError as error:
                if self._fd is not None:
                    os.close(self._fd)
                raise StartupError(str(error)) from None
        self._buffer = io.StringIO()
        self._writer = csv.writer(self._buffer, lineterminator='\n')
        self._index = None
        self._first = None
        self._received = 0
        self._missing = 0
        self._rejected = 0
        self._follower = SourceFollower(self._count_phase_publishers)
        # The bag's other topics of the sim, each following one publisher; commands
        # come from anyone, and /diagnostics is told apart by its status names.
        self._writers = {}
        self.failure = None
        self.stop_requested = False
        self._stopped_at = None  # wall time (s) of the stop request
        # phase_state is taken raw and read from its bytes (phase_state.decode_bytes),
        # also for a CSV alone: at 1 kHz rclpy's conversion to a message was most of it.
        self._depth = depth
        # A second reader of phase_state, asking the history again (_start_probe); the
        # first reader's samples held meanwhile, as (sample, bag record) pairs.
        self._probe = None
        self._probed = False
        self._probe_first = self._probe_until = None
        self._held = []
        self._readers = node.PolledReaders(self, POLL_PERIOD)
        self._subscription = self._subscribe_phase(values['topic'])
        # The bag's subscriptions by topic name; phase_state's is the one above.
        self._bag_topics = {phase_state.TOPIC: self._subscription}
        self._phase_in_bag = self._bag is not None and (
            phase_state.TOPIC in topics or values['topic'] in topics)
        if self._bag is not None:
            self._subscribe_bag_topics(topics, values['topic'], depth)
        self.create_timer(values['flush_period'], self.flush)
        where = ' and '.join(p for p in (self.path, self.bag_path) if p)
        self.get_logger().info(f'recording {self._subscription.topic_name} to {where}')
        if self.bag_path is not None:
            # The one line a user looks for: where the bag is.
            self.get_logger().info(f'bag: {self.bag_path}')

    def _subscribe_phase(self, topic):
        """Return a new reader of phase_state, polled (_on_phase tells the readers apart)."""
        made = []
        made.append(self._readers.subscribe(
            Float64MultiArray, topic,
            lambda message, info: self._on_phase(made[0], message, info),
            phase_state.qos(self._depth), raw=True))
        return made[0]

    def _on_phase(self, subscription, message, info):
        """Route a phase_state message by its reader: the recording's, the probe's, or gone."""
        if subscription is self._subscription:
            self._on_sample(message, info)
        elif self._probe is not None and subscription is self._probe:
            self._on_probe(message, info)
        # else: a reader destroyed while the executor held a message of it

    def _start_probe(self, index):
        """
        Ask the history again with a second reader: the first got sample ``index`` first.

        Sample ``index`` > 0 came first although the history (:data:`phase_state.DEPTH`
        samples) may still hold sample 0: Fast DDS now and then leaves the head of the
        history undelivered to a late-joining reader (eProsima/Fast-DDS#3822). A second
        reader gets the history delivered anew; the first reader's samples are held
        until the second's first sample says which one records the run.
        """
        self._probed = True
        self._probe_first = index
        self._probe_until = time.monotonic() + PROBE_WAIT
        self._probe = self._subscribe_phase(self._subscription.topic_name)
        self.get_logger().info(
            f'sample {index} came first, within the history that phase_state keeps (depth '
            f'{phase_state.DEPTH}): asking for the history again with a second reader')

    def _on_probe(self, data, info):
        """Take the probe's first sample of the followed run: switch to it, or end it."""
        try:
            sample, source = phase_state.decode_bytes(data)
        except ValueError:
            return  # the recording's own reader counts and names the bad ones
        if source != self._follower.source:
            return
        index = sample['sample']
        if index >= self._probe_first:
            self._end_probe()
            return
        # The second reader got more of the run: it records it from here on.
        old, self._subscription = self._subscription, self._probe
        self._bag_topics[phase_state.TOPIC] = self._subscription
        self._probe, self._held = None, []
        self._readers.unsubscribe(old)
        self.get_logger().info(f'the second reader got the history from sample {index}')
        self._on_sample(data, info)

    def _end_probe(self):
        """End the probe: the first reader records the run, from the samples it held."""
        if self._probe is None:
            return
        probe, self._probe = self._probe, None
        self._readers.unsubscribe(probe)
        held, self._held = self._held, []
        for sample, record in held:
            self._accept(sample, record)

    def _recover(self, path):
        """Recover a bag cut off before its end at ``path`` (a crash of the last run)."""
        if not bag.needs_recovery(path):
            return
        try:
            count = bag.recover(path)
        except BagError as error:
            raise StartupError(str(error)) from None
        self.get_logger().warning(
            f'{path} was cut off before its end (the last recorder was killed, or its '
            f'disk filled): recovered it, {count} messages up to its last flush, so that '
            'every reader opens it')

    def _subscribe_bag_topics(self, topics, phase_topic, depth):
        """Subscribe raw to the bag's other topics, polled: reliable, the history deep."""
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                         reliability=ReliabilityPolicy.RELIABLE)
        for name in topics:
            if name == phase_state.TOPIC or name == phase_topic:
                continue
            kind, _type_name = recorded.TYPES[name]
            self._bag_topics[name] = self._readers.subscribe(
                kind, name, lambda data, info, name=name: self._record(name, data, info),
                qos, raw=True)

    def _count_phase_publishers(self, fqn):
        """Return the publishers of phase_state on the graph of node ``fqn``."""
        found = self.get_publishers_info_by_topic(self._subscription.topic_name)
        return sum(1 for i in found if endpoint_node(i) == fqn)

    def _is_followed(self, name, data, info):
        """Return True for a message of the followed sim on a topic beside phase_state."""
        if name == effort.TOPIC:
            return True
        if name == diagnostics.TOPIC:
            followed = self._follower.node
            try:
                statuses = deserialize_message(data, DiagnosticArray).status
            except Exception:  # rclpy raises a bare RMWError for bytes of another type
                return False
            return followed is not None and any(
                s.name.startswith(followed + ':') for s in statuses)
        sequence = info.get('publication_sequence_number')
        if sequence is None:
            return True
        follower = self._writers.get(name)
        if follower is None:
            topic = self._bag_topics[name].topic_name
            follower = self._writers[name] = WriterFollower(
                lambda: len(self.get_publishers_info_by_topic(topic)))
        return follower.keep(sequence, time.monotonic())

    def _record(self, name, data, info, followed=False):
        """Add one raw message to the bag, registering its topic at its first message."""
        if self.failure is not None:
            return
        if not followed and not self._is_followed(name, data, info):
            return
        subscription = self._bag_topics[name]
        full = subscription.topic_name
        try:
            if not self._bag.has_topic(full):
                # The QoS that the publisher offers, as rosbag2 records it.
                offered = [i.qos_profile for i in self.get_publishers_info_by_topic(full)]
                self._bag.add_topic(full, recorded.TYPES[name][1],
                                    offered[0] if offered else subscription.qos_profile)
            # Received as the middleware stamped it: a poll takes it up to POLL_PERIOD later.
            received = info.get('received_timestamp') or time.time_ns()
            self._bag.write(full, data, received, info['source_timestamp'])
        except BagError as error:
            self._fail(str(error))
        except OSError as error:  # a full chunk is written as it fills
            self._fail(f'cannot write {self.bag_path}: {error.strerror}')
            self._bag.abandon()

    def _on_sample(self, data, info):
        """Take a phase_state sample (bytes): to the CSV, the bag and the gap count."""
        if self.failure is not None:
            return
        try:
            sample, source = phase_state.decode_bytes(data)
        except ValueError as error:
            self._rejected += 1
            self.get_logger().error(f'dropping a malformed phase_state message: {error}',
                                    throttle_duration_sec=5.0)
            return
        sent = info['source_timestamp'] * 1e-9
        verdict = self._follower.take(source, time.monotonic(), sent)
        if verdict == SourceFollower.FOREIGN:
            if self._follower.is_new_intruder(source):
                self._warn_intruder(source)
            return
        if verdict == SourceFollower.RESTART:
            self._index = None  # what it lacks is told at its first sample (_check_gap)
            self._probed = False  # the new run's history may be asked again too
            self.get_logger().warning(
                f'phase_state comes from a new run of {self._follower.node}: the sim '
                'restarted')
        record = functools.partial(self._record, phase_state.TOPIC, data, info, True) \
            if self._phase_in_bag else None
        self._accept(sample, record)

    def _accept(self, sample, record):
        """Write one followed sample to the CSV and the bag, or hold it during a probe."""
        index = sample['sample']
        if self._probe is None and not self._probed and self._index is None \
                and 0 < index < phase_state.DEPTH and not self.stop_requested:
            self._start_probe(index)
        if self._probe is not None:
            self._held.append((sample, record))
            return
        if record is not None:
            record()
        if self._fd is not None:
            self._writer.writerow(sample[c] for c in COLUMNS)
        self._received += 1
        self._check_gap(index)
        if self._buffer.tell() >= WRITE_CHUNK:
            self.flush()

    def _warn_intruder(self, source):
        """Name a second publisher of phase_state once: its messages are dropped."""
        intruder = node_of(source) or 'a publisher that does not name itself'
        self.get_logger().warning(
            f'{intruder} publishes phase_state too: recording only {self._follower.node}, '
            f'dropping the messages of {intruder} (and of any second publisher of the '
            "sim's other topics) until it stops; a replay or a second sim belongs in a "
            'namespace of its own (-r __ns:=/NAME)')

    def _check_gap(self, index):
        if self._index is None and self._first is None:
            self._first = index
            self._missed_start(index, 'before this recorder matched the sim')
        elif self._index is None:
            self._missed_start(index, 'of the restarted sim')  # a new run's first
        elif index > self._index + 1:
            missed = index - self._index - 1
            self._missing += missed
            self.get_logger().warning(
                f'missed {missed} sample(s) between sample {self._index} and {index}: '
                f'could not get samples {self._index + 1} to {index - 1}')
        elif index <= self._index:
            self.get_logger().warning(
                f'sample index went from {self._index} to {index}: the sim restarted')
            self._missed_start(index, 'of the restarted sim')
        self._index = index

    def _missed_start(self, index, when):
        """Say which samples before ``index``, a run's first one recorded, it could not get."""
        if index == 0:
            return
        self._missing += index
        self.get_logger().warning(
            f'could not get samples 0 to {index - 1} ({index} sample(s)) {when}: they '
            f'were no longer in the history that phase_state keeps (depth '
            f'{phase_state.DEPTH}), or DDS did not deliver them; recording from sample '
            f'{index}')

    def flush(self):
        """Write the buffered rows (in one write: only whole lines land), and the bag's chunk."""
        if self._probe is not None and time.monotonic() >= self._probe_until:
            self._end_probe()
        if self._bag is not None and self.failure is None and not self._bag.closed:
            try:
                self._bag.flush()
            except OSError as error:
                self._fail(f'cannot write {self.bag_path}: {error.strerror}')
                self._bag.abandon()
        data = self._buffer.getvalue()
        if not data or self.failure is not None or self._fd is None:
            return
        self._buffer.seek(0)
        self._buffer.truncate()
        end = None
        try:
            end = os.lseek(self._fd, 0, os.SEEK_END)
            write_all(self._fd, data.encode())
        except OSError as error:
            self._fail(f'cannot write {self.path}: {error.strerror}')
            # A full disk can take part of the chunk: cut back to the last whole line.
            if end is not None:
                try:
                    os.ftruncate(self._fd, end)
                except OSError:
                    pass  # nothing more can be done for the file; the error is reported

    def _fail(self, failure):
        """Stop on the first write failure: one error, then exit 1."""
        self.failure = failure
        self.get_logger().error(failure)
        self.request_stop()

    def request_stop(self, *_signal_args):
        """Ask spin() to drain and stop; safe to call from a signal handler."""
        if self._stopped_at is None:
            self._stopped_at = time.time()  # the sim's source timestamps: this wall clock
        self.stop_requested = True

    def signal_handler(self):
        """
        Return the SIGINT and SIGTERM handler: a request to drain and stop.

        Not KeyboardInterrupt: raised inside the sample callback, it could lose the sample
        in hand, and rclpy's own handlers would shut the context down at once, losing the
        samples still queued. The request is seen between callbacks.
        """
        return self.request_stop

    def spin(self):
        """Take samples until a stop is asked for, then those still on their way."""
        # One executor for the whole run: rclpy.spin_once(node) would add and remove the
        # node on every call.
        executor = SingleThreadedExecutor()
        executor.add_node(self)
        try:
            while not self.stop_requested:
                executor.spin_once()
            self.drain(executor)
        finally:
            executor.shutdown()

    def drain(self, executor):
        """Take the samples sent before the stop (and those of the bag's other topics)."""
        self._end_probe()
        began = time.monotonic()
        quiet_since, received = began, self._received
        while self.failure is None:
            now = time.monotonic()
            if self._received != received:
                quiet_since, received = now, self._received
            sent = self._follower.last_sent
            caught_up = sent is None or sent >= self._stopped_at
            if (now - began >= DRAIN_TIME and caught_up) or now - began >= DRAIN_LIMIT \
                    or now - quiet_since >= DRAIN_QUIET:
                return
            executor.spin_once(timeout_sec=0.05)

    def exit_code(self):
        """Return 1 when the file could not be written (a full disk), else 0."""
        return 1 if self.failure else 0

    def destroy_node(self):
        self._end_probe()
        self.flush()
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None
        in_bag = ''
        if self._bag is not None and not self._bag.closed:
            try:
                self._bag.close()
            except OSError as error:
                self._fail(f'cannot write {self.bag_path}: {error.strerror}')
                self._bag.abandon()
        if self._bag is not None:
            in_bag = f' and {self._bag.message_count} messages to the bag {self.bag_path}'
        first = f' from sample {self._first}' if self._first is not None else ''
        gaps = (f', {self._missing} missing (listed above)' if self._missing
                else ', no gaps' if self._first is not None else '')
        rejected = f', {self._rejected} malformed dropped' if self._rejected else ''
        intruders = self._follower.dropped
        foreign = sum(intruders.values()) + sum(w.dropped for w in self._writers.values())
        if foreign:
            rejected += (f", {foreign} messages of {', '.join(sorted(intruders)) or 'others'}"
                         ' dropped')
        where = f' to {self.path}' if self.path else ''
        self.get_logger().info(
            f'recorded {self._received} samples{where}{in_bag}{first}{gaps}{rejected}')
        super().destroy_node()


def main(args=None):
    """Run dpend_recorder (``ros2 run dpend_ros recorder``)."""
    node.main(RecorderNode, NODE_NAME, args)


if __name__ == '__main__':
    main()
