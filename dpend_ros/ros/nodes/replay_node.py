"""
The dpend_replay node: a recorded run played back on its own topics, types and QoS.

``ros2 run dpend_ros replay RUN [--rate R] [--loop] [--start S]`` publishes every
message of RUN (a bag directory, an .mcap file, or a recorder CSV) as it was recorded:
the serialized bytes of a bag as they are, each topic with the type and the QoS its
publisher offered, at the recorded pace times ``rate``. The sim's topics are published
in the replay's namespace (``-r __ns:=/NAME``), /clock and /diagnostics where they were.
Without recorded /clock it publishes one from phase_state's simulated time, and without
recorded markers it draws them from phase_state, so that RViz and the web view show a
past run with no sim running.

Parameters: ``rate``, ``loop`` and ``paused`` apply at once (``ros2 param set
/dpend_replay paused true``); ``replay`` names the file, which the web view shows.
"""

import argparse
import os
import sys
import time

from dpend_ros.core import cli
from dpend_ros.core.simulation import fields
from dpend_ros.core.simulation.simulation import Sample
from dpend_ros.ros import node
from dpend_ros.ros.bag import BagError
from dpend_ros.ros.follow import endpoint_node
from dpend_ros.ros.node import declare_all, descriptor, StartupError
from dpend_ros.ros.runs import open_run
from dpend_ros.ros.topics import clock, effort, markers, phase_state, recorded
from rcl_interfaces.msg import SetParametersResult
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.serialization import deserialize_message
from std_msgs.msg import Float64MultiArray

NODE_NAME = 'dpend_replay'
#: Topics that keep their recorded absolute name; the sim's others follow the namespace.
ABSOLUTE = ('/clock', '/diagnostics')
#: Longest wait (s) between two looks at the parameters and services.
IDLE = 0.05
#: The least history depth of a replayed topic.
REPLAY_DEPTH = 100
#: Wall time (s) that the end of a replay waits for reliable readers to take the last.
ACK_TIMEOUT = 2.0
#: How long (s) the replay looks at the graph for a live run's publishers before it plays.
DISCOVERY = 3.0
#: How often (s) a playing replay looks at the graph for a live run's publishers.
WATCH_PERIOD = 0.5
#: The node name that the graph gives an endpoint whose node it does not know yet.
UNKNOWN = '_NODE_NAME_UNKNOWN_'

PARAMETERS = {
    'replay': ('', descriptor(
        'The recording played back: a bag directory, an .mcap file or a recorder CSV '
        '(the command line sets it)', read_only=True)),
    'rate': (1.0, descriptor(
        'Playback rate: recorded seconds per wall second (0.5 plays at half speed)',
        0.01, 100.0)),
    'loop': (False, descriptor('Play again from start_offset when the end is reached')),
    'start_offset': (0.0, descriptor(
        'Seconds into the recording to start from (and to loop back to)', 0.0, 1e9,
        read_only=True)),
    'paused': (False, descriptor(
        'Hold the replay where it is; resuming goes on from there, with no jump')),
    'force': (False, descriptor(
        "Play even where the sim's topics have a publisher already (a live sim): readers "
        'that follow one sim drop the replay', read_only=True)),
}


def publish_name(recorded_name):
    """Return the name to publish a recorded topic on: the sim's topics relative."""
    if recorded_name in ABSOLUTE:
        return recorded_name
    base = recorded_name.rsplit('/', 1)[-1]
    return base if base in recorded.TYPES else recorded_name


def sample_of(values):
    """Return a :class:`~dpend_ros.core.simulation.simulation.Sample` of a phase_state's values."""
    return Sample(values['t'], (values['phi1'], values['phi2'], values['p1'], values['p2']),
                  (values['omega1'], values['omega2']), values['H'], values['episode'],
                  values['sample'], fields.row_params(values))


