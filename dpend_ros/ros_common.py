"""Helpers shared by the dpend_ros nodes: parameters, start-up errors and signals."""

import os
import signal
import sys
import threading
import time

from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, ParameterEvent
from rcl_interfaces.srv import GetParameters
import rclpy
from rclpy.exceptions import ParameterException
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.signals import SignalHandlerOptions


class StartupError(Exception):
    """A user's mistake found at start-up: printed as one line, then a non-zero exit."""


def descriptor(description, low=None, high=None, read_only=False, additional=''):
    """Build a ParameterDescriptor, with a closed FloatingPointRange when ``low`` is given."""
    desc = ParameterDescriptor(description=description, read_only=read_only,
                               additional_constraints=additional)
    if low is not None:
        desc.floating_point_range = [
            FloatingPointRange(from_value=float(low), to_value=float(high), step=0.0)]
    return desc


#: Private rclpy state that accept_integers_for relies on (rclpy 7.x, Jazzy);
#: test_ros_common fails loudly if it moves.
OVERRIDES_ATTRIBUTE = '_parameter_overrides'


def _as_double(parameter):
    if parameter.type_ == Parameter.Type.INTEGER:
        return Parameter(parameter.name, Parameter.Type.DOUBLE, float(parameter.value))
    if parameter.type_ == Parameter.Type.INTEGER_ARRAY:
        return Parameter(parameter.name, Parameter.Type.DOUBLE_ARRAY,
                         [float(v) for v in parameter.value])
    return parameter


def accept_integers_for(node, float_names):
    """
    Let integers stand for the float (and float array) parameters ``float_names``.

    People type ``ros2 param set /dpend_sim m2 2``, ``-p m2:=2`` and
    ``max_effort:=[0, 5]``; ROS would refuse them as the wrong type. Converting in the
    pre-set callback keeps the parameters statically typed as doubles. Call this before
    declaring the parameters.
    """
    float_names = frozenset(float_names)

    def convert(parameters):
        return [_as_double(p) if p.name in float_names else p for p in parameters]

    node.add_pre_set_parameters_callback(convert)
    # Overrides from the command line and params files bypass the pre-set callback at
    # declaration; rclpy keeps them in this dict (rclpy 7.x, Jazzy).
    overrides = getattr(node, OVERRIDES_ATTRIBUTE, None)
    if isinstance(overrides, dict):
        for name in float_names & overrides.keys():
            overrides[name] = _as_double(overrides[name])
    else:
        node.get_logger().warning(
            f'rclpy has no dict {OVERRIDES_ATTRIBUTE}: integers given on the command line '
            'for float parameters will be refused')


def declare_all(node, specs):
    """
    Declare ``{name: (default, descriptor)}`` and return ``{name: value}``.

    :raises StartupError: when an override has the wrong type or is out of range
    """
    values = {}
    for name, (default, desc) in specs.items():
        try:
            values[name] = node.declare_parameter(name, default, desc).value
        except ParameterException as error:
            raise StartupError(f'parameter {name}: {error.args[0]}') from None
    return values


class InterruptOnce:
    """
    A SIGINT and SIGTERM handler that raises KeyboardInterrupt the first time only.

    `ros2 launch` forwards a terminal's Ctrl-C to nodes that the terminal has already
    signalled (they share its process group), so each node gets SIGINT twice. A second
    KeyboardInterrupt raised inside destroy_node would print a traceback and cut the
    clean-up short; later signals are therefore only counted.
    """

    def __init__(self):
        self.received = 0

    def __call__(self, _signum, _frame):
        self.received += 1
        if self.received == 1:
            raise KeyboardInterrupt


