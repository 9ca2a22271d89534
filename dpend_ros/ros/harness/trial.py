"""
One RealAIGym protocol run on a ROS controller, beside a lockstep dpend_sim.

:func:`run_over_ros` is ``benchmark simulation --node NAME``: it starts a dpend_sim in
lockstep with the protocol's plant (:func:`sim_arguments`) in the controller's
namespace, records its ``phase_state`` and the controller's ``effort_commands``, and
returns the run as the in-process loop's :class:`~dpend_ros.core.benchmark.trajectory.
Trajectory`; with ``start`` it starts a shipped controller's node as NAME first (the
swing-up or the global controller), with the board's gains (:func:`node_arguments`). For
a deterministic controller the two ways give the same trajectory, bit for bit.

Units: s, rad, rad/s, N m.
"""

import dataclasses

from dpend_ros.core import entries
from dpend_ros.core.benchmark import protocols
from dpend_ros.core.benchmark.trajectory import Trajectory
from dpend_ros.core.control import policy
from dpend_ros.core.simulation import fields, hardware
from dpend_ros.core.simulation.commands import clamp
from dpend_ros.ros import processes
from dpend_ros.ros.harness.lockstep import Driver, LockstepError
from dpend_ros.ros.topics import effort, knock, phase_state
import numpy as np
from rclpy.duration import Duration
from rclpy.parameter_client import AsyncParameterClient
from std_msgs.msg import Float64MultiArray

#: The benchmark's node in the controller's namespace: it hears phase_state and
#: effort_commands, and holds the nominal plant when a lane's controller designs from it.
NODE_NAME = 'dpend_benchmark'
#: Start-up waits take this many timeouts: processes start slowly on a loaded machine.
STARTUP = 3.0


def sim_arguments(proto, namespace, **extra):
    """
    Return the dpend_sim command line that runs ``proto`` in lockstep in ``namespace``.

    ``extra`` are more parameters (the battery's ``allow_negative_losses``).

    It starts paused: the benchmark resumes it once its own reader of phase_state has
    matched, so that no sample is lost however long discovery takes on a loaded machine.
    """
    if proto.disturbances is not None:
        extra = {'knock_effort': proto.disturbances.effort,
                 'knock_length': proto.disturbances.length, **extra}
    values = {'plant_file': proto.design, **proto.overrides, 'dt': proto.dt,
              'publish_rate': 1.0 / proto.dt, 'integrator': proto.integrator, 'lockstep': True,
              'real_time_factor': 0.0, 'lockstep_timeout': 10.0, 'command_timeout': 0.0,
              'publish_clock': False, 'initial_phi1': 0.0, 'initial_phi2': 0.0,
              'initial_omega1': 0.0, 'initial_omega2': 0.0,
              'max_effort': list(proto.limits), 'paused': True, **extra}
    return processes.ros_arguments(namespace, values)


def swingup_arguments(proto, namespace, name):
    """Return the swingup command line with the leaderboard's gains, named ``name``."""
    gains = entries.swingup_gains(proto)
    values = {'mode': proto.robot, 'energy_gain': gains.energy_gain,
              'elbow_stiffness': gains.elbow_stiffness, 'catch_cost': gains.catch_cost,
              'lqr_q': list(gains.lqr_q), 'lqr_r': gains.lqr_r,
              'start_torque': gains.start_torque, 'smoothing': gains.smoothing}
    return processes.ros_arguments(namespace, values, name)


def mppi_arguments(proto, namespace, name):
    """Return the mppi command line with the board's gains, named ``name``."""
    gains = entries.mppi_gains(proto)
    values = {'mode': proto.robot, **{
        f.name: list(getattr(gains, f.name)) if f.name == 'lqr_q' else getattr(gains, f.name)
        for f in dataclasses.fields(gains)}}
    return processes.ros_arguments(namespace, values, name)


