"""Fault injection into ebd_node (in-process, sim time): bad fields in every input, staleness of each input,
time going backwards, an OSQP failure, a restart. The node must stay up (spin_once re-raises any callback
exception), publish a diagnostic saying what is wrong, and behave as its module docstring documents: the driver's
brake always passes through, an invalid IMU sample gives no command, a stale IMU gives the static-load split, and
the brakes never hold an old command.
"""

from __future__ import annotations

import copy
import functools
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import osqp
import pytest
from fault_util import HUGE, NON_FINITE, float_paths, poked
from rostest_util import ebd_node_harness, spin_until

from nonplanar_msgs_py import (
    BrakeCorrection,
    BrakePedal,
    ImuSample,
    OdometryState,
)

CONFIG = Path(__file__).resolve().parents[2] / 'ros2_ws/src/nonplanar_safety/config/ebd.yaml'
G = 9.80665
STATUS = '/ego/ebd_node: allocation'
STEP = 0.02  # [s] sim-time step of the harness; the IMU at 50 Hz, inside the shipped imu_timeout = 0.2 s
PEDAL, CORRECTION = -1000.0, -2500.0
# Torque sum / rolling radius = total brake force; OSQP solves to 1e-9 and torques are rounded to 0.1 N m in
# nothing: 1 N tolerance as in tests/nodes/test_ebd_node.py.
FORCE_TOL = 1.0


class Feed:
    """IMU, pedal, correction and odometry every step, all stamped now; switches to withhold each."""

    def __init__(self, h):
        self.h = h
        self.imu = self.pedal = self.correction = self.odom = True
        self.rate = (0.0, 0.0, 0.0)

    def __call__(self, t):
        h = self.h
        if self.imu:
            h.publish('imu', ImuSample(t, self.rate, (0.0, 0.0, G)))
        if self.pedal:
            h.publish('brake_pedal', BrakePedal(t, force=PEDAL))
        if self.odom:
            h.publish('odom', OdometryState(t, (0, 0, 0), (0, 0, 0, 1), (15.0, 0, 0), (0, 0, 0)))
        if self.correction:
            h.publish('brake_correction', BrakeCorrection(t, CORRECTION, PEDAL + CORRECTION, PEDAL))


def _make(context):
    h = ebd_node_harness(context)
    h.feed = Feed(h)
    h.advance = functools.partial(h.advance, step=STEP)
    return h


@pytest.fixture(scope='module')
def shared():
    import rclpy

    context = rclpy.context.Context()
    rclpy.init(
        args=['--ros-args', '--params-file', str(CONFIG), '-p', 'use_sim_time:=true', '-p', 'tracking.enable:=false'],
        context=context,
    )
    h = _make(context)
    h.t_ns = 20_000_000_000  # room for the clock to jump back by 5 s
    try:
        h.advance(0.05, each_step=h.feed)  # every input fresh; the field cases then run with the clock frozen
        yield h
    finally:
        h.close()
        context.try_shutdown()


def _force(cmd, h):
    return -h.node.ebd.allocator.force_of_torques(cmd.torque)


@pytest.fixture
def harness(shared):
    h = shared
    h.feed.imu = h.feed.pedal = h.feed.correction = h.feed.odom = True
    h.advance(0.05, each_step=h.feed)
    st = h.last_status(STATUS)
    assert st.level == 0, st.message
    assert _force(h.received['wheel_brake_command'][-1], h) == pytest.approx(-(PEDAL + CORRECTION), abs=FORCE_TOL)
    return h


# ----------------------------------------------------------------------------- every float field

_TEMPLATES = {
    'imu': ImuSample(1, (0.0, 0.0, 0.0), (0.0, 0.0, G), orientation=(0.0, 0.0, 0.0, 1.0)).to_msg(),
    'brake_pedal': BrakePedal(1, force=PEDAL, travel=0.1).to_msg(),
    'brake_correction': BrakeCorrection(1, CORRECTION, PEDAL + CORRECTION, PEDAL).to_msg(),
    'odom': OdometryState(1, (0, 0, 0), (0, 0, 0, 1), (15.0, 0, 0), (0, 0, 0)).to_msg(),
}
_KEY = {'imu': 'imu', 'brake_pedal': 'pedal', 'brake_correction': 'correction', 'odom': 'odom'}
CASES = [(topic, p) for topic, msg in _TEMPLATES.items() for p in float_paths(msg)]


_SEQ = [0]


