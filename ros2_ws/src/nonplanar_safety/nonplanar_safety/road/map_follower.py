"""Following a vehicle through an OpenDRIVE map: a window of route around it, rebuilt as it drives on.

A :class:`RouteWindow` is a short route (the road the vehicle came from, the one it is in, and the roads ahead
until at least ``ahead`` metres are covered) imported as one road (:meth:`~.opendrive.XodrSource.route_road`) and
seen in the followed lane's frame (:class:`~.lane_frame.LaneFrame`): station ``u``, lateral offset from the lane
centre. The next road after each one is the planned route's (``route``: :class:`~.route.RouteStep` values, e.g.
from :func:`~.lane_graph.shortest_route`) while the vehicle is on it, else the continuation that turns least
(:func:`~.lane_graph.continuations`, smallest heading change).

:meth:`MapFollower.advance` rebuilds the window from the road before the vehicle's once the vehicle has left the
window's second road or the window covers less than ``ahead`` in front of it. A road keeps its stations across
rebuilds: the new window's first road starts at the ``u`` it had in the old one, so a station names the same place
of the map in every window, and the same place has the same surface up to rounding (the lane frame does not depend
on the route's reference shift). A vehicle re-located after a jump (:meth:`MapFollower.start`) gets a new window
counted from ``u = 0`` at the entry of its road.

When the roads ahead do not import as one route (a joint where the followed lane does not continue), the window
ends before the first road that fails, and :attr:`RouteWindow.note` says why; so it does at a dead end, at the end
of a planned route without continuation, and after :data:`MAX_WINDOW_STEPS` roads.
"""

from __future__ import annotations

import bisect
from collections.abc import Sequence
from dataclasses import dataclass

from .errors import RoadError
from .lane_frame import LaneFrame
from .map_index import MapIndex, MapLocation
from .route import RouteStep

__all__ = ['MAX_WINDOW_STEPS', 'MapFollower', 'RouteWindow']

#: Most roads in one window: bounds the work of a rebuild on a map of very short roads (the public towns' junction
#: roads are 5-30 m: 150 m ahead take 5-15 roads).
MAX_WINDOW_STEPS = 40


@dataclass(frozen=True)
class RouteWindow:
    """A stretch of route as one surface.

    Attributes:
        steps: the roads, in driving order.
        starts: station ``u`` [m] of each road's entry, increasing; ``frame.s_max`` is the window's end.
        frame: the route road in its lane's frame, ``frame.s_min == starts[0]``.
        note: why the window ends where it does, when it ends before covering the look-ahead ('' otherwise).
    """

    steps: tuple[RouteStep, ...]
    starts: tuple[float, ...]
    frame: LaneFrame
    note: str = ''

    def step_index(self, u: float) -> int:
        """Index of the road that contains station ``u`` [m] (the first / last one beyond the window's ends)."""
        return max(0, min(bisect.bisect_right(self.starts, u) - 1, len(self.steps) - 1))

    @property
    def end(self) -> float:
        """Station of the window's end [m]."""
        return self.frame.s_max


