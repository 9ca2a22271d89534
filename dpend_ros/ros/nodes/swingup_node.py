"""The dpend_swingup node: swings dpend_sim up and balances it, over DDS."""

from dpend_ros.core.control.swingup import check_mode, Controller, Gains, MODES
from dpend_ros.core.model import physics
from dpend_ros.ros import node
from dpend_ros.ros.node import (
    accept_integers_for, declare_all, descriptor, QUIET, RemoteParameters, resolve_node_name,
    StartupError)
from dpend_ros.ros.topics import effort
import numpy
from rcl_interfaces.msg import SetParametersResult
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

NODE_NAME = 'dpend_swingup'
#: The sim's parameters that the controller is designed from.
PLANT = physics.PARAM_NAMES + ('max_effort', 'publish_rate')
#: Transient local and depth 1: joining a sim that waits in lockstep, the controller gets
#: the one sample that it is to answer.
STATE_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: How often (s) the sim's parameters are asked for until they come.
RETRY_PERIOD = 1.0
#: Seconds a GetParameters request may stay unanswered before it is asked again.
ASK_TIMEOUT = 3.0

GAIN_NAMES = ('energy_gain', 'elbow_stiffness', 'catch_cost', 'lqr_q', 'lqr_r',
              'start_torque', 'smoothing')
PARAMETERS = {
    'mode': ('pendubot', descriptor(
        'Actuated joints: full (both), pendubot (shoulder only) or acrobot (elbow only)',
        additional='one of: ' + ', '.join(MODES))),
    'sim_node': ('dpend_sim', descriptor(
        'Node whose parameters (masses, lengths, g, damping, max_effort, publish_rate) the '
        'controller is designed from; relative names follow the namespace', read_only=True)),
    'energy_gain': (Gains.energy_gain, descriptor(
        'k_E of the swing-up torque k_E (H_top - H) w on each actuated joint, N m per '
        '(J rad/s) (> 0)', 0.0, 1e3)),
    'elbow_stiffness': (Gains.elbow_stiffness, descriptor(
        'Acrobot only: torque -k_q q2 keeping the rods aligned while swinging, N m/rad '
        '(>= 0)', 0.0, 1e4)),
    'catch_cost': (Gains.catch_cost, descriptor(
        "LQR cost-to-go x'Sx below which the LQR balances, dimensionless (> 0)", 0.0, 1e12)),
    'lqr_q': (list(Gains.lqr_q), descriptor(
        'LQR state weights of (phi1 - pi, phi2 - pi, p1, p2), per rad^2 and per '
        '(kg m^2/s)^2 (>= 0)', additional='four finite numbers >= 0')),
    'lqr_r': (Gains.lqr_r, descriptor(
        'LQR weight of each joint torque, per (N m)^2 (> 0)', 0.0, 1e6)),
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


class SwingUpNode(node.DpendNode):
    """Answers every joint_states sample of the sim with one effort command."""

    EXECUTABLE = 'swingup'
    PARAMETERS = PARAMETERS

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        accept_integers_for(self, ('energy_gain', 'elbow_stiffness', 'catch_cost', 'lqr_r',
                                   'lqr_q', 'start_torque', 'smoothing'))
        self._values = declare_all(self, PARAMETERS)
        try:
            check_mode(self._values['mode'])
            gains_of(self._values)
        except ValueError as error:
            raise StartupError(f'invalid parameter: {error}') from None
        self._sim = resolve_node_name(self, self._values['sim_node'])
        self._plant = None
        self._controller = None
        self._unanswered = None
        self._balancing = False
        self._publisher = self.create_publisher(Float64MultiArray, effort.TOPIC, 10,
                                                event_callbacks=QUIET)
        self.create_subscription(JointState, 'joint_states', self._on_state, STATE_QOS)
        # A new episode of the sim (its reset) needs a controller with no past: ~/reset.
        self.create_service(Trigger, '~/reset', self._on_reset)
        self.add_on_set_parameters_callback(self._validate)
        self.add_post_set_parameters_callback(self._apply)
        self._remote = RemoteParameters(self, self._sim, PLANT, self._on_plant,
                                        self._on_plant_change, RETRY_PERIOD, ASK_TIMEOUT,
                                        say_waiting=True)

    # The plant --------------------------------------------------------------------------

    def _on_plant(self, values):
        if any(v is None for v in values.values()):
            self.get_logger().error(f'{self._sim} lacks some of {", ".join(PLANT)}')
            return False
        self._plant = values
        self._design('read the plant from ' + self._sim)
        return True

    def _on_plant_change(self, changed):
        self._plant.update(changed)
        self._design(f'{self._sim} set ' + ', '.join(
            f'{n}={v!r}' for n, v in sorted(changed.items())))

    def _design(self, why):
        """Design the controller anew for the plant and the gains; answer a waiting sample."""
        plant = self._plant
        try:
            params = physics.Params(**{n: plant[n] for n in physics.PARAM_NAMES})
            controller = Controller(params, self._values['mode'], 1.0 / plant['publish_rate'],
                                    plant['max_effort'], gains_of(self._values))
        except (ValueError, ArithmeticError, numpy.linalg.LinAlgError) as error:
            self.get_logger().error(f'cannot design the controller ({why}): {error}; the '
                                    'previous design goes on')
            return
        self._controller = controller
        self.get_logger().info(
            f'{why}: LQR designed for {self._values["mode"]} at a '
            f'{controller.period * 1e3:g} ms period, limits {list(controller.limits)} N m')
        if self._unanswered is not None:
            self._answer(self._unanswered)

    # The loop ---------------------------------------------------------------------------

    def _on_state(self, msg):
        if self._controller is None:
            self._unanswered = msg  # answered once the design is ready
            return
        self._answer(msg)

    def _answer(self, msg):
        self._unanswered = None
        if len(msg.position) != 2 or len(msg.velocity) != 2:
            self.get_logger().warning('joint_states without two positions and velocities',
                                      throttle_duration_sec=5.0)
            return
        tau = self._controller.torques(*msg.position, *msg.velocity)
        self._publisher.publish(effort.make_command(*tau))
        if self._controller.balancing != self._balancing:
            self._balancing = self._controller.balancing
            stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
            self.get_logger().info(
                f'{"balancing with the LQR" if self._balancing else "swinging up"} '
                f'at t = {stamp:.2f} s')

    def _on_reset(self, _request, response):
        if self._controller is not None:
            self._controller.reset()
        self._balancing = False
        response.success = True
        response.message = 'the controller starts afresh: no past command is filtered'
        return response

    # Parameters -------------------------------------------------------------------------

    def _validate(self, parameters):
        candidate = dict(self._values)
        candidate.update((p.name, p.value) for p in parameters if p.name in PARAMETERS)
        try:
            check_mode(candidate['mode'])
            gains_of(candidate)
        except ValueError as error:
            return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    def _apply(self, parameters):
        changed = [p.name for p in parameters if p.name in PARAMETERS]
        self._values.update((p.name, p.value) for p in parameters if p.name in PARAMETERS)
        if changed and self._plant is not None:
            self._design('set ' + ', '.join(changed))


def main(args=None):
    """Run dpend_swingup (``ros2 run dpend_ros swingup``)."""
    node.main(SwingUpNode, NODE_NAME, args)


if __name__ == '__main__':
    main()
