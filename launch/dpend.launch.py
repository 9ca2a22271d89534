"""
Launch the double-pendulum sim and recorder, and on request the web view and RViz.

For ROS installs.

    ros2 launch dpend_ros dpend.launch.py [namespace:=/left] [record:=false] [view:=true]
        [rviz:=true l1:=1.0 l2:=1.0 m1:=1.0 m2:=1.0]

rviz:=true also starts robot_state_publisher with urdf/dpend.urdf.xacro expanded for the
given lengths and masses (give the ones in the params file), and rviz2 with rviz/dpend.rviz.
What they need is checked before anything starts: a missing package is one error line,
and no node is left running.
"""

import os
import shutil

from ament_index_python.packages import get_package_share_directory, PackageNotFoundError
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.conditions import IfCondition
from launch.substitutions import Command, LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue

#: What rviz:=true needs beyond dpend_ros: ROS packages, and xacro's command (a ROS
#: package on a ROS install, a pip package on a pip one).
RVIZ_PACKAGES = ('robot_state_publisher', 'rviz2')


def missing_for_rviz():
    """Return what rviz:=true needs that this install lacks."""
    missing = []
    for name in RVIZ_PACKAGES:
        try:
            get_package_share_directory(name)
        except PackageNotFoundError:
            missing.append(name)
    if shutil.which('xacro') is None:
        missing.append('xacro')
    return missing


def nodes(context):
    """Return the nodes to start, once what they need is known to be there."""
    rviz_on = LaunchConfiguration('rviz').perform(context).lower() in ('true', '1', 'yes')
    missing = missing_for_rviz() if rviz_on else []
    if missing:
        raise RuntimeError(
            f"rviz:=true needs {', '.join(missing)}, which this ROS install lacks (apt "
            f"install {' '.join('ros-jazzy-' + m.replace('_', '-') for m in missing)}); "
            'nothing was started')
    share = get_package_share_directory('dpend_ros')
    params = LaunchConfiguration('params_file')
    namespace = LaunchConfiguration('namespace')
    urdf = Command([
        'xacro ', os.path.join(share, 'urdf', 'dpend.urdf.xacro'),
        ' m1:=', LaunchConfiguration('m1'), ' m2:=', LaunchConfiguration('m2'),
        ' l1:=', LaunchConfiguration('l1'), ' l2:=', LaunchConfiguration('l2')])
    rviz = IfCondition(LaunchConfiguration('rviz'))
    return [
        Node(package='dpend_ros', executable='sim', name='dpend_sim',
             namespace=namespace, parameters=[params], output='screen'),
        Node(package='dpend_ros', executable='recorder', name='dpend_recorder',
             namespace=namespace,
             parameters=[params, {'output_path': LaunchConfiguration('output_path')}],
             condition=IfCondition(LaunchConfiguration('record')), output='screen'),
        Node(package='dpend_ros', executable='view', name='dpend_view', namespace=namespace,
             parameters=[params], condition=IfCondition(LaunchConfiguration('view')),
             output='screen'),
        Node(package='robot_state_publisher', executable='robot_state_publisher',
             namespace=namespace,
             parameters=[{'robot_description': ParameterValue(urdf, value_type=str)}],
             condition=rviz, output='screen'),
        Node(package='rviz2', executable='rviz2', namespace=namespace,
             arguments=['-d', os.path.join(share, 'rviz', 'dpend.rviz')],
             condition=rviz, output='screen'),
    ]


def generate_launch_description():
    default_params = os.path.join(get_package_share_directory('dpend_ros'), 'config',
                                  'params.yaml')
    return LaunchDescription([
        DeclareLaunchArgument('params_file', default_value=default_params,
                              description='Parameters for dpend_sim and dpend_recorder'),
        DeclareLaunchArgument('namespace', default_value='',
                              description='Namespace for all the nodes'),
        DeclareLaunchArgument('record', default_value='true',
                              description='Start the recorder beside the sim'),
        DeclareLaunchArgument('output_path', default_value='',
                              description='CSV path for the recorder; empty = timestamped'),
        DeclareLaunchArgument('view', default_value='false',
                              description='Start the web view (http://127.0.0.1:8080/)'),
        DeclareLaunchArgument('rviz', default_value='false',
                              description='Start robot_state_publisher and rviz2'),
        DeclareLaunchArgument('m1', default_value='1.0', description='URDF upper mass, kg'),
        DeclareLaunchArgument('m2', default_value='1.0', description='URDF lower mass, kg'),
        DeclareLaunchArgument('l1', default_value='1.0', description='URDF upper rod, m'),
        DeclareLaunchArgument('l2', default_value='1.0', description='URDF lower rod, m'),
        OpaqueFunction(function=nodes),
    ])
