"""safety_node: predictive braking for the road ahead (managed node, autostarts by default).

Inputs: ``odom`` (pose and body twist), ``imu`` (monitored), ``driver/brake_pedal`` (B),
``road/patch`` (surface ahead, with the adherence the map states), ``friction/estimate`` (optional). Every
``1 / rate_hz`` seconds of node-clock time it
localizes the vehicle on the received patch, builds the stages along the lane, solves
the SOCP (:class:`~nonplanar_safety.planner.BrakingPlanner`) and publishes
``safety/brake_correction`` (F1 - B at stage 0, the target F1 and B),
``safety/speed_profile`` and ``/diagnostics``.

Safe behaviour (documented in docs/faults.md):

* odometry or road patch missing, stale, invalid, or the vehicle outside the patch:
  no intervention is possible with confidence -> publish a zero correction (F1 target = B,
  the driver keeps full authority; a stale correction is never held) and an ERROR diagnostic;
* pedal missing or stale: plan with B = 0 (coasting, the conservative assumption for a
  speed limiter) and an ERROR diagnostic;
* adherence (:mod:`nonplanar_safety.adherence`): each stage plans with the lower of the patch's stated mu and a fresh
  friction estimate's (where it applies and its confidence reaches ``estimate_min_confidence``), the estimate's
  where the patch states none, and ``mu`` where neither does; the ``adherence`` diagnostic says which, and the
  planner diagnostic's ``mu_binding_source`` which source bound the plan. No estimate at all is normal (OK); one
  that goes stale (``estimate_timeout``) or is rejected is ignored, WARN: the map and ``mu`` apply;
* IMU missing or stale: planning continues (the planner needs pose and speed only); ERROR
  diagnostic, because the EBD downstream depends on it;
* infeasible start: the planner's best achievable braking (soft fallback), WARN diagnostic;
* a correction that releases the driver's brake (F1 - B > 0): by default (``brake_release`` ``friction_limit``)
  only when the driver's braking violates the friction cone or a wheel load at the current state, to keep grip
  (what ABS / ESC do); the diagnostic message says so, with values ``release_N`` and ``release_binding``
  (``friction`` or the wheel); a planned release the setting withholds (``never``, or a feasible driver command)
  gives a zero correction and the message names it. Braking that stops the car never causes a release
  (:mod:`nonplanar_safety.planner`, "Stopping");
* solver failure or time limit: the planner's graded fallback (:mod:`nonplanar_safety.planner`): the last
  solved plan shifted to the current state, else the gentlest feasible constant extra braking (zero when the
  driver's command is feasible), WARN diagnostic naming it (value ``fallback``: ``shifted`` / ``constant``);
  when no candidate is feasible the least violating constant braking, maximum braking only when that is the
  largest, ERROR diagnostic (``fallback``: ``least_violation`` / ``max_braking``); the planner raising an
  exception: zero correction and ERROR diagnostic (the node keeps running);
* heading more than 90 degrees from the road direction (odometry heading flip, wrong way): the
  lane-following plan does not apply -> zero correction and an ERROR diagnostic;
* time going backwards: inputs stamped in the future are discarded (reset), then as above;
* odometry, IMU or patch in another frame than ``map_frame`` / ``base_frame`` (no transform is applied): the
  message is rejected, as an invalid one;
* a road patch beyond ``patch_max_points`` or ``patch_max_length``: rejected, by its serialized size first,
  before rclpy or the codec converts it (the work per patch is bounded by these limits, not by the message), so
  the planner keeps its rate (``bench/bench_patch_flood.py``);
* a plan whose output is not finite or beyond the physical bound (:data:`MAX_CORRECTION_G` m g): zero
  correction and an ERROR diagnostic;
* any exception in any callback (:mod:`.guard`): zero correction and an ERROR diagnostic, the node keeps running;
* no planning cycle for ``heartbeat_period`` of wall time while active (``use_sim_time`` and no /clock, or sim time
  stopped): an ERROR diagnostic from a wall-clock heartbeat says so, instead of silence.

Solver budget (``solver_budget``): ``wall_clock`` (default) stops each solve after ``solver_time_limit`` of wall
time; ``iterations`` sets no wall-clock limit, the solver's iteration limit is the budget, so the outcome does
not depend on the host's load (lockstep simulation on sim time, where the planner's computation takes no sim
time). The stored plan of the shifted fallback is dropped (``BrakingPlanner.reset``) on deactivation and on
every cycle that cannot plan.

Margins (``friction_utilisation``, ``actuation_delay``; :mod:`nonplanar_safety.margins`): the plan uses that
fraction of mu, and starts at the state predicted ``actuation_delay`` ahead at the longitudinal acceleration of
the latest fresh IMU sample (gravity removed along the odometry's attitude; 0, i.e. constant speed, when the IMU is
stale). ``safety/speed_profile`` then starts at the predicted state; the diagnostic records the acceleration used
(``accel_mps2``) so that ``nonplanar-replay --check`` can recompute the cycle.

Input delays (``pedal_delay``, ``patch_delay``, default 0: the latest sample): the cycle at t plans with the
latest pedal stamped <= t - pedal_delay and the latest patch stamped <= t - patch_delay. demo_graph sets
one output period for both: the driver's pedal for t and a patch of the road map's tick t may or may not be
in when the cycle of t runs, and taking them one period late makes the plan independent of that order.
"""

