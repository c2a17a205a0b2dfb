"""Loss-of-control detection, the driver model, and the paper's u-turn case end to end."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nonplanar_safety.road.surface import GRAVITY
from nonplanar_safety.vehicle import VehicleParams, wheel_loads
from nonplanar_sim_bridge.driver import Driver, DriverParams, brake_torques_from_force
from nonplanar_sim_bridge.loc import LocParams, LossOfControlDetector, YawRateBand
from nonplanar_sim_bridge.model import Inputs, Simulator, State
from nonplanar_sim_bridge.params import SimParams, SimParamsError
from nonplanar_sim_bridge.scenario import load_config, run_scenario

LOADS = (4000.0,) * 4


def test_detector_lane_departure_threshold():
    det = LossOfControlDetector(LocParams(vehicle_half_width=0.9, lane_margin=0.1), lane_width=3.5)
    det.update(0.0, 0.94, 0.0, 10.0, 0.0, 0.0, 0.0, LOADS)  # limit 1.75 - 0.9 + 0.1 = 0.95
    assert not det.lost
    det.update(0.1, -0.96, 0.0, 10.0, 0.0, 0.0, 0.0, LOADS)
    assert [(e.kind, e.t) for e in det.events] == [('lane_departure', 0.1)]


def test_detector_sideslip_spin_and_lift():
    det = LossOfControlDetector(LocParams())
    beta = math.radians(9.0)
    det.update(0.0, 0.0, 0.0, 10 * math.cos(beta), 10 * math.sin(beta), 0.4, 0.04, LOADS)
    assert not det.lost  # 9 deg < 10 deg; yaw-rate excess 0.4 - 0.4 = 0
    beta = math.radians(11.0)
    det.update(0.5, 0.0, 0.0, 10 * math.cos(beta), -10 * math.sin(beta), 0.4, 0.04, LOADS)
    assert det.events[-1].kind == 'sideslip' and det.events[-1].t == 0.5
    det.update(0.6, 0.0, 0.0, 10.0, 0.0, 1.1, 0.04, LOADS)  # excess 0.7 > 0.6 rad/s
    assert det.events[-1].kind == 'spin' and det.events[-1].detail == 'yaw_rate'
    det2 = LossOfControlDetector(LocParams())
    det2.update(0.0, 0.0, math.radians(46.0), 0.5, 0.0, 0.0, 0.0, LOADS)  # heading error, any speed
    assert det2.events[0].kind == 'spin' and det2.events[0].detail == 'heading'
    det3 = LossOfControlDetector(LocParams(lift_time=0.05))
    t = 0.0
    while t < 0.04:
        det3.update(t, 0.0, 0.0, 10.0, 0.0, 0.0, 0.0, (4000.0, 10.0, 4000.0, 4000.0))
        t += 0.001
    assert not det3.lost  # shorter than lift_time
    det3.update(0.2, 0.0, 0.0, 10.0, 0.0, 0.0, 0.0, LOADS)  # reset by a loaded sample
    for k in range(60):
        det3.update(0.3 + 0.001 * k, 0.0, 0.0, 10.0, 0.0, 0.0, 0.0, (4000.0, 10.0, 4000.0, 4000.0))
    assert det3.events[0].kind == 'wheel_lift' and det3.events[0].detail == 'fr'
    assert det3.events[0].t == pytest.approx(0.35, abs=1.5e-3)


#: CARLA Town07 road 39 -> 57 as the band sees it: an arc of 0.0446 1/m up to s = 205.5 m, a 2 m line, an arc of
#: 0.0562 1/m from s = 207.5 m (heading rate per unit s, sampled every YawRateBand.STEP)
ARC_LINE_ARC = np.arange(200.0, 215.0 + 1e-9, YawRateBand.STEP)
ARC_LINE_ARC_RATE = np.where(ARC_LINE_ARC < 205.5, 0.0446, np.where(ARC_LINE_ARC < 207.5, 0.0, 0.0562))


def test_yaw_rate_band_spans_the_heading_rate_near_the_car():
    band = YawRateBand(ARC_LINE_ARC, ARC_LINE_ARC_RATE)
    assert band.band(206.5, 0.5) == (0.0, 0.0)  # on the line, 0.5 m either side
    assert band.band(206.5, 5.65) == (0.0, 0.0562)  # both arcs within 5.65 m (0.5 s at 11.3 m/s)
    assert band.band(202.0, 1.0) == (0.0446, 0.0446)
    assert band.band(199.0, 0.1) == (0.0446, 0.0446)  # before the samples: the nearest one
    with pytest.raises(ValueError, match='1-D of the same length'):
        YawRateBand(np.zeros(3), np.zeros(2))


def test_spin_is_measured_from_the_band_not_the_point():
    """The car of the Town07 run (11.3 m/s, yaw rate 0.635 rad/s, the 0.0562 1/m arc's) on the 2 m line between the
    arcs: measured from the line's zero curvature it would be a 0.635 rad/s excess, a spin; the band over the 5.65 m
    it covers in yaw_window_time spans both arcs, so the excess is 0. A yaw rate 0.7 rad/s above the band's top is a
    spin, reported with its excess over the band's edge."""
    v, w3 = 11.3, 11.3 * 0.0562
    params = LocParams()
    band = YawRateBand(ARC_LINE_ARC, ARC_LINE_ARC_RATE).band(206.5, v * params.yaw_window_time)
    pointwise = LossOfControlDetector(params)
    pointwise.update(0.0, 0.0, 0.0, v, 0.0, w3, 0.0, LOADS)
    assert [e.kind for e in pointwise.events] == ['spin']  # the check without the band
    det = LossOfControlDetector(params)
    det.update(0.0, 0.0, 0.0, v, 0.0, w3, 0.0, LOADS, curvature_band=band)
    assert not det.lost
    det.update(0.1, 0.0, 0.0, v, 0.0, v * 0.0562 + 0.7, 0.0, LOADS, curvature_band=band)
    assert det.events[0].kind == 'spin' and det.events[0].value == pytest.approx(0.7, abs=1e-12)
    det = LossOfControlDetector(params)
    det.update(0.0, 0.0, 0.0, v, 0.0, -0.65, 0.0, LOADS, curvature_band=band)  # turning the other way
    assert det.events[0].kind == 'spin' and det.events[0].value == pytest.approx(-0.65, abs=1e-12)


def test_driver_brake_profiles_and_sign():
    veh = VehicleParams()
    none = Driver(DriverParams(), veh)
    assert none.brake_force(5.0) == 0.0
    imp = Driver(DriverParams(brake_profile='impulsive', brake_decel=6.0, brake_delay=1.0, brake_duration=2.0), veh)
    assert imp.brake_force(0.99) == 0.0
    assert imp.brake_force(1.0) == pytest.approx(-6.0 * veh.mass)
    assert imp.brake_force(3.0) == 0.0
    const = Driver(DriverParams(brake_profile='constant', brake_force=-3000.0), veh)
    assert const.brake_force(0.0) == -3000.0
    with pytest.raises(SimParamsError, match='brake_force'):
        DriverParams(brake_force=100.0)
    with pytest.raises(SimParamsError, match='brake_profile'):
        DriverParams(brake_profile='sometimes')
    with pytest.raises(SimParamsError, match='theta_s'):
        none.update(0.0, 0.01, 0.0, float('nan'), 10.0)


def test_driver_steering_signs_and_feedforward():
    veh = VehicleParams()
    d = Driver(DriverParams(k_i=0.0), veh)
    assert d.update(0.0, 0.01, 0.5, 0.0, 10.0).steer < 0.0  # left of centre -> steer right
    assert d.update(0.0, 0.01, 0.0, 0.2, 10.0).steer < 0.0  # pointing left -> steer right
    assert d.update(0.0, 0.01, 0.0, 0.0, 10.0, curvature_preview=0.04).steer == pytest.approx(veh.wheelbase * 0.04)


def test_default_brake_split_by_static_load():
    veh, sp = VehicleParams(), SimParams()
    tq = brake_torques_from_force(-6000.0, veh, sp)
    static = wheel_loads(veh, veh.mass * GRAVITY, 0.0, 0.0)
    assert sum(tq) == pytest.approx(6000.0 * sp.wheel_radius)
    assert tq[0] / tq[2] == pytest.approx(static[0] / static[2])
    assert brake_torques_from_force(500.0, veh, sp) == [0.0] * 4


@pytest.fixture(scope='module')
def uturn():
    road_mod = pytest.importorskip('nonplanar_safety.road')
    return road_mod.load_road('uturn', {'radius': 25})


def test_uturn_unbraked_20_mps_loses_control_and_slow_car_does_not(uturn):
    # The paper's case: R 25 m, 30 % off-camber. Steady friction limit on the bank
    # v^2/R <= g (mu cos(phi) - sin(phi)) / (cos(phi) + mu sin(phi)) gives ~11.5 m/s; at 20 m/s the
    # unbraked PI lane keeper must lose control, at 11 m/s it must not.
    vehicle, sim, driver, loc = load_config()
    fast = run_scenario(uturn, vehicle, sim, driver, 20.0, 8.0, loc)
    assert fast.lost_control
    assert fast.events[0].t > 2.5  # on the turn (reached after ~58 m), not on the straight
    slow = run_scenario(uturn, vehicle, sim, driver, 11.0, 10.0, loc)
    assert not slow.lost_control
    assert max(abs(slow.y)) < 0.5


def test_uturn_immediate_driver_brake_keeps_control(uturn):
    # Driver brakes at 6 m/s^2 from t = 0 for 1.6 s (20 -> ~10.5 m/s before the turn): no loss of control.
    vehicle, sim, driver, loc = load_config()
    drv = driver.replace(brake_profile='impulsive', brake_decel=6.0, brake_delay=0.0, brake_duration=1.6)
    res = run_scenario(uturn, vehicle, sim, drv, 20.0, 8.0, loc)
    assert not res.lost_control
    assert res.speed[res.s > 60.0].max() < 12.0


def test_driver_localizer_tolerance_keeps_the_pose_exact_with_one_newton_step():
    """driver_node localizes with LOCALIZER_TOL: after the cold start each odometry message takes one Newton
    step from the constant-velocity prediction, and the pose still matches the simulator's own (s, y, theta_s)
    to 1e-8 along a drive that steers and brakes through the uturn."""
    from nonplanar_safety.road import Localizer
    from nonplanar_sim_bridge.nodes.driver_node import LOCALIZER_TOL
    from nonplanar_sim_bridge.scenario import cached_config, cached_road

    road = cached_road('uturn', '')
    veh, sim_params, _, loc = cached_config('')
    sim = Simulator(road, veh, sim_params, State.rolling(s=0.0, y=0.3, speed=20.0, wheel_radius=0.31), loc)
    localizer = Localizer(road, half_width=road.half_width, tol=LOCALIZER_TOL)
    iterations = []
    for k in range(300):  # 3 s at the 100 Hz odometry rate
        for _ in range(10):
            sim.step(0.001, Inputs(steer=0.04 if k > 100 else 0.0, brake_torque=(500.0, 500.0, 300.0, 300.0)))
        o = sim.outputs()
        pose = localizer.update(o.position, o.R_world_body)
        iterations.append(localizer.iterations)
        assert abs(pose.s - o.s) < 1e-8 and abs(pose.y - o.y) < 1e-8 and abs(pose.theta_s - o.theta_s) < 1e-8
    assert localizer.used_global is False
    assert max(iterations[2:]) == 1


def test_lane_departure_is_measured_from_the_lane_the_road_gives():
    """A car on the centre of a lane that is off the reference line is in its lane: the detector takes the lane
    centre from the road (lane_offset; lane profiles along s: at each step), not y = 0."""
    from pathlib import Path

    from nonplanar_safety.road import load_road

    mountain = Path(__file__).resolve().parents[2] / 'ros2_ws/src/nonplanar_safety/config/roads/mountain_s_curve.yaml'
    road = load_road(mountain)  # lane centre at y = -1.75 m
    sim = Simulator(road, VehicleParams(), None, State.rolling(s=5.0, y=-1.75, speed=5.0, wheel_radius=0.31))
    for _ in range(200):  # 1 m
        sim.step(1e-3, Inputs())
    assert not any(e.kind == 'lane_departure' for e in sim.events)
    det = LossOfControlDetector(LocParams(vehicle_half_width=0.9, lane_margin=0.1), lane_width=3.5)
    det.update(0.0, 1.0, 0.0, 10.0, 0.0, 0.0, 0.0, [4000.0] * 4, lane=(1.75, 3.5))  # 0.75 m from its centre
    assert not det.events
    det.update(0.1, 0.2, 0.0, 10.0, 0.0, 0.0, 0.0, [4000.0] * 4, lane=(1.75, 3.5))  # 1.55 m > 1.75 - 0.9 + 0.1
    assert [e.kind for e in det.events] == ['lane_departure']
