"""The EBD for one vehicle: the wheel-load estimator and the brake allocator chained, what the ebd_node calls per
IMU sample (ROS-free)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from nonplanar_safety.ebd_params import EbdParams
from nonplanar_safety.road.surface import GRAVITY
from nonplanar_safety.vehicle import VehicleParams

from .allocation import BrakeAllocation, BrakeAllocator
from .inputs import checked_scalar
from .load_estimation import LoadEstimate, WheelLoadEstimator, estimate_wheel_loads

__all__ = ['EbdOutput', 'ElectronicBrakeforceDistribution']


@dataclass(frozen=True)
class EbdOutput:
    """One IMU sample's load estimate and the allocation over its contact loads."""

    estimate: LoadEstimate
    allocation: BrakeAllocation


class ElectronicBrakeforceDistribution:
    """Estimator + allocator for one vehicle: what the ebd_node calls per IMU sample."""

    def __init__(self, vehicle: VehicleParams, params: EbdParams | None = None):
        self.vehicle = vehicle
        self.params = params if params is not None else EbdParams()
        self.estimator = WheelLoadEstimator(vehicle, self.params)
        self.allocator = BrakeAllocator(vehicle, self.params)

    def driver_only_torques(self, force_target: float) -> np.ndarray:
        """Brake torques (4,) [N m] >= 0 for ``force_target`` [N] (braking < 0) over the static loads (at rest on
        flat ground), by the documented fallback split, without the estimator's state or the QP: what the node
        commands when its own cycle has failed (the driver's brake still reaches the wheels). The braking wheels
        get the wheel-inertia term as in :meth:`BrakeAllocator.brake_torques`."""
        static = estimate_wheel_loads(self.vehicle, np.array([0.0, 0.0, GRAVITY]), np.zeros(3), np.zeros(3), 0.0)
        forces = self.allocator.fallback_split(
            min(checked_scalar('force_target', force_target), 0.0), static.contact_loads
        )
        return self.allocator.brake_torques(forces)

    def step(
        self,
        t: float,
        accel,
        gyro,
        speed: float,
        force_target: float,
        yaw_moment_target: float = 0.0,
        mu: float | None = None,
        lateral_speed: float = 0.0,
    ) -> EbdOutput:
        """Estimate loads from the IMU sample at ``t`` [s] and allocate ``force_target`` [N] (braking < 0)."""
        est = self.estimator.update(t, accel, gyro, speed, lateral_speed)
        alloc = self.allocator.allocate(force_target, est.contact_loads, est.lateral_force, yaw_moment_target, mu)
        return EbdOutput(est, alloc)
