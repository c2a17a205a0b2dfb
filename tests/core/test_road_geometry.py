"""Fundamental forms, normal and J of the roads against closed forms, and physical checks of the built-ins.

Tolerances: the closed forms are exact for these roads, so only floating-point rounding remains
(~1e-15 relative on O(1..200) m coordinates); 1e-9 (or 1e-12 on O(1) quantities) leaves a wide margin
while a wrong sign or factor fails by >= 1e-3.
"""

import math

import numpy as np
import pytest
from scipy.integrate import quad

from nonplanar_safety.road import BUILTIN_ROADS, Road, geometry, load_road


def _arc_range(road: Road):
    """(s0, s1) of the (first) arc element."""
    arc = next(e for e in road.plan.elements if e.kind == 'arc')
    return arc.s0, arc.s0 + arc.length


def test_plane_straight_road():
    road = load_road('straight', {'length': 50})
    s, y = np.linspace(0, 50, 7), np.linspace(-6, 6, 7)
    g = road.geometry(s, y)
    np.testing.assert_allclose(g.first_form, np.broadcast_to(np.eye(2), (7, 2, 2)), atol=1e-12)
    np.testing.assert_allclose(g.second_form, 0.0, atol=1e-12)
    np.testing.assert_allclose(g.normal, np.broadcast_to([0, 0, 1.0], (7, 3)), atol=1e-12)
    th = np.linspace(-3, 3, 7)
    c, sn = np.cos(th), np.sin(th)
    np.testing.assert_allclose(g.J(th), np.stack([np.stack([c, -sn], -1), np.stack([sn, c], -1)], -2), atol=1e-12)


@pytest.mark.parametrize('angle', [90.0, -60.0])
def test_flat_turn_cylinder_forms(angle):
    road = load_road('flat_turn', {'radius': 40, 'angle_deg': angle})
    s0, s1 = _arc_range(road)
    k = math.copysign(1 / 40, angle)
    S, Y = np.meshgrid(np.linspace(s0 + 0.1, s1 - 0.1, 5), np.linspace(-5, 5, 5), indexing='ij')
    g = road.geometry(S, Y)
    # flat ground: II = 0; I = diag((1 - k y)^2, 1); the direction of x_s turns at rate k per unit s
    np.testing.assert_allclose(g.second_form, 0.0, atol=1e-12)
    np.testing.assert_allclose(g.first_form[..., 0, 0], (1 - k * Y) ** 2, rtol=1e-12)
    np.testing.assert_allclose(g.first_form[..., 0, 1], 0.0, atol=1e-12)
    np.testing.assert_allclose(g.first_form[..., 1, 1], 1.0, rtol=1e-12)
    np.testing.assert_allclose(g.heading_rate_s, k, rtol=1e-9)
    np.testing.assert_allclose(road.curvature(S), k, rtol=1e-12)


