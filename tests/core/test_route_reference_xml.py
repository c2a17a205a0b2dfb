"""Routes through junctions on the public maps: their reference lines against an independent evaluation of the XML,
and the route counts of the seeded survey.

The routes are the survey's (tools/route_survey.py, seed 0, 20 per map: ``python tools/route_survey.py
tests/data/maps/*.xodr`` prints the same counts), imported with :func:`load_xodr_route` by the survey itself. Each
imported route is compared, every ~2 m of every road it drives, with :mod:`xodr_eval` (the plan view, laneOffset
and lane widths evaluated from the XML with xml.etree and scipy, sharing no code with the importer) at the same
road s (a step driven against s: ``s_road = length - s_local``, heading + pi):

* the reference line of the road (route ``y = -c(s)``, ``c`` the route's ``reference_shift``) and the followed
  lane's centre (route ``y = lane_center_y(s)``), horizontal position, on the route's planar road;
* the heading of the reference line.

Tolerances (the issue's, 1 mm and 1e-4 rad): the evaluator is exact to ~1e-9 m (quadrature and root tolerances
1e-12 m; its closed forms are checked below to 1e-9), so what the comparison measures is where the imported route
leaves the map: the importer starts every geometry record, and every road of a route after a joint without a
lateral offset, at the end pose of the one before (a plan view continuous by construction), so the map's own gaps
(CARLA: up to 1.1 mm and 1.7e-4 rad between records, within the importer's 1 mm / 1e-3 rad continuity
tolerances) carry on along the road. 1 mm is the importer's continuity tolerance of the lane centre; 1e-4 rad
moves a point 100 m ahead by 1 cm. Where the followed lane's centre steps in the XML (a width or laneOffset
record or a lane section that does not continue the one before) the importer blends the step out over the window
:func:`~nonplanar_safety.road.lane_steps.step_blend` gives: there the lane centre may differ by the step (plus
1 mm); the reference line not.
"""

from __future__ import annotations

import math
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.optimize import brentq
from tool_module import tool_module
from xodr_eval import Geometry, XodrEvalError, read_roads, wrap

from nonplanar_safety.road.lane_steps import LANE_CHANGE, LANE_STEP_TOL, blend_length, step_blend
from nonplanar_safety.road.opendrive import load_xodr_route
from nonplanar_safety.road.road_yaml import LANE_WIDTH_TOL
from nonplanar_safety.road.route import RouteStep

MAPS = Path(__file__).resolve().parents[1] / 'data' / 'maps'
SEED = 0
ROUTES_PER_MAP = 20

#: (drawn, imported) of the seeded survey per map with a junction (measured: ``python tools/route_survey.py
#: tests/data/maps/*.xodr``); every other map of tests/data/maps draws none (no junction).
SURVEY_COUNTS = {
    'CARLA__Town01.xodr': (20, 20),
    'CARLA__Town06.xodr': (20, 20),
    'xodr__Junction_with_building0.xodr': (20, 10),  # the rest: lanes on the inside of a 3 m radius turn
    'xodr__connected_junctions_simple.xodr': (20, 20),
    'xodr__direct_junction_simple.xodr': (20, 20),
    'xodr__fabriksgatan.xodr': (20, 20),
    'xodr__fabriksgatan_mixed_id_types.xodr': (20, 20),
    'xodr__fabriksgatan_traffic_lights.xodr': (20, 20),
    'xodr__highway_example_with_merge_and_split.xodr': (20, 20),
    'xodr__highway_exit.xodr': (20, 20),
    'xodr__highway_intersection_test0.xodr': (20, 20),
    'xodr__highway_merge.xodr': (20, 20),
    'xodr__highway_split.xodr': (20, 20),
    'xodr__highway_split_lht.xodr': (20, 20),
    'xodr__junction_simple_unordered_road_elements.xodr': (20, 20),
    'xodr__lane_offset_intersection.xodr': (20, 20),
    'xodr__multi_intersections.xodr': (20, 20),
    'xodr__multi_intersections_changed_speeds.xodr': (20, 20),
    'xodr__multi_lane_3way_intersection.xodr': (20, 20),
    'xodr__parking_demo.xodr': (20, 20),
    'xodr__road_straight_curve_junction.xodr': (20, 20),
    'xodr__route_strategy_test_road.xodr': (20, 20),
    'xodr__route_strategy_test_road_LHT.xodr': (20, 20),
    'xodr__simple_3way_intersection.xodr': (20, 20),
    'xodr__simple_3way_intersection_lht.xodr': (20, 20),
    'xodr__simple_3way_motorway.xodr': (20, 20),
    'xodr__simple_4way_intersection.xodr': (20, 20),
    'xodr__soderleden.xodr': (20, 20),
}
#: the issue's bar: at least this share of the drawn routes through junctions imports
MIN_IMPORTED_SHARE = 0.95

