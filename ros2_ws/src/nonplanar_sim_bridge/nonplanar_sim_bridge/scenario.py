"""Closed-loop scenario runner (simulator + driver, no ROS, no EBD) and a small CLI.

Used for the paper's u-turn case and by the tests. The driver's brake-force demand is
split over the wheels with :func:`.driver.brake_torques_from_force` (static load fractions).

CLI: ``python -m nonplanar_sim_bridge.scenario --road uturn --speed 20 --brake none``
"""

from __future__ import annotations

import argparse
import functools
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from nonplanar_safety.road.surface import Surface
from nonplanar_safety.vehicle import VehicleParams

from .driver import Driver, DriverParams, brake_torques_from_force, drive_torques_from_force, lane_centre, lane_preview
from .loc import LocParams, LossOfControlEvent
from .model import Inputs, Simulator, State
from .params import SimParams, load_sim_yaml

__all__ = [
    'ScenarioResult',
    'run_scenario',
    'default_config_path',
    'load_config',
    'cached_config',
    'cached_road',
    'main',
]


@dataclass(frozen=True)
class ScenarioResult:
    """Logged histories (each (K,), at ``log_period``) and the loss-of-control events.

    t [s], s, y [m], theta_s [rad], speed [m/s], sideslip [rad], yaw_rate [rad/s], steer [rad],
    brake_force [N] (driver demand, <= 0), min_load [N] (smallest of the four wheel loads),
    loads (K, 4) [N], position (K, 3) [m] world CoM.
    """

    t: np.ndarray
    s: np.ndarray
    y: np.ndarray
    theta_s: np.ndarray
    speed: np.ndarray
    sideslip: np.ndarray
    yaw_rate: np.ndarray
    steer: np.ndarray
    brake_force: np.ndarray
    min_load: np.ndarray
    loads: np.ndarray
    position: np.ndarray
    events: tuple[LossOfControlEvent, ...]
    wall_time: float

    @property
    def lost_control(self) -> bool:
        return bool(self.events)


def default_config_path() -> Path:
    """The package's ``config/sim.yaml`` (source tree or installed share directory)."""
    here = Path(__file__).resolve().parent
    for cand in (here.parent / 'config' / 'sim.yaml', here / 'config' / 'sim.yaml'):
        if cand.is_file():
            return cand
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory('nonplanar_sim_bridge')) / 'config' / 'sim.yaml'
    except Exception:
        return here.parent / 'config' / 'sim.yaml'


def load_config(path: str | Path | None = None):
    """(VehicleParams, SimParams, DriverParams, LocParams) from a sim YAML file (default: the package's)."""
    path = Path(path) if path is not None else default_config_path()
    data = load_sim_yaml(path)
    vehicle = VehicleParams.from_mapping(data.get('vehicle') or {})
    sim = SimParams.from_yaml(path)
    driver = DriverParams.from_mapping(data.get('driver') or {})
    loc = LocParams.from_mapping(data.get('loc') or {})
    return vehicle, sim, driver, loc


@functools.lru_cache(maxsize=4)
def cached_config(path: str = ''):
    """:func:`load_config` of ``path`` ('' = the package's), memoised: the nodes rebuild their configuration on
    every parameter update and should not re-read the file each time. Treat the result as read-only."""
    return load_config(path or None)


@functools.lru_cache(maxsize=4)
def cached_road(name: str, params: str = ''):
    """``load_road(name, params.split())`` (a built-in road's ``key=value`` overrides, space-separated),
    memoised as :func:`cached_config` is."""
    from nonplanar_safety.road import load_road

    return load_road(name, params.split() if params.strip() else None)


