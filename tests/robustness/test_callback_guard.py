"""Containment by construction (nodes/guard.py): every callback of every node of the graph is guarded, and an
exception of any kind raised inside any of them is contained, reported and answered with the node's safe output.

For each node (in-process, its shipped parameter file, a test peer publishing every input topic), the test replaces
the body of each subscription and timer callback in turn by one that raises, then makes the callback run the way it
runs in operation (the peer publishes a message on that topic; the clock advances so that the timer fires), through
the executor: ``spin_once`` re-raises any callback exception, so the node staying up is asserted by the spinning
itself. After each injected fault: the fault was counted for that callback, an ERROR diagnostic names the callback
and the exception type, and the safety-relevant nodes published their safe output (safety_node: a zero
correction, the driver keeps authority; ebd_node: the driver's brake alone over the static loads). The body is then
restored and the node must work normally again.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from rostest_util import NodeHarness, spin_until

from nonplanar_msgs_py import TOPICS, BrakeCorrection, BrakePedal, CodecError, DiagnosticReport, WheelBrakeCommand

ROOT = Path(__file__).resolve().parents[2]
SAFETY_CONFIG = ROOT / 'ros2_ws/src/nonplanar_safety/config'
SIM_CONFIG = ROOT / 'ros2_ws/src/nonplanar_sim_bridge/config'
PEDAL = -1500.0  # [N] the driver's brake the peer publishes; what the safe outputs must keep passing on


class InjectedFault(Exception):
    """A project-unknown exception type: the guard must not depend on knowing what can be raised."""


def _unicode_error():
    return UnicodeDecodeError('utf-8', b'\xff', 0, 1, 'invalid start byte')


#: One of every kind a callback body can raise (what the codecs, numpy, scipy, the solvers, the OS and plain bugs
#: raise), each a factory so that every injection raises a fresh instance.
EXCEPTION_KINDS = {
    'ValueError': lambda: ValueError('injected'),
    'CodecError': lambda: CodecError('injected'),
    'TypeError': lambda: TypeError('injected'),
    'KeyError': lambda: KeyError('injected'),
    'IndexError': lambda: IndexError('injected'),
    'AttributeError': lambda: AttributeError('injected'),
    'ZeroDivisionError': lambda: ZeroDivisionError('injected'),
    'OverflowError': lambda: OverflowError('injected'),
    'FloatingPointError': lambda: FloatingPointError('injected'),
    'MemoryError': lambda: MemoryError('injected'),
    'RecursionError': lambda: RecursionError('injected'),
    'RuntimeError': lambda: RuntimeError('injected'),
    'LinAlgError': lambda: np.linalg.LinAlgError('injected'),
    'OSError': lambda: OSError(28, 'No space left on device'),
    'UnicodeDecodeError': _unicode_error,
    'AssertionError': lambda: AssertionError('injected'),
    'NotImplementedError': lambda: NotImplementedError('injected'),
    'StopIteration': lambda: StopIteration('injected'),
    'InjectedFault': lambda: InjectedFault('injected'),
}


@dataclass(frozen=True)
class NodeUnderTest:
    name: str
    factory: str  #: 'module:Class'
    config: Path
    args: tuple[str, ...] = ()
    managed: bool = False
    outputs: tuple[str, ...] = ('diagnostics',)
    status: str = ''  #: the diagnostic status that reports a fault (the node's fully qualified name: component)


NODES = (
    NodeUnderTest(
        'safety_node',
        'nonplanar_safety.nodes.safety_node:SafetyNode',
        SAFETY_CONFIG / 'safety_node.yaml',
        ('use_sim_time:=true', 'rate_hz:=20.0', 'sample_window:=0.0', 'heartbeat_period:=0.1'),
        managed=True,
        outputs=('diagnostics', 'brake_correction'),
        status='/ego/safety_node: planner',
    ),
    NodeUnderTest(
        'ebd_node',
        'nonplanar_safety.nodes.ebd_node:EbdNode',
        SAFETY_CONFIG / 'ebd.yaml',
        ('use_sim_time:=true',),
        outputs=('diagnostics', 'wheel_brake_command'),
        status='/ego/ebd_node: allocation',
    ),
    NodeUnderTest(
        'road_map_node',
        'nonplanar_safety.nodes.road_map_node:RoadMapNode',
        SAFETY_CONFIG / 'road_map_node.yaml',
        ('use_sim_time:=true', 'road:=straight', 'sample_window:=0.0'),
        status='/ego/road_map_node: patch',
    ),
    NodeUnderTest(
        'driver_node',
        'nonplanar_sim_bridge.nodes.driver_node:DriverNode',
        SIM_CONFIG / 'driver_node.yaml',
        ('use_sim_time:=true', 'road:=straight'),
        status='/ego/driver_node: fault',
    ),
    NodeUnderTest(
        'sim_node',
        'nonplanar_sim_bridge.nodes.sim_node:SimNode',
        SIM_CONFIG / 'sim_node.yaml',
        ('road:=straight', 'lockstep_timeout:=30.0'),
        status='/ego/sim_node: fault',
    ),
)

CODECS = {
    'diagnostics': DiagnosticReport,
    'brake_correction': BrakeCorrection,
    'wheel_brake_command': WheelBrakeCommand,
}


def _create(spec: NodeUnderTest, context):
    import importlib

    module, cls = spec.factory.split(':')
    node = getattr(importlib.import_module(module), cls)(context=context, namespace='/ego')
    if spec.managed:
        node.trigger_configure()
        node.trigger_activate()
    return node


@pytest.fixture(scope='module', params=NODES, ids=lambda s: s.name)
def harness(request):
    import rclpy

    spec: NodeUnderTest = request.param
    args = ['--ros-args', '--params-file', str(spec.config)]
    for a in spec.args:
        args += ['-p', a]
    context = rclpy.context.Context()
    rclpy.init(args=args, context=context)
    h = None
    try:
        node = _create(spec, context)
        h = NodeHarness(context, node, outputs={k: CODECS[k] for k in spec.outputs})
        h.spec = spec
        h.advance = functools.partial(h.advance, step=0.01, each_step=lambda t: _feed_pedal(h, t))
        h.advance(0.1)
        yield h
    finally:
        if h is not None:
            h.close()
        context.try_shutdown()


def _feed_pedal(h, t_ns):
    if 'brake_pedal' in h.pubs:
        h.pubs['brake_pedal'].publish(BrakePedal(t_ns, force=PEDAL).to_msg())


def _resolved(name: str) -> str:
    return name if name.startswith('/') else f'/ego/{name}'


def _guarded_entities(node):
    from nonplanar_safety.nodes.guard import GuardedCallback

    entities = [*node.subscriptions, *node.timers, *node.services]
    return entities, [e for e in entities if not isinstance(e.callback, GuardedCallback)]


def test_every_callback_of_every_node_is_guarded(harness):
    """By construction: rclpy's own callbacks too (parameter services, the /clock subscription of sim time)."""
    entities, unguarded = _guarded_entities(harness.node)
    assert len(entities) >= 6, [type(e).__name__ for e in entities]  # at least the six parameter services
    assert not unguarded, [getattr(e, 'topic_name', getattr(e, 'srv_name', e)) for e in unguarded]


