"""Recorder: every topic of the graph, exact CDR bytes, into a rosbag2-compatible MCAP bag.

In-process::

    with Recorder('out/run', node=node) as rec:   # or Recorder('out/run.mcap', context=ctx)
        ... spin the node's executor ...
    # closed: summary, indexes and metadata.yaml written

Standalone (installed as ``nonplanar-record`` and ``recorder_node``)::

    nonplanar-record -o out/run.mcap [--topics odom imu /clock ...] [--all] [--zstd] \
        [--chunk-size BYTES] [--depth N] [--max-queue-bytes B] [--discovery-period S] \
        [--ros-args -r __ns:=/ego ...]

Subscriptions are raw (``raw=True``: the CDR bytes as they came off the wire, what rosbag2
stores). Topics: the contract's TOPICS by default (names resolved in the node's namespace,
each with its contract reliability/durability, so transient-local topics deliver the latched
sample to a late recorder), or a given list (contract keys or topic names), and with
``discover_all`` every topic seen in the graph (checked every ``discovery_period_s``, QoS adapted
to the offers the way rosbag2 does: reliable / transient-local only if every publisher offers it).
The history depth of the recorder's subscriptions is ``depth`` (default 10000, larger than the
contract's) so that bursts queue instead of being overwritten.

log_time = receive time on the node clock (simulation time with ``use_sim_time``);
publish_time = the message's ``header.stamp`` when the type starts with a ``std_msgs/Header``
(read from the CDR bytes, no deserialization), else the log time. Each subscription callback
also takes up to ``TAKE_BATCH`` messages already waiting in DDS (measured: 15,000 instead of
4,000 messages/s with one executor round per message, load average 7 on 2 cores), and a
writer thread does the MCAP work so that the executor only queues bytes (at most
``max_queue_bytes``).

Nothing is lost silently. Lost messages are counted per topic and cause (:class:`LossReport`):
``dds`` = gaps in the publishers' DDS sequence numbers (a reader history overwritten before the
recorder took it, a publisher dropping unacknowledged samples; :class:`SequenceTracker`),
``queue`` = writer queue full, ``write`` = disk full or I/O error, ``stop`` = still waiting at
the stop. While recording they are warned about (at most every ``WARN_PERIOD_S``); at the end
they are logged as one ERROR line and written into the bag: MCAP Metadata record
``nonplanar_recorder`` and, for a bag folder, metadata.yaml ``custom_data``
``nonplanar_recorder.<key>``, with the keys of :meth:`LossReport.metadata` (``lost_total``,
``lost_per_topic``, ``lost_dds``, ``lost_queue``, ``lost_write``, ``lost_stop``, ``lost_exact``,
``lost_inexact_topics``, ``max_delay_s``; string values, JSON objects keyed by topic name;
metadata.yaml also gets ``nonplanar_recorder.failure`` when writing failed).

Stopping (:meth:`Recorder.close`, SIGINT / SIGTERM in :func:`main`): nothing published after the
stop is recorded; what DDS holds from before it is recorded for ``STOP_TAKE_BUDGET_S``, then
counted for ``STOP_COUNT_BUDGET_S``; the writer thread gets ``STOP_FLUSH_BUDGET_S``; then the
bag is finalized and :func:`main` prints the per-topic counts. A second signal cuts the budgets
short. A write failure (disk full) logs one ERROR, stops the writing, keeps the complete chunks.
Exit codes of :func:`main`: ``EXIT_OK`` 0 nothing lost, ``EXIT_LOST`` 1 messages lost (counted,
or the count at the stop cut short), ``EXIT_USAGE`` 2 bad arguments or output,
``EXIT_WRITE_FAILED`` 3 writing failed.
"""

from __future__ import annotations

import argparse
import datetime
import json
import queue
import signal
import struct
import sys
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from ..cli.cliutil import ArgumentParser, asks_for_help
from .bag import BagError, BagWriter
from .rosbag2_format import DefinitionError, has_header, message_class, type_name_of

# rclpy and the contract (nonplanar_msgs_py: numpy and the message packages) are imported where they are used:
# `nonplanar-record --help` answers without them.
if TYPE_CHECKING:
    from rclpy.qos import QoSProfile

__all__ = [
    'Recorder',
    'RecordedTopic',
    'SequenceTracker',
    'LossReport',
    'main',
    'DEFAULT_DEPTH',
    'DEFAULT_MAX_QUEUE_BYTES',
    'LOSS_METADATA',
    'EXIT_OK',
    'EXIT_LOST',
    'EXIT_USAGE',
    'EXIT_WRITE_FAILED',
]

