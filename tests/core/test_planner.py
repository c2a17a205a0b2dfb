"""Predictive-braking SOCP (nonplanar_safety.planner): physics, tie-break, fallbacks, cross-check.

Tolerances: Clarabel solves to ~1e-8 relative gap; we compare speeds to 2e-3 m/s and forces to
2e-3 m g (well above solver accuracy, well below any physically meaningful difference).
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import cvxpy as cp
import numpy as np
import pytest

from nonplanar_safety.limits import CONST, F1, F2, F3, V2, VDOT, stage_coefficients, steady_state_limit
from nonplanar_safety.margins import SafetyMargins
from nonplanar_safety.planner import BrakingPlanner, PlannerInputError, PlannerSettings, PlanStatus
from nonplanar_safety.road import GRAVITY as g
from nonplanar_safety.road import load_road
from nonplanar_safety.stages import StageConfig, StageError, build_stages, path_length
from nonplanar_safety.vehicle import VehicleParams

VEH = VehicleParams()
MG = VEH.mass * g
V_TOL = 2e-3  # [m/s]
F_TOL = 2e-3 * MG  # [N]
UTURN_ENTRY = 60.0  # s where the U-turn's arc starts (straight_before = 60 m, no clothoid)


@pytest.fixture(scope='module')
def uturn():
    return load_road('uturn')


#: The physics tests solve without a wall-clock deadline: on a loaded machine a solve can take longer than the
#: node's 50 ms, and the time-limit fallback is tested on its own (test_solver_failures_are_flagged...).
NO_DEADLINE = PlannerSettings(time_limit=10.0)


@pytest.fixture(scope='module')
def planner():
    return BrakingPlanner(VEH, StageConfig(horizon=120.0, n_stages=100), NO_DEADLINE)


def _turn_limit(road, model='nonplanar'):
    from nonplanar_safety.limits import select_surface

    s = np.array([UTURN_ENTRY + 20.0])
    return steady_state_limit(stage_coefficients(select_surface(road, model), VEH, s, [0.0]))[0][0]


def test_constant_deceleration_follows_v2_minus_2al():
    """Driver brakes at a = 0.3 g on a straight: no intervention, and the speed-continuity constraint
    yields v^2 = v0^2 - 2 a l (the printed eq. 13 without the factor 2 would give v0^2 - a l)."""
    road = load_road('straight', {'length': 200.0})
    pl = BrakingPlanner(VEH, StageConfig(horizon=60.0, n_stages=31), NO_DEADLINE)
    a = 0.3 * g
    r = pl.plan(road, 0.0, 0.0, 0.0, 20.0, -VEH.mass * a)
    assert r.status is PlanStatus.OPTIMAL
    np.testing.assert_allclose(r.F1_minus_B, 0.0, atol=F_TOL)
    np.testing.assert_allclose(r.v**2, 400.0 - 2 * a * r.l, atol=2 * 20.0 * V_TOL)
    np.testing.assert_allclose(r.v_dot, -a, atol=1e-3 * g)


def test_uturn_profile_brakes_to_turn_limit_and_stays_below_envelope(uturn, planner):
    r = planner.plan(uturn, 0.0, 0.0, 0.0, 20.0, 0.0)
    assert r.status is PlanStatus.OPTIMAL and r.ok
    v_turn = _turn_limit(uturn)
    assert r.v[0] == pytest.approx(20.0, abs=1e-9)
    env, _ = steady_state_limit(stage_coefficients(uturn, VEH, r.s, np.zeros_like(r.s)))
    assert np.all(r.v <= env + V_TOL)
    in_turn = r.s >= UTURN_ENTRY
    # Enters the turn exactly at its limit (L1 optimum: no more braking than necessary) ...
    np.testing.assert_allclose(r.v[in_turn], v_turn, atol=V_TOL)
    assert all(b == 'friction' for b in np.asarray(r.binding)[in_turn])
    # ... with a single constant deceleration before it (the tie-break), starting now.
    before = r.s < UTURN_ENTRY - 2.0
    expected_a = (20.0**2 - v_turn**2) / (2 * r.l[np.argmax(in_turn)])
    np.testing.assert_allclose(r.v_dot[before], -expected_a, rtol=0.03)
    assert r.correction == pytest.approx(-VEH.mass * expected_a, rel=0.03)
    assert r.correction == r.F1_minus_B[0] and r.target_force == r.F1[0]


def test_planar_model_enters_the_turn_too_fast(uturn):
    """The paper's comparison: with the planar road model the planned turn speed is the flat-road
    limit sqrt(mu g R) = 15.66 m/s, above the nonplanar limit 11.53 m/s of the off-camber U-turn."""
    pl = BrakingPlanner(VEH, StageConfig(horizon=120.0, n_stages=100), NO_DEADLINE, road_model='planar')
    r = pl.plan(uturn, 0.0, 0.0, 0.0, 20.0, 0.0)
    v_in = r.v[r.s >= UTURN_ENTRY][0]
    assert v_in == pytest.approx(math.sqrt(VEH.mu * g * 25.0), abs=V_TOL)
    assert v_in > _turn_limit(uturn) + 3.0


def test_receding_horizon_command_does_not_jitter(uturn, planner):
    """Advance the vehicle along its own plan (dt = 50 ms) for 40 cycles: the stage-0 command stays
    within 0.5 % of m g of its first value (measured: ~1e-5 m g; the tie-break is time consistent and
    the stages lie on a fixed road grid)."""
    s0, v0, dt = 0.0, 20.0, 0.05
    commands = []
    for _ in range(40):
        r = planner.plan(uturn, s0, 0.0, 0.0, v0, 0.0)
        assert r.status is PlanStatus.OPTIMAL
        commands.append(r.correction)
        step = v0 * dt
        s0 = float(np.interp(step, r.l, r.s))
        v0 = math.sqrt(float(np.interp(step, r.l, r.v**2)))
    commands = np.array(commands)
    assert np.all(commands < -0.1 * MG)  # braking throughout
    assert np.max(np.abs(commands - commands[0])) <= 5e-3 * MG
    assert np.max(np.abs(np.diff(commands))) <= 2e-3 * MG


def test_no_intervention_when_safe(uturn, planner):
    """Slow enough for the turn: coasting is safe, the correction is zero at every stage."""
    r = planner.plan(uturn, 0.0, 0.0, 0.0, 10.0, 0.0)
    assert r.status is PlanStatus.OPTIMAL
    np.testing.assert_allclose(r.F1_minus_B, 0.0, atol=F_TOL)


def test_infeasible_start_soft_fallback_brakes(uturn, planner):
    """Already in the turn at 16 m/s (limit 11.5 m/s): flagged, and the best achievable braking."""
    r = planner.plan(uturn, UTURN_ENTRY + 10.0, 0.0, 0.0, 16.0, 0.0)
    assert r.status is PlanStatus.SOFT_FALLBACK and not r.ok
    assert r.max_slack > 0.01 * MG
    assert 'infeasible' in r.message
    assert r.correction < -0.05 * MG
    assert np.all(np.diff(r.v) <= V_TOL)  # slows down monotonically
    assert r.v[-1] <= _turn_limit(uturn) + V_TOL  # and reaches the safe speed within the horizon


#: Settings that make every solve miss: a 1 ns time limit ends in MaxTime, one iteration in MaxIterations.
FORCED_MISSES = (
    (PlannerSettings(time_limit=1e-9), PlanStatus.TIME_LIMIT),
    (PlannerSettings(max_iter=1), PlanStatus.SOLVER_FAILED),
)


def _miss_next_solves(planner, monkeypatch):
    """Make the planner's solves end in MaxTime from now on (after it has solved a plan)."""
    import clarabel

    def solve(coeffs, l, v0, B, stopped):
        return SimpleNamespace(status=clarabel.SolverStatus.MaxTime, iterations=3, x=None), 0.0, 0.0

    monkeypatch.setattr(planner._hard, 'solve', solve)


