"""Benchmark of the road library: Road.partials / geometry() per call, PatchSurface, Localizer.update.

Cases: one point (scalar-evaluation overhead), 4 points (the simulator's per-step call), 200 stations
(the safety planner's per-cycle call) on the default uturn and on config/roads/mountain_s_curve.yaml
(all profiles non-zero, clothoids), the same 200 stations on a PatchSurface, and a warm-started
Localizer.update along a drive. Reports median and p99 wall time per call [us], writes
``out/bench/road.json`` and prints a table. Runs in a few seconds.

    python bench/bench_road.py [--calls N] [--out PATH]
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
for sub in ('ros2_ws/src/nonplanar_safety',):
    if str(ROOT / sub) not in sys.path:
        sys.path.insert(0, str(ROOT / sub))

from nonplanar_safety.road import Localizer, PatchSurface, geometry, load_road, sample_patch  # noqa: E402

EXAMPLE = ROOT / 'ros2_ws/src/nonplanar_safety/config/roads/mountain_s_curve.yaml'


def _time(fn, calls: int) -> dict[str, float]:
    fn()
    t = np.empty(calls)
    for k in range(calls):
        t0 = time.perf_counter()
        fn()
        t[k] = time.perf_counter() - t0
    t *= 1e6
    return {'median_us': float(np.median(t)), 'p99_us': float(np.percentile(t, 99))}


def _bench_road(label: str, road, calls: int, res: dict) -> None:
    s1, y1 = np.array([70.0]), np.array([0.5])
    s4, y4 = np.full(4, 70.0) + [0, 0.1, 0.2, 0.3], np.array([0.8, -0.8, 0.8, -0.8])
    s200, y200 = np.linspace(10.0, 109.0, 200), np.zeros(200)
    res[f'{label}.partials[1]'] = _time(lambda: road.partials(s1, y1), calls)
    res[f'{label}.geometry[1]'] = _time(lambda: geometry(road.partials(s1, y1)), calls)
    res[f'{label}.geometry[4]'] = _time(lambda: geometry(road.partials(s4, y4)), calls)
    res[f'{label}.geometry[200]'] = _time(lambda: geometry(road.partials(s200, y200)), calls)
    patch = PatchSurface(sample_patch(road, 10.0, 100.0))
    res[f'{label}.patch.geometry[200]'] = _time(lambda: geometry(patch.partials(s200, y200)), calls)
    res[f'{label}.sample_patch(100 m)'] = _time(lambda: sample_patch(road, 10.0, 100.0), max(10, calls // 10))
    loc = Localizer(road)
    poses = []
    for s in np.linspace(5.0, road.s_max - 5.0, calls + 1):
        g = road.geometry(s, 0.3)
        poses.append((g.p.x + 0.5 * g.normal, g.body_frame(0.05)))
    it = iter(poses)
    res[f'{label}.localizer.update (warm)'] = _time(lambda: loc.update(*next(it)), calls)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--calls', type=int, default=3000)
    ap.add_argument('--out', type=Path, default=ROOT / 'out' / 'bench' / 'road.json')
    args = ap.parse_args()
    res: dict[str, dict[str, float]] = {}
    _bench_road('uturn', load_road('uturn'), args.calls, res)
    _bench_road('mountain', load_road(EXAMPLE), args.calls, res)
    result = {'python': sys.version.split()[0], 'numpy': np.__version__, 'machine': platform.machine(), 'cases': res}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + '\n')
    for k, v in res.items():
        print(f'{k:34s} median {v["median_us"]:8.1f} us   p99 {v["p99_us"]:8.1f} us')
    return 0


if __name__ == '__main__':
    sys.exit(main())
