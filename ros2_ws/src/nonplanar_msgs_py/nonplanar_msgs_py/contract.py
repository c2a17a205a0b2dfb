"""The topic contract: names, types, QoS profiles, frames and units, in one place.

Every topic uses a standard common_interfaces type so that rosbag2, Foxglove, RViz and
``ros2 topic echo`` read it without this workspace. Topic names are relative (they follow
the node's namespace and remapping), except the ROS-wide ``/clock`` and ``/diagnostics``.
The codec for each topic is in :mod:`nonplanar_msgs_py.codecs`.
"""

from __future__ import annotations

from dataclasses import dataclass

from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState, PointCloud2
from std_msgs.msg import Float64MultiArray

__all__ = [
    'MAP_FRAME',
    'BODY_FRAME',
    'ROAD_PATCH_MAX_COORD',
    'ROAD_PATCH_MAX_POINTS',
    'ROAD_PATCH_MAX_SPAN',
    'ROAD_PATCH_MU_RANGE',
    'STREAM_QOS',
    'LATCHED_QOS',
    'CLOCK_QOS',
    'TopicSpec',
    'TOPICS',
    'topic',
]

#: World frame: ENU, z up, gravity (0, 0, -g).
MAP_FRAME = 'map'
#: Body frame at the centre of mass, ISO 8855 axes: x forward, y left, z up (road normal).
BODY_FRAME = 'base_link'

#: Largest RoadPatch grid (ns * ny points) any message of the contract may hold, ``road/patch`` and ``road/map``
#: alike: 200 000 points are 17.6 MB of PointCloud2 data (88 bytes a point). The codec refuses a larger grid before it
#: converts a byte (a consumer's work must not be set by what a message says). The default patch has 4 025 points.
ROAD_PATCH_MAX_POINTS = 200_000
#: Largest extent of a RoadPatch's s and y coordinates [m] (s_max - s_min, y_max - y_min): 100 km of road.
ROAD_PATCH_MAX_SPAN = 100_000.0
#: Largest |s| and |y| of a RoadPatch [m]: 10 000 km (a station counted from anywhere on Earth).
ROAD_PATCH_MAX_COORD = 1.0e7
#: Range of a RoadPatch's stated adherence ``mu`` [1] (NaN: not stated): polished ice to racing slicks, the range the
#: vehicle's ``mu`` parameter takes.
ROAD_PATCH_MU_RANGE = (0.01, 3.0)

#: Control and sensor streams. Reliable so that lockstep simulation and recording lose
#: nothing; a best-effort subscriber (RViz, ``qos_profile_sensor_data``) is still compatible.
STREAM_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

#: State published once and kept for late joiners (the whole road for visualization).
LATCHED_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)

#: /clock: reliable; the publisher keeps 10 samples so a lost one is repaired (rclpy's time source
#: subscribes with depth 1 and only the newest matters to it, but a recorder wants every one).
CLOCK_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)


@dataclass(frozen=True)
class TopicSpec:
    """One topic of the contract."""

    key: str
    name: str
    msg_type: type
    qos: QoSProfile
    frame: str
    units: str
    description: str


