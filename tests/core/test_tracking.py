"""DecelerationTracker (nonplanar_safety.tracking) on a first-order brake plant, ROS-free.

The plant is the brake actuator of the simulator under test: a first-order lag of TAU = 0.12 s from the commanded
to the achieved tire force, sampled at the EBD's 100 Hz; its gain error stands for the model errors (tire,
brake, wheel inertia) the feedback is there to remove. Everything is deterministic arithmetic, so the tolerances
are about the control behaviour (stated per assertion), not round-off.
"""

from __future__ import annotations

import math

import pytest

from nonplanar_safety.tracking import (
    DecelerationTracker,
    TrackingInputError,
    TrackingOutput,
    TrackingParams,
    TrackingParamsError,
)

TAU = 0.12  # [s] brake actuator lag
DT = 0.01  # [s] EBD period (100 Hz IMU)
PLAN = -6000.0  # [N] planned force B + c (0.41 g for 1500 kg)
NOMINAL = TrackingParams(reference_time_constant=TAU)  # the defaults, with the reference at the plant's lag


class LagPlant:
    """Achieved force y: first-order lag of gain * command, optionally limited to ``floor`` (most braking)."""

    def __init__(self, gain: float, y0: float = 0.0, floor: float = -math.inf):
        self.gain, self.y, self.floor = gain, y0, floor

    def step(self, command: float) -> float:
        self.y += -math.expm1(-DT / TAU) * (self.gain * command - self.y)
        self.y = max(self.y, self.floor)
        return self.y


def run(tracker, plant, seconds, plan, correction, t0=0.0, saturated=lambda y, cmd: False):
    """Closed loop for ``seconds``: each sample measures the plant, updates the tracker, commands plan + u.
    Returns (times, measured forces, outputs)."""
    ts, ys, outs = [], [], []
    cmd = plan
    for k in range(round(seconds / DT)):
        t = t0 + k * DT
        y = plant.y
        out = tracker.update(t, plan, y, correction, saturated(y, cmd))
        cmd = plan + out.feedback
        plant.step(cmd)
        ts.append(t)
        ys.append(y)
        outs.append(out)
    return ts, ys, outs


def test_gain_error_of_minus_10_percent_is_removed():
    """Without feedback the car brakes 10 % (600 N) less than planned. The loop's pole is near -K/T_i = -1.8/s, so
    the error is below 1 % of the plan (60 N) within 2.0 s of the step (1.3 s for the pole, 0.7 s for the lag and
    the reference) and below 0.1 % after 5 s; the bound (0.3 x 6000 + 200 = 2000 N) is never reached."""
    plant = LagPlant(0.9)
    ts, ys, outs = run(DecelerationTracker(NOMINAL), plant, 6.0, PLAN, PLAN)
    open_loop_error = PLAN * (1 - 0.9)
    assert open_loop_error == pytest.approx(-600.0)
    late = [abs(y - PLAN) for t, y in zip(ts, ys, strict=True) if t >= 2.0]
    assert max(late) < 0.01 * abs(PLAN), max(late)
    assert abs(ys[-1] - PLAN) < 0.001 * abs(PLAN), ys[-1]
    assert all(o.active and not o.at_bound for o in outs[1:])
    # The feedback settles at what the gain error needs: u = PLAN (1/0.9 - 1) = -667 N (within 1 N).
    assert outs[-1].feedback == pytest.approx(PLAN * (1 / 0.9 - 1), abs=1.0)


def test_reference_model_keeps_the_actuator_lag_out_of_the_integrator():
    """A perfect plant (gain 1, the nominal lag): comparing with the plan through the lag leaves nothing to
    integrate (|u| < 1 N on a 6 kN step); comparing with the plan itself (reference_time_constant 0) integrates
    the lag (up to PLAN TAU / T_i = 1.4 kN; 1.0 kN measured): more than 10 % of the step, and the force overshoots
    the plan by more than 5 % (0.76 kN measured)."""
    _, _, with_ref = run(DecelerationTracker(NOMINAL), LagPlant(1.0), 3.0, PLAN, PLAN)
    assert max(abs(o.feedback) for o in with_ref) < 1.0
    _, ys, without = run(
        DecelerationTracker(TrackingParams(reference_time_constant=0.0)), LagPlant(1.0), 3.0, PLAN, PLAN
    )
    assert max(abs(o.feedback) for o in without) > 0.1 * abs(PLAN)
    assert min(ys) < PLAN - 0.05 * abs(PLAN)  # overshoot of more than 5 % of the step


