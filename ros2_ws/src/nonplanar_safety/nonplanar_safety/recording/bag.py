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

Reading: :func:`read_bag` (decoded rclpy messages per topic, in log-time order),
:func:`read_contract` (per contract key, decoded through the codecs),
:func:`read_raw` (bytes and both timestamps), :func:`bag_info` (summary: topics, types, counts,
times), :func:`recover_messages` (a file cut short: every message up to the damage).
Timestamps are integer nanoseconds.
"""

from __future__ import annotations

import struct
import threading
from collections import defaultdict
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import yaml
from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader, make_reader
from mcap.writer import CompressionType, IndexType, Writer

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
    """File wrapper for mcap's Writer: every write (a whole chunk, its indexes, ...) reaches the OS at once."""

    def __init__(self, path: Path):
        self._f = path.open('xb')

    def write(self, data) -> int:
        n = self._f.write(data)
        self._f.flush()
        return n

    def tell(self) -> int:
        return self._f.tell()

    def flush(self) -> None:
        self._f.flush()

    def close(self) -> None:
        self._f.close()


class BagWriter:
    """Writes raw CDR messages into a rosbag2-compatible MCAP file (thread-safe).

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
            self._writer.add_message(
                channel_id=cid,
                log_time=log_time_ns,
                data=bytes(data),
                publish_time=log_time_ns if publish_time_ns is None else int(publish_time_ns),
            )
            self.counts[topic] += 1
            self.bytes_written += len(data)
            self._start_ns = log_time_ns if self._start_ns is None else min(self._start_ns, log_time_ns)
            self._end_ns = max(self._end_ns, log_time_ns)

    @property
    def message_count(self) -> int:
        return sum(self.counts.values())

    # ------------------------------------------------------------------ finalize

    def close(self) -> None:
        """Write the last chunk, the summary (indexes, statistics) and, for a folder, metadata.yaml."""
        with self._lock:
            if self.closed:
                return
            self.closed = True
            try:
                self._writer.finish()
            finally:
                self._stream.close()
            if self.folder is not None:
                self._write_metadata_yaml()

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _check_open(self) -> None:
        if self.closed:
            raise BagError(f'{self.file}: writer is closed')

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
                'custom_data': {},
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


def _open_reader(path: Path):
    try:
        f = path.open('rb')
    except OSError as exc:
        raise BagError(f'cannot open {path}: {exc}') from None
    try:
        return f, make_reader(f)
    except _READ_ERRORS as exc:
        f.close()
        raise BagError(f'{path}: not an MCAP file ({exc})') from None


_MAGIC = b'\x89MCAP0\r\n'


def _check_finalized(file: Path) -> None:
    with file.open('rb') as f:
        size = f.seek(0, 2)
        f.seek(max(0, size - len(_MAGIC)))
        if size < 2 * len(_MAGIC) or f.read(len(_MAGIC)) != _MAGIC:
            raise BagError(f'{file}: not finalized (no footer: the recorder was killed?); use recover_messages')


def bag_info(path: str | Path) -> BagInfo:
    """Topics, types, per-topic counts and times of a finalized bag (raises :class:`BagError` if unfinished)."""
    file = bag_file(path)
    _check_finalized(file)
    f, reader = _open_reader(file)
    with f:
        try:
            header = reader.get_header()
            summary = reader.get_summary()
        except _READ_ERRORS as exc:
            raise BagError(f'{file}: unreadable MCAP ({exc})') from None
        if summary is None or summary.statistics is None:
            raise BagError(f'{file}: no summary section (file not finalized; use recover_messages)')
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
        except _READ_ERRORS:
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


def read_raw(path: str | Path, topics: Iterable[str] | None = None) -> dict[str, list[RawMessage]]:
    """Per topic, the recorded messages in log-time order as :class:`RawMessage` (exact bytes).

    Every declared topic is a key, also when it has no message.
    """
    file = bag_file(path)
    _check_finalized(file)
    f, reader = _open_reader(file)
    wanted = None if topics is None else set(topics)
    out: dict[str, list[RawMessage]] = {}
    with f:
        try:
            summary = reader.get_summary()
            if summary is not None:
                for ch in summary.channels.values():
                    if wanted is None or ch.topic in wanted:
                        out.setdefault(ch.topic, [])
            for _, channel, msg in reader.iter_messages(topics=wanted, log_time_order=True):
                out.setdefault(channel.topic, []).append(RawMessage(msg.log_time, msg.publish_time, msg.data))
        except _READ_ERRORS as exc:
            raise BagError(f'{file}: unreadable MCAP ({exc}); for a file cut short use recover_messages') from None
    return out


def _schema_types(path: Path) -> dict[str, str]:
    f, reader = _open_reader(path)
    with f:
        summary = reader.get_summary()
        if summary is None:
            raise BagError(f'{path}: no summary section (file not finalized; use recover_messages)')
        return {ch.topic: summary.schemas[ch.schema_id].name for ch in summary.channels.values()}


def read_bag(path: str | Path, topics: Iterable[str] | None = None) -> dict[str, list[tuple[int, Any]]]:
    """Per topic, ``(log_time_ns, message)`` in log-time order; messages deserialized with rclpy.

    Message classes come from the schema names (``pkg/msg/Type``) and must be importable.
    """
    from rclpy.serialization import deserialize_message

    file = bag_file(path)
    types = _schema_types(file)
    out: dict[str, list[tuple[int, Any]]] = {}
    for topic, msgs in read_raw(file, topics).items():
        cls = message_class(types[topic])
        out[topic] = [(m.log_time_ns, deserialize_message(m.data, cls)) for m in msgs]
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
    path: str | Path, codecs: Mapping[str, Any], namespace: str = '/'
) -> dict[str, list[tuple[int, Any]]]:
    """Per contract key, ``(log_time_ns, codec value)`` in log-time order, decoded with ``codecs[key].from_msg``.

    ``codecs`` maps contract keys to codec classes (e.g. ``{'odom': OdometryState}``); topic names
    are resolved under ``namespace``. A key absent from the bag gives an empty list. A malformed
    message raises the codec's ``CodecError`` (the message names the field).
    """
    names = {key: contract_topic_name(key, namespace) for key in codecs}
    msgs = read_bag(path, topics=names.values())
    return {key: [(t, codecs[key].from_msg(m)) for t, m in msgs.get(name, [])] for key, name in names.items()}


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

    Uses mcap's non-seeking reader (no summary or index needed), so a recording cut short by
    SIGKILL yields every message of its complete chunks. ``error`` says what stopped the read
    (None if the file ended cleanly with its footer).
    """
    file = bag_file(path)
    messages: dict[str, list[RawMessage]] = {}
    types: dict[str, str] = {}
    error = None
    with file.open('rb') as f:
        reader = NonSeekingReader(f, validate_crcs=True)
        try:
            for schema, channel, msg in reader.iter_messages(log_time_order=False):
                types.setdefault(channel.topic, schema.name if schema else '')
                messages.setdefault(channel.topic, []).append(RawMessage(msg.log_time, msg.publish_time, msg.data))
        except _READ_ERRORS as exc:
            error = f'{type(exc).__name__}: {exc}'
        size = f.seek(0, 2)
        f.seek(max(0, size - len(_MAGIC)))
        finalized = error is None and f.read(len(_MAGIC)) == _MAGIC
    return RecoveredBag(messages=messages, types=types, error=error, finalized=finalized)
