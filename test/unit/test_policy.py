"""The learned policy as data (dpend_ros.core.control.policy): its network, hold and catch."""

import dataclasses
import json
import math
import os

from dpend_ros.core import entries
from dpend_ros.core.benchmark import protocols, scores
from dpend_ros.core.control import policy as pol, swingup
from dpend_ros.core.model import physics
import numpy as np
import pytest


def random_policy(seed=0, hidden=(16, 8), robot='pendubot', period=0.01, catch_cost=1e3):
    rng = np.random.default_rng(seed)
    sizes = (pol.OBSERVATION_SIZE,) + hidden + (1,)
    layers = tuple((rng.normal(0.0, 1.0 / math.sqrt(a), (a, b)), rng.normal(0.0, 0.1, b))
                   for a, b in zip(sizes[:-1], sizes[1:]))
    return pol.Policy(robot, period, layers, np.array([1.0, 1.0, 1.0, 1.0, 0.1, 0.1]), 50.0,
                      catch_cost, 10.0, {'seed': seed})


def reference_action(policy, phi1, phi2, omega1, omega2):
    """Return the network's action, transcribed from its definition: loops over floats."""
    v = policy.max_velocity
    obs = [math.cos(phi1), math.sin(phi1), math.cos(phi2), math.sin(phi2),
           min(v, max(-v, omega1)), min(v, max(-v, omega2))]
    x = [o * s for o, s in zip(obs, policy.obs_scale.tolist())]
    for k, (weight, bias) in enumerate(policy.layers):
        w = weight.tolist()
        out = []
        for j in range(len(bias)):
            total = x[0] * w[0][j]
            for i in range(1, len(x)):
                total = total + x[i] * w[i][j]
            out.append(total + float(bias[j]))
        x = out if k == len(policy.layers) - 1 else [max(value, 0.0) for value in out]
    return min(1.0, max(-1.0, x[0]))


def test_the_network_is_its_definition_bit_for_bit():
    policy = random_policy()
    rng = np.random.default_rng(1)
    for phi1, phi2, omega1, omega2 in rng.uniform([-7, -7, -60, -60], [7, 7, 60, 60], (200, 4)):
        obs = pol.observe(*(np.array([v]) for v in (phi1, phi2, omega1, omega2)), 50.0)
        expected = reference_action(policy, phi1, phi2, omega1, omega2)
        assert policy.actions(obs)[0, 0] == expected


def test_it_decides_once_a_period_and_holds_the_torque():
    proto = protocols.protocol('v2', 'pendubot')
    controller = pol.PolicyController(random_policy(catch_cost=0.0), proto.params, 0.002,
                                      proto.limits)
    assert controller.hold == 5
    rng = np.random.default_rng(2)
    states = rng.uniform(-3, 3, (20, 4))
    out = [controller.torques(*s) for s in states]
    for k, tau in enumerate(out):
        decided = states[k - k % 5]
        expected = reference_action(controller.policy, *decided) * 6.0
        assert tau == (expected, 0.0)
    controller.reset()
    expected = reference_action(controller.policy, *states[3]) * 6.0
    assert controller.torques(*states[3]) == (expected, 0.0)


def test_near_the_top_the_lqr_catches():
    proto = protocols.protocol('v2', 'acrobot')
    policy = random_policy(robot='acrobot')
    controller = pol.PolicyController(policy, proto.params, 0.002, proto.limits)
    k, _s = swingup.lqr(proto.params, 'acrobot', policy.period, swingup.Gains(lqr_r=10.0))
    tau1, tau2 = controller.torques(math.pi + 0.01, math.pi - 0.02, 0.05, 0.0)
    assert controller.balancing
    state = [math.pi + 0.01, math.pi - 0.02, 0.05, 0.0]
    x = swingup.upright_error(physics.state_from_omega(*state, proto.params)).tolist()
    assert tau1 == 0.0
    assert tau2 == pytest.approx(min(6.0, max(-6.0, swingup.feedback(k.tolist(), x)[0])),
                                 abs=1e-12)
    controller.reset()
    controller.torques(0.0, 0.0, 0.0, 0.0)
    assert not controller.balancing