POS_TOL = 1e-3  # [m] horizontal position (module docstring)
HDG_TOL = 1e-4  # [rad] heading
STATION_SPACING = 2.0  # [m] largest spacing of the compared stations along a road
#: [m] the first and last station of a road this far inside it (the joints themselves belong to both roads)
END_INSET = 1e-3
#: [m] a step of the lane centre in the XML above this gets the blend window; a smaller one stays within POS_TOL
#: with margin wherever it is blended
STEP_MIN = 0.5 * POS_TOL
#: geometry kinds of the maps' routes, each to be compared along and against s (no map here has a poly3: the
#: evaluator's poly3 is checked against a closed form below)
KINDS = {'line', 'arc', 'spiral', 'paramPoly3'}


@pytest.fixture(scope='module')
def survey():
    yield from tool_module('route_survey')


@pytest.fixture(scope='module')
def surveyed(survey):
    """{map file name: (MapSurvey, [(steps, Road)] of the imported routes)}: the seeded survey of every map of
    tests/data/maps, the roads the survey imported kept (its own :func:`import_route`, wrapped)."""
    out = {}
    with pytest.MonkeyPatch.context() as mp:
        original = survey.import_route
        kept: list = []

        def keep(path, steps):
            road = original(path, steps)
            kept.append((list(steps), road))
            return road

        mp.setattr(survey, 'import_route', keep)
        for path in sorted(MAPS.glob('*.xodr')):
            kept = []
            result = survey.survey_map(str(path), ROUTES_PER_MAP, SEED)
            out[path.name] = (result, kept)
    return out


# ------------------------------------------------------------------------------------------------ route counts
@pytest.mark.slow
def test_survey_route_counts(surveyed):
    counts = {name: (r.drawn, r.imported) for name, (r, _) in surveyed.items() if r.drawn}
    assert counts == SURVEY_COUNTS
    assert all(r.drawn == 0 and r.note for name, (r, _) in surveyed.items() if name not in SURVEY_COUNTS)
    drawn = sum(d for d, _ in counts.values())
    imported = sum(i for _, i in counts.values())
    assert (drawn, imported) == (560, 550)
    # the bar (done-when): >= 95 % of the drawn forward routes through junctions import
    assert imported >= MIN_IMPORTED_SHARE * drawn, f'{imported} of {drawn} routes imported'
    # every imported route was kept for the comparison below
    assert sum(len(kept) for _, kept in surveyed.values()) == imported


# ------------------------------------------------------------------------------------------------ the comparison
def _stations(length: float) -> np.ndarray:
    """Local s [m] of the compared stations of a road: every <= STATION_SPACING, END_INSET inside each end."""
    n = max(1, math.ceil(length / STATION_SPACING))
    inner = (np.arange(n) + 0.5) * length / n
    return np.unique(np.r_[min(END_INSET, 0.5 * length), inner, max(length - END_INSET, 0.5 * length)])


