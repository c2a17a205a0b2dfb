"""Survey: how many random routes through a map's junctions the OpenDRIVE importer imports.

For each map, ``--routes`` routes are drawn over its lane graph (:mod:`nonplanar_safety.road.lane_graph`), seeded
(``--seed`` and the map's file name: the same routes on every run and machine): a random drivable lane at the
entry of a random road outside a junction, then a random walk, at each road's exit a random one of its
:func:`~nonplanar_safety.road.lane_graph.continuations`, until the route has driven through a junction (a road
with ``junction != -1``, or a ``junction/connection`` link of a direct junction) and onto the road after it, or
has :data:`MAX_ROADS` roads. A walk that ends at a dead end
before a junction is drawn again (at most :data:`MAX_TRIES_PER_ROUTE` times per route). Every route is driven the
way its lanes go (the lane graph's travel directions), so it may drive some roads against their s direction
(``reverse`` steps); the report counts those routes apart.

Each route is imported with :func:`import_route` (the one place that calls the importer) and the failures are
grouped by kind (``[reverse steps]`` appended for a route that drives a road against its s direction): the error
message without the file, numbers and quoted ids replaced by ``#``, cut to its first
:data:`KIND_WORDS` words (an exception other than RoadError is a bug of the importer: counted as
``internal error <type>``).

    python tools/route_survey.py tests/data/maps/*.xodr                 # 20 routes a map, seed 0
    python tools/route_survey.py MAP.xodr --routes 50 --seed 3 --json   # one JSON object
"""

from __future__ import annotations

import argparse
import json
import random
import re
import sys
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from nonplanar_safety.road import RoadError
from nonplanar_safety.road.lane_graph import continuations, lane_graph, lane_travels_forward
from nonplanar_safety.road.opendrive import load_xodr_route
from nonplanar_safety.road.road import Road
from nonplanar_safety.road.route import RouteStep
from nonplanar_safety.road.xodr_map import XodrMap, load_xodr_map

#: Most roads of one drawn route.
MAX_ROADS = 8
#: Draws of one route before the map is given up as having no route through a junction from there.
MAX_TRIES_PER_ROUTE = 50
#: Words of an error message that name its kind.
KIND_WORDS = 12


def import_route(path: str, steps: list[RouteStep]) -> Road:
    """The route ``steps`` of the map ``path`` imported as one road surface (RoadError if the importer cannot)."""
    return load_xodr_route(path, steps)


def error_kind(message: str, path: str = '') -> str:
    """The kind of an import error: the message without its file prefix ``path``, the ids of roads, junctions and
    lanes, numbers and quoted text as ``#``, parenthesised details dropped, its first :data:`KIND_WORDS` words."""
    text = message.removeprefix(path).lstrip(': ')
    text = re.sub(r'^\(road [^)]*\): ', '', text)
    text = re.sub(r'\b(road|junction|lane|lanes) [^\s:/,()]+', r'\1 #', text)
    text = re.sub(r"'[^']*'|\"[^\"]*\"", '#', text)
    while re.search(r'\([^()]*\)', text):  # the positions and headings a message quotes (nested)
        text = re.sub(r'\s*\([^()]*\)', '', text)
    text = re.sub(r'-?\d+(\.\d+)?(e[-+]?\d+)?', '#', text)
    return ' '.join(text.split()[:KIND_WORDS])


def count_failure(out, exc: Exception, path: str, example: str, suffix: str = '') -> None:
    """Count ``exc`` in ``out.failures`` by its kind (:func:`error_kind`, ``suffix`` added; an exception other than
    RoadError is an internal error of the importer) and keep the first ``example: message`` of each kind in
    ``out.examples``."""
    if isinstance(exc, RoadError):
        kind = error_kind(str(exc), path) + suffix
    else:
        kind = f'internal error {type(exc).__name__}: {error_kind(str(exc), path)}'
    out.failures[kind] += 1
    out.examples.setdefault(kind, f'{example}: {exc}')


def draw_route(xmap: XodrMap, graph, rng: random.Random) -> list[RouteStep] | None:
    """One random route through at least one junction (module docstring); None if none was found."""
    starts = sorted(
        (rid, lid)
        for rid, k, lid in graph.nodes
        if xmap.roads[rid].junction == '-1'
        and k == (0 if lane_travels_forward(xmap.roads[rid], lid) else len(xmap.roads[rid].sections) - 1)
    )
    if not starts:
        return None
    for _ in range(MAX_TRIES_PER_ROUTE):
        rid, lid = rng.choice(starts)
        steps = [RouteStep(rid, not lane_travels_forward(xmap.roads[rid], lid), lid)]
        through = False
        while len(steps) < MAX_ROADS:
            nexts = continuations(xmap, steps[-1], graph)
            if not nexts:
                break
            nxt = rng.choice(nexts)
            steps.append(nxt.step)
            in_junction = xmap.roads[nxt.step.road_id].junction != '-1'
            if not in_junction and (through or nxt.kind == 'junction'):  # a direct junction has no junction road
                return steps
            through = through or in_junction
    return None


