"""Plan-view tolerances of real maps (tools/road_survey.py): records that miss each other by a few mm are rebuilt
through the joint's midpoint (road/plan_refit.py, noted in ``Road.warnings``), records of ~1e-14 m are merged, a
gap beyond the rebuild limits is refused naming the XML element.

Synthetic roads: a 50 m line from (0, 0) along +x, then an arc of curvature K over L_ARC whose XML start is
displaced from the line's end (50, 0) by (dx, dy). The records as drawn are closed forms (no bank, no elevation):
the line ``(s, y, 0)``; the arc from its own start, heading 0,
``(50 + dx + sin(K u) / K - y sin(K u), dy + (1 - cos(K u)) / K + y cos(K u), 0)``, u = s - 50.
"""

from __future__ import annotations

import math
import re
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from nonplanar_safety.road import RoadError
from nonplanar_safety.road.opendrive import load_xodr, xodr_road_ids
from nonplanar_safety.road.plan_refit import REFIT_MAX_GAP, REFIT_MAX_KINK
from nonplanar_safety.road.road_yaml import MIN_ELEMENT_LENGTH, POS_TOL

MAPS = Path(__file__).resolve().parents[1] / 'data' / 'maps'
TOWN01 = MAPS / 'CARLA__Town01.xodr'
TOWN06 = MAPS / 'CARLA__Town06.xodr'

L_LINE, K, L_ARC = 50.0, 0.02, 40.0
#: [m] closed forms against the importer: both evaluate the same formulas in double precision (~1e-13 observed);
#: 1e-9 m leaves room for rounding and still catches any misplaced record (>= the 2 mm gap moved)
POS_TOL_TEST = 1e-9
#: [m] half-distance of the stations either side of the joint for the continuity check: the surface moves by
#: 2 DS |x_s| = 2e-10 m between them, within POS_TOL_TEST, while a step of the gap (2e-3 m) could not hide
DS = 1e-10
Y = np.array([-3.0, -1.5, 0.0, 1.5, 3.0])  # [m] lateral offsets, inside the default half_width (1 lane of 3.5 m)


def _road_xml(records: str, length: float) -> str:
    return f"""<?xml version="1.0"?>
<OpenDRIVE><header revMajor="1" revMinor="6"/>
  <road id="1" junction="-1" length="{length!r}">
    <planView>{records}</planView>
    <lanes><laneSection s="0"><center><lane id="0" type="none"/></center>
      <right><lane id="-1" type="driving"><width sOffset="0" a="3.5"/></lane></right></laneSection></lanes>
  </road>
</OpenDRIVE>
"""


def _line_then_arc(tmp_path: Path, dx: float, dy: float, tiny: float | None = None) -> Path:
    """The line, (optionally a line record of length ``tiny`` at its end), then the arc whose XML start is the
    line's end (50, 0) moved by (dx, dy)."""
    recs = f'<geometry s="0" x="0" y="0" hdg="0" length="{L_LINE}"><line/></geometry>'
    s_arc = L_LINE
    if tiny is not None:
        recs += f'<geometry s="{L_LINE}" x="{L_LINE}" y="0" hdg="0" length="{tiny!r}"><line/></geometry>'
        s_arc = L_LINE + tiny
    recs += (
        f'<geometry s="{s_arc!r}" x="{L_LINE + dx!r}" y="{dy!r}" hdg="0" length="{L_ARC}">'
        f'<arc curvature="{K}"/></geometry>'
    )
    path = tmp_path / 'gap.xodr'
    path.write_text(_road_xml(recs, s_arc + L_ARC))
    return path


def _as_drawn(s: np.ndarray, y: np.ndarray, dx: float = 0.0, dy: float = 0.0) -> np.ndarray:
    """Closed-form surface point of the records as drawn (module docstring), shape (N, 3), at stations ``s`` and
    offsets ``y`` (N,)."""
    u = np.maximum(s - L_LINE, 0.0)
    on_arc = s > L_LINE
    x = np.where(on_arc, L_LINE + dx + np.sin(K * u) / K - y * np.sin(K * u), s)
    yy = np.where(on_arc, dy + (1.0 - np.cos(K * u)) / K + y * np.cos(K * u), y)
    return np.stack([x, yy, np.zeros_like(s)], axis=1)


