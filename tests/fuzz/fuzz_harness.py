"""The fuzz suite's harness: one node under fuzz in-process, a peer node that feeds it valid inputs, publishes the
fuzz messages and parameter sets through real rclpy publishers / the SetParameters service, and checks after each
example that the node is alive (no exception out of ``spin_once``: rclpy re-raises a callback's exception there),
that its outputs keep coming at its rate and that every output is finite and within physical bounds.

Time: the nodes on sim time (safety_node, ebd_node, road_map_node, driver_node) follow the peer's /clock, advanced in
steps of :data:`STEP` s, so their timers fire as the test advances time, independently of the machine's load.
sim_node is the time source itself (system clock, lockstep): the peer answers each of its periods and its sim time
advances by one period per answer.

A problem found in an example is recorded as a :class:`Finding` (node, what, where) instead of stopping the run, so
one run lists every distinct failure; the test fails at its end if there is any (:func:`report`).
"""

from __future__ import annotations

import math
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from rcl_interfaces.srv import SetParameters
from scipy.spatial.transform import Rotation

from nonplanar_msgs_py import (
    TOPICS,
    BrakeCorrection,
    BrakePedal,
    ClockTime,
    CodecError,
    ImuSample,
    OdometryState,
    RoadPatch,
    SpeedProfile,
    SteeringCommand,
    WheelBrakeCommand,
)
from nonplanar_safety.nodes.road_map_node import patch_to_codec
from nonplanar_safety.road import load_road, sample_patch

NS = 1_000_000_000
#: Sim-time step of the harness [s]: half a planning period of safety_node at its 20 Hz.
STEP = 0.025
#: Sim time at the start [s]: room for fuzzed stamps and clocks before it.
T0 = 100.0
G = 9.80665
#: Bound on a brake correction or target force [N]: 5 m g. |F1| <= mu F3 with mu <= 3 (the declared range) and F3
#: about m g on the built-in roads at the test's speeds (banking, crests and downforce change it by well under 2).
FORCE_BOUND_G = 5.0
#: The mass in that bound is the node's vehicle.mass, but at most this [kg]: heavier than any road vehicle (44 t
#: trucks, 60 t road trains), so an absurd accepted mass does not make an absurd force look plausible.
MAX_VEHICLE_MASS = 60_000.0
#: Largest rolling radius of a road vehicle's wheel [m] (truck tyres: about 0.55 m). With all inputs valid and no yaw
#: moment requested, the EBD's torques may brake at most twice the requested force (tracking feedback) with the
#: wheels' spin inertia on wheels this large (check_torques): more is over-braking on the real car, whatever radius
#: the node was told.
MAX_WHEEL_RADIUS = 1.5
#: The baseline's brake request [N]: pedal B plus the safety correction (valid_input).
BASELINE_TARGET_N = -1500.0
#: Largest road patch (ns * ny points) a node may publish: the contract's limit for road/patch (17.6 MB).
PATCH_MAX_POINTS = 200_000
#: sim_node: it starts at 20 m/s and has no drive torque, so its kinetic energy can grow only by the height it lost
#: (brakes, drag and rolling resistance dissipate): v <= (1 + SIM_SPEED_MARGIN) sqrt(v0^2 + 2 g (z0 - z)) + 0.5 m/s.
#: The margin covers the wheels' spin energy handed back to the body (a few per cent of the total).
SIM_SPEED_MARGIN = 0.05
#: Wall-clock bound on any single wait of the harness [s] (DDS delivery, a service answer): generous for a
#: loaded 2-core machine; only a hang reaches it.
WAIT_S = 10.0
#: Road of every baseline feed (the nodes' default road).
ROAD = load_road('uturn')
#: Where the baseline vehicle is [m] and how fast it goes [m/s].
S0, V0 = 20.0, 20.0
SAFETY_CONFIG = Path(__file__).resolve().parents[2] / 'ros2_ws/src/nonplanar_safety/config/safety_node.yaml'
EBD_CONFIG = Path(__file__).resolve().parents[2] / 'ros2_ws/src/nonplanar_safety/config/ebd.yaml'

#: rclpy's own parameters, not fuzzed: use_sim_time false would take a node off the test's clock.
RCLPY_PARAMETERS = frozenset({'use_sim_time', 'start_type_description_service'})

#: Running totals for the session summary (conftest prints them).
COUNTS = {'messages': 0, 'parameter_sets': 0}


# ----------------------------------------------------------------------------- findings


