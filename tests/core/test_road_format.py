"""Road definition format: valid files load; malformed files and parameters get a RoadError naming the field."""

from pathlib import Path

import numpy as np
import pytest
import yaml

from nonplanar_safety.road import BUILTIN_ROADS, Road, RoadError, builtin_road_defaults, load_road

EXAMPLE = Path(__file__).resolve().parents[2] / 'ros2_ws/src/nonplanar_safety/config/roads/mountain_s_curve.yaml'

BASE = {
    'name': 'base',
    'planView': [
        {'type': 'line', 'length': 10.0, 'x': 0.0, 'y': 0.0, 'hdg': 0.0},
        {'type': 'arc', 'length': 10.0, 'curvature': 0.02},
        {'type': 'spiral', 'length': 10.0, 'curvStart': 0.02, 'curvEnd': 0.0},
    ],
    'elevationProfile': [{'s': 0, 'a': 0.0, 'b': 0.01}],
    'lateralProfile': {'superelevation': [{'s': 0, 'a': 0.0}], 'shape': [{'t': -6, 'a': 0.0}]},
}


def _write(tmp_path, data, name='road.yaml'):
    p = tmp_path / name
    p.write_text(data if isinstance(data, str) else yaml.safe_dump(data))
    return p


def _mod(path, value):
    """Copy of BASE with the item at ``path`` (tuple of keys/indices) replaced, or deleted if value is ...."""
    import copy

    d = copy.deepcopy(BASE)
    node = d
    for k in path[:-1]:
        node = node[k]
    if value is ...:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return d


def test_base_and_example_load(tmp_path):
    road = load_road(_write(tmp_path, BASE))
    assert road.name == 'base' and road.s_max == 30.0
    ex = load_road(EXAMPLE)
    assert ex.name == 'mountain_s_curve' and ex.lane_offset == -1.75
    # the normalised definition round-trips
    again = Road.from_mapping(ex.definition)
    s = np.linspace(0, ex.s_max, 50)
    np.testing.assert_array_equal(again.position(s, 1.0), ex.position(s, 1.0))


def test_explicit_continuous_positions_accepted(tmp_path):
    end = Road.from_mapping(BASE).plan.elements[1]
    x, y, h = end.x0, end.y0, end.hdg0
    d = _mod(('planView', 1), {'type': 'arc', 'length': 10.0, 'curvature': 0.02, 's': 10.0, 'x': x, 'y': y, 'hdg': h})
    assert load_road(_write(tmp_path, d)).s_max == 30.0


@pytest.mark.parametrize(
    ('path', 'value', 'message'),
    [
        (('planView', 1, 'curvature'), 'sharp', r'planView\[1\]\.curvature: expected a number'),
        (('planView', 1, 'curvature'), ..., r'planView\[1\]\.curvature: missing required field'),
        (('planView', 0, 'length'), ..., r'planView\[0\]\.length: missing required field'),
        (('planView', 0, 'length'), -3.0, r'planView\[0\]\.length: must be >= 1e-06 m'),
        (('planView', 2, 'type'), 'clothoid', r"planView\[2\]\.type: unknown element type 'clothoid'"),
        (('planView', 2, 'type'), ..., r'planView\[2\]\.type: missing required field'),
        (('planView', 2, 'x'), 55.0, r'planView\[2\]\.x: discontinuous plan view'),
        (('planView', 1, 'hdg'), 0.5, r'planView\[1\]\.hdg: discontinuous plan view'),
        (('planView', 1, 'radius'), 3.0, r'planView\[1\]\.radius: unknown field'),
        (('planView',), [], r'planView: expected at least one element'),
        (('planView',), ..., r'planView: missing required field'),
        (('planView',), {'type': 'line'}, r'planView: expected a list'),
        (('elevationProfile', 0, 'a'), ..., r'elevationProfile\[0\]\.a: missing required field'),
        (('elevationProfile', 0, 's'), 5.0, r'elevationProfile\[0\]\.s: the first record must start at s = 0'),
        (('elevationProfile', 0, 'b'), True, r'elevationProfile\[0\]\.b: expected a number'),
        (('elevationProfile',), [{'s': 0, 'a': 0}, {'s': 5, 'a': 2.0}], r'elevationProfile\[1\]\.a: discontinuous'),
        (('elevationProfile',), [{'s': 0, 'a': 0}, {'s': 40, 'a': 0}], r'elevationProfile\[1\]\.s: 40.0 outside'),
        (('lateralProfile', 'superelevation'), [{'s': 0, 'a': 0}, {'s': 0, 'a': 0}], r'strictly increasing'),
        (('lateralProfile', 'superelevation', 0, 'a'), 1.4, r'superelevation: bank angle reaches'),
        (('lateralProfile', 'shape', 0, 't'), ..., r'lateralProfile\.shape\[0\]\.t: missing required field'),
        (('lateralProfile', 'camber'), [], r'lateralProfile\.camber: unknown field'),
        (('lane_width',), 'wide', r'road\.lane_width: expected a number'),
        (('lane_width',), 0.0, r'lane_width: must be > 0'),
        (('half_width',), 60.0, r'half_width: 60.0 m is too wide'),
        (('lanes',), 2, r'road\.lanes: unknown field'),
    ],
)
def test_malformed_fields_named(tmp_path, path, value, message):
    with pytest.raises(RoadError, match=message):
        load_road(_write(tmp_path, _mod(path, value)))


