"""The recorder never loses silently: every message it subscribed to is in the bag or counted as lost.

In-process: DDS drops (a reader history too shallow for what arrives between two takes), a full writer
queue, a full disk (ENOSPC injected into the bag file object), and ``main()`` exiting non-zero without a
traceback when the disk fills. Every test checks exact accounting: published = in the bag + reported lost.
"""

from __future__ import annotations

import errno
import io
import json
import os
import pathlib
import re
import signal
import threading
import time

import numpy as np
import pytest
import yaml
from hypothesis import given
from hypothesis import strategies as st
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from recording_util import sample
from rostest_util import spin_until

from nonplanar_msgs_py import TOPICS, OdometryState
from nonplanar_safety.recording.bag import BagError, bag_info, read_bag, recover_messages
from nonplanar_safety.recording.recorder import (
    EXIT_WRITE_FAILED,
    LOSS_METADATA,
    Recorder,
    SequenceTracker,
    main,
)

#: Writer QoS of the test publishers: keeps every sample of a burst, so that what is lost is lost in the recorder.
DEEP_WRITER = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)


# ----------------------------------------------------------------------------- sequence numbers (no ROS)


def _publish_all(executor, rec, pub, values):
    """Publish ``values`` once the recorder matched ``pub``; spin until it has received every one."""
    assert spin_until(executor, lambda: pub.get_subscription_count() > 0, 10.0), 'recorder did not match'
    for v in values:
        pub.publish(v.to_msg())
    assert spin_until(executor, lambda: rec.received == len(values), 10.0), rec.received


def test_sequence_gaps_of_one_publisher_are_counted_exactly():
    t = SequenceTracker()
    gaps = [t.observe(s) for s in (7, 8, 9, 12, 13, 20)]
    assert gaps == [0, 0, 0, 2, 0, 6]  # the first sample (7) is a late join, not a loss
    assert t.lost == 8 and t.exact


def test_a_restarted_or_second_publisher_starts_its_own_stream():
    t = SequenceTracker()
    for s in (100, 101, 1, 2, 102, 4, 105):  # publisher A at 100.., publisher B (new) from 1
        t.observe(s)
    assert t.lost == 1 + 2  # B lost 3; A lost 103 and 104
    assert not t.exact  # several publishers: numbers could interleave, the count is an estimate


def test_samples_without_sequence_numbers_make_the_count_inexact():
    t = SequenceTracker()
    assert t.observe(None) == 0 and t.observe(0) == 0
    assert t.untracked == 2 and not t.exact


@given(st.integers(1, 10**6), st.lists(st.booleans(), min_size=1, max_size=300))
def test_one_publisher_any_drop_pattern_is_counted_exactly(start, kept):
    t = SequenceTracker()
    seqs = [start + i for i, keep in enumerate(kept) if keep]
    for s in seqs:
        t.observe(s, lambda: 1)
    first, last = (seqs[0], seqs[-1]) if seqs else (0, -1)
    assert t.lost == (last - first + 1) - len(seqs)  # every number missing between the first and last taken


@given(st.data())
def test_interleaved_publishers_without_loss_never_count_a_loss(data):
    """Several publishers (joining at any sequence number, in any interleaving): no loss, no count."""
    k = data.draw(st.integers(1, 4))
    spans = data.draw(st.lists(st.tuples(st.integers(1, 500), st.integers(1, 40)), min_size=k, max_size=k))
    streams = [list(range(s0, s0 + n)) for s0, n in spans]
    order = data.draw(st.permutations([i for i, s in enumerate(streams) for _ in s]))
    t, pos = SequenceTracker(), [0] * k
    for i in order:
        t.observe(streams[i][pos[i]], lambda: k)
        pos[i] += 1
    assert t.lost == 0


# ----------------------------------------------------------------------------- in-process recorder


def _odom(n: int) -> list:
    rng = np.random.default_rng(5)
    return [sample('odom', i, rng) for i in range(n)]


