"""Typed, validating codecs between plain Python data and the contract's ROS messages.

Each codec is a frozen dataclass with ``to_msg()`` and ``from_msg(msg)``. Construction
validates, so a codec value is always well formed; ``from_msg`` therefore rejects any
malformed message. Every failure raises :class:`CodecError` (a ``ValueError``) whose
message names the codec and the field: NaN/Inf, wrong array sizes, wrong PointCloud2
field layout, unknown schema version, empty frame_id, wrong joint names.

Stamps are integer nanoseconds (exact round trip through ``builtin_interfaces/Time``);
floats are float64 end to end, so ``from_msg(x.to_msg())`` equals ``x`` exactly.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState, PointCloud2, PointField
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from .contract import (
    BODY_FRAME,
    MAP_FRAME,
    ROAD_PATCH_MAX_COORD,
    ROAD_PATCH_MAX_POINTS,
    ROAD_PATCH_MAX_SPAN,
    ROAD_PATCH_MU_RANGE,
)

__all__ = [
    'CodecError',
    'RoadPatch',
    'ROAD_PATCH_SCHEMA_VERSION',
    'ROAD_PATCH_READ_VERSIONS',
    'ROAD_PATCH_ARRAYS',
    'ROAD_PATCH_FIELDS',
    'ROAD_PATCH_LAYOUTS',
    'OdometryState',
    'ImuSample',
    'BrakePedal',
    'SteeringCommand',
    'BrakeCorrection',
    'WheelBrakeCommand',
    'FrictionEstimate',
    'WheelGroundTruth',
    'TireForces',
    'TIRE_FORCE_NAMES',
    'VehicleGroundTruth',
    'VEHICLE_TRUTH_NAMES',
    'LossOfControlEntry',
    'LossOfControlReport',
    'LOSS_OF_CONTROL_KINDS',
    'SpeedProfile',
    'DiagnosticEntry',
    'DiagnosticReport',
    'ClockTime',
    'WHEEL_NAMES',
    'stamp_to_msg',
    'stamp_from_msg',
]

#: Wheel order of every per-wheel message (same as nonplanar_safety.vehicle.WHEEL_NAMES).
WHEEL_NAMES = ('fl', 'fr', 'rl', 'rr')
_NS_PER_S = 1_000_000_000


class CodecError(ValueError):
    """A message or value that violates the topic contract. The message names codec and field."""


# ----------------------------------------------------------------------------- helpers


def stamp_to_msg(stamp_ns: int) -> Time:
    """Integer nanoseconds -> builtin_interfaces/Time (exact)."""
    sec, nanosec = divmod(int(stamp_ns), _NS_PER_S)
    return Time(sec=sec, nanosec=nanosec)


def stamp_from_msg(stamp: Time) -> int:
    """builtin_interfaces/Time -> integer nanoseconds (exact); ``nanosec`` >= 1e9 is not a time (CodecError)."""
    if not 0 <= stamp.nanosec < _NS_PER_S:
        raise CodecError(f'header.stamp.nanosec: must be in [0, 1e9), got {stamp.nanosec}')
    return int(stamp.sec) * _NS_PER_S + int(stamp.nanosec)


#: Latest time a builtin_interfaces/Time holds (int32 seconds) [ns]: a later stamp would wrap when published.
MAX_STAMP_NS = (2**31 - 1) * _NS_PER_S + _NS_PER_S - 1


def _check_stamp(codec: str, stamp_ns) -> int:
    if isinstance(stamp_ns, bool) or not isinstance(stamp_ns, (int, np.integer)):
        raise CodecError(f'{codec}.stamp_ns: expected integer nanoseconds, got {stamp_ns!r}')
    if not 0 <= stamp_ns <= MAX_STAMP_NS:
        raise CodecError(
            f'{codec}.stamp_ns: must be in [0, {MAX_STAMP_NS}] (a builtin_interfaces/Time), got {stamp_ns}'
        )
    return int(stamp_ns)


def _check_frame(codec: str, name: str, frame_id) -> str:
    if not isinstance(frame_id, str) or not frame_id.strip():
        raise CodecError(f'{codec}.{name}: frame id must be a non-empty string, got {frame_id!r}')
    return frame_id


def _check_grid_size(codec: str, ns: int, ny: int) -> None:
    if ns * ny > ROAD_PATCH_MAX_POINTS:
        raise CodecError(
            f'{codec}: grid of {ns} x {ny} = {ns * ny} points, beyond the contract limit of {ROAD_PATCH_MAX_POINTS}'
        )


def _array(codec: str, name: str, value, shape: tuple) -> np.ndarray:
    """float64 copy of ``value`` with the given shape (None = any size on that axis), all finite."""
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise CodecError(f'{codec}.{name}: not a numeric array ({exc})') from None
    if arr.shape != shape and (
        arr.ndim != len(shape) or any(w is not None and g != w for g, w in zip(arr.shape, shape, strict=True))
    ):
        want = tuple('N' if w is None else w for w in shape)
        raise CodecError(f'{codec}.{name}: expected shape {want}, got {arr.shape}')
    if not np.isfinite(arr).all():  # the method: np.all's dispatch cost more than the check (100 Hz x fields)
        raise CodecError(f'{codec}.{name}: contains NaN or Inf')
    arr.setflags(write=False)
    return arr


def _scalar(codec: str, name: str, value, lo=-math.inf, hi=math.inf) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise CodecError(f'{codec}.{name}: expected a number, got {value!r}') from None
    if not math.isfinite(x):
        raise CodecError(f'{codec}.{name}: must be finite, got {x}')
    if not lo <= x <= hi:
        raise CodecError(f'{codec}.{name}: must be in [{lo}, {hi}], got {x}')
    return x


class _Codec:
    """Shared equality for codecs holding numpy arrays (exact, field by field)."""

    def __eq__(self, other):
        if type(other) is not type(self):
            return NotImplemented
        for f in dataclasses.fields(self):
            a, b = getattr(self, f.name), getattr(other, f.name)
            if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
                if a is None or b is None or not np.array_equal(a, b, equal_nan=True):
                    return False
            elif a != b:
                return False
        return True

    __hash__ = None


def _set(obj, **values):
    for k, v in values.items():
        object.__setattr__(obj, k, v)


# ----------------------------------------------------------------------------- road patch

#: The schema version this build writes: 2 adds the ``mu`` field (the adherence the map states at each node).
ROAD_PATCH_SCHEMA_VERSION = 2
#: The versions this build reads: version 1 (no ``mu``; recorded before adherence was carried) reads as "no
#: adherence stated".
ROAD_PATCH_READ_VERSIONS = (1, 2)
#: The surface arrays of a :class:`RoadPatch`, in order, each (ns, ny, 3) on the (s, y) grid: the position x [m], its
#: first partials xs, xy [1] and its second partials xss, xsy, xyy [1/m].
ROAD_PATCH_ARRAYS = ('x', 'xs', 'xy', 'xss', 'xsy', 'xyy')
#: The partials: in the PointCloud2 after the position (x, y, z) and the grid coordinates, three columns each.
_PARTIAL_ARRAYS = ROAD_PATCH_ARRAYS[1:]
_GEOMETRY_FIELDS = ('x', 'y', 'z', 'coord_s', 'coord_y') + tuple(f'{v}_{c}' for v in _PARTIAL_ARRAYS for c in 'xyz')
#: PointCloud2 field names of each readable schema version, in order, all FLOAT64 little-endian, count 1.
ROAD_PATCH_LAYOUTS = {
    1: _GEOMETRY_FIELDS + ('schema_version',),
    2: _GEOMETRY_FIELDS + ('mu', 'schema_version'),
}
#: PointCloud2 field names of the version this build writes.
ROAD_PATCH_FIELDS = ROAD_PATCH_LAYOUTS[ROAD_PATCH_SCHEMA_VERSION]
_MU_COLUMN = len(_GEOMETRY_FIELDS)


@dataclass(frozen=True, eq=False)
class RoadPatch(_Codec):
    """Road surface samples on a rectilinear (s, y) grid.

    Attributes:
        s: (ns,) strictly increasing [m]; y: (ny,) strictly increasing [m]; ns, ny >= 2.
        x: (ns, ny, 3) surface position in ``frame_id`` [m].
        xs, xy: (ns, ny, 3) first partials [1]; xss, xsy, xyy: (ns, ny, 3) second partials [1/m].
        mu: (ns, ny) the adherence the map states over each node's cell [1], NaN where it states none; each
            stated value within :data:`~nonplanar_msgs_py.contract.ROAD_PATCH_MU_RANGE`. None (the default): none
            stated anywhere.
        schema_version: the layout it is written in, one of :data:`ROAD_PATCH_READ_VERSIONS` (a version 1 patch
            states no adherence).
    The PointCloud2 is organized with height = ns (rows along s) and width = ny.
    """

    stamp_ns: int
    s: np.ndarray
    y: np.ndarray
    x: np.ndarray
    xs: np.ndarray
    xy: np.ndarray
    xss: np.ndarray
    xsy: np.ndarray
    xyy: np.ndarray
    mu: np.ndarray | None = None
    frame_id: str = MAP_FRAME
    schema_version: int = ROAD_PATCH_SCHEMA_VERSION

    def __post_init__(self):
        c = 'RoadPatch'
        _set(self, stamp_ns=_check_stamp(c, self.stamp_ns), frame_id=_check_frame(c, 'frame_id', self.frame_id))
        if self.schema_version not in ROAD_PATCH_READ_VERSIONS:
            raise CodecError(
                f'{c}.schema_version: unknown schema version {self.schema_version!r} '
                f'(this build reads {", ".join(map(str, ROAD_PATCH_READ_VERSIONS))})'
            )
        s = _array(c, 's', self.s, (None,))
        y = _array(c, 'y', self.y, (None,))
        if s.size < 2 or y.size < 2:
            raise CodecError(f'{c}: grid must be at least 2 x 2, got {s.size} x {y.size}')
        _check_grid_size(c, s.size, y.size)
        for name, axis in (('s', s), ('y', y)):
            if not (np.max(np.abs(axis)) <= ROAD_PATCH_MAX_COORD):  # first: then the differences cannot overflow
                raise CodecError(
                    f'{c}.{name}: coordinates up to {np.max(np.abs(axis)):.3g} m, beyond the contract limit '
                    f'+-{ROAD_PATCH_MAX_COORD:.3g} m'
                )
            if not np.all(np.diff(axis) > 0):
                raise CodecError(f'{c}.{name}: must be strictly increasing')
            if not (axis[-1] - axis[0] <= ROAD_PATCH_MAX_SPAN):
                raise CodecError(
                    f'{c}.{name}: spans {axis[-1] - axis[0]:.3g} m, beyond the contract limit '
                    f'{ROAD_PATCH_MAX_SPAN:.3g} m'
                )
        _set(self, s=s, y=y)
        for name in ROAD_PATCH_ARRAYS:
            _set(self, **{name: _array(c, name, getattr(self, name), (s.size, y.size, 3))})
        _set(self, mu=_adherence(c, self.mu, (s.size, y.size), self.schema_version))

    def to_msg(self) -> PointCloud2:
        ns, ny = self.s.size, self.y.size
        S, Y = np.meshgrid(self.s, self.y, indexing='ij')
        cols = [self.x[..., 0], self.x[..., 1], self.x[..., 2], S, Y]
        for v in _PARTIAL_ARRAYS:
            arr = getattr(self, v)
            cols += [arr[..., 0], arr[..., 1], arr[..., 2]]
        if self.schema_version >= 2:
            cols.append(self.mu)
        cols.append(np.full((ns, ny), float(self.schema_version)))
        data = np.ascontiguousarray(np.stack(cols, axis=-1), dtype='<f8')
        names = ROAD_PATCH_LAYOUTS[self.schema_version]
        msg = PointCloud2()
        msg.header.stamp = stamp_to_msg(self.stamp_ns)
        msg.header.frame_id = self.frame_id
        msg.height, msg.width = ns, ny
        msg.fields = [
            PointField(name=n, offset=8 * i, datatype=PointField.FLOAT64, count=1) for i, n in enumerate(names)
        ]
        msg.is_bigendian = False
        msg.point_step = 8 * len(names)
        msg.row_step = msg.point_step * ny
        msg.is_dense = True
        msg.data = data.tobytes()
        return msg

    @classmethod
    def from_msg(cls, msg: PointCloud2) -> RoadPatch:
        c = 'RoadPatch'
        if len(msg.fields) > 2 * len(ROAD_PATCH_FIELDS):  # not worth listing (nor the work of listing them)
            raise CodecError(
                f'{c}: wrong PointCloud2 field layout: {len(msg.fields)} fields, expected {len(ROAD_PATCH_FIELDS)}'
            )
        names = tuple(f.name for f in msg.fields)
        layout = next((v for v, fields in ROAD_PATCH_LAYOUTS.items() if names == fields), None)
        if layout is None:
            raise CodecError(
                f'{c}: wrong PointCloud2 field layout: fields {list(names)}, expected {list(ROAD_PATCH_FIELDS)} '
                f'(version {ROAD_PATCH_SCHEMA_VERSION}; version 1 without mu is read too)'
            )
        for i, f in enumerate(msg.fields):
            if f.datatype != PointField.FLOAT64 or f.count != 1 or f.offset != 8 * i:
                raise CodecError(
                    f'{c}: wrong PointCloud2 field layout: field {f.name!r} has datatype {f.datatype}, '
                    f'count {f.count}, offset {f.offset}; expected FLOAT64 (8), 1, {8 * i}'
                )
        if msg.is_bigendian:
            raise CodecError(f'{c}: wrong PointCloud2 layout: big-endian data is not supported')
        k = len(names)
        if msg.point_step != 8 * k or msg.row_step != msg.point_step * msg.width:
            raise CodecError(
                f'{c}: wrong PointCloud2 layout: point_step {msg.point_step}, row_step {msg.row_step} '
                f'(expected {8 * k}, {8 * k * msg.width})'
            )
        if msg.height < 2 or msg.width < 2:
            raise CodecError(
                f'{c}: PointCloud2 must be an organized grid of at least 2 x 2, got {msg.height} x {msg.width}'
            )
        _check_grid_size(c, msg.height, msg.width)  # before a byte is converted: the work is bounded by the contract
        if len(msg.data) != msg.row_step * msg.height:
            raise CodecError(f'{c}.data: {len(msg.data)} bytes, expected {msg.row_step * msg.height}')
        grid = np.frombuffer(bytes(msg.data), dtype='<f8').reshape(msg.height, msg.width, k)
        version = grid[..., -1]
        if not np.all(version == version.flat[0]):
            raise CodecError(f'{c}.schema_version: differs between points')
        v0 = float(version.flat[0])
        if not (math.isfinite(v0) and v0 == int(v0)):
            raise CodecError(f'{c}.schema_version: not an integer ({v0})')
        if int(v0) not in ROAD_PATCH_READ_VERSIONS:
            raise CodecError(
                f'{c}.schema_version: unknown schema version {int(v0)} '
                f'(this build reads {", ".join(map(str, ROAD_PATCH_READ_VERSIONS))})'
            )
        if int(v0) != layout:
            raise CodecError(f'{c}.schema_version: {int(v0)} in the field layout of version {layout}')
        S, Y = grid[..., 3], grid[..., 4]
        if not (np.all(S == S[:, :1]) and np.all(Y == Y[:1, :])):
            raise CodecError(f'{c}: coord_s / coord_y do not form a rectilinear (s, y) grid')
        vec = {v: grid[..., 5 + 3 * i : 8 + 3 * i] for i, v in enumerate(_PARTIAL_ARRAYS)}
        return cls(
            stamp_ns=stamp_from_msg(msg.header.stamp),
            frame_id=msg.header.frame_id,
            schema_version=int(v0),
            s=S[:, 0],
            y=Y[0, :],
            x=grid[..., 0:3],
            mu=grid[..., _MU_COLUMN] if layout >= 2 else None,
            **vec,
        )


def _adherence(codec: str, value, shape: tuple, version: int) -> np.ndarray:
    """The ``mu`` grid: float64 of ``shape``, each NaN or within ROAD_PATCH_MU_RANGE; all NaN for None. A version 1
    patch cannot state one."""
    if value is None:
        arr = np.full(shape, np.nan)
    else:
        try:
            arr = np.array(value, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise CodecError(f'{codec}.mu: not a numeric array ({exc})') from None
        if arr.shape != shape:
            raise CodecError(f'{codec}.mu: expected shape {shape}, got {arr.shape}')
        lo, hi = ROAD_PATCH_MU_RANGE
        stated = arr[~np.isnan(arr)]
        if not np.all((stated >= lo) & (stated <= hi)):
            bad = stated[~((stated >= lo) & (stated <= hi))][0]
            raise CodecError(f'{codec}.mu: adherence {bad!r} outside [{lo}, {hi}] (NaN: not stated)')
        if version < 2 and stated.size:
            raise CodecError(f'{codec}.mu: schema version {version} cannot carry an adherence (version 2 can)')
    arr.setflags(write=False)
    return arr


# ----------------------------------------------------------------------------- odometry / imu


@dataclass(frozen=True, eq=False)
class OdometryState(_Codec):
    """Pose of ``child_frame_id`` in ``frame_id`` and twist in ``child_frame_id``.

    position (3,) [m]; orientation (4,) quaternion x, y, z, w (unit, tolerance 1e-6);
    linear_velocity (3,) [m/s] and angular_velocity (3,) [rad/s] in the body frame (ISO axes);
    pose_covariance, twist_covariance (36,) row-major 6x6.
    """

    stamp_ns: int
    position: np.ndarray
    orientation: np.ndarray
    linear_velocity: np.ndarray
    angular_velocity: np.ndarray
    frame_id: str = MAP_FRAME
    child_frame_id: str = BODY_FRAME
    pose_covariance: np.ndarray = field(default_factory=lambda: np.zeros(36))
    twist_covariance: np.ndarray = field(default_factory=lambda: np.zeros(36))

    def __post_init__(self):
        c = 'OdometryState'
        _set(
            self,
            stamp_ns=_check_stamp(c, self.stamp_ns),
            frame_id=_check_frame(c, 'frame_id', self.frame_id),
            child_frame_id=_check_frame(c, 'child_frame_id', self.child_frame_id),
        )
        for name, shape in (
            ('position', (3,)),
            ('orientation', (4,)),
            ('linear_velocity', (3,)),
            ('angular_velocity', (3,)),
            ('pose_covariance', (36,)),
            ('twist_covariance', (36,)),
        ):
            _set(self, **{name: _array(c, name, getattr(self, name), shape)})
        if abs(np.linalg.norm(self.orientation) - 1.0) > 1e-6:
            raise CodecError(
                f'{c}.orientation: quaternion must be unit length, |q| = {np.linalg.norm(self.orientation)}'
            )

    def to_msg(self) -> Odometry:
        msg = Odometry()
        msg.header.stamp = stamp_to_msg(self.stamp_ns)
        msg.header.frame_id = self.frame_id
        msg.child_frame_id = self.child_frame_id
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        p.x, p.y, p.z = (float(v) for v in self.position)
        q.x, q.y, q.z, q.w = (float(v) for v in self.orientation)
        lin, ang = msg.twist.twist.linear, msg.twist.twist.angular
        lin.x, lin.y, lin.z = (float(v) for v in self.linear_velocity)
        ang.x, ang.y, ang.z = (float(v) for v in self.angular_velocity)
        msg.pose.covariance = self.pose_covariance.copy()
        msg.twist.covariance = self.twist_covariance.copy()
        return msg

    @classmethod
    def from_msg(cls, msg: Odometry) -> OdometryState:
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        lin, ang = msg.twist.twist.linear, msg.twist.twist.angular
        return cls(
            stamp_ns=stamp_from_msg(msg.header.stamp),
            frame_id=msg.header.frame_id,
            child_frame_id=msg.child_frame_id,
            position=(p.x, p.y, p.z),
            orientation=(q.x, q.y, q.z, q.w),
            linear_velocity=(lin.x, lin.y, lin.z),
            angular_velocity=(ang.x, ang.y, ang.z),
            pose_covariance=np.asarray(msg.pose.covariance),
            twist_covariance=np.asarray(msg.twist.covariance),
        )


@dataclass(frozen=True, eq=False)
class ImuSample(_Codec):
    """Accelerometer and gyro in the body frame.

    linear_acceleration (3,) [m/s^2]: proper acceleration (specific force), as a real
    accelerometer reports: (0, 0, +g) at rest on flat ground. angular_velocity (3,) [rad/s].
    orientation (4,) x, y, z, w or None when not estimated (encoded with
    orientation_covariance[0] = -1, as sensor_msgs/Imu specifies).
    """

    stamp_ns: int
    angular_velocity: np.ndarray
    linear_acceleration: np.ndarray
    frame_id: str = BODY_FRAME
    orientation: np.ndarray | None = None
    angular_velocity_covariance: np.ndarray = field(default_factory=lambda: np.zeros(9))
    linear_acceleration_covariance: np.ndarray = field(default_factory=lambda: np.zeros(9))

    def __post_init__(self):
        c = 'ImuSample'
        _set(self, stamp_ns=_check_stamp(c, self.stamp_ns), frame_id=_check_frame(c, 'frame_id', self.frame_id))
        for name, shape in (
            ('angular_velocity', (3,)),
            ('linear_acceleration', (3,)),
            ('angular_velocity_covariance', (9,)),
            ('linear_acceleration_covariance', (9,)),
        ):
            _set(self, **{name: _array(c, name, getattr(self, name), shape)})
        if self.orientation is not None:
            _set(self, orientation=_array(c, 'orientation', self.orientation, (4,)))
            if abs(np.linalg.norm(self.orientation) - 1.0) > 1e-6:
                raise CodecError(f'{c}.orientation: quaternion must be unit length')

    def to_msg(self) -> Imu:
        msg = Imu()
        msg.header.stamp = stamp_to_msg(self.stamp_ns)
        msg.header.frame_id = self.frame_id
        a, w = msg.linear_acceleration, msg.angular_velocity
        a.x, a.y, a.z = (float(v) for v in self.linear_acceleration)
        w.x, w.y, w.z = (float(v) for v in self.angular_velocity)
        if self.orientation is None:
            cov = np.zeros(9)
            cov[0] = -1.0
            msg.orientation_covariance = cov
        else:
            o = msg.orientation
            o.x, o.y, o.z, o.w = (float(v) for v in self.orientation)
        msg.angular_velocity_covariance = self.angular_velocity_covariance.copy()
        msg.linear_acceleration_covariance = self.linear_acceleration_covariance.copy()
        return msg

    @classmethod
    def from_msg(cls, msg: Imu) -> ImuSample:
        a, w, o = msg.linear_acceleration, msg.angular_velocity, msg.orientation
        orientation_cov = _array('ImuSample', 'orientation_covariance', msg.orientation_covariance, (9,))
        has_orientation = float(orientation_cov[0]) != -1.0
        return cls(
            stamp_ns=stamp_from_msg(msg.header.stamp),
            frame_id=msg.header.frame_id,
            linear_acceleration=(a.x, a.y, a.z),
            angular_velocity=(w.x, w.y, w.z),
            orientation=(o.x, o.y, o.z, o.w) if has_orientation else None,
            angular_velocity_covariance=np.asarray(msg.angular_velocity_covariance),
            linear_acceleration_covariance=np.asarray(msg.linear_acceleration_covariance),
        )


# ----------------------------------------------------------------------------- named JointState codecs


def _joint_state(stamp_ns, frame_id, names, position=(), velocity=(), effort=()) -> JointState:
    msg = JointState()
    msg.header.stamp = stamp_to_msg(stamp_ns)
    msg.header.frame_id = frame_id
    msg.name = list(names)
    msg.position = [float(v) for v in position]
    msg.velocity = [float(v) for v in velocity]
    msg.effort = [float(v) for v in effort]
    return msg


def _joint_arrays(codec: str, msg: JointState, names: tuple, required: tuple) -> dict[str, np.ndarray]:
    """Check names and sizes; return the required arrays (position/velocity/effort) by name."""
    if tuple(msg.name) != names:
        raise CodecError(f'{codec}.name: expected {list(names)}, got {list(msg.name)}')
    out = {}
    for attr in ('position', 'velocity', 'effort'):
        values = list(getattr(msg, attr))
        if attr in required:
            if len(values) != len(names):
                raise CodecError(f'{codec}.{attr}: expected {len(names)} values, got {len(values)}')
            out[attr] = values
        elif values and len(values) != len(names):
            raise CodecError(f'{codec}.{attr}: expected 0 or {len(names)} values, got {len(values)}')
    return out


@dataclass(frozen=True, eq=False)
class BrakePedal(_Codec):
    """Driver's brake pedal: travel in [0, 1] and nominal longitudinal force ``force`` = B [N] (<= 0 brakes)."""

    stamp_ns: int
    force: float
    travel: float = 0.0
    frame_id: str = BODY_FRAME
    NAMES = ('brake_pedal',)

    def __post_init__(self):
        c = 'BrakePedal'
        _set(
            self,
            stamp_ns=_check_stamp(c, self.stamp_ns),
            frame_id=_check_frame(c, 'frame_id', self.frame_id),
            force=_scalar(c, 'force', self.force, hi=0.0),
            travel=_scalar(c, 'travel', self.travel, 0.0, 1.0),
        )

    def to_msg(self) -> JointState:
        return _joint_state(self.stamp_ns, self.frame_id, self.NAMES, position=[self.travel], effort=[self.force])

    @classmethod
    def from_msg(cls, msg: JointState) -> BrakePedal:
        v = _joint_arrays('BrakePedal', msg, cls.NAMES, ('position', 'effort'))
        return cls(
            stamp_ns=stamp_from_msg(msg.header.stamp),
            frame_id=msg.header.frame_id,
            travel=v['position'][0],
            force=v['effort'][0],
        )


