"""Fault injection into safety_node (in-process, sim time): bad fields, bad patches, jumps, time, staleness,
infeasible start, solver failure, restart. The node must stay up (no exception leaves the executor: spin_once
re-raises callback exceptions), say what is wrong on /diagnostics and behave as its module docstring documents:
zero correction (driver keeps authority) whenever it cannot plan with confidence, never a stale correction held.
"""

from __future__ import annotations

import copy
import functools
import math
from pathlib import Path
from types import SimpleNamespace

import clarabel
import numpy as np
import pytest
from fault_util import HUGE, NON_FINITE, float_paths, poked
from rostest_util import NodeHarness, fault_test_args, spin_until
from scipy.spatial.transform import Rotation

from nonplanar_msgs_py import (
    BrakeCorrection,
    BrakePedal,
    DiagnosticReport,
    ImuSample,
    OdometryState,
    SpeedProfile,
)
from nonplanar_msgs_py.codecs import ROAD_PATCH_FIELDS
from nonplanar_safety.nodes.road_map_node import patch_to_codec
from nonplanar_safety.road import load_road, sample_patch

CONFIG = Path(__file__).resolve().parents[2] / 'ros2_ws/src/nonplanar_safety/config/safety_node.yaml'
RATE_HZ = 20.0
PERIOD = 1.0 / RATE_HZ
#: Sim-time step of the harness [s]: half a planning period (the timer fires every second step).
STEP = 0.025
ODOM_TIMEOUT = 0.2  # config/safety_node.yaml
INPUTS = '/ego/safety_node: inputs'
PLANNER = '/ego/safety_node: planner'
ROAD = load_road('uturn')
# Braking threshold: 20 m/s towards the 25 m off-camber U-turn needs well over 100 N of extra braking (see
# tests/nodes/test_safety_node.py); a zero correction is exactly 0.0 (no arithmetic on it).
BRAKING_N = -100.0


def _patch_msg(s0=0.0, length=160.0, stamp_ns=0):
    return patch_to_codec(sample_patch(ROAD, s0, length, ds=1.0, half_width=3.0, dy=1.0), stamp_ns, 'map').to_msg()


def _odom(t, s=20.0, v=20.0, heading=0.0, lateral=0.0):
    g = ROAD.geometry(np.array([s]), np.array([lateral]))
    R = g.body_frame(np.array([heading]))[0]
    return OdometryState(
        stamp_ns=t,
        position=g.p.x[0] + 0.55 * g.normal[0],
        orientation=Rotation.from_matrix(R).as_quat(),
        linear_velocity=(v, 0.0, 0.0),
        angular_velocity=(0.0, 0.0, 0.0),
    )


class Feed:
    """What the peer plays each step: odometry, IMU, pedal (40 Hz) and the patch (4 Hz), all stamped now."""

    def __init__(self, h):
        self.h = h
        self.patch = _patch_msg()
        self.odom = True
        self.imu = True
        self.pedal = True
        self.patch_on = True
        self.s, self.v, self.heading = 20.0, 20.0, 0.0
        self.steps = 0

    def __call__(self, t):
        h = self.h
        if self.patch_on and self.steps % 10 == 0:  # 4 Hz
            self.patch.header.stamp.sec, self.patch.header.stamp.nanosec = divmod(t, 1_000_000_000)
            h.publish('road_patch', self.patch)
        self.steps += 1
        if self.odom:
            h.publish('odom', _odom(t, self.s, self.v, self.heading))
        if self.imu:
            h.publish('imu', ImuSample(t, (0.0, 0.0, 0.0), (0.0, 0.0, 9.81)))
        if self.pedal:
            h.publish('brake_pedal', BrakePedal(t, force=0.0))


def _make_harness(context):
    from nonplanar_safety.nodes.safety_node import SafetyNode

    node = SafetyNode(context=context, namespace='/ego')
    node.trigger_configure()
    node.trigger_activate()
    h = NodeHarness(
        context,
        node,
        outputs={'brake_correction': BrakeCorrection, 'speed_profile': SpeedProfile, 'diagnostics': DiagnosticReport},
        inputs=('odom', 'imu', 'brake_pedal', 'road_patch', 'clock'),
    )
    h.feed = Feed(h)
    h.advance = functools.partial(h.advance, step=STEP)
    return h


