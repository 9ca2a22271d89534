"""dpend_ros.envs.render: the env's frames in a matplotlib window (human mode)."""

import warnings

import dpend_ros.envs  # registers the ids
import gymnasium
from gymnasium.utils.env_checker import check_env
import matplotlib
import pytest

matplotlib.use('Agg')  # no display here: the same calls, drawn off screen
import matplotlib.pyplot as plt  # noqa: E402,I100


@pytest.mark.parametrize('env_id', tuple(dpend_ros.envs.IDS))
def test_check_env_passes_with_both_render_modes(env_id):
    env = gymnasium.make(env_id, normalize_actions=True, render_mode='rgb_array')
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter('always')
        check_env(env.unwrapped, skip_render_check=False)
    assert [str(w.message) for w in caught] == []


def test_human_mode_draws_in_one_window_and_closes_it():
    before = set(plt.get_fignums())
    env = gymnasium.make('dpend_ros/Pendubot-v0', render_mode='human')
    env.reset(seed=0)
    for _ in range(3):
        env.step([6.0])
    assert len(set(plt.get_fignums()) - before) == 1, 'one window, drawn at each step'
    env.close()
    assert set(plt.get_fignums()) == before
