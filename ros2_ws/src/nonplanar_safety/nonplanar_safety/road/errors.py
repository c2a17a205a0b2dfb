"""Exceptions of the road library (see :mod:`nonplanar_safety.road.road` for the conventions)."""

from __future__ import annotations

from typing import Any

__all__ = ['RoadError', 'OffRoadError', 'short_repr']

#: Longest repr a message quotes whole [characters]; a longer one is cut to its first SHORT_REPR_HEAD.
SHORT_REPR_MAX = 80
SHORT_REPR_HEAD = 60


class RoadError(ValueError):
    """A road definition or a road query is invalid; the message names the offending field.

    Raised for malformed road files (``planView[2].curvature: expected a number``),
    unknown built-in roads or parameters, and invalid queries (NaN coordinates,
    patches outside the road).
    """


class OffRoadError(RoadError):
    """A world position does not lie on the road: ``|y|`` beyond the road half-width,
    ``s`` outside ``[s_min, s_max]``, too far from the surface, or no foot point found."""


def short_repr(v: Any) -> str:
    """repr of ``v`` for an error message, at most about :data:`SHORT_REPR_MAX` characters."""
    text = repr(v)
    return text if len(text) <= SHORT_REPR_MAX else f'{text[:SHORT_REPR_HEAD]}... ({len(text)} characters)'
