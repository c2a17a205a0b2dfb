"""Running the graph's nodes in this process: parameter arguments of a node spec, node creation, InProcessGraph.

The layer under :mod:`.launcher` (the command line and the process supervisor) and :mod:`.demo` (the demo
runs and their outcome): both build on it, neither is imported by it.
"""

from __future__ import annotations

import importlib
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from .graph import NodeSpec

__all__ = [
    'InProcessGraph',
    'create_node',
    'overrides_file_args',
    'params_file_args',
    'ros_arg_value',
    'share_config',
    'spec_parameters',
    'use_localhost_dds',
]


def use_localhost_dds() -> None:
    """Loopback discovery and the project's Fast DDS profile (16 MiB SHM), unless the caller chose."""
    from ament_index_python.packages import get_package_share_directory

    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    profile = os.path.join(get_package_share_directory('nonplanar_msgs_py'), 'config', 'fastdds_localhost.xml')
    os.environ.setdefault('FASTRTPS_DEFAULT_PROFILES_FILE', profile)


def share_config(spec: NodeSpec) -> str:
    """Path of the shipped parameter file of ``spec`` (its package's share/config)."""
    from ament_index_python.packages import get_package_share_directory

    return os.path.join(get_package_share_directory(spec.package), 'config', spec.params_file)


def ros_arg_value(value) -> str:
    """A parameter value as ``-p name:=value`` expects it (YAML)."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, str):
        return "''" if value == '' else value
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(ros_arg_value(v) for v in value) + ']'
    return repr(value)


def params_file_args(specs: Sequence[NodeSpec]) -> list[str]:
    """``--ros-args --params-file ...`` with the shipped file of every spec (each file is keyed by its node)."""
    args = ['--ros-args']
    for spec in specs:
        args += ['--params-file', share_config(spec)]
    return args


def spec_parameters(spec: NodeSpec) -> dict:
    """The values ``spec`` sets on top of its shipped file (its overrides, and sim time)."""
    return {**spec.parameters, **({'use_sim_time': True} if spec.use_sim_time else {})}


def overrides_file_args(specs: Sequence[NodeSpec], directory) -> list[str]:
    """``--params-file`` of a file, written in ``directory``, with the values every spec sets, keyed by node.

    rcl applies parameter files and ``-p`` rules in the order given, the last one winning: placed after the
    shipped files (:func:`params_file_args`) and before the user's ``--ros-args``, the graph's values beat the
    shipped defaults and the command line beats both, as with ``ros2 run``. rcl reads the file at init.
    """
    import yaml

    path = os.path.join(os.fspath(directory), 'graph_overrides.yaml')
    content = {f'/**/{spec.name}': {'ros__parameters': spec_parameters(spec)} for spec in specs}
    with open(path, 'w', encoding='utf-8') as f:
        yaml.safe_dump(content, f)
    return ['--params-file', path]


def create_node(spec: NodeSpec, namespace: str, context=None, overrides_in_arguments: bool = False):
    """The node of ``spec`` (its class, overrides, sim time) in ``context``; a managed node is also activated.

    The shipped parameter file must be among the context's arguments (:func:`params_file_args`). With
    ``overrides_in_arguments`` the spec's values are there too (:func:`overrides_file_args`), so that the
    command line can override them; otherwise they are passed to the node, and win over the arguments.
    """
    from rclpy.parameter import Parameter

    module, cls = spec.factory.split(':')
    factory = getattr(importlib.import_module(module), cls)
    values = {} if overrides_in_arguments else spec_parameters(spec)
    overrides = [Parameter(k, value=v) for k, v in values.items()]
    node = factory(context=context, namespace=namespace, parameter_overrides=overrides)
    if spec.managed:
        node.trigger_configure()
        node.trigger_activate()
    return node


@dataclass
class InProcessGraph:
    """All nodes of ``specs`` in one process and one executor (private Context).

    Use as a context manager; :meth:`spin_until` spins in bounded steps.
    """

    specs: Sequence[NodeSpec]
    namespace: str = '/ego'
    domain_id: int | None = None
    ros_args: Sequence[str] = ()  #: more rules for rclpy.init after the parameter files, e.g. ('-r', 'odom:=/x')

    def __enter__(self) -> InProcessGraph:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self.context = rclpy.context.Context()
        init_kwargs = {} if self.domain_id is None else {'domain_id': self.domain_id}
        rclpy.init(args=[*params_file_args(self.specs), *self.ros_args], context=self.context, **init_kwargs)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.nodes = {}
        try:
            for spec in self.specs:
                node = create_node(spec, self.namespace, self.context)
                self.nodes[spec.name] = node
                self.executor.add_node(node)
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def add_node(self, node) -> None:
        self.executor.add_node(node)
        self.nodes[node.get_name()] = node

    def spin_until(self, done: Callable[[], bool], timeout_s: float, step_s: float = 0.05) -> bool:
        """Spin until ``done()`` (checked between callbacks) or ``timeout_s`` of wall time."""
        deadline = time.monotonic() + timeout_s
        while not done():
            if time.monotonic() > deadline:
                return False
            self.executor.spin_once(timeout_sec=step_s)
        return True

    def __exit__(self, *exc) -> None:
        for node in list(getattr(self, 'nodes', {}).values())[::-1]:
            self.executor.remove_node(node)
            node.destroy_node()
        self.executor.shutdown()
        self.context.try_shutdown()
