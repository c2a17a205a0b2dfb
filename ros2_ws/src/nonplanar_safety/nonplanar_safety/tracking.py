"""Deceleration tracking: a bounded integral feedback that makes the measured brake force follow the plan.

ROS-free core (no clock reads: the caller passes the time). The EBD turns a planned longitudinal tire force
``F_plan = B + c`` (driver's brake B plus the safety correction c, braking < 0) into brake torques; model errors
(tire, brake gain, wheel inertia, the tire's combined-slip limit) leave a steady error between the force the car
achieves and the plan. :class:`DecelerationTracker` measures that error on the net longitudinal tire force the
accelerometer gives (``LoadEstimate.tire_force[0]`` = m a_x - F_aero,x, see :mod:`nonplanar_safety.ebd`) and
adds a feedback ``u`` to the force the allocator is given: ``F_alloc = B + c + u``.

Law (per sample at time t, step dt)::

    r   <- r + (1 - exp(-dt / tau_ref)) (F_plan - r)      reference: the plan through the nominal actuator lag
    e    = r - F_measured                                  [N], < 0: the car brakes less than expected
    u   <- clip(u + dt e / T_i, -b(c), b(c))               integral action, clamped at the authority bound
    b(c) = min(authority_fraction |c| + authority_absolute, |c|)

* Reference model: comparing the measurement with the plan itself would integrate the actuator's own lag at
  every change of the plan (about ``F tau / T_i``: a quarter of a step with tau = 0.12 s, T_i = 0.5 s) and
  overshoot; through the nominal lag ``tau_ref`` only the model error is integrated. A wrong ``tau_ref`` leaves
  a transient of about ``F (tau - tau_ref) / T_i`` at a step F of the plan, and its sign matters: an actuator
  slower than ``tau_ref`` gets extra braking (8.6 % of a step at most for 0.12 s against 0.04 s), a faster one
  less. The default, 0.04 s, is the shipped simulator's brake (config/sim.yaml) and at the fast end of hydraulic
  brakes, so that an error in it errs towards braking.
* Integral only (no proportional term): a P term acts on the accelerometer directly (its noise, road bumps and
  pitch oscillation go straight into the brake command) and does not change the steady state, which is what the
  feedback is for; the plan's own changes are fed forward already (F_plan goes to the allocator unfiltered).
* Integral time: T_i = 0.5 s (default) against the actuator lag tau = 0.12 s: the loop ``K / (T_i s (tau s+1))``
  crosses over at 1.76 rad/s (plant gain K = 0.9) with 78 deg phase margin; it keeps 45 deg with 0.33 s of extra
  delay and is stable up to 0.77 s (the 10 ms IMU period and the lockstep delays are far below that). A steady error
  decays as exp(-K t / T_i): to a tenth in 1.3 s, within a braking manoeuvre of a few seconds.
* Authority bound: at most ``authority_fraction`` (0.3) of the correction plus ``authority_absolute`` (200 N),
  never more than |c| itself. 0.3 covers twice the 15 % shortfall measured on the u-turn (plan 4.76 m/s^2,
  achieved 4.05); 200 N (0.014 g for a 1500 kg car) lets a small correction cover the error on the driver's
  share, e.g. 10 % of a 2 kN pedal force. The cap at |c| keeps ``c + u <= 0``: the feedback never takes away
  the driver's own braking and at most doubles the correction. A wrong accelerometer can move the brake force
  by at most that bound.
* Anti-windup: the state is clamped to the bound (no integration past it, and a shrinking bound pulls it in);
  with ``saturated=True`` (the allocation could not give the braking it was asked) there is no integration
  towards more braking, and the reference is held at no more braking than the measured force, so that it does not
  run ahead of what the brakes give and kick the integrator when the plan comes back in reach.
* Off and reset: the feedback is exactly 0 and its state is reset whenever the correction does not ask for braking
  (``c >= 0``): the driver's braking alone is never modified (no false intervention). As the correction fades,
  the bound b(c) -> 0 pulls the feedback down with it (continuous at the end of the correction). Also reset (and
  no feedback on that sample): the first sample, time going backwards, a gap > ``max_sample_gap``, the tracker
  disabled; the reference then starts from the measured force (braking part, ``min(F_measured, 0)``): what the
  brakes give at that moment, so that a plan that changes right then is not taken as a tracking error. A
  duplicate stamp (dt = 0) changes nothing. Non-finite input raises :class:`TrackingInputError` and leaves the
  state as it was.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from .schema import ParamSchema, field_meta

__all__ = ['DecelerationTracker', 'TrackingInputError', 'TrackingOutput', 'TrackingParams', 'TrackingParamsError']


class TrackingParamsError(ValueError):
    """Invalid tracking parameter set; the message names the field."""


class TrackingInputError(ValueError):
    """Non-finite or non-numeric tracker input; the message names the field."""


@dataclass(frozen=True)
class TrackingParams(ParamSchema, error=TrackingParamsError, owner='tracking'):
    """Tuning of :class:`DecelerationTracker` (SI), validated on construction; ``metadata`` as EbdParams'."""

    enable: bool = field(default=True, metadata=field_meta('feedback on the measured brake force on (false: always 0)'))
    integral_time: float = field(
        default=0.5,
        metadata=field_meta(
            'integral time T_i [s]: du/dt = e / T_i',
            0.1,
            20.0,
            'below 0.1 s the loop crosses over beyond the brake lag corner (50 deg phase margin at 0.1 s, lag 0.12 s)',
        ),
    )
    reference_time_constant: float = field(
        default=0.04,
        metadata=field_meta(
            'nominal brake actuator lag the plan is compared through [s] (the fastest the brakes have); 0 = the plan',
            0.0,
            1.0,
            'a brake actuator slower than 1 s is a fault',
        ),
    )
    authority_fraction: float = field(
        default=0.3,
        metadata=field_meta(
            'feedback bound: this fraction of |correction| [1] (plus authority_absolute, at most |correction|)',
            0.0,
            1.0,
            'above 1 the bound is |correction| anyway',
        ),
    )
    authority_absolute: float = field(
        default=200.0,
        metadata=field_meta(
            'feedback bound: this much on top of the fraction [N] (at most |correction| in all)',
            0.0,
            1e5,
            'the largest car brake force',
        ),
    )
    max_sample_gap: float = field(
        default=0.25, metadata=field_meta('samples further apart than this reset the feedback [s]', 1e-3, 10.0)
    )


