"""Analytic partials of the roads agree with central finite differences.

Step h = 1e-4 m. The central-difference truncation error is h^2/6 |x'''| <= 1e-8 * 6 = 6e-8 for these roads
(third derivatives below ~6 1/m^2 including the y-lever on banked curves) and the rounding error is
~1e-16 * |x| / h <= 1e-16 * 200 / 1e-4 = 2e-10, so a tolerance of 1e-6 is a factor >10 above the expected
error while any wrong sign or missing term (>= 1e-3 on these roads) fails.
Samples closer than 2 h to a breakpoint (where x_ss is one-sided) are skipped.
"""

from pathlib import Path

import numpy as np
import pytest

from nonplanar_safety.road import BUILTIN_ROADS, Road, load_road

EXAMPLE = Path(__file__).resolve().parents[2] / 'ros2_ws/src/nonplanar_safety/config/roads/mountain_s_curve.yaml'
H = 1e-4
TOL = 1e-6


def _samples(road: Road, n: int = 400, seed: int = 0):
    rng = np.random.default_rng(seed)
    s = rng.uniform(road.s_min, road.s_max, n)
    y = rng.uniform(-road.half_width, road.half_width, n)
    ok = np.min(np.abs(s[:, None] - road.breakpoints[None, :]), axis=1) > 2 * H
    if road.lateral_breakpoints.size:
        ok &= np.min(np.abs(y[:, None] - road.lateral_breakpoints[None, :]), axis=1) > 2 * H
    return s[ok], y[ok]


def _check_fd(road: Road, s, y):
    p = road.partials(s, y)
    sp, sm = road.partials(s + H, y), road.partials(s - H, y)
    yp, ym = road.partials(s, y + H), road.partials(s, y - H)
    checks = {
        'xs': ((sp.x - sm.x) / (2 * H), p.xs),
        'xy': ((yp.x - ym.x) / (2 * H), p.xy),
        'xss': ((sp.xs - sm.xs) / (2 * H), p.xss),
        'xsy (d/dy xs)': ((yp.xs - ym.xs) / (2 * H), p.xsy),
        'xsy (d/ds xy)': ((sp.xy - sm.xy) / (2 * H), p.xsy),
        'xyy': ((yp.xy - ym.xy) / (2 * H), p.xyy),
    }
    for name, (fd, an) in checks.items():
        err = np.abs(fd - an).max()
        assert err < TOL, f'{road.name}: {name} differs from central differences by {err:.3e}'


@pytest.mark.parametrize('name', sorted(BUILTIN_ROADS))
def test_builtin_partials_match_finite_differences(name):
    road = load_road(name)
    _check_fd(road, *_samples(road))


@pytest.mark.parametrize('name', ['banked_turn', 'uturn', 'flat_turn'])
def test_builtin_with_clothoids_and_right_turn(name):
    # clothoid transitions and a right turn (negative curvature / bank sign flip)
    road = load_road(name, {'spiral_length': 15, 'angle_deg': -120})
    _check_fd(road, *_samples(road, seed=1))


def test_example_file_partials_match_finite_differences():
    road = load_road(EXAMPLE)
    kinds = {e.kind for e in road.plan.elements}
    assert kinds == {'line', 'arc', 'spiral'}
    assert not road.elevation_profile.is_zero and not road.superelevation_profile.is_zero
    assert not road.shape_profile.is_zero
    _check_fd(road, *_samples(road, n=600, seed=2))


def test_partials_shapes_broadcast_and_scalar():
    road = load_road(EXAMPLE)
    s = np.linspace(1.0, 170.0, 12).reshape(3, 4)
    p = road.partials(s, 0.3)
    assert p.x.shape == (3, 4, 3) and p.xss.shape == (3, 4, 3)
    q = road.partials(s[1, 2], 0.3)
    assert q.x.shape == (3,)
    np.testing.assert_array_equal(q.xss, p.xss[1, 2])


def test_partials_reject_nan():
    road = load_road('uturn')
    from nonplanar_safety.road import RoadError

    with pytest.raises(RoadError, match='non-finite'):
        road.partials(np.array([1.0, np.nan]), 0.0)


@pytest.mark.parametrize(
    'extra',
    [
        {'lateralProfile': {'shape': [{'t': -6, 'a': 0.01, 'b': 0.002, 'c': -0.003, 'd': 0.0001}]}},
        {'lateralProfile': {'superelevation': [{'s': 0, 'a': 0.05, 'b': 0.001, 'c': -2e-5, 'd': 1e-7}]}},
        {'elevationProfile': [{'s': 0, 'a': 1.0, 'b': -0.03, 'c': 2e-4, 'd': -1e-6}]},
    ],
    ids=['shape_only', 'bank_only', 'elevation_only'],
)
def test_single_feature_roads(extra):
    """Each profile alone on a clothoid curve (exercises the code paths that skip zero profiles)."""
    road = Road.from_mapping(
        {
            'planView': [
                {'type': 'spiral', 'length': 40, 'curvStart': 0.0, 'curvEnd': 0.04},
                {'type': 'arc', 'length': 30, 'curvature': 0.04},
            ],
            'half_width': 5.0,
            **extra,
        }
    )
    _check_fd(road, *_samples(road, seed=6))
