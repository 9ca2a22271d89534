"""
The RealAIGym simulation leaderboards: our swing-up's scores beside the published ones.

For each simulation leaderboard (v1 and v2, pendubot and acrobot;
dpend_ros.core.benchmark), the shipped swing-up runs in process with its leaderboard gains
(entries.SWINGUP_GAINS) and is scored by the leaderboard's rules. A grid over the
gains shows whether better ones exist (the shipped ones should be the grid's best), and
the same run over ROS (the benchmark's --node mode, a lockstep dpend_sim answered by the
swingup node) gives the lockstep rate and must equal the in-process trajectory. The
robustness batteries (v2 and v1) run batched on the ensemble core, on five seed sets
that did not tune anything (the mean and range reported); the v2 pendubot one also as
per-step loops, the anchor of the batch's speed-up, and over ROS on a short battery.

The published entries are those the RealAIGym leaderboard lists for simulation v2
(dfki-ric-underactuated-lab/real_ai_gym_leaderboard), as quoted in this project's issue.

Run with `make bench`, or in the built environment `python bench/bench_leaderboard.py`.
"""

import dataclasses
import itertools
import os
import subprocess
import sys
import tempfile
import time

import benchlib
from dpend_ros.core import entries
from dpend_ros.core.benchmark import battery as batch, protocols, robustness, scores
from dpend_ros.core.control import swingup, tvlqr

#: The TVLQR's catch costs tried on robustness v2.
CATCHES = (1e3, 1e5, 1e6, 1e7, 1e12)
#: The battery seed that tuned the gains, catches and plans (each run of a battery of
#: seed s draws from s + its index, so s = 0 covers 0 to 721), and the seeds of the
#: batteries reported, disjoint from it and from each other.
TUNING_SEED = 0
REPORT_SEEDS = (10_000, 20_000, 30_000, 40_000, 50_000)
#: The grid over the gains: energy_gain, catch_cost, start_torque, smoothing, lqr_r.
GRID = ((0.5, 1.0, 2.0), (1e2, 1e3), (0.5, 2.0), (1.0, 0.2, 0.05), (1.0, 10.0))


def run(proto, gains):
    controller = swingup.Controller(proto.params, proto.robot, proto.dt, proto.limits, gains)
    began = time.process_time()
    traj = protocols.run_trial(controller, proto)
    cpu = time.process_time() - began
    return (*scores.result(traj, proto.params, proto.t_final, proto.version), cpu, traj)


def scored(proto, controller):
    """Return (score, criteria, success) of ``controller`` on ``proto``."""
    return protocols.run_scored(controller, proto)[:3]


def grid_best(proto):
    best = (-1.0, None)
    for eg, catch, start, smoothing, lqr_r in itertools.product(*GRID):
        gains = swingup.Gains(energy_gain=eg, catch_cost=catch, start_torque=start,
                              elbow_stiffness=0.0, lqr_r=lqr_r, smoothing=smoothing)
        result = run(proto, gains)[0]
        if result > best[0]:
            best = (result, gains)
    return best


def over_ros(version, robot, folder):
    """Return (wall s, equal) of the benchmark's --node run beside its in-process run."""
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', ROS_DOMAIN_ID='91')
    base = ['benchmark', 'simulation', '--version', version, '--robot', robot]
    exe = os.path.join(os.path.dirname(sys.executable), '..', 'lib', 'dpend_ros')
    if not os.path.exists(os.path.join(exe, 'benchmark')):
        from ament_index_python.packages import get_package_prefix
        exe = os.path.join(get_package_prefix('dpend_ros'), 'lib', 'dpend_ros')
    command = [os.path.join(exe, 'benchmark')] + base[1:]
    subprocess.run(command + ['--output', f'{folder}/a'], check=True, env=env,
                   capture_output=True)
    began = time.monotonic()
    subprocess.run(command + ['--output', f'{folder}/b', '--node', 'dpend_swingup',
                              '--start', '--namespace', f'/bench_{robot}'],
                   check=True, env=env, capture_output=True)
    wall = time.monotonic() - began
    with open(f'{folder}/a/sim_swingup.csv', 'rb') as a, \
            open(f'{folder}/b/sim_swingup.csv', 'rb') as b:
        return wall, a.read() == b.read()