def _init(context):
    import rclpy

    rclpy.init(
        args=fault_test_args(CONFIG, RATE_HZ),
        context=context,
    )


def _healthy(h, seconds=0.3):
    h.advance(seconds, each_step=h.feed)
    assert spin_until(h.executor, lambda: h.node.inputs['patch'].received > 0, 10.0), 'no patch'
    h.advance(0.1, each_step=h.feed)
    c = h.received['brake_correction'][-1]
    assert c.f1_minus_b < BRAKING_N, (c, h.last_status(INPUTS), h.last_status(PLANNER))
    assert h.last_status(INPUTS).level == 0


@pytest.fixture(scope='module')
def shared():
    """One node for the whole module (setup is ~1 s of DDS discovery); every test starts from healthy input."""
    import rclpy

    context = rclpy.context.Context()
    _init(context)
    h = _make_harness(context)
    h.t_ns = 20_000_000_000  # room for the clock to jump back by 5 s
    try:
        _healthy(h)
        yield h
    finally:
        h.close()
        context.try_shutdown()


@pytest.fixture
def harness(shared):
    """The shared harness, reset to healthy input (a failed test must not cascade)."""
    h = shared
    h.feed.patch = _patch_msg()
    h.feed.odom = h.feed.imu = h.feed.pedal = h.feed.patch_on = True
    h.feed.s, h.feed.v, h.feed.heading, h.feed.steps = 20.0, 20.0, 0.0, 0
    h.advance(0.1, each_step=h.feed)
    return h


def _after_one_cycle(h, skip: str):
    """Advance one planning period with ``skip`` (an input key of Feed) withheld; return the last outputs."""
    setattr(h.feed, skip, False)
    h.received['brake_correction'].clear()
    h.received['diagnostics'].clear()
    h.advance(PERIOD, each_step=h.feed)
    setattr(h.feed, skip, True)
    assert h.received['brake_correction'] and h.received['diagnostics'], 'node stopped publishing'
    return h.received['brake_correction'][-1], h.last_status(INPUTS), h.last_status(PLANNER)


def _recover(h):
    h.advance(PERIOD * 2, each_step=h.feed)
    assert h.last_status(INPUTS).level == 0, h.last_status(INPUTS).message
    assert h.received['brake_correction'][-1].f1_minus_b < BRAKING_N


def _cycle_now(h):
    """Run one planning cycle directly at the current sim time (clock frozen: nothing goes stale meanwhile)."""
    n = len(h.received['diagnostics'])
    h.node.cycle()
    assert spin_until(h.executor, lambda: len(h.received['diagnostics']) > n, 5.0), 'no diagnostics'
    return h.node.last_correction, h.last_status(INPUTS), h.last_status(PLANNER)


def _deliver(h, topic, key, msg):
    """Publish ``msg`` on ``topic`` and spin until the node has processed it (accepted or rejected)."""
    mon = h.node.inputs[key]
    before = mon.received + mon.rejected
    h.publish(topic, msg)
    assert spin_until(h.executor, lambda: mon.received + mon.rejected > before, 5.0), f'{topic} not delivered'


# ----------------------------------------------------------------------------- every float field

_ODOM_MSG = _odom(1).to_msg()
_IMU_MSG = ImuSample(1, (0.0, 0.0, 0.0), (0.0, 0.0, 9.81), orientation=(0.0, 0.0, 0.0, 1.0)).to_msg()
_PEDAL_MSG = BrakePedal(1, force=-100.0, travel=0.1).to_msg()
FIELD_CASES = (
    [('odom', 'odom', p) for p in float_paths(_ODOM_MSG)]
    + [('imu', 'imu', p) for p in float_paths(_IMU_MSG)]
    + [('brake_pedal', 'pedal', p) for p in float_paths(_PEDAL_MSG)]
)
# Every float field is decoded and checked, ImuSample's orientation_covariance included.
_TEMPLATES = {'odom': _ODOM_MSG, 'imu': _IMU_MSG, 'brake_pedal': _PEDAL_MSG}


def _stamped(msg, t):
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t, 1_000_000_000)
    return msg


def _valid(topic, t):
    return _stamped(copy.deepcopy(_TEMPLATES[topic]), t) if topic != 'odom' else _odom(t).to_msg()


