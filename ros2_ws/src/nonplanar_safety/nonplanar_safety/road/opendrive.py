"""ASAM OpenDRIVE (.xodr) import: one road, or a chain of roads along a route, as a :class:`~.road.Road`.

Routes: :func:`load_xodr` takes road ids (each road along its s, the lane carried by the lane successor links; a
route through a junction's connecting road is followed on the map's lane graph instead, which gives each road's
direction and entry lane: :func:`~.lane_graph.route_steps`); :func:`load_xodr_route` takes
:class:`~.route.RouteStep` s (road id, direction, entry lane), which follows a lane
across junctions (a connecting road laterally offset from the road before it gets a constant
``reference_shift``, the lane id changes) and drives roads against s (reverse traversal). The construction and
its tolerances: ``docs/conventions.md`` (Mapping from OpenDRIVE).

Sign conventions: ``docs/conventions.md`` (OpenDRIVE semantics throughout:
``s`` along the reference line, ``t`` = ``y`` positive left, superelevation positive = left edge up).

The importer translates the XML (standard-library :mod:`xml.etree.ElementTree`) into the road definition
mapping of :meth:`Road.from_mapping <nonplanar_safety.road.road.Road.from_mapping>` (the YAML format), so
every validation of the road library applies; :func:`xodr_definition` returns that mapping.

What is imported, per road of the route (all s shifted by the length of the roads before it):

* ``planView/geometry`` with ``line``, ``arc``, ``spiral``, ``poly3``, ``paramPoly3`` (the polynomial
  ones: see :mod:`~nonplanar_safety.road.planview` for what s means there); each record starts where the one
  before it ends, or, where records do not join (a gap above POS_TOL, a heading step above 1e-4 rad), the road's
  plan view is rebuilt as a spline through them (:mod:`~.plan_refit`), and a record shorter than
  :data:`~.road_yaml.MIN_ELEMENT_LENGTH` is merged into its neighbour (both noted in
  :attr:`Road.warnings <nonplanar_safety.road.road.Road.warnings>`);
* ``elevationProfile/elevation`` and ``lateralProfile/superelevation`` (cubic records, 1:1; a road of a
  route without records contributes a zero record at its start);
* ``lateralProfile/shape``: only a shape that is constant along s (all records at ONE s, the road start;
  the same records on every road of a route), which is what road.py's shape model h(y) allows;
* ``lanes``: ``laneOffset`` records and the ``width`` records of the lanes between the centre lane and
  the chosen lane. The lane centre ``y_c(s) = offset(s) + sign(lane) (sum of the inner lane widths +
  width(lane) / 2)`` and the lane width become the piecewise cubic ``lane_center_profile`` /
  ``lane_width_profile`` of the road (re-expanded exactly at every record start): y keeps its meaning,
  the lateral coordinate of the REFERENCE line, and :meth:`Road.lane_center_y` returns ``y_c(s)``.
  The lane id is followed across lane sections by the lane ``link/successor`` (against s: ``predecessor``;
  same id if no link), across roads by the successor link (:func:`load_xodr`) or the next step's lane
  (:func:`load_xodr_route`). The lateral extent of the surface, unless ``half_width`` is given (then
  ``[-half_width, half_width]``): the followed lane bounds it, ``[min (y_c - w / 2), max (y_c + w / 2)]`` over
  the route (route y) widened on each side by :data:`LANE_EXCURSION_FRACTION` of the lane's largest width, but
  not beyond the outermost lane border on that side (and never narrower than the lane): ``y_min`` / ``y_max`` of
  the definition, ``half_width`` their larger magnitude. So a lane on the outside of a tight turn is not refused
  for the inside of the road, where the surface would fold.
  A followed lane may open from or close to zero width (:data:`~.road_yaml.LANE_WIDTH_TOL`), and its centre or
  width may step by up to :data:`~.lane_steps.LANE_STEP_TOL` (at a lane-section boundary, a width / laneOffset
  record that does not continue the one before, or a route joint; smoothed out as :mod:`.lane_steps` says, where
  the road leaves room for it), and where one road joins the next the height of its centre may step by up to
  ``HEIGHT_STEP.tol`` (blended out in the elevation profile, :func:`_height_step`): accepted, and noted in
  :attr:`Road.warnings <nonplanar_safety.road.road.Road.warnings>`. A corner of the followed lane's centre (a
  record starting at an angle to the one before) is rounded (:func:`_round_corners`). At a merge or a split the
  followed lane changes lanes inside the section, before the lane that closes ends or after the lane that opens
  begins (:func:`_lane_changes`, :class:`~.lane_steps.LaneChange`; noted). A larger step is refused naming the lane
  section (a merge or a split without a linked neighbour named as such), as is a lane that ends inside its road.

Not supported (a :class:`RoadError` naming the element, e.g.
``road 7 / lateralProfile / shape[3]: ...``): a junction id as the chosen road; a road of a route whose
followed lane does not continue the previous road's (the error names both roads and lanes, the gap, and
which road to drive the other way when that is what fits); geometry types other than the five above; lane
``border`` records; ``singleSide`` lane sections; ``lateralProfile/crossfall`` (OpenDRIVE 1.4);
``lateralProfile/crossSectionSurface`` (1.8); shapes varying along s; ``surface/CRG``; a nonzero
``header/offset``.

Bad input: unreadable file (not a regular file, larger than :data:`~.bounds.MAX_XODR_BYTES`: refused before it
is read), malformed XML (line and column given), missing or non-numeric attributes, unknown road / lane ids, a
route longer than :data:`~.bounds.MAX_ROAD_LENGTH`, a lane section beyond its road's end, more than
:data:`MAX_LANES_PER_SECTION` lanes in a section, and every limit of :mod:`~.bounds` checked by the road
library: :class:`RoadError` naming the file and the element.
"""

from __future__ import annotations

import bisect
import math
import re
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from .bounds import MAX_HALF_WIDTH, MAX_ROAD_LENGTH, MAX_XODR_BYTES, read_bounded, shown_path
from .errors import RoadError
from .friction import MAX_MU, MIN_MU
from .lane_steps import (
    CORNER_MIN_TURN,
    HEIGHT_STEP,
    LANE_CHANGE,
    LANE_STEP,
    StepBlend,
    blend_length,
    corner_blend,
    lane_change,
    step_blend,
)
from .plan_refit import (
    BRIDGE_MAX_ALONG,
    BRIDGE_MAX_TURN,
    REFIT_MAX_GAP,
    REFIT_MIN_KINK,
    beyond_limits,
    bridge,
    is_broken,
    joints,
    limit_error,
    own_elements,
    refit,
)
from .planview import PlanView, poly3_parameter_scale, wrap_angle
from .road import Road
from .road_yaml import (
    FOLD_LIMIT,
    HDG_TOL,
    JOINT_POS_TOL,
    LANE_WIDTH_TOL,
    MIN_ELEMENT_LENGTH,
    POS_TOL,
    parse_plan_view,
)
from .route import RouteStep
from .xodr_attrs import lane_id_attr, number_attr, parse_xml

__all__ = [
    'XodrSource',
    'load_xodr',
    'load_xodr_route',
    'xodr_definition',
    'xodr_route_definition',
    'xodr_road_ids',
    'parse_route',
    'parse_lane_id',
    'XODR_PARAMS',
]

#: Parameters accepted by :func:`~nonplanar_safety.road.loading.load_road` for an .xodr file.
XODR_PARAMS = ('road_id', 'lane', 'half_width')

_GEOMETRY_ATTRS = {
    'line': (),
    'arc': ('curvature',),
    'spiral': ('curvStart', 'curvEnd'),
    'poly3': ('a', 'b', 'c', 'd'),
    'paramPoly3': ('aU', 'bU', 'cU', 'dU', 'aV', 'bV', 'cV', 'dV'),
}
_LANE_TOL = 1e-3  # [m] continuity of the lane centre / width at lane section and road boundaries
#: [m] how far apart two roads of a route may start and end (their reference lines, or the followed lane's centres
#: where the connecting road is offset sideways) for the route to continue: CARLA towns leave 1.1-1.8 mm between
#: roads (24 of the 26 joint gaps of 500 routes through 11 towns; the other two are 21 mm map defects). Each road of
#: a route starts where the map puts it (a reference-shift joint: no drift along the route), and road_yaml checks the
#: surface continuous across every joint to this plus HDG_TOL x its width (road_yaml.JOINT_POS_TOL), so a gap this
#: small is accepted (noted above POS_TOL) and a larger one refused naming both roads.
JOINT_GAP_TOL = JOINT_POS_TOL
#: [m] a step of the followed lane's centre or width below this is rounding, kept as is (the road library's profile
#: continuity tolerance is 1e-4 m); above it it is blended out (:mod:`.lane_steps`, noted above _LANE_TOL)
_STEP_ROUNDING = 1e-6
#: Share of the followed lane's largest width added to its reach for the default ``half_width``: the surface
#: (the localizer's |y| limit, road_map_node's lane check) covers the vehicle's centre up to half a lane outside
#: its lane (to the neighbouring lane's centre), e.g. while it drifts or changes lanes, and no more, so that a
#: tight junction turn is not refused for lanes (sidewalks, the other direction) the vehicle does not drive on.
LANE_EXCURSION_FRACTION = 0.5
_HALF_WIDTH_PROBE_PER_M = 8  # probes per metre for the default half_width (road_yaml checks the lane at 4 per metre)
#: [m] added to the lane's sampled reach: the composed road's s_end (a sum of element lengths in another order)
#: may differ by rounding, which moves road_yaml's probes by ~1e-12 m
_HALF_WIDTH_ROUNDING = 1e-6
#: Most lanes in one lane section (public maps: 12). Bounds the work per section, which is lanes x samples.
MAX_LANES_PER_SECTION = 200


# --------------------------------------------------------------------------------------------------
# small helpers
# --------------------------------------------------------------------------------------------------
def _cubic(el: ET.Element, where: str) -> tuple[float, float, float, float]:
    return tuple(number_attr(el, k, where, 0.0 if k != 'a' else None) for k in 'abcd')  # type: ignore[return-value]


def _shift(coeffs, e: float) -> np.ndarray:
    """Coefficients of ``f(w + e)`` in powers of ``w`` for ``f(u) = a + b u + c u^2 + d u^3``."""
    a, b, c, d = coeffs
    return np.array([a + e * (b + e * (c + e * d)), b + e * (2.0 * c + 3.0 * d * e), c + 3.0 * d * e, d])


def parse_route(road_id: Any) -> list[str]:
    """Road ids of a route: ``'1'``, ``1``, ``1.0``, ``'1,2,3'`` or a sequence of ids -> list of strings."""
    if road_id is None:
        return []
    if isinstance(road_id, str):
        items: list[Any] = [p.strip() for p in road_id.split(',')]
    elif isinstance(road_id, Sequence):
        items = list(road_id)
    else:
        items = [road_id]
    out = []
    for item in items:
        if isinstance(item, bool):
            raise RoadError(f'road_id: expected a road id, got {item!r}')
        if isinstance(item, float) and item.is_integer():
            item = int(item)
        text = str(item).strip()
        if not text:
            raise RoadError(f'road_id: empty road id in {road_id!r}')
        out.append(text)
    return out


def parse_lane_id(lane: Any) -> int | None:
    """Lane id (nonzero integer; ``'-1'``, ``-1``, ``-1.0`` accepted) or None."""
    if lane is None:
        return None
    try:
        if isinstance(lane, bool):
            raise ValueError
        f = float(lane)
    except (TypeError, ValueError):
        raise RoadError(f'lane: expected a nonzero integer lane id, got {lane!r}') from None
    if not f.is_integer() or f == 0.0:
        raise RoadError(
            f'lane: expected a nonzero integer lane id (negative = right of the reference line), got {lane!r}'
        )
    return int(f)


