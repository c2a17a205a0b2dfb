"""Joints between the roads of a route as real maps leave them: sub-mm gaps that must not add up, gaps of 1-2 mm,
sub-mm steps of the lane width, steps in height, all-zero shape records, and a tight turn that folds the half-lane
margin.

Each map is a chain of straight 10 m roads along x with one right lane (written here), changed where the case
needs it. CARLA towns leave 1.1-1.8 mm between roads (11 public towns, 500 routes measured).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from nonplanar_safety.road import RoadError
from nonplanar_safety.road.lane_steps import HEIGHT_STEP
from nonplanar_safety.road.opendrive import JOINT_GAP_TOL, load_xodr
from nonplanar_safety.road.plan_refit import BRIDGE_MAX_ALONG


def _road(
    i: int,
    n: int,
    x: float,
    width: float = 3.5,
    plan: str = '',
    lateral: str = '',
    lanes: str = '',
    z: float = 0.0,
    length: float = 10.0,
) -> str:
    pred = f'<predecessor elementType="road" elementId="{i - 1}" contactPoint="end"/>' if i else ''
    succ = f'<successor elementType="road" elementId="{i + 1}" contactPoint="start"/>' if i < n - 1 else ''
    link = ('<predecessor id="-1"/>' if i else '') + ('<successor id="-1"/>' if i < n - 1 else '')
    plan = plan or f'<geometry s="0" x="{x!r}" y="0" hdg="0" length="{length!r}"><line/></geometry>'
    length = 3.0 if 'length="3"' in plan else length
    return (
        f'<road length="{length}" id="{i}" junction="-1"><link>{pred}{succ}</link><planView>{plan}</planView>'
        f'<elevationProfile><elevation s="0" a="{z!r}" b="0" c="0" d="0"/></elevationProfile>'
        f'<lateralProfile>{lateral}</lateralProfile><lanes><laneSection s="0"><center><lane id="0" type="none"/>'
        f'</center><right><lane id="-1" type="driving"><link>{link}</link><width sOffset="0" a="{width!r}" b="0" '
        f'c="0" d="0"/></lane>{lanes}</right></laneSection></lanes></road>'
    )


def _map(tmp_path, roads: list[str]):
    path = tmp_path / 'joints.xodr'
    path.write_text(
        '<?xml version="1.0"?><OpenDRIVE><header revMajor="1" revMinor="6"/>' + ''.join(roads) + '</OpenDRIVE>'
    )
    return path


def _jump(road, s: float, y: float = -1.75) -> float:
    """|x(s + h, y) - x(s - h, y)| - 2 h |x_s|: the surface's step across station s [m] (h = 1e-7 m)."""
    h = 1e-7
    step = road.position(np.array([s + h]), np.array([y]))[0] - road.position(np.array([s - h]), np.array([y]))[0]
    return float(np.linalg.norm(step) - 2 * h * np.linalg.norm(road.partials(np.array([s]), np.array([y])).xs[0]))


def test_sub_millimetre_gaps_between_roads_do_not_add_up(tmp_path):
    """Three roads, each starting 0.6 mm beyond the end of the one before (within POS_TOL each, 1.2 mm summed): the
    route imports, every road starts where the map puts it (1e-12 m), and the surface steps by the gap at each
    joint (1e-9 m), no more."""
    path = _map(tmp_path, [_road(i, 3, i * 10.0006) for i in range(3)])
    road = load_xodr(path, '0,1,2', -1)
    for i in range(3):
        start = road.plan.evaluate(np.array([10.0 * i]))
        assert start.x[0] == pytest.approx(i * 10.0006, abs=1e-12)
    for s in (10.0, 20.0):
        assert _jump(road, s) == pytest.approx(0.0006, abs=1e-9)


def test_a_joint_gap_of_a_millimetre_or_two_is_accepted_and_noted(tmp_path):
    path = _map(tmp_path, [_road(0, 2, 0.0), _road(1, 2, 10.0012)])
    road = load_xodr(path, '0,1', -1)
    assert any('road 1 / planView: starts 0.0012 m from the end of road 0' in w for w in road.warnings), road.warnings
    assert _jump(road, 10.0) == pytest.approx(0.0012, abs=1e-9)


def test_a_larger_joint_gap_is_refused_naming_both_roads(tmp_path):
    # a gap along the road beyond JOINT_GAP_TOL (kept as is) and BRIDGE_MAX_ALONG (bridged, test_road_joint_bridge.py)
    gap = BRIDGE_MAX_ALONG + 0.05
    path = _map(tmp_path, [_road(0, 2, 0.0), _road(1, 2, 10.0 + gap)])
    with pytest.raises(
        RoadError,
        match=rf'road 1 lane -1 does not continue road 0 lane -1: .* tolerance {JOINT_GAP_TOL} m.*beyond what a '
        'bridge between roads smooths',
    ):
        load_xodr(path, '0,1', -1)


