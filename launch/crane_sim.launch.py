"""
Start the plant, reference and controller with config/paper.yaml (a full ROS 2 install).

    ros2 launch crane_adaptive crane_sim.launch.py

The nodes run in lockstep on simulated time: the plant publishes /clock, the controller pairs
each joint state with the set-point of the same stamp. Without launch, ``bringup`` runs the same
composition in one process.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch_ros.actions import Node


def generate_launch_description():
    params = os.path.join(get_package_share_directory('crane_adaptive'), 'config', 'paper.yaml')
    sim = {'use_sim_time': True}
    return LaunchDescription([
        Node(package='crane_adaptive', executable='plant', name='plant', output='screen',
             parameters=[params, sim, {'lockstep': True}]),
        Node(package='crane_adaptive', executable='reference', name='reference',
             output='screen', parameters=[params, sim]),
        Node(package='crane_adaptive', executable='controller', name='controller',
             output='screen', parameters=[params, sim, {'reference_sync': True}]),
    ])
