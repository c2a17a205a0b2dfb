"""s along poly3 / paramPoly3 is the arc length of the curve (nonplanar_safety.road.planview, issue 14 item 4).

The expected values are computed independently of the plan view: the arc length by scipy ``quad`` on the
cubic's |r'(p)|, its inversion by ``brentq``, and positions, headings and curvatures from the cubic's closed
forms at that parameter. Tolerances: quad (epsrel 1e-13) and brentq (xtol 1e-14) leave ~1e-12 m; the plan
view's Newton stops at 1e-13 x length (~1e-11 m); 1e-9 m / 1e-9 rad is two orders above both and a linear
s-to-p mapping misses by >= 1e-3 m on these curves. Finite differences (h = 1e-4 m): truncation
h^2 |f'''| / 6 < 1e-9, rounding 1e-16 |f| / h < 1e-10; tolerance 1e-7.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.optimize import brentq

from nonplanar_safety.road import RoadError, load_road
from nonplanar_safety.road.planview import PlanElement, PlanView

POS_TOL = 1e-9
ANG_TOL = 1e-9
FD_H = 1e-4
FD_TOL = 1e-7
MAPS = Path(__file__).resolve().parents[1] / 'data' / 'maps'

# aU..dV. ARC: a curve written with pRange arcLength and length 30 m whose true arc length over p in [0, 30]
# is 30.7885 m (the length disagrees with the curve, 100 x more than on the public maps); NORM: normalized
# p in [0, 1], |r'| varies by 24 %;
# POLY3: v = 0.1 u + 0.004 u^2 - 1e-4 u^3.
ARC = (0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.01, -1e-4)
NORM = (0.0, 30.0, 2.0, -1.0, 0.0, 0.0, 6.0, -2.0)
POLY3 = (0.0, 1.0, 0.0, 0.0, 0.0, 0.1, 0.004, -1e-4)
X0, Y0, H0, S0 = 1.0, -2.0, 0.3, 5.0


def _speed(c, p):
    return math.hypot(c[1] + p * (2 * c[2] + 3 * c[3] * p), c[5] + p * (2 * c[6] + 3 * c[7] * p))


def _arc(c, p0, p1):
    return quad(lambda q: _speed(c, q), p0, p1, epsabs=1e-13, epsrel=1e-13, limit=200)[0]


def _reference(c, p_end, length, ds):
    """(x, y, heading, curvature d psi/ds) at local stations ``ds``: s - s0 = a(p) length / A (quad, brentq)."""
    total = _arc(c, 0.0, p_end)
    out = []
    for d in ds:
        # bracket a little beyond p_end: at d = length the root is p_end itself
        p = brentq(lambda q, d=d: _arc(c, 0.0, q) * length / total - d, 0.0, 1.001 * p_end, xtol=1e-14, rtol=1e-15)
        u = c[0] + p * (c[1] + p * (c[2] + p * c[3]))
        v = c[4] + p * (c[5] + p * (c[6] + p * c[7]))
        u1, v1 = c[1] + p * (2 * c[2] + 3 * c[3] * p), c[5] + p * (2 * c[6] + 3 * c[7] * p)
        u2, v2 = 2 * c[2] + 6 * c[3] * p, 2 * c[6] + 6 * c[7] * p
        geometric = (u1 * v2 - v1 * u2) / math.hypot(u1, v1) ** 3
        x = X0 + u * math.cos(H0) - v * math.sin(H0)
        y = Y0 + u * math.sin(H0) + v * math.cos(H0)
        out.append((x, y, H0 + math.atan2(v1, u1), geometric * total / length))
    return np.array(out).T


def _poly3_u_end(c, length):
    return brentq(lambda u: _arc(c, 0.0, u) - length, 0.0, length, xtol=1e-14, rtol=1e-15)  # |r'| >= 1


CASES = {
    'paramPoly3_arcLength': ('paramPoly3', ARC, 30.0, 30.0),
    'paramPoly3_normalized': ('paramPoly3', NORM, 31.0, 1.0),
    'poly3': ('poly3', POLY3, 25.0, None),  # p_end = u_end (arc length 25 m exactly)
}


def _case(name):
    kind, c, length, p_end = CASES[name]
    if p_end is None:
        p_end = _poly3_u_end(c, length)
    return PlanElement(kind, S0, length, X0, Y0, H0, 0.0, 0.0, c, p_end / length), c, p_end


@pytest.mark.parametrize('name', list(CASES))
def test_position_heading_curvature_at_the_arc_length(name):
    """x, y, heading and curvature at s are the curve's at the p whose (scaled) arc length is s - s0."""
    e, c, p_end = _case(name)
    ds = np.array([0.0, 0.37, 4.0, 11.5, 17.25, 23.9, e.length])
    ref = _reference(c, p_end, e.length, ds)
    got = PlanView([e]).evaluate(S0 + ds)
    np.testing.assert_allclose(got.x, ref[0], rtol=0, atol=POS_TOL)
    np.testing.assert_allclose(got.y, ref[1], rtol=0, atol=POS_TOL)
    np.testing.assert_allclose(got.heading, ref[2], rtol=0, atol=ANG_TOL)
    np.testing.assert_allclose(got.curvature, ref[3], rtol=0, atol=1e-9)
    # a linear s -> p mapping would be off here by millimetres or more: the check has teeth
    p_lin = ds * p_end / e.length
    x_lin = X0 + (c[1] * p_lin + c[2] * p_lin**2 + c[3] * p_lin**3) * math.cos(H0)
    x_lin -= (c[5] * p_lin + c[6] * p_lin**2 + c[7] * p_lin**3) * math.sin(H0)
    assert np.max(np.hypot(x_lin - ref[0], 0.0)) > 1e-3


