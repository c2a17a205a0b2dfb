"""ASAM OpenDRIVE (.xodr) import: one road, or a chain of roads along a route, as a :class:`~.road.Road`.

Sign conventions: ``docs/conventions.md`` (OpenDRIVE semantics throughout:
``s`` along the reference line, ``t`` = ``y`` positive left, superelevation positive = left edge up).

The importer translates the XML (standard-library :mod:`xml.etree.ElementTree`) into the road definition
mapping of :meth:`Road.from_mapping <nonplanar_safety.road.road.Road.from_mapping>` (the YAML format), so
every validation of the road library applies; :func:`xodr_definition` returns that mapping.

What is imported, per road of the route (all s shifted by the length of the roads before it):

* ``planView/geometry`` with ``line``, ``arc``, ``spiral``, ``poly3``, ``paramPoly3`` (the polynomial
  ones: see :mod:`~nonplanar_safety.road.planview` for what s means there);
* ``elevationProfile/elevation`` and ``lateralProfile/superelevation`` (cubic records, 1:1; a road of a
  route without records contributes a zero record at its start);
* ``lateralProfile/shape``: only a shape that is constant along s (all records at ONE s, the road start;
  the same records on every road of a route), which is what road.py's shape model h(y) allows;
* ``lanes``: ``laneOffset`` records and the ``width`` records of the lanes between the centre lane and
  the chosen lane. The lane centre ``y_c(s) = offset(s) + sign(lane) (sum of the inner lane widths +
  width(lane) / 2)`` and the lane width become the piecewise cubic ``lane_center_profile`` /
  ``lane_width_profile`` of the road (re-expanded exactly at every record start): y keeps its meaning,
  the lateral coordinate of the REFERENCE line, and :meth:`Road.lane_center_y` returns ``y_c(s)``.
  The lane id is followed across lane sections and roads by the lane ``link/successor`` (same id if no
  link). ``half_width`` (the |y| limit of the surface) is the largest |t| reached by any lane's outer
  border (all lane types), unless given.

Not supported (a :class:`RoadError` naming the element, e.g.
``road 7 / lateralProfile / shape[3]: ...``): a junction id as the chosen road; roads of a route that
do not continue end-to-start (reverse traversal); geometry types other than the five above; lane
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

import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .bounds import MAX_HALF_WIDTH, MAX_ROAD_LENGTH, MAX_XODR_BYTES, read_bounded, shown_path
from .errors import RoadError
from .road import Road
from .road_yaml import HDG_TOL, POS_TOL, parse_plan_view

__all__ = ['load_xodr', 'xodr_definition', 'xodr_road_ids', 'parse_route', 'parse_lane_id', 'XODR_PARAMS']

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
#: Most lanes in one lane section (public maps: 12). Bounds the work per section, which is lanes x samples.
MAX_LANES_PER_SECTION = 200


# --------------------------------------------------------------------------------------------------
# small helpers
# --------------------------------------------------------------------------------------------------
def _num(el: ET.Element, key: str, where: str, default: float | None = None) -> float:
    raw = el.get(key)
    if raw is None:
        if default is None:
            raise RoadError(f'{where}.{key}: missing required attribute')
        return float(default)
    try:
        v = float(raw)
    except ValueError:
        raise RoadError(f'{where}.{key}: expected a number, got {raw!r}') from None
    if not math.isfinite(v):
        raise RoadError(f'{where}.{key}: expected a finite number, got {raw!r}')
    return v


def _cubic(el: ET.Element, where: str) -> tuple[float, float, float, float]:
    return tuple(_num(el, k, where, 0.0 if k != 'a' else None) for k in 'abcd')  # type: ignore[return-value]


def _shift(coeffs, e: float) -> np.ndarray:
    """Coefficients of ``f(w + e)`` in powers of ``w`` for ``f(u) = a + b u + c u^2 + d u^3``."""
    a, b, c, d = coeffs
    return np.array([a + e * (b + e * (c + e * d)), b + e * (2.0 * c + 3.0 * d * e), c + 3.0 * d * e, d])


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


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
    try:
        root = ET.fromstring(data)
    except ET.ParseError as exc:
        line, col = exc.position
        raise RoadError(f'{shown_path(path)}: bad XML at line {line}, column {col + 1}') from None
    for el in root.iter():  # OpenDRIVE 1.8 files may declare a default XML namespace: match local names
        if isinstance(el.tag, str) and el.tag.startswith('{'):
            el.tag = el.tag.split('}', 1)[1]
    if root.tag != 'OpenDRIVE':
        raise RoadError(f'{shown_path(path)}: not an OpenDRIVE file (root element <{root.tag[:80]}>)')
    offset = root.find('header/offset')
    if offset is not None:
        for key in ('x', 'y', 'z', 'hdg'):
            if _num(offset, key, 'header / offset', 0.0) != 0.0:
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
            item[key] = _num(g, key, where)
        item['s'] += s_shift
        for key in _GEOMETRY_ATTRS[kind]:
            item[key] = _num(kids[0], key, f'{where} / {kind}', 0.0 if kind in ('poly3', 'paramPoly3') else None)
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
        s = _num(el, 's', where)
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
    recs = []
    s_values: list[float] = []
    for i, el in enumerate(shapes):
        where = f'{rw} / lateralProfile / shape[{i}]'
        s = _num(el, 's', where)
        if s_values and abs(s - s_values[0]) > 1e-9:
            raise RoadError(
                f'{where}: shape records at s = {s_values[0]:g} and s = {s:g}: a cross-section shape varying along s '
                'is not supported (road.py models one shape h(y) for the whole road)'
            )
        if not s_values and abs(s) > 1e-9:
            raise RoadError(f'{where}: the shape section starts at s = {s:g}, not at the road start: not supported')
        s_values.append(s)
        a, b, c, d = _cubic(el, where)
        recs.append({'t': _num(el, 't', where), 'a': a, 'b': b, 'c': c, 'd': d})
    recs.sort(key=lambda r: r['t'])
    return lat, recs


class _Sections:
    """The lane sections of one road: starts, lanes by id, and the lane-offset records."""

    def __init__(self, road: ET.Element, rw: str, length: float):
        lanes = road.find('lanes')
        if lanes is None:
            raise RoadError(f'{rw} / lanes: missing <lanes>')
        self.rw = rw
        self.length = length
        self.offsets = []
        for i, el in enumerate(lanes.findall('laneOffset')):
            where = f'{rw} / lanes / laneOffset[{i}]'
            self.offsets.append((_num(el, 's', where), _cubic(el, where)))
        self.sections: list[tuple[float, dict[int, ET.Element], str]] = []
        for i, sec in enumerate(lanes.findall('laneSection')):
            where = f'{rw} / lanes / laneSection[{i}]'
            s = _num(sec, 's', where)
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
                    lid = _lane_id_attr(lane, where)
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
        recs = []
        for i, w in enumerate(lane.findall('width')):
            wh = f'{where} / lane[{lid}] / width[{i}]'
            recs.append((s0 + _num(w, 'sOffset', wh, 0.0), np.array(_cubic(w, wh))))
        if not recs:
            raise RoadError(f'{where} / lane[{lid}]: no <width> record')
        recs.sort(key=lambda r: r[0])
        return recs

    def default_lane(self) -> int:
        """The driving lane next to the reference line, right side first (lane -1 on a two-way road)."""
        _, by_id, where = self.sections[0]
        driving = [lid for lid, el in by_id.items() if lid != 0 and el.get('type') == 'driving']
        if not driving:
            raise RoadError(f'{where}: no driving lane; choose one with lane=<id>')
        right = [lid for lid in driving if lid < 0]
        return max(right) if right else min(driving)

    def lane_chain(self, lid: int) -> list[int]:
        """Lane id in each section, following the lane successor links."""
        out = []
        for k, (_, by_id, where) in enumerate(self.sections):
            if lid not in by_id or lid == 0:
                known = ', '.join(str(i) for i in sorted(by_id) if i != 0)
                raise RoadError(f'{where}: lane {lid} not found (lanes: {known})')
            out.append(lid)
            succ = by_id[lid].find('link/successor')
            if succ is not None and k + 1 < len(self.sections):
                lid = _lane_id_attr(succ, f'{where} / lane[{lid}] / link / successor')
        return out

    def successor_lane(self, lid_last: int) -> int:
        succ = self.sections[-1][1][lid_last].find('link/successor')
        return (
            lid_last
            if succ is None
            else _lane_id_attr(succ, f'{self.sections[-1][2]} / lane[{lid_last}] / link / successor')
        )


def _lane_id_attr(el: ET.Element, where: str) -> int:
    raw = el.get('id')
    try:
        f = float(raw)  # type: ignore[arg-type]
        if not f.is_integer():
            raise ValueError
    except (TypeError, ValueError):
        raise RoadError(f'{where}.id: expected an integer lane id, got {raw!r}') from None
    return int(f)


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


def _lane_profiles(sec: _Sections, lanes: list[int], s_shift: float):
    """(centre records, width records, max |t| of any lane border) of one road, in route s."""
    offset = [(s, np.array(c)) for s, c in sorted(sec.offsets, key=lambda r: r[0])] or [(0.0, np.zeros(4))]
    center, width = [], []
    reach = 0.0
    for k, lid in enumerate(lanes):
        lo, hi = sec.sections[k][0], sec.section_end(k)
        sign = 1.0 if lid > 0 else -1.0
        inner = [sec.width_records(k, j) for j in range(int(sign), lid, int(sign))]
        own = sec.width_records(k, lid)
        half_own = [(st, 0.5 * co) for st, co in own]
        off_recs = [(st, co) for st, co in offset]
        signed = [[(st, sign * co) for st, co in recs] for recs in [*inner, half_own]]
        c_new = [(b + s_shift, co) for b, co in _piecewise([off_recs, *signed], lo, hi)]
        w_new = [(b + s_shift, co) for b, co in _piecewise([own], lo, hi)]
        if k > 0:
            at = np.array([lo + s_shift])
            for what, old, new in (('centre', center, c_new), ('width', width, w_new)):
                jump = new[0][1][0] - _eval_records(old, at)[0]
                if abs(jump) > _LANE_TOL:
                    raise RoadError(
                        f'{sec.sections[k][2]}: the {what} of lane {lid} (lane {lanes[k - 1]} of the previous section) '
                        f'jumps by {jump:.4g} m at s = {lo:g}'
                    )
        center += c_new
        width += w_new
        # extent of all lanes of the section (for half_width)
        _, by_id, _ = sec.sections[k]
        probe = np.linspace(lo, hi, max(2, int(hi - lo) + 2))
        for side in (1, -1):
            ids = sorted((i for i in by_id if i * side > 0), key=abs)
            edge = np.zeros_like(probe)
            for j in ids:
                recs = sec.width_records(k, j)
                edge += _eval_records(recs, probe)
            off = _eval_records(off_recs, probe)
            reach = max(reach, float(np.max(np.abs(off + side * edge))))
    return center, width, reach


def _eval_records(recs: list[tuple[float, np.ndarray]], s: np.ndarray) -> np.ndarray:
    starts = np.array([r[0] for r in recs])
    i = np.maximum(np.searchsorted(starts, s, side='right') - 1, 0)
    co = np.array([r[1] for r in recs])[i]
    u = s - starts[i]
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
        half_width: |y| limit of the surface [m]; None: the outermost lane border of the route.

    Raises:
        RoadError: naming the file and the element, for anything unsupported or malformed.
    """
    p = Path(path)
    root = _parse_file(p)
    try:
        return _definition(p, root, road_id, lane, half_width)
    except RoadError as exc:
        raise RoadError(f'{p}: {exc}') from None


