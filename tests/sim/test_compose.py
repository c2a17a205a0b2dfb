"""Composition: several nodes of the graph in one process (graph_container, nonplanar-launch --compose)."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest
from rostest_util import fresh_domain_id, spin_until, start_in_fresh_shell, stop_process, wait_exit

from nonplanar_msgs_py import TOPICS, BrakeCorrection

# Most tests run the nodes in a child python; the others start rclpy in this process.
pytestmark = [pytest.mark.multiprocess, pytest.mark.ros]

SIM_SECONDS = 2.0


def _python(code: str, timeout_s: float = 60.0) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, '-c', textwrap.dedent(code)], capture_output=True, text=True, timeout=timeout_s
    )


@pytest.mark.parametrize('executor', ['single', 'events'])
def test_run_nodes_composes_nodes_on_one_executor_and_stops_cleanly(executor):
    """Two nodes in one process: both up (one sees the other's topic), then an external shutdown ends both."""
    out = _python(
        f"""
        import rclpy
        from rclpy.node import Node
        from std_msgs.msg import String
        from nonplanar_safety.nodes.runtime import run_nodes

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

        rc = run_nodes([talker, listener], [], executor={executor!r})
        print('rc', rc, 'got', got[:3], 'ok', rclpy.ok())
        """
    )
    assert out.returncode == 0, out.stdout + out.stderr
    assert "rc 0 got ['hi', 'hi', 'hi'] ok False" in out.stdout


@pytest.mark.parametrize('executor', ['single', 'events'])
def test_a_callback_cut_off_by_the_shutdown_ends_the_run_cleanly(executor):
    """SIGINT shuts the context down from another thread while a callback may be publishing (the lockstep loop is
    always in a callback): its 'context is invalid' error ends the run like the shutdown, exit code 0."""
    out = _python(
        f"""
        import rclpy
        from std_msgs.msg import String
        from nonplanar_safety.nodes.runtime import run_nodes

        def node():
            n = rclpy.create_node('cut_off')
            pub = n.create_publisher(String, 'chatter', 10)

            def tick():
                rclpy.try_shutdown()  # what the SIGINT handler does, here at the worst moment
                pub.publish(String(data='after the shutdown'))

            n.create_timer(0.01, tick)
            return n

        raise SystemExit(run_nodes([node], [], executor={executor!r}))
        """
    )
    assert out.returncode == 0, out.stdout + out.stderr
    assert 'Traceback' not in out.stderr, out.stderr


@pytest.mark.parametrize('executor', ['single', 'events'])
def test_idle_nodes_wait_without_burning_a_core_and_stop_on_sigint(executor):
    """rclpy 7.1.6's EventsExecutor.spin() busy-waits and ignores SIGINT; run_nodes spins it with spin_once and a
    timeout instead. Idle for 1.5 s (a 10 Hz timer): well under a quarter of a core, then SIGINT ends it."""
    code = textwrap.dedent(
        f"""
        import resource, signal, threading, os, time
        import numpy  # imported by rclpy's node creation (service_msgs) and every node module: not idle time
        import rclpy
        from nonplanar_safety.nodes.runtime import run_nodes

        def node():
            n = rclpy.create_node('idle')
            n.create_timer(0.1, lambda: None)
            return n

        def report_then_interrupt():
            u = resource.getrusage(resource.RUSAGE_SELF)
            print('cpu', u.ru_utime + u.ru_stime - CPU0, flush=True)
            os.kill(os.getpid(), signal.SIGINT)

        u = resource.getrusage(resource.RUSAGE_SELF)
        CPU0 = u.ru_utime + u.ru_stime
        threading.Timer(1.5, report_then_interrupt).start()
        raise SystemExit(run_nodes([node], [], executor={executor!r}))
        """
    )
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=30)
    assert out.returncode == 0, out.stdout + out.stderr
    cpu = float(out.stdout.split('cpu', 1)[1].split()[0])
    assert cpu < 0.375, f'{cpu:.2f} s of CPU in 1.5 s idle'  # node creation included