@pytest.mark.parametrize(('settings', 'status'), FORCED_MISSES)
def test_missed_solve_coasting_on_a_straight_gives_exactly_zero_correction(settings, status):
    """Issue 19: a coasting car on a straight got a 1 g braking pulse whenever a solve missed its deadline.
    Without a previous plan the gentlest constant braking is 0: the driver's command is feasible."""
    road = load_road('straight', {'length': 300.0})
    r = BrakingPlanner(VEH, StageConfig(horizon=120.0, n_stages=100), settings).plan(road, 0.0, 0.0, 0.0, 5.0, 0.0)
    assert r.status is status, r.solver_status
    assert r.fallback == 'constant' and 'constant-braking fallback' in r.message, r.message
    assert r.correction == 0.0 and r.target_force == 0.0
    assert np.all(r.F1_minus_B == 0.0)
    np.testing.assert_allclose(r.v, 5.0, atol=1e-12)  # no drag, flat: coasting keeps the speed


def test_missed_solve_with_a_previous_zero_plan_shifts_it_exactly(monkeypatch):
    road = load_road('straight', {'length': 300.0})
    pl = BrakingPlanner(VEH, StageConfig(horizon=120.0, n_stages=100), NO_DEADLINE)
    assert pl.plan(road, 0.0, 0.0, 0.0, 5.0, 0.0).status is PlanStatus.OPTIMAL
    _miss_next_solves(pl, monkeypatch)
    for k in range(1, 4):
        r = pl.plan(road, 0.25 * k, 0.0, 0.0, 5.0, 0.0)
        assert r.status is PlanStatus.TIME_LIMIT and r.fallback == 'shifted', r.message
        assert r.correction == 0.0 and np.all(r.F1_minus_B == 0.0)


