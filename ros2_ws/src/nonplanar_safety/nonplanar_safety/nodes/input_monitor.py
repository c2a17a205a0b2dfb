"""Input monitoring of the nodes: the latest valid sample of an input topic, its age, staleness and rejections."""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from typing import Any

__all__ = ['InputMonitor']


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
