"""Lanelet2 import (nonplanar_safety.road.lanelet2_map) on maps built and written by the lanelet2 package itself.

The test map is a banked left curve of radius R split into three lanelets whose left / right bounds are the 3-D
points of a closed-form surface: centreline on the circle of radius R, grade G, a bank phi(s) that grows along s
(on-camber: the left, inner edge low), lane width W along the banked section. lanelet2 writes it in lat/lon
(UtmProjector, origin ORIGIN) and the importer reads it back with the same projection, so every quantity has an
independent closed form to compare with.
"""

from __future__ import annotations

import json
import math
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from lanelet2 import io as l2io
from lanelet2.core import AttributeMap, GPSPoint, Lanelet, LaneletMap, LineString3d, Point3d, getId
from lanelet2.projection import UtmProjector
from scenariogeneration import xodr

from nonplanar_safety.cli.envelope_cli import main as envelope_cli
from nonplanar_safety.limits import select_surface, stage_coefficients, steady_state_limit
from nonplanar_safety.road import RoadError, load_road, road_from_args
from nonplanar_safety.road.lanelet2_map import lanelet2_definition, load_lanelet2
from nonplanar_safety.vehicle import VehicleParams

R = 60.0  # [m] radius of the centreline (left turn)
W = 3.6  # [m] lane width along the banked cross-section
Z0, G = 1.0, 0.02  # elevation z(s) = Z0 + G s [m]
PHI0, PHI1 = -0.06, -0.001  # bank phi(s) = PHI0 + PHI1 s [rad] (negative on a left turn: on-camber)
ARC_PER_LANELET = 0.4  # [rad] of the circle per lanelet
STEP = 0.02  # [rad] between bound points: 1.2 m along the centreline
N_LANELETS = 3
LENGTH = R * ARC_PER_LANELET * N_LANELETS  # [m]
ORIGIN = (49.0, 8.4)  # [deg] lat, lon of the projection origin
ORIGIN_PARAM = f'{ORIGIN[0]},{ORIGIN[1]}'

# Tolerances. lanelet2 writes lat/lon with 11 decimals (1e-11 deg ~ 1e-6 m) and the ele tag in full; the spline
# through points 1.2 m apart on a 60 m circle interpolates it to O(h^4 / R^3) ~ 1e-8 m. Measured: position
# 3e-6 m, heading 1e-6 rad, curvature 5e-6 1/m, width 1e-6 m, bank 2e-8 rad, elevation 3e-8 m. The tolerances
# leave a margin of 3-10 over that and are far below any modelling error they guard against (a bank taken on
# the horizontal instead of the banked section changes the width by W (1 - cos phi) = 2e-2 m; a centreline
# from the wrong bound points moves it by ~W / 2).
POS_TOL = 2e-5  # [m]
HDG_TOL = 1e-5  # [rad]
CURV_TOL = 3e-5  # [1/m]
WIDTH_TOL = 1e-5  # [m]
BANK_TOL = 1e-6  # [rad]
ELEV_TOL = 1e-6  # [m]


def _phi(s):
    return PHI0 + PHI1 * s


def _bound_point(theta: float, side: int) -> tuple[float, float, float]:
    """Closed-form bound point at angle ``theta`` on the circle (side +1 left, -1 right) [m]."""
    s = R * theta
    ph = _phi(s)
    horiz, vert = 0.5 * W * math.cos(ph), 0.5 * W * math.sin(ph)
    r = R - side * horiz  # left turn: the centre is at (0, R), the left bound inside
    return r * math.sin(theta), R - r * math.cos(theta), Z0 + G * s + side * vert


def _line(points) -> LineString3d:
    return LineString3d(getId(), points, AttributeMap({'type': 'line_thin', 'subtype': 'solid'}))


def _lanelet(left, right) -> Lanelet:
    attrs = {'type': 'lanelet', 'subtype': 'road', 'location': 'urban', 'one_way': 'yes'}
    return Lanelet(getId(), _line(left), _line(right), AttributeMap(attrs))


def _write(lanelet_map, path) -> None:
    l2io.write(str(path), lanelet_map, UtmProjector(l2io.Origin(*ORIGIN)))