@dataclass(frozen=True, eq=False)
class SteeringCommand(_Codec):
    """Road-wheel steering angle [rad], left positive, |angle| <= 1 rad."""

    stamp_ns: int
    angle: float
    frame_id: str = BODY_FRAME
    NAMES = ('steering',)

    def __post_init__(self):
        c = 'SteeringCommand'
        _set(
            self,
            stamp_ns=_check_stamp(c, self.stamp_ns),
            frame_id=_check_frame(c, 'frame_id', self.frame_id),
            angle=_scalar(c, 'angle', self.angle, -1.0, 1.0),
        )

    def to_msg(self) -> JointState:
        return _joint_state(self.stamp_ns, self.frame_id, self.NAMES, position=[self.angle])

    @classmethod
    def from_msg(cls, msg: JointState) -> SteeringCommand:
        v = _joint_arrays('SteeringCommand', msg, cls.NAMES, ('position',))
        return cls(stamp_ns=stamp_from_msg(msg.header.stamp), frame_id=msg.header.frame_id, angle=v['position'][0])


@dataclass(frozen=True, eq=False)
class BrakeCorrection(_Codec):
    """Safety node output [N]: stage-0 correction F1 - B, target longitudinal tire force F1, nominal B."""

    stamp_ns: int
    f1_minus_b: float
    f1_target: float
    b_nominal: float
    frame_id: str = BODY_FRAME
    NAMES = ('f1_minus_b', 'f1_target', 'b_nominal')

    def __post_init__(self):
        c = 'BrakeCorrection'
        _set(
            self,
            stamp_ns=_check_stamp(c, self.stamp_ns),
            frame_id=_check_frame(c, 'frame_id', self.frame_id),
            f1_minus_b=_scalar(c, 'f1_minus_b', self.f1_minus_b),
            f1_target=_scalar(c, 'f1_target', self.f1_target),
            b_nominal=_scalar(c, 'b_nominal', self.b_nominal),
        )

    def to_msg(self) -> JointState:
        return _joint_state(
            self.stamp_ns, self.frame_id, self.NAMES, effort=[self.f1_minus_b, self.f1_target, self.b_nominal]
        )

    @classmethod
    def from_msg(cls, msg: JointState) -> BrakeCorrection:
        e = _joint_arrays('BrakeCorrection', msg, cls.NAMES, ('effort',))['effort']
        return cls(
            stamp_ns=stamp_from_msg(msg.header.stamp),
            frame_id=msg.header.frame_id,
            f1_minus_b=e[0],
            f1_target=e[1],
            b_nominal=e[2],
        )


