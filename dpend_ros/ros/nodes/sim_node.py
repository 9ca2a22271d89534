"""
The dpend_sim node: a double pendulum stepped in real time and published over ROS.

A thin adapter: the parameters become a :class:`~dpend_ros.core.simulation.config.SimConfig`, and
the :class:`~dpend_ros.core.simulation.realtime.RealTimeLoop` that it builds is the one path to the
simulation; the samples it publishes are encoded by :mod:`dpend_ros.ros.topics`.
"""

from concurrent.futures import CancelledError
import functools
import logging
import math
import time
from typing import NamedTuple

from dpend_ros.core.model import physics, plant
from dpend_ros.core.simulation import knocks
from dpend_ros.core.simulation.config import (
    DEFAULT_VALUES as DEFAULTS, NAMES as CORE_NAMES, SimConfig
)
from dpend_ros.core.simulation.realtime import RealTimeLoop
from dpend_ros.core.validate import (
    check_names, check_nonempty, check_trail_length, check_within, DT_RANGE, MAX_GHOSTS,
    MAX_MEASUREMENT_DELAY, MAX_SEED, PUBLISH_RATE_RANGE)
from dpend_ros.ros import node
from dpend_ros.ros.node import (
    accept_integers_for, declare_all, descriptor, integer_descriptor, QUIET,
    QUIET_SUBSCRIPTION, StartupError)
from dpend_ros.ros.topics import (
    clock, diagnostics, effort, ghost_states, joint_states, knock, markers, phase_state,
    reset)
from rcl_interfaces.msg import SetParametersResult
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

NODE_NAME = 'dpend_sim'
#: joint_states' QoS and splice (:mod:`dpend_ros.ros.topics.joint_states`), by their
#: older names here.
JOINT_STATES_QOS = joint_states.QOS
joint_states_splice = joint_states.splice


#: How long (s) a reset waits for the stepping thread.
CALL_TIMEOUT = 5.0
#: How often (s) the publishers are asked whether anyone subscribes.
AUDIENCE_PERIOD = 0.1
#: Least wall time (s) between two warnings about the same bad effort command.
WARNING_PERIOD = 2.0


def _ghosts_descriptor():
    return integer_descriptor(
        'Ghost pendulums stepped beside this one, ghost k starting offset by k * '
        'ghost_offset in phi2, with the same torques and losses; published on '
        f'ghost_states and drawn in markers (0 to {MAX_GHOSTS})', 0, MAX_GHOSTS)


def _seed_descriptor():
    return integer_descriptor(
        'Seed of the measurement and torque noise; episode k draws from seed + k (the '
        'actuator on a stream of its own), so a lockstep run repeats bit for bit', 0,
        MAX_SEED)


#: The physical parameters, as the descriptors describe them (their ranges are physics').
PHYSICAL = {
    'm1': 'Mass of the upper bob, kg',
    'm2': 'Mass of the lower bob, kg',
    'l1': 'Length of the upper rod, m',
    'l2': 'Length of the lower rod, m',
    'g': 'Gravitational acceleration, m/s^2',
    'b1': 'Viscous damping at the shoulder, N m s/rad',
    'b2': 'Viscous damping at the elbow, N m s/rad',
    'cf1': 'Coulomb friction torque at the shoulder, N m, smoothed as '
           'cf1 tanh(w / friction_velocity)',
    'cf2': 'Coulomb friction torque at the elbow, N m',
    'friction_velocity': 'Joint speed over which Coulomb friction is smoothed, rad/s',
    'r1': "Distance from the shoulder to link 1's centre of mass, m; 0 puts it at the "
          "rod's end (l1), the point mass",
    'r2': "Distance from the elbow to link 2's centre of mass, m; 0 puts it at l2",
    'I1': 'Inertia of link 1 about the shoulder, kg m^2; 0 for the point mass m1 r1^2',
    'I2': 'Inertia of link 2 about the elbow, kg m^2; 0 for the point mass m2 r2^2',
    'Ir': 'Motor (rotor) inertia, kg m^2, entering the mass matrix behind the gear ratio '
          'gr as the dfki double_pendulum plant has it; 0 for none',
    'gr': 'Gear ratio of the motors (only Ir depends on it)',
}