@pytest.fixture(scope='module')
def banked(tmp_path_factory):
    """(path, lanelet ids in driving order) of the banked curve; consecutive lanelets share their end points."""
    lanelet_map = LaneletMap()
    ids = []
    prev = None
    for k in range(N_LANELETS):
        theta = np.linspace(k * ARC_PER_LANELET, (k + 1) * ARC_PER_LANELET, round(ARC_PER_LANELET / STEP) + 1)
        left = [Point3d(getId(), *_bound_point(t, +1)) for t in theta]
        right = [Point3d(getId(), *_bound_point(t, -1)) for t in theta]
        if prev is not None:
            left[0], right[0] = prev
        prev = left[-1], right[-1]
        ll = _lanelet(left, right)
        lanelet_map.add(ll)
        ids.append(ll.id)
    path = tmp_path_factory.mktemp('lanelet2') / 'banked.osm'
    _write(lanelet_map, path)
    return path, ids


def _ids(ids) -> str:
    return ','.join(map(str, ids))


# ------------------------------------------------------------------------------------------------ geometry
def test_banked_curve_geometry_matches_the_points(banked):
    path, ids = banked
    road = load_road(path, {'road_id': _ids(ids), 'origin': ORIGIN_PARAM})
    assert road.s_max == pytest.approx(LENGTH, abs=POS_TOL)
    s = np.linspace(0.0, road.s_max, 301)
    pv = road.plan.evaluate(s)
    np.testing.assert_allclose(pv.x, R * np.sin(s / R), atol=POS_TOL)
    np.testing.assert_allclose(pv.y, R - R * np.cos(s / R), atol=POS_TOL)
    np.testing.assert_allclose(road.heading(s), s / R, atol=HDG_TOL)
    np.testing.assert_allclose(road.curvature(s), 1.0 / R, atol=CURV_TOL)
    np.testing.assert_allclose(road.superelevation(s), _phi(s), atol=BANK_TOL)
    np.testing.assert_allclose(road.elevation(s), Z0 + G * s, atol=ELEV_TOL)
    np.testing.assert_allclose(road.lane_width_at(s), W, atol=WIDTH_TOL)
    np.testing.assert_allclose(road.lane_center_y(s), 0.0, atol=WIDTH_TOL)
    assert road.half_width == pytest.approx(W / 2, abs=WIDTH_TOL)  # the followed lane bounds the surface


def test_surface_passes_through_every_bound_point(banked):
    """The road surface at the lane edges (y = y_c +- w / 2) is the map's 3-D bound points, at every point."""
    path, ids = banked
    road = load_road(path, {'road_id': _ids(ids), 'origin': ORIGIN_PARAM})
    theta = np.arange(0.0, LENGTH / R + 1e-9, STEP)
    s = R * theta
    for side, edge in (
        (+1, road.lane_center_y(s) + 0.5 * road.lane_width_at(s)),
        (-1, road.lane_center_y(s) - 0.5 * road.lane_width_at(s)),
    ):
        expected = np.array([_bound_point(t, side) for t in theta])
        got = np.asarray(road.position(s, edge)).reshape(-1, 3)
        np.testing.assert_allclose(got, expected, atol=POS_TOL)


def test_plan_view_is_smooth_paramPoly3_records(banked):
    """paramPoly3 records, one per centreline span, with heading and curvature continuous at every join."""
    path, ids = banked
    definition = lanelet2_definition(path, _ids(ids), ORIGIN_PARAM)
    records = definition['planView']
    assert {r['type'] for r in records} == {'paramPoly3'} and {r['pRange'] for r in records} == {'arcLength'}
    assert len(records) == N_LANELETS * round(ARC_PER_LANELET / STEP)  # shared end points counted once
    road = load_road(path, {'road_id': _ids(ids), 'origin': ORIGIN_PARAM})
    joins = np.array([r['s'] for r in records[1:]])
    eps = 1e-7  # [m] either side of a join: heading moves eps / R = 2e-9 rad, curvature not at all (C2)
    before, after = road.plan.evaluate(joins - eps), road.plan.evaluate(joins + eps)
    assert np.max(np.abs(after.heading - before.heading)) < 1e-8
    assert np.max(np.abs(after.curvature - before.curvature)) < 1e-6  # [1/m]; a C1 fit (Akima) jumps by 1.6e-5 here


