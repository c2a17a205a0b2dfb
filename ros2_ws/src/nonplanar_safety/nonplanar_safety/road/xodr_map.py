"""The topology of a whole OpenDRIVE (.xodr) map: roads, their links, lane sections, lanes, junctions.

:func:`load_xodr_map` reads what routing needs (:mod:`~nonplanar_safety.road.lane_graph` builds the lane graph
from it), not the surface (the surface of a route is :func:`~nonplanar_safety.road.opendrive.load_xodr`'s):

* ``road``: ``id``, ``length``, ``junction`` (``-1`` outside a junction), ``rule`` (``RHT`` / ``LHT``);
  ``link/predecessor`` and ``link/successor`` (``elementType`` road | junction, ``elementId``, ``contactPoint``);
  the heading of the reference line at the road's start and end (from ``planView/geometry``);
* ``lanes/laneSection``: ``s``; each ``lane``'s ``id``, ``type`` and ``link/predecessor`` / ``link/successor``
  ids (several of each are kept: OpenDRIVE 1.7 allows them at splits and merges);
* ``junction``: ``id``, ``type``; each ``connection``'s ``incomingRoad``, ``connectingRoad`` (``linkedRoad`` in a
  direct junction), ``contactPoint`` and ``laneLink`` ``from`` -> ``to``.

Where this deviates from the OpenDRIVE text: a road without a ``rule`` attribute takes ``default_rule``
(OpenDRIVE's default is RHT, which is the default here too); OpenDRIVE has no map-wide rule in ``header``.
A road link or junction connection that names a road or junction the map does not have (public maps have them,
e.g. esmini's ``stationary_objects.xodr``) is dropped, not an error: the map stays usable without it, and
:attr:`XodrMap.dropped` names each dropped element.

Bad input is a :class:`~.errors.RoadError` naming the file and the element (e.g.
``map.xodr: road 42 / link / successor.contactPoint: expected 'start' or 'end', got 'middle'``): an unreadable or
too large file (:func:`~.bounds.read_bounded`, :data:`~.bounds.MAX_XODR_BYTES`), malformed XML (line and column),
a missing or non-numeric attribute, an attribute value outside its choices, duplicate road / junction / lane ids.
"""

from __future__ import annotations

import dataclasses
import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .bounds import MAX_XODR_BYTES, read_bounded, shown_path
from .errors import RoadError
from .xodr_attrs import lane_id_attr, number_attr, parse_xml

__all__ = [
    'CONTACT_POINTS',
    'ELEMENT_TYPES',
    'TRAFFIC_RULES',
    'Connection',
    'Junction',
    'Lane',
    'LaneSection',
    'LinkRef',
    'MapRoad',
    'XodrMap',
    'load_xodr_map',
    'parse_xodr_map',
]

#: ``link/predecessor|successor@elementType`` values.
ELEMENT_TYPES = ('road', 'junction')
#: ``contactPoint`` values: the start (s = 0) or the end (s = length) of the linked road.
CONTACT_POINTS = ('start', 'end')
#: ``road@rule`` values: right-hand traffic (negative lane ids drive along +s) or left-hand traffic.
TRAFFIC_RULES = ('RHT', 'LHT')
#: Samples of a poly3 element to find the u of its end by arc length (heading at the end: enough for the
#: heading change a caller compares, < 1e-4 rad on the public maps' poly3 records, which have |v'| < 0.1).
_POLY3_SAMPLES = 257
#: How far a lane section may start beyond its road's length [m]: rounding of the written numbers (the importer
#: checks the surface itself; this model only needs the section order).
_SECTION_S_TOL = 1e-6


@dataclass(frozen=True)
class LinkRef:
    """One ``link/predecessor`` or ``link/successor`` of a road.

    Attributes:
        element_type: ``'road'`` or ``'junction'``.
        element_id: the linked road's or junction's id.
        contact_point: ``'start'`` or ``'end'`` of the linked road; None for a junction (or when absent).
    """

    element_type: str
    element_id: str
    contact_point: str | None


@dataclass(frozen=True)
class Lane:
    """One lane of a lane section: ``id`` (nonzero; 0 the centre lane is not kept), ``type`` (e.g. ``driving``),
    and the ids of its linked lanes in the previous / next lane section or road (empty when none)."""

    id: int
    type: str
    predecessors: tuple[int, ...]
    successors: tuple[int, ...]


