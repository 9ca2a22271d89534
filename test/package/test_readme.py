"""The README's tour: every command names what exists, and those the suite can run, run."""

import ast
import csv
import os
import re
import shlex
import subprocess
import sys

from ament_index_python.packages import get_package_share_directory
from dpend_ros.core.simulation import fields
from dpend_ros.ros.nodes import sim_node
from processes import executable, run_tool
import pytest
from recordings import recorded_rows

SOURCE = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
#: Topics the tour may name, as the sim offers them.
TOPICS = {'/joint_states', '/hamiltonian', '/effort_commands', '/phase_state', '/markers',
          '/ghost_states', '/clock', '/diagnostics'}


def readme():
    with open(os.path.join(SOURCE, 'README.md')) as f:
        return f.read()


def commands():
    """Return every command line of the README's sh blocks, comments and wraps removed."""
    lines = []
    for block in re.findall(r'```sh\n(.*?)```', readme(), re.DOTALL):
        for line in block.splitlines():
            line = line.split('  #')[0].strip()
            if line and not line.startswith('#'):
                lines.append(line)
    return lines


def test_the_readme_is_a_tour_and_starts_with_the_two_commands():
    text = readme()
    assert len(text.splitlines()) <= 250
    first_screen = '\n'.join(text.splitlines()[:40])
    assert 'make run' in first_screen and 'make test' in first_screen
    steps = ('See it', 'Push it', 'Record it', 'Plot it', 'Close a loop', 'Train on it',
             'Measure chaos')
    places = [text.index(f'### {step}') for step in steps]
    assert places == sorted(places), 'the tour in its order'


def test_the_python_blocks_run_as_typed(tmp_path):
    blocks = re.findall(r'```python\n(.*?)```', readme(), re.DOTALL)
    assert blocks, 'the tour has Python'
    for block in blocks:
        result = subprocess.run([sys.executable, '-c', block], cwd=tmp_path, timeout=300,
                                capture_output=True, text=True)
        assert result.returncode == 0, (block, result.stderr)


def test_every_executable_parameter_topic_and_launch_argument_exists():
    share = get_package_share_directory('dpend_ros')
    checked = 0
    for line in commands():
        words = shlex.split(line)
        if words[:3] == ['ros2', 'run', 'dpend_ros']:
            assert os.access(executable(words[3]), os.X_OK), line
        elif words[:3] in (['ros2', 'param', 'set'], ['ros2', 'param', 'describe']):
            assert words[3] == '/dpend_sim' and words[4] in sim_node.PARAMETERS, line
            if words[2] == 'set':
                values = {n: d for n, (d, _desc) in sim_node.PARAMETERS.items()}
                value = float(words[5])
                values[words[4]] = int(value) if words[4] == 'ghosts' else value
                sim_node.check_config(values)  # the value is one the sim accepts
        elif words[:2] == ['ros2', 'topic']:
            topic = next(w for w in words[3:] if w.startswith('/'))
            assert topic in TOPICS, line
        elif words[:3] == ['ros2', 'launch', 'dpend_ros']:
            with open(os.path.join(share, 'launch', words[3])) as f:
                tree = ast.parse(f.read())
            declared = {node.args[0].value for node in ast.walk(tree)
                        if isinstance(node, ast.Call)
                        and getattr(node.func, 'id', '') == 'DeclareLaunchArgument'}
            for argument in words[4:]:
                assert argument.split(':=')[0] in declared, line
        else:
            continue
        checked += 1
    assert checked >= 12, "the tour names the package's commands"


@pytest.mark.parametrize('tool', ['plot', 'chaos', 'sim'])
def test_the_tools_run_as_typed(tmp_path, tool):
    """The tour's plot, chaos and sim --help commands, as typed (run.csv: a recording)."""
    with open(tmp_path / 'run.csv', 'w', newline='') as f:
        writer = csv.writer(f)
        writer.writerow(fields.PHASE_FIELDS)
        for row in recorded_rows((2.0, 2.5, 0.0, 0.0), 10, 60000):
            writer.writerow([repr(row[name]) for name in fields.PHASE_FIELDS])
    ran = 0
    for line in commands():
        words = shlex.split(line)
        if words[:4] == ['ros2', 'run', 'dpend_ros', tool]:
            result = run_tool(tool, *words[4:], cwd=tmp_path, timeout=300)
            assert result.returncode == 0, (line, result.stderr)
            ran += 1
    assert ran, f'the tour runs {tool}'