from __future__ import annotations

import math

import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.serialization import deserialize_message
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import PointCloud2

from nonplanar_msgs_py import (
    BrakeCorrection,
    BrakePedal,
    DiagnosticEntry,
    FrictionEstimate,
    ImuSample,
    OdometryState,
    RoadPatch,
    SpeedProfile,
)
from nonplanar_msgs_py.codecs import ROAD_PATCH_FIELDS

from ..adapters import codec_to_samples
from ..adherence import AdherenceEstimate
from ..fallback import (
    FALLBACK_CONSTANT,
    FALLBACK_LEAST_VIOLATION,
    FALLBACK_MAX_BRAKING,
    FALLBACK_NONE,
    FALLBACK_SHIFTED,
)
from ..margins import longitudinal_acceleration
from ..planner import (
    BrakingPlanner,
    PlanStatus,
)
from ..road import Localizer, PatchSurface, RoadError
from ..road.surface import GRAVITY
from .cycle_record import estimate_values
from .diagnostics import publish_diagnostics
from .endpoints import LeanEventsMixin, SampledInputs, contract_publisher, contract_subscription
from .guard import GuardedCallbacksMixin, fault_entry
from .input_monitor import InputMonitor
from .parameters import ParameterSet, vehicle_param_specs
from .plausibility import check_frame, plausible_pedal
from .runtime import run_node
from .safety_config import NODE_PARAMS, SafetyConfig, build_config

#: Largest |theta_s| [rad] (heading relative to the road direction x_s) for which the lane-following plan
#: applies; beyond it the vehicle faces against the lane (odometry heading flip, wrong-way driving).
MAX_HEADING = 0.5 * math.pi
#: samples kept for the input delays: pedal (100 Hz, read at most 3 per cycle) and patches (each with its surface)
PEDAL_HISTORY = 64
PATCH_HISTORY = 4
#: Serialized size of one road-patch point [bytes] and an allowance for the rest of a PointCloud2 (header, frame
#: id, the field descriptions) [bytes]: a raw patch longer than patch_max_points points can be is refused unread.
PATCH_POINT_BYTES = 8 * len(ROAD_PATCH_FIELDS)
PATCH_HEADER_BYTES = 64 * 1024
#: Diagnostic level per planner fallback (PlanResult.fallback): a shifted or constant plan is feasible (WARN);
#: least violation and maximum braking mean that no feasible plan was found (ERROR).
FALLBACK_LEVELS = {
    FALLBACK_NONE: DiagnosticEntry.OK,
    FALLBACK_SHIFTED: DiagnosticEntry.WARN,
    FALLBACK_CONSTANT: DiagnosticEntry.WARN,
    FALLBACK_LEAST_VIOLATION: DiagnosticEntry.ERROR,
    FALLBACK_MAX_BRAKING: DiagnosticEntry.ERROR,
}
#: Diagnostic level per status of a plan the planner finished (the others take FALLBACK_LEVELS): an infeasible
#: start and a speed below the lowest safe speed of a steep bank (no extra braking, the message says why) WARN.
STATUS_LEVELS = {
    PlanStatus.OPTIMAL: DiagnosticEntry.OK,
    PlanStatus.SOFT_FALLBACK: DiagnosticEntry.WARN,
    PlanStatus.BELOW_MIN_SPEED: DiagnosticEntry.WARN,
}
#: Largest |F1 - B| [m g] a plan may command: the tires give at most mu F3, with mu <= 3 and F3 a few m g even
#: with downforce on a banked crest; beyond it the plan is a numerical fault, not braking.
MAX_CORRECTION_G = 10.0


