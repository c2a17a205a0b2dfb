"""Tests of the EBD core: wheel-load estimation from IMU data and the OSQP brake allocation.

Tolerances are stated per assertion. Two kinds appear:
* estimation is closed-form arithmetic, so it is checked to ~1e-9 relative (float round-off);
* allocation comes from OSQP with eps 1e-9 in units of the vehicle weight m g (about 1.5e-5 N);
  measured errors against an independent Clarabel solve are below 0.02 N, so forces are checked
  to 0.1 N and moments to 0.1 N m, limits (enforced by clipping) to 1e-9 N.
"""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import osqp
import pytest
from scipy.optimize import linprog

from nonplanar_safety.ebd import (
    FRONT,
    REAR,
    AllocationStatus,
    BrakeAllocator,
    EbdInputError,
    ElectronicBrakeforceDistribution,
    WheelLoadEstimator,
    estimate_wheel_loads,
    wheel_positions,
)
from nonplanar_safety.ebd_params import EbdParams, EbdParamsError
from nonplanar_safety.road.surface import GRAVITY as G
from nonplanar_safety.vehicle import FL, FR, RL, RR, VehicleParams, wheel_loads

CONFIG = Path(__file__).resolve().parents[2] / 'ros2_ws/src/nonplanar_safety/config/ebd.yaml'
VEH = VehicleParams()
FORCE_TOL = 0.1  # [N] OSQP solution accuracy (see module docstring)
MOMENT_TOL = 0.1  # [N m]
LIMIT_TOL = 1e-9  # [N] limits are enforced by clipping, so only round-off remains


def static_loads(v: VehicleParams) -> np.ndarray:
    L = v.wheelbase
    w = v.mass * G
    return np.array([w * v.l_rear / (2 * L)] * 2 + [w * v.l_front / (2 * L)] * 2)


def best_achievable_force(alloc: BrakeAllocator, loads, lateral=0.0, mu=None, rule=True, target=0.0) -> float:
    """Independent LP: the most negative total force within the boxes (and the rear<=front rule); the actuator
    boxes keep the wheel-inertia torque of ``target`` in reserve, as the allocator's."""
    limits = alloc.wheel_limits(loads, lateral, mu, target)[0]
    N = np.asarray(loads, float)
    Nf, Nr = N[FL] + N[FR], N[RL] + N[RR]
    kw = {'A_ub': [[Nr, Nr, -Nf, -Nf]], 'b_ub': [0.0]} if rule else {}
    res = linprog(np.ones(4), bounds=[(-lim, 0.0) for lim in limits], **kw)
    assert res.status == 0
    return float(res.fun)


# ----------------------------------------------------------------------------- estimation


def test_at_rest_on_flat_ground_loads_are_static():
    est = estimate_wheel_loads(VEH, [0.0, 0.0, G], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], 0.0)
    # m g l_r / (2 L) per front wheel, m g l_f / (2 L) per rear wheel; round-off only.
    np.testing.assert_allclose(est.loads, static_loads(VEH), rtol=1e-12)
    np.testing.assert_allclose(est.tire_force, [0.0, 0.0, VEH.mass * G], atol=1e-9)
    assert not est.wheel_lift


def test_aero_at_constant_speed():
    """Cruising at constant speed the accelerometer reads (0, 0, g): it cannot see that the tires
    push against drag and carry the downforce; the aero model puts both back."""
    v = VEH.replace(drag_coefficient=0.4, lift_coefficient=0.6)
    speed = 30.0
    est = estimate_wheel_loads(v, [0.0, 0.0, G], [0.0] * 3, [0.0] * 3, speed)
    drag, down = 0.4 * speed**2, 0.6 * speed**2
    np.testing.assert_allclose(est.tire_force, [drag, 0.0, v.mass * G + down], rtol=1e-12)
    # Drive force at the ground, h below the CoM, shifts drag*h/L from the front axle to the rear.
    L = v.wheelbase
    F3 = v.mass * G + down
    front = (F3 * v.l_rear - drag * v.com_height) / L
    rear = (F3 * v.l_front + drag * v.com_height) / L
    np.testing.assert_allclose(est.loads, [front / 2, front / 2, rear / 2, rear / 2], rtol=1e-12)
    # Reversing: drag flips sign with the speed.
    est_rev = estimate_wheel_loads(v, [0.0, 0.0, G], [0.0] * 3, [0.0] * 3, -speed)
    assert est_rev.tire_force[0] == pytest.approx(-drag, rel=1e-12)
    # Sliding sideways (v2 = 3 m/s): drag opposes the velocity, downforce grows with |v|^2.
    v2 = 3.0
    est_slip = estimate_wheel_loads(v, [0.0, 0.0, G], [0.0] * 3, [0.0] * 3, speed, lateral_speed=v2)
    mag = math.hypot(speed, v2)
    expected = [0.4 * mag * speed, 0.4 * mag * v2, v.mass * G + 0.6 * mag**2]
    np.testing.assert_allclose(est_slip.tire_force, expected, rtol=1e-12)


