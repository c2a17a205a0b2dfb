"""Exceptions of the road library (see :mod:`nonplanar_safety.road.road` for the conventions)."""

from __future__ import annotations

__all__ = ['RoadError', 'OffRoadError']


class RoadError(ValueError):
    """A road definition or a road query is invalid; the message names the offending field.

    Raised for malformed road files (``planView[2].curvature: expected a number``),
    unknown built-in roads or parameters, and invalid queries (NaN coordinates,
    patches outside the road).
    """


class OffRoadError(RoadError):
    """A world position does not lie on the road: ``|y|`` beyond the road half-width,
    ``s`` outside ``[s_min, s_max]``, too far from the surface, or no foot point found."""
