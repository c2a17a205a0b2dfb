"""Shared helpers for the recorder tests: codec values per contract topic, hypothesis strategies, processes."""

from __future__ import annotations

import subprocess
import time

import numpy as np
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from rostest_util import start_in_fresh_shell

from nonplanar_msgs_py import (
    TOPICS,
    BrakeCorrection,
    BrakePedal,
    ClockTime,
    DiagnosticEntry,
    DiagnosticReport,
    ImuSample,
    OdometryState,
    RoadPatch,
    SpeedProfile,
    SteeringCommand,
    WheelBrakeCommand,
    WheelGroundTruth,
)

#: Contract keys exercised by the recorder tests, with their codec class.
CODECS = {
    'road_patch': RoadPatch,
    'road_map': RoadPatch,
    'odom': OdometryState,
    'imu': ImuSample,
    'brake_pedal': BrakePedal,
    'steering': SteeringCommand,
    'brake_correction': BrakeCorrection,
    'speed_profile': SpeedProfile,
    'wheel_brake_command': WheelBrakeCommand,
    'sim_wheels': WheelGroundTruth,
    'diagnostics': DiagnosticReport,
    'clock': ClockTime,
}
assert set(CODECS) <= set(TOPICS)


def _unit(rng, n=4):
    q = rng.normal(size=n)
    return q / np.linalg.norm(q)


def sample(key: str, i: int, rng: np.random.Generator):
    """A valid codec value for topic ``key``, stamp ``i`` [ns] (distinct per i), random payload."""
    stamp = 1_000_000_000 + int(i)
    if key in ('road_patch', 'road_map'):
        ns, ny = (8, 5) if key == 'road_patch' else (12, 3)
        fields = {k: rng.normal(size=(ns, ny, 3)) for k in ('x', 'xs', 'xy', 'xss', 'xsy', 'xyy')}
        return RoadPatch(stamp_ns=stamp, s=np.cumsum(rng.uniform(0.1, 2, ns)), y=np.linspace(-2, 2, ny), **fields)
    if key == 'odom':
        return OdometryState(
            stamp,
            rng.normal(size=3) * 100,
            _unit(rng),
            rng.normal(size=3),
            rng.normal(size=3),
            pose_covariance=rng.normal(size=36),
        )
    if key == 'imu':
        return ImuSample(stamp, rng.normal(size=3), rng.normal(size=3) + (0, 0, 9.81), orientation=_unit(rng))
    if key == 'brake_pedal':
        return BrakePedal(stamp, force=-abs(rng.normal()) * 1e3, travel=rng.uniform(0, 1))
    if key == 'steering':
        return SteeringCommand(stamp, angle=rng.uniform(-1, 1))
    if key == 'brake_correction':
        return BrakeCorrection(stamp, *rng.normal(size=3) * 1e3)
    if key == 'speed_profile':
        return _profile(rng)
    if key == 'wheel_brake_command':
        return WheelBrakeCommand(stamp, torque=np.abs(rng.normal(size=4)) * 500)
    if key == 'sim_wheels':
        return WheelGroundTruth(
            stamp, slip=rng.normal(size=4), spin=rng.normal(size=4), load=np.abs(rng.normal(size=4)) * 4e3
        )
    if key == 'diagnostics':
        n = int(rng.integers(0, 4))
        return DiagnosticReport(
            stamp,
            tuple(
                DiagnosticEntry(
                    f'node{j}: part', int(rng.integers(0, 4)), f'message {rng.normal():.3f}', values=(('k', str(j)),)
                )
                for j in range(n)
            ),
        )
    if key == 'clock':
        return ClockTime(stamp)
    raise KeyError(key)


def _profile(rng):
    n = int(rng.integers(1, 12))
    return SpeedProfile(*(rng.normal(size=n) for _ in range(5)))


# ----------------------------------------------------------------------------- hypothesis

_finite = st.floats(allow_nan=False, allow_infinity=False, width=64, min_value=-1e12, max_value=1e12)
# ROS strings are NUL-terminated in CDR, so a NUL inside a string cannot cross any ROS transport.
_text_chars = st.characters(blacklist_characters='\x00', blacklist_categories=('Cs',))
_stamps = st.integers(min_value=0, max_value=2**31 * 10**9 - 1)  # builtin_interfaces/Time.sec is int32


def _vec(n):
    return hnp.arrays(np.float64, (n,), elements=_finite)