@pytest.mark.parametrize('decel_g', np.linspace(0.2, 0.8, 7))
def test_straight_braking_shifts_load_forward_and_front_utilisation_leads(decel_g):
    d = decel_g * G
    ebd = ElectronicBrakeforceDistribution(VEH)
    out = ebd.step(0.0, [-d, 0.0, G], [0.0] * 3, 20.0, force_target=-VEH.mass * d)
    est, alloc = out.estimate, out.allocation
    transfer = VEH.mass * d * VEH.com_height / VEH.wheelbase  # m a h / L per axle
    front_static, rear_static = 2 * static_loads(VEH)[FL], 2 * static_loads(VEH)[RL]
    # Arithmetic only: 1e-9 relative.
    assert est.loads[FL] + est.loads[FR] == pytest.approx(front_static + transfer, rel=1e-9)
    assert est.loads[RL] + est.loads[RR] == pytest.approx(rear_static - transfer, rel=1e-9)
    assert alloc.status is AllocationStatus.OPTIMAL
    assert not alloc.saturated
    assert alloc.force_achieved == pytest.approx(-VEH.mass * d, abs=FORCE_TOL)
    assert alloc.utilisation_front >= alloc.utilisation_rear - 1e-9
    # Preferred split: rear at (1 - margin) of the front's utilisation (OSQP accuracy, relative 1e-5).
    margin = EbdParams().rear_utilisation_margin
    assert alloc.utilisation_rear == pytest.approx((1 - margin) * alloc.utilisation_front, rel=1e-5)
    # Closed form: T_i = |F_i| r + I_w a / r with a = -sum(F) / m (arithmetic: 1e-12 relative).
    p = EbdParams()
    a = -alloc.forces.sum() / VEH.mass
    closed = -alloc.forces * p.rolling_radius + p.wheel_inertia * a / p.rolling_radius
    np.testing.assert_allclose(alloc.torques, closed, rtol=1e-12)
    assert alloc.as_dict()['torques_rl'] == alloc.torques[RL] and alloc.as_dict()['status'] == 'optimal'
    assert np.all(alloc.torques >= 0.0)


def test_steady_left_turn_loads_right_wheels():
    ay = 0.5 * G  # left turn: tire lateral force points left (+y), specific force a2 > 0
    speed, radius = 15.0, 15.0**2 / (0.5 * G)
    est = estimate_wheel_loads(VEH, [0.0, ay, G], [0.0, 0.0, speed / radius], [0.0] * 3, speed)
    assert est.loads[FR] > est.loads[FL] and est.loads[RR] > est.loads[RL]
    # Equal half tracks: right-minus-left total = m a_y h / t (classical rigid-body transfer).
    t = VEH.half_track_front
    right_minus_left = est.loads[FR] + est.loads[RR] - est.loads[FL] - est.loads[RL]
    assert right_minus_left == pytest.approx(VEH.mass * ay * VEH.com_height / t, rel=1e-9)
    assert est.loads.sum() == pytest.approx(VEH.mass * G, rel=1e-12)
    diag = est.as_dict()
    assert diag['load_fr'] == est.loads[FR] and diag['F2'] == pytest.approx(VEH.mass * ay)


def _rot_x(phi):
    c, s = math.cos(phi), math.sin(phi)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _banked_turn(vehicle, bank, speed, radius, decel=0.0):
    """What a body-fixed IMU at the CoM reads in a left turn on a road banked by ``bank`` [rad]
    (positive: inside/left side higher, i.e. off-camber), and the true forces and moments.

    World: ENU, CoM at the origin heading +X, turn centre at +Y (horizontal circle), speed
    decreasing at ``decel``. Body axes are the world axes rolled by ``bank`` about X.
    """
    R = _rot_x(bank)  # columns e1, e2, e3 in world
    g_vec = np.array([0.0, 0.0, -G])
    a_coord = np.array([-decel, speed**2 / radius, 0.0])
    accel_body = R.T @ (a_coord - g_vec)  # specific force
    yaw_rate, yaw_acc = speed / radius, -decel / radius
    w = R.T @ np.array([0.0, 0.0, yaw_rate])
    wd = R.T @ np.array([0.0, 0.0, yaw_acc])
    m = vehicle.mass
    aero = np.array([-vehicle.drag_coefficient * speed**2, 0.0, -vehicle.lift_coefficient * speed**2])
    F_tire = R.T @ (m * a_coord - m * g_vec) - aero
    I = np.diag([vehicle.inertia_roll, vehicle.inertia_pitch, vehicle.inertia_yaw])
    K = I @ wd + np.cross(w, I @ w)  # Euler: total moment about the CoM (all from the tires)
    return SimpleNamespace(R=R, accel=accel_body, gyro=w, gyro_rate=wd, F=F_tire, K=K)


