"""The installed `recorder` beside the real `sim`: every sample, exact, on every stop."""

import csv
import math
import os
import signal
import time

from dpend_ros.core.model import physics
from processes import run_tool
import pytest
from sim_helpers import (
    check_consecutive, check_row_consistent, find_change, phase_rows, row_params, row_state,
    rows_in, set_parameters, sim_args, wait_until)
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger
from test_effort import last_row

HEADER = ['t', 'phi1', 'phi2', 'omega1', 'omega2', 'p1', 'p2', 'H']
UNEQUAL = {'m1': 1.0, 'm2': 2.0, 'l1': 1.0, 'l2': 0.7,
           'initial_phi1': 1.0, 'initial_phi2': -0.5}


def read_csv(path):
    with open(path, newline='') as f:
        text = f.read()
    assert text.endswith('\n'), 'the last line is complete'
    reader = csv.reader(text.splitlines())
    header = next(reader)
    lines = list(reader)
    # Checked before zip(), which would cut a long row to the header's length.
    assert all(len(line) == len(header) for line in lines), 'every row has every column'
    rows = [dict(zip(header, map(float, line))) for line in lines]
    assert all(all(map(math.isfinite, row.values())) for row in rows), 'no NaN, no inf'
    return header, rows


def start_pair(launch, namespace, path, ros, publish_rate=None, **params):
    """
    Start the sim, then the recorder, which must get the run from sample 0.

    The sim starts at its default rate, whose history (20 s) outlasts a recorder's start
    on a loaded machine; ``publish_rate`` is set once the recorder writes. At 500 Hz from
    the start, a recorder 4 s late to match would have lost the first samples.
    """
    seen = ros.subscribe(Float64MultiArray, f'{namespace}/phase_state')
    launch('sim', *sim_args(namespace, **UNEQUAL, **params))
    seen.wait_for(5)
    recorder = launch('recorder', '--ros-args', '-r', f'__ns:={namespace}',
                      '-p', f'output_path:={path}')
    wait_for_rows(path, 2)
    if publish_rate is not None:
        result, = set_parameters(ros, f'{namespace}/dpend_sim', publish_rate=publish_rate)
        assert result.successful, result.reason
    return seen, recorder


def wait_for_rows(path, count, timeout=60.0):
    """Wait until the recorder, matched and writing, has flushed ``count`` more rows."""
    target = rows_in(path) + count
    wait_until(lambda: rows_in(path) >= target, timeout, what=f'{count} rows in {path}')


def check_file_against_physics(rows, dt=1e-3):
    """Each row is consistent, and follows from the one before it by the physics."""
    for a, b in zip(rows, rows[1:]):
        check_row_consistent(b)
        assert b['sample'] == a['sample'] + 1, 'no gaps'
        if b['episode'] != a['episode']:
            assert b['episode'] == a['episode'] + 1
            i = physics.momentum_to_omega(row_state(b), row_params(b))
            assert (b['phi1'], b['phi2'], b['omega1'], b['omega2']) == pytest.approx(
                (UNEQUAL['initial_phi1'], UNEQUAL['initial_phi2'], 0.0, 0.0), abs=1e-12)
            assert i == pytest.approx((b['omega1'], b['omega2']), abs=1e-12)
        elif row_params(a) != row_params(b):
            find_change(a, b, row_params(a), row_params(b), dt)
        else:
            check_consecutive(a, b, dt)


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_stop_keeps_every_sample(ros, launch, namespace, tmp_path, sig):
    path = tmp_path / 'run.csv'
    seen, recorder = start_pair(launch, namespace, path, ros, publish_rate=500.0)
    wait_for_rows(path, 1200)
    seen_before_stop = {r['sample'] for r in phase_rows(seen.snapshot())}
    assert recorder.stop(sig) == 0
    assert 'Traceback' not in recorder.output()

    header, rows = read_csv(path)
    assert header[:8] == HEADER
    assert len(rows) > 1000
    check_file_against_physics(rows)
    recorded = {r['sample'] for r in rows}
    missing = set(seen_before_stop) - recorded
    assert not missing, f'{len(missing)} samples the test saw are not in the file'
    # The recorder joined after the sim, and still has the run from sample 0, t = 0.
    assert (rows[0]['sample'], rows[0]['t'], rows[0]['episode']) == (0.0, 0.0, 0.0)
    assert f'recorded {len(rows)} samples to {path} from sample 0, no gaps' \
        in recorder.output()


