"""dpend_ros.ros.node: the rclpy internals it relies on, and the one main() of every node."""

import subprocess
import sys

from dpend_ros.ros.node import accept_integers_for, OVERRIDES_ATTRIBUTE
from processes import run_tool
import pytest
import rclpy
from rclpy.parameter import Parameter


def test_parameter_overrides_are_still_a_dict_that_declare_parameter_reads(ros):
    """If rclpy moves this, integers on the command line would silently stop working."""
    node = rclpy.create_node(
        'dpend_overrides_probe', context=ros.context,
        parameter_overrides=[Parameter('m2', value=2), Parameter('max_effort', value=[0, 5])])
    try:
        overrides = getattr(node, OVERRIDES_ATTRIBUTE, None)
        assert isinstance(overrides, dict), f'rclpy Node has no dict {OVERRIDES_ATTRIBUTE}'
        assert overrides['m2'].type_ == Parameter.Type.INTEGER
        accept_integers_for(node, ('m2', 'max_effort'))
        assert node.declare_parameter('m2', 1.0).value == 2.0
        assert node.declare_parameter('max_effort', [10.0, 10.0]).value == [0.0, 5.0]
        assert node.get_parameter('m2').type_ == Parameter.Type.DOUBLE
        # And at runtime, through the pre-set callback.
        assert node.set_parameters([Parameter('m2', value=3)])[0].successful
        assert node.get_parameter('m2').value == 3.0
    finally:
        node.destroy_node()


@pytest.mark.parametrize('executable, node, parameter', [
    ('sim', 'dpend_sim', 'real_time_factor'), ('recorder', 'dpend_recorder', 'output_path'),
    ('view', 'dpend_view', 'token'), ('swingup', 'dpend_swingup', 'energy_gain')])
@pytest.mark.parametrize('flag', ['-h', '--help'])
def test_help_prints_the_usage_and_starts_nothing(tmp_path, executable, node, parameter,
                                                  flag):
    done = run_tool(executable, flag, cwd=tmp_path, timeout=60)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith(f'usage: ros2 run dpend_ros {executable} ')
    assert f'parameters of {node}' in done.stdout and f'\n  {parameter} (' in done.stdout
    assert list(tmp_path.iterdir()) == [], 'no node ran: the recorder wrote no CSV'
    assert done.stderr == ''


PROBE = """
import os, signal, sys
from dpend_ros.ros import node

class Probe(node.DpendNode):
    def __init__(self):
        super().__init__('dpend_probe')

    def spin(self):
        if sys.argv[1] == 'signalled':
            os.kill(os.getpid(), signal.SIGINT)  # the handler raises KeyboardInterrupt
            try:
                while True:
                    pass
            except KeyboardInterrupt:
                pass
        # What rclpy's pybind11 layer raises when a KeyboardInterrupt meets a take.
        raise RuntimeError(node.PYBIND_INTERRUPTED + ' to Python object')

node.main(Probe, 'dpend_probe', [sys.argv[0], '--ros-args'])
print('clean exit')
"""


@pytest.mark.parametrize('how, clean', [('signalled', True), ('not', False)])
def test_an_interrupt_that_surfaces_as_pybinds_runtime_error_is_a_clean_stop(
        tmp_path, how, clean):
    """A KeyboardInterrupt raised inside a take reaches main as a RuntimeError."""
    script = tmp_path / 'probe.py'
    script.write_text(PROBE)
    done = subprocess.run([sys.executable, str(script), how], capture_output=True,
                          text=True, timeout=60)
    if clean:
        assert done.returncode == 0 and 'clean exit' in done.stdout, done.stderr
        assert 'Traceback' not in done.stderr
    else:
        # Without a signal it is a real error, and main does not hide it.
        assert done.returncode != 0 and 'RuntimeError' in done.stderr
