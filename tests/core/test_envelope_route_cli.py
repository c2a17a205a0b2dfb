"""``nonplanar-envelope --road MAP.xodr --from ROAD:LANE --to ROAD:LANE`` and ``--route FILE``: the envelope of a
route through a whole map, run in-process (main(argv)), and once as the installed console scripts.

Tolerances: a route option and the equivalent ``--road-id`` / ``--lane`` import the same road by the same code
(lane_graph.route_steps for the road ids, lane_graph.shortest_route for the lanes, then the same composition of the
roads), so the stations agree to 1e-9 (round-off of one computation, not a modelling tolerance); the surface's
length is compared with the router's sum of road lengths to 1e-6 m (two computations of one number: the importer's
s range and lane_graph.route_length).
"""

from __future__ import annotations

import io
import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

from nonplanar_safety.cli import road_cli
from nonplanar_safety.cli.envelope_cli import main

ROOT = Path(__file__).resolve().parents[2]
MAPS = ROOT / 'tests' / 'data' / 'maps'
TOWN01 = str(MAPS / 'CARLA__Town01.xodr')
#: esmini's junction with lane offsets and elevation: road 6 lane -1, junction 8 (road 12), road 7 against s in
#: lane 1 (the lane id changes across the junction).
LANE_OFFSET = str(MAPS / 'xodr__lane_offset_intersection.xodr')
THREE_WAY = str(MAPS / 'xodr__simple_3way_intersection.xodr')
YAML_ROAD = str(ROOT / 'ros2_ws/src/nonplanar_safety/config/roads/mountain_s_curve.yaml')
#: Station spacing of the comparisons [m]: a few hundred stations per route.
DS = 2.0
#: Same computation, so the same numbers up to round-off (module docstring).
SAME_TOL = 1e-9
#: The surface's length against the router's [m] (module docstring).
LENGTH_TOL = 1e-6

#: (map, --from, --to, the road ids and first lane of the same route for --road-id / --lane, its steps)
ROUTES = [
    (
        TOWN01,
        '1:-1',
        '5:-1',
        '1,62,2,118,3,13,15,20,5',
        '-1',
        ['1:-1', '62:-1', '2:-1', '118:-1', '3:-1', '13(rev):1', '15:-1', '20(rev):1', '5:-1'],
    ),
    (LANE_OFFSET, '6:-1', '7:1', '6,12,7', '-1', ['6:-1', '12:-1', '7(rev):1']),
]


def _run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def _router(capsys, xodr: str, start: str, goal: str) -> dict:
    """What ``nonplanar-road route MAP --from START --to GOAL --json`` prints."""
    assert road_cli.main(['route', xodr, '--from', start, '--to', goal, '--json']) == 0
    return json.loads(capsys.readouterr().out)


def _steps(route: dict) -> list[str]:
    return [f'{st["road"]}{"(rev)" if st["reverse"] else ""}:{st["lane"]}' for st in route['steps']]


def _stations(out: dict) -> dict:
    return {k: np.asarray(v) for k, v in out['stations'].items()}


@pytest.mark.parametrize(('xodr', 'start', 'goal', 'road_ids', 'lane', 'steps'), ROUTES)
def test_from_to_gives_the_envelope_of_the_equivalent_road_ids(capsys, xodr, start, goal, road_ids, lane, steps):
    """The route of --from / --to through junctions (Town01: two junctions, two roads against s; esmini: the lane id
    changes -1 -> 1 across the junction onto a road driven against s) is the road-id route's envelope; the JSON
    names the route (the router's steps) and its length is the router's."""
    code, out, err = _run(capsys, '--road', xodr, '--from', start, '--to', goal, '--ds', str(DS), '--json')
    assert code == 0, err
    by_route = json.loads(out)
    code, out, err = _run(capsys, '--road', xodr, '--road-id', road_ids, '--lane', lane, '--ds', str(DS), '--json')
    assert code == 0, err
    by_ids = json.loads(out)
    assert by_route['road'] == by_ids['road']
    a, b = _stations(by_route), _stations(by_ids)
    assert a['s'].size == b['s'].size > 50
    for key in ('s', 'v_min', 'v_max'):
        np.testing.assert_allclose(a[key], b[key], rtol=0.0, atol=SAME_TOL, err_msg=key)
    for key in ('binding', 'binding_min', 'safe'):
        assert a[key].tolist() == b[key].tolist(), key
    assert np.ptp(a['v_max']) > 1.0  # not all capped: the comparison sees the curves
    route = by_route['route']
    assert by_ids['route'] is None
    assert _steps(route) == steps
    assert route['from'] == [start.split(':')[0], int(start.split(':')[1])]
    assert route['to'] == [goal.split(':')[0], int(goal.split(':')[1])]
    router = _router(capsys, xodr, start, goal)
    assert _steps(router) == steps
    assert [st['junction'] for st in route['steps']] == [st['junction'] for st in router['steps']]
    assert route['length'] == pytest.approx(router['length'], abs=LENGTH_TOL)
    assert [st['length'] for st in route['steps']] == [st['length'] for st in router['steps']]
    # the stations span the route from s = 0: the last one within one spacing of its end
    assert a['s'][0] == 0.0 and route['length'] - DS < a['s'][-1] <= route['length']


