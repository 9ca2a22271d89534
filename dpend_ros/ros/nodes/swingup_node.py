"""The dpend_swingup node: swings dpend_sim up and balances it, over DDS."""

from dpend_ros.core.control.swingup import check_mode, Controller, Gains, MODES
from dpend_ros.ros import node
from dpend_ros.ros.node import descriptor
from dpend_ros.ros.nodes.controller import balance_parameters, ControllerNode, SIM_NODE

NODE_NAME = 'dpend_swingup'
GAIN_NAMES = ('energy_gain', 'elbow_stiffness', 'catch_cost', 'lqr_q', 'lqr_r',
              'start_torque', 'smoothing')
PARAMETERS = {
    'mode': ('pendubot', descriptor(
        'Actuated joints: full (both), pendubot (shoulder only) or acrobot (elbow only)',
        additional='one of: ' + ', '.join(MODES))),
    'sim_node': SIM_NODE,
    'energy_gain': (Gains.energy_gain, descriptor(
        'k_E of the swing-up torque k_E (H_top - H) w on each actuated joint, N m per '
        '(J rad/s) (> 0)', 0.0, 1e3)),
    'elbow_stiffness': (Gains.elbow_stiffness, descriptor(
        'Acrobot only: torque -k_q q2 keeping the rods aligned while swinging, N m/rad '
        '(>= 0)', 0.0, 1e4)),
    **balance_parameters(Gains),
    'start_torque': (Gains.start_torque, descriptor(
        'Least torque of the swing-up below the energy of the top, N m (>= 0): from rest '
        'the pump k_E (H_top - H) w gives 0, and this starts the swing; 0 for none',
        0.0, 1e3)),
    'smoothing': (Gains.smoothing, descriptor(
        'Low-pass of the command, u <- u_last + a (u - u_last) once a control period, '
        'a within (0, 1]; 1 for none', 0.0, 1.0)),
}


def gains_of(values):
    """Return the Gains that parameter ``values`` describe (ValueError names a bad one)."""
    return Gains(values['energy_gain'], values['elbow_stiffness'], values['catch_cost'],
                 tuple(values['lqr_q']), values['lqr_r'], values['start_torque'],
                 values['smoothing'])


class SwingUpNode(ControllerNode):
    """Answers every joint_states sample of the sim with one effort command."""

    EXECUTABLE = 'swingup'
    PARAMETERS = PARAMETERS
    FLOATS = ('energy_gain', 'elbow_stiffness', 'catch_cost', 'lqr_r', 'lqr_q',
              'start_torque', 'smoothing')
    RESET_MEANS = 'no past command is filtered'
    CONTROLLER = Controller
    check_mode = staticmethod(check_mode)
    gains_of = staticmethod(gains_of)

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)

    def describe(self, controller):
        """Return the log's line of a new design."""
        return (f'LQR designed for {controller.mode} at a {controller.period * 1e3:g} ms '
                f'period, limits {list(controller.limits)} N m')


def main(args=None):
    """Run dpend_swingup (``ros2 run dpend_ros swingup``)."""
    node.main(SwingUpNode, NODE_NAME, args)


if __name__ == '__main__':
    main()