@dataclass(frozen=True)
class LaneSection:
    """A lane section: its start ``s`` [m], its end ``s_end`` [m] (the next section's start or the road length)
    and its lanes (centre lane excluded) by id."""

    s: float
    s_end: float
    lanes: Mapping[int, Lane]

    @property
    def length(self) -> float:
        """Length of the section along the reference line [m]."""
        return self.s_end - self.s


@dataclass(frozen=True)
class MapRoad:
    """One ``road`` of the map.

    Attributes:
        id: ``road@id``.
        length: ``road@length`` [m].
        junction: ``road@junction`` (``'-1'`` outside a junction).
        rule: ``'RHT'`` or ``'LHT'``.
        predecessor, successor: the road's ``link`` records (None when absent).
        sections: the lane sections, by increasing s.
        start_heading, end_heading: heading of the reference line at s = 0 and s = length [rad], along +s.
    """

    id: str
    length: float
    junction: str
    rule: str
    predecessor: LinkRef | None
    successor: LinkRef | None
    sections: tuple[LaneSection, ...]
    start_heading: float
    end_heading: float


@dataclass(frozen=True)
class Connection:
    """One ``junction/connection``: the incoming road, the connecting road (``linkedRoad`` in a direct junction),
    the connecting road's end at the incoming road (``contactPoint``), and the ``laneLink`` pairs
    (lane of the incoming road, lane of the connecting road)."""

    id: str
    incoming_road: str
    connecting_road: str
    contact_point: str
    lane_links: tuple[tuple[int, int], ...]


@dataclass(frozen=True)
class Junction:
    """One ``junction``: ``id``, ``type`` (``default``, ``direct``, ...) and its connections."""

    id: str
    type: str
    connections: tuple[Connection, ...]


@dataclass(frozen=True)
class XodrMap:
    """The topology of an OpenDRIVE map: its roads and junctions by id, the file it came from (for messages and
    for importing a route's surface), and the links to unknown roads or junctions that were dropped (one message
    naming the element each)."""

    path: str
    roads: Mapping[str, MapRoad]
    junctions: Mapping[str, Junction]
    dropped: tuple[str, ...] = ()

    def road(self, road_id: str) -> MapRoad:
        """The road ``road_id``; RoadError naming it (and a few known ids) if the map has none."""
        try:
            return self.roads[road_id]
        except KeyError:
            known = ', '.join(list(self.roads)[:10]) + (', ...' if len(self.roads) > 10 else '')
            raise RoadError(f'{self.path}: no road {road_id!r} in the map (roads: {known})') from None


# --------------------------------------------------------------------------------------------------
# attribute parsing (numbers and lane ids: xodr_attrs)
# --------------------------------------------------------------------------------------------------
def _attr(el: ET.Element, key: str, where: str) -> str:
    raw = el.get(key)
    if raw is None or not raw.strip():
        raise RoadError(f'{where}.{key}: missing required attribute')
    return raw.strip()


def _choice(el: ET.Element, key: str, where: str, choices: tuple[str, ...], default: str | None = None) -> str | None:
    raw = el.get(key)
    if raw is None:
        return default
    if raw not in choices:
        raise RoadError(f'{where}.{key}: expected {" or ".join(repr(c) for c in choices)}, got {raw[:40]!r}')
    return raw


# --------------------------------------------------------------------------------------------------
# elements
# --------------------------------------------------------------------------------------------------
def _link(link: ET.Element | None, tag: str, rw: str) -> LinkRef | None:
    el = None if link is None else link.find(tag)
    if el is None:
        return None
    where = f'{rw} / link / {tag}'
    kind = _choice(el, 'elementType', where, ELEMENT_TYPES)
    if kind is None:
        raise RoadError(f'{where}.elementType: missing required attribute')
    cp = _choice(el, 'contactPoint', where, CONTACT_POINTS)
    if kind == 'road' and cp is None:
        raise RoadError(f'{where}.contactPoint: missing (required for a link to a road)')
    return LinkRef(kind, _attr(el, 'elementId', where), cp if kind == 'road' else None)