def policy_arguments(proto, namespace, name):
    """Return the policy command line with the board's shipped policy, named ``name``."""
    entries.shipped_policy(proto.version, proto.robot)  # a board with none is named here
    path = policy.policy_path(entries.tuned_on(proto.version), proto.robot)
    return processes.ros_arguments(namespace, {'mode': proto.robot, 'policy_file': path},
                                   name)


#: The command line of each shipped controller's node, by controller name.
NODE_ARGUMENTS = {'swingup': swingup_arguments, 'mppi': mppi_arguments,
                  'policy': policy_arguments}


def node_arguments(controller, proto, namespace, name):
    """
    Return (executable, command line) of the shipped ``controller``'s node, named ``name``.

    :raises ValueError: naming the controllers that have a node, for one that has none
    """
    if controller not in NODE_ARGUMENTS:
        raise ValueError(f'{controller} runs in process only; the controllers with a node '
                         f"are {', '.join(NODE_ARGUMENTS)}")
    return entries.NODES[controller], NODE_ARGUMENTS[controller](proto, namespace, name)


def run_over_ros(proto, node_name, namespace, start, answer_timeout=10.0,
                 error=LockstepError, seed=protocols.V3_SEED):
    """
    Run ``proto`` with the ROS controller ``node_name``; return its Trajectory.

    The sim publishes sample k, the controller's command k drives the step to sample
    k + 1, and sample k + 1 carries that command as its torque: so the trajectory's row k
    is sample k with the torques of sample k + 1 (the command in force over step k and
    what the actuator applied), and the controller's command k.

    :param answer_timeout: wall s without a new sample before the run is taken as stuck
    :param start: the shipped controller to start as ``node_name`` (swingup or mppi; True
        for swingup), or None to find one running
    :param error: the exception class of the problems named (the command's own)
    :param seed: v3's knocks' seed; the benchmark sends them to the sim's ``knock`` topic,
        each with its time, before the run starts
    """
    start = 'swingup' if start is True else start
    driver = Driver(namespace, answer_timeout, error=error, signals=True)
    samples, commands = {}, []
    try:
        node = driver.node(NODE_NAME)

        def on_sample(msg):
            values = phase_state.decode(msg)
            if values['episode'] == 0:
                samples[values['sample']] = values

        def on_command(msg):
            commands.append(tuple(msg.data[:2]))
        reader = node.create_subscription(Float64MultiArray, phase_state.TOPIC, on_sample,
                                          phase_state.qos(proto.steps + 10))
        heard = effort.hear(node, on_command, proto.steps + 10)
        if start:
            driver.start(*node_arguments(start, proto, namespace, node_name), log_level=None)
        # The controller's commands are recorded as they go out: its publisher must be
        # matched before the first sample, or the first commands would be missed.
        driver.wait(lambda: heard.get_publisher_count() > 0,
                    f'nothing publishes effort_commands (reliable) in {namespace}: is the '
                    f'controller {node_name} running there?', STARTUP * answer_timeout)
        driver.start('sim', sim_arguments(proto, namespace), log_level=None)
        sim = AsyncParameterClient(node, f"{namespace.rstrip('/')}/dpend_sim")
        driver.wait(lambda: reader.get_publisher_count() > 0 and sim.services_are_ready(),
                    f'the sim in {namespace} did not come up', STARTUP * answer_timeout)
        if proto.disturbances is not None:
            _schedule_knocks(driver, node, proto, seed, namespace, answer_timeout)
        driver.set_parameters(sim, {'paused': False}, 'the resume', STARTUP * answer_timeout)
        driver.wait(lambda: proto.steps in samples and len(commands) >= proto.steps,
                    lambda: f'no sample after {len(samples)} of {proto.steps}: is the '
                    f'controller {node_name} running in {namespace}, answering joint_states '
                    'with effort_commands?', progress=lambda: len(samples) + len(commands))
    finally:
        driver.close()
    return _trajectory(proto, samples, commands, namespace, error, seed)


