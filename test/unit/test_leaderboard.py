"""core.leaderboard: the protocols, the dfki-style loop, the trajectory CSV and the scores."""

import math

from dpend_ros.core import hardware, leaderboard, physics, swingup
import numpy as np
import pytest
from realaigym_reference import criteria, read_trajectory, score_v1, score_v2


def controller(proto):
    return swingup.Controller(proto.params, proto.robot, proto.dt, proto.limits,
                              leaderboard.SWINGUP_GAINS[(proto.version, proto.robot)])


def test_the_protocols_are_the_leaderboards():
    v2 = leaderboard.protocol('v2', 'pendubot')
    assert (v2.design, v2.dt, v2.t_final, v2.steps, v2.limits) == (
        'design_C.1/model_1.0', 0.002, 10.0, 5000, (6.0, 0.0))
    params = v2.params
    assert (params.Ir, params.b1, params.b2, params.cf1, params.cf2) == (0.0,) * 5
    assert params.m1 == 0.5234602302310271 and params.friction_shape == 'atan'
    assert leaderboard.protocol('v1', 'acrobot').design == 'design_C.0/model_3.0'
    assert leaderboard.protocol('v1', 'acrobot').limits == (0.0, 6.0)
    with pytest.raises(ValueError, match="no simulation leaderboard v3 for 'pendubot'"):
        leaderboard.protocol('v3', 'pendubot')


@pytest.mark.parametrize('version, robot', sorted(leaderboard.PROTOCOLS))
def test_a_recorded_run_scores_as_the_published_formula(tmp_path, version, robot):
    proto = leaderboard.protocol(version, robot)
    traj = leaderboard.run_trial(controller(proto), proto)
    path = tmp_path / 'sim_swingup.csv'
    traj.save(path)
    columns = read_trajectory(path)
    assert list(columns) == list(leaderboard.TRAJECTORY_COLUMNS)
    values = leaderboard.criteria(leaderboard.Trajectory.load(path), proto.params,
                                  proto.t_final)
    want = criteria(columns, proto.params.l1, proto.params.l2)
    for name in leaderboard.CRITERIA:
        assert values[name] == pytest.approx(want[name], rel=1e-9, abs=1e-12), name
    succeeded = leaderboard.success(traj, values)
    assert succeeded == (want['swingup_time'] < columns['time'][-1])
    ours = leaderboard.score(values, succeeded, version)
    theirs = (score_v1 if version == 'v1' else score_v2)(want, succeeded)
    assert abs(ours - theirs) < 1e-6
    assert succeeded and ours > 0.1, 'the shipped swing-up reaches the top'


def test_the_trajectory_follows_the_physics_and_the_dfki_row_convention():
    proto = leaderboard.protocol('v2', 'acrobot')
    traj = leaderboard.run_trial(controller(proto), proto)
    assert len(traj.t) == 5000 and traj.t[0] == 0.0 and traj.t[-1] == pytest.approx(9.998)
    assert np.all(traj.u[:, 0] == 0.0), 'the acrobot shoulder is passive'
    assert np.max(np.abs(traj.u[:, 1])) <= 6.0
    # Row i's state, held torque i, and one RK4 step give row i + 1 (joint coordinates).
    params = proto.params
    step = physics.make_forced_step('rk4', params, proto.dt)
    for i in (0, 1234, 4998):
        state = physics.state_from_omega(*hardware.to_absolute(*traj.x[i]), params)
        after, _ = step(state, *traj.u[i])
        omega = physics.momentum_to_omega(after, params)
        np.testing.assert_allclose(hardware.to_joint(after[0], after[1], *omega),
                                   traj.x[i + 1], rtol=0, atol=1e-12)
    # With an ideal sensor the measurement is the state; the controller's torque is applied.
    np.testing.assert_array_equal(traj.x_meas, traj.x)
    np.testing.assert_array_equal(traj.u_con, traj.u)


def test_a_noisy_delayed_run_is_reproducible_bit_for_bit():
    proto = leaderboard.protocol('v2', 'pendubot')

    def run(seed):
        sensor = hardware.Sensor((0.0, 0.0, 0.2, 0.2), delay=0.01, period=proto.dt, seed=seed)
        actuator = hardware.Actuator(proto.limits, response=0.7, noise=(0.1, 0.0),
                                     pulses=[(2.0, 0.05, 1.0, 0)], seed=seed + 1)
        return leaderboard.run_trial(controller(proto), proto, sensor, actuator)
    a, b, c = run(3), run(3), run(4)
    assert np.array_equal(a.rows(), b.rows())
    assert not np.array_equal(a.rows(), c.rows())
    # The measurement lags the truth by 5 control periods (0.01 s at 0.002 s).
    assert np.all(a.x_meas[10:, :2] != a.x[10:, :2])


def test_scores_are_zero_without_success_and_v2_is_bounded():
    values = dict.fromkeys(leaderboard.CRITERIA, 1.0)
    assert leaderboard.score(values, False, 'v2') == 0.0
    assert 0.0 < leaderboard.score(values, True, 'v2') < 1.0
    assert leaderboard.score(dict.fromkeys(leaderboard.CRITERIA, 0.0), True, 'v2') == 1.0
    assert math.isclose(leaderboard.score(values, True, 'v1'),
                        1.0 - sum(leaderboard.V1_WEIGHTS[c] / leaderboard.V1_NORMS[c]
                                  for c in leaderboard.CRITERIA))


def test_a_trajectory_csv_lacking_columns_is_named(tmp_path):
    path = tmp_path / 'short.csv'
    path.write_text('time,pos1,pos2\n0,0,0\n')
    with pytest.raises(ValueError, match='lacks the column.*vel1'):
        leaderboard.Trajectory.load(path)