def test_a_2_mm_gap_is_rebuilt_through_its_midpoint_and_noted(tmp_path):
    dx, dy = 0.0012, -0.0016  # [m] the arc's XML start is 2 mm off the line's end
    gap = math.hypot(dx, dy)
    assert POS_TOL < gap < REFIT_MAX_GAP  # what this test is about: above the 1 mm check, within the rebuild
    road = load_xodr(_line_then_arc(tmp_path, dx, dy))
    assert len(road.warnings) == 1 and road.warnings[0].startswith(
        f'road 1 / planView: 1 record joints do not meet (up to {gap:.3g} m apart and 0 rad kinked): the reference '
        'line is rebuilt'
    ), road.warnings
    # continuous at the joint: the stations just before and after s = 50, at every y, within POS_TOL_TEST
    before = road.position(np.full(Y.size, L_LINE - DS), Y)
    after = road.position(np.full(Y.size, L_LINE + DS), Y)
    assert float(np.max(np.linalg.norm(after - before, axis=1))) <= POS_TOL_TEST
    # the joint is the midpoint of the line's end and the arc's XML start
    mid = road.position(np.array([L_LINE]), np.zeros(1))[0]
    np.testing.assert_allclose(mid, [L_LINE + dx / 2, dy / 2, 0.0], atol=POS_TOL_TEST)
    # the reference line within half the gap of the record as drawn at every station (chained, the arc was a
    # whole gap off); 1e-6 m for the spline through the arc's knots (REFIT_HEADING_FIT: 1e-8 m here). Beside it
    # the surface moves by |y| times the line's turn where it takes up the gap (2.4e-4 rad over a 5 m knot step)
    s = np.linspace(0.0, L_LINE + L_ARC, 181)
    off = np.linalg.norm(road.position(s, np.zeros_like(s)) - _as_drawn(s, np.zeros_like(s), dx, dy), axis=1)
    assert float(np.max(off)) <= gap / 2 + 1e-6
    # and it goes back onto the records away from the joint: 30 m before it (six 5 m knots, the spline's error
    # decaying by 0.27 a knot from the joint's 1 mm: 4e-7 m), the line is as drawn
    far = np.linspace(0.0, L_LINE - 30.0, 21)
    np.testing.assert_allclose(road.position(far, np.zeros_like(far)), _as_drawn(far, 0 * far), atol=1e-6)


def test_a_1e_14_m_record_is_merged_and_noted(tmp_path):
    tiny = 1e-14  # [m] as CARLA Town06 writes them (road 545: 2.8e-14 m)
    road = load_xodr(_line_then_arc(tmp_path, 0.0, 0.0, tiny=tiny))
    assert road.warnings == (
        f'road 1 / planView / geometry[1]: length {tiny:.3g} m, below {MIN_ELEMENT_LENGTH:g} m: merged into '
        'geometry[0] (its length added)',
    )
    # two elements: the line 1e-14 m longer, the arc at its XML s (every later record keeps its s)
    starts = road.plan.breakpoints
    assert starts.size == 3
    assert starts[1] == L_LINE + tiny and starts[2] == pytest.approx(L_LINE + tiny + L_ARC, abs=1e-12)
    s = np.linspace(0.0, L_LINE + L_ARC, 181)
    np.testing.assert_allclose(road.position(s, np.zeros_like(s)), _as_drawn(s, np.zeros_like(s)), atol=POS_TOL_TEST)


def test_a_leading_1e_14_m_record_is_merged_into_the_next(tmp_path):
    tiny = 1.42e-14  # CARLA Town06 road 783 starts with one
    recs = (
        f'<geometry s="0" x="0" y="0" hdg="0" length="{tiny!r}"><line/></geometry>'
        f'<geometry s="{tiny!r}" x="0" y="0" hdg="0" length="{L_LINE}"><line/></geometry>'
    )
    path = tmp_path / 'lead.xodr'
    path.write_text(_road_xml(recs, tiny + L_LINE))
    road = load_xodr(path)
    assert road.warnings == (
        f'road 1 / planView / geometry[0]: length {tiny:.3g} m, below {MIN_ELEMENT_LENGTH:g} m: merged into the '
        'record after it (its length added)',
    )
    assert road.s_min == 0.0 and road.s_max == tiny + L_LINE
    s = np.linspace(0.0, L_LINE, 11)
    np.testing.assert_allclose(
        road.position(s, np.ones_like(s)), np.stack([s, np.ones_like(s), 0 * s], 1), atol=POS_TOL_TEST
    )


