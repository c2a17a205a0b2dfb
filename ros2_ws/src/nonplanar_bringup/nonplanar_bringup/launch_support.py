"""Actions for the launch files (real ROS 2 install: `launch` and `launch_ros` are not on PyPI).

:func:`single_node_launch` is the whole launch description of a per-node launch file (namespace,
parameter file, use_sim_time as launch arguments); :func:`graph_node` is the ``launch_ros`` Node of one
:class:`~nonplanar_bringup.graph.NodeSpec`, which the launch files of whole graphs (``demo.launch.py``,
``safety_stack.launch.py``) build each node with. The launch API is imported inside the functions, so this
module imports on the PyPI setup too (the launch files' tests run it with stand-ins).
"""

from __future__ import annotations

import os
from collections.abc import Sequence

from .graph import NodeSpec

__all__ = ['shipped_params_file', 'graph_node', 'single_node_launch']


def shipped_params_file(package: str, params_file: str) -> str:
    """``<share of package>/config/<params_file>``: a node's shipped parameter file in the install."""
    from ament_index_python.packages import get_package_share_directory

    return os.path.join(get_package_share_directory(package), 'config', params_file)


def graph_node(spec: NodeSpec, namespace, params_file=None, remappings: Sequence[tuple[str, str]] = ()):
    """The ``launch_ros`` Node running ``spec``: its executable under its name in ``namespace`` (a string or a
    substitution), the parameter file (default: the shipped one) with the spec's parameters and use_sim_time over
    it, ``remappings``, and the spec's respawn."""
    from launch_ros.actions import Node

    params = params_file or shipped_params_file(spec.package, spec.params_file)
    return Node(
        package=spec.package,
        executable=spec.executable,
        name=spec.name,
        namespace=namespace,
        parameters=[params, {**spec.parameters, 'use_sim_time': spec.use_sim_time}],
        remappings=list(remappings),
        respawn=spec.respawn,
        respawn_delay=spec.respawn_delay,
        output='screen',
    )


def single_node_launch(package: str, executable: str, params_file: str, use_sim_time: bool = True):
    """LaunchDescription running ``executable`` of ``package`` with ``config/<params_file>``; the launch arguments
    ``namespace`` (default ego), ``params_file`` (default the shipped one) and ``use_sim_time``."""
    from launch import LaunchDescription
    from launch.actions import DeclareLaunchArgument
    from launch.substitutions import LaunchConfiguration
    from launch_ros.actions import Node

    return LaunchDescription(
        [
            DeclareLaunchArgument('namespace', default_value='ego'),
            DeclareLaunchArgument('params_file', default_value=shipped_params_file(package, params_file)),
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
