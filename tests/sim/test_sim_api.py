"""Parameters, YAML, input validation, determinism and low-speed robustness of the simulator."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from nonplanar_safety.road.surface import GRAVITY, PlaneSurface
from nonplanar_safety.vehicle import VehicleParams
from nonplanar_sim_bridge.model import Inputs, SimInputError, Simulator, State
from nonplanar_sim_bridge.params import SimParams, SimParamsError, TireParams
from nonplanar_sim_bridge.scenario import default_config_path, load_config
from nonplanar_sim_bridge.tire import cornering_stiffness, magic_formula, slip_stiffness

DT = 0.001


def test_shipped_yaml_loads_and_matches_dataclass_fields():
    path = default_config_path()
    assert path.is_file()
    vehicle, sim, driver, loc = load_config(path)
    assert isinstance(vehicle, VehicleParams) and vehicle.drag_coefficient > 0.0
    assert sim.dt == 0.001 and sim.tire == TireParams()  # the YAML tire section equals the defaults
    import yaml

    data = yaml.safe_load(path.read_text())
    assert set(data['sim']) == {f for f in SimParams.__dataclass_fields__ if f != 'tire'}
    assert set(data['tire']) == set(TireParams.__dataclass_fields__)


@pytest.mark.parametrize(
    ('kwargs', 'field'),
    [
        ({'dt': 0.01}, 'dt'),
        ({'dt': float('nan')}, 'dt'),
        ({'wheel_radius': -0.3}, 'wheel_radius'),
        ({'suspension_stiffness': (1.0, 2.0, 3.0)}, 'suspension_stiffness'),
        ({'suspension_damping': (1.0, 2.0, 3.0, 0.0)}, 'suspension_damping'),
        ({'slip_control': 1}, 'slip_control'),
        ({'slip_on': 0.05}, 'slip_on'),
        ({'tire': {'pDx1': -1.0}}, 'pDx1'),
        ({'tire': {'bogus': 1.0}}, 'bogus'),
        ({'brake_tau': 'fast'}, 'brake_tau'),
    ],
)
def test_bad_sim_params_raise_naming_the_field(kwargs, field):
    with pytest.raises(SimParamsError, match=field):
        SimParams(**kwargs) if 'tire' not in kwargs else SimParams.from_mapping(kwargs)


def test_unknown_and_malformed_yaml(tmp_path: Path):
    p = tmp_path / 'bad.yaml'
    p.write_text('sim: {dt: 0.001, wheel_radiuss: 0.3}\n')
    with pytest.raises(SimParamsError, match='wheel_radiuss'):
        SimParams.from_yaml(p)
    p.write_text('sim: [1, 2\n')
    with pytest.raises(SimParamsError, match='cannot read'):
        SimParams.from_yaml(p)
    p.write_text('- 1\n- 2\n')
    with pytest.raises(SimParamsError, match='mapping'):
        SimParams.from_yaml(p)
    with pytest.raises(SimParamsError, match='cannot read'):
        SimParams.from_yaml(tmp_path / 'missing.yaml')


def test_bad_inputs_raise_naming_the_field():
    sim = Simulator(PlaneSurface(), VehicleParams(), SimParams(), State.rolling(speed=10.0))
    with pytest.raises(SimInputError, match='steer'):
        sim.step(DT, Inputs(steer=float('nan')))
    with pytest.raises(SimInputError, match='brake_torque'):
        sim.step(DT, Inputs(brake_torque=(0.0, 0.0, 0.0)))
    with pytest.raises(SimInputError, match='drive_torque'):
        sim.step(DT, Inputs(drive_torque=(0.0, float('inf'), 0.0, 0.0)))
    with pytest.raises(SimInputError, match='dt'):
        sim.step(0.01, Inputs())
    with pytest.raises(SimInputError, match='dt'):
        sim.step(-0.001, Inputs())
    with pytest.raises(SimInputError, match='v1'):
        Simulator(PlaneSurface(), VehicleParams(), SimParams(), State(v1=float('nan')))
    assert sim.state.t == 0.0  # nothing was integrated by the rejected calls


def test_deterministic_runs_are_bitwise_identical():
    def run():
        sim = Simulator(PlaneSurface(), VehicleParams(), SimParams(), State.rolling(speed=20.0))
        for k in range(1500):
            sim.step(DT, Inputs(steer=0.1 if k > 100 else 0.0, brake_torque=(800.0,) * 4 if k > 700 else (0.0,) * 4))
        return sim.state

    a, b = run(), run()
    assert a == b


def test_standstill_and_low_speed_are_benign():
    # From 3 m/s with the brakes on the car stops and then stays stopped (no chatter, no blow-up).
    # On a 20 % slope with the brakes held it creeps: below v_reg the regularised slip makes the
    # locked tires viscous, creep = m g sin(a) v_reg / sum(K_xk) ~ 5 mm/s (documented limitation);
    # asserted < 1 cm/s. Rolling with no input at 0.2 m/s the state remains finite and slows down.
    veh = VehicleParams()
    sim = Simulator(PlaneSurface(), veh, SimParams(), State.rolling(speed=3.0))
    for _ in range(3000):
        sim.step(DT, Inputs(brake_torque=(1500.0,) * 4))
    assert abs(sim.state.v1) < 1e-3 and max(abs(w) for w in sim.state.omega) < 1e-2
    a = math.atan(0.2)
    slope = PlaneSurface(u=(math.cos(a), 0.0, math.sin(a)), w=(0.0, 1.0, 0.0))
    sim = Simulator(slope, veh, SimParams(), State())
    for _ in range(2000):
        sim.step(DT, Inputs(brake_torque=(2000.0,) * 4))
    assert abs(sim.state.v1) < 0.01 and abs(sim.state.s) < 0.02
    assert sim.outputs().wheel_loads.sum() == pytest.approx(veh.mass * GRAVITY * math.cos(a), rel=1e-3)
    sim = Simulator(PlaneSurface(), veh, SimParams(), State.rolling(speed=0.2, w3=0.1))
    for _ in range(2000):
        sim.step(DT, Inputs(steer=0.3))
    st = sim.state
    assert all(math.isfinite(v) for v in (st.v1, st.v2, st.w3, *st.omega))
    assert math.hypot(st.v1, st.v2) <= 0.2


def test_outputs_shapes_and_accelerometer_at_rest():
    # At rest on a 10 % incline the accelerometer reads g along the surface normal and the
    # slope component of gravity along body x (-g_b = g sin(a) forward when facing uphill).
    a = math.atan(0.1)
    slope = PlaneSurface(u=(math.cos(a), 0.0, math.sin(a)), w=(0.0, 1.0, 0.0))
    sim = Simulator(slope, VehicleParams(), SimParams(), State())
    for _ in range(1500):
        sim.step(DT, Inputs(brake_torque=(2000.0,) * 4))
    o = sim.outputs()
    assert o.position.shape == (3,) and o.R_world_body.shape == (3, 3) and o.quaternion.shape == (4,)
    assert o.tire_forces_body.shape == (4, 3) and o.wheel_loads.shape == (4,) and o.slip_ratio.shape == (4,)
    np.testing.assert_allclose(
        o.proper_acceleration_body, [GRAVITY * math.sin(a), 0.0, GRAVITY * math.cos(a)], atol=1e-3
    )


def test_tire_pure_slip_limits_and_stiffness():
    tp = TireParams()
    fz = 4000.0
    # initial slopes equal the documented stiffnesses (finite difference, 1e-3 relative)
    h = 1e-6
    assert magic_formula(tp, fz, h, 0.0, 1.0)[0] / h == pytest.approx(slip_stiffness(tp, fz), rel=1e-3)
    assert magic_formula(tp, fz, 0.0, h, 1.0)[1] / h == pytest.approx(cornering_stiffness(tp, fz), rel=1e-3)
    # peak = mu * pD1 * Fz at nominal load (scan the slip), combined slip reduces both forces
    peak_x = max(magic_formula(tp, fz, k, 0.0, 0.8)[0] for k in np.linspace(0.0, 0.5, 501))
    assert peak_x == pytest.approx(0.8 * fz, rel=1e-3)
    fx0, fy0, _ = magic_formula(tp, fz, -0.1, 0.0, 1.0)
    fxc, fyc, _ = magic_formula(tp, fz, -0.1, 0.1, 1.0)
    assert abs(fxc) < abs(fx0) and abs(fyc) < abs(magic_formula(tp, fz, 0.0, 0.1, 1.0)[1])
    assert fy0 == 0.0 and magic_formula(tp, 0.0, 0.1, 0.1, 1.0) == (0.0, 0.0, 0.0)
