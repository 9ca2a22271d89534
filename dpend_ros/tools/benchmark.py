"""
`benchmark`: the RealAIGym simulation leaderboards, run on a controller and scored.

``ros2 run dpend_ros benchmark simulation --version v2 --robot pendubot --output DIR``
runs the shipped controller in process through the leaderboard's protocol
(:mod:`dpend_ros.core.leaderboard`), and writes

- ``DIR/sim_swingup.csv``: the trajectory in the dfki project's trajectory format;
- ``DIR/leaderboard_entry.csv``: the criteria and the score in its leaderboard's columns;
- ``DIR/timeseries.png``: the swing-up's angles, velocities and torques;

and prints the criteria and a line ``score: X``. Exit codes: 0 done (whatever the
score), 1 an error named on stderr, 2 a usage error, 130 interrupted.
"""

import argparse
import os
import signal
import sys

from dpend_ros.core import leaderboard, swingup
from dpend_ros.tools.cli import without_ros_args

INTERRUPTED = 130
#: The controllers shipped to run in process, by name.
CONTROLLERS = ('swingup',)


class BenchmarkError(Exception):
    """A problem with the benchmark's inputs or outputs, named for the user."""


#: The shipped swing-up's gains for the leaderboards' plant (design C.1 and the v1
#: designs, 6 N m on one joint), found by bench/bench_leaderboard.py's search.
LEADERBOARD_GAINS = {
    'pendubot': swingup.Gains(energy_gain=2.0, catch_cost=1e3, start_torque=0.5),
    'acrobot': swingup.Gains(energy_gain=0.5, catch_cost=100.0, start_torque=2.0,
                             elbow_stiffness=0.0),
}


def make_controller(name, proto):
    """Return the in-process controller ``name`` for protocol ``proto``."""
    if name == 'swingup':
        return swingup.Controller(proto.params, proto.robot, proto.dt, proto.limits,
                                  LEADERBOARD_GAINS[proto.robot])
    raise BenchmarkError(f'no controller {name!r}; the shipped ones are '
                         f"{', '.join(CONTROLLERS)}")


def draw(traj, path, title):
    """Write the swing-up's time series (angles, velocities, torques) to ``path``."""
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
        ax.legend(loc='upper right')
        ax.grid(alpha=0.3)
    axes[0].set_title(title)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def simulation(options, parser):
    """Run one simulation leaderboard; write its files; print its score."""
    proto = leaderboard.protocol(options.version, options.robot)
    controller = make_controller(options.controller, proto)
    try:
        os.makedirs(options.output, exist_ok=True)
    except OSError as error:
        raise BenchmarkError(f'cannot create {options.output}: {error.strerror}') from None
    traj = leaderboard.run_trial(controller, proto)
    params = proto.params
    values = leaderboard.criteria(traj, params, proto.t_final)
    succeeded = leaderboard.success(traj, values)
    result = leaderboard.score(values, succeeded, proto.version)
    csv_path = os.path.join(options.output, 'sim_swingup.csv')
    entry_path = os.path.join(options.output, 'leaderboard_entry.csv')
    header, row = leaderboard.entry_row(
        options.controller, f'dpend_ros {options.controller} ({proto.robot})', values,
        succeeded, result, version=proto.version)
    try:
        traj.save(csv_path)
        with open(entry_path, 'w', encoding='utf-8') as f:
            f.write(','.join(header) + '\n' + ','.join(row) + '\n')
        draw(traj, os.path.join(options.output, 'timeseries.png'),
             f'{options.controller} on simulation {proto.version}, {proto.robot} '
             f'({proto.design})')
    except OSError as error:
        raise BenchmarkError(f'cannot write in {options.output}: {error.strerror}') from None
    for name in leaderboard.CRITERIA:
        print(f'{name}: {values[name]:.6g}')
    print(f'success: {int(succeeded)}')
    print(f'wrote {csv_path}, {entry_path} and timeseries.png')
    print(f'score: {result:.6f}')
    return 0


def make_parser():
    parser = argparse.ArgumentParser(
        prog='benchmark', description=__doc__.split('\n\n')[0].strip(),
        formatter_class=argparse.RawDescriptionHelpFormatter)
    commands = parser.add_subparsers(dest='command', required=True, metavar='SUBCOMMAND')
    sim = commands.add_parser(
        'simulation', help='a simulation leaderboard (RK4, dt 0.002 s, 10 s from hanging)')
    sim.add_argument('--version', choices=leaderboard.VERSIONS, default='v2',
                     help='the leaderboard version (default v2)')
    sim.add_argument('--robot', choices=leaderboard.ROBOTS, required=True)
    sim.add_argument('--controller', choices=CONTROLLERS, default='swingup',
                     help='the in-process controller (default swingup)')
    sim.add_argument('--output', required=True, metavar='DIR',
                     help='the folder for sim_swingup.csv, leaderboard_entry.csv and '
                          'timeseries.png')
    sim.set_defaults(run=simulation, parser=sim)
    return parser


def main(args=None):
    """Run ``benchmark`` (``ros2 run dpend_ros benchmark``)."""
    signal.signal(signal.SIGINT, signal.default_int_handler)
    argv = without_ros_args(args if args is not None else sys.argv)[1:]
    options = make_parser().parse_args(argv)
    try:
        code = options.run(options, options.parser)
    except (BenchmarkError, ValueError) as error:
        print(f'benchmark {options.command}: error: {error}', file=sys.stderr)
        code = 1
    except KeyboardInterrupt:
        print(f'benchmark {options.command}: interrupted', file=sys.stderr)
        code = INTERRUPTED
    sys.exit(code)


if __name__ == '__main__':
    main()
