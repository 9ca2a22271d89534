"""The installed `benchmark` command: the leaderboard's files, its score, and bad input."""

import csv
import re

from dpend_ros.core import leaderboard
from processes import run_tool
import pytest
from realaigym_reference import criteria, read_trajectory, score_v2


@pytest.mark.parametrize('robot', leaderboard.ROBOTS)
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
    params = leaderboard.protocol('v2', robot).params
    values = criteria(columns, params.l1, params.l2)
    succeeded = values['swingup_time'] < columns['time'][-1]
    assert succeeded
    assert abs(float(found[0]) - score_v2(values, succeeded)) < 1e-6
    with open(out / 'leaderboard_entry.csv', newline='') as f:
        header, row = list(csv.reader(f))
    assert header[:3] == ['Controller', 'Short Controller Description', 'Swingup Success']
    assert header[-2:] == ['RealAI Score', 'Username']
    assert row[2] == '1/1' and float(row[-2]) == pytest.approx(float(found[0]), abs=5e-4)


@pytest.mark.parametrize('args, message, code', [
    (['simulation', '--robot', 'cartpole', '--output', 'x'], 'invalid choice', 2),
    (['simulation', '--robot', 'acrobot'], 'the following arguments are required', 2),
    (['simulation', '--robot', 'acrobot', '--output', '/proc/nope/x'], 'cannot create', 1),
])
def test_bad_input_is_one_message_and_no_traceback(tmp_path, args, message, code):
    done = run_tool('benchmark', *args, cwd=tmp_path)
    assert done.returncode == code
    assert message in done.stderr and 'Traceback' not in done.stderr, done.stderr
