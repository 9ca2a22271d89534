"""
The batched battery's checks, at any size: each row is the per-step loop's run, bit for bit.

The unit suite runs them on short runs (test/unit/test_battery.py, test_tvlqr.py), the
package suite on the protocols' own (test/package/test_battery_full.py).
"""

import dataclasses
import math

from dpend_ros.core import entries
from dpend_ros.core.benchmark import battery, protocols, robustness


def protocol(version, robot, t_final=None):
    """Return a protocol, with runs of ``t_final`` s when given (every step as in a full run)."""
    proto = protocols.protocol(version, robot)
    return proto if t_final is None else dataclasses.replace(proto, t_final=t_final)


def same(a, b):
    """Equal results: the same success and final state, NaN equal to NaN."""
    return bool(a) == bool(b) and all(x == y or (math.isnan(x) and math.isnan(y))
                                      for x, y in zip(a.final, b.final))


def battery_cases(proto, repetitions=2, perturbation_runs=2, seed=11, model=None):
    """
    Return two points a criterion, and a plant with no body last.

    The model's ends (negative losses among them), noise of 0 and of the largest sigma,
    the slowest and the overshooting motor, no delay and the longest, and pulses.

    :param model: the model parameters varied (default: all ten)
    """
    cases = robustness.robustness_cases(proto, points=2, repetitions=repetitions,
                                        perturbation_runs=perturbation_runs, seed=seed)
    cases = [c for c in cases if c.criterion != 'model' or model is None or c.name in model]
    return cases + [robustness.Case('model', 'I2', 1e-6, 0, 99)]


def assert_rows_are_the_loops(make_controller, proto, cases):
    """Assert that run_batch gives each case run_case's result; return the batch's results."""
    batched = battery.run_batch(make_controller(proto), proto, cases)
    assert set(batched) == set(cases)
    for case in cases:
        alone = robustness.run_case(make_controller, proto, case)
        assert same(batched[case], alone), (case, batched[case], alone)
    return batched


def assert_one_is_as_many(make_controller, proto, cases, every):
    """Assert that a batch of one case gives what the case gives among all ``cases``."""
    together = battery.run_batch(make_controller(proto), proto, cases)
    for case in cases[::every]:
        alone = battery.run_batch(make_controller(proto), proto, [case])[case]
        assert same(alone, together[case]), case


def tvlqr_maker(version, robot):
    """Return a maker of fresh TVLQR controllers on the shipped plan of a leaderboard."""
    made = entries.make_controller('tvlqr', protocols.protocol(version, robot))
    return lambda _proto: made.fresh()
