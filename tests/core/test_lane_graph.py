"""The map model (road/xodr_map.py), the lane graph and routing (road/lane_graph.py) on public maps.

The expected edges and routes are read off the XML by hand (quoted in the comments); the LHT map is checked
against the RHT one (every edge reversed), the heading changes against the headings the XML writes.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from nonplanar_safety.road import RoadError
from nonplanar_safety.road.lane_graph import (
    DEFAULT_LANE_TYPES,
    continuations,
    lane_graph,
    route_length,
    route_steps,
    shortest_lane_path,
    shortest_route,
)
from nonplanar_safety.road.route import RouteStep
from nonplanar_safety.road.xodr_map import load_xodr_map

MAPS = Path(__file__).resolve().parents[1] / 'data' / 'maps'
THREE_WAY = MAPS / 'xodr__simple_3way_intersection.xodr'
THREE_WAY_LHT = MAPS / 'xodr__simple_3way_intersection_lht.xodr'
FABRIKSGATAN = MAPS / 'xodr__fabriksgatan.xodr'
TOWN06 = MAPS / 'CARLA__Town06.xodr'

#: Edges of the RHT 3-way map, by hand from its XML. Roads 0, 1, 2 (one section, lanes 1 and -1) meet in junction 1
#: through connecting roads 100 (road 0 end -> road 1 start), 101 (road 0 end -> road 2 start) and 102 (road 1 start
#: -> road 2 start; its lane -1 has <predecessor id="1"/>, its lane 1 <predecessor id="-1"/>). RHT: lane -1 drives
#: along +s, lane 1 against it.
THREE_WAY_EDGES = {
    (('0', 0, -1), ('100', 0, -1)),  # road 0 end -> 100 start -> road 1 start
    (('100', 0, -1), ('1', 0, -1)),
    (('1', 0, 1), ('100', 0, 1)),  # back: road 1 start (lane 1 leaves there) -> 100 end -> road 0 end
    (('100', 0, 1), ('0', 0, 1)),
    (('0', 0, -1), ('101', 0, -1)),
    (('101', 0, -1), ('2', 0, -1)),
    (('2', 0, 1), ('101', 0, 1)),
    (('101', 0, 1), ('0', 0, 1)),
    (('1', 0, 1), ('102', 0, -1)),  # road 1 lane 1 leaves at road 1's start into 102 lane -1 (the id changes)
    (('102', 0, -1), ('2', 0, -1)),
    (('2', 0, 1), ('102', 0, 1)),
    (('102', 0, 1), ('1', 0, -1)),
}


def _edges(path: Path) -> set:
    return set(lane_graph(load_xodr_map(path)).edges)


def test_three_way_lane_graph_is_the_hand_read_one():
    xmap = load_xodr_map(THREE_WAY)
    g = lane_graph(xmap)
    assert set(g.edges) == THREE_WAY_EDGES
    assert g.number_of_nodes() == 12  # 6 roads x lanes -1, 1 (lane 0 is the centre lane)
    # every edge keeps the element it came from, and its weight is the source lane's section length
    e = g.edges[('1', 0, 1), ('102', 0, -1)]
    assert e['kind'] == 'junction' and e['source'].startswith('junction 1 / connection[5] / laneLink[1]')
    assert e['weight'] == pytest.approx(100.0)
    # connecting road 102 -> road 2 is both in road 102's <successor> and in connection 4 (incomingRoad 2,
    # connectingRoad 102, contactPoint end): the edge names the connection
    assert g.edges[('102', 0, -1), ('2', 0, -1)]['source'].startswith('junction 1 / connection[4] / laneLink[0]')


def test_lht_map_drives_every_edge_the_other_way():
    # the LHT file is the RHT one with rule="LHT" on every road: each lane drives the other way
    xmap = load_xodr_map(THREE_WAY_LHT)
    assert {r.rule for r in xmap.roads.values()} == {'LHT'}
    assert _edges(THREE_WAY_LHT) == {(v, u) for u, v in THREE_WAY_EDGES}
    # and a map-wide default for roads without a rule attribute does the same to the RHT file
    assert set(lane_graph(load_xodr_map(THREE_WAY, default_rule='LHT')).edges) == {(v, u) for u, v in THREE_WAY_EDGES}


def test_shortest_routes_on_the_three_way_map():
    xmap = load_xodr_map(THREE_WAY)
    steps = shortest_route(xmap, ('0', -1), ('2', -1))
    assert steps == [RouteStep('0', False, -1), RouteStep('101', False, -1), RouteStep('2', False, -1)]
    # 100 + 13.962634015954631 + 100 (road@length of 0, 101, 2)
    assert route_length(xmap, steps) == pytest.approx(213.962634015954631, abs=1e-9)
    # road 1 driven against s in lane 1, into 102 lane -1 by connection 5's second laneLink (from="1" to="-1")
    assert shortest_route(xmap, ('1', 1), ('2', -1)) == [
        RouteStep('1', True, 1),
        RouteStep('102', False, -1),
        RouteStep('2', False, -1),
    ]
    assert shortest_route(xmap, ('1', 1), ('0', 1)) == [
        RouteStep('1', True, 1),
        RouteStep('100', True, 1),
        RouteStep('0', True, 1),
    ]


def test_fabriksgatan_four_way_junction():
    # 4 roads (0-3, one driving lane each way) meet in junction 4 through 12 one-lane connecting roads (5-16)
    xmap = load_xodr_map(FABRIKSGATAN)
    g = lane_graph(xmap)
    assert g.number_of_nodes() == 4 * 2 + 12
    assert g.number_of_edges() == 12 * 2  # into and out of every connecting road
    for rid, road in xmap.roads.items():
        if road.junction == '4':
            assert g.in_degree((rid, 0, -1)) == 1 and g.out_degree((rid, 0, -1)) == 1, rid
    # road 0 has its junction at its start (<predecessor elementType="junction" elementId="4"/>): lane 1 leaves
    # there; connection 0 (incomingRoad 0, connectingRoad 8, laneLink 1 -> -1); road 8's successor is road 1 start
    steps = shortest_route(xmap, ('0', 1), ('1', -1))
    assert steps == [RouteStep('0', True, 1), RouteStep('8', False, -1), RouteStep('1', False, -1)]
    lengths = {r.get('id'): float(r.get('length')) for r in ET.parse(FABRIKSGATAN).getroot().iter('road')}
    assert route_length(xmap, steps) == pytest.approx(lengths['0'] + lengths['8'] + lengths['1'], abs=1e-9)
    # from road 0 lane 1 the junction leads to roads 1, 2, 3 through 8, 9, 10 (connections 0, 1, 2)
    # road 8 -> road 1 is only in road 8's <successor elementType="road" elementId="1" contactPoint="start"/>
    e = g.edges[('8', 0, -1), ('1', 0, -1)]
    assert e['kind'] == 'road' and e['source'] == 'road 8 / link / successor (road 1 start), lane -1 -> -1'
    nexts = continuations(xmap, steps[0], g)
    assert sorted(c.step.road_id for c in nexts) == ['10', '8', '9']
    assert all(c.kind == 'junction' for c in nexts)


def test_continuations_heading_change_against_the_xml():
    # road 0 (a line, hdg 0) ends at junction 1; connecting road 100 turns right into road 1 (start hdg
    # -1.0471975567816514 in the XML), 101 left into road 2 (hdg 1.047197556781651). The heading change is the
    # connecting road's exit heading (spiral, arc, spiral) minus road 0's: it must equal the outgoing road's
    # heading up to the spirals' curvStart of 1e-9 1/m over 5.6 m (6e-9 rad): 1e-6 rad.
    xmap = load_xodr_map(THREE_WAY)
    root = ET.parse(THREE_WAY).getroot()
    hdg = {r.get('id'): float(r.find('planView/geometry').get('hdg')) for r in root.iter('road')}
    nexts = continuations(xmap, RouteStep('0', False, -1))
    by_road = {c.step.road_id: c for c in nexts}
    assert set(by_road) == {'100', '101'}
    assert by_road['100'].heading_change == pytest.approx(hdg['1'] - hdg['0'], abs=1e-6)
    assert by_road['101'].heading_change == pytest.approx(hdg['2'] - hdg['0'], abs=1e-6)
    assert by_road['100'].step == RouteStep('100', False, -1)
    # at a dead end (road 2's end has no link) there is no continuation
    assert continuations(xmap, RouteStep('2', False, -1)) == []
    with pytest.raises(RoadError, match=r'step 0\(rev\):-1: lane -1 of road 0 is driven along s under rule RHT'):
        continuations(xmap, RouteStep('0', True, -1))


def test_route_steps_follows_a_given_road_sequence():
    xmap = load_xodr_map(THREE_WAY)
    assert route_steps(xmap, ['1', '102', '2'], 1) == [
        RouteStep('1', True, 1),
        RouteStep('102', False, -1),
        RouteStep('2', False, -1),
    ]
    with pytest.raises(RoadError, match=r'route road 0 -> road 102: no drivable lane of road 0 continues'):
        route_steps(xmap, ['0', '102'], -1)
    with pytest.raises(RoadError, match=r'route road 101 -> road 1: .*lanes of road 101 reached from lane -1'):
        route_steps(xmap, ['0', '101', '1'], -1)
    with pytest.raises(RoadError, match=r"no road '77' in the map"):
        route_steps(xmap, ['0', '77'], -1)


def test_routing_errors_name_the_ends(tmp_path):
    xmap = load_xodr_map(THREE_WAY)
    with pytest.raises(RoadError, match=r'no drivable path from road 0 lane -1 to road 0 lane 1'):
        shortest_route(xmap, ('0', -1), ('0', 1))  # road 2's end is a dead end, no U-turn
    with pytest.raises(RoadError, match=r"no road '9' in the map \(roads: 0, 1, 2, 100, 101, 102\)"):
        shortest_route(xmap, ('9', -1), ('2', -1))
    with pytest.raises(RoadError, match=r'goal 2:-3: road 2 has no lane -3 in lane section 0 \(lanes: -1, 1\)'):
        shortest_route(xmap, ('0', -1), ('2', -3))
    # a lane of a type not driven (Town06 road 5 lane 1 is a shoulder), or not in the chosen set
    with pytest.raises(RoadError, match=r"start 5:1: lane 1 of road 5 is of type 'shoulder'"):
        shortest_lane_path(load_xodr_map(TOWN06), ('5', 1), ('5', -1))
    assert 'driving' in DEFAULT_LANE_TYPES
    with pytest.raises(RoadError, match=r"of type 'driving', not a drivable lane type"):
        shortest_route(xmap, ('0', -1), ('2', -1), lane_graph(xmap, lane_types={'offRamp'}))


@pytest.mark.parametrize(
    ('old', 'new', 'message'),
    [
        (
            '<successor elementType="junction" elementId="1"/>',
            '<successor elementType="junction"/>',
            r'road 0 / link / successor.elementId: missing required attribute',
        ),
        (
            '<predecessor elementType="road" elementId="0" contactPoint="end"/>',
            '<predecessor elementType="road" elementId="0" contactPoint="middle"/>',
            r"road 100 / link / predecessor.contactPoint: expected 'start' or 'end', got 'middle'",
        ),
        (
            '<predecessor elementType="road" elementId="0" contactPoint="end"/>',
            '<predecessor elementType="road" elementId="0"/>',
            r'road 100 / link / predecessor.contactPoint: missing \(required for a link to a road\)',
        ),
        (
            '<successor elementType="junction" elementId="1"/>',
            '<successor elementType="crossing" elementId="1"/>',
            r"road 0 / link / successor.elementType: expected 'road' or 'junction', got 'crossing'",
        ),
        (
            '<road id="0" junction="-1" length="100">',
            '<road id="0" junction="-1" length="abc">',
            r"road 0.length: expected a number, got 'abc'",
        ),
        (
            '<laneLink from="-1" to="1"/>',
            '<laneLink from="-1" to="x"/>',
            r'junction 1 / connection\[5\] / laneLink\[0\].to: expected an integer lane id',
        ),
        (
            '<road id="1" junction="-1" length="100">',
            '<road id="0" junction="-1" length="100">',
            r'road 0: duplicate road id',
        ),
        (
            '<road id="0" junction="-1" length="100">',
            '<road id="0" junction="-1" length="100" rule="UK">',
            r"road 0.rule: expected 'RHT' or 'LHT', got 'UK'",
        ),
        ('</OpenDRIVE>', '<road>', r'bad XML at line \d+, column \d+'),
    ],
)
def test_malformed_map_names_the_element(tmp_path, old, new, message):
    text = THREE_WAY.read_text()
    assert old in text
    bad = tmp_path / 'bad.xodr'
    bad.write_text(text.replace(old, new, 1))
    with pytest.raises(RoadError, match=message) as info:
        load_xodr_map(bad)
    assert str(info.value).startswith(str(bad))


def test_links_to_unknown_elements_are_dropped_and_named(tmp_path):
    text = THREE_WAY.read_text().replace(
        '<successor elementType="road" elementId="1" contactPoint="start"/>',
        '<successor elementType="road" elementId="41" contactPoint="start"/>',
        1,
    )
    odd = tmp_path / 'odd.xodr'
    odd.write_text(text)
    xmap = load_xodr_map(odd)
    assert xmap.dropped == ("road 100 / link / successor.elementId: no road '41'",)
    assert xmap.roads['100'].successor is None
    # road 100 still reaches road 1: junction 1 / connection[0] (incomingRoad 1, connectingRoad 100) joins them
    g = lane_graph(xmap)
    assert set(g.edges) == THREE_WAY_EDGES
    assert g.edges[('100', 0, -1), ('1', 0, -1)]['source'].startswith('junction 1 / connection[0] / laneLink[0]')
    # a connection to an unknown road is dropped with its links: road 1 lane 1 no longer enters road 100
    odd.write_text(text.replace('connectingRoad="100"', 'connectingRoad="400"', 1))
    xmap = load_xodr_map(odd)
    assert xmap.dropped[1:] == ("junction 1 / connection[0].connectingRoad: no road '400'",)
    assert set(lane_graph(xmap).edges) == THREE_WAY_EDGES - {
        (('100', 0, -1), ('1', 0, -1)),
        (('1', 0, 1), ('100', 0, 1)),
    }


def test_a_connection_its_connecting_road_contradicts_gives_no_edge(tmp_path):
    """A connection from road 2 into road 100's start, where road 100's own predecessor link names road 0 (the two
    roads do not meet: CommonRoad's cr2odr writes such connections). Its laneLink 1 -> -1 joins a lane that
    leaves road 2 at the junction to one that enters road 100 there, so without the check it would be an edge."""
    old = (
        '<connection incomingRoad="0" id="1" contactPoint="start" connectingRoad="100">\n'
        '            <laneLink from="-1" to="-1"/>\n'
        '            <laneLink from="1" to="1"/>'
    )
    text = THREE_WAY.read_text()
    assert old in text
    odd = tmp_path / 'contradicted.xodr'
    odd.write_text(
        text.replace(
            old,
            '<connection incomingRoad="2" id="1" contactPoint="start" connectingRoad="100">\n'
            '            <laneLink from="1" to="-1"/>',
        )
    )
    g = lane_graph(load_xodr_map(odd))
    assert (('2', 0, 1), ('100', 0, -1)) not in g.edges
    # road 100's own links still join it to roads 0 and 1 (connection 1 only repeated them)
    assert set(g.edges) == THREE_WAY_EDGES
    assert g.graph['contradicted'] == [
        'junction 1 / connection[1] (road 2 -> road 100 at its start): road 100 / link / predecessor names road 0'
    ]
    assert lane_graph(load_xodr_map(THREE_WAY)).graph['contradicted'] == []


def test_unreadable_map_is_a_road_error(tmp_path):
    with pytest.raises(RoadError, match='cannot read OpenDRIVE file'):
        load_xodr_map(tmp_path / 'missing.xodr')
    with pytest.raises(RoadError, match='not an OpenDRIVE file'):
        (tmp_path / 'x.xodr').write_text('<osm/>')
        load_xodr_map(tmp_path / 'x.xodr')


def test_town06_map_and_graph():
    # CARLA Town06 (3 MB): counts of <road>, <junction>; every connecting road's driving lane reached and left
    xmap = load_xodr_map(TOWN06)
    root = ET.parse(TOWN06).getroot()
    assert len(xmap.roads) == len(root.findall('road')) == 200
    assert len(xmap.junctions) == len(root.findall('junction')) == 23
    assert xmap.dropped == ()
    g = lane_graph(xmap)
    in_junction = [n for n in g.nodes if xmap.roads[n[0]].junction != '-1']
    assert in_junction
    dead = [n for n in in_junction if g.in_degree(n) == 0 or g.out_degree(n) == 0]
    assert not dead, dead[:5]
    # headings: a road's start heading is its first geometry's hdg
    for r in root.iter('road'):
        assert xmap.roads[r.get('id')].start_heading == float(r.find('planView/geometry').get('hdg'))
    assert all(math.isfinite(r.end_heading) for r in xmap.roads.values())
