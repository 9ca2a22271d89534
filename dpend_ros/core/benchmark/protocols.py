"""
The RealAIGym simulation protocols as data, and their loop on this package's plant.

The dfki-ric-underactuated-lab double_pendulum project ranks swing-up controllers for
the acrobot and the pendubot on identified models of its robots (its leaderboard/
folders, and analysis/leaderboard.py for the criteria). This module holds their
simulation protocols as data (:data:`PROTOCOLS`) and runs a controller through one
(:func:`run_trial`) with this package's physics; :mod:`.scores` scores the trajectory
by the leaderboard's rules. Nothing here is their code: the numbers and rules are
theirs, with their source named.

Coordinates: a controller sees and commands this package's absolute angles (rad, rad/s)
and joint torques (N m). The trajectory, its CSV and the criteria are in the dfki
project's coordinates, pos2 and vel2 relative to link 1, so that its tools read our runs
and ours read theirs (:mod:`.trajectory`).

The loop is the dfki simulator's: at each control step of dt (s) the sensor measures, the
controller answers, the actuator applies, and one RK4 step of dt follows with the torque
held: the protocol's own RK4, on the joint state (q1, q2 relative, dq1, dq2) as theirs
steps it (:class:`~dpend_ros.core.model.physics.JointRK4`, the integrator rk4_joint).
The trajectory rows are the states at the start of each step, with the torque applied
over it, the measurement and the controller's command, as the dfki ``save_trajectory``
writes them (the final state is not a row).
"""

from dataclasses import dataclass, field
import math

from dpend_ros.core.benchmark import scores
from dpend_ros.core.benchmark.trajectory import Trajectory
from dpend_ros.core.model import physics, plant
from dpend_ros.core.simulation import hardware, knocks
from dpend_ros.core.simulation.commands import clamp
import numpy as np

ROBOTS = ('acrobot', 'pendubot')
VERSIONS = ('v1', 'v2', 'v3')
#: The protocols' integrator: their simulator's RK4 on the joint state.
INTEGRATOR = 'rk4_joint'


@dataclass(frozen=True)
class Disturbances:
    """
    Simulation v3's knocks (leaderboard/{robot}/simulation_v3/calculate_leaderboard_score.py).

    :param count: how many knocks a run has (n_disturbances)
    :param length: a knock's least duration (s) (reset_length)
    :param effort: the knock's torque limit on each joint (N m): the plant's, mpar_nolim
    :param pos_limit: |q| (rad) beyond which a knock starts at once; inf as published
    :param vel_limit: |dq| (rad/s) beyond which a knock starts at once; inf as published
    """

    count: int = 15
    length: float = knocks.LENGTH
    effort: float = knocks.EFFORT
    pos_limit: float = math.inf
    vel_limit: float = math.inf

    def draw(self, seed, t_final):
        """
        Return the run's (:class:`~.knocks.Knock` s, spare targets) drawn from ``seed``.

        The draws are GlobalPolicyTestingControllerV2's, in its order, from
        ``numpy.random.RandomState(seed)``: 10 count + 1 targets uniform in [-pi, pi) on
        (q1, q2), then the times, evenly spread at t_final / (count + 1) and jittered by
        up to 1 s each way. Theirs draws from numpy's global generator, unseeded (the
        seed in sim_parameters.py is commented out), so each of their runs differs; with
        ``numpy.random.seed(seed)`` before their controller is made (and no other draw
        between) theirs draws these same numbers.
        """
        generator = np.random.RandomState(seed)
        states = generator.uniform(0.0, 2 * np.pi, (10 * self.count + 1, 4))
        states -= np.pi
        gap = t_final / float(self.count + 1)
        times = np.linspace(gap, t_final - gap, self.count) + 2.0 * (
            generator.rand(self.count) - 0.5)
        targets = [(float(a), float(b)) for a, b in states[:, :2]]
        scheduled = [knocks.Knock(*targets[i], float(times[i])) for i in range(self.count)]
        return scheduled, targets[self.count:]

    def knocker(self, params, seed, t_final, dt):
        """Return the :class:`~.knocks.Knocker` of one run on plant ``params``, step dt (s)."""
        scheduled, spares = self.draw(seed, t_final)
        return knocks.Knocker(params, dt, scheduled, spares, effort=self.effort,
                              length=self.length, pos_limit=self.pos_limit,
                              vel_limit=self.vel_limit)


@dataclass(frozen=True)
class Protocol:
    """
    One leaderboard's simulation: the plant, the torque limits, the run and the score.

    :param design: a name of :data:`dpend_ros.core.model.plant.DESIGNS`
    :param robot: acrobot (elbow actuated) or pendubot (shoulder actuated)
    :param version: v1, v2 or v3, the score's formula
    :param dt: control period and RK4 step (s)
    :param t_final: the run's length (s)
    :param max_tau: torque limit of the actuated joint (N m); the other is 0
    :param integrator: the integrator of the run, a name of
        :data:`dpend_ros.core.model.physics.INTEGRATORS`: rk4_joint, the protocol's
        simulator's RK4 on the joint state; rk4 (on the canonical state) scores the same
        controller by other local errors
    :param pulses_on_passive: False, the protocol's rule: the plant multiplies the torques
        and the perturbation pulses by its actuation matrix B (dfki's plant.B, 0 on the
        passive joint), so a pulse on the passive joint does nothing; True applies every
        pulse to its joint, as a push would (not the published protocol)
    :param disturbances: v3's knocks, a :class:`Disturbances`; None for v1 and v2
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
    pulses_on_passive: bool = False
    integrator: str = INTEGRATOR
    #: v3's knocks (None for v1 and v2).
    disturbances: Disturbances = None

    def __post_init__(self):
        physics.check_integrator(self.integrator)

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

    def shortened(self, t_final):
        """Return this protocol over ``t_final`` s (s > 0): not a published board's run."""
        if not (isinstance(t_final, (int, float)) and math.isfinite(t_final)
                and t_final >= 10 * self.dt):
            raise ValueError(f'a run must be at least {10 * self.dt:g} s, got {t_final!r}')
        from dataclasses import replace
        return replace(self, t_final=float(t_final))