def _physical(name, text):
    low, high = physics.PARAM_BOUNDS[name]
    if name in physics.SIGNED_NAMES:
        # Negative with allow_negative_losses: the on-set callback decides, and names why.
        return descriptor(f'{text} (>= 0, or within [{-high:g}, {high:g}] with '
                          'allow_negative_losses)', -high, high)
    # The declared range starts at 0 whatever the bound: a value at or below it reaches
    # the on-set callback, whose refusal names the bound ("must be a finite number > 0").
    return descriptor(f'{text} ({"> 0" if low else ">= 0"}; within [{low:g}, {high:g}])',
                      0.0, high)


#: name: (default, descriptor). Every float default is a float, so each is typed DOUBLE.
PARAMETERS = {
    **{name: (DEFAULTS[name], _physical(name, text)) for name, text in PHYSICAL.items()},
    'friction_shape': (DEFAULTS['friction_shape'], descriptor(
        'Shape of the smoothed Coulomb friction: tanh, cf tanh(w / friction_velocity), or '
        "atan, cf atan(w / friction_velocity), the dfki plant's cf atan(100 w) at "
        'friction_velocity 0.01', additional='one of: ' + ', '.join(physics.FRICTION_SHAPES))),
    'allow_negative_losses': (DEFAULTS['allow_negative_losses'], descriptor(
        'Accept negative damping b1, b2 and friction cf1, cf2, which put energy in, as the '
        'RealAIGym robustness batteries vary them through 0; W still balances H - H0')),
    'plant_file': ('', descriptor(
        'A dfki double_pendulum model_parameters.yml, or a shipped design: '
        + ', '.join(plant.DESIGNS) + '. At startup its values (with the atan friction '
        'shape, and max_effort from tl1, tl2) replace the defaults of the plant '
        'parameters; parameters given with -p or a params file still win', read_only=True)),
    'initial_phi1': (DEFAULTS['initial_phi1'], descriptor(
        'Initial angle of the upper rod from the downward vertical, rad, CCW positive; '
        'applies at the next reset')),
    'initial_phi2': (DEFAULTS['initial_phi2'], descriptor(
        'Initial angle of the lower rod from the downward vertical, rad, CCW positive; '
        'applies at the next reset')),
    'initial_omega1': (DEFAULTS['initial_omega1'], descriptor(
        'Initial angular velocity of the upper rod, rad/s; applies at the next reset')),
    'initial_omega2': (DEFAULTS['initial_omega2'], descriptor(
        'Initial angular velocity of the lower rod, rad/s; applies at the next reset')),
    'dt': (DEFAULTS['dt'], descriptor(
        f'Integration step, s (> 0; within [{DT_RANGE[0]:g}, {DT_RANGE[1]:g}])', 0.0,
        DT_RANGE[1])),
    'publish_rate': (DEFAULTS['publish_rate'], descriptor(
        'Published samples per simulated second, Hz (> 0, at most 1/dt; within '
        f'[{PUBLISH_RATE_RANGE[0]:g}, {PUBLISH_RATE_RANGE[1]:g}]); equals wall-clock Hz '
        'at real_time_factor 1', 0.0, PUBLISH_RATE_RANGE[1])),
    'real_time_factor': (DEFAULTS['real_time_factor'], descriptor(
        'Simulated seconds per wall-clock second; 0 runs as fast as possible', 0.0, 1e3)),
    'integrator': (DEFAULTS['integrator'], descriptor(
        'Integrator: rk4 (classical Runge-Kutta), gl4 (symplectic Gauss-Legendre) or '
        "rk4_joint (the RealAIGym protocol's RK4 on the joint state)",
        additional='one of: ' + ', '.join(sorted(physics.INTEGRATORS)))),
    'publish_clock': (True, descriptor(
        'Publish the simulated time on /clock, for nodes with use_sim_time, unless another '
        'node publishes /clock already (one clock for the graph)')),
    'joint_names': (['joint1', 'joint2'], descriptor(
        'Names of the upper and lower joints in joint_states', additional='two names')),
    'frame_id': ('', descriptor('header.frame_id of joint_states')),
    'max_effort': (DEFAULTS['max_effort'], descriptor(
        'Torque limits [tau1_max, tau2_max] at the shoulder and the elbow, N m (>= 0); '
        'commands beyond them are clamped, and 0 makes a joint passive',
        additional='two finite numbers >= 0')),
    'lockstep': (DEFAULTS['lockstep'], descriptor(
        'Wait at each published sample for one effort_commands message, which drives the '
        'period to the next sample (1 / publish_rate); real_time_factor still caps the '
        'pace, and command_timeout does not apply')),
    'lockstep_timeout': (DEFAULTS['lockstep_timeout'], descriptor(
        'Wall time without a command in lockstep before a "waiting for effort_commands" '
        'warning, s (> 0); the sim keeps waiting and never guesses a torque', 0.0, 1e3)),
    'paused': (DEFAULTS['paused'], descriptor(
        'Freeze simulated time and publishing; resuming goes on from the same state and '
        'time without catching up the pause. Resets and parameter sets still apply')),
    'fixed_frame': (markers.DEFAULT_FIXED_FRAME, descriptor(
        'Frame of the markers topic (the pivot is at its origin, z up)')),
    'trail_length': (markers.DEFAULT_TRAIL_LENGTH, descriptor(
        'Simulated time covered by the trail of the lower bob in markers, s (>= 0; 0 '
        'draws none)', 0.0, 600.0)),
    'ghosts': (DEFAULTS['ghosts'], _ghosts_descriptor()),
    'ghost_offset': (DEFAULTS['ghost_offset'], descriptor(
        'Offset in phi2 between two ghosts at their start, rad; they restart from the '
        'state in force when either ghost parameter changes, and from the initial '
        'conditions at each reset', -1.0, 1.0)),
    'measurement_noise': (DEFAULTS['measurement_noise'], descriptor(
        'Gaussian noise on joint_states, sigmas [q1, q2, dq1, dq2] in rad and rad/s on the '
        "encoders' coordinates (the shoulder's angle, the elbow's relative angle, their "
        'rates); phase_state keeps the true state, and its *_measured fields the reading',
        additional='four finite numbers >= 0')),
    'measurement_delay': (DEFAULTS['measurement_delay'], descriptor(
        'Delay of joint_states behind the true state, s, in whole sample periods '
        '(1 / publish_rate); 0 for none', 0.0, MAX_MEASUREMENT_DELAY)),
    'noise_seed': (DEFAULTS['noise_seed'], _seed_descriptor()),
    'torque_response': (DEFAULTS['torque_response'], descriptor(
        "The actuator's first-order response k, once a step: u <- u_last + k (u - u_last) "
        "(the dfki simulator's; 1 is ideal, below 1 slow, above 1 overshooting)", 1e-9,
        2.0, additional='0 < k <= 2')),
    'torque_noise': (DEFAULTS['torque_noise'], descriptor(
        'Gaussian noise on the applied torques, sigmas [tau1, tau2] in N m, drawn each step '
        "before the clamp to max_effort; phase_state's *_applied fields tell the result",
        additional='two finite numbers >= 0')),
    'perturbations': (DEFAULTS['perturbations'], descriptor(
        'Gaussian torque pulses added after the clamp, flat groups of four: time (s from '
        "the episode's start), width (s, > 0), amplitude (N m), joint (0.0 shoulder, 1.0 "
        'elbow); [] for none', additional='groups of four numbers')),
    'command_timeout': (DEFAULTS['command_timeout'], descriptor(
        'Simulated time without an effort command after which the torques return to '
        'zero, s (>= 0; 0 holds the last command forever)', 0.0, 1e6)),
    'knock_effort': (knocks.EFFORT, descriptor(
        'Torque limit of a knock (the knock topic) on each joint, whatever max_effort, '
        "N m (RealAIGym v3's 6)", 0.0, 1e3)),
    'knock_length': (knocks.LENGTH, descriptor(
        'How long a knock drives the pendulum towards its target at least, s '
        "(RealAIGym v3's 0.2)", 1e-6, 60.0)),
}
#: Parameters that take integers for doubles (``-p m2:=2``), see accept_integers_for.
FLOATS = tuple(name for name, (default, _desc) in PARAMETERS.items()
               if isinstance(default, float)) + (
    'max_effort', 'measurement_noise', 'torque_noise', 'perturbations')
