"""Recorder options in-process: graph discovery with QoS adapted to the offers, listed names, sim time, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from recording_util import sample
from rostest_util import spin_until

from nonplanar_msgs_py import TOPICS, ClockTime, OdometryState
from nonplanar_safety.recording.bag import BagError, bag_info, read_bag, read_raw
from nonplanar_safety.recording.recorder import Recorder

pytestmark = pytest.mark.ros


def _qos(reliable=True, latched=False):
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=10,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


@pytest.fixture
def peer(ros_context):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    node = rclpy.create_node('peer', context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    yield node, executor
    executor.shutdown()
    node.destroy_node()


def test_discover_all_records_other_topics_with_qos_adapted_to_the_offers(ros_context, peer, tmp_path):
    from std_msgs.msg import String

    node, executor = peer
    latched = node.create_publisher(String, '/info', _qos(latched=True))
    latched.publish(String(data='published before the recorder existed'))
    chatter = node.create_publisher(String, '/chatter', _qos())
    noisy = node.create_publisher(String, '/noisy', _qos(reliable=False))
    rec = Recorder(tmp_path / 'all', context=ros_context, topics=[], discover_all=True, discovery_period_s=0.05)
    executor.add_node(rec.node)
    try:
        assert spin_until(executor, lambda: {'/info', '/chatter', '/noisy'} <= set(rec.topics), 10.0), rec.topics
        assert not any(name in rec.topics for name in ('/odom', '/clock')), 'topics=[] records no contract topic'
        assert rec.topics['/info'].qos.durability == DurabilityPolicy.TRANSIENT_LOCAL
        assert rec.topics['/chatter'].qos.reliability == ReliabilityPolicy.RELIABLE
        assert rec.topics['/chatter'].qos.durability == DurabilityPolicy.VOLATILE
        assert rec.topics['/noisy'].qos.reliability == ReliabilityPolicy.BEST_EFFORT
        assert spin_until(executor, lambda: chatter.get_subscription_count() > 0, 10.0)
        for i in range(5):
            chatter.publish(String(data=f'hello {i}'))
        assert spin_until(executor, lambda: rec.counts.get('/chatter', 0) == 5 and rec.counts.get('/info') == 1, 10.0)
        noisy.publish(String(data='maybe'))
    finally:
        executor.remove_node(rec.node)
        rec.close()
    msgs = read_bag(tmp_path / 'all')
    assert [m.data for _, m in msgs['/chatter']] == [f'hello {i}' for i in range(5)]
    assert [m.data for _, m in msgs['/info']] == ['published before the recorder existed']
    assert bag_info(tmp_path / 'all').topics['/info'].msg_type == 'std_msgs/msg/String'


def test_listed_name_outside_the_contract_gets_its_type_from_the_graph(ros_context, peer, tmp_path):
    from std_msgs.msg import String

    node, executor = peer
    rec = Recorder(tmp_path / 'x.mcap', context=ros_context, topics=['odom', '/extra'], discovery_period_s=0.05)
    executor.add_node(rec.node)
    try:
        assert set(rec.topics) == {'/odom'}  # /extra is typed once a publisher shows up in the graph
        pub = node.create_publisher(String, '/extra', _qos())
        assert spin_until(executor, lambda: '/extra' in rec.topics and pub.get_subscription_count() > 0, 10.0)
        pub.publish(String(data='x'))
        assert spin_until(executor, lambda: rec.counts.get('/extra') == 1, 10.0)
    finally:
        executor.remove_node(rec.node)
        counts = rec.close()
    assert counts == {'/odom': 0, '/extra': 1}


def test_log_time_is_the_node_clock_in_sim_time(ros_context, peer, tmp_path):
    import rclpy
    from rclpy.parameter import Parameter

    node, executor = peer
    clock_pub = node.create_publisher(TOPICS['clock'].msg_type, '/clock', TOPICS['clock'].qos)
    odom_pub = node.create_publisher(TOPICS['odom'].msg_type, 'odom', TOPICS['odom'].qos)
    rec_node = rclpy.create_node(
        'sim_recorder', context=ros_context, parameter_overrides=[Parameter('use_sim_time', value=True)]
    )
    rec = Recorder(tmp_path / 'sim.mcap', node=rec_node, topics=['odom'], writer_thread=False)
    executor.add_node(rec_node)
    odom = [sample('odom', i, np.random.default_rng(i)) for i in range(2)]
    try:
        assert spin_until(executor, lambda: clock_pub.get_subscription_count() > 0, 10.0)
        assert spin_until(executor, lambda: odom_pub.get_subscription_count() > 0, 10.0)
        for k, t_ns in enumerate((5_000_000_000, 7_250_000_000)):
            clock_pub.publish(ClockTime(t_ns).to_msg())
            assert spin_until(executor, lambda t_ns=t_ns: rec_node.get_clock().now().nanoseconds == t_ns, 10.0)
            odom_pub.publish(odom[k].to_msg())
            assert spin_until(executor, lambda k=k: rec.counts['/odom'] == k + 1, 10.0)
    finally:
        executor.remove_node(rec_node)
        rec.close()
        rec_node.destroy_node()  # a node passed in stays the caller's
    raw = read_raw(tmp_path / 'sim.mcap')['/odom']
    assert [m.log_time_ns for m in raw] == [5_000_000_000, 7_250_000_000]
    assert [m.publish_time_ns for m in raw] == [v.stamp_ns for v in odom]
    assert [OdometryState.from_msg(m) for _, m in read_bag(tmp_path / 'sim.mcap')['/odom']] == odom


def test_bad_arguments_are_refused_before_anything_is_created(ros_context, tmp_path):
    with pytest.raises(ValueError, match='depth must be >= 1'):
        Recorder(tmp_path / 'a.mcap', context=ros_context, depth=0)
    with pytest.raises(ValueError, match='discovery_period_s must be > 0'):
        Recorder(tmp_path / 'a.mcap', context=ros_context, discovery_period_s=0.0)
    (tmp_path / 'full').mkdir()
    (tmp_path / 'full' / 'f').write_text('x')
    with pytest.raises(BagError, match='not empty'):
        Recorder(tmp_path / 'full', context=ros_context)
    assert not (tmp_path / 'a.mcap').exists()
    with Recorder(tmp_path / 'ok.mcap', context=ros_context, topics=['imu']) as rec:
        assert set(rec.topics) == {'/imu'}
    assert bag_info(tmp_path / 'ok.mcap').topics['/imu'].message_count == 0
