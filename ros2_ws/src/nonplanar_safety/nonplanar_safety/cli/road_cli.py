"""``nonplanar-road``: inspect road definitions.

Usage::

    nonplanar-road show ROAD [--road-param k=v ...] --png FILE   # plan view + lane edges, elevation, bank
    nonplanar-road show MAP.xodr --road-id 1 --lane -1 --png FILE
    nonplanar-road check FILE                                   # validate a road YAML or .xodr file
    nonplanar-road check MAP.xodr [--road-id 1,2] [--lane -1]   # .xodr: every road unless --road-id
    nonplanar-road check MAP.osm --road-id 101,102 [--road-param origin=LAT,LON]   # Lanelet2 lanelets
    nonplanar-road list                                         # built-in roads and their parameters
    nonplanar-road route MAP.xodr --from 0:-1 --to 2:-1 [--json] # shortest lane route between two lanes

ROAD is a built-in name (``straight``, ``flat_turn``, ``banked_turn``, ``crest``, ``uturn``), a road
YAML file or an OpenDRIVE ``.xodr`` file (``--road-id`` a road id or route ``1,2,3``, ``--lane`` a lane id;
see :mod:`nonplanar_safety.road.opendrive`). Sign conventions: :mod:`nonplanar_safety.road.road`.
``route``: ``ROAD:LANE`` a road id and the lane id at the road's entry (where a vehicle in that lane enters
it); the lane route of :func:`nonplanar_safety.road.lane_graph.shortest_lane_path`, one line per road (road id,
direction ``+s`` / ``-s``, junction, the lane ids along the road, length) and the total length (every road
of the route counted in full).
Exit status 0 on success; 1 ``check``: the file is not a valid road (the check's verdict, the reason on stderr);
2 bad input (an unknown road, a malformed or unknown road parameter, an unreadable file, a bad option), one line
``nonplanar-road: error: ...`` on stderr, no traceback. Output into a pipe closed early ends quietly
(:func:`~nonplanar_safety.cli.cliutil.quiet_broken_pipe`).
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING

from nonplanar_safety.cli.cliutil import EXIT_USAGE, ArgumentParser, UsageError, parse_road_lane, quiet_broken_pipe

# The road library (numpy, scipy) is imported by the functions that use it, after the arguments are parsed:
# `--help` and a usage error do not wait for it.
if TYPE_CHECKING:
    from nonplanar_safety.road import Road

__all__ = ['main', 'plot_road']


def plot_road(road: Road, png: str | Path, ds: float = 0.5) -> Path:
    """Plot the plan view (reference line, lane edges, road edges), elevation and bank along s to ``png``."""
    import matplotlib
    import numpy as np

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    n = max(2, int(np.ceil((road.s_max - road.s_min) / ds)) + 1)
    s = np.linspace(road.s_min, road.s_max, n)
    y_r, y_l = road.lane_edges(s)
    fig, axes = plt.subplots(1, 3, figsize=(16, 5))
    ax = axes[0]
    for yv, style, label in (
        (np.zeros(n), 'k-.', 'reference line'),
        (y_r, 'b-', 'lane edges'),
        (y_l, 'b-', None),
        (np.full(n, -road.half_width), 'k-', 'road edges'),
        (np.full(n, road.half_width), 'k-', None),
    ):
        x = road.position(s, yv)
        ax.plot(x[:, 0], x[:, 1], style, lw=1.0, label=label)
    x0 = road.position(np.array([road.s_min]), np.array([road.lane_offset]))[0]
    ax.plot(x0[0], x0[1], 'go', label='start (s = 0)')
    ax.set_aspect('equal')
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    ax.set_title(f'{road.name}: plan view')
    ax.legend(loc='best', fontsize=8)
    ax.grid(True, alpha=0.3)
    ax = axes[1]
    ax.plot(s, road.elevation(s), 'k-', label='reference line')
    for yv, label in ((y_r, 'lane right edge'), (y_l, 'lane left edge')):
        ax.plot(s, road.position(s, yv)[:, 2], '--', lw=1.0, label=label)
    ax.set_xlabel('s [m]')
    ax.set_ylabel('z [m]')
    ax.set_title('elevation')
    ax.legend(loc='best', fontsize=8)
    ax.grid(True, alpha=0.3)
    ax = axes[2]
    ax.plot(s, np.degrees(road.superelevation(s)), 'r-', label='bank [deg] (+: left edge up)')
    ax.plot(s, road.curvature(s) * 1000.0, 'b--', label='curvature [1/km] (+: left)')
    ax.set_xlabel('s [m]')
    ax.set_title('superelevation and plan curvature')
    ax.legend(loc='best', fontsize=8)
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    out = Path(png)
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out


def _parser() -> ArgumentParser:
    ap = ArgumentParser(prog='nonplanar-road', description='Inspect nonplanar road definitions.')
    sub = ap.add_subparsers(dest='command', required=True)
    sh = sub.add_parser('show', help='plot a road to a PNG')
    sh.add_argument('road', help='built-in road name, road YAML file or OpenDRIVE .xodr file')
    sh.add_argument('--road-param', action='append', default=[], metavar='K=V', help='built-in road parameter')
    sh.add_argument('--png', required=True, help='output PNG file')
    ck = sub.add_parser('check', help='validate a road YAML, OpenDRIVE .xodr or Lanelet2 .osm file')
    ck.add_argument('file', help='road YAML, .xodr or .osm file')
    ck.add_argument(
        '--road-param', action='append', default=[], metavar='K=V', help='map parameter, e.g. origin=LAT,LON (.osm)'
    )
    for p in (sh, ck):
        p.add_argument(
            '--road-id', default=None, help='.xodr: road id or route of road ids; .osm: lanelet ids (comma-separated)'
        )
        p.add_argument('--lane', default=None, help='.xodr: lane id (negative = right of the reference line)')
    sub.add_parser('list', help='list built-in roads and their default parameters')
    rt = sub.add_parser('route', help='shortest lane route through an OpenDRIVE map')
    rt.add_argument('map', help='OpenDRIVE .xodr file')
    rt.add_argument('--from', dest='start', required=True, metavar='ROAD:LANE', help='start road and lane')
    rt.add_argument('--to', dest='goal', required=True, metavar='ROAD:LANE', help='goal road and lane')
    rt.add_argument('--json', action='store_true', help='print the route as one JSON object')
    return ap


def _route(args) -> int:
    """Print the shortest lane route (text or JSON)."""
    import json

    from nonplanar_safety.road.lane_graph import lane_graph, path_steps, route_length, shortest_lane_path
    from nonplanar_safety.road.xodr_map import load_xodr_map

    start, goal = parse_road_lane(args.start, '--from'), parse_road_lane(args.goal, '--to')
    xmap = load_xodr_map(args.map)
    path = shortest_lane_path(xmap, start, goal, lane_graph(xmap))
    steps = path_steps(xmap, path)
    rows = []
    for step in steps:
        road = xmap.roads[step.road_id]
        lanes = [lid for rid, _k, lid in path if rid == step.road_id]
        rows.append(
            {
                'road': step.road_id,
                'reverse': step.reverse,
                'lane': step.lane_id,
                'lanes': lanes,
                'junction': road.junction,
                'length': road.length,
            }
        )
    total = route_length(xmap, steps)
    if args.json:
        print(json.dumps({'map': args.map, 'from': list(start), 'to': list(goal), 'length': total, 'steps': rows}))
        return 0
    print(f'route {args.map}: road {start[0]} lane {start[1]} -> road {goal[0]} lane {goal[1]}')
    for row in rows:
        where = f'junction {row["junction"]}' if row['junction'] != '-1' else 'road'
        lanes = ' '.join(str(x) for x in row['lanes'])
        direction = '-s' if row['reverse'] else '+s'
        print(f'  road {row["road"]:>6} {direction} {where:<14} lanes {lanes:<12} {row["length"]:10.3f} m')
    print(f'{len(rows)} roads, length {total:.3f} m')
    return 0


def _summary(road: Road) -> str:
    kinds = ', '.join(e.kind for e in road.plan.elements)
    return (
        f'{road.name}: length {road.s_max:.3f} m, {len(road.plan.elements)} plan elements ({kinds}), '
        f'lane width {road.lane_width} m, half width {road.half_width} m'
    )


def _print_notes(road) -> None:
    """One ``  note:`` line per tolerance the importer applied (``Road.warnings``: what it smoothed or accepted)."""
    for note in road.warnings:
        print(f'  note: {note}')


def _check_xodr(args) -> int:
    """Import the chosen road (route) or, without --road-id, every road of the file; 1 if any fails."""
    from nonplanar_safety.road import RoadError, road_from_args
    from nonplanar_safety.road.opendrive import xodr_road_ids

    routes = [args.road_id] if args.road_id is not None else xodr_road_ids(args.file)
    if not routes:
        raise RoadError(f'{args.file}: no <road> element')
    failed = 0
    for rid in routes:
        try:
            road = road_from_args(args.file, rid, args.lane)
            print(f'OK {args.file} road {rid}: {_summary(road)}')
            _print_notes(road)
        except RoadError as exc:
            failed += 1
            print(f'nonplanar-road: error: {exc}', file=sys.stderr)
    return 1 if failed else 0


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit status (module docstring)."""
    args = _parser().parse_args(argv)
    with quiet_broken_pipe():
        return _run(args)


