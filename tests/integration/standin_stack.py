#!/usr/bin/env python3
"""A stand-in localization / IMU / driver-input stack, written from README's "Topic contract" only.

It is what a user's own stack would be: it imports nothing from this project (rclpy, standard message packages and
numpy only) and publishes what the contract asks for, per vehicle namespace:

* ``/clock`` (rosgraph_msgs/Clock): simulation time, every ``CLOCK_PERIOD`` (the nodes run with use_sim_time);
* ``odom`` (nav_msgs/Odometry, frame ``map``, child ``base_link``): the pose of the centre of mass, ``com_height``
  above the lane centre (coord_y = 0) along the road normal; the twist in base_link (ISO axes);
* ``imu`` (sensor_msgs/Imu, frame ``base_link``): proper acceleration (+g up at rest) and body angular rate;
* ``driver/brake_pedal`` (sensor_msgs/JointState ``brake_pedal``): position = travel, effort = B <= 0 [N].

No steering: none of road_map_node, safety_node, ebd_node subscribes to it. Each stream runs at ``RATE_HZ`` with the
jitter of a Python publisher (seeded): each message up to +-``JITTER`` off its slot, and with probability
``HICCUP_PROBABILITY`` a stall of ``HICCUP`` seconds (the slots inside the stall are skipped, as an rclpy timer
skips them). A message is stamped with the time it is published at, as ``node.get_clock().now()`` stamps it.

To follow the road it reads the latched ``road/map`` PointCloud2 of road_map_node (columns x, y, z, coord_s,
coord_y; an organized grid, rows along s) and drives along coord_y = 0; the road frame (tangent, left, normal)
comes from finite differences of the map's points. The vehicles wait parked (v = 0, B = 0) until a
``std_msgs/Empty`` arrives on ``START_TOPIC`` (transient local); then each drives its speed profile: accelerate at
``accel`` to ``v``, cruise, and from station ``brake_at`` brake with the driver's force ``brake`` (the car
decelerates at brake / mass) to a stop, where the pedal stays pressed.

Simulation time is paced at ``--rtf`` times the wall clock; when this process falls behind (a loaded machine) the
simulation slows down instead of catching up, so the streams' timing in sim time is the seeded one whatever the
load. At the end it prints one JSON line on stdout: ``t_go``, ``t_end`` [s of sim time] and per vehicle the
messages per stream in [t_go, t_end], the largest gap between consecutive IMU stamps there and the hiccups.
Exit code 0; 2 for bad arguments or when the maps or the start do not come within ``--wait-timeout``.

Usage::

    python standin_stack.py --vehicle /ego:v=9:brake=-3000:brake_at=58 \\
        --vehicle /ego2:v=8:odom=localization/kinematic_state --duration 9 --seed 17
"""

from __future__ import annotations

import argparse
import heapq
import itertools
import json
import math
import sys
import time
from dataclasses import dataclass

import numpy as np
import rclpy
from builtin_interfaces.msg import Time
from nav_msgs.msg import Odometry
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState, PointCloud2, PointField
from std_msgs.msg import Empty

GRAVITY = 9.80665  # [m/s^2]
RATE_HZ = 100.0  # [Hz] of every stream (IMU, odometry, pedal)
JITTER = 0.005  # [s] uniform +- around each slot
HICCUP_PROBABILITY = 0.02  # per message: about two stalls a second per stream
HICCUP = (0.030, 0.040)  # [s] stall of the publisher
CLOCK_PERIOD = 0.01  # [s] of sim time between /clock messages (as a 100 Hz simulator publishes it)
SIM_START = 100.0  # [s] sim time of the first /clock
PROFILE_STEP = 0.001  # [s] integration step of the speed profile
MAX_LAG = 0.05  # [s] of wall time behind schedule before the simulation slows down instead of catching up
MIN_STAMP_STEP = 1e-4  # [s] consecutive stamps of a stream are at least this far apart
START_TOPIC = '/standin/start'
BODY_FRAME, MAP_FRAME = 'base_link', 'map'
#: README, "Topic contract": stream = reliable, keep-last 10, volatile; latched = reliable, keep-last 1,
#: transient-local; /clock reliable.
STREAM_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
LATCHED_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
#: docs/nodes.md: the default vehicle (config/vehicle.yaml).
DEFAULT_MASS = 1500.0  # [kg]
DEFAULT_COM_HEIGHT = 0.55  # [m]
#: pedal travel per newton of brake force (any monotone map: the nodes use the force)
TRAVEL_PER_N = 1.0 / 8000.0
MAP_COLUMNS = ('x', 'y', 'z', 'coord_s', 'coord_y')
TOPIC_KEYS = ('odom', 'imu', 'pedal', 'map')


