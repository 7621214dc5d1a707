"""
Launch the trajectory generator and the flexible-axis simulator with one parameter file.

    ros2 launch vibration_shaping_ros vibration_shaping.launch.py [params_file:=FILE]
        [use_sim:=true|false] [namespace:=NS]

The generator's setpoint stream (joint_trajectory) is what the simulator consumes.
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    """Both nodes, sharing params_file (default: the package's config/small_arm.yaml)."""
    default_params = os.path.join(get_package_share_directory('vibration_shaping_ros'),
                                  'config', 'small_arm.yaml')
    params_file = LaunchConfiguration('params_file')
    namespace = LaunchConfiguration('namespace')
    return LaunchDescription([
        DeclareLaunchArgument('params_file', default_value=default_params,
                              description='YAML parameter file for both nodes'),
        DeclareLaunchArgument('use_sim', default_value='true',
                              description='Also start the flexible_axis_sim node'),
        DeclareLaunchArgument('namespace', default_value='',
                              description='Namespace of both nodes'),
        Node(package='vibration_shaping_ros', executable='trajectory_generator',
             name='trajectory_generator', namespace=namespace, parameters=[params_file],
             output='screen', emulate_tty=True),
        Node(package='vibration_shaping_ros', executable='flexible_axis_sim',
             name='flexible_axis_sim', namespace=namespace, parameters=[params_file],
             output='screen', emulate_tty=True,
             condition=IfCondition(LaunchConfiguration('use_sim'))),
    ])
