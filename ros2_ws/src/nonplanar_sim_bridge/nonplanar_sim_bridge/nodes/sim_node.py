"""sim_node: the vehicle simulator as a ROS node, and the time source of the graph.

Publishes (contract topics): ``odom`` (pose of the CoM in map, twist in base_link), ``imu`` (proper
acceleration and gyro in base_link), ``/clock`` (the simulation time), and ground truth for evaluation: ``sim/wheels``
(slip, spin, load), ``sim/tire_forces``, ``sim/state`` (s, y, theta_s, sideslip, ... on the road) and
``sim/events`` (latched: every loss of control so far with its sim time). All stamps are sim time.
The node itself runs on the system clock (``use_sim_time`` must stay false: it *is* the time source).

Odometry and IMU go through a :class:`~nonplanar_sim_bridge.sensors.SensorModel` (Gaussian noise and constant
bias, seeded: runs repeat exactly; off by default); their covariance fields carry the configured variances
(odom pose: position_std^2 on x, y, z and heading_std^2 on the rotation about z; odom twist: velocity_std^2 and
gyro_std^2, the odometry's angular velocity being the gyro's reading; imu: accel_std^2, gyro_std^2), all 0 with the
noise off. The ground-truth topics are never noisy.

Plant parameters beside ``sim_config``: ``mu`` replaces its vehicle.mu; ``brake_tau``, ``brake_rate``,
``mu_profile``, the noise parameters (``imu_*``, ``odom_*``) and ``imu_seed`` replace the sim_config value of the
same meaning when they are set (non-zero / non-empty) and leave it otherwise.

Subscribes ``driver/steering``, ``driver/brake_pedal``, ``ebd/brake_command`` and (for the lockstep only)
``safety/brake_correction``. Brake torque per wheel:
the EBD's command while it is fresh (age <= ``brake_command_timeout`` in sim time); otherwise (no EBD
running, or it stopped) the pedal force split by static load (:func:`brake_torques_from_force`), so the
simulator runs without the EBD; with neither, no braking. Steering holds the last valid command (0
before the first). There is no drive-torque input: the car coasts (drag and rolling slow it).

Modes:
* ``realtime``: a wall-rate timer advances sim time at the real-time rate, one output period per tick
  (catching up at most ``MAX_CATCH_UP`` periods; if it falls further behind it re-bases and reports WARN).
* ``lockstep``: publish the outputs for sim time t, wait until a steering command (and a pedal, when a
  pedal publisher exists; and, with ``lockstep_wait_for_brake``, an EBD brake command) stamped >= t has
  arrived, then advance the physics by
  one output period (1 / publish_rate_hz, e.g. 10 steps of 1 ms). If the answer does not come within
  ``lockstep_timeout`` (wall) it advances anyway with a WARN diagnostic: it never hangs. Before the first
  step it waits (at most ``lockstep_startup_timeout``) until a steering publisher is matched, so a run
  does not start before its driver exists (and ``lockstep_start_subscribers`` odom subscribers: e.g. a
  recorder). With an EBD in the loop set ``lockstep_wait_for_brake``: otherwise a period may start with
  the EBD's previous command, depending on arrival order. Given the same inputs the run is deterministic.
  With ``lockstep_correction_period`` > 0 the safety planner is in the lockstep too, from its first
  correction on: the simulator does not advance from t while the latest ``safety/brake_correction`` is
  older than a planner period plus ``lockstep_correction_latency`` (t - stamp >= period + latency). The
  planner runs on the simulator's /clock at that period, so its correction for the tick t_k is in before
  the outputs of t_k + latency + one period go out, however loaded the machine is: the latency is its
  computation delay in sim time, bounded as a real planner's is (default one output period, 10 ms; with 0
  the loop would wait out every planner cycle). demo_graph has the EBD take each correction that much
  later (``correction_delay``), so the command does not depend on when it arrived. Waiting only from the
  first correction on is deliberate: a first correction published before the planner's writer has matched
  the simulator's reader is lost, and waiting for it would cost a timeout in every other run. A planner
  that stops answering (lifecycle deactivated, crashed) costs one ``lockstep_timeout``: the lockstep then
  goes on without it (WARN) until its next correction. The period must be the planner's (``rate_hz`` of
  safety_node); demo_graph sets both.

Fail-safe: invalid input messages (NaN, wrong sizes, names) are rejected by the codecs, never reach the
physics, and give a WARN diagnostic; if the physics diverges (``SimDivergedError``) the node stops
stepping, reports ERROR and stays alive (its outputs stop, which every consumer detects as stale).
With ``duration`` > 0 it stops stepping at that sim time, and with ``stop_at_road_end`` once the vehicle's station
reaches the road's end (s >= the road's s_max; whichever comes first); then it re-publishes ``sim/events``
(latched, stamped with the final time) and, if ``exit_on_done``, shuts its context down (the process exits with
code 0).
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass

import numpy as np
from rclpy.duration import Duration
from rclpy.exceptions import InvalidParameterValueException
from rclpy.node import Node

from nonplanar_msgs_py import (
    BrakeCorrection,
    BrakePedal,
    ClockTime,
    DiagnosticEntry,
    ImuSample,
    LossOfControlEntry,
    LossOfControlReport,
    OdometryState,
    SteeringCommand,
    TireForces,
    VehicleGroundTruth,
    WheelBrakeCommand,
    WheelGroundTruth,
)
from nonplanar_safety.nodes.diagnostics import diagnostics_publisher, publish_diagnostics
from nonplanar_safety.nodes.endpoints import LeanEventsMixin, contract_publisher, contract_subscription
from nonplanar_safety.nodes.guard import GuardedCallbacksMixin, fault_entry
from nonplanar_safety.nodes.input_monitor import InputMonitor
from nonplanar_safety.nodes.parameters import HARDWARE_ID_PARAM, ParameterSet, ParamSpec
from nonplanar_safety.nodes.runtime import run_node
from nonplanar_safety.road import Road
from nonplanar_safety.vehicle import VehicleParams

from ..driver import brake_torques_from_force
from ..loc import LocParams
from ..model import Inputs, SimError, Simulator, State
from ..params import MAX_BRAKE_RATE, MAX_BRAKE_TAU, SimParams
from ..scenario import cached_config, cached_road
from ..sensors import (
    MAX_ACCEL_STD,
    MAX_GYRO_STD,
    MAX_HEADING_STD,
    MAX_POSITION_STD,
    MAX_SEED,
    MAX_VELOCITY_STD,
    SensorModel,
    SensorNoise,
)

MODES = ('realtime', 'lockstep')
#: realtime mode: largest number of output periods one timer tick may catch up.
MAX_CATCH_UP = 5
_NS = 1_000_000_000

PARAMS = (
    ParamSpec(
        'road',
        'uturn',
        'Built-in road name (straight, flat_turn, banked_turn, crest, uturn) or road YAML path',
        read_only=True,
    ),
    ParamSpec('road_params', '', "Road parameter overrides 'key=value' separated by spaces", read_only=True),
    ParamSpec(
        'sim_config',
        '',
        "Simulator YAML (vehicle, sim, tire, loc sections); '' = the package's config/sim.yaml",
        read_only=True,
    ),
    ParamSpec('mu', 1.0, 'Road adherence (overrides vehicle.mu of sim_config) [1]', 0.01, 3.0, read_only=True),
    ParamSpec(
        'initial_speed', 20.0, 'Initial speed along body x, wheels free rolling [m/s]', 0.0, 100.0, read_only=True
    ),
    ParamSpec(
        'initial_s', 0.0, 'Initial station on the road [m] (inside the road; at most 1000 km)', 0.0, 1e6, read_only=True
    ),
    ParamSpec('initial_y', 0.0, 'Initial lateral offset, left positive [m]', -50.0, 50.0, read_only=True),
    ParamSpec('mode', 'lockstep', 'realtime | lockstep', choices=MODES, read_only=True),
    ParamSpec('dt', 0.001, 'Physics integration step [s] (0 < dt <= 0.002)', 1e-5, 0.002, read_only=True),
    ParamSpec(
        'publish_rate_hz',
        100.0,
        'Rate of odom/imu/ground truth/clock in sim time [Hz]; its period (a multiple of dt) is the lockstep period',
        1.0,
        1000.0,
        read_only=True,
    ),
    ParamSpec('publish_clock', True, 'Publish /clock (the simulation time)'),
    ParamSpec(
        'brake_tau',
        0.0,
        "Brake actuator first-order lag [s] (e.g. 0.12); 0 = sim_config's sim.brake_tau",
        0.0,
        MAX_BRAKE_TAU,
        read_only=True,
    ),
    ParamSpec(
        'brake_rate',
        0.0,
        "Brake torque rate limit [N m/s]; 0 = sim_config's sim.brake_rate",
        0.0,
        MAX_BRAKE_RATE,
        read_only=True,
    ),
    ParamSpec(
        'mu_profile',
        '',
        'Road adherence by station: s_start s_end mu triples [m m 1], e.g. "120 160 0.3" (a wet patch; each tire '
        "uses the mu at its station, the vehicle's mu elsewhere); '' = sim_config's sim.mu_profile",
        read_only=True,
    ),
    ParamSpec(
        'imu_accel_noise_std',
        0.0,
        "Accelerometer white noise std per axis [m/s^2]; 0 = sim_config's sim.sensor_noise",
        0.0,
        MAX_ACCEL_STD,
    ),
    ParamSpec('imu_gyro_noise_std', 0.0, "Gyro white noise std per axis [rad/s]; 0 = sim_config's", 0.0, MAX_GYRO_STD),
    ParamSpec(
        'imu_accel_bias',
        [0.0, 0.0, 0.0],
        "Accelerometer constant bias x, y, z in base_link [m/s^2]; all 0 = sim_config's",
    ),
    ParamSpec(
        'imu_gyro_bias', [0.0, 0.0, 0.0], "Gyro constant bias x, y, z in base_link [rad/s]; all 0 = sim_config's"
    ),
    ParamSpec(
        'odom_position_noise_std',
        0.0,
        "Odometry position white noise std per world axis [m]; 0 = sim_config's",
        0.0,
        MAX_POSITION_STD,
        read_only=True,
    ),
    ParamSpec(
        'odom_velocity_noise_std',
        0.0,
        "Odometry velocity white noise std per body axis [m/s]; 0 = sim_config's",
        0.0,
        MAX_VELOCITY_STD,
        read_only=True,
    ),
    ParamSpec(
        'odom_heading_noise_std',
        0.0,
        "Odometry heading (yaw about the world vertical) white noise std [rad]; 0 = sim_config's",
        0.0,
        MAX_HEADING_STD,
        read_only=True,
    ),
    ParamSpec(
        'imu_seed',
        0,
        "Seed of the sensor noise generator, IMU and odometry (deterministic runs); 0 = sim_config's sim.seed",
        0,
        MAX_SEED,
        read_only=True,
    ),
    ParamSpec(
        'lockstep_timeout',
        0.5,
        'Lockstep: advance anyway (WARN) after this long without an answer [s wall]',
        1e-3,
        60.0,
    ),
    ParamSpec('lockstep_wait_for_brake', False, 'Lockstep: also wait for an ebd/brake_command stamped >= t'),
    ParamSpec(
        'lockstep_correction_period',
        0.0,
        "Lockstep: the safety planner's period (1 / its rate_hz) [s sim]; > 0: once the planner has answered, "
        'do not advance from t while its latest correction is this period + the latency old; 0 = not waited for',
        0.0,
        10.0,
        read_only=True,
    ),
    ParamSpec(
        'lockstep_correction_latency',
        0.01,
        "Lockstep: sim time the planner's correction for its tick t_k may take: the simulator does not advance "
        'from t_k + this without it [s sim]',
        0.0,
        10.0,
        read_only=True,
    ),
    ParamSpec(
        'lockstep_startup_timeout',
        10.0,
        'Lockstep: wait at most this long for a steering publisher before the first step [s wall]',
        0.0,
        600.0,
    ),
    ParamSpec(
        'lockstep_start_subscribers',
        1,
        'Lockstep: before the first step wait for this many subscribers of odom and of /clock (driver, safety, '
        'recorder ...)',
        0,
        100,
    ),
    ParamSpec(
        'lockstep_start_state_subscribers',
        0,
        'Lockstep: before the first step also wait for this many subscribers of sim/state (a recorder of the '
        'outcome: the ground truth is published only to matched readers, and a short run can end before a late one '
        'matches)',
        0,
        100,
    ),
    ParamSpec(
        'brake_command_timeout',
        0.1,
        'EBD command / pedal older than this (sim time) is stale: EBD -> pedal split -> no braking [s]',
        1e-3,
        10.0,
    ),
    ParamSpec(
        'duration',
        0.0,
        'Stop stepping at this sim time [s]; 0 = no end by time (see stop_at_road_end); at most 10 days',
        0.0,
        864_000.0,
    ),
    ParamSpec(
        'stop_at_road_end',
        False,
        "Stop stepping once the vehicle's station reaches the road's end (s >= the road's s_max), as at duration",
    ),
    ParamSpec('exit_on_done', False, "Exit the process when the run is done (duration or the road's end reached)"),
    ParamSpec('diagnostics_period', 1.0, 'Diagnostics publication period [s sim time]', 0.01, 60.0),
    HARDWARE_ID_PARAM,
)


@dataclass(frozen=True)
class SimNodeConfig:
    """Validated sim_node configuration (SI)."""

    road: Road
    vehicle: VehicleParams
    sim: SimParams
    loc: LocParams
    initial_speed: float
    initial_s: float
    initial_y: float
    mode: str
    dt: float
    steps_per_period: int
    publish_clock: bool
    lockstep_timeout: float
    wait_for_brake: bool
    correction_period_ns: int
    correction_latency_ns: int
    startup_timeout: float
    start_subscribers: int
    start_state_subscribers: int
    brake_timeout: float
    duration: float
    stop_at_road_end: bool
    exit_on_done: bool
    diagnostics_period: float


def _vec3(name: str, value) -> tuple:
    vals = tuple(float(v) for v in value)
    if len(vals) != 3 or not all(math.isfinite(v) for v in vals):
        raise ValueError(f'{name}: expected 3 finite numbers (x, y, z), got {list(value)}')
    return vals


def _mu_profile(text: str) -> tuple | None:
    """(s_start, s_end, mu) triples of the ``mu_profile`` parameter (numbers separated by spaces or commas);
    None for ''."""
    tokens = text.replace(',', ' ').split()
    if not tokens:
        return None
    try:
        values = [float(t) for t in tokens]
    except ValueError:
        raise ValueError(f'mu_profile: expected numbers s_start s_end mu ..., got {text[:80]!r}') from None
    if len(values) % 3:
        raise ValueError(f'mu_profile: expected s_start s_end mu triples, got {len(values)} numbers')
    return tuple(tuple(values[k : k + 3]) for k in range(0, len(values), 3))


def _sensor_noise(v: dict, base: SensorNoise) -> SensorNoise:
    """The node's sensor noise: each parameter that is set (non-zero) replaces the field of ``base``."""
    fields = {
        'accel_std': float(v['imu_accel_noise_std']),
        'gyro_std': float(v['imu_gyro_noise_std']),
        'accel_bias': _vec3('imu_accel_bias', v['imu_accel_bias']),
        'gyro_bias': _vec3('imu_gyro_bias', v['imu_gyro_bias']),
        'position_std': float(v['odom_position_noise_std']),
        'velocity_std': float(v['odom_velocity_noise_std']),
        'heading_std': float(v['odom_heading_noise_std']),
    }
    set_fields = {k: x for k, x in fields.items() if (any(x) if isinstance(x, tuple) else x != 0.0)}
    try:
        return dataclasses.replace(base, **set_fields)
    except ValueError as exc:
        raise ValueError(f'sensor noise parameters: {exc}') from None


