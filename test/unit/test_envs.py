"""dpend_ros.envs: the Gymnasium ids, the single env against the scalar core, the vector env."""

import dataclasses
import importlib.util
import math
import warnings

from dpend_ros.core import entries
from dpend_ros.core.benchmark import protocols, scores
from dpend_ros.core.control import swingup
from dpend_ros.core.model import ensemble_numba, physics
from dpend_ros.core.simulation import hardware
from needs import need
import numpy as np
import pytest

need(importlib.util.find_spec('gymnasium') is not None, 'gymnasium is not installed')
import dpend_ros.envs  # noqa: E402,I100 (after the check; registers the ids)
from dpend_ros.envs import rewards  # noqa: E402
from dpend_ros.envs.vector import PendulumVectorEnv  # noqa: E402
import gymnasium  # noqa: E402,I100
from gymnasium.utils.env_checker import check_env  # noqa: E402

IDS = tuple(dpend_ros.envs.IDS)
SPREAD = {'start_spread': (0.4, 0.4, 1.0, 1.0)}
HARDWARE = {'measurement_noise': (0.0, 0.01, 0.05, 0.05), 'measurement_delay': 0.004,
            'torque_response': 0.8, 'torque_noise': (0.1, 0.1),
            'perturbations': [(0.05, 0.02, 1.0, 1), (0.12, 0.03, -0.5, 0)]}
RANDOMIZED = {'randomize': 'battery'}
#: The robustness v2 battery's ranges, as dfki's leaderboard/*/robustness_v2/
#: benchmark_controller.py spans them with its linspaces: sigmas of the velocity and the
#: torque noise (rad/s, N m), the torque response's k, the delay (s).
BATTERY_RANGES = {'measurement_noise': (0.0, 0.5), 'u_noise': (0.0, 1.1),
                  'u_responsiveness': (0.1, 2.0), 'delay': (0.0, 0.04)}


