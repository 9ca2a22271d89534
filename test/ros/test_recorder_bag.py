"""The recorder's rosbag2 bags, read back by mcap and by rosbags, against its own CSV."""

import os
import re
import shutil
import signal
import struct

from bags import mcap_file, phase_rows_of, read_with_mcap, read_with_rosbags
from mcap.reader import make_reader
from processes import run_tool
import pytest
from sim_helpers import rows_in, set_parameters, sim_args, wait_until
from std_msgs.msg import Float64MultiArray
from test_recorder import check_file_against_physics, read_csv, UNEQUAL, wait_for_rows
from test_recorder_faults import last_index
from view_helpers import start_view

TYPES = {'joint_states': 'sensor_msgs/msg/JointState',
         'phase_state': 'std_msgs/msg/Float64MultiArray',
         'hamiltonian': 'std_msgs/msg/Float64',
         'effort_commands': 'std_msgs/msg/Float64MultiArray',
         '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
         '/clock': 'rosgraph_msgs/msg/Clock'}


def recorder(launch, namespace, path, *params):
    args = ['--ros-args', '-r', f'__ns:={namespace}', '-p', f'output_path:={path}']
    for param in params:
        args += ['-p', param]
    return launch('recorder', *args)


def start_sim_late(ros, launch, namespace, after=100, **params):
    """Start the sim; return once sample ``after`` is out, so a recorder joins late."""
    seen = ros.subscribe(Float64MultiArray, f'{namespace}/phase_state')
    launch('sim', *sim_args(namespace, **UNEQUAL, **params))
    wait_until(lambda: last_index(seen) >= after, what=f'sample {after} of the run')
    return seen


def flushed(bag):
    """Return True once the recorder has flushed messages into the bag ``bag``."""
    try:
        text = (bag / 'metadata.yaml').read_text()
    except OSError:
        return False
    return re.search(r'^  message_count: [1-9]', text, re.MULTILINE) is not None


def flushed_samples(bag, name):
    """Return how many messages of ``name`` metadata.yaml says the bag holds (0 if none)."""
    try:
        text = (bag / 'metadata.yaml').read_text()
    except OSError:
        return 0
    found = re.search(rf'name: {re.escape(name)}\n(?:.*\n)*?      message_count: (\d+)', text)
    return int(found.group(1)) if found else 0


def topic(namespace, name):
    return name if name.startswith('/') else f'{namespace}/{name}'