def test_missed_solve_on_the_uturn_approach_brakes_feasibly_not_maximally():
    """20 m/s, mu = 0.8, 60 m before the U-turn, no previous plan: the constant-braking fallback. Its plan
    violates no constraint beyond the fallback tolerance (5e-3 m g) and brakes less than half the maximum
    (measured 0.23 g of 0.8 g; the optimum is 0.23 g)."""
    road = load_road('uturn')
    veh = VEH.replace(mu=0.8)
    config = StageConfig(horizon=120.0, n_stages=100)
    for settings, status in FORCED_MISSES:
        r = BrakingPlanner(veh, config, settings).plan(road, 0.0, 0.0, 0.0, 20.0, 0.0)
        assert r.status is status and r.fallback == 'constant', r.message
        assert r.max_slack <= settings.fallback_tolerance * MG
        assert -0.5 * veh.mu * MG < r.correction < -0.1 * MG
        assert np.all(r.F1_minus_B <= 0.0)
        optimum = BrakingPlanner(veh, config, NO_DEADLINE).plan(road, 0.0, 0.0, 0.0, 20.0, 0.0)
        # at most one coarse grid step (0.8 g / 32 = 0.025 g) more braking than the optimum's constant deceleration
        assert optimum.correction - 0.025 * MG <= r.correction <= optimum.correction + F_TOL


def test_missed_solve_shifts_the_previous_plan_close_to_the_resolved_one(uturn, monkeypatch):
    """Follow the plan for one 50 ms step, then miss: the shifted plan's command is the re-solved one within
    1e-3 m g (measured 1e-9 m g: the tie-break optimum is time consistent, the stages lie on one grid)."""
    veh = VEH.replace(mu=0.8)
    config = StageConfig(horizon=120.0, n_stages=100)
    pl = BrakingPlanner(veh, config, NO_DEADLINE)
    r = pl.plan(uturn, 0.0, 0.0, 0.0, 20.0, 0.0)
    step = 20.0 * 0.05
    s1, v1 = float(np.interp(step, r.l, r.s)), math.sqrt(float(np.interp(step, r.l, r.v**2)))
    resolved = BrakingPlanner(veh, config, NO_DEADLINE).plan(uturn, s1, 0.0, 0.0, v1, 0.0)
    _miss_next_solves(pl, monkeypatch)
    shifted = pl.plan(uturn, s1, 0.0, 0.0, v1, 0.0)
    assert shifted.fallback == 'shifted' and 'shifted-plan fallback' in shifted.message, shifted.message
    assert shifted.correction == pytest.approx(resolved.correction, abs=1e-3 * MG)
    np.testing.assert_allclose(shifted.F1_minus_B, resolved.F1_minus_B, atol=1e-3 * MG)
    np.testing.assert_allclose(shifted.v, resolved.v, atol=V_TOL)


