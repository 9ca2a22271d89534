"""The installed `replay`: a recorded bag played back with no sim running, message for message."""

import signal
import time

from bags import read_with_mcap
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from sim_helpers import phase_rows, rows_in, set_parameters, sim_args, wait_until
from std_msgs.msg import Float64, Float64MultiArray
from test_recorder import read_csv
from test_recorder_bag import recorder, topic
from test_recorder_faults import last_index
from visualization_msgs.msg import MarkerArray

from dpend_ros.ros.topics import phase_state  # noqa: I100


def record(ros, launch, namespace, tmp_path, samples=300):
    """Record ``samples`` of a sim as both CSV and bag; stop the sim; return both paths."""
    seen = ros.subscribe(Float64MultiArray, f'{namespace}/phase_state')
    sim = launch('sim', *sim_args(namespace, publish_rate=200.0))
    rec = recorder(launch, namespace, tmp_path / 'run.csv', 'format:=both')
    # Stopped before it writes, a recorder still starting up holds nothing (seen in CI).
    wait_until(lambda: rows_in(tmp_path / 'run.csv') > 0, what='the recorder writing',
               alive=[rec, sim])
    wait_until(lambda: last_index(seen) >= samples, what=f'{samples} samples')
    assert rec.stop(signal.SIGINT) == 0
    assert sim.stop() == 0
    ros.unsubscribe(seen)
    return tmp_path / 'run.csv', tmp_path / 'run'


def named(raw, node):
    """Return phase_state bytes with their source checked to be ``node``'s, then dropped."""
    msg = deserialize_message(raw, Float64MultiArray)
    labels = [d.label for d in msg.layout.dim]
    assert len(labels) == 2 and labels[1].startswith('source=' + node + '#'), labels
    msg.layout.dim = msg.layout.dim[:1]
    return serialize_message(msg)


class RawCollector:
    """Raw messages of one topic, in order."""

    def __init__(self):
        self.data = []

    def __call__(self, data):
        self.data.append(bytes(data))


def test_a_replay_publishes_every_recorded_message_as_it_was(
        ros, launch, namespace, tmp_path):
    _csv, bag = record(ros, launch, namespace, tmp_path)
    recorded = {}
    for name, _msg, _stamp, raw in read_with_mcap(bag):
        recorded.setdefault(name, []).append(raw)
    # Started paused, as `ros2 bag play --start-paused`: the readers match first, raw and
    # reliable, as the recorder read them.
    replay_ns = namespace + '_replay'
    player = launch('replay', str(bag), '--rate', '4', '--ros-args', '-r',
                    f'__ns:={replay_ns}', '-p', 'paused:=true')
    collectors, subscriptions = {}, []
    for name, kind in (('joint_states', JointState), ('phase_state', Float64MultiArray),
                       ('hamiltonian', Float64)):
        collectors[name] = RawCollector()
        subscriptions.append(ros.node.create_subscription(
            kind, f'{replay_ns}/{name}', collectors[name], 5000, raw=True))
    markers = ros.subscribe(MarkerArray, f'{replay_ns}/markers')
    wait_until(lambda: all(s.get_publisher_count() for s in subscriptions),
               what='the replay to be matched')
    result, = set_parameters(ros, f'{replay_ns}/dpend_replay', paused=False)
    assert result.successful
    wait_until(lambda: player.popen.poll() is not None, timeout=60, what='the end of the bag')
    assert player.popen.returncode == 0, player.output()
    assert 'replayed' in player.output()
    for name, collector in collectors.items():
        expected = recorded[topic(namespace, name)]
        wait_until(lambda: len(collector.data) >= len(expected), what=f'all of {name}')
        if name == 'phase_state':
            # The same samples, the replay named as their source (not the recorded sim).
            expected = [named(raw, f'{namespace}/dpend_sim') for raw in expected]
            collector.data = [named(raw, f'{replay_ns}/dpend_replay') for raw in
                              collector.data]
        assert collector.data == expected, f"{name}: every message out is the bag's in"
    assert markers.snapshot(), 'markers drawn from phase_state'


def test_a_csv_replays_as_the_sim_published_it_with_clock(ros, launch, namespace, tmp_path):
    csv_path, _bag = record(ros, launch, namespace, tmp_path, samples=100)
    _header, rows = read_csv(csv_path)
    phases = ros.subscribe(Float64MultiArray, f'{namespace}/phase_state', qos=phase_state.qos())
    clock = ros.subscribe(Clock, '/clock')
    player = launch('replay', str(csv_path), '--rate', '5', '--ros-args', '-r',
                    f'__ns:={namespace}', '-p', 'paused:=true')
    wait_until(lambda: ros.node.count_publishers(f'{namespace}/phase_state')
               and ros.node.count_publishers('/clock'), what='the replay to be seen',
               alive=[player])
    result, = set_parameters(ros, f'{namespace}/dpend_replay', paused=False)
    assert result.successful
    wait_until(lambda: player.popen.poll() is not None, timeout=60, what='the end of the CSV')
    assert player.popen.returncode == 0, player.output()
    replayed = phase_rows(phases.wait_for(len(rows)))
    assert [{k: float(v) for k, v in r.items()} for r in replayed] == rows
    stamps = [m.clock.sec + m.clock.nanosec * 1e-9 for m in clock.snapshot()]
    assert stamps and stamps == sorted(stamps) and abs(stamps[-1] - rows[-1]['t']) < 1e-9


def test_pause_holds_the_replay_and_a_bad_run_is_named(ros, launch, namespace, tmp_path):
    _csv, bag = record(ros, launch, namespace, tmp_path, samples=100)
    phases = ros.subscribe(Float64MultiArray, f'{namespace}_p/phase_state')
    player = launch('replay', str(bag), '--rate', '0.5', '--loop', '--ros-args', '-r',
                    f'__ns:={namespace}_p')
    phases.wait_for(10)
    result, = set_parameters(ros, f'{namespace}_p/dpend_replay', paused=True)
    assert result.successful
    # Held: no message for 0.5 s, where the replay sends 100 a second (200 Hz at 0.5).
    last = [len(phases.snapshot()), time.monotonic()]

    def held():
        count = len(phases.snapshot())
        if count != last[0]:
            last[:] = [count, time.monotonic()]
        return time.monotonic() - last[1] > 0.5
    wait_until(held, what='the replay to hold')
    count = len(phases.snapshot())
    result, = set_parameters(ros, f'{namespace}_p/dpend_replay', paused=False)
    wait_until(lambda: len(phases.snapshot()) > count + 5, what='the replay to go on')
    assert player.stop() == 0
    for args, message in (((str(tmp_path / 'nothing'),), 'does not exist'),
                          ((str(tmp_path / 'run.csv'), '--start', '1e6'), 'past the end')):
        bad = launch('replay', *args)
        assert bad.popen.wait(30) != 0
        assert message in bad.output() and 'Traceback' not in bad.output(), bad.output()
