"""Plan views whose records do not join (road/plan_refit.py): a polyline drawing of a circle is rebuilt as a
spline that recovers the circle, keeps the map's s and gives a continuous surface; joints beyond the rebuild
limits are refused naming the record.

The synthetic road: N_CHORDS ``line`` records, the chords of a circle of radius R between vertices DELTA apart
in angle (chord length ``L = 2 R sin(DELTA / 2)``), as LGSVL maps draw curves. Circle centre ``(0, R)``; vertex k
at ``(R sin(k DELTA), R (1 - cos(k DELTA)))``; chord k heads ``(k + 1/2) DELTA``: consecutive records kink by
DELTA = 0.1 rad, a hundred times HDG_TOL. Closed forms to check against: the circle (the curve the polyline
draws), its curvature 1 / R, the vertices (the records' own starts, which the rebuilt line passes by).
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from nonplanar_safety.road import RoadError, plan_refit
from nonplanar_safety.road.opendrive import XodrSource, load_xodr, load_xodr_route
from nonplanar_safety.road.plan_refit import REFIT_MAX_KINK, REFIT_TOL
from nonplanar_safety.road.road_yaml import FOLD_LIMIT
from nonplanar_safety.road.route import RouteStep

R, DELTA, N_CHORDS = 30.0, 0.1, 20
L = 2.0 * R * math.sin(DELTA / 2.0)  # [m] chord length, 2.9988 m
LANE = 3.5  # [m] one right lane: its centre at y = -1.75
GRADE = 0.04  # elevation z = GRADE s: checks that the profile stays at the map's s
#: stations well inside the road: the spline is clamped to the first and last chord's heading (the map says
#: nothing else about the ends), DELTA / 2 off the circle's tangent; a cubic spline's end error decays by
#: 2 - sqrt(3) = 0.27 per knot, so four chords in it is below the interior error
INNER = (4 * L, (N_CHORDS - 4) * L)
#: [m] the rebuilt line against the circle inside INNER: a C2 cubic spline through points of a circle spaced h
#: apart is off it by O(h^4 / R^3) (h = 3 m: 1e-4 m); the smoothing of a kinked run (REFIT_SMOOTH_LENGTH l = 2 m)
#: pulls a circle in by about R (l / R)^4 = 0.6 mm, and the clamped ends' DELTA / 2 heading error decays over the
#: smoothing length (1.1 mm four chords in, measured). 2 mm is 18 times below the chords' own sagitta
#: L^2 / (8 R) = 3.7 cm, which the test must tell apart
CIRCLE_TOL = 2e-3
#: relative curvature error of the rebuilt line inside INNER: a cubic spline's curvature converges as O(h^2 / R^2)
#: (1 %); 5 % is still far from the polyline's (0 on the chords, a kink at the vertices)
CURVATURE_TOL = 0.05
#: [m] surface continuity: stations EPS either side of a vertex move by 2 EPS |x_s| = 2e-8 m; the polyline's
#: lane centre would jump there by |y| DELTA = 0.175 m
EPS, JUMP_TOL = 1e-8, 1e-6


def _vertex(k: float) -> tuple[float, float]:
    return R * math.sin(k * DELTA), R * (1.0 - math.cos(k * DELTA))


def _xodr(tmp_path: Path, records: str, length: float, name: str = 'poly.xodr') -> Path:
    path = tmp_path / name
    path.write_text(f"""<?xml version="1.0"?>
<OpenDRIVE><header revMajor="1" revMinor="6"/>
  <road id="1" junction="-1" length="{length!r}">
    <planView>{records}</planView>
    <elevationProfile><elevation s="0" a="0" b="{GRADE}" c="0" d="0"/></elevationProfile>
    <lanes><laneSection s="0"><center><lane id="0" type="none"/></center>
      <right><lane id="-1" type="driving"><width sOffset="0" a="{LANE}"/></lane></right>
      <left><lane id="1" type="driving"><width sOffset="0" a="{LANE}"/></lane></left></laneSection></lanes>
  </road>
