"""Launch the double-pendulum simulation and the phase-space recorder (ROS installs)."""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    default_params = os.path.join(
        get_package_share_directory('dpend_ros'), 'config', 'params.yaml')
    params = LaunchConfiguration('params_file')
    return LaunchDescription([
        DeclareLaunchArgument('params_file', default_value=default_params,
                              description='Parameters for dpend_sim and dpend_recorder'),
        DeclareLaunchArgument('namespace', default_value='',
                              description='Namespace for both nodes'),
        DeclareLaunchArgument('record', default_value='true',
                              description='Start the recorder beside the sim'),
        DeclareLaunchArgument('output_path', default_value='',
                              description='CSV path for the recorder; empty = timestamped'),
        Node(package='dpend_ros', executable='sim', name='dpend_sim',
             namespace=LaunchConfiguration('namespace'), parameters=[params],
             output='screen'),
        Node(package='dpend_ros', executable='recorder', name='dpend_recorder',
             namespace=LaunchConfiguration('namespace'),
             parameters=[params, {'output_path': LaunchConfiguration('output_path')}],
             condition=IfCondition(LaunchConfiguration('record')), output='screen'),
    ])
