"""The installed `benchmark`: its files and score, and a ROS controller's run bit for bit."""

import concurrent.futures
import csv
import os
import re
import signal
import subprocess

from dpend_ros.core import entries
from dpend_ros.core.benchmark import protocols, robustness
from dpend_ros.ros.harness import trial
from processes import executable, run_tool
import pytest
from realaigym_reference import criteria, read_trajectory, score_v2
from sim_helpers import wait_until


def simulate(out, robot, *args, timeout=300):
    done = run_tool('benchmark', 'simulation', '--version', 'v2', '--robot', robot,
                    '--output', str(out), *args, timeout=timeout)
    assert done.returncode == 0, done.stdout + done.stderr
    assert 'Traceback' not in done.stderr, done.stderr[-4000:]
    return done


# The pendubot's: the acrobot's run over ROS is the next test's, on a controller it finds.
@pytest.mark.parametrize('robot', ['pendubot'])
def test_a_started_ros_controller_gives_the_in_process_run_bit_for_bit(
        tmp_path, namespace, robot):
    simulate(tmp_path / 'in_process', robot)
    done = simulate(tmp_path / 'ros', robot, '--node', 'dpend_swingup', '--start',
                    '--namespace', namespace)
    # %.17g writes every float exactly: equal files are equal trajectories.
    ours = (tmp_path / 'ros' / 'sim_swingup.csv').read_bytes()
    assert ours == (tmp_path / 'in_process' / 'sim_swingup.csv').read_bytes()
    assert (tmp_path / 'ros' / 'leaderboard_entry.csv').read_text().splitlines()[1] \
        .startswith('dpend_swingup,')
    assert 'score: ' in done.stdout


def test_an_already_running_controller_is_benchmarked(tmp_path, launch, namespace):
    proto = protocols.protocol('v2', 'acrobot')
    controller = launch('swingup', *trial.swingup_arguments(proto, namespace, 'mine'))
    simulate(tmp_path / 'ros', 'acrobot', '--node', 'mine', '--namespace', namespace)
    simulate(tmp_path / 'in_process', 'acrobot')
    assert (tmp_path / 'ros' / 'sim_swingup.csv').read_bytes() == \
        (tmp_path / 'in_process' / 'sim_swingup.csv').read_bytes()
    assert controller.popen.poll() is None, 'the benchmark leaves a controller it did not start'


@pytest.mark.parametrize('robot', protocols.ROBOTS)
def test_simulation_v3_over_ros_is_the_in_process_run_with_its_knocks(
        tmp_path, namespace, robot):
    # 8 s of the 60, the 15 knocks spread over them.
    short = ('simulation', '--version', 'v3', '--robot', robot, '--duration', '8',
             '--seed', '4')
    done = run_tool('benchmark', *short, '--output', str(tmp_path / 'in'), timeout=300)
    assert done.returncode == 0, done.stderr
    ros = run_tool('benchmark', *short, '--output', str(tmp_path / 'ros'), '--node',
                   'dpend_swingup', '--start', '--namespace', namespace, timeout=600)
    assert ros.returncode == 0, ros.stderr[-4000:]
    # The sim took every knock at its step: the same trajectory, bit for bit.
    assert (tmp_path / 'ros' / 'sim_swingup.csv').read_bytes() == \
        (tmp_path / 'in' / 'sim_swingup.csv').read_bytes()
    header, row = (tmp_path / 'ros' / 'leaderboard_entry.csv').read_text().splitlines()
    assert header == ('Controller,Short Controller Description,#swingups,Uptime [s],'
                      'RealAI Score,Username')
    assert row.split(',')[0] == 'dpend_swingup'
    assert 'knocks: 15' in done.stdout and 'knocks: 15' in ros.stdout
    score = float(re.findall(r'^score: (\S+)$', ros.stdout, re.MULTILINE)[0])
    uptime = float(re.findall(r'^uptime: (\S+)$', ros.stdout, re.MULTILINE)[0])
    assert score == pytest.approx(uptime / 8.0, abs=1e-6)
    # The knocks act on both joints, beyond the passive joint's 0 N m.
    passive = 'tau2' if robot == 'pendubot' else 'tau1'
    with open(tmp_path / 'in' / 'sim_swingup.csv', newline='') as f:
        rows = list(csv.DictReader(f))
    assert any(float(r[passive]) != 0.0 for r in rows)
    assert max(abs(float(r[passive])) for r in rows) <= 6.0


