"""
The RealAIGym leaderboards' protocols, run on this package's plant, and their scores.

The dfki-ric-underactuated-lab double_pendulum project ranks swing-up controllers for
the acrobot and the pendubot on identified models of its robots (its leaderboard/
folders, and analysis/leaderboard.py for the criteria). This module holds their
simulation protocols as data (:data:`PROTOCOLS`), runs a controller through one
(:func:`run_trial`) with this package's physics, and scores the trajectory by the
leaderboard's rules (:func:`criteria`, :func:`score`). Nothing here is their code: the
numbers and rules are theirs, with their source named.

Coordinates: a controller sees and commands this package's absolute angles (rad, rad/s)
and joint torques (N m). The trajectory, its CSV and the criteria are in the dfki
project's coordinates, pos2 and vel2 relative to link 1, so that its tools read our runs
and ours read theirs (:data:`TRAJECTORY_COLUMNS`).

The loop is the dfki simulator's: at each control step of dt (s) the sensor measures, the
controller answers, the actuator applies, and one RK4 step of dt follows with the torque
held. The trajectory rows are the states at the start of each step, with the torque
applied over it, the measurement and the controller's command, as the dfki
``save_trajectory`` writes them (the final state is not a row).
"""

from dataclasses import dataclass, field, replace
import math

from dpend_ros.core import hardware, physics, plant, swingup
from dpend_ros.core.commands import clamp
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
#: The dfki trajectory CSV's columns (utils/csv_trajectory.py's save_trajectory).
TRAJECTORY_COLUMNS = ('time', 'pos1', 'pos2', 'vel1', 'vel2', 'tau1', 'tau2', 'pos_meas1',
                      'pos_meas2', 'vel_meas1', 'vel_meas2', 'tau_con1', 'tau_con2')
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
ROBOTS = ('acrobot', 'pendubot')
VERSIONS = ('v1', 'v2')


@dataclass(frozen=True)
class Protocol:
    """
    One leaderboard's simulation: the plant, the torque limits, the run and the score.

    :param design: a name of :data:`dpend_ros.core.plant.DESIGNS`
    :param robot: acrobot (elbow actuated) or pendubot (shoulder actuated)
    :param version: v1 or v2, the score's formula
    :param dt: control period and RK4 step (s)
    :param t_final: the run's length (s)
    :param max_tau: torque limit of the actuated joint (N m); the other is 0
    """

    design: str
    robot: str
    version: str
    dt: float = 0.002
    t_final: float = 10.0
    max_tau: float = 6.0
    #: The leaderboards take the identified design less its motor inertia and losses.
    overrides: dict = field(default_factory=lambda: {'Ir': 0.0, 'b1': 0.0, 'b2': 0.0,
                                                     'cf1': 0.0, 'cf2': 0.0})

    @property
    def params(self):
        """Return the plant as :class:`physics.Params`."""
        return plant.load_params(self.design, **self.overrides)

    @property
    def limits(self):
        """Return the torque limits in N m: 0 on the passive joint."""
        return (0.0, self.max_tau) if self.robot == 'acrobot' else (self.max_tau, 0.0)

    @property
    def steps(self):
        """Return the number of control steps of a run."""
        return round(self.t_final / self.dt)

    @property
    def weights(self):
        """Return the score's weights."""
        return V1_WEIGHTS if self.version == 'v1' else V2_WEIGHTS

    @property
    def norms(self):
        """Return the score's norms."""
        return V1_NORMS if self.version == 'v1' else V2_NORMS


#: The simulation leaderboards (leaderboard/{robot}/simulation_v{1,2}/sim_parameters.py):
#: v1 on design A.0 model 2.0 (pendubot) and C.0 model 3.0 (acrobot), v2 on C.1 model 1.0.
PROTOCOLS = {
    ('v1', 'pendubot'): Protocol('design_A.0/model_2.0', 'pendubot', 'v1'),
    ('v1', 'acrobot'): Protocol('design_C.0/model_3.0', 'acrobot', 'v1'),
    ('v2', 'pendubot'): Protocol('design_C.1/model_1.0', 'pendubot', 'v2'),
    ('v2', 'acrobot'): Protocol('design_C.1/model_1.0', 'acrobot', 'v2'),
}

#: The published simulation scores to compare with (real_ai_gym_leaderboard), v2.
PUBLISHED_V2 = {
    'pendubot': {'TVLQR': 0.526, 'History SAC': 0.682},
    'acrobot': {'TVLQR': 0.504, 'History SAC': 0.655},
}
#: The published robustness v2 scores to compare with: TVLQR and the best entries.
PUBLISHED_ROBUSTNESS_V2 = {
    'pendubot': {'TVLQR': 0.767, 'AR-EAPO': 0.913},
    'acrobot': {'TVLQR': 0.607, 'History SAC': 0.751},
}

