"""The installed `chaos` command: its figures, grids, clusters, Ctrl-C and bad input."""

import csv
import json
import re
import signal
import subprocess
import time

from dpend_ros.core.chaos import analysis
from dpend_ros.core.model import physics
from dpend_ros.core.simulation import fields
from hypothesis import given, HealthCheck, settings, strategies as st
import numpy as np
from processes import executable
import pytest
from recordings import recorded_rows


def chaos(*args, cwd, timeout=120):
    return subprocess.run([executable('chaos'), *map(str, args)], cwd=cwd, timeout=timeout,
                          capture_output=True, text=True)


def test_flipmap_writes_the_figure_and_the_grid(tmp_path):
    run = chaos('flipmap', '--grid', 12, 10, '--t-max', 4, '--output', 'fm', cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    assert 'flipmap: 12 x 10 starts' in run.stdout and 'ruled out by energy' in run.stdout
    grid = np.load(tmp_path / 'fm.npy')
    phi1, phi2 = np.linspace(-3, 3, 12), np.linspace(-3, 3, 10)
    expected = analysis.flip_times(
        analysis.FlipTile(tuple(phi1), tuple(phi2), 0, physics.Params(), 0.01, 4.0))
    np.testing.assert_array_equal(grid, expected)
    meta = json.loads((tmp_path / 'fm.json').read_text())
    assert meta['rows_done'] == 10 and meta['interrupted'] is False
    assert (tmp_path / 'fm.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_a_local_cluster_gives_the_same_grid_exactly(tmp_path):
    args = ('flipmap', '--grid', 16, '--t-max', 3, '--rows-per-tile', 2)
    alone = chaos(*args, '--output', 'alone', cwd=tmp_path)
    cluster = chaos(*args, '--workers', 2, '--output', 'cluster', cwd=tmp_path)
    assert alone.returncode == 0 and cluster.returncode == 0, cluster.stderr
    assert 'on a LocalCluster of 2 workers' in cluster.stdout
    np.testing.assert_array_equal(np.load(tmp_path / 'alone.npy'),
                                  np.load(tmp_path / 'cluster.npy'))


@pytest.mark.parametrize('where', [[], ['--workers', '2']])
def test_ctrl_c_keeps_the_rows_that_are_done(tmp_path, where):
    process = subprocess.Popen(
        [executable('chaos'), 'flipmap', '--grid', '60', '--t-max', '300', '--rows-per-tile',
         '1', '--output', 'partial', *where], cwd=tmp_path, stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True)
    try:
        # tqdm reports each row as it is done; interrupt once a few are.
        deadline = time.monotonic() + 60
        seen = ''
        while not re.search(r'\| ([3-9]|[1-5][0-9])/60', seen):
            assert time.monotonic() < deadline, seen
            seen += process.stderr.read(1)
        process.send_signal(signal.SIGINT)
        out, err = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 130
    assert 'interrupted: kept the' in err and 'Traceback' not in err + seen
    grid = np.load(tmp_path / 'partial.npy')
    done = ~np.isnan(grid).any(axis=1)
    assert 3 <= done.sum() < 60 and np.isnan(grid[~done]).all()
    assert json.loads((tmp_path / 'partial.json').read_text())['interrupted'] is True


def test_lyapunov_poincare_and_divergence_commands(tmp_path):
    run = chaos('lyapunov', '--t-max', 50, cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    assert 'lambda_max = ' in run.stdout and (tmp_path / 'lyapunov.png').exists()
    run = chaos('lyapunov', '--map', '--grid', 3, '--t-max', 20, '--output', 'map',
                cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    assert np.isfinite(np.load(tmp_path / 'map.npy')).all()
    run = chaos('poincare', '--starts', 3, '--t-max', 60, cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    sections = np.load(tmp_path / 'poincare.npz')
    assert len(sections.files) == 3 and all(len(sections[k]) > 5 for k in sections.files)
    run = chaos('divergence', '--copies', 4, '--t-max', 20, cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    assert 'divergence: slope' in run.stdout and (tmp_path / 'divergence.png').exists()


def test_poincare_from_a_recorder_csv(tmp_path):
    rows = recorded_rows((2.0, 2.5, 0.0, 0.0), 10, 60000)
    path = tmp_path / 'run.csv'
    with open(path, 'w', newline='') as f:
        writer = csv.writer(f)
        writer.writerow(fields.PHASE_FIELDS)
        for row in rows:
            writer.writerow([repr(row[name]) for name in fields.PHASE_FIELDS])
    run = chaos('poincare', '--csv', path, '--output', 'from_csv', cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    points = np.load(tmp_path / 'from_csv.npz')['start_0']
    np.testing.assert_allclose(points, analysis.section_of_samples(rows), rtol=0, atol=0)
    assert len(points) > 10


@pytest.mark.parametrize('args, message', [
    (['flipmap', '--grid', '0'], 'must be >= 1'),
    (['flipmap', '--dt', '-1'], 'must be > 0'),
    (['flipmap', '--phi1-range', '3', '-3'], 'LOW < HIGH'),
    (['flipmap', '--grid', '2', '3', '4'], 'N or N1 N2'),
    (['flipmap', '--m1', 'nan'], 'must be finite'),
    (['flipmap', '--workers', '2', '--scheduler', 'tcp://127.0.0.1:1'], 'not allowed with'),
    (['lyapunov', '--start', '1', '2', '3'], 'phi1 phi2 [omega1 omega2]'),
    (['lyapunov', '--t-max', '0.5'], 'at least 20 renormalisations'),
    (['lyapunov', '--renorm', '0.001'], 'must be at least dt'),
    (['lyapunov', '--map', '--renorm', '0.001'], 'must be at least dt'),
    (['poincare', '--csv', 'missing.csv'], 'cannot read missing.csv'),
    (['poincare', '--energy', '-100'], 'no start on the section reaches'),
    (['divergence', '--integrator', 'euler'], 'invalid choice'),
    (['spin'], 'invalid choice'),
    ([], 'required'),
])
def test_bad_arguments_exit_2_with_the_reason(tmp_path, args, message):
    run = chaos(*args, cwd=tmp_path)
    assert run.returncode == 2, run
    assert message in run.stderr and 'Traceback' not in run.stderr


def test_an_unreachable_scheduler_is_named(tmp_path):
    run = chaos('flipmap', '--grid', 4, '--scheduler', 'tcp://127.0.0.1:9', cwd=tmp_path,
                timeout=60)
    assert run.returncode == 1
    assert 'cannot reach the Dask scheduler at tcp://127.0.0.1:9' in run.stderr
    assert 'Traceback' not in run.stderr


@pytest.mark.parametrize('command', ['flipmap', 'lyapunov', 'poincare', 'divergence'])
def test_every_subcommand_has_help(tmp_path, command):
    run = chaos(command, '--help', cwd=tmp_path)
    assert run.returncode == 0 and '--output' in run.stdout and '--dt' in run.stdout


@settings(max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.binary(max_size=400) | st.lists(
    st.lists(st.floats() | st.sampled_from([0.0, 1.0, -1.0, 1e308]),
             min_size=len(fields.PHASE_FIELDS), max_size=len(fields.PHASE_FIELDS)),
    max_size=6).map(lambda rows: '\n'.join(
        [','.join(fields.PHASE_FIELDS)] + [','.join(map(repr, r)) for r in rows]).encode()))
def test_poincare_of_any_file_is_a_section_or_exit_1_or_2(tmp_path, content):
    from dpend_ros.tools import chaos as chaos_tool
    path = tmp_path / 'any.csv'
    path.write_bytes(content)
    with pytest.raises(SystemExit) as ended:
        chaos_tool.main(['chaos', 'poincare', '--csv', str(path), '--output',
                         str(tmp_path / 'section')])
    assert ended.value.code in (0, 1, 2)
