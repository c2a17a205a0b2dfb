"""The nonplanar-road CLI: check validates (exit 0/1, message, no traceback); show writes a PNG."""

from pathlib import Path

import pytest

from nonplanar_safety.cli.road_cli import main

EXAMPLE = Path(__file__).resolve().parents[2] / 'ros2_ws/src/nonplanar_safety/config/roads/mountain_s_curve.yaml'


def test_check_good_file(capsys):
    assert main(['check', str(EXAMPLE)]) == 0
    assert 'OK' in capsys.readouterr().out


def test_check_bad_file(tmp_path, capsys):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('planView:\n  - {type: clothoid, length: 10}\n')
    assert main(['check', str(bad)]) == 1
    err = capsys.readouterr().err
    assert "planView[0].type: unknown element type 'clothoid'" in err and 'Traceback' not in err
    assert main(['check', str(tmp_path / 'missing.yaml')]) == 1


@pytest.mark.parametrize(('road', 'params'), [('uturn', ['cross_slope=-0.2']), (str(EXAMPLE), [])])
def test_show_writes_png(tmp_path, road, params):
    png = tmp_path / 'road.png'
    argv = ['show', road, '--png', str(png)]
    for p in params:
        argv += ['--road-param', p]
    assert main(argv) == 0
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' and png.stat().st_size > 10_000


def test_show_bad_param(tmp_path, capsys):
    assert main(['show', 'uturn', '--road-param', 'radius=abc', '--png', str(tmp_path / 'x.png')]) == 2
    assert 'road parameter radius: expected a number' in capsys.readouterr().err


def test_list(capsys):
    assert main(['list']) == 0
    assert 'uturn: radius=25' in capsys.readouterr().out


def test_check_prints_what_the_importer_smoothed(capsys):
    """Town06 road 810 lane -3: a 2 cm lane step the importer blends out (tests/core/test_road_opendrive_tolerances.py);
    `check` says so, one note per smoothed step, after the OK line."""
    town06 = Path(__file__).resolve().parents[1] / 'data' / 'maps' / 'CARLA__Town06.xodr'
    assert main(['check', str(town06), '--road-id', '810', '--lane', '-3']) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith(f'OK {town06} road 810: ')
    notes = [line for line in lines[1:] if line.startswith('  note: road 810 / lanes / laneSection[0] / lane[-3]: ')]
    # and the corner there: laneOffset[0] and lane -3's width[0] slope by -7.8e-3, the records after them are flat
    corner = [line for line in lines[1:] if line.startswith('  note: road 810: the followed lane centre turns by ')]
    assert len(notes) == 2 and len(corner) == 1 and len(lines) == 4, lines
