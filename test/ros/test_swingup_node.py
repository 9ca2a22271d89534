"""The real `swingup` against the real `sim`, in lockstep and in real time, over DDS."""

import math
import os
import subprocess
import sys

from ament_index_python.packages import get_package_share_directory
import pytest
from sim_helpers import rows_in, set_parameters, wait_until
from test_recorder import read_csv

CONFIG = os.path.join(get_package_share_directory('dpend_ros'), 'config')
LIMITS = {'pendubot': (30.0, 0.0), 'acrobot': (0.0, 30.0), 'full': (30.0, 30.0)}


def upright(row):
    return (abs(math.remainder(row['phi1'] - math.pi, 2 * math.pi)) < 0.05
            and abs(math.remainder(row['phi2'] - math.pi, 2 * math.pi)) < 0.05
            and abs(row['omega1']) < 0.1 and abs(row['omega2']) < 0.1)


def swing_up_time(rows, hold=10.0):
    """Return the first t from which every row for ``hold`` s is upright, or None."""
    since = None
    for row in rows:
        if upright(row):
            since = row['t'] if since is None else since
            if row['t'] - since >= hold:
                return since
        else:
            since = None
    return None


def run(launch, namespace, path, mode, sim_args=(), seconds=42.0, rate=100):
    """Run sim, swingup and recorder from config/swingup_MODE.yaml for ``seconds``."""
    params = os.path.join(CONFIG, f'swingup_{mode}.yaml')
    ros_args = ['--ros-args', '-r', f'__ns:={namespace}', '--params-file', params]
    recorder = launch('recorder', '--ros-args', '-r', f'__ns:={namespace}', '-p',
                      f'output_path:={path}', '-p', 'flush_period:=0.05')
    sim = launch('sim', *ros_args, *sim_args)
    # The recorder has the run from sample 0 once it has a row: a lockstep sim at
    # real_time_factor 0 could otherwise outrun phase_state's history before it matched.
    wait_until(lambda: rows_in(path) >= 1, timeout=60.0, what="the recorder's first row")
    controller = launch('swingup', *ros_args)
    wait_until(lambda: rows_in(path) > seconds * rate, timeout=120.0,
               what=f'{seconds} s of simulated time')
    return sim, controller, recorder


def check_swing_up(rows, mode):
    assert rows[0]['sample'] == 0 and rows[0]['t'] == 0.0
    assert (rows[0]['phi1'], rows[0]['phi2']) == (0.01, 0.0), 'hanging, 0.01 rad off'
    began = swing_up_time(rows)
    assert began is not None and began <= 30.0, f'not upright for 10 s by 30 s: {began}'
    limits = LIMITS[mode]
    assert all(abs(r['tau1']) <= limits[0] and abs(r['tau2']) <= limits[1] for r in rows)
    assert max(abs(r['tau1']) + abs(r['tau2']) for r in rows) > 1.0, 'it was driven'
    return began


@pytest.mark.parametrize('mode', ['pendubot', 'acrobot', 'full'])
def test_lockstep_swing_up_and_balance(launch, namespace, tmp_path, mode):
    path = tmp_path / f'{mode}.csv'
    _sim, controller, recorder = run(launch, namespace, path, mode,
                                     ['-p', 'real_time_factor:=0.0'])
    assert recorder.stop() == 0
    _, rows = read_csv(path)
    check_swing_up(rows, mode)
    assert 'balancing with the LQR' in controller.output()
    assert 'no gaps' in recorder.output()


def test_real_time_pendubot_without_lockstep(launch, namespace, tmp_path):
    """Real DDS latency between the loop's ends: commands land a few ms into a period."""
    path = tmp_path / 'realtime.csv'
    _sim, _controller, recorder = run(launch, namespace, path, 'pendubot',
                                      ['-p', 'lockstep:=false'], seconds=20.0)
    assert recorder.stop() == 0
    _, rows = read_csv(path)
    check_swing_up(rows[:2001], 'pendubot')


def test_two_lockstep_runs_under_load_are_bit_identical(launch, tmp_path, namespace):
    hogs = [subprocess.Popen([sys.executable, '-c',
                              'import time\nend = time.time() + 90\n'
                              'while time.time() < end:\n    pass\n'])
            for _ in range(2)]
    try:
        texts = []
        for run_index in range(2):
            path = tmp_path / f'run{run_index}.csv'
            ns = f'{namespace}_{run_index}'
            processes = run(launch, ns, path, 'pendubot', ['-p', 'real_time_factor:=0.0'],
                            seconds=15.0)
            for process in reversed(processes):
                code = process.stop()
                assert code == 0, process.output()[-3000:]
            with open(path) as f:
                texts.append(f.read().splitlines()[:1501])
        assert len(texts[0]) == len(texts[1]) == 1501
        assert texts[0] == texts[1], 'the two runs differ'
    finally:
        for hog in hogs:
            hog.kill()
            hog.wait()


def test_a_change_of_m2_during_the_balance_redesigns_the_lqr(ros, launch, namespace, tmp_path):
    path = tmp_path / 'm2.csv'
    sim, controller, recorder = run(launch, namespace, path, 'pendubot',
                                    seconds=6.0)
    controller.wait_for_output('balancing with the LQR')
    results = set_parameters(ros, f'{namespace}/dpend_sim', m2=1.5)
    assert results[0].successful, results[0].reason
    controller.wait_for_output('dpend_sim set m2=1.5: LQR designed')
    changed_at = rows_in(path)
    wait_until(lambda: rows_in(path) > changed_at + 1000, timeout=60.0, what='10 s more')
    assert recorder.stop() == 0
    _, rows = read_csv(path)
    after = [r for r in rows if r['m2'] == 1.5]
    assert len(after) > 900
    assert all(upright(r) for r in after[100:]), 'fell after the change of m2'


def test_bad_parameters_are_refused_with_a_reason(ros, launch, namespace):
    controller = launch('swingup', '--ros-args', '-r', f'__ns:={namespace}')
    controller.wait_for_output('waiting for')
    node = f'{namespace}/dpend_swingup'
    for values, reason in (({'mode': 'rocket'}, 'mode must be one of full, pendubot, acrobot'),
                           ({'energy_gain': 0.0}, 'energy_gain must be a finite number > 0'),
                           ({'lqr_q': [1.0, -1.0, 1.0, 1.0]}, 'lqr_q must be four'),
                           ({'lqr_q': [1.0]}, 'lqr_q must be four'),
                           ({'elbow_stiffness': -1.0}, 'elbow_stiffness'),
                           ({'lqr_r': math.nan}, 'lqr_r')):
        result, = set_parameters(ros, node, **values)
        assert not result.successful and reason in result.reason, (values, result.reason)
    bad = launch('swingup', '--ros-args', '-r', f'__ns:={namespace}/bad', '-p',
                 'mode:=rocket')
    assert bad.popen.wait(30) == 1
    assert 'mode must be one of' in bad.output() and 'Traceback' not in bad.output()
