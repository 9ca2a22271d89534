"""
An independent reference: RealAIGym simulation v3, transcribed from its published rules.

Written here from what the dfki-ric-underactuated-lab/double_pendulum project's
leaderboard/{robot}/simulation_v3/ (sim_parameters.py, calculate_leaderboard_score.py),
controller/global_policy_testing_controller.py (GlobalPolicyTestingControllerV2),
controller/pid/point_pid_controller.py (PointPIDController, modulo_angles off) and
analysis/leaderboard.py (get_uptime, get_number_of_swingups) state, on the plant of
test/unit/dfki_reference.py and the loop of test/realaigym_battery.py: numpy's global
generator seeded before the wrapper draws, their clock (t += dt), their PID with its
errors kept over the whole run, gravity compensation -B G on both joints, the
simulator's clamp to the plant's limits (6 N m on both joints, mpar_nolim). Nothing here
comes from dpend_ros.
"""

import numpy as np
import realaigym_battery


class GlobalPolicy:
    """GlobalPolicyTestingControllerV2 with PointPIDController, on the joint state."""

    def __init__(self, controller, plant, seed, n=15, t_max=60.0, reset_length=0.2,
                 dt=0.001, kp=10.0, ki=0.1, kd=1.0, pos_limit=np.inf, vel_limit=np.inf):
        np.random.seed(seed)
        self.controller, self.plant = controller, plant
        self.states = np.random.uniform(0.0, 2 * np.pi, (10 * n + 1, 4))
        self.states -= np.pi
        self.states.T[2:] *= 0.0
        avg = t_max / float(n + 1)
        self.times = np.linspace(avg, t_max - avg, n) + 2.0 * (np.random.rand(n) - 0.5)
        self.times = np.append(self.times, [np.inf], axis=0)
        self.reset_length, self.dt = reset_length, dt
        self.kp, self.ki, self.kd = kp, ki, kd
        self.pos_limit, self.vel_limit = pos_limit, vel_limit
        self.counter, self.timer, self.last_t, self.mode = 0, 0.0, 0.0, False
        self.goal = None
        self.errors1, self.errors2 = [], []
        self.violations = []
        self.intervals, self.start = [], None
        self.gravity = False

    def pid(self, x):
        e1 = self.goal[0] - x[0]
        e2 = self.goal[1] - x[1]
        self.errors1.append(e1)
        self.errors2.append(e2)
        p1, p2 = self.kp * e1, self.kp * e2
        i1 = self.ki * np.sum(np.asarray(self.errors1)) * self.dt
        i2 = self.ki * np.sum(np.asarray(self.errors2)) * self.dt
        if len(self.errors1) > 2:
            d1 = self.kd * (self.errors1[-1] - self.errors1[-2]) / self.dt
            d2 = self.kd * (self.errors2[-1] - self.errors2[-2]) / self.dt
        else:
            d1 = d2 = 0.0
        u1 = np.clip(p1 + i1 + d1, -6.0, 6.0)
        u2 = np.clip(p2 + i2 + d2, -6.0, 6.0)
        return np.asarray([u1, u2])

    def __call__(self, x, t):
        violation = bool(np.abs(x[0]) > self.pos_limit or np.abs(x[1]) > self.pos_limit
                         or np.abs(x[2]) > self.vel_limit or np.abs(x[3]) > self.vel_limit)
        self.violations.append(violation)
        if (violation or t >= self.times[self.counter]) and not self.mode:
            self.mode = True
            self.goal = self.states[self.counter]
            self.timer = 0.0
            self.start = t
            self.gravity = True
            if violation:
                self.times = np.insert(self.times, self.counter, [t])
                delay = t if self.counter == 0 else t - self.times[self.counter - 1]
                self.times[self.counter + 1:] += delay
            self.counter += 1
        if not np.any(self.violations[-10:]) and self.timer > self.reset_length \
                and self.mode:
            self.mode = False
            self.intervals.append([self.start, t])
            self.gravity = False
        if self.mode:
            u = self.pid(x)
            self.timer += t - self.last_t
        else:
            u = np.asarray(self.controller(x), dtype=float)
        self.last_t = t
        if self.gravity:
            u = u + -np.dot(np.eye(2), self.plant.gravity(x[:2]))
        return u