class ReplayNode(node.DpendNode):
    """Plays a :class:`~dpend_ros.ros.runs.Run` back on its own topics."""

    EXECUTABLE = 'replay'
    PARAMETERS = PARAMETERS

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        values = declare_all(self, PARAMETERS)
        if not values['replay']:
            raise StartupError('no recording: ros2 run dpend_ros replay RUN')
        try:
            self.run = open_run(values['replay'])
        except BagError as error:
            raise StartupError(str(error)) from None
        self._rate = values['rate']
        self._loop = values['loop']
        self._paused = values['paused']
        self._start = values['start_offset']
        if self._start >= self.run.duration and self.run.duration > 0:
            raise StartupError(f'start_offset {self._start} s is past the end of the '
                               f'recording ({self.run.duration:.3f} s)')
        self._force = values['force']
        self.failure = False
        self._watched = time.monotonic()
        # The sim's own topics: effort_commands has other publishers by design (a view, a
        # controller), which a replay beside them does not collide with.
        relative = ({publish_name(n) for n in self.run.topics} | {phase_state.TOPIC}) - {
            effort.TOPIC}
        self._own_topics = [self.resolve_topic_name(n) for n in sorted(
            relative, key=lambda n: (n != phase_state.TOPIC, n)) if not n.startswith('/')]
        if not self._force:
            self._refuse_collision()
        self._outputs = {}
        for name, topic in self.run.topics.items():
            if name == clock.TOPIC:
                continue  # published through the one clock
            base = name.rsplit('/', 1)[-1]
            kind = recorded.TYPES.get(base, recorded.TYPES.get(name))
            if kind is None:
                self.get_logger().warning(f'skipping {name} ({topic.type_name}): not a '
                                          "topic of the sim's")
                continue
            qos = topic.qos
            # The recorded QoS, with a history of at least REPLAY_DEPTH, so that a reader
            # that lags behind a fast replay loses nothing (joint_states keeps 1).
            qos.depth = max(qos.depth, REPLAY_DEPTH)
            self._outputs[name] = self.create_publisher(kind[0], publish_name(name), qos)
        names = {n.rsplit('/', 1)[-1] for n in self.run.topics}
        self._phase = next((n for n in self.run.topics
                            if n.rsplit('/', 1)[-1] == phase_state.TOPIC), None)
        self._clock_recorded = clock.TOPIC in self.run.topics
        wants_clock = self._clock_recorded or self._phase is not None
        self._one_clock = clock.OneClock(self) if wants_clock else None
        self._source = phase_state.source_name(self)
        self._painter = markers.Painter() if markers.TOPIC not in names else None
        self._marker_pub = (self.create_publisher(markers.MarkerArray, markers.TOPIC,
                                                  markers.qos())
                            if self._painter is not None and self._phase else None)
        self._markers_sent = -1.0
        self.add_on_set_parameters_callback(self._validate)
        self.add_post_set_parameters_callback(self._apply)
        self.stop_requested = False
        self.published = 0
        self._first = self.run.messages[0][0]
        self._rewind()
        self.get_logger().info(
            f'replaying {self.run.path}: {len(self.run.messages)} messages on '
            f'{len(self._outputs)} topics, {self.run.duration:.3f} s, at rate '
            f'{self._rate:g}' + (', looping' if self._loop else ''))

    def _collision(self):
        """Return (topic, publisher info) of another node's publisher of the sim's topics."""
        me = (self.get_namespace(), self.get_name())
        named = None
        for name in self._own_topics:
            for info in self.get_publishers_info_by_topic(name):
                if (info.node_namespace, info.node_name) == me:
                    continue
                if named is None or named[1].node_name == UNKNOWN:
                    named = (name, info)
        return named

    @staticmethod
    def _collision_text(named):
        name, info = named
        owner = endpoint_node(info)
        return (f'{name} has a publisher already ({owner}): a replay there would mix two '
                'runs on its topics; replay in a namespace of its own (replay RUN '
                '--ros-args -r __ns:=/replay) or pass --force')

    def _refuse_collision(self):
        """Refuse to play where a live run publishes the sim's topics (StartupError)."""
        deadline = time.monotonic() + DISCOVERY
        while True:
            named = self._collision()
            now = time.monotonic()
            # A publisher's node is named on the graph a moment after its endpoint.
            if named and (named[1].node_name != UNKNOWN or now >= deadline + DISCOVERY):
                raise StartupError(self._collision_text(named))
            if named is None and now >= deadline:
                return
            time.sleep(0.05)

    def _watch_collision(self, now):
        """While playing, stop (exit 1) should a live run's publisher appear after all."""
        if self._force or now - self._watched < WATCH_PERIOD:
            return
        self._watched = now
        named = self._collision()
        if named and named[1].node_name != UNKNOWN:
            self.get_logger().error(self._collision_text(named))
            self.failure = True
            self.stop_requested = True

    def exit_code(self):
        """Return 1 when the replay stopped for a live run on its topics, else 0."""
        return 1 if self.failure else 0

    def _rewind(self):
        """Go to start_offset, counting wall time from now."""
        begin = self._first + round(self._start * 1e9)
        self._next = next((i for i, m in enumerate(self.run.messages) if m[0] >= begin),
                          len(self.run.messages))
        self._anchor(begin)

    def _anchor(self, recorded_ns):
        self._wall0 = time.monotonic()
        self._recorded0 = recorded_ns

    def _validate(self, parameters):
        for p in parameters:
            if p.name in ('replay', 'start_offset'):
                return SetParametersResult(successful=False, reason=f'{p.name} is read-only')
        return SetParametersResult(successful=True)

    def _apply(self, parameters):
        now_recorded = self._position()
        for p in parameters:
            if p.name == 'rate':
                self._rate = p.value
            elif p.name == 'loop':
                self._loop = p.value
            elif p.name == 'paused':
                self._paused = p.value
        # Rate and pause count from where the replay stands: no jump either way.
        self._anchor(now_recorded)

    def _position(self):
        """Return the recorded time (ns) due now."""
        if self._paused:
            return self._recorded0
        return self._recorded0 + round((time.monotonic() - self._wall0) * self._rate * 1e9)

    def _publish_due(self):
        """Publish every message due by now; return the wall seconds to the next one."""
        self._watch_collision(time.monotonic())
        if self._paused or self.stop_requested:
            return IDLE
        messages = self.run.messages
        due = self._position()
        while self._next < len(messages) and messages[self._next][0] <= due:
            stamp, name, data = messages[self._next]
            self._next += 1
            if name == self._phase:
                data = self._restamped(data)
            if name == clock.TOPIC:
                publisher = self._one_clock.check(time.monotonic())
            else:
                publisher = self._outputs.get(name)
            if publisher is None:
                continue
            publisher.publish(data)
            self.published += 1
            if name == self._phase:
                self._derived(data)
        if self._next >= len(messages):
            if not self._loop:
                self._wait_for_acks()
                self.get_logger().info(f'replayed {self.published} messages of '
                                       f'{self.run.path}')
                self.stop_requested = True
                return 0.0
            self._rewind()
            if self._painter is not None:
                self._painter.clear()
            return 0.0
        return max(0.0, (messages[self._next][0] - due) / 1e9 / self._rate)

    def _wait_for_acks(self):
        """Before exiting, let reliable readers take the last messages (2 s at most)."""
        deadline = time.monotonic() + ACK_TIMEOUT
        publishers = list(self._outputs.values()) + [
            p for p in (self._one_clock and self._one_clock.publisher, self._marker_pub)
            if p is not None]
        for publisher in publishers:
            left = max(0.0, deadline - time.monotonic())
            publisher.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9)))

    def _restamped(self, data):
        """Return a phase_state message (bytes or message) that names the replay."""
        if not isinstance(data, Float64MultiArray):
            try:
                data = deserialize_message(data, Float64MultiArray)
            except Exception:  # rclpy raises a bare RMWError for bytes of another type
                return data  # played as recorded; a reader drops what does not decode
        phase_state.set_source(data, self._source)
        return data

    def _derived(self, msg):
        """Publish /clock and the markers of a replayed phase_state sample (a message)."""
        derived_clock = self._one_clock is not None and not self._clock_recorded
        if not derived_clock and self._marker_pub is None:
            return
        if not isinstance(msg, Float64MultiArray):
            return  # bytes that did not decode
        try:
            values = phase_state.decode(msg)
        except ValueError:
            return
        sec, nanosec = divmod(round(values['t'] * 1e9), 1_000_000_000)
        publisher = self._one_clock.check(time.monotonic()) if derived_clock else None
        if publisher is not None:
            stamp = clock.TYPE()
            stamp.clock.sec, stamp.clock.nanosec = sec, nanosec
            publisher.publish(stamp)
        if self._marker_pub is not None:
            sample = sample_of(values)
            self._painter.add(sample)
            now = time.monotonic()
            if now - self._markers_sent >= 1.0 / markers.RATE:
                self._markers_sent = now
                self._marker_pub.publish(self._painter.paint(sample, sec, nanosec))

    def request_stop(self, *_signal_args):
        """Ask spin() to stop; safe to call from a signal handler."""
        self.stop_requested = True

    def signal_handler(self):
        """Return the SIGINT and SIGTERM handler: stop between two publishes."""
        return self.request_stop

    def spin(self):
        """Publish the run on time, serving parameters and services in between."""
        executor = SingleThreadedExecutor()
        executor.add_node(self)
        try:
            while not self.stop_requested:
                wait = self._publish_due()
                if self.stop_requested:
                    break
                executor.spin_once(timeout_sec=min(IDLE, wait))
        finally:
            executor.shutdown()


