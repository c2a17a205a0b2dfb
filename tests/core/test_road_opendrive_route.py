"""OpenDRIVE routes across junctions (lateral offsets, lane id changes) and against s (reverse traversal).

The maps are written by hand as XML (the junction) or with scenariogeneration (reversal); expected values come
from closed forms of the written geometry (line / arc positions, a quadrature of the spiral's heading), or from
the same road imported forward: never from the route importer itself.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from road_fd import assert_partials_match_fd, fd_samples
from scenariogeneration import xodr
from scipy.integrate import quad

from nonplanar_safety.road import RoadError, load_road
from nonplanar_safety.road.opendrive import load_xodr, load_xodr_route, xodr_route_definition
from nonplanar_safety.road.road import Road
from nonplanar_safety.road.route import RouteStep

MAPS = Path(__file__).resolve().parents[1] / 'data' / 'maps'

# Closed forms evaluated in double precision against the importer's closed forms: agreement at rounding level
# (~1e-12 m observed); 1e-9 m / 1e-9 rad leaves 3 orders of margin and any formula error is >= 1e-4.
POS_TOL = 1e-9
ANG_TOL = 1e-9

# ------------------------------------------------------------------------------------------------ the junction
# Road 1: a line along +x, 40 m, lanes 1 (3.5 m), -1 (3.5 m), -2 (3.0 m), grade 0.02, bank PHI.
# Road 10 (a connecting road of junction 100): its only lane -1 (3.0 m) continues road 1's lane -2, so its
# reference line starts at road 1's y = -3.5 (along the banked cross-section): laterally offset by 3.5 m,
# lane id -2 -> -1. It runs straight for 10 m, then turns left (arc) for 20 m, same grade and bank.
L1, L10_LINE, L10_ARC, K10 = 40.0, 10.0, 20.0, 0.02
GRADE, Z0, PHI = 0.02, 0.5, 0.03
OFFSET = 3.5  # [m] road 10's reference line at road 1's y = -OFFSET


def _lane_xml(lid: int, width: float, link: str = '') -> str:
    width_xml = f'<width sOffset="0" a="{width!r}" b="0" c="0" d="0"/>'
    return f'<lane id="{lid}" type="driving"><link>{link}</link>{width_xml}</lane>'


def _road_xml(rid, junction, length, geoms, z0, left, right, link='') -> str:
    plan = ''.join(
        f'<geometry s="{s!r}" x="{x!r}" y="{y!r}" hdg="{h!r}" length="{ln!r}">{body}</geometry>'
        for s, x, y, h, ln, body in geoms
    )
    return (
        f'<road id="{rid}" junction="{junction}" length="{length!r}"><link>{link}</link><planView>{plan}</planView>'
        f'<elevationProfile><elevation s="0" a="{z0!r}" b="{GRADE!r}" c="0" d="0"/></elevationProfile>'
        f'<lateralProfile><superelevation s="0" a="{PHI!r}" b="0" c="0" d="0"/></lateralProfile>'
        f'<lanes><laneSection s="0"><left>{left}</left><center><lane id="0" type="none"/></center>'
        f'<right>{right}</right></laneSection></lanes></road>'
    )


def _junction_map(tmp_path, lateral_error: float = 0.0) -> Path:
    """Road 1 -> road 10 (junction 100); ``lateral_error`` [m] moves road 10's start sideways (a bad map)."""
    y_off = -(OFFSET + lateral_error)
    x10, y10 = L1, y_off * math.cos(PHI)  # the banked y = -3.5 of road 1's end, horizontally
    z10 = Z0 + GRADE * L1 + y_off * math.sin(PHI)  # ... and vertically
    road1 = _road_xml(
        1, -1, L1, [(0.0, 0.0, 0.0, 0.0, L1, '<line/>')], Z0,
        _lane_xml(1, 3.5), _lane_xml(-1, 3.5) + _lane_xml(-2, 3.0),
        '<successor elementType="junction" elementId="100"/>',
    )  # fmt: skip
    road10 = _road_xml(
        10, 100, L10_LINE + L10_ARC,
        [(0.0, x10, y10, 0.0, L10_LINE, '<line/>'),
         (L10_LINE, x10 + L10_LINE, y10, 0.0, L10_ARC, f'<arc curvature="{K10!r}"/>')],
        z10, '', _lane_xml(-1, 3.0, '<predecessor id="-2"/>'),
        '<predecessor elementType="road" elementId="1" contactPoint="end"/>',
    )  # fmt: skip
    junction = (
        '<junction id="100" name="j"><connection id="0" incomingRoad="1" connectingRoad="10" contactPoint="start">'
        '<laneLink from="-2" to="-1"/></connection></junction>'
    )
    path = tmp_path / 'junction.xodr'
    path.write_text(
        '<?xml version="1.0"?><OpenDRIVE><header revMajor="1" revMinor="6"/>'
        + road1
        + road10
        + junction
        + '</OpenDRIVE>'
    )
    return path


