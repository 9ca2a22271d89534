"""
`chaos`: measure the double pendulum's sensitive dependence on initial conditions.

    ros2 run dpend_ros chaos flipmap    [--grid 200] [--t-max 20] [--workers 2]
    ros2 run dpend_ros chaos lyapunov   [--start 2.0 2.5] [--map --grid 40]
    ros2 run dpend_ros chaos poincare   [--energy -5 --starts 8 | --start ... | --run RUN]
    ros2 run dpend_ros chaos divergence [--start 2.0 2.5] [--copies 10]

Each writes a PNG (and the raw numbers beside it) and prints what it measured. Grids
(flipmap, lyapunov --map) go tile by tile: in this process, on a Dask LocalCluster of
--workers processes, or on a running cluster at --scheduler. Ctrl-C keeps the tiles that
are done, writes them, and exits with 130.
"""

import argparse
from dataclasses import dataclass, field
import json
import math
import os
import sys
import time

from dpend_ros.core import cli
from dpend_ros.core.chaos import analysis
from dpend_ros.core.model import ensemble, ensemble_numba, physics
from dpend_ros.core.simulation import fields
import numpy as np

#: Exit code after Ctrl-C, as a shell reports a process that SIGINT ended.
INTERRUPTED = cli.INTERRUPTED
#: Angles (rad) of the start at rest whose energy the Poincare starts share by default:
#: low enough for regular islands, high enough for a chaotic sea around them.
POINCARE_DEFAULT = 1.0


class ChaosError(Exception):
    """A problem the user can fix (an unreachable scheduler, a bad CSV file)."""


# Arguments --------------------------------------------------------------------------


def _positive(text):
    value = _finite(text)
    if value <= 0.0:
        raise argparse.ArgumentTypeError(f'must be > 0, got {text}')
    return value


def _finite(text):
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'not a number: {text!r}') from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f'must be finite, got {text}')
    return value


def _physics_options(parser, dt):
    group = parser.add_argument_group('the pendulum and the integrator')
    for name, default, unit in (('m1', physics.DEFAULT_M1, 'kg'), ('m2', physics.DEFAULT_M2, 'kg'),
                                ('l1', physics.DEFAULT_L1, 'm'), ('l2', physics.DEFAULT_L2, 'm')):
        group.add_argument(f'--{name}', type=_positive, default=default,
                           help=f'{name}, {unit} (default {default})')
    group.add_argument('--g', type=_finite, default=physics.DEFAULT_G,
                       help=f'gravitational acceleration, m/s^2 (default {physics.DEFAULT_G})')
    group.add_argument('--dt', type=_positive, default=dt, help=f'step, s (default {dt})')
    group.add_argument('--integrator', choices=sorted(physics.INTEGRATORS),
                       default=physics.DEFAULT_INTEGRATOR, help='(default rk4)')


def _grid_options(parser, grid, t_max):
    group = parser.add_argument_group('the grid of starts at rest, and where it runs')
    group.add_argument('--grid', type=cli.count, nargs='+', default=[grid], metavar='N',
                       help=f'points along phi1 and phi2 (one N for both; default {grid})')
    group.add_argument('--phi1-range', type=_finite, nargs=2, default=[-3.0, 3.0],
                       metavar=('LOW', 'HIGH'), help='rad (default -3 3)')
    group.add_argument('--phi2-range', type=_finite, nargs=2, default=[-3.0, 3.0],
                       metavar=('LOW', 'HIGH'), help='rad (default -3 3)')
    group.add_argument('--t-max', type=_positive, default=t_max,
                       help=f'simulated time per start, s (default {t_max})')
    group.add_argument('--rows-per-tile', type=cli.count,
                       help='grid rows per unit of work (default: about 20 tiles, and at '
                            'least 4 per worker)')
    where = group.add_mutually_exclusive_group()
    where.add_argument('--workers', type=cli.count,
                       help='start a Dask LocalCluster of this many worker processes')
    where.add_argument('--scheduler', metavar='ADDRESS',
                       help='send the tiles to a running Dask scheduler, e.g. '
                            'tcp://host:8786 (each worker needs dpend_ros installed)')


