"""The lane graph of an OpenDRIVE map and routing over it: which lane a vehicle can drive into from which.

:func:`lane_graph` builds a :class:`networkx.DiGraph` from an :class:`~.xodr_map.XodrMap`:

* a node per drivable lane of each lane section, ``(road_id, section_index, lane_id)``, for the lane types in
  ``lane_types`` (``driving`` by default), with the attributes ``forward`` (the lane is driven along +s) and
  ``length`` (the section's length along the reference line [m]: the lane's own length differs by its offset
  on a curve, which is good enough for a shortest path between lanes);
* the travel direction from the road's traffic rule: with ``RHT`` lanes of negative id are driven along +s and
  lanes of positive id against it, with ``LHT`` the opposite (a lane's ``direction`` attribute of OpenDRIVE 1.8
  is not read);
* edges, each with ``weight`` (the length of the lane left, the source node's ``length``), ``kind`` and
  ``source`` (the XML element it came from, for messages):

  - ``kind='section'``: between consecutive lane sections of a road, from ``lane/link/successor`` of the
    earlier section or ``lane/link/predecessor`` of the later one;
  - ``kind='road'``: between the end sections of two roads linked by ``road/link`` (``elementType="road"``,
    ``contactPoint``), lane to lane by the lane links of the end section (``successor`` at the road's end,
    ``predecessor`` at its start);
  - ``kind='junction'``: from ``junction/connection`` (``incomingRoad``, ``connectingRoad``, ``contactPoint``)
    and its ``laneLink from -> to``, at the end of the incoming road that links to the junction. A connection
    that the connecting road's own link contradicts (its ``predecessor`` at ``contactPoint="start"``, its
    ``successor`` at ``"end"``, names another road: CommonRoad's cr2odr writes such connections, whose roads
    lie 80 m apart) gives no edge; the graph's ``contradicted`` attribute lists them (connection and link).

  A link only joins two lane ends; the edge runs from the lane that leaves the shared end to the lane that
  enters it. A link between two lanes that both leave (or both enter) the shared end joins nothing a vehicle
  can drive and gives no edge (one-way lanes drawn against the rule). Lanes without a link do not continue
  (OpenDRIVE: a lane without successor ends), also across a lane section boundary.

Routing: :func:`shortest_route` (Dijkstra over the weights), :func:`route_steps` (a given road sequence),
:func:`continuations` (the next roads after one, with the heading change) return
:class:`~.route.RouteStep` values: one per road, in driving order.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import networkx as nx

from .errors import RoadError
from .planview import wrap_angle
from .route import RouteStep
from .xodr_map import MapRoad, XodrMap

__all__ = [
    'DEFAULT_LANE_TYPES',
    'Continuation',
    'LaneNode',
    'continuations',
    'entry_node',
    'lane_graph',
    'lane_travels_forward',
    'path_steps',
    'route_length',
    'route_steps',
    'shortest_lane_path',
    'shortest_route',
]

#: Lane types a vehicle drives by default (OpenDRIVE ``lane@type``): ``driving`` and the lane types OpenDRIVE
#: gives the driving lanes of ramps and of entries / exits of a motorway (esmini's maps build whole junctions of
#: ``offRamp`` lanes). Not ``bidirectional``: a lane driven both ways has no one travel direction here.
DEFAULT_LANE_TYPES = frozenset({'driving', 'entry', 'exit', 'onRamp', 'offRamp', 'connectingRamp'})

#: A node of the lane graph: (road id, lane section index, lane id).
LaneNode = tuple[str, int, int]


@dataclass(frozen=True)
class Continuation:
    """A possible next road after a route step.

    Attributes:
        step: the next road's step (its direction and the lane at its entry).
        heading_change: the heading at the next road's exit minus the heading at the current road's exit, both
            as driven, wrapped to [-pi, pi) [rad] (positive: a left turn); the straightest continuation has the
            smallest magnitude.
        kind: the lane graph edge's kind: ``'road'`` (a road link) or ``'junction'`` (a junction connection).
        source: the XML element the link came from.
    """

    step: RouteStep
    heading_change: float
    kind: str
    source: str


def lane_travels_forward(road: MapRoad, lane_id: int) -> bool:
    """True when lane ``lane_id`` of ``road`` is driven along +s (RHT: negative ids; LHT: positive ids)."""
    return (lane_id < 0) == (road.rule == 'RHT')


def _end_section(road: MapRoad, end: str) -> int:
    return 0 if end == 'start' else len(road.sections) - 1


def _leaves(road: MapRoad, lane_id: int, end: str) -> bool:
    """The lane leaves the road through ``end`` ('start' or 'end')."""
    return lane_travels_forward(road, lane_id) == (end == 'end')


def _add(g: nx.DiGraph, u: LaneNode, v: LaneNode, kind: str, source: str) -> None:
    if u in g and v in g and u != v and not g.has_edge(u, v):
        g.add_edge(u, v, weight=g.nodes[u]['length'], kind=kind, source=source)


def _join_ends(g: nx.DiGraph, a: MapRoad, a_end: str, la: int, b: MapRoad, b_end: str, lb: int, kind, source):
    """Edge between lane ``la`` at end ``a_end`` of road a and lane ``lb`` at end ``b_end`` of road b."""
    na = (a.id, _end_section(a, a_end), la)
    nb = (b.id, _end_section(b, b_end), lb)
    if na not in g or nb not in g:
        return
    if _leaves(a, la, a_end) and not _leaves(b, lb, b_end):
        _add(g, na, nb, kind, source)
    elif not _leaves(a, la, a_end) and _leaves(b, lb, b_end):
        _add(g, nb, na, kind, source)


def lane_graph(xmap: XodrMap, lane_types: Iterable[str] = DEFAULT_LANE_TYPES) -> nx.DiGraph:
    """The lane graph of ``xmap`` (module docstring); ``lane_types`` the drivable ``lane@type`` values."""
    types = frozenset(lane_types)
    g = nx.DiGraph()
    for r in xmap.roads.values():
        for k, sec in enumerate(r.sections):
            for lid, lane in sec.lanes.items():
                if lane.type in types:
                    g.add_node((r.id, k, lid), forward=lane_travels_forward(r, lid), length=sec.length)
    # through junctions, at the incoming road's end that links to the junction (first: where a connecting road's
    # link repeats a connection, the edge names the connection, whose laneLink is what changes the lane id)
    g.graph['contradicted'] = []
    for j in xmap.junctions.values():
        for i, c in enumerate(j.connections):
            inc, con = xmap.roads[c.incoming_road], xmap.roads[c.connecting_road]
            tag, own = ('predecessor', con.predecessor) if c.contact_point == 'start' else ('successor', con.successor)
            if own is not None and own.element_type == 'road' and own.element_id != inc.id:
                g.graph['contradicted'].append(
                    f'junction {j.id} / connection[{i}] (road {inc.id} -> road {con.id} at its {c.contact_point}): '
                    f'road {con.id} / link / {tag} names road {own.element_id}'
                )
                continue
            ends = [
                end
                for ref, end in ((inc.predecessor, 'start'), (inc.successor, 'end'))
                if ref is not None and ref.element_type == 'junction' and ref.element_id == j.id
            ]
            if not ends:  # the incoming road links to the connecting road itself (esmini writes both)
                ends = [
                    end
                    for ref, end in ((inc.predecessor, 'start'), (inc.successor, 'end'))
                    if ref is not None and ref.element_type == 'road' and ref.element_id == con.id
                ]
            for end in ends:
                for k, (la, lb) in enumerate(c.lane_links):
                    src = (
                        f'junction {j.id} / connection[{i}] / laneLink[{k}] '
                        f'(road {inc.id} lane {la} -> road {con.id} lane {lb})'
                    )
                    _join_ends(g, inc, end, la, con, c.contact_point, lb, 'junction', src)
    for r in xmap.roads.values():
        rw = f'road {r.id}'
        # between lane sections
        for k in range(len(r.sections) - 1):
            here, there = r.sections[k], r.sections[k + 1]
            pairs = {(lid, s) for lid, lane in here.lanes.items() for s in lane.successors}
            pairs |= {(p, lid) for lid, lane in there.lanes.items() for p in lane.predecessors}
            for la, lb in sorted(pairs):
                src = f'{rw} / lanes / laneSection[{k}] / lane[{la}] -> laneSection[{k + 1}] / lane[{lb}]'
                a, b = (r.id, k, la), (r.id, k + 1, lb)
                if a in g and b in g and lane_travels_forward(r, la) == lane_travels_forward(r, lb):
                    _add(g, *((a, b) if lane_travels_forward(r, la) else (b, a)), 'section', src)
        # road to road
        for tag, ref, end in (('predecessor', r.predecessor, 'start'), ('successor', r.successor, 'end')):
            if ref is None or ref.element_type != 'road':
                continue
            other = xmap.roads[ref.element_id]
            sec = r.sections[_end_section(r, end)]
            for lid, lane in sec.lanes.items():
                for lb in lane.predecessors if end == 'start' else lane.successors:
                    src = f'{rw} / link / {tag} (road {other.id} {ref.contact_point}), lane {lid} -> {lb}'
                    _join_ends(g, r, end, lid, other, ref.contact_point, lb, 'road', src)
    return g


def entry_node(xmap: XodrMap, g: nx.DiGraph, road_id: str, lane_id: int, what: str = 'lane') -> LaneNode:
    """The lane graph node where a vehicle in lane ``lane_id`` enters road ``road_id`` (the first lane section if
    the lane is driven along +s, the last if against); RoadError naming ``what``, the road and the lane if the
    road is unknown, the lane is not in that section, or it is not drivable."""
    r = xmap.road(road_id)
    k = 0 if lane_travels_forward(r, lane_id) else len(r.sections) - 1
    node = (r.id, k, lane_id)
    if node not in g:
        sec = r.sections[k]
        if lane_id not in sec.lanes:
            raise RoadError(
                f'{what} {road_id}:{lane_id}: road {road_id} has no lane {lane_id} in lane section {k} '
                f'(lanes: {", ".join(str(x) for x in sec.lanes) or "none"})'
            )
        raise RoadError(
            f'{what} {road_id}:{lane_id}: lane {lane_id} of road {road_id} is of type '
            f'{sec.lanes[lane_id].type!r}, not a drivable lane type'
        )
    return node


def route_length(xmap: XodrMap, steps: Sequence[RouteStep]) -> float:
    """Length of a route [m]: the sum of its roads' lengths (each road is driven from its entry to its exit)."""
    return math.fsum(xmap.road(s.road_id).length for s in steps)