def checked(env, render=False):
    """Return check_env's warnings; ``render`` checks human mode too (matplotlib)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter('always')
        check_env(env.unwrapped, skip_render_check=not render)
    return [str(w.message) for w in caught]


@pytest.mark.parametrize('env_id', IDS)
def test_check_env_passes_for_every_id(env_id):
    # Normalised actions: not one warning. Torques in N m (the default): only Gymnasium's
    # advice to normalise, which its own Pendulum-v1 gets too.
    # The render modes: test_render.py, where matplotlib (human mode's window) is.
    assert checked(gymnasium.make(env_id, normalize_actions=True)) == []
    messages = checked(gymnasium.make(env_id))
    assert len(messages) == 1 and 'recommend using a symmetric and normalized' in messages[0]


def test_the_ids_register_through_the_package_and_the_module_prefix():
    spec = gymnasium.spec('dpend_ros/Acrobot-v0')
    assert spec.kwargs == {'robot': 'acrobot'}
    env = gymnasium.make('dpend_ros:dpend_ros/DoublePendulum-v0')
    assert env.action_space.shape == (2,) and env.observation_space.shape == (6,)
    pendubot = gymnasium.make('dpend_ros/Pendubot-v0', max_effort=4.0)
    assert list(pendubot.action_space.high) == [4.0]


def test_a_trajectory_under_given_actions_is_the_scalar_cores():
    env = gymnasium.make('dpend_ros/DoublePendulum-v0', control_period=0.01,
                         reward='energy', **SPREAD)
    obs, _ = env.reset(seed=11)
    o = env.unwrapped.options
    rng = np.random.default_rng(2)
    # The start, as the env draws it from its seed.
    draws = np.random.default_rng(11)  # gymnasium's np_random(11) is default_rng's PCG64
    start = np.array(o.start_state) + draws.uniform(-np.array(o.start_spread),
                                                    np.array(o.start_spread))
    state = physics.state_from_omega(*start, o.params)
    # The RealAIGym protocol's RK4, the envs' default.
    assert o.integrator == 'rk4_joint'
    forced = physics.make_forced_step('rk4_joint', o.params, o.dt)
    for _ in range(200):
        action = rng.uniform(-8.0, 8.0, 2)
        obs, reward, terminated, truncated, info = env.step(action)
        tau = tuple(max(-6.0, min(6.0, a)) for a in action)
        assert info['tau'] == tau
        for _ in range(5):
            state, _work = forced(state, *tau)
        omega = physics.momentum_to_omega(state, o.params)
        measured = state[:2] + omega
        np.testing.assert_array_equal(obs, [math.cos(state[0]), math.sin(state[0]),
                                            math.cos(state[1]), math.sin(state[1]), *omega])
        assert reward == rewards.energy(measured, tau, o.params, o.reward_r, math)
        assert not terminated and not truncated


def run_single(env_id, seed, actions, **options):
    env = gymnasium.make(env_id, **options)
    obs, _ = env.reset(seed=seed)
    out, gains, ends = [obs], [], []
    autoreset = False
    for action in actions:
        if autoreset:
            obs, _ = env.reset()
            reward, terminated, truncated = 0.0, False, False
        else:
            obs, reward, terminated, truncated, _ = env.step(action)
        autoreset = terminated or truncated
        out.append(obs)
        gains.append(reward)
        ends.append(truncated)
    return np.array(out), np.array(gains), np.array(ends)


@pytest.mark.parametrize('integrator, backend', [('rk4', 'numba'), ('rk4', 'numpy'),
                                                 ('rk4_joint', 'numba'),
                                                 ('rk4_joint', 'numpy')])
@pytest.mark.parametrize('models', [{}, HARDWARE, RANDOMIZED],
                         ids=['ideal', 'noisy', 'randomized'])
def test_each_vector_env_is_the_single_env_with_its_seed(integrator, backend, models,
                                                         monkeypatch):
    if backend == 'numba':
        need(ensemble_numba.available(), 'numba is not installed')
    else:
        monkeypatch.setenv(ensemble_numba.SWITCH, '0')
    n, steps = 5, 160
    options = dict(SPREAD, episode_time=0.1, control_period=0.004, integrator=integrator,
                   **models)
    actions = np.random.default_rng(7).uniform(-7.0, 7.0, (steps, n, 1))
    venv = gymnasium.make_vec('dpend_ros/Pendubot-v0', num_envs=n,
                              vectorization_mode='vector_entry_point', **options)
    assert isinstance(venv, PendulumVectorEnv) and venv.backend == backend
    obs, _ = venv.reset(seed=20)
    vobs, vrew, vtrunc = [obs], [], []
    for action in actions:
        obs, reward, terminated, truncated, _ = venv.step(action)
        vobs.append(obs)
        vrew.append(reward)
        vtrunc.append(truncated)
        assert not terminated.any()
    vobs, vrew, vtrunc = np.array(vobs), np.array(vrew), np.array(vtrunc)
    assert vtrunc.sum() >= n * (steps // 26), 'episodes of 25 actions end and restart'
    for i in range(n):
        obs, gains, ends = run_single('dpend_ros/Pendubot-v0', 20 + i, actions[:, i],
                                      **options)
        np.testing.assert_array_equal(obs, vobs[:, i])
        np.testing.assert_array_equal(gains, vrew[:, i])
        np.testing.assert_array_equal(ends, vtrunc[:, i])


def test_the_vector_env_scores_its_episodes_as_the_single_env():
    options = {'episode_time': 0.2, 'score': True}
    venv = PendulumVectorEnv(num_envs=2, **options)
    venv.reset(seed=1)
    env = gymnasium.make('dpend_ros/Pendubot-v0', **options)
    env.reset(seed=1)
    for _ in range(100):
        _obs, _r, _te, truncated, info = venv.step(np.full((2, 1), 2.0))
        _obs, _r, _te, single_truncated, single_info = env.step([2.0])
    assert truncated.all() and single_truncated
    assert info['_realaigym_v2'].all()
    assert info['realaigym_v2'][0] == single_info['realaigym_v2']


@pytest.mark.full
def test_the_episode_score_is_the_benchmarks_for_the_shipped_controller():
    proto = protocols.protocol('v2', 'pendubot')
    controller = swingup.Controller(proto.params, 'pendubot', proto.dt, proto.limits,
                                    entries.SWINGUP_GAINS[('v2', 'pendubot')])
    env = gymnasium.make('dpend_ros/Pendubot-v0')  # the v2 protocol's plant and run
    _obs, info = env.reset(seed=0)
    truncated = False
    while not truncated:
        tau = controller.torques(*info['measured'])
        _obs, _reward, _terminated, truncated, info = env.step([tau[0]])
    traj = protocols.run_trial(
        swingup.Controller(proto.params, 'pendubot', proto.dt, proto.limits,
                           entries.SWINGUP_GAINS[('v2', 'pendubot')]), proto)
    values = scores.criteria(traj, proto.params, proto.t_final)
    expected = scores.score(values, scores.success(traj, values), 'v2')
    assert info['realaigym_v2']['success'] and expected > 0.2
    assert info['realaigym_v2']['score'] == expected


def test_rewards_are_zero_at_the_upright_and_a_reward_fn_is_used():
    up = (math.pi, math.pi, 0.0, 0.0)
    env = gymnasium.make('dpend_ros/Acrobot-v0')
    o = env.unwrapped.options
    assert rewards.quadratic(up, (0.0, 0.0), o.reward_q, o.reward_r, math) == 0.0
    energy_up = rewards.energy(up, (0.0, 0.0), o.params, 0.0, math)
    assert energy_up == pytest.approx(0.0, abs=1e-15)
    hanging = rewards.energy((0.0, 0.0, 0.0, 0.0), (0.0, 0.0), o.params, 0.0, math)
    assert hanging == pytest.approx(-1.0)
    seen = []

    def height(measured, tau, params):
        seen.append((np.shape(measured), np.shape(tau)))
        return -params.l1 * np.cos(measured[..., 0])
    custom = gymnasium.make('dpend_ros/Acrobot-v0', reward_fn=height)
    custom.reset(seed=0)
    _obs, reward, *_rest = custom.step([1.0])
    assert seen == [((4,), (2,))] and reward < 0.0
    venv = PendulumVectorEnv(num_envs=3, robot='acrobot', reward_fn=height)
    venv.reset(seed=0)
    _obs, vreward, *_rest = venv.step(np.ones((3, 1)))
    assert seen[-1] == ((3, 4), (3, 2)) and vreward[0] == reward


@pytest.mark.parametrize('options, message', [
    ({'robot': 'tricycle'}, 'robot must be one of'),
    ({'dt': -1.0}, 'dt must be'),
    ({'control_period': 0.0025}, 'whole number of steps'),
    ({'max_effort': -1.0}, 'max_effort'),
    ({'measurement_noise': (0.0, 0.1)}, 'measurement_noise must be four'),
    ({'torque_response': 3.0}, 'torque_response'),
    ({'perturbations': [(1.0, 0.0, 1.0, 0)]}, 'perturbation 0 width'),
    ({'reward': 'fun'}, 'reward must be one of'),
    ({'plant_params': {'mass': 1.0}}, 'plant_params has no parameter mass'),
    ({'design': 'design_Z'}, 'design_Z'),
    ({'start_state': (0.0, 1.0)}, 'start_state must be four'),
    ({'randomize': 'everything'}, "randomize has no criterion 'everything'"),
    ({'randomize': ['delay', 'delay']}, 'randomize names a criterion twice'),
    ({'randomize': 3}, "randomize must be 'battery' or a list"),
])
def test_bad_options_are_refused_by_name(options, message):
    with pytest.raises(ValueError, match=message):
        gymnasium.make('dpend_ros/Pendubot-v0', **options)


def test_a_bad_action_is_refused_by_name_and_changes_nothing():
    env = gymnasium.make('dpend_ros/DoublePendulum-v0').unwrapped
    obs, _ = env.reset(seed=0)
    for bad in ([1.0], [math.nan, 0.0], [1.0, 2.0, 3.0]):
        with pytest.raises(ValueError, match='the action must be 2 finite number'):
            env.step(bad)
    again, *_rest = env.step([0.0, 0.0])
    assert again.shape == (6,)
    venv = PendulumVectorEnv(num_envs=2)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match='shape'):
        venv.step(np.ones((3, 1)))


def test_a_frame_shows_the_pendulum_where_it_is():
    env = gymnasium.make('dpend_ros/Pendubot-v0', render_mode='rgb_array',
                         start_state=(math.pi / 2, math.pi / 2, 0.0, 0.0))
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (400, 400, 3) and frame.dtype == np.uint8
    red = np.argwhere((frame[..., 0] > 150) & (frame[..., 1] < 80))
    # Both rods horizontal to the right (phi = pi/2): the bobs on the centre row, right.
    assert np.all(np.abs(red[:, 0] - 200) < 15) and red[:, 1].min() > 200
    blind = gymnasium.make('dpend_ros/Pendubot-v0')
    blind.reset(seed=0)
    assert blind.render() is None


def test_sensor_and_actuator_options_are_the_cores_models():
    env = gymnasium.make('dpend_ros/Pendubot-v0', **HARDWARE)
    obs, _ = env.reset(seed=3)
    o = env.unwrapped.options
    assert o.torque_response == 0.8
    assert o.perturbations[0] == hardware.Pulse(0.05, 0.02, 1.0, 1)
    # The sensor's noise is on the elbow's relative angle and the rates: obs move with it.
    quiet = gymnasium.make('dpend_ros/Pendubot-v0')
    still, _ = quiet.reset(seed=3)
    assert not np.array_equal(obs, still) and obs[0] == still[0]


def test_a_step_past_the_end_costs_what_any_step_costs_and_warns_once():
    import time
    import warnings
    env = gymnasium.make('dpend_ros/Pendubot-v0', episode_time=1.0, score=True).unwrapped
    env.reset(seed=3)

    def timed(n):
        began = time.perf_counter()
        for _ in range(n):
            result = env.step([0.5])
        return (time.perf_counter() - began) / n, result
    within, _ = timed(499)
    *_, truncated, info = env.step([0.5])
    assert truncated and 'realaigym_v2' in info
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter('always')
        past, (*_, truncated, info) = timed(2000)
    assert truncated and 'realaigym_v2' not in info  # the score was given once, at the end
    assert len([w for w in caught if 'call reset()' in str(w.message)]) == 1
    # No growing cost (the score was once recomputed over the whole run at every step).
    assert past < 3.0 * within + 1e-4, (past, within)


@pytest.mark.full
def test_a_v3_episode_is_the_benchmarks_run_in_the_single_and_the_vector_env():
    # A RealAIGym v3 knock in a 3 s episode (the benchmark's run, shortened).
    proto = dataclasses.replace(protocols.protocol('v3', 'pendubot').shortened(3.0),
                                disturbances=protocols.Disturbances(count=1))
    options = {'episode_time': 3.0, 'knocks': 1, 'knock_seed': 4}
    env = gymnasium.make('dpend_ros/Pendubot-v0', **options)
    venv = PendulumVectorEnv(num_envs=1, score=True, **options)
    controllers = [entries.shipped_controller(proto) for _ in range(2)]
    _obs, info = env.reset(seed=0)
    venv.reset(seed=0)
    truncated = False
    while not truncated:
        tau = controllers[0].torques(*info['measured'])
        measured = venv._measured.copy()
        actions = [[c.torques(*m)[0]] for c, m in zip(controllers[1:], measured)]
        _obs, _r, _te, truncated, info = env.step([tau[0]])
        _obs, _r, _te, vtruncated, vinfo = venv.step(np.array(actions))
    traj = protocols.run_trial(entries.shipped_controller(proto), proto, seed=4)
    expected = scores.v3_result(traj, proto.params, proto.t_final)
    assert info['realaigym_v3'] == expected
    assert vtruncated.all() and vinfo['_realaigym_v3'].all()
    assert vinfo['realaigym_v3'][0] == expected
    assert len(traj.intervals) == 1 and np.any(traj.u[:, 1] != 0.0), 'the knock drove q2'


def test_check_env_passes_with_knocks():
    env = gymnasium.make('dpend_ros/Acrobot-v0', episode_time=2.0, knocks=2,
                         normalize_actions=True)
    assert checked(env) == []


@pytest.mark.parametrize('options, message', [
    ({'knocks': -1}, 'knocks must be a whole number'),
    ({'knocks': 2.5}, 'knocks must be a whole number'),
    ({'knock_seed': 'x'}, 'knock_seed must be a whole number'),
])
def test_bad_knock_options_are_refused_by_name(options, message):
    with pytest.raises(ValueError, match=message):
        gymnasium.make('dpend_ros/Pendubot-v0', **options)


def criterion_of(variation, nominal):
    """Return which part of ``nominal`` a variation changed: a criterion's name, or None."""
    changed = [f.name for f in dataclasses.fields(variation)
               if getattr(variation, f.name) != getattr(nominal, f.name)]
    assert len(changed) <= 1, changed
    return {None: None, 'params': 'model', 'measurement_noise': 'measurement_noise',
            'torque_noise': 'u_noise', 'torque_response': 'u_responsiveness',
            'measurement_delay': 'delay', 'perturbations': 'perturbation'}[
                changed[0] if changed else None]


