"""``nonplanar-envelope``: steady-state safe-speed envelope and predictive braking profile of a road.

Usage::

    nonplanar-envelope --road ROAD [--road-param k=v ...] [--mu MU] [--mu-profile S:MU,...] [--vehicle FILE]
                       [--vehicle-param k=v ...] [--road-model nonplanar|planar]
                       [--v0 V --stages N --horizon L [--time-limit SECONDS]] [--ds DS] [--json]
                       [--png FILE]
    nonplanar-envelope --road MAP.xodr --from ROAD:LANE --to ROAD:LANE [options as above]
    nonplanar-envelope --road MAP.xodr --route ROUTE.json [options as above]   # '-': standard input

A route through a whole OpenDRIVE map: ``--from ROAD:LANE --to ROAD:LANE`` is the shortest lane route of
``nonplanar-road route`` (the same syntax, :func:`~nonplanar_safety.cli.cliutil.parse_road_lane`, and
:func:`~nonplanar_safety.road.lane_graph.shortest_route`); ``--route FILE`` reads a route as
``nonplanar-road route MAP --from ... --to ... --json`` prints it (a JSON object whose ``steps`` are
``{"road": str, "reverse": bool, "lane": int}`` in driving order, ``lane`` the lane at the road's entry; other
keys are ignored, except ``map``, which must name the ``--road`` file; the steps must be a route of the map's lane
graph, :func:`_check_drivable`). Either is imported as one road surface by
:func:`~nonplanar_safety.road.opendrive.load_xodr_route` (which checks that the followed lane's centre continues
at every joint); ``--road-param half_width=W`` still applies, ``--road-id`` / ``--lane`` do not (the route gives
the roads and lanes).

Per station along the lane (every ``--ds`` m of s, lane centre, lane-following motion), the
steady-state window of safe speeds v_min <= v <= v_max (v_dot = 0; the speeds at which the friction cone
and all four wheel loads hold, closed form from the affine coefficients,
:func:`~nonplanar_safety.limits.steady_state_window`; v_max capped at 100 m/s when nothing binds) and the
binding constraints ('friction', the wheel that lifts first, or 'none'). v_min is 0 wherever the car can stand
still; on a bank too steep for mu (mu < tan(bank)) the car slides down below v_min. Where no speed is safe,
v_max = 0 < v_min (``safe`` false). With ``--v0`` also the predictive braking profile from the start of the
road for a coasting driver (B = 0), from the SOCP of :mod:`nonplanar_safety.planner`. The solve has no
wall-clock deadline (Clarabel's iteration limit is its only budget, so the result does not depend on the
machine's load); ``--time-limit SECONDS`` sets one.

Adherence: each station's mu is the lowest the road states over the station's cell (half way to its neighbours;
road YAML ``friction`` records, OpenDRIVE lane ``<material friction>``), and ``--mu`` (else the vehicle's mu) where
it states none: :func:`~nonplanar_safety.adherence.resolve_adherence`, the planner's rule without an estimate.
``--mu-profile S:MU,...`` replaces the road's friction records (:func:`~.cliutil.parse_mu_profile`: each MU from
station S to the next, ``S:-`` unknown), e.g. ``--mu-profile 0:0.9,60:0.4,80:0.9`` for a wet patch. The braking
profile's planner uses the same stations' friction.

``--png FILE`` plots the envelope (and the profile) over s. The envelope is drawn up to :func:`png_clip_speed`
(1.5 x its lowest value + 10 m/s, at least 1.1 x the profile's top speed) so that the binding stretches stay
readable: the stations above (V_CAP where nothing binds) are shaded, and the legend gives that speed and
how many stations it clips. Where some v_min > 0 the lower bound is drawn too, and stations with no safe
speed are shaded red.

JSON output (``--json``), one object::

    {"road": str, "road_model": str, "mu": float, "v_cap": float,
     "route": {"map": str, "from": [str, int] or null, "to": [str, int] or null, "length": m,
               "steps": [{"road": str, "reverse": bool, "lane": int, "junction": str, "length": m}]}
              or null (without --from / --to / --route),
     "stations": {"s": [m], "v_min": [m/s], "v_max": [m/s], "binding": [str], "binding_min": [str],
                  "safe": [bool], "mu": [1], "mu_source": ["map" or "default"]},
     "profile": {"l": [m], "s": [m], "v": [m/s], "v_dot": [m/s^2], "F1_minus_B": [N],
                 "status": str, "message": str} or null (without --v0)}

``mu`` (top level) is the adherence where the road states none; ``stations.mu`` the adherence of each station and
``mu_source`` where it came from.
``binding`` is the constraint that sets v_max, ``binding_min`` the one that sets v_min ('none' where v_min = 0),
``safe`` is v_min <= v_max (false: no steady speed up to v_cap is safe, and then v_max = 0).
``route`` is what was evaluated: ``from`` / ``to`` as given (null with ``--route``), the steps with their
junction id (``'-1'`` outside a junction) and road length, and ``length`` the imported surface's length along s
(s_max - s_min, which the stations span from s_min in steps of ``--ds``; every road counted in full, as the
router's length, :func:`~nonplanar_safety.road.lane_graph.route_length`). Its ``map`` and ``steps`` are a valid
``--route`` file.

Exit codes: 0 success; 1 the profile is not 'optimal' (status 'soft_fallback': an infeasible start, the
best achievable braking; 'below_min_speed': slower than the lowest safe speed of a steep bank, no extra braking;
'time_limit' or 'solver_failed': a fallback plan, named in the message): the
output (table or JSON) is printed all the same, and a one-line note on stderr; 2 bad input (unknown road
or parameter, malformed vehicle file, invalid numbers; a route option with ``--road-id`` / ``--lane`` or on a
road that is not an .xodr file, an unknown road or lane, no drivable path, a malformed or unreadable route
file), with a one-line message on stderr. Output into a pipe
closed early (``| head -1``) ends quietly with exit code 1 (:func:`~nonplanar_safety.cli.cliutil.quiet_broken_pipe`).
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from ..cli.cliutil import ArgumentParser, UsageError, parse_mu_profile, parse_road_lane, quiet_broken_pipe

# numpy, the road library (scipy) and the planner (clarabel) are imported by the functions that use them, after
# the arguments are parsed: `--help` and a usage error do not wait for them.
if TYPE_CHECKING:
    from ..road import Road
    from ..road.route import RouteStep
    from ..road.xodr_map import XodrMap
    from ..vehicle import VehicleParams

__all__ = ['main', 'V_CAP', 'EXIT_OK', 'EXIT_NOT_OPTIMAL', 'EXIT_USAGE', 'envelope_figure', 'png_clip_speed']

PROG = 'nonplanar-envelope'
#: Speed reported where no constraint binds [m/s].
V_CAP = 100.0
#: Exit codes (module docstring).
EXIT_OK, EXIT_NOT_OPTIMAL, EXIT_USAGE = 0, 1, 2
#: ``--png``: the envelope is drawn up to PNG_CLIP_FACTOR x its lowest value + PNG_CLIP_OFFSET [m/s] (so that the
#: binding stretches are readable beside V_CAP), and at least PNG_PROFILE_HEADROOM x the profile's top speed.
PNG_CLIP_FACTOR, PNG_CLIP_OFFSET, PNG_PROFILE_HEADROOM = 1.5, 10.0, 1.1
#: The options that evaluate a route through a map, as messages name them.
ROUTE_OPTIONS = '--from / --to / --route'
#: Largest ``--route`` file read [bytes]: a route JSON is about 100 bytes per road, so 1 MiB holds ~10000 roads, more
#: than a route within the longest accepted road (100 km, road.bounds) needs; a larger input is not a route file.
MAX_ROUTE_FILE_BYTES = 1 << 20
#: A ``ROAD:LANE`` of ``--from`` / ``--to``: (road id, lane id).
RoadLane = tuple[str, int]
#: The keys of a ``--route`` step and what each must be.
ROUTE_STEP_KEYS = {'road': 'a non-empty road id string', 'reverse': 'true or false', 'lane': 'a nonzero lane id'}


def _parser() -> ArgumentParser:
    p = ArgumentParser(
        prog=PROG,
        description='Safe-speed envelope and predictive braking profile.',
        epilog=f'Exit codes: {EXIT_OK} ok; {EXIT_NOT_OPTIMAL} the braking profile is not optimal (printed all the '
        f'same); {EXIT_USAGE} bad input.',
    )
    p.add_argument('--road', required=True, help='built-in road name, road YAML file or OpenDRIVE .xodr file')
    p.add_argument('--road-id', default=None, help="OpenDRIVE: road id or route '1,2,3'")
    p.add_argument('--lane', default=None, help='OpenDRIVE: lane id whose centre is followed, e.g. -1')
    p.add_argument(
        '--from', dest='start', default=None, metavar='ROAD:LANE', help='OpenDRIVE: start of a shortest route'
    )
    p.add_argument('--to', dest='goal', default=None, metavar='ROAD:LANE', help='OpenDRIVE: goal of the route')
    p.add_argument(
        '--route',
        default=None,
        metavar='FILE',
        help="OpenDRIVE: route JSON as 'nonplanar-road route --json' prints it ('-': standard input)",
    )
    p.add_argument('--road-param', action='append', default=[], metavar='K=V', help='built-in road parameter')
    p.add_argument(
        '--mu', type=float, default=None, help='road adherence where the road states none (overrides the vehicle file)'
    )
    p.add_argument(
        '--mu-profile',
        default=None,
        metavar='S:MU,...',
        help="adherence along s, replacing the road's friction records: each MU from station S on ('S:-': unknown)",
    )
    p.add_argument('--vehicle', default=None, metavar='FILE', help='vehicle YAML (VehicleParams fields)')
    p.add_argument('--vehicle-param', action='append', default=[], metavar='K=V', help='vehicle parameter override')
    p.add_argument('--road-model', choices=('nonplanar', 'planar'), default='nonplanar')
    p.add_argument('--v0', type=float, default=None, help='initial speed [m/s] for the braking profile')
    p.add_argument('--stages', type=int, default=100, help='number of planner stages (default 100)')
    p.add_argument('--horizon', type=float, default=120.0, help='planner horizon along s [m] (default 120)')
    p.add_argument(
        '--time-limit',
        type=float,
        default=None,
        metavar='SECONDS',
        help='wall-clock limit of the braking-profile solve [s] (default: none, the iteration limit is the budget)',
    )
    p.add_argument('--ds', type=float, default=1.0, help='station spacing [m] (default 1)')
    p.add_argument('--json', action='store_true', help='print JSON instead of a table')
    p.add_argument('--png', default=None, metavar='FILE', help='also plot envelope and profile to FILE')
    return p


def _parse_kv(entries: Sequence[str], what: str) -> dict[str, float]:
    out = {}
    for entry in entries:
        if '=' not in entry:
            raise UsageError(f'{what} {entry!r}: expected key=value')
        k, v = (x.strip() for x in entry.split('=', 1))
        try:
            out[k] = float(v)
        except ValueError:
            raise UsageError(f'{what} {k}: expected a number, got {v!r}') from None
    return out


def _vehicle(args) -> VehicleParams:
    from ..vehicle import VehicleParams

    overrides = _parse_kv(args.vehicle_param, 'vehicle parameter')
    if args.mu is not None:
        overrides['mu'] = args.mu
    if args.vehicle is not None:
        return VehicleParams.from_yaml(args.vehicle, **overrides)
    return VehicleParams().replace(**overrides)


def _road(args) -> tuple[Road, dict | None]:
    """The road of the arguments and, with a route option (``--from`` / ``--to`` or ``--route``), the route's
    description (the JSON ``route``, module docstring); None without one."""
    from ..road import RoadError, is_xodr, parse_road_params, road_from_args
    from ..road.bounds import shown_path
    from ..road.errors import short_repr
    from ..road.lane_graph import shortest_route
    from ..road.opendrive import XodrSource
    from ..road.xodr_map import parse_xodr_map

    if args.start is None and args.goal is None and args.route is None:
        return road_from_args(args.road, args.road_id, args.lane, args.road_param), None
    if args.route is not None and (args.start is not None or args.goal is not None):
        raise UsageError('--route: not with --from / --to (one route at a time)')
    if args.route is None and (args.start is None or args.goal is None):
        given, missing = ('--from', '--to') if args.goal is None else ('--to', '--from')
        raise UsageError(f'{given}: needs {missing} too (a route from a start lane to a goal lane)')
    given = [opt for opt, value in (('--road-id', args.road_id), ('--lane', args.lane)) if value is not None]
    if given:
        raise UsageError(f'{" / ".join(given)}: not with {ROUTE_OPTIONS} (the route gives the roads and lanes)')
    if not is_xodr(args.road):
        raise UsageError(f'{ROUTE_OPTIONS}: apply to OpenDRIVE .xodr maps only, not {short_repr(args.road)}')
    params = parse_road_params(args.road_param)
    other = sorted(set(params) - {'half_width'})
    if other:
        raise UsageError(f'road parameter {other[0][:80]}: not with {ROUTE_OPTIONS} (a route takes half_width only)')
    start = goal = None
    if args.route is None:
        start, goal = parse_road_lane(args.start, '--from'), parse_road_lane(args.goal, '--to')
        source = XodrSource(args.road)  # parsed once for the routing and the import
        xmap = parse_xodr_map(source.root, shown_path(args.road))
        steps = shortest_route(xmap, start, goal)
    else:
        where = f'--route {args.route}'
        steps = _read_route(args.route, where, args.road)
        source = XodrSource(args.road)
        xmap = parse_xodr_map(source.root, shown_path(args.road))
        for i, st in enumerate(steps):
            try:
                xmap.road(st.road_id)
            except RoadError as exc:
                raise UsageError(f'{where}: steps[{i}].road: {exc}') from None
        _check_drivable(xmap, steps, where)
    road = source.route_road(steps, params.get('half_width'))
    return road, _describe_route(args.road, xmap, steps, start, goal, road)


def _read_route(spec: str, where: str, map_path: str) -> list[RouteStep]:
    """The steps of a ``--route`` file (``'-'``: standard input); UsageError naming ``where`` and the JSON key."""
    from ..road.errors import short_repr
    from ..road.route import RouteStep

    try:
        if spec == '-':
            text = sys.stdin.read(MAX_ROUTE_FILE_BYTES + 1)
        else:
            with open(spec, encoding='utf-8') as f:
                text = f.read(MAX_ROUTE_FILE_BYTES + 1)
    except OSError as exc:
        raise UsageError(f'{where}: cannot read the route file ({exc.strerror or exc})') from None
    except UnicodeDecodeError:
        raise UsageError(f'{where}: not a UTF-8 text file') from None
    if len(text) > MAX_ROUTE_FILE_BYTES:
        raise UsageError(f'{where}: larger than {MAX_ROUTE_FILE_BYTES} bytes, not a route file')
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise UsageError(f'{where}: not JSON ({exc.msg} at line {exc.lineno} column {exc.colno})') from None
    if not isinstance(data, dict) or not isinstance(data.get('steps'), list) or not data['steps']:
        raise UsageError(
            f'{where}: expected a JSON object with a non-empty "steps" list (as nonplanar-road route --json prints)'
        )
    _check_route_map(data.get('map'), where, map_path)
    steps = []
    for i, row in enumerate(data['steps']):
        if not isinstance(row, dict):
            raise UsageError(f'{where}: steps[{i}]: expected an object with {", ".join(ROUTE_STEP_KEYS)}')
        for key, what in ROUTE_STEP_KEYS.items():
            value = row.get(key)
            ok = {
                'road': isinstance(value, str) and bool(value.strip()),
                'reverse': isinstance(value, bool),
                'lane': isinstance(value, int) and not isinstance(value, bool) and value != 0,
            }[key]
            if not ok:
                got = 'nothing' if key not in row else short_repr(value)
                raise UsageError(f'{where}: steps[{i}].{key}: expected {what}, got {got}')
        steps.append(RouteStep(row['road'].strip(), row['reverse'], row['lane']))
    return steps


def _check_drivable(xmap: XodrMap, steps: Sequence[RouteStep], where: str) -> None:
    """The steps of a route file are a route of the map's lane graph, as the router's are: each step's lane is a
    drivable lane of its road, driven in the direction the road's traffic rule gives it (``reverse``), and the
    lane links inside each road lead from its entry lane to the next step's entry lane (lane section links, then
    the road link or the junction's ``laneLink``). UsageError naming ``where`` and the step."""
    import networkx as nx

    from ..road import RoadError
    from ..road.lane_graph import entry_node, lane_graph, lane_travels_forward

    g = lane_graph(xmap)
    nodes = []
    for i, st in enumerate(steps):
        try:
            nodes.append(entry_node(xmap, g, st.road_id, st.lane_id, f'steps[{i}]'))
        except RoadError as exc:
            raise UsageError(f'{where}: {exc}') from None
        road = xmap.road(st.road_id)
        forward = lane_travels_forward(road, st.lane_id)
        if st.reverse == forward:
            raise UsageError(
                f'{where}: steps[{i}].reverse: lane {st.lane_id} of road {st.road_id} is driven '
                f'{"along" if forward else "against"} s (rule {road.rule}): reverse must be {str(not forward).lower()}'
            )
    for i in range(len(steps) - 1):
        a, b = steps[i], steps[i + 1]
        inside = g.subgraph([n for n in g if n[0] == a.road_id] + [nodes[i + 1]])
        if not nx.has_path(inside, nodes[i], nodes[i + 1]):
            raise UsageError(
                f'{where}: steps[{i}] -> steps[{i + 1}]: lane {a.lane_id} of road {a.road_id} does not lead to lane '
                f'{b.lane_id} of road {b.road_id} (no lane, road or junction laneLink joins them)'
            )