def _definition(p: Path, root: ET.Element, road_id: Any, lane: Any, half_width: float | None) -> dict[str, Any]:
    roads = {r.get('id', ''): r for r in root.findall('road')}
    if not roads:
        raise RoadError('no <road> element')
    route = parse_route(road_id)
    if not route:
        if len(roads) != 1:
            raise RoadError(f'road_id: the file has {len(roads)} roads, choose one (ids: {_ids(roads)})')
        route = list(roads)
    for rid in route:
        if rid not in roads:
            junction = root.find(f"junction[@id='{rid}']") if "'" not in rid else None
            if junction is not None:
                conn = sorted({c.get('connectingRoad', '?') for c in junction.findall('connection')})
                raise RoadError(
                    f'junction {rid}: a junction is not a road; choose one of its connecting roads '
                    f'({", ".join(conn) or "none"}) or a road id ({_ids(roads)})'
                )
            raise RoadError(f'road_id: no road {rid!r} in the file (ids: {_ids(roads)})')
    lane_id = parse_lane_id(lane)
    plan: list[dict] = []
    elev: list[dict] = []
    sup: list[dict] = []
    center: list[tuple[float, np.ndarray]] = []
    width: list[tuple[float, np.ndarray]] = []
    shape_ref: list[dict] | None = None
    reach = 0.0
    s_shift = 0.0
    prev_end: tuple[float, float, float] | None = None
    for n, rid in enumerate(route):
        road = roads[rid]
        rw = f'road {rid}'
        if road.find('surface/CRG') is not None:
            raise RoadError(f'{rw} / surface / CRG[0]: OpenDRIVE CRG road surfaces are not supported')
        items = _plan_items(road, rw, s_shift)
        length = sum(it['length'] for it in items)
        if not s_shift + length <= MAX_ROAD_LENGTH:  # before anything is sized by the length (also NaN)
            raise RoadError(
                f'{rw} / planView: the route reaches {s_shift + length:.6g} m, longer than the limit of '
                f'{MAX_ROAD_LENGTH:.0f} m (the longest road the library and the RoadPatch contract handle)'
            )
        declared = road.get('length')
        if declared is not None and abs(_num(road, 'length', rw) - length) > 1e-2:
            raise RoadError(f'{rw}.length: {declared} != sum of the geometry lengths {length:.6f}')
        if prev_end is not None:
            x, y, h = items[0]['x'], items[0]['y'], items[0]['hdg']
            # end-to-start continuity of the roads of a route: the plan-view tolerances between elements
            if math.hypot(x - prev_end[0], y - prev_end[1]) > POS_TOL or abs(_wrap(h - prev_end[2])) > HDG_TOL:
                raise RoadError(
                    f'{rw}: does not continue road {route[n - 1]} end-to-start (start ({x:.3f}, {y:.3f}, hdg {h:.4f}) '
                    f'vs end ({prev_end[0]:.3f}, {prev_end[1]:.3f}, hdg {prev_end[2]:.4f})); routes must follow '
                    'each road in its own s direction (reverse traversal is not supported)'
                )
        plan += items
        prev_end = _end_pose(items, rw)
        e = _profile_records(road.find('elevationProfile'), 'elevation', rw, s_shift, length)
        lat, shape = _lateral(road, rw)
        sp = _profile_records(lat, 'superelevation', rw, s_shift, length)
        if n > 0:
            e = e or [{'s': s_shift, 'a': 0.0}]
            sp = sp or [{'s': s_shift, 'a': 0.0}]
            if shape != shape_ref:
                raise RoadError(
                    f'{rw} / lateralProfile / shape: differs from road {route[0]}: '
                    'the roads of a route must share one shape'
                )
        shape_ref = shape
        elev += e
        sup += sp
        sec = _Sections(road, rw, length)
        if n == 0:
            lane_id = sec.default_lane() if lane_id is None else lane_id
            first_lane = lane_id
        chain = sec.lane_chain(lane_id)
        c, w, r = _lane_profiles(sec, chain, s_shift)
        for name, old, new in (('lane centre', center, c), ('lane width', width, w)):
            if old:
                end = _eval_records(old, np.array([s_shift]))[0]
                start = _eval_records(new, np.array([s_shift]))[0]
                if abs(end - start) > _LANE_TOL:
                    raise RoadError(
                        f'{rw}: {name} jumps by {start - end:.4g} m from road {route[n - 1]} (lane {lane_id})'
                    )
        center += c
        width += w
        reach = max(reach, r)
        lane_id = sec.successor_lane(chain[-1])
        s_shift += length
    # OpenDRIVE leaves the profiles undefined before their first record: zero there (continuity is checked)
    for recs in (elev, sup):
        if recs and recs[0]['s'] > 1e-9:
            recs.insert(0, {'s': 0.0, 'a': 0.0})
    if half_width is None and not reach <= MAX_HALF_WIDTH:
        raise RoadError(
            f'lanes: the outermost lane border reaches |t| = {reach:.4g} m, beyond the half-width limit of '
            f'{MAX_HALF_WIDTH} m (give half_width for a narrower surface)'
        )
    name = f'{p.stem}_road{"-".join(route)}_lane{first_lane}'
    return {
        'name': name,
        'half_width': float(half_width) if half_width is not None else reach,
        'planView': plan,
        'elevationProfile': elev,
        'lateralProfile': {'superelevation': sup, 'shape': shape_ref or []},
        'lane_center_profile': _records(_dedupe(center)),
        'lane_width_profile': _records(_dedupe(width)),
    }


