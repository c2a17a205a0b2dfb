"""Rebuilding an OpenDRIVE plan view whose records do not join: kinks and gaps between ``planView/geometry``.

OpenDRIVE draws a road's reference line as a chain of records, each starting at its own ``x``, ``y``, ``hdg``,
and means the chain to be continuous in position and heading. Some converters leave it broken:

* LGSVL maps draw curves as polylines (``line`` records 2-3 m long meeting at kinks of up to 0.8 rad);
* CommonRoad's ``cr2odr`` export fits arcs and spirals of about 1 m that miss each other by 1-18 cm and
  0.01-0.23 rad;
* CARLA towns leave 1.0-1.8 mm gaps and heading steps of 1e-4 to 3e-4 rad between records on a few roads.

Offset sideways, such a line is not a surface: at a kink of ``dh`` a lane centre ``y`` beside the reference line
jumps by ``|y| dh`` (0.2 m at 1.75 m and 0.12 rad). Chaining each record onto the end of the one before instead
carries every gap and heading step on along the road (1.7e-4 rad over a 10 m record: 1.7 mm off the map). So
the importer rebuilds the plan view whenever a record starts more than ``POS_TOL`` (1 mm) or :data:`REFIT_MIN_KINK`
(1e-4 rad) off the end of the chain before it and every joint is within the limits below:

* **Knots.** At each record boundary, at the s where the record starts (the running sum of the lengths, checked
  against its ``s`` attribute), a point midway between the previous record's end and this record's own ``x``,
  ``y`` (the records evaluated each from its own start, as drawn), with the mean of their headings; the road's
  first start and last end with their own headings; and inside each record knots on the record itself, evenly
  spaced at most :data:`REFIT_SPACING` apart (on a record between two tangential joints, see below, also closer
  on a curve: ``h kappa <= (24 REFIT_HEADING_FIT)^(1/3)``), so that a record keeps its shape.
* **Curve.** Cubic splines through the knots (``scipy.interpolate.CubicSpline``) over runs of records: a joint
  within ``HDG_TOL`` and 1 cm is one where the records are meant to meet tangentially (CARLA's mm gaps), and
  a run ends there, clamped to the boundary's point and heading, so that each record keeps its own curvature
  (a line-to-arc step stays a step: the line is C1 there); records joined by kinks (LGSVL, cr2odr) are one
  run, C2 across the kinks, through the knots moved onto a clamped smoothing spline
  (:mod:`.smoothing_spline`, over :data:`REFIT_SMOOTH_LENGTH` or half the run's median record length where that
  is shorter; the run's end points and headings kept), so that a
  kink is spread over the knots either side and a polyline's corner where its curve meets a straight is rounded,
  not overshot. Parametrised by the map's s: every profile,
  lane section and width keeps the s the map gives it. Each spline piece becomes one ``paramPoly3`` record
  (``pRange="arcLength"``, its length the knot spacing), which the plan view evaluates with s scaled uniformly
  onto the curve's arc length per piece (planview module docstring): the plan-view speed ``|dr/ds|`` is
  constant per piece, within :data:`REFIT_SPEED_TOL` of 1 (refused beyond).
* **Deviation.** Every record, sampled at least every metre from its own start, is compared with the rebuilt
  line at the same s: the largest distance is reported and refused above :data:`REFIT_TOL`.

The heading is then continuous (the line is C1 in s) and the curvature bounded by the splines; the surface's
fold check (road_yaml) still applies to the result. Beyond :data:`REFIT_MAX_KINK` or :data:`REFIT_MAX_GAP` a
joint is not a rounding of the converter but a road drawn wrongly (a record pointing back, a missing record):
the importer refuses it, naming the record.

:func:`bridge` rebuilds a whole road the same way, record by record, to move its start onto the road before it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .errors import RoadError
from .planview import PlanView, wrap_angle
from .road_yaml import HDG_TOL, POS_TOL, parse_plan_view
from .smoothing_spline import clamped_smoothing

#: [rad] largest heading kink between two records that is rebuilt: the LGSVL polylines of public maps turn by up
#: to 0.79 rad at one vertex (a junction turn of radius ~10 m drawn with 3 m chords). A kink beyond 60 degrees
#: is not a coarse drawing of a curve any more (a record drawn backwards is pi).
REFIT_MAX_KINK = math.pi / 3.0
#: [m] largest position gap between two records that is rebuilt: CommonRoad's cr2odr leaves up to 0.18 m. The
#: rebuilt line passes midway, at most 0.125 m from either record, a quarter of road_map_node's default lateral
#: patch spacing (0.5 m).
REFIT_MAX_GAP = 0.25
#: [m] largest distance from any record (as drawn from its own start) to the rebuilt line at the same s. On the
#: public maps the rebuilt line passes within 0.26 m of the records (LGSVL borregasave's polylines; cr2odr within
#: 0.15 m): 0.4 m keeps them and refuses a line whose corners the smoothing cannot round near the records (a
#: hairpin of three 1 rad kinks between 2 m chords: 0.56 m).
REFIT_TOL = 0.4
#: [m] largest knot spacing inside one record: a longer record gets evenly spaced knots on itself. 5 m spreads a
#: kink at the record's ends over at least a piece.
REFIT_SPACING = 5.0
#: [rad] heading error allowed to the spline between knots on a curved record: a clamped cubic spline through an
#: arc of curvature kappa, knots h apart, is off its heading by about ``(h kappa)^3 / 24`` (and its position by
#: ``(h kappa)^4 / (384 kappa)``), so knots are at most ``(24 REFIT_HEADING_FIT)^(1/3) / kappa`` apart: 0.31 m on a
#: 5 m radius, 1.2 m on 20 m. A tenth of REFIT_MIN_KINK: the rebuilt line stays within 1e-4 rad of the records.
REFIT_HEADING_FIT = 1e-5
#: [rad] heading step between records above which the plan view is rebuilt (below it, chained): the heading
#: tolerance the map's reference line is checked to (tests/core/test_route_reference_xml.py)
REFIT_MIN_KINK = 1e-4
#: largest |dr/ds - 1| of a rebuilt piece [1]: the map's s and the rebuilt line's arc length may disagree by
#: this share per piece (a gap along the road, 18 cm on a 1 m record, is 0.18); beyond it the s of the map's
#: profiles would no longer be where the map puts them.
REFIT_SPEED_TOL = 0.25
#: [m] longest blend of :func:`bridge`: the length along the road after the joint (or the whole road, if shorter)
#: over which a road joint's mismatch is blended out. A heading turn ``dh`` spread over ``B`` bends the line by up
#: to ``3.9 dh / B`` (the quintic blend's peak) and moves it off the road as drawn by up to ``0.2 dh B``; a position
#: offset ``d`` adds ``5.8 d / B^2`` and ``d``. At the 0.015 rad typical of LGSVL joints 25 m adds 0.0023 1/m and
#: 0.08 m.
BRIDGE_LENGTH = 25.0
#: [m] shortest blend: a larger turn is blended over ``B = 0.2 m / (0.2 dh)`` (half of REFIT_TOL off the road as
#: drawn), down to this: at BRIDGE_MAX_TURN 0.2 rad over 10 m, 0.078 1/m (a 13 m radius, a junction turn's) and 0.4 m
BRIDGE_MIN_LENGTH = 10.0
#: knots per blend length inside the blend and _BRIDGE_SETTLE after it: a cubic spline follows the quintic
#: displacement to ``5/384 h^4 max|f''''|`` with ``max|f''''| ~ 200 dh / B^3`` (``h = B / 40``: 2e-8 dh B, 3e-9 m at
#: 0.15 rad over 10 m), and its error where the blend ends (the quintic's third derivative jumps) decays by
#: 2 - sqrt(3) = 0.27 a knot
_BRIDGE_KNOTS = 40
_BRIDGE_SETTLE = 10.0  # [m]
#: [m] largest gap or overlap ALONG the road between two roads of a route that a bridge fills (across the road:
#: REFIT_MAX_GAP): LGSVL maps leave up to 0.65 m. Filled over at least BRIDGE_MIN_LENGTH, it stretches or squeezes
#: the road's s by at most 10 % there (REFIT_SPEED_TOL 0.25); the surface beside the lane does not move.
BRIDGE_MAX_ALONG = 1.0
#: [rad] largest heading turn between two roads of a route that :func:`bridge` blends out: public maps leave up to
#: 0.13 rad between a junction's connecting roads (CommonRoad's cr2odr), 0.024 rad (LGSVL) elsewhere. Beyond it
#: the roads do not continue each other.
BRIDGE_MAX_TURN = 0.2
#: [m] a joint within this gap and HDG_TOL is one where the records are meant to meet tangentially (CARLA's
#: 1-2 mm): the rebuilt line is C1 there, keeping each record's own curvature, rather than C2 across it
_SMOOTH_GAP = 0.01
#: [m] smoothing length of a run of kinked records (:mod:`.smoothing_spline`): the knots move to the clamped
#: smoothing spline's values. A spline through the knots themselves overshoots where a polyline's curve meets a
#: straight: on LGSVL's cubetown (chords of 4-5 m turning 0.25 rad, curvature 0.056 1/m) it bent the line by
#: 0.129 1/m at the last vertex, which the planner would brake for and which folded the lane's inner edge; at 2 m,
#: 0.070 1/m. The smoothing scales a bend of radius R by 1 / (1 + (2 m / R)^4) (0.2 % on 10 m: a circle stays a
#: circle) and spreads a curvature step over about 4 m. It moves a polyline's vertices: on cubetown by 0.03 m
#: inside a curve, 0.09 m where the curve meets a straight, 0.16 m at a junction's 0.6 rad corner (the deviation
#: check against REFIT_TOL applies); 3 m cut cubetown's junction corners beyond REFIT_TOL.
REFIT_SMOOTH_LENGTH = 2.0
#: [1] smoothing length per record length (the median of a run's records, the scale the map is drawn at): a run of
#: short records is smoothed over half of one, so that a tight curve drawn with them keeps its curvature. cr2odr
#: and LGSVL draw junction turns of 2.4-3 m radius with 0.9-1 m records: smoothed over 2 m such a turn bent only
#: 0.78 / R (a speed limit 13 % too high) and passed 0.56 m from the records (USA_Lanker road 44); over half a
#: record, 1.06 / R. On LGSVL's 4-5 m chords the smoothing length is REFIT_SMOOTH_LENGTH.
_SMOOTH_PER_RECORD = 0.5
#: [m] closest knots in a run of kinked records: a record shorter than this (cr2odr ends roads with records of
#: 0.2 m) gives no knot of its own, so that its kink is spread over at least this length (over 0.2 m a 0.035 rad
#: kink bent the line by 2.1 1/m)
_MIN_KNOT_STEP = 0.5
#: [m] sampling step of the deviation check along each record
_CHECK_STEP = 1.0


@dataclass(frozen=True)
class Joint:
    """Where record ``index`` meets the one before it, each evaluated from its own start."""

    index: int  #: the later record's index in the items
    gap: float  #: [m] distance from the previous record's end to this record's x, y
    kink: float  #: [rad] this record's hdg minus the previous record's end heading, wrapped to (-pi, pi]


@dataclass(frozen=True)
class Refit:
    """A rebuilt plan view: ``items`` (paramPoly3 records, in the importer's item format) and what was done."""

    items: list[dict]
    joints: tuple[Joint, ...]  #: the joints beyond POS_TOL / REFIT_MIN_KINK (all, where only the chain drifted)
    deviation: float  #: [m] largest distance from a record, as drawn, to the rebuilt line at the same s
    speed_error: float  #: largest |dr/ds - 1| over the pieces [1]

    def note(self, where: str) -> str:
        """One sentence for the importer's notes, ``where`` naming the plan view (``road 7 / planView``)."""
        worst_gap = max(j.gap for j in self.joints)
        worst_kink = max(abs(j.kink) for j in self.joints)
        return (
            f'{where}: {len(self.joints)} record joints do not meet (up to {worst_gap:.3g} m apart and '
            f'{worst_kink:.3g} rad kinked): the reference line is rebuilt as a spline through them in '
            f'{len(self.items)} paramPoly3 records, at most {self.deviation:.3g} m from the records as drawn '
            f'(|ds| scale within {self.speed_error:.2g})'
        )


def own_elements(items: Sequence[dict], names: Sequence[str]) -> list:
    """Each record as a one-element plan view from its own x, y, hdg (validated: errors name the record)."""
    return [parse_plan_view([dict(it, s=0.0)], names=[name])[0] for it, name in zip(items, names, strict=True)]


def joints(items: Sequence[dict], own: Sequence) -> list[Joint]:
    """The joint of every record after the first with the one before it (``own``: the records evaluated on
    their own, :func:`own_elements`)."""
    out = []
    for k in range(1, len(items)):
        x, y, h = own[k - 1].end_pose()
        it = items[k]
        out.append(Joint(k, math.hypot(it['x'] - x, it['y'] - y), wrap_angle(it['hdg'] - h)))
    return out


def _off(j: Joint) -> bool:
    """The joint is beyond POS_TOL or REFIT_MIN_KINK: the records do not join."""
    return j.gap > POS_TOL or abs(j.kink) > REFIT_MIN_KINK


def is_broken(found: Sequence[Joint]) -> bool:
    """True when a record starts more than POS_TOL or REFIT_MIN_KINK off the end of the record before it."""
    return any(_off(j) for j in found)


def _starts(items: Sequence[dict]) -> np.ndarray:
    """(n + 1,) s of each record's start and of the last one's end: the running sum of the lengths."""
    return np.concatenate([[0.0], np.cumsum([it['length'] for it in items])])


def beyond_limits(found: Sequence[Joint]) -> Joint | None:
    """The first joint that :func:`refit` does not smooth (beyond REFIT_MAX_GAP or REFIT_MAX_KINK), if any."""
    return next((j for j in found if not (j.gap <= REFIT_MAX_GAP and abs(j.kink) <= REFIT_MAX_KINK)), None)


def limit_error(joint: Joint, items: Sequence[dict], names: Sequence[str]) -> str:
    """The error for a joint beyond the rebuild limits, naming the XML record and its field."""
    name, it = names[joint.index], items[joint.index]
    if abs(joint.kink) > REFIT_MAX_KINK or not math.isfinite(joint.kink):
        what = f'{name}.hdg: discontinuous plan view: {it["hdg"]} turns by {joint.kink:.4g} rad from the end'
    else:
        what = f'{name}.x, y: discontinuous plan view: the record starts {joint.gap:.4g} m from the end'
    return (
        f'{what} of the previous record, beyond what a rebuilt plan view smooths ({REFIT_MAX_KINK:.4g} rad, '
        f"{REFIT_MAX_GAP:g} m): a road drawn wrongly, not a converter's rounding"
    )


def refit(items: Sequence[dict], names: Sequence[str], where: str, own: Sequence | None = None) -> Refit:
    """The plan view ``items`` (the importer's records, lengths >= MIN_ELEMENT_LENGTH) rebuilt as a spline
    (module docstring). ``names`` name each record in errors; ``where`` names the plan view; ``own``: the
    records' :func:`own_elements`, if already built.

    Raises:
        RoadError: a record's ``s`` is not the sum of the lengths before it, or the rebuilt line is more than
            REFIT_TOL from a record or its s scale off by more than REFIT_SPEED_TOL.
    """
    own = own_elements(items, names) if own is None else own
    starts = _starts(items)
    for it, s0, name in zip(items, starts[:-1], names, strict=True):
        if 's' in it and abs(it['s'] - s0) > POS_TOL:
            raise RoadError(f'{name}.s: discontinuous plan view: {it["s"]} != end of previous element {s0:.6f}')
    points, tangents = _joint_frames(own, items)
    found = joints(items, own)
    spline = _record_splines(own, starts, points, tangents, groups=_runs(found))
    deviation = _deviation(spline, own, starts)
    if not deviation <= REFIT_TOL:
        raise RoadError(
            f'{where}: the records do not join and a spline through them passes {deviation:.3g} m from a record '
            f'(limit {REFIT_TOL:g} m): the plan view is drawn too coarsely to rebuild'
        )
    speed = _speed_error(spline)
    if not speed <= REFIT_SPEED_TOL:
        raise RoadError(
            f"{where}: the records do not join and the map's s differs from the length of the line through them "
            f'by {speed:.3g} of a record (limit {REFIT_SPEED_TOL:g}): the records do not follow their s'
        )
    # the joints beyond the tolerances; all of them where only the chain drifted (each joint within them)
    broken = tuple(j for j in found if _off(j)) or tuple(found)
    return Refit(_items(spline), broken, deviation, speed)


def _unit(h: float) -> np.ndarray:
    return np.array([math.cos(h), math.sin(h)])


def _joint_frames(own: Sequence, items: Sequence[dict]) -> tuple[np.ndarray, np.ndarray]:
    """Points (n + 1, 2) and unit tangents (n + 1, 2) where the rebuilt line meets each record boundary: the first
    record's start, at each joint the midpoint of the previous record's end and this record's start and the mean of
    their headings, the last record's end (``n`` records, each evaluated from its own start)."""
    points = [np.array([items[0]['x'], items[0]['y']])]
    tangents = [_unit(items[0]['hdg'])]
    for k in range(1, len(items)):
        x, y, h = own[k - 1].end_pose()
        it = items[k]
        points.append(np.array([0.5 * (x + it['x']), 0.5 * (y + it['y'])]))
        tangents.append(_unit(h + 0.5 * wrap_angle(it['hdg'] - h)))
    x, y, h = own[-1].end_pose()
    points.append(np.array([x, y]))
    tangents.append(_unit(h))
    return np.array(points), np.array(tangents)


def _inside(e, more: np.ndarray | None = None, follow: bool = True) -> np.ndarray:
    """Local stations (0, length) of the knots inside record ``e`` (module docstring), with ``more`` added; closer
    on a curved record when ``follow`` (a record on its own: knots REFIT_SPACING apart would miss its heading by
    up to (h kappa)^3 / 24), at most REFIT_SPACING apart otherwise (a run of kinked records: dense knots would
    squeeze a kink's bend into one short knot step)."""
    spacing = REFIT_SPACING
    kappa = e.max_abs_curvature
    if follow and kappa > 0.0:
        spacing = min(spacing, (24.0 * REFIT_HEADING_FIT) ** (1.0 / 3.0) / kappa)
    n = max(1, math.ceil(e.length / spacing))
    u = e.length * np.arange(1, n) / n
    if more is not None and more.size:
        u = np.union1d(u, more)
        keep = np.diff(np.concatenate([[0.0], u])) > 1e-6 * max(e.length, 1.0)  # no knot twice, none at 0
        u = u[keep & (u < e.length * (1.0 - 1e-9))]
    return u


def _record_splines(own: Sequence, starts: np.ndarray, points, tangents, shift=None, more=None, groups=None):
    """Clamped cubic splines over runs of records, joined into one ``scipy.interpolate.PPoly`` over the road's s.

    ``groups``: (first, last) record index of each run (default: each record alone). A run's spline goes through
    the boundary ``points`` of its records (clamped to ``tangents`` at the run's two ends only) and through knots
    on each record itself (:func:`_inside`, moved by ``shift(s)`` (m, 2) if given; ``more(k)``: extra local
    stations of record k). So the line is C1 from run to run (a record's own curvature step, line to arc, stays a
    step) and C2 inside a run (a kink between its records is spread over the knots either side).
    """
    from scipy.interpolate import CubicSpline, PPoly  # ~0.3 s to import: only when rebuilding

    coeffs, breaks = [], [0.0]
    for first, last in groups if groups is not None else [(k, k) for k in range(len(own))]:
        s, xy = [starts[first]], [points[first]]
        for k in range(first, last + 1):
            e = own[k]
            u = _inside(e, None if more is None else more(k), follow=first == last)
            if u.size:
                pv = PlanView([e]).evaluate(u)
                inner = np.stack([pv.x, pv.y], axis=1)
                s.extend((starts[k] + u).tolist())
                xy.extend(inner + (0.0 if shift is None else shift(starts[k] + u)))
            s.append(starts[k + 1])
            xy.append(points[k + 1])
        s_run, xy_run = np.array(s), np.array(xy)
        if last > first:  # a kinked run: no knot closer than _MIN_KNOT_STEP to the one before or to the run's end
            keep = np.zeros(len(s_run), dtype=bool)
            keep[0] = keep[-1] = True
            prev = s_run[0]
            for i in range(1, len(s_run) - 1):
                if s_run[i] - prev >= _MIN_KNOT_STEP and s_run[-1] - s_run[i] >= _MIN_KNOT_STEP:
                    keep[i], prev = True, s_run[i]
            s_run, xy_run = s_run[keep], xy_run[keep]
            chord = float(np.median([own[k].length for k in range(first, last + 1)]))
            length = min(REFIT_SMOOTH_LENGTH, _SMOOTH_PER_RECORD * chord)
            xy_run = clamped_smoothing(s_run, xy_run, tangents[first], tangents[last + 1], length)
        run = CubicSpline(s_run, xy_run, bc_type=((1, tangents[first]), (1, tangents[last + 1])))
        coeffs.append(run.c)
        breaks.extend(s_run[1:].tolist())
    return PPoly(np.concatenate(coeffs, axis=1), np.array(breaks))


def _runs(found: Sequence[Joint]) -> list[tuple[int, int]]:
    """(first, last) record of each run of records joined by kinks (module docstring): a new run starts at every
    joint within HDG_TOL and _SMOOTH_GAP, where the records are meant to meet tangentially."""
    runs, first = [], 0
    for j in found:
        if abs(j.kink) <= HDG_TOL and j.gap <= _SMOOTH_GAP:
            runs.append((first, j.index - 1))
            first = j.index
    runs.append((first, len(found)))
    return runs


def _items(spline) -> list[dict]:
    return [_piece_item(spline, i) for i in range(len(spline.x) - 1)]


@dataclass(frozen=True)
class Bridge:
    """A road's plan view with its start moved onto the previous road's end (:func:`bridge`)."""

    items: list[dict]  #: paramPoly3 records, in the importer's item format, s from 0
    length: float  #: [m] the blend length
    curvature: float  #: [1/m] the largest curvature the blend adds (|f''| of the displacement)
    deviation: float  #: [m] largest distance across the road as drawn to the bridged line at the same s


def bridge(items: Sequence[dict], where: str, offset: tuple[float, float], heading: float) -> Bridge:
    """The continuous plan view ``items`` (s from 0) with its start moved by ``offset`` (dx, dy) [m] and its start
    heading turned to ``heading`` [rad], blended back to its own geometry over ``B`` (BRIDGE_LENGTH, shorter for a
    large turn down to BRIDGE_MIN_LENGTH, at most the road's length):
    the line ``r(s) + f(s)`` with the quintic displacement ``f = D h0(s / B) + V B h1(s / B)`` (``D`` the offset,
    ``V`` the change of the unit tangent; ``h0 = 1 - 10 t^3 + 15 t^4 - 6 t^5``, ``h1 = t - 6 t^3 + 8 t^4 - 3 t^5``:
    value, slope and bend match the road's at ``s = B``, ``f'' = 0`` at both ends), rebuilt through knots as
    :func:`refit` does, record by record (``where`` names the road in errors).
    """
    names = [f'{where} / planView[{i}]' for i in range(len(items))]
    own = own_elements(items, names)
    starts = _starts(items)
    turn = abs(wrap_angle(heading - items[0]['hdg']))
    wanted = (
        BRIDGE_LENGTH if turn == 0.0 else max(BRIDGE_MIN_LENGTH, min(BRIDGE_LENGTH, 0.5 * REFIT_TOL / (0.2 * turn)))
    )
    blend = min(wanted, float(starts[-1]))
    dense = min(blend + _BRIDGE_SETTLE, float(starts[-1]))
    spacing = blend / _BRIDGE_KNOTS
    extra = np.linspace(0.0, dense, max(2, math.ceil(dense / spacing) + 1))[1:-1]
    h_start = items[0]['hdg']
    d = np.array(offset, dtype=float)
    v = _unit(heading) - _unit(h_start)

    def displacement(s: np.ndarray, order: int = 0) -> np.ndarray:
        t = np.clip(s / blend, 0.0, 1.0)[:, None]
        if order == 0:
            h0, h1 = 1 - t**3 * (10 - 15 * t + 6 * t**2), t - t**3 * (6 - 8 * t + 3 * t**2)
            return d * h0 + v * blend * h1
        if order == 1:
            h0, h1 = -(t**2) * (30 - 60 * t + 30 * t**2), 1 - t**2 * (18 - 32 * t + 15 * t**2)
            return (d * h0 / blend + v * h1) * (t < 1.0)
        h0, h1 = -t * (60 - 180 * t + 120 * t**2), -t * (36 - 96 * t + 60 * t**2)  # d2/dt2
        return (d * h0 + v * blend * h1) / blend**2

    points, tangents = _joint_frames(own, items)  # the road is continuous: its own boundary points and tangents
    points = points + displacement(starts)
    tangents = tangents + displacement(starts, 1)

    def more(k: int) -> np.ndarray:
        local = extra - starts[k]
        return local[(local > 0.0) & (local < own[k].length)]

    spline = _record_splines(own, starts, points, tangents, displacement, more)
    grid = np.linspace(0.0, blend, 201)
    bend = float(np.max(np.hypot(*displacement(grid, 2).T)))
    deviation = _deviation(spline, own, starts, across=True)
    if not deviation <= REFIT_TOL:
        raise RoadError(
            f'{where}: bridged onto the road before it, it would pass {deviation:.3g} m beside the road as drawn '
            f'(limit {REFIT_TOL:g} m)'
        )
    speed = _speed_error(spline)
    if not speed <= REFIT_SPEED_TOL:  # a start moved along the road by up to BRIDGE_MAX_ALONG over >= 10 m: < 0.1
        raise RoadError(f'{where}: bridged onto the road before it, its s would stretch by {speed:.3g}')
    return Bridge(_items(spline), blend, bend, deviation)


def _piece_item(spline, i: int) -> dict:
    """Spline piece ``i`` as a paramPoly3 record (pRange arcLength: p = s - s_i) in its start's frame."""
    s0, s1 = float(spline.x[i]), float(spline.x[i + 1])
    c3, c2, c1, c0 = (spline.c[j, i, :] for j in range(4))  # highest power first
    hdg = math.atan2(c1[1], c1[0])
    ch, sh = math.cos(hdg), math.sin(hdg)

    def local(v: np.ndarray) -> tuple[float, float]:
        return float(ch * v[0] + sh * v[1]), float(-sh * v[0] + ch * v[1])

    (bu, bv), (cu, cv), (du, dv) = local(c1), local(c2), local(c3)
    return {
        'type': 'paramPoly3', 's': s0, 'x': float(c0[0]), 'y': float(c0[1]), 'hdg': hdg, 'length': s1 - s0,
        'aU': 0.0, 'bU': bu, 'cU': cu, 'dU': du, 'aV': 0.0, 'bV': bv, 'cV': cv, 'dV': dv, 'pRange': 'arcLength',
    }  # fmt: skip


def _deviation(spline, own: Sequence, starts: np.ndarray, across: bool = False) -> float:
    """Largest distance [m] from each record (sampled every _CHECK_STEP from its own start) to the spline at the
    same s; ``across``: only its part across the record (normal to its heading), for a bridge whose start moved
    along the road as well."""
    worst = 0.0
    for e, s0 in zip(own, starts[:-1], strict=True):
        u = np.linspace(0.0, e.length, max(2, math.ceil(e.length / _CHECK_STEP) + 1))
        pv = PlanView([e]).evaluate(u)
        fit = spline(s0 + u)
        dx, dy = fit[:, 0] - pv.x, fit[:, 1] - pv.y
        off = np.abs(-np.sin(pv.heading) * dx + np.cos(pv.heading) * dy) if across else np.hypot(dx, dy)
        worst = max(worst, float(np.max(off)))
    return worst


def _speed_error(spline) -> float:
    """Largest |arc length / length - 1| over the spline's pieces (each piece's plan-view speed minus 1), the arc
    length by 8-node Gauss-Legendre quadrature of |r'| per piece (a cubic's |r'| is smooth: exact to ~1e-9)."""
    nodes, weights = np.polynomial.legendre.leggauss(8)
    lo, hi = spline.x[:-1], spline.x[1:]
    half = 0.5 * (hi - lo)
    s = (0.5 * (hi + lo))[:, None] + half[:, None] * nodes[None, :]
    d = spline(s, 1)  # (pieces, nodes, 2)
    arc = half * (np.hypot(d[..., 0], d[..., 1]) @ weights)
    return float(np.max(np.abs(arc / (hi - lo) - 1.0)))
