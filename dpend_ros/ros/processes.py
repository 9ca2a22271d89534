"""
Start and stop the package's installed executables, as `ros2 run` would run them.

Shared by ``benchmark`` and the ROS env (:mod:`dpend_ros.ros.harness.gym_env`), which start a
dpend_sim (and a controller) of their own.
"""

import os
import signal
import subprocess


class NotInstalledError(RuntimeError):
    """dpend_ros is not installed in a sourced ROS environment."""


def executable(name):
    """Return the path of an installed executable of dpend_ros, as `ros2 run` finds it."""
    from ament_index_python.packages import get_package_prefix, PackageNotFoundError
    try:
        prefix = get_package_prefix('dpend_ros')
    except PackageNotFoundError:
        raise NotInstalledError('this needs dpend_ros installed in a ROS environment '
                                '(source install/setup.bash)') from None
    return os.path.join(prefix, 'lib', 'dpend_ros', name)


def ros_value(value):
    """Return the ``-p NAME:=VALUE`` text of a parameter value, its type kept."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (list, tuple)):
        return '[' + ','.join(repr(float(v)) for v in value) + ']'
    return repr(value) if isinstance(value, float) else str(value)


def ros_arguments(namespace, values, node_name=None):
    """Return ``--ros-args`` that set ``values`` ({name: value}) in ``namespace``."""
    args = ['--ros-args', '-r', f'__ns:={namespace}']
    if node_name is not None:
        args += ['-r', f'__node:={node_name}']
    return args + [arg for name, value in values.items()
                   for arg in ('-p', f'{name}:={ros_value(value)}')]


def stop(process, timeout=10.0):
    """Stop a started process: SIGINT, then SIGKILL; never raise."""
    if process.poll() is None:
        try:
            process.send_signal(signal.SIGINT)
            process.wait(timeout)
        except (subprocess.TimeoutExpired, OSError):
            process.kill()
            process.wait()
