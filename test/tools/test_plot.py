"""The installed `plot` command on bad input, and its helpers (a recording: test_recorder)."""

import csv
import math

from dpend_ros.core.simulation import fields
from dpend_ros.tools import plot
from dpend_ros.tools.plot import energy_drift, wrap
from hypothesis import given, HealthCheck, settings, strategies as st
from processes import run_tool
import pytest

PNG_SIGNATURE = b'\x89PNG\r\n\x1a\n'


@pytest.mark.parametrize('content, message', [
    ('', 'is empty'),
    ('t,phi1,phi2,omega1,omega2,p1,p2,H\n', 'has a header but no samples'),
    ('t,phi1,phi2,omega1,p1,p2\n0,0,0,0,0,0\n', 'lacks the column(s) omega2, H'),
    ('t,phi1,phi2,omega1,omega2,H\n0,0,0,0,zero,0\n', ':2: could not convert string'),
    ('t,phi1,phi2,omega1,omega2,H\n0,0,0,0,0,0\n0,0,0\n', ':3: 3 fields, expected 6'),
])
def test_bad_csv_fails_cleanly(tmp_path, content, message):
    path = tmp_path / 'bad.csv'
    path.write_text(content)
    result = run_tool('plot', str(path), '-o', str(tmp_path / 'bad.png'))
    assert result.returncode == 1
    assert message in result.stderr and 'Traceback' not in result.stderr, result.stderr
    assert not (tmp_path / 'bad.png').exists()


def test_missing_and_binary_files_fail_cleanly(tmp_path):
    result = run_tool('plot', str(tmp_path / 'none.csv'))
    assert result.returncode == 1 and 'No such file or directory' in result.stderr
    binary = tmp_path / 'bin.csv'
    binary.write_bytes(b'\xff\xfe\x00\x01' * 100)
    result = run_tool('plot', str(binary))
    assert result.returncode == 1 and 'Traceback' not in result.stderr, result.stderr
    result = run_tool('plot', )
    assert result.returncode == 2 and 'usage' in result.stderr


def test_unwritable_output_fails_cleanly(tmp_path):
    path = tmp_path / 'ok.csv'
    path.write_text('t,phi1,phi2,omega1,omega2,H\n0,1,2,0,0,-5\n0.1,1,2,0,0,-5\n')
    result = run_tool('plot', str(path), '-o', str(tmp_path / 'no' / 'dir.png'))
    assert result.returncode == 1 and 'cannot write' in result.stderr, result.stderr


def test_wrap_and_energy_segments():
    assert wrap(math.pi) == math.pi and wrap(-math.pi) == math.pi
    assert wrap(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    columns = {'t': [0, 1, 2, 3], 'H': [5.0, 5.5, 9.0, 8.0], 'episode': [0, 0, 1, 1]}
    assert energy_drift(columns) == [0.0, 0.5, 0.0, -1.0]


@settings(max_examples=200, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.binary(max_size=600) | st.text(max_size=600).map(str.encode))
def test_any_file_is_read_or_refused_cleanly(tmp_path, content):
    """The CSV reader on arbitrary bytes: the columns, or a PlotError that names the file."""
    path = tmp_path / 'any.csv'
    path.write_bytes(content)
    try:
        columns = plot.read_columns(str(path))
    except plot.PlotError as error:
        assert str(path) in str(error)
        return
    assert all(isinstance(v, float) for column in columns.values() for v in column)


@settings(max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(st.lists(st.floats() | st.sampled_from([0.0, 1.0, -1.0, 1e308]),
                         min_size=len(fields.PHASE_FIELDS),
                         max_size=len(fields.PHASE_FIELDS)), max_size=6))
def test_a_recorder_shaped_file_of_any_numbers_plots_or_fails_with_exit_1(tmp_path, rows):
    path = tmp_path / 'run.csv'
    with open(path, 'w', newline='') as f:
        writer = csv.writer(f)
        writer.writerow(fields.PHASE_FIELDS)
        writer.writerows([repr(v) for v in row] for row in rows)
    with pytest.raises(SystemExit) as ended:
        plot.main(['plot', str(path), '-o', str(tmp_path / 'out.png')])
    assert ended.value.code in (None, 0, 1)
