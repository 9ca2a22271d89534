"""
examples/train_ppo.py trained with its RL library (skrl on JAX) for a short budget.

Its own command line, as `make train` runs it, twice side by side, the second for half
the budget: the training reward that PPO raises rises, the second run's curve is the
first's to its end, every figure the same (the training is repeatable: its budget is
env-steps), and the file written is a policy that numpy alone runs to the simulation v2
score recorded in it. The shipped weights scoring what
the docs say is unit/test_policy.py's.
"""

import importlib.util
import os
import subprocess
import sys

from dpend_ros.core.control import policy as pol
import numpy as np
import pytest

EXAMPLE = os.path.join(os.path.dirname(__file__), '..', '..', 'examples', 'train_ppo.py')
#: Two evaluations' worth: 2 x 20 updates of 64 rollouts of 64 envs.
STEPS = 2 * 20 * 64 * 64


def start(tmp_path, name, steps):
    env = dict(os.environ, PYTHONPATH=os.path.abspath(os.path.join(
        os.path.dirname(__file__), '..', '..')))
    out = tmp_path / f'{name}.json'
    command = [sys.executable, EXAMPLE, '--robot', 'pendubot', '--steps', str(steps),
               '--minutes', '15', '--seed', '0', '--output', str(out),
               '--release-costs', '1e3']
    log = open(tmp_path / f'{name}.log', 'w')
    return subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT, env=env), out


@pytest.fixture(scope='module')
def runs(tmp_path_factory):
    """Run the command twice side by side; return both files' policies, both stopped."""
    tmp_path = tmp_path_factory.mktemp('train')
    # The second for half the budget: its one evaluation after training is the first's
    # halfway one (the learning rate is constant, and nothing depends on the budget).
    started = [start(tmp_path, name, steps)
               for name, steps in (('first', STEPS), ('second', STEPS // 2))]
    try:
        for process, _out in started:
            process.wait(timeout=1200)
    finally:
        for process, _out in started:
            if process.poll() is None:
                process.kill()
                process.wait()
    for (process, out), name in zip(started, ('first', 'second')):
        assert process.returncode == 0, (tmp_path / f'{name}.log').read_text()[-3000:]
    return [pol.load(out) for _process, out in started]


def test_the_training_reward_rises(runs):
    curve = np.array(runs[0].trained['curve'])
    # Evaluated at 0 env-steps (the initial network) and after each 20 updates.
    assert list(curve[:, 1]) == [0, STEPS // 2, STEPS]
    returns = curve[:, 4]
    assert returns[-1] > returns[0] + 0.1, f'the reward a period went {returns}'


def test_a_second_run_of_the_command_is_the_same_training(runs):
    first, second = runs
    # Every figure of each evaluation but its wall time: the scores and the training
    # reward of the weights then, to the last bit.
    drop_wall = [row[1:] for row in first.trained['curve']]
    assert [row[1:] for row in second.trained['curve']] == drop_wall[:2]
    assert drop_wall[1][0] == STEPS // 2


def test_the_file_is_a_policy_numpy_runs_to_its_recorded_figures(runs):
    # Read and run by the package alone, as benchmark --controller policy does.
    spec = importlib.util.spec_from_file_location('train_ppo', EXAMPLE)
    train = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(train)
    policy = runs[0]
    assert policy.trained['env_steps'] == STEPS, 'on a tie of scores, the last is kept'
    row = [r for r in policy.trained['curve'] if r[1] == policy.trained['env_steps']][0]
    # The curve's figures were of the policy before its release cost was chosen: here
    # the only one tried, the catch's own.
    assert policy.release_cost == policy.catch_cost == 1e3
    assert train.simulation_score(policy)[0] == pytest.approx(row[2], abs=1e-4)
    # The training's own reward, as its defaults make it, from the evaluation's starts.
    env = train.CatchEnv(train.RETURN_ENVS, 'pendubot', 1e3, 'energy', 1.0, (3.1416, 2.0),
                         0.1)
    assert train.mean_return(policy, env) == pytest.approx(row[4], abs=1e-4)