def _heading_at_end(geo: ET.Element, where: str) -> float:
    """Heading [rad] at the end of one ``planView/geometry`` record (along +s)."""
    hdg = number_attr(geo, 'hdg', where)
    length = number_attr(geo, 'length', where)
    kids = list(geo)
    if not kids:
        raise RoadError(f'{where}: no geometry type child')
    kind, el = kids[0].tag, kids[0]
    w = f'{where} / {kind}'
    if kind == 'line':
        return hdg
    if kind == 'arc':
        return hdg + number_attr(el, 'curvature', w) * length
    if kind == 'spiral':
        k0, k1 = number_attr(el, 'curvStart', w), number_attr(el, 'curvEnd', w)
        return hdg + 0.5 * (k0 + k1) * length
    if kind == 'poly3':
        b, c, d = (number_attr(el, k, w, 0.0) for k in 'bcd')
        # u of the end: arc length sqrt(1 + v'(u)^2) integrated (trapezoid) up to `length`, u sampled on
        # [0, 2 length] (MAX_POLY_SPEED of bounds.py: no accepted poly3 is longer than twice its u range)
        u = np.linspace(0.0, 2.0 * length, _POLY3_SAMPLES)
        speed = np.hypot(1.0, b + 2.0 * c * u + 3.0 * d * u * u)
        arc = np.concatenate(([0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(u))))
        u_end = float(np.interp(length, arc, u))
        return hdg + math.atan(b + 2.0 * c * u_end + 3.0 * d * u_end * u_end)
    if kind == 'paramPoly3':
        p_range = _choice(el, 'pRange', w, ('arcLength', 'normalized'), 'normalized')
        p = length if p_range == 'arcLength' else 1.0
        bu, cu, du_, bv, cv, dv_ = (number_attr(el, k, w, 0.0) for k in ('bU', 'cU', 'dU', 'bV', 'cV', 'dV'))
        du = bu + 2.0 * cu * p + 3.0 * du_ * p * p
        dv = bv + 2.0 * cv * p + 3.0 * dv_ * p * p
        if du == 0.0 and dv == 0.0:
            raise RoadError(f'{w}: zero tangent at the end of the curve')
        return hdg + math.atan2(dv, du)
    raise RoadError(f'{where}: <{kind}> geometry is not supported')


def _headings(road: ET.Element, rw: str) -> tuple[float, float]:
    geos = road.findall('planView/geometry')
    if not geos:
        raise RoadError(f'{rw} / planView: no <geometry> element')
    return number_attr(geos[0], 'hdg', f'{rw} / planView / geometry[0]'), _heading_at_end(
        geos[-1], f'{rw} / planView / geometry[{len(geos) - 1}]'
    )


def _lane(el: ET.Element, where: str) -> Lane:
    lid = lane_id_attr(el, 'id', where)
    where = f'{where.rsplit(" / ", 1)[0]} / lane[{lid}]'
    link = el.find('link')
    pred: list[int] = []
    succ: list[int] = []
    if link is not None:
        for i, p in enumerate(link.findall('predecessor')):
            pred.append(lane_id_attr(p, 'id', f'{where} / link / predecessor[{i}]'))
        for i, s in enumerate(link.findall('successor')):
            succ.append(lane_id_attr(s, 'id', f'{where} / link / successor[{i}]'))
    return Lane(lid, el.get('type', 'none'), tuple(pred), tuple(succ))


def _sections(road: ET.Element, rw: str, length: float) -> tuple[LaneSection, ...]:
    secs = road.findall('lanes/laneSection')
    if not secs:
        raise RoadError(f'{rw} / lanes: no <laneSection>')
    starts = []
    for k, sec in enumerate(secs):
        where = f'{rw} / lanes / laneSection[{k}]'
        s = number_attr(sec, 's', where)
        if starts and s < starts[-1]:
            raise RoadError(f'{where}.s: lane sections must have increasing s ({s:g} < {starts[-1]:g})')
        if s > length + _SECTION_S_TOL:
            raise RoadError(f'{where}.s: {s:g} is beyond the end of the road ({length:g} m)')
        starts.append(s)
    out = []
    for k, sec in enumerate(secs):
        where = f'{rw} / lanes / laneSection[{k}]'
        lanes: dict[int, Lane] = {}
        for side in ('left', 'right'):
            for i, el in enumerate(sec.findall(f'{side}/lane')):
                lane = _lane(el, f'{where} / {side} / lane[{i}]')
                if lane.id == 0:
                    continue
                if lane.id in lanes:
                    raise RoadError(f'{where} / lane[{lane.id}]: duplicate lane id')
                lanes[lane.id] = lane
        s_end = starts[k + 1] if k + 1 < len(starts) else length
        out.append(LaneSection(starts[k], s_end, dict(sorted(lanes.items()))))
    return tuple(out)