def _stamped(msg, t):
    """A copy stamped ``t`` plus a running microsecond count: with the clock frozen, every sample still has its own
    stamp (a duplicate IMU stamp is itself reported), far inside every timeout (< 1 ms over the whole module)."""
    _SEQ[0] += 1
    msg = copy.deepcopy(msg)
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t + 1000 * _SEQ[0], 1_000_000_000)
    return msg


def _deliver_then_imu(h, topic, msg):
    """Deliver ``msg``; unless it is the IMU itself, follow with a valid IMU sample (which triggers a command)."""
    n_diag = len(h.received['diagnostics'])
    mon = h.node.inputs[_KEY[topic]]
    before = mon.received + mon.rejected
    h.publish(topic, msg)
    assert spin_until(h.executor, lambda: mon.received + mon.rejected > before, 5.0), f'{topic} not delivered'
    if topic != 'imu':
        n_diag = len(h.received['diagnostics'])
        h.publish('imu', _stamped(_TEMPLATES['imu'], h.t_ns))
    assert spin_until(h.executor, lambda: len(h.received['diagnostics']) > n_diag, 5.0), 'no diagnostics'
    h.drain()
    return h.last_status(STATUS)


def _restore(h, topic):
    st = _deliver_then_imu(h, topic, _stamped(_TEMPLATES[topic], h.t_ns))
    if topic != 'imu':
        assert st.level == 0, st.message
    else:  # the valid IMU sample clears the rejection: the next command is from it, OK
        assert spin_until(h.executor, lambda: h.last_status(STATUS).level == 0, 5.0), h.last_status(STATUS).message


@pytest.mark.parametrize(('topic', 'path'), CASES, ids=[f'{t}:{p}' for t, p in CASES])
def test_non_finite_field_is_rejected_with_documented_fallback(shared, topic, path):
    h = shared
    for value in NON_FINITE:
        n_cmd = len(h.received['wheel_brake_command'])
        st = _deliver_then_imu(h, topic, _stamped(poked(_TEMPLATES[topic], path, value), h.t_ns))
        cmds = h.received['wheel_brake_command']
        assert 'rejected' in st.message and ('NaN or Inf' in st.message or 'finite' in st.message), st.message
        if topic == 'imu':  # the sample is dropped: ERROR and no command from it
            assert st.level == 2 and len(cmds) == n_cmd, st.message
        else:
            assert st.level == 1, st.message  # WARN, and the documented substitute in the command
            force = _force(cmds[-1], h)
            expected = {'brake_pedal': -CORRECTION, 'brake_correction': -PEDAL, 'odom': -(PEDAL + CORRECTION)}[topic]
            assert force == pytest.approx(expected, abs=FORCE_TOL), (topic, force, st.message)
        _restore(h, topic)


@pytest.mark.parametrize(('topic', 'path'), CASES, ids=[f'{t}:{p}' for t, p in CASES])
def test_out_of_range_field_gives_bounded_command(shared, topic, path):
    """+-1e12 in one field: rejected (codec ranges) or used; every command stays finite, >= 0, within the limits."""
    h = shared
    limits = np.asarray(h.node.cfg.ebd.torque_limits)
    for value in (HUGE, -HUGE):
        st = _deliver_then_imu(h, topic, _stamped(poked(_TEMPLATES[topic], path, value), h.t_ns))
        cmd = h.received['wheel_brake_command'][-1]
        assert np.all(np.isfinite(cmd.torque)) and np.all(cmd.torque >= 0.0), cmd
        assert np.all(cmd.torque <= limits + 1e-6), (cmd.torque, st.message)  # actuator limits hold always
        if topic == 'imu' and path.startswith(('linear_acceleration.', 'angular_velocity.')):
            # Finite but implausible (|a| > imu_max_accel, |w| > imu_max_rate): dropped like an invalid sample.
            assert st.level == 2 and 'implausible' in st.message, st.message
        if st.level != 0:
            assert st.message
        _restore(h, topic)


# ----------------------------------------------------------------------------- staleness