def test_missed_solve_adds_braking_to_the_shifted_plan_when_the_car_is_faster_than_planned(uturn, monkeypatch):
    """Planned from 20 m/s at s = 0, then at s = 0.5 m still at 20 m/s (the plan had slowed to 19.96 m/s): the
    shifted plan alone enters the turn too fast, so the least constant extra braking that makes it feasible is
    added (feasible within the fallback tolerance; more braking than the stored plan, less than 2x)."""
    pl = BrakingPlanner(VEH, StageConfig(horizon=120.0, n_stages=100), NO_DEADLINE)
    r = pl.plan(uturn, 0.0, 0.0, 0.0, 20.0, 0.0)
    _miss_next_solves(pl, monkeypatch)
    f = pl.plan(uturn, 0.5, 0.0, 0.0, 20.0, 0.0)
    assert f.fallback == 'shifted' and 'extra braking' in f.message, f.message
    assert f.max_slack <= pl.settings.fallback_tolerance * MG
    assert 2.0 * r.correction < f.correction < r.correction


def test_stored_plan_is_dropped_by_reset_age_and_leaving_its_horizon(uturn, monkeypatch):
    config = StageConfig(horizon=120.0, n_stages=100)
    pl = BrakingPlanner(VEH, config, PlannerSettings(time_limit=None, shift_max_cycles=2))
    pl.plan(uturn, 0.0, 0.0, 0.0, 20.0, 0.0)
    _miss_next_solves(pl, monkeypatch)
    kinds = [pl.plan(uturn, 0.1 * k, 0.0, 0.0, 20.0, 0.0).fallback for k in range(1, 4)]
    assert kinds == ['shifted', 'shifted', 'constant']  # older than shift_max_cycles = 2
    monkeypatch.undo()
    pl.plan(uturn, 0.0, 0.0, 0.0, 20.0, 0.0)
    pl.reset()
    _miss_next_solves(pl, monkeypatch)
    assert pl.plan(uturn, 0.1, 0.0, 0.0, 20.0, 0.0).fallback == 'constant'
    monkeypatch.undo()
    pl.plan(uturn, 0.0, 0.0, 0.0, 10.0, 0.0)
    _miss_next_solves(pl, monkeypatch)
    assert pl.plan(uturn, 130.0, 0.0, 0.0, 10.0, 0.0).fallback == 'constant'  # beyond its last station (120 m)


@pytest.mark.parametrize(('settings', 'status'), FORCED_MISSES)
def test_maximum_braking_only_for_an_infeasible_start(uturn, settings, status):
    """25 m/s 10 m before the U-turn (limit 11.5 m/s): no candidate is feasible -> maximum braking."""
    r = BrakingPlanner(VEH, StageConfig(horizon=120.0, n_stages=100), settings).plan(uturn, 50.0, 0.0, 0.0, 25.0)
    assert r.status is status, r.solver_status
    assert r.fallback == 'max_braking' and 'maximum-braking fallback' in r.message and r.solver_status
    # |F1| = sqrt((mu F3)^2 - F2^2) on the straight approach: mu m g within its 1 % grade
    assert r.target_force == pytest.approx(-VEH.mu * MG, rel=0.01)


def test_missed_solve_with_no_feasible_candidate_brakes_least_violating_not_maximally(uturn):
    """13 m/s 5 m before the U-turn, no previous plan: no candidate is feasible, the least violating constant
    braking (see test_fallback) is commanded, flagged 'least_violation', not maximum braking."""
    settings, status = FORCED_MISSES[0]
    r = BrakingPlanner(VEH, StageConfig(horizon=120.0, n_stages=100), settings).plan(uturn, 55.0, 0.0, 0.0, 13.0)
    assert r.status is status and r.fallback == 'least_violation', r.message
    assert 'least-violation fallback' in r.message
    assert -0.8 * VEH.mu * MG < r.correction < -0.1 * MG
    assert r.max_slack > settings.fallback_tolerance * MG


def test_no_time_limit_is_accepted_and_solves():
    road = load_road('straight', {'length': 300.0})
    r = BrakingPlanner(VEH, StageConfig(n_stages=20), PlannerSettings(time_limit=None)).plan(road, 0, 0, 0, 20.0)
    assert r.status is PlanStatus.OPTIMAL and r.fallback == 'none'
    for bad in ({'fallback_tolerance': 0.0}, {'fallback_tolerance': float('nan')}, {'shift_max_cycles': 0}):
        with pytest.raises(PlannerInputError, match=next(iter(bad))):
            PlannerSettings(**bad)


