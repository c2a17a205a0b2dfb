"""road_map_node: publishes the road surface patch ahead of the vehicle, and the road around it.

Subscribes ``odom`` to know where "ahead" is (warm-started localization on the surface).
Publishes ``road/patch`` (RoadPatch codec) at ``rate_hz`` and ``road/map`` (transient-local): the whole road once,
or with ``follow_map`` the route window around the vehicle each time it changes. Before the first odometry, and
while odometry is stale or off the road, the patch starts at the last known station (the road start at first)
and a WARN diagnostic says why. Invalid odometry (NaN/Inf, non-unit quaternion) is ignored (WARN); odometry
stamped in the future by more than ``odom_timeout`` (time went backwards: bag loop, sim reset) is discarded
(WARN) until fresh odometry arrives.

**The patch is in the followed lane's frame** (:class:`~nonplanar_safety.road.lane_frame.LaneFrame`): its y is
the offset from the lane centre, so y = 0 is the lane the planner follows (safety_node plans its stages along the
patch's y = 0), and its half width is ``half_width`` or less where the road's surface ends sooner
(``road.half_width`` minus the lane centre's largest offset). On the built-in roads the lane centre is the
reference line and nothing changes.

**One road** (default): ``road`` with ``road_params``, or an .xodr file with ``road_id`` (one id, or a route of
ids through junctions) and ``lane``.

**A whole map** (``follow_map``, .xodr): the node builds a map index (:class:`~nonplanar_safety.road.map_index.
MapIndex`) in a worker thread, locates the vehicle on it (road, lane, station) from odometry, and keeps a route
window around it (:class:`~nonplanar_safety.road.map_follower.MapFollower`): the road behind, the road it is in
and the roads ahead, following its lane and at each junction the connection that turns least, or the planned
route ``route_from`` -> ``route_to`` (shortest lane route) while the vehicle is on it. Windows are rebuilt in the
worker as the vehicle drives on; a road keeps its stations across rebuilds, so consecutive patches agree where
they overlap. The timer never waits for the worker: while the index is built or the vehicle is located it
publishes a WARN diagnostic and, once a window exists, patches from the current one. A vehicle that leaves the
window (a jump: teleport, re-localization upstream) or its lane (by more than :data:`LANE_CHANGE_FRACTION` of the
lane width) is located again on the whole map. The worker is a thread of the node's process and shares the
interpreter lock with the executor: it runs at full speed while the executor waits between callbacks (at 1 kHz
of odometry the first window comes 0.1 s after the first message), and slows to a crawl only when the executor
never waits (a message ready at every wake: the first window then took 18 s).

Parameters are checked as a whole (:func:`build_config`): a bad road, a patch grid over the contract's
``ROAD_PATCH_MAX_POINTS`` or a followed lane outside the road's surface is refused with the reason and the node
keeps its road; the whole road on ``road/map`` is coarsened to a multiple of ``map_resolution_s`` that fits the
limit (WARN). With ``follow_map`` the map file is read in the worker: a map that does not load gives an ERROR
diagnostic every cycle.

The patch's stations lie on a fixed grid (multiples of ``resolution_s`` from the road's start; with
``follow_map`` from u = 0 of the window's stations): it starts at the grid station at or before ``lookbehind``
behind the vehicle and reaches at least ``lookahead`` ahead. So a
station's samples do not depend on where the vehicle was when the patch was cut: consecutive patches give
the consumers the same surface where they overlap, and a run repeats exactly even when the odometry a
patch was cut from differs by a step. It is also more accurate: the built-in roads' breakpoints (line ->
arc joints at 40 and 60 m on the uturn) then fall on patch stations instead of inside a cell, where the C2
interpolant smears the curvature step: on the uturn approach the planner's correction on a grid-aligned
patch is within 0.2 % of the one on the exact road, on patches cut at other offsets -0.1 to +4.4 % off
(worst with the joints 0.2-0.3 m into a cell; ``tests/nodes/test_road_map_node.py``); before, the
correction jumped by 300-500 N from patch to patch in the demo.
"""

