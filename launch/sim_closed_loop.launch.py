"""
Closed loop on the simulated wire: sim_plant, controller and reference.

For a full ROS 2 install (launch and launch_ros are not on the package index):

    ros2 launch sma_control sim_closed_loop.launch.py preset:=flexinol_ht model:=sim_linear.yaml

Wall time at 20 Hz; the reference is the paper's step sequence.
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node


def generate_launch_description() -> LaunchDescription:
    """Start sim_plant, controller (with a shipped model file) and reference."""
    config = os.path.join(get_package_share_directory('sma_control'), 'config')
    preset = LaunchConfiguration('preset')
    model = LaunchConfiguration('model')
    return LaunchDescription([
        DeclareLaunchArgument('preset', default_value='paper_rig',
                              description='sim_plant preset: paper_rig | flexinol_ht'),
        DeclareLaunchArgument('model', default_value='sim_tvp.yaml',
                              description='controller parameter file in share/sma_control/config'),
        Node(package='sma_control', executable='sim_plant', name='sim_plant',
             parameters=[{'preset': preset}]),
        Node(package='sma_control', executable='controller', name='controller',
             parameters=[PathJoinSubstitution([config, model])]),
        Node(package='sma_control', executable='reference', name='reference',
             parameters=[{'waveform': 'random_steps', 'offset': 7.0, 'amplitude': 3.0,
                          'period': 15.0}]),
    ])