JUNCTION_STEPS = [RouteStep('1', False, -2), RouteStep('10', False, -1)]


def _expected_point(s, y):
    """Closed form of the written surface at route (s, y): road 1 for s < L1, else road 10 at its own
    y10 = y - OFFSET (the route's y is road 1's; road 10's reference line is at road 1's y = -OFFSET)."""
    s, y = np.asarray(s, float), np.asarray(y, float)
    on1 = s < L1
    u = np.where(on1, 0.0, s - L1)
    y_own = np.where(on1, y, y + OFFSET)
    # reference line: road 1 along +x; road 10 from (L1, -OFFSET cos PHI): a line, then a left arc
    ua = np.clip(u - L10_LINE, 0.0, None)
    on_line = u <= L10_LINE
    x_ref = np.where(on1, s, L1 + np.where(on_line, u, L10_LINE + np.sin(K10 * ua) / K10))
    y_ref = np.where(on1, 0.0, -OFFSET * math.cos(PHI) + np.where(on_line, 0.0, (1.0 - np.cos(K10 * ua)) / K10))
    hdg = np.where(on1 | on_line, 0.0, K10 * ua)
    z_ref = np.where(on1, Z0 + GRADE * s, Z0 + GRADE * L1 - OFFSET * math.sin(PHI) + GRADE * u)
    horiz = y_own * math.cos(PHI)
    return np.stack([x_ref - horiz * np.sin(hdg), y_ref + horiz * np.cos(hdg), z_ref + y_own * math.sin(PHI)], -1)


def test_junction_with_lateral_offset_and_lane_change(tmp_path):
    path = _junction_map(tmp_path)
    road = load_xodr_route(path, JUNCTION_STEPS)
    assert road.s_max == pytest.approx(L1 + L10_LINE + L10_ARC, abs=1e-12)
    d = road.definition
    assert [r['c'] for r in d['reference_shift']] == pytest.approx([0.0, OFFSET], abs=1e-12)
    s = np.linspace(0.0, road.s_max, 301)
    for y in (-road.half_width, -5.0, 0.0, 2.0, road.half_width):
        np.testing.assert_allclose(road.position(s, np.full_like(s, y)), _expected_point(s, y), atol=POS_TOL)
    # the followed lane, in the route's y: road 1's lane -2 centre (-3.5 - 1.5), then road 10's lane -1
    # (-1.5 about its own reference line = -5.0 in the route's y): constant
    np.testing.assert_allclose(road.lane_center_y(s), -5.0, atol=1e-12)
    np.testing.assert_allclose(road.lane_width_at(s), 3.0, atol=1e-12)
    # default half_width: the followed lane's reach, |-5.0| + 1.5 = 6.5 in the route's y, plus half a lane, but no
    # wider than the outermost lane border (road 1's lane -2 edge at -3.5 - 3.0 = -6.5, road 10's at -6.5 too):
    # 6.5 (2e-6: the importer's 1e-6 m rounding guard on the lane's reach)
    assert road.half_width == pytest.approx(6.5, abs=2e-6)
    assert 'reference_shift' in Road.from_mapping(d).definition  # round-trips


