"""
What every dpend_ros node shares: its base class and ``main``, parameters and signals.

Each node is one class, a :class:`DpendNode`, and each executable's ``main`` is
:func:`main` with that class: init without rclpy's signal handlers, build the node (a
user's mistake found there is one line and exit 1), spin, and on KeyboardInterrupt or
ExternalShutdownException destroy the node and try_shutdown, as Jazzy's demos do.
"""

import contextlib
import difflib
import faulthandler
import os
import re
import signal
import sys
import threading
import time

from dpend_ros.ros import describe
from rcl_interfaces.msg import (
    FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterEvent)
import rclpy
from rclpy.callback_groups import CallbackGroup
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.guard_condition import GuardCondition
from rclpy.impl.implementation_singleton import rclpy_implementation
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import qos_check_compatible, QoSCompatibility
from rclpy.signals import SignalHandlerOptions
from rclpy.subscription import Subscription
import yaml


#: What rclpy raises on a handle whose destruction was asked for.
InvalidHandle = rclpy_implementation.InvalidHandle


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


def integer_descriptor(description, low, high, read_only=False):
    """Build a ParameterDescriptor of an integer within the closed range [low, high]."""
    desc = descriptor(description, read_only=read_only)
    desc.integer_range = [IntegerRange(from_value=int(low), to_value=int(high), step=1)]
    return desc


#: For the publishers of a lockstep loop (the sim's, the swing-up's): no QoS event
#: handlers. rclpy's defaults are two waitables a publisher, rebuilt into the executor's
#: wait set at every lockstep period, and cost a fifth of its rate (docs/control.md). A
#: subscriber that asks for an incompatible QoS is still warned, by its own node.
QUIET = PublisherEventCallbacks(use_default_callbacks=False)
#: For a subscription whose QoS every publisher matches (best effort, volatile), or that
#: is waited on at every period: no QoS event handlers either. A node that wakes for every
#: sample (the view, at the sim's 100 Hz) rebuilds its wait set with them each time.
QUIET_SUBSCRIPTION = SubscriptionEventCallbacks(use_default_callbacks=False)

#: Private rclpy state that accept_integers_for relies on (rclpy 7.x, Jazzy);
#: test/ros/test_node.py fails loudly if it moves.
OVERRIDES_ATTRIBUTE = '_parameter_overrides'


#: The array types that an empty list can arrive as (``[]`` says nothing of its type).
_ARRAYS = (Parameter.Type.BYTE_ARRAY, Parameter.Type.BOOL_ARRAY,
           Parameter.Type.INTEGER_ARRAY, Parameter.Type.STRING_ARRAY)


def _as_double(parameter):
    if parameter.type_ in _ARRAYS and len(parameter.value) == 0:
        return Parameter(parameter.name, Parameter.Type.DOUBLE_ARRAY, [])
    if parameter.type_ == Parameter.Type.INTEGER:
        return Parameter(parameter.name, Parameter.Type.DOUBLE, float(parameter.value))
    if parameter.type_ == Parameter.Type.INTEGER_ARRAY:
        return Parameter(parameter.name, Parameter.Type.DOUBLE_ARRAY,
                         [float(v) for v in parameter.value])
    return parameter


#: Messages taken at most a wake-up: a reader slower than its stream (a loaded machine)
#: would otherwise take for ever and never return to its executor, to a stop or a timer.
TAKE_MOST = 1000


def take_pending(subscription, most=TAKE_MOST):
    """
    Yield the messages queued on ``subscription``, ``most`` at most: (message, info) pairs.

    rclpy's executor takes one message a wait, and each wait costs several times the
    middleware's own cost per message (docs/recording.md): a reader at 1 kHz that falls
    behind on a loaded machine would never catch up. This takes the queue as the
    executor takes one message (``Subscription.handle.take_message``);
    test/ros/test_node.py fails loudly if that moves. What is left waits for the next
    wake-up, which comes at once.
    """
    handle = subscription.handle
    try:
        with handle:
            for _ in range(most):
                taken = handle.take_message(subscription.msg_type, subscription.raw)
                if taken is None:
                    return
                yield taken
    except InvalidHandle:  # destroyed while its callback ran: nothing is left to take
        return


