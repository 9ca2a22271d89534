"""
An independent reference: the RealAIGym leaderboard's criteria and scores.

Written here from the definitions in the dfki-ric-underactuated-lab double_pendulum
project's analysis/leaderboard.py (the height method of the swing-up time, with
has_to_stay; energy, torque cost, smoothness and velocity cost on the measured state and
the controller's torques), applied to a trajectory CSV read by its column names.
Nothing here comes from dpend_ros.
"""

import csv

import numpy as np


def read_trajectory(path):
    """Return {column: array} of a dfki trajectory CSV."""
    with open(path, newline='') as f:
        rows = list(csv.reader(f))
    header, body = rows[0], np.array(rows[1:], dtype=float)
    return {name: body[:, k] for k, name in enumerate(header)}


def swingup_time(t, pos1, pos2, l1, l2, t_final, height=0.9):
    if t[-1] < 0.99 * t_final:
        return np.inf
    y = -l1 * np.cos(pos1) - l2 * np.cos(pos1 + pos2)
    up = y > height * (l1 + l2)
    index = len(t) - 1
    i = len(up) - 2
    while i > 0 and up[i]:
        index = i
        i -= 1
    return t[index]


def criteria(columns, l1, l2, t_final=10.0):
    t = columns['time']
    x = np.stack([columns[n] for n in ('pos_meas1', 'pos_meas2', 'vel_meas1', 'vel_meas2')])
    u = np.stack([columns['tau_con1'], columns['tau_con2']])
    dt = np.diff(t)
    return {
        'swingup_time': swingup_time(t, x[0], x[1], l1, l2, t_final),
        'max_tau': np.max(np.abs(u)),
        'energy': sum(np.sum(np.abs(np.diff(x[k]) * u[k][:-1])) for k in (0, 1)),
        'integ_tau': sum(np.sum(np.abs(u[k][:-1]) * dt) for k in (0, 1)),
        'tau_cost': np.einsum('ji,i,jk,ki', u[:, :-1], dt, np.eye(2), u[:, :-1]),
        'tau_smoothness': np.std(np.diff(u[0])) + np.std(np.diff(u[1])),
        'velocity_cost': np.einsum('ji,i,jk,ki', x[2:, :-1], dt, np.eye(2), x[2:, :-1]),
    }


def score_v2(values, succeeded):
    weights = {'swingup_time': 1.0, 'energy': 1.0, 'tau_cost': 1.0, 'tau_smoothness': 1.0,
               'velocity_cost': 1.0}
    norms = {'swingup_time': 20.0, 'energy': 60.0, 'tau_cost': 20.0, 'tau_smoothness': 0.1,
             'velocity_cost': 400.0}
    total = sum(np.tanh(np.pi * weights[c] * values[c] / norms[c]) for c in weights)
    return succeeded * (1.0 - total / len(weights))


def score_v1(values, succeeded):
    weights = {'swingup_time': 0.2, 'max_tau': 0.1, 'energy': 0.1, 'integ_tau': 0.1,
               'tau_cost': 0.1, 'tau_smoothness': 0.2, 'velocity_cost': 0.2}
    norms = {'swingup_time': 10.0, 'max_tau': 6.0, 'energy': 100.0, 'integ_tau': 60.0,
             'tau_cost': 360.0, 'tau_smoothness': 12.0, 'velocity_cost': 1000.0}
    return succeeded * (1.0 - sum(weights[c] * values[c] / norms[c] for c in weights))