def test_param_set_and_reset_during_recording(ros, launch, namespace, tmp_path):
    path = tmp_path / 'events.csv'
    seen, recorder = start_pair(launch, namespace, path, ros)

    def seen_row(**values):
        return lambda: any(all(r[k] == v for k, v in values.items())
                           for r in phase_rows(seen.snapshot()[-5:]))
    result, = set_parameters(ros, f'{namespace}/dpend_sim', m2=3)
    assert result.successful
    wait_until(seen_row(m2=3.0), what='a sample with m2 = 3')
    assert ros.call(Trigger, f'{namespace}/reset', Trigger.Request()).success
    wait_until(seen_row(episode=1.0), what='the reset')
    result, = set_parameters(ros, f'{namespace}/dpend_sim', l1=2)
    assert result.successful
    wait_until(seen_row(l1=2.0), what='a sample with l1 = 2')
    wait_for_rows(path, 50)  # and the recorder has written past it
    assert recorder.stop(signal.SIGINT) == 0

    _, rows = read_csv(path)
    assert {r['m2'] for r in rows} == {2.0, 3.0}
    assert {r['l1'] for r in rows} == {1.0, 2.0}
    assert {r['episode'] for r in rows} == {0.0, 1.0}
    check_file_against_physics(rows)
    assert all(b['t'] >= a['t'] for a, b in zip(rows, rows[1:]))


def test_hard_kill_loses_at_most_about_a_second(ros, launch, namespace, tmp_path):
    path = tmp_path / 'killed.csv'
    seen, recorder = start_pair(launch, namespace, path, ros)
    wait_for_rows(path, 200)

    def newest():
        return last_row(seen)['t']

    def written():
        # The recorder writes whole lines (WRITE_CHUNK), but a read beside a write can see
        # it in part (Linux copies a write page by page, and a read does not wait for
        # it): here only the whole lines count. After the kill the file must end whole.
        with open(path, newline='') as f:
            text = f.read()
        lines = text[:text.rfind('\n') + 1].splitlines()[1:]
        return float(lines[-1].split(',', 1)[0]) if lines else -1.0
    # A recorder that matched late writes the sim's history first; the bound is on what it
    # has taken and not flushed, so it is measured from a recorder caught up with the wire,
    # over two more seconds of the periodic flush.
    wait_until(lambda: newest() - written() < 0.5, what='the recorder to catch up')
    since = newest()
    wait_until(lambda: newest() - since >= 2.0, what='two more seconds of samples')
    newest_seen = newest()
    recorder.popen.kill()
    recorder.popen.wait()
    _, rows = read_csv(path)
    assert rows, 'rows were flushed before the kill'
    assert newest_seen - rows[-1]['t'] < 1.0, (
        f"the file ends at t={rows[-1]['t']} s; t={newest_seen} s was on the wire")
    check_file_against_physics(rows)


