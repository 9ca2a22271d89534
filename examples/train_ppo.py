"""
Train a neural swing-up policy with PPO (skrl, on JAX) on the vector env; ship it as data.

The agent is skrl's PPO: a Gaussian policy and a value network, each two dense layers of
64 with ReLU, on the observation of PendulumVectorEnv (cos, sin of both angles and the
two velocities, scaled by OBS_SCALE). It acts every PERIOD s (the env's control period)
on the driven joint, an action in [-1, 1] of the torque limit. Near the top the upright
LQR takes over (dpend_ros.core.control.policy.Catch, designed for PERIOD; its cost-to-go
below ``--catch-cost``), in training as in the shipped controller: the network learns
the swing-up into the LQR's basin, as the field's SAC-with-LQR entries do.

The reward is the env's ``--reward`` (energy: the distance to the top's energy, which
pumping closes; quadratic: the distance to the upright), plus ``--bonus`` a period while
the LQR balances, less ``--smooth`` times the square of the action's change. Episodes
start anywhere (``--start-spread``: both angles uniform over the circle, the velocities
within 2 rad/s), which is what made PPO swing up at all here; the protocols' runs start
hanging. ``--randomize`` is domain randomisation, the env's ``randomize='battery'``: each
episode of each env on a variation of the robustness battery's ranges, and the battery's
sample of the tuning seed then counts in the choice of the best; its sensor and motor
models take the vector env's per-env loop, about ten times slower a step.

``--clone`` starts PPO from a network cloned from the shipped swing-up (its energy pump
without its command filter) by behaviour cloning with DAgger (:func:`teach`), as the
shipped acrobot policy is made; ``--init`` from a policy file, as the pendubot's
randomised stage is.

Every ``--eval-every`` updates the policy's mean action is scored by the RealAIGym
simulation v2 protocol (in process, numpy alone: dpend_ros.core.control.policy), and the
best is kept: written as JSON to ``--output`` (the file ``benchmark --controller policy``
and the ``policy`` node read), with its learning curve as ``--curve`` (a PNG).

Needs the RL extra (``pip install 'skrl[jax]'``, ``make train``); the shipped policies were
made by ``make train`` (its seeds and budget: docs/gym.md). Running a policy needs numpy
only.

    python examples/train_ppo.py --robot pendubot --minutes 20 --output v2_pendubot.json
"""

import argparse
import dataclasses
import math
import os
import sys
import time

from dpend_ros.core import entries
from dpend_ros.core.benchmark import battery, protocols, robustness
from dpend_ros.core.control import policy as pol, swingup
import dpend_ros.envs  # noqa: F401 (registers the ids)
from dpend_ros.envs.vector import PendulumVectorEnv
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
import numpy as np

#: The policy's control period (s): five steps of the protocols' 2 ms.
PERIOD = 0.01
#: The observation's scale: angles' cos and sin as they are, velocities / 10 rad/s.
OBS_SCALE = np.array([1.0, 1.0, 1.0, 1.0, 0.1, 0.1])
#: The catch LQR's torque weight, per (N m)^2.
LQR_R = 10.0
HIDDEN = (64, 64)