class MapFollower:
    """Builds route windows on a map (module docstring).

    Args:
        index: the map.
        ahead: how far ahead of the vehicle a window reaches [m] (where the map allows).
        route: a planned route; empty: follow the lane, straightest at each junction.
    """

    def __init__(self, index: MapIndex, ahead: float, route: Sequence[RouteStep] = ()):
        if not ahead > 0.0:
            raise RoadError(f'MapFollower.ahead: expected a positive length, got {ahead!r}')
        self.index = index
        self.ahead = float(ahead)
        self.route = tuple(route)
        self._on_route = {(st.road_id, st.reverse): i for i, st in enumerate(self.route)}

    def next_step(self, step: RouteStep) -> RouteStep | None:
        """The road after ``step``: the planned one while on the route, else the straightest continuation; None at
        a dead end or at the end of the route where nothing continues."""
        i = self._on_route.get((step.road_id, step.reverse))
        if i is not None and i + 1 < len(self.route):
            return self.route[i + 1]
        options = self.index.continuations(step)
        return options[0].step if options else None

    def _length(self, step: RouteStep) -> float:
        return self.index.step_frame(step).road.s_max

    def _build(self, steps: list[RouteStep], u0: float, note: str) -> RouteWindow:
        """The window of ``steps`` from station ``u0``; the steps that do not import as one route are dropped from
        the first failing joint on (the note says so)."""
        n = len(steps)
        while True:
            try:
                road = self.index.source.route_road(steps[:n])
                break
            except RoadError as exc:
                if n <= 1:
                    raise
                n -= 1
                note = f'route ends before road {steps[n].road_id}: {exc}'
        starts, u = [], u0
        for st in steps[:n]:
            starts.append(u)
            u += self._length(st)
        return RouteWindow(tuple(steps[:n]), tuple(starts), LaneFrame(road, s_offset=u0), note)

    def window(
        self, behind: RouteStep | None, current: RouteStep, u_current: float, s_in_current: float
    ) -> RouteWindow:
        """A window from ``behind`` (the road before, or None) through ``current`` (whose entry has station
        ``u_current``, the vehicle ``s_in_current`` into it) and the roads ahead until ``ahead`` is covered.

        Raises:
            RoadError: ``current`` itself does not import.
        """
        steps = [] if behind is None else [behind]
        u0 = u_current - (self._length(behind) if behind is not None else 0.0)
        steps.append(current)
        covered = self._length(current) - s_in_current
        note = ''
        while covered < self.ahead:
            if len(steps) >= MAX_WINDOW_STEPS:
                note = f'window limited to {MAX_WINDOW_STEPS} roads'
                break
            nxt = self.next_step(steps[-1])
            if nxt is None:
                note = f'no road continues road {steps[-1].road_id} (dead end or end of the route)'
                break
            try:
                covered += self._length(nxt)
            except RoadError as exc:
                note = f'route ends before road {nxt.road_id}: {exc}'
                break
            steps.append(nxt)
        try:
            return self._build(steps, u0, note)
        except RoadError:
            if behind is None:
                raise
            return self.window(None, current, u_current, s_in_current)  # the joint from behind does not import

    def start(self, location: MapLocation) -> RouteWindow:
        """A fresh window around a vehicle located on the map (its road's entry at u = 0)."""
        return self.window(None, location.step, 0.0, location.pose.s)

    def relocate(self, window: RouteWindow | None, location: MapLocation) -> tuple[RouteWindow, float]:
        """A window for a vehicle located on the map, and its station on it [m]. When ``window`` contains the
        vehicle's road (a lane change, a short jump) the road keeps its stations, else a fresh window
        (:meth:`start`)."""
        if window is not None:
            for k, st in enumerate(window.steps):
                if (st.road_id, st.reverse) == (location.step.road_id, location.step.reverse):
                    behind = window.steps[k - 1] if k >= 1 else None
                    new = self.window(behind, location.step, window.starts[k], location.pose.s)
                    return new, window.starts[k] + location.pose.s
        new = self.start(location)
        return new, new.starts[new.steps.index(location.step)] + location.pose.s

    def needs_advance(self, window: RouteWindow, u: float) -> bool:
        """Whether the vehicle at station ``u`` [m] has left the window's second road, or the window covers less
        than ``ahead`` in front of it while it was not cut short (``note``)."""
        return window.step_index(u) >= 2 or (window.end - u < self.ahead and not window.note)

    def advance(self, window: RouteWindow, u: float) -> RouteWindow:
        """The next window for a vehicle at station ``u`` [m] of ``window``: from the road before the vehicle's."""
        k = window.step_index(u)
        behind = window.steps[k - 1] if k >= 1 else None
        return self.window(behind, window.steps[k], window.starts[k], u - window.starts[k])
