"""Stated road adherence: the friction profile, its range minimum, road YAML records, and the patch's node values.

Tolerances: the profile and the patch return stated values, not computed ones, so they are compared exactly (a
minimum of stated numbers is one of them); stations are compared to 1e-9 m (sums of spacings).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from nonplanar_safety.road import PatchSurface, Road, RoadError, load_road, sample_patch
from nonplanar_safety.road.friction import MAX_MU, MIN_MU, FrictionProfile, RangeMin
from nonplanar_safety.road.lane_frame import LaneFrame

WET = [{'s': 0.0, 'mu': 0.9}, {'s': 90.0, 'mu': 0.4}, {'s': 110.0, 'mu': 0.9}]


def _uturn(friction=WET) -> Road:
    d = dict(load_road('uturn').definition)
    d['friction'] = friction
    return Road.from_mapping(d)


def test_range_min_matches_brute_force_with_unknown_entries():
    rng = np.random.default_rng(3)
    for n in (1, 2, 3, 7, 64, 100):
        values = rng.uniform(0.1, 1.2, (n, 3))
        values[rng.random((n, 3)) < 0.3] = np.nan
        table = RangeMin(values)
        i0 = rng.integers(0, n, 200)
        i1 = np.maximum(i0, rng.integers(0, n, 200))
        got = table.query(i0, i1)
        for k in range(200):
            block = values[i0[k] : i1[k] + 1]
            want = np.where(np.isnan(block).all(axis=0), np.nan, np.nanmin(np.where(np.isnan(block), 9.0, block), 0))
            np.testing.assert_array_equal(got[k], want)


def test_profile_lowest_is_the_minimum_over_overlapping_records():
    prof = FrictionProfile(np.array([10.0, 20.0, 30.0, 40.0]), np.array([0.9, 0.3, np.nan, 0.6]))
    lo = np.array([0.0, 0.0, 10.0, 19.99, 20.0, 25.0, 30.0, 35.0, 0.0, 39.0, 45.0, 5.0])
    hi = np.array([9.99, 10.0, 19.99, 19.99, 29.0, 35.0, 39.0, 40.0, 100.0, 39.9, 1e4, 5.0])
    want = [np.nan, 0.9, 0.9, 0.9, 0.3, 0.3, np.nan, 0.6, 0.3, np.nan, 0.6, np.nan]
    np.testing.assert_array_equal(prof.lowest(lo, hi), want)
    np.testing.assert_array_equal(FrictionProfile.unknown().lowest(lo, hi), np.full(lo.shape, np.nan))


def test_profile_refuses_bad_records():
    with pytest.raises(RoadError, match='strictly increasing'):
        FrictionProfile(np.array([0.0, 0.0]), np.array([0.5, 0.6]))
    with pytest.raises(RoadError, match='outside'):
        FrictionProfile(np.array([0.0]), np.array([MAX_MU * 1.01]))
    with pytest.raises(RoadError, match='outside'):
        FrictionProfile(np.array([0.0]), np.array([MIN_MU / 2]))


def test_road_yaml_friction_round_trips_and_is_kept_by_the_planar_model():
    road = _uturn(WET + [{'s': 150.0, 'mu': None}])
    assert road.definition['friction'][-1] == {'s': 150.0, 'mu': None}
    again = Road.from_mapping(road.definition)
    for r in (again, road.planar()):
        np.testing.assert_array_equal(r.friction_profile.start, [0.0, 90.0, 110.0, 150.0])
        np.testing.assert_array_equal(r.friction_profile.mu, [0.9, 0.4, 0.9, np.nan])
    np.testing.assert_array_equal(road.friction([50.0, 95.0, 109.0, 160.0], [60.0, 96.0, 111.0, 170.0], 0.0),
                                  [0.9, 0.4, 0.4, np.nan])  # fmt: skip
    assert road.planar().friction(95.0, 96.0, 3.0) == 0.4  # flat geometry, the same tires


@pytest.mark.parametrize(
    ('records', 'match'),
    [
        ([{'s': 10.0, 'mu': 0.9}, {'s': 5.0, 'mu': 0.4}], r'friction\[1\]\.s: records must be sorted'),
        ([{'s': 0.0, 'mu': 0.0}], r'friction\[0\]\.mu: 0.0 outside'),
        ([{'s': 0.0, 'mu': 4.0}], r'friction\[0\]\.mu: 4.0 outside'),
        ([{'s': 0.0, 'mu': float('nan')}], r'friction\[0\]\.mu: expected a finite number'),
        ([{'s': 1e4, 'mu': 0.5}], r'friction\[0\]\.s: 10000.0 outside the road'),
        ([{'s': 0.0}], r'friction\[0\]\.mu: missing'),
        ([{'s': 0.0, 'mu': 0.5, 'wet': True}], r'friction\[0\]\.wet: unknown field'),
        ([{'s': 0.0, 'mu': '0.5'}], r'friction\[0\]\.mu: expected a number'),
    ],
)
def test_road_yaml_refuses_malformed_friction(records, match):
    with pytest.raises(RoadError, match=match):
        _uturn(records)


def test_with_friction_replaces_the_records_and_checks_the_stations():
    road = _uturn()
    dry = road.with_friction(FrictionProfile(np.array([0.0]), np.array([0.9])))
    assert dry.definition['friction'] == [{'s': 0.0, 'mu': 0.9}]
    assert dry.friction(95.0, 96.0, 0.0) == 0.9
    assert np.isnan(road.with_friction(FrictionProfile.unknown()).friction(95.0, 96.0, 0.0))
    assert 'friction' not in road.with_friction(FrictionProfile.unknown()).definition
    with pytest.raises(RoadError, match='outside the road'):
        road.with_friction(FrictionProfile(np.array([0.0, 500.0]), np.array([0.9, 0.4])))


def test_patch_friction_is_never_above_the_road_and_widens_a_step_by_at_most_one_and_a_half_spacings():
    """Every interval query on the patch is at most the road's lowest over it (the patch never claims more grip
    than the map states), and equals it more than 1.5 spacings from a step (node cells of half a spacing, and the
    bracketing nodes of the query)."""
    road = _uturn([{'s': 0.0, 'mu': 0.9}, {'s': 90.3, 'mu': 0.4}, {'s': 90.8, 'mu': 0.7}, {'s': 110.0, 'mu': 0.9}])
    ds = 1.0
    patch = PatchSurface(sample_patch(road, 40.0, length=100.0, ds=ds))
    rng = np.random.default_rng(5)
    lo = rng.uniform(40.0, 139.0, 4000)
    hi = np.minimum(lo + rng.exponential(1.0, lo.size), 140.0)
    y = rng.uniform(-5.9, 5.9, lo.size)
    got, want = patch.friction(lo, hi, y), road.friction(lo, hi, y)
    assert np.all(got <= want)
    steps = np.array([90.3, 90.8, 110.0])
    far = np.min(np.abs(np.concatenate([lo[:, None], hi[:, None]], 1)[:, :, None] - steps), axis=(1, 2)) > 1.5 * ds
    inside = ~((lo[:, None] < steps) & (hi[:, None] > steps)).any(axis=1)
    np.testing.assert_array_equal(got[far & inside], want[far & inside])
    # the 0.5 m strip at 0.4, between two nodes, is not stepped over
    assert patch.friction(90.0, 90.0, 0.0) == 0.4 and patch.friction(91.0, 91.0, 0.0) == 0.4


def test_patch_without_stated_friction_is_unknown_and_lane_frame_reads_the_road():
    plain = PatchSurface(sample_patch(load_road('uturn'), 40.0))
    assert np.isnan(plain.friction(np.array([50.0, 60.0]), np.array([51.0, 70.0]), 0.0)).all()
    frame = LaneFrame(_uturn(), s_offset=100.0)
    assert frame.friction(195.0, 196.0, 1.0) == 0.4 and frame.friction(150.0, 151.0, 0.0) == 0.9
    assert math.isnan(float(load_road('straight').friction(1.0, 2.0, 0.0)))


def test_the_shipped_wet_patch_road_is_the_built_in_uturn_with_friction():
    """config/roads/uturn_wet_patch.yaml must not drift from the built-in road it copies: the same surface to
    rounding (the YAML holds the built-in's numbers to 17 digits), plus the wet patch."""
    path = Path(__file__).resolve().parents[2] / 'ros2_ws/src/nonplanar_safety/config/roads/uturn_wet_patch.yaml'
    wet, uturn = Road.from_yaml(path), load_road('uturn')
    assert wet.s_max == pytest.approx(uturn.s_max, abs=1e-12)
    s = np.linspace(0.0, uturn.s_max, 400)
    for y in (-5.0, 0.0, 5.0):
        np.testing.assert_allclose(wet.partials(s, y).x, uturn.partials(s, y).x, atol=1e-9)
    assert wet.friction_profile.to_records() == [{'s': 0.0, 'mu': 0.9}, {'s': 90.0, 'mu': 0.4}, {'s': 110.0, 'mu': 0.9}]
