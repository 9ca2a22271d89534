"""The installed `plot` command on a real recording and on bad input."""

import math
import subprocess

from conftest import executable
from dpend_ros.plot import energy_drift, wrap
import pytest
from sim_helpers import sim_args, wait_until

PNG_SIGNATURE = b'\x89PNG\r\n\x1a\n'


def run_plot(*args):
    return subprocess.run([executable('plot'), *args], capture_output=True, text=True,
                          timeout=120)


def test_plot_of_a_recording(launch, namespace, tmp_path):
    csv_path = tmp_path / 'rec.csv'
    launch('sim', *sim_args(namespace, m2=2.0, l2=0.7, real_time_factor=4.0))
    recorder = launch('recorder', '--ros-args', '-r', f'__ns:={namespace}',
                      '-p', f'output_path:={csv_path}')
    wait_until(lambda: csv_path.exists() and len(csv_path.read_text().splitlines()) > 400)
    assert recorder.stop() == 0

    out_path = tmp_path / 'portrait.png'
    result = run_plot(str(csv_path), '-o', str(out_path), '--ros-args', '-r', '__ns:=/x')
    assert result.returncode == 0, result.stderr
    assert f'wrote {out_path}' in result.stdout
    data = out_path.read_bytes()
    assert data.startswith(PNG_SIGNATURE)
    from matplotlib import image
    pixels = image.imread(str(out_path))
    assert pixels.shape[0] == 1000 and pixels.shape[1] == 1200
    assert pixels.std() > 0.01, 'something was drawn'

    # Without -o the PNG goes beside the CSV.
    assert run_plot(str(csv_path)).returncode == 0
    assert (tmp_path / 'rec.png').read_bytes().startswith(PNG_SIGNATURE)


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
    result = run_plot(str(path), '-o', str(tmp_path / 'bad.png'))
    assert result.returncode == 1
    assert message in result.stderr and 'Traceback' not in result.stderr, result.stderr
    assert not (tmp_path / 'bad.png').exists()


def test_missing_and_binary_files_fail_cleanly(tmp_path):
    result = run_plot(str(tmp_path / 'none.csv'))
    assert result.returncode == 1 and 'No such file or directory' in result.stderr
    binary = tmp_path / 'bin.csv'
    binary.write_bytes(b'\xff\xfe\x00\x01' * 100)
    result = run_plot(str(binary))
    assert result.returncode == 1 and 'Traceback' not in result.stderr, result.stderr
    result = run_plot()
    assert result.returncode == 2 and 'usage' in result.stderr


def test_unwritable_output_fails_cleanly(tmp_path):
    path = tmp_path / 'ok.csv'
    path.write_text('t,phi1,phi2,omega1,omega2,H\n0,1,2,0,0,-5\n0.1,1,2,0,0,-5\n')
    result = run_plot(str(path), '-o', str(tmp_path / 'no' / 'dir.png'))
    assert result.returncode == 1 and 'cannot write' in result.stderr, result.stderr


def test_wrap_and_energy_segments():
    assert wrap(math.pi) == math.pi and wrap(-math.pi) == math.pi
    assert wrap(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    columns = {'t': [0, 1, 2, 3], 'H': [5.0, 5.5, 9.0, 8.0], 'episode': [0, 0, 1, 1]}
    assert energy_drift(columns) == [0.0, 0.5, 0.0, -1.0]
