"""The safety function off the nominal case: a plant that is not the planner's model (issue 19's acceptance grid).

ROS-free closed loop (the nodes' cores) on the 30 % off-camber U-turn, mu in {0.4, 0.6, 0.8, 1.0} x v0 in
{16, 20, 24, 28} m/s, with what a real car has and the planner does not know
(:data:`nonplanar_sim_bridge.robustness.ISSUE_19_MISMATCH`): a brake actuator with a 120 ms first-order lag (and
the simulator's rate limit), IMU noise and bias and odometry noise (seeded), tire slip stiffnesses 10 % below the
shipped Magic Formula's (the peak, i.e. mu, is the true mu). The safety system plans with the shipped margins
(friction utilisation, actuation delay) and tracks its plan (wheel inertia in the torque, feedback on the
measured longitudinal force).

Feasibility from the start and the true limit are computed (:mod:`nonplanar_sim_bridge.robustness`), not listed.
``python -m nonplanar_sim_bridge.robustness`` prints the table of these cases.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from nonplanar_safety.road import load_road
from nonplanar_sim_bridge.robustness import GridCase, run_grid_case, true_limit, turn_span
from nonplanar_sim_bridge.scenario import load_config

pytestmark = pytest.mark.slow

MUS = (0.4, 0.6, 0.8, 1.0)
SPEEDS = (16.0, 20.0, 24.0, 28.0)
#: The acceptance bound: the largest speed on the arc at most 1 % above the true limit.
SPEED_TOLERANCE = 0.01
#: The driver alone holds this fraction of the smallest true limit of the turn: a trajectory that needs no braking,
#: below the planner's margin (the 0.95 friction utilisation is 10 % of the limit at mu 0.4 on this off-camber
#: turn) and the 1.2 % dip of the sampled patch's limit at the arc's end (s = 138.5 m, off the 1 m patch grid).
SAFE_FRACTION = 0.8
GRID = [(mu, v0) for mu in MUS for v0 in SPEEDS]
IDS = [f'mu{mu}-v{v0:g}' for mu, v0 in GRID]


@pytest.mark.parametrize(('mu', 'v0'), GRID, ids=IDS)
def test_the_safety_system_holds_every_case_that_is_feasible_from_the_start(mu, v0, record_property):
    row = run_grid_case(GridCase(mu, v0, safety=True))
    summary = row.result.summary()
    record_property('arc_speed_ratio', round(row.arc_speed_ratio, 4))
    if not row.feasible:
        # Infeasible: no braking reaches the turn at its limit. The safety system brakes (its soft plan: the best
        # achievable braking); what that gives is in record_property and the closing note, and it must beat no
        # system at all.
        assert summary['max_intervention_N'] > 0.0, summary
        assert row.arc_speed_ratio < run_grid_case(GridCase(mu, v0, safety=False)).arc_speed_ratio, summary
        return
    assert not row.result.events, summary  # in lane, no sideslip, spin or wheel lift
    assert row.arc_speed_ratio <= 1.0 + SPEED_TOLERANCE, summary


@pytest.mark.parametrize(('mu', 'v0'), GRID, ids=IDS)
def test_without_the_safety_system_the_same_cases_fail(mu, v0):
    row = run_grid_case(GridCase(mu, v0, safety=False))
    assert row.result.events or row.arc_speed_ratio > 1.0 + SPEED_TOLERANCE, row.result.summary()


@pytest.mark.parametrize('mu', MUS)
def test_a_driver_on_a_safe_trajectory_gets_no_correction(mu):
    # The driver holds SAFE_FRACTION of the smallest true limit of the turn with the drive torque, through the
    # whole turn; no braking is ever needed, so any nonzero correction is a false intervention.
    plant = load_config()[0].replace(mu=mu)
    road = load_road('uturn')
    v_safe = SAFE_FRACTION * float(true_limit(road, plant, np.arange(*turn_span(road), 0.5)).min())
    row = run_grid_case(GridCase(mu, v_safe, safety=True, hold_speed=True))
    assert not row.result.events, row.result.summary()
    assert row.result.s[-1] > turn_span(road)[1], row.result.summary()  # it drove the whole turn
    assert np.all(row.result.intervention == 0.0), float(row.result.intervention.min())


@pytest.mark.multiprocess
def test_a_loaded_machine_gives_the_same_outcome_as_an_idle_one():
    """The loop has no wall-clock deadline and seeded noise: with both cores kept busy by two spinning processes
    the run is the same, sample for sample (same machine, same binary: exact equality is the claim)."""
    case = GridCase(0.8, 20.0, safety=True)
    idle = run_grid_case(case).result
    spinners = [subprocess.Popen([sys.executable, '-c', 'while True: pass']) for _ in range(2)]
    try:
        loaded = run_grid_case(case).result
    finally:
        for proc in spinners:
            proc.kill()
            proc.wait(timeout=10)
    for name in ('t', 's', 'y', 'speed', 'intervention'):
        np.testing.assert_array_equal(getattr(loaded, name), getattr(idle, name), err_msg=name)
    assert loaded.plan_status == idle.plan_status