class CatchEnv(VectorEnv):
    """
    A PendulumVectorEnv whose rows near the top are balanced by the policy's LQR catch.

    The agent's action drives a row unless the catch (:class:`policy.Catch`, designed on
    the nominal plant as the shipped controller is) takes it, as
    :class:`policy.PolicyController` acts; a row the LQR balances earns ``bonus``. With
    ``randomize``, the env's own domain randomisation: each episode of each row on a
    variation of the robustness battery's ranges (the env option ``randomize``).
    """

    metadata = {'autoreset_mode': AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs, robot, catch_cost, reward, bonus, spread=(0.0, 0.0),
                 smooth=0.0, randomize=False, seed=0, shaping=0.0):
        self.env = PendulumVectorEnv(
            num_envs=num_envs, robot=robot, control_period=PERIOD, normalize_actions=True,
            reward=reward, reward_r=1e-3,
            start_spread=(spread[0], spread[0], spread[1], spread[1]),
            randomize='battery' if randomize else ())
        o = self.env.options
        self.rng = np.random.default_rng(seed + 7919)
        self.num_envs = num_envs
        self.single_action_space = self.env.single_action_space
        self.single_observation_space = self.env.single_observation_space
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.policy = blank_policy(robot, catch_cost)
        self.catch = pol.Catch(self.policy, o.params, o.limits)
        self.joint = o.actuated[0]
        self.limit = o.limits[self.joint]
        self.bonus = bonus
        self.smooth = smooth
        self.shaping = shaping
        self.balancing = np.zeros(num_envs, dtype=bool)
        self.last = np.zeros(num_envs)

    def reset(self, *, seed=None, options=None):
        seed = int(self.rng.integers(0, 2**31)) if seed is None else seed
        self.balancing[:] = False
        self.last[:] = 0.0
        return self.env.reset(seed=seed)[0], {}

    def step(self, actions):
        a = np.clip(np.asarray(actions, dtype=float).reshape(self.num_envs), -1.0, 1.0)
        tau = [np.zeros(self.num_envs), np.zeros(self.num_envs)]
        tau[self.joint] = a * self.limit
        measured = self.env.measured
        tau = self.catch.override(*measured.T, tau, self.balancing)
        self.balancing = tau[2]
        applied = tau[self.joint] / self.limit
        change = applied - self.last
        obs, reward, terminated, truncated, _info = self.env.step(applied[:, None])
        reward = reward + self.bonus * self.balancing - self.smooth * change * change
        if self.shaping:
            # The catch's own distance to its basin: the way in that energy does not show.
            cost = self.catch.cost_to_go(*self.env.measured.T)
            reward = reward - self.shaping * np.log1p(cost / self.policy.catch_cost)
        # The next step of an env that ended is its reset: its first action has no past.
        ended = terminated | truncated
        self.last = np.where(ended, 0.0, applied)
        self.balancing = self.balancing & ~ended
        return obs, reward, terminated, truncated, {}


def blank_policy(robot, catch_cost):
    """Return a policy with no layers yet: the catch and period that training uses."""
    return pol.Policy(robot, PERIOD, (), OBS_SCALE, 50.0, catch_cost, LQR_R, {})


def exported(params, robot, catch_cost, trained):
    """Return the :class:`policy.Policy` of the actor's flax parameters."""
    layers = params.get('params', params)
    names = sorted((k for k in layers if k.startswith('Dense_')),
                   key=lambda k: int(k.split('_')[1]))
    weights = tuple((np.asarray(layers[k]['kernel'], dtype=float),
                     np.asarray(layers[k]['bias'], dtype=float)) for k in names)
    return pol.Policy(robot, PERIOD, weights, OBS_SCALE, 50.0, catch_cost, LQR_R, trained)


def simulation_score(policy, version='v2'):
    """Return the RealAIGym simulation score of ``policy`` and whether it swung up."""
    proto = protocols.protocol(version, policy.robot)
    controller = pol.PolicyController(policy, proto.params, proto.dt, proto.limits)
    score, values, succeeded, _traj = protocols.run_scored(controller, proto)
    return score, succeeded, values['swingup_time']


#: The robustness battery's seed that selection sees: the tuning seed, disjoint from the
#: seed sets reported (bench/bench_leaderboard.py's REPORT_SEEDS).
TUNING_SEED = 0


def robust_fraction(policy, every=12):
    """
    Return the robustness v2 score of a sample of the battery of the tuning seed.

    Every ``every``-th case of the battery of :data:`TUNING_SEED`, batched, scored by the
    battery's rule (the mean over its criteria).
    """
    proto = protocols.protocol('v2', policy.robot)
    cases = robustness.robustness_cases(proto, seed=TUNING_SEED)[::every]
    controller = pol.PolicyController(policy, proto.params, proto.dt, proto.limits)
    return robustness.robustness_scores(battery.run_batch(controller, proto, cases))[1]