def queue_taking(get_subscription, callback):
    """
    Return a subscription callback that gives ``callback`` its message and the queue behind.

    ``callback(message, info)``; ``get_subscription()`` returns the subscription, made
    after the callback. An idle reader pays one wait a message as before; a lagging one
    takes its backlog at a wait's cost for the lot.
    """
    def take(message, info):
        callback(message, info)
        for queued, queued_info in take_pending(get_subscription()):
            callback(queued, queued_info)
    return take


class PolledGroup(CallbackGroup):
    """
    A callback group whose subscriptions the executor never waits on: a timer takes them.

    rclpy's executor waits on an entity only when its group's :meth:`can_execute` says
    so (the extension point rclpy's callback groups are). A subscription here is left to
    its queue in the middleware, which :class:`PolledReaders` empties at each poll.
    """

    def can_execute(self, entity):
        return not isinstance(entity, Subscription)

    def beginning_execution(self, entity):
        return not isinstance(entity, Subscription)

    def ending_execution(self, entity):
        pass


def polled_subscription(ros_node, kind, topic, qos, raw=False):
    """
    Return a subscription of ``ros_node`` that no executor waits on or takes from.

    Its messages wait in its queue for :func:`take_pending` (:class:`PolledReaders`,
    :class:`OneWait`). It has no QoS event handlers: with Fast DDS a reader's events
    wake a wait set while unread data sits in its queue, so an executor would spin.
    """
    return ros_node.create_subscription(
        kind, topic, lambda _message: None, qos, raw=raw, callback_group=PolledGroup(),
        event_callbacks=QUIET_SUBSCRIPTION)


#: s between two looks at the publishers of polled readers' topics, for incompatible QoS.
QOS_CHECK_PERIOD = 1.0


def has_unmatched_publisher(ros_node, subscription, matched=None):
    """
    Return True when ``subscription``'s topic has a publisher that it has not matched.

    One of an incompatible QoS, or one not matched yet. Two counts, against the list
    of the publishers' QoS (get_publishers_info_by_topic) that tells which: about 190 us
    cold for the graph's count against 480 us for the list, here. ``matched``: the
    subscription's count of matched publishers, when the caller has it.
    """
    if matched is None:
        matched = subscription.get_publisher_count()
    return ros_node.count_publishers(subscription.topic_name) > matched


