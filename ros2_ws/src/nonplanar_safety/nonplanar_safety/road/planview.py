"""Plan view of a road: line / arc / spiral (clothoid) / poly3 / paramPoly3 elements (OpenDRIVE ``planView``).

Sign conventions are documented in one place, ``docs/conventions.md`` (summary in :mod:`nonplanar_safety.road.road`).
In short: ``s`` [m] is the plan-view (horizontal) arc length, heading ``hdg`` [rad] is measured
counter-clockwise from the world x axis, curvature [1/m] is positive for a left turn.

Each element ``i`` starts at ``s0`` with position ``(x0, y0)`` and heading ``hdg0`` and has curvature
``k(u) = k0 + c u`` for the local arc length ``u = s - s0`` in ``[0, length]`` (``c = 0`` for line and
arc, ``c = (curvEnd - curvStart) / length`` for a spiral). Then

* heading ``psi(u) = hdg0 + k0 u + c u^2 / 2``;
* position, line/arc (exact, also for ``k0 -> 0``): chord ``u sinc(k0 u / 2)`` along ``hdg0 + k0 u / 2``;
* position, spiral (exact closed form, no ODE): completing the square,
  ``psi = phase + (c/2) w^2`` with ``w = u + k0/c``, ``phase = hdg0 - k0^2/(2c)``, and with
  ``w = sqrt(pi/|c|) t`` the integral of ``exp(i psi)`` is
  ``sqrt(pi/|c|) exp(i phase) [C(t) + i sign(c) S(t)]`` evaluated between the element's start and ``u``,
  where ``C``, ``S`` are the Fresnel integrals of :func:`scipy.special.fresnel`.

Polynomial elements (``poly3``, ``paramPoly3``): in the element's local frame (origin ``(x0, y0)``, u axis
along ``hdg0``) the curve is ``r(p) = (u(p), v(p))`` with cubics ``u = aU + bU p + cU p^2 + dU p^3`` and
``v = aV + bV p + cV p^2 + dV p^3`` over the parameter range ``[0, p_end]`` (``p_end = p_scale length``):

* ``paramPoly3`` with ``pRange="arcLength"``: ``p_end = length``;
* ``paramPoly3`` with ``pRange="normalized"``: ``p_end = 1``;
* ``poly3`` (``v = a + b u + c u^2 + d u^3``, i.e. ``u = p``, ``v`` the cubic): ``p_end = u_end``, solved once
  at construction (scipy ``quad`` + ``brentq``, :func:`poly3_parameter_scale`) so that the exact arc length
  of the curve over ``[0, u_end]`` equals ``length``.

On these elements ``s`` is the ARC LENGTH along the curve, as in esmini and CARLA: ``s - s0 = a(p) / kappa``
with ``a(p) = int_0^p |r'(q)| dq``, ``kappa = A / length`` and ``A = a(p_end)`` the curve's true arc length
over its parameter range. The element runs from ``r(0)`` at ``s0`` to ``r(p_end)`` at ``s0 + length``: it
starts and ends where the map puts it, and profiles, lane widths and the next element apply at the map's s.
Where the map's ``length`` and ``A`` disagree (on the public maps in tests/data/maps by up to 1.6 mm,
``|kappa - 1|`` up to 1.3e-5) OpenDRIVE says both that s runs along the curve and that the element ends at
``length``; here the arc length is scaled uniformly by ``1 / kappa``, as esmini does (CARLA measures s
unscaled and lets the element end off ``r(p_end)``, which would move every later element by ``A - length``,
beyond the 1 mm continuity check of the importer). The plan-view speed is then ``sigma = |d(x, y)/ds| =
kappa``, a constant per element: exactly 1 where the map is consistent (poly3 always, to the ``brentq``
tolerance), and ``d sigma/ds = 0``.

``p(s)`` inverts ``a``: ``a`` is tabulated at construction on panels of ``[0, p_end]`` by Gauss-Legendre
quadrature (:data:`GL_NODES` nodes; the panels are halved until ``GL_NODES`` and ``2 GL_NODES`` nodes agree
to ``ARC_TOL_REL length``), and at each station Newton's method on ``a(p) / kappa = s - s0`` (``a`` on the
partial panel by Gauss-Legendre again, started from linear interpolation of the table, each step kept
inside the panel) converges to ``ARC_TOL_REL length`` in s (1e-11 m on a 100 m element), vectorised over
the stations (each distinct station solved once). Heading, curvature and curvature rate are the exact ones
of the curve in s (chain rule, no finite differences) with ``dp/ds = kappa / |r'|`` and
``d2p/ds2 = -kappa^2 (r'.r'') / |r'|^4``; with ``u1, u2, u3`` (``v1, v2, v3``) the p-derivatives of u (v):

* heading ``psi = hdg0 + atan2(v1, u1)``;
* ``curvature = d psi/ds = kappa (u1 v2 - v1 u2) / |r'|^3`` (sigma times the geometric curvature);
* ``curvature_rate = kappa^2 [(u1 v3 - v1 u3) / |r'|^4 - 3 (u1 v2 - v1 u2) (r'.r'') / |r'|^6]``.

:class:`PlanSample` carries ``speed = sigma`` and ``speed_rate = d sigma/ds`` (the road surface uses them,
``c'(s) = sigma t``).

Outside ``[s_start, s_end]`` the first / last element continues analytically (callers that care about
the range check it; :class:`~nonplanar_safety.road.localize.Localizer` does).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from .errors import RoadError

# scipy's fresnel (spirals), quad and brentq (poly3) are imported where those elements need them: importing
# scipy.special, scipy.integrate and scipy.optimize takes 0.3-0.8 s, and line / arc roads use none of them.
# The arc length of paramPoly3 needs only numpy (Gauss-Legendre nodes of numpy.polynomial.legendre).

__all__ = [
    'wrap_angle',
    'ARC_TOL_REL',
    'ArcTable',
    'ELEMENT_TYPES',
    'GL_NODES',
    'POLY_TYPES',
    'PlanElement',
    'PlanSample',
    'PlanView',
    'poly3_parameter_scale',
]

#: OpenDRIVE geometry element types supported.
ELEMENT_TYPES = ('line', 'arc', 'spiral', 'poly3', 'paramPoly3')
#: The polynomial element types (parametric cubic curves, see the module docstring).
POLY_TYPES = ('poly3', 'paramPoly3')

#: Below this |dk/ds| [1/m^2] a spiral is evaluated as an arc of its mean curvature (the Fresnel form
#: loses precision as c -> 0); the curvature error is then below 1e-12 * length [1/m].
_SPIRAL_MIN_RATE = 1e-12

#: Gauss-Legendre nodes per panel of the arc-length table of a polynomial element and per Newton step of its
#: inversion (module docstring). Exact for polynomials of degree 19; |r'| is smooth, so the panels are few.
GL_NODES = 10
#: Tolerance of the arc length on polynomial elements, relative to the element length [1]: the table's
#: panels (GL_NODES against 2 GL_NODES nodes) and the Newton residual in s. 1e-13 is about 500 ulp of the
#: length: reachable in double precision, and 1e-11 m on a 100 m element.
ARC_TOL_REL = 1e-13
#: Panels of the arc-length table: the first try, and the most before the element is refused (a curve that
#: needs more is near a cusp, |r'| -> 0; the importer refuses most of those before, sampling |r'|).
_MIN_PANELS = 8
_MAX_PANELS = 1 << 14
#: Newton steps of the inversion at most (1-2 from the table's linear interpolation on the public maps).
_MAX_NEWTON = 30


def _gauss_legendre_unit(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Legendre nodes and weights of ``n`` points on [0, 1], each ``(n,)``."""
    x, w = np.polynomial.legendre.leggauss(n)
    return 0.5 * (x + 1.0), 0.5 * w


