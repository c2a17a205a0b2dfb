"""The safety function off the nominal case: a plant that is not the planner's model (issue 19's acceptance grid).

ROS-free closed loop (the nodes' cores) on the 30 % off-camber U-turn, mu in {0.4, 0.6, 0.8, 1.0} x v0 in
{16, 20, 24, 28} m/s, with what a real car has and the planner does not know (:data:`MISMATCH`):

* a brake actuator with a 120 ms first-order lag (and the simulator's rate limit),
* IMU noise and bias, odometry noise (seeded),
* tire slip stiffnesses 10 % below the shipped Magic Formula coefficients (the peak, i.e. mu, is the true mu).

The safety system plans with the shipped margins (friction utilisation, actuation delay) and tracks its plan
(wheel inertia in the torque, feedback on the measured longitudinal force).

Which cases are feasible from the start is computed, not listed: the planner at the *true* mu and the plant's
parameters, from the road start at v0, with a horizon over the whole turn and no deadline, finds a plan with
every constraint held (status OPTIMAL). The true limit on the arc is the steady-state limit of the plant at the
true mu along the lane centre (:func:`nonplanar_safety.limits.steady_state_limit`).
"""

from __future__ import annotations

import subprocess
import sys
from functools import cache, lru_cache
from pathlib import Path

import numpy as np
import pytest

from nonplanar_safety.limits import stage_coefficients, steady_state_limit
from nonplanar_safety.planner import BrakingPlanner, PlannerSettings, PlanStatus
from nonplanar_safety.road import load_road
from nonplanar_safety.stages import StageConfig
from nonplanar_safety.vehicle import VehicleParams
from nonplanar_sim_bridge.closed_loop import CaseConfig, SafetySystem, run_case
from nonplanar_sim_bridge.mismatch import PlantMismatch
from nonplanar_sim_bridge.scenario import load_config

pytestmark = pytest.mark.slow

VEHICLE = Path(__file__).resolve().parents[2] / 'ros2_ws/src/nonplanar_safety/config/vehicle.yaml'
MUS = (0.4, 0.6, 0.8, 1.0)
SPEEDS = (16.0, 20.0, 24.0, 28.0)
#: The U-turn's arc: from the end of the 60 m straight to 60 + 25 pi m.
ARC = (60.0, 60.0 + 25.0 * np.pi)
MISMATCH = PlantMismatch(brake_lag=0.12, sensor_noise=True, tire_stiffness=0.9, seed=19)
#: The acceptance bound: the largest speed on the arc at most 1 % above the true limit.
SPEED_TOLERANCE = 0.01
#: The driver alone holds this fraction of the smallest true limit of the turn: a trajectory that needs no braking,
#: below the planner's margin (the 0.95 friction utilisation is 10 % of the limit at mu 0.4 on this off-camber
#: turn) and the 1.2 % dip of the sampled patch's limit at the arc's end (s = 138.5 m, off the 1 m patch grid).
SAFE_FRACTION = 0.8


@lru_cache(maxsize=1)
def _setup():
    plant, sim, driver, loc = load_config()
    return load_road('uturn'), plant, sim, driver, loc, VehicleParams.from_yaml(VEHICLE)


def _true_limit(mu: float, s: np.ndarray) -> np.ndarray:
    road, plant, *_ = _setup()
    y = np.asarray(road.lane_center_y(s), float) * np.ones_like(s)
    v, _ = steady_state_limit(stage_coefficients(road, plant.replace(mu=mu), s, y), v_cap=100.0)
    return v


@cache
def _feasible_from_start(mu: float, v0: float) -> bool:
    road, plant, *_ = _setup()
    planner = BrakingPlanner(
        plant.replace(mu=mu), StageConfig(horizon=150.0, n_stages=300), PlannerSettings(time_limit=None)
    )
    result = planner.plan(road, 0.0, float(road.lane_center_y(0.0)), 0.0, v0, 0.0)
    return result.status is PlanStatus.OPTIMAL


