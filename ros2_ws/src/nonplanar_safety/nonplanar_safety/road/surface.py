"""Parametric road surfaces x(s, y) and the differential geometry derived from them.

This module is the one place where the geometry of the nonplanar road model
(Fork, Tseng, Borrelli, "Models for ground vehicle control on nonplanar
surfaces", VSD 2023; summarised in ``../shared/paper``) is derived from the
partial derivatives of a surface. Every consumer (operating limits, EBD,
simulator, road-map node) calls :func:`geometry` and never recomputes normals,
fundamental forms or Jacobians itself.

Conventions (all SI):

* World frame: ``map``, ENU, z up, gravity ``(0, 0, -g)``.
* ``s`` [m] is the arc-length-like coordinate along the reference line,
  ``y`` [m] the lateral coordinate, positive to the left looking along +s.
* The unit normal is ``e_n = (x_s x x_y) / |x_s x x_y|``; with ``y`` to the
  left this points up (away from the ground) on any drivable road.
* ``theta_s`` [rad] is the heading of the body x axis relative to the
  direction of ``x_s``, positive counter-clockwise about ``e_n``.
* Body frame (ISO 8855): ``e1`` forward, ``e2`` left, ``e3 = e_n`` up.
* ``n`` [m] is the offset of the point of interest (usually the centre of mass)
  along ``e_n``.

Shapes: ``s`` and ``y`` are broadcast together to a shape ``S``; vectors have
shape ``S + (3,)``, 2x2 forms ``S + (2, 2)``.
"""

from __future__ import annotations

import abc
import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    'GRAVITY',
    'SurfacePartials',
    'SurfaceGeometry',
    'Surface',
    'PlaneSurface',
    'HorizontalProjection',
    'geometry',
    'PointGeometry',
    'cross3',
    'dot3',
    'geometry_from_partials',
    'point_geometry',
    'surface_partials',
    'rotation_2d',
]

#: Standard gravity [m/s^2].
GRAVITY = 9.80665


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum('...i,...i->...', a, b)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b over the last axis (same arithmetic as np.cross, without its per-call overhead of ~10 us)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def rotation_2d(angle: np.ndarray) -> np.ndarray:
    """Rotation matrices R(angle) = [[c, -s], [s, c]], shape ``angle.shape + (2, 2)``."""
    c, s = np.cos(angle), np.sin(angle)
    return np.stack([np.stack([c, -s], axis=-1), np.stack([s, c], axis=-1)], axis=-2)


@dataclass(frozen=True)
class SurfacePartials:
    """Position and analytic partial derivatives of x(s, y); each array ``S + (3,)`` [m, 1, 1/m]."""

    x: np.ndarray
    xs: np.ndarray
    xy: np.ndarray
    xss: np.ndarray
    xsy: np.ndarray
    xyy: np.ndarray


class Surface(abc.ABC):
    """A parametric road surface. Subclasses provide :meth:`partials` analytically."""

    #: Valid range of ``s`` [m].
    s_min: float = -np.inf
    s_max: float = np.inf

    @abc.abstractmethod
    def partials(self, s: np.ndarray, y: np.ndarray) -> SurfacePartials:
        """Return x and its first and second partials at broadcast ``(s, y)``."""

    def position(self, s, y) -> np.ndarray:
        """x(s, y), shape ``S + (3,)`` [m]."""
        return self.partials(s, y).x

    def geometry(self, s, y) -> SurfaceGeometry:
        """Derived geometry at ``(s, y)``; see :func:`geometry`."""
        return geometry(self.partials(np.asarray(s, float), np.asarray(y, float)))

    def friction(self, s_lo, s_hi, y) -> np.ndarray:
        """The lowest adherence the map states over stations [s_lo, s_hi] at offset y (arrays of one shape) [1];
        NaN where it states none (:mod:`~nonplanar_safety.road.friction`). A bare surface states none."""
        s_lo, _, _ = np.broadcast_arrays(np.asarray(s_lo, float), np.asarray(s_hi, float), np.asarray(y, float))
        return np.full(s_lo.shape, np.nan)