def test_no_controller_is_one_message_and_every_process_stops(tmp_path, namespace):
    done = run_tool('benchmark', 'simulation', '--robot', 'pendubot', '--output',
                    str(tmp_path), '--node', 'nobody', '--namespace', namespace,
                    '--timeout', '2', timeout=120)
    assert done.returncode == 1
    assert 'is the controller nobody running' in done.stderr, done.stderr
    assert 'Traceback' not in done.stderr


@pytest.mark.in_process
@pytest.mark.parametrize('robot', protocols.ROBOTS)
def test_simulation_v2_writes_the_leaderboard_files_and_its_score(tmp_path, robot):
    out = tmp_path / 'run'
    done = run_tool('benchmark', 'simulation', '--version', 'v2', '--robot', robot,
                    '--output', str(out))
    assert done.returncode == 0, done.stderr
    found = re.findall(r'^score: (\S+)$', done.stdout, re.MULTILINE)
    assert len(found) == 1, done.stdout
    assert {p.name for p in out.iterdir()} == {
        'sim_swingup.csv', 'leaderboard_entry.csv', 'timeseries.png'}
    # The score, recomputed by the published formula from the CSV alone.
    columns = read_trajectory(out / 'sim_swingup.csv')
    params = protocols.protocol('v2', robot).params
    values = criteria(columns, params.l1, params.l2)
    succeeded = values['swingup_time'] < columns['time'][-1]
    assert succeeded
    assert abs(float(found[0]) - score_v2(values, succeeded)) < 1e-6
    with open(out / 'leaderboard_entry.csv', newline='') as f:
        header, row = list(csv.reader(f))
    assert header[:3] == ['Controller', 'Short Controller Description', 'Swingup Success']
    assert header[-2:] == ['RealAI Score', 'Username']
    assert row[2] == '1/1' and float(row[-2]) == pytest.approx(float(found[0]), abs=5e-4)


@pytest.mark.in_process
@pytest.mark.parametrize('args, message, code', [
    (['simulation', '--robot', 'cartpole', '--output', 'x'], 'invalid choice', 2),
    (['simulation', '--robot', 'acrobot'], 'the following arguments are required', 2),
    (['simulation', '--robot', 'acrobot', '--output', '/proc/nope/x'], 'cannot create', 1),
    (['simulation', '--robot', 'acrobot', '--output', 'x', '--duration', '5'],
     '--duration and --seed are for --version v3', 2),
    (['simulation', '--version', 'v3', '--robot', 'acrobot', '--output', 'x', '--duration',
      '0.001'], 'a run must be at least', 1),
    (['robustness', '--version', 'v3', '--robot', 'acrobot', '--output', 'x'],
     'invalid choice', 2),
    (['simulation', '--robot', 'acrobot', '--output', 'x', '--controller', 'tvlqr', '--node',
      'c', '--start'], '--start: tvlqr runs in process only', 2),
])
def test_bad_input_is_one_message_and_no_traceback(tmp_path, args, message, code):
    done = run_tool('benchmark', *args, cwd=tmp_path)
    assert done.returncode == code
    assert message in done.stderr and 'Traceback' not in done.stderr, done.stderr


@pytest.mark.in_process
def test_robustness_writes_its_runs_and_the_mean_of_its_criteria(tmp_path):
    out = tmp_path / 'rob'
    done = run_tool('benchmark', 'robustness', '--robot', 'acrobot', '--points', '2',
                    '--repetitions', '2', '--perturbations', '2', '--workers', '2',
                    '--output', str(out), timeout=300)
    assert done.returncode == 0, done.stderr
    assert {p.name for p in out.iterdir()} == {
        'robustness.csv', 'leaderboard_entry.csv', 'robustness.png'}
    with open(out / 'robustness.csv', newline='') as f:
        runs = list(csv.DictReader(f))
    # 10 model parameters x 2, 2 x 2 twice, 2, 2 and 2 perturbation runs.
    assert len(runs) == 20 + 4 + 4 + 2 + 2 + 2
    assert [int(r['seed']) for r in runs] == sorted(int(r['seed']) for r in runs)
    with open(out / 'leaderboard_entry.csv', newline='') as f:
        header, row = list(csv.reader(f))
    percents = [float(v) for v in row[2:8]]
    assert float(row[8]) == pytest.approx(sum(percents) / 600.0, abs=1e-3)
    score = float(re.findall(r'^score: (\S+)$', done.stdout, re.MULTILINE)[0])
    assert score == pytest.approx(float(row[8]), abs=5e-4)
    assert 'Traceback' not in done.stderr