@dataclass(frozen=True)
class TrackingOutput:
    """One tracker step. Forces [N], braking < 0.

    ``feedback`` u to add to the allocated force; ``active``: the feedback is engaged (enabled, c < 0, no reset on
    this sample); ``bound`` b(c) >= 0; ``at_bound``: u sits on the bound; ``held``: the allocation is saturated,
    no integration towards more braking; ``reference`` the plan through the nominal lag; ``error``
    reference - measured (0 when not active); ``reset``: why the state was reset on this sample ('' if not).
    """

    feedback: float
    active: bool
    bound: float
    at_bound: bool
    held: bool
    reference: float
    error: float
    reset: str = ''

    @property
    def state(self) -> str:
        """'off', 'active', 'at_bound' or 'held' (for diagnostics)."""
        if not self.active:
            return 'off'
        return 'held' if self.held else ('at_bound' if self.at_bound else 'active')


def _number(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) and not hasattr(value, '__float__'):
        raise TrackingInputError(f'{name} must be a number, got {value!r}')
    try:
        x = float(value)
    except (TypeError, ValueError) as exc:
        raise TrackingInputError(f'{name} must be a number, got {value!r}') from exc
    if not math.isfinite(x):
        raise TrackingInputError(f'{name} must be finite, got {x}')
    return x


class DecelerationTracker:
    """Bounded integral feedback on the measured longitudinal tire force (module docstring); one per vehicle."""

    def __init__(self, params: TrackingParams | None = None):
        self.params = params if params is not None else TrackingParams()
        self._t: float | None = None
        self._reference = 0.0
        self._u = 0.0

    @property
    def feedback(self) -> float:
        """The current feedback u [N] (0 when off)."""
        return self._u

    def reset(self) -> None:
        """Forget the state: feedback 0; the next sample is treated as the first."""
        self._t = None
        self._reference = 0.0
        self._u = 0.0

    def bound(self, correction: float) -> float:
        """Authority bound b(c) [N] >= 0 for the correction c [N]: 0 unless c < 0."""
        c = _number('correction', correction)
        if c >= 0.0:
            return 0.0
        p = self.params
        return min(p.authority_fraction * -c + p.authority_absolute, -c)

    def update(
        self, t: float, force_target: float, measured_force: float, correction: float, saturated: bool = False
    ) -> TrackingOutput:
        """One sample at time ``t`` [s].

        ``force_target``: the planned total force B + c [N] (braking < 0; positive values count as 0, brakes
        only); ``measured_force``: the measured longitudinal tire force [N]; ``correction``: the safety correction
        c [N] (the feedback is on only while c < 0); ``saturated``: the last allocation could not give the braking
        it was asked (no integration towards more braking). Returns the feedback to add to the allocated force.
        Raises :class:`TrackingInputError` on non-finite input, with the state unchanged.
        """
        t = _number('t', t)
        plan = min(_number('force_target', force_target), 0.0)
        y = _number('measured_force', measured_force)
        c = _number('correction', correction)
        p = self.params
        reason = ''
        if not p.enable:
            reason = 'disabled'
        elif self._t is None:
            reason = 'first sample'
        elif t < self._t:
            reason = f'time went backwards by {self._t - t:.6g} s'
        elif t - self._t > p.max_sample_gap:
            reason = f'sample gap {t - self._t:.6g} s > max_sample_gap'
        bound = self.bound(c)
        if reason:
            self._t = t if p.enable else None
            self._reference, self._u = min(y, 0.0), 0.0
            return TrackingOutput(0.0, False, bound, False, False, self._reference, 0.0, reason)
        dt = t - self._t
        self._t = t
        tau = p.reference_time_constant
        if dt > 0.0:
            alpha = 1.0 if tau == 0.0 else -math.expm1(-dt / tau)
            self._reference += alpha * (plan - self._reference)
        if saturated:  # the brakes give no more than this: the reference does not run ahead of them
            self._reference = max(self._reference, min(y, 0.0))
        if c >= 0.0:
            self._u = 0.0
            return TrackingOutput(0.0, False, 0.0, False, False, self._reference, 0.0)
        error = self._reference - y
        step = dt * error / p.integral_time
        held = bool(saturated)
        if held and step < 0.0:
            step = 0.0
        u = self._u + step
        u = -bound if u < -bound else (bound if u > bound else u)
        self._u = u
        at_bound = bound > 0.0 and abs(u) >= bound
        return TrackingOutput(u, True, bound, at_bound, held, self._reference, error)
