"""
The robustness battery over ROS: lockstep dpend_sims in namespaces, side by side.

``benchmark robustness --node NAME`` runs here. Each :class:`Lane` is one namespace with
one dpend_sim in lockstep and the controller NAME answering its ``joint_states`` with
``effort_commands``. With ``--start`` the lane starts the shipped node of
``--controller`` (``swingup`` or ``mppi``) as NAME, with the leaderboard's gains, and
designed from the *nominal* plant: its ``sim_node`` is the lane's own node, which holds
the protocol's plant as parameters, while the sim runs the varied one (dfki's controller
keeps the nominal model too).

A run of a :class:`~dpend_ros.core.benchmark.robustness.Case`, between runs the sim paused:

1. a reset of the sim, as a barrier: once its first sample is heard and every sample
   heard is answered, no command of the last run is left in flight;
2. ``~/reset`` of the controller where it offers one (the shipped one does), so that it
   starts the run with no past, as a controller made afresh in process;
3. one atomic parameter set: the case's plant, sensor and actuator, and the
   ``noise_seed`` that gives the coming episode the case's seed
   (:func:`dpend_ros.core.simulation.hardware.episode_seed`);
4. a reset, the controller's answer to its sample, and ``paused`` false;
5. the run to sample N of the episode (t_final), and ``paused`` true.

Each command heard is checked against the torque that the sim took after its sample,
matched by the publisher's sequence numbers, so that a run driven by a command of
another run is found and run again (:data:`ATTEMPTS` in all). Every wait is on progress
(a deadline that restarts while samples come), with the start-up's patience for a
start and a reset; one that sees none for its whole patience is named, with what it
waited for, and its run is tried again the same way. For a deterministic
controller a run's final state equals the in-process run's bit for bit (tested).
"""

import collections
import multiprocessing
import os
import queue
import signal
import sys
import threading
import time
from typing import NamedTuple

from dpend_ros.core.benchmark import robustness
from dpend_ros.core.benchmark.trajectory import Trajectory
from dpend_ros.core.model import physics
from dpend_ros.core.simulation import fields, hardware
from dpend_ros.core.simulation.commands import clamp
from dpend_ros.core.validate import MAX_SEED
from dpend_ros.ros import node as ros_node, processes
from dpend_ros.ros.harness import trial
from dpend_ros.ros.harness.lockstep import Driver, Interrupted, LockstepError
from dpend_ros.ros.topics import effort, phase_state, reset
import numpy as np
from rclpy.parameter_client import AsyncParameterClient
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

#: The lane's node: it hears phase_state and effort_commands, and holds the nominal plant.
NODE_NAME = trial.NODE_NAME
#: Wall seconds to wait for a lane's controller to offer ~/reset when the lane did not
#: start it: after this it is taken to have none.
RESET_DISCOVERY = 3.0
#: Start-up waits take this many timeouts: processes start slowly on a loaded machine.
STARTUP = trial.STARTUP
#: Attempts at a run that took another run's command, or lost samples that it needs
#: (its final one, or for v1 any).
ATTEMPTS = 3
#: The lane's readers keep this many runs' samples and commands: none is lost while the
#: lane's executor catches up with a sim that runs ahead of it.
QUEUE = 2
#: Wall seconds without a command after which a paused lane's controller is taken to
#: be done, when it skipped a sample (rare; a loaded machine may delay an answer long).
QUIET = 0.5


class Row(NamedTuple):
    """The fields of a phase_state sample that a run needs (SI units, absolute angles)."""

    episode: float
    sample: float
    phi1: float
    phi2: float
    omega1: float
    omega2: float
    tau1: float
    tau2: float


class BatteryError(LockstepError):
    """A lane could not run: what did not come up or answer, named."""


class _Stuck(BatteryError):
    """A wait that saw no progress for its whole patience: named, and its run tried again."""


class _Crossed(Exception):
    """A run took a command that was not its controller's answer, or lost samples (v1)."""


