"""Shared ROS plumbing for the nodes: declared, validated parameters, diagnostics and main().

Every node describes its parameters once as a tuple of :class:`ParamSpec`. They are declared
with a ``ParameterDescriptor`` (description, range, read-only), and one set-parameters
callback validates a whole candidate configuration (range checks plus the node's own
``build`` function, e.g. constructing a frozen ``VehicleParams``). An invalid value is
refused with the reason and the node keeps its previous valid configuration.
"""

from __future__ import annotations

import difflib
import faulthandler
import logging
import math
import os
import re
import signal
import socket
import sys
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

import rclpy
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.callback_groups import CallbackGroup
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.exceptions import NotInitializedException, ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile

from nonplanar_msgs_py import TOPICS, DiagnosticEntry, DiagnosticReport

from ..cli.cliutil import asks_for_help, quiet_broken_pipe

__all__ = [
    'ParamSpec',
    'ParameterSet',
    'check_delays',
    'C_INT_MAX',
    'Override',
    'parameter_overrides',
    'warn_unused_overrides',
    'startup_error',
    'node_key_pattern',
    'run_node',
    'run_nodes',
    'node_help',
    'EXECUTORS',
    'make_executor',
    'spin_executor',
    'publish_diagnostics',
    'status_name',
    'hardware_id',
    'HARDWARE_ID_PARAM',
    'PEDAL_TIMEOUT_PARAM',
    'ODOM_TIMEOUT_PARAM',
    'DiagnosticEntry',
    'contract_publisher',
    'contract_subscription',
    'LeanEventsMixin',
    'SampledInputs',
]

_log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ParamSpec:
    """One ROS parameter: name, default (fixes the type), description, optional range/choices."""

    name: str
    default: Any
    description: str
    lo: float | None = None
    hi: float | None = None
    choices: tuple[str, ...] | None = None
    read_only: bool = False

    def descriptor(self) -> ParameterDescriptor:
        d = ParameterDescriptor(name=self.name, description=self.description, read_only=self.read_only)
        if self.choices:
            d.additional_constraints = 'one of: ' + ', '.join(self.choices)
        if self.lo is not None or self.hi is not None:
            lo = self.lo if self.lo is not None else -1e300
            hi = self.hi if self.hi is not None else 1e300
            if isinstance(self.default, bool):
                pass
            elif isinstance(self.default, int):
                d.integer_range = [
                    IntegerRange(from_value=int(max(lo, -C_INT_MAX - 1)), to_value=int(min(hi, C_INT_MAX)), step=1)
                ]
            elif isinstance(self.default, float):
                d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]
        return d

    def check(self, value: Any) -> str | None:
        """Reason the value is invalid, or None: a type other than the default's (an int is accepted for a
        float), an integer outside the C int range of the libraries that take it (:data:`C_INT_MAX`), NaN, +-inf,
        outside [lo, hi], or not one of the choices."""
        expected = _kind(self.default)
        if _kind(value) != expected and not (expected is float and _kind(value) is int):
            return f'{self.name}: expected {_KIND_NAMES[expected]}, got {value!r} ({type(value).__name__})'
        if self.choices is not None and value not in self.choices:
            return f'{self.name}: {value!r} is not one of {", ".join(self.choices)}'
        items = value if expected is list else [value]
        for item in items:
            if isinstance(item, (int, float)) and not isinstance(item, bool):
                if isinstance(item, int) and expected is int and not -C_INT_MAX - 1 <= item <= C_INT_MAX:
                    return f'{self.name}: {item} is outside the integer range [{-C_INT_MAX - 1}, {C_INT_MAX}]'
                if not math.isfinite(item):
                    return f'{self.name}: must be a finite number, got {item}'
                if self.lo is not None and item < self.lo:
                    return f'{self.name}: {item} is below the minimum {self.lo:g}'
                if self.hi is not None and item > self.hi:
                    return f'{self.name}: {item} is above the maximum {self.hi:g}'
        return None