def shortest_lane_path(
    xmap: XodrMap, start: tuple[str, int], goal: tuple[str, int], graph: nx.DiGraph | None = None
) -> list[LaneNode]:
    """The lane graph nodes of the shortest path from lane ``start = (road, lane)`` to lane ``goal = (road, lane)``,
    each lane at its road's entry (as :attr:`RouteStep.lane_id <.route.RouteStep.lane_id>`), ending at the goal
    road's entry node.

    Raises:
        RoadError: unknown road, lane not in the road or not drivable (naming which end), or no path
            (naming both ends).
    """
    g = lane_graph(xmap) if graph is None else graph
    a = entry_node(xmap, g, str(start[0]), int(start[1]), 'start')
    b = entry_node(xmap, g, str(goal[0]), int(goal[1]), 'goal')
    try:
        return nx.dijkstra_path(g, a, b, weight='weight')
    except nx.NetworkXNoPath:
        raise RoadError(
            f'{xmap.path}: no drivable path from road {start[0]} lane {start[1]} to road {goal[0]} lane {goal[1]}'
        ) from None


def path_steps(xmap: XodrMap, path: Sequence[LaneNode]) -> list[RouteStep]:
    """The route steps of a lane graph path: one per road (a new step where the road id changes), its lane the
    path's first lane on that road."""
    steps: list[RouteStep] = []
    prev = None
    for rid, _k, lid in path:
        if rid != prev:
            steps.append(RouteStep(rid, not lane_travels_forward(xmap.roads[rid], lid), lid))
            prev = rid
    return steps


