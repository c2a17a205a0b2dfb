"""rosbag2-compatible MCAP bags: a raw-CDR writer and the reading helpers (replay, demo, tests).

Writing (:class:`BagWriter`) uses the ``mcap`` library directly with the exact CDR bytes given
(raw subscription payloads, as rosbag2 records them; never re-serialized): profile ``ros2``,
message encoding ``cdr``, ``ros2msg`` schemas with their dependencies, a Metadata record
``rosbag2`` with ``ROS_DISTRO``, per-channel ``offered_qos_profiles`` and ``topic_type_hash``,
chunked with message indexes and a summary, optional zstd chunk compression. Every finished
chunk is pushed to the operating system at once, so a writer killed with SIGKILL leaves a file
that reads up to its last complete chunk (:func:`recover_messages`).

Output path: ``*.mcap`` writes that single file; any other path is a rosbag2 bag folder
``<dir>/<dir name>_0.mcap`` plus ``metadata.yaml`` (version 9), which ``rosbags`` and
``ros2 bag info`` open.

Reading (the summary is checked against its CRC, every chunk against its index and CRC, before a
message is used; damage raises :class:`BagError` naming the chunk or the summary):
:func:`read_bag` (decoded rclpy messages per topic, in log-time order),
:func:`read_contract` (per contract key, decoded through the codecs),
:func:`read_raw` (bytes and both timestamps), :func:`bag_info` (summary: topics, types, counts,
times), :func:`recover_messages` (a file cut short: every message up to the damage).
A file without its footer (recorder killed, file cut short) is read by :func:`read_unfinished`
(also through ``allow_truncated=True`` of :func:`read_raw`, :func:`read_bag`, :func:`read_contract`):
every complete record, chunks CRC-checked, and where the file ends (:func:`bag_state`).
Timestamps are integer nanoseconds.
"""

from __future__ import annotations

import io
import os
import struct
import threading
import zlib
from collections import defaultdict
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import yaml
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import FOOTER_SIZE, NonSeekingReader, SeekingReader
from mcap.records import Channel, Chunk, Footer, Message, Schema
from mcap.stream_reader import MAGIC_SIZE, StreamReader, breakup_chunk
from mcap.summary import Summary
from mcap.writer import CompressionType, IndexType, Writer
from zstandard import ZstdError

from .rosbag2_format import ROS_DISTRO, message_class, message_definition, qos_yaml, type_hash

__all__ = [
    'BagError',
    'BagWriter',
    'RawMessage',
    'TopicInfo',
    'BagInfo',
    'RecoveredBag',
    'bag_file',
    'bag_info',
    'read_raw',
    'read_bag',
    'read_contract',
    'contract_topic_name',
    'recover_messages',
    'UnfinishedBag',
    'BagState',
    'is_finalized',
    'read_unfinished',
    'bag_state',
    'describe_exception',
    'METADATA_VERSION',
]

#: rosbag2 metadata.yaml version written (Jazzy: 9, QoS enums as strings).
METADATA_VERSION = 9
_DEFAULT_CHUNK = 1024 * 1024  # rosbag2's MCAP default chunk size
_COMPRESSION = {'none': CompressionType.NONE, 'zstd': CompressionType.ZSTD}


_READ_ERRORS = (McapError, struct.error, ValueError, EOFError, KeyError)


class BagError(RuntimeError):
    """A bag that cannot be written or read (the message names the file and the problem)."""


class RawMessage(NamedTuple):
    """One recorded message: log time (receive time) [ns], publish time [ns], exact CDR bytes."""

    log_time_ns: int
    publish_time_ns: int
    data: bytes


@dataclass(frozen=True)
class TopicInfo:
    name: str
    msg_type: str  # pkg/msg/Type
    message_count: int
    offered_qos_profiles: str = ''
    type_hash: str = ''


@dataclass(frozen=True)
class BagInfo:
    """Summary of a finalized bag (from the MCAP summary section)."""

    path: Path
    topics: dict[str, TopicInfo]
    message_count: int
    start_ns: int
    end_ns: int
    chunk_count: int
    compression: str
    profile: str
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)

    @property
    def duration_ns(self) -> int:
        return max(0, self.end_ns - self.start_ns)


