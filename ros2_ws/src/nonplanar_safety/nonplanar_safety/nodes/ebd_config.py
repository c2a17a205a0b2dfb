"""ebd_node's parameters (:data:`NODE_PARAMS`, :func:`ebd_param_specs`) and their conversion to :class:`EbdNodeConfig`.

Apart from the node (:mod:`.ebd_node`) so that what builds the node's EBD from parameter values (the replay check)
imports this and not the node module.
"""

from __future__ import annotations

from dataclasses import dataclass

from nonplanar_msgs_py.contract import BODY_FRAME

from ..ebd import check_wheel_inertia
from ..ebd_params import EbdParams
from ..road.surface import GRAVITY
from ..tracking import TrackingParams
from .parameters import (
    HARDWARE_ID_PARAM,
    ODOM_TIMEOUT_PARAM,
    PEDAL_TIMEOUT_PARAM,
    ParamSpec,
    check_delays,
    vehicle_from_values,
)

__all__ = [
    'MAX_YAW_MOMENT',
    'NODE_PARAMS',
    'WATCHDOG_CHECKS_PER_TIMEOUT',
    'WATCHDOG_MIN_PERIOD',
    'EbdNodeConfig',
    'build_config',
    'ebd_param_specs',
]

#: Bound of yaw_moment_target's declared range [N m] (the heaviest vehicle, mu = 3, all the friction on one side
#: 1.5 m from the centre); the vehicle's own bound, mu m g max(half track), is checked with the other parameters.
MAX_YAW_MOMENT = 2.5e6
#: The static-load watchdog checks the IMU's age this many times per ``imu_timeout``: a stale IMU is caught within
#: imu_timeout (1 + 1 / WATCHDOG_CHECKS_PER_TIMEOUT), and its static-load commands follow at that period (20 Hz at
#: the default 0.2 s), so that an old command is never held longer.
WATCHDOG_CHECKS_PER_TIMEOUT = 4
#: [s] shortest watchdog period (the period of a 400 Hz IMU, the fastest a vehicle IMU publishes at): a tiny
#: imu_timeout does not make the timer spin
WATCHDOG_MIN_PERIOD = 0.0025

NODE_PARAMS = (
    ParamSpec(
        'yaw_moment_target',
        0.0,
        'Target yaw moment from the brakes [N m] (0: straight-line balance); |M| <= mu m g max(half_track_front, '
        'half_track_rear), the largest the brakes can make',
        lo=-MAX_YAW_MOMENT,
        hi=MAX_YAW_MOMENT,
    ),
    ParamSpec(
        'correction_timeout',
        0.2,
        'Safety correction older than this is stale [s]; 0.2: 4 periods of the 20 Hz planner',
        lo=0.001,
        hi=60.0,
    ),
    PEDAL_TIMEOUT_PARAM,
    ParamSpec(
        'pedal_delay', 0.0, 'Use the latest pedal stamped at least this long before the IMU sample [s]', lo=0.0, hi=1.0
    ),
    ParamSpec(
        'correction_delay',
        0.0,
        'Use the latest safety correction stamped at least this long before the IMU sample [s]',
        lo=0.0,
        hi=1.0,
    ),
    ODOM_TIMEOUT_PARAM,
    ParamSpec(
        'imu_timeout',
        0.2,
        'IMU older than this triggers the static-load watchdog [s], which checks every imu_timeout / '
        f'{WATCHDOG_CHECKS_PER_TIMEOUT} (not more often than every {WATCHDOG_MIN_PERIOD * 1e3:g} ms); 0.2: 20-80 '
        'periods of a 100-400 Hz IMU, above the 50-90 ms gaps of a Python publisher',
        lo=0.001,
        hi=60.0,
    ),
    ParamSpec(
        'base_frame',
        BODY_FRAME,
        'Body frame of the IMU and of the odometry twist (child_frame_id): other frames are rejected (no transform)',
        read_only=True,
    ),
    ParamSpec(
        'imu_max_accel',
        100.0,
        'IMU specific force above this norm is implausible: sample rejected [m/s^2]; at most 1000 (100 g, beyond '
        'any vehicle motion)',
        lo=1.0,
        hi=1000.0,
    ),
    ParamSpec(
        'imu_max_rate',
        10.0,
        'IMU angular rate above this norm is implausible: sample rejected [rad/s]; at most 100 (beyond any vehicle '
        'motion)',
        lo=0.1,
        hi=100.0,
    ),
    HARDWARE_ID_PARAM,
)


