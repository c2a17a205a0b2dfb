"""Standalone nonplanar-record from a fresh shell: SIGINT / SIGTERM finalize, SIGKILL keeps complete chunks, load.

Each test runs on its own ROS domain (fresh_domain_id) with LOCALHOST discovery, waits for matches
and acknowledgements with timeouts (no fixed sleeps) and compares what was published with the bag.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
from pathlib import Path

import pytest
from load_publisher import stamp_of, template
from mcap.reader import make_reader
from mcap.records import Chunk, Message
from mcap.stream_reader import StreamReader, breakup_chunk
from rclpy.serialization import deserialize_message
from recording_util import FASTDDS_PROFILE, start_recorder, wait_for
from rostest_util import SETUP, fresh_domain_id, stop_process, wait_exit

from nonplanar_msgs_py import (
    TOPICS,
    BrakeCorrection,
    ClockTime,
    DiagnosticReport,
    ImuSample,
    OdometryState,
    RoadPatch,
)
from nonplanar_safety.recording.bag import BagError, bag_file, bag_info, read_bag, read_raw, recover_messages

pytestmark = pytest.mark.multiprocess
KEYS = ('odom', 'imu', 'clock')
CODEC = {'odom': OdometryState, 'imu': ImuSample, 'clock': ClockTime, 'road_patch': RoadPatch}
CODEC.update(brake_correction=BrakeCorrection, diagnostics=DiagnosticReport)
SCRIPT = Path(__file__).with_name('load_publisher.py')


@pytest.fixture
def dds_env(tmp_path):
    """(domain, env) for one test: fresh domain id, loopback discovery, the test Fast DDS profile."""
    profile = tmp_path / 'fastdds.xml'
    profile.write_text(FASTDDS_PROFILE)
    return fresh_domain_id(), {'FASTRTPS_DEFAULT_PROFILES_FILE': str(profile)}


def _publish(domain: int, env: dict, duration_s: float, rates: dict[str, float]) -> dict:
    """Run load_publisher.py from a fresh shell; returns its report (counts per topic name, timings)."""
    rate_args = ' '.join(f'--rate {k}={v}' for k, v in rates.items())
    out = subprocess.run(
        [
            'bash',
            '--norc',
            '--noprofile',
            '-c',
            f'source {SETUP} && exec python {SCRIPT} --duration {duration_s} {rate_args}',
        ],
        env={
            'HOME': os.environ.get('HOME', '/tmp'),
            'PATH': '/usr/local/bin:/usr/bin:/bin',
            'ROS_DOMAIN_ID': str(domain),
            'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
            **env,
        },
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 0, out.stdout + out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def _name(key: str) -> str:
    return TOPICS[key].name if TOPICS[key].name.startswith('/') else f'/{TOPICS[key].name}'


def _expected(key: str, seq: int):
    """The value the publisher sent as message number ``seq`` on ``key`` (template with stamp 1 s + seq ns)."""
    msg = template(key, (150, 25))
    stamp_of(msg).sec, stamp_of(msg).nanosec = 1, seq
    return CODEC[key].from_msg(msg)


def _assert_payloads(key: str, msgs: list) -> None:
    """Decoded messages are exactly the published sequence 0, 1, 2, ... with the template payload."""
    got = [CODEC[key].from_msg(m) for m in msgs]
    assert got == [_expected(key, i) for i in range(len(got))], key


def _assert_bag_equals(path, counts: dict[str, int]):
    info = bag_info(path)  # needs the summary section: only a finalized file has one
    assert info.profile == 'ros2' and info.metadata['rosbag2']['ROS_DISTRO'] == 'jazzy'
    assert {t: i.message_count for t, i in info.topics.items()} == counts
    assert info.chunk_count >= 1
    msgs = read_bag(path)
    for key in KEYS:
        _assert_payloads(key, [m for _, m in msgs[_name(key)]])
    with bag_file(path).open('rb') as f:  # message indexes present for every chunk
        summary = make_reader(f).get_summary()
        assert summary.chunk_indexes and all(ci.message_index_offsets for ci in summary.chunk_indexes)


@pytest.mark.parametrize(('sig', 'out'), [(signal.SIGINT, 'sigint'), (signal.SIGTERM, 'sigterm.mcap')])
def test_signal_finalizes_the_bag_with_every_message(dds_env, tmp_path, sig, out):
    domain, env = dds_env
    proc = start_recorder(['-o', str(tmp_path / out), '--topics', *KEYS, '--chunk-size', '8192'], domain, env)
    try:
        report = _publish(domain, env, 0.3, dict.fromkeys(KEYS, 1000))
    finally:
        code, output = stop_process(proc, sig)
    assert code == 0, output
    total = sum(report['counts'].values())
    assert f'recorded {total} messages' in output, output
    _assert_bag_equals(tmp_path / out, report['counts'])
    if not out.endswith('.mcap'):  # bag folder: rosbags opens it through metadata.yaml
        from rosbags.rosbag2 import Reader

        with Reader(tmp_path / out) as r:
            assert r.message_count == total


def _complete_chunk_messages(path) -> int:
    """Messages inside the complete Chunk records of a (truncated) file, by a raw record scan."""
    n = 0
    with path.open('rb') as f:
        try:
            for record in StreamReader(f, emit_chunks=True, validate_crcs=True).records:
                if isinstance(record, Chunk):
                    n += sum(isinstance(r, Message) for r in breakup_chunk(record, validate_crc=True))
        except Exception:  # the cut: a record whose bytes are missing
            pass
    return n


def test_sigkill_leaves_a_file_readable_up_to_its_last_complete_chunk(dds_env, tmp_path):
    domain, env = dds_env
    chunk = 4096
    path = tmp_path / 'killed.mcap'
    proc = start_recorder(['-o', str(path), '--topics', *KEYS, '--chunk-size', str(chunk)], domain, env)
    try:
        report = _publish(domain, env, 0.2, dict.fromkeys(KEYS, 1000))
        total = sum(report['counts'].values())
        # The smallest message (Clock: 12 B payload + 31 B record header) bounds what fits in the open chunk.
        open_chunk_max = math.ceil(chunk / 43) + 1
        assert wait_for(lambda: path.exists() and recover_messages(path).message_count >= total - open_chunk_max, 20.0)
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGKILL)
        proc.communicate(timeout=20)
    assert proc.returncode == -signal.SIGKILL
    rec = recover_messages(path)
    assert not rec.finalized and rec.error, 'a killed recording cannot have its footer'
    with pytest.raises(BagError, match='not finalized'):
        bag_info(path)
    in_chunks = _complete_chunk_messages(path)
    assert rec.message_count == in_chunks >= total - open_chunk_max
    for key in KEYS:  # what is recovered is an exact prefix of what was published
        cls = TOPICS[key].msg_type
        _assert_payloads(key, [deserialize_message(m.data, cls) for m in rec.messages.get(_name(key), [])])
    print(f'SIGKILL: {rec.message_count} of {total} messages recovered ({in_chunks} in complete chunks)')


@pytest.mark.slow
def test_ten_times_the_demo_rate_loses_nothing(dds_env, tmp_path):
    """odom + imu 1 kHz, /clock 1 kHz, corrections + diagnostics 200 Hz, 0.63 MB patch 100 Hz, for 2 s.

    Both processes use FASTDDS_PROFILE (16 MiB shared-memory segment: with the 512 KiB default, DDS
    itself drops small samples next to each large patch, for any subscriber).
    """
    domain, env = dds_env
    rates = {'odom': 1000, 'imu': 1000, 'clock': 1000, 'road_patch': 100, 'brake_correction': 200, 'diagnostics': 200}
    bag = tmp_path / 'load'
    proc = start_recorder(['-o', str(bag), '--topics', *rates], domain, env)
    try:
        report = _publish(domain, env, 2.0, rates)
    finally:
        code, output = stop_process(proc, signal.SIGINT, timeout_s=40)
    assert code == 0, output
    info = bag_info(bag)
    got = {t: i.message_count for t, i in info.topics.items()}
    assert got == report['counts'], f'recorded {got}, published {report["counts"]}'
    raw = read_raw(bag, topics=[_name('road_patch')])[_name('road_patch')]
    assert [_stamp_ns(m.data) for m in raw] == [1_000_000_000 + i for i in range(len(raw))]
    n, mb = sum(report['counts'].values()), report['patch_bytes'] / 1e6
    print(f'load: {n} messages, {mb:.0f} MB of patches in {report["publish_s"]:.2f} s: all recorded')
    bag_file(bag).unlink()  # ~130 MB: do not keep it in pytest's retained tmp dirs


def _stamp_ns(data: bytes) -> int:
    from nonplanar_safety.recording.recorder import _stamp_from_cdr

    return _stamp_from_cdr(data)


def test_cli_help_and_a_clear_error_for_an_occupied_output(tmp_path):
    proc = start_recorder(['--help'], fresh_domain_id())
    code, out = wait_exit(proc)
    assert code == 0 and '--topics' in out and '--zstd' in out and '--chunk-size' in out
    (tmp_path / 'busy').mkdir()
    (tmp_path / 'busy' / 'old.txt').write_text('keep me')
    proc = start_recorder(['-o', str(tmp_path / 'busy')], fresh_domain_id())
    code, out = wait_exit(proc)
    assert code == 2 and 'already exists and is not empty' in out and 'Traceback' not in out, out
    assert (tmp_path / 'busy' / 'old.txt').read_text() == 'keep me'
