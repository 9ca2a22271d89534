"""The package as colcon builds it and as ros2 run finds it."""

import ast
import importlib.util
import os
import subprocess
from xml.etree import ElementTree

from ament_index_python.packages import get_package_prefix, get_package_share_directory
import pytest
import yaml

SOURCE = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def test_colcon_identifies_ament_python():
    out = subprocess.run(['colcon', 'list', '--base-paths', SOURCE], capture_output=True,
                         text=True, check=True).stdout
    assert 'dpend_ros' in out and '(ros.ament_python)' in out


def test_installed_layout():
    prefix = get_package_prefix('dpend_ros')
    for exe in ('sim', 'recorder', 'plot', 'swingup', 'view'):
        assert os.access(os.path.join(prefix, 'lib', 'dpend_ros', exe), os.X_OK), exe
    marker = os.path.join(prefix, 'share', 'ament_index', 'resource_index', 'packages',
                          'dpend_ros')
    assert os.path.isfile(marker)
    share = get_package_share_directory('dpend_ros')
    for path in ('package.xml', 'config/params.yaml', 'launch/dpend.launch.py',
                 'launch/swingup.launch.py', 'config/swingup_pendubot.yaml',
                 'config/swingup_acrobot.yaml', 'config/acrobot.yaml',
                 'config/pendubot.yaml', 'urdf/dpend.urdf.xacro', 'rviz/dpend.rviz',
                 'web/index.html', 'web/view.js', 'web/view.css'):
        assert os.path.isfile(os.path.join(share, path)), path


def test_no_file_the_package_ships_is_ignored_by_git():
    # A clean clone is what CI and users build: a shipped file that .gitignore hides
    # (the TVLQR plans once were) is on the developer's disk and nowhere else.
    # .git is a directory in a clone and a file in a worktree (git worktree add).
    if not os.path.exists(os.path.join(SOURCE, '.git')):
        pytest.fail(f'{SOURCE} is no git checkout: this test reads the tracked files')
    shipped = ('dpend_ros', 'config', 'launch', 'urdf', 'rviz', 'foxglove', 'resource')
    ignored = subprocess.run(
        ['git', 'ls-files', '--others', '--ignored', '--exclude-standard', '--', *shipped],
        cwd=SOURCE, capture_output=True, text=True, check=True).stdout.split()
    assert [path for path in ignored if '__pycache__' not in path] == []


def test_one_version():
    xml_version = ElementTree.parse(os.path.join(SOURCE, 'package.xml')).findtext('version')
    from importlib.metadata import version
    assert version('dpend_ros') == xml_version


def test_params_yaml_lists_every_sim_parameter_with_its_default():
    from dpend_ros.ros.nodes.sim_node import PARAMETERS
    with open(os.path.join(get_package_share_directory('dpend_ros'),
                           'config', 'params.yaml')) as f:
        shipped = yaml.safe_load(f)['/**/dpend_sim']['ros__parameters']
    assert set(shipped) == set(PARAMETERS)
    for name, (default, _desc) in PARAMETERS.items():
        assert shipped[name] == default and type(shipped[name]) is type(default), name


@pytest.mark.parametrize('name', ['dpend.launch.py', 'swingup.launch.py'])
def test_launch_file_parses(name):
    with open(os.path.join(get_package_share_directory('dpend_ros'), 'launch', name)) as f:
        tree = ast.parse(f.read())
    names = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
    assert 'generate_launch_description' in names


@pytest.mark.parametrize('mode', ['pendubot', 'acrobot', 'full'])
def test_swingup_configs_name_real_parameters(mode):
    from dpend_ros.ros.nodes.sim_node import PARAMETERS as SIM
    from dpend_ros.ros.nodes.swingup_node import PARAMETERS as SWINGUP
    with open(os.path.join(get_package_share_directory('dpend_ros'), 'config',
                           f'swingup_{mode}.yaml')) as f:
        shipped = yaml.safe_load(f)
    assert set(shipped['/**/dpend_sim']['ros__parameters']) <= set(SIM)
    assert set(shipped['/**/dpend_swingup']['ros__parameters']) <= set(SWINGUP)
    assert shipped['/**/dpend_swingup']['ros__parameters']['mode'] == mode


def generated_outputs():
    """Return docs/generate.py's {path: make} (it lives outside the package, as a script)."""
    spec = importlib.util.spec_from_file_location(
        'generate', os.path.join(SOURCE, 'docs', 'generate.py'))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.OUTPUTS


@pytest.mark.parametrize('path', ['docs/parameters.md', 'config/params.yaml',
                                  'docs/benchmarks.md', 'README.md', 'docs/control.md',
                                  'docs/chaos.md', 'docs/leaderboard.md', 'docs/gym.md'])
def test_generated_docs_are_current(path):
    """The reference, the benchmark page and the quoted figures are made, not typed."""
    make = generated_outputs()[os.path.join(*path.split('/'))]
    with open(os.path.join(SOURCE, path)) as f:
        assert f.read() == make(), f'{path} is stale: run make docs'


def test_params_yaml_reads_back_as_the_declared_types():
    from dpend_ros.ros.nodes import recorder_node
    with open(os.path.join(SOURCE, 'config', 'params.yaml')) as f:
        shipped = yaml.safe_load(f)['/**/dpend_recorder']['ros__parameters']
    for name, (default, _desc) in recorder_node.PARAMETERS.items():
        assert shipped[name] == default and type(shipped[name]) is type(default), name


def test_the_foxglove_layout_is_installed_and_names_what_the_sim_publishes():
    import json
    import re
    from ament_index_python.packages import get_package_share_directory
    from dpend_ros.core.simulation.fields import PHASE_FIELDS
    from dpend_ros.ros.topics import recorded
    path = os.path.join(get_package_share_directory('dpend_ros'), 'foxglove', 'dpend.json')
    with open(path) as f:
        layout = json.load(f)
    panels = layout['configById']
    assert {name.split('!')[0] for name in panels} >= {'3D', 'Plot', 'DiagnosticSummary'}
    assert panels['3D!dpend']['topics'] == {'/markers': {'visible': True}}
    paths = [p for panel in panels.values() for p in panel.get('paths', [])]
    for entry in paths:
        topic, field = re.match(r'(/\w+)\.(.*)', entry['value']).groups()
        assert topic.strip('/') in recorded.TYPES, topic
        index = re.fullmatch(r'data\[(\d+)\]', field)
        if topic == '/phase_state' and index:
            # The label says which field: the index must still be that field's.
            assert PHASE_FIELDS[int(index.group(1))] == entry['label'], entry