def choose_release(policy, release_costs):
    """
    Return ``policy`` with the release cost that scores best on the tuning seed.

    Once caught, the LQR holds the pendulum up to its release cost, so that noise on the
    measured state does not hand it back to the network at once. Each candidate is
    scored by its simulation v2 score plus the robustness v2 score of every third case
    of the battery of :data:`TUNING_SEED`; the first best is kept.
    """
    best = None
    for release in sorted(set(release_costs) | {policy.catch_cost}):
        if release < policy.catch_cost:
            continue
        candidate = dataclasses.replace(policy, release_cost=release)
        score, robust = simulation_score(candidate)[0], robust_fraction(candidate, every=3)
        print(f'release_cost {release:g}: simulation v2 {score:.3f}, battery sample '
              f'{robust:.3f}', flush=True)
        if best is None or score + robust > best[1]:
            best = (candidate, score + robust)
    return best[0]


def start_from(actor, policy):
    """Set the actor's layers to a policy file's (a warm start; the log std is kept)."""
    import jax.numpy as jnp
    params = actor.state_dict.params
    inner = dict(params['params'])
    names = sorted((k for k in inner if k.startswith('Dense_')),
                   key=lambda k: int(k.split('_')[1]))
    if len(names) != len(policy.layers) or any(
            inner[k]['kernel'].shape != w.shape for k, (w, _b) in zip(names, policy.layers)):
        sys.exit("train_ppo: --init: the policy's layers are not the actor's "
                 f'({[w.shape for w, _b in policy.layers]})')
    for k, (w, b) in zip(names, policy.layers):
        inner[k] = {'kernel': jnp.asarray(w, dtype=jnp.float32),
                    'bias': jnp.asarray(b, dtype=jnp.float32)}
    actor.state_dict = actor.state_dict.replace(params={**params, 'params': inner})


def expert(robot):
    """
    Return the shipped swing-up (``swingup`` on simulation v2) as the clone's teacher.

    Its gains on the v2 board, without its command filter (each label a function of the
    state alone), designed for the policy's period.
    """
    proto = protocols.protocol('v2', robot)
    gains = dataclasses.replace(entries.swingup_gains(proto), smoothing=1.0)
    return swingup.Controller(proto.params, robot, PERIOD, proto.limits, gains)


def teach(robot, layers, rounds, env, seed, epochs=30, learning_rate=1e-3):
    """
    Return ``layers`` fitted to the expert's actions by behaviour cloning with DAgger.

    Each round runs one episode of each env of ``env`` (a :class:`CatchEnv`): the first
    with the expert acting, the later ones with the network fitted so far, and labels
    every state that the catch does not hold with the expert's action there (a fraction
    of the limit). The network's mean is fitted to all the labels so far by Adam on the
    squared error. ``layers`` are ((weight, bias), ...) as numpy arrays.
    """
    import jax
    import jax.numpy as jnp
    import optax
    # Without its filter the teacher's batched law is a function of the state alone.
    teacher = expert(robot).batch(env.num_envs)
    scale = jnp.asarray(OBS_SCALE)

    def forward(params, x):
        x = x * scale
        for k, (w, b) in enumerate(params):
            x = x @ w + b
            if k < len(params) - 1:
                x = jax.nn.relu(x)
        return x[:, 0]

    def loss(params, x, y):
        return jnp.mean((forward(params, x) - y) ** 2)
    optimizer = optax.adam(learning_rate)
    params = [(jnp.asarray(w, dtype=jnp.float32), jnp.asarray(b, dtype=jnp.float32))
              for w, b in layers]
    state = optimizer.init(params)

    @jax.jit
    def update(params, state, x, y):
        value, grads = jax.value_and_grad(loss)(params, x, y)
        updates, state = optimizer.update(grads, state, params)
        return optax.apply_updates(params, updates), state, value
    rng = np.random.default_rng(seed)
    observations, labels = [], []
    for round_ in range(rounds):
        student = dataclasses.replace(env.policy, layers=_numpy_layers(params))
        obs, _ = env.reset(seed=int(rng.integers(0, 2**31)))
        for _ in range(env.env.options.max_steps):
            measured = env.env.measured
            taught = np.clip(teacher.torques(*measured.T)[env.joint] / env.limit, -1.0, 1.0)
            free = env.catch.cost_to_go(*measured.T) >= env.policy.catch_cost
            observations.append(obs[free])
            labels.append(taught[free])
            acting = taught if round_ == 0 else student.actions(obs)[:, 0]
            obs, *_ = env.step(acting[:, None])
        x = jnp.asarray(np.concatenate(observations), dtype=jnp.float32)
        y = jnp.asarray(np.concatenate(labels), dtype=jnp.float32)
        for _epoch in range(epochs):
            order = rng.permutation(len(x))
            for start in range(0, len(x), 1024):
                rows = order[start:start + 1024]
                params, state, value = update(params, state, x[rows], y[rows])
        print(f'clone round {round_ + 1}: {len(x):,} labels, squared error {float(value):.4f}',
              flush=True)
    return _numpy_layers(params)


