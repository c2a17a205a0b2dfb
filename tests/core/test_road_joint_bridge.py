"""Roads of a route that converters leave apart (road/plan_refit.py ``bridge``): the next road's start is moved
onto the previous road's lane and blended back over BRIDGE_LENGTH, so the surface is continuous; larger
mismatches are refused.

The synthetic map: road 1, a 50 m line along +x from the origin; road 2, a 100 m line whose XML start is
(50 + DX, DY) with heading TURN (what CommonRoad's cr2odr leaves: centimetres and hundredths of a radian), its
predecessor road 1. One right lane of 3.5 m on each, centre y = -1.75. Closed forms: road 2 as drawn is the line
``(50 + DX, DY) + u (cos TURN, sin TURN)`` (offset -1.75 along its normal); the bridged route must turn from
heading 0 to TURN over the blend, so its curvature integrates to TURN there.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from nonplanar_safety.road import RoadError
from nonplanar_safety.road.opendrive import load_xodr_route
from nonplanar_safety.road.plan_refit import BRIDGE_LENGTH, BRIDGE_MAX_TURN
from nonplanar_safety.road.route import RouteStep

DX, DY, TURN = 0.03, 0.05, 0.03
L1, L2 = 50.0, 100.0
ROUTE = [RouteStep('1', False, -1), RouteStep('2', False, -1)]
#: [m] continuity across the joint: stations EPS either side move by 2 EPS |x_s| = 2e-8 m; unbridged, the
#: lane centre would jump by the 5.8 cm gap
EPS, JUMP_TOL = 1e-8, 1e-6
#: [m] past the blend the route is road 2 as drawn: the rebuilt spline's knots lie on it and the blend's
#: influence on the global C2 spline decays by 0.27 per 5 m knot; 1e-4 m is 500 times below the gap
AS_DRAWN_TOL = 1e-4


def _road(rid: str, x: float, y: float, hdg: float, length: float, link: str, lane_link: str) -> str:
    return f"""  <road id="{rid}" junction="-1" length="{length!r}">
    <link>{link}</link>
    <planView><geometry s="0" x="{x!r}" y="{y!r}" hdg="{hdg!r}" length="{length!r}"><line/></geometry></planView>
    <lanes><laneSection s="0"><center><lane id="0" type="none"/></center>
      <right><lane id="-1" type="driving"><link>{lane_link}</link>
      <width sOffset="0" a="3.5"/></lane></right></laneSection></lanes>
  </road>
"""


def _map(tmp_path: Path, dx: float, dy: float, turn: float) -> Path:
    path = tmp_path / 'joint.xodr'
    path.write_text(
        '<?xml version="1.0"?>\n<OpenDRIVE><header revMajor="1" revMinor="6"/>\n'
        + _road(
            '1',
            0.0,
            0.0,
            0.0,
            L1,
            '<successor elementType="road" elementId="2" contactPoint="start"/>',
            '<successor id="-1"/>',
        )
        + _road(
            '2',
            L1 + dx,
            dy,
            turn,
            L2,
            '<predecessor elementType="road" elementId="1" contactPoint="end"/>',
            '<predecessor id="-1"/>',
        )
        + '</OpenDRIVE>\n'
    )
    return path


@pytest.fixture
def route(tmp_path):
    return load_xodr_route(_map(tmp_path, DX, DY, TURN), ROUTE)


def test_the_joint_is_bridged_and_noted(route):
    notes = [w for w in route.warnings if 'bridged' in w]
    assert len(notes) == 1, route.warnings
    # the lane centres: road 1's ends at (L1, -1.75); road 2's starts 1.75 m right of its XML start, heading TURN
    gap = math.hypot(DX + 1.75 * math.sin(TURN), DY + 1.75 * (1.0 - math.cos(TURN)))
    assert notes[0].startswith(
        f'road 2 lane -1: starts {gap:.3g} m from road 1 lane -1 and turned by {TURN:.3g} rad: bridged'
    ), notes[0]


def test_the_surface_and_heading_are_continuous_across_the_joint(route):
    s = np.array([L1 - EPS, L1 + EPS])
    for y in (-3.5, -1.75, 0.0):
        p = route.position(s, np.full(2, y))
        assert np.linalg.norm(p[1] - p[0]) < JUMP_TOL, y
    h = route.heading(s)
    assert abs(h[1] - h[0]) < JUMP_TOL


def test_past_the_blend_the_route_is_road_2_as_drawn(route):
    u = np.linspace(BRIDGE_LENGTH + 5.0, L2, 12)
    p = route.position(L1 + u, np.full_like(u, -1.75))
    c, s_ = math.cos(TURN), math.sin(TURN)
    expected = np.stack([L1 + DX + u * c + 1.75 * s_, DY + u * s_ - 1.75 * c, 0 * u], axis=1)
    np.testing.assert_allclose(p, expected, atol=AS_DRAWN_TOL)


def test_the_blend_turns_by_the_joints_turn_and_bends_gently(route):
    s = np.linspace(L1, L1 + BRIDGE_LENGTH, 4001)
    k = route.curvature(s)
    # the heading goes from road 1's (0) to road 2's (TURN): the trapezoid rule on 4001 stations of a smooth
    # curvature is exact to ~1e-9; 2e-5 rad allows for the spline through 1 m knots at s = B, where the blend's
    # third derivative jumps (observed 7e-6 rad); a blend that missed the turn would be off by TURN = 0.03
    assert np.trapezoid(k, s) == pytest.approx(TURN, abs=2e-5)
    # the quintic blend's peak bend (plan_refit.BRIDGE_LENGTH): 3.5 TURN / B + 5.8 |D| / B^2, 10 % for the
    # spline through 5 m knots
    bound = 3.5 * TURN / BRIDGE_LENGTH + 5.8 * math.hypot(DX, DY) / BRIDGE_LENGTH**2
    assert np.max(np.abs(k)) < 1.1 * bound


def test_a_turn_beyond_the_limit_is_refused_naming_both_roads(tmp_path):
    path = _map(tmp_path, DX, DY, BRIDGE_MAX_TURN + 0.05)
    with pytest.raises(RoadError, match=r'road 2 lane -1 does not continue road 1 lane -1') as info:
        load_xodr_route(path, ROUTE)
    assert 'beyond what a bridge between roads smooths' in str(info.value)
