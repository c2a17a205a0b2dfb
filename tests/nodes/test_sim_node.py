"""sim_node in-process: lockstep advances exactly one period per answer, consistent stamps, IMU at rest,
invalid parameters and inputs, fail-safe on divergence. Bounded spins only (no fixed sleeps)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rclpy.parameter import Parameter
from rostest_util import NodeHarness, spin_until

from nonplanar_msgs_py import (
    BrakeCorrection,
    BrakePedal,
    ClockTime,
    DiagnosticReport,
    ImuSample,
    LossOfControlReport,
    OdometryState,
    SteeringCommand,
    TireForces,
    VehicleGroundTruth,
    WheelBrakeCommand,
    WheelGroundTruth,
)
from nonplanar_safety.road import GRAVITY

CONFIG = Path(__file__).resolve().parents[2] / 'ros2_ws/src/nonplanar_sim_bridge/config/sim_node.yaml'
PERIOD_NS = 10_000_000  # 100 Hz outputs = the lockstep period
OUTPUTS = {
    'odom': OdometryState,
    'imu': ImuSample,
    'clock': ClockTime,
    'sim_wheels': WheelGroundTruth,
    'sim_tire_forces': TireForces,
    'sim_state': VehicleGroundTruth,
    'sim_events': LossOfControlReport,
    'diagnostics': DiagnosticReport,
}


class Harness(NodeHarness):
    """SimNode plus a peer node that plays the driver (steering) and the EBD (brake command)."""

    def __init__(self, context):
        from nonplanar_sim_bridge.nodes.sim_node import SimNode

        node = SimNode(context=context, namespace='/ego')
        super().__init__(context, node, outputs=OUTPUTS, inputs=('steering', 'brake_pedal', 'wheel_brake_command'))
        self.got = self.received
        # lockstep starts once the steering publisher is seen: the first outputs are for t = 0
        assert spin_until(self.executor, lambda: len(self.got['odom']) >= 1, 10.0), 'no odometry at t = 0'

    def answer(self, angle=0.0, brake=None, pedal=0.0):
        """Answer the latest odometry like a driver (steering + pedal force ``pedal`` [N]) and optionally an
        EBD (``brake``: a WheelBrakeCommand message); wait for the next outputs."""
        n = len(self.got['odom'])
        stamp = self.got['odom'][-1].stamp_ns
        if brake is not None:
            self.pubs['wheel_brake_command'].publish(brake)
        self.pubs['brake_pedal'].publish(BrakePedal(stamp, force=pedal).to_msg())
        self.pubs['steering'].publish(SteeringCommand(stamp, angle).to_msg())
        keys = ('odom', 'imu', 'clock', 'sim_wheels', 'sim_tire_forces', 'sim_state')
        return spin_until(self.executor, lambda: all(len(self.got[k]) > n for k in keys), 5.0)

    def wait_status(self, name, predicate, timeout=5.0):
        """Wait until the latest diagnostic status ``name`` satisfies ``predicate``; return it (or None)."""

        def ok():
            st = _last_status(self.got['diagnostics'], name)
            return st is not None and predicate(st)

        return _last_status(self.got['diagnostics'], name) if spin_until(self.executor, ok, timeout) else None

    def drain(self, seconds=0.1):
        """Spin for a bounded wall time (to show that nothing else arrives)."""
        spin_until(self.executor, lambda: False, seconds)


def _make(overrides):
    import rclpy

    context = rclpy.context.Context()
    args = ['--ros-args', '--params-file', str(CONFIG)]
    for k, v in overrides.items():
        args += ['-p', f'{k}:={v}']
    rclpy.init(args=args, context=context)
    return context


@pytest.fixture
def make_harness():
    made = []

    def make(**overrides):
        base = {'road': 'straight', 'initial_speed': 10.0, 'lockstep_timeout': 30.0}
        context = _make({**base, **overrides})
        h = Harness(context)
        made.append((h, context))
        return h

    yield make
    for h, context in made:
        h.close()
        context.try_shutdown()


def _last_status(reports, name):
    for report in reversed(reports):
        for st in report.statuses:
            if st.name == name:
                return st
    return None


def test_shipped_yaml_is_loaded_and_use_sim_time_is_refused():
    import rclpy

    from nonplanar_sim_bridge.nodes.sim_node import SimNode

    context = _make({})
    try:
        node = SimNode(context=context)
        try:
            assert node.get_parameter('mode').value == 'lockstep'
            assert node.get_parameter('publish_rate_hz').value == 100.0
            assert node.get_parameter('road').value == 'uturn'
            assert node.get_parameter('use_sim_time').value is False
            assert node.cfg.steps_per_period == 10
            assert node.cfg.vehicle.mass == 1500.0  # from config/sim.yaml
        finally:
            node.destroy_node()
    finally:
        context.try_shutdown()
    context = rclpy.context.Context()
    rclpy.init(args=['--ros-args', '-p', 'use_sim_time:=true'], context=context)
    try:
        with pytest.raises(ValueError, match='use_sim_time'):
            SimNode(context=context)
    finally:
        context.try_shutdown()


@pytest.mark.parametrize(
    ('name', 'value', 'match'),
    [
        ('dt', '-0.001', 'dt out of range'),
        ('mode', 'warp', 'not one of'),
        ('publish_rate_hz', '300.0', 'multiple'),
        ('mu_profile', '10 20', 'triples'),
        ('mu_profile', '20 10 0.3', 's_start'),
        ('mu_profile', '0 10 wet', 'numbers'),
    ],
)
def test_invalid_start_parameters_are_refused(name, value, match):
    from nonplanar_sim_bridge.nodes.sim_node import SimNode

    context = _make({name: value})
    try:
        with pytest.raises(ValueError, match=match):
            SimNode(context=context)
    finally:
        context.try_shutdown()


def test_lockstep_advances_exactly_one_period_per_answer_with_consistent_stamps(make_harness):
    h = make_harness()
    node = h.node
    assert h.got['odom'][0].stamp_ns == 0 and node.steps == 0
    for k in range(1, 6):
        assert h.answer(angle=0.0), f'no odometry after answer {k}'
        # exactly one period (10 steps of 1 ms) per answer, and no more until the next answer
        assert node.steps == 10 * k
        assert h.got['odom'][-1].stamp_ns == k * PERIOD_NS
    h.drain(0.15)
    assert len(h.got['odom']) == 6 and node.steps == 50, 'advanced without an answer'
    # an answer stamped before the current time is not an answer, nor is steering without the pedal
    h.pubs['steering'].publish(SteeringCommand(3 * PERIOD_NS, 0.0).to_msg())
    h.pubs['brake_pedal'].publish(BrakePedal(3 * PERIOD_NS, force=0.0).to_msg())
    h.drain(0.15)
    h.pubs['steering'].publish(SteeringCommand(5 * PERIOD_NS, 0.0).to_msg())
    h.drain(0.15)
    assert len(h.got['odom']) == 6
    stamps = [o.stamp_ns for o in h.got['odom']]
    assert stamps == [k * PERIOD_NS for k in range(6)]
    for key in ('imu', 'clock', 'sim_wheels', 'sim_tire_forces', 'sim_state'):
        assert [m.stamp_ns for m in h.got[key]] == stamps, key
    # coasting straight at 10 m/s: s advances ~0.1 m per period (drag: < 0.1 % slower over 50 ms)
    states = h.got['sim_state']
    np.testing.assert_allclose(np.diff([st.s for st in states]), 0.1, rtol=2e-3)
    assert h.got['odom'][-1].position[0] == pytest.approx(0.5, rel=2e-3)
    wheels = h.got['sim_wheels'][-1]
    forces = h.got['sim_tire_forces'][-1]
    np.testing.assert_allclose(wheels.load, forces.fz)  # the same truth on both topics
    assert wheels.load.sum() == pytest.approx(1500.0 * GRAVITY, rel=1e-3)  # rolling on flat ground: loads = weight
    np.testing.assert_allclose(wheels.spin, 10.0 / 0.31, rtol=2e-3)  # free rolling
    assert h.got['sim_events'] and h.got['sim_events'][-1].events == ()  # latched, no loss of control
    assert node.lockstep_timeouts == 0
    # no sensor noise configured: the odometry is the truth, with zero covariances
    odom = h.got['odom'][-1]
    np.testing.assert_array_equal(odom.position, node.sim.outputs().position)
    assert not odom.pose_covariance.any() and not odom.twist_covariance.any()


def _with_planner(h):
    """Wait until the simulator's safety/brake_correction reader matched the peer's publisher; the publish
    function of a planner's correction stamped ``t_ns``."""
    assert spin_until(h.executor, lambda: h.pubs['brake_correction'].get_subscription_count() > 0, 10.0)
    return lambda t_ns: h.pubs['brake_correction'].publish(BrakeCorrection(t_ns, 0.0, 0.0, 0.0).to_msg())