def _check_route_map(named, where: str, map_path: str) -> None:
    """A route file's ``map`` must name the ``--road`` file: the same file, or a file of the same name (the route
    may have been written from another directory, or for a copy of the map). Absent: not checked."""
    from ..road.errors import short_repr

    if named is None:
        return
    if not isinstance(named, str) or not named:
        raise UsageError(f'{where}: map: expected the map file name, got {short_repr(named)}')
    a, b = Path(named), Path(map_path)
    try:
        same = a.samefile(b)
    except OSError:
        same = False
    if not same and a.name != b.name:
        raise UsageError(f'{where}: the route is of map {short_repr(named)}, not of --road {short_repr(map_path)}')


def _describe_route(
    map_path: str,
    xmap: XodrMap,
    steps: Sequence[RouteStep],
    start: RoadLane | None,
    goal: RoadLane | None,
    road: Road,
) -> dict:
    """The JSON ``route`` (module docstring) of ``steps`` through ``xmap``, imported as ``road``."""
    rows = []
    for st in steps:
        r = xmap.road(st.road_id)
        rows.append(
            {'road': st.road_id, 'reverse': st.reverse, 'lane': st.lane_id, 'junction': r.junction, 'length': r.length}
        )
    return {
        'map': str(map_path),
        'from': None if start is None else list(start),
        'to': None if goal is None else list(goal),
        'length': float(road.s_max - road.s_min),
        'steps': rows,
    }


