"""foxglove_node: contract topics served over the Foxglove WebSocket protocol, read back by a client.

The node runs in-process on a private rclpy Context with its server on a free port (``port`` 0); a peer node
publishes contract messages and the ``websockets`` client speaks the protocol as the Foxglove app does: it reads
the ``advertise`` of the channels, ``subscribe``\\ s, and decodes the binary ``messageData`` frames (opcode 1,
subscription id, log time, CDR payload) with ``rclpy.serialization.deserialize_message``. The messages must come
back equal to what was published (exact: the bytes are passed through). All waits are bounded; none is a sleep.
"""

from __future__ import annotations

import contextlib
import json
import re
import socket
import struct
import time

import pytest
import rclpy
import yaml
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message
from rostest_util import ROOT, fresh_domain_id, start_in_fresh_shell, wait_exit
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension
from websockets.sync.client import connect

from nonplanar_bringup.nodes.foxglove_node import (
    DEFAULT_TOPICS,
    MESSAGE_ENCODING,
    SCHEMA_ENCODING,
    SUBPROTOCOL,
    FoxgloveNode,
    build_config,
)
from nonplanar_msgs_py import TOPICS
from nonplanar_safety.recording.rosbag2_format import message_definition, type_name_of

NAMESPACE = '/ego'
LAYOUT = ROOT / 'ros2_ws' / 'src' / 'nonplanar_bringup' / 'config' / 'foxglove_layout.json'
#: Foxglove WebSocket protocol: opcode of a binary server frame carrying one message.
MESSAGE_DATA = 0x01
_HEADER = struct.Struct('<BIQ')  # opcode, subscription id, log time [ns]
#: Bound on every wait: discovery on loopback is bimodal, 0.3 s or 2-3 s (shared notes); 15 s with both cores busy.
TIMEOUT_S = 15.0
STEP_S = 0.01
#: A node process that fails at start-up exits within this (cold start 0.4 s; 2 busy cores).
EXIT_TIMEOUT_S = 30.0


def _resolved(key: str) -> str:
    name = TOPICS[key].name
    return name if name.startswith('/') else f'{NAMESPACE}/{name}'


class _Client:
    """A Foxglove WebSocket client (``websockets``): channels from ``advertise``, messages by topic."""

    def __init__(self, ws):
        self.ws = ws
        self.channels: dict[str, dict] = {}  # topic -> advertised channel
        self.messages: dict[str, list[tuple[int, bytes]]] = {}  # topic -> [(log time, payload)]
        self._topic_of_sub: dict[int, str] = {}

    def pump(self) -> None:
        """Handle the frames that arrive within one step."""
        try:
            frame = self.ws.recv(timeout=STEP_S)
        except TimeoutError:
            return
        if isinstance(frame, str):
            msg = json.loads(frame)
            if msg['op'] == 'advertise':
                self.channels.update({c['topic']: c for c in msg['channels']})
            return
        opcode, sub_id, log_time = _HEADER.unpack_from(frame)
        assert opcode == MESSAGE_DATA, f'unexpected binary opcode {opcode}'
        self.messages.setdefault(self._topic_of_sub[sub_id], []).append((log_time, frame[_HEADER.size :]))

    def subscribe(self, topics) -> None:
        subs = []
        for topic in topics:
            sub_id = len(self._topic_of_sub) + 1
            self._topic_of_sub[sub_id] = topic
            subs.append({'id': sub_id, 'channelId': self.channels[topic]['id']})
        self.ws.send(json.dumps({'op': 'subscribe', 'subscriptions': subs}))

    def decoded(self, key: str) -> list:
        return [deserialize_message(data, TOPICS[key].msg_type) for _, data in self.messages.get(_resolved(key), [])]


@contextlib.contextmanager
def _client(port: int):
    """A connected :class:`_Client` (closed on exit)."""
    with connect(f'ws://127.0.0.1:{port}', subprotocols=[SUBPROTOCOL], open_timeout=TIMEOUT_S) as ws:
        yield _Client(ws)


def _until(executor, client, predicate, what: str) -> None:
    """Spin the ROS side and read the WebSocket in bounded steps until ``predicate()`` (fails after TIMEOUT_S)."""
    deadline = time.monotonic() + TIMEOUT_S
    while not predicate():
        assert time.monotonic() < deadline, f'timed out after {TIMEOUT_S} s waiting for {what}'
        executor.spin_once(timeout_sec=STEP_S)
        if client is not None:
            client.pump()


def _joint_state(names, efforts, sec):
    msg = JointState(name=list(names), effort=[float(e) for e in efforts])
    msg.header.stamp = Time(sec=sec, nanosec=250_000_000)
    msg.header.frame_id = 'base_link'
    return msg


def _profile(i):
    n = 3
    msg = Float64MultiArray(data=[float(10 * i + j) for j in range(5 * n)])
    msg.layout.dim = [
        MultiArrayDimension(label='l,s,v,v_dot,f1_minus_b', size=5, stride=5 * n),
        MultiArrayDimension(label='stage', size=n, stride=n),
    ]
    return msg


