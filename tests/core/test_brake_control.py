"""TrackedBrakeControl: planned force, tracking feedback and EBD for one IMU sample."""

from __future__ import annotations

import numpy as np
import pytest

from nonplanar_safety.brake_control import TrackedBrakeControl
from nonplanar_safety.ebd import EbdInputError
from nonplanar_safety.road.surface import GRAVITY
from nonplanar_safety.vehicle import VehicleParams

VEH = VehicleParams()
GYRO = np.zeros(3)


def _accel(force: float) -> np.ndarray:
    """Specific force of a car on flat ground whose tires give ``force`` [N] along x (no aero: speed 0 below)."""
    return np.array([force / VEH.mass, 0.0, GRAVITY])


def test_the_driver_alone_is_passed_through_without_feedback():
    c = TrackedBrakeControl(VEH)
    for k in range(50):  # the car brakes 10 % less than asked: no correction, so no feedback
        step = c.step(0.01 * k, _accel(-1800.0), GYRO, 0.0, -2000.0, 0.0)
        assert step.planned == -2000.0 and step.feedback == 0.0 and step.target == -2000.0


def test_with_a_correction_the_feedback_brakes_harder_when_the_car_falls_short():
    c = TrackedBrakeControl(VEH)
    for k in range(200):  # 2 s of a correction of -3 kN that the car achieves only 90 % of
        step = c.step(0.01 * k, _accel(-2700.0), GYRO, 0.0, 0.0, -3000.0)
    assert step.planned == -3000.0
    assert step.feedback < -100.0  # integral action towards more braking
    assert step.target == pytest.approx(step.planned + step.feedback)
    assert abs(step.feedback) <= step.tracking.bound <= 3000.0  # bounded by the correction


def test_tracking_off_resets_and_passes_the_plan():
    c = TrackedBrakeControl(VEH)
    for k in range(100):
        c.step(0.01 * k, _accel(-2700.0), GYRO, 0.0, 0.0, -3000.0)
    step = c.step(1.0, _accel(-2700.0), GYRO, 0.0, 0.0, -3000.0, track=False)
    assert step.tracking is None and step.feedback == 0.0 and step.target == -3000.0
    assert c.tracker.feedback == 0.0


def test_a_positive_request_means_no_braking():
    step = TrackedBrakeControl(VEH).step(0.0, _accel(0.0), GYRO, 0.0, -500.0, 800.0)
    assert step.planned == 0.0 and step.target == 0.0
    assert np.all(step.output.allocation.torques == 0.0)


def test_bad_input_raises_and_leaves_the_tracker_unchanged():
    c = TrackedBrakeControl(VEH)
    for k in range(100):
        c.step(0.01 * k, _accel(-2700.0), GYRO, 0.0, 0.0, -3000.0)
    before = c.tracker.feedback
    with pytest.raises(EbdInputError):
        c.step(1.0, np.array([np.nan, 0.0, GRAVITY]), GYRO, 0.0, 0.0, -3000.0)
    assert c.tracker.feedback == before
