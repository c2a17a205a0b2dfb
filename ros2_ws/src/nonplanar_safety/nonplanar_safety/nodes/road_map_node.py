"""road_map_node: publishes the road surface patch ahead of the vehicle, and the whole road once.

Subscribes ``odom`` to know where "ahead" is (warm-started localization on the surface).
Publishes ``road/patch`` (RoadPatch codec) at ``rate_hz`` and ``road/map`` (the whole road,
transient-local) once. Before the first odometry, and while odometry is stale or off the
road, the patch starts at the last known station (the road start at first) and a WARN
diagnostic says why. Invalid odometry (NaN/Inf, non-unit quaternion) is ignored (WARN); odometry
stamped in the future by more than ``odom_timeout`` (time went backwards: bag loop, sim reset) is
discarded (WARN) until fresh odometry arrives.

Parameters are checked as a whole (:func:`build_config`): a bad road, a patch grid over the contract's
``ROAD_PATCH_MAX_POINTS`` or a patch that does not reach the driving lane's centre is refused with the reason and
the node keeps its road; the whole road on ``road/map`` is coarsened to a multiple of ``map_resolution_s`` that fits
the limit (WARN).

The patch's stations lie on the road's own grid (``s_min`` + multiples of ``resolution_s``): it starts at the
grid station at or before ``lookbehind`` behind the vehicle and reaches at least ``lookahead`` ahead. So a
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
from dataclasses import dataclass

import numpy as np
from rclpy.node import Node
from scipy.spatial.transform import Rotation

from nonplanar_msgs_py import ROAD_PATCH_MAX_POINTS, DiagnosticEntry, OdometryState

from ..adapters import patch_to_codec
from ..road import Localizer, OffRoadError, Road, RoadError, road_from_args, sample_patch
from ..road.patch import patch_start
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


@dataclass(frozen=True)
class RoadMapConfig:
    """The node's configuration. ``map_ds`` is the station spacing of ``road/map`` actually used: the
    requested ``map_ds_requested`` (``map_resolution_s``), coarsened to a multiple of it when the whole road
    at that spacing would exceed ``ROAD_PATCH_MAX_POINTS`` (a WARN says so)."""

    road: Road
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

    @property
    def map_coarsened(self) -> bool:
        return self.map_ds != self.map_ds_requested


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


def build_config(v: dict) -> RoadMapConfig:
    """The configuration of parameter values ``v``, or ValueError (RoadError) with the reason.

    Refused besides an invalid road (:func:`~nonplanar_safety.road.road_from_args`): a patch grid of more than
    ``ROAD_PATCH_MAX_POINTS`` points (the contract's limit; lookahead + lookbehind + resolution_s, at most the
    road length, by 2 half_width, at resolution_s x resolution_y), a road too short for two stations at
    resolution_s or map_resolution_s, and a patch half_width that does not reach the driving lane's centre
    (the vehicle could never be localized on the patch).
    """
    params = v['road_params'].split() if v['road_params'].strip() else None
    road = road_from_args(v['road'], v['road_id'], v['lane'], params)
    ds, dy, half_width, map_ds = v['resolution_s'], v['resolution_y'], v['half_width'], v['map_resolution_s']
    span = road.s_max - road.s_min
    for name, step in (('resolution_s', ds), ('map_resolution_s', map_ds)):
        if span < step:
            raise RoadError(
                f'{name}: {step} m is longer than road {road.name!r} ({span:.6g} m): a patch needs two stations'
            )
    length = min(v['lookahead'] + v['lookbehind'] + ds, span)
    ns, ny = patch_grid_shape(length, ds, half_width, dy)
    if ns * ny > ROAD_PATCH_MAX_POINTS:
        raise RoadError(
            f'lookahead / lookbehind / resolution_s / half_width / resolution_y: a patch of {length:.6g} m x '
            f'{2 * half_width:.6g} m at {ds} m x {dy} m has {ns} x {ny} = {ns * ny} points, more than the RoadPatch '
            f'limit of {ROAD_PATCH_MAX_POINTS} (nonplanar_msgs_py.ROAD_PATCH_MAX_POINTS)'
        )
    probe = np.linspace(road.s_min, road.s_max, max(2, math.ceil(span) + 1))
    lane_reach = float(np.max(np.abs(road.lane_center_y(probe))))
    if lane_reach > half_width:
        raise RoadError(
            f'half_width: the patch ({half_width} m) does not reach the centre of the driving lane of road '
            f'{road.name!r} (|y| up to {lane_reach:.3f} m): the vehicle could not be localized on it'
        )
    map_used = map_ds
    if patch_grid_shape(span, map_ds, half_width, dy)[0] * ny > ROAD_PATCH_MAX_POINTS:
        map_used = _coarse_map_ds(span, map_ds, ny)
    return RoadMapConfig(
        road=road,
        lookahead=v['lookahead'],
        lookbehind=v['lookbehind'],
        ds=ds,
        dy=dy,
        half_width=half_width,
        map_ds=map_used,
        rate_hz=v['rate_hz'],
        odom_timeout=v['odom_timeout'],
        frame_id=v['frame_id'],
        sample_window=v['sample_window'],
        map_ds_requested=map_ds,
    )


class RoadMapNode(GuardedCallbacksMixin, LeanEventsMixin, Node):
    def __init__(self, **kwargs):
        super().__init__('road_map_node', **kwargs)
        self.params = ParameterSet(self, PARAMS, build_config, on_change=self._reconfigure)
        self._diag_pub = diagnostics_publisher(self)
        self._patch_pub = contract_publisher(self, 'road_patch')
        self._map_pub = contract_publisher(self, 'road_map')
        self._sampled = SampledInputs(self, self.params.config.sample_window)
        contract_subscription(self, 'odom', self._on_odom, callback_group=self._sampled)  # 100 Hz, read at 10 Hz
        self._timer = None
        self._reconfigure(self.params.config)

    # ------------------------------------------------------------------ configuration
    def _reconfigure(self, cfg: RoadMapConfig) -> None:
        self.cfg = cfg
        self._localizer = Localizer(cfg.road, half_width=cfg.road.half_width)
        self._s = cfg.road.s_min
        self._odom_stamp_ns: int | None = None
        self._pending_odom: OdometryState | None = None
        self._odom_problem = 'no odometry received yet'
        if self._timer is not None:
            self.destroy_timer(self._timer)
        self._timer = self._sampled.timer = self.create_timer(1.0 / cfg.rate_hz, self._publish_patch)
        self._sampled.window_ns = round(cfg.sample_window * 1e9)
        if cfg.map_coarsened:
            self.get_logger().warning(
                f'road/map: map_resolution_s {cfg.map_ds_requested} m coarsened to {cfg.map_ds} m: the whole road '
                f'{cfg.road.name!r} ({cfg.road.s_max - cfg.road.s_min:.0f} m) at {cfg.map_ds_requested} m would '
                f'exceed the RoadPatch limit of {ROAD_PATCH_MAX_POINTS} points'
            )
        whole = sample_patch(
            cfg.road, cfg.road.s_min, cfg.road.s_max - cfg.road.s_min, cfg.map_ds, cfg.half_width, cfg.dy
        )
        self.get_logger().info(
            f'road {cfg.road.name!r}: s in [{cfg.road.s_min:.1f}, {cfg.road.s_max:.1f}] m, '
            f'patch {cfg.lookahead:.0f} m ahead at {cfg.rate_hz:.1f} Hz'
        )
        self._map_pub.publish(patch_to_codec(whole, self._now_ns(), cfg.frame_id).to_msg())

    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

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
        try:
            pose = self._localizer.update(odom.position, Rotation.from_quat(odom.orientation).as_matrix())
        except OffRoadError as exc:
            self._localizer.reset()
            self._odom_problem = f'vehicle is off the road: {exc}'
            return
        self._s = pose.s
        self._odom_stamp_ns = odom.stamp_ns
        self._odom_problem = ''

    def _publish_patch(self) -> None:
        self._sampled.consumed()
        cfg, now = self.cfg, self._now_ns()
        self._localize_pending()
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
        start = patch_start(cfg.road, self._s - cfg.lookbehind, cfg.ds)
        try:
            length = cfg.lookahead + cfg.lookbehind + cfg.ds  # >= lookahead ahead of the vehicle from a grid start
            samples = sample_patch(cfg.road, start, length, cfg.ds, cfg.half_width, cfg.dy)
        except RoadError as exc:
            publish_diagnostics(self, self._diag_pub, now, [DiagnosticEntry('patch', DiagnosticEntry.ERROR, str(exc))])
            return
        self._patch_pub.publish(patch_to_codec(samples, now, cfg.frame_id).to_msg())
        level = DiagnosticEntry.WARN if problem else DiagnosticEntry.OK
        publish_diagnostics(
            self,
            self._diag_pub,
            now,
            [
                DiagnosticEntry(
                    'patch',
                    level,
                    problem or 'following odometry',
                    values=(
                        ('road', cfg.road.name),
                        ('s_vehicle_m', f'{self._s:.2f}'),
                        ('patch_s_start_m', f'{samples.s[0]:.2f}'),
                        ('patch_s_end_m', f'{samples.s[-1]:.2f}'),
                    ),
                )
            ],
        )

    def on_callback_fault(self, where: str, exc: Exception) -> None:
        """A callback raised (contained by :mod:`nonplanar_safety.nodes.guard`): an ERROR diagnostic."""
        entry = fault_entry('patch', where, exc, 'patch kept at the last station')
        publish_diagnostics(self, self._diag_pub, self.get_clock().now().nanoseconds, [entry])


def main(args=None) -> int:
    return run_node(RoadMapNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
