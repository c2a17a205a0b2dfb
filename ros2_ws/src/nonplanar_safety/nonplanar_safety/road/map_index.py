"""Where on an OpenDRIVE map a vehicle is: road, lane, station, from its world pose.

:class:`MapIndex` holds a parsed map (:class:`~.opendrive.XodrSource`), its topology (:class:`~.xodr_map.XodrMap`)
and lane graph, and a k-d tree (:class:`scipy.spatial.cKDTree`) over the reference lines of all roads sampled every
:data:`INDEX_DS`. :meth:`MapIndex.locate` takes the roads whose reference line passes within :data:`SEARCH_RADIUS`
of the vehicle (at most :data:`MAX_CANDIDATE_ROADS`, nearest first), and on each the lanes driven in the
vehicle's direction that run through the whole road (a :class:`~.route.RouteStep` follows one lane from the road's
entry to its exit): it imports each such lane as a one-road route (cached), localizes the vehicle on it in the
lane's frame (:class:`~.lane_frame.LaneFrame`, :class:`~.localize.Localizer`) and returns the lane whose centre is
nearest (in lane widths), heading within 90 degrees of the lane's direction.

Not found: lanes that open inside a road without a lane link from its entry (the added lane of a merge), and
roads the importer refuses (named in :attr:`MapIndex.skipped`); a vehicle there is reported off the map.

Build time (``bench/bench_map.py``): parsing, topology, lane graph and the tree take about 0.35 s on CARLA
Town06 (200 roads, 3 MB); each lane imported for a query costs about 4 ms and is cached.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import OffRoadError, RoadError
from .lane_frame import LaneFrame
from .lane_graph import Continuation, continuations, lane_graph, lane_travels_forward
from .localize import Localizer, SurfacePose
from .opendrive import XodrSource
from .route import RouteStep
from .xodr_map import parse_xodr_map

__all__ = ['INDEX_DS', 'MAX_CANDIDATE_ROADS', 'SEARCH_RADIUS', 'MapIndex', 'MapLocation']

#: [m] spacing of the reference-line samples in the k-d tree: a lane centre lies within SEARCH_RADIUS of a sample
#: when it is within SEARCH_RADIUS - INDEX_DS / 2 of the reference line.
INDEX_DS = 1.0
#: [m] how far from a road's reference line the vehicle may be for the road to be a candidate: the outermost driving
#: lane of the public maps' widest roads is centred 14 m from it (CARLA Town06's six-lane roads), plus a lane.
SEARCH_RADIUS = 20.0
#: Most roads tried per query (nearest first): a junction of the public maps overlaps up to 24 connecting roads
#: around one point.
MAX_CANDIDATE_ROADS = 32
#: One-lane imports kept (each a few hundred kB of profiles at most).
_CACHE_SIZE = 256


@dataclass(frozen=True)
class MapLocation:
    """The vehicle on the map.

    Attributes:
        step: the road and lane it is in (the lane at the road's entry, the road's direction of travel).
        pose: its pose on that road in the lane's frame (:class:`~.lane_frame.LaneFrame` with s_offset 0): ``s``
            from the road's entry [m], ``y`` from the lane centre [m], ``theta_s``, ``n``.
        lane_width: the lane's width at the vehicle [m].
    """

    step: RouteStep
    pose: SurfacePose
    lane_width: float


class MapIndex:
    """A map and the spatial index to locate a vehicle on it (module docstring).

    Args:
        path: the .xodr file.

    Attributes:
        source, xmap, graph: the parsed file, its topology and its lane graph.
        skipped: ``road id -> reason`` for roads whose plan view could not be read (left out of the index).

    Raises:
        RoadError: the file cannot be read, or has no road the index can use.
    """

    def __init__(self, path: str | Path):
        from scipy.spatial import cKDTree

        self.source = XodrSource(path)
        self.xmap = parse_xodr_map(self.source.root, str(self.source.path))
        self.graph = lane_graph(self.xmap)
        self.skipped: dict[str, str] = {}
        points, owners = [], []
        for rid in self.source.road_ids:
            try:
                pv = self.source.plan_view(rid)
            except RoadError as exc:
                self.skipped[rid] = str(exc)
                continue
            s = np.linspace(0.0, pv.s_end, max(2, math.ceil(pv.s_end / INDEX_DS) + 1))
            ps = pv.evaluate(s)
            points.append(np.stack([ps.x, ps.y], axis=-1))
            owners += [rid] * s.size
        if not points:
            raise RoadError(f'{self.source.path}: no road of the map has a plan view the index can read')
        self._tree = cKDTree(np.concatenate(points))
        self._owner = np.array(owners)
        self._entries: dict[str, list[RouteStep]] = {}
        for rid, sec, lid in self.graph.nodes:
            r = self.xmap.roads[rid]
            fwd = lane_travels_forward(r, lid)
            if sec == (0 if fwd else len(r.sections) - 1):
                self._entries.setdefault(rid, []).append(RouteStep(rid, not fwd, lid))
        self._frames: OrderedDict[RouteStep, tuple[LaneFrame, Localizer] | str] = OrderedDict()

    def entry_steps(self, road_id: str) -> list[RouteStep]:
        """The steps of road ``road_id``: its lanes at the road's entry, each in its direction of travel (lanes of
        the lane graph's types)."""
        return list(self._entries.get(road_id, ()))

    def continuations(self, step: RouteStep) -> list[Continuation]:
        """The roads that can follow ``step``, straightest first (:func:`~.lane_graph.continuations`)."""
        return continuations(self.xmap, step, self.graph)

    def step_frame(self, step: RouteStep) -> LaneFrame:
        """The one-road route of ``step`` in its lane's frame (s_offset 0), cached; RoadError with the importer's
        message if it does not import."""
        got = self._lane(step)
        if isinstance(got, str):
            raise RoadError(got)
        return got[0]

    def _lane(self, step: RouteStep) -> tuple[LaneFrame, Localizer] | str:
        """(frame, localizer) of ``step``, or the reason it does not import; cached (least recently used out)."""
        if step in self._frames:
            self._frames.move_to_end(step)
            return self._frames[step]
        try:
            frame = LaneFrame(self.source.route_road([step]))
            got: tuple[LaneFrame, Localizer] | str = (frame, Localizer(frame, half_width=frame.half_width))
        except RoadError as exc:
            got = str(exc)
        self._frames[step] = got
        if len(self._frames) > _CACHE_SIZE:
            self._frames.popitem(last=False)
        return got

    def candidate_roads(self, xy) -> list[str]:
        """Roads whose reference line passes within SEARCH_RADIUS of the horizontal point ``xy`` (2,) [m], nearest
        first, at most MAX_CANDIDATE_ROADS."""
        hits = self._tree.query_ball_point(np.asarray(xy, float)[:2], SEARCH_RADIUS)
        if not hits:
            return []
        hits = np.asarray(hits)
        d = np.linalg.norm(self._tree.data[hits] - np.asarray(xy, float)[:2], axis=1)
        order = np.argsort(d, kind='stable')
        seen: dict[str, None] = {}
        for rid in self._owner[hits[order]]:
            seen.setdefault(str(rid), None)
            if len(seen) >= MAX_CANDIDATE_ROADS:
                break
        return list(seen)

    def locate(self, position, R_world_body) -> MapLocation:
        """The lane the vehicle at world ``position`` (3,) [m] with attitude ``R_world_body`` (3, 3) is in.

        Raises:
            OffRoadError: no lane of the map near the vehicle is driven in its direction with the vehicle on it.
        """
        p = np.asarray(position, float)
        best: tuple[float, MapLocation] | None = None
        roads = self.candidate_roads(p)
        for rid in roads:
            for step in self._entries.get(rid, ()):
                got = self._lane(step)
                if isinstance(got, str):
                    continue
                frame, loc = got
                loc.reset()
                try:
                    pose = loc.update(p, R_world_body)
                except OffRoadError:
                    continue
                if abs(pose.theta_s) >= 0.5 * math.pi:
                    continue
                width = float(frame.road.lane_width_at(np.array([frame.road_s(pose.s)]))[0])
                score = abs(pose.y) / max(0.5 * width, 1e-3)
                if best is None or score < best[0]:
                    best = (score, MapLocation(step, pose, width))
        if best is None:
            near = ', '.join(roads[:8]) or 'none'
            raise OffRoadError(
                f'vehicle at ({p[0]:.2f}, {p[1]:.2f}, {p[2]:.2f}) m is on no lane of {self.source.path.name} driven in '
                f'its direction (roads within {SEARCH_RADIUS:.0f} m: {near})'
            )
        return best[1]
