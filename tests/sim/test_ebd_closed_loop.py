"""EBD in closed loop: the wheel loads estimated from the simulated IMU track the simulator's true loads.

The simulator (suspension, tires, aero drag 0.4 N s^2/m^2) is the plant; the estimator uses the
rigid-body load-transfer model, the controller's vehicle file (no aero) and a filtered gyro
derivative. Stated errors (per wheel, over the run, measured 5-9 N median, 140-160 N p95):
median below 50 N (1.5 % of the mean wheel load) and 95th percentile below 250 N (7.5 %). The
largest errors (up to ~0.9 kN, for a few samples) occur where the U-turn's curvature steps from
0 to 1/25 m^-1: the true pitch/roll rates jump there, which the filtered derivative smooths and the
suspension lags. The total normal load is exact (both sides use the measured specific force).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from nonplanar_safety.road import load_road
from nonplanar_safety.vehicle import VehicleParams
from nonplanar_sim_bridge.closed_loop import CaseConfig, run_case
from nonplanar_sim_bridge.scenario import load_config

VEHICLE = Path(__file__).resolve().parents[2] / 'ros2_ws/src/nonplanar_safety/config/vehicle.yaml'


@pytest.mark.parametrize(
    'case',
    [
        pytest.param(CaseConfig('safety_in_the_off_camber_turn', safety=True, duration=14.0), marks=pytest.mark.slow),
        CaseConfig(
            'driver_braking_hard', driver={'brake_profile': 'impulsive', 'brake_decel': 6.0, 'brake_delay': 0.5}
        ),
    ],
    ids=lambda c: c.name,
)
def test_estimated_loads_track_the_simulators_true_loads(case):
    plant, sim, driver, loc = load_config()
    r = run_case(load_road('uturn'), case, plant, sim, driver, loc, VehicleParams.from_yaml(VEHICLE))
    err = np.abs(r.estimated_loads - r.true_loads)
    assert len(r.t) > 100
    assert np.median(err) < 50.0, np.median(err)
    assert np.percentile(err, 95) < 250.0, np.percentile(err, 95)
    np.testing.assert_allclose(r.estimated_loads.sum(axis=1), r.true_loads.sum(axis=1), atol=1e-6)
    # The estimate sees the load transfer, not just the static split: at least 80 % of the per-wheel
    # longitudinal transfer of a 6 m/s^2 stop, m a h / (2 L) = 917 N, appears in the estimate.
    vp = VehicleParams.from_yaml(VEHICLE)
    assert np.ptp(r.estimated_loads, axis=0).max() > 0.8 * vp.mass * 6.0 * vp.com_height / (2 * vp.wheelbase)
