"""nonplanar-launch: start the graph of :mod:`.graph` where ``ros2 launch`` does not exist (PyPI setup).

Three modes, from the same parameter files as launch/demo.launch.py:

* default: all nodes in this process on one executor (what the demo and the tests use);
* ``--processes``: one process per node (the installed executables, ``--ros-args`` with the
  shipped parameter file, the overrides and the namespace);
* ``--compose``: the nodes composed into the processes of :data:`COMPOSED_GROUPS`, each a
  ``graph_container``: the lockstep loop (simulator, driver, EBD) in one, the planner side
  (road map, safety) in the other, one per core. Composition is what makes the lockstep fast:
  the messages of a period between the simulator and its controllers stay inside one process
  and one executor wake-up serves several nodes (bench/bench_graph.py measures both layouts).

With ``--processes`` and ``--compose`` the launcher supervises its processes as ``ros2 launch`` does
(:func:`supervise`): a process that ends is reported (name, pid, exit code or signal) and the others
keep running; one whose nodes have ``respawn`` (:class:`~.graph.NodeSpec`; the demo graph sets it for
safety_node and ebd_node) is started again after its ``respawn_delay``, at most
:data:`RESPAWN_LIMIT` times in :data:`RESPAWN_WINDOW_S` (a crash loop is reported and given up). A
``graph_container`` is restarted when one of the nodes it hosts has ``respawn`` (after the largest
delay of them), unless it hosts the simulator (:func:`group_respawn`): restarting that one would start
the run over at t = 0, and its exit code 0 is the run's end, which ``ros2 launch`` (it restarts a
process whatever its exit code) could not tell from a crash. In the demo's layout the planner
container (road_map_node, safety_node) is restarted; the EBD, beside the simulator, only in the
one-process-per-node layout. The simulator's process ending with exit code 0 (``exit_on_done``: the
run's duration, or with ``--duration 0`` the road's end, reached) ends the run: the rest of the graph is
stopped. The launcher exits when every process has ended; its exit code is 0, or 1 if a process ended
abnormally and was not restarted (the log names it) or did not stop cleanly. SIGINT and SIGTERM stop the whole graph
(:func:`stop_processes`), as with ``ros2 launch``. The one-process mode has nothing to restart.

Every layout prints the run's outcome at its end (:func:`nonplanar_bringup.demo.outcome_line`, as
``nonplanar-demo`` prints each case), also after SIGINT / SIGTERM: with ``--processes`` and ``--compose``
the launcher records the outcome's topics itself while it supervises (:func:`_supervise_with_outcome`).
With ``--duration 0`` the simulator stops at the road's end (its ``stop_at_road_end``), in every layout.

``graph_container NODE [NODE ...] [graph options] [--ros-args ...]`` is the composition host
(rclpy has no component container): the named nodes of the graph, built from their
:class:`~.graph.NodeSpec` (shipped parameter file and overrides), on one executor in one
process; :func:`nonplanar_safety.nodes.runtime.run_nodes` gives it the nodes' main (clean
SIGINT, bounded teardown, stack dump on SIGUSR1). ``--executor single`` (the default) spins the
SingleThreadedExecutor, ``--executor events`` rclpy's EventsExecutor (experimental in Jazzy;
callbacks dispatched from C++, a fraction of the SingleThreadedExecutor's Python cost per
message); :data:`COMPOSED_GROUPS` says which container uses which. The single-node executables
(``ros2 run ... sim_node``) keep the SingleThreadedExecutor. Parameters come, the last one winning,
from the shipped files, the graph's values (:func:`overrides_file_args`) and the container's own
``--ros-args`` (:func:`container_init_args`), as with ``ros2 run``.

``--safety-only`` starts :func:`~.graph.safety_stack` instead of the closed loop: road_map_node, safety_node and
ebd_node, without simulator and driver, for a stack that publishes the inputs itself (docs/integration.md), in
each of the three layouts (composed: ebd_node in one container, road_map_node and safety_node in the other).
Nothing ends that run: it stops on SIGINT or SIGTERM like the full graph. The nodes run on wall time unless
``--use-sim-time``; ``--remap FROM:=TO`` (repeatable) gives every node a remap rule, e.g. ``odom:=/loc/odom``.

This is deliberately not a re-implementation of ros2 launch: no substitutions or events,
just the graph of this project.
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import logging
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

from nonplanar_safety.cli.cliutil import ArgumentParser, asks_for_help, quiet_broken_pipe

from .graph import GRAPH_NODES, RESPAWN_NODES, NodeSpec, demo_graph, safety_stack
from .graph_runtime import (
    InProcessGraph,
    create_node,
    overrides_file_args,
    params_file_args,
    ros_arg_value,
    share_config,
    spec_parameters,
    use_localhost_dds,
)

_log = logging.getLogger(__name__)

#: The simulator's node name: its process is the run (see :func:`group_respawn`).
_SIMULATOR = GRAPH_NODES['sim'].name

__all__ = [
    'COMPOSED_GROUPS',
    'Child',
    'ComposedGroup',
    'RESPAWN_LIMIT',
    'RESPAWN_WINDOW_S',
    'STOP_SIGNALS',
    'SUPERVISE_POLL_S',
    'container_children',
    'node_children',
    'supervise',
    'InProcessGraph',
    'composed_groups',
    'container_arguments',
    'container_main',
    'create_node',
    'graph_options',
    'group_respawn',
    'start_containers',
    'start_processes',
    'stop_processes',
    'start_child',
    'still_starting',
    'START_TIMEOUT_S',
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

#: :func:`supervise`: a process restarted this many times within :data:`RESPAWN_WINDOW_S` is not restarted
#: again when it ends once more (a crash loop: reported, given up).
RESPAWN_LIMIT = 5
#: :func:`supervise`: the window of :data:`RESPAWN_LIMIT` [s of wall time].
RESPAWN_WINDOW_S = 60.0
#: :func:`supervise`: how often it looks at its processes [s]; also its reaction time to a signal.
SUPERVISE_POLL_S = 0.1


@dataclass(frozen=True)
class Child:
    """A process of the graph as :func:`supervise` starts it: its name (for the log), its command line, and what
    its end means."""

    name: str
    argv: tuple[str, ...]
    respawn: bool = False  #: started again when it ends (unless it ends the run)
    respawn_delay: float = 0.0  #: wall time before that [s]
    ends_run: bool = False  #: the simulator's process: its exit code 0 is the end of the run


def process_arguments(spec: NodeSpec, namespace: str = '/ego') -> list[str]:
    """The ``--ros-args`` of ``spec``'s executable run as a process of its own: the namespace, the shipped
    parameter file and the graph's values (which win over the file)."""
    args = ['--ros-args', '-r', f'__ns:={namespace}', '--params-file', share_config(spec)]
    for k, v in spec_parameters(spec).items():
        args += ['-p', f'{k}:={ros_arg_value(v)}']
    return args


