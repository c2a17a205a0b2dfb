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
``v = aV + bV p + cV p^2 + dV p^3``. These curves have no closed-form arc length, so on them ``s`` is NOT
the exact arc length: ``s`` is the OpenDRIVE s coordinate, mapped LINEARLY to the curve parameter,
``p = m (s - s0)`` with the constant ``m = p_scale``:

* ``paramPoly3`` with ``pRange="arcLength"``: ``m = 1`` (p is the element's own parameter, in [0, length]);
* ``paramPoly3`` with ``pRange="normalized"``: ``m = 1 / length`` (p in [0, 1]);
* ``poly3`` (``v = a + b u + c u^2 + d u^3``, i.e. ``u = p``, ``v`` the cubic): ``m = u_end / length``
  with ``u_end`` solved once at construction (scipy ``quad`` + ``brentq``) so that the exact arc length
  of the curve over ``[0, u_end]`` equals ``length``: the element ends exactly where OpenDRIVE says.

"Analytic" on these elements means: position, heading ``psi = hdg0 + atan2(v', u')`` and all derivatives
are the EXACT derivatives of the parametric curve with respect to p, mapped to s by the chain rule with
the constant ``m`` (no finite differences, no arc-length table). The plan-view speed
``sigma = |d(x, y)/ds| = m |r'|`` is then not exactly 1 (about 1 for an arcLength paramPoly3 fitted by
arc length; exactly 1 on line / arc / spiral). :class:`PlanSample` carries ``speed = sigma`` and
``speed_rate = d sigma/ds = m^2 (r'.r'') / |r'|``, and the road surface uses them (``c'(s) = sigma t``).
``curvature`` is ``d psi/ds = m (u'v'' - v'u'') / |r'|^2`` (sigma times the geometric curvature) and
``curvature_rate`` its exact s-derivative ``m^2 [(u'v''' - v'u''') / |r'|^2 - 2 (u'v'' - v'u'') (r'.r'') / |r'|^4]``.

Outside ``[s_start, s_end]`` the first / last element continues analytically (callers that care about
the range check it; :class:`~nonplanar_safety.road.localize.Localizer` does).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# scipy's fresnel (spirals), quad and brentq (poly3) are imported where those elements need them: importing
# scipy.special, scipy.integrate and scipy.optimize takes 0.3-0.8 s, and line / arc roads use none of them.

__all__ = ['PlanElement', 'PlanView', 'PlanSample', 'ELEMENT_TYPES', 'POLY_TYPES', 'poly3_parameter_scale']

#: OpenDRIVE geometry element types supported.
ELEMENT_TYPES = ('line', 'arc', 'spiral', 'poly3', 'paramPoly3')
#: The polynomial element types (parametric cubic curves, see the module docstring).
POLY_TYPES = ('poly3', 'paramPoly3')

#: Below this |dk/ds| [1/m^2] a spiral is evaluated as an arc of its mean curvature (the Fresnel form
#: loses precision as c -> 0); the curvature error is then below 1e-12 * length [1/m].
_SPIRAL_MIN_RATE = 1e-12

# columns of the per-element table used by PlanView.evaluate
_S0, _X0, _Y0, _H0, _K0, _C = range(6)
_NCOL = 6


@dataclass(frozen=True)
class PlanElement:
    """One validated plan-view element (see module docstring); lengths [m], angles [rad], curvature [1/m].

    Polynomial kinds: ``coeffs`` = (aU, bU, cU, dU, aV, bV, cV, dV) of the local cubic curve (poly3:
    (0, 1, 0, 0, a, b, c, d)) and ``p_scale`` = dp/ds (module docstring); ``curv_start`` / ``curv_end``
    are then informative only (end values of d psi/ds). Both are unused by the other kinds.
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
        if self.kind not in POLY_TYPES:
            return max(abs(self.curv_start), abs(self.curv_end))
        return float(np.max(np.abs(_poly_eval(self, np.linspace(0.0, self.length, 129))[3])))

    def end_pose(self) -> tuple[float, float, float]:
        """(x, y, heading) at the end of the element."""
        pv = PlanView([self])
        smp = pv.evaluate(np.array([self.s0 + self.length]))
        return float(smp.x[0]), float(smp.y[0]), float(smp.heading[0])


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


def _poly_eval(e: PlanElement, ds: np.ndarray) -> tuple[np.ndarray, ...]:
    """(x, y, heading, d psi/ds, its s-rate, speed, speed rate) of polynomial element ``e`` at ``ds = s - s0``."""
    return _poly_eval_rows(np.array([[e.x0, e.y0, e.hdg0, e.p_scale, *e.coeffs]]), ds)


def _poly_eval_rows(rows: np.ndarray, ds: np.ndarray) -> tuple[np.ndarray, ...]:
    """:func:`_poly_eval` for per-point rows ``(x0, y0, hdg0, p_scale, aU..dV)``, shape ``(N, 12)`` or ``(1, 12)``."""
    x0, y0, h0, m, au, bu, cu, du, av, bv, cv, dv = rows.T
    p = m * ds
    u = au + p * (bu + p * (cu + p * du))
    v = av + p * (bv + p * (cv + p * dv))
    u1 = bu + p * (2.0 * cu + 3.0 * du * p)
    v1 = bv + p * (2.0 * cv + 3.0 * dv * p)
    u2 = 2.0 * cu + 6.0 * du * p
    v2 = 2.0 * cv + 6.0 * dv * p
    u3, v3 = 6.0 * du, 6.0 * dv
    q = u1 * u1 + v1 * v1  # |r'|^2 (> 0: checked at validation)
    cross = u1 * v2 - v1 * u2
    dot = u1 * u2 + v1 * v2
    ch, sh = np.cos(h0), np.sin(h0)
    x = x0 + u * ch - v * sh
    y = y0 + u * sh + v * ch
    heading = h0 + np.arctan2(v1, u1)
    curv = m * cross / q
    curv_rate = m * m * ((u1 * v3 - v1 * u3) / q - 2.0 * cross * dot / (q * q))
    root = np.sqrt(q)
    return x, y, heading, curv, curv_rate, m * root, m * m * dot / root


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
        self._poly_rows = np.array(
            [[e.x0, e.y0, e.hdg0, e.p_scale, *(e.coeffs or (0.0,) * 8)] for e in elements]
        )  # (n_elements, 12), dummies for non-polynomial elements
        self._table = np.stack([self._s0, self._x0, self._y0, self._h0, self._k0, self._c], -1)
        self._single = len(elements) == 1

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
            x[m], y[m], heading[m], curvature[m], rate[m], speed[m], speed_rate[m] = _poly_eval_rows(
                self._poly_rows[i[m]], u[m]
            )
        return PlanSample(x, y, heading, curvature, rate, speed, speed_rate)
