"""Whole OpenDRIVE maps: map index load time, locating a vehicle, route-window rebuilds, road_map_node follow_map.

1. **Load** of each map (CARLA Town01, Town06 = the largest town, and the largest esmini map of tests/data/maps):
   ``--builds`` fresh builds of :class:`~nonplanar_safety.road.map_index.MapIndex` (median and max), and as many
   builds of its pieces, timed the way ``MapIndex.__init__`` runs them: ``parse`` (:class:`XodrSource`: the XML and
   its roads), ``topology`` (:func:`parse_xodr_map`), ``lane graph`` (:func:`lane_graph`), ``tree`` (every road's
   plan view sampled every ``INDEX_DS``, the k-d tree, the entry lanes); the file size and road count.
2. **Locate and windows** (``--towns``, default Town06, Town01): ``--locates`` seeded vehicles on lane centres (a
   random entry lane of a random road, a random station, CoM 0.5 m above the surface, along the lane), located on a
   fresh index twice: ``cold`` (each lane imported on first use) and ``warm`` (cached); each result checked to be on
   a lane centre (|y| < 1 mm). Then a drive of ``--drive`` metres along the lane centre from a start with three
   junctions within ``NODE_DRIVE_M``, straightest at each junction, windows rebuilt as road_map_node does
   (:meth:`MapFollower.needs_advance`, look-ahead 150 + 1 + ``WINDOW_MARGIN`` m, the node's defaults): the time of
   each :meth:`MapFollower.advance`, of :meth:`MapFollower.start` from the vehicle located at each rebuild, and the
   roads per window; where a window is cut short by the map and the vehicle reaches its end, a ``restart`` as the
   node does it (:func:`drive`), listed.
3. **The node** (on the first of ``--towns``, Town06): road_map_node with ``follow_map`` in this process (a private
   rclpy Context on ``--domain``, loopback only, the project's Fast DDS profile; a SingleThreadedExecutor spun
   here), and a peer node publishing odometry at ``ODOM_HZ`` of a vehicle on the lane centre of the drive of part 2,
   stamped with the peer's clock (the system clock, the node's too): standing at the start until the first patch,
   then driving ``--node-drive`` at ``SPEED`` (>= 3 junctions). For each ``--rates``: the time from the node's
   creation to its first patch and to its first status after the map index was built (in the node's worker), the
   intervals between the patches' stamps (the node's clock at each timer tick; median, p99, max, over the period,
   ``late`` ones over ``LATE_FACTOR`` periods: the timer fired late or skipped a tick) and the largest one within
   two periods of a window rebuild (rebuilds counted from changes of the ``window`` value of the node's ``patch``
   diagnostic), and the timer ticks after the first patch that published no patch (diagnostics without
   ``patch_s_start_m``; the timer never waits for the worker: 0 expected). Waits are bounded (``--timeout``), no
   fixed sleeps.

Writes ``out/bench/map.json`` and prints a table. About 1.5 min on the shared 2-core machine with the defaults.

    python bench/bench_map.py [--builds N] [--locates N] [--drive M] [--rates HZ ...] [--no-node] [--domain ID]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
for sub in ('ros2_ws/src/nonplanar_safety', 'ros2_ws/src/nonplanar_msgs_py'):
    if str(ROOT / sub) not in sys.path:
        sys.path.insert(0, str(ROOT / sub))

from nonplanar_safety.road import Localizer, RoadError  # noqa: E402
from nonplanar_safety.road.lane_graph import lane_graph  # noqa: E402
from nonplanar_safety.road.map_follower import MapFollower  # noqa: E402
from nonplanar_safety.road.map_index import INDEX_DS, MapIndex  # noqa: E402
from nonplanar_safety.road.opendrive import XodrSource  # noqa: E402
from nonplanar_safety.road.route import RouteStep  # noqa: E402
from nonplanar_safety.road.xodr_map import parse_xodr_map  # noqa: E402

MAPS = ROOT / 'tests' / 'data' / 'maps'
TOWN01 = MAPS / 'CARLA__Town01.xodr'
TOWN06 = MAPS / 'CARLA__Town06.xodr'
FASTDDS_PROFILE = ROOT / 'ros2_ws/src/nonplanar_msgs_py/config/fastdds_localhost.xml'
OUT = ROOT / 'out' / 'bench' / 'map.json'

#: Fresh builds of each map's index (and as many of its pieces).
BUILDS = 5
#: Seeded vehicles located per town.
LOCATES = 100
#: [m] length of the drive of part 2.
DRIVE_M = 1500.0
#: [m] length of the node's drive (part 3), and the distance within which its start has three junctions.
NODE_DRIVE_M = 400.0
#: Junctions the drives must cross (the issue's done-when).
MIN_JUNCTIONS = 3
#: Most drive starts tried per town for a drive that does not end at a dead end (each costs a drive).
MAX_STARTS = 3
#: [m/s] the vehicle's speed in the node run.
SPEED = 20.0
#: [Hz] the peer's odometry rate.
ODOM_HZ = 50.0
#: [m] CoM height above the surface of the simulated vehicle.
COM_HEIGHT = 0.5
#: [m] spacing of the recorded poses of the drive the node is fed (linear interpolation between them: the chord
#: of a 10 m radius lane centre at 0.5 m is 3 mm off it).
POSE_DU = 0.5
#: [m] the drive starts this far into the start road.
START_U = 5.0
#: Patch rates of the node runs [Hz].
RATES = (10.0, 50.0)
#: An interval between two patches over this many periods is a late tick.
LATE_FACTOR = 1.5
#: Bound on each wait of a node run (matching, the first patch) [s]; the drive itself is NODE_DRIVE_M / SPEED.
TIMEOUT_S = 30.0
#: |y| [m] of a located vehicle that counts as on the lane centre it was placed on (the localizer's Newton
#: tolerance is 1e-10 m; overlapping junction roads return another lane whose centre is under it too).
LOCATE_TOL = 1e-3


def _stats_ms(t) -> dict[str, float]:
    """median / p99 / max [ms] of times ``t`` [s]."""
    t = np.asarray(t, float) * 1e3
    if t.size == 0:
        return {'n': 0}
    return {
        'n': int(t.size),
        'median_ms': round(float(np.median(t)), 3),
        'p99_ms': round(float(np.percentile(t, 99)), 3),
        'max_ms': round(float(t.max()), 3),
    }


def largest_esmini_map() -> Path:
    """The largest esmini map of tests/data/maps (by file size)."""
    return max(MAPS.glob('xodr__*.xodr'), key=lambda p: (p.stat().st_size, p.name))


# ----------------------------------------------------------------------------------------------- 1. load
def build_pieces(path: Path) -> tuple[dict[str, float], dict[str, list[RouteStep]]]:
    """One build of a map index's pieces, as ``MapIndex.__init__`` runs them: seconds of each, and the entry
    lanes of each road (what :meth:`MapIndex.entry_steps` gives: a check that the copy builds the same)."""
    from scipy.spatial import cKDTree

    from nonplanar_safety.road.lane_graph import lane_travels_forward

    t0 = time.perf_counter()
    source = XodrSource(path)
    t1 = time.perf_counter()
    xmap = parse_xodr_map(source.root, str(source.path))
    t2 = time.perf_counter()
    graph = lane_graph(xmap)
    t3 = time.perf_counter()
    points = []
    for rid in source.road_ids:
        try:
            pv = source.plan_view(rid)
        except RoadError:
            continue
        s = np.linspace(0.0, pv.s_end, max(2, math.ceil(pv.s_end / INDEX_DS) + 1))
        ps = pv.evaluate(s)
        points.append(np.stack([ps.x, ps.y], axis=-1))
    cKDTree(np.concatenate(points))
    entries: dict[str, list[RouteStep]] = {}
    for rid, sec, lid in graph.nodes:
        r = xmap.roads[rid]
        fwd = lane_travels_forward(r, lid)
        if sec == (0 if fwd else len(r.sections) - 1):
            entries.setdefault(rid, []).append(RouteStep(rid, not fwd, lid))
    t4 = time.perf_counter()
    return {'parse': t1 - t0, 'topology': t2 - t1, 'lane_graph': t3 - t2, 'tree': t4 - t3}, entries


def time_load(path: Path, builds: int) -> tuple[dict, list[MapIndex]]:
    """Load figures of ``path`` (module docstring), and the indices built (fresh: no lane imported yet)."""
    totals, pieces, indices = [], {k: [] for k in ('parse', 'topology', 'lane_graph', 'tree')}, []
    for _ in range(builds):  # interleaved, so that a slow minute of the machine falls on both alike
        t0 = time.perf_counter()
        indices.append(MapIndex(path))
        totals.append(time.perf_counter() - t0)
        for k, v in build_pieces(path)[0].items():
            pieces[k].append(v)
    index = indices[-1]
    result = {
        'map': path.name,
        'file_mb': round(path.stat().st_size / 1e6, 3),
        'roads': len(index.source.road_ids),
        'junction_roads': sum(r.junction != '-1' for r in index.xmap.roads.values()),
        'lanes_in_graph': index.graph.number_of_nodes(),
        'skipped_roads': len(index.skipped),
        'builds': builds,
        'median_s': round(float(np.median(totals)), 4),
        'max_s': round(float(np.max(totals)), 4),
        'pieces_median_s': {k: round(float(np.median(v)), 4) for k, v in pieces.items()},
    }
    result['pieces_sum_s'] = round(sum(result['pieces_median_s'].values()), 4)
    return result, indices


# ----------------------------------------------------------------------------------------------- 2. locate, windows
def vehicle_at(frame, u: float, height: float = COM_HEIGHT) -> tuple[np.ndarray, np.ndarray]:
    """World position of a CoM ``height`` [m] above the lane centre at station ``u`` of ``frame`` (3,) [m], and a
    body frame (3, 3) along the lane, z along the surface normal."""
    p = frame.partials(np.array([u]), np.array([0.0]))
    xs = p.xs[0] / np.linalg.norm(p.xs[0])
    n = np.cross(p.xs[0], p.xy[0])
    n /= np.linalg.norm(n)
    return p.x[0] + height * n, np.stack([xs, np.cross(n, xs), n], axis=1)


def time_locate(index_for_poses: MapIndex, index: MapIndex, n: int, seed: int = 14) -> dict:
    """``n`` seeded vehicles on lane centres (poses from ``index_for_poses``), located on the fresh ``index``
    cold, then warm."""
    rng = np.random.default_rng(seed)
    steps = [st for rid in index_for_poses.source.road_ids for st in index_for_poses.entry_steps(rid)]
    poses = []
    while len(poses) < n:
        step = steps[int(rng.integers(len(steps)))]
        try:
            frame = index_for_poses.step_frame(step)
        except RoadError:
            continue
        if frame.s_max - frame.s_min < 1.0:
            continue
        poses.append(vehicle_at(frame, float(rng.uniform(frame.s_min + 0.5, frame.s_max - 0.5))))
    result = {'vehicles': n}
    for label in ('cold', 'warm'):
        times, wrong = [], 0
        for pos, R in poses:
            t0 = time.perf_counter()
            try:
                loc = index.locate(pos, R)
            except RoadError:
                loc = None
            times.append(time.perf_counter() - t0)
            wrong += loc is None or abs(loc.pose.y) > LOCATE_TOL
        result[label] = _stats_ms(times) | {'not_on_a_lane_centre': wrong}
    return result


def is_junction(index: MapIndex, step: RouteStep) -> bool:
    return index.xmap.roads[step.road_id].junction != '-1'


def candidate_starts(index: MapIndex, within: float = NODE_DRIVE_M - 50.0) -> Iterator[RouteStep]:
    """Entry lanes (file order, of roads outside junctions) from which the straightest continuations cross
    MIN_JUNCTIONS junctions within ``within`` [m]."""
    follower = MapFollower(index, ahead=1.0)
    for rid in index.source.road_ids:
        if index.xmap.roads[rid].junction != '-1':
            continue
        for start in index.entry_steps(rid):
            step, dist, junctions = start, -START_U, 0
            while step is not None and dist < within:
                try:
                    length = index.step_frame(step).road.s_max
                except RoadError:
                    break
                junctions += is_junction(index, step)
                if junctions >= MIN_JUNCTIONS:
                    yield start
                    break
                dist += length
                step = follower.next_step(step)


@dataclass(frozen=True)
class Drive:
    """A drive along a lane centre: figures, and the poses every POSE_DU (distance (n,) [m], positions (n, 3) [m],
    body frames (n, 3, 3))."""

    figures: dict
    distance: np.ndarray
    positions: np.ndarray
    frames: np.ndarray


def drive(index: MapIndex, start: RouteStep, distance: float) -> Drive:
    """Drive ``distance`` [m] from START_U into ``start``, rebuilding windows as road_map_node does; time each
    advance, and a start from the vehicle located at each rebuild.

    Where a window is cut short (its ``note``: the joint to the next road does not import as part of this window's
    route) and the vehicle reaches its end, the drive goes on from just inside the next road, located and given a
    window as the node does for a vehicle that left its window (:meth:`MapFollower.relocate`): a ``restart``, whose
    stations start again from that road's entry. The drive ends at a dead end."""
    from nonplanar_safety.nodes.road_map_node import WINDOW_MARGIN

    lookahead, ds = 150.0, 1.0  # the node's defaults (config/road_map_node.yaml)
    follower = MapFollower(index, ahead=lookahead + ds + WINDOW_MARGIN)
    pos, R = vehicle_at(index.step_frame(start), START_U)
    window, u, t_loc, t_start = _relocate(index, follower, None, pos, R)
    loc = Localizer(window.frame, half_width=window.frame.half_width)
    loc.warm_start(u, 0.0)
    advances, starts, locates, roads = [], [t_start], [t_loc], [len(window.steps)]
    restarts: list[dict] = []
    driven: list[RouteStep] = []
    dist, poses = [], []
    travelled, note = 0.0, ''
    while travelled < distance:
        if u + POSE_DU > window.end - 1.0:  # the vehicle leaves the window: on into the next road
            nxt = follower.next_step(window.steps[-1])
            if nxt is None:
                note = window.note or 'no road continues'
                break
            pos, R = vehicle_at(index.step_frame(nxt), POSE_DU)
            travelled += window.end - u + POSE_DU
            restarts.append({'at_m': round(travelled, 1), 'road': str(nxt), 'note': window.note})
            window, u, t_loc, t_start = _relocate(index, follower, window, pos, R)
            loc = Localizer(window.frame, half_width=window.frame.half_width)
            loc.warm_start(u, 0.0)
        else:
            u += POSE_DU
            travelled += POSE_DU
            pos, R = vehicle_at(window.frame, u)
        dist.append(travelled)
        poses.append((pos, R))
        pose = loc.update(pos, R)
        if abs(pose.s - u) > 1e-6 or abs(pose.y) > 1e-6:
            raise RuntimeError(f'the window localizer lost the vehicle at u = {u:.2f} m: {pose}')
        st = window.steps[window.step_index(u)]
        if not driven or driven[-1] != st:
            driven.append(st)
        if follower.needs_advance(window, u):
            t0 = time.perf_counter()
            window = follower.advance(window, u)
            advances.append(time.perf_counter() - t0)
            roads.append(len(window.steps))
            loc = Localizer(window.frame, half_width=window.frame.half_width)
            loc.warm_start(u, 0.0)
            t0 = time.perf_counter()
            location = index.locate(pos, R)
            t1 = time.perf_counter()
            follower.start(location)
            locates.append(t1 - t0)
            starts.append(time.perf_counter() - t1)
    figures = {
        'map': index.source.path.name,
        'start': str(start),
        'driven_m': round(travelled, 1),
        'roads_driven': len(driven),
        'junctions_crossed': sum(is_junction(index, st) for st in driven),
        'end': note,
        'restarts': restarts,
        'advance': _stats_ms(advances),
        'start_window': _stats_ms(starts),
        'locate_at_rebuild': _stats_ms(locates),
        'roads_per_window': {'median': float(np.median(roads)), 'max': int(max(roads)), 'min': int(min(roads))},
    }
    return Drive(figures, np.array(dist), np.array([p for p, _ in poses]), np.array([r for _, r in poses]))