def shortest_route(
    xmap: XodrMap, start: tuple[str, int], goal: tuple[str, int], graph: nx.DiGraph | None = None
) -> list[RouteStep]:
    """The shortest lane route from lane ``start = (road, lane)`` to lane ``goal = (road, lane)`` (as
    :func:`shortest_lane_path`): one step per road, in driving order, the goal road the last step.

    Raises:
        RoadError: as :func:`shortest_lane_path`.
    """
    return path_steps(xmap, shortest_lane_path(xmap, start, goal, graph))


def route_steps(
    xmap: XodrMap, road_ids: Sequence[str], first_lane: int, graph: nx.DiGraph | None = None
) -> list[RouteStep]:
    """The steps of the road sequence ``road_ids`` driven from lane ``first_lane`` at the first road's entry:
    the lane is followed by the lane links inside each road and to the next road given (across a junction by
    the connection's ``laneLink``), and must reach the last road.

    Raises:
        RoadError: unknown road or lane, or the sequence is not drivable: naming the road pair where no lane
            reached continues (and the lanes that did reach the first of them).
    """
    ids = [str(r) for r in road_ids]
    if not ids:
        raise RoadError('road_id: empty route')
    for rid in ids:
        xmap.road(rid)
    g = lane_graph(xmap) if graph is None else graph
    start = entry_node(xmap, g, ids[0], int(first_lane), 'start')
    # depth-first search over (node, index into ids): stay on road ids[i] or step onto ids[i + 1]
    stack: list[tuple[LaneNode, int, tuple[LaneNode, ...]]] = [(start, 0, (start,))]
    seen = {(start, 0)}
    furthest, reached = 0, {start[2]}
    while stack:
        node, i, path = stack.pop()
        if i == len(ids) - 1:
            return path_steps(xmap, path)
        for nxt in sorted(g.successors(node), reverse=True):
            if nxt[0] == ids[i] and g.edges[node, nxt]['kind'] == 'section':
                j = i
            elif nxt[0] == ids[i + 1]:
                j = i + 1
            else:
                continue
            if (nxt, j) not in seen:
                seen.add((nxt, j))
                if j > furthest:
                    furthest, reached = j, set()
                if j == furthest:
                    reached.add(nxt[2])
                stack.append((nxt, j, (*path, nxt)))
    a, b = ids[furthest], ids[furthest + 1]
    raise RoadError(
        f'{xmap.path}: route road {a} -> road {b}: no drivable lane of road {a} continues into road {b} '
        f'(lanes of road {a} reached from lane {first_lane} of road {ids[0]}: {", ".join(map(str, sorted(reached)))})'
    )


