"""
The options of the Gymnasium environments, validated whole, and what they derive.

:func:`make_options` takes the keyword arguments of ``gymnasium.make`` and returns an
:class:`EnvOptions`, or raises ValueError naming the option that is wrong. The checks are
the core's (:mod:`dpend_ros.core.validate`, :mod:`dpend_ros.core.simulation.hardware`), so an env
refuses what dpend_sim refuses, with the same words.

Units: s, rad, rad/s, N m; the reward weights per rad^2, (rad/s)^2 and (N m)^2.
"""

from dataclasses import dataclass, replace
import math

from dpend_ros.core.benchmark import protocols, robustness
from dpend_ros.core.benchmark.protocols import Protocol
from dpend_ros.core.benchmark.scores import episode_result, swingups, uptime
from dpend_ros.core.model import physics, plant
from dpend_ros.core.simulation import hardware
from dpend_ros.core.simulation.commands import clamp
from dpend_ros.core.validate import (
    check_choice, check_finite, check_integer_within, check_measurement_delay,
    check_nonnegative_list, check_positive, check_publish_rate, check_seed, check_sim_dt,
    check_within, MAX_SEED)
import numpy as np

#: The robots: which joints a policy drives (0 the shoulder, 1 the elbow).
ROBOTS = {'pendubot': (0,), 'acrobot': (1,), 'double': (0, 1)}
#: The default plant: RealAIGym's simulation v2 (design C.1 model 1.0 less Ir, b and cf).
DEFAULT_DESIGN = 'design_C.1/model_1.0'
DEFAULT_PLANT = dict(Protocol(DEFAULT_DESIGN, 'pendubot', 'v2').overrides)
#: The default integrator: the protocol's own RK4 on the joint state, as its episodes
#: are scored by its rules.
DEFAULT_INTEGRATOR = protocols.INTEGRATOR
#: The built-in rewards (dpend_ros.envs.rewards).
REWARDS = ('quadratic', 'energy')
#: The observed angular velocities are clipped to this (rad/s), so that the Box is finite.
DEFAULT_MAX_VELOCITY = 50.0
#: A whole number of steps per control period, to this relative tolerance.
_WHOLE = 1e-9
#: ``randomize='battery'``: every criterion of the robustness v2 battery.
BATTERY = robustness.ROBUSTNESS
#: Draws of a model variation before a plant that is a body is given up on.
_DRAWS = 100


