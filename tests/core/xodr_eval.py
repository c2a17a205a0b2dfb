"""An independent evaluation of OpenDRIVE roads from the XML, for tests: the reference line's (x, y, heading) at a
road's s and the centre of a followed lane, computed from the ``.xodr`` file with :mod:`xml.etree.ElementTree`
and scipy, sharing no code with the importer (``nonplanar_safety.road.opendrive`` / ``planview``).

Semantics (ASAM OpenDRIVE 1.6; SI units, angles in rad, counter-clockwise from the world x axis):

* ``planView/geometry``: the record with the largest ``@s <= s`` applies (the first one below its start, the last
  one beyond its end), at the local arc length ``u = s - @s`` from its start pose ``(@x, @y, @hdg)``:

  - ``line``: ``(x, y) + u (cos hdg, sin hdg)``;
  - ``arc``: the circle of curvature ``k`` through the start pose, its centre ``(x, y) + (-sin hdg, cos hdg) / k``
    (a Taylor series in ``k`` below :data:`ARC_SERIES_CURVATURE`, where the centre form cancels);
  - ``spiral``: a piece of the standard clothoid ``P(w) = a (C(w / a), sign(c) S(w / a))``, ``a = sqrt(pi / |c|)``,
    ``c = (curvEnd - curvStart) / length`` (scipy.special.fresnel), with ``w`` the arc length from the clothoid's
    inflection point (``w0 = curvStart / c`` at the record's start), moved rigidly onto the start pose; below
    :data:`SPIRAL_AS_ARC` (``|c| length^2``, the heading the curvature rate adds over the record) the arc of
    ``curvStart`` (heading exact);
  - ``poly3`` (``v(u)`` a cubic of the local ``u``) and ``paramPoly3`` (``(u(p), v(p))``, ``p`` in ``[0, 1]`` for
    ``pRange="normalized"``, ``[0, length]`` for ``"arcLength"``): s runs along the curve by its arc length
    ``A(p) = int_0^p |r'(q)| dq`` (scipy.integrate.quad), inverted with scipy.optimize.brentq. A ``poly3``'s
    arc length is ``length`` at its end (the end ``u`` is solved the same way). For a ``paramPoly3`` whose
    arc length over its parameter range ``A_end`` differs from ``@length`` (maps: up to 1.6 mm) the arc length is
    scaled by ``@length / A_end`` so that the record ends at ``r(p_end)`` at ``@s + @length``, as esmini does
    (a deviation from OpenDRIVE's text, which says both that s is the arc length and that the record is
    ``@length`` long; road/planview.py documents the readings of esmini and CARLA, and the importer follows
    esmini's: with CARLA's the comparison would differ by up to 1.6 mm at such a record's end).

* The road's length is the sum of its geometry lengths (a route's s strings roads together by those).
* ``lanes``: the lane section with the largest ``@s <= s`` applies; in it lane ``i``'s width record with the
  largest ``@sOffset <= s - section@s`` (the first one below it); ``laneOffset`` the record with the largest
  ``@s <= s`` (zero before the first one); of records starting within :data:`SAME_STATION` of each other the
  later in the file (esmini's reading; a map may write a replaced record's start again with rounding). The
  centre of lane ``i`` is at
  ``t = offset + sign(i) (sum of the widths of lanes sign(i), ..., i - sign(i) + width(i) / 2)`` (§9.3, §9.5.1).
  A lane is followed across lane sections by its ``link/successor`` (against s: ``link/predecessor``), the
  same id where it has none (§9.4).

Bad input raises :class:`XodrEvalError` naming the element (a test helper: it reads the public maps, whose
structure the importer's own tests check).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

from scipy.integrate import quad
from scipy.optimize import brentq
from scipy.special import fresnel

__all__ = ['XodrEvalError', 'XodrRoad', 'read_roads', 'wrap']

#: [1/m] below this |curvature| an arc's position is a Taylor series in the curvature (the centre form's
#: rounding error is ~1e-16 / k m; the series' truncation error k^3 u^4 / 24 is below 1e-12 m for u <= 1 km).
ARC_SERIES_CURVATURE = 1e-7
#: [rad] below this |c| length^2 a spiral is evaluated as the arc of its start curvature (position error at most
#: |c| length^3 / 6 <= 1e-10 length m), where the clothoid's inflection point is so far off that the rigid
#: transform loses digits.
SPIRAL_AS_ARC = 1e-10
#: Absolute / relative tolerances of the arc-length quadrature [m] and of its inversion in the curve parameter:
#: far below the 1 mm the tests compare to.
QUAD_EPS = 1e-12
BRENTQ_XTOL = 1e-13


class XodrEvalError(ValueError):
    """A map the evaluator cannot read (the message names the element)."""


def wrap(a: float) -> float:
    """Angle ``a`` [rad] in ``[-pi, pi)``."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _num(el: ET.Element, key: str, where: str, default: float | None = None) -> float:
    raw = el.get(key)
    if raw is None:
        if default is None:
            raise XodrEvalError(f'{where}: missing attribute {key!r}')
        return default
    try:
        value = float(raw)
    except ValueError:
        raise XodrEvalError(f'{where}.{key}: not a number: {raw!r}') from None
    if not math.isfinite(value):
        raise XodrEvalError(f'{where}.{key}: not finite: {raw!r}')
    return value


