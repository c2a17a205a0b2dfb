"""road_map_node with ``follow_map`` on a whole town: a vehicle driven through three junctions, in-process.

The vehicle drives the lane centre of CARLA Town01 (tests/data/maps, CC-BY 4.0) from road 0, straightest at each
junction, in 3 m steps; its path comes from the core (MapIndex / MapFollower, tested in
tests/core/test_map_follower.py), and the node must publish patches that carry the vehicle's lane on their y = 0,
agree with each other where they overlap, and keep coming while the worker rebuilds the route window.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
from rclpy.parameter import Parameter
from rostest_util import spin_until, statuses_named
from scipy.spatial.transform import Rotation

from nonplanar_msgs_py import TOPICS, DiagnosticEntry, DiagnosticReport, OdometryState, RoadPatch
from nonplanar_safety.road.map_follower import MapFollower
from nonplanar_safety.road.map_index import MapIndex

TOWN01 = Path(__file__).resolve().parents[1] / 'data' / 'maps' / 'CARLA__Town01.xodr'
COM_HEIGHT = 0.5  # [m] the odometry point above the road, along the normal
LOOKBEHIND, DS = 10.0, 1.0
STATUS = '/ego/road_map_node: patch'
ODOM_PERIOD = 0.01  # [s] odometry republished at most at 100 Hz, the rate of the simulator's odometry

pytestmark = pytest.mark.slow


def _lane_path(distance: float, du: float):
    """(u, lane-centre point (3,), body frame (3, 3), road id) every ``du`` [m] from u = 5 m of road 0's first lane,
    following the lane as the node does (straightest at each junction)."""
    index = MapIndex(TOWN01)
    follower = MapFollower(index, ahead=200.0)
    step = index.entry_steps('0')[0]
    frame = index.step_frame(step)

    def at(frame, u):
        p = frame.partials(np.array([u]), np.array([0.0]))
        ex = p.xs[0] / np.linalg.norm(p.xs[0])
        n = np.cross(p.xs[0], p.xy[0])
        n /= np.linalg.norm(n)
        return p.x[0], np.stack([ex, np.cross(n, ex), n], axis=1)

    x, R = at(frame, 5.0)
    window, u = follower.relocate(None, index.locate(x + COM_HEIGHT * R[:, 2], R))
    out = []
    while len(out) * du < distance and u < window.end - 1.0:
        x, R = at(window.frame, u)
        out.append((u, x, R, window.steps[window.step_index(u)].road_id))
        if follower.needs_advance(window, u):
            window = follower.advance(window, u)
        u += du
    return index, out


@pytest.fixture
def follow_node():
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from nonplanar_safety.nodes.road_map_node import RoadMapNode

    context = rclpy.context.Context()
    rclpy.init(context=context)
    overrides = [
        Parameter('road', value=str(TOWN01)),
        Parameter('follow_map', value=True),
        Parameter('rate_hz', value=20.0),
        Parameter('lookahead', value=120.0),
        Parameter('lookbehind', value=LOOKBEHIND),
        Parameter('resolution_s', value=DS),
    ]
    node = RoadMapNode(context=context, namespace='/ego', parameter_overrides=overrides)
    peer = rclpy.create_node('follow_map_peer', namespace='/ego', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    executor.add_node(peer)
    try:
        yield node, peer, executor
    finally:
        executor.shutdown()
        peer.destroy_node()
        node.destroy_node()
        context.try_shutdown()


def test_the_node_follows_a_vehicle_through_three_junctions_of_a_town(follow_node):
    node, peer, executor = follow_node
    index, path = _lane_path(450.0, 3.0)
    junction_roads = {rid for _, _, _, rid in path if index.xmap.roads[rid].junction != '-1'}
    assert len(junction_roads) >= 3  # the drive itself crosses three junction roads
    patches: list[RoadPatch] = []
    reports: list[DiagnosticReport] = []
    spec, dspec = TOPICS['road_patch'], TOPICS['diagnostics']
    peer.create_subscription(spec.msg_type, spec.name, lambda m: patches.append(RoadPatch.from_msg(m)), spec.qos)
    peer.create_subscription(dspec.msg_type, dspec.name, lambda m: reports.append(DiagnosticReport.from_msg(m)), 50)
    odom = peer.create_publisher(TOPICS['odom'].msg_type, TOPICS['odom'].name, TOPICS['odom'].qos)
    assert spin_until(executor, lambda: odom.get_subscription_count() > 0 and statuses_named(reports, STATUS), 15.0)
    # before any odometry: no patch, and a WARN that says why (the index is built, or waits for odometry)
    first = statuses_named(reports, STATUS)[0]
    assert first.level == DiagnosticEntry.WARN and first.message.startswith('no patch: ')
    assert not patches

    previous: RoadPatch | None = None
    seen_steps: set[str] = set()
    last_publish = [0.0]  # time.monotonic() of the last odometry message
    for u, x, R, _ in path:
        n_reports = len(reports)
        pos = x + COM_HEIGHT * R[:, 2]

        def publish(pos=pos, R=R):
            stamp = node.get_clock().now().nanoseconds
            msg = OdometryState(stamp, pos, Rotation.from_matrix(R).as_quat(), (20.0, 0.0, 0.0), (0.0, 0.0, 0.0))
            odom.publish(msg.to_msg())
            last_publish[0] = time.monotonic()

        start = np.floor((u - LOOKBEHIND) / DS) * DS
        patches.clear()
        publish()

        def cut_here(start=start, u=u):
            # a patch cut at this odometry starts at the grid station before u - lookbehind (one station earlier
            # when the localizer puts the vehicle 1e-10 m short of the station u), or later at the window's start;
            # the ones cut 3 m before start at least 2 stations earlier
            if not patches or not start - DS - 1e-6 <= patches[-1].s[0] <= u:
                # again, at most every ODOM_PERIOD: the first ones may arrive while the node still locates the
                # vehicle. Not on every spin: a message ready at every spin keeps the executor thread busy without
                # a wait, and the node's worker thread, which shares the interpreter lock with it, then gets almost
                # none of it (measured: the first window after 18 s instead of 0.1 s)
                if time.monotonic() - last_publish[0] >= ODOM_PERIOD:
                    publish()
                return False
            return True

        assert spin_until(executor, cut_here, 20.0), (u, patches[-1].s[0] if patches else None)
        p = patches[-1]
        j0 = int(np.argmin(np.abs(p.y)))
        i = int(np.argmin(np.abs(p.s - u)))
        assert p.y[j0] == 0.0 and abs(p.s[i] - u) < 1e-9  # u is on the grid: the vehicle's station is a station
        # the patch's y = 0 is the vehicle's lane centre (3 mm: windows that start at different roads place a road
        # up to the importer's POS_TOL, 1 mm, per plan-view joint apart; see test_map_follower)
        assert np.linalg.norm(p.x[i, j0] - x) < 3e-3, (u, p.x[i, j0], x)
        if previous is not None:
            common, ia, ib = np.intersect1d(np.round(previous.s, 6), np.round(p.s, 6), return_indices=True)
            assert common.size > 50
            ny = min(previous.y.size, p.y.size)
            ja = slice((previous.y.size - ny) // 2, (previous.y.size + ny) // 2)
            jb = slice((p.y.size - ny) // 2, (p.y.size + ny) // 2)
            # consecutive patches are the same surface where they overlap (same 3 mm; partials 1e-6)
            assert np.abs(previous.x[ia][:, ja] - p.x[ib][:, jb]).max() < 3e-3
            assert np.abs(previous.xs[ia][:, ja] - p.xs[ib][:, jb]).max() < 1e-6
        previous = p
        for st in statuses_named(reports[n_reports:], STATUS):
            values = dict(st.values)
            if 'route_step' in values:
                seen_steps.add(values['route_step'].split(':')[0].removesuffix('(rev)'))
    crossed = {rid for rid in seen_steps if index.xmap.roads[rid].junction != '-1'}
    assert len(crossed) >= 3, sorted(seen_steps)
    # once the first patch was out, every cycle published one: no 'no patch' status after it (the timer does not
    # wait for the worker's rebuilds)
    statuses = statuses_named(reports, STATUS)
    first_patch = next(k for k, st in enumerate(statuses) if not st.message.startswith('no patch'))
    late = [st.message for st in statuses[first_patch:] if st.message.startswith('no patch')]
    assert not late, late[:3]
    assert all(st.level == DiagnosticEntry.OK for st in statuses[-5:]), [st.message for st in statuses[-5:]]


def test_a_vehicle_off_the_map_gets_a_warn_and_no_patch(follow_node):
    node, peer, executor = follow_node
    reports: list[DiagnosticReport] = []
    dspec = TOPICS['diagnostics']
    peer.create_subscription(dspec.msg_type, dspec.name, lambda m: reports.append(DiagnosticReport.from_msg(m)), 50)
    odom = peer.create_publisher(TOPICS['odom'].msg_type, TOPICS['odom'].name, TOPICS['odom'].qos)
    assert spin_until(executor, lambda: odom.get_subscription_count() > 0, 15.0)

    def says_off_map():
        stamp = node.get_clock().now().nanoseconds
        odom.publish(OdometryState(stamp, (5000.0, 5000.0, 0.0), (0, 0, 0, 1.0), (0, 0, 0), (0, 0, 0)).to_msg())
        return any('is on no lane of CARLA__Town01' in st.message for st in statuses_named(reports, STATUS))

    assert spin_until(executor, says_off_map, 20.0), [st.message for st in statuses_named(reports, STATUS)][-3:]
    st = statuses_named(reports, STATUS)[-1]
    assert st.level == DiagnosticEntry.WARN and st.message.startswith('no patch: ')


def _error_status(tmp_path, overrides) -> DiagnosticEntry:
    """The first ERROR status of a follow_map node started with ``overrides`` (bounded wait)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from nonplanar_safety.nodes.road_map_node import RoadMapNode

    context = rclpy.context.Context()
    rclpy.init(context=context)
    node = peer = executor = None
    try:
        node = RoadMapNode(context=context, namespace='/ego', parameter_overrides=overrides)
        peer = rclpy.create_node('follow_map_peer', namespace='/ego', context=context)
        reports: list[DiagnosticReport] = []
        dspec = TOPICS['diagnostics']
        peer.create_subscription(dspec.msg_type, dspec.name, lambda m: reports.append(DiagnosticReport.from_msg(m)), 50)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        executor.add_node(peer)

        def errors():
            return [st for st in statuses_named(reports, STATUS) if st.level == DiagnosticEntry.ERROR]

        assert spin_until(executor, errors, 20.0), [st.message for st in statuses_named(reports, STATUS)][-3:]
        return errors()[0]
    finally:
        if executor is not None:
            executor.shutdown()
        for n in (peer, node):
            if n is not None:
                n.destroy_node()
        context.try_shutdown()


def test_a_map_that_does_not_load_gives_an_error_diagnostic(tmp_path):
    bad = tmp_path / 'broken.xodr'
    bad.write_text('<OpenDRIVE><road id="1"')
    st = _error_status(tmp_path, [Parameter('road', value=str(bad)), Parameter('follow_map', value=True)])
    assert st.message.startswith('no patch: map or route not usable: ') and 'bad XML at line 1' in st.message


def test_a_planned_route_to_a_road_the_map_lacks_gives_an_error_diagnostic(tmp_path):
    overrides = [
        Parameter('road', value=str(TOWN01)),
        Parameter('follow_map', value=True),
        Parameter('route_from', value='0:-1'),
        Parameter('route_to', value='9999:-1'),
    ]
    st = _error_status(tmp_path, overrides)
    assert st.message.startswith('no patch: map or route not usable: ') and "no road '9999'" in st.message
