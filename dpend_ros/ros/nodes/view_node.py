"""
The dpend_view node: the sim in a browser, with controls that go through its ROS interfaces.

A thin adapter. phase_state samples feed a :class:`~dpend_ros.web.protocol.FrameBuilder`;
:class:`~dpend_ros.web.server.WebServer` sends its frames to each browser at the display
rate; a browser's requests become SetParameters and ``reset`` calls on dpend_sim and
messages on ``effort_commands``, and /parameter_events keeps every page in step with
changes made anywhere. :mod:`dpend_ros.web.protocol` builds and checks every message; the
page (share/dpend_ros/web) only draws.
"""

import functools
import math
import os
import random
import secrets
import threading
import time

from ament_index_python.packages import get_package_share_directory
from dpend_ros.core.validate import check_frame_rate
from dpend_ros.ros import node
from dpend_ros.ros.follow import node_of, WriterFollower
from dpend_ros.ros.node import (
    accept_integers_for, declare_all, descriptor, integer_descriptor, QUIET,
    RemoteParameters, resolve_node_name, StartupError)
from dpend_ros.ros.topics import effort, ghost_states, knock, phase_state
from dpend_ros.web import protocol
from dpend_ros.web.server import DEFAULT_MAX_CLIENTS, is_loopback, WebServer
from rcl_interfaces.msg import SetParametersResult
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

NODE_NAME = 'dpend_view'
#: Wall time (s) between two sends of a torque a page holds. The sim drops a command
#: after command_timeout (0.5 s of simulated time by default), so a held torque is sent
#: again well within it, and stops when the page lets go or goes away.
HOLD_PERIOD = 0.1
#: Seconds between two attempts to read the sim's parameters while it is not there.
RETRY_PERIOD = 0.5
#: Seconds a GetParameters request may stay unanswered before it is asked again.
ASK_TIMEOUT = 2.0
#: The replay's node name: a view follows a replay in its namespace as it follows the sim.
REPLAY_NODE = 'dpend_replay'
#: Best effort: a view wants the newest samples and must not make the sim resend.
SAMPLES_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)


def _count_descriptor(description, low, high):
    return integer_descriptor(description, low, high, read_only=True)


def _port_descriptor():
    return integer_descriptor('TCP port of the page; 0 takes any free port (printed at '
                              'start-up)', 0, 65535, read_only=True)


PARAMETERS = {
    'host': ('127.0.0.1', descriptor(
        'Address the page is served on; 127.0.0.1 keeps it to this machine. Beyond '
        'loopback (0.0.0.0: every interface) a browser needs the token', read_only=True)),
    'port': (8080, _port_descriptor()),
    'frame_rate': (60.0, descriptor(
        'Frames per second sent to each browser, Hz (a display rate, not the sample rate)',
        1.0, 240.0)),
    'sim_node': ('dpend_sim', descriptor(
        "Name of the sim node, relative to this node's namespace unless it starts with /",
        read_only=True)),
    'token': ('', descriptor(
        'Secret a WebSocket must carry (?token=, in the printed URL); empty: none on '
        'loopback, and one generated at start-up beyond it, as Jupyter does',
        read_only=True)),
    'max_clients': (DEFAULT_MAX_CLIENTS, _count_descriptor(
        'Browsers served at once; one more is refused with 503', 1, 1000)),
}


