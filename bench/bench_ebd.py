"""Benchmark of the EBD core: brake allocation (OSQP QP) and wheel-load estimation per call.

Feeds a seeded stream of varied operating points (mu 0.2-1.0, deceleration 0-1.1 mu g, lateral
0-0.6 mu g, yaw-moment targets in half the segments) through one warm-started allocator, as the node does, and reports
the median and p99 of the wall time of ``BrakeAllocator.allocate`` (validation + limits + QP +
post-processing) and of OSQP's own run time; plus the estimator update. Writes
``out/bench/ebd.json`` and prints one line. Runs in a few seconds.

    python bench/bench_ebd.py [--calls N] [--seed S] [--out PATH]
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

from nonplanar_safety.ebd import AllocationStatus, BrakeAllocator, WheelLoadEstimator  # noqa: E402
from nonplanar_safety.ebd_params import EbdParams  # noqa: E402
from nonplanar_safety.road.surface import GRAVITY  # noqa: E402
from nonplanar_safety.vehicle import VehicleParams  # noqa: E402


def _stats(samples_s: list[float]) -> dict[str, float]:
    a = np.asarray(samples_s) * 1e3
    return {
        'median_ms': float(np.median(a)),
        'p99_ms': float(np.percentile(a, 99)),
        'max_ms': float(a.max()),
    }


def run(calls: int = 5000, seed: int = 0) -> dict[str, object]:
    vehicle = VehicleParams()
    params = EbdParams()
    estimator = WheelLoadEstimator(vehicle, params)
    allocator = BrakeAllocator(vehicle, params)
    rng = np.random.default_rng(seed)
    m = vehicle.mass
    # A smooth-ish stream (random walk) so that warm starting sees realistic cycle-to-cycle changes,
    # with jumps every 200 calls.
    decel, lat, mu, yaw = 0.3, 0.0, 0.8, 0.0
    alloc_wall, alloc_osqp, est_wall, iters = [], [], [], []
    fallbacks = saturated = 0
    dt = 0.01
    warmup = 50
    for k in range(calls + warmup):
        if k % 200 == 0:
            mu = rng.uniform(0.2, 1.0)
            decel, lat = mu * rng.uniform(0.0, 1.1), mu * rng.uniform(-0.6, 0.6)  # [g]; some beyond mu
            yaw = 0.0 if rng.uniform() < 0.5 else rng.uniform(-600.0, 600.0)  # [N m], half the segments zero
        decel = float(np.clip(decel + 0.02 * rng.standard_normal(), 0.0, 1.2))
        lat = float(np.clip(lat + 0.02 * rng.standard_normal(), -0.7, 0.7))
        accel = [-decel * GRAVITY, lat * GRAVITY, GRAVITY]
        gyro = 0.05 * rng.standard_normal(3)
        t0 = time.perf_counter()
        est = estimator.update(k * dt, accel, gyro, 20.0)
        t1 = time.perf_counter()
        res = allocator.allocate(-decel * m * GRAVITY, est.contact_loads, est.lateral_force, yaw, mu)
        if k < warmup:
            continue
        est_wall.append(t1 - t0)
        alloc_wall.append(res.total_time)
        alloc_osqp.append(res.solve_time)
        iters.append(res.solver_iterations)
        fallbacks += res.status is AllocationStatus.FALLBACK
        saturated += res.saturated
    return {
        'benchmark': 'ebd',
        'calls': calls,
        'seed': seed,
        'allocation': _stats(alloc_wall),
        'osqp_run_time': _stats(alloc_osqp),
        'estimator_update': _stats(est_wall),
        'osqp_iterations': {'median': float(np.median(iters)), 'max': int(max(iters))},
        'fallbacks': int(fallbacks),
        'saturated_fraction': saturated / calls,
        'python': platform.python_version(),
        'machine': platform.machine(),
    }


def main(argv: list[str] | None = None) -> dict[str, object]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--calls', type=int, default=5000)
    ap.add_argument('--seed', type=int, default=0)
    ap.add_argument('--out', type=Path, default=ROOT / 'out' / 'bench' / 'ebd.json')
    args = ap.parse_args(argv)
    result = run(args.calls, args.seed)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + '\n')
    a, o, e = result['allocation'], result['osqp_run_time'], result['estimator_update']
    print(
        f'ebd: allocation median {a["median_ms"]:.3f} ms p99 {a["p99_ms"]:.3f} ms '
        f'(osqp {o["median_ms"]:.3f}/{o["p99_ms"]:.3f} ms, iters median {result["osqp_iterations"]["median"]:.0f} '
        f'max {result["osqp_iterations"]["max"]}), estimator median {e["median_ms"]:.3f} ms p99 {e["p99_ms"]:.3f} ms, '
        f'fallbacks {result["fallbacks"]}/{result["calls"]}, saturated {result["saturated_fraction"]:.0%} '
        f'-> {args.out}'
    )
    return result


if __name__ == '__main__':
    main()