@pytest.mark.parametrize('bank', [0.0, math.atan(0.15), math.atan(0.30), -math.atan(0.30)])
def test_off_camber_turn_estimate_follows_true_loads(bank):
    v = VEH.replace(drag_coefficient=0.4, lift_coefficient=0.3)
    speed, radius, decel = 14.0, 40.0, 2.0
    sc = _banked_turn(v, bank, speed, radius, decel)
    est = estimate_wheel_loads(v, sc.accel, sc.gyro, sc.gyro_rate, speed)
    # Same true forces through the shared load-transfer model (round-off: 1e-9 relative).
    h = v.com_height
    true = wheel_loads(v, sc.F[2], sc.K[0] - sc.F[1] * h, sc.K[1] + sc.F[0] * h)
    np.testing.assert_allclose(est.loads, true, rtol=1e-9, atol=1e-6)
    np.testing.assert_allclose(est.tire_force, sc.F, rtol=1e-9, atol=1e-6)
    # Independent check in the world frame (does not use wheel_loads): the contact forces built from
    # the estimated loads satisfy Newton (net force) and Euler (roll/pitch moments) about the CoM.
    # Tangential forces are spread equally: their roll/pitch moments do not depend on the spread.
    pos = wheel_positions(v)
    f_body = np.stack([np.full(4, sc.F[0] / 4), np.full(4, sc.F[1] / 4), est.loads], axis=1)
    f_world = f_body @ sc.R.T
    r_world = pos @ sc.R.T
    net = f_world.sum(axis=0)
    moment_body = sc.R.T @ np.cross(r_world, f_world).sum(axis=0)
    np.testing.assert_allclose(net, sc.R @ sc.F, rtol=1e-9, atol=1e-6)
    np.testing.assert_allclose(moment_body[:2], sc.K[:2], rtol=1e-9, atol=1e-6)


def test_off_camber_unloads_the_inside_relative_to_flat():
    """30 % off-camber left turn vs the same turn on flat ground: less total load (gravity's normal
    component shrinks and the centripetal acceleration has a component off the road), and the
    estimate reports exactly the true change (1e-6 N)."""
    speed, radius = 12.0, 30.0
    flat, off = _banked_turn(VEH, 0.0, speed, radius), _banked_turn(VEH, math.atan(0.3), speed, radius)
    e_flat = estimate_wheel_loads(VEH, flat.accel, flat.gyro, flat.gyro_rate, speed)
    e_off = estimate_wheel_loads(VEH, off.accel, off.gyro, off.gyro_rate, speed)
    phi = math.atan(0.3)
    expected_drop = VEH.mass * (G * (1 - math.cos(phi)) + speed**2 / radius * math.sin(phi))
    assert e_flat.loads.sum() - e_off.loads.sum() == pytest.approx(expected_drop, rel=1e-9)
    assert e_off.loads[FL] < e_flat.loads[FL] and e_off.loads[RL] < e_flat.loads[RL]
    # Lateral demand grows: F2 = m (v^2/R cos + g sin).
    assert e_off.lateral_force == pytest.approx(
        VEH.mass * (speed**2 / radius * math.cos(phi) + G * math.sin(phi)), rel=1e-9
    )


def test_gyro_derivative_filter_tracks_a_roll_rate_ramp():
    """w1 = c t: the finite difference is exactly c, the low-pass converges as exp(-t/tau);
    after 20 tau the residual is below 1e-8 relative, and K1 = I1 c appears in the roll balance."""
    p = EbdParams(gyro_derivative_time_constant=0.02)
    est = WheelLoadEstimator(VEH, p)
    c, dt = 0.5, 0.002
    first = est.update(0.0, [0.0, 0.0, G], [0.0, 0.0, 0.0], 10.0)
    assert not first.derivative_valid and first.filter_reset == 'first sample'
    np.testing.assert_array_equal(first.gyro_rate, 0.0)
    out = first
    for k in range(1, int(20 * 0.02 / dt) + 1):
        out = est.update(k * dt, [0.0, 0.0, G], [c * k * dt, 0.0, 0.0], 10.0)
    assert out.derivative_valid and out.filter_reset == ''
    assert out.gyro_rate[0] == pytest.approx(c, rel=1e-8)
    assert out.roll_moment == pytest.approx(VEH.inertia_roll * c, rel=1e-8)


def test_gyro_derivative_filter_smooths_a_rate_step():
    """A step of the roll rate: the raw difference is a spike delta/dt, the first-order low-pass passes
    (1 - exp(-dt/tau)) of it and then decays by exp(-dt/tau) per sample (closed form, 1e-12 rel)."""
    tau, dt, delta = 0.04, 0.01, 0.2
    est = WheelLoadEstimator(VEH, EbdParams(gyro_derivative_time_constant=tau))
    est.update(0.0, [0, 0, G], [0, 0, 0], 5.0)
    est.update(dt, [0, 0, G], [0, 0, 0], 5.0)
    k = math.exp(-dt / tau)
    out = est.update(2 * dt, [0, 0, G], [delta, 0, 0], 5.0)
    assert out.gyro_rate[0] == pytest.approx((1 - k) * delta / dt, rel=1e-12)
    for n in range(1, 4):
        out = est.update((2 + n) * dt, [0, 0, G], [delta, 0, 0], 5.0)
        assert out.gyro_rate[0] == pytest.approx((1 - k) * k**n * delta / dt, rel=1e-12)