def make_parser():
    parser = argparse.ArgumentParser(
        prog='replay', description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('run', metavar='RUN',
                        help='a bag directory, an .mcap file or a recorder CSV')
    parser.add_argument('--rate', type=float, help='playback rate (default 1)')
    parser.add_argument('--loop', action='store_true', help='play again at the end')
    parser.add_argument('--start', type=float, metavar='S',
                        help='seconds into the recording to start from')
    parser.add_argument('--force', action='store_true',
                        help="play even where a live sim publishes the sim's topics")
    return parser


def main(args=None):
    """Run dpend_replay (``ros2 run dpend_ros replay RUN``)."""
    argv = list(sys.argv if args is None else args)
    own = cli.without_ros_args(argv[1:])
    options = make_parser().parse_args(own)
    if not os.path.exists(options.run):
        make_parser().error(f'{options.run} does not exist')
    overrides = [f'replay:={os.path.abspath(options.run)}']
    if options.rate is not None:
        overrides.append(f'rate:={float(options.rate)!r}')
    if options.loop:
        overrides.append('loop:=true')
    if options.start is not None:
        overrides.append(f'start_offset:={float(options.start)!r}')
    if options.force:
        overrides.append('force:=true')
    ros = argv[argv.index('--ros-args'):] if '--ros-args' in argv else []
    extra = ['--ros-args'] + [a for o in overrides for a in ('-p', o)]
    node.main(ReplayNode, NODE_NAME, [argv[0]] + ros + extra)


if __name__ == '__main__':
    main()