@dataclass(frozen=True)
class VehicleSpec:
    """One vehicle: its namespace, topic names (relative to it) and speed profile (SI units)."""

    namespace: str
    v: float = 8.0  # [m/s] cruise speed
    accel: float = 3.0  # [m/s^2] from rest to v
    s0: float = 38.0  # [m] parked at this station
    brake: float = 0.0  # [N] driver's brake force B <= 0 from brake_at on (0: no braking)
    brake_at: float = math.inf  # [m] station where the driver starts braking
    odom: str = 'odom'
    imu: str = 'imu'
    pedal: str = 'driver/brake_pedal'
    map: str = 'road/map'

    @classmethod
    def parse(cls, text: str) -> VehicleSpec:
        """``/ns:key=value:...`` with the field names of this class as keys."""
        ns, *pairs = text.split(':')
        kw = {}
        for pair in pairs:
            key, _, value = pair.partition('=')
            if key not in cls.__dataclass_fields__ or key == 'namespace' or not value:
                raise ValueError(f'--vehicle {text!r}: unknown or empty key {key!r}')
            kw[key] = value if key in TOPIC_KEYS else float(value)
        if not ns.startswith('/') or len(ns) < 2:
            raise ValueError(f'--vehicle {text!r}: the namespace must be absolute, e.g. /ego')
        spec = cls(namespace=ns, **kw)
        if not (spec.brake <= 0.0 and spec.v > 0.0 and spec.accel > 0.0):
            raise ValueError(f'--vehicle {text!r}: needs brake <= 0, v > 0, accel > 0')
        return spec

    def topic(self, key: str) -> str:
        return f'{self.namespace}/{getattr(self, key)}'


