"""
The global controller (mppi): its compute a control period, and its swing-up in real time.

In process: simulation v2 (10 s from hanging, its score's criteria) beside the TVLQR in
the same run and the published entries; and a knocked v3 run (60 s, seed 1) of the
shipped controller on each robot with each call timed, with the rollouts compiled
(numba) and in numpy (the anchor, in the same run; the same torques bit for bit): the
compute a period (p50, p99, max and mean) against the 2 ms period, and a plan's (the
call after a knot began makes the next knot's plan, in process) against the knot it
must fit in. The robustness v2 battery in process on the seed sets of bench_leaderboard
(none tuned anything: the gains were tuned on simulation runs of knock seeds 1001 to
1003), its mean and range.

Over ROS: the real ``mppi`` node against a free-running ``sim`` at 500 Hz in real time,
on the v2 board's plant, from hanging (the sim paused until the node has designed itself
from its parameters), 20 s: when the pendulum is up for good (the end of
the lower rod above 95 % of the top to the run's end), the real-time factor that the sim
reports on /diagnostics, and the node's CPU (its process's, over the run's wall time).

Run with `make bench`, or in the built environment `python bench/bench_mppi.py`.
"""

import math
import os
import statistics
import tempfile
import time

import benchlib  # noqa: I100  (first: it puts the test helpers on sys.path)
from bench_leaderboard import REPORT_SEEDS, seed_sets, TUNING_SEED  # noqa: E402, I100
from dds import TestNode  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from dpend_ros.core import entries  # noqa: E402
from dpend_ros.core.benchmark import protocols, robustness, scores  # noqa: E402
from dpend_ros.core.control import mppi, mppi_numba  # noqa: E402
from dpend_ros.ros.harness import trial  # noqa: E402
from dpend_ros.ros.topics import diagnostics, phase_state  # noqa: E402
import numpy as np  # noqa: E402
from processes import RosProcess  # noqa: E402
from sim_helpers import set_parameters  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

#: Simulated seconds of the real-time runs.
REAL_TIME = 20.0


class Timed:
    """A controller whose every call is timed (s), and whether it made a plan."""

    def __init__(self, controller):
        self.controller = controller
        self.calls = []
        self.plans = []

    def reset(self):
        self.controller.reset()

    def torques(self, *measured):
        plans = self.controller.plans
        began = time.perf_counter()
        tau = self.controller.torques(*measured)
        spent = time.perf_counter() - began
        self.calls.append(spent)
        if self.controller.plans > plans:
            self.plans.append(spent)
        return tau


def simulation_v2(robot):
    proto = protocols.protocol('v2', robot)
    cells = []
    for name in ('mppi', 'tvlqr'):
        began = time.process_time()
        traj = protocols.run_trial(entries.make_controller(name, proto), proto)
        cpu = time.process_time() - began
        cells.append((*scores.result(traj, proto.params, proto.t_final, 'v2'), cpu))
    (ours, values, succeeded, cpu), (anchor, *_rest) = cells
    published = ', '.join(f'{k} {v:.3f}' for k, v in protocols.PUBLISHED_V2[robot].items())
    print(f'| {robot} | {ours:.3f} | {int(succeeded)} | {values["swingup_time"]:.2f} | '
          f'{values["energy"]:.1f} | {values["tau_cost"]:.1f} | '
          f'{values["tau_smoothness"]:.3f} | {values["velocity_cost"]:.0f} | {cpu:.1f} s | '
          f'{anchor:.3f} | {published} |')
    benchlib.figure(f'v2_{robot}', f'{ours:.3f}')


def in_process(robot):
    proto = protocols.protocol('v3', robot)
    plan_p50 = {}
    torques = {}
    for backend in mppi.BACKENDS:
        made = entries.make_controller('mppi', proto)
        timed = Timed(mppi.Controller(made.params, robot, made.period, proto.limits,
                                      made.gains, backend=backend))
        traj = protocols.run_trial(timed, proto, seed=1)
        torques[backend] = traj.u_con.tobytes() + traj.x.tobytes()
        calls, plans = np.array(timed.calls) * 1e3, np.array(timed.plans) * 1e3
        p50, p99 = np.percentile(calls, [50, 99])
        q50, q99 = np.percentile(plans, [50, 99])
        plan_p50[backend] = q50
        knot = timed.controller.knot * 1e3
        print(f'| {robot} | {backend} | {p50:.3f} | {p99:.2f} | {calls.max():.1f} | '
              f'{calls.mean():.3f} | {100 * calls.mean() / (proto.dt * 1e3):.0f} % | '
              f'{len(plans)} | {q50:.2f} | {q99:.2f} | {plans.max():.1f} | '
              f'{100 * q99 / knot:.0f} % |')
        if backend == 'numba':
            benchlib.figure(f'period_mean_ms_{robot}', f'{calls.mean():.3f}')
            benchlib.figure(f'plan_p99_ms_{robot}', f'{q99:.2f}')
    assert torques['numba'] == torques['numpy'], 'the backends drove different torques'
    return plan_p50['numpy'] / plan_p50['numba']


def cpu_seconds(pid):
    """Return a process's user and system CPU time (s), from /proc."""
    with open(f'/proc/{pid}/stat') as f:
        fields = f.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def up(row):
    return -math.cos(row['phi1']) * 0.2 - math.cos(row['phi2']) * 0.3 > 0.95 * 0.5