def build_config(v: dict) -> SimNodeConfig:
    """SimNodeConfig from parameter values; raises ValueError (RoadError, SimParamsError, ...) naming the field."""
    road = cached_road(v['road'], v['road_params'])
    vehicle, sim, _driver, loc = cached_config(v['sim_config'])
    vehicle = vehicle.replace(mu=v['mu'])
    dt = float(v['dt'])
    plant = {'dt': dt, 'sensor_noise': _sensor_noise(v, sim.sensor_noise)}
    if v['brake_tau'] > 0.0:
        plant['brake_tau'] = float(v['brake_tau'])
    if v['brake_rate'] > 0.0:
        plant['brake_rate'] = float(v['brake_rate'])
    if v['imu_seed'] > 0:
        plant['seed'] = int(v['imu_seed'])
    profile = _mu_profile(v['mu_profile'])
    if profile is not None:
        plant['mu_profile'] = profile
    sim = sim.replace(**plant)
    period = 1.0 / v['publish_rate_hz']
    n = round(period / dt)
    if n < 1 or abs(n * dt - period) > 1e-9 * max(1.0, period):
        raise ValueError(f'publish_rate_hz: the period {period:g} s must be a whole multiple of dt = {dt:g} s')
    if round(dt * _NS) * n != round(period * _NS):
        raise ValueError(f'dt: {dt:g} s must be a whole number of nanoseconds per output period')
    if not road.s_min <= v['initial_s'] < road.s_max:
        raise ValueError(f'initial_s: {v["initial_s"]} m is outside the road [{road.s_min}, {road.s_max})')
    if abs(v['initial_y']) >= road.half_width:
        raise ValueError(f'initial_y: |{v["initial_y"]}| m is beyond the road half width {road.half_width} m')
    return SimNodeConfig(
        road=road,
        vehicle=vehicle,
        sim=sim,
        loc=loc,
        initial_speed=float(v['initial_speed']),
        initial_s=float(v['initial_s']),
        initial_y=float(v['initial_y']),
        mode=v['mode'],
        dt=dt,
        steps_per_period=n,
        publish_clock=bool(v['publish_clock']),
        lockstep_timeout=float(v['lockstep_timeout']),
        wait_for_brake=bool(v['lockstep_wait_for_brake']),
        correction_period_ns=round(float(v['lockstep_correction_period']) * _NS),
        correction_latency_ns=round(float(v['lockstep_correction_latency']) * _NS),
        startup_timeout=float(v['lockstep_startup_timeout']),
        start_subscribers=int(v['lockstep_start_subscribers']),
        start_state_subscribers=int(v['lockstep_start_state_subscribers']),
        brake_timeout=float(v['brake_command_timeout']),
        duration=float(v['duration']),
        stop_at_road_end=bool(v['stop_at_road_end']),
        exit_on_done=bool(v['exit_on_done']),
        diagnostics_period=float(v['diagnostics_period']),
    )