def test_time_going_backwards_duplicate_stamp_and_gap_reset_the_filter():
    est = WheelLoadEstimator(VEH, EbdParams(gyro_derivative_time_constant=0.0))
    est.update(1.0, [0, 0, G], [0, 0, 0], 5.0)
    out = est.update(1.01, [0, 0, G], [0.1, 0, 0], 5.0)
    assert out.gyro_rate[0] == pytest.approx(10.0, rel=1e-9)  # tau = 0: raw finite difference
    back = est.update(0.5, [0, 0, G], [0.2, 0, 0], 5.0)
    assert 'backwards' in back.filter_reset and not back.derivative_valid
    np.testing.assert_array_equal(back.gyro_rate, 0.0)
    dup = est.update(0.5, [0, 0, G], [0.3, 0, 0], 5.0)
    assert dup.filter_reset == 'duplicate time stamp'
    gap = est.update(10.0, [0, 0, G], [0.3, 0, 0], 5.0)
    assert 'gap' in gap.filter_reset
    resumed = est.update(10.01, [0, 0, G], [0.31, 0, 0], 5.0)
    assert resumed.derivative_valid and resumed.gyro_rate[0] == pytest.approx(1.0, rel=1e-9)


@pytest.mark.parametrize(
    ('kwargs', 'field'),
    [
        ({'accel': [np.nan, 0.0, G]}, 'accel'),
        ({'accel': [0.0, G]}, 'accel'),
        ({'gyro': [[0.0, 0.0, 0.0]]}, 'gyro'),
        ({'gyro': [0.0, np.inf, 0.0]}, 'gyro'),
        ({'speed': float('nan')}, 'speed'),
        ({'speed': [1.0, 2.0]}, 'speed'),
        ({'lateral_speed': float('inf')}, 'lateral_speed'),
        ({'t': float('nan')}, 't'),
        ({'accel': ['a', 'b', 'c']}, 'accel'),
    ],
)
def test_estimator_rejects_bad_input_and_keeps_its_state(kwargs, field):
    est = WheelLoadEstimator(VEH, EbdParams(gyro_derivative_time_constant=0.0))
    est.update(0.0, [0, 0, G], [0, 0, 0], 5.0)
    args = {'t': 0.01, 'accel': [0, 0, G], 'gyro': [0.01, 0, 0], 'speed': 5.0} | kwargs
    with pytest.raises(EbdInputError, match=field):
        est.update(**args)
    ok = est.update(0.01, [0, 0, G], [0.01, 0, 0], 5.0)
    assert ok.derivative_valid and ok.gyro_rate[0] == pytest.approx(1.0, rel=1e-9)


def test_negative_estimated_load_is_flagged_and_clipped():
    # Lateral specific force far above the rollover threshold g t / h: the inside wheels lift.
    est = estimate_wheel_loads(VEH, [0.0, 2.0 * G * VEH.half_track_front / VEH.com_height, G], [0] * 3, [0] * 3, 10)
    assert est.wheel_lift and est.loads[FL] < 0 and est.loads[RL] < 0
    np.testing.assert_array_equal(est.contact_loads, np.maximum(est.loads, 0.0))


# ----------------------------------------------------------------------------- allocation


def test_low_mu_saturates_at_the_achievable_force_within_every_wheel_limit():
    mu = 0.3
    alloc = BrakeAllocator(VEH)
    loads = estimate_wheel_loads(VEH, [-0.3 * G, 0.0, G], [0] * 3, [0] * 3, 20.0).contact_loads
    res = alloc.allocate(-0.8 * VEH.mass * G, loads, mu=mu)
    assert res.status is AllocationStatus.OPTIMAL and res.saturated
    assert np.all(np.abs(res.forces) <= mu * loads + LIMIT_TOL)
    assert np.all(np.abs(res.forces) <= res.limits + LIMIT_TOL)
    best = best_achievable_force(alloc, loads, mu=mu)
    assert best == pytest.approx(-mu * loads.sum(), rel=1e-9)  # friction-bound, all wheels at mu N
    # Regularisation costs at most a fraction of a newton of the best achievable force.
    assert res.force_achieved == pytest.approx(best, abs=1.0)
    assert res.force_requested == -0.8 * VEH.mass * G


def test_lateral_force_share_reduces_each_wheels_budget():
    mu = 0.5
    alloc = BrakeAllocator(VEH)
    loads = static_loads(VEH)
    F2 = 0.4 * loads.sum()  # a_y = 0.4 g on mu = 0.5: sqrt(0.25 - 0.16) = 0.3 left per unit load
    limits, friction, shares, lat_sat = alloc.wheel_limits(loads, F2, mu)
    np.testing.assert_allclose(shares, 0.4 * loads, rtol=1e-12)
    np.testing.assert_allclose(friction, 0.3 * loads, rtol=1e-12)
    assert not lat_sat
    res = alloc.allocate(-VEH.mass * G, loads, F2, mu=mu)
    assert res.saturated
    # Combined use of each wheel's friction circle stays within mu N_i.
    combined = np.hypot(res.forces, res.lateral_shares)
    assert np.all(combined <= mu * loads * (1 + 1e-12))
    # Lateral demand above mu: no longitudinal budget left, flagged.
    none_left = alloc.allocate(-1000.0, loads, 0.6 * loads.sum(), mu=mu)
    assert none_left.lateral_saturated and none_left.saturated
    np.testing.assert_allclose(none_left.forces, 0.0, atol=LIMIT_TOL)


