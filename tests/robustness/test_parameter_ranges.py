"""Physical parameter ranges and refused combinations (issue 18, item 4), on in-process nodes on sim time.

Each run-time reproduction of the issue (a value a local process could set, accepted before, that then ended a
node or made its output useless) must now be refused with a reason naming the parameter, the node keeps its
previous configuration, and its next output is finite and bounded. A rebuild that fails after a value was
accepted (``on_change`` raising) must not escape the post-set callback: the node goes back to its previous
values and configuration and keeps working.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from rclpy.parameter import Parameter
from rostest_util import NodeHarness, ebd_node_harness, spin_until
from scipy.spatial.transform import Rotation

from nonplanar_msgs_py import (
    BrakeCorrection,
    BrakePedal,
    ClockTime,
    DiagnosticReport,
    ImuSample,
    OdometryState,
)

ROOT = Path(__file__).resolve().parents[2]
EBD_CONFIG = ROOT / 'ros2_ws/src/nonplanar_safety/config/ebd.yaml'
SAFETY_CONFIG = ROOT / 'ros2_ws/src/nonplanar_safety/config/safety_node.yaml'
G = 9.80665
#: Driver's brake force the EBD tests ask for [N]: well inside the default torque limits.
PEDAL = -3000.0
#: The EBD's total force matches the request to OSQP's tolerance; torques are rounded to 1 N on the way.
FORCE_TOL = 1.0


# ----------------------------------------------------------------------------- ebd_node


@pytest.fixture
def ebd():
    import rclpy

    context = rclpy.context.Context()
    rclpy.init(args=['--ros-args', '--params-file', str(EBD_CONFIG), '-p', 'use_sim_time:=true'], context=context)
    h = ebd_node_harness(context, namespace='/ranges')
    try:
        yield h
    finally:
        h.close()
        context.try_shutdown()


def _ebd_feed(h):
    def feed(t):
        h.publish('imu', ImuSample(t, (0.0, 0.0, 0.0), (0.0, 0.0, G)))
        h.publish('brake_pedal', BrakePedal(t, force=PEDAL))
        h.publish('odom', OdometryState(t, (0, 0, 0), (0, 0, 0, 1), (15.0, 0, 0), (0, 0, 0)))
        h.publish('brake_correction', BrakeCorrection(t, 0.0, PEDAL, PEDAL))

    return feed


def _assert_ebd_brakes_as_asked(h):
    """The next commands (0.05 s of sim time) carry the driver's brake: finite, within the actuator limits."""
    h.received['wheel_brake_command'].clear()
    h.advance(0.05, each_step=_ebd_feed(h))
    cmds = h.received['wheel_brake_command']
    assert cmds, 'no brake command after the refused update'
    torque = cmds[-1].torque
    cfg = h.node.cfg
    assert np.isfinite(torque).all()
    assert np.all(torque <= np.asarray(cfg.ebd.torque_limits) + 1e-6)
    assert -h.node.ebd.allocator.force_of_torques(torque) == pytest.approx(-PEDAL, abs=FORCE_TOL)


EBD_REPRODUCTIONS = [
    # (parameter, value): each accepted before and then harmful (issue 18, item 4)
    ('ebd.osqp_max_iter', 2**62),  # TypeError in the post-set callback: ebd_node exited
    ('yaw_moment_target', math.inf),  # no brake command at all, the driver's brake included
    ('yaw_moment_target', 1e7),  # finite, but far more than any brakes can make
    ('vehicle.mass', 1e300),  # a correction of -3.3e299 N
    ('ebd.rolling_radius', 1e300),  # torques thrown to 0 or the 3000 N m limit
    ('vehicle.lift_coefficient', -1e308),
]


def _assert_refused(node, name, value):
    """Setting ``name`` to ``value`` is refused with a reason naming it; value and configuration stay."""
    before_value, before_config = node.get_parameter(name).value, node.params.config
    result = node.set_parameters([Parameter(name, value=value)])[0]
    assert not result.successful, (name, value)
    assert name.rpartition('.')[2] in result.reason, result.reason
    assert node.get_parameter(name).value == before_value
    assert node.params.config is before_config


@pytest.mark.parametrize(('name', 'value'), EBD_REPRODUCTIONS, ids=[f'{n}={v:g}' for n, v in EBD_REPRODUCTIONS])
def test_ebd_node_refuses_the_issue_values_and_keeps_braking(ebd, name, value):
    node = ebd.node
    ebd.advance(0.05, each_step=_ebd_feed(ebd))
    _assert_refused(node, name, value)
    _assert_ebd_brakes_as_asked(ebd)


