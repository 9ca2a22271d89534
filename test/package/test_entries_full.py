"""
core.entries at full size: every shipped TVLQR plan made again by its rule.

``python -m dpend_ros.core.tvlqr`` runs entries.make_plans; make_plan is its rule for one
leaderboard (SLSQP from each start of PLAN_SWINGS, the best simulation score kept). A
plan made again must be the shipped one: the same swing-up, to SLSQP's tolerance (its
BLAS moves the last bits of its path, not its optimum), and scoring the same. Each is a
plan made anew from a rising rod that swings the plant up (in the unit suite once, now
here alone: five SLSQP runs for each).
"""

from dpend_ros.core import entries
from dpend_ros.core.benchmark import protocols
from dpend_ros.core.control import tvlqr
import numpy as np
from pools import worker_pool
import pytest

SPECS = sorted(entries.TVLQR_SPECS)


def made(spec):
    """Return (plan, score, [(swing, score) of each start]) of one leaderboard's rule."""
    scored = []
    plan, score = entries.make_plan(*spec, lambda swing, value: scored.append((swing, value)))
    return plan, score, scored


@pytest.mark.parametrize('version, robot', SPECS)
def test_each_shipped_plan_is_made_again_by_its_rule(version, robot):
    # Five optimisations in a worker of one BLAS thread. One plan a test, not all four in
    # a module fixture: the suite's workers would each make all four.
    with worker_pool(1) as pool:
        plan, score, scored = pool.submit(made, (version, robot)).result()
    shipped = tvlqr.load_plan(tvlqr.plan_path(version, robot))
    assert [swing for swing, _value in scored] == list(entries.PLAN_SWINGS)
    assert score == max(value for _swing, value in scored if value is not None)
    assert (plan.dt, plan.steps, plan.x.shape) == (shipped.dt, shipped.steps, shipped.x.shape)
    np.testing.assert_allclose(plan.x, shipped.x, rtol=0.0, atol=1e-6)
    np.testing.assert_allclose(plan.u, shipped.u, rtol=0.0, atol=1e-6)
    proto = protocols.protocol(version, robot)
    assert score == pytest.approx(entries.plan_score(proto, shipped), abs=1e-6)