class PolledReaders:
    """
    Subscriptions whose queues one timer takes every ``period`` s, or the caller's polls.

    A reader woken for each message pays the executor's wait, several times the
    middleware's own cost per message, for each one: a recorder of the sim at 1 kHz spent
    most of a core on it and, on a loaded machine, fell behind the sim's history. Taken
    at a poll, a message waits at most ``period`` s in its reader's queue (whose depth
    must hold that long), and the poll's cost is shared by all that came.

    The readers have no QoS event handlers (:func:`polled_subscription`): publishers
    offering an incompatible QoS are found on the graph instead, every
    :data:`QOS_CHECK_PERIOD` s, and each is warned of once, as rclpy's default handler
    words it (or passed to ``incompatible(topic, endpoint_info, reason)``).

    A reader of a topic that is seldom published (``seldom``) is taken only while its
    last look found a publisher matched: an empty take costs some 60 us cold here, 4 %
    of a view's frame at 60 Hz for ghosts that no sim may ever send (bench_view). Its
    messages wait in its queue meanwhile: the first of a new publisher's comes at most
    :data:`QOS_CHECK_PERIOD` s late, and its queue's depth must hold that long.
    """

    def __init__(self, ros_node, period, incompatible=None):
        """
        Start polling the readers of ``ros_node`` every ``period`` s (wall time).

        With ``period`` None no timer is made: :meth:`poll` is called by its owner, from
        any thread (a take holds the subscription's handle; the executor does not wait
        on it), and the callbacks run on that thread.
        """
        self._node = ros_node
        self._readers = []  # (subscription, callback(message, info)), in polling order
        self._seldom = set()  # the seldom readers' subscriptions
        self._idle = set()  # those with no publisher matched at the last look
        self._incompatible = incompatible or self._warn_incompatible
        self._told = set()  # (topic, publisher gid) already warned of
        self._checked = None  # monotonic time (s) of the last look at the graph
        if period is not None:
            ros_node.create_timer(period, self.poll)

    def subscribe(self, kind, topic, callback, qos, raw=False, seldom=False):
        """
        Return a new subscription whose messages go to ``callback(message, info)``.

        They go in the order of the subscriptions made, each one's queue in turn.
        ``seldom``: taken only while a publisher is matched (see the class).
        """
        subscription = polled_subscription(self._node, kind, topic, qos, raw)
        self._readers.append((subscription, callback))
        if seldom:
            self._seldom.add(subscription)
        self._checked = None  # look at its publishers at the next poll
        return subscription

    def unsubscribe(self, subscription):
        """Destroy ``subscription``; what is still queued on it is dropped."""
        self._readers = [r for r in self._readers if r[0] is not subscription]
        self._seldom.discard(subscription)
        self._idle.discard(subscription)
        self._node.destroy_subscription(subscription)

    def poll(self):
        """Take every reader's queue (:data:`TAKE_MOST` at most each) to its callback."""
        now = time.monotonic()
        if self._checked is None or now - self._checked >= QOS_CHECK_PERIOD:
            self._checked = now
            self.check_publishers()
        idle = self._idle
        for subscription, callback in list(self._readers):
            if subscription in idle:
                continue
            for message, info in take_pending(subscription):
                callback(message, info)

    def check_publishers(self):
        """
        Tell of each publisher, once, whose QoS no reader of its topic here matches.

        And take again the seldom readers that have a publisher matched now.
        """
        for subscription, _callback in list(self._readers):
            topic = subscription.topic_name
            matched = subscription.get_publisher_count()
            if subscription in self._seldom:
                if matched:
                    self._idle.discard(subscription)
                else:
                    self._idle.add(subscription)
            # A publisher the reader has matched is compatible: the list is read only
            # when one is not (each second, in a view that polls at 60 Hz).
            if not has_unmatched_publisher(self._node, subscription, matched):
                continue
            for info in self._node.get_publishers_info_by_topic(topic):
                key = (topic, bytes(info.endpoint_gid))
                if key in self._told:
                    continue
                verdict, reason = qos_check_compatible(info.qos_profile,
                                                       subscription.qos_profile)
                if verdict == QoSCompatibility.ERROR:
                    self._told.add(key)
                    self._incompatible(topic, info, reason)

    def _warn_incompatible(self, topic, info, reason):
        self._node.get_logger().warning(
            f"New publisher discovered on topic '{topic}', offering incompatible QoS. No "
            f'messages will be received from it ({reason.strip()})')


class OneWait:
    """
    A wait set of one subscription (and a guard condition), kept from wait to wait.

    rclpy's executor builds its wait set anew at each wait from every entity of its
    nodes, in Python; this one is rclpy's ``_rclpy.WaitSet`` as ``rclpy.wait_for_message``
    makes it (test/ros/test_node.py fails loudly if it moves). The subscription belongs
    is a :func:`polled_subscription`, so that no executor takes its messages.
    """

    def __init__(self, subscription, context, guard=None):
        """Wait on ``subscription`` (and ``guard``, a GuardCondition) in rclpy ``context``."""
        self._subscription = subscription
        self._guard = guard
        self._wait_set = rclpy_implementation.WaitSet(
            1, 0 if guard is None else 1, 0, 0, 0, 0, context.handle)

    def wait(self, timeout=None):
        """Return when a message or the guard came, or after ``timeout`` s (None: never)."""
        subscription, guard, wait_set = self._subscription, self._guard, self._wait_set
        with subscription.handle, (guard.handle if guard else contextlib.nullcontext()):
            wait_set.clear_entities()
            wait_set.add_subscription(subscription.handle)
            if guard is not None:
                wait_set.add_guard_condition(guard.handle)
            wait_set.wait(-1 if timeout is None else round(timeout * 1e9))


