"""Candidate plans without a solver (nonplanar_safety.fallback): rollout, feasibility check, shift, search.

Tolerances: the rollout solves the same discrete continuity as the SOCP exactly (closed form), so a solved
plan's own intervention reproduces its v^2 to the solver's accuracy (measured 3e-9 m^2/s^2 at 20 m/s): we allow
1e-4 m^2/s^2 (2.5e-7 of v0^2). Feasibility is judged with the planner's default fallback tolerance (5e-3 m g).
"""

from __future__ import annotations

import numpy as np
import pytest

from nonplanar_safety.fallback import (
    COARSE_GRID,
    FINE_GRID,
    ZERO_INTERVENTION_G,
    gentlest_constant,
    max_braking_force,
    rollout,
    shift_plan,
)
from nonplanar_safety.limits import stage_coefficients
from nonplanar_safety.planner import BrakingPlanner, PlannerSettings, PlanStatus
from nonplanar_safety.road import GRAVITY as g
from nonplanar_safety.road import load_road
from nonplanar_safety.stages import StageConfig, build_stages, path_length
from nonplanar_safety.vehicle import VehicleParams

VEH = VehicleParams()
MG = VEH.mass * g
TOL = PlannerSettings().fallback_tolerance * MG  # [N]
Q_TOL = 1e-4  # [m^2/s^2]
CONFIG = StageConfig(horizon=120.0, n_stages=100)


def _cycle(road, s0, v0, vehicle=VEH, config=CONFIG):
    st = build_stages(road, s0, 0.0, 0.0, config)
    co = stage_coefficients(road, vehicle, st.s, st.y, st.theta_s, st.beta, st.kappa_s, st.kappa_beta)
    return st, co, path_length(st.s, co.rates[:, 0])


def test_rollout_of_a_solved_plan_reproduces_its_speeds_and_is_feasible():
    road = load_road('uturn')
    planner = BrakingPlanner(VEH, CONFIG, PlannerSettings(time_limit=None))
    r = planner.plan(road, 0.0, 0.0, 0.0, 20.0, 0.0)
    assert r.status is PlanStatus.OPTIMAL and r.correction < -0.1 * MG  # a braking plan, binding in the turn
    _, co, l = _cycle(road, 0.0, 20.0)
    np.testing.assert_allclose(l, r.l, atol=1e-12)
    plan = rollout(co, l, 20.0, np.zeros(CONFIG.n_stages), r.F1_minus_B)
    np.testing.assert_allclose(plan.q[0], r.v**2, atol=Q_TOL)
    np.testing.assert_allclose(plan.d[0], r.v_dot, atol=1e-6 * g)
    assert not plan.stopped.any()
    # the optimum touches the friction cone in the turn: feasible to the solver's accuracy (1e-5 m g)
    assert plan.violation[0] <= 1e-5 * MG


def test_rollout_stops_the_car_and_flags_an_infeasible_candidate():
    """Flat straight, no drag: braking at a constant 0.5 g from 10 m/s stops after v0^2 / (2 a) = 10.2 m;
    braking at 2 g exceeds the cone (mu = 1) by 1 m g at every moving stage."""
    road = load_road('straight', {'length': 300.0})
    _, co, l = _cycle(road, 0.0, 10.0)
    B = np.zeros(CONFIG.n_stages)
    plans = rollout(co, l, 10.0, B, np.array([[-0.5 * MG], [-2.0 * MG]]) * np.ones(CONFIG.n_stages))
    a = 0.5 * g
    moving = ~plans.stopped[0]
    np.testing.assert_allclose(plans.q[0][moving], 100.0 - 2.0 * a * l[moving], atol=Q_TOL)
    assert l[moving][-1] <= 100.0 / (2.0 * a) < l[np.argmax(plans.stopped[0])]
    assert np.all(plans.q[0][~moving] == 0.0) and np.all(plans.d[0][~moving] == 0.0)
    assert plans.violation[0] == 0.0  # stopped on a flat road holds without force
    assert plans.violation[1] == pytest.approx(1.0 * MG, rel=1e-9)


