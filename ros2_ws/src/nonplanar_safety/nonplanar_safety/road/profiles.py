"""Piecewise cubic profiles of a road (OpenDRIVE ``elevation`` / ``superelevation`` / ``shape`` records).

:class:`Poly3Profile` holds the records and evaluates ``f``, ``f'`` and ``f''``; :func:`record_extremes` gives
the exact largest ``|f|`` and ``|f'|`` of each record over an interval (the limits of
:mod:`~nonplanar_safety.road.road_yaml` are checked against them). Sign conventions: ``docs/conventions.md``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ['Poly3Profile', 'record_extremes', 'record_range']


@dataclass(frozen=True)
class Poly3Profile:
    """Piecewise cubic ``f(u) = a + b du + c du^2 + d du^3``, ``du = u - start``, records sorted by start.

    ``start`` ``(n,)``; ``coeffs`` ``(n, 4)`` = (a, b, c, d). Below the first start the first record
    extends, above the last start the last record continues. An empty profile is identically zero.
    """

    start: np.ndarray
    coeffs: np.ndarray

    @staticmethod
    def zero() -> Poly3Profile:
        return Poly3Profile(np.zeros(1), np.zeros((1, 4)))

    @property
    def is_zero(self) -> bool:
        return not np.any(self.coeffs)

    def evaluate(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(f, f', f'') at 1-D ``u``."""
        if len(self.start) == 1:
            a, b, c, d = self.coeffs[0]
            du = u - self.start[0]
        else:
            # searchsorted - 1 <= n - 1 always; only the lower end needs clamping
            i = np.maximum(np.searchsorted(self.start, u, side='right') - 1, 0)
            co = self.coeffs[i]
            a, b, c, d = co[:, 0], co[:, 1], co[:, 2], co[:, 3]
            du = u - self.start[i]
        f = a + du * (b + du * (c + du * d))
        f1 = b + du * (2.0 * c + 3.0 * d * du)
        f2 = 2.0 * c + 6.0 * d * du
        return f, f1, f2

    def end_value(self, i: int) -> float:
        """Value of record ``i`` at the start of record ``i + 1``."""
        du = self.start[i + 1] - self.start[i]
        a, b, c, d = self.coeffs[i]
        return float(a + du * (b + du * (c + du * d)))


def record_extremes(prof: Poly3Profile, lo: float, hi: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact (max |f|, max |f'|) of each record of ``prof`` over the part of ``[lo, hi]`` where it applies.

    A cubic's extremes over an interval lie at its ends or where f' = 0 (for |f|) or f'' = 0 (for |f'|),
    so these candidates give the exact maxima. Records outside ``[lo, hi]`` give 0. Overflow gives inf.
    """
    n = len(prof.start)
    begin = np.maximum(np.concatenate([[-np.inf], prof.start[1:]]), lo)
    end = np.minimum(np.concatenate([prof.start[1:], [np.inf]]), hi)
    a, b, c, d = prof.coeffs.T
    u0, u1 = begin - prof.start, end - prof.start
    with np.errstate(over='ignore', invalid='ignore', divide='ignore'):
        disc = np.sqrt(np.maximum(4.0 * c * c - 12.0 * b * d, 0.0))
        cubic = d != 0.0
        r1 = np.where(cubic, (-2.0 * c + disc) / (6.0 * d), np.where(c != 0.0, -b / (2.0 * c), 0.0))
        r2 = np.where(cubic, (-2.0 * c - disc) / (6.0 * d), 0.0)
        r3 = np.where(cubic, -c / (3.0 * d), 0.0)
        cand = np.stack([u0, u1, r1, r2, r3], axis=-1)
        cand = np.clip(np.nan_to_num(cand, nan=0.0), u0[:, None], u1[:, None])
        A, B, C, D = (v[:, None] for v in (a, b, c, d))
        f = A + cand * (B + cand * (C + cand * D))
        f1 = B + cand * (2.0 * C + 3.0 * D * cand)
        fmax = np.nan_to_num(np.max(np.abs(f), axis=-1), nan=np.inf, posinf=np.inf)
        f1max = np.nan_to_num(np.max(np.abs(f1), axis=-1), nan=np.inf, posinf=np.inf)
    empty = ~(u1 >= u0)
    fmax[empty] = 0.0
    f1max[empty] = 0.0
    return fmax.reshape(n), f1max.reshape(n)


def record_range(prof: Poly3Profile, lo: float, hi: float) -> tuple[float, float]:
    """Exact (min f, max f) of ``prof`` over ``[lo, hi]`` (its records where they apply; the extremes of a cubic lie
    at the interval's ends or where f' = 0)."""
    begin = np.maximum(np.concatenate([[-np.inf], prof.start[1:]]), lo)
    end = np.minimum(np.concatenate([prof.start[1:], [np.inf]]), hi)
    keep = end >= begin
    a, b, c, d = prof.coeffs[keep].T
    u0, u1 = (begin - prof.start)[keep], (end - prof.start)[keep]
    with np.errstate(invalid='ignore', divide='ignore'):
        disc = np.sqrt(np.maximum(4.0 * c * c - 12.0 * b * d, 0.0))
        cubic = d != 0.0
        r1 = np.where(cubic, (-2.0 * c + disc) / (6.0 * d), np.where(c != 0.0, -b / (2.0 * c), 0.0))
        r2 = np.where(cubic, (-2.0 * c - disc) / (6.0 * d), 0.0)
        cand = np.clip(np.nan_to_num(np.stack([u0, u1, r1, r2], axis=-1), nan=0.0), u0[:, None], u1[:, None])
    A, B, C, D = (v[:, None] for v in (a, b, c, d))
    f = A + cand * (B + cand * (C + cand * D))
    return float(f.min()), float(f.max())