class WaitingReader:
    """
    One subscription served by a thread of its own, which waits on it alone.

    For the topic a node answers in a loop (a controller's joint_states in lockstep):
    woken by the executor, each message costs a rebuild of the wait set from every
    entity of the node, in Python, before and after its callback. This thread keeps one
    wait set of the subscription (and a guard condition to stop it) from wake to wake
    (:class:`OneWait`), and takes each queue behind its wake (:func:`take_pending`).
    ``callback(message, info)`` runs on this thread: it must lock what it shares with
    the node's other callbacks. An exception in it is raised again on the executor's
    thread, so that the node fails as it would have.
    """

    def __init__(self, ros_node, kind, topic, callback, qos, raw=False, name='reader'):
        """Subscribe ``callback`` to ``topic`` and start the thread ``name``."""
        self._context = ros_node.context
        self._callback = callback
        self.subscription = polled_subscription(ros_node, kind, topic, qos, raw)
        # Not the node's: the executor must not wait on (and take) this one.
        self._wake = GuardCondition(None, None, context=self._context)
        self._failed = ros_node.create_guard_condition(self._raise)
        self.error = None
        self._stopping = False
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def _run(self):
        subscription = self.subscription
        try:
            waiter = OneWait(subscription, self._context, self._wake)
            while not self._stopping:
                waiter.wait()
                for message, info in take_pending(subscription):
                    if self._stopping:
                        return
                    self._callback(message, info)
        except InvalidHandle:
            return  # destroyed under it: the node is going
        except Exception as error:  # noqa: B902 - a bug: the executor's thread raises it
            self.error = error
            self._failed.trigger()

    def _raise(self):
        if self.error is not None:
            raise self.error

    def running(self):
        """Return True while the thread runs."""
        return self._thread.is_alive()

    def stop(self):
        """Stop the thread and wait for it (call it before the node is destroyed)."""
        self._stopping = True
        try:
            self._wake.trigger()
        except InvalidHandle:
            pass
        self._thread.join(timeout=5.0)
        self._wake.destroy()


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
            if isinstance(default, list) and not default:
                # An empty default has no type of its own: declare a double array, and
                # give it its value unless an override did.
                value = node.declare_parameter(name, Parameter.Type.DOUBLE_ARRAY, desc).value
                if value is None:
                    node.set_parameters([Parameter(name, Parameter.Type.DOUBLE_ARRAY, [])])
                values[name] = node.get_parameter(name).value
            else:
                values[name] = node.declare_parameter(name, default, desc).value
        except ParameterException as error:
            raise StartupError(f'parameter {name}: {error.args[0]}') from None
    return values


def _ros_arguments(argv):
    """Return the tokens of the ``--ros-args`` sections of ``argv``."""
    out, inside = [], False
    for token in argv:
        if token == '--ros-args':
            inside = True
        elif token == '--':
            inside = False
        elif inside:
            out.append(token)
    return out


def _option_values(tokens, names):
    """Return the values that follow each of ``names`` (``-p``, ``--params-file``)."""
    return [tokens[i + 1] for i, token in enumerate(tokens[:-1]) if token in names]


def read_params_files(argv):
    """
    Read the ``--params-file`` files of ``argv`` before rclpy does; return {path: content}.

    rclpy.init would refuse a missing or broken file with a traceback of the rcl parser.

    :raises StartupError: naming the file and what is wrong with it, in one line
    """
    files = {}
    for path in _option_values(_ros_arguments(argv), ('--params-file',)):
        try:
            with open(path, encoding='utf-8') as f:
                content = yaml.safe_load(f)
        except OSError as error:
            raise StartupError(f'cannot read the params file {path}: '
                               f'{error.strerror}') from None
        except yaml.YAMLError as error:
            where = getattr(error, 'problem_mark', None)
            line = f' at line {where.line + 1}' if where is not None else ''
            problem = getattr(error, 'problem', None) or str(error).split('\n')[0]
            raise StartupError(f'the params file {path} is not YAML{line}: '
                               f'{problem}') from None
        if not isinstance(content, dict):
            raise StartupError(f'the params file {path} is no mapping of node names to '
                               'ros__parameters')
        files[path] = content
    return files