@dataclass
class Finding:
    """One distinct failure: ``node``, ``what`` (crash / silent / out of bounds / no answer), ``where`` (exception
    type and the innermost project frame, or the output and the check) and the first example that showed it."""

    node: str
    what: str
    where: str
    detail: str
    example: str
    count: int = 1

    @property
    def key(self) -> tuple[str, str, str]:
        return self.node, self.what, self.where


def _where(exc: BaseException) -> str:
    """Exception type and the innermost frame in the project's sources (else the innermost frame)."""
    frames = traceback.extract_tb(exc.__traceback__)
    ours = [f for f in frames if 'nonplanar_' in f.filename and '/tests/' not in f.filename]
    f = (ours or frames or [None])[-1]
    loc = '?' if f is None else f'{Path(f.filename).name}:{f.lineno} in {f.name}'
    return f'{type(exc).__name__} at {loc}'


def report(findings: dict) -> str:
    """Readable list of the findings of one test (one paragraph each)."""
    lines = []
    for f in findings.values():
        lines.append(f'- {f.node}: {f.what}: {f.where} (x{f.count})\n    {f.detail}\n    example: {f.example}')
    return '\n'.join(lines)


# ----------------------------------------------------------------------------- baseline inputs


def stamp(msg, t_ns: int):
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(t_ns), NS)
    return msg


def odom_on_road(t_ns: int, s: float = S0, v: float = V0) -> OdometryState:
    """Odometry of the vehicle on the lane centre at station ``s``, heading along the road at ``v``."""
    g = ROAD.geometry(np.array([s]), np.array([0.0]))
    R = g.body_frame(np.array([0.0]))[0]
    return OdometryState(
        stamp_ns=t_ns,
        position=g.p.x[0] + 0.55 * g.normal[0],
        orientation=Rotation.from_matrix(R).as_quat(),
        linear_velocity=(v, 0.0, 0.0),
        angular_velocity=(0.0, 0.0, 0.0),
    )


#: A valid road patch over the baseline vehicle (re-stamped when sent).
PATCH = patch_to_codec(sample_patch(ROAD, 0.0, 160.0, ds=1.0, half_width=3.0, dy=1.0), 0, 'map').to_msg()


def valid_input(key: str, t_ns: int):
    """A valid message of input ``key`` stamped ``t_ns`` (the template every fuzz message starts from)."""
    if key == 'odom':
        return odom_on_road(t_ns).to_msg()
    if key == 'imu':
        return ImuSample(t_ns, (0.0, 0.0, 0.0), (0.0, 0.0, G), orientation=(0.0, 0.0, 0.0, 1.0)).to_msg()
    if key == 'brake_pedal':
        return BrakePedal(t_ns, force=-1000.0, travel=0.05).to_msg()
    if key == 'steering':
        return SteeringCommand(t_ns, 0.0).to_msg()
    if key == 'brake_correction':
        return BrakeCorrection(t_ns, -500.0, -1500.0, -1000.0).to_msg()
    if key == 'wheel_brake_command':
        return WheelBrakeCommand(t_ns, np.array([300.0, 300.0, 150.0, 150.0])).to_msg()
    if key == 'road_patch':
        import copy

        return stamp(copy.deepcopy(PATCH), t_ns)
    raise KeyError(key)


# ----------------------------------------------------------------------------- output checks


def _param(node, name, default=None):
    try:
        return node.get_parameter(name).value
    except Exception:  # a node without that parameter: the default bound
        return default


def check_correction(h, msg) -> str:
    """The target force F1 within 5 m g; the correction F1 - B within 5 m g of undoing the driver's B."""
    c = BrakeCorrection.from_msg(msg)
    bound = FORCE_BOUND_G * min(float(_param(h.node, 'vehicle.mass', MAX_VEHICLE_MASS)), MAX_VEHICLE_MASS) * G
    if abs(c.f1_target) > bound:
        return f'f1_target beyond 5 m g: {c.f1_target:.6g} N (B {c.b_nominal:.6g} N), 5 m g = {bound:.6g} N'
    if abs(c.f1_minus_b) > bound + abs(c.b_nominal):
        return f'f1_minus_b beyond 5 m g + |B|: {c.f1_minus_b:.6g} N (B {c.b_nominal:.6g} N), 5 m g = {bound:.6g} N'
    return ''


def check_profile(h, msg) -> str:
    p = SpeedProfile.from_msg(msg)  # finite, consistent sizes
    if np.any(p.v < -1e-6):
        return f'negative speed in the profile: min v = {p.v.min():.6g} m/s'
    return ''


