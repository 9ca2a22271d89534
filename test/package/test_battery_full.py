"""
core.benchmark.battery at full size: whole 10 s runs of every criterion, as the loop.

The unit suite checks the same on short runs (test/unit/test_battery.py); here the runs
are the protocols' own, long enough to swing up, so that successes, v1's any-state rule
and the pulses of the whole run are all exercised, and the TVLQR's batch too.
"""

import math

from batteries import (assert_one_is_as_many, assert_rows_are_the_loops, battery_cases,
                       protocol, tvlqr_maker)
from dpend_ros.core import entries
import pytest


@pytest.mark.parametrize('version, robot', [('v2', 'pendubot'), ('v1', 'acrobot')])
def test_a_batch_gives_each_run_the_per_step_loops_result_bit_for_bit(version, robot):
    proto = protocol(version, robot)
    cases = battery_cases(proto)
    batched = assert_rows_are_the_loops(entries.shipped_controller, proto, cases)
    assert any(batched.values()) and not all(batched.values())
    assert not batched[cases[-1]] and math.isnan(batched[cases[-1]].final[0])


def test_a_batch_of_one_equals_a_batch_of_many():
    proto = protocol('v2', 'acrobot')
    assert_one_is_as_many(entries.shipped_controller, proto,
                          battery_cases(proto, repetitions=1, perturbation_runs=1), 10)


@pytest.mark.parametrize('robot', ['pendubot', 'acrobot'])
def test_the_tvlqr_batched_gives_each_run_the_per_step_loops_result_bit_for_bit(robot):
    proto = protocol('v2', robot)
    batched = assert_rows_are_the_loops(tvlqr_maker('v2', robot), proto,
                                        battery_cases(proto, 1, 2, seed=3))
    assert any(batched.values())