def test_run_nodes_reports_an_invalid_node_and_destroys_the_ones_already_created():
    out = _python(
        """
        from rclpy.node import Node
        from nonplanar_safety.nodes.runtime import run_nodes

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


def test_container_command_line_parameters_win_over_the_graph_values_and_the_shipped_files(tmp_path):
    """As with ros2 run: shipped file < the graph's values (demo_graph) < the container's own --ros-args -p."""
    import rclpy

    from nonplanar_bringup.graph import demo_graph
    from nonplanar_bringup.launcher import container_init_args, create_node

    specs = {s.name: s for s in demo_graph(duration=3.0)}
    chosen = [specs['sim_node'], specs['driver_node']]
    argv = ['graph_container', 'sim_node', 'driver_node', '--duration', '3.0']
    argv += ['--ros-args', '-p', 'lockstep_correction_period:=0.0', '-p', 'k_y:=0.2']
    context = rclpy.context.Context()
    rclpy.init(args=container_init_args(chosen, argv, tmp_path), context=context)
    nodes = []
    try:
        sim, driver = (create_node(spec, '/ego', context, overrides_in_arguments=True) for spec in chosen)
        nodes = [sim, driver]
        value = lambda node, name: node.get_parameter(name).value  # noqa: E731
        assert value(sim, 'lockstep_correction_period') == 0.0  # command line over the graph's 0.05
        assert value(sim, 'duration') == 3.0 and value(sim, 'mode') == 'lockstep'  # the graph's values
        assert value(sim, 'lockstep_timeout') == 0.5  # the shipped file's
        assert value(driver, 'k_y') == 0.2 and value(driver, 'use_sim_time') is True
        assert not value(sim, 'use_sim_time')
    finally:
        for node in nodes:
            node.destroy_node()
        context.try_shutdown()


@pytest.mark.multiprocess
@pytest.mark.slow
def test_composed_graph_runs_the_lockstep_to_the_end_with_the_planner_in_the_other_process(
    ros_context_on_fresh_domain,
):
    """nonplanar-launch --compose: two graph_container processes; the run ends when the simulator's does.

    The simulator (loop container) waits for the four odom subscribers of both containers before its first
    step, runs its duration without a lockstep timeout, and the planner in the other process publishes the
    brake correction at 20 Hz of sim time throughout (a probe in this process counts it), also under load.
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
    # the probe may match after the first steps; from then on the planner kept its 20 Hz of sim time: it is in
    # the lockstep (lockstep_correction_period), so not a cycle is skipped however loaded the machine is. A
    # cycle may run up to the allowed latency late (the clock one output period on): gaps of 50 +- 10 ms.
    assert 'stopped answering' not in output
    assert len(stamps) >= 10, stamps
    gaps = [(b - a) * 1e-9 for a, b in zip(stamps[:-1], stamps[1:], strict=True)]
    assert max(gaps) <= 0.05 + 0.01 + 1e-6, gaps
    assert stamps[-1] * 1e-9 >= SIM_SECONDS - 0.1


@pytest.mark.multiprocess
def test_parameters_of_a_node_in_an_events_container_are_set_and_refused_over_ros(ros_context_on_fresh_domain):
    """ros2 param through the parameter services of a node hosted on the EventsExecutor: a valid value is
    taken, one out of its descriptor's range is refused with the reason."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    context, domain = ros_context_on_fresh_domain
    node = rclpy.create_node('param_probe', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    proc = start_in_fresh_shell('graph_container ebd_node --executor events', domain)
    client = AsyncParameterClient(node, '/ego/ebd_node')
    try:
        assert spin_until(executor, client.services_are_ready, 30.0), 'ebd_node parameter services not found'
        results = []
        for value in (0.3, 99.0):
            future = client.set_parameters([Parameter('correction_timeout', value=value)])
            assert spin_until(executor, future.done, 10.0)
            results.append(future.result().results[0])
        got = client.get_parameters(['correction_timeout'])
        assert spin_until(executor, got.done, 10.0)
    finally:
        code, output = stop_process(proc, timeout_s=15)
        executor.shutdown()
        node.destroy_node()
    assert results[0].successful, results[0].reason
    assert not results[1].successful and 'correction_timeout' in results[1].reason
    assert got.result().values[0].double_value == pytest.approx(0.3)
    assert code == 0, output


@pytest.mark.multiprocess
@pytest.mark.slow
def test_composed_lockstep_loop_is_deterministic_on_either_executor():
    """The loop container without the planner (which the lockstep does not wait for): the coasting car leaves
    the uturn, and every loss-of-control event has the same time and value on both executors and on a rerun."""
    import re

    events = {}
    for run, executor in enumerate(('events', 'events', 'single')):
        proc = start_in_fresh_shell(
            f'graph_container sim_node driver_node ebd_node --executor {executor} --no-safety --duration 4.5',
            fresh_domain_id() + run,
        )
        code, output = wait_exit(proc, 90.0)
        assert code == 0, output
        assert '(0 lockstep timeouts)' in output
        events[run] = re.findall(r'loss of control: (\w+) at t = ([0-9.]+) s \(value ([-0-9.e]+)', output)
    assert events[0], 'the coasting car was expected to lose control in the uturn'
    assert events[0] == events[1] == events[2]
