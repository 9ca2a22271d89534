"""
`ros2 run dpend_ros plot RUN [-o out.png]`: phase portraits of a recording.

RUN is a recorder CSV, or a bag (its directory or .mcap file) whose phase_state samples
are read with the mcap library and mcap-ros2-support: the same figure from the same run.
"""

import argparse
import csv
import math
import os
import sys

from dpend_ros.core.cli import without_ros_args
from dpend_ros.core.model import physics
from dpend_ros.core.simulation import fields
from dpend_ros.core.simulation.fields import PHASE_LABEL

#: Columns the plot needs; the recorder writes these and more.
REQUIRED = ('t', 'phi1', 'phi2', 'omega1', 'omega2', 'H')
#: Columns that give the parameters for the title and the bob path, when present.
PARAMETER_COLUMNS = ('m1', 'm2', 'l1', 'l2', 'g')


class PlotError(Exception):
    """A problem with the user's input file or arguments."""


def wrap(angle):
    """Angle (rad) wrapped to (-pi, pi]."""
    wrapped = math.remainder(angle, 2.0 * math.pi)
    return math.pi if wrapped == -math.pi else wrapped


def read_columns(path):
    """Read a recording's columns as lists of floats, by field name: a CSV or a bag."""
    if os.path.isdir(path) or path.endswith('.mcap'):
        return read_bag_columns(path)
    try:
        with open(path, newline='') as f:
            reader = csv.reader(f)
            header = next(reader, None)
            if not header:
                raise PlotError(f'{path} is empty')
            missing = [c for c in REQUIRED if c not in header]
            if missing:
                raise PlotError(f"{path} lacks the column(s) {', '.join(missing)}; the "
                                f'recorder writes {PHASE_LABEL}')
            columns = {name: [] for name in header}
            for line, row in enumerate(reader, start=2):
                if not row:
                    continue
                if len(row) != len(header):
                    raise PlotError(f'{path}:{line}: {len(row)} fields, expected '
                                    f'{len(header)}')
                try:
                    values = [float(v) for v in row]
                except ValueError as error:
                    raise PlotError(f'{path}:{line}: {error}') from None
                add_row(columns, f'{path}:{line}', dict(zip(header, values)))
    except OSError as error:
        raise PlotError(f'cannot read {path}: {error.strerror}') from None
    except (UnicodeDecodeError, csv.Error) as error:
        raise PlotError(f'{path} is not a CSV file: {error}') from None
    if not columns['t']:
        raise PlotError(f'{path} has a header but no samples')
    return columns


def _bag_file(path):
    if not os.path.isdir(path):
        return path
    names = sorted(n for n in os.listdir(path) if n.endswith('.mcap'))
    if not names:
        raise PlotError(f'{path} holds no .mcap file: not a bag in MCAP')
    return os.path.join(path, names[0])


def read_bag_columns(path):
    """Read the phase_state samples of a bag as columns, checked as a CSV's rows are."""
    try:
        from mcap.reader import NonSeekingReader
        from mcap_ros2.decoder import DecoderFactory
    except ImportError:
        raise PlotError('reading a bag needs mcap and mcap-ros2-support (pip install '
                        'mcap-ros2-support)') from None
    rows = []
    try:
        with open(_bag_file(path), 'rb') as f:
            reader = NonSeekingReader(f, decoder_factories=[DecoderFactory()])
            try:
                for _schema, channel, _message, msg in reader.iter_decoded_messages(
                        log_time_order=False):
                    if channel.topic.rsplit('/', 1)[-1] == 'phase_state':
                        names = msg.layout.dim[0].label.split(',') if msg.layout.dim else []
                        rows.append(fields.phase_values(names, list(msg.data)))
            except Exception as error:  # the mcap readers' own errors, and truncation
                if not rows:
                    raise PlotError(f'{path} is not a readable bag: {error}') from None
                # A bag cut off by SIGKILL: its samples up to its last flush.
    except OSError as error:
        raise PlotError(f'cannot read {path}: {error.strerror}') from None
    except ValueError as error:
        raise PlotError(f'{path}: a phase_state sample: {error}') from None
    if not rows:
        raise PlotError(f'{path} holds no phase_state samples')
    columns = {name: [] for name in rows[0]}
    for number, row in enumerate(rows, start=1):
        add_row(columns, f'{path}: sample {number}',
                {name: float(value) for name, value in row.items()})
    return columns


def add_row(columns, where, row):
    """
    Append one row ``{name: float}`` to ``columns``, refusing one the recorder never writes.

    :param where: the row's place, for the message (``FILE:LINE``, ``BAG: sample N``)
    :raises PlotError: for a value that is not finite, or parameters that are no pendulum's
    """
    bad = [name for name, value in row.items() if not math.isfinite(value)]
    if bad:
        raise PlotError(f"{where}: {', '.join(bad)} not finite; the recorder never writes "
                        'NaN or inf')
    try:
        fields.row_params(row)
    except ValueError as error:
        raise PlotError(f'{where}: {error}') from None
    for name, value in row.items():
        columns[name].append(value)


