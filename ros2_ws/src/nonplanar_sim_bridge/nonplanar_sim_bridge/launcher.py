"""nonplanar-launch: start the graph of :mod:`.graph` where ``ros2 launch`` does not exist (PyPI setup).

Three modes, from the same parameter files as launch/demo.launch.py:

* default: all nodes in this process on one executor (what the demo and the tests use);
* ``--processes``: one process per node (the installed executables, ``--ros-args`` with the
  shipped parameter file, the overrides and the namespace), stopped with SIGINT;
* ``--compose``: the nodes composed into the processes of :data:`COMPOSED_GROUPS`, each a
  ``graph_container``: the lockstep loop (simulator, driver, EBD) in one, the planner side
  (road map, safety) in the other, one per core. Composition is what makes the lockstep fast:
  the messages of a period between the simulator and its controllers stay inside one process
  and one executor wake-up serves several nodes (bench/bench_graph.py measures both layouts).

``graph_container NODE [NODE ...] [graph options] [--ros-args ...]`` is the composition host
(rclpy has no component container): the named nodes of the graph, built from their
:class:`~.graph.NodeSpec` (shipped parameter file and overrides), on one executor in one
process; :func:`nonplanar_safety.nodes.common.run_nodes` gives it the nodes' main (clean
SIGINT, bounded teardown, stack dump on SIGUSR1). ``--executor single`` (the default) spins the
SingleThreadedExecutor, ``--executor events`` rclpy's EventsExecutor (experimental in Jazzy;
callbacks dispatched from C++, a fraction of the SingleThreadedExecutor's Python cost per
message); :data:`COMPOSED_GROUPS` says which container uses which. The single-node executables
(``ros2 run ... sim_node``) keep the SingleThreadedExecutor. Parameters come, the last one winning,
from the shipped files, the graph's values (:func:`overrides_file_args`) and the container's own
``--ros-args`` (:func:`container_init_args`), as with ``ros2 run``.

This is deliberately not a re-implementation of ros2 launch: no substitutions or events,
just the graph of this project.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from .graph import NodeSpec, demo_graph

_log = logging.getLogger(__name__)

__all__ = [
    'COMPOSED_GROUPS',
    'ComposedGroup',
    'InProcessGraph',
    'composed_groups',
    'container_arguments',
    'container_main',
    'create_node',
    'graph_options',
    'start_containers',
    'start_processes',
    'stop_processes',
    'ros_arg_value',
    'use_localhost_dds',
    'main',
]


@dataclass(frozen=True)
class ComposedGroup:
    """One process of ``--compose``: the nodes it hosts and its executor (one of ``run_nodes``' EXECUTORS)."""

    nodes: tuple[str, ...]
    executor: str


#: ``--compose``: the processes, the nodes each one hosts and its executor. The simulator's lockstep partners
#: share its process, on rclpy's EventsExecutor: the lockstep is a chain of callbacks that each wait for the
#: previous one, and its cost per callback is dispatch, where the EventsExecutor (C++) is several times cheaper
#: than the SingleThreadedExecutor (Python). The planner side (waited for once per planner period) runs beside
#: it on the other core, on the SingleThreadedExecutor: that one serves due timers first at every wake-up, so
#: the 10-20 Hz planner timers keep their rate; on the EventsExecutor (first in, first out) they waited behind
#: the queued 100 Hz inputs and missed periods (bench_graph.py: largest correction gap 0.18-0.47 s against
#: 0.06-0.07 s).
COMPOSED_GROUPS: tuple[ComposedGroup, ...] = (
    ComposedGroup(('sim_node', 'driver_node', 'ebd_node'), 'events'),
    ComposedGroup(('road_map_node', 'safety_node'), 'single'),
)


def use_localhost_dds() -> None:
    """Loopback discovery and the project's Fast DDS profile (16 MiB SHM), unless the caller chose."""
    from ament_index_python.packages import get_package_share_directory

    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    profile = os.path.join(get_package_share_directory('nonplanar_msgs_py'), 'config', 'fastdds_localhost.xml')
    os.environ.setdefault('FASTRTPS_DEFAULT_PROFILES_FILE', profile)


def _share_config(spec: NodeSpec) -> str:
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
        args += ['--params-file', _share_config(spec)]
    return args


def _spec_parameters(spec: NodeSpec) -> dict:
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
    content = {f'/**/{spec.name}': {'ros__parameters': _spec_parameters(spec)} for spec in specs}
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
    values = {} if overrides_in_arguments else _spec_parameters(spec)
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

    def __enter__(self) -> InProcessGraph:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self.context = rclpy.context.Context()
        init_kwargs = {} if self.domain_id is None else {'domain_id': self.domain_id}
        rclpy.init(args=params_file_args(self.specs), context=self.context, **init_kwargs)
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


def process_arguments(spec: NodeSpec, namespace: str = '/ego') -> list[str]:
    """The ``--ros-args`` of ``spec``'s executable run as a process of its own: the namespace, the shipped
    parameter file and the graph's values (which win over the file)."""
    args = ['--ros-args', '-r', f'__ns:={namespace}', '--params-file', _share_config(spec)]
    for k, v in _spec_parameters(spec).items():
        args += ['-p', f'{k}:={ros_arg_value(v)}']
    return args


def start_processes(specs: Sequence[NodeSpec], namespace: str = '/ego', env=None) -> list[subprocess.Popen]:
    """One process per node, from the installed executables (on PATH after sourcing the overlay)."""
    procs = []
    for spec in specs:
        exe = shutil.which(spec.executable)
        if exe is None:
            stop_processes(procs)
            raise FileNotFoundError(f'{spec.executable} not on PATH: source ros2_ws/install/setup.bash')
        procs.append(subprocess.Popen([exe, *process_arguments(spec, namespace)], env=env))
    return procs


def stop_processes(
    procs: Sequence[subprocess.Popen], timeout_s: float = 10.0, term_timeout_s: float = 5.0
) -> list[int]:
    """Stop the processes as ``ros2 launch`` does; returns their exit codes, in order.

    SIGINT to all, then, for each one still running after ``timeout_s``: SIGUSR1 (the nodes' ``run_node``
    registers :mod:`faulthandler` on it, so the stack of every thread goes to the process's stderr: a hang in
    shutdown is then diagnosable), SIGTERM (a clean shutdown too, through rclpy's handler), and SIGKILL after
    ``term_timeout_s`` more. Escalations are logged as warnings.
    """
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    deadline = time.monotonic() + timeout_s
    codes = []
    for p in procs:
        try:
            codes.append(p.wait(timeout=max(0.0, deadline - time.monotonic())))
            continue
        except subprocess.TimeoutExpired:
            pass
        name = os.path.basename(str(p.args[0])) if isinstance(p.args, list) else p.args
        _log.warning('%s (pid %d) still running %.0f s after SIGINT: stack dump, then SIGTERM', name, p.pid, timeout_s)
        for sig in (signal.SIGUSR1, signal.SIGTERM):
            if p.poll() is None:
                p.send_signal(sig)
        try:
            codes.append(p.wait(timeout=term_timeout_s))
        except subprocess.TimeoutExpired:
            _log.warning('pid %d still running %.0f s after SIGTERM: SIGKILL', p.pid, term_timeout_s)
            p.kill()
            codes.append(p.wait())
    return codes


def _add_graph_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--namespace', default='/ego')
    parser.add_argument('--road', default='uturn')
    parser.add_argument('--road-params', default='')
    parser.add_argument('--no-safety', action='store_true', help='without road_map_node and safety_node')
    parser.add_argument('--road-model', choices=('nonplanar', 'planar'), default='nonplanar')
    parser.add_argument('--speed', type=float, default=20.0, help='initial speed [m/s]')
    parser.add_argument('--duration', type=float, default=12.0, help='simulated seconds (0: forever)')


def _add_executor_argument(parser: argparse.ArgumentParser, default: str | None, help: str) -> None:
    parser.add_argument('--executor', choices=('single', 'events'), default=default, help=help)


def _graph_specs(args: argparse.Namespace, exit_on_done: bool) -> list[NodeSpec]:
    specs = demo_graph(args.road, args.road_params, not args.no_safety, args.road_model, args.speed, args.duration)
    if exit_on_done:  # the simulator's process ends the run when its duration is reached
        specs = [s.with_parameters(exit_on_done=True) if s.name == 'sim_node' else s for s in specs]
    return specs


def graph_options(
    namespace='/ego', road='uturn', road_params='', road_model='nonplanar', speed=20.0, duration=12.0, safety=True
) -> list[str]:
    """The graph options of ``graph_container`` (and ``nonplanar-launch``) as command-line arguments."""
    argv = ['--namespace', str(namespace), '--road', str(road), '--road-params', str(road_params)]
    argv += ['--road-model', str(road_model), '--speed', str(speed), '--duration', str(duration)]
    return argv + ([] if safety else ['--no-safety'])


def composed_groups(present, executor: str | None = None) -> list[ComposedGroup]:
    """:data:`COMPOSED_GROUPS` restricted to the node names ``present`` (empty groups dropped), each on its own
    executor unless ``executor`` names one for all."""
    groups = [ComposedGroup(tuple(n for n in g.nodes if n in present), executor or g.executor) for g in COMPOSED_GROUPS]
    return [g for g in groups if g.nodes]


def container_arguments(group: ComposedGroup, options: Sequence[str]) -> list[str]:
    """The arguments of the ``graph_container`` hosting ``group``, with the graph ``options``."""
    return [*group.nodes, '--executor', group.executor, *options]


def start_containers(
    options: Sequence[str], groups: Sequence[ComposedGroup] = COMPOSED_GROUPS, env=None
) -> list[subprocess.Popen]:
    """One ``graph_container`` process per group, with its executor and the same graph options."""
    exe = shutil.which('graph_container')
    if exe is None:
        raise FileNotFoundError('graph_container not on PATH: source ros2_ws/install/setup.bash')
    return [subprocess.Popen([exe, *container_arguments(g, options)], env=env) for g in groups]


def container_main(argv: Sequence[str] | None = None) -> int:
    """``graph_container``: the named nodes of the graph composed in this process (see the module docstring)."""
    from rclpy.utilities import remove_ros_args

    from nonplanar_safety.nodes.common import run_nodes

    argv = list(sys.argv if argv is None else argv)
    parser = argparse.ArgumentParser(
        prog='graph_container', description='Several nodes of the nonplanar-safety graph in one process.'
    )
    parser.add_argument('nodes', nargs='+', metavar='NODE', help='node names of the graph, e.g. sim_node')
    _add_executor_argument(
        parser,
        'single',
        "rclpy executor: single (SingleThreadedExecutor, the default) or events (rclpy's experimental "
        'EventsExecutor, C++ dispatch)',
    )
    _add_graph_arguments(parser)
    args = parser.parse_args(remove_ros_args(argv)[1:])
    specs = {s.name: s for s in _graph_specs(args, exit_on_done=True)}
    unknown = [n for n in args.nodes if n not in specs]
    if unknown or len(set(args.nodes)) != len(args.nodes):
        parser.error(f'nodes must be distinct names of the graph {sorted(specs)}; got {args.nodes}')
    chosen = [specs[n] for n in args.nodes]
    use_localhost_dds()
    with tempfile.TemporaryDirectory(prefix='graph_container_') as tmp:
        factories = [
            lambda spec=spec: create_node(spec, args.namespace, overrides_in_arguments=True) for spec in chosen
        ]
        return run_nodes(factories, container_init_args(chosen, argv, tmp), executor=args.executor)


def container_init_args(chosen: Sequence[NodeSpec], argv: Sequence[str], directory) -> list[str]:
    """rclpy.init's arguments for a ``graph_container`` of ``chosen``: the shipped files, the graph's values
    (written in ``directory``), then the command line ``argv`` (program name first), whose ``--ros-args`` win."""
    head = [*params_file_args(chosen), *overrides_file_args(chosen, directory), '--']
    return [argv[0], *head, *argv[1:]]


def _supervise(procs: list[subprocess.Popen]) -> int:
    """Watch the children until one ends (or Ctrl-C), then stop the rest as ros2 launch does."""
    try:
        while all(p.poll() is None for p in procs):
            time.sleep(0.2)  # a supervisor loop, not a test wait: it only watches the children
    except KeyboardInterrupt:
        pass
    finally:
        codes = stop_processes(procs)
    return 0 if all(c in (0, -signal.SIGINT) for c in codes) else 1


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description='Start the nonplanar-safety closed-loop graph (PyPI setup).')
    layout = parser.add_mutually_exclusive_group()
    layout.add_argument('--processes', action='store_true', help='one process per node (default: one process)')
    layout.add_argument(
        '--compose', action='store_true', help='the lockstep loop and the planner side in one process each'
    )
    _add_executor_argument(
        parser, None, "--compose: every container's executor (default: each group's own, see COMPOSED_GROUPS)"
    )
    _add_graph_arguments(parser)
    args = parser.parse_args(argv)
    specs = _graph_specs(args, exit_on_done=args.processes)
    use_localhost_dds()
    if args.compose:
        options = graph_options(
            args.namespace, args.road, args.road_params, args.road_model, args.speed, args.duration, not args.no_safety
        )
        return _supervise(start_containers(options, composed_groups({s.name for s in specs}, args.executor)))
    if args.processes:
        return _supervise(start_processes(specs, args.namespace))
    with InProcessGraph(specs, args.namespace) as graph:
        sim = graph.nodes['sim_node']
        try:
            graph.spin_until(lambda: sim.status in ('done', 'diverged'), timeout_s=float('inf'))
        except KeyboardInterrupt:
            pass
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