def _parse_file(path: Path) -> ET.Element:
    data = read_bounded(path, MAX_XODR_BYTES, 'OpenDRIVE file')
    root = parse_xml(data, shown_path(path))
    for el in root.iter():  # OpenDRIVE 1.8 files may declare a default XML namespace: match local names
        if isinstance(el.tag, str) and el.tag.startswith('{'):
            el.tag = el.tag.split('}', 1)[1]
    if root.tag != 'OpenDRIVE':
        raise RoadError(f'{shown_path(path)}: not an OpenDRIVE file (root element <{root.tag[:80]}>)')
    offset = root.find('header/offset')
    if offset is not None:
        for key in ('x', 'y', 'z', 'hdg'):
            if number_attr(offset, key, 'header / offset', 0.0) != 0.0:
                raise RoadError(f'header / offset.{key}: a nonzero header offset is not supported')
    return root


def xodr_road_ids(path: str | Path) -> list[str]:
    """Ids of all ``<road>`` elements of an .xodr file, in file order."""
    p = Path(path)
    return [r.get('id', '') for r in _parse_file(p).findall('road')]


# --------------------------------------------------------------------------------------------------
# one road -> pieces of the definition
# --------------------------------------------------------------------------------------------------
def _plan_items(road: ET.Element, rw: str, s_shift: float) -> list[dict]:
    geoms = road.findall('planView/geometry')
    if not geoms:
        raise RoadError(f'{rw} / planView: no <geometry> element')
    items = []
    for i, g in enumerate(geoms):
        where = f'{rw} / planView / geometry[{i}]'
        kids = list(g)
        if len(kids) != 1:
            raise RoadError(f'{where}: expected exactly one geometry type child, got {len(kids)}')
        kind = kids[0].tag
        if kind not in _GEOMETRY_ATTRS:
            raise RoadError(f'{where}: <{kind}> geometry is not supported (supported: {", ".join(_GEOMETRY_ATTRS)})')
        item: dict[str, Any] = {'type': kind}
        for key in ('s', 'x', 'y', 'hdg', 'length'):
            item[key] = number_attr(g, key, where)
        item['s'] += s_shift
        for key in _GEOMETRY_ATTRS[kind]:
            item[key] = number_attr(kids[0], key, f'{where} / {kind}', 0.0 if kind in ('poly3', 'paramPoly3') else None)
        if kind == 'paramPoly3':
            item['pRange'] = kids[0].get('pRange', 'normalized')
        items.append(item)
    return items


def _profile_records(parent: ET.Element | None, tag: str, rw: str, s_shift: float, length: float) -> list[dict]:
    if parent is None:
        return []
    out = []
    for i, el in enumerate(parent.findall(tag)):
        where = f'{rw} / {parent.tag} / {tag}[{i}]'
        s = number_attr(el, 's', where)
        if s >= length - 1e-9 and i > 0:
            continue  # a record at the very end of the road has no extent
        a, b, c, d = _cubic(el, where)
        out.append({'s': s + s_shift, 'a': a, 'b': b, 'c': c, 'd': d})
    return out


def _lateral(road: ET.Element, rw: str) -> tuple[ET.Element | None, list[dict]]:
    """(lateralProfile element, shape records as road.py ``t`` records) with the unsupported parts refused."""
    lat = road.find('lateralProfile')
    if lat is None:
        return None, []
    for tag in ('crossfall', 'crossSectionSurface'):
        bad = lat.find(tag)
        if bad is not None:
            raise RoadError(
                f'{rw} / lateralProfile / {tag}[0]: <{tag}> is not supported '
                '(only superelevation and a shape constant along s)'
            )
    shapes = lat.findall('shape')
    if all(_cubic(el, f'{rw} / lateralProfile / shape[{i}]') == (0.0, 0.0, 0.0, 0.0) for i, el in enumerate(shapes)):
        # every record zero (converters write one per lane section and lane border): the flat cross-section, at
        # whatever s and t they are given
        return lat, []
    recs = []
    s_values: list[float] = []
    for i, el in enumerate(shapes):
        where = f'{rw} / lateralProfile / shape[{i}]'
        s = number_attr(el, 's', where)
        if s_values and abs(s - s_values[0]) > 1e-9:
            raise RoadError(
                f'{where}: shape records at s = {s_values[0]:g} and s = {s:g}: a cross-section shape varying along s '
                'is not supported (road.py models one shape h(y) for the whole road)'
            )
        if not s_values and abs(s) > 1e-9:
            raise RoadError(f'{where}: the shape section starts at s = {s:g}, not at the road start: not supported')
        s_values.append(s)
        a, b, c, d = _cubic(el, where)
        recs.append({'t': number_attr(el, 't', where), 'a': a, 'b': b, 'c': c, 'd': d})
    recs.sort(key=lambda r: r['t'])
    return lat, recs


#: [m] Records of one profile (``laneOffset``, a lane's ``width``) whose starts are closer than this start at the same
#: station, and the later one in the file applies (the earlier ones are dropped, noted). OpenDRIVE lists records in
#: ascending s and exporters write a replaced record's s again with rounding: Scenic's Issue189 map writes road 16's
#: laneOffset[3] 1e-8 m BEFORE laneOffset[2], which it replaces (sorted by s alone, the followed lane would jump
#: 3.7 m at s = 191.4 m; read as written, the records join continuously). esmini reads the records in file order
#: and takes the last one that starts at or before s, which gives the same reading.
STATION_TIE = 1e-6


def _station_order(raw: list[tuple[float, Any, str]], notes: list[str]) -> list[tuple[float, np.ndarray]]:
    """``raw`` records (start s, coefficients, XML element name) in file order, as (s, coefficients) sorted by s, of
    records starting within :data:`STATION_TIE` of each other only the last one in the file (a note in ``notes`` for
    each one dropped)."""
    order = sorted(range(len(raw)), key=lambda i: raw[i][0])
    groups: list[list[int]] = []
    for i in order:
        if groups and raw[i][0] - raw[groups[-1][0]][0] < STATION_TIE:
            groups[-1].append(i)
        else:
            groups.append([i])
    out = []
    for group in groups:
        kept = max(group)
        for i in sorted(group):
            if i != kept:
                notes.append(
                    f'{raw[i][2]} (s = {raw[i][0]:.15g}) and {raw[kept][2]} (s = {raw[kept][0]:.15g}), later in the '
                    f'file, start {abs(raw[i][0] - raw[kept][0]):.3g} m apart: at the same station, the later applies'
                )
        out.append((raw[kept][0], np.array(raw[kept][1], float)))
    return out


class _Sections:
    """The lane sections of one road: starts, lanes by id, and the lane-offset records."""

    def __init__(self, road: ET.Element, rw: str, length: float):
        lanes = road.find('lanes')
        if lanes is None:
            raise RoadError(f'{rw} / lanes: missing <lanes>')
        self.rw = rw
        self.length = length
        #: what reading the records took (:func:`_station_order`), for the importer's notes
        self.notes: list[str] = []
        raw = []
        for i, el in enumerate(lanes.findall('laneOffset')):
            where = f'{rw} / lanes / laneOffset[{i}]'
            raw.append((number_attr(el, 's', where), _cubic(el, where), where))
        self.offsets = _station_order(raw, self.notes)
        self.sections: list[tuple[float, dict[int, ET.Element], str]] = []
        for i, sec in enumerate(lanes.findall('laneSection')):
            where = f'{rw} / lanes / laneSection[{i}]'
            s = number_attr(sec, 's', where)
            if sec.get('singleSide', 'false') == 'true':
                raise RoadError(f'{where}.singleSide: single-sided lane sections are not supported')
            if not s <= length + 1e-6:
                raise RoadError(f'{where}.s: {s:.6g} is beyond the end of the road ({length:.6g} m)')
            n_lanes = sum(len(sec.findall(f'{side}/lane')) for side in ('left', 'center', 'right'))
            if n_lanes > MAX_LANES_PER_SECTION:
                raise RoadError(f'{where}: {n_lanes} lanes, more than the limit of {MAX_LANES_PER_SECTION}')
            by_id: dict[int, ET.Element] = {}
            for side in ('left', 'center', 'right'):
                for lane in sec.findall(f'{side}/lane'):
                    lid = lane_id_attr(lane, 'id', where)
                    if lane.find('border') is not None:
                        raise RoadError(
                            f'{where} / lane[{lid}] / border[0]: <border> lane records are not supported (use <width>)'
                        )
                    by_id[lid] = lane
            if self.sections and s <= self.sections[-1][0]:
                raise RoadError(f'{where}.s: lane sections must have increasing s ({s} <= {self.sections[-1][0]})')
            self.sections.append((s, by_id, where))
        if not self.sections:
            raise RoadError(f'{rw} / lanes: no <laneSection>')
        if abs(self.sections[0][0]) > 1e-9:
            raise RoadError(f'{self.sections[0][2]}.s: the first lane section must start at s = 0')

    def section_end(self, k: int) -> float:
        return self.sections[k + 1][0] if k + 1 < len(self.sections) else self.length

    def width_records(self, k: int, lid: int) -> list[tuple[float, np.ndarray]]:
        """(road s, cubic coefficients about that s) of the width of lane ``lid`` in section ``k``."""
        s0, by_id, where = self.sections[k]
        lane = by_id[lid]
        raw = []
        for i, w in enumerate(lane.findall('width')):
            wh = f'{where} / lane[{lid}] / width[{i}]'
            raw.append((s0 + number_attr(w, 'sOffset', wh, 0.0), np.array(_cubic(w, wh)), wh))
        if not raw:
            raise RoadError(f'{where} / lane[{lid}]: no <width> record')
        notes: list[str] = []
        recs = _station_order(raw, notes)
        self.notes += [n for n in notes if n not in self.notes]
        return recs

    def friction_records(self, k: int, lid: int) -> list[tuple[float, float]]:
        """(road s, mu) of lane ``lid``'s ``<material friction>`` records in section ``k``, from the section's start
        (NaN where the lane states none: before its first record, a record without ``friction``, or one outside
        [MIN_MU, MAX_MU], which is noted), in s order (:func:`_station_order`)."""
        s0, by_id, where = self.sections[k]
        raw = []
        for i, m in enumerate(by_id[lid].findall('material')):
            wh = f'{where} / lane[{lid}] / material[{i}]'
            mu = math.nan
            if m.get('friction') is not None:
                mu = number_attr(m, 'friction', wh)
                if not MIN_MU <= mu <= MAX_MU:
                    self.notes.append(
                        f'{wh}.friction: {mu:g} is not an adherence (outside [{MIN_MU}, {MAX_MU}]): read as unknown'
                    )
                    mu = math.nan
            raw.append((s0 + number_attr(m, 'sOffset', wh, 0.0), np.array([mu]), wh))
        notes: list[str] = []
        recs = [(s, float(v[0])) for s, v in _station_order(raw, notes)]
        self.notes += [n for n in notes if n not in self.notes]
        if not recs or recs[0][0] > s0 + STATION_TIE:
            recs.insert(0, (s0, math.nan))
        return [(max(s, s0), mu) for s, mu in recs if s < self.section_end(k)]

    def default_lane(self) -> int:
        """The driving lane next to the reference line, right side first (lane -1 on a two-way road)."""
        _, by_id, where = self.sections[0]
        driving = [lid for lid, el in by_id.items() if lid != 0 and el.get('type') == 'driving']
        if not driving:
            raise RoadError(f'{where}: no driving lane; choose one with lane=<id>')
        right = [lid for lid in driving if lid < 0]
        return max(right) if right else min(driving)

    def lane_chain(self, lid: int, reverse: bool = False) -> list[int]:
        """Lane id in each section (in s order), following the lane successor links from the first section;
        ``reverse``: ``lid`` is the lane of the LAST section, followed by the predecessor links towards s = 0."""
        out = []
        order = range(len(self.sections) - 1, -1, -1) if reverse else range(len(self.sections))
        link = 'predecessor' if reverse else 'successor'
        unlinked = ''  # the previous section's lane, when it had no link (then the id is carried)
        for n, k in enumerate(order):
            _, by_id, where = self.sections[k]
            if lid not in by_id or lid == 0:
                known = ', '.join(str(i) for i in sorted(by_id) if i != 0)
                ends = (
                    f'; {unlinked} has no link / {link}: the lane ends there (a route step follows one lane '
                    'through its whole road: choose a lane that continues)'
                    if unlinked
                    else ''
                )
                raise RoadError(f'{where}: lane {lid} not found (lanes: {known}){ends}')
            out.append(lid)
            nxt = by_id[lid].find(f'link/{link}')
            unlinked = f'{where} / lane[{lid}]' if nxt is None else ''
            if nxt is not None and n + 1 < len(self.sections):
                lid = lane_id_attr(nxt, 'id', f'{where} / lane[{lid}] / link / {link}')
        return out[::-1] if reverse else out

    def successor_lane(self, lid_last: int) -> int:
        succ = self.sections[-1][1][lid_last].find('link/successor')
        return (
            lid_last
            if succ is None
            else lane_id_attr(succ, 'id', f'{self.sections[-1][2]} / lane[{lid_last}] / link / successor')
        )


