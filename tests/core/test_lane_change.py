"""The followed lane's change at a merge or a split (:class:`~nonplanar_safety.road.lane_steps.LaneChange`, the
OpenDRIVE importer's lane spans), against closed forms written from the XML's numbers: the public soderleden merge,
and synthetic roads for a split, a merge driven against s (which reads as a split in s order) and the refusals.

Tolerances: the centre is a sum of cubics evaluated in double precision, compared with the same closed form
written out here: 1e-9 m. Slopes and bends by central differences on a 1e-3 m grid: 1e-6 (the truncation error
is of order step^2 times the third derivative, below 1e-9 here).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from cubic_records import eval_records
from xodr_writer import straight_road

from nonplanar_safety.road import RoadError
from nonplanar_safety.road.lane_steps import LANE_CHANGE, LaneChange, blend_length, lane_change
from nonplanar_safety.road.opendrive import load_xodr_route
from nonplanar_safety.road.route import RouteStep

SODERLEDEN = Path(__file__).resolve().parents[1] / 'data' / 'maps' / 'xodr__soderleden.xodr'


def _s(u):
    """The cubic smoothstep 3 u^2 - 2 u^3."""
    return 3.0 * u**2 - 2.0 * u**3


# ------------------------------------------------------------------------------------------ the correction alone
@pytest.mark.parametrize('arriving', [False, True], ids=['leaving', 'arriving'])
@pytest.mark.parametrize(('jump', 'slope_jump'), [(3.5, 0.0), (-3.2, 0.02), (1.0, -0.05)])
def test_the_correction_is_the_hermite_cubic_of_its_end_values(arriving, jump, slope_jump):
    change = lane_change(jump, slope_jump, 10.0, 90.0, arriving)
    recs = [(-1e3, np.zeros(4)), *change.records(0.0)]
    h = 1e-3
    ends = np.array([10.0, 90.0])
    value = eval_records(recs, ends - np.array([0.0, 1e-12]))  # at the end: the limit from inside the window
    slope = (eval_records(recs, ends + h) - eval_records(recs, ends - h)) / (2 * h)
    if arriving:  # 0 and 0 at the start, the jumps at the end
        assert value == pytest.approx([0.0, jump], abs=1e-9)
        assert (eval_records(recs, ends[1:] - h)[0] - value[1]) / -h == pytest.approx(slope_jump, abs=1e-3)
        assert slope[0] == pytest.approx(0.0, abs=1e-6)
    else:  # minus the jumps at the start, 0 and 0 at the end
        assert value == pytest.approx([-jump, 0.0], abs=1e-9)
        assert (eval_records(recs, ends[:1] + h)[0] - value[0]) / h == pytest.approx(-slope_jump, abs=1e-3)
        assert slope[1] == pytest.approx(0.0, abs=1e-6)
    assert eval_records(recs, np.array([5.0, 95.0])) == pytest.approx([0.0, 0.0], abs=1e-12)  # nothing outside
    s = np.linspace(10.0 + 2 * h, 90.0 - 2 * h, 20001)
    second = (eval_records(recs, s + h) - 2 * eval_records(recs, s) + eval_records(recs, s - h)) / h**2
    assert change.bend == pytest.approx(np.max(np.abs(second)), rel=1e-3)  # the largest bend, at an end


def test_without_a_slope_jump_the_leaving_change_is_the_step_blend_after_its_start():
    change = lane_change(3.5, 0.0, 0.0, 100.0)
    assert isinstance(change, LaneChange) and change.limits is LANE_CHANGE
    (start, cubic), (end, zero) = change.records(0.0)
    assert (start, end) == (0.0, 100.0) and not zero.any()
    assert cubic == pytest.approx([-3.5, 0.0, 3.0 * 3.5 / 100.0**2, -2.0 * 3.5 / 100.0**3], rel=1e-12)
    assert change.bend == pytest.approx(6.0 * 3.5 / 100.0**2, rel=1e-12)
    assert change.acceptable
    # a lane-wide move over the window the limits ask for bends by their bend, 2e-3 1/m
    assert blend_length(3.5, LANE_CHANGE) == pytest.approx((6.0 * 3.5 / 2e-3) ** 0.5, rel=1e-12)


# ---------------------------------------------------------------------------------------- the public merge
def test_soderleden_merge_changes_into_lane_minus_2_before_lane_minus_3_closes():
    """Road 0: laneOffset 3.5 m, lanes -1, -2, -3 of 3.5 m; lane -3 narrows from s = 75 m to zero width at the
    section end, s = 100 m (3.5 - 0.0168 u^2 + 4.48e-4 u^3), and continues as lane -2 (its successor link), as
    does lane -2. Lane -3's centre is at t = 3.5 - 7 - 1.75 = -5.25 m, lane -2's at -1.75 m: 3.5 m apart, so the
    window would be sqrt(6 x 3.5 / 2e-3) = 102.5 m; the section leaves 100 m, from the road's start."""
    road = load_xodr_route(SODERLEDEN, [RouteStep('0', False, -3)])
    s = np.linspace(0.0, 100.0, 401)
    expected = -1.75 - 3.5 * (1.0 - _s(s / 100.0))
    assert road.lane_center_y(s) == pytest.approx(expected, abs=1e-9)
    after = np.linspace(100.0, 400.0, 31)
    assert road.lane_center_y(after) == pytest.approx(-1.75, abs=1e-9)  # lane -2 of laneSection[1]
    assert road.lane_center_y(0.0) == pytest.approx(-5.25, abs=1e-9)  # the road's entry: lane -3, as routed in
    assert road.lane_width_profile.evaluate(np.r_[s, after])[0] == pytest.approx(3.5, abs=1e-9)
    h = 1e-3
    y = road.lane_center_y(np.array([h, 100.0 - h, 100.0, 100.0 + h]))
    assert (y[0] - road.lane_center_y(0.0)) / h == pytest.approx(0.0, abs=1e-5)  # leaves lane -3 along it
    assert (y[3] - y[1]) / (2 * h) == pytest.approx(0.0, abs=1e-6)  # arrives on lane -2 along it
    (note,) = [w for w in road.warnings if 'merge' in w]
    assert (
        'laneSection[0]: lane -3 closes to zero width at s = 100 (a merge): the followed lane changes to lane -2'
        in note
    )
    assert 'changing lanes over s = 0..100 m (100 m), bending the lane by up to 0.0021 1/m' in note


