"""Composition: several nodes of the graph in one process (graph_container, nonplanar-launch --compose)."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest
from rostest_util import fresh_domain_id, spin_until, start_in_fresh_shell, wait_exit

from nonplanar_msgs_py import TOPICS, BrakeCorrection

SIM_SECONDS = 2.0


def _python(code: str, timeout_s: float = 60.0) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, '-c', textwrap.dedent(code)], capture_output=True, text=True, timeout=timeout_s
    )


def test_run_nodes_composes_nodes_on_one_executor_and_stops_cleanly():
    """Two nodes in one process: both up (one sees the other's topic), then an external shutdown ends both."""
    out = _python(
        """
        import rclpy
        from rclpy.node import Node
        from std_msgs.msg import String
        from nonplanar_safety.nodes.common import run_nodes

        got = []

        def talker():
            node = Node('talker')
            pub = node.create_publisher(String, 'chatter', 10)
            node.create_timer(0.01, lambda: pub.publish(String(data='hi')))
            return node

        def listener():
            node = Node('listener')

            def on_msg(msg):
                got.append(msg.data)
                if len(got) == 3:
                    rclpy.try_shutdown()  # an external shutdown: the executor ends, teardown follows

            node.create_subscription(String, 'chatter', on_msg, 10)
            return node

        rc = run_nodes([talker, listener], [])
        print('rc', rc, 'got', got[:3], 'ok', rclpy.ok())
        """
    )
    assert out.returncode == 0, out.stdout + out.stderr
    assert "rc 0 got ['hi', 'hi', 'hi'] ok False" in out.stdout


def test_run_nodes_reports_an_invalid_node_and_destroys_the_ones_already_created():
    out = _python(
        """
        from rclpy.node import Node
        from nonplanar_safety.nodes.common import run_nodes

        created = []

        class Probe(Node):
            def destroy_node(self):
                print('destroyed', self.get_name(), flush=True)
                return super().destroy_node()

        def bad():
            raise ValueError('mu: 7.0 is outside [0.01, 3.0]')

        raise SystemExit(run_nodes([lambda: Probe('first'), bad], []))
        """
    )
    assert out.returncode == 2, out.stdout + out.stderr
    assert 'error: mu: 7.0 is outside [0.01, 3.0]' in out.stdout
    assert 'destroyed first' in out.stdout


def test_container_refuses_names_that_are_not_nodes_of_the_graph():
    proc = start_in_fresh_shell('graph_container sim_node not_a_node', fresh_domain_id())
    code, output = wait_exit(proc, 60.0)
    assert code == 2, output
    assert "nodes must be distinct names of the graph ['driver_node', 'ebd_node', 'road_map_node'" in output
    assert "got ['sim_node', 'not_a_node']" in output


@pytest.mark.multiprocess
def test_composed_graph_runs_the_lockstep_to_the_end_with_the_planner_in_the_other_process(
    ros_context_on_fresh_domain,
):
    """nonplanar-launch --compose: two graph_container processes; the run ends when the simulator's does.

    The simulator (loop container) waits for the four odom subscribers of both containers before its first
    step, runs its duration without a lockstep timeout, and the planner in the other process publishes the
    brake correction at 20 Hz of sim time throughout (a probe in this process counts it).
    """
    from rclpy.executors import SingleThreadedExecutor

    context, domain = ros_context_on_fresh_domain
    import rclpy

    node = rclpy.create_node('compose_probe', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    spec = TOPICS['brake_correction']
    stamps: list[int] = []
    node.create_subscription(
        spec.msg_type, f'/ego/{spec.name}', lambda m: stamps.append(BrakeCorrection.from_msg(m).stamp_ns), spec.qos
    )
    proc = start_in_fresh_shell(f'nonplanar-launch --compose --duration {SIM_SECONDS}', domain)
    try:
        assert spin_until(executor, lambda: proc.poll() is not None, 90.0), 'the composed run did not end'
    finally:
        code, output = wait_exit(proc, 30.0)
        executor.shutdown()
        node.destroy_node()
    assert code == 0, output
    assert f'duration reached at sim time {SIM_SECONDS:.3f} s' in output, output
    assert '(0 lockstep timeouts)' in output
    assert 'loss of control' not in output
    assert 'configured: N=' in output  # the safety node of the planner container
    # the probe may match after the first steps; from then on the planner kept its 20 Hz of sim time
    assert len(stamps) >= 10, stamps
    gaps = [(b - a) * 1e-9 for a, b in zip(stamps[:-1], stamps[1:], strict=True)]
    assert max(gaps) <= 0.1 + 1e-6, gaps
    assert stamps[-1] * 1e-9 >= SIM_SECONDS - 0.1