def test_rear_never_above_front_when_the_front_actuators_are_weak():
    weak = EbdParams(torque_limits=(600.0, 600.0, 1500.0, 1500.0))  # 1935 N per front wheel
    loads = static_loads(VEH)
    target = -0.6 * VEH.mass * G
    with_rule = BrakeAllocator(VEH, weak)
    res = with_rule.allocate(target, loads)
    assert res.saturated and res.status is AllocationStatus.OPTIMAL
    assert res.utilisation_rear <= res.utilisation_front + 1e-9
    assert np.all(-res.forces <= res.limits + LIMIT_TOL)
    assert res.force_achieved == pytest.approx(best_achievable_force(with_rule, loads, target=target), abs=1.0)
    # Without the rule the rear takes the rest and the target is reached.
    no_rule = BrakeAllocator(VEH, weak.replace(rear_not_above_front=False))
    free = no_rule.allocate(target, loads)
    # Regularisation bias (module docstring): 0.6 N here, so 1 N tolerance, well inside the 10 N flag.
    assert not free.saturated and free.force_achieved == pytest.approx(target, abs=1.0)
    assert free.utilisation_rear > free.utilisation_front + 0.1


def test_yaw_moment_sign_braking_right_wheels_yaws_right():
    alloc = BrakeAllocator(VEH)
    right_only = np.array([0.0, -1000.0, 0.0, -1000.0])
    # M_z = sum F_i (-y_i): right wheels at y = -t, F < 0 -> M_z = -1000 (t_f + t_r) < 0 (clockwise).
    assert alloc.yaw_moment(right_only) == pytest.approx(-1000.0 * (VEH.half_track_front + VEH.half_track_rear))


@pytest.mark.parametrize('moment', [-800.0, 300.0, 800.0])
def test_yaw_moment_target_is_followed_when_achievable(moment):
    alloc = BrakeAllocator(VEH)
    loads = estimate_wheel_loads(VEH, [-0.3 * G, 0.0, G], [0] * 3, [0] * 3, 20.0).contact_loads
    target = -0.3 * VEH.mass * G
    res = alloc.allocate(target, loads, yaw_moment_target=moment)
    assert not res.saturated and res.status is AllocationStatus.OPTIMAL
    assert res.force_achieved == pytest.approx(target, abs=FORCE_TOL)
    assert res.yaw_moment_achieved == pytest.approx(moment, abs=MOMENT_TOL)
    left = res.forces[FL] + res.forces[RL]
    right = res.forces[FR] + res.forces[RR]
    assert (left < right) == (moment > 0)  # positive (left) yaw: brake the left side harder


def test_untracked_yaw_moment_gives_the_preferred_symmetric_split():
    # weight_yaw_moment = 0: the yaw direction is regularised instead, so the solution stays unique.
    p = EbdParams(weight_yaw_moment=0.0)
    loads = static_loads(VEH)
    res = BrakeAllocator(VEH, p).allocate(-5000.0, loads, yaw_moment_target=900.0)
    w = loads.copy()
    w[list(REAR)] *= 1 - p.rear_utilisation_margin
    np.testing.assert_allclose(res.forces, -5000.0 * w / w.sum(), atol=FORCE_TOL)
    assert res.yaw_moment_achieved == pytest.approx(0.0, abs=MOMENT_TOL)
    assert res.saturated  # the 900 N m request is not met, and says so


def test_unloaded_front_axle_rule_is_vacuous_and_rear_brakes_alone():
    loads = np.array([0.0, 0.0, 3000.0, 3000.0])
    alloc = BrakeAllocator(VEH)
    res = alloc.allocate(-2000.0, loads)
    np.testing.assert_allclose(res.forces[list(FRONT)], 0.0, atol=LIMIT_TOL)
    assert res.force_achieved == pytest.approx(-2000.0, abs=FORCE_TOL)
    np.testing.assert_allclose(alloc.fallback_split(-2000.0, loads), [0.0, 0.0, -1000.0, -1000.0], rtol=1e-12)


def test_positive_target_and_airborne_give_zero_force_flagged():
    alloc = BrakeAllocator(VEH)
    pos = alloc.allocate(500.0, static_loads(VEH))
    np.testing.assert_allclose(pos.forces, 0.0, atol=LIMIT_TOL)
    assert pos.saturated
    air = alloc.allocate(-5000.0, np.zeros(4))
    np.testing.assert_allclose(air.forces, 0.0, atol=LIMIT_TOL)
    assert air.saturated and air.utilisation_front == 0.0


@pytest.mark.parametrize(
    ('args', 'field'),
    [
        ((-1000.0, [4000.0, 4000.0, -1.0, 3000.0]), 'loads'),
        ((-1000.0, [4000.0, np.nan, 3000.0, 3000.0]), 'loads'),
        ((-1000.0, [4000.0, 4000.0, 3000.0]), 'loads'),
        ((np.nan, [4000.0] * 4), 'force_target'),
        ((-1000.0, [4000.0] * 4, np.inf), 'lateral_force'),
        ((-1000.0, [4000.0] * 4, 0.0, np.nan), 'yaw_moment_target'),
        ((-1000.0, [4000.0] * 4, 0.0, 0.0, 0.0), 'mu'),
        ((-1000.0, [4000.0] * 4, 0.0, 0.0, 5.0), 'mu'),
    ],
)
def test_allocator_rejects_bad_input(args, field):
    with pytest.raises(EbdInputError, match=field):
        BrakeAllocator(VEH).allocate(*args)


