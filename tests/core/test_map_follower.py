"""The road in the followed lane's frame, locating a vehicle on a whole map, and route windows through junctions.

Maps: CARLA Town01 (tests/data/maps, CC-BY 4.0: its README). Tolerances are stated where they are used.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from road_fd import H, assert_partials_match_fd

from nonplanar_safety.road import Localizer, OffRoadError, RoadError, load_road
from nonplanar_safety.road.lane_frame import LaneFrame
from nonplanar_safety.road.map_follower import MapFollower
from nonplanar_safety.road.map_index import MapIndex
from nonplanar_safety.road.opendrive import load_xodr
from nonplanar_safety.road.route import RouteStep

MAPS = Path(__file__).resolve().parents[1] / 'data' / 'maps'
TOWN01 = MAPS / 'CARLA__Town01.xodr'
MOUNTAIN = Path(__file__).resolve().parents[2] / 'ros2_ws/src/nonplanar_safety/config/roads/mountain_s_curve.yaml'


@pytest.fixture(scope='module')
def town01() -> MapIndex:
    return MapIndex(TOWN01)


def _vehicle_at(frame, u: float, eta: float = 0.0, yaw: float = 0.0, height: float = 0.5):
    """World position of a CoM ``height`` [m] above the surface point (u, eta) and a body frame along x_u, turned
    by ``yaw`` [rad] about the normal."""
    p = frame.partials(np.array([u]), np.array([eta]))
    xs = p.xs[0] / np.linalg.norm(p.xs[0])
    n = np.cross(p.xs[0], p.xy[0])
    n /= np.linalg.norm(n)
    ex = np.cos(yaw) * xs + np.sin(yaw) * np.cross(n, xs)
    return p.x[0] + height * n, np.stack([ex, np.cross(n, ex), n], axis=1)


# ----------------------------------------------------------------------------------------------- lane frame
def _frame_samples(frame: LaneFrame, n: int = 300, seed: int = 0):
    """Seeded (u, eta) inside the frame, away (2 H) from every breakpoint in s, including the lane centre's."""
    rng = np.random.default_rng(seed)
    road = frame.road
    u = rng.uniform(frame.s_min, frame.s_max, n)
    eta = rng.uniform(-frame.half_width, frame.half_width, n) * 0.9
    breaks = np.concatenate(
        [road.breakpoints, [] if road.lane_center_profile is None else road.lane_center_profile.start]
    )
    ok = np.min(np.abs(frame.road_s(u)[:, None] - breaks[None, :]), axis=1) > 2 * H
    return u[ok], eta[ok]


@pytest.mark.parametrize(
    'road',
    [
        load_road(MOUNTAIN),  # a constant lane offset (-1.75 m) on a banked, climbing S-curve
        load_xodr(MAPS / 'xodr__lane_width_and_offset.xodr'),  # a lane centre that moves sideways (laneOffset)
    ],
    ids=['mountain_s_curve', 'lane_width_and_offset'],
)
@pytest.mark.parametrize('offset', [0.0, 137.25])
def test_lane_frame_partials_are_the_derivatives_of_its_position(road, offset):
    """Central differences of the re-parametrized surface (road_fd's H and TOL, same reasoning: the chain rule
    adds terms of the lane centre's first and second derivative, a wrong or missing one is >= 1e-3)."""
    frame = LaneFrame(road, s_offset=offset)
    assert_partials_match_fd(frame, *_frame_samples(frame))


def test_lane_frame_zero_is_the_lane_centre_and_u_the_shifted_station():
    road = load_xodr(MAPS / 'xodr__lane_width_and_offset.xodr')
    frame = LaneFrame(road, s_offset=50.0)
    s = np.linspace(road.s_min, road.s_max, 41)
    np.testing.assert_array_equal(frame.position(s + 50.0, np.zeros_like(s)), road.position(s, road.lane_center_y(s)))
    assert (frame.s_min, frame.s_max) == (road.s_min + 50.0, road.s_max + 50.0)
    # the frame's half width keeps every |eta| <= half_width inside the road's surface [-half_width, half_width]
    yc = road.lane_center_y(np.linspace(road.s_min, road.s_max, 2001))
    assert np.all(np.abs(yc) + frame.half_width <= road.half_width + 1e-12)