</OpenDRIVE>
""")
    return path


def _polyline(tmp_path: Path, kink_at: int | None = None, kink: float = 0.0, s_error: float = 0.0) -> Path:
    """The chords of the circle; record ``kink_at`` (if given) turned by ``kink`` more, its ``s`` off by
    ``s_error``."""
    recs = ''
    for k in range(N_CHORDS):
        x, y = _vertex(k)
        hdg = (k + 0.5) * DELTA + (kink if k == kink_at else 0.0)
        s = k * L + (s_error if k == kink_at else 0.0)
        recs += f'<geometry s="{s!r}" x="{x!r}" y="{y!r}" hdg="{hdg!r}" length="{L!r}"><line/></geometry>'
    return _xodr(tmp_path, recs, N_CHORDS * L)


@pytest.fixture
def polyline_road(tmp_path):
    return load_xodr(_polyline(tmp_path), lane=-1)


def test_the_polyline_is_rebuilt_and_the_note_says_how(polyline_road):
    notes = [w for w in polyline_road.warnings if 'rebuilt' in w]
    assert len(notes) == 1, polyline_road.warnings
    # the chords meet (gap 0 up to rounding), each kinked by DELTA
    assert re.match(
        rf'road 1 / planView: {N_CHORDS - 1} record joints do not meet \(up to \S+ m apart and 0\.1 rad kinked\): '
        rf'the reference line is rebuilt as a spline through them in {N_CHORDS} paramPoly3 records',
        notes[0],
    ), notes[0]


def test_the_rebuilt_line_passes_by_the_vertices_at_the_maps_s(polyline_road):
    k = np.arange(N_CHORDS + 1)
    inner = (k * L >= INNER[0]) & (k * L <= INNER[1])
    s = k[inner] * L
    p = polyline_road.position(s, np.zeros_like(s))
    expected = np.array([(*_vertex(kk), GRADE * sk) for kk, sk in zip(k[inner], s, strict=True)])
    # the knots are the vertices, moved by the smoothing: CIRCLE_TOL (the elevation at the same s: exact)
    np.testing.assert_allclose(p, expected, atol=CIRCLE_TOL)
    assert polyline_road.s_max == pytest.approx(N_CHORDS * L, abs=1e-9)  # the map's length, not the spline's


def test_the_rebuilt_line_recovers_the_circle_the_chords_draw(polyline_road):
    s = np.linspace(*INNER, 400)
    p = polyline_road.position(s, np.zeros_like(s))
    radius = np.hypot(p[:, 0], p[:, 1] - R)
    assert np.max(np.abs(radius - R)) < CIRCLE_TOL
    # the chords themselves are up to their sagitta inside: the rebuild is what moved the line out
    assert L**2 / (8.0 * R) > 15 * CIRCLE_TOL
    np.testing.assert_allclose(polyline_road.curvature(s), 1.0 / R, rtol=CURVATURE_TOL)


def test_heading_and_lane_surface_are_continuous_at_the_kinks(polyline_road):
    s_k = np.arange(1, N_CHORDS) * L
    for y in (-1.75, 0.0, 1.75):
        before = polyline_road.position(s_k - EPS, np.full_like(s_k, y))
        after = polyline_road.position(s_k + EPS, np.full_like(s_k, y))
        assert np.max(np.linalg.norm(after - before, axis=1)) < JUMP_TOL
    dh = polyline_road.heading(s_k + EPS) - polyline_road.heading(s_k - EPS)
    assert np.max(np.abs(dh)) < JUMP_TOL  # the polyline: DELTA = 0.1 rad at every vertex


def test_a_route_against_s_on_the_rebuilt_road_is_the_same_surface(tmp_path, polyline_road):
    path = _polyline(tmp_path)
    back = load_xodr_route(path, [RouteStep('1', True, 1)])
    s = np.linspace(0.0, N_CHORDS * L, 97)
    # driven against s: station s' = length - s, offset y' = -y (the left lane is the right one reversed)
    fwd = polyline_road.position(s, np.full_like(s, 1.75))
    rev = back.position(N_CHORDS * L - s, np.full_like(s, -1.75))
    # 1e-8 m: the same cubic pieces re-expressed in the reversed frame, evaluated through two arc-length tables
    np.testing.assert_allclose(rev, fwd, atol=1e-8)


def test_a_5_cm_gap_is_bridged_midway(tmp_path):
    recs = (
        '<geometry s="0" x="0" y="0" hdg="0" length="20"><line/></geometry>'
        '<geometry s="20" x="20" y="0.05" hdg="0" length="20"><line/></geometry>'
    )
    road = load_xodr(_xodr(tmp_path, recs, 40.0), lane=-1)
    p = road.position(np.array([0.0, 20.0, 40.0]), np.zeros(3))
    # through the first start, the joint's midpoint and the last end (the knots), to the pieces' rounding
    np.testing.assert_allclose(p[:, :2], [[0.0, 0.0], [20.0, 0.025], [40.0, 0.05]], atol=1e-9)
    note = next(w for w in road.warnings if 'rebuilt' in w)
    assert 'up to 0.05 m apart' in note and 'at most 0.025 m from the records' in note, note


def test_a_kink_beyond_the_limit_is_refused_naming_the_record(tmp_path):
    path = _polyline(tmp_path, kink_at=5, kink=REFIT_MAX_KINK + 0.1)
    with pytest.raises(RoadError, match=r'road 1 / planView / geometry\[5\]\.hdg: discontinuous plan view') as info:
        load_xodr(path)
    assert 'beyond what a rebuilt plan view smooths' in str(info.value)


def test_a_record_off_its_s_is_refused_naming_it(tmp_path):
    path = _polyline(tmp_path, kink_at=5, s_error=0.5)
    with pytest.raises(RoadError, match=r'road 1 / planView / geometry\[5\]\.s: discontinuous plan view'):
        load_xodr(path)


def _chain(lengths: list[float], kinks: list[float]) -> tuple[str, float]:
    """``line`` records of ``lengths`` meeting exactly, record k + 1 turned by ``kinks[k]`` from record k: the XML
    records and the road's length."""
    x = y = h = s = 0.0
    recs = ''
    for length, kink in zip(lengths, [0.0, *kinks], strict=True):
        h += kink
        recs += f'<geometry s="{s!r}" x="{x!r}" y="{y!r}" hdg="{h!r}" length="{length!r}"><line/></geometry>'
        x, y, s = x + length * math.cos(h), y + length * math.sin(h), s + length
    return recs, s


