"""Fault injection into road_map_node (in-process, sim time): bad odometry fields, off-road and teleporting
odometry, odometry going stale and coming back, time going backwards, a restart. Documented behaviour (module
docstring): the patch keeps being published from the last known station with a WARN diagnostic saying why; it
follows the odometry again as soon as valid odometry arrives.
"""

from __future__ import annotations

import functools
import math
from pathlib import Path

import numpy as np
import pytest
from fault_util import HUGE, NON_FINITE, float_paths, poked
from rostest_util import NodeHarness, fault_test_args, spin_until
from scipy.spatial.transform import Rotation

from nonplanar_msgs_py import DiagnosticReport, OdometryState, RoadPatch
from nonplanar_safety.road import load_road

CONFIG = Path(__file__).resolve().parents[2] / 'ros2_ws/src/nonplanar_safety/config/road_map_node.yaml'
STATUS = '/ego/road_map_node: patch'
RATE_HZ = 20.0
STEP = 0.05  # one patch period of sim time per step
ROAD = load_road('uturn')
S0 = 40.0


def _odom(t, s=S0, heading=0.0):
    g = ROAD.geometry(np.array([s]), np.array([0.0]))
    R = g.body_frame(np.array([heading]))[0]
    return OdometryState(
        stamp_ns=t,
        position=g.p.x[0] + 0.55 * g.normal[0],
        orientation=Rotation.from_matrix(R).as_quat(),
        linear_velocity=(15.0, 0.0, 0.0),
        angular_velocity=(0.0, 0.0, 0.0),
    ).to_msg()


class Feed:
    def __init__(self, h):
        self.h, self.on, self.s, self.heading = h, True, S0, 0.0

    def __call__(self, t):
        if self.on:
            self.h.publish('odom', _odom(t, self.s, self.heading))


def _make(context):
    from nonplanar_safety.nodes.road_map_node import RoadMapNode

    node = RoadMapNode(context=context, namespace='/ego')
    h = NodeHarness(
        context,
        node,
        outputs={'road_patch': RoadPatch, 'diagnostics': DiagnosticReport},
        inputs=('odom', 'clock'),
    )
    h.feed = Feed(h)
    h.advance = functools.partial(h.advance, step=STEP)
    return h


@pytest.fixture(scope='module')
def shared():
    import rclpy

    context = rclpy.context.Context()
    rclpy.init(
        # A small patch (40 m x 6 m at 1 m) keeps every cycle cheap; the logic under test does not depend on its size.
        args=fault_test_args(CONFIG, RATE_HZ)
        + ['-p', 'lookahead:=40.0', '-p', 'half_width:=3.0', '-p', 'resolution_y:=1.0', '-p', 'map_resolution_s:=10.0'],
        context=context,
    )
    h = _make(context)
    h.t_ns = 20_000_000_000
    try:
        yield h
    finally:
        h.close()
        context.try_shutdown()


def _start(h):
    return h.received['road_patch'][-1].s[0]


def _expected_start(h, s):
    return max(ROAD.s_min, s - h.node.cfg.lookbehind)


@pytest.fixture
def harness(shared):
    h = shared
    h.feed.on, h.feed.s, h.feed.heading = True, S0, 0.0
    h.advance(0.15, each_step=h.feed)
    assert h.last_status(STATUS).level == 0, h.last_status(STATUS).message
    # The patch starts lookbehind behind the vehicle (tolerance: the localizer's ~1e-6 m accuracy).
    assert _start(h) == pytest.approx(_expected_start(h, S0), abs=1e-3)
    return h


CASES = float_paths(_odom(1))


def _bad_then_tick(h, msg):
    """Deliver a bad odometry message, then run one patch period without odometry; return the status."""
    h.publish('odom', msg)
    h.drain()
    h.feed.on = False
    h.received['road_patch'].clear()
    h.advance(STEP, each_step=h.feed)
    h.feed.on = True
    assert h.received['road_patch'], 'the patch must keep coming'
    return h.last_status(STATUS)


def _deliver_and_publish(h, msg):
    """Deliver one odometry message, then run the patch callback once directly (clock frozen); return the status."""
    n_patch, n_diag = len(h.received['road_patch']), len(h.received['diagnostics'])
    h.publish('odom', msg)
    h.drain()
    spin_until(h.executor, lambda: False, 0.005)  # let the (small) odometry message arrive
    h.node._publish_patch()
    assert spin_until(
        h.executor, lambda: len(h.received['road_patch']) > n_patch and len(h.received['diagnostics']) > n_diag, 5.0
    ), 'the patch must keep coming'
    return h.last_status(STATUS)


