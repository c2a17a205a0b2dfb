"""Comparison with the independent CommonRoad multi-body model (vehiclemodels.vehicle_dynamics_mb,
parameters_vehicle2) on flat ground: step steer, then braking in the turn.

Parameter mapping (CommonRoad -> ours): total mass m, sprung-mass axle distances a, b, half tracks T/2,
h_cg, I_z, sprung roll/pitch inertias, R_w, I_y_w; Magic Formula coefficients p_cx1, p_dx1, p_ex1,
p_kx1, p_cy1, p_dy1, p_ey1, r_bx1, r_bx2, r_cx1, r_by1, r_by2, r_by3, r_cy1 copied; their cornering
stiffness K_ya = |p_ky1| F_z (linear in load) is reproduced with pKy2 = 100, pKy1 = 50 |p_ky1|
(K_ya = pKy1 Fz0 sin(2 atan(Fz/(pKy2 Fz0))) ~ |p_ky1| Fz within 0.1 %); no load dependence of mu.
Brake torque T_B = m R_w a split T_sb front / (1 - T_sb) rear as in their model; steering angle
fed to our actuator (2 ms lag, no rate limit binding).
Not mappable: their unsprung masses, tire vertical compliance, roll axes and compliant joints, camber
from roll and suspension kinematics (with the camber terms p_dy3, p_hy3, p_vy1, p_vy3 of their tire),
the shifts p_hx1, p_vx1, p_hy1, r_hx1, r_hy1, the curvature factors r_ex1, r_ey1 and the S_Vyk term of
their combined-slip formula. Measured agreement: steady yaw rate and lateral acceleration ~1 %,
speed loss under braking ~1.5 %; the tolerances below leave ~3x margin for the unmapped effects.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

vm = pytest.importorskip('vehiclemodels')

from scipy.integrate import solve_ivp  # noqa: E402
from vehiclemodels.init_mb import init_mb  # noqa: E402
from vehiclemodels.parameters_vehicle2 import parameters_vehicle2  # noqa: E402
from vehiclemodels.vehicle_dynamics_mb import vehicle_dynamics_mb  # noqa: E402

from nonplanar_safety.road.surface import PlaneSurface  # noqa: E402
from nonplanar_safety.vehicle import VehicleParams  # noqa: E402
from nonplanar_sim_bridge.model import Inputs, Simulator, State  # noqa: E402
from nonplanar_sim_bridge.params import SimParams, TireParams  # noqa: E402

V0 = 15.0  # [m/s]
STEER = 0.04  # [rad] road-wheel step (ramped at the CommonRoad steering-rate limit 0.4 rad/s)
STEER_RATE = 0.4
DECEL = 4.0  # [m/s^2] brake demand from t = T_BRAKE
T_BRAKE = 2.0
T_END = 3.0


def _mapped(p):
    t = p.tire
    vehicle = VehicleParams(
        mass=p.m,
        inertia_roll=p.I_Phi_s,
        inertia_pitch=p.I_y_s,
        inertia_yaw=p.I_z,
        l_front=p.a,
        l_rear=p.b,
        half_track_front=0.5 * p.T_f,
        half_track_rear=0.5 * p.T_r,
        com_height=p.h_cg,
    )
    tire = TireParams(
        pCx1=t.p_cx1, pDx1=t.p_dx1, pDx2=0.0, pEx1=t.p_ex1, pKx1=t.p_kx1,
        pCy1=t.p_cy1, pDy1=abs(t.p_dy1), pDy2=0.0, pEy1=t.p_ey1, pKy1=50.0 * abs(t.p_ky1), pKy2=100.0,
        rBx1=t.r_bx1, rBx2=t.r_bx2, rCx1=t.r_cx1, rBy1=t.r_by1, rBy2=t.r_by2, rBy3=t.r_by3, rCy1=t.r_cy1,
    )  # fmt: skip
    sim = SimParams(
        wheel_radius=p.R_w, wheel_inertia=p.I_y_w, tire=tire, slip_control=False,
        brake_tau=0.002, brake_rate=1e6, brake_torque_max=(1e4,) * 4,
        steer_tau=0.002, steer_rate=10.0,
    )  # fmt: skip
    return vehicle, sim


def _steer(t):
    return min(STEER, STEER_RATE * t)


def _run_commonroad(p):
    x0 = init_mb([0.0, 0.0, 0.0, V0, 0.0, 0.0, 0.0], p)

    def f(t, x):
        sv = STEER_RATE if x[2] < STEER else 0.0
        a = -DECEL if t >= T_BRAKE else 0.0
        return vehicle_dynamics_mb(list(x), [sv, a], p)

    ts = np.arange(0.0, T_END + 1e-9, 0.05)
    sol = solve_ivp(f, (0.0, T_END), x0, method='LSODA', t_eval=ts, max_step=0.005, rtol=1e-7, atol=1e-7)
    assert sol.status == 0
    # yaw rate, speed, lateral acceleration ~ r * v (its body-frame derivative terms are small here)
    return ts, sol.y[5], np.hypot(sol.y[3], sol.y[10])


def _run_ours(p, vehicle, sim_params, ts):
    sim = Simulator(PlaneSurface(), vehicle, sim_params, State.rolling(speed=V0, wheel_radius=p.R_w))
    tb_total = vehicle.mass * p.R_w * DECEL
    tb = (0.5 * p.T_sb * tb_total,) * 2 + (0.5 * (1.0 - p.T_sb) * tb_total,) * 2
    r, v, ay = [], [], []
    dt = 0.001
    k = 0
    for t in ts:
        while sim.state.t < t - 1e-9:
            brake = tb if sim.state.t >= T_BRAKE - 1e-9 else (0.0,) * 4
            sim.step(dt, Inputs(steer=_steer(sim.state.t + dt), brake_torque=brake))
            k += 1
        o = sim.outputs()
        r.append(o.angular_rate_body[2])
        v.append(math.hypot(sim.state.v1, sim.state.v2))
        ay.append(o.proper_acceleration_body[1])
    return np.array(r), np.array(v), np.array(ay)


@pytest.fixture(scope='module')
def runs():
    p = parameters_vehicle2()
    vehicle, sim_params = _mapped(p)
    ts, r_cr, v_cr = _run_commonroad(p)
    r, v, ay = _run_ours(p, vehicle, sim_params, ts)
    return ts, (r_cr, v_cr), (r, v, ay)


def test_step_steer_steady_state_agrees_with_commonroad(runs):
    # Steady state before braking (t = 1.5 - 2.0 s): yaw rate and lateral acceleration within 3 %.
    ts, (r_cr, v_cr), (r, v, ay) = runs
    sel = (ts >= 1.5) & (ts < T_BRAKE)
    assert r_cr[sel].mean() > 0.2  # a real turn (a_y ~ 3.5 m/s^2)
    assert r[sel].mean() == pytest.approx(r_cr[sel].mean(), rel=0.03)
    assert ay[sel].mean() == pytest.approx((r_cr * v_cr)[sel].mean(), rel=0.03)
    # transient: yaw-rate history over the first 2 s within 5 % of the steady value (RMS)
    early = ts < T_BRAKE
    assert np.sqrt(np.mean((r[early] - r_cr[early]) ** 2)) < 0.05 * r_cr[sel].mean()


def test_braking_in_turn_agrees_with_commonroad(runs):
    # Braking at 4 m/s^2 in the turn (t = 2 - 3 s): speed loss within 3 % and yaw rate RMS within 8 %
    # of the pre-brake yaw rate (the yaw response to the load shift depends on the unmapped roll axes
    # and camber).
    ts, (r_cr, v_cr), (r, v, ay) = runs
    i0 = np.searchsorted(ts, T_BRAKE)
    dv_cr = v_cr[i0] - v_cr[-1]
    dv = v[i0] - v[-1]
    assert dv_cr > 3.0
    assert dv == pytest.approx(dv_cr, rel=0.03)
    late = ts >= T_BRAKE
    assert np.sqrt(np.mean((r[late] - r_cr[late]) ** 2)) < 0.08 * r_cr[i0]
