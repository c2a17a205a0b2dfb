"""ebd_node: electronic brakeforce distribution from accelerometer data.

On every IMU sample it estimates the four wheel loads (:class:`~nonplanar_safety.ebd.WheelLoadEstimator`)
and distributes the target longitudinal force, B (pedal) + c = F1 - B (safety correction) + u (tracking
feedback), over the wheels with OSQP (:class:`~nonplanar_safety.ebd.BrakeAllocator`). The tracking feedback u
(:class:`~nonplanar_safety.tracking.DecelerationTracker`, parameters ``tracking.*``) integrates the difference
between the planned force B + c and the longitudinal tire force this IMU sample measures
(``tire_force``: m a_x - F_aero,x), within a bound that is a fraction of |c|; it is 0 and reset while there is
no braking correction (c >= 0, the driver's brake alone), when the correction is missing or stale, when the
odometry is stale (no aero term: the measurement is off by the drag), on the static-load watchdog's commands and
when the IMU time goes backwards or jumps. It publishes
``ebd/brake_command`` (per-wheel brake torque, stamped with the IMU stamp, which is what the
lockstep simulator waits for) and ``/diagnostics`` (estimated loads, saturation, solver status).

Safe behaviour with stale or invalid inputs (docs/faults.md):

* safety correction missing or stale: target = the driver's B alone (the driver's brake always
  passes through), WARN diagnostic;
* pedal missing or stale: B = 0, the safety correction alone; WARN diagnostic;
* IMU invalid (NaN/Inf, implausible: |a| > ``imu_max_accel``, |w| > ``imu_max_rate``, or not in ``base_frame``: no
  transform is applied): the sample is
  dropped (no command from it), ERROR diagnostic; IMU stale (older than ``imu_timeout``, 0.2 s: 20 periods of a
  100 Hz IMU, above the gaps a Python publisher's jitter makes): a watchdog timer, which checks every
  ``imu_timeout`` / 4, publishes commands split over the *static* loads (no load-transfer estimate) at that period
  and an ERROR diagnostic, so the brakes never hold an old command longer than 1.25 ``imu_timeout``;
* odometry missing, stale or with a twist not in ``base_frame`` (``child_frame_id``; the pose and its frame are not
  used): speed taken as 0 (no aero correction of the estimate), WARN;
* IMU time going backwards, a duplicate stamp or a gap > ``ebd.max_sample_gap``: the gyro-derivative
  filter restarts (that sample's loads without the angular-acceleration term), WARN diagnostic.

Input delays (``pedal_delay``, ``correction_delay``, default 0: the latest sample): the IMU sample stamped t
takes the latest pedal stamped <= t - pedal_delay and the latest correction stamped <= t - correction_delay.
In the lockstep graph (demo_graph) these are the delays after which the simulator guarantees that the
sample is in (pedal: one output period; correction: one output period after the planner's allowed
latency), so the command does not depend on the order in which the driver's, the planner's and the
simulator's messages arrive, and a run repeats exactly across processes.
"""

from __future__ import annotations

import numpy as np
from rclpy.node import Node

from nonplanar_msgs_py import (
    BrakeCorrection,
    BrakePedal,
    DiagnosticEntry,
    ImuSample,
    OdometryState,
    WheelBrakeCommand,
)

from ..brake_control import TrackedBrakeControl
from ..ebd import EbdInputError
from ..road.surface import GRAVITY
from ..tracking import TrackingInputError
from ..vehicle import WHEEL_NAMES
from .diagnostics import diagnostics_publisher, publish_diagnostics
from .ebd_config import (
    NODE_PARAMS,
    WATCHDOG_CHECKS_PER_TIMEOUT,
    WATCHDOG_MIN_PERIOD,
    EbdNodeConfig,
    build_config,
    ebd_param_specs,
)
from .endpoints import LeanEventsMixin, contract_publisher, contract_subscription
from .guard import GuardedCallbacksMixin, fault_entry
from .input_monitor import InputMonitor
from .parameters import ParameterSet, vehicle_param_specs
from .plausibility import check_frame, plausible_pedal
from .runtime import run_node

