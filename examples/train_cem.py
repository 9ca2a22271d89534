"""
Train a swing-up policy with the cross-entropy method on the vector env, then run it over ROS.

The policy is energy shaping with a catch: below the top's energy it pumps,
tau = k_E (H_top - H) w1 with at least ``start_torque`` N m with the motion, and once the
LQR's cost-to-go x' S x falls below ``catch_cost`` it balances with u = -K x (K and S from
dpend_ros.core.control.swingup.lqr, on the env's own plant); the torque then passes a low-pass
filter of factor ``smoothing``. The method learns the four numbers (log10 k_E,
start_torque, log10 catch_cost, smoothing): each generation samples a population, runs
every candidate as one env of a PendulumVectorEnv through a whole 10 s RealAIGym v2
episode, scores each by the leaderboard's v2 formula (the env's episode-end score), and
refits a Gaussian to the best quarter. The best candidate seen is the result.

Then the best policy runs one episode in process and one over ROS (a dpend_sim that the
env starts in lockstep), which give the same score, and the script draws the learning
curve and the swing-up. Needs no GPU: minutes on two cores.

    python examples/train_cem.py [--generations 20] [--population 48] [--output DIR]
"""

import argparse
import math
import os
import time

from dpend_ros.core.control import swingup
from dpend_ros.core.model import physics
import dpend_ros.envs  # noqa: F401 (registers the ids)
from dpend_ros.envs.vector import PendulumVectorEnv
import gymnasium
import numpy as np

ENV_ID = 'dpend_ros/Pendubot-v0'
#: The search space's centre and spread: log10 k_E, start_torque (N m), log10 catch_cost,
#: smoothing.
MEAN = np.array([0.0, 1.0, 3.0, 0.5])
STD = np.array([0.7, 1.0, 1.0, 0.3])
LOW = np.array([-2.0, 0.0, 0.0, 0.02])
HIGH = np.array([1.5, 6.0, 6.0, 1.0])


class Policy:
    """The energy-and-catch policy for N envs at once, each with its own four numbers."""

    def __init__(self, options, theta):
        self.params = options.params
        self.limit = options.limits[0]
        gains = swingup.Gains(lqr_r=10.0)
        k, s = swingup.lqr(self.params, 'pendubot', options.control_period, gains)
        self.k, self.s = k[0], s
        self.h_top = physics.hamiltonian(swingup.UPRIGHT, self.params)
        theta = np.atleast_2d(theta)
        self.energy_gain = 10.0 ** theta[:, 0]
        self.start_torque = theta[:, 1]
        self.catch_cost = 10.0 ** theta[:, 2]
        self.smoothing = theta[:, 3]
        self.last = np.zeros(len(theta))

    def __call__(self, measured):
        """Return the shoulder torques (N, 1) for measured states (N, 4)."""
        phi1, phi2, w1, w2 = measured.T
        p1, p2 = physics.omega_to_momentum(phi1, phi2, w1, w2, self.params, np)
        x = np.stack([np.remainder(phi1, 2 * math.pi) - math.pi,
                      np.remainder(phi2, 2 * math.pi) - math.pi, p1, p2], axis=1)
        cost = np.einsum('ni,ij,nj->n', x, self.s, x)
        h = physics.hamiltonian((phi1, phi2, p1, p2), self.params, np)
        gap = self.h_top - h
        pump = self.energy_gain * gap * w1
        least = np.where(gap > 0.0, self.start_torque, 0.0)
        pump = np.where(np.abs(pump) < least, np.copysign(least, w1), pump)
        tau = np.where(cost < self.catch_cost, -(x @ self.k), pump)
        tau = np.clip(tau, -self.limit, self.limit)
        self.last = self.last + self.smoothing * (tau - self.last)
        return self.last[:, None]


def measured_states(obs):
    """Return absolute (phi1, phi2, omega1, omega2) from observations (N, 6)."""
    return np.stack([np.arctan2(obs[:, 1], obs[:, 0]), np.arctan2(obs[:, 3], obs[:, 2]),
                     obs[:, 4], obs[:, 5]], axis=1)