def test_input_validation(uturn, planner):
    for v0 in (float('nan'), -1.0, float('inf')):
        with pytest.raises(PlannerInputError, match='v0'):
            planner.plan(uturn, 0.0, 0.0, 0.0, v0, 0.0)
    with pytest.raises(PlannerInputError, match='driver_force'):
        planner.plan(uturn, 0.0, 0.0, 0.0, 10.0, np.zeros(3))
    with pytest.raises(PlannerInputError, match='driver_force'):
        planner.plan(uturn, 0.0, 0.0, 0.0, 10.0, float('nan'))
    with pytest.raises(StageError, match='s0'):
        planner.plan(uturn, float('nan'), 0.0, 0.0, 10.0, 0.0)
    with pytest.raises(StageError, match='s0'):
        planner.plan(uturn, uturn.s_max + 1.0, 0.0, 0.0, 10.0, 0.0)
    with pytest.raises(StageError, match='n_stages'):
        StageConfig(n_stages=1)
    with pytest.raises(StageError, match='horizon'):
        StageConfig(horizon=-5.0)
    with pytest.raises(StageError, match='follow'):
        StageConfig(follow='left')
    with pytest.raises(PlannerInputError, match='road_model'):
        BrakingPlanner(VEH, road_model='curved')
    with pytest.raises(PlannerInputError, match='tie_break_weight'):
        PlannerSettings(tie_break_weight=2.0)
    stages = build_stages(uturn, 0.0, 0.0, 0.0, StageConfig(n_stages=10))
    coeffs = stage_coefficients(uturn, VEH, stages.s, stages.y)
    with pytest.raises(PlannerInputError, match='N = 100'):
        planner.solve(stages, coeffs, 10.0)


def test_stages_follow_lane_or_offset_and_grid(uturn):
    config = StageConfig(horizon=30.0, n_stages=31)
    st = build_stages(uturn, 3.3, 0.7, 0.1, config)
    assert st.s[0] == 3.3 and st.s[1] == pytest.approx(4.0) and np.allclose(np.diff(st.s[1:]), 1.0)
    assert 0.5 <= st.s[1] - st.s[0] < 1.5  # first stage on the road grid, 0.5 to 1.5 spacings ahead
    np.testing.assert_allclose(st.y, 0.0)
    np.testing.assert_allclose(st.theta_s, 0.0)
    off = build_stages(uturn, 3.3, 0.7, 0.1, StageConfig(horizon=30.0, n_stages=31, follow='offset'))
    np.testing.assert_allclose(off.y, 0.7)
    relax = build_stages(uturn, 3.3, 0.7, 0.1, StageConfig(horizon=30.0, n_stages=31, heading_relaxation=10.0))
    assert relax.theta_s[0] == pytest.approx(0.1) and relax.kappa_s[0] == pytest.approx(-0.01)
    end = build_stages(uturn, uturn.s_max - 10.0, 0.0, 0.0, config)
    assert end.s[-1] == pytest.approx(uturn.s_max) and np.all(np.diff(end.s) > 0)


def test_path_length_of_centre_of_mass_on_off_camber_turn(uturn):
    """In the off-camber arc the centre of mass circles at R + h |sin phi| > R: l grows faster than s."""
    s = np.linspace(70.0, 130.0, 61)
    coeffs = stage_coefficients(uturn, VEH, s, np.zeros_like(s))
    l = path_length(s, coeffs.rates[:, 0])
    R_eff = 25.0 + VEH.com_height * math.sin(math.atan(0.3))
    assert l[-1] == pytest.approx(60.0 * R_eff / 25.0, rel=1e-9)