def test_junction_surface_is_continuous_across_the_shift(tmp_path):
    """Position and every partial from both sides of the shifted joint, across the whole surface.

    eps = 1e-7 m on each side: x changes by |x_s| 2 eps ~ 2e-7 m, the first partials by |x_ss| 2 eps < 1e-8
    (both roads are straight at the joint, same grade and bank): 1e-6 is above both and far below the 3.5 m a
    missing shift would give or the ~0.1 a wrong partial would.
    """
    road = load_xodr_route(_junction_map(tmp_path), JUNCTION_STEPS)
    eps = 1e-7
    y = np.linspace(-road.half_width, road.half_width, 41)
    before = road.partials(np.full_like(y, L1 - eps), y)
    after = road.partials(np.full_like(y, L1 + eps), y)
    for name in ('x', 'xs', 'xy', 'xss', 'xsy', 'xyy'):
        jump = np.abs(getattr(after, name) - getattr(before, name)).max()
        assert jump < 1e-6, f'{name} jumps by {jump:.3g} across the shifted joint'


def _check_partials_fd(road: Road, n: int = 300, seed: int = 3) -> None:
    """Central differences (tests/core/road_fd.py): a wrong or missing term of the shifted evaluation (>= 1e-3
    here) fails."""
    assert_partials_match_fd(road, *fd_samples(road, n, seed))


def test_shifted_route_partials_match_finite_differences(tmp_path):
    _check_partials_fd(load_xodr_route(_junction_map(tmp_path), JUNCTION_STEPS))


def test_lane_that_does_not_continue_is_named(tmp_path):
    path = _junction_map(tmp_path, lateral_error=0.5)
    with pytest.raises(
        RoadError, match=r'road 10 lane -1 does not continue road 1 lane -2: the lane centres are 0\.5 m'
    ):
        load_xodr_route(path, JUNCTION_STEPS)
    # load_xodr's route through the connecting road takes the lane from the junction's laneLink (-2 -> -1, the lane
    # graph) and meets the same offset
    with pytest.raises(RoadError, match=r'road 10 lane -1 does not continue road 1 lane -2: .* 0\.5 m'):
        load_xodr(path, road_id='1,10', lane=-2)


@pytest.mark.parametrize(
    ('steps', 'message'),
    [
        ([], r'steps: expected a non-empty sequence of RouteStep'),
        ([('1', False, -2)], r'steps\[0\]: expected a RouteStep'),
        ([RouteStep('7', False, -1)], r"road_id: no road '7' in the file \(ids: 1, 10\)"),
        ([RouteStep('100', False, -1)], r'junction 100: a junction is not a road; choose one of its connecting'),
        ([RouteStep('1', False, -3)], r'road 1 / lanes / laneSection\[0\]: lane -3 not found'),
    ],
)
def test_bad_steps_are_named(tmp_path, steps, message):
    with pytest.raises(RoadError, match=message):
        xodr_route_definition(_junction_map(tmp_path), steps)


