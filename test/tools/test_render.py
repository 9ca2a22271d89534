"""dpend_ros.envs.render: the env's frames in a matplotlib window (human mode)."""

import dpend_ros.envs  # noqa: F401 (registers the ids)
import gymnasium
import matplotlib

matplotlib.use('Agg')  # no display here: the same calls, drawn off screen
import matplotlib.pyplot as plt  # noqa: E402,I100


def test_human_mode_draws_in_one_window_and_closes_it():
    before = set(plt.get_fignums())
    env = gymnasium.make('dpend_ros/Pendubot-v0', render_mode='human')
    env.reset(seed=0)
    for _ in range(3):
        env.step([6.0])
    assert len(set(plt.get_fignums()) - before) == 1, 'one window, drawn at each step'
    env.close()
    assert set(plt.get_fignums()) == before