def test_ebd_yaw_moment_target_within_what_the_brakes_can_make_is_accepted(ebd):
    """The bound is mu m g max(half track) (11.8 kN m for the default car): a tenth of it is a valid target."""
    node = ebd.node
    vp = node.cfg.vehicle
    target = 0.1 * vp.mu * vp.mass * G * max(vp.half_track_front, vp.half_track_rear)
    assert node.set_parameters([Parameter('yaw_moment_target', value=target)])[0].successful
    ebd.advance(0.05, each_step=_ebd_feed(ebd))
    assert np.isfinite(ebd.received['wheel_brake_command'][-1].torque).all()


def test_ebd_rebuild_failing_after_acceptance_restores_the_previous_configuration(ebd, monkeypatch):
    """The update passes validation but building the EBD raises (as OSQP did for 2**62 iterations): no exception
    out of set_parameters, the parameter reads its previous value again, the configuration is the previous one
    and the node keeps braking."""
    from nonplanar_safety.nodes import ebd_node

    real = ebd_node.TrackedBrakeControl

    def fragile(vehicle, params, tracking):
        if params.osqp_max_iter == 777:
            raise TypeError('osqp: max_iter does not fit a C int (simulated)')
        return real(vehicle, params, tracking)

    monkeypatch.setattr(ebd_node, 'TrackedBrakeControl', fragile)
    node = ebd.node
    ebd.advance(0.05, each_step=_ebd_feed(ebd))
    before_value, before_config = node.get_parameter('ebd.osqp_max_iter').value, node.params.config
    node.set_parameters([Parameter('ebd.osqp_max_iter', value=777)])
    assert node.get_parameter('ebd.osqp_max_iter').value == before_value
    assert node.params.config is before_config
    assert node.cfg is before_config and node.ebd.params.osqp_max_iter == before_value
    _assert_ebd_brakes_as_asked(ebd)
    # and a valid update afterwards is applied as usual
    assert node.set_parameters([Parameter('ebd.osqp_max_iter', value=5000)])[0].successful
    assert node.ebd.params.osqp_max_iter == 5000


@pytest.mark.parametrize(
    ('changes', 'named'),
    [
        ({'pedal_delay': 0.6}, 'pedal_delay'),  # >= pedal_timeout 0.5 s: the pedal would always be stale
        ({'correction_delay': 0.2}, 'correction_delay'),  # = correction_timeout
    ],
)
def test_ebd_delay_not_shorter_than_its_timeout_is_refused(ebd, changes, named):
    result = ebd.node.set_parameters_atomically([Parameter(k, value=v) for k, v in changes.items()])
    assert not result.successful and named in result.reason, result.reason


# ----------------------------------------------------------------------------- safety_node


class SafetyHarness(NodeHarness):
    """safety_node (configured, active) with a peer playing odometry at 20 m/s, IMU, pedal, patch and /clock."""

    def __init__(self, context):
        from nonplanar_safety.nodes.road_map_node import patch_to_codec
        from nonplanar_safety.nodes.safety_node import SafetyNode
        from nonplanar_safety.road import load_road, sample_patch

        node = SafetyNode(context=context, namespace='/ranges')
        node.trigger_configure()
        node.trigger_activate()
        super().__init__(
            context,
            node,
            outputs={'brake_correction': BrakeCorrection, 'diagnostics': DiagnosticReport},
            inputs=('odom', 'imu', 'brake_pedal', 'road_patch', 'clock'),
            namespace='/ranges',
        )
        self.road = load_road('uturn')
        self.patch_msg = patch_to_codec(sample_patch(self.road, 0.0, 160.0, ds=1.0, half_width=3.0, dy=1.0), 0, 'map')
        self.patch_msg = self.patch_msg.to_msg()
        self.steps = 0
        self.publish('clock', ClockTime(self.t_ns))
        self.feed(self.t_ns)
        assert spin_until(self.executor, lambda: self.node.inputs['patch'].received > 0, 10.0), 'no patch'

    def feed(self, t, s=20.0, v=20.0):
        if self.steps % 20 == 0:
            self.patch_msg.header.stamp.sec, self.patch_msg.header.stamp.nanosec = divmod(t, 1_000_000_000)
            self.publish('road_patch', self.patch_msg)
        self.steps += 1
        g = self.road.geometry(np.array([s]), np.array([0.0]))
        R = g.body_frame(np.array([0.0]))[0]
        self.publish(
            'odom',
            OdometryState(t, g.p.x[0] + 0.55 * g.normal[0], Rotation.from_matrix(R).as_quat(), (v, 0, 0), (0, 0, 0)),
        )
        self.publish('imu', ImuSample(t, (0.0, 0.0, 0.0), (0.0, 0.0, 9.81)))
        self.publish('brake_pedal', BrakePedal(t, force=0.0))

    def run(self, seconds):
        self.advance(seconds, 0.01, each_step=self.feed)


