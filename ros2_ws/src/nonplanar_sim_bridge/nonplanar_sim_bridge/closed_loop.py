"""The whole active-safety loop without ROS: simulator, driver, road patch, safety planner and EBD.

The same cores the nodes call, wired in one Python loop at the node rates (sim 1 kHz, driver and
EBD 100 Hz on the IMU, safety planner 20 Hz, road patch 10 Hz). The safety system sees what its
node sees: a sampled road patch (PatchSurface), the pose localized on it from the simulated
odometry, and the simulated accelerometer and gyro, through the simulator's sensor model (noise and
bias when ``SimParams.sensor_noise`` sets them). The planner keeps its margins and plans from the state
predicted at the actuation delay (:class:`SafetySystem`); the EBD gets the planned force plus the tracking
feedback (:class:`~nonplanar_safety.brake_control.TrackedBrakeControl`). It is the reference the ROS graph
is compared with, and how the paper's cases and the robustness cases are tested quickly.

The simulated vehicle comes from the simulator's config/sim.yaml (it includes aero drag); the
safety system and the EBD use their own model, nonplanar_safety's config/vehicle.yaml: the
controller's model is not the plant. :mod:`.mismatch` sets what else the plant has that the model does
not (brake lag, sensor noise, another tire, wet patches).

Deterministic: the planner solves without a wall-clock limit (:data:`DETERMINISTIC_SETTINGS`) and the sensor
noise is seeded, so a case gives the same result on a loaded machine as on an idle one.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from nonplanar_safety.adherence import AdherenceEstimate
from nonplanar_safety.brake_control import TrackedBrakeControl
from nonplanar_safety.ebd_params import EbdParams
from nonplanar_safety.friction_estimation import EstimatorParams, EstimatorSample, FrictionEstimator
from nonplanar_safety.margins import SafetyMargins, longitudinal_acceleration
from nonplanar_safety.planner import BrakingPlanner, PlannerSettings
from nonplanar_safety.road import Localizer, PatchSurface, Road, RoadError, sample_patch
from nonplanar_safety.road.lane_frame import LaneFrame
from nonplanar_safety.road.patch import DEFAULT_PATCH_DS, DEFAULT_PATCH_HALF_WIDTH, patch_start
from nonplanar_safety.road.surface import GRAVITY
from nonplanar_safety.stages import StageConfig, StageError
from nonplanar_safety.tracking import TrackingParams
from nonplanar_safety.vehicle import VehicleParams

from .driver import Driver, DriverParams, drive_torques_from_force, lane_centre, lane_preview
from .loc import LocParams, LossOfControlEvent
from .model import Inputs, SimOutputs, Simulator, State
from .params import SimParams
from .sensors import SensorModel

__all__ = [
    'CaseConfig',
    'CaseResult',
    'DETERMINISTIC_SETTINGS',
    'LoopRates',
    'SafetySystem',
    'estimator_sample',
    'run_case',
]


@dataclass(frozen=True)
class LoopRates:
    """Periods of the loop's parts [s] (the nodes' default rates)."""

    control: float = 0.01  #: driver, IMU and EBD
    planner: float = 0.05  #: safety node
    patch: float = 0.1  #: road-map node
    patch_length: float = 150.0  #: [m] ahead
    patch_behind: float = 10.0  #: [m]
    log: float = 0.02


@dataclass(frozen=True)
class CaseConfig:
    """One scenario: initial speed, driver braking, safety system on/off and its road model."""

    name: str
    speed: float = 20.0  #: initial speed [m/s]
    duration: float = 12.0  #: [s]
    safety: bool = False
    road_model: str = 'nonplanar'
    driver: dict = field(default_factory=dict)  #: DriverParams overrides (brake_profile, brake_delay, ...)
    stop_after_loss: float = 1.0  #: [s] of simulation kept after the first loss of control
    stop_s: float | None = None  #: [m] end the run once the car is past this s (None: at the road's end)


@dataclass(frozen=True)
class CaseResult:
    """Histories (each (K,)) at the log period and the summary the demo reports."""

    name: str
    t: np.ndarray
    s: np.ndarray
    y: np.ndarray  #: lateral coordinate of the CoM [m] (from the road's reference line)
    lane_y: np.ndarray  #: the CoM's offset from the followed lane's centre, y - y_c(s) [m]
    speed: np.ndarray
    sideslip: np.ndarray
    min_load: np.ndarray
    intervention: np.ndarray  #: F1 - B commanded by the safety system [N] (0 when off)
    driver_force: np.ndarray  #: B [N]
    position: np.ndarray  #: (K, 3) world CoM [m]
    true_loads: np.ndarray  #: (K, 4) simulator wheel loads [N]
    estimated_loads: np.ndarray  #: (K, 4) EBD estimate from the simulated IMU at the same instant [N]
    events: tuple[LossOfControlEvent, ...]
    wall_time: float
    plan_status: dict = field(default_factory=dict)  #: planning cycles per status (and fallback) name

    def summary(self) -> dict:
        first = min(self.events, key=lambda e: e.t) if self.events else None
        return {
            'loss_of_control': first is not None,
            'loss_of_control_time_s': None if first is None else round(first.t, 3),
            'loss_of_control_kind': None if first is None else first.kind,
            'events': [{'t': round(e.t, 3), 'kind': e.kind} for e in sorted(self.events, key=lambda e: e.t)],
            'max_abs_lateral_offset_m': round(float(np.max(np.abs(self.lane_y))), 3),
            'max_abs_sideslip_deg': round(float(np.degrees(np.max(np.abs(self.sideslip)))), 2),
            'min_wheel_load_N': round(float(np.min(self.min_load)), 1),
            'min_speed_mps': round(float(np.min(self.speed)), 2),
            'max_intervention_N': round(float(np.max(-self.intervention)), 1),
            'duration_s': round(float(self.t[-1]), 2),
            'wall_time_s': round(self.wall_time, 2),
            'plan_status': dict(self.plan_status),
        }


#: Solver settings of the closed loop: no wall-clock limit, the iteration limit is the budget. The loop is a
#: simulation, its planner's computation is not part of simulated time: a wall-clock deadline would make the
#: outcome depend on the host's load.
DETERMINISTIC_SETTINGS = PlannerSettings(time_limit=None)


@dataclass(frozen=True)
class SafetySystem:
    """How the safety system is set up in the loop (its vehicle model is ``run_case``'s ``model``).

    Attributes:
        margins: friction utilisation and actuation delay the planner keeps (:mod:`nonplanar_safety.margins`;
            default: the shipped values).
        settings: the planner's solver settings (default: :data:`DETERMINISTIC_SETTINGS`).
        tracking: the EBD's tracking feedback on the measured brake force (:mod:`nonplanar_safety.tracking`).
        estimator: a friction estimator (:mod:`nonplanar_safety.friction_estimation`) on the sensor outputs, whose
            estimate the planner takes when its confidence is above 0 (then as safety_node takes a
            ``friction/estimate``: where it applies and reaches the planner's threshold); None: no estimate.
    """

    margins: SafetyMargins = field(default_factory=SafetyMargins)
    settings: PlannerSettings = field(default_factory=lambda: DETERMINISTIC_SETTINGS)
    tracking: TrackingParams = field(default_factory=TrackingParams)
    estimator: EstimatorParams | None = None


def estimator_sample(outputs: SimOutputs) -> EstimatorSample:
    """The friction estimator's sample of sensor ``outputs``, as a node forms it: the IMU's specific force and yaw
    rate, the odometry's longitudinal speed, the wheel speeds, and gravity in the body frame from the odometry's
    attitude."""
    g = np.asarray(outputs.R_world_body, float).T @ np.array([0.0, 0.0, -GRAVITY])
    return EstimatorSample(
        outputs.t,
        tuple(outputs.proper_acceleration_body),
        float(outputs.angular_rate_body[2]),
        float(outputs.velocity_body[0]),
        tuple(outputs.wheel_speed),
        tuple(g),
    )


def run_case(
    road: Road,
    case: CaseConfig,
    plant: VehicleParams,
    sim_params: SimParams,
    driver_params: DriverParams,
    loc_params: LocParams,
    model: VehicleParams,
    ebd_params: EbdParams | None = None,
    stage_config: StageConfig | None = None,
    rates: LoopRates | None = None,
    safety_system: SafetySystem | None = None,
    observe: Callable[[SimOutputs, float], None] | None = None,
) -> CaseResult:
    """Run one case from a free-rolling start at ``case.speed`` at the road start.

    The controllers see the simulator's sensor outputs (with the noise ``sim_params`` configures); the driver
    model steers from the true lane offset and heading, as a human looks at the road. ``observe(outputs, mu)``,
    if given, is called at every control step with the sensor outputs the controllers see and the true adherence
    under the car (e.g. to run an estimator beside the loop).
    """
    rates = rates or LoopRates()
    system = safety_system or SafetySystem()
    dt = sim_params.dt
    start = State.rolling(y=lane_centre(road, 0.0), speed=case.speed, wheel_radius=sim_params.wheel_radius)
    sim = Simulator(road, plant, sim_params, start, loc_params)
    driver = Driver(driver_params.replace(**case.driver), plant)
    sensors = SensorModel(sim_params.sensor_noise, sim_params.seed)
    brakes = TrackedBrakeControl(model, ebd_params or EbdParams(), system.tracking)
    planner = None
    estimator = None
    if case.safety and system.estimator is not None:
        estimator = FrictionEstimator(model, system.estimator)
    estimate = None
    if case.safety:
        planner = BrakingPlanner(
            model, stage_config or StageConfig(), system.settings, case.road_model, margins=system.margins
        )
    n_ctrl, n_plan = round(rates.control / dt), round(rates.planner / dt)
    n_patch, n_log = round(rates.patch / dt), round(rates.log / dt)
    s_end = road.s_max - 1.0
    s_stop = s_end if case.stop_s is None else min(case.stop_s, s_end)
    patch = localizer = None
    lane_frame = LaneFrame(road)
    correction = 0.0
    est_loads = np.zeros(4)
    inputs = Inputs()
    rows, t_loss = [], None
    statuses: dict[str, int] = {}
    wall0 = time.perf_counter()
    for k in range(round(case.duration / dt)):
        st = sim.state
        if k % n_ctrl == 0:
            o = sensors.measure(sim.outputs())
            if observe is not None:
                observe(o, sim.mu_at(st.s))
            if estimator is not None:
                e = estimator.update(estimator_sample(o))
                estimate = AdherenceEstimate(e.mu, e.confidence, e.distance) if e.confidence > 0.0 else None
            v = math.hypot(o.velocity_body[0], o.velocity_body[1])
            if planner is not None:
                if k % n_patch == 0:
                    # as road_map_node: in the followed lane's frame, on the road's grid
                    start = patch_start(lane_frame, st.s - rates.patch_behind, DEFAULT_PATCH_DS)
                    length = rates.patch_length + rates.patch_behind + DEFAULT_PATCH_DS
                    half_width = min(DEFAULT_PATCH_HALF_WIDTH, lane_frame.half_width)
                    patch = PatchSurface(sample_patch(lane_frame, start, length, DEFAULT_PATCH_DS, half_width))
                    localizer = Localizer(patch, half_width=patch.half_width)
                if k % n_plan == 0:
                    try:
                        pose = localizer.update(o.position, o.R_world_body)
                        B_now = driver.brake_force(st.t)
                        a_now = longitudinal_acceleration(o.proper_acceleration_body, o.R_world_body)
                        result = planner.plan(
                            patch, pose.s, pose.y, pose.theta_s, v, B_now, accel=a_now, estimate=estimate
                        )
                    except (RoadError, StageError):  # off the patch or past its end: no plan, as safety_node
                        correction, key = 0.0, 'no_plan'
                    else:
                        correction, key = result.correction, result.status.value
                        if result.fallback != 'none':
                            key = f'{key}/{result.fallback}'
                    statuses[key] = statuses.get(key, 0) + 1
            view = lane_preview(road, st.s, v, driver_params.preview_time)
            cmd = driver.update(st.t, rates.control, st.y, st.theta_s, v, view.curvature, y_ref=view.y_ref)
            out = brakes.step(
                st.t,
                o.proper_acceleration_body,
                o.angular_rate_body,
                float(o.velocity_body[0]),
                cmd.brake_force,
                correction,
                lateral_speed=float(o.velocity_body[1]),
            ).output
            drive = tuple(drive_torques_from_force(cmd.drive_force, sim_params))
            inputs = Inputs(steer=cmd.steer, brake_torque=tuple(out.allocation.torques), drive_torque=drive)
            est_loads = out.estimate.contact_loads
            B = cmd.brake_force
        if k % n_log == 0:
            o = sim.outputs()
            rows.append(
                (
                    st.t,
                    st.s,
                    st.y,
                    st.y - lane_centre(road, st.s),
                    math.hypot(st.v1, st.v2),
                    math.atan2(st.v2, max(abs(st.v1), 1e-3)),
                    float(o.wheel_loads.min()),
                    correction,
                    B,
                    *o.position,
                    *o.wheel_loads,
                    *est_loads,
                )
            )
        sim.step(dt, inputs)
        if sim.events and t_loss is None:
            t_loss = sim.state.t
        if t_loss is not None and sim.state.t - t_loss >= case.stop_after_loss:
            break
        if sim.state.s >= s_stop or math.hypot(sim.state.v1, sim.state.v2) < 0.5:
            break
    a = np.array(rows)
    return CaseResult(
        name=case.name,
        t=a[:, 0],
        s=a[:, 1],
        y=a[:, 2],
        lane_y=a[:, 3],
        speed=a[:, 4],
        sideslip=a[:, 5],
        min_load=a[:, 6],
        intervention=a[:, 7],
        driver_force=a[:, 8],
        position=a[:, 9:12],
        true_loads=a[:, 12:16],
        estimated_loads=a[:, 16:20],
        events=tuple(sim.events),
        wall_time=time.perf_counter() - wall0,
        plan_status=statuses,
    )
