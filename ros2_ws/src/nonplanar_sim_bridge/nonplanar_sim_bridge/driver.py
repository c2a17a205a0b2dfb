"""Driver model: PI lane-keeping steering with curvature feedforward, brake pedal profiles, speed hold.

Brake pedal convention: the driver outputs a brake-force demand ``B`` [N] along body x,
NEGATIVE for braking, the same sign convention as the safety planner's longitudinal tire
force F1 (``B`` is the nominal F1 it compares against). ``B = 0`` is coasting. The EBD
turns B into per-wheel torques; :func:`brake_torques_from_force` is a simple stand-in
(split by static load fraction) for running the simulator without the EBD.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from nonplanar_safety.road.surface import GRAVITY
from nonplanar_safety.schema import NON_NEGATIVE, POSITIVE, ParamSchema, field_meta
from nonplanar_safety.vehicle import VehicleParams, wheel_loads

from .params import SimParams, SimParamsError

__all__ = [
    'BRAKE_PROFILES',
    'DriverParams',
    'DriverCommand',
    'LanePreview',
    'lane_centre',
    'lane_preview',
    'Driver',
    'brake_torques_from_force',
    'drive_torques_from_force',
]

#: Brake pedal profiles: no braking; a step to ``brake_force`` at ``brake_delay`` (the paper's
#: delayed driver, impulsive application); ``brake_force`` from t = 0.
BRAKE_PROFILES = ('none', 'impulsive', 'constant')


@dataclass(frozen=True)
class DriverParams(ParamSchema, error=SimParamsError, owner='driver'):
    """Driver gains and pedal profile (SI), validated on construction.

    Steering (road-wheel angle): delta = L kappa(s + v t_preview) - k_y (y - y_ref)
    - k_i integral(y - y_ref) dt - k_theta theta_s, clipped to +-steer_max.
    ``brake_force`` [N] is negative for braking; alternatively ``brake_decel`` [m/s^2] (> 0)
    sets it to -m * brake_decel when non-zero.
    """

    k_y: float = 0.12  #: [rad/m]
    k_i: float = 0.02  #: [rad/(m s)]
    k_theta: float = 0.9  #: [rad/rad]
    preview_time: float = field(default=0.3, metadata=NON_NEGATIVE)  #: curvature feedforward preview [s]
    integral_limit: float = field(default=5.0, metadata=NON_NEGATIVE)  #: anti-windup bound on the integral [m s]
    steer_max: float = field(default=0.6, metadata=POSITIVE)  #: [rad]
    brake_profile: str = field(default='none', metadata=field_meta(choices=BRAKE_PROFILES))
    #: [N], <= 0
    brake_force: float = field(default=0.0, metadata=field_meta('', None, 0.0, 'negative = braking'))
    brake_decel: float = field(default=0.0, metadata=NON_NEGATIVE)  #: [m/s^2], >= 0; overrides brake_force when > 0
    brake_delay: float = field(default=0.0, metadata=NON_NEGATIVE)  #: [s] for the impulsive profile
    #: [s] impulsive profile releases after this long; 0: held to the end
    brake_duration: float = field(default=0.0, metadata=NON_NEGATIVE)
    speed_hold: bool = False  #: hold ``speed_target`` with a drive-torque P controller (no braking)
    speed_target: float = field(default=0.0, metadata=NON_NEGATIVE)  #: [m/s]
    speed_kp: float = field(default=2000.0, metadata=NON_NEGATIVE)  #: drive force per speed error [N/(m/s)]


@dataclass(frozen=True)
class DriverCommand:
    """steer: road-wheel angle [rad]; brake_force: B [N] (<= 0, braking); drive_force [N] (>= 0)."""

    steer: float
    brake_force: float
    drive_force: float


#: Smallest 1 - kappa y_c in :func:`lane_preview` (the importer refuses lanes past 0.95 of the way to their centre
#: of curvature, ``road_yaml``'s fold check; the clip only keeps a surface without that check finite).
_MIN_OFFSET_FACTOR = 0.05


@dataclass(frozen=True)
class LanePreview:
    """What the driver steers by: ``y_ref`` [m], the followed lane's centre at the car's station, and
    ``curvature`` [1/m], that lane centre's plan-view curvature at the preview station (left positive)."""

    y_ref: float
    curvature: float


def lane_centre(road, s: float) -> float:
    """y [m] of the followed lane's centre at station ``s``: ``road.lane_center_y`` where the road has it, else its
    ``lane_offset`` (0 for a surface with neither)."""
    centre = getattr(road, 'lane_center_y', None)
    if centre is not None:
        return float(centre(s))
    return float(getattr(road, 'lane_offset', 0.0))