def test_gentlest_constant_is_zero_when_coasting_is_safe_and_minimal_otherwise():
    straight = load_road('straight', {'length': 300.0})
    _, co, l = _cycle(straight, 0.0, 5.0)
    choice = gentlest_constant(co, l, 5.0, np.zeros(CONFIG.n_stages), TOL)
    assert choice is not None and choice.braking == 0.0 and choice.candidates == 1

    uturn = load_road('uturn')
    veh = VEH.replace(mu=0.8)
    _, co, l = _cycle(uturn, 0.0, 20.0, veh)
    B = np.zeros(CONFIG.n_stages)
    choice = gentlest_constant(co, l, 20.0, B, TOL)
    assert choice is not None and choice.plan.violation[0] <= TOL
    c_max = max_braking_force(co, 20.0)
    assert 0.0 < choice.braking < 0.6 * c_max  # ~0.25 g of a ~0.8 g maximum: not maximum braking
    # minimal on the search grid: one fine step less braking is infeasible
    step = c_max / ((COARSE_GRID - 1) * FINE_GRID)
    less = rollout(co, l, 20.0, B, np.full(CONFIG.n_stages, -(choice.braking - step)))
    assert less.violation[0] > TOL


def test_no_constant_braking_is_feasible_for_an_infeasible_start():
    """25 m/s 10 m before the U-turn (limit ~11.5 m/s): no braking within friction gets there in time; the
    largest braking violates least (measured 1.68 m g against 2.48 m g coasting)."""
    uturn = load_road('uturn')
    _, co, l = _cycle(uturn, 50.0, 25.0)
    choice = gentlest_constant(co, l, 25.0, np.zeros(CONFIG.n_stages), TOL)
    assert not choice.feasible and choice.maximum
    assert choice.braking == pytest.approx(max_braking_force(co, 25.0), rel=1e-12)
    assert choice.plan.violation[0] > 1.0 * MG


def test_a_marginal_start_gets_the_least_violating_braking_not_the_maximum():
    """13 m/s 5 m before the U-turn: no constant level is feasible, but a moderate one violates least (measured
    0.06 m g at ~0.4 g braking, against 0.2 m g at maximum braking): that one, not maximum braking."""
    uturn = load_road('uturn')
    _, co, l = _cycle(uturn, 55.0, 13.0)
    B = np.zeros(CONFIG.n_stages)
    choice = gentlest_constant(co, l, 13.0, B, TOL)
    assert not choice.feasible and not choice.maximum
    c_max = max_braking_force(co, 13.0)
    assert 0.2 * c_max < choice.braking < 0.8 * c_max
    extremes = rollout(co, l, 13.0, B, np.array([[0.0], [-c_max]]) * np.ones(CONFIG.n_stages))
    assert TOL < choice.plan.violation[0] < extremes.violation.min()


def test_shift_plan_interpolates_never_positive_and_snaps_rounding_to_zero():
    prev_s = np.array([0.0, 10.0, 20.0])
    prev_u = np.array([-100.0, -300.0, 50.0])
    u = shift_plan(prev_s, prev_u, np.array([5.0, 15.0, 25.0, -1.0]), MG)
    np.testing.assert_array_equal(u, [-200.0, -125.0, 0.0, -100.0])
    tiny = -0.5 * ZERO_INTERVENTION_G * MG
    assert np.all(shift_plan(prev_s, np.array([tiny, 1e-8, -1e-9]), np.array([0.0, 12.0]), MG) == 0.0)


def test_max_braking_force_on_a_flat_road_is_mu_m_g():
    _, co, _ = _cycle(load_road('straight', {'length': 300.0}), 0.0, 20.0)
    assert max_braking_force(co, 20.0) == pytest.approx(VEH.mu * MG, rel=1e-9)