def test_max_iter_falls_back_to_the_documented_split():
    p = EbdParams(osqp_max_iter=1, torque_limits=(600.0, 600.0, 1500.0, 1500.0))
    alloc = BrakeAllocator(VEH, p)
    loads = static_loads(VEH)
    res = alloc.allocate(-0.6 * VEH.mass * G, loads)
    assert res.status is AllocationStatus.FALLBACK
    assert res.solver_status_val == osqp.SolverStatus.OSQP_MAX_ITER_REACHED
    np.testing.assert_allclose(res.forces, alloc.fallback_split(-0.6 * VEH.mass * G, loads), atol=LIMIT_TOL)
    # The split: every wheel at the same utilisation, clipped to its limit (front here), then the
    # rear scaled down to the front's utilisation.
    assert np.all(-res.forces <= res.limits + LIMIT_TOL)
    np.testing.assert_allclose(res.forces[list(FRONT)], -res.limits[list(FRONT)], rtol=1e-12)
    assert res.utilisation_rear == pytest.approx(res.utilisation_front, rel=1e-9)
    assert res.saturated
    # The solver object stays usable: with the iteration limit lifted the next call is optimal.
    alloc._solver.update_settings(max_iter=10000)
    again = alloc.allocate(-0.6 * VEH.mass * G, loads)
    assert again.status is AllocationStatus.OPTIMAL
    fresh = BrakeAllocator(VEH, p.replace(osqp_max_iter=10000)).allocate(-0.6 * VEH.mass * G, loads)
    np.testing.assert_allclose(again.forces, fresh.forces, atol=FORCE_TOL)


def test_fallback_split_is_load_proportional_when_nothing_clips():
    alloc = BrakeAllocator(VEH)
    loads = np.array([4500.0, 4300.0, 2800.0, 3100.0])
    split = alloc.fallback_split(-3000.0, loads)
    np.testing.assert_allclose(split, -3000.0 * loads / loads.sum(), rtol=1e-12)


@pytest.mark.parametrize('failure', ['infeasible', 'exception', 'nan'])
def test_failed_solve_falls_back(monkeypatch, failure):
    alloc = BrakeAllocator(VEH)
    loads = static_loads(VEH)

    def fake_solve(raise_error=False):
        if failure == 'exception':
            raise osqp.OSQPException(7)
        status = osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE if failure == 'infeasible' else osqp.SolverStatus.OSQP_SOLVED
        info = SimpleNamespace(status=status.name, status_val=int(status), iter=3, run_time=1e-6)
        return SimpleNamespace(x=np.full(4, np.nan), info=info)

    monkeypatch.setattr(alloc._solver, 'solve', fake_solve)
    res = alloc.allocate(-4000.0, loads)
    assert res.status is AllocationStatus.FALLBACK
    np.testing.assert_allclose(res.forces, -4000.0 * loads / loads.sum(), rtol=1e-12)
    assert not res.saturated  # the fallback reached the target (the yaw target is zero)


def _random_cases(n, seed):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        loads = np.maximum(static_loads(VEH) * (1 + 0.2 * rng.standard_normal(4)), 50.0)
        mu = rng.uniform(0.2, 1.0)
        yield (
            -rng.uniform(0.05, 1.2) * VEH.mass * G,
            loads,
            rng.uniform(-0.6, 0.6) * mu * loads.sum(),
            rng.uniform(-600.0, 600.0),
            mu,
        )


def test_warm_started_repeated_calls_equal_a_fresh_solver():
    warm = BrakeAllocator(VEH)
    for case in _random_cases(25, seed=3):
        a = warm.allocate(*case)
        b = BrakeAllocator(VEH).allocate(*case)
        assert a.status is b.status is AllocationStatus.OPTIMAL
        np.testing.assert_allclose(a.forces, b.forces, atol=FORCE_TOL)


def test_allocation_matches_an_independent_clarabel_formulation():
    """The same QP written out in CVXPY from the module docstring, solved by Clarabel to 1e-10."""
    cp = pytest.importorskip('cvxpy')
    p = EbdParams()
    alloc = BrakeAllocator(VEH, p)
    S, t = VEH.mass * G, 0.5 * (VEH.half_track_front + VEH.half_track_rear)
    arm = -wheel_positions(VEH)[:, 1] / t
    ones = np.ones(4)
    proj = np.eye(4) - np.outer(ones, ones) / 4 - np.outer(arm, arm) / (arm @ arm)
    for F_t, N, F2, M, mu in _random_cases(12, seed=11):
        lim = alloc.wheel_limits(N, F2, mu)[0]
        w = N.copy()
        w[list(REAR)] *= 1 - p.rear_utilisation_margin
        f_pref = min(F_t, 0.0) / S * w / w.sum()
        f = cp.Variable(4)
        Nf, Nr = N[FL] + N[FR], N[RL] + N[RR]
        objective = (
            p.weight_force * cp.square(cp.sum(f) - F_t / S)
            + p.weight_yaw_moment * cp.square(arm @ f - M / (S * t))
            + p.weight_regularisation * cp.sum_squares(proj @ (f - f_pref))
        )
        cons = [f <= 0, f >= -lim / S, Nf * (f[RL] + f[RR]) - Nr * (f[FL] + f[FR]) >= 0]
        cp.Problem(cp.Minimize(objective), cons).solve(solver='CLARABEL', tol_gap_abs=1e-10, tol_gap_rel=1e-10)
        res = alloc.allocate(F_t, N, F2, M, mu)
        np.testing.assert_allclose(res.forces, f.value * S, atol=FORCE_TOL)