def _piecewise(pieces: list[list[tuple[float, np.ndarray]]], lo: float, hi: float) -> list[tuple[float, np.ndarray]]:
    """Sum of piecewise cubics on ``[lo, hi)``; each piece list is sorted (start, coeffs about start), a piece
    list applies from its first start (the first record also extends below it). Returns merged records."""
    starts = sorted({lo} | {st for recs in pieces for st, _ in recs if lo < st < hi})
    out = []
    for b in starts:
        total = np.zeros(4)
        for recs in pieces:
            j = max(0, max((i for i, (st, _) in enumerate(recs) if st <= b + 1e-12), default=0))
            st, co = recs[j]
            total += _shift(co, b - st)
        out.append((b, total))
    return out


def _lane_profiles(sec: _Sections, lanes: list[int], s_shift: float, notes: list[str] | None = None):
    """(centre records, width records, (min t, max t) of the lane borders (all lanes)) of one road, in route s.

    At a lane-section boundary (and inside a section: :func:`_smooth_steps`) a step of the followed lane's centre
    or width above ``_STEP_ROUNDING`` is smoothed out (:func:`~.lane_steps.step_blend`, after the boundary; a note
    appended to ``notes`` above ``_LANE_TOL``); one it does not accept is a RoadError naming the section. Where the
    followed lane closes to zero width and continues as its neighbour (a merge) or opens from zero width off the
    previous lane (a split), the followed lane changes lanes (:func:`_lane_changes`) instead.
    """
    offset = list(sec.offsets) or [(0.0, np.zeros(4))]
    center, width = [], []
    for n, span in enumerate(_lane_changes(sec, lanes, offset)):
        k, lid, lo, hi = span.section, span.lane, span.lo, span.hi
        c_pieces, w_pieces = _lane_pieces(sec, k, lid, offset)
        if span.kind == 'merge':  # leaves the lane that closes: the records so far, or at the road's start its own
            if n > 0:
                olds, at_old = [center, width], lo + s_shift
            else:
                olds, at_old = [_piecewise(ps, lo, hi) for ps in _lane_pieces(sec, k, span.other, offset)], lo
            _lane_change(sec, span, olds, (c_pieces, w_pieces), at_old, offset, notes)
        elif n > 0:
            at = np.array([lo + s_shift])
            w_old = float(_eval_records(width, at)[0])
            for what, old, pieces in (('centre', center, c_pieces), ('width', width, w_pieces)):
                jump = float(_piecewise(pieces, lo, hi)[0][1][0] - _eval_records(old, at)[0])
                if abs(jump) <= _STEP_ROUNDING:
                    continue
                w_new = float(_piecewise(w_pieces, lo, hi)[0][1][0])
                blend = step_blend(jump, lo, lo, hi)
                if not blend.acceptable:
                    raise RoadError(_step_message(sec, k, lanes, what, blend, w_old, w_new))
                pieces.append(blend.records(lo))
                if notes is not None and abs(jump) > _LANE_TOL:
                    notes.append(
                        f'{sec.sections[k][2]} / lane[{lid}]: the {what} of the followed lane steps by {jump:.4g} m '
                        f'at s = {lo:g}: {blend.note()}'
                    )
        if span.kind == 'split':  # arrives on the lane that opens: its records at the window's end
            news = [_piecewise(ps, lo, hi) for ps in _lane_pieces(sec, k, span.other, offset)]
            _lane_change(sec, span, news, (c_pieces, w_pieces), hi, offset, notes)
        where = f'{sec.sections[k][2]} / lane[{lid}]'
        c_new = [(b + s_shift, co) for b, co in _smooth_steps(_piecewise(c_pieces, lo, hi), hi, 'centre', where, notes)]
        w_new = [(b + s_shift, co) for b, co in _smooth_steps(_piecewise(w_pieces, lo, hi), hi, 'width', where, notes)]
        center += c_new
        width += w_new
    return center, width, _lane_extent(sec, offset)


def _lane_pieces(sec: _Sections, k: int, lid: int, offset: list[tuple[float, np.ndarray]]):
    """(centre pieces, width pieces) of lane ``lid`` of section ``k``, for :func:`_piecewise`: the centre is the
    lane offset plus the inner lanes' widths plus half its own (signed by side), the width its own."""
    sign = 1.0 if lid > 0 else -1.0
    inner = [sec.width_records(k, j) for j in range(int(sign), lid, int(sign))]
    own = sec.width_records(k, lid)
    half_own = [(st, 0.5 * co) for st, co in own]
    signed = [[(st, sign * co) for st, co in recs] for recs in [*inner, half_own]]
    c_pieces: list[list[tuple[float, np.ndarray]]] = [list(offset), *signed]
    w_pieces: list[list[tuple[float, np.ndarray]]] = [own]
    return c_pieces, w_pieces


def _lane_extent(sec: _Sections, offset: list[tuple[float, np.ndarray]]) -> tuple[float, float]:
    """(min t, max t) of the lane borders of every lane of every section of the road (for half_width)."""
    t_min = t_max = 0.0
    for k, (lo, by_id, _) in enumerate(sec.sections):
        hi = sec.section_end(k)
        probe = np.linspace(lo, hi, max(2, int(hi - lo) + 2))
        off = _eval_records(offset, probe)
        for side in (1, -1):
            edge = np.zeros_like(probe)
            for j in sorted((i for i in by_id if i * side > 0), key=abs):
                edge += _eval_records(sec.width_records(k, j), probe)
            t_min = min(t_min, float(np.min(off + side * edge)))
            t_max = max(t_max, float(np.max(off + side * edge)))
    return t_min, t_max


@dataclass(frozen=True)
class _LaneSpan:
    """Where the followed lane is one lane of one section: lane ``lane`` of section ``section`` on ``[lo, hi)`` (road
    s). ``kind``: '' (the lane), 'merge' (a lane change over the span from lane ``other``, which closes to zero
    width at ``hi``, to ``lane``) or 'split' (a lane change over the span from ``lane`` to lane ``other``, which
    opens from zero width at ``lo``): :func:`_lane_change`."""

    section: int
    lane: int
    lo: float
    hi: float
    kind: str = ''
    other: int = 0

    def describe(self, sec: _Sections) -> str:
        where = sec.sections[self.section][2]
        if self.kind == 'merge':
            return (
                f'{where}: lane {self.other} closes to zero width at s = {self.hi:g} (a merge): the followed lane '
                f'changes to lane {self.lane} before it'
            )
        return (
            f'{where}: lane {self.other} opens from zero width at s = {self.lo:g} beside lane {self.lane} (a split): '
            f'the followed lane changes to it after'
        )


def _width_at(sec: _Sections, k: int, lid: int, s: float) -> float:
    return float(_eval_records(sec.width_records(k, lid), np.array([s]))[0])


def _centre_at(sec: _Sections, k: int, lid: int, s: float, offset) -> float:
    return float(_eval_records(_piecewise(_lane_pieces(sec, k, lid, offset)[0], s, s + 1.0), np.array([s]))[0])


def _linked(sec: _Sections, k: int, lid: int, link: str) -> int | None:
    """The lane id of lane ``lid``'s ``link`` ('successor' / 'predecessor') in section ``k``, None without one."""
    el = sec.sections[k][1][lid].find(f'link/{link}')
    return None if el is None else lane_id_attr(el, 'id', f'{sec.sections[k][2]} / lane[{lid}] / link / {link}')


def _lane_changes(sec: _Sections, lanes: list[int], offset) -> list[_LaneSpan]:
    """The followed lane's spans (:class:`_LaneSpan`) over the road's sections: one per section, but where lane
    ``lanes[k - 1]`` closes to zero width at section ``k`` and continues as ``lanes[k]`` (a merge), section ``k - 1``
    ends with a lane change into the lane of that section that continues as ``lanes[k]`` too; where ``lanes[k]``
    opens from zero width beside the lane that continues ``lanes[k - 1]`` (a split), section ``k`` starts with a
    lane change from that lane into it. The window is :func:`~.lane_steps.blend_length` of the centres' distance
    (:data:`~.lane_steps.LANE_CHANGE`; where both lanes are widest) as far as the section allows. A step the lane
    steps' blend takes (up to :data:`~.lane_steps.LANE_STEP_TOL`) is not a lane change; nor is one where no such
    neighbour is linked, or at a section that already has one (then the step is refused as a merge or a split,
    :func:`_step_message`)."""
    spans = [[_LaneSpan(k, lid, sec.sections[k][0], sec.section_end(k))] for k, lid in enumerate(lanes)]
    for k in range(1, len(lanes)):
        lo = sec.sections[k][0]
        jump = _centre_at(sec, k, lanes[k], lo, offset) - _centre_at(sec, k - 1, lanes[k - 1], lo, offset)
        if abs(jump) <= LANE_STEP.tol:
            continue
        before, after = spans[k - 1][-1], spans[k][0]
        if _width_at(sec, k - 1, lanes[k - 1], lo) <= LANE_WIDTH_TOL and before.kind == '':
            into = _neighbours(sec, k - 1, lanes[k - 1], 'successor', lanes[k], lo)
            if len(into) == 1:
                distance = _centre_at(sec, k - 1, into[0], before.lo, offset) - _centre_at(
                    sec, k - 1, lanes[k - 1], before.lo, offset
                )
                start = max(before.lo, lo - blend_length(distance, LANE_CHANGE))
                spans[k - 1][-1:] = [
                    replace(before, hi=start),
                    _LaneSpan(k - 1, into[0], start, lo, 'merge', lanes[k - 1]),
                ]
        elif _width_at(sec, k, lanes[k], lo) <= LANE_WIDTH_TOL and after.kind == '' and len(spans[k]) == 1:
            beside = _neighbours(sec, k, lanes[k], 'predecessor', lanes[k - 1], lo)
            if len(beside) == 1:
                hi = after.hi  # the distance of the centres where the lane that opens is widest
                distance = _centre_at(sec, k, lanes[k], hi, offset) - _centre_at(sec, k, beside[0], hi, offset)
                end = min(hi, lo + blend_length(distance, LANE_CHANGE))
                spans[k] = [_LaneSpan(k, beside[0], lo, end, 'split', lanes[k]), replace(after, lo=end)]
    return [sp for section in spans for sp in section if sp.hi > sp.lo]