def test_one_id_follows_the_routing_graph(banked):
    path, ids = banked
    whole = load_road(path, {'road_id': _ids(ids), 'origin': ORIGIN_PARAM})
    followed = load_road(path, {'road_id': str(ids[0]), 'origin': ORIGIN_PARAM})
    assert followed.name == whole.name
    assert followed.s_max == pytest.approx(whole.s_max, abs=1e-9)
    last = load_road(path, {'road_id': str(ids[-1]), 'origin': ORIGIN_PARAM})  # no successor: one lanelet
    assert last.s_max == pytest.approx(R * ARC_PER_LANELET, abs=POS_TOL)


def test_default_origin_is_the_first_node(banked):
    """Without origin the map is projected about its first node: the same road, translated."""
    path, ids = banked
    road = load_road(path, {'road_id': _ids(ids)})
    ref = load_road(path, {'road_id': _ids(ids), 'origin': ORIGIN_PARAM})
    s = np.linspace(0.0, ref.s_max, 50)
    np.testing.assert_allclose(road.curvature(s), ref.curvature(s), atol=CURV_TOL)
    np.testing.assert_allclose(road.superelevation(s), ref.superelevation(s), atol=BANK_TOL)
    assert road.s_max == pytest.approx(ref.s_max, rel=1e-6)
    node = ET.parse(path).getroot().find('node')
    first = UtmProjector(l2io.Origin(*ORIGIN)).forward(GPSPoint(float(node.get('lat')), float(node.get('lon')), 0.0))
    assert math.hypot(first.x, first.y) > 1.0  # the first node is not the origin of the reference projection
    got, want = road.plan.evaluate(s), ref.plan.evaluate(s)
    np.testing.assert_allclose(got.x, want.x - first.x, atol=POS_TOL)
    np.testing.assert_allclose(got.y, want.y - first.y, atol=POS_TOL)


def test_fork_stops_the_followed_sequence(tmp_path):
    """One id is followed only while the successor is unique: a lanelet that forks into two is imported alone."""
    lanelet_map = LaneletMap()

    def straight(x0, x1, y0, y1):
        left = [Point3d(getId(), x, y0 + 1.75 + (y1 - y0) * (x - x0) / (x1 - x0), 0.0) for x in np.linspace(x0, x1, 6)]
        right = [Point3d(getId(), x, y0 - 1.75 + (y1 - y0) * (x - x0) / (x1 - x0), 0.0) for x in np.linspace(x0, x1, 6)]
        return left, right

    left, right = straight(0.0, 20.0, 0.0, 0.0)
    first = _lanelet(left, right)
    branches = []
    for dy in (-3.0, 3.0):
        bl, br = straight(20.0, 40.0, 0.0, dy)
        bl[0], br[0] = left[-1], right[-1]
        branches.append(_lanelet(bl, br))
    for ll in (first, *branches):
        lanelet_map.add(ll)
    path = tmp_path / 'fork.osm'
    _write(lanelet_map, path)
    alone = load_road(path, {'road_id': str(first.id), 'origin': ORIGIN_PARAM})
    assert alone.s_max == pytest.approx(20.0, abs=POS_TOL)
    chosen = load_road(path, {'road_id': f'{first.id},{branches[1].id}', 'origin': ORIGIN_PARAM})
    assert chosen.s_max > 39.0


# ------------------------------------------------------------------------------------------------ envelope
VEHICLE = VehicleParams()
ENVELOPE_RTOL = 5e-3  # the 0.5 % of issue 14; measured 1.5e-4 (curvature 5e-6 1/m off: lat/lon rounding)