def test_the_route_through_town01_reaches_the_routers_length(capsys):
    """Town01 lane 1:-1 to 5:-1, 9 roads through junctions 54 and 110: 725.791 m by the router (road lengths
    157.55 + 23.12 + 42.27 + 23.31 + 68.35 + 17.217 + 307.64 + 16.704 + 69.63), and the envelope's surface is as
    long; the table names the route."""
    router = _router(capsys, TOWN01, '1:-1', '5:-1')
    assert router['length'] == pytest.approx(725.7911, abs=1e-4)
    code, out, _ = _run(capsys, '--road', TOWN01, '--from', '1:-1', '--to', '5:-1', '--ds', '5', '--json')
    assert code == 0
    assert json.loads(out)['route']['length'] == pytest.approx(router['length'], abs=LENGTH_TOL)
    code, out, _ = _run(capsys, '--road', TOWN01, '--from', '1:-1', '--to', '5:-1', '--ds', '5')
    assert code == 0
    steps = '1:-1 62:-1 2:-1 118:-1 3:-1 13(rev):1 15:-1 20(rev):1 5:-1'
    assert out.splitlines()[1] == f'route {steps} (9 roads, 725.791 m)'


def test_route_file_of_the_router_gives_the_same_envelope(capsys, tmp_path, monkeypatch):
    """``nonplanar-road route --json > r.json`` then ``--route r.json`` (and ``--route -`` from standard input):
    the same output as --from / --to, but for ``from`` / ``to`` (not in a route file: null); the envelope's own
    ``route`` is a route file too."""
    router = _router(capsys, LANE_OFFSET, '6:-1', '7:1')
    path = tmp_path / 'r.json'
    path.write_text(json.dumps(router))
    code, out, _ = _run(capsys, '--road', LANE_OFFSET, '--from', '6:-1', '--to', '7:1', '--json')
    assert code == 0
    expected = json.loads(out)
    expected['route'].update({'from': None, 'to': None})
    code, out, err = _run(capsys, '--road', LANE_OFFSET, '--route', str(path), '--json')
    assert code == 0, err
    assert json.loads(out) == expected
    monkeypatch.setattr('sys.stdin', io.StringIO(json.dumps(expected['route'])))
    code, out, err = _run(capsys, '--road', LANE_OFFSET, '--route', '-', '--json')
    assert code == 0, err
    assert json.loads(out) == expected


def test_half_width_applies_to_a_route(capsys):
    """--road-param half_width=W sets the surface's |y| limit of a route as of a road-id route: 8 m (the default is
    the lane's reach, 8.75 m here) gives the same envelope; 10 m is refused alike (the surface would fold on the
    junction's tightest curve), so the value does reach the importer."""
    common = ['--road', LANE_OFFSET, '--ds', '5', '--json']
    by_route, by_ids = ['--from', '6:-1', '--to', '7:1'], ['--road-id', '6,12,7', '--lane', '-1']
    code, out, err = _run(capsys, *common, '--road-param', 'half_width=8', *by_route)
    assert code == 0, err
    stations = json.loads(out)['stations']
    code, out, err = _run(capsys, *common, '--road-param', 'half_width=8', *by_ids)
    assert code == 0, err
    assert json.loads(out)['stations'] == stations
    errors = []
    for argv in (by_route, by_ids):
        code, out, err = _run(capsys, *common, '--road-param', 'half_width=10', *argv)
        assert code == 2 and out == ''
        errors.append(err[err.index('half_width (planView') :])
    assert errors[0] == errors[1] and '10.0 m is too wide for the tightest curvature' in errors[0]