def test_refuses_to_overwrite_and_appends_on_request(ros, launch, namespace, tmp_path):
    path = tmp_path / 'kept.csv'
    path.write_text('precious\n')
    recorder = launch('recorder', '--ros-args', '-r', f'__ns:={namespace}',
                      '-p', f'output_path:={path}')
    assert recorder.popen.wait(30) == 1
    out = recorder.output()
    assert f'output_path {path} exists' in out and 'Traceback' not in out
    assert path.read_text() == 'precious\n'

    # Appending to a file that is not a recording is refused too.
    recorder = launch('recorder', '--ros-args', '-r', f'__ns:={namespace}',
                      '-p', f'output_path:={path}', '-p', 'if_exists:=append')
    assert recorder.popen.wait(30) == 1
    assert 'cannot append' in recorder.output()
    assert path.read_text() == 'precious\n'

    seen = ros.subscribe(Float64MultiArray, f'{namespace}/phase_state')
    launch('sim', *sim_args(namespace, **UNEQUAL))
    seen.wait_for(5)
    for mode in ('overwrite', 'append'):
        recorder = launch('recorder', '--ros-args', '-r', f'__ns:={namespace}',
                          '-p', f'output_path:={path}', '-p', f'if_exists:={mode}')
        recorder.wait_for_output('recording')
        try:
            wait_for_rows(path, 50)
        finally:
            assert recorder.stop() == 0, recorder.output()
        out = recorder.output()
        # A recorder that starts late on a loaded machine has been seen to get its first
        # sample past sample 0 though within the sim's history (an open fault of the
        # history's delivery under load; issue 26's note): that one warning, and no loss
        # after it matched.
        late = 'before this recorder matched' in out and out.count('[WARN]') == 1
        assert 'no gaps' in out or late, out
    text = path.read_text()
    assert 'precious' not in text
    assert text.count('t,phi1') == 1, 'append writes no second header'
    _, rows = read_csv(path)
    first_run_end = next(i for i, (a, b) in enumerate(zip(rows, rows[1:]))
                         if b['sample'] != a['sample'] + 1)
    check_file_against_physics(rows[:first_run_end + 1])
    check_file_against_physics(rows[first_run_end + 1:])


@pytest.mark.parametrize('path, reason', [
    ('{tmp}/no/such/dir/out.csv', 'No such file or directory'),
    ('/proc/dpend_ros_out.csv', 'cannot write /proc/dpend_ros_out.csv'),
    ('/dev/full', 'No space left on device'),
    ('{tmp}', 'is a directory'),
])
def test_unwritable_path_fails_at_startup(launch, namespace, tmp_path, path, reason):
    path = path.format(tmp=tmp_path)
    recorder = launch('recorder', '--ros-args', '-r', f'__ns:={namespace}',
                      '-p', f'output_path:={path}', '-p', 'if_exists:=overwrite')
    assert recorder.popen.wait(30) == 1
    out = recorder.output()
    assert path in out and reason in out and 'Traceback' not in out, out
    assert len(out.strip().splitlines()) == 1


def test_bad_if_exists_value(launch, namespace, tmp_path):
    recorder = launch('recorder', '--ros-args', '-r', f'__ns:={namespace}',
                      '-p', f'output_path:={tmp_path}/x.csv', '-p', 'if_exists:=clobber')
    assert recorder.popen.wait(30) == 1
    assert 'if_exists must be one of error, overwrite, append' in recorder.output()


def test_default_name_is_timestamped(ros, launch, namespace, tmp_path):
    recorder = launch('recorder', '--ros-args', '-r', f'__ns:={namespace}', cwd=tmp_path)
    recorder.wait_for_output('recording')
    assert recorder.stop() == 0
    names = os.listdir(tmp_path)
    assert len(names) == 1 and names[0].startswith('dpend_') and names[0].endswith('.csv')
    # YYYY_MM_DD-HH_MM_SS, as rosbag2 names its bags.
    assert time.strptime(names[0][len('dpend_'):-len('.csv')], '%Y_%m_%d-%H_%M_%S')
    assert (tmp_path / names[0]).read_text().startswith(','.join(HEADER))


def test_recorder_parameters_are_described(ros, launch, namespace, tmp_path):
    from sim_helpers import describe
    recorder = launch('recorder', '--ros-args', '-r', f'__ns:={namespace}',
                      '-p', f'output_path:={tmp_path}/d.csv')
    recorder.wait_for_output('recording')
    descriptors = describe(ros, f'{namespace}/dpend_recorder', 'output_path', 'if_exists',
                           'flush_period', 'queue_depth', 'topic')
    assert all(d.description for d in descriptors.values())
    assert ', s' in descriptors['flush_period'].description
    result, = set_parameters(ros, f'{namespace}/dpend_recorder', output_path='/tmp/other.csv')
    assert not result.successful and 'read-only' in result.reason


