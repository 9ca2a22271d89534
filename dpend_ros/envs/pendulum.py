"""
The single Gymnasium environment: one double pendulum, stepped as dpend_sim steps it.

:class:`PendulumEnv` is what ``gymnasium.make('dpend_ros/Pendubot-v0')`` returns (and
Acrobot, DoublePendulum: :data:`dpend_ros.envs.IDS`). Its physics is a
:class:`Simulator`: :class:`LocalSimulator` runs the core's
:class:`~dpend_ros.core.simulation.simulation.Simulation` in process, the very object dpend_sim
paces, in lockstep: each action is one effort command, held for one control period
(a whole number of steps of dt), and each observation is the sensor's reading of the
sample at its end. :class:`dpend_ros.ros.harness.gym_env.RosSimulator` drives a dpend_sim over
ROS the same way, so that the two give the same numbers bit for bit.

Spaces (float64):

- action: the torques (N m) of the driven joints, a Box within +- max_effort; with
  ``normalize_actions`` a Box in [-1, 1], scaled to the limits;
- observation: ``[cos phi1, sin phi1, cos phi2, sin phi2, omega1, omega2]`` of the
  measured state, absolute angles (rad) and velocities (rad/s) clipped to
  +- max_velocity (:mod:`dpend_ros.envs.rewards`).

An episode is truncated after ``episode_time`` s; it terminates only if the state blows
up (the simulation refuses a step that loses the energy balance; ``info['error']`` says
why). ``reset(seed=s)`` seeds ``np_random``, which draws the start (``start_state`` +-
``start_spread``, uniform), the seed of the sensor's and actuator's noise and, with
``randomize``, the episode's variation of plant and hardware (``env.variation``).
"""

import importlib.util
import math

from dpend_ros.core.simulation import hardware
from dpend_ros.core.simulation.simulation import BlowUpError, InitialConditions, Simulation
from dpend_ros.envs import render, rewards
from dpend_ros.envs.options import make_options
import gymnasium as gym
from gymnasium import spaces
import numpy as np


class LocalSimulator:
    """The core's Simulation in lockstep: one command per control period."""

    def __init__(self, options):
        o = options
        self.options = o
        self._sim = Simulation(o.params, InitialConditions(), o.dt, o.publish_rate,
                               o.integrator, o.limits, 0.0)
        self._sim.hold_commands(True)

    def reset(self, start, noise_seed, variation):
        """
        Start an episode at absolute ``start`` (rad, rad/s); return the measured state.

        :param variation: the episode's plant and hardware (a robustness.Variation)
        """
        o, sim, v = self.options, self._sim, variation
        # The order in which dpend_sim applies a parameter set, then its reset; the
        # plant is set with each episode's variation, as RosSimulator sets it.
        if o.randomize:
            sim.set_params(v.params)
        sim.set_initial(InitialConditions(*start))
        sim.set_sensor(v.measurement_noise, v.measurement_delay, noise_seed)
        sim.set_actuator(v.torque_response, v.torque_noise, v.perturbations, noise_seed)
        measured = sim.reset().measured
        for knock in o.knock_plan(noise_seed):
            sim.knock(knock.q1, knock.q2, knock.time)
        return measured

    def step(self, command):
        """
        Apply a clamped :class:`~dpend_ros.core.simulation.commands.Command` for a control period.

        Returns the measured state after it.
        """
        sim = self._sim
        sim.apply_effort(command)
        sample, = sim.advance(sim.next_sample_time(), 1 << 30)
        return sample.measured

    def close(self):
        """Nothing to release in process."""


def _box(high):
    high = np.asarray(high, dtype=np.float64)
    return spaces.Box(-high, high, dtype=np.float64)