def _dedupe(recs: list[tuple[float, np.ndarray]]) -> list[tuple[float, np.ndarray]]:
    """Drop records with the same start as their successor (zero-length sections)."""
    out: list[tuple[float, np.ndarray]] = []
    for st, co in recs:
        if out and abs(st - out[-1][0]) < 1e-9:
            out[-1] = (st, co)
        else:
            out.append((st, co))
    return out


def _end_pose(items: list[dict], rw: str) -> tuple[float, float, float]:
    """(x, y, heading) at the end of one road's plan view (validated by :func:`~.road_yaml.parse_plan_view`)."""
    try:
        elements = parse_plan_view([{k: v for k, v in it.items() if k != 's'} for it in items])
    except RoadError as exc:
        raise RoadError(f'{rw} / planView: {exc}') from None
    return elements[-1].end_pose()


def _ids(roads: Mapping[str, Any]) -> str:
    ids = list(roads)
    return ', '.join(ids[:20]) + (f', ... ({len(ids)} roads)' if len(ids) > 20 else '')


def load_xodr(path: str | Path, road_id: Any = None, lane: Any = None, half_width: float | None = None) -> Road:
    """Import a road (or a route of roads) of an .xodr file as a :class:`Road` (args: :func:`xodr_definition`).

    Raises:
        RoadError: naming the file and the element.
    """
    p = Path(path)
    definition = xodr_definition(p, road_id, lane, half_width)
    try:
        return Road.from_mapping(definition, default_name=p.stem)
    except RoadError as exc:
        raise RoadError(f'{p} (road {",".join(parse_route(road_id)) or "?"}): {exc}') from None