def _compare_route(steps, road, xml_roads, stats, where: str) -> list[str]:
    """Compare one imported route with the XML at the stations of every road; update ``stats`` (largest
    differences, kinds seen, stations); return the violations (one line each)."""
    planar = road.planar()
    bad = []
    s_entry = 0.0
    for st in steps:
        xr = xml_roads[st.road_id]
        length = xr.length
        chain = xr.lane_chain(st.lane_id, st.reverse)
        changes = xr.lane_change_windows(chain, LANE_STEP_TOL, LANE_WIDTH_TOL, lambda d: blend_length(d, LANE_CHANGE))
        windows = (
            [
                (b.start, b.end, jump)
                for s0, jump, lo, end in xr.lane_center_steps(chain, STEP_MIN)
                for b in [step_blend(jump, s0, lo, end)]
                if not any(lo_c <= s0 <= hi_c for lo_c, hi_c, _ in changes)  # the jump a lane change takes
            ]
            + changes
        )  # in a lane change the centre is between the two lanes: off the followed one by up to their distance
        local = _stations(length)
        s_route = s_entry + local
        shift = planar.reference_shift.evaluate(s_route)[0] if planar.reference_shift is not None else 0.0 * local
        ref = planar.partials(s_route, -shift).x[:, :2]
        lane = planar.partials(s_route, planar.lane_center_y(s_route)).x[:, :2]
        heading = planar.heading(s_route)
        for i, s_loc in enumerate(local):
            s_road = length - s_loc if st.reverse else s_loc
            x, y, h = xr.pose(s_road)
            cx, cy = xr.lane_center(s_road, chain)
            d_ref = math.hypot(ref[i, 0] - x, ref[i, 1] - y)
            d_lane = math.hypot(lane[i, 0] - cx, lane[i, 1] - cy)
            d_hdg = abs(wrap(heading[i] - h - (math.pi if st.reverse else 0.0)))
            blend = sum(abs(jump) for lo, hi, jump in windows if lo <= s_road <= hi)
            kind = xr.kind_at(s_road)
            stats['kinds', st.reverse].add(kind)
            stats['stations'] += 1
            stats['blended'] += blend > 0.0
            stats['ref'] = max(stats['ref'], d_ref)
            stats['hdg'] = max(stats['hdg'], d_hdg)
            if blend == 0.0:
                stats['lane'] = max(stats['lane'], d_lane)
            if d_ref > POS_TOL or d_hdg > HDG_TOL or d_lane > POS_TOL + blend:
                bad.append(
                    f'{where} route {" ".join(map(str, steps))}: road {st} {kind} at road s = {s_road:.4f}: '
                    f'reference line off by {d_ref:.3g} m, lane centre by {d_lane:.3g} m '
                    f'(blended step {blend:.3g} m), heading by {d_hdg:.3g} rad'
                )
        s_entry += length
    return bad


@pytest.mark.slow
def test_route_reference_lines_match_the_xml(surveyed):
    bad: list[str] = []
    seen: dict[bool, set] = {False: set(), True: set()}
    worst = {}
    for name, (_, kept) in surveyed.items():
        if not kept:
            continue
        xml_roads = read_roads(MAPS / name)
        stats = defaultdict(float)
        stats['kinds', False], stats['kinds', True] = set(), set()
        for steps, road in kept:
            bad += _compare_route(steps, road, xml_roads, stats, name)
        for rev in (False, True):
            seen[rev] |= stats['kinds', rev]
        worst[name] = (stats['ref'], stats['lane'], stats['hdg'], int(stats['stations']), int(stats['blended']))
    report = '\n'.join(
        f'{n}: reference {r:.3g} m, lane centre {c:.3g} m, heading {h:.3g} rad ({k} stations, {b} in blends)'
        for n, (r, c, h, k, b) in worst.items()
    )
    assert not bad, f'{len(bad)} stations off:\n' + '\n'.join(bad[:20]) + '\n' + report
    assert len(worst) == len(SURVEY_COUNTS)  # a map whose routes all failed would be compared on nothing
    assert seen[False] == KINDS and seen[True] == KINDS, seen  # every kind along s and against s
    print(report)  # the figures of the report (pytest -s)


