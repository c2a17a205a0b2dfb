"""Node runtime: the Jazzy-style main of a node process, its ``--help``, and the executors it spins.

:func:`run_node` is the main of one node's executable, :func:`run_nodes` composes several nodes in one process
(init, create, spin, bounded teardown, one ``error:`` line for an invalid start-up configuration);
:func:`make_executor` and :func:`spin_executor` make and spin one of :data:`EXECUTORS`.
"""

from __future__ import annotations

import faulthandler
import logging
import os
import signal
import sys
from collections.abc import Callable, Sequence
from typing import Any

import rclpy
from rclpy.exceptions import NotInitializedException, ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

from ..cli.cliutil import asks_for_help, quiet_broken_pipe
from .parameters import ParamSpec, type_name
from .startup import Override, one_line, parameter_overrides, startup_error, warn_unused_overrides

__all__ = [
    'TEARDOWN_TIMEOUT_S',
    'EXECUTORS',
    'EVENTS_SPIN_PERIOD_S',
    'run_node',
    'run_nodes',
    'node_help',
    'make_executor',
    'spin_executor',
]

_log = logging.getLogger(__name__)


#: Bound on destroy_node + shutdown once a node is told to stop [s] (see :func:`run_node`).
TEARDOWN_TIMEOUT_S = 5.0


#: Executors :func:`run_nodes` can spin: rclpy's SingleThreadedExecutor, or rclpy's experimental EventsExecutor.
EXECUTORS = ('single', 'events')
#: EventsExecutor: how long one spin_once may wait [s] (the loop checks for shutdown in between).
EVENTS_SPIN_PERIOD_S = 0.1


def run_node(
    factory: Callable[[], Any],
    args: list[str] | None = None,
    after_create=None,
    teardown_timeout_s: float = TEARDOWN_TIMEOUT_S,
    param_specs: Sequence[ParamSpec] | Callable[[], Sequence[ParamSpec]] | None = None,
) -> int:
    """Jazzy-style main of one node: :func:`run_nodes` with a single factory.

    ``-h`` / ``--help`` (outside ``--ros-args``) prints the usage, the node's description and its parameters
    (:func:`node_help`; ``param_specs``, or the ``ParamSpec`` tuples of the factory's module) and returns 0
    without initialising rclpy. ``param_specs`` may be a function that returns them: it is called for the help
    only (e.g. :func:`~.parameters.vehicle_param_specs` reads the shipped vehicle file, which the node itself does
    again).
    """
    argv = list(sys.argv if args is None else args)
    if asks_for_help(argv):
        specs = param_specs() if callable(param_specs) else param_specs
        with quiet_broken_pipe():
            print(node_help(factory, argv[0] if argv else '', specs), flush=True)
        return 0
    return run_nodes([factory], args, after_create, teardown_timeout_s)


def node_help(factory: Callable[[], Any], prog: str = '', param_specs: Sequence[ParamSpec] | None = None) -> str:
    """The ``--help`` text of a node's executable: usage, the first line of its module's docstring and one line
    per parameter (name, type, default, range or choices, description). Without ``param_specs`` the parameters
    are the ``ParamSpec`` tuples defined at the top level of the factory's module."""
    module = sys.modules.get(getattr(factory, '__module__', ''), None)
    name = os.path.basename(prog) or getattr(factory, '__name__', 'node')
    if param_specs is None:
        found = [v for v in vars(module).values() if isinstance(v, tuple) and v] if module else []
        param_specs = [p for v in found if all(isinstance(x, ParamSpec) for x in v) for p in v]
    doc = (getattr(module, '__doc__', None) or '').strip().split('\n\n')[0]
    lines = [
        f'usage: {name} [-h] [--ros-args [-p NAME:=VALUE ...] [--params-file FILE] [-r __ns:=NAMESPACE] ...]',
        '',
        ' '.join(doc.split()),
        '',
        'parameters (set with -p NAME:=VALUE or a --params-file):',
    ]
    for spec in param_specs:
        kind = type_name(spec.default)
        limits = ''
        if spec.choices:
            limits = f', one of {"/".join(spec.choices)}'
        elif spec.lo is not None or spec.hi is not None:
            lo = '-inf' if spec.lo is None else format(spec.lo, 'g')
            hi = 'inf' if spec.hi is None else format(spec.hi, 'g')
            limits = f', in [{lo}, {hi}]'
        ro = ', read-only' if spec.read_only else ''
        lines.append(f'  {spec.name} ({kind}, default {spec.default!r}{limits}{ro}): {spec.description}')
    return '\n'.join(lines)


class _SingleThreadedExecutor(SingleThreadedExecutor):
    """rclpy's SingleThreadedExecutor; one whose constructor fails (its context shut down by a signal while it
    was being built) is collected quietly. rclpy 7.1.6's ``Executor.__del__`` reads ``_sigint_gc``, set at the
    end of ``__init__``, and prints an ``AttributeError`` traceback without this class-level default."""

    _sigint_gc = None