def evaluate(thetas, seed):
    """Return each candidate's RealAIGym v2 score over one episode of the vector env."""
    env = PendulumVectorEnv(num_envs=len(thetas), score=True)
    obs, _ = env.reset(seed=seed)
    policy = Policy(env.options, thetas)
    while True:
        obs, _reward, _terminated, truncated, info = env.step(policy(measured_states(obs)))
        if truncated.all():
            return np.array([s['score'] for s in info['realaigym_v2']])


def train(generations, population, seed):
    rng = np.random.default_rng(seed)
    mean, std = MEAN.copy(), STD.copy()
    curve = []
    best, best_theta = -1.0, mean
    for generation in range(generations):
        thetas = np.clip(rng.normal(mean, std, (population, 4)), LOW, HIGH)
        scores = evaluate(thetas, seed + generation)
        order = np.argsort(scores)
        elite = thetas[order[-max(2, population // 4):]]
        mean, std = elite.mean(axis=0), elite.std(axis=0) + 0.02
        if scores[order[-1]] > best:
            best, best_theta = float(scores[order[-1]]), thetas[order[-1]]
        curve.append((generation, float(np.mean(scores)), best))
        print(f'generation {generation}: mean score {np.mean(scores):.3f}, best so far '
              f'{best:.3f}, {np.mean(scores > 0):.0%} swing up')
    return best_theta, np.array(curve)


def run_episode(env, theta):
    """Run one episode of a single env with the policy; return the info and the record."""
    policy = Policy(env.unwrapped.options, theta)
    _obs, info = env.reset(seed=0)
    record = [info['measured']]
    truncated = False
    while not truncated:
        action = policy(np.array([info['measured']]))[0]
        _obs, _reward, _terminated, truncated, info = env.step(action)
        record.append(info['measured'] + info['tau'])
    return info['realaigym_v2'], record


def draw(curve, record, path):
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, (left, right) = plt.subplots(1, 2, figsize=(10, 3.6), dpi=110)
    left.plot(curve[:, 0], curve[:, 1], label='population mean')
    left.plot(curve[:, 0], curve[:, 2], label='best')
    left.set_xlabel('generation')
    left.set_ylabel('RealAIGym v2 score')
    left.legend()
    left.set_title('cross-entropy method on PendulumVectorEnv')
    steps = np.array(record[1:])
    t = np.arange(1, len(record)) * 0.002
    # Angles in [0, 2 pi): the upright is pi, however many turns the swing took.
    right.plot(t, np.remainder(steps[:, 0], 2 * math.pi), label='phi1 mod 2 pi (rad)')
    right.plot(t, np.remainder(steps[:, 1], 2 * math.pi), label='phi2 mod 2 pi (rad)')
    right.plot(t, steps[:, 4], label='tau1 (N m)', lw=0.6)
    right.axhline(math.pi, color='0.7', lw=0.6)
    right.set_xlabel('t (s)')
    right.legend(fontsize=7)
    right.set_title('the learned policy over ROS (pendubot, design C.1)')
    fig.tight_layout()
    fig.savefig(path)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--generations', type=int, default=20)
    parser.add_argument('--population', type=int, default=48)
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--output', default='.', help='folder for cem.png')
    parser.add_argument('--no-ros', action='store_true', help='skip the run over ROS')
    options = parser.parse_args()
    began = time.monotonic()
    theta, curve = train(options.generations, options.population, options.seed)
    print(f'trained in {time.monotonic() - began:.1f} s: log10 k_E {theta[0]:.3f}, '
          f'start_torque {theta[1]:.3f} N m, log10 catch_cost {theta[2]:.3f}, '
          f'smoothing {theta[3]:.3f}')
    local, record = run_episode(gymnasium.make(ENV_ID), theta)
    print(f'in process: RealAIGym v2 score {local["score"]:.3f} '
          f'(swing-up time {local["swingup_time"]:.2f} s)')
    if not options.no_ros:
        env = gymnasium.make(ENV_ID, backend='ros')
        try:
            over_ros, record = run_episode(env, theta)
        finally:
            env.close()
        print(f'over ROS: RealAIGym v2 score {over_ros["score"]:.3f}'
              + (' (the same)' if over_ros == local else ' (DIFFERENT)'))
    path = os.path.join(options.output, 'cem.png')
    draw(curve, record, path)
    print(f'wrote {path}')


if __name__ == '__main__':
    main()
