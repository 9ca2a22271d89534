"""core.benchmark.robustness: the batteries' cases, models, success rule and scores."""

import dataclasses
import math

from dpend_ros.core import entries
from dpend_ros.core.benchmark import protocols, robustness, trajectory
from dpend_ros.core.control import swingup
from dpend_ros.core.simulation import hardware
import numpy as np
import pytest


def controller(proto):
    return swingup.Controller(proto.params, proto.robot, proto.dt, proto.limits,
                              entries.SWINGUP_GAINS[(proto.version, proto.robot)])


def test_the_robustness_battery_is_the_leaderboards():
    proto = protocols.protocol('v2', 'pendubot')
    cases = robustness.robustness_cases(proto)
    counts = {}
    for case in cases:
        counts[case.criterion] = counts.get(case.criterion, 0) + 1
    # 10 model parameters x 21 values; 21 sigmas x 10 repetitions twice; 21 k; 21 delays;
    # 50 perturbation runs (benchmark_controller.py's).
    assert counts == {'model': 210, 'measurement_noise': 210, 'u_noise': 210,
                      'u_responsiveness': 21, 'delay': 21, 'perturbation': 50}
    assert len({case.seed for case in cases}) == len(cases)
    m1r1 = [c.value for c in cases if c.name == 'm1r1']
    params = proto.params
    assert m1r1[0] == pytest.approx(0.75 * params.m1 * params.r1)
    assert m1r1[-1] == pytest.approx(1.25 * params.m1 * params.r1)
    varied = robustness.varied_plant(params, 'm1r1', m1r1[0])
    assert varied.r1 == pytest.approx(0.75 * params.r1) and varied.m1 == params.m1
    assert [c.value for c in cases if c.name == 'b1'][0] == -0.1
    assert [c.value for c in cases if c.criterion == 'u_responsiveness'][-1] == 2.0


def test_random_pulses_follow_the_dfki_draw():
    rng = np.random.default_rng(4)
    for _ in range(50):
        pulses = robustness.random_pulses(rng)
        times = sorted(p.time for p in pulses)
        assert len(pulses) == 6 and [p.joint for p in pulses] == [0, 0, 0, 1, 1, 1]
        assert times[0] >= 1.0 and all(b - a >= 1.0 for a, b in zip(times, times[1:]))
        assert all(0.05 <= p.width <= 0.1 and 0.5 <= abs(p.amplitude) <= 5.0
                   for p in pulses)


def test_success_is_the_final_state_near_the_top_and_scores_are_fractions():
    final_success = robustness.SUCCESS['v2'].decide
    assert final_success(False, np.array([math.pi + 0.3, 2 * math.pi - 0.3, 0.9, -0.9]))
    assert final_success(False, np.array([-math.pi, 0.0, 0.0, 0.0]))
    assert not final_success(False, np.array([math.pi, 0.4, 0.0, 0.0]))
    assert not final_success(False, np.array([math.pi, 0.0, 1.1, 0.0]))
    case = robustness.Case
    results = {case('model', 'm2', 1.0, 0, 1): True, case('model', 'm2', 2.0, 0, 2): False,
               case('u_noise', 's', 0.1, 0, 3): True, case('u_noise', 's', 0.1, 1, 4): True,
               case('u_noise', 's', 0.1, 2, 5): False, case('u_noise', 's', 0.2, 0, 6): True,
               case('u_noise', 's', 0.2, 1, 7): False}
    scores, overall = robustness.robustness_scores(results)
    # u_noise: 0.1 passes (2 of 3 > half), 0.2 does not (1 of 2 is not more than half).
    assert scores == {'model': 0.5, 'u_noise': 0.5} and overall == 0.5


def test_a_nominal_case_succeeds_and_a_broken_plant_fails():
    proto = protocols.protocol('v2', 'acrobot')
    nominal = robustness.Case('delay', 'delay s', 0.0, 0, 0)
    assert robustness.run_case(controller, proto, nominal)
    result = robustness.run_case(controller, proto, nominal)
    assert robustness.SUCCESS['v2'].decide(False, np.array(result.final))
    hopeless = robustness.Case('model', 'I2', 1e-6, 0, 1)  # no body: refused, a failure
    failed = robustness.run_case(controller, proto, hopeless)
    assert not failed and all(math.isnan(v) for v in failed.final)


def test_a_case_has_the_models_a_sim_makes_for_its_episode_from_its_seed():
    proto = protocols.protocol('v2', 'pendubot')
    noisy = robustness.Case('u_noise', 'torque noise sigma', 0.5, 0, 41)
    _params, sensor, actuator = robustness.case_models(proto, noisy)
    # The sim's episode e with noise_seed (41 - e) mod 2^31: the same draws.
    sim = hardware.episode_actuator(proto.limits, 1.0, (0.5, 0.5), (), 41 - 3, 3)
    assert [actuator.apply((1.0, 0.0), 0.0) for _ in range(5)] == \
        [sim.apply((1.0, 0.0), 0.0) for _ in range(5)]
    varied, _sensor, _actuator = robustness.case_models(
        proto, robustness.Case('model', 'b1', -0.1, 0, 0))
    assert varied.b1 == -0.1 and varied.m1 == proto.params.m1