def test_a_ros_controller_runs_the_robustness_battery_as_in_process_bit_for_bit(
        tmp_path, namespace):
    # One point a criterion: b1 = -0.1 and cf1 = -0.2 among them, so the sims take losses
    # that put energy in; noise, a slow motor, a delay and pulses on the sims' models.
    small = ('--robot', 'pendubot', '--points', '1', '--repetitions', '1',
             '--perturbations', '1')
    done = run_tool('benchmark', 'robustness', *small, '--output', str(tmp_path / 'in'),
                    timeout=300)
    assert done.returncode == 0, done.stderr
    # One lane's controller is stopped mid-battery (SIGSTOP) until its lane names the
    # wait that saw no progress and runs the case again; then it goes on (SIGCONT).
    with open(tmp_path / 'out', 'w') as out, open(tmp_path / 'err', 'w') as err:
        process = subprocess.Popen(
            [executable('benchmark'), 'robustness', *small, '--output', str(tmp_path / 'ros'),
             '--node', 'dpend_swingup', '--start', '--sims', '2', '--namespace', namespace],
            stdout=out, stderr=err)
    try:
        # The battery's own error ends the wait at once.
        wait_until(lambda: process.poll() is not None or re.search(
            r'\b([3-9]|1[0-5])/15\b', (tmp_path / 'err').read_text()),
            600, what='three runs of the battery (its progress bar)')
        assert process.poll() is None, (tmp_path / 'err').read_text()[-4000:]
        controller, = [p for p in running_with(f'__ns:={namespace}_0')
                       if b'swingup' in open(f'/proc/{p}/cmdline', 'rb').read()]
        os.kill(controller, signal.SIGSTOP)
        try:
            wait_until(lambda: process.poll() is not None
                       or 'again' in (tmp_path / 'err').read_text(), 300,
                       what='the lane to name its stuck wait and run the case again')
        finally:
            os.kill(controller, signal.SIGCONT)
        assert process.wait(600) == 0, (tmp_path / 'err').read_text()[-4000:]
    finally:
        if process.poll() is None:
            process.kill()
    stdout, stderr = (tmp_path / 'out').read_text(), (tmp_path / 'err').read_text()
    assert 'Traceback' not in stderr and 'with 2 lockstep sim(s)' in stdout
    # The stopped lane named its wait; on a loaded machine a slow wait of either lane may
    # be named and run again as well.
    again = [line for line in stderr.splitlines() if 'again' in line]
    assert any(f'{namespace}_0:' in line and 'waited' in line for line in again), again
    # The controller keeps the nominal plant and starts each run afresh (~/reset), as a
    # controller made anew in process: every final state is the same, bit for bit.
    ours = (tmp_path / 'ros' / 'robustness.csv').read_text()
    assert ours == (tmp_path / 'in' / 'robustness.csv').read_text()
    with open(tmp_path / 'ros' / 'robustness.csv', newline='') as f:
        runs = list(csv.DictReader(f))
    assert len(runs) == 15 and {r['criterion'] for r in runs} == set(robustness.ROBUSTNESS)
    assert {(r['name'], float(r['value'])) for r in runs} >= {('b1', -0.1), ('cf1', -0.2)}
    assert all(r['final_pos1'] != 'nan' for r in runs)
    row = (tmp_path / 'ros' / 'leaderboard_entry.csv').read_text().splitlines()[1]
    assert row.startswith('dpend_swingup,')
    assert not running_with(f'__ns:={namespace}_'), 'the battery stops its sims and controllers'