def test_lane_frame_half_width_is_what_the_surface_leaves_beside_the_lane_centre():
    """A lane at the edge of the surface (offset 2.25 m, width 3.5 m, half_width 4 m) leaves 1.75 m beside its
    centre on that side: the frame's symmetric |eta| limit. A non-finite offset is refused."""
    road = load_road('straight', {'half_width': 4.0})
    edge = type(road).from_mapping({**road.definition, 'lane_offset': 2.25})
    assert LaneFrame(edge).half_width == pytest.approx(1.75, abs=1e-12)
    with pytest.raises(RoadError, match='s_offset: expected a finite number'):
        LaneFrame(road, s_offset=float('nan'))


# ----------------------------------------------------------------------------------------------- the map index
def test_locate_finds_the_lane_of_a_vehicle_anywhere_on_the_map(town01):
    """50 seeded vehicles on lane centres of Town01 (every entry lane of every road, random station, 0.5 m CoM
    height). The located lane's centre passes under the vehicle (|eta| < 1 mm: the localizer's Newton tolerance is
    1e-10 m; junction roads overlap at their ends, so another road than the drawn one may be returned, but then its
    lane centre is under the vehicle too), with the vehicle's heading (|theta_s| < 1e-6 rad)."""
    rng = np.random.default_rng(14)
    steps = [st for rid in town01.source.road_ids for st in town01.entry_steps(rid)]
    same = 0
    for k in rng.choice(len(steps), 50):
        step = steps[k]
        frame = town01.step_frame(step)
        u = rng.uniform(frame.s_min + 0.5, frame.s_max - 0.5)
        pos, R = _vehicle_at(frame, u)
        loc = town01.locate(pos, R)
        assert abs(loc.pose.y) < 1e-3 and abs(loc.pose.theta_s) < 1e-6, (step, loc)
        assert loc.pose.n == pytest.approx(0.5, abs=1e-6)
        same += loc.step == step and abs(loc.pose.s - u) < 1e-6
    assert same >= 35  # most draws are outside junctions, where the lane is unique


def test_locate_takes_the_lane_driven_in_the_vehicle_direction(town01):
    """Turned by 180 degrees on a two-way road, the vehicle is in the other direction's lane."""
    step = town01.entry_steps('0')[0]
    frame = town01.step_frame(step)
    pos, R = _vehicle_at(frame, 10.0)
    assert town01.locate(pos, R).step == step
    pos, R = _vehicle_at(frame, 10.0, yaw=np.pi)
    other = town01.locate(pos, R)
    assert other.step.road_id == '0' and other.step.reverse != step.reverse and abs(other.pose.theta_s) < 0.5


def test_a_vehicle_off_the_map_is_reported_with_where_it_is(town01):
    with pytest.raises(
        OffRoadError, match=r'vehicle at \(5000\.00, 5000\.00, 0\.00\) m is on no lane of CARLA__Town01'
    ):
        town01.locate(np.array([5000.0, 5000.0, 0.0]), np.eye(3))


