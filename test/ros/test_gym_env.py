"""dpend_ros.ros.harness.gym_env: the Gymnasium env over ROS, against the env in process."""

import subprocess
import sys

import gymnasium
import numpy as np
import pytest
from sim_helpers import sim_args

import dpend_ros.envs  # noqa: F401,I100 (registers the ids)

#: Everything the env models, so that every part must match: noise, delay, a slow and
#: noisy motor, pulses, and starts spread around hanging.
OPTIONS = {'start_spread': (0.3, 0.3, 0.5, 0.5), 'episode_time': 0.3,
           'measurement_noise': (0.0, 0.01, 0.05, 0.05), 'measurement_delay': 0.004,
           'torque_response': 0.8, 'torque_noise': (0.1, 0.0),
           'perturbations': [(0.1, 0.02, 1.0, 1)]}


@pytest.fixture
def busy():
    """Two CPU-bound processes beside the test, as the issue asks; always stopped."""
    burners = [subprocess.Popen([sys.executable, '-c', 'while True: pass'])
               for _ in range(2)]
    yield burners
    for burner in burners:
        burner.kill()
        burner.wait()


def run(env, actions, seed):
    obs, _ = env.reset(seed=seed)
    seen, gains = [obs], []
    for action in actions:
        obs, reward, terminated, truncated, _info = env.step(action)
        seen.append(obs)
        gains.append(reward)
        if terminated or truncated:
            obs, _ = env.reset()
            seen.append(obs)
    return np.array(seen), np.array(gains)


def over_ros_and_in_process(options, play):
    """Return what ``play(env)`` gives for the pendubot env over ROS, then in process."""
    env = gymnasium.make('dpend_ros/Pendubot-v0', backend='ros', **options)
    try:
        over_ros = play(env)
    finally:
        env.close()
    return over_ros, play(gymnasium.make('dpend_ros/Pendubot-v0', **options))


def test_the_ros_env_is_the_env_in_process_bit_for_bit(busy):
    actions = np.random.default_rng(1).uniform(-6.0, 6.0, (400, 1))
    env = gymnasium.make('dpend_ros/Pendubot-v0', backend='ros', **OPTIONS)
    try:
        assert env.action_space == gymnasium.make('dpend_ros/Pendubot-v0').action_space
        over_ros = run(env, actions, 3)
    finally:
        env.close()
    in_process = run(gymnasium.make('dpend_ros/Pendubot-v0', **OPTIONS), actions, 3)
    assert len(over_ros[0]) == 400 + 1 + 400 // 150, 'two resets on the way'
    np.testing.assert_array_equal(over_ros[0], in_process[0])
    np.testing.assert_array_equal(over_ros[1], in_process[1])


def test_the_ros_env_drives_a_running_sim_and_leaves_it_running(launch, namespace):
    # A sim as a user starts it, in real time and not in lockstep: the env sets it up.
    sim = launch('sim', *sim_args(namespace, publish_clock='false'))
    actions = np.random.default_rng(2).uniform(-6.0, 6.0, (120, 2))
    env = gymnasium.make('dpend_ros/DoublePendulum-v0', backend='ros', node='dpend_sim',
                         namespace=namespace, **OPTIONS)
    try:
        over_ros = run(env, actions, 8)
    finally:
        env.close()
    in_process = run(gymnasium.make('dpend_ros/DoublePendulum-v0', **OPTIONS), actions, 8)
    np.testing.assert_array_equal(over_ros[0], in_process[0])
    np.testing.assert_array_equal(over_ros[1], in_process[1])
    assert sim.popen.poll() is None, 'the env does not stop a sim it did not start'


def test_a_bad_option_is_refused_before_anything_starts(namespace):
    with pytest.raises(ValueError, match='torque_response'):
        gymnasium.make('dpend_ros/Pendubot-v0', backend='ros', namespace=namespace,
                       torque_response=0.0)
    with pytest.raises(ValueError, match='backend must be one of process, ros'):
        gymnasium.make('dpend_ros/Pendubot-v0', backend='gazebo')


def test_v3_episodes_over_ros_are_the_env_in_process_bit_for_bit():
    # Knocked episodes (RealAIGym v3's rules, 3 knocks in 3 s), two of them, each with
    # the knocks of its own seed: the same observations and the same v3 result.
    options = {'episode_time': 3.0, 'knocks': 3, 'torque_noise': [0.0, 0.0]}
    actions = np.random.default_rng(2).uniform(-3.0, 3.0, (1500, 1))

    def episodes(env):
        results = []
        obs, _ = env.reset(seed=5)
        seen = [obs]
        for action in actions:
            obs, _reward, terminated, truncated, info = env.step(action)
            seen.append(obs)
            if terminated or truncated:
                results.append(info['realaigym_v3'])
                obs, _ = env.reset()
                seen.append(obs)
        return np.array(seen), results
    over_ros, in_process = over_ros_and_in_process(options, episodes)
    np.testing.assert_array_equal(over_ros[0], in_process[0])
    assert len(over_ros[1]) == 1 and over_ros[1] == in_process[1]


def test_randomized_episodes_over_ros_are_the_env_in_process_bit_for_bit():
    # Domain randomisation over the battery's ranges: each reset sets the episode's
    # plant and hardware on the sim with its start, negative losses included.
    options = {'episode_time': 0.1, 'control_period': 0.01, 'randomize': 'battery',
               'start_spread': (0.3, 0.3, 0.5, 0.5)}
    actions = np.random.default_rng(6).uniform(-6.0, 6.0, (300, 1))

    def episodes(env):
        obs, _ = env.reset(seed=9)
        seen, variations = [obs], [env.unwrapped.variation]
        for action in actions:
            obs, _reward, terminated, truncated, _info = env.step(action)
            seen.append(obs)
            if terminated or truncated:
                obs, _ = env.reset()
                seen.append(obs)
                variations.append(env.unwrapped.variation)
        return np.array(seen), variations
    over_ros, in_process = over_ros_and_in_process(options, episodes)
    np.testing.assert_array_equal(over_ros[0], in_process[0])
    nominal = gymnasium.make('dpend_ros/Pendubot-v0', **options).unwrapped.options.nominal
    assert over_ros[1] == in_process[1] and len(over_ros[1]) == 31
    parts = ('params', 'measurement_delay', 'perturbations')
    varied = {name for v in over_ros[1] for name in parts
              if getattr(v, name) != getattr(nominal, name)}
    assert varied == {'params', 'measurement_delay', 'perturbations'}, 'a plant, a delay, pulses'