def _tracking_specs() -> tuple[ParamSpec, ...]:
    """One ParamSpec ``tracking.<field>`` per TrackingParams field, with its range and reason from the dataclass."""
    defaults, docs = TrackingParams(), TrackingParams.descriptions()
    limits, reasons = TrackingParams.limits(), TrackingParams.range_reasons()
    specs = []
    for name in TrackingParams.field_names():
        lo, hi = limits.get(name, (None, None))
        doc = docs[name]
        if name in limits:
            doc += f'; range {lo:g}..{hi:g}' + (f': {reasons[name]}' if reasons[name] else '')
        specs.append(ParamSpec(f'tracking.{name}', getattr(defaults, name), doc, lo, hi))
    return tuple(specs)


NODE_PARAMS += _tracking_specs()


def ebd_param_specs() -> tuple[ParamSpec, ...]:
    """One ParamSpec per EbdParams field: its description, and its range (``EbdParams.limits()``, of every
    element of a list) with the reason where the dataclass gives one."""
    defaults, docs = EbdParams(), EbdParams.descriptions()
    limits, reasons = EbdParams.limits(), EbdParams.range_reasons()
    specs = []
    for name in EbdParams.field_names():
        value = getattr(defaults, name)
        if isinstance(value, tuple):
            value = [float(v) for v in value]
        lo, hi = limits.get(name, (None, None))
        doc = docs[name]
        if name in limits:
            doc += f'; range {lo:g}..{hi:g}' + (f': {reasons[name]}' if reasons[name] else '')
        specs.append(ParamSpec(f'ebd.{name}', value, doc, lo, hi))
    return tuple(specs)


@dataclass(frozen=True)
class EbdNodeConfig:
    vehicle: object
    ebd: EbdParams
    yaw_moment_target: float
    timeouts: dict
    imu_limits: tuple[float, float]
    base_frame: str
    delays_ns: dict
    tracking: TrackingParams


def build_config(v: dict) -> EbdNodeConfig:
    """EbdNodeConfig from parameter values; ValueError naming the parameter(s) when invalid or useless together."""
    ebd_values = {n: v[f'ebd.{n}'] for n in EbdParams.field_names()}
    ebd_values['torque_limits'] = tuple(ebd_values['torque_limits'])
    vehicle = vehicle_from_values(v)
    yaw_max = vehicle.mu * vehicle.mass * GRAVITY * max(vehicle.half_track_front, vehicle.half_track_rear)
    if not abs(v['yaw_moment_target']) <= yaw_max:
        raise ValueError(
            f'yaw_moment_target: |{v["yaw_moment_target"]:g}| N m is more than the brakes can make, mu m g '
            f'max(half track) = {yaw_max:.6g} N m'
        )
    check_delays(v, ('pedal', 'correction'))
    ebd = EbdParams.from_mapping(ebd_values)
    check_wheel_inertia(vehicle, ebd)
    return EbdNodeConfig(
        vehicle=vehicle,
        ebd=ebd,
        yaw_moment_target=v['yaw_moment_target'],
        timeouts={k: v[f'{k}_timeout'] for k in ('correction', 'pedal', 'odom', 'imu')},
        imu_limits=(v['imu_max_accel'], v['imu_max_rate']),
        base_frame=v['base_frame'],
        delays_ns={k: round(v[f'{k}_delay'] * 1e9) for k in ('correction', 'pedal')},
        tracking=TrackingParams.from_mapping({n: v[f'tracking.{n}'] for n in TrackingParams.field_names()}),
    )