@dataclass(frozen=True, eq=False)
class FrictionEstimate(_Codec):
    """A live estimate of the available adherence (a JointState with named entries in ``position``: no message of
    common_interfaces carries one, and the contract's other scalar streams are JointStates the same way).

    Attributes:
        mu: the estimated adherence [1], within ROAD_PATCH_MU_RANGE.
        confidence: in [0, 1] (0: nothing is known, e.g. no excitation).
        distance: how far ahead of the vehicle's station the estimate applies [m], >= 0 (0: under the car).
        mu_lower_bound: the adherence the tires have been seen to use without sliding [1], in [0, mu]: a bound that
            holds whatever the estimate's confidence (0: nothing seen yet).
        drop: a sudden drop is detected (wheel slip beyond what the current mu allows).
    """

    stamp_ns: int
    mu: float
    confidence: float
    distance: float
    mu_lower_bound: float = 0.0
    drop: bool = False
    frame_id: str = BODY_FRAME
    NAMES = ('mu', 'confidence', 'distance', 'mu_lower_bound', 'drop')

    def __post_init__(self):
        c = 'FrictionEstimate'
        lo, hi = ROAD_PATCH_MU_RANGE
        mu = _scalar(c, 'mu', self.mu, lo, hi)
        if not isinstance(self.drop, (bool, np.bool_)):
            raise CodecError(f'{c}.drop: expected a bool, got {self.drop!r}')
        _set(
            self,
            stamp_ns=_check_stamp(c, self.stamp_ns),
            frame_id=_check_frame(c, 'frame_id', self.frame_id),
            mu=mu,
            confidence=_scalar(c, 'confidence', self.confidence, 0.0, 1.0),
            distance=_scalar(c, 'distance', self.distance, 0.0, ROAD_PATCH_MAX_SPAN),
            mu_lower_bound=_scalar(c, 'mu_lower_bound', self.mu_lower_bound, 0.0, mu),
            drop=bool(self.drop),
        )

    def to_msg(self) -> JointState:
        values = [self.mu, self.confidence, self.distance, self.mu_lower_bound, 1.0 if self.drop else 0.0]
        return _joint_state(self.stamp_ns, self.frame_id, self.NAMES, position=values)

    @classmethod
    def from_msg(cls, msg: JointState) -> FrictionEstimate:
        p = _joint_arrays('FrictionEstimate', msg, cls.NAMES, ('position',))['position']
        if p[4] not in (0.0, 1.0):
            raise CodecError(f'FrictionEstimate.drop: expected 0 or 1, got {p[4]!r}')
        return cls(
            stamp_ns=stamp_from_msg(msg.header.stamp),
            frame_id=msg.header.frame_id,
            mu=p[0],
            confidence=p[1],
            distance=p[2],
            mu_lower_bound=p[3],
            drop=p[4] == 1.0,
        )


