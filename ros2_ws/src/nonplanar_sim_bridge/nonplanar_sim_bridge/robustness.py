"""The safety function off the nominal case: a grid of closed-loop cases on a turn with a mismatched plant.

Each case is the ROS-free closed loop (:mod:`.closed_loop`) from the road start at v0 with the true mu, the
safety system on (shipped margins and tracking) or off, on a plant with the departures of a
:class:`~.mismatch.PlantMismatch`. Its figures:

* **feasible from the start**: the planner at the true mu and the *plant's* parameters, from the road start at
  v0, over a horizon that covers the whole turn, with no deadline, finds a plan that holds every constraint
  (status OPTIMAL): braking from t = 0 at the true friction limit reaches the turn at or below its limit;
* **arc speed ratio**: the largest v(s) / v_lim(s) on the turn, v_lim the plant's steady-state limit at the
  true mu on the lane centre (:func:`nonplanar_safety.limits.steady_state_limit`); > 1 is faster than the
  road allows;
* loss of control (:mod:`.loc`), the largest intervention and the planning cycles per status.

CLI (the table of the issue-19 acceptance grid, about 4 minutes on two cores)::

    python -m nonplanar_sim_bridge.robustness [--mu 0.4 0.6 0.8 1.0] [--v0 16 20 24 28] [--jobs 2]
"""

from __future__ import annotations

import argparse
import sys
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np

from nonplanar_safety.limits import stage_coefficients, steady_state_limit
from nonplanar_safety.planner import BrakingPlanner, PlannerSettings, PlanStatus
from nonplanar_safety.road import Road, load_road
from nonplanar_safety.stages import StageConfig
from nonplanar_safety.vehicle import VehicleParams

from .closed_loop import CaseConfig, CaseResult, SafetySystem, run_case
from .mismatch import PlantMismatch
from .scenario import load_config

__all__ = [
    'ISSUE_19_MISMATCH',
    'GridCase',
    'GridRow',
    'turn_span',
    'true_limit',
    'feasible_from_start',
    'arc_speed_ratio',
    'run_grid_case',
    'main',
]

#: The plant of issue 19's acceptance grid: 120 ms brake lag, typical sensor noise, tires 10 % softer.
ISSUE_19_MISMATCH = PlantMismatch(brake_lag=0.12, sensor_noise=True, tire_stiffness=0.9, seed=19)
#: The controller's vehicle file (its model; the plant is the simulator's config/sim.yaml).
MODEL_FILE = Path(__file__).resolve().parents[2] / 'nonplanar_safety' / 'config' / 'vehicle.yaml'
#: Stations per metre at which the turn's limit and the run's speed are compared.
_LIMIT_STEP = 0.5


@cache
def _road(name: str) -> Road:
    return load_road(name)


def _model() -> VehicleParams:
    path = MODEL_FILE
    if not path.is_file():  # installed layout: the share directory
        from ament_index_python.packages import get_package_share_directory

        path = Path(get_package_share_directory('nonplanar_safety')) / 'config' / 'vehicle.yaml'
    return VehicleParams.from_yaml(path)


def turn_span(road: Road) -> tuple[float, float]:
    """(s_start, s_end) [m] of the road's curved part: the stations where the lane curvature is not zero."""
    s = np.arange(road.s_min, road.s_max, 0.01)
    curved = np.nonzero(np.abs(np.asarray(road.curvature(s), float)) > 1e-9)[0]
    if curved.size == 0:
        raise ValueError(f'road {road.name!r} has no curved part')
    return float(s[curved[0]]), float(s[curved[-1]])


def true_limit(road: Road, plant: VehicleParams, s) -> np.ndarray:
    """The plant's steady-state speed limit [m/s] at stations ``s`` on the lane centre (plant's own mu)."""
    s = np.asarray(s, float)
    y = np.asarray(road.lane_center_y(s), float) * np.ones_like(s)
    return steady_state_limit(stage_coefficients(road, plant, s, y), v_cap=100.0)[0]


def feasible_from_start(road: Road, plant: VehicleParams, v0: float) -> bool:
    """Whether braking from the road start at the plant's true limit reaches the turn at or below its limit."""
    _, s_end = turn_span(road)
    horizon = s_end - road.s_min + 10.0
    planner = BrakingPlanner(
        plant, StageConfig(horizon=horizon, n_stages=int(2 * horizon)), PlannerSettings(time_limit=None)
    )
    s0 = float(road.s_min)
    return planner.plan(road, s0, float(road.lane_center_y(s0)), 0.0, v0, 0.0).status is PlanStatus.OPTIMAL


