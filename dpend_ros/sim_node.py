"""The dpend_sim node: a double pendulum stepped in real time and published over ROS."""

import math
import signal
import sys
import time

from builtin_interfaces.msg import Time
from dpend_ros import physics
from dpend_ros.ros_params import accept_integers_for, declare_all, descriptor, StartupError
from dpend_ros.simulation import (
    check_publish_rate, check_real_time_factor, InitialConditions, Pacer, SAMPLE_FIELDS,
    Simulation)
from rcl_interfaces.msg import SetParametersResult
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension
from std_srvs.srv import Trigger

NODE_NAME = 'dpend_sim'

#: Topic of the full canonical state, one message per published sample (for the recorder).
PHASE_STATE_TOPIC = 'phase_state'
#: The phase_state layout's single dimension carries the field names, so that a reader can
#: check what it reads instead of trusting an index.
PHASE_STATE_LABEL = ','.join(SAMPLE_FIELDS)

#: Depth of the phase_state history: 2 s at 1 kHz, so a reliable reader that stalls
#: briefly still gets every sample resent.
PHASE_STATE_DEPTH = 2000

#: Wall time (s) one timer callback may spend stepping before it yields to the executor,
#: so that parameter sets and resets are answered promptly even at real_time_factor 0.
TICK_BUDGET = 0.02
#: Steps between two looks at the wall clock inside a callback.
CHUNK_STEPS = 100
#: A backlog longer than this (s of wall time) means the machine is not keeping up.
LAG_WARNING = 0.1
#: A backlog longer than this (s of wall time) is dropped rather than caught up in a burst.
MAX_LAG = 0.5
#: Period (s) of the INFO status line and of the can't-keep-up warning.
STATUS_PERIOD = 5.0
#: Shortest timer period (s): faster sample rates publish several samples per tick.
MIN_TICK = 1e-3

PHYSICAL = ('m1', 'm2', 'l1', 'l2', 'g')
INITIAL = ('initial_phi1', 'initial_phi2', 'initial_omega1', 'initial_omega2')
TIMING = ('dt', 'publish_rate', 'real_time_factor')

#: name: (default, descriptor). Every float default is a float, so each is typed DOUBLE.
PARAMETERS = {
    'm1': (physics.DEFAULT_M1, descriptor('Mass of the upper bob, kg (> 0)', 0.0, 1e3)),
    'm2': (physics.DEFAULT_M2, descriptor('Mass of the lower bob, kg (> 0)', 0.0, 1e3)),
    'l1': (physics.DEFAULT_L1, descriptor('Length of the upper rod, m (> 0)', 0.0, 1e3)),
    'l2': (physics.DEFAULT_L2, descriptor('Length of the lower rod, m (> 0)', 0.0, 1e3)),
    'g': (physics.DEFAULT_G, descriptor('Gravitational acceleration, m/s^2 (>= 0)', 0.0, 1e3)),
    'initial_phi1': (2.0, descriptor(
        'Initial angle of the upper rod from the downward vertical, rad, CCW positive; '
        'applies at the next reset')),
    'initial_phi2': (2.5, descriptor(
        'Initial angle of the lower rod from the downward vertical, rad, CCW positive; '
        'applies at the next reset')),
    'initial_omega1': (0.0, descriptor(
        'Initial angular velocity of the upper rod, rad/s; applies at the next reset')),
    'initial_omega2': (0.0, descriptor(
        'Initial angular velocity of the lower rod, rad/s; applies at the next reset')),
    'dt': (1e-3, descriptor('Integration step, s (> 0)', 0.0, 0.1)),
    'publish_rate': (100.0, descriptor(
        'Published samples per simulated second, Hz (> 0, at most 1/dt); equals '
        'wall-clock Hz at real_time_factor 1', 0.0, 1e4)),
    'real_time_factor': (1.0, descriptor(
        'Simulated seconds per wall-clock second; 0 runs as fast as possible', 0.0, 1e3)),
    'integrator': (physics.DEFAULT_INTEGRATOR, descriptor(
        'Integrator: rk4 (classical Runge-Kutta) or gl4 (symplectic Gauss-Legendre)',
        additional='one of: ' + ', '.join(sorted(physics.INTEGRATORS)))),
    'publish_clock': (True, descriptor(
        'Publish the simulated time on /clock, for nodes with use_sim_time')),
    'joint_names': (['joint1', 'joint2'], descriptor(
        'Names of the upper and lower joints in joint_states', additional='two names')),
    'frame_id': ('', descriptor('header.frame_id of joint_states')),
}
FLOATS = PHYSICAL + INITIAL + TIMING


