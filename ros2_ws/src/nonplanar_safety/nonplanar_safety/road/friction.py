"""Road adherence from the map: :class:`FrictionProfile` along s, and :class:`RangeMin` over stations.

A map states the adherence mu (the tire-road friction coefficient, [1]) as a piecewise constant profile along s:
road YAML ``friction`` records (``docs/conventions.md``) and OpenDRIVE lane ``<material friction=...>`` records of
the followed lane (:mod:`~nonplanar_safety.road.opendrive`). Each record holds from its station to the next
record's (the last to the road's end) at every lateral offset y. Before the first record, and along a record whose
mu is null, the map says nothing: the value there is NaN, "unknown", and the consumer decides what to assume
(:mod:`nonplanar_safety.adherence`).

Queries are over station intervals, not points: a planner stage stands for the road between its neighbours, and a
patch node for the half cells about it. :meth:`FrictionProfile.lowest` is the lowest mu the map gives anywhere on
``[s_lo, s_hi]`` (closed), so a wet patch shorter than a stage spacing is not stepped over. Where the interval holds
both known and unknown stretches, the known ones set the value: the map's own statement is what the map says about
that interval.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import RoadError

__all__ = ['MIN_MU', 'MAX_MU', 'FrictionProfile', 'RangeMin', 'check_mu_values', 'station_cells']

#: Lowest adherence a map may state [1]: polished ice is about 0.05; the vehicle's own range starts at 0.01.
MIN_MU = 0.01
#: Highest adherence a map may state [1]: racing slicks on a warm track reach about 1.8; 3 is the vehicle's bound.
MAX_MU = 3.0


def check_mu_values(values: np.ndarray, where: str) -> np.ndarray:
    """``values`` as float64, each NaN (unknown) or in [MIN_MU, MAX_MU]; RoadError naming ``where`` otherwise."""
    arr = np.asarray(values, dtype=np.float64)
    known = arr[~np.isnan(arr)]
    bad = known[~((known >= MIN_MU) & (known <= MAX_MU))]
    if bad.size:
        raise RoadError(f'{where}: adherence {bad[0]!r} outside [{MIN_MU}, {MAX_MU}] (NaN stands for unknown)')
    return arr


def station_cells(s: np.ndarray, before: float | None = None, after: float | None = None) -> tuple[np.ndarray, ...]:
    """(lo, hi) (N,) [m]: each station's cell, from half way to the previous station to half way to the next.
    ``s`` (N,) non-decreasing [m]. The first cell starts at ``before`` and the last ends at ``after``; None: at the
    station itself (a planner stage stands for the road up to its neighbours only)."""
    s = np.asarray(s, dtype=float)
    mid = 0.5 * (s[1:] + s[:-1])
    first = s[:1] if before is None else np.array([before])
    last = s[-1:] if after is None else np.array([after])
    return np.concatenate([first, mid]), np.concatenate([mid, last])


class RangeMin:
    """Minimum of ``values[i0..i1]`` (inclusive, along axis 0) for many index pairs at once: a sparse table.

    ``values`` (n, ...) with NaN for unknown; built once in O(n log n), each query O(1). A query over only NaN
    entries returns NaN.
    """

    def __init__(self, values: np.ndarray):
        v = np.where(np.isnan(values), np.inf, np.asarray(values, dtype=np.float64))
        self.n = v.shape[0]
        levels = [v]
        width = 1
        while 2 * width <= self.n:
            prev = levels[-1]
            levels.append(np.minimum(prev[:-width], prev[width:]))
            width *= 2
        self._levels = levels

    def query(self, i0: np.ndarray, i1: np.ndarray) -> np.ndarray:
        """min over rows i0[k]..i1[k] (integer arrays of one shape, 0 <= i0 <= i1 < n): shape i0.shape + (...)."""
        i0 = np.asarray(i0, dtype=np.int64)
        i1 = np.asarray(i1, dtype=np.int64)
        span = i1 - i0 + 1
        level = np.floor(np.log2(np.maximum(span, 1))).astype(np.int64)
        out = np.full(i0.shape + self._levels[0].shape[1:], np.inf)
        for k in np.unique(level):
            rows = level == k
            table = self._levels[int(k)]
            out[rows] = np.minimum(table[i0[rows]], table[i1[rows] - (1 << int(k)) + 1])
        return np.where(np.isinf(out), np.nan, out)


@dataclass(frozen=True, eq=False)
class FrictionProfile:
    """Piecewise constant adherence along s: ``mu[k]`` on ``[start[k], start[k + 1])``, the last to the road end.

    Attributes:
        start: (n,) strictly increasing finite stations [m]; n = 0 is a map that states no adherence.
        mu: (n,) adherence [1], each in [MIN_MU, MAX_MU] or NaN (the map says nothing from that station on).
    Below ``start[0]`` the adherence is unknown (NaN). Validated on construction (RoadError).
    """

    start: np.ndarray
    mu: np.ndarray

    def __post_init__(self):
        start = np.ascontiguousarray(self.start, dtype=np.float64).reshape(-1)
        mu = check_mu_values(np.ascontiguousarray(self.mu, dtype=np.float64).reshape(-1), 'friction')
        if start.shape != mu.shape:
            raise RoadError(f'friction: {start.size} stations and {mu.size} values')
        if not np.isfinite(start).all() or not np.all(np.diff(start) > 0.0):
            raise RoadError('friction: stations must be finite and strictly increasing')
        object.__setattr__(self, 'start', start)
        object.__setattr__(self, 'mu', mu)
        object.__setattr__(self, '_table', RangeMin(mu) if mu.size else None)

    @staticmethod
    def unknown() -> FrictionProfile:
        """A profile that states nothing (every query NaN)."""
        return FrictionProfile(np.zeros(0), np.zeros(0))

    @property
    def is_known(self) -> bool:
        """True when some record states a value."""
        return bool(np.isfinite(self.mu).any())

    def lowest(self, s_lo, s_hi) -> np.ndarray:
        """Lowest stated mu over each closed interval [s_lo, s_hi] (arrays of one shape, s_lo <= s_hi) [1]; NaN
        where no record on the interval states one."""
        s_lo, s_hi = np.broadcast_arrays(np.asarray(s_lo, dtype=np.float64), np.asarray(s_hi, dtype=np.float64))
        if self._table is None:
            return np.full(s_lo.shape, np.nan)
        i1 = np.searchsorted(self.start, s_hi, side='right') - 1
        i0 = np.minimum(np.searchsorted(self.start, s_lo, side='right') - 1, i1)
        before = i1 < 0
        out = self._table.query(np.maximum(i0, 0), np.maximum(i1, 0))
        return np.where(before, np.nan, out)

    def at(self, s) -> np.ndarray:
        """mu at stations ``s`` [1] (NaN where unknown)."""
        return self.lowest(s, s)

    def to_records(self) -> list[dict]:
        """The road YAML ``friction`` records of this profile (``mu: None`` for an unknown stretch)."""
        return [
            {'s': float(s), 'mu': None if np.isnan(m) else float(m)} for s, m in zip(self.start, self.mu, strict=True)
        ]