def _start_option(parser, default, help_text):
    parser.add_argument('--start', type=_finite, nargs='+', default=list(default),
                        metavar='X', help=help_text)


def make_parser():
    """Return the argument parser of `chaos` and its subcommands."""
    parser = argparse.ArgumentParser(
        prog='chaos', description=__doc__.split('\n\n')[0].split(': ', 1)[1],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog='Run "chaos SUBCOMMAND --help" for the options of each.')
    commands = parser.add_subparsers(dest='command', required=True, metavar='SUBCOMMAND')

    flip = commands.add_parser(
        'flipmap', help='time until either rod first flips, over a grid of starts at rest',
        description='The time until either rod first flips over (|phi| passes pi), for a '
                    'grid of initial (phi1, phi2) at rest. Starts whose energy is too low '
                    'ever to flip are not integrated.')
    _grid_options(flip, 100, 20.0)
    _physics_options(flip, 0.01)
    flip.add_argument('--output', default='flipmap',
                      help='writes OUTPUT.png, OUTPUT.npy and OUTPUT.json (default flipmap)')
    flip.set_defaults(run=flipmap, parser=flip)

    lyap = commands.add_parser(
        'lyapunov', help="the largest Lyapunov exponent, by Benettin's method",
        description="The largest Lyapunov exponent of a start, by Benettin's method with "
                    'periodic renormalisation, with a convergence plot; --map computes it '
                    'over a grid of starts at rest.')
    _start_option(lyap, (2.0, 2.5), 'phi1 phi2 [omega1 omega2], rad and rad/s '
                                    '(default 2.0 2.5 0 0)')
    lyap.add_argument('--renorm', type=_positive, default=0.1,
                      help='renormalisation interval, s (default 0.1)')
    lyap.add_argument('--map', action='store_true', help='a grid of starts instead')
    _grid_options(lyap, 40, 100.0)
    _physics_options(lyap, 0.01)
    lyap.add_argument('--output', default='lyapunov',
                      help='writes OUTPUT.png (and OUTPUT.npy with --map)')
    lyap.set_defaults(run=lyapunov, parser=lyap)

    poincare = commands.add_parser(
        'poincare', help='the Poincare section phi1 = 0, omega1 > 0',
        description='The Poincare section phi1 = 0 (mod 2 pi) with omega1 > 0, plotted as '
                    '(phi2, p2): from several starts at one energy, from given starts, or '
                    'from a recorder CSV. Each crossing is interpolated between steps to '
                    'fourth order (cubic Hermite), not taken from the nearest sample.')
    source = poincare.add_mutually_exclusive_group()
    source.add_argument('--energy', type=_finite,
                        help='energy H of the starts, J (default: that of phi1 = phi2 = '
                             f'{POINCARE_DEFAULT} at rest)')
    source.add_argument('--start', type=_finite, nargs='+', action='append',
                        metavar='X', help='phi1 phi2 [omega1 omega2]; may be repeated')
    source.add_argument('--run', '--csv', dest='csv', metavar='RUN',
                        help='a recording (a recorder CSV, or a bag directory or .mcap '
                             'file): the section of the run it holds')
    poincare.add_argument('--starts', type=cli.count, default=8,
                          help='starts at the energy, spread over phi2 (default 8)')
    poincare.add_argument('--t-max', type=_positive, default=500.0,
                          help='simulated time per start, s (default 500)')
    _physics_options(poincare, 0.01)
    poincare.add_argument('--output', default='poincare',
                          help='writes OUTPUT.png and OUTPUT.npz (default poincare)')
    poincare.set_defaults(run=poincare_section, parser=poincare)

    div = commands.add_parser(
        'divergence', help='the separation of copies offset by epsilon, and its slope',
        description='Runs copies of a start offset by epsilon, plots their separation '
                    'against time on a log axis and fits its slope: the largest Lyapunov '
                    'exponent again, as a cross-check.')
    _start_option(div, (2.0, 2.5), 'phi1 phi2 [omega1 omega2] (default 2.0 2.5 0 0)')
    div.add_argument('--copies', type=cli.count, default=10, help='(default 10)')
    div.add_argument('--epsilon', type=_positive, default=1e-9,
                     help='initial offset in phase space (default 1e-9)')
    div.add_argument('--t-max', type=_positive, default=30.0, help='s (default 30)')
    _physics_options(div, 0.01)
    div.add_argument('--output', default='divergence', help='writes OUTPUT.png')
    div.set_defaults(run=divergence, parser=div)
    return parser