@pytest.mark.parametrize(
    ('key', 'name', 'expected_force', 'level'),
    [
        ('correction', 'safety_correction: stale', -PEDAL, 1),  # driver's brake alone
        ('pedal', 'brake_pedal: stale', -CORRECTION, 1),  # correction alone
        ('odom', 'odom: stale', -(PEDAL + CORRECTION), 1),  # speed 0: no aero term (drag 0 here)
        ('imu', 'imu: stale', -(PEDAL + CORRECTION), 2),  # watchdog: static-load split
    ],
)
def test_each_input_going_stale_and_coming_back(harness, key, name, expected_force, level):
    h = harness
    timeout = h.node.cfg.timeouts[key]
    # once stale, the next command comes within one watchdog period (imu_timeout / 4) and a clock step
    settle = h.node.watchdog_period + STEP
    setattr(h.feed, key, False)
    stop_ns = h.t_ns
    h.received['wheel_brake_command'].clear()
    h.advance(timeout + 2.0 * settle + STEP, each_step=h.feed)
    st = h.last_status(STATUS)
    assert st.level == level and name in st.message, st.message
    cmds = h.received['wheel_brake_command']
    late = [c for c in cmds if (c.stamp_ns - stop_ns) * 1e-9 > timeout + settle]
    assert late, 'no command after the timeout: an old command would be held'
    for c in late:
        assert _force(c, h) == pytest.approx(expected_force, abs=FORCE_TOL), (key, _force(c, h))
    # Never an old command: the newest command is at most one watchdog period (imu_timeout / 4) + a step old.
    assert (h.t_ns - cmds[-1].stamp_ns) * 1e-9 <= h.node.watchdog_period + STEP + 1e-9
    setattr(h.feed, key, True)
    h.advance(0.05, each_step=h.feed)
    assert h.last_status(STATUS).level == 0, h.last_status(STATUS).message


def test_the_first_imu_sample_after_a_stale_episode_takes_no_derivative_against_the_static_step(harness):
    """The watchdog's static-load step stands in for the missing IMU with a zero rate; the first real sample after
    it must restart the gyro-derivative filter (derivative 0, flagged), not differentiate 0.5 rad/s of steady yaw
    against that zero (which would be a 0.5 / 0.01 = 50 rad/s^2 spike through the load estimate)."""
    h = harness
    h.feed.rate = (0.0, 0.0, 0.5)
    h.advance(0.1, each_step=h.feed)
    h.feed.imu = False
    # stale after imu_timeout; the watchdog (period imu_timeout / 4) then fires within one more period and a step
    h.advance(h.node.cfg.timeouts['imu'] + h.node.watchdog_period + 2 * STEP, each_step=h.feed)
    assert 'imu: stale' in h.last_status(STATUS).message
    h.feed.imu = True
    h.advance(STEP, each_step=h.feed)
    est = h.node.last_output.estimate
    assert not est.derivative_valid and np.all(est.gyro_rate == 0.0), (est.filter_reset, est.gyro_rate)


def test_all_inputs_stop_gives_zero_brake_and_error(harness):
    """Nothing arrives any more: the watchdog commands static-split zero force (no request), never the old one."""
    h = harness
    for k in ('imu', 'pedal', 'correction', 'odom'):
        setattr(h.feed, k, False)
    h.advance(0.7, each_step=h.feed)  # > every timeout (pedal 0.5 s)
    st = h.last_status(STATUS)
    assert st.level == 2 and 'imu: stale' in st.message, st.message
    cmd = h.received['wheel_brake_command'][-1]
    # Zero to OSQP accuracy (eps 1e-9 relative to forces of 1e4 N: 1e-6 N m is far above that, far below a brake).
    assert np.all(cmd.torque < 1e-6) and (h.t_ns - cmd.stamp_ns) * 1e-9 <= h.node.watchdog_period + STEP, cmd


# ----------------------------------------------------------------------------- time, solver, restart


def test_clock_jumping_back_5_s(harness):
    h = harness
    h.t_ns -= 5_000_000_000  # bag loop / sim reset
    h.received['wheel_brake_command'].clear()
    h.received['diagnostics'].clear()
    h.advance(0.1, each_step=h.feed)
    msgs = [st.message for r in h.received['diagnostics'] for st in r.statuses if st.name == STATUS]
    assert any('time went backwards' in m for m in msgs), msgs[:3]
    cmds = h.received['wheel_brake_command']
    assert cmds and all(c.stamp_ns <= h.t_ns for c in cmds)
    assert h.last_status(STATUS).level == 0, h.last_status(STATUS).message
    assert _force(cmds[-1], h) == pytest.approx(-(PEDAL + CORRECTION), abs=FORCE_TOL)


class _FailingOsqp:
    """Stands in for the allocator's OSQP solver: every solve fails (max iterations) or raises."""

    def __init__(self, real, raise_exc=False):
        self.real, self.raise_exc = real, raise_exc

    def update(self, **kw):
        self.real.update(**kw)

    def warm_start(self, **kw):
        self.real.warm_start(**kw)

    def solve(self, raise_error=False):
        if self.raise_exc:
            raise osqp.OSQPException('injected OSQP failure')
        info = SimpleNamespace(status='maximum iterations reached', status_val=-2, iter=10000, run_time=0.01)
        return SimpleNamespace(x=None, info=info)


