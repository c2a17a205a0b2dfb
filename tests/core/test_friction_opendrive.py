"""OpenDRIVE lane ``<material friction>`` as the followed lane's stated adherence.

The expected records are written from the XML's numbers (esmini's straight_highway_500m test map states friction on
three lanes, one of them out of order and with 5.5, which is no adherence). Stations are sums of the map's
numbers, compared exactly; adherence values are copied, compared exactly.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from xodr_writer import straight_road

from nonplanar_safety.road import RoadError
from nonplanar_safety.road.opendrive import load_xodr, load_xodr_route
from nonplanar_safety.road.route import RouteStep

MAPS = Path(__file__).resolve().parents[1] / 'data/maps'
HIGHWAY = MAPS / 'xodr__straight_highway_500m.xodr'


def _records(road):
    return road.definition.get('friction')


def test_each_lane_s_material_records_become_its_friction_profile():
    assert _records(load_xodr(HIGHWAY, lane=-1)) == [
        {'s': 0.0, 'mu': None},  # the lane states nothing before its first record
        {'s': 90.0, 'mu': 0.8},
        {'s': 110.0, 'mu': 1.0},
    ]
    assert _records(load_xodr(HIGHWAY, lane=2)) == [
        {'s': 0.0, 'mu': 1.0},
        {'s': 100.0, 'mu': 0.4},
        {'s': 120.0, 'mu': 1.0},
    ]
    assert _records(load_xodr(HIGHWAY, lane=1)) is None  # no material: the definition states nothing
    road = load_xodr(HIGHWAY, lane=-1)
    np.testing.assert_array_equal(road.friction([50.0, 95.0, 89.0, 300.0], [60.0, 96.0, 91.0, 310.0], 0.0),
                                  [np.nan, 0.8, 0.8, 1.0])  # fmt: skip


def test_records_out_of_order_are_sorted_and_an_impossible_value_is_unknown_and_noted():
    road = load_xodr(HIGHWAY, lane=-3)
    assert _records(road) == [
        {'s': 0.0, 'mu': 1.0},
        {'s': 180.0, 'mu': 0.1},
        {'s': 190.0, 'mu': 0.5},
        {'s': 200.0, 'mu': None},  # friction="5.5"
        {'s': 250.05, 'mu': 2.0},
    ]
    assert any('material[0].friction: 5.5 is not an adherence' in w for w in road.warnings)


def test_a_road_driven_against_s_reverses_its_friction_steps():
    """Lane 2 states 1.0 / 0.4 from s = 100 / 1.0 from 120 on a 500 m road: driven from s = 500 to 0, the wet
    stretch lies at route s 380..400."""
    road = load_xodr_route(HIGHWAY, [RouteStep('0', True, 2)])
    assert _records(road) == [{'s': 0.0, 'mu': 1.0}, {'s': 380.0, 'mu': 0.4}, {'s': 400.0, 'mu': 1.0}]


def _lane(lid, material=''):
    return f'<lane id="{lid}" type="driving"><link/><width sOffset="0" a="3.5" b="0" c="0" d="0"/>{material}</lane>'


def test_sections_and_roads_of_a_route_each_contribute_their_lane_s_records(tmp_path):
    """Two lane sections: the first states 0.6 from its start and 0.3 from 20 m in, the second states nothing (from
    its start unknown, not the first section's last value)."""
    materials = '<material sOffset="0" friction="0.6"/><material sOffset="20" friction="0.3"/>'
    first = '<right>' + _lane(-1, materials) + '</right>'
    second = '<right>' + _lane(-1) + '</right>'
    path = straight_road(tmp_path / 'two.xodr', 100.0, [(0.0, first), (50.0, second)])
    want = [{'s': 0.0, 'mu': 0.6}, {'s': 20.0, 'mu': 0.3}, {'s': 50.0, 'mu': None}]
    assert _records(load_xodr(path, lane=-1)) == want


def test_a_malformed_friction_attribute_is_refused_naming_the_element(tmp_path):
    bad = '<right>' + _lane(-1, '<material sOffset="0" friction="wet"/>') + '</right>'
    path = straight_road(tmp_path / 'bad.xodr', 50.0, [(0.0, bad)])
    with pytest.raises(RoadError, match=r'lane\[-1\] / material\[0\]\.friction: expected a number'):
        load_xodr(path, lane=-1)
