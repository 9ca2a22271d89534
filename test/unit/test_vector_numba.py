"""The vector env's compiled passes: numpy's path and the single env's numbers, bit for bit."""

import importlib.util

from dpend_ros.core.model import ensemble_numba
from needs import need
import numpy as np
import pytest

need(importlib.util.find_spec('gymnasium') is not None, 'gymnasium is not installed')
need(ensemble_numba.available(), 'numba is not installed')
import dpend_ros.envs  # noqa: E402,F401,I100 (after the checks; registers the ids)
from dpend_ros.envs import vector_numba  # noqa: E402
from dpend_ros.envs.vector import PendulumVectorEnv  # noqa: E402
import gymnasium  # noqa: E402,I100

SPREAD = {'start_spread': (0.4, 0.4, 1.0, 1.0)}
CASES = {
    'pendubot, quadratic, two steps an action': {
        'robot': 'pendubot', 'control_period': 0.004, 'episode_time': 0.1},
    'acrobot, energy reward, normalized': {
        'robot': 'acrobot', 'reward': 'energy', 'normalize_actions': True,
        'episode_time': 0.06},
    'pendubot, rk4, 3 steps an action, pair of limits': {
        'robot': 'pendubot', 'integrator': 'rk4', 'dt': 0.001, 'control_period': 0.003,
        'episode_time': 0.09, 'max_effort': (3.0, 0.0), 'reward_q': (1.0, 2.0, 0.5, 0.25),
        'reward_r': 0.1, 'max_velocity': 2.0},
}


def run(n, actions, switch, monkeypatch, **options):
    """Return every observation, reward and end of a vector env, with numba on or off."""
    monkeypatch.setenv(ensemble_numba.SWITCH, switch)
    env = PendulumVectorEnv(num_envs=n, **SPREAD, **options)
    assert (env._passes is not None) == (switch == '1'), 'the path under test is taken'
    obs, _ = env.reset(seed=3)
    out = [obs]
    gains, ends = [], []
    for action in actions:
        obs, reward, terminated, truncated, info = env.step(action)
        assert info == {}
        out.append(obs)
        gains.append(reward)
        ends.append(np.stack([terminated, truncated]))
    return np.array(out), np.array(gains), np.array(ends), env.measured


@pytest.mark.parametrize('case', list(CASES))
def test_the_compiled_passes_give_numpys_numbers(case, monkeypatch):
    options = CASES[case]
    n, steps = 7, 90
    # Beyond the limits too: the torques are clipped as numpy clips them.
    actions = np.random.default_rng(11).uniform(-9.0, 9.0, (steps, n, 1))
    if options.get('normalize_actions'):
        actions /= 6.0
    actions[5, 2] = 0.0  # a free step among forced ones
    compiled = run(n, actions, '1', monkeypatch, **options)
    plain = run(n, actions, '0', monkeypatch, **options)
    for a, b in zip(compiled, plain):
        np.testing.assert_array_equal(a, b)
    assert compiled[2][:, 1].sum() >= n * 2, 'episodes end and restart on their own'


@pytest.mark.parametrize('case', list(CASES))
def test_each_env_of_the_compiled_path_is_the_single_env(case, monkeypatch):
    options = CASES[case]
    n, steps = 4, 40
    actions = np.random.default_rng(5).uniform(-1.0, 1.0, (steps, n, 1))
    obs_v, rewards_v, ends_v, _ = run(n, actions, '1', monkeypatch, **options)
    for i in range(n):
        env = gymnasium.make('dpend_ros/Pendubot-v0', **SPREAD, **options)
        obs, _ = env.reset(seed=3 + i)
        restart = False
        for k, action in enumerate(actions[:, i]):
            np.testing.assert_array_equal(obs, obs_v[k, i])
            if restart:
                obs, _ = env.reset()
                assert rewards_v[k, i] == 0.0
                restart = False
                continue
            obs, reward, terminated, truncated, _ = env.step(action)
            assert reward == rewards_v[k, i]
            assert [terminated, truncated] == list(ends_v[k, :, i])
            restart = terminated or truncated


# Both integrators' rows: rk4's canonical stepper and rk4_joint's joint states. From
# omega1 = 1000 rk4_joint's state stays finite while its reward overflows to -inf.
@pytest.mark.parametrize('integrator, omega1', [
    ('rk4', 1000.0), ('rk4_joint', 3000.0), ('rk4_joint', 1000.0)])
def test_a_row_that_blows_up_ends_and_keeps_its_last_sound_state(
        integrator, omega1, monkeypatch):
    # dt = 0.1 and omega1 = 1000 are each allowed, and RK4 gives NaN or overflows.
    options = {'dt': 0.1, 'control_period': 0.1, 'integrator': integrator,
               'episode_time': 10.0, 'start_state': (2.0, 2.5, omega1, 0.0)}
    actions = np.zeros((6, 3, 1))
    compiled = run(3, actions, '1', monkeypatch, **options)
    with np.errstate(invalid='ignore', over='ignore'):  # numpy's columns say so; numba not
        plain = run(3, actions, '0', monkeypatch, **options)
    for a, b in zip(compiled, plain):
        np.testing.assert_array_equal(a, b)
    obs, gains, ends, measured = compiled
    assert ends[:, 0].any(), 'a row blew up and terminated'
    assert np.all(np.isfinite(obs)) and np.all(np.isfinite(gains))
    assert np.all(np.isfinite(measured))
    # A row that ends a step after a live one keeps its state and, under the same torque
    # (0), costs what that state cost at the step before.
    ended = ends.any(axis=1)
    checked = 0
    for t, i in zip(*np.nonzero(ends[1:, 0] & ~ended[:-1])):
        if t == 0 or not ended[t - 1, i]:  # step t was not a reset's
            np.testing.assert_array_equal(obs[t + 2, i], obs[t + 1, i])
            assert gains[t + 1, i] == gains[t, i] != 0.0
            checked += 1
    assert checked, 'a row ended after a live step'


@pytest.mark.parametrize('bad, message', [
    (np.full((3, 1), np.nan), 'finite numbers'),
    (np.full((3, 1), np.inf), 'finite numbers'),
    (np.zeros((3, 2)), r'shape \(3, 1\)'),
])
def test_a_bad_action_is_refused_and_changes_nothing(bad, message, monkeypatch):
    monkeypatch.setenv(ensemble_numba.SWITCH, '1')
    env = PendulumVectorEnv(num_envs=3, **SPREAD)
    env.reset(seed=1)
    env.step(np.full((3, 1), 0.5))
    measured, state = env.measured, env._y.copy()
    counters = (env._samples.copy(), env._actions.copy(), env._steps.copy())
    actions = np.full((3, 1), 0.5)
    if bad.shape == actions.shape:
        actions[1] = bad[1]
    else:
        actions = bad
    with pytest.raises(ValueError, match=message):
        env.step(actions)
    np.testing.assert_array_equal(env.measured, measured)
    np.testing.assert_array_equal(env._y, state)
    for before, after in zip(counters, (env._samples, env._actions, env._steps)):
        np.testing.assert_array_equal(before, after)


def test_the_numpy_path_stays_for_what_the_passes_do_not_compute(monkeypatch):
    monkeypatch.setenv(ensemble_numba.SWITCH, '1')
    for options in ({'reward_fn': lambda m, u, p: -np.abs(m[..., 0])},
                    {'measurement_noise': (0.0, 0.0, 0.01, 0.01)},
                    {'randomize': 'battery'}, {'score': True}):
        env = PendulumVectorEnv(num_envs=2, **options)
        assert not vector_numba.available(env.options) and env._passes is None
