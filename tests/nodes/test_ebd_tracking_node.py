"""ebd_node's tracking feedback in-process on sim time: the test is the plant.

Each 20 ms step the test publishes the IMU sample of a car whose brakes give 90 % of the commanded force through
the 0.12 s actuator lag (a -10 % gain error), with the pedal, the correction and the odometry; the node's brake
command then drives the plant. The node must bring the measured force to the plan B + c, stay out while there is
no correction, switch off and reset on a stale correction or odometry, and keep its diagnostics such that
re-running ElectronicBrakeforceDistribution.step on the recorded values gives the published torques (what
nonplanar-replay --check does).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from rostest_util import ebd_node_harness

from nonplanar_msgs_py import BrakeCorrection, BrakePedal, ImuSample, OdometryState
from nonplanar_safety.ebd import ElectronicBrakeforceDistribution, aero_force

CONFIG = Path(__file__).resolve().parents[2] / 'ros2_ws/src/nonplanar_safety/config/ebd.yaml'
G = 9.80665
STATUS = '/ego/ebd_node: allocation'
STEP = 0.02  # [s] sim-time step: IMU at 50 Hz, inside the shipped imu_timeout = 0.2 s
TAU = 0.12  # [s] brake actuator lag of the plant
GAIN = 0.9  # plant gives 90 % of the commanded force
SPEED = 15.0  # [m/s]
PEDAL = -1000.0  # [N]
CORRECTION = -3000.0  # [N]


class Plant:
    """Achieved tire force y [N]: lag of GAIN x the force the last command's torques make (sum T / r)."""

    def __init__(self, h):
        self.h, self.y = h, 0.0
        self.sent: dict[int, np.ndarray] = {}  # IMU stamp -> the accel published
        self.pedal, self.correction, self.odom = PEDAL, CORRECTION, True

    def __call__(self, t):
        h, node = self.h, self.h.node
        cmds = h.received['wheel_brake_command']
        if cmds:
            commanded = -cmds[-1].torque.sum() / node.cfg.ebd.rolling_radius
            self.y += -math.expm1(-STEP / TAU) * (GAIN * commanded - self.y)
        vehicle = node.cfg.vehicle
        accel = np.array([(self.y + aero_force(vehicle, SPEED)[0]) / vehicle.mass, 0.0, G])
        self.sent[t] = accel
        h.publish('imu', ImuSample(t, (0.0, 0.0, 0.0), tuple(accel)))
        h.publish('brake_pedal', BrakePedal(t, force=self.pedal))
        if self.odom:
            h.publish('odom', OdometryState(t, (0, 0, 0), (0, 0, 0, 1), (SPEED, 0, 0), (0, 0, 0)))
        if self.correction is not None:
            h.publish('brake_correction', BrakeCorrection(t, self.correction, self.pedal + self.correction, self.pedal))


@pytest.fixture
def harness():
    import rclpy

    context = rclpy.context.Context()
    rclpy.init(args=['--ros-args', '--params-file', str(CONFIG), '-p', 'use_sim_time:=true'], context=context)
    h = ebd_node_harness(context)
    h.plant = Plant(h)
    try:
        yield h
    finally:
        h.close()
        context.try_shutdown()


def _values(h):
    """The values of every allocation diagnostic received, oldest first."""
    out = []
    for report in h.received['diagnostics']:
        for st in report.statuses:
            if st.name == STATUS and st.values:
                out.append(dict(st.values))
    return out


@pytest.mark.slow
def test_the_feedback_removes_the_gain_error_and_replay_recomputes_the_torques(harness):
    """Open loop the plant brakes 10 % short (400 N of 4 kN); with the tracker (T_i 0.5 s) the measured force is
    within 1 % (40 N) of the plan after 3 s (the pole near -1.8/s: 400 N x exp(-1.8 x 2.5) = 4 N, with 10x margin
    for the sampling and the command's one-step delay). target_N is the force the allocator was given, B + c + u,
    and re-running the EBD core on the recorded values gives the published torques (1e-6 N m: same arithmetic)."""
    h = harness
    plan = PEDAL + CORRECTION
    h.advance(3.5, step=STEP, each_step=h.plant)
    assert abs(h.plant.y - plan) < 0.01 * abs(plan), h.plant.y
    values = _values(h)
    last = values[-1]
    assert last['tracking'] == 'active' and float(last['planned_N']) == plan
    u = float(last['tracking_feedback_N'])
    assert -0.3 * abs(CORRECTION) - 200.0 <= u < -100.0  # it brakes more, within its bound
    assert float(last['target_N']) == pytest.approx(plan + u, abs=1e-9)
    assert h.last_status(STATUS).level == 0, h.last_status(STATUS).message
    # replay: ElectronicBrakeforceDistribution.step over every recorded cycle, in order
    cfg = h.node.cfg
    ebd = ElectronicBrakeforceDistribution(cfg.vehicle, cfg.ebd)
    commands = {c.stamp_ns: c.torque for c in h.received['wheel_brake_command']}
    checked = 0
    for v in values:
        stamp = int(v['imu_stamp_ns'])
        static = v['source'] == 'static'  # the start-up watchdog cycle, before the first IMU sample
        if static:
            ebd.estimator.reset()
        out = ebd.step(
            stamp * 1e-9,
            np.array([0.0, 0.0, G]) if static else h.plant.sent[stamp],
            np.zeros(3),
            float(v['speed_mps']),
            float(v['target_N']),
            cfg.yaw_moment_target,
            lateral_speed=float(v['lateral_speed_mps']),
        )
        if stamp in commands and not static:
            np.testing.assert_allclose(out.allocation.torques, commands[stamp], atol=1e-6)
            checked += 1
    assert checked >= 100


