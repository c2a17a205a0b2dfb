"""Topic contract: every codec round-trips exactly through real rclpy pub/sub, and malformed input is rejected."""

from __future__ import annotations

import numpy as np
import pytest
from rostest_util import spin_until

from nonplanar_msgs_py import (
    TOPICS,
    BrakeCorrection,
    BrakePedal,
    ClockTime,
    CodecError,
    DiagnosticEntry,
    DiagnosticReport,
    FrictionEstimate,
    ImuSample,
    LossOfControlEntry,
    LossOfControlReport,
    OdometryState,
    RoadPatch,
    SpeedProfile,
    SteeringCommand,
    TireForces,
    VehicleGroundTruth,
    WheelBrakeCommand,
    WheelGroundTruth,
)
from nonplanar_msgs_py.codecs import ROAD_PATCH_ARRAYS, ROAD_PATCH_FIELDS, ROAD_PATCH_LAYOUTS

RNG = np.random.default_rng(42)


def _patch(ns=4, ny=3, **kw):
    args = dict(
        stamp_ns=1_700_000_000_123_456_789,
        s=np.linspace(10.0, 13.0, ns),
        y=np.linspace(-1.0, 1.0, ny),
        **{k: RNG.normal(size=(ns, ny, 3)) for k in ROAD_PATCH_ARRAYS},
    )
    args.update(kw)
    return RoadPatch(**args)


def _quat():
    q = RNG.normal(size=4)
    return q / np.linalg.norm(q)


# One example value per topic of the contract (keys must cover TOPICS).
EXAMPLES = {
    'road_patch': _patch(),
    'road_map': _patch(ns=6, ny=2),
    'odom': OdometryState(
        stamp_ns=42,
        position=RNG.normal(size=3) * 100,
        orientation=_quat(),
        linear_velocity=RNG.normal(size=3),
        angular_velocity=RNG.normal(size=3),
        pose_covariance=RNG.normal(size=36),
    ),
    'imu': ImuSample(stamp_ns=43, angular_velocity=RNG.normal(size=3), linear_acceleration=(0.1, -0.2, 9.81)),
    'brake_pedal': BrakePedal(stamp_ns=44, force=-1234.5, travel=0.25),
    'steering': SteeringCommand(stamp_ns=45, angle=-0.0123),
    'brake_correction': BrakeCorrection(stamp_ns=46, f1_minus_b=-812.25, f1_target=-812.25, b_nominal=0.0),
    'speed_profile': SpeedProfile(*(RNG.normal(size=7) for _ in range(5))),
    'friction_estimate': FrictionEstimate(stamp_ns=53, mu=0.45, confidence=0.8, distance=30.0, mu_lower_bound=0.3),
    'wheel_brake_command': WheelBrakeCommand(stamp_ns=47, torque=(100.0, 100.5, 50.25, 0.0)),
    'sim_wheels': WheelGroundTruth(
        stamp_ns=48, slip=RNG.normal(size=4), spin=RNG.normal(size=4), load=(4e3, 4e3, 3e3, 1.0)
    ),
    'sim_tire_forces': TireForces(
        stamp_ns=50, fx=RNG.normal(size=4) * 1e3, fy=RNG.normal(size=4) * 1e3, fz=(4e3, 4.1e3, 3e3, 0.0)
    ),
    'sim_state': VehicleGroundTruth(
        stamp_ns=51,
        s=12.5,
        y=-0.3,
        theta_s=0.02,
        sideslip=-0.01,
        speed=19.5,
        yaw_rate=0.4,
        steer=0.05,
        slip_angle=RNG.normal(size=4) * 0.05,
    ),
    'sim_events': LossOfControlReport(
        stamp_ns=52,
        events=(
            LossOfControlEntry(1_234_000_000, 'sideslip', -0.2, ''),
            LossOfControlEntry(2_000_000, 'wheel_lift', 12.5, 'fl'),
        ),
    ),
    'diagnostics': DiagnosticReport(
        stamp_ns=49,
        statuses=(
            DiagnosticEntry('safety_node: solver', DiagnosticEntry.OK, 'optimal', values=(('solve_ms', '0.8'),)),
            DiagnosticEntry('safety_node: inputs', DiagnosticEntry.ERROR, 'odom stale', hardware_id='ego'),
        ),
    ),
    'clock': ClockTime(stamp_ns=12_345_678_901),
}


