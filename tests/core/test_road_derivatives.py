"""Analytic partials of the roads agree with central finite differences (step, tolerance and why:
tests/core/road_fd.py)."""

from pathlib import Path

import numpy as np
import pytest
from road_fd import assert_partials_match_fd, fd_samples

from nonplanar_safety.road import BUILTIN_ROADS, Road, load_road

EXAMPLE = Path(__file__).resolve().parents[2] / 'ros2_ws/src/nonplanar_safety/config/roads/mountain_s_curve.yaml'


@pytest.mark.parametrize('name', sorted(BUILTIN_ROADS))
def test_builtin_partials_match_finite_differences(name):
    road = load_road(name)
    assert_partials_match_fd(road, *fd_samples(road))


@pytest.mark.parametrize('name', ['banked_turn', 'uturn', 'flat_turn'])
def test_builtin_with_clothoids_and_right_turn(name):
    # clothoid transitions and a right turn (negative curvature / bank sign flip)
    road = load_road(name, {'spiral_length': 15, 'angle_deg': -120})
    assert_partials_match_fd(road, *fd_samples(road, seed=1))


def test_example_file_partials_match_finite_differences():
    road = load_road(EXAMPLE)
    kinds = {e.kind for e in road.plan.elements}
    assert kinds == {'line', 'arc', 'spiral'}
    assert not road.elevation_profile.is_zero and not road.superelevation_profile.is_zero
    assert not road.shape_profile.is_zero
    assert_partials_match_fd(road, *fd_samples(road, n=600, seed=2))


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
    assert_partials_match_fd(road, *fd_samples(road, seed=6))