@dataclass(frozen=True)
class Cubic:
    """``a + b d + c d^2 + d d^3`` with ``d`` the distance [m] from ``start`` (a road s or an sOffset)."""

    start: float
    a: float
    b: float
    c: float
    d: float

    def __call__(self, x: float) -> float:
        u = x - self.start
        return self.a + u * (self.b + u * (self.c + u * self.d))


def _cubic(el: ET.Element, start_key: str, where: str) -> Cubic:
    return Cubic(*(_num(el, k, where, 0.0 if k != start_key else None) for k in (start_key, 'a', 'b', 'c', 'd')))


#: [m] Records of one profile whose starts are closer than this are at one station: the later in the file applies.
SAME_STATION = 1e-6


def _in_station_order(records: list[Cubic]) -> tuple[Cubic, ...]:
    """``records`` (file order) sorted by start, keeping of records that start within :data:`SAME_STATION` of the
    first of their group only the last one in the file (esmini reads records in file order, taking the last one
    whose start is at or before s)."""
    order = sorted(range(len(records)), key=lambda i: records[i].start)
    groups: list[list[int]] = []
    for i in order:
        if groups and records[i].start - records[groups[-1][0]].start < SAME_STATION:
            groups[-1].append(i)
        else:
            groups.append([i])
    return tuple(records[max(g)] for g in groups)


def _pick(records: list, at: float, left: bool = False) -> int:
    """Index of the record with the largest start ``<= at`` (``< at`` with ``left``: the one that applies just
    before ``at``); 0 if none (the first record extends below its start). ``records`` sorted by start."""
    best = 0
    for i, r in enumerate(records):
        start = r.start if isinstance(r, Cubic) else r.s
        if start < at or (start == at and not left):
            best = i
    return best