def _neighbours(sec: _Sections, k: int, lid: int, link: str, linked: int, s: float) -> list[int]:
    """The lanes of section ``k`` other than ``lid`` whose ``link`` is lane ``linked`` and that are wider than
    :data:`~.road_yaml.LANE_WIDTH_TOL` at ``s``."""
    return [
        j
        for j in sec.sections[k][1]
        if j not in (0, lid) and _linked(sec, k, j, link) == linked and _width_at(sec, k, j, s) > LANE_WIDTH_TOL
    ]


def _lane_change(sec: _Sections, span: _LaneSpan, others, pieces, at: float, offset, notes) -> None:
    """Add the lane change of ``span`` to its (centre, width) ``pieces`` (road s): leaving ``others`` (the old
    lane's centre and width records, evaluated at ``at``) for a merge, arriving on them (the new lane's, at the
    span's end) for a split; refused by :func:`_check_lane_change`, noted in ``notes``."""
    arriving = span.kind == 'split'
    where = np.array([at])
    changes = []
    for other, ps in zip(others, pieces, strict=True):
        own = _piecewise(ps, span.lo, span.hi)
        s_own = np.array([span.hi if arriving else span.lo])
        value, slope = _eval_records(own, s_own)[0], _eval_records(own, s_own, slope=True)[0]
        o_value, o_slope = _eval_records(other, where)[0], _eval_records(other, where, slope=True)[0]
        sign = -1.0 if arriving else 1.0  # leaving: this lane's minus the old one's; arriving: the new one's minus this
        jump, slope_jump = sign * (value - o_value), sign * (slope - o_slope)
        change = lane_change(float(jump), float(slope_jump), span.lo, span.hi, arriving)
        ps.append(change.records(span.lo))
        changes.append(change)
    _check_lane_change(sec, span, changes[0], *pieces, offset)
    if notes is not None:
        notes.append(f'{span.describe(sec)}: {changes[0].note()}')


def _smooth_steps(
    recs: list[tuple[float, np.ndarray]], hi: float, what: str, where: str, notes: list[str] | None
) -> list[tuple[float, np.ndarray]]:
    """The records of one lane section's centre or width (``recs`` on ``[recs[0] start, hi)``) with the steps at
    their record starts (a ``width`` or ``laneOffset`` record that does not continue the one before) blended out
    (:func:`~.lane_steps.step_blend`, the window reaching back before the record where the section ends too soon
    after it): above ``_LANE_TOL`` noted, one the blend does not accept a RoadError
    naming ``where`` (the lane of the section) and s."""
    lo = recs[0][0]
    i = 1
    while i < len(recs):
        (s_prev, co_prev), (s_i, co_i) = recs[i - 1], recs[i]
        jump = float(co_i[0] - _shift(co_prev, s_i - s_prev)[0])
        if abs(jump) > _STEP_ROUNDING:
            blend = step_blend(jump, s_i, lo, hi)
            if not blend.acceptable:
                raise RoadError(
                    f'{where}: the {what} of the followed lane jumps by {jump:.4g} m at s = {s_i:g} inside the lane '
                    f'section, where a width or laneOffset record starts ({blend.refusal})'
                )
            recs = _piecewise([recs, blend.records(lo)], lo, hi)
            if notes is not None and abs(jump) > _LANE_TOL:
                notes.append(
                    f'{where}: the {what} of the followed lane steps by {jump:.4g} m at s = {s_i:g} (a width or '
                    f'laneOffset record): {blend.note()}'
                )
        i = next((n for n, (st, _) in enumerate(recs) if st > s_i + 1e-12), len(recs))
    return recs


def _step_message(sec: _Sections, k: int, lanes: list[int], what: str, blend: StepBlend, w_old, w_new) -> str:
    """The RoadError text of a step ``blend`` of the followed lane's ``what`` (centre / width) at lane section
    ``k``."""
    lid, before = lanes[k], lanes[k - 1]
    prev_where = sec.sections[k - 1][2]
    head = (
        f'{sec.sections[k][2]}: the {what} of lane {lid} (lane {before} of the previous section) jumps by '
        f'{blend.jump:.4g} m at s = {blend.at:g} ({blend.refusal})'
    )
    if w_old <= LANE_WIDTH_TOL:
        return (
            f'{head}: {prev_where} / lane[{before}] closes to zero width there and continues as lane {lid} (a merge): '
            f'a route step follows one lane through its road; follow lane {lid} from the road entry instead'
        )
    if w_new <= LANE_WIDTH_TOL:
        return (
            f'{head}: lane {lid} opens from zero width there off lane {before} (a split): a route step follows one '
            f'lane through its road; follow the lane that continues lane {before} instead'
        )
    return head


def _check_lane_change(sec: _Sections, span: _LaneSpan, change: StepBlend, c_pieces, w_pieces, offset) -> None:
    """Refuse (RoadError naming the section and the lanes) a lane change (``change``, of the centre) that bends the
    lane beyond :data:`~.lane_steps.LANE_CHANGE`'s ``max_bend``, or whose lane-wide band (the changing centre
    +- half the changing width) leaves the two lanes it moves between by more than
    :data:`~.lane_steps.LANE_STEP_TOL` (sampled at 65 stations of the window): the section leaves no room for it.
    ``c_pieces`` / ``w_pieces``: the span's centre and width pieces with the change in them (road s)."""
    if not change.acceptable:
        raise RoadError(f'{span.describe(sec)}: the lane change is refused: {change.refusal}')
    probe = np.linspace(change.start, change.end, 65)
    centre = _eval_records(_piecewise(c_pieces, span.lo, span.hi), probe)
    half = 0.5 * _eval_records(_piecewise(w_pieces, span.lo, span.hi), probe)
    low, high = np.full_like(probe, np.inf), np.full_like(probe, -np.inf)
    for lid in (span.lane, span.other):
        c_lane, w_lane = (
            _eval_records(_piecewise(p, span.lo, span.hi), probe) for p in _lane_pieces(sec, span.section, lid, offset)
        )
        low, high = np.minimum(low, c_lane - 0.5 * w_lane), np.maximum(high, c_lane + 0.5 * w_lane)
    outside = np.maximum(low - (centre - half), (centre + half) - high)
    i = int(np.argmax(outside))
    if outside[i] > LANE_STEP.tol:
        raise RoadError(
            f'{span.describe(sec)}: the lane change over {change.describe()} would leave lanes {span.other} and '
            f'{span.lane} by {outside[i]:.3g} m at s = {probe[i]:.6g} (limit {LANE_STEP.tol} m): the section is too '
            'short for it'
        )


def _eval_records(recs: list[tuple[float, np.ndarray]], s: np.ndarray, slope: bool = False) -> np.ndarray:
    """The cubic records ``recs`` (start, coefficients about it) at the stations ``s`` (the record with the largest
    start <= s; the first one also before its start); ``slope``: their derivative d/ds instead."""
    starts = np.array([r[0] for r in recs])
    i = np.maximum(np.searchsorted(starts, s, side='right') - 1, 0)
    co = np.array([r[1] for r in recs])[i]
    u = s - starts[i]
    if slope:
        return co[:, 1] + u * (2.0 * co[:, 2] + 3.0 * u * co[:, 3])
    return co[:, 0] + u * (co[:, 1] + u * (co[:, 2] + u * co[:, 3]))


def _records(recs: list[tuple[float, np.ndarray]]) -> list[dict]:
    out = []
    for s, co in recs:
        out.append({'s': float(s), 'a': float(co[0]), 'b': float(co[1]), 'c': float(co[2]), 'd': float(co[3])})
    return out


# --------------------------------------------------------------------------------------------------
# public API
# --------------------------------------------------------------------------------------------------
def xodr_definition(
    path: str | Path, road_id: Any = None, lane: Any = None, half_width: float | None = None
) -> dict[str, Any]:
    """The :meth:`Road.from_mapping` definition of a road (or route) of an .xodr file (module docstring).

    Args:
        path: the .xodr file.
        road_id: road id (string; ints / integral floats accepted), a route ``'1,2,3'`` or a sequence of ids;
            None: the file's only road.
        lane: lane id (negative = right of the reference line; ``'-1'`` / -1.0 accepted) on the FIRST road of
            the route (followed by the lane links); None: the driving lane next to the reference line
            (right side first).
        half_width: |y| limit of the surface [m]; None: the followed lane's reach plus a margin (module
            docstring).

    Raises:
        RoadError: naming the file and the element, for anything unsupported or malformed.
    """
    return _xodr_definition(Path(path), road_id, lane, half_width, [])[0]


def _xodr_definition(
    p: Path, road_id: Any, lane: Any, half_width: float | None, notes: list[str]
) -> tuple[dict, list[tuple[str, bool]]]:
    """:func:`xodr_definition` and the route's (road id, reversed) pairs, appending to ``notes`` what was accepted
    within a tolerance (:attr:`Road.warnings`)."""
    root = _parse_file(p)
    try:
        return _definition(p, root, road_id, lane, half_width, notes)
    except RoadError as exc:
        raise RoadError(f'{p}: {exc}') from None


def _definition(
    p: Path, root: ET.Element, road_id: Any, lane: Any, half_width: float | None, notes: list[str]
) -> tuple[dict[str, Any], list[tuple[str, bool]]]:
    """(the definition, the route as (road id, driven against s) pairs)."""
    roads = _roads(root)
    route = parse_route(road_id)
    if not route:
        if len(roads) != 1:
            raise RoadError(f'road_id: the file has {len(roads)} roads, choose one (ids: {_ids(roads)})')
        route = list(roads)
    for rid in route:
        _check_road_id(root, roads, rid)
    if len(route) > 1 and any(roads[rid].get('junction', '-1').strip() not in ('-1', '') for rid in route):
        steps = _junction_route_steps(p, root, roads, route, parse_lane_id(lane))
        pairs = [(st.road_id, st.reverse) for st in steps]
        return _compose(p, roads, pairs, None, [st.lane_id for st in steps], half_width, notes), pairs
    pairs = [(rid, False) for rid in route]
    return _compose(p, roads, pairs, parse_lane_id(lane), None, half_width, notes), pairs


def _junction_route_steps(
    p: Path, root: ET.Element, roads: Mapping[str, ET.Element], route: list[str], lane: int | None
) -> list[RouteStep]:
    """The RouteSteps of a road-id ``route`` through a junction, from the map's lane graph: across a junction the
    lane id changes at the connection's ``laneLink`` and roads may be driven against s, which only the graph knows
    (:func:`~.lane_graph.route_steps`). ``lane`` is the lane at the first road's entry; None: that road's default
    lane (:meth:`_Sections.default_lane`). The graph is imported here: a single road needs neither it nor networkx."""
    from .lane_graph import route_steps
    from .xodr_map import parse_xodr_map

    if lane is None:
        first = roads[route[0]]
        rw = f'road {route[0]}'
        lane = _Sections(first, rw, sum(it['length'] for it in _plan_items(first, rw, 0.0))).default_lane()
    return route_steps(parse_xodr_map(root, str(p)), route, lane)


def _roads(root: ET.Element) -> dict[str, ET.Element]:
    roads = {r.get('id', ''): r for r in root.findall('road')}
    if not roads:
        raise RoadError('no <road> element')
    return roads


def _check_road_id(root: ET.Element, roads: Mapping[str, ET.Element], rid: str) -> None:
    if rid in roads:
        return
    junction = root.find(f"junction[@id='{rid}']") if "'" not in rid else None
    if junction is not None:
        conn = sorted({c.get('connectingRoad', '?') for c in junction.findall('connection')})
        raise RoadError(
            f'junction {rid}: a junction is not a road; choose one of its connecting roads '
            f'({", ".join(conn) or "none"}) or a road id ({_ids(roads)})'
        )
    raise RoadError(f'road_id: no road {rid!r} in the file (ids: {_ids(roads)})')