def test_a_reference_faster_than_the_actuator_errs_towards_braking():
    """The default reference lag (0.04 s) against the 0.12 s plant: at the 6 kN step the feedback adds braking
    (u < 0 only), about PLAN (0.12 - 0.04) / T_i at most (0.96 kN; 0.70 kN measured), so the force overshoots the
    plan by less than 10 % (8.6 % measured) and is back within 1 % after 3 s. A reference slower than the actuator
    would do the opposite: less braking than planned right after the step."""
    assert TrackingParams().reference_time_constant == 0.04
    ts, ys, outs = run(DecelerationTracker(), LagPlant(1.0), 4.0, PLAN, PLAN)
    assert max(o.feedback for o in outs) <= 0.0
    assert min(o.feedback for o in outs) >= PLAN * (TAU - 0.04) / 0.5
    assert min(ys) >= PLAN * 1.10
    assert max(abs(y - PLAN) for t, y in zip(ts, ys, strict=True) if t >= 3.0) < 0.01 * abs(PLAN)


def test_the_bound_holds():
    """A plant at half the gain needs u = PLAN, far more than the bound min(0.3 |c| + 200, |c|): the feedback
    stays within it (clamped: to 1e-9 N) and reports at_bound; with a small correction the bound is |c| itself."""
    for correction, bound in ((PLAN, 0.3 * 6000 + 200), (-100.0, 100.0)):
        _, _, outs = run(DecelerationTracker(NOMINAL), LagPlant(0.5), 5.0, PLAN, correction)
        assert max(abs(o.feedback) for o in outs) <= bound + 1e-9
        assert outs[-1].feedback == pytest.approx(-bound, abs=1e-9) and outs[-1].at_bound
        assert outs[-1].bound == pytest.approx(bound)
        assert outs[-1].state == 'at_bound'
    # The other direction: an over-braking plant (gain 1.5) cannot make the feedback cancel the driver's brake.
    _, _, outs = run(DecelerationTracker(NOMINAL), LagPlant(1.5), 5.0, PLAN, -100.0)
    assert max(o.feedback for o in outs) <= 100.0 + 1e-9  # c + u <= 0: B untouched


def test_anti_windup_after_a_long_saturation():
    """The tire gives at most 3 kN for 5 s while 6 kN are planned, then the plan drops to 2 kN (in reach).

    Overshoot: braking beyond what the plant gives with no feedback from the same state (it starts at the 3 kN
    limit and lags down to 2 kN). Reported (saturated=True): no integration towards more braking and the reference
    held at the achieved force, so the overshoot is below 1 % of the new plan (20 N). Not reported (the tire limit
    is invisible): the state is clamped at the bound, which shrinks with the correction to 0.3 x 2000 + 200 =
    800 N, so the overshoot is at most that (0.4 of the plan) and is gone (below 2 %, 40 N) within 3 s; without
    the clamp the integral would have wound to 5 s x 3 kN / 0.5 s = 30 kN."""
    low = -2000.0
    for reported, max_overshoot in ((True, 0.01), (False, 0.4)):
        tracker = DecelerationTracker(NOMINAL)
        plant = LagPlant(1.0, floor=-3000.0)
        sat = (lambda y, cmd: y <= -3000.0 + 1e-6) if reported else (lambda y, cmd: False)
        _, _, outs = run(tracker, plant, 5.0, PLAN, PLAN, saturated=sat)
        if reported:
            assert all(abs(o.feedback) < 1.0 for o in outs) and any(o.held for o in outs)
        else:
            assert outs[-1].feedback == pytest.approx(-2000.0)  # at the bound, no further
        plant.floor = -math.inf
        free = LagPlant(1.0, y0=plant.y)
        ts, ys, _ = run(tracker, plant, 4.0, low, low, t0=5.0)
        open_loop = [free.y] + [free.step(low) for _ in ys[1:]]
        overshoot = max(0.0, max(f - y for f, y in zip(open_loop, ys, strict=True)))
        assert overshoot <= max_overshoot * abs(low) + 1e-9, overshoot
        late = [abs(y - low) for t, y in zip(ts, ys, strict=True) if t >= 8.0]
        assert max(late) < 0.02 * abs(low), max(late)


def test_zero_output_and_reset_when_the_correction_is_zero():
    """No braking correction (c = 0, or c > 0): the feedback is exactly 0 whatever the measurement (the driver's
    brake alone is never modified) and the integral is reset: a new correction starts from 0."""
    tracker = DecelerationTracker(NOMINAL)
    run(tracker, LagPlant(0.5), 2.0, PLAN, PLAN)
    assert tracker.feedback < -100.0
    for k, c in enumerate((0.0, 0.0, 50.0, 0.0)):
        out = tracker.update(2.0 + k * DT, PLAN, 0.0, c)
        assert out.feedback == 0.0 and not out.active and out.state == 'off'
    assert tracker.feedback == 0.0
    out = tracker.update(2.05, PLAN, PLAN, PLAN)
    assert out.active and abs(out.feedback) < 0.05 * 2000.0  # one step from 0, not the old integral


