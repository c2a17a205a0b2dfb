"""Which adherence mu each planner stage uses: the map's, a live estimate's, or a conservative default.

The paper takes mu as given and constant. Here each stage k gets its own mu_k from up to three sources
(:class:`AdherenceSource`):

* **map**: the lowest adherence the road data state over the stage's cell, the stations half way to its
  neighbouring stages (:func:`~.road.friction.station_cells`, ``Surface.friction``; road YAML ``friction``
  records, OpenDRIVE ``<material friction>``, the ``mu`` field of a received road patch). A wet patch shorter than
  a stage spacing is therefore not stepped over.
* **estimate**: a live estimate of the available adherence (:class:`AdherenceEstimate`: value, confidence, and
  the distance ahead of the vehicle it applies to). It is used only where it applies (stage distance from the
  vehicle up to ``distance``) and only when its confidence reaches ``AdherencePolicy.min_confidence``.
* **default**: ``AdherencePolicy.default_mu``, where neither says anything: the value a vehicle engineer sets
  for "unknown road" (the ``mu`` parameter of safety_node).

mu_k is the lower of the map's and the estimate's where both apply, and the default only where neither does. The
source of each stage is kept (:attr:`StageAdherence.source`), so a diagnostic can say which one bound a cycle.

The rule is never optimistic against its inputs: with a map that states mu it is at most the map's, with an
applicable estimate at most the estimate's. It does not raise the map's value on the strength of an estimate
(an estimate from the tires describes the road under them, not the patch ahead the map knows about).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np

from .road.friction import MAX_MU, MIN_MU

__all__ = [
    'AdherenceError',
    'AdherenceSource',
    'AdherenceEstimate',
    'AdherencePolicy',
    'StageAdherence',
    'MAX_ESTIMATE_DISTANCE',
    'resolve_adherence',
]

#: Longest distance ahead [m] an estimate may claim to apply to (the longest planner horizon).
MAX_ESTIMATE_DISTANCE = 2000.0


class AdherenceError(ValueError):
    """Invalid adherence input (a value out of range, a NaN, a wrong shape); the message names the field."""


class AdherenceSource(enum.IntEnum):
    """Where a stage's mu comes from."""

    MAP = 0
    ESTIMATE = 1
    DEFAULT = 2

    @property
    def label(self) -> str:
        """The name used in diagnostics: 'map', 'estimate' or 'default'."""
        return self.name.lower()


def _check(name: str, value, lo: float, hi: float) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise AdherenceError(f'{name} must be a number, got {value!r}') from exc
    if not (math.isfinite(v) and lo <= v <= hi):
        raise AdherenceError(f'{name} must be a finite number in [{lo:g}, {hi:g}], got {value!r}')
    return v


@dataclass(frozen=True)
class AdherenceEstimate:
    """A live estimate of the available adherence.

    Attributes:
        value: the estimated mu [1], in [MIN_MU, MAX_MU].
        confidence: in [0, 1]; 0 says nothing (the estimator had no excitation), 1 is a measured value.
        distance: how far ahead of the vehicle's station it applies [m], in [0, MAX_ESTIMATE_DISTANCE]; 0 applies
            to stage 0 only (the road under the car).
    """

    value: float
    confidence: float
    distance: float

    def __post_init__(self):
        object.__setattr__(self, 'value', _check('estimate.value', self.value, MIN_MU, MAX_MU))
        object.__setattr__(self, 'confidence', _check('estimate.confidence', self.confidence, 0.0, 1.0))
        object.__setattr__(self, 'distance', _check('estimate.distance', self.distance, 0.0, MAX_ESTIMATE_DISTANCE))


@dataclass(frozen=True)
class AdherencePolicy:
    """How a stage's mu is chosen (module docstring).

    Attributes:
        default_mu: mu where neither the map nor an estimate says anything [1], in [MIN_MU, MAX_MU].
        min_confidence: an estimate is used only at this confidence or above, in [0, 1].
    """

    default_mu: float
    min_confidence: float = 0.5

    def __post_init__(self):
        object.__setattr__(self, 'default_mu', _check('default_mu', self.default_mu, MIN_MU, MAX_MU))
        object.__setattr__(self, 'min_confidence', _check('min_confidence', self.min_confidence, 0.0, 1.0))


@dataclass(frozen=True)
class StageAdherence:
    """The mu of each stage and where it came from.

    Attributes:
        mu: (N,) [1].
        source: (N,) int8, :class:`AdherenceSource` values.
    """

    mu: np.ndarray
    source: np.ndarray

    def count(self, source: AdherenceSource) -> int:
        """Number of stages whose mu comes from ``source``."""
        return int(np.count_nonzero(self.source == source))

    def binding_source(self, binding) -> str:
        """The source label of the first stage whose friction cone binds (``binding[k] == 'friction'``, the
        planner's :attr:`~nonplanar_safety.planner.PlanResult.binding`), 'none' when no cone binds."""
        k = next((i for i, b in enumerate(binding) if b == 'friction'), None)
        return 'none' if k is None else AdherenceSource(int(self.source[k])).label

    def lowest(self) -> tuple[float, AdherenceSource]:
        """The lowest stage mu and its source (the first stage holding it)."""
        k = int(np.argmin(self.mu))
        return float(self.mu[k]), AdherenceSource(int(self.source[k]))


def resolve_adherence(
    map_mu: np.ndarray,
    distance: np.ndarray,
    policy: AdherencePolicy,
    estimate: AdherenceEstimate | None = None,
) -> StageAdherence:
    """mu per stage (module docstring).

    Args:
        map_mu: (N,) the map's lowest mu over each stage's cell [1], NaN where the map states none.
        distance: (N,) each stage's distance ahead of the vehicle [m] (where the estimate applies).
        policy: the default and the estimate's confidence threshold.
        estimate: the live estimate, or None.

    Raises:
        AdherenceError: mis-shaped input, or a stated mu outside [MIN_MU, MAX_MU].
    """
    m = np.asarray(map_mu, dtype=float)
    d = np.asarray(distance, dtype=float)
    if m.ndim != 1 or d.shape != m.shape:
        raise AdherenceError(f'map_mu and distance must be (N,) arrays of one shape, got {m.shape} and {d.shape}')
    known = ~np.isnan(m)
    if not np.all((m[known] >= MIN_MU) & (m[known] <= MAX_MU)):
        raise AdherenceError(f'map_mu: a stated adherence outside [{MIN_MU}, {MAX_MU}]')
    mu = np.where(known, m, policy.default_mu)
    source = np.where(known, AdherenceSource.MAP, AdherenceSource.DEFAULT).astype(np.int8)
    if estimate is not None and estimate.confidence >= policy.min_confidence:
        applies = d <= estimate.distance
        lower = applies & (~known | (estimate.value < m))
        mu = np.where(lower, estimate.value, mu)
        source = np.where(lower, np.int8(AdherenceSource.ESTIMATE), source)
    return StageAdherence(mu=mu, source=source)
