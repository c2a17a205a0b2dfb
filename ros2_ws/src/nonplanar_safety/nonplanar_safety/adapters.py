"""Conversions between the topic contract's codecs (:mod:`nonplanar_msgs_py`) and the core's types.

The one place a node module or the replay check turns a contract codec into a core object or back: the core
(:mod:`nonplanar_safety.road`, the planner, the EBD) imports no message types, and :mod:`nonplanar_msgs_py`
imports nothing of :mod:`nonplanar_safety`, so the conversions live here, above both.
"""

from __future__ import annotations

from nonplanar_msgs_py import RoadPatch

from .road.patch import PATCH_ARRAYS, PatchSamples

__all__ = ['patch_to_codec', 'codec_to_samples']

#: What a PatchSamples and a RoadPatch both hold, by the same names: the grid (s, y), the surface arrays and the
#: stated adherence.
_PATCH_GRID_AND_ARRAYS = ('s', 'y', *PATCH_ARRAYS, 'mu')


def _patch_arrays(patch: PatchSamples | RoadPatch) -> dict[str, object]:
    """The grid and surface arrays of ``patch`` by name (not copied)."""
    return {name: getattr(patch, name) for name in _PATCH_GRID_AND_ARRAYS}


def patch_to_codec(samples: PatchSamples, stamp_ns: int, frame_id: str) -> RoadPatch:
    """The RoadPatch codec of sampled surface ``samples`` (stamp [ns], frame id); the arrays are not copied."""
    return RoadPatch(stamp_ns=stamp_ns, frame_id=frame_id, **_patch_arrays(samples))


def codec_to_samples(patch: RoadPatch) -> PatchSamples:
    """The core's :class:`~nonplanar_safety.road.patch.PatchSamples` of a decoded RoadPatch (arrays not copied)."""
    return PatchSamples(**_patch_arrays(patch))
