"""Road patches: sample a surface ahead of a station, and rebuild a surface from the samples.

Conventions: see :mod:`nonplanar_safety.road.road`.

:func:`sample_patch` evaluates the analytic partials of any surface on a uniform grid of ``ns`` stations
``s_start + i ds`` (clipped to the road end) and ``ny`` lateral offsets ``y_j`` symmetric about 0,
returning :class:`PatchSamples` (plain float64 arrays, the payload of the PointCloud2 codec).

:class:`PatchSurface` rebuilds a :class:`~nonplanar_safety.road.surface.Surface` from the samples by
tensor-product Hermite interpolation on each cell ``[s_i, s_i+1] x [y_j, y_j+1]``:

* quintic Hermite in s (values, first and second s-derivatives at both ends),
* cubic Hermite in y (values and first y-derivatives at both ends),

i.e. ``F = sum_{a, b in cell corners} sum_{p=0..2} sum_{q=0..1} H_{a,p}(s) G_{b,q}(y) d^{p+q}x/ds^p dy^q (a, b)``.
The coefficients are the carried x, x_s, x_ss, x_y, x_sy at the nodes, plus x_ssy, which is not
carried: it is estimated by a second-order finite difference of the carried x_sy along s
(``numpy.gradient``, one-sided at the ends). That estimate only affects F between y nodes.
Properties:

* exact at nodes: F, F_s, F_ss, F_y and F_sy equal the carried samples at every node (to rounding);
  F_yy equals the carried x_yy at nodes wherever x is a cubic in y over the adjacent y cells, which
  holds for every road of :mod:`~nonplanar_safety.road.road` whose shape breakpoints are y nodes
  (x = c + y a + h(y) b with h piecewise cubic);
* C2 in s and C1 in y; the partials returned are the exact derivatives of the interpolant F itself
  (so they are consistent with its position to finite-difference tolerance);
* ``x_yy`` is carried in the samples but not needed by the interpolant (it is used by tests and as a
  check); ``x_ssy`` is the only estimated quantity.

Measured error between nodes at the defaults (ds = 1 m, dy = 0.5 m, half width 6 m): largest norm of
the difference to the road's analytic partials over all cell midpoints of the default built-in roads
and ``config/roads/mountain_s_curve.yaml`` (measured / asserted bound in ``tests/core/test_road_patch.py``):

* cells more than 2 ds from a breakpoint (element or profile record boundary) of the road:
  position 2.6e-10 / 1e-9 m, x_s 1.1e-11 / 1e-10, x_y 1.3e-7 / 1e-6, x_ss 6.2e-9 / 1e-7 1/m,
  x_sy 4.0e-8 / 1e-6 1/m, x_yy 1.6e-9 / 1e-8 1/m;
* within 2 ds of a breakpoint where the curvature is continuous (clothoid ends, bank / grade ramps,
  where only k', phi'' or z'' jump): position 2.8e-4 / 5e-4 m, x_s 5.5e-4 / 1e-3, x_y 6e-5 / 2e-4,
  x_ss 6.3e-3 / 1.5e-2 1/m, x_sy 1.2e-4 / 5e-4 1/m;
* within 2 ds of a curvature STEP (the default uturn's line -> arc joints, k: 0 -> 1/25 1/m, where
  x_s of the road itself jumps off the reference line, by k y): position 3.4e-2 / 5e-2 m (1.1e-2 m for
  |y| <= 2 m), x_s 9.6e-2 / 0.15, x_ss 0.33 / 0.5 1/m. The C2 interpolant cannot follow the step; use
  ``spiral_length > 0`` (clothoids) or a finer ds where that matters.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from .errors import RoadError
from .friction import RangeMin, check_mu_values, station_cells
from .surface import HorizontalProjection, Surface, SurfacePartials

__all__ = [
    'PATCH_ARRAYS',
    'PatchSamples',
    'PatchSurface',
    'sample_patch',
    'node_friction',
    'patch_start',
    'DEFAULT_PATCH_DS',
    'DEFAULT_PATCH_DY',
    'DEFAULT_PATCH_LENGTH',
    'DEFAULT_PATCH_HALF_WIDTH',
]

#: Default station spacing [m].
DEFAULT_PATCH_DS = 1.0
#: Default lateral spacing [m].
DEFAULT_PATCH_DY = 0.5
#: Default patch length ahead [m].
DEFAULT_PATCH_LENGTH = 100.0
#: Default lateral half width of a patch [m] when the surface has no ``half_width``.
DEFAULT_PATCH_HALF_WIDTH = 6.0

#: The surface arrays of a patch, each (ns, ny, 3) at the grid nodes: the fields of :class:`SurfacePartials`, in order.
PATCH_ARRAYS = tuple(f.name for f in dataclasses.fields(SurfacePartials))


@dataclass(frozen=True)
class PatchSamples:
    """A sampled patch: stations ``s`` (ns,), offsets ``y`` (ny,) [m], and x, xs, xy, xss, xsy, xyy each
    ``(ns, ny, 3)`` float64 [m, 1, 1, 1/m, 1/m, 1/m] at the grid nodes (s[i], y[j]).

    Validated on construction: ns, ny >= 2, strictly increasing finite s and y, finite arrays of the
    right shape (a :class:`~nonplanar_safety.road.errors.RoadError` names the offending field).
    ``mu`` ``(ns, ny)`` [1] is the lowest adherence the map states over each node's cell (the stations half way
    to its neighbours, :func:`sample_patch`), NaN where it states none; None: none stated anywhere.
    """

    s: np.ndarray
    y: np.ndarray
    x: np.ndarray
    xs: np.ndarray
    xy: np.ndarray
    xss: np.ndarray
    xsy: np.ndarray
    xyy: np.ndarray
    mu: np.ndarray | None = None

    def __post_init__(self):
        for name in ('s', 'y'):
            v = np.ascontiguousarray(getattr(self, name), dtype=np.float64)
            if v.ndim != 1 or v.size < 2:
                raise RoadError(f'PatchSamples.{name}: expected a 1-D array of at least 2 values, got shape {v.shape}')
            if not np.isfinite(v).all() or not np.all(np.diff(v) > 0.0):
                raise RoadError(f'PatchSamples.{name}: must be finite and strictly increasing')
            object.__setattr__(self, name, v)
        shape = (self.s.size, self.y.size, 3)
        for name in PATCH_ARRAYS:
            v = np.ascontiguousarray(getattr(self, name), dtype=np.float64)
            if v.shape != shape:
                raise RoadError(f'PatchSamples.{name}: expected shape {shape}, got {v.shape}')
            if not np.isfinite(v).all():
                raise RoadError(f'PatchSamples.{name}: contains NaN or infinity')
            object.__setattr__(self, name, v)
        shape = shape[:2]
        mu = np.full(shape, np.nan) if self.mu is None else np.ascontiguousarray(self.mu, dtype=np.float64)
        if mu.shape != shape:
            raise RoadError(f'PatchSamples.mu: expected shape {shape}, got {mu.shape}')
        object.__setattr__(self, 'mu', check_mu_values(mu, 'PatchSamples.mu'))


def sample_patch(
    surface: Surface,
    s_start: float,
    length: float = DEFAULT_PATCH_LENGTH,
    ds: float = DEFAULT_PATCH_DS,
    half_width: float | None = None,
    dy: float = DEFAULT_PATCH_DY,
) -> PatchSamples:
    """Sample ``surface`` on stations ``s_start + i ds <= min(s_start + length, s_max)`` (+ rounding) and
    ``ny = 2 ceil(half_width / dy) + 1`` offsets ``y_j = (j - (ny - 1)/2) dy``.

    Args:
        surface: any surface (its analytic partials are sampled).
        s_start: first station [m], inside ``[s_min, s_max)``.
        length: patch length [m] (> 0); shortened at the end of the road.
        ds, dy: spacing [m] (> 0).
        half_width: lateral half width [m]; default ``surface.half_width`` or DEFAULT_PATCH_HALF_WIDTH.

    Raises:
        RoadError: non-finite / non-positive arguments, ``s_start`` outside the road, or fewer than two
            stations left before the road end.
    """
    hw = getattr(surface, 'half_width', DEFAULT_PATCH_HALF_WIDTH) if half_width is None else half_width
    for name, v in (('length', length), ('ds', ds), ('half_width', hw), ('dy', dy)):
        if not (np.isfinite(v) and v > 0.0):
            raise RoadError(f'sample_patch.{name}: expected a positive finite number, got {v!r}')
    if not np.isfinite(s_start) or not (surface.s_min - 1e-9 <= s_start < surface.s_max):
        raise RoadError(f'sample_patch.s_start: {s_start} outside the road [{surface.s_min}, {surface.s_max})')
    end = min(s_start + length, surface.s_max)
    ns = int(np.floor((end - s_start) / ds + 1e-9)) + 1
    if ns < 2:
        raise RoadError(
            f'sample_patch.s_start: fewer than 2 stations (ds={ds}) between s_start={s_start} and the road end '
            f'{surface.s_max}'
        )
    s = s_start + ds * np.arange(ns)
    m = int(np.ceil(hw / dy - 1e-9))
    y = dy * np.arange(-m, m + 1, dtype=float)
    S, Y = np.meshgrid(s, y, indexing='ij')
    p = surface.partials(S, Y)
    return PatchSamples(s=s, y=y, mu=node_friction(surface, s, y), **{name: getattr(p, name) for name in PATCH_ARRAYS})


def node_friction(surface: Surface, s: np.ndarray, y: np.ndarray) -> np.ndarray:
    """(ns, ny) lowest stated adherence over each node's cell, the stations half way to its neighbours (a spacing
    ``ds / 2`` beyond the first and last node, within the surface) [1]; NaN where the map states none.

    With these node values :meth:`PatchSurface.friction` over any interval takes the nodes that bracket it, so
    whatever the map states anywhere on the interval is seen (the nearest node to each point is within half a
    spacing and inside the bracket): a friction step is widened by at most 1.5 spacings, never stepped over.
    """
    before = max(s[0] - 0.5 * (s[1] - s[0]), surface.s_min)
    after = min(s[-1] + 0.5 * (s[-1] - s[-2]), surface.s_max)
    lo, hi = station_cells(s, before, after)
    return surface.friction(lo[:, None], hi[:, None], y[None, :])


def patch_start(surface: Surface, s: float, ds: float) -> float:
    """The station of the surface's own grid (``s_min`` + k ``ds``) at or before ``s`` [m], kept where a patch of
    at least two stations fits. Patches cut there share their stations, so their samples (and the surface
    rebuilt from them) do not depend on where exactly they were cut, and the road's breakpoints on that grid
    are stations (see road_map_node for why that matters)."""
    k = math.floor((s - surface.s_min) / ds)
    k_max = math.floor((surface.s_max - surface.s_min) / ds) - 2
    return surface.s_min + min(max(k, 0), max(k_max, 0)) * ds


# Hermite bases on t in [0, 1] as polynomial coefficients (rows: basis function, columns: t^0..t^5).
# quintic: left value, left d/dt, left d2/dt2, right value, right d/dt, right d2/dt2
_QUINTIC = np.array(
    [
        [1, 0, 0, -10, 15, -6],
        [0, 1, 0, -6, 8, -3],
        [0, 0, 0.5, -1.5, 1.5, -0.5],
        [0, 0, 0, 10, -15, 6],
        [0, 0, 0, -4, 7, -3],
        [0, 0, 0, 0.5, -1, 0.5],
    ],
    float,
)
# cubic: left value, left d/dt, right value, right d/dt (padded to degree 5)
_CUBIC = np.array([[1, 0, -3, 2, 0, 0], [0, 1, -2, 1, 0, 0], [0, 0, 3, -2, 0, 0], [0, 0, -1, 1, 0, 0]], float)
_POW = np.arange(6)


def _derivative_tables(coef: np.ndarray) -> np.ndarray:
    """Coefficients (in t^0..t^5) of the 0th, 1st and 2nd t-derivatives of each basis polynomial: (3, n, 6)."""
    out = [coef]
    for _ in range(2):
        c = out[-1]
        out.append(np.concatenate([c[:, 1:] * _POW[1:], np.zeros((c.shape[0], 1))], 1))
    return np.stack(out)


_QUINTIC_D = _derivative_tables(_QUINTIC)
_CUBIC_D = _derivative_tables(_CUBIC)
# derivative orders (in s, in y) of the outputs x, xs, xy, xss, xsy, xyy
_OUT_S = np.array([0, 1, 0, 2, 1, 0])
_OUT_Y = np.array([0, 0, 1, 0, 1, 2])
_ORDERS = (0, 1, 2)


class PatchSurface(Surface):
    """A surface rebuilt from :class:`PatchSamples` (interpolation described in the module docstring).

    ``s_min``/``s_max`` are the first/last station; ``half_width`` the smaller |y| of the end offsets.
    Queries outside the patch raise :class:`~nonplanar_safety.road.errors.RoadError`.
    """

    def __init__(self, samples: PatchSamples):
        self.samples = samples
        s, y = samples.s, samples.y
        self.s_min = float(s[0])
        self.s_max = float(s[-1])
        self.y_min = float(y[0])
        self.y_max = float(y[-1])
        self.half_width = float(min(-y[0], y[-1])) if y[0] < 0.0 < y[-1] else 0.0
        xssy = np.gradient(samples.xsy, s, axis=0, edge_order=2 if s.size > 2 else 1)
        # coefficient table C[i, j, p, q, k]: p = s-derivative order (0..2), q = y-derivative order (0..1)
        C = np.empty((s.size, y.size, 3, 2, 3))  # [i, j, p, q, xyz]
        C[:, :, 0, 0] = samples.x
        C[:, :, 1, 0] = samples.xs
        C[:, :, 2, 0] = samples.xss
        C[:, :, 0, 1] = samples.xy
        C[:, :, 1, 1] = samples.xsy
        C[:, :, 2, 1] = xssy
        self._C = C
        self._hs = np.diff(s)
        self._hy = np.diff(y)
        self._friction = RangeMin(samples.mu) if np.isfinite(samples.mu).any() else None

    def friction(self, s_lo, s_hi, y) -> np.ndarray:
        """Lowest adherence of the nodes that bracket [s_lo, s_hi] in s and ``y`` in y [1] (:func:`node_friction`);
        NaN where none of them states one. Coordinates outside the patch are clipped to it."""
        lo, hi, y = np.broadcast_arrays(np.asarray(s_lo, float), np.asarray(s_hi, float), np.asarray(y, float))
        if not (np.isfinite(lo).all() and np.isfinite(hi).all() and np.isfinite(y).all()):
            raise RoadError('PatchSurface.friction: non-finite coordinates')
        if self._friction is None:
            return np.full(lo.shape, np.nan)
        smp = self.samples
        ns, ny = smp.s.size, smp.y.size
        i0 = np.clip(np.searchsorted(smp.s, lo, side='right') - 1, 0, ns - 1)
        i1 = np.clip(np.searchsorted(smp.s, hi, side='left'), 0, ns - 1)
        i0 = np.minimum(i0, i1)
        j0 = np.clip(np.searchsorted(smp.y, y, side='right') - 1, 0, ny - 1)
        j1 = np.clip(np.searchsorted(smp.y, y, side='left'), 0, ny - 1)
        rows = self._friction.query(i0.reshape(-1), i1.reshape(-1))  # (n, ny)
        k = np.arange(rows.shape[0])
        both = np.stack([rows[k, j0.reshape(-1)], rows[k, j1.reshape(-1)]])
        with np.errstate(invalid='ignore'):
            out = np.fmin(both[0], both[1])
        return out.reshape(lo.shape)

    def planar(self) -> HorizontalProjection:
        """The planar road model of this patch (see :class:`~nonplanar_safety.road.surface.HorizontalProjection`)."""
        return HorizontalProjection(self)

    def partials(self, s, y) -> SurfacePartials:
        """Interpolated x and its exact partials (of the interpolant), arrays ``S + (3,)``."""
        s = np.asarray(s, float)
        y = np.asarray(y, float)
        if s.shape != y.shape:
            s, y = np.broadcast_arrays(s, y)
        shape = s.shape
        s1, y1 = s.reshape(-1), y.reshape(-1)
        tol = 1e-9
        if not (np.isfinite(s1).all() and np.isfinite(y1).all()):
            raise RoadError('PatchSurface.partials: non-finite coordinates')
        if s1.size and (s1.min() < self.s_min - tol or s1.max() > self.s_max + tol):
            raise RoadError(
                f'PatchSurface.partials: s in [{s1.min():.3f}, {s1.max():.3f}] outside the patch '
                f'[{self.s_min:.3f}, {self.s_max:.3f}]'
            )
        if y1.size and (y1.min() < self.y_min - tol or y1.max() > self.y_max + tol):
            raise RoadError(
                f'PatchSurface.partials: y in [{y1.min():.3f}, {y1.max():.3f}] outside the patch '
                f'[{self.y_min:.3f}, {self.y_max:.3f}]'
            )
        smp = self.samples
        i = np.clip(np.searchsorted(smp.s, s1, side='right') - 1, 0, smp.s.size - 2)
        j = np.clip(np.searchsorted(smp.y, y1, side='right') - 1, 0, smp.y.size - 2)
        hs, hy = self._hs[i], self._hy[j]
        ts = (s1 - smp.s[i]) / hs
        ty = (y1 - smp.y[j]) / hy
        # basis values: Hs[order] (N, 2 corners a, 3 data orders p), Gy[order] (N, 2 corners b, 2 data orders q);
        # the data are s- (y-) derivatives, so basis function p is scaled by h^p, and d/ds = (1/h) d/dt
        Ts = ts[:, None] ** _POW
        Ty = ty[:, None] ** _POW
        scale_p = np.stack([np.ones_like(hs), hs, hs * hs], -1)[:, None, :]
        scale_q = np.stack([np.ones_like(hy), hy], -1)[:, None, :]
        Hs = np.stack([(Ts @ _QUINTIC_D[o].T).reshape(-1, 2, 3) * scale_p / hs[:, None, None] ** o for o in _ORDERS], 1)
        Gy = np.stack([(Ty @ _CUBIC_D[o].T).reshape(-1, 2, 2) * scale_q / hy[:, None, None] ** o for o in _ORDERS], 1)
        # weights of the 24 corner data for the 6 outputs (x, xs, xy, xss, xsy, xyy): (N, 6, 24)
        A = Hs[:, _OUT_S]  # (N, 6, 2, 3)
        B = Gy[:, _OUT_Y]  # (N, 6, 2, 2)
        W = (A[:, :, :, None, :, None] * B[:, :, None, :, None, :]).reshape(-1, 6, 24)
        # corner data (N, 24, 3) ordered (a, b, p, q)
        C = self._C
        Cg = np.stack([C[i, j], C[i, j + 1], C[i + 1, j], C[i + 1, j + 1]], 1).reshape(-1, 24, 3)
        v = np.matmul(W, Cg)  # (N, 6, 3)
        v = np.moveaxis(v, 1, 0).reshape((6,) + shape + (3,))
        return SurfacePartials(x=v[0], xs=v[1], xy=v[2], xss=v[3], xsy=v[4], xyy=v[5])
