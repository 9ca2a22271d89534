"""
Launch the double-pendulum sim and recorder, and on request the web view and RViz.

For ROS installs.

    ros2 launch dpend_ros dpend.launch.py [namespace:=/left] [record:=false] [view:=true]
        [rviz:=true l1:=1.0 l2:=1.0 m1:=1.0 m2:=1.0]

rviz:=true also starts robot_state_publisher with urdf/dpend.urdf.xacro expanded for the
given lengths and masses (give the ones in the params file), and rviz2 with rviz/dpend.rviz.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import Command, LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue


def generate_launch_description():
    share = get_package_share_directory('dpend_ros')
    default_params = os.path.join(share, 'config', 'params.yaml')
    params = LaunchConfiguration('params_file')
    namespace = LaunchConfiguration('namespace')
    urdf = Command([
        'xacro ', os.path.join(share, 'urdf', 'dpend.urdf.xacro'),
        ' m1:=', LaunchConfiguration('m1'), ' m2:=', LaunchConfiguration('m2'),
        ' l1:=', LaunchConfiguration('l1'), ' l2:=', LaunchConfiguration('l2')])
    rviz = IfCondition(LaunchConfiguration('rviz'))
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
    ])