def _cvxpy_reference(coeffs, l, v0, B, settings=None):
    """Independent CVXPY model of the hard problem (no slacks), same objective, solved with Clarabel."""
    settings = settings if settings is not None else PlannerSettings()
    n = coeffs.n_stages
    W = VEH.mass * g
    qs, ds = cp.Variable(n), cp.Variable(n)  # scaled: v^2 / (10 m/s)^2, v_dot / g
    q, d = 100.0 * qs, g * ds

    def row(c, i):  # in units of m g
        return (cp.multiply(c[:, i, V2], q) + cp.multiply(c[:, i, VDOT], d) + c[:, i, CONST]) / W

    f1, f2, f3 = (row(coeffs.F, i) for i in (F1, F2, F3))
    dl = np.diff(l)
    w = np.zeros(n)
    w[:-1] += 0.5 * dl / dl.mean()
    w[1:] += 0.5 * dl / dl.mean()
    u = f1 - B / W
    cons = [qs[0] == v0**2 / 100.0, qs[1:] == qs[:-1] + cp.multiply(ds[:-1] + ds[1:], g * dl / 100.0), qs >= 0]
    cons += [row(coeffs.loads, i) >= 0 for i in range(4)]
    cons += [cp.SOC(cp.multiply(coeffs.mu, f3), cp.vstack([f1, f2]), axis=0)]
    obj = cp.sum(cp.multiply(w, cp.abs(u))) + 0.5 * settings.tie_break_weight * cp.sum(cp.multiply(w, cp.square(u)))
    prob = cp.Problem(cp.Minimize(obj), cons)
    prob.solve(solver=cp.CLARABEL)
    assert prob.status == cp.OPTIMAL
    return np.sqrt(np.maximum(q.value, 0.0)), f1.value * W


@pytest.mark.parametrize(
    'road_name, params, s0, v0, brake',
    [
        ('uturn', {}, 0.0, 20.0, 0.0),
        ('crest', {'radius': 60.0, 'length': 120.0}, 0.0, 30.0, 0.0),
        ('banked_turn', {'radius': 40.0, 'cross_slope': -0.2}, 5.0, 22.0, -2000.0),
    ],
)
def test_matches_independent_cvxpy_formulation(road_name, params, s0, v0, brake):
    road = load_road(road_name, params)
    pl = BrakingPlanner(VEH, StageConfig(horizon=80.0, n_stages=60), NO_DEADLINE)
    r = pl.plan(road, s0, 0.0, 0.0, v0, brake)
    assert r.status is PlanStatus.OPTIMAL
    stages = build_stages(road, s0, 0.0, 0.0, pl.stage_config)
    coeffs = stage_coefficients(road, VEH, stages.s, stages.y)
    v_ref, f1_ref = _cvxpy_reference(coeffs, r.l, v0, brake)
    np.testing.assert_allclose(r.v, v_ref, atol=V_TOL)
    np.testing.assert_allclose(r.F1, f1_ref, atol=F_TOL)
    assert np.ptp(r.v) > 1.0  # the case actually brakes


@pytest.mark.parametrize('speed', [5.0, 9.0])
def test_no_intervention_is_an_exact_zero(uturn, speed):
    """Approaching the U-turn below its limit needs no braking: the command is exactly 0, not the interior-point
    residual (~1e-7 m g), so that downstream 'no intervention' is an exact test (tracking feedback off, no brake
    torque). A real need just above the deadband (1.5 N) is still reported: see the constant-deceleration tests."""
    r = BrakingPlanner(VehicleParams(mu=0.8), StageConfig(), NO_DEADLINE).plan(uturn, 0.0, 0.0, 0.0, speed, 0.0)
    assert r.status is PlanStatus.OPTIMAL
    assert r.correction == 0.0 and r.target_force == 0.0
    assert np.max(np.abs(r.F1_minus_B)) < 1e-4 * VehicleParams().mass * g  # the profile itself needs none


def _arc_limit(road, mu):
    s = np.linspace(UTURN_ENTRY + 2.0, UTURN_ENTRY + 70.0, 35)
    y = np.asarray(road.lane_center_y(s), float) * np.ones_like(s)
    return float(steady_state_limit(stage_coefficients(road, VEH.replace(mu=mu), s, y))[0].min())


def _arc_speed(result):
    on = (result.s > UTURN_ENTRY + 2.0) & (result.s < UTURN_ENTRY + 70.0)
    return float(result.v[on].max())


