"""
The one lockstep driver: a dpend_sim (and its controller) driven from outside, over DDS.

The ``benchmark`` command's run on a ROS controller (:mod:`.trial`), the battery's
lanes (:mod:`.battery`) and the env over ROS (:mod:`.gym_env`) all drive a lockstep sim
the same way, through one :class:`Driver`:

- an rclpy context, executor and nodes of its own, so that several drivers live in one
  process and none touches the global context;
- the executables it started, watched at every spin: a process that exits is named at
  once, instead of a wait that runs out;
- :meth:`Driver.wait` spins until a condition holds, with a deadline that restarts
  whenever the ``progress`` it is given moves, so that a slow machine gives a slow run
  and only a stuck one an error;
- :meth:`Driver.call`, :meth:`Driver.set_parameters` (one atomic set) and
  :meth:`Driver.trigger` (a std_srvs/Trigger service) wait for their answers the same
  way, and name what was refused;
- :meth:`Driver.close` stops every process and the nodes, and never raises.

Times are wall seconds.
"""

import os
import subprocess
import time

from dpend_ros.ros import processes
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions
from std_srvs.srv import Trigger

#: The executor's wait at each spin (s): short, so that a stop or a dead process is seen.
SPIN = 0.05


class LockstepError(RuntimeError):
    """A sim or a controller did not come up, answer or run: what, named."""


class Interrupted(Exception):
    """The driver was asked to stop (its ``stop`` was set)."""


class _NoStop:
    """A stop that is never set."""

    @staticmethod
    def is_set():
        return False


class Driver:
    """
    An rclpy context with its executor, its nodes and the processes it started.

    :param namespace: where its nodes and started processes live
    :param timeout: the default wait (s) of :meth:`wait`
    :param stop: anything with ``is_set()``; once set, a spin raises :class:`Interrupted`
    :param error: the exception class raised for what did not come or answer (a
        subclass of :class:`LockstepError`, or that class)
    :param signals: whether rclpy installs its signal handlers; without them Ctrl-C
        reaches the main thread as KeyboardInterrupt
    """

    def __init__(self, namespace, timeout, stop=None, error=LockstepError, signals=False):
        self.namespace = namespace
        self.timeout = timeout
        self.error = error
        self._stop = stop or _NoStop()
        self._started = []
        self._nodes = []
        self.context = rclpy.Context()
        options = SignalHandlerOptions.ALL if signals else SignalHandlerOptions.NO
        rclpy.init(context=self.context, args=[], signal_handler_options=options)
        self.executor = SingleThreadedExecutor(context=self.context)

    def node(self, name, spun=True):
        """Return a new node ``name`` in the namespace; ``spun``: in the executor now."""
        node = rclpy.create_node(name, namespace=self.namespace, context=self.context)
        self._nodes.append(node)
        if spun:
            self.executor.add_node(node)
        return node

    def start(self, executable, arguments, log_level='warn', session=False):
        """
        Start an installed executable of dpend_ros with ``arguments``; return its Popen.

        :param log_level: its ROS log level (None: its own); warnings and errors only by
            default, as a line per reset would drown the caller's output
        :param session: in a session of its own, so that Ctrl-C reaches only the caller,
            which then stops it
        """
        command = [processes.executable(executable)] + list(arguments)
        if log_level:
            command += ['--log-level', log_level]
        process = subprocess.Popen(command, stdin=subprocess.DEVNULL,
                                   start_new_session=session)
        self._started.append(process)
        return process

    def check(self):
        """Raise :class:`Interrupted` once stopped, and the error when a process exited."""
        if self._stop.is_set():
            raise Interrupted()
        for process in self._started:
            if process.poll() is not None:
                raise self.error(f'{os.path.basename(process.args[0])} in {self.namespace} '
                                 f'exited with {process.returncode}')

    def spin(self, timeout=SPIN):
        """Check the processes, then spin the executor once (up to ``timeout`` s)."""
        self.check()
        self.executor.spin_once(timeout_sec=timeout)

    def wait(self, ready, problem, timeout=None, progress=None, spin=None):
        """
        Spin until ``ready()`` is true.

        :param problem: what did not happen, for the error's message (or a callable
            that returns it, when it is told)
        :param timeout: wall s without progress before the error (default: the driver's)
        :param progress: a callable whose value moves while the awaited thing advances
            (a count of samples); each move restarts the deadline
        :param spin: ``spin(timeout)`` waits instead of the executor (a
            :class:`~dpend_ros.ros.node.OneWait`'s wait); the processes are checked as
            at every spin
        :raises: the driver's error naming ``problem`` and the time waited
        """
        timeout = self.timeout if timeout is None else timeout
        deadline = time.monotonic() + timeout
        seen = progress() if progress is not None else None
        while not ready():
            if progress is not None:
                now = progress()
                if now != seen:
                    seen, deadline = now, time.monotonic() + timeout
            if time.monotonic() > deadline:
                text = problem() if callable(problem) else problem
                raise self.error(f'{text} (waited {timeout:g} s)')
            if spin is None:
                self.spin()
            else:
                self.check()
                spin(SPIN)

    def call(self, future, what, timeout=None):
        """Wait for ``future``; return its result (``what`` names it in the error)."""
        self.wait(future.done, f'{what} got no answer in {self.namespace}', timeout)
        return future.result()

    def set_parameters(self, client, values, what, timeout=None):
        """
        Set ``values`` ``{name: value}`` on a node atomically, through ``client``.

        :param client: a rclpy.parameter_client.AsyncParameterClient of that node
        :raises: the driver's error with the node's reason when it refused them
        """
        result = self.call(client.set_parameters_atomically(
            [Parameter(name, value=value) for name, value in values.items()]), what,
            timeout).result
        if not result.successful:
            raise self.error(f'{client.remote_node_name} refused {what}: {result.reason}')

    def trigger(self, client, what, timeout=None):
        """Call a std_srvs/Trigger service; raise the driver's error when it fails."""
        response = self.call(client.call_async(Trigger.Request()), what, timeout)
        if not response.success:
            raise self.error(f'{what} in {self.namespace} failed: {response.message}')
        return response

    def close(self):
        """Stop the started processes (the last first), the nodes and the context; once."""
        for process in reversed(self._started):
            processes.stop(process)
        self._started.clear()
        try:
            self.executor.shutdown()
            while self._nodes:
                self._nodes.pop().destroy_node()
        finally:
            rclpy.try_shutdown(context=self.context)
