"""Damaged bags: the reader and ``nonplanar-replay --check`` name the damage (exit 2), never pass it as OK.

The golden bag is copied and damaged in ``tmp_path`` (tests/data stays untouched). Where a flipped bit
lands is found from the clean file's own record layout (mcap's stream reader), so the tests follow a
re-blessed golden bag.
"""

from __future__ import annotations

import io
import random
import re
import subprocess
from dataclasses import dataclass
from pathlib import Path

import pytest
import zstandard
from mcap.records import Chunk, Message
from mcap.stream_reader import StreamReader, breakup_chunk
from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message, serialize_message

from nonplanar_safety.recording.bag import BagError, BagWriter, bag_info, read_bag, read_raw, recover_messages
from nonplanar_safety.recording.replay import main

GOLDEN = Path(__file__).resolve().parents[1] / 'data' / 'golden_uturn_nonplanar.mcap'
SEED = 18  # issue 18
N_FLIPS = 150
ODOM = '/ego/odom'
RECORD_PREFIX = 1 + 8  # opcode, length
DATA_LENGTH_SIZE = 8  # a chunk's compressed-data length field, just before the data


@dataclass(frozen=True)
class Record:
    kind: str  #: mcap record class name
    start: int  #: file offset of the opcode
    end: int  #: file offset after the record
    payload_start: int = 0  #: chunks: file offset of the compressed bytes


def _layout(data: bytes) -> list[Record]:
    """The top-level records of a clean MCAP file with their byte ranges (mcap's stream reader, chunks unopened)."""
    stream = io.BytesIO(data)
    records, start = [], 8  # after the leading magic
    for rec in StreamReader(stream, emit_chunks=True).records:
        end = stream.tell()  # at a footer's yield, the trailing magic is not read yet
        payload = end - len(rec.data) if isinstance(rec, Chunk) else 0
        records.append(Record(type(rec).__name__, start, end, payload))
        start = end
    return records


def _where(records: list[Record], pos: int) -> Record | None:
    return next((r for r in records if r.start <= pos < r.end), None)


def _flip(data: bytes, pos: int, bit: int) -> bytes:
    b = bytearray(data)
    b[pos] ^= 1 << bit
    return bytes(b)


def _sample(size: int) -> list[tuple[int, int]]:
    """N_FLIPS (position, bit) pairs: every k-th byte of the file from a seeded start, a seeded bit in each."""
    rng = random.Random(SEED)
    k = size // N_FLIPS
    start = rng.randrange(k)
    return [(pos, rng.randrange(8)) for pos in range(start, size, k)]


def _one_line_error(err: str, path: Path) -> str:
    assert 'Traceback' not in err
    assert err.count('\n') == 1 and err.endswith('\n'), err
    assert err.startswith('nonplanar-replay: ') and str(path) in err, err
    return err.strip()


@pytest.fixture(scope='module')
def golden():
    data = GOLDEN.read_bytes()
    records = _layout(data)
    chunks = [r for r in records if r.kind == 'Chunk']
    assert len(chunks) >= 2, 'the golden bag is expected to have several chunks'
    summary_start = next(r.end for r in records if r.kind == 'DataEnd')
    return data, records, chunks, summary_start