def test_a_killed_battery_leaves_no_lane_sim_or_controller_running(tmp_path, namespace):
    process = subprocess.Popen(
        [executable('benchmark'), 'robustness', '--robot', 'acrobot', '--points', '1',
         '--repetitions', '1', '--perturbations', '1', '--output', str(tmp_path),
         '--node', 'dpend_swingup', '--start', '--sims', '2', '--namespace', namespace],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        # Both lanes' sims up: each lane is a process of its own, with its children.
        wait_until(lambda: running_with(f'__ns:={namespace}_0')
                   and running_with(f'__ns:={namespace}_1'), 60, what='two lanes')
        process.kill()  # no Ctrl-C, no stop event: the lanes must see their parent gone
        process.wait(10)
        wait_until(lambda: not running_with(f'__ns:={namespace}_'), 60,
                   what='the lanes, their sims and controllers stopped')
    finally:
        if process.poll() is None:
            process.kill()
        for pid in running_with(f'__ns:={namespace}_'):
            os.kill(pid, signal.SIGKILL)


def running_with(text):
    """Return the pids of the processes whose command line holds ``text``."""
    found = []
    for pid in filter(str.isdigit, os.listdir('/proc')):
        try:
            with open(f'/proc/{pid}/cmdline', 'rb') as f:
                if text.encode() in f.read():
                    found.append(int(pid))
        except OSError:
            pass  # gone meanwhile
    return found


@pytest.mark.in_process
@pytest.mark.parametrize('controller', entries.BATCHED)
def test_the_batched_battery_and_the_per_step_loops_write_the_same_runs(tmp_path, controller):
    robot = next(r for r in ('acrobot', 'pendubot')
                 if entries.offers(controller, protocols.protocol('v2', r)))
    small = ('--robot', robot, '--points', '1', '--repetitions', '2',
             '--perturbations', '2', '--seed', '5', '--controller', controller)
    for engine, workers in (('loop', '2'), ('batch', '1'), ('batch', '2')):
        done = run_tool('benchmark', 'robustness', *small, '--engine', engine, '--workers',
                        workers, '--output', str(tmp_path / f'{engine}{workers}'), timeout=300)
        assert done.returncode == 0, done.stderr
        assert f'with {workers} worker(s), {engine}' in done.stdout
    loop = (tmp_path / 'loop2' / 'robustness.csv').read_text()
    assert loop == (tmp_path / 'batch1' / 'robustness.csv').read_text()
    assert loop == (tmp_path / 'batch2' / 'robustness.csv').read_text()
    row = (tmp_path / 'batch2' / 'leaderboard_entry.csv').read_text().splitlines()[1]
    assert row.startswith(f'{controller},')


@pytest.mark.in_process
def test_the_tvlqr_controller_scores_above_the_published_tvlqr_on_simulation_v2(tmp_path):
    done = simulate(tmp_path / 'tv', 'pendubot', '--controller', 'tvlqr')
    score = float(re.findall(r'^score: (\S+)$', done.stdout, re.MULTILINE)[0])
    assert score > protocols.PUBLISHED_V2['pendubot']['TVLQR']
    # Scored by the published formula from the CSV alone, as any entry is.
    columns = read_trajectory(tmp_path / 'tv' / 'sim_swingup.csv')
    params = protocols.protocol('v2', 'pendubot').params
    values = criteria(columns, params.l1, params.l2)
    assert abs(score - score_v2(values, values['swingup_time'] < columns['time'][-1])) < 1e-6


@pytest.mark.in_process
def test_robustness_v1_runs_five_criteria_on_its_own_plant(tmp_path):
    out = tmp_path / 'rob1'
    done = run_tool('benchmark', 'robustness', '--version', 'v1', '--robot', 'pendubot',
                    '--points', '2', '--repetitions', '1', '--output', str(out), timeout=300)
    assert done.returncode == 0, done.stderr
    with open(out / 'robustness.csv', newline='') as f:
        runs = list(csv.DictReader(f))
    assert len(runs) == 20 + 2 + 2 + 2 + 2
    assert 'perturbation' not in {r['criterion'] for r in runs}
    with open(out / 'leaderboard_entry.csv', newline='') as f:
        header, row = list(csv.reader(f))
    assert 'Perturbations [%]' not in header and len(row) == len(header) == 9
    assert float(row[7]) == pytest.approx(sum(float(v) for v in row[2:7]) / 500.0, abs=1e-3)


@pytest.mark.in_process
def test_ctrl_c_keeps_the_robustness_runs_done(tmp_path):
    out = tmp_path / 'rob'
    log = tmp_path / 'stderr.txt'
    with open(log, 'w') as err:
        process = subprocess.Popen(
            [executable('benchmark'), 'robustness', '--robot', 'pendubot', '--output',
             str(out)], stdout=subprocess.PIPE, stderr=err, text=True)
        try:
            wait_until(lambda: re.search(r'\b([1-9]\d*)/722\b', log.read_text()),
                       60, what='some runs done')
            process.send_signal(signal.SIGINT)
            stdout, _ = process.communicate(timeout=60)
        finally:
            if process.poll() is None:
                process.kill()
    assert process.returncode == 130
    assert 'interrupted' in stdout and 'Traceback' not in log.read_text()
    with open(out / 'robustness.csv', newline='') as f:
        runs = list(csv.DictReader(f))
    assert 0 < len(runs) < 722
    # No overall score from part of a battery: it and the unfinished criteria are blank,
    # and the criteria are named.
    with open(out / 'leaderboard_entry.csv', newline='') as f:
        entry = dict(zip(*csv.reader(f)))
    assert entry['Overall Robustness Score'] == '' and entry['Perturbations [%]'] == ''
    assert 'did not finish' in stdout and 'perturbation' in stdout.split('score: ')[-1]


#: Machines a score must not depend on: OpenBLAS's kernels and threads, and numpy's SIMD
#: dispatch (its AVX2, FMA and AVX-512 paths off), as test_linalg has them for the gains.
MACHINES = [
    {'OPENBLAS_CORETYPE': 'Haswell', 'OPENBLAS_NUM_THREADS': '1'},
    {'OPENBLAS_CORETYPE': 'SandyBridge', 'OPENBLAS_NUM_THREADS': '2'},
    {'OPENBLAS_CORETYPE': 'Nehalem', 'OPENBLAS_NUM_THREADS': '2'},
    {'NPY_DISABLE_CPU_FEATURES': 'X86_V3 X86_V4', 'OPENBLAS_NUM_THREADS': '1'},
]


@pytest.mark.in_process
def test_the_benchmarks_files_are_the_same_bytes_on_every_kernel_and_thread_count(tmp_path):
    # The simulation protocol with the TVLQR (its gains through a Riccati pass along the
    # plan) and with the learned policy (its network's products and sums), a knocked v3
    # run of the global controller (its samples, rollouts and weights), and a battery of
    # every criterion, batched on two workers, with both controllers: every file byte for
    # byte the same.
    small = ('--points', '1', '--repetitions', '1', '--perturbations', '2')

    def files_of(k):
        machine = MACHINES[k]
        env = dict(os.environ, **machine)
        out = tmp_path / str(k)
        for args in (('simulation', '--robot', 'acrobot', '--controller', 'tvlqr',
                      '--output', str(out / 'sim')),
                     ('simulation', '--robot', 'pendubot', '--controller', 'policy',
                      '--output', str(out / 'policy')),
                     ('simulation', '--version', 'v3', '--robot', 'pendubot', '--duration',
                      '6', '--seed', '2', '--controller', 'mppi', '--output', str(out / 'v3')),
                     ('robustness', '--robot', 'acrobot', '--controller', 'tvlqr', *small,
                      '--workers', '2', '--output', str(out / 'tvlqr')),
                     ('robustness', '--robot', 'pendubot', *small, '--output',
                      str(out / 'swingup'))):
            done = run_tool('benchmark', *args, env=env, timeout=300)
            assert done.returncode == 0, (machine, done.stderr)
        return {name: (out / name).read_bytes() for name in (
            'sim/sim_swingup.csv', 'sim/leaderboard_entry.csv', 'policy/sim_swingup.csv',
            'v3/sim_swingup.csv',
            'tvlqr/robustness.csv',
            'tvlqr/leaderboard_entry.csv', 'swingup/robustness.csv')}
    # Two machines at a time: the runs are processes of their own.
    with concurrent.futures.ThreadPoolExecutor(2) as pool:
        outputs = list(pool.map(files_of, range(len(MACHINES))))
    for machine, files in zip(MACHINES[1:], outputs[1:]):
        for name, data in files.items():
            assert data == outputs[0][name], (machine, name)