@dataclass(frozen=True)
class SurfaceGeometry:
    """Geometry derived once from :class:`SurfacePartials` (see module docstring for shapes).

    Attributes:
        p: the partials it was derived from.
        normal: unit normal e_n, ``S + (3,)``.
        es: unit tangent along x_s, ``S + (3,)``.
        ep: unit tangent e_n x e_s (perpendicular to x_s, to the left), ``S + (3,)``.
        first_form: I = [[xs.xs, xs.xy], [xy.xs, xy.xy]], ``S + (2, 2)`` [1].
        second_form: II = [[xss.n, xsy.n], [xsy.n, xyy.n]], ``S + (2, 2)`` [1/m].
        theta_p: skew angle -asin(xs.xy / (|xs| |xy|)), ``S`` [rad].
        Q: [[|xs|, 0], [-sin(theta_p)|xy|, cos(theta_p)|xy|]], ``S + (2, 2)``.
        heading_rate_s, heading_rate_y: rate at which the direction of x_s turns
            (counter-clockwise) about e_n per unit s and per unit y, so that
            ``theta_s_dot = w3 - heading_rate_s * s_dot - heading_rate_y * y_dot``
            [rad/m].
    """

    p: SurfacePartials
    normal: np.ndarray
    es: np.ndarray
    ep: np.ndarray
    first_form: np.ndarray
    second_form: np.ndarray
    theta_p: np.ndarray
    Q: np.ndarray
    heading_rate_s: np.ndarray
    heading_rate_y: np.ndarray

    def J(self, theta_s) -> np.ndarray:
        """Jacobian J = [[xs.e1, xs.e2], [xy.e1, xy.e2]] = Q R(theta_s), ``S + (2, 2)``."""
        return self.Q @ rotation_2d(np.asarray(theta_s, float))

    def body_frame(self, theta_s) -> np.ndarray:
        """Body axes for heading ``theta_s``: columns e1, e2, e3 in world coordinates, ``S + (3, 3)``.

        The matrix maps body-frame components to world components (R^{gb}).
        """
        th = np.asarray(theta_s, float)[..., None]
        e1 = np.cos(th) * self.es + np.sin(th) * self.ep
        e2 = _cross(self.normal, e1)
        return np.stack([e1, e2, self.normal], axis=-1)

    def metric(self, n) -> np.ndarray:
        """I - n II, the metric of the offset surface x + n e_n, ``S + (2, 2)``."""
        n = np.asarray(n, float)[..., None, None]
        return self.first_form - n * self.second_form

    def surface_rates(self, theta_s, n, v_body) -> np.ndarray:
        """[s_dot, y_dot] = (I - n II)^-1 J [v1, v2] (paper eq. 1a), ``S + (2,)``.

        ``v_body``: body-frame tangential velocity [v1, v2], ``S + (2,)`` [m/s].
        """
        Jv = np.einsum('...ij,...j->...i', self.J(theta_s), np.asarray(v_body, float))
        return np.linalg.solve(self.metric(n), Jv[..., None])[..., 0]

    def rotation_map(self, theta_s, n) -> np.ndarray:
        """M = J^-1 II (I - n II)^-1 J such that [-w2, w1] = M [v1, v2] (paper eq. 1b), ``S + (2, 2)``.

        The same matrix maps [v1_dot, v2_dot] to the approximation of [-w2_dot, w1_dot]
        used for the angular accelerations (paper eq. 10).
        """
        J = self.J(theta_s)
        inner = self.second_form @ np.linalg.inv(self.metric(n))
        return np.linalg.solve(J, inner @ J)