@pytest.mark.parametrize(('topic', 'key', 'path'), FIELD_CASES, ids=[f'{c[0]}:{c[2]}' for c in FIELD_CASES])
def test_non_finite_field_is_rejected_with_error_and_safe_output(shared, topic, key, path):
    h = shared
    for value in NON_FINITE:
        _deliver(h, topic, key, _stamped(poked(_TEMPLATES[topic], path, value), h.t_ns))
        corr, inputs, planner = _cycle_now(h)
        assert inputs.level == 2 and 'invalid message rejected' in inputs.message, inputs.message
        assert 'NaN or Inf' in inputs.message or 'finite' in inputs.message, inputs.message
        if key == 'odom':  # no pose: zero correction, the driver keeps authority
            assert corr.f1_minus_b == 0.0 and planner.level == 2
        elif key == 'pedal':  # pedal rejected: planned with B = 0 (coasting), still protected
            assert corr.b_nominal == 0.0 and corr.f1_minus_b < BRAKING_N
        else:  # IMU is monitored only: planning continues
            assert corr.f1_minus_b < BRAKING_N and planner.level == 0
        _deliver(h, topic, key, _valid(topic, h.t_ns))
        corr, inputs, _ = _cycle_now(h)
        assert inputs.level == 0 and corr.f1_minus_b < BRAKING_N, inputs.message


@pytest.mark.parametrize(('topic', 'key', 'path'), FIELD_CASES, ids=[f'{c[0]}:{c[2]}' for c in FIELD_CASES])
def test_out_of_range_field_gives_finite_bounded_output(shared, topic, key, path):
    """1e12 in one field: either rejected by the codec (ERROR) or planned on; the output stays finite and bounded."""
    h = shared
    _deliver(h, topic, key, _stamped(poked(_TEMPLATES[topic], path, HUGE), h.t_ns))
    corr, inputs, planner = _cycle_now(h)
    weight = h.node.cfg.vehicle.mass * 9.81 * h.node.cfg.vehicle.mu
    # Bound: with no downforce the planner never asks for more than the friction-limited force, mu times the
    # normal force, < 3 m g on this road even at absurd speed in its fallbacks (F3 grows with v^2 only on crests).
    assert math.isfinite(corr.f1_minus_b) and abs(corr.f1_target) <= 3.0 * weight, (corr, planner.message)
    if inputs.level == 2 and key == 'odom':
        assert corr.f1_minus_b == 0.0
    if planner.level != 0:
        assert planner.message, 'a non-OK planner status needs a message'
    _deliver(h, topic, key, _valid(topic, h.t_ns))
    corr, inputs, _ = _cycle_now(h)
    assert inputs.level == 0 and corr.f1_minus_b < BRAKING_N, inputs.message


@pytest.mark.parametrize(
    ('column', 'value'),
    [(c, math.nan) for c in ROAD_PATCH_FIELDS if c != 'mu'] + [('mu', math.inf), ('mu', 0.0), ('mu', 5.0)],
)
def test_non_finite_patch_column_is_rejected(shared, column, value):
    """NaN anywhere but in ``mu`` (where it means "not stated"), and an adherence outside the contract's range."""
    h = shared
    msg = _patch_msg(stamp_ns=h.t_ns)
    data = np.frombuffer(bytes(msg.data), dtype='<f8').reshape(msg.height, msg.width, -1).copy()
    data[20, 3, ROAD_PATCH_FIELDS.index(column)] = value
    msg.data = data.tobytes()
    _deliver(h, 'road_patch', 'patch', msg)
    corr, inputs, planner = _cycle_now(h)
    assert inputs.level == 2 and 'road_patch: invalid message rejected' in inputs.message, inputs.message
    assert corr.f1_minus_b == 0.0 and planner.level == 2
    _deliver(h, 'road_patch', 'patch', _patch_msg(stamp_ns=h.t_ns))
    corr, inputs, _ = _cycle_now(h)
    assert inputs.level == 0 and corr.f1_minus_b < BRAKING_N, inputs.message


# ----------------------------------------------------------------------------- patch faults


