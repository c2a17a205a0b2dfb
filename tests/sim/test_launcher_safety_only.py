"""``nonplanar-launch --safety-only``: road_map_node, safety_node and ebd_node without simulator and driver (issue 17).

Each run starts the launcher in a session of its own (its process group holds every process it starts) with the
odometry remapped (``--remap odom:=/loc/odom``), waits with a timeout until /diagnostics carries a status of each
of the three nodes and /loc/odom has their three subscriptions, sends the stop signal and asserts: exit code 0,
no traceback, no process of the group left, and neither a simulator nor a driver started.

Nothing publishes odometry, IMU or pedal here, so the statuses are the nodes' safe reactions to missing inputs:
road_map_node WARN (no odometry yet: patch at the road start), safety_node ERROR (no plan: zero correction),
ebd_node ERROR (IMU missing: static-load watchdog). They arrive only because the nodes run on wall time (the
safety stack's default): on sim time without /clock their timers would never fire.
"""

from __future__ import annotations

import os
import signal
import subprocess
import time

import pytest
from rostest_util import SETUP, fresh_domain_id, process_group_members

pytestmark = [pytest.mark.multiprocess, pytest.mark.ros, pytest.mark.slow]

#: Wall time for the first status of all three nodes: three cold processes on 2 busy cores (0.4-0.5 s each idle,
#: up to about 20 s loaded) plus DDS discovery (up to 3 s), with a wide margin [s].
DIAGNOSTICS_TIMEOUT_S = 120.0
#: Wall time for the launcher to stop once signalled (launcher.stop_processes: 10 s per process before it
#: escalates, and START_TIMEOUT_S for one still starting) [s].
STOP_TIMEOUT_S = 120.0
STACK = ('road_map_node', 'safety_node', 'ebd_node')
#: The level each node reports when none of its inputs arrives (diagnostic_msgs/DiagnosticStatus levels).
EXPECTED_LEVEL = {'road_map_node': 1, 'safety_node': 2, 'ebd_node': 2}
#: Where ``--remap odom:=/loc/odom`` puts the odometry subscription of every node.
REMAPPED = '/loc/odom'


def _node_of(status_name: str, hardware_id: str) -> str | None:
    """The stack node a DiagnosticStatus comes from (its name or hardware id names the node), or None."""
    return next((n for n in STACK if n in status_name or n in hardware_id), None)


def _first_statuses(context, timeout_s: float, launcher: subprocess.Popen) -> tuple[dict[str, int], dict[str, int]]:
    """Spin a /diagnostics subscription until each stack node has sent a status and :data:`REMAPPED` has a
    subscription of each (or the timeout, or the launcher ended); returns (node name -> level of its first status,
    topic -> subscriptions on it, for REMAPPED and the name it replaces)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from nonplanar_msgs_py.contract import TOPICS

    levels: dict[str, int] = {}

    def on_diagnostics(msg) -> None:
        for status in msg.status:
            node = _node_of(status.name, status.hardware_id)
            if node is not None:
                levels.setdefault(node, int.from_bytes(status.level, 'little'))

    spec = TOPICS['diagnostics']
    node = rclpy.create_node('safety_only_probe', context=context)
    executor = SingleThreadedExecutor(context=context)
    try:
        node.create_subscription(spec.msg_type, spec.name, on_diagnostics, spec.qos)
        executor.add_node(node)
        deadline = time.monotonic() + timeout_s

        def done() -> bool:
            return len(levels) == len(STACK) and node.count_subscribers(REMAPPED) >= len(STACK)

        while not done() and time.monotonic() < deadline and launcher.poll() is None:
            executor.spin_once(timeout_sec=0.1)
        counts = {topic: node.count_subscribers(topic) for topic in (REMAPPED, '/ego/odom')}
    finally:
        executor.shutdown()
        node.destroy_node()
    return levels, counts


@pytest.mark.parametrize(
    'layout, sig',
    [('--processes', signal.SIGINT), ('--compose', signal.SIGTERM), ('', signal.SIGINT)],
    ids=['processes', 'compose', 'one-process'],
)
def test_safety_only_starts_the_three_nodes_alone_and_stops_cleanly(layout, sig, tmp_path):
    import rclpy

    domain = fresh_domain_id()
    env = {
        'HOME': os.environ.get('HOME', '/tmp'),
        'PATH': '/usr/local/bin:/usr/bin:/bin',
        'ROS_DOMAIN_ID': str(domain),
        'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
    }
    log = tmp_path / 'launch.log'
    context = rclpy.context.Context()
    rclpy.init(context=context, domain_id=domain)
    with open(log, 'w', encoding='utf-8') as out:
        launcher = subprocess.Popen(
            [
                'bash',
                '--norc',
                '--noprofile',
                '-c',
                f'source {SETUP} && exec nonplanar-launch --safety-only --remap odom:={REMAPPED} {layout}',
            ],
            env=env,
            stdout=out,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
    try:
        levels, counts = _first_statuses(context, DIAGNOSTICS_TIMEOUT_S, launcher)
        launcher.send_signal(sig)
        code = launcher.wait(timeout=STOP_TIMEOUT_S)
        left = process_group_members(launcher.pid)
    finally:
        context.try_shutdown()
        if launcher.poll() is None or process_group_members(launcher.pid):
            try:
                os.killpg(launcher.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            launcher.wait()
    text = log.read_text(encoding='utf-8', errors='replace')
    what = f'{layout or "one process"}, {sig.name}'
    # each node's first status is its safe reaction to inputs that never came (module docstring)
    assert levels == EXPECTED_LEVEL, f'{what}: first statuses {levels}\n{text}'
    # every node's odometry subscription moved: three on the remapped name, none left on the namespace's odom
    assert counts == {REMAPPED: len(STACK), '/ego/odom': 0}, f'{what}: subscriptions {counts}\n{text}'
    assert code == 0, f'{what}: exit code {code}\n{text}'
    assert 'Traceback' not in text, f'{what}: a traceback\n{text}'
    assert left == [], f'{what}: processes left {left}\n{text}'
    assert 'sim_node' not in text and 'driver_node' not in text, f'{what}: a simulator or driver started\n{text}'