def _route_file(tmp_path, data) -> str:
    path = tmp_path / 'route.json'
    path.write_text(data if isinstance(data, str) else json.dumps(data))
    return str(path)


GOOD_STEPS = [{'road': '1', 'reverse': True, 'lane': 1}, {'road': '102', 'reverse': False, 'lane': -1}]


#: A route between roads 0 and 2 of THREE_WAY.
FROM_TO = ['--from', '0:-1', '--to', '2:-1']


@pytest.mark.parametrize(
    ('argv', 'needle'),
    [
        ([THREE_WAY, '--from', '0:-1'], '--from: needs --to too'),
        ([THREE_WAY, '--to', '2:-1'], '--to: needs --from too'),
        ([THREE_WAY, *FROM_TO, '--route', 'r.json'], '--route: not with --from'),
        ([THREE_WAY, *FROM_TO, '--road-id', '0'], '--road-id: not with --from'),
        ([THREE_WAY, '--route', 'r.json', '--lane', '-1'], '--lane: not with --from / --to / --route'),
        (['uturn', *FROM_TO], "apply to OpenDRIVE .xodr maps only, not 'uturn'"),
        ([YAML_ROAD, '--route', 'r.json'], 'apply to OpenDRIVE .xodr maps only, not '),
        ([THREE_WAY, *FROM_TO, '--road-param', 'lane=-2'], 'road parameter lane: not with'),
        ([THREE_WAY, *FROM_TO, '--road-param', 'half_width=x'], 'road parameter half_width: expected a number'),
        ([THREE_WAY, '--from', '9:-1', '--to', '2:-1'], "no road '9' in the map"),
        ([THREE_WAY, '--from', '0:-1', '--to', '2:-3'], 'goal 2:-3: road 2 has no lane -3'),
        ([THREE_WAY, '--from', '0:-1', '--to', '0:1'], 'no drivable path from road 0 lane -1 to road 0 lane 1'),
        ([THREE_WAY, '--from', '0:x', '--to', '2:-1'], '--from: expected ROAD:LANE (a road id and a nonzero lane id'),
        ([THREE_WAY, '--from', '0:-1', '--to', ':-1'], '--to: expected ROAD:LANE'),
        ([str(MAPS / 'none.xodr'), *FROM_TO], 'cannot read OpenDRIVE file'),
        ([THREE_WAY, '--route', '/nonexistent/r.json'], '--route /nonexistent/r.json: cannot read the route file'),
    ],
)
def test_bad_route_options_are_one_line_and_exit_2(capsys, argv, needle):
    code, out, err = _run(capsys, '--road', *argv)
    assert code == 2 and out == ''
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith('nonplanar-envelope: error: ') and needle in lines[0], err


def _step(road, reverse, lane) -> dict:
    return {'road': road, 'reverse': reverse, 'lane': lane}


