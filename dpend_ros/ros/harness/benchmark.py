"""
`benchmark`: the RealAIGym leaderboards, simulation and robustness, run and scored.

``ros2 run dpend_ros benchmark simulation --version v2 --robot pendubot --output DIR``
runs the shipped controller in process through the leaderboard's protocol
(:mod:`dpend_ros.core.benchmark`), and writes

- ``DIR/sim_swingup.csv``: the trajectory in the dfki project's trajectory format;
- ``DIR/leaderboard_entry.csv``: the criteria and the score in its leaderboard's columns;
- ``DIR/timeseries.png``: the swing-up's angles, velocities and torques;

and prints the criteria and a line ``score: X``. ``--node NAME`` runs a ROS controller
instead: a node that answers each ``joint_states`` sample with one ``effort_commands``
message, as the shipped ``swingup`` node does. The benchmark then starts a ``dpend_sim``
in lockstep with the protocol's plant in the controller's namespace (``--namespace``),
records its ``phase_state`` and the commands, and scores the run as it scores an
in-process one; ``--start`` starts the shipped node of ``--controller`` (the swing-up,
or ``mppi``, the global controller) under NAME first. For a
deterministic controller the two ways give the same trajectory, bit for bit.

``--version v3`` is the ICRA 2025 board: 60 s from hanging, knocked 15 times to random
states (:mod:`dpend_ros.core.simulation.knocks`, seeded by ``--seed``), scored by the
time up; its leaderboard_entry.csv has #swingups, Uptime [s] and RealAI Score, and its
timeseries.png shades the knocks. Over ROS the benchmark schedules the knocks on the
sim's ``knock`` topic.

``benchmark robustness --version v1|v2 --robot R --output DIR`` runs that robustness
battery (:func:`dpend_ros.core.benchmark.robustness.robustness_cases`) on the shipped controller
in process, on ``--workers`` processes (batched on the ensemble core, or
``--engine loop``: a per-step loop a run), and writes ``robustness.csv`` (every run, with
its final state), ``leaderboard_entry.csv`` and ``robustness.png``; Ctrl-C keeps the runs
done. ``--node NAME`` (with ``--start``) runs it on a ROS controller instead, on
``--sims`` lockstep sims in namespaces (:mod:`dpend_ros.ros.harness.lanes`); for a
deterministic controller every run ends in the in-process run's state, bit for bit.

Exit codes: 0 done (whatever the score), 1 an error named on stderr, 2 a usage error,
130 interrupted. The in-process modes need no rclpy; only ``--node`` imports it.
"""

import argparse
from concurrent.futures import as_completed, ProcessPoolExecutor
import contextlib
import dataclasses
import functools
import math
import multiprocessing
import os
import signal
import sys
import time

from dpend_ros.core import cli, entries
from dpend_ros.core.benchmark import battery, protocols, robustness, scores
from dpend_ros.core.model import ensemble_numba, physics
from dpend_ros.ros import processes

INTERRUPTED = cli.INTERRUPTED
#: robustness.csv's columns after the case and its success: the true joint state at
#: t_final (rad, rad/s, q2 relative), NaN for a run that did not finish.
ROBUSTNESS_FINAL = ('final_pos1', 'final_pos2', 'final_vel1', 'final_vel2')
#: How the in-process battery runs: batched on the ensemble core, or a loop a run.
ENGINES = ('batch', 'loop')
#: The most rows of one batch (see chunks_of).
BATCH = 512


class BenchmarkError(Exception):
    """A problem with the benchmark's inputs or outputs, named for the user."""


def make_controller(name, proto):
    """Return a fresh in-process controller ``name`` (:func:`entries.make_controller`)."""
    # Not a ValueError: run_case takes one from its controller for a failed run, and a
    # plan file that cannot be read must stop the battery instead.
    try:
        return entries.make_controller(name, proto)
    except ValueError as error:
        raise BenchmarkError(str(error)) from None