from __future__ import annotations

import math
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from rclpy.node import Node
from scipy.spatial.transform import Rotation

from nonplanar_msgs_py import ROAD_PATCH_MAX_POINTS, DiagnosticEntry, OdometryState

from ..adapters import patch_to_codec
from ..road import Localizer, OffRoadError, Road, RoadError, is_xodr, road_from_args, sample_patch
from ..road.lane_frame import LaneFrame
from ..road.lane_graph import shortest_route
from ..road.map_follower import MapFollower, RouteWindow
from ..road.map_index import MapIndex
from ..road.opendrive import parse_lane_id
from .diagnostics import diagnostics_publisher, publish_diagnostics
from .endpoints import LeanEventsMixin, SampledInputs, contract_publisher, contract_subscription
from .guard import GuardedCallbacksMixin, fault_entry
from .parameters import HARDWARE_ID_PARAM, ParameterSet, ParamSpec
from .plausibility import check_frame
from .runtime import run_node

PARAMS = (
    ParamSpec('road', 'uturn', 'Built-in road name (straight, flat_turn, banked_turn, crest, uturn) or road YAML path'),
    ParamSpec('road_params', '', "Road parameter overrides 'key=value' separated by spaces, e.g. 'radius=30'"),
    ParamSpec('road_id', '', "OpenDRIVE (.xodr) road: road id, or a route of ids '1,2,3' ('' = not an .xodr)"),
    ParamSpec('lane', '', "OpenDRIVE (.xodr) road: lane id whose centre is followed, e.g. '-1'"),
    ParamSpec(
        'follow_map',
        False,
        'OpenDRIVE (.xodr) map: follow the vehicle through the whole map (its lane, straightest at each junction, '
        'or the route_from -> route_to route) instead of one road; road_id and lane must be empty',
    ),
    ParamSpec('route_from', '', "follow_map: start of a planned route 'ROAD:LANE' (lane at the road's entry), or ''"),
    ParamSpec('route_to', '', "follow_map: goal of the planned route 'ROAD:LANE', or ''"),
    ParamSpec('lookahead', 150.0, 'Patch length ahead of the vehicle [m]', lo=2.0, hi=2000.0),
    ParamSpec('lookbehind', 10.0, 'Patch start behind the vehicle [m] (so that the patch covers it)', lo=0.0, hi=100.0),
    ParamSpec('resolution_s', 1.0, 'Patch station spacing ds [m]', lo=0.05, hi=20.0),
    ParamSpec('resolution_y', 0.5, 'Patch lateral spacing dy [m]', lo=0.05, hi=5.0),
    ParamSpec('half_width', 6.0, 'Patch lateral half width [m]', lo=0.1, hi=50.0),
    ParamSpec('map_resolution_s', 2.0, 'Station spacing of the whole-road message on road/map [m]', lo=0.1, hi=50.0),
    ParamSpec('rate_hz', 10.0, 'Patch publish rate [Hz]', lo=0.1, hi=200.0),
    ParamSpec(
        'odom_timeout',
        0.5,
        'Odometry older than this is stale [s]; 0.5: 5 patch periods at 10 Hz, 25-50 periods of 50-100 Hz odometry '
        '(a stale one only holds the patch at the last station)',
        lo=0.01,
        hi=60.0,
    ),
    ParamSpec(
        'sample_window',
        0.02,
        'On sim time, read odom only this long before a patch is due [s] (SampledInputs); 0 = every message',
        lo=0.0,
        hi=1.0,
    ),
    ParamSpec('frame_id', 'map', 'World frame of the patch', read_only=True),
    HARDWARE_ID_PARAM,
)


#: A vehicle whose centre is further from the followed lane's centre than this share of the lane's width has
#: left the lane (0.5: on its border): with ``follow_map`` it is located again, in the lane it is now in.
LANE_CHANGE_FRACTION = 0.6
#: [m] the route window reaches this far beyond the patch's end, so that a rebuild is due before the patch would
#: be cut short (at 30 m/s a rebuild of 5-15 roads, 20-60 ms, is done within 2 m of travel).
WINDOW_MARGIN = 30.0