def test_friction_utilisation_plans_to_the_reduced_cone(uturn):
    """With utilisation 0.95 the plan reaches the turn at the steady-state limit of 0.95 mu (the binding constraint
    is the friction cone on the arc); 1e-3 relative: the stages are 1.2 m apart and the limit is flat there."""
    margins = SafetyMargins(friction_utilisation=0.95, actuation_delay=0.0)
    p = BrakingPlanner(VEH, StageConfig(horizon=120.0, n_stages=100), NO_DEADLINE, margins=margins)
    r = p.plan(uturn, 0.0, 0.0, 0.0, 14.0, 0.0)
    assert r.status is PlanStatus.OPTIMAL
    assert _arc_speed(r) == pytest.approx(_arc_limit(uturn, 0.95 * VEH.mu), rel=1e-3)
    assert _arc_speed(r) < _arc_limit(uturn, VEH.mu) * 0.99


@pytest.mark.parametrize('accel', [0.0, -4.0, 1.0])
def test_actuation_delay_plans_from_the_predicted_state(uturn, accel):
    """With a delay T the plan is the paper planner's plan from (s0 + d, v0 + a T), d = (v0 + v') T / 2: the same
    problem, so the same correction to solver accuracy (1 N of kN)."""
    T, v0, s0 = 0.15, 16.0, 10.0
    cfg = StageConfig(horizon=120.0, n_stages=100)
    delayed = BrakingPlanner(VEH, cfg, NO_DEADLINE, margins=SafetyMargins(friction_utilisation=1.0, actuation_delay=T))
    paper = BrakingPlanner(VEH, cfg, NO_DEADLINE)
    r = delayed.plan(uturn, s0, 0.0, 0.0, v0, 0.0, accel=accel)
    v1 = v0 + accel * T
    expected = paper.plan(uturn, s0 + 0.5 * (v0 + v1) * T, 0.0, 0.0, v1, 0.0)
    assert r.prediction.speed == pytest.approx(v1, abs=1e-12)
    assert r.prediction.distance == pytest.approx(0.5 * (v0 + v1) * T, abs=1e-12)
    assert r.s[0] == pytest.approx(expected.s[0], abs=1e-9)
    assert r.correction == pytest.approx(expected.correction, abs=1.0)
    assert r.correction < -100.0  # the case brakes (16 m/s, 50 m before a 11.5 m/s turn)


#: A car in the U-turn (its arc runs from s = 60 m), on the lane centre.
IN_TURN = UTURN_ENTRY + 20.0
#: Issue 17: the driver brakes at B = -3000 N (2 m/s^2 for the 1500 kg car).
DRIVER_STOP_N = -3000.0


#: PlannerSettings keyword arguments: the default brake_release (friction_limit), and 'always' (no clipping).
RELEASE_DEFAULT_AND_ALWAYS = pytest.mark.parametrize(
    'release', [{}, {'brake_release': 'always'}], ids=['default', 'always']
)


@RELEASE_DEFAULT_AND_ALWAYS
@pytest.mark.parametrize('v0', [2.0, 4.0, 10.0])
def test_braking_to_a_stop_in_the_turn_releases_no_brake(uturn, v0, release):
    """Issue 17: braking at 2 m/s^2 in the turn stops the car within v0^2 / 4 <= 25 m, far inside the 120 m
    horizon, and the cone allows far more braking at these speeds. With B acting at every stage the plan spread a
    'release' of up to 2969 N back to stage 0 (the stopped car cannot keep decelerating); the driver's force
    stops acting at the stop, so the plan follows the driver: correction exactly 0 (also with brake_release
    'always', i.e. not by clipping), F1 - B within the force tolerance at every stage, and the car at rest from
    within one stage (1.2 m) of the driver's stopping distance v0^2 / 4 (+5 %: grade and drag)."""
    pl = BrakingPlanner(VEH, StageConfig(horizon=120.0, n_stages=100), PlannerSettings(time_limit=None, **release))
    r = pl.plan(uturn, IN_TURN, 0.0, 0.0, v0, DRIVER_STOP_N)
    assert r.status is PlanStatus.OPTIMAL, r.message
    assert r.correction == 0.0 and r.target_force == DRIVER_STOP_N and r.release == 0.0, r.message
    assert np.abs(r.F1_minus_B).max() <= F_TOL
    stop = r.l[np.argmax(r.v <= V_TOL)]
    assert r.v[-1] <= V_TOL and stop <= 1.05 * v0**2 / 4.0 + np.diff(r.l).max()
    assert np.all(np.diff(r.v) <= V_TOL)  # slows down monotonically, no creeping after the stop


