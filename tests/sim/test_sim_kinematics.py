"""Kinematic consistency: the pose rebuilt from (s, y, theta_s) equals the world-frame integration
of the body velocities and angular rates, on a curved banked surface while the car slides sideways."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from simtest_surfaces import BankedTurnSurface

from nonplanar_safety.vehicle import VehicleParams
from nonplanar_sim_bridge.model import Inputs, Simulator, State
from nonplanar_sim_bridge.params import SimParams


@pytest.mark.parametrize('refresh', [0.0, 0.25], ids=['exact_geometry', 'taylor_patch'])
def test_pose_from_surface_coordinates_matches_world_integration(refresh):
    # Frictionless (tires off): the car slides down the 0.3 rad bank of a R = 30 m turn while yawing,
    # so s_dot, y_dot and theta_s_dot all matter. The cross-sections are skewed by 0.3 rad, so the
    # heading_rate_y term (x_sy, not the print's x_yy, which is 0 here) is non-zero: dropping it
    # makes the attitude error ~3 deg.
    surf = BankedTurnSurface(30.0, 0.3, skew=0.3)
    veh = VehicleParams()
    sp = SimParams(tires_enabled=False, geometry_refresh_distance=refresh)
    sim = Simulator(surf, veh, sp, State(s=0.0, y=0.5, theta_s=0.2, v1=12.0, v2=1.5, w3=0.25))
    dt = 0.001
    o = sim.outputs()
    p = o.position.copy()
    R = Rotation.from_matrix(o.R_world_body)
    v_prev, w_prev, R_prev_m = o.velocity_body, o.angular_rate_body, o.R_world_body
    y_start = o.y
    for _ in range(2000):
        sim.step(dt, Inputs())
        o = sim.outputs()
        # trapezoidal world integration of the body velocity, midpoint rotation update
        p = p + 0.5 * dt * (R_prev_m @ v_prev + o.R_world_body @ o.velocity_body)
        R = R * Rotation.from_rotvec(0.5 * dt * (w_prev + o.angular_rate_body))
        v_prev, w_prev, R_prev_m = o.velocity_body, o.angular_rate_body, o.R_world_body
    assert abs(o.y - y_start) > 3.0, 'the test must exercise sideways motion'
    # Both are first-order-in-dt discretisations of the same kinematics over 2 s / ~25 m:
    # tolerance 2 cm in position and 0.2 deg in attitude (a sign or x_yy error gives metres / degrees).
    assert np.linalg.norm(p - o.position) < 0.02
    ang = (R.inv() * Rotation.from_matrix(o.R_world_body)).magnitude()
    assert ang < np.radians(0.2)


def test_com_stays_at_offset_along_normal():
    # The CoM is at n = com_height along e3 from the surface point (s, y) at every step.
    surf = BankedTurnSurface(30.0, 0.2)
    veh = VehicleParams()
    sim = Simulator(surf, veh, SimParams(), State.rolling(speed=10.0, wheel_radius=0.31))
    for _ in range(200):
        sim.step(0.001, Inputs(steer=0.1))
    o = sim.outputs()
    x = surf.position(np.array(o.s), np.array(o.y))
    np.testing.assert_allclose(o.position, x + veh.com_height * o.R_world_body[:, 2], atol=1e-12)
    np.testing.assert_allclose(o.R_world_body.T @ o.R_world_body, np.eye(3), atol=1e-12)


@pytest.mark.parametrize('road_name', ['uturn', 'crest', 'banked_turn'])
def test_body_frame_is_orthonormal_so_the_quaternion_needs_no_orthogonalization(road_name):
    """rotation_to_quaternion assumes an orthonormal R (scipy's ``assume_valid``); check it along a run that
    steers, brakes and slides on built-in roads (bank, crest, curvature), against scipy's full conversion."""
    from nonplanar_sim_bridge.model import rotation_to_quaternion
    from nonplanar_sim_bridge.scenario import cached_config, cached_road

    road = cached_road(road_name, '')
    veh, sim_params, _, loc = cached_config('')
    sim = Simulator(road, veh, sim_params, State.rolling(s=0.0, y=0.5, speed=20.0, wheel_radius=0.31), loc)
    for k in range(2000):
        sim.step(0.001, Inputs(steer=0.05 * np.sin(k * 0.004), brake_torque=(400.0, 400.0, 250.0, 250.0)))
        if k % 20 == 0:
            o = sim.outputs()
            R = o.R_world_body
            np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
            assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)
            full = Rotation.from_matrix(R).as_quat()
            full = -full if full[3] < 0 else full
            np.testing.assert_allclose(rotation_to_quaternion(R), full, atol=1e-12)
