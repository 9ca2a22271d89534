"""
What the controller nodes share: a design from the sim's plant, one answer a sample.

A controller node (dpend_swingup, dpend_mppi) reads the plant from the sim's parameters
(:data:`PLANT`), designs its controller from them and from its own parameters, and
answers every joint_states sample with one effort command; a change of either designs
it anew. A controller that plans ahead (``think``) plans after the answer is sent.
The samples are answered on a thread of their own (:class:`~dpend_ros.ros.node.WaitingReader`),
under a lock that the designs and resets take too.
"""

import threading

from dpend_ros.core.model import physics
from dpend_ros.ros import node
from dpend_ros.ros.node import (
    accept_integers_for, declare_all, descriptor, QUIET, RemoteParameters, resolve_node_name,
    StartupError, WaitingReader)
from dpend_ros.ros.topics import effort, joint_states
import numpy
from rcl_interfaces.msg import SetParametersResult
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

#: The sim's parameters that a controller is designed from.
PLANT = physics.PARAM_NAMES + ('max_effort', 'publish_rate')
#: Transient local and depth 1: joining a sim that waits in lockstep, the controller gets
#: the one sample that it is to answer.
STATE_QOS = joint_states.QOS
#: How often (s) the sim's parameters are asked for until they come.
RETRY_PERIOD = 1.0
#: Seconds a GetParameters request may stay unanswered before it is asked again.
ASK_TIMEOUT = 3.0
#: The ``sim_node`` parameter of every controller node: (default, descriptor).
SIM_NODE = ('dpend_sim', descriptor(
    'Node whose parameters (masses, lengths, g, damping, max_effort, publish_rate) the '
    'controller is designed from; relative names follow the namespace', read_only=True))


def balance_parameters(gains):
    """
    Return the LQR balance's parameters of a controller node: {name: (default, descriptor)}.

    :param gains: the controller's default gains, with ``catch_cost``, ``lqr_q`` and
        ``lqr_r``
    """
    return {
        'catch_cost': (gains.catch_cost, descriptor(
            "LQR cost-to-go x'Sx below which the LQR balances, dimensionless (> 0)", 0.0,
            1e12)),
        'lqr_q': (list(gains.lqr_q), descriptor(
            'LQR state weights of (phi1 - pi, phi2 - pi, p1, p2), per rad^2 and per '
            '(kg m^2/s)^2 (>= 0)', additional='four finite numbers >= 0')),
        'lqr_r': (gains.lqr_r, descriptor(
            "LQR weight of each actuated joint's torque, per (N m)^2 (> 0)", 0.0, 1e6)),
    }