def test_point_cloud_with_wrong_layout_is_rejected(harness):
    h = harness
    for mutate in (
        lambda m: setattr(m, 'fields', list(reversed(m.fields))),  # field order
        lambda m: setattr(m.fields[0], 'datatype', 7),  # FLOAT32
        lambda m: setattr(m, 'point_step', m.point_step - 8),
        lambda m: setattr(m, 'height', 1),  # not a 2-D grid; row count no longer matches the data
    ):
        msg = _patch_msg(stamp_ns=h.t_ns)
        mutate(msg)
        h.publish('road_patch', msg)
        assert spin_until(h.executor, lambda: h.node.inputs['patch'].last_error, 5.0)
        corr, inputs, planner = _after_one_cycle(h, 'patch_on')
        assert inputs.level == 2 and 'road_patch: invalid message rejected' in inputs.message, inputs.message
        assert 'PointCloud2' in inputs.message or 'RoadPatch' in inputs.message, inputs.message
        assert corr.f1_minus_b == 0.0 and planner.level == 2
        h.feed.steps = 0
        h.advance(0.02, each_step=h.feed)
        assert spin_until(h.executor, lambda: not h.node.inputs['patch'].last_error, 5.0)
        _recover(h)


def test_patch_that_does_not_cover_the_vehicle_gives_zero_correction(harness):
    h = harness
    h.feed.patch = _patch_msg(s0=60.0, length=100.0)  # starts 40 m ahead of the vehicle at s = 20
    h.feed.steps = 0
    h.advance(0.3, each_step=h.feed)
    planner = h.last_status(PLANNER)
    assert planner.level == 2 and 'no plan' in planner.message, planner.message
    assert 'off the road' in planner.message or 'no foot point on the road' in planner.message, planner.message
    assert h.received['brake_correction'][-1].f1_minus_b == 0.0
    h.feed.patch = _patch_msg()
    h.feed.steps = 0
    h.advance(0.3, each_step=h.feed)
    assert h.last_status(PLANNER).level == 0 and h.received['brake_correction'][-1].f1_minus_b < BRAKING_N


# ----------------------------------------------------------------------------- odometry jumps


def test_teleport_by_100_m_relocalizes(harness):
    h = harness
    h.feed.s = 120.0  # 100 m further along the road, in one odometry step
    h.advance(0.2, each_step=h.feed)
    planner = h.last_status(PLANNER)
    assert planner.level in (0, 1), planner.message
    # Localized at the new place (tolerance 0.05 m: the localizer's accuracy is ~1e-6 m; 2 decimals printed).
    assert float(planner.value('s_m')) == pytest.approx(120.0, abs=0.05)
    h.feed.s = 20.0
    h.advance(0.2, each_step=h.feed)
    assert float(h.last_status(PLANNER).value('s_m')) == pytest.approx(20.0, abs=0.05)
    assert h.received['brake_correction'][-1].f1_minus_b < BRAKING_N


def test_heading_flip_gives_zero_correction_and_error(harness):
    """Facing against the road direction (theta_s = pi): the lane-following plan does not apply -> no intervention."""
    h = harness
    h.feed.heading = math.pi
    h.advance(0.2, each_step=h.feed)
    planner = h.last_status(PLANNER)
    assert planner.level == 2 and 'heading' in planner.message, planner.message
    assert h.received['brake_correction'][-1].f1_minus_b == 0.0
    h.feed.heading = 0.0
    _recover(h)


def test_odometry_off_the_road_gives_zero_correction(harness):
    h = harness
    h.feed.odom = False
    h.publish('odom', OdometryState(h.t_ns, (1e4, 1e4, 0.0), (0.0, 0.0, 0.0, 1.0), (20.0, 0.0, 0.0), (0.0, 0.0, 0.0)))
    h.drain()
    corr, _, planner = _after_one_cycle(h, 'odom')
    assert planner.level == 2 and corr.f1_minus_b == 0.0, planner.message
    assert 'off the road' in planner.message or 'no foot point on the road' in planner.message, planner.message
    _recover(h)


# ----------------------------------------------------------------------------- time


def test_clock_jumping_back_5_s_resets_inputs_then_recovers(harness):
    h = harness
    h.t_ns -= 5_000_000_000  # bag loop / sim reset
    h.feed.steps = 1  # no patch for a while: the old patch is stamped 5 s in the future
    h.advance(0.15, each_step=h.feed)
    msgs = [st.message for r in h.received['diagnostics'] for st in r.statuses if st.name == INPUTS]
    assert any('time went backwards' in m for m in msgs), msgs[-3:]
    # Every correction published after the jump with the patch reset is zero.
    assert h.received['brake_correction'][-1].f1_minus_b == 0.0
    assert h.last_status(PLANNER).level == 2
    h.feed.steps = 0
    h.advance(0.3, each_step=h.feed)
    _recover(h)