#: Exit status of ``check`` when the file is not a valid road.
EXIT_INVALID = 1


def _run(args) -> int:
    from nonplanar_safety.road import BUILTIN_ROADS, Road, RoadError, is_xodr, road_from_args
    from nonplanar_safety.road.loading import is_lanelet2

    try:
        if args.command == 'list':
            for name, (defaults, _) in BUILTIN_ROADS.items():
                print(f'{name}: ' + ' '.join(f'{k}={v:g}' for k, v in defaults.items()))
            return 0
        if args.command == 'check':
            try:
                if is_xodr(args.file):
                    if args.road_param:
                        raise RoadError('--road-param: does not apply to .xodr files (use --road-id, --lane)')
                    return _check_xodr(args)
                if is_lanelet2(args.file):
                    road = road_from_args(args.file, args.road_id, args.lane, args.road_param)
                    print(f'OK {args.file} lanelets {args.road_id}: {_summary(road)}')
                    _print_notes(road)
                    return 0
                if args.road_id is not None or args.lane is not None or args.road_param:
                    raise RoadError('--road-id / --lane / --road-param: apply to .xodr and .osm maps only')
                road = Road.from_yaml(args.file)
            except RoadError as exc:
                print(f'nonplanar-road: error: {exc}', file=sys.stderr)
                return EXIT_INVALID
            print(f'OK {args.file}: {_summary(road)}')
            return 0
        if args.command == 'route':
            return _route(args)
        road = road_from_args(args.road, args.road_id, args.lane, args.road_param)
        out = plot_road(road, args.png)
        print(f'wrote {out} ({_summary(road)})')
        return 0
    except BrokenPipeError:
        raise  # the reader went away (| head): quiet_broken_pipe ends quietly, this is not an error of the input
    except (RoadError, UsageError, OSError) as exc:
        print(f'nonplanar-road: error: {exc}', file=sys.stderr)
        return EXIT_USAGE


if __name__ == '__main__':
    sys.exit(main())