# ----------------------------------------------------------------------------------------------- route windows
def _drive(index: MapIndex, follower: MapFollower, step: RouteStep, distance: float, du: float = 1.0):
    """Drive the lane centre from 5 m into ``step`` for ``distance`` [m] in steps of ``du``; rebuild windows as the
    node does. Returns (roads driven, windows, the vehicle's stations at each rebuild)."""
    frame = index.step_frame(step)
    pos, R = _vehicle_at(frame, 5.0)
    window, u = follower.relocate(None, index.locate(pos, R))
    loc = Localizer(window.frame, half_width=window.frame.half_width)
    driven, windows, rebuilds = [], [window], []
    for _ in range(int(distance / du)):
        u += du
        if u > window.end - 1.0:
            break
        pos, R = _vehicle_at(window.frame, u)
        pose = loc.update(pos, R)
        assert abs(pose.s - u) < 1e-6 and abs(pose.y) < 1e-6  # the window's own localizer follows the vehicle
        st = window.steps[window.step_index(u)]
        if not driven or driven[-1] != st:
            driven.append(st)
        if follower.needs_advance(window, u):
            window = follower.advance(window, u)
            windows.append(window)
            rebuilds.append(u)
            loc = Localizer(window.frame, half_width=window.frame.half_width)
            loc.warm_start(u, 0.0)
        # the window reaches `ahead` in front of the vehicle unless it ends at a dead end (and says so)
        if window.end - u < follower.ahead - 1e-6:
            assert window.note.startswith('no road continues'), (u, window.end, window.note)
            assert not index.continuations(window.steps[-1])
        else:
            assert not window.note, window.note
    return driven, windows, rebuilds


def test_a_vehicle_is_followed_through_three_junctions_without_a_jump_in_the_surface(town01):
    """Drive 600 m of Town01 from road 0 following the lane, straightest at each junction.

    Across a rebuild the same station is the same place: the old and new windows' surfaces agree on their overlap
    (positions to 2 mm: the plan view of a road continues the previous road's end where the two are within the
    importer's POS_TOL of 1 mm, so a window that starts one road later places the road up to 1 mm per joint
    differently; the partials to 1e-9, being the same analytic formulas). Inside a window the surface is continuous
    across road and junction joints (the step of x over 2e-4 m of station, minus |x_u| times it, below 1 cm: the
    importer accepts a joint within POS_TOL + HDG_TOL * 2 half_width, road_yaml's reference-shift check)."""
    follower = MapFollower(town01, ahead=190.0)
    driven, windows, _ = _drive(town01, follower, town01.entry_steps('0')[0], 600.0)
    junctions = [st for st in driven if town01.xmap.roads[st.road_id].junction != '-1']
    assert len(junctions) >= 3, [str(s) for s in driven]
    eta = np.linspace(-2.0, 2.0, 5)
    for old, new in zip(windows[:-1], windows[1:], strict=True):
        lo, hi = max(old.frame.s_min, new.frame.s_min), min(old.end, new.end)
        assert hi - lo > 100.0  # the windows overlap by the road behind and most of the look-ahead
        U, E = np.meshgrid(np.linspace(lo, hi, 500), eta, indexing='ij')
        a, b = old.frame.partials(U, E), new.frame.partials(U, E)
        assert np.abs(a.x - b.x).max() < 2e-3
        for name in ('xs', 'xy', 'xss', 'xsy', 'xyy'):
            assert np.abs(getattr(a, name) - getattr(b, name)).max() < 1e-9, name
    for w in windows:
        joints = np.array(w.starts[1:])
        if joints.size == 0:
            continue
        U, E = np.meshgrid(joints, eta, indexing='ij')
        h = 1e-4
        step = w.frame.position(U + h, E) - w.frame.position(U - h, E)
        speed = np.linalg.norm(w.frame.partials(U, E).xs, axis=-1)
        assert np.all(np.linalg.norm(step, axis=-1) - 2 * h * speed < 1e-2)


def test_a_planned_route_is_followed_where_it_differs_from_the_straightest(town01):
    """At the first junction after road 0 the planned route turns where the straightest continuation would not."""
    start = town01.entry_steps('0')[0]
    first = MapFollower(town01, ahead=150.0).next_step(start)
    options = town01.continuations(start)
    turn = next((c.step for c in options if c.step != first), None)
    if turn is None:
        pytest.skip('road 0 of Town01 has a single continuation')
    follower = MapFollower(town01, ahead=150.0, route=[start, turn])
    assert follower.next_step(start) == turn
    window = follower.start(town01.locate(*_vehicle_at(town01.step_frame(start), 5.0)))
    assert window.steps[:2] == (start, turn)


