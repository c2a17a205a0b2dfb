"""Corners of the followed lane's centre (``lane_steps.CornerBlend``): where a laneOffset or width record starts at
an angle to the one before, the importer rounds the corner, so that the patch cut in the lane's frame has no bend
of turn / (grid step) at one station for the planner to brake for.

Tolerances: the correction is a cubic evaluated in double precision, its closed forms hold to 1e-12; slopes and
bends by differences on a 1e-5 m (1e-3 m) grid, 1e-6 (1e-3 relative). The patch's steady-state limit: 2 % (the
patch is a sampled surface, 0.5 m in s, and its curvature comes from the interpolated partials).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from cubic_records import eval_records
from xodr_writer import straight_road

from nonplanar_safety.limits import stage_coefficients, steady_state_limit
from nonplanar_safety.road import PatchSurface, sample_patch
from nonplanar_safety.road.lane_frame import LaneFrame
from nonplanar_safety.road.lane_steps import CORNER_MIN_TURN, LANE_STEP_BEND, LANE_STEP_TOL, corner_blend
from nonplanar_safety.road.opendrive import load_xodr
from nonplanar_safety.road.patch import DEFAULT_PATCH_DS
from nonplanar_safety.road.surface import GRAVITY
from nonplanar_safety.vehicle import VehicleParams


@pytest.mark.parametrize(('turn', 'lo', 'hi'), [(0.069, 0.0, 300.0), (-0.02, 0.0, 300.0), (0.0036, 0.0, 1.21 * 2)])
def test_the_rounding_removes_the_slope_step_and_keeps_the_corner_point(turn, lo, hi):
    at = 0.5 * (lo + hi)
    blend = corner_blend(turn, at, lo, hi)
    recs = [(lo - 1e3, np.zeros(4)), *blend.records(lo)]
    w, h = blend.half, 1e-5
    assert w == pytest.approx(min(max(5.0, 2 * abs(turn) / LANE_STEP_BEND), at - lo, 13.5 * LANE_STEP_TOL / abs(turn)))
    # value 0 at the corner and at both ends, slope 0 at the ends
    assert eval_records(recs, [at - w, at, at + w]) == pytest.approx([0.0, 0.0, 0.0], abs=1e-12)
    ends = np.array([at - w, at + w])
    assert (eval_records(recs, ends + h) - eval_records(recs, ends - h)) / (2 * h) == pytest.approx([0, 0], abs=1e-6)
    # the slope steps by -turn at the corner: the profile's step is removed
    left = (eval_records(recs, [at - h]) - eval_records(recs, [at - 2 * h])) / h
    right = (eval_records(recs, [at + 2 * h]) - eval_records(recs, [at + h])) / h
    assert float(right[0] - left[0]) == pytest.approx(-turn, rel=1e-4)
    # bend at most 2 |turn| / w (on either side of the corner, where the correction's own slope steps: the sum
    # with the profile is C1), displacement at most (2 / 27) |turn| w <= LANE_STEP_TOL
    g = 1e-3
    s = np.linspace(at - w + g, at + w - g, 20001)
    s = s[np.abs(s - at) > 2 * g]
    second = (eval_records(recs, s + g) - 2 * eval_records(recs, s) + eval_records(recs, s - g)) / g**2
    # 1 %: the grid starts 2 mm from the corner, where the bend is 1.5 x 2 mm / w below its bound (0.25 % at w = 1.21 m)
    assert np.max(np.abs(second)) == pytest.approx(blend.bend, rel=1e-2)
    assert np.max(np.abs(eval_records(recs, s))) == pytest.approx(2 / 27 * abs(turn) * w, rel=1e-4)
    assert 2 / 27 * abs(turn) * w <= LANE_STEP_TOL + 1e-12


def test_a_large_corner_is_rounded_within_the_lane():
    # 0.25 rad (LGSVL's borregasave has corners of its lanes up to 0.254 rad): the window 2 x 0.25 / 3e-3 = 167 m
    # would move the centre 3.1 m; it is shortened to keep it within LANE_STEP_TOL of the lane
    blend = corner_blend(0.25, 500.0, 0.0, 1000.0)
    assert blend.half == pytest.approx(13.5 * LANE_STEP_TOL / 0.25)
    assert blend.bend == pytest.approx(2 * 0.25 / blend.half)


def _corner_road(tmp_path, turn: float):
    """200 m straight road, lane -1 of 3.5 m; the laneOffset is 0 up to s = 80 m and then rises at ``turn``."""
    offsets = f'<laneOffset s="0" a="0"/><laneOffset s="80" a="0" b="{turn}"/>'
    lane = '<right><lane id="-1" type="driving"><width sOffset="0" a="3.5"/></lane></right>'
    return load_xodr(straight_road(tmp_path / 'corner.xodr', 200.0, [(0.0, lane)], road_id='1', offsets=offsets))


def test_a_corner_of_the_lane_is_no_phantom_turn_for_the_planner(tmp_path):
    """The laneOffset turns by 0.069 rad at s = 80 m (Scenic's Issue189, road 16 at s = 191.4 m) on a straight
    flat road. The planner plans on the patch cut in the lane's frame (as road_map_node cuts it): rounded, the
    corner bends the lane by LANE_STEP_BEND, and the patch's lowest steady-state limit is sqrt(mu g / 3e-3) (2 %).
    Unrounded the patch bent by 0.069 / 0.5 m at one station: a limit of 9.4 m/s on Issue189's straight road."""
    road = _corner_road(tmp_path, 0.069)
    y = road.lane_center_y(np.array([80.0 - 46.0, 80.0, 80.0 + 46.0, 150.0]))
    assert y[0] == pytest.approx(-1.75, abs=1e-12) and y[1] == pytest.approx(-1.75, abs=1e-12)
    assert y[3] == pytest.approx(-1.75 + 0.069 * 70.0, abs=1e-9)  # beyond the window: the XML's lane
    (note,) = [w for w in road.warnings if 'turns by' in w]
    assert 'the followed lane centre turns by 0.069 rad at s = 80 m of the road' in note
    frame = LaneFrame(road)
    patch = PatchSurface(sample_patch(frame, 0.0, 190.0, DEFAULT_PATCH_DS, min(4.0, frame.half_width)))
    vehicle = VehicleParams()
    s = np.arange(2.0, 185.0, 0.25)
    v_max = steady_state_limit(stage_coefficients(patch, vehicle, s, np.zeros_like(s)), v_cap=200.0)[0]
    closed_form = math.sqrt(vehicle.mu * GRAVITY / LANE_STEP_BEND)
    assert np.min(v_max) == pytest.approx(closed_form, rel=0.02)


def test_a_turn_below_the_threshold_is_left_as_drawn(tmp_path):
    road = _corner_road(tmp_path, 0.5 * CORNER_MIN_TURN)
    s = np.linspace(0.0, 200.0, 401)
    expected = -1.75 + np.where(s > 80.0, 0.5 * CORNER_MIN_TURN * (s - 80.0), 0.0)
    assert road.lane_center_y(s) == pytest.approx(expected, abs=1e-12)
    assert not [w for w in road.warnings if 'turns by' in w]
