"""Issue 19 in the ROS-free closed loop: every solve misses its deadline on purpose (a 1 us limit, which no solve
meets: Clarabel stops at its first time check, so there is never a solved plan to shift).

The loop's planner is given that wall-clock limit (``SafetySystem.settings``). The fallback must not brake a
coasting car on a straight road, and on the U-turn it must still keep the car in its lane with the gentlest
feasible constant braking, at most 3.68 kN (measured; the solver's own plan brakes 3.38 kN), instead of the
14.7 kN maximum-braking pulse. (A 1 ms limit, which a solve at N = 100 misses only on a loaded or slow machine,
made the share of missed cycles depend on the host: 17 of 120 on an idle one.)
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from nonplanar_safety.planner import PlannerSettings
from nonplanar_safety.road import GRAVITY, load_road
from nonplanar_safety.vehicle import VehicleParams
from nonplanar_sim_bridge.closed_loop import CaseConfig, SafetySystem, run_case
from nonplanar_sim_bridge.scenario import load_config

VEHICLE = Path(__file__).resolve().parents[2] / 'ros2_ws/src/nonplanar_safety/config/vehicle.yaml'
#: The deadline no solve meets (a solve at N = 100 takes 1-2.5 ms), so every cycle falls back.
MISSED_LIMIT_S = 1e-6


#: The loop's safety system with that deadline (and the shipped margins).
MISSING = SafetySystem(settings=PlannerSettings(time_limit=MISSED_LIMIT_S))


def _missed(result) -> tuple[int, int]:
    """(cycles whose solve did not finish: time limit or a failure, all planning cycles)."""
    counts = result.plan_status
    missed = sum(n for key, n in counts.items() if key.split('/')[0] in ('time_limit', 'solver_failed'))
    return missed, sum(counts.values())


def _run(road, case):
    plant, sim, driver, loc = load_config()
    return run_case(road, case, plant, sim, driver, loc, VehicleParams.from_yaml(VEHICLE), safety_system=MISSING)


def test_coasting_on_a_straight_never_gets_a_braking_command():
    r = _run(load_road('straight', {'length': 300.0}), CaseConfig('straight', speed=5.0, safety=True, duration=6.0))
    assert np.all(r.intervention == 0.0), r.summary()  # every cycle's command, at the log rate
    missed, cycles = _missed(r)
    assert missed == cycles > 0, r.plan_status  # the deadline was missed in every cycle


@pytest.mark.slow  # about 8 s
def test_uturn_with_missed_deadlines_stays_in_lane_without_a_maximum_braking_pulse():
    model = VehicleParams.from_yaml(VEHICLE)
    r = _run(load_road('uturn'), CaseConfig('uturn', speed=20.0, safety=True, duration=16.0))
    summary = r.summary()
    assert not r.events, summary
    assert summary['max_abs_lateral_offset_m'] < 1.0, summary  # within the 3.5 m lane with margin
    # the solver's own plan brakes at most 0.23 m g here, the constant fallback 0.25 m g; maximum braking ~1 m g
    assert summary['max_intervention_N'] < 0.4 * model.mass * GRAVITY, summary
    assert r.s[-1] > 150.0, summary  # completed the turn (it ends at s = 138.5 m), not braked to a stop in it
    missed, cycles = _missed(r)
    assert missed == cycles > 0, r.plan_status
