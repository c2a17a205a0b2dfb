"""The road surface in the followed lane's frame: lateral coordinate from the lane centre, station shifted.

:class:`LaneFrame` re-parametrizes a :class:`~.road.Road` ``x(s, y)`` as

    ``x'(u, eta) = x(u - s_offset, y_c(u - s_offset) + eta)``

with ``y_c(s)`` the followed lane's centre (``Road.lane_center_y``). So ``eta = 0`` is the lane centre, which is
what a consumer of the road patch follows (the planner's stages lie at the patch's y = 0), and ``u`` is the road's
station plus a constant: a map follower that rebuilds its route road as the vehicle drives on gives the same road
the same ``u`` in every rebuild (:mod:`~.map_follower`). The partials are the chain rule of the road's analytic
ones (``c = y_c'``, ``c2 = y_c''``)::

    x'_u   = x_s + c x_y                      x'_eta     = x_y
    x'_uu  = x_ss + 2 c x_sy + c^2 x_yy + c2 x_y
    x'_ueta = x_sy + c x_yy                   x'_etaeta = x_yy

``y_c`` is a piecewise cubic that is C1 where the importer joined or blended lane records (LANE_STEP_BLEND), so
x'_uu may jump where y_c'' does: the same kind of breakpoint as a plan-view element joint.

``half_width`` is the |eta| that stays inside the road's surface ``[road.y_min, road.y_max]`` (about the
reference line) at every station: ``min(y_max - max y_c, min y_c - y_min)``. It bounds the localizer and the
patch.
"""

from __future__ import annotations

import numpy as np

from .errors import RoadError
from .profiles import record_range
from .road import Road
from .surface import Surface, SurfacePartials

__all__ = ['LaneFrame']


class LaneFrame(Surface):
    """``road`` about its followed lane's centre, with station ``u = s + s_offset`` [m] (module docstring).

    Attributes:
        road: the road.
        s_offset: station shift [m].
        s_min, s_max: the road's station range shifted by ``s_offset`` [m].
        half_width: largest |eta| inside the road's surface ``[road.y_min, road.y_max]`` at every station [m]
            (> 0, else RoadError).
        lane_reach: max |y_c(s)| over the road [m].
    """

    def __init__(self, road: Road, s_offset: float = 0.0):
        if not np.isfinite(s_offset):
            raise RoadError(f'LaneFrame.s_offset: expected a finite number, got {s_offset!r}')
        self.road = road
        self.s_offset = float(s_offset)
        self.s_min = road.s_min + self.s_offset
        self.s_max = road.s_max + self.s_offset
        prof = road.lane_center_profile
        if prof is None:
            lo = hi = float(road.lane_offset)
        else:
            lo, hi = record_range(prof, road.s_min, road.s_max)
        self.lane_reach = max(abs(lo), abs(hi))
        self.half_width = min(float(road.y_max) - hi, lo - float(road.y_min))
        if not self.half_width > 0.0:
            raise RoadError(
                f'road {road.name!r}: the followed lane (centre y in [{lo:.3f}, {hi:.3f}] m) is not inside the '
                f'surface (y in [{road.y_min:g}, {road.y_max:g}] m)'
            )
        self.name = road.name

    def road_s(self, u) -> np.ndarray:
        """The road's own station [m] of station ``u``."""
        return np.asarray(u, float) - self.s_offset

    def lane_center(self, s) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(y_c, y_c', y_c'') at the road's own stations ``s`` (any shape) [m, 1, 1/m]."""
        s = np.asarray(s, float)
        prof = self.road.lane_center_profile
        if prof is None:
            yc = np.full(s.shape, float(self.road.lane_offset))
            return yc, np.zeros(s.shape), np.zeros(s.shape)
        f, f1, f2 = prof.evaluate(s.reshape(-1))
        return f.reshape(s.shape), f1.reshape(s.shape), f2.reshape(s.shape)

    def partials(self, s, y) -> SurfacePartials:
        u, eta = np.broadcast_arrays(np.asarray(s, float), np.asarray(y, float))
        sr = u - self.s_offset
        yc, c, c2 = self.lane_center(sr)
        p = self.road.partials(sr, yc + eta)
        c_, c2_ = c[..., None], c2[..., None]
        return SurfacePartials(
            x=p.x,
            xs=p.xs + c_ * p.xy,
            xy=p.xy,
            xss=p.xss + 2.0 * c_ * p.xsy + c_ * c_ * p.xyy + c2_ * p.xy,
            xsy=p.xsy + c_ * p.xyy,
            xyy=p.xyy,
        )

    def friction(self, s_lo, s_hi, y) -> np.ndarray:
        """The road's stated adherence over stations [s_lo, s_hi] at ``y`` from the lane centre [1] (NaN: none)."""
        lo, hi, eta = np.broadcast_arrays(np.asarray(s_lo, float), np.asarray(s_hi, float), np.asarray(y, float))
        sr = lo - self.s_offset
        yc = self.lane_center(sr)[0]
        return self.road.friction(sr, hi - self.s_offset, yc + eta)

    def __repr__(self) -> str:
        return f'LaneFrame({self.road!r}, s_offset={self.s_offset})'