# ----------------------------------------------------------------------------- staleness


@pytest.mark.parametrize('key', ['odom', 'patch_on', 'pedal', 'imu'])
def test_each_input_going_stale_and_coming_back(harness, key):
    h = harness
    timeout = {'odom': 0.2, 'patch_on': 1.0, 'pedal': 0.5, 'imu': 0.2}[key]
    setattr(h.feed, key, False)
    stop_ns = h.t_ns
    h.received['brake_correction'].clear()
    h.advance(timeout + 2 * PERIOD + 0.05, each_step=h.feed)
    setattr(h.feed, key, True)
    name = {'odom': 'odom', 'patch_on': 'road_patch', 'pedal': 'brake_pedal', 'imu': 'imu'}[key]
    inputs = h.last_status(INPUTS)
    assert inputs.level == 2 and f'{name}: stale' in inputs.message, inputs.message
    late = [c for c in h.received['brake_correction'] if (c.stamp_ns - stop_ns) * 1e-9 > timeout + PERIOD + STEP + 1e-3]
    assert late, 'no correction after the timeout'
    if key in ('odom', 'patch_on'):
        # Documented: zero within the input timeout + one planning period (+ one clock step).
        assert all(c.f1_minus_b == 0.0 for c in late), [c.f1_minus_b for c in late]
    elif key == 'pedal':
        assert all(c.b_nominal == 0.0 and c.f1_minus_b < BRAKING_N for c in late)
    else:
        assert all(c.f1_minus_b < BRAKING_N for c in late) and h.last_status(PLANNER).level == 0
    if key == 'patch_on':
        h.feed.steps = 0
    _recover(h)


# ----------------------------------------------------------------------------- planner faults


def test_infeasible_start_gives_flagged_soft_fallback(harness):
    """60 m/s 10 m before the U-turn's 25 m radius: no braking can make it -> best achievable braking, WARN."""
    h = harness
    h.feed.s, h.feed.v = 30.0, 60.0
    h.advance(0.2, each_step=h.feed)
    planner = h.last_status(PLANNER)
    assert planner.level == 1 and planner.value('status') == 'soft_fallback', planner.message
    assert 'infeasible start' in planner.message
    corr = h.received['brake_correction'][-1]
    # Best achievable braking: at least 0.5 g of extra braking (friction allows ~mu g = 1 g on the approach).
    assert corr.f1_minus_b < -0.5 * h.node.cfg.vehicle.mass * 9.81, corr


def _fake_failure(status):
    def solve(coeffs, l, v0, B, stopped):
        return SimpleNamespace(status=status, iterations=7, x=np.zeros(1)), 0.0, 0.0

    return solve


SOLVER_FAILURES = [
    (clarabel.SolverStatus.MaxTime, 'time_limit'),
    (clarabel.SolverStatus.NumericalError, 'solver_failed'),
]


@pytest.mark.parametrize(('status', 'expected'), SOLVER_FAILURES)
def test_solver_failure_shifts_the_last_plan_and_warns(harness, monkeypatch, status, expected):
    """The solve fails after solved cycles on the U-turn approach: the last solved plan, shifted to the current
    state, keeps braking (no maximum-braking pulse); WARN naming the fallback."""
    h = harness
    monkeypatch.setattr(h.node.planner._hard, 'solve', _fake_failure(status))
    h.advance(0.15, each_step=h.feed)
    planner = h.last_status(PLANNER)
    assert planner.level == 1 and planner.value('status') == expected, planner.message
    assert planner.value('fallback') == 'shifted' and 'shifted-plan fallback' in planner.message
    corr = h.received['brake_correction'][-1]
    # the planned braking (0.3-0.4 g before the turn, see the node tests), far from maximum braking (~1 g)
    mg = h.node.cfg.vehicle.mass * 9.80665
    assert -0.6 * mg < corr.f1_minus_b < BRAKING_N, corr
    monkeypatch.undo()
    _recover(h)