def _numpy_layers(params):
    """Return ((weight, bias), ...) of jax arrays as float64 numpy arrays."""
    return tuple((np.asarray(w, dtype=float), np.asarray(b, dtype=float)) for w, b in params)


def build_agent(env, seed, num_envs, rollouts, learning_rate=3e-4, discount=0.99):
    import flax.linen as nn
    import jax.numpy as jnp
    from skrl import config
    from skrl.agents.jax.ppo import PPO, PPO_CFG
    from skrl.memories.jax import RandomMemory
    from skrl.models.jax import DeterministicMixin, GaussianMixin, Model
    from skrl.resources.preprocessors.jax import RunningStandardScaler
    from skrl.utils import set_seed
    set_seed(seed)
    config.jax.backend = 'jax'
    scale = jnp.asarray(OBS_SCALE)

    class Actor(GaussianMixin, Model):
        def __init__(self, observation_space, action_space, **kwargs):
            Model.__init__(self, observation_space=observation_space,
                           action_space=action_space, **kwargs)
            GaussianMixin.__init__(self, clip_actions=True, clip_log_std=True,
                                   min_log_std=-5.0, max_log_std=1.0)

        @nn.compact
        def __call__(self, inputs, role):
            x = inputs['observations'] * scale
            for width in HIDDEN:
                x = nn.relu(nn.Dense(width)(x))
            log_std = self.param('log_std', lambda _: -0.5 * jnp.ones(self.num_actions))
            return nn.Dense(self.num_actions)(x), {'log_std': log_std}

    class Critic(DeterministicMixin, Model):
        def __init__(self, observation_space, action_space, **kwargs):
            Model.__init__(self, observation_space=observation_space,
                           action_space=action_space, **kwargs)
            DeterministicMixin.__init__(self)

        @nn.compact
        def __call__(self, inputs, role):
            x = inputs['observations'] * scale
            for width in HIDDEN:
                x = nn.relu(nn.Dense(width)(x))
            return nn.Dense(1)(x), {}

    models = {'policy': Actor(env.observation_space, env.action_space),
              'value': Critic(env.observation_space, env.action_space)}
    for role, model in models.items():
        model.init_state_dict(role=role)
    cfg = PPO_CFG(rollouts=rollouts, learning_epochs=5, mini_batches=4,
                  discount_factor=discount, gae_lambda=0.95, learning_rate=learning_rate,
                  entropy_loss_scale=0.0, value_loss_scale=1.0,
                  value_preprocessor=RunningStandardScaler,
                  value_preprocessor_kwargs={'size': 1})
    cfg.experiment.write_interval = 0
    cfg.experiment.checkpoint_interval = 0
    memory = RandomMemory(memory_size=rollouts, num_envs=num_envs)
    agent = PPO(models=models, memory=memory, observation_space=env.observation_space,
                action_space=env.action_space, cfg=cfg)
    return agent, models['policy']