def battery(robot, workers, folder, version='v2', *extra):
    """Run a robustness battery through the installed command; return its outputs."""
    command = [os.path.join(os.path.dirname(benchmark_executable()), 'benchmark'),
               'robustness', '--version', version, '--robot', robot, '--output', folder,
               '--workers', str(workers), *extra]
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', ROS_DOMAIN_ID='91')
    began = time.monotonic()
    done = subprocess.run(command, capture_output=True, text=True, env=env)
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(command[1:4])} failed: {done.stderr[-2000:]}")
    wall = time.monotonic() - began
    values = dict(line.split(': ', 1) for line in done.stdout.splitlines() if ': ' in line)
    return wall, values


def seed_sets(robot, version, controller, folder):
    """
    Run the battery once for each of REPORT_SEEDS; return its table cells and the mean.

    Each criterion as the mean over the seed sets, the score as the mean and its range,
    and the wall time of one battery (2 workers, batched).
    """
    runs = []
    for seed in REPORT_SEEDS:
        runs.append(battery(robot, 2, f'{folder}/{robot}{controller}{version}{seed}', version,
                            '--controller', controller, '--seed', str(seed)))
    criteria = robustness.robustness_criteria(version)
    means = [sum(float(v[c].replace(' %', '')) for _w, v in runs) / len(runs)
             for c in criteria]
    totals = [float(v['score']) for _w, v in runs]
    mean = sum(totals) / len(totals)
    cells = ([f'{m:.1f}' for m in means]
             + [f'{mean:.3f} ({min(totals):.3f} to {max(totals):.3f})',
                f'{sum(w for w, _v in runs) / len(runs):.1f}'])
    return cells, mean


def integrators():
    """Print how the scores move between the protocol's RK4 (rk4_joint) and rk4."""
    print()
    print("The protocol's integration: the same controllers on the protocol's RK4 on the "
          'joint state (`rk4_joint`, the default, as their simulator steps it) and on RK4 '
          'on the canonical state (`rk4`, `--integrator rk4`, which the scores were '
          'measured on before), simulation and the robustness v2 battery of seed '
          f'{REPORT_SEEDS[0]}, batched in this process:')
    print()
    print('| leaderboard | robot | controller | rk4_joint | rk4 |')
    print('|---|---|---|---|---|')
    for (version, robot), proto in sorted(protocols.PROTOCOLS.items()):
        for controller in [c for c in entries.CONTROLLERS if entries.offers(c, proto)]:
            cells = []
            for name in ('rk4_joint', 'rk4'):
                varied = dataclasses.replace(proto, integrator=name)
                made = entries.make_controller(controller, varied)
                cells.append(f'{scored(varied, made)[0]:.3f}')
            print(f'| simulation {version} | {robot} | {controller} | ' + ' | '.join(cells)
                  + ' |')
    for robot in ('pendubot', 'acrobot'):
        proto = protocols.protocol('v2', robot)
        cases = robustness.robustness_cases(proto, seed=REPORT_SEEDS[0])
        for controller in entries.CONTROLLERS:
            cells = []
            for name in ('rk4_joint', 'rk4'):
                varied = dataclasses.replace(proto, integrator=name)
                results = batch.run_batch(entries.make_controller(controller, varied), varied,
                                          cases)
                cells.append(f'{robustness.robustness_scores(results)[1]:.3f}')
            print(f'| robustness v2 | {robot} | {controller} | ' + ' | '.join(cells) + ' |')


def benchmark_executable():
    from ament_index_python.packages import get_package_prefix
    return os.path.join(get_package_prefix('dpend_ros'), 'lib', 'dpend_ros', 'benchmark')


