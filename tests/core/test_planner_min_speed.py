"""The planner on a bank too steep for mu: the speed window v_min <= v <= v_max (planner, "Lowest safe speed").

On the velodrome's 60 degree arc at mu = 1 < tan(60 deg) the car slides down the bank below v_min = 18.14 m/s
(test_limits_window). The planner is brake-only: it cannot raise the speed, it must not brake the car below v_min,
and it says so when the car is below it.

Tolerances: planned speeds against the steady-state window 2e-3 m/s (as test_planner: solver accuracy ~1e-6 m/s);
the closed loop (explicit Euler, 0.1 s steps, the command held over a step) against v_min 0.05 m/s: one step at the
planned deceleration changes the speed by at most 0.2 m/s, and the plan's own margin above v_min is what it keeps.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from nonplanar_safety.limits import CONST, F1, V2, VDOT, stage_coefficients, steady_state_window
from nonplanar_safety.planner import (
    MIN_SPEED_TOLERANCE,
    RELEASE_MIN_SPEED,
    BrakingPlanner,
    PlannerSettings,
    PlanStatus,
)
from nonplanar_safety.road import GRAVITY as g
from nonplanar_safety.road import load_road
from nonplanar_safety.stages import StageConfig, build_stages
from nonplanar_safety.vehicle import VehicleParams

VEH = VehicleParams()
MG = VEH.mass * g
VELODROME = Path(__file__).resolve().parents[1] / 'data' / 'maps' / 'xodr__velodrome.xodr'
V_MIN_ARC = 18.143  # [m/s] the arc's v_min at mu = 1 (test_limits_window: closed form)
V_TOL = 2e-3  # [m/s]
LOOP_TOL = 0.05  # [m/s]
NO_DEADLINE = PlannerSettings(time_limit=None)


@pytest.fixture(scope='module')
def velodrome():
    return load_road(str(VELODROME))


def _planner(vehicle=VEH, settings=NO_DEADLINE, horizon=100.0, n=51):
    return BrakingPlanner(vehicle, StageConfig(horizon=horizon, n_stages=n), settings)


def _window(road, s, vehicle=VEH):
    s = np.asarray(s, float)
    y = np.asarray(road.lane_center_y(s), float) * np.ones_like(s)
    return steady_state_window(stage_coefficients(road, vehicle, s, y))


def _plan(planner, road, s0, v0, B):
    return planner.plan(road, s0, float(road.lane_center_y(s0)), 0.0, v0, B)


@pytest.mark.parametrize('driver_force', [0.0, -3000.0])
def test_below_v_min_no_extra_braking_and_says_why(velodrome, driver_force):
    """10 m/s on the arc (v_min 18.14 m/s): status below_min_speed, zero correction (the driver's force passes
    unchanged: no braking into the slide, and no driving force either; before, the soft problem commanded a
    +4646 N 'brake release' to a coasting driver), no solve, and the message names the speeds and the cone."""
    r = _plan(_planner(), velodrome, 700.0, 10.0, driver_force)
    assert r.status is PlanStatus.BELOW_MIN_SPEED and not r.ok
    assert r.correction == 0.0 and r.target_force == driver_force
    assert r.iterations == 0 and r.solver_status == 'not_solved'
    assert 'v = 10.00 m/s < v_min = 18.14 m/s' in r.message and 'friction cone' in r.message
    assert 'no extra braking' in r.message
    assert r.v[0] == pytest.approx(10.0, abs=1e-12)


def test_just_inside_the_window_is_planned_normally(velodrome):
    """0.01 m/s above v_min (10 x MIN_SPEED_TOLERANCE): a normal optimal plan, no correction for a coasting driver."""
    r = _plan(_planner(), velodrome, 700.0, V_MIN_ARC + 10 * MIN_SPEED_TOLERANCE, 0.0)
    assert r.status is PlanStatus.OPTIMAL and r.correction == 0.0


@pytest.mark.parametrize('v0, driver_force', [(19.0, -3000.0), (25.0, -8000.0)])
def test_driver_braking_into_the_slide_is_released_to_v_min(velodrome, v0, driver_force):
    """Inside the window, a driver braking on the arc would take the speed below v_min (the driver's rollout):
    the plan stays above v_min at every stage and the command releases the driver's braking (never more: no
    driving force); release_binding names the lower bound."""
    planner = _planner()
    r = _plan(planner, velodrome, 650.0, v0, driver_force)
    assert r.status is PlanStatus.OPTIMAL
    assert 0.0 < r.correction <= -driver_force and r.release == r.correction
    assert r.release_binding == RELEASE_MIN_SPEED and 'below the lowest safe speed' in r.message
    w = _window(velodrome, r.s)
    assert np.all(r.v >= w.v_min - V_TOL)
    assert r.v.min() == pytest.approx(V_MIN_ARC, abs=0.05)  # the plan brakes down to v_min, not below


def test_closed_loop_braking_driver_never_falls_below_v_min(velodrome):
    """Closed loop on the arc from 20 m/s with the driver braking at 0.2 g: the applied force is the planner's
    target, the speed follows the F1 row of the current stage (Euler, 0.1 s). The planner never brakes harder than
    the driver, the speed stays above v_min, and the applied force keeps a friction reserve of at least 0.02 m g
    (measured 0.036 m g; releasing only once the driver's command reaches the cone, as brake_release's friction
    rule alone does, rides the cone at 0.0008 m g, within the 2e-3 m g binding tolerance). The driver alone falls
    1 m/s below v_min within two seconds."""
    planner = _planner()
    B, dt = -0.2 * MG, 0.1

    def step(s, v, force):
        c = stage_coefficients(velodrome, VEH, [s], [float(velodrome.lane_center_y(s))])
        row = c.F[0, F1]
        d = (force - row[V2] * v * v - row[CONST]) / row[VDOT]
        f1, f2, f3 = c.F[0] @ np.array([v * v, d, 1.0])
        return s + v * dt * c.rates[0, 0], v + d * dt, (c.mu[0] * f3 - np.hypot(f1, f2)) / MG

    s, v, lowest, reserve, corrections = 650.0, 20.0, np.inf, np.inf, []
    for _ in range(40):
        r = _plan(planner, velodrome, s, v, B)
        assert r.status is PlanStatus.OPTIMAL, r.message
        corrections.append(r.correction)
        s, v, margin = step(s, v, r.target_force)
        lowest, reserve = min(lowest, v), min(reserve, margin)
    assert min(corrections) >= 0.0 and max(corrections) > 0.0
    assert lowest >= V_MIN_ARC - LOOP_TOL
    assert reserve >= 0.02
    s, v = 650.0, 20.0
    for _ in range(20):
        s, v, _ = step(s, v, B)
    assert v < V_MIN_ARC - 1.0


def test_release_is_withheld_with_brake_release_never(velodrome):
    r = _plan(_planner(settings=replace(NO_DEADLINE, brake_release='never')), velodrome, 650.0, 19.0, -3000.0)
    assert r.status is PlanStatus.OPTIMAL and r.correction == 0.0 and 'withheld' in r.message


def test_braking_for_the_arc_exit_stays_inside_the_window(velodrome):
    """mu = 0.5: window [28.5, 100] m/s on the arc, v_max 56-57 m/s where the bank runs out in the exit spiral.
    From 70 m/s the planner brakes for the exit and never plans below v_min or above v_max. v_max to 0.02 m/s: the
    steady window holds v_dot = 0, and in the exit spiral the lane centre (1.5 m up the bank) descends as the bank
    runs out, so the coasting car gains speed there with the grade's pull taken by the acceleration instead of the
    tires; the plan's dynamic limit is up to 0.01 m/s above the steady one (measured)."""
    vehicle = VEH.replace(mu=0.5)
    r = _plan(_planner(vehicle, horizon=200.0, n=101), velodrome, 820.0, 70.0, 0.0)
    assert r.status is PlanStatus.OPTIMAL and r.correction < -0.05 * MG
    w = _window(velodrome, r.s, vehicle)
    assert w.v_min.max() > 28.0 and w.v_max.min() < 60.0  # both bounds are in the horizon
    assert np.all(r.v >= w.v_min - V_TOL) and np.all(r.v <= w.v_max + 0.02)


def test_no_braking_into_the_slide_when_the_limit_ahead_is_below_v_min(velodrome):
    """A stage ahead allows at most 15 m/s (a wheel load made to vanish at 15 m/s), below the arc's v_min: no plan is
    feasible, and the best achievable braking would take the speed below v_min. The command is a zero correction
    with status below_min_speed and the stage named, not braking into the slide."""
    planner = _planner()
    stages = build_stages(velodrome, 650.0, float(velodrome.lane_center_y(650.0)), 0.0, planner.stage_config)
    c = stage_coefficients(velodrome, VEH, stages.s, stages.y)
    loads = c.loads.copy()
    ahead = stages.s > 700.0
    loads[ahead, 0] = [-0.25 * MG / 15.0**2, 0.0, 0.25 * MG]
    r = planner.solve(stages, replace(c, loads=loads), 22.0, 0.0)
    assert r.status is PlanStatus.BELOW_MIN_SPEED and r.correction == 0.0 and r.target_force == 0.0
    assert 'below its lowest safe speed v_min = 18.14 m/s' in r.message and 'no extra braking' in r.message
