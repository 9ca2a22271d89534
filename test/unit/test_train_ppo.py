"""examples/train_ppo.py's env, variants and export: the parts that need no RL library."""

import importlib.util
import os

from dpend_ros.core.benchmark import protocols
from dpend_ros.core.control import policy as pol
from dpend_ros.envs.options import BATTERY
import numpy as np
import pytest

EXAMPLE = os.path.join(os.path.dirname(__file__), '..', '..', 'examples', 'train_ppo.py')


@pytest.fixture(scope='module')
def train():
    spec = importlib.util.spec_from_file_location('train_ppo', EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def flax_params(policy):
    """Return ``policy``'s layers as flax's Dense parameters (kernel (in, out), bias)."""
    return {'params': {f'Dense_{k}': {'kernel': w.astype(np.float32), 'bias': b}
                       for k, (w, b) in enumerate(policy.layers)},
            'log_std': np.zeros(1)}


def test_training_acts_as_the_shipped_controller_does(train):
    """The env's torques are PolicyController's: the network's, the catch near the top."""
    env = train.CatchEnv(8, 'pendubot', 1e3, 'energy', 1.0, (3.1416, 2.0))
    obs, _ = env.reset(seed=3)
    rng = np.random.default_rng(0)
    layers = tuple((rng.normal(0, 0.3, (a, b)), rng.normal(0, 0.1, b))
                   for a, b in ((6, 16), (16, 1)))
    learned = pol.Policy('pendubot', train.PERIOD, layers, train.OBS_SCALE, 50.0, 1e3,
                         train.LQR_R, {})
    proto = protocols.protocol('v2', 'pendubot')
    controller = pol.PolicyController(learned, proto.params, train.PERIOD, proto.limits)
    caught_once = False
    for _ in range(300):
        _tau1, _tau2, caught = controller.decide(*env.env.measured.T)
        obs, reward, _te, _tr, _info = env.step(learned.actions(obs))
        assert np.array_equal(env.balancing, caught)
        assert np.all(np.isfinite(reward))
        caught_once |= caught.any()
    assert caught_once, 'some random start came near enough to the top'


def test_randomised_training_runs_each_episode_on_a_variation_of_the_battery(train):
    env = train.CatchEnv(16, 'pendubot', 1e3, 'energy', 1.0, randomize=True)
    assert env.env.options.randomize == BATTERY
    env.reset(seed=0)
    steps = env.env.options.max_steps
    first = env.env.measured
    for _ in range(steps + 1):
        obs, reward, terminated, truncated, _ = env.step(np.zeros((16, 1)))
    assert obs.shape == (16, 6) and not truncated.any()
    assert np.array_equal(reward, np.zeros(16)), 'the autoreset step earns nothing'
    assert not np.array_equal(env.env.measured, first)


def test_the_shaping_pulls_toward_the_catch(train):
    """--shaping: the reward falls with the catch LQR's cost-to-go, as log(1 + J / J_c)."""
    plain = train.CatchEnv(4, 'acrobot', 1e3, 'energy', 1.0)
    shaped = train.CatchEnv(4, 'acrobot', 1e3, 'energy', 1.0, shaping=0.5)
    for env in (plain, shaped):
        env.reset(seed=1)
    action = np.full((4, 1), 0.3)
    _o, r_plain, *_ = plain.step(action)
    _o, r_shaped, *_ = shaped.step(action)
    cost = shaped.catch.cost_to_go(*shaped.env.measured.T)
    np.testing.assert_allclose(r_plain - r_shaped, 0.5 * np.log1p(cost / 1e3), rtol=1e-12)
    assert np.all(cost > 0.0)


def test_the_actor_is_exported_as_the_policy_it_is(train, tmp_path):
    rng = np.random.default_rng(2)
    layers = tuple((rng.normal(0, 0.3, (a, b)), rng.normal(0, 0.1, b))
                   for a, b in ((6, 64), (64, 64), (64, 1)))
    made = pol.Policy('acrobot', train.PERIOD, layers, train.OBS_SCALE, 50.0, 1e3,
                      train.LQR_R, {})
    exported = train.exported(flax_params(made), 'acrobot', 1e3, {'seed': 0})
    for (w, b), (w2, b2) in zip(made.layers, exported.layers):
        assert np.array_equal(w.astype(np.float32).astype(float), w2)
        assert np.array_equal(b, b2)
    pol.save(exported, tmp_path / 'p.json')
    assert pol.load(tmp_path / 'p.json').to_dict() == exported.to_dict()