def main():
    with benchlib.report('leaderboard'):
        print('# RealAIGym simulation leaderboards')
        print()
        print("The protocol's RK4 on the joint state (`rk4_joint`) at dt = 0.002 s for 10 s "
              'from hanging at rest, 6 N m on the actuated joint, the design less Ir, b and '
              'cf; scored by the rules of the leaderboard (dpend_ros.core.benchmark).')
        print()
        print('| leaderboard | robot | design | shipped swing-up | success | swing-up time '
              '(s) | energy (J) | torque cost | smoothness | velocity cost | grid best | '
              'CPU per run (s) |')
        print('|---|---|---|---|---|---|---|---|---|---|---|---|')
        shipped = {}
        for (version, robot), proto in sorted(protocols.PROTOCOLS.items()):
            gains = entries.SWINGUP_GAINS[(version, robot)]
            result, values, succeeded, cpu, _traj = run(proto, gains)
            shipped[(version, robot)] = result
            best, _gains = grid_best(proto)
            print(f'| simulation {version} | {robot} | {proto.design} | {result:.3f} | '
                  f'{int(succeeded)} | {values["swingup_time"]:.2f} | '
                  f'{values["energy"]:.2f} | {values["tau_cost"]:.2f} | '
                  f'{values["tau_smoothness"]:.3f} | {values["velocity_cost"]:.1f} | '
                  f'{best:.3f} | {cpu:.2f} |')
        print()
        print('Our TVLQR swing-up (`--controller tvlqr`, dpend_ros.core.control.tvlqr): the '
              'shipped 2 s plan, tracked by a time-varying LQR, then the upright LQR; and the '
              'same plan made anew in this run by its rule (entries.make_plan: SLSQP from '
              f'{len(entries.PLAN_SWINGS)} starts, one BLAS thread, the best by the simulation '
              'score kept), its score, its largest distance from the shipped plan in the '
              'state, and its time:')
        print()
        print('| leaderboard | robot | TVLQR | success | swing-up time (s) | energy (J) | '
              'torque cost | smoothness | velocity cost | plan made anew | from the shipped '
              'plan | planning (s) |')
        print('|---|---|---|---|---|---|---|---|---|---|---|---|')
        ours = {}
        for (version, robot), proto in sorted(protocols.PROTOCOLS.items()):
            spec = entries.TVLQR_SPECS[(version, robot)]
            gains = spec.gains(version, robot)
            plan = tvlqr.load_plan(tvlqr.plan_path(version, robot))
            result, values, succeeded = scored(proto, tvlqr.TvlqrController(
                proto.params, robot, plan, proto.limits, gains))
            ours[(version, robot)] = result
            began = time.monotonic()
            anew, again = entries.make_plan(version, robot)
            planning = time.monotonic() - began
            distance = float(abs(anew.x - plan.x).max())
            print(f'| simulation {version} | {robot} | {result:.3f} | {int(succeeded)} | '
                  f'{values["swingup_time"]:.2f} | {values["energy"]:.2f} | '
                  f'{values["tau_cost"]:.2f} | {values["tau_smoothness"]:.3f} | '
                  f'{values["velocity_cost"]:.1f} | {again:.3f} | {distance:.1e} | '
                  f'{planning:.1f} |')
            benchlib.figure(f'tvlqr_{version}_{robot}', f'{result:.3f}')
        print()
        print('Beside the published simulation v2 entries (RealAIGym leaderboard):')
        print()
        print('| robot | dpend_ros swing-up | dpend_ros TVLQR | TVLQR | History SAC |')
        print('|---|---|---|---|---|')
        for robot in ('pendubot', 'acrobot'):
            published = protocols.PUBLISHED_V2[robot]
            print(f'| {robot} | {shipped[("v2", robot)]:.3f} | {ours[("v2", robot)]:.3f} | '
                  f'{published["TVLQR"]:.3f} | {published["History SAC"]:.3f} |')
        for robot in ('pendubot', 'acrobot'):
            benchlib.figure(f'v2_{robot}', f'{shipped[("v2", robot)]:.3f}')
        integrators()
        print()
        print('Over ROS: `benchmark simulation --node dpend_swingup --start`, a lockstep '
              'dpend_sim answered by the swingup node, 5000 periods:')
        print()
        print('| robot | wall time (s), with both nodes starting | periods/s | trajectory '
              'equals the in-process one |')
        print('|---|---|---|---|')
        with tempfile.TemporaryDirectory() as folder:
            for robot in ('pendubot', 'acrobot'):
                wall, equal = over_ros('v2', robot, f'{folder}/{robot}')
                print(f'| {robot} | {wall:.1f} | {5000 / wall:.0f} | '
                      f'{"bit for bit" if equal else "NO"} |')
        print()
        print('## Robustness v2')
        print()
        cases = len(robustness.robustness_cases(protocols.protocol('v2', 'pendubot')))
        print(f'The battery of {cases} runs (the published protocol has as many: 10 x 21 '
              'model, 21 x 10 velocity noise, 21 x 10 torque noise, 21 torque response, '
              '21 delay, 50 perturbation), in process, the shipped swing-up with its v2 '
              'gains and the TVLQR, batched on the ensemble core (`--engine batch`, the '
              "default). The pulses act through the protocol's actuation matrix (none on "
              'the passive joint). Each figure is the mean over '
              f'{len(REPORT_SEEDS)} batteries of seeds {", ".join(map(str, REPORT_SEEDS))} '
              f'(`--seed`), none of them the seed that tuned the gains ({TUNING_SEED}); the '
              'score with its range over them:')
        print()
        names = [robustness.ROBUSTNESS_HEADERS[c] for c in robustness.ROBUSTNESS]
        print('| robot | controller | ' + ' | '.join(names) + ' | score, mean (range) | '
              'published TVLQR | published best | wall time a battery, 2 workers, batched '
              '(s) |')
        print('|---|---|' + '---|' * (len(names) + 4))
        with tempfile.TemporaryDirectory() as folder:
            for robot, controller in itertools.product(('pendubot', 'acrobot'),
                                                       ('swingup', 'tvlqr')):
                cells, mean = seed_sets(robot, 'v2', controller, folder)
                published = protocols.PUBLISHED_ROBUSTNESS_V2[robot]
                best = max((v, k) for k, v in published.items() if k != 'TVLQR')
                print(f'| {robot} | {controller} | ' + ' | '.join(cells[:-1])
                      + f' | {published["TVLQR"]:.3f} | {best[0]:.3f} ({best[1]}) | '
                      f'{cells[-1]} |')
                name = f'robustness_{robot}' if controller == 'swingup' \
                    else f'tvlqr_robustness_{robot}'
                benchlib.figure(name, f'{mean:.3f}')
            print()
            print("The TVLQR's catch after its plan (the upright LQR's cost-to-go below "
                  'which it balances; above, energy pumping swings up again), over the v2 '
                  f'battery of the tuning seed {TUNING_SEED}, batched in this process; the '
                  'shipped one in bold:')
            print()
            print('| robot | ' + ' | '.join(f'{c:g}' for c in CATCHES) + ' |')
            print('|---|' + '---|' * len(CATCHES))
            for robot in ('pendubot', 'acrobot'):
                proto = protocols.protocol('v2', robot)
                spec = entries.TVLQR_SPECS[('v2', robot)]
                plan = tvlqr.load_plan(tvlqr.plan_path('v2', robot))
                cases = robustness.robustness_cases(proto, seed=TUNING_SEED)
                cells = []
                for catch in CATCHES:
                    gains = dataclasses.replace(spec.gains('v2', robot), catch_cost=catch)
                    made = tvlqr.TvlqrController(proto.params, robot, plan, proto.limits,
                                                 gains)
                    results = batch.run_batch(made, proto, cases)
                    value = f'{robustness.robustness_scores(results)[1]:.3f}'
                    cells.append(f'**{value}**' if catch == spec.catch_cost else value)
                print(f'| {robot} | ' + ' | '.join(cells) + ' |')
            print()
            print('The pendubot battery by engine and workers, against the anchor, a '
                  'per-step loop a run on one worker (`--engine loop --workers 1`), in '
                  'the same run; every way writes the same robustness.csv:')
            print()
            print('| engine | workers | wall time (s) | speed-up | same runs |')
            print('|---|---|---|---|---|')
            anchor = None
            for engine, workers in (('loop', 1), ('loop', 2), ('batch', 1), ('batch', 2)):
                out = f'{folder}/{engine}{workers}'
                wall, _values = battery('pendubot', workers, out, 'v2', '--engine', engine)
                with open(f'{out}/robustness.csv') as f:
                    runs = f.read()
                if anchor is None:
                    anchor, reference = wall, runs
                print(f'| {engine} | {workers} | {wall:.1f} | {anchor / wall:.1f} | '
                      f'{"yes" if runs == reference else "NO"} |')
                if engine == 'batch':
                    benchlib.figure(f'batch_speedup_{workers}', f'{anchor / wall:.0f}')
                    benchlib.figure(f'batch_wall_{workers}', f'{wall:.1f}')
            benchlib.figure('loop_wall_1', f'{anchor:.0f}')
        print()
        print('The wall times include starting the command (about a second).')
        print()
        print('Over ROS: `benchmark robustness --node dpend_swingup --start`, lanes of a '
              'lockstep dpend_sim answered by the swingup node, on a short battery (one '
              'point a criterion, 15 runs) beside the same battery in process (1 worker):')
        print()
        print('| lanes (--sims) | runs | wall time (s) | s a run | in process, s a run | '
              'final states equal |')
        print('|---|---|---|---|---|---|')
        small = ('--points', '1', '--repetitions', '1', '--perturbations', '1')
        full = len(robustness.robustness_cases(protocols.protocol('v2', 'pendubot')))
        with tempfile.TemporaryDirectory() as folder:
            inside, _values = battery('pendubot', 1, f'{folder}/in', 'v2', *small)
            with open(f'{folder}/in/robustness.csv') as f:
                reference = f.read()
            runs = reference.count('\n') - 1
            for sims in (1, 2):
                # A patient --timeout: on a loaded or slow machine a lane's reset can take
                # longer than the default 10 s (issue 26's patience is still to come).
                wall, _values = battery('pendubot', 1, f'{folder}/ros{sims}', 'v2', *small,
                                        '--node', 'dpend_swingup', '--start', '--sims',
                                        str(sims), '--namespace', f'/bench_battery{sims}',
                                        '--timeout', '60')
                with open(f'{folder}/ros{sims}/robustness.csv') as f:
                    equal = f.read() == reference
                print(f'| {sims} | {runs} | {wall:.1f} | {wall / runs:.2f} | '
                      f'{inside / runs:.2f} | {"yes" if equal else "NO"} |')
                if sims == 1:
                    benchlib.figure('ros_battery_run', f'{wall / runs:.1f}')
                    benchlib.figure('ros_battery_minutes', f'{full * wall / runs / 60:.0f}')
        print()
        print('The wall times include starting the lanes (a sim and a controller each).')
        print()
        print('## Robustness v1')
        print()
        criteria = robustness.robustness_criteria('v1')
        cases = len(robustness.robustness_cases(protocols.protocol('v1', 'pendubot')))
        print(f'The v1 battery of {cases} runs on the v1 plants (pendubot design A.0 model '
              '2.0, acrobot design C.0 model 3.0), the shipped swing-up with its v1 gains and '
              'the TVLQR on its v1 plans; a run succeeds when any state comes within (0.1, '
              '0.1, 0.5, 0.5) of the upright. The mean over the same seed sets:')
        print()
        names = [robustness.ROBUSTNESS_HEADERS[c] for c in criteria]
        print('| robot | controller | ' + ' | '.join(names) + ' | score, mean (range) | '
              'wall time a battery, 2 workers, batched (s) |')
        print('|---|---|' + '---|' * (len(names) + 2))
        with tempfile.TemporaryDirectory() as folder:
            for robot, controller in itertools.product(('pendubot', 'acrobot'),
                                                       ('swingup', 'tvlqr')):
                cells, mean = seed_sets(robot, 'v1', controller, folder)
                print(f'| {robot} | {controller} | ' + ' | '.join(cells) + ' |')
                name = 'robustness_v1' if controller == 'swingup' else 'tvlqr_robustness_v1'
                benchlib.figure(f'{name}_{robot}', f'{mean:.3f}')


if __name__ == '__main__':
    main()
