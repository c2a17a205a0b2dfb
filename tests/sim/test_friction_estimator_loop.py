"""The friction estimator beside the ROS-free closed loop (``run_case(observe=...)``), on the sensor outputs the
controllers see (issue 19's plant: sensor noise with biases, wheel-speed noise 0.1 rad/s, 120 ms brake lag, softer
tires), fed as a node would feed it (gravity in the body frame from the odometry's attitude).

* Dry U-turn (mu 0.9), the robust-safety grid's speeds, safety system on and off: the lower bound never exceeds
  the true mu while the car is on its four wheels, and with the safety system on (the car keeps its lane) no drop
  is detected at all, confirmed or not: no false detection to brake for. Without it the detector confirms the
  saturation before the loss of control, or with it (within one planning period).
* The unannounced wet patch (mu 0.4 on s 90..110 m of the arc, the map silent, the estimator assuming 0.9), the
  estimator only observing (its estimate is not fed to the planner here): the detector confirms the drop in the
  patch, 0.95 s and 8.0 m after its start, with an estimate of 0.376 (truth 0.4) at confidence 0.8, but 0.06 s
  after the lane departure (7.97 s). The car coasts in at 8.7 m/s and slides out slowly (sideslip 0.045 rad after
  0.8 s): the front wheels' slip, from the safety function's braking, crosses 3 x the brush tire's slip at the
  utilisation reached (0.38 at mu 0.9: 0.077) only then. Pinned as measured: the detector is too late to save this
  case. Tolerances: one planning period (0.05 s) on the times, 0.5 m on the distance.
* The estimate fed to the planner (``SafetySystem(estimator=...)``): on the dry grid the commands are those without
  it, bit for bit; on the unannounced patch the departure is the same, and the planner's reaction afterwards is
  one step, no oscillation.
"""

from __future__ import annotations

import numpy as np
import pytest

from nonplanar_safety.friction_estimation import EstimatorParams, FrictionEstimator
from nonplanar_safety.road import load_road
from nonplanar_safety.vehicle import VehicleParams
from nonplanar_sim_bridge.closed_loop import CaseConfig, SafetySystem, estimator_sample, run_case
from nonplanar_sim_bridge.robustness import MODEL_FILE, GridCase, run_grid_case
from nonplanar_sim_bridge.scenario import load_config

DRY = 0.9


def _observer(estimator, log):
    def observe(o, mu):
        e = estimator.update(estimator_sample(o))
        log.append((o.t, o.s, mu, e.lower_bound, e.drop, e.confirmed, e.mu, e.confidence))

    return observe


def _run_grid(v0, safety):
    log = []
    model = VehicleParams.from_yaml(MODEL_FILE).replace(mu=DRY)
    row = run_grid_case(GridCase(DRY, v0, safety), observe=_observer(FrictionEstimator(model), log))
    return row, np.array(log, dtype=float)


@pytest.mark.slow  # about 15 s
@pytest.mark.parametrize('v0', [16.0, 20.0, 24.0, 28.0])
def test_on_the_dry_grid_the_bound_is_never_optimistic_and_the_safe_runs_see_no_drop(v0):
    row, log = _run_grid(v0, True)
    assert not row.result.events, row.result.summary()
    t, mu, bound, drop = log[:, 0], log[:, 2], log[:, 3], log[:, 4]
    assert np.all(bound <= mu) and bound.max() > 0.7  # it did prove most of the grip the turn used
    assert not drop.any(), t[drop > 0][:5]
    unassisted, log = _run_grid(v0, False)
    t_loss = min(e.t for e in unassisted.result.events)
    on_wheels = log[:, 0] < t_loss
    assert np.all(log[on_wheels, 3] <= log[on_wheels, 2])
    confirmed = log[:, 0][log[:, 5] > 0]
    # the saturation is seen before the car is lost or with it (at 28 m/s the inner wheels lift 0.02 s before)
    assert confirmed.size and confirmed[0] < t_loss + 0.05


def _unannounced(safety_system=None, observe=None):
    """The unannounced wet patch: the road states nothing, the simulator's truth has mu 0.4 on s 90..110 m."""
    plant, sim, driver, loc = load_config()
    return run_case(
        load_road('uturn'),
        CaseConfig('wet_unannounced', safety=True, duration=16.0),
        plant.replace(mu=DRY),
        sim.replace(mu_profile=((90.0, 110.0, 0.4),)),
        driver,
        loc,
        VehicleParams.from_yaml(MODEL_FILE).replace(mu=DRY),
        safety_system=safety_system,
        observe=observe,
    )


@pytest.mark.slow  # about 3 s
def test_an_unannounced_wet_patch_is_detected_in_the_patch():
    log = []
    r = _unannounced(observe=_observer(FrictionEstimator(VehicleParams.from_yaml(MODEL_FILE).replace(mu=DRY)), log))
    log = np.array(log, dtype=float)
    t, s, mu, bound, _, confirmed, estimate, confidence = log.T
    entry = np.argmax(s >= 90.0)
    first = np.argmax(confirmed > 0)
    assert confirmed.any() and first > entry
    t_detect, d_detect = t[first] - t[entry], s[first] - s[entry]
    assert t_detect == pytest.approx(0.95, abs=0.05) and d_detect == pytest.approx(8.0, abs=0.5), (t_detect, d_detect)
    assert estimate[first] == pytest.approx(0.376, abs=0.01) and confidence[first] == 0.8  # below the truth, 0.4
    loss = min(e.t for e in r.events)
    assert t[first] - loss == pytest.approx(0.06, abs=0.05)  # after the lane departure: too late for this case
    assert np.all(mu[: entry - 1] == DRY)


@pytest.mark.slow  # about 7 s
@pytest.mark.parametrize('v0', [20.0, 28.0])
def test_with_the_estimate_fed_to_the_planner_the_dry_runs_brake_exactly_as_without(v0):
    """The estimator in the loop, its estimate given to the planner whenever it has a confidence: on the dry grid
    it never has one (no confirmed drop), so every planning cycle is the one without it, and the commands are the
    same to the last bit: a false detection cannot make the planner brake harder than the map requires."""
    without = run_grid_case(GridCase(DRY, v0, True)).result
    with_estimator = run_grid_case(GridCase(DRY, v0, True), SafetySystem(estimator=EstimatorParams())).result
    np.testing.assert_array_equal(with_estimator.intervention, without.intervention)
    assert not with_estimator.events


@pytest.mark.slow  # about 3 s
def test_with_the_estimate_fed_to_the_planner_the_unannounced_patch_ends_as_without_and_does_not_oscillate():
    """The same unannounced wet patch with the estimate in the loop: it is confirmed only after the lane departure,
    so the departure is the same (7.97 s, one planning period); the planner then brakes with the estimate (one step
    of more than 1 kN in the command, no release, no back and forth), and nothing fails."""
    runs = [_unannounced(SafetySystem(estimator=estimator)) for estimator in (None, EstimatorParams())]
    losses = [min(e.t for e in r.events) for r in runs]
    assert losses[1] == pytest.approx(losses[0], abs=0.05) and losses[0] == pytest.approx(7.97, abs=0.05)
    command = runs[1].intervention[runs[1].t >= 7.9]
    steps = np.diff(command)
    assert command.max() <= 0.0 and np.count_nonzero(np.abs(steps) > 1000.0) <= 1
    moving = steps[np.abs(steps) > 50.0]
    assert np.count_nonzero(np.diff(np.sign(moving)) != 0) <= 2  # no oscillation
    assert command.min() < -1000.0  # it did brake with the estimate
