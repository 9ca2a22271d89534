"""
The Gymnasium env over ROS: the same env, stepping a dpend_sim in lockstep.

``gymnasium.make('dpend_ros/Pendubot-v0', backend='ros')`` returns a
:class:`RosPendulumEnv`: the spaces, options, observations and rewards of the in-process
:class:`~dpend_ros.envs.pendulum.PendulumEnv`, with its plant stepped by a dpend_sim
through :class:`RosSimulator`:

- by default it starts a dpend_sim of its own, in a namespace of its own, in lockstep
  with the env's options as parameters; with ``node`` (and ``namespace``) it drives a
  running one, setting those parameters on it first;
- a reset sets ``initial_*`` and ``noise_seed`` (and with ``randomize`` the episode's
  plant and hardware) in one atomic parameter set, then calls ``reset``; the episode's
  first sample is read from ``phase_state`` (its ``*_measured`` fields are what
  joint_states carried);
- a step publishes one ``effort_commands`` message and waits for the ``joint_states``
  sample that answers it.

For the same seed, options and actions the observations and rewards are the in-process
env's bit for bit (tested), since dpend_sim runs the same core Simulation.
"""

import collections
import itertools
import os

from dpend_ros.core.simulation.simulation import BlowUpError
from dpend_ros.envs.options import variation_values
from dpend_ros.envs.pendulum import PendulumEnv
from dpend_ros.ros import processes
from dpend_ros.ros.harness.lockstep import Driver, LockstepError
from dpend_ros.ros.node import OneWait, polled_subscription, QUIET, take_pending
from dpend_ros.ros.topics import effort, joint_states, knock, phase_state
from rclpy.duration import Duration
from rclpy.parameter_client import AsyncParameterClient
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

#: As the swing-up node reads it: the one sample a lockstep sim waits on is kept.
STATE_QOS = joint_states.QOS
#: Default wall time (s) to wait for the sim to come up and for each answer.
DEFAULT_TIMEOUT = 30.0
_NAMESPACES = itertools.count()