class _ChunkFlushingStream:
    """File wrapper for mcap's Writer: every write (a whole chunk, its indexes, ...) reaches the OS at once.

    ``good_offset`` is the file size after the last write that fully reached the OS (a record
    boundary) and ``writes`` counts those writes; after a failed write (``OSError``, e.g. ENOSPC)
    :meth:`cut_to_good` truncates the partial record away.
    """

    def __init__(self, path: Path):
        self._f = path.open('xb', buffering=0)  # unbuffered: nothing is left in a Python buffer after an error
        self.good_offset = 0
        self.writes = 0

    def write(self, data) -> int:
        view = memoryview(data).cast('B')
        done = 0
        while done < len(view):  # a raw write may be partial; the next one raises the error (ENOSPC, EIO)
            done += self._f.write(view[done:])
        if done:
            self.good_offset = self._f.tell()
            self.writes += 1
        return done

    def tell(self) -> int:
        return self._f.tell()

    def flush(self) -> None:
        pass  # unbuffered

    def cut_to_good(self) -> None:
        """Drop what a failed write left behind (the file then ends at a record boundary) and close."""
        try:
            os.ftruncate(self._f.fileno(), self.good_offset)
        except (OSError, ValueError):
            pass
        self.close()

    def close(self) -> None:
        self._f.close()