class SimNode(GuardedCallbacksMixin, LeanEventsMixin, Node):
    """The simulator node (see the module docstring). ``sim`` is the :class:`Simulator`; ``t_ns`` the sim time."""

    def __init__(self, **kwargs):
        super().__init__('sim_node', **kwargs)
        if self.get_parameter('use_sim_time').value:
            raise ValueError('use_sim_time: sim_node is the time source and runs on the system clock; set it false')
        try:
            self.params = ParameterSet(self, PARAMS, build_config, on_change=self._on_params)
        except InvalidParameterValueException as exc:  # out of a descriptor's range at start-up
            raise ValueError(str(exc)) from None
        cfg = self.cfg = self.params.config
        state = State.rolling(
            s=cfg.initial_s, y=cfg.initial_y, speed=cfg.initial_speed, wheel_radius=cfg.sim.wheel_radius
        )
        self.sim = Simulator(cfg.road, cfg.vehicle, cfg.sim, state, cfg.loc)
        self.sensors = SensorModel(cfg.sim.sensor_noise, cfg.sim.seed)
        self._dt_ns = round(cfg.dt * _NS)
        self.steps = 0  # physics steps taken; sim time = steps * dt exactly
        self.periods = 0
        self.status = 'starting' if cfg.mode == 'lockstep' else 'running'
        self.done_reason = ''  #: why the run is over (status 'done')
        self.error = ''
        self.lockstep_timeouts = 0
        self.lockstep_answered = 0
        self.brake_source = 'none'
        self._last_diag_ns = -(1 << 62)
        self._n_events = -1
        self._behind = 0

        self._diag_pub = diagnostics_publisher(self)
        self._pubs = {}
        for key in ('odom', 'imu', 'clock', 'sim_wheels', 'sim_tire_forces', 'sim_state', 'sim_events'):
            self._pubs[key] = contract_publisher(self, key)
        timeout = cfg.brake_timeout
        self.inputs = {
            'steering': InputMonitor('steering', SteeringCommand.from_msg, timeout),
            'brake_pedal': InputMonitor('brake_pedal', BrakePedal.from_msg, timeout),
            'wheel_brake_command': InputMonitor('ebd/brake_command', WheelBrakeCommand.from_msg, timeout),
            'brake_correction': InputMonitor('safety/brake_correction', BrakeCorrection.from_msg, timeout),
        }
        #: the planner answers the lockstep (from its first correction until it misses one, see the docstring)
        self.planner_in_lockstep = False
        self.planner_dropouts = 0
        self._subs = {}
        for key, monitor in self.inputs.items():
            if key == 'brake_correction' and cfg.correction_period_ns == 0:
                continue  # only the lockstep reads the planner's output
            self._subs[key] = contract_subscription(self, key, lambda msg, m=monitor: self._on_input(m, msg))
        self._publish_events(force=True)
        self._wall0 = self._run_wall0 = time.monotonic()  # node start; first step
        self._waiting_since = self._wall0
        if cfg.mode == 'realtime':
            self._publish_outputs()
            self._timer = self.create_timer(cfg.steps_per_period * cfg.dt, self._on_realtime_tick)
        else:
            self._timer = self.create_timer(min(0.02, cfg.lockstep_timeout / 4.0), self._on_lockstep_tick)
        self.get_logger().info(
            f'road {cfg.road.name!r}, {cfg.mode} mode, dt {cfg.dt * 1e3:g} ms, outputs every '
            f'{cfg.steps_per_period} steps, v0 {cfg.initial_speed:g} m/s at s {cfg.initial_s:g} m'
        )

    # ------------------------------------------------------------------ properties
    @property
    def t_ns(self) -> int:
        """Current sim time [ns] (exact: steps x dt)."""
        return self.steps * self._dt_ns

    def _on_params(self, cfg: SimNodeConfig) -> None:
        self.cfg = cfg
        self.sensors.noise = cfg.sim.sensor_noise  # the generator goes on with its stream
        for monitor in self.inputs.values():
            monitor.timeout = cfg.brake_timeout

    # ------------------------------------------------------------------ inputs
    def _on_input(self, monitor: InputMonitor, msg) -> None:
        rejected = monitor.rejected
        monitor.on_msg(msg)
        if monitor.rejected != rejected:
            self.get_logger().warn(f'{monitor.name}: {monitor.last_error}', throttle_duration_sec=1.0)
            self._publish_diagnostics()
            return
        if monitor is self.inputs['brake_correction'] and self.cfg.correction_period_ns > 0:
            self.planner_in_lockstep = True
        if self.status == 'waiting' and self._answered():
            self.lockstep_answered += 1
            self._advance_and_publish()

    def _answered(self) -> bool:
        return not self._missing_answers()

    def _missing_answers(self) -> list[str]:
        """The inputs that the lockstep still waits for at the current sim time (empty: advance)."""
        t, missing = self.t_ns, []
        steer = self.inputs['steering'].stamp_ns
        if steer is None or steer < t:
            missing.append('steering')
        # a driver that publishes a pedal answers with both: wait for it too, or the pedal used for this
        # period would depend on which message the executor takes first
        if self._subs['brake_pedal'].get_publisher_count() > 0:
            pedal = self.inputs['brake_pedal'].stamp_ns
            if pedal is None or pedal < t:
                missing.append('brake_pedal')
        if self.cfg.wait_for_brake:
            brake = self.inputs['wheel_brake_command'].stamp_ns
            if brake is None or brake < t:
                missing.append('ebd/brake_command')
        if self.planner_in_lockstep:
            # the planner owes a correction once its latest is a planner period (plus its allowed latency) old
            age = t - self.inputs['brake_correction'].stamp_ns
            if age >= self.cfg.correction_period_ns + self.cfg.correction_latency_ns:
                missing.append('safety/brake_correction')
        return missing

    def _actuator_inputs(self) -> Inputs:
        """Inputs for the next period from the latest valid commands (see the module docstring)."""
        t, cfg = self.t_ns, self.cfg
        ebd = self.inputs['wheel_brake_command']
        pedal = self.inputs['brake_pedal']
        steer = self.inputs['steering']
        ebd_age, pedal_age = ebd.age(t), pedal.age(t)
        if ebd.value is not None and ebd_age is not None and -cfg.brake_timeout <= ebd_age <= cfg.brake_timeout:
            self.brake_source = 'ebd'
            torque = tuple(float(x) for x in ebd.value.torque)
        elif pedal.value is not None and pedal_age is not None and -cfg.brake_timeout <= pedal_age <= cfg.brake_timeout:
            self.brake_source = 'pedal'
            torque = tuple(brake_torques_from_force(pedal.value.force, cfg.vehicle, cfg.sim))
        else:
            self.brake_source = 'none'
            torque = (0.0, 0.0, 0.0, 0.0)
        angle = steer.value.angle if steer.value is not None else 0.0
        return Inputs(steer=angle, brake_torque=torque)

    # ------------------------------------------------------------------ stepping
    def _duration_reached(self) -> bool:
        return self.cfg.duration > 0.0 and self.t_ns >= round(self.cfg.duration * _NS)

    def _road_end_reached(self) -> bool:
        return self.cfg.stop_at_road_end and self.sim.state.s >= self.cfg.road.s_max

    def _done(self) -> bool:
        """The run is over: ``duration`` reached, or with ``stop_at_road_end`` the road's end."""
        return self._duration_reached() or self._road_end_reached()

    def _done_reason(self) -> str:
        if self._duration_reached():
            return 'duration reached'
        return f"road's end reached (s {self.sim.state.s:.2f} m >= {self.cfg.road.s_max:g} m)"

    def _advance(self) -> bool:
        """Advance one output period; False if the run is over or the physics failed."""
        if self.status in ('done', 'diverged'):
            return False
        if self._done():
            self._finish()
            return False
        inputs = self._actuator_inputs()
        cfg = self.cfg
        try:
            for _ in range(cfg.steps_per_period):
                self.sim.step(cfg.dt, inputs)
                self.steps += 1
        except SimError as exc:
            self.status = 'diverged'
            self.error = str(exc)
            self.get_logger().error(f'simulation stopped: {exc}')
            self._publish_diagnostics()
            return False
        self.periods += 1
        return True

    def _advance_and_publish(self) -> None:
        if self._advance():
            self._publish_outputs()
            if self.status not in ('done', 'diverged') and self._done():
                self._finish()

    def _finish(self) -> None:
        if self.status != 'done':
            self.status = 'done'
            self.done_reason = self._done_reason()
            wall = time.monotonic() - self._run_wall0
            self.get_logger().info(
                f'{self.done_reason} at sim time {self.t_ns * 1e-9:.3f} s after {wall:.3f} s wall: '
                f'real-time factor {self.t_ns * 1e-9 / max(wall, 1e-9):.2f} '
                f'({self.lockstep_timeouts} lockstep timeouts)'
            )
            self._publish_diagnostics()
            self._publish_events(force=True)  # latched, stamped with the final sim time
        if self.cfg.exit_on_done:
            # reliable topics: let the last samples reach their readers before the process goes (bounded)
            for key in ('odom', 'sim_state', 'sim_events', 'clock'):
                self._pubs[key].wait_for_all_acked(Duration(seconds=1.0))
            # end the process as an external shutdown does: every executor returns from spinning and the
            # node's main tears down (an exception out of a callback would be reported as a failure by some)
            self.context.try_shutdown()

    def _on_lockstep_tick(self) -> None:
        now = time.monotonic()
        cfg = self.cfg
        if self.status == 'starting':
            ready = (
                self._subs['steering'].get_publisher_count() > 0
                and self._pubs['odom'].get_subscription_count() >= cfg.start_subscribers
                # Every sim-time node subscribes /clock too; matched separately, so wait for both.
                and (not cfg.publish_clock or self._pubs['clock'].get_subscription_count() >= cfg.start_subscribers)
                and self._pubs['sim_state'].get_subscription_count() >= cfg.start_state_subscribers
            )
            if ready or now - self._wall0 > cfg.startup_timeout:
                if not ready:
                    self.get_logger().warn(
                        'lockstep: no steering publisher / too few odom subscribers after the startup timeout; '
                        'starting anyway'
                    )
                self.status = 'waiting'
                self._run_wall0 = time.monotonic()
                self._publish_outputs()
            return
        if self.status == 'waiting':
            if self._answered():  # an answer that arrived while we were not waiting
                self.lockstep_answered += 1
                self._advance_and_publish()
            elif now - self._waiting_since > cfg.lockstep_timeout:
                missing = self._missing_answers()
                self.lockstep_timeouts += 1
                self.get_logger().warn(
                    f'lockstep: no {", ".join(missing)} for t = {self.t_ns * 1e-9:.3f} s within '
                    f'{cfg.lockstep_timeout} s; advancing',
                    throttle_duration_sec=2.0,
                )
                if 'safety/brake_correction' in missing:
                    # a stopped planner must not cost a timeout every period: go on without it until it answers
                    self.planner_in_lockstep = False
                    self.planner_dropouts += 1
                    self.get_logger().warn(
                        'lockstep: the safety planner stopped answering; going on without it until its next correction'
                    )
                self._advance_and_publish()
                if self.context.ok():  # not after exit_on_done ended the run in that step
                    self._publish_diagnostics()
        elif self.status in ('done', 'diverged'):
            if now - self._waiting_since > 1.0:  # keep reporting while stopped (wall time: sim time stands)
                self._waiting_since = now
                self._publish_diagnostics()

    def _on_realtime_tick(self) -> None:
        if self.status != 'running':
            self._on_lockstep_tick()  # stopped: periodic diagnostics only
            return
        cfg = self.cfg
        period = cfg.steps_per_period * cfg.dt
        due = int((time.monotonic() - self._wall0) / period) - self._behind
        todo = due - self.periods
        if todo > MAX_CATCH_UP:
            self._behind += todo - 1
            self.get_logger().warn(
                f'realtime: {todo} periods behind the wall clock; re-basing', throttle_duration_sec=2.0
            )
            todo = 1
        for _ in range(max(todo, 0)):
            self._advance_and_publish()
            if self.status != 'running':
                break

    # ------------------------------------------------------------------ outputs
    def _publish_outputs(self) -> None:
        cfg, t = self.cfg, self.t_ns
        out = self.sim.outputs()
        meas = self.sensors.measure(out)  # what the sensors report; `out` stays the ground truth
        noise = self.sensors.noise
        # what the controllers answer first (odom: driver; imu: EBD), so they work while the rest goes out
        gyro_var = noise.gyro_std**2
        self._pubs['odom'].publish(
            OdometryState(
                stamp_ns=t,
                position=meas.position,
                orientation=meas.quaternion,
                linear_velocity=meas.velocity_body,
                angular_velocity=meas.angular_rate_body,
                pose_covariance=np.diag([noise.position_std**2] * 3 + [0.0, 0.0, noise.heading_std**2]).ravel(),
                twist_covariance=np.diag([noise.velocity_std**2] * 3 + [gyro_var] * 3).ravel(),
            ).to_msg()
        )
        self._pubs['imu'].publish(
            ImuSample(
                stamp_ns=t,
                angular_velocity=meas.angular_rate_body,
                linear_acceleration=meas.proper_acceleration_body,
                angular_velocity_covariance=np.diag([gyro_var] * 3).ravel(),
                linear_acceleration_covariance=np.diag([noise.accel_std**2] * 3).ravel(),
            ).to_msg()
        )
        if cfg.publish_clock:
            self._pubs['clock'].publish(ClockTime(t).to_msg())
        # ground truth streams only when someone listens (recorder, evaluation): publishing costs ~0.1 ms each
        if self._pubs['sim_wheels'].get_subscription_count() > 0:
            self._pubs['sim_wheels'].publish(
                WheelGroundTruth(stamp_ns=t, slip=out.slip_ratio, spin=out.wheel_speed, load=out.wheel_loads).to_msg()
            )
        if self._pubs['sim_tire_forces'].get_subscription_count() > 0:
            f = out.tire_forces_body
            self._pubs['sim_tire_forces'].publish(TireForces(t, f[:, 0], f[:, 1], f[:, 2]).to_msg())
        if self._pubs['sim_state'].get_subscription_count() > 0:
            self._publish_state(t, out)
        self._publish_events()
        if t - self._last_diag_ns >= round(cfg.diagnostics_period * _NS):
            self._publish_diagnostics()
        self._waiting_since = time.monotonic()

    def _publish_state(self, t: int, out) -> None:
        v1, v2 = float(out.velocity_body[0]), float(out.velocity_body[1])
        self._pubs['sim_state'].publish(
            VehicleGroundTruth(
                stamp_ns=t,
                s=out.s,
                y=out.y,
                theta_s=out.theta_s,
                sideslip=math.atan2(v2, v1) if math.hypot(v1, v2) > 1e-6 else 0.0,
                speed=math.hypot(v1, v2),
                yaw_rate=float(out.angular_rate_body[2]),
                steer=out.steer,
                slip_angle=out.slip_angle,
            ).to_msg()
        )

    def _publish_events(self, force: bool = False) -> None:
        events = self.sim.events
        if not force and len(events) == self._n_events:
            return
        for e in events[max(self._n_events, 0) :]:
            self.get_logger().warn(f'loss of control: {e.kind} at t = {e.t:.3f} s (value {e.value:.3g} {e.detail})')
        self._n_events = len(events)
        entries = tuple(LossOfControlEntry(max(0, round(e.t * _NS)), e.kind, e.value, e.detail) for e in events)
        self._pubs['sim_events'].publish(LossOfControlReport(self.t_ns, entries).to_msg())

    def _publish_diagnostics(self) -> None:
        t = self.t_ns
        self._last_diag_ns = t
        cfg = self.cfg
        wall = time.monotonic() - self._run_wall0 if self.status != 'starting' else 0.0
        if self.status == 'diverged':
            level, message = DiagnosticEntry.ERROR, f'stopped: {self.error}'
        elif self.status == 'done':
            reason = f'duration {cfg.duration:g} s reached' if self._duration_reached() else self.done_reason
            level, message = DiagnosticEntry.OK, f'done: {reason}'
        elif self.lockstep_timeouts:
            level = DiagnosticEntry.WARN
            message = f'lockstep: {self.lockstep_timeouts} periods advanced without an answer (timeout)'
        elif self.status == 'starting':
            level, message = DiagnosticEntry.WARN, 'lockstep: waiting for a steering publisher'
        else:
            level, message = DiagnosticEntry.OK, f'{cfg.mode}: running'
        sim_entry = DiagnosticEntry(
            'simulator',
            level,
            message,
            values=(
                ('mode', cfg.mode),
                ('status', self.status),
                ('sim_time_s', f'{t * 1e-9:.3f}'),
                ('wall_time_s', f'{wall:.3f}'),
                ('real_time_factor', f'{t * 1e-9 / wall:.3f}' if wall > 0 else 'nan'),
                ('lockstep_answered', str(self.lockstep_answered)),
                ('lockstep_timeouts', str(self.lockstep_timeouts)),
                ('planner_in_lockstep', str(self.planner_in_lockstep)),
                ('planner_dropouts', str(self.planner_dropouts)),
                ('brake_source', self.brake_source),
                ('loss_of_control_events', str(len(self.sim.events))),
            ),
        )
        problems = []
        for key, monitor in self.inputs.items():
            if monitor.last_error:
                problems.append(f'{monitor.name}: invalid message rejected ({monitor.last_error})')
            elif key == 'steering' and monitor.stamp_ns is None:
                problems.append('steering: no valid message received yet (steering held at 0)')
        input_entry = DiagnosticEntry(
            'inputs',
            DiagnosticEntry.WARN if problems else DiagnosticEntry.OK,
            '; '.join(problems) or 'ok',
            values=tuple((f'{m.name}_rejected', str(m.rejected)) for m in self.inputs.values())
            + tuple((f'{m.name}_received', str(m.received)) for m in self.inputs.values()),
        )
        publish_diagnostics(self, self._diag_pub, t, [sim_entry, input_entry])

    def on_callback_fault(self, where: str, exc: Exception) -> None:
        """A callback raised (contained by :mod:`nonplanar_safety.nodes.guard`): an ERROR diagnostic."""
        entry = fault_entry('fault', where, exc, 'the simulation goes on with the next tick')
        publish_diagnostics(self, self._diag_pub, self.get_clock().now().nanoseconds, [entry])


def main(args=None) -> int:
    return run_node(SimNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
