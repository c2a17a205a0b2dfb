"""Dynamics validation against closed-form cases: energy, steady loads, cornering, braking, crest."""

from __future__ import annotations

import math

import numpy as np
import pytest
from simtest_surfaces import BankedTurnSurface, CrestSurface

from nonplanar_safety.road.surface import GRAVITY, PlaneSurface
from nonplanar_safety.vehicle import VehicleParams, wheel_loads
from nonplanar_sim_bridge.model import Inputs, Simulator, State
from nonplanar_sim_bridge.params import SimParams
from nonplanar_sim_bridge.tire import cornering_stiffness

DT = 0.001


def _energy(sim, veh):
    st, o = sim.state, sim.outputs()
    w = o.angular_rate_body
    rot = 0.5 * (veh.inertia_roll * w[0] ** 2 + veh.inertia_pitch * w[1] ** 2 + veh.inertia_yaw * w[2] ** 2)
    return 0.5 * veh.mass * (st.v1**2 + st.v2**2) + rot + veh.mass * GRAVITY * o.position[2]


def test_energy_conserved_on_frictionless_incline():
    # Tires off, no drag, 10 % incline; the car slides up and sideways while spinning (w3 = 0.5 rad/s),
    # which exercises the Coriolis terms (a sign error there breaks energy conservation at O(1)).
    # Semi-implicit Euler at 1 kHz: relative drift over 3 s stays below 1e-3 of the initial kinetic energy.
    a = math.atan(0.1)
    surf = PlaneSurface(u=(math.cos(a), 0.0, math.sin(a)), w=(0.0, 1.0, 0.0))
    veh = VehicleParams()
    sim = Simulator(surf, veh, SimParams(tires_enabled=False), State(v1=10.0, v2=2.0, w3=0.5))
    e0 = _energy(sim, veh)
    ekin0 = 0.5 * veh.mass * (10.0**2 + 2.0**2)
    for _ in range(3000):
        sim.step(DT, Inputs())
    assert abs(sim.state.s) > 5.0 and abs(sim.state.y) > 1.0
    assert abs(_energy(sim, veh) - e0) < 1e-3 * ekin0


def _speed_hold_inputs(sim, v_target, steer):
    err = v_target - math.hypot(sim.state.v1, sim.state.v2)
    drive = 3000.0 * err * 0.31 * 0.5
    return Inputs(steer=steer, drive_torque=(0.0, 0.0, drive, drive))


def _steady_turn(veh, steer, speed, surf=None, seconds=4.0, sp=None):
    sim = Simulator(surf or PlaneSurface(), veh, sp or SimParams(), State.rolling(speed=speed))
    for _ in range(int(seconds / DT)):
        sim.step(DT, _speed_hold_inputs(sim, speed, steer))
    return sim


def test_steady_state_loads_match_load_transfer_model():
    # Steady cornering on flat ground: the suspension loads equal vehicle.wheel_loads with
    # F3 = m g, K1N = -h F2, K2N = h F1 (paper eq. 11-12). Tolerance 1 % of the static corner load
    # (the residual is the decayed suspension/yaw transient).
    veh = VehicleParams()
    sim = _steady_turn(veh, 0.06, 15.0)
    o = sim.outputs()
    f1, f2 = o.tire_forces_body[:, 0].sum(), o.tire_forces_body[:, 1].sum()
    assert f2 > 0.3 * veh.mass * GRAVITY  # a real turn: a_y > 0.3 g
    ref = wheel_loads(veh, veh.mass * GRAVITY, -veh.com_height * f2, veh.com_height * f1)
    np.testing.assert_allclose(o.wheel_loads, ref, atol=0.01 * veh.mass * GRAVITY / 4)


