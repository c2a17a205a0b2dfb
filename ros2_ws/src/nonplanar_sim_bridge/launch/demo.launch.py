"""The closed-loop demo graph in a real ROS 2 install: `ros2 launch nonplanar_sim_bridge demo.launch.py`.

The graph (nodes, parameter files, overrides) comes from nonplanar_sim_bridge.graph, the same
description the PyPI launcher (nonplanar-launch) starts. Arguments: namespace, road, road_model,
safety (true/false), speed, duration.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from nonplanar_sim_bridge.graph import demo_graph


def _nodes(context):
    arg = lambda name: LaunchConfiguration(name).perform(context)  # noqa: E731
    specs = demo_graph(
        road=arg('road'),
        safety=arg('safety').lower() == 'true',
        road_model=arg('road_model'),
        speed=float(arg('speed')),
        duration=float(arg('duration')),
    )
    actions = []
    for spec in specs:
        params = [os.path.join(get_package_share_directory(spec.package), 'config', spec.params_file)]
        overrides = dict(spec.parameters)
        if spec.use_sim_time:
            overrides['use_sim_time'] = True
        params.append(overrides)
        actions.append(
            Node(
                package=spec.package,
                executable=spec.executable,
                name=spec.name,
                namespace=arg('namespace'),
                parameters=params,
                output='screen',
            )
        )
    return actions


def generate_launch_description():
    return LaunchDescription(
        [
            DeclareLaunchArgument('namespace', default_value='ego'),
            DeclareLaunchArgument('road', default_value='uturn'),
            DeclareLaunchArgument('road_model', default_value='nonplanar'),
            DeclareLaunchArgument('safety', default_value='true'),
            DeclareLaunchArgument('speed', default_value='20.0'),
            DeclareLaunchArgument('duration', default_value='0.0'),
            OpaqueFunction(function=_nodes),
        ]
    )