@pytest.mark.parametrize('path', CASES)
def test_bad_odometry_field_is_ignored_with_warn_and_patch_kept(harness, path):
    h = harness
    for value in (*NON_FINITE, HUGE):
        msg = poked(_odom(h.t_ns, s=S0 + 30.0), path, value)  # a bad message that would move the patch
        st = _deliver_and_publish(h, msg)
        if value == HUGE and 'covariance' in path:
            # a huge covariance is legal: the pose itself is valid, the patch follows it
            assert st.level == 0 and _start(h) == pytest.approx(_expected_start(h, S0 + 30.0), abs=1e-3)
        elif value == HUGE and path.startswith('twist.'):
            assert st.level == 0, st.message  # the twist is not used by the road map
        else:
            assert st.level == 1, (path, value, st.message)
            assert 'invalid odometry ignored' in st.message or 'off the road' in st.message, st.message
            # Kept at the last known station (or, after an off-road reset, still the last station).
            assert _start(h) == pytest.approx(_expected_start(h, S0), abs=1e-3), (path, value)
        st = _deliver_and_publish(h, _odom(h.t_ns))
        assert st.level == 0, st.message
        assert _start(h) == pytest.approx(_expected_start(h, S0), abs=1e-3)


def test_teleport_by_100_m_and_back(harness):
    h = harness
    h.feed.s = S0 + 100.0
    h.advance(STEP * 2, each_step=h.feed)
    assert _start(h) == pytest.approx(_expected_start(h, S0 + 100.0), abs=1e-3)
    h.feed.s = S0
    h.advance(STEP * 2, each_step=h.feed)
    assert _start(h) == pytest.approx(_expected_start(h, S0), abs=1e-3) and h.last_status(STATUS).level == 0


def test_heading_flip_does_not_move_the_patch(harness):
    h = harness
    h.feed.heading = math.pi
    h.advance(STEP * 2, each_step=h.feed)
    assert _start(h) == pytest.approx(_expected_start(h, S0), abs=1e-3) and h.last_status(STATUS).level == 0


def test_vehicle_past_the_road_end_gives_warn(harness):
    h = harness
    end = ROAD.geometry(np.array([ROAD.s_max]), np.array([0.0]))
    far = end.p.x[0] + 50.0 * end.es[0]  # 50 m beyond the end of the road, along its direction
    msg = OdometryState(h.t_ns, far, (0.0, 0.0, 0.0, 1.0), (15.0, 0.0, 0.0), (0.0, 0.0, 0.0)).to_msg()
    st = _bad_then_tick(h, msg)
    assert st.level == 1 and 'off the road' in st.message, st.message
    p = h.received['road_patch'][-1]
    assert p.s[0] >= ROAD.s_min and p.s[-1] <= ROAD.s_max + 1e-9  # still a patch of the road
    h.advance(STEP * 2, each_step=h.feed)
    assert h.last_status(STATUS).level == 0


def test_odometry_stale_and_back(harness):
    h = harness
    h.feed.on = False
    h.advance(h.node.cfg.odom_timeout + 2 * STEP, each_step=h.feed)
    st = h.last_status(STATUS)
    assert st.level == 1 and 'odometry stale' in st.message, st.message
    assert _start(h) == pytest.approx(_expected_start(h, S0), abs=1e-3)  # last known station
    h.feed.on, h.feed.s = True, S0 + 20.0
    h.advance(STEP * 2, each_step=h.feed)
    assert h.last_status(STATUS).level == 0 and _start(h) == pytest.approx(_expected_start(h, S0 + 20.0), abs=1e-3)


def test_clock_jumping_back_5_s_with_odometry_stopped_is_reported(harness):
    """Time goes back 5 s and odometry stops: the last odometry is from the future; it must not count as fresh."""
    h = harness
    h.feed.on = False
    h.t_ns -= 5_000_000_000
    h.advance(STEP * 2, each_step=h.feed)
    st = h.last_status(STATUS)
    assert st.level == 1 and 'time went backwards' in st.message, st.message
    h.feed.on = True
    h.advance(STEP * 2, each_step=h.feed)
    assert h.last_status(STATUS).level == 0, h.last_status(STATUS).message


