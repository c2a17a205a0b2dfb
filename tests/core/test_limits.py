"""Operating limits (nonplanar_safety.limits) against closed-form physics.

Tolerances: closed forms that the model must reproduce exactly (same equations, only
floating-point rounding) use rel 1e-9; checks against finite differences use rel 1e-5
(central differences with step 1e-3 m have O(1e-6) truncation error).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from nonplanar_safety.limits import (
    CONST,
    F1,
    F2,
    F3,
    V2,
    VDOT,
    LimitsError,
    evaluate,
    select_surface,
    stage_coefficients,
    steady_state_limit,
)
from nonplanar_safety.road import GRAVITY as g
from nonplanar_safety.road import PlaneSurface, load_road
from nonplanar_safety.vehicle import FL, FR, RL, RR, VehicleParams

VEH = VehicleParams()
EXACT = 1e-9


def _turn(name='flat_turn', radius=40.0, angle=90.0, **extra):
    params = {'radius': radius, 'angle_deg': angle, 'spiral_length': 0.0, 'lead_in': 30.0, **extra}
    road = load_road(name, params)
    s_mid = 30.0 + 0.5 * radius * math.radians(abs(angle))  # lead_in + half the arc
    return road, s_mid


def _limit_at(road, s, vehicle=VEH):
    coeffs = stage_coefficients(road, vehicle, np.array([s]), np.array([0.0]))
    v, binding = steady_state_limit(coeffs)
    return v[0], binding[0], coeffs


def test_flat_circle_friction_limit_and_yaw_rate():
    road, s = _turn(radius=40.0)
    v, binding, c = _limit_at(road, s)
    assert v**2 == pytest.approx(VEH.mu * g * 40.0, rel=EXACT)
    assert binding == 'friction'
    # Lateral force coefficient m * (yaw rate / v): yaw rate = v * curvature on a flat turn.
    assert c.F[0, F2, V2] == pytest.approx(VEH.mass / 40.0, rel=EXACT)
    # Rollover margin: the inner rear wheel keeps a large share of its static load at the limit.
    _, loads = evaluate(c, v**2, 0.0)
    assert loads[0].min() > 0.2 * VEH.mass * g / 4


@pytest.mark.parametrize('cross_slope', [0.3, 0.1, -0.1, -0.3])
def test_banked_circle_exact_form_with_com_height(cross_slope):
    """Left turn, bank phi (positive = on-camber). The centre of mass sits h above the road along the
    normal, which tilts toward the centre by phi, so it circles at R_eff = R - h sin(phi). Balancing the
    tire force against m v^2 / R_eff (horizontal, inward) and m g (up) in the road plane/normal:
    F2 = m (v^2/R_eff cos phi - g sin phi), F3 = m (v^2/R_eff sin phi + g cos phi), and |F2| = mu F3 gives
    v^2 = g R_eff (sin phi + mu cos phi) / (cos phi - mu sin phi)."""
    R = 30.0
    road, s = _turn('banked_turn', radius=R, cross_slope=cross_slope)
    phi = math.atan(cross_slope)
    h, mu = VEH.com_height, VEH.mu
    R_eff = R - h * math.sin(phi)
    expected = g * R_eff * (math.sin(phi) + mu * math.cos(phi)) / (math.cos(phi) - mu * math.sin(phi))
    v, binding, _ = _limit_at(road, s)
    assert v**2 == pytest.approx(expected, rel=EXACT)
    assert binding == 'friction'


def test_uturn_planar_model_overestimates_safe_speed():
    road = load_road('uturn')
    s = np.array([60.0 + 25.0 * math.pi / 2])  # middle of the 180 deg arc
    v_np, b_np = steady_state_limit(stage_coefficients(select_surface(road, 'nonplanar'), VEH, s, [0.0]))
    v_pl, b_pl = steady_state_limit(stage_coefficients(select_surface(road, 'planar'), VEH, s, [0.0]))
    phi = -math.atan(0.30)  # off-camber
    R_eff = 25.0 - VEH.com_height * math.sin(phi)
    expected = g * R_eff * (math.sin(phi) + math.cos(phi)) / (math.cos(phi) - math.sin(phi))
    assert v_np[0] ** 2 == pytest.approx(expected, rel=EXACT)
    assert v_pl[0] ** 2 == pytest.approx(g * 25.0, rel=EXACT)
    assert v_pl[0] > v_np[0] + 3.0  # 15.66 vs 11.53 m/s
    assert b_np == b_pl == ('friction',)


def test_crest_contact_loss():
    """Over a crest of vertical radius R the centre of mass circles at R + h: F3 = m (g - v^2 / (R + h))."""
    R, L = 120.0, 80.0
    road = load_road('crest', {'radius': R, 'length': L})
    v, _, c = _limit_at(road, L / 2, VEH.replace(mu=3.0))
    assert v**2 == pytest.approx(g * (R + VEH.com_height), rel=EXACT)
    _, loads = evaluate(c, v**2, 0.0)
    np.testing.assert_allclose(loads[0], 0.0, atol=1e-6 * VEH.mass * g)


def test_straight_braking_deceleration_and_front_load_transfer():
    road = load_road('straight')
    c = stage_coefficients(road, VEH, np.array([50.0]), np.array([0.0]))
    # Friction cone at v_dot = -mu g: |F1| = mu F3 exactly.
    forces, _ = evaluate(c, 400.0, -VEH.mu * g)
    assert forces[0, F1] == pytest.approx(-VEH.mu * forces[0, F3], rel=EXACT)
    assert c.F[0, F3, VDOT] == 0.0 and c.F[0, F1, VDOT] == VEH.mass
    a = 0.8 * g
    _, static = evaluate(c, 0.0, 0.0)
    _, braking = evaluate(c, 0.0, -a)
    transfer = braking[0, FL] + braking[0, FR] - static[0, FL] - static[0, FR]
    assert transfer == pytest.approx(VEH.mass * a * VEH.com_height / VEH.wheelbase, rel=EXACT)
    assert braking[0].sum() == pytest.approx(VEH.mass * g, rel=EXACT)


def test_loads_sum_and_moments_on_random_stages():
    """On a generic nonplanar stage set, the wheel loads sum to F3 and reproduce K1N, K2N."""
    road = load_road('uturn')
    rng = np.random.default_rng(4)
    n = 64
    s = rng.uniform(road.s_min, road.s_max, n)
    c = stage_coefficients(
        road,
        VEH,
        s,
        rng.uniform(-1.5, 1.5, n),
        rng.uniform(-0.3, 0.3, n),
        rng.uniform(-0.1, 0.1, n),
        rng.uniform(-0.05, 0.05, n),
        rng.uniform(-0.05, 0.05, n),
    )
    scale = np.abs(c.F[:, F3, :]).max()
    np.testing.assert_allclose(c.loads.sum(axis=1), c.F[:, F3, :], atol=1e-12 * scale)
    tf, tr, lf, lr = VEH.half_track_front, VEH.half_track_rear, VEH.l_front, VEH.l_rear
    y = np.array([tf, -tf, tr, -tr])
    x = np.array([lf, lf, -lr, -lr])
    np.testing.assert_allclose(np.einsum('kij,i->kj', c.loads, y), c.K_N[:, 0, :], atol=1e-12 * scale)
    np.testing.assert_allclose(-np.einsum('kij,i->kj', c.loads, x), c.K_N[:, 1, :], atol=1e-12 * scale)


def test_rollover_threshold_inner_wheels_unload():
    """mu large: the rollover limit binds. Equal tracks and l_f = l_r: both inner wheels lift at
    a_y = g t / h. With l_f < l_r the rear inner wheel lifts first, at a_y = 2 g t l_f / ((l_f + l_r) h)."""
    R = 40.0
    road, s = _turn(radius=R)
    t, h = 0.8, VEH.com_height
    sym = VEH.replace(mu=3.0, l_front=1.35, l_rear=1.35)
    v, binding, c = _limit_at(road, s, sym)
    assert v**2 / R == pytest.approx(g * t / h, rel=EXACT)
    assert binding in ('fl', 'rl')
    _, loads = evaluate(c, v**2, 0.0)
    np.testing.assert_allclose(loads[0, [FL, RL]], 0.0, atol=1e-9 * VEH.mass * g)
    v, binding, _ = _limit_at(road, s, VEH.replace(mu=3.0))
    assert v**2 / R == pytest.approx(2 * g * t * VEH.l_front / (VEH.wheelbase * h), rel=EXACT)
    assert binding == 'rl'
    right, s_r = _turn(radius=R, angle=-90.0)
    _, binding_r, _ = _limit_at(right, s_r, VEH.replace(mu=3.0))
    assert binding_r == 'rr'


def test_downforce_and_drag_coefficients():
    """Downforce c_l v^2 adds to the friction budget: m v^2 / R = mu (m g + c_l v^2)."""
    R, cl, cd = 40.0, 3.0, 0.4
    road, s = _turn(radius=R)
    veh = VEH.replace(lift_coefficient=cl, drag_coefficient=cd)
    v, _, c = _limit_at(road, s, veh)
    m, mu = veh.mass, veh.mu
    # With drag the tires also push F1 = c_d v^2 forward: (m v^2/R)^2 + (c_d v^2)^2 = mu^2 (m g + c_l v^2)^2.
    q = v**2
    assert (m * q / R) ** 2 + (cd * q) ** 2 == pytest.approx((mu * (m * g + cl * q)) ** 2, rel=1e-9)
    assert c.F[0, F1, V2] == pytest.approx(cd, rel=EXACT)
    no_drag, _, _ = _limit_at(road, s, veh.replace(drag_coefficient=0.0))
    assert no_drag**2 == pytest.approx(mu * g * m * R / (m - mu * cl * R), rel=EXACT)


def test_forces_match_finite_difference_of_com_path_on_slope():
    """Independent check of F^t at v_dot = 0 on the crest's sloped flank: the centre of mass moves on
    p(s) = x(s, 0) + h e_n(s, 0) at constant speed v, so F^t = m v^2 d^2p/dl^2 + m g z_hat (world),
    projected on the body axes; d/dl by central differences."""
    R, L, h = 60.0, 80.0, VEH.com_height
    road = load_road('crest', {'radius': R, 'length': L})
    s0 = np.array([15.0, 25.0, 55.0])
    c = stage_coefficients(road, VEH, s0, np.zeros(3))

    def com(s):
        geo = road.geometry(s, np.zeros_like(s))
        return geo.p.x + h * geo.normal

    ds = 1e-3
    p_m, p_0, p_p = com(s0 - ds), com(s0), com(s0 + ds)
    dp = (p_p - p_m) / (2 * ds)
    d2p = (p_p - 2 * p_0 + p_m) / ds**2
    speed = np.linalg.norm(dp, axis=-1, keepdims=True)
    tangent = dp / speed
    accel_per_v2 = (d2p - np.sum(d2p * tangent, -1, keepdims=True) * tangent) / speed**2  # curvature vector
    v2 = 200.0
    f_world = VEH.mass * (v2 * accel_per_v2 + np.array([0.0, 0.0, g]))
    R_body = road.geometry(s0, np.zeros(3)).body_frame(np.zeros(3))
    expected = np.einsum('kji,kj->ki', R_body, f_world)
    got, _ = evaluate(c, v2, 0.0)
    np.testing.assert_allclose(got, expected, rtol=1e-5, atol=1e-5 * VEH.mass * g)


def test_coefficients_are_vectorised_consistently():
    """Stage k of a batch equals the same stage computed alone (no cross-talk between stages)."""
    road = load_road('uturn')
    s = np.linspace(0.0, road.s_max, 17)
    batch = stage_coefficients(road, VEH, s, np.full(17, 0.5), 0.1, 0.02, 0.01, 0.003)
    single = stage_coefficients(road, VEH, s[5:6], [0.5], [0.1], [0.02], [0.01], [0.003])
    np.testing.assert_allclose(batch.F[5], single.F[0], rtol=1e-13, atol=1e-9)
    np.testing.assert_allclose(batch.loads[5], single.loads[0], rtol=1e-13, atol=1e-9)
    assert batch.F.shape == (17, 3, 3) and batch.loads.shape == (17, 4, 3)
    assert batch.F[:, :, CONST].shape == (17, 3)


def test_infeasible_at_standstill_reports_zero_speed():
    """A 60 % slope with mu = 0.5 cannot be held even at rest: v_max = 0, friction binding."""
    slope = PlaneSurface(u=(1.0, 0.0, 0.6))
    v, binding = steady_state_limit(stage_coefficients(slope, VEH.replace(mu=0.5), [0.0], [0.0]))
    assert v[0] == 0.0 and binding[0] == 'friction'


def test_unbounded_stage_is_capped():
    v, binding = steady_state_limit(stage_coefficients(load_road('straight'), VEH, [10.0], [0.0]), v_cap=80.0)
    assert v[0] == 80.0 and binding[0] == 'none'


@pytest.mark.parametrize(
    'kwargs, field',
    [
        ({'s': [0.0, float('nan')], 'y': [0.0, 0.0]}, 's'),
        ({'s': [0.0, 1.0], 'y': [0.0]}, 'y'),
        ({'s': [[0.0, 1.0]], 'y': [0.0, 0.0]}, 's'),
        ({'s': [0.0, 1.0], 'y': [0.0, 0.0], 'beta': [0.0, float('inf')]}, 'beta'),
    ],
)
def test_invalid_stage_parameters_raise(kwargs, field):
    with pytest.raises(LimitsError, match=field):
        stage_coefficients(load_road('straight'), VEH, **kwargs)


def test_road_model_selection_errors():
    with pytest.raises(LimitsError, match='road_model'):
        select_surface(load_road('straight'), 'curved')
    with pytest.raises(LimitsError, match='planar'):
        select_surface(PlaneSurface(), 'planar')
    assert select_surface(PlaneSurface(), 'nonplanar') is not None
    assert RR == 3  # wheel order used in the binding names
