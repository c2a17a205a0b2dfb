"""In-process Recorder: contract streams recorded from live rclpy publishers, read back by three readers."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from recording_util import CODECS, sample
from rostest_util import spin_until

from nonplanar_msgs_py import TOPICS
from nonplanar_safety.recording.bag import bag_file, bag_info, read_bag, read_contract, read_raw
from nonplanar_safety.recording.recorder import Recorder

pytestmark = pytest.mark.ros

COUNTS = {
    'odom': 30,
    'imu': 30,
    'road_patch': 5,
    'brake_pedal': 10,
    'brake_correction': 10,
    'speed_profile': 10,
    'wheel_brake_command': 10,
    'diagnostics': 4,
    'clock': 30,
}
NS = '/ego'


def _full(name: str) -> str:
    return name if name.startswith('/') else f'{NS}/{name}'


@pytest.fixture
def recorded(ros_context, tmp_path):
    """Publish known streams (and one latched road/map before the recorder exists); record; close."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    rng = np.random.default_rng(3)
    sent = {k: [sample(k, i, rng) for i in range(n)] for k, n in COUNTS.items()}
    sent['road_map'] = [sample('road_map', 0, rng)]
    peer = rclpy.create_node('peer', namespace=NS, context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(peer)
    pubs = {k: peer.create_publisher(TOPICS[k].msg_type, TOPICS[k].name, TOPICS[k].qos) for k in sent}
    pubs['road_map'].publish(sent['road_map'][0].to_msg())  # latched: must reach the late recorder
    recorder = Recorder(tmp_path / 'bag', context=ros_context, namespace=NS, chunk_size=16 * 1024)
    executor.add_node(recorder.node)
    try:
        assert spin_until(executor, lambda: all(p.get_subscription_count() > 0 for p in pubs.values()), 10.0), (
            'recorder subscriptions did not match'
        )
        for i in range(max(COUNTS.values())):
            for k, values in sent.items():
                if k != 'road_map' and i < len(values):
                    pubs[k].publish(values[i].to_msg())
            executor.spin_once(timeout_sec=0)
        total = sum(len(v) for v in sent.values())
        assert spin_until(executor, lambda: recorder.received >= total, 10.0), (
            f'recorder took {recorder.received} of {total} messages'
        )
        offers = {k: [i.qos_profile for i in peer.get_publishers_info_by_topic(_full(TOPICS[k].name))] for k in sent}
        hashes = {k: str(peer.get_publishers_info_by_topic(_full(TOPICS[k].name))[0].topic_type_hash) for k in sent}
    finally:
        executor.remove_node(recorder.node)
        counts = recorder.close()
        executor.remove_node(peer)
        peer.destroy_node()
        executor.shutdown()
    assert not recorder.errors
    return tmp_path / 'bag', sent, counts, offers, hashes


def _by_topic(sent):
    return {_full(TOPICS[k].name): (k, values) for k, values in sent.items()}


def test_counts_topics_and_metadata(recorded):
    path, sent, counts, offers, hashes = recorded
    expected = {_full(TOPICS[k].name): len(v) for k, v in sent.items()}
    for name, n in expected.items():
        assert counts[name] == n, name
    # Every contract topic is declared, also those nothing was published on.
    assert set(counts) == {_full(s.name) for s in TOPICS.values()}
    info = bag_info(path)
    assert {t: i.message_count for t, i in info.topics.items()} == counts
    assert info.metadata['rosbag2'] == {'ROS_DISTRO': 'jazzy'}
    for k in sent:
        topic = info.topics[_full(TOPICS[k].name)]
        assert topic.type_hash == hashes[k], f'{k}: RIHS01 hash differs from the one rclpy reports'
        import yaml

        recorded_qos = yaml.safe_load(topic.offered_qos_profiles)
        assert len(recorded_qos) == len(offers[k]) == 1
        want_durability = 'transient_local' if k == 'road_map' else 'volatile'
        assert recorded_qos[0]['durability'] == want_durability and recorded_qos[0]['reliability'] == 'reliable'


def test_rclpy_deserialized_payloads_equal_what_was_published(recorded):
    path, sent, *_ = recorded
    msgs = read_bag(path)
    raw = read_raw(path)
    for name, (key, values) in _by_topic(sent).items():
        assert [CODECS[key].from_msg(m) for _, m in msgs[name]] == values, key
        log_times = [m.log_time_ns for m in raw[name]]
        assert log_times == sorted(log_times)
        if key not in ('speed_profile', 'clock'):  # header types: publish_time = header.stamp
            assert [m.publish_time_ns for m in raw[name]] == [v.stamp_ns for v in values]
        else:
            assert [m.publish_time_ns for m in raw[name]] == log_times


def test_read_contract_gives_codec_values_per_key(recorded):
    path, sent, *_ = recorded
    got = read_contract(path, {k: CODECS[k] for k in (*sent, 'steering')}, namespace=NS)
    assert got['steering'] == []  # declared by the recorder, nothing published
    for key, values in sent.items():
        assert [v for _, v in got[key]] == values, key
    assert read_contract(path, {'odom': CODECS['odom']}, namespace='/other') == {'odom': []}


def test_rosbags_reads_the_bag_folder_with_the_jazzy_typestore(recorded):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    path, sent, *_ = recorded
    got: dict[str, list] = {}
    with AnyReader([Path(path)], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        for conn, _, data in reader.messages():
            got.setdefault(conn.topic, []).append(reader.deserialize(data, conn.msgtype))
        counts = {c.topic: c.msgcount for c in reader.connections}
    for name, (key, values) in _by_topic(sent).items():
        assert counts[name] == len(values)
        assert [CODECS[key].from_msg(m) for m in got[name]] == values, key


def test_mcap_ros2_decoder_reads_the_file(recorded):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    path, sent, *_ = recorded
    got: dict[str, list] = {}
    with bag_file(path).open('rb') as f:
        for _, channel, _, decoded in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            got.setdefault(channel.topic, []).append(decoded)
    for name, (key, values) in _by_topic(sent).items():
        # mcap_ros2 parses our schema text itself and builds dynamic objects; the codecs read them.
        assert [CODECS[key].from_msg(m) for m in got[name]] == values, key
