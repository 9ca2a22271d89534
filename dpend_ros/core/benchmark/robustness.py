"""
The RealAIGym robustness batteries: their cases, each run's models, success and scores.

leaderboard/{robot}/robustness_v{1,2}/benchmark_controller.py and analysis/benchmark.py,
benchmark_scores.py: a controller designed on the nominal plant (the simulation
protocol's of the same version) runs on varied plants, noisy or delayed sensors, noisy
or slow motors and, in v2, random perturbations. In v2 a run succeeds when its final
true state is within EPSILON of the upright; in v1 when any of its true states comes
within EPSILON_V1 (benchmark.py's check_only_final_state False): one rule,
:data:`SUCCESS`. Each criterion scores its fraction of successes (for the noisy ones, of
the points whose repetitions succeed more than half the time), and the score is their
mean (v1: five criteria, 0.2 each).

Units: rad, rad/s, N m, s; joint states (q1, q2, dq1, dq2) with q2 relative.
"""

from dataclasses import dataclass, replace
import math

from dpend_ros.core.benchmark.protocols import run_trial
from dpend_ros.core.simulation import hardware
import numpy as np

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
#: The robustness batteries (v3 is a simulation board only).
VERSIONS = ('v1', 'v2')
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
#: The other criteria but the perturbations: what is varied, over which closed range
#: (benchmark_controller.py's linspaces): sigmas in rad/s and N m, k, a delay in s.
RANGES = {
    'measurement_noise': ('velocity noise sigma', 0.0, 0.5),
    'u_noise': ('torque noise sigma', 0.0, 1.1),
    'u_responsiveness': ('torque response k', 0.1, 2.0),
    'delay': ('delay s', 0.0, 0.04),
}
#: The criteria whose points are repeated, each repetition with its own noise.
NOISY = ('measurement_noise', 'u_noise')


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
    for criterion in ('measurement_noise', 'u_noise', 'u_responsiveness', 'delay'):
        name, low, high = RANGES[criterion]
        for value in np.linspace(low, high, points):
            for rep in range(repetitions if criterion in NOISY else 1):
                add(criterion, name, value, rep)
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


@dataclass(frozen=True)
class SuccessRule:
    """
    When a robustness run succeeds: the one rule of both versions, as data.

    :param epsilon: the tolerance of :func:`near_upright` (rad, rad, rad/s, rad/s)
    :param any_state: True (v1): any true state of the run within ``epsilon``, the final
        one included; False (v2): the final state
    """

    epsilon: tuple
    any_state: bool

    def reached(self, x):
        """
        Return, for the joint states x (N, 4) of one step or one run, which count.

        All False for a final-state rule: only :meth:`decide` looks at the final state.
        """
        x = np.asarray(x, dtype=float)
        if not self.any_state:
            return np.zeros(x.shape[:-1], dtype=bool)
        with np.errstate(invalid='ignore'):  # a run that left the finite numbers
            return near_upright(x, self.epsilon)

    def decide(self, reached, x_final):
        """
        Return a run's success: False when its final state is not finite.

        :param reached: whether :meth:`reached` held at some state of the run
        :param x_final: the true joint state at t_final
        """
        if not np.all(np.isfinite(x_final)):
            return False
        return bool(reached) or bool(near_upright(x_final, self.epsilon))


#: The success rule of each battery version (benchmark.py's check_only_final_state).
SUCCESS = {'v1': SuccessRule(EPSILON_V1, any_state=True),
           'v2': SuccessRule(EPSILON, any_state=False)}