def run(plant, policy, t_final=60.0, dt=0.002, steps=None):
    """
    Their simulate loop (t += dt while t < t_final) with the plant's 6 N m limits.

    ``steps`` stops it after that many steps instead: their loop takes one step more
    than t_final / dt for some t_final (4 s, 5 s; not 10 s, 12 s or 60 s).
    """
    x = np.zeros(4)
    t = 0.0
    t_values, x_values, u_values = [t], [x.copy()], []

    while (t < t_final) if steps is None else (len(u_values) < steps):
        u = policy(x.copy(), t)
        x = realaigym_battery.rk4_step(plant, x, np.clip(u, -6.0, 6.0), dt)
        t += dt
        t_values.append(t)
        x_values.append(x.copy())
        u_values.append(u)
    return np.array(t_values), np.array(x_values), np.array(u_values)


def assert_same_run(states, commands, intervals, result, policy, run_, lengths, tols):
    """
    Check a run of ours against theirs: (t, x, u) of :func:`run` and its ``policy``.

    :param states: our states, the final one's too (N + 1, 4); ``commands`` (N, 2)
    :param intervals: our knocks' (start, end); ``result`` our uptime and swing-ups
    :param lengths: (l1, l2) in m; ``tols``: (states, commands, uptime)
    """
    t, x, u = run_
    assert np.max(np.abs(np.asarray(states) - x)) < tols[0]
    assert np.max(np.abs(np.asarray(commands) - u)) < tols[1]
    assert np.allclose(intervals, policy.intervals, atol=1e-9)
    rows_t, rows_x = csv_rows(t, x, u)  # their CSV: cut to the commands' length
    assert abs(result['uptime'] - uptime(rows_t, rows_x, *lengths)) < tols[2]
    assert result['swingups'] == swingups(rows_t, rows_x, *lengths)


def csv_rows(t, x, u):
    """Return the (T, X_meas) their save_trajectory keeps: cut to the shortest, U's."""
    n = min(len(t), len(x), len(u))
    return np.asarray(t)[:n], np.asarray(x)[:n]


def uptime(t, x, l1, l2, height=0.9):
    """get_uptime, method height: the sum of diff(T, prepend 0) over the states up."""
    y = -l1 * np.cos(x[:, 0]) - l2 * np.cos(x[:, 0] + x[:, 1])
    dt = np.diff(t, prepend=0.0)
    return np.sum(dt[np.where(y > height * (l1 + l2), True, False)])


def swingups(t, x, l1, l2, height=0.9, deadtime=1.0):
    """get_number_of_swingups, method height."""
    last_up, last_step_up, n = -deadtime, False, 0
    for i in range(len(t)):
        y = -l1 * np.cos(x[i, 0]) - l2 * np.cos(x[i, 0] + x[i, 1])
        up = y > height * (l1 + l2)
        if up and not last_step_up and (t[i] - last_up) > deadtime:
            n += 1
            last_up = t[i]
        last_step_up = up
    return n


def plant_of(params):
    """Their plant for a dpend_ros physics.Params (its values)."""
    return realaigym_battery.plant_of(params)


class Damper:
    """dpend_ros's side, with no memory: -0.1 omega on the actuated joint (within 6 N m)."""

    def __init__(self, robot):
        self.joint = 0 if robot == 'pendubot' else 1

    def torques(self, phi1, phi2, omega1, omega2):
        tau = [0.0, 0.0]
        tau[self.joint] = -0.1 * (omega1, omega2 - omega1)[self.joint]
        return tuple(tau)

    def reset(self):
        pass


def theirs_controller(robot):
    """Their side: the same law on their joint state."""
    joint = 0 if robot == 'pendubot' else 1

    def answer(x):
        tau = [0.0, 0.0]
        tau[joint] = -0.1 * x[2 + joint]
        return tau
    return answer