def _diagnostics(i, name='foxglove test'):
    status = DiagnosticStatus(level=DiagnosticStatus.WARN, name=name, message=f'message {i}', hardware_id='test')
    status.values = [KeyValue(key='i', value=str(i))]
    msg = DiagnosticArray(status=[status])
    msg.header.stamp = Time(sec=i)
    return msg


@pytest.fixture
def graph(ros_context):
    """(executor, node under test, peer node) on the private Context; torn down in ``finally``."""
    node = FoxgloveNode(context=ros_context, namespace=NAMESPACE, parameter_overrides=[Parameter('port', value=0)])
    peer = rclpy.create_node('foxglove_test_peer', namespace=NAMESPACE, context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    executor.add_node(peer)
    try:
        yield executor, node, peer
    finally:
        executor.shutdown()
        peer.destroy_node()
        node.destroy_node()


def test_advertises_every_served_topic_as_ros2msg_with_the_rosbag2_definition(graph):
    _executor, node, _peer = graph
    with _client(node.port) as client:
        _until(_executor, client, lambda: len(client.channels) >= len(DEFAULT_TOPICS), 'the advertise of every topic')
        assert set(client.channels) == {_resolved(k) for k in DEFAULT_TOPICS}
        for key in DEFAULT_TOPICS:
            channel = client.channels[_resolved(key)]
            type_name = type_name_of(TOPICS[key].msg_type)
            assert (channel['encoding'], channel['schemaEncoding']) == (MESSAGE_ENCODING, SCHEMA_ENCODING), key
            assert channel['schemaName'] == type_name, key
            # the text rosbag2 embeds in an MCAP file: Foxglove decodes the CDR bytes with it
            assert channel['schema'] == message_definition(type_name), key


def test_a_subscribed_client_decodes_the_published_messages_unchanged(graph):
    executor, node, peer = graph
    published = {
        'brake_correction': [
            _joint_state(['f1_minus_b', 'f1_target', 'b_nominal'], (-500.0 * i, -2e3, -1.5e3), i) for i in range(3)
        ],
        'wheel_brake_command': [_joint_state(['fl', 'fr', 'rl', 'rr'], (100 * i, 101, 52.5, 53), i) for i in range(3)],
        'speed_profile': [_profile(i) for i in range(3)],
        'diagnostics': [_diagnostics(i) for i in range(3)],
    }
    pubs = {k: peer.create_publisher(TOPICS[k].msg_type, TOPICS[k].name, TOPICS[k].qos) for k in published}
    try:
        with _client(node.port) as client:
            topics = [_resolved(k) for k in published]
            _until(executor, client, lambda: all(t in client.channels for t in topics), 'the advertise')
            client.subscribe(topics)
            _until(
                executor,
                client,
                lambda: all(node.has_subscribers(k) and pubs[k].get_subscription_count() > 0 for k in published),
                'the client subscription and the ROS match',
            )
            for i in range(3):
                for key, msgs in published.items():
                    pubs[key].publish(msgs[i])
            _until(
                executor,
                client,
                lambda: all(len(client.messages.get(_resolved(k), [])) >= 3 for k in published),
                'three messages of each topic on the WebSocket',
            )
            for key, msgs in published.items():
                # reliable QoS, 3 messages < depth 10, one publisher: all arrive, in order, field for field equal
                assert client.decoded(key) == msgs, key
                assert node.forwarded[key] == 3, key
            times = [t for t, _ in client.messages[_resolved('brake_correction')]]
            assert times == sorted(times) and times[0] > 0, 'log times are the receive times on the node clock'
    finally:
        for pub in pubs.values():
            peer.destroy_publisher(pub)


def test_a_late_client_gets_the_latched_message_of_a_transient_local_topic(graph):
    executor, node, peer = graph
    spec = TOPICS['sim_events']
    pub = peer.create_publisher(spec.msg_type, spec.name, spec.qos)
    event = _diagnostics(7, name='sim: lane_departure')
    _until(executor, None, lambda: pub.get_subscription_count() > 0, 'the ROS match')
    pub.publish(event)
    _until(executor, None, lambda: node.forwarded['sim_events'] == 1, 'the node to take the event')
    with _client(node.port) as client:  # connects after the only publication
        _until(executor, client, lambda: _resolved('sim_events') in client.channels, 'the advertise')
        client.subscribe([_resolved('sim_events')])
        _until(executor, client, lambda: client.messages.get(_resolved('sim_events')), 'the latched event')
        assert client.decoded('sim_events') == [event]


def test_a_port_in_use_is_a_start_up_error_naming_the_address(graph, ros_context):
    _executor, node, _peer = graph
    with pytest.raises(ValueError, match=rf'host, port: cannot serve on 127\.0\.0\.1:{node.port}'):
        FoxgloveNode(context=ros_context, namespace='/other', parameter_overrides=[Parameter('port', value=node.port)])


@pytest.mark.multiprocess
def test_the_node_process_exits_2_with_one_error_line_when_its_port_is_taken():
    with socket.socket() as taken:
        taken.bind(('127.0.0.1', 0))
        taken.listen()
        port = taken.getsockname()[1]
        cmd = f'python -m nonplanar_bringup.nodes.foxglove_node --ros-args -r __ns:=/ego -p port:={port}'
        rc, out = wait_exit(start_in_fresh_shell(cmd, fresh_domain_id()), EXIT_TIMEOUT_S)
    assert rc == 2, out
    assert 'Traceback' not in out, out
    errors = [line for line in out.splitlines() if line.startswith('error: ')]
    assert len(errors) == 1 and f'host, port: cannot serve on 127.0.0.1:{port}' in errors[0], out


@pytest.mark.parametrize(
    ('topics', 'reason'),
    [(['odom', 'bogus'], 'unknown contract key.*bogus'), (['odom', 'odom'], 'odom given twice'), ([''], 'unknown')],
)
def test_invalid_topics_are_refused_with_the_reason(topics, reason):
    with pytest.raises(ValueError, match=reason):
        build_config({'host': '127.0.0.1', 'port': 0, 'topics': topics})


def _layout_topic_paths(layout: dict) -> list[str]:
    """Every message path (``/topic.field...``) or topic name the panels of a Foxglove layout read."""
    found = []
    for config in layout['configById'].values():
        found.extend(config.get('topics', {}))  # 3D panel: topic -> settings
        found.extend(p['value'] for p in config.get('paths', ()))  # Plot panel series
        if 'xAxisPath' in config:
            found.append(config['xAxisPath']['value'])
        if 'topicToRender' in config:  # diagnostics panels
            found.append(config['topicToRender'])
    return found


def _panel_ids(tree) -> list[str]:
    if isinstance(tree, str):
        return [tree]
    return _panel_ids(tree['first']) + _panel_ids(tree['second'])


def test_the_layout_is_valid_json_reading_only_fields_of_contract_topics():
    layout = json.loads(LAYOUT.read_text(encoding='utf-8'))
    assert sorted(_panel_ids(layout['layout'])) == sorted(layout['configById']), 'every panel placed once'
    by_name = {_resolved(k): TOPICS[k] for k in TOPICS}
    paths = _layout_topic_paths(layout)
    read = {p.split('.', 1)[0] for p in paths}
    # what the brief of the layout names: road patch, speed profile, corrections, wheel torques, diagnostics
    for key in ('road_patch', 'speed_profile', 'brake_correction', 'wheel_brake_command', 'diagnostics'):
        assert _resolved(key) in read, key
    for path in paths:
        topic, _, fields = path.partition('.')
        assert topic in by_name, f'{path}: {topic} is not a contract topic in {NAMESPACE}'
        if fields:  # the first field of the path is a field of the contract type
            first = fields.split('.', 1)[0].split('[', 1)[0]
            assert first in by_name[topic].msg_type.get_fields_and_field_types(), path
    assert LAYOUT.name in (ROOT / 'README.md').read_text(encoding='utf-8'), 'the README tells how to load it'


#: Rows of the SpeedProfile layout (codec SpeedProfile: row-major 5 x N, rows l, s, v, v_dot, f1_minus_b).
_PROFILE_ROWS = ('l', 's', 'v', 'v_dot', 'f1_minus_b')
_SLICE = re.compile(r'/ego/safety/speed_profile\.data\[(\d+):(\d+)\]')


def test_the_layout_slices_the_speed_profile_rows_of_the_shipped_stage_count():
    """The plots of v and F1 - B over s read rows of the 5 x N array by index: N must be safety_node's ``stages``
    (a Foxglove slice [a:b] includes b), or the plot silently shows parts of two rows."""
    stages = yaml.safe_load((ROOT / 'ros2_ws/src/nonplanar_safety/config/safety_node.yaml').read_text())
    n = stages['/**/safety_node']['ros__parameters']['stages']
    layout = json.loads(LAYOUT.read_text(encoding='utf-8'))
    expected = {'v [m/s]': 'v', 'F1 - B [N]': 'f1_minus_b'}
    checked = 0
    for config in layout['configById'].values():
        for series in config.get('paths', ()):
            if m := _SLICE.fullmatch(series['value']):
                row = _PROFILE_ROWS.index(expected[series['label']])
                assert (int(m[1]), int(m[2])) == (row * n, row * n + n - 1), series
                x = _SLICE.fullmatch(config['xAxisPath']['value'])
                assert x and (int(x[1]), int(x[2])) == (n, 2 * n - 1), 'x axis: the s row'
                assert config['xAxisVal'] == 'currentCustom', 'the newest profile, not every one accumulated'
                checked += 1
    assert checked == len(expected)