def _ends_run(spec: NodeSpec) -> bool:
    return bool(spec.parameters.get('exit_on_done', False))


def _installed(executable: str) -> str:
    exe = shutil.which(executable)
    if exe is None:
        raise FileNotFoundError(f'{executable} not on PATH: source ros2_ws/install/setup.bash')
    return exe


def node_children(specs: Sequence[NodeSpec], namespace: str = '/ego') -> list[Child]:
    """One process per node, from the installed executables (on PATH after sourcing the overlay), with the
    spec's respawn; the simulator's process (``exit_on_done``) ends the run."""
    return [
        Child(
            spec.name,
            (_installed(spec.executable), *process_arguments(spec, namespace)),
            spec.respawn,
            spec.respawn_delay,
            _ends_run(spec),
        )
        for spec in specs
    ]


def start_processes(specs: Sequence[NodeSpec], namespace: str = '/ego', env=None) -> list[subprocess.Popen]:
    """One process per node (:func:`node_children`), started without supervision."""
    return [start_child(child.argv, env) for child in node_children(specs, namespace)]


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def start_child(argv: Sequence[str], env=None) -> subprocess.Popen:
    """Start a process of the graph with SIGINT ignored until it installs a handler of its own.

    A Python process interrupted during its imports (before ``rclpy.init`` installs rclpy's handler) ends with a
    ``KeyboardInterrupt`` traceback and exit code 1, whatever its main does: an ignored SIGINT is inherited
    across exec, Python then installs no ``KeyboardInterrupt`` handler of its own, and rclpy's, installed by
    ``rclpy.init``, makes SIGINT a clean shutdown from there on. :func:`stop_processes` delivers SIGINT once the
    process has started (:func:`still_starting`). A terminal's Ctrl-C reaches the launcher, which stops them.
    """
    # preexec_fn runs between fork and exec; the launcher starts its processes from its one (main) thread
    return subprocess.Popen(list(argv), env=env, preexec_fn=_ignore_sigint)


def _signal_masks(pid: int) -> dict[str, int] | None:
    """The SigIgn / SigCgt masks of ``/proc/<pid>/status`` (Linux), or None if unreadable."""
    try:
        with open(f'/proc/{pid}/status', encoding='ascii') as f:
            fields = dict(line.split(':', 1) for line in f if ':' in line)
        return {k: int(fields[k].strip(), 16) for k in ('SigIgn', 'SigCgt')}
    except (OSError, KeyError, ValueError):
        return None


def _has(mask: int, sig: int) -> bool:
    return bool(mask >> (sig - 1) & 1)


def still_starting(pid: int) -> bool:
    """True while process ``pid`` is starting (:func:`start_child`): it ignores SIGINT and has no SIGUSR1 handler
    yet (``run_node`` registers one after ``rclpy.init``). A process that ignores SIGINT but has a SIGUSR1
    handler has started and ignores SIGINT on purpose (or hangs); without ``/proc``: False."""
    masks = _signal_masks(pid)
    if masks is None:
        return False
    return _has(masks['SigIgn'], signal.SIGINT) and not _has(masks['SigCgt'], signal.SIGUSR1)


#: :func:`stop_processes`: how often it looks whether a process still starting (ignoring SIGINT) has started [s].
STOP_POLL_S = 0.05
#: :func:`stop_processes`: how long a process may take to start (its imports and ``rclpy.init``; 5 cold
#: processes on 2 busy cores take up to about 20 s) before it is stopped with SIGTERM [s of wall time].
START_TIMEOUT_S = 60.0