def make_executor(kind: str):
    """A new executor of ``kind`` (one of :data:`EXECUTORS`) on the default context."""
    if kind == 'single':
        return _SingleThreadedExecutor()
    if kind == 'events':
        from rclpy.experimental import EventsExecutor

        return EventsExecutor()
    raise ValueError(f'executor: expected one of {EXECUTORS}, got {kind!r}')


def spin_executor(executor, kind: str) -> None:
    """Spin ``executor`` (made by :func:`make_executor` with ``kind``) until the default context shuts down."""
    if kind == 'single':
        executor.spin()
        return
    # rclpy 7.1.6: EventsExecutor.spin() busy-waits (100 % of a core with nothing to do) and does not return on
    # SIGINT; spin_once with a timeout waits properly and lets KeyboardInterrupt through.
    context = rclpy.get_default_context()
    while context.ok():
        executor.spin_once(timeout_sec=EVENTS_SPIN_PERIOD_S)


def _raise_if_shut_down() -> None:
    """ExternalShutdownException if SIGINT / SIGTERM has shut the context down (rclpy's handler) during the
    start-up: the next constructor would fail on it."""
    if not rclpy.ok():
        raise ExternalShutdownException()


def run_nodes(
    factories: Sequence[Callable[[], Any]],
    args: list[str] | None = None,
    after_create=None,
    teardown_timeout_s: float = TEARDOWN_TIMEOUT_S,
    executor: str = 'single',
) -> int:
    """Jazzy-style main: init, create the nodes in order, spin them on one executor; KeyboardInterrupt /
    external shutdown end cleanly (exit code 0). Several factories compose several nodes in one process
    (what ``graph_container`` does): one executor thread, one DDS participant, and a message between two of
    them is delivered inside the process.

    ``executor``: ``'single'`` (rclpy's SingleThreadedExecutor, the default) or ``'events'`` (rclpy's
    experimental EventsExecutor: its dispatch is C++, several times cheaper per callback; see
    bench/bench_graph.py). An invalid configuration at start-up (``ValueError`` from a constructor, rclpy's
    ``ParameterException`` for a value outside a descriptor's range or of the wrong type, rcl failing to read a
    parameter file) prints one line ``error: ...`` naming the parameter and where it was set
    (:func:`startup_error`) and returns 2. Overrides that no node uses (a misspelled key, a parameter-file
    section that matches no node) are logged as warnings with the closest valid name
    (:func:`warn_unused_overrides`). ``after_create(node)`` runs after each node is created (e.g. a lifecycle
    autostart). SIGINT or SIGTERM from ``rclpy.init`` on ends the run like the shutdown itself (teardown, exit
    code 0, no traceback): during the start-up (a constructor that fails on the context shut down under it),
    or a callback that fails that way while it was publishing.

    SIGUSR1 dumps the stack of every thread to stderr (:mod:`faulthandler`) and the nodes go on: how to see
    where a node hangs (the project's launcher sends it before escalating a stop to SIGTERM).

    Teardown is bounded: if ``destroy_node`` and the shutdown take longer than ``teardown_timeout_s`` (seen,
    rarely, inside Fast DDS's node destruction when several processes of the graph stop at once),
    faulthandler's watchdog thread, which needs no GIL, prints ``Timeout`` and every thread's stack to stderr
    and ends the process with exit code 1. A node told to stop therefore always stops, and a hang is visible.
    """
    overrides: list[Override] = []
    nodes = []
    spinner = None
    try:
        try:
            rclpy.init(args=args)
        except _rclpy.RCLError as exc:  # e.g. a parameter file that does not exist or is not YAML
            _log.error('%s', one_line(str(exc)))
            print(f'error: {one_line(str(exc))}', flush=True)
            return 2
        if hasattr(signal, 'SIGUSR1'):  # after rclpy.init: a SIGUSR1 handler tells a launcher rclpy's is there too
            faulthandler.register(signal.SIGUSR1, all_threads=True)
        overrides = parameter_overrides(sys.argv if args is None else args)
        _raise_if_shut_down()
        spinner = make_executor(executor)
        for factory in factories:
            _raise_if_shut_down()
            node = factory()
            nodes.append(node)
            if after_create is not None:
                after_create(node)
            spinner.add_node(node)
        warn_unused_overrides(nodes, overrides)
        spin_executor(spinner, executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, ParameterException) as exc:  # invalid parameters at start-up: one line, no traceback
        if not rclpy.ok():  # a constructor interrupted by the shutdown, not an invalid configuration
            _log.debug('start-up interrupted by the shutdown', exc_info=True)
            return 0
        message = startup_error(exc, overrides)
        _log.error('%s', message)
        print(f'error: {message}', flush=True)
        return 2
    except (RuntimeError, NotInitializedException):  # RCLError, pybind11's RuntimeError: a call on a shut-down context
        if rclpy.ok():
            raise
        _log.debug('interrupted by the shutdown', exc_info=True)
    finally:
        faulthandler.dump_traceback_later(teardown_timeout_s, exit=True)
        try:
            for node in reversed(nodes):
                if spinner is not None:
                    spinner.remove_node(node)
                node.destroy_node()
            if spinner is not None:
                spinner.shutdown()
            rclpy.try_shutdown()
        finally:
            faulthandler.cancel_dump_traceback_later()
    return 0
