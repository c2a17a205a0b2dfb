"""Plant mismatch in one place: what the simulated car has and the safety system's model does not.

The simulator's own parameters already say everything (:class:`~.params.SimParams`: ``brake_tau``,
``sensor_noise``, ``tire``, ``mu_profile``, ``seed``); :class:`PlantMismatch` names the handful of departures a
robustness case varies, with the values a vehicle engineer would use, and applies them to a ``SimParams``.
Everything is off by default: ``PlantMismatch().apply(sim)`` is the shipped simulator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .params import SimParams, SimParamsError
from .sensors import SensorNoise

__all__ = ['TYPICAL_SENSOR_NOISE', 'PlantMismatch']

#: Sensor errors of a production car's sensors, per 100 Hz sample: an automotive MEMS IMU (accelerometer noise
#: 0.05 m/s^2 and a bias of 0.03 m/s^2 per axis after calibration, gyro noise 0.002 rad/s and a bias of 0.001
#: rad/s), a fused localisation (position 5 cm, velocity 5 cm/s, heading 0.3 deg, white) and wheel-speed sensors
#: of 0.1 rad/s (3 cm/s at the rim: a 48-tooth ABS ring read at 100 Hz).
TYPICAL_SENSOR_NOISE = SensorNoise(
    accel_std=0.05,
    accel_bias=(0.03, -0.03, 0.03),
    gyro_std=0.002,
    gyro_bias=(0.001, -0.001, 0.001),
    position_std=0.05,
    velocity_std=0.05,
    heading_std=math.radians(0.3),
    wheel_speed_std=0.1,
)


@dataclass(frozen=True)
class PlantMismatch:
    """Departures of the plant from the safety system's model.

    Attributes:
        brake_lag: brake actuator first-order time constant [s] (None: the simulator's ``brake_tau``).
        sensor_noise: a :class:`SensorNoise`, True for :data:`TYPICAL_SENSOR_NOISE`, False for none.
        tire_stiffness: factor on the tire's slip stiffnesses (``TireParams.scaled``), 1 = the shipped tire.
        tire_combined: factor on the tire's combined-slip weighting (``TireParams.scaled``), 1 = shipped.
        mu_profile: (s_start, s_end, mu) segments of other adherence (``SimParams.mu_profile``), () = none.
        seed: seed of the sensor noise.
    """

    brake_lag: float | None = None
    sensor_noise: SensorNoise | bool = False
    tire_stiffness: float = 1.0
    tire_combined: float = 1.0
    mu_profile: tuple = ()
    seed: int = 0

    def __post_init__(self):
        if self.brake_lag is not None and not (
            isinstance(self.brake_lag, (int, float)) and math.isfinite(self.brake_lag) and self.brake_lag > 0.0
        ):
            raise SimParamsError(f'mismatch brake_lag must be a finite number > 0 [s] or None, got {self.brake_lag!r}')
        if not isinstance(self.sensor_noise, (SensorNoise, bool)):
            raise SimParamsError(f'mismatch sensor_noise must be a SensorNoise or a bool, got {self.sensor_noise!r}')

    @property
    def noise(self) -> SensorNoise:
        """The sensor noise this mismatch applies."""
        if isinstance(self.sensor_noise, SensorNoise):
            return self.sensor_noise
        return TYPICAL_SENSOR_NOISE if self.sensor_noise else SensorNoise()

    def apply(self, sim: SimParams) -> SimParams:
        """``sim`` with these departures (validated by SimParams)."""
        overrides = {
            'tire': sim.tire.scaled(self.tire_stiffness, self.tire_combined),
            'sensor_noise': self.noise,
            'seed': self.seed,
            'mu_profile': tuple(self.mu_profile),
        }
        if self.brake_lag is not None:
            overrides['brake_tau'] = float(self.brake_lag)
        return sim.replace(**overrides)