@dataclass(frozen=True)
class Geometry:
    """One ``planView/geometry`` record: start s, pose, length [m], kind and the kind's attributes."""

    s: float
    x: float
    y: float
    hdg: float
    length: float
    kind: str
    attrs: tuple[tuple[str, float | str], ...]

    def attr(self, key: str, default: float = 0.0) -> float | str:
        return dict(self.attrs).get(key, default)

    # --------------------------------------------------------------- local evaluation
    def local(self, u: float) -> tuple[float, float, float]:
        """(x, y, heading) [m, m, rad] at arc length ``u`` [m] from the record's start."""
        if self.kind == 'line':
            return self.x + u * math.cos(self.hdg), self.y + u * math.sin(self.hdg), self.hdg
        if self.kind == 'arc':
            return _arc(self.x, self.y, self.hdg, float(self.attr('curvature')), u)
        if self.kind == 'spiral':
            return self._spiral(u)
        if self.kind in ('poly3', 'paramPoly3'):
            return self._cubic_curve(u)
        raise XodrEvalError(f'geometry at s = {self.s}: <{self.kind}> is not evaluated')

    def _spiral(self, u: float) -> tuple[float, float, float]:
        k0, k1 = float(self.attr('curvStart')), float(self.attr('curvEnd'))
        c = (k1 - k0) / self.length
        hdg = self.hdg + k0 * u + 0.5 * c * u * u
        if abs(c) * self.length**2 < SPIRAL_AS_ARC:
            x, y, _ = _arc(self.x, self.y, self.hdg, k0, u)
            return x, y, hdg
        a = math.sqrt(math.pi / abs(c))
        sign = 1.0 if c > 0 else -1.0

        def clothoid(w: float) -> tuple[float, float, float]:  # standard clothoid: curvature c w, heading c w^2 / 2
            s_f, c_f = fresnel(w / a)
            return a * float(c_f), sign * a * float(s_f), 0.5 * c * w * w

        w0 = k0 / c
        px0, py0, th0 = clothoid(w0)
        px, py, _ = clothoid(w0 + u)
        rot = self.hdg - th0  # maps the clothoid's tangent at w0 onto the record's start heading
        dx, dy = px - px0, py - py0
        return (
            self.x + math.cos(rot) * dx - math.sin(rot) * dy,
            self.y + math.sin(rot) * dx + math.cos(rot) * dy,
            hdg,
        )

    def _polys(self) -> tuple[tuple[float, ...], tuple[float, ...], float]:
        """(u coefficients, v coefficients, parameter at the record's end)."""
        if self.kind == 'poly3':
            cv = tuple(float(self.attr(k)) for k in 'abcd')
            cu = (0.0, 1.0, 0.0, 0.0)
            speed = _speed(cu, cv)
            # u_end: where the arc length reaches @length (|r'| >= 1, so u_end <= length)
            p_end = brentq(lambda p: _arc_length(speed, p) - self.length, 0.0, self.length, xtol=BRENTQ_XTOL)
            return cu, cv, p_end
        cu = tuple(float(self.attr(k)) for k in ('aU', 'bU', 'cU', 'dU'))
        cv = tuple(float(self.attr(k)) for k in ('aV', 'bV', 'cV', 'dV'))
        p_range = self.attr('pRange', 'normalized')
        if p_range not in ('normalized', 'arcLength'):
            raise XodrEvalError(f'paramPoly3 at s = {self.s}: pRange {p_range!r} is neither normalized nor arcLength')
        return cu, cv, 1.0 if p_range == 'normalized' else self.length

    def _cubic_curve(self, u: float) -> tuple[float, float, float]:
        cu, cv, p_end = self._polys()
        speed = _speed(cu, cv)
        scale = _arc_length(speed, p_end) / self.length  # 1 for a poly3; the map's length vs the curve's
        target = min(max(u, 0.0), self.length) * scale
        if target <= 0.0:
            p = 0.0
        elif target >= _arc_length(speed, p_end):
            p = p_end
        else:
            p = brentq(lambda q: _arc_length(speed, q) - target, 0.0, p_end, xtol=BRENTQ_XTOL)
        lu, lv = _poly(cu, p), _poly(cv, p)
        du, dv = _dpoly(cu, p), _dpoly(cv, p)
        ch, sh = math.cos(self.hdg), math.sin(self.hdg)
        return self.x + ch * lu - sh * lv, self.y + sh * lu + ch * lv, self.hdg + math.atan2(dv, du)


def _poly(co: tuple[float, ...], p: float) -> float:
    return co[0] + p * (co[1] + p * (co[2] + p * co[3]))


def _dpoly(co: tuple[float, ...], p: float) -> float:
    return co[1] + p * (2.0 * co[2] + 3.0 * p * co[3])


def _speed(cu: tuple[float, ...], cv: tuple[float, ...]):
    return lambda p: math.hypot(_dpoly(cu, p), _dpoly(cv, p))


def _arc_length(speed, p: float) -> float:
    return quad(speed, 0.0, p, epsabs=QUAD_EPS, epsrel=QUAD_EPS, limit=200)[0]


def _arc(x: float, y: float, hdg: float, k: float, u: float) -> tuple[float, float, float]:
    """The arc of curvature ``k`` [1/m] through ``(x, y, hdg)``, at arc length ``u`` [m]."""
    if abs(k) < ARC_SERIES_CURVATURE:
        ch, sh = math.cos(hdg), math.sin(hdg)
        along, across = u - k * k * u**3 / 6.0, 0.5 * k * u * u
        return x + along * ch - across * sh, y + along * sh + across * ch, hdg + k * u
    cx, cy = x - math.sin(hdg) / k, y + math.cos(hdg) / k  # the circle's centre
    h = hdg + k * u
    return cx + math.sin(h) / k, cy - math.cos(h) / k, h


@dataclass(frozen=True)
class Lane:
    """One lane of a lane section: its id, width records (start = sOffset), and link ids (None: no link)."""

    id: int
    widths: tuple[Cubic, ...]
    predecessor: int | None
    successor: int | None


@dataclass(frozen=True)
class LaneSection:
    s: float
    lanes: dict[int, Lane]