#: History depth of the recorder's subscriptions (reliability and durability follow the contract).
#: Measured: at 6 kHz of small messages plus a 0.63 MB patch at 100 Hz the executor lags up to 0.2 s
#: (~430 samples per topic) and depth 1000 lost samples on this loaded 2-core machine, 2000 did not.
#: Memory is only used while the recorder lags.
DEFAULT_DEPTH = 10000
_STOP = object()
#: Bytes the writer thread may have queued; a message beyond is dropped (and counted) instead of growing memory.
DEFAULT_MAX_QUEUE_BYTES = 256 * 1024 * 1024
#: At the stop, time spent recording what DDS still holds from before the stop [s].
STOP_TAKE_BUDGET_S = 0.3
#: Then time spent counting (taking, not writing) what is still left from before the stop [s].
STOP_COUNT_BUDGET_S = 0.2
#: Then time the writer thread gets to write what is queued [s]; the rest is counted, not written.
STOP_FLUSH_BUDGET_S = 0.3
#: A message taken later than this after it was published makes the recorder warn that it lags [s].
LAG_WARN_S = 1.0
#: Minimum time between two live loss / lag warnings [s].
WARN_PERIOD_S = 5.0
#: Messages taken per subscription callback (the first from the executor, the rest straight from DDS).
TAKE_BATCH = 256
#: Sequence streams tracked per topic (one per publisher; see SequenceTracker).
MAX_STREAMS = 64
#: Name of the MCAP Metadata record with the loss accounting; metadata.yaml custom_data keys are
#: ``LOSS_METADATA + '.' + key``.
LOSS_METADATA = 'nonplanar_recorder'
#: Exit codes of :func:`main`.
EXIT_OK, EXIT_LOST, EXIT_USAGE, EXIT_WRITE_FAILED = 0, 1, 2, 3
_LOSS_KINDS = ('dds', 'queue', 'write', 'stop')


class SequenceTracker:
    """Messages lost before the recorder took them, from DDS publication sequence numbers.

    Every DDS writer numbers its samples 1, 2, 3, ...; a jump from ``a`` to ``b > a + 1`` between
    two samples the recorder took from the same publisher means ``b - a - 1`` samples were dropped
    on the way (overwritten in the recorder's keep-last reader history, dropped from the
    publisher's history before delivery, lost by a best-effort transport). rclpy 7.1.6's message
    info has no publisher id, so each sample continues the stream whose last number is the
    largest one below it, and a number below every stream's starts a new stream (a new or
    restarted publisher). With one publisher per topic the count is exact; with several
    publishers whose numbers interleave it is an estimate (:attr:`exact` False once a second
    stream appeared). The first sample of a stream is not a loss (a late joiner misses what was
    published before it subscribed). Without loss the count is 0 however the numbers interleave:
    each publisher's previous number is then always the largest stream number below its next one.
    """

    __slots__ = ('_last', 'lost', 'untracked', 'streams_seen')

    def __init__(self) -> None:
        self._last: list[int] = []
        self.lost = 0
        self.untracked = 0  # samples without a sequence number
        self.streams_seen = 0

    @property
    def exact(self) -> bool:
        return self.streams_seen <= 1 and self.untracked == 0

    def observe(self, seq: int | None, publishers: Callable[[], int] | None = None) -> int:
        """Account one taken sample; returns the number of samples lost just before it.

        ``publishers``: the number of publishers now matched (asked only when the sample would be a
        gap): while there are more publishers than streams, a sample that does not continue a
        stream is taken as the first one seen from a publisher that joined (no loss counted), so a
        second publisher joining mid-recording is not mistaken for a gap.
        """
        if seq is None or seq <= 0:
            self.untracked += 1
            return 0
        last = self._last
        best = -1
        for i, v in enumerate(last):
            if v < seq and (best < 0 or v > last[best]):
                best = i
        gap = seq - last[best] - 1 if best >= 0 else 0
        if best < 0 or (gap and publishers is not None and len(last) < publishers()):
            if len(last) >= MAX_STREAMS:
                last.remove(min(last))
            last.append(seq)
            self.streams_seen += 1
            return 0
        last[best] = seq
        self.lost += gap
        return gap