@pytest.mark.parametrize('name', list(CASES))
def test_plan_speed_is_constant_and_the_derivatives_are_those_in_s(name):
    """sigma = |d(x, y)/ds| = A / length (1 where the map is consistent), d sigma/ds = 0; heading,
    curvature and curvature rate are the s-derivatives (central differences, h = 1e-4 m, tol 1e-7)."""
    e, c, p_end = _case(name)
    kappa = _arc(c, 0.0, p_end) / e.length
    pv = PlanView([e])
    s = S0 + np.linspace(0.01, e.length - 0.01, 23)
    m, mid, p = pv.evaluate(s - FD_H), pv.evaluate(s), pv.evaluate(s + FD_H)
    fd = lambda a, b: (b - a) / (2 * FD_H)  # noqa: E731
    tol = {'rtol': 0, 'atol': FD_TOL}
    np.testing.assert_allclose(mid.speed, kappa, rtol=0, atol=1e-12)
    np.testing.assert_allclose(mid.speed_rate, 0.0, rtol=0, atol=0)
    np.testing.assert_allclose(np.hypot(fd(m.x, p.x), fd(m.y, p.y)), kappa, **tol)
    np.testing.assert_allclose(fd(m.x, p.x), mid.speed * np.cos(mid.heading), **tol)
    np.testing.assert_allclose(fd(m.y, p.y), mid.speed * np.sin(mid.heading), **tol)
    np.testing.assert_allclose(fd(m.heading, p.heading), mid.curvature, **tol)
    np.testing.assert_allclose(fd(m.curvature, p.curvature), mid.curvature_rate, **tol)
    assert np.ptp(mid.curvature) > 1e-3  # the curvature really varies (the rate is not trivially 0)


def test_a_consistent_length_gives_unit_speed():
    """A normalized paramPoly3 whose length attribute is its true arc length: sigma = 1 to 1e-12."""
    length = _arc(NORM, 0.0, 1.0)
    e = PlanElement('paramPoly3', 0.0, length, 0.0, 0.0, 0.0, 0.0, 0.0, NORM, 1.0 / length)
    smp = PlanView([e]).evaluate(np.linspace(0.0, length, 41))
    np.testing.assert_allclose(smp.speed, 1.0, rtol=0, atol=1e-12)
    assert abs(e.arc_table().kappa - 1.0) < 1e-13


def test_a_length_that_disagrees_with_the_curve_keeps_the_ends_and_scales_s():
    """ARC's map length (30 m) is 0.79 m shorter than its curve: the element still ends at r(p_end) at
    s0 + length (so the next element starts where the map says), and s is the arc length scaled by
    length / A (mid-curve: half the arc length at s0 + length / 2)."""
    e, c, p_end = _case('paramPoly3_arcLength')
    total = _arc(c, 0.0, p_end)
    assert total - e.length == pytest.approx(0.7885, abs=1e-4)  # the disagreement is real
    tab = e.arc_table()
    assert tab.curve_length == pytest.approx(total, abs=1e-10)
    assert tab.kappa == pytest.approx(total / e.length, abs=1e-13)
    x_end = X0 + (c[1] * p_end + c[2] * p_end**2 + c[3] * p_end**3) * math.cos(H0)
    x_end -= (c[5] * p_end + c[6] * p_end**2 + c[7] * p_end**3) * math.sin(H0)
    assert e.end_pose()[0] == pytest.approx(x_end, abs=POS_TOL)
    p_half = brentq(lambda q: _arc(c, 0.0, q) - 0.5 * total, 0.0, p_end, xtol=1e-14)
    x_half = X0 + (c[1] * p_half + c[2] * p_half**2 + c[3] * p_half**3) * math.cos(H0)
    x_half -= (c[5] * p_half + c[6] * p_half**2 + c[7] * p_half**3) * math.sin(H0)
    assert PlanView([e]).evaluate(np.array([S0 + 0.5 * e.length])).x[0] == pytest.approx(x_half, abs=POS_TOL)


