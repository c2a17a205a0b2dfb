"""A real drive is recorded from its middle: ``nonplanar-record`` started 3 s (sim time) into a running graph.

Every node of the demo graph runs as its own process (lockstep simulator); this test watches /clock and starts
the standalone recorder (its own process, from a fresh shell) once sim time has passed 3 s, stops it with
SIGINT after the simulator has finished, and runs ``nonplanar-replay BAG --check`` on the bag.
"""

from __future__ import annotations

import os
import signal
import subprocess

import pytest
from recording_util import start_recorder
from rostest_util import fresh_domain_id, spin_until, stop_process

from nonplanar_bringup.graph import demo_graph
from nonplanar_bringup.launcher import start_processes, stop_processes
from nonplanar_msgs_py import TOPICS, DiagnosticReport, OdometryState
from nonplanar_safety.recording.bag import read_contract
from nonplanar_safety.recording.replay import check_bag

pytestmark = [pytest.mark.multiprocess, pytest.mark.ros, pytest.mark.slow]
NS = '/ego'
RECORD_FROM_S = 3.0  # [s] sim time at which the recorder is started
SIM_SECONDS = 5.0  # [s] the simulator runs this long, then exits (about 0.3 x real time on 2 busy cores)


def test_a_bag_recorded_from_3_s_into_the_run_passes_the_check_with_the_skipped_cycles_reported(tmp_path):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rosgraph_msgs.msg import Clock

    domain = fresh_domain_id()
    env = {**os.environ, 'ROS_DOMAIN_ID': str(domain), 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    bag = tmp_path / 'midrun'
    context = rclpy.context.Context()
    rclpy.init(context=context, domain_id=domain)
    node = rclpy.create_node('clock_watch', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    sim_time = [0.0]

    def on_clock(msg):
        sim_time[0] = msg.clock.sec + msg.clock.nanosec * 1e-9

    node.create_subscription(Clock, TOPICS['clock'].name, on_clock, TOPICS['clock'].qos)
    specs = demo_graph(duration=SIM_SECONDS, overrides={'sim_node': {'exit_on_done': True}})
    procs, recorder, output = [], None, ''
    try:
        procs = start_processes(specs, NS, env=env)
        sim = procs[0]
        assert spin_until(executor, lambda: sim_time[0] >= RECORD_FROM_S, 90.0), f'sim time {sim_time[0]} s'
        recorder = start_recorder(['-o', str(bag), '--ros-args', '-r', f'__ns:={NS}'], domain)
        assert spin_until(executor, lambda: sim.poll() is not None, 120.0), 'the simulation did not finish'
        assert sim.returncode == 0
        code, output = stop_process(recorder, signal.SIGINT, timeout_s=40)
        assert code == 0, output
    finally:
        if recorder is not None and recorder.poll() is None:
            recorder.kill()
            recorder.communicate()
        for p in procs[1:]:  # one at a time (see test_graph_multiprocess)
            stop_processes([p])
        if procs and procs[0].poll() is None:  # the simulator, when the run did not end it
            stop_processes(procs[:1])
        executor.shutdown()
        node.destroy_node()
        context.try_shutdown()

    data = read_contract(bag, {'odom': OdometryState, 'diagnostics': DiagnosticReport}, NS)
    first_odom_s = min(v.stamp_ns for _, v in data['odom']) * 1e-9
    assert first_odom_s >= RECORD_FROM_S, f'the bag starts at {first_odom_s} s: not recorded from the middle'
    proc = subprocess.run(
        ['nonplanar-replay', str(bag), '--check'], capture_output=True, text=True, timeout=120, check=False
    )
    print(proc.stdout)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert proc.stderr == ''
    report = check_bag(bag)
    assert report.ok
    # At least ~0.5 s of sim time is recorded (planner 20 Hz, EBD 100 Hz; the EBD's first 20 checked cycles are
    # the filter's settling window): enough to have checked something real.
    assert report.safety.checked >= 5 and report.ebd.checked >= 20, (report.safety, report.ebd)
    # Every cycle the bag holds a diagnostic of is accounted for: checked, settling or skipped with a reason.
    statuses = [st for _, r in data['diagnostics'] for st in r.statuses]
    # Each status is named after its node's fully qualified name under NS, with a hardware_id (issue 17).
    assert all(st.name.startswith(f'{NS}/') and st.hardware_id for st in statuses), {st.name for st in statuses}
    planner = [st for st in statuses if st.name == f'{NS}/safety_node: planner' and 'odom_stamp_ns' in dict(st.values)]
    ebd = [st for st in statuses if st.name == f'{NS}/ebd_node: allocation' and 'imu_stamp_ns' in dict(st.values)]
    assert report.safety.checked + report.safety.skipped == len(planner)
    assert report.ebd.checked + report.ebd.settling + report.ebd.skipped == len(ebd)
    for check in (report.safety, report.ebd):
        if check.before_start:
            assert f'{check.what}: {check.before_start} cycles skipped before the first one' in proc.stdout