def draw(traj, path, title):
    """
    Write the swing-up's time series (angles, velocities, torques) to ``path``.

    A v3 run's knocks are shaded.
    """
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import pyplot as plt
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    for k, label in enumerate(('q1', 'q2 (relative)')):
        axes[0].plot(traj.t, traj.x[:, k], label=label)
        axes[1].plot(traj.t, traj.x[:, 2 + k], label=f'd{label}')
        axes[2].plot(traj.t, traj.u[:, k], label=f'tau{k + 1} applied')
    axes[0].set_ylabel('angle (rad)')
    axes[1].set_ylabel('velocity (rad/s)')
    axes[2].set_ylabel('torque (N m)')
    axes[2].set_xlabel('t (s)')
    for ax in axes:
        for k, (start, end) in enumerate(traj.intervals or ()):
            ax.axvspan(start, end, color='tab:red', alpha=0.3, lw=0,
                       label='knock' if k == 0 and ax is axes[0] else None)
        ax.legend(loc='upper right')
        ax.grid(alpha=0.3)
    axes[0].set_title(title)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _check_start(options, parser):
    """Refuse --start without --node, and for a controller that has no node."""
    if options.start and not options.node:
        parser.error('--start needs --node NAME')
    if options.start and options.controller not in entries.NODES:
        parser.error(f'--start: {options.controller} runs in process only; the controllers '
                     f"with a node are {', '.join(entries.NODES)}")


def _started(options):
    """Return the shipped controller that --start starts, or None."""
    return options.controller if options.start else None


def simulation_command(options, parser):
    """Run one simulation leaderboard; write its files; print its score."""
    proto = dataclasses.replace(protocols.protocol(options.version, options.robot),
                                integrator=options.integrator)
    _check_start(options, parser)
    if proto.version != 'v3' and (options.duration is not None or options.seed is not None):
        parser.error('--duration and --seed are for --version v3 (its knocks)')
    if options.duration is not None:
        proto = proto.shortened(options.duration)
    seed = protocols.V3_SEED if options.seed is None else options.seed
    try:
        os.makedirs(options.output, exist_ok=True)
    except OSError as error:
        raise BenchmarkError(f'cannot create {options.output}: {error.strerror}') from None
    if options.node:
        from dpend_ros.ros.harness import trial
        traj = trial.run_over_ros(proto, options.node, options.namespace, _started(options),
                                  options.timeout, BenchmarkError, seed=seed)
        name = options.node
    else:
        traj = protocols.run_trial(make_controller(options.controller, proto), proto,
                                   seed=seed)
        name = options.controller
    if proto.version == 'v3':
        return _write_v3(options, proto, traj, name)
    params = proto.params
    result, values, succeeded = scores.result(traj, params, proto.t_final, proto.version)
    csv_path = os.path.join(options.output, 'sim_swingup.csv')
    entry_path = os.path.join(options.output, 'leaderboard_entry.csv')
    header, row = scores.entry_row(
        name, f'dpend_ros {name} ({proto.robot})', values, succeeded, result,
        version=proto.version)
    try:
        traj.save(csv_path)
        with open(entry_path, 'w', encoding='utf-8') as f:
            f.write(','.join(header) + '\n' + ','.join(row) + '\n')
        draw(traj, os.path.join(options.output, 'timeseries.png'),
             f'{name} on simulation {proto.version}, {proto.robot} ({proto.design})')
    except OSError as error:
        raise BenchmarkError(f'cannot write in {options.output}: {error.strerror}') from None
    for name in scores.CRITERIA:
        print(f'{name}: {values[name]:.6g}')
    print(f'success: {int(succeeded)}')
    print(f'wrote {csv_path}, {entry_path} and timeseries.png')
    print(f'score: {result:.6f}')
    return 0


def _write_v3(options, proto, traj, name):
    """Score a v3 run, write its files, print its uptime, swing-ups and score."""
    result = scores.v3_result(traj, proto.params, proto.t_final)
    csv_path = os.path.join(options.output, 'sim_swingup.csv')
    entry_path = os.path.join(options.output, 'leaderboard_entry.csv')
    header, row = scores.v3_entry_row(name, f'dpend_ros {name} ({proto.robot})', result)
    try:
        traj.save(csv_path)
        with open(entry_path, 'w', encoding='utf-8') as f:
            f.write(','.join(header) + '\n' + ','.join(row) + '\n')
        draw(traj, os.path.join(options.output, 'timeseries.png'),
             f'{name} on simulation v3, {proto.robot} ({proto.design}), '
             f'{len(traj.intervals or ())} knocks')
    except OSError as error:
        raise BenchmarkError(f'cannot write in {options.output}: {error.strerror}') from None
    print(f"uptime: {result['uptime']:.6g}")
    print(f"swingups: {result['swingups']}")
    print(f'knocks: {len(traj.intervals or ())}')
    print(f'wrote {csv_path}, {entry_path} and timeseries.png')
    print(f"score: {result['score']:.6f}")
    return 0


def _run_cases(proto, cases, name='swingup'):
    """Run a chunk of cases in a worker, a per-step loop each; return their results."""
    return [robustness.run_case(functools.partial(make_controller, name), proto, case)
            for case in cases]