def _exit_heading(r: MapRoad, forward: bool) -> float:
    return r.end_heading if forward else r.start_heading + math.pi


def _inside_road(g: nx.DiGraph, start: LaneNode) -> set[LaneNode]:
    """The nodes reachable from ``start`` without leaving its road (over ``section`` edges), ``start`` included."""
    frontier, inside = [start], {start}
    while frontier:
        node = frontier.pop()
        for nxt in g.successors(node):
            if nxt[0] == start[0] and g.edges[node, nxt]['kind'] == 'section' and nxt not in inside:
                inside.add(nxt)
                frontier.append(nxt)
    return inside


def continuations(xmap: XodrMap, step: RouteStep, graph: nx.DiGraph | None = None) -> list[Continuation]:
    """The possible next roads after ``step`` (every lane reachable from the step's lane inside its road and the
    links out of the road's exit), straightest first (smallest ``|heading_change|``, then by road id and lane).
    A next road whose entry lane ends inside it (no lane link reaches the road's exit section: a lane that
    opens or closes mid-road without a link, e.g. the added lane of a merge) is left out: a
    :class:`~.route.RouteStep` follows one lane through its whole road. Empty at a dead end.

    Raises:
        RoadError: unknown road or lane (as :func:`entry_node`), or ``step.reverse`` is not the direction its
            lane is driven in.
    """
    g = lane_graph(xmap) if graph is None else graph
    r = xmap.road(step.road_id)
    start = entry_node(xmap, g, step.road_id, step.lane_id, 'step')
    if step.reverse == lane_travels_forward(r, step.lane_id):
        driven, claimed = ('along', 'against') if step.reverse else ('against', 'along')
        raise RoadError(
            f'step {step}: lane {step.lane_id} of road {r.id} is driven {driven} s under rule {r.rule}, '
            f'not {claimed} it'
        )
    inside = _inside_road(g, start)
    h_out = _exit_heading(r, not step.reverse)
    out: dict[RouteStep, Continuation] = {}
    for node in sorted(inside):
        for nxt in sorted(g.successors(node)):
            e = g.edges[node, nxt]
            if e['kind'] == 'section':
                continue
            nr = xmap.roads[nxt[0]]
            fwd = lane_travels_forward(nr, nxt[2])
            exit_section = len(nr.sections) - 1 if fwd else 0
            if not any(k == exit_section for _, k, _ in _inside_road(g, nxt)):
                continue  # the lane ends inside that road (a lane without link ends): no step can follow it there
            s = RouteStep(nr.id, not fwd, nxt[2])
            out.setdefault(s, Continuation(s, wrap_angle(_exit_heading(nr, fwd) - h_out), e['kind'], e['source']))
    return sorted(out.values(), key=lambda c: (abs(c.heading_change), c.step.road_id, c.step.lane_id))