def geometry(p: SurfacePartials) -> SurfaceGeometry:
    """Derive normal, fundamental forms, skew angle, Q and heading rates from ``p``.

    The heading rates are the rates at which the direction of x_s turns about e_n,
    (x_s x x_ss).e_n / (x_s.x_s) per unit s and (x_s x x_sy).e_n / (x_s.x_s) per
    unit y (differentiate e_s = x_s/|x_s|); on a flat left curve of curvature kappa,
    heading_rate_s = +kappa. Then theta_s_dot = w3 - heading_rate_s s_dot - heading_rate_y y_dot,
    which is paper eq. (2) with the sign folded into the cross product.

    Deviation from the printed paper: eq. (2) writes the y term of theta_s_dot
    with x_yy. Differentiating e_s along y gives x_sy, so x_sy is used here. The two agree only where x_sy is parallel
    to x_s (e.g. a straight road); on a curved lane x_yy is typically zero
    while x_sy is not.
    """
    cross = _cross(p.xs, p.xy)
    normal = cross / np.linalg.norm(cross, axis=-1, keepdims=True)
    xs_norm = np.linalg.norm(p.xs, axis=-1)
    xy_norm = np.linalg.norm(p.xy, axis=-1)
    es = p.xs / xs_norm[..., None]
    ep = _cross(normal, es)

    E, F, G = _dot(p.xs, p.xs), _dot(p.xs, p.xy), _dot(p.xy, p.xy)
    L, M, N = _dot(p.xss, normal), _dot(p.xsy, normal), _dot(p.xyy, normal)
    first = np.stack([np.stack([E, F], -1), np.stack([F, G], -1)], -2)
    second = np.stack([np.stack([L, M], -1), np.stack([M, N], -1)], -2)

    sin_p = np.clip(F / (xs_norm * xy_norm), -1.0, 1.0)
    theta_p = -np.arcsin(sin_p)
    zeros = np.zeros_like(xs_norm)
    Q = np.stack(
        [
            np.stack([xs_norm, zeros], -1),
            np.stack([-np.sin(theta_p) * xy_norm, np.cos(theta_p) * xy_norm], -1),
        ],
        -2,
    )
    heading_rate_s = _dot(_cross(p.xs, p.xss), normal) / E
    heading_rate_y = _dot(_cross(p.xs, p.xsy), normal) / E
    return SurfaceGeometry(
        p=p,
        normal=normal,
        es=es,
        ep=ep,
        first_form=first,
        second_form=second,
        theta_p=theta_p,
        Q=Q,
        heading_rate_s=heading_rate_s,
        heading_rate_y=heading_rate_y,
    )


class PlaneSurface(Surface):
    """An inclined plane: x = origin + s * u + y * w, for tests and the planar road model.

    ``u`` and ``w`` need not be unit or orthogonal (a skewed parameterisation is allowed).
    """

    def __init__(self, origin=(0.0, 0.0, 0.0), u=(1.0, 0.0, 0.0), w=(0.0, 1.0, 0.0)):
        self.origin = np.asarray(origin, float)
        self.u = np.asarray(u, float)
        self.w = np.asarray(w, float)
        if np.linalg.norm(np.cross(self.u, self.w)) <= 0.0:
            raise ValueError('PlaneSurface: u and w must not be parallel')

    def partials(self, s, y) -> SurfacePartials:
        s, y = np.broadcast_arrays(np.asarray(s, float), np.asarray(y, float))
        shape = s.shape + (3,)
        x = self.origin + s[..., None] * self.u + y[..., None] * self.w
        zero = np.zeros(shape)
        return SurfacePartials(
            x=x,
            xs=np.broadcast_to(self.u, shape).copy(),
            xy=np.broadcast_to(self.w, shape).copy(),
            xss=zero,
            xsy=zero.copy(),
            xyy=zero.copy(),
        )


