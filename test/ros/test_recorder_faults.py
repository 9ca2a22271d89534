"""The whole run, from sample 0, through late joins, stalls, a sim crash and a full disk."""

import math
import random
import re
import signal
import threading
import time

from bags import phase_rows_of, read_with_rosbags
from dpend_ros.ros.topics import phase_state
import pytest
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from sim_helpers import check_row_consistent, phase_rows, rows_in, sim_args, wait_until
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger
from test_recorder import (
    check_file_against_physics, read_csv, start_pair, UNEQUAL, wait_for_rows)


def recorder_args(namespace, path):
    return ['--ros-args', '-r', f'__ns:={namespace}', '-p', f'output_path:={path}']


def last_index(collector):
    rows = phase_rows(collector.snapshot()[-1:])
    return int(rows[0]['sample']) if rows else -1


def record_late(ros, launch, namespace, path, after, rows, **params):
    """Start sim, start the recorder once sample ``after`` is out, stop it ``rows`` later."""
    seen = ros.subscribe(Float64MultiArray, f'{namespace}/phase_state')
    launch('sim', *sim_args(namespace, **params))
    wait_until(lambda: last_index(seen) >= after, what=f'sample {after} of the run')
    recorder = launch('recorder', *recorder_args(namespace, path))
    wait_for_rows(path, rows)
    assert recorder.stop() == 0
    return read_csv(path)[1], recorder.output()


def test_a_late_recorder_gets_the_run_from_sample_0(ros, launch, namespace, tmp_path):
    # 3 s late at 100 Hz, well within the 2000 samples of history.
    rows, out = record_late(ros, launch, namespace, tmp_path / 'late.csv', 300, 400,
                            **UNEQUAL)
    assert (rows[0]['sample'], rows[0]['t']) == (0.0, 0.0)
    initial = (UNEQUAL['initial_phi1'], UNEQUAL['initial_phi2'])
    assert (rows[0]['phi1'], rows[0]['phi2']) == initial
    check_file_against_physics(rows)
    assert 'from sample 0, no gaps' in out


def test_a_recorder_beyond_the_history_says_exactly_what_it_lacks(
        ros, launch, namespace, tmp_path):
    # The history holds 2000 samples: 2 s at 1 kHz. Join after 3 s.
    rows, out = record_late(ros, launch, namespace, tmp_path / 'beyond.csv', 3000, 500,
                            publish_rate=1000.0)
    first = int(rows[0]['sample'])
    assert first > 1000
    assert f'could not get samples 0 to {first - 1} ({first} sample(s))' in out, out
    check_named_gaps(rows, out)
    assert 'no gaps' not in out
    # A first sample within DEPTH has a second reader ask the history again; its own came
    # no earlier, so the first reader's held samples are the recording (checked above).
    asked = 'asking for the history again with a second reader' in out
    assert asked == (first < phase_state.DEPTH), out
    assert 'the second reader got the history' not in out, out


def run_messages(source, count):
    """Return ``count`` phase_state messages of ``source``: the core's run of UNEQUAL."""
    from dpend_ros.core.model import physics
    from dpend_ros.core.simulation.simulation import InitialConditions, Simulation
    params = {k: v for k, v in UNEQUAL.items() if not k.startswith('initial_')}
    sim = Simulation(physics.Params(**params),
                     InitialConditions(UNEQUAL['initial_phi1'], UNEQUAL['initial_phi2']))
    run = [sim.sample()] + list(sim.advance((count - 1) / 100.0 + 1e-9, 10 ** 6))
    assert len(run) == count
    return [phase_state.encode(phase_state.make_message(source), s) for s in run]


