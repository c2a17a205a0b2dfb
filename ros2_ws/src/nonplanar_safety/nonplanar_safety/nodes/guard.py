"""Containment of callback faults: no exception in a callback ends a node.

rclpy lets an exception raised in a callback propagate out of the executor's ``spin``: one malformed message
would end the process, and with it every node composed into it. :class:`GuardedCallbacksMixin` (a node base,
before ``Node`` / ``LifecycleNode``) wraps every callback the node registers, rclpy's own included (the
parameter services, the ``/clock`` subscription of the time source), in a :class:`GuardedCallback`. When the
callback raises an ``Exception`` (``MemoryError``, ``OverflowError``, a codec error, a solver error, anything
that is not a ``BaseException`` of the process such as ``KeyboardInterrupt`` / ``SystemExit``):

* the fault is logged as an ERROR with the callback, the exception and where it was raised, once per
  callback and exception type each :data:`LOG_PERIOD_S` (a fault in a 100 Hz callback must not flood the log);
* the node's :meth:`GuardedCallbacksMixin.on_callback_fault` runs: each node publishes its safe output there
  (safety_node a zero correction, ebd_node the driver's brake over the static loads) and an ERROR diagnostic;
  a fault in that handler is logged and dropped;
* a service callback returns its response as it was (rclpy sends it), so a client is not left waiting;
* the node keeps running: the next message or timer tick runs the callback again.

The one exception let through is a failure because the context was shut down under the callback (SIGINT
while it was publishing): :func:`~nonplanar_safety.nodes.runtime.run_nodes` ends the run on it.

:attr:`GuardedCallbacksMixin.callback_faults` counts the faults per callback name (diagnostics, tests).
"""

from __future__ import annotations

import inspect
import logging
import time
import traceback
from collections import Counter
from collections.abc import Callable
from typing import Any

from nonplanar_msgs_py import DiagnosticEntry

__all__ = ['GuardedCallback', 'GuardedCallbacksMixin', 'LOG_PERIOD_S', 'fault_entry']

_log = logging.getLogger(__name__)

#: Least time between two log lines of the same callback and exception type [s, monotonic wall time: a log
#: throttle, not node behaviour].
LOG_PERIOD_S = 5.0


def _origin(exc: BaseException) -> str:
    """'file:line in function' of the innermost frame of ``exc``'s traceback."""
    frames = traceback.extract_tb(exc.__traceback__)
    if not frames:
        return 'unknown location'
    f = frames[-1]
    return f'{f.filename.rsplit("/", 1)[-1]}:{f.lineno} in {f.name}'


def fault_entry(component: str, where: str, exc: Exception, consequence: str) -> DiagnosticEntry:
    """The ERROR diagnostic of a contained fault: the status ``component`` (e.g. ``'allocation'``; published as
    ``'/ego/ebd_node: allocation'`` by :func:`~nonplanar_safety.nodes.diagnostics.publish_diagnostics`), the callback,
    the exception and what the node did about it (``consequence``)."""
    return DiagnosticEntry(
        component,
        DiagnosticEntry.ERROR,
        f'fault in {where}: {type(exc).__name__}: {str(exc)[:200]}; {consequence}',
        values=(('fault_callback', where), ('fault_type', type(exc).__name__)),
    )


class GuardedCallback:
    """``inner`` (a subscription, timer or service callback) run so that no ``Exception`` escapes.

    ``name`` says which callback it is (``'subscription /ego/odom'``, ``'timer 0.05 s'``, ``'service ...'``).
    ``on_fault(name, exc, args)`` is called with the exception and the callback's arguments; for a service
    (``is_service``) the response argument is returned. ``inner`` may be replaced (fault-injection tests).
    The signature is ``inner``'s, so that rclpy sees the same arity (a subscription callback with message info).
    """

    def __init__(
        self,
        inner: Callable[..., Any],
        name: str,
        on_fault: Callable[[str, Exception, tuple], None],
        is_service: bool = False,
    ):
        self.inner = inner
        self.name = name
        self._on_fault = on_fault
        self._is_service = is_service
        try:
            self.__signature__ = inspect.signature(inner)
        except (TypeError, ValueError):  # builtins without a signature: rclpy then assumes one argument
            pass

    def __call__(self, *args):
        try:
            return self.inner(*args)
        except Exception as exc:
            self._on_fault(self.name, exc, args)
            if self._is_service and len(args) >= 2:
                return args[1]
            return None


class GuardedCallbacksMixin:
    """Node mixin (before ``Node`` / ``LifecycleNode``; after :class:`~.endpoints.LeanEventsMixin` is fine): every
    subscription, timer and service callback runs in a :class:`GuardedCallback` (module docstring).

    Nodes override :meth:`on_callback_fault` to publish their safe output.
    """

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        # services that rclpy builds without create_service (LifecycleNode's state services, the type description
        # service): wrapped once the base node exists; every later entity is wrapped as it is created
        for service in self.services:
            if not isinstance(service.callback, GuardedCallback):
                service.callback = self._guard(service.callback, f'service {service.srv_name}', is_service=True)

    def create_subscription(self, msg_type, topic, callback, qos_profile, **kwargs):
        guarded = self._guard(callback, f'subscription {topic}')
        return super().create_subscription(msg_type, topic, guarded, qos_profile, **kwargs)

    def create_timer(self, timer_period_sec, callback, *args, **kwargs):
        guarded = self._guard(callback, f'timer {getattr(callback, "__name__", "callback")}')
        return super().create_timer(timer_period_sec, guarded, *args, **kwargs)

    def create_service(self, srv_type, srv_name, callback, **kwargs):
        guarded = self._guard(callback, f'service {srv_name}', is_service=True)
        return super().create_service(srv_type, srv_name, guarded, **kwargs)

    @property
    def callback_faults(self) -> Counter:
        """Faults contained so far, per callback name."""
        faults = self.__dict__.get('_guard_faults')
        if faults is None:
            faults = self.__dict__['_guard_faults'] = Counter()
        return faults

    def on_callback_fault(self, where: str, exc: Exception) -> None:
        """The node's safe reaction to a contained fault (override; the default does nothing more than log)."""

    # ------------------------------------------------------------------ internals
    def _guard(self, callback, name: str, is_service: bool = False) -> GuardedCallback:
        return GuardedCallback(callback, name, self._contain, is_service)

    def _contain(self, where: str, exc: Exception, args: tuple) -> None:
        if self._shutting_down():
            raise exc  # the run ends (run_nodes treats a shutdown under a callback like the shutdown itself)
        self.callback_faults[where] += 1
        self._log_fault(where, exc)
        try:
            self.on_callback_fault(where, exc)
        except Exception as inner:  # the safe reaction itself failed: say so, and keep the node alive
            self._log_fault(f'{where} (safe reaction)', inner)

    def _shutting_down(self) -> bool:
        context = getattr(self, 'context', None)
        try:
            return context is not None and not context.ok()
        except Exception:  # a context in teardown
            return True

    def _log_fault(self, where: str, exc: Exception) -> None:
        last = self.__dict__.setdefault('_guard_logged', {})
        key = (where, type(exc))
        now = time.monotonic()
        if now - last.get(key, -LOG_PERIOD_S) < LOG_PERIOD_S:
            return
        last[key] = now
        text = f'{where}: contained {type(exc).__name__}: {str(exc)[:300]} (at {_origin(exc)}); node keeps running'
        count = self.callback_faults[where]
        if count > 1:
            text += f' ({count} faults of this callback so far)'
        try:
            self.get_logger().error(text)
        except Exception:  # logging itself failed (node in teardown): the Python log still has it
            _log.error('%s', text)
