"""OpenDRIVE import (nonplanar_safety.road.opendrive) on files written by an independent tool (scenariogeneration).

Expected values are computed in the tests from the parameters given to the tool (closed forms: line + arc
centre / radius, elevation and superelevation polynomials, paramPoly3 local cubics), never from the importer.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scenariogeneration import xodr

from nonplanar_safety.cli.road_cli import main as road_cli
from nonplanar_safety.limits import select_surface, stage_coefficients, steady_state_limit
from nonplanar_safety.road import RoadError, geometry, load_road, road_from_args
from nonplanar_safety.road.opendrive import load_xodr, xodr_definition, xodr_road_ids
from nonplanar_safety.road.planview import PlanElement, PlanView
from nonplanar_safety.road.road import Road
from nonplanar_safety.vehicle import VehicleParams

# Positions / angles: the tool writes floats with repr (17 significant digits) and the importer evaluates
# closed forms, so agreement is at rounding level; 1e-9 m / 1e-9 rad leaves 3 orders of margin over the
# ~1e-12 observed while still catching any formula error (which would be >= 1e-4).
POS_TOL = 1e-9
ANG_TOL = 1e-9


def _write(tmp_path, roads, name='map'):
    odr = xodr.OpenDrive(name)
    for r in roads:
        odr.add_road(r)
    odr.adjust_roads_and_lanes()
    path = tmp_path / f'{name}.xodr'
    odr.write_xml(str(path))
    return path


# ------------------------------------------------------------------------------------------------ geometry
L_LINE, K_ARC, L_ARC = 30.0, 0.04, 40.0
ELEV = (1.0, 0.02, -1e-4, 2e-7)  # z(s) = a + b s + c s^2 + d s^3 [m]
SUPER = (0.02, 1e-3, 0.0, -1e-8)  # phi(s) [rad]


@pytest.fixture
def line_arc(tmp_path):
    road = xodr.create_road([xodr.Line(L_LINE), xodr.Arc(K_ARC, length=L_ARC)], id=1, left_lanes=1, right_lanes=2)
    road.add_elevation(0, *ELEV)
    road.add_superelevation(0, *SUPER)
    return _write(tmp_path, [road]), road


def _poly(c, s):
    return c[0] + s * (c[1] + s * (c[2] + s * c[3]))


def test_line_arc_geometry_matches_tool(line_arc):
    path, tool_road = line_arc
    road = load_road(path, {'road_id': '1', 'lane': '-1'})
    assert road.s_max == pytest.approx(L_LINE + L_ARC, abs=1e-12)
    s = np.linspace(0.0, road.s_max, 141)
    # reference line: straight along +x, then an arc of radius 1/k with centre (L_LINE, 1/k) (left turn)
    u = np.clip(s - L_LINE, 0.0, None)
    on_line = s <= L_LINE
    x_exp = np.where(on_line, s, L_LINE + np.sin(K_ARC * u) / K_ARC)
    y_exp = np.where(on_line, 0.0, (1.0 - np.cos(K_ARC * u)) / K_ARC)
    hdg_exp = K_ARC * u
    p = road.partials(s, np.zeros_like(s))
    np.testing.assert_allclose(p.x[:, 0], x_exp, atol=POS_TOL)
    np.testing.assert_allclose(p.x[:, 1], y_exp, atol=POS_TOL)
    np.testing.assert_allclose(p.x[:, 2], _poly(ELEV, s), atol=POS_TOL)
    np.testing.assert_allclose(road.heading(s), hdg_exp, atol=ANG_TOL)
    np.testing.assert_allclose(
        np.hypot(p.x[~on_line, 0] - L_LINE, p.x[~on_line, 1] - 1 / K_ARC), 1 / K_ARC, atol=POS_TOL
    )
    # bank: the cross-section direction x_y rises by sin(phi) (phi > 0: left edge up)
    phi = _poly(SUPER, s)
    np.testing.assert_allclose(np.arcsin(p.xy[:, 2]), phi, atol=ANG_TOL)
    # the tool's own evaluator of its superelevation and its end point
    tool_phi = [tool_road.lateralprofile.eval_superelevation_at_s(float(si)) for si in s]
    np.testing.assert_allclose(road.superelevation(s), tool_phi, atol=ANG_TOL)
    xe, ye, he = tool_road.planview.get_end_point()
    end = road.position(np.array([road.s_max]), np.array([0.0]))[0]
    np.testing.assert_allclose([end[0], end[1], road.heading(road.s_max)], [xe, ye, he], atol=POS_TOL)
    # lane -1 (tool default width 3 m): centre 1.5 m right of the reference line, along the banked section
    yc = road.lane_center_y(s)
    np.testing.assert_allclose(yc, -1.5, atol=1e-12)
    xc = road.position(s, yc)
    left = np.stack([-np.sin(hdg_exp) * np.cos(phi), np.cos(hdg_exp) * np.cos(phi), np.sin(phi)], -1)
    np.testing.assert_allclose(xc, p.x - 1.5 * left, atol=POS_TOL)
    # default half width: the followed lane's outer edge (3 m) plus half its width (LANE_EXCURSION_FRACTION),
    # inside the two right lanes' 6 m (2e-6: the importer's 1e-6 m rounding guard on the lane's reach)
    assert road.half_width == pytest.approx(3.0 + 0.5 * 3.0, abs=2e-6)
    np.testing.assert_allclose(road.lane_edges(s), (np.full_like(s, -3.0), np.zeros_like(s)), atol=1e-12)


def test_cross_section_shape_matches_tool(tmp_path):
    """A crowned cross-section (shape constant along s, OpenDRIVE 1.6 <shape>) on a sloped straight."""
    road = xodr.create_road([xodr.Line(50.0)], id=4, left_lanes=2, right_lanes=2)
    road.add_elevation(0, 0.0, 0.05, 0.0, 0.0)
    # h(t) = -0.01 t^2 written as two records (t = -6 and t = 0), C1 at t = 0
    road.add_shape(0, -6.0, -0.36, 0.12, -0.01, 0.0)
    road.add_shape(0, 0.0, 0.0, 0.0, -0.01, 0.0)
    imp = load_road(_write(tmp_path, [road]), lane='2')
    s = np.array([0.0, 20.0, 49.0])
    for y in (-5.0, -1.5, 0.0, 2.5, 5.5):
        x = imp.position(s, np.full(3, y))
        np.testing.assert_allclose(x[:, 1], y, atol=POS_TOL)  # no bank: y is horizontal
        np.testing.assert_allclose(x[:, 2], 0.05 * s - 0.01 * y**2, atol=POS_TOL)
    np.testing.assert_allclose(imp.lane_center_y(s), 4.5, atol=1e-12)  # lane 2: 3 m + 3 m / 2 to the left


def test_definition_round_trips_and_default_lane(line_arc):
    path, _ = line_arc
    road = load_xodr(path)  # the only road, default lane = the right driving lane next to the centre: -1
    assert road.name == 'map_road1_lane-1'
    again = Road.from_mapping(road.definition)
    s = np.linspace(0.0, road.s_max, 17)
    np.testing.assert_array_equal(again.position(s, s * 0 - 1.0), road.position(s, s * 0 - 1.0))
    np.testing.assert_array_equal(again.lane_center_y(s), road.lane_center_y(s))


# ------------------------------------------------------------------------------------------------ polynomials
PP_ARC = (0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.01, -1e-4)  # aU..dV
PP_NORM = (0.0, 30.0, 2.0, -1.0, 0.0, 0.0, 6.0, -2.0)  # normalized p in [0, 1]


def _pp_expected(coeffs, x0, y0, h0, p):
    au, bu, cu, du, av, bv, cv, dv = coeffs
    u = au + bu * p + cu * p**2 + du * p**3
    v = av + bv * p + cv * p**2 + dv * p**3
    up = bu + 2 * cu * p + 3 * du * p**2
    vp = bv + 2 * cv * p + 3 * dv * p**2
    return x0 + u * math.cos(h0) - v * math.sin(h0), y0 + u * math.sin(h0) + v * math.cos(h0), h0 + np.arctan2(vp, up)


def _pp_parameter(coeffs, p_end, length, ds):
    """p at local stations ``ds`` where s runs along the curve: ``ds = a(p) length / a(p_end)`` with the arc
    length ``a`` by scipy quad and the inversion by brentq (planview module docstring)."""
    from scipy.integrate import quad
    from scipy.optimize import brentq

    _, bu, cu, du, _, bv, cv, dv = coeffs
    speed = lambda q: math.hypot(bu + q * (2 * cu + 3 * du * q), bv + q * (2 * cv + 3 * dv * q))  # noqa: E731
    arc = lambda q: quad(speed, 0.0, q, epsabs=1e-13, epsrel=1e-13, limit=200)[0]  # noqa: E731
    scale = length / arc(p_end)
    return np.array([brentq(lambda q, d=d: arc(q) * scale - d, 0.0, 1.001 * p_end, xtol=1e-14) for d in ds])


@pytest.mark.parametrize(('coeffs', 'prange', 'length'), [(PP_ARC, 'arcLength', 30.0), (PP_NORM, 'normalized', 31.0)])
def test_param_poly3_matches_tool(tmp_path, coeffs, prange, length):
    road = xodr.create_road(
        [xodr.Line(20.0), xodr.ParamPoly3(*coeffs, prange=prange, length=length)], id=3, left_lanes=1, right_lanes=1
    )
    path = _write(tmp_path, [road])
    imp = load_road(path, road_id='3', lane=1)
    # the tool writes its own arc-length estimate as the length of a normalized curve (31.3056 m here); s runs
    # along the curve, scaled so that the element ends at p_end at the written length (PP_ARC's curve is
    # 0.79 m longer than its length 30)
    length = imp.s_max - 20.0
    s = np.linspace(20.0, 20.0 + length, 31)
    p = _pp_parameter(coeffs, length if prange == 'arcLength' else 1.0, length, s - 20.0)
    x, y, h = _pp_expected(coeffs, 20.0, 0.0, 0.0, p)
    pos = imp.position(s, np.zeros_like(s))
    np.testing.assert_allclose(pos[:, 0], x, atol=POS_TOL)
    np.testing.assert_allclose(pos[:, 1], y, atol=POS_TOL)
    np.testing.assert_allclose(imp.heading(s), h, atol=ANG_TOL)
    xe, ye, he = road.planview.get_end_point()  # the tool's own evaluation
    np.testing.assert_allclose([pos[-1, 0], pos[-1, 1], imp.heading(s[-1])], [xe, ye, he], atol=POS_TOL)
    np.testing.assert_allclose(imp.lane_center_y(s), 1.5, atol=1e-12)


def _element(kind, coeffs, length, p_scale):
    return PlanElement(kind, 5.0, length, 1.0, -2.0, 0.3, 0.0, 0.0, coeffs, p_scale)


POLY_CASES = {
    'paramPoly3_arcLength': lambda: _element('paramPoly3', PP_ARC, 30.0, 1.0),
    'paramPoly3_normalized': lambda: _element('paramPoly3', PP_NORM, 31.0, 1.0 / 31.0),
    'poly3': lambda: Road.from_mapping(
        {
            'planView': [
                {
                    'type': 'poly3',
                    'length': 25.0,
                    'x': 1.0,
                    'y': -2.0,
                    'hdg': 0.3,
                    'a': 0,
                    'b': 0.1,
                    'c': 0.004,
                    'd': -1e-4,
                }
            ]
        }
    ).plan.elements[0],
}


@pytest.mark.parametrize('case', list(POLY_CASES))
def test_poly_plan_derivatives_by_finite_differences(case):
    """Analytic heading / curvature / speed rates against central differences of the same quantities.

    Step h = 1e-4 m: truncation error ~ h^2 |f'''| / 6 < 1e-9, rounding ~ 1e-16 |f| / h < 1e-10; tolerance 1e-7.
    """
    e = POLY_CASES[case]()
    pv = PlanView([e])
    s = e.s0 + np.linspace(0.01, e.length - 0.01, 23)
    h = 1e-4
    m, c, p = pv.evaluate(s - h), pv.evaluate(s), pv.evaluate(s + h)
    fd = lambda a, b: (b - a) / (2 * h)  # noqa: E731
    tol = {'rtol': 0, 'atol': 1e-7}
    np.testing.assert_allclose(fd(m.x, p.x), c.speed * np.cos(c.heading), **tol)
    np.testing.assert_allclose(fd(m.y, p.y), c.speed * np.sin(c.heading), **tol)
    np.testing.assert_allclose(fd(m.heading, p.heading), c.curvature, **tol)
    np.testing.assert_allclose(fd(m.curvature, p.curvature), c.curvature_rate, **tol)
    np.testing.assert_allclose(fd(m.speed, p.speed), c.speed_rate, **tol)
    assert np.ptp(c.curvature) > 1e-3  # the curvature really varies along the element (a non-trivial case)


@pytest.mark.parametrize('case', list(POLY_CASES))
def test_poly_surface_partials_by_finite_differences(case):
    """Road.partials on a banked, sloped polynomial road against central differences (h = 1e-4, tol 1e-6)."""
    e = POLY_CASES[case]()
    item = {'type': e.kind, 'length': e.length, 'x': e.x0, 'y': e.y0, 'hdg': e.hdg0}
    keys = ('aU', 'bU', 'cU', 'dU', 'aV', 'bV', 'cV', 'dV')
    if e.kind == 'paramPoly3':
        item.update(dict(zip(keys, e.coeffs, strict=True)), pRange='arcLength' if e.p_scale == 1.0 else 'normalized')
    else:
        item.update(dict(zip('abcd', e.coeffs[4:], strict=True)))
    road = Road.from_mapping(
        {
            'planView': [item],
            'elevationProfile': [{'s': 0, 'a': 0, 'b': 0.03, 'c': -2e-4}],
            'lateralProfile': {
                'superelevation': [{'s': 0, 'a': 0.05, 'b': 2e-3, 'c': -1e-4}],
                'shape': [{'t': -6, 'a': -0.036, 'b': 0.012, 'c': -1e-3}],
            },
        }
    )
    s = np.linspace(0.5, e.length - 0.5, 9)
    y = np.linspace(-2.5, 2.5, 9)
    h = 1e-4
    c = road.partials(s, y)
    ps, ms = road.partials(s + h, y), road.partials(s - h, y)
    py, my = road.partials(s, y + h), road.partials(s, y - h)
    tol = {'rtol': 0, 'atol': 1e-6}
    np.testing.assert_allclose((ps.x - ms.x) / (2 * h), c.xs, **tol)
    np.testing.assert_allclose((py.x - my.x) / (2 * h), c.xy, **tol)
    np.testing.assert_allclose((ps.xs - ms.xs) / (2 * h), c.xss, **tol)
    np.testing.assert_allclose((py.xs - my.xs) / (2 * h), c.xsy, **tol)
    np.testing.assert_allclose((py.xy - my.xy) / (2 * h), c.xyy, **tol)


def test_poly3_ends_at_its_arc_length():
    """poly3: s is the arc length along the curve, which ends at u_end where that arc length is the length."""
    from scipy.integrate import quad

    e = POLY_CASES['poly3']()
    pv = PlanView([e])
    arc, _ = quad(lambda s: float(pv.evaluate(np.array([s])).speed[0]), e.s0, e.s0 + e.length, epsabs=1e-12)
    assert arc == pytest.approx(e.length, abs=1e-8)  # quad accuracy
    u_end = e.p_scale * e.length
    a, b, c, d = e.coeffs[4:]
    x_end = 1.0 + u_end * math.cos(0.3) - (a + b * u_end + c * u_end**2 + d * u_end**3) * math.sin(0.3)
    assert pv.evaluate(np.array([e.s0 + e.length])).x[0] == pytest.approx(x_end, abs=POS_TOL)


# ------------------------------------------------------------------------------------------------ lanes
LANES_XODR = """<?xml version="1.0"?>
<OpenDRIVE>
  <header revMajor="1" revMinor="6"/>
  <road id="A" junction="-1" length="80">
    <planView><geometry s="0" x="0" y="0" hdg="0" length="80"><line/></geometry></planView>
    <lanes>
      <laneOffset s="0" a="0.5" b="0.01" c="0" d="0"/>
      <laneOffset s="30" a="0.8" b="0" c="0" d="0"/>
      <laneSection s="0">
        <left><lane id="1" type="driving"><width sOffset="0" a="3.0" b="0" c="0" d="0"/></lane></left>
        <center><lane id="0" type="none"/></center>
        <right>
          <lane id="-1" type="driving"><width sOffset="0" a="3.0" b="0.02" c="0" d="0"/>
            <link><successor id="-2"/></link></lane>
          <lane id="-2" type="driving"><width sOffset="0" a="3.5" b="0" c="0" d="0"/>
            <width sOffset="20" a="3.5" b="0" c="1e-3" d="-3.3333333333333335e-05"/>
            <link><successor id="-3"/></link></lane>
        </right>
      </laneSection>
      <laneSection s="50">
        <left><lane id="1" type="driving"><width sOffset="0" a="3.0"/></lane></left>
        <center><lane id="0" type="none"/></center>
        <right>
          <lane id="-1" type="driving"><width sOffset="0" a="0" b="0.1" c="0" d="0"/></lane>
          <lane id="-2" type="driving"><width sOffset="0" a="4.0" b="0" c="0" d="0"/></lane>
          <lane id="-3" type="sidewalk"><width sOffset="0" a="3.5" b="0" c="0" d="0"/></lane>
        </right>
      </laneSection>
    </lanes>
  </road>
</OpenDRIVE>
"""


def _offset(s):
    return np.where(s < 30, 0.5 + 0.01 * s, 0.8)


def _w2_first(s):  # lane -2 in section 0: 3.5, then a cubic from s = 20 (continuous at 20)
    u = s - 20.0
    return np.where(s < 20, 3.5, 3.5 + 1e-3 * u**2 - 1e-3 / 30 * u**3)


def _rounded(s, exact, corners, length):
    """``exact`` (s -> the XML's lane centre) with its corners at the stations ``corners`` rounded as
    ``lane_steps.CornerBlend`` documents: a slope step K (one-sided differences of ``exact``, 1e-7 m) is removed by
    -(K / 2) w phi((s - at) / w), phi(x) = |x| (1 - |x|)^2, w = max(5, 2 |K| / 3e-3) within the room to the road's
    ends and 13.5 x 0.4 / |K|."""
    h = 1e-7
    out = exact(s)
    for at in corners:
        k = float((exact(np.array([at + 2 * h])) - exact(np.array([at + h])))[0] / h)
        k -= float((exact(np.array([at - h])) - exact(np.array([at - 2 * h])))[0] / h)
        w = min(max(5.0, 2.0 * abs(k) / 3e-3), at, length - at, 13.5 * 0.4 / abs(k))
        x = np.abs(s - at) / w
        out = out + np.where(x < 1.0, -0.5 * k * w * x * (1.0 - x) ** 2, 0.0)
    return out


def test_lane_centre_of_varying_lanes(tmp_path):
    path = tmp_path / 'lanes.xodr'
    path.write_text(LANES_XODR)
    s = np.linspace(0.0, 79.9, 200)
    sec0 = s < 50
    w1 = 3.0 + 0.02 * s
    # lane -1 in section 0 is followed into section 1 as lane -2 (link successor); there a new lane -1
    # opens with width 0.1 (s - 50); the followed lane's width is 4 m. The centre turns at s = 30 (the laneOffset
    # stops rising: -0.01 rad) and at s = 50 (the opening lane pushes it aside at 0.1: -0.09 rad): rounded there
    road = load_road(path, {'road_id': 'A', 'lane': '-1'})

    def centre(s):
        return np.where(s < 50, _offset(s) - 0.5 * (3.0 + 0.02 * s), _offset(s) - 0.1 * (s - 50.0) - 2.0)

    # 1e-9 m: cubics evaluated in double precision; the corners' turns are measured by differences of 1e-7 m
    np.testing.assert_allclose(road.lane_center_y(s), _rounded(s, centre, (30.0, 50.0), 80.0), atol=1e-9)
    np.testing.assert_allclose(road.lane_width_at(s), np.where(sec0, w1, 4.0), atol=1e-12)
    assert sum('the followed lane centre turns by' in w for w in road.warnings) == 2
    # lane -2 -> -3 (sidewalk) follows the widths of both inner lanes
    road2 = load_road(path, {'road_id': 'A', 'lane': '-2'})

    def centre2(s):
        return np.where(
            s < 50, _offset(s) - (3.0 + 0.02 * s) - 0.5 * _w2_first(s), _offset(s) - 0.1 * (s - 50.0) - 4.0 - 1.75
        )

    np.testing.assert_allclose(road2.lane_center_y(s), _rounded(s, centre2, (30.0, 50.0), 80.0), atol=1e-9)
    yr, yl = road2.lane_edges(s)
    np.testing.assert_allclose(yl - yr, np.where(sec0, _w2_first(s), 3.5), atol=1e-12)
    # half width: the followed lane is the outermost one, so its border (right side at s = 80:
    # 0.8 - (3 + 4 + 3.5)) and no margin beyond the road (2e-6: the importer's 1e-6 m rounding guard)
    assert road2.half_width == pytest.approx(abs(0.8 - (0.1 * 30 + 4.0 + 3.5)), abs=2e-6)
    assert road.lane_width == pytest.approx(3.0)  # minimum width of the lane, conservative


def test_lane_width_jump_is_refused(tmp_path):
    bad = LANES_XODR.replace('<width sOffset="0" a="4.0" b="0" c="0" d="0"/>', '<width sOffset="0" a="2.0"/>')
    path = tmp_path / 'jump.xodr'
    path.write_text(bad)
    with pytest.raises(RoadError, match=r'road A / lanes / laneSection\[1\]: the centre of lane -2 \(lane -1 of the'):
        load_road(path, {'road_id': 'A', 'lane': '-1'})


# ------------------------------------------------------------------------------------------------ routes
def _route_roads():
    r1 = xodr.create_road([xodr.Line(50)], id=1, left_lanes=1, right_lanes=1, lane_width=3.5)
    r2 = xodr.create_road([xodr.Arc(0.02, length=40)], id=2, left_lanes=1, right_lanes=1, lane_width=3.5)
    r1.add_successor(xodr.ElementType.road, 2, xodr.ContactPoint.start)
    r2.add_predecessor(xodr.ElementType.road, 1, xodr.ContactPoint.end)
    r1.add_elevation(0, 0.0, 0.04, 0.0, 0.0)
    r2.add_elevation(0, 2.0, 0.04, -5e-4, 0.0)
    return r1, r2


def test_route_of_two_roads(tmp_path):
    path = _write(tmp_path, list(_route_roads()))
    road = load_road(path, {'road_id': '1,2', 'lane': -1.0})
    assert road.s_max == pytest.approx(90.0)
    s = np.array([10.0, 50.0, 70.0, 90.0])
    x = road.position(s, np.zeros(4))
    u = s - 50.0
    np.testing.assert_allclose(x[:, 0], np.where(s <= 50, s, 50 + np.sin(0.02 * u) / 0.02), atol=POS_TOL)
    np.testing.assert_allclose(x[:, 2], np.where(s <= 50, 0.04 * s, 2.0 + 0.04 * u - 5e-4 * u**2), atol=POS_TOL)
    np.testing.assert_allclose(road.lane_center_y(s), -1.75, atol=1e-12)
    assert load_road(path, road_id=['1', '2']).s_max == road.s_max
    # road 1 does not start where road 2 ends, but road 2 starts where road 1 ends: the error says so
    gap = r'road 1 lane -1 does not continue road 2 lane -1: the lane centres are [0-9.]+ m apart .* both the other'
    with pytest.raises(RoadError, match=gap):
        load_road(path, road_id='2,1')


# ------------------------------------------------------------------------------------------------ envelope
VEHICLE = VehicleParams()


def _envelope(road, surface=None):
    s = np.arange(road.s_min, road.s_max, 1.0)
    coeffs = stage_coefficients(surface or road, VEHICLE, s, road.lane_center_y(s))
    return steady_state_limit(coeffs)[0]


def _tool_road_like(builtin: Road, rid: int):
    """The built-in road written with the tool: same plan view and profiles, lane -1 centred on the
    reference line by a laneOffset of half its width (the built-ins drive on the reference line)."""
    items = builtin.definition['planView']
    geoms = []
    for it in items:
        if it['type'] == 'line':
            geoms.append(xodr.Line(it['length']))
        elif it['type'] == 'arc':
            geoms.append(xodr.Arc(it['curvature'], length=it['length']))
        else:
            geoms.append(xodr.Spiral(it['curvStart'], it['curvEnd'], length=it['length']))
    w = builtin.lane_width
    r = xodr.create_road(geoms, id=rid, left_lanes=1, right_lanes=1, lane_width=w)
    r.lanes.add_laneoffset(xodr.LaneOffset(0, 0.5 * w))
    for rec in builtin.definition['elevationProfile']:
        r.add_elevation(rec['s'], rec['a'], rec.get('b', 0), rec.get('c', 0), rec.get('d', 0))
    for rec in builtin.definition['lateralProfile'].get('superelevation', []):
        r.add_superelevation(rec['s'], rec['a'], rec.get('b', 0), rec.get('c', 0), rec.get('d', 0))
    return r


def test_crest_and_off_camber_envelope_equals_builtin(tmp_path):
    """Steady-state speed limit along the lane: imported file == built-in crest / off-camber U-turn.

    Tolerance 1e-6 m/s: both roads are the same closed-form surface (only float round trips through the
    XML differ, ~1e-12 m), while the effect tested is large: the off-camber U-turn's limit differs from the
    planar road's by far more (asserted) and the crest limit is below the cap.
    """
    crest = load_road('crest')
    uturn = load_road('uturn', {'cross_slope': -0.25, 'radius': 30.0})
    r1, r2 = _tool_road_like(crest, 1), _tool_road_like(uturn, 2)
    r1.add_successor(xodr.ElementType.road, 2, xodr.ContactPoint.start)  # one network: the tool places road 2
    r2.add_predecessor(xodr.ElementType.road, 1, xodr.ContactPoint.end)
    path = _write(tmp_path, [r1, r2])
    for rid, builtin in (('1', crest), ('2', uturn)):
        imported = load_road(path, {'road_id': rid, 'lane': '-1', 'half_width': builtin.half_width})
        np.testing.assert_allclose(imported.lane_center_y(np.array([0.0, 50.0])), 0.0, atol=1e-12)
        v_imp, v_ref = _envelope(imported), _envelope(builtin)
        np.testing.assert_allclose(v_imp, v_ref, rtol=0, atol=1e-6)
        assert v_ref.min() < 50.0  # a binding limit somewhere (the comparison is not against the cap)
        planar = _envelope(imported, select_surface(imported, 'planar'))
        assert np.max(np.abs(planar - v_imp)) > 0.5  # nonplanar geometry matters on both roads [m/s]


# ------------------------------------------------------------------------------------------------ errors
def _base(geom='<line/>', lateral='', lanes_extra='', road_extra='', rid='7'):
    return f"""<?xml version="1.0"?>
<OpenDRIVE><header revMajor="1" revMinor="6"/>
  <road id="{rid}" junction="-1" length="20">
    <planView>
      <geometry s="0" x="0" y="0" hdg="0" length="10"><line/></geometry>
      <geometry s="10" x="10" y="0" hdg="0" length="10">{geom}</geometry>
    </planView>
    {lateral}{road_extra}
    <lanes><laneSection s="0"{lanes_extra}>
      <center><lane id="0" type="none"/></center>
      <right><lane id="-1" type="driving"><width sOffset="0" a="3.5"/></lane></right>
    </laneSection></lanes>
  </road>
  <junction id="9"><connection id="0" incomingRoad="7" connectingRoad="7" contactPoint="start"/></junction>
</OpenDRIVE>
"""


ERRORS = [
    (
        {'geom': '<clothoidSpline/>'},
        {},
        r'road 7 / planView / geometry\[1\]: <clothoidSpline> geometry is not supported',
    ),
    ({'geom': '<arc/>'}, {}, r'road 7 / planView / geometry\[1\] / arc\.curvature: missing required attribute'),
    ({'geom': '<arc curvature="abc"/>'}, {}, r'geometry\[1\] / arc\.curvature: expected a number'),
    (
        {'lateral': '<lateralProfile><crossfall side="both" s="0" a="0.02"/></lateralProfile>'},
        {},
        r'road 7 / lateralProfile / crossfall\[0\]: <crossfall> is not supported',
    ),
    (
        {'lateral': '<lateralProfile><shape s="0" t="-3" a="0.1"/><shape s="5" t="-3" a="0.1"/></lateralProfile>'},
        {},
        r'road 7 / lateralProfile / shape\[1\]: shape records at s = 0 and s = 5: a cross-section shape varying',
    ),
    (
        {'lateral': '<lateralProfile><shape s="5" t="-3" a="0.1"/></lateralProfile>'},
        {},
        r'road 7 / lateralProfile / shape\[0\]: the shape section starts at s = 5, not at the road start',
    ),
    ({'road_extra': '<surface><CRG file="x.crg"/></surface>'}, {}, r'road 7 / surface / CRG\[0\]: .*not supported'),
    ({'lanes_extra': ' singleSide="true"'}, {}, r'road 7 / lanes / laneSection\[0\]\.singleSide'),
    ({}, {'road_id': '9'}, r'junction 9: a junction is not a road; choose one of its connecting roads \(7\)'),
    ({}, {'road_id': '8'}, r"road_id: no road '8' in the file \(ids: 7\)"),
    ({}, {'road_id': '7', 'lane': '2'}, r'road 7 / lanes / laneSection\[0\]: lane 2 not found \(lanes: -1\)'),
    ({}, {'lane': '1.5'}, r'lane: expected a nonzero integer lane id'),
    ({}, {'colour': 'red'}, r'road parameter colour: unknown for an OpenDRIVE file'),
]


@pytest.mark.parametrize(('xml', 'params', 'message'), ERRORS)
def test_unsupported_and_malformed_named(tmp_path, xml, params, message):
    path = tmp_path / 'bad.xodr'
    path.write_text(_base(**xml))
    with pytest.raises(RoadError, match=message):
        load_road(path, params)


def test_namespaced_file(tmp_path):
    """OpenDRIVE 1.8 files may declare a default XML namespace; elements are matched by local name."""
    path = tmp_path / 'ns.xodr'
    path.write_text(
        _base().replace('<OpenDRIVE>', '<OpenDRIVE xmlns="http://code.asam.net/simulation/standard/opendrive_schema">')
    )
    road = load_road(path, {'road_id': '7'})
    assert road.s_max == pytest.approx(20.0) and road.lane_center_y(1.0) == pytest.approx(-1.75)


def test_file_errors(tmp_path):
    with pytest.raises(RoadError, match=r'cannot read OpenDRIVE file'):
        load_road(tmp_path / 'missing.xodr')
    bad = tmp_path / 'broken.xodr'
    bad.write_text('<OpenDRIVE><road id="1">\n<planView></road></OpenDRIVE>')
    # the parser's reason is kept (expat: 'mismatched tag')
    with pytest.raises(RoadError, match=r'broken\.xodr: bad XML at line 2, column \d+: mismatched tag'):
        load_road(bad)
    other = tmp_path / 'other.xodr'
    other.write_text('<svg/>')
    with pytest.raises(RoadError, match=r'not an OpenDRIVE file \(root element <svg>\)'):
        load_road(other)
    with pytest.raises(RoadError, match=r'road_id / lane: apply to OpenDRIVE \(\.xodr\) files only'):
        load_road('uturn', road_id='1')


def test_two_roads_need_an_id(tmp_path):
    path = _write(tmp_path, list(_route_roads()))
    assert xodr_road_ids(path) == ['1', '2']
    with pytest.raises(RoadError, match=r'road_id: the file has 2 roads, choose one \(ids: 1, 2\)'):
        xodr_definition(path)


def test_road_from_args(line_arc):
    path, _ = line_arc
    a = road_from_args(str(path), '', '')  # ROS string parameters default to ''
    b = road_from_args(str(path), 1.0, -1)
    assert a.name == b.name == 'map_road1_lane-1'
    assert road_from_args('straight', None, None, ['length=20']).s_max == 20.0


def test_geometry_of_imported_surface_is_consistent(line_arc):
    """The surface geometry of the imported banked road: normal tilted by the bank angle (closed form)."""
    path, _ = line_arc
    road = load_road(path)
    s = np.array([5.0, 45.0])
    g = geometry(road.partials(s, np.zeros(2)))
    # on the reference line the normal is b(s) tilted by the slope: its lateral component is -sin(phi)
    hdg = road.heading(s)
    left = np.stack([-np.sin(hdg), np.cos(hdg), np.zeros(2)], -1)
    lat = np.einsum('ij,ij->i', g.normal, left)
    slope = np.arctan(ELEV[1] + 2 * ELEV[2] * s + 3 * ELEV[3] * s**2)
    phi = _poly(SUPER, s)
    # normal = (x_s x x_y)/|.|: lateral component -sin(phi) cos(slope) / |.|; compare the angle (1e-6 rad)
    n_exp = -np.sin(phi) * np.cos(slope) / np.sqrt(1 - (np.sin(phi) * np.sin(slope)) ** 2)
    np.testing.assert_allclose(lat, n_exp, atol=1e-6)


# ------------------------------------------------------------------------------------------------ CLI
def test_cli_check_and_show(tmp_path, capsys):
    path = _write(tmp_path, list(_route_roads()))
    assert road_cli(['check', str(path)]) == 0
    out = capsys.readouterr().out
    assert 'OK' in out and 'road 1' in out and 'road 2' in out
    assert road_cli(['check', str(path), '--road-id', '1,2', '--lane', '1']) == 0
    assert 'map_road1-2_lane1' in capsys.readouterr().out
    assert road_cli(['check', str(path), '--lane', '5']) == 1
    err = capsys.readouterr().err
    assert 'lane 5 not found' in err and 'Traceback' not in err
    png = tmp_path / 'r.png'
    assert road_cli(['show', str(path), '--road-id', '1,2', '--lane', '-1', '--png', str(png)]) == 0
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


# ------------------------------------------------------------------------------------------------ YAML keys
_PLAN = [{'type': 'line', 'length': 20.0}]


@pytest.mark.parametrize(
    ('extra', 'message'),
    [
        ({'lane_center_profile': [{'s': 0, 'a': -1.0}]}, r'lane_center_profile and lane_width_profile go together'),
        (
            {'lane_offset': 0.5, 'lane_center_profile': [{'s': 0, 'a': 0}], 'lane_width_profile': [{'s': 0, 'a': 3}]},
            r'lane_offset: give either lane_offset/lane_width or lane_center_profile/lane_width_profile',
        ),
        (
            {'lane_center_profile': [{'s': 0, 'a': 0}], 'lane_width_profile': [{'s': 0, 'a': 3, 'b': -0.2}]},
            r'lane_width_profile: lane width -1 m < 0 at s = 20',
        ),
        (
            {'lane_center_profile': [{'s': 0, 'a': 0, 'b': 0.3}], 'lane_width_profile': [{'s': 0, 'a': 3}]},
            r'lane_center_profile: the lane reaches \|y\| = 7\.5 m > half_width 6',
        ),
    ],
)
def test_lane_profile_keys_validated(extra, message):
    with pytest.raises(RoadError, match=message):
        Road.from_mapping({'planView': _PLAN, **extra})
