"""Localization on a road surface: world pose -> surface pose (s, y, theta_s, n).

Conventions: see :mod:`nonplanar_safety.road.road`. The world point ``p`` (e.g. the centre of mass) is
written ``p = x(s, y) + n e_n(s, y)``: ``(s, y)`` is the foot point of ``p`` on the surface and ``n`` the
signed normal offset (positive above the road). ``theta_s`` is the heading of the body x axis relative
to ``x_s``, counter-clockwise about ``e_n``; the body x axis is projected onto the tangent plane first,
so small suspension pitch / roll of the body does not bias it.

Method: Newton's method on the foot-point conditions ``F = [(x - p).x_s, (x - p).x_y] = 0`` with the exact
Jacobian ``H = I + [[(x-p).x_ss, (x-p).x_sy], [(x-p).x_sy, (x-p).x_yy]]`` (= ``I - n II`` at the
solution), falling back to the Gauss-Newton matrix ``I`` where ``H`` is not positive definite, with the
step limited to ``max_step``. It is warm-started from the previous estimate (plus the last change, a
constant-velocity prediction); when there is none, when it
does not converge, or when it converges off the road, a global initialisation searches the reference
line (y = 0) on a coarse grid of s (``coarse_ds``) for the nearest local minima of the 3-D distance and
runs Newton from each.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import OffRoadError, RoadError
from .surface import Surface, dot3, point_geometry

__all__ = ['SurfacePose', 'Localizer', 'MAX_SEARCH_POINTS']

#: Largest global search grid (stations along the reference line): 200 km of road at 1 m, so that the work and
#: memory of building a Localizer are bounded whatever surface it is given.
MAX_SEARCH_POINTS = 200_001


@dataclass(frozen=True)
class SurfacePose:
    """Pose on the surface: s [m], y [m] (left positive), theta_s [rad] (CCW from x_s), n [m] (along e_n)."""

    s: float
    y: float
    theta_s: float
    n: float


class Localizer:
    """Warm-started foot-point localizer on a :class:`~nonplanar_safety.road.surface.Surface`.

    Args:
        surface: the road (any Surface with finite ``s_min``, ``s_max``).
        half_width: |y| limit [m]; default ``surface.half_width``, and then the surface's own lateral extent
            ``[surface.y_min, surface.y_max]`` where it has one (:class:`~.road.Road`).
        coarse_ds: station spacing [m] of the global search grid (must resolve the road's curvature:
            spacing well below the smallest radius).
        max_offset: largest accepted |n| [m]; a point further from the surface is off the road.
        tol: target accuracy [m]: Newton stops after a step below ``tol``, or after a full-Newton step below
            ``sqrt(tol)`` (quadratic convergence: the remaining error is O(step^2)).
        max_iterations: Newton iterations per start.
        max_step: largest Newton step in s and y [m].
        n_candidates: number of local minima of the coarse search tried.

    Attributes ``iterations`` and ``used_global`` report on the last :meth:`update`.
    """

    def __init__(
        self,
        surface: Surface,
        half_width: float | None = None,
        coarse_ds: float = 1.0,
        max_offset: float = 5.0,
        tol: float = 1e-10,
        max_iterations: int = 30,
        max_step: float = 5.0,
        n_candidates: int = 3,
    ):
        if not (np.isfinite(surface.s_min) and np.isfinite(surface.s_max)):
            raise RoadError('Localizer: surface must have a finite s range')
        hw = getattr(surface, 'half_width', None) if half_width is None else half_width
        if hw is None or not hw > 0.0:
            raise RoadError(f'Localizer.half_width: expected a positive number, got {hw!r}')
        if not coarse_ds > 0.0:
            raise RoadError(f'Localizer.coarse_ds: must be > 0, got {coarse_ds}')
        self.surface = surface
        self.half_width = float(hw)
        #: [m] the accepted y range
        self.y_lo, self.y_hi = -self.half_width, self.half_width
        if half_width is None and hasattr(surface, 'y_min') and hasattr(surface, 'y_max'):
            self.y_lo, self.y_hi = float(surface.y_min), float(surface.y_max)
        self.max_offset = float(max_offset)
        self.tol = float(tol)
        self.max_iterations = int(max_iterations)
        self.max_step = float(max_step)
        self.n_candidates = int(n_candidates)
        span = surface.s_max - surface.s_min
        if not (np.isfinite(span) and span / coarse_ds <= MAX_SEARCH_POINTS - 1):
            raise RoadError(
                f'Localizer: s range {span:.3g} m needs more than {MAX_SEARCH_POINTS} search stations at '
                f'coarse_ds = {coarse_ds} m (the global search is bounded; use a coarser grid or a shorter surface)'
            )
        n = max(2, int(np.ceil(span / coarse_ds)) + 1)
        self._grid_s = np.linspace(surface.s_min, surface.s_max, n)
        self._grid_x = surface.position(self._grid_s, np.zeros(n))
        self._prev: tuple[float, float] | None = None
        self._prev_delta = (0.0, 0.0)
        self.iterations = 0
        self.used_global = False

    def reset(self) -> None:
        """Forget the previous estimate (the next update uses the global search)."""
        self._prev = None
        self._prev_delta = (0.0, 0.0)

    def warm_start(self, s: float, y: float) -> None:
        """Start the next update's Newton iteration from (s, y) [m], e.g. the last pose found on another surface
        with the same (s, y) coordinates (the next road patch); if it does not converge there, the global
        search runs as without a previous estimate."""
        if not (np.isfinite(s) and np.isfinite(y)):
            raise RoadError(f'Localizer.warm_start: (s, y) must be finite, got ({s!r}, {y!r})')
        self._prev = (float(s), float(y))
        self._prev_delta = (0.0, 0.0)

    # ------------------------------------------------------------------ core Newton
    def _newton(self, p: np.ndarray, s: float, y: float) -> tuple[float, float, bool, int]:
        """Foot point from (s, y); returns (s, y, converged, iterations)."""
        surf = self.surface
        lo = surf.s_min - 2.0 * self.max_step
        hi = surf.s_max + 2.0 * self.max_step
        for it in range(1, self.max_iterations + 1):
            try:
                q = surf.partials(np.array([s]), np.array([y]))
            except RoadError:  # left the domain of a bounded surface (e.g. a PatchSurface)
                return s, y, False, it
            d = q.x[0] - p
            xs, xy = q.xs[0], q.xy[0]
            g0, g1 = d @ xs, d @ xy
            E, F, G = xs @ xs, xs @ xy, xy @ xy
            a, b, c = E + d @ q.xss[0], F + d @ q.xsy[0], G + d @ q.xyy[0]
            det = a * c - b * b
            full_newton = a > 0.0 and det > 1e-12 * E * G
            if not full_newton:
                a, b, c = E, F, G
                det = a * c - b * b
            ds = -(c * g0 - b * g1) / det
            dy = -(a * g1 - b * g0) / det
            m = max(abs(ds), abs(dy))
            if m > self.max_step:
                ds, dy = ds * self.max_step / m, dy * self.max_step / m
            s, y = s + ds, y + dy
            if not (np.isfinite(s) and np.isfinite(y)) or s < lo or s > hi or abs(y) > 4.0 * self.half_width:
                return s, y, False, it
            # converged: step below tol, or a full Newton step below sqrt(tol) (quadratic convergence leaves
            # an error O(step^2) <= tol after applying it)
            if m < self.tol or (full_newton and m * m < self.tol):
                return s, y, True, it
        return s, y, False, self.max_iterations

    def _on_road(self, s: float, y: float, n: float) -> bool:
        eps = 1e-9
        return (
            self.surface.s_min - eps <= s <= self.surface.s_max + eps
            and self.y_lo - eps <= y <= self.y_hi + eps
            and abs(n) <= self.max_offset
        )

    def _global(self, p: np.ndarray):
        d2 = np.sum((self._grid_x - p) ** 2, axis=-1)
        # local minima of the distance along the grid (ends included), nearest first
        left = np.r_[np.inf, d2[:-1]]
        right = np.r_[d2[1:], np.inf]
        idx = np.flatnonzero((d2 <= left) & (d2 <= right))
        idx = idx[np.argsort(d2[idx])][: self.n_candidates]
        best = None
        total = 0
        for i in idx:
            s0 = float(self._grid_s[i])
            q = self.surface.partials(np.array([s0]), np.array([0.0]))  # on the grid: inside the domain
            xy = q.xy[0]
            y0 = float(np.clip((p - q.x[0]) @ xy / (xy @ xy), self.y_lo, self.y_hi))
            s, y, ok, it = self._newton(p, s0, y0)
            total += it
            if not ok:
                continue
            n, g = self._offset(p, s, y)
            cand = (not self._on_road(s, y, n), abs(n), s, y, n, g)
            if best is None or cand[:4] < best[:4]:
                best = cand
        return best, total

    def _offset(self, p, s, y):
        """(n, geometry) of p at the surface point (s, y); n = inf if (s, y) is outside a bounded surface.

        The geometry is :func:`~.surface.point_geometry` (plain floats, the formulas of
        :func:`~.surface.geometry`, checked against it in tests): for one point, numpy's per-call overhead made
        the vectorised form most of the cost of an update.
        """
        try:
            g = point_geometry(self.surface, s, y)
        except RoadError:
            return np.inf, None
        return dot3((p[0] - g.x[0], p[1] - g.x[1], p[2] - g.x[2]), g.normal), g

    # ------------------------------------------------------------------ public
    def update(self, position_world, R_world_body) -> SurfacePose:
        """Localize a body: ``position_world`` (3,) [m] in map, ``R_world_body`` (3, 3) (columns = body axes).

        Raises:
            RoadError: non-finite or wrongly shaped input.
            OffRoadError: the foot point is off the road (|y| > half_width, s outside [s_min, s_max],
                |n| > max_offset) or no foot point was found.
        """
        p = np.asarray(position_world, float)
        R = np.asarray(R_world_body, float)
        if p.shape != (3,) or not np.isfinite(p).all():
            raise RoadError(f'Localizer.update: position_world must be 3 finite numbers, got {p!r}')
        if R.shape != (3, 3) or not np.isfinite(R).all():
            raise RoadError('Localizer.update: R_world_body must be a finite 3x3 matrix')
        self.used_global = False
        result = None
        its = 0
        if self._prev is not None:
            # constant-velocity prediction from the last two estimates (odometry arrives at a steady rate)
            s0, y0 = self._prev
            ds, dy = self._prev_delta
            s, y, ok, its = self._newton(p, s0 + ds, y0 + dy)
            if ok:
                n, g = self._offset(p, s, y)
                if self._on_road(s, y, n):
                    result = (s, y, n, g)
        if result is None:
            self.used_global = True
            best, it2 = self._global(p)
            its += it2
            if best is None:
                self.reset()
                raise OffRoadError(f'Localizer: no foot point on the road found for position {p.tolist()}')
            off, _, s, y, n, g = best
            if off:
                self.reset()
                raise OffRoadError(
                    f'Localizer: position {p.tolist()} is off the road: s={s:.3f} (road [{self.surface.s_min:.3f}, '
                    f'{self.surface.s_max:.3f}]), y={y:.3f} ({self.y_lo:g} <= y <= {self.y_hi:g}), n={n:.3f} '
                    f'(|n| <= {self.max_offset})'
                )
            result = (s, y, n, g)
        self.iterations = its
        s, y, n, g = result
        e1 = R[:, 0].tolist()
        theta = math.atan2(dot3(e1, g.ep), dot3(e1, g.es))
        self._prev_delta = (s - self._prev[0], y - self._prev[1]) if self._prev is not None else (0.0, 0.0)
        if abs(self._prev_delta[0]) > self.max_step or abs(self._prev_delta[1]) > self.max_step:
            self._prev_delta = (0.0, 0.0)
        self._prev = (s, y)
        return SurfacePose(s=float(s), y=float(y), theta_s=theta, n=n)