@dataclass(frozen=True, eq=False)
class WheelBrakeCommand(_Codec):
    """Per-wheel brake torque (4,) [N m] >= 0, order fl, fr, rl, rr."""

    stamp_ns: int
    torque: np.ndarray
    frame_id: str = BODY_FRAME

    def __post_init__(self):
        c = 'WheelBrakeCommand'
        _set(
            self,
            stamp_ns=_check_stamp(c, self.stamp_ns),
            frame_id=_check_frame(c, 'frame_id', self.frame_id),
            torque=_array(c, 'torque', self.torque, (4,)),
        )
        if (self.torque < 0).any():
            raise CodecError(f'{c}.torque: brake torques must be >= 0, got {self.torque.tolist()}')

    def to_msg(self) -> JointState:
        return _joint_state(self.stamp_ns, self.frame_id, WHEEL_NAMES, effort=self.torque)

    @classmethod
    def from_msg(cls, msg: JointState) -> WheelBrakeCommand:
        e = _joint_arrays('WheelBrakeCommand', msg, WHEEL_NAMES, ('effort',))['effort']
        return cls(stamp_ns=stamp_from_msg(msg.header.stamp), frame_id=msg.header.frame_id, torque=e)


@dataclass(frozen=True, eq=False)
class WheelGroundTruth(_Codec):
    """Simulator truth per wheel (4,): longitudinal slip [1], spin rate [rad/s], normal load [N] >= 0."""

    stamp_ns: int
    slip: np.ndarray
    spin: np.ndarray
    load: np.ndarray
    frame_id: str = BODY_FRAME

    def __post_init__(self):
        c = 'WheelGroundTruth'
        _set(self, stamp_ns=_check_stamp(c, self.stamp_ns), frame_id=_check_frame(c, 'frame_id', self.frame_id))
        for name in ('slip', 'spin', 'load'):
            _set(self, **{name: _array(c, name, getattr(self, name), (4,))})
        if (self.load < 0).any():
            raise CodecError(f'{c}.load: normal loads must be >= 0')

    def to_msg(self) -> JointState:
        return _joint_state(
            self.stamp_ns, self.frame_id, WHEEL_NAMES, position=self.slip, velocity=self.spin, effort=self.load
        )

    @classmethod
    def from_msg(cls, msg: JointState) -> WheelGroundTruth:
        v = _joint_arrays('WheelGroundTruth', msg, WHEEL_NAMES, ('position', 'velocity', 'effort'))
        return cls(
            stamp_ns=stamp_from_msg(msg.header.stamp),
            frame_id=msg.header.frame_id,
            slip=v['position'],
            spin=v['velocity'],
            load=v['effort'],
        )