TOPICS: dict[str, TopicSpec] = {
    spec.key: spec
    for spec in (
        TopicSpec(
            'road_patch',
            'road/patch',
            PointCloud2,
            STREAM_QOS,
            MAP_FRAME,
            'm, 1, 1/m',
            'Organized grid over (s, y) ahead of the vehicle, y from the centre of the lane it follows (y = 0: the '
            'lane the planner follows): surface position x, y, z and the partials x_s, x_y, x_ss, x_sy, x_yy at '
            "each node, plus the (s, y) coordinates and the adherence mu the map states over the node's cell "
            '(NaN where it states none) (codec RoadPatch).',
        ),
        TopicSpec(
            'road_map',
            'road/map',
            PointCloud2,
            LATCHED_QOS,
            MAP_FRAME,
            'm, 1, 1/m',
            'The whole road in the RoadPatch layout, published once, transient-local (visualization); on a whole '
            'map (road_map_node follow_map) the route window around the vehicle, published when it changes.',
        ),
        TopicSpec(
            'odom',
            'odom',
            Odometry,
            STREAM_QOS,
            f'{MAP_FRAME} -> {BODY_FRAME}',
            'm, m/s, rad/s',
            'Pose of base_link in map; twist in base_link (ISO axes) (codec OdometryState).',
        ),
        TopicSpec(
            'imu',
            'imu',
            Imu,
            STREAM_QOS,
            BODY_FRAME,
            'm/s^2, rad/s',
            'linear_acceleration = proper acceleration (specific force, reads +g up at rest), '
            'angular_velocity = gyro, both in base_link (codec ImuSample).',
        ),
        TopicSpec(
            'brake_pedal',
            'driver/brake_pedal',
            JointState,
            STREAM_QOS,
            BODY_FRAME,
            '1, N',
            "Driver's brake pedal: name ['brake_pedal'], position = pedal travel [0, 1], "
            'effort = nominal longitudinal force B [N], <= 0 when braking (codec BrakePedal).',
        ),
        TopicSpec(
            'steering',
            'driver/steering',
            JointState,
            STREAM_QOS,
            BODY_FRAME,
            'rad',
            "Driver's road-wheel steering angle: name ['steering'], position [rad], left positive "
            '(codec SteeringCommand).',
        ),
        TopicSpec(
            'brake_correction',
            'safety/brake_correction',
            JointState,
            STREAM_QOS,
            BODY_FRAME,
            'N',
            "Safety node output: names ['f1_minus_b', 'f1_target', 'b_nominal'], effort [N]: the stage-0 "
            'correction F1 - B, the target longitudinal tire force F1 and the nominal B (codec BrakeCorrection).',
        ),
        TopicSpec(
            'friction_estimate',
            'friction/estimate',
            JointState,
            STREAM_QOS,
            BODY_FRAME,
            '1, 1, m, 1, 1',
            "Live adherence estimate: names ['mu', 'confidence', 'distance', 'mu_lower_bound', 'drop'], position: "
            'the estimated mu, its confidence in [0, 1], how far ahead of the vehicle it applies [m], the lower bound '
            'the tire utilisation proves and 1 when a sudden drop is detected (else 0); safety_node plans with the '
            "lower of the map's and this mu where it applies and is confident enough (codec FrictionEstimate).",
        ),
        TopicSpec(
            'speed_profile',
            'safety/speed_profile',
            Float64MultiArray,
            STREAM_QOS,
            '',
            'm, m, m/s, m/s^2, N',
            "Planned profile: layout dims ['field', 'stage'], rows l, s, v, v_dot, f1_minus_b (codec SpeedProfile).",
        ),
        TopicSpec(
            'wheel_brake_command',
            'ebd/brake_command',
            JointState,
            STREAM_QOS,
            BODY_FRAME,
            'N m',
            "Per-wheel brake torque: names ['fl', 'fr', 'rl', 'rr'], effort [N m] >= 0 (codec WheelBrakeCommand).",
        ),
        TopicSpec(
            'sim_wheels',
            'sim/wheels',
            JointState,
            STREAM_QOS,
            BODY_FRAME,
            '1, rad/s, N',
            "Simulator ground truth per wheel: names ['fl', 'fr', 'rl', 'rr'], position = longitudinal slip, "
            'velocity = wheel spin rate, effort = normal load (codec WheelGroundTruth).',
        ),
        TopicSpec(
            'sim_tire_forces',
            'sim/tire_forces',
            JointState,
            STREAM_QOS,
            BODY_FRAME,
            'N',
            "Simulator ground truth: tire force per wheel in base_link, names ['fx_fl', ..., 'fx_rr', 'fy_fl', ..., "
            "'fz_rr'], effort [N] (fz = normal load) (codec TireForces).",
        ),
        TopicSpec(
            'sim_state',
            'sim/state',
            JointState,
            STREAM_QOS,
            MAP_FRAME,
            'm, rad, m/s, rad/s',
            "Simulator ground truth on the road: names ['s', 'y', 'theta_s', 'sideslip', 'speed', 'yaw_rate', 'steer', "
            "'alpha_fl', ..., 'alpha_rr'], position = value (codec VehicleGroundTruth).",
        ),
        TopicSpec(
            'sim_events',
            'sim/events',
            DiagnosticArray,
            LATCHED_QOS,
            '',
            's, SI by kind',
            'Simulator loss-of-control events so far (lane_departure, sideslip, spin, wheel_lift), each with its sim '
            'time; re-published (latched) when one is added (codec LossOfControlReport).',
        ),
        TopicSpec(
            'diagnostics',
            '/diagnostics',
            DiagnosticArray,
            STREAM_QOS,
            '',
            '',
            'Per-node status (solver status, solve time, binding constraint, input ages) (codec DiagnosticReport).',
        ),
        TopicSpec('clock', '/clock', Clock, CLOCK_QOS, '', 's', 'Simulation time from the simulator.'),
    )
}


def topic(key: str) -> TopicSpec:
    """The :class:`TopicSpec` for ``key``; ``KeyError`` names the known keys."""
    try:
        return TOPICS[key]
    except KeyError:
        raise KeyError(f'unknown topic key {key!r}; known: {", ".join(TOPICS)}') from None