@dataclass(frozen=True)
class XodrRoad:
    """One ``<road>`` as read from the XML: its plan view, laneOffset records and lane sections."""

    id: str
    junction: str
    declared_length: float
    geometries: tuple[Geometry, ...]
    offsets: tuple[Cubic, ...]
    sections: tuple[LaneSection, ...]

    @property
    def length(self) -> float:
        """The sum of the geometry lengths [m]."""
        return math.fsum(g.length for g in self.geometries)

    @property
    def kinds(self) -> frozenset[str]:
        return frozenset(g.kind for g in self.geometries)

    def pose(self, s: float) -> tuple[float, float, float]:
        """Reference line (x, y, heading) [m, m, rad] at road ``s`` [m]."""
        g = self.geometries[_pick(self.geometries, s)]
        return g.local(s - g.s)

    def kind_at(self, s: float) -> str:
        return self.geometries[_pick(self.geometries, s)].kind

    # --------------------------------------------------------------- lanes
    def lane_chain(self, lane_id: int, reverse: bool) -> tuple[int, ...]:
        """The followed lane's id in each lane section (s order): ``lane_id`` in the first section followed by
        the successor links (``reverse``: in the last section, followed by the predecessor links)."""
        order = range(len(self.sections) - 1, -1, -1) if reverse else range(len(self.sections))
        out, lid = [], lane_id
        for k in order:
            lane = self.sections[k].lanes.get(lid)
            if lane is None or lid == 0:
                raise XodrEvalError(f'road {self.id} / lanes / laneSection[{k}]: no lane {lid}')
            out.append(lid)
            nxt = lane.predecessor if reverse else lane.successor
            lid = lid if nxt is None else nxt
        return tuple(out[::-1] if reverse else out)

    def lane_center_t(self, s: float, chain: tuple[int, ...], left: bool = False) -> float:
        """t [m] of the followed lane's centre at road ``s`` (``left``: the limit from below s)."""
        k = _pick(self.sections, s, left)
        sec, lid = self.sections[k], chain[k]
        sign = 1 if lid > 0 else -1
        ds = s - sec.s

        def width(j: int) -> float:
            lane = sec.lanes.get(j)
            if lane is None or not lane.widths:
                raise XodrEvalError(f'road {self.id} / lanes / laneSection[{k}] / lane[{j}]: no <width> record')
            return lane.widths[_pick(lane.widths, ds, left)](ds)

        inner = math.fsum(width(j) for j in range(sign, lid, sign))
        off = self.offsets[_pick(self.offsets, s, left)] if self.offsets else None
        offset = 0.0 if off is None or off.start > s or (left and off.start >= s) else off(s)
        return offset + sign * (inner + 0.5 * width(lid))

    def lane_center(self, s: float, chain: tuple[int, ...]) -> tuple[float, float]:
        """World (x, y) [m] of the followed lane's centre at road ``s``."""
        x, y, h = self.pose(s)
        t = self.lane_center_t(s, chain)
        return x - t * math.sin(h), y + t * math.cos(h)

    def lane_center_steps(self, chain: tuple[int, ...], min_step: float) -> list[tuple[float, float, float, float]]:
        """(road s, step [m], start and end of its lane section [m]) where the followed lane's centre t jumps by
        more than ``min_step`` [m]: at lane-section starts and at width / laneOffset record starts."""
        cands = {sec.s for sec in self.sections[1:]} | {o.start for o in self.offsets}
        for k, sec in enumerate(self.sections):
            lid = chain[k]
            sign = 1 if lid > 0 else -1
            for j in range(sign, lid + sign, sign):
                cands |= {sec.s + w.start for w in sec.lanes[j].widths}
        out = []
        for s in sorted(c for c in cands if 0.0 < c < self.length):
            jump = self.lane_center_t(s, chain) - self.lane_center_t(s, chain, left=True)
            if abs(jump) > min_step:
                k = _pick(self.sections, s)
                end = self.sections[k + 1].s if k + 1 < len(self.sections) else self.length
                out.append((s, jump, self.sections[k].s, end))
        return out

    def lane_width(self, k: int, lid: int, s: float) -> float:
        """Width [m] of lane ``lid`` of lane section ``k`` at road ``s``."""
        sec = self.sections[k]
        widths = sec.lanes[lid].widths
        return widths[_pick(widths, s - sec.s)](s - sec.s)

    def section_t(self, k: int, lid: int, s: float) -> float:
        """t [m] of the centre of lane ``lid`` of lane section ``k`` at road ``s`` (``s`` may be that section's
        end)."""
        chain = tuple(lid if n == k else next(iter(sec.lanes)) for n, sec in enumerate(self.sections))
        end = self.sections[k + 1].s if k + 1 < len(self.sections) else math.inf
        return self.lane_center_t(s, chain, left=s >= end)

    def lane_change_windows(
        self, chain: tuple[int, ...], min_jump: float, zero_width: float, window
    ) -> list[tuple[float, float, float]]:
        """(start, end, distance [m]) of each lane change of the followed lane: where ``chain[k - 1]`` closes to
        (``zero_width``) zero width at section ``k``'s start and the one other lane of section ``k - 1`` that is
        linked (successor) to ``chain[k]`` does not (a merge: the window ends there), or where ``chain[k]`` opens
        from zero width beside the one other lane of section ``k`` linked (predecessor) to ``chain[k - 1]`` (a
        split: the window starts there), and the centre jumps by more than ``min_jump``. The window is
        ``window(distance)`` long (the centres' distance where both lanes are full: the section's start for a
        merge, its end for a split), as far as the section allows."""
        out = []
        for k in range(1, len(self.sections)):
            s_b = self.sections[k].s
            jump = self.lane_center_t(s_b, chain) - self.lane_center_t(s_b, chain, left=True)
            if abs(jump) <= min_jump:
                continue
            a, b = chain[k - 1], chain[k]
            prev, sec = self.sections[k - 1], self.sections[k]
            if self.lane_width(k - 1, a, s_b) <= zero_width:
                into = [
                    j for j, ln in prev.lanes.items()
                    if j not in (0, a) and ln.successor == b and self.lane_width(k - 1, j, s_b) > zero_width
                ]  # fmt: skip
                if len(into) == 1:
                    d = abs(self.section_t(k - 1, into[0], prev.s) - self.section_t(k - 1, a, prev.s))
                    out.append((max(prev.s, s_b - window(d)), s_b, d))
            elif self.lane_width(k, b, s_b) <= zero_width:
                beside = [
                    j for j, ln in sec.lanes.items()
                    if j not in (0, b) and ln.predecessor == a and self.lane_width(k, j, s_b) > zero_width
                ]  # fmt: skip
                if len(beside) == 1:
                    end = self.sections[k + 1].s if k + 1 < len(self.sections) else self.length
                    d = abs(self.section_t(k, b, end) - self.section_t(k, beside[0], end))
                    out.append((s_b, min(end, s_b + window(d)), d))
        return out