def real_time(ros, robot):
    proto = protocols.protocol('v2', robot)
    ns = f'/bench_mppi_{os.getpid()}_{robot}'
    samples = ros.subscribe(Float64MultiArray, f'{ns}/phase_state', qos=phase_state.qos())
    health = ros.subscribe(DiagnosticArray, diagnostics.TOPIC)
    node = RosProcess('mppi', *trial.mppi_arguments(proto, ns, 'dpend_mppi'))
    sim = None
    try:
        # The sim waits, paused, until the node has designed itself from its parameters.
        sim = RosProcess('sim', *trial.sim_arguments(proto, ns, lockstep=False,
                                                     real_time_factor=1.0))
        node.wait_for_output('plans of')
        assert set_parameters(ros, f'{ns}/dpend_sim', paused=False)[0].successful
        samples.wait_for(1, timeout=60.0)
        began, cpu0 = time.monotonic(), cpu_seconds(node.popen.pid)
        samples.wait_for(round(REAL_TIME / proto.dt), timeout=10 * REAL_TIME)
        wall, cpu = time.monotonic() - began, cpu_seconds(node.popen.pid) - cpu0
    finally:
        for process in (sim, node):
            if process is not None:
                process.stop()
    rows = [phase_state.decode(m) for m in samples.snapshot()][:round(REAL_TIME / proto.dt)]
    since = None
    for row in rows:
        since = (row['t'] if since is None else since) if up(row) else None
    # /diagnostics is one topic for the graph: this sim's statuses are named by its node.
    factors = [float(kv.value) for msg in health.snapshot() for status in msg.status
               if status.name.startswith(f'{ns}/')
               for kv in status.values if kv.key == 'achieved real-time factor']
    ros.unsubscribe(samples)
    ros.unsubscribe(health)
    when = f'{since:.2f} s' if since is not None else f'not within {REAL_TIME:g} s'
    factor = statistics.median(factors) if factors else float('nan')
    print(f'| {robot} | {when} | {factor:.3f} | {100 * cpu / wall:.0f} % |')
    benchlib.figure(f'realtime_up_{robot}', when)


def robustness_v2():
    cases = len(robustness.robustness_cases(protocols.protocol('v2', 'pendubot')))
    print(f'Robustness v2 in process: the battery of {cases} runs, each figure the mean over '
          f'{len(REPORT_SEEDS)} batteries of seeds {", ".join(map(str, REPORT_SEEDS))} '
          f'(`--seed`; the battery seed that tuned the swing-up and the TVLQR was '
          f'{TUNING_SEED}, and none tuned mppi), the score with its range:')
    print()
    names = [robustness.ROBUSTNESS_HEADERS[c] for c in robustness.ROBUSTNESS]
    print('| robot | ' + ' | '.join(names) + ' | score, mean (range) | published TVLQR | '
          'published best | wall time a battery, 2 workers (s) |')
    print('|---|' + '---|' * (len(names) + 4))
    with tempfile.TemporaryDirectory() as folder:
        for robot in protocols.ROBOTS:
            cells, mean = seed_sets(robot, 'v2', 'mppi', folder)
            published = protocols.PUBLISHED_ROBUSTNESS_V2[robot]
            best = max((v, k) for k, v in published.items() if k != 'TVLQR')
            print(f'| {robot} | ' + ' | '.join(cells[:-1]) + f' | {published["TVLQR"]:.3f} '
                  f'| {best[0]:.3f} ({best[1]}) | {cells[-1]} |')
            benchlib.figure(f'robustness_{robot}', f'{mean:.3f}')


def main():
    if mppi_numba.available():
        mppi_numba.warm_up()  # numba's compilation (or its cache's load) is not a run's CPU
    print('## The global controller (mppi): scores, compute a period, and real time over ROS')
    print()
    print('Simulation v2 in process (the default gains, not tuned on it), beside the TVLQR '
          'in the same run:')
    print()
    print('| robot | mppi | success | swing-up time (s) | energy (J) | torque cost | '
          'smoothness | velocity cost | CPU a run | TVLQR | published |')
    print('|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|')
    for robot in protocols.ROBOTS:
        simulation_v2(robot)
    print()
    knot = entries.mppi_gains(protocols.protocol('v3', 'pendubot')).knot_periods
    print('In process, a knocked v3 run (60 s, seed 1) of the shipped gains, every call '
          f'timed; a plan is made once a knot ({knot} periods, {2 * knot} ms) for the next '
          'knot, so it must fit in a knot. The rollouts compiled (numba, the default where '
          "it is installed) and in numpy's columns, the anchor (the same torques, bit for "
          'bit, checked):')
    print()
    print('| robot | rollouts | a period, p50 (ms) | p99 (ms) | max (ms) | mean (ms) | of the '
          '2 ms period | plans | a plan, p50 (ms) | p99 (ms) | max (ms) | p99, of its knot |')
    print('|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|')
    ratios = {robot: in_process(robot) for robot in protocols.ROBOTS}
    print()
    print('A plan in numpy over a plan compiled, p50 over p50 in the same run: '
          + ', '.join(f'{robot} {r:.1f}' for robot, r in ratios.items()) + '.')
    for robot, r in ratios.items():
        benchlib.figure(f'numba_speedup_{robot}', f'{r:.1f}')
    print()
    robustness_v2()
    print()
    print('Over ROS, the `mppi` node against a free-running `sim` at 500 Hz in real time '
          f"(the v2 board's plant, from hanging, {REAL_TIME:g} s):")
    print()
    print('| robot | up for good from | achieved real-time factor (median of /diagnostics) '
          "| the node's CPU, of one core |")
    print('|---|---:|---:|---:|')
    ros = TestNode()
    try:
        for robot in protocols.ROBOTS:
            real_time(ros, robot)
    finally:
        ros.close()


if __name__ == '__main__':
    with benchlib.report('mppi'):
        main()