def test_route_after_an_offset_joint_keeps_the_next_road_heading():
    """A route of CARLA Town06 (the survey's drawing, seed 7) through junction 763: road 796 driven against s,
    then road 13 from a joint 10.5 m across, where the map's headings differ by 1.64e-5 rad."""
    path = MAPS / 'CARLA__Town06.xodr'
    steps = [RouteStep('69', True, 4), RouteStep('796', True, 1), RouteStep('13', False, -6)]
    stats = defaultdict(float)
    stats['kinds', False], stats['kinds', True] = set(), set()
    bad = _compare_route(steps, load_xodr_route(path, steps), read_roads(path), stats, path.name)
    assert not bad, '\n'.join(bad[:5])


@pytest.mark.parametrize(
    ('road_id', 'lane_id', 'gap'),
    [
        ('249', 1, 'geometry[2]: 1.1 mm off'),
        ('1143', -1, 'geometry[1]: turned by 1.6e-4 rad'),
        ('1200', 1, 'geometry[4]: turned by 1.7e-4 rad'),
    ],
)
def test_connecting_road_with_plan_view_gaps_keeps_each_geometry_record(road_id, lane_id, gap):
    """Connecting roads of CARLA Town06 whose geometry records do not continue each other (``gap``: the record and
    how far it starts from the end of the one before), each a route of one step: chained, each record onto the
    end of the one before, they were 1.7 mm / 4e-4 rad off the XML; rebuilt (road/plan_refit.py), through the
    joints' midpoints and the records' own knots, they are within POS_TOL and HDG_TOL of every record."""
    path = MAPS / 'CARLA__Town06.xodr'
    steps = [RouteStep(road_id, lane_id > 0, lane_id)]  # each lane in its driving direction
    stats = defaultdict(float)
    stats['kinds', False], stats['kinds', True] = set(), set()
    bad = _compare_route(steps, load_xodr_route(path, steps), read_roads(path), stats, path.name)
    assert not bad, '\n'.join(bad[:5])


def test_lane_centre_step_is_blended_within_its_window():
    """CARLA Town06 road 810, lane -3: its width record at sOffset 1.21 does not continue the one before (the
    lane centre steps by 2.02 cm in the XML, :meth:`XodrRoad.lane_center_steps`); the importer blends it out after
    it. Outside the window the lane centre matches the XML to POS_TOL, inside it by the step, which it reaches
    right after the step (so the comparison sees the step it tolerates)."""
    path = MAPS / 'CARLA__Town06.xodr'
    xr = read_roads(path)['810']
    chain = xr.lane_chain(-3, False)
    [(s0, jump, lo, end)] = xr.lane_center_steps(chain, STEP_MIN)
    assert s0 == pytest.approx(1.21, abs=1e-9) and jump == pytest.approx(0.0202254, abs=1e-6)
    road = load_xodr_route(path, [RouteStep('810', False, -3)]).planar()
    s = np.linspace(END_INSET, xr.length - END_INSET, 400)
    got = road.partials(s, road.lane_center_y(s)).x[:, :2]
    want = np.array([xr.lane_center(si, chain) for si in s])
    diff = np.hypot(*(got - want).T)
    blend = step_blend(jump, s0, lo, end)
    assert (blend.start, blend.end) == (s0, s0 + 10.0)  # a 2 cm step, 35 m of the section after it
    window = (s >= blend.start) & (s <= blend.end)
    assert diff[~window].max() <= POS_TOL
    assert diff[window].max() <= abs(jump) + POS_TOL
    assert diff[window][0] >= 0.9 * abs(jump)  # first station 0.08 m after the step: the blend has barely begun


# ------------------------------------------------------------------------------------------------ the evaluator
# Its closed forms against quadratures of the heading and against closed-form arc lengths, to 1e-9 m / rad
# (the evaluator's quadrature and root tolerances are 1e-12 m; 1e-9 leaves the margin of long records).
EVAL_TOL = 1e-9