def _params(options, parser):
    try:
        return physics.Params(m1=options.m1, m2=options.m2, l1=options.l1, l2=options.l2,
                              g=options.g)
    except ValueError as error:
        parser.error(str(error))


def _start(values, params, parser):
    if len(values) not in (2, 4):
        parser.error(f'--start takes phi1 phi2 [omega1 omega2], got {len(values)} numbers')
    phi1, phi2, omega1, omega2 = (list(values) + [0.0, 0.0])[:4]
    return np.array(physics.state_from_omega(phi1, phi2, omega1, omega2, params))


def _axes(options, parser):
    if len(options.grid) > 2:
        parser.error(f'--grid takes N or N1 N2, got {len(options.grid)} numbers')
    n1, n2 = options.grid if len(options.grid) == 2 else options.grid * 2
    for name, (low, high) in (('phi1', options.phi1_range), ('phi2', options.phi2_range)):
        if not low < high:
            parser.error(f'--{name}-range must be LOW < HIGH, got {low} {high}')
    return (np.linspace(*options.phi1_range, n1), np.linspace(*options.phi2_range, n2))


# Running tiles ----------------------------------------------------------------------


def _rows_per_tile(options, rows):
    if options.rows_per_tile:
        return options.rows_per_tile
    tiles = max(20, 4 * (options.workers or 1))
    return max(1, math.ceil(rows / tiles))


@dataclass
class TileRun:
    """
    What a grid's run gave: the tiles' results by first row, and how it went.

    :param interrupted: Ctrl-C stopped it; the results hold the tiles done by then
    :param start_up_s: wall time (s) spent starting or reaching a cluster
    :param tiles_s: wall time (s) from the first tile sent to the last result (None
        when interrupted)
    """

    results: dict = field(default_factory=dict)
    interrupted: bool = False
    start_up_s: float = 0.0
    tiles_s: float = None

    def grid(self, tiles, rows, columns):
        """Return the (rows, columns) grid, NaN where not computed, and the rows done."""
        grid = np.full((rows, columns), np.nan)
        for tile in tiles:
            if tile.row0 in self.results:
                grid[tile.row0:tile.row0 + len(tile.phi2)] = self.results[tile.row0]
        return grid, int((~np.isnan(grid)).all(axis=1).sum())


def run_tiles(function, tiles, options, what):
    """
    Compute every tile, and return the :class:`TileRun`.

    In this process, on a LocalCluster of options.workers, or at options.scheduler.
    Ctrl-C (KeyboardInterrupt) stops it and keeps what is done.
    """
    from tqdm import tqdm
    run = TileRun()
    began = time.monotonic()
    bar = tqdm(total=sum(len(t.phi2) for t in tiles), unit='row', desc=what, file=sys.stderr)
    try:
        if options.workers or options.scheduler:
            _run_on_dask(function, tiles, options, run, bar)
        else:
            for tile in tiles:
                run.results[tile.row0] = function(tile)
                bar.update(len(tile.phi2))
            run.tiles_s = time.monotonic() - began
    except KeyboardInterrupt:
        run.interrupted = True
    finally:
        bar.close()
    return run