@pytest.mark.parametrize(('angle', 'cross_slope'), [(90.0, 0.2), (90.0, -0.3), (-75.0, 0.15)])
def test_banked_turn_cone_forms(angle, cross_slope):
    """On the arc with constant bank phi, x = c + y (cos phi l + sin phi z) is a cone:
    e_n = -sin phi l + cos phi z, I = diag((1 - y k cos phi)^2, 1), II_ss = -k sin phi (1 - y k cos phi)."""
    road = load_road('banked_turn', {'angle_deg': angle, 'cross_slope': cross_slope, 'radius': 45})
    s0, s1 = _arc_range(road)
    k = math.copysign(1 / 45, angle)
    phi = -math.copysign(1.0, angle) * math.atan(cross_slope)
    S, Y = np.meshgrid(np.linspace(s0 + 0.1, s1 - 0.1, 5), np.linspace(-5, 5, 5), indexing='ij')
    g = road.geometry(S, Y)
    w = 1 - Y * k * math.cos(phi)
    np.testing.assert_allclose(g.first_form[..., 0, 0], w**2, rtol=1e-12)
    np.testing.assert_allclose(g.first_form[..., 0, 1], 0.0, atol=1e-12)
    np.testing.assert_allclose(g.second_form[..., 0, 0], -k * math.sin(phi) * w, rtol=1e-9, atol=1e-14)
    np.testing.assert_allclose(g.second_form[..., 0, 1], 0.0, atol=1e-12)
    np.testing.assert_allclose(g.second_form[..., 1, 1], 0.0, atol=1e-12)
    psi = road.heading(S)
    l = np.stack([-np.sin(psi), np.cos(psi), 0 * psi], -1)
    n_exp = -math.sin(phi) * l + math.cos(phi) * np.array([0, 0, 1.0])
    np.testing.assert_allclose(g.normal, n_exp, atol=1e-12)
    # physics: on-camber (cross_slope > 0) tilts toward the centre of the turn, i.e. the inside edge is lower
    inside = math.copysign(5.0, angle)
    sm = 0.5 * (s0 + s1)
    z_in, z_out = road.position(sm, inside)[2], road.position(sm, -inside)[2]
    assert (z_in < z_out) == (cross_slope > 0)
    np.testing.assert_allclose(abs(z_out - z_in), 10 * math.sin(math.atan(abs(cross_slope))), rtol=1e-12)


def test_crest_cylinder_forms_and_apex():
    R, L = 120.0, 60.0
    road = load_road('crest', {'radius': R, 'length': L})
    S, Y = np.meshgrid(np.linspace(0, L, 7), np.linspace(-5, 5, 3), indexing='ij')
    g = road.geometry(S, Y)
    zp = (L / 2 - S) / R  # z' of the parabolic vertical curve
    np.testing.assert_allclose(g.first_form[..., 0, 0], 1 + zp**2, rtol=1e-12)
    np.testing.assert_allclose(g.first_form[..., 1, 1], 1.0, rtol=1e-12)
    np.testing.assert_allclose(g.second_form[..., 0, 0], -1 / (R * np.sqrt(1 + zp**2)), rtol=1e-12)
    np.testing.assert_allclose(g.second_form[..., 1, 1], 0.0, atol=1e-14)
    apex = road.geometry(L / 2, 0.0)
    np.testing.assert_allclose(apex.second_form[0, 0], -1 / R, rtol=1e-12)
    # vertical curvature at the apex II_ss / I_ss = -1/R, and the apex is the highest point
    np.testing.assert_allclose(apex.second_form[0, 0] / apex.first_form[0, 0], -1 / R, rtol=1e-12)
    z = road.elevation(np.linspace(0, L, 61))
    assert np.argmax(z) == 30


def test_sphere_like_crest_paraboloid():
    """Straight road, crest elevation z = -s^2/(2R) about s0 and crown h = -y^2/(2R): x = (s, y, f(s, y)) is a
    paraboloid with I = [[1+fs^2, fs fy], [fs fy, 1+fy^2]], II = diag(fss, fyy)/sqrt(1+fs^2+fy^2); at the apex
    II = -I/R like a sphere of radius R."""
    R, s0, hw = 80.0, 30.0, 6.0
    road = Road.from_mapping(
        {
            'half_width': hw,
            'planView': [{'type': 'line', 'length': 60}],
            'elevationProfile': [{'s': 0, 'a': 0, 'b': s0 / R, 'c': -0.5 / R}],
            'lateralProfile': {'shape': [{'t': -hw, 'a': -(hw**2) / (2 * R), 'b': hw / R, 'c': -0.5 / R}]},
        }
    )
    S, Y = np.meshgrid(np.linspace(1, 59, 9), np.linspace(-5.5, 5.5, 9), indexing='ij')
    g = road.geometry(S, Y)
    fs, fy = (s0 - S) / R, -Y / R
    I_exp = np.stack([np.stack([1 + fs**2, fs * fy], -1), np.stack([fs * fy, 1 + fy**2], -1)], -2)
    np.testing.assert_allclose(g.first_form, I_exp, rtol=1e-12, atol=1e-14)
    den = np.sqrt(1 + fs**2 + fy**2)
    II_exp = np.stack([np.stack([-1 / (R * den), 0 * S], -1), np.stack([0 * S, -1 / (R * den)], -1)], -2)
    np.testing.assert_allclose(g.second_form, II_exp, rtol=1e-12, atol=1e-14)
    apex = road.geometry(s0, 0.0)
    np.testing.assert_allclose(apex.second_form, -np.eye(2) / R, atol=1e-14)


