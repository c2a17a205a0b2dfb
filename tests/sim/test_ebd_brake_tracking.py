"""The EBD's brake command against the simulator: the wheel-inertia term and the tracking feedback.

Plant: nonplanar_sim_bridge's Simulator with the shipped config (load_config()) on a flat straight road, aero drag
and lift 0, no steering, from 24 m/s. The EBD (shipped defaults, the simulator's vehicle as its model) runs at
100 Hz on the simulated IMU and commands a constant force target F = -m 4.5 m/s^2; with drag 0 on a level road
the car's deceleration is the tire force over m, so the deceleration is measured as the slope of the speed (least
squares over a window after the transient). dt = 0.25 ms keeps the simulator's own wheel-spin integration error
out of the figures (at 1 kHz the integration made braking 1.8 % weak before its fix).
"""

from __future__ import annotations

import numpy as np
import pytest

from nonplanar_safety.ebd import ElectronicBrakeforceDistribution
from nonplanar_safety.ebd_params import EbdParams
from nonplanar_safety.road import load_road
from nonplanar_safety.tracking import DecelerationTracker, TrackingParams
from nonplanar_sim_bridge.model import Inputs, Simulator, State
from nonplanar_sim_bridge.scenario import load_config

DT = 0.00025  # [s] simulator step
CONTROL = 0.01  # [s] EBD period
DECEL = 4.5  # [m/s^2] target
SPEED = 24.0  # [m/s]


def _deceleration(wheel_inertia, tracking, window, brake_tau=None, stiffness=1.0):
    """Achieved deceleration [m/s^2] over ``window`` [s] and the last feedback [N]."""
    plant, sim, _, _ = load_config()
    plant = plant.replace(drag_coefficient=0.0, lift_coefficient=0.0)
    over = {'dt': DT, 'tire': sim.tire.scaled(stiffness=stiffness)}
    if brake_tau is not None:
        over['brake_tau'] = brake_tau
    sim = sim.replace(**over)
    s = Simulator(load_road('straight', {'length': 400.0}), plant, sim, State.rolling(s=5.0, speed=SPEED))
    ebd = ElectronicBrakeforceDistribution(plant, EbdParams(wheel_inertia=wheel_inertia))
    tracker = DecelerationTracker(TrackingParams(enable=tracking, reference_time_constant=brake_tau or 0.12))
    F = -plant.mass * DECEL
    n_ctrl = round(CONTROL / DT)
    inputs, short, rows, u = Inputs(), False, [], 0.0
    for k in range(round(window[1] / DT) + 1):
        if k % n_ctrl == 0:
            o = s.outputs()
            t = s.state.t
            measured = plant.mass * o.proper_acceleration_body[0]  # the EBD's tire force with drag 0
            u = tracker.update(t, F, measured, F, short).feedback  # B = 0: the whole target is the correction
            out = ebd.step(t, o.proper_acceleration_body, o.angular_rate_body, float(o.velocity_body[0]), F + u)
            alloc = out.allocation
            short = alloc.force_achieved - alloc.force_requested > ebd.params.saturation_force_tolerance
            inputs = Inputs(brake_torque=tuple(alloc.torques))
            if t >= window[0]:
                rows.append((t, s.state.v1))
        s.step(DT, inputs)
    t, v = np.array(rows).T
    return -np.polyfit(t, v, 1)[0], u


def test_constant_force_target_gives_the_target_deceleration_with_the_wheel_inertia_term():
    """With I_w a / r per braking wheel the car decelerates at F / m within 0.5 % (+0.09 % measured: slip and
    load-transfer effects the EBD does not model); without it 3 % short (-3.1 % measured: the spin inertia of
    four 1.2 kg m^2 wheels takes 4 I_w a / r^2 = 225 N of the 6.75 kN)."""
    with_term, _ = _deceleration(1.2, False, (1.5, 3.0))
    assert abs(with_term - DECEL) < 0.005 * DECEL, with_term
    without, _ = _deceleration(0.0, False, (1.5, 3.0))
    assert without < DECEL * (1 - 0.02), without


@pytest.mark.parametrize('wheel_inertia', [0.0, 1.2])
def test_tracking_feedback_removes_the_steady_error_in_the_simulator(wheel_inertia):
    """Brake lag 0.12 s, tire slip stiffness 10 % low; without the inertia term a 3 % model error to remove (with
    it, almost none): with the tracker the deceleration is within 0.3 % of the target from 2.5 s on (0.00 %
    measured); the feedback stays well inside its bound (0.3 x 6750 + 200 N)."""
    achieved, u = _deceleration(wheel_inertia, True, (2.5, 4.0), brake_tau=0.12, stiffness=0.9)
    assert abs(achieved - DECEL) < 0.003 * DECEL, achieved
    assert abs(u) < 0.5 * (0.3 * 1500 * DECEL + 200.0)