def nominal_parameters(proto):
    """Return the plant parameters that the controller is designed from (the protocol's)."""
    p = proto.params
    values = {name: float(getattr(p, name)) for name in physics.PARAM_NAMES
              if name != 'friction_shape'}
    values['friction_shape'] = p.friction_shape
    values['max_effort'] = [float(v) for v in proto.limits]
    values['publish_rate'] = 1.0 / proto.dt
    return values


def case_values(proto, params, sensor, actuator, seed, episode):
    """
    Return the sim's parameters of one run: its plant, sensor and actuator models.

    ``noise_seed`` is chosen so that ``episode`` draws from ``seed``.
    """
    values = {name: getattr(params, name) for name in physics.PARAM_NAMES}
    values.update(
        measurement_noise=[float(v) for v in sensor.noise],
        measurement_delay=float(sensor.delay),
        torque_response=float(actuator.response), torque_noise=[float(v) for v in actuator.noise],
        perturbations=[float(v) for pulse in actuator.pulses for v in pulse],
        noise_seed=(seed - episode) % (MAX_SEED + 1))
    return values


class Lane:
    """
    One namespace: a lockstep dpend_sim, the controller, and this benchmark's node there.

    :param proto: the :class:`~dpend_ros.core.benchmark.protocols.Protocol`
    :param namespace: the lane's namespace
    :param controller: the controller node's name in it
    :param start: the shipped controller to start as ``controller`` (swingup or mppi; True
        for swingup), or None
    :param timeout: wall s to wait for anything to come up, and for each sample
    :param stop: a threading.Event; once set, a waiting lane raises :class:`Interrupted`
    """

    def __init__(self, proto, namespace, controller, start, timeout, stop):
        self.proto = proto
        self.namespace = namespace
        self.controller = controller
        self.timeout = timeout
        self._samples = collections.deque()
        self._commands = []
        self._heard = 0  # samples of phase_state decoded
        self._answered = 0  # commands heard
        self._last_command = -float('inf')
        self._episode = -1
        self._episode_start = None
        self._label, self._index = None, None
        # No rclpy signal handlers: Ctrl-C reaches the main thread as KeyboardInterrupt.
        self._driver = Driver(namespace, timeout, stop, _Stuck)
        try:
            self._open(start)
        except BaseException:
            self.close()
            raise

    def _open(self, start):
        ns, driver = self.namespace, self._driver
        node = driver.node(NODE_NAME)
        for name, value in nominal_parameters(self.proto).items():
            node.declare_parameter(name, value)
        # Each wake-up takes the whole queue: on a loaded machine, one message a wait let
        # the samples a sim makes before its pause lands outlast the barrier's patience.
        samples = node.create_subscription(
            Float64MultiArray, phase_state.TOPIC,
            ros_node.queue_taking(lambda: samples, lambda msg, _info: self._samples.append(msg)),
            phase_state.qos(QUEUE * self.proto.steps))
        heard = effort.hear(node, ros_node.queue_taking(lambda: heard, self._on_command),
                            QUEUE * self.proto.steps)
        if start:
            # A session of its own: Ctrl-C stops the battery, which then stops it.
            executable, arguments = trial.node_arguments(
                'swingup' if start is True else start, self.proto, ns, self.controller)
            driver.start(executable, arguments + ['-p', f'sim_node:={NODE_NAME}'],
                         session=True)
        # Every answer must be heard, the first included: the controller's publisher is
        # matched before the sim publishes anything.
        driver.wait(lambda: heard.get_publisher_count() > 0,
                    f'nothing publishes effort_commands (reliable) in {ns}: is the '
                    f'controller {self.controller} running there?', STARTUP * self.timeout)
        driver.start('sim', trial.sim_arguments(self.proto, ns, allow_negative_losses=True),
                     session=True)
        self._sim = AsyncParameterClient(node, f"{ns.rstrip('/')}/dpend_sim")
        self._reset_sim = node.create_client(Trigger, reset.SERVICE)
        self._reset_controller = node.create_client(Trigger, f'{self.controller}/reset')
        driver.wait(lambda: (self._sim.services_are_ready()
                             and self._reset_sim.service_is_ready() and self._heard_any()),
                    f'the sim in {ns} did not come up', STARTUP * self.timeout)
        # The controller answers the sim's first sample once it has designed itself.
        driver.wait(lambda: self._answered > 0, f'{self.controller} in {ns} did not answer '
                    "the sim's first sample", STARTUP * self.timeout)
        if start:
            driver.wait(self._reset_controller.service_is_ready,
                        f'{self.controller} in {ns} offers no ~/reset', STARTUP * self.timeout)
        else:
            deadline = time.monotonic() + RESET_DISCOVERY
            while not self._reset_controller.service_is_ready() and \
                    time.monotonic() < deadline:
                driver.spin()
            if not self._reset_controller.service_is_ready():
                self._reset_controller = None
                print(f'benchmark: {self.controller} in {ns} offers no ~/reset '
                      '(std_srvs/Trigger): its state carries from one run to the next',
                      file=sys.stderr)

    def _on_command(self, msg, info):
        self._answered += 1
        self._last_command = time.monotonic()
        # The publisher's sequence number tells a command lost to a lagging reader (a
        # reliable writer of depth 10 drops what it holds no more) from one not sent.
        self._commands.append((info['publication_sequence_number'], tuple(msg.data[:2])))

    def _heard_any(self):
        self._drain()
        return self._heard > 0

    def _drain(self):
        """
        Read the samples heard; return them as :class:`Row`, in order.

        Only a row's fields are read, by their index in the message's label: the lane
        reads two messages a lockstep period and must keep up. The first message of each
        episode is kept whole (``self._episode_start``).
        """
        out = []
        while self._samples:
            msg = self._samples.popleft()
            label = msg.layout.dim[0].label if msg.layout.dim else ''
            if label != self._label:
                names = label.split(',')
                missing = [f for f in Row._fields if f not in names]
                if missing:
                    raise BatteryError(f'phase_state in {self.namespace} lacks '
                                       f"{', '.join(missing)}")
                self._label, self._index = label, [names.index(f) for f in Row._fields]
            data = msg.data
            row = Row(*(data[i] for i in self._index))
            self._heard += 1
            if row.episode > self._episode:
                self._episode, self._episode_start = int(row.episode), msg
            out.append(row)
        return out

    def _set(self, values, what):
        self._driver.set_parameters(self._sim, values, what)

    def _trigger(self, client, what):
        return self._driver.trigger(client, what)

    def _quiesce(self):
        """Reset the paused sim as a barrier; wait until no command of the last run is left."""
        # The last run's samples answered first: were its last one and the barrier's to
        # reach the controller at once, it would answer the barrier's only.
        self._settle(time.monotonic())
        before = self._episode
        # The episode this reset began, as the sim's reply names it: a reset of an earlier
        # attempt answered late must not pass for this one (its run would be the wrong one).
        began = reset.episode_of(self._trigger(self._reset_sim, 'the reset').message)
        target = before + 1 if began is None else began

        def reset_heard():
            self._drain()
            return self._episode >= target
        # A reset is a service call and a new episode's first sample: on a loaded machine
        # as slow as a start, so it gets the start-up's patience.
        self._driver.wait(reset_heard, lambda: (
            f'the first sample after a reset did not come (the reset began episode {target}; '
            f'the last sample heard is of episode {self._episode})'), STARTUP * self.timeout)
        self._settle(time.monotonic())

    def _settle(self, since):
        """
        Wait until every sample heard is answered, or the controller is quiet.

        Quiet is :data:`QUIET` s without a command, after ``since``: a controller that got
        two samples at once answers only the latest (the one a lockstep sim waits on). A
        command that comes later all the same is found by the run's check. Each command
        heard is progress: a loaded controller still answering its backlog is slow, not
        stuck.
        """
        def settled():
            self._drain()
            now = time.monotonic()
            return self._answered >= self._heard or (
                now - since >= QUIET and now - self._last_command >= QUIET)
        self._driver.wait(settled, f'{self.controller} did not go quiet',
                          progress=lambda: self._answered)
        self._answered = self._heard  # a skipped sample is no debt to the next run

    def run(self, case):
        """Run one case; return its :class:`~.robustness.CaseResult`."""
        try:
            params, sensor, actuator = robustness.case_models(self.proto, case)
        except ValueError:
            return robustness.CaseResult(False)
        for attempt in range(ATTEMPTS):
            try:
                return self._run(case, params, sensor, actuator)
            except (_Crossed, _Stuck) as failed:
                if attempt == ATTEMPTS - 1:
                    raise BatteryError(f'{failed}, {ATTEMPTS} times') from None
                if isinstance(failed, _Stuck):
                    # Stuck, not wrong: said, and the run starts again from the barrier.
                    print(f'benchmark: {self.namespace}: {failed}; running {case} again',
                          file=sys.stderr)
                    try:
                        self._set({'paused': True}, 'the pause')
                    except _Stuck:
                        pass  # the next attempt waits for the sim again, and names it

    def _run(self, case, params, sensor, actuator):
        n = self.proto.steps
        self._quiesce()
        if self._reset_controller is not None:
            self._trigger(self._reset_controller, f'{self.controller}/reset')
        episode = self._episode + 1
        self._set(case_values(self.proto, params, sensor, actuator, case.seed, episode),
                  f'the values of run {case}')
        self._commands.clear()  # quiescent: the next command heard answers the episode's first
        self._trigger(self._reset_sim, 'the reset')
        rows = {}  # by index in the run: sample - the first's

        def collect():
            # Up to sample N or past it: a lane that lagged may have lost N itself (the
            # sim runs on until it is paused), which would otherwise be waited for.
            for row in self._drain():
                if row.episode == episode:
                    first = rows[0].sample if rows else row.sample
                    rows[int(row.sample - first)] = row
            return bool(rows) and max(rows) >= n

        def first_answered():
            collect()
            return bool(rows) and self._answered >= self._heard and bool(self._commands)
        self._driver.wait(first_answered, f'the first sample of run {case} was not answered')
        if self._episode != episode:
            raise BatteryError(f'the sim in {self.namespace} began episode {self._episode}, '
                               f'not {episode}: does another node reset it?')
        ran = fields.row_params(phase_state.decode(self._episode_start))
        if ran != params:
            raise BatteryError(f'the sim in {self.namespace} ran {ran}, not the plant of run '
                               f'{case}, {params}')
        self._set({'paused': False}, 'the resume')
        self._driver.wait(collect, lambda: (
            f'no sample after {len(rows)} of {n + 1} in run {case} in {self.namespace}: is '
            f'{self.controller} answering joint_states with effort_commands?'),
            progress=lambda: len(rows))
        self._set({'paused': True}, 'the pause')
        if n not in rows:
            raise _Crossed(f'the final sample of run {case} in {self.namespace} was lost')
        self._check(case, rows)
        last = rows[n]
        final = hardware.to_joint(last.phi1, last.phi2, last.omega1, last.omega2)
        x = np.array([hardware.to_joint(r.phi1, r.phi2, r.omega1, r.omega2)
                      for k, r in sorted(rows.items()) if k < n])
        if self.proto.version == 'v1' and len(x) < n:
            # v1 looks at every state; v2 at the final one, which is there.
            raise _Crossed(f'{n - len(x)} samples of run {case} in {self.namespace} were lost')
        traj = Trajectory(None, x, None, None, None, np.array(final))
        return robustness.CaseResult(robustness.trial_success(traj, self.proto.version),
                                     tuple(float(v) for v in final))

    def _check(self, case, rows):
        """
        Check each command heard against the torque the sim took after its sample.

        Command k is the controller's answer to sample k: the k-th publication after the
        run's first (a lockstep controller publishes one command a sample). A command or a
        sample that the lane did not hear (lost while it lagged, which a reliable writer
        of a short history allows) goes unchecked.
        """
        n = self.proto.steps
        start = self._commands[0][0]
        self._driver.wait(lambda: self._commands[-1][0] >= start + n - 1 or
                          time.monotonic() - self._last_command >= QUIET,
                          f'{self.controller} went on answering')
        answers = dict(self._commands)
        for k in range(n):
            answer, row = answers.get(start + k), rows.get(k + 1)
            if answer is None or row is None:
                continue
            if clamp(answer, self.proto.limits).tau != (row.tau1, row.tau2):
                raise _Crossed(f'run {case} in {self.namespace} took {[row.tau1, row.tau2]} '
                               f"N m after sample {k}, not its controller's answer "
                               f'{list(answer)}')

    def close(self):
        """Stop the lane's processes and its node; never raise."""
        self._driver.close()