def _opendrive_twin(tmp_path):
    """The same road written as OpenDRIVE (scenariogeneration): one arc, elevation and superelevation records,
    lane -1 of width W centred on the reference line by a laneOffset of W / 2."""
    road = xodr.create_road([xodr.Arc(1.0 / R, length=LENGTH)], id=1, left_lanes=1, right_lanes=1, lane_width=W)
    road.lanes.add_laneoffset(xodr.LaneOffset(0, 0.5 * W))
    road.add_elevation(0, Z0, G, 0, 0)
    road.add_superelevation(0, PHI0, PHI1, 0, 0)
    odr = xodr.OpenDrive('banked')
    odr.add_road(road)
    odr.adjust_roads_and_lanes()
    path = tmp_path / 'banked.xodr'
    odr.write_xml(str(path))
    return path


def _envelope(road, surface=None):
    s = np.arange(road.s_min, road.s_max, 1.0)
    coeffs = stage_coefficients(surface or road, VEHICLE, s, road.lane_center_y(s))
    return steady_state_limit(coeffs)[0]


def test_envelope_agrees_with_the_same_road_as_opendrive(banked, tmp_path):
    path, ids = banked
    imported = load_road(path, {'road_id': _ids(ids), 'origin': ORIGIN_PARAM})
    twin = load_road(_opendrive_twin(tmp_path), {'road_id': '1', 'lane': '-1', 'half_width': W / 2})
    assert twin.s_max == pytest.approx(imported.s_max, abs=POS_TOL)
    v_l2, v_odr = _envelope(imported), _envelope(twin)
    np.testing.assert_allclose(v_l2, v_odr, rtol=ENVELOPE_RTOL)
    assert v_odr.max() < 50.0  # a binding limit everywhere (the comparison is not against the cap)
    planar = _envelope(imported, select_surface(imported, 'planar'))
    assert np.max(np.abs(planar - v_l2) / v_l2) > 10 * ENVELOPE_RTOL  # the bank and grade matter here


def test_envelope_cli_agrees_with_opendrive(banked, tmp_path, capsys):
    path, ids = banked
    assert (
        envelope_cli(['--road', str(path), '--road-id', _ids(ids), '--road-param', f'origin={ORIGIN_PARAM}', '--json'])
        == 0
    )
    lanelet_out = json.loads(capsys.readouterr().out)
    xodr_args = ['--road', str(_opendrive_twin(tmp_path)), '--road-id', '1', '--lane', '-1', '--json']
    assert envelope_cli(xodr_args) == 0
    xodr_out = json.loads(capsys.readouterr().out)
    v_l2, v_odr = (np.array(o['stations']['v_max']) for o in (lanelet_out, xodr_out))
    n = min(len(v_l2), len(v_odr))  # s_max agrees to 1e-5 m: the station at s = LENGTH may fall on one side only
    assert n >= int(LENGTH)
    np.testing.assert_allclose(v_l2[:n], v_odr[:n], rtol=ENVELOPE_RTOL)


def test_road_check_takes_a_lanelet2_map_with_the_options_of_the_other_clis(banked, capsys):
    from nonplanar_safety.cli.road_cli import main as road_cli

    path, ids = banked
    argv = ['check', str(path), '--road-id', _ids(ids), '--road-param', f'origin={ORIGIN_PARAM}']
    assert road_cli(argv) == 0
    assert capsys.readouterr().out.startswith(f'OK {path} lanelets {_ids(ids)}: ')
    assert road_cli(['check', str(path), '--road-id', '999999']) == 1  # the check's verdict: not a valid road
    assert 'lanelet 999999: not in the map' in capsys.readouterr().err


# ------------------------------------------------------------------------------------------------ errors
def test_unknown_lanelet_is_named(banked):
    path, ids = banked
    with pytest.raises(RoadError, match=r'banked\.osm: lanelet 999999: not in the map \(3 lanelets\)'):
        load_road(path, {'road_id': f'{ids[0]},999999', 'origin': ORIGIN_PARAM})


def test_lanelets_that_do_not_connect_are_named(banked):
    path, ids = banked
    pattern = rf'lanelet {ids[0]}: does not continue lanelet {ids[2]}: its left bound starts .* m from the end'
    with pytest.raises(RoadError, match=pattern):
        load_road(path, {'road_id': f'{ids[2]},{ids[0]}', 'origin': ORIGIN_PARAM})
    with pytest.raises(RoadError, match=rf'lanelet {ids[2]}: does not continue lanelet {ids[0]}'):
        load_road(path, {'road_id': f'{ids[0]},{ids[2]}', 'origin': ORIGIN_PARAM})


