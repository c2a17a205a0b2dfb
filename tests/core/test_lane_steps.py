"""The blend that smooths out a step of the followed lane's centre or width (:mod:`nonplanar_safety.road.lane_steps`),
against its closed forms, and the importer's use of it on a step near the end of a road (the LGSVL exporter's
missing width sample) and on one with no room to be smoothed.

Tolerances: the blend is a cubic evaluated in double precision, so its closed forms hold to 1e-12 m; the slope and
bend are measured by finite differences on a fine grid, to 1e-3 relative (the grid step is 1e-4 of the window).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from cubic_records import eval_records
from xodr_writer import straight_road

from nonplanar_safety.road import RoadError
from nonplanar_safety.road.lane_steps import (
    LANE_STEP_BEND,
    LANE_STEP_BLEND,
    LANE_STEP_MAX_BEND,
    LANE_STEP_TOL,
    StepBlend,
    blend_length,
    step_blend,
)
from nonplanar_safety.road.opendrive import load_xodr


def _smoothed(blend: StepBlend, lo: float, s: np.ndarray) -> np.ndarray:
    """The profile 0 before ``blend.at`` and ``blend.jump`` from it on, with the blend's correction added (zero
    before ``lo``, where the caller's records start)."""
    step = np.where(s >= blend.at, blend.jump, 0.0)
    return step + eval_records([(lo - 1e3, np.zeros(4)), *blend.records(lo)], s)


@pytest.mark.parametrize(
    ('jump', 'at', 'lo', 'hi'),
    [
        (0.03, 30.0, 30.0, 60.0),  # at a section start, room after it: [30, 40]
        (-0.3555, 40.6266, 0.0, 40.6368),  # 1 cm before the road's end: the window reaches back
        (0.2, 5.0, 0.0, 12.0),  # room on both sides, not enough after
    ],
)
def test_the_blend_removes_the_step_c1_within_its_window(jump, at, lo, hi):
    blend = step_blend(jump, at, lo, hi)
    assert lo <= blend.start <= at <= blend.end <= hi
    assert blend.length == pytest.approx(min(blend_length(jump), hi - lo), abs=1e-12)
    # continuous at the step, with a continuous slope (1e-12 m / 1e-9 of the slope scale)
    eps = 1e-7
    left, right = _smoothed(blend, lo, np.array([at - eps, at])), _smoothed(blend, lo, np.array([at, at + eps]))
    assert abs(right[0] - left[1]) < 1e-9
    assert abs((right[1] - right[0]) / eps - (left[1] - left[0]) / eps) < 1e-6
    # the map's profile outside the window
    before = np.linspace(lo, blend.start, 7)[:-1] if blend.start > lo else np.empty(0)
    outside = np.r_[before, np.linspace(blend.end, hi, 7)]
    want = np.where(outside >= at, jump, 0.0)
    np.testing.assert_allclose(_smoothed(blend, lo, outside), want, rtol=0, atol=1e-12)
    # largest slope 1.5 |J| / L, largest bend 6 |J| / L^2 (at the window's ends), by finite differences
    s = np.linspace(blend.start, blend.end, 10001)
    v = _smoothed(blend, lo, s)
    ds = s[1] - s[0]
    assert float(np.abs(np.diff(v)).max() / ds) == pytest.approx(1.5 * abs(jump) / blend.length, rel=1e-3)
    bend = np.abs(np.diff(v, 2)) / ds**2
    assert float(bend[1:-1].max()) == pytest.approx(blend.bend, rel=1e-3)
    assert blend.bend == pytest.approx(6.0 * abs(jump) / blend.length**2, rel=1e-12)


def test_the_window_grows_with_the_step_to_keep_the_bend():
    assert blend_length(0.05) == LANE_STEP_BLEND  # 6 x 0.05 / 10^2 = 0.003: the shortest window is enough
    assert blend_length(0.4) == pytest.approx(math.sqrt(6.0 * 0.4 / LANE_STEP_BEND), rel=1e-12)  # 28.3 m
    assert step_blend(0.4, 10.0, 0.0, 100.0).bend == pytest.approx(LANE_STEP_BEND, rel=1e-12)
    # the step 1 cm before the end of LGSVL borregasave road 6: 26.8 m, all of it but 1 cm before the step
    b = step_blend(-0.3555, 40.6266, 0.0, 40.6368)
    assert (b.start, b.end) == (pytest.approx(40.6368 - blend_length(0.3555), abs=1e-12), 40.6368)