def namespaces(namespace, sims):
    """Return the lanes' namespaces: ``namespace`` itself for one, else ``namespace_i``."""
    base = namespace.rstrip('/') or '/'
    return [namespace] if sims == 1 else [f'{base}_{i}' for i in range(sims)]


class _Results:
    """The lane's ``done`` queue in this process: results to the caller, errors kept."""

    def __init__(self, on_result, failures):
        self._on_result = on_result
        self._failures = failures

    def put(self, item):
        case, result = item
        if case is not None:
            self._on_result(case, result)
        elif result is not None:
            self._failures.append(result)


def _lane_work(proto, namespace, controller, start, timeout, todo, done, stop):
    """Run cases from ``todo`` on one lane; put (case, result), then (None, error or None)."""
    lane = None
    try:
        lane = Lane(proto, namespace, controller, start, timeout, stop)
        while not stop.is_set():
            try:
                case = todo.get_nowait()
            except queue.Empty:
                break
            done.put((case, lane.run(case)))
    except Interrupted:
        pass
    except (BatteryError, processes.NotInstalledError) as error:
        done.put((None, str(error)))
    finally:
        if lane is not None:
            lane.close()
    done.put((None, None))


class _Stop:
    """A lane process's stop: the parent's event, or the parent gone (killed)."""

    def __init__(self, event):
        self._event = event
        self._parent = os.getppid()

    def is_set(self):
        return self._event.is_set() or os.getppid() != self._parent


