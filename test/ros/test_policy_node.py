"""The real `policy` node against the real `sim`: the shipped network in lockstep, and files."""

import json

from dpend_ros.core import entries
from dpend_ros.core.benchmark import protocols
from dpend_ros.core.control import policy
from dpend_ros.ros.harness import trial
from processes import run_tool
import pytest
from sim_helpers import set_parameters, set_parameters_atomically


@pytest.mark.parametrize('robot', [robot for board, robot in entries.POLICIES if board == 'v2'])
def test_in_lockstep_it_is_the_in_process_policy_bit_for_bit(tmp_path, namespace, robot):
    """The shipped policy over ROS: the same swing-up, catch and balance, every bit."""
    common = ('simulation', '--version', 'v2', '--robot', robot, '--controller', 'policy')
    for out, extra in (('in_process', ()),
                       ('ros', ('--node', 'dpend_policy', '--start', '--namespace',
                                namespace))):
        done = run_tool('benchmark', *common, '--output', str(tmp_path / out), *extra,
                        timeout=300)
        assert done.returncode == 0 and 'Traceback' not in done.stderr, done.stderr
    ours = (tmp_path / 'ros' / 'sim_swingup.csv').read_bytes()
    assert ours == (tmp_path / 'in_process' / 'sim_swingup.csv').read_bytes()
    entry = (tmp_path / 'ros' / 'leaderboard_entry.csv').read_text().splitlines()[1]
    assert entry.startswith('dpend_policy,')


def test_a_bad_policy_file_is_refused_and_the_design_goes_on(ros, launch, namespace, tmp_path):
    proto = protocols.protocol('v2', 'pendubot')
    launch('sim', *trial.sim_arguments(proto, namespace, lockstep=False,
                                       real_time_factor=1.0, paused=False))
    controller = launch('policy', *trial.policy_arguments(proto, namespace, 'dpend_policy'))
    controller.wait_for_output('policy for the pendubot')
    node = f'{namespace}/dpend_policy'
    broken = tmp_path / 'broken.json'
    broken.write_text('{"format": "something else"}')
    refused, = set_parameters(ros, node, policy_file=str(broken))
    assert not refused.successful and 'broken.json is no dpend_ros policy' in refused.reason
    refused, = set_parameters(ros, node, mode='acrobot')
    assert not refused.successful and 'drives the pendubot, not the acrobot' in refused.reason
    # A policy for the acrobot (the pendubot's weights), with the mode, set at once (as
    # `ros2 param load` sets them): designed anew.
    other = tmp_path / 'acrobot.json'
    other.write_text(json.dumps(dict(entries.shipped_policy('v2', 'pendubot').to_dict(),
                                     robot='acrobot')))
    taken = set_parameters_atomically(ros, node, mode='acrobot', policy_file=str(other))
    assert taken.successful, taken.reason
    controller.wait_for_output('policy for the acrobot')
    assert controller.popen.poll() is None


@pytest.mark.parametrize('args, words', [
    (('-p', 'mode:=full'), 'mode must be one of pendubot, acrobot'),
    (('-p', 'policy_file:=/nonexistent/p.json'), 'cannot read the policy /nonexistent/p.json'),
    (('-p', 'mode:=acrobot', '-p',
      'policy_file:=' + policy.policy_path('v2', 'pendubot')), 'not the acrobot'),
])
def test_a_bad_start_up_parameter_is_one_line(namespace, args, words):
    done = run_tool('policy', '--ros-args', '-r', f'__ns:={namespace}', *args, timeout=60)
    assert done.returncode == 1
    assert words in done.stderr
    assert 'Traceback' not in done.stderr