def _run(mu: float, v0: float, safety: bool, mismatch: PlantMismatch = MISMATCH, driver=None):
    road, plant, sim, driver_params, loc, model = _setup()
    case = CaseConfig(f'mu{mu}_v{v0}', speed=v0, safety=safety, duration=60.0, stop_s=ARC[1] + 5.0, driver=driver or {})
    return run_case(
        road,
        case,
        plant.replace(mu=mu),
        mismatch.apply(sim),
        driver_params,
        loc,
        model.replace(mu=mu),
        safety_system=SafetySystem(),
    )


def _arc_speed_ratio(result, mu: float) -> float:
    on = (result.s >= ARC[0]) & (result.s <= ARC[1])
    return float(np.max(result.speed[on] / _true_limit(mu, result.s[on])))


GRID = [(mu, v0) for mu in MUS for v0 in SPEEDS]


@pytest.mark.parametrize(('mu', 'v0'), GRID, ids=[f'mu{mu}-v{v0:g}' for mu, v0 in GRID])
def test_the_safety_system_holds_every_case_that_is_feasible_from_the_start(mu, v0, record_property):
    result = _run(mu, v0, safety=True)
    summary = result.summary()
    if not _feasible_from_start(mu, v0):
        # Infeasible: no braking reaches the turn at its limit. The safety system brakes (the best it can: its soft
        # plan); what it gives is reported in record_property (the closing note lists it) and must beat no system.
        ratio = _arc_speed_ratio(result, mu)
        record_property('infeasible_arc_speed_ratio', round(ratio, 3))
        assert summary['max_intervention_N'] > 0.0, summary
        assert ratio < _arc_speed_ratio(_run(mu, v0, safety=False), mu), summary
        return
    assert not result.events, summary
    assert _arc_speed_ratio(result, mu) <= 1.0 + SPEED_TOLERANCE, summary


@pytest.mark.parametrize(('mu', 'v0'), GRID, ids=[f'mu{mu}-v{v0:g}' for mu, v0 in GRID])
def test_without_the_safety_system_the_same_cases_fail(mu, v0):
    result = _run(mu, v0, safety=False)
    failed = bool(result.events) or _arc_speed_ratio(result, mu) > 1.0 + SPEED_TOLERANCE
    assert failed, result.summary()


@pytest.mark.parametrize('mu', MUS)
def test_a_driver_on_a_safe_trajectory_gets_no_correction(mu):
    # The driver holds SAFE_FRACTION of the smallest true limit of the turn with the drive torque, through the
    # whole turn; no braking is ever needed, so any nonzero correction is a false intervention.
    v_safe = SAFE_FRACTION * float(_true_limit(mu, np.linspace(*ARC, 200)).min())
    result = _run(mu, v_safe, safety=True, driver={'speed_hold': True, 'speed_target': v_safe})
    assert not result.events, result.summary()
    assert result.s[-1] > ARC[1], result.summary()  # it drove the whole turn
    assert np.all(result.intervention == 0.0), float(result.intervention.min())


def test_a_loaded_machine_gives_the_same_outcome_as_an_idle_one():
    """The loop has no wall-clock deadline and seeded noise: with both cores kept busy by two spinning processes
    the run is the same, sample for sample (same machine, same binary: exact equality is the claim)."""
    idle = _run(0.8, 20.0, safety=True)
    spinners = [subprocess.Popen([sys.executable, '-c', 'while True: pass']) for _ in range(2)]
    try:
        loaded = _run(0.8, 20.0, safety=True)
    finally:
        for proc in spinners:
            proc.kill()
            proc.wait(timeout=10)
    for name in ('t', 's', 'y', 'speed', 'intervention'):
        np.testing.assert_array_equal(getattr(loaded, name), getattr(idle, name), err_msg=name)
    assert loaded.plan_status == idle.plan_status