def _link(lane: ET.Element, which: str, where: str) -> int | None:
    el = lane.find(f'link/{which}')
    if el is None:
        return None
    return int(_num(el, 'id', f'{where} / link / {which}'))


def _road(el: ET.Element) -> XodrRoad:
    rid = el.get('id', '?')
    rw = f'road {rid}'
    geoms = []
    for i, g in enumerate(el.findall('planView/geometry')):
        where = f'{rw} / planView / geometry[{i}]'
        kids = list(g)
        if len(kids) != 1:
            raise XodrEvalError(f'{where}: expected one geometry child, got {len(kids)}')
        kind = kids[0].tag
        attrs: list[tuple[str, float | str]] = []
        for key, raw in kids[0].attrib.items():
            attrs.append((key, raw if key == 'pRange' else _num(kids[0], key, f'{where} / {kind}')))
        geoms.append(Geometry(*(_num(g, k, where) for k in ('s', 'x', 'y', 'hdg', 'length')), kind, tuple(attrs)))
    if not geoms:
        raise XodrEvalError(f'{rw} / planView: no <geometry>')
    lanes = el.find('lanes')
    if lanes is None:
        raise XodrEvalError(f'{rw}: no <lanes>')
    offsets = _in_station_order(
        [_cubic(o, 's', f'{rw} / lanes / laneOffset[{i}]') for i, o in enumerate(lanes.findall('laneOffset'))]
    )
    sections = []
    for k, sec in enumerate(lanes.findall('laneSection')):
        where = f'{rw} / lanes / laneSection[{k}]'
        by_id = {}
        for lane in sec.iter('lane'):
            lw = f'{where} / lane[{lane.get("id")}]'
            lid = int(_num(lane, 'id', lw))
            widths = _in_station_order(
                [_cubic(w, 'sOffset', f'{lw} / width[{i}]') for i, w in enumerate(lane.findall('width'))]
            )
            by_id[lid] = Lane(lid, widths, _link(lane, 'predecessor', lw), _link(lane, 'successor', lw))
        sections.append(LaneSection(_num(sec, 's', where), by_id))
    geoms.sort(key=lambda g: g.s)
    return XodrRoad(
        rid, el.get('junction', '-1'), _num(el, 'length', rw), tuple(geoms), tuple(offsets), tuple(sections)
    )


def read_roads(path: str | Path) -> dict[str, XodrRoad]:
    """Every ``<road>`` of an .xodr file by its id."""
    root = ET.parse(path).getroot()
    return {r.get('id', '?'): _road(r) for r in root.findall('road')}
