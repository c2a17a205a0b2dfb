"""Fault injection into sim_node's inputs (in-process, lockstep): NaN/Inf and absurd values in every float field of
steering, brake pedal and EBD brake command. Documented (module docstring): invalid messages are rejected by the
codecs, never reach the physics, and give a WARN diagnostic; the run continues. Absurd but valid values (a 1e12 N m
brake torque) must not make the physics diverge silently: the state stays finite, or the node reports ERROR and
stays alive.
"""

from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np
import pytest
from fault_util import HUGE, NON_FINITE, float_paths, poked
from rostest_util import spin_until

from nonplanar_msgs_py import TOPICS, BrakePedal, DiagnosticReport, OdometryState, SteeringCommand, WheelBrakeCommand

CONFIG = Path(__file__).resolve().parents[2] / 'ros2_ws/src/nonplanar_sim_bridge/config/sim_node.yaml'
INPUTS = '/ego/sim_node: inputs'


class Harness:
    def __init__(self, context):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        from nonplanar_sim_bridge.nodes.sim_node import SimNode

        self.node = SimNode(context=context, namespace='/ego')
        self.peer = rclpy.create_node('sim_fault_peer', namespace='/ego', context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.executor.add_node(self.peer)
        self.odom, self.diags = [], []
        for key, sink, codec in (('odom', self.odom, OdometryState), ('diagnostics', self.diags, DiagnosticReport)):
            spec = TOPICS[key]
            self.peer.create_subscription(
                spec.msg_type, spec.name, lambda m, s=sink, c=codec: s.append(c.from_msg(m)), spec.qos
            )
        clock = TOPICS['clock']  # lockstep starts once odom and /clock have a subscriber each
        self.peer.create_subscription(clock.msg_type, clock.name, lambda m: None, clock.qos)
        self.pubs = {
            k: self.peer.create_publisher(TOPICS[k].msg_type, TOPICS[k].name, TOPICS[k].qos)
            for k in ('steering', 'brake_pedal', 'wheel_brake_command')
        }
        assert spin_until(
            self.executor, lambda: all(p.get_subscription_count() > 0 for p in self.pubs.values()), 10.0
        ), 'sim_node did not match the test peer'
        assert spin_until(self.executor, lambda: self.odom, 10.0), 'no odometry at t = 0'

    def answer(self):
        """Answer the latest odometry as a driver would (straight, no brake); wait for the next period."""
        n, stamp = len(self.odom), self.odom[-1].stamp_ns
        self.pubs['brake_pedal'].publish(BrakePedal(stamp, force=0.0).to_msg())
        self.pubs['steering'].publish(SteeringCommand(stamp, 0.0).to_msg())
        return spin_until(self.executor, lambda: len(self.odom) > n, 5.0)

    def status(self, name):
        for report in reversed(self.diags):
            for st in report.statuses:
                if st.name == name:
                    return st
        return None


@pytest.fixture(scope='module')
def sim():
    import rclpy

    context = rclpy.context.Context()
    args = ['--ros-args', '--params-file', str(CONFIG)]
    for k, v in {'road': 'straight', 'initial_speed': 10.0, 'lockstep_timeout': 30.0}.items():
        args += ['-p', f'{k}:={v}']
    rclpy.init(args=args, context=context)
    h = Harness(context)
    try:
        assert h.answer()
        yield h
    finally:
        h.executor.shutdown()
        h.peer.destroy_node()
        h.node.destroy_node()
        context.try_shutdown()


_TEMPLATES = {
    'steering': SteeringCommand(1, 0.0).to_msg(),
    'brake_pedal': BrakePedal(1, force=-100.0, travel=0.1).to_msg(),
    'wheel_brake_command': WheelBrakeCommand(1, (10.0, 10.0, 5.0, 5.0)).to_msg(),
}
CASES = [(topic, p) for topic, msg in _TEMPLATES.items() for p in float_paths(msg)]


def _state_finite(h):
    o = h.odom[-1]
    return all(np.all(np.isfinite(a)) for a in (o.position, o.orientation, o.linear_velocity, o.angular_velocity))


@pytest.mark.parametrize(('topic', 'path'), CASES, ids=[f'{t}:{p}' for t, p in CASES])
def test_non_finite_input_field_is_rejected_and_the_run_continues(sim, topic, path):
    h = sim
    mon = h.node.inputs[topic]
    for value in NON_FINITE:
        msg = copy.deepcopy(_TEMPLATES[topic])
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(h.odom[-1].stamp_ns, 1_000_000_000)
        before = mon.rejected
        h.pubs[topic].publish(poked(msg, path, value))
        assert spin_until(h.executor, lambda before=before: mon.rejected > before, 5.0), 'not rejected'
        assert 'NaN' in mon.last_error or 'finite' in mon.last_error, mon.last_error
        assert h.answer(), 'the simulation stopped after an invalid input'
        st = h.status(INPUTS)
        assert st is not None and st.level >= 1 and st.message, st
        assert _state_finite(h)


@pytest.mark.parametrize(('topic', 'path'), CASES, ids=[f'{t}:{p}' for t, p in CASES])
def test_absurd_input_value_is_rejected_or_keeps_the_physics_finite(sim, topic, path):
    h = sim
    mon = h.node.inputs[topic]
    for value in (HUGE, -HUGE):
        msg = copy.deepcopy(_TEMPLATES[topic])
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(h.odom[-1].stamp_ns, 1_000_000_000)
        seen = mon.rejected + mon.received
        h.pubs[topic].publish(poked(msg, path, value))
        assert spin_until(h.executor, lambda seen=seen: mon.rejected + mon.received > seen, 5.0), 'not delivered'
        for _ in range(3):
            if h.node.status == 'diverged':
                break
            h.answer()
        if h.node.status == 'diverged':  # allowed only when reported: ERROR, node alive
            st = h.status('/ego/sim_node: simulator')
            assert st is not None and st.level == 2 and h.node.context.ok(), st
            pytest.fail(f'{topic}.{path} = {value:g} made the simulator diverge: {st.message}')
        assert _state_finite(h), (topic, path, value)
        assert math.isfinite(h.odom[-1].linear_velocity[0])
        if topic == 'wheel_brake_command' and value > 0:  # accepted (torques >= 0): it did reach the physics
            assert mon.last_error == '' and h.node.brake_source == 'ebd', (mon.last_error, h.node.brake_source)
