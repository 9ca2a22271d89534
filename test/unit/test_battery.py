"""core.battery: the robustness battery batched on the ensemble core, run by run as the loop."""

import math

from dpend_ros.core import battery, leaderboard, swingup
import numpy as np
import pytest


def shipped(proto):
    return swingup.Controller(proto.params, proto.robot, proto.dt, proto.limits,
                              leaderboard.SWINGUP_GAINS[(proto.version, proto.robot)])


def same(a, b):
    """Equal results: the same success and final state, NaN equal to NaN."""
    return bool(a) == bool(b) and all(x == y or (math.isnan(x) and math.isnan(y))
                                      for x, y in zip(a.final, b.final))


@pytest.mark.parametrize('version, robot', [('v2', 'pendubot'), ('v1', 'acrobot')])
def test_a_batch_gives_each_run_the_per_step_loops_result_bit_for_bit(version, robot):
    proto = leaderboard.protocol(version, robot)
    # Two points a criterion: the model's ends (negative losses among them), noise of 0
    # and of the largest sigma, twice each, the slowest and the overshooting motor, no
    # delay and the longest, and pulses.
    cases = leaderboard.robustness_cases(proto, points=2, repetitions=2,
                                         perturbation_runs=2, seed=11)
    cases.append(leaderboard.Case('model', 'I2', 1e-6, 0, 99))  # no body: a failure
    batched = battery.run_batch(shipped(proto), proto, cases)
    assert set(batched) == set(cases)
    for case in cases:
        alone = leaderboard.run_case(shipped, proto, case)
        assert same(batched[case], alone), (case, batched[case], alone)
    assert any(batched.values()) and not all(batched.values())
    assert not batched[cases[-1]] and math.isnan(batched[cases[-1]].final[0])


def test_a_batch_of_one_equals_a_batch_of_many():
    proto = leaderboard.protocol('v2', 'acrobot')
    cases = leaderboard.robustness_cases(proto, points=2, repetitions=1,
                                         perturbation_runs=1)
    together = battery.run_batch(shipped(proto), proto, cases)
    for case in cases[::5]:
        assert same(battery.run_batch(shipped(proto), proto, [case])[case], together[case])


def test_the_batch_controller_answers_each_row_as_a_controller_of_its_own():
    rng = np.random.default_rng(3)
    for version, robot in (('v2', 'pendubot'), ('v2', 'acrobot'), ('v1', 'pendubot')):
        proto = leaderboard.protocol(version, robot)
        n = 64
        alone = [shipped(proto) for _ in range(n)]
        rows = swingup.BatchController(shipped(proto), n)
        for _ in range(40):
            states = rng.normal(size=(4, n)) * np.array([[4.0], [4.0], [8.0], [8.0]])
            # Some rows near the top, where the LQR catches; one non-finite.
            states[:, :16] = (np.array([[math.pi], [math.pi], [0.0], [0.0]])
                              + 0.01 * rng.normal(size=(4, 16)))
            states[0, 63] = math.inf
            with np.errstate(invalid='ignore'):
                tau1, tau2 = rows.torques(*states)
            for i in range(n - 1):
                assert alone[i].torques(*states[:, i]) == (tau1[i], tau2[i])
        assert any(c.balancing for c in alone), 'the LQR branch was exercised'