def _flatten(values, prefix=''):
    """Return the dotted names of a ros__parameters mapping (nested names join with .)."""
    names = []
    for key, value in (values or {}).items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):
            names.extend(_flatten(value, name + '.'))
        else:
            names.append(name)
    return names


def _sections(content, path=''):
    """Yield (node pattern, parameter names) of each ros__parameters in a params file."""
    for key, value in content.items():
        if key == 'ros__parameters':
            yield '/' + path.strip('/'), _flatten(value)
        elif isinstance(value, dict):
            yield from _sections(value, f'{path}/{key}')


def _matches(pattern, fqn):
    """Return whether a params file's node pattern (``/**``, ``*``) names node ``fqn``."""
    # ** is any namespace, the root's too; * any one name.
    regex = re.escape(pattern).replace(r'\*\*', '.*').replace(r'\*', '[^/]*')
    return re.fullmatch(regex.replace('/.*/', '(/.*)?/'), fqn) is not None


def given_parameters(node, argv, files):
    """
    Return {name: where} of the parameters given to this node by name.

    ``-p name:=value`` (or ``-p node:name:=value`` for this node), and the params files'
    sections whose node name is this node's: not a wildcard's (``/**:``, which may hold
    the parameters of other nodes too).
    """
    fqn = node.get_fully_qualified_name()
    given = {}
    for rule in _option_values(_ros_arguments(argv), ('-p', '--param')):
        name = rule.split(':=', 1)[0]
        if ':' in name:
            target, name = name.rsplit(':', 1)
            if target not in (node.get_name(), fqn):
                continue
        given[name] = f'-p {rule}'
    for path, content in files.items():
        for pattern, names in _sections(content):
            if '*' in pattern.rsplit('/', 1)[-1] or not _matches(pattern, fqn):
                continue
            for name in names:
                given.setdefault(name, f'{path} ({pattern.lstrip("/") or "/"})')
    return given


#: Parameters that rclpy declares by itself, or as a publisher is made.
_ROS_OWN = ('qos_overrides.',)


def refuse_unknown_parameters(node, argv, files):
    """
    Refuse a parameter given by name that ``node`` does not have, with the closest names.

    rclpy ignores them silently, so a misspelt ``-p m11:=2.0`` would run the defaults.

    :raises StartupError: naming each unknown parameter, where it was given and the
        node's parameters closest to it
    """
    known = sorted(node.get_parameters_by_prefix(''))
    problems = []
    for name, where in given_parameters(node, argv, files).items():
        if node.has_parameter(name) or name.startswith(_ROS_OWN):
            continue
        close = difflib.get_close_matches(name, known, n=3, cutoff=0.6)
        hint = f"; did you mean {', '.join(close)}?" if close else ''
        problems.append(f'no parameter {name!r} (given as {where}){hint}')
    if problems:
        raise StartupError('; '.join(problems) + f' (ros2 run dpend_ros '
                           f'{node.EXECUTABLE} --help lists them)')


#: Wall seconds the middleware's teardown (the node's entities, the context, the exit)
#: may take once the node's own clean-up is done; then the process exits all the same.
TEARDOWN_LIMIT = 10.0
_watchdog = []  # the one armed exit_within timer of this process, if any
_in_main = []  # non-empty once main runs the node: its teardown is then bounded