def test_shift_joint_must_keep_the_surface_continuous():
    """The road YAML format: a reference_shift whose joint does not match the plan view is refused."""
    base = {
        'half_width': 4.0,
        'planView': [
            {'type': 'line', 'length': 10.0, 'x': 0.0, 'y': 0.0, 'hdg': 0.0},
            {'type': 'line', 'length': 10.0, 'x': 10.0, 'y': -2.0, 'hdg': 0.0},
        ],
        'reference_shift': [{'s': 0.0, 'c': 0.0}, {'s': 10.0, 'c': 2.0}],
    }
    road = Road.from_mapping(base)  # the second line starts 2 m right of the first: c = +2 keeps it continuous
    np.testing.assert_allclose(road.position([12.0], [0.5]), [[12.0, 0.5, 0.0]], atol=POS_TOL)
    bad = dict(base, reference_shift=[{'s': 0.0, 'c': 0.0}, {'s': 10.0, 'c': 1.5}])
    with pytest.raises(RoadError, match=r'reference_shift\[1\]: the surface jumps by 0\.5 m at s = 10'):
        Road.from_mapping(bad)
    inside = {
        'half_width': 4.0,
        'planView': [{'type': 'line', 'length': 20.0}],
        'reference_shift': [{'s': 0.0, 'c': 0.0}, {'s': 5.0, 'c': 2.0}],
    }
    with pytest.raises(RoadError, match=r'reference_shift\[1\]\.s: 5\.0 is not at the start of a planView element'):
        Road.from_mapping(inside)
    for recs, msg in (
        ([{'s': 1.0, 'c': 0.0}], r'reference_shift\[0\]\.s: the first record must start at s = 0'),
        ([{'s': 0.0, 'c': float('nan')}], r'reference_shift\[0\]\.c: expected a finite number'),
        ([{'s': 0.0, 'c': 0.0, 'a': 1.0}], r'reference_shift\[0\]\.a: unknown field'),
        ([{'s': 0.0, 'c': 0.0}, {'s': 0.0, 'c': 2.0}], r'reference_shift\[1\]\.s: records must be sorted'),
    ):
        with pytest.raises(RoadError, match=msg):
            Road.from_mapping(dict(base, reference_shift=recs))


# ------------------------------------------------------------------------------------------------ reversal
ELEV = (1.0, 0.02, -1e-4, 2e-7)
SUPER = (0.02, 1e-3, 0.0, -1e-8)


def _tool_road(geoms, tmp_path, name, poly3=None, shape=False):
    """One road written by scenariogeneration; ``poly3`` (a, b, c, d): its single line rewritten as that
    ``<poly3>`` (the tool writes no poly3 geometry); ``shape``: an asymmetric cross-section shape, h(t) =
    0.004 t + 0.002 t^2 - 3e-4 t^3 for t >= -2 and its C1 continuation 0.0184 (t + 2) - ... below (two records)."""
    road = xodr.create_road(geoms, id=1, left_lanes=1, right_lanes=2)
    road.add_elevation(0, *ELEV)
    road.add_superelevation(0, *SUPER)
    if shape:
        # record at t = -2 is the cubic below re-expanded about -2: h(-2), h'(-2), h''(-2)/2, d
        a2 = 0.004 * -2 + 0.002 * 4 - 3e-4 * -8
        b2 = 0.004 + 0.004 * -2 - 9e-4 * 4
        c2 = 0.002 - 9e-4 * -2
        road.add_shape(0, -6.0, a2 - 4 * b2 + 16 * c2 - 64 * -3e-4, b2 - 8 * c2 + 48 * -3e-4, c2 - 12 * -3e-4, -3e-4)
        road.add_shape(0, -2.0, a2, b2, c2, -3e-4)
    road.lanes.add_laneoffset(xodr.LaneOffset(0, 0.3, 0.01))
    odr = xodr.OpenDrive(name)
    odr.add_road(road)
    odr.adjust_roads_and_lanes()
    path = tmp_path / f'{name}.xodr'
    odr.write_xml(str(path))
    if poly3 is not None:
        text = path.read_text()
        assert text.count('<line/>') == 1
        a, b, c, d = poly3
        path.write_text(text.replace('<line/>', f'<poly3 a="{a!r}" b="{b!r}" c="{c!r}" d="{d!r}"/>'))
    return path


POLY3 = (0.0, 0.0, 0.002, -2e-5)
GEOMETRIES = {
    'line_arc': lambda: [xodr.Line(30.0), xodr.Arc(0.04, length=40.0)],
    'spiral': lambda: [xodr.Spiral(0.0, 0.05, length=30.0), xodr.Arc(0.05, length=10.0)],
    'poly3': lambda: [xodr.Line(40.0)],  # rewritten as POLY3
    'param_normalized': lambda: [xodr.ParamPoly3(0, 30, 0, -2, 0, 0, 8, -3, 'normalized', length=31.0)],
    'param_arclength': lambda: [xodr.ParamPoly3(0, 1, 0, 0, 0, 0, 0.004, -5e-5, 'arcLength', length=30.5)],
    'shape': lambda: [xodr.Line(20.0), xodr.Arc(0.02, length=20.0)],
}


