"""Predictive-braking SOCP (nonplanar_safety.planner): physics, tie-break, fallbacks, cross-check.

Tolerances: Clarabel solves to ~1e-8 relative gap; we compare speeds to 2e-3 m/s and forces to
2e-3 m g (well above solver accuracy, well below any physically meaningful difference).
"""

from __future__ import annotations

import math

import cvxpy as cp
import numpy as np
import pytest

from nonplanar_safety.limits import CONST, F1, F2, F3, V2, VDOT, stage_coefficients, steady_state_limit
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


def test_time_limit_and_solver_failure_fall_back_to_maximum_braking():
    road = load_road('straight', {'length': 300.0})
    config = StageConfig(horizon=100.0, n_stages=50)
    for settings, status in (
        (PlannerSettings(time_limit=1e-9), PlanStatus.TIME_LIMIT),
        (PlannerSettings(max_iter=1), PlanStatus.SOLVER_FAILED),
    ):
        r = BrakingPlanner(VEH, config, settings).plan(road, 0.0, 0.0, 0.0, 20.0, -1000.0)
        assert r.status is status, r.solver_status
        assert r.target_force == pytest.approx(-VEH.mu * MG, rel=1e-9)  # flat straight: -mu m g
        assert r.correction == pytest.approx(-VEH.mu * MG + 1000.0, rel=1e-9)
        assert 'fallback' in r.message and r.solver_status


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
    cons += [cp.SOC(coeffs.mu * f3, cp.vstack([f1, f2]), axis=0)]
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