#: Every sample's diagnostic names the inputs it used; the loads, torques and solver figures are added on
#: every FULL_DIAGNOSTICS_EVERY-th sample and on every sample that is not OK.
FULL_DIAGNOSTICS_EVERY = 10
#: samples kept of the pedal and of the correction for their delays
HISTORY = 128


def plausible_imu(sample: ImuSample, max_accel: float, max_rate: float) -> ImuSample:
    """``sample`` if its specific force and rate norms are within the limits, else ValueError naming the field.

    A finite but absurd sample (sensor glitch, bit flip) would otherwise enter the gyro-derivative filter and
    corrupt the load estimate for the filter's time constant.
    """
    a, w = float(np.linalg.norm(sample.linear_acceleration)), float(np.linalg.norm(sample.angular_velocity))
    if a > max_accel:
        raise ValueError(f'ImuSample.linear_acceleration: implausible |a| = {a:.3g} m/s^2 > {max_accel:g}')
    if w > max_rate:
        raise ValueError(f'ImuSample.angular_velocity: implausible |w| = {w:.3g} rad/s > {max_rate:g}')
    return sample


def body_frame_odometry(odom: OdometryState, base_frame: str) -> OdometryState:
    """``odom`` if its twist is in ``base_frame`` (its ``child_frame_id``), else ValueError: the EBD uses only the
    twist, so the pose's frame (``header.frame_id``) does not matter here."""
    check_frame('odometry', 'child_frame_id', odom.child_frame_id, base_frame)
    return odom


def body_frame_imu(sample: ImuSample, base_frame: str) -> ImuSample:
    """``sample`` if it is in ``base_frame``, else ValueError (an IMU in ``imu_link`` read as base_link would put its
    mounting rotation into every load estimate)."""
    check_frame('IMU', 'header.frame_id', sample.frame_id, base_frame)
    return sample