def check_torques(h, msg) -> str:
    cmd = WheelBrakeCommand.from_msg(msg)  # finite, >= 0
    limits = np.asarray(_param(h.node, 'ebd.torque_limits', [math.inf] * 4), dtype=float)
    over = cmd.torque > limits * (1.0 + 1e-9) + 1e-6
    if np.any(over):
        return f'torques beyond the limits: {cmd.torque.tolist()} N m, limits {limits.tolist()}'
    if np.any(cmd.torque < 0.0):
        return f'negative torque: {cmd.torque.tolist()}'
    # The force given to the allocator is at most twice the request: the tracking feedback is bounded by the
    # correction itself (nonplanar_safety.tracking). On top of |F| r the wheels' spin takes I_w a / r each, and
    # ebd_node refuses 4 I_w / r^2 > m / 2, so that adds at most |F| r / 2. 1 N m: OSQP's tolerance on the force
    # balance is far below it.
    most = 2.0 * -BASELINE_TARGET_N * MAX_WHEEL_RADIUS * 1.5 + 1.0
    if h.baseline_inputs and _param(h.node, 'yaw_moment_target', 0.0) == 0.0 and cmd.torque.sum() > most:
        return (
            f'over-braking: torques {cmd.torque.tolist()} N m sum beyond {most:g} N m, twice the request of '
            f'{-BASELINE_TARGET_N:g} N on a {MAX_WHEEL_RADIUS} m wheel with the spin inertia'
        )
    return ''


def check_patch(h, msg) -> str:
    n = int(msg.height) * int(msg.width)
    if n > PATCH_MAX_POINTS:
        return f'patch too large: {msg.height} x {msg.width} = {n} points > {PATCH_MAX_POINTS}'
    RoadPatch.from_msg(msg)  # finite, strictly increasing grid, the contract's layout
    return ''


def check_steering(h, msg) -> str:
    cmd = SteeringCommand.from_msg(msg)  # finite, |angle| <= 1 rad
    limit = float(_param(h.node, 'steer_max', 1.0))
    if abs(cmd.angle) > limit + 1e-12:
        return f'steering beyond steer_max: {cmd.angle:.6g} rad, steer_max {limit:g}'
    return ''


def check_pedal(h, msg) -> str:
    BrakePedal.from_msg(msg)  # finite, force <= 0, travel in [0, 1]
    return ''


def check_odom(h, msg) -> str:
    o = OdometryState.from_msg(msg)  # finite, unit quaternion
    v, z = float(np.linalg.norm(o.linear_velocity)), float(o.position[2])
    if h.sim_start is None:
        h.sim_start = (v, z)
    v0, z0 = h.sim_start
    bound = (1.0 + SIM_SPEED_MARGIN) * math.sqrt(v0**2 + 2.0 * G * max(0.0, z0 - z)) + 0.5
    if v > bound:
        return (
            f'speed beyond the energy bound: {v:.6g} m/s > {bound:.6g} m/s (from {v0:.4g} m/s, {z0 - z:.4g} m lower; '
            'no drive torque)'
        )
    return ''


def check_imu(h, msg) -> str:
    ImuSample.from_msg(msg)  # finite
    return ''


# ----------------------------------------------------------------------------- node specs


@dataclass(frozen=True)
class NodeSpec:
    """How to run one node under fuzz.

    ``inputs``: the contract keys it subscribes (fuzzed); ``outputs``: key -> check(harness, msg) -> problem ('' =
    ok, a CodecError also counts); ``pulse``: the output that must keep coming; ``period(node)``: its period [s sim];
    ``sim_time``: follows the peer's /clock (else lockstep on the system clock: sim_node).
    """

    name: str
    make: Callable
    args: tuple[str, ...]
    inputs: tuple[str, ...]
    outputs: dict
    pulse: str
    period: Callable
    sim_time: bool = True


def _make_safety(context, namespace, args):
    from nonplanar_safety.nodes.safety_node import SafetyNode

    node = SafetyNode(context=context, namespace=namespace, cli_args=['--ros-args', *args])
    node.trigger_configure()
    node.trigger_activate()
    return node


def _make_ebd(context, namespace, args):
    from nonplanar_safety.nodes.ebd_node import EbdNode

    return EbdNode(context=context, namespace=namespace, cli_args=['--ros-args', *args])


def _make_road_map(context, namespace, args):
    from nonplanar_safety.nodes.road_map_node import RoadMapNode

    return RoadMapNode(context=context, namespace=namespace, cli_args=['--ros-args', *args])