class BagWriter:
    """Writes raw CDR messages into a rosbag2-compatible MCAP file (thread-safe).

    A write that fails in the operating system (``OSError``: disk full, I/O error) stops the
    writer for good: the partial record is cut off so the file ends after its last complete
    chunk (read it with :func:`recover_messages`), :attr:`failure` says why, :attr:`counts` is
    what that file holds and :attr:`lost` the messages accepted but not in it (they were in the
    chunk that could not be written); every later :meth:`write` raises :class:`BagError`.
    :meth:`close` never raises for such a failure.

    Args:
        path: ``*.mcap`` for a single file, otherwise a bag folder (created; must not exist or be empty).
        chunk_size: uncompressed chunk size [bytes] at which a chunk is closed and written out.
        compression: ``'none'`` (rosbag2's default) or ``'zstd'`` (chunk compression).
    """

    def __init__(self, path: str | Path, *, chunk_size: int = _DEFAULT_CHUNK, compression: str = 'none'):
        if compression not in _COMPRESSION:
            raise BagError(f'compression must be one of {sorted(_COMPRESSION)}, got {compression!r}')
        if int(chunk_size) < 1:
            raise BagError(f'chunk_size must be >= 1 byte, got {chunk_size}')
        path = Path(path)
        if path.suffix == '.mcap':
            self.folder = None
            self.file = path
            path.parent.mkdir(parents=True, exist_ok=True)
        else:
            if path.exists() and (not path.is_dir() or any(path.iterdir())):
                raise BagError(f'bag folder {path} already exists and is not empty')
            path.mkdir(parents=True, exist_ok=True)
            self.folder = path
            self.file = path / f'{path.name}_0.mcap'
        if self.file.exists():
            raise BagError(f'{self.file} already exists (refusing to overwrite a recording)')
        self.compression = compression
        self._lock = threading.Lock()
        self._stream = _ChunkFlushingStream(self.file)
        self._writer = Writer(
            self._stream,
            chunk_size=int(chunk_size),
            compression=_COMPRESSION[compression],
            index_types=IndexType.ALL,
        )
        self._writer.start(profile='ros2', library='nonplanar_safety.recording (mcap-python)')
        self._writer.add_metadata('rosbag2', {'ROS_DISTRO': ROS_DISTRO})
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._topics: dict[str, tuple[str, str, str]] = {}  # name -> (type, qos yaml, hash)
        self.counts: dict[str, int] = defaultdict(int)
        self.lost: dict[str, int] = defaultdict(int)
        self.failure: str | None = None
        self.custom_data: dict[str, str] = {}  # metadata.yaml custom_data (folder bags)
        self._pending: dict[str, int] = defaultdict(int)  # messages in the open chunk (not on disk yet)
        self.bytes_written = 0
        self._start_ns: int | None = None
        self._end_ns = 0
        self.closed = False

    # ------------------------------------------------------------------ topics / messages

    def add_topic(self, topic: str, msg_type: str, offered_qos: Sequence[Any] = (), *, type_hash_str=None) -> int:
        """Declare ``topic`` of ``msg_type`` (``pkg/msg/Type``) once; returns its channel id.

        ``offered_qos``: the publishers' QoS (rclpy ``QoSProfile`` or rosbag2 dicts), stored as
        ``offered_qos_profiles``. The schema is generated from the installed ``.msg`` files.
        """
        with self._lock:
            self._check_open()
            if topic in self._channels:
                known = self._topics[topic][0]
                if known != msg_type:
                    raise BagError(f'topic {topic!r} already recorded as {known}, not {msg_type}')
                return self._channels[topic]
            if msg_type not in self._schemas:
                definition = message_definition(msg_type)
                self._schemas[msg_type] = self._writer.register_schema(
                    name=msg_type, encoding='ros2msg', data=definition.encode('utf-8')
                )
            qos = qos_yaml(offered_qos)
            digest = type_hash_str if type_hash_str is not None else (type_hash(msg_type) or '')
            metadata = {'offered_qos_profiles': qos}
            if digest:
                metadata['topic_type_hash'] = digest
            cid = self._writer.register_channel(
                topic=topic, message_encoding='cdr', schema_id=self._schemas[msg_type], metadata=metadata
            )
            self._channels[topic] = cid
            self._topics[topic] = (msg_type, qos, digest)
            self.counts[topic] += 0
            return cid

    def has_topic(self, topic: str) -> bool:
        return topic in self._channels

    def write(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int | None = None) -> None:
        """Append one message (exact CDR bytes) on a declared topic."""
        log_time_ns = int(log_time_ns)
        if log_time_ns < 0:
            raise BagError(f'{topic}: log time must be >= 0 ns, got {log_time_ns}')
        with self._lock:
            self._check_open()
            try:
                cid = self._channels[topic]
            except KeyError:
                raise BagError(f'topic {topic!r} was not declared with add_topic()') from None
            writes = self._stream.writes
            self.counts[topic] += 1
            self._pending[topic] += 1
            try:
                self._writer.add_message(
                    channel_id=cid,
                    log_time=log_time_ns,
                    data=bytes(data),
                    publish_time=log_time_ns if publish_time_ns is None else int(publish_time_ns),
                )
            except OSError as exc:
                self._fail(exc, chunk_written=self._stream.writes > writes)
                raise BagError(f'{self.file}: {self.failure}') from None
            if self._stream.writes > writes:  # a chunk (holding every pending message) reached the OS
                self._pending.clear()
            self.bytes_written += len(data)
            self._start_ns = log_time_ns if self._start_ns is None else min(self._start_ns, log_time_ns)
            self._end_ns = max(self._end_ns, log_time_ns)

    @property
    def message_count(self) -> int:
        return sum(self.counts.values())

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Write an MCAP Metadata record ``name`` (string keys and values) now."""
        data = {str(k): str(v) for k, v in data.items()}
        with self._lock:
            self._check_open()
            try:
                self._writer.add_metadata(name, data)
            except OSError as exc:
                self._fail(exc, chunk_written=False)
                raise BagError(f'{self.file}: {self.failure}') from None

    def _fail(self, exc: OSError, *, chunk_written: bool) -> None:
        """Stop for good after a failed write: cut the partial record, account the open chunk as lost."""
        self.failure = f'write failed: {exc.strerror} (errno {exc.errno})' if exc.errno else f'write failed: {exc}'
        if not chunk_written:
            for topic, n in self._pending.items():
                self.counts[topic] -= n
                self.lost[topic] += n
        self._pending.clear()
        self._stream.cut_to_good()

    # ------------------------------------------------------------------ finalize

    def close(self, custom_data: Callable[[], Mapping[str, str]] | None = None) -> None:
        """Write the last chunk, the summary (indexes, statistics) and, for a folder, metadata.yaml.

        ``custom_data``: called after the file is finished (so it can see :attr:`lost`); its items
        are added to :attr:`custom_data` (metadata.yaml ``custom_data``). After a write failure
        (before or during close) the file keeps its complete chunks (see the class docstring);
        metadata.yaml is then written if the disk takes it, with the counts of what the file holds.
        """
        with self._lock:
            if self.closed:
                return
            if self.failure is None:
                writes = self._stream.writes
                try:
                    self._writer.finish()
                except OSError as exc:
                    self._fail(exc, chunk_written=self._stream.writes > writes)
                else:
                    self._pending.clear()
                    self._stream.close()
            self.closed = True
            if self.folder is not None:
                if custom_data is not None:
                    self.custom_data.update(custom_data())
                try:
                    self._write_metadata_yaml()
                except OSError as exc:
                    if self.failure is None:
                        self.failure = f'metadata.yaml not written: {exc}'

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _check_open(self) -> None:
        if self.closed:
            raise BagError(f'{self.file}: writer is closed')
        if self.failure is not None:
            raise BagError(f'{self.file}: writing stopped after an error ({self.failure})')

    def _write_metadata_yaml(self) -> None:
        start = self._start_ns or 0
        duration = max(0, self._end_ns - start) if self._start_ns is not None else 0
        count = self.message_count
        topics = []
        for name, (msg_type, qos, digest) in self._topics.items():
            topics.append(
                {
                    'topic_metadata': {
                        'name': name,
                        'type': msg_type,
                        'serialization_format': 'cdr',
                        'offered_qos_profiles': yaml.safe_load(qos) if qos else [],
                        'type_description_hash': digest,
                    },
                    'message_count': self.counts[name],
                }
            )
        info = {
            'rosbag2_bagfile_information': {
                'version': METADATA_VERSION,
                'storage_identifier': 'mcap',
                'duration': {'nanoseconds': duration},
                'starting_time': {'nanoseconds_since_epoch': start},
                'message_count': count,
                'topics_with_message_count': topics,
                'compression_format': '',
                'compression_mode': '',
                'relative_file_paths': [self.file.name],
                'files': [
                    {
                        'path': self.file.name,
                        'starting_time': {'nanoseconds_since_epoch': start},
                        'duration': {'nanoseconds': duration},
                        'message_count': count,
                    }
                ],
                'custom_data': {str(k): str(v) for k, v in self.custom_data.items()},
                'ros_distro': ROS_DISTRO,
            }
        }
        tmp = self.folder / 'metadata.yaml.tmp'
        tmp.write_text(yaml.safe_dump(info, sort_keys=False, default_flow_style=False), encoding='utf-8')
        tmp.replace(self.folder / 'metadata.yaml')


# ----------------------------------------------------------------------------- reading


def bag_file(path: str | Path) -> Path:
    """The ``.mcap`` file of a bag: the path itself, or the file listed in a folder's metadata.yaml."""
    path = Path(path)
    if path.is_file():
        return path
    if path.is_dir():
        meta = path / 'metadata.yaml'
        if meta.is_file():
            try:
                info = yaml.safe_load(meta.read_text(encoding='utf-8'))['rosbag2_bagfile_information']
                rel = info['relative_file_paths']
            except (yaml.YAMLError, KeyError, TypeError) as exc:
                raise BagError(f'{meta}: not a rosbag2 metadata file ({exc})') from None
            if len(rel) != 1:
                raise BagError(f'{path}: split bags ({len(rel)} files) are not supported')
            return path / Path(rel[0]).name
        files = sorted(path.glob('*.mcap'))
        if len(files) == 1:
            return files[0]
        raise BagError(f'{path}: expected one .mcap file in the bag folder, found {len(files)}')
    raise BagError(f'no bag at {path}')