#: The parameters that only this node uses: how the samples are labelled and drawn.
LABELS = tuple(name for name in PARAMETERS if name not in CORE_NAMES)


def with_plant_file(node_, specs):
    """
    Return ``specs`` with the defaults that the node's plant_file sets, declaring it.

    The file's values become defaults, so that an override of one parameter (``-p
    Ir:=0.0``, as the leaderboards' plants are the design less some losses) still wins.

    :raises StartupError: naming the file and what is wrong with it
    """
    default, desc = specs['plant_file']
    source = declare_all(node_, {'plant_file': (default, desc)})['plant_file']
    if not source:
        return {name: spec for name, spec in specs.items() if name != 'plant_file'}
    try:
        values = plant.plant_values(source)
    except ValueError as error:
        raise StartupError(f'plant_file: {error}') from None
    return {name: (values.get(name, default), desc)
            for name, (default, desc) in specs.items() if name != 'plant_file'}


def check_config(values):
    """
    Validate a full set of parameter values; raise ValueError naming the problem.

    Returns the :class:`~dpend_ros.core.simulation.config.SimConfig` they describe.
    """
    config = SimConfig.from_values(values)
    check_names('joint_names', values['joint_names'])
    check_trail_length(values['trail_length'])
    check_nonempty('fixed_frame', values['fixed_frame'], 'frame name')
    check_within('knock_effort', values['knock_effort'], 0.0, 1e3, 'N m')
    check_within('knock_length', values['knock_length'], 1e-6, 60.0, 's')
    return config