def trial_success(traj, version):
    """Return a robustness run's success by the rule of ``version`` (v1 or v2)."""
    rule = SUCCESS[version]
    return rule.decide(rule.reached(traj.x).any(), traj.x_final)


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
    given the same models and ``noise_seed`` makes the same draws. The pulses are drawn
    on both joints, as dfki's benchmark draws them; by the protocol's rule (its plant's B)
    those on the passive joint do nothing, so they are left out, unless
    ``proto.pulses_on_passive``.

    :raises ValueError: when the varied plant is no body (its mass matrix not positive
        definite)
    """
    v = variation(case, Variation(proto.params), proto.limits, proto.t_final,
                  proto.pulses_on_passive)
    sensor = hardware.episode_sensor(v.measurement_noise, v.measurement_delay, proto.dt,
                                     case.seed, 0)
    actuator = hardware.episode_actuator(proto.limits, v.torque_response, v.torque_noise,
                                         v.perturbations, case.seed, 0)
    return v.params, sensor, actuator


@dataclass(frozen=True)
class Variation:
    """
    The plant and hardware of one run, as values: a nominal one, or a case's.

    :param params: physics.Params of the plant
    :param measurement_noise: sigmas on (q1, q2, dq1, dq2), rad and rad/s
    :param measurement_delay: s
    :param torque_response: the motor's first-order k
    :param torque_noise: sigmas on (tau1, tau2), N m
    :param perturbations: :class:`dpend_ros.core.simulation.hardware.Pulse` s
    """

    params: object
    measurement_noise: tuple = (0.0, 0.0, 0.0, 0.0)
    measurement_delay: float = 0.0
    torque_response: float = 1.0
    torque_noise: tuple = (0.0, 0.0)
    perturbations: tuple = ()


def variation(case, nominal, limits, t_final, pulses_on_passive=False):
    """
    Return the :class:`Variation` of one :class:`Case`: ``nominal`` with its criterion's change.

    The pulses are drawn on both joints, as dfki's benchmark draws them, from the case's
    seed over ``t_final`` s; those on a joint whose limit is 0 are left out unless
    ``pulses_on_passive``.

    :raises ValueError: when a varied plant is no body
    """
    if case.criterion == 'model':
        return replace(nominal, params=varied_plant(nominal.params, case.name, case.value))
    if case.criterion == 'measurement_noise':
        return replace(nominal, measurement_noise=(0.0, 0.0, case.value, case.value))
    if case.criterion == 'u_noise':
        return replace(nominal, torque_noise=(case.value, case.value))
    if case.criterion == 'u_responsiveness':
        return replace(nominal, torque_response=case.value)
    if case.criterion == 'delay':
        return replace(nominal, measurement_delay=case.value)
    if case.criterion == 'perturbation':
        pulses = random_pulses(np.random.default_rng(case.seed), t_final)
        return replace(nominal, perturbations=tuple(
            p for p in pulses if pulses_on_passive or limits[p.joint] != 0.0))
    return nominal


def draw_case(rng, params, criteria, seed):
    """
    Return a :class:`Case` drawn over the battery's ranges (domain randomisation).

    One of ``criteria`` (names of :data:`ROBUSTNESS`), each as likely as the nominal
    plant (criterion 'nominal'); its value uniform over the battery's range: a model
    parameter of :data:`MODEL_VARIATIONS` between its extreme values, a sigma, k or delay
    within :data:`RANGES`, a perturbation run of its own. ``seed`` seeds its noise or
    pulses.

    :param rng: a numpy Generator, the only source of the draws
    :param params: the nominal plant (physics.Params), which the model ranges scale with
    """
    choice = int(rng.integers(len(criteria) + 1))
    if choice == len(criteria):
        return Case('nominal', 'nominal', 0.0, 0, seed)
    criterion = criteria[choice]
    if criterion == 'model':
        name = MODEL_VARIATIONS[int(rng.integers(len(MODEL_VARIATIONS)))]
        low, high = model_values(params, name, 2)
        return Case(criterion, name, float(rng.uniform(low, high)), 0, seed)
    if criterion == 'perturbation':
        return Case(criterion, 'perturbation run', 0.0, 0, seed)
    name, low, high = RANGES[criterion]
    return Case(criterion, name, float(rng.uniform(low, high)), 0, seed)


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
            passed = [np.mean(s) > 0.5 if criterion in NOISY else all(s)
                      for s in points.values()]
            scores[criterion] = float(np.mean(passed))
    overall = float(np.mean(list(scores.values()))) if scores else 0.0
    return scores, overall