def _lane_process(*args):
    # Ctrl-C is the parent's: it sets the stop event, and each lane stops its processes.
    # A parent that is killed sets nothing: the lane sees it gone, and stops them too.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        _lane_work(*args[:-1], _Stop(args[-1]))
    except BaseException as error:  # told to the parent, which stops the other lanes
        args[-2].put((None, f'a lane failed: {error!r}'))
        args[-2].put((None, None))


def run_battery(proto, cases, controller, namespace, start, sims, timeout, on_result):
    """
    Run ``cases`` on ``sims`` lanes side by side; call ``on_result(case, result)`` for each.

    One lane runs in this process; more run in processes of their own, since a lane's
    executor takes two messages a lockstep period and threads would share one
    interpreter. On KeyboardInterrupt the lanes stop (the results given are kept) and it
    is raised again. A lane's failure stops them all and raises :class:`BatteryError`.
    """
    if sims == 1:
        todo, failures = queue.Queue(), []
        for case in cases:
            todo.put(case)
        _lane_work(proto, namespace, controller, start, timeout, todo,
                   _Results(on_result, failures), threading.Event())
        if failures:
            raise BatteryError(failures[0])
        return
    context = multiprocessing.get_context('spawn')  # no fork of a process holding DDS
    todo, done, stop = context.Queue(), context.Queue(), context.Event()
    for case in cases:
        todo.put(case)
    lanes = [context.Process(target=_lane_process, args=(proto, ns, controller, start,
                                                         timeout, todo, done, stop))
             for ns in namespaces(namespace, sims)]
    for lane in lanes:
        lane.start()
    running, failure = len(lanes), None
    try:
        while running:
            try:
                case, result = done.get(timeout=0.1)
            except queue.Empty:
                if not any(lane.is_alive() for lane in lanes):
                    break
                continue
            if case is not None:
                on_result(case, result)
            elif result is None:
                running -= 1
            elif failure is None:
                failure = result
                stop.set()
    finally:
        stop.set()
        for lane in lanes:
            lane.join()
    if failure is not None:
        raise BatteryError(failure)
