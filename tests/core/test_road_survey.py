"""tools/road_survey.py: every road of a map imported alone, failures by kind, the plan-view gaps measured."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from tool_module import tool_module

MAPS = Path(__file__).resolve().parents[1] / 'data' / 'maps'
THREE_WAY = str(MAPS / 'xodr__simple_3way_intersection.xodr')

#: [m] the gaps are differences of the XML's numbers and closed-form record ends (a line, an arc): rounding only
GAP_TOL = 1e-12

K = 0.02  # [1/m] curvature of the arc record
L_ARC = 30.0  # [m]


@pytest.fixture(scope='module')
def survey():
    """tools/road_survey.py as a module; it takes its error kinds from route_survey, registered first."""
    for _ in tool_module('route_survey'):
        yield from tool_module('road_survey')


def _map(tmp_path: Path) -> Path:
    """Road 1: a 20 m line, a 1e-14 m line, an arc (K, L_ARC) whose XML start is 3 mm off the line's end, then a
    line whose XML start is exactly the arc's end; road 2: one line record."""
    xe, ye, he = 20.0 + math.sin(K * L_ARC) / K, (1.0 - math.cos(K * L_ARC)) / K + 0.003, K * L_ARC
    lane = '<lanes><laneSection s="0"><right><lane id="-1" type="driving"><width sOffset="0" a="3.5"/></lane>'
    lane += '</right></laneSection></lanes>'
    path = tmp_path / 'm.xodr'
    path.write_text(
        f"""<?xml version="1.0"?><OpenDRIVE><header/>
  <road id="1" junction="-1"><planView>
    <geometry s="0" x="0" y="0" hdg="0" length="20"><line/></geometry>
    <geometry s="20" x="20" y="0" hdg="0" length="1e-14"><line/></geometry>
    <geometry s="20" x="20" y="0.003" hdg="0" length="{L_ARC}"><arc curvature="{K}"/></geometry>
    <geometry s="{20 + L_ARC}" x="{xe!r}" y="{ye!r}" hdg="{he!r}" length="10"><line/></geometry>
  </planView>{lane}</road>
  <road id="2" junction="-1"><planView><geometry s="0" x="0" y="50" hdg="0" length="5"><line/></geometry>
  </planView>{lane}</road>
</OpenDRIVE>
"""
    )
    return path


def test_plan_gaps_measured_from_the_xml(survey, tmp_path):
    gaps, offsets, shortest, unevaluated = survey.plan_gaps(str(_map(tmp_path)))
    # road 1's joints: line -> tiny line (0), tiny line -> arc (3 mm: the tiny record ends 1e-14 m on), arc -> line
    # (0: its XML start is the arc's closed-form end, 3 mm up like the arc's own start)
    assert [(g.road, g.index) for g in gaps] == [('1', 1), ('1', 2), ('1', 3)]
    assert [g.position for g in gaps] == pytest.approx([0.0, 0.003, 0.0], abs=GAP_TOL)
    assert max(g.heading for g in gaps) == pytest.approx(0.0, abs=GAP_TOL)
    assert shortest == 1e-14 and unevaluated == 0
    # chained (the tiny record skipped), the arc and the line after it both start 3 mm below their XML starts
    assert len(offsets) == 1 and offsets[0].road == '1' and offsets[0].index in (2, 3)
    assert offsets[0].position == pytest.approx(0.003, abs=GAP_TOL)


def test_survey_counts_roads_and_failures_by_kind(survey, monkeypatch, tmp_path, capsys):
    path = str(_map(tmp_path))

    def fail(p, rid):
        if rid == '2':
            raise survey.RoadError(f'{p}: road {rid} / lanes / laneSection[0]: no driving lane')
        return ('a note',)

    monkeypatch.setattr(survey, 'import_road', fail)
    assert survey.main([path, '--json']) == 0
    data = json.loads(capsys.readouterr().out)
    assert data['roads'] == 2 and data['imported'] == 1
    assert data['failures'] == {'road # / lanes / laneSection[#]: no driving lane': 1}
    m = data['maps'][0]
    assert m['with_warnings'] == 1 and m['shortest_record'] == 1e-14
    assert (m['largest_gap']['road'], m['largest_gap']['geometry']) == ('1', 2)
    assert m['largest_gap']['position'] == pytest.approx(0.003, abs=GAP_TOL)


def test_survey_text_output_on_a_real_map(survey, capsys):
    # every road of this esmini map has a driving lane and imports (the importer itself, not replaced)
    assert survey.main([THREE_WAY]) == 0
    out = capsys.readouterr().out
    assert f'{THREE_WAY}: 6/6 roads imported (0 with warnings)' in out
    assert 'total: 6 of 6 roads imported (100 %)' in out


def test_survey_unreadable_map(survey, tmp_path, capsys):
    bad = tmp_path / 'bad.xodr'
    bad.write_text('<OpenDRIVE><road')
    assert survey.main([str(bad)]) == 0
    out = capsys.readouterr().out
    assert '0/0 roads imported' in out and '[map not read:' in out
