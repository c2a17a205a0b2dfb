"""The paper's result on the 30 % off-camber U-turn, with the ROS-free closed loop (the nodes' cores).

These are outcomes, not tuned numbers: the simulator, the driver, the safety planner and the EBD
run with their shipped parameters (config/sim.yaml, config/vehicle.yaml), from 20 m/s.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from nonplanar_safety.road import load_road
from nonplanar_safety.vehicle import VehicleParams
from nonplanar_sim_bridge.closed_loop import CaseConfig, run_case
from nonplanar_sim_bridge.scenario import load_config

VEHICLE = Path(__file__).resolve().parents[2] / 'ros2_ws/src/nonplanar_safety/config/vehicle.yaml'


@pytest.fixture(scope='module')
def setup():
    plant, sim, driver, loc = load_config()
    return load_road('uturn'), plant, sim, driver, loc, VehicleParams.from_yaml(VEHICLE)


def _run(setup, case):
    road, plant, sim, driver, loc, model = setup
    return run_case(road, case, plant, sim, driver, loc, model)


def test_unassisted_coasting_driver_loses_control(setup):
    r = _run(setup, CaseConfig('coast'))
    assert r.events, r.summary()
    assert r.summary()['loss_of_control_time_s'] > 2.5  # in the turn, not on the straight (turn at s = 60 m)


@pytest.mark.slow  # about 9 s
def test_nonplanar_safety_system_keeps_the_car_in_the_lane_without_driver_braking(setup):
    r = _run(setup, CaseConfig('safety_nonplanar', safety=True, duration=16.0))
    summary = r.summary()
    assert not r.events, summary
    assert summary['max_abs_lateral_offset_m'] < 1.0  # within the 3.5 m lane with margin
    assert summary['max_intervention_N'] > 1000.0  # it did brake, the driver did not
    assert (r.driver_force == 0.0).all()
    # Completed the turn (it ends at s = 60 + 25 pi = 138.5 m); coasting, the turn itself costs speed.
    assert r.s[-1] > 150.0


def test_the_same_system_with_the_planar_road_model_loses_control(setup):
    r = _run(setup, CaseConfig('safety_planar', safety=True, road_model='planar'))
    assert r.events, r.summary()
    assert r.summary()['max_intervention_N'] > 0.0  # it braked, but for a flat road: not enough
