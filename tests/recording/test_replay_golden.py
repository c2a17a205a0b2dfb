"""Replay regression on the golden bags of tests/data (re-bless with tools/make_golden_bags.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

from nonplanar_msgs_py import BrakeCorrection
from nonplanar_safety.recording.bag import BagWriter, bag_info, read_bag, read_raw
from nonplanar_safety.recording.replay import check_bag, main

DATA = Path(__file__).resolve().parents[1] / 'data'
GOLDEN = sorted(DATA.glob('golden_*.mcap'))
SAFETY_YAML = Path(__file__).resolve().parents[2] / 'ros2_ws/src/nonplanar_safety/config/safety_node.yaml'


def test_there_are_golden_bags():
    assert len(GOLDEN) >= 2, 'run tools/make_golden_bags.py'


@pytest.mark.parametrize('bag', GOLDEN, ids=lambda p: p.stem)
def test_golden_bag_replays_within_tolerance(bag, capsys):
    assert main([str(bag), '--check']) == 0, capsys.readouterr().out
    report = check_bag(bag)
    # Enough of the drive is checked: 3 s at 20 Hz planning and 100 Hz EBD, minus start-up.
    assert report.safety_cycles >= 40 and report.ebd_cycles >= 250
    assert report.max_correction_error <= 1.0 and report.max_torque_error <= 0.5


def _rewrite(src: Path, dst: Path, topic: str, change) -> None:
    """Copy ``src`` to ``dst`` with ``change(i, msg)`` applied to the messages of ``topic``."""
    info = bag_info(src)
    writer = BagWriter(dst)
    for name, t in info.topics.items():
        writer.add_topic(name, t.msg_type, [])
    msgs = sorted((m.log_time_ns, name, m) for name, ms in read_raw(src).items() for m in ms)
    index = 0
    for _, name, m in msgs:
        data = m.data
        if name == topic:
            msg = deserialize_message(data, JointState)
            data = serialize_message(change(index, msg))
            index += 1
        writer.write(name, data, m.log_time_ns, m.publish_time_ns)
    writer.close()


def test_a_perturbed_recording_fails_the_check_with_a_readable_report(tmp_path, capsys):
    bag = GOLDEN[0]

    def perturb(i, msg):
        value = BrakeCorrection.from_msg(msg)
        if i >= 30:  # from the 31st correction on, 20 N more braking than the core computes
            value = BrakeCorrection(value.stamp_ns, value.f1_minus_b - 20.0, value.f1_target - 20.0, value.b_nominal)
        return value.to_msg()

    perturbed = tmp_path / 'perturbed.mcap'
    _rewrite(bag, perturbed, '/ego/safety/brake_correction', perturb)
    assert main([str(perturbed), '--check']) == 1
    out = capsys.readouterr().out
    assert 'MISMATCH' in out and 'correction' in out
    report = check_bag(perturbed)
    assert len(report.mismatches) > 10
    # The check re-solves the recorded cycle: on another CPU the solve differs from the recording by ~1e-5 N (other
    # SIMD paths in BLAS / Clarabel; 8.7e-6 N measured on an AMD EPYC for a bag recorded on Intel). 1e-3 N keeps a
    # 100x margin over that and is still 2e4 times finer than the 20 N perturbation the report must show.
    assert report.mismatches[0].error == pytest.approx(20.0, abs=1e-3)


def test_a_changed_safety_configuration_moves_the_output_beyond_tolerance(tmp_path):
    # A 10 % lower adherence in the core (as a code change of the limits would): the check must catch it.
    changed = tmp_path / 'safety_node.yaml'
    changed.write_text(SAFETY_YAML.read_text().replace('mu: 1.0', 'mu: 0.9'))
    assert 'mu: 0.9' in changed.read_text()
    report = check_bag(GOLDEN[0], safety_params=changed)
    assert not report.ok and any(m.what == 'correction' for m in report.mismatches)


def test_bad_input_gives_exit_code_2_and_a_message(tmp_path, capsys):
    assert main([str(tmp_path / 'missing.mcap'), '--check']) == 2
    assert 'missing.mcap' in capsys.readouterr().err
    garbage = tmp_path / 'garbage.mcap'
    garbage.write_bytes(b'not an mcap file')
    assert main([str(garbage), '--check']) == 2
    assert 'Traceback' not in capsys.readouterr().err


@pytest.mark.multiprocess
def test_republish_sends_the_recorded_inputs_into_live_subscribers(ros_context_on_fresh_domain):
    """`nonplanar-replay BAG --rate R` in its own process; this process subscribes like a live node would."""
    import os
    import subprocess

    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile
    from rostest_util import spin_until

    from nonplanar_msgs_py import TOPICS, OdometryState

    context, domain = ros_context_on_fresh_domain
    expected = {
        name: len(msgs)
        for name, msgs in read_raw(GOLDEN[0], ['/ego/odom', '/ego/imu', '/ego/road/patch', '/clock']).items()
    }
    node = rclpy.create_node('live_consumer', namespace='/ego', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    got = {name: [] for name in expected}
    for key in ('odom', 'imu', 'road_patch', 'clock'):
        spec = TOPICS[key]
        name = spec.name if spec.name.startswith('/') else f'/ego/{spec.name}'
        # Contract reliability/durability with a deep history: this consumer must not drop what it is sent.
        qos = QoSProfile(depth=1000, reliability=spec.qos.reliability, durability=spec.qos.durability)
        node.create_subscription(spec.msg_type, spec.name, lambda m, n=name: got[n].append(m), qos)
    env = {**os.environ, 'ROS_DOMAIN_ID': str(domain), 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    proc = subprocess.Popen(
        ['nonplanar-replay', str(GOLDEN[0]), '--rate', '20'],
        env=env,
        text=True,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
    )
    try:
        done = spin_until(executor, lambda: all(len(got[n]) >= c for n, c in expected.items()), 60.0)
        out, _ = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
        executor.shutdown()
        node.destroy_node()
    assert proc.returncode == 0, out
    assert done, {n: (len(got[n]), c) for n, c in expected.items()}
    assert {n: len(v) for n, v in got.items()} == expected
    first = OdometryState.from_msg(got['/ego/odom'][0])
    assert first.linear_velocity[0] == pytest.approx(20.0, abs=0.1)  # the recorded drive starts at 20 m/s


def test_the_wet_patch_bag_carries_the_stated_adherence_through_recorder_and_replay():
    """The recorded patches (schema 2) hold exactly the adherence the road states over each node's cell, and the
    recorded planner diagnostics say the map bound the plan; the replay check of that bag passes (above)."""
    from nonplanar_msgs_py import DiagnosticReport, RoadPatch
    from nonplanar_safety.road import Road
    from nonplanar_safety.road.lane_frame import LaneFrame
    from nonplanar_safety.road.patch import node_friction

    bag = DATA / 'golden_uturn_wet.mcap'
    road = Road.from_yaml(SAFETY_YAML.parents[1] / 'config/roads/uturn_wet_patch.yaml')
    msgs = read_bag(bag, ['/ego/road/patch', '/diagnostics'])
    patches = [RoadPatch.from_msg(m) for _, m in msgs['/ego/road/patch']]
    assert len(patches) >= 10 and {p.schema_version for p in patches} == {2}
    for p in patches:
        np.testing.assert_array_equal(p.mu, node_friction(LaneFrame(road), p.s, p.y))
    assert any((p.mu == 0.4).any() for p in patches)
    planner = [
        dict(st.values)
        for _, m in msgs['/diagnostics']
        for st in DiagnosticReport.from_msg(m).statuses
        if st.name.endswith('safety_node: planner')
    ]
    sources = [v['mu_binding_source'] for v in planner if v.get('status') == 'optimal']
    assert sources and set(sources) <= {'map', 'none'} and 'map' in sources


def test_a_cycle_is_re_run_with_the_friction_estimate_it_recorded(tmp_path):
    """The golden bag's cycles, each recorded as if it had planned with an estimate of mu 0.5 over 150 m: re-run
    with that estimate, the approach to the U-turn brakes harder than recorded, so the check reports mismatches;
    the same record with 'none' (no estimate) changes nothing. Exact round trip of the record itself, too."""
    from diagnostic_msgs.msg import DiagnosticArray, KeyValue

    from nonplanar_safety.adherence import AdherenceEstimate
    from nonplanar_safety.nodes.cycle_record import estimate_values, recorded_estimate

    est = AdherenceEstimate(0.5, 0.9, 150.0)
    assert recorded_estimate(dict(estimate_values(est))) == est and recorded_estimate({}) is None
    for name, values in (('with', estimate_values(est)), ('without', estimate_values(None))):
        info = bag_info(GOLDEN[0])
        writer = BagWriter(tmp_path / f'{name}.mcap')
        for topic, t in info.topics.items():
            writer.add_topic(topic, t.msg_type, [])
        msgs = sorted((m.log_time_ns, topic, m) for topic, ms in read_raw(GOLDEN[0]).items() for m in ms)
        for _, topic, m in msgs:
            data = m.data
            if topic == '/diagnostics':
                msg = deserialize_message(data, DiagnosticArray)
                for st in msg.status:
                    if st.name.endswith('safety_node: planner'):
                        st.values += [KeyValue(key=k, value=v) for k, v in values]
                data = serialize_message(msg)
            writer.write(topic, data, m.log_time_ns, m.publish_time_ns)
        writer.close()
    assert check_bag(tmp_path / 'without.mcap').ok
    report = check_bag(tmp_path / 'with.mcap')
    corrections = [m for m in report.mismatches if m.what == 'correction']
    assert corrections and all(m.recomputed < m.recorded for m in corrections)  # more braking (F1 - B < 0)