#: The shipped swing-up's gains on each leaderboard's plant (6 N m on one joint): the
#: best of bench/bench_leaderboard.py's grid, by (version, robot).
SWINGUP_GAINS = {
    ('v1', 'pendubot'): swingup.Gains(energy_gain=2.0, catch_cost=1e3, start_torque=2.0,
                                      smoothing=0.05),
    ('v1', 'acrobot'): swingup.Gains(energy_gain=0.5, catch_cost=1e3, start_torque=0.5,
                                     elbow_stiffness=0.0),
    ('v2', 'pendubot'): swingup.Gains(energy_gain=0.5, catch_cost=1e3, start_torque=2.0,
                                      lqr_r=10.0, smoothing=0.2),
    ('v2', 'acrobot'): swingup.Gains(energy_gain=0.5, catch_cost=1e3, start_torque=0.5,
                                     elbow_stiffness=0.0, lqr_r=10.0, smoothing=0.05),
}


@dataclass(frozen=True)
class TvlqrSpec:
    """
    The trajectory-optimised swing-up on one leaderboard (:mod:`dpend_ros.core.tvlqr`).

    :param duration: the plan's length (s), from hanging to the upright
    :param weights: the plan's cost weights (torque, joint speed, torque change)
    :param catch_cost: after the plan, the upright LQR's cost-to-go below which it
        balances (above, the energy pumping swings up again): the swing-up's gains
        otherwise
    :param lqr_r: the upright LQR's torque weight
    """

    duration: float = 2.0
    weights: tuple = (1.0, 1.0, 30.0)
    catch_cost: float = 1e6
    lqr_r: float = 10.0

    def gains(self, version, robot):
        """Return the upright controller's gains: the swing-up's, with this catch."""
        return replace(SWINGUP_GAINS[(version, robot)], catch_cost=self.catch_cost,
                       lqr_r=self.lqr_r)


#: The TVLQR swing-up on each leaderboard's plant, by (version, robot): a 2 s plan (of
#: 1.4 to 3 s, tried by hand on simulation v2, 2 s scored best) and the catch of
#: bench/bench_leaderboard.py's grid, the best for robustness v2 (the simulation score
#: does not depend on it); the acrobot's upright LQR weighs its torque 30 (of 0.3 to
#: 1000, tried by hand on robustness v2).
TVLQR_SPECS = {
    ('v1', 'pendubot'): TvlqrSpec(),
    ('v1', 'acrobot'): TvlqrSpec(),
    ('v2', 'pendubot'): TvlqrSpec(),
    ('v2', 'acrobot'): TvlqrSpec(catch_cost=1e7, lqr_r=30.0),
}


def protocol(version, robot):
    """Return the :class:`Protocol` of a simulation leaderboard; ValueError names the choices."""
    if (version, robot) not in PROTOCOLS:
        raise ValueError(f'no simulation leaderboard {version} for {robot!r}; there are '
                         f"{', '.join(VERSIONS)} for {', '.join(ROBOTS)}")
    return PROTOCOLS[(version, robot)]


