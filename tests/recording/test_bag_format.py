"""BagWriter without DDS: rosbag2's MCAP layout, metadata.yaml, independent readers, bad input, truncation."""

from __future__ import annotations

import struct

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap.records import Chunk, Message
from mcap.stream_reader import StreamReader, breakup_chunk
from rclpy.serialization import serialize_message
from recording_util import sample

from nonplanar_msgs_py import LATCHED_QOS, STREAM_QOS, OdometryState
from nonplanar_safety.recording.bag import (
    BagError,
    BagWriter,
    bag_file,
    bag_info,
    read_bag,
    read_raw,
    recover_messages,
)
from nonplanar_safety.recording.rosbag2_format import (
    DELIMITER,
    DefinitionError,
    message_definition,
    qos_yaml,
    type_hash,
)

ODOM = 'nav_msgs/msg/Odometry'
RNG = np.random.default_rng(7)


def _odom_bytes(i: int, rng=RNG) -> bytes:
    # serialize_message may append non-zeroed bytes after the message (see the MCAP notes); the readers
    # used here only decode, and the bytes are compared with what was written, so that does not matter.
    return bytes(serialize_message(sample('odom', i, rng).to_msg()))


def _write(path, n=50, chunk_size=4096, compression='none'):
    with BagWriter(path, chunk_size=chunk_size, compression=compression) as w:
        w.add_topic('/ego/odom', ODOM, [STREAM_QOS])
        w.add_topic('/ego/road/map', 'sensor_msgs/msg/PointCloud2', [LATCHED_QOS])
        rng = np.random.default_rng(7)
        payloads = [_odom_bytes(i, rng) for i in range(n)]
        for i, data in enumerate(payloads):
            w.write('/ego/odom', data, log_time_ns=10_000 + 1000 * i, publish_time_ns=i)
    return payloads


# ----------------------------------------------------------------------------- definitions


def test_definition_is_rosbag2s_concatenation_with_every_dependency_once():
    text = message_definition(ODOM)
    parts = text.split('\n' + DELIMITER + '\n')
    headers = [p.split('\n', 1)[0] for p in parts[1:]]
    assert all(h.startswith('MSG: ') for h in headers)
    names = [h[len('MSG: ') :] for h in headers]
    assert len(names) == len(set(names)), 'a dependency is written twice'
    # Independent closure: the rosbags type store's own Jazzy definition of the same type.
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    ref, _ = store.generate_msgdef(ODOM, ros_version=2)
    ref_names = {line[len('MSG: ') :] for line in ref.splitlines() if line.startswith('MSG: ')}
    assert set(names) == ref_names
    assert 'builtin_interfaces/Time' in names and 'std_msgs/Header' in names
    assert parts[0].startswith('# This represents an estimate of a position and velocity in free space.')


def test_unknown_type_is_a_definition_error_naming_it():
    with pytest.raises(DefinitionError, match='nosuch_msgs/msg/Thing'):
        message_definition('nosuch_msgs/msg/Thing')
    with pytest.raises(DefinitionError, match='not a ROS message type name'):
        message_definition('Odometry')
    assert type_hash('nosuch_msgs/msg/Thing') is None


def test_type_hash_is_rihs01_of_the_installed_type():
    h = type_hash(ODOM)
    assert h.startswith('RIHS01_') and len(h) == len('RIHS01_') + 64


def test_qos_yaml_is_what_rosbags_parses_back():
    from rosbags.interfaces import QosDurability, QosHistory, QosReliability
    from rosbags.rosbag2.metadata import parse_qos

    parsed = parse_qos(qos_yaml([STREAM_QOS, LATCHED_QOS]))
    assert [q.durability for q in parsed] == [QosDurability.VOLATILE, QosDurability.TRANSIENT_LOCAL]
    assert all(q.reliability == QosReliability.RELIABLE and q.history == QosHistory.KEEP_LAST for q in parsed)
    assert [q.depth for q in parsed] == [STREAM_QOS.depth, LATCHED_QOS.depth]


