"""The import failures junction routes showed on public maps (tools/route_survey.py), each from its map case:

* the default ``half_width`` comes from the followed lane, not from every lane of the road (sidewalks included);
* a followed lane that opens from zero width imports, with a note in ``Road.warnings``;
* a route step's lane that ends inside its road is not offered by the lane graph, and the importer names where
  it ends;
* a lane merge at a lane-section boundary is named as one; a step of a few cm is smoothed out (noted), a larger
  one refused naming the section.

Closed forms are from the XML's records (quoted); tolerances are stated where they are used.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from xodr_writer import straight_road

from nonplanar_safety.road import RoadError
from nonplanar_safety.road.lane_graph import continuations, lane_graph
from nonplanar_safety.road.lane_steps import LANE_STEP_BLEND, LANE_STEP_TOL
from nonplanar_safety.road.opendrive import LANE_EXCURSION_FRACTION, load_xodr, load_xodr_route
from nonplanar_safety.road.route import RouteStep
from nonplanar_safety.road.xodr_map import load_xodr_map

MAPS = Path(__file__).resolve().parents[1] / 'data' / 'maps'
TOWN01 = MAPS / 'CARLA__Town01.xodr'
LANE_OFFSET = MAPS / 'xodr__lane_offset_intersection.xodr'
CHANGED_SPEEDS = MAPS / 'xodr__multi_intersections_changed_speeds.xodr'
MERGE_SPLIT = MAPS / 'xodr__highway_example_with_merge_and_split.xodr'
SODERLEDEN = MAPS / 'xodr__soderleden.xodr'

#: [m] the importer adds 1e-6 m to the lane's sampled reach (rounding guard); compared within twice that
REACH_TOL = 2e-6


def _lane_reach(road, n: int = 20001) -> tuple[float, float]:
    """(max |y_c| + w / 2, max w) of the followed lane, sampled densely (independent of the importer's probes)."""
    s = np.linspace(road.s_min, road.s_max, n)
    w = road.lane_width_at(s)
    return float(np.max(np.abs(road.lane_center_y(s)) + 0.5 * w)), float(np.max(w))


def test_default_half_width_is_the_followed_lanes_reach_on_a_town01_junction_turn():
    # survey route of Town01: refused before with 'half_width: 8.3 m is too wide for the tightest curvature
    # 0.1239 1/m' (8.3 m: the outermost border of all lanes, sidewalks included)
    steps = [RouteStep('23', False, -1), RouteStep('277', False, -1), RouteStep('12', False, -1)]
    road = load_xodr_route(TOWN01, steps)
    reach, w_max = _lane_reach(road)
    # the lane's reach plus half its width; the dense sampling here and the importer's (8 per metre and every
    # record start) agree within REACH_TOL on these constant-width lanes
    assert road.half_width == pytest.approx(min(reach + LANE_EXCURSION_FRACTION * w_max, 8.3), abs=REACH_TOL)
    assert road.half_width < 8.3
    # the fold condition the road library checks holds with the narrower surface: |k| half_width < 0.95
    s = np.linspace(road.s_min, road.s_max, 20001)
    assert float(np.max(np.abs(road.curvature(s)))) * road.half_width < 0.95
    # an explicit half_width works as before: the old default is refused with the fold error
    with pytest.raises(RoadError, match=r'half_width: 8\.3 m is too wide for the tightest curvature'):
        load_xodr_route(TOWN01, steps, half_width=8.3)
    assert road.warnings == ()


def test_followed_lane_that_opens_from_zero_width_imports_with_a_note():
    # survey route: refused before with 'lane_width_profile: lane width 0 m <= 0 at s = 0.000'. Road 1, lane -1:
    # <width sOffset="0" a="0.0" b="0.0" c="0.01311473410248621" d="-0.00030899633346343077"/>, road length
    # 28.295339204595706: the lane opens from zero width at s = 0
    steps = [RouteStep('1', False, -1), RouteStep('10', False, -1), RouteStep('6', True, 1)]
    road = load_xodr_route(LANE_OFFSET, steps)
    c, d, length = 0.01311473410248621, -0.00030899633346343077, 28.295339204595706
    s = np.linspace(0.0, length, 50)
    np.testing.assert_allclose(road.lane_width_at(s), c * s**2 + d * s**3, atol=1e-9)  # re-expanded records
    assert road.lane_width == 0.0  # the minimum over the road
    assert len(road.warnings) == 1
    note = road.warnings[0]
    assert note.startswith('road 1 lane -1: the followed lane has zero width')
    # below 1 mm up to s = sqrt(1e-3 / c) = 0.276 m (the cubic term is 2e-6 m there); the note samples at 1/8 m
    assert 'from route s = 0.000 to 0.250 m' in note


def test_reversed_lane_closed_for_50_m_at_the_route_start():
    # road 202 (length 109), lane 1: width records at sOffset 0 (3.75), 33.5 (3.75 - 0.0173 u^2 + 4.52e-4 u^3,
    # zero with zero slope at u = 25.5, i.e. s = 59) and 59 (0): driven against s it is closed for s' in [0, 50]
    steps = [RouteStep('202', True, 1), RouteStep('201', False, -1), RouteStep('196', False, -1)]
    road = load_xodr_route(CHANGED_SPEEDS, steps)
    np.testing.assert_allclose(road.lane_width_at(np.linspace(0.0, 50.0, 11)), 0.0, atol=1e-12)
    assert road.lane_width_at(np.array([109.0 - 20.0]))[0] == pytest.approx(3.75, abs=1e-12)
    (note,) = road.warnings
    assert note.startswith('road 202 (driven against s) lane 1: the followed lane has zero width')
    # a double root: w = 0.0173 (s' - 50)^2 near it, below 1 mm up to 50 + sqrt(1e-3 / 0.0173) = 50.24
    end = float(note.split(' to ')[1].split(' m')[0])
    assert 50.0 <= end <= 50.0 + math.sqrt(1e-3 / 0.0173) + 0.125


def test_a_negative_followed_lane_width_is_still_refused(tmp_path):
    path = tmp_path / 'negative.xodr'
    path.write_text(
        """<?xml version="1.0"?>
<OpenDRIVE><header revMajor="1" revMinor="6"/>
  <road id="1" junction="-1" length="20">
    <planView><geometry s="0" x="0" y="0" hdg="0" length="20"><line/></geometry></planView>
    <lanes><laneSection s="0"><center><lane id="0" type="none"/></center>
      <right><lane id="-1" type="driving"><width sOffset="0" a="1.0" b="-0.1"/></lane></right>
    </laneSection></lanes>
  </road>
</OpenDRIVE>
"""
    )
    with pytest.raises(RoadError, match=r'lane_width_profile: lane width -1 m < 0 at s = 20\.000'):
        load_xodr(path)


def test_lane_graph_offers_no_step_into_a_lane_that_ends_inside_its_road():
    # survey route 8(rev):1 7(rev):1 1(rev):3, refused before with 'road 1 / lanes / laneSection[0]: lane 3 not
    # found'. Road 1: lane 3 only in laneSection[1] (s = 10, opening from width 0, no predecessor link) and [2]
    # (s = 100, predecessor 3): driven against s it ends at s = 10
    xmap = load_xodr_map(MERGE_SPLIT)
    graph = lane_graph(xmap)
    # road 7's lane 1 (a ramp of junction 2) links only to that lane: it is a dead end for a route step now
    # (a vehicle would have to change lanes in road 1, which a RouteStep does not model)
    assert continuations(xmap, RouteStep('7', True, 1), graph) == []
    # the lanes of road 1 that run through it are still offered after it, and import
    nexts = [c.step for c in continuations(xmap, RouteStep('1', True, 2), graph)]
    assert nexts
    for step in nexts:
        load_xodr_route(MERGE_SPLIT, [RouteStep('1', True, 2), step])
    # the importer names where the lane ends
    with pytest.raises(RoadError, match=r'laneSection\[1\] / lane\[3\] has no link / predecessor: the lane ends'):
        load_xodr_route(MERGE_SPLIT, [RouteStep('8', True, 1), RouteStep('7', True, 1), RouteStep('1', True, 3)])


def _two_section_road(tmp_path, second_width: float) -> Path:
    """A straight 60 m road; lane -1 is 3.5 m wide in laneSection[0] (s = 0) and ``second_width`` in [1]
    (s = 30, linked): a width step at s = 30 moves the lane centre by half of it."""
    first = (
        '<right><lane id="-1" type="driving"><link><successor id="-1"/></link>'
        '<width sOffset="0" a="3.5"/></lane></right>'
    )
    second = (
        '<right><lane id="-1" type="driving"><link><predecessor id="-1"/></link>'
        f'<width sOffset="0" a="{second_width}"/></lane></right>'
    )
    return straight_road(tmp_path / 'step.xodr', 60.0, [(0.0, first), (30.0, second)], road_id='1')


def test_a_step_of_a_few_cm_is_smoothed_out_and_noted(tmp_path):
    step = 0.03  # [m] width step, within LANE_STEP_TOL
    road = load_xodr(_two_section_road(tmp_path, 3.5 + step))
    # before the boundary and after the blend: the XML's lane exactly (centre -w/2)
    s_before = np.linspace(0.0, 30.0, 31)[:-1]
    s_after = np.linspace(30.0 + LANE_STEP_BLEND, 60.0, 21)
    np.testing.assert_allclose(road.lane_width_at(s_before), 3.5, atol=1e-12)
    np.testing.assert_allclose(road.lane_center_y(s_before), -1.75, atol=1e-12)
    np.testing.assert_allclose(road.lane_width_at(s_after), 3.5 + step, atol=1e-12)
    np.testing.assert_allclose(road.lane_center_y(s_after), -(3.5 + step) / 2, atol=1e-12)
    # across the boundary: continuous (the road library's 1e-4 m profile continuity), monotone, between both
    s = np.linspace(30.0 - 1e-9, 30.0 + LANE_STEP_BLEND, 2001)
    w = road.lane_width_at(s)
    assert abs(w[0] - 3.5) < 1e-8 and np.all(np.diff(w) >= -1e-12)
    # the C1 blend's largest slope 1.5 step / L (closed form of step (3u^2 - 2u^3))
    slope = np.diff(w) / np.diff(s)
    assert float(slope.max()) == pytest.approx(1.5 * step / LANE_STEP_BLEND, rel=1e-3)
    # both are noted: the centre steps by half the width step (-(3.5 + step) / 2 + 1.75)
    # both are noted, with the bend 6 |step| / L^2 each blend adds
    assert road.warnings == (
        'road 1 / lanes / laneSection[1] / lane[-1]: the centre of the followed lane steps by -0.015 m at s = 30: '
        'smoothed out over s = 30..40 m (10 m), bending the lane by up to 0.0009 1/m',
        'road 1 / lanes / laneSection[1] / lane[-1]: the width of the followed lane steps by 0.03 m at s = 30: '
        'smoothed out over s = 30..40 m (10 m), bending the lane by up to 0.0018 1/m',
    )


def test_a_larger_step_is_refused_naming_the_section(tmp_path):
    bad = 2.0 * LANE_STEP_TOL + 0.01  # the centre moves by half of it: beyond LANE_STEP_TOL
    with pytest.raises(RoadError, match=r'road 1 / lanes / laneSection\[1\]: the centre of lane -1 .* jumps by'):
        load_xodr(_two_section_road(tmp_path, 3.5 + bad))


def test_a_2_cm_step_inside_a_town06_lane_section_is_smoothed_out():
    # Town06 road 810 (length 36.55), laneSection[0], lane -3 (driving) outside the shoulders -1 (0.635 m) and
    # -2 (0.5 m): at sOffset 1.21 both the laneOffset and the lane's width records restart without continuing the
    # cubic before them (refused before: 'lane_center_profile[1].a: discontinuous profile: 1.75 != end of
    # previous record 1.729775')
    town06 = MAPS / 'CARLA__Town06.xodr'
    road = load_xodr(town06, road_id='810', lane=-3)
    s1 = 1.2099999999999795
    w0 = (3.5494968531915245, -7.7994243533640560e-3, 2.6289903440801130e-4, 3.6122428468349163e-6)
    o0 = (4.6440459936827425, -7.7994243533640560e-3, 2.6289903440799238e-4, 3.6122428468486251e-6)

    def cubic(co, s):
        return co[0] + s * (co[1] + s * (co[2] + s * co[3]))

    # before the record start: the XML's lane (centre = offset - shoulders - w / 2), its width exactly; the centre
    # also turns there (both records slope by -7.8e-3, the ones after are flat), a corner rounded over the 1.21 m
    # the road leaves before it: within (2 / 27) |turn| w of the XML (3.2e-4 m), exact at the road's start
    s = np.linspace(0.0, s1, 20)[:-1]
    np.testing.assert_allclose(road.lane_width_at(s), cubic(w0, s), atol=1e-12)
    xml_centre = cubic(o0, s) - 1.135 - 0.5 * cubic(w0, s)
    turn = -(o0[1] + s1 * (2 * o0[2] + 3 * s1 * o0[3])) + 0.5 * (w0[1] + s1 * (2 * w0[2] + 3 * s1 * w0[3]))
    assert turn == pytest.approx(3.57e-3, abs=1e-5)
    assert np.max(np.abs(road.lane_center_y(s) - xml_centre)) <= 2 / 27 * abs(turn) * s1 + 1e-12
    assert road.lane_center_y(0.0) == pytest.approx(xml_centre[0], abs=1e-12)
    # after the blend: the XML's lane exactly, 3.5 m wide, centre 4.635 - 1.135 - 1.75 = 1.75
    s = np.linspace(s1 + LANE_STEP_BLEND, road.s_max, 20)
    np.testing.assert_allclose(road.lane_width_at(s), 3.5, atol=1e-12)
    np.testing.assert_allclose(road.lane_center_y(s), 1.75, atol=1e-12)
    # continuous across s1 (the road library's profile continuity, 1e-4 m)
    near = np.array([s1 - 1e-9, s1 + 1e-9])
    assert abs(float(np.diff(road.lane_width_at(near))[0])) < 1e-4
    assert abs(float(np.diff(road.lane_center_y(near))[0])) < 1e-4
    w_step = 3.5 - cubic(w0, s1)  # -0.04045 m
    c_step = 1.75 - (cubic(o0, s1) - 1.135 - 0.5 * cubic(w0, s1))  # 0.02023 m
    steps = [n for n in road.warnings if ' steps by ' in n]
    assert [n.split(' steps by ')[1].split(' m')[0] for n in steps] == [f'{c_step:.4g}', f'{w_step:.4g}']
    assert all(n.startswith('road 810 / lanes / laneSection[0] / lane[-3]: the ') for n in steps)
    (corner,) = [n for n in road.warnings if n not in steps]
    assert corner.startswith(f'road 810: the followed lane centre turns by {turn:.3g} rad at s = 1.21 m of the road')


def test_a_50_cm_width_step_inside_a_lane_section_is_refused_naming_the_lane():
    # Town06 road 400, lane 3: at s = 30.9 inside laneSection[0] its width restarts at 3.5 m where the record before
    # ends at 3.0 m (the laneOffset continues): the width steps by 0.5 m, beyond LANE_STEP_TOL; the centre by 0.25 m
    # (within it, smoothed out before the width is looked at)
    assert 0.25 < LANE_STEP_TOL < 0.5
    with pytest.raises(
        RoadError,
        match=r'road 400 / lanes / laneSection\[0\] / lane\[3\]: the width of the followed lane '
        r'jumps by 0\.5 m at s = 30\.9 inside the lane section, where a width or laneOffset record starts '
        r'\(tolerance 0\.4 m\)',
    ):
        load_xodr(MAPS / 'CARLA__Town06.xodr', road_id='400', lane=3)


def _offset_road(tmp_path, offsets: str) -> Path:
    """A straight 60 m road, lane -1 of 3.5 m, with the ``laneOffset`` records ``offsets`` (in file order)."""
    lane = '<right><lane id="-1" type="driving"><width sOffset="0" a="3.5"/></lane></right>'
    return straight_road(tmp_path / 'offsets.xodr', 60.0, [(0.0, lane)], road_id='1', offsets=offsets)


def test_records_at_the_same_station_apply_in_file_order(tmp_path):
    """Scenic's Issue189 map, road 16: laneOffset[2] (constant) at s = 137.70000000002 is replaced by laneOffset[3]
    (a ramp to 0 at s = 191.4 m), written 1e-8 m BEFORE it. Here: [1] constant -3.7 m at s = 20 m, [2] a ramp from
    -3.7 m to 0 over 20 m at s = 20 - 1e-8 m, [3] 0 from s = 40 m. Read as written (STATION_TIE), the offset is
    continuous; sorted by s alone it would stay -3.7 m and jump at s = 40 m. (Here the ramp is a cubic with flat
    ends, so the lane centre has no corner to round.)"""
    road = load_xodr(
        _offset_road(
            tmp_path,
            '<laneOffset s="0" a="-3.7"/><laneOffset s="20.00000000001" a="-3.7"/>'
            '<laneOffset s="19.99999999" a="-3.7" c="0.02775" d="-9.25e-4"/><laneOffset s="40" a="0"/>',
        )
    )
    s = np.array([10.0, 25.0, 30.0, 50.0])
    # the lane centre: offset - 1.75 m, the ramp -3.7 + 3.7 (3 u^2 - 2 u^3), u = (s - 20) / 20; 1e-6 m: the ramp's
    # start differs from 20 m by 1e-8 m
    assert road.lane_center_y(s) == pytest.approx([-5.45, -4.871875, -3.6, -1.75], abs=1e-6)
    assert not [w for w in road.warnings if 'turns by' in w]
    (note,) = [w for w in road.warnings if 'same station' in w]
    assert 'road 1 / lanes / laneOffset[1] (s = 20.00000000001) and road 1 / lanes / laneOffset[2]' in note


def test_records_farther_apart_than_the_tie_are_two_records(tmp_path):
    # 1e-3 m apart: both apply in s order (the curved one for 1 mm: a turn of 2e-6 rad, below the corners'), no note
    road = load_xodr(
        _offset_road(
            tmp_path,
            '<laneOffset s="0" a="-1.0"/><laneOffset s="20" a="-1.0" c="1e-3"/><laneOffset s="20.001" a="-1.0"/>',
        )
    )
    assert road.lane_center_y(np.array([30.0])) == pytest.approx([-2.75], abs=1e-9)
    assert not [w for w in road.warnings if 'same station' in w]
