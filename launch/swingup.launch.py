"""
Launch the sim, the recorder, the swing-up controller and the view (ROS installs).

    ros2 launch dpend_ros swingup.launch.py [mode:=pendubot|acrobot|full] [view:=false]

The mode picks config/swingup_<mode>.yaml, which holds the sim's and the controller's
parameters together; an unknown mode is one error line naming the choices, and nothing
starts.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

#: The modes that have a config of their own.
MODES = ('pendubot', 'acrobot', 'full')


def nodes(context):
    """Return the nodes to start, once the mode is known to have its config."""
    mode = LaunchConfiguration('mode').perform(context)
    if mode not in MODES:
        raise RuntimeError(f"mode must be one of {', '.join(MODES)} "
                           f'(config/swingup_<mode>.yaml), got {mode!r}; nothing was started')
    params = os.path.join(get_package_share_directory('dpend_ros'), 'config',
                          f'swingup_{mode}.yaml')
    namespace = LaunchConfiguration('namespace')
    return [
        Node(package='dpend_ros', executable='sim', name='dpend_sim', namespace=namespace,
             parameters=[params], output='screen'),
        Node(package='dpend_ros', executable='swingup', name='dpend_swingup',
             namespace=namespace, parameters=[params], output='screen'),
        Node(package='dpend_ros', executable='recorder', name='dpend_recorder',
             namespace=namespace,
             parameters=[{'output_path': LaunchConfiguration('output_path')}],
             condition=IfCondition(LaunchConfiguration('record')), output='screen'),
        Node(package='dpend_ros', executable='view', name='dpend_view', namespace=namespace,
             condition=IfCondition(LaunchConfiguration('view')), output='screen'),
    ]


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument('mode', default_value='pendubot',
                              description='pendubot, acrobot or full (picks the config file)'),
        DeclareLaunchArgument('namespace', default_value='', description='For every node'),
        DeclareLaunchArgument('record', default_value='true', description='Start the recorder'),
        DeclareLaunchArgument('output_path', default_value='',
                              description='CSV path for the recorder; empty = timestamped'),
        DeclareLaunchArgument('view', default_value='true',
                              description='Start the web view (http://127.0.0.1:8080/)'),
        OpaqueFunction(function=nodes),
    ])
