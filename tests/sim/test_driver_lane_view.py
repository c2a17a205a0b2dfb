"""The driver follows the lane the road gives, not the reference line (``driver.lane_preview``), in the ROS-free
loops as in driver_node: it steers to the lane centre with that lane's curvature as feedforward, the loops start
the car on the lane centre, and their lateral offset is measured from it.

The real-map route is CARLA Town06's 18 -> 445 -> 9 in lane -3 (the demo's): the lane centre is 1.75 m left of the
route's y = 0, on a straight of 96 m and then a left turn of 39.3 m radius (reference line).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from nonplanar_safety.vehicle import VehicleParams
from nonplanar_sim_bridge.closed_loop import CaseConfig, run_case
from nonplanar_sim_bridge.driver import lane_centre, lane_preview
from nonplanar_sim_bridge.scenario import cached_road, load_config, run_scenario

ROOT = Path(__file__).resolve().parents[2]
TOWN06 = ROOT / 'tests/data/maps/CARLA__Town06.xodr'
ROUTE = 'road_id=18,445,9 lane=-3'
VEHICLE = ROOT / 'ros2_ws/src/nonplanar_safety/config/vehicle.yaml'
#: The followed lane's centre on the route [m] (half of the 3.5 m lane -3, left of the route's y = 0).
LANE_Y = 1.75


class _Arc:
    """A reference line of constant curvature with a lane at a constant offset (what the helper reads)."""

    def __init__(self, kappa: float, lane_y: float, s_max: float = 100.0):
        self.kappa, self.lane_offset, self.s_max = kappa, lane_y, s_max
        self.asked: list[float] = []

    def curvature(self, s):
        self.asked.append(float(s))
        return self.kappa


@pytest.fixture(scope='module')
def town06():
    return cached_road(str(TOWN06), ROUTE)


def test_lane_curvature_is_the_parallel_curves_closed_form():
    # a circle of radius 1 / kappa; its parallel at y_c (left) has radius 1 / kappa - y_c
    for kappa, y_c in ((0.02, 1.75), (0.02, -1.75), (-0.05, 3.0), (0.0, 2.0)):
        view = lane_preview(_Arc(kappa, y_c), 10.0, 20.0, 0.3)
        expected = 0.0 if kappa == 0.0 else 1.0 / (1.0 / kappa - y_c)
        assert view.curvature == pytest.approx(expected, rel=1e-12, abs=1e-15)
        assert view.y_ref == y_c


def test_preview_station_is_ahead_by_speed_times_preview_and_clipped_at_the_road_end():
    arc = _Arc(0.01, 0.0, s_max=20.0)
    assert lane_preview(arc, 10.0, 20.0, 0.3).curvature == 0.01  # lane on the reference line: its curvature
    lane_preview(arc, 10.0, 20.0, 0.4)
    assert arc.asked == pytest.approx([16.0, 18.0])  # 10 + 20 x 0.3, 10 + 20 x 0.4
    lane_preview(arc, 19.0, 20.0, 0.3)
    assert arc.asked[-1] == 20.0


def test_on_a_real_route_the_lane_view_matches_the_surfaces_geodesic_curvature(town06):
    """Independent: the curvature of the line y = y_c on the road's surface, its heading rate per s over |x_s|
    (``Road.geometry``), on the flat turn of the route. 1e-6 1/m: the surface's partials come from the plan view's
    own evaluation, so the two agree to its rounding (the turn's curvature is 2.5e-2 1/m)."""
    s = np.array([110.0, 120.0, 140.0])
    y = np.asarray(town06.lane_center_y(s), float)
    assert y == pytest.approx(LANE_Y, abs=1e-9)
    g = town06.geometry(s, y)
    geodesic = np.asarray(g.heading_rate_s, float) / np.linalg.norm(np.asarray(g.p.xs, float), axis=-1)
    views = [lane_preview(town06, float(si), 0.0, 0.0) for si in s]
    assert [v.curvature for v in views] == pytest.approx(geodesic, abs=1e-6)
    assert [v.y_ref for v in views] == pytest.approx(y, abs=1e-12)
    assert geodesic.min() > 0.025  # the inside lane of a left turn bends harder than the reference line
    assert lane_centre(town06, 120.0) == pytest.approx(LANE_Y, abs=1e-9)


def _loop_setup():
    plant, sim, driver, loc = load_config()
    return plant, sim, driver, loc, VehicleParams.from_yaml(VEHICLE)


def test_closed_loop_starts_and_stays_on_the_lane_centre_of_a_route(town06):
    """On the route's straight, without braking: the car starts on the lane centre and holds it (5 cm: the
    driver's tracking on a straight, measured 5 mm); the offset in the summary is from the lane centre. With the car
    started at y = 0 (the reference line, another lane) this run was a lane departure at t = 0.001 s."""
    plant, sim, driver, loc, model = _loop_setup()
    config = CaseConfig('straight', speed=20.0, duration=4.0, stop_s=60.0)
    result = run_case(town06, config, plant, sim, driver, loc, model)
    summary = result.summary()
    assert not result.events, summary
    assert result.y[0] == pytest.approx(LANE_Y, abs=1e-12)
    assert np.max(np.abs(result.lane_y)) < 0.05
    assert np.allclose(result.lane_y, result.y - LANE_Y, atol=1e-9)
    assert summary['max_abs_lateral_offset_m'] < 0.05
    assert result.s[-1] > 55.0  # it drove the straight


@pytest.mark.slow  # about 5 s
def test_closed_loop_follows_the_lane_through_the_turn_at_a_moderate_speed(town06):
    """12 m/s through the route's 87 degree left turn (0.40 g at the lane centre, well inside the tires' limit):
    kept in the lane, within 0.3 m of its centre (measured 0.17 m). 0.3 m: the proportional driver's lag through a
    curvature step (the turn has no transition curve) at this lateral acceleration; the lane leaves 0.95 m each
    side."""
    plant, sim, driver, loc, model = _loop_setup()
    hold = {'speed_hold': True, 'speed_target': 12.0}
    config = CaseConfig('turn', speed=12.0, duration=20.0, stop_s=155.0, driver=hold)
    result = run_case(town06, config, plant, sim, driver, loc, model)
    assert not result.events, result.summary()
    assert result.s[-1] > 150.0
    assert 12.0**2 * (1.0 / (1.0 / 2.544e-2 - LANE_Y)) / 9.80665 == pytest.approx(0.40, abs=0.01)
    assert np.max(np.abs(result.lane_y)) < 0.3


def test_scenario_runner_starts_on_the_lane_centre(town06):
    plant, sim, driver, loc, _ = _loop_setup()
    result = run_scenario(town06, plant, sim, driver, speed=15.0, duration=2.0, loc_params=loc)
    assert not result.events
    assert math.isclose(float(result.y[0]), LANE_Y, abs_tol=1e-12)
    assert np.max(np.abs(np.asarray(result.y) - LANE_Y)) < 0.05