@pytest.fixture
def safety():
    import rclpy

    context = rclpy.context.Context()
    args = ['--ros-args', '--params-file', str(SAFETY_CONFIG), '-p', 'use_sim_time:=true', '-p', 'sample_window:=0.0']
    rclpy.init(args=args, context=context)
    h = SafetyHarness(context)
    try:
        yield h
    finally:
        h.close()
        context.try_shutdown()


def _assert_safety_plans(h):
    """The next cycles (0.2 s of sim time) plan: a finite correction no stronger than the friction allows, from
    a plan the solver finished (not the time-limit / failure fallback)."""
    h.received['brake_correction'].clear()
    h.run(0.2)
    corrections = h.received['brake_correction']
    assert corrections, 'no correction after the refused update'
    vp = h.node.cfg.vehicle
    last = corrections[-1]
    assert math.isfinite(last.f1_minus_b) and abs(last.f1_minus_b) <= vp.mu * vp.mass * G * 1.5
    planner = h.last_status('/ranges/safety_node: planner')
    status = dict(planner.values).get('status')
    assert status in ('optimal', 'soft_fallback'), (status, planner.message)


SAFETY_REPRODUCTIONS = [
    ('vehicle.lift_coefficient', -1e308),  # safety_node exited at its next cycle
    ('vehicle.lift_coefficient', -5.0),  # finite: 1.1e5 N of lift at 150 m/s, 7.6 x the weight
    ('solver_time_limit', 1e-4),  # inside its old range: a permanent maximum-braking fallback
    ('solver_time_limit', 0.01),  # above the 5 ms floor, below 5 ms + 0.1 ms x 100 stages
    ('vehicle.mass', 1e300),
    ('stages', 1000),  # needs 0.105 s of solver time, the limit is 0.05 s
    ('rate_hz', 100.0),  # period 0.01 s, shorter than the 0.05 s time limit
    ('patch_delay', 1.0),  # >= patch_timeout: the patch would always be stale
]


@pytest.mark.parametrize(('name', 'value'), SAFETY_REPRODUCTIONS, ids=[f'{n}={v:g}' for n, v in SAFETY_REPRODUCTIONS])
def test_safety_node_refuses_the_issue_values_and_keeps_planning(safety, name, value):
    node = safety.node
    safety.run(0.1)
    _assert_refused(node, name, value)
    _assert_safety_plans(safety)


def test_safety_combination_that_fits_is_accepted(safety):
    """200 stages need 5 ms + 20 ms of solver time: a 0.04 s limit at 20 Hz (period 0.05 s) fits."""
    node = safety.node
    result = node.set_parameters_atomically(
        [Parameter('stages', value=200), Parameter('solver_time_limit', value=0.04)]
    )
    assert result.successful, result.reason
    _assert_safety_plans(safety)


# ----------------------------------------------------------------------------- ParameterSet on a bare node


def test_post_set_callback_never_raises_and_restores_the_previous_values(ros_context):
    """on_change raising for an accepted value: set_parameters returns (no exception into rclpy), the value and
    the configuration are the previous ones, on_change ran again with the previous configuration, and the
    failure is logged."""
    import rclpy

    from nonplanar_safety.nodes.parameters import ParameterSet, ParamSpec

    applied = []

    def on_change(cfg):
        if cfg['gain'] == 13.0:
            raise RuntimeError('cannot apply 13')
        applied.append(cfg['gain'])

    node = rclpy.create_node('param_guard', context=ros_context)
    try:
        params = ParameterSet(node, (ParamSpec('gain', 1.0, 'a gain [1]', 0.0, 100.0),), dict, on_change)
        before = params.config
        node.set_parameters([Parameter('gain', value=13.0)])
        assert node.get_parameter('gain').value == 1.0
        assert params.config is before and params.values == {'gain': 1.0}
        assert applied == [1.0]  # the previous configuration re-applied
        assert node.set_parameters([Parameter('gain', value=2.0)])[0].successful
        assert node.get_parameter('gain').value == 2.0 and applied == [1.0, 2.0]
    finally:
        node.destroy_node()


def test_build_raising_an_unexpected_exception_is_a_refusal(ros_context):
    import rclpy

    from nonplanar_safety.nodes.parameters import ParameterSet, ParamSpec

    def build(values):
        if values['gain'] == 7.0:
            raise ZeroDivisionError('division by zero in the model')
        return dict(values)

    node = rclpy.create_node('param_build', context=ros_context)
    try:
        params = ParameterSet(node, (ParamSpec('gain', 1.0, 'a gain [1]', 0.0, 100.0),), build)
        result = node.set_parameters([Parameter('gain', value=7.0)])[0]
        assert not result.successful and 'ZeroDivisionError' in result.reason
        assert params.values == {'gain': 1.0}
    finally:
        node.destroy_node()