@st.composite
def codec_values(draw, key: str):
    """A random valid codec value for ``key``: floats over a wide finite range, random sizes and strings."""
    stamp = draw(_stamps)
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    if key in ('road_patch', 'road_map'):
        ns, ny = draw(st.integers(2, 6)), draw(st.integers(2, 4))
        arrays = {
            k: draw(hnp.arrays(np.float64, (ns, ny, 3), elements=_finite))
            for k in ('x', 'xs', 'xy', 'xss', 'xsy', 'xyy')
        }
        return RoadPatch(stamp, np.cumsum(rng.uniform(0.01, 3, ns)), np.cumsum(rng.uniform(0.01, 3, ny)), **arrays)
    if key == 'odom':
        frame = draw(st.text(_text_chars, min_size=1, max_size=12).filter(str.strip))
        return OdometryState(
            stamp,
            draw(_vec(3)),
            _unit(rng),
            draw(_vec(3)),
            draw(_vec(3)),
            frame_id=frame,
            twist_covariance=draw(_vec(36)),
        )
    if key == 'imu':
        orientation = _unit(rng) if draw(st.booleans()) else None
        return ImuSample(stamp, draw(_vec(3)), draw(_vec(3)), orientation=orientation)
    if key == 'brake_pedal':
        return BrakePedal(stamp, force=-abs(draw(_finite)), travel=draw(st.floats(0, 1)))
    if key == 'steering':
        return SteeringCommand(stamp, angle=draw(st.floats(-1, 1)))
    if key == 'brake_correction':
        return BrakeCorrection(stamp, draw(_finite), draw(_finite), draw(_finite))
    if key == 'speed_profile':
        n = draw(st.integers(1, 20))
        return SpeedProfile(*(draw(_vec(n)) for _ in range(5)))
    if key == 'wheel_brake_command':
        return WheelBrakeCommand(stamp, torque=np.abs(draw(_vec(4))))
    if key == 'sim_wheels':
        return WheelGroundTruth(stamp, slip=draw(_vec(4)), spin=draw(_vec(4)), load=np.abs(draw(_vec(4))))
    if key == 'diagnostics':
        entries = draw(
            st.lists(
                st.builds(
                    DiagnosticEntry,
                    name=st.text(_text_chars, min_size=1, max_size=20),
                    level=st.integers(0, 3),
                    message=st.text(_text_chars, max_size=40),
                    hardware_id=st.text(_text_chars, max_size=10),
                    values=st.lists(
                        st.tuples(st.text(_text_chars, max_size=8), st.text(_text_chars, max_size=8)), max_size=3
                    ).map(tuple),
                ),
                max_size=4,
            )
        )
        return DiagnosticReport(stamp, tuple(entries))
    if key == 'clock':
        return ClockTime(stamp)
    raise KeyError(key)


# ----------------------------------------------------------------------------- processes

#: Fast DDS profile for the multi-process tests (FASTRTPS_DEFAULT_PROFILES_FILE):
#: * shared-memory segment 16 MiB: the built-in 512 KiB segment is smaller than a 0.6 MB road patch,
#:   and small samples published while it is full are lost for good with KEEP_LAST 10 publishers
#:   (measured with a plain rclpy subscriber as well: 0.2-3 % of odom/imu lost next to the patch);
#: * writer heartbeat period 50 ms (default 3 s): wait_for_all_acked() then returns within ~0.1 s
#:   instead of up to 3-6 s, which keeps the tests fast.
FASTDDS_PROFILE = """<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>shm_large</transport_id>
      <type>SHM</type>
      <segment_size>16777216</segment_size>
      <port_queue_capacity>4096</port_queue_capacity>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>udp_loopback</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList><address>127.0.0.1</address></interfaceWhiteList>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="nonplanar_large_shm" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>shm_large</transport_id>
        <transport_id>udp_loopback</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
  <data_writer profile_name="nonplanar_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>50000000</nanosec></heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
"""


def start_recorder(args: list[str], domain: int, extra_env: dict[str, str] | None = None) -> subprocess.Popen:
    """``nonplanar-record ARGS`` from a fresh shell (only the sourced overlay), on ``domain``, loopback only."""
    return start_in_fresh_shell('nonplanar-record ' + ' '.join(args), domain, extra_env)


def wait_for(predicate, timeout_s: float, step_s: float = 0.02) -> bool:
    """Poll ``predicate`` until it holds or ``timeout_s`` (wall) passes."""
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(step_s)
    return True