def test_a_height_step_between_roads_is_smoothed_out_in_the_elevation(tmp_path):
    """LGSVL borregasave road 6 -> road 11: the lane centres are 3 cm apart in plan and 8.6 cm in height. Here two
    40 m roads, the second 3 cm further along and 8.6 cm higher: the plan gap is bridged and the height step
    blended out after the joint over sqrt(6 J / HEIGHT_STEP.bend) = 22.7 m (the road leaves room): the height at
    the lane centre is continuous with a continuous slope, bends by at most 6 J / L^2 = HEIGHT_STEP.bend, and is
    the map's outside the window."""
    jump = 0.086
    path = _map(tmp_path, [_road(0, 2, 0.0, length=40.0), _road(1, 2, 40.03, z=jump, length=40.0)])
    road = load_xodr(path, '0,1', -1)
    window = math.sqrt(6.0 * jump / HEIGHT_STEP.bend)
    note = [w for w in road.warnings if 'higher' in w]
    assert note == [
        f'road 1 lane -1: starts {jump:.4g} m higher than road 0 lane -1 ends: smoothed out over s = 40..'
        f'{40.0 + window:.6g} m ({window:.4g} m), bending the road in height by up to {HEIGHT_STEP.bend:.2g} 1/m'
    ], road.warnings

    def z(s):
        s = np.atleast_1d(np.asarray(s, dtype=float))
        return road.position(s, np.full_like(s, -1.75))[:, 2]

    h = 1e-6
    # continuous (1e-9 m: evaluation rounding at 1e-6 m either side, the slope times 2e-6 m) with its slope (the
    # one-sided differences agree to 1e-6: h times the bend)
    assert z(40.0 + h)[0] - z(40.0 - h)[0] == pytest.approx(0.0, abs=1e-9)
    slope_before = (z(40.0 - h) - z(40.0 - 2 * h))[0] / h
    slope_after = (z(40.0 + 2 * h) - z(40.0 + h))[0] / h
    assert slope_after == pytest.approx(slope_before, abs=1e-6)
    # the map's outside the window (1e-12 m: the profiles' own records there)
    np.testing.assert_allclose(z([5.0, 39.0]), 0.0, atol=1e-12)
    np.testing.assert_allclose(z([40.0 + window + 0.1, 79.0]), jump, atol=1e-12)
    # the bend: J S''(u) / L^2 = J (6 - 12 u) / L^2, largest (HEIGHT_STEP.bend) at the window's ends. Central
    # second differences (step 0.05 m: exact on a cubic up to rounding, 1e-8 1/m at this step) against it, to 1e-3
    # of the largest
    s = np.linspace(40.0 + 0.1, 40.0 + window - 0.1, 400)
    d = 0.05
    bend = (z(s + d) - 2.0 * z(s) + z(s - d)) / d**2
    u = (s - 40.0) / window
    np.testing.assert_allclose(bend, jump * (6.0 - 12.0 * u) / window**2, rtol=0.0, atol=1e-3 * HEIGHT_STEP.bend)
    assert 6.0 * jump / window**2 == pytest.approx(HEIGHT_STEP.bend, rel=1e-12)


def test_a_height_step_before_a_short_road_is_blended_back_before_the_joint(tmp_path):
    """The same 8.6 cm step onto a 10 m road (then a 40 m one at its height): the window of 22.7 m has 10 m after the
    joint and reaches 12.7 m back into the first road; the blend is the same cubic over [27.3, 50] m, continuous
    across the joint, the map's height outside the window."""
    jump = 0.086
    roads = [
        _road(0, 3, 0.0, length=40.0),
        _road(1, 3, 40.03, z=jump, length=10.0),
        _road(2, 3, 50.03, z=jump, length=40.0),
    ]
    road = load_xodr(_map(tmp_path, roads), '0,1,2', -1)
    window = math.sqrt(6.0 * jump / HEIGHT_STEP.bend)
    start = 50.0 - window
    assert any(f'smoothed out over s = {start:.6g}..50 m ({window:.4g} m)' in w for w in road.warnings), road.warnings

    def z(s):
        s = np.atleast_1d(np.asarray(s, dtype=float))
        return road.position(s, np.full_like(s, -1.75))[:, 2]

    # continuous at the joint: 1e-6 m either side differ by 2e-6 m x the blend's slope there (1.5 J / L at most:
    # 1.1e-8 m) and rounding
    assert z(40.0 + 1e-6)[0] - z(40.0 - 1e-6)[0] == pytest.approx(0.0, abs=2e-8)
    np.testing.assert_allclose(z([5.0, start - 0.1]), 0.0, atol=1e-12)
    np.testing.assert_allclose(z([50.1, 89.0]), jump, atol=1e-12)
    # before the joint the map's 0 plus J S(u), after it the map's J plus J (S(u) - 1): J S(u) throughout
    s = np.linspace(start + 0.1, 49.9, 300)
    u = (s - start) / window
    np.testing.assert_allclose(z(s), jump * (3.0 * u**2 - 2.0 * u**3), atol=1e-9)