def train(options):
    """
    Train; return the best policy, its merit and the curve.

    The curve's rows: wall s, env-steps, simulation v2 score, the battery sample's score
    (with ``--randomize``, else 0) and :func:`mean_return`, at each evaluation.
    """
    import jax
    from skrl.envs.wrappers.jax import wrap_env
    from skrl.trainers.jax import SequentialTrainer
    raw = CatchEnv(options.envs, options.robot, options.catch_cost, options.reward,
                   options.bonus, options.start_spread, options.smooth, options.randomize,
                   options.seed, options.shaping)
    env = wrap_env(raw, wrapper='gymnasium', verbose=False)
    rollouts = options.rollouts
    agent, actor = build_agent(env, options.seed, options.envs, rollouts,
                               options.learning_rate, options.discount)
    warm = pol.load(options.init) if options.init else None
    if options.clone:
        # Behaviour cloning of the shipped swing-up before PPO: a warm start of its own.
        initial = exported(jax.device_get(actor.state_dict.params), options.robot,
                           options.catch_cost, {})
        layers = teach(options.robot, initial.layers, options.clone_rounds,
                       CatchEnv(options.envs, options.robot, options.catch_cost,
                                options.reward, options.bonus, options.start_spread,
                                options.smooth), options.seed)
        warm = dataclasses.replace(initial, layers=layers, trained={
            'clone': f'the shipped swing-up, {options.clone_rounds} DAgger rounds'})
    if warm is not None:
        start_from(actor, warm)
    chunk = rollouts * options.eval_every
    trainer = SequentialTrainer(env=env, agents=agent, cfg={
        'timesteps': chunk, 'disable_progressbar': True, 'headless': True,
        'close_environment_at_exit': False})
    began = time.monotonic()
    best, curve, steps = None, [], 0
    trained = {'command': 'python examples/train_ppo.py ' + ' '.join(sys.argv[1:]),
               'seed': options.seed, 'library': 'skrl PPO (JAX)'}
    if warm is not None:
        trained['init'] = warm.trained  # the warm start's own training: the lineage
    evaluation = CatchEnv(RETURN_ENVS, options.robot, options.catch_cost, options.reward,
                          options.bonus, options.start_spread, options.smooth,
                          shaping=options.shaping)
    while True:
        # The policy as it is (at 0 env-steps the initial or warm-start one), then trained.
        wall = time.monotonic() - began
        candidate = exported(jax.device_get(actor.state_dict.params), options.robot,
                             options.catch_cost, dict(trained, env_steps=steps,
                                                      wall_s=round(wall, 1)))
        score, up, swingup_time = simulation_score(candidate)
        robust = robust_fraction(candidate) if options.randomize else 0.0
        gain = mean_return(candidate, evaluation)
        # With randomisation, the battery sample's successes count as much as the score.
        merit = score + robust
        curve.append((wall, steps, score, robust, gain))
        if best is None or merit >= best[1]:  # on a tie, the more trained one
            best = (candidate, merit)
            pol.save(candidate, options.output)  # the best so far, should training stop
        print(f'{wall:7.1f} s, {steps:>10,} env-steps: simulation v2 score {score:.3f}'
              f"{f' (up at {swingup_time:.2f} s)' if up else ''}"
              f"{f', battery sample {robust:.3f}' if options.randomize else ''}, "
              f'return {gain:.3f} a period; best {best[1]:.3f}', flush=True)
        if wall >= options.minutes * 60.0 or steps >= options.steps:
            return best[0], best[1], np.array(curve)
        trainer.train()
        steps += chunk * options.envs


#: The training reward's evaluation: this many episodes, from this seed's starts.
RETURN_ENVS = 16
RETURN_SEED = 12345


def mean_return(policy, env):
    """
    Return the policy's training reward a period, its mean over one episode of each env.

    The network's mean action (:meth:`policy.Policy.actions`) in ``env``, a
    :class:`CatchEnv` of the training's reward, from the starts of :data:`RETURN_SEED`:
    the quantity PPO raises, measured the same way at every evaluation.
    """
    obs, _ = env.reset(seed=RETURN_SEED)
    total = np.zeros(env.num_envs)
    steps = env.env.options.max_steps
    for _ in range(steps):
        obs, reward, _terminated, _truncated, _ = env.step(policy.actions(obs))
        total += reward
    return float(np.mean(total) / steps)


