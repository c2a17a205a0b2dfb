"""The road patch's surface arrays are listed once per layer, and the lists agree.

The contract (:data:`nonplanar_msgs_py.codecs.ROAD_PATCH_ARRAYS`) cannot import the core and the core
(:data:`nonplanar_safety.road.patch.PATCH_ARRAYS`, derived from ``SurfacePartials``) imports no message types, so each
defines its own list; :mod:`nonplanar_safety.adapters` converts by those names. An array added on one side only fails
here, not in a node at run time.
"""

from __future__ import annotations

import dataclasses

from nonplanar_msgs_py import RoadPatch
from nonplanar_msgs_py.codecs import ROAD_PATCH_ARRAYS, ROAD_PATCH_FIELDS, ROAD_PATCH_LAYOUTS
from nonplanar_safety.road.patch import PATCH_ARRAYS, PatchSamples
from nonplanar_safety.road.surface import SurfacePartials


def _fields(cls) -> tuple[str, ...]:
    return tuple(f.name for f in dataclasses.fields(cls))


def test_the_contract_and_the_core_list_the_same_patch_arrays():
    assert ROAD_PATCH_ARRAYS == PATCH_ARRAYS


def test_each_layer_s_types_hold_exactly_its_list():
    assert _fields(SurfacePartials) == PATCH_ARRAYS
    assert _fields(PatchSamples) == ('s', 'y', *PATCH_ARRAYS, 'mu')
    assert _fields(RoadPatch) == ('stamp_ns', 's', 'y', *ROAD_PATCH_ARRAYS, 'mu', 'frame_id', 'schema_version')


def test_the_pointcloud_layouts_are_the_recorded_ones():
    # the wire format of the recorded bags: position, grid coordinates, then three columns per partial; version 2
    # adds the stated adherence before the version
    geometry = (
        ('x', 'y', 'z', 'coord_s', 'coord_y')
        + ('xs_x', 'xs_y', 'xs_z', 'xy_x', 'xy_y', 'xy_z')
        + ('xss_x', 'xss_y', 'xss_z', 'xsy_x', 'xsy_y', 'xsy_z', 'xyy_x', 'xyy_y', 'xyy_z')
    )
    assert ROAD_PATCH_LAYOUTS == {1: geometry + ('schema_version',), 2: geometry + ('mu', 'schema_version')}
    assert ROAD_PATCH_FIELDS == ROAD_PATCH_LAYOUTS[2]