def test_feedback_fades_with_the_correction():
    """As the correction ramps down to 0 the bound pulls the feedback down with it: |u| <= b(c) on every sample
    and no step larger than the bound's own change plus one integration step (at most 2 % of the plan here)."""
    tracker = DecelerationTracker(NOMINAL)
    run(tracker, LagPlant(0.5), 3.0, PLAN, PLAN)
    prev = tracker.feedback
    for k in range(101):
        c = PLAN * (1 - k / 100)
        out = tracker.update(3.0 + k * DT, c, 0.5 * c, c)
        assert abs(out.feedback) <= tracker.bound(c) + 1e-9
        assert abs(out.feedback - prev) <= 0.02 * abs(PLAN)
        prev = out.feedback
    assert prev == 0.0


def test_reset_on_time_going_backwards_and_on_a_gap():
    for t_next, why in ((0.5, 'backwards'), (2.0 + 0.3, 'gap')):
        tracker = DecelerationTracker(NOMINAL)
        run(tracker, LagPlant(0.5), 2.0, PLAN, PLAN)
        assert tracker.feedback < -100.0
        out = tracker.update(t_next, PLAN, 0.5 * PLAN, PLAN)
        assert out.feedback == 0.0 and not out.active and why in out.reset
        # and it runs again from there
        out = tracker.update(t_next + DT, PLAN, 0.5 * PLAN, PLAN)
        assert out.active and out.feedback < 0.0


def test_duplicate_stamp_changes_nothing():
    tracker = DecelerationTracker(NOMINAL)
    run(tracker, LagPlant(0.5), 1.0, PLAN, PLAN)
    u = tracker.feedback
    out = tracker.update(1.0 - DT, PLAN, 0.0, PLAN)  # the last sample's stamp again
    assert out.feedback == u


@pytest.mark.parametrize('field', ['t', 'force_target', 'measured_force', 'correction'])
@pytest.mark.parametrize('bad', [math.nan, math.inf, 'x', None])
def test_non_finite_input_is_rejected_and_the_state_is_kept(field, bad):
    tracker = DecelerationTracker(NOMINAL)
    run(tracker, LagPlant(0.5), 1.0, PLAN, PLAN)
    u = tracker.feedback
    args = {'t': 1.0, 'force_target': PLAN, 'measured_force': 0.5 * PLAN, 'correction': PLAN, field: bad}
    with pytest.raises(TrackingInputError, match=field):
        tracker.update(**args)
    assert tracker.feedback == u
    assert isinstance(tracker.update(1.0, PLAN, 0.5 * PLAN, PLAN), TrackingOutput)


def test_disabled_tracker_is_always_zero():
    tracker = DecelerationTracker(TrackingParams(enable=False))
    _, _, outs = run(tracker, LagPlant(0.5), 1.0, PLAN, PLAN)
    assert all(o.feedback == 0.0 and o.reset == 'disabled' for o in outs)


@pytest.mark.parametrize(
    ('kwargs', 'named'),
    [
        ({'integral_time': 0.05}, 'integral_time'),
        ({'integral_time': math.nan}, 'integral_time'),
        ({'authority_fraction': 1.5}, 'authority_fraction'),
        ({'authority_absolute': -1.0}, 'authority_absolute'),
        ({'reference_time_constant': True}, 'reference_time_constant'),
        ({'enable': 1}, 'enable'),
        ({'max_sample_gap': 0.0}, 'max_sample_gap'),
    ],
)
def test_invalid_parameters_are_refused_with_the_field_named(kwargs, named):
    with pytest.raises(TrackingParamsError, match=named):
        TrackingParams(**kwargs)
    with pytest.raises(TrackingParamsError, match='unknown'):
        TrackingParams().replace(gain=1.0)


def test_params_metadata_covers_every_numeric_field():
    limits = TrackingParams.limits()
    assert set(limits) == set(TrackingParams.field_names()) - {'enable'}
    assert all(TrackingParams.descriptions()[n] for n in TrackingParams.field_names())
    assert TrackingParams.from_mapping({'integral_time': 1.0}).integral_time == 1.0


def test_shipped_ebd_yaml_tracking_section_is_valid_and_matches_the_defaults():
    from pathlib import Path

    import yaml

    config = Path(__file__).resolve().parents[2] / 'ros2_ws/src/nonplanar_safety/config/ebd.yaml'
    section = yaml.safe_load(config.read_text())['/**/ebd_node']['ros__parameters']['tracking']
    assert TrackingParams.from_mapping(section) == TrackingParams()
    assert set(section) == set(TrackingParams.field_names())
