"""Launch the sim, the recorder, the swing-up controller and the view (ROS installs)."""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node


def generate_launch_description():
    config = os.path.join(get_package_share_directory('dpend_ros'), 'config')
    mode = LaunchConfiguration('mode')
    # config/swingup_<mode>.yaml: the sim's and the controller's parameters together.
    params = PythonExpression(["'", config, "/swingup_' + '", mode, "' + '.yaml'"])
    namespace = LaunchConfiguration('namespace')
    return LaunchDescription([
        DeclareLaunchArgument('mode', default_value='pendubot',
                              description='pendubot or acrobot (picks the config file)'),
        DeclareLaunchArgument('namespace', default_value='', description='For every node'),
        DeclareLaunchArgument('record', default_value='true', description='Start the recorder'),
        DeclareLaunchArgument('output_path', default_value='',
                              description='CSV path for the recorder; empty = timestamped'),
        DeclareLaunchArgument('view', default_value='true',
                              description='Start the web view (http://127.0.0.1:8080/)'),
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
    ])