def _relocate(index: MapIndex, follower: MapFollower, window, pos, R):
    """(window, u, locate seconds, relocate seconds) for a vehicle at ``pos``, ``R`` (the node's ``_locate``)."""
    t0 = time.perf_counter()
    location = index.locate(pos, R)
    t1 = time.perf_counter()
    new, u = follower.relocate(window, location)
    return new, u, t1 - t0, time.perf_counter() - t1


def longest_drive(starts_index: MapIndex, index: MapIndex, distance: float) -> Drive:
    """The first drive of ``distance`` [m] on ``index`` from the candidate starts (:func:`candidate_starts` on
    ``starts_index``) that does not end at a dead end, of at most MAX_STARTS tried; else the longest of them."""
    best, tried = None, 0
    for start in candidate_starts(starts_index):
        got = drive(index, start, distance)
        tried += 1
        if best is None or got.figures['driven_m'] > best.figures['driven_m']:
            best = got
        if got.figures['driven_m'] >= distance or tried >= MAX_STARTS:
            break
    if best is None:
        raise RoadError(f'{index.source.path.name}: no start with {MIN_JUNCTIONS} junctions within {NODE_DRIVE_M} m')
    return replace(best, figures=best.figures | {'starts_tried': tried})


# ----------------------------------------------------------------------------------------------- 3. the node
def _route_road_id(text: str) -> str:
    """The road id of a RouteStep's text 'ID[(rev)]:LANE'."""
    return text.rpartition(':')[0].removesuffix('(rev)')