def _answer_until(h, t_ns):
    """Driver answers until the outputs for sim time ``t_ns`` are out (each answer must advance)."""
    while h.got['odom'][-1].stamp_ns < t_ns:
        assert h.answer(), f'did not advance from {h.got["odom"][-1].stamp_ns} ns'


def _held_at(h, k, seconds):
    """The driver answers the period k (pedal and steering stamped k periods); True if the simulator still
    stands at that period after ``seconds`` of spinning (it waits for another answer)."""
    h.pubs['brake_pedal'].publish(BrakePedal(k * PERIOD_NS, force=0.0).to_msg())
    h.pubs['steering'].publish(SteeringCommand(k * PERIOD_NS, 0.0).to_msg())
    h.drain(seconds)
    return h.node.t_ns == k * PERIOD_NS and h.got['odom'][-1].stamp_ns == k * PERIOD_NS


@pytest.mark.parametrize('latency_periods', [0, 1])
def test_planner_is_waited_for_each_planner_period_once_it_has_answered(make_harness, latency_periods):
    """lockstep_correction_period 50 ms: before the planner's first correction the lockstep does not wait for
    it; from then on a period t does not start while the latest correction is 50 ms + the latency old."""
    h = make_harness(lockstep_correction_period=0.05, lockstep_correction_latency=latency_periods * 0.01)
    correct = _with_planner(h)
    _answer_until(h, 3 * PERIOD_NS)  # no correction yet: the driver's answers alone advance
    assert not h.node.planner_in_lockstep
    correct(2 * PERIOD_NS)  # the planner's phase need not be the sim's
    assert spin_until(h.executor, lambda: h.node.planner_in_lockstep, 5.0)
    owed = 7 + latency_periods  # the planner's tick of 70 ms, plus the latency it is allowed
    _answer_until(h, owed * PERIOD_NS)  # up to there the correction of 20 ms is fresh enough
    assert _held_at(h, owed, 0.3), 'the driver alone released a period for which the planner owes its correction'
    correct(7 * PERIOD_NS)
    assert spin_until(h.executor, lambda: h.got['odom'][-1].stamp_ns == (owed + 1) * PERIOD_NS, 5.0)
    _answer_until(h, (owed + 4) * PERIOD_NS)  # four more on the correction of 70 ms
    assert h.node.lockstep_timeouts == 0 and h.node.planner_dropouts == 0


