"""The planner's margins: friction utilisation and the state predicted at the actuation delay (closed forms)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from nonplanar_safety.margins import (
    MAX_PREDICTION_ACCEL,
    PAPER_MARGINS,
    MarginsError,
    SafetyMargins,
    longitudinal_acceleration,
    predict_state,
)
from nonplanar_safety.road.surface import GRAVITY


def test_the_defaults_are_the_shipped_margins_and_the_paper_has_none():
    assert SafetyMargins() == SafetyMargins(friction_utilisation=0.95, actuation_delay=0.15)
    assert PAPER_MARGINS == SafetyMargins(friction_utilisation=1.0, actuation_delay=0.0)


@pytest.mark.parametrize(
    'kwargs',
    [
        {'friction_utilisation': 0.4},
        {'friction_utilisation': 1.01},
        {'actuation_delay': -0.1},
        {'actuation_delay': math.nan},
        {'actuation_delay': True},
    ],
)
def test_margins_out_of_range_are_refused_naming_the_field(kwargs):
    with pytest.raises(MarginsError, match=next(iter(kwargs))):
        SafetyMargins(**kwargs)


def test_prediction_at_constant_deceleration_is_the_closed_form():
    # 20 m/s braking at 5 m/s^2 for 0.15 s: v = 19.25 m/s, l = 20 * 0.15 - 2.5 * 0.15^2 = 2.94375 m (exact)
    p = predict_state(20.0, -5.0, 0.15)
    assert p.speed == pytest.approx(19.25, abs=1e-12)
    assert p.distance == pytest.approx(2.94375, abs=1e-12)


def test_prediction_stops_at_the_stopping_point_instead_of_reversing():
    # 1 m/s at -5 m/s^2 stops after 0.2 s and 0.1 m; a 0.5 s delay must not drive backwards
    p = predict_state(1.0, -5.0, 0.5)
    assert p.speed == 0.0
    assert p.distance == pytest.approx(0.1, abs=1e-12)


def test_prediction_clips_an_implausible_acceleration():
    p = predict_state(10.0, 1e6, 0.1)
    assert p.speed == pytest.approx(10.0 + MAX_PREDICTION_ACCEL * 0.1, abs=1e-9)


@pytest.mark.parametrize('args', [(math.nan, 0.0, 0.1), (1.0, math.inf, 0.1), (-1.0, 0.0, 0.1), (1.0, 0.0, -0.1)])
def test_prediction_refuses_bad_input(args):
    with pytest.raises(MarginsError):
        predict_state(*args)


@pytest.mark.parametrize('grade_deg', [0.0, 5.0, -8.0])
def test_longitudinal_acceleration_removes_gravity_on_a_grade(grade_deg):
    # A car pitched nose-up by the grade, braking at 3 m/s^2 along its x axis: the accelerometer reads
    # f = a - g_vec in the body frame; the function must give back a_x = -3 m/s^2 (to rounding).
    R = Rotation.from_euler('y', -math.radians(grade_deg)).as_matrix()  # nose up for a positive grade
    a_body = np.array([-3.0, 0.0, 0.0])
    g_body = R.T @ np.array([0.0, 0.0, -GRAVITY])
    f = a_body - g_body
    assert longitudinal_acceleration(f, R) == pytest.approx(-3.0, abs=1e-12)


def test_longitudinal_acceleration_refuses_nan_and_wrong_shapes():
    with pytest.raises(MarginsError):
        longitudinal_acceleration([math.nan, 0.0, 9.8], np.eye(3))
    with pytest.raises(MarginsError):
        longitudinal_acceleration([0.0, 9.8], np.eye(3))