def test_both_writes_a_bag_of_every_topic_that_is_the_csv_sample_for_sample(
        ros, launch, namespace, tmp_path):
    seen = start_sim_late(ros, launch, namespace, publish_clock='true')
    path = tmp_path / 'run.csv'
    rec = recorder(launch, namespace, path, 'format:=both')
    wait_for_rows(path, 200)
    command = ros.node.create_publisher(Float64MultiArray, f'{namespace}/effort_commands', 10)
    try:
        # The sim's subscription (reliable: no best-effort publisher has come) and the
        # recorder's.
        wait_until(lambda: command.get_subscription_count() >= 2, what='the sim and recorder')
        command.publish(Float64MultiArray(data=[1.5, -0.5]))
        wait_for_rows(path, 100)
    finally:
        ros.node.destroy_publisher(command)
    # Paused, the sim publishes no more: once the CSV has every sample published, every
    # message of the other topics has reached the recorder too, and the stop cuts none.
    result, = set_parameters(ros, f'{namespace}/dpend_sim', paused=True)
    assert result.successful
    wait_until(lambda: rows_in(path) >= last_index(seen) + 1, what='every sample in the CSV')
    assert rec.stop(signal.SIGINT) == 0
    bag = tmp_path / 'run'
    assert f'bag: {bag}' in rec.output()
    assert sorted(os.listdir(bag)) == ['metadata.yaml', 'run_0.mcap']
    _header, rows = read_csv(path)
    assert rows[0]['sample'] == 0.0, 'the late recorder has the run from sample 0'
    # The mcap library, with mcap-ros2-support decoding from the bag's own schemas.
    records = read_with_mcap(bag)
    assert '<truncated>' not in [r[0] for r in records]
    by_topic = {}
    for name, msg, _stamp, _raw in records:
        by_topic.setdefault(name, []).append(msg)
    assert set(by_topic) == {topic(namespace, n) for n in TYPES}, rec.output()
    from_mcap = phase_rows_of(by_topic[topic(namespace, 'phase_state')])
    # rosbags, reading the directory through metadata.yaml.
    messages, connections = read_with_rosbags(str(bag))
    assert {t: c.msgtype for t, c in connections.items()} == {
        topic(namespace, n): kind for n, kind in TYPES.items()}
    from_rosbags = phase_rows_of(m for m, _s, _r in messages[topic(namespace, 'phase_state')])
    assert len(from_mcap) == len(from_rosbags) == len(rows)
    for csv_row, a, b in zip(rows, from_mcap, from_rosbags):
        assert a == b
        assert {k: float(v) for k, v in a.items()} == csv_row, 'field by field'
    commands = [list(m.data) for m in by_topic[topic(namespace, 'effort_commands')]]
    assert commands == [[1.5, -0.5]]
    # joint_states from the recorder's join on (it keeps no history): each one is the
    # reading of the CSV row of its stamp.
    joints = by_topic[topic(namespace, 'joint_states')]
    by_time = {round(r['t'] * 1e9): r for r in rows}
    assert len(joints) >= 20
    for msg in joints:
        row = by_time[msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec]
        assert list(msg.position) == [row['phi1_measured'], row['phi2_measured']]
    assert by_topic['/diagnostics'][0].status[0].name.endswith('dpend_sim: simulation')
    with open(bag / 'metadata.yaml') as f:
        metadata = f.read()
    assert 'storage_identifier: mcap' in metadata
    assert re.search(r'name: \S+/phase_state\n.*?durability: transient_local', metadata,
                     re.DOTALL), 'the offered QoS of each topic'
    assert f'message_count: {len(records)}' in metadata


def test_a_sigkill_loses_at_most_a_flush_period_and_the_bag_still_reads(
        ros, launch, namespace, tmp_path):
    seen = start_sim_late(ros, launch, namespace, after=5, publish_rate=200.0)
    bag = tmp_path / 'killed'
    rec = recorder(launch, namespace, tmp_path / 'killed.csv', 'format:=both',
                   'flush_period:=0.2')
    wait_until(lambda: flushed(bag), what='a first flush')
    wait_until(lambda: last_index(seen) >= 600, what='3 s of samples')
    # Killed once the recorder keeps up (its flushes within 100 samples of the sim), so
    # that what the kill loses is its unflushed chunk, not a backlog of a loaded machine.
    wait_until(lambda: flushed_samples(bag, topic(namespace, 'phase_state'))
               >= last_index(seen) - 100, what='the recorder to keep up')
    # What the sim had sent as the kill was decided: taken after the kill, it would count
    # what a loaded sim sent while the kill and its wait ran (186 samples once).
    published = last_index(seen)
    rec.popen.kill()
    rec.popen.wait()
    records = read_with_mcap(bag)
    rows = phase_rows_of(m for name, m, _s, _r in records
                         if name == topic(namespace, 'phase_state'))
    assert rows[0]['sample'] == 0 and [r['sample'] for r in rows] == list(range(len(rows)))
    # 0.2 s at 200 Hz is 40 samples, and the recorder within 100 of the sim.
    assert len(rows) >= published - 40 - 100, (len(rows), published)
    assert records[-1][0] == '<truncated>', 'the MCAP has no summary: it was cut off'
    # metadata.yaml is rewritten after each flushed chunk: it counts what the file holds
    # up to a flush (rosbags and ros2 bag want the summary that a kill leaves out).
    counted = int(re.search(r'^  message_count: (\d+)$', (bag / 'metadata.yaml').read_text(),
                            re.MULTILINE).group(1))
    assert 0 < counted <= len(records) - 1
    # The CSV is written at the same flush, after the bag's chunk: the bag is the CSV row
    # for row, and the CSV lacks at most the rows of the bag's last chunk (the kill may
    # fall between the two writes). A late flush on a loaded machine carries more than
    # 0.2 s of rows: 198 once.
    _header, csv_rows = read_csv(tmp_path / 'killed.csv')
    phase_topic = topic(namespace, 'phase_state')
    start, end = last_chunk_times(bag)
    in_last = sum(1 for name, _m, log_time, _r in records
                  if name == phase_topic and start <= log_time <= end)
    assert rows[:len(csv_rows)] == csv_rows
    assert len(rows) - in_last <= len(csv_rows) <= len(rows), \
        (len(csv_rows), len(rows), in_last)
    check_recovery(launch, namespace, tmp_path, bag, rows)