@pytest.mark.parametrize(
    ('text', 'message'),
    [
        ('<osm version="0.6"><node id="1" lat="49" lon="8.4"/></osm>', r'not a Lanelet2 map: no <relation> with tag'),
        ('<OpenDRIVE><header/></OpenDRIVE>', r'not a Lanelet2 map: root element <OpenDRIVE>, expected <osm>'),
        ('<osm><node id="1" lat="49"', r'malformed XML at line 1, column'),
        ('not xml at all', r'malformed XML at line 1, column 1'),
    ],
)
def test_file_that_is_not_lanelet2(tmp_path, text, message):
    path = tmp_path / 'map.osm'
    path.write_text(text)
    with pytest.raises(RoadError, match=rf'map\.osm: {message}'):
        load_road(path, {'road_id': '1'})


@pytest.mark.parametrize(
    ('params', 'message'),
    [
        ({'road_id': 'abc'}, r"road_id: lanelet id 'abc' is not an integer"),
        ({'road_id': '1,--5'}, r"road_id: lanelet id '--5' is not an integer"),
        ({'road_id': str(2**63)}, r"road_id: lanelet id '9223372036854775808' is not an integer"),
        ({}, r'road_id: give the lanelet id\(s\) to follow'),
        ({'road_id': '1', 'origin': 'north'}, r'origin: expected "lat,lon" in degrees'),
        ({'road_id': '1', 'origin': 'nan,8'}, r'origin: lat nan, lon 8.0 outside the UTM range'),
        ({'road_id': '1', 'lane': '-1'}, r'road parameter lane: unknown for a Lanelet2 map'),
        ({'road_id': '1', 'half_width': 'wide'}, r'half_width'),
    ],
)
def test_bad_parameters_are_named(banked, params, message):
    path, _ids_ = banked
    with pytest.raises(RoadError, match=message):
        load_road(path, params)


def test_lane_argument_and_missing_file(banked, tmp_path):
    path, ids = banked
    with pytest.raises(RoadError, match=r'lane: a Lanelet2 map takes lanelet ids as road_id'):
        road_from_args(str(path), _ids(ids), '-1')
    with pytest.raises(RoadError, match=r'missing\.osm: cannot read Lanelet2 map'):
        load_lanelet2(tmp_path / 'missing.osm', '1')


# ------------------------------------------------------------------------------------------------ a public map
PUBLIC_MAP = Path(__file__).resolve().parents[1] / 'data' / 'maps' / 'lanelet2' / 'mapping_example.osm'
PUBLIC_ORIGIN = '49.0,8.42'  # near the map (Karlsruhe), as in lanelet2's own examples
PUBLIC_SAMPLE_STEP = 10  # every 10th road lanelet by id: 34 of the 337, ~7 s
#: Imports of the 34 sampled sequences when this was written (1843 m of road). The 9 others fail with a RoadError
#: naming the lanelet: 7 the road library's fold check half_width * max|curvature| < 0.95 over the whole sequence
#: (lanes widen to 8 m at intersections), 1 a drawn corner of curvature 1.4 1/m, 1 a slanted lanelet start.
PUBLIC_MIN_IMPORTED = 25
EDGE_TOL = 1e-3  # [m] the lane edges at the inner knots are intersections with the bound polylines (measured 3e-13 m)
END_MARGIN = 5.0  # [m] knots this near a sequence end are not checked (slanted lanelet ends, see the test)