def test_repeated_and_unsorted_stations_and_a_chain_of_elements():
    """A surface grid repeats each station once per lateral offset, in any order, across elements: the
    values are those of each station evaluated alone (bit for bit), and the chain is continuous."""
    a, _, _ = _case('paramPoly3_normalized')
    a = PlanElement('paramPoly3', 0.0, a.length, X0, Y0, H0, 0.0, 0.0, a.coeffs, a.p_scale)
    x1, y1, h1 = a.end_pose()
    line = PlanElement('line', a.length, 10.0, x1, y1, h1, 0.0, 0.0)
    e2 = PlanElement('paramPoly3', a.length + 10.0, 30.0, *line.end_pose(), 0.0, 0.0, ARC, 1.0)
    pv = PlanView([a, line, e2])
    rng = np.random.default_rng(3)
    s = np.repeat(rng.uniform(0.0, pv.s_end, 40), 5)
    rng.shuffle(s)
    grid = pv.evaluate(s)
    for k in (0, 7, 123):
        one = pv.evaluate(s[k : k + 1])
        for name in ('x', 'y', 'heading', 'curvature', 'curvature_rate', 'speed'):
            assert np.atleast_1d(getattr(one, name))[0] == np.atleast_1d(getattr(grid, name))[k], name
    joints = np.array([a.length, a.length + 10.0])
    left, right = pv.evaluate(joints - 1e-9), pv.evaluate(joints)
    np.testing.assert_allclose(left.x, right.x, atol=1e-8)
    np.testing.assert_allclose(left.y, right.y, atol=1e-8)
    np.testing.assert_allclose(left.heading, right.heading, atol=1e-8)


def test_beyond_the_ends_the_curve_continues_smoothly():
    """Outside [s0, s0 + length] the cubic continues, still parameterised by its arc length (sigma = kappa)."""
    e, c, p_end = _case('paramPoly3_normalized')
    pv = PlanView([e])
    s = np.array([S0 - 0.5, S0 + e.length + 0.5])
    kappa = e.arc_table().kappa
    got = pv.evaluate(s)
    # arc length from the ends (quad) matches the distance beyond them
    for k, (p0, sign) in enumerate(((0.0, -1.0), (p_end, 1.0))):
        p = brentq(lambda q, p0=p0, sign=sign: _arc(c, p0, q) / kappa - sign * 0.5, p0 - 0.1, p0 + 0.1, xtol=1e-14)
        u = c[1] * p + c[2] * p**2 + c[3] * p**3
        v = c[5] * p + c[6] * p**2 + c[7] * p**3
        assert got.x[k] == pytest.approx(X0 + u * math.cos(H0) - v * math.sin(H0), abs=POS_TOL)
        assert got.y[k] == pytest.approx(Y0 + u * math.sin(H0) + v * math.cos(H0), abs=POS_TOL)


def test_a_curve_with_a_cusp_is_refused_by_name():
    """r'(p) = (0.3 - p) (1, 0.5) vanishes at p = 0.3 (the curve stops and turns back; |r'| has a kink there,
    off every panel edge): the arc-length table does not converge and the element is refused with a RoadError
    naming it, not with a hang or NaN."""
    cusp = (0.0, 0.3, -0.5, 0.0, 0.0, 0.15, -0.25, 0.0)
    e = PlanElement('paramPoly3', 12.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, cusp, 1.0)
    with pytest.raises(RoadError, match=r'paramPoly3 at s = 12 m: the arc length does not converge .* cusp'):
        e.arc_table()
    with pytest.raises(RoadError, match=r'paramPoly3 at s = 12 m'):
        PlanView([e])