#: Joint names of :class:`TireForces`: force component, then wheel (fx_fl ... fz_rr).
TIRE_FORCE_NAMES = tuple(f'{c}_{w}' for c in ('fx', 'fy', 'fz') for w in WHEEL_NAMES)


@dataclass(frozen=True, eq=False)
class TireForces(_Codec):
    """Simulator truth: tire force per wheel in base_link [N], each (4,) in wheel order fl, fr, rl, rr.

    fx, fy: force of the road on the tire along body x and y (steering already applied), fz: normal
    load (>= 0). Encoded as JointState with names ``TIRE_FORCE_NAMES`` and effort = the 12 values.
    """

    stamp_ns: int
    fx: np.ndarray
    fy: np.ndarray
    fz: np.ndarray
    frame_id: str = BODY_FRAME

    def __post_init__(self):
        c = 'TireForces'
        _set(self, stamp_ns=_check_stamp(c, self.stamp_ns), frame_id=_check_frame(c, 'frame_id', self.frame_id))
        for name in ('fx', 'fy', 'fz'):
            _set(self, **{name: _array(c, name, getattr(self, name), (4,))})
        if (self.fz < 0).any():
            raise CodecError(f'{c}.fz: normal loads must be >= 0, got {self.fz.tolist()}')

    def to_msg(self) -> JointState:
        return _joint_state(
            self.stamp_ns, self.frame_id, TIRE_FORCE_NAMES, effort=np.concatenate([self.fx, self.fy, self.fz])
        )

    @classmethod
    def from_msg(cls, msg: JointState) -> TireForces:
        e = _joint_arrays('TireForces', msg, TIRE_FORCE_NAMES, ('effort',))['effort']
        return cls(
            stamp_ns=stamp_from_msg(msg.header.stamp), frame_id=msg.header.frame_id, fx=e[0:4], fy=e[4:8], fz=e[8:12]
        )