def test_steady_state_loads_on_banked_turn_match_load_transfer_model():
    # Same on a nonplanar (off-camber, R = 40 m) surface: loads = wheel_loads of the constrained
    # motion's required normal force and moments, 1.5 % of the static corner load.
    veh = VehicleParams()
    surf = BankedTurnSurface(40.0, 0.1)
    sim = Simulator(surf, veh, SimParams(), State.rolling(speed=10.0))
    from nonplanar_sim_bridge.model import point_geometry

    for _ in range(4000):
        st = sim.state
        steer = veh.wheelbase / 40.0 - 0.1 * st.y - 0.8 * st.theta_s
        sim.step(DT, _speed_hold_inputs(sim, 10.0, steer))
    st, o = sim.state, sim.outputs()
    f1, f2 = o.tire_forces_body[:, 0].sum(), o.tire_forces_body[:, 1].sum()
    g = point_geometry(surf, st.s, st.y)
    n_req, k1n, k2n = sim.required_normal(g, st.theta_s, st.v1, st.v2, st.w3, 0.0, 0.0, f1, f2)
    ref = wheel_loads(veh, n_req, k1n, k2n)
    assert abs(st.y) < 0.3
    np.testing.assert_allclose(o.wheel_loads, ref, atol=0.015 * veh.mass * GRAVITY / 4)
    # the lateral load transfer of the left turn and the off-camber bank both load the right (outer) wheels
    assert o.wheel_loads[1] > o.wheel_loads[0] + 500.0


def _axle_stiffness(veh, sp):
    fz = wheel_loads(veh, veh.mass * GRAVITY, 0.0, 0.0)
    return 2.0 * cornering_stiffness(sp.tire, fz[0]), 2.0 * cornering_stiffness(sp.tire, fz[2])


@pytest.mark.parametrize('l_front', [1.0, 1.6], ids=['understeer', 'oversteer'])
def test_cornering_lateral_acceleration_and_understeer_gradient(l_front):
    # Flat ground, 15 m/s held, two steer angles (a_y ~ 1 and ~2 m/s^2, linear tire range).
    # a_y (accelerometer) = v^2 / R with R from the driven circle: within 1 %.
    # Understeer gradient from the two steady states, K = d(delta - L/R)/d(a_y), against
    # K = m/L (l_r/C_f - l_f/C_r) with axle cornering stiffnesses at the static loads: within 5 %
    # (load transfer and the small steer-angle / sideslip terms the linear formula drops).
    veh = VehicleParams(l_front=l_front, l_rear=2.7 - l_front)
    sp = SimParams()
    cf, cr = _axle_stiffness(veh, sp)
    k_theory = veh.mass / veh.wheelbase * (veh.l_rear / cf - veh.l_front / cr)
    pts = []
    for steer in (0.012, 0.024):
        sim = _steady_turn(veh, steer, 15.0)
        # circle through CoM positions over the next 1 s (steady state: same circle)
        xs = []
        for _ in range(4):
            for _ in range(250):
                sim.step(DT, _speed_hold_inputs(sim, 15.0, steer))
            xs.append(sim.outputs().position[:2])
        (x1, y1), (x2, y2), (x3, y3) = xs[0], xs[2], xs[3]
        d = 2.0 * (x1 * (y2 - y3) + x2 * (y3 - y1) + x3 * (y1 - y2))
        ux = ((x1**2 + y1**2) * (y2 - y3) + (x2**2 + y2**2) * (y3 - y1) + (x3**2 + y3**2) * (y1 - y2)) / d
        uy = ((x1**2 + y1**2) * (x3 - x2) + (x2**2 + y2**2) * (x1 - x3) + (x3**2 + y3**2) * (x2 - x1)) / d
        radius = math.hypot(x1 - ux, y1 - uy)
        a_y = sim.outputs().proper_acceleration_body[1]
        v = math.hypot(sim.state.v1, sim.state.v2)
        assert a_y == pytest.approx(v**2 / radius, rel=0.01)
        pts.append((steer - veh.wheelbase / radius, a_y))
    k_meas = (pts[1][0] - pts[0][0]) / (pts[1][1] - pts[0][1])
    assert np.sign(k_meas) == np.sign(k_theory)
    assert k_meas == pytest.approx(k_theory, rel=0.05)