def test_driver_braking_at_rest_gets_no_correction(uturn):
    """v0 = 0 with the pedal pressed: the car is held, the plan is at rest and the correction is exactly 0. The
    planned tire force is the holding force (the pedal acts as a static brake torque, the tires carry only what
    holds the car on the slope), within the friction cone, not the pedal's -8000 N."""
    pl = BrakingPlanner(VEH, StageConfig(), PlannerSettings(time_limit=None))
    r = pl.plan(uturn, IN_TURN, 0.0, 0.0, 0.0, -8000.0)
    # 1.5 N: the correction deadband (1e-4 m g); the solved F1[0] carries the interior-point residual
    assert r.status is PlanStatus.OPTIMAL and r.correction == 0.0 and r.target_force == pytest.approx(r.F1[0], abs=1.5)
    assert abs(r.target_force) <= VEH.mu * VEH.mass * g
    assert np.all(r.v <= V_TOL)


def _forces_at(road, s, speed, f1):
    """F1, F2, F3 [N] on the lane centre at s [m] and speed [m/s] with longitudinal force f1 [N] (v_dot from the
    F1 row of the coefficients)."""
    row = stage_coefficients(road, VEH, np.array([s]), [0.0]).F[0]
    d0 = (f1 - row[F1, V2] * speed**2 - row[F1, CONST]) / row[F1, VDOT]
    return row[:, V2] * speed**2 + row[:, VDOT] * d0 + row[:, CONST]


@pytest.mark.parametrize('brake_release', [None, 'always', 'never'], ids=['default', 'always', 'never'])
def test_brake_release_only_where_the_driver_exceeds_the_friction_cone(uturn, brake_release):
    """10 m/s in the U-turn: the lateral force leaves about 7400 N of braking in the cone (mu = 1). A driver
    braking at 8000 N violates it: with 'friction_limit' (default) and 'always' the command releases brake just to
    the cone (stage 0 on the cone within the force tolerance, release > 300 N) and says why; 'never' keeps the
    driver's command (correction exactly 0) and names the withheld release."""
    B = -8000.0
    release = {} if brake_release is None else {'brake_release': brake_release}  # None: the default, friction_limit
    pl = BrakingPlanner(VEH, StageConfig(), PlannerSettings(time_limit=None, **release))
    r = pl.plan(uturn, IN_TURN, 0.0, 0.0, 10.0, B)
    assert r.status is PlanStatus.OPTIMAL, r.message
    f_driver = _forces_at(uturn, r.s[0], 10.0, B)
    assert math.hypot(f_driver[F1], f_driver[F2]) > VEH.mu * f_driver[F3] + 300.0  # the driver exceeds the cone
    if brake_release == 'never':
        assert r.correction == 0.0 and r.target_force == B and r.release == 0.0 and r.release_binding == ''
        assert 'withheld' in r.message and 'brake_release=never' in r.message, r.message
        return
    assert r.correction > 300.0 and r.release == r.correction and r.release_binding == 'friction'
    f = _forces_at(uturn, r.s[0], 10.0, r.target_force)
    assert math.hypot(f[F1], f[F2]) == pytest.approx(VEH.mu * f[F3], abs=F_TOL)
    assert 'brake release' in r.message and 'friction cone' in r.message, r.message


def test_brake_release_setting_is_validated():
    with pytest.raises(PlannerInputError, match='brake_release'):
        PlannerSettings(brake_release='sometimes')


def test_maximum_braking_fallback_prints_zero_not_minus_zero(uturn):
    """20 m/s in the U-turn (limit 11.5 m/s): the lateral force takes the whole cone, the maximum-braking fallback
    has F1 = 0 and says so as '0 N', never '-0 N'."""
    settings, _ = FORCED_MISSES[0]
    r = BrakingPlanner(VEH, StageConfig(), settings).plan(uturn, IN_TURN, 0.0, 0.0, 20.0, 0.0)
    assert r.fallback == 'max_braking', r.message
    assert 'F1 = 0 N' in r.message and '-0 N' not in r.message, r.message
    assert r.correction == 0.0 and r.target_force == 0.0
