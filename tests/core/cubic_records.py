"""Cubic records ``(start, (a, b, c, d) about start)`` as the importer's profiles and blends give them, evaluated
for tests independently of the importer's own evaluation."""

from __future__ import annotations

import numpy as np


def eval_records(recs, s) -> np.ndarray:
    """The records at the stations ``s``: the record with the largest start <= s applies (the first one also before
    its start)."""
    s = np.asarray(s, float)
    starts = np.array([r[0] for r in recs])
    i = np.maximum(np.searchsorted(starts, s, side='right') - 1, 0)
    co = np.array([r[1] for r in recs])[i]
    u = s - starts[i]
    return co[:, 0] + u * (co[:, 1] + u * (co[:, 2] + u * co[:, 3]))