def _brake_run(slip_control):
    veh = VehicleParams()
    sp = SimParams(slip_control=slip_control)
    sim = Simulator(PlaneSurface(), veh, sp, State.rolling(speed=25.0))
    tb = (3000.0, 3000.0, 2000.0, 2000.0)  # far above the lock torque (~ mu Fz r ~ 1300 N m)
    t_hi = t_lo = None
    locked = False
    while sim.state.t < 5.0:
        sim.step(DT, Inputs(brake_torque=tb))
        v = sim.state.v1
        if t_hi is None and v < 22.0:
            t_hi = sim.state.t
        if v > 8.0 and min(sim.state.omega) == 0.0:
            locked = True
        if v < 8.0:
            t_lo = sim.state.t
            break
    return (22.0 - 8.0) / (t_lo - t_hi), locked, sim


def test_straight_braking_with_slip_control_decelerates_at_mu_g():
    # With slip control the mean deceleration 22 -> 8 m/s is within 10 % below mu g (the peak of the
    # Magic Formula, slightly load dependent via pDx2), no wheel locks and the car stays straight.
    # Without slip control the wheels lock and the deceleration falls to the sliding value (~0.7 mu g).
    veh = VehicleParams()
    decel, locked, sim = _brake_run(True)
    mu_g = veh.mu * GRAVITY
    assert 0.9 * mu_g <= decel <= 1.03 * mu_g
    assert not locked
    assert abs(sim.state.y) < 0.01 and abs(sim.state.theta_s) < 1e-3
    decel_lock, locked_lock, _ = _brake_run(False)
    assert locked_lock
    assert decel_lock < decel - 0.1 * mu_g


@pytest.mark.parametrize('ratio', [0.7, 0.9])
def test_crest_unloads_as_v2_approaches_g_r_plus_h(ratio):
    # On a crest of radius R the CoM moves on radius R + h, so the net normal load at the apex is
    # m (g - v^2/(R + h)). Checked at the apex within 2 % of m g (suspension transient + tire drag).
    veh = VehicleParams()
    R = 80.0
    v_crit = math.sqrt(GRAVITY * (R + veh.com_height))
    v_apex = ratio * v_crit
    s0 = -15.0
    z0 = R * math.cos(s0 / R) - R  # start height; v0 from energy so the apex speed is v_apex
    v0 = math.sqrt(v_apex**2 + 2.0 * GRAVITY * (z0 - 0.0) * -1.0)
    sim = Simulator(CrestSurface(R), veh, SimParams(), State.rolling(s=s0, speed=v0))
    while sim.state.s < 0.0:
        sim.step(DT, Inputs())
    v = math.hypot(sim.state.v1, sim.state.v2)
    assert v == pytest.approx(v_apex, rel=0.01)
    total = sim.outputs().wheel_loads.sum()
    expected = veh.mass * (GRAVITY - v**2 / (R + veh.com_height))
    assert total == pytest.approx(expected, abs=0.02 * veh.mass * GRAVITY)
    assert not [e for e in sim.events if e.kind == 'wheel_lift']


def test_crest_above_critical_speed_reports_wheel_lift():
    veh = VehicleParams()
    R = 80.0
    v_crit = math.sqrt(GRAVITY * (R + veh.com_height))
    sim = Simulator(CrestSurface(R), veh, SimParams(), State.rolling(s=-3.0, speed=1.05 * v_crit))
    while sim.state.s < 5.0:
        sim.step(DT, Inputs())
    lifts = [e for e in sim.events if e.kind == 'wheel_lift']
    assert lifts and lifts[0].t < 0.3
    assert sim.outputs().wheel_loads.max() == 0.0