@pytest.mark.parametrize(
    ('data', 'needle'),
    [
        ('{"steps": [', 'not JSON (Expecting value at line 1 column 12)'),
        ('[1, 2]', 'expected a JSON object with a non-empty "steps" list'),
        ({'steps': []}, 'expected a JSON object with a non-empty "steps" list'),
        ({'steps': [7]}, 'steps[0]: expected an object with road, reverse, lane'),
        ({'steps': [{'road': '1', 'reverse': True}]}, 'steps[0].lane: expected a nonzero lane id, got nothing'),
        ({'steps': [_step('1', True, 0)]}, 'steps[0].lane: expected a nonzero lane id, got 0'),
        ({'steps': [_step('1', True, 1.0)]}, 'steps[0].lane: expected a nonzero lane id, got 1.0'),
        ({'steps': [_step('1', 'yes', 1)]}, "steps[0].reverse: expected true or false, got 'yes'"),
        ({'steps': [_step(1, True, 1)]}, 'steps[0].road: expected a non-empty road id string, got 1'),
        ({'steps': [GOOD_STEPS[0], _step('77', False, -1)]}, "steps[1].road: "),
        ({'map': 'Town01.xodr', 'steps': GOOD_STEPS}, "the route is of map 'Town01.xodr', not of --road"),
        ({'map': 3, 'steps': GOOD_STEPS}, 'map: expected the map file name, got 3'),
        ({'steps': [_step('1', True, 5)]}, 'steps[0] 1:5: road 1 has no lane 5 in lane section 0'),
        # RHT: lane 1 is driven against s, lane -1 along it
        ({'steps': [_step('1', False, 1)]}, 'steps[0].reverse: lane 1 of road 1 is driven against s (rule RHT): '
                                            'reverse must be true'),
        ({'steps': [GOOD_STEPS[0], _step('102', True, -1)]}, 'steps[1].reverse: lane -1 of road 102 is driven along s'),
        # lane 1 of road 1, driven against s, leaves it at s = 0 into connecting road 102 only (connection 5)
        ({'steps': [GOOD_STEPS[0], _step('101', False, -1)]}, 'steps[0] -> steps[1]: lane 1 of road 1 does not lead '
                                                              'to lane -1 of road 101'),
        # roads 0 and 2 do not touch: the junction's connecting road is missing
        ({'steps': [_step('0', False, -1), _step('2', False, -1)]}, 'steps[0] -> steps[1]: lane -1 of road 0 does '
                                                                   'not lead to lane -1 of road 2'),
    ],
)  # fmt: skip
def test_bad_route_file_is_one_line_and_exit_2(capsys, tmp_path, data, needle):
    path = _route_file(tmp_path, data)
    code, out, err = _run(capsys, '--road', THREE_WAY, '--route', path)
    assert code == 2 and out == ''
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith('nonplanar-envelope: error: ') and needle in lines[0], err
    assert lines[0].startswith(f'nonplanar-envelope: error: --route {path}: ')


def test_a_route_file_of_another_directory_names_the_map_by_file_name(capsys, tmp_path):
    """A route written from another directory names the map by a path that does not resolve here: the same file
    name is accepted (the road ids are then checked against the map)."""
    data = {'map': 'elsewhere/xodr__simple_3way_intersection.xodr', 'steps': GOOD_STEPS}
    code, out, err = _run(capsys, '--road', THREE_WAY, '--route', _route_file(tmp_path, data), '--json')
    assert code == 0, err
    assert [st['road'] for st in json.loads(out)['route']['steps']] == ['1', '102']


def test_route_file_too_large_is_refused(capsys, tmp_path, monkeypatch):
    """Read bounded (MAX_ROUTE_FILE_BYTES): a larger input is refused without being parsed."""
    from nonplanar_safety.cli import envelope_cli

    monkeypatch.setattr(envelope_cli, 'MAX_ROUTE_FILE_BYTES', 64)
    path = _route_file(tmp_path, {'steps': GOOD_STEPS})
    code, out, err = _run(capsys, '--road', THREE_WAY, '--route', path)
    assert code == 2 and out == ''
    assert err == f'nonplanar-envelope: error: --route {path}: larger than 64 bytes, not a route file\n'


@pytest.mark.multiprocess
@pytest.mark.slow  # two cold starts of Python with numpy and scipy: ~4 s
def test_console_scripts_route_piped_into_the_envelope(tmp_path):
    """As a user runs it: ``nonplanar-road route ... --json | nonplanar-envelope --road MAP --route - --json`` in a
    fresh shell that only sources the overlay (pipefail: both programs succeed)."""
    from rostest_util import SETUP

    cmd = (
        f'set -o pipefail && source {SETUP} && nonplanar-road route {LANE_OFFSET} --from 6:-1 --to 7:1 --json '
        f'| nonplanar-envelope --road {LANE_OFFSET} --route - --ds 5 --json'
    )
    env = {
        'HOME': os.environ.get('HOME', '/tmp'),
        'PATH': '/usr/local/bin:/usr/bin:/bin',
        'ROS_DOMAIN_ID': str(os.getpid() % 90 + 5),
        'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
    }
    result = subprocess.run(
        ['bash', '--norc', '--noprofile', '-c', cmd], env=env, capture_output=True, text=True, timeout=120, cwd=tmp_path
    )
    assert result.returncode == 0, result.stderr
    out = json.loads(result.stdout)
    assert _steps(out['route']) == ['6:-1', '12:-1', '7(rev):1']
    assert out['route']['length'] == pytest.approx(114.759, abs=1e-3)  # the router's: 54.042 + 22.943 + 37.773 m
    assert out['road'] == 'xodr__lane_offset_intersection_road6-12-7r_lane-1'