@dataclass(frozen=True)
class LossReport:
    """Messages the recorder subscribed to that are not in the bag, per topic and cause.

    * ``dds``: gaps in the publishers' sequence numbers (dropped before the recorder took them);
    * ``queue``: dropped because the writer queue was full (``max_queue_bytes``);
    * ``write``: taken but not in the file because writing failed (disk full, I/O error);
    * ``stop``: published before the stop and still waiting in DDS, or queued for the writer
      beyond the stop budget (counted, not written).

    ``inexact``: topics whose ``dds`` count is an estimate (several publishers, or samples without
    a sequence number; see :class:`SequenceTracker`). ``max_delay_s``: the largest delay seen
    between a message's publication (source timestamp) and the recorder taking it, per topic.
    """

    dds: dict[str, int]
    queue: dict[str, int]
    write: dict[str, int]
    stop: dict[str, int]
    inexact: tuple[str, ...]
    max_delay_s: dict[str, float]
    stop_count_complete: bool = True  # False when the stop budget ran out before DDS was empty

    @property
    def per_topic(self) -> dict[str, int]:
        names = set(self.dds) | set(self.queue) | set(self.write) | set(self.stop)
        return {n: sum(getattr(self, k).get(n, 0) for k in _LOSS_KINDS) for n in sorted(names)}

    @property
    def total(self) -> int:
        return sum(self.per_topic.values())

    def metadata(self) -> dict[str, str]:
        """The ``nonplanar_recorder`` metadata (string values; JSON objects keyed by topic name)."""
        per_topic = self.per_topic
        return {
            'lost_total': str(self.total),
            'lost_per_topic': json.dumps(per_topic, sort_keys=True),
            **{f'lost_{k}': json.dumps(getattr(self, k), sort_keys=True) for k in _LOSS_KINDS},
            'lost_exact': 'true' if not self.inexact and self.stop_count_complete else 'false',
            'lost_inexact_topics': json.dumps(list(self.inexact)),
            'max_delay_s': json.dumps({k: round(v, 6) for k, v in sorted(self.max_delay_s.items())}),
        }

    def summary(self) -> str:
        """One line: total and per topic with causes (for the log)."""
        parts = []
        for name, n in self.per_topic.items():
            if n:
                causes = ', '.join(f'{k} {getattr(self, k)[name]}' for k in _LOSS_KINDS if getattr(self, k).get(name))
                parts.append(f'{name} {n} ({causes})')
        note = '' if self.stop_count_complete else '; the count at the stop was cut short: more may have been in DDS'
        est = f'; estimated for {", ".join(self.inexact)}' if self.inexact else ''
        return f'lost {self.total} messages: ' + '; '.join(parts) + est + note


@dataclass
class RecordedTopic:
    """One subscribed topic."""

    name: str  # fully resolved
    msg_type: str  # pkg/msg/Type
    qos: QoSProfile  # what the recorder requested
    header_stamp: bool  # publish_time from header.stamp
    offer_fallback: QoSProfile  # offered_qos_profiles when no publisher is known (the contract's QoS)
    subscription: object = None
    received: int = 0
    offers: list | None = None  # publishers' QoS seen at the first message (offered_qos_profiles)
    sequence: SequenceTracker = field(default_factory=SequenceTracker)
    lost_queue: int = 0
    lost_write: int = 0
    lost_stop: int = 0
    max_delay_ns: int = 0

    def publisher_count(self) -> int:
        """Publishers matched now (0 once the subscription is gone)."""
        try:
            return self.subscription.get_publisher_count() if self.subscription is not None else 0
        except Exception:  # destroyed meanwhile
            return 0


def _stamp_from_cdr(data: bytes) -> int | None:
    """header.stamp [ns] of a CDR message whose first field is std_msgs/Header (None if unreadable)."""
    if len(data) < 12 or data[0] != 0:
        return None
    fmt = '<iI' if data[1] & 1 else '>iI'  # encapsulation 0x0001 / 0x0003 little endian, 0x0000 big endian
    sec, nsec = struct.unpack_from(fmt, data, 4)
    if sec < 0 or nsec >= 1_000_000_000:
        return None
    return sec * 1_000_000_000 + nsec


def _subscription_qos(base: QoSProfile, depth: int) -> QoSProfile:
    from rclpy.qos import HistoryPolicy, QoSProfile

    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=max(int(base.depth), int(depth)),
        reliability=base.reliability,
        durability=base.durability,
    )