def test_node_destroyed_and_recreated_while_peer_publishes(harness):
    from nonplanar_safety.nodes.road_map_node import RoadMapNode

    h = harness
    h.replace_node(lambda ctx: RoadMapNode(context=ctx, namespace='/ego'), 5, 0.05, h.feed)
    assert spin_until(h.executor, lambda: h.pubs['odom'].get_subscription_count() > 0, 5.0)
    h.advance(STEP * 4, each_step=h.feed)
    assert h.last_status(STATUS).level == 0 and _start(h) == pytest.approx(_expected_start(h, S0), abs=1e-3)


MOUNTAIN = Path(__file__).resolve().parents[2] / 'ros2_ws/src/nonplanar_safety/config/roads/mountain_s_curve.yaml'

#: Parameter sets any local process could send at run time, each refused with its reason (regex): the first four
#: would raise out of an unguarded parameter callback (OSError, MemoryError), the rest are plausible-looking values.
BAD_AT_RUN_TIME = [
    ('name_too_long', {'road': 'x' * 300}, r'unknown road .x+\.\.\. \(\d+ characters\): not a built-in'),
    ('name_too_long_yaml', {'road': 'x' * 300 + '.yaml'}, r'\(305 characters\): cannot read road file \(File name too'),
    ('device', {'road': '/dev/null'}, r"unknown road '/dev/null': .*not a road file"),
    ('secret', {'road': '/etc/shadow'}, r"unknown road '/etc/shadow': .*not a road file"),  # never opened, never echoed
    ('straight_before_1e9', {'road_params': 'straight_before=1e9'}, r'straight_before: 1e\+09 m is longer'),
    (
        'radius_0.5',
        {'road_params': 'radius=0.5 half_width=0.4 lane_width=0.5'},
        r'curvature: 2 1/m is beyond \+-1\.0 1/m \(a radius below 1 m',
    ),
    ('road_shorter_than_ds', {'road': 'straight', 'road_params': 'length=0.5'}, r'resolution_s: 1\.0 m is longer'),
    # 50.1 m x 100 m at 0.1 m x 0.25 m: 502 x 401 = 201 302 points, just over the contract's 200 000
    (
        'patch_over_the_contract',
        {'resolution_s': 0.1, 'half_width': 50.0, 'resolution_y': 0.25},
        r'502 x 401 = 201302 points, more than the RoadPatch limit of 200000',
    ),
    ('follow_map_on_a_builtin_road', {'follow_map': True}, r'follow_map: road must be an OpenDRIVE \.xodr map file'),
    (
        'route_without_follow_map',
        {'route_from': '1:-1', 'route_to': '2:-1'},
        r'route_from / route_to: only with follow_map',
    ),
]


@pytest.mark.parametrize(('label', 'values', 'reason'), BAD_AT_RUN_TIME, ids=[c[0] for c in BAD_AT_RUN_TIME])
def test_bad_road_set_at_run_time_is_refused_and_the_old_road_kept(harness, label, values, reason):
    import re

    from rclpy.parameter import Parameter

    h = harness
    before = h.node.params.config
    before_values = {k: h.node.get_parameter(k).value for k in values}
    result = h.node.set_parameters_atomically([Parameter(k, value=v) for k, v in values.items()])
    assert not result.successful, label
    assert re.search(reason, result.reason), result.reason
    assert h.node.params.config is before
    assert {k: h.node.get_parameter(k).value for k in values} == before_values
    # the node keeps publishing patches of the old road (the uturn), following the odometry
    h.received['road_patch'].clear()
    h.advance(STEP * 2, each_step=h.feed)
    assert h.received['road_patch'], 'the patch must keep coming'
    assert h.last_status(STATUS).level == 0, h.last_status(STATUS).message
    p = h.received['road_patch'][-1]
    assert _start(h) == pytest.approx(_expected_start(h, S0), abs=1e-3)
    # the samples are the uturn's geometry at the nodes (float64 end to end)
    np.testing.assert_allclose(p.x, ROAD.partials(*np.meshgrid(p.s, p.y, indexing='ij')).x, atol=1e-9)


@pytest.mark.parametrize('frame', ['odom', 'utm', 'camera'])
def test_odometry_in_another_frame_is_ignored_and_patch_kept(harness, frame):
    """No transform is configured: a pose in another frame must not move the patch as if it were in map."""
    h = harness
    msg = _odom(h.t_ns, s=S0 + 30.0)
    msg.header.frame_id = frame
    st = _deliver_and_publish(h, msg)
    assert st.level == 1 and 'invalid odometry ignored' in st.message and frame in st.message, st.message
    assert _start(h) == pytest.approx(_expected_start(h, S0), abs=1e-3)
    st = _deliver_and_publish(h, _odom(h.t_ns))
    assert st.level == 0, st.message