def handle_signals(node, handler):
    """
    Run ``handler`` on SIGINT and SIGTERM, and wake the node's executor at once.

    A Python signal handler runs only when the main thread runs Python code again, and
    rcl_wait does not return for a signal. The wakeup fd is written by the C-level handler
    the moment the signal arrives; a small thread relays that to a guard condition, so the
    executor wakes without polling. rclpy's own handlers are not used: they shut the
    context down from another thread, racing the executor into an RCLError traceback.
    """
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, handler)
    read_fd, write_fd = os.pipe()
    os.set_blocking(write_fd, False)
    signal.set_wakeup_fd(write_fd, warn_on_full_buffer=False)
    guard = node.create_guard_condition(lambda: None)

    def relay():
        try:
            while os.read(read_fd, 1):
                guard.trigger()
        except Exception:  # the node is gone: there is nothing left to wake
            pass

    threading.Thread(target=relay, name='signal_relay', daemon=True).start()


def init_node(node_class, name, args=None):
    """
    Initialise rclpy without its signal handlers (see handle_signals) and build the node.

    A :class:`StartupError` is the user's mistake: one line on stderr and exit code 1.
    """
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    try:
        return node_class()
    except StartupError as error:
        print(f'{name}: {error}', file=sys.stderr)
        rclpy.try_shutdown()
        sys.exit(1)


def resolve_node_name(node, name):
    """Return the node name ``name``, relative to ``node``'s namespace unless it starts /."""
    if name.startswith('/'):
        return name
    return f"{node.get_namespace().rstrip('/')}/{name}"


class RemoteParameters:
    """
    Read some parameters of another node, asking until they come, then follow them.

    ``on_read(values)`` gets ``{name: value}`` (None for a name the node lacks) when the
    GetParameters answer comes, and may return False to refuse it, to be asked again.
    After that, ``on_change(changed)`` gets ``{name: value}`` of each change that
    /parameter_events reports for the node. A request unanswered for ``ask_timeout`` s
    is sent again: one sent just as the service is discovered can be lost before the
    reply reader has matched, and its future would never complete.
    """

    def __init__(self, node, target, names, on_read, on_change, retry_period, ask_timeout,
                 say_waiting=False):
        self.target = target
        self._node = node
        self._names = tuple(names)
        self._on_read = on_read
        self._on_change = on_change
        self._ask_timeout = ask_timeout
        self._say_waiting = say_waiting
        self._asking = None  # (future, monotonic time asked) while a request is out
        self._read = False
        self._client = node.create_client(GetParameters, f'{target}/get_parameters')
        node.create_subscription(ParameterEvent, '/parameter_events', self._on_event, 100)
        self._retry = node.create_timer(retry_period, self.ask)
        self.ask()

    def ask(self):
        """Send a GetParameters if none is out (or the last one went unanswered)."""
        if self._read:
            self._retry.cancel()
            return
        logger = self._node.get_logger()
        if self._asking is not None:
            future, asked = self._asking
            if time.monotonic() - asked < self._ask_timeout:
                return
            self._client.remove_pending_request(future)
            self._asking = None
            logger.info(f'no answer from {self.target} yet; asking again')
        if not self._client.service_is_ready():
            if self._say_waiting:
                logger.info(f'waiting for {self.target}', throttle_duration_sec=5.0)
            return
        future = self._client.call_async(GetParameters.Request(names=list(self._names)))
        self._asking = (future, time.monotonic())
        future.add_done_callback(self._on_answer)

    def _on_answer(self, future):
        self._asking = None
        logger = self._node.get_logger()
        if future.exception() is not None:
            logger.warning(f'GetParameters on {self.target} failed: {future.exception()}; '
                           'trying again')
            return
        values = [parameter_value_to_python(v) for v in future.result().values]
        if len(values) != len(self._names):
            logger.error(f'{self.target} did not answer for all of ' + ', '.join(self._names))
            return
        if self._on_read(dict(zip(self._names, values))) is not False:
            self._read = True
            self._retry.cancel()

    def _on_event(self, event):
        if not self._read or event.node != self.target:
            return
        changed = {p.name: parameter_value_to_python(p.value)
                   for p in list(event.new_parameters) + list(event.changed_parameters)
                   if p.name in self._names}
        if changed:
            self._on_change(changed)