def record_samples(request, ros, launch, namespace, path, indices,
                   change=lambda msg, index: None):
    """
    Start a recorder, publish phase_state samples ``indices`` to it; return the recorder.

    The samples are the default plant's at rest, sample k at t = 0.01 k s;
    ``change(msg, index)`` may alter each message before it is published. The publisher
    stays (transient local: the samples stay offered) until the test ends.
    """
    from dpend_ros.ros.topics import phase_state
    from dpend_ros.core.simulation.simulation import Sample
    recorder = launch('recorder', '--ros-args', '-r', f'__ns:={namespace}',
                      '-p', f'output_path:={path}')
    recorder.wait_for_output('recording')
    publisher = ros.node.create_publisher(
        Float64MultiArray, f'{namespace}/phase_state', phase_state.qos())
    wait_until(lambda: publisher.get_subscription_count() > 0)
    params = physics.Params()
    for index in indices:
        state = physics.state_from_omega(0.1 * index, 0.0, 0.0, 0.0, params)
        sample = Sample(0.01 * index, state, physics.momentum_to_omega(state, params),
                        physics.hamiltonian(state, params), 0, index, params)
        msg = phase_state.encode(phase_state.make_message(), sample)
        change(msg, index)
        publisher.publish(msg)
    request.addfinalizer(lambda: ros.node.destroy_publisher(publisher))
    return recorder


def test_gaps_are_reported(request, ros, launch, namespace, tmp_path):
    """A sample index that jumps is counted and logged, not silently skipped."""
    path = tmp_path / 'gaps.csv'
    recorder = record_samples(request, ros, launch, namespace, path, (0, 1, 4))
    wait_until(lambda: 'missed 2 sample(s) between sample 1 and 4' in recorder.output())
    assert recorder.stop() == 0
    assert 'recorded 3 samples' in recorder.output() and '2 missing' in recorder.output()
    _, rows = read_csv(path)
    assert [r['sample'] for r in rows] == [0.0, 1.0, 4.0]


def test_a_malformed_sample_is_named_dropped_and_counted(
        request, ros, launch, namespace, tmp_path):
    """One sample whose layout lacks fields, between good ones: named, and the rest kept."""
    def misname(msg, index):
        if index == 1:
            msg.layout.dim[0].label = msg.layout.dim[0].label.replace(',phi2,', ',phi_2,')

    path = tmp_path / 'malformed.csv'
    recorder = record_samples(request, ros, launch, namespace, path, (0, 1, 2), misname)
    wait_until(lambda: rows_in(path) == 2)
    assert recorder.stop() == 0
    out = recorder.output()
    assert 'dropping a malformed phase_state message: the layout lacks the field(s) phi2' \
        in out, out
    assert 'recorded 2 samples' in out and '1 malformed dropped' in out, out
    assert 'Traceback' not in out
    _, rows = read_csv(path)
    assert [r['sample'] for r in rows] == [0.0, 2.0]


PNG_SIGNATURE = b'\x89PNG\r\n\x1a\n'


def test_plot_of_a_recording(launch, namespace, tmp_path):
    csv_path = tmp_path / 'rec.csv'
    launch('sim', *sim_args(namespace, m2=2.0, l2=0.7, real_time_factor=4.0))
    recorder = launch('recorder', '--ros-args', '-r', f'__ns:={namespace}',
                      '-p', f'output_path:={csv_path}')
    wait_until(lambda: csv_path.exists() and len(csv_path.read_text().splitlines()) > 400)
    assert recorder.stop() == 0

    out_path = tmp_path / 'portrait.png'
    result = run_tool('plot', str(csv_path), '-o', str(out_path), '--ros-args', '-r', '__ns:=/x')
    assert result.returncode == 0, result.stderr
    assert f'wrote {out_path}' in result.stdout
    data = out_path.read_bytes()
    assert data.startswith(PNG_SIGNATURE)
    from matplotlib import image
    pixels = image.imread(str(out_path))
    assert pixels.shape[0] == 1000 and pixels.shape[1] == 1200
    assert pixels.std() > 0.01, 'something was drawn'

    # Without -o the PNG goes beside the CSV.
    assert run_tool('plot', str(csv_path)).returncode == 0
    assert (tmp_path / 'rec.png').read_bytes().startswith(PNG_SIGNATURE)