@pytest.mark.parametrize('kind', sorted(GEOMETRIES))
def test_reversed_road_is_the_same_surface(tmp_path, kind):
    """Driving road 1 against s: the point at (L - s, -y) is the forward road's point at (s, y), the up normal is
    the same (x_s and x_y both flip), and the followed lane 1 (left of the reference line, driven against s)
    has its centre at -y_c(L - s) and the same width."""
    path = _tool_road(GEOMETRIES[kind](), tmp_path, kind, POLY3 if kind == 'poly3' else None, kind == 'shape')
    fwd = load_xodr(path, road_id='1', lane=1, half_width=6.0)
    rev = load_xodr_route(path, [RouteStep('1', True, 1)], half_width=6.0)
    length = fwd.s_max
    assert rev.s_max == pytest.approx(length, abs=1e-9)
    s = np.linspace(0.0, length, 157)
    for y in (-6.0, -1.0, 0.0, 2.5, 6.0):
        pf = fwd.partials(s, np.full_like(s, y))
        pr = rev.partials(length - s, np.full_like(s, -y))
        np.testing.assert_allclose(pr.x, pf.x, atol=POS_TOL, err_msg=f'position at y = {y}')
        # the normal: away from the element joints, where x_s is one-sided (k Y jumps) and each road takes the
        # element on its own side; 1e-8: the normals are unit vectors computed from exact partials (~1e-12)
        inner = np.min(np.abs(s[:, None] - fwd.breakpoints[None, :]), axis=1) > 1e-6
        nf = np.cross(pf.xs, pf.xy)[inner]
        nr = np.cross(pr.xs, pr.xy)[inner]
        np.testing.assert_allclose(
            nr / np.linalg.norm(nr, axis=-1, keepdims=True), nf / np.linalg.norm(nf, axis=-1, keepdims=True), atol=1e-8
        )
    np.testing.assert_allclose(rev.lane_center_y(length - s), -fwd.lane_center_y(s), atol=1e-9)
    np.testing.assert_allclose(rev.lane_width_at(length - s), fwd.lane_width_at(s), atol=1e-9)
    np.testing.assert_allclose(rev.elevation(length - s), fwd.elevation(s), atol=1e-9)
    np.testing.assert_allclose(rev.superelevation(length - s), -fwd.superelevation(s), atol=1e-12)


def test_reversed_arc_closed_form(tmp_path):
    """An arc of curvature k from the origin along +x, driven backwards: curvature -k, heading k (L - s') + pi,
    points on the same circle (centre (0, 1/k)) at the forward arc length L - s'."""
    k, length = 0.04, 40.0
    path = _tool_road([xodr.Arc(k, length=length)], tmp_path, 'arc')
    rev = load_xodr_route(path, [RouteStep('1', True, 1)], half_width=6.0)
    sp = np.linspace(0.0, length, 81)
    u = length - sp
    np.testing.assert_allclose(rev.curvature(sp), -k, atol=1e-15)
    np.testing.assert_allclose(np.cos(rev.heading(sp) - (k * u + np.pi)), 1.0, atol=ANG_TOL)
    x = rev.partials(sp, np.zeros_like(sp)).x
    np.testing.assert_allclose(x[:, 0], np.sin(k * u) / k, atol=POS_TOL)
    np.testing.assert_allclose(x[:, 1], (1.0 - np.cos(k * u)) / k, atol=POS_TOL)


