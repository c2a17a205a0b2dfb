"""The friction estimate a safety_node planning cycle used, as values of its planner diagnostic and back.

``nonplanar-replay --check`` re-runs each recorded cycle from the bag (:mod:`~nonplanar_safety.recording.replay`);
the estimate the cycle planned with is one of its inputs. The node records it exactly (``repr`` of each float) in
the values :data:`ESTIMATE_KEYS`; a cycle without a fresh estimate records ``estimate_mu`` ``'none'``, and a bag
recorded before the node read estimates has none of the keys.
"""

from __future__ import annotations

from collections.abc import Mapping

from ..adherence import AdherenceEstimate

__all__ = ['ESTIMATE_KEYS', 'NO_ESTIMATE', 'estimate_values', 'recorded_estimate']

#: The planner diagnostic's values that hold the estimate: (mu, confidence, distance [m]).
ESTIMATE_KEYS = ('estimate_mu', 'estimate_confidence', 'estimate_distance_m')
#: ``estimate_mu`` of a cycle that had no fresh estimate.
NO_ESTIMATE = 'none'


def estimate_values(estimate: AdherenceEstimate | None) -> tuple[tuple[str, str], ...]:
    """The diagnostic values of ``estimate`` (exact: ``repr`` of each float); ``estimate_mu`` 'none' for None."""
    if estimate is None:
        return ((ESTIMATE_KEYS[0], NO_ESTIMATE),)
    return tuple(
        (k, repr(float(x)))
        for k, x in zip(ESTIMATE_KEYS, (estimate.value, estimate.confidence, estimate.distance), strict=True)
    )


def recorded_estimate(values: Mapping[str, str]) -> AdherenceEstimate | None:
    """The estimate a recorded cycle used, from its diagnostic ``values``; None when it had none (or the bag
    predates the keys). Raises KeyError / ValueError (AdherenceError) for a malformed record."""
    mu = values.get(ESTIMATE_KEYS[0], NO_ESTIMATE)
    if mu == NO_ESTIMATE:
        return None
    return AdherenceEstimate(float(mu), float(values[ESTIMATE_KEYS[1]]), float(values[ESTIMATE_KEYS[2]]))
