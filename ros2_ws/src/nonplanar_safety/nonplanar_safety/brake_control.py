"""The brake path of one IMU sample: planned force, tracking feedback, EBD (ROS-free core).

What ebd_node (and the ROS-free closed loop) do per accelerometer sample, in one place:

1. the planned longitudinal tire force ``F_plan = min(B + c, 0)`` (driver's brake B plus the safety
   correction c, braking < 0; a positive request means no braking),
2. the measured tire force from the accelerometer (:func:`nonplanar_safety.ebd.tire_force`, body x),
3. the tracking feedback u (:class:`~nonplanar_safety.tracking.DecelerationTracker`; off and reset when
   ``track`` is False, e.g. with stale odometry, whose speed the aero term needs),
4. the EBD (load estimate and allocation) of ``min(F_plan + u, 0)``,

and it remembers whether the allocation fell short of its request, which the tracker's anti-windup needs on the
next sample.
"""

from __future__ import annotations

from dataclasses import dataclass

from .ebd import EbdOutput, ElectronicBrakeforceDistribution, tire_force
from .ebd_params import EbdParams
from .tracking import DecelerationTracker, TrackingOutput, TrackingParams
from .vehicle import VehicleParams

__all__ = ['BrakeControlStep', 'TrackedBrakeControl']


@dataclass(frozen=True)
class BrakeControlStep:
    """One sample of the brake path.

    Attributes:
        output: the EBD's load estimate and allocation.
        tracking: the tracker's output, None when tracking was off (and reset) for this sample.
        planned: F_plan [N] (<= 0); measured: the accelerometer's longitudinal tire force [N];
        target: the force given to the allocator, ``min(planned + feedback, 0)`` [N].
    """

    output: EbdOutput
    tracking: TrackingOutput | None
    planned: float
    measured: float
    target: float

    @property
    def feedback(self) -> float:
        """The tracking feedback [N] (0 when off)."""
        return self.tracking.feedback if self.tracking is not None else 0.0


class TrackedBrakeControl:
    """EBD plus tracking feedback for one vehicle (stateful: the EBD's filters, the tracker, the last shortfall).

    ``ebd`` and ``tracker`` are the parts, for diagnostics and resets.
    """

    def __init__(
        self, vehicle: VehicleParams, ebd_params: EbdParams | None = None, tracking_params: TrackingParams | None = None
    ):
        self.vehicle = vehicle
        self.ebd = ElectronicBrakeforceDistribution(vehicle, ebd_params)
        self.tracker = DecelerationTracker(tracking_params)
        self._short = False  # the last allocation gave less braking than it was asked

    def reset_tracking(self) -> None:
        """Feedback off and its state cleared (the next sample starts it afresh)."""
        self.tracker.reset()
        self._short = False

    def step(
        self,
        t: float,
        accel,
        gyro,
        speed: float,
        driver_force: float,
        correction: float,
        yaw_moment_target: float = 0.0,
        lateral_speed: float = 0.0,
        track: bool = True,
    ) -> BrakeControlStep:
        """One IMU sample at ``t`` [s]: specific force ``accel`` (3,) [m/s^2], rate ``gyro`` (3,) [rad/s], body speeds
        [m/s], the driver's B and the safety correction c [N].

        Raises:
            EbdInputError, TrackingInputError: invalid input (the tracker's state is then unchanged; a caller
                that drops the sample should :meth:`reset_tracking`).
        """
        planned = min(driver_force + correction, 0.0)
        measured = float(tire_force(self.vehicle, accel, speed, lateral_speed)[0])
        tracking = None
        if track:
            tracking = self.tracker.update(t, planned, measured, correction, self._short)
        else:
            self.reset_tracking()
        feedback = tracking.feedback if tracking is not None else 0.0
        target = min(planned + feedback, 0.0)
        out = self.ebd.step(t, accel, gyro, speed, target, yaw_moment_target, lateral_speed=lateral_speed)
        alloc = out.allocation
        self._short = alloc.force_achieved - alloc.force_requested > self.ebd.params.saturation_force_tolerance
        return BrakeControlStep(out, tracking, planned, measured, target)