#: Largest integer parameter value: the C ``int`` that OSQP, Clarabel and rcl's integer ranges take.
C_INT_MAX = 2**31 - 1
_KIND_NAMES = {bool: 'a bool', int: 'an integer', float: 'a number', str: 'a string', list: 'a list'}


def _kind(value: Any) -> type | None:
    for kind in (bool, int, float, str):  # bool first: it is an int subclass
        if isinstance(value, kind):
            return kind
    if isinstance(value, (list, tuple)) or hasattr(value, 'tolist'):  # rclpy gives array('d') for double arrays
        return list
    return None


class ParameterSet:
    """Declares ``specs`` on ``node`` and keeps ``config = build(values)`` valid.

    ``build(values: dict) -> config`` must raise ``ValueError`` (or a subclass) with a clear
    message for an invalid combination; any other exception it raises also refuses the update, with the
    exception's type in the reason. ``on_change(config)`` runs after an accepted update; if it raises, the
    exception is logged as an ERROR, the parameters are set back to their previous values and ``on_change``
    runs again with the previous configuration, so the node never stays half-configured and the post-set
    callback never raises into rclpy (which would end the node).
    """

    def __init__(
        self,
        node,
        specs: Sequence[ParamSpec],
        build: Callable[[dict[str, Any]], Any],
        on_change: Callable[[Any], None] | None = None,
    ):
        self._node = node
        self._specs = {s.name: s for s in specs}
        self._build = build
        self._on_change = on_change
        for spec in specs:
            node.declare_parameter(spec.name, spec.default, spec.descriptor())
        self.values = {name: node.get_parameter(name).value for name in self._specs}
        problems = [r for name, v in self.values.items() if (r := self._specs[name].check(v))]
        if problems:
            raise ValueError('invalid parameters: ' + '; '.join(problems))
        self.config = build(dict(self.values))
        self._pending = None
        self._restoring = False
        node.add_on_set_parameters_callback(self._on_set)
        node.add_post_set_parameters_callback(self._post_set)

    def _on_set(self, params: list[Parameter]) -> SetParametersResult:
        if self._restoring:
            return SetParametersResult(successful=True)
        candidate = dict(self.values)
        for p in params:
            spec = self._specs.get(p.name)
            if spec is None:
                continue  # e.g. use_sim_time: handled by rclpy
            if p.type_ == Parameter.Type.NOT_SET:
                return SetParametersResult(successful=False, reason=f'{p.name}: cannot be undeclared')
            reason = spec.check(p.value)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
            candidate[p.name] = p.value
        try:
            config = self._build(dict(candidate))
        except (ValueError, TypeError, KeyError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        except Exception as exc:
            return SetParametersResult(successful=False, reason=f'{type(exc).__name__}: {exc}')
        self._pending = (candidate, config)
        return SetParametersResult(successful=True)

    def _post_set(self, params: list[Parameter]) -> None:
        if self._pending is None:
            return
        previous = (self.values, self.config)
        self.values, self.config = self._pending
        self._pending = None
        if self._on_change is None:
            return
        try:
            self._on_change(self.config)
        except Exception as exc:
            self._restore(previous, params, exc)

    def _restore(self, previous, params: list[Parameter], exc: Exception) -> None:
        """``on_change`` failed for an accepted update: back to ``previous`` (values, config), in the node's
        parameters too."""
        names = [p.name for p in params if p.name in self._specs]
        self._node.get_logger().error(
            f'parameter update ({", ".join(names)}) accepted but could not be applied: {type(exc).__name__}: {exc}; '
            'previous configuration restored'
        )
        self.values, self.config = previous
        try:
            self._on_change(self.config)
        except Exception as again:
            self._node.get_logger().error(f'restoring the previous configuration failed: {again!r}')
        # set back the values the node reports (re-enters _on_set, which accepts them as they are)
        self._restoring = True
        try:
            self._node.set_parameters([Parameter(n, value=self.values[n]) for n in names])
        finally:
            self._restoring = False


def check_delays(values: dict[str, Any], inputs: Sequence[str]) -> None:
    """Raise ValueError unless each input's ``<input>_delay`` is shorter than its ``<input>_timeout``: a sample
    that old is already stale, so the input would never be used."""
    for key in inputs:
        delay, timeout = values[f'{key}_delay'], values[f'{key}_timeout']
        if delay >= timeout:
            raise ValueError(
                f'{key}_delay: {delay:g} s must be shorter than {key}_timeout = {timeout:g} s '
                f'(a sample that old is already stale: the {key} would never be used)'
            )


#: The ``hardware_id`` parameter of every node: the ``hardware_id`` of its /diagnostics statuses. Read-only: the
#: identity of the unit a node runs for does not change while it runs.
HARDWARE_ID_PARAM = ParamSpec(
    'hardware_id',
    '',
    "hardware_id of the node's /diagnostics statuses ('' = '<hostname>:<node namespace>', e.g. 'ci-box:/ego')",
    read_only=True,
)


#: Input timeouts that safety_node and ebd_node share, each several periods of what real stacks publish plus the
#: tens of ms a Python publisher jitters. The pedal's is longer: a stale pedal drops the driver's brake (B = 0).
PEDAL_TIMEOUT_PARAM = ParamSpec(
    'pedal_timeout',
    0.5,
    'Brake pedal older than this is stale [s]; 0.5: 25-50 periods of a 50-100 Hz pedal/CAN signal, long '
    "because a stale pedal drops the driver's brake (B = 0)",
    lo=0.001,
    hi=60.0,
)
ODOM_TIMEOUT_PARAM = ParamSpec(
    'odom_timeout',
    0.2,
    'Odometry older than this is stale [s]; 0.2: 10-20 periods of 50-100 Hz odometry plus tens of ms of jitter',
    lo=0.001,
    hi=60.0,
)


def status_name(node, component: str) -> str:
    """Name of the /diagnostics status ``component`` of ``node``: ``'<fully qualified node name>: <component>'``,
    e.g. ``'/ego/safety_node: planner'`` (what ``diagnostic_updater`` does: each instance of a node has its own)."""
    return f'{node.get_fully_qualified_name()}: {component}'


def hardware_id(node) -> str:
    """The ``hardware_id`` of ``node``'s statuses: its ``hardware_id`` parameter, or ``'<hostname>:<namespace>'``
    when that is '' or not declared."""
    value = node.get_parameter(HARDWARE_ID_PARAM.name).value if node.has_parameter(HARDWARE_ID_PARAM.name) else ''
    return value or f'{socket.gethostname()}:{node.get_namespace()}'


def publish_diagnostics(node, publisher, stamp_ns: int, entries: Sequence[DiagnosticEntry]) -> None:
    """Publish one /diagnostics array of ``node``. Each entry is named by its component (``'planner'``): it is
    published as :func:`status_name` (``'/ego/safety_node: planner'``) with :func:`hardware_id` (unless the entry
    has a hardware_id of its own)."""
    hw = hardware_id(node)
    statuses = tuple(replace(e, name=status_name(node, e.name), hardware_id=e.hardware_id or hw) for e in entries)
    publisher.publish(DiagnosticReport(stamp_ns=stamp_ns, statuses=statuses).to_msg())


def diagnostics_publisher(node):
    return contract_publisher(node, 'diagnostics')


# ----------------------------------------------------------------------------- middleware events
#
# rclpy's defaults give every publisher and subscription two event handlers (incompatible QoS, incompatible
# type) that the executor adds to its wait set and polls on every wake-up. With the node's own topics plus
# rclpy's /clock subscription and /parameter_events publisher that is 15-25 handlers per node, about a fifth
# of a node's per-message cost (microbenchmark, 5 subscriptions + 3 publishers: 136 -> 113 us of CPU per
# message; the whole graph in bench/bench_graph.py: about -4 % CPU, real-time factor within the noise). The
# contract fixes the types, so only the diagnostic that can really occur between our nodes and a third
# party's is kept: a subscription whose QoS is incompatible with a publisher logs a warning (the input then
# also shows as stale on /diagnostics, as any missing input does).


def _publisher_events() -> PublisherEventCallbacks:
    return PublisherEventCallbacks(use_default_callbacks=False)


def _subscription_events(node, topic: str) -> SubscriptionEventCallbacks:
    def incompatible_qos(event) -> None:
        policy = getattr(event.last_policy_kind, 'name', str(event.last_policy_kind)).replace('RMW_QOS_POLICY_', '')
        node.get_logger().warn(
            f"incompatible QoS on '{topic}' (policy {policy}, {event.total_count} publisher(s) so far): "
            'no messages will be received from it'
        )

    return SubscriptionEventCallbacks(incompatible_qos=incompatible_qos, use_default_callbacks=False)


class LeanEventsMixin:
    """Node mixin (first base): the event handlers above for every publisher (lifecycle ones too) and
    subscription it creates, rclpy's own included (the /clock subscription of the time source,
    /parameter_events), unless the caller passes ``event_callbacks``. ``class SimNode(LeanEventsMixin, Node)``."""

    def create_publisher(self, msg_type, topic, qos_profile, *, event_callbacks=None, **kwargs):
        events = event_callbacks if event_callbacks is not None else _publisher_events()
        return super().create_publisher(msg_type, topic, qos_profile, event_callbacks=events, **kwargs)

    def create_subscription(self, msg_type, topic, callback, qos_profile, *, event_callbacks=None, **kwargs):
        if event_callbacks is None:
            event_callbacks = _subscription_events(self, self.resolve_topic_name(topic))
        return super().create_subscription(
            msg_type, topic, callback, qos_profile, event_callbacks=event_callbacks, **kwargs
        )

    def create_lifecycle_publisher(self, msg_type, topic, qos_profile, *, event_callbacks=None, **kwargs):
        """LifecycleNode's, with the same default: it calls ``Node.create_publisher`` directly, past the mixin."""
        events = event_callbacks if event_callbacks is not None else _publisher_events()
        return super().create_lifecycle_publisher(msg_type, topic, qos_profile, event_callbacks=events, **kwargs)


def contract_publisher(node, key: str, lifecycle: bool = False):
    """Publisher for the contract topic ``TOPICS[key]`` (its type, relative name and named QoS)."""
    spec = TOPICS[key]
    create = node.create_lifecycle_publisher if lifecycle else node.create_publisher
    return create(spec.msg_type, spec.name, spec.qos)


def contract_subscription(node, key: str, callback: Callable[[Any], None], callback_group=None, raw: bool = False):
    """Subscription to the contract topic ``TOPICS[key]``; in a :class:`SampledInputs` group its reader keeps the
    newest sample only (depth 1: the node wants the latest value, and a backlog would be worked off in full).
    ``raw``: the callback gets the serialized (CDR) bytes, e.g. to refuse a message by its size before it is
    converted to Python (``rclpy.serialization.deserialize_message`` then converts it)."""
    spec = TOPICS[key]
    qos = spec.qos
    if isinstance(callback_group, SampledInputs):
        qos = QoSProfile(history=qos.history, depth=1, reliability=qos.reliability, durability=qos.durability)
    return node.create_subscription(spec.msg_type, spec.name, callback, qos, callback_group=callback_group, raw=raw)


class SampledInputs(CallbackGroup):
    """Callback group for latest-value inputs that a node reads only when its timer fires (e.g. 100 Hz odometry
    for a 20 Hz planner): on sim time the executor serves each of them once after every timer call and then only
    within ``window_s`` of sim time before the next one, so the other messages (3 of 5 at 100 Hz / 20 Hz) cost no
    executor wake-up, take and decode; the reader keeps the newest sample meanwhile (depth 1, see
    :func:`contract_subscription`). The node calls :meth:`consumed` at the start of each timer call.

    How it stays fresh: every /clock message wakes the executor, which asks :meth:`can_execute` while it builds
    its wait set; once the timer is due within the window the group opens, the newest sample of each input and
    those stamped at the timer's time (published before that /clock, as sim_node does) are taken, then the
    clock advances and the timer fires with them. With a /clock step longer than the window (a coarse clock),
    the sample taken right after the previous call is used: at most one period old, never none. On the system
    clock, with no timer, or with ``window_s`` = 0 the group is always open: a plain subscription. Messages
    that are overwritten while the group is closed are never decoded, so an invalid one among them is not
    counted as rejected.
    """

    def __init__(self, node, window_s: float):
        super().__init__()
        self._clock = node.get_clock()
        self.window_ns = round(window_s * 1e9)
        self.timer = None  #: the consumer's timer (set by the node whenever it creates one)
        self._taken: set[int] = set()  # ids of the inputs served since the last timer call

    def consumed(self) -> None:
        """The timer fired: serve every input once more (the newest sample), then only within the window."""
        self._taken.clear()

    def _window_open(self) -> bool:
        timer = self.timer
        if timer is None or self.window_ns <= 0 or not self._clock.ros_time_is_active:
            return True
        left = timer.time_until_next_call()
        return left is None or left <= self.window_ns

    def can_execute(self, entity) -> bool:
        return id(entity) not in self._taken or self._window_open()

    def beginning_execution(self, entity) -> bool:
        self._taken.add(id(entity))
        return True

    def ending_execution(self, entity) -> None:
        pass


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
    only (e.g. :func:`vehicle_param_specs` reads the shipped vehicle file, which the node itself does again).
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
        kind = _KIND_NAMES.get(_kind(spec.default), 'a value').split(' ', 1)[-1]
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
            _log.error('%s', _one_line(str(exc)))
            print(f'error: {_one_line(str(exc))}', flush=True)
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


# ----------------------------------------------------------------------------- start-up parameter sources


@dataclass(frozen=True)
class Override:
    """One parameter value given at start-up: ``name`` for the nodes ``node_key`` selects, from ``source``."""

    node_key: str  #: parameter-file node key (``/**/safety_node``), or the node name of ``-p node:name:=v``; '' = all
    name: str  #: parameter name (nested YAML keys joined with '.')
    source: str  #: ``file.yaml`` or ``-p name:=value``


def _one_line(text: str) -> str:
    return ' '.join(text.split())


def _flatten(prefix: str, value: Any, out: dict[str, Any]) -> None:
    if isinstance(value, dict):
        for k, v in value.items():
            _flatten(f'{prefix}.{k}' if prefix else str(k), v, out)
    else:
        out[prefix] = value


def _file_overrides(path: str) -> list[Override]:
    """The parameters of a ROS 2 parameter file, with the node key of each (nested namespace keys joined)."""
    import yaml

    try:
        with open(path, encoding='utf-8') as f:
            data = yaml.safe_load(f)
    except (OSError, yaml.YAMLError):
        return []  # rcl read it already; nothing more to say here
    found: list[Override] = []

    def walk(key: str, section: Any) -> None:
        if not isinstance(section, dict):
            return
        if 'ros__parameters' in section:
            flat: dict[str, Any] = {}
            _flatten('', section['ros__parameters'] or {}, flat)
            found.extend(Override(key, name, path) for name in flat)
        for k, v in section.items():
            if k != 'ros__parameters':
                walk(f'{key.rstrip("/")}/{str(k).lstrip("/")}', v)

    if isinstance(data, dict):
        for k, v in data.items():
            walk('/' + str(k).lstrip('/'), v)
    return found


def parameter_overrides(argv: Sequence[str]) -> list[Override]:
    """The ``--params-file`` and ``-p`` parameters in the ``--ros-args`` sections of ``argv``, in order."""
    found: list[Override] = []
    in_ros, i = False, 0
    while i < len(argv):
        arg = argv[i]
        if arg == '--ros-args':
            in_ros = True
        elif arg == '--':
            in_ros = False
        elif in_ros and arg == '--params-file' and i + 1 < len(argv):
            found.extend(_file_overrides(argv[i + 1]))
            i += 1
        elif in_ros and arg in ('-p', '--param') and i + 1 < len(argv):
            rule = argv[i + 1]
            target = rule.split(':=', 1)[0]
            node, _, name = target.rpartition(':')
            found.append(Override(node, name, f'-p {rule}'))
            i += 1
        i += 1
    return found


def node_key_pattern(node_key: str) -> re.Pattern:
    """rcl's node-key wildcards as a regex on a fully qualified node name: ``/**`` any namespace (or none),
    ``*`` one name token or part of one."""
    parts = []
    for token in node_key.strip('/').split('/'):
        if token == '**':
            parts.append('(?:/[^/]+)*')
        else:
            parts.append('/' + '[^/]*'.join(re.escape(t) for t in token.split('*')))
    return re.compile(''.join(parts))


def _selects(override: Override, node) -> bool:
    if not override.node_key:
        return True
    if override.source.startswith('-p '):
        return override.node_key in (node.get_name(), node.get_fully_qualified_name())
    return node_key_pattern(override.node_key).fullmatch(node.get_fully_qualified_name()) is not None


def warn_unused_overrides(nodes: Sequence[Any], overrides: Sequence[Override]) -> list[str]:
    """Warn (on the first node's logger) about each start-up override no node of the process uses: a
    parameter-file node key that matches none of ``nodes``, or a name none of the nodes it selects declares,
    each with the closest valid name. Returns the warnings."""
    if not nodes:
        return []
    fqns = [n.get_fully_qualified_name() for n in nodes]
    declared = {n.get_fully_qualified_name(): list(n.get_parameters_by_prefix('')) for n in nodes}
    warnings, keys_seen = [], set()
    for o in overrides:
        selected = [n for n in nodes if _selects(o, n)]
        if not selected:
            if (o.node_key, o.source) not in keys_seen:
                keys_seen.add((o.node_key, o.source))
                head, _, last = o.node_key.rpartition('/')
                close = difflib.get_close_matches(last, [n.get_name() for n in nodes], n=1, cutoff=0.5)
                hint = f" (did you mean '{head}/{close[0]}'?)" if close else ''
                warnings.append(
                    f"{o.source}: node key '{o.node_key}' matches no node of this process ({', '.join(fqns)}){hint}: "
                    'its parameters are ignored'
                )
            continue
        if any(n.has_parameter(o.name) for n in selected):
            continue
        names = sorted({p for n in selected for p in declared[n.get_fully_qualified_name()]})
        close = difflib.get_close_matches(o.name, names, n=1, cutoff=0.6)
        hint = f" (did you mean '{close[0]}'?)" if close else ''
        where = ', '.join(n.get_fully_qualified_name() for n in selected)
        warnings.append(f"{o.source}: '{o.name}' is not a parameter of {where}{hint}: ignored")
    for w in warnings:
        nodes[0].get_logger().warn(w)
    return warnings


#: rclpy's exception texts: ``<message>: <parameter name>`` (rclpy.exceptions.ParameterException)
_RCLPY_VALUE = re.compile(r'Invalid parameter value \((?P<value>.*)\) for parameter\. Reason: (?P<reason>.*)')


def startup_error(exc: Exception, overrides: Sequence[Override] = ()) -> str:
    """One line for an invalid start-up configuration: the parameter, why, and where it was set (the last
    parameter file or ``-p`` rule that sets it), e.g. ``stages: 1 is outside [2, 1000] (set in f.yaml)``."""
    text = _one_line(str(exc))
    if isinstance(exc, ParameterException) or text.startswith(('Invalid parameter value', 'Trying to set parameter')):
        body, _, name = text.rpartition(': ')
        m = _RCLPY_VALUE.fullmatch(body)
        text = f'{name}: {m["reason"]}' if m else f'{name}: {body}'
    named = []
    for o in overrides:
        short = o.name.rpartition('.')[2]
        if re.search(rf'(?<![\w.]){re.escape(o.name)}(?![\w])', text) or (short != o.name and f"'{short}'" in text):
            named = [x for x in named if x.name != o.name] + [o]  # the last source wins, as in rcl
    if not named:
        return text
    where = '; '.join(
        f'{o.name} set with {o.source}' if o.source.startswith('-p ') else f'{o.name} set in {o.source}' for o in named
    )
    return f'{text} ({where})'


# ----------------------------------------------------------------------------- shared vehicle parameters

_VEHICLE_DESCRIPTIONS = {
    'mass': 'Vehicle mass [kg]',
    'inertia_roll': 'Roll inertia I1 about body x [kg m^2]',
    'inertia_pitch': 'Pitch inertia I2 about body y [kg m^2]',
    'inertia_yaw': 'Yaw inertia I3 about body z [kg m^2]',
    'l_front': 'Centre of mass to front axle [m]',
    'l_rear': 'Centre of mass to rear axle [m]',
    'half_track_front': 'Half track width, front [m]',
    'half_track_rear': 'Half track width, rear [m]',
    'com_height': 'Centre-of-mass height above the road [m]',
    'drag_coefficient': 'Aerodynamic drag F = c v^2 [N s^2/m^2]; 0 disables',
    'lift_coefficient': 'Aerodynamic downforce F = c v^2 [N s^2/m^2] (< 0: lift); 0 disables',
    'mu': 'Road adherence (friction coefficient) [1]',
}


def shipped_config(package: str, name: str) -> str:
    """Path of ``config/<name>`` installed with ``package``."""
    from ament_index_python.packages import get_package_share_directory

    return f'{get_package_share_directory(package)}/config/{name}'


def vehicle_param_specs(prefix: str = 'vehicle.') -> tuple[ParamSpec, ...]:
    """One ParamSpec per VehicleParams field; defaults from the shipped config/vehicle.yaml, ranges from
    ``VehicleParams.limits()`` (the reason in the description); the limits that depend on the mass (drag, lift,
    downforce as fractions of the weight) are checked when VehicleParams is built.

    ``mu`` is declared without the prefix (it is the road's adherence, set per scenario).
    """
    from ..vehicle import VehicleParams

    defaults = VehicleParams.from_yaml(shipped_config('nonplanar_safety', 'vehicle.yaml'))
    limits, reasons = VehicleParams.limits(), VehicleParams.range_reasons()
    specs = []
    for name in VehicleParams.field_names():
        lo, hi = limits[name]
        full = ('' if name == 'mu' else prefix) + name
        description = f'{_VEHICLE_DESCRIPTIONS[name]}; range {lo:g}..{hi:g}: {reasons[name]}'
        specs.append(ParamSpec(full, getattr(defaults, name), description, lo, hi))
    return tuple(specs)


def vehicle_from_values(values: dict[str, Any], prefix: str = 'vehicle.'):
    """VehicleParams from declared parameter values (raises VehicleParamsError, a ValueError)."""
    from ..vehicle import VehicleParams

    return VehicleParams(
        **{n: values[('' if n == 'mu' else prefix) + n] for n in VehicleParams.field_names()},
    )


# ----------------------------------------------------------------------------- input monitoring


class InputMonitor:
    """Latest valid sample of one input topic, with its age, staleness and rejections.

    ``decode(msg)`` raises ``CodecError`` (or another ``ValueError``) for a malformed message; any exception
    it raises (``MemoryError``, ``OverflowError``, ...) rejects the message the same way, and a rejected message
    never replaces the last valid one. Ages use the message
    stamp against the node clock (sim time works); a stamp in the future by more than
    ``timeout`` (time went backwards: bag loop, sim reset) resets the input.

    With ``keep`` > 1 it also keeps the last ``keep`` valid samples, for :meth:`problem_until`: the latest one
    stamped at or before a given time (a consumer that takes its inputs with a fixed delay).
    """

    def __init__(self, name: str, decode: Callable[[Any], Any], timeout: float, stamp_of=None, keep: int = 1):
        self.name = name
        self._decode = decode
        self.timeout = float(timeout)
        self._stamp_of = stamp_of or (lambda v: v.stamp_ns)
        self.value = None
        self.stamp_ns: int | None = None
        self.received = 0
        self.rejected = 0
        self.last_error = ''
        self._history: deque | None = deque(maxlen=keep) if keep > 1 else None

    def on_msg(self, msg) -> None:
        try:
            value = self._decode(msg)
        except Exception as exc:  # whatever a message makes the decoder raise, the message is rejected
            self.rejected += 1
            self.last_error = str(exc) if isinstance(exc, ValueError) else f'{type(exc).__name__}: {exc}'
            return
        self.value = value
        self.stamp_ns = int(self._stamp_of(value))
        self.received += 1
        self.last_error = ''
        if self._history is not None:
            self._history.append((self.stamp_ns, value))

    def reset(self) -> None:
        self.value = None
        self.stamp_ns = None
        if self._history is not None:
            self._history.clear()

    def adopt(self, other: InputMonitor) -> None:
        """Take over the samples of ``other`` (the same input, e.g. after a parameter change rebuilt it)."""
        self.value, self.stamp_ns = other.value, other.stamp_ns
        if self._history is not None and other._history is not None:
            self._history.extend(other._history)

    def age(self, now_ns: int) -> float | None:
        """Seconds since the last valid sample's stamp, or None if there is none."""
        return None if self.stamp_ns is None else (now_ns - self.stamp_ns) * 1e-9

    def problem(self, now_ns: int) -> str:
        """'' when fresh and valid, otherwise why not (missing, stale, from the future, rejected)."""
        age = self.age(now_ns)
        if age is not None and age < -self.timeout:
            self.reset()
            return f'{self.name}: stamp {-age:.2f} s in the future (time went backwards), input reset'
        if self.last_error:
            return f'{self.name}: invalid message rejected ({self.last_error})'
        if age is None:
            return f'{self.name}: no valid message received yet'
        if age > self.timeout:
            return f'{self.name}: stale ({age:.2f} s > {self.timeout:.2f} s)'
        return ''

    def pick(self, now_ns: int, delay_ns: int = 0, at_ns: int | None = None) -> tuple[Any, str]:
        """(value, '') of the sample to use at ``at_ns`` (default ``now_ns``), or (None, why not): the latest
        if ``delay_ns`` is 0, else the latest stamped <= at_ns - delay_ns (:meth:`problem_until`)."""
        if delay_ns == 0:
            p = self.problem(now_ns)
            return (None if p else self.value), p
        return self.problem_until(now_ns, (now_ns if at_ns is None else at_ns) - delay_ns)

    def problem_until(self, now_ns: int, until_ns: int) -> tuple[Any, str]:
        """(value, '') of the latest valid sample stamped <= ``until_ns`` (among the last ``keep``), fresh at
        ``now_ns``; or (None, why not). The checks of :meth:`problem` (rejected, from the future) apply first."""
        if self._history is None:
            raise ValueError(f'{self.name}: problem_until needs an InputMonitor made with keep > 1')
        if p := self.problem(now_ns):  # rejected, from the future, missing, or stale (then so are the older ones)
            return None, p
        for stamp, value in reversed(self._history):
            if stamp <= until_ns:
                age = (now_ns - stamp) * 1e-9
                if age > self.timeout:
                    return None, f'{self.name}: stale ({age:.2f} s > {self.timeout:.2f} s)'
                return value, ''
        return None, f'{self.name}: no valid message stamped at or before {until_ns * 1e-9:.3f} s yet'