def test_soderleden_merge_imports_from_the_on_ramp():
    # survey route 5:-1 0:-3: refused before as 'a route step follows one lane through its road'
    road = load_xodr_route(SODERLEDEN, [RouteStep('5', False, -1), RouteStep('0', False, -3)])
    start = 66.139004569146593  # road 5's length: road 0's entry on the route
    y = road.lane_center_y(np.array([start, start + 50.0, start + 100.0, start + 200.0]))
    assert y[1] - y[0] == pytest.approx(3.5 * _s(0.5), abs=1e-6)  # halfway through the change, to the left
    assert y[2] - y[0] == pytest.approx(3.5, abs=1e-6) and y[3] == pytest.approx(y[2], abs=1e-9)


# ------------------------------------------------------------------------------------------ synthetic roads
def _road(tmp_path, section0: str, section1: str, length: float, split_at: float) -> Path:
    return straight_road(tmp_path / 'lanes.xodr', length, [(0.0, section0), (split_at, section1)], road_id='1')


def _lane(lid: int, widths: str, pred: int | None = None, succ: int | None = None) -> str:
    links = ''.join(f'<{name} id="{v}"/>' for name, v in (('predecessor', pred), ('successor', succ)) if v is not None)
    return f'<lane id="{lid}" type="driving"><link>{links}</link>{widths}</lane>'


#: A lane of 3.5 m.
FULL = '<width sOffset="0" a="3.5"/>'
#: A lane opening from zero width over 30 m (3.5 (3 u^2 - 2 u^3), u = ds / 30), then 3.5 m.
OPENING = (
    '<width sOffset="0" a="0" b="0" c="0.011666666666666667" d="-2.5925925925925926e-4"/><width sOffset="30" a="3.5"/>'
)


def _split_road(tmp_path, side: str) -> Path:
    """240 m; laneSection[0] (s < 40) has lane 1 of 3.5 m on ``side`` (sign), linked to lane 2 of laneSection[1],
    where lane 1 (3.5 m, predecessor 1) runs on and lane 2 opens from zero width (predecessor 1)."""
    k = 1 if side == 'left' else -1
    sec0 = f'<{side}>{_lane(k, FULL, succ=2 * k)}</{side}>'
    sec1 = f'<{side}>{_lane(k, FULL, pred=k)}{_lane(2 * k, OPENING, pred=k)}</{side}>'
    return _road(tmp_path, sec0, sec1, 240.0, 40.0)


def test_a_split_changes_into_the_opening_lane_after_it_opens(tmp_path):
    """Lane -1 -> lane -2 at s = 40 m (lane -2 opens there): the centre runs on lane -1 (t = -1.75 m) and arrives
    on lane -2 (t = -5.25 m, full width from s = 70 m) at the window's end, 40 + sqrt(6 x 3.5 / 2e-3) = 142.5 m."""
    road = load_xodr_route(_split_road(tmp_path, 'right'), [RouteStep('1', False, -1)])
    end = 40.0 + blend_length(3.5, LANE_CHANGE)
    assert end == pytest.approx(142.47, abs=0.01)
    s = np.linspace(40.0, end, 401)
    assert road.lane_center_y(s) == pytest.approx(-1.75 - 3.5 * _s((s - 40.0) / (end - 40.0)), abs=1e-9)
    assert road.lane_center_y(np.array([0.0, 39.0])) == pytest.approx(-1.75, abs=1e-9)
    assert road.lane_center_y(np.linspace(end, 240.0, 20)) == pytest.approx(-5.25, abs=1e-9)
    assert road.lane_width_profile.evaluate(np.linspace(0.0, 240.0, 97))[0] == pytest.approx(3.5, abs=1e-9)
    assert any('lane -2 opens from zero width at s = 40 beside lane -1 (a split)' in w for w in road.warnings)