@dataclass(frozen=True)
class _Piece:
    """One road of a route in its driving direction, in the road's own s from 0 (``lateral``: the driving
    direction's y, i.e. ``-t`` on a reversed road). Records are (s, cubic coefficients about s)."""

    rid: str
    reverse: bool
    length: float
    plan: list[dict]  #: planView items, driving direction, s from 0
    elevation: list[tuple[float, np.ndarray]]
    superelevation: list[tuple[float, np.ndarray]]
    shape: list[dict]  #: lateralProfile shape records in the driving direction's y
    center: list[tuple[float, np.ndarray]]  #: followed lane centre y_c(s) [m]
    width: list[tuple[float, np.ndarray]]
    extent: tuple[float, float]  #: (min y, max y) of all lane borders [m]
    lanes: tuple[int, ...]  #: lane id per lane section, in the driving direction
    start: tuple[float, float, float]  #: (x, y, heading) of the reference line at the entry
    end: tuple[float, float, float]  #: ... at the exit
    exit_lane: int  #: the lane successor link of the last section's lane (forward pieces; same id if none)
    #: the followed lane's stated adherence (s, mu), piecewise constant from s, NaN where unknown; from s = 0
    friction: list[tuple[float, float]] = field(default_factory=list)

    @property
    def where(self) -> str:
        return f'road {self.rid}{" (driven against s)" if self.reverse else ""}'


def _piece(
    roads: Mapping[str, ET.Element], rid: str, reverse: bool, lane_id: int | None, notes: list[str] | None = None
) -> _Piece:
    road = roads[rid]
    rw = f'road {rid}'
    if road.find('surface/CRG') is not None:
        raise RoadError(f'{rw} / surface / CRG[0]: OpenDRIVE CRG road surfaces are not supported')
    items = _plan_items(road, rw, 0.0)
    length = sum(it['length'] for it in items)
    if not length <= MAX_ROAD_LENGTH:  # before anything is sized by the length (also NaN)
        raise RoadError(
            f'{rw} / planView: the route reaches {length:.6g} m, longer than the limit of '
            f'{MAX_ROAD_LENGTH:.0f} m (the longest road the library and the RoadPatch contract handle)'
        )
    declared = road.get('length')
    if declared is not None and abs(number_attr(road, 'length', rw) - length) > 1e-2:
        raise RoadError(f'{rw}.length: {declared} != sum of the geometry lengths {length:.6f}')
    items, elements = _plan(items, rw, notes)
    length = elements[-1].s0 + elements[-1].length  # the same sum (a merged record's length moved), as composed
    elev = _cubic_records(_profile_records(road.find('elevationProfile'), 'elevation', rw, 0.0, length))
    lat, shape = _lateral(road, rw)
    sup = _cubic_records(_profile_records(lat, 'superelevation', rw, 0.0, length))
    sec = _Sections(road, rw, length)
    if lane_id is None:
        lane_id = sec.default_lane()
    chain = sec.lane_chain(lane_id, reverse)
    center, width, (t_min, t_max) = _lane_profiles(sec, chain, 0.0, notes)
    friction = [rec for k, lid in enumerate(chain) for rec in sec.friction_records(k, lid)]
    if notes is not None:
        notes += sec.notes
    x0, y0, h0 = elements[0].x0, elements[0].y0, elements[0].hdg0
    end = elements[-1].end_pose()
    if not reverse:
        return _Piece(
            rid, False, length, items, elev, sup, shape,
            center, width, (t_min, t_max), tuple(chain), (x0, y0, h0), end, sec.successor_lane(chain[-1]), friction,
        )  # fmt: skip
    return _Piece(
        rid, True, length, _reverse_plan(elements, items), _reverse_records(elev, length, 1.0),
        _reverse_records(sup, length, -1.0), _mirror_shape(shape), _reverse_records(center, length, -1.0),
        _reverse_records(width, length, 1.0), (-t_max, -t_min), tuple(chain[::-1]),
        (end[0], end[1], wrap_angle(end[2] + math.pi)), (x0, y0, wrap_angle(h0 + math.pi)), chain[0],
        _reverse_steps(friction, length),
    )  # fmt: skip


def _reverse_steps(recs: list[tuple[float, float]], length: float) -> list[tuple[float, float]]:
    """Piecewise constant records (s, value) from s = 0 of a road of ``length``, in the reversed road's s: the piece
    [s_k, s_k+1) becomes [length - s_k+1, length - s_k)."""
    ends = [s for s, _ in recs[1:]] + [length]
    return [(length - end, value) for (_, value), end in zip(reversed(recs), reversed(ends), strict=True)]


def _elements(items: list[dict], rw: str, notes: list[str] | None = None) -> list:
    """Validated plan elements of one road from its :func:`_plan_items` (:func:`_plan`)."""
    return _plan(items, rw, notes)[1]


def _plan(items: list[dict], rw: str, notes: list[str] | None = None) -> tuple[list[dict], list]:
    """(planView items, validated plan elements) of one road from its :func:`_plan_items` (one item per
    ``planView/geometry`` record, in order), within the plan-view tolerances of real maps:

    * a record shorter than :data:`~.road_yaml.MIN_ELEMENT_LENGTH` (CARLA Town06: 1.4e-14 m) is merged into the
      record before it (the first record: into the one after it), its length added, so that every later record
      keeps its s; the plan view moves by less than that length. Noted in ``notes``.
    * each record starts where the previous one ends (:func:`~.road_yaml.parse_plan_view`): its XML ``x``, ``y``
      within ``POS_TOL`` of that end, ``hdg`` within :data:`~.plan_refit.REFIT_MIN_KINK` and ``s`` within
      ``POS_TOL``;
    * where records do not join within those tolerances but every joint is within the rebuild limits of
      :mod:`~.plan_refit` (CARLA's mm gaps and 1e-4 rad steps, LGSVL polylines, CommonRoad's cr2odr), the plan
      view is rebuilt as a spline through the joints in paramPoly3 records, the map's s kept (noted: how many
      joints, how far from the records); beyond those limits it is refused naming the XML element,
      ``road 7 / planView / geometry[3].hdg``.

    The returned items carry the ``s``, ``x``, ``y``, ``hdg`` the elements start at (so that the composed road's
    plan view, validated again at POS_TOL, is the same), one per element.
    """
    kept: list[dict] = []
    names: list[str] = []
    lead: dict | None = None  # short records before the first kept one: {'s': the first's s, 'length': their sum}
    for k, it in enumerate(items):
        where = f'{rw} / planView / geometry[{k}]'
        short = 0.0 <= it['length'] < MIN_ELEMENT_LENGTH  # a negative length is refused by parse_plan_view
        if short and (kept or k + 1 < len(items)):  # a road of short records only is refused by parse_plan_view
            if notes is not None:
                into = names[-1].rsplit(' / ', 1)[1] if kept else 'the record after it'
                notes.append(
                    f'{where}: length {it["length"]:.3g} m, below {MIN_ELEMENT_LENGTH:g} m: merged into {into} '
                    '(its length added)'
                )
            if kept:
                kept[-1]['length'] += it['length']
            elif lead is None:
                lead = {'s': it['s'], 'length': it['length']}
            else:
                lead['length'] += it['length']
            continue
        it = dict(it)
        if lead is not None:  # the first kept record starts at the first one's s (its own x, y, hdg: < 1e-6 m off)
            it.update(s=lead['s'], length=it['length'] + lead['length'])
            lead = None
        kept.append(it)
        names.append(where)
    error: RoadError | None = None
    try:
        elements = parse_plan_view(kept, names=names)
    except RoadError as exc:
        text = str(exc)
        error = RoadError(text if text.startswith(f'{rw} / ') else f'{rw} / planView: {text}')
    else:  # chained within POS_TOL and HDG_TOL: kept unless a heading step above REFIT_MIN_KINK carries on
        steps = (abs(wrap_angle(it['hdg'] - e.hdg0)) for it, e in zip(kept[1:], elements[1:], strict=True))
        if not any(step > REFIT_MIN_KINK for step in steps):
            return _chained(kept, elements)
    own = own_elements(kept, names)  # a record wrong on its own is refused for that (naming it), before its joints
    found = joints(kept, own)
    wrong = beyond_limits(found)
    if wrong is not None:
        raise RoadError(limit_error(wrong, kept, names)) from None
    if error is not None and not (is_broken(found) or _gaps_only(kept, names)):
        raise error from None
    rebuilt = refit(kept, names, f'{rw} / planView', own)
    if notes is not None:
        notes.append(rebuilt.note(f'{rw} / planView'))
    kept = rebuilt.items
    elements = parse_plan_view(kept, names=[f'{rw} / planView (rebuilt) / piece[{i}]' for i in range(len(kept))])
    return _chained(kept, elements)


def _gaps_only(kept: list[dict], names: list[str]) -> bool:
    """True when the chain fails only for the positions its records start at: each joint within POS_TOL, but the
    chain drifting further from the map (CARLA Town06 roads 780, 1117: 1.1-1.4 mm after four records)."""
    try:
        parse_plan_view(kept, names=names, gap_tol=math.inf)
    except RoadError:
        return False
    return True


def _chained(kept: list[dict], elements: list) -> tuple[list[dict], list]:
    """(items, elements) with each item's ``s``, ``x``, ``y``, ``hdg`` where its element starts."""
    for it, e in zip(kept, elements, strict=True):
        it.update(s=e.s0, x=e.x0, y=e.y0, hdg=e.hdg0)
    return kept, elements


def _cubic_records(recs: list[dict]) -> list[tuple[float, np.ndarray]]:
    return [(r['s'], np.array([r['a'], r['b'], r['c'], r['d']])) for r in recs]


def _reverse_records(recs: list[tuple[float, np.ndarray]], length: float, sign: float) -> list:
    """``sign * f(length - s')`` as records in s' of a piecewise cubic ``f`` on ``[0, length]`` (records in s, the
    first extending down to 0): record i on ``[s_i, s_i+1]`` becomes the record starting at ``length - s_i+1``
    with ``g(w) = f_i(s_i+1 - s_i - w)`` (``_shift`` to the record end, odd powers negated)."""
    if not recs:  # no records: the profile is zero, as forward
        return []
    out = []
    ends = [r[0] for r in recs[1:]] + [length]
    for (st, co), en in zip(recs, ends, strict=True):
        a, b, c, d = _shift(co, en - st)
        out.append((length - en, sign * np.array([a, -b, c, -d])))
    out.reverse()
    if out:
        out[0] = (0.0, out[0][1])  # the first record (forward: extending below its start) starts at 0
    return _dedupe(out)


def _mirror_shape(shape: list[dict]) -> list[dict]:
    """Shape records ``h'(y) = h(-y)`` (a road driven against s: y = -t). Forward record i applies on
    ``[t_i, t_i+1)`` (the first also below t_0, the last above): mirrored, the last one applies below
    ``-t_last`` and is expanded about ``-t_last - 1`` (any start below the next one would do)."""
    if not shape:
        return []
    ts = [r['t'] for r in shape]
    recs = [(t, np.array([r['a'], r['b'], r['c'], r['d']])) for t, r in zip(ts, shape, strict=True)]
    out = []
    for i in range(len(recs) - 1, -1, -1):
        t_i, co = recs[i]
        top = ts[i + 1] if i + 1 < len(recs) else t_i + 1.0  # the mirrored start: -top
        a, b, c, d = _shift(co, top - t_i)
        out.append({'t': float(-top), 'a': float(a), 'b': float(-b), 'c': float(c), 'd': float(-d)})
    return out


