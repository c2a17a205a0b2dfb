"""nonplanar-launch: start the graph of :mod:`.graph` where ``ros2 launch`` does not exist (PyPI setup).

Two modes, from the same parameter files as launch/demo.launch.py:

* ``--processes``: one process per node (the installed executables, ``--ros-args`` with the
  shipped parameter file, the overrides and the namespace), stopped with SIGINT;
* default: all nodes in this process on one executor (what the demo and the tests use).

This is deliberately not a re-implementation of ros2 launch: no substitutions, events or
composition, just the graph of this project.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import shutil
import signal
import subprocess
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from .graph import NodeSpec, demo_graph

_log = logging.getLogger(__name__)

__all__ = ['InProcessGraph', 'start_processes', 'stop_processes', 'ros_arg_value', 'use_localhost_dds', 'main']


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
        from rclpy.parameter import Parameter

        args = ['--ros-args']
        for spec in self.specs:
            args += ['--params-file', _share_config(spec)]
        self.context = rclpy.context.Context()
        init_kwargs = {} if self.domain_id is None else {'domain_id': self.domain_id}
        rclpy.init(args=args, context=self.context, **init_kwargs)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.nodes = {}
        try:
            for spec in self.specs:
                module, cls = spec.factory.split(':')
                factory = getattr(importlib.import_module(module), cls)
                overrides = [Parameter(k, value=v) for k, v in spec.parameters.items()]
                if spec.use_sim_time:
                    overrides.append(Parameter('use_sim_time', value=True))
                node = factory(context=self.context, namespace=self.namespace, parameter_overrides=overrides)
                if spec.managed:
                    node.trigger_configure()
                    node.trigger_activate()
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


def start_processes(specs: Sequence[NodeSpec], namespace: str = '/ego', env=None) -> list[subprocess.Popen]:
    """One process per node, from the installed executables (on PATH after sourcing the overlay)."""
    procs = []
    for spec in specs:
        exe = shutil.which(spec.executable)
        if exe is None:
            stop_processes(procs)
            raise FileNotFoundError(f'{spec.executable} not on PATH: source ros2_ws/install/setup.bash')
        cmd = [exe, '--ros-args', '-r', f'__ns:={namespace}', '--params-file', _share_config(spec)]
        params = dict(spec.parameters)
        if spec.use_sim_time:
            params['use_sim_time'] = True
        for k, v in params.items():
            cmd += ['-p', f'{k}:={ros_arg_value(v)}']
        procs.append(subprocess.Popen(cmd, env=env))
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


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description='Start the nonplanar-safety closed-loop graph (PyPI setup).')
    parser.add_argument('--processes', action='store_true', help='one process per node (default: one process)')
    parser.add_argument('--namespace', default='/ego')
    parser.add_argument('--road', default='uturn')
    parser.add_argument('--road-params', default='')
    parser.add_argument('--no-safety', action='store_true', help='without road_map_node and safety_node')
    parser.add_argument('--road-model', choices=('nonplanar', 'planar'), default='nonplanar')
    parser.add_argument('--speed', type=float, default=20.0, help='initial speed [m/s]')
    parser.add_argument('--duration', type=float, default=12.0, help='simulated seconds (0: forever)')
    args = parser.parse_args(argv)
    specs = demo_graph(args.road, args.road_params, not args.no_safety, args.road_model, args.speed, args.duration)
    if args.processes:  # the simulator process ends the run when its duration is reached
        specs = [s.with_parameters(exit_on_done=True) if s.name == 'sim_node' else s for s in specs]
    use_localhost_dds()
    if args.processes:
        procs = start_processes(specs, args.namespace)
        try:
            while all(p.poll() is None for p in procs):
                time.sleep(0.2)  # a supervisor loop, not a test wait: it only watches the children
        except KeyboardInterrupt:
            pass
        finally:
            codes = stop_processes(procs)
        return 0 if all(c in (0, -signal.SIGINT) for c in codes) else 1
    with InProcessGraph(specs, args.namespace) as graph:
        sim = graph.nodes['sim_node']
        try:
            graph.spin_until(lambda: sim.status in ('done', 'diverged'), timeout_s=float('inf'))
        except KeyboardInterrupt:
            pass
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
