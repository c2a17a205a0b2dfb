"""Benchmark of the predictive-braking SOCP: our Clarabel planner vs a CVXPY DPP formulation.

Scenario: the off-camber U-turn approach, v0 = 20 m/s, the vehicle at s0 = 0, 1, ..., 39 m
(cycled), coasting driver, horizon 120 m, N = 25, 50, 100, 200 stages. For each N:

* ours, full cycle: ``BrakingPlanner.plan`` wall time (stages + coefficients + assembly + solve);
  solver only: the Clarabel ``solve`` call (``PlanResult.timings.solve``).
* CVXPY: the same problem (same coefficients, hard constraints, same objective) with
  ``cp.Parameter`` for all coefficient data, built once, re-solved each cycle with Clarabel;
  full cycle = stages + coefficients + parameter update + ``prob.solve``; solver only =
  ``prob.solver_stats.solve_time``.

Both run in the same process, every size and both formulations interleaved round by round. Writes
``out/bench/safety.json`` (per N: median / p99 in ms, ratio CVXPY / ours, plus a least-squares
linear fit of the full-cycle median against N) and prints a table. Runs in well under a minute.

    python bench/bench_safety.py [--cycles C] [--cvxpy-cycles K] [--out PATH]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
for sub in ('ros2_ws/src/nonplanar_safety',):
    if str(ROOT / sub) not in sys.path:
        sys.path.insert(0, str(ROOT / sub))

import cvxpy as cp  # noqa: E402

from nonplanar_safety.limits import CONST, V2, VDOT, stage_coefficients  # noqa: E402
from nonplanar_safety.planner import BrakingPlanner, PlannerSettings, PlanStatus  # noqa: E402
from nonplanar_safety.road import load_road  # noqa: E402
from nonplanar_safety.road.surface import GRAVITY  # noqa: E402
from nonplanar_safety.stages import StageConfig, build_stages, path_length  # noqa: E402
from nonplanar_safety.vehicle import VehicleParams  # noqa: E402

SIZES = (25, 50, 100, 200)
HORIZON = 120.0
V0 = 20.0


def _stats(samples_s) -> dict[str, float]:
    a = np.asarray(samples_s) * 1e3
    return {'median_ms': float(np.median(a)), 'p99_ms': float(np.percentile(a, 99))}


class CvxpyPlanner:
    """The same SOCP in CVXPY with DPP parameters (built once), solved with Clarabel."""

    def __init__(self, vehicle: VehicleParams, n: int, settings: PlannerSettings):
        self.vehicle, self.n = vehicle, n
        W = vehicle.mass * GRAVITY
        self.W = W
        self.qs, self.ds = cp.Variable(n), cp.Variable(n)  # v^2 / 100, v_dot / g
        self.aF = cp.Parameter((3, n))
        self.bF = cp.Parameter((3, n))
        self.cF = cp.Parameter((3, n))
        self.aN = cp.Parameter((4, n))
        self.bN = cp.Parameter((4, n))
        self.cN = cp.Parameter((4, n))
        self.cont = cp.Parameter(n - 1, nonneg=True)
        self.w = cp.Parameter(n, nonneg=True)
        self.q0 = cp.Parameter(nonneg=True)
        self.Bn = cp.Parameter(n)

        def row(a, b, c, i):
            return cp.multiply(a[i], self.qs) + cp.multiply(b[i], self.ds) + c[i]

        f1, f2, f3 = (row(self.aF, self.bF, self.cF, i) for i in range(3))
        u = cp.Variable(n)  # F1 - B [m g], an explicit variable so that the objective stays DPP
        cons = [
            u == f1 - self.Bn,
            self.qs[0] == self.q0,
            self.qs[1:] == self.qs[:-1] + cp.multiply(self.cont, self.ds[:-1] + self.ds[1:]),
            self.qs >= 0,
            cp.SOC(vehicle.mu * f3, cp.vstack([f1, f2]), axis=0),
        ]
        cons += [row(self.aN, self.bN, self.cN, i) >= 0 for i in range(4)]
        obj = cp.sum(cp.multiply(self.w, cp.abs(u))) + 0.5 * settings.tie_break_weight * cp.sum(
            cp.multiply(self.w, cp.square(u))
        )
        self.f1 = f1
        self.prob = cp.Problem(cp.Minimize(obj), cons)
        if not self.prob.is_dpp():  # pragma: no cover
            raise RuntimeError('CVXPY problem is not DPP')

    def solve(self, coeffs, l, v0, B, **solver_options):
        W = self.W
        self.aF.value = (coeffs.F[:, :, V2] * 100.0 / W).T
        self.bF.value = (coeffs.F[:, :, VDOT] * GRAVITY / W).T
        self.cF.value = (coeffs.F[:, :, CONST] / W).T
        self.aN.value = (coeffs.loads[:, :, V2] * 100.0 / W).T
        self.bN.value = (coeffs.loads[:, :, VDOT] * GRAVITY / W).T
        self.cN.value = (coeffs.loads[:, :, CONST] / W).T
        dl = np.diff(l)
        self.cont.value = GRAVITY * dl / 100.0
        w = np.zeros(self.n)
        w[:-1] += 0.5 * dl / dl.mean()
        w[1:] += 0.5 * dl / dl.mean()
        self.w.value = w
        self.q0.value = v0 * v0 / 100.0
        self.Bn.value = np.broadcast_to(np.asarray(B, float) / W, (self.n,)).copy()
        self.prob.solve(solver=cp.CLARABEL, **solver_options)
        return np.sqrt(np.maximum(self.qs.value * 100.0, 0.0)), self.prob.solver_stats.solve_time


WARM_ROUNDS = 3  #: rounds discarded at the start (the first CVXPY solves include its canonicalisation)


def run(cycles: int = 200, cvxpy_cycles: int = 40) -> dict:
    """Every size and both formulations interleaved: each round runs, for each N in turn, ``cycles //
    cvxpy_cycles`` of our cycles and one CVXPY cycle, so that a slow minute of the machine falls on all of
    them alike (sizes run one after the other made the linear fit and the ratios depend on when each ran)."""
    vehicle = VehicleParams()
    road = load_road('uturn')
    settings = PlannerSettings()
    per_round = max(1, cycles // max(1, cvxpy_cycles))
    runs = {}
    for n in SIZES:
        config = StageConfig(horizon=HORIZON, n_stages=n)
        t_build = time.perf_counter()
        ref = CvxpyPlanner(vehicle, n, settings)
        runs[n] = {
            'config': config,
            'planner': BrakingPlanner(vehicle, config, settings),
            'ref': ref,
            'build_cvx': time.perf_counter() - t_build,
            **{key: [] for key in ('full', 'full_cpu', 'solve', 'iters', 'parts', 'cfull', 'cfull_cpu')},
            **{key: [] for key in ('csolve', 'csame')},
            'statuses': set(),
            'max_dv': 0.0,
        }
    for rnd in range(cvxpy_cycles + WARM_ROUNDS):
        keep = rnd >= WARM_ROUNDS
        for n in SIZES:
            st = runs[n]
            planner, config, ref = st['planner'], st['config'], st['ref']
            for j in range(per_round):
                s0 = float((rnd * per_round + j) % 40)
                c0 = time.process_time()
                t0 = time.perf_counter()
                r = planner.plan(road, s0, 0.0, 0.0, V0, 0.0)
                t1 = time.perf_counter()
                c1 = time.process_time()
                if keep:
                    st['full'].append(t1 - t0)
                    st['full_cpu'].append(c1 - c0)
                    st['solve'].append(r.timings.solve)
                    st['iters'].append(r.iterations)
                    st['parts'].append((r.timings.stages, r.timings.coefficients, r.timings.assembly))
                    st['statuses'].add(r.status.value)
            s0 = float(rnd % 40)
            c0 = time.process_time()
            t0 = time.perf_counter()
            stages = build_stages(road, s0, 0.0, 0.0, config)
            coeffs = stage_coefficients(road, vehicle, stages.s, stages.y)
            l = path_length(stages.s, coeffs.rates[:, 0])
            v_ref, solve_s = ref.solve(coeffs, l, V0, 0.0)
            t1 = time.perf_counter()
            c1 = time.process_time()
            # Same problem with our Clarabel settings (no equilibration / iterative refinement), solve only.
            _, same_s = ref.solve(coeffs, l, V0, 0.0, equilibrate_enable=False, iterative_refinement_enable=False)
            if keep:
                st['cfull'].append(t1 - t0)
                st['cfull_cpu'].append(c1 - c0)
                st['csolve'].append(solve_s)
                st['csame'].append(same_s)
                ours = planner.plan(road, s0, 0.0, 0.0, V0, 0.0)
                if ours.status is PlanStatus.OPTIMAL:
                    st['max_dv'] = max(st['max_dv'], float(np.max(np.abs(ours.v - v_ref))))
    results = {}
    for n in SIZES:
        st = runs[n]
        parts_a = np.median(np.asarray(st['parts']), axis=0) * 1e3
        entry = {
            'ours_full': _stats(st['full']),
            'ours_full_cpu': _stats(st['full_cpu']),
            'ours_solve': _stats(st['solve']),
            'ours_parts_median_ms': {
                'stages': float(parts_a[0]),
                'coefficients': float(parts_a[1]),
                'assembly': float(parts_a[2]),
            },
            'ours_build_ms': st['planner'].build_time * 1e3,
            'ours_iterations_median': float(np.median(st['iters'])),
            'ours_statuses': sorted(st['statuses']),
            'cvxpy_full': _stats(st['cfull']),
            'cvxpy_full_cpu': _stats(st['cfull_cpu']),
            'cvxpy_solve': _stats(st['csolve']),
            'cvxpy_solve_same_settings': _stats(st['csame']),
            'cvxpy_build_ms': st['build_cvx'] * 1e3,
            'max_speed_difference_m_s': st['max_dv'],
        }
        entry['ratio_full_cvxpy_over_ours'] = entry['cvxpy_full']['median_ms'] / entry['ours_full']['median_ms']
        entry['ratio_solve_cvxpy_over_ours'] = entry['cvxpy_solve']['median_ms'] / entry['ours_solve']['median_ms']
        entry['ratio_full_cpu_cvxpy_over_ours'] = (
            entry['cvxpy_full_cpu']['median_ms'] / entry['ours_full_cpu']['median_ms']
        )
        results[str(n)] = entry
    ns = np.array(SIZES, float)
    med = np.array([results[str(n)]['ours_full']['median_ms'] for n in SIZES])
    slope, intercept = np.polyfit(ns, med, 1)
    pred = slope * ns + intercept
    r2 = 1.0 - np.sum((med - pred) ** 2) / np.sum((med - med.mean()) ** 2)
    n100 = results['100']
    return {
        'benchmark': 'safety_socp',
        'scenario': f'uturn approach, v0 = {V0} m/s, horizon {HORIZON} m, coasting driver',
        'machine': {
            'python': platform.python_version(),
            'processor': platform.processor() or platform.machine(),
            'load_average_at_start': list(os.getloadavg()),
            'cpu_count': os.cpu_count(),
        },
        'note': 'wall-clock medians are inflated when other processes share the cores; *_cpu is process CPU time',
        'cycles': cycles,
        'cvxpy_cycles': cvxpy_cycles,
        'sizes': results,
        'linear_fit_full_median': {
            'slope_ms_per_stage': float(slope),
            'intercept_ms': float(intercept),
            'r2': float(r2),
            'ratio_200_over_100': float(med[-1] / med[-2]),
        },
        'targets': {
            'n100_full_median_le_3ms': bool(n100['ours_full']['median_ms'] <= 3.0),
            'n100_ge_3x_faster_than_cvxpy': bool(n100['ratio_full_cvxpy_over_ours'] >= 3.0),
            'roughly_linear_r2_ge_0_98': bool(r2 >= 0.98),
        },
    }


def _table(out: dict) -> str:
    lines = [
        f'safety SOCP benchmark ({out["scenario"]})',
        f'{"N":>5} {"full med":>9} {"full p99":>9} {"cpu med":>8} {"solve med":>10} {"solve p99":>10} {"iters":>6} '
        f'{"cvx full":>9} {"cvx p99":>8} {"cvx cpu":>8} {"cvx solve":>10} {"cvx s=set":>10} {"ratio":>6} '
        f'{"cpu ratio":>9} {"max dv":>8}',
    ]
    for n, e in out['sizes'].items():
        lines.append(
            f'{n:>5} {e["ours_full"]["median_ms"]:9.2f} {e["ours_full"]["p99_ms"]:9.2f} '
            f'{e["ours_full_cpu"]["median_ms"]:8.2f} '
            f'{e["ours_solve"]["median_ms"]:10.2f} {e["ours_solve"]["p99_ms"]:10.2f} '
            f'{e["ours_iterations_median"]:6.0f} {e["cvxpy_full"]["median_ms"]:9.2f} {e["cvxpy_full"]["p99_ms"]:8.2f} '
            f'{e["cvxpy_full_cpu"]["median_ms"]:8.2f} {e["cvxpy_solve"]["median_ms"]:10.2f} '
            f'{e["cvxpy_solve_same_settings"]["median_ms"]:10.2f} {e["ratio_full_cvxpy_over_ours"]:6.1f} '
            f'{e["ratio_full_cpu_cvxpy_over_ours"]:9.1f} {e["max_speed_difference_m_s"]:8.1e}'
        )
    fit = out['linear_fit_full_median']
    lines.append(
        '(ms; cpu = process CPU time; cvx s=set: CVXPY solve with our Clarabel settings; ratio = cvxpy full / ours '
        'full; max dv = largest speed difference [m/s])'
    )
    lines.append(
        f'linear fit of the full-cycle median: '
        f'{fit["slope_ms_per_stage"] * 1e3:.1f} us/stage + {fit["intercept_ms"]:.2f} ms, R^2 = {fit["r2"]:.3f}'
    )
    lines.append('targets: ' + ', '.join(f'{k}={v}' for k, v in out['targets'].items()))
    return '\n'.join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--cycles', type=int, default=200)
    p.add_argument('--cvxpy-cycles', type=int, default=40)
    p.add_argument('--out', default=str(ROOT / 'out' / 'bench' / 'safety.json'))
    args = p.parse_args(argv)
    out = run(args.cycles, args.cvxpy_cycles)
    path = Path(args.out)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=2) + '\n')
    print(_table(out))
    print(f'wrote {path}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
