"""
What every benchmark shares: the test helpers on sys.path, and its table in the docs.

Each script prints Markdown as it measures, and :func:`report` writes what it printed,
with the machine, the date and the versions, to docs/benchmarks/NAME.md; the docs
include those files, so that no figure is ever typed by hand. Ratios are measured in the
same run, against the anchor that the table names.
"""

import contextlib
from datetime import datetime, timezone
import importlib.metadata
import io
import json
import os
import platform
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
SOURCE = os.path.dirname(HERE)
for folder in ('test', os.path.join('test', 'ros'), os.path.join('test', 'unit')):
    path = os.path.join(SOURCE, folder)
    if path not in sys.path:
        sys.path.insert(0, path)

TABLES = os.path.join(SOURCE, 'docs', 'benchmarks')


def bare_loop(period, seconds):
    """
    Run a bare Python loop that sleeps to deadlines ``period`` s apart, for ``seconds``.

    The floor of a thread that wakes on time: returns the deadlines and the wake-ups
    (monotonic s, two lists) and the loop's CPU time (s).
    """
    due, woke = [], []
    cpu = time.thread_time()
    deadline = time.monotonic()
    end = deadline + seconds
    while deadline < end:
        deadline += period
        delay = deadline - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        due.append(deadline)
        woke.append(time.monotonic())
    return due, woke, time.thread_time() - cpu


#: Distributions whose versions a table names, when installed.
VERSIONS = ('dpend_ros', 'numpy', 'scipy', 'numba', 'rclpy', 'aiohttp', 'dask', 'pin',
            'gymnasium', 'playwright')


def build(rev, work):
    """Build the tree of commit ``rev`` (git archive, colcon build) under ``work``; its root."""
    import subprocess
    root = os.path.join(work, rev)
    os.makedirs(root)
    archive = subprocess.run(['git', 'archive', rev], cwd=SOURCE, check=True,
                             capture_output=True).stdout
    subprocess.run(['tar', '-x', '-C', root], input=archive, check=True)
    subprocess.run(['colcon', 'build', '--event-handlers', 'console_direct-'], cwd=root,
                   check=True, capture_output=True)
    return root


def machine():
    """Return one line naming the machine: CPU, cores, memory, kernel and Python."""
    cpu = platform.processor() or platform.machine()
    try:
        with open('/proc/cpuinfo') as f:
            cpu = next(line.split(':', 1)[1].strip() for line in f
                       if line.startswith('model name'))
    except (OSError, StopIteration):
        pass
    memory = os.sysconf('SC_PAGE_SIZE') * os.sysconf('SC_PHYS_PAGES') / 2 ** 30
    return (f'{cpu}, {os.cpu_count()} cores, {memory:.0f} GiB, Linux '
            f'{platform.release()}, Python {platform.python_version()}')


def versions():
    """Return 'name version' of each installed distribution in VERSIONS."""
    found = []
    for name in VERSIONS:
        try:
            found.append(f'{name} {importlib.metadata.version(name)}')
        except importlib.metadata.PackageNotFoundError:
            pass
    return ', '.join(found)


def spaced(text):
    """Return Markdown ``text`` with a blank line before and after each table."""
    out = []
    for line in text.splitlines():
        table, before = line.startswith('|'), out[-1] if out else ''
        if out and before and table != before.startswith('|'):
            out.append('')
        out.append(line)
    return '\n'.join(out)


class _Tee(io.TextIOBase):
    """Write to the terminal and keep a copy."""

    def __init__(self, terminal):
        self.terminal = terminal
        self.copy = io.StringIO()

    def write(self, text):
        self.terminal.write(text)
        return self.copy.write(text)

    def flush(self):
        self.terminal.flush()


def footer():
    """Return the lines that say where, when and with what a table was measured."""
    script = os.path.relpath(os.path.abspath(sys.argv[0]), SOURCE)
    stamp = datetime.now(timezone.utc).strftime('%Y-%m-%d %H:%M UTC')
    return [f'- Measured {stamp} by `python {script}` on {machine()}.',
            f'- Versions: {versions()}.']


#: Figures that a benchmark names for the prose, ``{key: text}``; see :func:`figure`.
_figures = {}


def figure(key, text):
    """
    Name a figure that the README or the docs quote: written to docs/benchmarks/NAME.json.

    ``make docs`` puts it wherever a page holds ``<!-- figure NAME.KEY -->...<!-- /figure
    -->``, so that the prose quotes the last run's figure and never a retyped one.
    """
    _figures[key] = text


@contextlib.contextmanager
def report(name):
    """
    Print a benchmark's Markdown as it runs, and write it to docs/benchmarks/NAME.md.

    The file is written only when the benchmark finishes: a failed or interrupted run
    leaves the last good table in place.
    """
    tee = _Tee(sys.stdout)
    with contextlib.redirect_stdout(tee):
        yield
    os.makedirs(TABLES, exist_ok=True)
    if _figures:
        with open(os.path.join(TABLES, f'{name}.json'), 'w') as f:
            json.dump(_figures, f, indent=1, sort_keys=True)
            f.write('\n')
    path = os.path.join(TABLES, f'{name}.md')
    script = os.path.relpath(os.path.abspath(sys.argv[0]), SOURCE)
    body = spaced(tee.copy.getvalue().rstrip('\n'))
    # The docs include these files under their own headings: one level down.
    body = '\n'.join('###' + line if line.startswith('#') else line
                     for line in body.splitlines())
    with open(path, 'w') as f:
        f.write(f'<!-- written by {script}; do not edit by hand -->\n{body}\n\n'
                + '\n'.join(footer()) + '\n')
    print(f'wrote {os.path.relpath(path, SOURCE)}')