@dataclass(frozen=True)
class EnvOptions:
    """
    A validated set of options.

    :param robot: a key of :data:`ROBOTS`
    :param params: the plant, :class:`dpend_ros.core.model.physics.Params`
    :param dt: the integration step (s)
    :param control_period: the time between two actions (s), a whole number of steps
    :param integrator: a name of :data:`dpend_ros.core.model.physics.INTEGRATORS`
    :param limits: torque limits (tau1_max, tau2_max), N m, 0 on a passive joint
    :param measurement_noise: sigmas on (q1, q2, dq1, dq2), rad and rad/s
    :param measurement_delay: s, whole control periods
    :param torque_response: the actuator's k in (0, 2]
    :param torque_noise: sigmas on (tau1, tau2), N m
    :param perturbations: :class:`dpend_ros.core.simulation.hardware.Pulse`, times from each reset
    :param episode_time: the time limit (s): an episode is truncated after it
    :param start_state: (phi1, phi2, omega1, omega2) at a reset, rad and rad/s
    :param start_spread: half-widths of the uniform spread around start_state
    :param reward: a name of :data:`REWARDS`
    :param reward_q: weights on the error to the upright (q1 - pi, q2, dq1, dq2)
    :param reward_r: weight on the squared torques
    :param reward_fn: a user's reward, or None
    :param max_velocity: observed velocities are clipped to +- this (rad/s)
    :param normalize_actions: actions in [-1, 1], scaled to the limits
    :param score: put the RealAIGym v2 criteria and score in the episode's last info
    :param knocks: knocks in each episode, RealAIGym v3's, spread over episode_time
    :param knock_seed: the knocks' seed, or None for one drawn at each reset
    :param randomize: robustness criteria an episode's variation is drawn from, () for none
    """

    robot: str
    params: physics.Params
    dt: float
    control_period: float
    integrator: str
    limits: tuple
    measurement_noise: tuple
    measurement_delay: float
    torque_response: float
    torque_noise: tuple
    perturbations: tuple
    episode_time: float
    start_state: tuple
    start_spread: tuple
    reward: str
    reward_q: tuple
    reward_r: float
    reward_fn: object
    max_velocity: float
    normalize_actions: bool
    score: bool
    knocks: int = 0
    knock_seed: int = None
    randomize: tuple = ()

    @property
    def actuated(self):
        """Return the indices of the driven joints."""
        return ROBOTS[self.robot]

    @property
    def publish_rate(self):
        """Return the samples per simulated second (Hz): one per control period."""
        return 1.0 / self.control_period

    @property
    def max_steps(self):
        """Return the actions in an episode before it is truncated."""
        return max(1, round(self.episode_time / self.control_period))

    @property
    def ideal_hardware(self):
        """Return True with neither sensor nor actuator model."""
        return (not any(self.measurement_noise) and self.measurement_delay == 0.0
                and self.torque_response == 1.0 and not any(self.torque_noise)
                and not self.perturbations and not self.knocks and not self.randomize)

    @property
    def nominal(self):
        """Return the plant and hardware the options set (a robustness.Variation)."""
        return robustness.Variation(self.params, self.measurement_noise,
                                    self.measurement_delay, self.torque_response,
                                    self.torque_noise, self.perturbations)

    def draw_variation(self, rng, noise_seed):
        """
        Return an episode's plant and hardware (a robustness.Variation), drawn from ``rng``.

        The nominal ones without ``randomize``, and no draw. With it, one of its criteria
        (or none: the nominal, as likely as each) varied from the options' values over
        the robustness battery's range (:func:`robustness.draw_case`, seeded with
        ``noise_seed`` for its pulses); a delay is rounded to whole control periods, and a
        model variation that is no body is drawn again. The single and the vector env
        draw here after :meth:`draw_start`, so that they vary alike.
        """
        if not self.randomize:
            return self.nominal
        for _ in range(_DRAWS):
            case = robustness.draw_case(rng, self.params, self.randomize, noise_seed)
            try:
                varied = robustness.variation(case, self.nominal, self.limits,
                                              self.episode_time)
            except ValueError:
                continue  # a plant that is no body: the battery counts it failed
            periods = round(varied.measurement_delay / self.control_period)
            return replace(varied, measurement_delay=periods * self.control_period)
        return self.nominal

    def knock_plan(self, noise_seed):
        """
        Return an episode's knocks (:class:`~dpend_ros.core.simulation.knocks.Knock` s).

        RealAIGym v3's draws over episode_time, from knock_seed or the episode's seed.
        """
        if not self.knocks:
            return []
        seed = noise_seed if self.knock_seed is None else self.knock_seed
        disturbances = protocols.Disturbances(count=self.knocks)
        return disturbances.draw(seed, self.episode_time)[0]

    def v3_of(self, states):
        """Return the RealAIGym v3 result of an episode's joint states before each step."""
        x = np.asarray(states, dtype=float)
        t = np.arange(len(x)) * self.control_period
        up = uptime(t, x, self.params)
        return {'uptime': up, 'swingups': swingups(t, x, self.params),
                'score': up / self.episode_time}

    def action_high(self):
        """Return the action Box's upper bounds: N m of each driven joint, or 1."""
        return np.array([1.0 if self.normalize_actions else self.limits[j]
                         for j in self.actuated])

    def observation_high(self):
        """Return the observation Box's upper bounds (cos, sin, clipped velocities)."""
        return np.array([1.0, 1.0, 1.0, 1.0, self.max_velocity, self.max_velocity])

    def draw_start(self, rng):
        """
        Return an episode's start (rad, rad/s) and noise seed, drawn from ``rng``.

        The single and the vector env both draw here, in this order, so that env i of a
        vector env starts as the single env with its seed does.
        """
        spread = np.asarray(self.start_spread)
        start = np.asarray(self.start_state) + rng.uniform(-spread, spread)
        return tuple(float(v) for v in start), int(rng.integers(0, MAX_SEED + 1))

    def score_of(self, x_meas, u_con):
        """Return the RealAIGym v2 result of an episode's record (leaderboard's)."""
        return episode_result(x_meas, u_con, self.control_period, self.params,
                              self.episode_time)

    def command(self, action):
        """
        Return the :class:`~dpend_ros.core.simulation.commands.Command` of an action, clamped.

        :param action: the driven joints' torques (N m), or fractions of the limits
        :raises ValueError: for an action of the wrong size or not finite
        """
        values = [float(v) for v in action]
        if len(values) != len(self.actuated) or not all(map(math.isfinite, values)):
            raise ValueError(f'the action must be {len(self.actuated)} finite number(s) '
                             f'(N m at joint(s) {list(self.actuated)}), got {action!r}')
        tau = [0.0, 0.0]
        for value, joint in zip(values, self.actuated):
            tau[joint] = value * self.limits[joint] if self.normalize_actions else value
        return clamp(tau, self.limits)

    def sim_values(self):
        """Return the dpend_sim parameters that run these options (lockstep aside)."""
        values = {'dt': self.dt, 'publish_rate': self.publish_rate,
                  'integrator': self.integrator, 'max_effort': list(self.limits)}
        values.update(variation_values(self.nominal))
        if 'model' in self.randomize:
            values['allow_negative_losses'] = True  # the battery varies b and cf through 0
        return values