def last_chunk_times(bag):
    """Return the first and last log times (ns) of the last whole chunk of a cut-off MCAP."""
    from mcap.exceptions import McapError
    from mcap.records import Chunk
    from mcap.stream_reader import StreamReader
    chunks = []
    with open(mcap_file(bag), 'rb') as f:
        try:
            for record in StreamReader(f, emit_chunks=True).records:
                if isinstance(record, Chunk):
                    chunks.append(record)
        except (McapError, EOFError, ValueError, struct.error):
            pass  # the chunk that the kill cut short
    return chunks[-1].message_start_time, chunks[-1].message_end_time


def read_with_make_reader(bag):
    """Return the decoded phase_state of a bag by mcap's make_reader, its summary in use."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    with open(mcap_file(bag), 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_summary() is not None, 'a summary, so a seeking reader'
        return [(c.topic, m) for _s, c, _m, m in reader.iter_decoded_messages()]


def check_recovery(launch, namespace, tmp_path, bag, rows):
    """Recover a killed bag by hand and by the next recorder: every reader reads it."""
    from rosbags.highlevel import AnyReader
    by_hand = tmp_path / 'by_hand'
    shutil.copytree(bag, by_hand)
    # Cut off, the bag opens with neither reader (each with an error of its own).
    with pytest.raises(Exception):  # noqa: B017
        AnyReader([by_hand]).open()
    with open(mcap_file(by_hand), 'rb') as f, pytest.raises(Exception):  # noqa: B017
        list(make_reader(f).iter_messages())
    result = run_tool('recover', str(by_hand))
    assert result.returncode == 0 and 'recovered' in result.stdout, result
    assert run_tool('recover', str(by_hand)).stdout.strip().endswith('whole, left as it is')
    # The next recorder on the same path recovers it first, then refuses to overwrite.
    rec = recorder(launch, namespace, bag, 'format:=bag')
    assert rec.popen.wait(30) == 1
    out = rec.output()
    assert 'recovered it' in out and 'refusing to overwrite' in out, out
    for recovered in (by_hand, bag):
        decoded = read_with_make_reader(recovered)
        phases = phase_rows_of(m for name, m in decoded
                               if name == topic(namespace, 'phase_state'))
        assert phases == rows, 'the recovered bag holds every message up to the last flush'
        with AnyReader([recovered]) as reader:
            assert reader.message_count == len(decoded)
        messages, _connections = read_with_rosbags(recovered)
        assert phase_rows_of(m for m, _s, _r in messages[topic(namespace, 'phase_state')]) \
            == rows


def test_an_existing_bag_is_refused_unless_overwrite_and_never_appended(
        launch, namespace, tmp_path):
    bag = tmp_path / 'old'
    bag.mkdir()
    (bag / 'metadata.yaml').write_text('rosbag2_bagfile_information: {}\n')
    for params, message in (
            (('format:=bag',), f'output_path {bag} exists; refusing to overwrite it'),
            (('format:=bag', 'if_exists:=append'), 'if_exists append is for a CSV'),
            (('format:=bagz',), 'format must be one of csv, bag, both'),
            (('format:=bag', 'topics:=[joint_states, odom]'), 'no topic odom to record')):
        rec = recorder(launch, namespace, bag, *params)
        assert rec.popen.wait(30) == 1
        out = rec.output()
        assert message in out and 'Traceback' not in out, out
    (tmp_path / 'notabag').mkdir()
    (tmp_path / 'notabag' / 'thesis.tex').write_text('keep me')
    rec = recorder(launch, namespace, tmp_path / 'notabag', 'format:=bag',
                   'if_exists:=overwrite')
    assert rec.popen.wait(30) == 1 and 'holds thesis.tex' in rec.output()
    assert (tmp_path / 'notabag' / 'thesis.tex').exists()
    launch('sim', *sim_args(namespace))
    rec = recorder(launch, namespace, bag, 'format:=bag', 'if_exists:=overwrite')
    wait_until(lambda: flushed(bag), what='the new bag with messages')
    assert rec.stop() == 0, rec.output()
    assert phase_rows_of(m for name, m, _s, _r in read_with_mcap(bag)
                         if name.endswith('phase_state'))


def test_a_full_disk_is_one_error_for_the_bag_too(launch, namespace, small_disk):
    mount = small_disk
    launch('sim', *sim_args(namespace, publish_rate=1000.0))
    rec = recorder(launch, namespace, mount / 'full', 'format:=bag',
                   'flush_period:=0.05')
    assert rec.popen.wait(60) == 1
    out = rec.output()
    errors = re.findall(r'\[ERROR\].*', out)
    assert len(errors) == 1 and str(mount / 'full') in errors[0], out
    assert 'No space left on device' in errors[0] and 'Traceback' not in out
    rows = phase_rows_of(m for name, m, _s, _r in read_with_mcap(mount / 'full')
                         if name.endswith('phase_state'))
    # What was written reads back whole: its only gaps are those the log names, samples
    # that never reached the recorder (a loaded CI machine can leave a 1 kHz reader more
    # than the sim's history behind). From sample 0 only when the recorder matched within
    # the sim's history, which at 1 kHz a loaded machine can outlast (CI: from sample 1019).
    samples = [r['sample'] for r in rows]
    gaps = [(a, b) for a, b in zip(samples, samples[1:]) if b != a + 1]
    named = [(int(a), int(b)) for a, b in re.findall(
        r'missed \d+ sample\(s\) between sample (\d+) and (\d+)', out)
        if samples and int(b) <= samples[-1]]  # not those in the chunk the disk refused
    assert len(rows) > 100 and gaps == named, (gaps, re.findall(r'\[WARN\].*', out))


@pytest.mark.parametrize('fmt, sig', [('bag', signal.SIGTERM), ('both', signal.SIGINT)])
def test_a_signal_closes_a_bag_that_checks_against_the_physics(
        ros, launch, namespace, tmp_path, fmt, sig):
    seen = start_sim_late(ros, launch, namespace, after=5)
    path = tmp_path / 'phys.csv'
    rec = recorder(launch, namespace, path, f'format:={fmt}')
    bag = tmp_path / 'phys'
    wait_until(lambda: flushed(bag), what='a first flush')
    start = last_index(seen)
    wait_until(lambda: last_index(seen) >= start + 200, what='2 s more of the run')
    assert rec.stop(sig) == 0
    rows = phase_rows_of(m for name, m, _s, _r in read_with_mcap(bag)
                         if name.endswith('phase_state'))
    check_file_against_physics([{k: float(v) for k, v in r.items()} for r in rows])
    assert path.exists() == (fmt == 'both')
    # Closed cleanly: the summary is there, which rosbags needs, and it agrees.
    messages, _connections = read_with_rosbags(str(bag))
    assert phase_rows_of(m for m, _s, _r in messages[topic(namespace, 'phase_state')]) == rows


def test_plot_and_chaos_read_a_bag_as_they_read_the_csv(ros, launch, namespace, tmp_path):
    import numpy as np
    from processes import run_tool
    seen = start_sim_late(ros, launch, namespace, after=5, publish_rate=200.0)
    path = tmp_path / 'run.csv'
    rec = recorder(launch, namespace, path, 'format:=both')
    wait_for_rows(path, 1)
    wait_until(lambda: last_index(seen) >= 2400, timeout=60, what='12 s of the run')
    assert rec.stop() == 0
    bag = tmp_path / 'run'
    for run, out in ((path, 'from_csv.png'), (bag, 'from_bag.png'),
                     (bag / 'run_0.mcap', 'from_mcap.png')):
        done = run_tool('plot', str(run), '-o', str(tmp_path / out))
        assert done.returncode == 0, done.stderr
    figure = (tmp_path / 'from_csv.png').read_bytes()
    assert figure == (tmp_path / 'from_bag.png').read_bytes() == (
        tmp_path / 'from_mcap.png').read_bytes(), 'the same figure from the same run'
    sections = {}
    for option, run in (('--csv', path), ('--run', bag)):
        out = tmp_path / option.strip('-')
        done = run_tool('chaos', 'poincare', option, str(run), '--output', str(out))
        assert done.returncode == 0, done.stderr
        sections[option] = np.load(str(out) + '.npz')['start_0']
    assert len(sections['--csv']) >= 1
    np.testing.assert_array_equal(sections['--csv'], sections['--run'])
    done = run_tool('plot', str(tmp_path / 'nothing'))
    assert done.returncode == 1 and 'nothing' in done.stderr and 'Traceback' not in done.stderr


#: What `ros2 topic pub --once -w N TOPIC std_msgs/msg/Float64MultiArray "{data: [...]}"`
#: does (ros2topic's verb/pub.py, jazzy): a node of its own, its default QoS (reliable,
#: volatile, depth 1), a wait for N matching subscriptions, one publish and 0.1 s alive.
TOPIC_PUB_ONCE = '\n'.join((
    'import os, sys, time',
    'import rclpy',
    'from std_msgs.msg import Float64MultiArray',
    'rclpy.init()',
    "node = rclpy.create_node(f'_ros2cli_{os.getpid()}')",
    'pub = node.create_publisher(Float64MultiArray, sys.argv[1], 1)',
    'while pub.get_subscription_count() < int(sys.argv[2]):',
    '    time.sleep(0.1)',
    'pub.publish(Float64MultiArray(data=[2.0, 0.0]))',
    'time.sleep(float(sys.argv[3]))'))  # --keep-alive: 0.1 s unless given


def test_the_tours_one_shot_command_is_in_the_bag(ros, launch, namespace, tmp_path):
    import subprocess
    import sys
    launch('sim', *sim_args(namespace))
    path = tmp_path / 'tour.csv'
    rec = recorder(launch, namespace, path, 'format:=both')
    wait_for_rows(path, 50)
    # The README's -w 2 (the sim's subscription and the recorder's) and --keep-alive 1:
    # with 0.1 s, a recorder beside a CPU-bound process lacked one of the three.
    for _ in range(3):
        subprocess.run([sys.executable, '-c', TOPIC_PUB_ONCE, f'{namespace}/effort_commands',
                        '2', '1.0'], check=True, timeout=60)
    wait_until(lambda: sum(1 for r in read_csv(path)[1] if r['tau1'] == 2.0) > 0,
               what='the command applied')
    wait_for_rows(path, 20)
    assert rec.stop(signal.SIGINT) == 0
    messages, _connections = read_with_rosbags(tmp_path / 'tour')
    commands = [list(m.data) for m, _s, _r in messages[topic(namespace, 'effort_commands')]]
    assert commands == [[2.0, 0.0]] * 3, 'every one-shot command of the tour is in the bag'
    # The tour's replay beside the live sim, in a namespace of its own with a view (which
    # publishes effort_commands there too): no collision, the whole bag played.
    start_view(launch, namespace + '_replay')
    player = launch('replay', str(tmp_path / 'tour'), '--rate', '4', '--ros-args', '-r',
                    f'__ns:={namespace}_replay')
    assert player.popen.wait(120) == 0, player.output()
    assert 'replayed' in player.output()