class ControllerNode(node.DpendNode):
    """
    Answers every joint_states sample of the sim with one effort command.

    A subclass says what it designs: ``CONTROLLER(params, mode, period, max_effort,
    gains)`` (with ``torques``, ``reset``, ``balancing``; ``think`` optional), from its
    ``check_mode(mode)`` and ``gains_of(values)`` (each raises ValueError naming a bad
    parameter), and ``describe(controller)``, the log's line of a design. Its parameters
    must include ``mode`` and ``sim_node``.
    """

    #: The floats of PARAMETERS that an integer may stand for (``-p catch_cost:=1000``).
    FLOATS = ()
    #: Whether the controller keeps to time (``torques(..., periods=K)``): it is told how
    #: many control periods passed since the last sample it answered, by their stamps.
    TIMED = False

    def __init__(self, node_name, **kwargs):
        super().__init__(node_name, **kwargs)
        accept_integers_for(self, self.FLOATS)
        self._values = declare_all(self, self.PARAMETERS)
        try:
            self.check(self._values)
        except ValueError as error:
            raise StartupError(f'invalid parameter: {error}') from None
        self._sim = resolve_node_name(self, self._values['sim_node'])
        self._plant = None
        self._controller = None
        self._unanswered = None
        self._balancing = False
        self._last_stamp = None  # of the last sample answered (s)
        self._publisher = self.create_publisher(Float64MultiArray, effort.TOPIC, 10,
                                                event_callbacks=QUIET)
        # Held by the answer to a sample (the reader's thread) and by whatever changes the
        # controller (designs and resets, on the executor's).
        self._lock = threading.Lock()
        # A thread that waits on joint_states alone: the executor's wake, a rebuild of
        # its wait set from all of the node's entities, was much of a lockstep period.
        # Taken as bytes and read from them (joint_states.decode_bytes): rclpy's
        # conversion of each message cost about 18 us, of a lockstep period near 250 us.
        self._reader = WaitingReader(self, JointState, joint_states.TOPIC, self._on_state,
                                     STATE_QOS, raw=True, name='joint_states')
        # A new episode of the sim (its reset) needs a controller with no past: ~/reset.
        self.create_service(Trigger, '~/reset', self._on_reset)
        self.add_on_set_parameters_callback(self._validate)
        self.add_post_set_parameters_callback(self._apply)
        self._remote = RemoteParameters(self, self._sim, PLANT, self._on_plant,
                                        self._on_plant_change, RETRY_PERIOD, ASK_TIMEOUT,
                                        say_waiting=True)

    def check(self, values):
        """Raise ValueError naming a bad mode or gain of the parameter ``values``."""
        self.check_mode(values['mode'])
        self.gains_of(values)

    def design(self, params, period, max_effort, values):
        """Return the controller for the plant and the parameter ``values``."""
        return self.CONTROLLER(params, values['mode'], period, max_effort,
                               self.gains_of(values))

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
        with self._lock:
            self._design_locked(why)

    def _design_locked(self, why):
        plant = self._plant
        try:
            params = physics.Params(**{n: plant[n] for n in physics.PARAM_NAMES})
            controller = self.design(params, 1.0 / plant['publish_rate'], plant['max_effort'],
                                     self._values)
        except (ValueError, ArithmeticError, numpy.linalg.LinAlgError) as error:
            self.get_logger().error(f'cannot design the controller ({why}): {error}; the '
                                    'previous design goes on')
            return
        self._controller = controller
        self.get_logger().info(f'{why}: {self.describe(controller)}')
        if self._unanswered is not None:
            self._answer(self._unanswered)

    # The loop ---------------------------------------------------------------------------

    def _on_state(self, data, _info):
        try:
            msg = joint_states.decode_bytes(data)
        except ValueError as error:
            self.get_logger().warning(f'ignoring a joint_states message: {error}',
                                      throttle_duration_sec=5.0)
            return
        with self._lock:
            if self._controller is None:
                self._unanswered = msg  # answered once the design is ready
                return
            self._answer(msg)

    def _answer(self, msg):
        """Answer the sample ``msg``; the lock is held."""
        self._unanswered = None
        if len(msg.position) != 2 or len(msg.velocity) != 2:
            self.get_logger().warning('joint_states without two positions and velocities',
                                      throttle_duration_sec=5.0)
            return
        controller = self._controller
        if self.TIMED:
            tau = controller.torques(*msg.position, *msg.velocity,
                                     periods=self._periods(msg, controller.period))
        else:
            tau = controller.torques(*msg.position, *msg.velocity)
        self._publisher.publish(effort.command_bytes(*tau))
        think = getattr(controller, 'think', None)
        if think is not None:
            think()  # after the answer: a plan ahead is for a later period
        if controller.balancing != self._balancing:
            self._balancing = controller.balancing
            stamp = msg.stamp
            self.get_logger().info(
                f'{"balancing with the LQR" if self._balancing else "swinging up"} '
                f'at t = {stamp:.2f} s')

    def _periods(self, msg, period):
        """
        Return the control periods since the last sample answered, by the samples' stamps.

        1 in lockstep; more where samples were dropped in real time (a late controller
        takes the newest, its QoS keeping one), so that the controller keeps to time.
        """
        stamp = msg.stamp
        last, self._last_stamp = self._last_stamp, stamp
        if last is None:
            return 1
        return max(1, round((stamp - last) / period))

    def _on_reset(self, _request, response):
        with self._lock:
            if self._controller is not None:
                self._controller.reset()
            self._balancing = False
            self._last_stamp = None
        response.success = True
        response.message = f'the controller starts afresh: {self.RESET_MEANS}'
        return response

    # Parameters -------------------------------------------------------------------------

    def _validate(self, parameters):
        candidate = dict(self._values)
        candidate.update((p.name, p.value) for p in parameters if p.name in self.PARAMETERS)
        try:
            self.check(candidate)
        except ValueError as error:
            return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    def _apply(self, parameters):
        changed = [p.name for p in parameters if p.name in self.PARAMETERS]
        self._values.update((p.name, p.value) for p in parameters if p.name in self.PARAMETERS)
        if changed and self._plant is not None:
            self._design('set ' + ', '.join(changed))

    def destroy_node(self):
        self._reader.stop()
        super().destroy_node()
