"""A wet patch in the U-turn: mu 0.4 on s in [90, 110) m of the 25 m, 30 % off-camber arc (s 60..138.5 m), 0.9
elsewhere; the ROS-free closed loop (the nodes' cores), safety system on, a coasting driver from 20 m/s.

Announced in the map (the road's friction records; the simulator takes them as the truth), the planner slows the car
to the patch's limit before it and the car keeps its lane. Not announced (the simulator's mu_profile has the patch,
the map states nothing and the planner's default is 0.9), the planner has no way to know: it plans for 0.9 and the
car leaves the lane in the patch. That is pinned here as what the safety function does without an adherence
estimate.

Bounds: the steady-state limit of the patch with mu 0.4 is 4.69 m/s (``steady_state_limit`` at the lane centre);
the car must not exceed it there by more than 0.1 m/s (the planner plans to 0.95 of mu, 4.57 m/s, and the brake
lags 0.1 s). "Keeps its lane": the CoM within 1 m of the lane centre (the lane is 3.5 m wide, the car 1.8 m).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from nonplanar_safety.limits import stage_coefficients, steady_state_limit
from nonplanar_safety.road import load_road
from nonplanar_safety.road.friction import FrictionProfile
from nonplanar_safety.vehicle import VehicleParams
from nonplanar_sim_bridge.closed_loop import CaseConfig, run_case
from nonplanar_sim_bridge.scenario import load_config

VEHICLE = Path(__file__).resolve().parents[2] / 'ros2_ws/src/nonplanar_safety/config/vehicle.yaml'
PATCH = (90.0, 110.0)
WET, DRY = 0.4, 0.9


@pytest.fixture(scope='module')
def setup():
    plant, sim, driver, loc = load_config()
    model = VehicleParams.from_yaml(VEHICLE).replace(mu=DRY)
    return load_road('uturn'), plant.replace(mu=DRY), sim, driver, loc, model


def _in_patch(r):
    return (r.s >= PATCH[0]) & (r.s < PATCH[1])


def test_the_patch_limit_is_what_the_bounds_say(setup):
    road, _, _, _, _, model = setup
    s = np.linspace(*PATCH, 21)
    v = steady_state_limit(stage_coefficients(road, model, s, road.lane_center_y(s), mu=WET))[0]
    assert v.min() == pytest.approx(4.69, abs=0.01)


@pytest.mark.slow  # about 3.5 s
def test_an_announced_wet_patch_is_slowed_for_and_the_car_keeps_its_lane(setup):
    road, plant, sim, driver, loc, model = setup
    wet = road.with_friction(FrictionProfile(np.array([0.0, PATCH[0], PATCH[1]]), np.array([DRY, WET, DRY])))
    r = run_case(wet, CaseConfig('wet_announced', safety=True, duration=16.0), plant, sim, driver, loc, model)
    summary = r.summary()
    assert not r.events, summary
    assert summary['max_abs_lateral_offset_m'] < 1.0, summary
    assert r.speed[_in_patch(r)].max() < 4.69 + 0.1, summary
    assert r.s[-1] > PATCH[1]  # through the patch, not stopped before it
    assert (r.driver_force == 0.0).all() and summary['max_intervention_N'] > 1000.0


@pytest.mark.slow  # about 2.5 s
def test_an_unannounced_wet_patch_without_an_estimate_ends_in_a_lane_departure_in_the_patch(setup):
    road, plant, sim, driver, loc, model = setup
    truth = sim.replace(mu_profile=((PATCH[0], PATCH[1], WET),))
    r = run_case(road, CaseConfig('wet_unannounced', safety=True, duration=16.0), plant, truth, driver, loc, model)
    first = min(r.events, key=lambda e: e.t)
    s_loss = float(np.interp(first.t, r.t, r.s))
    assert first.kind == 'lane_departure' and PATCH[0] <= s_loss < PATCH[1] + 5.0, r.summary()
    assert r.speed[_in_patch(r)].min() > 8.0  # entered at the dry limit: nothing told the planner