@pytest.mark.parametrize('probe_from', [0, 40, 45, None, 'restart'])
def test_a_second_reader_recovers_the_head_of_the_history_that_the_first_missed(
        ros, namespace, tmp_path, capfd, probe_from):
    # eProsima/Fast-DDS#3822: now and then a late reader is not given the head of the
    # history (here, once in a few loaded runs, a recorder 3 s late began at sample 73,
    # and one began a crashed sim's new run at sample 4). That cannot be provoked, so the
    # recorder is run in this process on the core's samples of the sim's run: its first
    # reader gets them from sample 40, its second from probe_from (None: nothing within
    # PROBE_WAIT; 'restart': from 0, after a first run of the sim that ended).
    from dpend_ros.ros.nodes import recorder_node
    from rclpy.serialization import serialize_message
    node = f'{namespace}/dpend_sim'
    before = run_messages(f'{node}#1.{time.time_ns() - 10 ** 11:x}', 30)
    messages = run_messages(f'{node}#2.{time.time_ns():x}', 200)
    path = tmp_path / 'probe.csv'
    recorder = recorder_node.RecorderNode(
        context=ros.context, namespace=namespace, parameter_overrides=[
            Parameter('output_path', value=str(path)), Parameter('format', value='both')])
    try:
        def deliver(reader, msg, sent):
            recorder._on_phase(reader, serialize_message(msg), {'source_timestamp': sent})

        first_reader = recorder._subscription
        if probe_from == 'restart':
            for k, msg in enumerate(before):
                deliver(first_reader, msg, k)
        held = rows_in(path)
        for k in range(40, 60):
            deliver(first_reader, messages[k], time.time_ns())
        probe = recorder._probe
        assert probe is not None and rows_in(path) == held, 'held while a second reader asks'
        if probe_from is None:
            recorder._probe_until = time.monotonic()  # as if PROBE_WAIT had passed
            recorder.flush()
        else:
            for k in range(probe_from if probe_from != 'restart' else 0, 60):
                deliver(probe, messages[k], time.time_ns())
        # The recording reader, and the other one, which may still have had a message in
        # the executor's hands when it went.
        for k in range(60, 200):
            deliver(recorder._subscription, messages[k], time.time_ns())
            deliver(first_reader if probe_from in (0, 'restart') else probe, messages[k],
                    time.time_ns())
    finally:
        recorder.destroy_node()
    out = capfd.readouterr().err
    _, rows = read_csv(path)
    first = 0 if probe_from in (0, 'restart') else 40
    kept = 30 if probe_from == 'restart' else 0
    assert [int(r['sample']) for r in rows] == list(range(kept)) + list(range(first, 200)), out
    check_file_against_physics(rows[:kept])
    check_file_against_physics(rows[kept:])
    won = 'the second reader got the history from sample 0'
    assert (won in out) == (first == 0), out
    assert ('the sim restarted' in out) == (probe_from == 'restart'), out
    closing = f'{first} missing' if first else 'no gaps'
    assert f'from sample {rows[0]["sample"]:.0f}, {closing}' in out, out
    bagged, _ = read_with_rosbags(str(path)[:-4])
    assert phase_rows_of(m for m, _t, _r in bagged[f'{namespace}/phase_state']) == rows


def named_gaps(rows, out):
    """
    Check that the recorder named each gap in ``rows`` exactly; return the rows' runs.

    Each run is a slice of ``rows`` whose samples follow one another. The closing count
    must add up the missing start and every gap.
    """
    first = int(rows[0]['sample'])
    missing = first
    start = 0
    runs = []
    for i, (a, b) in enumerate(zip(rows, rows[1:]), start=1):
        if b['sample'] != a['sample'] + 1:
            gap = int(b['sample'] - a['sample']) - 1
            assert f'missed {gap} sample(s) between sample {int(a["sample"])} and ' \
                f'{int(b["sample"])}' in out, out
            missing += gap
            runs.append(slice(start, i))
            start = i
    runs.append(slice(start, len(rows)))
    closing = f'{missing} missing (listed above)' if missing else 'no gaps'
    assert f'from sample {first}, {closing}' in out, out
    return runs


def check_named_gaps(rows, out):
    """
    Check that the recorder named each gap in ``rows`` exactly; return the gaps' ends.

    A recorder that matches late at 1 kHz on a loaded machine gets the history in a burst,
    and the history can move on under it part-way; each such gap must be named exactly,
    and the closing count must add them all up. Between gaps, the rows are the physics.
    """
    runs = named_gaps(rows, out)
    for run in runs:
        check_file_against_physics(rows[run])
    return [int(rows[run.start]['sample']) for run in runs[1:]]