def test_a_batch_row_is_the_controller_fed_its_states():
    proto = protocols.protocol('v2', 'pendubot')
    controller = pol.PolicyController(random_policy(), proto.params, 0.002, proto.limits)
    rng = np.random.default_rng(3)
    runs = rng.uniform(-3.5, 3.5, (12, 30, 4))
    runs[:4, :, :2] = [math.pi, math.pi] + 0.02 * runs[:4, :, :2]  # some are caught
    runs[:4, :, 2:] *= 0.01
    batch = controller.batch(len(runs))
    rows = [batch.torques(*runs[:, k].T) for k in range(runs.shape[1])]
    for i in range(len(runs)):
        controller.reset()
        for k in range(runs.shape[1]):
            assert controller.torques(*runs[i, k]) == (rows[k][0][i], rows[k][1][i])


def test_a_file_reads_back_exactly(tmp_path):
    policy = random_policy()
    path = tmp_path / 'p.json'
    pol.save(policy, path)
    again = pol.load(path)
    assert again.to_dict() == policy.to_dict()
    for (w, b), (w2, b2) in zip(policy.layers, again.layers):
        assert np.array_equal(w, w2) and np.array_equal(b, b2)


@pytest.mark.parametrize('change, words', [
    (lambda d: d.update(format='other/1'), 'format'),
    (lambda d: d.update(robot='cartpole'), 'cartpole'),
    (lambda d: d.update(period=0.0), 'period'),
    (lambda d: d.update(activation='tanh'), 'activation'),
    (lambda d: d.update(obs_scale=[1.0]), 'obs_scale'),
    (lambda d: d['layers'][1].update(bias=[0.0]), 'layer 1'),
    (lambda d: d['layers'][-1]['weight'][0].__setitem__(0, float('nan')), 'not finite'),
    (lambda d: d.pop('layers'), "'layers'"),
])
def test_a_bad_file_is_named_with_what_is_wrong(tmp_path, change, words):
    doc = random_policy().to_dict()
    change(doc)
    path = tmp_path / 'bad.json'
    path.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match='bad.json is no dpend_ros policy') as error:
        pol.load(path)
    assert words in str(error.value)


def test_an_unreadable_file_is_named(tmp_path):
    with pytest.raises(ValueError, match='cannot read the policy .*missing.json'):
        pol.load(tmp_path / 'missing.json')
    (tmp_path / 'text.json').write_text('not json')
    with pytest.raises(ValueError, match='text.json is no dpend_ros policy: not JSON'):
        pol.load(tmp_path / 'text.json')


def test_a_period_that_is_no_whole_number_of_steps_is_refused():
    proto = protocols.protocol('v2', 'pendubot')
    with pytest.raises(ValueError, match='no whole number of the control period'):
        pol.PolicyController(random_policy(period=0.003), proto.params, 0.002, proto.limits)


FIGURES = os.path.join(os.path.dirname(__file__), '..', '..', 'docs', 'benchmarks',
                       'policy.json')


@pytest.mark.parametrize('board, robot', entries.POLICIES)
def test_the_shipped_policies_score_what_the_docs_say(board, robot):
    """bench_policy's figure, the score of the shipped file run in process here."""
    with open(FIGURES) as f:
        figures = json.load(f)
    proto = protocols.protocol(board, robot)
    traj = protocols.run_trial(entries.make_controller('policy', proto), proto)
    values = scores.criteria(traj, proto.params, proto.t_final)
    result = scores.score(values, scores.success(traj, values), 'v2')
    assert f'{result:.3f}' == figures[f'policy_v2_{robot}']


def test_a_board_with_no_shipped_policy_is_refused_by_name():
    with pytest.raises(ValueError, match='no learned policy is shipped for the acrobot on '
                       'simulation v1; there is one for the pendubot on simulation v2'):
        entries.shipped_policy('v1', 'acrobot')


def test_once_caught_the_lqr_holds_up_to_the_release_cost():
    proto = protocols.protocol('v2', 'pendubot')
    loose = dataclasses.replace(random_policy(catch_cost=1.0), release_cost=1e6)
    controller = pol.PolicyController(loose, proto.params, 0.01, proto.limits)
    near = (math.pi + 1e-4, math.pi, 0.0, 0.0)
    off = (math.pi + 0.3, math.pi - 0.3, 1.0, 0.0)
    controller.torques(*off)
    assert not controller.balancing, 'above the catch cost, not caught'
    controller.torques(*near)
    assert controller.balancing
    controller.torques(*off)
    assert controller.balancing, 'caught: held below the release cost'
    batch = controller.batch(1)
    for state in (off, near, off):
        batch.torques(*(np.array([v]) for v in state))
    assert batch._holding.tolist() == [True]
    with pytest.raises(ValueError, match='release_cost 0.5 is below catch_cost 1.0'):
        doc = loose.to_dict()
        doc['release_cost'] = 0.5
        pol.from_dict(doc)
