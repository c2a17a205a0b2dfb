"""Plan view of a road: a chain of line / arc / spiral (clothoid) elements (ASAM OpenDRIVE ``planView``).

Sign conventions are documented in one place, the docstring of :mod:`nonplanar_safety.road.road`.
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

Outside ``[s_start, s_end]`` the first / last element continues analytically (callers that care about
the range check it; :class:`~nonplanar_safety.road.localize.Localizer` does).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import fresnel

__all__ = ['PlanElement', 'PlanView', 'PlanSample', 'ELEMENT_TYPES']

#: OpenDRIVE geometry element types supported.
ELEMENT_TYPES = ('line', 'arc', 'spiral')

#: Below this |dk/ds| [1/m^2] a spiral is evaluated as an arc of its mean curvature (the Fresnel form
#: loses precision as c -> 0); the curvature error is then below 1e-12 * length [1/m].
_SPIRAL_MIN_RATE = 1e-12

# columns of the per-element table used by PlanView.evaluate
_S0, _X0, _Y0, _H0, _K0, _C = range(6)
_NCOL = 6


@dataclass(frozen=True)
class PlanElement:
    """One validated plan-view element (see module docstring); lengths [m], angles [rad], curvature [1/m]."""

    kind: str
    s0: float
    length: float
    x0: float
    y0: float
    hdg0: float
    curv_start: float
    curv_end: float

    @property
    def rate(self) -> float:
        """dk/ds [1/m^2] (0 for line and arc)."""
        return (self.curv_end - self.curv_start) / self.length if self.kind == 'spiral' else 0.0

    def end_pose(self) -> tuple[float, float, float]:
        """(x, y, heading) at the end of the element."""
        pv = PlanView([self])
        smp = pv.evaluate(np.array([self.s0 + self.length]))
        return float(smp.x[0]), float(smp.y[0]), float(smp.heading[0])


@dataclass(frozen=True)
class PlanSample:
    """Plan-view quantities at stations ``s``, each of shape ``(N,)``.

    x, y [m]; heading [rad]; curvature [1/m]; curvature_rate dk/ds [1/m^2].
    """

    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    curvature: np.ndarray
    curvature_rate: np.ndarray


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
        t0 = self._w0 / self._scale
        S0, C0 = fresnel(t0)
        self._C0, self._S0 = C0, S0
        self._any_spiral = bool(self._is_spiral.any())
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
                S, C = fresnel(t)
                dc = (C - self._C0[j]) * scale
                ds_ = self._sign[j] * (S - self._S0[j]) * scale
                cp, sp = np.cos(self._phase[j]), np.sin(self._phase[j])
                x[m] = self._x0[j] + cp * dc - sp * ds_
                y[m] = self._y0[j] + sp * dc + cp * ds_
        return PlanSample(x=x, y=y, heading=heading, curvature=curvature, curvature_rate=np.array(c))