def draw(curve, path, robot):
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6, 3.4), dpi=110)
    ax.plot(curve[:, 1] / 1e6, curve[:, 2], marker='.', label='simulation v2')
    if np.any(curve[:, 3]):
        ax.plot(curve[:, 1] / 1e6, curve[:, 3], marker='.', color='tab:green',
                label='battery sample (tuning seed)')
        ax.legend(loc='lower left', fontsize='small')
    ax.set_xlabel('env-steps (millions)')
    ax.set_ylabel('RealAIGym score')
    gain = ax.twinx()
    gain.plot(curve[:, 1] / 1e6, curve[:, 4], color='tab:orange', lw=1.0,
              label='training reward a period')
    # A network that spins the pendulum earns far below -1 (energy above the top's):
    # the axis shows the range that tells swinging from balancing.
    gain.set_ylim(-1.05, 1.05)
    gain.set_ylabel('training reward a period\n(below -1: spinning)', color='tab:orange')
    ax.set_title(f'PPO (skrl, JAX) on PendulumVectorEnv: {robot}')
    top = ax.secondary_xaxis('top', functions=(
        lambda m: np.interp(m, curve[:, 1] / 1e6, curve[:, 0] / 60.0),
        lambda w: np.interp(w, curve[:, 0] / 60.0, curve[:, 1] / 1e6)))
    top.set_xlabel('wall time on this machine (min)')
    fig.tight_layout()
    fig.savefig(path)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--robot', choices=('pendubot', 'acrobot'), default='pendubot')
    parser.add_argument('--minutes', type=float, default=20.0, help='wall-time budget')
    parser.add_argument('--steps', type=float, default=math.inf, help='env-step budget')
    parser.add_argument('--envs', type=int, default=64, help='envs of the vector env')
    parser.add_argument('--rollouts', type=int, default=64, help='steps an update')
    parser.add_argument('--eval-every', type=int, default=20, help='updates a score')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--reward', choices=('energy', 'quadratic'), default='energy')
    parser.add_argument('--bonus', type=float, default=1.0,
                        help='reward a period while the LQR balances')
    parser.add_argument('--smooth', type=float, default=0.1,
                        help='reward -SMOOTH (a change of the action, in limits)^2 a period')
    parser.add_argument('--catch-cost', type=float, default=1e3)
    parser.add_argument('--shaping', type=float, default=0.0,
                        help="reward -SHAPING log(1 + the catch LQR's cost-to-go / "
                        "the catch cost) a period: a pull toward the LQR's basin")
    parser.add_argument('--randomize', action='store_true',
                        help='domain randomisation: each episode on a variation drawn '
                        "from the robustness battery's ranges (the env's randomize)")
    parser.add_argument('--start-spread', type=float, nargs=2, default=(3.1416, 2.0),
                        metavar=('RAD', 'RAD_S'),
                        help='half-widths of the uniform start around hanging at rest: '
                        'both angles, both velocities (0 0: from hanging only)')
    parser.add_argument('--release-costs', type=float, nargs='+', default=(1e3, 3e3, 1e4, 3e4),
                        help="the LQR's release costs tried on the tuning seed, the best kept")
    parser.add_argument('--learning-rate', type=float, default=3e-4)
    parser.add_argument('--discount', type=float, default=0.99,
                        help="PPO's discount a period (0.99: a horizon of about 1 s)")
    parser.add_argument('--clone', action='store_true',
                        help='start from a network cloned from the shipped swing-up '
                        '(behaviour cloning with DAgger), then PPO')
    parser.add_argument('--clone-rounds', type=int, default=4, help="DAgger's rounds")
    parser.add_argument('--init', default=None,
                        help="a policy file to start from (the actor's layers; a warm start)")
    parser.add_argument('--output', default='policy.json')
    parser.add_argument('--curve', default=None, help='the learning curve (PNG)')
    options = parser.parse_args()
    try:
        import skrl  # noqa: F401
    except ImportError:
        sys.exit('train_ppo: needs the RL extra: pip install "skrl[jax]" (or make train)')
    policy, _merit, curve = train(options)
    policy = choose_release(policy, options.release_costs)
    # Its learning curve travels with it: (wall s, env-steps, simulation v2 score, the
    # battery sample's score, the training reward a period) at each evaluation.
    policy = dataclasses.replace(policy, trained=dict(
        policy.trained, curve=[[round(float(v), 4) for v in row] for row in curve]))
    pol.save(policy, options.output)
    score = simulation_score(policy)[0]
    print(f'wrote {options.output}: simulation v2 score {score:.3f} after '
          f"{policy.trained['env_steps']:,} env-steps in {policy.trained['wall_s']} s")
    if options.curve:
        draw(curve, options.curve, options.robot)
        print(f'wrote {os.path.abspath(options.curve)}')


if __name__ == '__main__':
    main()