def test_an_invalid_correction_neither_joins_nor_releases_the_lockstep(make_harness):
    h = make_harness(lockstep_correction_period=0.05, lockstep_correction_latency=0.0)
    correct = _with_planner(h)
    bad = BrakeCorrection(0, 0.0, 0.0, 0.0).to_msg()
    bad.effort[0] = float('nan')
    h.pubs['brake_correction'].publish(bad)
    assert spin_until(h.executor, lambda: h.node.inputs['brake_correction'].rejected == 1, 5.0)
    st = h.wait_status('/ego/sim_node: inputs', lambda st: 'invalid message rejected' in st.message)
    assert st is not None and st.level == 1 and 'safety/brake_correction' in st.message, st
    assert not h.node.planner_in_lockstep  # a rejected message is no answer
    correct(0)
    assert spin_until(h.executor, lambda: h.node.planner_in_lockstep, 5.0)
    _answer_until(h, 5 * PERIOD_NS)
    bad = BrakeCorrection(5 * PERIOD_NS, 0.0, 0.0, 0.0).to_msg()
    bad.name = bad.name[:2]  # wrong size
    h.pubs['brake_correction'].publish(bad)
    assert spin_until(h.executor, lambda: h.node.inputs['brake_correction'].rejected == 2, 5.0)
    assert _held_at(h, 5, 0.2), 'an invalid correction released the period'
    correct(5 * PERIOD_NS)
    assert spin_until(h.executor, lambda: h.got['odom'][-1].stamp_ns == 6 * PERIOD_NS, 5.0)