def test_a_30_cm_gap_is_refused_naming_the_geometry_record(tmp_path):
    # beyond REFIT_MAX_GAP (what a rebuild smooths): a road drawn wrongly
    path = _line_then_arc(tmp_path, 0.0, 0.3)
    with pytest.raises(RoadError) as info:
        load_xodr(path)
    msg = str(info.value)
    # the file, the XML element, the gap and the limit
    assert msg == (
        f'{path}: road 1 / planView / geometry[1].x, y: discontinuous plan view: the record starts 0.3 m from the '
        f'end of the previous record, beyond what a rebuilt plan view smooths ({REFIT_MAX_KINK:.4g} rad, '
        f"{REFIT_MAX_GAP:g} m): a road drawn wrongly, not a converter's rounding"
    )
    assert 'planView[' not in msg  # the XML element, not the road definition's field


def test_a_5_cm_gap_is_rebuilt_and_noted(tmp_path):
    # within REFIT_MAX_GAP: the plan view is rebuilt through the joint's midpoint (tests/core/test_road_plan_refit.py
    # checks the rebuild itself); here only that the importer takes that path and says so
    road = load_xodr(_line_then_arc(tmp_path, 0.0, 0.05))
    assert len(road.warnings) == 1 and road.warnings[0].startswith(
        'road 1 / planView: 1 record joints do not meet (up to 0.05 m apart and 0 rad kinked): the reference line '
        'is rebuilt as a spline'
    ), road.warnings


def _import_all(path: Path) -> tuple[int, Counter]:
    """(roads that import alone with their default lane, failures by the text after the road id)."""
    ok, fails = 0, Counter()
    for rid in xodr_road_ids(path):
        try:
            load_xodr(path, rid)
        except RoadError as exc:
            text = str(exc).removeprefix(f'{path}').lstrip(': ')
            fails[re.sub(r'^\(road [^)]*\): ', '', text).split(':')[0].replace(f'road {rid}', 'road #')] += 1
            continue
        ok += 1
    return ok, fails


@pytest.mark.slow  # 322 roads, each imported alone from its 1-3 MB map: about 30 s on 2 cores
def test_carla_towns_roads_that_import_one_by_one():
    # tools/road_survey.py tests/data/maps/CARLA__Town0[16].xodr: before the plan-view tolerances Town06 imported
    # 154 of 200 roads (4 refused for gaps of 1.1 mm, 3 for records of 1.4e-14 to 2.8e-14 m); now 159 (road 783,
    # whose lane records all start at 1.42e-14 m, too). Every road left is refused for its lanes, none for its plan
    # view. Town01 (gaps up to 0.35 mm): 98 of 122.
    ok06, fails06 = _import_all(TOWN06)
    assert ok06 == 159 and sum(fails06.values()) == 41
    assert fails06 == Counter(
        {
            'road # / lanes / laneSection[0]': 40,  # no driving lane (sidewalks, shoulders)
            'road # / lanes / laneSection[0] / lane[3]': 1,  # road 400: a 0.25 m lane-centre step
        }
    )
    ok01, fails01 = _import_all(TOWN01)
    assert ok01 == 98 and fails01 == Counter({'road # / lanes / laneSection[0]': 24})


def test_town06_roads_with_a_1_mm_gap_and_a_1e_14_m_record_import():
    # road 238: a 1.09 mm gap at geometry[1] (its XML x, y against the end of geometry[0] evaluated from the XML):
    # the plan view is rebuilt, at most half the gap (and the spline's 1e-6 m) from every record as drawn
    road = load_xodr(TOWN06, '238')
    (note,) = [w for w in road.warnings if 'rebuilt' in w]
    m = re.search(r'up to (\S+) m apart .* at most (\S+) m from the records', note)
    assert m is not None, note
    assert POS_TOL < float(m.group(1)) <= 1.1e-3  # the survey's 1.0996 mm, 3 digits
    assert float(m.group(2)) <= 0.5 * 1.1e-3 + 1e-6
    assert load_xodr(TOWN06, '545').warnings == (
        'road 545 / planView / geometry[17]: length 2.84e-14 m, below 1e-06 m: merged into geometry[16] '
        '(its length added)',
    )