def _interrupt_all(procs: Sequence[subprocess.Popen], start_timeout_s: float) -> dict[int, float]:
    """SIGINT to every running process, to one still starting (:func:`still_starting`) once it has started, for
    at most ``start_timeout_s``; returns when (monotonic) each pid was sent SIGINT (a pid missing: never)."""
    sent: dict[int, float] = {}
    pending = [p for p in procs if p.poll() is None]
    deadline = time.monotonic() + start_timeout_s
    while pending:
        for p in list(pending):
            if p.poll() is not None:
                pending.remove(p)
            elif not still_starting(p.pid):
                p.send_signal(signal.SIGINT)
                sent[p.pid] = time.monotonic()
                pending.remove(p)
        if not pending or time.monotonic() >= deadline:
            break
        time.sleep(STOP_POLL_S)  # polling a child's start-up (no event exists for it), not a test wait
    return sent


def stop_processes(
    procs: Sequence[subprocess.Popen],
    timeout_s: float = 10.0,
    term_timeout_s: float = 5.0,
    start_timeout_s: float = START_TIMEOUT_S,
) -> list[int]:
    """Stop the processes as ``ros2 launch`` does; returns their exit codes, in order.

    SIGINT to all (to one started by :func:`start_child` and still starting, once it has started, for at most
    ``start_timeout_s``: an earlier SIGINT would be lost), then, for each one still running ``timeout_s`` after
    its SIGINT: SIGUSR1 (the nodes' ``run_node`` registers :mod:`faulthandler` on it, so the stack of every
    thread goes to the process's stderr: a hang in shutdown is then diagnosable), SIGTERM (a clean shutdown
    too, through rclpy's handler), and SIGKILL after ``term_timeout_s`` more; one that never started gets
    SIGTERM without the dump. Escalations are logged as warnings.
    """
    sent = _interrupt_all(procs, start_timeout_s)
    codes = []
    for p in procs:
        try:
            since = sent.get(p.pid, time.monotonic() - timeout_s)
            codes.append(p.wait(timeout=max(0.0, since + timeout_s - time.monotonic())))
            continue
        except subprocess.TimeoutExpired:
            pass
        name = os.path.basename(str(p.args[0])) if isinstance(p.args, list) else p.args
        if p.pid in sent:
            _log.warning(
                '%s (pid %d) still running %.0f s after SIGINT: stack dump, then SIGTERM', name, p.pid, timeout_s
            )
            escalation = (signal.SIGUSR1, signal.SIGTERM)
        else:
            _log.warning('%s (pid %d) not started after %.0f s: SIGTERM', name, p.pid, start_timeout_s)
            escalation = (signal.SIGTERM,)
        for sig in escalation:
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
    parser.add_argument('--road', default='uturn', help='built-in road name or road YAML file (default uturn)')
    parser.add_argument(
        '--road-param', action='append', default=[], metavar='K=V', help='built-in road parameter (repeatable)'
    )
    parser.add_argument('--road-params', default=None, metavar="'K=V ...'", help=argparse.SUPPRESS)
    parser.add_argument('--no-safety', action='store_true', help='without road_map_node and safety_node')
    parser.add_argument(
        '--safety-only',
        action='store_true',
        help='road_map_node, safety_node and ebd_node alone (graph.safety_stack: no simulator, no driver), for a '
        'stack that publishes odom, imu and driver/brake_pedal; runs until stopped',
    )
    parser.add_argument(
        '--use-sim-time', action='store_true', help='--safety-only: the nodes follow /clock (default: wall time)'
    )
    parser.add_argument('--road-model', choices=('nonplanar', 'planar'), default='nonplanar')
    parser.add_argument('--speed', type=_finite_at_least_zero, default=20.0, help='initial speed [m/s]')
    parser.add_argument(
        '--duration',
        type=_finite_at_least_zero,
        default=12.0,
        help="simulated seconds (0: until the road's end)",
    )


def _finite_at_least_zero(text: str) -> float:
    """argparse type: a finite number >= 0 (argparse turns the ValueError into ``<prog>: error: ...``)."""
    value = float(text)
    if not (math.isfinite(value) and value >= 0.0):
        raise argparse.ArgumentTypeError(f'expected a finite number >= 0, got {text!r}')
    return value


def _road_params(args: argparse.Namespace, parser: argparse.ArgumentParser) -> str:
    """The road parameters of ``args`` as the nodes' ``road_params`` string ('k=v' separated by spaces), checked
    against the road (an unknown road or a malformed parameter is a usage error, one line, exit 2). The old
    ``--road-params 'K=V ...'`` spelling is accepted with a deprecation note on stderr."""
    from nonplanar_safety.road import RoadError, road_from_args

    entries = list(args.road_param)
    if args.road_params is not None:
        note = 'warning: --road-params is deprecated, use --road-param K=V (repeatable)'
        print(f'{parser.prog}: {note}', file=sys.stderr)
        entries += args.road_params.split()
    if any(' ' in e.strip() for e in entries):
        parser.error(f'--road-param: one K=V per option, got {next(e for e in entries if " " in e.strip())!r}')
    try:
        road_from_args(args.road, params=entries or None)
    except RoadError as exc:
        parser.error(str(exc))
    return ' '.join(e.strip() for e in entries)


