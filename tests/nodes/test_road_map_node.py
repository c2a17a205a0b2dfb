"""road_map_node in-process: shipped YAML loads, patches follow a moving odometry source, bad values are refused."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rclpy.parameter import Parameter
from rostest_util import spin_until
from scipy.spatial.transform import Rotation

from nonplanar_msgs_py import TOPICS, OdometryState, RoadPatch
from nonplanar_safety.road import load_road

CONFIG = Path(__file__).resolve().parents[2] / 'ros2_ws/src/nonplanar_safety/config/road_map_node.yaml'


def _odom_at(road, s, stamp_ns):
    g = road.geometry(np.array([s]), np.array([0.0]))
    R = g.body_frame(np.array([0.0]))[0]
    x = g.p.x[0] + road_com_offset(g)
    return OdometryState(
        stamp_ns=stamp_ns,
        position=x,
        orientation=Rotation.from_matrix(R).as_quat(),
        linear_velocity=(15.0, 0.0, 0.0),
        angular_velocity=(0.0, 0.0, 0.0),
    ).to_msg()


def road_com_offset(g):
    return 0.55 * g.normal[0]  # CoM 0.55 m above the surface, along the normal


@pytest.fixture
def node_and_executor():
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from nonplanar_safety.nodes.road_map_node import RoadMapNode

    context = rclpy.context.Context()
    rclpy.init(args=['--ros-args', '--params-file', str(CONFIG), '-p', 'rate_hz:=50.0'], context=context)
    node = RoadMapNode(context=context, namespace='/ego')
    helper = rclpy.create_node('road_map_test_peer', namespace='/ego', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    executor.add_node(helper)
    try:
        yield node, helper, executor
    finally:
        executor.shutdown()
        helper.destroy_node()
        node.destroy_node()
        context.try_shutdown()


def test_shipped_yaml_is_loaded(node_and_executor):
    node, _, _ = node_and_executor
    assert node.get_parameter('road').value == 'uturn'
    assert node.get_parameter('lookahead').value == 150.0
    assert node.get_parameter('rate_hz').value == 50.0  # command-line override wins over the file


def test_patches_follow_a_moving_odometry_source(node_and_executor):
    node, peer, executor = node_and_executor
    road = load_road('uturn')
    patches, maps = [], []
    spec = TOPICS['road_patch']
    peer.create_subscription(spec.msg_type, spec.name, lambda m: patches.append(RoadPatch.from_msg(m)), spec.qos)
    mspec = TOPICS['road_map']
    peer.create_subscription(mspec.msg_type, mspec.name, lambda m: maps.append(RoadPatch.from_msg(m)), mspec.qos)
    odom_pub = peer.create_publisher(TOPICS['odom'].msg_type, TOPICS['odom'].name, TOPICS['odom'].qos)
    assert spin_until(executor, lambda: odom_pub.get_subscription_count() > 0 and patches and maps, 10.0)

    # The whole road arrived once on the latched topic (late joiner), covering the road.
    assert maps[0].s[0] == pytest.approx(road.s_min) and maps[0].s[-1] == pytest.approx(road.s_max, abs=2.0)

    lookbehind = node.get_parameter('lookbehind').value
    for s_vehicle in (5.0, 40.0, 80.0, 120.0):
        patches.clear()
        stamp = node.get_clock().now().nanoseconds
        odom_pub.publish(_odom_at(road, s_vehicle, stamp))

        def follows(s_vehicle=s_vehicle):
            return bool(patches) and abs(patches[-1].s[0] - max(road.s_min, s_vehicle - lookbehind)) < 1e-6

        assert spin_until(executor, follows, 10.0), f'patch did not follow odometry to s={s_vehicle}'
        p = patches[-1]
        # The patch geometry is the road's geometry at its nodes (float64 end to end).
        np.testing.assert_allclose(p.x, road.partials(*np.meshgrid(p.s, p.y, indexing='ij')).x, atol=1e-9)
        assert p.frame_id == 'map'


def test_patches_lie_on_the_road_grid_so_the_surface_does_not_depend_on_where_they_were_cut():
    from nonplanar_safety.road import PatchSurface, sample_patch
    from nonplanar_safety.road.patch import patch_start

    road, ds, lookbehind = load_road('uturn'), 1.0, 10.0
    assert patch_start(road, 40.37 - lookbehind, ds) == road.s_min + 30.0
    assert patch_start(road, -5.0, ds) == road.s_min  # clipped to the road
    assert patch_start(road, road.s_max + 10.0, ds) <= road.s_max - 2 * ds
    surfaces = []
    for s_vehicle in (40.37, 40.81, 41.2):  # the odometry a patch was cut from, one or two 10 ms steps apart
        start = patch_start(road, s_vehicle - lookbehind, ds)
        assert s_vehicle - lookbehind - ds < start <= s_vehicle - lookbehind
        surfaces.append(PatchSurface(sample_patch(road, start, 160.0 + ds, ds, 6.0, 0.5)))
    s_q, y_q = np.meshgrid(np.linspace(33.0, 170.0, 275), np.linspace(-5.0, 5.0, 7), indexing='ij')
    ref = surfaces[0].partials(s_q, y_q)
    for other in surfaces[1:]:  # bit-identical where they overlap (a grid step away from the patch's first station)
        q = other.partials(s_q, y_q)
        for field in ('x', 'xs', 'xy', 'xss', 'xsy', 'xyy'):
            np.testing.assert_array_equal(getattr(q, field), getattr(ref, field), err_msg=field)


def test_the_planner_on_a_grid_aligned_patch_brakes_as_on_the_exact_road():
    """The uturn's line -> arc joints (40, 60 m) are road grid stations: on patches cut where the road map cuts
        them, the stage-0 correction matches the exact road's within 0.5 %; cut 0.7 m off the grid (the joints then
    0.3 m into a cell, the worst offset measured: +4.4 %), they do not."""
    from nonplanar_safety.planner import BrakingPlanner, PlannerSettings
    from nonplanar_safety.road import PatchSurface, sample_patch
    from nonplanar_safety.road.patch import patch_start
    from nonplanar_safety.stages import StageConfig
    from nonplanar_safety.vehicle import VehicleParams

    road = load_road('uturn')
    assert {40.0, 60.0} <= set(road.breakpoints.tolist())
    planner = BrakingPlanner(
        VehicleParams(), StageConfig(horizon=120.0, n_stages=100), PlannerSettings(time_limit=10.0)
    )  # no deadline: physics
    worst_off_grid = 0.0
    for s_vehicle in (20.3, 30.7, 40.2):
        exact = planner.plan(road, s_vehicle, 0.0, 0.0, 20.0, 0.0).correction
        assert exact < -4000.0  # braking for the turn
        start = patch_start(road, s_vehicle - 10.0, 1.0)
        aligned = planner.plan(
            PatchSurface(sample_patch(road, start, 161.0, 1.0, 6.0, 0.5)), s_vehicle, 0.0, 0.0, 20.0, 0.0
        )
        assert aligned.correction == pytest.approx(exact, rel=5e-3), (s_vehicle, aligned.correction, exact)
        off = PatchSurface(sample_patch(road, start + 0.7, 161.0, 1.0, 6.0, 0.5))
        worst_off_grid = max(
            worst_off_grid, abs(planner.plan(off, s_vehicle, 0.0, 0.0, 20.0, 0.0).correction / exact - 1)
        )
    assert worst_off_grid > 1e-2  # what the alignment is for


def test_invalid_parameter_is_refused_and_previous_config_kept(node_and_executor):
    node, _, _ = node_and_executor
    before = node.params.config
    result = node.set_parameters([Parameter('road', value='no_such_road')])[0]
    assert not result.successful and 'no_such_road' in result.reason
    result = node.set_parameters([Parameter('rate_hz', value=-1.0)])[0]
    assert not result.successful
    assert node.params.config is before
    result = node.set_parameters([Parameter('road_params', value='radius=40')])[0]
    assert result.successful, result.reason
    assert node.params.config is not before


def _values(**overrides):
    from nonplanar_safety.nodes.road_map_node import PARAMS

    return {p.name: p.default for p in PARAMS} | overrides


#: A 100 km straight (the longest road the library takes) at the default map_resolution_s 2 m and the default
#: lateral grid (2 x 6 m at 0.5 m: 25 offsets) would be 50 001 x 25 = 1.25 M points on road/map, 6 x the contract's
#: limit. The smallest multiple of 2 m that fits is 14 m (7 143 x 25 = 178 575; 12 m gives 8 334 x 25 = 208 350).
LONG_ROAD = {'road': 'straight', 'road_params': 'length=100000'}


def test_whole_road_map_is_coarsened_to_fit_the_contract():
    from nonplanar_msgs_py import ROAD_PATCH_MAX_POINTS
    from nonplanar_safety.nodes.road_map_node import build_config

    cfg = build_config(_values(**LONG_ROAD))
    assert cfg.map_ds == 14.0
    span = cfg.road.s_max - cfg.road.s_min
    n_points = (int(span / cfg.map_ds) + 1) * (2 * int(cfg.half_width / cfg.dy) + 1)
    assert n_points == 178_575 <= ROAD_PATCH_MAX_POINTS
    # a road that fits keeps the requested spacing
    assert build_config(_values()).map_ds == 2.0


@pytest.mark.parametrize(
    'overrides',
    [{}, LONG_ROAD, {'resolution_s': 0.3, 'resolution_y': 0.35, 'half_width': 4.9}, {'lookahead': 7.77}],
)
def test_grid_shape_used_for_the_limits_is_the_grid_sample_patch_builds(overrides):
    """The limits are checked on the grid the node will publish, so they must count it as sample_patch does."""
    from nonplanar_safety.nodes.road_map_node import build_config, patch_grid_shape
    from nonplanar_safety.road import sample_patch

    cfg = build_config(_values(**overrides))
    road = cfg.road
    for length, ds in ((cfg.lookahead + cfg.lookbehind + cfg.ds, cfg.ds), (road.s_max - road.s_min, cfg.map_ds)):
        length = min(length, road.s_max - road.s_min)
        samples = sample_patch(road, road.s_min, length, ds, cfg.half_width, cfg.dy)
        assert patch_grid_shape(length, ds, cfg.half_width, cfg.dy) == (samples.s.size, samples.y.size)


def test_node_publishes_the_coarsened_whole_road_map():
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from nonplanar_msgs_py import ROAD_PATCH_MAX_POINTS
    from nonplanar_safety.nodes.road_map_node import RoadMapNode

    context = rclpy.context.Context()
    args = ['--ros-args', '-p', 'road:=straight', '-p', 'road_params:=length=100000', '-p', 'rate_hz:=1.0']
    rclpy.init(args=args, context=context)
    node = helper = executor = None
    try:
        node = RoadMapNode(context=context, namespace='/ego')
        helper = rclpy.create_node('road_map_test_peer', namespace='/ego', context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        executor.add_node(helper)
        maps = []
        mspec = TOPICS['road_map']
        helper.create_subscription(mspec.msg_type, mspec.name, lambda m: maps.append(RoadPatch.from_msg(m)), mspec.qos)
        assert spin_until(executor, lambda: bool(maps), 20.0), 'no road/map'
        m = maps[0]
        assert m.s.size * m.y.size <= ROAD_PATCH_MAX_POINTS
        # 14 m stations from the road start to within one station of its end (float64 stations: 1e-9 m)
        np.testing.assert_allclose(np.diff(m.s), 14.0, atol=1e-9)
        assert m.s[0] == 0.0 and 100_000.0 - 14.0 < m.s[-1] <= 100_000.0
    finally:
        if executor is not None:
            executor.shutdown()
        for n in (helper, node):
            if n is not None:
                n.destroy_node()
        context.try_shutdown()
