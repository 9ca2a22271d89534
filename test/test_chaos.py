"""The chaos tools: against the scalar core, against known behaviour, and as a command."""

import csv
import json
import math
import re
import signal
import subprocess
import time

from conftest import executable
from dpend_ros import analysis, ensemble, phase_state, physics
from dpend_ros.simulation import InitialConditions, Simulation
import numpy as np
import pytest

PARAMS = physics.Params()
CHAOTIC = physics.state_from_omega(2.0, 2.5, 0.0, 0.0, PARAMS)
REGULAR = physics.state_from_omega(0.1, 0.1, 0.0, 0.0, PARAMS)


def chaos(*args, cwd, timeout=120):
    return subprocess.run([executable('chaos'), *map(str, args)], cwd=cwd, timeout=timeout,
                          capture_output=True, text=True)


def scalar_flip_time(phi1, phi2, dt, t_max):
    state = physics.state_from_omega(phi1, phi2, 0.0, 0.0, PARAMS)
    step = physics.make_rk4_step(PARAMS, dt)
    for n in range(1, int(round(t_max / dt)) + 1):
        state = step(state)
        if abs(state[0]) > math.pi or abs(state[1]) > math.pi:
            return n * dt
    return math.inf


def test_flip_times_are_the_scalar_cores():
    phi1 = np.linspace(-3.0, 3.0, 9)
    phi2 = np.linspace(-3.0, 3.0, 7)
    tile = analysis.FlipTile(tuple(phi1), tuple(phi2), 0, PARAMS, 0.01, 8.0)
    times = analysis.flip_times(tile)
    for i, a in enumerate(phi2):
        for j, b in enumerate(phi1):
            assert times[i, j] == scalar_flip_time(b, a, 0.01, 8.0), (b, a)
    assert np.isfinite(times).sum() > 10 and np.isinf(times).sum() > 10


def test_the_energy_criterion_only_skips_starts_that_cannot_flip():
    # For equal masses and lengths it is the known 2 cos phi1 + cos phi2 > 1.
    rng = np.random.default_rng(5)
    phi1, phi2 = rng.uniform(-3.0, 3.0, (2, 2000))
    np.testing.assert_array_equal(analysis.can_flip(phi1, phi2, PARAMS),
                                  2 * np.cos(phi1) + np.cos(phi2) <= 1)
    # Starts just inside the bound, integrated anyway, never flip.
    excluded = ~analysis.can_flip(phi1, phi2, PARAMS)
    for b, a in list(zip(phi1[excluded], phi2[excluded]))[:5]:
        assert scalar_flip_time(b, a, 0.01, 20.0) == math.inf


def test_lyapunov_regular_chaotic_and_independent_of_dt():
    regular = analysis.lyapunov(np.array([REGULAR]), PARAMS, 0.01, 200.0)
    assert abs(regular.exponent[0]) < 0.05
    coarse = analysis.lyapunov(np.array([CHAOTIC]), PARAMS, 0.01, 200.0)
    fine = analysis.lyapunov(np.array([CHAOTIC]), PARAMS, 0.005, 200.0)
    assert coarse.exponent[0] > 0.5 and fine.exponent[0] > 0.5
    # Halving dt moves the estimate by less than the two stated errors together.
    assert abs(coarse.exponent[0] - fine.exponent[0]) <= coarse.error[0] + fine.error[0]
    assert coarse.running.shape == (1, len(coarse.times))


def test_lyapunov_map_is_each_starts_own_estimate():
    tile = analysis.LyapunovTile((0.3, 2.0), (0.3, 2.5), 0, PARAMS, 0.01, 30.0)
    grid = analysis.lyapunov_tile(tile)
    for i, a in enumerate((0.3, 2.5)):
        for j, b in enumerate((0.3, 2.0)):
            one = analysis.lyapunov(np.array([physics.state_from_omega(b, a, 0, 0, PARAMS)]),
                                    PARAMS, 0.01, 30.0)
            assert grid[i, j] == one.exponent[0]


