"""safety_node: predictive braking for the road ahead (managed node, autostarts by default).

Inputs: ``odom`` (pose and body twist), ``imu`` (monitored), ``driver/brake_pedal`` (B),
``road/patch`` (surface ahead). Every ``1 / rate_hz`` seconds of node-clock time it
localizes the vehicle on the received patch, builds the stages along the lane, solves
the SOCP (:class:`~nonplanar_safety.planner.BrakingPlanner`) and publishes
``safety/brake_correction`` (F1 - B at stage 0, the target F1 and B),
``safety/speed_profile`` and ``/diagnostics``.

Safe behaviour (documented in README, "Faults and behaviour"):

* odometry or road patch missing, stale, invalid, or the vehicle outside the patch:
  no intervention is possible with confidence -> publish a zero correction (F1 target = B,
  the driver keeps full authority; a stale correction is never held) and an ERROR diagnostic;
* pedal missing or stale: plan with B = 0 (coasting, the conservative assumption for a
  speed limiter) and an ERROR diagnostic;
* IMU missing or stale: planning continues (the planner needs pose and speed only); ERROR
  diagnostic, because the EBD downstream depends on it;
* infeasible start: the planner's best achievable braking (soft fallback), WARN diagnostic;
* solver failure or time limit: the planner's maximum-braking fallback, ERROR diagnostic; the
  planner raising an exception: zero correction and ERROR diagnostic (the node keeps running);
* heading more than 90 degrees from the road direction (odometry heading flip, wrong way): the
  lane-following plan does not apply -> zero correction and an ERROR diagnostic;
* time going backwards: inputs stamped in the future are discarded (reset), then as above.

Input delays (``pedal_delay``, ``patch_delay``, default 0: the latest sample): the cycle at t plans with the
latest pedal stamped <= t - pedal_delay and the latest patch stamped <= t - patch_delay. demo_graph sets
one output period for both: the driver's pedal for t and a patch of the road map's tick t may or may not be
in when the cycle of t runs, and taking them one period late makes the plan independent of that order.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from scipy.spatial.transform import Rotation

from nonplanar_msgs_py import (
    BrakeCorrection,
    BrakePedal,
    DiagnosticEntry,
    ImuSample,
    OdometryState,
    RoadPatch,
    SpeedProfile,
)

from ..limits import ROAD_MODELS
from ..planner import BrakingPlanner, PlannerSettings, PlanStatus
from ..road import Localizer, PatchSurface, RoadError
from ..stages import FOLLOW_MODES, StageConfig
from .common import (
    InputMonitor,
    LeanEventsMixin,
    ParameterSet,
    ParamSpec,
    SampledInputs,
    contract_publisher,
    contract_subscription,
    publish_diagnostics,
    run_node,
    vehicle_from_values,
    vehicle_param_specs,
)
from .road_map_node import codec_to_samples

#: Largest |theta_s| [rad] (heading relative to the road direction x_s) for which the lane-following plan
#: applies; beyond it the vehicle faces against the lane (odometry heading flip, wrong-way driving).
MAX_HEADING = 0.5 * math.pi
#: samples kept for the input delays: pedal (100 Hz, read at most 3 per cycle) and patches (each with its surface)
PEDAL_HISTORY = 64
PATCH_HISTORY = 4

NODE_PARAMS = (
    ParamSpec('rate_hz', 20.0, 'Planning rate [Hz] (node clock: sim time works)', lo=0.5, hi=500.0),
    ParamSpec('horizon', 120.0, 'Planning horizon along the road [m]', lo=1.0, hi=2000.0),
    ParamSpec('stages', 100, 'Number of stages N of the SOCP', lo=2, hi=2000),
    ParamSpec('road_model', 'nonplanar', 'Road model of the constraints', choices=ROAD_MODELS),
    ParamSpec('follow', 'lane', 'Stages along the lane centre or the current lateral offset', choices=FOLLOW_MODES),
    ParamSpec('odom_timeout', 0.2, 'Odometry older than this is stale [s]', lo=0.001, hi=60.0),
    ParamSpec('imu_timeout', 0.2, 'IMU older than this is stale [s]', lo=0.001, hi=60.0),
    ParamSpec('pedal_timeout', 0.5, 'Brake pedal older than this is stale [s]', lo=0.001, hi=60.0),
    ParamSpec('patch_timeout', 1.0, 'Road patch older than this is stale [s]', lo=0.001, hi=600.0),
    ParamSpec('pedal_delay', 0.0, 'Plan with the latest pedal stamped <= cycle time - this [s]', lo=0.0, hi=1.0),
    ParamSpec('patch_delay', 0.0, 'Plan on the latest patch stamped <= cycle time - this [s]', lo=0.0, hi=1.0),
    ParamSpec('solver_time_limit', 0.05, 'Clarabel time limit per solve [s]', lo=1e-4, hi=10.0),
    ParamSpec(
        'sample_window',
        0.02,
        'On sim time, read odom / imu / pedal only this long before a cycle [s] (SampledInputs); 0 = every message',
        lo=0.0,
        hi=1.0,
    ),
    ParamSpec('autostart', True, 'Configure and activate at start-up (managed node)', read_only=True),
)


@dataclass(frozen=True)
class SafetyConfig:
    vehicle: object
    stage_config: StageConfig
    settings: PlannerSettings
    road_model: str
    rate_hz: float
    timeouts: dict
    sample_window: float
    delays_ns: dict


def build_config(v: dict) -> SafetyConfig:
    return SafetyConfig(
        vehicle=vehicle_from_values(v),
        stage_config=StageConfig(horizon=v['horizon'], n_stages=v['stages'], follow=v['follow']),
        settings=PlannerSettings(time_limit=v['solver_time_limit']),
        road_model=v['road_model'],
        rate_hz=v['rate_hz'],
        timeouts={k: v[f'{k}_timeout'] for k in ('odom', 'imu', 'pedal', 'patch')},
        sample_window=v['sample_window'],
        delays_ns={'pedal': round(v['pedal_delay'] * 1e9), 'patch': round(v['patch_delay'] * 1e9)},
    )


class SafetyNode(LeanEventsMixin, LifecycleNode):
    def __init__(self, **kwargs):
        super().__init__('safety_node', **kwargs)
        self.params = ParameterSet(self, NODE_PARAMS + vehicle_param_specs(), build_config, self._on_config)
        self._timer = None
        self._pubs = {}
        self.last_result = None
        self._last_pose = None  # the last localization: warm start on the next patch
        self._last_localizer = None
        self.last_correction: BrakeCorrection | None = None
        self._sampled = SampledInputs(self, self.params.config.sample_window)
        self._apply(self.params.config)

    # ------------------------------------------------------------------ configuration
    def _apply(self, cfg: SafetyConfig) -> None:
        self.cfg = cfg
        self._sampled.window_ns = round(cfg.sample_window * 1e9)
        self.planner = BrakingPlanner(cfg.vehicle, cfg.stage_config, cfg.settings, cfg.road_model)
        self.inputs = {
            'odom': InputMonitor('odom', OdometryState.from_msg, cfg.timeouts['odom']),
            'imu': InputMonitor('imu', ImuSample.from_msg, cfg.timeouts['imu']),
            'pedal': InputMonitor('brake_pedal', BrakePedal.from_msg, cfg.timeouts['pedal'], keep=PEDAL_HISTORY),
            'patch': InputMonitor(
                'road_patch', self._decode_patch, cfg.timeouts['patch'], stamp_of=lambda v: v[0], keep=PATCH_HISTORY
            ),
        }

    def _on_config(self, cfg: SafetyConfig) -> None:
        old_inputs = getattr(self, 'inputs', {})
        self._apply(cfg)
        for key, monitor in self.inputs.items():  # keep the latest samples across a reconfiguration
            if key in old_inputs:
                monitor.adopt(old_inputs[key])
        if self._timer is not None:
            self._start_timer()

    @staticmethod
    def _decode_patch(msg):
        patch = RoadPatch.from_msg(msg)
        surface = PatchSurface(codec_to_samples(patch))
        return patch.stamp_ns, surface, Localizer(surface, half_width=surface.half_width)

    def _start_timer(self) -> None:
        if self._timer is not None:
            self.destroy_timer(self._timer)
        self._timer = self._sampled.timer = self.create_timer(1.0 / self.cfg.rate_hz, self.cycle)

    # ------------------------------------------------------------------ lifecycle
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        for key in ('brake_correction', 'speed_profile', 'diagnostics'):
            self._pubs[key] = contract_publisher(self, key, lifecycle=True)
        self._subs = []
        for key, topic in (('odom', 'odom'), ('imu', 'imu'), ('pedal', 'brake_pedal'), ('patch', 'road_patch')):
            group = None if key == 'patch' else self._sampled  # the 100 Hz streams, read at the planning rate
            self._subs.append(
                contract_subscription(self, topic, lambda m, k=key: self.inputs[k].on_msg(m), callback_group=group)
            )
        self.get_logger().info(
            f'configured: N={self.cfg.stage_config.n_stages}, horizon={self.cfg.stage_config.horizon} m, '
            f'road_model={self.cfg.road_model}, mu={self.cfg.vehicle.mu}'
        )
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._start_timer()
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        if self._timer is not None:
            self.destroy_timer(self._timer)
            self._timer = self._sampled.timer = None
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        for pub in self._pubs.values():
            self.destroy_lifecycle_publisher(pub)
        for sub in self._subs:
            self.destroy_subscription(sub)
        self._pubs, self._subs = {}, []
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        return TransitionCallbackReturn.SUCCESS

    # ------------------------------------------------------------------ the cycle
    def cycle(self) -> None:
        """One planning cycle at the node-clock time now (also callable directly in tests)."""
        self._sampled.consumed()
        now = self.get_clock().now().nanoseconds
        picked = {k: m.pick(now, self.cfg.delays_ns.get(k, 0)) for k, m in self.inputs.items()}
        problems = {k: p for k, (_, p) in picked.items()}
        pedal = picked['pedal'][0]
        B = pedal.force if pedal is not None else 0.0
        entries = [
            DiagnosticEntry(
                'safety_node: inputs',
                DiagnosticEntry.ERROR if any(problems.values()) else DiagnosticEntry.OK,
                '; '.join(p for p in problems.values() if p) or 'all inputs fresh',
                values=tuple(
                    (f'{m.name}_age_s', 'none' if m.age(now) is None else f'{m.age(now):.3f}')
                    for m in self.inputs.values()
                )
                + tuple((f'{m.name}_rejected', str(m.rejected)) for m in self.inputs.values()),
            )
        ]
        if problems['odom'] or problems['patch']:
            self._publish_correction(now, 0.0, B)
            entries.append(
                DiagnosticEntry(
                    'safety_node: planner',
                    DiagnosticEntry.ERROR,
                    'no plan (odometry or road patch unavailable): zero correction, driver keeps authority',
                )
            )
            self._publish_diag(now, entries)
            return
        odom: OdometryState = picked['odom'][0]
        patch_stamp_ns, surface, localizer = picked['patch'][0]
        if localizer is not self._last_localizer and self._last_pose is not None:
            # a new patch: patches share the road's (s, y), so Newton starts from the last pose instead of the
            # global search over the patch (a tenth of the cycle)
            localizer.warm_start(self._last_pose.s, self._last_pose.y)
        self._last_localizer = localizer
        try:
            pose = localizer.update(odom.position, Rotation.from_quat(odom.orientation).as_matrix())
            self._last_pose = pose
            if abs(pose.theta_s) > MAX_HEADING:
                raise RoadError(
                    f'heading {pose.theta_s:+.2f} rad from the road direction (|theta_s| > pi/2: driving against '
                    'the lane); the lane-following plan does not apply'
                )
            v0 = float(np.hypot(odom.linear_velocity[0], odom.linear_velocity[1]))
            result = self.planner.plan(surface, pose.s, pose.y, pose.theta_s, v0, B)
        except (RoadError, ValueError) as exc:
            self._publish_correction(now, 0.0, B)
            entries.append(
                DiagnosticEntry('safety_node: planner', DiagnosticEntry.ERROR, f'no plan: {exc}; zero correction')
            )
            self._publish_diag(now, entries)
            return
        except Exception as exc:  # a solver crash must not stop the node: fail-safe zero correction, ERROR
            self.get_logger().error(f'planner raised {type(exc).__name__}: {exc}')
            self._publish_correction(now, 0.0, B)
            entries.append(
                DiagnosticEntry(
                    'safety_node: planner',
                    DiagnosticEntry.ERROR,
                    f'no plan: planner raised {type(exc).__name__}: {exc}; zero correction',
                )
            )
            self._publish_diag(now, entries)
            return
        self.last_result = result
        self._publish_correction(now, result.correction, B)
        if 'speed_profile' in self._pubs:
            profile = SpeedProfile(l=result.l, s=result.s, v=result.v, v_dot=result.v_dot, f1_minus_b=result.F1_minus_B)
            self._pubs['speed_profile'].publish(profile.to_msg())
        level = {
            PlanStatus.OPTIMAL: DiagnosticEntry.OK,
            PlanStatus.SOFT_FALLBACK: DiagnosticEntry.WARN,
        }.get(result.status, DiagnosticEntry.ERROR)
        binding = next((b for b in result.binding if b != 'none'), 'none')
        entries.append(
            DiagnosticEntry(
                'safety_node: planner',
                level,
                result.message or result.status.value,
                values=(
                    ('status', result.status.value),
                    ('solver_status', result.solver_status),
                    ('solve_ms', f'{result.timings.solve * 1e3:.3f}'),
                    ('cycle_ms', f'{result.timings.cycle * 1e3:.3f}'),
                    ('binding', binding),
                    ('correction_N', f'{result.correction:.1f}'),
                    ('s_m', f'{pose.s:.2f}'),
                    ('v_mps', f'{v0:.2f}'),
                    # What this cycle used, exactly, so that nonplanar-replay --check can recompute it.
                    ('road_model', self.cfg.road_model),
                    ('odom_stamp_ns', str(odom.stamp_ns)),
                    ('patch_stamp_ns', str(patch_stamp_ns)),
                    ('b_nominal_N', repr(float(B))),
                ),
            )
        )
        self._publish_diag(now, entries)

    def _publish_correction(self, now: int, correction: float, B: float) -> None:
        msg = BrakeCorrection(stamp_ns=now, f1_minus_b=correction, f1_target=B + correction, b_nominal=B)
        self.last_correction = msg
        if 'brake_correction' in self._pubs:
            self._pubs['brake_correction'].publish(msg.to_msg())

    def _publish_diag(self, now: int, entries) -> None:
        if 'diagnostics' in self._pubs:
            publish_diagnostics(self._pubs['diagnostics'], now, entries)


def _autostart(node: SafetyNode) -> None:
    if node.get_parameter('autostart').value:
        node.trigger_configure()
        node.trigger_activate()


def main(args=None) -> int:
    return run_node(SafetyNode, args, after_create=_autostart)


if __name__ == '__main__':
    raise SystemExit(main())