def test_a_planner_that_stops_answering_costs_one_timeout_and_rejoins_with_its_next_correction(make_harness):
    h = make_harness(lockstep_correction_period=0.05, lockstep_correction_latency=0.01, lockstep_timeout=1.0)
    correct = _with_planner(h)
    correct(0)
    assert spin_until(h.executor, lambda: h.node.planner_in_lockstep, 5.0)
    _answer_until(h, 6 * PERIOD_NS)
    # t = 60 ms: the driver answers, the planner does not: one timeout, then the lockstep goes on without it
    h.pubs['brake_pedal'].publish(BrakePedal(6 * PERIOD_NS, force=0.0).to_msg())
    h.pubs['steering'].publish(SteeringCommand(6 * PERIOD_NS, 0.0).to_msg())
    assert spin_until(h.executor, lambda: h.got['odom'][-1].stamp_ns == 7 * PERIOD_NS, 5.0)
    assert h.node.lockstep_timeouts == 1 and h.node.planner_dropouts == 1 and not h.node.planner_in_lockstep
    st = h.wait_status('/ego/sim_node: simulator', lambda st: dict(st.values)['planner_dropouts'] == '1')
    assert st is not None and st.level == 1 and dict(st.values)['planner_in_lockstep'] == 'False'
    _answer_until(h, 16 * PERIOD_NS)  # nine more periods, none waits for the planner
    assert h.node.lockstep_timeouts == 1
    correct(15 * PERIOD_NS)  # it answers again: back in the lockstep
    assert spin_until(h.executor, lambda: h.node.planner_in_lockstep, 5.0)
    _answer_until(h, 21 * PERIOD_NS)
    # t = 210 ms: waited for again (no advance in 0.3 s, under the 1 s lockstep timeout), released by its correction
    assert _held_at(h, 21, 0.3)
    correct(20 * PERIOD_NS)
    assert spin_until(h.executor, lambda: h.got['odom'][-1].stamp_ns == 22 * PERIOD_NS, 5.0)
    assert h.node.lockstep_timeouts == 1 and h.node.planner_dropouts == 1


def test_lockstep_timeout_advances_with_a_warning(make_harness):
    h = make_harness(lockstep_timeout=0.05)
    assert spin_until(h.executor, lambda: len(h.got['odom']) >= 3, 5.0), 'did not advance after the timeout'
    assert h.node.lockstep_timeouts >= 2
    st = _last_status(h.got['diagnostics'], '/ego/sim_node: simulator')
    assert st.level == 1 and 'without an answer' in st.message


def test_imu_at_rest_reads_plus_g_with_the_configured_noise(make_harness):
    std = 0.05
    h = make_harness(initial_speed=0.0, imu_accel_noise_std=std, imu_gyro_noise_std=0.001, imu_seed=7)
    n = 40
    for _ in range(n - 1):
        assert h.answer()
    acc = np.array([m.linear_acceleration for m in h.got['imu']])
    gyro = np.array([m.angular_velocity for m in h.got['imu']])
    assert acc.shape == (n, 3)
    # mean of 40 samples: noise contributes std/sqrt(40) = 0.008 m/s^2; 5 sigma = 0.04 m/s^2; physics at
    # rest on flat ground settles to the static loads (sum of spring forces = m g to < 1e-3 m/s^2)
    np.testing.assert_allclose(acc.mean(axis=0), (0.0, 0.0, GRAVITY), atol=5 * std / np.sqrt(n))
    np.testing.assert_allclose(gyro.mean(axis=0), 0.0, atol=5 * 0.001 / np.sqrt(n))
    # the noise is there, with the configured spread (sample std within 30 % for 120 samples)
    assert np.std(acc - acc.mean(axis=0)) == pytest.approx(std, rel=0.3)
    assert h.got['imu'][0].linear_acceleration_covariance[0] == pytest.approx(std**2)
    # the odometry at rest: level (body z up), no motion
    odom = h.got['odom'][-1]
    np.testing.assert_allclose(odom.linear_velocity, 0.0, atol=1e-6)
    np.testing.assert_allclose(np.abs(odom.orientation), (0, 0, 0, 1), atol=1e-9)


