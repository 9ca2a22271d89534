"""
Trees against each other, in one run, as ratios: what the house and the hardening cost.

The house issue moved every module into floors (core, web, ros, tools) and changed the
path from the sim node to its simulation; the hardening added checks to every sample and
publishes joint_states at every sample. This script builds the trees as they were
(git archive of a commit, colcon build with the same venv) and measures, in pairs,
alternating A B A B, before the house against the house (BASE, HOUSE), and the house
against this tree:

- the scalar core's RK4: steps per second in pure CPython;
- the sim at real_time_factor 0 with no subscriber: the speed-up its status line reports;
- the sim at the defaults (100 Hz, real time): its CPU share of one core;
- a lockstep loop, sim and swingup from config/swingup_pendubot.yaml: periods per second
  from the sim's status lines.

Run with `make bench`, or in the built environment `python bench/bench_trees.py [--base
REV]`.
"""

import argparse
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time

import benchlib  # noqa: I100  (first: it puts the test helpers on sys.path)
from bench_sim import cpu_seconds  # noqa: I100
import domain  # noqa: F401  (a DDS domain of this run's own, kept on loopback)

#: The last commit before the house issue's layout, and the house's last commit.
BASE = 'fac2885'
HOUSE = 'eaa1a25'
ROUNDS = 2
RK4 = """
import time
try:
    from dpend_ros.core.model import physics
except ImportError:
    try:
        from dpend_ros.core import physics
    except ImportError:
        from dpend_ros import physics
params = physics.Params()
step = physics.make_rk4_step(params, 1e-3)
state = physics.state_from_omega(2.0, 2.5, 0.0, 0.0, params)
began = time.perf_counter()
for _ in range(300000):
    state = step(state)
print(300000 / (time.perf_counter() - began))
"""
STATUS = re.compile(r'sim time ([0-9.]+) s, real-time factor ([0-9.]+)')


class Tree:
    """One built tree: its environment and its executables."""

    def __init__(self, name, root):
        self.name = name
        self.root = root
        setup = os.path.join(root, 'install', 'setup.bash')
        dump = subprocess.run(['bash', '-c', f'source {setup} && env -0'], check=True,
                              capture_output=True, text=True).stdout
        self.env = dict(line.split('=', 1) for line in dump.split('\0') if '=' in line)

    def exe(self, name):
        return os.path.join(self.root, 'install', 'dpend_ros', 'lib', 'dpend_ros', name)

    def start(self, name, *args):
        return subprocess.Popen([self.exe(name), *args], env=self.env, text=True,
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL)


def stop(process):
    process.send_signal(2)
    try:
        return process.communicate(timeout=20)[0]
    except subprocess.TimeoutExpired:
        process.kill()
        return process.communicate()[0]


def status_lines(process, count, timeout=60.0):
    """Read the sim's output until ``count`` status lines; return their (t, factor)."""
    found = []
    deadline = time.monotonic() + timeout
    for line in process.stdout:
        match = STATUS.search(line)
        if match:
            found.append((float(match.group(1)), float(match.group(2))))
            if len(found) == count:
                return found
        if time.monotonic() > deadline:
            break
    raise SystemExit(f'the sim printed {len(found)} of {count} status lines')


def rk4_rate(tree):
    out = subprocess.run([sys.executable, '-c', RK4], env=tree.env,
                         capture_output=True, text=True, check=True)
    return float(out.stdout)


def speed_up(tree, namespace):
    sim = tree.start('sim', '--ros-args', '-r', f'__ns:={namespace}', '-p',
                     'real_time_factor:=0.0', '-p', 'publish_clock:=false')
    try:
        return status_lines(sim, 2)[1][1]  # the second covers a whole window
    finally:
        stop(sim)


def cpu_share(tree, namespace, seconds=15.0):
    sim = tree.start('sim', '--ros-args', '-r', f'__ns:={namespace}')
    try:
        status_lines(sim, 1)
        began_cpu, began = cpu_seconds(sim.pid), time.monotonic()
        time.sleep(seconds)
        return (cpu_seconds(sim.pid) - began_cpu) / (time.monotonic() - began)
    finally:
        stop(sim)


def lockstep_rate(tree, namespace):
    config = os.path.join(benchlib.SOURCE, 'config', 'swingup_pendubot.yaml')
    args = ('--ros-args', '-r', f'__ns:={namespace}', '--params-file', config)
    sim = tree.start('sim', *args, '-p', 'real_time_factor:=0.0')
    controller = tree.start('swingup', *args)
    try:
        (t1, _), (t2, _) = status_lines(sim, 3, timeout=120.0)[1:]
        return (t2 - t1) * 100.0 / 5.0  # 100 Hz periods over the 5 s between two lines
    finally:
        stop(controller)
        stop(sim)


MEASURES = (
    ('RK4 steps/s, pure CPython', rk4_rate, '{:,.0f}', 'higher'),
    ('sim speed-up at real_time_factor 0, no subscriber', speed_up, '{:.1f}x', 'higher'),
    ('sim CPU share at the defaults', cpu_share, '{:.1%}', 'lower'),
    ('lockstep periods/s, sim + swingup', lockstep_rate, '{:,.0f}', 'higher'),
)


def compare(old, new):
    print(f'## {old.name} against {new.name}, alternating, {ROUNDS} rounds each (median)')
    print()
    print(f'| measure | {old.name} | {new.name} | new / old | better is |')
    print('|---|---:|---:|---:|---|')
    for index, (label, measure, form, better) in enumerate(MEASURES):
        figures = {old.name: [], new.name: []}
        for turn in range(ROUNDS):
            for tree in (old, new):
                namespace = f'/bench_trees_{index}_{turn}_{len(figures[tree.name])}'
                args = (tree,) if measure is rk4_rate else (tree, namespace)
                figures[tree.name].append(measure(*args))
        a = statistics.median(figures[old.name])
        b = statistics.median(figures[new.name])
        print(f'| {label} | {form.format(a)} | {form.format(b)} | {b / a:.2f} | {better} |')
    print()


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--base', default=BASE, help='before the house (%(default)s)')
    parser.add_argument('--house', default=HOUSE, help="the house's tree (%(default)s)")
    options = parser.parse_args()
    with tempfile.TemporaryDirectory() as work:
        before = Tree(f'before ({options.base})', benchlib.build(options.base, work))
        house = Tree(f'the house ({options.house})', benchlib.build(options.house, work))
        compare(before, house)
        compare(house, Tree('this tree', benchlib.SOURCE))


if __name__ == '__main__':
    with benchlib.report('trees'):
        main()
