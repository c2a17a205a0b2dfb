"""``nonplanar-road route`` (exit codes, text and JSON output) and tools/route_survey.py (seeded, deterministic)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from tool_module import tool_module

from nonplanar_safety.cli.road_cli import main
from nonplanar_safety.road.route import RouteStep

ROOT = Path(__file__).resolve().parents[2]
MAPS = ROOT / 'tests' / 'data' / 'maps'
THREE_WAY = str(MAPS / 'xodr__simple_3way_intersection.xodr')


def test_route_text_output(capsys):
    assert main(['route', THREE_WAY, '--from', '1:1', '--to', '2:-1']) == 0
    out = capsys.readouterr().out.splitlines()
    # road 1 against s in lane 1, connecting road 102 (junction 1) in lane -1, road 2 along s in lane -1
    assert out[0] == f'route {THREE_WAY}: road 1 lane 1 -> road 2 lane -1'
    assert out[1].split() == ['road', '1', '-s', 'road', 'lanes', '1', '100.000', 'm']
    assert out[2].split() == ['road', '102', '+s', 'junction', '1', 'lanes', '-1', '13.963', 'm']
    assert out[3].split() == ['road', '2', '+s', 'road', 'lanes', '-1', '100.000', 'm']
    assert out[4] == '3 roads, length 213.963 m'  # 100 + 13.962634015954638 + 100 (road@length)


def test_route_json_output(capsys):
    assert main(['route', THREE_WAY, '--from', '0:-1', '--to', '2:-1', '--json']) == 0
    data = json.loads(capsys.readouterr().out)
    assert [(s['road'], s['reverse'], s['lane'], s['lanes']) for s in data['steps']] == [
        ('0', False, -1, [-1]),
        ('101', False, -1, [-1]),
        ('2', False, -1, [-1]),
    ]
    assert data['length'] == pytest.approx(213.962634015954631, abs=1e-9)
    assert data['steps'][1]['junction'] == '1' and data['from'] == ['0', -1]


@pytest.mark.parametrize(
    ('start', 'goal', 'message'),
    [
        ('9:-1', '2:-1', "no road '9' in the map"),
        ('0:-1', '0:1', 'no drivable path from road 0 lane -1 to road 0 lane 1'),
        ('0:-1', '2:-3', 'goal 2:-3: road 2 has no lane -3'),
        ('0:x', '2:-1', "--from: expected ROAD:LANE (a road id and a nonzero lane id, e.g. 12:-1), got '0:x'"),
        ('0:-1', '2', '--to: expected ROAD:LANE'),
        ('0:0', '2:-1', '--from: expected ROAD:LANE'),
    ],
)
def test_route_bad_input_is_one_error_line(capsys, start, goal, message):
    assert main(['route', THREE_WAY, '--from', start, '--to', goal]) == 2
    captured = capsys.readouterr()
    err = captured.err.splitlines()
    assert len(err) == 1 and err[0].startswith('nonplanar-road: error: ') and message in err[0], err
    assert captured.out == ''


def test_route_unreadable_map_and_missing_option(tmp_path, capsys):
    assert main(['route', str(tmp_path / 'none.xodr'), '--from', '0:-1', '--to', '2:-1']) == 2
    assert 'cannot read OpenDRIVE file' in capsys.readouterr().err
    with pytest.raises(SystemExit) as info:
        main(['route', THREE_WAY, '--from', '0:-1'])
    assert info.value.code == 2
    assert 'the following arguments are required: --to' in capsys.readouterr().err


@pytest.fixture(scope='module')
def survey():
    """tools/route_survey.py as a module (registered while the tests use it: its dataclasses need that)."""
    yield from tool_module('route_survey')


def test_survey_is_seeded_and_deterministic(survey, monkeypatch):
    imported = []
    # the importer is replaced: the drawn routes are what is checked here, not today's importer
    monkeypatch.setattr(survey, 'import_route', lambda path, steps: imported.append(tuple(steps)))
    fab = str(MAPS / 'xodr__fabriksgatan.xodr')
    a = survey.survey_map(fab, 12, seed=3)
    first = list(imported)
    imported.clear()
    b = survey.survey_map(fab, 12, seed=3)
    assert first == imported and a.drawn == b.drawn == a.imported == 12
    imported.clear()
    survey.survey_map(fab, 12, seed=4)
    assert imported != first  # 12 of 48 possible routes: another seed draws others
    # every route drives through junction 4 onto a road outside it: incoming road, connecting road, outgoing road
    for steps in first:
        assert len(steps) == 3 and all(isinstance(s, RouteStep) for s in steps)
        assert int(steps[1].road_id) >= 5 and int(steps[0].road_id) < 5 and int(steps[2].road_id) < 5


def test_survey_counts_failures_by_kind(survey, monkeypatch, capsys):
    def fail(path, steps):
        raise survey.RoadError(f'{path}: road {steps[1].road_id}: lane -3 not found (lanes: -1)')

    monkeypatch.setattr(survey, 'import_route', fail)
    assert survey.main([THREE_WAY, '--routes', '5', '--json']) == 0
    data = json.loads(capsys.readouterr().out)
    assert data['drawn'] == 5 and data['imported'] == 0
    kinds = data['maps'][0]['failures']
    assert set(kinds) <= {'road #: lane # not found', 'road #: lane # not found [reverse steps]'}
    assert sum(kinds.values()) == 5
    assert survey.error_kind("m.xodr (road 1,2): road 42 / lanes: lane 'x' (at 3.5 m) bad", 'm.xodr') == (
        'road # / lanes: lane # bad'
    )


def test_survey_map_without_junction(survey, capsys):
    assert survey.main([str(MAPS / 'xodr__straight_500m.xodr'), '--routes', '3']) == 0
    out = capsys.readouterr().out
    assert '0/0 imported' in out and '[no junction]' in out and 'total: 0 of 0 routes' in out