def _reverse_plan(elements: list, items: list[dict]) -> list[dict]:
    """The plan view driven from s = length to 0, as forward items (OpenDRIVE semantics of each type):

    * each element starts at the end pose of its forward element, heading + pi;
    * line: unchanged; arc: curvature negated; spiral: ``curvStart' = -curvEnd``, ``curvEnd' = -curvStart``;
    * poly3 / paramPoly3: the same cubic curve run backwards, re-expressed as a ``paramPoly3`` with
      ``pRange="normalized"`` in the new start frame. With the forward curve ``r(p)``, ``p`` in ``[0, P]``
      (``P = 1`` normalized, ``length`` arcLength, ``u_end`` for a poly3), the reversed curve is
      ``R(q) = Rot(hdg0 - hdg') (r(P (1 - q)) - r(P))`` for ``q`` in ``[0, 1]``: still cubic, with aU' = aV' = 0.

    How s maps onto q: the reversal is at the level of the curve parameter, ``q = 1 - p / P``. Both s maps of
    :mod:`~.planview` (s linear in p, or s the arc length) then give ``s' = length - s`` at the same curve point,
    whichever the plan view uses: linear in p is linear in q; the arc length from the end is ``length - s``.
    """
    out = []
    for e, it in zip(elements[::-1], items[::-1], strict=True):
        x, y, h = e.end_pose()
        s_new = out[-1]['s'] + out[-1]['length'] if out else 0.0
        new = {'type': it['type'], 's': s_new, 'x': x, 'y': y, 'hdg': wrap_angle(h + math.pi), 'length': it['length']}
        if it['type'] == 'arc':
            new['curvature'] = -it['curvature']
        elif it['type'] == 'spiral':
            new['curvStart'], new['curvEnd'] = -it['curvEnd'], -it['curvStart']
        elif it['type'] in ('poly3', 'paramPoly3'):
            new.update(_reverse_cubic(it, e.hdg0, new['hdg']))
            new['type'] = 'paramPoly3'
        out.append(new)
    return out


def _reverse_cubic(it: dict, hdg0: float, hdg_new: float) -> dict:
    if it['type'] == 'poly3':
        span = poly3_parameter_scale(it['b'], it['c'], it['d'], it['length']) * it['length']  # u at the end
        cu, cv = (0.0, 1.0, 0.0, 0.0), tuple(it[k] for k in 'abcd')
    else:
        span = 1.0 if it.get('pRange', 'normalized') == 'normalized' else it['length']
        cu = tuple(it[k] for k in ('aU', 'bU', 'cU', 'dU'))
        cv = tuple(it[k] for k in ('aV', 'bV', 'cV', 'dV'))
    # r(P - P q) - r(P): shift to p = P, then w = -P q (constant term dropped: the curve starts at the origin)
    powers = np.array([-span, span**2, -(span**3)])
    du = _shift(cu, span)[1:] * powers
    dv = _shift(cv, span)[1:] * powers
    ang = hdg0 - hdg_new
    ca, sa = math.cos(ang), math.sin(ang)
    nu, nv = ca * du - sa * dv, sa * du + ca * dv
    return {
        'aU': 0.0, 'bU': float(nu[0]), 'cU': float(nu[1]), 'dU': float(nu[2]),
        'aV': 0.0, 'bV': float(nv[0]), 'cV': float(nv[1]), 'dV': float(nv[2]),
        'pRange': 'normalized',
    }  # fmt: skip


def _lane_point(piece: _Piece, at_end: bool) -> np.ndarray:
    """World position (3,) of the followed lane's centre at the piece's entry or exit (bank included: y is
    measured along the banked cross-section; the shape is not, it is the same on every road of a route)."""
    s = np.array([piece.length if at_end else 0.0])
    x, y, h = piece.end if at_end else piece.start
    yc = float(_eval_records(piece.center, s)[0])
    z = float(_eval_records(piece.elevation, s)[0]) if piece.elevation else 0.0
    phi = float(_eval_records(piece.superelevation, s)[0]) if piece.superelevation else 0.0
    horiz = yc * math.cos(phi)
    return np.array([x - horiz * math.sin(h), y + horiz * math.cos(h), z + yc * math.sin(phi)])


def _joint_shift(prev: _Piece, nxt: _Piece, legacy: bool, notes: list[str] | None = None) -> float | None:
    """The change of the reference shift at the joint ``prev`` -> ``nxt``: None when the reference lines
    continue each other (today's end-to-start route, no shift), else ``y_c,next(0) - y_c,prev(end)`` after
    checking that the followed lane continues physically (RoadError naming both roads and lanes)."""
    (xe, ye, he), (xs, ys, hs) = prev.end, nxt.start
    ref_gap = math.hypot(xs - xe, ys - ye)
    if ref_gap <= JOINT_GAP_TOL and abs(wrap_angle(hs - he)) <= HDG_TOL:
        if ref_gap > POS_TOL and notes is not None:
            notes.append(
                f'{nxt.where} / planView: starts {ref_gap:.3g} m from the end of {prev.where} (tolerance '
                f'{JOINT_GAP_TOL} m): each road starts where the map puts it, the surface is checked continuous'
            )
        return None
    lane_prev, lane_next = prev.lanes[-1], nxt.lanes[0]
    gap = _lane_point(nxt, False) - _lane_point(prev, True)
    turn = wrap_angle(hs - he)
    plan_gap = float(np.hypot(gap[0], gap[1]))
    if plan_gap <= JOINT_GAP_TOL and abs(gap[2]) <= HEIGHT_STEP.tol and abs(turn) <= HDG_TOL:
        if plan_gap > _LANE_TOL and notes is not None:
            notes.append(
                f'{nxt.where} lane {lane_next}: its centre starts {plan_gap:.3g} m from that of '
                f'{prev.where} lane {lane_prev} (tolerance {JOINT_GAP_TOL} m)'
            )
        return float(_eval_records(nxt.center, np.zeros(1))[0] - _eval_records(prev.center, np.array([prev.length]))[0])
    along, across = _along_across(gap, he)
    hint = ''
    other = _other_direction(prev, nxt)
    if other:
        hint = f'; {other} (RouteStep(road_id, reverse=True, lane_id), xodr_route_definition)'
    elif legacy and abs(along) <= _LANE_TOL and abs(turn) <= HDG_TOL:
        hint = (
            '; across a junction the lane id changes (junction / connection / laneLink): give the lane of '
            'every road with RouteStep(road_id, reverse, lane_id) and xodr_route_definition'
        )
    raise RoadError(
        f'{nxt.where} lane {lane_next} does not continue {prev.where} lane {lane_prev}: the lane centres are '
        f'{float(np.linalg.norm(gap)):.4g} m apart at the joint ({along:.4g} m along, {across:.4g} m across the '
        f'road, {float(gap[2]):.4g} m in height; tolerance {JOINT_GAP_TOL} m in plan, {HEIGHT_STEP.tol:g} m in height) '
        f'and the headings differ by {turn:.4g} '
        f'rad (tolerance {HDG_TOL} rad){hint}'
    )


def _along_across(gap: np.ndarray, heading: float) -> tuple[float, float]:
    """(along, across) [m]: the plan components of ``gap`` (x, y, z) along ``heading`` and to its left."""
    c, s = math.cos(heading), math.sin(heading)
    return float(gap[0] * c + gap[1] * s), float(-gap[0] * s + gap[1] * c)


def _bridged(prev: _Piece, nxt: _Piece, error: RoadError, notes: list[str] | None) -> _Piece:
    """``nxt`` with its start moved so that its followed lane's centre starts where that of ``prev`` ends, heading
    along ``prev``'s end (:func:`~.plan_refit.bridge`, blended out over BRIDGE_MIN_LENGTH to BRIDGE_LENGTH), when
    the lane centres are at most REFIT_MAX_GAP apart across the road, BRIDGE_MAX_ALONG along it,
    ``HEIGHT_STEP.tol`` in height (blended out in the elevation by :func:`_height_step`) and the headings
    BRIDGE_MAX_TURN: converters (CommonRoad's cr2odr, LGSVL) leave roads 1-65 cm apart and turned by up to 0.13 rad
    at their joints. Noted.
    Otherwise ``error`` (from :func:`_joint_shift`) is raised, with the limits appended."""
    target = _lane_point(prev, True)
    gap = _lane_point(nxt, False) - target
    he, hs = prev.end[2], nxt.start[2]
    turn = wrap_angle(hs - he)
    plan_gap = float(np.hypot(gap[0], gap[1]))
    along, across = _along_across(gap, he)
    across = abs(across)
    if not (
        across <= REFIT_MAX_GAP
        and abs(along) <= BRIDGE_MAX_ALONG
        and abs(gap[2]) <= HEIGHT_STEP.tol
        and abs(turn) <= BRIDGE_MAX_TURN
    ):
        raise RoadError(
            f'{error} (beyond what a bridge between roads smooths: {REFIT_MAX_GAP:g} m across, '
            f'{BRIDGE_MAX_ALONG:g} m along, {HEIGHT_STEP.tol:g} m in height, {BRIDGE_MAX_TURN:g} rad)'
        ) from None
    # the lane centre at the entry is the reference start plus yc cos(phi) along the normal of the start heading:
    # move the start so that, turned to he, its lane centre is prev's
    yc = float(_eval_records(nxt.center, np.zeros(1))[0])
    phi = float(_eval_records(nxt.superelevation, np.zeros(1))[0]) if nxt.superelevation else 0.0
    horiz = yc * math.cos(phi)
    x0, y0 = target[0] + horiz * math.sin(he), target[1] - horiz * math.cos(he)
    b = bridge(nxt.plan, nxt.where, (x0 - nxt.start[0], y0 - nxt.start[1]), he)
    if notes is not None:
        notes.append(
            f'{nxt.where} lane {nxt.lanes[0]}: starts {plan_gap:.3g} m from {prev.where} lane {prev.lanes[-1]} and '
            f'turned by {turn:.3g} rad: bridged, its start moved onto that lane and blended back over {b.length:.3g} m '
            f'(at most {b.deviation:.3g} m beside the road as drawn, curvature changed by up to {b.curvature:.2g} 1/m)'
        )
    return replace(nxt, plan=b.items, start=(x0, y0, he))


#: [m] how far apart two reference-line ends may be for :func:`_other_direction` to suggest the other direction
#: (junction offsets on public maps: up to 14 m)
_HINT_DISTANCE = 20.0
#: [rad] heading agreement for that suggestion (looser than HDG_TOL: it only chooses the wording of an error)
_HINT_HEADING = 0.05


def _other_direction(prev: _Piece, nxt: _Piece) -> str:
    """For an error message: which road of a failed joint would continue the other if driven the other way
    ('' if none): the ends that meet, tangent (within _HINT_HEADING) and at most _HINT_DISTANCE apart."""
    flip = math.pi

    def meets(a: tuple[float, float, float], b: tuple[float, float, float], turn: float) -> bool:
        near = math.hypot(a[0] - b[0], a[1] - b[1]) <= _HINT_DISTANCE
        return near and abs(wrap_angle(b[2] - a[2] - turn)) <= _HINT_HEADING

    if meets(prev.end, nxt.end, flip):
        return f'road {nxt.rid} ends here: drive it {"along" if nxt.reverse else "against"} its s direction'
    if meets(prev.start, nxt.start, flip):
        return f'road {prev.rid} starts here: drive it {"along" if prev.reverse else "against"} its s direction'
    if meets(prev.start, nxt.end, 0.0):
        return f'roads {prev.rid} and {nxt.rid} meet start to end: drive both the other way'
    return ''