@pytest.mark.parametrize(
    ('coeffs', 'message'),
    [
        ((0.0, math.nan, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0), 'must be finite'),
        ((0.0,) * 8, 'the curve has no finite length'),
        ((0.0, 1e307, 1e307, 1e307, 0.0, 1e307, 0.0, 0.0), 'the curve has no finite length'),
    ],
    ids=['nan', 'zero', 'overflow'],
)
def test_a_curve_without_a_finite_length_is_refused_by_name(coeffs, message):
    e = PlanElement('poly3', 3.0, 10.0, 0.0, 0.0, 0.0, 0.0, 0.0, coeffs, 1.0)
    with pytest.raises(RoadError, match=rf'poly3 at s = 3 m: .*{message}'):
        e.arc_table()


# ------------------------------------------------------------------------------------------------ public map
def _at(c, x0, y0, h0, q):
    u = c[0] + q * (c[1] + q * (c[2] + q * c[3]))
    v = c[4] + q * (c[5] + q * (c[6] + q * c[7]))
    u1, v1 = c[1] + q * (2 * c[2] + 3 * c[3] * q), c[5] + q * (2 * c[6] + 3 * c[7] * q)
    return x0 + u * math.cos(h0) - v * math.sin(h0), y0 + u * math.sin(h0) + v * math.cos(h0), h0 + math.atan2(v1, u1)


def _xml_reference_line(path: Path, road_id: str, ds_step: float):
    """Stations and (x, y, heading) of a road's reference line evaluated from the XML alone (quad + brentq,
    s scaled per geometry record as in the module docstring; each record from its own x, y, hdg), the
    largest shift to a linear s -> p mapping [m], and the largest gap between a record's end and the next
    record's start (x, y) [m]."""
    road = next(r for r in ET.parse(path).getroot().iter('road') if r.get('id') == road_id)
    stations, rows, shift, gap, end = [], [], 0.0, 0.0, None
    for g in road.find('planView'):
        kid = g[0]
        if kid.tag not in ('paramPoly3', 'line'):
            raise AssertionError(f'expected only paramPoly3 and line records, got {kid.tag}')
        if kid.tag == 'line':  # u = p, v = 0 with p = s - s0 (exact)
            kid = ET.Element('paramPoly3', bU='1', pRange='arcLength')
        c = tuple(float(kid.get(k, 0.0)) for k in ('aU', 'bU', 'cU', 'dU', 'aV', 'bV', 'cV', 'dV'))
        s0, x0, y0, h0, length = (float(g.get(k)) for k in ('s', 'x', 'y', 'hdg', 'length'))
        p_end = length if kid.get('pRange') == 'arcLength' else 1.0
        total = _arc(c, 0.0, p_end)
        if end is not None:
            gap = max(gap, math.dist(end, (x0, y0)))
        end = _at(c, x0, y0, h0, p_end)[:2]
        for d in np.arange(0.0, length, ds_step):
            p = brentq(lambda q, c=c, d=d, k=length / total: _arc(c, 0.0, q) * k - d, 0.0, p_end, xtol=1e-14)
            here, linear = _at(c, x0, y0, h0, p), _at(c, x0, y0, h0, d * p_end / length)
            stations.append(s0 + d)
            rows.append(here)
            shift = max(shift, math.dist(here[:2], linear[:2]))
    return np.array(stations), np.array(rows).T, shift, gap


def test_e6mini_reference_line_matches_an_independent_evaluation_of_the_xml():
    """esmini's e6mini (road 0: 16 arcLength paramPoly3 records, elevation): the imported reference line
    matches the XML evaluated independently to 1e-9 m / 1e-9 rad at stations every 25 m; the old linear
    s -> p mapping put points (and with them the elevation profile) up to 1.7 mm away.

    The map's records do not chain exactly: a record's end and the next record's x, y differ by up to
    7.7e-9 m (asserted below 1e-8 m), and an importer may start each record from either; so positions are
    compared to 3e-8 m (the gaps summed over 16 records would reach 1e-7 only if all had the same sign),
    still 5 orders below the old mapping's error."""
    path = MAPS / 'xodr__e6mini.xodr'
    s, ref, shift, gap = _xml_reference_line(path, '0', 25.0)
    assert gap < 1e-8
    road = load_road(path, road_id='0', lane='-1')
    pos = road.position(s, np.zeros_like(s))
    np.testing.assert_allclose(pos[:, 0], ref[0], rtol=0, atol=3e-8)
    np.testing.assert_allclose(pos[:, 1], ref[1], rtol=0, atol=3e-8)
    np.testing.assert_allclose(road.heading(s), ref[2], rtol=0, atol=ANG_TOL)
    assert 1e-3 < shift < 3e-3  # the old mapping's error on this road (measured 1.68 mm)