#: Joint names of :class:`VehicleGroundTruth`, in order (position = value).
VEHICLE_TRUTH_NAMES = (
    's',
    'y',
    'theta_s',
    'sideslip',
    'speed',
    'yaw_rate',
    'steer',
    'alpha_fl',
    'alpha_fr',
    'alpha_rl',
    'alpha_rr',
)


@dataclass(frozen=True, eq=False)
class VehicleGroundTruth(_Codec):
    """Simulator truth of the vehicle state on the road.

    s [m] station, y [m] lateral offset (left positive), theta_s [rad] heading relative to x_s; sideslip
    [rad] = atan2(v_y, v_x) at the CoM; speed [m/s]; yaw_rate [rad/s] (body z); steer [rad] actual road-wheel
    angle; slip_angle (4,) [rad] per wheel. JointState with names ``VEHICLE_TRUTH_NAMES``, position = values.
    """

    stamp_ns: int
    s: float
    y: float
    theta_s: float
    sideslip: float
    speed: float
    yaw_rate: float
    steer: float
    slip_angle: np.ndarray
    frame_id: str = MAP_FRAME

    _SCALARS = ('s', 'y', 'theta_s', 'sideslip', 'speed', 'yaw_rate', 'steer')

    def __post_init__(self):
        c = 'VehicleGroundTruth'
        _set(self, stamp_ns=_check_stamp(c, self.stamp_ns), frame_id=_check_frame(c, 'frame_id', self.frame_id))
        for name in self._SCALARS:
            _set(self, **{name: _scalar(c, name, getattr(self, name), lo=0.0 if name == 'speed' else -math.inf)})
        _set(self, slip_angle=_array(c, 'slip_angle', self.slip_angle, (4,)))

    def to_msg(self) -> JointState:
        values = [getattr(self, n) for n in self._SCALARS] + self.slip_angle.tolist()
        return _joint_state(self.stamp_ns, self.frame_id, VEHICLE_TRUTH_NAMES, position=values)

    @classmethod
    def from_msg(cls, msg: JointState) -> VehicleGroundTruth:
        p = _joint_arrays('VehicleGroundTruth', msg, VEHICLE_TRUTH_NAMES, ('position',))['position']
        n = len(cls._SCALARS)
        return cls(
            stamp_ns=stamp_from_msg(msg.header.stamp),
            frame_id=msg.header.frame_id,
            **dict(zip(cls._SCALARS, p[:n], strict=True)),
            slip_angle=p[n:],
        )


