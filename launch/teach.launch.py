"""Teach a route on a real ROS 2 install (ros2launch): drive the robot (teleop), the mapper
writes the teach map at shutdown and every checkpoint_s. The same nodes and YAML as
``semantic-vtr teach`` (semantic_vtr/bringup/graph.py).

    ros2 launch semantic_vtr teach.launch.py map_path:=route.json
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.realpath(__file__)))  # the shared part beside it
from semantic_vtr_launch_common import camera_nodes  # noqa: E402


def generate_launch_description() -> LaunchDescription:
    args = [DeclareLaunchArgument('map_path', description='teach-map file to write (JSON)'),
            DeclareLaunchArgument('params_file', default_value='',
                                  description='a parameters file over config/<node>.yaml')]
    # no use_sim_time: the teach graph's nodes act on their messages' stamps, none reads a clock
    return LaunchDescription(args + camera_nodes('teach', LaunchConfiguration('map_path')))