#: What mcap and the decompressors it calls raise on damaged bytes: bad magic, a record cut short, a length
#: beyond the file (RecordLengthLimitExceeded) or beyond any index (OverflowError), a CRC mismatch (mcap's
#: CRCValidationError is a ValueError), text that is not UTF-8, bytes zstd cannot decompress.
_DAMAGE_ERRORS = (*_READ_ERRORS, OverflowError, ZstdError)
#: Reading a chunk can also raise lz4's error (a RuntimeError) when it does not decompress.
_CHUNK_ERRORS = (*_DAMAGE_ERRORS, RuntimeError)


def describe_exception(exc: BaseException) -> str:
    """``Type: text`` of an exception for a one-line error (``Type`` alone when it has no text)."""
    text = str(exc)
    return f'{type(exc).__name__}: {text}' if text else type(exc).__name__


def _open_reader(path: Path):
    """The file and mcap's seeking reader on it (header, summary, metadata; no record longer than the file)."""
    try:
        f = path.open('rb')
    except OSError as exc:
        raise BagError(f'cannot open {path}: {exc}') from None
    try:
        size = f.seek(0, io.SEEK_END)
        f.seek(0)
        return f, SeekingReader(f, validate_crcs=True, record_size_limit=size)
    except _DAMAGE_ERRORS as exc:
        f.close()
        raise BagError(f'{path}: not an MCAP file ({describe_exception(exc)})') from None


_MAGIC = b'\x89MCAP0\r\n'


def _check_finalized(file: Path) -> None:
    with file.open('rb') as f:
        size = f.seek(0, 2)
        f.seek(max(0, size - len(_MAGIC)))
        if size < 2 * len(_MAGIC) or f.read(len(_MAGIC)) != _MAGIC:
            raise BagError(f'{file}: not finalized (no footer: the recorder was killed?); use recover_messages')


