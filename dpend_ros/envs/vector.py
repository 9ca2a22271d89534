"""
A native Gymnasium vector environment: N pendulums as (N, 4) arrays on the ensemble core.

``gymnasium.make_vec('dpend_ros/Pendubot-v0', num_envs=N,
vectorization_mode='vector_entry_point')`` returns a :class:`PendulumVectorEnv`. Each
env is the single env (:class:`dpend_ros.envs.pendulum.PendulumEnv`) with the same seed
and actions, bit for bit: the same start draws, the same schedule of steps, the same
free or forced RK4 step of the scalar core row by row
(:class:`dpend_ros.core.model.ensemble.RowStepper`, compiled by numba where installed), the
same observations and rewards. ``reset(seed=s)`` seeds env i with s + i, as Gymnasium's
SyncVectorEnv does; an env that ends is reset on its own at the next ``step``
(Gymnasium's next-step autoreset): its action is ignored, and it returns its first
observation with reward 0.

With sensor or actuator models set, knocks (RealAIGym v3's) or ``randomize`` (domain
randomisation over the robustness battery's ranges), each env keeps its own seeded
models, knocks and variation, as the single env does, in a Python loop over the envs
(an env on a varied plant with a stepper of its own): exact, but far slower than the
ideal path.
An env whose state stops being finite terminates, keeping its last sound state.
"""

from dpend_ros.core.model import ensemble, physics
from dpend_ros.core.simulation import hardware, knocks
from dpend_ros.core.simulation.commands import clamp
from dpend_ros.envs import rewards, vector_numba
from dpend_ros.envs.options import make_options
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
import numpy as np

#: Simulation's schedule slack: sample k falls on step ceil(k * steps_per_sample - this).
_SCHEDULE_SLACK = 1e-9


def _always_forced(variation):
    """Return whether a variation's every step is forced: losses or an actuator model."""
    v = variation
    return (not v.params.lossless or v.torque_response != 1.0 or any(v.torque_noise)
            or bool(v.perturbations))