def test_robustness_v1_has_no_perturbations_and_succeeds_on_reaching_the_top():
    proto = protocols.protocol('v1', 'pendubot')
    counts = {}
    for case in robustness.robustness_cases(proto):
        counts[case.criterion] = counts.get(case.criterion, 0) + 1
    assert counts == {'model': 210, 'measurement_noise': 210, 'u_noise': 210,
                      'u_responsiveness': 21, 'delay': 21}
    # v1 (check_only_final_state False): a state within (0.1, 0.1, 0.5, 0.5) at any time.
    t = np.arange(3) * 0.002
    up = np.array([math.pi + 0.05, -0.05, 0.4, 0.0])
    down = np.zeros(4)
    u = np.zeros((3, 2))
    passing = trajectory.Trajectory(t, np.array([down, up, down]), u, None, u, down)
    assert robustness.trial_success(passing, 'v1')
    assert not robustness.trial_success(passing, 'v2'), 'v2 looks at the final state only'
    near = np.array([math.pi + 0.2, 0.0, 0.0, 0.0])  # within v2's 0.35, not v1's 0.1
    late = trajectory.Trajectory(t, np.array([down, down, near]), u, None, u, near)
    assert robustness.trial_success(late, 'v2') and not robustness.trial_success(late, 'v1')
    scores, overall = robustness.robustness_scores(
        {robustness.Case('delay', 'delay s', 0.0, 0, 0): True,
         robustness.Case('model', 'm2', 1.0, 0, 1): False})
    assert overall == 0.5
    nominal = robustness.Case('delay', 'delay s', 0.0, 0, 0)
    assert robustness.run_case(controller, proto, nominal)


def test_one_success_rule_decides_v1_by_any_state_and_v2_by_the_final_one():
    up, down = [math.pi, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]
    near_v1 = [math.pi + 0.05, 0.05, 0.4, -0.4]  # within v1's (0.1, 0.1, 0.5, 0.5)
    near_v2 = [math.pi + 0.3, 0.3, 0.9, -0.9]  # within v2's (0.35, 0.35, 1, 1) only
    v1, v2 = robustness.SUCCESS['v1'], robustness.SUCCESS['v2']
    assert v1.any_state and not v2.any_state
    # v1: a run that passed the top and fell again succeeds; v2 looks at the end only.
    passed = np.array([down, near_v1, down])
    assert v1.reached(passed).tolist() == [False, True, False]
    assert not v2.reached(passed).any()
    assert v1.decide(v1.reached(passed).any(), np.array(down))
    assert not v2.decide(v2.reached(passed).any(), np.array(down))
    assert v2.decide(False, np.array(near_v2)) and not v1.decide(False, np.array(near_v2))
    assert v1.decide(False, np.array(up)) and v2.decide(False, np.array(up))
    # A run that left the finite numbers fails by either rule, whatever it reached.
    for rule in (v1, v2):
        assert not rule.decide(True, np.array([math.nan, 0.0, 0.0, 0.0]))
    # The trajectory's rule is the same one.
    traj = trajectory.Trajectory(None, passed, None, None, None, np.array(down))
    assert robustness.trial_success(traj, 'v1') and not robustness.trial_success(traj, 'v2')


@pytest.mark.parametrize('robot, passive', [('acrobot', 0), ('pendubot', 1)])
def test_pulses_act_through_the_actuation_matrix_as_in_the_protocols_plant(robot, passive):
    # dfki's plant multiplies the applied torques, pulses included, by B (0 on the passive
    # joint): a pulse drawn for the passive joint does nothing there.
    proto = protocols.protocol('v2', robot)
    case = next(c for c in robustness.robustness_cases(proto) if c.criterion == 'perturbation')
    drawn = robustness.random_pulses(np.random.default_rng(case.seed), proto.t_final)
    assert {p.joint for p in drawn} == {0, 1}
    _params, _sensor, actuator = robustness.case_models(proto, case)
    assert actuator.pulses == tuple(p for p in drawn if p.joint != passive)
    traj = protocols.run_trial(controller(proto), proto, actuator=actuator)
    assert np.all(traj.u[:, passive] == 0.0)
    # The push on both joints stays an option, which is not the published protocol.
    pushed = dataclasses.replace(proto, pulses_on_passive=True)
    _params, _sensor, actuator = robustness.case_models(pushed, case)
    assert actuator.pulses == drawn
    traj = protocols.run_trial(controller(proto), pushed, actuator=actuator)
    assert np.max(np.abs(traj.u[:, passive])) > 0.25
