"""driver_node in-process on sim time: one steering + one pedal per odometry with its stamp, lane keeping
sign, pedal profiles, invalid parameters and odometry; and the multi-process lockstep run with sim_node."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rclpy.parameter import Parameter
from rostest_util import NodeHarness, fresh_domain_id, spin_until, start_in_fresh_shell, stop_process
from scipy.spatial.transform import Rotation

from nonplanar_msgs_py import (
    TOPICS,
    BrakePedal,
    ClockTime,
    DiagnosticReport,
    LossOfControlReport,
    OdometryState,
    SteeringCommand,
)
from nonplanar_safety.road import GRAVITY

ROOT = Path(__file__).resolve().parents[2]
CONFIG_DIR = ROOT / 'ros2_ws/src/nonplanar_sim_bridge/config'
MASS = 1500.0  # config/sim.yaml vehicle.mass


class Harness(NodeHarness):
    """DriverNode plus a peer that plays the simulator (odometry, /clock)."""

    def __init__(self, context):
        from nonplanar_sim_bridge.nodes.driver_node import DriverNode

        node = DriverNode(context=context, namespace='/ego')
        outputs = {'steering': SteeringCommand, 'brake_pedal': BrakePedal, 'diagnostics': DiagnosticReport}
        super().__init__(context, node, outputs=outputs, inputs=('odom', 'clock'))
        self.got = self.received

    def odom(self, t_ns, s=10.0, y=0.0, heading=0.0, speed=15.0):
        """Publish odometry on the straight road (reference line along world x) and wait for the answer."""
        n = len(self.got['steering'])
        self.pubs['clock'].publish(ClockTime(t_ns).to_msg())
        msg = OdometryState(
            stamp_ns=t_ns,
            position=(s, y, 0.55),
            orientation=Rotation.from_euler('z', heading).as_quat(),
            linear_velocity=(speed, 0.0, 0.0),
            angular_velocity=(0.0, 0.0, 0.0),
        ).to_msg()
        self.pubs['odom'].publish(msg)
        return spin_until(
            self.executor, lambda: len(self.got['steering']) > n and len(self.got['brake_pedal']) > n, 5.0
        )


def _context(overrides):
    import rclpy

    context = rclpy.context.Context()
    args = ['--ros-args', '--params-file', str(CONFIG_DIR / 'driver_node.yaml')]
    for k, v in overrides.items():
        args += ['-p', f'{k}:={v}']
    rclpy.init(args=args, context=context)
    return context


@pytest.fixture
def make_harness():
    made = []

    def make(**overrides):
        context = _context({'road': 'straight', **overrides})
        h = Harness(context)
        made.append((h, context))
        return h

    yield make
    for h, context in made:
        h.close()
        context.try_shutdown()


def test_shipped_yaml_is_loaded(make_harness):
    node = make_harness().node
    assert node.get_parameter('use_sim_time').value is True
    assert node.get_parameter('brake_profile').value == 'none'
    assert node.get_parameter('k_y').value == 0.12
    assert node.cfg.vehicle.mass == MASS


def test_one_steering_and_one_pedal_per_odometry_with_its_stamp(make_harness):
    h = make_harness()
    stamps = [1_000_000_000 + k * 10_000_000 for k in range(8)]
    for t in stamps:
        assert h.odom(t, s=10.0 + 0.15 * (t - stamps[0]) * 1e-8, y=0.4), f'no answer to odometry at {t}'
    spin_until(h.executor, lambda: False, 0.1)  # nothing extra arrives
    assert [m.stamp_ns for m in h.got['steering']] == stamps
    assert [m.stamp_ns for m in h.got['brake_pedal']] == stamps
    # 0.4 m left of the lane centre, heading along the lane: steer right (negative), P part -k_y y = -0.048 rad;
    # the integral adds -k_i * 0.4 m * 0.07 s < 1e-3 rad
    assert h.got['steering'][-1].angle == pytest.approx(-0.12 * 0.4, abs=1e-3)
    assert all(m.force == 0.0 for m in h.got['brake_pedal'])  # profile none


def test_heading_error_is_corrected(make_harness):
    h = make_harness()
    assert h.odom(1_000_000_000, heading=0.1)  # pointing 0.1 rad left of the lane
    assert h.got['steering'][-1].angle == pytest.approx(-0.9 * 0.1, abs=1e-6)


def test_impulsive_pedal_after_the_delay(make_harness):
    h = make_harness(brake_profile='impulsive', brake_decel=5.0, brake_delay=0.05)
    t0 = 2_000_000_000
    for k in range(10):
        assert h.odom(t0 + k * 10_000_000, s=10.0 + 0.15 * k)
    forces = np.array([m.force for m in h.got['brake_pedal']])
    # the delay counts from the first odometry: 0 for t < 50 ms, then -m * 5 m/s^2
    np.testing.assert_array_equal(forces[:5], 0.0)
    np.testing.assert_allclose(forces[5:], -MASS * 5.0)
    assert h.got['brake_pedal'][-1].travel == pytest.approx(5.0 / GRAVITY)


def test_invalid_parameters_refused(make_harness):
    h = make_harness()
    node = h.node
    for name, value in (('brake_force', 100.0), ('brake_profile', 'sometimes'), ('k_y', -1.0), ('road', 'crest')):
        assert not node.set_parameters([Parameter(name, value=value)])[0].successful, name
    assert node.cfg.driver.brake_force == 0.0 and node.cfg.driver.brake_profile == 'none'
    assert node.set_parameters([Parameter('k_theta', value=1.2)])[0].successful
    assert node.cfg.driver.k_theta == 1.2


def test_invalid_odometry_is_ignored_with_a_warning(make_harness):
    h = make_harness()
    msg = OdometryState(1_000_000_000, (10.0, 0.0, 0.55), (0, 0, 0, 1), (15.0, 0, 0), (0, 0, 0)).to_msg()
    msg.twist.twist.linear.x = float('nan')
    h.pubs['odom'].publish(msg)
    assert spin_until(h.executor, lambda: h.node.rejected == 1, 5.0)
    assert spin_until(h.executor, lambda: any(st.level == 1 for r in h.got['diagnostics'] for st in r.statuses), 5.0), (
        'no WARN diagnostic'
    )
    assert h.got['steering'] == []  # no answer to an invalid message
    assert h.odom(1_010_000_000)  # still answering


# ----------------------------------------------------------------------------- multi-process


@pytest.mark.multiprocess
def test_sim_and_driver_processes_run_in_lockstep():
    """sim_node + driver_node from fresh shells, lockstep, 2 s of sim time at 20 m/s into the U-turn, from 40 m.

    Without braking the paper's U-turn (R 25 m, 30 % off-camber) is lost at 20 m/s: the driver alone cannot
    hold the lane, so the run must report a loss of control within the 2 s (the turn starts at s = 60 m)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    domain = fresh_domain_id()
    context = rclpy.context.Context()
    rclpy.init(context=context, domain_id=domain)
    node = rclpy.create_node('lockstep_probe', namespace='/ego', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    got = {'odom': [], 'sim_events': [], 'steering': []}
    subs = {}
    for key, codec in (('odom', OdometryState), ('sim_events', LossOfControlReport), ('steering', SteeringCommand)):
        spec = TOPICS[key]
        subs[key] = node.create_subscription(
            spec.msg_type, spec.name, lambda m, k=key, c=codec: got[k].append(c.from_msg(m)), spec.qos
        )
    ns = '-r __ns:=/ego'
    driver_cmd = f'driver_node --ros-args {ns} --params-file {CONFIG_DIR / "driver_node.yaml"}'
    driver = start_in_fresh_shell(driver_cmd, domain)
    sim = None
    try:
        assert spin_until(executor, lambda: subs['steering'].get_publisher_count() > 0, 20.0), 'no driver_node'
        # the sim starts stepping once it sees the driver and two odom subscribers (the driver and this probe)
        sim = start_in_fresh_shell(
            f'sim_node --ros-args {ns} --params-file {CONFIG_DIR / "sim_node.yaml"} -p duration:=2.0 '
            '-p initial_s:=40.0 -p exit_on_done:=true -p lockstep_timeout:=2.0 -p lockstep_start_subscribers:=2',
            domain,
        )
        done = spin_until(executor, lambda: sim.poll() is not None, timeout_s=40.0)
        sim_rc, sim_out = stop_process(sim, timeout_s=15)
        assert done, f'sim_node did not finish 2 s of sim time in 40 s:\n{sim_out}'
        assert sim_rc == 0, sim_out
        assert 'duration reached at sim time 2.000 s' in sim_out
        assert 'no answer' not in sim_out, 'lockstep timed out: the driver did not answer'
        # sim/events is re-published at the end, stamped with the final sim time: sim time advanced by 2 s
        assert spin_until(executor, lambda: any(r.stamp_ns == 2_000_000_000 for r in got['sim_events']), 5.0)
        assert got['sim_events'][0].stamp_ns == 0  # the first (latched) report, before any step
        final = next(r for r in got['sim_events'] if r.stamp_ns == 2_000_000_000)
        kinds = {e.kind for e in final.events}
        assert kinds & {'sideslip', 'lane_departure', 'spin'}, final
        assert all(0 < e.t_ns <= 2_000_000_000 for e in final.events)
        assert f'loss of control: {final.events[0].kind}' in sim_out
        # the probe saw the run from t = 0 (the sim waited for it), on the 10 ms grid, in order (a slow probe
        # may lose samples: depth-10 history at 2-3x real time)
        stamps = [o.stamp_ns for o in got['odom']]
        assert stamps[0] == 0 and len(stamps) > 20
        assert all(s % 10_000_000 == 0 for s in stamps) and all(np.diff(stamps) > 0)
        assert got['steering'] and got['steering'][-1].stamp_ns >= got['odom'][0].stamp_ns
    finally:
        try:
            if sim is not None and sim.poll() is None:
                stop_process(sim, timeout_s=15)
            drv_rc, drv_out = stop_process(driver, timeout_s=15)
        finally:
            executor.shutdown()
            node.destroy_node()
            context.try_shutdown()
    assert drv_rc == 0, drv_out


def test_off_road_odometry_holds_the_steering_and_reports_error(make_harness):
    h = make_harness()
    assert h.odom(1_000_000_000, y=0.5)
    held = h.got['steering'][-1].angle
    assert held < 0.0
    assert h.odom(1_010_000_000, y=30.0)  # 30 m beside a road 6 m half wide: off the road, still answered
    assert h.got['steering'][-1].angle == held
    assert spin_until(
        h.executor,
        lambda: any(st.level == 2 and 'off the road' in st.message for r in h.got['diagnostics'] for st in r.statuses),
        5.0,
    ), 'no ERROR diagnostic for odometry off the road'
