"""Sensor noise and bias (nonplanar_sim_bridge.sensors): statistics, determinism per seed, exact pass-through when
off, ground truth untouched, heading noise consistent between the rotation matrix and the quaternion."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from nonplanar_safety.road.surface import PlaneSurface
from nonplanar_safety.vehicle import VehicleParams
from nonplanar_sim_bridge.model import Inputs, Simulator, State
from nonplanar_sim_bridge.params import SimParams, SimParamsError
from nonplanar_sim_bridge.sensors import SensorModel, SensorNoise, SensorNoiseError

#: Samples per statistic. The sample mean of N draws has std sigma / sqrt(N) (0.7 % of sigma); the sample std has
#: a relative std of 1 / sqrt(2 N) (0.5 %): means are checked to 5 sigma / sqrt(N), stds to 3 % (6 of its sigmas).
N = 20_000

NOISE = SensorNoise(
    accel_std=0.2,
    accel_bias=(0.1, -0.05, 0.3),
    gyro_std=0.01,
    gyro_bias=(0.002, 0.0, -0.004),
    position_std=0.5,
    velocity_std=0.05,
    heading_std=0.02,
)


def _outputs(tilt=0.1):
    """Outputs of a car moving and turning on a 10 % incline, with the body pitched (R not about world z alone)."""
    a = math.atan(tilt)
    surf = PlaneSurface(u=(math.cos(a), 0.0, math.sin(a)), w=(0.0, 1.0, 0.0))
    sim = Simulator(surf, VehicleParams(), SimParams(), State.rolling(speed=15.0, theta_s=0.4))
    for _ in range(50):
        sim.step(0.001, Inputs(steer=0.05))
    return sim.outputs()


def _samples(model, out, n=N):
    return [model.measure(out) for _ in range(n)]


def test_noise_statistics_mean_is_the_bias_std_the_configured_std():
    out = _outputs()
    meas = _samples(SensorModel(NOISE, seed=11), out)
    cases = [
        ('proper_acceleration_body', np.array(NOISE.accel_bias), NOISE.accel_std),
        ('angular_rate_body', np.array(NOISE.gyro_bias), NOISE.gyro_std),
        ('position', np.zeros(3), NOISE.position_std),
        ('velocity_body', np.zeros(3), NOISE.velocity_std),
    ]
    for name, bias, std in cases:
        err = np.array([getattr(m, name) for m in meas]) - getattr(out, name)
        np.testing.assert_allclose(err.mean(axis=0), bias, atol=5 * std / math.sqrt(N), err_msg=name)
        np.testing.assert_allclose(err.std(axis=0), std, rtol=0.03, err_msg=name)
    # heading: the yaw error about the world vertical, from R (and the same from the quaternion)
    yaw = np.array(
        [
            math.atan2((m.R_world_body @ out.R_world_body.T)[1, 0], (m.R_world_body @ out.R_world_body.T)[0, 0])
            for m in meas
        ]
    )
    assert abs(yaw.mean()) < 5 * NOISE.heading_std / math.sqrt(N)
    assert yaw.std() == pytest.approx(NOISE.heading_std, rel=0.03)


def test_heading_noise_is_a_yaw_about_the_world_vertical_and_the_quaternion_matches():
    out = _outputs()
    model = SensorModel(SensorNoise(heading_std=0.3), seed=5)
    for _ in range(50):
        m = model.measure(out)
        # the matrix stays a rotation; roll and pitch with respect to gravity are kept (the world z row of R)
        np.testing.assert_allclose(m.R_world_body @ m.R_world_body.T, np.eye(3), atol=1e-12)
        np.testing.assert_allclose(m.R_world_body[2], out.R_world_body[2], atol=1e-12)
        # the quaternion is the matrix's (w >= 0, unit)
        np.testing.assert_allclose(Rotation.from_quat(m.quaternion).as_matrix(), m.R_world_body, atol=1e-12)
        assert m.quaternion[3] >= 0.0 and np.linalg.norm(m.quaternion) == pytest.approx(1.0, abs=1e-12)
        # only the heading group changed
        assert m.position is out.position and m.velocity_body is out.velocity_body


def test_noise_is_deterministic_for_a_seed_and_differs_between_seeds():
    out = _outputs()

    def run(seed):
        model = SensorModel(NOISE, seed=seed)
        return np.array(
            [
                np.concatenate([m.proper_acceleration_body, m.angular_rate_body, m.position, m.quaternion])
                for m in _samples(model, out, 20)
            ]
        )

    np.testing.assert_array_equal(run(3), run(3))
    assert not np.array_equal(run(3), run(4))


def test_no_noise_is_an_exact_pass_through_and_ground_truth_is_never_noisy():
    out = _outputs()
    model = SensorModel(SensorNoise(), seed=1)
    assert all(model.measure(out) is out for _ in range(10))
    # and nothing was drawn: switched on, its stream is a fresh generator's of the same seed
    model.noise = NOISE
    fresh = SensorModel(NOISE, seed=1)
    np.testing.assert_array_equal(model.measure(out).position, fresh.measure(out).position)
    noisy = SensorModel(NOISE, seed=1).measure(out)
    for f in dataclasses.fields(out):
        if f.name in (
            'proper_acceleration_body',
            'angular_rate_body',
            'position',
            'velocity_body',
            'R_world_body',
            'quaternion',
        ):
            assert not np.array_equal(getattr(noisy, f.name), getattr(out, f.name)), f.name
        else:  # wheel loads, slips, tire forces, wheel speeds, s, y, theta_s, events, ...: the same objects
            assert getattr(noisy, f.name) is getattr(out, f.name), f.name


def test_bias_only_draws_nothing_and_adds_the_bias_exactly():
    out = _outputs()
    model = SensorModel(SensorNoise(accel_bias=(0.0, 0.0, 0.5), gyro_bias=(0.01, 0.0, 0.0)), seed=2)
    m1, m2 = model.measure(out), model.measure(out)
    np.testing.assert_array_equal(m1.proper_acceleration_body, out.proper_acceleration_body + (0.0, 0.0, 0.5))
    np.testing.assert_array_equal(m1.angular_rate_body, m2.angular_rate_body)
    assert m1.position is out.position


@pytest.mark.parametrize(
    ('kwargs', 'field'),
    [
        ({'accel_std': -0.1}, 'accel_std'),
        ({'gyro_std': math.nan}, 'gyro_std'),
        ({'heading_std': 4.0}, 'heading_std'),
        ({'position_std': True}, 'position_std'),
        ({'accel_bias': (0.0, 0.0)}, 'accel_bias'),
        ({'gyro_bias': (0.0, math.inf, 0.0)}, 'gyro_bias'),
        ({'accel_bias': (0.0, 0.0, 20.0)}, 'accel_bias'),
    ],
)
def test_bad_noise_is_refused_naming_the_field(kwargs, field):
    with pytest.raises(SensorNoiseError, match=field):
        SensorNoise(**kwargs)
    with pytest.raises(SimParamsError, match=field):
        SimParams.from_mapping({'sensor_noise': kwargs})


def test_sim_params_take_noise_as_a_mapping_and_validate_the_seed():
    sp = SimParams.from_mapping({'sensor_noise': {'accel_std': 0.1, 'heading_std': 0.01}, 'seed': 9})
    assert sp.sensor_noise == SensorNoise(accel_std=0.1, heading_std=0.01) and sp.seed == 9
    assert SimParams().sensor_noise == SensorNoise() and not SimParams().sensor_noise.enabled
    with pytest.raises(SimParamsError, match='bogus'):
        SimParams.from_mapping({'sensor_noise': {'bogus': 1.0}})
    for seed in (-1, 1.5, True, 2**31):
        with pytest.raises(SimParamsError, match='seed'):
            SimParams(seed=seed)
    with pytest.raises(SensorNoiseError, match='seed'):
        SensorModel(NOISE, seed=-3)


def test_wheel_speed_noise_has_its_std_and_leaves_every_other_reading_as_it_was():
    """The wheel speeds draw from a stream of their own: with them on, the IMU and odometry readings of the same
    seed are bit for bit those without them."""
    out = _outputs()
    with_wheels = dataclasses.replace(NOISE, wheel_speed_std=0.1)
    meas = _samples(SensorModel(with_wheels, seed=11), out)
    plain = _samples(SensorModel(NOISE, seed=11), out, n=50)
    err = np.array([m.wheel_speed for m in meas]) - out.wheel_speed
    np.testing.assert_allclose(err.mean(axis=0), 0.0, atol=5 * 0.1 / math.sqrt(N))
    np.testing.assert_allclose(err.std(axis=0), 0.1, rtol=0.03)
    for a, b in zip(meas[:50], plain, strict=True):
        np.testing.assert_array_equal(a.proper_acceleration_body, b.proper_acceleration_body)
        np.testing.assert_array_equal(a.R_world_body, b.R_world_body)
    np.testing.assert_array_equal(plain[0].wheel_speed, out.wheel_speed)
    with pytest.raises(SensorNoiseError, match='wheel_speed_std'):
        SensorNoise(wheel_speed_std=2.0)