def _run_on_dask(function, tiles, options, run, bar):
    """
    Compute the tiles on Dask; Ctrl-C cancels what is left and raises KeyboardInterrupt.

    SIGINT only sets a flag here, read between short waits: raised inside Dask's own
    blocking calls, KeyboardInterrupt makes distributed log a traceback of its own
    (a NameError in its sync's cancel callback, seen in CI).
    """
    import signal
    import threading
    stop = threading.Event()
    in_main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, lambda *_: stop.set()) if in_main else None
    try:
        _run_on_client(function, tiles, options, run, bar, stop)
    finally:
        if in_main:
            signal.signal(signal.SIGINT, previous)
    if stop.is_set():
        raise KeyboardInterrupt


#: Seconds between two looks at the Ctrl-C flag while tiles run on Dask.
_POLL = 0.2


def _run_on_client(function, tiles, options, run, bar, stop):
    from dask.distributed import Client, LocalCluster, TimeoutError as DaskTimeout, wait
    began = time.monotonic()
    cluster = None
    try:
        if options.workers:
            # Loopback only, and no dashboard: nothing listens beyond this machine. The
            # workers are the parallelism: each one's compiled loops keep to its thread
            # (numba's threads, which wait awake, would contend for the cores).
            cluster = LocalCluster(n_workers=options.workers, threads_per_worker=1,
                                   processes=True, host='127.0.0.1', dashboard_address=None,
                                   env={ensemble_numba.THREADS: '1'})
            client = Client(cluster)
        else:
            client = Client(options.scheduler, timeout=10)
    except (OSError, TimeoutError) as error:
        if cluster is not None:
            cluster.close()
        if options.workers:
            raise ChaosError(f'cannot start a LocalCluster of {options.workers} workers on '
                             f'127.0.0.1: {error}') from None
        raise ChaosError(f'cannot reach the Dask scheduler at {options.scheduler}: '
                         f'{error}') from None
    run.start_up_s = time.monotonic() - began
    try:
        sent = time.monotonic()
        futures = client.map(function, tiles, pure=False)
        by_key = {future.key: tile for future, tile in zip(futures, tiles)}
        pending = set(futures)
        while pending and not stop.is_set():
            try:
                done, pending = wait(pending, timeout=_POLL, return_when='FIRST_COMPLETED')
            except (DaskTimeout, TimeoutError):
                continue
            for future in done:
                tile = by_key[future.key]
                run.results[tile.row0] = future.result()
                bar.update(len(tile.phi2))
        if stop.is_set():
            client.cancel(list(pending))
        else:
            run.tiles_s = time.monotonic() - sent
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _where(options):
    if options.workers:
        return f'a LocalCluster of {options.workers} workers'
    if options.scheduler:
        return f'the Dask cluster at {options.scheduler}'
    return 'this process'


# Subcommands ------------------------------------------------------------------------