def draw_routes(xmap: XodrMap, graph, path: str, routes: int, seed: int) -> list[list[RouteStep]]:
    """The survey's routes of the map ``path``: ``routes`` draws of :func:`draw_route` with the random generator
    seeded by (``seed``, the file name), fewer if a draw finds no route through a junction (the drawing stops)."""
    rng = random.Random(f'{seed}:{Path(path).name}')
    out = []
    for _ in range(routes):
        steps = draw_route(xmap, graph, rng)
        if steps is None:
            break
        out.append(steps)
    return out


@dataclass
class MapSurvey:
    """What one map gave: routes drawn, imported, and the failures by kind (with one example each)."""

    map: str
    drawn: int = 0
    imported: int = 0
    with_reverse: int = 0
    imported_with_reverse: int = 0
    failures: Counter = field(default_factory=Counter)
    examples: dict = field(default_factory=dict)
    note: str = ''


def survey_map(path: str, routes: int, seed: int) -> MapSurvey:
    """Draw ``routes`` routes of the map ``path`` with the seed (``seed``, file name) and import each."""
    out = MapSurvey(path)
    try:
        xmap = load_xodr_map(path)
    except RoadError as exc:
        out.note = f'map not read: {exc}'
        return out
    if not xmap.junctions:
        out.note = 'no junction'
        return out
    drawn = draw_routes(xmap, lane_graph(xmap), path, routes, seed)
    if len(drawn) < routes:
        out.note = 'no route through a junction found'
    for steps in drawn:
        out.drawn += 1
        reverse = any(s.reverse for s in steps)
        out.with_reverse += reverse
        try:
            import_route(path, steps)
        except Exception as exc:  # a bug of the importer is a finding of the survey, not its end
            count_failure(out, exc, path, ','.join(map(str, steps)), ' [reverse steps]' if reverse else '')
            continue
        out.imported += 1
        out.imported_with_reverse += reverse
    return out


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('maps', nargs='+', help='OpenDRIVE .xodr files')
    ap.add_argument('--routes', type=int, default=20, help='routes drawn per map (default 20)')
    ap.add_argument('--seed', type=int, default=0, help='random seed (default 0)')
    ap.add_argument('--json', action='store_true', help='print one JSON object')
    return ap


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if args.routes < 1:
        print('route_survey: error: --routes: expected a positive count', file=sys.stderr)
        return 2
    results = [survey_map(m, args.routes, args.seed) for m in args.maps]
    drawn = sum(r.drawn for r in results)
    imported = sum(r.imported for r in results)
    kinds = Counter()
    for r in results:
        kinds.update(r.failures)
    if args.json:
        print(
            json.dumps(
                {
                    'seed': args.seed,
                    'routes_per_map': args.routes,
                    'drawn': drawn,
                    'imported': imported,
                    'drawn_without_reverse': drawn - sum(r.with_reverse for r in results),
                    'imported_without_reverse': imported - sum(r.imported_with_reverse for r in results),
                    'failures': dict(kinds.most_common()),
                    'maps': [
                        {
                            'map': r.map,
                            'drawn': r.drawn,
                            'imported': r.imported,
                            'with_reverse': r.with_reverse,
                            'imported_with_reverse': r.imported_with_reverse,
                            'failures': dict(r.failures.most_common()),
                            'examples': r.examples,
                            'note': r.note,
                        }
                        for r in results
                    ],
                }
            )
        )
        return 0
    for r in results:
        line = f'{r.map}: {r.imported}/{r.drawn} imported ({r.with_reverse} with reverse steps, '
        print(line + f'{r.imported_with_reverse} of them imported)' + (f' [{r.note}]' if r.note else ''))
        for kind, n in r.failures.most_common():
            print(f'    {n:4d}  {kind}')
    share = f' ({100.0 * imported / drawn:.1f} %)' if drawn else ''
    print(f'total: {imported} of {drawn} routes through junctions imported{share}')
    fwd_drawn = drawn - sum(r.with_reverse for r in results)
    fwd_imported = imported - sum(r.imported_with_reverse for r in results)
    print(f'       {fwd_imported} of the {fwd_drawn} routes that drive every road along +s imported')
    for kind, n in kinds.most_common():
        print(f'  {n:4d}  {kind}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