class SafetyNode(GuardedCallbacksMixin, LeanEventsMixin, LifecycleNode):
    def __init__(self, **kwargs):
        super().__init__('safety_node', **kwargs)
        self.params = ParameterSet(self, NODE_PARAMS + vehicle_param_specs(), build_config, self._on_config)
        self._timer = None
        self._heartbeat = None
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._last_cycle_steady_ns: int | None = None  # steady-clock instant of the last cycle (heartbeat)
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
        self.planner = BrakingPlanner(
            cfg.vehicle, cfg.stage_config, cfg.settings, cfg.road_model, cfg.margins, adherence=cfg.adherence
        )
        self.inputs = {
            'odom': InputMonitor('odom', self._decode_odom, cfg.timeouts['odom']),
            'imu': InputMonitor('imu', self._decode_imu, cfg.timeouts['imu']),
            'pedal': InputMonitor(
                'brake_pedal',
                lambda m: plausible_pedal(BrakePedal.from_msg(m), cfg.vehicle.mass),
                cfg.timeouts['pedal'],
                keep=PEDAL_HISTORY,
            ),
            'patch': InputMonitor(
                'road_patch', self._decode_raw_patch, cfg.timeouts['patch'], stamp_of=lambda v: v[0], keep=PATCH_HISTORY
            ),
            'estimate': InputMonitor('friction_estimate', self._decode_estimate, cfg.timeouts['estimate']),
        }

    def _on_config(self, cfg: SafetyConfig) -> None:
        old_inputs = getattr(self, 'inputs', {})
        self._apply(cfg)
        for key, monitor in self.inputs.items():  # keep the latest samples across a reconfiguration
            if key in old_inputs:
                monitor.adopt(old_inputs[key])
        if self._timer is not None:
            self._start_timer()

    def _decode_odom(self, msg) -> OdometryState:
        odom = OdometryState.from_msg(msg)
        check_frame('odometry', 'header.frame_id', odom.frame_id, self.cfg.frames[0])
        check_frame('odometry', 'child_frame_id', odom.child_frame_id, self.cfg.frames[1])
        return odom

    def _decode_imu(self, msg) -> ImuSample:
        imu = ImuSample.from_msg(msg)
        check_frame('IMU', 'header.frame_id', imu.frame_id, self.cfg.frames[1])
        return imu

    def _decode_estimate(self, msg) -> FrictionEstimate:
        estimate = FrictionEstimate.from_msg(msg)
        check_frame('friction estimate', 'header.frame_id', estimate.frame_id, self.cfg.frames[1])
        return estimate

    def _decode_raw_patch(self, data: bytes):
        """The road patch from its serialized bytes: refused by its size alone when it is larger than
        ``patch_max_points`` points can be, before rclpy converts a byte of it (a 29 MB patch costs 30-80 ms to
        convert; refused this way, a memory-size comparison)."""
        max_bytes = self.cfg.patch_limits[0] * PATCH_POINT_BYTES + PATCH_HEADER_BYTES
        if len(data) > max_bytes:
            raise ValueError(
                f'{len(data)} bytes, more than patch_max_points = {self.cfg.patch_limits[0]} points can take '
                f'({max_bytes} bytes)'
            )
        return self._decode_patch(deserialize_message(data, PointCloud2))

    def _decode_patch(self, msg):
        max_points, max_length = self.cfg.patch_limits
        points = int(msg.height) * int(msg.width)
        if points > max_points:  # refused before a byte of it is converted: the work per patch stays bounded
            raise ValueError(f'{msg.height} x {msg.width} = {points} points, above patch_max_points = {max_points}')
        patch = RoadPatch.from_msg(msg)
        check_frame('road patch', 'header.frame_id', patch.frame_id, self.cfg.frames[0])
        if patch.s[-1] - patch.s[0] > max_length:
            raise ValueError(f'spans {patch.s[-1] - patch.s[0]:.3g} m of s, above patch_max_length = {max_length} m')
        surface = PatchSurface(codec_to_samples(patch))
        return patch.stamp_ns, surface, Localizer(surface, half_width=surface.half_width)

    def _start_timer(self) -> None:
        self._stop_timers()
        self._timer = self._sampled.timer = self.create_timer(1.0 / self.cfg.rate_hz, self.cycle)
        self._last_cycle_steady_ns = self._steady.now().nanoseconds
        self._heartbeat = self.create_timer(self.cfg.heartbeat_period, self._on_heartbeat, clock=self._steady)

    def _stop_timers(self) -> None:
        for timer in (self._timer, self._heartbeat):
            if timer is not None:
                self.destroy_timer(timer)
        self._timer = self._sampled.timer = self._heartbeat = None

    # ------------------------------------------------------------------ lifecycle
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        for key in ('brake_correction', 'speed_profile', 'diagnostics'):
            self._pubs[key] = contract_publisher(self, key, lifecycle=True)
        self._subs = []
        inputs = (
            ('odom', 'odom'),
            ('imu', 'imu'),
            ('pedal', 'brake_pedal'),
            ('patch', 'road_patch'),
            ('estimate', 'friction_estimate'),
        )
        for key, topic in inputs:
            group = None if key == 'patch' else self._sampled  # the 100 Hz streams, read at the planning rate
            self._subs.append(
                contract_subscription(
                    self, topic, lambda m, k=key: self.inputs[k].on_msg(m), callback_group=group, raw=key == 'patch'
                )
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
        self._stop_timers()
        self.planner.reset()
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
    def on_callback_fault(self, where: str, exc: Exception) -> None:
        """A callback raised (contained by :mod:`.guard`): zero correction, the driver keeps authority; ERROR."""
        now = self.get_clock().now().nanoseconds
        pedal = self.inputs['pedal'].value
        B = pedal.force if pedal is not None else 0.0
        self._publish_correction(now, 0.0, B)
        self._publish_diag(now, [fault_entry('planner', where, exc, 'zero correction')])

    def _on_heartbeat(self) -> None:
        """Wall-clock check (steady clock) that the planning cycle runs; says why not on /diagnostics."""
        steady = self._steady.now().nanoseconds
        last = self._last_cycle_steady_ns
        idle = (steady - last) * 1e-9 if last is not None else math.inf
        if idle < self.cfg.heartbeat_period:
            return
        clock = self.get_clock()
        now = clock.now().nanoseconds
        if clock.ros_time_is_active and now == 0:
            why = 'use_sim_time is true and no /clock message has been received'
        elif clock.ros_time_is_active:
            why = f'sim time has stood at {now * 1e-9:.3f} s (is /clock published?)'
        else:
            why = 'the planning timer has not fired'
        self._publish_diag(
            now,
            [
                DiagnosticEntry(
                    'planner',
                    DiagnosticEntry.ERROR,
                    f'no planning cycle for {idle:.1f} s of wall time: {why}; no correction is published',
                    values=(('wall_idle_s', f'{idle:.1f}'),),
                )
            ],
        )

    def cycle(self) -> None:
        """One planning cycle at the node-clock time now (also callable directly in tests)."""
        self._sampled.consumed()
        self._last_cycle_steady_ns = self._steady.now().nanoseconds
        now = self.get_clock().now().nanoseconds
        picked = {k: m.pick(now, self.cfg.delays_ns.get(k, 0)) for k, m in self.inputs.items()}
        # the friction estimate is optional (its own entry, 'adherence'): it never makes the inputs an error
        problems = {k: p for k, (_, p) in picked.items() if k != 'estimate'}
        pedal = picked['pedal'][0]
        B = pedal.force if pedal is not None else 0.0
        entries = [
            DiagnosticEntry(
                'inputs',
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
            self.planner.reset()
            self._publish_correction(now, 0.0, B)
            entries.append(
                DiagnosticEntry(
                    'planner',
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
            R_world_body = Rotation.from_quat(odom.orientation).as_matrix()
            pose = localizer.update(odom.position, R_world_body)
            self._last_pose = pose
            if abs(pose.theta_s) > MAX_HEADING:
                raise RoadError(
                    f'heading {pose.theta_s:+.2f} rad from the road direction (|theta_s| > pi/2: driving against '
                    'the lane); the lane-following plan does not apply'
                )
            v0 = float(np.hypot(odom.linear_velocity[0], odom.linear_velocity[1]))
            accel = self._measured_accel(picked['imu'], R_world_body)
            estimate = self._fresh_estimate(picked['estimate'])
            result = self.planner.plan(surface, pose.s, pose.y, pose.theta_s, v0, B, accel=accel, estimate=estimate)
            self._check_output(result)
            profile = SpeedProfile(l=result.l, s=result.s, v=result.v, v_dot=result.v_dot, f1_minus_b=result.F1_minus_B)
        except (RoadError, ValueError) as exc:
            self.planner.reset()
            self._publish_correction(now, 0.0, B)
            entries.append(DiagnosticEntry('planner', DiagnosticEntry.ERROR, f'no plan: {exc}; zero correction'))
            self._publish_diag(now, entries)
            return
        except Exception as exc:  # a solver crash must not stop the node: fail-safe zero correction, ERROR
            self.get_logger().error(f'planner raised {type(exc).__name__}: {exc}')
            self.planner.reset()
            self._publish_correction(now, 0.0, B)
            entries.append(
                DiagnosticEntry(
                    'planner',
                    DiagnosticEntry.ERROR,
                    f'no plan: planner raised {type(exc).__name__}: {exc}; zero correction',
                )
            )
            self._publish_diag(now, entries)
            return
        self.last_result = result
        self._publish_correction(now, result.correction, B)
        if 'speed_profile' in self._pubs:
            self._pubs['speed_profile'].publish(profile.to_msg())
        if result.status in STATUS_LEVELS:
            level = STATUS_LEVELS[result.status]
        else:  # the solve did not finish: the level of the fallback used
            level = FALLBACK_LEVELS.get(result.fallback, DiagnosticEntry.ERROR)
        binding = next((b for b in result.binding if b != 'none'), 'none')
        mu_min, mu_min_source = result.adherence.lowest()
        mu_bound = result.adherence.binding_source(result.binding)
        entries.append(
            DiagnosticEntry(
                'planner',
                level,
                result.message or result.status.value,
                values=(
                    ('status', result.status.value),
                    ('fallback', result.fallback),
                    ('solver_status', result.solver_status),
                    ('solve_ms', f'{result.timings.solve * 1e3:.3f}'),
                    ('cycle_ms', f'{result.timings.cycle * 1e3:.3f}'),
                    ('binding', binding),
                    # Which adherence bound the plan: the source (map, estimate, default) of the first stage whose
                    # friction cone binds, and the lowest stage mu with its source.
                    ('mu_binding_source', mu_bound),
                    ('mu_min', f'{mu_min:.3f}'),
                    ('mu_min_source', mu_min_source.label),
                    ('correction_N', f'{result.correction:.1f}'),
                    ('release_N', f'{result.release:.1f}'),
                    ('release_binding', result.release_binding or 'none'),
                    ('s_m', f'{pose.s:.2f}'),
                    ('v_mps', f'{v0:.2f}'),
                    # What this cycle used, exactly, so that nonplanar-replay --check can recompute it.
                    ('road_model', self.cfg.road_model),
                    ('odom_stamp_ns', str(odom.stamp_ns)),
                    ('patch_stamp_ns', str(patch_stamp_ns)),
                    ('b_nominal_N', repr(float(B))),
                    ('accel_mps2', repr(float(accel))),
                    ('plan_s_m', f'{result.s[0]:.2f}'),
                    ('plan_v_mps', f'{result.prediction.speed:.2f}'),
                )
                + estimate_values(estimate),
            )
        )
        plan = f'plan bound by {mu_bound} adherence' if mu_bound != 'none' else 'no friction cone binds'
        plan += f', lowest stage mu {mu_min:.3f} ({mu_min_source.label})'
        entries.append(self._adherence_entry(picked['estimate'], estimate, plan))
        self._publish_diag(now, entries)

    @staticmethod
    def _fresh_estimate(picked) -> AdherenceEstimate | None:
        """The core's estimate of a fresh friction estimate message, None when there is none."""
        value, problem = picked
        if value is None or problem:
            return None
        return AdherenceEstimate(value.mu, value.confidence, value.distance)

    def _adherence_entry(self, picked, estimate: AdherenceEstimate | None, plan: str) -> DiagnosticEntry:
        """Which adherence the plan used (``plan``: what bound it): OK with a fresh estimate or without any (the map
        and mu then apply), WARN when an estimate was received but is now stale or was rejected (ignored)."""
        _, problem = picked
        monitor = self.inputs['estimate']
        threshold = self.cfg.adherence.min_confidence
        if estimate is not None:
            used = 'used' if estimate.confidence >= threshold else f'ignored (confidence below {threshold:g})'
            text = f'estimate mu {estimate.value:.3f}, confidence {estimate.confidence:.2f}'
            text += f', over {estimate.distance:g} m: {used}'
            return DiagnosticEntry('adherence', DiagnosticEntry.OK, f'{text}; {plan}')
        if monitor.received == 0 and monitor.rejected == 0:
            return DiagnosticEntry(
                'adherence', DiagnosticEntry.OK, f'no friction estimate received: map and mu; {plan}'
            )
        return DiagnosticEntry('adherence', DiagnosticEntry.WARN, f'{problem}: ignored, map and mu; {plan}')

    @staticmethod
    def _measured_accel(picked_imu, R_world_body) -> float:
        """Longitudinal acceleration [m/s^2] for the prediction: the fresh IMU sample's specific force with gravity
        removed along the odometry's attitude; 0 (constant speed) when the IMU is stale or missing."""
        imu, problem = picked_imu
        if imu is None or problem:
            return 0.0
        return longitudinal_acceleration(imu.linear_acceleration, R_world_body)

    def _check_output(self, result) -> None:
        """Raise ValueError if the plan's command is not finite or beyond :data:`MAX_CORRECTION_G` m g."""
        bound = MAX_CORRECTION_G * self.cfg.vehicle.mass * GRAVITY
        for name in ('correction', 'target_force'):
            value = getattr(result, name)
            if not (math.isfinite(value) and abs(value) <= bound):
                raise ValueError(f'plan output {name} = {value!r} N is not finite or beyond {bound:.0f} N')

    def _publish_correction(self, now: int, correction: float, B: float) -> None:
        msg = BrakeCorrection(stamp_ns=now, f1_minus_b=correction, f1_target=B + correction, b_nominal=B)
        self.last_correction = msg
        if 'brake_correction' in self._pubs:
            self._pubs['brake_correction'].publish(msg.to_msg())

    def _publish_diag(self, now: int, entries) -> None:
        if 'diagnostics' in self._pubs:
            publish_diagnostics(self, self._pubs['diagnostics'], now, entries)


def _autostart(node: SafetyNode) -> None:
    if node.get_parameter('autostart').value:
        node.trigger_configure()
        node.trigger_activate()


def main(args=None) -> int:
    return run_node(SafetyNode, args, after_create=_autostart, param_specs=lambda: NODE_PARAMS + vehicle_param_specs())


if __name__ == '__main__':
    raise SystemExit(main())