#: The simulation leaderboards (leaderboard/{robot}/simulation_v{1,2,3}/sim_parameters.py):
#: v1 on design A.0 model 2.0 (pendubot) and C.0 model 3.0 (acrobot), v2 on C.1 model 1.0.
PROTOCOLS = {
    ('v1', 'pendubot'): Protocol('design_A.0/model_2.0', 'pendubot', 'v1'),
    ('v1', 'acrobot'): Protocol('design_C.0/model_3.0', 'acrobot', 'v1'),
    ('v2', 'pendubot'): Protocol('design_C.1/model_1.0', 'pendubot', 'v2'),
    ('v2', 'acrobot'): Protocol('design_C.1/model_1.0', 'acrobot', 'v2'),
    # simulation_v3 (ICRA 2025): design C.1 model 1.1, 60 s, 15 knocks.
    ('v3', 'pendubot'): Protocol('design_C.1/model_1.1', 'pendubot', 'v3', t_final=60.0,
                                 disturbances=Disturbances()),
    ('v3', 'acrobot'): Protocol('design_C.1/model_1.1', 'acrobot', 'v3', t_final=60.0,
                                disturbances=Disturbances()),
}
#: The published v3 entries (real_ai_gym_leaderboard, ICRA_2025 simulation results).
PUBLISHED_V3 = {
    'pendubot': {'VIMPPI': 0.799, 'AR-EAPO': 0.759, 'AcadosMpc': 0.726},
    'acrobot': {'AR-EAPO': 0.658, 'VIMPPI': 0.648, 'AcadosMpc': 0.630},
}
#: The seed of a v3 run when none is given.
V3_SEED = 0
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


def protocol(version, robot):
    """Return the :class:`Protocol` of a simulation leaderboard; ValueError names the choices."""
    if (version, robot) not in PROTOCOLS:
        raise ValueError(f'no simulation leaderboard {version} for {robot!r}; there are '
                         f"{', '.join(VERSIONS)} for {', '.join(ROBOTS)}")
    return PROTOCOLS[(version, robot)]


def run_trial(controller, proto, sensor=None, actuator=None, params=None, start=None,
              seed=V3_SEED):
    """
    Run ``controller`` through protocol ``proto``; return its :class:`Trajectory`.

    :param controller: a :class:`~dpend_ros.core.simulation.controller.Controller`:
        ``torques(phi1, phi2, omega1, omega2) -> (tau1, tau2)`` on absolute angles (rad,
        rad/s) and N m
    :param sensor: a :class:`hardware.Sensor` (default: ideal)
    :param actuator: a :class:`hardware.Actuator` (default: ideal, the protocol's limits)
    :param params: the plant, when it differs from the protocol's (robustness)
    :param start: absolute (phi1, phi2, omega1, omega2); default hanging at rest
    :param seed: v3's knocks' seed (:meth:`Disturbances.draw`)

    In v3 the controller under test answers every step, its command clamped to the
    robot's limits; while a knock runs, the knock's torques drive the step instead (and
    are the row's command, as the protocol records its wrapper's output). Theirs does not
    call the controller under test during a knock; ours calls it at every step, as a ROS
    controller answers every joint_states: the same for a controller with no memory.
    """
    params = params or proto.params
    dt = proto.dt
    sensor = sensor or hardware.Sensor(period=dt)
    knocker = None
    if proto.disturbances is not None:
        knocker = proto.disturbances.knocker(proto.params, seed, proto.t_final, dt)
        limit = proto.disturbances.effort
        actuator = actuator or hardware.Actuator((limit, limit))
    actuator = actuator or hardware.Actuator(proto.limits)
    step = physics.make_forced_step(proto.integrator, params, dt)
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
        if knocker is not None:
            command = clamp(command, proto.limits).tau
            pushed = knocker.torques(hardware.to_joint(*seen))
            if pushed is not None:
                command = pushed
        u_con[i] = command
        # Clamped first, as the sim clamps each effort command before its actuator: the
        # two loops agree bit for bit (dfki's filters the raw command, which differs only
        # for a command beyond the limits with a torque response other than 1).
        applied = actuator.apply(clamp(command, actuator.limits).tau, t[i])
        u[i] = applied
        state, _work = step(state, *applied)
    omega = physics.momentum_to_omega(state, params)
    final = np.array(hardware.to_joint(state[0], state[1], *omega))
    traj = Trajectory(t, x, u, x_meas, u_con, final)
    if knocker is not None:
        traj.intervals = list(knocker.intervals)
    return traj


def run_scored(controller, proto, **kwargs):
    """
    Run ``controller`` through ``proto`` and score it by the leaderboard's rules.

    Returns (score, criteria, success, trajectory): :func:`run_trial` (``kwargs`` are its
    own), then :func:`dpend_ros.core.benchmark.scores.result`.
    """
    traj = run_trial(controller, proto, **kwargs)
    return (*scores.result(traj, proto.params, proto.t_final, proto.version), traj)