class EbdNode(GuardedCallbacksMixin, LeanEventsMixin, Node):
    def __init__(self, **kwargs):
        super().__init__('ebd_node', **kwargs)
        self._watchdog = None
        self.watchdog_period = 0.0  # [s] of the node clock: imu_timeout / WATCHDOG_CHECKS_PER_TIMEOUT (bounded below)
        self.params = ParameterSet(
            self, NODE_PARAMS + vehicle_param_specs() + ebd_param_specs(), build_config, self._apply
        )
        self._cmd_pub = contract_publisher(self, 'wheel_brake_command')
        self._diag_pub = diagnostics_publisher(self)
        self.last_output = None
        self.last_tracking = None
        self.last_command: WheelBrakeCommand | None = None
        self._samples = 0
        self._apply(self.params.config)
        for key, topic in (('correction', 'brake_correction'), ('pedal', 'brake_pedal'), ('odom', 'odom')):
            contract_subscription(self, topic, lambda m, k=key: self.inputs[k].on_msg(m))
        contract_subscription(self, 'imu', self._on_imu)

    def _apply(self, cfg: EbdNodeConfig) -> None:
        self.cfg = cfg
        self.control = TrackedBrakeControl(cfg.vehicle, cfg.ebd, cfg.tracking)
        self.ebd, self.tracker = self.control.ebd, self.control.tracker
        old = getattr(self, 'inputs', {})
        # a delayed input is picked from its last samples (20 Hz correction, 100 Hz pedal: > 1 s of either)
        self.inputs = {
            'correction': InputMonitor(
                'safety_correction', BrakeCorrection.from_msg, cfg.timeouts['correction'], keep=HISTORY
            ),
            'pedal': InputMonitor(
                'brake_pedal',
                lambda m: plausible_pedal(BrakePedal.from_msg(m), cfg.vehicle.mass),
                cfg.timeouts['pedal'],
                keep=HISTORY,
            ),
            'odom': InputMonitor(
                'odom', lambda m: body_frame_odometry(OdometryState.from_msg(m), cfg.base_frame), cfg.timeouts['odom']
            ),
            'imu': InputMonitor(
                'imu',
                lambda m: plausible_imu(body_frame_imu(ImuSample.from_msg(m), cfg.base_frame), *cfg.imu_limits),
                cfg.timeouts['imu'],
            ),
        }
        for key, monitor in self.inputs.items():
            if key in old:
                monitor.adopt(old[key])
        period = max(cfg.timeouts['imu'] / WATCHDOG_CHECKS_PER_TIMEOUT, WATCHDOG_MIN_PERIOD)
        if period != self.watchdog_period:
            if self._watchdog is not None:
                self.destroy_timer(self._watchdog)
            self._watchdog = self.create_timer(period, self._on_watchdog)
            self.watchdog_period = period

    # ------------------------------------------------------------------ inputs
    def _targets(self, now_ns: int, stamp_ns: int) -> tuple[float, float, float, float, bool, list[str]]:
        """(B, correction [N], speed, lateral speed [m/s], odometry fresh, problems) from pedal, correction and
        odometry for the sample stamped ``stamp_ns``."""
        problems = []
        odom = self.inputs['odom']
        B = 0.0
        pedal, p = self.inputs['pedal'].pick(now_ns, self.cfg.delays_ns['pedal'], stamp_ns)
        if p:
            problems.append(p + ' -> B = 0')
        else:
            B = pedal.force
        correction = 0.0
        corr, p = self.inputs['correction'].pick(now_ns, self.cfg.delays_ns['correction'], stamp_ns)
        if p:
            problems.append(p + ' -> driver brake only')
        else:
            correction = corr.f1_minus_b
        speed, lateral, odom_ok = 0.0, 0.0, False
        if p := odom.problem(now_ns):
            problems.append(p + ' -> speed 0 (no aero term), no tracking feedback')
        else:
            speed, lateral = float(odom.value.linear_velocity[0]), float(odom.value.linear_velocity[1])
            odom_ok = True
        return B, correction, speed, lateral, odom_ok, problems

    def _on_imu(self, msg) -> None:
        imu = self.inputs['imu']
        imu.on_msg(msg)
        now = self.get_clock().now().nanoseconds
        if imu.last_error:
            self._diag(now, DiagnosticEntry.ERROR, f'IMU sample rejected: {imu.last_error}', [])
            return
        sample: ImuSample = imu.value
        self._step(now, sample.stamp_ns, sample.linear_acceleration, sample.angular_velocity, static=False)

    def _on_watchdog(self) -> None:
        now = self.get_clock().now().nanoseconds
        problem = self.inputs['imu'].problem(now)
        if problem:
            # No fresh accelerometer data: distribute over the static loads (at rest on flat ground). The estimator
            # is reset after the step too, so that the first real sample does not take a gyro derivative against
            # this step's zero rate.
            self.ebd.estimator.reset()
            self._step(now, now, np.array([0.0, 0.0, GRAVITY]), np.zeros(3), static=True, problem=problem)
            self.ebd.estimator.reset()

    def _step(self, now, stamp_ns, accel, gyro, static: bool, problem: str = '') -> None:
        B, correction, speed, lateral, odom_ok, problems = self._targets(now, stamp_ns)
        try:
            # tracking off (and reset) on static-load commands and without odometry (its speed is the aero term)
            step = self.control.step(
                stamp_ns * 1e-9,
                accel,
                gyro,
                speed,
                B,
                correction,
                self.cfg.yaw_moment_target,
                lateral_speed=lateral,
                track=not static and odom_ok,
            )
        except (EbdInputError, TrackingInputError) as exc:
            self.control.reset_tracking()
            self._diag(now, DiagnosticEntry.ERROR, f'EBD input rejected: {exc}', problems)
            return
        out, track = step.output, step.tracking
        planned, measured, target, feedback = step.planned, step.measured, step.target, step.feedback
        self.last_output = out
        self.last_tracking = track
        alloc = out.allocation
        cmd = WheelBrakeCommand(stamp_ns=stamp_ns, torque=np.maximum(out.allocation.torques, 0.0))
        self.last_command = cmd
        self._cmd_pub.publish(cmd.to_msg())
        est = out.estimate
        if track is not None and track.at_bound:
            problems.append(f'tracking feedback at its bound {track.feedback:.1f} N')
        if est.filter_reset and est.filter_reset != 'first sample':
            # e.g. time went backwards (bag loop, sim reset) or an IMU gap: this sample has no gyro derivative.
            problems.append(f'IMU derivative filter reset ({est.filter_reset})')
        level = DiagnosticEntry.OK
        if problems:
            level = DiagnosticEntry.WARN
        if static:
            level = DiagnosticEntry.ERROR
            problems = [problem + ' -> static-load split', *problems]
        if alloc.status.name != 'OPTIMAL':
            level = DiagnosticEntry.ERROR
            problems.append(f'OSQP {alloc.solver_status}: fallback split')
        # What this cycle used, exactly, so that nonplanar-replay --check can recompute it: every sample.
        values = [
            ('source', 'static' if static else 'imu'),
            ('imu_stamp_ns', str(stamp_ns)),
            ('target_N', repr(float(target))),
            ('speed_mps', repr(float(speed))),
            ('lateral_speed_mps', repr(float(lateral))),
            ('planned_N', repr(float(planned))),
            ('correction_N', repr(float(correction))),
            ('measured_N', repr(measured)),
            ('tracking_feedback_N', repr(float(feedback))),
            ('tracking', track.state if track is not None else 'off'),
        ]
        self._samples += 1
        if level != DiagnosticEntry.OK or alloc.saturated or self._samples % FULL_DIAGNOSTICS_EVERY == 1:
            # The full picture at 10 Hz (and whenever something is wrong): 100 Hz of it cost ~15 % of the node.
            values += [(f'load_{w}_N', f'{est.contact_loads[i]:.1f}') for i, w in enumerate(WHEEL_NAMES)]
            values += [(f'torque_{w}_Nm', f'{alloc.torques[i]:.1f}') for i, w in enumerate(WHEEL_NAMES)]
            values += [
                ('force_requested_N', f'{alloc.force_requested:.1f}'),
                ('force_achieved_N', f'{alloc.force_achieved:.1f}'),
                ('saturated', str(alloc.saturated)),
                ('wheel_lift', str(bool(est.wheel_lift))),
                ('solver_status', alloc.solver_status),
                ('solve_ms', f'{alloc.solve_time * 1e3:.3f}'),
            ]
        message = '; '.join(problems) or ('saturated: best achievable force' if alloc.saturated else 'ok')
        if alloc.saturated and level == DiagnosticEntry.OK:
            level = DiagnosticEntry.WARN
        publish_diagnostics(
            self, self._diag_pub, now, [DiagnosticEntry('allocation', level, message, values=tuple(values))]
        )

    def on_callback_fault(self, where: str, exc: Exception) -> None:
        """A callback raised (contained by :mod:`.guard`): the driver's brake alone, over the static loads."""
        now = self.get_clock().now().nanoseconds
        self.control.reset_tracking()
        pedal = self.inputs['pedal'].value
        torques = self.ebd.driver_only_torques(pedal.force if pedal is not None else 0.0)
        cmd = WheelBrakeCommand(stamp_ns=now, torque=torques)
        self.last_command = cmd
        self._cmd_pub.publish(cmd.to_msg())
        entry = fault_entry('allocation', where, exc, "driver's brake only, split over the static loads")
        publish_diagnostics(self, self._diag_pub, now, [entry])

    def _diag(self, now, level, message, problems) -> None:
        publish_diagnostics(
            self, self._diag_pub, now, [DiagnosticEntry('allocation', level, '; '.join([message, *problems]))]
        )


def main(args=None) -> int:
    return run_node(EbdNode, args, param_specs=lambda: NODE_PARAMS + vehicle_param_specs() + ebd_param_specs())


if __name__ == '__main__':
    raise SystemExit(main())
