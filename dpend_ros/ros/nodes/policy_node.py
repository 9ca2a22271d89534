"""
The dpend_policy node: a learned policy (a network as data, run by numpy), over DDS.

It reads a policy file (:mod:`dpend_ros.core.control.policy`: JSON, written by
examples/train_ppo.py), by default the shipped one for its ``mode``, and answers every
joint_states sample of the sim with one effort command: the network's decision once its
period, held in between, and the LQR at the top. No RL library is needed to run it. In
lockstep the trajectory is the in-process controller's bit for bit.
"""

from dpend_ros.core import entries
from dpend_ros.core.control import policy
from dpend_ros.core.validate import check_choice
from dpend_ros.ros import node
from dpend_ros.ros.node import descriptor
from dpend_ros.ros.nodes.controller import ControllerNode, SIM_NODE

NODE_NAME = 'dpend_policy'
MODES = ('pendubot', 'acrobot')
PARAMETERS = {
    'mode': ('pendubot', descriptor(
        'Actuated joint: pendubot (the shoulder) or acrobot (the elbow); the policy file '
        'must drive it', additional='one of: ' + ', '.join(MODES))),
    'sim_node': SIM_NODE,
    'policy_file': ('', descriptor(
        "Policy file (JSON, examples/train_ppo.py's); empty for the shipped policy of the "
        'mode (RealAIGym simulation v2, design C.1: the pendubot)')),
}


def policy_of(values):
    """
    Return the :class:`~dpend_ros.core.control.policy.Policy` of parameter ``values``.

    :raises ValueError: naming a bad mode, an unreadable file or one for the other robot
    """
    mode = check_choice('mode', values['mode'], MODES)
    if not values['policy_file']:
        return entries.shipped_policy('v2', mode)
    path = values['policy_file']
    learned = policy.load(path)
    if learned.robot != mode:
        raise ValueError(f'policy_file {path} drives the {learned.robot}, not the {mode} '
                         f'(mode)')
    return learned


class PolicyNode(ControllerNode):
    """Answers every joint_states sample of the sim with the policy's effort command."""

    EXECUTABLE = 'policy'
    PARAMETERS = PARAMETERS
    RESET_MEANS = 'the next sample is a decision'

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)

    def check(self, values):
        """Raise ValueError naming a bad mode or policy file."""
        policy_of(values)

    def design(self, params, period, max_effort, values):
        """Return the policy's controller on the sim's plant and period."""
        return policy.PolicyController(policy_of(values), params, period, max_effort)

    def describe(self, controller):
        """Return the log's line of a new design."""
        p = controller.policy
        layers = ' x '.join(str(w.shape[1]) for w, _b in p.layers[:-1])
        return (f'policy for the {p.robot} ({layers} ReLU), deciding every '
                f'{p.period * 1e3:g} ms ({controller.hold} samples), the LQR catching below '
                f'{p.catch_cost:g} and letting go above {p.release_cost:g}, limits '
                f'{list(controller.limits)} N m')


def main(args=None):
    """Run dpend_policy (``ros2 run dpend_ros policy``)."""
    node.main(PolicyNode, NODE_NAME, args)


if __name__ == '__main__':
    main()