class HorizontalProjection(Surface):
    """The planar road model of any surface: its horizontal projection (z = 0, gravity straight down).

    x_p(s, y) = P x(s, y) with P = diag(1, 1, 0); every partial is projected the same way, so the
    partials stay analytic. On the reference line (y = 0) this is exactly the road's plan view
    (OpenDRIVE's s is the plan-view arc length), so plan-view curvature and heading are kept while
    elevation, bank and cross-section shape are dropped: the paper's planar comparison. Off the
    reference line the lateral coordinate is foreshortened by cos(bank) (a 4 % difference at a 30 %
    cross slope), unlike ``Road.planar()``, which re-lays y flat; the two agree at y = 0.
    Used for surfaces that only exist as samples (a received road patch).
    """

    _P = np.array([1.0, 1.0, 0.0])

    def __init__(self, surface: Surface):
        self.surface = surface
        self.s_min = surface.s_min
        self.s_max = surface.s_max
        if hasattr(surface, 'half_width'):
            self.half_width = surface.half_width

    def friction(self, s_lo, s_hi, y) -> np.ndarray:
        """The projected surface's adherence: laying a road flat changes its geometry, not its tires' grip."""
        return self.surface.friction(s_lo, s_hi, y)

    def partials(self, s, y) -> SurfacePartials:
        p = self.surface.partials(s, y)
        P = self._P
        return SurfacePartials(x=p.x * P, xs=p.xs * P, xy=p.xy * P, xss=p.xss * P, xsy=p.xsy * P, xyy=p.xyy * P)


@dataclass(frozen=True)
class PointGeometry:
    """Geometry at one surface point, plain floats (see ``surface.SurfaceGeometry`` for meanings).

    x, normal, es, ep: 3-tuples; E, F, G and L, M, N: first/second fundamental form entries;
    qa, qb, qc: Q = [[qa, 0], [qb, qc]]; heading_rate_s, heading_rate_y [rad/m].
    """

    x: tuple
    normal: tuple
    es: tuple
    ep: tuple
    E: float
    F: float
    G: float
    L: float
    M: float
    N: float
    qa: float
    qb: float
    qc: float
    heading_rate_s: float
    heading_rate_y: float


def cross3(a, b):
    """a x b for 3-sequences of floats (a tuple); numpy's cross costs ~10 us a call for one pair."""
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def dot3(a, b):
    """a . b for 3-sequences of floats."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def geometry_from_partials(x, xs, xy, xss, xsy, xyy) -> PointGeometry:
    """:func:`geometry` at one point, in plain floats (3-sequences in, tuples out).

    The same formulas as :func:`geometry` (Q: qb = -sin(theta_p)|x_y| = F/|x_s|,
    qc = cos(theta_p)|x_y| = sqrt(G - F^2/E)), without numpy's per-call overhead: the simulator
    evaluates it at 1 kHz, where one vectorised call for a single point costs ~0.2 ms.
    tests/sim/test_sim_geometry.py checks it against :func:`geometry`.
    """
    c = cross3(xs, xy)
    inv = 1.0 / math.sqrt(dot3(c, c))
    nrm = (c[0] * inv, c[1] * inv, c[2] * inv)
    E, F, G = dot3(xs, xs), dot3(xs, xy), dot3(xy, xy)
    qa = math.sqrt(E)
    es = (xs[0] / qa, xs[1] / qa, xs[2] / qa)
    return PointGeometry(
        x=tuple(x),
        normal=nrm,
        es=es,
        ep=cross3(nrm, es),
        E=E,
        F=F,
        G=G,
        L=dot3(xss, nrm),
        M=dot3(xsy, nrm),
        N=dot3(xyy, nrm),
        qa=qa,
        qb=F / qa,
        qc=math.sqrt(max(G - F * F / E, 0.0)),
        heading_rate_s=dot3(cross3(xs, xss), nrm) / E,
        heading_rate_y=dot3(cross3(xs, xsy), nrm) / E,
    )


def surface_partials(surface: Surface, s: float, y: float) -> tuple:
    """(x, xs, xy, xss, xsy, xyy) of ``surface`` at one point (s, y), each a list of 3 floats."""
    p = surface.partials(np.float64(s), np.float64(y))
    return tuple(np.reshape(a, 3).tolist() for a in (p.x, p.xs, p.xy, p.xss, p.xsy, p.xyy))


def point_geometry(surface: Surface, s: float, y: float) -> PointGeometry:
    """Exact geometry at one point (s, y) of ``surface``, as plain floats (:func:`geometry_from_partials`)."""
    return geometry_from_partials(*surface_partials(surface, s, y))