def test_a_merge_driven_against_s_changes_lanes_before_the_lane_closes(tmp_path):
    """The split's mirror on the left side, driven against s in lane 2 from the road's end: lane 2 closes at
    s = 40 m in the driving direction and continues as lane 1 (its predecessor link). Route s = 240 - road s,
    route y = -t: the centre is on lane 2 (y = -5.25 m) up to road s = 142.5 m and on lane 1 (y = -1.75 m) from
    road s = 40 m."""
    road = load_xodr_route(_split_road(tmp_path, 'left'), [RouteStep('1', True, 2)])
    end = 40.0 + blend_length(3.5, LANE_CHANGE)
    s_road = np.linspace(40.0, end, 401)
    y = road.lane_center_y(240.0 - s_road)
    assert y == pytest.approx(-(1.75 + 3.5 * _s((s_road - 40.0) / (end - 40.0))), abs=1e-9)
    assert road.lane_center_y(np.array([0.0, 240.0 - end - 1.0])) == pytest.approx(-5.25, abs=1e-9)
    assert road.lane_center_y(np.array([201.0, 240.0])) == pytest.approx(-1.75, abs=1e-9)


def _merge_road(tmp_path, length: float, closing: str) -> Path:
    """Lane -2 closes to zero width over laneSection[0] (``closing`` width records, ``length`` m) and continues as
    lane -1 of laneSection[1] (60 m more), as does lane -1."""
    sec0 = f'<right>{_lane(-1, FULL, succ=-1)}{_lane(-2, closing, succ=-1)}</right>'
    sec1 = f'<right>{_lane(-1, FULL, pred=-1)}</right>'
    return _road(tmp_path, sec0, sec1, length + 60.0, length)


def test_a_merge_with_too_little_room_is_refused_naming_the_limit(tmp_path):
    # 20 m: 6 x 3.5 / 20^2 = 0.0525 1/m, beyond LANE_CHANGE.max_bend (0.01 1/m, a 100 m radius)
    path = _merge_road(tmp_path, 20.0, '<width sOffset="0" a="3.5" b="0" c="-0.02625" d="8.75e-4"/>')
    with pytest.raises(RoadError) as info:
        load_xodr_route(path, [RouteStep('1', False, -2)])
    msg = str(info.value)
    assert 'road 1 / lanes / laneSection[0]: lane -2 closes to zero width at s = 20 (a merge)' in msg
    assert (
        'changing lanes over the s = 0..20 m (20 m) the road leaves it would bend the lane by 0.052 1/m, limit 0.01'
        in msg
    )


def test_a_merge_whose_lane_narrows_too_early_is_refused_for_leaving_the_lanes(tmp_path):
    """100 m, lane -2 closing over its first 30 m (3.5 (1 - S(s / 30)), zero width after): the change over the
    section bends by 6 x 3.5 / 100^2 = 2.1e-3 1/m, accepted, but its lane-wide band leaves the two lanes by
    3.5 (1 - S(s / 100)) - w(s), up to 2.79 m (s = 28 m), against LANE_STEP_TOL's 0.4 m (the importer samples
    the window at 65 stations: 2.7-2.8 m)."""
    closing = '<width sOffset="0" a="3.5" b="0" c="-0.011666666666666667" d="2.5925925925925926e-4"/>'
    path = _merge_road(tmp_path, 100.0, closing + '<width sOffset="30" a="0"/>')
    with pytest.raises(RoadError) as info:
        load_xodr_route(path, [RouteStep('1', False, -2)])
    msg = str(info.value)
    assert 'lane -2 closes to zero width at s = 100 (a merge)' in msg
    assert 'the lane change over s = 0..100 m (100 m) would leave lanes -2 and -1 by 2.' in msg
    s = np.linspace(0.0, 100.0, 100001)
    outside = 3.5 * (1.0 - _s(s / 100.0)) - np.where(s < 30.0, 3.5 * (1.0 - _s(np.minimum(s, 30.0) / 30.0)), 0.0)
    assert np.max(outside) == pytest.approx(2.786, abs=1e-3) and s[np.argmax(outside)] == pytest.approx(28.0, abs=0.5)