def to_stamp(t: float) -> Time:
    ns = round(t * 1e9)
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def read_map(msg: PointCloud2) -> np.ndarray:
    """(rows, columns, 5) float array of x, y, z, coord_s, coord_y from a road/map PointCloud2."""
    fields = {f.name: f for f in msg.fields}
    bad = [n for n in MAP_COLUMNS if n not in fields or fields[n].datatype != PointField.FLOAT64]
    if bad or msg.is_bigendian or msg.height < 2 or msg.width < 3:
        raise ValueError(f'road/map: expected an organized grid with float64 columns {MAP_COLUMNS}, bad: {bad}')
    dtype = np.dtype(
        {
            'names': list(MAP_COLUMNS),
            'formats': ['<f8'] * len(MAP_COLUMNS),
            'offsets': [fields[n].offset for n in MAP_COLUMNS],
            'itemsize': msg.point_step,
        }
    )
    points = np.frombuffer(bytes(msg.data), dtype=dtype, count=msg.height * msg.width)
    grid = np.stack([points[n] for n in MAP_COLUMNS], axis=-1)
    return grid.reshape(msg.height, msg.width, len(MAP_COLUMNS))


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def quaternion(R: np.ndarray) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation matrix (Shepperd's method)."""
    tr = np.trace(R)
    if tr > 0.0:
        w = math.sqrt(1.0 + tr) / 2.0
        x, y, z = (R[2, 1] - R[1, 2]) / (4 * w), (R[0, 2] - R[2, 0]) / (4 * w), (R[1, 0] - R[0, 1]) / (4 * w)
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        q = [0.0, 0.0, 0.0]
        r = math.sqrt(1.0 + R[i, i] - R[j, j] - R[k, k])
        q[i] = r / 2.0
        q[j] = (R[j, i] + R[i, j]) / (2 * r)
        q[k] = (R[k, i] + R[i, k]) / (2 * r)
        w = (R[k, j] - R[j, k]) / (2 * r)
        x, y, z = q
    n = math.sqrt(x * x + y * y + z * z + w * w)
    return x / n, y / n, z / n, w / n


class LaneCentre:
    """Position and road frame along coord_y = 0 of a road/map grid, linear between the map's stations."""

    def __init__(self, grid: np.ndarray):
        s, y = grid[:, 0, 3], grid[0, :, 4]
        if not (np.all(np.diff(s) > 0) and np.all(np.diff(y) > 0) and y[0] < 0.0 < y[-1]):
            raise ValueError('road/map: coord_s and coord_y must increase and coord_y must span 0')
        j = int(np.clip(np.searchsorted(y, 0.0) - 1, 0, y.size - 2))
        w = (0.0 - y[j]) / (y[j + 1] - y[j])
        xyz = grid[..., :3]
        self.s = s
        self.p = (1 - w) * xyz[:, j] + w * xyz[:, j + 1]
        lo, hi = max(j - 1, 0), min(j + 2, y.size - 1)
        lateral = (xyz[:, hi] - xyz[:, lo]) / (y[hi] - y[lo])
        e_s = _unit(np.gradient(self.p, s, axis=0))
        e_y = _unit(lateral - np.sum(lateral * e_s, axis=1, keepdims=True) * e_s)
        self.R = np.stack([e_s, e_y, np.cross(e_s, e_y)], axis=-1)  # columns: body x, y, z on the road
        ds = np.diff(s)[:, None, None]
        dR = (self.R[1:] - self.R[:-1]) / ds
        skew = np.einsum('kji,kjl->kil', self.R[:-1], dR)  # R^T dR/ds per segment
        self.omega = (
            np.stack(
                [skew[:, 2, 1] - skew[:, 1, 2], skew[:, 0, 2] - skew[:, 2, 0], skew[:, 1, 0] - skew[:, 0, 1]], axis=-1
            )
            / 2.0
        )  # body rate per metre [rad/m]
        self.de_s = (self.R[1:, :, 0] - self.R[:-1, :, 0]) / ds[:, :, 0]  # [1/m]

    def at(self, s: float):
        """(position, R world<-body, d e_s / ds, body angular rate per metre) at station s."""
        i = int(np.clip(np.searchsorted(self.s, s) - 1, 0, self.s.size - 2))
        w = float(np.clip((s - self.s[i]) / (self.s[i + 1] - self.s[i]), 0.0, 1.0))
        p = (1 - w) * self.p[i] + w * self.p[i + 1]
        Rm = (1 - w) * self.R[i] + w * self.R[i + 1]
        e_s = _unit(Rm[:, 0])
        e_y = _unit(Rm[:, 1] - (Rm[:, 1] @ e_s) * e_s)
        R = np.stack([e_s, e_y, np.cross(e_s, e_y)], axis=-1)
        return p, R, self.de_s[i], self.omega[i]


class Profile:
    """Station, speed, acceleration and driver force over time from the start, integrated at PROFILE_STEP."""

    def __init__(self, spec: VehicleSpec, mass: float, duration: float):
        n = int(math.ceil(duration / PROFILE_STEP)) + 2
        out = np.empty((n, 4))
        s, v, braking = spec.s0, 0.0, False
        for k in range(n):
            braking = braking or (spec.brake < 0.0 and s >= spec.brake_at)
            if braking:
                a, b = (spec.brake / mass if v > 0.0 else 0.0), spec.brake
            else:
                a, b = (spec.accel if v < spec.v else 0.0), 0.0
            out[k] = s, v, a, b
            v_next = v + a * PROFILE_STEP
            v_next = max(v_next, 0.0) if braking else min(v_next, spec.v)
            s += 0.5 * (v + v_next) * PROFILE_STEP
            v = v_next
        self.table = out

    def at(self, tau: float) -> tuple[float, float, float, float]:
        k = int(np.clip(round(tau / PROFILE_STEP), 0, len(self.table) - 1))
        s, v, a, b = self.table[k]
        return float(s), float(v), float(a), float(b)


class Stream:
    """Publication times of one 100 Hz stream with seeded jitter and hiccups."""

    def __init__(self, rng: np.random.Generator, t0: float):
        self.rng, self.slot, self.t0, self.last = rng, 0, t0, -math.inf
        self.hiccups = []

    def next_time(self) -> float:
        period = 1.0 / RATE_HZ
        self.slot += 1
        t = self.t0 + self.slot * period + self.rng.uniform(-JITTER, JITTER)
        if self.rng.random() < HICCUP_PROBABILITY:
            stall = self.rng.uniform(*HICCUP)
            t += stall
            self.hiccups.append(t)
            self.slot = max(self.slot, math.floor((t - self.t0) / period))  # the slots inside the stall are skipped
        t = max(t, self.last + MIN_STAMP_STEP)
        self.last = t
        return t


class Vehicle:
    def __init__(self, node, spec: VehicleSpec, mass: float, com_height: float):
        self.spec, self.mass, self.com_height = spec, mass, com_height
        self.lane: LaneCentre | None = None
        self.profile: Profile | None = None
        self.t_go = math.nan
        self.pubs = {
            'odom': node.create_publisher(Odometry, spec.topic('odom'), STREAM_QOS),
            'imu': node.create_publisher(Imu, spec.topic('imu'), STREAM_QOS),
            'pedal': node.create_publisher(JointState, spec.topic('pedal'), STREAM_QOS),
        }
        self.counts = dict.fromkeys(self.pubs, 0)
        self.imu_stamps: list[float] = []
        node.create_subscription(PointCloud2, spec.topic('map'), self._on_map, LATCHED_QOS)
        self.error = ''

    def _on_map(self, msg: PointCloud2) -> None:
        try:
            self.lane = LaneCentre(read_map(msg))
        except ValueError as exc:
            self.error = str(exc)

    def state(self, t: float):
        """(s, v, a, B) at sim time t: parked at s0 until the start."""
        if self.profile is None:
            return self.spec.s0, 0.0, 0.0, 0.0
        return self.profile.at(t - self.t_go)

    def publish(self, key: str, t: float, in_window: bool) -> None:
        s, v, a, b = self.state(t)
        p, R, de_s, omega = self.lane.at(s)
        com = p + self.com_height * R[:, 2]
        rate = v * omega  # body angular velocity [rad/s]
        if key == 'odom':
            msg = Odometry()
            msg.header.frame_id, msg.child_frame_id = MAP_FRAME, BODY_FRAME
            msg.pose.pose.position.x, msg.pose.pose.position.y, msg.pose.pose.position.z = map(float, com)
            q = msg.pose.pose.orientation
            q.x, q.y, q.z, q.w = quaternion(R)
            msg.twist.twist.linear.x = v
            msg.twist.twist.angular.x, msg.twist.twist.angular.y, msg.twist.twist.angular.z = map(float, rate)
        elif key == 'imu':
            accel_world = a * R[:, 0] + v * v * de_s + np.array([0.0, 0.0, GRAVITY])  # proper: minus gravity
            accel_body = R.T @ accel_world
            msg = Imu()
            msg.header.frame_id = BODY_FRAME
            msg.linear_acceleration.x, msg.linear_acceleration.y, msg.linear_acceleration.z = map(float, accel_body)
            msg.angular_velocity.x, msg.angular_velocity.y, msg.angular_velocity.z = map(float, rate)
            q = msg.orientation
            q.x, q.y, q.z, q.w = quaternion(R)
            if in_window:
                self.imu_stamps.append(t)
        else:
            msg = JointState()
            msg.header.frame_id = BODY_FRAME
            msg.name, msg.position, msg.effort = ['brake_pedal'], [-b * TRAVEL_PER_N], [b]
        msg.header.stamp = to_stamp(t)
        self.pubs[key].publish(msg)
        if in_window:
            self.counts[key] += 1


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='standin_stack', description=__doc__.split('\n\n')[0])
    ap.add_argument('--vehicle', action='append', required=True, help='/ns:key=value:... (see VehicleSpec)')
    ap.add_argument('--duration', type=float, default=9.0, help='[s] of sim time from the start')
    ap.add_argument('--seed', type=int, default=17)
    ap.add_argument('--rtf', type=float, default=1.0, help='sim seconds per wall second')
    ap.add_argument('--mass', type=float, default=DEFAULT_MASS, help='[kg]')
    ap.add_argument('--com-height', type=float, default=DEFAULT_COM_HEIGHT, help='[m]')
    ap.add_argument('--wait-timeout', type=float, default=60.0, help='[s] of wall time for the maps and the start')
    args, ros_args = ap.parse_known_args(argv)
    try:
        specs = [VehicleSpec.parse(v) for v in args.vehicle]
    except ValueError as exc:
        ap.error(str(exc))
    if not (args.duration > 0 and args.rtf > 0 and args.mass > 0 and args.com_height >= 0):
        ap.error('--duration, --rtf and --mass must be > 0, --com-height >= 0')

    rclpy.init(args=ros_args)
    node = rclpy.create_node('standin_stack')
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    clock_pub = node.create_publisher(Clock, '/clock', STREAM_QOS)
    vehicles = [Vehicle(node, spec, args.mass, args.com_height) for spec in specs]
    started = []
    node.create_subscription(Empty, START_TOPIC, lambda _m: started.append(True), LATCHED_QOS)
    rng = np.random.default_rng(args.seed)
    seq = itertools.count()
    events = [(SIM_START, next(seq), 'clock', None)]
    streams: dict[tuple[int, str], Stream] = {}
    t_go = t_end = math.nan
    wall0, sim0, stalls, longest_stall = time.monotonic(), SIM_START, 0, 0.0
    deadline = wall0 + args.wait_timeout
    try:
        while True:
            t, _, kind, key = heapq.heappop(events)
            while True:  # pace: wait (serving callbacks) until the event's wall time
                lag = time.monotonic() - (wall0 + (t - sim0) / args.rtf)
                if lag >= 0.0:
                    break
                executor.spin_once(timeout_sec=min(-lag, CLOCK_PERIOD))
            if lag > MAX_LAG:  # behind: slow the simulation down rather than publish a burst
                wall0, stalls, longest_stall = wall0 + lag, stalls + 1, max(longest_stall, lag)
            if kind == 'clock':
                clock_pub.publish(Clock(clock=to_stamp(t)))
                heapq.heappush(events, (t + CLOCK_PERIOD, next(seq), 'clock', None))
                executor.spin_once(timeout_sec=0.0)
                if errors := [v.error for v in vehicles if v.error]:
                    print(f'standin_stack: error: {errors[0]}', file=sys.stderr)
                    return 2
                if not streams and all(v.lane is not None for v in vehicles):
                    for i, _v in enumerate(vehicles):
                        for k in ('odom', 'imu', 'pedal'):
                            streams[i, k] = Stream(np.random.default_rng(rng.integers(2**63)), t)
                            heapq.heappush(events, (streams[i, k].next_time(), next(seq), (i, k), None))
                if streams and started and math.isnan(t_go):
                    t_go, t_end = t, t + args.duration
                    for v in vehicles:
                        v.profile, v.t_go = Profile(v.spec, args.mass, args.duration), t_go
                if math.isnan(t_go) and time.monotonic() > deadline:
                    what = (
                        'the start message'
                        if streams
                        else 'road/map of ' + ', '.join(v.spec.topic('map') for v in vehicles if v.lane is None)
                    )
                    print(f'standin_stack: error: no {what} within {args.wait_timeout} s', file=sys.stderr)
                    return 2
                if t >= t_end:
                    break
            else:
                i, k = kind
                vehicles[i].publish(k, t, in_window=t_go <= t <= t_end)
                heapq.heappush(events, (streams[i, k].next_time(), next(seq), kind, None))
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    report = {'t_go': t_go, 't_end': t_end, 'stalls': stalls, 'longest_stall_s': longest_stall, 'vehicles': {}}
    for i, v in enumerate(vehicles):
        stamps = np.asarray(v.imu_stamps)
        report['vehicles'][v.spec.namespace] = {
            'messages': v.counts,
            'max_imu_gap_s': float(np.diff(stamps).max()) if stamps.size > 1 else math.nan,
            'hiccups': {k: sum(t_go <= h <= t_end for h in streams[i, k].hiccups) for k in ('odom', 'imu', 'pedal')},
        }
    print(json.dumps(report), flush=True)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
