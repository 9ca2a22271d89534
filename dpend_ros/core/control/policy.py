"""
A learned policy as data: a small neural network read from JSON and run by numpy alone.

A :class:`Policy` is the network's weights and what it needs to act: the robot it
drives, its control period (s), how it scales the observation, and an optional LQR
catch at the upright. :func:`load` reads one that ``examples/train_ppo.py`` wrote (with a
reinforcement-learning library, at training time only); running it needs numpy.

The network maps the env's observation (:mod:`dpend_ros.envs.rewards`:
cos phi1, sin phi1, cos phi2, sin phi2, omega1, omega2 with the velocities clipped to
+- ``max_velocity`` rad/s), each element multiplied by ``obs_scale``, through dense
layers with ReLU between them to one number a driven joint, clipped to [-1, 1] and
scaled by the joint's torque limit (N m): the deterministic action of the trained
Gaussian policy (its mean). Where the catch is on and the upright LQR's cost-to-go
(:func:`dpend_ros.core.control.swingup.lqr`, designed for the policy's period) is below
``catch_cost``, the LQR's torque is taken instead, as in training, and it keeps the
pendulum until its cost-to-go exceeds ``release_cost`` (>= catch_cost: a hysteresis, so
that noise on the measured state does not toggle the two).

Every product and sum runs in a fixed order (:func:`dpend_ros.core.control.linalg.matmul`),
elementwise in numpy, never through a BLAS, and ReLU and clipping are exact: a torque is
the same bits on every machine, and row i of :class:`BatchPolicyController` is
:class:`PolicyController` fed row i's states.

:class:`PolicyController` decides once a control period of the policy and holds the
torque in between: called every ``dt`` s, it acts on calls 0, h, 2h, ... with h = period
/ dt. Units: rad, rad/s, N m, s.
"""

from dataclasses import dataclass
import json
import math
import os

from dpend_ros.core.control import linalg, swingup
from dpend_ros.core.model import physics
from dpend_ros.core.simulation import commands
import numpy as np

#: The format a policy file names, so that a file of another kind is refused by name.
FORMAT = 'dpend_ros.policy/1'
#: The observation's size: (cos phi1, sin phi1, cos phi2, sin phi2, omega1, omega2).
OBSERVATION_SIZE = 6
#: The shipped policies (:func:`policy_path`), written by examples/train_ppo.py.
POLICIES = os.path.join(os.path.dirname(os.path.abspath(__file__)), 'policies')
#: A whole number of dt a period, to this relative tolerance.
_WHOLE = 1e-9


@dataclass(frozen=True)
class Policy:
    """
    A trained network and how it acts.

    :param robot: pendubot or acrobot (the joint it drives)
    :param period: its control period (s)
    :param layers: ((W, b), ...): W of shape (inputs, outputs), b (outputs,)
    :param obs_scale: (6,) factors on the observation before the first layer
    :param max_velocity: the observed velocities are clipped to +- this (rad/s)
    :param catch_cost: the LQR's cost-to-go below which it balances; 0 for no catch
    :param release_cost: the cost-to-go above which the LQR lets go again, >= catch_cost
    :param lqr_r: the catch LQR's torque weight, per (N m)^2
    :param trained: how it was trained (command, seed, steps, wall time): a dict
    """

    robot: str
    period: float
    layers: tuple
    obs_scale: np.ndarray
    max_velocity: float
    catch_cost: float
    lqr_r: float
    trained: dict
    release_cost: float = None

    def __post_init__(self):
        if self.release_cost is None:
            object.__setattr__(self, 'release_cost', self.catch_cost)

    @property
    def actuated(self):
        """Return the indices of the joints it drives."""
        return swingup.ACTUATED[self.robot]

    def actions(self, observations):
        """Return the network's actions in [-1, 1], (N, outputs), for (N, 6) observations."""
        x = np.asarray(observations, dtype=float) * self.obs_scale
        last = len(self.layers) - 1
        for i, (weight, bias) in enumerate(self.layers):
            x = linalg.matmul(x, weight) + bias
            if i < last:
                x = np.maximum(x, 0.0)
        return np.minimum(1.0, np.maximum(-1.0, x))

    def to_dict(self):
        """Return the policy as the JSON document :func:`load` reads."""
        return {'format': FORMAT, 'robot': self.robot, 'period': self.period,
                'activation': 'relu', 'obs_scale': self.obs_scale.tolist(),
                'max_velocity': self.max_velocity, 'catch_cost': self.catch_cost,
                'release_cost': self.release_cost,
                'lqr_r': self.lqr_r, 'trained': self.trained,
                'layers': [{'weight': w.tolist(), 'bias': b.tolist()}
                           for w, b in self.layers]}


