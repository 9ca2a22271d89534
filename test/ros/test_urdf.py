"""urdf/dpend.urdf.xacro against the physics, through Pinocchio's URDF parser and kinematics."""

import math
import os

from ament_index_python.packages import get_package_share_directory
from dpend_ros.core.model import physics, plant
from dpend_ros.ros.nodes import sim_node
from dpend_ros.ros.topics import markers
import numpy as np
import pinocchio
import pytest
from sim_helpers import wait_until
import xacro
import yaml

SHARE = get_package_share_directory('dpend_ros')
XACRO = os.path.join(SHARE, 'urdf', 'dpend.urdf.xacro')


def expand(**args):
    return xacro.process_file(XACRO, mappings={k: str(v) for k, v in args.items()}).toxml()


def configuration(model, angles):
    """Return q for joint_states positions by name; a continuous joint takes (cos, sin)."""
    q = pinocchio.neutral(model)
    for name, angle in angles.items():
        joint = model.joints[model.getJointId(name)]
        assert joint.nq == 2, 'a continuous joint'
        q[joint.idx_q:joint.idx_q + 2] = (math.cos(angle), math.sin(angle))
    return q


@pytest.mark.parametrize('args', [
    {},
    {'m1': 2.5, 'm2': 0.4, 'l1': 0.7, 'l2': 1.3},
    {'joint1_name': 'shoulder', 'joint2_name': 'elbow_joint', 'l1': 1.1},
])
def test_bob_frames_are_physics_positions_at_random_absolute_angles(args):
    model = pinocchio.buildModelFromXML(expand(**args), mimic=True)
    data = model.createData()
    names = (args.get('joint1_name', 'joint1'), args.get('joint2_name', 'joint2'))
    # The mimic joint is not free: q holds exactly the two joints of joint_states.
    assert model.nv == 2
    params = physics.Params(m1=args.get('m1', 1.0), m2=args.get('m2', 1.0),
                            l1=args.get('l1', 1.0), l2=args.get('l2', 1.0))
    bob1, bob2 = model.getFrameId('bob1'), model.getFrameId('bob2')
    rng = np.random.default_rng(8)
    for phi1, phi2 in rng.uniform(-10.0, 10.0, size=(200, 2)):
        pinocchio.framesForwardKinematics(
            model, data, configuration(model, {names[0]: phi1, names[1]: phi2}))
        x1, y1, x2, y2 = physics.positions(phi1, phi2, params)
        for frame, (x, y) in ((bob1, (x1, y1)), (bob2, (x2, y2))):
            got = data.oMf[frame].translation
            assert np.max(np.abs(got - (x, 0.0, y))) < 1e-12, (phi1, phi2, got, (x, y))
    total = sum(inertia.mass for inertia in model.inertias)
    assert math.isclose(total, params.m1 + params.m2, rel_tol=1e-12)


@pytest.mark.parametrize('args', [
    {},
    {'m1': 0.5, 'm2': 0.6, 'l1': 0.2, 'l2': 0.3, 'r1': 0.15, 'r2': 0.25, 'I1': 0.02,
     'I2': 0.05},
    {'design': 'design_C.1/model_1.0'},
])
def test_inertials_give_the_physics_mass_matrix(args):
    """The URDF's links, through Pinocchio's crba, are the plant's M on absolute angles."""
    if 'design' in args:
        params = plant.load_params(args['design'], Ir=0.0)  # no motor in a URDF
        args = {name: getattr(params, name) for name in ('m1', 'm2', 'l1', 'l2', 'r1', 'r2',
                                                         'I1', 'I2')}
    else:
        params = physics.Params(**args)
    model = pinocchio.buildModelFromXML(expand(**args), mimic=True)
    rng = np.random.default_rng(9)
    for phi1, phi2 in rng.uniform(-10.0, 10.0, size=(50, 2)):
        # A fresh Data each time: with a mimic joint, pin 4.1's crba adds the coupling
        # into a reused one instead of overwriting it.
        mass = pinocchio.crba(model, model.createData(),
                              configuration(model, {'joint1': phi1, 'joint2': phi2}))
        mass = np.triu(mass) + np.triu(mass, 1).T
        # The URDF's point masses carry a tiny inertia (1e-9 kg m^2) that tools insist on.
        np.testing.assert_allclose(mass, physics.mass_matrix(phi1, phi2, params), rtol=0,
                                   atol=3e-9)


def test_defaults_match_the_sim_and_the_markers():
    xml = expand()
    model = pinocchio.buildModelFromXML(xml, mimic=True)
    # With the default names, joint_states goes in as it is.
    assert list(sim_node.PARAMETERS['joint_names'][0]) == ['joint1', 'joint2']
    assert {'joint1', 'joint2'} <= set(model.names)
    # The root link is the sim's default fixed_frame, so RViz shows both in one frame.
    assert f'<link name="{markers.DEFAULT_FIXED_FRAME}"/>' in xml
    # The bobs are drawn as the markers draw them.
    for mass in (1.0, 2.0):
        xml = expand(m2=mass)
        radius = markers.bob_diameter(mass) / 2.0
        assert any(math.isclose(float(s.split('"')[1]), radius, rel_tol=1e-9)
                   for s in xml.split('<sphere radius=')[1:])


def test_rviz_config_shows_what_the_sim_and_the_urdf_publish(ros, launch, namespace):
    with open(os.path.join(SHARE, 'rviz', 'dpend.rviz')) as f:
        config = yaml.safe_load(f)
    manager = config['Visualization Manager']
    assert manager['Global Options']['Fixed Frame'] == markers.DEFAULT_FIXED_FRAME
    displays = {d['Class']: d for d in manager['Displays']}
    assert {'rviz_default_plugins/RobotModel', 'rviz_default_plugins/TF',
            'rviz_default_plugins/MarkerArray'} <= set(displays)
    # robot_state_publisher's topic, relative like everything in the launch file.
    robot = displays['rviz_default_plugins/RobotModel']
    assert robot['Description Topic']['Value'] == 'robot_description'
    marker_topic = displays['rviz_default_plugins/MarkerArray']['Topic']['Value']
    assert marker_topic == markers.TOPIC
    # The sim publishes that topic, in its namespace, with the type RViz expects.
    launch('sim', '--ros-args', '-r', f'__ns:={namespace}')
    expected = (f'{namespace}/{marker_topic}', ['visualization_msgs/msg/MarkerArray'])
    wait_until(lambda: expected in ros.node.get_topic_names_and_types(),
               what=f'{expected[0]} to be advertised')
