"""OpenDRIVE roads through the user-facing entry points: nonplanar-envelope and road_map_node parameters."""

from __future__ import annotations

import json
import math

import pytest

xodr = pytest.importorskip('scenariogeneration.xodr')


@pytest.fixture
def xodr_file(tmp_path):
    # 50 m straight, then a 30 m radius left half-turn; one lane each side of the reference line.
    road = xodr.create_road([xodr.Line(50), xodr.Arc(1 / 30, angle=math.pi)], id=1, left_lanes=1, right_lanes=1)
    odr = xodr.OpenDrive('entry_points')
    odr.add_road(road)
    odr.adjust_roads_and_lanes()
    path = tmp_path / 'map.xodr'
    odr.write_xml(str(path))
    return path


def test_envelope_cli_reads_an_xodr_road_and_lane(xodr_file, capsys):
    from nonplanar_safety.cli.envelope_cli import main

    assert main(['--road', str(xodr_file), '--road-id', '1', '--lane', '-1', '--json']) == 0
    out = json.loads(capsys.readouterr().out)
    v = out['stations']['v_max']
    # Flat arc: lane -1 is 1.5 m (half of scenariogeneration's 3 m lane) outside the reference radius 30 m.
    # Friction-limited steady speed sqrt(mu g R_lane), R_lane = 31.5 m, with the CoM path: within 2 %.
    assert min(v) == pytest.approx(math.sqrt(9.80665 * 31.5), rel=0.02)


def test_envelope_cli_names_a_missing_road_id(xodr_file, capsys):
    from nonplanar_safety.cli.envelope_cli import main

    assert main(['--road', str(xodr_file), '--road-id', '99', '--lane', '-1']) != 0
    assert '99' in capsys.readouterr().err


def test_road_map_node_builds_the_xodr_lane(xodr_file):
    from nonplanar_safety.nodes.road_map_node import PARAMS, build_config

    values = {
        **{spec.name: spec.default for spec in PARAMS},
        'road': str(xodr_file),
        'road_params': '',
        'road_id': '1',
        'lane': '-1',
        'lookahead': 100.0,
        'lookbehind': 10.0,
        'resolution_s': 1.0,
        'resolution_y': 0.5,
        'half_width': 3.0,
        'map_resolution_s': 2.0,
        'rate_hz': 10.0,
        'odom_timeout': 0.5,
        'frame_id': 'map',
        'sample_window': 0.02,
    }
    cfg = build_config(values)
    assert cfg.road.s_max == pytest.approx(50 + 30 * math.pi, abs=1e-6)
    with pytest.raises(ValueError, match='99'):
        build_config({**values, 'road_id': '99'})