def from_dict(doc, where='the policy'):
    """
    Return the :class:`Policy` of a JSON document (:meth:`Policy.to_dict`).

    :raises ValueError: naming ``where`` and what is wrong
    """
    def bad(what):
        return ValueError(f'{where} is no dpend_ros policy: {what}')

    if not isinstance(doc, dict) or doc.get('format') != FORMAT:
        raise bad(f'its "format" is not {FORMAT!r}')
    try:
        robot = doc['robot']
        if robot not in ('pendubot', 'acrobot'):
            raise bad(f'robot {robot!r} is neither pendubot nor acrobot')
        period = float(doc['period'])
        if not (math.isfinite(period) and period > 0.0):
            raise bad(f'period {period!r} s is not > 0')
        if doc.get('activation') != 'relu':
            raise bad(f"activation {doc.get('activation')!r} is not 'relu'")
        scale = np.array(doc['obs_scale'], dtype=float)
        if scale.shape != (OBSERVATION_SIZE,):
            raise bad(f'obs_scale has {scale.size} numbers, not {OBSERVATION_SIZE}')
        layers, inputs = [], OBSERVATION_SIZE
        for k, layer in enumerate(doc['layers']):
            weight = np.array(layer['weight'], dtype=float)
            bias = np.array(layer['bias'], dtype=float)
            if weight.ndim != 2 or weight.shape[0] != inputs or bias.shape != weight.shape[1:]:
                raise bad(f'layer {k} has weights {weight.shape} and bias {bias.shape} '
                          f'after {inputs} inputs')
            layers.append((weight, bias))
            inputs = weight.shape[1]
        if not layers or inputs != 1:
            raise bad(f'its last layer gives {inputs} outputs, not 1 (one driven joint)')
        numbers = [scale] + [a for layer in layers for a in layer]
        if not all(np.all(np.isfinite(a)) for a in numbers):
            raise bad('a weight is not finite')
        max_velocity = float(doc['max_velocity'])
        catch_cost = float(doc['catch_cost'])
        release_cost = float(doc.get('release_cost', catch_cost))
        lqr_r = float(doc['lqr_r'])
        if not (max_velocity > 0.0 and catch_cost >= 0.0 and lqr_r > 0.0):
            raise bad('max_velocity and lqr_r must be > 0, catch_cost >= 0')
        if not release_cost >= catch_cost:
            raise bad(f'release_cost {release_cost!r} is below catch_cost {catch_cost!r}')
        trained = dict(doc.get('trained', {}))
    except (KeyError, TypeError) as error:
        raise bad(f'it lacks or mistypes {error}') from None
    return Policy(robot, period, tuple(layers), scale, max_velocity, catch_cost, lqr_r,
                  trained, release_cost)


def load(path):
    """
    Read a policy file (JSON, :meth:`Policy.to_dict`).

    :raises ValueError: naming the file and what is wrong
    """
    try:
        with open(path, encoding='utf-8') as f:
            doc = json.load(f)
    except OSError as error:
        raise ValueError(f'cannot read the policy {path}: {error.strerror}') from None
    except ValueError as error:
        raise ValueError(f'{path} is no dpend_ros policy: not JSON ({error})') from None
    return from_dict(doc, str(path))


def save(policy, path):
    """Write ``policy`` to ``path`` as JSON (every float as repr: it reads back exactly)."""
    with open(path, 'w', encoding='utf-8') as f:
        json.dump(policy.to_dict(), f, separators=(',', ':'))
        f.write('\n')


def policy_path(board, robot):
    """Return the file of the shipped policy for a board (v2, v3) and robot."""
    return os.path.join(POLICIES, f'{board}_{robot}.json')


class Catch:
    """
    The upright LQR that takes over from a policy near the top, over N rows.

    Designed for the policy's period on the plant ``params``
    (:func:`dpend_ros.core.control.swingup.lqr`), it balances the rows whose cost-to-go
    x' S x is below ``catch_cost``; training (examples/train_ppo.py) and
    :class:`PolicyController` both act through :meth:`override`.

    :param policy: the :class:`Policy` (its robot, period, catch_cost and lqr_r)
    :param params: physics.Params of the plant
    :param limits: torque limits (N m) of the shoulder and the elbow, 0 on the passive one
    """

    def __init__(self, policy, params, limits):
        self.policy = policy
        self.params = params
        self.limits = tuple(limits)
        k, s = swingup.lqr(params, policy.robot, policy.period,
                           swingup.Gains(lqr_r=policy.lqr_r))
        self.gain_rows, self.cost_rows = k.tolist(), s.tolist()

    def _error(self, phi1, phi2, omega1, omega2):
        """Return the LQR's state: the angles' errors to the top (rad), the momenta."""
        p1, p2 = physics.omega_to_momentum(phi1, phi2, omega1, omega2, self.params, np)
        return [swingup.remainder(phi1 - math.pi, 2.0 * math.pi),
                swingup.remainder(phi2 - math.pi, 2.0 * math.pi), p1, p2]

    def cost_to_go(self, phi1, phi2, omega1, omega2):
        """Return the rows' LQR cost-to-go x' S x (the catch's measure), arrays (N,)."""
        return swingup.quadratic(self._error(phi1, phi2, omega1, omega2), self.cost_rows)

    def override(self, phi1, phi2, omega1, omega2, tau, holding=None):
        """
        Return (tau1, tau2, balancing): the LQR's torques where it catches, else ``tau``.

        :param phi1, phi2, omega1, omega2: arrays (N,) of rad and rad/s
        :param tau: (tau1, tau2), arrays (N,) in N m, the policy's
        :param holding: arrays (N,) of bool, the rows the LQR balanced at the last
            decision (they stay caught up to release_cost); None for none
        """
        if self.policy.catch_cost == 0.0:
            return tau[0], tau[1], np.zeros(len(phi1), dtype=bool)
        x = self._error(phi1, phi2, omega1, omega2)
        cost = swingup.quadratic(x, self.cost_rows)
        balancing = cost < self.policy.catch_cost
        if holding is not None:
            balancing = balancing | (holding & (cost <= self.policy.release_cost))
        caught = swingup.feedback(self.gain_rows, x)[0]
        joint = self.policy.actuated[0]
        out = [tau[0], tau[1]]
        out[joint] = np.where(balancing, caught, tau[joint])
        out = commands.clamp_rows(out, self.limits)
        return out[0], out[1], balancing