def _read_summary(file: Path, f, reader) -> Summary:
    """The summary section of a finalized file, checked against the footer's summary CRC.

    The MCAP summary CRC covers the summary section and the footer up to the CRC field; mcap's
    readers check the chunk and data-section CRCs only, so this one is computed here (a footer
    CRC of 0 means the writer did not compute it). Raises :class:`BagError` naming the offsets.
    """
    size = f.seek(0, io.SEEK_END)
    footer_at = size - MAGIC_SIZE - FOOTER_SIZE
    try:
        f.seek(footer_at)
        footer = next(StreamReader(f, skip_magic=True, record_size_limit=size).records)
    except _DAMAGE_ERRORS as exc:
        raise BagError(f'{file}: footer at offset {footer_at} is unreadable ({describe_exception(exc)})') from None
    if not isinstance(footer, Footer):
        raise BagError(f'{file}: no footer record at offset {footer_at} (found {type(footer).__name__})')
    start = footer.summary_start
    if start == 0:
        raise BagError(f'{file}: no summary section (file not finalized; use recover_messages)')
    if not 2 * MAGIC_SIZE <= start <= footer_at:
        raise BagError(f'{file}: the footer at offset {footer_at} places the summary at offset {start}, out of range')
    if footer.summary_crc:
        f.seek(start)
        crc = zlib.crc32(f.read(size - MAGIC_SIZE - 4 - start))
        if crc != footer.summary_crc:
            raise BagError(
                f'{file}: summary section (offset {start} to {footer_at}) is corrupt: its CRC is {crc:#010x}, '
                f'the footer says {footer.summary_crc:#010x}'
            )
    try:
        summary = reader.get_summary()
    except _DAMAGE_ERRORS as exc:
        raise BagError(f'{file}: summary section at offset {start} is unreadable ({describe_exception(exc)})') from None
    if summary is None:
        raise BagError(f'{file}: no summary section (file not finalized; use recover_messages)')
    return summary


def _chunk_messages(file: Path, f, summary: Summary) -> Iterator[tuple[int, int, Message]]:
    """Every message of every chunk the summary indexes: ``(chunk file offset, index in chunk, message)``.

    Each chunk is read within the bytes its index gives, checked against the index (compression,
    sizes, times), decompressed and validated with mcap's chunk CRC check. Raises :class:`BagError`
    naming the chunk (index in file order, file offset) for a CRC mismatch, bytes that do not
    decompress, a record cut short or that is not a chunk, a chunk that disagrees with its index,
    or a message on a channel the summary does not declare.
    """
    count = len(summary.chunk_indexes)
    for i, index in enumerate(summary.chunk_indexes):
        where = f'chunk {i} of {count} at offset {index.chunk_start_offset}'
        try:
            f.seek(index.chunk_start_offset)
            raw = io.BytesIO(f.read(index.chunk_length))
            chunk = next(StreamReader(raw, skip_magic=True, emit_chunks=True).records)
            if not isinstance(chunk, Chunk):
                raise McapError(f'expected a chunk record, found {type(chunk).__name__}')
            recorded = (chunk.compression, len(chunk.data), chunk.uncompressed_size)
            indexed = (index.compression, index.compressed_size, index.uncompressed_size)
            recorded += (chunk.message_start_time, chunk.message_end_time)
            indexed += (index.message_start_time, index.message_end_time)
            if recorded != indexed:
                raise McapError(
                    f'compression, sizes and times {recorded} differ from its index in the summary {indexed}'
                )
            records = breakup_chunk(chunk, validate_crc=True)
        except _CHUNK_ERRORS as exc:
            raise BagError(f'{file}: {where} is corrupt ({describe_exception(exc)})') from None
        for k, rec in enumerate(records):
            if not isinstance(rec, Message):
                continue
            if rec.channel_id not in summary.channels:
                raise BagError(
                    f'{file}: {where} is corrupt (message at log time {rec.log_time} ns on channel '
                    f'{rec.channel_id}, which the summary does not declare)'
                )
            yield index.chunk_start_offset, k, rec


def bag_info(path: str | Path) -> BagInfo:
    """Topics, types, per-topic counts and times of a finalized bag, from its CRC-checked summary.

    Raises :class:`BagError` for an unfinished file or a damaged header, footer or summary.
    """
    file = bag_file(path)
    _check_finalized(file)
    f, reader = _open_reader(file)
    with f:
        summary = _read_summary(file, f, reader)
        try:
            header = reader.get_header()
        except _DAMAGE_ERRORS as exc:
            raise BagError(f'{file}: header at offset {MAGIC_SIZE} is unreadable ({describe_exception(exc)})') from None
        if summary.statistics is None:
            raise BagError(f'{file}: the summary section has no statistics record')
        stats = summary.statistics
        topics = {}
        for cid, ch in summary.channels.items():
            schema = summary.schemas.get(ch.schema_id)
            topics[ch.topic] = TopicInfo(
                name=ch.topic,
                msg_type=schema.name if schema else '',
                message_count=int(stats.channel_message_counts.get(cid, 0)),
                offered_qos_profiles=ch.metadata.get('offered_qos_profiles', ''),
                type_hash=ch.metadata.get('topic_type_hash', ''),
            )
        compression = {ci.compression for ci in summary.chunk_indexes} or {''}
        try:
            metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        except _DAMAGE_ERRORS:
            metadata = {}
        return BagInfo(
            path=file,
            topics=topics,
            message_count=int(stats.message_count),
            start_ns=int(stats.message_start_time),
            end_ns=int(stats.message_end_time),
            chunk_count=int(stats.chunk_count),
            compression=','.join(sorted(compression)),
            profile=header.profile,
            metadata=metadata,
        )


