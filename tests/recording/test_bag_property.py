"""Property: any stream of valid contract messages round-trips through a bag unchanged (no DDS needed).

Payloads come from ``rclpy.serialization.serialize_message``, which may return a buffer longer than
the message with non-zeroed trailing bytes; rclpy and mcap_ros2 ignore them, so decoded values are
compared (the DDS tests compare exact raw bytes).
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.serialization import serialize_message
from recording_util import CODECS, codec_values

from nonplanar_msgs_py import TOPICS
from nonplanar_safety.recording.bag import BagWriter, bag_info, read_bag, recover_messages
from nonplanar_safety.recording.rosbag2_format import type_name_of

_keys = st.sampled_from(sorted(CODECS))
_streams = st.lists(_keys.flatmap(lambda k: st.tuples(st.just(k), codec_values(k))), min_size=0, max_size=25)


@settings(max_examples=25, deadline=None)
@given(stream=_streams, chunk_size=st.integers(64, 8192), zstd=st.booleans())
def test_random_streams_round_trip_through_a_bag(stream, chunk_size, zstd):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / 'p.mcap'
        with BagWriter(path, chunk_size=chunk_size, compression='zstd' if zstd else 'none') as w:
            for i, (key, value) in enumerate(stream):
                spec = TOPICS[key]
                w.add_topic(spec.name, type_name_of(spec.msg_type), [spec.qos])
                w.write(spec.name, bytes(serialize_message(value.to_msg())), log_time_ns=1000 + i)
        expected: dict[str, list] = {}
        for i, (key, value) in enumerate(stream):
            expected.setdefault(TOPICS[key].name, []).append((1000 + i, key, value))
        info = bag_info(path)
        assert {t: i.message_count for t, i in info.topics.items()} == {t: len(v) for t, v in expected.items()}
        got = read_bag(path)
        assert set(got) == set(expected)
        for topic, items in expected.items():
            assert [t for t, _ in got[topic]] == [t for t, _, _ in items]
            assert [CODECS[k].from_msg(m) for (_, m), (_, k, _) in zip(got[topic], items, strict=True)] == [
                v for _, _, v in items
            ]
        rec = recover_messages(path)  # the front-to-back reader sees the same messages in file order
        assert rec.finalized and rec.message_count == len(stream)