def compute(args) -> dict:
    """Envelope (and profile with ``args.v0``) as the JSON-ready dict described in the module docstring."""
    import numpy as np

    from ..adherence import AdherencePolicy, AdherenceSource, resolve_adherence
    from ..limits import select_surface, stage_coefficients, steady_state_window
    from ..planner import BrakingPlanner, PlannerSettings
    from ..road import RoadError
    from ..road.friction import station_cells
    from ..stages import StageConfig

    for name in ('ds', 'horizon', 'v0', 'mu', 'time_limit'):
        value = getattr(args, name)
        if value is not None and not math.isfinite(value):
            raise UsageError(f'--{name.replace("_", "-")} must be finite, got {value}')
    if args.ds <= 0.0:
        raise UsageError(f'--ds must be > 0, got {args.ds}')
    vehicle = _vehicle(args)
    road, route = _road(args)
    if args.mu_profile is not None:
        try:
            road = road.with_friction(parse_mu_profile(args.mu_profile))
        except RoadError as exc:
            raise UsageError(f'--mu-profile: {exc}') from None
    surface = select_surface(road, args.road_model)
    s = np.arange(road.s_min, road.s_max + 1e-9, args.ds)
    y = np.asarray(road.lane_center_y(s), float) * np.ones_like(s)
    lo, hi = station_cells(s)
    adherence = resolve_adherence(road.friction(lo, hi, y), s - s[0], AdherencePolicy(vehicle.mu))
    coeffs = stage_coefficients(surface, vehicle, s, y, mu=adherence.mu)
    window = steady_state_window(coeffs, v_cap=V_CAP)
    out = {
        'road': road.name,
        'road_model': args.road_model,
        'mu': vehicle.mu,
        'v_cap': V_CAP,
        'route': route,
        'stations': {
            's': s.tolist(),
            'v_min': window.v_min.tolist(),
            'v_max': window.v_max.tolist(),
            'binding': list(window.binding_max),
            'binding_min': list(window.binding_min),
            'safe': window.safe.tolist(),
            'mu': adherence.mu.tolist(),
            'mu_source': [AdherenceSource(int(k)).label for k in adherence.source],
        },
        'profile': None,
    }
    if args.v0 is not None:
        if args.v0 < 0.0:
            raise UsageError(f'--v0 must be >= 0, got {args.v0}')
        config = StageConfig(horizon=args.horizon, n_stages=args.stages)
        settings = PlannerSettings(time_limit=args.time_limit)
        planner = BrakingPlanner(vehicle, config, settings, road_model=args.road_model)
        s0 = float(road.s_min)
        result = planner.plan(road, s0, float(road.lane_center_y(s0)), 0.0, args.v0, 0.0)
        out['profile'] = {
            'l': result.l.tolist(),
            's': result.s.tolist(),
            'v': result.v.tolist(),
            'v_dot': result.v_dot.tolist(),
            'F1_minus_B': result.F1_minus_B.tolist(),
            'status': result.status.value,
            'message': result.message,
        }
    return out