def test_a_line_drawn_too_coarsely_is_refused(tmp_path):
    # a hairpin drawn as three 2 m chords turning 1 rad at each vertex (each kink within REFIT_MAX_KINK) between
    # 10 m straights: a line smooth enough to drive passes 0.56 m off the chords, beyond REFIT_TOL
    recs, length = _chain([10.0, 2.0, 2.0, 10.0], [1.0, 1.0, 1.0])
    with pytest.raises(RoadError, match=r'road 1 / planView: the records do not join and a spline') as info:
        load_xodr(_xodr(tmp_path, recs, length))
    assert f'(limit {REFIT_TOL:g} m)' in str(info.value)


#: the arc of test_chords_longer_than_the_knot_spacing_keep_their_curve: radius [m], chord angle [rad], chords
ARC_R, ARC_DELTA, ARC_CHORDS = 20.5, 0.25, 7


def _straight_arc_straight(tmp_path: Path) -> tuple[Path, float]:
    """A 30 m straight, ARC_CHORDS chords of a circle of ARC_R (each ARC_DELTA, 5.11 m: LGSVL's cubetown draws
    its curves so), a 30 m straight; the straights tangent to the circle at the first and last vertex."""
    chord = 2.0 * ARC_R * math.sin(ARC_DELTA / 2.0)
    return _xodr(tmp_path, *_chain(
        [30.0, *[chord] * ARC_CHORDS, 30.0], [0.5 * ARC_DELTA, *[ARC_DELTA] * (ARC_CHORDS - 1), 0.5 * ARC_DELTA]
    )), 60.0 + ARC_CHORDS * chord  # fmt: skip


def test_a_tight_turn_drawn_with_short_chords_keeps_its_curvature(tmp_path, monkeypatch):
    # a junction turn of 3 m radius drawn as five 0.9 m chords turning 0.3 rad each (cr2odr and LGSVL draw such
    # turns with 0.9-1 m records): smoothed over half a chord the rebuilt line bends within [0.95, 1.3] / R
    # (measured 1.06 / R; a spline through the vertices: 1.24 / R). Smoothed over REFIT_SMOOTH_LENGTH (2 m) the
    # turn would be spread out and bend 0.78 / R: a speed limit 13 % above the curve the map draws
    radius, delta, n = 3.0, 0.3, 5
    chord = 2.0 * radius * math.sin(delta / 2.0)
    recs, length = _chain([10.0, *[chord] * n, 10.0], [0.5 * delta, *[delta] * (n - 1), 0.5 * delta])
    path = _xodr(tmp_path, recs, length)
    s = np.linspace(0.0, length, 4000)

    def peak() -> float:  # the reference line's (the road's fold check refuses a 3.5 m lane on a 3 m radius)
        return float(np.max(np.abs(XodrSource(path).plan_view('1').evaluate(s).curvature))) * radius

    assert 0.95 < peak() < 1.3
    monkeypatch.setattr(plan_refit, '_SMOOTH_PER_RECORD', 1e3)  # REFIT_SMOOTH_LENGTH whatever the records
    assert peak() < 0.85