def test_randomize_varies_one_criterion_an_episode_over_the_battery_ranges():
    env = gymnasium.make('dpend_ros/Acrobot-v0', control_period=0.01, randomize='battery')
    o = env.unwrapped.options
    nominal = o.nominal
    rng = np.random.default_rng(0)
    seen = {}
    for _ in range(1400):
        variation = o.draw_variation(rng, int(rng.integers(1 << 30)))
        seen.setdefault(criterion_of(variation, nominal), []).append(variation)
    # Each of the six criteria, and the nominal plant, one draw in seven.
    assert set(seen) == {None, 'model', 'measurement_noise', 'u_noise', 'u_responsiveness',
                         'delay', 'perturbation'}
    assert all(120 < len(draws) < 280 for draws in seen.values())
    sigmas = [v.measurement_noise for v in seen['measurement_noise']]
    assert all(s[:2] == (0.0, 0.0) and s[2] == s[3] for s in sigmas)
    for criterion, values in (('measurement_noise', [s[2] for s in sigmas]),
                              ('u_noise', [v.torque_noise[0] for v in seen['u_noise']]),
                              ('u_responsiveness',
                               [v.torque_response for v in seen['u_responsiveness']])):
        low, high = BATTERY_RANGES[criterion]
        assert low <= min(values) and max(values) <= high + 1e-12, criterion
        assert max(values) - min(values) > 0.8 * (high - low), f'{criterion} spans its range'
    # A delay is whole control periods, up to 4 of 10 ms (none is the nominal plant's).
    assert {round(v.measurement_delay / 0.01, 9) for v in seen['delay']} == {1, 2, 3, 4}
    # Pulses on the driven joint (the elbow) only, within the episode.
    pulses = [p for v in seen['perturbation'] for p in v.perturbations]
    assert pulses and all(p.joint == 1 and 0.0 < p.time < o.episode_time for p in pulses)
    # One model parameter at a time, within 0.75 to 1.25 of its value (the masses').
    masses = [v.params.m2 / o.params.m2 for v in seen['model'] if v.params.m2 != o.params.m2]
    assert masses and 0.75 <= min(masses) and max(masses) <= 1.25