def _triggers(h):
    """(callback name, entity, trigger) for each subscription of an input topic and each timer of the node."""
    by_topic = {_resolved(TOPICS[k].name): k for k in h.pubs}
    out = []
    for sub in h.node.subscriptions:
        key = by_topic.get(sub.topic_name)
        if key is None or key == 'clock':  # /clock: rclpy's time source, what the harness drives time with
            continue

        def publish(key=key):
            h.pubs[key].publish(TOPICS[key].msg_type())

        out.append((sub.callback.name, sub, publish))
    for timer in h.node.timers:
        if timer.clock.clock_type.name == 'ROS_TIME' and h.node.get_clock().ros_time_is_active:

            def tick(period=timer.timer_period_ns):
                h.advance(2 * period * 1e-9)

        else:  # wall-clock timers (the simulator's loop, the safety node's heartbeat): they fire by themselves

            def tick():
                h.drain(5)

        out.append((timer.callback.name, timer, tick))
    return out


def _fault_reported(h, where, kind) -> bool:
    for report in h.received['diagnostics']:
        for st in report.statuses:
            values = dict(st.values)
            if (
                st.name == h.spec.status
                and st.level == 2
                and values.get('fault_callback') == where
                and values.get('fault_type') == kind
            ):
                return True
    return False