def test_reversed_spiral_closed_form(tmp_path):
    """A clothoid k(u) = k0 + c u from the origin along +x driven backwards: k'(s') = -k(L - s'),
    heading psi(L - s') + pi with psi(u) = k0 u + c u^2 / 2, position the quadrature of (cos psi, sin psi)
    (scipy quad, independent of the Fresnel closed form; quad's error estimate is below 1e-12 m)."""
    k0, k1, length = 0.01, 0.06, 30.0
    c = (k1 - k0) / length
    path = _tool_road([xodr.Spiral(k0, k1, length=length)], tmp_path, 'spiral_only')
    rev = load_xodr_route(path, [RouteStep('1', True, 1)], half_width=6.0)
    sp = np.linspace(0.0, length, 31)
    u = length - sp
    np.testing.assert_allclose(rev.curvature(sp), -(k0 + c * u), atol=1e-14)
    psi = k0 * u + 0.5 * c * u**2
    np.testing.assert_allclose(np.cos(rev.heading(sp) - (psi + np.pi)), 1.0, atol=ANG_TOL)
    x = rev.partials(sp, np.zeros_like(sp)).x

    def heading(v):
        return k0 * v + 0.5 * c * v * v

    for i, ui in enumerate(u):
        ex = quad(lambda v: math.cos(heading(v)), 0.0, ui, epsabs=1e-13, epsrel=1e-13)[0]
        ey = quad(lambda v: math.sin(heading(v)), 0.0, ui, epsabs=1e-13, epsrel=1e-13)[0]
        assert abs(x[i, 0] - ex) < POS_TOL and abs(x[i, 1] - ey) < POS_TOL, f"s' = {sp[i]}"


def test_reversed_route_partials_match_finite_differences(tmp_path):
    path = _tool_road(GEOMETRIES['spiral'](), tmp_path, 'spiral')
    _check_partials_fd(load_xodr_route(path, [RouteStep('1', True, 1)], half_width=6.0))


# ------------------------------------------------------------------------------------------------ public maps
TOWN01 = MAPS / 'CARLA__Town01.xodr'
TOWN06 = MAPS / 'CARLA__Town06.xodr'


def test_town01_route_against_s():
    """CARLA Town01: road 24 -> junction road 272 -> road 23, all three driven against s in their left lane 1
    (junction 255, connection incomingRoad 24 / connectingRoad 272 contactPoint end). The steps import, and the
    route's reference line is road 24's reversed: its start is road 24's end (the XML's last geometry, a line).
    load_xodr with the road ids gives the same road: the route passes a connecting road, so the lane graph gives
    each road's direction and lane."""
    steps = [RouteStep('24', True, 1), RouteStep('272', True, 1), RouteStep('23', True, 1)]
    road = load_xodr_route(TOWN01, steps)
    by_ids = load_xodr(TOWN01, road_id='24,272,23', lane=1)
    assert by_ids.definition == road.definition
    fwd = [load_xodr(TOWN01, road_id=r, lane=1, half_width=8.3) for r in ('24', '272', '23')]
    assert road.s_max == pytest.approx(sum(f.s_max for f in fwd), abs=1e-9)
    # each road's points, driven backwards, are the forward road's (the roads join without offset here)
    start = 0.0
    for f in fwd:
        s = np.linspace(0.0, f.s_max, 25)
        for y in (-4.0, 0.0, 2.0):
            np.testing.assert_allclose(
                road.position(start + f.s_max - s, np.full_like(s, -y)), f.position(s, np.full_like(s, y)), atol=1e-6
            )
        start += f.s_max
    # lane 1 (t = +2, left of the reference line) driven against s is on the right: y = -2
    np.testing.assert_allclose(road.lane_center_y(np.linspace(0.0, road.s_max, 50)), -2.0, atol=1e-9)
    _check_partials_fd(road, n=200)


