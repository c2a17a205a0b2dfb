"""Per-stage adherence: the resolution rule, the envelope's closed form with a friction profile, and the planner.

Tolerances: the flat circle's steady-state limit is v = sqrt(mu g R) in closed form; the envelope computes it from
the affine coefficients, so the two agree to rounding (asserted to 1e-9 relative, well inside the 0.5 % the
issue asks for). The planner's speeds are compared with 2e-3 m/s (the solver's accuracy is ~1e-6 m/s; 2e-3 is
the tolerance of the other envelope tests).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from nonplanar_safety.adherence import (
    AdherenceError,
    AdherenceEstimate,
    AdherencePolicy,
    AdherenceSource,
    resolve_adherence,
)
from nonplanar_safety.cli.envelope_cli import main as envelope_main
from nonplanar_safety.limits import stage_coefficients, steady_state_limit
from nonplanar_safety.planner import BrakingPlanner, PlanStatus
from nonplanar_safety.road import GRAVITY, Road, load_road
from nonplanar_safety.road.friction import FrictionProfile, station_cells
from nonplanar_safety.stages import StageConfig
from nonplanar_safety.vehicle import VehicleParams

MAP, EST, DEF = AdherenceSource.MAP, AdherenceSource.ESTIMATE, AdherenceSource.DEFAULT
RADIUS = 50.0
V_TOL = 2e-3  # [m/s]


def _circle(tmp_path):
    path = tmp_path / 'circle.yaml'
    path.write_text(
        'name: circle\nlane_width: 3.5\nlane_offset: 0.0\nhalf_width: 6.0\n'
        f'planView:\n  - {{type: arc, length: 300.0, x: 0.0, y: 0.0, hdg: 0.0, curvature: {1.0 / RADIUS}}}\n'
    )
    return path


def test_resolution_rule():
    policy = AdherencePolicy(default_mu=0.6, min_confidence=0.5)
    m = np.array([0.9, np.nan, 0.4, 0.9, np.nan])
    d = np.array([0.0, 10.0, 20.0, 40.0, 60.0])
    r = resolve_adherence(m, d, policy)
    np.testing.assert_array_equal(r.mu, [0.9, 0.6, 0.4, 0.9, 0.6])
    np.testing.assert_array_equal(r.source, [MAP, DEF, MAP, MAP, DEF])
    # an applicable, confident estimate lowers the map and replaces the default, never raises the map
    r = resolve_adherence(m, d, policy, AdherenceEstimate(0.5, 0.8, 30.0))
    np.testing.assert_array_equal(r.mu, [0.5, 0.5, 0.4, 0.9, 0.6])
    np.testing.assert_array_equal(r.source, [EST, EST, MAP, MAP, DEF])
    r = resolve_adherence(m, d, policy, AdherenceEstimate(1.2, 1.0, 100.0))
    np.testing.assert_array_equal(r.mu, [0.9, 1.2, 0.4, 0.9, 1.2])  # where the map is silent the estimate speaks
    assert r.lowest() == (0.4, MAP) and r.count(EST) == 2
    # below the confidence threshold the estimate is ignored
    r = resolve_adherence(m, d, policy, AdherenceEstimate(0.1, 0.49, 100.0))
    np.testing.assert_array_equal(r.source, [MAP, DEF, MAP, MAP, DEF])


def test_resolution_refuses_bad_input():
    with pytest.raises(AdherenceError, match='estimate.confidence'):
        AdherenceEstimate(0.5, 1.5, 10.0)
    with pytest.raises(AdherenceError, match='estimate.value'):
        AdherenceEstimate(float('nan'), 0.5, 10.0)
    with pytest.raises(AdherenceError, match='default_mu'):
        AdherencePolicy(0.0)
    with pytest.raises(AdherenceError, match='one shape'):
        resolve_adherence(np.zeros(3), np.zeros(2), AdherencePolicy(0.5))
    with pytest.raises(AdherenceError, match='outside'):
        resolve_adherence(np.array([5.0]), np.zeros(1), AdherencePolicy(0.5))


def test_station_cells_are_half_way_to_the_neighbours():
    lo, hi = station_cells(np.array([0.0, 2.0, 6.0]))
    np.testing.assert_array_equal(lo, [0.0, 1.0, 4.0])
    np.testing.assert_array_equal(hi, [1.0, 4.0, 6.0])
    lo, hi = station_cells(np.array([0.0, 2.0, 6.0]), -1.0, 8.0)  # a patch node's cell reaches beyond the ends
    np.testing.assert_array_equal(lo, [-1.0, 1.0, 4.0])
    np.testing.assert_array_equal(hi, [1.0, 4.0, 8.0])


def test_envelope_of_a_flat_circle_with_a_friction_profile_is_the_closed_form_per_station(tmp_path, capsys):
    """v_max = sqrt(mu g R) at each station, with mu the lowest stated over the station's cell [s - ds/2, s + ds/2]
    (--mu where none is stated)."""
    profile = '0:0.9,100:0.4,120.2:1.1,200:-'
    code = envelope_main(['--road', str(_circle(tmp_path)), '--mu', '0.7', '--mu-profile', profile, '--json'])
    out = json.loads(capsys.readouterr().out)
    assert code == 0
    st = out['stations']
    s = np.array(st['s'])

    def stated(station):  # independent of the code: the records by hand
        lo, hi = max(station - 0.5, 0.0), min(station + 0.5, s[-1])
        pieces = [(0.0, 100.0, 0.9), (100.0, 120.2, 0.4), (120.2, 200.0, 1.1)]
        values = [mu for a, b, mu in pieces if lo < b and hi >= a]
        return min(values) if values else 0.7

    mu = np.array([stated(x) for x in s])
    np.testing.assert_array_equal(st['mu'], mu)
    assert st['mu_source'][99:102] == ['map'] * 3 and set(st['mu_source'][201:]) == {'default'}
    np.testing.assert_allclose(st['v_max'], np.sqrt(mu * GRAVITY * RADIUS), rtol=1e-9)
    assert set(st['binding']) == {'friction'}
    assert mu[100] == 0.4 and mu[99] == 0.9 and mu[120] == 0.4 and mu[121] == 1.1  # the cells at the steps


def test_envelope_mu_profile_refused_with_a_clear_message(tmp_path, capsys):
    for bad, match in (('0:0.9,50', 'expected S:MU'), ('0:0.9,500:0.4', 'outside the road'), ('0:9', 'outside')):
        code = envelope_main(['--road', str(_circle(tmp_path)), '--mu-profile', bad])
        assert code == 2
        assert match in capsys.readouterr().err


def _uturn_wet() -> Road:
    road = load_road('uturn')
    return road.with_friction(FrictionProfile(np.array([0.0, 90.0, 110.0]), np.array([0.9, 0.4, 0.9])))


def test_planner_slows_for_a_stated_wet_patch_and_records_where_each_mu_came_from():
    """The plan's speed at every stage is within that stage's steady-state limit with its own mu, so it is at the
    wet patch's (lower) limit there; the same road without the patch plans faster through it."""
    vehicle = VehicleParams(mu=0.9)
    config = StageConfig(horizon=120.0, n_stages=121)
    wet, dry = _uturn_wet(), load_road('uturn')
    s0 = 20.0
    y0 = float(wet.lane_center_y(s0))
    r_wet = BrakingPlanner(vehicle, config).plan(wet, s0, y0, 0.0, 15.0)
    r_dry = BrakingPlanner(vehicle, config).plan(dry, s0, y0, 0.0, 15.0)
    assert r_wet.status is PlanStatus.OPTIMAL and r_dry.status is PlanStatus.OPTIMAL
    patch = (r_wet.s >= 90.0) & (r_wet.s < 110.0)
    assert r_wet.adherence.count(AdherenceSource.MAP) == 121
    np.testing.assert_array_equal(r_wet.adherence.mu[patch], 0.4)
    coeffs = stage_coefficients(wet, vehicle, r_wet.s, wet.lane_center_y(r_wet.s), mu=0.4)
    v_wet_limit = steady_state_limit(coeffs)[0][patch]
    assert np.all(r_wet.v[patch] <= v_wet_limit + V_TOL)
    assert r_dry.v[patch].min() > r_wet.v[patch].max() + 1.0
    assert r_wet.correction < r_dry.correction  # it brakes harder now for the patch ahead
    assert r_dry.adherence.count(AdherenceSource.DEFAULT) == 121


def test_planner_takes_a_confident_estimate_where_it_applies():
    vehicle = VehicleParams(mu=0.9)
    config = StageConfig(horizon=60.0, n_stages=61)
    road = load_road('straight')
    planner = BrakingPlanner(vehicle, config)
    r = planner.plan(road, 10.0, 0.0, 0.0, 20.0, estimate=AdherenceEstimate(0.3, 0.9, 25.0))
    near = r.s - 10.0 <= 25.0
    np.testing.assert_array_equal(r.adherence.mu[near], 0.3)
    np.testing.assert_array_equal(r.adherence.source[~near], AdherenceSource.DEFAULT)
    assert math.isclose(r.adherence.lowest()[0], 0.3)
    r = planner.plan(road, 10.0, 0.0, 0.0, 20.0, estimate=AdherenceEstimate(0.3, 0.1, 25.0))
    assert r.adherence.count(AdherenceSource.ESTIMATE) == 0