def _segment_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Horizontal distance [m] of each of ``points`` (n, 2) to the nearest of the segments a-b (m, 2)."""
    e = b - a
    rel = points[:, None, :] - a[None]
    u = np.clip(np.einsum('nmk,mk->nm', rel, e) / np.maximum(np.einsum('mk,mk->m', e, e), 1e-300), 0.0, 1.0)
    return np.min(np.linalg.norm(rel - u[..., None] * e[None], axis=2), axis=1)


@pytest.mark.slow  # 34 imports of a 371-lanelet map: 3-7 s on 2 cores
def test_public_map_imports_with_the_lane_edges_on_its_bounds():
    """lanelet2's mapping_example (hand-drawn, BSD licence): sequences followed from every 10th road lanelet import
    or fail with a RoadError naming a lanelet; on those that import, the lane edges of the surface at every knot
    lie on a bound polyline of the map (read by lanelet2 itself, all bounds of the map)."""
    lanelet_map = l2io.load(str(PUBLIC_MAP), UtmProjector(l2io.Origin(*map(float, PUBLIC_ORIGIN.split(',')))))
    ids = sorted(ll.id for ll in lanelet_map.laneletLayer if ll.attributes['subtype'] == 'road')
    bounds = [
        np.array([(p.x, p.y) for p in ls]) for ll in lanelet_map.laneletLayer for ls in (ll.leftBound, ll.rightBound)
    ]
    seg_a = np.vstack([b[:-1] for b in bounds])
    seg_b = np.vstack([b[1:] for b in bounds])
    imported, worst = 0, 0.0
    for lid in ids[::PUBLIC_SAMPLE_STEP]:
        try:
            road = load_road(PUBLIC_MAP, {'road_id': str(lid), 'origin': PUBLIC_ORIGIN})
        except RoadError as exc:
            assert re.search(r'mapping_example\.osm: lanelets? \d+', str(exc)), str(exc)
            continue
        imported += 1
        s = np.array([r['s'] for r in road.definition['planView']])
        # knots away from the ends: there the bounds' first / last segments are extended to the normal line
        # (lanelet ends are slanted at intersections), off the polylines (module docstring)
        s = s[(s > END_MARGIN) & (s < road.s_max - END_MARGIN)]
        if not s.size:
            continue
        centre, half = road.lane_center_y(s), 0.5 * road.lane_width_at(s)
        for edge in (centre + half, centre - half):
            xy = np.asarray(road.position(s, edge)).reshape(-1, 3)[:, :2]
            worst = max(worst, float(np.max(_segment_distance(xy, seg_a, seg_b))))
    assert imported >= PUBLIC_MIN_IMPORTED, imported
    assert worst < EDGE_TOL, worst


def test_two_way_successor_is_driven_against_its_direction(tmp_path):
    """A two-way lanelet stored against the driving direction continues the sequence inverted (as the routing
    graph gives it): the road runs on through it, with its width, instead of failing to connect."""
    lanelet_map = LaneletMap()
    xs = np.linspace(0.0, 20.0, 6)
    left = [Point3d(getId(), x, 1.75, 0.0) for x in xs]
    right = [Point3d(getId(), x, -1.75, 0.0) for x in xs]
    first = _lanelet(left, right)
    # stored from x = 40 back to x = 20: its left bound is the driving direction's right side
    back_left = [Point3d(getId(), x, -1.75, 0.0) for x in xs[::-1] + 20.0]
    back_right = [Point3d(getId(), x, 1.75, 0.0) for x in xs[::-1] + 20.0]
    back_left[-1], back_right[-1] = right[-1], left[-1]
    attrs = {'type': 'lanelet', 'subtype': 'road', 'location': 'urban', 'one_way': 'no'}
    back = Lanelet(getId(), _line(back_left), _line(back_right), AttributeMap(attrs))
    lanelet_map.add(first)
    lanelet_map.add(back)
    path = tmp_path / 'two_way.osm'
    _write(lanelet_map, path)
    road = load_road(path, {'road_id': str(first.id), 'origin': ORIGIN_PARAM})
    assert road.s_max == pytest.approx(40.0, abs=POS_TOL)
    s = np.linspace(0.0, 40.0, 81)
    np.testing.assert_allclose(road.heading(s), 0.0, atol=HDG_TOL)
    np.testing.assert_allclose(road.lane_width_at(s), 3.5, atol=WIDTH_TOL)
    with pytest.raises(RoadError, match=rf'lanelet {back.id}: does not continue lanelet {first.id}'):
        load_road(path, {'road_id': f'{first.id},{back.id}', 'origin': ORIGIN_PARAM})  # given ids: stored direction