def _check_safety_only(args: argparse.Namespace, parser: argparse.ArgumentParser) -> None:
    """Usage errors (one line, exit 2) of ``--safety-only`` and ``--use-sim-time``."""
    if args.safety_only and args.no_safety:
        parser.error('--safety-only and --no-safety exclude each other')
    if args.use_sim_time and not args.safety_only:
        parser.error('--use-sim-time: only with --safety-only (the closed-loop graph always follows the simulator)')


def _add_executor_argument(parser: argparse.ArgumentParser, default: str | None, help: str) -> None:
    parser.add_argument('--executor', choices=('single', 'events'), default=default, help=help)


def _graph_specs(args: argparse.Namespace, exit_on_done: bool, respawn: Sequence[str] = ()) -> list[NodeSpec]:
    if args.safety_only:  # no simulator: nothing ends the run
        return safety_stack(args.road, args.road_params, args.road_model, args.use_sim_time, respawn=respawn)
    specs = demo_graph(
        args.road, args.road_params, not args.no_safety, args.road_model, args.speed, args.duration, respawn=respawn
    )
    if exit_on_done:  # the simulator's process ends the run when it is done (its duration or the road's end)
        specs = [s.with_parameters(exit_on_done=True) if s.name == 'sim_node' else s for s in specs]
    if args.duration == 0.0:  # no duration: the simulator stops at the road's end, in every layout
        specs = [s.with_parameters(stop_at_road_end=True) if s.name == 'sim_node' else s for s in specs]
    return specs


def graph_options(
    namespace='/ego',
    road='uturn',
    road_params='',
    road_model='nonplanar',
    speed=20.0,
    duration=12.0,
    safety=True,
    safety_only=False,
    use_sim_time=False,
) -> list[str]:
    """The graph options of ``graph_container`` (and ``nonplanar-launch``) as command-line arguments."""
    argv = ['--namespace', str(namespace), '--road', str(road)]
    for entry in str(road_params).split():
        argv += ['--road-param', entry]
    argv += ['--road-model', str(road_model), '--speed', str(speed), '--duration', str(duration)]
    argv += [] if safety else ['--no-safety']
    argv += ['--safety-only'] if safety_only else []
    return argv + (['--use-sim-time'] if use_sim_time else [])


def composed_groups(present, executor: str | None = None) -> list[ComposedGroup]:
    """:data:`COMPOSED_GROUPS` restricted to the node names ``present`` (empty groups dropped), each on its own
    executor unless ``executor`` names one for all."""
    groups = [ComposedGroup(tuple(n for n in g.nodes if n in present), executor or g.executor) for g in COMPOSED_GROUPS]
    return [g for g in groups if g.nodes]


def container_arguments(group: ComposedGroup, options: Sequence[str]) -> list[str]:
    """The arguments of the ``graph_container`` hosting ``group``, with the graph ``options``."""
    return [*group.nodes, '--executor', group.executor, *options]


def group_respawn(group: ComposedGroup, specs: Sequence[NodeSpec]) -> tuple[bool, float]:
    """Whether the container of ``group`` is restarted when it ends, and after how long [s]: when one of its
    nodes (their ``specs``) has ``respawn``, after the largest ``respawn_delay`` of those; never the one
    hosting the simulator (see the module docstring)."""
    if _SIMULATOR in group.nodes:
        return False, 0.0
    by_name = {spec.name: spec for spec in specs}
    delays = [by_name[n].respawn_delay for n in group.nodes if n in by_name and by_name[n].respawn]
    return bool(delays), max(delays, default=0.0)


def container_children(
    options: Sequence[str], groups: Sequence[ComposedGroup], specs: Sequence[NodeSpec]
) -> list[Child]:
    """One ``graph_container`` process per group, with its executor and the same graph ``options``; respawn as
    :func:`group_respawn` says; the container hosting the simulator (which ``graph_container`` runs with
    ``exit_on_done``) ends the run."""
    exe = _installed('graph_container')
    children = []
    for group in groups:
        respawn, delay = group_respawn(group, specs)
        name = f'graph_container({", ".join(group.nodes)})'
        argv = (exe, *container_arguments(group, options))
        children.append(Child(name, argv, respawn, delay, _SIMULATOR in group.nodes))
    return children


def start_containers(
    options: Sequence[str], groups: Sequence[ComposedGroup] = COMPOSED_GROUPS, env=None
) -> list[subprocess.Popen]:
    """One ``graph_container`` process per group (:func:`container_children`), started without supervision."""
    return [start_child(child.argv, env) for child in container_children(options, groups, ())]