def test_a_window_ends_at_a_dead_end_and_says_so(town01):
    follower = MapFollower(town01, ahead=5000.0)
    window = follower.start(town01.locate(*_vehicle_at(town01.step_frame(town01.entry_steps('0')[0]), 5.0)))
    assert window.note  # Town01 has no 5 km without a dead end, or the window limit
    assert len(window.steps) <= 40


@pytest.fixture(scope='module')
def town06() -> MapIndex:
    return MapIndex(MAPS / 'CARLA__Town06.xodr')


def test_a_lane_change_is_located_in_the_new_lane_and_the_road_keeps_its_stations(town06):
    """Town06 road 10 has three lanes one way: a vehicle that moved from lane -3 to lane -4 is located in lane -4
    (its centre under the vehicle, 1 mm) and the new window gives road 10 the station it had in the old one."""
    follower = MapFollower(town06, ahead=150.0)
    frame = town06.step_frame(RouteStep('10', False, -3))
    window = follower.start(town06.locate(*_vehicle_at(frame, 20.0)))
    assert window.steps[0] == RouteStep('10', False, -3)
    other = town06.step_frame(RouteStep('10', False, -4))
    loc = town06.locate(*_vehicle_at(other, 30.0))
    assert loc.step == RouteStep('10', False, -4) and abs(loc.pose.y) < 1e-3
    new, u = follower.relocate(window, loc)
    assert new.steps[0] == RouteStep('10', False, -4)
    assert new.starts[0] == window.starts[0] and u == pytest.approx(window.starts[0] + 30.0, abs=1e-6)


def test_a_jump_to_another_road_starts_a_fresh_window_there(town06):
    """A vehicle teleported to a road outside its window (a simulator reset, a re-localization upstream) is
    located there and gets a window of its own from that road's entry."""
    follower = MapFollower(town06, ahead=150.0)
    window = follower.start(town06.locate(*_vehicle_at(town06.step_frame(RouteStep('10', False, -3)), 20.0)))
    far = RouteStep('18', False, -5)
    assert far not in window.steps
    loc = town06.locate(*_vehicle_at(town06.step_frame(far), 40.0))
    new, u = follower.relocate(window, loc)
    assert new.steps[0].road_id == '18' and new.starts[0] == 0.0 and u == pytest.approx(40.0, abs=1e-6)
    # the window's own localizer no longer finds the vehicle (it is not on the old window's surface)
    old = Localizer(window.frame, half_width=window.frame.half_width)
    with pytest.raises(OffRoadError):
        old.update(*_vehicle_at(town06.step_frame(far), 40.0))


def test_a_vehicle_is_followed_from_an_on_ramp_through_the_merge():
    """esmini's soderleden: from the on-ramp (road 1, lane -1) through junction 8 into road 0, where the ramp's lane
    -3 closes at s = 100 m and the route changes into lane -2 (:mod:`~nonplanar_safety.road.lane_steps`, a merge).
    The vehicle drives the window's lane centre (eta = 0) through the change: every window reaches past it, and the
    window's own localizer keeps the vehicle on the changing lane centre (1e-6 m, as on a lane), so the node does
    not see a lane change to relocate for."""
    index = MapIndex(MAPS / 'xodr__soderleden.xodr')
    follower = MapFollower(index, ahead=150.0)
    driven, windows, _ = _drive(index, follower, RouteStep('1', False, -1), 400.0)
    assert RouteStep('0', False, -3) in driven, [str(s) for s in driven]
    merge = [w for w in windows if RouteStep('0', False, -3) in w.steps]
    assert merge and all(any('(a merge)' in n for n in w.frame.road.warnings) for w in merge)