def test_the_robustness_battery_is_the_leaderboards():
    proto = leaderboard.protocol('v2', 'pendubot')
    cases = leaderboard.robustness_cases(proto)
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
    varied = leaderboard.varied_plant(params, 'm1r1', m1r1[0])
    assert varied.r1 == pytest.approx(0.75 * params.r1) and varied.m1 == params.m1
    assert [c.value for c in cases if c.name == 'b1'][0] == -0.1
    assert [c.value for c in cases if c.criterion == 'u_responsiveness'][-1] == 2.0


def test_random_pulses_follow_the_dfki_draw():
    rng = np.random.default_rng(4)
    for _ in range(50):
        pulses = leaderboard.random_pulses(rng)
        times = sorted(p.time for p in pulses)
        assert len(pulses) == 6 and [p.joint for p in pulses] == [0, 0, 0, 1, 1, 1]
        assert times[0] >= 1.0 and all(b - a >= 1.0 for a, b in zip(times, times[1:]))
        assert all(0.05 <= p.width <= 0.1 and 0.5 <= abs(p.amplitude) <= 5.0
                   for p in pulses)


def test_success_is_the_final_state_near_the_top_and_scores_are_fractions():
    assert leaderboard.final_success(np.array([math.pi + 0.3, 2 * math.pi - 0.3, 0.9, -0.9]))
    assert leaderboard.final_success(np.array([-math.pi, 0.0, 0.0, 0.0]))
    assert not leaderboard.final_success(np.array([math.pi, 0.4, 0.0, 0.0]))
    assert not leaderboard.final_success(np.array([math.pi, 0.0, 1.1, 0.0]))
    case = leaderboard.Case
    results = {case('model', 'm2', 1.0, 0, 1): True, case('model', 'm2', 2.0, 0, 2): False,
               case('u_noise', 's', 0.1, 0, 3): True, case('u_noise', 's', 0.1, 1, 4): True,
               case('u_noise', 's', 0.1, 2, 5): False, case('u_noise', 's', 0.2, 0, 6): True,
               case('u_noise', 's', 0.2, 1, 7): False}
    scores, overall = leaderboard.robustness_scores(results)
    # u_noise: 0.1 passes (2 of 3 > half), 0.2 does not (1 of 2 is not more than half).
    assert scores == {'model': 0.5, 'u_noise': 0.5} and overall == 0.5


def test_a_nominal_case_succeeds_and_a_broken_plant_fails():
    proto = leaderboard.protocol('v2', 'acrobot')
    nominal = leaderboard.Case('delay', 'delay s', 0.0, 0, 0)
    assert leaderboard.run_case(controller, proto, nominal)
    result = leaderboard.run_case(controller, proto, nominal)
    assert leaderboard.final_success(np.array(result.final))
    hopeless = leaderboard.Case('model', 'I2', 1e-6, 0, 1)  # no body: refused, a failure
    failed = leaderboard.run_case(controller, proto, hopeless)
    assert not failed and all(math.isnan(v) for v in failed.final)


def test_a_case_has_the_models_a_sim_makes_for_its_episode_from_its_seed():
    proto = leaderboard.protocol('v2', 'pendubot')
    noisy = leaderboard.Case('u_noise', 'torque noise sigma', 0.5, 0, 41)
    _params, sensor, actuator = leaderboard.case_models(proto, noisy)
    # The sim's episode e with noise_seed (41 - e) mod 2^31: the same draws.
    sim = hardware.episode_actuator(proto.limits, 1.0, (0.5, 0.5), (), 41 - 3, 3)
    assert [actuator.apply((1.0, 0.0), 0.0) for _ in range(5)] == \
        [sim.apply((1.0, 0.0), 0.0) for _ in range(5)]
    varied, _sensor, _actuator = leaderboard.case_models(
        proto, leaderboard.Case('model', 'b1', -0.1, 0, 0))
    assert varied.b1 == -0.1 and varied.m1 == proto.params.m1


def test_robustness_v1_has_no_perturbations_and_succeeds_on_reaching_the_top():
    proto = leaderboard.protocol('v1', 'pendubot')
    counts = {}
    for case in leaderboard.robustness_cases(proto):
        counts[case.criterion] = counts.get(case.criterion, 0) + 1
    assert counts == {'model': 210, 'measurement_noise': 210, 'u_noise': 210,
                      'u_responsiveness': 21, 'delay': 21}
    # v1 (check_only_final_state False): a state within (0.1, 0.1, 0.5, 0.5) at any time.
    t = np.arange(3) * 0.002
    up = np.array([math.pi + 0.05, -0.05, 0.4, 0.0])
    down = np.zeros(4)
    u = np.zeros((3, 2))
    passing = leaderboard.Trajectory(t, np.array([down, up, down]), u, None, u, down)
    assert leaderboard.trial_success(passing, 'v1')
    assert not leaderboard.trial_success(passing, 'v2'), 'v2 looks at the final state only'
    near = np.array([math.pi + 0.2, 0.0, 0.0, 0.0])  # within v2's 0.35, not v1's 0.1
    late = leaderboard.Trajectory(t, np.array([down, down, near]), u, None, u, near)
    assert leaderboard.trial_success(late, 'v2') and not leaderboard.trial_success(late, 'v1')
    scores, overall = leaderboard.robustness_scores(
        {leaderboard.Case('delay', 'delay s', 0.0, 0, 0): True,
         leaderboard.Case('model', 'm2', 1.0, 0, 1): False})
    assert overall == 0.5
    nominal = leaderboard.Case('delay', 'delay s', 0.0, 0, 0)
    assert leaderboard.run_case(controller, proto, nominal)