class Audience(NamedTuple):
    """Which topics have someone to read them, refreshed every AUDIENCE_PERIOD."""

    hamiltonian: bool
    clock: bool
    markers: bool


def stamp_parts(t):
    """Return (sec, nanosec) of builtin_interfaces/Time for a simulated time t (s) >= 0."""
    return divmod(round(t * 1e9), 1_000_000_000)


class SimNode(node.DpendNode):
    """Adapter between ROS and :class:`dpend_ros.core.simulation.realtime.RealTimeLoop`."""

    EXECUTABLE = 'sim'
    PARAMETERS = PARAMETERS

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        accept_integers_for(self, FLOATS)
        self._values = declare_all(self, with_plant_file(self, PARAMETERS))
        try:
            config = check_config(self._values)
        except ValueError as error:
            raise StartupError(f'invalid parameter: {error}') from None
        v = self._values

        # Volatile subscribers (robot_state_publisher, `ros2 topic echo`) match too.
        publish = functools.partial(self.create_publisher, event_callbacks=QUIET)
        self._joint_pub = publish(JointState, joint_states.TOPIC, joint_states.QOS)
        self._energy_pub = publish(Float64, 'hamiltonian', 10)
        self._phase_pub = publish(Float64MultiArray, phase_state.TOPIC, phase_state.qos())
        # /clock only while no other node publishes it (and publish_clock is true).
        self._one_clock = clock.OneClock(self, v['publish_clock'], event_callbacks=QUIET)
        self._clock_pub = None
        self._marker_pub = publish(MarkerArray, markers.TOPIC, markers.qos())
        self._ghost_pub = publish(Float64MultiArray, ghost_states.TOPIC, ghost_states.qos())
        self._ghost_msg = ghost_states.make_message()
        self._diagnostics_pub = publish(diagnostics.TYPE, diagnostics.TOPIC, diagnostics.qos())
        self._diagnostics_msg = diagnostics.make_message()
        self._painter = markers.Painter(v['fixed_frame'], v['trail_length'])
        self._markers = markers.Pacer()
        # The messages are reused, and only the loop's thread touches them.
        self._joint_splice = None  # made by _label
        self._energy_msg = Float64()
        self._clock_msg = clock.TYPE()
        self._phase_encoder = phase_state.RawEncoder(phase_state.source_name(self))
        self._label(v)
        self._audience = Audience(False, False, False)
        self._audience_checked = -1.0
        self._bad_commands = 0
        self._last_warned = {}

        self._loop = RealTimeLoop.from_config(config, self._publish, self._log)
        self.create_service(Trigger, reset.SERVICE, self._on_reset)
        # Named before the listener starts: its thread may hand on a command at once.
        self._effort_topic = self.resolve_topic_name(effort.TOPIC)
        self._effort = effort.Listener(self, self._on_effort)
        self._knock_sub = self.create_subscription(
            Float64MultiArray, knock.TOPIC, self._on_knock, knock.qos(),
            event_callbacks=QUIET_SUBSCRIPTION)
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self._crash = self.create_guard_condition(self._raise_crash)
        self._loop.start(on_crash=lambda _error: self._crash.trigger(),
                         on_health=self._publish_health)
        params = config.params
        self.get_logger().info(
            f'simulating m1={params.m1} kg, m2={params.m2} kg, l1={params.l1} m, '
            f'l2={params.l2} m, g={params.g} m/s^2 with {config.integrator} at '
            f'dt={config.dt} s, {config.publish_rate} samples/s, real_time_factor '
            f'{config.real_time_factor}')

    def destroy_node(self):
        self._effort.stop()
        self._loop.stop()
        super().destroy_node()

    def _raise_crash(self):
        raise RuntimeError('the stepping thread failed') from self._loop.error

    def _log(self, level, text):
        # One call site per severity: rclpy refuses a call site whose severity changes.
        logger = self.get_logger()
        if level >= logging.ERROR:
            logger.error(text)
        elif level >= logging.WARNING:
            logger.warning(text)
        else:
            logger.info(text)

    # Publishing, on the loop's thread -----------------------------------------------

    def _label(self, values):
        self._joint_splice = joint_states.splice(values['joint_names'], values['frame_id'])
        self._knock_settings = (values['knock_effort'], values['knock_length'])
        self._publish_clock = values['publish_clock']

    def _refresh_audience(self):
        # Building and sending messages that no one subscribes to is most of the cost of a
        # sample at real_time_factor 0. A subscriber that has just matched is served within
        # AUDIENCE_PERIOD; it could not have had the samples before its match anyway.
        # phase_state and joint_states go out always: their transient-local histories are
        # how a late recorder gets the run from sample 0, and a late subscriber the
        # current state (never a stale one, kept from when it was last published).
        self._clock_pub = self._one_clock.check(time.monotonic(), self._publish_clock)
        self._audience = Audience(
            hamiltonian=self._energy_pub.get_subscription_count() > 0,
            clock=self._clock_pub is not None and self._clock_pub.get_subscription_count() > 0,
            markers=self._marker_pub.get_subscription_count() > 0)
        if not self._audience.markers:
            self._painter.clear()

    def _publish(self, sample):
        now = time.monotonic()
        if now - self._audience_checked >= AUDIENCE_PERIOD:
            self._audience_checked = now
            self._refresh_audience()
        sec, nanosec = stamp_parts(sample.t)
        audience = self._audience
        # What a controller sees: the sensor's reading (the true state when ideal).
        measured = sample.measured
        self._joint_pub.publish(self._joint_splice.encode(
            (sec, nanosec), measured[:2], measured[2:], sample.tau))
        if audience.hamiltonian:
            self._energy_msg.data = sample.hamiltonian
            self._energy_pub.publish(self._energy_msg)
        self._phase_pub.publish(self._phase_encoder.encode(sample))
        if sample.ghosts:
            self._ghost_pub.publish(
                ghost_states.encode(self._ghost_msg, sample.t, sample.ghosts))
        if audience.clock:
            self._clock_msg.clock.sec = sec
            self._clock_msg.clock.nanosec = nanosec
            self._clock_pub.publish(self._clock_msg)
        if audience.markers:
            # Every sample feeds the trail; the markers go out at a display rate.
            self._painter.add(sample)
            if self._markers.due(now):
                self._marker_pub.publish(self._painter.paint(sample, sec, nanosec))

    def _publish_health(self, health):
        # On the loop's thread, once a second.
        self._diagnostics_pub.publish(diagnostics.encode(
            self._diagnostics_msg, health, f'{self.get_fully_qualified_name()}: simulation',
            self.get_clock().now().to_msg()))

    # Effort commands ----------------------------------------------------------------

    def _on_effort(self, data):
        try:
            tau = effort.parse_effort_bytes(data)
        except ValueError as error:
            self._bad_commands += 1
            if self._should_warn(str(error)):
                self.get_logger().warning(
                    f'ignoring an effort command on {self._effort_topic}: '
                    f'{error}; the torques in force go on ({self._bad_commands} ignored '
                    'so far)')
            return
        # The loop clamps it once, warns about a clamp and counts it. In lockstep, when
        # the period is due, it is stepped right here: a hand-over to the loop's thread
        # costs more than the period itself (docs/control.md).
        if self._loop.effort_inline(tau) is None:
            self._loop.call(functools.partial(self._loop.effort, tau))

    def _on_knock(self, msg):
        try:
            q1, q2, at = knock.parse(msg)
        except ValueError as error:
            if self._should_warn(str(error)):
                self.get_logger().warning(f'ignoring a knock on {self._knock_sub.topic_name}: '
                                          f'{error}')
            return
        effort_limit, length = self._knock_settings
        self._loop.call(functools.partial(self._loop.knock, q1, q2, at, effort_limit, length))

    def _should_warn(self, problem):
        """Throttle warnings per problem, so that one noisy mistake hides no other."""
        now = time.monotonic()
        if now - self._last_warned.get(problem, -math.inf) < WARNING_PERIOD:
            return False
        if len(self._last_warned) > 100:
            self._last_warned.clear()  # bounded: problems can carry numbers
        self._last_warned[problem] = now
        return True

    # Parameters and services --------------------------------------------------------

    def _validate_parameters(self, parameters):
        candidate = dict(self._values)
        candidate.update((p.name, p.value) for p in parameters if p.name in PARAMETERS)
        try:
            check_config(candidate)
        except ValueError as error:
            return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    def _apply_parameters(self, parameters):
        changed = {p.name for p in parameters if p.name in PARAMETERS}
        if not changed:
            return
        # Arrays arrive as array('d'); lists read better in the log and compare as lists.
        self._values.update((p.name, list(p.value) if hasattr(p.value, 'typecode') else p.value)
                            for p in parameters if p.name in PARAMETERS)
        values = dict(self._values)
        text = ', '.join(f'{n}={values[n]!r}' for n in sorted(changed))
        future = self._loop.call(functools.partial(self._apply, changed, values))
        future.add_done_callback(functools.partial(self._report_applied, text))

    def _report_applied(self, text, future):
        # Runs once the loop's thread has applied (or failed to apply) the values.
        if future.cancelled():
            return
        error = future.exception()
        if error is None:
            self.get_logger().info(f'parameters set: {text}')
        else:
            self.get_logger().error(f'could not apply {text}: {error!r}')

    def _apply(self, changed, values):
        """Apply validated parameter values, on the loop's thread, from the next step."""
        self._loop.configure(check_config(values), changed)
        if changed & set(LABELS):
            self._label(values)
            self._painter.configure(values['fixed_frame'], values['trail_length'])
        self._audience_checked = -1.0

    def _reset(self):
        sample, initial = self._loop.reset()
        self._publish(sample)
        return sample, initial

    def _on_reset(self, _request, response):
        try:
            sample, i = self._loop.call(self._reset).result(timeout=CALL_TIMEOUT)
        except (TimeoutError, CancelledError):
            response.success = False
            response.message = f'the simulation did not answer within {CALL_TIMEOUT} s'
            return response
        p1, p2 = sample.state[2:]
        response.success = True
        response.message = reset.reply(
            sample.t, sample.episode,
            f'phi1={i.phi1!r} rad, phi2={i.phi2!r} rad, '
            f'omega1={i.omega1!r} rad/s, omega2={i.omega2!r} rad/s, '
            f'p1={p1!r} kg m^2/s, p2={p2!r} kg m^2/s, H={sample.hamiltonian!r} J')
        self.get_logger().info(response.message)
        return response


def main(args=None):
    """Run dpend_sim (``ros2 run dpend_ros sim``)."""
    node.main(SimNode, NODE_NAME, args)


if __name__ == '__main__':
    main()