class Recorder:
    """Records topics of a ROS graph into a bag (see the module docstring).

    Args:
        output: ``*.mcap`` file or bag folder (see :class:`~.bag.BagWriter`).
        node: node to subscribe with (the caller spins it); None creates one (``node_name``, in
            ``context``) that the caller spins via :attr:`node` and that :meth:`close` destroys.
        topics: contract keys and/or topic names; None = every topic of the contract.
        discover_all: also record every other topic that appears in the graph.
        discovery_period_s: graph check period [s] (wall timer) for ``discover_all`` and for
            listed names whose type is not in the contract.
        depth: history depth of the recorder's subscriptions (>= the contract's).
        chunk_size, compression: MCAP chunking (bytes) and ``'none'``/``'zstd'``.
        writer_thread: write in a background thread (True) or inside the callbacks (False).
        max_queue_bytes: payload bytes the writer thread may have queued; beyond, a message is
            dropped and counted (``queue`` in :attr:`loss`).

    Losses are counted per topic and cause (:class:`LossReport`, :attr:`loss`), warned about while
    recording (at most every ``WARN_PERIOD_S``), logged as one ERROR line and written into the bag
    (Metadata record ``nonplanar_recorder``, metadata.yaml ``custom_data``) by :meth:`close`.
    A write failure (disk full) stops the writing for good: one ERROR line, :attr:`failure` set,
    every later message counted as ``write`` loss; the file keeps its complete chunks.
    """

    def __init__(
        self,
        output: str | Path,
        *,
        node=None,
        context=None,
        node_name: str = 'recorder',
        namespace: str | None = None,
        topics: Iterable[str] | None = None,
        discover_all: bool = False,
        discovery_period_s: float = 1.0,
        depth: int = DEFAULT_DEPTH,
        chunk_size: int = 1024 * 1024,
        compression: str = 'none',
        writer_thread: bool = True,
        max_queue_bytes: int = DEFAULT_MAX_QUEUE_BYTES,
    ):
        if int(depth) < 1:
            raise ValueError(f'depth must be >= 1, got {depth}')
        if int(max_queue_bytes) < 1:
            raise ValueError(f'max_queue_bytes must be >= 1, got {max_queue_bytes}')
        if not discovery_period_s > 0:
            raise ValueError(f'discovery_period_s must be > 0, got {discovery_period_s}')
        import rclpy
        from rclpy.clock import Clock, ClockType

        from nonplanar_msgs_py import TOPICS

        self.writer = BagWriter(output, chunk_size=chunk_size, compression=compression)  # fails before a node exists
        self._owns_node = node is None
        if node is None:
            node = rclpy.create_node(node_name, namespace=namespace, context=context)
        self.node = node
        self.depth = int(depth)
        self.topics: dict[str, RecordedTopic] = {}
        self.dropped_unknown: set[str] = set()
        self._closed = False
        self._pending_names: set[str] = set()  # listed names whose type comes from the graph
        self._discover_all = bool(discover_all)
        self._lock = threading.Lock()
        self._errors: list[str] = []
        self._queue: queue.SimpleQueue | None = queue.SimpleQueue() if writer_thread else None
        self._max_queue_bytes = int(max_queue_bytes)
        self._queued_bytes = 0  # payload bytes in the writer queue (under _lock)
        self._abandon = threading.Event()  # stop: count what is queued instead of writing it
        self._log = self.node.get_logger()
        self._next_warn = 0.0  # monotonic time of the next allowed live warning
        self._stop_count_complete = True
        self.failure: str | None = None
        self._thread = None
        if self._queue is not None:
            self._thread = threading.Thread(target=self._write_loop, name='bag-writer', daemon=True)
            self._thread.start()
        for item in TOPICS.values() if topics is None else self._resolve_requests(topics):
            if isinstance(item, str):
                self._pending_names.add(item)
            else:
                self._subscribe(self.node.resolve_topic_name(item.name), type_name_of(item.msg_type), item.qos)
        self._timer = None
        if self._discover_all or self._pending_names:
            self._discover()
            steady = Clock(clock_type=ClockType.STEADY_TIME)  # graph checks go on when sim time stands still
            self._timer = self.node.create_timer(discovery_period_s, self._discover, clock=steady)

    # ------------------------------------------------------------------ topics

    def _resolve_requests(self, requests: Iterable[str]):
        from nonplanar_msgs_py import TOPICS

        by_name = {}
        for spec in TOPICS.values():
            by_name[spec.name] = spec
            by_name[self.node.resolve_topic_name(spec.name)] = spec
        for req in requests:
            if req in TOPICS:
                yield TOPICS[req]
            elif req in by_name:
                yield by_name[req]
            else:
                yield self.node.resolve_topic_name(req)

    def _subscribe(self, name: str, msg_type: str, qos: QoSProfile) -> None:
        if name in self.topics:
            return
        try:
            cls = message_class(msg_type)
        except DefinitionError as exc:
            if name not in self.dropped_unknown:
                self.dropped_unknown.add(name)
                self.node.get_logger().warning(f'not recording {name}: {exc}')
            return
        sub_qos = _subscription_qos(qos, self.depth)
        topic = RecordedTopic(
            name=name, msg_type=msg_type, qos=sub_qos, header_stamp=has_header(cls), offer_fallback=qos
        )
        self.topics[name] = topic
        topic.subscription = self.node.create_subscription(
            cls, name, lambda data, info, t=topic: self._on_batch(t, data, info), sub_qos, raw=True
        )

    def _offers(self, name: str) -> list[QoSProfile]:
        try:
            return [info.qos_profile for info in self.node.get_publishers_info_by_topic(name)]
        except Exception:  # graph query during shutdown
            return []

    def _discover(self) -> None:
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

        if self._closed:
            return
        for name, types in self.node.get_topic_names_and_types():
            if name in self.topics or not (self._discover_all or name in self._pending_names):
                continue
            if len(types) != 1:
                if name not in self.dropped_unknown:
                    self.dropped_unknown.add(name)
                    self.node.get_logger().warning(f'not recording {name}: several types {types}')
                continue
            offers = self._offers(name)
            if not offers:
                continue  # only subscribers so far: wait for a publisher to learn its offer
            reliable = all(p.reliability == ReliabilityPolicy.RELIABLE for p in offers)
            latched = all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in offers)
            qos = QoSProfile(
                history=HistoryPolicy.KEEP_LAST,
                depth=self.depth,
                reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
            )
            self._pending_names.discard(name)
            self._subscribe(name, types[0], qos)

    # ------------------------------------------------------------------ messages

    def _on_batch(self, topic: RecordedTopic, data: bytes, info: dict) -> None:
        """Subscription callback: this message, then up to ``TAKE_BATCH - 1`` more already waiting in DDS.

        Taking the waiting ones directly (the rclpy executor's own take call) costs a fraction of one
        executor round per message, which is what lets the recorder keep up on a loaded machine.
        """
        from rclpy.exceptions import InvalidHandle

        self._on_message(topic, data, info)
        sub = topic.subscription
        if sub is None or self._closed:
            return
        try:
            for data, info in _waiting(sub, TAKE_BATCH - 1):
                self._on_message(topic, data, info)
        except InvalidHandle:  # destroyed meanwhile
            pass

    def _on_message(self, topic: RecordedTopic, data: bytes, info: dict) -> None:
        now = self.node.get_clock().now().nanoseconds
        topic.received += 1
        gap = topic.sequence.observe(info.get('publication_sequence_number'), topic.publisher_count)
        source_ns = info.get('source_timestamp') or 0
        delay_ns = time.time_ns() - source_ns if source_ns > 0 else 0
        if delay_ns > topic.max_delay_ns:
            topic.max_delay_ns = delay_ns
        if (gap or delay_ns > LAG_WARN_S * 1e9) and time.monotonic() >= self._next_warn:
            self._next_warn = time.monotonic() + WARN_PERIOD_S
            lag = f'taking messages {delay_ns / 1e9:.2f} s after their publication'
            if topic.sequence.lost:
                self._log.warning(f'{topic.name}: {topic.sequence.lost} messages lost so far in DDS; {lag}')
            else:
                self._log.warning(f'{topic.name}: recorder falling behind, {lag}')
        if topic.offers is None:  # graph query once per topic, on the executor thread
            topic.offers = self._offers(topic.name) or [topic.offer_fallback]
        if self._queue is not None:
            size = len(data)
            with self._lock:
                full = self._queued_bytes + size > self._max_queue_bytes and self._queued_bytes > 0
                if not full:
                    self._queued_bytes += size
            if full:
                topic.lost_queue += 1
                if time.monotonic() >= self._next_warn:
                    self._next_warn = time.monotonic() + WARN_PERIOD_S
                    self._log.warning(f'{topic.name}: writer queue full ({self._max_queue_bytes} B): dropping messages')
            else:
                self._queue.put((topic, data, now))
        else:
            self._write(topic, data, now)

    def _write(self, topic: RecordedTopic, data: bytes, log_ns: int) -> None:
        if self.failure is not None:
            with self._lock:
                topic.lost_write += 1
            return
        try:
            if not self.writer.has_topic(topic.name):
                self.writer.add_topic(topic.name, topic.msg_type, topic.offers or [topic.offer_fallback])
            stamp = _stamp_from_cdr(data) if topic.header_stamp else None
            self.writer.write(topic.name, data, log_ns, log_ns if stamp is None else stamp)
        except (BagError, DefinitionError, OSError) as exc:
            if self.writer.failure is None:  # else this message is in the writer's own account (writer.lost)
                with self._lock:
                    topic.lost_write += 1
            if self.writer.failure is not None and self.failure is None:
                self.failure = self.writer.failure
                self._log.error(
                    f'bag write failed, recording stopped ({self.writer.file}: {self.failure}); '
                    'the file keeps its complete chunks'
                )
                return
            with self._lock:
                first = not self._errors
                if len(self._errors) < 20:
                    self._errors.append(f'{topic.name}: {exc}')
            if first:
                self._log.error(f'bag write failed ({topic.name}): {exc}')

    def _write_loop(self) -> None:
        while True:
            item = self._queue.get()
            if item is _STOP:
                return
            topic, data, _ = item
            with self._lock:
                self._queued_bytes -= len(data)
                abandon = self._abandon.is_set()
                if abandon:
                    topic.lost_stop += 1
            if not abandon:
                self._write(*item)

    def _take_backlog(self, stop_ns: int, record_until: float, count_until: float) -> None:
        """At the stop: what DDS still holds for the recorder and was published before ``stop_ns``.

        Taken round-robin in batches of ``TAKE_BATCH`` per topic and recorded until ``record_until``
        (monotonic), then taken and only counted (``stop`` loss) until ``count_until``; samples
        published after ``stop_ns`` are dropped (not part of the recording, not a loss).
        """
        pending = [t for t in self.topics.values() if t.subscription is not None]
        while pending:
            for topic in list(pending):
                now = time.monotonic()
                if now > count_until or self._abandon.is_set():
                    self._stop_count_complete = False
                    return
                record = now <= record_until
                sub = topic.subscription
                try:
                    taken = 0
                    for data, info in _waiting(sub, TAKE_BATCH):
                        taken += 1
                        if not 0 < (info.get('source_timestamp') or 0) <= stop_ns:
                            continue
                        if record:
                            self._on_message(topic, data, info)
                        else:
                            topic.sequence.observe(info.get('publication_sequence_number'), topic.publisher_count)
                            with self._lock:
                                topic.lost_stop += 1
                    if taken < TAKE_BATCH:  # DDS holds no more of this topic
                        pending.remove(topic)
                except Exception as exc:  # a handle already gone / an rclpy without take_message
                    if topic in pending:
                        pending.remove(topic)
                    self._stop_count_complete = False
                    self._log.warning(f'{topic.name}: cannot take the messages left in DDS at the stop ({exc})')

    # ------------------------------------------------------------------ status / close

    @property
    def counts(self) -> dict[str, int]:
        """Messages in the bag per topic (every subscribed topic, 0 if none arrived yet)."""
        out = dict.fromkeys(self.topics, 0)
        out.update(self.writer.counts)
        return out

    @property
    def received(self) -> int:
        """Messages taken from DDS so far (>= written; the difference is in the writer queue)."""
        return sum(t.received for t in self.topics.values())

    @property
    def errors(self) -> list[str]:
        with self._lock:
            return list(self._errors)

    @property
    def loss(self) -> LossReport:
        """What was lost so far, per topic and cause (every subscribed topic is a key)."""
        written_lost = self.writer.lost
        topics = self.topics.values()
        return LossReport(
            dds={t.name: t.sequence.lost for t in topics},
            queue={t.name: t.lost_queue for t in topics},
            write={t.name: t.lost_write + written_lost.get(t.name, 0) for t in topics},
            stop={t.name: t.lost_stop for t in topics},
            inexact=tuple(sorted(t.name for t in topics if not t.sequence.exact)),
            max_delay_s={t.name: t.max_delay_ns / 1e9 for t in topics},
            stop_count_complete=self._stop_count_complete,
        )

    def _custom_data(self) -> dict[str, str]:
        """metadata.yaml custom_data: the final loss accounting, and the write failure if any."""
        data = {f'{LOSS_METADATA}.{k}': v for k, v in self.loss.metadata().items()}
        if self.writer.failure is not None:
            data[f'{LOSS_METADATA}.failure'] = self.writer.failure
        return data

    def abandon(self) -> None:
        """Make a running :meth:`close` skip the rest of its budgets (count, do not write, what is queued)."""
        self._abandon.set()

    def close(self, stop_ns: int | None = None) -> dict[str, int]:
        """Stop recording, finalize the bag within about a second; returns the per-topic counts.

        Call it when the node's executor is not spinning the recorder (remove the node from the
        executor first). Nothing published after ``stop_ns`` (system time [ns], default now) is
        recorded. What DDS still holds from before it is recorded for ``STOP_TAKE_BUDGET_S``, then
        counted as lost (``stop``) for ``STOP_COUNT_BUDGET_S``; the subscriptions are destroyed,
        the writer thread gets ``STOP_FLUSH_BUDGET_S`` to write its queue (the rest is counted),
        the loss accounting is written into the bag and, if anything was lost, logged as one
        ERROR line. :meth:`abandon` (from a signal handler) cuts the budgets short.
        """
        if self._closed:
            return self.counts
        self._closed = True
        stop_ns = time.time_ns() if stop_ns is None else int(stop_ns)
        try:
            if self._timer is not None:
                self.node.destroy_timer(self._timer)
            t0 = time.monotonic()
            self._take_backlog(stop_ns, t0 + STOP_TAKE_BUDGET_S, t0 + STOP_TAKE_BUDGET_S + STOP_COUNT_BUDGET_S)
            for topic in self.topics.values():
                if topic.subscription is not None:
                    self.node.destroy_subscription(topic.subscription)
                    topic.subscription = None
            if self._thread is not None:
                self._queue.put(_STOP)
                self._thread.join(STOP_FLUSH_BUDGET_S)
                if self._thread.is_alive():
                    self._abandon.set()
                    self._thread.join()
            for topic in self.topics.values():  # topics that never had a message are still declared
                if self.failure is None and not self.writer.has_topic(topic.name):
                    offers = self._offers(topic.name) or [topic.offer_fallback]
                    self.writer.add_topic(topic.name, topic.msg_type, offers)
            loss = self.loss
            if self.failure is None:
                try:
                    self.writer.add_metadata(LOSS_METADATA, loss.metadata())
                except BagError:
                    pass  # the writer's failure, logged below
        finally:
            self.writer.close(custom_data=self._custom_data)
            if self.failure is None and self.writer.failure is not None:
                self.failure = self.writer.failure
                self._log.error(f'bag not finalized ({self.writer.file}: {self.failure}); it keeps its complete chunks')
            loss = self.loss
            if loss.total or not loss.stop_count_complete:
                self._log.error(f'{self.writer.file}: {loss.summary()}')
            if self._owns_node:
                self.node.destroy_node()
        return self.counts

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# ----------------------------------------------------------------------------- main


