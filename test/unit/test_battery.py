"""
core.benchmark.battery: the robustness battery batched on the ensemble core, as the loop.

On short runs (1.5 s of the protocols' 10 s) so that the unit suite stays quick; the
full-size batteries are checked the same way in test/package/test_battery_full.py.
"""

import math

from batteries import assert_one_is_as_many, assert_rows_are_the_loops, battery_cases, protocol
from dpend_ros.core.control import swingup
from dpend_ros.core.entries import shipped_controller as shipped
import numpy as np
import pytest


@pytest.mark.parametrize('version, robot', [
    ('v2', 'pendubot'), pytest.param('v1', 'acrobot', marks=pytest.mark.full)])
def test_a_batch_gives_each_run_the_per_step_loops_result_bit_for_bit(version, robot):
    proto = protocol(version, robot, t_final=0.75)
    cases = battery_cases(proto)
    batched = assert_rows_are_the_loops(shipped, proto, cases)
    # The runs went apart (the cases change them), and the one with no body failed.
    assert len({batched[case].final for case in cases[:-1]}) > len(cases) // 2
    assert not batched[cases[-1]] and math.isnan(batched[cases[-1]].final[0])


@pytest.mark.full
def test_a_batch_of_one_equals_a_batch_of_many():
    proto = protocol('v2', 'acrobot', t_final=0.5)
    assert_one_is_as_many(shipped, proto,
                          battery_cases(proto, repetitions=1, perturbation_runs=1), 10)


@pytest.mark.full
def test_the_batch_controller_answers_each_row_as_a_controller_of_its_own():
    rng = np.random.default_rng(3)
    for version, robot in (('v2', 'pendubot'), ('v2', 'acrobot'), ('v1', 'pendubot')):
        proto = protocol(version, robot)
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