def test_no_feedback_without_a_correction(harness):
    """The driver's brake alone (c = 0): the 10 % shortfall stays, the feedback is exactly 0 on every sample and
    target_N is B itself: no intervention."""
    h = harness
    h.plant.correction = 0.0
    h.advance(1.5, step=STEP, each_step=h.plant)
    values = [v for v in _values(h) if v['source'] == 'imu']
    assert len(values) >= 50
    assert all(float(v['tracking_feedback_N']) == 0.0 and v['tracking'] == 'off' for v in values)
    assert all(float(v['target_N']) == PEDAL for v in values)
    assert h.plant.y == pytest.approx(GAIN * PEDAL, rel=0.05)  # still short: 5 % covers the inertia term (3 %)


@pytest.mark.parametrize('lost', ['correction', 'odom'])
@pytest.mark.slow
def test_stale_correction_or_odometry_switches_the_feedback_off_and_resets_it(harness, lost):
    h = harness
    h.advance(1.5, step=STEP, each_step=h.plant)
    assert h.node.tracker.feedback < -100.0
    if lost == 'correction':
        h.plant.correction = None
    else:
        h.plant.odom = False
    h.advance(0.4, step=STEP, each_step=h.plant)  # beyond the 0.2 s timeouts
    last = _values(h)[-1]
    assert last['tracking'] == 'off' and float(last['tracking_feedback_N']) == 0.0
    assert h.node.tracker.feedback == 0.0
    status = h.last_status(STATUS)
    assert status.level == 1 and f'{lost}: stale' in status.message, status.message
    # back: the feedback starts again from 0, not from the integral it had: on its first active sample it is one
    # integration step, dt e / T_i (to round-off)
    h.plant.correction, h.plant.odom = CORRECTION, True
    for _ in range(round(0.5 / STEP)):
        h.advance(STEP, step=STEP, each_step=h.plant)
        if _values(h)[-1]['tracking'] == 'active':
            break
    track = h.node.last_tracking
    assert track.active and track.feedback == pytest.approx(STEP * track.error / 0.5, rel=1e-9, abs=1e-9)


def test_tracking_parameters_are_declared_with_their_ranges(harness):
    from rclpy.parameter import Parameter

    from nonplanar_safety.nodes.ebd_node import NODE_PARAMS
    from nonplanar_safety.tracking import TrackingParams

    node = harness.node
    specs = {s.name.removeprefix('tracking.'): (s.lo, s.hi) for s in NODE_PARAMS if s.name.startswith('tracking.')}
    assert {k: v for k, v in specs.items() if v != (None, None)} == TrackingParams.limits()
    assert node.get_parameter('tracking.integral_time').value == 0.5
    before = node.params.config
    result = node.set_parameters([Parameter('tracking.integral_time', value=0.01)])[0]
    assert not result.successful and 'integral_time' in result.reason
    assert node.params.config is before
    assert node.set_parameters([Parameter('tracking.enable', value=False)])[0].successful
    h = harness
    h.advance(0.3, step=STEP, each_step=h.plant)
    assert all(float(v['tracking_feedback_N']) == 0.0 for v in _values(h))


def test_wheel_inertia_beyond_half_the_vehicle_mass_is_refused(harness):
    """4 I_w / r^2 = 4 x 50 / 0.31^2 = 2.1 t for a 1500 kg car: refused naming wheel_inertia, configuration kept."""
    from rclpy.parameter import Parameter

    node = harness.node
    before = node.params.config
    result = node.set_parameters([Parameter('ebd.wheel_inertia', value=50.0)])[0]
    assert not result.successful and 'wheel_inertia' in result.reason, result.reason
    assert node.params.config is before
    assert node.set_parameters([Parameter('ebd.wheel_inertia', value=2.0)])[0].successful