def _figure():
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def flipmap(options, parser):
    params = _params(options, parser)
    phi1, phi2 = _axes(options, parser)
    per_tile = _rows_per_tile(options, len(phi2))
    tiles = analysis.grid_tiles(phi1, phi2, per_tile, lambda rows, r0: analysis.FlipTile(
        tuple(phi1), rows, r0, params, options.dt, options.t_max, options.integrator))
    began = time.monotonic()
    run = run_tiles(analysis.flip_times, tiles, options, 'flipmap')
    wall = time.monotonic() - began
    grid, done = run.grid(tiles, len(phi2), len(phi1))
    excluded = ~analysis.can_flip(*np.meshgrid(phi1, phi2), params)
    np.save(options.output + '.npy', grid)
    meta = {'phi1': phi1.tolist(), 'phi2': phi2.tolist(), 't_max': options.t_max,
            'dt': options.dt, 'integrator': options.integrator,
            'params': {n: getattr(params, n) for n in physics.CONSERVATIVE_NAMES},
            'rows_done': done, 'rows': len(phi2), 'interrupted': run.interrupted,
            'wall_time_s': wall, 'cluster_start_up_s': run.start_up_s, 'tiles_s': run.tiles_s,
            'where': _where(options),
            'values': 'flip time (s); inf: no flip within t_max; NaN: not computed'}
    with open(options.output + '.json', 'w') as f:
        json.dump(meta, f, indent=1)
    _draw_flipmap(grid, phi1, phi2, excluded, options, params)
    flipped = np.isfinite(grid) & (grid >= 0)
    start_up = f' ({run.start_up_s:.1f} s of it starting the cluster)' \
        if run.start_up_s else ''
    print(f'flipmap: {len(phi1)} x {len(phi2)} starts, t_max {options.t_max} s, dt '
          f'{options.dt} s, on {_where(options)} in {wall:.1f} s{start_up}: '
          f'{int(flipped.sum())} '
          f'flipped, {int(excluded.sum())} ruled out by energy; wrote {options.output}.png, '
          f'.npy, .json')
    return _interrupted(run.interrupted, done, len(phi2))


def _interrupted(interrupted, done, total):
    if interrupted:
        print(f'interrupted: kept the {done} of {total} rows that were done (NaN marks '
              'the rest)', file=sys.stderr)
        return INTERRUPTED
    return 0


def _draw_flipmap(grid, phi1, phi2, excluded, options, params):
    plt = _figure()
    from matplotlib.colors import LogNorm
    fig, ax = plt.subplots(figsize=(7.2, 6.0), dpi=110)
    shown = np.where(np.isfinite(grid) & (grid > 0), grid, np.nan)
    low = max(np.nanmin(shown) if np.isfinite(shown).any() else options.dt, options.dt)
    cmap = plt.get_cmap('viridis').copy()
    cmap.set_bad('white')
    extent = (phi1[0], phi1[-1], phi2[0], phi2[-1])
    image = ax.imshow(shown, origin='lower', extent=extent, aspect='auto', cmap=cmap,
                      norm=LogNorm(vmin=low, vmax=options.t_max), interpolation='nearest')
    ax.contourf(phi1, phi2, excluded.astype(float), levels=[0.5, 1.5], colors=['0.8'])
    fig.colorbar(image, ax=ax, label='time to the first flip, s')
    ax.set_xlabel(r'$\varphi_1$ at rest, rad')
    ax.set_ylabel(r'$\varphi_2$ at rest, rad')
    ax.set_title(f'first flip of either rod (m = {params.m1:g}, {params.m2:g} kg; '
                 f'l = {params.l1:g}, {params.l2:g} m)', fontsize=10)
    fig.text(0.01, 0.01, f'grey: cannot flip (too little energy, not integrated); '
             f'white: no flip within {options.t_max:g} s or not computed; dt {options.dt} s',
             fontsize=7)
    fig.savefig(options.output + '.png')
    plt.close(fig)


def lyapunov(options, parser):
    params = _params(options, parser)
    if options.map:
        return _lyapunov_map(options, parser, params)
    start = _start(options.start, params, parser)
    try:
        result = analysis.lyapunov(start[None, :], params, options.dt, options.t_max,
                                   options.renorm, integrator=options.integrator)
    except ValueError as error:
        parser.error(str(error))
    exponent, error = result.exponent[0], result.error[0]
    plt = _figure()
    fig, ax = plt.subplots(figsize=(7.0, 4.0), dpi=110)
    ax.plot(result.times, result.running[0], color='tab:blue', label='running estimate')
    ax.axhspan(exponent - error, exponent + error, color='tab:blue', alpha=0.2,
               label=f'{exponent:.3f} +- {error:.3f} 1/s')
    ax.set_xscale('log')
    ax.set_xlabel('t, s')
    ax.set_ylabel(r'$\lambda_{\max}$ estimate, 1/s')
    ax.set_title(f'Benettin, renormalised every {options.renorm:g} s, dt {options.dt} s, '
                 f'start {options.start}', fontsize=9)
    ax.legend()
    fig.tight_layout()
    fig.savefig(options.output + '.png')
    plt.close(fig)
    print(f'lyapunov: lambda_max = {exponent:.4f} +- {error:.4f} 1/s (standard error of '
          f'{analysis.BATCHES} batch means) over {options.t_max} s at dt {options.dt} s; '
          f'wrote {options.output}.png')
    return 0