def _compose(
    p: Path,
    roads: Mapping[str, ET.Element],
    route: list[tuple[str, bool]],
    first_lane: int | None,
    lanes: list[int] | None,
    half_width: float | None,
    notes: list[str],
) -> dict[str, Any]:
    """The definition of a route: (road id, reverse) per road; the entry lanes are ``lanes`` (one per road),
    or with ``lanes=None`` ``first_lane`` on the first road (None: its default lane) and then each road's
    lane successor link (``load_xodr``'s route). What was accepted within a tolerance is appended to ``notes``."""
    plan: list[dict] = []
    elev: list[tuple[float, np.ndarray]] = []
    sup: list[tuple[float, np.ndarray]] = []
    center: list[tuple[float, np.ndarray]] = []
    width: list[tuple[float, np.ndarray]] = []
    friction: list[tuple[float, float]] = []
    shifts: list[dict] = []
    shape_ref: list[dict] | None = None
    reach_lo, reach_hi = 0.0, 0.0  # outermost lane borders (route y)
    pieces: list[_Piece] = []
    s_shift = 0.0
    c = 0.0
    prev: _Piece | None = None
    spans: list[tuple[float, _Piece]] = []  # (route s of the road's entry, road)
    for n, (rid, reverse) in enumerate(route):
        if lanes is not None:
            lane_id: int | None = lanes[n]
        else:
            lane_id = first_lane if prev is None else prev.exit_lane
        piece = _piece(roads, rid, reverse, lane_id, notes)
        pieces.append(piece)
        if n == 0:
            first_lane = piece.lanes[0]
        if not s_shift + piece.length <= MAX_ROAD_LENGTH:
            raise RoadError(
                f'road {rid} / planView: the route reaches {s_shift + piece.length:.6g} m, longer than the limit of '
                f'{MAX_ROAD_LENGTH:.0f} m (the longest road the library and the RoadPatch contract handle)'
            )
        if prev is not None:
            try:
                dc = _joint_shift(prev, piece, legacy=lanes is None, notes=notes)
            except RoadError as exc:  # bridged if the mismatch is small, else refused as _joint_shift says
                piece = _bridged(prev, piece, exc, notes)
                pieces[-1] = piece
                dc = _joint_shift(prev, piece, legacy=lanes is None, notes=notes)
            if dc is not None:
                c += dc
            if piece.shape != shape_ref and not _same_shape(piece.shape, shape_ref or []):
                raise RoadError(
                    f'{piece.where} / lateralProfile / shape: differs from road {route[0][0]}: '
                    'the roads of a route must share one shape'
                )
        shape_ref = piece.shape if prev is None else shape_ref
        shifts.append({'s': s_shift, 'c': c})
        plan += [{**it, 's': it['s'] + s_shift} for it in piece.plan]
        e = piece.elevation or ([(0.0, np.zeros(4))] if n > 0 else [])
        sp = piece.superelevation or ([(0.0, np.zeros(4))] if n > 0 else [])
        elev += [(s + s_shift, co) for s, co in e]
        if prev is not None:
            elev = _height_step(elev, s_shift, s_shift + piece.length, piece, prev, notes)
        sup += [(s + s_shift, co) for s, co in sp]
        # the lane centre in the route's y = (the road's y) - c
        cen = [(s + s_shift, co - np.array([c, 0.0, 0.0, 0.0])) for s, co in piece.center]
        wid = [(s + s_shift, co) for s, co in piece.width]
        if center:
            # the followed lane's centre and width continue across the joint; a step is smoothed out in the
            # next road, as at a lane-section boundary (lane_steps)
            cen, wid = (
                _joint_step(old, new, s_shift, s_shift + piece.length, name, piece, prev, notes)  # type: ignore[arg-type]
                for name, old, new in (('lane centre', center, cen), ('lane width', width, wid))
            )
        center += cen
        width += wid
        friction += [(s + s_shift, mu) for s, mu in piece.friction]
        reach_lo, reach_hi = min(reach_lo, piece.extent[0] - c), max(reach_hi, piece.extent[1] - c)
        spans.append((s_shift, piece))
        s_shift += piece.length
        prev = piece
    # OpenDRIVE leaves the profiles undefined before their first record: zero there (continuity is checked)
    for recs in (elev, sup):
        if recs and recs[0][0] > 1e-9:
            recs.insert(0, (0.0, np.zeros(4)))
    center = _round_corners(center, spans, s_shift, notes)
    notes += _zero_width_notes(width, spans, s_shift)
    extent = None
    if half_width is None:
        lane, extent = _default_extent(center, width, s_shift, reach_lo, reach_hi)
        extent = _unfolded_extent(pieces, [r['c'] for r in shifts], lane, extent, notes)
        half_width = max(-extent[0], extent[1])
    ids = '-'.join(f'{rid}{"r" if rev else ""}' for rid, rev in route)
    out = {
        'name': f'{p.stem}_road{ids}_lane{first_lane}',
        'half_width': float(half_width),
        'planView': plan,
        'elevationProfile': _records(elev),
        'lateralProfile': {'superelevation': _records(sup), 'shape': shape_ref or []},
        'lane_center_profile': _records(_dedupe(center)),
        'lane_width_profile': _records(_dedupe(width)),
    }
    if extent is not None:
        out['y_min'], out['y_max'] = extent
    stated = _friction_records(friction, s_shift)
    if stated:
        out['friction'] = stated
    if len(shifts) > 1:
        # every road starts at its own x, y, hdg (a reference-shift joint, c unchanged where the reference lines
        # continue): the sub-mm gaps real maps leave between roads do not add up along the route
        out['reference_shift'] = shifts
    return out


def _friction_records(recs: list[tuple[float, float]], length: float) -> list[dict]:
    """The road YAML ``friction`` records of the route's (s, mu) steps: equal neighbours merged, pieces shorter than
    :data:`STATION_TIE` dropped, none at all when no road states an adherence."""
    out: list[dict] = []
    for i, (s, mu) in enumerate(recs):
        end = recs[i + 1][0] if i + 1 < len(recs) else length
        value = None if math.isnan(mu) else mu
        if end - s < STATION_TIE or (out and out[-1]['mu'] == value):
            continue
        out.append({'s': float(s), 'mu': value})
    return out if any(r['mu'] is not None for r in out) else []


def _round_corners(
    center: list[tuple[float, np.ndarray]], spans: list[tuple[float, _Piece]], length: float, notes: list[str]
) -> list[tuple[float, np.ndarray]]:
    """The route's lane-centre records ``center`` (route s on ``[0, length]``) with every corner rounded: where a
    record starts at an angle to the one before (its slope steps by more than
    :data:`~.lane_steps.CORNER_MIN_TURN`), :func:`~.lane_steps.corner_blend` makes the centre C1; noted above 1e-3
    rad, naming the road and its station (``spans``: route s of each road's entry)."""
    corrections = []
    for (s_prev, co_prev), (s_i, co_i) in zip(center[:-1], center[1:], strict=True):
        u = s_i - s_prev
        turn = float(co_i[1] - (co_prev[1] + u * (2.0 * co_prev[2] + 3.0 * u * co_prev[3])))
        if abs(turn) <= CORNER_MIN_TURN or not 0.0 < s_i < length:
            continue
        blend = corner_blend(turn, s_i, 0.0, length)
        corrections.append(blend.records(center[0][0]))
        if abs(turn) > 1e-3:
            entry, piece = next((e, pc) for e, pc in reversed(spans) if e <= s_i + 1e-9)
            s_road = piece.length - (s_i - entry) if piece.reverse else s_i - entry
            notes.append(
                f'{piece.where}: the followed lane centre turns by {turn:.3g} rad at s = {s_road:.6g} m of the road '
                f'(a width or laneOffset record starting at an angle to the one before): {blend.note()}'
            )
    if not corrections:
        return center
    return _piecewise([center, *corrections], center[0][0], length)


def _joint_step(
    old: list[tuple[float, np.ndarray]],
    new: list[tuple[float, np.ndarray]],
    lo: float,
    hi: float,
    name: str,
    piece: _Piece,
    prev: _Piece,
    notes: list[str],
) -> list[tuple[float, np.ndarray]]:
    """The next road's lane ``name`` records ``new`` (from ``lo`` to ``hi``, route s) made continuous with the
    previous road's ``old`` at the joint ``lo``: a step below _STEP_ROUNDING kept, one the blend accepts smoothed out
    (noted above _LANE_TOL), larger a RoadError naming both roads and lanes."""
    end = _eval_records(old, np.array([lo]))[0]
    jump = float(_eval_records(new, np.array([lo]))[0] - end)
    if abs(jump) <= _STEP_ROUNDING:
        return new
    lanes = f'lane {prev.lanes[-1]} -> lane {piece.lanes[0]}'
    blend = step_blend(jump, lo, lo, hi)
    if not blend.acceptable:
        raise RoadError(f'{piece.where}: {name} jumps by {jump:.4g} m from road {prev.rid} ({lanes}; {blend.refusal})')
    if abs(jump) > _LANE_TOL:
        notes.append(
            f'{piece.where}: the {name} of the followed lane steps by {jump:.4g} m from road {prev.rid} ({lanes}) '
            f'at the joint: {blend.note()}'
        )
    return _piecewise([new, blend.records(lo)], lo, hi)


def _height_step(
    elev: list[tuple[float, np.ndarray]], at: float, hi: float, piece: _Piece, prev: _Piece, notes: list[str]
) -> list[tuple[float, np.ndarray]]:
    """The route's elevation records ``elev`` (up to ``hi``, the end of ``piece``) with the step in height of the
    followed lane's centre at the joint ``at`` from ``prev`` to ``piece`` smoothed out
    (:data:`~.lane_steps.HEIGHT_STEP`: after the joint, reaching back before it where the road is short; noted
    above _LANE_TOL), so that the surface at the lane's centre is continuous; a step below _STEP_ROUNDING kept;
    beyond the limits a RoadError naming both roads. The step of the cross slope (superelevation) is not changed:
    road_yaml checks the surface across the road continuous."""
    jump = float(_lane_point(piece, False)[2] - _lane_point(prev, True)[2])
    if abs(jump) <= _STEP_ROUNDING:
        return elev
    blend = step_blend(jump, at, 0.0, hi, HEIGHT_STEP)
    if not blend.acceptable:
        raise RoadError(
            f'{piece.where} lane {piece.lanes[0]}: starts {jump:.4g} m higher than {prev.where} lane '
            f'{prev.lanes[-1]} ends ({blend.refusal})'
        )
    if abs(jump) > _LANE_TOL:
        notes.append(
            f'{piece.where} lane {piece.lanes[0]}: starts {jump:.4g} m higher than {prev.where} lane '
            f'{prev.lanes[-1]} ends: {blend.note()}'
        )
    if not elev or elev[0][0] > 1e-9:  # no elevation before the first record: zero there (as _compose says)
        elev = [(0.0, np.zeros(4)), *elev]
    head = [r for r in elev if r[0] < blend.start - 1e-12]
    return head + _piecewise([elev, blend.records(blend.start)], blend.start, hi)


def _where_on_route(pairs: Sequence[tuple[str, bool]], definition: Mapping, message: str) -> str:
    """For a message that names a station range of the composed route (``at planView[i], s = a..b m``): which
    road of the route ``pairs`` ((road id, driven against s)) that is and where on it, in the road's own s (a road
    driven against s: counted from its end). The roads' starts are the definition's ``reference_shift`` stations
    (one per road of a route), a single road starts at 0. For a message about ``reference_shift[j]`` (the surface
    steps where road j starts): the two roads of that joint."""
    joint = re.match(r'reference_shift\[(\d+)\]', message)
    j = int(joint.group(1)) if joint is not None else 0
    if 0 < j < len(pairs):
        (a_id, a_rev), (b_id, b_rev) = pairs[j - 1], pairs[j]
        return (
            f' (the joint of road {a_id}{" (driven against s)" if a_rev else ""} and road {b_id}'
            f'{" (driven against s)" if b_rev else ""})'
        )
    m = re.search(r'at planView\[\d+\], s = ([-+0-9.eE]+)\.\.([-+0-9.eE]+) m', message)
    if m is None:
        return ''
    a, b = float(m.group(1)), float(m.group(2))
    starts = [float(r['s']) for r in definition.get('reference_shift') or [{'s': 0.0}]]
    k = max(0, min(bisect.bisect_right(starts, a + 1e-9) - 1, len(pairs) - 1))
    rid, reverse = pairs[k]
    lo, hi = a - starts[k], b - starts[k]
    if reverse:
        end = (starts[k + 1] if k + 1 < len(starts) else sum(it['length'] for it in definition['planView'])) - starts[k]
        lo, hi = end - hi, end - lo
    how = ', driven against s' if reverse else ''
    return f' (road {rid} / planView, s = {lo:.6g}..{hi:.6g} m of the road{how})'