@pytest.mark.parametrize(('status', 'expected'), SOLVER_FAILURES)
def test_solver_failure_without_a_feasible_plan_gives_max_braking_and_error(harness, monkeypatch, status, expected):
    """No stored plan (reset) and an infeasible start (60 m/s 20 m before the turn, 11 m when predicted at the 0.15 s
    actuation delay): maximum braking, ERROR."""
    h = harness
    monkeypatch.setattr(h.node.planner._hard, 'solve', _fake_failure(status))
    h.node.planner.reset()
    h.feed.s, h.feed.v = 40.0, 60.0
    h.advance(0.15, each_step=h.feed)
    planner = h.last_status(PLANNER)
    assert planner.level == 2 and planner.value('status') == expected, planner.message
    assert planner.value('fallback') == 'max_braking' and 'maximum-braking fallback' in planner.message
    corr = h.received['brake_correction'][-1]
    # Maximum braking: |F1| = sqrt((u mu F3)^2 - F2^2) with the friction utilisation u of the planned cone, at least
    # u mu m g within 2 % (grade < 10 %) on the approach, more where the bank blend starts.
    margins = h.node.cfg.margins
    mu_mg = margins.friction_utilisation * h.node.cfg.vehicle.mu * h.node.cfg.vehicle.mass * 9.80665
    assert -1.2 * mu_mg < corr.f1_target < -0.98 * mu_mg, corr
    monkeypatch.undo()
    h.feed.s, h.feed.v = 20.0, 20.0
    _recover(h)


def test_solver_raising_is_contained(harness, monkeypatch):
    """A solver that raises (e.g. a bug in a wrapper) must not take the node down: fallback + ERROR."""
    h = harness

    def boom(*a, **k):
        raise RuntimeError('injected solver crash')

    monkeypatch.setattr(h.node.planner._hard, 'solve', boom)
    h.advance(0.15, each_step=h.feed)
    planner = h.last_status(PLANNER)
    assert planner.level == 2 and 'injected solver crash' in planner.message, planner.message
    assert h.received['brake_correction'][-1].f1_minus_b == 0.0
    monkeypatch.undo()
    _recover(h)


# ----------------------------------------------------------------------------- restart


def test_lifecycle_deactivate_activate_mid_run(harness):
    h = harness
    h.node.trigger_deactivate()
    h.received['brake_correction'].clear()
    h.advance(0.3, each_step=h.feed)
    assert not h.received['brake_correction'], 'an inactive node must not publish'
    h.node.trigger_activate()
    h.advance(0.15, each_step=h.feed)
    assert h.received['brake_correction'] and h.received['brake_correction'][-1].f1_minus_b < BRAKING_N


def test_node_destroyed_and_recreated_while_peer_publishes(harness):
    from nonplanar_safety.nodes.safety_node import SafetyNode

    h = harness

    def restart(ctx):  # the peer keeps publishing while no node is there
        node = SafetyNode(context=ctx, namespace='/ego')
        node.trigger_configure()
        node.trigger_activate()
        return node

    node = h.replace_node(restart, 10, 0.01, h.feed)
    h.received['brake_correction'].clear()
    # The new node starts from nothing: until a patch arrives it publishes zero corrections only (no held state).
    h.feed.patch_on = False
    h.advance(0.2, each_step=h.feed)
    corrs = h.received['brake_correction']
    assert corrs and all(c.f1_minus_b == 0.0 for c in corrs), [c.f1_minus_b for c in corrs]
    assert 'road_patch: no valid message received yet' in h.last_status(INPUTS).message
    h.feed.patch_on, h.feed.steps = True, 0
    h.advance(0.1, each_step=h.feed)
    assert spin_until(h.executor, lambda: node.inputs['patch'].received > 0, 10.0)
    h.advance(0.2, each_step=h.feed)
    assert corrs[-1].f1_minus_b < BRAKING_N, h.last_status(INPUTS)


# ----------------------------------------------------------------------------- hostile input (issue 18)