@pytest.mark.parametrize('name', sorted(BUILTIN_ROADS))
def test_normal_up_and_J_consistent_with_body_frame(name):
    road = load_road(name)
    rng = np.random.default_rng(3)
    s = rng.uniform(road.s_min, road.s_max, 50)
    y = rng.uniform(-road.half_width, road.half_width, 50)
    th = rng.uniform(-np.pi, np.pi, 50)
    g = road.geometry(s, y)
    assert np.all(g.normal[:, 2] > 0.5), 'normal must point up'
    B = g.body_frame(th)
    e1, e2, e3 = B[..., 0], B[..., 1], B[..., 2]
    np.testing.assert_allclose(np.einsum('nij,nik->njk', B, B), np.broadcast_to(np.eye(3), (50, 3, 3)), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(B), 1.0, atol=1e-12)
    np.testing.assert_allclose(e3, g.normal, atol=1e-15)
    p = g.p
    d = lambda a, b: np.einsum('ni,ni->n', a, b)  # noqa: E731
    J_exp = np.stack([np.stack([d(p.xs, e1), d(p.xs, e2)], -1), np.stack([d(p.xy, e1), d(p.xy, e2)], -1)], -2)
    np.testing.assert_allclose(g.J(th), J_exp, atol=1e-12)
    # e1 lies in the tangent plane at angle theta_s from x_s
    np.testing.assert_allclose(d(e1, g.normal), 0.0, atol=1e-12)
    np.testing.assert_allclose(d(e1, g.es), np.cos(th), atol=1e-12)


def test_flat_turn_physics():
    road = load_road('flat_turn', {'radius': 30, 'angle_deg': 75, 'spiral_length': 12})
    s0, s1 = _arc_range(road)
    np.testing.assert_allclose(road.curvature(np.linspace(s0, s1 - 1e-9, 11)), 1 / 30, rtol=1e-12)
    # total heading change is angle_deg (clothoids included) and straights are straight
    np.testing.assert_allclose(road.heading(road.s_max) - road.heading(0.0), math.radians(75), rtol=1e-12)
    np.testing.assert_allclose(road.curvature([1.0, road.s_max - 1.0]), 0.0, atol=0)
    # clothoid: curvature linear from 0 to 1/R
    sp = road.plan.elements[1]
    assert sp.kind == 'spiral'
    np.testing.assert_allclose(road.curvature(sp.s0 + 0.25 * sp.length), 0.25 / 30, rtol=1e-12)


def test_spiral_position_matches_quadrature():
    """Fresnel closed form vs. numerical quadrature of (cos psi, sin psi), incl. a spiral through k = 0."""
    road = Road.from_mapping(
        {
            'planView': [
                {'type': 'line', 'length': 5, 'x': 3.0, 'y': -2.0, 'hdg': 0.4},
                {'type': 'spiral', 'length': 30, 'curvStart': 0.03, 'curvEnd': -0.05},
                {'type': 'spiral', 'length': 20, 'curvStart': -0.05, 'curvEnd': -0.051},
            ]
        }
    )
    for e in road.plan.elements[1:]:
        for u in (0.0, 7.3, e.length):
            psi = lambda v, e=e: e.hdg0 + e.curv_start * v + 0.5 * e.rate * v * v  # noqa: E731
            xq = e.x0 + quad(lambda v, psi=psi: math.cos(psi(v)), 0, u, epsabs=1e-13)[0]
            yq = e.y0 + quad(lambda v, psi=psi: math.sin(psi(v)), 0, u, epsabs=1e-13)[0]
            x = road.position(e.s0 + u, 0.0)
            # quadrature accuracy ~1e-13; Fresnel scale sqrt(pi/|c|) amplifies rounding to <1e-10 here
            np.testing.assert_allclose(x[:2], [xq, yq], atol=1e-9)


