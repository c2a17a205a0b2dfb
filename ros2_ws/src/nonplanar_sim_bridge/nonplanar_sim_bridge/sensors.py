"""Sensor noise and bias on the simulator's outputs (ROS-free): what the controllers see is not the truth.

:class:`SensorNoise` says how wrong each sensor is (all 0 = perfect sensors, the default);
:class:`SensorModel` applies it to a :class:`~nonplanar_sim_bridge.model.SimOutputs` with a seeded
``numpy.random.default_rng`` generator, so a run repeats exactly for a seed.

Noise model (white Gaussian, independent per axis and per call, plus a constant bias):

* accelerometer: ``proper_acceleration_body`` + ``accel_bias`` + N(0, ``accel_std``^2) per body axis;
* gyro: ``angular_rate_body`` + ``gyro_bias`` + N(0, ``gyro_std``^2) per body axis (the odometry's angular
  velocity is this same gyro reading);
* odometry position: ``position`` + N(0, ``position_std``^2) per world axis;
* odometry velocity: ``velocity_body`` + N(0, ``velocity_std``^2) per body axis;
* wheel speeds: ``wheel_speed`` + N(0, ``wheel_speed_std``^2) per wheel [rad/s];
* heading: the body frame turned by e ~ N(0, ``heading_std``^2) about the world vertical (a yaw error: roll
  and pitch with respect to gravity are kept), ``R_world_body`` = Rz(e) R and ``quaternion`` = q_z(e) q
  (w >= 0, as the simulator gives it).

Draws happen only for the terms whose std is > 0, in the order accelerometer (3), gyro (3), position (3),
velocity (3), heading (1); the wheel speeds (4) from a second generator of the same seed. Ground truth (wheel
loads, slips, tire forces, s, y, theta_s, events, ...) is never changed. With every std and bias 0
:meth:`SensorModel.measure` returns the outputs object itself.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from nonplanar_safety.schema import ParamSchema, field_meta

if TYPE_CHECKING:
    from .model import SimOutputs

__all__ = [
    'SensorNoiseError',
    'SensorNoise',
    'SensorModel',
    'MAX_ACCEL_STD',
    'MAX_ACCEL_BIAS',
    'MAX_GYRO_STD',
    'MAX_GYRO_BIAS',
    'MAX_POSITION_STD',
    'MAX_VELOCITY_STD',
    'MAX_HEADING_STD',
    'MAX_WHEEL_SPEED_STD',
    'MAX_SEED',
]

#: Largest accepted accelerometer noise std [m/s^2] and |bias| per axis [m/s^2].
MAX_ACCEL_STD = 10.0
MAX_ACCEL_BIAS = 10.0
#: Largest accepted gyro noise std [rad/s] and |bias| per axis [rad/s].
MAX_GYRO_STD = 1.0
MAX_GYRO_BIAS = 1.0
#: Largest accepted odometry position noise std [m], velocity noise std [m/s], heading noise std [rad].
MAX_POSITION_STD = 100.0
MAX_VELOCITY_STD = 10.0
MAX_HEADING_STD = math.pi
#: Largest wheel-speed noise [rad/s] (1 rad/s is 0.3 m/s at a 0.31 m radius: a broken sensor, not a noisy one).
MAX_WHEEL_SPEED_STD = 1.0
#: Largest accepted seed (the C int range of ROS integer parameters).
MAX_SEED = 2**31 - 1


class SensorNoiseError(ValueError):
    """Invalid sensor noise parameters; the message names the field."""


_AXES = ('x', 'y', 'z')


@dataclass(frozen=True)
class SensorNoise(ParamSchema, error=SensorNoiseError, owner='sensor noise'):
    """Sensor noise (std of white Gaussian noise per axis) and constant biases, SI; all 0 = perfect sensors.

    accel_std [m/s^2], accel_bias (3,) [m/s^2] (body x, y, z): accelerometer (specific force).
    gyro_std [rad/s], gyro_bias (3,) [rad/s] (body x, y, z): gyro.
    position_std [m] (per world axis), velocity_std [m/s] (per body axis), heading_std [rad] (yaw about the
    world vertical): odometry. wheel_speed_std [rad/s]: each wheel-speed sensor. See the module docstring for how
    each is applied.
    """

    accel_std: float = field(default=0.0, metadata=field_meta('', 0.0, MAX_ACCEL_STD))
    accel_bias: tuple = field(
        default=(0.0, 0.0, 0.0), metadata=field_meta('', -MAX_ACCEL_BIAS, MAX_ACCEL_BIAS, labels=_AXES)
    )
    gyro_std: float = field(default=0.0, metadata=field_meta('', 0.0, MAX_GYRO_STD))
    gyro_bias: tuple = field(
        default=(0.0, 0.0, 0.0), metadata=field_meta('', -MAX_GYRO_BIAS, MAX_GYRO_BIAS, labels=_AXES)
    )
    position_std: float = field(default=0.0, metadata=field_meta('', 0.0, MAX_POSITION_STD))
    velocity_std: float = field(default=0.0, metadata=field_meta('', 0.0, MAX_VELOCITY_STD))
    heading_std: float = field(default=0.0, metadata=field_meta('', 0.0, MAX_HEADING_STD))
    wheel_speed_std: float = field(default=0.0, metadata=field_meta('', 0.0, MAX_WHEEL_SPEED_STD))

    @property
    def imu_enabled(self) -> bool:
        """True if the accelerometer or the gyro reading is altered."""
        return bool(self.accel_std or self.gyro_std or any(self.accel_bias) or any(self.gyro_bias))

    @property
    def odometry_enabled(self) -> bool:
        """True if the odometry position, velocity or heading is altered."""
        return bool(self.position_std or self.velocity_std or self.heading_std)

    @property
    def enabled(self) -> bool:
        """True if any sensor reading is altered."""
        return self.imu_enabled or self.odometry_enabled or self.wheel_speed_std > 0.0


class SensorModel:
    """Applies :class:`SensorNoise` to simulator outputs with a generator seeded by ``seed`` (an int >= 0).

    The same seed and the same sequence of :meth:`measure` calls give bit-identical readings. ``noise`` may be
    replaced (e.g. on a parameter change): the generator goes on with its stream.
    """

    def __init__(self, noise: SensorNoise | None = None, seed: int = 0):
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= seed <= MAX_SEED:
            raise SensorNoiseError(f'sensor noise seed must be an integer in [0, {MAX_SEED}], got {seed!r}')
        self.noise = noise if noise is not None else SensorNoise()
        self.seed = int(seed)
        self._rng = np.random.default_rng(self.seed)
        # the wheel speeds draw from a stream of their own: adding them leaves every other reading as it was
        self._wheel_rng = np.random.default_rng([self.seed, 1])

    @property
    def noise(self) -> SensorNoise:
        return self._noise

    @noise.setter
    def noise(self, value: SensorNoise) -> None:
        if not isinstance(value, SensorNoise):
            raise SensorNoiseError(f'noise must be SensorNoise, got {type(value).__name__}')
        self._noise = value

    def measure(self, outputs: SimOutputs) -> SimOutputs:
        """``outputs`` as the sensors report them: a copy with noisy accelerometer, gyro and odometry fields
        (``outputs`` itself when the noise is off). See the module docstring for the model."""
        n = self._noise
        if not n.enabled:
            return outputs
        rng = self._rng
        changes = {}
        if n.imu_enabled:
            acc = np.asarray(outputs.proper_acceleration_body, float) + n.accel_bias
            gyro = np.asarray(outputs.angular_rate_body, float) + n.gyro_bias
            if n.accel_std > 0.0:
                acc = acc + rng.normal(0.0, n.accel_std, 3)
            if n.gyro_std > 0.0:
                gyro = gyro + rng.normal(0.0, n.gyro_std, 3)
            changes['proper_acceleration_body'] = acc
            changes['angular_rate_body'] = gyro
        if n.position_std > 0.0:
            changes['position'] = np.asarray(outputs.position, float) + rng.normal(0.0, n.position_std, 3)
        if n.velocity_std > 0.0:
            changes['velocity_body'] = np.asarray(outputs.velocity_body, float) + rng.normal(0.0, n.velocity_std, 3)
        if n.heading_std > 0.0:
            e = float(rng.normal(0.0, n.heading_std))
            c, s = math.cos(e), math.sin(e)
            rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
            changes['R_world_body'] = rz @ np.asarray(outputs.R_world_body, float)
            changes['quaternion'] = _yaw_times(math.sin(0.5 * e), math.cos(0.5 * e), outputs.quaternion)
        if n.wheel_speed_std > 0.0:
            noise = self._wheel_rng.normal(0.0, n.wheel_speed_std, 4)
            changes['wheel_speed'] = np.asarray(outputs.wheel_speed, float) + noise
        return dataclasses.replace(outputs, **changes)


def _yaw_times(sz: float, cz: float, q) -> np.ndarray:
    """Hamilton product (0, 0, sz, cz) * q of quaternions (x, y, z, w), with w >= 0."""
    x, y, z, w = (float(v) for v in q)
    out = np.array([cz * x - sz * y, cz * y + sz * x, cz * z + sz * w, cz * w - sz * z])
    return -out if out[3] < 0.0 else out