_EPILOG = f"""
stopping: at the first SIGINT/SIGTERM the recorder stops spinning: nothing published after
the signal is recorded. What DDS already holds from before it is recorded for {STOP_TAKE_BUDGET_S:g} s,
then counted as lost (stop) for {STOP_COUNT_BUDGET_S:g} s; the writer gets {STOP_FLUSH_BUDGET_S:g} s for its queue (the
rest is counted), the bag is finalized and the per-topic counts are printed: about a second
at most. A second signal during that close skips the rest of the budgets (what is left is
counted if queued, not if still in DDS: lost_exact false); the file is still finalized.

loss: messages the recorder subscribed to and did not write are counted per topic and cause:
dds (gaps in the publishers' sequence numbers), queue (writer queue over --max-queue-bytes),
write (disk full / I/O error), stop (left at the signal). While recording: a WARNING at most
every {WARN_PERIOD_S:g} s. At the end: one ERROR line with the counts, and in the bag the MCAP
Metadata record '{LOSS_METADATA}' (for a bag folder also metadata.yaml custom_data
'{LOSS_METADATA}.<key>') with the string keys lost_total, lost_per_topic, lost_dds,
lost_queue, lost_write, lost_stop (JSON objects topic -> count), lost_exact (true/false),
lost_inexact_topics (JSON list), max_delay_s (JSON object topic -> s); metadata.yaml also
gets '{LOSS_METADATA}.failure' (the error) when writing failed.

disk full: one ERROR line, recording stops, the file keeps its complete chunks (no summary;
read it with recover_messages), the process exits {EXIT_WRITE_FAILED}.

exit codes: {EXIT_OK} everything recorded, nothing lost; {EXIT_LOST} messages lost (counted as
above) or the count at the stop cut short (lost_exact false); {EXIT_USAGE} bad arguments or
output path; {EXIT_WRITE_FAILED} writing failed (bag incomplete).
"""