def test_an_episode_of_a_drawn_variation_is_the_episode_of_its_options():
    """A randomized episode is the plain env's with the variation's values as options."""
    options = dict(SPREAD, control_period=0.01, episode_time=1.0, reward='energy')
    env = gymnasium.make('dpend_ros/Pendubot-v0', randomize=['model', 'perturbation'],
                         **options)
    nominal = env.unwrapped.options.nominal
    actions = np.random.default_rng(4).uniform(-6.0, 6.0, (100, 1))
    checked_criteria = set()
    for seed in range(40):
        env.reset(seed=seed)
        v = env.unwrapped.variation
        criterion = criterion_of(v, nominal)
        if criterion is None or criterion in checked_criteria:
            continue
        checked_criteria.add(criterion)
        plant = {name: getattr(v.params, name) for name in physics.PARAM_NAMES}
        plain = dict(options, design=None, plant_params=dict(
            plant, friction_shape=v.params.friction_shape),
            perturbations=[tuple(p) for p in v.perturbations])
        randomized, _g, _e = run_single('dpend_ros/Pendubot-v0', seed, actions,
                                        randomize=['model', 'perturbation'], **options)
        explicit, _g, _e = run_single('dpend_ros/Pendubot-v0', seed, actions, **plain)
        np.testing.assert_array_equal(randomized, explicit)
    assert checked_criteria == {'model', 'perturbation'}