@pytest.mark.parametrize('raise_exc', [False, True], ids=['max_iter', 'raises'])
def test_osqp_failure_gives_fallback_split_and_error(harness, monkeypatch, raise_exc):
    h = harness
    alloc = h.node.ebd.allocator
    monkeypatch.setattr(alloc, '_solver', _FailingOsqp(alloc._solver, raise_exc))
    h.advance(0.05, each_step=h.feed)
    st = h.last_status(STATUS)
    assert st.level == 2 and 'fallback split' in st.message, st.message
    # The documented fallback still delivers the requested force (well inside the limits here).
    assert _force(h.received['wheel_brake_command'][-1], h) == pytest.approx(-(PEDAL + CORRECTION), abs=FORCE_TOL)
    monkeypatch.undo()
    h.advance(0.05, each_step=h.feed)
    assert h.last_status(STATUS).level == 0


def test_node_destroyed_and_recreated_while_peer_publishes(harness):
    from nonplanar_safety.nodes.ebd_node import EbdNode

    h = harness
    h.replace_node(lambda ctx: EbdNode(context=ctx, namespace='/ego'), 10, 0.01, h.feed)
    h.received['wheel_brake_command'].clear()
    assert spin_until(h.executor, lambda: h.pubs['imu'].get_subscription_count() > 0, 5.0)
    h.advance(0.1, each_step=h.feed)
    cmds = h.received['wheel_brake_command']
    assert cmds and _force(cmds[-1], h) == pytest.approx(-(PEDAL + CORRECTION), abs=FORCE_TOL)
    assert math.isfinite(_force(cmds[0], h)) and h.last_status(STATUS).level == 0


def test_implausible_pedal_force_is_rejected_and_braked_on_the_correction_only(shared):
    """-3.4e16 N of driver brake (the fuzz suite's find) is a sensor fault, not a request: rejected like NaN,
    B = 0, the safety correction alone is braked (it never reaches the allocation as a full-brake request)."""
    h = shared
    st = _deliver_then_imu(h, 'brake_pedal', _stamped(BrakePedal(1, force=-3.4e16, travel=1.0).to_msg(), h.t_ns))
    assert 'implausible' in st.message and 'B = 0' in st.message, st.message
    assert _force(h.received['wheel_brake_command'][-1], h) == pytest.approx(-CORRECTION, abs=FORCE_TOL)
    _restore(h, 'brake_pedal')


def _reframed(msg, frame=None, child=None):
    out = copy.deepcopy(msg)
    if frame is not None:
        out.header.frame_id = frame
    if child is not None:
        out.child_frame_id = child
    return out


def test_imu_in_another_frame_is_rejected_and_gives_no_command(shared):
    """No transform is configured: an IMU in imu_link read as base_link would put the mounting rotation into every
    load estimate. The sample is rejected like an invalid one (ERROR naming the frame, no command from it)."""
    h = shared
    n_cmd = len(h.received['wheel_brake_command'])
    st = _deliver_then_imu(h, 'imu', _reframed(_stamped(_TEMPLATES['imu'], h.t_ns), frame='imu_link'))
    assert st.level == 2 and 'no transform is configured' in st.message and 'imu_link' in st.message, st.message
    assert len(h.received['wheel_brake_command']) == n_cmd
    _restore(h, 'imu')


def test_odometry_twist_in_another_child_frame_is_rejected_and_its_pose_frame_is_not_checked(shared):
    """The EBD uses only the odometry twist, which nav_msgs defines in child_frame_id: a twist in another body frame is
    rejected (the odometry is then missing: no aero term, WARN); the pose's frame (header.frame_id) is not used."""
    h = shared
    st = _deliver_then_imu(h, 'odom', _reframed(_stamped(_TEMPLATES['odom'], h.t_ns), child='camera'))
    assert st.level >= 1 and 'no transform is configured' in st.message and 'camera' in st.message, st.message
    _restore(h, 'odom')
    st = _deliver_then_imu(h, 'odom', _reframed(_stamped(_TEMPLATES['odom'], h.t_ns), frame='odom'))
    assert st.level == 0, st.message
    assert _force(h.received['wheel_brake_command'][-1], h) == pytest.approx(-(PEDAL + CORRECTION), abs=FORCE_TOL)