def _lyapunov_map(options, parser, params):
    phi1, phi2 = _axes(options, parser)
    try:  # checked here, once, rather than in every tile on the workers
        analysis.renormalisations(options.dt, options.t_max, options.renorm)
    except ValueError as error:
        parser.error(str(error))
    per_tile = _rows_per_tile(options, len(phi2))
    tiles = analysis.grid_tiles(phi1, phi2, per_tile, lambda rows, r0: analysis.LyapunovTile(
        tuple(phi1), rows, r0, params, options.dt, options.t_max, options.renorm,
        options.integrator))
    began = time.monotonic()
    run = run_tiles(analysis.lyapunov_tile, tiles, options, 'lyapunov')
    wall = time.monotonic() - began
    grid, done = run.grid(tiles, len(phi2), len(phi1))
    np.save(options.output + '.npy', grid)
    plt = _figure()
    fig, ax = plt.subplots(figsize=(7.2, 6.0), dpi=110)
    image = ax.imshow(grid, origin='lower', aspect='auto', cmap='magma',
                      extent=(phi1[0], phi1[-1], phi2[0], phi2[-1]), interpolation='nearest')
    fig.colorbar(image, ax=ax, label=r'$\lambda_{\max}$, 1/s')
    ax.set_xlabel(r'$\varphi_1$ at rest, rad')
    ax.set_ylabel(r'$\varphi_2$ at rest, rad')
    ax.set_title(f'largest Lyapunov exponent over {options.t_max:g} s', fontsize=10)
    fig.savefig(options.output + '.png')
    plt.close(fig)
    print(f'lyapunov --map: {len(phi1)} x {len(phi2)} starts on {_where(options)} in '
          f'{wall:.1f} s; wrote {options.output}.png and .npy')
    return _interrupted(run.interrupted, done, len(phi2))


def poincare_section(options, parser):
    params = _params(options, parser)
    if options.csv:
        try:
            sections = [_csv_section(options.csv)]
        except ChaosError as error:
            parser.error(str(error))
        labels = [os.path.basename(options.csv.rstrip(os.sep))]
        energy = None
    else:
        if options.start:
            starts = np.array([_start(s, params, parser) for s in options.start])
            labels = [' '.join(f'{v:g}' for v in s) for s in options.start]
        else:
            energy = options.energy
            if energy is None:
                energy = physics.hamiltonian(physics.state_from_omega(
                    POINCARE_DEFAULT, POINCARE_DEFAULT, 0, 0, params), params)
            starts = analysis.starts_at_energy(
                energy, analysis.section_span(energy, params, options.starts), params)
            if len(starts) == 0:
                parser.error(f'no start on the section reaches H = {energy} J')
            labels = [f'phi2 = {s[1]:.2f}' for s in starts]
        from tqdm import tqdm
        with tqdm(total=100, unit='%', desc='poincare', file=sys.stderr) as bar:
            def progress(fraction):
                bar.update(round(100 * fraction) - bar.n)
            sections = analysis.section_of_starts(starts, params, options.dt, options.t_max,
                                                  options.integrator, progress)
        energies = ensemble.hamiltonians(starts, params)
        # One energy in the title only when the starts share it (given starts may not).
        energy = float(energies[0]) if np.allclose(energies, energies[0], rtol=1e-9,
                                                   atol=1e-12) else None
    np.savez(options.output + '.npz', **{f'start_{k}': s for k, s in enumerate(sections)})
    plt = _figure()
    fig, ax = plt.subplots(figsize=(7.0, 5.5), dpi=110)
    colours = plt.get_cmap('tab10')
    for k, (points, label) in enumerate(zip(sections, labels)):
        wrapped = np.remainder(points[:, 1] + math.pi, 2 * math.pi) - math.pi
        ax.scatter(wrapped, points[:, 3], s=1.5, color=colours(k % 10),
                   label=f'{label} ({len(points)})')
    ax.set_xlabel(r'$\varphi_2$, rad')
    ax.set_ylabel(r'$p_2$, kg m$^2$/s')
    title = 'Poincare section $\\varphi_1 = 0$, $\\omega_1 > 0$'
    if energy is not None:
        title += f', H = {energy:.3f} J'
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=7, markerscale=4, loc='upper right')
    fig.tight_layout()
    fig.savefig(options.output + '.png')
    plt.close(fig)
    print(f'poincare: {sum(len(s) for s in sections)} crossings from {len(sections)} '
          f'run(s); wrote {options.output}.png and .npz')
    return 0