@dataclass(frozen=True)
class RoadMapConfig:
    """The node's configuration.

    ``road`` is the one road (None with ``follow_map``: the map at ``map_path`` is read by the node's worker, and
    ``route_ends`` are the planned route's (start, goal) lanes, or None). ``map_ds`` is the station spacing of
    ``road/map`` actually used for the one road: the requested ``map_ds_requested`` (``map_resolution_s``),
    coarsened to a multiple of it when the whole road at that spacing would exceed ``ROAD_PATCH_MAX_POINTS`` (a
    WARN says so); with ``follow_map`` each window is coarsened the same way when it is published."""

    road: Road | None
    lookahead: float
    lookbehind: float
    ds: float
    dy: float
    half_width: float
    map_ds: float
    rate_hz: float
    odom_timeout: float
    frame_id: str
    sample_window: float
    map_ds_requested: float
    map_path: str = ''
    route_ends: tuple[tuple[str, int], tuple[str, int]] | None = None

    @property
    def map_coarsened(self) -> bool:
        return self.map_ds != self.map_ds_requested

    @property
    def follow_map(self) -> bool:
        return self.road is None


def patch_grid_shape(length: float, ds: float, half_width: float, dy: float) -> tuple[int, int]:
    """(stations, lateral offsets) of the grid :func:`~nonplanar_safety.road.sample_patch` builds for a patch of
    ``length`` [m] at ``ds`` [m] and ``half_width`` [m] at ``dy`` [m] (same rounding)."""
    return math.floor(length / ds + 1e-9) + 1, 2 * math.ceil(half_width / dy - 1e-9) + 1


def _coarse_map_ds(span: float, requested: float, ny: int) -> float:
    """The smallest multiple of ``requested`` [m] at which ``span`` [m] of road fits ROAD_PATCH_MAX_POINTS."""
    ns_max = ROAD_PATCH_MAX_POINTS // ny  # >= 2: the patch check allows at most MAX / 2 offsets
    k = max(1, math.ceil(span / ((ns_max - 1) * requested)))
    while patch_grid_shape(span, k * requested, 0.0, 1.0)[0] > ns_max:  # rounding of the station count
        k += 1
    return k * requested


def map_spacing(span: float, requested: float, half_width: float, dy: float) -> float:
    """Station spacing [m] of ``span`` [m] of road on ``road/map``: ``requested``, or the smallest multiple of it
    that fits ROAD_PATCH_MAX_POINTS."""
    ns, ny = patch_grid_shape(span, requested, half_width, dy)
    if ns * ny > ROAD_PATCH_MAX_POINTS:
        return _coarse_map_ds(span, requested, ny)
    return requested


def parse_route_end(text: str, name: str) -> tuple[str, int]:
    """``'ROAD:LANE'`` -> (road id, lane id); RoadError naming the parameter."""
    rid, sep, lane = text.strip().rpartition(':')
    if not sep or not rid.strip():
        raise RoadError(f"{name}: expected 'ROAD:LANE' (a road id and a nonzero lane id, e.g. '12:-1'), got {text!r}")
    try:
        lid = parse_lane_id(lane.strip())
    except RoadError as exc:
        raise RoadError(f'{name}: {exc}') from None
    return rid.strip(), int(lid)  # type: ignore[arg-type]


def _check_patch_size(length: float, ds: float, half_width: float, dy: float) -> None:
    ns, ny = patch_grid_shape(length, ds, half_width, dy)
    if ns * ny > ROAD_PATCH_MAX_POINTS:
        raise RoadError(
            f'lookahead / lookbehind / resolution_s / half_width / resolution_y: a patch of {length:.6g} m x '
            f'{2 * half_width:.6g} m at {ds} m x {dy} m has {ns} x {ny} = {ns * ny} points, more than the RoadPatch '
            f'limit of {ROAD_PATCH_MAX_POINTS} (nonplanar_msgs_py.ROAD_PATCH_MAX_POINTS)'
        )


