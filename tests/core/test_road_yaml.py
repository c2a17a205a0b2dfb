"""The road definition parser and the Road it builds: ParsedRoad holds exactly Road's constructor arguments."""

import dataclasses
import inspect

import numpy as np

from nonplanar_safety.road import BUILTIN_ROADS, Road, builtin_road_defaults
from nonplanar_safety.road.road_yaml import ParsedRoad, parse_road_mapping


def test_parsed_road_fields_are_the_road_constructor_parameters():
    params = list(inspect.signature(Road).parameters)
    assert [f.name for f in dataclasses.fields(ParsedRoad)] == params


def test_road_from_mapping_is_the_road_of_the_parsed_definition():
    mapping = BUILTIN_ROADS['banked_turn'][1](builtin_road_defaults('banked_turn'))
    parsed = parse_road_mapping(mapping, default_name='banked_turn')
    road = Road.from_mapping(mapping, default_name='banked_turn')
    assert (road.name, road.lane_width, road.lane_offset, road.half_width) == (
        parsed.name,
        parsed.lane_width,
        parsed.lane_offset,
        parsed.half_width,
    )
    assert road.definition == parsed.definition
    assert road.s_max == parsed.plan.s_end
    s = np.linspace(0.0, road.s_max, 11)
    np.testing.assert_array_equal(road.superelevation(s), parsed.superelevation.evaluate(s)[0])
    # the normalised definition round-trips
    assert Road.from_mapping(road.definition).definition == road.definition
