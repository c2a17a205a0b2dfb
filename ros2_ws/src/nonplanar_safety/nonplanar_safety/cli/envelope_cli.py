"""``nonplanar-envelope``: steady-state safe-speed envelope and predictive braking profile of a road.

Usage::

    nonplanar-envelope --road ROAD [--road-param k=v ...] [--mu MU] [--vehicle FILE]
                       [--vehicle-param k=v ...] [--road-model nonplanar|planar]
                       [--v0 V --stages N --horizon L [--time-limit SECONDS]] [--ds DS] [--json]
                       [--png FILE]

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

``--png FILE`` plots the envelope (and the profile) over s. The envelope is drawn up to :func:`png_clip_speed`
(1.5 x its lowest value + 10 m/s, at least 1.1 x the profile's top speed) so that the binding stretches stay
readable: the stations above (V_CAP where nothing binds) are shaded, and the legend gives that speed and
how many stations it clips. Where some v_min > 0 the lower bound is drawn too, and stations with no safe
speed are shaded red.

JSON output (``--json``), one object::

    {"road": str, "road_model": str, "mu": float, "v_cap": float,
     "stations": {"s": [m], "v_min": [m/s], "v_max": [m/s], "binding": [str], "binding_min": [str],
                  "safe": [bool]},
     "profile": {"l": [m], "s": [m], "v": [m/s], "v_dot": [m/s^2], "F1_minus_B": [N],
                 "status": str, "message": str} or null (without --v0)}

``binding`` is the constraint that sets v_max, ``binding_min`` the one that sets v_min ('none' where v_min = 0),
``safe`` is v_min <= v_max (false: no steady speed up to v_cap is safe, and then v_max = 0).

Exit codes: 0 success; 1 the profile is not 'optimal' (status 'soft_fallback': an infeasible start, the
best achievable braking; 'below_min_speed': slower than the lowest safe speed of a steep bank, no extra braking;
'time_limit' or 'solver_failed': a fallback plan, named in the message): the
output (table or JSON) is printed all the same, and a one-line note on stderr; 2 bad input (unknown road
or parameter, malformed vehicle file, invalid numbers), with a one-line message on stderr. Output into a pipe
closed early (``| head -1``) ends quietly with exit code 1 (:func:`~nonplanar_safety.cli.cliutil.quiet_broken_pipe`).
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Sequence
from typing import TYPE_CHECKING

from ..cli.cliutil import ArgumentParser, quiet_broken_pipe

# numpy, the road library (scipy) and the planner (clarabel) are imported by the functions that use them, after
# the arguments are parsed: `--help` and a usage error do not wait for them.
if TYPE_CHECKING:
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


class _UsageError(Exception):
    pass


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
    p.add_argument('--road-param', action='append', default=[], metavar='K=V', help='built-in road parameter')
    p.add_argument('--mu', type=float, default=None, help='road adherence (overrides the vehicle file)')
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
            raise _UsageError(f'{what} {entry!r}: expected key=value')
        k, v = (x.strip() for x in entry.split('=', 1))
        try:
            out[k] = float(v)
        except ValueError:
            raise _UsageError(f'{what} {k}: expected a number, got {v!r}') from None
    return out


def _vehicle(args) -> VehicleParams:
    from ..vehicle import VehicleParams

    overrides = _parse_kv(args.vehicle_param, 'vehicle parameter')
    if args.mu is not None:
        overrides['mu'] = args.mu
    if args.vehicle is not None:
        return VehicleParams.from_yaml(args.vehicle, **overrides)
    return VehicleParams().replace(**overrides)


def compute(args) -> dict:
    """Envelope (and profile with ``args.v0``) as the JSON-ready dict described in the module docstring."""
    import numpy as np

    from ..limits import select_surface, stage_coefficients, steady_state_window
    from ..planner import BrakingPlanner, PlannerSettings
    from ..road import road_from_args
    from ..stages import StageConfig

    for name in ('ds', 'horizon', 'v0', 'mu', 'time_limit'):
        value = getattr(args, name)
        if value is not None and not math.isfinite(value):
            raise _UsageError(f'--{name.replace("_", "-")} must be finite, got {value}')
    if args.ds <= 0.0:
        raise _UsageError(f'--ds must be > 0, got {args.ds}')
    vehicle = _vehicle(args)
    road = road_from_args(args.road, args.road_id, args.lane, args.road_param)
    surface = select_surface(road, args.road_model)
    s = np.arange(road.s_min, road.s_max + 1e-9, args.ds)
    y = np.asarray(road.lane_center_y(s), float) * np.ones_like(s)
    coeffs = stage_coefficients(surface, vehicle, s, y)
    window = steady_state_window(coeffs, v_cap=V_CAP)
    out = {
        'road': road.name,
        'road_model': args.road_model,
        'mu': vehicle.mu,
        'v_cap': V_CAP,
        'stations': {
            's': s.tolist(),
            'v_min': window.v_min.tolist(),
            'v_max': window.v_max.tolist(),
            'binding': list(window.binding_max),
            'binding_min': list(window.binding_min),
            'safe': window.safe.tolist(),
        },
        'profile': None,
    }
    if args.v0 is not None:
        if args.v0 < 0.0:
            raise _UsageError(f'--v0 must be >= 0, got {args.v0}')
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
    print(f'road {out["road"]} ({out["road_model"]} model), mu = {out["mu"]:g}', file=stream)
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
    print(f'{"s [m]":>8} {"v_min [m/s]":>12} {"v_max [m/s]":>12}  binding (v_max, v_min)', file=stream)
    step = max(1, len(s) // 40)
    for k in range(0, len(s), step):
        note = '' if safe[k] else '  no safe speed'
        print(f'{s[k]:8.1f} {v_lo[k]:12.2f} {v[k]:12.2f}  {b[k]}, {b_lo[k]}{note}', file=stream)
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
    except (_UsageError, RoadError, VehicleParamsError, StageError, LimitsError, PlannerInputError, OSError) as exc:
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