def _patch_with_s(h, s_values):
    """A patch of two stations (valid layout, finite values, 1 KB) whose coord_s column is ``s_values`` (2,)."""
    msg = patch_to_codec(sample_patch(ROAD, 0.0, 1.0, ds=1.0, half_width=1.0, dy=2.0), h.t_ns, 'map').to_msg()
    data = np.frombuffer(bytes(msg.data), dtype='<f8').reshape(msg.height, msg.width, -1).copy()
    assert data.shape[0] == 2
    data[:, :, ROAD_PATCH_FIELDS.index('coord_s')] = np.asarray(s_values, dtype=float)[:, None]
    msg.data = data.tobytes()
    return msg


@pytest.mark.parametrize(
    ('s_values', 'why'),
    [
        ((0.0, 1e15), 'contract limit'),  # was MemoryError: a 1 m search grid over 1e15 m
        ((-1.7e308, 1.7e308), 'contract limit'),  # was OverflowError
        ((0.0, 1e6), 'spans 1e+06 m'),  # was 17.9 s and 3.2 GB in the callback
        ((0.0, 6000.0), 'patch_max_length'),  # within the contract, beyond what the planner needs
    ],
    ids=['span_1e15', 'span_max_float', 'span_1e6', 'span_6_km'],
)
def test_patch_with_an_absurd_s_span_is_rejected_and_the_node_goes_on(harness, s_values, why):
    h = harness
    _deliver(h, 'road_patch', 'patch', _patch_with_s(h, s_values))
    corr, inputs, planner = _cycle_now(h)
    assert inputs.level == 2 and 'road_patch: invalid message rejected' in inputs.message, inputs.message
    assert why in inputs.message, inputs.message
    assert corr.f1_minus_b == 0.0 and planner.level == 2
    _deliver(h, 'road_patch', 'patch', _patch_msg(stamp_ns=h.t_ns))
    corr, inputs, _ = _cycle_now(h)
    assert inputs.level == 0 and corr.f1_minus_b < BRAKING_N, inputs.message


def test_odometry_at_1e200_mps_gives_zero_correction_and_error(harness):
    """One odometry message at 1e200 m/s (finite, so the codec passes it) gives a speed profile that overflows to
    Inf unless the planner refuses it: the node answers with a zero correction and an ERROR, and keeps running."""
    h = harness
    _deliver(h, 'odom', 'odom', _odom(h.t_ns, v=1e200).to_msg())
    corr, _, planner = _cycle_now(h)
    assert corr.f1_minus_b == 0.0 and planner.level == 2, planner.message
    assert 'plausible maximum' in planner.message, planner.message
    _deliver(h, 'odom', 'odom', _odom(h.t_ns).to_msg())
    corr, inputs, _ = _cycle_now(h)
    assert inputs.level == 0 and corr.f1_minus_b < BRAKING_N, inputs.message


def _reframed(msg, frame=None, child=None):
    out = copy.deepcopy(msg)
    if frame is not None:
        out.header.frame_id = frame
    if child is not None:
        out.child_frame_id = child
    return out


FRAME_CASES = [
    ('odom', 'odom', {'frame': 'odom'}),
    ('odom', 'odom', {'frame': 'utm'}),
    ('odom', 'odom', {'frame': 'camera'}),
    ('odom', 'odom', {'child': 'camera'}),
    ('road_patch', 'patch', {'frame': 'odom'}),
    ('road_patch', 'patch', {'frame': 'utm'}),
    ('imu', 'imu', {'frame': 'camera'}),
]


@pytest.mark.parametrize(('topic', 'key', 'change'), FRAME_CASES, ids=[f'{c[0]}:{c[2]}' for c in FRAME_CASES])
def test_input_in_another_frame_is_rejected(harness, topic, key, change):
    """No transform is configured: a pose or surface in odom / utm / camera must not be planned on as if in map."""
    h = harness
    valid = {'odom': _odom(h.t_ns).to_msg(), 'road_patch': _patch_msg(stamp_ns=h.t_ns), 'imu': _valid('imu', h.t_ns)}
    _deliver(h, topic, key, _reframed(valid[topic], **change))
    corr, inputs, planner = _cycle_now(h)
    assert inputs.level == 2 and 'no transform is configured' in inputs.message, inputs.message
    assert next(iter(change.values())) in inputs.message
    if key in ('odom', 'patch'):
        assert corr.f1_minus_b == 0.0 and planner.level == 2
    else:  # IMU is monitored only
        assert corr.f1_minus_b < BRAKING_N
    _deliver(h, topic, key, valid[topic])
    corr, inputs, _ = _cycle_now(h)
    assert inputs.level == 0 and corr.f1_minus_b < BRAKING_N, inputs.message


