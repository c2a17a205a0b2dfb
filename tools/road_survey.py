"""Survey: how many roads of a map the OpenDRIVE importer imports one by one, and the map's plan-view gaps.

Every ``<road>`` of each map is imported alone with :func:`import_road` (the one place that calls the importer:
``load_xodr(path, road_id)``, the road's default lane, the driving lane next to the reference line). The failures
are grouped by kind as :mod:`route_survey` groups them (its :func:`~route_survey.error_kind`: the message without
the file, numbers and quoted ids replaced by ``#``; an exception other than RoadError is a bug of the importer:
counted as ``internal error <type>``). Roads that import with notes in ``Road.warnings`` are counted too.

Measured from the XML, independently of the importer's checks: the largest plan-view gap of the map (between the
end of each ``planView/geometry`` record, evaluated from its own ``x``, ``y``, ``hdg`` and ``length``, and the
``x``, ``y`` / ``hdg`` of the next record: position [m] and heading [rad]) and its shortest geometry record
(``length`` [m]). A record shorter than ``MIN_ELEMENT_LENGTH`` ends where it starts; one that the plan-view library
cannot evaluate on its own (bad attributes) is counted as ``unevaluated`` and its end is not compared. The largest
offset is what the gaps add up to: each record chained to the end of the one before (records shorter than
``MIN_ELEMENT_LENGTH`` skipped, as the importer merges them), the largest distance from a record's start to its
XML ``x``, ``y`` [m] (a road whose records cannot be chained is left out).

    python tools/road_survey.py tests/data/maps/*.xodr
    python tools/road_survey.py MAP.xodr --json     # one JSON object
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import xml.etree.ElementTree as ET
from collections import Counter
from dataclasses import dataclass, field

from route_survey import count_failure

from nonplanar_safety.road import RoadError
from nonplanar_safety.road.opendrive import load_xodr, xodr_road_ids
from nonplanar_safety.road.planview import wrap_angle
from nonplanar_safety.road.road_yaml import MIN_ELEMENT_LENGTH, parse_plan_view

#: Attributes of each geometry type's child element (OpenDRIVE planView/geometry).
GEOMETRY_ATTRS = {
    'line': (),
    'arc': ('curvature',),
    'spiral': ('curvStart', 'curvEnd'),
    'poly3': ('a', 'b', 'c', 'd'),
    'paramPoly3': ('aU', 'bU', 'cU', 'dU', 'aV', 'bV', 'cV', 'dV'),
}


def import_road(path: str, road_id: str) -> tuple[str, ...]:
    """Import road ``road_id`` of the map ``path`` alone (RoadError if the importer cannot); its warnings."""
    return tuple(load_xodr(path, road_id).warnings)


@dataclass(frozen=True)
class Gap:
    """The plan-view gap at the start of record ``index`` of road ``road``: position [m], heading [rad]."""

    road: str
    index: int
    position: float
    heading: float


def _record_item(geom: ET.Element) -> dict | None:
    """The road-definition item of one ``planView/geometry`` record, or None if it has no single known child."""
    kids = list(geom)
    if len(kids) != 1 or kids[0].tag not in GEOMETRY_ATTRS:
        return None
    try:
        item = {'type': kids[0].tag, **{k: float(geom.get(k, 'nan')) for k in ('x', 'y', 'hdg', 'length')}}
        item.update({k: float(kids[0].get(k, '0')) for k in GEOMETRY_ATTRS[kids[0].tag]})
    except ValueError:
        return None
    if kids[0].tag == 'paramPoly3':
        item['pRange'] = kids[0].get('pRange', 'normalized')
    return item


def _record_end(item: dict) -> tuple[float, float, float] | None:
    """(x, y, heading) at the end of one record evaluated alone from its XML start (a record shorter than
    MIN_ELEMENT_LENGTH: its start, less than its length off); None if it cannot be evaluated."""
    if 0.0 <= item['length'] < MIN_ELEMENT_LENGTH:
        return item['x'], item['y'], item['hdg']
    try:
        return parse_plan_view([item])[0].end_pose()
    except (RoadError, ValueError):
        return None


def chained_offset(items: list[dict]) -> Gap | None:
    """The largest distance [m] from a record's start, chained to the end of the records before it, to its own
    ``x``, ``y`` (``items``: one road's records, index = geometry index; records shorter than MIN_ELEMENT_LENGTH
    skipped); None if the records cannot be chained (a bad record)."""
    kept = [(k, it) for k, it in enumerate(items) if it['length'] >= MIN_ELEMENT_LENGTH]
    if len(kept) < 2:
        return None
    try:
        elements = parse_plan_view([it for _, it in kept], gap_tol=math.inf)
    except (RoadError, ValueError):
        return None
    offsets = [
        Gap('', k, math.hypot(e.x0 - it['x'], e.y0 - it['y']), abs(wrap_angle(e.hdg0 - it['hdg'])))
        for (k, it), e in zip(kept, elements, strict=True)
    ]
    return max(offsets, key=lambda g: g.position)


def plan_gaps(path: str) -> tuple[list[Gap], list[Gap], float, int]:
    """(gap at each joint of consecutive geometry records, largest chained offset per road (:func:`chained_offset`),
    shortest record length [m], unevaluated records)."""
    gaps: list[Gap] = []
    offsets: list[Gap] = []
    shortest = math.inf
    unevaluated = 0
    for road in ET.parse(path).getroot().findall('road'):
        rid = road.get('id', '')
        prev_end = None
        items: list[dict] | None = []
        for k, geom in enumerate(road.findall('planView/geometry')):
            item = _record_item(geom)
            if item is None:
                unevaluated += 1
                prev_end = items = None
                continue
            if items is not None:
                items.append(item)
            shortest = min(shortest, item['length'])
            if prev_end is not None:
                dx, dy = item['x'] - prev_end[0], item['y'] - prev_end[1]
                gaps.append(Gap(rid, k, math.hypot(dx, dy), abs(wrap_angle(item['hdg'] - prev_end[2]))))
            prev_end = _record_end(item)
            unevaluated += prev_end is None
        off = chained_offset(items) if items else None
        if off is not None:
            offsets.append(Gap(rid, off.index, off.position, off.heading))
    return gaps, offsets, shortest, unevaluated


@dataclass
class MapSurvey:
    """What one map gave: roads, roads imported (with notes), failures by kind, the plan-view figures."""

    map: str
    roads: int = 0
    imported: int = 0
    with_warnings: int = 0
    failures: Counter = field(default_factory=Counter)
    examples: dict = field(default_factory=dict)
    largest_gap: Gap | None = None
    largest_heading_gap: Gap | None = None
    largest_offset: Gap | None = None
    shortest_record: float = math.inf
    unevaluated: int = 0
    note: str = ''


def survey_map(path: str) -> MapSurvey:
    """Import every road of the map ``path`` alone and measure its plan-view gaps (module docstring)."""
    out = MapSurvey(path)
    try:
        ids = xodr_road_ids(path)
        gaps, offsets, out.shortest_record, out.unevaluated = plan_gaps(path)
    except (RoadError, ET.ParseError, OSError) as exc:
        out.note = f'map not read: {exc}'
        return out
    if gaps:
        out.largest_gap = max(gaps, key=lambda g: g.position)
        out.largest_heading_gap = max(gaps, key=lambda g: g.heading)
    if offsets:
        out.largest_offset = max(offsets, key=lambda g: g.position)
    out.roads = len(ids)
    for rid in ids:
        try:
            warnings = import_road(path, rid)
        except Exception as exc:  # a bug of the importer is a finding of the survey, not its end
            count_failure(out, exc, path, f'road {rid}')
            continue
        out.imported += 1
        out.with_warnings += bool(warnings)
    return out


def _gap_text(g: Gap | None, value: float, unit: str) -> str:
    return 'none' if g is None else f'{value:.3g} {unit} (road {g.road} / planView / geometry[{g.index}])'


def _gap_json(g: Gap | None) -> dict | None:
    return None if g is None else {'road': g.road, 'geometry': g.index, 'position': g.position, 'heading': g.heading}


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('maps', nargs='+', help='OpenDRIVE .xodr files')
    ap.add_argument('--json', action='store_true', help='print one JSON object')
    return ap


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    results = [survey_map(m) for m in args.maps]
    roads = sum(r.roads for r in results)
    imported = sum(r.imported for r in results)
    kinds = Counter()
    for r in results:
        kinds.update(r.failures)
    if args.json:
        maps = [
            {
                'map': r.map,
                'roads': r.roads,
                'imported': r.imported,
                'with_warnings': r.with_warnings,
                'failures': dict(r.failures.most_common()),
                'examples': r.examples,
                'largest_gap': _gap_json(r.largest_gap),
                'largest_heading_gap': _gap_json(r.largest_heading_gap),
                'largest_offset': _gap_json(r.largest_offset),
                'shortest_record': None if math.isinf(r.shortest_record) else r.shortest_record,
                'unevaluated': r.unevaluated,
                'note': r.note,
            }
            for r in results
        ]
        summary = {'roads': roads, 'imported': imported, 'failures': dict(kinds.most_common())}
        print(json.dumps({**summary, 'maps': maps}))
        return 0
    for r in results:
        print(
            f'{r.map}: {r.imported}/{r.roads} roads imported ({r.with_warnings} with warnings)'
            + (f' [{r.note}]' if r.note else '')
        )
        if not r.note:
            g, h, o = r.largest_gap, r.largest_heading_gap, r.largest_offset
            shortest = 'none' if math.isinf(r.shortest_record) else f'{r.shortest_record:.3g} m'
            print(f'    largest gap {_gap_text(g, g.position if g else 0.0, "m")}, ', end='')
            print(f'heading {_gap_text(h, h.heading if h else 0.0, "rad")}; shortest record {shortest}', end='')
            print(f'; largest offset {_gap_text(o, o.position if o else 0.0, "m")}', end='')
            print(f'; {r.unevaluated} unevaluated' if r.unevaluated else '')
        for kind, n in r.failures.most_common():
            print(f'    {n:4d}  {kind}')
    share = f' ({100.0 * imported / roads:.0f} %)' if roads else ''
    print(f'total: {imported} of {roads} roads imported{share}')
    for kind, n in kinds.most_common():
        print(f'  {n:4d}  {kind}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