class PendulumVectorEnv(VectorEnv):
    """N independent double pendulums, stepped together."""

    metadata = {'autoreset_mode': AutoresetMode.NEXT_STEP, 'render_modes': []}

    def __init__(self, num_envs=1, score=False, **options):
        """
        Build N envs with the single env's options (they share them).

        :param num_envs: N >= 1
        :param score: record every episode and put its RealAIGym v2 score in the info
            (``info['realaigym_v2']``, with the mask ``info['_realaigym_v2']``); slow
        :raises ValueError: naming a bad option
        """
        options.pop('render_mode', None)  # make_vec passes it; frames are the single env's
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f'num_envs must be a whole number >= 1, got {num_envs!r}')
        self.options = o = make_options(score=score, **options)
        self.num_envs = n = num_envs
        self.render_mode = None
        high, obs_high = o.action_high(), o.observation_high()
        self.single_action_space = spaces.Box(-high, high, dtype=np.float64)
        self.single_observation_space = spaces.Box(-obs_high, obs_high, dtype=np.float64)
        self.action_space = batch_space(self.single_action_space, n)
        self.observation_space = batch_space(self.single_observation_space, n)
        self._stepper = ensemble.RowStepper(o.params, o.dt, o.integrator)
        self._forced_always = np.full(n, _always_forced(o.nominal))
        self._ideal = o.ideal_hardware
        # With randomize, an env whose episode varies the plant has a stepper of its own.
        self._plants = [o.params] * n
        self._own = {}  # env index: its RowStepper
        self._steps_per_sample = 1.0 / (o.publish_rate * o.dt)
        self._y = np.zeros((n, 4))
        self._measured = np.zeros((n, 4))
        self._rngs = [None] * n
        self._episodes = np.zeros(n, dtype=np.int64)
        self._samples = np.zeros(n, dtype=np.int64)  # samples since each env's reset
        self._actions = np.zeros(n, dtype=np.int64)  # actions since each env's reset
        self._steps = np.zeros(n, dtype=np.int64)  # integration steps since the reset
        self._autoreset = np.zeros(n, dtype=bool)
        self._sensors = [None] * n
        self._actuators = [None] * n
        self._records = [None] * n
        self._knockers = [None] * n
        self._limits = np.array(o.limits)
        self._mode = np.empty(n, dtype=np.int8)
        # numba's two passes a step, on ideal hardware (vector_numba); else numpy's.
        self._passes = vector_numba.Passes(o) if vector_numba.available(o) else None
        if self._passes is not None:
            self._tau = np.zeros((2, n))
            self._forced = np.zeros(n, dtype=bool)
            self._counts = np.zeros(n, dtype=np.int64)
            self._reward = np.zeros(n)
            self._ends = np.zeros((2, n), dtype=bool)

    @property
    def measured(self):
        """
        Return each env's last measured state (N, 4), a copy: what its observation shows.

        Absolute (phi1, phi2, omega1, omega2) in rad and rad/s, unwrapped and unclipped,
        for a controller that acts on the state (an LQR catch in training).
        """
        return self._measured.copy()

    @property
    def backend(self):
        """Return what steps the rows: numba, numpy or scalar."""
        return self._stepper.backend

    def reset(self, *, seed=None, options=None):
        """Reset every env; ``seed`` s seeds env i with s + i (or a list, one per env)."""
        n = self.num_envs
        if seed is None:
            seeds = [None] * n
        elif isinstance(seed, int):
            seeds = [seed + i for i in range(n)]
        else:
            seeds = list(seed)
            if len(seeds) != n:
                raise ValueError(f'seed must be one int or {n} of them, got {len(seeds)}')
        for i, s in enumerate(seeds):
            if s is not None or self._rngs[i] is None:
                self._rngs[i], _ = seeding.np_random(s)
            self._reset_env(i)
        self._autoreset[:] = False
        return self._observe(), {}

    def _observe(self):
        if self._passes is not None:
            return self._passes.observe(self._measured)
        return rewards.observe(self._measured, self.options.max_velocity)

    def _reset_env(self, i):
        """Start env i's next episode, as the single env's reset and Simulation.reset."""
        o = self.options
        start, noise_seed = o.draw_start(self._rngs[i])
        v = o.draw_variation(self._rngs[i], noise_seed)
        params = self._plants[i] = v.params
        if params is o.params:
            self._own.pop(i, None)
        else:
            self._own[i] = ensemble.RowStepper(params, o.dt, o.integrator)
        self._forced_always[i] = _always_forced(v)
        self._episodes[i] += 1
        episode = int(self._episodes[i])
        state = physics.state_from_omega(*start, params)
        self._y[i] = state
        true = state[:2] + physics.momentum_to_omega(state, params)
        if self._ideal:
            self._measured[i] = true
        else:
            # As Simulation.set_sensor and set_actuator make them, at its reset.
            sensor = hardware.episode_sensor(v.measurement_noise, v.measurement_delay,
                                             1.0 / o.publish_rate, noise_seed, episode)
            actuator = hardware.episode_actuator(o.limits, v.torque_response, v.torque_noise,
                                                 v.perturbations, noise_seed, episode)
            self._sensors[i] = None if sensor.ideal else sensor
            self._actuators[i] = None if actuator.ideal else actuator
            self._measured[i] = true if sensor.ideal else sensor.measure(*true)
        self._samples[i] = 0
        self._actions[i] = 0
        self._steps[i] = 0
        if o.knocks:
            # As Simulation.knock makes it at the reset, one knock after the other.
            knocker = knocks.Knocker(params, o.dt)
            for knock in o.knock_plan(noise_seed):
                knocker.add(knock)
            self._knockers[i] = knocker
        if o.score:
            self._records[i] = ([], [])

    def _torques(self, actions):
        o = self.options
        a = np.asarray(actions, dtype=float)
        if a.shape != self.action_space.shape or not np.all(np.isfinite(a)):
            raise self._bad_actions(actions)
        tau = np.zeros((self.num_envs, 2))
        for k, joint in enumerate(o.actuated):
            tau[:, joint] = a[:, k] * o.limits[joint] if o.normalize_actions else a[:, k]
        return np.minimum(self._limits, np.maximum(-self._limits, tau))

    def _bad_actions(self, actions):
        """Return the error that refuses ``actions``, on either path."""
        return ValueError(f'the actions must be an array of shape {self.action_space.shape} '
                          f'of finite numbers (N m), got {np.shape(actions)}')

    def _due(self, k):
        return np.ceil(k * self._steps_per_sample - _SCHEDULE_SLACK).astype(np.int64)

    def step(self, actions):
        """Step every env one control period; reset those that ended at the last step."""
        if self._passes is not None and not self._own:
            return self._step_compiled(actions)
        o = self.options
        tau = self._torques(actions)
        resetting = self._autoreset.copy()
        live = ~resetting
        before = self._measured.copy()
        y_before = self._y.copy()
        counts = self._due(self._samples + 1) - self._due(self._samples)
        counts[resetting] = 0
        tau1 = np.ascontiguousarray(tau[:, 0])
        tau2 = np.ascontiguousarray(tau[:, 1])
        forced = self._forced_always | (tau1 != 0.0) | (tau2 != 0.0)
        if self._ideal:
            for s in range(int(counts.max(initial=0))):
                np.copyto(self._mode, np.where(forced, 2, 1))
                self._mode[counts <= s] = 0
                self._stepper.step(self._y, self._mode, tau1, tau2)
        else:
            self._step_with_hardware(counts, forced, tau1, tau2)
        self._steps += counts
        self._samples[live] += 1
        self._actions[live] += 1
        true = np.concatenate([self._y[:, :2], ensemble.omegas(self._y, o.params)], axis=1)
        for i in self._own:
            true[i, 2:] = ensemble.omegas(self._y[i:i + 1], self._plants[i])[0]
        measured = true
        if not self._ideal:
            measured = true.copy()
            for i in np.flatnonzero(live):
                sensor = self._sensors[i]
                if sensor is not None:
                    measured[i] = sensor.measure(*(float(v) for v in true[i]))
        lost = live & ~(np.all(np.isfinite(self._y), axis=1)
                        & np.all(np.isfinite(measured), axis=1))
        self._measured[live] = measured[live]
        reward = self._reward_of(tau1, tau2)
        if o.reward_fn is None:
            # A state can stay finite while its reward overflows: that row is lost too (a
            # user's reward is the user's to give).
            lost |= live & ~np.isfinite(reward)
        if lost.any():
            # The last sound state is kept, as the simulation keeps it, and the step costs
            # what the single env's step that blows up costs: its reward at that state.
            self._y[lost] = y_before[lost]
            self._measured[lost] = before[lost]
            reward = self._reward_of(tau1, tau2)
        terminated = lost
        truncated = live & (self._actions >= o.max_steps)
        info = {}
        if o.score:
            self._score(live, before, tau, terminated | truncated, info)
        for i in np.flatnonzero(resetting):
            self._reset_env(i)
        reward[resetting] = 0.0
        self._autoreset = terminated | truncated
        return self._observe(), reward, terminated, truncated, info

    def _reward_of(self, tau1, tau2):
        """Return each env's reward (N,) at its measured state under torques (N,) (N m)."""
        reward = rewards.reward(self.options, self._measured.T, (tau1, tau2))
        return np.broadcast_to(np.asarray(reward, dtype=float), (self.num_envs,)).copy()

    def _step_compiled(self, actions):
        """Step as :meth:`step` does, in numba's two passes around the row stepper."""
        p = self._passes
        a = np.asarray(actions, dtype=float)
        tau1, tau2 = self._tau
        most = -1
        if a.shape == self.action_space.shape:
            most = p.prepare(a, p.actuated, p.normalize, p.scale, p.limits,
                             self._forced_always, self._autoreset, self._samples,
                             self._actions, self._steps, self._steps_per_sample,
                             _SCHEDULE_SLACK, tau1, tau2, self._forced, self._counts,
                             self._mode)
        if most < 0:
            raise self._bad_actions(actions)
        y_before = self._y.copy()
        for s in range(most):
            if s:
                p.modes(self._forced, self._counts, s, self._mode)
            self._stepper.step(self._y, self._mode, tau1, tau2)
        resetting = self._autoreset.copy()
        terminated, truncated = self._ends
        p.finish(self._y, y_before, resetting, tau1, tau2, self._actions, self._measured,
                 self._reward, terminated, truncated)
        for i in np.flatnonzero(resetting):
            self._reset_env(i)
        np.logical_or(terminated, truncated, out=self._autoreset)
        return (self._observe(), self._reward.copy(), terminated.copy(), truncated.copy(),
                {})

    def _step_with_hardware(self, counts, forced, tau1, tau2):
        """Take the steps with actuators: each env's applied torque, step by step."""
        o = self.options
        applied1, applied2 = tau1.copy(), tau2.copy()
        limit = knocks.EFFORT
        for s in range(int(counts.max(initial=0))):
            step_forced = forced.copy()
            for i in np.flatnonzero(counts > s):
                tau = (tau1[i], tau2[i])
                knocker = self._knockers[i]
                if knocker is not None:
                    # The state before the step, as Simulation._knock_step sees it.
                    y = tuple(float(v) for v in self._y[i])
                    pushed = knocker.torques(hardware.to_joint(
                        y[0], y[1], *physics.momentum_to_omega(y, self._plants[i])))
                    if pushed is not None:
                        tau = clamp(pushed, (limit, limit)).tau
                        step_forced[i] = True
                applied1[i], applied2[i] = tau
                actuator = self._actuators[i]
                if actuator is not None:
                    t = int(self._steps[i] + s) * o.dt
                    applied1[i], applied2[i] = actuator.apply(tau, t)
            np.copyto(self._mode, np.where(step_forced, 2, 1))
            self._mode[counts <= s] = 0
            for i, stepper in self._own.items():
                # A varied plant's row, on its own stepper (a view of the row, in place).
                stepper.step(self._y[i:i + 1], self._mode[i:i + 1], applied1[i:i + 1],
                             applied2[i:i + 1])
                self._mode[i] = 0
            self._stepper.step(self._y, self._mode, applied1, applied2)

    def _score(self, live, before, tau, ended, info):
        o = self.options
        scores = np.empty(self.num_envs, dtype=object)
        knocked = np.empty(self.num_envs, dtype=object)
        for i in np.flatnonzero(live):
            record = self._records[i]
            record[0].append(hardware.to_joint(*before[i]))
            record[1].append(tuple(tau[i]))
            if ended[i]:
                scores[i] = o.score_of(*record)
                if o.knocks:
                    knocked[i] = o.v3_of(record[0])
        if ended.any():
            info['realaigym_v2'] = scores
            info['_realaigym_v2'] = ended.copy()
            if o.knocks:
                info['realaigym_v3'] = knocked
                info['_realaigym_v3'] = ended.copy()