class ViewNode(node.DpendNode):
    """Serves the page and relays between browsers and dpend_sim."""

    EXECUTABLE = 'view'
    PARAMETERS = PARAMETERS

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        accept_integers_for(self, ('frame_rate',))
        values = declare_all(self, PARAMETERS)
        try:
            check_frame_rate(values['frame_rate'])
        except ValueError as error:
            raise StartupError(f'invalid parameter: {error}') from None
        self._sim = resolve_node_name(self, values['sim_node'])
        self._lock = threading.Lock()
        self._frames = protocol.FrameBuilder()
        self._params = {}
        self._effort = None  # (client number, (tau1, tau2)) held by a page
        # No QoS event handlers (node.QUIET): each would be one more waitable in every
        # wait set that the executor builds (bench_view).
        self._effort_pub = self.create_publisher(Float64MultiArray, effort.TOPIC, 10,
                                                 event_callbacks=QUIET)
        self._reset = self.create_client(Trigger, 'reset')
        self._knock_pub = self.create_publisher(Float64MultiArray, knock.TOPIC, knock.qos(),
                                                event_callbacks=QUIET)
        self._knocks = random.Random()  # the page's knocks: any state, no seed to repeat
        # The samples are taken on the server's thread as each frame is made
        # (_next_frame), not by the executor woken for each one: that wake had cost the
        # view more than the whole sim (bench_view). SAMPLES_QOS keeps 1 s at 100 Hz.
        self._readers = node.PolledReaders(self, None)
        self._readers.subscribe(Float64MultiArray, phase_state.TOPIC, self._on_sample,
                                SAMPLES_QOS, raw=True)
        # Seldom: most sims have no ghosts, and an empty take each frame costs.
        ghosts = self._readers.subscribe(Float64MultiArray, ghost_states.TOPIC,
                                         self._on_ghosts, SAMPLES_QOS, seldom=True)
        self._ghost_writer = WriterFollower(
            lambda: len(self.get_publishers_info_by_topic(ghosts.topic_name)))
        # Runs only while a page holds a torque: an idle timer would wake the executor.
        self._hold = self.create_timer(HOLD_PERIOD, self._hold_effort, autostart=False)
        self.add_on_set_parameters_callback(self._validate)
        self.add_post_set_parameters_callback(self._apply)
        # All the state a browser's connect reads exists before the port opens: a client
        # may connect the moment it does.
        self._remote = RemoteParameters(self, self._sim, protocol.SHOWN, self._on_params,
                                        self._on_params_change, RETRY_PERIOD, ASK_TIMEOUT)
        # What the page follows: the sim, or a replay (dpend_replay) in this namespace.
        self._source = ('sim', self._sim)
        self._replay = resolve_node_name(self, REPLAY_NODE)
        self._replay_client = AsyncParameterClient(self, self._replay)
        self._asking_replay = False
        self._replay_params = {}
        token = values['token']
        if not token and not is_loopback(values['host']):
            token = secrets.token_urlsafe(24)  # printed in the URL, as Jupyter's
        self._server = WebServer(
            values['host'], values['port'],
            os.path.join(get_package_share_directory('dpend_ros'), 'web'),
            self._next_frame, self._on_message, self._on_connect, self._on_close,
            values['frame_rate'], token, values['max_clients'])
        try:
            self._server.start()
        except OSError as error:
            raise StartupError(
                f'cannot serve on {values["host"]}:{values["port"]}: {error.strerror or error}'
                ' (set host and port, e.g. -p port:=8081)') from None
        # On the server's thread: a timer would wake the executor twice a second.
        self._server.every(RETRY_PERIOD, self._watch_source)
        if not is_loopback(values['host']):
            self.get_logger().warning(
                f'host is {values["host"]}: anyone who can reach port {self._server.port} '
                "and has the URL's token can change the sim's parameters, reset it and "
                'push it')
        self.get_logger().info(f'view of {self._sim}: open {self._server.url}')

    # The source: the sim or a replay --------------------------------------------------

    def _replay_running(self):
        return any(f"{ns.rstrip('/')}/{name}" == self._replay
                   for name, ns in self.get_node_names_and_namespaces())

    def _watch_source(self):
        """Follow a replay that runs in this namespace, and the sim again when it ends."""
        running = self._replay_running()
        if running and self._source[0] == 'sim' and not self._asking_replay:
            if self._replay_client.services_are_ready():
                self._asking_replay = True
                future = self._replay_client.get_parameters(['replay', 'paused'])
                future.add_done_callback(self._on_replay)
        elif not running and self._source[0] == 'replay':
            self._set_source(('sim', self._sim), None)

    def _on_replay(self, future):
        self._asking_replay = False
        if future.exception() is not None:
            return
        path, paused = (parameter_value_to_python(v) for v in future.result().values)
        self._set_source(('replay', os.path.basename(str(path).rstrip(os.sep))),
                         {'paused': bool(paused)})
        self.get_logger().info(f'following the replay of {path}')

    def _set_source(self, source, params):
        with self._lock:
            self._source = source
            if params is not None:
                self._replay_params = params
        self._server.broadcast(protocol.source(*source))
        if params is not None:
            self._server.broadcast(protocol.params(params))
        else:
            self._send_params()

    def _following_replay(self):
        with self._lock:
            return self._source[0] == 'replay'

    def destroy_node(self):
        self._server.stop()
        super().destroy_node()

    # The sim's parameters -----------------------------------------------------------

    def _on_params(self, values):
        with self._lock:
            self._params = {n: v for n, v in values.items() if v is not None}
        self.get_logger().info(f'following {self._sim}')
        self._send_params()

    def _on_params_change(self, changed):
        with self._lock:
            self._params.update(changed)
            if changed.get('lockstep') is True:
                self._effort = None  # held into lockstep, it would crowd the queue
        self._send_params()

    def _send_params(self, client=None):
        with self._lock:
            text = protocol.params(self._params)
        if client is None:
            self._server.broadcast(text)
        else:
            client.send(text)

    # Samples and frames -------------------------------------------------------------

    def _on_sample(self, data, info):
        # Read from the bytes, as a row (phase_state.decode_row): rclpy's message, or a
        # dict of the fields, costs more.
        try:
            row, source = phase_state.decode_row(data)
        except ValueError as error:
            self.get_logger().warning(f'ignoring a phase_state message: {error}',
                                      throttle_duration_sec=5.0)
            return
        with self._lock:
            if source:
                # One run on the page: the followed node's samples (a second sim or a
                # replay beside it would make the pendulum jump between two runs).
                followed = self._sim if self._source[0] == 'sim' else self._replay
                if node_of(source) != followed:
                    return
            try:
                self._frames.add_row(row, info['source_timestamp'] * 1e-9)
            except ValueError as error:
                self.get_logger().warning(f'ignoring a phase_state message: {error}',
                                          throttle_duration_sec=5.0)

    def _on_ghosts(self, msg, info):
        sequence = info.get('publication_sequence_number')
        if sequence is not None and not self._ghost_writer.keep(sequence, time.monotonic()):
            return
        try:
            _t, ghosts = ghost_states.decode(msg)
        except ValueError as error:
            self.get_logger().warning(f'ignoring a ghost_states message: {error}',
                                      throttle_duration_sec=5.0)
            return
        with self._lock:
            self._frames.set_ghosts(ghosts, time.time())

    def _next_frame(self):
        # On the server's thread, at the display rate, with the samples that came since.
        self._readers.poll()
        with self._lock:
            frame = self._frames.frame(time.time())
        return None if frame is None else protocol.encode(frame)

    # Browsers -----------------------------------------------------------------------

    def _on_connect(self, client):
        client.send(protocol.hello(self.get_namespace(), self._sim))
        with self._lock:
            source = self._source
            replay_params = dict(self._replay_params)
        client.send(protocol.source(*source))
        if source[0] == 'replay':
            client.send(protocol.params(replay_params))
        else:
            self._send_params(client)

    def _on_close(self, client):
        with self._lock:
            held = self._effort is not None and self._effort[0] == client.number
            if held:
                self._effort = None
        if held:
            self._effort_pub.publish(effort.make_command(0.0, 0.0))

    def _on_message(self, client, data):
        # On the server's thread: decode, then hand to ROS (service clients and
        # publishers may be used from any thread; their answers come on the executor).
        try:
            op, fields = protocol.decode_message(data)
        except protocol.RequestError as error:
            client.send(protocol.error(str(error)))
            return
        if op == 'set':
            self._request_set(client, fields)
        elif op == 'reset':
            self._request_reset(client, fields)
        elif op == 'knock':
            self._request_knock(client, fields)
        else:
            self._request_effort(client, fields['tau'])

    def _unavailable(self, client, op, request_id, ready, service):
        if ready:
            return False
        client.send(protocol.result(op, request_id, False,
                                    f'{self._sim} is not running (no {service})'))
        return True

    def _request_set(self, client, fields):
        if self._following_replay():
            self._request_replay_set(client, fields)
            return
        if self._unavailable(client, 'set', fields['id'], self._remote.ready(),
                             f'{self._sim}/set_parameters'):
            return
        future = self._remote.set_parameter(fields['name'], fields['value'])
        future.add_done_callback(functools.partial(self._on_set, client, fields))

    def _request_replay_set(self, client, fields):
        """Set a replay's pause; a replay obeys nothing else that the page can ask."""
        if fields['name'] != 'paused':
            client.send(protocol.result('set', fields['id'], False,
                                        f'a replay plays a recording: only paused applies, '
                                        f'not {fields["name"]}', name=fields['name'],
                                        value=None))
            return
        future = self._replay_client.set_parameters(
            [Parameter('paused', value=bool(fields['value']))])

        def done(future):
            ok = future.exception() is None and future.result().results[0].successful
            with self._lock:
                if ok:
                    self._replay_params['paused'] = bool(fields['value'])
                value = self._replay_params.get('paused')
            client.send(protocol.result('set', fields['id'], ok,
                                        '' if ok else 'the replay refused it',
                                        name='paused', value=value))
        future.add_done_callback(done)

    def _on_set(self, client, fields, future):
        name = fields['name']
        if future.exception() is not None:
            ok, reason = False, f'SetParameters failed: {future.exception()}'
        else:
            answer = future.result().results[0]
            ok, reason = answer.successful, answer.reason
        with self._lock:
            if ok:
                self._params[name] = fields['value']
            value = self._params.get(name)
        client.send(protocol.result('set', fields['id'], ok, reason, name=name, value=value))

    def _request_reset(self, client, fields):
        if self._following_replay():
            client.send(protocol.result('reset', fields['id'], False,
                                        'a replay plays a recording: it has no reset'))
            return
        if self._unavailable(client, 'reset', fields['id'], self._reset.service_is_ready(),
                             self._reset.srv_name):
            return
        future = self._reset.call_async(Trigger.Request())
        future.add_done_callback(functools.partial(self._on_reset, client, fields['id']))

    def _on_reset(self, client, request_id, future):
        if future.exception() is not None:
            ok, reason = False, f'reset failed: {future.exception()}'
        else:
            response = future.result()
            ok, reason = response.success, response.message
        client.send(protocol.result('reset', request_id, ok, reason))

    def _request_knock(self, client, fields):
        """Knock the sim to a random state through its public ``knock`` topic."""
        if self._following_replay():
            client.send(protocol.result('knock', fields['id'], False,
                                        'a replay plays a recording: it cannot be knocked'))
            return
        if self._knock_pub.get_subscription_count() == 0:
            client.send(protocol.result('knock', fields['id'], False,
                                        f'{self._sim} is not running (no knock reader)'))
            return
        phi1, phi2 = (self._knocks.uniform(-math.pi, math.pi) for _ in range(2))
        self._knock_pub.publish(knock.make_absolute(phi1, phi2))
        client.send(protocol.result('knock', fields['id'], True,
                                    f'knocked towards phi1={phi1:.2f} rad, phi2={phi2:.2f} '
                                    'rad'))

    def _request_effort(self, client, tau):
        if self._following_replay():
            client.send(protocol.error('a replay plays a recording: it takes no torques'))
            return
        with self._lock:
            lockstep = self._params.get('lockstep') is True
        if lockstep:
            client.send(protocol.error(
                'the sim is in lockstep: its controller answers every sample, so the page '
                'sends no torques'))
            return
        with self._lock:
            if any(tau):
                self._effort = (client.number, tau)
            elif self._effort is not None and self._effort[0] == client.number:
                self._effort = None
            # Under the lock, as _hold_effort's cancel: a hold is never left without it.
            if self._effort is not None and self._hold.is_canceled():
                self._hold.reset()
        self._effort_pub.publish(effort.make_command(*tau))

    def _hold_effort(self):
        with self._lock:
            held = self._effort
            if held is None:
                self._hold.cancel()  # until a page holds a torque again
        if held is not None:
            self._effort_pub.publish(effort.make_command(*held[1]))

    # Own parameters -----------------------------------------------------------------

    def _validate(self, parameters):
        for p in parameters:
            if p.name == 'frame_rate':
                try:
                    check_frame_rate(p.value)
                except ValueError as error:
                    return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    def _apply(self, parameters):
        for p in parameters:
            if p.name == 'frame_rate':
                self._server.set_frame_rate(p.value)


def main(args=None):
    """Run dpend_view (``ros2 run dpend_ros view``)."""
    node.main(ViewNode, NODE_NAME, args)


if __name__ == '__main__':
    main()