@pytest.mark.parametrize(
    ('x', 'message'),
    [
        # the reference lines continue: only the height steps
        (10.0, r'road 1 lane -1: starts 0\.25 m higher than road 0 lane -1 ends \(tolerance 0\.2 m\)'),
        # 3 cm apart in plan too: the bridge refuses it, naming its height limit
        (
            10.03,
            r'road 1 lane -1 does not continue road 0 lane -1: the lane centres are 0\.2518 m apart at the joint '
            rf'\(0\.03 m along, 0 m across the road, 0\.25 m in height; tolerance {JOINT_GAP_TOL} m in plan, 0\.2 m in '
            r'height\).*beyond what a bridge between roads smooths: .*, 0\.2 m in height',
        ),
    ],
)
def test_a_height_step_beyond_the_limit_is_refused_naming_both_roads(tmp_path, x, message):
    path = _map(tmp_path, [_road(0, 2, 0.0), _road(1, 2, x, z=0.25)])
    with pytest.raises(RoadError, match=message):
        load_xodr(path, '0,1', -1)


def test_a_step_of_the_cross_slope_at_a_joint_is_refused_naming_both_roads(tmp_path):
    # road 1 banked by 0.02 rad from its start, road 0 flat: the lane centres meet (their 3.5 cm step in height is
    # blended out), the surface beside the lane steps by about 0.02 rad x the lever arm from the lane centre,
    # beyond road_yaml's joint tolerance (JOINT_POS_TOL + HDG_TOL x the width)
    bank = '<superelevation s="0" a="0.02" b="0" c="0" d="0"/>'
    path = _map(tmp_path, [_road(0, 2, 0.0, length=40.0), _road(1, 2, 40.0, lateral=bank, length=40.0)])
    with pytest.raises(
        RoadError, match=r'reference_shift\[1\]: the surface jumps by .* \(the joint of road 0 and road 1\)$'
    ):
        load_xodr(path, '0,1', -1)


def test_a_5_mm_joint_gap_is_bridged(tmp_path):
    path = _map(tmp_path, [_road(0, 2, 0.0), _road(1, 2, 10.0 + 2 * JOINT_GAP_TOL)])
    road = load_xodr(path, '0,1', -1)
    assert any('road 1 lane -1: starts 0.005 m from road 0 lane -1' in w and 'bridged' in w for w in road.warnings)
    assert _jump(road, 10.0) < 1e-6  # the gap is gone (the closed-form checks: test_road_joint_bridge.py)


def test_a_sub_millimetre_width_step_at_a_joint_is_blended(tmp_path):
    """Lane widths 3.5 m and 3.49985 m on either side of a joint (0.15 mm): the route imports, the width is
    continuous across the joint (1e-12 m) and reaches the next road's own width after the blend (LANE_STEP_BLEND
    or the road's end)."""
    path = _map(tmp_path, [_road(0, 2, 0.0), _road(1, 2, 10.0, width=3.49985)])
    road = load_xodr(path, '0,1', -1)
    w = road.lane_width_at(np.array([10.0 - 1e-9, 10.0, 20.0]))
    assert w[0] == pytest.approx(w[1], abs=1e-9) and w[2] == pytest.approx(3.49985, abs=1e-12)


def test_all_zero_shape_records_at_several_stations_are_a_flat_cross_section(tmp_path):
    zero = ''.join(f'<shape s="{s}" t="{t}" a="0" b="0" c="0" d="0"/>' for s in (0, 5) for t in (-3.5, 0))
    road = load_xodr(_map(tmp_path, [_road(0, 1, 0.0, lateral=zero)]), '0', -1)
    assert road.shape_profile.is_zero


def test_the_half_lane_margin_gives_way_on_the_inside_of_a_tight_turn(tmp_path):
    """A two-lane straight (the surface may reach 7 m to the right), then lane -1 onto a road turning right on a
    4 m radius: the margin beside the lane is narrowed on the right to where the surface does not fold (noted), the
    lane itself stays inside, and the route imports."""
    wide = _road(
        0, 2, 0.0, lanes='<lane id="-2" type="driving"><link/><width sOffset="0" a="3.5" b="0" c="0" d="0"/></lane>'
    )
    turn = _road(
        1, 2, 10.0, plan='<geometry s="0" x="10.0" y="0" hdg="0" length="3"><arc curvature="-0.25"/></geometry>'
    )
    road = load_xodr(_map(tmp_path, [wide, turn]), '0,1', -1)
    assert any('narrowed on the right' in w for w in road.warnings), road.warnings
    assert -0.95 / 0.25 <= road.y_min <= -3.5  # inside the fold limit, outside the lane [-3.5, 0]
