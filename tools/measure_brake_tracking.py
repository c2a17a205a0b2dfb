"""Steady deceleration error of the EBD's brake command against a constant force target, in the simulator.

ROS-free: nonplanar_sim_bridge's Simulator (shipped config, aero drag and lift 0, flat straight road, no
steering) with a brake actuator lag ``--brake-tau`` and the tire's slip stiffnesses scaled by ``--stiffness``
(``TireParams.scaled``);
the EBD (shipped defaults, the simulator's vehicle as its model) at 100 Hz on the simulated IMU commands
F = -m ``--decel``, with and without the wheel-inertia term (EbdParams.wheel_inertia 1.2 / 0) and the tracking
feedback (DecelerationTracker, the whole target as the correction). The achieved deceleration is the slope of the
speed over ``--window`` (least squares; with drag 0 on a level road it is the tire force over m).

    python tools/measure_brake_tracking.py                # dt 0.25 ms and 1 ms, lag 0.12 s, stiffness 0.9
"""

from __future__ import annotations

import argparse

import numpy as np

from nonplanar_safety.ebd import ElectronicBrakeforceDistribution, tire_force
from nonplanar_safety.ebd_params import EbdParams
from nonplanar_safety.road import load_road
from nonplanar_safety.tracking import DecelerationTracker, TrackingParams
from nonplanar_sim_bridge.model import Inputs, Simulator, State
from nonplanar_sim_bridge.scenario import load_config

CONTROL_PERIOD = 0.01  # [s] EBD on the 100 Hz IMU


def achieved_deceleration(dt, wheel_inertia, tracking, args) -> tuple[float, float]:
    """(achieved deceleration [m/s^2] over the window, last feedback [N])."""
    plant, sim, _, _ = load_config()
    plant = plant.replace(drag_coefficient=0.0, lift_coefficient=0.0)
    sim = sim.replace(dt=dt, brake_tau=args.brake_tau, tire=sim.tire.scaled(args.stiffness, args.combined))
    s = Simulator(load_road('straight', {'length': 1000.0}), plant, sim, State.rolling(s=5.0, speed=args.speed))
    ebd = ElectronicBrakeforceDistribution(plant, EbdParams(wheel_inertia=wheel_inertia))
    tracker = DecelerationTracker(TrackingParams(enable=tracking))
    target = -plant.mass * args.decel
    n_ctrl = round(CONTROL_PERIOD / dt)
    inputs, short, rows, u = Inputs(), False, [], 0.0
    for k in range(round(args.window[1] / dt) + 1):
        if k % n_ctrl == 0:
            o = s.outputs()
            t, v = s.state.t, float(o.velocity_body[0])
            measured = float(tire_force(plant, o.proper_acceleration_body, v, float(o.velocity_body[1]))[0])
            u = tracker.update(t, target, measured, target, short).feedback
            alloc = ebd.step(t, o.proper_acceleration_body, o.angular_rate_body, v, target + u).allocation
            short = alloc.force_achieved - alloc.force_requested > ebd.params.saturation_force_tolerance
            inputs = Inputs(brake_torque=tuple(alloc.torques))
            if t >= args.window[0]:
                rows.append((t, s.state.v1))
        s.step(dt, inputs)
    t, v = np.array(rows).T
    return float(-np.polyfit(t, v, 1)[0]), u


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--dt', type=float, nargs='+', default=[0.00025, 0.001], help='simulator steps [s]')
    p.add_argument('--brake-tau', type=float, default=0.12, help='brake actuator lag [s]')
    p.add_argument('--stiffness', type=float, default=0.9, help='TireParams.scaled: factor on the slip stiffnesses')
    p.add_argument('--combined', type=float, default=1.0, help='TireParams.scaled: factor on the combined-slip B')
    p.add_argument('--decel', type=float, default=4.5, help='target deceleration [m/s^2]')
    p.add_argument('--speed', type=float, default=24.0, help='initial speed [m/s]')
    p.add_argument('--window', type=float, nargs=2, default=[2.5, 4.0], help='measurement window [s]')
    args = p.parse_args(argv)
    print(f'target {args.decel} m/s^2 from {args.speed} m/s, brake lag {args.brake_tau} s, stiffness x{args.stiffness}')
    print('dt [ms]  inertia  tracking  achieved [m/s^2]  error [%]  feedback [N]')
    for dt in args.dt:
        for inertia in (0.0, 1.2):
            for tracking in (False, True):
                a, u = achieved_deceleration(dt, inertia, tracking, args)
                err = 100.0 * (a - args.decel) / args.decel
                print(f'{dt * 1e3:7.2f}  {inertia:7.1f}  {tracking!s:8}  {a:16.4f}  {err:+9.2f}  {u:12.1f}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