def run_node(map_path: Path, path: Drive, rate_hz: float, domain: int, timeout_s: float, index: MapIndex) -> dict:
    """road_map_node with follow_map on ``map_path`` at ``rate_hz``, fed the drive ``path`` (module docstring)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from scipy.spatial.transform import Rotation

    from nonplanar_msgs_py import TOPICS, DiagnosticReport, OdometryState
    from nonplanar_safety.nodes.road_map_node import RoadMapNode

    quats = Rotation.from_matrix(path.frames).as_quat()
    context = rclpy.context.Context()
    rclpy.init(args=[], context=context, domain_id=domain)
    node = peer = executor = None
    result: dict = {'rate_hz': rate_hz, 'period_ms': round(1e3 / rate_hz, 3)}
    try:
        peer = rclpy.create_node('map_bench_peer', context=context)
        clock = peer.get_clock()
        patches: list[tuple[int, float]] = []  # (stamp [ns], receive time [s, perf_counter])
        diags: list[tuple[int, dict[str, str]]] = []  # (stamp [ns], values) of the node's patch status
        index_ready: list[float] = []  # receive time of its first status after the index was built
        drive_t0: list[float] = []

        def on_patch(msg) -> None:
            patches.append((msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec, time.perf_counter()))

        def on_diag(msg) -> None:
            report = DiagnosticReport.from_msg(msg)
            for st in report.statuses:
                if st.name.endswith('road_map_node: patch'):
                    diags.append((report.stamp_ns, dict(st.values)))
                    if not index_ready and 'building the map index' not in st.message:
                        index_ready.append(time.perf_counter())

        spec = TOPICS['road_patch']
        patch_sub = peer.create_subscription(spec.msg_type, spec.name, on_patch, spec.qos)
        dspec = TOPICS['diagnostics']
        peer.create_subscription(dspec.msg_type, dspec.name, on_diag, dspec.qos)
        ospec = TOPICS['odom']
        odom_pub = peer.create_publisher(ospec.msg_type, ospec.name, ospec.qos)

        def publish_odom() -> None:
            d = SPEED * (time.perf_counter() - drive_t0[0]) if drive_t0 else 0.0
            k = int(np.clip(np.searchsorted(path.distance, d) - 1, 0, len(path.distance) - 2))
            w = float(np.clip((d - path.distance[k]) / (path.distance[k + 1] - path.distance[k]), 0.0, 1.0))
            pos = (1.0 - w) * path.positions[k] + w * path.positions[k + 1]
            q = quats[k if w < 0.5 else k + 1]
            odom = OdometryState(clock.now().nanoseconds, tuple(pos), tuple(q), (SPEED, 0.0, 0.0), (0.0, 0.0, 0.0))
            odom_pub.publish(odom.to_msg())

        peer.create_timer(1.0 / ODOM_HZ, publish_odom)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(peer)
        t_create = time.perf_counter()
        node = RoadMapNode(
            context=context,
            parameter_overrides=[
                Parameter('road', value=str(map_path)),
                Parameter('follow_map', value=True),
                Parameter('rate_hz', value=float(rate_hz)),
            ],
        )
        executor.add_node(node)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and not (
            odom_pub.get_subscription_count() > 0 and patch_sub.get_publisher_count() > 0
        ):
            executor.spin_once(timeout_sec=0.01)
        matched = odom_pub.get_subscription_count() > 0 and patch_sub.get_publisher_count() > 0
        while matched and not patches and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.01)
        if not patches:
            return result | {'ok': False, 'problem': f'no {"match" if not matched else "patch"} in {timeout_s:g} s'}
        result['first_patch_s'] = round(patches[0][1] - t_create, 3)
        result['index_ready_s'] = round(index_ready[0] - t_create, 3) if index_ready else None
        drive_t0.append(time.perf_counter())
        t_end = drive_t0[0] + float(path.distance[-1]) / SPEED
        while time.perf_counter() < t_end:
            executor.spin_once(timeout_sec=0.01)
    finally:
        if executor is not None:
            executor.shutdown()
        for n in (node, peer):
            if n is not None:
                n.destroy_node()
        context.try_shutdown()
    figures = patch_timing([s for s, _ in patches], diags, 1.0 / rate_hz)
    junctions = {
        rid
        for _, v in diags
        if 'route_step' in v and index.xmap.roads[(rid := _route_road_id(v['route_step']))].junction != '-1'
    }
    return result | {
        'ok': True,
        'driven_m': round(float(path.distance[-1]), 1),
        **figures,
        'receive_interval': _stats_ms(np.diff([t for _, t in patches])),
        'junctions_crossed': len(junctions),
    }


def patch_timing(stamps: Sequence[int], statuses: Sequence[tuple[int, dict[str, str]]], period: float) -> dict:
    """Figures of a node run from its patches' stamps [ns] (in order) and its ``patch`` statuses (stamp [ns],
    values), for a timer of ``period`` [s]: the intervals between the patches (:func:`_stats_ms`, their largest
    over the period, ``late``: over LATE_FACTOR periods), the window rebuilds (changes of the ``window`` value
    from one status to the next) and the largest interval ending within two periods of one, and the ticks after
    the first patch that published none (statuses without ``patch_s_start_m``)."""
    stamps_ns = np.asarray(stamps, dtype=np.int64)
    intervals = np.diff(stamps_ns) * 1e-9
    after = [(s, v) for s, v in statuses if stamps_ns.size and s >= stamps_ns[0]]
    pairs = zip(after[1:], after[:-1], strict=False)
    changes = np.array([s for (s, v), (_, prev) in pairs if v.get('window') != prev.get('window')], dtype=np.int64)
    ends = stamps_ns[1:]
    near = np.array([bool(changes.size) and np.abs(changes - e).min() <= 2 * period * 1e9 for e in ends], bool)
    late = intervals > LATE_FACTOR * period
    return {
        'patches': int(stamps_ns.size),
        'interval': _stats_ms(intervals),
        'interval_over_period_max': round(float(intervals.max() / period), 3) if intervals.size else None,
        'late': int(late.sum()),
        'late_near_rebuild': int((late & near).sum()),
        'window_rebuilds': int(changes.size),
        'interval_near_rebuild_max_ms': round(float(intervals[near].max()) * 1e3, 3) if near.any() else None,
        'statuses_after_first_patch': len(after),
        'ticks_without_patch': sum('patch_s_start_m' not in v for _, v in after),
    }


def fresh_domain() -> int:
    """A ROS domain id for this run (5-94; Fast DDS accepts 0-101)."""
    return 5 + (os.getpid() * 7 + time.monotonic_ns() // 1_000_000) % 90


# ----------------------------------------------------------------------------------------------- report
def table(result: dict) -> list[str]:
    """The printed summary lines."""
    lines = ['map index load, fresh builds [s] (pieces: medians of as many builds of each):']
    lines.append(f'  {"map":<44} {"MB":>5} {"roads":>5} {"median":>7} {"max":>7}  parse  topo  graph   tree')
    for r in result['load']:
        p = r['pieces_median_s']
        lines.append(
            f'  {r["map"]:<44} {r["file_mb"]:5.2f} {r["roads"]:5d} {r["median_s"]:7.3f} {r["max_s"]:7.3f} '
            f'{p["parse"]:6.3f} {p["topology"]:5.3f} {p["lane_graph"]:6.3f} {p["tree"]:6.3f}'
        )
    lines.append('locate on lane centres [ms] (cold: lanes imported on first use; warm: cached):')
    for name, r in result['locate'].items():
        c, w = r['cold'], r['warm']
        lines.append(
            f'  {name:<20} n {r["vehicles"]:4d}  cold median {c["median_ms"]:6.2f} p99 {c["p99_ms"]:6.2f}   '
            f'warm median {w["median_ms"]:6.2f} p99 {w["p99_ms"]:6.2f}   off centre {c["not_on_a_lane_centre"]}'
            f'/{w["not_on_a_lane_centre"]}'
        )
    lines.append('route windows along a drive (straightest at each junction) [ms]:')
    for name, r in result['drive'].items():
        a, s = r['advance'], r['start_window']
        rw = r['roads_per_window']
        lines.append(
            f'  {name:<20} {r["driven_m"]:6.0f} m from {r["start"]}, {r["junctions_crossed"]} junctions, '
            f'{a.get("n", 0)} rebuilds: advance median {a.get("median_ms", 0):6.1f} p99 {a.get("p99_ms", 0):6.1f} '
            f'max {a.get("max_ms", 0):6.1f}; start median {s["median_ms"]:6.1f} max {s["max_ms"]:6.1f}; '
            f'roads/window {rw["median"]:g} (max {rw["max"]})'
            + (f'; {len(r["restarts"])} restarts past a window cut short' if r['restarts'] else '')
        )
    if result.get('node'):
        lines.append(
            f'road_map_node follow_map, {SPEED:g} m/s on the lane centre (interval: between patch stamps) [ms]:'
        )
        for r in result['node']:
            if not r['ok']:
                lines.append(f'  {r["rate_hz"]:4g} Hz  FAILED: {r["problem"]}')
                continue
            i = r['interval']
            lines.append(
                f'  {r["rate_hz"]:4g} Hz  first patch {r["first_patch_s"]:.2f} s after creation; {r["patches"]} '
                f'patches over {r["driven_m"]:g} m, {r["junctions_crossed"]} junctions, {r["window_rebuilds"]} '
                f'rebuilds; interval median {i["median_ms"]:.1f} p99 {i["p99_ms"]:.1f} max {i["max_ms"]:.1f} '
                f'(period {r["period_ms"]:g}; near a rebuild max {r["interval_near_rebuild_max_ms"] or 0:.1f}); '
                f'{r["late"]} over {LATE_FACTOR:g} periods ({r["late_near_rebuild"]} near a rebuild); index built '
                f'{r["index_ready_s"]} s; ticks without a patch {r["ticks_without_patch"]}'
            )
    return lines


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--builds', type=int, default=BUILDS, help=f'fresh index builds per map (default {BUILDS})')
    p.add_argument('--maps', nargs='+', type=Path, default=None, help='maps to load (default: Town01, Town06, esmini)')
    p.add_argument('--locates', type=int, default=LOCATES, help=f'vehicles located per town (default {LOCATES})')
    p.add_argument('--drive', type=float, default=DRIVE_M, help=f'length of the window drive [m] (default {DRIVE_M:g})')
    p.add_argument('--towns', nargs='+', type=Path, default=[TOWN06, TOWN01], help='maps of parts 2 and 3')
    p.add_argument('--node-drive', type=float, default=NODE_DRIVE_M, help=f'node drive [m] (default {NODE_DRIVE_M:g})')
    p.add_argument('--rates', nargs='+', type=float, default=list(RATES), help='patch rates of the node runs [Hz]')
    p.add_argument('--no-node', action='store_true', help='skip the node runs')
    p.add_argument('--domain', type=int, default=None, help='ROS domain id of the node runs (default: a fresh one)')
    p.add_argument('--timeout', type=float, default=TIMEOUT_S, help=f'bound on each wait [s] (default {TIMEOUT_S:g})')
    p.add_argument('--out', type=Path, default=OUT, help=f'result file (default {OUT.relative_to(ROOT)})')
    args = p.parse_args(argv)
    for name in ('builds', 'locates'):
        if getattr(args, name) < 1:
            p.error(f'--{name} must be >= 1')
    for name in ('drive', 'node_drive', 'timeout'):
        if not getattr(args, name) > 0.0:
            p.error(f'--{name.replace("_", "-")} must be positive')
    if any(not (r > 0.0 and math.isfinite(r)) for r in args.rates):
        p.error('--rates must be positive')
    maps = args.maps or [TOWN01, TOWN06, largest_esmini_map()]
    for m in [*maps, *args.towns]:
        if not m.is_file():
            p.error(f'no map file {m}')
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    os.environ.setdefault('FASTRTPS_DEFAULT_PROFILES_FILE', str(FASTDDS_PROFILE))

    t_start = time.perf_counter()
    result: dict = {'python': sys.version.split()[0], 'cpu_count': os.cpu_count(), 'load': [], 'locate': {}}
    result['drive'], result['node'] = {}, []
    pools: dict[Path, list[MapIndex]] = {}
    for m in dict.fromkeys([*maps, *args.towns]):
        figures, indices = time_load(m, args.builds if m in maps else 1)
        if m in maps:
            result['load'].append(figures)
        pools[m] = indices

    def fresh(m: Path) -> MapIndex:
        return pools[m].pop() if pools[m] else MapIndex(m)

    drives: dict[Path, Drive] = {}
    lookup: dict[Path, MapIndex] = {}  # an index of each town for the node run's junction count
    for town in args.towns:
        poses_index, index = fresh(town), fresh(town)
        result['locate'][town.stem] = time_locate(poses_index, index, args.locates)
        drives[town] = longest_drive(poses_index, fresh(town), max(args.drive, args.node_drive))
        lookup[town] = poses_index
        result['drive'][town.stem] = drives[town].figures
    if not args.no_node:
        town = args.towns[0]
        path = drives[town]
        keep = path.distance <= args.node_drive + POSE_DU
        node_path = Drive(path.figures, path.distance[keep], path.positions[keep], path.frames[keep])
        domain = fresh_domain() if args.domain is None else args.domain
        result['node'] = [run_node(town, node_path, r, domain, args.timeout, lookup[town]) for r in args.rates]
        result['node_map'] = town.name
    result['seconds'] = round(time.perf_counter() - t_start, 1)
    result['load_average'] = [round(x, 2) for x in os.getloadavg()]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + '\n')
    for line in table(result):
        print(line)
    la = result['load_average']
    print(f'{result["seconds"]:g} s, load average {la[0]:g} {la[1]:g} {la[2]:g} on {os.cpu_count()} cores')
    print(f'wrote {args.out}')
    return 0 if all(r['ok'] for r in result['node']) else 1


if __name__ == '__main__':
    sys.exit(main())
