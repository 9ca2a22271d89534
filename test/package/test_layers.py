"""The floors of the house: import-linter's contracts (setup.cfg) hold, and they can fail."""

import os
import shutil
import subprocess
import sys

import pytest

SOURCE = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def lint_imports(root):
    """Run import-linter on the package in ``root``; return the CompletedProcess."""
    env = dict(os.environ, PYTHONPATH=root)
    return subprocess.run(
        [sys.executable, '-c', 'import sys; from importlinter.cli import lint_imports_command;'
         'sys.exit(lint_imports_command())', '--no-cache', os.path.join(root, 'setup.cfg')],
        cwd=root, env=env, capture_output=True, text=True, timeout=120)


def test_the_contracts_are_kept():
    run = lint_imports(SOURCE)
    assert run.returncode == 0, run.stdout + run.stderr
    assert 'Contracts: 8 kept, 0 broken.' in run.stdout


@pytest.mark.parametrize('module, line, contract', [
    ('core/model/physics.py', 'import rclpy', 'The core imports no ROS'),
    ('core/simulation/simulation.py', 'from dpend_ros.ros.topics import phase_state',
     'The ROS adapters'),
    ('tools/plot.py', 'from dpend_ros.ros.nodes import sim_node', 'The ROS adapters'),
    ('core/control/swingup.py', 'from dpend_ros.core.benchmark import protocols',
     'Controllers never import a protocol'),
    ('core/benchmark/battery.py', 'from dpend_ros.core.control import swingup',
     'Protocols run a controller through its interface only'),
    ('core/model/physics.py', 'from dpend_ros.core.simulation import commands',
     'The core by concept'),
    ('core/chaos/analysis.py', 'from dpend_ros.core.benchmark import scores',
     'The core by concept'),
    ('ros/nodes/sim_node.py', 'from dpend_ros.ros.harness import lockstep',
     'The ROS floor: the nodes and the harness'),
    ('ros/topics/effort.py', 'from dpend_ros.ros.nodes import sim_node',
     'The ROS floor: the nodes and the harness'),
    ('web/protocol.py', 'from std_msgs.msg import Float64MultiArray', 'without rclpy'),
])
def test_breaking_a_contract_on_purpose_fails(tmp_path, module, line, contract):
    shutil.copytree(os.path.join(SOURCE, 'dpend_ros'), tmp_path / 'dpend_ros',
                    ignore=shutil.ignore_patterns('__pycache__'))
    shutil.copy(os.path.join(SOURCE, 'setup.cfg'), tmp_path / 'setup.cfg')
    path = tmp_path / 'dpend_ros' / module
    path.write_text(path.read_text() + f'\n{line}  # noqa\n')
    run = lint_imports(str(tmp_path))
    assert run.returncode != 0, run.stdout
    broken = run.stdout.split('Broken contracts', 1)[-1]
    assert contract in broken, run.stdout
