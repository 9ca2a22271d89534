"""
The learned policy (`--controller policy`): scored like every controller, beside the field's.

The shipped policies (dpend_ros/core/control/policies/, trained by examples/train_ppo.py
with skrl's PPO; their training is in each file's ``trained``) run in process, on numpy
alone, through the RealAIGym protocols (dpend_ros.core.benchmark): simulation v2,
simulation v3 on the five knock seeds of bench_v3 and the robustness v2 battery on the
five seed sets of bench_leaderboard, none of which the training saw (its first stage
trains on the nominal plant; its second draws variations over the battery's ranges from
its own seeds, and chooses its best on a sample of the battery of the tuning seed 0; no
stage sees the knocks). The shipped TVLQR runs the
same protocols in the same run, the anchor. One run of each robot goes over ROS (the
benchmark's --node mode with --start, the `policy` node) and must equal the in-process
trajectory byte for byte.

The published entries are the RealAIGym leaderboards' (real_ai_gym_leaderboard), as
quoted in dpend_ros.core.benchmark.protocols.

Run with `make bench`, or in the built environment `python bench/bench_policy.py`.
"""

import statistics
import tempfile

from bench_leaderboard import REPORT_SEEDS, scored, seed_sets
from bench_v3 import over_ros, run as run_v3, SEEDS as V3_SEEDS
import benchlib
from dpend_ros.core import entries
from dpend_ros.core.benchmark import protocols, robustness

CONTROLLERS = ('policy', 'tvlqr')


def published(table, robot):
    return ', '.join(f'{k} {v:.3f}' for k, v in table[robot].items())


def main():
    with benchlib.report('policy'):
        print('# The learned policy')
        print()
        print('Each score in process, on numpy alone; robustness v2 as the mean (range) '
              f'over the battery seeds {", ".join(map(str, REPORT_SEEDS))}, simulation v3 '
              f'over the knock seeds {", ".join(map(str, V3_SEEDS))}, none seen in '
              'training; the shipped TVLQR in the same run.')
        print()
        headers = [robustness.ROBUSTNESS_HEADERS[c] for c in robustness.ROBUSTNESS]
        print('| robot | controller | simulation v2 | ' + ' | '.join(headers)
              + ' | robustness v2, mean (range) | simulation v3, mean (range) |')
        print('|---|---|---:|' + '---:|' * len(headers) + '---:|---:|')
        with tempfile.TemporaryDirectory() as folder:
            for _board, robot in entries.POLICIES:
                v2 = protocols.protocol('v2', robot)
                for name in CONTROLLERS:
                    simulation = scored(v2, entries.make_controller(name, v2))[0]
                    cells, mean = seed_sets(robot, 'v2', name, folder)
                    v3 = protocols.protocol('v3', robot)
                    knocked = [run_v3(name, v3, seed)[0]['score'] for seed in V3_SEEDS]
                    v3_mean = statistics.fmean(knocked)
                    print(f'| {robot} | {name} | {simulation:.3f} | '
                          + ' | '.join(cells[:-1])
                          + f' | {v3_mean:.3f} ({min(knocked):.3f} to {max(knocked):.3f}) |')
                    benchlib.figure(f'{name}_v2_{robot}', f'{simulation:.3f}')
                    benchlib.figure(f'{name}_robustness_{robot}', f'{mean:.3f}')
                    benchlib.figure(f'{name}_v3_{robot}', f'{v3_mean:.3f}')
                print(f'| {robot} | published | {published(protocols.PUBLISHED_V2, robot)} | '
                      + ' | ' * len(headers)
                      + f'{published(protocols.PUBLISHED_ROBUSTNESS_V2, robot)} | '
                      f'{published(protocols.PUBLISHED_V3, robot)} |')
        print()
        print("The training of each shipped policy, stage by stage (its file's `trained`, "
              'and the warm start it names); each stage keeps the best of its evaluations, '
              'found after these env-steps:')
        print()
        print('| robot | stage | command | env-steps | wall time (s) |')
        print('|---|---:|---|---:|---:|')
        for _board, robot in entries.POLICIES:
            stages = [entries.shipped_policy('v2', robot).trained]
            while 'command' in stages[0].get('init', {}):
                stages.insert(0, stages[0]['init'])
            for k, trained in enumerate(stages, 1):
                # A warm start that is no training run (a clone) is said in the row.
                clone = trained.get('init', {}).get('clone')
                start = f' (from {clone})' if clone else ''
                print(f"| {robot} | {k} | `{trained.get('command', '')}`{start} | "
                      f"{trained.get('env_steps', 0):,} | {trained.get('wall_s', '')} |")
                suffix = '' if k == 1 else f'_stage{k}'
                benchlib.figure(f'wall_{robot}{suffix}',
                                f"{trained.get('wall_s', 0) / 60.0:.0f}")
                benchlib.figure(f'steps_{robot}{suffix}',
                                f"{trained.get('env_steps', 0) / 1e6:.2f} M")
        print()
        for _board, robot in entries.POLICIES:
            with tempfile.TemporaryDirectory() as out:
                same, wall = over_ros(robot, V3_SEEDS[0], out, 'policy')
            print(f'Over ROS (`benchmark simulation --version v3 --controller policy --node '
                  f'dpend_policy --start`, {robot}, seed {V3_SEEDS[0]}): the trajectory is '
                  f'the in-process one bit for bit: {"yes" if same else "NO"}; the 60 s run '
                  f'in lockstep took {wall:.0f} s of wall time.')
            print()


if __name__ == '__main__':
    main()