def test_banked_turn_bank_angle_sign_and_blend():
    road = load_road('banked_turn', {'cross_slope': 0.12})
    s0, s1 = _arc_range(road)
    np.testing.assert_allclose(road.superelevation(0.5 * (s0 + s1)), -math.atan(0.12), rtol=1e-12)
    # full bank over the whole turn including clothoids, zero at the ends of the road
    turn0 = road.plan.elements[1].s0
    turn1 = road.plan.elements[-1].s0
    np.testing.assert_allclose(road.superelevation(np.linspace(turn0, turn1, 9)), -math.atan(0.12), rtol=1e-12)
    np.testing.assert_allclose(road.superelevation([0.0, road.s_max]), 0.0, atol=1e-15)
    _check_c1(road)


def _check_c1(road: Road, eps=1e-7):
    """phi and phi' continuous at every superelevation record start (C1 blend)."""
    prof = road.superelevation_profile
    for s in prof.start[1:]:
        lo = prof.evaluate(np.array([s - eps]))
        hi = prof.evaluate(np.array([s]))
        assert abs(lo[0][0] - hi[0][0]) < 1e-9, f'bank jumps at s={s}'
        assert abs(lo[1][0] - hi[1][0]) < 1e-6, f'bank rate jumps at s={s}'


def test_uturn_geometry():
    road = load_road('uturn')
    R = 25.0
    arc = next(e for e in road.plan.elements if e.kind == 'arc')
    np.testing.assert_allclose([arc.s0, arc.length, arc.curv_start], [60.0, math.pi * R, 1 / R], rtol=1e-12)
    np.testing.assert_allclose(road.s_max, 100 + math.pi * R, rtol=1e-12)
    end = road.position(road.s_max, 0.0)
    np.testing.assert_allclose(end, [60 - 40, 2 * R, 0.0], atol=1e-9)
    np.testing.assert_allclose(road.heading(road.s_max), math.pi, rtol=1e-12)
    # 30 % off-camber: phi = +atan(0.3) on the left turn (left/inside edge up)
    np.testing.assert_allclose(road.superelevation(arc.s0 + 0.5 * arc.length), math.atan(0.3), rtol=1e-12)
    assert road.position(100.0, 3.0)[2] > road.position(100.0, -3.0)[2]
    # blended in on the straights: zero before s = 40 and after s_max - 20, C1 everywhere
    np.testing.assert_allclose(road.superelevation([39.9, road.s_max - 19.9]), 0.0, atol=1e-15)
    _check_c1(road)


def test_planar_model_same_plan_flat():
    road = load_road('uturn')
    flat = road.planar()
    s = np.linspace(0, road.s_max, 30)
    np.testing.assert_allclose(flat.position(s, 0.0)[:, :2], road.position(s, 0.0)[:, :2], atol=1e-12)
    g = flat.geometry(s, np.full(30, 2.0))
    np.testing.assert_allclose(g.normal, np.broadcast_to([0, 0, 1.0], (30, 3)), atol=1e-12)
    np.testing.assert_allclose(g.second_form, 0.0, atol=1e-12)
    assert flat.s_max == road.s_max and flat.lane_width == road.lane_width


def test_lane_queries():
    road = load_road('straight', {'lane_width': 3.0})
    yr, yl = road.lane_edges(np.array([1.0, 2.0]))
    np.testing.assert_array_equal(yr, [-1.5, -1.5])
    np.testing.assert_array_equal(yl, [1.5, 1.5])
    np.testing.assert_array_equal(road.lane_center_y(np.zeros(3)), 0.0)


def test_geometry_function_matches_method():
    road = load_road('banked_turn')
    p = road.partials(np.array([70.0]), np.array([1.0]))
    np.testing.assert_array_equal(geometry(p).normal, road.geometry([70.0], [1.0]).normal)