@pytest.mark.slow  # replays the bag once per flipped bit: about 30 s
def test_single_bit_flips_over_the_whole_file_never_pass_as_ok(golden, tmp_path, capsys):
    """~150 seeded single-bit flips: exit 2 naming where, or exit 0 with the clean bag's exact report.

    Exit 0 is allowed only for bytes the replay never reads: message-index records (the reader
    decompresses and scans whole chunks, found through the summary's chunk indexes) and fields it
    ignores (measured: the 10 exit-0 flips of this sample all hit message indexes). Every byte of
    a chunk's compressed data and of the summary is covered by a CRC, so a flip there must be exit 2
    naming that chunk (index, file offset) or the summary.
    """
    data, records, chunks, summary_start = golden
    clean = tmp_path / 'clean.mcap'
    clean.write_bytes(data)
    assert main([str(clean), '--check']) == 0
    clean_out = capsys.readouterr().out
    assert 'OK' in clean_out

    path = tmp_path / 'flipped.mcap'
    tally = {'chunk data': 0, 'summary': 0, 'exit 0': 0}
    for pos, bit in _sample(len(data)):
        path.write_bytes(_flip(data, pos, bit))
        rc = main([str(path), '--check'])
        out, err = capsys.readouterr()
        rec = _where(records, pos)
        what = f'bit {bit} of byte {pos} ({rec.kind if rec else "magic"})'
        assert rc in (0, 2), f'{what}: exit {rc}\n{out}{err}'
        if rc == 0:
            tally['exit 0'] += 1
            assert out == clean_out and err == '', f'{what}: exit 0 with another report'
            assert rec is not None and rec.kind in ('MessageIndex', 'DataEnd', 'Header', 'Metadata'), what
            continue
        line = _one_line_error(err, path)
        assert out == '', f'{what}: exit 2 but printed a report'
        if rec is not None and rec.kind == 'Chunk' and pos >= rec.payload_start:
            tally['chunk data'] += 1
            index = chunks.index(rec)
            assert f'chunk {index} of {len(chunks)} at offset {rec.start} is corrupt' in line, f'{what}: {line}'
        elif pos >= summary_start:
            tally['summary'] += 1
            assert re.search(r'summary section \(offset \d+|footer|not finalized', line), f'{what}: {line}'
        else:
            assert re.search(r'offset \d+|not an MCAP file', line), f'{what}: {line}'
    # The sample has to reach what it is meant to test: chunk payloads are ~90 % of this file, the
    # summary ~4 %; 150 evenly spread flips put >= 100 in chunks and a few in the summary.
    assert tally['chunk data'] >= 100 and tally['summary'] >= 3, tally


@pytest.mark.slow  # about 70 s
def test_structural_bytes_flipped_give_a_bag_error_or_exactly_the_clean_messages(golden, tmp_path):
    """Every byte outside the chunk payloads and message indexes, one seeded bit each, through the reader.

    Header, metadata, each chunk record's fixed fields, data end, footer and both magics: read_raw
    raises a BagError naming the file, or returns exactly the clean bag's messages and types (what
    the replay check is computed from, so its result is then the clean one too). Fields that may
    pass: the header's strings and the metadata (the check does not use them), data end (no data
    CRC in these files), a chunk's record length or data length made larger (the reader takes a
    chunk's extent from its index in the CRC-checked summary, so it reads the same bytes).
    """
    data, records, chunks, summary_start = golden
    clean = read_raw(GOLDEN)
    clean_types = {name: t.msg_type for name, t in bag_info(GOLDEN).topics.items()}
    magic = [*range(8), *range(len(data) - 8, len(data))]
    # Must fail: both magics; a chunk's opcode, times, uncompressed size, CRC and compression name (each
    # is compared with the chunk's index or its CRC); the footer's summary offsets and CRC (they decide
    # which bytes the summary CRC covers).
    must_fail = set(magic)
    positions = list(magic)
    for r in records:
        if r.kind in ('Header', 'Metadata', 'DataEnd', 'Footer'):
            positions += range(r.start, r.end)
        elif r.kind == 'Chunk':
            positions += range(r.start, r.payload_start)
            must_fail |= {r.start, *range(r.start + RECORD_PREFIX, r.payload_start - DATA_LENGTH_SIZE)}
        if r.kind == 'Footer':
            must_fail |= set(range(r.start + RECORD_PREFIX, r.end))
    rng = random.Random(SEED)
    path = tmp_path / 'flipped.mcap'
    errors = 0
    for pos in positions:
        bit = rng.randrange(8)
        what = f'bit {bit} of byte {pos} ({_where(records, pos)})'
        path.write_bytes(_flip(data, pos, bit))
        try:
            got = read_raw(path)
            types = {name: t.msg_type for name, t in bag_info(path).topics.items()}
        except BagError as exc:
            errors += 1
            assert str(path) in str(exc), what
            continue
        assert pos not in must_fail, what
        assert got == clean and types == clean_types, what
    assert errors >= len(must_fail)