def test_a_stalled_recorder_loses_nothing_and_the_sim_keeps_time(
        ros, launch, namespace, tmp_path):
    path = tmp_path / 'stall.csv'
    seen, recorder = start_pair(launch, namespace, path, ros, publish_rate=500.0)
    recorder.popen.send_signal(signal.SIGSTOP)
    stopped_at = len(seen.messages)
    try:
        time.sleep(3.0)  # the fault itself: a 3 s stall, 1500 samples at 500 Hz
    finally:
        recorder.popen.send_signal(signal.SIGCONT)
    during = seen.snapshot()[stopped_at:]
    sent = seen.sent[stopped_at:stopped_at + len(during)]
    rows = phase_rows([during[0], during[-1]])
    rtf = (rows[1]['t'] - rows[0]['t']) / (sent[-1] - sent[0])
    # Loose: a sim held up by its stalled reader (a blocking write, up to 100 ms each)
    # would all but stop; one that shares two cores with the suite's other workers lags
    # (0.55 and 0.27 in clean clones' runs), and drops what it cannot catch up (MAX_LAG).
    assert rtf > 0.1, f'real-time factor {rtf} during the stall'
    wait_for_rows(path, 2000)
    assert recorder.stop() == 0
    _, rows = read_csv(path)
    check_file_against_physics(rows)
    assert 'from sample 0, no gaps' in recorder.output()


def test_the_recorder_survives_a_sim_crash_and_records_the_new_run(
        ros, launch, namespace, tmp_path):
    path = tmp_path / 'crash.csv'
    seen = ros.subscribe(Float64MultiArray, f'{namespace}/phase_state')
    sim = launch('sim', *sim_args(namespace, **UNEQUAL))
    seen.wait_for(10)
    recorder = launch('recorder', *recorder_args(namespace, path))
    wait_for_rows(path, 200)
    sim.popen.kill()
    sim.popen.wait(10)
    launch('sim', *sim_args(namespace, **UNEQUAL))
    recorder.wait_for_output('the sim restarted')
    wait_for_rows(path, 200)
    assert recorder.stop() == 0
    _, rows = read_csv(path)
    restart = next(i for i, (a, b) in enumerate(zip(rows, rows[1:]))
                   if b['sample'] <= a['sample']) + 1
    before, after = rows[:restart], rows[restart:]
    assert before[0]['sample'] == 0.0 and after[0]['sample'] == 0.0 and after[0]['t'] == 0.0
    check_file_against_physics(before)
    check_file_against_physics(after)
    assert recorder.popen.returncode == 0


def test_a_full_disk_is_one_error_and_complete_lines(ros, launch, namespace, small_disk):
    path = small_disk / 'full.csv'
    launch('sim', *sim_args(namespace, publish_rate=1000.0))
    recorder = launch('recorder', *recorder_args(namespace, path),
                      '-p', 'flush_period:=0.05')
    assert recorder.popen.wait(60) == 1
    out = recorder.output()
    errors = re.findall(r'\[ERROR\].*', out)
    assert len(errors) == 1 and str(path) in errors[0], out
    assert 'No space left on device' in errors[0] and 'Traceback' not in out
    with open(path, 'rb') as f:
        data = f.read()
    assert data.endswith(b'\n') and len(data) > 100000
    _, rows = read_csv(path)
    check_file_against_physics(rows)


