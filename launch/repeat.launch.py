"""Repeat a taught route on a real ROS 2 install (ros2launch): the same nodes, YAML and
remappings as ``semantic-vtr repeat`` (semantic_vtr/bringup/graph.py).

    ros2 launch semantic_vtr repeat.launch.py teach_map:=route.json direction:=backward \\
        cmd_vel:=commands/velocity params_file:=my_robot.yaml
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.realpath(__file__)))  # the shared part beside it
from semantic_vtr_launch_common import camera_nodes, config  # noqa: E402


def generate_launch_description() -> LaunchDescription:
    args = [DeclareLaunchArgument('teach_map', description='teach-map file (JSON)'),
            DeclareLaunchArgument('direction', default_value='forward',
                                  description='forward | backward'),
            DeclareLaunchArgument('cmd_vel', default_value='cmd_vel',
                                  description='velocity topic (kobuki_ros: commands/velocity)'),
            DeclareLaunchArgument('params_file', default_value='',
                                  description='a parameters file over config/<node>.yaml'),
            DeclareLaunchArgument('use_sim_time', default_value='false')]
    teach_map = LaunchConfiguration('teach_map')
    nodes = camera_nodes('repeat', teach_map) + [
        Node(package='semantic_vtr', executable='relocalizer', name='relocalizer',
             parameters=config('relocalizer', {'teach_map': teach_map})),
        Node(package='semantic_vtr', executable='path_follower', name='path_follower',
             parameters=config('path_follower',
                               {'direction': LaunchConfiguration('direction')}),
             remappings=[('cmd_vel', LaunchConfiguration('cmd_vel'))]),
    ]
    return LaunchDescription(args + nodes)