def _make_driver(context, namespace, args):
    from nonplanar_sim_bridge.nodes.driver_node import DriverNode

    return DriverNode(context=context, namespace=namespace, cli_args=['--ros-args', *args])


def _make_sim(context, namespace, args):
    from nonplanar_sim_bridge.nodes.sim_node import SimNode

    return SimNode(context=context, namespace=namespace, cli_args=['--ros-args', *args])


def _rate_period(node):
    return 1.0 / float(_param(node, 'rate_hz', 10.0))


SIM_TIME = ('-p', 'use_sim_time:=true')
SPECS = {
    'safety_node': NodeSpec(
        'safety_node',
        _make_safety,
        ('--params-file', str(SAFETY_CONFIG), *SIM_TIME, '-p', 'sample_window:=0.0'),
        ('odom', 'imu', 'brake_pedal', 'road_patch'),
        {'brake_correction': check_correction, 'speed_profile': check_profile},
        'brake_correction',
        _rate_period,
    ),
    'ebd_node': NodeSpec(
        'ebd_node',
        _make_ebd,
        ('--params-file', str(EBD_CONFIG), *SIM_TIME),
        ('imu', 'brake_pedal', 'brake_correction', 'odom'),
        {'wheel_brake_command': check_torques},
        'wheel_brake_command',
        # a command per IMU sample (every step), else the static-load watchdog within 1.25 imu_timeout
        lambda node: max(STEP, float(_param(node, 'imu_timeout', 0.05))),
    ),
    'road_map_node': NodeSpec(
        'road_map_node',
        _make_road_map,
        (*SIM_TIME, '-p', 'sample_window:=0.0'),
        ('odom',),
        {'road_patch': check_patch, 'road_map': check_patch},
        'road_patch',
        _rate_period,
    ),
    'driver_node': NodeSpec(
        'driver_node',
        _make_driver,
        SIM_TIME,
        ('odom',),
        {'steering': check_steering, 'brake_pedal': check_pedal},
        'steering',
        lambda node: STEP,  # an answer to every valid odometry message (one a step)
    ),
    'sim_node': NodeSpec(
        'sim_node',
        _make_sim,
        # the peer is the driver, the EBD and the planner of the lockstep; the peer's /clock is not the sim's
        ('-p', 'publish_clock:=false', '-p', 'lockstep_correction_period:=0.05', '-p', 'lockstep_timeout:=0.5'),
        ('steering', 'brake_pedal', 'wheel_brake_command', 'brake_correction'),
        {'odom': check_odom, 'imu': check_imu},
        'odom',
        lambda node: 1.0 / float(_param(node, 'publish_rate_hz', 100.0)),
        sim_time=False,
    ),
}


# ----------------------------------------------------------------------------- the harness


@dataclass
class Outputs:
    """What the peer received from the node: per key the count, and the problems found in them."""

    counts: dict = field(default_factory=dict)
    last_stamp_ns: dict = field(default_factory=dict)
    problems: list = field(default_factory=list)