def test_a_parameter_storm_is_answered_and_every_row_stays_consistent(
        ros, launch, namespace, tmp_path):
    """Two clients: 2,000 parameter sets (valid and invalid) and 200 resets at 1 kHz."""
    path = tmp_path / 'storm.csv'
    seen, recorder = start_pair(launch, namespace, path, ros, publish_rate=1000.0)
    node = f'{namespace}/dpend_sim'
    setter = ros.node.create_client(SetParameters, f'{node}/set_parameters')
    resetter = ros.node.create_client(Trigger, f'{namespace}/reset')
    assert setter.wait_for_service(timeout_sec=20) and resetter.wait_for_service(timeout_sec=20)
    answered = {'set': 0, 'refused': 0, 'reset': 0}
    lock = threading.Lock()

    def call(client, request):
        done = threading.Event()
        future = client.call_async(request)
        future.add_done_callback(lambda _f: done.set())
        assert done.wait(20.0), 'a call was not answered'
        return future.result()

    def storm(seed):
        rng = random.Random(seed)
        for i in range(1000):
            value = rng.choice([rng.uniform(0.5, 2.0), -1.0, math.nan, 0.0, 'heavy'])
            name = rng.choice(['m2', 'l1', 'b1'])
            request = SetParameters.Request(
                parameters=[Parameter(name, value=value).to_parameter_msg()])
            result = call(setter, request).results[0]
            if i % 10 == 0:
                assert call(resetter, Trigger.Request()).success
                with lock:
                    answered['reset'] += 1
            with lock:
                answered['set' if result.successful else 'refused'] += 1

    began = len(seen.messages)
    threads = [threading.Thread(target=storm, args=(seed,)) for seed in (1, 2)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(600)
    assert answered['set'] + answered['refused'] == 2000 and answered['reset'] == 200
    assert answered['set'] > 200 and answered['refused'] > 200
    msgs = seen.snapshot()[began:]
    sent = seen.sent[began:began + len(msgs)]
    first, last = phase_rows([msgs[0], msgs[-1]])
    rtf = (last['t'] - first['t']) / (sent[-1] - sent[0])
    gap = max(b - a for a, b in zip(sent, sent[1:]))
    # Loose: the storm must not stall the sim, which would stop publishing. On a loaded
    # machine its loop shares the GIL with hundreds of calls a second and lags (0.81
    # beside a CPU-bound process, 0.30 beside a battery and the view's tests); timing
    # itself belongs in bench/.
    assert 0.1 < rtf < 1.1 and gap < 2.0, f'real-time factor {rtf}, a gap of {gap} s'
    ros.node.destroy_client(setter)
    ros.node.destroy_client(resetter)
    wait_for_rows(path, 100)
    assert recorder.stop() == 0
    _, rows = read_csv(path)
    for row in rows:
        check_row_consistent(row)
    # Every reset up to the recorder's last sample is in the file, or in a gap that the
    # recorder named: between two samples that follow one another at most one reset (each
    # reset publishes its first sample). How much a recorder starved of CPU misses at
    # 1 kHz, and how far behind its drain's 10 s leave it (one beside a CI run and a
    # second install ended at episode 159 of 200), is a matter of load (bench/).
    out = recorder.output()
    for run in named_gaps(rows, out):
        steps = {b['episode'] - a['episode'] for a, b in zip(rows[run], rows[run][1:])}
        assert steps <= {0.0, 1.0}, (steps, rows[run.start]['sample'])
    assert rows[-1]['episode'] <= 200.0
    episodes = {r['episode'] for r in rows}
    closing = [line for line in out.splitlines() if 'recorded' in line]
    assert len(episodes) > 40, closing


def test_memory_stays_flat_over_60_s_at_1_khz(launch, namespace, tmp_path):
    """The sim's and the recorder's RSS grow by less than 5 MB after a 10 s warm-up."""
    path = tmp_path / 'memory.csv'
    sim = launch('sim', *sim_args(namespace, publish_rate=1000.0))
    recorder = launch('recorder', *recorder_args(namespace, path))
    wait_for_rows(path, 1000)
    began = time.monotonic()
    rss = []
    while time.monotonic() - began < 60.0:
        rss.append((time.monotonic() - began, sim.rss(), recorder.rss()))
        time.sleep(1.0)  # a sampling period, not a wait for a condition
    warm = next(i for i, (t, _s, _r) in enumerate(rss) if t >= 10.0)
    for column, name in ((1, 'sim'), (2, 'recorder')):
        growth = max(r[column] for r in rss[warm:]) - rss[warm][column]
        assert growth < 5e6, f'{name} RSS grew by {growth / 1e6:.1f} MB after warm-up'
    # A recorder behind a 1 kHz stream on a loaded machine drains for up to its
    # DRAIN_LIMIT (10 s) before it writes and exits: CI's clean clone once took over 15 s.
    assert recorder.stop() == 0
    # A recorder that matched more than the history's 2 s after the sim began starts
    # later (and says so), and its late burst may lose what the history let go of on the
    # way (named exactly). Once it has caught up, over the minute, none may be missed.
    _, rows = read_csv(path)
    output = recorder.output()
    ends = check_named_gaps(rows, output)
    assert all(end < int(rows[0]['sample']) + phase_state.DEPTH for end in ends), output
    # Far beyond the burst: a 1 kHz sim beside CPU-bound processes runs slower than real
    # time (53,692 samples in the minute beside two), so no count of the minute is asked.
    assert len(rows) > 5 * phase_state.DEPTH and 'restarted' not in output, output