def container_main(argv: Sequence[str] | None = None) -> int:
    """``graph_container``: the named nodes of the graph composed in this process (see the module docstring)."""
    argv = list(sys.argv if argv is None else argv)
    parser = ArgumentParser(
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
    if asks_for_help(argv):  # answered before rclpy and the nodes' modules are imported (seconds)
        parser.print_help()
        return 0
    from rclpy.utilities import remove_ros_args

    from nonplanar_safety.nodes.runtime import run_nodes

    try:
        args = parser.parse_args(remove_ros_args(argv)[1:])
    except RuntimeError as exc:  # rcl cannot parse the --ros-args (e.g. a parameter file that does not exist)
        parser.error(' '.join(str(exc).split()))
    args.road_params = _road_params(args, parser)
    _check_safety_only(args, parser)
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


def _describe_exit(code: int) -> str:
    if code >= 0:
        return f'exit code {code}'
    try:
        return f'killed by {signal.Signals(-code).name}'
    except ValueError:
        return f'killed by signal {-code}'


#: Exit codes of a process stopped by :func:`stop_processes` that count as a clean stop.
_CLEAN_STOP_CODES = (0, -signal.SIGINT)
#: The signals that make :func:`supervise` stop the whole graph.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class _Supervisor:
    """The state of :func:`supervise`: the running process of each child, pending restarts, failures."""

    def __init__(self, children: Sequence[Child], env, respawn_limit: int, respawn_window_s: float):
        self.children = list(children)
        self.env = env
        self.respawn_limit = respawn_limit
        self.respawn_window_s = respawn_window_s
        self.procs: list[subprocess.Popen | None] = [None] * len(self.children)
        self.restart_at: dict[int, float] = {}
        self.restarts = [collections.deque() for _ in self.children]
        self.failures: dict[str, str] = {}  # child name -> how it ended (abnormally, not restarted)
        self.run_ended = False

    def spawn(self, i: int) -> None:
        child = self.children[i]
        try:
            proc = start_child(child.argv, self.env)
        except OSError as exc:
            _log.error('%s: cannot start %s: %s', child.name, child.argv[0], exc)
            self.failures[child.name] = f'could not be started ({exc})'
            return
        self.procs[i] = proc
        if not self.restarts[i]:
            _log.info('%s started (pid %d)', child.name, proc.pid)
            return
        count, window = len(self.restarts[i]), self.respawn_window_s
        _log.info('%s restarted (pid %d; restart %d in %.0f s)', child.name, proc.pid, count, window)

    def ended(self, i: int, proc: subprocess.Popen, now: float) -> None:
        """``proc`` of child ``i`` has ended: report it; end the run, schedule a restart or let it go."""
        child, code = self.children[i], proc.returncode
        how = _describe_exit(code)
        self.procs[i] = None
        if child.ends_run and code == 0:
            _log.info('%s (pid %d) ended the run (%s): stopping the graph', child.name, proc.pid, how)
            self.run_ended = True
            return
        log = _log.info if code == 0 else _log.warning
        if not child.respawn:
            log(
                '%s (pid %d) ended (%s); not restarted (no respawn); the other processes keep running',
                child.name,
                proc.pid,
                how,
            )
            if code != 0:
                self.failures[child.name] = how
            return
        recent = self.restarts[i]
        while recent and now - recent[0] > self.respawn_window_s:
            recent.popleft()
        if len(recent) >= self.respawn_limit:
            window = f'{len(recent)} restarts in {self.respawn_window_s:.0f} s'
            _log.error(
                '%s (pid %d) ended (%s) after %s: a crash loop, not restarted again; the other processes keep running',
                child.name,
                proc.pid,
                how,
                window,
            )
            self.failures[child.name] = f'{how}, given up after {window}'
            return
        log('%s (pid %d) ended (%s); respawning in %.1f s', child.name, proc.pid, how, child.respawn_delay)
        self.restart_at[i] = now + child.respawn_delay

    def step(self, now: float) -> None:
        """Look at every child once: report the ones that ended, start the due restarts."""
        for i, proc in enumerate(self.procs):
            if proc is not None and proc.poll() is not None:
                self.ended(i, proc, now)
                if self.run_ended:
                    return
            elif proc is None and i in self.restart_at and now >= self.restart_at[i]:
                del self.restart_at[i]
                self.restarts[i].append(now)
                self.spawn(i)

    def idle(self) -> bool:
        """Nothing runs and nothing is to be restarted."""
        return all(p is None for p in self.procs) and not self.restart_at

    def stop(self) -> int:
        """Stop what still runs; the exit code of the whole run."""
        running = [(c, p) for c, p in zip(self.children, self.procs, strict=True) if p is not None]
        codes = stop_processes([p for _, p in running])
        unclean = {
            c.name: _describe_exit(code)
            for (c, _), code in zip(running, codes, strict=True)
            if code not in _CLEAN_STOP_CODES
        }
        for name, how in self.failures.items():
            _log.error('%s ended abnormally and was not restarted: %s', name, how)
        for name, how in unclean.items():
            _log.error('%s did not stop cleanly: %s', name, how)
        return 1 if self.failures or unclean else 0


def supervise(
    children: Sequence[Child],
    env=None,
    respawn_limit: int = RESPAWN_LIMIT,
    respawn_window_s: float = RESPAWN_WINDOW_S,
    on_signal: Callable[[int], None] | None = None,
) -> int:
    """Start ``children`` and supervise them as ``ros2 launch`` does; returns the launcher's exit code.

    A process that ends is logged with its name, pid and exit code or signal. If its child has ``respawn``
    it is started again after ``respawn_delay`` (not after the ``respawn_limit``-th restart within
    ``respawn_window_s``: a crash loop is logged as an error and given up); otherwise the others keep
    running. The child that ``ends_run`` ending with exit code 0 stops the rest of the graph. SIGINT or
    SIGTERM (:data:`STOP_SIGNALS`) stop the whole graph with :func:`stop_processes` (SIGINT, then the
    escalation); the previous handlers are restored afterwards. Returns when every process has ended: 0,
    or 1 if a process ended abnormally and was not restarted, or did not stop cleanly (each logged).
    ``on_signal`` is called with the number of the signal that stopped the graph, if one did.
    Must run in the main thread (signal handlers).
    """
    received: list[int] = []
    previous = {sig: signal.signal(sig, lambda signum, _frame: received.append(signum)) for sig in STOP_SIGNALS}
    received += _SIGNALLED  # taken by main's handler before these, its KeyboardInterrupt swallowed
    state = _Supervisor(children, env, respawn_limit, respawn_window_s)
    try:
        for i in range(len(state.children)):
            if not received:
                state.spawn(i)
        while not received:
            state.step(time.monotonic())
            if state.run_ended:
                break
            if state.idle():
                _log.info('every process of the graph has ended')
                break
            time.sleep(SUPERVISE_POLL_S)  # a supervisor loop, not a test wait: it only watches the children
        if received:
            _log.info('%s: stopping the graph', signal.Signals(received[0]).name)
            if on_signal is not None:
                on_signal(received[0])
        return state.stop()
    except BaseException:
        stop_processes([p for p in state.procs if p is not None])
        raise
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


#: The stop signals :func:`main`'s handler took, in order. Python raises the handler's KeyboardInterrupt wherever
#: the main thread is, and some places swallow it: importlib's module-lock callback prints "Exception ignored in"
#: and goes on (measured: a SIGTERM at "starting the graph" then started the whole graph and left it running). So
#: the launcher also checks this record where it goes on to start or run the graph (:func:`_stop_if_signalled`).
_SIGNALLED: list[int] = []


def _interrupt(signum, _frame) -> None:
    """SIGINT and SIGTERM handler of :func:`main`: noted in :data:`_SIGNALLED`, and a KeyboardInterrupt (the clean
    stop)."""
    _SIGNALLED.append(signum)
    raise KeyboardInterrupt(signal.Signals(signum).name)


def _stop_if_signalled() -> None:
    """A KeyboardInterrupt if :func:`main`'s handler took a stop signal whose KeyboardInterrupt was swallowed."""
    if _SIGNALLED:
        raise KeyboardInterrupt(signal.Signals(_SIGNALLED[0]).name)


def _parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(
        prog='nonplanar-launch', description='Start the nonplanar-safety closed-loop graph (PyPI setup).'
    )
    layout = parser.add_mutually_exclusive_group()
    layout.add_argument('--processes', action='store_true', help='one process per node (default: one process)')
    layout.add_argument(
        '--compose', action='store_true', help='the lockstep loop and the planner side in one process each'
    )
    _add_executor_argument(
        parser, None, "--compose: every container's executor (default: each group's own, see COMPOSED_GROUPS)"
    )
    _add_graph_arguments(parser)
    parser.add_argument(
        '--respawn',
        type=lambda text: tuple(n for n in text.split(',') if n),
        default=RESPAWN_NODES,
        metavar='NODE[,NODE...]',
        help='--processes / --compose: the nodes whose process is restarted when it ends '
        f"(default: {','.join(RESPAWN_NODES)}; '' for none)",
    )
    parser.add_argument(
        '--remap',
        action='append',
        default=[],
        type=_remap_rule,
        metavar='FROM:=TO',
        help="--safety-only: a ROS remap rule for every node, e.g. 'odom:=/localization/odometry' (repeatable)",
    )
    return parser


#: A remap rule as ``--remap`` takes it: a topic name (optionally ``node:`` before it) ``:=`` a topic name.
_REMAP_RULE = re.compile(r'(?:[A-Za-z_]\w*:)?[~/A-Za-z_][\w/~{}]*:=[~/A-Za-z_][\w/~{}]*')


def _remap_rule(text: str) -> str:
    """argparse type of ``--remap``: ``FROM:=TO`` with two valid topic names (rcl would refuse others at init)."""
    if not _REMAP_RULE.fullmatch(text) or '//' in text or text.endswith('/'):
        raise argparse.ArgumentTypeError(f'expected FROM:=TO with two topic names, got {text!r} (e.g. odom:=/loc/odom)')
    return text


def main(argv=None) -> int:
    """``nonplanar-launch``; returns the exit code: 0 (also after SIGINT or SIGTERM, in every layout), 1 a process
    of the graph failed (see :func:`supervise`), 2 bad input (one line ``nonplanar-launch: error: ...``).

    SIGTERM is handled like SIGINT from the first line on, so a signal during the imports or the start-up of the
    graph stops it as cleanly as one while it runs. In every layout the outcome of the run is printed at the end
    (:func:`nonplanar_bringup.demo.outcome_line`, as ``nonplanar-demo`` prints it).
    """
    _SIGNALLED.clear()
    previous = {sig: signal.signal(sig, _interrupt) for sig in STOP_SIGNALS}
    try:
        with quiet_broken_pipe():
            return _main(argv)
    except KeyboardInterrupt:
        _log.info('stopped by a signal')
        return 0
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _main(argv) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    args.road_params = _road_params(args, parser)
    _check_safety_only(args, parser)
    if args.remap and not args.safety_only:
        parser.error('--remap: only with --safety-only (the closed-loop graph uses the contract names)')
    remaps = [arg for rule in args.remap for arg in ('-r', rule)]
    try:
        specs = _graph_specs(args, exit_on_done=args.processes, respawn=args.respawn)
    except ValueError as exc:
        parser.error(str(exc))
    logging.basicConfig(level=logging.INFO, format='[%(levelname)s] [nonplanar-launch]: %(message)s')
    layout = 'composed' if args.compose else 'one process per node' if args.processes else 'one-process'
    if args.safety_only:  # no simulator: no duration, no road's end
        until = 'stopped (safety stack only)'
    elif args.duration > 0.0:
        until = f'{args.duration:g} s of sim time'
    else:  # sim_node's stop_at_road_end (_graph_specs)
        until = "the road's end"
    _log.info('starting the graph (%s layout) on road %s until %s', layout, args.road, until)
    use_localhost_dds()
    _stop_if_signalled()
    if args.compose or args.processes:
        try:
            if args.compose:
                groups = composed_groups({s.name for s in specs}, args.executor)
                options = graph_options(
                    args.namespace,
                    args.road,
                    args.road_params,
                    args.road_model,
                    args.speed,
                    args.duration,
                    not args.no_safety,
                    args.safety_only,
                    args.use_sim_time,
                )
                children = container_children(options, groups, specs)
            else:
                children = node_children(specs, args.namespace)
        except FileNotFoundError as exc:
            print(f'{parser.prog}: error: {exc}', file=sys.stderr)
            return 2
        if remaps:  # after a node's --ros-args; a container's own --ros-args come after its graph options
            ros_args = () if args.processes else ('--ros-args',)
            children = [replace(c, argv=(*c.argv, *ros_args, *remaps)) for c in children]
        _stop_if_signalled()
        return _supervise_with_outcome(children, specs, args.namespace)
    if args.safety_only:
        return _run_until_stopped(specs, args.namespace, remaps)
    return _run_in_process(specs, args.namespace)


def _run_until_stopped(specs: Sequence[NodeSpec], namespace: str, ros_args: Sequence[str] = ()) -> int:
    """The one-process layout without a simulator (``--safety-only``): spin the nodes (with the rules ``ros_args``,
    e.g. remaps) until SIGINT or SIGTERM."""
    with _stop_signals_held():  # rclpy's C extension is imported here: see _stop_signals_held
        from rclpy.executors import ExternalShutdownException

    with InProcessGraph(specs, namespace, ros_args=ros_args) as graph:
        try:
            while graph.context.ok():
                _stop_if_signalled()
                graph.executor.spin_once(timeout_sec=SUPERVISE_POLL_S)
        except ExternalShutdownException:  # rclpy's SIGINT handler shut the context down
            pass
        except RuntimeError:  # a callback on the context that a signal shut down under it (rclpy's handler)
            if graph.context.ok():
                raise
    _log.info('stopped by a signal')
    return 0


#: The contract topics :func:`_run_in_process` records for the outcome (what ``summarize_bag`` reads).
OUTCOME_TOPICS = ('sim_state', 'sim_wheels', 'sim_events', 'brake_correction')


def _run_in_process(specs: Sequence[NodeSpec], namespace: str) -> int:
    """The one-process layout: run until the simulator is done (its duration, or the road's end) or diverged,
    recording :data:`OUTCOME_TOPICS` to a temporary bag; print the outcome."""
    with _stop_signals_held():  # rclpy's C extension is imported here: see _stop_signals_held
        import rclpy.executors  # noqa: F401  (what InProcessGraph imports)

        from .demo import record_graph

    with tempfile.TemporaryDirectory(prefix='nonplanar_launch_') as tmp:
        bag = os.path.join(tmp, 'run.mcap')

        def until(sim) -> bool:
            _stop_if_signalled()  # a signal whose KeyboardInterrupt the graph's start-up swallowed
            return sim.status in ('done', 'diverged')

        stopped = record_graph(specs, bag, until, namespace=namespace, topics=OUTCOME_TOPICS)
        _print_outcome(bag, namespace, stopped, specs)
    return 0


def _print_outcome(bag: str, namespace: str, stopped: bool, specs: Sequence[NodeSpec]) -> None:
    """The run's outcome line (:func:`nonplanar_bringup.demo.outcome_line`) from ``bag``, on stdout; the lateral
    offset from the lane centre of the simulator's road (its spec's ``road`` / ``road_params``)."""
    sim = next((s for s in specs if s.name == _SIMULATOR), None)
    road = None if sim is None else sim.parameters.get('road')
    road_params = '' if sim is None else str(sim.parameters.get('road_params', ''))
    try:
        with _stop_signals_held():  # the imports of the bag reading: see _stop_signals_held
            from .demo import outcome_line, summarize_bag

            summary = summarize_bag(bag, namespace, road=road, road_params=road_params)
    except RuntimeError as exc:  # stopped before the first state (BagError is a RuntimeError too)
        print(f'nonplanar-launch: no outcome: {exc}', flush=True)
        return
    print(outcome_line(summary) + (' (stopped by a signal)' if stopped else ''), flush=True)


@contextlib.contextmanager
def _stop_signals_held():
    """SIGINT and SIGTERM that arrive meanwhile are held, and raised again once the previous handlers are back (so
    they act at the block's end). A KeyboardInterrupt raised inside the import of a C extension (rclpy's pybind11
    module) comes out as an ImportError, which some imports catch: the signal would be lost and the graph would
    run on. Blocking the signals (``pthread_sigmask``) is not enough: numpy's threads would still take them.
    Main thread only."""
    held: list[int] = []
    previous = {sig: signal.signal(sig, lambda signum, _frame: held.append(signum)) for sig in STOP_SIGNALS}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if held:
            signal.raise_signal(held[0])


#: ``--processes`` / ``--compose``: what :class:`_OutcomeRecording` records. odom, and /clock (its node is on sim
#: time), make the recorder one of the subscribers the simulator waits for before its first step.
SUPERVISED_OUTCOME_TOPICS = (*OUTCOME_TOPICS, 'odom')


class _OutcomeRecording:
    """While the graph's processes run: :data:`SUPERVISED_OUTCOME_TOPICS` recorded in the launcher's process into
    ``bag`` by the project's :class:`~nonplanar_safety.recording.recorder.Recorder`, on a private context
    without rclpy's signal handlers (the supervisor's own handle SIGINT and SIGTERM), spun in a thread of its
    own. A context manager: the bag is closed at its exit."""

    def __init__(self, bag: str, namespace: str):
        self.bag, self.namespace = bag, namespace
        self.context = self.node = self.executor = self.recorder = self._thread = None
        self._stop = threading.Event()

    def __enter__(self) -> _OutcomeRecording:
        try:
            with _stop_signals_held():
                self._start()
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def _start(self) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.parameter import Parameter
        from rclpy.signals import SignalHandlerOptions

        from nonplanar_safety.recording.recorder import Recorder

        self.context = rclpy.context.Context()
        rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(
            'outcome_recorder',
            namespace=self.namespace,
            context=self.context,
            parameter_overrides=[Parameter('use_sim_time', value=True)],
        )
        self.executor = SingleThreadedExecutor(context=self.context)
        self.recorder = Recorder(self.bag, node=self.node, topics=SUPERVISED_OUTCOME_TOPICS)
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, name='outcome-recorder', daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        try:
            while not self._stop.is_set() and self.context.ok():
                self.executor.spin_once(timeout_sec=SUPERVISE_POLL_S)
        except Exception as exc:  # the run goes on; its outcome is then partial, and said so
            name = type(exc).__name__
            _log.error('outcome recorder stopped: %s: %s (the outcome covers the run until then)', name, exc)

    def __exit__(self, *exc) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        if self.executor is not None and self.node is not None:
            self.executor.remove_node(self.node)
        if self.recorder is not None:
            self.recorder.close()
        if self.node is not None:
            self.node.destroy_node()
        if self.executor is not None:
            self.executor.shutdown()
        if self.context is not None:
            self.context.try_shutdown()


def _supervise_with_outcome(children: Sequence[Child], specs: Sequence[NodeSpec], namespace: str) -> int:
    """:func:`supervise` the processes of ``--processes`` / ``--compose`` and print the run's outcome at the end,
    as the one-process layout does: meanwhile the launcher records the outcome's topics itself
    (:class:`_OutcomeRecording`), and the simulator's process (``ends_run``) gets one more
    ``lockstep_start_subscribers`` and ``lockstep_start_state_subscribers`` in a parameter file, so that its first
    step waits for that recorder too (its odom, /clock and sim/state readers).
    Without a simulator in ``specs`` it only supervises."""
    sim = next((spec for spec in specs if spec.name == _SIMULATOR), None)
    if sim is None:
        return supervise(children)
    import yaml

    signals: list[int] = []
    with tempfile.TemporaryDirectory(prefix='nonplanar_launch_') as tmp:
        params = os.path.join(tmp, 'outcome_recorder.yaml')
        start_subscribers = int(sim.parameters.get('lockstep_start_subscribers', 1)) + 1
        state_subscribers = int(sim.parameters.get('lockstep_start_state_subscribers', 0)) + 1
        overrides = {
            'lockstep_start_subscribers': start_subscribers,
            'lockstep_start_state_subscribers': state_subscribers,
        }
        with open(params, 'w', encoding='utf-8') as f:
            yaml.safe_dump({f'/**/{_SIMULATOR}': {'ros__parameters': overrides}}, f)
        extra = ('--ros-args', '--params-file', params)
        children = [replace(c, argv=(*c.argv, *extra)) if c.ends_run else c for c in children]
        bag = os.path.join(tmp, 'run.mcap')
        with _OutcomeRecording(bag, namespace):
            code = supervise(children, on_signal=signals.append)
        _print_outcome(bag, namespace, bool(signals), specs)
    return code


if __name__ == '__main__':
    raise SystemExit(main())
