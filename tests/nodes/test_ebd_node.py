"""ebd_node in-process on sim time: load transfer in the command, correction added, stale/invalid IMU."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from rclpy.parameter import Parameter
from rostest_util import ebd_node_harness
from sensor_msgs.msg import Imu

from nonplanar_msgs_py import BrakeCorrection, BrakePedal, ImuSample, OdometryState
from nonplanar_safety.vehicle import VehicleParams

CONFIG = Path(__file__).resolve().parents[2] / 'ros2_ws/src/nonplanar_safety/config/ebd.yaml'
G = 9.80665


@pytest.fixture
def harness():
    import rclpy

    context = rclpy.context.Context()
    rclpy.init(
        args=['--ros-args', '--params-file', str(CONFIG), '-p', 'use_sim_time:=true', '-p', 'tracking.enable:=false'],
        context=context,
    )
    h = ebd_node_harness(context)
    try:
        yield h
    finally:
        h.close()
        context.try_shutdown()


def _feeder(h, decel=0.0, pedal=0.0, correction=None, imu=True):
    def feed(t):
        if imu:
            h.publish('imu', ImuSample(t, (0.0, 0.0, 0.0), (-decel, 0.0, G)))
        h.publish('brake_pedal', BrakePedal(t, force=pedal))
        h.publish('odom', OdometryState(t, (0, 0, 0), (0, 0, 0, 1), (15.0, 0, 0), (0, 0, 0)))
        if correction is not None:
            h.publish('brake_correction', BrakeCorrection(t, correction, pedal + correction, pedal))

    return feed


def test_shipped_yaml_is_loaded(harness):
    node = harness.node
    assert node.get_parameter('ebd.rolling_radius').value == 0.31
    assert list(node.get_parameter('ebd.torque_limits').value) == [3000.0, 3000.0, 1500.0, 1500.0]
    assert node.get_parameter('imu_timeout').value == 0.2


def test_straight_braking_command_follows_the_load_transfer(harness):
    vp = VehicleParams()
    decel = 5.0
    force = -vp.mass * decel  # the driver asks for exactly the deceleration the IMU measures
    harness.advance(0.3, each_step=_feeder(harness, decel=decel, pedal=force, correction=0.0))
    cmd = harness.received['wheel_brake_command'][-1]
    # The total brake force equals the request (OSQP tolerance 1e-9, rounding of torques: 1 N).
    assert -harness.node.ebd.allocator.force_of_torques(cmd.torque) == pytest.approx(-force, abs=1.0)
    # Load moved forward by m a h / L; the front axle brakes more than the rear.
    est = harness.node.last_output.estimate
    shift = vp.mass * decel * vp.com_height / vp.wheelbase
    static_front = vp.mass * G * vp.l_rear / vp.wheelbase
    assert est.contact_loads[:2].sum() == pytest.approx(static_front + shift, rel=1e-6)
    assert cmd.torque[0] > cmd.torque[2] and cmd.torque[1] > cmd.torque[3]
    assert cmd.stamp_ns == harness.t_ns  # stamped with the IMU sample it answers
    status = harness.last_status('/ego/ebd_node: allocation')
    assert status.level == 0, status.message


def test_safety_correction_is_added_to_the_pedal(harness):
    harness.advance(0.2, each_step=_feeder(harness, pedal=-1000.0, correction=-2500.0))
    cmd = harness.received['wheel_brake_command'][-1]
    assert -harness.node.ebd.allocator.force_of_torques(cmd.torque) == pytest.approx(3500.0, abs=1.0)


def test_stale_imu_triggers_static_split_with_error_then_recovers(harness):
    harness.advance(0.2, each_step=_feeder(harness, decel=3.0, pedal=-4000.0, correction=0.0))
    harness.received['wheel_brake_command'].clear()
    timeout, period = harness.node.cfg.timeouts['imu'], harness.node.watchdog_period
    # stale after imu_timeout, a static-load command within one watchdog period (and a step), then one per period
    harness.advance(timeout + 5 * period, each_step=_feeder(harness, pedal=-4000.0, correction=0.0, imu=False))
    status = harness.last_status('/ego/ebd_node: allocation')
    assert status.level == 2 and 'imu: stale' in status.message and 'static-load split' in status.message
    cmds = harness.received['wheel_brake_command']
    assert len(cmds) >= 4  # the watchdog keeps commanding (never holds an old command)
    vp = VehicleParams()
    front_share = cmds[-1].torque[:2].sum() / cmds[-1].torque.sum()
    # Static loads: the front share of the adherence-proportional split is l_r / L (rear rule margin 5 %).
    assert front_share == pytest.approx(vp.l_rear / vp.wheelbase, abs=0.05)
    harness.advance(0.1, each_step=_feeder(harness, decel=3.0, pedal=-4000.0, correction=0.0))
    assert harness.last_status('/ego/ebd_node: allocation').level == 0


@pytest.mark.slow
def test_static_load_watchdog_checks_every_quarter_imu_timeout_and_follows_a_change(harness):
    """The watchdog's period is imu_timeout / 4, not the timeout itself: a timeout long enough for a jittery
    publisher does not make the static-load commands sparse, and a run-time change of imu_timeout moves it."""
    step, timeout = 0.01, 0.4
    assert harness.node.set_parameters([Parameter('imu_timeout', value=timeout)])[0].successful
    harness.advance(0.2, step=step, each_step=_feeder(harness, pedal=-4000.0, correction=0.0))
    last_imu_ns = harness.t_ns
    harness.received['wheel_brake_command'].clear()
    harness.advance(timeout + 5 * timeout / 4, step=step, each_step=_feeder(harness, pedal=-4000.0, imu=False))
    stamps = np.array([c.stamp_ns for c in harness.received['wheel_brake_command']]) * 1e-9
    assert len(stamps) >= 4, stamps
    # Stale strictly after the timeout, then one command per period; the clock moves in steps of 0.01 s, so each
    # firing is up to one step late: spacing timeout / 4 within a step, the first within a period and a step.
    assert np.allclose(np.diff(stamps), timeout / 4, atol=step + 1e-9), np.diff(stamps)
    assert stamps[0] - last_imu_ns * 1e-9 <= timeout + timeout / 4 + step + 1e-9


def test_nan_imu_is_rejected_with_error_and_the_node_keeps_running(harness):
    harness.advance(0.1, each_step=_feeder(harness, pedal=-1000.0, correction=0.0))
    bad = Imu()
    bad.header.frame_id = 'base_link'
    bad.header.stamp.sec = harness.t_ns // 10**9
    bad.linear_acceleration.z = math.nan
    harness.publish('imu', bad)
    harness.drain()
    status = harness.last_status('/ego/ebd_node: allocation')
    assert status.level == 2 and 'linear_acceleration' in status.message
    harness.advance(0.1, each_step=_feeder(harness, pedal=-1000.0, correction=0.0))
    assert harness.last_status('/ego/ebd_node: allocation').level == 0
    assert np.isfinite(harness.received['wheel_brake_command'][-1].torque).all()


def test_invalid_parameters_are_refused(harness):
    node = harness.node
    before = node.params.config
    for name, value in (('ebd.rolling_radius', -0.3), ('mu', 9.0), ('vehicle.mass', -1.0)):
        result = node.set_parameters([Parameter(name, value=value)])[0]
        assert not result.successful and result.reason, name
    assert node.params.config is before


def test_input_delays_take_the_pedal_and_the_correction_stamped_that_long_before_the_imu_sample(harness):
    """pedal_delay 10 ms, correction_delay 20 ms: the command for the IMU sample t brakes with B(t - 10 ms) +
    correction(t - 20 ms), whatever has arrived since; with no sample that old yet, without it (WARN)."""
    node = harness.node

    def pedal_at(t):
        return -1000.0 - 1e-5 * (t % 10**9)  # a distinct force for every stamp [N]

    def correction_at(t):
        return -2000.0 - 2e-5 * (t % 10**9)

    def feed(t):
        h = harness
        h.publish('brake_pedal', BrakePedal(t, force=pedal_at(t)))
        h.publish('brake_correction', BrakeCorrection(t, correction_at(t), 0.0, 0.0))
        h.publish('odom', OdometryState(t, (0, 0, 0), (0, 0, 0, 1), (15.0, 0, 0), (0, 0, 0)))
        h.publish('imu', ImuSample(t, (0.0, 0.0, 0.0), (0.0, 0.0, G)))

    harness.advance(0.05, each_step=feed)  # delays 0: the latest samples, those of t itself
    cmd = harness.received['wheel_brake_command'][-1]
    assert -node.ebd.allocator.force_of_torques(cmd.torque) == pytest.approx(
        -(pedal_at(cmd.stamp_ns) + correction_at(cmd.stamp_ns)), abs=1.0
    )
    results = node.set_parameters([Parameter('pedal_delay', value=0.01), Parameter('correction_delay', value=0.02)])
    assert all(res.successful for res in results)
    harness.advance(0.1, each_step=feed)
    for cmd in harness.received['wheel_brake_command'][-5:]:
        t = cmd.stamp_ns
        expected = -(pedal_at(t - 10_000_000) + correction_at(t - 20_000_000))
        force = -node.ebd.allocator.force_of_torques(cmd.torque)
        assert force == pytest.approx(expected, abs=1.0)  # a step off would be 100-200 N
    assert harness.last_status('/ego/ebd_node: allocation').level == 0
    # a pedal stream that starts late: nothing stamped 10 ms before the first sample -> B = 0, WARN, no crash
    assert node.inputs['pedal'].pick(harness.t_ns, 10_000_000, harness.t_ns - 10**9) == (
        None,
        f'brake_pedal: no valid message stamped at or before {(harness.t_ns - 10**9 - 10_000_000) * 1e-9:.3f} s yet',
    )
    result = node.set_parameters([Parameter('pedal_delay', value=-0.01)])[0]
    assert not result.successful  # out of the descriptor's range