def test_what_is_accepted():
    assert step_blend(LANE_STEP_TOL, 0.0, 0.0, 100.0).acceptable
    assert not step_blend(LANE_STEP_TOL + 1e-3, 0.0, 0.0, 100.0).acceptable  # beyond the tolerance
    # a 0.3 m step with 3 m of room bends the lane by 6 x 0.3 / 9 = 0.2 1/m: refused
    short = step_blend(0.3, 1.0, 0.0, 3.0)
    assert short.bend == pytest.approx(0.2, rel=1e-12) and not short.acceptable
    # a 5 cm step with the same room: 0.033 1/m, within LANE_STEP_MAX_BEND
    assert step_blend(0.05, 1.0, 0.0, 3.0).bend < LANE_STEP_MAX_BEND
    assert not step_blend(0.05, 1.0, 1.0, 1.0).acceptable  # no room at all


def _road_with_width_step(tmp_path: Path, length: float, at: float, step: float) -> Path:
    """A straight road of ``length`` [m]; lane -1 is 3.5 m wide and its width record at ``at`` restarts ``step``
    wider (the LGSVL exporter's missing sample): the lane centre steps by -step / 2 there."""
    lane = f'<lane id="-1" type="driving"><width sOffset="0" a="3.5"/><width sOffset="{at}" a="{3.5 + step}"/></lane>'
    return straight_road(tmp_path / 'width_step.xodr', length, [(0.0, f'<right>{lane}</right>')])


def test_a_step_near_the_road_end_is_smoothed_before_it(tmp_path):
    length, at, step = 40.6368, 40.6266, 0.3
    road = load_xodr(_road_with_width_step(tmp_path, length, at, step), road_id='6', lane=-1)
    centre = step_blend(-step / 2, at, 0.0, length)
    width = step_blend(step, at, 0.0, length)
    # before the window, the XML's lane; in it the smoothed profiles (closed form above), continuous at the step
    s = np.linspace(0.0, width.start, 30)
    np.testing.assert_allclose(road.lane_width_at(s), 3.5, atol=1e-12)
    np.testing.assert_allclose(road.lane_center_y(s), -1.75, atol=1e-12)
    s = np.linspace(width.start, length, 200)
    np.testing.assert_allclose(road.lane_width_at(s), 3.5 + _smoothed(width, 0.0, s), atol=1e-9)
    np.testing.assert_allclose(road.lane_center_y(s), -1.75 + _smoothed(centre, 0.0, s), atol=1e-9)
    near = np.array([at - 1e-9, at + 1e-9])
    assert abs(float(np.diff(road.lane_center_y(near))[0])) < 1e-6
    assert road.warnings[0] == (
        'road 6 / lanes / laneSection[0] / lane[-1]: the centre of the followed lane steps by -0.15 m at s = 40.6266 '
        f'(a width or laneOffset record): smoothed out over {centre.describe()}, bending the lane by up to '
        f'{centre.bend:.2g} 1/m'
    )


def test_a_step_without_room_is_refused_naming_the_record(tmp_path):
    # a 0.3 m width step 1 m into a 3 m road: smoothed over 3 m the lane would bend by 0.2 1/m
    path = _road_with_width_step(tmp_path, 3.0, 1.0, 0.6)
    with pytest.raises(
        RoadError,
        match=r'road 6 / lanes / laneSection\[0\] / lane\[-1\]: the centre of the followed lane jumps by -0\.3 m at '
        r's = 1 inside the lane section, where a width or laneOffset record starts \(smoothed out over the '
        r's = 0\.\.3 m \(3 m\) the road leaves it would bend the lane by 0\.2 1/m, limit 0\.05 1/m\)',
    ):
        load_xodr(path, road_id='6', lane=-1)
