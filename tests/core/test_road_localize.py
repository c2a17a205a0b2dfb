"""Localization round trips (s, y, theta_s, n) -> world pose -> (s, y, theta_s, n), and off-road errors.

Tolerance 1e-6 m / 1e-6 rad as required; Newton stops on a step < 1e-10 m, so the achieved error is
~1e-9 or better and any bias (wrong foot point, wrong sign of theta_s) fails by orders of magnitude.
"""

from pathlib import Path

import numpy as np
import pytest

from nonplanar_safety.road import BUILTIN_ROADS, Localizer, OffRoadError, RoadError, load_road

EXAMPLE = Path(__file__).resolve().parents[2] / 'ros2_ws/src/nonplanar_safety/config/roads/mountain_s_curve.yaml'
TOL = 1e-6


def _pose(road, s, y, th, n):
    g = road.geometry(s, y)
    p = g.p.x + n * g.normal
    return p, g.body_frame(th)


def _check(pose, s, y, th, n):
    assert abs(pose.s - s) < TOL and abs(pose.y - y) < TOL
    assert abs(np.angle(np.exp(1j * (pose.theta_s - th)))) < TOL
    assert abs(pose.n - n) < TOL


@pytest.mark.parametrize('name', [*sorted(BUILTIN_ROADS), 'example'])
def test_round_trip_cold_and_warm(name):
    road = load_road(EXAMPLE if name == 'example' else name)
    rng = np.random.default_rng(4)
    loc = Localizer(road)
    # cold start (global search) at random poses
    for _ in range(15):
        s = rng.uniform(road.s_min, road.s_max)
        y = rng.uniform(-0.95, 0.95) * road.half_width
        th, n = rng.uniform(-np.pi, np.pi), rng.uniform(0.0, 0.8)
        loc.reset()
        _check(loc.update(*_pose(road, s, y, th, n)), s, y, th, n)
        assert loc.used_global
    # warm start along a drive (0.5 m steps, weaving across the lane)
    loc.reset()
    for s in np.arange(0.0, road.s_max, 0.5):
        y = 1.5 * np.sin(s / 7.0)
        th, n = 0.2 * np.cos(s / 5.0), 0.55
        _check(loc.update(*_pose(road, s, y, th, n)), s, y, th, n)
    assert not loc.used_global and loc.iterations <= 6


def test_warm_start_failure_falls_back_to_global():
    road = load_road('uturn')
    loc = Localizer(road)
    loc.update(*_pose(road, 10.0, 0.0, 0.0, 0.5))
    # teleport to the other straight (50 m away across the U): the warm start from s=10 must not be trusted
    s, y = 170.0, 1.0
    pose = loc.update(*_pose(road, s, y, 0.1, 0.5))
    _check(pose, s, y, 0.1, 0.5)


def test_explicit_warm_start_skips_the_global_search_and_a_bad_one_falls_back_to_it():
    """warm_start(s, y): what the safety node does with the last pose when a new road patch arrives."""
    road = load_road('uturn')
    s, y, th, n = 95.0, 0.8, 0.1, 0.55
    loc = Localizer(road)
    loc.warm_start(s - 0.3, y + 0.1)  # the last pose, one cycle behind
    _check(loc.update(*_pose(road, s, y, th, n)), s, y, th, n)
    assert not loc.used_global and loc.iterations <= 4
    far = Localizer(road)
    far.warm_start(10.0, 0.0)  # on the other straight of the U: converges off the point, global search instead
    _check(far.update(*_pose(road, 170.0, 1.0, th, n)), 170.0, 1.0, th, n)
    assert far.used_global
    with pytest.raises(RoadError, match='warm_start'):
        loc.warm_start(float('nan'), 0.0)


def test_body_pitch_does_not_bias_theta():
    road = load_road('crest')
    g = road.geometry(20.0, 0.0)
    p, B = _pose(road, 20.0, 0.0, 0.3, 0.5)
    # pitch the body by 0.05 rad about e2: e1 leaves the tangent plane, theta_s is its projected angle
    c, s = np.cos(0.05), np.sin(0.05)
    Rp = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    pose = Localizer(road).update(p, B @ Rp)
    assert abs(pose.theta_s - 0.3) < TOL and g.normal[2] > 0


@pytest.mark.parametrize(
    ('s', 'y', 'n', 'what'),
    [(50.0, 7.5, 0.5, 'y='), (50.0, -9.0, 0.5, 'y='), (-8.0, 0.0, 0.5, 's='), (108.0, 0.0, 0.5, 's='),
     (50.0, 0.0, 40.0, 'n=')],
)  # fmt: skip
def test_off_road_errors(s, y, n, what):
    road = load_road('straight')
    p = np.array([s, y, n])
    with pytest.raises(OffRoadError, match=what):
        Localizer(road).update(p, np.eye(3))
    # also from a warm start on the road
    loc = Localizer(road)
    loc.update(np.array([50.0, 0.0, 0.5]), np.eye(3))
    with pytest.raises(OffRoadError):
        loc.update(p, np.eye(3))


def test_bad_input():
    loc = Localizer(load_road('straight'))
    with pytest.raises(RoadError, match='position_world'):
        loc.update([1.0, np.nan, 0.0], np.eye(3))
    with pytest.raises(RoadError, match='position_world'):
        loc.update([1.0, 0.0], np.eye(3))
    with pytest.raises(RoadError, match='R_world_body'):
        loc.update([1.0, 0.0, 0.0], np.eye(2))


def test_the_global_search_grid_is_bounded():
    """The Localizer's search grid is sized by the surface's s range: an absurd range is refused, not allocated."""
    from types import SimpleNamespace

    from nonplanar_safety.road.localize import MAX_SEARCH_POINTS

    huge = SimpleNamespace(s_min=0.0, s_max=1e15, half_width=3.0)
    with pytest.raises(RoadError, match=f'more than {MAX_SEARCH_POINTS} search stations'):
        Localizer(huge)
    with pytest.raises(RoadError, match='search stations'):
        Localizer(SimpleNamespace(s_min=-1.7e308, s_max=1.7e308, half_width=3.0))  # the range overflows to inf