def test_examples_cover_the_contract():
    assert set(EXAMPLES) == set(TOPICS)


def test_every_codec_round_trips_through_rclpy_pubsub(ros_context):
    """Publish each example on its contract topic and QoS; what arrives decodes to the same value, exactly."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    node = rclpy.create_node('codec_roundtrip', namespace='/ego', context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    received = {}
    try:
        pubs = {}
        for key, spec in TOPICS.items():

            def cb(msg, key=key):
                received.setdefault(key, msg)

            node.create_subscription(spec.msg_type, spec.name, cb, spec.qos)
            pubs[key] = node.create_publisher(spec.msg_type, spec.name, spec.qos)
        assert spin_until(
            executor, lambda: all(p.get_subscription_count() > 0 for p in pubs.values()), timeout_s=10.0
        ), 'publishers never matched their subscriptions'
        for key, pub in pubs.items():
            pub.publish(EXAMPLES[key].to_msg())
        assert spin_until(executor, lambda: len(received) == len(TOPICS), timeout_s=10.0), (
            f'missing: {set(TOPICS) - set(received)}'
        )
        for key, msg in received.items():
            value = EXAMPLES[key]
            assert type(value).from_msg(msg) == value, key
    finally:
        executor.remove_node(node)
        node.destroy_node()
        executor.shutdown()


def test_relative_topic_names_follow_the_namespace():
    for spec in TOPICS.values():
        if spec.key in ('diagnostics', 'clock'):
            assert spec.name.startswith('/')
        else:
            assert not spec.name.startswith('/'), spec.name


# ----------------------------------------------------------------------------- malformed input


@pytest.mark.parametrize('bad', [np.nan, np.inf, -np.inf])
def test_nan_and_inf_are_rejected_in_every_array_codec(bad):
    x = RNG.normal(size=(4, 3, 3))
    x[1, 2, 0] = bad
    with pytest.raises(CodecError, match=r'RoadPatch\.x: contains NaN or Inf'):
        _patch(x=x)
    with pytest.raises(CodecError, match=r'OdometryState\.linear_velocity: contains NaN'):
        OdometryState(1, (0, 0, 0), (0, 0, 0, 1), (bad, 0, 0), (0, 0, 0))
    with pytest.raises(CodecError, match=r'ImuSample\.linear_acceleration'):
        ImuSample(1, (0, 0, 0), (0, bad, 9.8))
    with pytest.raises(CodecError, match=r'BrakeCorrection\.f1_target: must be finite'):
        BrakeCorrection(1, 0.0, bad, 0.0)
    with pytest.raises(CodecError, match=r'WheelBrakeCommand\.torque'):
        WheelBrakeCommand(1, (0, 0, bad, 0))


def test_nan_inside_a_received_message_is_rejected():
    msg = EXAMPLES['odom'].to_msg()
    msg.twist.twist.angular.z = float('nan')
    with pytest.raises(CodecError, match='angular_velocity'):
        OdometryState.from_msg(msg)
    msg = EXAMPLES['road_patch'].to_msg()
    raw = bytearray(msg.data)
    raw[8 * 2 : 8 * 3] = np.array([np.nan]).tobytes()  # z of the first point
    msg.data = bytes(raw)
    with pytest.raises(CodecError, match='RoadPatch.x'):
        RoadPatch.from_msg(msg)


def test_wrong_array_sizes_are_rejected():
    with pytest.raises(CodecError, match=r'RoadPatch\.xs: expected shape \(4, 3, 3\), got \(4, 2, 3\)'):
        _patch(xs=np.zeros((4, 2, 3)))
    with pytest.raises(CodecError, match=r'WheelBrakeCommand\.torque: expected shape \(4,\)'):
        WheelBrakeCommand(1, (1.0, 2.0, 3.0))
    msg = EXAMPLES['wheel_brake_command'].to_msg()
    msg.effort = [1.0, 2.0, 3.0]
    with pytest.raises(CodecError, match=r'WheelBrakeCommand\.effort: expected 4 values, got 3'):
        WheelBrakeCommand.from_msg(msg)
    msg = EXAMPLES['speed_profile'].to_msg()
    msg.data = list(msg.data)[:-1]
    with pytest.raises(CodecError, match=r'SpeedProfile\.data'):
        SpeedProfile.from_msg(msg)
    with pytest.raises(CodecError, match=r'RoadPatch: grid must be at least 2 x 2'):
        _patch(ns=1)


def test_wrong_joint_names_are_rejected():
    msg = EXAMPLES['wheel_brake_command'].to_msg()
    msg.name = ['fr', 'fl', 'rl', 'rr']
    with pytest.raises(CodecError, match=r"WheelBrakeCommand\.name: expected \['fl', 'fr', 'rl', 'rr'\]"):
        WheelBrakeCommand.from_msg(msg)


def test_wrong_pointcloud_layout_is_rejected():
    good = EXAMPLES['road_patch'].to_msg()

    msg = EXAMPLES['road_patch'].to_msg()
    msg.fields = list(msg.fields)[:-1]
    with pytest.raises(CodecError, match='wrong PointCloud2 field layout: fields'):
        RoadPatch.from_msg(msg)

    msg = EXAMPLES['road_patch'].to_msg()
    msg.fields[3].datatype = 7  # FLOAT32
    with pytest.raises(CodecError, match="field 'coord_s' has datatype 7"):
        RoadPatch.from_msg(msg)

    msg = EXAMPLES['road_patch'].to_msg()
    msg.data = bytes(msg.data)[:-8]
    with pytest.raises(CodecError, match=r'RoadPatch\.data: \d+ bytes, expected'):
        RoadPatch.from_msg(msg)

    msg = EXAMPLES['road_patch'].to_msg()
    msg.height, msg.width = good.height * good.width, 1
    msg.row_step = msg.point_step
    with pytest.raises(CodecError, match='organized grid of at least 2 x 2'):
        RoadPatch.from_msg(msg)

    msg = EXAMPLES['road_patch'].to_msg()
    msg.is_bigendian = True
    with pytest.raises(CodecError, match='big-endian'):
        RoadPatch.from_msg(msg)

    # Swap two rows' s coordinates: no longer a rectilinear grid.
    grid = np.frombuffer(bytes(good.data), dtype='<f8').reshape(good.height, good.width, len(ROAD_PATCH_FIELDS)).copy()
    grid[0, 1, 3] += 0.5
    msg = EXAMPLES['road_patch'].to_msg()
    msg.data = grid.tobytes()
    with pytest.raises(CodecError, match='rectilinear'):
        RoadPatch.from_msg(msg)


def test_unknown_schema_version_is_rejected():
    with pytest.raises(CodecError, match='unknown schema version 3'):
        _patch(schema_version=3)
    good = EXAMPLES['road_patch'].to_msg()
    grid = np.frombuffer(bytes(good.data), dtype='<f8').reshape(good.height, good.width, -1).copy()
    grid[..., -1] = 7.0
    good.data = grid.tobytes()
    with pytest.raises(CodecError, match='unknown schema version 7'):
        RoadPatch.from_msg(good)


def test_empty_frame_id_is_rejected():
    for key in ('road_patch', 'odom', 'imu', 'brake_pedal', 'brake_correction', 'wheel_brake_command'):
        msg = EXAMPLES[key].to_msg()
        msg.header.frame_id = ''
        with pytest.raises(CodecError, match='frame_id: frame id must be a non-empty string'):
            type(EXAMPLES[key]).from_msg(msg)
    msg = EXAMPLES['odom'].to_msg()
    msg.child_frame_id = ''
    with pytest.raises(CodecError, match='child_frame_id'):
        OdometryState.from_msg(msg)


def test_physical_ranges_are_enforced():
    with pytest.raises(CodecError, match=r'BrakePedal\.force: must be in'):
        BrakePedal(1, force=+10.0)  # a pedal never pushes the car forward
    with pytest.raises(CodecError, match=r'BrakePedal\.travel'):
        BrakePedal(1, force=0.0, travel=1.5)
    with pytest.raises(CodecError, match='torques must be >= 0'):
        WheelBrakeCommand(1, (1.0, -1.0, 0.0, 0.0))
    with pytest.raises(CodecError, match='unit length'):
        OdometryState(1, (0, 0, 0), (0, 0, 0, 2.0), (0, 0, 0), (0, 0, 0))
    with pytest.raises(CodecError, match='stamp_ns'):
        ClockTime(-1)
    with pytest.raises(CodecError, match=r'DiagnosticEntry\.level'):
        DiagnosticEntry('x', 9, 'bad level')


def test_imu_without_orientation_uses_the_documented_covariance_flag():
    msg = EXAMPLES['imu'].to_msg()
    assert msg.orientation_covariance[0] == -1.0
    assert ImuSample.from_msg(msg).orientation is None


def test_simulator_ground_truth_codecs_reject_malformed_input():
    with pytest.raises(CodecError, match=r'TireForces\.fz: normal loads must be >= 0'):
        TireForces(1, (0, 0, 0, 0), (0, 0, 0, 0), (1.0, 1.0, -1.0, 1.0))
    with pytest.raises(CodecError, match=r'TireForces\.fy: expected shape \(4,\)'):
        TireForces(1, (0, 0, 0, 0), (0, 0, 0), (0, 0, 0, 0))
    msg = EXAMPLES['sim_tire_forces'].to_msg()
    msg.effort = msg.effort[:-1]
    with pytest.raises(CodecError, match=r'TireForces\.effort: expected 12 values'):
        TireForces.from_msg(msg)
    msg = EXAMPLES['sim_state'].to_msg()
    msg.position[2] = float('nan')
    with pytest.raises(CodecError, match=r'VehicleGroundTruth\.theta_s: must be finite'):
        VehicleGroundTruth.from_msg(msg)
    with pytest.raises(CodecError, match=r'LossOfControlEntry\.kind'):
        LossOfControlEntry(0, 'crash', 1.0)
    msg = EXAMPLES['sim_events'].to_msg()
    msg.status[0].name = 'safety_node: solver'
    with pytest.raises(CodecError, match=r'LossOfControlReport\.status\.name'):
        LossOfControlReport.from_msg(msg)
    msg = EXAMPLES['sim_events'].to_msg()
    msg.status[1].values[0].value = 'soon'
    with pytest.raises(CodecError, match=r'LossOfControlReport\.status\.values'):
        LossOfControlReport.from_msg(msg)


def test_nan_in_the_imu_orientation_covariance_is_rejected():
    msg = EXAMPLES['imu'].to_msg()
    cov = list(msg.orientation_covariance)
    cov[4] = float('nan')
    msg.orientation_covariance = cov
    with pytest.raises(CodecError, match=r'ImuSample\.orientation_covariance: contains NaN'):
        ImuSample.from_msg(msg)


class _NoData:
    """A PointCloud2 stand-in whose ``data`` must not be touched (the size check comes first)."""

    def __init__(self, msg, height, width):
        self.fields, self.is_bigendian, self.header = msg.fields, msg.is_bigendian, msg.header
        self.height, self.width = height, width
        self.point_step = msg.point_step
        self.row_step = msg.point_step * width

    @property
    def data(self):
        raise AssertionError('the codec converted the data of a grid beyond the contract limit')


def test_a_grid_beyond_the_contract_limit_is_refused_before_its_data_is_read():
    from nonplanar_msgs_py import ROAD_PATCH_MAX_POINTS

    msg = EXAMPLES['road_patch'].to_msg()
    with pytest.raises(CodecError, match=f'beyond the contract limit of {ROAD_PATCH_MAX_POINTS}'):
        RoadPatch.from_msg(_NoData(msg, 1000, ROAD_PATCH_MAX_POINTS // 1000 + 1))
    # the same limit in the constructor (what a producer builds)
    good = EXAMPLES['road_patch']
    ns = ROAD_PATCH_MAX_POINTS // good.y.size + 1
    s = np.arange(ns, dtype=float)
    big = {k: np.zeros((ns, good.y.size, 3)) for k in ROAD_PATCH_ARRAYS}
    with pytest.raises(CodecError, match='beyond the contract limit'):
        RoadPatch(stamp_ns=1, s=s, y=good.y, **big)


@pytest.mark.parametrize(
    ('s', 'match'),
    [((0.0, 1e15), 'coordinates up to 1e\\+15'), ((-1.7e308, 1.7e308), 'coordinates'), ((0.0, 2e5), 'spans 2e\\+05')],
)
def test_patch_coordinates_and_span_are_bounded(s, match):
    good = EXAMPLES['road_patch']
    y = good.y
    arrays = {k: np.zeros((2, y.size, 3)) for k in ROAD_PATCH_ARRAYS}
    with pytest.raises(CodecError, match=match):
        RoadPatch(stamp_ns=1, s=np.array(s), y=y, **arrays)


def test_stamps_beyond_a_builtin_interfaces_time_are_rejected():
    """A stamp the codec accepted would be echoed by the nodes into outputs whose int32 seconds then wrap."""
    from nonplanar_msgs_py.codecs import MAX_STAMP_NS

    msg = OdometryState(1, (0, 0, 0), (0, 0, 0, 1), (0, 0, 0), (0, 0, 0)).to_msg()
    msg.header.stamp.sec, msg.header.stamp.nanosec = 2**31 - 1, 2**32 - 1
    with pytest.raises(CodecError, match=r'nanosec: must be in \[0, 1e9\)'):
        OdometryState.from_msg(msg)
    msg.header.stamp.nanosec = 999_999_999
    assert OdometryState.from_msg(msg).stamp_ns == MAX_STAMP_NS  # the last representable instant is valid
    with pytest.raises(CodecError, match='builtin_interfaces/Time'):
        BrakePedal(MAX_STAMP_NS + 1, force=0.0)


def test_stated_adherence_round_trips_with_unknown_nodes():
    mu = np.full((4, 3), np.nan)
    mu[1:3, :] = [[0.4, 0.4, 0.9], [0.05, 3.0, 0.01]]
    patch = _patch(mu=mu)
    back = RoadPatch.from_msg(patch.to_msg())
    assert back == patch and back.schema_version == 2
    np.testing.assert_array_equal(back.mu, mu)  # NaN where not stated, the values bit for bit
    fields = [f.name for f in patch.to_msg().fields]
    assert fields[-2:] == ['mu', 'schema_version']  # a scalar field Foxglove can colour by
    assert np.isnan(_patch().mu).all()  # nothing stated by default


def test_version_1_patches_are_read_as_stating_no_adherence():
    """A patch recorded before version 2: its layout has no mu field."""
    v1 = _patch(schema_version=1)
    msg = v1.to_msg()
    assert [f.name for f in msg.fields] == list(ROAD_PATCH_LAYOUTS[1])
    back = RoadPatch.from_msg(msg)
    assert back.schema_version == 1 and np.isnan(back.mu).all() and back == v1
    assert bytes(back.to_msg().data) == bytes(msg.data)  # re-encoded as recorded
    with pytest.raises(CodecError, match='schema version 1 cannot carry an adherence'):
        _patch(schema_version=1, mu=np.full((4, 3), 0.5))


def test_bad_adherence_and_mismatched_version_are_rejected():
    for bad in (0.0, -0.5, 3.5, np.inf):
        mu = np.full((4, 3), np.nan)
        mu[2, 1] = bad
        with pytest.raises(CodecError, match=r'RoadPatch\.mu: adherence'):
            _patch(mu=mu)
    with pytest.raises(CodecError, match=r'RoadPatch\.mu: expected shape \(4, 3\)'):
        _patch(mu=np.zeros((3, 4)))
    msg = _patch().to_msg()
    grid = np.frombuffer(bytes(msg.data), dtype='<f8').reshape(msg.height, msg.width, -1).copy()
    grid[..., -1] = 1.0  # says version 1 in the version 2 layout
    msg.data = grid.tobytes()
    with pytest.raises(CodecError, match='schema_version: 1 in the field layout of version 2'):
        RoadPatch.from_msg(msg)


def test_friction_estimate_ranges_and_flag():
    e = FrictionEstimate(1, mu=0.5, confidence=1.0, distance=0.0, mu_lower_bound=0.5, drop=True)
    assert FrictionEstimate.from_msg(e.to_msg()) == e and e.to_msg().position[4] == 1.0
    for kw, field in (
        ({'mu': 0.0}, 'mu'),
        ({'mu': 3.5}, 'mu'),
        ({'confidence': 1.5}, 'confidence'),
        ({'distance': -1.0}, 'distance'),
        ({'mu_lower_bound': 0.6}, 'mu_lower_bound'),  # above the estimate itself
        ({'confidence': float('nan')}, 'confidence'),
    ):
        args = {'mu': 0.5, 'confidence': 0.5, 'distance': 10.0, 'mu_lower_bound': 0.2, **kw}
        with pytest.raises(CodecError, match=rf'FrictionEstimate\.{field}'):
            FrictionEstimate(1, **args)
    msg = e.to_msg()
    msg.position = [0.5, 1.0, 0.0, 0.5, 0.5]
    with pytest.raises(CodecError, match=r'FrictionEstimate\.drop: expected 0 or 1'):
        FrictionEstimate.from_msg(msg)