def _csv_section(path):
    from dpend_ros.tools import plot
    needed = ('p1', 'p2', 'episode', 'tau1', 'tau2') + tuple(
        n for n in physics.PARAM_NAMES if n not in fields.LINK_FIELDS)
    try:
        columns = plot.read_columns(path)
    except plot.PlotError as error:
        raise ChaosError(str(error)) from None
    missing = [c for c in needed if c not in columns]
    if missing:
        raise ChaosError(f"{path} lacks the column(s) {', '.join(missing)}: record it with "
                         'the recorder of this version')
    names = list(columns)
    rows = [dict(zip(names, values)) for values in zip(*(columns[n] for n in names))]
    points = analysis.section_of_samples(rows)
    if len(points) == 0:
        raise ChaosError(f'{path}: the run never crosses phi1 = 0 upwards')
    return points


def divergence(options, parser):
    params = _params(options, parser)
    start = _start(options.start, params, parser)
    try:
        result = analysis.divergence(start, params, options.dt, options.t_max,
                                     options.epsilon, options.copies,
                                     integrator=options.integrator)
    except ValueError as error:
        raise ChaosError(str(error)) from None
    plt = _figure()
    fig, ax = plt.subplots(figsize=(7.0, 4.2), dpi=110)
    for separation in result.separations:
        ax.plot(result.times, separation, color='0.6', lw=0.6)
    mean_log = np.log(result.separations).mean(axis=0)
    ax.plot(result.times, np.exp(mean_log), color='tab:red', lw=1.5, label='geometric mean')
    t0, t1 = result.window
    window = result.times[(result.times >= t0) & (result.times <= t1)]
    ax.plot(window, np.exp(result.intercept + result.slope * window), 'k--',
            label=f'slope {result.slope:.3f} 1/s')
    ax.set_yscale('log')
    ax.set_xlabel('t, s')
    ax.set_ylabel('separation in phase space')
    ax.set_title(f'{options.copies} copies offset by {options.epsilon:g}, start '
                 f'{options.start}', fontsize=9)
    ax.legend()
    fig.tight_layout()
    fig.savefig(options.output + '.png')
    plt.close(fig)
    print(f'divergence: slope {result.slope:.4f} 1/s fitted over t = {t0:.1f}..{t1:.1f} s '
          f'({options.copies} copies, epsilon {options.epsilon:g}); wrote {options.output}.png')
    return 0


def main(args=None):
    """Run ``chaos`` (``ros2 run dpend_ros chaos``); Ctrl-C keeps what is done."""
    cli.run('chaos', make_parser(), ChaosError, args)


if __name__ == '__main__':
    main()