def _not_optimal(out: dict) -> str | None:
    """Why the exit code is EXIT_NOT_OPTIMAL, or None."""
    from ..planner import PlanStatus

    prof = out['profile']
    if prof is None or prof['status'] == PlanStatus.OPTIMAL.value:
        return None
    return f'braking profile status {prof["status"]}: {prof["message"]}'


def _print_table(out: dict, stream) -> None:
    import numpy as np

    st = out['stations']
    s, v, b = np.asarray(st['s']), np.asarray(st['v_max']), st['binding']
    v_lo, b_lo, safe = np.asarray(st['v_min']), st['binding_min'], np.asarray(st['safe'], bool)
    mu, source = np.asarray(st['mu']), np.asarray(st['mu_source'])
    stated = source == 'map'
    if stated.any():
        n_stated = np.count_nonzero(stated)
        given = f'mu {mu[stated].min():g}..{mu[stated].max():g} stated on {n_stated} of {len(s)} stations'
        rest = f', {out["mu"]:g} elsewhere' if not stated.all() else ''
        print(f'road {out["road"]} ({out["road_model"]} model), {given}{rest}', file=stream)
    else:
        print(f'road {out["road"]} ({out["road_model"]} model), mu = {out["mu"]:g}', file=stream)
    route = out.get('route')
    if route is not None:
        steps = ' '.join(f'{st["road"]}{"(rev)" if st["reverse"] else ""}:{st["lane"]}' for st in route['steps'])
        print(f'route {steps} ({len(route["steps"])} roads, {route["length"]:.3f} m)', file=stream)
    if safe.any():
        i = int(np.flatnonzero(safe)[np.argmin(v[safe])])
        print(f'minimum steady-state safe speed {v[i]:.2f} m/s at s = {s[i]:.1f} m ({b[i]})', file=stream)
    sliding = safe & (v_lo > 0.0)
    if sliding.any():
        i = int(np.flatnonzero(sliding)[np.argmax(v_lo[sliding])])
        print(
            f'minimum speed v_min > 0 on {np.count_nonzero(sliding)} of {len(s)} stations (below it the car slides '
            f'or tips down the slope): highest {v_lo[i]:.2f} m/s at s = {s[i]:.1f} m ({b_lo[i]})',
            file=stream,
        )
    if not safe.all():
        i = int(np.argmax(~safe))
        if v_lo[i] >= out['v_cap']:
            why = f'{b_lo[i]} holds at no speed up to {out["v_cap"]:g} m/s'
        else:
            why = f'{b_lo[i]} needs at least {v_lo[i]:.2f} m/s, more than {b[i]} allows'
        print(
            f'no safe speed on {np.count_nonzero(~safe)} of {len(s)} stations (first at s = {s[i]:.1f} m: {why})',
            file=stream,
        )
    print(f'{"s [m]":>8} {"mu":>6} {"v_min [m/s]":>12} {"v_max [m/s]":>12}  binding (v_max, v_min)', file=stream)
    step = max(1, len(s) // 40)
    for k in range(0, len(s), step):
        note = '' if safe[k] else '  no safe speed'
        print(f'{s[k]:8.1f} {mu[k]:6.3g} {v_lo[k]:12.2f} {v[k]:12.2f}  {b[k]}, {b_lo[k]}{note}', file=stream)
    prof = out['profile']
    if prof is not None:
        print(f'braking profile: status {prof["status"]} {prof["message"]}', file=stream)
        print(f'{"l [m]":>8} {"s [m]":>8} {"v [m/s]":>8} {"v_dot":>8} {"F1-B [N]":>10}', file=stream)
        n = len(prof['l'])
        for k in range(0, n, max(1, n // 25)):
            print(
                f'{prof["l"][k]:8.1f} {prof["s"][k]:8.1f} {prof["v"][k]:8.2f} '
                f'{prof["v_dot"][k]:8.2f} {prof["F1_minus_B"][k]:10.0f}',
                file=stream,
            )


def png_clip_speed(out: dict) -> float:
    """The speed [m/s] at which ``--png`` clips the envelope of ``out`` (:data:`PNG_CLIP_FACTOR`, ...); the lowest
    value is taken over the stations with a safe speed (``safe``; all stations when ``out`` has no such key)."""
    st = out['stations']
    safe = st.get('safe', [True] * len(st['v_max']))
    lowest = min((v for v, ok in zip(st['v_max'], safe, strict=True) if ok), default=0.0)
    clip = PNG_CLIP_FACTOR * max(lowest, 1.0) + PNG_CLIP_OFFSET
    if out['profile'] is not None and out['profile']['v']:
        clip = max(clip, PNG_PROFILE_HEADROOM * max(out['profile']['v']))
    return clip


def envelope_figure(out: dict):
    """The ``--png`` figure of ``out`` (:func:`compute`; the caller closes it). The envelope is drawn up to
    :func:`png_clip_speed`; where it is above (at V_CAP where nothing binds), the stations are shaded and the
    legend says so. Where some v_min > 0 it is drawn (``envelope_min``), and stations with no safe speed are shaded
    (``no_safe_speed``). Artists carry a ``gid``: ``envelope``, ``envelope_min``, ``clipped``, ``no_safe_speed``,
    ``profile``."""
    import matplotlib
    import numpy as np

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4))
    st = out['stations']
    s, v_max = np.asarray(st['s']), np.asarray(st['v_max'])
    clip = png_clip_speed(out)
    clipped = v_max > clip
    ax.plot(s, np.minimum(v_max, clip), label='steady-state v_max', gid='envelope')
    if clipped.any():
        capped = int(np.count_nonzero(v_max[clipped] >= out['v_cap']))
        note = f'; {capped} at {out["v_cap"]:g} m/s: nothing binds' if capped else ''
        ax.fill_between(
            s,
            0.0,
            1.0,
            where=clipped,
            transform=ax.get_xaxis_transform(),
            color='0.9',
            gid='clipped',
            label=f'v_max above {clip:.1f} m/s, drawn at it ({np.count_nonzero(clipped)} stations{note})',
        )
    safe = np.asarray(st.get('safe', np.ones(s.shape, bool)), bool)
    v_min = np.asarray(st.get('v_min', np.zeros(s.shape)), float)
    if np.any(safe & (v_min > 0.0)):
        ax.plot(
            s,
            np.where(safe, np.minimum(v_min, clip), np.nan),
            label='steady-state v_min (below it the car slides)',
            gid='envelope_min',
        )
    if not safe.all():
        ax.fill_between(
            s,
            0.0,
            1.0,
            where=~safe,
            transform=ax.get_xaxis_transform(),
            color='tab:red',
            alpha=0.25,
            gid='no_safe_speed',
            label=f'no safe speed ({np.count_nonzero(~safe)} stations)',
        )
    if out['profile'] is not None:
        ax.plot(out['profile']['s'], out['profile']['v'], label='braking profile (B = 0)', gid='profile')
    ax.set_xlabel('s [m]')
    ax.set_ylabel('speed [m/s]')
    ax.set_title(f'{out["road"]} ({out["road_model"]}), mu = {out["mu"]:g}')
    ax.grid(True)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def _plot(out: dict, path: str) -> None:
    import matplotlib.pyplot as plt

    fig = envelope_figure(out)
    try:
        fig.savefig(path)
    finally:
        plt.close(fig)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit code (module docstring: 0 ok, 1 profile not optimal, 2 bad input)."""
    parser = _parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse prints its own message
        return int(exc.code) if isinstance(exc.code, int) else 2
    from ..limits import LimitsError
    from ..planner import PlannerInputError
    from ..road import RoadError
    from ..stages import StageError
    from ..vehicle import VehicleParamsError

    try:
        out = compute(args)
        if args.png:
            _plot(out, args.png)
    except (UsageError, RoadError, VehicleParamsError, StageError, LimitsError, PlannerInputError, OSError) as exc:
        print(f'{PROG}: error: {exc}', file=sys.stderr)
        return EXIT_USAGE
    with quiet_broken_pipe():
        if args.json:
            json.dump(out, sys.stdout)
            sys.stdout.write('\n')
        else:
            _print_table(out, sys.stdout)
    why = _not_optimal(out)
    if why is not None:
        print(f'{PROG}: {why}', file=sys.stderr)
        return EXIT_NOT_OPTIMAL
    return EXIT_OK


if __name__ == '__main__':  # pragma: no cover
    sys.exit(main())