def _geometry(kind: str, length: float, **attrs) -> Geometry:
    return Geometry(10.0, 3.0, -2.0, 0.7, length, kind, tuple(attrs.items()))


def _integrated(g: Geometry, heading, u: float) -> tuple[float, float]:
    """(x, y) at ``u`` integrating (cos, sin) of the heading function by quadrature."""
    opts = {'epsabs': 1e-12, 'epsrel': 1e-12, 'limit': 200}
    return (
        g.x + quad(lambda w: math.cos(heading(w)), 0.0, u, **opts)[0],
        g.y + quad(lambda w: math.sin(heading(w)), 0.0, u, **opts)[0],
    )


@pytest.mark.parametrize(
    ('k0', 'k1', 'length'),
    [(-0.01, 0.04, 50.0), (0.05, -0.02, 80.0), (0.0, 0.1, 30.0), (0.02, 0.02 + 1e-14, 40.0)],
    ids=['through-zero', 'decreasing', 'from-straight', 'arc-like'],
)
def test_evaluator_spiral_against_quadrature(k0, k1, length):
    g = _geometry('spiral', length, curvStart=k0, curvEnd=k1)
    c = (k1 - k0) / length
    for u in np.linspace(0.0, length, 9):
        x, y, h = g.local(u)
        qx, qy = _integrated(g, lambda w: g.hdg + k0 * w + 0.5 * c * w * w, u)
        assert math.hypot(x - qx, y - qy) < EVAL_TOL
        assert abs(h - (g.hdg + k0 * u + 0.5 * c * u * u)) < EVAL_TOL


@pytest.mark.parametrize('k', [0.05, -0.2, 3e-8, 0.0])
def test_evaluator_arc_against_quadrature(k):
    g = _geometry('arc', 120.0, curvature=k)
    for u in (0.0, 1.0, 60.0, 120.0):
        x, y, h = g.local(u)
        qx, qy = _integrated(g, lambda w: g.hdg + k * w, u)
        assert math.hypot(x - qx, y - qy) < EVAL_TOL and abs(h - (g.hdg + k * u)) < EVAL_TOL


def test_evaluator_poly3_runs_by_arc_length():
    # v = C u^2: arc length a(u) = u sqrt(1 + 4 C^2 u^2) / 2 + asinh(2 C u) / (4 C), closed form
    C = 0.01

    def arc(u):
        return 0.5 * u * math.sqrt(1 + 4 * C * C * u * u) + math.asinh(2 * C * u) / (4 * C)

    length = arc(40.0)
    g = _geometry('poly3', length, a=0.0, b=0.0, c=C, d=0.0)
    ch, sh = math.cos(g.hdg), math.sin(g.hdg)
    for u in (0.0, 5.0, 22.0, 40.0):
        x, y, h = g.local(arc(u))
        v = C * u * u
        assert math.hypot(x - (g.x + ch * u - sh * v), y - (g.y + sh * u + ch * v)) < EVAL_TOL
        assert abs(h - (g.hdg + math.atan(2 * C * u))) < EVAL_TOL