def _payload_flip(data: bytes, chunk: Record, decompresses: bool) -> bytes:
    """``data`` with a bit flipped in ``chunk``'s compressed bytes that zstd does (or does not) decode.

    Not decodable: the lowest bit of the zstd frame's magic number. Decodable: the first flip from
    the middle of the chunk on after which zstd still decodes the frame, to other bytes.
    """
    reader = StreamReader(io.BytesIO(data[chunk.start : chunk.end]), skip_magic=True, emit_chunks=True)
    clean_chunk = next(reader.records)
    assert isinstance(clean_chunk, Chunk) and clean_chunk.compression == 'zstd'
    clean_bytes = zstandard.decompress(clean_chunk.data)
    payload = bytearray(clean_chunk.data)
    second_half = ((p, b) for p in range(len(payload) // 2, len(payload)) for b in range(8))
    candidates = second_half if decompresses else [(0, 0)]
    for pos, bit in candidates:
        payload[pos] ^= 1 << bit
        try:
            out = zstandard.decompress(bytes(payload), clean_chunk.uncompressed_size)
        except zstandard.ZstdError:
            out = None
        payload[pos] ^= 1 << bit
        if (out is not None and out != clean_bytes) if decompresses else out is None:
            return _flip(data, chunk.payload_start + pos, bit)
    raise AssertionError('no such flip in the chunk')


@pytest.mark.parametrize('decompresses', [True, False], ids=['changed-bytes', 'zstd-error'])
def test_a_damaged_chunk_is_exit_2_naming_the_chunk(golden, tmp_path, capsys, decompresses):
    """A flip zstd still decodes (other message bytes: only the CRC shows it) or one it cannot decode."""
    data, _, chunks, _ = golden
    path = tmp_path / 'flipped.mcap'
    path.write_bytes(_payload_flip(data, chunks[0], decompresses))
    assert main([str(path), '--check']) == 2
    out, err = capsys.readouterr()
    line = _one_line_error(err, path)
    assert out == ''
    assert f'chunk 0 of {len(chunks)} at offset {chunks[0].start} is corrupt' in line
    assert ('CRCValidationError' if decompresses else 'ZstdError') in line
    with pytest.raises(BagError, match=f'chunk 0 of {len(chunks)} at offset {chunks[0].start}'):
        read_raw(path)


@pytest.mark.multiprocess
def test_the_cli_exits_2_with_one_line_for_a_damaged_chunk(golden, tmp_path):
    data, _, chunks, _ = golden
    path = tmp_path / 'flipped.mcap'
    path.write_bytes(_payload_flip(data, chunks[1], decompresses=True))
    proc = subprocess.run(
        ['nonplanar-replay', str(path), '--check'], capture_output=True, text=True, timeout=120, check=False
    )
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert proc.stdout == ''
    line = _one_line_error(proc.stderr, path)
    assert f'chunk 1 of {len(chunks)} at offset {chunks[1].start} is corrupt' in line


def test_recover_messages_stops_before_a_chunk_that_does_not_decompress(golden, tmp_path):
    data, _, chunks, _ = golden
    path = tmp_path / 'flipped.mcap'
    path.write_bytes(_payload_flip(data, chunks[1], decompresses=False))
    rec = recover_messages(path)
    assert not rec.finalized and rec.error.startswith('ZstdError')
    # Exactly the messages of chunk 0: per topic, the first ones of the clean bag in file order.
    reader = StreamReader(io.BytesIO(data[chunks[0].start : chunks[0].end]), skip_magic=True, emit_chunks=True)
    n_chunk0 = sum(isinstance(r, Message) for r in breakup_chunk(next(reader.records)))
    clean = recover_messages(GOLDEN)
    in_chunk0 = {t: len(ms) for t, ms in rec.messages.items()}
    assert 0 < rec.message_count == n_chunk0 < clean.message_count
    assert {t: clean.messages[t][: in_chunk0[t]] for t in in_chunk0} == rec.messages


def _rewrite(src: Path, dst: Path, keep=lambda topic: True, change=lambda topic, i, data: data) -> None:
    """Copy ``src`` to ``dst`` (a fresh, CRC-valid bag) with the topics ``keep`` accepts, bytes via ``change``."""
    info = bag_info(src)
    writer = BagWriter(dst)
    for name, t in info.topics.items():
        if keep(name):
            writer.add_topic(name, t.msg_type, [])
    raw = read_raw(src)
    counters: dict[str, int] = {}
    for _, name, m in sorted((m.log_time_ns, name, m) for name, ms in raw.items() for m in ms if keep(name)):
        i = counters[name] = counters.get(name, -1) + 1
        writer.write(name, change(name, i, m.data), m.log_time_ns, m.publish_time_ns)
    writer.close()


def test_a_message_that_is_not_valid_cdr_is_exit_2_naming_topic_and_log_time(tmp_path, capsys):
    bad = tmp_path / 'bad_cdr.mcap'
    _rewrite(GOLDEN, bad, change=lambda topic, i, data: data[:20] if topic == ODOM and i == 10 else data)
    t_bad = read_raw(bad, [ODOM])[ODOM][10].log_time_ns
    assert main([str(bad), '--check']) == 2
    line = _one_line_error(capsys.readouterr().err, bad)
    assert f'{ODOM} message at log time {t_bad} ns does not deserialize as nav_msgs/msg/Odometry' in line
    with pytest.raises(BagError, match=f'log time {t_bad} ns'):
        read_bag(bad, [ODOM])


def test_a_message_the_codec_rejects_is_exit_2_naming_topic_and_log_time(tmp_path, capsys):
    def zero_quaternion(topic, i, data):
        if topic != ODOM or i != 10:
            return data
        msg = deserialize_message(data, Odometry)
        msg.pose.pose.orientation.w = msg.pose.pose.orientation.x = 0.0
        msg.pose.pose.orientation.y = msg.pose.pose.orientation.z = 0.0
        return serialize_message(msg)

    bad = tmp_path / 'bad_value.mcap'
    _rewrite(GOLDEN, bad, change=zero_quaternion)
    t_bad = read_raw(bad, [ODOM])[ODOM][10].log_time_ns
    assert main([str(bad), '--check']) == 2
    line = _one_line_error(capsys.readouterr().err, bad)
    assert f'{ODOM} message at log time {t_bad} ns: OdometryState.orientation' in line


def test_a_bag_with_nothing_to_check_is_exit_2(tmp_path, capsys):
    only_clock = tmp_path / 'only_clock.mcap'
    _rewrite(GOLDEN, only_clock, keep=lambda topic: topic == '/clock')
    assert main([str(only_clock), '--check']) == 2
    out, err = capsys.readouterr()
    line = _one_line_error(err, only_clock)
    assert out == '' and 'nothing to check' in line and f'{ODOM}' in line and '/diagnostics' in line
    # Every input but no diagnostics: no cycle says which inputs it used, so there is nothing to re-run.
    no_cycles = tmp_path / 'no_diagnostics.mcap'
    _rewrite(GOLDEN, no_cycles, keep=lambda topic: topic != '/diagnostics')
    assert main([str(no_cycles), '--check']) == 2
    out, err = capsys.readouterr()
    line = _one_line_error(err, no_cycles)
    assert out == '' and 'nothing to check' in line and 'no messages on /diagnostics)' in line
    # Read under a namespace it was not recorded in: the cycles' inputs are missing, and the line says where.
    assert main([str(GOLDEN), '--check', '--namespace', '/other']) == 2
    out, err = capsys.readouterr()
    line = _one_line_error(err, GOLDEN)
    assert out == '' and 'no messages on /other/odom' in line


def test_an_unchunked_bag_is_read_front_to_back_and_checked_by_its_data_section_crc(tmp_path):
    """Messages outside chunks (no chunk index to find them): read in log-time order, damage named."""
    from mcap.writer import Writer
    from std_msgs.msg import String

    path = tmp_path / 'unchunked.mcap'
    with path.open('wb') as f:
        writer = Writer(f, use_chunking=False, enable_data_crcs=True)
        writer.start(profile='ros2', library='test')
        schema = writer.register_schema('std_msgs/msg/String', 'ros2msg', b'string data')
        channel = writer.register_channel('/chatter', 'cdr', schema)
        for i in range(3):  # written newest first: the reader orders them by log time
            writer.add_message(channel, log_time=3 - i, data=serialize_message(String(data=f'm{i}')), publish_time=0)
        writer.finish()
    assert [m.log_time_ns for m in read_raw(path)['/chatter']] == [1, 2, 3]
    data = path.read_bytes()
    damaged = tmp_path / 'damaged.mcap'
    damaged.write_bytes(_flip(data, data.index(b'm1'), 0))
    with pytest.raises(BagError, match=r'damaged\.mcap: data section is corrupt \(CRCValidationError'):
        read_raw(damaged)