def exit_within(code, limit=TEARDOWN_LIMIT):
    """
    Exit the process with ``code`` if it is still running ``limit`` s (wall) from now.

    Armed once the node has written what it holds (its files closed), so only the
    middleware's teardown is left: Fast DDS's has been seen to hang past 40 s in a loaded
    CI run. Then the process says so, prints its threads' stacks (for a bug report) and
    exits with the code it would have had. The first arming counts; later ones are no-ops.
    """
    if _watchdog:
        return

    def expire():
        print(f'{os.path.basename(sys.argv[0])}: the middleware did not shut down within '
              f'{limit:g} s; exiting with code {code} (its threads follow)', file=sys.stderr,
              flush=True)
        faulthandler.dump_traceback(file=sys.stderr, all_threads=True)
        os._exit(code)
    timer = threading.Timer(limit, expire)
    timer.daemon = True
    _watchdog.append(timer)
    timer.start()


#: What pybind11 says when a Python exception (a KeyboardInterrupt) is pending as it
#: converts a taken message; test/ros/test_node.py checks that main stops cleanly then.
PYBIND_INTERRUPTED = 'Unable to convert call argument'


#: s between two looks at the signal count while a node spins (a guard condition wakes it
#: at once for a signal; this bounds a stop whose KeyboardInterrupt was swallowed). Each
#: look rebuilds the executor's wait set, about 1 ms of a core cold: long, so that an idle
#: node sleeps.
SIGNAL_CHECK = 5.0


class InterruptOnce:
    """
    A SIGINT and SIGTERM handler that raises KeyboardInterrupt the first time only.

    `ros2 launch` forwards a terminal's Ctrl-C to nodes that the terminal has already
    signalled (they share its process group), so each node gets SIGINT twice. A second
    KeyboardInterrupt raised inside destroy_node would print a traceback and cut the
    clean-up short; later signals are therefore only counted. Nor is it raised inside a
    finalizer (``__del__``, which the main thread can be running when the signal comes):
    Python would print "Exception ignored" with a traceback and drop it, and the node
    would not stop. :meth:`DpendNode.spin` stops on :attr:`received` then.
    """

    def __init__(self):
        self.received = 0

    def __call__(self, _signum, frame):
        self.received += 1
        if self.received == 1 and not _in_finalizer(frame):
            raise KeyboardInterrupt


def _in_finalizer(frame):
    """Return True when ``frame`` runs inside a ``__del__`` (one on its stack)."""
    while frame is not None:
        if frame.f_code.co_name == '__del__':
            return True
        frame = frame.f_back
    return False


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


class DpendNode(Node):
    """
    A node that :func:`main` runs: it may change how it spins, stops and exits.

    The defaults suit a node that only reacts to callbacks: a SingleThreadedExecutor, and
    SIGINT or SIGTERM raising KeyboardInterrupt once (:class:`InterruptOnce`). Each
    subclass names its ``EXECUTABLE`` and its ``PARAMETERS`` (``{name: (default, descriptor)}``).
    """

    EXECUTABLE = ''
    PARAMETERS = {}
    _interrupt_once = None  # the handler that signal_handler() made

    def signal_handler(self):
        """Return the SIGINT and SIGTERM handler (see :func:`handle_signals`)."""
        self._interrupt_once = InterruptOnce()
        return self._interrupt_once

    def spin(self):
        """Run until a signal or an external shutdown ends the node."""
        interrupt = self._interrupt_once
        executor = SingleThreadedExecutor(context=self.context)
        executor.add_node(self)
        try:
            while interrupt is None or not interrupt.received:
                executor.spin_once(timeout_sec=SIGNAL_CHECK)
        finally:
            executor.shutdown()

    def exit_code(self):
        """Return the process's exit code once the node is destroyed (0: success)."""
        return 0

    def destroy_node(self):
        """Destroy the node's entities; a subclass clears up its own state first."""
        if _in_main:  # an executable's node: from here on only the middleware's teardown
            exit_within(self.exit_code())
        super().destroy_node()