def _follow_map_config(v: dict) -> RoadMapConfig:
    """build_config with ``follow_map``: the parameters are checked here, the map itself by the worker."""
    if not is_xodr(v['road']):
        raise RoadError(f'follow_map: road must be an OpenDRIVE .xodr map file, got {v["road"]!r}')
    if not Path(v['road']).is_file():
        raise RoadError(f'road: no map file {v["road"]!r}')
    for name in ('road_id', 'lane', 'road_params'):
        if v[name].strip():
            raise RoadError(
                f'{name}: must be empty with follow_map (the node finds the road and lane from odometry; a planned '
                'route is route_from / route_to)'
            )
    ends = None
    if v['route_from'].strip() or v['route_to'].strip():
        ends = (parse_route_end(v['route_from'], 'route_from'), parse_route_end(v['route_to'], 'route_to'))
    ds, dy, half_width = v['resolution_s'], v['resolution_y'], v['half_width']
    _check_patch_size(v['lookahead'] + v['lookbehind'] + ds, ds, half_width, dy)
    return RoadMapConfig(
        road=None, map_ds=v['map_resolution_s'], map_path=v['road'], route_ends=ends, **_common_config(v)
    )


def _common_config(v: dict) -> dict:
    """The RoadMapConfig fields both modes take from the parameter values as they are."""
    return {
        'lookahead': v['lookahead'],
        'lookbehind': v['lookbehind'],
        'ds': v['resolution_s'],
        'dy': v['resolution_y'],
        'half_width': v['half_width'],
        'rate_hz': v['rate_hz'],
        'odom_timeout': v['odom_timeout'],
        'frame_id': v['frame_id'],
        'sample_window': v['sample_window'],
        'map_ds_requested': v['map_resolution_s'],
    }


def build_config(v: dict) -> RoadMapConfig:
    """The configuration of parameter values ``v``, or ValueError (RoadError) with the reason.

    Refused besides an invalid road (:func:`~nonplanar_safety.road.road_from_args`): a patch grid of more than
    ``ROAD_PATCH_MAX_POINTS`` points (the contract's limit; lookahead + lookbehind + resolution_s, at most the
    road length, by 2 half_width, at resolution_s x resolution_y), a road too short for two stations at
    resolution_s or map_resolution_s, and a followed lane whose centre is not inside the road's surface. With
    ``follow_map``: a road that is not an .xodr file, road_id / lane / road_params given, a malformed
    route_from / route_to; route_from / route_to without follow_map.
    """
    if v['follow_map']:
        return _follow_map_config(v)
    if v['route_from'].strip() or v['route_to'].strip():
        raise RoadError('route_from / route_to: only with follow_map (a route of one road is road_id)')
    params = v['road_params'].split() if v['road_params'].strip() else None
    road = road_from_args(v['road'], v['road_id'], v['lane'], params)
    ds, dy, half_width, map_ds = v['resolution_s'], v['resolution_y'], v['half_width'], v['map_resolution_s']
    span = road.s_max - road.s_min
    for name, step in (('resolution_s', ds), ('map_resolution_s', map_ds)):
        if span < step:
            raise RoadError(
                f'{name}: {step} m is longer than road {road.name!r} ({span:.6g} m): a patch needs two stations'
            )
    _check_patch_size(min(v['lookahead'] + v['lookbehind'] + ds, span), ds, half_width, dy)
    LaneFrame(road)  # the followed lane inside the surface (RoadError otherwise)
    return RoadMapConfig(road=road, map_ds=map_spacing(span, map_ds, half_width, dy), **_common_config(v))


@dataclass(frozen=True)
class _MapSession:
    """What the worker built for a ``follow_map`` configuration: the index and the follower."""

    index: MapIndex
    follower: MapFollower


@dataclass(frozen=True)
class _NewWindow:
    """A worker's result: the window and the vehicle's station and lane offset on it."""

    window: RouteWindow
    u: float
    y: float


