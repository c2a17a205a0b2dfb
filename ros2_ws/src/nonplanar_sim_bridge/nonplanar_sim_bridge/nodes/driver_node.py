"""driver_node: the human driver model (PI lane keeping and a brake pedal profile) as a ROS node.

Subscribes ``odom``; localizes the CoM on the road (``road`` + ``road_params``, the road library's
:class:`Localizer`) to get the lateral offset y and heading error theta_s, and answers every odometry
message with one ``driver/steering`` and one ``driver/brake_pedal`` stamped with the odometry stamp
(which is what the simulator's lockstep mode waits for). Steering and pedal come from
:class:`nonplanar_sim_bridge.driver.Driver`; the pedal profile time is measured from the first
odometry received (the simulator's t = 0), and restarts if time goes backwards.

Pedal travel (the BrakePedal codec's [0, 1]) is -B / (m g), clipped: full travel = a 1 g demand.
There is no drive output (``speed_hold`` of the core is not used). Invalid odometry is ignored with a
WARN diagnostic (no answer: the simulator's lockstep timeout covers it); odometry off the road holds
the previous steering and keeps the pedal profile, with an ERROR diagnostic.
Runs on sim time (``use_sim_time: true`` in config/driver_node.yaml).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from rclpy.exceptions import InvalidParameterValueException
from rclpy.node import Node
from scipy.spatial.transform import Rotation

from nonplanar_msgs_py import BrakePedal, CodecError, DiagnosticEntry, OdometryState, SteeringCommand
from nonplanar_safety.nodes.diagnostics import diagnostics_publisher, publish_diagnostics
from nonplanar_safety.nodes.endpoints import LeanEventsMixin, contract_publisher, contract_subscription
from nonplanar_safety.nodes.guard import GuardedCallbacksMixin, fault_entry
from nonplanar_safety.nodes.parameters import HARDWARE_ID_PARAM, ParameterSet, ParamSpec
from nonplanar_safety.nodes.runtime import run_node
from nonplanar_safety.road import Localizer, OffRoadError, Road, RoadError
from nonplanar_safety.road.surface import GRAVITY
from nonplanar_safety.vehicle import VehicleParams

from ..driver import BRAKE_PROFILES, Driver, DriverParams, lane_preview
from ..scenario import cached_config, cached_road

_NS = 1_000_000_000
#: Localizer accuracy for the driver [m]. A lane-keeping driver needs its offset to well under a millimetre;
#: 1e-6 stops Newton after one full step from the constant-velocity prediction (remaining error O(step^2),
#: within 4e-10 m / rad of the 1e-10 default along the uturn drive): two road evaluations per odometry
#: message instead of three, about a quarter of the localization cost in the lockstep loop.
LOCALIZER_TOL = 1e-6
_D = DriverParams()
_DESCRIPTIONS = {
    'k_y': 'Steering gain on the lateral offset [rad/m]',
    'k_i': 'Steering gain on the integral of the lateral offset [rad/(m s)]',
    'k_theta': 'Steering gain on the heading error [rad/rad]',
    'preview_time': 'Curvature feedforward preview [s]',
    'integral_limit': 'Anti-windup bound on the offset integral [m s]',
    'steer_max': 'Steering command limit [rad]',
    'brake_profile': 'Pedal profile: none | impulsive (step at brake_delay) | constant',
    'brake_force': 'Pedal brake force demand B [N], <= 0 (negative = braking)',
    'brake_decel': 'Pedal deceleration demand [m/s^2]; > 0 overrides brake_force with -mass * brake_decel',
    'brake_delay': 'Impulsive profile: delay after the first odometry [s]',
    'brake_duration': 'Impulsive profile: release after this long [s]; 0 = held',
}
_RANGES = {
    'k_y': (0.0, 10.0),
    'k_i': (0.0, 10.0),
    'k_theta': (0.0, 20.0),
    'preview_time': (0.0, 5.0),
    'integral_limit': (0.0, 100.0),
    'steer_max': (0.01, 1.0),
    'brake_force': (-1e6, 0.0),
    'brake_decel': (0.0, 30.0),
    'brake_delay': (0.0, 86_400.0),  # a day of sim time
    'brake_duration': (0.0, 86_400.0),
}

PARAMS = (
    ParamSpec('road', 'uturn', 'Built-in road name or road YAML path (the same road as the simulator)', read_only=True),
    ParamSpec('road_params', '', "Road parameter overrides 'key=value' separated by spaces", read_only=True),
    ParamSpec(
        'sim_config',
        '',
        "Simulator YAML whose vehicle section gives mass and wheelbase; '' = package's",
        read_only=True,
    ),
    *(
        ParamSpec(name, getattr(_D, name), _DESCRIPTIONS[name], *_RANGES[name])
        for name in ('k_y', 'k_i', 'k_theta', 'preview_time', 'integral_limit', 'steer_max')
    ),
    ParamSpec('brake_profile', _D.brake_profile, _DESCRIPTIONS['brake_profile'], choices=BRAKE_PROFILES),
    *(
        ParamSpec(name, getattr(_D, name), _DESCRIPTIONS[name], *_RANGES[name])
        for name in ('brake_force', 'brake_decel', 'brake_delay', 'brake_duration')
    ),
    ParamSpec('diagnostics_period', 1.0, 'Diagnostics period [s, odometry time]', 0.01, 60.0),
    HARDWARE_ID_PARAM,
)
_DRIVER_FIELDS = tuple(f.name for f in dataclasses.fields(DriverParams) if f.name in _DESCRIPTIONS)


@dataclass(frozen=True)
class DriverNodeConfig:
    road: Road
    vehicle: VehicleParams
    driver: DriverParams
    diagnostics_period: float


def build_config(v: dict) -> DriverNodeConfig:
    """DriverNodeConfig from parameter values (ValueError naming the field when invalid)."""
    return DriverNodeConfig(
        road=cached_road(v['road'], v['road_params']),
        vehicle=cached_config(v['sim_config'])[0],
        driver=DriverParams(**{name: v[name] for name in _DRIVER_FIELDS}),
        diagnostics_period=float(v['diagnostics_period']),
    )


class DriverNode(GuardedCallbacksMixin, LeanEventsMixin, Node):
    """See the module docstring. ``commands`` counts the answers sent."""

    def __init__(self, **kwargs):
        super().__init__('driver_node', **kwargs)
        try:
            self.params = ParameterSet(self, PARAMS, build_config, on_change=self._configure)
        except InvalidParameterValueException as exc:  # out of a descriptor's range at start-up
            raise ValueError(str(exc)) from None
        self._diag_pub = diagnostics_publisher(self)
        self._pubs = {key: contract_publisher(self, key) for key in ('steering', 'brake_pedal')}
        contract_subscription(self, 'odom', self._on_odom)
        self.commands = 0
        self.rejected = 0
        self._configure(self.params.config)
        cfg = self.cfg
        self.get_logger().info(
            f'road {cfg.road.name!r}, brake profile {cfg.driver.brake_profile!r}, gains k_y {cfg.driver.k_y:g}, '
            f'k_theta {cfg.driver.k_theta:g}'
        )

    def _configure(self, cfg: DriverNodeConfig) -> None:
        """(Re)start the driver with a new configuration (the offset integral and profile clock restart)."""
        self.cfg = cfg
        self.driver = Driver(cfg.driver, cfg.vehicle)
        self._localizer = Localizer(cfg.road, half_width=cfg.road.half_width, tol=LOCALIZER_TOL)
        self._t0_ns: int | None = None
        self._last_ns: int | None = None
        self._last_diag_ns: int | None = None
        self._steer = 0.0
        self._problem = ''

    def _on_odom(self, msg) -> None:
        try:
            odom = OdometryState.from_msg(msg)
        except CodecError as exc:
            self.rejected += 1
            self._problem = f'invalid odometry ignored: {exc}'
            self._diagnostics(None, force=True)
            return
        t_ns = odom.stamp_ns
        if self._last_ns is not None and t_ns < self._last_ns:
            self.get_logger().warn('odometry time went backwards: driver restarted')
            self._configure(self.cfg)
        if self._t0_ns is None:
            self._t0_ns = t_ns
        dt = 0.0 if self._last_ns is None else (t_ns - self._last_ns) * 1e-9
        self._last_ns = t_ns
        t = (t_ns - self._t0_ns) * 1e-9
        road, p = self.cfg.road, self.cfg.driver
        problem_before = self._problem
        speed = math.hypot(float(odom.linear_velocity[0]), float(odom.linear_velocity[1]))
        try:
            pose = self._localizer.update(odom.position, Rotation.from_quat(odom.orientation).as_matrix())
        except (OffRoadError, RoadError) as exc:
            self._localizer.reset()
            self._problem = f'off the road ({exc}): steering held'
            brake = self.driver.brake_force(t)
        else:
            view = lane_preview(road, pose.s, speed, p.preview_time)
            cmd = self.driver.update(t, dt, pose.y, pose.theta_s, speed, view.curvature, y_ref=view.y_ref)
            self._steer, brake = cmd.steer, cmd.brake_force
            self._problem = ''
        travel = min(1.0, -brake / (self.cfg.vehicle.mass * GRAVITY))
        changed = problem_before != self._problem
        self._pubs['brake_pedal'].publish(BrakePedal(t_ns, force=brake, travel=travel).to_msg())
        self._pubs['steering'].publish(SteeringCommand(t_ns, self._steer).to_msg())
        self.commands += 1
        self._diagnostics(t_ns, force=changed)

    def _diagnostics(self, t_ns: int | None, force: bool = False) -> None:
        stamp = t_ns if t_ns is not None else max(self.get_clock().now().nanoseconds, 0)
        period = round(self.cfg.diagnostics_period * _NS)
        if not force and self._last_diag_ns is not None and stamp - self._last_diag_ns < period:
            return
        self._last_diag_ns = stamp
        level = DiagnosticEntry.WARN if self._problem.startswith('invalid') else DiagnosticEntry.OK
        if self._problem.startswith('off the road'):
            level = DiagnosticEntry.ERROR
        entry = DiagnosticEntry(
            'driver',
            level,
            self._problem or 'following the lane',
            values=(
                ('commands', str(self.commands)),
                ('odometry_rejected', str(self.rejected)),
                ('brake_profile', self.cfg.driver.brake_profile),
                ('steer_rad', f'{self._steer:.4f}'),
            ),
        )
        publish_diagnostics(self, self._diag_pub, stamp, [entry])

    def on_callback_fault(self, where: str, exc: Exception) -> None:
        """A callback raised (contained by :mod:`nonplanar_safety.nodes.guard`): an ERROR diagnostic."""
        entry = fault_entry('fault', where, exc, 'commands unchanged until the next odometry')
        publish_diagnostics(self, self._diag_pub, self.get_clock().now().nanoseconds, [entry])


def main(args=None) -> int:
    return run_node(DriverNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