def _waiting(sub, limit: int):
    """Up to ``limit`` (serialized bytes, message info) already waiting in ``sub``'s DDS reader, taken as the
    rclpy executor takes them (a raw subscription); stops at the first empty take."""
    with sub.handle:
        for _ in range(limit):
            taken = sub.handle.take_message(sub.msg_type, True)
            if taken is None:
                return
            yield taken


def _parser() -> argparse.ArgumentParser:
    p = ArgumentParser(
        prog='nonplanar-record',
        description='Record the graph (raw CDR) into a rosbag2-compatible MCAP bag. SIGINT/SIGTERM finalize it.',
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        '-o',
        '--output',
        default=None,
        help='*.mcap file, or a bag folder (with metadata.yaml); default out/rosbag2_<date>-<time>',
    )
    p.add_argument(
        '--topics', nargs='+', default=None, help='contract keys or topic names (default: all contract topics)'
    )
    p.add_argument('--all', action='store_true', help='also record every other topic discovered in the graph')
    p.add_argument('--zstd', action='store_true', help='zstd chunk compression')
    p.add_argument('--chunk-size', type=int, default=1024 * 1024, help='chunk size [bytes] (default 1 MiB)')
    p.add_argument(
        '--depth', type=int, default=DEFAULT_DEPTH, help=f'subscription history depth (default {DEFAULT_DEPTH})'
    )
    p.add_argument(
        '--max-queue-bytes',
        type=int,
        default=DEFAULT_MAX_QUEUE_BYTES,
        help=f'writer queue limit [bytes] before messages are dropped and counted (default {DEFAULT_MAX_QUEUE_BYTES})',
    )
    p.add_argument('--discovery-period', type=float, default=1.0, help='graph discovery period [s]')
    p.add_argument('--node-name', default='recorder', help='node name (default recorder)')
    return p


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = _parser()
    if asks_for_help(['nonplanar-record', *argv]):  # before rclpy is imported
        parser.print_help()
        return EXIT_OK
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions
    from rclpy.utilities import remove_ros_args

    try:
        args = parser.parse_args(remove_ros_args(['nonplanar-record', *argv])[1:])
    except RuntimeError as exc:  # rcl cannot parse the --ros-args (e.g. a parameter file that does not exist)
        parser.error(' '.join(str(exc).split()))
    output = args.output or f'out/rosbag2_{datetime.datetime.now():%Y_%m_%d-%H_%M_%S}'
    stop = threading.Event()
    stop_ns: list[int] = []
    holder: list[Recorder] = []

    def on_signal(signum, _frame):
        if stop.is_set():  # second signal: skip the rest of the close budgets
            if holder:
                holder[0].abandon()
            return
        stop_ns.append(time.time_ns())
        stop.set()

    # Our own handlers: rclpy's would shut the context down before the bag is finalized.
    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    context = rclpy.context.Context()
    try:
        rclpy.init(args=['nonplanar-record', *argv], context=context, signal_handler_options=SignalHandlerOptions.NO)
    except RuntimeError as exc:  # rcl's RCLError: e.g. a --ros-args parameter file that does not exist
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        print(f'nonplanar-record: error: {" ".join(str(exc).split())}', file=sys.stderr, flush=True)
        return EXIT_USAGE
    recorder = None
    try:
        try:
            recorder = Recorder(
                output,
                context=context,
                node_name=args.node_name,
                topics=args.topics,
                discover_all=args.all,
                discovery_period_s=args.discovery_period,
                depth=args.depth,
                chunk_size=args.chunk_size,
                compression='zstd' if args.zstd else 'none',
                max_queue_bytes=args.max_queue_bytes,
            )
        except (BagError, ValueError, OSError) as exc:
            print(f'nonplanar-record: error: {exc}', file=sys.stderr, flush=True)
            return EXIT_USAGE
        holder.append(recorder)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(recorder.node)
        log = recorder.node.get_logger()
        log.info(f'recording {len(recorder.topics)} topics into {recorder.writer.file}')
        try:
            while not stop.is_set() and recorder.failure is None:
                executor.spin_once(timeout_sec=0.1)
        except ExternalShutdownException:
            pass
        executor.remove_node(recorder.node)
        executor.shutdown(timeout_sec=0)
        counts = recorder.close(stop_ns[0] if stop_ns else None)
        loss = recorder.loss
        per_topic = loss.per_topic
        lines = [
            f'  {name}: {n}' + (f' (lost {per_topic[name]})' if per_topic.get(name) else '')
            for name, n in sorted(counts.items())
        ]
        total = sum(counts.values())
        state = 'incomplete: ' + recorder.failure if recorder.failure else f'lost {loss.total}'
        print(f'recorded {total} messages into {recorder.writer.file} ({state})', *lines, sep='\n', flush=True)
        for err in recorder.errors:
            print(f'write error: {err}', file=sys.stderr, flush=True)
        if recorder.failure:
            return EXIT_WRITE_FAILED
        return EXIT_LOST if loss.total or not loss.stop_count_complete or recorder.errors else EXIT_OK
    finally:
        if recorder is not None and not recorder._closed:
            recorder.close()
        context.try_shutdown()
        for s, h in previous.items():
            signal.signal(s, h)


if __name__ == '__main__':  # pragma: no cover
    sys.exit(main())
