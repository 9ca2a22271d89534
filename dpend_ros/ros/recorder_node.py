"""The dpend_recorder node: the sim's phase-space samples, one CSV row each, none lost."""

import csv
from datetime import datetime
import io
import os
import time

from dpend_ros.core.fields import PHASE_FIELDS
from dpend_ros.ros import node
from dpend_ros.ros.node import declare_all, descriptor, StartupError
from dpend_ros.ros.topics import phase_state
from rclpy.executors import SingleThreadedExecutor
from std_msgs.msg import Float64MultiArray

NODE_NAME = 'dpend_recorder'

#: The CSV header: the phase_state fields, in their order. The first eight are the
#: original contract; later fields are only ever appended.
COLUMNS = PHASE_FIELDS
#: Buffered rows are written in one os.write once they pass this size (bytes), so that
#: even a hard kill leaves the file ending on a complete line.
WRITE_CHUNK = 1 << 16
#: After SIGINT or SIGTERM, keep taking samples this long (s) so that those already on
#: their way from the sim reach the file too.
DRAIN_TIME = 0.2

IF_EXISTS = ('error', 'overwrite', 'append')

PARAMETERS = {
    'output_path': ('', descriptor(
        'CSV file to write; empty for dpend_YYYY_MM_DD-HH_MM_SS.csv in the working directory',
        read_only=True)),
    'if_exists': ('error', descriptor(
        'What to do when output_path exists: error (never truncate), overwrite or append',
        read_only=True, additional='one of: ' + ', '.join(IF_EXISTS))),
    'topic': (phase_state.TOPIC, descriptor(
        'Full-state topic of dpend_sim (std_msgs/Float64MultiArray)', read_only=True)),
    'flush_period': (0.5, descriptor(
        'Wall time between writes to the OS, s; a hard kill loses at most this much',
        0.01, 10.0, read_only=True)),
    'queue_depth': (10000, descriptor(
        'Depth of the reliable subscription, samples (10 s at 1 kHz)', read_only=True)),
}


def default_path(now=None):
    """Return a rosbag2-style timestamped file name in the working directory."""
    stamp = (now or datetime.now()).strftime('%Y_%m_%d-%H_%M_%S')
    return os.path.abspath(f'dpend_{stamp}.csv')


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
        self.path = os.path.abspath(values['output_path'] or default_path())
        self._fd = open_output(self.path, values['if_exists'])
        self._buffer = io.StringIO()
        self._writer = csv.writer(self._buffer, lineterminator='\n')
        self._index = None
        self._first = None
        self._received = 0
        self._missing = 0
        self._rejected = 0
        self.failure = None
        self.stop_requested = False
        self._subscription = self.create_subscription(
            Float64MultiArray, values['topic'], self._on_sample, phase_state.qos(depth))
        self.create_timer(values['flush_period'], self.flush)
        self.get_logger().info(
            f'recording {self._subscription.topic_name} to {self.path}')

    def _on_sample(self, msg):
        if self.failure is not None:
            return
        try:
            sample = phase_state.decode(msg)
        except ValueError as error:
            self._rejected += 1
            self.get_logger().error(f'dropping a malformed phase_state message: {error}',
                                    throttle_duration_sec=5.0)
            return
        self._writer.writerow(sample[c] for c in COLUMNS)
        self._received += 1
        self._check_gap(sample['sample'])
        if self._buffer.tell() >= WRITE_CHUNK:
            self.flush()

    def _check_gap(self, index):
        if self._index is None:
            self._first = index
            self._missed_start(index, 'before this recorder matched the sim')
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
            f'had left the history that phase_state keeps (depth {phase_state.DEPTH}); '
            f'recording from sample {index}')

    def flush(self):
        """Write the buffered rows to the OS in one write, so only whole lines land."""
        data = self._buffer.getvalue()
        if not data or self.failure is not None:
            return
        self._buffer.seek(0)
        self._buffer.truncate()
        end = None
        try:
            end = os.lseek(self._fd, 0, os.SEEK_END)
            write_all(self._fd, data.encode())
        except OSError as error:
            self.failure = f'cannot write {self.path}: {error.strerror}'
            self.get_logger().error(self.failure)
            self.request_stop()
            # A full disk can take part of the chunk: cut back to the last whole line.
            if end is not None:
                try:
                    os.ftruncate(self._fd, end)
                except OSError:
                    pass  # nothing more can be done for the file; the error is reported

    def request_stop(self, *_signal_args):
        """Ask spin() to drain and stop; safe to call from a signal handler."""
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
        """Take the samples still arriving for DRAIN_TIME seconds."""
        deadline = time.monotonic() + DRAIN_TIME
        while self.failure is None and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=max(0.0, deadline - time.monotonic()))

    def exit_code(self):
        """Return 1 when the file could not be written (a full disk), else 0."""
        return 1 if self.failure else 0

    def destroy_node(self):
        self.flush()
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None
        first = f' from sample {self._first}' if self._first is not None else ''
        gaps = (f', {self._missing} missing (listed above)' if self._missing
                else ', no gaps' if self._first is not None else '')
        rejected = f', {self._rejected} malformed dropped' if self._rejected else ''
        self.get_logger().info(
            f'recorded {self._received} samples to {self.path}{first}{gaps}{rejected}')
        super().destroy_node()


def main(args=None):
    """Run dpend_recorder (``ros2 run dpend_ros recorder``)."""
    node.main(RecorderNode, NODE_NAME, args)


if __name__ == '__main__':
    main()