# ----------------------------------------------------------------------------- parameters


def test_shipped_yaml_is_valid_and_matches_the_defaults():
    assert EbdParams.from_yaml(CONFIG) == EbdParams()
    assert set(EbdParams.descriptions()) == set(EbdParams.field_names())


@pytest.mark.parametrize(
    ('override', 'field'),
    [
        ({'rolling_radius': 0.0}, 'rolling_radius'),
        ({'torque_limits': (1.0, 2.0, 3.0)}, 'torque_limits'),
        ({'torque_limits': (1.0, -2.0, 3.0, 4.0)}, 'torque_limits'),
        ({'osqp_max_iter': 2.5}, 'osqp_max_iter'),
        ({'rear_not_above_front': 'yes'}, 'rear_not_above_front'),
        ({'weight_regularisation': 0.0}, 'weight_regularisation'),
        ({'gyro_derivative_time_constant': float('nan')}, 'gyro_derivative_time_constant'),
        ({'rear_utilisation_margin': 1.0}, 'rear_utilisation_margin'),
        ({'no_such_field': 1.0}, 'no_such_field'),
    ],
)
def test_invalid_parameters_are_refused_naming_the_field(override, field):
    with pytest.raises(EbdParamsError, match=field):
        EbdParams().replace(**override)


def test_malformed_parameter_file(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('ebd_node:\n  ros__parameters:\n    ebd: {rolling_radius: [1, 2]}\n')
    with pytest.raises(EbdParamsError, match='rolling_radius'):
        EbdParams.from_yaml(bad)
    broken = tmp_path / 'broken.yaml'
    broken.write_text('ebd: {rolling_radius: 0.3\n')
    with pytest.raises(EbdParamsError, match='cannot read'):
        EbdParams.from_yaml(broken)


# ----------------------------------------------------------------------------- wheel inertia


def test_wheel_inertia_adds_i_w_a_over_r_to_each_braking_wheel():
    """Closed form, no simulator: a = -F / m, T_i = |F_i| r + I_w a / r (1.2 kg m^2, 0.31 m: 17.4 N m at
    4.5 m/s^2). Arithmetic on the allocated forces, so 1e-9 N m; the forces themselves are the same with and
    without the term (it only adds torque), to the OSQP accuracy."""
    p = EbdParams()
    loads = static_loads(VEH)
    F = -VEH.mass * 4.5
    alloc = BrakeAllocator(VEH).allocate(F, loads)
    bare = BrakeAllocator(VEH, p.replace(wheel_inertia=0.0)).allocate(F, loads)
    a = -alloc.force_achieved / VEH.mass
    assert alloc.deceleration == pytest.approx(4.5, abs=FORCE_TOL / VEH.mass)
    term = p.wheel_inertia * a / p.rolling_radius
    assert alloc.inertia_torque == pytest.approx(term, abs=1e-9) and term == pytest.approx(17.42, abs=0.01)
    np.testing.assert_allclose(alloc.torques, -alloc.forces * p.rolling_radius + term, atol=1e-9)
    np.testing.assert_allclose(bare.torques, -bare.forces * p.rolling_radius, atol=1e-9)
    np.testing.assert_allclose(alloc.forces, bare.forces, atol=FORCE_TOL)
    # the inverse the tests and tools use: torques -> total force
    allocator = BrakeAllocator(VEH)
    assert allocator.force_of_torques(alloc.torques) == pytest.approx(alloc.force_achieved, abs=1e-9)
    assert alloc.as_dict()['inertia_torque'] == alloc.inertia_torque


def test_only_braking_wheels_get_the_inertia_term():
    """An unloaded front axle brakes nothing: its torque stays exactly 0; the rear wheels get the term. No braking
    at all: every torque is 0 (no drag torque from the term)."""
    p = EbdParams()
    loads = np.array([0.0, 0.0, 4000.0, 4000.0])
    alloc = BrakeAllocator(VEH).allocate(-3000.0, loads)
    assert alloc.torques[FL] == 0.0 and alloc.torques[FR] == 0.0
    term = p.wheel_inertia * (-alloc.force_achieved / VEH.mass) / p.rolling_radius
    np.testing.assert_allclose(alloc.torques[[RL, RR]], -alloc.forces[[RL, RR]] * p.rolling_radius + term, atol=1e-9)
    idle = BrakeAllocator(VEH).allocate(0.0, static_loads(VEH))
    assert np.all(idle.torques == 0.0) and idle.inertia_torque == 0.0


def test_torque_limit_holds_with_the_inertia_term():
    """Weak front actuators (600 N m) at 0.6 g: the front wheels sit at their limit; the term is reserved in the
    actuator box, so their torque is the limit itself (not the limit + I_w a / r), the QP moves what it can to the
    rear, and the shortfall is reported as saturation, against an LP over the same reserved boxes (1 N)."""
    weak = EbdParams(torque_limits=(600.0, 600.0, 1500.0, 1500.0))
    loads = static_loads(VEH)
    target = -0.6 * VEH.mass * G
    alloc = BrakeAllocator(VEH, weak)
    res = alloc.allocate(target, loads)
    limits = np.asarray(weak.torque_limits)
    assert np.all(res.torques <= limits + 1e-9)
    reserve = alloc.inertia_torque(target)
    np.testing.assert_allclose(alloc.actuator_limits(target), (limits - reserve) / weak.rolling_radius, rtol=1e-12)
    assert res.torques[FL] == pytest.approx(600.0 - reserve + res.inertia_torque, abs=1e-6)
    assert res.saturated and res.force_achieved > target + 100.0
    assert res.force_achieved == pytest.approx(best_achievable_force(alloc, loads, target=target), abs=1.0)


def test_driver_only_torques_get_the_inertia_term():
    """The node's fault path: the fallback split over the static loads, T_i = |F_i| r + I_w (F / m) / r."""
    p = EbdParams()
    ebd = ElectronicBrakeforceDistribution(VEH)
    torques = ebd.driver_only_torques(-6000.0)
    forces = ebd.allocator.fallback_split(-6000.0, static_loads(VEH))
    term = p.wheel_inertia * (6000.0 / VEH.mass) / p.rolling_radius
    np.testing.assert_allclose(torques, -forces * p.rolling_radius + term, atol=1e-6)
    assert ebd.allocator.force_of_torques(torques) == pytest.approx(-6000.0, abs=1e-6)
    no_term = ElectronicBrakeforceDistribution(VEH, p.replace(wheel_inertia=0.0)).driver_only_torques(-6000.0)
    np.testing.assert_allclose(torques - no_term, term, atol=1e-6)


@pytest.mark.parametrize(('value', 'ok'), [(0.0, True), (50.0, True), (-0.1, False), (51.0, False), (math.nan, False)])
def test_wheel_inertia_range(value, ok):
    if ok:
        assert EbdParams(wheel_inertia=value).wheel_inertia == value
    else:
        with pytest.raises(EbdParamsError, match='wheel_inertia'):
            EbdParams(wheel_inertia=value)


def test_wheel_spin_heavier_than_half_the_car_is_refused():
    """4 I_w / r^2 above half the vehicle mass (50 kg m^2 on a 0.1 m wheel of a 100 kg vehicle: 20 t) is refused
    naming wheel_inertia (the node's check); the shipped car's 50 kg of 1500 kg is accepted. The allocator itself
    still works with it: every torque within its limit (the reserve can take the whole actuator)."""
    from nonplanar_safety.ebd import check_wheel_inertia

    check_wheel_inertia(VEH, EbdParams())
    light = VEH.replace(mass=100.0)
    absurd = EbdParams(wheel_inertia=50.0, rolling_radius=0.1)
    with pytest.raises(EbdParamsError, match='wheel_inertia'):
        check_wheel_inertia(light, absurd)
    res = BrakeAllocator(light, absurd).allocate(-light.mass * G, static_loads(light))
    assert np.all(res.torques <= np.asarray(absurd.torque_limits) + 1e-9) and res.saturated


def test_filter_reset_after_a_stale_imu_gap_says_gap_not_time_going_backwards():
    """Issue 17: while the IMU is stale, the EBD node resets the estimator and feeds a static-load sample stamped
    with its own clock each watchdog tick; the first IMU sample after the gap is stamped before the last of those
    (sensor latency) and was reported as 'time went backwards'. It is a gap since the last IMU sample (0.47 s);
    time going backwards is still reported as such, relative to the last sample before the reset."""
    est = WheelLoadEstimator(VEH, EbdParams(gyro_derivative_time_constant=0.0))
    est.update(1.00, [0, 0, G], [0, 0, 0], 5.0)
    est.update(1.01, [0, 0, G], [0, 0, 0], 5.0)
    for t_watchdog in (1.30, 1.40, 1.55):  # stale IMU: reset + static-load step at the node's time
        est.reset()
        assert est.update(t_watchdog, [0, 0, G], [0, 0, 0], 0.0).filter_reset == 'first sample'
    back = est.update(1.48, [0, 0, G], [0.1, 0, 0], 5.0)  # 0.07 s before the last static step
    assert back.filter_reset == 'gap of 0.47 s since the last sample before the filter reset', back.filter_reset
    assert not back.derivative_valid
    resumed = est.update(1.49, [0, 0, G], [0.11, 0, 0], 5.0)
    assert resumed.filter_reset == '' and resumed.gyro_rate[0] == pytest.approx(1.0, rel=1e-9)
    est.reset()
    est.update(2.0, [0, 0, G], [0, 0, 0], 0.0)  # a static step, then a sample earlier than the IMU stream
    rewound = est.update(0.5, [0, 0, G], [0, 0, 0], 5.0)
    assert rewound.filter_reset == 'time went backwards by 0.99 s', rewound.filter_reset