def test_imu_noise_is_deterministic_for_a_seed(make_harness):
    runs = []
    for _ in range(2):
        h = make_harness(initial_speed=0.0, imu_accel_noise_std=0.1, imu_seed=3)
        for _ in range(3):
            assert h.answer()
        runs.append(np.array([m.linear_acceleration for m in h.got['imu'][:4]]))
    np.testing.assert_array_equal(runs[0], runs[1])


def _values(**overrides):
    from nonplanar_sim_bridge.nodes.sim_node import PARAMS

    return {**{spec.name: spec.default for spec in PARAMS}, 'road': 'straight', **overrides}


def test_plant_parameters_replace_the_sim_config_values_only_when_set(tmp_path):
    import yaml

    from nonplanar_sim_bridge.nodes.sim_node import build_config
    from nonplanar_sim_bridge.scenario import default_config_path
    from nonplanar_sim_bridge.sensors import SensorNoise

    data = yaml.safe_load(default_config_path().read_text())
    data['sim'].update(
        brake_tau=0.08, seed=21, mu_profile=[[5.0, 9.0, 0.4]], sensor_noise={'accel_std': 0.2, 'position_std': 1.0}
    )
    path = tmp_path / 'sim.yaml'
    path.write_text(yaml.safe_dump(data))
    # unset (0 / ''): the sim_config's values
    sim = build_config(_values(sim_config=str(path))).sim
    assert (sim.brake_tau, sim.brake_rate, sim.seed, sim.mu_profile) == (0.08, 40000.0, 21, ((5.0, 9.0, 0.4),))
    assert sim.sensor_noise == SensorNoise(accel_std=0.2, position_std=1.0)
    # set: they replace them, field by field for the noise
    sim = build_config(
        _values(
            sim_config=str(path),
            brake_tau=0.12,
            brake_rate=8000.0,
            imu_seed=3,
            mu_profile='120, 160, 0.3  200 210 0.5',
            imu_gyro_noise_std=0.01,
            odom_position_noise_std=0.3,
            odom_heading_noise_std=0.02,
        )
    ).sim
    assert (sim.brake_tau, sim.brake_rate, sim.seed) == (0.12, 8000.0, 3)
    assert sim.mu_profile == ((120.0, 160.0, 0.3), (200.0, 210.0, 0.5))
    assert sim.sensor_noise == SensorNoise(accel_std=0.2, gyro_std=0.01, position_std=0.3, heading_std=0.02)
    # the shipped files: everything off
    sim = build_config(_values()).sim
    assert not sim.sensor_noise.enabled and sim.mu_profile == () and sim.brake_tau == 0.04


def test_odometry_and_imu_carry_the_configured_noise_and_covariances(make_harness):
    # At rest, 30 outputs: the odometry position scatters about the truth with the configured std (sample std of 90
    # draws within 35 %: its relative std is 7.5 %), the covariance fields carry the variances; the ground truth
    # topics are the truth. The plant parameters reach the simulator.
    pos, vel, head, gyro = 0.5, 0.05, 0.01, 0.001
    h = make_harness(
        initial_speed=0.0,
        odom_position_noise_std=pos,
        odom_velocity_noise_std=vel,
        odom_heading_noise_std=head,
        imu_gyro_noise_std=gyro,
        imu_seed=4,
        brake_tau=0.12,
        mu_profile="'0 50 0.3'",
    )
    assert h.node.sim.params.brake_tau == 0.12 and h.node.sim.mu_at(10.0) == 0.3 and h.node.sim.mu_at(60.0) == 1.0
    n = 30
    for _ in range(n - 1):
        assert h.answer()
    truth = h.node.sim.outputs().position  # at rest: the same position at every output
    odom = h.got['odom']
    err = np.array([o.position for o in odom]) - truth
    assert np.std(err) == pytest.approx(pos, rel=0.35)
    assert np.abs(err).max() < 6 * pos
    np.testing.assert_allclose(np.diag(odom[-1].pose_covariance.reshape(6, 6)), [pos**2] * 3 + [0.0, 0.0, head**2])
    np.testing.assert_allclose(np.diag(odom[-1].twist_covariance.reshape(6, 6)), [vel**2] * 3 + [gyro**2] * 3)
    imu = h.got['imu'][-1]
    np.testing.assert_allclose(np.diag(imu.angular_velocity_covariance.reshape(3, 3)), [gyro**2] * 3)
    # the odometry's angular velocity is the IMU's gyro reading (one sensor)
    np.testing.assert_array_equal(odom[-1].angular_velocity, imu.angular_velocity)
    assert np.ptp([o.orientation[2] for o in odom]) > 0.0  # the heading is noisy
    assert np.ptp([st.s for st in h.got['sim_state']]) < 1e-3  # the ground truth is not


