"""Plausibility of decoded inputs beyond what the topic contract's codecs check: the frames a node is configured
for, and physical bounds that depend on the vehicle. Each check returns its input or raises ``ValueError``, which
an :class:`~.input_monitor.InputMonitor` counts as a rejected message (the node then behaves as for an invalid one)."""

from __future__ import annotations

from nonplanar_msgs_py import BrakePedal

from ..road.surface import GRAVITY

__all__ = ['MAX_PEDAL_G', 'check_frame', 'plausible_pedal']

#: Largest driver brake force B a node accepts [m g]: the highest adherence a node allows (mu = 3) times the
#: weight. A larger one is a sensor or message fault (e.g. -3.4e16 N), not a driver's request.
MAX_PEDAL_G = 3.0


def check_frame(what: str, field: str, got: str, expected: str) -> None:
    """Raise ValueError unless the frame ``got`` of ``what`` (its ``field``) is ``expected`` (no transform)."""
    if got != expected:
        raise ValueError(
            f'{what} {field} is {got!r}, expected {expected!r} (no transform is configured: message rejected)'
        )


def plausible_pedal(pedal: BrakePedal, mass: float) -> BrakePedal:
    """``pedal`` if its force is within :data:`MAX_PEDAL_G` times the weight of a vehicle of ``mass`` [kg]."""
    bound = MAX_PEDAL_G * mass * GRAVITY
    if not pedal.force >= -bound:
        raise ValueError(
            f'BrakePedal.force: {pedal.force:.4g} N is beyond {-bound:.0f} N ({MAX_PEDAL_G:g} m g, more than any '
            'tire transmits): implausible, sample rejected'
        )
    return pedal