@pytest.mark.slow  # 5-9 s per node
def test_an_exception_of_every_kind_in_every_callback_is_contained(harness):
    h = harness
    triggers = _triggers(h)
    # every node has at least one input and one timer (the planner's cycle, the EBD's watchdog, the road-map
    # patch timer, the simulator's loop), except the driver, which answers odometry only
    assert len(triggers) >= (1 if h.spec.name == 'driver_node' else 2), [t[0] for t in triggers]
    for where, entity, trigger in triggers:
        inner = entity.callback.inner
        try:
            for kind, make in EXCEPTION_KINDS.items():

                def raiser(*args, make=make):
                    raise make()

                entity.callback.inner = raiser
                h.received['diagnostics'].clear()
                before = h.node.callback_faults[where]
                ran = spin_until(
                    h.executor,
                    lambda b=before, t=trigger, w=where: (t() or True) and h.node.callback_faults[w] > b,
                    10.0,
                )
                assert ran, f'{h.spec.name}: {where} did not run with {kind} injected'
                assert spin_until(h.executor, lambda k=kind, w=where: _fault_reported(h, w, k), 5.0), (
                    f'{h.spec.name}: no ERROR diagnostic for {kind} in {where}'
                )
                _assert_safe_output(h, kind, where)
        finally:
            entity.callback.inner = inner
    # restored: the node works normally again (no fault counted over another second of operation)
    counts = dict(h.node.callback_faults)
    h.advance(0.3)
    assert dict(h.node.callback_faults) == counts


def _assert_safe_output(h, kind, where):
    node = h.node
    if h.spec.name == 'safety_node':
        # the fault's zero correction: F1 target = B, the driver's brake unchanged
        corr = h.received['brake_correction']
        assert spin_until(h.executor, lambda: corr and corr[-1].f1_minus_b == 0.0, 5.0), (kind, where)
        assert corr[-1].f1_target == corr[-1].b_nominal
    elif h.spec.name == 'ebd_node':
        cmds = h.received['wheel_brake_command']
        expected = node.ebd.driver_only_torques(PEDAL if node.inputs['pedal'].value is not None else 0.0)
        assert spin_until(h.executor, lambda: cmds and np.allclose(cmds[-1].torque, expected, atol=1e-9), 5.0), (
            kind,
            where,
            cmds[-1].torque if cmds else None,
            expected,
        )
        # the driver's brake reaches the wheels: torque sum / rolling radius = |B| within the codec's float
        # round-trip (float64 end to end: 1e-6 N)
        assert -node.ebd.allocator.force_of_torques(cmds[-1].torque) == pytest.approx(-PEDAL, abs=1e-6)


def test_a_service_callback_fault_returns_the_response(harness):
    """A service's callback that raises still answers (the response as it was), so a client is not left waiting."""
    service = next(s for s in harness.node.services if s.srv_name.endswith('/get_parameters'))
    inner = service.callback.inner
    try:
        service.callback.inner = lambda request, response: (_ for _ in ()).throw(MemoryError('injected'))
        request, response = service.srv_type.Request(), service.srv_type.Response()
        assert service.callback(request, response) is response
    finally:
        service.callback.inner = inner
    assert harness.node.callback_faults[service.callback.name] >= 1