_GL_X, _GL_W = _gauss_legendre_unit(GL_NODES)
_GL2_X, _GL2_W = _gauss_legendre_unit(2 * GL_NODES)

# columns of the per-element table used by PlanView.evaluate
_S0, _X0, _Y0, _H0, _K0, _C = range(6)
_NCOL = 6


def wrap_angle(a: float) -> float:
    """The angle ``a`` [rad] wrapped to [-pi, pi) (a heading difference, for the continuity checks)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True)
class PlanElement:
    """One validated plan-view element (see module docstring); lengths [m], angles [rad], curvature [1/m].

    Polynomial kinds: ``coeffs`` = (aU, bU, cU, dU, aV, bV, cV, dV) of the local cubic curve (poly3:
    (0, 1, 0, 0, a, b, c, d)) and ``p_scale`` = ``p_end / length``, the curve parameter at the element's end
    per metre of length (paramPoly3 arcLength: 1, normalized: 1 / length; poly3: u_end / length); s is
    the arc length along the curve (module docstring). ``curv_start`` / ``curv_end`` are then informative
    only (end values of d psi/ds). Both are unused by the other kinds.
    """

    kind: str
    s0: float
    length: float
    x0: float
    y0: float
    hdg0: float
    curv_start: float
    curv_end: float
    coeffs: tuple[float, ...] = ()
    p_scale: float = 1.0

    @property
    def rate(self) -> float:
        """dk/ds [1/m^2] of a spiral (0 for line and arc; polynomial elements: per point, see PlanView.evaluate)."""
        return (self.curv_end - self.curv_start) / self.length if self.kind == 'spiral' else 0.0

    @property
    def max_abs_curvature(self) -> float:
        """max |d psi/ds| over the element [1/m] (sampled at 129 points for polynomial elements)."""
        lo, hi = self.curvature_range
        return max(abs(lo), abs(hi))

    @functools.cached_property
    def curvature_range(self) -> tuple[float, float]:
        """(min, max) of the signed curvature d psi/ds over the element [1/m]: its end values for a line, arc or
        spiral (linear in s), sampled at 129 points for polynomial elements (computed once: the parse check and
        the fold check both ask)."""
        if self.kind not in POLY_TYPES:
            return min(self.curv_start, self.curv_end), max(self.curv_start, self.curv_end)
        tab = self.arc_table()
        p = np.linspace(0.0, tab.p[-1], 129)
        k = _poly_curve(_poly_row(self, tab.kappa)[None, :], p)[3]
        return float(np.min(k)), float(np.max(k))

    def arc_table(self) -> ArcTable:
        """Arc-length table of a polynomial element (module docstring), computed once per element.

        Raises:
            ValueError: not a polynomial element.
            RoadError: the quadrature does not converge on ``_MAX_PANELS`` panels (a curve with a cusp,
                |r'| -> 0 inside the element).
        """
        return self._arc_table

    @functools.cached_property
    def _arc_table(self) -> ArcTable:  # cached_property writes __dict__ directly: works on a frozen dataclass
        if self.kind not in POLY_TYPES:
            raise ValueError(f'{self.kind}: only poly3 / paramPoly3 elements have an arc-length table')
        where = f'{self.kind} at s = {self.s0:.6g} m'
        return _arc_length_table(self.coeffs, self.p_scale * self.length, self.length, where)

    def end_pose(self) -> tuple[float, float, float]:
        """(x, y, heading) at the end of the element (polynomial kinds: the curve at p_end), computed once."""
        return self._end_pose

    @functools.cached_property
    def _end_pose(self) -> tuple[float, float, float]:
        if self.kind in POLY_TYPES:
            tab = self.arc_table()
            x, y, heading = _poly_curve(_poly_row(self, tab.kappa)[None, :], tab.p[-1:])[:3]
            return float(x[0]), float(y[0]), float(heading[0])
        pv = PlanView([self])
        smp = pv.evaluate(np.array([self.s0 + self.length]))
        return float(smp.x[0]), float(smp.y[0]), float(smp.heading[0])


@dataclass(frozen=True)
class ArcTable:
    """Arc length of a polynomial element's curve at panel edges (module docstring).

    ``p`` (K + 1,): curve parameter at the edges, 0 to ``p_end``; ``s`` (K + 1,) [m]: local station
    ``s - s0`` there, 0 to ``length``; ``curve_length`` [m]: the curve's true arc length ``A`` over
    ``[0, p_end]``; ``kappa = A / length`` [1]: the plan-view speed on the element.
    """

    p: np.ndarray
    s: np.ndarray
    curve_length: float
    kappa: float


@dataclass(frozen=True)
class PlanSample:
    """Plan-view quantities at stations ``s``, each of shape ``(N,)`` (``speed``, ``speed_rate`` may be floats).

    x, y [m]; heading [rad]; curvature d psi/ds [1/m]; curvature_rate [1/m^2]; speed |d(x, y)/ds| [1]
    (1 except on polynomial elements); speed_rate d speed/ds [1/m].
    """

    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    curvature: np.ndarray
    curvature_rate: np.ndarray
    speed: np.ndarray | float = 1.0
    speed_rate: np.ndarray | float = 0.0


def _poly_row(e: PlanElement, kappa: float) -> np.ndarray:
    """``(x0, y0, hdg0, kappa, aU..dV)`` of polynomial element ``e``, shape ``(12,)``."""
    return np.array([e.x0, e.y0, e.hdg0, kappa, *e.coeffs])


def _speed(c: np.ndarray, p: np.ndarray) -> np.ndarray:
    """``|r'(p)|`` for coefficient rows ``c`` ``(..., 8)`` = aU..dV broadcast against ``p``."""
    u1 = c[..., 1] + p * (2.0 * c[..., 2] + 3.0 * c[..., 3] * p)
    v1 = c[..., 5] + p * (2.0 * c[..., 6] + 3.0 * c[..., 7] * p)
    return np.hypot(u1, v1)


def _gl_arc(c: np.ndarray, lo: np.ndarray, hi: np.ndarray, x: np.ndarray, w: np.ndarray) -> np.ndarray:
    """``int_lo^hi |r'(p)| dp`` by Gauss-Legendre (nodes ``x``, weights ``w`` on [0, 1]); ``c`` ``(N, 8)`` or
    ``(8,)``, ``lo`` / ``hi`` ``(N,)``; returns ``(N,)`` (negative where ``hi < lo``)."""
    span = hi - lo
    speed = _speed(c[..., None, :] if c.ndim == 2 else c, lo[:, None] + span[:, None] * x)  # (N, nodes)
    if c.ndim == 1:  # one element's panels (the table)
        return span * (speed @ w)
    total = np.zeros_like(span)
    for k, wk in enumerate(w):  # column by column: a station's value does not depend on the others
        total += wk * speed[:, k]
    return span * total


def _arc_length_table(coeffs: tuple[float, ...], p_end: float, length: float, where: str) -> ArcTable:
    """:meth:`PlanElement.arc_table`: panels halved until GL_NODES and 2 GL_NODES nodes agree to ARC_TOL_REL."""
    c = np.asarray(coeffs, float)
    if not (np.isfinite(c).all() and math.isfinite(p_end) and p_end > 0.0 and length > 0.0):
        raise RoadError(f'{where}: coefficients, length and parameter range must be finite and positive')
    tol = ARC_TOL_REL * max(length, 1.0)
    k = _MIN_PANELS
    while True:
        edges = np.linspace(0.0, p_end, k + 1)
        with np.errstate(over='ignore', invalid='ignore'):  # overflow: refused below
            fine = _gl_arc(c, edges[:-1], edges[1:], _GL2_X, _GL2_W)
            coarse = _gl_arc(c, edges[:-1], edges[1:], _GL_X, _GL_W)
        total = float(fine.sum())
        if not math.isfinite(total):
            raise RoadError(f"{where}: the curve has no finite length (|r'(p)| overflows)")
        if not total > 0.0:
            raise RoadError(f"{where}: the curve has no finite length (|r'(p)| = 0)")
        if np.max(np.abs(fine - coarse)) * (length / total) <= tol:  # the error in s
            break
        if k >= _MAX_PANELS:
            raise RoadError(
                f'{where}: the arc length does not converge on {k} panels (the curve has a cusp: '
                "|r'(p)| -> 0 inside the element)"
            )
        k *= 2
    a = np.concatenate([[0.0], np.cumsum(fine)])
    total = float(a[-1])
    s = a * (length / total)
    s[-1] = length  # exactly: the element ends at r(p_end) at s0 + length
    return ArcTable(p=edges, s=s, curve_length=total, kappa=total / length)


def _poly_curve(rows: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, ...]:
    """(x, y, heading, d psi/ds, its s-rate) at curve parameter ``p`` ``(N,)`` for per-point rows
    ``(x0, y0, hdg0, kappa, aU..dV)``, shape ``(N, 12)`` or ``(1, 12)`` (formulas in the module docstring)."""
    x0, y0, h0, kap, au, bu, cu, du, av, bv, cv, dv = rows.T
    u = au + p * (bu + p * (cu + p * du))
    v = av + p * (bv + p * (cv + p * dv))
    u1 = bu + p * (2.0 * cu + 3.0 * du * p)
    v1 = bv + p * (2.0 * cv + 3.0 * dv * p)
    u2 = 2.0 * cu + 6.0 * du * p
    v2 = 2.0 * cv + 6.0 * dv * p
    u3, v3 = 6.0 * du, 6.0 * dv
    q = u1 * u1 + v1 * v1  # |r'|^2 (> 0: checked at validation)
    root = np.sqrt(q)
    cross = u1 * v2 - v1 * u2
    dot = u1 * u2 + v1 * v2
    ch, sh = np.cos(h0), np.sin(h0)
    x = x0 + u * ch - v * sh
    y = y0 + u * sh + v * ch
    heading = h0 + np.arctan2(v1, u1)
    curv = kap * cross / (q * root)
    curv_rate = kap * kap * ((u1 * v3 - v1 * u3) / (q * q) - 3.0 * cross * dot / (q * q * q))
    return x, y, heading, curv, curv_rate


def poly3_parameter_scale(b: float, c: float, d: float, length: float) -> float:
    """``p_scale = u_end / length`` of an OpenDRIVE ``poly3`` ``v = a + b u + c u^2 + d u^3`` [1].

    ``u_end`` solves ``int_0^u_end sqrt(1 + v'(u)^2) du = length`` (scipy ``quad`` + ``brentq``); since the
    integrand is >= 1 the root lies in (0, length].
    """
    from scipy.integrate import quad
    from scipy.optimize import brentq

    def excess(u_end: float) -> float:
        val, _ = quad(lambda u: math.sqrt(1.0 + (b + u * (2.0 * c + 3.0 * d * u)) ** 2), 0.0, u_end, limit=200)
        return val - length

    if excess(length) <= 0.0:  # straight (v' = 0 everywhere): u_end = length
        return 1.0
    return brentq(excess, 0.0, length, xtol=1e-13, rtol=1e-15) / length


class PlanView:
    """Vectorised evaluation of a chain of :class:`PlanElement` (validated by the caller)."""

    def __init__(self, elements: list[PlanElement]):
        if not elements:
            raise ValueError('PlanView needs at least one element')
        self.elements = tuple(elements)
        self.s_start = elements[0].s0
        self.s_end = elements[-1].s0 + elements[-1].length
        self._s0 = np.array([e.s0 for e in elements])
        self._x0 = np.array([e.x0 for e in elements])
        self._y0 = np.array([e.y0 for e in elements])
        self._h0 = np.array([e.hdg0 for e in elements])
        self._k0 = np.array([e.curv_start for e in elements])
        rate = np.array([e.rate for e in elements])
        self._is_spiral = np.abs(rate) > _SPIRAL_MIN_RATE
        self._c = np.where(self._is_spiral, rate, 0.0)
        # mean-curvature fallback for (nearly) constant-curvature spirals
        self._k0 = np.where(
            (rate != 0.0) & ~self._is_spiral, [0.5 * (e.curv_start + e.curv_end) for e in elements], self._k0
        )
        # spiral constants (dummies for non-spirals)
        c_safe = np.where(self._is_spiral, self._c, 1.0)
        self._scale = np.sqrt(np.pi / np.abs(c_safe))
        self._sign = np.sign(c_safe)
        self._w0 = self._k0 / c_safe
        self._phase = self._h0 - self._k0**2 / (2.0 * c_safe)
        self._any_spiral = bool(self._is_spiral.any())
        if self._any_spiral:
            from scipy.special import fresnel

            self._fresnel = fresnel
            self._S0, self._C0 = fresnel(self._w0 / self._scale)
        else:
            self._fresnel = None  # never called: no element is a spiral
            self._S0 = self._C0 = np.zeros(len(elements))
        self._is_poly = np.array([e.kind in POLY_TYPES for e in elements])
        self._any_poly = bool(self._is_poly.any())
        if self._any_poly:
            self._init_poly()
        self._table = np.stack([self._s0, self._x0, self._y0, self._h0, self._k0, self._c], -1)
        self._single = len(elements) == 1

    def _init_poly(self) -> None:
        """Arc-length tables of the polynomial elements, concatenated (``_knot_*``, one row per panel edge)."""
        n = len(self.elements)
        rows = np.zeros((n, 12))  # (x0, y0, hdg0, kappa, aU..dV), dummies for non-polynomial elements
        first = np.zeros(n, dtype=np.intp)  # knot index range [first, last] of each element
        last = np.zeros(n, dtype=np.intp)
        knot_p, knot_s, knot_station, count = [], [], [], 0
        for j, e in enumerate(self.elements):
            if e.kind not in POLY_TYPES:
                continue
            tab = e.arc_table()
            rows[j] = _poly_row(e, tab.kappa)
            knot_p.append(tab.p)
            knot_s.append(tab.s)
            knot_station.append(e.s0 + tab.s)
            first[j], last[j] = count, count + tab.p.size - 1
            count += tab.p.size
        self._poly_rows = rows
        self._knot_first, self._knot_last = first, last
        self._knot_p = np.concatenate(knot_p)
        self._knot_s = np.concatenate(knot_s)  # local s - s0 of the element
        self._knot_station = np.concatenate(knot_station)  # non-decreasing: the elements follow each other
        self._tol = ARC_TOL_REL * np.maximum([e.length for e in self.elements], 1.0)

    def _poly_parameter(self, j: np.ndarray, s: np.ndarray) -> np.ndarray:
        """Curve parameter ``p`` at stations ``s`` ``(N,)`` [m] of polynomial elements ``j`` ``(N,)`` (Newton on
        the arc length, module docstring)."""
        k = np.searchsorted(self._knot_station, s, side='right') - 1
        k = np.clip(k, self._knot_first[j], self._knot_last[j] - 1)  # the panel [k, k + 1] of element j
        p_lo, p_hi = self._knot_p[k], self._knot_p[k + 1]
        s_lo, s_hi = self._knot_s[k], self._knot_s[k + 1]
        ds = s - self._s0[j]
        inv_kappa = 1.0 / self._poly_rows[j, 3]
        coeffs = self._poly_rows[j, 4:]
        p = p_lo + (ds - s_lo) * ((p_hi - p_lo) / (s_hi - s_lo))
        # keep the steps inside the panel (where the quadrature was checked), except beyond the element's ends
        lo = np.where(ds < 0.0, -np.inf, p_lo)
        hi = np.where(ds > self._knot_s[self._knot_last[j]], np.inf, p_hi)
        tol = self._tol[j]
        todo = np.arange(s.size)  # stations not converged yet (each one's iterates depend on it alone)
        for _ in range(_MAX_NEWTON):
            c, q = coeffs[todo], p[todo]
            resid = s_lo[todo] + inv_kappa[todo] * _gl_arc(c, p_lo[todo], q, _GL_X, _GL_W) - ds[todo]
            going = np.abs(resid) > tol[todo]
            if not going.any():
                break
            todo, c, q, resid = todo[going], c[going], q[going], resid[going]
            rate = np.maximum(inv_kappa[todo] * _speed(c, q), 1e-300)
            p[todo] = np.clip(q - resid / rate, lo[todo], hi[todo])
        return p

    @property
    def breakpoints(self) -> np.ndarray:
        """Element start stations and the end station [m], shape ``(n_elements + 1,)``."""
        return np.append(self._s0, self.s_end)

    def evaluate(self, s: np.ndarray) -> PlanSample:
        """Plan-view quantities at 1-D array ``s`` [m]."""
        if self._single:
            row = np.broadcast_to(self._table[0], (s.shape[0], _NCOL))
            i = np.zeros(s.shape, dtype=np.intp)
        else:
            i = np.maximum(np.searchsorted(self._s0, s, side='right') - 1, 0)  # <= n - 1 always
            row = self._table[i]
        u = s - row[:, _S0]
        h0 = row[:, _H0]
        k0 = row[:, _K0]
        c = row[:, _C]
        heading = h0 + u * (k0 + 0.5 * c * u)
        curvature = k0 + c * u
        # line / arc chord form (also the value for spirals is overwritten below)
        half = h0 + 0.5 * k0 * u  # chord direction
        half_angle = 0.5 * k0 * u
        # sin(w)/w, = 1 at w = 0 (and sin(w)/w is accurate for tiny nonzero w)
        chord = u * np.divide(np.sin(half_angle), half_angle, out=np.ones_like(u), where=half_angle != 0.0)
        x = row[:, _X0] + chord * np.cos(half)
        y = row[:, _Y0] + chord * np.sin(half)
        if self._any_spiral:
            m = self._is_spiral[i]
            if m.any():
                j = i[m]
                scale = self._scale[j]
                t = (u[m] + self._w0[j]) / scale
                S, C = self._fresnel(t)
                dc = (C - self._C0[j]) * scale
                ds_ = self._sign[j] * (S - self._S0[j]) * scale
                cp, sp = np.cos(self._phase[j]), np.sin(self._phase[j])
                x[m] = self._x0[j] + cp * dc - sp * ds_
                y[m] = self._y0[j] + sp * dc + cp * ds_
        if not self._any_poly:
            return PlanSample(x=x, y=y, heading=heading, curvature=curvature, curvature_rate=np.array(c))
        rate = np.array(c)
        speed = np.ones_like(u)
        speed_rate = np.zeros_like(u)
        m = self._is_poly[i]
        if m.any():
            # each distinct station solved once (a surface grid repeats every station at each lateral offset)
            s_u, first, back = np.unique(s[m], return_index=True, return_inverse=True)
            j = i[m][first]
            rows = self._poly_rows[j]
            vals = _poly_curve(rows, self._poly_parameter(j, s_u))
            x[m], y[m], heading[m], curvature[m], rate[m] = (a[back.reshape(-1)] for a in vals)
            speed[m] = rows[back.reshape(-1), 3]  # kappa; d speed/ds = 0
        return PlanSample(x, y, heading, curvature, rate, speed, speed_rate)
