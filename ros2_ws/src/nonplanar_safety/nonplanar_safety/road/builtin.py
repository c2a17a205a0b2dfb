"""The built-in parametric roads (straight, flat and banked turns, crest, U-turn) and their parameters.

Each built-in road is a builder of a road definition mapping (the road YAML format of
:mod:`~nonplanar_safety.road.road_yaml`) from its parameters; :func:`~nonplanar_safety.road.loading.load_road`
merges the overrides into :func:`builtin_road_defaults` and builds the :class:`~nonplanar_safety.road.road.Road`.
Sign conventions: ``docs/conventions.md``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

from .errors import RoadError
from .errors import short_repr as _short

__all__ = ['BUILTIN_ROADS', 'BUILTIN_LENGTH_PARAMS', 'builtin_road_defaults', 'parse_road_params']

_COMMON_DEFAULTS = {'lane_width': 3.5, 'half_width': 6.0}


def _turn_plan(radius: float, angle_deg: float, spiral_length: float, lead_in: float, lead_out: float) -> list[dict]:
    """Line, clothoid entry, arc, clothoid exit, line. ``angle_deg`` is the TOTAL heading change."""
    if radius <= 0.0:
        raise RoadError(f'radius: must be > 0, got {radius}')
    if angle_deg == 0.0:
        raise RoadError('angle_deg: must be nonzero (positive = left turn)')
    if spiral_length < 0.0:
        raise RoadError(f'spiral_length: must be >= 0, got {spiral_length}')
    for key, v in (('lead_in', lead_in), ('lead_out', lead_out)):
        if v <= 0.0:
            raise RoadError(f'{key}: must be > 0, got {v}')
    sign = 1.0 if angle_deg > 0 else -1.0
    k = sign / radius
    total = math.radians(abs(angle_deg))
    arc_angle = total - spiral_length / radius  # each clothoid turns by L / (2R)
    if arc_angle < -1e-12:
        raise RoadError(
            f'spiral_length: {spiral_length} m of clothoids turn by {math.degrees(spiral_length / radius):.2f} deg, '
            f'more than angle_deg = {angle_deg}'
        )
    plan: list[dict] = [{'type': 'line', 'length': lead_in, 'x': 0.0, 'y': 0.0, 'hdg': 0.0}]
    if spiral_length > 0.0:
        plan.append({'type': 'spiral', 'length': spiral_length, 'curvStart': 0.0, 'curvEnd': k})
    if arc_angle > 1e-12:
        plan.append({'type': 'arc', 'length': radius * arc_angle, 'curvature': k})
    if spiral_length > 0.0:
        plan.append({'type': 'spiral', 'length': spiral_length, 'curvStart': k, 'curvEnd': 0.0})
    plan.append({'type': 'line', 'length': lead_out})
    return plan


def _bank_records(phi: float, lead_in: float, turn_length: float, blend: float, s_end: float) -> list[dict]:
    """Superelevation: 0, C1 cubic blend 0 -> phi over the last ``blend`` m of the lead-in straight, phi on
    the whole turn, cubic blend phi -> 0 over the first ``blend`` m of the lead-out straight."""
    if phi == 0.0:
        return []
    c, d = 3.0 * phi / blend**2, -2.0 * phi / blend**3  # smoothstep: phi (3u^2 - 2u^3), u = ds / blend
    s1 = lead_in - blend
    s2 = lead_in + turn_length
    recs = [{'s': 0.0, 'a': 0.0}] if s1 > 0.0 else []
    recs += [
        {'s': max(s1, 0.0), 'a': 0.0, 'b': 0.0, 'c': c, 'd': d},
        {'s': lead_in, 'a': phi},
        {'s': s2, 'a': phi, 'b': 0.0, 'c': -c, 'd': -d},
    ]
    if s2 + blend < s_end - 1e-9:
        recs.append({'s': s2 + blend, 'a': 0.0})
    return recs


def _turn_road(name, p, cross_slope: float) -> dict:
    plan = _turn_plan(p['radius'], p['angle_deg'], p['spiral_length'], p['lead_in'], p['lead_out'])
    mapping: dict = {'name': name, 'lane_width': p['lane_width'], 'half_width': p['half_width'], 'planView': plan}
    if cross_slope != 0.0:
        blend = p['bank_blend']
        if not 0.0 < blend <= min(p['lead_in'], p['lead_out']):
            raise RoadError(f'bank_blend: must be in (0, min(lead_in, lead_out)], got {blend}')
        phi = -math.copysign(1.0, p['angle_deg']) * math.atan(cross_slope)
        turn_length = sum(e['length'] for e in plan[1:-1])
        s_end = sum(e['length'] for e in plan)
        mapping['lateralProfile'] = {'superelevation': _bank_records(phi, p['lead_in'], turn_length, blend, s_end)}
    return mapping


def _straight(p) -> dict:
    if p['length'] <= 0.0:
        raise RoadError(f'length: must be > 0, got {p["length"]}')
    return {
        'name': 'straight',
        'lane_width': p['lane_width'],
        'half_width': p['half_width'],
        'planView': [{'type': 'line', 'length': p['length']}],
    }


def _crest(p) -> dict:
    R, L = p['radius'], p['length']
    if R <= 0.0:
        raise RoadError(f'radius: must be > 0, got {R}')
    if L <= 0.0:
        raise RoadError(f'length: must be > 0, got {L}')
    # parabolic vertical curve (road-design standard) z = (L/2)/R s - s^2/(2R): apex at L/2, z'' = -1/R
    return {
        'name': 'crest',
        'lane_width': p['lane_width'],
        'half_width': p['half_width'],
        'planView': [{'type': 'line', 'length': L}],
        'elevationProfile': [{'s': 0.0, 'a': 0.0, 'b': 0.5 * L / R, 'c': -0.5 / R, 'd': 0.0}],
    }


def _uturn(p) -> dict:
    q = dict(p, lead_in=p['straight_before'], lead_out=p['straight_after'])
    m = _turn_road('uturn', q, p['cross_slope'])
    return m


#: Built-in road parameters that are lengths [m] (bounded by MAX_ROAD_LENGTH before any road is built).
BUILTIN_LENGTH_PARAMS = frozenset(
    {'length', 'radius', 'spiral_length', 'lead_in', 'lead_out', 'straight_before', 'straight_after', 'bank_blend'}
)

_TURN = {'radius': 50.0, 'angle_deg': 90.0, 'spiral_length': 10.0, 'lead_in': 30.0, 'lead_out': 30.0}

#: name -> (defaults, builder(params) -> definition mapping). Documented parameters:
#:   straight: length [m]
#:   flat_turn: radius [m] of the arc, angle_deg = total heading change (+ left), spiral_length [m] of each
#:       clothoid (entry and exit; 0 = plain arc), lead_in / lead_out [m] straights
#:   banked_turn: as flat_turn + cross_slope = tan(bank) (+ on-camber), bank_blend [m] (C1 cubic ramp of the
#:       bank on the straights; full bank on the whole turn incl. clothoids)
#:   crest: radius [m] vertical radius at the apex (parabolic vertical curve), length [m]; apex at length/2
#:   uturn: radius 25 m, angle_deg 180, cross_slope -0.30 (off-camber), straight_before 60 m, straight_after
#:       40 m, bank_blend 20 m, spiral_length 0 (plain arc: the circular part is exactly radius x 180 deg and the
#:       straights are antiparallel, the paper's U-turn; set spiral_length > 0 for clothoid entry/exit, which
#:       then shortens the circular part since angle_deg is the total heading change)
#: all: lane_width [m] (3.5), half_width [m] (6). The reference line is the lane centre (lane_offset 0).
BUILTIN_ROADS: dict[str, tuple[dict[str, float], Callable[[dict], dict]]] = {
    'straight': ({'length': 100.0, **_COMMON_DEFAULTS}, _straight),
    'flat_turn': ({**_TURN, **_COMMON_DEFAULTS}, lambda p: _turn_road('flat_turn', p, 0.0)),
    'banked_turn': (
        {**_TURN, 'lead_in': 40.0, 'lead_out': 40.0, 'cross_slope': 0.10, 'bank_blend': 20.0, **_COMMON_DEFAULTS},
        lambda p: _turn_road('banked_turn', p, p['cross_slope']),
    ),
    'crest': ({'radius': 150.0, 'length': 80.0, **_COMMON_DEFAULTS}, _crest),
    'uturn': (
        {
            'radius': 25.0,
            'angle_deg': 180.0,
            'cross_slope': -0.30,
            'straight_before': 60.0,
            'straight_after': 40.0,
            'bank_blend': 20.0,
            'spiral_length': 0.0,
            **_COMMON_DEFAULTS,
        },
        _uturn,
    ),
}


def builtin_road_defaults(name: str) -> dict[str, float]:
    """Default parameters of built-in road ``name``."""
    if name not in BUILTIN_ROADS:
        raise RoadError(f'unknown built-in road {name!r} (known: {", ".join(BUILTIN_ROADS)})')
    return dict(BUILTIN_ROADS[name][0])


def parse_road_params(params: Mapping[str, Any] | list[str] | None) -> dict[str, float]:
    """Parse road parameters: a mapping key -> number / numeric string, or a list of ``'key=value'`` strings."""
    if params is None:
        return {}
    items: list[tuple[str, Any]]
    if isinstance(params, Mapping):
        items = list(params.items())
    else:
        items = []
        for entry in params:
            if not isinstance(entry, str) or '=' not in entry:
                raise RoadError(f'road parameter {_short(entry)}: expected key=value')
            k, v = entry.split('=', 1)
            items.append((k.strip(), v.strip()))
    out: dict[str, float] = {}
    for k, v in items:
        try:
            if isinstance(v, bool):
                raise ValueError
            f = float(v)
        except (TypeError, ValueError):
            raise RoadError(f'road parameter {str(k)[:80]}: expected a number, got {_short(v)}') from None
        if not math.isfinite(f):
            raise RoadError(f'road parameter {str(k)[:80]}: expected a finite number, got {_short(v)}')
        out[str(k)] = f
    return out
