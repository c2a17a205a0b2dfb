"""Helpers for the packages' launch files (real ROS 2 install: `launch` and `launch_ros` are not on PyPI).

One function builds the launch description of a single node, so that each per-node launch file is
one call: namespace, parameter file (default: the shipped one) and use_sim_time as launch arguments.
"""

from __future__ import annotations

__all__ = ['single_node_launch']


def single_node_launch(package: str, executable: str, params_file: str, use_sim_time: bool = True):
    """LaunchDescription running ``executable`` of ``package`` with ``config/<params_file>``."""
    import os

    from ament_index_python.packages import get_package_share_directory
    from launch import LaunchDescription
    from launch.actions import DeclareLaunchArgument
    from launch.substitutions import LaunchConfiguration
    from launch_ros.actions import Node

    default_params = os.path.join(get_package_share_directory(package), 'config', params_file)
    return LaunchDescription(
        [
            DeclareLaunchArgument('namespace', default_value='ego'),
            DeclareLaunchArgument('params_file', default_value=default_params),
            DeclareLaunchArgument('use_sim_time', default_value='true' if use_sim_time else 'false'),
            Node(
                package=package,
                executable=executable,
                name=executable,
                namespace=LaunchConfiguration('namespace'),
                parameters=[LaunchConfiguration('params_file'), {'use_sim_time': LaunchConfiguration('use_sim_time')}],
                output='screen',
            ),
        ]
    )