@pytest.fixture
def peer(ros_context):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    node = rclpy.create_node('loss_peer', context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    try:
        yield node, executor
    finally:
        executor.shutdown()
        node.destroy_node()


@pytest.mark.ros
def test_samples_overwritten_in_a_shallow_reader_history_are_counted_and_written_into_the_bag(
    ros_context, peer, tmp_path
):
    node, executor = peer
    pub = node.create_publisher(TOPICS['odom'].msg_type, '/odom', DEEP_WRITER)
    depth, burst = 5, 100
    rec = Recorder(tmp_path / 'bag', context=ros_context, topics=['odom'], depth=depth)
    executor.add_node(rec.node)
    values = _odom(1 + burst)
    try:
        assert spin_until(executor, lambda: pub.get_subscription_count() > 0, 10.0), 'recorder did not match'
        pub.publish(values[0].to_msg())  # opens the sequence stream: later gaps are measured from it
        assert spin_until(executor, lambda: rec.received == 1, 10.0)
        for v in values[1:]:  # the recorder does not spin: its reader history keeps only the newest `depth`
            pub.publish(v.to_msg())
        assert pub.wait_for_all_acked(Duration(seconds=10)), 'burst not acknowledged by the recorder'
        assert spin_until(executor, lambda: rec.received + rec.loss.dds['/odom'] == 1 + burst, 10.0), rec.loss
    finally:
        executor.remove_node(rec.node)
        counts = rec.close()
    loss = rec.loss
    held = rec.topics['/odom'].qos.depth  # max(depth, the contract's depth)
    assert counts['/odom'] <= 1 + held, 'the history cannot have held more than its depth'
    assert counts['/odom'] + loss.per_topic['/odom'] == 1 + burst  # exact accounting
    assert loss.dds['/odom'] == loss.total > 0 and '/odom' not in loss.inexact
    got = [OdometryState.from_msg(m) for _, m in read_bag(tmp_path / 'bag')['/odom']]
    assert got[0] == values[0] and got[1:] == values[1 + burst - len(got[1:]) :]  # the newest survived
    meta = bag_info(tmp_path / 'bag').metadata[LOSS_METADATA]
    assert meta['lost_total'] == str(loss.total) and meta['lost_exact'] == 'true'
    assert json.loads(meta['lost_per_topic']) == {'/odom': loss.total}
    assert json.loads(meta['lost_dds']) == {'/odom': loss.total}
    custom = yaml.safe_load((tmp_path / 'bag' / 'metadata.yaml').read_text())['rosbag2_bagfile_information'][
        'custom_data'
    ]
    assert custom[f'{LOSS_METADATA}.lost_total'] == str(loss.total)
    assert custom[f'{LOSS_METADATA}.lost_per_topic'] == meta['lost_per_topic']


@pytest.mark.ros
def test_a_full_writer_queue_drops_and_counts_instead_of_growing(ros_context, peer, tmp_path, monkeypatch):
    node, executor = peer
    pub = node.create_publisher(TOPICS['odom'].msg_type, '/odom', DEEP_WRITER)
    values = _odom(50)
    from rclpy.serialization import serialize_message

    size = len(serialize_message(values[0].to_msg()))
    rec = Recorder(tmp_path / 'q.mcap', context=ros_context, topics=['odom'], max_queue_bytes=3 * size + size // 2)
    release = threading.Event()
    write = rec.writer.write

    def blocked_write(*args, **kwargs):  # the disk stalls: the writer thread waits on the first message
        assert release.wait(20.0)
        return write(*args, **kwargs)

    monkeypatch.setattr(rec.writer, 'write', blocked_write)
    executor.add_node(rec.node)
    try:
        _publish_all(executor, rec, pub, values)
    finally:
        release.set()
        executor.remove_node(rec.node)
        counts = rec.close()
    loss = rec.loss
    # One message is in the stalled write, three fit in the queue (CDR sizes may differ by padding: +-1).
    assert 1 <= counts['/odom'] <= 5
    assert counts['/odom'] + loss.queue['/odom'] == len(values) and loss.total == loss.queue['/odom']
    assert json.loads(bag_info(tmp_path / 'q.mcap').metadata[LOSS_METADATA]['lost_queue']) == {'/odom': loss.total}


def _stop_between_two_bursts(ros_context, peer, path, n_before: int, n_after: int, abandon: bool = False):
    """Warm-up, ``n_before`` messages, the stop time, ``n_after`` more; all in DDS (not taken) at close()."""
    node, executor = peer
    pub = node.create_publisher(TOPICS['odom'].msg_type, '/odom', DEEP_WRITER)
    rec = Recorder(path, context=ros_context, topics=['odom'])
    executor.add_node(rec.node)
    values = _odom(1 + n_before + n_after)
    stop_ns = None
    try:
        assert spin_until(executor, lambda: pub.get_subscription_count() > 0, 10.0), 'recorder did not match'
        pub.publish(values[0].to_msg())
        # written, not only taken: the first write declares the topic (its definition is looked up), which can
        # take longer than the bursts below; an abandoned stop would then count it as lost
        assert spin_until(executor, lambda: rec.counts['/odom'] == 1, 10.0)
        executor.remove_node(rec.node)  # the recorder stops spinning: the rest waits in its reader history
        for v in values[1 : 1 + n_before]:
            pub.publish(v.to_msg())
        stop_ns = time.time_ns()  # source timestamps are the publisher's system time
        for v in values[1 + n_before :]:
            pub.publish(v.to_msg())
        assert pub.wait_for_all_acked(Duration(seconds=10)), 'not acknowledged by the recorder'
    finally:
        if abandon:  # what main() does at a second signal
            rec.abandon()
        counts = rec.close(stop_ns=stop_ns)
    return rec, counts, values


@pytest.mark.ros
def test_at_the_stop_what_dds_holds_from_before_is_recorded_and_nothing_published_after(ros_context, peer, tmp_path):
    rec, counts, values = _stop_between_two_bursts(ros_context, peer, tmp_path / 's.mcap', 100, 50)
    assert counts['/odom'] == 1 + 100 and rec.loss.total == 0
    got = [OdometryState.from_msg(m) for _, m in read_bag(tmp_path / 's.mcap')['/odom']]
    assert got == values[:101]


@pytest.mark.ros
def test_what_the_stop_budget_cannot_record_is_counted(ros_context, peer, tmp_path, monkeypatch):
    from nonplanar_safety.recording import recorder as recorder_module

    monkeypatch.setattr(recorder_module, 'STOP_TAKE_BUDGET_S', 0.0)  # a backlog too large to record in time
    rec, counts, _ = _stop_between_two_bursts(ros_context, peer, tmp_path / 'c.mcap', 100, 50)
    loss = rec.loss
    assert counts['/odom'] == 1 and loss.stop['/odom'] == 100 == loss.total, loss
    assert loss.stop_count_complete
    assert json.loads(bag_info(tmp_path / 'c.mcap').metadata[LOSS_METADATA]['lost_stop']) == {'/odom': 100}


@pytest.mark.ros
def test_a_second_signal_skips_the_stop_budgets_and_says_the_count_is_incomplete(ros_context, peer, tmp_path):
    rec, counts, _ = _stop_between_two_bursts(ros_context, peer, tmp_path / 'a.mcap', 100, 0, abandon=True)
    assert counts['/odom'] == 1 and not rec.loss.stop_count_complete
    meta = bag_info(tmp_path / 'a.mcap').metadata[LOSS_METADATA]  # still finalized
    assert meta['lost_exact'] == 'false'


class _FullDisk(io.FileIO):
    """A file on a disk with ``limit`` bytes free: writes beyond are partial, then fail with ENOSPC."""

    limit = 0

    def write(self, b):
        room = self.limit - self.tell()
        if room <= 0:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return super().write(bytes(memoryview(b).cast('B')[:room]))


def _full_disk_at(monkeypatch, target: pathlib.Path, limit: int) -> None:
    """Open ``target`` (and only it) on a 'disk' with ``limit`` bytes free."""
    real_open = pathlib.Path.open

    def fake_open(self, mode='r', *args, **kwargs):
        if self == target:
            f = _FullDisk(str(self), mode.replace('b', ''))
            f.limit = limit
            return f
        return real_open(self, mode, *args, **kwargs)

    monkeypatch.setattr(pathlib.Path, 'open', fake_open)


def _recovered_stamps(path) -> tuple[list[int], str | None]:
    rec = recover_messages(path)
    return [OdometryState.from_msg(_deser(m.data)).stamp_ns for m in rec.messages.get('/odom', [])], rec.error


def _deser(data):
    from rclpy.serialization import deserialize_message

    return deserialize_message(data, TOPICS['odom'].msg_type)


@pytest.mark.ros
def test_a_full_disk_stops_writing_once_and_keeps_every_complete_chunk(ros_context, peer, tmp_path, monkeypatch, capfd):
    node, executor = peer
    path = tmp_path / 'full.mcap'
    limit = 6000
    _full_disk_at(monkeypatch, path, limit)
    pub = node.create_publisher(TOPICS['odom'].msg_type, '/odom', DEEP_WRITER)
    values = _odom(200)
    rec = Recorder(path, context=ros_context, topics=['odom'], chunk_size=1500)
    executor.add_node(rec.node)
    try:
        _publish_all(executor, rec, pub, values)
    finally:
        executor.remove_node(rec.node)
        counts = rec.close()  # never raises for a write failure
    loss = rec.loss
    assert rec.failure and 'No space left on device' in rec.failure
    assert 0 < counts['/odom'] < len(values)
    assert counts['/odom'] + loss.write['/odom'] == len(values) and loss.total == loss.write['/odom']
    assert path.stat().st_size <= limit
    stamps, error = _recovered_stamps(path)
    assert stamps == [v.stamp_ns for v in values[: counts['/odom']]], 'the file holds exactly what is counted'
    assert error, 'no footer: the file ends after its last complete chunk'
    with pytest.raises(BagError, match='not finalized'):
        bag_info(path)
    err = capfd.readouterr().err
    assert err.count('recording stopped') == 1, err  # one ERROR for the failure, not one per message
    assert f'lost {len(values) - counts["/odom"]} messages' in err, err


# ----------------------------------------------------------------------------- main() (the CLI) in-process


def _publish_until(stop: threading.Event, n_first: int, then_sigint: bool, done: list) -> None:
    """Peer thread: own context; publish ``n_first`` odom messages (acknowledged), then SIGINT or keep going."""
    import rclpy

    ctx = rclpy.context.Context()
    rclpy.init(context=ctx)
    try:
        node = rclpy.create_node('disk_peer', context=ctx)
        pub = node.create_publisher(TOPICS['odom'].msg_type, '/odom', DEEP_WRITER)
        values = _odom(n_first)
        while pub.get_subscription_count() == 0 and not stop.wait(0.02):
            pass
        for v in values:
            pub.publish(v.to_msg())
        done.append(pub.wait_for_all_acked(Duration(seconds=10)))
        if then_sigint:
            os.kill(os.getpid(), signal.SIGINT)
        i = n_first
        while not stop.wait(0.002):  # keep the recorder busy until it has gone
            pub.publish(sample('odom', i, np.random.default_rng(i)).to_msg())
            i += 1
        node.destroy_node()
    finally:
        ctx.try_shutdown()


def _run_main(args: list[str], then_sigint: bool, n_first: int = 100) -> tuple[int, list]:
    stop, done = threading.Event(), []
    t = threading.Thread(target=_publish_until, args=(stop, n_first, then_sigint, done), daemon=True)
    t.start()
    try:
        code = main(args)
    finally:
        stop.set()
        t.join(20.0)
    return code, done


@pytest.mark.ros
def test_cli_exits_by_itself_with_code_3_and_no_traceback_when_the_disk_fills(tmp_path, monkeypatch, capfd):
    path = tmp_path / 'cli_full.mcap'
    _full_disk_at(monkeypatch, path, 12000)  # the first chunk holds the ~4 kB Odometry schema
    code, done = _run_main(['-o', str(path), '--topics', 'odom', '--chunk-size', '1000'], then_sigint=False)
    out = capfd.readouterr()
    assert code == EXIT_WRITE_FAILED == 3, out
    assert 'Traceback' not in out.out + out.err
    assert out.err.count('recording stopped') == 1, out.err
    assert 'incomplete: write failed: No space left on device' in out.out, out.out
    recorded = int(out.out.split('recorded ')[1].split(' ')[0])
    stamps, _ = _recovered_stamps(path)
    assert len(stamps) == recorded > 0, 'the printed count is what the file holds'


@pytest.mark.ros
def test_cli_full_disk_at_sigint_closes_cleanly_with_code_3(tmp_path, monkeypatch, capfd):
    """All messages are in the open chunk when SIGINT comes; writing it fails: counted, one ERROR, exit 3."""
    folder = tmp_path / 'cli_sigint'
    path = folder / 'cli_sigint_0.mcap'
    _full_disk_at(monkeypatch, path, 1200)  # header and metadata fit, the chunk of 100 odom messages does not
    code, done = _run_main(['-o', str(folder), '--topics', 'odom'], then_sigint=True)
    out = capfd.readouterr()
    assert done == [True], 'the peer did not get its messages acknowledged'
    assert code == EXIT_WRITE_FAILED, out
    assert 'Traceback' not in out.out + out.err
    assert out.err.count('bag not finalized') == 1, out.err
    assert 'recorded 0 messages' in out.out, out.out
    lost = int(re.search(r'lost (\d+) messages', out.err).group(1))
    assert lost >= 100, 'every acknowledged message before the signal is counted (write or stop)'
    assert _recovered_stamps(path)[0] == []
    # metadata.yaml (written once the cut file has freed the space) has the final accounting and the error
    info = yaml.safe_load((folder / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['message_count'] == 0
    custom = info['custom_data']
    assert custom[f'{LOSS_METADATA}.lost_total'] == str(lost)
    assert 'No space left on device' in custom[f'{LOSS_METADATA}.failure']
