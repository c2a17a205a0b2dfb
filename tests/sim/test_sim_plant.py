"""The simulated plant against closed forms, and what the planner does not know about it (issue 19): wheel-spin
integration (braking and coasting with wheel inertia), brake actuator lag, tires that differ from the shipped ones,
per-station friction (a wet patch). The sensor noise is in test_sim_sensors.py."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from nonplanar_safety.road.surface import GRAVITY, PlaneSurface
from nonplanar_safety.vehicle import VehicleParams
from nonplanar_sim_bridge.model import Inputs, Simulator, State
from nonplanar_sim_bridge.params import SimParams, SimParamsError, TireParams
from nonplanar_sim_bridge.scenario import default_config_path, load_config
from nonplanar_sim_bridge.tire import cornering_stiffness, magic_formula, slip_stiffness

#: The integration accuracy issue 19 asks for at dt = 1 ms. The closed forms neglect the tire slip: braking at
#: 4 m/s^2 the wheels turn (1 + kappa) times as fast as rolling, kappa -1.7 % front / -3.3 % rear, on a wheel
#: inertia worth 3 % of the mass: the simulator decelerates 0.08 % faster than the formula, which is that slip
#: term. 0.2 % leaves room for it and fails the linearisation in the wheel speed alone (braking 0.8 % weak from
#: 25 m/s, 2.5 % from 12 m/s; 1.5 % of the coasting energy lost, at 1 ms).
CLOSED_FORM_REL = 0.002


def _no_drag():
    return VehicleParams(drag_coefficient=0.0)


@pytest.mark.parametrize('dt', [0.001, 0.0005])
def test_braking_deceleration_includes_the_wheel_inertia(dt):
    # Flat straight road, no drag, no steering, the same brake torque T on each of the 4 wheels, far below locking
    # (no slip control action): per wheel I_w omega_dot = -F_x r - T with omega_dot = a / r (rolling), and
    # m a = 4 F_x, so a = -4 T / r / (m + 4 I_w / r^2). Measured after the brake lag has settled (0.5 s = 12 tau).
    veh = _no_drag()
    sp = SimParams(dt=dt)
    torque = 500.0
    sim = Simulator(PlaneSurface(), veh, sp, State.rolling(speed=25.0, wheel_radius=sp.wheel_radius))
    inputs = Inputs(brake_torque=(torque,) * 4)
    for _ in range(round(0.5 / dt)):
        sim.step(dt, inputs)
    v_a, t_a = sim.state.v1, sim.state.t
    for _ in range(round(1.5 / dt)):
        sim.step(dt, inputs)
    decel = (v_a - sim.state.v1) / (sim.state.t - t_a)
    r, i_w = sp.wheel_radius, sp.wheel_inertia
    expected = 4.0 * torque / r / (veh.mass + 4.0 * i_w / r**2)
    assert not any(sim.state.abs_active) and min(sim.state.omega) > 0.0
    assert decel == pytest.approx(expected, rel=CLOSED_FORM_REL)


@pytest.mark.parametrize('dt', [0.001, 0.0005])
def test_downhill_coasting_turns_height_into_speed_and_wheel_spin(dt):
    # A straight 10 % downhill plane, no drag, no brakes: energy m g dz = (m + 4 I_w / r^2) (v^2 - v0^2) / 2, i.e.
    # v^2 = v0^2 + 2 g dz / (1 + 4 I_w / (m r^2)). The tire model has no rolling resistance and the slip needed to
    # spin the wheels up (F_x ~ 12 N) dissipates ~1e-4 of the gain: the speed gained is checked to 0.2 %.
    a = math.atan(0.1)
    surf = PlaneSurface(u=(math.cos(a), 0.0, -math.sin(a)), w=(0.0, 1.0, 0.0))
    veh = _no_drag()
    sp = SimParams(dt=dt)
    v0 = 10.0
    sim = Simulator(surf, veh, sp, State.rolling(speed=v0, wheel_radius=sp.wheel_radius))
    z0 = sim.outputs().position[2]
    for _ in range(round(5.0 / dt)):
        sim.step(dt, Inputs())
    o = sim.outputs()
    dz = z0 - o.position[2]
    assert dz > 5.0  # it did go down (about 6 m over 62 m)
    r, i_w = sp.wheel_radius, sp.wheel_inertia
    gain = o.velocity_body[0] ** 2 - v0**2
    expected = 2.0 * GRAVITY * dz / (1.0 + 4.0 * i_w / (veh.mass * r * r))
    assert gain == pytest.approx(expected, rel=CLOSED_FORM_REL)
    # the wheels roll with the car (the spin carries its share of the energy)
    np.testing.assert_allclose(sim.state.omega, o.velocity_body[0] / r, rtol=1e-3)


def test_brake_lag_of_120_ms_from_sim_yaml_has_that_time_constant(tmp_path: Path):
    # A 120 ms actuator lag set in a sim YAML file. Step of 600 N m per wheel (rate 5000 N m/s < the 40 000 N m/s
    # limit: no rate limiting), wheels far from locking. First order: 1 - e^-1 = 63.2 % of the step at t = tau,
    # 86.5 % at 2 tau. Tolerance 0.5 % of the step: the Euler step of the lag, (1 - dt/tau)^(tau/dt), differs from
    # e^-1 by 0.15 % of the step at 1 ms.
    data = yaml.safe_load(default_config_path().read_text())
    data['sim']['brake_tau'] = 0.12
    path = tmp_path / 'sim.yaml'
    path.write_text(yaml.safe_dump(data))
    vehicle, sp, _driver, _loc = load_config(path)
    assert sp.brake_tau == 0.12
    sim = Simulator(PlaneSurface(), vehicle, sp, State.rolling(speed=20.0, wheel_radius=sp.wheel_radius))
    step = 600.0
    history = []
    for _ in range(round(0.24 / sp.dt)):
        sim.step(sp.dt, Inputs(brake_torque=(step,) * 4))
        history.append((sim.state.t, list(sim.state.brake_torque)))
    at = {round(t, 6): tb for t, tb in history}
    np.testing.assert_allclose(at[0.12], step * (1.0 - math.exp(-1.0)), atol=0.005 * step)
    np.testing.assert_allclose(at[0.24], step * (1.0 - math.exp(-2.0)), atol=0.005 * step)


def test_brake_rate_limit_ramps_at_the_configured_rate():
    # brake_rate 5000 N m/s with a fast lag (10 ms): a 1000 N m step is rate limited (1000 / 0.01 = 1e5 N m/s
    # wanted) up to ~950 N m, so at 0.1 s the torque is exactly 500 N m (float rounding only).
    sp = SimParams(brake_tau=0.01, brake_rate=5000.0)
    sim = Simulator(PlaneSurface(), VehicleParams(), sp, State.rolling(speed=20.0))
    for _ in range(100):
        sim.step(0.001, Inputs(brake_torque=(1000.0,) * 4))
    np.testing.assert_allclose(sim.state.brake_torque, 500.0, rtol=1e-9)


# ----------------------------------------------------------------------------- tires


@pytest.mark.parametrize('fz', [2000.0, 4000.0, 6000.0])
def test_scaled_tire_changes_the_stiffnesses_not_the_peak(fz):
    tp = TireParams()
    soft = tp.scaled(stiffness=0.9)
    assert tp.scaled() == tp
    assert slip_stiffness(soft, fz) == pytest.approx(0.9 * slip_stiffness(tp, fz), rel=1e-12)
    assert cornering_stiffness(soft, fz) == pytest.approx(0.9 * cornering_stiffness(tp, fz), rel=1e-12)
    kappas = np.linspace(0.0, 0.6, 6001)
    fx_soft = [magic_formula(soft, fz, k, 0.0, 0.8)[0] for k in kappas]
    fx_ref = [magic_formula(tp, fz, k, 0.0, 0.8)[0] for k in kappas]
    # the peak (mu times p_Dx at this load) is kept to the scan's resolution; it is reached at a larger slip
    assert max(fx_soft) == pytest.approx(max(fx_ref), rel=1e-6)
    assert kappas[int(np.argmax(fx_soft))] > kappas[int(np.argmax(fx_ref))]
    alphas = np.linspace(0.0, 0.6, 6001)
    fy_soft = max(magic_formula(soft, fz, 0.0, a, 0.8)[1] for a in alphas)
    assert fy_soft == pytest.approx(max(magic_formula(tp, fz, 0.0, a, 0.8)[1] for a in alphas), rel=1e-6)


def test_scaled_tire_combined_factor_changes_the_combined_slip_only():
    tp = TireParams()
    sharp = tp.scaled(combined=1.5)
    fz = 4000.0
    # pure slip: unchanged (the weighting functions are 1 at zero of the other slip)
    assert magic_formula(sharp, fz, -0.05, 0.0, 1.0) == magic_formula(tp, fz, -0.05, 0.0, 1.0)
    assert magic_formula(sharp, fz, 0.0, 0.05, 1.0)[1] == magic_formula(tp, fz, 0.0, 0.05, 1.0)[1]
    # combined slip: a slip angle takes more of the longitudinal force, a slip ratio more of the lateral force
    fx, fy, _ = magic_formula(tp, fz, -0.05, 0.05, 1.0)
    fx_s, fy_s, _ = magic_formula(sharp, fz, -0.05, 0.05, 1.0)
    assert abs(fx_s) < abs(fx) and abs(fy_s) < abs(fy)
    assert (sharp.rBx1, sharp.rBy1) == (1.5 * tp.rBx1, 1.5 * tp.rBy1)
    assert (sharp.pDx1, sharp.pDy1, sharp.pKx1) == (tp.pDx1, tp.pDy1, tp.pKx1)


@pytest.mark.parametrize('kwargs', [{'stiffness': 0.0}, {'combined': math.nan}, {'stiffness': 50.0}, {'combined': '1'}])
def test_scaled_tire_refuses_bad_factors(kwargs):
    with pytest.raises(SimParamsError, match=next(iter(kwargs))):
        TireParams().scaled(**kwargs)


# ----------------------------------------------------------------------------- friction by station


def test_mu_at_is_the_segment_mu_on_half_open_intervals_else_the_vehicle_mu():
    sp = SimParams(mu_profile=[(50.0, 80.0, 0.3), (10.0, 20.0, 0.5)])
    assert sp.mu_profile == ((10.0, 20.0, 0.5), (50.0, 80.0, 0.3))  # sorted by s_start
    sim = Simulator(PlaneSurface(), VehicleParams(mu=0.9), sp)
    cases = {-5.0: 0.9, 9.999: 0.9, 10.0: 0.5, 19.999: 0.5, 20.0: 0.9, 50.0: 0.3, 79.0: 0.3, 80.0: 0.9, 1e6: 0.9}
    assert {s: sim.mu_at(s) for s in cases} == cases
    assert Simulator(PlaneSurface(), VehicleParams(mu=0.7)).mu_at(12.0) == 0.7  # no profile: the vehicle's mu


@pytest.mark.parametrize(
    ('profile', 'match'),
    [
        ([(10.0, 5.0, 0.3)], 's_start'),
        ([(10.0, 10.0, 0.3)], 's_start'),
        ([(0.0, 10.0, 0.0)], 'mu'),
        ([(0.0, 10.0, 3.5)], 'mu'),
        ([(0.0, math.inf, 0.3)], 'finite'),
        ([(0.0, 10.0, math.nan)], 'finite'),
        ([(0.0, 10.0)], 'segment 0'),
        ([(0.0, 10.0, 0.3), (5.0, 15.0, 0.5)], 'overlap'),
        ('0 10 0.3', 'list'),
        ([(0.0, 1.0, 0.5)] * 101, 'at most'),
    ],
)
def test_bad_mu_profile_is_refused_naming_it(profile, match):
    with pytest.raises(SimParamsError, match='mu_profile') as info:
        SimParams(mu_profile=profile)
    assert match in str(info.value)


def test_each_tire_uses_the_mu_at_its_own_station():
    # CoM at s = 10 m heading along s: the front axle (x = +1.2 m) is on the patch (mu 0.3) from s = 10.5 m, the
    # rear axle (x = -1.5 m) is not. Wheels locked at 10 m/s: every tire force is the Magic Formula at its own
    # load, slip and mu, to rounding.
    veh = VehicleParams()
    sp = SimParams(mu_profile=[(10.5, 100.0, 0.3)], slip_control=False)
    sim = Simulator(PlaneSurface(), veh, sp, State(s=10.0, v1=10.0))
    sim.step(0.001, Inputs(brake_torque=(3000.0, 3000.0, 2000.0, 2000.0)))
    o = sim.outputs()
    for i, mu in enumerate((0.3, 0.3, 1.0, 1.0)):
        fx, fy, _ = magic_formula(sp.tire, o.wheel_loads[i], o.slip_ratio[i], o.slip_angle[i], mu)
        assert o.tire_forces_body[i, 0] == pytest.approx(fx, rel=1e-12, abs=1e-9), i
    assert o.slip_ratio[0] == pytest.approx(-1.0)  # locked: sliding forces, 0.3 vs 1.0 of the load
    assert abs(o.tire_forces_body[0, 0]) < 0.5 * abs(o.tire_forces_body[2, 0])


def _abs_braking_decel(mu_profile, v_hi=18.0, v_lo=8.0):
    """Mean deceleration [m/s^2] from v_hi to v_lo with full brake torque and slip control from 20 m/s at s = 0, and
    the largest total longitudinal tire force over the run divided by m g."""
    veh = VehicleParams()
    sp = SimParams(mu_profile=mu_profile)
    sim = Simulator(PlaneSurface(), veh, sp, State.rolling(speed=20.0))
    t_hi = t_lo = None
    peak = 0.0
    while sim.state.t < 10.0:
        sim.step(0.001, Inputs(brake_torque=(3000.0, 3000.0, 2000.0, 2000.0)))
        peak = max(peak, -float(sim.outputs().tire_forces_body[:, 0].sum()))
        if t_hi is None and sim.state.v1 < v_hi:
            t_hi = sim.state.t
        if sim.state.v1 < v_lo:
            t_lo = sim.state.t
            break
    return (v_hi - v_lo) / (t_lo - t_hi), peak / (veh.mass * GRAVITY)


def test_braking_on_a_wet_patch_decelerates_at_the_patch_mu():
    # Full brake torque with slip control, the whole stop on a patch of mu 0.3 (all four tires on it from the
    # start), and the same with the patch behind the car (the vehicle's mu = 1). The peak braking force is mu m g
    # within 3 % (the Magic Formula's peak mu (pDx1 + pDx2 dfz) Fz: pDx2 with the load transfer, and the
    # suspension's load oscillation, both < 1 %). The mean deceleration 18 -> 8 m/s: within 10 % below mu g on the
    # dry road (as in test_sim_dynamics); on mu 0.3 the slip controller, whose slip target 0.10 lies beyond that
    # tire's peak slip (~0.03: the slip stiffness does not scale with mu), cycles and averages 0.8 mu g: asserted
    # in [0.7, 1.03] mu g, and far below the dry value.
    decel, peak = _abs_braking_decel([(-10.0, 200.0, 0.3)])
    assert peak == pytest.approx(0.3, rel=0.03)
    assert 0.7 * 0.3 * GRAVITY <= decel <= 1.03 * 0.3 * GRAVITY
    decel_dry, peak_dry = _abs_braking_decel([(-100.0, -10.0, 0.3)])
    assert peak_dry == pytest.approx(1.0, rel=0.03)
    assert 0.9 * GRAVITY <= decel_dry <= 1.03 * GRAVITY


@pytest.mark.parametrize(('kwargs', 'field'), [({'brake_tau': 1.5}, 'brake_tau'), ({'brake_rate': 1e9}, 'brake_rate')])
def test_brake_actuator_beyond_its_physical_range_is_refused(kwargs, field):
    with pytest.raises(SimParamsError, match=field):
        SimParams(**kwargs)