def segments(columns):
    """Index ranges over which episode and parameters stay the same."""
    keys = [c for c in ('episode',) + physics.CONSERVATIVE_NAMES if c in columns]
    n = len(columns['t'])
    start = 0
    for i in range(1, n + 1):
        if i == n or any(columns[k][i] != columns[k][start] for k in keys):
            yield start, i
            start = i


def energy_drift(columns):
    """
    H - H0 - W (J), restarting wherever a reset or a parameter change makes H jump.

    W, the work of torques, damping and friction, counts from each segment's start too;
    a file without a W column is taken as unforced (W = 0).
    """
    h = columns['H']
    work = columns.get('W') or [0.0] * len(h)
    drift = [0.0] * len(h)
    for start, end in segments(columns):
        for i in range(start, end):
            drift[i] = (h[i] - h[start]) - (work[i] - work[start])
    return drift


def title(columns):
    values = {c: columns[c] for c in PARAMETER_COLUMNS if c in columns}
    units = {'m1': 'kg', 'm2': 'kg', 'l1': 'm', 'l2': 'm', 'g': 'm/s²'}
    parts = []
    for name, column in values.items():
        first = column[0]
        varies = ' (varies)' if any(v != first for v in column) else ''
        parts.append(f'{name} = {first:g} {units[name]}{varies}')
    return 'Double pendulum' + (': ' + ', '.join(parts) if parts else '')


def lower_bob_path(columns, default_params):
    xs, ys = [], []
    params = default_params
    per_row = 'l1' in columns and 'l2' in columns
    for i, (phi1, phi2) in enumerate(zip(columns['phi1'], columns['phi2'])):
        if per_row and (params.l1, params.l2) != (columns['l1'][i], columns['l2'][i]):
            params = physics.Params(l1=columns['l1'][i], l2=columns['l2'][i])
        _, _, x2, y2 = physics.positions(phi1, phi2, params)
        xs.append(x2)
        ys.append(y2)
    return xs, ys


def draw(columns, out_path, default_params):
    import matplotlib
    matplotlib.use('Agg')  # headless: no display needed
    from matplotlib import pyplot

    figure, axes = pyplot.subplots(2, 2, figsize=(12, 10), constrained_layout=True)
    figure.suptitle(title(columns))
    for ax, k in zip(axes[0], ('1', '2')):
        ax.plot([wrap(a) for a in columns['phi' + k]], columns['omega' + k], '.', markersize=1.5)
        ax.set_xlim(-math.pi, math.pi)
        ax.set_xlabel(f'φ{k} (rad, wrapped to (-π, π])')
        ax.set_ylabel(f'ω{k} (rad/s)')
        ax.set_title(f'Phase portrait of rod {k}')
    ax = axes[1][0]
    ax.plot(columns['t'], energy_drift(columns), linewidth=0.8)
    ax.set_xlabel('t (s)')
    if 'W' in columns:
        ax.set_ylabel('H(t) - H(0) - W(t) (J)')
        ax.set_title('Energy balance error (W: work of torques and losses)')
    else:
        ax.set_ylabel('H(t) - H(0) (J)')
        ax.set_title('Energy drift')
    ax = axes[1][1]
    ax.plot(*lower_bob_path(columns, default_params), linewidth=0.5)
    ax.set_aspect('equal')
    ax.set_xlabel('x (m)')
    ax.set_ylabel('y (m)')
    ax.set_title('Path of the lower bob')
    try:
        figure.savefig(out_path, dpi=100)
    except OSError as error:
        raise PlotError(f'cannot write {out_path}: {error.strerror}') from None
    finally:
        pyplot.close(figure)


def parse_args(argv):
    parser = argparse.ArgumentParser(
        prog='plot', description='Draw phase portraits, energy drift and the lower bob path '
        'of a dpend_ros recording (a CSV or a bag) as a PNG.')
    parser.add_argument('csv', metavar='RUN',
                        help='a recorder CSV, or a bag (its directory or .mcap file)')
    parser.add_argument('-o', '--output', help='PNG to write (default: FILE.png)')
    parser.add_argument('--l1', type=float, default=physics.DEFAULT_L1,
                        help='upper rod length (m) when the file has no l1 column')
    parser.add_argument('--l2', type=float, default=physics.DEFAULT_L2,
                        help='lower rod length (m) when the file has no l2 column')
    return parser.parse_args(argv)


def main(args=None):
    argv = without_ros_args(args if args is not None else sys.argv)[1:]
    options = parse_args(argv)
    out_path = options.output or os.path.splitext(options.csv.rstrip(os.sep))[0] + '.png'
    try:
        try:
            defaults = physics.Params(l1=options.l1, l2=options.l2)
        except ValueError as error:
            raise PlotError(error) from None
        columns = read_columns(options.csv)
        draw(columns, out_path, defaults)
    except PlotError as error:
        print(f'plot: error: {error}', file=sys.stderr)
        sys.exit(1)
    print(f'wrote {out_path} ({len(columns["t"])} samples)')


if __name__ == '__main__':
    main()