class FuzzHarness:
    """A node of ``spec`` in namespace ``/fuzz_<name>`` plus the peer; see the module docstring."""

    def __init__(self, context, spec: NodeSpec):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self.context = context
        self.spec = spec
        self.namespace = f'/fuzz_{spec.name}'
        self.node = spec.make(context, self.namespace, spec.args)
        self.peer = rclpy.create_node(f'fuzz_peer_{spec.name}', namespace=self.namespace, context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.executor.add_node(self.peer)
        self.errors: list[BaseException] = []
        self.out = Outputs()
        #: every input is the baseline's (the parameter fuzz): the checks may assume its brake request
        self.baseline_inputs = False
        self.sim_t_ns = 0  # sim_node: its time, from its odometry
        self.sim_start = None  # sim_node: (speed, height) in its first odometry
        keys = (*spec.inputs, *(() if not spec.sim_time else ('clock',)))
        self.pubs = {k: self.peer.create_publisher(TOPICS[k].msg_type, TOPICS[k].name, TOPICS[k].qos) for k in keys}
        self.subs = [
            self.peer.create_subscription(
                TOPICS[k].msg_type, TOPICS[k].name, lambda m, k=k, c=check: self._on_output(k, c, m), TOPICS[k].qos
            )
            for k, check in spec.outputs.items()
        ]
        self.t_ns = round(T0 * NS)
        self.set_client = self.peer.create_client(
            SetParameters, f'{self.node.get_fully_qualified_name()}/set_parameters'
        )
        ok = self.spin_until(
            lambda: (
                all(p.get_subscription_count() > 0 for p in self.pubs.values())
                and all(s.get_publisher_count() > 0 for s in self.subs)
                and self.set_client.service_is_ready()
            )
        )
        assert ok, f'{spec.name} did not match the fuzz peer within {WAIT_S} s'
        names = self.node.list_parameters([], 0).names
        self.originals = {n: self.node.get_parameter(n) for n in names if n not in RCLPY_PARAMETERS}

    # ------------------------------------------------------------------ spinning
    def spin_once(self, timeout_s: float = 0.0) -> None:
        """``executor.spin_once``; an exception out of a callback (the node's) is recorded, not raised."""
        try:
            self.executor.spin_once(timeout_sec=timeout_s)
        except Exception as exc:  # every exception is a finding
            self.errors.append(exc)

    def spin_until(self, predicate, timeout_s: float = WAIT_S, step_s: float = 0.01) -> bool:
        deadline = time.monotonic() + timeout_s
        while not predicate():
            if time.monotonic() > deadline:
                return False
            self.spin_once(step_s)
        return True

    def drain(self, n: int = 30) -> None:
        for _ in range(n):
            self.spin_once(0.0)

    def _on_output(self, key, check, msg) -> None:
        self.out.counts[key] = self.out.counts.get(key, 0) + 1
        try:
            problem = check(self, msg)
        except (CodecError, ValueError) as exc:
            problem = f'invalid output ({str(exc).split(":")[0]}): {exc}'
        if problem:
            self.out.problems.append((key, problem))
        stamp_ns = msg.header.stamp.sec * NS + msg.header.stamp.nanosec if hasattr(msg, 'header') else None
        self.out.last_stamp_ns[key] = stamp_ns
        if key == 'odom' and not self.spec.sim_time and stamp_ns is not None:
            self.sim_t_ns = max(self.sim_t_ns, stamp_ns)

    # ------------------------------------------------------------------ feeding
    def deliver(self, key: str, msg) -> None:
        """Publish ``msg`` on ``key`` and wait until the node's reader has it (reliable QoS: acknowledged), then
        run the callbacks that are ready."""
        from rclpy.duration import Duration

        COUNTS['messages'] += 1
        self.pubs[key].publish(msg)
        self.pubs[key].wait_for_all_acked(Duration(seconds=WAIT_S))
        self.drain()

    def baseline(self, t_ns: int, skip: str | None = None) -> None:
        """Valid inputs for sim time ``t_ns`` on every input topic but ``skip`` (the patch every 4th step)."""
        for key in self.spec.inputs:
            if key == skip or (key == 'road_patch' and (t_ns // round(STEP * NS)) % 4):
                continue
            self.pubs[key].publish(valid_input(key, t_ns))

    def advance(self, seconds: float, skip: str | None = None) -> None:
        """Advance time by ``seconds`` with the baseline inputs (not ``skip``) every step."""
        if not self.spec.sim_time:
            self._lockstep(round(seconds / self.spec.period(self.node)), skip)
            return
        for _ in range(max(1, round(seconds / STEP))):
            self.t_ns += round(STEP * NS)
            self.baseline(self.t_ns, skip)
            self.pubs['clock'].publish(ClockTime(self.t_ns).to_msg())
            target = self.t_ns
            self.spin_until(lambda target=target: self.node.get_clock().now().nanoseconds >= target)
            self.drain()

    def _lockstep(self, periods: int, skip: str | None) -> None:
        """sim_node: answer ``periods`` of its periods (all inputs stamped with its time)."""
        for _ in range(max(1, periods)):
            t = self.sim_t_ns
            self.baseline(t, skip)
            self.spin_until(lambda t=t: self.sim_t_ns > t)

    def now_ns(self) -> int:
        return self.t_ns if self.spec.sim_time else self.sim_t_ns

    # ------------------------------------------------------------------ parameters
    def set_parameters(self, params) -> object:
        """Send ``params`` (rcl_interfaces Parameter messages) through the node's SetParameters service; the
        response, or None if none came within WAIT_S."""
        COUNTS['parameter_sets'] += 1
        future = self.set_client.call_async(SetParameters.Request(parameters=list(params)))
        self.spin_until(future.done)
        return future.result() if future.done() else None

    def restore_parameters(self) -> None:
        """Set every changed parameter back to its value at start-up (in-process, one atomic set)."""
        changed = [
            p
            for name, p in self.originals.items()
            if self.node.has_parameter(name) and self.node.get_parameter(name).value != p.value
        ]
        if changed:
            result = self.node.set_parameters_atomically(changed)
            assert result.successful, f'could not restore the parameters: {result.reason}'

    # ------------------------------------------------------------------ checks
    def mark(self):
        """State before an example: (pulse count, errors, problems)."""
        return self.out.counts.get(self.spec.pulse, 0), len(self.errors), len(self.out.problems)

    def close(self) -> None:
        self.executor.shutdown()
        self.peer.destroy_node()
        self.node.destroy_node()


class Session:
    """The harness of one node for a test, rebuilt when an example left the node unusable; the findings so far."""

    def __init__(self, context, name: str, baseline_inputs: bool = False):
        self.context = context
        self.spec = SPECS[name]
        self.baseline_inputs = baseline_inputs
        self.h = self._harness()
        self.findings: dict = {}
        self.warm_up()

    def warm_up(self) -> None:
        h = self.h
        h.advance(4 * max(h.spec.period(h.node), STEP))
        assert not h.errors, f'{h.spec.name} raised on valid input: {h.errors[0]!r}'
        assert h.out.counts.get(h.spec.pulse, 0) > 0, f'{h.spec.name}: no {h.spec.pulse} on valid input'
        assert not h.out.problems, f'{h.spec.name}: bad output on valid input: {h.out.problems[0]}'

    def record(self, what: str, where: str, detail: str, example: str) -> None:
        f = Finding(self.spec.name, what, where, detail, example)
        if f.key in self.findings:
            self.findings[f.key].count += 1
            if len(example) < len(self.findings[f.key].example):  # keep the shortest example
                self.findings[f.key].example = example
        else:
            self.findings[f.key] = f

    def check(self, before, example: str, skip: str | None = None) -> bool:
        """After an example sent at ``before`` (:meth:`FuzzHarness.mark`): advance two of the node's periods with
        the baseline inputs (none on ``skip`` in the first: the fuzzed message stays the latest of its topic while
        the node uses it), plus a step; record every exception, missing pulse and output problem. True if all is
        well."""
        h = self.h
        pulses0, n_err, n_prob = before
        period = h.spec.period(h.node)
        window_s = 2 * period + STEP
        h.advance(period, skip=skip)
        h.advance(period + STEP)
        ok = True
        for exc in h.errors[n_err:]:
            self.record('crash (exception out of a callback)', _where(exc), f'{type(exc).__name__}: {exc}', example)
            ok = False
        for key, problem in h.out.problems[n_prob:]:
            self.record(f'out of bounds on {key}', problem.split(': ')[0][:80], problem[:300], example)
            ok = False
        if h.out.counts.get(h.spec.pulse, 0) <= pulses0:
            self.record(
                f'silent: no {h.spec.pulse}',
                f'within {window_s:g} s',
                f'no new {h.spec.pulse} within {window_s:g} s (sim time) of the example',
                example,
            )
            ok = False
        return ok

    def recover(self) -> None:
        """Parameters back to their start-up values, valid inputs for 2 periods; a node that still fails is rebuilt
        (a failing example must not decide the next one)."""
        h = self.h
        try:
            h.restore_parameters()
        except Exception:  # a node that cannot even restore: rebuilt below
            h.errors.append(RuntimeError('restore failed'))
        before = h.mark()
        h.advance(2 * max(h.spec.period(h.node), STEP))
        if h.mark()[1:] == before[1:] and h.out.counts.get(h.spec.pulse, 0) > before[0]:
            return
        h.close()
        self.h = self._harness()
        self.warm_up()

    def _harness(self) -> FuzzHarness:
        h = FuzzHarness(self.context, self.spec)
        h.baseline_inputs = self.baseline_inputs
        return h

    def close(self) -> None:
        self.h.close()


class TimeBox:
    """How many times a ``@given`` test runs: once (``budget_s`` None: the fuzz_ci profile's examples), or in rounds
    until ``budget_s`` of wall time is used (the ``fuzz`` profile; each round draws new random examples). An example
    started after the time is up returns at once (:meth:`expired`)."""

    def __init__(self, budget_s: float | None):
        self.budget_s = budget_s
        self._deadline = None if budget_s is None else time.monotonic() + budget_s
        self.rounds = 0

    def expired(self) -> bool:
        return self._deadline is not None and time.monotonic() > self._deadline

    def run(self, test) -> None:
        while True:
            test()
            self.rounds += 1
            if self._deadline is None or self.expired():
                return