def _zero_width_notes(
    width: list[tuple[float, np.ndarray]], spans: list[tuple[float, _Piece]], s_end: float
) -> list[str]:
    """One note per stretch of the route where the followed lane's width is at most
    :data:`~.road_yaml.LANE_WIDTH_TOL` (a lane that opens from or closes to zero width), sampled at
    :data:`_HALF_WIDTH_PROBE_PER_M` per metre; naming the road and its lanes and the route s range [m]."""
    probe = np.linspace(0.0, s_end, int(_HALF_WIDTH_PROBE_PER_M * s_end) + 2)
    closed = _eval_records(width, probe) <= LANE_WIDTH_TOL
    notes = []
    edges = np.flatnonzero(np.diff(np.r_[0, closed.astype(int), 0]))
    for a, b in zip(edges[::2], edges[1::2] - 1, strict=True):
        s0 = float(probe[a])
        entry, piece = next((e, pc) for e, pc in reversed(spans) if e <= s0)
        lanes = '/'.join(str(x) for x in dict.fromkeys(piece.lanes))
        notes.append(
            f'{piece.where} lane {lanes}: the followed lane has zero width (below {LANE_WIDTH_TOL} m) from route '
            f's = {s0:.3f} to {float(probe[b]):.3f} m (road s {s0 - entry:.3f} to {float(probe[b]) - entry:.3f} m as '
            'driven): it opens or closes there; a vehicle cannot be in it there (its centre is its border)'
        )
    return notes


def _default_extent(
    center: list[tuple[float, np.ndarray]],
    width: list[tuple[float, np.ndarray]],
    s_end: float,
    road_lo: float,
    road_hi: float,
) -> tuple[tuple[float, float], tuple[float, float]]:
    """The followed lane's span and the default lateral extent ``(y_min, y_max)`` [m] of a route, each (low, high):
    the lane's span
    ``[min (y_c - w / 2), max (y_c + w / 2)]`` (route y, at the probes road_yaml checks the lane against and
    :data:`_HALF_WIDTH_PROBE_PER_M` per metre) widened on each side by :data:`LANE_EXCURSION_FRACTION` of the
    lane's largest width, but not beyond ``road_lo`` / ``road_hi`` (the outermost lane borders on that side,
    sidewalks included: beyond the road there is no surface to drive on), and never narrower than the lane.
    RoadError if the lane reaches beyond :data:`~.bounds.MAX_HALF_WIDTH`."""
    probe = np.union1d(
        np.linspace(0.0, s_end, int(_HALF_WIDTH_PROBE_PER_M * s_end) + 2),
        np.r_[[st for st, _ in center], [st for st, _ in width], np.linspace(0.0, s_end, max(2, int(4 * s_end) + 1))],
    )
    w = _eval_records(width, probe)
    yc = _eval_records(center, probe)
    lane_lo = float(np.min(yc - 0.5 * w)) - _HALF_WIDTH_ROUNDING
    lane_hi = float(np.max(yc + 0.5 * w)) + _HALF_WIDTH_ROUNDING
    if not max(-lane_lo, lane_hi) <= MAX_HALF_WIDTH:
        raise RoadError(
            f'lanes: the followed lane reaches |y| = {max(-lane_lo, lane_hi):.4g} m, beyond the half-width limit of '
            f'{MAX_HALF_WIDTH} m'
        )
    margin = LANE_EXCURSION_FRACTION * float(np.max(w))
    extent = (min(lane_lo, max(lane_lo - margin, road_lo)), max(lane_hi, min(lane_hi + margin, road_hi)))
    return (lane_lo, lane_hi), extent


#: [1] how far below road_yaml's FOLD_LIMIT a narrowed extent stays (rounding of the curvature x offset)
_FOLD_MARGIN = 1e-6


def _unfolded_extent(
    pieces: Sequence[_Piece],
    shifts: Sequence[float],
    lane: tuple[float, float],
    extent: tuple[float, float],
    notes: list[str],
) -> tuple[float, float]:
    """``extent`` (route y) narrowed, on the inside of a turn tight enough to fold it, to where the surface does
    not fold (road_yaml's fold check, ``k (y + c) < FOLD_LIMIT``), but never into the followed lane ``lane``: the
    half-lane excursion margin gives way to the turn (noted), the lane itself does not (road_yaml then refuses
    the route naming the road)."""
    lo_lim, hi_lim, where_lo, where_hi = -np.inf, np.inf, '', ''
    limit = FOLD_LIMIT - _FOLD_MARGIN
    for piece, c in zip(pieces, shifts, strict=True):
        for e in _elements(piece.plan, piece.where):
            for k in e.curvature_range:
                if k > 0.0 and limit / k - c < hi_lim:
                    hi_lim, where_hi = limit / k - c, piece.where
                elif k < 0.0 and limit / k - c > lo_lim:
                    lo_lim, where_lo = limit / k - c, piece.where
    lo, hi = extent
    new_lo, new_hi = max(lo, min(lane[0], lo_lim)), min(hi, max(lane[1], hi_lim))
    for old, new, side, where in ((lo, new_lo, 'right', where_lo), (hi, new_hi, 'left', where_hi)):
        if new != old:
            notes.append(
                f'{where}: the surface beside the followed lane is narrowed on the {side} (the inside of its turn) '
                f'from y = {old:.4g} m to {new:.4g} m, where it would fold (curvature x offset < {FOLD_LIMIT})'
            )
    return new_lo, new_hi


def _same_shape(a: list[dict], b: list[dict]) -> bool:
    """Shape records equal to rounding (a mirrored shape is recomputed: :func:`_mirror_shape`)."""
    if len(a) != len(b):
        return False
    keys = ('t', 'a', 'b', 'c', 'd')
    return bool(np.allclose([[r[k] for k in keys] for r in a], [[r[k] for k in keys] for r in b], rtol=0, atol=1e-9))


def _dedupe(recs: list[tuple[float, np.ndarray]]) -> list[tuple[float, np.ndarray]]:
    """Drop records with the same start as their successor (zero-length sections): the successor takes the start
    of the record it replaces, its cubic re-expanded about it (a road whose records all start at 1e-14 m, CARLA
    Town06 road 783, keeps its profiles defined from 0)."""
    out: list[tuple[float, np.ndarray]] = []
    for st, co in recs:
        if out and abs(st - out[-1][0]) < 1e-9:
            out[-1] = (out[-1][0], _shift(co, out[-1][0] - st))
        else:
            out.append((st, co))
    return out


def _ids(roads: Mapping[str, Any]) -> str:
    ids = list(roads)
    return ', '.join(ids[:20]) + (f', ... ({len(ids)} roads)' if len(ids) > 20 else '')


def load_xodr(path: str | Path, road_id: Any = None, lane: Any = None, half_width: float | None = None) -> Road:
    """Import a road (or a route of roads) of an .xodr file as a :class:`Road` (args: :func:`xodr_definition`).

    Raises:
        RoadError: naming the file and the element.
    """
    p = Path(path)
    notes: list[str] = []
    definition, pairs = _xodr_definition(p, road_id, lane, half_width, notes)
    try:
        road = Road.from_mapping(definition, default_name=p.stem)
    except RoadError as exc:
        where = _where_on_route(pairs, definition, str(exc))
        raise RoadError(f'{p} (road {",".join(parse_route(road_id)) or "?"}): {exc}{where}') from None
    road.warnings = tuple(notes)
    return road


def xodr_route_definition(path: str | Path, steps: Sequence[RouteStep], half_width: float | None = None) -> dict:
    """The :meth:`Road.from_mapping` definition of a route given road by road (module docstring).

    Args:
        path: the .xodr file.
        steps: the roads in driving order (:class:`~.route.RouteStep`: road id, direction, entry lane). Inside a
            road the lane is followed through its lane sections by the lane links (against s: the predecessor
            links); each road's entry lane is its step's (across a junction the id changes).
        half_width: |y| limit of the surface [m]; None: the followed lane's reach plus a margin (module
            docstring; in the route's y).

    Raises:
        RoadError: naming the file and the element (a joint where the followed lane does not continue names
            both roads and lanes and the measured gap).
    """
    return XodrSource(path).route_definition(steps, half_width)


def load_xodr_route(path: str | Path, steps: Sequence[RouteStep], half_width: float | None = None) -> Road:
    """Import a route of an .xodr file given road by road as one :class:`Road` (args:
    :func:`xodr_route_definition`).

    Raises:
        RoadError: naming the file and the element.
    """
    return XodrSource(path).route_road(steps, half_width)


class XodrSource:
    """An .xodr file parsed once, for importing many routes of it (a map follower rebuilds its route road as the
    vehicle drives on: parsing a large town takes most of a second, importing a few roads of it milliseconds).

    Attributes:
        path: the file.
        root: its parsed XML (namespaces stripped, checked as :func:`load_xodr` does).

    Raises:
        RoadError: the file cannot be read or is not OpenDRIVE.
    """

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.root = _parse_file(self.path)
        try:
            self._roads = _roads(self.root)
        except RoadError as exc:
            raise RoadError(f'{self.path}: {exc}') from None

    @property
    def road_ids(self) -> list[str]:
        """The ids of the file's roads, in file order."""
        return list(self._roads)

    def route_definition(
        self, steps: Sequence[RouteStep], half_width: float | None = None, notes: list[str] | None = None
    ) -> dict:
        """:func:`xodr_route_definition` of this file; what was accepted within a tolerance is appended to
        ``notes``."""
        if isinstance(steps, RouteStep) or not isinstance(steps, Sequence) or not steps:
            raise RoadError(f'steps: expected a non-empty sequence of RouteStep, got {_short_type(steps)}')
        for i, st in enumerate(steps):
            if not isinstance(st, RouteStep):
                raise RoadError(f'steps[{i}]: expected a RouteStep, got {_short_type(st)}')
        try:
            for st in steps:
                _check_road_id(self.root, self._roads, st.road_id)
            return _compose(
                self.path,
                self._roads,
                [(st.road_id, st.reverse) for st in steps],
                None,
                [st.lane_id for st in steps],
                half_width,
                [] if notes is None else notes,
            )
        except RoadError as exc:
            raise RoadError(f'{self.path}: {exc}') from None

    def route_road(self, steps: Sequence[RouteStep], half_width: float | None = None) -> Road:
        """:func:`load_xodr_route` of this file."""
        notes: list[str] = []
        definition = self.route_definition(steps, half_width, notes)
        try:
            road = Road.from_mapping(definition, default_name=self.path.stem)
        except RoadError as exc:
            where = _where_on_route([(st.road_id, st.reverse) for st in steps], definition, str(exc))
            raise RoadError(f'{self.path} (route {" ".join(str(s) for s in steps)}): {exc}{where}') from None
        road.warnings = tuple(notes)
        return road

    def plan_view(self, road_id: str) -> PlanView:
        """The plan view (reference line) of road ``road_id`` along its own s."""
        _check_road_id(self.root, self._roads, road_id)
        rw = f'road {road_id}'
        try:
            return PlanView(_elements(_plan_items(self._roads[road_id], rw, 0.0), rw))
        except RoadError as exc:
            raise RoadError(f'{self.path}: {exc}') from None


def _short_type(v: Any) -> str:
    return f'{type(v).__name__} {str(v)[:60]!r}'