def draw_robustness(scores, path, title):
    """Write the robustness bars (percent of each criterion) to ``path``."""
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import pyplot as plt
    fig, ax = plt.subplots(figsize=(8, 4))
    names = [robustness.ROBUSTNESS_HEADERS[c].replace(' [%]', '') for c in scores]
    ax.bar(names, [100.0 * v for v in scores.values()], color='tab:blue')
    ax.set_ylim(0, 100)
    ax.set_ylabel('success (%)')
    ax.set_title(title)
    plt.setp(ax.get_xticklabels(), rotation=20, ha='right')
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def robustness_command(options, parser):
    """Run the robustness battery; write its files (what is done, on Ctrl-C too)."""
    proto = dataclasses.replace(protocols.protocol(options.version, options.robot),
                                pulses_on_passive=options.pulses_on_passive,
                                integrator=options.integrator)
    _check_start(options, parser)
    if options.sims > 1 and not options.node:
        parser.error('--sims needs --node NAME (in process, use --workers)')
    cases = robustness.robustness_cases(proto, options.points, options.repetitions,
                                        options.perturbations, options.seed)
    try:
        os.makedirs(options.output, exist_ok=True)
    except OSError as error:
        raise BenchmarkError(f'cannot create {options.output}: {error.strerror}') from None
    # A controller with no law over rows (mppi plans each run alone) runs a loop a run.
    engine = options.engine if options.controller in entries.BATCHED else 'loop'
    results = {}
    interrupted = False
    bar = _progress(len(cases))
    began = time.monotonic()

    def take(case, result):
        results[case] = result
        bar.update(1)
    try:
        if options.node:
            _battery_over_ros(proto, cases, options, take)
        else:
            _battery_in_process(proto, cases, options.workers, engine, options.controller,
                                take)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        bar.close()
    wall = time.monotonic() - began
    name = options.node or options.controller
    scores, overall = robustness.robustness_scores(results)
    # A criterion with runs left to do has no score, and the battery no overall one.
    unfinished = [c for c in robustness.robustness_criteria(proto.version)
                  if any(case.criterion == c and case not in results for case in cases)]
    _write_robustness(options, proto, name, results, scores, overall, unfinished)
    for criterion, value in scores.items():
        print(f'{criterion}: {100.0 * value:.1f} %'
              + (' (unfinished: of the runs done)' if criterion in unfinished else ''))
    how = (f'{options.sims} lockstep sim(s) over ROS' if options.node
           else f'{options.workers} worker(s), {engine}')
    print(f'{len(results)} of {len(cases)} runs in {wall:.1f} s with {how}'
          + (' (interrupted)' if interrupted else ''))
    if unfinished:
        print(f"score: none: {', '.join(unfinished)} did not finish (leaderboard_entry.csv "
              'leaves them and the overall score blank)')
    else:
        print(f'score: {overall:.6f}')
    return INTERRUPTED if interrupted else 0


def _run_batch(proto, cases, name='swingup'):
    """Run a chunk of cases batched on the ensemble core; return their results."""
    results = battery.run_batch(make_controller(name, proto), proto, cases)
    return [results[case] for case in cases]


def chunks_of(cases, workers, engine):
    """
    Split ``cases`` into the chunks the workers take.

    A per-step loop takes 8 runs a chunk. A batch takes up to :data:`BATCH` rows: a
    whole chunk is done at once, so chunks small enough for the progress bar and
    Ctrl-C, large enough to share each step's numpy work, and as many for each worker.
    """
    if engine == 'loop':
        size = 8
    else:
        parts = max(1, workers * math.ceil(len(cases) / (BATCH * workers)))
        size = max(1, math.ceil(len(cases) / parts))
    return [cases[i:i + size] for i in range(0, len(cases), size)]


def _battery_in_process(proto, cases, workers, engine, name, take):
    """Run ``cases`` with the in-process controller ``name`` on ``workers`` processes."""
    run = _run_batch if engine == 'batch' else _run_cases
    chunks = chunks_of(cases, workers, engine)
    if workers == 1:
        for chunk in chunks:
            for case, result in zip(chunk, run(proto, chunk, name)):
                take(case, result)
        return
    with one_blas_thread(), ProcessPoolExecutor(
            workers, mp_context=multiprocessing.get_context('spawn'),
            initializer=_ignore_sigint) as pool:
        futures = {pool.submit(run, proto, chunk, name): chunk for chunk in chunks}
        try:
            for future in as_completed(futures):
                for case, result in zip(futures[future], future.result()):
                    take(case, result)
        except KeyboardInterrupt:
            for future in futures:
                future.cancel()
            raise


