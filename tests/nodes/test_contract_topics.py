"""LeanEventsMixin and the contract helpers: names and QoS, one event handler at most, the QoS warning."""

from __future__ import annotations

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rostest_util import spin_until

from nonplanar_msgs_py import TOPICS
from nonplanar_safety.nodes.endpoints import LeanEventsMixin, contract_publisher, contract_subscription


class _Probe(LeanEventsMixin, Node):
    pass


class _Logger:
    def __init__(self):
        self.warnings: list[str] = []

    def warn(self, msg, **_):
        self.warnings.append(msg)

    warning = warn


def test_contract_topics_connect_and_incompatible_qos_is_reported():
    context = rclpy.context.Context()
    rclpy.init(context=context)
    executor = SingleThreadedExecutor(context=context)
    node = _Probe(
        'contract_probe',
        namespace='/ego',
        context=context,
        parameter_overrides=[Parameter('use_sim_time', value=True)],
    )
    peer = rclpy.create_node('contract_peer', namespace='/ego', context=context)
    logger = _Logger()
    node.get_logger = lambda: logger
    try:
        for n in (node, peer):
            executor.add_node(n)
        got = []
        sub = contract_subscription(node, 'steering', got.append)
        assert sub.topic_name == '/ego/driver/steering'
        assert sub.qos_profile.reliability == TOPICS['steering'].qos.reliability
        # rclpy's own entities too (/clock of the time source, /parameter_events): no polled handler but the
        # subscriptions' incompatible-QoS one
        assert any(s.topic_name == '/clock' for s in node.subscriptions)
        assert all(len(s.event_handlers) == 1 for s in node.subscriptions)
        assert all(len(p.event_handlers) == 0 for p in node.publishers)
        pub = contract_publisher(peer, 'steering')
        assert spin_until(executor, lambda: pub.get_subscription_count() == 1, 10.0)
        pub.publish(TOPICS['steering'].msg_type(name=['steering'], position=[0.1]))
        assert spin_until(executor, lambda: len(got) == 1, 10.0)
        assert not logger.warnings

        # A best-effort publisher cannot serve the contract's reliable subscription: the node says so.
        best_effort = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
        peer.create_publisher(TOPICS['steering'].msg_type, TOPICS['steering'].name, best_effort)
        assert spin_until(executor, lambda: logger.warnings, 10.0)
        assert "incompatible QoS on '/ego/driver/steering' (policy RELIABILITY" in logger.warnings[0]
    finally:
        executor.shutdown()
        node.destroy_node()
        peer.destroy_node()
        context.try_shutdown()


def test_lifecycle_publishers_get_the_lean_events_too():
    from rclpy.lifecycle import LifecycleNode

    class _LifecycleProbe(LeanEventsMixin, LifecycleNode):
        pass

    context = rclpy.context.Context()
    rclpy.init(context=context)
    node = _LifecycleProbe('lifecycle_probe', namespace='/ego', context=context)
    try:
        pub = contract_publisher(node, 'brake_correction', lifecycle=True)
        assert pub.topic_name == '/ego/safety/brake_correction'
        assert type(pub).__name__ == 'LifecyclePublisher'
        assert len(pub.event_handlers) == 0
    finally:
        node.destroy_node()
        context.try_shutdown()