class PolicyController:
    """
    A :class:`Policy` on one plant, called every ``dt`` s (the controller interface).

    :param policy: the :class:`Policy`
    :param params: physics.Params of the plant (the catch LQR's design)
    :param dt: the time between two calls (s); the policy's period is a whole number of it
    :param max_effort: torque limits (N m) of the shoulder and the elbow
    :raises ValueError: when the period is no whole number of dt
    """

    def __init__(self, policy, params, dt, max_effort):
        hold = policy.period / dt
        if abs(hold - round(hold)) > _WHOLE * hold or round(hold) < 1:
            raise ValueError(f"the policy's period {policy.period!r} s is no whole number "
                             f'of the control period {dt!r} s')
        self.policy = policy
        self.params = params
        self.period = dt
        self.hold = int(round(hold))
        self.limits = tuple(float(v) if i in policy.actuated else 0.0
                            for i, v in enumerate(max_effort))
        self.catch = Catch(policy, params, self.limits)
        self.reset()

    def reset(self):
        """Start a run: the next call decides."""
        self._calls = 0
        self._tau = (0.0, 0.0)
        #: True while the LQR balances (for the log).
        self.balancing = False

    def batch(self, n):
        """Return this controller's law over n rows (:class:`BatchPolicyController`)."""
        return BatchPolicyController(self, n)

    def decide(self, phi1, phi2, omega1, omega2, holding=None):
        """
        Return (tau1, tau2, balancing) of arrays (N,) of states: the policy's decision.

        :param holding: the rows the LQR balanced at the last decision (bool (N,)), or None
        """
        p = self.policy
        action = p.actions(observe(phi1, phi2, omega1, omega2, p.max_velocity))[:, 0]
        joint = p.actuated[0]
        swing = [np.zeros_like(phi1), np.zeros_like(phi1)]
        swing[joint] = action * self.limits[joint]
        return self.catch.override(phi1, phi2, omega1, omega2, swing, holding)

    def torques(self, phi1, phi2, omega1, omega2):
        """Return (tau1, tau2), N m, for angles phi (rad) and velocities omega (rad/s)."""
        if self._calls % self.hold == 0:
            rows = [np.array([float(v)]) for v in (phi1, phi2, omega1, omega2)]
            tau1, tau2, balancing = self.decide(*rows, np.array([self.balancing]))
            self._tau = (float(tau1[0]), float(tau2[0]))
            self.balancing = bool(balancing[0])
        self._calls += 1
        return self._tau


def observe(phi1, phi2, omega1, omega2, max_velocity):
    """
    Return the observations (N, 6) of arrays (N,) of measured states.

    The envs' (:func:`dpend_ros.envs.rewards.observe`), the same operations: numpy's
    float64 cos and sin are the C library's.
    """
    v = max_velocity
    return np.stack([np.cos(phi1), np.sin(phi1), np.cos(phi2), np.sin(phi2),
                     np.minimum(v, np.maximum(-v, omega1)),
                     np.minimum(v, np.maximum(-v, omega2))], axis=1)


class BatchPolicyController:
    """
    :class:`PolicyController`'s law over N rows at once, bit for bit row by row.

    :param controller: the :class:`PolicyController` every row runs
    :param n: the number of rows
    """

    def __init__(self, controller, n):
        self.controller = controller
        self._calls = 0
        self._tau = (np.zeros(n), np.zeros(n))
        self._holding = np.zeros(n, dtype=bool)

    def torques(self, phi1, phi2, omega1, omega2):
        """Return (tau1, tau2), arrays (N,) in N m, for arrays (N,) of rad and rad/s."""
        c = self.controller
        if self._calls % c.hold == 0:
            rows = [np.asarray(v, dtype=float) for v in (phi1, phi2, omega1, omega2)]
            tau1, tau2, self._holding = c.decide(*rows, self._holding)
            self._tau = (tau1, tau2)
        self._calls += 1
        return self._tau
