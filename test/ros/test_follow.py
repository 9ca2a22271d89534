"""One timeline per file and one /clock: a replay and second sims beside a running recorder."""

import csv
import re
import signal

from bags import phase_rows_of, read_with_rosbags
from sim_helpers import sim_args, wait_until
from std_msgs.msg import Float64MultiArray
from test_recorder import read_csv, wait_for_rows
from test_recorder_bag import recorder, topic

from dpend_ros.core.simulation import fields  # noqa: I100
from dpend_ros.ros.follow import SILENCE, SourceFollower, WriterFollower  # noqa: I100
from recordings import recorded_rows  # noqa: I100


def warnings_about(out, what):
    return [line for line in out.splitlines() if '[WARN]' in line and what in line]


def write_csv(path, rows):
    with open(path, 'w', newline='') as f:
        writer = csv.writer(f, lineterminator='\n')
        writer.writerow(fields.PHASE_FIELDS)
        writer.writerows([r[c] for c in fields.PHASE_FIELDS] for r in rows)


def test_the_source_follower_keeps_one_run_and_tells_a_restart_from_an_intruder():
    publishers = {'/a/dpend_sim': 1}
    follower = SourceFollower(lambda node: publishers.get(node, 0))
    follow, restart, foreign = SourceFollower.FOLLOW, SourceFollower.RESTART, \
        SourceFollower.FOREIGN
    assert follower.take('/a/dpend_sim#1', 0.0) == follow
    assert follower.take('/a/dpend_replay#7', 0.1) == foreign
    assert follower.is_new_intruder('/a/dpend_replay#7')
    assert follower.take('/a/dpend_replay#7', 0.2) == foreign
    assert not follower.is_new_intruder('/a/dpend_replay#7')
    # A second sim of the same name while the first is on the graph and talking: foreign.
    publishers['/a/dpend_sim'] = 2
    assert follower.take('/a/dpend_sim#2', 0.3) == foreign
    assert follower.take('/a/dpend_sim#1', 0.4) == follow
    # The first falls silent (killed, its endpoint still on the graph): a new run of it is
    # a restart, and then the old run is the intruder should it speak again.
    assert follower.take('/a/dpend_sim#3', 0.5 + SILENCE) == restart
    assert follower.node == '/a/dpend_sim' and follower.source == '/a/dpend_sim#3'
    assert follower.take('/a/dpend_sim#1', 0.55 + SILENCE) == foreign
    assert follower.take('/a/dpend_sim#2', 0.6 + SILENCE) == foreign
    assert follower.dropped == {'/a/dpend_replay': 2, '/a/dpend_sim': 3}
    # Alone on the graph, a new run is a restart at once.
    publishers['/a/dpend_sim'] = 1
    assert follower.take('/a/dpend_sim#4', 0.7 + SILENCE) == restart
    # A lagging reader (not silent by its own clock, the dead run still on the graph):
    # a run begun after the followed one's last message was sent is a restart.
    publishers['/a/dpend_sim'] = 2
    lagging = SourceFollower(lambda node: publishers.get(node, 0))
    assert lagging.take('/a/dpend_sim#1f.' + format(10 * 10 ** 9, 'x'), 5.0, 12.0) == follow
    assert lagging.take('/a/dpend_sim#2a.' + format(13 * 10 ** 9, 'x'), 5.01, 13.5) == restart
    assert lagging.take('/a/dpend_sim#3b.' + format(11 * 10 ** 9, 'x'), 5.02, 13.6) == foreign


def test_the_writer_follower_keeps_one_publishers_numbers():
    publishers = [1]
    follower = WriterFollower(lambda: publishers[0])
    assert [follower.keep(n, 0.0) for n in (5, 6, 9)] == [True, True, True]  # alone: a gap
    publishers[0] = 2
    # Two on the graph: the followed one's next number only, the other's dropped.
    kept = [follower.keep(n, 1.0 + 0.01 * i) for i, n in enumerate((1, 10, 2, 11, 3, 12))]
    assert kept == [False, True, False, True, False, True] and follower.dropped == 3
    publishers[0] = 1
    assert follower.keep(1, 2.0), 'alone again: a restart of the publisher'


def test_a_replay_and_a_second_sim_leave_the_recorder_one_timeline_and_one_warning(
        ros, launch, namespace, tmp_path):
    # An old run to replay: 3 s at 100 Hz, its times and samples from 0 again.
    old = tmp_path / 'old.csv'
    write_csv(old, recorded_rows((2.0, 1.0, 0.0, 0.0), 10, 3000))
    seen = ros.subscribe(Float64MultiArray, f'{namespace}/phase_state')
    launch('sim', *sim_args(namespace))
    seen.wait_for(20)
    path = tmp_path / 'run.csv'
    rec = recorder(launch, namespace, path, 'format:=both', 'flush_period:=0.1')
    wait_for_rows(path, 50)
    # Without --force the replay refuses, naming the live sim and the remedy.
    refused = launch('replay', str(old), '--ros-args', '-r', f'__ns:={namespace}')
    code = refused.popen.wait(30)
    out = refused.output()
    assert code == 1, out
    assert f'{namespace}/dpend_sim' in out and '--force' in out and '__ns:=' in out, out
    assert 'Traceback' not in out, out
    # Forced, the replay publishes on the sim's own topics; a second sim joins too. It
    # loops: its 3 s could end before a loaded machine's recorder matched it.
    launch('replay', str(old), '--force', '--loop', '--ros-args', '-r', f'__ns:={namespace}')
    launch('sim', *sim_args(namespace), '-r', '__node:=dpend_sim2')
    wait_until(lambda: len(warnings_about(rec.output(), 'publishes phase_state too')) >= 2,
               what='the recorder to name both intruders')
    wait_for_rows(path, 100)
    assert rec.stop(signal.SIGINT) == 0
    out = rec.output()
    intruders = warnings_about(out, 'publishes phase_state too')
    assert len(intruders) == 2, intruders
    assert any(f'{namespace}/dpend_replay publishes' in w for w in intruders), intruders
    assert any(f'{namespace}/dpend_sim2 publishes' in w for w in intruders), intruders
    assert not warnings_about(out, 'restarted') and not warnings_about(out, 'missed'), out
    assert re.search(r'messages of .*dpend_replay.* dropped', out), out
    _header, rows = read_csv(path)
    samples = [r['sample'] for r in rows]
    assert samples == list(range(len(rows))), 'one timeline: every sample once, in order'
    times = [r['t'] for r in rows]
    assert all(b > a for a, b in zip(times, times[1:]))
    # The bag: phase_state is the CSV row for row; the sim's other topics one timeline.
    messages, _connections = read_with_rosbags(tmp_path / 'run')
    bag_rows = phase_rows_of(m for m, _s, _r in messages[topic(namespace, 'phase_state')])
    assert [r['sample'] for r in bag_rows] == samples
    stamps = [m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec
              for m, _s, _r in messages[topic(namespace, 'joint_states')]]
    assert stamps and all(b > a for a, b in zip(stamps, stamps[1:])), 'joint_states: one run'