def main(node_class, name, args=None):
    """
    Run one ``node_class`` (a :class:`DpendNode`) as an executable's main, Jazzy's way.

    ``-h`` or ``--help`` before any ``--ros-args`` prints the usage and the node's
    parameters (``node_class.PARAMETERS``, ``node_class.EXECUTABLE``) and exits 0, with no
    node started. A :class:`StartupError` while the node is built is the user's mistake:
    one line on stderr and exit code 1, no traceback; so are a missing or broken
    ``--params-file`` and a parameter given by a name the node does not have.
    """
    argv = sys.argv if args is None else args
    own = argv[1:argv.index('--ros-args')] if '--ros-args' in argv else argv[1:]
    if '-h' in own or '--help' in own:
        summary = (sys.modules[node_class.__module__].__doc__ or '').strip().split('\n')[0]
        print(describe.usage(node_class.EXECUTABLE, name, summary, node_class.PARAMETERS),
              end='')
        sys.exit(0)
    try:
        files = read_params_files(argv)
    except StartupError as error:
        print(f'{name}: {error}', file=sys.stderr)
        sys.exit(1)
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    _in_main.append(True)
    # A signal that comes while the node is being built (it may have printed that it is
    # ready already) is kept, and handed to the node's own handler once there is one.
    early = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda signum, _frame: early.append(signum))
    try:
        node = node_class()
    except StartupError as error:
        print(f'{name}: {error}', file=sys.stderr)
        exit_within(1)
        rclpy.try_shutdown()
        sys.exit(1)
    try:
        refuse_unknown_parameters(node, argv, files)
    except StartupError as error:
        print(f'{name}: {error}', file=sys.stderr)
        exit_within(1)
        node.destroy_node()
        rclpy.try_shutdown()
        sys.exit(1)
    own_handler = node.signal_handler()
    signalled = []

    def handler(signum, frame):
        signalled.append(signum)
        own_handler(signum, frame)
    try:
        # Inside the try: a signal that comes as the handler is being installed raises
        # there, and is caught like any other.
        handle_signals(node, handler)
        for signum in early:
            handler(signum, None)
        node.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError as error:
        # A KeyboardInterrupt raised while rclpy's C++ hands a message to Python comes out
        # of pybind11 as this RuntimeError (seen when SIGINT meets a busy subscription).
        if not (signalled and PYBIND_INTERRUPTED in str(error)):
            raise
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    code = node.exit_code()
    if code:
        sys.exit(code)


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
    reply reader has matched, and its future would never complete. The requests go
    through rclpy's AsyncParameterClient, which :meth:`set` uses too.
    """

    def __init__(self, node, target, names, on_read, on_change, retry_period, ask_timeout,
                 say_waiting=False):
        self.target = target
        self._node = node
        self._names = list(names)
        self._on_read = on_read
        self._on_change = on_change
        self._ask_timeout = ask_timeout
        self._say_waiting = say_waiting
        self._asked = None  # monotonic time of the request that is out, if one is
        self._read = False
        self._client = AsyncParameterClient(node, target)
        node.create_subscription(ParameterEvent, '/parameter_events', self._on_event, 100)
        self._retry = node.create_timer(retry_period, self.ask)
        self.ask()

    def ready(self):
        """Return True when the target's parameter services are there."""
        return self._client.services_are_ready()

    def set_parameter(self, name, value):
        """Ask the target to set one parameter; return the future of the SetParameters."""
        return self._client.set_parameters([Parameter(name, value=value)])

    def ask(self):
        """Send a GetParameters if none is out (or the last one went unanswered)."""
        if self._read:
            self._retry.cancel()
            return
        logger = self._node.get_logger()
        if self._asked is not None:
            if time.monotonic() - self._asked < self._ask_timeout:
                return
            # The lost request's future stays with the client; only a few are ever lost.
            self._asked = None
            logger.info(f'no answer from {self.target} yet; asking again')
        if not self.ready():
            if self._say_waiting:
                logger.info(f'waiting for {self.target}', throttle_duration_sec=5.0)
            return
        self._asked = time.monotonic()
        self._client.get_parameters(self._names).add_done_callback(self._on_answer)

    def _on_answer(self, future):
        self._asked = None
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