def check_config(values):
    """
    Validate a full set of parameter values; raise ValueError naming the problem.

    Returns the physics.Params, InitialConditions and real_time_factor they describe.
    """
    for name in FLOATS:
        value = values[name]
        if not isinstance(value, float) or not math.isfinite(value):
            raise ValueError(f'{name} must be a finite number, got {value!r}')
    params = physics.Params(*(values[name] for name in PHYSICAL))
    initial = InitialConditions(*(values[name] for name in INITIAL))
    physics.make_stepper(values['integrator'], params, values['dt'])
    check_publish_rate(values['publish_rate'], values['dt'])
    rtf = check_real_time_factor(values['real_time_factor'])
    names = values['joint_names']
    if len(names) != 2 or not all(names) or names[0] == names[1]:
        raise ValueError(f'joint_names must be two different non-empty names, got {names!r}')
    return params, initial, rtf


def to_stamp(t):
    """builtin_interfaces/Time for a simulated time t (s) >= 0."""
    ns = round(t * 1e9)
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


class SimNode(Node):
    """Adapter between ROS and :class:`dpend_ros.simulation.Simulation`."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        accept_integers_for(self, FLOATS)
        self._values = declare_all(self, PARAMETERS)
        try:
            params, initial, rtf = check_config(self._values)
        except ValueError as error:
            raise StartupError(f'invalid parameter: {error}') from None
        v = self._values
        self._sim = Simulation(params, initial, v['dt'], v['publish_rate'], v['integrator'])

        self._joint_pub = self.create_publisher(JointState, 'joint_states', 10)
        self._energy_pub = self.create_publisher(Float64, 'hamiltonian', 10)
        self._phase_pub = self.create_publisher(
            Float64MultiArray, PHASE_STATE_TOPIC,
            QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=PHASE_STATE_DEPTH,
                       reliability=ReliabilityPolicy.RELIABLE))
        self._clock_pub = self.create_publisher(ClockMsg, '/clock', 10)
        self._joint_msg = JointState()
        self._phase_msg = Float64MultiArray()
        self._phase_msg.layout.dim = [MultiArrayDimension(
            label=PHASE_STATE_LABEL, size=len(SAMPLE_FIELDS), stride=len(SAMPLE_FIELDS))]
        self.create_service(Trigger, 'reset', self._on_reset)

        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)

        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        now = time.monotonic()
        self._pacer = Pacer(rtf, now, self._sim.time)
        self._window = (now, self._sim.time)
        self._last_warning = -math.inf
        self._publish(self._sim.sample())
        self._timer = self.create_timer(self._tick_period(), self._tick, clock=self._steady)
        self.create_timer(STATUS_PERIOD, self._log_status, clock=self._steady)
        self.get_logger().info(
            f'simulating m1={params.m1} kg, m2={params.m2} kg, l1={params.l1} m, '
            f'l2={params.l2} m, g={params.g} m/s^2 with {v["integrator"]} at dt={v["dt"]} s, '
            f'{v["publish_rate"]} samples/s, real_time_factor {rtf}')

    # Stepping -----------------------------------------------------------------------

    def _tick_period(self):
        rtf = self._pacer.real_time_factor
        if rtf == 0.0:
            return 0.0
        return max(MIN_TICK, 1.0 / (self._sim.publish_rate * rtf))

    def _tick(self):
        self._advance_to_now()

    def _advance_to_now(self):
        try:
            self._run_until(time.monotonic())
        except physics.ConvergenceError as error:
            # Keep the last good state and stay responsive, so the user can lower dt.
            self.get_logger().error(f'{error}; the simulation is paused',
                                    throttle_duration_sec=STATUS_PERIOD)

    def _run_until(self, wall):
        """Step to the simulated time due at wall time ``wall``, within one budget."""
        target = self._pacer.target(wall)
        deadline = time.monotonic() + TICK_BUDGET
        while True:
            for sample in self._sim.advance(target, CHUNK_STEPS):
                self._publish(sample)
            if self._sim.time + self._sim.dt > target or time.monotonic() > deadline:
                break
        if math.isfinite(target):
            self._check_lag(target, wall)

    def _check_lag(self, target, wall):
        rtf = self._pacer.real_time_factor
        lag = (target - self._sim.time) / rtf
        if lag <= max(LAG_WARNING, 2.0 * self._tick_period()):
            return
        if wall - self._last_warning >= STATUS_PERIOD:
            self._last_warning = wall
            self.get_logger().warning(
                f'cannot keep up: achieved real-time factor {self._achieved(wall):.3f} of '
                f'{rtf} requested')
        if lag > MAX_LAG:
            # Catching up a long stall in one burst would publish a flood of samples.
            self._pacer.anchor(wall, self._sim.time)

    def _catch_up(self):
        """Bring the state up to now, so that a change applies from the next step."""
        if self._pacer.real_time_factor > 0.0:
            self._advance_to_now()

    def _restart_pacing(self):
        now = time.monotonic()
        self._pacer.anchor(now, self._sim.time)
        self._window = (now, self._sim.time)
        self._timer.timer_period_ns = int(self._tick_period() * 1e9)
        self._timer.reset()

    def _achieved(self, wall):
        wall0, sim0 = self._window
        return (self._sim.time - sim0) / (wall - wall0) if wall > wall0 else 0.0

    def _log_status(self):
        wall = time.monotonic()
        sim = self._sim
        self.get_logger().info(
            f'sim time {sim.time:.3f} s, real-time factor {self._achieved(wall):.3f}, '
            f'H - H0 = {physics.hamiltonian(sim.state, sim.params) - sim.h0:.3e} J '
            f'(episode {sim.episode})')
        self._window = (wall, sim.time)

    # Publishing ---------------------------------------------------------------------

    def _publish(self, sample):
        stamp = to_stamp(sample.t)
        msg = self._joint_msg
        msg.header.stamp = stamp
        msg.header.frame_id = self._values['frame_id']
        msg.name = self._values['joint_names']
        msg.position = sample.state[:2]
        msg.velocity = sample.omega
        self._joint_pub.publish(msg)
        self._energy_pub.publish(Float64(data=sample.hamiltonian))
        self._phase_msg.data = sample.as_row()
        self._phase_pub.publish(self._phase_msg)
        if self._values['publish_clock']:
            self._clock_pub.publish(ClockMsg(clock=stamp))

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
        self._catch_up()
        self._values.update((p.name, p.value) for p in parameters if p.name in PARAMETERS)
        v = self._values
        params, initial, rtf = check_config(v)
        if changed & set(PHYSICAL):
            self._sim.set_params(params)
        if 'integrator' in changed:
            self._sim.set_integrator(v['integrator'])
        self._sim.initial = initial
        if changed & set(TIMING):
            if changed & {'dt', 'publish_rate'}:
                self._sim.retime(v['dt'], v['publish_rate'])
            self._pacer.real_time_factor = rtf
            self._restart_pacing()
        self.get_logger().info(
            'parameters set: ' + ', '.join(f'{n}={v[n]!r}' for n in sorted(changed)))

    def _on_reset(self, _request, response):
        self._catch_up()
        sample = self._sim.reset()
        self._restart_pacing()
        self._publish(sample)
        i = self._sim.initial
        p1, p2 = sample.state[2:]
        response.success = True
        response.message = (
            f'reset at t={sample.t!r} s (episode {sample.episode}): '
            f'phi1={i.phi1!r} rad, phi2={i.phi2!r} rad, '
            f'omega1={i.omega1!r} rad/s, omega2={i.omega2!r} rad/s, '
            f'p1={p1!r} kg m^2/s, p2={p2!r} kg m^2/s, H={sample.hamiltonian!r} J')
        self.get_logger().info(response.message)
        return response


def main(args=None):
    # rclpy's own handlers shut the context down from another thread, racing the executor
    # into an RCLError traceback ("failed to initialize wait set"). A KeyboardInterrupt in
    # the main thread ends spin() cleanly instead, for SIGTERM as for SIGINT; setting SIGINT
    # too undoes the SIG_IGN a shell gives to background jobs.
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.default_int_handler)
    try:
        node = SimNode()
    except StartupError as error:
        print(f'{NODE_NAME}: {error}', file=sys.stderr)
        rclpy.try_shutdown()
        sys.exit(1)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
