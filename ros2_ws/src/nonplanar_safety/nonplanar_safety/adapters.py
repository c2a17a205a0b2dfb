"""Conversions between the topic contract's codecs (:mod:`nonplanar_msgs_py`) and the core's types.

The one place a node module or the replay check turns a contract codec into a core object or back: the core
(:mod:`nonplanar_safety.road`, the planner, the EBD) imports no message types, and :mod:`nonplanar_msgs_py`
imports nothing of :mod:`nonplanar_safety`, so the conversions live here, above both.
"""

from __future__ import annotations

from nonplanar_msgs_py import RoadPatch

from .road.patch import PatchSamples

__all__ = ['patch_to_codec', 'codec_to_samples']


def patch_to_codec(samples: PatchSamples, stamp_ns: int, frame_id: str) -> RoadPatch:
    """The RoadPatch codec of sampled surface ``samples`` (stamp [ns], frame id); the arrays are not copied."""
    return RoadPatch(
        stamp_ns=stamp_ns,
        frame_id=frame_id,
        s=samples.s,
        y=samples.y,
        x=samples.x,
        xs=samples.xs,
        xy=samples.xy,
        xss=samples.xss,
        xsy=samples.xsy,
        xyy=samples.xyy,
    )


def codec_to_samples(patch: RoadPatch) -> PatchSamples:
    """The core's :class:`~nonplanar_safety.road.patch.PatchSamples` of a decoded RoadPatch (arrays not copied)."""
    return PatchSamples(
        s=patch.s, y=patch.y, x=patch.x, xs=patch.xs, xy=patch.xy, xss=patch.xss, xsy=patch.xsy, xyy=patch.xyy
    )
