"""The steady-state safe-speed window v_min <= v <= v_max (nonplanar_safety.limits.steady_state_window).

Tolerances: closed forms that the model reproduces with the same equations (only floating-point rounding) use
rel 1e-9, as in test_limits; the independent check by scanning the speed on a grid uses the grid step (1e-4 m/s);
where the stage holds at standstill the window's v_max must be bit-identical to steady_state_limit.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from nonplanar_safety.limits import (
    CONST,
    V2,
    LimitsError,
    holds_at_standstill,
    stage_coefficients,
    steady_state_limit,
    steady_state_window,
)
from nonplanar_safety.road import GRAVITY as g
from nonplanar_safety.road import PlaneSurface, load_road
from nonplanar_safety.vehicle import WHEEL_NAMES, VehicleParams

VEH = VehicleParams()
EXACT = 1e-9
VELODROME = Path(__file__).resolve().parents[1] / 'data' / 'maps' / 'xodr__velodrome.xodr'
#: The velodrome's bank (superelevation 1.0472 rad in the arcs), arc radius (curvature 0.008 1/m) and the
#: followed lane's centre (lane -1, 3 m wide: 1.5 m right of the reference line, on the outside of the left turn).
BANK, ARC_RADIUS, LANE_OFFSET = math.pi / 3.0, 125.0, 1.5
ARC = (607.31, 892.69)  # s range of the constant-curvature, constant-bank arc [m]


def _banked_turn(bank: float, radius: float = 30.0):
    params = {'radius': radius, 'angle_deg': 90.0, 'spiral_length': 0.0, 'lead_in': 30.0}
    road = load_road('banked_turn', {**params, 'cross_slope': math.tan(bank)})
    return road, 30.0 + 0.5 * radius * math.pi / 2.0


def _window_closed_form(bank: float, mu: float, radius: float) -> tuple[float, float]:
    """(v_min^2, v_max^2) of a point mass on a circle of ``radius`` banked at ``bank`` (0 and inf where unbounded)."""
    sn, cs = math.sin(bank), math.cos(bank)
    lo = g * radius * (sn - mu * cs) / (cs + mu * sn)
    den = cs - mu * sn
    hi = g * radius * (sn + mu * cs) / den if den > 0.0 else math.inf
    return max(lo, 0.0), hi


@pytest.mark.parametrize(
    'bank_deg, mu',
    [(60.0, 0.5), (45.0, 0.5), (60.0, 1.0), (20.0, 0.8), (0.0, 1.0)],
)
def test_banked_circle_window_matches_the_closed_form(bank_deg, mu):
    """Point mass on a banked circle: v^2 = g R (sin -/+ mu cos) / (cos +/- mu sin). The model's centre of mass
    is h above the road along the tilted normal, so it circles at R_eff = R - h sin(bank) (test_limits). The
    vehicle's centre of mass is low enough (0.3 m over a 0.8 m half track) that friction binds before a wheel lifts
    at both ends of the window."""
    road, s = _banked_turn(math.radians(bank_deg))
    vehicle = VEH.replace(mu=mu, com_height=0.3)
    bank = math.radians(bank_deg)
    lo, hi = _window_closed_form(bank, mu, 30.0 - vehicle.com_height * math.sin(bank))
    w = steady_state_window(stage_coefficients(road, vehicle, [s], [0.0]), v_cap=100.0)
    assert w.v_min[0] ** 2 == pytest.approx(lo, rel=EXACT, abs=1e-9)
    assert w.binding_min[0] == ('none' if lo == 0.0 else 'friction')
    if hi < 100.0**2:
        assert w.v_max[0] ** 2 == pytest.approx(hi, rel=EXACT)
        assert w.binding_max[0] == 'friction'
    else:
        assert w.v_max[0] == 100.0 and w.binding_max[0] == 'none'
    assert w.safe[0]


@pytest.mark.parametrize('bank_deg, mu', [(20.0, 0.8), (0.0, 1.0), (30.0, 0.6)])
def test_where_the_car_holds_at_standstill_v_max_is_the_standstill_limit(bank_deg, mu):
    """mu >= tan(bank): v_min = 0 and v_max is steady_state_limit's number, bit for bit (the same root)."""
    road, s = _banked_turn(math.radians(bank_deg))
    coeffs = stage_coefficients(road, VEH.replace(mu=mu), [s], [0.0])
    w = steady_state_window(coeffs)
    v, binding = steady_state_limit(coeffs)
    assert w.v_min[0] == 0.0 and w.binding_min[0] == 'none'
    assert w.v_max[0] == v[0] and w.binding_max[0] == binding[0]


@pytest.fixture(scope='module')
def velodrome():
    road = load_road(str(VELODROME))
    s = np.arange(road.s_min, road.s_max + 1e-9, 1.0)
    y = np.asarray(road.lane_center_y(s), float) * np.ones_like(s)
    return road, s, y


def test_velodrome_arc_v_min_matches_the_closed_form(velodrome):
    """The 60 degree arc at mu = 1 < tan(60 deg): the lane centre is 1.5 m up the bank, so it circles at
    R = 125 + 1.5 cos(60 deg) m and the centre of mass at R - h sin(60 deg); v_min = 18.14 m/s, and nothing binds
    above it (mu > cot(60 deg): no upper friction limit, and the wheel loads grow with speed)."""
    road, s, y = velodrome
    arc = (s > ARC[0]) & (s < ARC[1])
    w = steady_state_window(stage_coefficients(road, VEH, s[arc], y[arc]))
    radius = ARC_RADIUS + LANE_OFFSET * math.cos(BANK) - VEH.com_height * math.sin(BANK)
    lo, _ = _window_closed_form(BANK, VEH.mu, radius)
    np.testing.assert_allclose(w.v_min**2, lo, rtol=EXACT)
    assert math.sqrt(lo) == pytest.approx(18.143, abs=1e-3)
    assert set(w.binding_min) == {'friction'} and set(w.binding_max) == {'none'}
    assert np.all(w.v_max == 100.0)


