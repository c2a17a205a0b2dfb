"""The friction estimator's lower bound and drop detector on synthetic samples with known answers.

Tolerances: the lower bound is a moving average and a maximum of exact inputs, so it is compared to 1e-12; with
noise, to the filtered noise's 4 sigma (0.05 m/s^2 / sqrt(10 samples) / 9.81 = 0.0051 per sigma).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from nonplanar_safety.friction_estimation import EstimatorError, EstimatorParams, EstimatorSample, FrictionEstimator
from nonplanar_safety.road.surface import GRAVITY
from nonplanar_safety.vehicle import VehicleParams

VEH = VehicleParams(mu=0.9)
DT = 0.01
R = 0.31


def _sample(t, ax=0.0, ay=0.0, v=20.0, yaw_rate=None, slip=(0.0, 0.0, 0.0, 0.0), az=GRAVITY):
    """A car at speed v with specific force (ax, ay, az), turning at yaw rate ay / v (no sideslip) unless given,
    its wheels slipping by ``slip`` on their own ground speeds."""
    r = ay / v if yaw_rate is None else yaw_rate
    y = np.array([VEH.half_track_front, -VEH.half_track_front, VEH.half_track_rear, -VEH.half_track_rear])
    ground = v - r * y
    omega = ground * (1.0 + np.asarray(slip)) / R
    return EstimatorSample(t, (ax, ay, az), r, v, tuple(omega))


def _run(est, n, **kw):
    out = None
    for k in range(n):
        out = est.update(_sample(k * DT, **kw))
    return out


def test_lower_bound_is_the_filtered_utilisation_less_the_margin_over_the_window():
    est = FrictionEstimator(VEH, EstimatorParams(margin=0.05, window=0.5))
    out = _run(est, 50, ax=-0.3 * GRAVITY, ay=0.4 * GRAVITY)  # 0.5 g combined
    assert out.utilisation == pytest.approx(0.5, abs=1e-12) and out.lower_bound == pytest.approx(0.45, abs=1e-12)
    assert out.confidence == 0.0 and out.distance == 0.0 and out.mu == pytest.approx(0.45)
    # the window forgets: 0.7 s later (the window and the filter) at 0.1 g the bound is 0.05
    for k in range(50, 120):
        out = est.update(_sample(k * DT, ax=-0.1 * GRAVITY))
    assert out.lower_bound == pytest.approx(0.05, abs=1e-12)


def test_drag_and_downforce_are_accounted_for():
    veh = VehicleParams(mu=0.9, drag_coefficient=0.4, lift_coefficient=0.5)
    est = FrictionEstimator(veh, EstimatorParams(margin=0.0))
    v = 30.0
    drag, down = 0.4 * v * v / veh.mass, 0.5 * v * v / veh.mass
    # coasting: the accelerometer reads the drag alone, the tires carry nothing longitudinally; it does not see the
    # downforce (tires up, air down), so az is g
    out = _run(est, 20, ax=-drag, v=v, az=GRAVITY)
    assert out.utilisation == pytest.approx(0.0, abs=1e-12)
    # cornering at 0.5 g on top: the tires carry weight plus downforce, so u = 0.5 g / (g + downforce / m)
    est.reset()
    out = _run(est, 20, ax=-drag, ay=0.5 * GRAVITY, v=v, az=GRAVITY)
    assert out.utilisation == pytest.approx(0.5 * GRAVITY / (GRAVITY + down), rel=1e-12)


def test_with_imu_noise_the_bound_stays_below_the_true_utilisation_plus_four_sigma():
    rng = np.random.default_rng(1)
    est = FrictionEstimator(VEH)
    worst = -math.inf
    for k in range(3000):
        ax, ay = -0.2 * GRAVITY + rng.normal(0, 0.05), 0.3 * GRAVITY + rng.normal(0, 0.05)
        worst = max(worst, est.update(_sample(k * DT, ax=ax, ay=ay)).lower_bound)
    true_u = math.hypot(0.2, 0.3)
    assert worst < true_u - 0.05 + 4 * 0.0051  # the margin 0.05 minus the filtered noise's 4 sigma


def test_a_short_slip_spike_is_reported_but_confirms_nothing():
    est = FrictionEstimator(VEH, EstimatorParams(drop_confirm=0.1))
    _run(est, 20, ax=-0.2 * GRAVITY)
    spiky = [est.update(_sample((20 + k) * DT, ax=-0.2 * GRAVITY, slip=(-0.2, 0, 0, 0))) for k in range(5)]
    assert all(o.drop for o in spiky) and not any(o.confirmed for o in spiky)
    assert all(o.confidence == 0.0 for o in spiky)


def test_sustained_slip_beyond_the_linear_tire_confirms_a_drop_at_the_utilisation_reached():
    """Braking at 0.35 g with a wheel slipping 10 %: a linear tire (C_kappa 20) would slip 1.75 %; held 0.1 s it is a
    confirmed drop, the estimate 0.35 with confidence 0.8 over 30 m, held 2 s after the slip stops."""
    p = EstimatorParams()
    est = FrictionEstimator(VEH, p)
    _run(est, 20, ax=-0.35 * GRAVITY)
    outs = [est.update(_sample((20 + k) * DT, ax=-0.35 * GRAVITY, slip=(-0.1, -0.1, -0.05, -0.05))) for k in range(20)]
    first = next(i for i, o in enumerate(outs) if o.confirmed)
    assert first == round(p.drop_confirm / DT)
    o = outs[-1]
    assert o.mu == pytest.approx(0.35, abs=1e-9) and o.confidence == p.drop_confidence and o.distance == p.drop_distance
    t_stop = 39 * DT
    after = [est.update(_sample(t_stop + k * DT, ax=-0.1 * GRAVITY)) for k in range(1, 250)]
    held = [o.confirmed for o in after]
    assert all(held[: round(p.drop_hold / DT) - 2]) and not any(held[round(p.drop_hold / DT) + 1 :])


def test_normal_braking_and_cornering_slip_is_no_drop():
    """0.6 g braking with each wheel slipping as the linear tire does (3 %), and a 0.7 g turn: no detection."""
    est = FrictionEstimator(VEH)
    assert not any(est.update(_sample(k * DT, ax=-0.6 * GRAVITY, slip=(-0.03,) * 4)).drop for k in range(100))
    assert not any(est.update(_sample(1 + k * DT, ay=0.7 * GRAVITY, v=15.0)).drop for k in range(100))


def test_a_sideways_slide_is_a_drop_and_a_banked_turn_is_not():
    est = FrictionEstimator(VEH)
    v, ay = 10.0, 0.4 * GRAVITY
    # sliding: the car turns at 60 % of what its lateral acceleration says (sideslip rate 0.16 rad/s): the leaky
    # sideslip integral r tau (1 - exp(-t / tau)) passes 0.05 rad after 0.384 s, confirmed 0.1 s later
    slide = [est.update(_sample(k * DT, ay=ay, v=v, yaw_rate=0.6 * ay / v)) for k in range(60)]
    first = next(i for i, o in enumerate(slide) if o.confirmed)
    assert first * DT == pytest.approx(0.384 + 0.1, abs=0.02)  # Euler steps of 10 ms
    # a 0.29 rad bank: the specific force has gravity's share in y, the kinematic acceleration is what turns
    est = FrictionEstimator(VEH)
    phi = 0.29
    g_body = (0.0, GRAVITY * math.sin(phi), -GRAVITY * math.cos(phi))
    a_kin = 0.3 * GRAVITY
    f = (0.0, a_kin - g_body[1], -g_body[2])
    wheels = _sample(0.0, ay=a_kin, v=v).wheel_speed  # rolling without slip at yaw rate a_kin / v
    outs = [est.update(EstimatorSample(k * DT, f, a_kin / v, v, wheels, g_body)) for k in range(50)]
    assert not any(o.drop for o in outs)


def test_bad_input_and_parameters_are_refused():
    est = FrictionEstimator(VEH)
    est.update(_sample(1.0))
    with pytest.raises(EstimatorError, match='time went back'):
        est.update(_sample(0.5))
    with pytest.raises(EstimatorError, match='non-finite'):
        est.update(EstimatorSample(2.0, (math.nan, 0, 9.8), 0.0, 10.0, (30.0,) * 4))
    with pytest.raises(EstimatorError, match=r'wheel_speed \(4,\)'):
        est.update(EstimatorSample(2.0, (0, 0, 9.8), 0.0, 10.0, (30.0,) * 3))
    with pytest.raises(EstimatorError, match="'margin' must be a number in"):
        EstimatorParams(margin=-0.1)