def variation_values(variation):
    """Return the dpend_sim parameters of a robustness.Variation: its plant and hardware."""
    p = variation.params
    values = {name: getattr(p, name) for name in physics.PARAM_NAMES}
    values['friction_shape'] = p.friction_shape
    values.update({
        'measurement_noise': list(variation.measurement_noise),
        'measurement_delay': variation.measurement_delay,
        'torque_response': variation.torque_response,
        'torque_noise': list(variation.torque_noise),
        'perturbations': [float(v) for pulse in variation.perturbations for v in pulse]})
    return values


def _pair_or_scalar(name, value, actuated):
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        limit = check_within(name, value, 0.0, 1e4, 'N m')
        return tuple(limit if k in actuated else 0.0 for k in (0, 1))
    pair = check_nonnegative_list(name, value, 2, 'N m', '[tau1_max, tau2_max]')
    return tuple(v if k in actuated else 0.0 for k, v in enumerate(pair))


def make_options(robot='pendubot', design=DEFAULT_DESIGN, plant_params=None, dt=0.002,
                 control_period=None, integrator=DEFAULT_INTEGRATOR, max_effort=6.0,
                 measurement_noise=(0.0, 0.0, 0.0, 0.0), measurement_delay=0.0,
                 torque_response=1.0, torque_noise=(0.0, 0.0), perturbations=(),
                 episode_time=10.0, start_state=(0.0, 0.0, 0.0, 0.0),
                 start_spread=(0.0, 0.0, 0.0, 0.0), reward='quadratic',
                 reward_q=(10.0, 10.0, 0.1, 0.1), reward_r=1e-3, reward_fn=None,
                 max_velocity=DEFAULT_MAX_VELOCITY, normalize_actions=False, score=True,
                 knocks=0, knock_seed=None, randomize=()):
    """
    Validate the keyword arguments of ``gymnasium.make``; return :class:`EnvOptions`.

    The ids set ``robot``; every other option is a keyword argument of ``make`` (and of
    ``make_vec``). docs/gym.md's table is made from this list.

    :param robot: pendubot (shoulder driven), acrobot (elbow) or double (both)
    :param design: the plant: a name of dpend_ros.core.model.plant.DESIGNS, a dfki
        model_parameters.yml, or None for dpend_sim's point-mass defaults
    :param plant_params: ``{name: value}`` of dpend_sim's plant parameters (m1, l1, r1,
        I1, Ir, gr, b1, cf1, friction_shape, ...) over the design; None for the
        leaderboards' overrides (Ir, b and cf at 0) with the default design, none else
    :param dt: the integration step, s
    :param control_period: the time between two actions, s, a whole multiple of dt;
        None for dt
    :param integrator: rk4_joint (the RealAIGym protocol's RK4 on the joint state, q2
        relative), rk4 (RK4 on the canonical state) or gl4 (symplectic Gauss-Legendre)
    :param max_effort: the torque limit, N m: one number for the driven joints, or a pair
    :param measurement_noise: sigmas on (q1, q2, dq1, dq2), the encoders' coordinates,
        rad and rad/s
    :param measurement_delay: s, in whole control periods
    :param torque_response: the motor's first-order factor k in (0, 2]; 1 is ideal
    :param torque_noise: sigmas on (tau1, tau2), N m, each step
    :param perturbations: Gaussian pulses (time s from the reset, width s, amplitude
        N m, joint 0 or 1), added after the clamp
    :param episode_time: the time limit, s: an episode is truncated after it
    :param start_state: (phi1, phi2, omega1, omega2) at a reset, rad and rad/s
    :param start_spread: half-widths of a uniform spread around start_state
    :param reward: quadratic or energy (dpend_ros.envs.rewards)
    :param reward_q: the quadratic reward's weights on (q1 - pi, q2, dq1, dq2)
    :param reward_r: the weight on the squared torques, per (N m)^2
    :param reward_fn: ``f(measured (..., 4), tau (..., 2), params) -> reward``, in place
        of the named reward
    :param max_velocity: the observed velocities are clipped to +- this, rad/s
    :param normalize_actions: actions in [-1, 1], scaled to max_effort
    :param score: put the RealAIGym v2 criteria and score in the last info of an episode
        (and with knocks, the v3 uptime, swing-ups and score)
    :param knocks: knocks in each episode, as RealAIGym simulation v3 knocks (its 15 in
        60 s: ``episode_time=60, knocks=15``): random targets, times spread over
        episode_time, a PID with gravity compensation on both joints for 0.2 s each
    :param knock_seed: the seed of the knocks' draws (numpy's RandomState, as v3's), or
        None for the episode's own seed, drawn at each reset
    :param randomize: domain randomisation over the RealAIGym robustness v2 battery's
        ranges: criteria of model, measurement_noise, u_noise, u_responsiveness, delay
        and perturbation (or 'battery' for all). Each episode varies one of them, or none
        (each as likely), from the other options: a model parameter between the battery's
        extreme values, a velocity or torque noise sigma, k, a delay (rounded to whole
        control periods) uniform over its range, or the battery's random pulses over
        episode_time. Rewards and scores stay the nominal plant's.
    :raises ValueError: naming the option that is wrong and why
    """
    check_choice('robot', robot, tuple(ROBOTS))
    if plant_params is None:
        plant_params = DEFAULT_PLANT if design == DEFAULT_DESIGN else {}
    if not isinstance(plant_params, dict):
        raise ValueError(f'plant_params must be a dict of Params names, got {plant_params!r}')
    unknown = sorted(set(plant_params) - set(physics.PARAM_NAMES))
    if unknown:
        raise ValueError(f"plant_params has no parameter {', '.join(unknown)}; the names are "
                         f"{', '.join(physics.PARAM_NAMES)}")
    params = (plant.load_params(design, **plant_params) if design is not None
              else physics.Params(**plant_params))
    dt = check_sim_dt(dt)
    period = dt if control_period is None else check_positive('control_period',
                                                              control_period, 's')
    steps = period / dt
    if abs(steps - round(steps)) > _WHOLE * steps or round(steps) < 1:
        raise ValueError(f'control_period {period!r} s must be a whole number of steps of '
                         f'dt = {dt!r} s')
    check_publish_rate(1.0 / period, dt)
    integrator = physics.check_integrator(integrator)
    limits = _pair_or_scalar('max_effort', max_effort, ROBOTS[robot])
    sensor = hardware.Sensor(measurement_noise, measurement_delay, period)
    actuator = hardware.Actuator(limits, torque_response, torque_noise, perturbations)
    start = tuple(check_finite(f'start_state[{k}]', v, 'rad, rad/s')
                  for k, v in enumerate(_four('start_state', start_state)))
    spread = check_nonnegative_list('start_spread', start_spread, 4, 'rad, rad/s',
                                    '[phi1, phi2, omega1, omega2]')
    check_choice('reward', reward, REWARDS)
    weights = check_nonnegative_list('reward_q', reward_q, 4, '', '[q1, q2, dq1, dq2]')
    if reward_fn is not None and not callable(reward_fn):
        raise ValueError(f'reward_fn must be callable(measured, tau, params), got {reward_fn!r}')
    episode_time = check_within('episode_time', episode_time, period, 1e6, 's')
    return EnvOptions(
        robot, params, dt, period, integrator, limits, sensor.noise,
        check_measurement_delay(measurement_delay), actuator.response, actuator.noise,
        actuator.pulses, episode_time, start, spread, reward, weights,
        check_within('reward_r', reward_r, 0.0, 1e6), reward_fn,
        check_within('max_velocity', max_velocity, 1e-3, 1e6, 'rad/s'),
        bool(normalize_actions), bool(score), check_integer_within('knocks', knocks, 0, 1000),
        None if knock_seed is None else check_seed('knock_seed', knock_seed),
        _criteria(randomize))