#: Loss-of-control kinds the simulator reports (same as nonplanar_sim_bridge.loc.LOC_KINDS).
LOSS_OF_CONTROL_KINDS = ('lane_departure', 'sideslip', 'spin', 'wheel_lift')


@dataclass(frozen=True)
class LossOfControlEntry:
    """One loss of control: sim time ``t_ns`` [ns] it happened, ``kind`` (LOSS_OF_CONTROL_KINDS), the offending
    ``value`` (SI: m, rad, rad/s or N by kind) and ``detail`` (e.g. the wheel name)."""

    t_ns: int
    kind: str
    value: float
    detail: str = ''

    def __post_init__(self):
        c = 'LossOfControlEntry'
        _set(self, t_ns=_check_stamp(c, self.t_ns), value=_scalar(c, 'value', self.value))
        if self.kind not in LOSS_OF_CONTROL_KINDS:
            raise CodecError(f'{c}.kind: must be one of {LOSS_OF_CONTROL_KINDS}, got {self.kind!r}')
        if not isinstance(self.detail, str):
            raise CodecError(f'{c}.detail: must be a string, got {self.detail!r}')


_LOC_STATUS_PREFIX = 'loss_of_control: '


@dataclass(frozen=True)
class LossOfControlReport:
    """All loss-of-control events of a run so far (latched on ``sim/events``), as a DiagnosticArray.

    One ERROR status per event, named ``'loss_of_control: <kind>'``, hardware_id ``'sim'``, values
    ``t_ns``, ``value``, ``detail``; an empty array means no loss of control yet.
    """

    stamp_ns: int
    events: tuple[LossOfControlEntry, ...] = ()

    def __post_init__(self):
        c = 'LossOfControlReport'
        _set(self, stamp_ns=_check_stamp(c, self.stamp_ns), events=tuple(self.events))
        for e in self.events:
            if not isinstance(e, LossOfControlEntry):
                raise CodecError(f'{c}.events: expected LossOfControlEntry items, got {type(e).__name__}')

    def to_msg(self) -> DiagnosticArray:
        msg = DiagnosticArray()
        msg.header.stamp = stamp_to_msg(self.stamp_ns)
        msg.status = [
            DiagnosticStatus(
                level=DiagnosticStatus.ERROR,
                name=_LOC_STATUS_PREFIX + e.kind,
                message=f'{e.kind} at t = {e.t_ns * 1e-9:.3f} s',
                hardware_id='sim',
                values=[
                    KeyValue(key='t_ns', value=str(e.t_ns)),
                    KeyValue(key='value', value=repr(float(e.value))),
                    KeyValue(key='detail', value=e.detail),
                ],
            )
            for e in self.events
        ]
        return msg

    @classmethod
    def from_msg(cls, msg: DiagnosticArray) -> LossOfControlReport:
        c = 'LossOfControlReport'
        events = []
        for st in msg.status:
            if not st.name.startswith(_LOC_STATUS_PREFIX):
                raise CodecError(f'{c}.status.name: expected {_LOC_STATUS_PREFIX!r}<kind>, got {st.name!r}')
            kv = {k.key: k.value for k in st.values}
            try:
                t_ns, value = int(kv['t_ns']), float(kv['value'])
            except (KeyError, ValueError):
                raise CodecError(f'{c}.status.values: need integer t_ns and numeric value, got {kv}') from None
            events.append(LossOfControlEntry(t_ns, st.name[len(_LOC_STATUS_PREFIX) :], value, kv.get('detail', '')))
        return cls(stamp_ns=stamp_from_msg(msg.header.stamp), events=tuple(events))


