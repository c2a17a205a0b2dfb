"""foxglove_node: the contract topics of one namespace, live, on a Foxglove WebSocket server.

For the PyPI setup, which has no ``foxglove_bridge``: Foxglove connects to ``ws://<host>:<port>``
(default ``ws://127.0.0.1:8765``) while the graph runs, and the layout
``config/foxglove_layout.json`` of this package shows the demo topics of namespace ``/ego``.

The server is the official ``foxglove-sdk`` one (its own context, so several nodes can serve in one
process). Each contract topic of ``topics`` is subscribed raw (``raw=True``, with its contract QoS) and
its CDR bytes are passed through unchanged on a channel named by the resolved topic name
(``/ego/road/patch``), message encoding ``cdr``, schema encoding ``ros2msg``, schema name
``pkg/msg/Type`` and as schema data the message definition rosbag2 embeds in its MCAP files
(:func:`nonplanar_safety.recording.rosbag2_format.message_definition`): Foxglove decodes them as it
decodes a ROS bag. Nothing is deserialized here, so a malformed message costs no work and cannot
raise; Foxglove shows what it can decode. The log time of a message is its receive time on the node
clock (simulation time with ``use_sim_time``).

Transient-local topics (``road/map``, ``sim/events``): the newest message is kept and sent again
whenever a client subscribes to its channel, so a client that connects after the one publication
still gets it (a client already subscribed then receives it twice).

A port that cannot be bound (in use, no permission) or a host that is not an address of this
machine is a start-up error: one ``error: ...`` line and exit code 2 (:func:`run_node`). ``port`` 0
binds a free port chosen by the system (logged, and in :attr:`FoxgloveNode.port`).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import foxglove
import foxglove.websocket
from rclpy.exceptions import InvalidParameterValueException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy

from nonplanar_msgs_py import TOPICS
from nonplanar_safety.nodes.endpoints import LeanEventsMixin, contract_subscription
from nonplanar_safety.nodes.guard import GuardedCallbacksMixin
from nonplanar_safety.nodes.parameters import ParameterSet, ParamSpec
from nonplanar_safety.nodes.runtime import run_node
from nonplanar_safety.recording.rosbag2_format import DefinitionError, message_definition, type_name_of

__all__ = [
    'DEFAULT_HOST',
    'DEFAULT_PORT',
    'DEFAULT_TOPICS',
    'MESSAGE_ENCODING',
    'SCHEMA_ENCODING',
    'SUBPROTOCOL',
    'FoxgloveNodeConfig',
    'FoxgloveNode',
    'build_config',
    'main',
]

#: Foxglove's default WebSocket address (what the app proposes for a "Foxglove WebSocket" connection).
DEFAULT_HOST = '127.0.0.1'
DEFAULT_PORT = 8765
#: Every contract topic except ``/clock``: the receive times already carry the time, and the simulator's clock
#: rate would be most of the traffic.
DEFAULT_TOPICS = tuple(key for key in TOPICS if key != 'clock')
#: Channel encodings: the serialized ROS message as it came off the wire, described by its .msg definition.
MESSAGE_ENCODING = 'cdr'
SCHEMA_ENCODING = 'ros2msg'
#: WebSocket subprotocol the foxglove-sdk server speaks (a client must request it).
SUBPROTOCOL = 'foxglove.sdk.v1'
_MAX_PORT = 65535

PARAMS = (
    ParamSpec(
        'host',
        DEFAULT_HOST,
        'Address the WebSocket server binds to (127.0.0.1: this machine only; 0.0.0.0: every interface)',
        read_only=True,
    ),
    ParamSpec(
        'port',
        DEFAULT_PORT,
        'TCP port of the WebSocket server; 0 = a free port chosen by the system',
        0,
        _MAX_PORT,
        read_only=True,
    ),
    ParamSpec(
        'topics',
        list(DEFAULT_TOPICS),
        'Contract topic keys to serve (nonplanar_msgs_py.TOPICS), e.g. [road_patch, speed_profile]',
        read_only=True,
    ),
)


@dataclass(frozen=True)
class FoxgloveNodeConfig:
    host: str
    port: int
    topics: tuple[str, ...]


def build_config(v: dict) -> FoxgloveNodeConfig:
    """FoxgloveNodeConfig from parameter values (ValueError naming the parameter when invalid)."""
    host = str(v['host']).strip()
    if not host:
        raise ValueError("host: must not be empty (e.g. '127.0.0.1')")
    topics = tuple(str(t) for t in v['topics'])
    if not topics:
        raise ValueError('topics: no topic to serve (give at least one contract key)')
    unknown = [t for t in topics if t not in TOPICS]
    if unknown:
        raise ValueError(f'topics: unknown contract key(s) {", ".join(unknown)}; known: {", ".join(TOPICS)}')
    if len(set(topics)) != len(topics):
        raise ValueError(f'topics: {", ".join(sorted({t for t in topics if topics.count(t) > 1}))} given twice')
    return FoxgloveNodeConfig(host=host, port=int(v['port']), topics=topics)


class _Latched(foxglove.websocket.ServerListener):
    """Server listener: a client that subscribes to a transient-local channel is sent its newest message."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._last: dict[int, tuple[foxglove.Channel, bytes, int]] = {}

    def keep(self, channel: foxglove.Channel, data: bytes, log_time: int) -> None:
        with self._lock:
            self._last[channel.id()] = (channel, data, log_time)

    def on_subscribe(self, client, channel) -> None:
        with self._lock:
            last = self._last.get(channel.id)
        if last is not None:
            ch, data, log_time = last
            ch.log(data, log_time=log_time)