def read_raw(
    path: str | Path, topics: Iterable[str] | None = None, *, allow_truncated: bool = False
) -> dict[str, list[RawMessage]]:
    """Per topic, the recorded messages in log-time order as :class:`RawMessage` (exact bytes).

    Every declared topic is a key, also when it has no message. The summary is checked against its
    CRC and every chunk against its index and its CRC (all chunks, also those without a wanted
    topic); a damaged file raises :class:`BagError` naming the chunk (index, file offset) or the
    summary. Messages of equal log time keep their file order. ``allow_truncated``: a file without
    its footer is read with :func:`read_unfinished` instead of raising.
    """
    file = bag_file(path)
    if allow_truncated and not is_finalized(file):
        return read_unfinished(file, topics).messages
    _check_finalized(file)
    f, reader = _open_reader(file)
    wanted = None if topics is None else set(topics)
    out: dict[str, list[RawMessage]] = {}
    with f:
        summary = _read_summary(file, f, reader)
        for ch in summary.channels.values():
            if wanted is None or ch.topic in wanted:
                out.setdefault(ch.topic, [])
        if summary.chunk_indexes:
            found = []
            for offset, k, msg in _chunk_messages(file, f, summary):
                topic = summary.channels[msg.channel_id].topic
                if wanted is None or topic in wanted:
                    found.append((msg.log_time, offset, k, topic, msg))
            found.sort(key=lambda item: item[:3])
            messages = ((topic, msg) for *_, topic, msg in found)
        else:  # no chunk index: messages outside chunks, read front to back (data-section CRC validated)
            messages = _unindexed_messages(file, f, wanted)
        for topic, msg in messages:
            out.setdefault(topic, []).append(RawMessage(msg.log_time, msg.publish_time, msg.data))
    return out


def _unindexed_messages(file: Path, f, wanted: set[str] | None) -> Iterator[tuple[str, Message]]:
    size = f.seek(0, io.SEEK_END)
    f.seek(0)
    reader = NonSeekingReader(f, validate_crcs=True, record_size_limit=size)
    try:
        for _, channel, msg in reader.iter_messages(topics=wanted, log_time_order=True):
            yield channel.topic, msg
    except _CHUNK_ERRORS as exc:
        raise BagError(f'{file}: data section is corrupt ({describe_exception(exc)})') from None


def _schema_types(path: Path) -> dict[str, str]:
    """Per topic, the schema name (``pkg/msg/Type``) its channel declares in the CRC-checked summary."""
    _check_finalized(path)
    f, reader = _open_reader(path)
    with f:
        summary = _read_summary(path, f, reader)
        types = {}
        for ch in summary.channels.values():
            schema = summary.schemas.get(ch.schema_id)
            if schema is None:
                raise BagError(f'{path}: channel {ch.topic!r} refers to schema {ch.schema_id}, which the summary lacks')
            types[ch.topic] = schema.name
        return types


def read_bag(
    path: str | Path, topics: Iterable[str] | None = None, *, allow_truncated: bool = False
) -> dict[str, list[tuple[int, Any]]]:
    """Per topic, ``(log_time_ns, message)`` in log-time order; messages deserialized with rclpy.

    Message classes come from the schema names (``pkg/msg/Type``) and must be importable. A type
    that is not, or bytes that are not valid CDR for it, raise :class:`BagError` naming the topic
    (and the message's log time). ``allow_truncated``: as in :func:`read_raw`.
    """
    from rclpy.serialization import deserialize_message

    file = bag_file(path)
    if allow_truncated and not is_finalized(file):
        unfinished = read_unfinished(file, topics)
        types, raw = unfinished.types, unfinished.messages
    else:
        types = _schema_types(file)
        raw = read_raw(file, topics)
    out: dict[str, list[tuple[int, Any]]] = {}
    for topic, msgs in raw.items():
        try:
            cls = message_class(types[topic])
        except LookupError as exc:  # DefinitionError (not importable) or a topic without a schema
            raise BagError(f'{file}: topic {topic}: no message class ({exc})') from None
        decoded = out[topic] = []
        for m in msgs:
            try:
                decoded.append((m.log_time_ns, deserialize_message(m.data, cls)))
            except (RuntimeError, ValueError) as exc:  # rclpy raises RMWError, a RuntimeError, for bad CDR
                raise BagError(
                    f'{file}: {topic} message at log time {m.log_time_ns} ns does not deserialize as '
                    f'{types[topic]} ({describe_exception(exc)})'
                ) from None
    return out


