"""Helpers for tests that drive dpend_sim the way the ros2 command line does."""

import os
import time

from dpend_ros.core.model import physics
from dpend_ros.core.simulation import fields
from dpend_ros.core.simulation.fields import PHASE_FIELDS as FIELDS
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import (
    DescribeParameters, GetParameters, SetParameters, SetParametersAtomically)
from rclpy.parameter import Parameter, parameter_value_to_python
from std_msgs.msg import Float64MultiArray


def sim_args(namespace, **params):
    """Command-line arguments for sim: a namespace and -p overrides."""
    args = ['--ros-args', '-r', f'__ns:={namespace}']
    for name, value in params.items():
        if isinstance(value, (list, tuple)):
            value = '[' + ','.join(str(v) for v in value) + ']'
        args += ['-p', f'{name}:={value}']
    return args


def set_parameters(ros, node, **values):
    """Call SetParameters as `ros2 param set` does: types as the values are typed."""
    request = SetParameters.Request(
        parameters=[Parameter(name, value=value).to_parameter_msg()
                    for name, value in values.items()])
    return ros.call(SetParameters, f'{node}/set_parameters', request).results


def set_parameters_atomically(ros, node, **values):
    """SetParametersAtomically, as `ros2 param load` uses it: all or nothing."""
    request = SetParametersAtomically.Request(
        parameters=[Parameter(name, value=value).to_parameter_msg()
                    for name, value in values.items()])
    return ros.call(SetParametersAtomically, f'{node}/set_parameters_atomically',
                    request).result


def get_parameters(ros, node, *names):
    """Return ParameterValue messages by name, as `ros2 param get` reads them."""
    response = ros.call(GetParameters, f'{node}/get_parameters',
                        GetParameters.Request(names=list(names)))
    return dict(zip(names, response.values))


def get_parameter_values(ros, node, *names):
    return {n: parameter_value_to_python(v) for n, v in get_parameters(ros, node, *names).items()}


DOUBLE = ParameterType.PARAMETER_DOUBLE


def describe(ros, node, *names):
    response = ros.call(DescribeParameters, f'{node}/describe_parameters',
                        DescribeParameters.Request(names=list(names)))
    return {d.name: d for d in response.descriptors}


def phase_rows(messages):
    """phase_state messages as dicts, checking the layout label names the fields."""
    rows = []
    for msg in messages:
        assert isinstance(msg, Float64MultiArray)
        assert msg.layout.dim[0].label == ','.join(FIELDS)
        rows.append(dict(zip(FIELDS, msg.data)))
    return rows


def row_params(row):
    return fields.row_params(row)


def row_state(row):
    return (row['phi1'], row['phi2'], row['p1'], row['p2'])


def check_row_consistent(row, tol=1e-9):
    """p, omega and H of a row belong together under the row's own parameters."""
    params = row_params(row)
    state = row_state(row)
    omega = physics.momentum_to_omega(state, params)
    assert abs(omega[0] - row['omega1']) <= tol and abs(omega[1] - row['omega2']) <= tol
    assert abs(physics.hamiltonian(state, params) - row['H']) <= tol * max(1.0, abs(row['H']))


def steps_between(a, b, dt):
    steps = round((b['t'] - a['t']) / dt)
    assert abs(a['t'] + steps * dt - b['t']) < 1e-9
    return steps


def check_consecutive(a, b, dt, integrator='rk4', tol=1e-9):
    """
    Row b follows from row a by whole steps of dt under unchanged parameters.

    The torques of row a are held over the steps in between, as the sim holds a command,
    and the work W of row b follows from row a's by the same steps.
    """
    predicted, work = physics.integrate_forced(
        row_state(a), row_params(a), dt, steps_between(a, b, dt), (a['tau1'], a['tau2']),
        a['W'], integrator)
    got = row_state(b)
    assert max(abs(x - y) for x, y in zip(predicted, got)) <= tol, (a, b)
    assert abs(work - b['W']) <= tol, (a, b)


def find_change(before, after, old, new, dt):
    """Return the step at which the parameters changed, given the samples either side."""
    n = steps_between(before, after, dt)
    old_step = physics.make_rk4_step(old, dt)
    new_step = physics.make_rk4_step(new, dt)
    state = row_state(before)
    for j in range(n + 1):
        omega = physics.momentum_to_omega(state, old)
        trial = physics.state_from_omega(*state[:2], *omega, new)
        for _ in range(n - j):
            trial = new_step(trial)
        if max(abs(a - b) for a, b in zip(trial, row_state(after))) <= 1e-9:
            return j
        state = old_step(state)
    raise AssertionError('no step at which a change of parameters explains the samples')


def rows_in(path):
    """Return how many rows (header excluded) a CSV being written holds; 0 if none yet."""
    if not os.path.exists(path):
        return 0
    with open(path) as f:
        return max(0, sum(1 for _ in f) - 1)


def wait_until(predicate, timeout=60.0, what='condition', alive=()):
    """
    Poll ``predicate`` to a deadline made for a loaded machine; a sleep is no wait.

    ``alive``: processes (:class:`processes.RosProcess`) the wait is on; one that exits
    fails it at once, with its output, and a timeout shows what they printed.
    """
    deadline = time.monotonic() + timeout
    while not predicate():
        for process in alive:
            assert process.popen.poll() is None, (
                f'waiting for {what}, the process exited ({process.popen.returncode}):\n'
                f'{process.output()}')
        if time.monotonic() >= deadline:
            printed = ''.join(f'\n{process.output()}' for process in alive)
            raise AssertionError(f'timed out waiting for {what}{printed}')
        time.sleep(0.02)