def _road(el: ET.Element, default_rule: str) -> MapRoad:
    rid = _attr(el, 'id', 'road')
    rw = f'road {rid}'
    length = number_attr(el, 'length', rw)
    if length <= 0.0:
        raise RoadError(f'{rw}.length: expected a positive length, got {length:g}')
    rule = _choice(el, 'rule', rw, TRAFFIC_RULES, default_rule)
    link = el.find('link')
    h0, h1 = _headings(el, rw)
    return MapRoad(
        id=rid,
        length=length,
        junction=(el.get('junction') or '-1').strip(),
        rule=rule,
        predecessor=_link(link, 'predecessor', rw),
        successor=_link(link, 'successor', rw),
        sections=_sections(el, rw, length),
        start_heading=h0,
        end_heading=h1,
    )


def _junction(el: ET.Element) -> Junction:
    jid = _attr(el, 'id', 'junction')
    jw = f'junction {jid}'
    conns = []
    for i, c in enumerate(el.findall('connection')):
        where = f'{jw} / connection[{i}]'
        connecting = c.get('connectingRoad') or c.get('linkedRoad')
        if connecting is None or not connecting.strip():
            raise RoadError(f'{where}.connectingRoad: missing required attribute (or linkedRoad)')
        cp = _choice(c, 'contactPoint', where, CONTACT_POINTS)
        if cp is None:
            raise RoadError(f'{where}.contactPoint: missing required attribute')
        links = tuple(
            (lane_id_attr(ll, 'from', f'{where} / laneLink[{k}]'), lane_id_attr(ll, 'to', f'{where} / laneLink[{k}]'))
            for k, ll in enumerate(c.findall('laneLink'))
        )
        conns.append(Connection(c.get('id', str(i)), _attr(c, 'incomingRoad', where), connecting.strip(), cp, links))
    return Junction(jid, el.get('type', 'default'), tuple(conns))


def _drop_unknown(roads: dict[str, MapRoad], junctions: dict[str, Junction]) -> list[str]:
    """Drop the links and connections to unknown roads / junctions (module docstring); their messages."""
    dropped = []
    for r in list(roads.values()):
        for tag in ('predecessor', 'successor'):
            ref = getattr(r, tag)
            if ref is not None and ref.element_id not in (roads if ref.element_type == 'road' else junctions):
                dropped.append(f'road {r.id} / link / {tag}.elementId: no {ref.element_type} {ref.element_id!r}')
                r = dataclasses.replace(r, **{tag: None})
        roads[r.id] = r
    for j in list(junctions.values()):
        kept = []
        for i, c in enumerate(j.connections):
            bad = [
                k
                for k, rid in (('incomingRoad', c.incoming_road), ('connectingRoad', c.connecting_road))
                if rid not in roads
            ]
            for key in bad:
                rid = c.incoming_road if key == 'incomingRoad' else c.connecting_road
                dropped.append(f'junction {j.id} / connection[{i}].{key}: no road {rid!r}')
            if not bad:
                kept.append(c)
        junctions[j.id] = dataclasses.replace(j, connections=tuple(kept))
    return dropped


def parse_xodr_map(root: ET.Element, path: str = '<xml>', default_rule: str = 'RHT') -> XodrMap:
    """The map of the parsed OpenDRIVE document ``root`` (``path`` names it in messages)."""
    if default_rule not in TRAFFIC_RULES:
        raise RoadError(f'default_rule: expected RHT or LHT, got {default_rule!r}')
    if root.tag != 'OpenDRIVE':
        raise RoadError(f'{path}: not an OpenDRIVE file (root element <{root.tag[:80]}>)')
    roads: dict[str, MapRoad] = {}
    junctions: dict[str, Junction] = {}
    try:
        for el in root.findall('road'):
            r = _road(el, default_rule)
            if r.id in roads:
                raise RoadError(f'road {r.id}: duplicate road id')
            roads[r.id] = r
        for el in root.findall('junction'):
            j = _junction(el)
            if j.id in junctions:
                raise RoadError(f'junction {j.id}: duplicate junction id')
            junctions[j.id] = j
        if not roads:
            raise RoadError('no <road> element')
    except RoadError as exc:
        raise RoadError(f'{path}: {exc}') from None
    dropped = _drop_unknown(roads, junctions)
    return XodrMap(path, roads, junctions, tuple(dropped))


def load_xodr_map(path: str | Path, default_rule: str = 'RHT') -> XodrMap:
    """The map of the OpenDRIVE file ``path`` (module docstring; RoadError naming the file and element)."""
    name = shown_path(path)
    data = read_bounded(path, MAX_XODR_BYTES, 'OpenDRIVE file')
    return parse_xodr_map(parse_xml(data, name), name, default_rule)
