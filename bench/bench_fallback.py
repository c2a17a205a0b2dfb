"""Benchmark of the planner's fallback after a missed solve (the time it adds to a cycle that is already late).

Every solve is made to miss (a 1 ns Clarabel time limit: status MaxTime at once), so each cycle runs the graded
fallback of :mod:`nonplanar_safety.planner` (candidates rolled out and checked without a solver). Cases, each at
N = 100 and 1000 stages, the shipped margins, 200 cycles:

* ``straight``: coasting at 5 m/s on a straight road: the driver's own command is feasible (zero correction);
* ``uturn``: the U-turn approach from 20 m/s at mu 0.8 with no stored plan: the constant-braking search over
  its 49 levels, the most a fallback does (a shifted plan that holds needs one rollout).

Writes ``out/bench/fallback.json`` (median / p99 of ``PlanResult.timings.fallback`` in ms, and the fallback kind
used) and prints a table. Runs in a few seconds.

    python bench/bench_fallback.py [--cycles C] [--out PATH]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
for sub in ('ros2_ws/src/nonplanar_safety',):
    if str(ROOT / sub) not in sys.path:
        sys.path.insert(0, str(ROOT / sub))

from nonplanar_safety.margins import SafetyMargins  # noqa: E402
from nonplanar_safety.planner import BrakingPlanner, PlannerSettings  # noqa: E402
from nonplanar_safety.road import load_road  # noqa: E402
from nonplanar_safety.stages import StageConfig  # noqa: E402
from nonplanar_safety.vehicle import VehicleParams  # noqa: E402

SIZES = (100, 1000)
MISSED = PlannerSettings(time_limit=1e-9)


def _case(name: str, n: int, cycles: int) -> dict:
    vehicle = VehicleParams(mu=0.8)
    config = StageConfig(horizon=120.0, n_stages=n)
    if name == 'straight':
        road, v0 = load_road('straight', {'length': 300.0}), 5.0
    else:
        road, v0 = load_road('uturn'), 20.0
    missing = BrakingPlanner(vehicle, config, MISSED, margins=SafetyMargins())
    times, kinds = [], set()
    for k in range(cycles):
        s0 = float(k % 20)
        missing.reset()
        r = missing.plan(road, s0, 0.0, 0.0, v0, 0.0)
        times.append(r.timings.fallback)
        kinds.add(r.fallback)
    a = np.asarray(times) * 1e3
    return {'median_ms': float(np.median(a)), 'p99_ms': float(np.percentile(a, 99)), 'fallback': sorted(kinds)}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--cycles', type=int, default=200)
    parser.add_argument('--out', default=str(ROOT / 'out' / 'bench' / 'fallback.json'))
    args = parser.parse_args(argv)
    results = {}
    print(f'{"case":>9} {"N":>5} {"median ms":>10} {"p99 ms":>8}  fallback')
    for name in ('straight', 'uturn'):
        for n in SIZES:
            cycles = args.cycles if n <= 100 else max(20, args.cycles // 10)
            res = _case(name, n, cycles)
            results[f'{name}_{n}'] = res
            print(f'{name:>9} {n:>5} {res["median_ms"]:10.3f} {res["p99_ms"]:8.3f}  {", ".join(res["fallback"])}')
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(results, indent=2))
    return 0


if __name__ == '__main__':
    sys.exit(main())
