"""Recorder: every topic of the graph, exact CDR bytes, into a rosbag2-compatible MCAP bag.

In-process::

    with Recorder('out/run', node=node) as rec:   # or Recorder('out/run.mcap', context=ctx)
        ... spin the node's executor ...
    # closed: summary, indexes and metadata.yaml written

Standalone (installed as ``nonplanar-record`` and ``recorder_node``)::

    nonplanar-record -o out/run.mcap [--topics odom imu /clock ...] [--all] [--zstd] \
        [--chunk-size BYTES] [--depth N] [--discovery-period S] [--ros-args -r __ns:=/ego ...]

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
(read from the CDR bytes, no deserialization), else the log time. A writer thread does the
MCAP work so that the executor only queues bytes. The file is finalized by :meth:`Recorder.close`
(context manager), and by SIGINT / SIGTERM in :func:`main`.
"""

from __future__ import annotations

import argparse
import datetime
import queue
import signal
import struct
import sys
import threading
import time
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from nonplanar_msgs_py import TOPICS

from .bag import BagError, BagWriter
from .rosbag2_format import DefinitionError, has_header, message_class, type_name_of

__all__ = ['Recorder', 'RecordedTopic', 'main', 'DEFAULT_DEPTH']

#: History depth of the recorder's subscriptions (reliability and durability follow the contract).
#: Measured: at 6 kHz of small messages plus a 0.63 MB patch at 100 Hz the executor lags up to 0.2 s
#: (~430 samples per topic) and depth 1000 lost samples on this loaded 2-core machine, 2000 did not.
#: Memory is only used while the recorder lags.
DEFAULT_DEPTH = 10000
_STOP = object()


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
    ):
        if int(depth) < 1:
            raise ValueError(f'depth must be >= 1, got {depth}')
        if not discovery_period_s > 0:
            raise ValueError(f'discovery_period_s must be > 0, got {discovery_period_s}')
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
            cls, name, lambda data, t=topic: self._on_message(t, data), sub_qos, raw=True
        )

    def _offers(self, name: str) -> list[QoSProfile]:
        try:
            return [info.qos_profile for info in self.node.get_publishers_info_by_topic(name)]
        except Exception:  # graph query during shutdown
            return []

    def _discover(self) -> None:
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

    def _on_message(self, topic: RecordedTopic, data: bytes) -> None:
        now = self.node.get_clock().now().nanoseconds
        topic.received += 1
        if topic.offers is None:  # graph query once per topic, on the executor thread
            topic.offers = self._offers(topic.name) or [topic.offer_fallback]
        if self._queue is not None:
            self._queue.put((topic, data, now))
        else:
            self._write(topic, data, now)

    def _write(self, topic: RecordedTopic, data: bytes, log_ns: int) -> None:
        try:
            if not self.writer.has_topic(topic.name):
                self.writer.add_topic(topic.name, topic.msg_type, topic.offers or [topic.offer_fallback])
            stamp = _stamp_from_cdr(data) if topic.header_stamp else None
            self.writer.write(topic.name, data, log_ns, log_ns if stamp is None else stamp)
        except (BagError, DefinitionError, OSError) as exc:
            with self._lock:
                first = not self._errors
                if len(self._errors) < 20:
                    self._errors.append(f'{topic.name}: {exc}')
            if first:
                self.node.get_logger().error(f'bag write failed ({topic.name}): {exc}')

    def _write_loop(self) -> None:
        while True:
            item = self._queue.get()
            if item is _STOP:
                return
            self._write(*item)

    # ------------------------------------------------------------------ status / close

    @property
    def counts(self) -> dict[str, int]:
        """Messages written per topic (every subscribed topic, 0 if none arrived yet)."""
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

    def close(self) -> dict[str, int]:
        """Stop subscribing, write what is queued, finalize the bag; returns the per-topic counts.

        Call it when the node's executor is not spinning the recorder (remove the node from the
        executor first): messages taken after close() started are not recorded.
        """
        if self._closed:
            return self.counts
        self._closed = True
        try:
            if self._timer is not None:
                self.node.destroy_timer(self._timer)
            for topic in self.topics.values():
                if topic.subscription is not None:
                    self.node.destroy_subscription(topic.subscription)
                    topic.subscription = None
            if self._thread is not None:
                self._queue.put(_STOP)
                self._thread.join()
            for topic in self.topics.values():  # topics that never had a message are still declared
                if not self.writer.has_topic(topic.name):
                    offers = self._offers(topic.name) or [topic.offer_fallback]
                    self.writer.add_topic(topic.name, topic.msg_type, offers)
        finally:
            self.writer.close()
            if self._owns_node:
                self.node.destroy_node()
        return self.counts

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# ----------------------------------------------------------------------------- main


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog='nonplanar-record',
        description='Record the graph (raw CDR) into a rosbag2-compatible MCAP bag. SIGINT/SIGTERM finalize it.',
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
    p.add_argument('--depth', type=int, default=DEFAULT_DEPTH, help='subscription history depth')
    p.add_argument('--discovery-period', type=float, default=1.0, help='graph discovery period [s]')
    p.add_argument('--node-name', default='recorder', help='node name (default recorder)')
    return p


def main(argv: list[str] | None = None) -> int:
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions
    from rclpy.utilities import remove_ros_args

    argv = sys.argv[1:] if argv is None else list(argv)
    args = _parser().parse_args(remove_ros_args(['nonplanar-record', *argv])[1:])
    output = args.output or f'out/rosbag2_{datetime.datetime.now():%Y_%m_%d-%H_%M_%S}'
    stop = threading.Event()
    signals = []

    def on_signal(signum, _frame):
        signals.append(signum)
        stop.set()

    # Our own handlers: rclpy's would shut the context down before the queues are drained.
    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    context = rclpy.context.Context()
    rclpy.init(args=['nonplanar-record', *argv], context=context, signal_handler_options=SignalHandlerOptions.NO)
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
            )
        except (BagError, ValueError) as exc:
            print(f'error: {exc}', file=sys.stderr, flush=True)
            return 2
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(recorder.node)
        log = recorder.node.get_logger()
        log.info(f'recording {len(recorder.topics)} topics into {recorder.writer.file}')
        try:
            while not stop.is_set():
                executor.spin_once(timeout_sec=0.1)
            # Drain what DDS already holds: spin until no message came for 0.2 s (at most 30 s; a
            # second signal stops at once).
            deadline = time.monotonic() + 30.0
            last, quiet_since = recorder.received, time.monotonic()
            while len(signals) < 2 and time.monotonic() < deadline and time.monotonic() - quiet_since < 0.2:
                executor.spin_once(timeout_sec=0.02)
                if recorder.received != last:
                    last, quiet_since = recorder.received, time.monotonic()
        except ExternalShutdownException:
            pass
        executor.remove_node(recorder.node)
        executor.shutdown()
        counts = recorder.close()
        lines = [f'  {name}: {n}' for name, n in sorted(counts.items())]
        total = sum(counts.values())
        print(f'recorded {total} messages into {recorder.writer.file}', *lines, sep='\n', flush=True)
        for err in recorder.errors:
            print(f'write error: {err}', file=sys.stderr, flush=True)
        return 1 if recorder.errors else 0
    finally:
        if recorder is not None and not recorder._closed:
            recorder.close()
        context.try_shutdown()
        for s, h in previous.items():
            signal.signal(s, h)


if __name__ == '__main__':  # pragma: no cover
    sys.exit(main())