# ----------------------------------------------------------------------------- layout


def test_file_has_rosbag2_profile_schemas_channels_metadata_chunks_and_indexes(tmp_path):
    payloads = _write(tmp_path / 'a.mcap', n=60, chunk_size=4096)
    with (tmp_path / 'a.mcap').open('rb') as f:
        reader = make_reader(f)
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    assert metadata == {'rosbag2': {'ROS_DISTRO': 'jazzy'}}
    channels = {c.topic: c for c in summary.channels.values()}
    assert set(channels) == {'/ego/odom', '/ego/road/map'}
    for c in channels.values():
        assert c.message_encoding == 'cdr'
        assert summary.schemas[c.schema_id].encoding == 'ros2msg'
        assert c.metadata['topic_type_hash'].startswith('RIHS01_')
    assert yaml.safe_load(channels['/ego/road/map'].metadata['offered_qos_profiles'])[0]['durability'] == (
        'transient_local'
    )
    assert summary.schemas[channels['/ego/odom'].schema_id].data.decode() == message_definition(ODOM)
    # 60 messages of ~700 B with 4 KiB chunks: several chunks, each with a message index for odom.
    assert summary.statistics.chunk_count == len(summary.chunk_indexes) > 5
    odom_id = channels['/ego/odom'].id
    assert all(odom_id in ci.message_index_offsets for ci in summary.chunk_indexes)
    assert summary.statistics.channel_message_counts[odom_id] == len(payloads)
    raw = read_raw(tmp_path / 'a.mcap')
    assert [m.data for m in raw['/ego/odom']] == payloads  # exact bytes
    assert [m.publish_time_ns for m in raw['/ego/odom']] == list(range(60))
    assert raw['/ego/road/map'] == []


def test_zstd_compresses_chunks_and_reads_back(tmp_path):
    payloads = _write(tmp_path / 'z', n=40, chunk_size=8192, compression='zstd')
    info = bag_info(tmp_path / 'z')
    assert info.compression == 'zstd'
    assert [m.data for m in read_raw(tmp_path / 'z')['/ego/odom']] == payloads