def _criteria(randomize):
    if isinstance(randomize, str):
        randomize = BATTERY if randomize == 'battery' else (randomize,)
    try:
        names = tuple(randomize)
    except TypeError:
        raise ValueError(f"randomize must be 'battery' or a list of criteria of "
                         f"{', '.join(BATTERY)}, got {randomize!r}") from None
    for name in names:
        if name not in BATTERY:
            raise ValueError(f'randomize has no criterion {name!r}; the criteria are '
                             f"{', '.join(BATTERY)} (or 'battery' for all)")
    if len(set(names)) != len(names):
        raise ValueError(f'randomize names a criterion twice: {list(names)}')
    return names


def _four(name, values):
    try:
        values = tuple(values)
    except TypeError:
        raise ValueError(f'{name} must be four numbers, got {values!r}') from None
    if len(values) != 4:
        raise ValueError(f'{name} must be four numbers, got {len(values)}')
    return values


def options_markdown():
    """Return the Markdown table of the options: name, default and meaning (docs/gym.md)."""
    import inspect
    import re
    doc = inspect.getdoc(make_options)
    meanings = {name: ' '.join(text.replace('``', '`').split()) for name, text in re.findall(
        r':param (\w+): (.*?)(?=\n:|\Z)', doc, re.DOTALL)}
    lines = ['| option | default | meaning |', '|---|---|---|']
    for name, parameter in inspect.signature(make_options).parameters.items():
        lines.append(f'| `{name}` | `{parameter.default!r}` | {meanings[name]} |')
    return '\n'.join(lines)