def _schedule_knocks(driver, node, proto, seed, namespace, answer_timeout):
    """Send v3's knocks to the paused sim, each at its time; return once all are taken."""
    scheduled, _spares = proto.disturbances.draw(seed, proto.t_final)
    publisher = node.create_publisher(Float64MultiArray, knock.TOPIC, knock.qos())
    driver.wait(lambda: publisher.get_subscription_count() > 0,
                f'the sim in {namespace} does not take knocks', STARTUP * answer_timeout)
    for k in scheduled:
        publisher.publish(knock.make_message(k.q1, k.q2, k.time))
    # Taken by the sim's reader before the run starts: the first is due at 2.75 s at the
    # earliest, and a late one would show in the run's check below.
    if not publisher.wait_for_all_acked(Duration(seconds=STARTUP * answer_timeout)):
        raise driver.error(f'the sim in {namespace} did not take the knocks')


def _trajectory(proto, samples, commands, namespace, error, seed=protocols.V3_SEED):
    """Return the run's Trajectory from its samples and commands, each checked."""
    missing = [k for k in range(proto.steps + 1) if k not in samples]
    if missing:
        raise error(f'{len(missing)} samples of phase_state were not received, the first '
                    f'{missing[0]}')
    rows = [samples[k] for k in range(proto.steps + 1)]
    t = np.array([r['t'] for r in rows[:-1]])
    x = np.array([hardware.to_joint(r['phi1'], r['phi2'], r['omega1'], r['omega2'])
                  for r in rows[:-1]])
    # Sample k + 1 tells the command in force over step k and what the actuator applied.
    commanded = [(r['tau1'], r['tau2']) for r in rows[1:]]
    u = np.array([(r['tau1_applied'], r['tau2_applied']) for r in rows[1:]])
    u_con = np.array(commands[:proto.steps])
    x_meas = np.array([hardware.to_joint(r['phi1_measured'], r['phi2_measured'],
                                         r['omega1_measured'], r['omega2_measured'])
                       for r in rows[:-1]])
    # Each command heard is the torque the sim applied next, clamped: none was missed.
    for k in range(proto.steps):
        if clamp(commands[k], proto.limits).tau != commanded[k]:
            raise error(
                f'the command heard for sample {k}, {list(commands[k])} N m, is not the '
                f'torque the sim took after it, {list(commanded[k])} N m: a command was lost '
                'or another node publishes effort_commands in ' + namespace)
    # The sim's plant must be the protocol's: the controller was scored on it.
    if fields.row_params(rows[0]) != proto.params:
        raise error(f'the sim ran {fields.row_params(rows[0])}, not the plant of the '
                    f'protocol, {proto.params}')
    if proto.disturbances is None:
        return Trajectory(t, x, u, x_meas, u_con)
    last = rows[-1]
    final = np.array(hardware.to_joint(last['phi1'], last['phi2'], last['omega1'],
                                       last['omega2']))
    traj = Trajectory(t, x, u, x_meas, u_con.copy(), final)
    _knocked(proto, traj, commanded, seed, namespace, error)
    return traj


def _knocked(proto, traj, commanded, seed, namespace, error):
    """
    Put the knocks' commands in ``traj``; check that the sim knocked where they were due.

    The knocks are a function of the states: the same knocker over the run's states gives
    the knocks' commands (the rows' commands while a knock runs, as in process) and
    says at which steps the sim's applied torques must be the knock's, clamped.
    """
    knocker = proto.disturbances.knocker(proto.params, seed, proto.t_final, proto.dt)
    limit = proto.disturbances.effort
    for k in range(len(traj.t)):
        pushed = knocker.torques(tuple(traj.x_meas[k]))
        expected = commanded[k] if pushed is None else clamp(pushed, (limit, limit)).tau
        if tuple(traj.u[k]) != tuple(expected):
            raise error(f'at t = {traj.t[k]:.3f} s the sim in {namespace} applied '
                        f'{list(traj.u[k])} N m, not the '
                        f"{'command' if pushed is None else 'knock'} {list(expected)} N m: "
                        'was a knock taken late, or does another node knock it?')
        if pushed is not None:
            traj.u_con[k] = pushed
    traj.intervals = list(knocker.intervals)