def test_bag_folder_metadata_yaml_opens_with_rosbags(tmp_path):
    from rosbags.rosbag2 import Reader

    payloads = _write(tmp_path / 'run', n=30)
    assert bag_file(tmp_path / 'run') == tmp_path / 'run' / 'run_0.mcap'
    meta = yaml.safe_load((tmp_path / 'run' / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['version'] == 9 and meta['storage_identifier'] == 'mcap' and meta['ros_distro'] == 'jazzy'
    with Reader(tmp_path / 'run') as r:
        assert r.message_count == 30
        assert r.duration == 1000 * 29 + 1  # rosbags: end - start + 1 [ns]
        assert r.start_time == 10_000
        counts = {c.topic: c.msgcount for c in r.connections}
        assert counts == {'/ego/odom': 30, '/ego/road/map': 0}
        latched = next(c for c in r.connections if c.topic == '/ego/road/map')
        assert latched.ext.offered_qos_profiles[0].durability.name == 'TRANSIENT_LOCAL'
        got = [bytes(raw) for c, _, raw in r.messages()]
    assert got == payloads


def test_read_bag_decodes_with_rclpy(tmp_path):
    _write(tmp_path / 'b.mcap', n=5)
    msgs = read_bag(tmp_path / 'b.mcap')
    rng = np.random.default_rng(7)
    expected = [sample('odom', i, rng) for i in range(5)]
    assert [OdometryState.from_msg(m) for _, m in msgs['/ego/odom']] == expected
    assert [t for t, _ in msgs['/ego/odom']] == [10_000 + 1000 * i for i in range(5)]


# ----------------------------------------------------------------------------- bad input


def test_bad_use_raises_bag_errors_that_name_the_problem(tmp_path):
    (tmp_path / 'full').mkdir()
    (tmp_path / 'full' / 'x').write_text('x')
    with pytest.raises(BagError, match='already exists and is not empty'):
        BagWriter(tmp_path / 'full')
    with pytest.raises(BagError, match='compression must be one of'):
        BagWriter(tmp_path / 'c.mcap', compression='lz5')
    with pytest.raises(BagError, match='chunk_size'):
        BagWriter(tmp_path / 'c.mcap', chunk_size=0)
    w = BagWriter(tmp_path / 'c.mcap')
    with pytest.raises(BagError, match='already exists'):
        BagWriter(tmp_path / 'c.mcap')
    with pytest.raises(BagError, match='not declared'):
        w.write('/nope', b'\x00\x01\x00\x00', 1)
    w.add_topic('/t', ODOM)
    with pytest.raises(BagError, match='already recorded as nav_msgs/msg/Odometry'):
        w.add_topic('/t', 'sensor_msgs/msg/Imu')
    with pytest.raises(BagError, match='log time must be >= 0'):
        w.write('/t', _odom_bytes(0), -5)
    with pytest.raises(DefinitionError, match='nosuch_msgs'):
        w.add_topic('/u', 'nosuch_msgs/msg/Thing')
    w.close()
    with pytest.raises(BagError, match='closed'):
        w.write('/t', _odom_bytes(0), 1)
    with pytest.raises(BagError, match='no bag at'):
        bag_info(tmp_path / 'missing.mcap')
    (tmp_path / 'junk.mcap').write_bytes(b'not an mcap file at all')
    with pytest.raises(BagError, match='junk.mcap'):
        bag_info(tmp_path / 'junk.mcap')


# ----------------------------------------------------------------------------- truncation


def _messages_per_chunk(path):
    """(chunk end offset, number of messages in the chunk) for every chunk, from the chunk index."""
    with path.open('rb') as f:
        summary = make_reader(f).get_summary()
        out = []
        for ci in summary.chunk_indexes:
            f.seek(ci.chunk_start_offset)
            chunk = next(StreamReader(f, skip_magic=True, emit_chunks=True).records)
            assert isinstance(chunk, Chunk)
            n = sum(isinstance(r, Message) for r in breakup_chunk(chunk, validate_crc=True))
            out.append((ci.chunk_start_offset + ci.chunk_length, n))
    return out


def test_truncated_file_recovers_exactly_the_messages_of_its_complete_chunks(tmp_path):
    full = tmp_path / 'full.mcap'
    payloads = _write(full, n=80, chunk_size=4096)
    chunks = _messages_per_chunk(full)
    assert sum(n for _, n in chunks) == 80 and len(chunks) > 8
    data = full.read_bytes()
    assert recover_messages(full).finalized
    cut_file = tmp_path / 'cut.mcap'
    for cut in np.linspace(40, len(data) - 1, 23).astype(int):
        cut_file.write_bytes(data[:cut])
        rec = recover_messages(cut_file)
        expected = sum(n for end, n in chunks if end <= cut)
        got = [m.data for m in rec.messages.get('/ego/odom', [])]
        assert got == payloads[:expected], f'cut at {cut}: {len(got)} recovered, {expected} in complete chunks'
        assert not rec.finalized and rec.error
        with pytest.raises(BagError, match='not finalized'):
            bag_info(cut_file)


def test_stamp_parser_reads_header_stamp_from_cdr():
    from nonplanar_safety.recording.recorder import _stamp_from_cdr

    msg = sample('odom', 0, RNG).to_msg()
    msg.header.stamp.sec, msg.header.stamp.nanosec = 12, 345
    assert _stamp_from_cdr(bytes(serialize_message(msg))) == 12_000_000_345
    assert _stamp_from_cdr(b'\x00\x01') is None
    assert _stamp_from_cdr(b'\x00\x01\x00\x00' + struct.pack('<iI', -1, 0)) is None