def _battery_over_ros(proto, cases, options, take):
    """Run ``cases`` on lockstep sims in namespaces, answered by the ROS controller."""
    from dpend_ros.ros.harness import lanes
    try:
        lanes.run_battery(proto, cases, options.node, options.namespace, _started(options),
                          options.sims, options.timeout, take)
    except lanes.BatteryError as error:
        raise BenchmarkError(str(error)) from None


@contextlib.contextmanager
def one_blas_thread():
    """
    Start the workers with one BLAS thread each, and one for the compiled loops.

    They are the parallelism. Spawned, they read it as they load numpy (a forked worker
    would inherit this process's thread pool); a plan's matrices are small, and the
    workers' BLAS threads would otherwise contend for the cores (3 times slower on two),
    as numba's threads, which wait awake, would.
    """
    names = ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS',
             ensemble_numba.THREADS)
    saved = {name: os.environ.get(name) for name in names}
    os.environ.update(dict.fromkeys(names, '1'))
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


def _ignore_sigint():
    # The workers leave Ctrl-C to the parent, which cancels what is left.
    signal.signal(signal.SIGINT, signal.SIG_IGN)


class _NoBar:
    def update(self, _n):
        pass

    def close(self):
        pass


def _progress(total):
    """Return a tqdm bar on stderr, or nothing where tqdm is not installed."""
    try:
        from tqdm import tqdm
    except ImportError:
        return _NoBar()
    return tqdm(total=total, unit='run', file=sys.stderr, mininterval=1.0)


def _write_robustness(options, proto, name, results, scores, overall, unfinished):
    """
    Write robustness.csv (every run done), leaderboard_entry.csv and the figure.

    The entry leaves blank each criterion in ``unfinished`` and then the overall score.
    """
    out = options.output
    try:
        with open(os.path.join(out, 'robustness.csv'), 'w', encoding='utf-8') as f:
            f.write('criterion,name,value,repetition,seed,success,'
                    + ','.join(ROBUSTNESS_FINAL) + '\n')
            for case, result in sorted(results.items(), key=lambda kv: kv[0].seed):
                final = ','.join(repr(v) for v in result.final)
                f.write(f'{case.criterion},{case.name},{case.value!r},{case.repetition},'
                        f'{case.seed},{int(bool(result))},{final}\n')
        # v1's leaderboard has no perturbation column.
        criteria = robustness.robustness_criteria(proto.version)
        header = (['Controller', 'Short Controller Description']
                  + [robustness.ROBUSTNESS_HEADERS[c] for c in criteria]
                  + ['Overall Robustness Score', 'Username'])
        row = ([name, f'dpend_ros {name} ({proto.robot})']
               + [f'{100.0 * scores[c]:.1f}' if c in scores and c not in unfinished else ''
                  for c in criteria]
               + ['' if unfinished else f'{overall:.3f}', 'dpend_ros'])
        with open(os.path.join(out, 'leaderboard_entry.csv'), 'w', encoding='utf-8') as f:
            f.write(','.join(header) + '\n' + ','.join(row) + '\n')
        if scores:
            draw_robustness(scores, os.path.join(out, 'robustness.png'),
                            f'{name} on robustness {proto.version}, {proto.robot}: '
                            + ('unfinished' if unfinished else f'{overall:.3f}'))
    except OSError as error:
        raise BenchmarkError(f'cannot write in {out}: {error.strerror}') from None


