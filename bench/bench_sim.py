"""Benchmark of the simulator physics alone (no ROS): real-time factor at 1 kHz.

Runs the paper's u-turn road (R 25 m, 30 % off-camber) from 20 m/s with the PI lane-keeping driver
(driver at 100 Hz, as the driver node would) and times only ``Simulator.step`` calls; also a flat-road
run (PlaneSurface) to separate the road library's cost. Writes ``out/bench/sim.json`` and prints one line.

    python bench/bench_sim.py [--seconds S] [--out PATH]
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
for sub in ('ros2_ws/src/nonplanar_safety', 'ros2_ws/src/nonplanar_sim_bridge'):
    if str(ROOT / sub) not in sys.path:
        sys.path.insert(0, str(ROOT / sub))

from nonplanar_safety.road import PlaneSurface, load_road  # noqa: E402
from nonplanar_sim_bridge.driver import Driver, brake_torques_from_force  # noqa: E402
from nonplanar_sim_bridge.model import Inputs, Simulator, State  # noqa: E402
from nonplanar_sim_bridge.scenario import load_config  # noqa: E402


def _run(road, seconds: float, speed: float) -> dict[str, float]:
    vehicle, sim_params, driver_params, loc = load_config()
    dt = sim_params.dt
    sim = Simulator(road, vehicle, sim_params, State.rolling(speed=speed, wheel_radius=sim_params.wheel_radius), loc)
    driver = Driver(driver_params, vehicle)
    curvature = getattr(road, 'curvature', None)
    s_end = getattr(road, 's_max', math.inf) - 1.0
    steps = round(seconds / dt)
    step_times = np.empty(steps)
    inputs = Inputs()
    done = 0
    for k in range(steps):
        st = sim.state
        if k % 10 == 0:
            v = math.hypot(st.v1, st.v2)
            kappa = float(curvature(min(st.s + 0.3 * v, s_end))) if curvature is not None else 0.0
            cmd = driver.update(st.t, 10 * dt, st.y, st.theta_s, v, kappa)
            inputs = Inputs(
                steer=cmd.steer, brake_torque=brake_torques_from_force(cmd.brake_force, vehicle, sim_params)
            )
        t0 = time.perf_counter()
        sim.step(dt, inputs)
        step_times[k] = time.perf_counter() - t0
        done += 1
        if sim.state.s >= s_end:
            break
    st_us = step_times[:done] * 1e6
    mean = float(st_us.mean())
    return {
        'steps': done,
        'sim_seconds': done * dt,
        'step_mean_us': mean,
        'step_median_us': float(np.median(st_us)),
        'step_p99_us': float(np.percentile(st_us, 99)),
        'real_time_factor_1khz': 1e6 * dt / mean,
        'loss_of_control': [f'{e.kind}@{e.t:.2f}s' for e in sim.events],
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=10.0, help='simulated seconds per case')
    parser.add_argument('--out', default=str(ROOT / 'out' / 'bench' / 'sim.json'))
    args = parser.parse_args(argv)
    uturn = _run(load_road('uturn', {'radius': 25}), args.seconds, 20.0)
    flat = _run(PlaneSurface(), args.seconds, 20.0)
    result = {
        'benchmark': 'sim_physics',
        'dt': 0.001,
        'uturn_20mps': uturn,
        'flat_20mps': flat,
        'target_real_time_factor': 10.0,
        'meets_target': uturn['real_time_factor_1khz'] >= 10.0,
        'python': platform.python_version(),
        'machine': platform.machine(),
    }
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2))
    print(
        f'sim physics @1kHz: uturn {uturn["step_mean_us"]:.1f} us/step (median {uturn["step_median_us"]:.1f}, '
        f'p99 {uturn["step_p99_us"]:.1f}) = {uturn["real_time_factor_1khz"]:.1f}x real time; flat '
        f'{flat["step_mean_us"]:.1f} us/step = {flat["real_time_factor_1khz"]:.1f}x; target 10x -> '
        f'{"OK" if result["meets_target"] else "MISSED"} ({out})'
    )
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
