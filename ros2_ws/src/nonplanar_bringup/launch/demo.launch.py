"""The closed-loop demo graph in a real ROS 2 install: `ros2 launch nonplanar_bringup demo.launch.py`.

The graph (nodes, parameter files, overrides) comes from nonplanar_bringup.graph, the same
description the PyPI launcher (nonplanar-launch) starts. Arguments: namespace, road, road_model,
safety (true/false), speed, duration, compose (true/false).

compose:=true starts the nodes composed as ``nonplanar-launch --compose`` does: one graph_container
process for the lockstep loop (sim_node, driver_node, ebd_node) and one for the planner side
(road_map_node, safety_node); the default is one process per node.

A node whose spec has ``respawn`` (the graph's RESPAWN_NODES: safety_node, ebd_node) is restarted by
ros2 launch when its process ends, after its ``respawn_delay``; a graph_container when one of its nodes
has it, unless it hosts the simulator (launcher.group_respawn), as with nonplanar-launch.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from nonplanar_bringup.graph import demo_graph
from nonplanar_bringup.launch_support import graph_node
from nonplanar_bringup.launcher import composed_groups, container_arguments, graph_options, group_respawn


def _nodes(context):
    arg = lambda name: LaunchConfiguration(name).perform(context)  # noqa: E731
    specs = demo_graph(
        road=arg('road'),
        safety=arg('safety').lower() == 'true',
        road_model=arg('road_model'),
        speed=float(arg('speed')),
        duration=float(arg('duration')),
    )
    if arg('compose').lower() == 'true':
        return _containers(arg, specs)
    return [graph_node(spec, arg('namespace')) for spec in specs]


def _container(arg, group, options, specs):
    respawn, delay = group_respawn(group, specs)
    return Node(
        package='nonplanar_bringup',
        executable='graph_container',
        namespace=arg('namespace'),
        arguments=container_arguments(group, options),
        respawn=respawn,
        respawn_delay=delay,
        output='screen',
    )


def _containers(arg, specs):
    """The graph in graph_container processes (the container builds each node from the same graph description)."""
    options = graph_options(
        namespace='/' + arg('namespace').strip('/'),
        road=arg('road'),
        road_model=arg('road_model'),
        speed=arg('speed'),
        duration=arg('duration'),
        safety=arg('safety').lower() == 'true',
    )
    return [_container(arg, group, options, specs) for group in composed_groups({s.name for s in specs})]


def generate_launch_description():
    return LaunchDescription(
        [
            DeclareLaunchArgument('namespace', default_value='ego'),
            DeclareLaunchArgument('road', default_value='uturn'),
            DeclareLaunchArgument('road_model', default_value='nonplanar'),
            DeclareLaunchArgument('safety', default_value='true'),
            DeclareLaunchArgument('speed', default_value='20.0'),
            DeclareLaunchArgument('duration', default_value='0.0'),
            DeclareLaunchArgument('compose', default_value='false'),
            OpaqueFunction(function=_nodes),
        ]
    )