def test_a_road_id_route_through_a_junction_takes_its_lanes_from_the_lane_graph(capsys):
    """Town06 road 0 lane -2 -> connecting road 97 -> road 1: the lane id changes at the junction's laneLink
    (-2 -> -1 -> -3), which the road ids alone do not say. load_xodr and `nonplanar-road check` import the route
    from the ids and the first lane; a sequence the graph cannot drive is refused naming the road pair."""
    from nonplanar_safety.cli.road_cli import main as road_cli

    steps = [RouteStep('0', False, -2), RouteStep('97', False, -1), RouteStep('1', False, -3)]
    assert load_xodr(TOWN06, road_id='0,97,1', lane=-2).definition == load_xodr_route(TOWN06, steps).definition
    assert road_cli(['check', str(TOWN06), '--road-id', '0,97,1', '--lane', '-2']) == 0
    assert capsys.readouterr().out.startswith(f'OK {TOWN06} road 0,97,1: ')
    with pytest.raises(RoadError, match=r'lane 2 of road 0 is of type .median., not a drivable lane type'):
        load_xodr(TOWN06, road_id='0,97,1', lane=2)
    with pytest.raises(RoadError, match=r'road 97'):
        load_xodr(TOWN06, road_id='0,97,2', lane=-2)  # road 97 does not lead to road 2


def test_town06_junction_with_offsets_and_lane_changes():
    """CARLA Town06: road 0 lane -2 -> connecting road 97 lane -1 (junction laneLink) -> road 1 lane -3. Road 97
    starts 7.5 m right of road 0's reference line and road 1 starts 11 m left of road 97's (the XML: 97's
    reference line is the right border of 0's lane -1... the shift follows from the lane widths). The lane
    centre is continuous in the route's y and the surface is continuous across both joints."""
    steps = [RouteStep('0', False, -2), RouteStep('97', False, -1), RouteStep('1', False, -3)]
    road = load_xodr_route(TOWN06, steps, half_width=12.0)
    shifts = road.definition['reference_shift']
    assert [r['c'] for r in shifts] == pytest.approx([0.0, 7.5, -3.5], abs=1e-9)
    s = np.linspace(0.0, road.s_max, 400)
    centre = road.lane_center_y(s)
    np.testing.assert_allclose(centre - centre[0], 0.0, atol=1e-3)
    eps = 1e-7
    y = np.linspace(-road.half_width, road.half_width, 25)
    for joint in (r['s'] for r in shifts[1:]):
        before = road.partials(np.full_like(y, joint - eps), y)
        after = road.partials(np.full_like(y, joint + eps), y)
        # position: continuous to the plan-view tolerances (1e-3 m, 1e-3 rad over the 12 m lever arm)
        assert np.abs(after.x - before.x).max() < 1e-3 + 1e-3 * 12.0
        assert np.abs(after.xy - before.xy).max() < 1e-3


def test_load_road_still_imports_plain_routes(tmp_path):
    """A route without junction offsets imports as before (no reference_shift in its definition)."""
    path = _tool_road(GEOMETRIES['line_arc'](), tmp_path, 'plain')
    d = load_road(path, {'road_id': '1', 'lane': -1}).definition
    assert 'reference_shift' not in d


def test_a_reversed_road_without_elevation_records_imports_flat():
    """esmini's 4-way intersection: its roads have no elevation records. Driven against s, road 3 is flat as it is
    forward (no records: a zero profile), and the route through connecting road 105 imports: its length is the sum
    of the three roads' lengths (100 + 26.4 + 100 m, from the XML, to 1e-6 m)."""
    import xml.etree.ElementTree as ET
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / 'data' / 'maps' / 'xodr__simple_4way_intersection.xodr'
    steps = [RouteStep('3', True, 1), RouteStep('105', True, 1), RouteStep('2', False, -1)]
    road = load_xodr_route(path, steps)
    lengths = {r.get('id'): float(r.get('length')) for r in ET.parse(path).getroot().findall('road')}
    assert road.s_max == pytest.approx(sum(lengths[s.road_id] for s in steps), abs=1e-6)
    s = np.linspace(0.0, road.s_max, 201)
    assert np.allclose(road.partials(s, np.zeros_like(s)).x[..., 2], 0.0, atol=1e-12)  # flat: z = 0 everywhere