def test_the_fold_check_on_a_rebuilt_turn_knows_its_inside(tmp_path):
    # the same 3 m turn, to the left: the rebuilt line is paramPoly3 pieces, whose curvature is sampled. The surface
    # folds where curvature x y reaches FOLD_LIMIT on the inside (y > 0 here), not on the outside: the right lane
    # (y in [-3.5, 0], the half-lane margin 1.75 m into the left one: 0.35 1/m x 1.75 m = 0.62) imports; the left
    # lane (its own border at y = 3.5 m: 1.24) is refused. A check on |curvature| x max |y| refused both.
    radius, delta, n = 3.0, 0.3, 5
    chord = 2.0 * radius * math.sin(delta / 2.0)
    path = _xodr(tmp_path, *_chain([10.0, *[chord] * n, 10.0], [0.5 * delta, *[delta] * (n - 1), 0.5 * delta]))
    outside = load_xodr(path, lane=-1)
    assert (outside.y_min, outside.y_max) == pytest.approx((-LANE, 0.5 * LANE), abs=1e-3)
    s = np.linspace(0.0, outside.s_max, 4000)
    assert float(np.max(outside.curvature(s))) * outside.y_max < FOLD_LIMIT < float(np.max(outside.curvature(s))) * LANE
    with pytest.raises(
        RoadError, match=r'y_min / y_max: \[-1\.75\d*, 3\.5\d*\] m is too wide for the tightest curvature'
    ):
        load_xodr(path, lane=1)


def test_chords_longer_than_the_knot_spacing_keep_their_curve(tmp_path, monkeypatch):
    # chords longer than REFIT_SPACING get a knot at their middle, on the chord: 16 cm (the sagitta L^2 / (8 R))
    # inside the circle through the vertices. A spline through those knots bends 4.1 times as hard as the circle
    # (measured: 0.199 1/m on 20.5 m, where the planner would brake to half the speed); through the knots moved by
    # the smoothing spline it stays within 1.3 / R (measured 1.18 / R, where the straights meet the arc)
    path, length = _straight_arc_straight(tmp_path)
    s = np.linspace(0.0, length, 5000)
    road = load_xodr(path, lane=-1)
    assert float(np.max(np.abs(road.curvature(s)))) * ARC_R < 1.3
    monkeypatch.setattr(plan_refit, 'REFIT_SMOOTH_LENGTH', 0.0)  # the same knots, interpolated
    assert float(np.max(np.abs(load_xodr(path, lane=-1).curvature(s)))) * ARC_R > 3.0


def test_a_short_last_record_gives_no_knot_of_its_own(tmp_path):
    # cr2odr ends roads with records of 0.2 m that start centimetres off: a knot 0.2 m from the road's end
    # squeezed that gap into the step (2.1 1/m on a public map). Here the chords, then a 0.2 m line starting 3 cm
    # to the left of the last chord's end: with a knot at its start the line bends by 1.23 1/m there (refused,
    # beyond MAX_CURVATURE); with no knot closer than _MIN_KNOT_STEP (0.5 m) the gap is spread over the last
    # chord too (0.063 1/m)
    recs = ''.join(
        f'<geometry s="{k * L!r}" x="{_vertex(k)[0]!r}" y="{_vertex(k)[1]!r}" hdg="{(k + 0.5) * DELTA!r}" '
        f'length="{L!r}"><line/></geometry>'
        for k in range(N_CHORDS)
    )
    x, y = _vertex(N_CHORDS)
    hdg = (N_CHORDS + 0.5) * DELTA
    x, y = x - 0.03 * math.sin(hdg), y + 0.03 * math.cos(hdg)
    recs += f'<geometry s="{N_CHORDS * L!r}" x="{x!r}" y="{y!r}" hdg="{hdg!r}" length="0.2"><line/></geometry>'
    road = load_xodr(_xodr(tmp_path, recs, N_CHORDS * L + 0.2), lane=-1)
    s = np.linspace((N_CHORDS - 1) * L, N_CHORDS * L + 0.2, 400)
    assert float(np.max(np.abs(road.curvature(s)))) < 0.2  # between the two: 1.23 squeezed, 0.063 spread


def test_a_record_wrong_on_its_own_is_named_before_the_joints(tmp_path):
    # the chain breaks at geometry[1] (a 3 cm gap) and geometry[2] turns tighter than MAX_CURVATURE: the error is
    # geometry[2]'s own (the rebuild would need it), not the gap's
    recs = (
        '<geometry s="0" x="0" y="0" hdg="0" length="10"><line/></geometry>'
        '<geometry s="10" x="10" y="0.03" hdg="0" length="10"><line/></geometry>'
        '<geometry s="20" x="20" y="0.03" hdg="0" length="1"><arc curvature="3.0"/></geometry>'
    )
    with pytest.raises(RoadError, match=r'road 1 / planView / geometry\[2\]\.curvature: 3 1/m is beyond'):
        load_xodr(_xodr(tmp_path, recs, 21.0))
