"""bench_map's machinery: its copy of the map index's build, the node run's patch figures, a tiny run end to end.

No wall-clock figure is asserted (the machine is shared): the timings are checked for being measurements (positive,
median within the range), the counts for following from the messages.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'bench'))

import bench_map

from nonplanar_safety.road.map_index import MapIndex

SMALL_MAP = bench_map.MAPS / 'xodr__simple_3way_intersection.xodr'


def test_the_timed_pieces_build_what_the_map_index_builds():
    """bench_map times a copy of MapIndex.__init__'s steps: it must build the same entry lanes of the same roads
    (a MapIndex that changed how it builds them makes the copy, and the timing of its pieces, out of date). Town06:
    10 of its roads have several lane sections, where the entry lane is in the first or the last by direction."""
    index = MapIndex(bench_map.TOWN06)
    times, entries = bench_map.build_pieces(bench_map.TOWN06)
    assert set(times) == {'parse', 'topology', 'lane_graph', 'tree'} and all(t > 0.0 for t in times.values())
    assert {rid: index.entry_steps(rid) for rid in index.source.road_ids if index.entry_steps(rid)} == entries


def _status(window: str, patch: bool = True) -> dict[str, str]:
    return {'window': window, **({'patch_s_start_m': '0.00'} if patch else {})}


def test_patch_timing_counts_late_ticks_rebuilds_and_ticks_without_a_patch():
    """A 10 Hz timer (stamps in ns): one tick 60 ms late (an interval of 1.6 periods, then 0.4), a status of a
    tick without a patch, two window changes, the second one 100 ms before the late tick ends."""
    ms = 1_000_000
    stamps = [0, 100 * ms, 200 * ms, 360 * ms, 400 * ms, 500 * ms]
    statuses = [
        (-100 * ms, {}),  # before the first patch: not counted
        (0, _status('a')),
        (100 * ms, _status('b')),  # rebuild 1
        (200 * ms, _status('b')),
        (260 * ms, _status('c')),  # rebuild 2
        (300 * ms, _status('c', patch=False)),
        (360 * ms, _status('c')),
        (400 * ms, _status('c')),
        (500 * ms, _status('c')),
    ]
    f = bench_map.patch_timing(stamps, statuses, 0.1)
    assert f['patches'] == 6 and f['interval']['n'] == 5
    assert f['interval']['max_ms'] == pytest.approx(160.0) and f['interval_over_period_max'] == pytest.approx(1.6)
    assert f['interval']['median_ms'] == pytest.approx(100.0)
    assert f['late'] == 1 and f['late_near_rebuild'] == 1  # 360 ms is 100 ms after the rebuild at 260 ms
    assert f['window_rebuilds'] == 2 and f['interval_near_rebuild_max_ms'] == pytest.approx(160.0)
    assert f['statuses_after_first_patch'] == 8 and f['ticks_without_patch'] == 1
    none = bench_map.patch_timing([], [(0, _status('a'))], 0.1)
    assert none['patches'] == 0 and none['interval'] == {'n': 0} and none['ticks_without_patch'] == 0


@pytest.mark.ros
@pytest.mark.slow
def test_a_tiny_run_writes_every_figure(tmp_path, capsys):
    """Every part with tiny sizes on Town01 and a small esmini map (about 10 s): the result file has the figures
    of each part, the located vehicles are on lane centres, and the node published patches from its window."""
    from rostest_util import fresh_domain_id

    out = tmp_path / 'map.json'
    argv = ['--builds', '1', '--locates', '3', '--drive', '60', '--node-drive', '40', '--rates', '50']
    argv += ['--maps', str(SMALL_MAP), '--towns', str(bench_map.TOWN01), '--domain', str(fresh_domain_id())]
    assert bench_map.main([*argv, '--out', str(out)]) == 0
    r = json.loads(out.read_text())
    (load,) = r['load']
    assert load['map'] == SMALL_MAP.name and load['roads'] > 0 and load['builds'] == 1
    assert load['median_s'] == load['max_s'] > 0.0 and all(v > 0.0 for v in load['pieces_median_s'].values())
    loc = r['locate']['CARLA__Town01']
    assert loc['vehicles'] == 3 and loc['cold']['not_on_a_lane_centre'] == loc['warm']['not_on_a_lane_centre'] == 0
    d = r['drive']['CARLA__Town01']
    assert d['driven_m'] == pytest.approx(60.0) and d['start_window']['n'] >= 1
    (node,) = r['node']
    assert node['ok'] and node['patches'] >= 2 and node['first_patch_s'] > 0.0, node
    assert node['ticks_without_patch'] == 0  # the timer publishes from the current window, never waits for one
    assert 'road_map_node follow_map' in capsys.readouterr().out


def test_bad_arguments_are_refused_with_the_option_named(capsys):
    for argv, message in (
        (['--builds', '0'], '--builds must be >= 1'),
        (['--rates', 'nan'], '--rates must be positive'),
        (['--maps', 'no_such_map.xodr'], 'no map file no_such_map.xodr'),
    ):
        with pytest.raises(SystemExit) as exc:
            bench_map.main(argv)
        assert exc.value.code == 2 and message in capsys.readouterr().err