@dataclass
class Trajectory:
    """
    A run in the dfki project's coordinates: arrays of shape (N,), (N, 4) and (N, 2).

    ``x`` the true states and ``x_meas`` the measured ones, (q1, q2, dq1, dq2) in rad and
    rad/s with q2 relative; ``u`` the torques applied over each step and ``u_con`` the
    controller's, N m; ``t`` the times (s).
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    x_meas: np.ndarray
    u_con: np.ndarray
    #: The true state after the last step, at t_final (not a row of the CSV).
    x_final: np.ndarray = None

    def rows(self):
        """Return the (N, 13) array of :data:`TRAJECTORY_COLUMNS`."""
        return np.column_stack([self.t, self.x, self.u, self.x_meas, self.u_con])

    def save(self, path):
        """Write the dfki trajectory CSV (full precision, their header, no comment mark)."""
        np.savetxt(path, self.rows(), delimiter=',', header=','.join(TRAJECTORY_COLUMNS),
                   comments='', fmt='%.17g')

    @classmethod
    def load(cls, path):
        """
        Read a dfki trajectory CSV, ours or theirs: the columns are found by name.

        :raises ValueError: naming the file and the missing columns
        """
        with open(path, encoding='utf-8') as f:
            header = f.readline().strip().lstrip('#').strip().split(',')
        missing = [c for c in TRAJECTORY_COLUMNS if c not in header]
        if missing:
            raise ValueError(f"{path} lacks the column(s) {', '.join(missing)} of a dfki "
                             'trajectory CSV')
        data = np.loadtxt(path, delimiter=',', skiprows=1, ndmin=2)
        col = {name: data[:, header.index(name)] for name in TRAJECTORY_COLUMNS}

        def stack(*names):
            return np.column_stack([col[n] for n in names])
        return cls(col['time'], stack('pos1', 'pos2', 'vel1', 'vel2'), stack('tau1', 'tau2'),
                   stack('pos_meas1', 'pos_meas2', 'vel_meas1', 'vel_meas2'),
                   stack('tau_con1', 'tau_con2'))


def run_trial(controller, proto, sensor=None, actuator=None, params=None, start=None):
    """
    Run ``controller`` through protocol ``proto``; return its :class:`Trajectory`.

    :param controller: anything with ``torques(phi1, phi2, omega1, omega2) -> (tau1,
        tau2)`` on absolute angles (rad, rad/s) and N m, as the shipped swing-up
        controller (:class:`dpend_ros.core.swingup.Controller`)
    :param sensor: a :class:`hardware.Sensor` (default: ideal)
    :param actuator: a :class:`hardware.Actuator` (default: ideal, the protocol's limits)
    :param params: the plant, when it differs from the protocol's (robustness)
    :param start: absolute (phi1, phi2, omega1, omega2); default hanging at rest
    """
    params = params or proto.params
    dt = proto.dt
    sensor = sensor or hardware.Sensor(period=dt)
    actuator = actuator or hardware.Actuator(proto.limits)
    step = physics.make_forced_step('rk4', params, dt)
    state = physics.state_from_omega(*(start or (0.0, 0.0, 0.0, 0.0)), params)
    n = proto.steps
    t = np.arange(n) * dt
    x = np.empty((n, 4))
    x_meas = np.empty((n, 4))
    u = np.empty((n, 2))
    u_con = np.empty((n, 2))
    for i in range(n):
        omega = physics.momentum_to_omega(state, params)
        x[i] = hardware.to_joint(state[0], state[1], *omega)
        seen = sensor.measure(state[0], state[1], *omega)
        x_meas[i] = hardware.to_joint(*seen)
        command = controller.torques(*seen)
        u_con[i] = command
        # Clamped first, as the sim clamps each effort command before its actuator: the
        # two loops agree bit for bit (dfki's filters the raw command, which differs only
        # for a command beyond the limits with a torque response other than 1).
        applied = actuator.apply(clamp(command, actuator.limits).tau, t[i])
        u[i] = applied
        state, _work = step(state, *applied)
    omega = physics.momentum_to_omega(state, params)
    final = np.array(hardware.to_joint(state[0], state[1], *omega))
    return Trajectory(t, x, u, x_meas, u_con, final)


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


# The robustness leaderboards ----------------------------------------------------------
#
# leaderboard/{robot}/robustness_v{1,2}/benchmark_controller.py and analysis/benchmark.py,
# benchmark_scores.py: a controller designed on the nominal plant (the simulation
# protocol's of the same version) runs on varied plants, noisy or delayed sensors, noisy
# or slow motors and, in v2, random perturbations. In v2 a run succeeds when its final
# true state is within EPSILON of the upright; in v1 when any of its true states comes
# within EPSILON_V1 (benchmark.py's check_only_final_state False). Each criterion scores
# its fraction of successes (for the noisy ones, of the points whose repetitions succeed
# more than half the time), and the score is their mean (v1: five criteria, 0.2 each).

#: Points per criterion, and repetitions of each noisy point.
POINTS = 21
REPETITIONS = 10
#: Runs of random perturbations.
PERTURBATION_RUNS = 50
#: The final state's tolerance: |q1 - pi|, |q2| (wrapped) in rad, |dq1|, |dq2| in rad/s.
EPSILON = (0.35, 0.35, 1.0, 1.0)
#: v1's tolerance, which any state of the run may meet.
EPSILON_V1 = (0.1, 0.1, 0.5, 0.5)
#: The criteria in leaderboard order, with their CSV headers.
ROBUSTNESS = ('model', 'measurement_noise', 'u_noise', 'u_responsiveness', 'delay',
              'perturbation')
ROBUSTNESS_HEADERS = {
    'model': 'Model [%]', 'measurement_noise': 'Velocity Noise [%]',
    'u_noise': 'Torque Noise [%]', 'u_responsiveness': 'Torque Response [%]',
    'delay': 'Time Delay [%]', 'perturbation': 'Perturbations [%]',
}


def robustness_criteria(version):
    """Return the criteria of the robustness battery ``version``: v1 has no perturbations."""
    return ROBUSTNESS if version == 'v2' else ROBUSTNESS[:-1]


#: The model parameters varied one at a time, and how (benchmark_controller.py's lists).
MODEL_VARIATIONS = ('Ir', 'm1r1', 'I1', 'b1', 'cf1', 'm2r2', 'm2', 'I2', 'b2', 'cf2')


@dataclass(frozen=True)
class Case:
    """
    One run of a robustness battery.

    :param criterion: one of :data:`ROBUSTNESS`
    :param name: what is varied (a model parameter, or the criterion's name)
    :param value: its value (a parameter's, a sigma, k, a delay in s, a run's index)
    :param repetition: the repetition of a noisy point, else 0
    :param seed: the seed of this run's noise or perturbations
    """

    criterion: str
    name: str
    value: float
    repetition: int
    seed: int


def relative_values(x0, points):
    """Return ``points`` values from 0.75 x0 to 1.25 x0 (dfki's get_par_list; 0 to 1.25 at 0)."""
    return np.linspace(0.75, 1.25, points) * x0 if x0 != 0 else np.linspace(0, 1.25, points)


def model_values(params, name, points):
    """Return the values a model variation takes (SI units)."""
    if name == 'Ir':
        return np.linspace(0.0, 1e-4, points)
    if name in ('b1', 'b2'):
        return np.linspace(-0.1, 0.1, points)
    if name in ('cf1', 'cf2'):
        return np.linspace(-0.2, 0.2, points)
    nominal = {'m1r1': params.m1 * params.com1, 'm2r2': params.m2 * params.com2,
               'I1': params.inertia1, 'I2': params.inertia2, 'm2': params.m2}[name]
    return relative_values(nominal, points)


def varied_plant(params, name, value):
    """Return ``params`` with one model variation; ValueError when it is no body."""
    explicit = replace(params, r1=params.com1, r2=params.com2, I1=params.inertia1,
                       I2=params.inertia2)
    if name == 'm1r1':
        return replace(explicit, r1=value / params.m1)
    if name == 'm2r2':
        return replace(explicit, r2=value / params.m2)
    return replace(explicit, **{name: float(value)})


def robustness_cases(proto, points=POINTS, repetitions=REPETITIONS,
                     perturbation_runs=PERTURBATION_RUNS, seed=0):
    """Return the list of :class:`Case` of the battery of ``proto.version``, each seeded."""
    cases = []

    def add(criterion, name, value, repetition=0):
        cases.append(Case(criterion, name, float(value), repetition, seed + len(cases)))
    for name in MODEL_VARIATIONS:
        for value in model_values(proto.params, name, points):
            add('model', name, value)
    for sigma in np.linspace(0.0, 0.5, points):
        for rep in range(repetitions):
            add('measurement_noise', 'velocity noise sigma', sigma, rep)
    for sigma in np.linspace(0.0, 1.1, points):
        for rep in range(repetitions):
            add('u_noise', 'torque noise sigma', sigma, rep)
    for k in np.linspace(0.1, 2.0, points):
        add('u_responsiveness', 'torque response k', k)
    for delay in np.linspace(0.0, 0.04, points):
        add('delay', 'delay s', delay)
    if 'perturbation' in robustness_criteria(proto.version):
        for run in range(perturbation_runs):
            add('perturbation', 'perturbation run', run)
    return cases


def random_pulses(rng, t_final=10.0, per_joint=3, min_gap=1.0, width=(0.05, 0.1),
                  amplitude=(0.5, 5.0)):
    """
    Return random perturbation pulses as the dfki benchmark draws them.

    2 per_joint pulse times, each at least ``min_gap`` (s) after the one before with a
    random wiggle, shuffled between the joints; widths (s) and |amplitudes| (N m)
    uniform in their ranges, with a random sign.
    """
    n = 2 * per_joint
    room = (t_final - (n + 1) * min_gap) / n
    times = []
    for _ in range(n):
        times.append((times[-1] if times else 0.0) + min_gap + rng.random() * room)
    rng.shuffle(times)
    pulses = []
    for k, time_ in enumerate(times):
        joint = k // per_joint
        sigma = width[0] + rng.random() * (width[1] - width[0])
        size = rng.uniform(-(amplitude[1] - amplitude[0]), amplitude[1] - amplitude[0])
        size += amplitude[0] * np.sign(size)
        pulses.append(hardware.Pulse(float(time_), float(sigma), float(size), joint))
    return tuple(pulses)


def near_upright(x, epsilon=EPSILON):
    """Return, for joint states x (N, 4) or (4,), whether each is within ``epsilon``."""
    x = np.asarray(x, dtype=float)
    q1 = x[..., 0] % (2.0 * math.pi)
    q2 = (x[..., 1] + math.pi) % (2.0 * math.pi) - math.pi
    return ((np.abs(q1 - math.pi) < epsilon[0]) & (np.abs(q2) < epsilon[1])
            & (np.abs(x[..., 2]) < epsilon[2]) & (np.abs(x[..., 3]) < epsilon[3]))


def final_success(x_final):
    """Return True when the final joint state is within :data:`EPSILON` of the upright."""
    return bool(near_upright(x_final))


def trial_success(traj, version):
    """Return a robustness run's success by the rule of ``version`` (v1 or v2)."""
    if not np.all(np.isfinite(traj.x_final)):
        return False
    if version == 'v1':
        with np.errstate(invalid='ignore'):  # a run that left the finite numbers
            return bool(near_upright(traj.x, EPSILON_V1).any()
                        or near_upright(traj.x_final, EPSILON_V1))
    return final_success(traj.x_final)


@dataclass(frozen=True)
class CaseResult:
    """
    The outcome of one :class:`Case`.

    :param success: by the rule of its battery's version
    :param final: the true joint state (q1, q2, dq1, dq2) at t_final, rad and rad/s with q2
        relative; NaN for a run that did not finish (no body, or left the finite numbers)
    """

    success: bool
    final: tuple = (math.nan,) * 4

    def __bool__(self):
        return self.success


def case_models(proto, case):
    """
    Return the plant, sensor and actuator of one :class:`Case`, as its run has them.

    The sensor and actuator are episode 0's of seed ``case.seed``
    (:func:`hardware.episode_sensor` and :func:`hardware.episode_actuator`): a dpend_sim
    given the same models and ``noise_seed`` makes the same draws.

    :raises ValueError: when the varied plant is no body (its mass matrix not positive
        definite)
    """
    params, dt, limits = proto.params, proto.dt, proto.limits
    noise, delay = (0.0, 0.0, 0.0, 0.0), 0.0
    response, torque_noise, pulses = 1.0, (0.0, 0.0), ()
    if case.criterion == 'model':
        params = varied_plant(params, case.name, case.value)
    elif case.criterion == 'measurement_noise':
        noise = (0.0, 0.0, case.value, case.value)
    elif case.criterion == 'u_noise':
        torque_noise = (case.value, case.value)
    elif case.criterion == 'u_responsiveness':
        response = case.value
    elif case.criterion == 'delay':
        delay = case.value
    elif case.criterion == 'perturbation':
        pulses = random_pulses(np.random.default_rng(case.seed), proto.t_final)
    sensor = hardware.episode_sensor(noise, delay, dt, case.seed, 0)
    actuator = hardware.episode_actuator(limits, response, torque_noise, pulses, case.seed, 0)
    return params, sensor, actuator


def run_case(make_controller, proto, case):
    """
    Run one :class:`Case` with a controller made by ``make_controller(proto)``.

    Returns its :class:`CaseResult` (true when it succeeded). A varied plant that is no
    body fails, as would its simulation.
    """
    try:
        params, sensor, actuator = case_models(proto, case)
    except ValueError:
        return CaseResult(False)
    try:
        # A plant that runs away overflows on its way out: its failure is the result.
        with np.errstate(over='ignore', invalid='ignore'):
            traj = run_trial(make_controller(proto), proto, sensor, actuator, params)
    except (ArithmeticError, ValueError):
        return CaseResult(False)  # the run left the finite numbers
    return CaseResult(trial_success(traj, proto.version),
                      tuple(float(v) for v in traj.x_final))


def robustness_scores(results):
    """
    Return ``{criterion: score}`` and the overall score of ``{case: success}``.

    A success is a bool or a :class:`CaseResult`.

    A noisy point passes when its repetitions succeed more than half the time. Only the
    criteria with results count (an interrupted battery scores what it did).
    """
    scores = {}
    for criterion in ROBUSTNESS:
        points = {}
        for case, succeeded in results.items():
            if case.criterion == criterion:
                points.setdefault((case.name, case.value), []).append(bool(succeeded))
        if points:
            passed = [np.mean(s) > 0.5 if criterion in ('measurement_noise', 'u_noise')
                      else all(s) for s in points.values()]
            scores[criterion] = float(np.mean(passed))
    overall = float(np.mean(list(scores.values()))) if scores else 0.0
    return scores, overall