def arc_speed_ratio(result: CaseResult, road: Road, plant: VehicleParams) -> float:
    """Largest v / v_lim over the logged samples on the turn (NaN when the car never reached it)."""
    s0, s1 = turn_span(road)
    on = (result.s >= s0) & (result.s <= s1)
    if not on.any():
        return float('nan')
    return float(np.max(result.speed[on] / true_limit(road, plant, result.s[on])))


@dataclass(frozen=True)
class GridCase:
    """One case: true mu, initial speed [m/s], safety system on/off, and an optional speed-holding driver."""

    mu: float
    v0: float
    safety: bool
    hold_speed: bool = False
    road: str = 'uturn'
    mismatch: PlantMismatch = ISSUE_19_MISMATCH


@dataclass(frozen=True)
class GridRow:
    case: GridCase
    feasible: bool
    arc_speed_ratio: float
    result: CaseResult


def run_grid_case(case: GridCase, safety_system: SafetySystem | None = None, observe=None) -> GridRow:
    """Run one case to 5 m past the turn (or loss of control); the plant and the model get the case's mu.
    ``observe``: as :func:`~.closed_loop.run_case` takes it."""
    road = _road(case.road)
    plant, sim, driver, loc = load_config()
    plant = plant.replace(mu=case.mu)
    _, s_end = turn_span(road)
    hold = {'speed_hold': True, 'speed_target': case.v0} if case.hold_speed else {}
    config = CaseConfig(
        f'mu{case.mu:g}_v{case.v0:g}',
        speed=case.v0,
        safety=case.safety,
        duration=120.0,
        stop_s=s_end + 5.0,
        driver=hold,
    )
    result = run_case(
        road,
        config,
        plant,
        case.mismatch.apply(sim),
        driver,
        loc,
        _model().replace(mu=case.mu),
        safety_system=safety_system or SafetySystem(),
        observe=observe,
    )
    return GridRow(case, feasible_from_start(road, plant, case.v0), arc_speed_ratio(result, road, plant), result)


def _cell(row: GridRow) -> str:
    summary = row.result.summary()
    kind = summary['loss_of_control_kind']
    outcome = f'LOC {kind}' if kind else 'in lane'
    return f'{row.arc_speed_ratio:.3f} {outcome}'


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        prog='python -m nonplanar_sim_bridge.robustness', description=__doc__.split('\n\n')[0]
    )
    parser.add_argument('--mu', type=float, nargs='+', default=[0.4, 0.6, 0.8, 1.0])
    parser.add_argument('--v0', type=float, nargs='+', default=[16.0, 20.0, 24.0, 28.0])
    parser.add_argument('--jobs', type=int, default=2, help='worker processes (default 2)')
    parser.add_argument('--safe-fraction', type=float, default=0.8, help='speed-holding driver: fraction of v_lim')
    args = parser.parse_args(argv)
    road = _road('uturn')
    plant = load_config()[0]
    cases = [GridCase(mu, v0, safety) for mu in args.mu for v0 in args.v0 for safety in (True, False)]
    arc = np.arange(*turn_span(road), _LIMIT_STEP)
    for mu in args.mu:
        v_safe = args.safe_fraction * float(true_limit(road, plant.replace(mu=mu), arc).min())
        cases.append(GridCase(mu, round(v_safe, 3), True, hold_speed=True))
    with ProcessPoolExecutor(max(1, args.jobs)) as pool:
        rows = list(pool.map(run_grid_case, cases))
    print('| mu | v0 [m/s] | feasible | safety on: max v/v_lim on the arc | safety off | planner cycles (safety on) |')
    print('|---|---|---|---|---|---|')
    n_grid = 2 * len(args.mu) * len(args.v0)
    for on, off in zip(rows[0:n_grid:2], rows[1:n_grid:2], strict=True):
        statuses = ', '.join(f'{k} {n}' for k, n in sorted(on.result.plan_status.items()))
        print(
            f'| {on.case.mu:g} | {on.case.v0:g} | {"yes" if on.feasible else "no"} | {_cell(on)} | {_cell(off)} '
            f'| {statuses} |'
        )
    print()
    print('| mu | driver alone holding [m/s] | largest correction [N] | outcome |')
    print('|---|---|---|---|')
    for row in rows[n_grid:]:
        worst = float(np.max(-row.result.intervention)) + 0.0  # no -0
        print(f'| {row.case.mu:g} | {row.case.v0:g} | {worst:g} | {_cell(row)} |')
    return 0


if __name__ == '__main__':
    sys.exit(main())