# ----------------------------------------------------------------------------- speed profile

_PROFILE_ROWS = ('l', 's', 'v', 'v_dot', 'f1_minus_b')
_PROFILE_LABEL = ','.join(_PROFILE_ROWS)


@dataclass(frozen=True, eq=False)
class SpeedProfile(_Codec):
    """Planned profile over N stages: l, s [m], v [m/s], v_dot [m/s^2], f1_minus_b [N], each (N,).

    Encoded as Float64MultiArray, row-major 5 x N, dims labelled 'l,s,v,v_dot,f1_minus_b' and 'stage'
    (Foxglove plots ``/safety/speed_profile.data[...]``).
    """

    l: np.ndarray
    s: np.ndarray
    v: np.ndarray
    v_dot: np.ndarray
    f1_minus_b: np.ndarray

    def __post_init__(self):
        c = 'SpeedProfile'
        n = np.asarray(self.l).shape[0] if np.ndim(self.l) == 1 else -1
        if n < 1:
            raise CodecError(f'{c}.l: expected a non-empty 1-D array')
        for name in _PROFILE_ROWS:
            _set(self, **{name: _array(c, name, getattr(self, name), (n,))})

    def to_msg(self) -> Float64MultiArray:
        n = self.l.size
        msg = Float64MultiArray()
        msg.layout.dim = [
            MultiArrayDimension(label=_PROFILE_LABEL, size=len(_PROFILE_ROWS), stride=len(_PROFILE_ROWS) * n),
            MultiArrayDimension(label='stage', size=n, stride=n),
        ]
        msg.layout.data_offset = 0
        msg.data = np.concatenate([getattr(self, r) for r in _PROFILE_ROWS]).tolist()
        return msg

    @classmethod
    def from_msg(cls, msg: Float64MultiArray) -> SpeedProfile:
        c = 'SpeedProfile'
        dims = msg.layout.dim
        if len(dims) != 2 or dims[0].label != _PROFILE_LABEL or dims[1].label != 'stage':
            raise CodecError(f'{c}.layout: expected dims [{_PROFILE_LABEL!r}, "stage"], got {[d.label for d in dims]}')
        n = int(dims[1].size)
        if dims[0].size != len(_PROFILE_ROWS) or msg.layout.data_offset != 0 or len(msg.data) != len(_PROFILE_ROWS) * n:
            raise CodecError(f'{c}.data: expected {len(_PROFILE_ROWS)} x {n} values, got {len(msg.data)}')
        rows = np.asarray(msg.data, dtype=np.float64).reshape(len(_PROFILE_ROWS), n)
        return cls(**{r: rows[i] for i, r in enumerate(_PROFILE_ROWS)})


# ----------------------------------------------------------------------------- diagnostics / clock

_LEVELS = {0: 'OK', 1: 'WARN', 2: 'ERROR', 3: 'STALE'}


@dataclass(frozen=True)
class DiagnosticEntry:
    """One named status: level 0 OK, 1 WARN, 2 ERROR, 3 STALE; values as (key, text) pairs."""

    name: str
    level: int
    message: str
    hardware_id: str = ''
    values: tuple[tuple[str, str], ...] = ()

    OK, WARN, ERROR, STALE = 0, 1, 2, 3

    def __post_init__(self):
        c = 'DiagnosticEntry'
        if not isinstance(self.name, str) or not self.name:
            raise CodecError(f'{c}.name: must be a non-empty string')
        if self.level not in _LEVELS:
            raise CodecError(f'{c}.level: must be one of {_LEVELS}, got {self.level!r}')
        try:
            values = tuple((str(k), str(v)) for k, v in self.values)
        except (TypeError, ValueError):
            raise CodecError(f'{c}.values: expected (key, value) pairs') from None
        object.__setattr__(self, 'values', values)

    def value(self, key: str) -> str:
        return dict(self.values)[key]


@dataclass(frozen=True)
class DiagnosticReport:
    """A diagnostic_msgs/DiagnosticArray."""

    stamp_ns: int
    statuses: tuple[DiagnosticEntry, ...]

    def __post_init__(self):
        _set(self, stamp_ns=_check_stamp('DiagnosticReport', self.stamp_ns), statuses=tuple(self.statuses))

    def to_msg(self) -> DiagnosticArray:
        msg = DiagnosticArray()
        msg.header.stamp = stamp_to_msg(self.stamp_ns)
        msg.status = [
            DiagnosticStatus(
                level=bytes([e.level]),
                name=e.name,
                message=e.message,
                hardware_id=e.hardware_id,
                values=[KeyValue(key=k, value=v) for k, v in e.values],
            )
            for e in self.statuses
        ]
        return msg

    @classmethod
    def from_msg(cls, msg: DiagnosticArray) -> DiagnosticReport:
        entries = []
        for st in msg.status:
            level = st.level[0] if isinstance(st.level, (bytes, bytearray)) else int(st.level)
            entries.append(
                DiagnosticEntry(
                    name=st.name,
                    level=level,
                    message=st.message,
                    hardware_id=st.hardware_id,
                    values=tuple((kv.key, kv.value) for kv in st.values),
                )
            )
        return cls(stamp_ns=stamp_from_msg(msg.header.stamp), statuses=tuple(entries))


@dataclass(frozen=True)
class ClockTime:
    """rosgraph_msgs/Clock as integer nanoseconds."""

    stamp_ns: int

    def __post_init__(self):
        _set(self, stamp_ns=_check_stamp('ClockTime', self.stamp_ns))

    def to_msg(self) -> Clock:
        return Clock(clock=stamp_to_msg(self.stamp_ns))

    @classmethod
    def from_msg(cls, msg: Clock) -> ClockTime:
        return cls(stamp_ns=stamp_from_msg(msg.clock))