def make_parser():
    parser = argparse.ArgumentParser(
        prog='benchmark', description=__doc__.split('\n\n')[0].strip(),
        formatter_class=argparse.RawDescriptionHelpFormatter)
    commands = parser.add_subparsers(dest='command', required=True, metavar='SUBCOMMAND')
    sim = commands.add_parser(
        'simulation', help="a simulation leaderboard (the protocol's RK4, dt 0.002 s, 10 s "
                           'from hanging; v3: 60 s with 15 knocks)')
    sim.add_argument('--version', choices=protocols.VERSIONS, default='v2',
                     help='the leaderboard version (default v2)')
    sim.add_argument('--robot', choices=protocols.ROBOTS, required=True)
    sim.add_argument('--controller', choices=entries.CONTROLLERS, default='swingup',
                     help='the in-process controller (default swingup); with --node and '
                          '--start, the node started (swingup or mppi)')
    sim.add_argument('--output', required=True, metavar='DIR',
                     help='the folder for sim_swingup.csv, leaderboard_entry.csv and '
                          'timeseries.png')
    sim.add_argument('--seed', type=int, default=None,
                     help=f"v3: the seed of the knocks' times and targets (default "
                          f'{protocols.V3_SEED})')
    sim.add_argument('--duration', type=float, default=None, metavar='S',
                     help="v3: the run's length, its knocks spread over it (default 60 s, "
                          'the protocol; any other is not the published board)')
    _add_node_options(sim)
    sim.set_defaults(run=simulation_command, parser=sim)
    rob = commands.add_parser(
        'robustness', help='the robustness battery: model, noise, response, delay and '
                           'perturbations (v2), the shipped swing-up in process or a ROS '
                           'controller (--node)')
    rob.add_argument('--version', choices=robustness.VERSIONS, default='v2',
                     help='v1 (five criteria, success on reaching the upright) or v2 (with '
                          'perturbations, success on the final state); default v2')
    rob.add_argument('--robot', choices=protocols.ROBOTS, required=True)
    rob.add_argument('--controller', choices=entries.CONTROLLERS, default='swingup',
                     help='the in-process controller (default swingup); with --node and '
                          '--start, the node started (swingup or mppi)')
    rob.add_argument('--output', required=True, metavar='DIR',
                     help='the folder for robustness.csv, leaderboard_entry.csv and '
                          'robustness.png')
    rob.add_argument('--points', type=cli.count, default=robustness.POINTS,
                     help=f'points per criterion (default {robustness.POINTS}, the '
                          "leaderboard's)")
    rob.add_argument('--repetitions', type=cli.count, default=robustness.REPETITIONS,
                     help=f'repetitions of each noisy point (default '
                          f'{robustness.REPETITIONS})')
    rob.add_argument('--perturbations', type=cli.count, default=robustness.PERTURBATION_RUNS,
                     help=f'runs with random perturbations, v2 (default '
                          f'{robustness.PERTURBATION_RUNS})')
    rob.add_argument('--seed', type=int, default=0, help='the seed of the first run (default 0)')
    rob.add_argument('--pulses-on-passive', action='store_true',
                     help='apply the perturbation pulses drawn for the passive joint too, as '
                          "a push would; the protocol's plant multiplies them by its B, so "
                          'there they do nothing (not the published protocol)')
    rob.add_argument('--workers', type=cli.count, default=1,
                     help='processes running the battery in process (default 1)')
    rob.add_argument('--engine', choices=ENGINES, default='batch',
                     help='in process: batch (default; mppi, which has no law over rows, '
                          'runs loops), the runs as rows of one ensemble '
                          'stepped together, or loop, a per-step loop a run; the same '
                          'results bit for bit')
    _add_node_options(rob)
    rob.add_argument('--sims', type=cli.count, default=1,
                     help='with --node: lockstep sims side by side, in NAMESPACE_0, '
                          'NAMESPACE_1, ... (default 1, in NAMESPACE), each answered by '
                          'a controller NAME of its own')
    rob.set_defaults(run=robustness_command, parser=rob)
    return parser


def _add_node_options(parser):
    parser.add_argument('--integrator', choices=physics.INTEGRATOR_NAMES,
                        default=protocols.INTEGRATOR,
                        help=f"the plant's integrator (default {protocols.INTEGRATOR}, the "
                             "protocol's RK4 on the joint state, q2 relative, as its "
                             'simulator steps it); rk4 steps the canonical state, by other '
                             'local errors (not the published protocol)')
    parser.add_argument('--node', metavar='NAME',
                        help='a ROS controller node to run instead, answering joint_states '
                             'with effort_commands; the benchmark starts a lockstep '
                             'dpend_sim beside it')
    parser.add_argument('--namespace', default='/dpend_benchmark',
                        help="the controller's namespace, where the sim starts (default "
                             '/dpend_benchmark)')
    parser.add_argument('--timeout', type=cli.positive, default=10.0, metavar='S',
                        help='wall seconds without a sample before the run is given up '
                             '(default 10)')
    parser.add_argument('--start', action='store_true',
                        help='start the shipped node of --controller (swingup or mppi) as '
                             'NAME, with the leaderboard gains (and, in the battery, the '
                             'nominal plant)')


def main(args=None):
    """Run ``benchmark`` (``ros2 run dpend_ros benchmark``)."""
    cli.run('benchmark', make_parser(), (BenchmarkError, processes.NotInstalledError,
                                         ValueError), args)


if __name__ == '__main__':
    main()
