"""Loading a road by name or path: a built-in road, a road YAML file, a road of an OpenDRIVE file or a lanelet
sequence of a Lanelet2 map.

:func:`load_road` dispatches on the name: ``.xodr`` files go to :mod:`.opendrive`, ``.osm`` files to
:mod:`.lanelet2_map`, ``.yaml`` / ``.yml`` files to :class:`~.road.Road` and the built-in roads to :mod:`.builtin`.
All of those modules are below this one in the import graph (:mod:`.opendrive` and :mod:`.lanelet2_map` build on
:class:`~.road.Road`).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from .bounds import MAX_ROAD_LENGTH, shown_path
from .builtin import BUILTIN_LENGTH_PARAMS, BUILTIN_ROADS, parse_road_params
from .errors import RoadError, short_repr
from .lanelet2_map import LANELET2_PARAMS, is_lanelet2, load_lanelet2
from .opendrive import XODR_PARAMS, load_xodr
from .road import Road

__all__ = ['ROAD_FILE_SUFFIXES', 'is_lanelet2', 'is_xodr', 'load_road', 'road_from_args']


def _raw_params(params: Mapping[str, Any] | list[str] | None) -> dict[str, Any]:
    """``params`` as a dict of raw (unparsed) values; ``'k=v'`` strings split."""
    if params is None:
        return {}
    if isinstance(params, Mapping):
        return {str(k): v for k, v in params.items()}
    out = {}
    for entry in params:
        if not isinstance(entry, str) or '=' not in entry:
            raise RoadError(f'road parameter {short_repr(entry)}: expected key=value')
        k, v = entry.split('=', 1)
        out[k.strip()] = v.strip()
    return out


def is_xodr(name_or_path: str | Path) -> bool:
    """True if ``name_or_path`` names an OpenDRIVE file (suffix ``.xodr``, any case)."""
    return Path(str(name_or_path)).suffix.lower() == '.xodr'


#: Suffixes of road YAML files (OpenDRIVE: ``.xodr``, Lanelet2: ``.osm``); other paths are refused without being
#: opened.
ROAD_FILE_SUFFIXES = ('.yaml', '.yml')


def load_road(
    name_or_path: str | Path,
    params: Mapping[str, Any] | list[str] | None = None,
    *,
    road_id: Any = None,
    lane: Any = None,
) -> Road:
    """A built-in road by name (with parameter overrides), a road YAML file, a road of an OpenDRIVE file, or a
    lanelet sequence of a Lanelet2 map.

    Args:
        name_or_path: one of :data:`BUILTIN_ROADS`, a path to a ``.yaml`` road file, to an ``.xodr`` file or to a
            Lanelet2 ``.osm`` file.
        params: overrides for a built-in road, key -> float or numeric string (or ``'k=v'`` strings). For an
            ``.xodr`` file: ``road_id`` (string id, or a route ``'1,2,3'``), ``lane`` (lane id, e.g. ``'-1'``)
            and ``half_width`` [m] (see :func:`nonplanar_safety.road.opendrive.xodr_definition`); ids are
            kept as strings (not parsed to float). For an ``.osm`` file: ``road_id`` (lanelet ids in driving
            order ``'101,102'``, or one id: it and its unique successors), ``origin`` (``'lat,lon'`` of the
            projection) and ``half_width`` [m] (see :func:`nonplanar_safety.road.lanelet2_map.lanelet2_definition`).
        road_id, lane: the same for an ``.xodr`` file as keyword arguments (they win over ``params``; an ``.osm``
            file takes ``road_id`` only); an error for other roads.

    Raises:
        RoadError: unknown road, unknown / non-numeric parameter (named), invalid parameter values,
            malformed file (field / element named), or parameters given for a YAML file road.
    """
    key = str(name_or_path)
    if is_xodr(key):
        raw = _raw_params(params)
        unknown = sorted(set(raw) - set(XODR_PARAMS))
        if unknown:
            raise RoadError(
                f'road parameter {unknown[0][:80]}: unknown for an OpenDRIVE file (known: {", ".join(XODR_PARAMS)})'
            )
        hw = parse_road_params({'half_width': raw['half_width']})['half_width'] if 'half_width' in raw else None
        return load_xodr(
            key,
            road_id if road_id is not None else raw.get('road_id'),
            lane if lane is not None else raw.get('lane'),
            half_width=hw,
        )
    if is_lanelet2(key):
        raw = _raw_params(params)
        unknown = sorted(set(raw) - set(LANELET2_PARAMS))
        if unknown:
            raise RoadError(
                f'road parameter {unknown[0][:80]}: unknown for a Lanelet2 map (known: {", ".join(LANELET2_PARAMS)})'
            )
        if lane is not None:
            raise RoadError('lane: a Lanelet2 map takes lanelet ids as road_id, not a lane id')
        hw = parse_road_params({'half_width': raw['half_width']})['half_width'] if 'half_width' in raw else None
        return load_lanelet2(
            key, road_id if road_id is not None else raw.get('road_id'), raw.get('origin'), half_width=hw
        )
    if road_id is not None or lane is not None:
        raise RoadError(
            f'road_id / lane: apply to OpenDRIVE (.xodr) files only (road_id also to Lanelet2 .osm maps), not {key!r}'
        )
    parsed = parse_road_params(params)
    if key in BUILTIN_ROADS:
        defaults, build = BUILTIN_ROADS[key]
        unknown = sorted(set(parsed) - set(defaults))
        if unknown:
            raise RoadError(
                f'road parameter {unknown[0][:80]}: unknown for road {key!r} (known: {", ".join(defaults)})'
            )
        for name in sorted(set(parsed) & BUILTIN_LENGTH_PARAMS):
            if parsed[name] > MAX_ROAD_LENGTH:
                raise RoadError(
                    f'road parameter {name}: {parsed[name]:.6g} m is longer than the longest road '
                    f'({MAX_ROAD_LENGTH:.0f} m, see road.bounds)'
                )
        p = {**defaults, **parsed}
        try:
            return Road.from_mapping(build(p), default_name=key)
        except RoadError as exc:
            raise RoadError(f'road {key!r}: {exc}') from None
    path = Path(key)
    if path.suffix.lower() not in ROAD_FILE_SUFFIXES:
        # any other path is refused unread: a road set at run time must not make the node read (and echo in its
        # refusal) an arbitrary file, e.g. road:=/etc/shadow
        raise RoadError(
            f'unknown road {short_repr(key)}: not a built-in ({", ".join(BUILTIN_ROADS)}) and not a road file '
            f'(road files end in {", ".join(ROAD_FILE_SUFFIXES)}, .xodr or .osm)'
        )
    if parsed:
        raise RoadError(
            f'road parameter {next(iter(parsed))}: parameters apply to built-in roads only, not {shown_path(key)}'
        )
    return Road.from_yaml(path)


def road_from_args(
    road: str | Path,
    road_id: Any = None,
    lane: Any = None,
    params: Mapping[str, Any] | list[str] | None = None,
) -> Road:
    """The road of command-line / node arguments (``--road``, ``--road-id``, ``--lane``, ``--road-param``).

    ``road_id`` / ``lane`` given as None or ``''`` mean "not given" (ROS string parameters default to '').
    Same errors as :func:`load_road`.
    """
    road_id = None if road_id is None or (isinstance(road_id, str) and not road_id.strip()) else road_id
    lane = None if lane is None or (isinstance(lane, str) and not lane.strip()) else lane
    return load_road(road, params, road_id=road_id, lane=lane)