class RosSimulator:
    """A dpend_sim in lockstep, driven over DDS: the ROS side of the env's Simulator."""

    def __init__(self, options, node=None, namespace=None, timeout=DEFAULT_TIMEOUT):
        """
        Start (``node`` None) or join a dpend_sim and set it to ``options``.

        :param node: the name of a running dpend_sim, or None to start one
        :param namespace: its namespace; by default one of this process's own
        :param timeout: wall s to wait for the sim, and for each of its answers
        :raises RuntimeError: naming what did not come up
        """
        self.options = options
        self.timeout = timeout
        self.namespace = namespace or f'/dpend_gym_{os.getpid()}_{next(_NAMESPACES)}'
        self._driver = Driver(self.namespace, timeout, signals=True)
        try:
            self._start(node)
        except BaseException:
            self.close()
            raise

    def _start(self, node):
        o, driver = self.options, self._driver
        # Two nodes: the steps spin one with only joint_states and effort_commands in its
        # wait set; the resets (parameters, the reset service, phase_state's episode
        # marker) spin the other one as well. Each entity in the wait set costs every step.
        self._node = driver.node('dpend_gym_env')
        self._control = driver.node('dpend_gym_env_control')
        self._states = collections.deque()
        self._phases = collections.deque()
        # A step waits on joint_states alone, on a wait set kept from step to step
        # (node.OneWait): no executor's wait set is rebuilt for it, nor takes it.
        # Taken as bytes and read from them: rclpy's conversion of each message cost a
        # step as much (joint_states.decode_bytes).
        self._state_sub = polled_subscription(self._node, JointState, joint_states.TOPIC,
                                              STATE_QOS, raw=True)
        self._state_wait = OneWait(self._state_sub, self._node.context)
        self._publisher = self._node.create_publisher(Float64MultiArray, effort.TOPIC, 10,
                                                      event_callbacks=QUIET)
        # Keep last 10: between resets, phase_state's samples wait in the reader unspun.
        self._control.create_subscription(Float64MultiArray, phase_state.TOPIC,
                                          lambda msg: self._phases.append(msg),
                                          phase_state.qos(10))
        self._reset_client = self._control.create_client(Trigger, 'reset')
        self._knocks = (self._control.create_publisher(Float64MultiArray, knock.TOPIC,
                                                       knock.qos())
                        if o.knocks else None)
        values = dict(o.sim_values(), lockstep=True, real_time_factor=0.0,
                      command_timeout=0.0, lockstep_timeout=1e3, publish_clock=False,
                      paused=False)
        started = node is None
        if started:
            node = 'dpend_sim'
            driver.start('sim', processes.ros_arguments(self.namespace, values))
        self._parameters = AsyncParameterClient(
            self._control, f"{self.namespace.rstrip('/')}/{node}")
        driver.wait(lambda: (self._parameters.services_are_ready()
                             and self._reset_client.service_is_ready()
                             and self._publisher.get_subscription_count() > 0
                             and (self._knocks is None
                                  or self._knocks.get_subscription_count() > 0)
                             and bool(self._phases)),
                    f'dpend_sim {node} in {self.namespace} did not come up')
        if not started:
            self._set(values)
        self._episode = self._latest_episode()
        driver.executor.remove_node(self._control)

    def _set(self, values):
        self._driver.set_parameters(self._parameters, values, 'the env options')

    def _latest_episode(self):
        episode = -1
        while self._phases:
            episode = phase_state.decode(self._phases.popleft())['episode']
        return episode

    def reset(self, start, noise_seed, variation):
        """
        Start an episode at absolute ``start`` (rad, rad/s); return the measured state.

        :param variation: the episode's plant and hardware (a robustness.Variation), set
            with the start in the same parameter set where the options randomize
        """
        names = ('initial_phi1', 'initial_phi2', 'initial_omega1', 'initial_omega2')
        values = dict(zip(names, start), noise_seed=noise_seed)
        if self.options.randomize:
            values.update(variation_values(variation))
        self._driver.executor.add_node(self._control)
        try:
            return self._reset(values)
        finally:
            self._driver.executor.remove_node(self._control)

    def _reset(self, values):
        self._set(values)
        self._episode = max(self._episode, self._latest_episode())
        self._driver.trigger(self._reset_client, 'the reset')
        first = None

        def reset_sample():
            nonlocal first
            while self._phases and first is None:
                values = phase_state.decode(self._phases.popleft())
                if values['episode'] > self._episode:
                    first = values
            return first is not None
        self._driver.wait(reset_sample, 'the first sample after the reset did not come')
        if self._knocks is not None:
            # The episode's knocks, each at its time since the reset, as the single env
            # schedules them in process; taken by the sim before the first command.
            for k in self.options.knock_plan(values['noise_seed']):
                self._knocks.publish(knock.make_message(k.q1, k.q2, k.time))
            if not self._knocks.wait_for_all_acked(Duration(seconds=self.timeout)):
                raise LockstepError(f'dpend_sim in {self.namespace} did not take the knocks')
        self._episode = first['episode']
        self._last_ns = round(first['t'] * 1e9)
        for _taken in take_pending(self._state_sub):
            pass  # older than the episode: the steps would skip them
        self._states.clear()
        return (first['phi1_measured'], first['phi2_measured'], first['omega1_measured'],
                first['omega2_measured'])

    def step(self, command):
        """Publish a clamped command; return the measured state of the sample answering it."""
        self._publisher.publish(effort.command_bytes(*command.tau))
        answer = None

        def answered():
            nonlocal answer
            self._states.extend(data for data, _info in take_pending(self._state_sub))
            while self._states and answer is None:
                msg = joint_states.decode_bytes(self._states.popleft())
                if msg.stamp_ns > self._last_ns:
                    answer = msg
            return answer is not None
        try:
            self._driver.wait(answered, 'dpend_sim did not answer an effort command',
                              spin=self._state_wait.wait)
        except LockstepError as error:
            # A sim that blew up keeps its last sound state and waits: the env terminates.
            raise BlowUpError(f"{error}; see the sim's log and /diagnostics") from None
        self._last_ns = answer.stamp_ns
        return answer.position + answer.velocity

    def close(self):
        """Stop the started sim, and the nodes; never raise."""
        self._driver.close()


class RosPendulumEnv(PendulumEnv):
    """:class:`~dpend_ros.envs.pendulum.PendulumEnv` with a dpend_sim over ROS as its plant."""

    def __init__(self, render_mode=None, node=None, namespace=None,
                 timeout=DEFAULT_TIMEOUT, **options):
        """
        Build the env; ``node``, ``namespace`` and ``timeout`` are :class:`RosSimulator`'s.

        :raises ValueError: naming a bad option, before anything starts
        :raises RuntimeError: when the sim does not come up
        """
        super().__init__(render_mode=render_mode, simulator=lambda o: RosSimulator(
            o, node, namespace, timeout), **options)
