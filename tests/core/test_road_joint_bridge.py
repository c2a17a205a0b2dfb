"""Roads of a route that converters leave apart (road/plan_refit.py ``bridge``): the next road's start is moved
onto the previous road's lane and blended back over BRIDGE_LENGTH, so the surface is continuous; larger
mismatches are refused.

The synthetic map: road 1, a 50 m line along +x from the origin; road 2, a 100 m line whose XML start is
(50 + dx, dy) with heading ``turn`` (what converters leave: centimetres and hundredths of a radian between roads,
a tenth of a radian between a junction's connecting roads), its predecessor road 1. One right lane of 3.5 m on
each, centre y = -1.75. Closed forms: road 2 as drawn is the line ``(50 + dx, dy) + u (cos turn, sin turn)``
(offset -1.75 along its normal); the bridged route must turn from heading 0 to ``turn`` over the blend, so its
curvature integrates to ``turn`` there. Two cases (CASES): a small turn, blended over BRIDGE_LENGTH, and a large
one, blended over the shorter length that keeps the line within half of REFIT_TOL of the road as drawn.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from nonplanar_safety.road import RoadError
from nonplanar_safety.road.opendrive import load_xodr_route
from nonplanar_safety.road.plan_refit import BRIDGE_LENGTH, BRIDGE_MAX_TURN, BRIDGE_MIN_LENGTH
from nonplanar_safety.road.route import RouteStep

#: (dx, dy, turn, blend length): blend ``0.5 REFIT_TOL / (0.2 turn)`` within [BRIDGE_MIN_LENGTH, BRIDGE_LENGTH]
#: (0.03 rad: 33 m -> 25 m; 0.15 rad: 6.7 m -> 10 m); the second start is placed so that its lane centre is 2.3 cm
#: from road 1's (a 0.15 rad turn about the XML start alone moves it 0.26 m)
#: The third: a 0.6 m gap along the road (LGSVL leaves up to 0.65 m), beyond REFIT_MAX_GAP but within
#: BRIDGE_MAX_ALONG: filled over BRIDGE_LENGTH, the road's s stretched there by 0.6 / 25.
CASES = [(0.03, 0.05, 0.03, BRIDGE_LENGTH), (-0.25, 0.0, 0.15, BRIDGE_MIN_LENGTH), (0.6, 0.0, 0.0, BRIDGE_LENGTH)]
L1, L2 = 50.0, 100.0
ROUTE = [RouteStep('1', False, -1), RouteStep('2', False, -1)]
#: [m] continuity across the joint: stations EPS either side move by 2 EPS |x_s| = 2e-8 m; unbridged, the
#: lane centre would jump by the 5.8 cm gap
EPS, JUMP_TOL = 1e-8, 1e-6
#: [m] two knots (10 m) past the blend the route is road 2 as drawn: the rebuilt spline's knots lie on it and the
#: blend's influence on the global C2 spline decays by 0.27 per 5 m knot (2.3e-4 m one knot past a 0.15 rad blend);
#: 1e-4 m is 200 times below the gaps bridged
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


@pytest.fixture(params=CASES, ids=['small turn', 'large turn', 'gap along'])
def case(request, tmp_path):
    dx, dy, turn, blend = request.param
    return load_xodr_route(_map(tmp_path, dx, dy, turn), ROUTE), dx, dy, turn, blend


def _lane_gap(dx: float, dy: float, turn: float) -> float:
    """[m] road 1's lane centre end (L1, -1.75) to road 2's as drawn (1.75 m right of its XML start)."""
    return math.hypot(dx + 1.75 * math.sin(turn), dy + 1.75 * (1.0 - math.cos(turn)))


def test_the_joint_is_bridged_and_noted(case):
    route, dx, dy, turn, blend = case
    notes = [w for w in route.warnings if 'bridged' in w]
    assert len(notes) == 1, route.warnings
    assert notes[0].startswith(
        f'road 2 lane -1: starts {_lane_gap(dx, dy, turn):.3g} m from road 1 lane -1 and turned by {turn:.3g} rad: '
        f'bridged, its start moved onto that lane and blended back over {blend:.3g} m'
    ), notes[0]


def test_the_surface_and_heading_are_continuous_across_the_joint(case):
    route = case[0]
    s = np.array([L1 - EPS, L1 + EPS])
    for y in (-3.5, -1.75, 0.0):
        p = route.position(s, np.full(2, y))
        assert np.linalg.norm(p[1] - p[0]) < JUMP_TOL, y
    h = route.heading(s)
    assert abs(h[1] - h[0]) < JUMP_TOL


def test_past_the_blend_the_route_is_road_2_as_drawn(case):
    route, dx, dy, turn, blend = case
    u = np.linspace(blend + 10.0, L2, 12)
    p = route.position(L1 + u, np.full_like(u, -1.75))
    c, s_ = math.cos(turn), math.sin(turn)
    expected = np.stack([L1 + dx + u * c + 1.75 * s_, dy + u * s_ - 1.75 * c, 0 * u], axis=1)
    np.testing.assert_allclose(p, expected, atol=AS_DRAWN_TOL)


def test_the_blend_turns_by_the_joints_turn_and_bends_gently(case):
    route, dx, dy, turn, blend = case
    s = np.linspace(L1, L1 + blend, 4001)
    k = route.curvature(s)
    # the heading goes from road 1's (0) to road 2's (turn): the trapezoid rule on 4001 stations of a smooth
    # curvature is exact to ~1e-9; 2e-5 rad allows for the spline through 1 m knots at s = B, where the blend's
    # third derivative jumps (observed 7e-6 rad); a blend that missed the turn would be off by the turn itself
    assert np.trapezoid(k, s) == pytest.approx(turn, abs=2e-5)
    # the quintic blend's peak bend (plan_refit.BRIDGE_LENGTH): 3.9 turn / B + 5.8 |D| / B^2 (|f''| alone; the
    # curvature of r + f differs by the blend's stretch of the line, observed 3 % at 0.15 rad): 10 % margin
    bound = 3.9 * turn / blend + 5.8 * _lane_gap(dx, dy, turn) / blend**2
    assert np.max(np.abs(k)) < 1.1 * bound


def test_a_turn_beyond_the_limit_is_refused_naming_both_roads(tmp_path):
    path = _map(tmp_path, 0.0, 0.0, BRIDGE_MAX_TURN + 0.05)
    with pytest.raises(RoadError, match=r'road 2 lane -1 does not continue road 1 lane -1') as info:
        load_xodr_route(path, ROUTE)
    assert 'beyond what a bridge between roads smooths' in str(info.value)
