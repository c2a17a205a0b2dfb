"""The surface's lateral extent [y_min, y_max]: an importer bounds the surface by the followed lane's side of the
road, so that a lane on the outside of a tight turn is not refused for the inside, where the surface would fold."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from nonplanar_safety.road import Localizer, OffRoadError, Road, RoadError
from nonplanar_safety.road.lane_frame import LaneFrame
from nonplanar_safety.road.opendrive import load_xodr_route
from nonplanar_safety.road.route import RouteStep

MAPS = Path(__file__).resolve().parents[1] / 'data' / 'maps'
RADIUS = 5.0  # [m] a left turn (curvature +0.2 1/m): the surface folds at y = +5 m (left), never on the right


def _turn(**extra) -> dict:
    return {
        'planView': [{'type': 'arc', 'length': 10.0, 'curvature': 1.0 / RADIUS}],
        'half_width': 8.0,
        'lane_offset': -3.0,
        **extra,
    }


def test_the_fold_check_looks_at_the_extent_not_at_half_width():
    """The same 5 m radius left turn: [-8, 8] folds (8 m x 0.2 1/m >= 0.95); [-8, 4.7] does not (4.7 x 0.2 = 0.94,
    below road_yaml's 0.95); the right side may be as wide as half_width, it never folds on a left turn."""
    with pytest.raises(RoadError, match=r'half_width: 8\.0 m is too wide for the tightest curvature 0\.2 1/m'):
        Road.from_mapping(_turn())
    road = Road.from_mapping(_turn(y_min=-8.0, y_max=4.7))
    assert (road.y_min, road.y_max, road.half_width) == (-8.0, 4.7, 8.0)
    with pytest.raises(RoadError, match=r'y_min / y_max: \[-8, 4\.75\] m is too wide'):
        Road.from_mapping(_turn(y_min=-8.0, y_max=4.75))  # 4.75 x 0.2 = 0.95
    # the definition round-trips, and the planar model keeps the extent
    again = Road.from_mapping(road.definition)
    assert (again.y_min, again.y_max) == (-8.0, 4.7)
    assert (road.planar().y_min, road.planar().y_max) == (-8.0, 4.7)


@pytest.mark.parametrize(
    ('extra', 'message'),
    [
        ({'y_min': -2.0}, 'y_min and y_max go together'),
        ({'y_min': 1.0, 'y_max': 0.5}, r'expected -half_width <= y_min < y_max <= half_width'),
        ({'y_min': -9.0, 'y_max': 1.0}, r'expected -half_width <= y_min < y_max <= half_width'),
        ({'y_min': -4.0, 'y_max': 1.0}, r'lane_offset: the lane \(offset -3\.0, width 3\.5\) is not inside y_min'),
    ],
)
def test_a_bad_extent_is_refused_naming_it(extra, message):
    with pytest.raises(RoadError, match=message):
        Road.from_mapping(_turn(**extra))


def test_the_localizer_and_the_lane_frame_keep_to_the_extent():
    """A point beyond y_max (but within half_width) is off the road; the lane frame's symmetric |eta| limit is what
    the extent leaves beside the lane centre on its narrower side (y_max - y_c = 4.7 + 3 = 7.7 against
    y_c - y_min = 5: 5 m)."""
    road = Road.from_mapping(_turn(y_min=-8.0, y_max=4.7))
    loc = Localizer(road)
    p = road.partials(np.array([5.0]), np.array([-6.0]))
    n = np.cross(p.xs[0], p.xy[0])
    pose = loc.update(p.x[0] + 0.5 * n / np.linalg.norm(n), np.eye(3))
    assert pose.y == pytest.approx(-6.0, abs=1e-9)
    loc.reset()
    q = road.partials(np.array([5.0]), np.array([4.8]))
    with pytest.raises(OffRoadError, match=r'-8 <= y <= 4\.7'):
        loc.update(q.x[0], np.eye(3))
    assert LaneFrame(road).half_width == pytest.approx(5.0, abs=1e-12)


def test_an_imported_lane_on_the_outside_of_a_tight_turn_is_not_refused_for_the_inside():
    """CARLA Town06, a route the symmetric bound refused (half_width 12.25 m against a 14.7 m radius turn): the
    extent is the followed lane's side of the road plus half a lane, and the fold check passes on it."""
    steps = [RouteStep('46', False, -5), RouteStep('10', False, -5), RouteStep('44', False, -5)]
    steps += [RouteStep('714', False, -5), RouteStep('54', False, -3)]
    road = load_xodr_route(MAPS / 'CARLA__Town06.xodr', steps)
    s = np.linspace(road.s_min, road.s_max, 2001)
    lo, hi = road.lane_edges(s)
    width = road.lane_width_at(s).max()
    # the extent covers the lane plus half its width on each side where the road has lanes there (1e-6: rounding)
    assert road.y_min <= lo.min() - 1e-7 and hi.max() + 1e-7 <= road.y_max
    assert road.y_max - hi.max() <= 0.5 * width + 1e-5 and lo.min() - road.y_min <= 0.5 * width + 1e-5
    assert road.half_width == max(-road.y_min, road.y_max)


def test_a_route_that_folds_names_the_road_and_where_on_it():
    """esmini's Junction_with_building0: on a 2.95 m radius connecting road the surface folds within the followed
    lane's extent (the lane plus its half-lane margin reach 3 m to the inside); the error names the road of the
    route and the stretch of it in its own s (driven against s: counted from the road's end, 13.13 m long)."""
    steps = [RouteStep('3', True, 1), RouteStep('102', True, 1), RouteStep('2', True, 1)]
    with pytest.raises(RoadError) as info:
        load_xodr_route(MAPS / 'xodr__Junction_with_building0.xodr', steps)
    text = str(info.value)
    assert 'is too wide for the tightest curvature 0.3388 1/m' in text
    assert text.endswith('(road 102 / planView, s = 10.2558..13.1338 m of the road, driven against s)'), text