def run_scenario(
    road: Surface,
    vehicle: VehicleParams,
    sim_params: SimParams,
    driver_params: DriverParams,
    speed: float,
    duration: float,
    loc_params: LocParams | None = None,
    s0: float = 0.0,
    control_period: float = 0.01,
    log_period: float = 0.02,
    stop_after_loss: float | None = 1.0,
) -> ScenarioResult:
    """Run the driver + simulator closed loop from a free-rolling start at ``speed`` [m/s].

    Stops at ``duration`` [s], at the end of the road (s >= road.s_max - 1 m), or
    ``stop_after_loss`` s after the first loss of control (None: never).
    """
    import time

    dt = sim_params.dt
    state = State.rolling(s=s0, y=lane_centre(road, s0), speed=speed, wheel_radius=sim_params.wheel_radius)
    sim = Simulator(road, vehicle, sim_params, state, loc_params)
    driver = Driver(driver_params, vehicle)
    has_curvature = getattr(road, 'curvature', None) is not None
    s_end = getattr(road, 's_max', math.inf) - 1.0
    n_ctrl = max(1, round(control_period / dt))
    n_log = max(1, round(log_period / dt))
    n_steps = round(duration / dt)
    rows = []
    inputs = Inputs()
    cmd_b = 0.0
    t_loss = None
    wall0 = time.perf_counter()
    for k in range(n_steps):
        st = sim.state
        if k % n_ctrl == 0:
            v = math.hypot(st.v1, st.v2)
            if has_curvature:
                view = lane_preview(road, st.s, v, driver_params.preview_time)
                kappa, y_ref = view.curvature, view.y_ref
            else:
                kappa, y_ref = sim.road_curvature, 0.0
            cmd = driver.update(st.t, n_ctrl * dt, st.y, st.theta_s, v, kappa, y_ref=y_ref)
            cmd_b = cmd.brake_force
            inputs = Inputs(
                steer=cmd.steer,
                brake_torque=brake_torques_from_force(cmd.brake_force, vehicle, sim_params),
                drive_torque=drive_torques_from_force(cmd.drive_force, sim_params),
            )
        if k % n_log == 0:
            o = sim.outputs()
            loads = o.wheel_loads.tolist()
            rows.append(
                (
                    st.t,
                    st.s,
                    st.y,
                    st.theta_s,
                    math.hypot(st.v1, st.v2),
                    math.atan2(st.v2, max(st.v1, 1e-3)),
                    st.w3,
                    st.steer,
                    cmd_b,
                    min(loads),
                    *loads,
                    *o.position.tolist(),
                )
            )
        sim.step(dt, inputs)
        if sim.events and t_loss is None:
            t_loss = sim.state.t
        if stop_after_loss is not None and t_loss is not None and sim.state.t - t_loss >= stop_after_loss:
            break
        if sim.state.s >= s_end or sim.state.s <= getattr(road, 's_min', -math.inf):
            break
    wall = time.perf_counter() - wall0
    a = np.array(rows)
    return ScenarioResult(
        t=a[:, 0],
        s=a[:, 1],
        y=a[:, 2],
        theta_s=a[:, 3],
        speed=a[:, 4],
        sideslip=a[:, 5],
        yaw_rate=a[:, 6],
        steer=a[:, 7],
        brake_force=a[:, 8],
        min_load=a[:, 9],
        loads=a[:, 10:14],
        position=a[:, 14:17],
        events=tuple(sim.events),
        wall_time=wall,
    )


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description='Run the simulator with the driver model on a road (no ROS, no EBD).')
    parser.add_argument('--road', default='uturn', help='built-in road name or YAML road file')
    parser.add_argument('--config', default=None, help='sim YAML (default: the package config/sim.yaml)')
    parser.add_argument('--speed', type=float, default=20.0, help='initial speed [m/s]')
    parser.add_argument('--duration', type=float, default=10.0, help='[s]')
    parser.add_argument('--brake', choices=('none', 'impulsive', 'constant'), default=None)
    parser.add_argument('--brake-decel', type=float, default=None, help='pedal deceleration demand [m/s^2]')
    parser.add_argument('--brake-delay', type=float, default=None, help='[s]')
    parser.add_argument('--brake-duration', type=float, default=None, help='[s] (0: held)')
    args = parser.parse_args(argv)
    from nonplanar_safety.road import load_road

    vehicle, sim, driver, loc = load_config(args.config)
    over = {}
    if args.brake is not None:
        over['brake_profile'] = args.brake
    if args.brake_decel is not None:
        over['brake_decel'] = args.brake_decel
    if args.brake_delay is not None:
        over['brake_delay'] = args.brake_delay
    if args.brake_duration is not None:
        over['brake_duration'] = args.brake_duration
    driver = driver.replace(**over)
    road = load_road(args.road, {}) if not Path(args.road).is_file() else load_road(args.road)
    res = run_scenario(road, vehicle, sim, driver, args.speed, args.duration, loc)
    print(
        f'road={args.road} v0={args.speed:.1f} m/s brake={driver.brake_profile} simulated {res.t[-1]:.2f} s '
        f'in {res.wall_time:.2f} s wall; final s={res.s[-1]:.1f} m y={res.y[-1]:.2f} m v={res.speed[-1]:.1f} m/s'
    )
    for ev in res.events:
        print(f'  loss of control: t={ev.t:.3f} s {ev.kind} value={ev.value:.3f} {ev.detail}')
    if not res.events:
        print('  no loss of control')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