class FoxgloveNode(GuardedCallbacksMixin, LeanEventsMixin, Node):
    """See the module docstring. ``forwarded`` counts the messages passed to the server per contract key."""

    def __init__(self, **kwargs):
        super().__init__('foxglove_node', **kwargs)
        try:
            self.params = ParameterSet(self, PARAMS, build_config)
        except InvalidParameterValueException as exc:  # out of a descriptor's range at start-up
            raise ValueError(str(exc)) from None
        cfg = self.params.config
        self._fox = foxglove.Context()
        self._latched = _Latched()
        self._server = None
        self.channels: dict[str, foxglove.Channel] = {}
        self.forwarded = dict.fromkeys(cfg.topics, 0)
        for key in cfg.topics:
            spec = TOPICS[key]
            type_name = type_name_of(spec.msg_type)
            try:
                definition = message_definition(type_name)
            except DefinitionError as exc:  # a .msg file missing from the ament index: the install is broken
                raise ValueError(f'topics: {key}: {exc}') from None
            schema = foxglove.Schema(name=type_name, encoding=SCHEMA_ENCODING, data=definition.encode('utf-8'))
            self.channels[key] = foxglove.Channel(
                self.resolve_topic_name(spec.name), schema=schema, message_encoding=MESSAGE_ENCODING, context=self._fox
            )
        try:
            self._server = foxglove.start_server(
                name=self.get_fully_qualified_name(),
                host=cfg.host,
                port=cfg.port,
                context=self._fox,
                server_listener=self._latched,
            )
        except Exception as exc:  # the SDK's FoxgloveError: an address it cannot resolve or bind
            self._close_channels()
            raise ValueError(f'host, port: cannot serve on {cfg.host}:{cfg.port}: {exc}') from None
        self.port: int = self._server.port
        for key, channel in self.channels.items():
            latched = TOPICS[key].qos.durability == DurabilityPolicy.TRANSIENT_LOCAL
            contract_subscription(
                self, key, lambda data, k=key, c=channel, keep=latched: self._forward(k, c, data, keep), raw=True
            )
        self.get_logger().info(
            f'Foxglove WebSocket server on ws://{cfg.host}:{self.port} ({SUBPROTOCOL}): {len(self.channels)} topics '
            f'({", ".join(c.topic() for c in self.channels.values())})'
        )

    def _forward(self, key: str, channel: foxglove.Channel, data: bytes, latched: bool) -> None:
        log_time = self.get_clock().now().nanoseconds
        if latched:
            self._latched.keep(channel, data, log_time)
        channel.log(data, log_time=log_time)
        self.forwarded[key] += 1

    def has_subscribers(self, key: str) -> bool:
        """True while at least one client is subscribed to the channel of contract topic ``key``."""
        return self.channels[key].has_sinks()

    def destroy_node(self) -> None:
        server = getattr(self, '_server', None)
        if server is not None:
            server.stop()
            self._server = None
        self._close_channels()
        super().destroy_node()

    def _close_channels(self) -> None:
        for channel in self.channels.values():
            channel.close()


def main(args=None) -> int:
    return run_node(FoxgloveNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
