"""Property-based (hypothesis): every parameter set the core accepts gives finite, bounded outputs.

Vehicle and EBD parameters are drawn over their whole declared ranges (``VehicleParams.limits()``,
``EbdParams.limits()``), the combinations the dataclasses refuse (aerodynamic forces beyond the weight fractions)
are skipped. With what remains, the EBD's brake torques and the planner's correction must be finite and within
the actuator limits / the friction budget, whatever the corner of the range.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from nonplanar_safety.ebd import ElectronicBrakeforceDistribution
from nonplanar_safety.ebd_params import EbdParams, EbdParamsError
from nonplanar_safety.planner import BrakingPlanner, PlannerSettings
from nonplanar_safety.road import load_road
from nonplanar_safety.stages import StageConfig
from nonplanar_safety.vehicle import SPEED_CAP, VehicleParams, VehicleParamsError

G = 9.80665
#: Few examples: each EBD example builds an OSQP solver, each planner example a Clarabel problem (~ms each).
SETTINGS = settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])


@st.composite
def vehicles(draw):
    values = {name: draw(st.floats(lo, hi)) for name, (lo, hi) in VehicleParams.limits().items()}
    try:
        return VehicleParams(**values)
    except VehicleParamsError:
        assume(False)


@st.composite
def ebd_params(draw):
    values = {}
    for name, (lo, hi) in EbdParams.limits().items():
        default = getattr(EbdParams(), name)
        if isinstance(default, tuple):
            values[name] = tuple(draw(st.floats(lo, hi)) for _ in default)
        elif isinstance(default, int):
            values[name] = draw(st.integers(int(lo), min(int(hi), 2000)))  # the iteration count: any is valid
        else:
            values[name] = draw(st.floats(lo, hi))
    try:
        return EbdParams(**values)
    except EbdParamsError:
        assume(False)


@SETTINGS
@given(
    vehicle=vehicles(),
    params=ebd_params(),
    decel=st.floats(-15.0, 15.0),
    speed=st.floats(0.0, SPEED_CAP),
    demand=st.floats(0.0, 2.0),
    yaw_share=st.floats(-1.0, 1.0),
)
def test_any_accepted_ebd_parameter_set_gives_finite_torques_within_the_limits(
    vehicle, params, decel, speed, demand, yaw_share
):
    ebd = ElectronicBrakeforceDistribution(vehicle, params)
    target = -demand * vehicle.mass * G  # up to twice the weight: saturation included
    yaw = yaw_share * vehicle.mu * vehicle.mass * G * max(vehicle.half_track_front, vehicle.half_track_rear)
    for k in range(3):
        out = ebd.step(0.01 * k, np.array([-decel, 0.0, G]), np.zeros(3), speed, target, yaw)
        torques = out.allocation.torques
        assert np.isfinite(torques).all(), (vehicle, params)
        # brakes only, each within its actuator limit (1e-6 N m: OSQP's feasibility tolerance times r)
        assert np.all(np.abs(torques) <= np.asarray(params.torque_limits) + 1e-6 + 1e-9 * np.abs(torques))
        assert np.isfinite(out.estimate.contact_loads).all()


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(vehicle=vehicles(), v0=st.floats(0.0, 60.0), driver=st.floats(0.0, 1.0))
def test_any_accepted_vehicle_gives_a_finite_bounded_correction(vehicle, v0, driver):
    """On the flat straight road with 20 stages: the correction F1 - B is finite and the planned F1 stays within
    the friction budget mu (m g + downforce at v0) (relative 1e-6: the solver's tolerance; 200 random vehicles
    reached 1 + 5e-8)."""
    planner = BrakingPlanner(vehicle, StageConfig(horizon=80.0, n_stages=20), PlannerSettings(time_limit=10.0))
    B = -driver * vehicle.mass * G
    result = planner.plan(_ROAD, 0.0, 0.0, 0.0, v0, B)
    assert math.isfinite(result.correction)
    assert np.isfinite(result.F1).all()
    budget = vehicle.mu * (vehicle.mass * G + max(vehicle.lift_coefficient, 0.0) * v0**2)
    assert abs(result.target_force) <= budget * (1.0 + 1e-6), (result.status, result.target_force / budget)


_ROAD = load_road('straight')