def test_evaluator_param_poly3_runs_by_arc_length_scaled_to_its_length():
    # a straight line run with a non-uniform parameter, u(p) = L (3 p^2 - 2 p^3): the point at s is s along it;
    # the record's @length 0.1 % longer than the curve: s scaled, the curve still ends at s = @length
    curve = 25.0
    g = _geometry('paramPoly3', 1.001 * curve, aU=0.0, bU=0.0, cU=3 * curve, dU=-2 * curve, pRange='normalized')
    for s in (0.0, 1.0, 12.5, 1.001 * curve):
        x, y, h = g.local(s)
        d = s / 1.001
        assert math.hypot(x - (g.x + d * math.cos(g.hdg)), y - (g.y + d * math.sin(g.hdg))) < EVAL_TOL
        assert abs(wrap(h - g.hdg)) < EVAL_TOL
    # pRange arcLength: the parabola u = p, v = C p^2, p in [0, @length]; its arc length over that range (closed
    # form, as for the poly3) exceeds @length, so s is scaled: s = a(p) @length / a(@length)
    C = 0.02
    g = _geometry('paramPoly3', 10.0, aU=0.0, bU=1.0, cU=0.0, dU=0.0, aV=0.0, bV=0.0, cV=C, dV=0.0, pRange='arcLength')

    def arc(u):
        return 0.5 * u * math.sqrt(1 + 4 * C * C * u * u) + math.asinh(2 * C * u) / (4 * C)

    ch, sh = math.cos(g.hdg), math.sin(g.hdg)
    for s in (2.0, 5.0, 10.0):
        u = brentq(lambda q, s=s: arc(q) * 10.0 / arc(10.0) - s, 0.0, 10.0, xtol=1e-14)
        x, y, h = g.local(s)
        v = C * u * u
        assert math.hypot(x - (g.x + ch * u - sh * v), y - (g.y + sh * u + ch * v)) < EVAL_TOL
        assert abs(h - (g.hdg + math.atan(2 * C * u))) < EVAL_TOL
    assert arc(10.0) - 10.0 > 1e-2  # the scaling is measurable here


LANE_XML = """<OpenDRIVE><road id="7" junction="-1" length="100">
  <planView><geometry s="0" x="0" y="0" hdg="0" length="100"><line/></geometry></planView>
  <lanes>
    <laneOffset s="0" a="0.5" b="0.01" c="0" d="0"/>
    <laneSection s="0">
      <left><lane id="1"><width sOffset="0" a="3" b="0" c="0" d="0"/></lane></left>
      <center><lane id="0"/></center>
      <right>
        <lane id="-1"><link><successor id="-2"/></link><width sOffset="0" a="3.5" b="0" c="0" d="0"/></lane>
        <lane id="-2"><link><successor id="-1"/></link><width sOffset="0" a="2" b="0.02" c="0" d="0"/></lane>
      </right>
    </laneSection>
    <laneSection s="60">
      <center><lane id="0"/></center>
      <right>
        <lane id="-1"><link><predecessor id="-2"/></link><width sOffset="0" a="3.2" b="0" c="0" d="0"/></lane>
        <lane id="-2"><link><predecessor id="-1"/></link><width sOffset="0" a="3.5" b="0" c="0" d="0"/></lane>
      </right>
    </laneSection>
  </lanes>
</road></OpenDRIVE>"""


def test_evaluator_lane_centre_from_widths_offset_and_links(tmp_path):
    path = tmp_path / 'lanes.xodr'
    path.write_text(LANE_XML)
    r = read_roads(path)['7']
    chain = r.lane_chain(-2, False)  # lane -2 of section 0 continues as lane -1 of section 1
    assert chain == (-2, -1) and r.lane_chain(-1, True) == (-2, -1)
    # section 0 at s = 30: offset 0.8; lane -1 3.5 m wide inside lane -2 (2.6 m): t = 0.8 - (3.5 + 1.3)
    assert r.lane_center_t(30.0, chain) == pytest.approx(0.8 - 4.8, abs=1e-12)
    assert r.lane_center_t(70.0, chain) == pytest.approx(1.2 - 1.6, abs=1e-12)  # section 1: lane -1 alone
    assert r.lane_center_t(30.0, (1, 1)) == pytest.approx(0.8 + 1.5, abs=1e-12)
    x, y = r.lane_center(30.0, chain)
    assert (x, y) == (pytest.approx(30.0, abs=1e-12), pytest.approx(-4.0, abs=1e-12))
    # at s = 60: left of it lane -2 of section 0 (t = 1.1 - (3.5 + 1.6) = -4.0), right of it -0.5: a 3.5 m step
    [(s0, jump, lo, end)] = r.lane_center_steps(chain, STEP_MIN)
    assert (s0, lo, end) == (60.0, 60.0, 100.0) and jump == pytest.approx(3.5, abs=1e-12)
    with pytest.raises(XodrEvalError, match=r'road 7 / lanes / laneSection\[1\]: no lane -3'):
        r.lane_chain(-3, True)
