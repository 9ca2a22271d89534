"""
The RealAIGym simulation criteria and scores of a trajectory (analysis/leaderboard.py).

:func:`criteria` measures a :class:`~dpend_ros.core.benchmark.trajectory.Trajectory` by
the leaderboards' rules, :func:`success` says whether it swung up, and :func:`score`
weighs the criteria by the formula of score version v1 or v2 (the leaderboards'
calculate_leaderboard_score.py). The numbers and rules are the dfki double_pendulum
project's, with their source named; nothing here is their code.

Units: s, rad, rad/s, N m, J.
"""

import math

from dpend_ros.core.benchmark.trajectory import Trajectory
import numpy as np

#: The criteria of analysis/leaderboard.py, in its order, with their CSV headers.
CRITERIA = ('swingup_time', 'max_tau', 'energy', 'integ_tau', 'tau_cost',
            'tau_smoothness', 'velocity_cost')
HEADERS = {
    'swingup_time': 'Swingup Time [s]', 'energy': 'Energy [J]',
    'max_tau': 'Max. Torque [Nm]', 'integ_tau': 'Integrated Torque [Nms]',
    'tau_cost': 'Torque Cost[N²m²]', 'tau_smoothness': 'Torque Smoothness [Nm]',
    'velocity_cost': 'Velocity Cost [m²/s²]',
}
#: The order in which leaderboard_entry.csv lists the criteria (leaderboard.py's).
ENTRY_ORDER = ('swingup_time', 'energy', 'max_tau', 'integ_tau', 'tau_cost',
               'tau_smoothness', 'velocity_cost')
#: The end effector counts as up above this fraction of l1 + l2 (leaderboard.py).
HEIGHT = 0.9
#: The weights and norms of each score version (the leaderboards' calculate_leaderboard_
#: score.py): v1 weights the criteria linearly, v2 through tanh.
V1_WEIGHTS = {'swingup_time': 0.2, 'max_tau': 0.1, 'energy': 0.1, 'integ_tau': 0.1,
              'tau_cost': 0.1, 'tau_smoothness': 0.2, 'velocity_cost': 0.2}
V1_NORMS = {'swingup_time': 10.0, 'max_tau': 6.0, 'energy': 100.0, 'integ_tau': 60.0,
            'tau_cost': 360.0, 'tau_smoothness': 12.0, 'velocity_cost': 1000.0}
V2_WEIGHTS = {'swingup_time': 1.0, 'max_tau': 0.0, 'energy': 1.0, 'integ_tau': 0.0,
              'tau_cost': 1.0, 'tau_smoothness': 1.0, 'velocity_cost': 1.0}
V2_NORMS = {'swingup_time': 20.0, 'max_tau': 1.0, 'energy': 60.0, 'integ_tau': 1.0,
            'tau_cost': 20.0, 'tau_smoothness': 0.1, 'velocity_cost': 400.0}


def end_effector_height(x, params):
    """Return the end effector's height (m) above the shoulder for joint states (N, 4)."""
    return -params.l1 * np.cos(x[:, 0]) - params.l2 * np.cos(x[:, 0] + x[:, 1])


def swingup_time(traj, params, t_final):
    """
    Return the swing-up time (s) by leaderboard.py's height method, has_to_stay on.

    The time from which the measured end effector stays above HEIGHT (l1 + l2) to the
    end; it scans back from the second-to-last sample and stops at the second one, as
    theirs does. T[-1] when it is not up at the end (no success); inf for a run shorter
    than 0.99 t_final.
    """
    t = traj.t
    if t[-1] < 0.99 * t_final:
        return math.inf
    up = end_effector_height(traj.x_meas, params) > HEIGHT * (params.l1 + params.l2)
    index = len(t) - 1
    for i in range(len(up) - 2, 0, -1):
        if not up[i]:
            break
        index = i
    return float(t[index])


def criteria(traj, params, t_final):
    """Return ``{criterion: value}`` of :data:`CRITERIA` for a trajectory (leaderboard.py's)."""
    t, x, u = traj.t, traj.x_meas, traj.u_con
    dt = np.diff(t)
    u0, v = u[:-1], x[:-1, 2:]
    return {
        'swingup_time': swingup_time(traj, params, t_final),
        'max_tau': float(np.max(np.abs(u))),
        'energy': float(np.sum(np.abs(np.diff(x[:, 0]) * u0[:, 0]))
                        + np.sum(np.abs(np.diff(x[:, 1]) * u0[:, 1]))),
        'integ_tau': float(np.sum(np.abs(u0[:, 0]) * dt) + np.sum(np.abs(u0[:, 1]) * dt)),
        'tau_cost': float(np.sum((u0[:, 0] ** 2 + u0[:, 1] ** 2) * dt)),
        'tau_smoothness': float(np.std(np.diff(u[:, 0])) + np.std(np.diff(u[:, 1]))),
        'velocity_cost': float(np.sum((v[:, 0] ** 2 + v[:, 1] ** 2) * dt)),
    }