def _load_map(cfg: RoadMapConfig) -> _MapSession:
    """The worker's job for a new ``follow_map`` configuration (RoadError: the map or the route is unusable)."""
    index = MapIndex(cfg.map_path)
    route = shortest_route(index.xmap, *cfg.route_ends, index.graph) if cfg.route_ends else ()
    return _MapSession(index, MapFollower(index, cfg.lookahead + cfg.ds + WINDOW_MARGIN, route))


def _locate(session: _MapSession, window: RouteWindow | None, position, R) -> _NewWindow:
    """The worker's job: locate the vehicle on the map, and a window for it (the stations of ``window`` kept for a
    road it contains)."""
    loc = session.index.locate(position, R)
    new, u = session.follower.relocate(window, loc)
    return _NewWindow(new, u, loc.pose.y)


def _advance(session: _MapSession, window: RouteWindow, u: float, y: float) -> _NewWindow:
    return _NewWindow(session.follower.advance(window, u), u, y)


class RoadMapNode(GuardedCallbacksMixin, LeanEventsMixin, Node):
    def __init__(self, **kwargs):
        super().__init__('road_map_node', **kwargs)
        # one worker: map index builds and window rebuilds run there, never in a callback (module docstring)
        self._worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix='road_map_worker')
        self._job: Future | None = None
        self._generation = 0
        self.params = ParameterSet(self, PARAMS, build_config, on_change=self._reconfigure)
        self._diag_pub = diagnostics_publisher(self)
        self._patch_pub = contract_publisher(self, 'road_patch')
        self._map_pub = contract_publisher(self, 'road_map')
        self._sampled = SampledInputs(self, self.params.config.sample_window)
        contract_subscription(self, 'odom', self._on_odom, callback_group=self._sampled)  # 100 Hz, read at 10 Hz
        self._timer = None
        self._reconfigure(self.params.config)

    def destroy_node(self):
        self._generation += 1  # a job still running is ignored
        self._worker.shutdown(wait=False, cancel_futures=True)
        return super().destroy_node()

    # ------------------------------------------------------------------ configuration
    def _reconfigure(self, cfg: RoadMapConfig) -> None:
        self.cfg = cfg
        self._generation += 1
        self._job = None
        self._session: _MapSession | None = None
        self._window: RouteWindow | None = None
        self._map_state = ''  # follow_map: why there is no patch yet ('' once there is a window)
        self._map_error = ''
        self._s = 0.0
        self._odom_stamp_ns: int | None = None
        self._pending_odom: OdometryState | None = None
        self._odom_problem = 'no odometry received yet'
        if self._timer is not None:
            self.destroy_timer(self._timer)
        self._timer = self._sampled.timer = self.create_timer(1.0 / cfg.rate_hz, self._publish_patch)
        self._sampled.window_ns = round(cfg.sample_window * 1e9)
        if cfg.follow_map:
            self._frame: LaneFrame | None = None
            self._localizer: Localizer | None = None
            self._map_state = f'building the map index of {Path(cfg.map_path).name}'
            self._submit(_load_map, cfg)
            self.get_logger().info(
                f'map {cfg.map_path}: following the vehicle'
                + (f' on the route {cfg.route_ends[0]} -> {cfg.route_ends[1]}' if cfg.route_ends else '')
                + f', patch {cfg.lookahead:.0f} m ahead at {cfg.rate_hz:.1f} Hz'
            )
            return
        road = cfg.road
        self._frame = LaneFrame(road)
        self._localizer = Localizer(self._frame, half_width=self._frame.half_width)
        self._s = self._frame.s_min
        if cfg.map_coarsened:
            self.get_logger().warning(
                f'road/map: map_resolution_s {cfg.map_ds_requested} m coarsened to {cfg.map_ds} m: the whole road '
                f'{road.name!r} ({road.s_max - road.s_min:.0f} m) at {cfg.map_ds_requested} m would '
                f'exceed the RoadPatch limit of {ROAD_PATCH_MAX_POINTS} points'
            )
        self.get_logger().info(
            f'road {road.name!r}: s in [{road.s_min:.1f}, {road.s_max:.1f}] m, '
            f'patch {cfg.lookahead:.0f} m ahead at {cfg.rate_hz:.1f} Hz'
        )
        self._publish_whole(self._frame, cfg.map_ds)

    def _publish_whole(self, frame: LaneFrame, map_ds: float) -> None:
        cfg = self.cfg
        hw = min(cfg.half_width, frame.half_width)
        whole = sample_patch(frame, frame.s_min, frame.s_max - frame.s_min, map_ds, hw, cfg.dy)
        self._map_pub.publish(patch_to_codec(whole, self._now_ns(), cfg.frame_id).to_msg())

    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    # ------------------------------------------------------------------ the worker
    def _submit(self, fn, *args) -> None:
        """Run ``fn(*args)`` in the worker unless a job is running (one at a time; the next cycle asks again)."""
        if self._job is not None:
            return
        generation = self._generation
        future = self._worker.submit(fn, *args)
        future.generation = generation  # type: ignore[attr-defined]
        self._job = future

    def _collect_job(self) -> None:
        """Take a finished job's result (a job of an older configuration is dropped)."""
        job = self._job
        if job is None or not job.done():
            return
        self._job = None
        if getattr(job, 'generation', None) != self._generation:
            return
        exc = job.exception()
        result = None if exc is not None else job.result()
        if isinstance(result, _MapSession):
            self._session = result
            self._map_state = 'locating the vehicle on the map (waiting for odometry)'
        elif isinstance(result, _NewWindow):
            self._set_window(result)
        elif self._session is None:  # the map did not load, or the planned route is not a route of it
            self._map_error = f'map or route not usable: {exc}'
        elif isinstance(exc, OffRoadError):
            self._odom_problem = f'vehicle is not on the map: {exc}'
        else:
            self._odom_problem = f'route window not built: {exc}'

    def _set_window(self, new: _NewWindow) -> None:
        cfg = self.cfg
        self._window = new.window
        self._frame = new.window.frame
        self._localizer = Localizer(self._frame, half_width=self._frame.half_width)
        self._localizer.warm_start(new.u, new.y)
        self._s = new.u
        self._map_state = ''
        span = self._frame.s_max - self._frame.s_min
        self._publish_whole(self._frame, map_spacing(span, cfg.map_ds_requested, cfg.half_width, cfg.dy))

    # ------------------------------------------------------------------ callbacks
    def _on_odom(self, msg) -> None:
        """Validate at once; localize only when a patch is due (10 Hz), not at the odometry rate."""
        try:
            odom = OdometryState.from_msg(msg)
            # a pose in odom / utm / camera is not a pose on this map
            check_frame('odometry', 'header.frame_id', odom.frame_id, self.cfg.frame_id)
        except ValueError as exc:  # a CodecError, or another frame (check_frame)
            self._localize_pending()  # the valid odometry before it still counts
            self._odom_problem = f'invalid odometry ignored: {exc}'
            return
        self._pending_odom = odom

    def _localize_pending(self) -> None:
        odom, self._pending_odom = self._pending_odom, None
        if odom is None:
            return
        R = Rotation.from_quat(odom.orientation).as_matrix()
        if self._localizer is None:  # follow_map, no window yet
            if self._session is not None:
                self._map_state = 'locating the vehicle on the map'
                self._submit(_locate, self._session, None, odom.position, R)
            return
        try:
            pose = self._localizer.update(odom.position, R)
        except OffRoadError as exc:
            self._localizer.reset()
            if self._session is not None:
                self._odom_problem = f'vehicle left the route window, locating it on the map: {exc}'
                self._submit(_locate, self._session, self._window, odom.position, R)
            else:
                self._odom_problem = f'vehicle is off the road: {exc}'
            return
        self._s = pose.s
        self._odom_stamp_ns = odom.stamp_ns
        self._odom_problem = ''
        if self._session is None or self._window is None:
            return
        width = float(self._frame.road.lane_width_at(np.array([self._frame.road_s(pose.s)]))[0])
        if abs(pose.y) > LANE_CHANGE_FRACTION * width:
            self._submit(_locate, self._session, self._window, odom.position, R)
        elif self._session.follower.needs_advance(self._window, pose.s):
            self._submit(_advance, self._session, self._window, pose.s, pose.y)

    def _publish_patch(self) -> None:
        self._sampled.consumed()
        cfg, now = self.cfg, self._now_ns()
        self._collect_job()
        self._localize_pending()
        if self._frame is None:  # follow_map: no window yet
            level = DiagnosticEntry.ERROR if self._map_error else DiagnosticEntry.WARN
            message = self._map_error or self._map_state + (f'; {self._odom_problem}' if self._odom_problem else '')
            publish_diagnostics(self, self._diag_pub, now, [DiagnosticEntry('patch', level, f'no patch: {message}')])
            return
        problem = self._odom_problem
        age = None if self._odom_stamp_ns is None else (now - self._odom_stamp_ns) * 1e-9
        if not problem and age is not None and age < -cfg.odom_timeout:
            # Time went backwards (bag loop, sim reset): an odometry stamp from the future would never go stale.
            self._odom_stamp_ns = None
            self._localizer.reset()
            problem = self._odom_problem = (
                f'odometry stamped {-age:.2f} s in the future (time went backwards): odometry reset'
            )
        elif not problem and age is not None and age > cfg.odom_timeout:
            problem = f'odometry stale ({age:.2f} s > {cfg.odom_timeout} s)'
        frame = self._frame
        start = patch_grid_start(frame, self._s - cfg.lookbehind, cfg.ds)
        try:
            length = cfg.lookahead + cfg.lookbehind + cfg.ds  # >= lookahead ahead of the vehicle from a grid start
            hw = min(cfg.half_width, frame.half_width)
            samples = sample_patch(frame, start, length, cfg.ds, hw, cfg.dy)
        except RoadError as exc:
            publish_diagnostics(self, self._diag_pub, now, [DiagnosticEntry('patch', DiagnosticEntry.ERROR, str(exc))])
            return
        self._patch_pub.publish(patch_to_codec(samples, now, cfg.frame_id).to_msg())
        level = DiagnosticEntry.WARN if problem else DiagnosticEntry.OK
        values = [
            ('road', frame.name),
            ('s_vehicle_m', f'{self._s:.2f}'),
            ('patch_s_start_m', f'{samples.s[0]:.2f}'),
            ('patch_s_end_m', f'{samples.s[-1]:.2f}'),
        ]
        if self._window is not None:
            w = self._window
            values += [('route_step', str(w.steps[w.step_index(self._s)])), ('window', ' '.join(map(str, w.steps)))]
            if w.note:
                values.append(('window_end', w.note))
        publish_diagnostics(
            self,
            self._diag_pub,
            now,
            [DiagnosticEntry('patch', level, problem or 'following odometry', values=tuple(values))],
        )

    def on_callback_fault(self, where: str, exc: Exception) -> None:
        """A callback raised (contained by :mod:`nonplanar_safety.nodes.guard`): an ERROR diagnostic."""
        entry = fault_entry('patch', where, exc, 'patch kept at the last station')
        publish_diagnostics(self, self._diag_pub, self.get_clock().now().nanoseconds, [entry])


def patch_grid_start(frame: LaneFrame, u: float, ds: float) -> float:
    """The patch's first station for a vehicle's ``u - lookbehind`` [m]: the multiple of ``ds`` (from u = 0: the
    road's start, or on a map the stations a road keeps across window rebuilds) at or before ``u``, kept where a
    patch of at least two stations fits, and not before the frame's start (then the start itself)."""
    k = math.floor(u / ds)
    k_max = math.floor(frame.s_max / ds) - 2
    start = min(k, k_max) * ds
    return start if start >= frame.s_min else frame.s_min


def main(args=None) -> int:
    return run_node(RoadMapNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