def test_ebd_command_brakes_and_pedal_is_the_fallback(make_harness):
    h = make_harness(initial_speed=15.0, brake_command_timeout=0.03)
    node = h.node
    for _ in range(10):
        stamp = h.got['odom'][-1].stamp_ns
        assert h.answer(brake=WheelBrakeCommand(stamp, (800.0, 800.0, 500.0, 500.0)).to_msg())
    assert node.brake_source == 'ebd'
    assert h.got['sim_state'][-1].speed < 15.0 - 0.1  # braked (coasting loses < 0.01 m/s in 0.1 s)
    # no EBD any more: the pedal's force is split over the wheels
    for _ in range(5):  # the last EBD command goes stale after 0.03 s
        assert h.answer(pedal=-3000.0)
    assert node.brake_source == 'pedal'


def test_nan_brake_command_is_rejected_with_a_diagnostic_and_the_run_continues(make_harness):
    h = make_harness()
    msg = WheelBrakeCommand(0, (100.0, 100.0, 100.0, 100.0)).to_msg()
    msg.effort[2] = float('nan')
    h.pubs['wheel_brake_command'].publish(msg)
    assert spin_until(h.executor, lambda: h.node.inputs['wheel_brake_command'].rejected == 1, 5.0)
    st = h.wait_status('/ego/sim_node: inputs', lambda st: 'invalid message rejected' in st.message)
    assert st is not None and st.level == 1 and 'NaN' in st.message, st
    msg = WheelBrakeCommand(0, (0.0,) * 4).to_msg()
    msg.effort = msg.effort[:3]  # wrong size
    h.pubs['wheel_brake_command'].publish(msg)
    assert spin_until(h.executor, lambda: h.node.inputs['wheel_brake_command'].rejected == 2, 5.0)
    assert h.answer(), 'the simulation stopped after an invalid input'
    # no valid EBD command ever: the brakes follow the pedal split
    assert h.node.brake_source == 'pedal' and h.node.status == 'waiting'


def test_runtime_parameters_validated_and_run_defining_ones_read_only(make_harness):
    h = make_harness()
    node = h.node
    for name, value in (('lockstep_timeout', -1.0), ('imu_accel_bias', [0.0, 1.0]), ('mode', 'realtime')):
        result = node.set_parameters([Parameter(name, value=value)])[0]
        assert not result.successful, name
    assert node.cfg.lockstep_timeout == 30.0 and node.cfg.mode == 'lockstep'
    assert node.set_parameters([Parameter('imu_accel_bias', value=[0.0, 0.0, 0.5])])[0].successful
    assert node.cfg.sim.sensor_noise.accel_bias == (0.0, 0.0, 0.5)
    assert node.sensors.noise is node.cfg.sim.sensor_noise  # the published IMU uses it from the next output on


def test_divergence_stops_stepping_with_an_error_and_the_node_stays_alive(make_harness):
    from nonplanar_sim_bridge.model import SimDivergedError

    h = make_harness()
    assert h.answer()

    def diverge(dt, inputs):
        raise SimDivergedError('simulator state became non-finite at t = 0.0100 s')

    h.node.sim.step = diverge
    stamp = h.got['odom'][-1].stamp_ns
    h.pubs['brake_pedal'].publish(BrakePedal(stamp, force=0.0).to_msg())
    h.pubs['steering'].publish(SteeringCommand(stamp, 0.0).to_msg())
    st = h.wait_status('/ego/sim_node: simulator', lambda st: st.level == 2)
    assert st is not None and 'non-finite' in st.message and h.node.status == 'diverged'
    n = len(h.got['odom'])
    h.drain(0.1)
    assert len(h.got['odom']) == n  # no outputs after the failure
    assert h.node.context.ok()


def test_duration_stops_the_run(make_harness):
    h = make_harness(duration=0.03)
    for _ in range(3):
        assert h.answer()
    assert h.node.status == 'done' and h.node.t_ns == 3 * PERIOD_NS
    h.pubs['brake_pedal'].publish(BrakePedal(3 * PERIOD_NS, force=0.0).to_msg())
    h.pubs['steering'].publish(SteeringCommand(3 * PERIOD_NS, 0.0).to_msg())
    h.drain(0.1)
    assert h.node.t_ns == 3 * PERIOD_NS