def success(traj, values):
    """Return True when the swing-up time is before the last sample (leaderboard.py's)."""
    return values['swingup_time'] < traj.t[-1]


def result(traj, params, t_final, version):
    """
    Return (score, criteria, success) of a simulation run's trajectory, by the rules.

    :param traj: the run's :class:`~dpend_ros.core.benchmark.trajectory.Trajectory`
    :param params: the protocol's plant (physics.Params)
    :param t_final: the run's length, s
    :param version: the leaderboard's version, v1, v2 or v3 (scored as v2)
    """
    values = criteria(traj, params, t_final)
    succeeded = success(traj, values)
    return score(values, succeeded, version), values, succeeded


def score(values, succeeded, version, weights=None, norms=None):
    """
    Return the RealAI score of criteria ``values``: 0 without success.

    v1: 1 - sum(w m / n). v2: 1 - mean over the nonzero weights of tanh(pi w m / n).
    """
    weights = weights or (V1_WEIGHTS if version == 'v1' else V2_WEIGHTS)
    norms = norms or (V1_NORMS if version == 'v1' else V2_NORMS)
    if not succeeded:
        return 0.0
    if version == 'v1':
        return 1.0 - sum(weights[c] * values[c] / norms[c] for c in CRITERIA)
    used = [c for c in CRITERIA if weights[c] != 0.0]
    return 1.0 - sum(math.tanh(math.pi * weights[c] * values[c] / norms[c])
                     for c in used) / len(used)


def episode_result(x_meas, u_con, period, params, t_final, version='v2'):
    """
    Return the criteria, ``success`` and ``score`` of an episode's record, as one dict.

    :param x_meas: the measured joint states (N, 4) the commands answered, rad and rad/s
    :param u_con: the commands (N, 2), N m, one a control period of ``period`` s
    """
    x, u = np.asarray(x_meas, dtype=float), np.asarray(u_con, dtype=float)
    traj = Trajectory(np.arange(len(x)) * period, x, u, x, u)
    values = criteria(traj, params, t_final)
    succeeded = success(traj, values)
    return dict(values, success=bool(succeeded),
                score=score(values, succeeded, version))


#: A swing-up counts when the end effector rises above HEIGHT this long (s) after the
#: last one counted (get_number_of_swingups' deadtime).
SWINGUP_DEADTIME = 1.0


def uptime(t, x, params):
    """
    Return the time up (s), get_uptime's height method: the sum of dt over the states up.

    A state's dt is its time less the one before's (the first's, its own time: 0).
    """
    up = end_effector_height(x, params) > HEIGHT * (params.l1 + params.l2)
    return float(np.sum(np.diff(t, prepend=0.0)[up]))


def swingups(t, x, params):
    """
    Return the number of swing-ups, get_number_of_swingups' height method.

    A state up after one that is not counts when it comes more than SWINGUP_DEADTIME
    after the last one counted (the first, after -SWINGUP_DEADTIME).
    """
    up = end_effector_height(x, params) > HEIGHT * (params.l1 + params.l2)
    count, last, before = 0, -SWINGUP_DEADTIME, False
    for when, now in zip(t, up):
        if now and not before and when - last > SWINGUP_DEADTIME:
            count += 1
            last = when
        before = now
    return count


def v3_result(traj, params, t_final):
    """
    Return {'uptime' (s), 'swingups', 'score'} of a v3 run: uptime / t_final.

    On the rows of its sim_swingup.csv (the measured states at the start of each step),
    as their leaderboard scores the file: their save_trajectory cuts the run to its
    commands' length, so the state after the last step is not a row.
    """
    t, x = traj.t, traj.x_meas
    up = uptime(t, x, params)
    return {'uptime': up, 'swingups': swingups(t, x, params), 'score': up / t_final}


def v3_entry_row(name, description, result, username='dpend_ros'):
    """Return (header, row) of a v3 leaderboard_entry.csv, in leaderboard.py's columns."""
    header = ['Controller', 'Short Controller Description', '#swingups', 'Uptime [s]',
              'RealAI Score', 'Username']
    row = [name, description, str(result['swingups']), str(round(result['uptime'], 3)),
           str(round(result['score'], 3)), username]
    return header, row


def entry_row(name, description, values, succeeded, result, username='dpend_ros',
              version='v2'):
    """Return (header, row) of leaderboard_entry.csv, in leaderboard.py's columns."""
    weights = V1_WEIGHTS if version == 'v1' else V2_WEIGHTS
    shown = [c for c in ENTRY_ORDER if weights[c] != 0.0]
    header = (['Controller', 'Short Controller Description', 'Swingup Success']
              + [HEADERS[c] for c in shown] + ['RealAI Score', 'Username'])
    digits = {'tau_smoothness': 3}
    row = ([name, description, f'{int(succeeded)}/1']
           + [str(round(values[c], digits.get(c, 2))) for c in shown]
           + [str(round(result, 3)), username])
    return header, row