def test_patch_above_patch_max_points_is_rejected_before_conversion(harness):
    """The work per patch is bounded by the node's limit, not by the message: a patch over ``patch_max_points`` is
    refused by its size alone, so a stream of huge patches cannot slow the planning cycle."""
    from rclpy.parameter import Parameter

    h = harness
    big = _patch_msg(stamp_ns=h.t_ns)  # 161 x 7 = 1127 points
    limit = big.height * big.width - 1
    assert h.node.set_parameters([Parameter('patch_max_points', value=limit)])[0].successful
    try:
        _deliver(h, 'road_patch', 'patch', big)
        corr, inputs, _ = _cycle_now(h)
        assert inputs.level == 2 and f'above patch_max_points = {limit}' in inputs.message, inputs.message
        assert corr.f1_minus_b == 0.0
        # every cycle still answers while such patches keep coming (the planner's rate in sim time holds)
        h.received['brake_correction'].clear()
        h.advance(1.0, each_step=h.feed)
        assert len(h.received['brake_correction']) == round(1.0 * RATE_HZ)
        # far beyond the limit: refused by its serialized size, before rclpy converts it to a message
        assert h.node.set_parameters([Parameter('patch_max_points', value=4)])[0].successful
        _deliver(h, 'road_patch', 'patch', big)
        corr, inputs, _ = _cycle_now(h)
        assert 'bytes, more than patch_max_points = 4 points can take' in inputs.message, inputs.message
        assert corr.f1_minus_b == 0.0
    finally:
        assert h.node.set_parameters([Parameter('patch_max_points', value=50_000)])[0].successful
    _deliver(h, 'road_patch', 'patch', _patch_msg(stamp_ns=h.t_ns))
    corr, inputs, _ = _cycle_now(h)
    assert inputs.level == 0 and corr.f1_minus_b < BRAKING_N, inputs.message


def test_use_sim_time_without_clock_is_reported_by_a_wall_clock_heartbeat(ros_context):
    """With use_sim_time and no /clock the planner never runs: the heartbeat says so instead of silence."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from nonplanar_msgs_py import TOPICS
    from nonplanar_safety.nodes.safety_node import SafetyNode

    node = SafetyNode(
        context=ros_context,
        namespace='/ego',
        parameter_overrides=[
            rclpy.parameter.Parameter('use_sim_time', value=True),
            rclpy.parameter.Parameter('heartbeat_period', value=0.2),
        ],
    )
    node.trigger_configure()
    node.trigger_activate()
    peer = rclpy.create_node('heartbeat_peer', context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    got = []
    spec = TOPICS['diagnostics']
    peer.create_subscription(spec.msg_type, spec.name, lambda m: got.append(DiagnosticReport.from_msg(m)), spec.qos)
    executor.add_node(node)
    executor.add_node(peer)
    try:

        def reported():
            return any(
                st.name == PLANNER and st.level == 2 and 'no /clock' in st.message for r in got for st in r.statuses
            )

        assert spin_until(executor, reported, 10.0), [st.message for r in got for st in r.statuses]
        assert node.get_clock().now().nanoseconds == 0  # sim time never started: no planning cycle ran
    finally:
        executor.shutdown()
        peer.destroy_node()
        node.destroy_node()


def test_implausible_pedal_force_is_rejected_and_planned_with_b_0(harness):
    """-3.4e16 N of driver brake passed straight through to f1_target (the fuzz suite's find): now rejected as
    implausible (beyond 3 m g), planned as coasting (B = 0), still protected."""
    h = harness
    _deliver(h, 'brake_pedal', 'pedal', _stamped(BrakePedal(h.t_ns, force=-3.4e16, travel=1.0).to_msg(), h.t_ns))
    corr, inputs, _ = _cycle_now(h)
    assert inputs.level == 2 and 'implausible' in inputs.message, inputs.message
    assert corr.b_nominal == 0.0 and corr.f1_minus_b < BRAKING_N
    _deliver(h, 'brake_pedal', 'pedal', _valid('brake_pedal', h.t_ns))
    corr, inputs, _ = _cycle_now(h)
    assert inputs.level == 0, inputs.message