class PendulumEnv(gym.Env):
    """A double pendulum to swing up and balance: Gymnasium's Env on dpend_ros's physics."""

    metadata = {'render_modes': ['rgb_array', 'human'], 'render_fps': 50}

    def __init__(self, render_mode=None, simulator=None, **options):
        """
        Build the env from the options of :func:`dpend_ros.envs.options.make_options`.

        :param render_mode: None, 'rgb_array' (a frame drawn by hand) or 'human' (a
            matplotlib window)
        :param simulator: a callable that makes what steps the plant from the options
            (:class:`LocalSimulator` when None)
        :raises ValueError: naming a bad option
        """
        self.options = o = make_options(**options)
        if render_mode is not None and render_mode not in self.metadata['render_modes']:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} "
                             f'or None, got {render_mode!r}')
        if render_mode == 'human' and importlib.util.find_spec('matplotlib') is None:
            raise ValueError("render_mode 'human' draws in a matplotlib window: pip install "
                             "matplotlib, or use render_mode 'rgb_array'")
        self.render_mode = render_mode
        self.action_space = _box(o.action_high())
        self.observation_space = _box(o.observation_high())
        self._simulator = (simulator or LocalSimulator)(o)
        #: The episode's plant and hardware (a robustness.Variation): with ``randomize``,
        #: the one drawn at the last reset.
        self.variation = o.nominal
        self._measured = None
        self._steps = 0
        self._record = None
        self._ended = self._warned = False
        self._window = None

    def reset(self, *, seed=None, options=None):
        """
        Start an episode; return the observation and the info.

        The info of reset and step: ``time`` (s since the reset), ``measured`` (the
        absolute (phi1, phi2, omega1, omega2) the observation was made of, rad and rad/s,
        angles not wrapped), and at a step ``tau`` (the command, N m, clamped).
        """
        super().reset(seed=seed)
        o = self.options
        start, noise_seed = o.draw_start(self.np_random)
        self.variation = o.draw_variation(self.np_random, noise_seed)
        self._measured = self._simulator.reset(start, noise_seed, self.variation)
        self._steps = 0
        self._record = ([], []) if o.score else None
        self._ended = self._warned = False
        return (rewards.observe_one(self._measured, o.max_velocity),
                {'time': 0.0, 'measured': self._measured})

    def step(self, action):
        """Apply ``action`` for one control period; return Gymnasium's five values."""
        if self._measured is None:
            raise RuntimeError('call reset() before step()')
        o = self.options
        command = o.command(np.ravel(action))
        tau = command.tau
        before = self._measured
        info = {}
        terminated = False
        try:
            self._measured = self._simulator.step(command)
        except BlowUpError as error:
            terminated = True
            info['error'] = str(error)
        self._steps += 1
        truncated = self._steps >= o.max_steps
        measured = self._measured
        reward = float(rewards.reward(o, measured, tau, math))
        info['time'] = self._steps * o.control_period
        info['tau'] = tau
        info['measured'] = measured
        if self._ended:
            # Past the end, a step costs what any step costs: the episode's record is
            # closed and its score was given once; warned once, as Gymnasium's envs do.
            if not self._warned:
                gym.logger.warn('step() was called after the episode ended (terminated or '
                                'truncated): call reset() to start the next one')
                self._warned = True
        elif self._record is not None:
            self._record[0].append(hardware.to_joint(*before))
            self._record[1].append(tau)
            if terminated or truncated:
                info['realaigym_v2'] = o.score_of(*self._record)
                if o.knocks:
                    info['realaigym_v3'] = o.v3_of(self._record[0])
        self._ended = self._ended or terminated or truncated
        if self.render_mode == 'human':
            self.render()
        return (rewards.observe_one(measured, o.max_velocity), reward, terminated,
                truncated, info)

    def render(self):
        """Return an RGB frame (rgb_array), or draw it in a window (human)."""
        if self.render_mode is None or self._measured is None:
            return None
        frame = render.frame(self._measured, self.options.params)
        if self.render_mode == 'rgb_array':
            return frame
        self._window = render.show(frame, self._window)
        return None

    def close(self):
        """Stop the simulator and close the window."""
        self._simulator.close()
        render.close(self._window)
        self._window = None