def lane_preview(road, s: float, speed: float, preview_time: float) -> LanePreview:
    """The driver's view of ``road`` from station ``s`` [m] at ``speed`` [m/s]: :class:`LanePreview`.

    The preview station is s + speed * preview_time, clipped to ``road.s_max``. The lane centre at y_c beside a
    reference line of plan curvature kappa is its parallel curve, of curvature kappa / (1 - kappa y_c) (exact for a
    constant y_c; where y_c varies along s its slope adds a term of order y_c'' that the driver's lateral feedback
    takes up). On a lane centred on the reference line (every built-in road) this is the reference line's
    curvature. ``road`` needs ``curvature(s)``; its ``lane_center_y`` / ``lane_offset`` as :func:`lane_centre`.
    """
    s_preview = s + speed * preview_time
    s_max = getattr(road, 's_max', None)
    if s_max is not None:
        s_preview = min(s_preview, float(s_max))
    kappa = float(road.curvature(s_preview))
    factor = max(1.0 - kappa * lane_centre(road, s_preview), _MIN_OFFSET_FACTOR)
    return LanePreview(y_ref=lane_centre(road, s), curvature=kappa / factor)


class Driver:
    """Stateful driver model; call :meth:`update` once per control period.

    Args:
        params: gains and pedal profile. vehicle: for the wheelbase and mass.
    """

    def __init__(self, params: DriverParams, vehicle: VehicleParams):
        self.params = params
        self.vehicle = vehicle
        self._integral = 0.0
        force = -vehicle.mass * params.brake_decel if params.brake_decel > 0.0 else params.brake_force
        self._brake = force

    def brake_force(self, t: float) -> float:
        """Pedal brake-force demand B(t) [N] (<= 0)."""
        p = self.params
        if p.brake_profile == 'none':
            return 0.0
        if p.brake_profile == 'constant':
            return self._brake
        if t < p.brake_delay:
            return 0.0
        if p.brake_duration > 0.0 and t >= p.brake_delay + p.brake_duration:
            return 0.0
        return self._brake

    def update(
        self,
        t: float,
        dt: float,
        y: float,
        theta_s: float,
        speed: float,
        curvature_preview: float = 0.0,
        y_ref: float = 0.0,
    ) -> DriverCommand:
        """One driver step.

        Args:
            t, dt: time and period [s]. y: lateral offset [m]; theta_s: heading error [rad];
            speed [m/s]; curvature_preview: the followed lane's curvature [1/m] at s + speed * preview_time
            and y_ref: its centre's offset [m] at s (the caller evaluates both: :func:`lane_preview`).
        """
        for name, value in (
            ('t', t),
            ('dt', dt),
            ('y', y),
            ('theta_s', theta_s),
            ('speed', speed),
            ('curvature_preview', curvature_preview),
        ):
            if not math.isfinite(value):
                raise SimParamsError(f'driver input {name!r} must be finite, got {value!r}')
        p = self.params
        err = y - y_ref
        self._integral = min(max(self._integral + err * dt, -p.integral_limit), p.integral_limit)
        steer = self.vehicle.wheelbase * curvature_preview - p.k_y * err - p.k_i * self._integral - p.k_theta * theta_s
        steer = min(max(steer, -p.steer_max), p.steer_max)
        drive = 0.0
        if p.speed_hold:
            drive = max(0.0, p.speed_kp * (p.speed_target - speed))
        return DriverCommand(steer=steer, brake_force=self.brake_force(t), drive_force=drive)


def brake_torques_from_force(brake_force: float, vehicle: VehicleParams, sim: SimParams) -> list:
    """Per-wheel brake torques [N m] (fl, fr, rl, rr) for a total brake force ``brake_force`` [N]
    (<= 0 brakes; > 0 gives zero torque), split by the static load fraction of each wheel
    (``vehicle.wheel_loads`` at rest on flat ground). A stand-in for the EBD."""
    if not math.isfinite(brake_force):
        raise SimParamsError(f'brake_force must be finite, got {brake_force!r}')
    if brake_force >= 0.0:
        return [0.0] * 4
    static = wheel_loads(vehicle, vehicle.mass * GRAVITY, 0.0, 0.0)
    frac = static / static.sum()
    return [float(-brake_force * f * sim.wheel_radius) for f in frac]


def drive_torques_from_force(drive_force: float, sim: SimParams, rear_only: bool = True) -> list:
    """Per-wheel drive torques [N m] for a total drive force [N] (rear-wheel drive by default)."""
    if rear_only:
        return [0.0, 0.0, 0.5 * drive_force * sim.wheel_radius, 0.5 * drive_force * sim.wheel_radius]
    return [0.25 * drive_force * sim.wheel_radius] * 4