def test_velodrome_window_replaces_the_zero_limit_and_keeps_the_rest(velodrome):
    """Where steady_state_limit reports 0 (the car slides at standstill: 710 of the 2001 stations at 1 m), the
    window has v_min > 0 and a positive v_max (and holds_at_standstill is False); everywhere else v_min = 0 and v_max
    is unchanged, bit for bit."""
    road, s, y = velodrome
    coeffs = stage_coefficients(road, VEH, s, y)
    w = steady_state_window(coeffs)
    v_old, b_old = steady_state_limit(coeffs)
    zero = v_old == 0.0
    assert s.size == 2001 and np.count_nonzero(zero) == 710
    np.testing.assert_array_equal(w.v_min > 0.0, zero)
    np.testing.assert_array_equal(holds_at_standstill(coeffs), ~zero)
    assert np.all(w.v_max[zero] > w.v_min[zero]) and np.all(w.safe)
    np.testing.assert_array_equal(w.v_max[~zero], v_old[~zero])
    assert [b for b, z in zip(w.binding_max, zero, strict=True) if not z] == [
        b for b, z in zip(b_old, zero, strict=True) if not z
    ]


def test_velodrome_window_agrees_with_a_speed_scan(velodrome):
    """Independent check: every 25th station with v_min > 0 (the spirals included, where bank and curvature vary),
    the constraints evaluated directly at grid speeds: on a 1e-4 m/s grid 0.5 m/s around each end of the window
    the first and last safe speeds bracket the ends to one step, and on a 0.01 m/s grid over [0, v_cap] the safe
    speeds are exactly those inside the window (an interval, no holes)."""
    road, s, y = velodrome
    coeffs = stage_coefficients(road, VEH, s, y)
    w = steady_state_window(coeffs)

    def safe_at(k, v):
        basis = np.stack([v**2, np.zeros_like(v), np.ones_like(v)], -1)
        F, loads = basis @ coeffs.F[k].T, basis @ coeffs.loads[k].T
        return (np.hypot(F[:, 0], F[:, 1]) <= coeffs.mu[k] * F[:, 2]) & (loads.min(axis=1) >= 0.0)

    coarse = np.arange(0.0, 100.0 + 5e-3, 0.01)
    stations = np.flatnonzero(w.v_min > 0.0)[::25]
    for k in stations:
        lo = np.arange(w.v_min[k] - 0.5, w.v_min[k] + 0.5, 1e-4)
        assert lo[safe_at(k, lo)][0] == pytest.approx(w.v_min[k], abs=1e-4)
        hi = np.arange(w.v_max[k] - 0.5, w.v_max[k] + 0.5, 1e-4)
        if w.v_max[k] < 100.0:
            assert hi[safe_at(k, hi)][-1] == pytest.approx(w.v_max[k], abs=1e-4)
        else:  # capped: still safe at and above the cap
            assert safe_at(k, hi).all()
        inside = (coarse >= w.v_min[k]) & (coarse <= w.v_max[k])
        np.testing.assert_array_equal(safe_at(k, coarse), inside)
    assert stations.size == 29


def test_a_wheel_that_lifts_at_standstill_sets_v_min():
    """The velodrome-like bank with a high centre of mass (tan(60 deg) > half track / height = 0.8 / 0.7): at rest
    the car tips over the lower wheels; the upper wheels are loaded again above some speed: v_min is where the
    last of them, affine in v^2, reaches zero load."""
    road, s = _banked_turn(BANK, radius=ARC_RADIUS)
    vehicle = VEH.replace(mu=2.0, com_height=0.7)  # mu > tan(60 deg): friction alone would hold at rest
    coeffs = stage_coefficients(road, vehicle, [s], [0.0])
    w = steady_state_window(coeffs)
    assert w.binding_min[0] in WHEEL_NAMES and w.v_min[0] > 0.0
    i = WHEEL_NAMES.index(w.binding_min[0])
    load = coeffs.loads[0, i]
    assert load[V2] * w.v_min[0] ** 2 + load[CONST] == pytest.approx(0.0, abs=1e-9 * vehicle.mass * g)


def test_no_safe_speed_is_reported_as_v_min_above_v_max():
    """A 60 % grade with mu = 0.5 and no drag: the grade's pull does not depend on the speed, so no speed is safe.
    v_max = 0 (as steady_state_limit), v_min > v_max, safe False, and the cone is named."""
    slope = PlaneSurface(u=(1.0, 0.0, 0.6))
    coeffs = stage_coefficients(slope, VEH.replace(mu=0.5), [0.0], [0.0])
    w = steady_state_window(coeffs, v_cap=80.0)
    assert w.v_max[0] == 0.0 and w.v_min[0] == 80.0 and not w.safe[0]
    assert w.binding_max[0] == 'friction' and w.binding_min[0] == 'friction'
    assert steady_state_limit(coeffs)[0][0] == 0.0


@pytest.mark.parametrize('v_cap', [0.0, -1.0, float('nan'), float('inf'), '100'])
def test_invalid_cap_is_named(v_cap):
    coeffs = stage_coefficients(load_road('straight'), VEH, [10.0], [0.0])
    with pytest.raises(LimitsError, match='v_cap'):
        steady_state_window(coeffs, v_cap=v_cap)