class _SteppedClock:
    """Stands in for the ``time`` module of sim_node: ``monotonic()`` returns ``now`` [s], which only the test
    moves, and counts its reads (each realtime timer tick reads it once, so reads show that ticks ran)."""

    def __init__(self, now: float):
        self.now = now
        self.reads = 0

    def monotonic(self) -> float:
        self.reads += 1
        return self.now


def test_realtime_mode_paces_sim_time_by_its_wall_clock_without_answers(monkeypatch):
    # The pacing logic against an injected wall clock: what the node does with the time it reads, independent of
    # how fast this machine runs the timer (rclpy's timer only decides when the node looks at its clock). Real-time
    # figures on a real clock are in `make bench`.
    from nonplanar_sim_bridge.nodes import sim_node
    from nonplanar_sim_bridge.nodes.sim_node import MAX_CATCH_UP, SimNode

    start = 1000.0
    clock = _SteppedClock(start)  # the node's start (its first read) is `start`; it stands until the test moves it
    monkeypatch.setattr(sim_node, 'time', clock)
    context = _make({'road': 'straight', 'initial_speed': 10.0, 'mode': 'realtime'})
    h = None
    try:
        node = SimNode(context=context, namespace='/ego')
        # The t = 0 outputs go out in the constructor, before the peer matches: the test reads from t = 1 period.
        h = NodeHarness(context, node, outputs=OUTPUTS, inputs=('steering', 'brake_pedal', 'wheel_brake_command'))
        period = PERIOD_NS * 1e-9

        def ticks(n: int) -> None:
            target = clock.reads + n
            assert spin_until(h.executor, lambda: clock.reads >= target, 10.0), f'the timer did not tick {n} times'

        def wall_at(periods: int) -> None:
            # mid-period, so that the node's floor(elapsed / period) is half a period from a rounding boundary
            clock.now = start + (periods + 0.5) * period

        def sim_reaches(periods: int) -> None:
            assert spin_until(h.executor, lambda: node.t_ns >= periods * PERIOD_NS, 10.0), (node.t_ns, periods)
            assert node.t_ns == periods * PERIOD_NS
            ticks(3)  # and it stays there while the wall clock stands
            assert node.t_ns == periods * PERIOD_NS

        # The wall clock stands: timer ticks alone never advance sim time (no answers are ever published).
        ticks(5)
        assert node.t_ns == 0
        # One period of wall time: one period of sim time, never ahead of the clock.
        wall_at(1)
        sim_reaches(1)
        # Three periods behind (<= MAX_CATCH_UP): the node catches up, publishing every period on the way.
        assert MAX_CATCH_UP >= 3
        wall_at(4)
        sim_reaches(4)
        # Further behind than MAX_CATCH_UP: it advances one period and re-bases on the clock, no burst of steps ...
        wall_at(4 + MAX_CATCH_UP + 10)
        sim_reaches(5)
        # ... and from there it follows the clock again, one period per period of wall time.
        wall_at(4 + MAX_CATCH_UP + 11)
        sim_reaches(6)
        spin_until(h.executor, lambda: len(h.received['odom']) >= 6, 5.0)
        assert [o.stamp_ns for o in h.received['odom']] == [k * PERIOD_NS for k in range(1, 7)]
        assert node.lockstep_timeouts == 0 and node.status == 'running'
    finally:
        if h is not None:
            h.close()
        context.try_shutdown()


def test_lockstep_is_deterministic_given_the_same_answers(make_harness):
    runs = []
    for _ in range(2):
        h = make_harness(road='uturn', initial_speed=15.0)
        for k in range(15):
            assert h.answer(angle=0.02 * np.sin(0.5 * k))
        runs.append(np.array([np.concatenate([o.position, o.orientation, o.linear_velocity]) for o in h.got['odom']]))
    assert runs[0].shape == (16, 10)
    np.testing.assert_array_equal(runs[0], runs[1])  # bit-identical: fixed step, no wall-clock dependence
    assert np.ptp(runs[0][:, 0]) > 1.0  # and it did move (15 m/s for 0.15 s)
