"""core.benchmark.scores: the simulation criteria and scores, against the published formula."""

import math

from dpend_ros.core import entries
from dpend_ros.core.benchmark import protocols, scores, trajectory
from dpend_ros.core.control import swingup
import pytest
from realaigym_reference import criteria, read_trajectory, score_v1, score_v2


def controller(proto):
    return swingup.Controller(proto.params, proto.robot, proto.dt, proto.limits,
                              entries.SWINGUP_GAINS[(proto.version, proto.robot)])


#: v1 and v2: v3 is scored by its own rule (test_knocks).
SCORED = sorted(k for k in protocols.PROTOCOLS if k[0] != 'v3')


@pytest.mark.parametrize('version, robot', SCORED)
def test_a_recorded_run_scores_as_the_published_formula(tmp_path, version, robot):
    proto = protocols.protocol(version, robot)
    traj = protocols.run_trial(controller(proto), proto)
    path = tmp_path / 'sim_swingup.csv'
    traj.save(path)
    columns = read_trajectory(path)
    assert list(columns) == list(trajectory.TRAJECTORY_COLUMNS)
    values = scores.criteria(trajectory.Trajectory.load(path), proto.params,
                             proto.t_final)
    want = criteria(columns, proto.params.l1, proto.params.l2)
    for name in scores.CRITERIA:
        assert values[name] == pytest.approx(want[name], rel=1e-9, abs=1e-12), name
    succeeded = scores.success(traj, values)
    assert succeeded == (want['swingup_time'] < columns['time'][-1])
    ours = scores.score(values, succeeded, version)
    theirs = (score_v1 if version == 'v1' else score_v2)(want, succeeded)
    assert abs(ours - theirs) < 1e-6
    assert succeeded and ours > 0.1, 'the shipped swing-up reaches the top'


def test_scores_are_zero_without_success_and_v2_is_bounded():
    values = dict.fromkeys(scores.CRITERIA, 1.0)
    assert scores.score(values, False, 'v2') == 0.0
    assert 0.0 < scores.score(values, True, 'v2') < 1.0
    assert scores.score(dict.fromkeys(scores.CRITERIA, 0.0), True, 'v2') == 1.0
    assert math.isclose(scores.score(values, True, 'v1'),
                        1.0 - sum(scores.V1_WEIGHTS[c] / scores.V1_NORMS[c]
                                  for c in scores.CRITERIA))