def contract_topic_name(key: str, namespace: str = '/') -> str:
    """Fully qualified name of contract topic ``key`` under ``namespace`` (absolute names stay as they are)."""
    from nonplanar_msgs_py import topic

    name = topic(key).name
    if name.startswith('/'):
        return name
    ns = '/' + namespace.strip('/') if namespace.strip('/') else ''
    return f'{ns}/{name}'


def read_contract(
    path: str | Path, codecs: Mapping[str, Any], namespace: str = '/', *, allow_truncated: bool = False
) -> dict[str, list[tuple[int, Any]]]:
    """Per contract key, ``(log_time_ns, codec value)`` in log-time order, decoded with ``codecs[key].from_msg``.

    ``codecs`` maps contract keys to codec classes (e.g. ``{'odom': OdometryState}``); topic names
    are resolved under ``namespace``. A key absent from the bag gives an empty list. A message the
    codec rejects raises :class:`BagError` naming the topic, its log time and the codec's reason
    (the field). ``allow_truncated``: as in :func:`read_raw`.
    """
    from nonplanar_msgs_py import CodecError

    names = {key: contract_topic_name(key, namespace) for key in codecs}
    msgs = read_bag(path, topics=names.values(), allow_truncated=allow_truncated)
    out: dict[str, list[tuple[int, Any]]] = {}
    for key, name in names.items():
        values = out[key] = []
        for t, m in msgs.get(name, []):
            try:
                values.append((t, codecs[key].from_msg(m)))
            except CodecError as exc:
                raise BagError(f'{bag_file(path)}: {name} message at log time {t} ns: {exc}') from None
    return out


@dataclass(frozen=True)
class RecoveredBag:
    """What a damaged/unfinished file still holds: messages in file order, and why reading stopped."""

    messages: dict[str, list[RawMessage]]
    types: dict[str, str]
    error: str | None
    finalized: bool

    @property
    def message_count(self) -> int:
        return sum(len(v) for v in self.messages.values())


def recover_messages(path: str | Path) -> RecoveredBag:
    """Read a possibly truncated MCAP file front to back until the first damaged record.

    Uses mcap's non-seeking reader (no summary or index needed; chunk CRCs validated), so a
    recording cut short by SIGKILL yields every message of its complete chunks; a chunk that fails
    its CRC or does not decompress ends the read before any of its messages. ``error`` says what
    stopped the read (None if the file ended cleanly with its footer).
    """
    file = bag_file(path)
    messages: dict[str, list[RawMessage]] = {}
    types: dict[str, str] = {}
    error = None
    with file.open('rb') as f:
        size = f.seek(0, io.SEEK_END)
        f.seek(0)
        reader = NonSeekingReader(f, validate_crcs=True, record_size_limit=size)
        try:
            for schema, channel, msg in reader.iter_messages(log_time_order=False):
                types.setdefault(channel.topic, schema.name if schema else '')
                messages.setdefault(channel.topic, []).append(RawMessage(msg.log_time, msg.publish_time, msg.data))
        except _CHUNK_ERRORS as exc:
            error = describe_exception(exc)
        size = f.seek(0, 2)
        f.seek(max(0, size - len(_MAGIC)))
        finalized = error is None and f.read(len(_MAGIC)) == _MAGIC
    return RecoveredBag(messages=messages, types=types, error=error, finalized=finalized)


#: Bytes of a record's opcode and length prefix (MCAP).
_RECORD_PREFIX = 1 + 8


@dataclass(frozen=True)
class UnfinishedBag:
    """What a file without its footer holds: every complete record, and where the file ends."""

    messages: dict[str, list[RawMessage]]  #: per topic, in log-time order (every declared topic is a key)
    types: dict[str, str]  #: per topic, the schema name (``pkg/msg/Type``)
    truncated: str  #: where and how the file ends ('' when it ends with its footer)
    complete_bytes: int  #: file offset after the last complete record
    chunks: int  #: complete chunks read

    @property
    def message_count(self) -> int:
        return sum(len(v) for v in self.messages.values())