def test_divergence_slope_agrees_with_the_lyapunov_exponent():
    result = analysis.divergence(np.array(CHAOTIC), PARAMS, 0.01, 30.0)
    exponent = analysis.lyapunov(np.array([CHAOTIC]), PARAMS, 0.01, 200.0).exponent[0]
    assert result.slope == pytest.approx(exponent, rel=0.3)
    assert result.separations.shape == (10, len(result.times))
    with pytest.raises(ValueError, match='never grew'):
        analysis.divergence(np.array(REGULAR), PARAMS, 0.01, 10.0)


def test_poincare_regular_curve_and_chaotic_area():
    starts = np.array([physics.state_from_omega(0.5, 0.5, 0, 0, PARAMS), CHAOTIC])
    regular, chaotic = analysis.section_of_starts(starts, PARAMS, 0.01, 1200.0)
    assert len(regular) > 300 and len(chaotic) > 300
    assert np.all(regular[:, 0] % (2 * math.pi) == 0.0)
    assert analysis.correlation_dimension(regular[:, [1, 3]]) < 1.3  # a closed curve
    assert analysis.correlation_dimension(chaotic[:, [1, 3]]) > 1.6  # an area


def recorded_rows(start, every, steps, dt=1e-3, **params):
    """Return samples as the recorder writes them, every ``every`` steps of dt."""
    sim = Simulation(physics.Params(**params), InitialConditions(*start), dt,
                     publish_rate=1.0 / (every * dt), command_timeout=0.0)
    rows = [dict(zip(phase_state.FIELDS, phase_state.row(sim.sample())))]
    while len(rows) <= steps // every:
        for sample in sim.advance(sim.next_sample_time(), 10 ** 6):
            rows.append(dict(zip(phase_state.FIELDS, phase_state.row(sample))))
    return rows


def test_crossings_are_interpolated_to_fourth_order():
    start = (2.0, 2.5, 0.0, 0.0)
    exact = analysis.section_of_samples(recorded_rows(start, 1, 4000))
    errors = []
    for every in (10, 20):
        points = analysis.section_of_samples(recorded_rows(start, every, 4000))
        assert len(points) == len(exact)
        errors.append(np.max(np.abs(points[:, 1:] - exact[:, 1:])))
    # Halving the spacing cuts the error by about 2^4; the nearest sample is far worse.
    assert errors[1] / errors[0] > 8.0, errors
    rows = recorded_rows(start, 10, 4000)
    nearest = min(rows, key=lambda r: abs(math.remainder(r['phi1'], 2 * math.pi)))
    assert errors[0] * 100 < abs(nearest['phi2'] - exact[0, 1]) + abs(nearest['p2'] - exact[0, 3])


def test_starts_at_energy_lie_on_the_section_at_that_energy():
    energy = physics.hamiltonian(physics.state_from_omega(1.0, 1.0, 0, 0, PARAMS), PARAMS)
    starts = analysis.starts_at_energy(energy, analysis.section_span(energy, PARAMS, 6),
                                       PARAMS)
    assert len(starts) == 6
    np.testing.assert_allclose(ensemble.hamiltonians(starts, PARAMS), energy, rtol=1e-12)
    assert np.all(ensemble.omegas(starts, PARAMS)[:, 0] > 0)


# The command --------------------------------------------------------------------------


def test_flipmap_writes_the_figure_and_the_grid(tmp_path):
    run = chaos('flipmap', '--grid', 12, 10, '--t-max', 4, '--output', 'fm', cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    assert 'flipmap: 12 x 10 starts' in run.stdout and 'ruled out by energy' in run.stdout
    grid = np.load(tmp_path / 'fm.npy')
    phi1, phi2 = np.linspace(-3, 3, 12), np.linspace(-3, 3, 10)
    expected = analysis.flip_times(
        analysis.FlipTile(tuple(phi1), tuple(phi2), 0, PARAMS, 0.01, 4.0))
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
        writer.writerow(phase_state.FIELDS)
        for row in rows:
            writer.writerow([repr(row[name]) for name in phase_state.FIELDS])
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