def test_bad_yaml_and_files(tmp_path):
    with pytest.raises(RoadError, match=r'bad YAML at line \d+, column \d+'):
        load_road(_write(tmp_path, 'planView:\n  - {type: line, length: [1\n'))
    with pytest.raises(RoadError, match='empty road file'):
        load_road(_write(tmp_path, ''))
    with pytest.raises(RoadError, match='road: expected a mapping'):
        load_road(_write(tmp_path, '- 1\n- 2\n'))
    with pytest.raises(RoadError, match='cannot read road file'):
        load_road(tmp_path / 'missing.yaml')
    with pytest.raises(RoadError, match="unknown road 'nowhere'"):
        load_road('nowhere')
    with pytest.raises(RoadError, match='parameters apply to built-in roads only'):
        load_road(EXAMPLE, {'radius': 3})


def test_builtin_params():
    assert set(BUILTIN_ROADS) == {'straight', 'flat_turn', 'banked_turn', 'crest', 'uturn'}
    road = load_road('uturn', {'radius': '30', 'straight_before': 70})
    arc = next(e for e in road.plan.elements if e.kind == 'arc')
    assert arc.curv_start == 1 / 30 and arc.s0 == 70.0
    assert load_road('straight', ['length=42']).s_max == 42.0
    assert builtin_road_defaults('uturn')['cross_slope'] == -0.30
    with pytest.raises(RoadError, match="road parameter radiuss: unknown for road 'uturn'"):
        load_road('uturn', {'radiuss': 30})
    with pytest.raises(RoadError, match='road parameter radius: expected a number'):
        load_road('uturn', {'radius': 'big'})
    with pytest.raises(RoadError, match='expected key=value'):
        load_road('uturn', ['radius'])
    with pytest.raises(RoadError, match='radius: must be > 0'):
        load_road('flat_turn', {'radius': -5})
    with pytest.raises(RoadError, match='spiral_length'):
        load_road('flat_turn', {'radius': 10, 'angle_deg': 20, 'spiral_length': 30})
    with pytest.raises(RoadError, match='bank_blend'):
        load_road('uturn', {'bank_blend': 100})
    with pytest.raises(RoadError, match='half_width'):
        load_road('uturn', {'radius': 5})


def test_degenerate_spiral_lengths_are_refused_instead_of_giving_nan():
    # Found by hypothesis: a denormal clothoid length made the curvature rate overflow to NaN geometry.
    from nonplanar_safety.road import RoadError, load_road

    with pytest.raises(RoadError, match=r'length: must be >= 1e-06 m'):
        load_road('banked_turn', {'spiral_length': 5e-324})