@dataclass(frozen=True)
class BagState:
    """Per topic the message count, and where a file without its footer ends ('' for a finalized one)."""

    topics: dict[str, int]
    truncated: str


def is_finalized(path: str | Path) -> bool:
    """True when the bag's file ends with the MCAP magic (its footer was written)."""
    file = bag_file(path)
    try:
        _check_finalized(file)
    except BagError:
        return False
    return True


def _cut_record(f, end: int, size: int) -> str | None:
    """How the record at file offset ``end`` is cut off by the end of the file, or None if it is not."""
    f.seek(end)
    prefix = f.read(_RECORD_PREFIX)
    if not prefix:
        return 'ends after a complete record'
    if len(prefix) < _RECORD_PREFIX:
        return f'ends {len(prefix)} bytes into the prefix of a record at offset {end}'
    opcode, length = struct.unpack('<BQ', prefix)
    if end + _RECORD_PREFIX + length <= size:
        return None
    try:
        kind = Opcode(opcode).name.lower().replace('_', ' ')
    except ValueError:
        kind = f'opcode {opcode:#04x}'
    return f'ends inside a {kind} record at offset {end} ({size - end} of its {_RECORD_PREFIX + length} bytes)'


def read_unfinished(path: str | Path, topics: Iterable[str] | None = None) -> UnfinishedBag:
    """Read a file without its footer (recorder killed, file cut short) up to its last complete record.

    mcap's stream reader walks the records front to back (no summary or index needed); every
    complete chunk is checked against its CRC. A record that the end of the file cuts short ends
    the read (``truncated`` says where); damage in the complete part (a chunk failing its CRC or not
    decompressing, a bad magic, a record that is not MCAP) raises :class:`BagError` naming the
    offset, as in a finalized file.
    """
    file = bag_file(path)
    wanted = None if topics is None else set(topics)
    channels: dict[int, str] = {}
    schemas: dict[int, str] = {}
    types: dict[str, str] = {}
    found: list[tuple[int, int, str, Message]] = []
    chunks, truncated = 0, ''
    try:
        f = file.open('rb')
    except OSError as exc:
        raise BagError(f'cannot open {file}: {exc}') from None
    with f:
        size = f.seek(0, io.SEEK_END)
        f.seek(0)
        records = StreamReader(f, emit_chunks=True).records
        end = MAGIC_SIZE
        footer_seen = False

        def take(rec) -> None:
            if isinstance(rec, Schema):
                schemas[rec.id] = rec.name
            elif isinstance(rec, Channel):
                channels[rec.id] = rec.topic
                types.setdefault(rec.topic, schemas.get(rec.schema_id, ''))
            elif isinstance(rec, Message):
                topic = channels.get(rec.channel_id)
                if topic is None:
                    raise McapError(f'message at log time {rec.log_time} ns on undeclared channel {rec.channel_id}')
                if wanted is None or topic in wanted:
                    found.append((rec.log_time, len(found), topic, rec))

        while True:
            try:
                rec = next(records)
            except StopIteration:
                break
            except _CHUNK_ERRORS as exc:
                if footer_seen:
                    raise BagError(
                        f'{file}: the magic after the footer at offset {end} is corrupt ({describe_exception(exc)})'
                    ) from None
                cut = _cut_record(f, end, size)
                if cut is None:
                    raise BagError(f'{file}: record at offset {end} is corrupt ({describe_exception(exc)})') from None
                truncated = f'{file.name} ({size} bytes) has no footer and {cut}'
                break
            try:
                if isinstance(rec, Chunk):
                    for inner in breakup_chunk(rec, validate_crc=True):
                        take(inner)
                    chunks += 1
                else:
                    footer_seen = isinstance(rec, Footer)
                    take(rec)
            except _CHUNK_ERRORS as exc:
                raise BagError(f'{file}: chunk at offset {end} is corrupt ({describe_exception(exc)})') from None
            end = f.tell()
    out: dict[str, list[RawMessage]] = {t: [] for t in types if wanted is None or t in wanted}
    for _, _, topic, msg in sorted(found, key=lambda item: item[:2]):
        out[topic].append(RawMessage(msg.log_time, msg.publish_time, msg.data))
    return UnfinishedBag(out, types, truncated, end, chunks)


def bag_state(path: str | Path) -> BagState:
    """Per topic the message count (summary of a finalized bag, else :func:`read_unfinished`), and the truncation."""
    file = bag_file(path)
    if is_finalized(file):
        return BagState({name: t.message_count for name, t in bag_info(file).topics.items()}, '')
    unfinished = read_unfinished(file)
    return BagState({name: len(msgs) for name, msgs in unfinished.messages.items()}, unfinished.truncated)
