"""The whole graph as separate processes on loopback, recorded, and read back with rosbags and mcap_ros2."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from rostest_util import fresh_domain_id, spin_until

from nonplanar_bringup.graph import demo_graph
from nonplanar_bringup.launcher import start_processes, stop_processes
from nonplanar_msgs_py import TOPICS

pytestmark = [pytest.mark.multiprocess, pytest.mark.ros, pytest.mark.slow]
NS = '/ego'
SIM_SECONDS = 2.0
RATE_HZ = 100.0  # sim_node publish_rate_hz
SIM_TOPICS = ('odom', 'imu', 'clock', 'sim_wheels', 'sim_tire_forces', 'sim_state', 'sim_events')
#: Contract topics no node of the demo graph publishes (an optional input of safety_node).
UNPUBLISHED = ('friction_estimate',)


def _name(key):
    name = TOPICS[key].name
    return name if name.startswith('/') else f'{NS}/{name}'


def test_graph_processes_recorded_and_read_back_with_rosbags_and_mcap_ros2(tmp_path):
    """Every node its own process (installed executables), the recorder in this test process.

    Order, so that the bag holds the run from t = 0: the recorder, then every node but the simulator,
    then (once the recorder has matched their publishers) the simulator, which waits until odom and
    /clock each have 5 subscribers (driver, road map, safety, EBD, recorder) before its first step.
    """
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from nonplanar_safety.recording.recorder import Recorder

    domain = fresh_domain_id()
    env = {**os.environ, 'ROS_DOMAIN_ID': str(domain), 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    bag = tmp_path / 'graph_bag'
    context = rclpy.context.Context()
    rclpy.init(context=context, domain_id=domain)
    node = rclpy.create_node(
        'recorder', namespace=NS, context=context, parameter_overrides=[Parameter('use_sim_time', value=True)]
    )
    recorder = Recorder(str(bag), node=node)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    specs = demo_graph(
        duration=SIM_SECONDS, overrides={'sim_node': {'exit_on_done': True, 'lockstep_start_subscribers': 5}}
    )
    assert specs[0].name == 'sim_node'
    procs, sim_procs = [], []
    try:
        procs = start_processes(specs[1:], NS, env=env)
        others = [k for k in TOPICS if k not in SIM_TOPICS + UNPUBLISHED]
        assert spin_until(
            executor,
            lambda: all(recorder.topics[_name(k)].subscription.get_publisher_count() > 0 for k in others),
            30.0,
        ), 'the recorder did not match the nodes'
        sim_procs = start_processes(specs[:1], NS, env=env)
        sim = sim_procs[0]
        assert spin_until(executor, lambda: sim.poll() is not None, 90.0), 'the simulation did not finish'
        assert sim.returncode == 0
        # Everything the nodes published before the simulator stopped is delivered (reliable QoS).
        spin_until(
            executor, lambda: recorder.counts.get(_name('steering'), 0) >= round(SIM_SECONDS * RATE_HZ) + 1, 10.0
        )
    finally:
        # one at a time, in start order (several Fast DDS participants leaving at once is where a rare
        # teardown hang was seen; run_node bounds it, see nonplanar_safety.nodes.runtime.run_node)
        codes = [c for p in procs for c in stop_processes([p])]
        # the simulator ends the run itself (its exit code is checked above); stopped here only if it did not
        for p in sim_procs:
            if p.poll() is None:
                stop_processes([p])
        executor.remove_node(node)
        counts_written = recorder.close()
        executor.shutdown()
        node.destroy_node()
        context.try_shutdown()
    assert all(c == 0 for c in codes), codes
    assert not recorder.errors

    # --- read back with the independent rosbags library (bag folder with metadata.yaml)
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        odom_conns = [c for c in reader.connections if c.topic == _name('odom')]
        for conn, _, raw in reader.messages(connections=odom_conns):
            assert reader.deserialize(raw, conn.msgtype).header.frame_id == 'map'
    assert counts == dict(counts_written)
    # --- and with mcap_ros2's decoder
    from mcap_ros2.reader import read_ros2_messages

    mcap_counts: dict[str, int] = {}
    for m in read_ros2_messages(str(next(bag.glob('*.mcap')))):
        mcap_counts[m.channel.topic] = mcap_counts.get(m.channel.topic, 0) + 1
    assert mcap_counts == {t: n for t, n in counts.items() if n}

    for key in TOPICS:
        if key in UNPUBLISHED:
            assert counts.get(_name(key), 0) == 0, key
            continue
        assert counts.get(_name(key), 0) > 0, f'{key} missing from the bag: {counts}'
    odom = counts[_name('odom')]
    assert odom == round(SIM_SECONDS * RATE_HZ) + 1  # t = 0 and one per lockstep period
    for key in ('imu', 'sim_wheels', 'sim_tire_forces', 'sim_state', 'steering', 'brake_pedal', 'clock'):
        assert counts[_name(key)] == odom, key  # one per period; the driver answers every odometry
    assert counts[_name('wheel_brake_command')] >= counts[_name('imu')]  # one per IMU sample at least
    # Planner at 20 Hz, patch at 10 Hz of sim time (+-1 for the phase of the first period).
    assert abs(counts[_name('brake_correction')] - 20 * SIM_SECONDS) <= 1
    assert abs(counts[_name('road_patch')] - 10 * SIM_SECONDS) <= 1
    assert counts[_name('road_map')] == 1
    assert Path(bag / 'metadata.yaml').is_file()
