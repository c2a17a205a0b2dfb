"""Wheel-load estimation: the four wheel normal loads from one IMU sample (ROS-free).

:func:`estimate_wheel_loads` is the stateless estimate, :class:`WheelLoadEstimator` adds the filtered gyro derivative
over successive samples; both return a :class:`LoadEstimate`.

An accelerometer measures proper acceleration (specific force), ``a = a_coord - g_vec``; with
Newton ``m a_coord = F_nongrav + m g_vec`` this is ``a = F_nongrav / m``: the accelerometer sees
every force but gravity. (The paper prints ``a_proper = a_coord - g = F^b/m - g``; that holds
with ``F^b`` the *total* force including gravity, so both readings agree: ``m a = F_nongrav``.)
The non-gravity force is tire force plus aero, so the net tire force in body axes is::

    F_tire = m a - F_aero(v),   F_aero = (-c_d v|v|, 0, -c_l v^2)   (no lateral speed)

(drag opposing the motion, downforce along -e3; ``c_d``, ``c_l`` are
``VehicleParams.drag_coefficient`` / ``lift_coefficient``). The Euler equations of the rigid
body (paper eq. 6; gravity has no moment about the CoM, aero is assumed to act at the CoM)
give the roll and pitch moments of the tire forces about the CoM::

    K1 = I1 w1_dot + (I3 - I2) w2 w3,      K2 = I2 w2_dot + (I1 - I3) w3 w1

and removing the moments of the tangential tire forces acting at the contact patches, a
height ``h`` below the CoM (paper eq. 11): ``K1N = K1 - F2 h``, ``K2N = K2 + F1 h``.
:func:`nonplanar_safety.vehicle.wheel_loads` (the one load-transfer model shared with the
safety constraints) then gives the four normal loads from ``(F3, K1N, K2N)``.

Assumptions (each one is a modelling error source):

* rigid body, principal axes of inertia along the body axes (no products of inertia);
* no suspension travel: the body frame stays the road-tangent frame (ISO: x forward, y left,
  z along the surface normal) and ``h`` = ``VehicleParams.com_height`` is constant;
* the IMU sits at the centre of mass with its axes along the body axes (no lever-arm or
  mounting-angle compensation), outputs specific force [m/s^2] and angular rate [rad/s];
* aero: drag opposing the body velocity and downforce along -e3
  (:func:`~nonplanar_safety.ebd.wheels.aero_force`), acting at the CoM (no aero moments, no wind); ``v`` is the
  signed longitudinal speed [m/s], the lateral speed is optional (default 0: drag along body x only);
* the gyro derivative ``w_dot`` comes from a first-order low-pass (time constant
  ``EbdParams.gyro_derivative_time_constant``) on the finite difference of successive rates.
  On the first sample, after a filter reset, the derivative is taken as zero (steady-rate
  assumption) and ``LoadEstimate.derivative_valid`` is False. A reset happens when the time
  stamp does not increase (``dt <= 0``: time going backwards, e.g. a bag loop or sim reset, or a
  duplicate stamp) or jumps by more than ``EbdParams.max_sample_gap``. A sample that stood alone after
  :meth:`WheelLoadEstimator.reset` (e.g. a node's static-load step while the IMU was stale, stamped with the
  node's clock) does not count as the stream's time: a later sample stamped before it is measured against the
  last sample before the reset, and reported as the gap since then ("gap of X s"), or as time going backwards
  only when it is earlier than that sample too.

Estimated loads may come out negative (a lifting wheel, or sensor noise); ``LoadEstimate.loads``
keeps the raw values, ``LoadEstimate.contact_loads`` clips them at zero for the allocator and
``wheel_lift`` flags it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from nonplanar_safety.ebd_params import EbdParams
from nonplanar_safety.vehicle import WHEEL_NAMES, VehicleParams, wheel_loads

from .inputs import checked_scalar, checked_vector
from .wheels import X, Y, Z, tire_force

__all__ = ['LoadEstimate', 'WheelLoadEstimator', 'estimate_wheel_loads']


@dataclass(frozen=True)
class LoadEstimate:
    """Wheel loads estimated from one IMU sample (body axes, SI).

    ``tire_force`` (3,) [N] net tire force (F1, F2, F3); ``roll_moment``/``pitch_moment`` [N m] the
    Euler moments K1, K2; ``roll_moment_normal``/``pitch_moment_normal`` [N m] K1N, K2N;
    ``loads`` (4,) [N] raw normal loads fl, fr, rl, rr (may be negative); ``contact_loads`` (4,)
    [N] the same clipped at 0; ``gyro_rate`` (3,) [rad/s^2] the filtered derivative used.
    """

    t: float
    tire_force: np.ndarray
    roll_moment: float
    pitch_moment: float
    roll_moment_normal: float
    pitch_moment_normal: float
    loads: np.ndarray
    contact_loads: np.ndarray
    gyro_rate: np.ndarray
    derivative_valid: bool = True
    filter_reset: str = ''  #: '' or why the derivative filter was reset on this sample

    @property
    def wheel_lift(self) -> bool:
        """True when at least one raw load is negative (wheel off the ground per the model)."""
        return bool(np.any(self.loads < 0.0))

    @property
    def lateral_force(self) -> float:
        """F2 [N], the measured net lateral tire force."""
        return float(self.tire_force[Y])

    def as_dict(self) -> dict[str, object]:
        """Flat, JSON-friendly view (for diagnostics): loads per wheel [N], F1..F3 [N], K1N, K2N [N m], flags."""
        out: dict[str, object] = {f'load_{w}': float(self.loads[k]) for k, w in enumerate(WHEEL_NAMES)}
        out.update({f'F{i + 1}': float(self.tire_force[i]) for i in range(3)})
        out.update(
            K1N=self.roll_moment_normal,
            K2N=self.pitch_moment_normal,
            wheel_lift=self.wheel_lift,
            derivative_valid=self.derivative_valid,
            filter_reset=self.filter_reset,
        )
        return out


def estimate_wheel_loads(
    vehicle: VehicleParams, accel, gyro, gyro_rate, speed: float, t: float = 0.0, lateral_speed: float = 0.0
) -> LoadEstimate:
    """Stateless estimate: loads from specific force ``accel`` (3,) [m/s^2], rate ``gyro`` (3,) [rad/s],
    rate derivative ``gyro_rate`` (3,) [rad/s^2], signed speed and lateral speed [m/s] (for aero).
    See the module docstring.

    Raises :class:`EbdInputError` on NaN/Inf or wrong shapes.
    """
    a = checked_vector('accel', accel, 3)
    w = checked_vector('gyro', gyro, 3)
    wd = checked_vector('gyro_rate', gyro_rate, 3)
    v = checked_scalar('speed', speed)
    v2 = checked_scalar('lateral_speed', lateral_speed)
    h = vehicle.com_height
    I1, I2, I3 = vehicle.inertia_roll, vehicle.inertia_pitch, vehicle.inertia_yaw
    F = tire_force(vehicle, a, v, v2)
    K1 = I1 * wd[X] + (I3 - I2) * w[Y] * w[Z]
    K2 = I2 * wd[Y] + (I1 - I3) * w[Z] * w[X]
    K1N = K1 - F[Y] * h
    K2N = K2 + F[X] * h
    loads = wheel_loads(vehicle, F[Z], K1N, K2N)
    return LoadEstimate(
        t=float(t),
        tire_force=F,
        roll_moment=float(K1),
        pitch_moment=float(K2),
        roll_moment_normal=float(K1N),
        pitch_moment_normal=float(K2N),
        loads=loads,
        contact_loads=np.maximum(loads, 0.0),
        gyro_rate=wd,
    )


class WheelLoadEstimator:
    """Stateful estimator: holds the gyro-derivative filter. Call :meth:`update` per IMU sample."""

    def __init__(self, vehicle: VehicleParams, params: EbdParams | None = None):
        self.vehicle = vehicle
        self.params = params if params is not None else EbdParams()
        self._t: float | None = None
        self._lone = False  # the last sample was the first after a reset
        self._t_before_reset: float | None = None  # the last sample before the reset(s) (module docstring)
        self.reset()

    def reset(self) -> None:
        """Forget the filter state; the next sample is treated as the first. The time of the last sample before
        the reset is kept for the filter-reset message only (module docstring)."""
        if self._t is not None and not self._lone:
            self._t_before_reset = self._t
        self._t = None
        self._lone = False
        self._w = np.zeros(3)
        self._wd = np.zeros(3)
        self._have_derivative = False

    def update(self, t: float, accel, gyro, speed: float, lateral_speed: float = 0.0) -> LoadEstimate:
        """One IMU sample at time ``t`` [s]: specific force (3,) [m/s^2], rate (3,) [rad/s], speed [m/s]
        (and optionally the lateral speed [m/s], for the aero drag).

        Inputs are validated before the filter state changes: a bad sample raises
        :class:`EbdInputError` and leaves the estimator as it was.
        """
        t = checked_scalar('t', t)
        w = checked_vector('gyro', gyro, 3)
        checked_vector('accel', accel, 3)
        checked_scalar('speed', speed)
        checked_scalar('lateral_speed', lateral_speed)
        reason = ''
        if self._t is None:
            reason = 'first sample'
        else:
            dt = t - self._t
            if dt < 0.0 and self._lone and self._t_before_reset is not None:
                # the previous sample stood alone after a reset: measured against the stream before it
                gap = t - self._t_before_reset
                if gap < 0.0:
                    reason = f'time went backwards by {-gap:.6g} s'
                elif gap == 0.0:
                    reason = 'duplicate time stamp'
                else:
                    reason = f'gap of {gap:.6g} s since the last sample before the filter reset'
            elif dt < 0.0:
                reason = f'time went backwards by {-dt:.6g} s'
            elif dt == 0.0:
                reason = 'duplicate time stamp'
            elif dt > self.params.max_sample_gap:
                reason = f'gap of {dt:.6g} s > max_sample_gap ({self.params.max_sample_gap:g} s)'
        if reason:
            self._wd = np.zeros(3)
            self._have_derivative = False
        else:
            dt = t - self._t
            tau = self.params.gyro_derivative_time_constant
            alpha = 1.0 if tau == 0.0 else -math.expm1(-dt / tau)
            self._wd = self._wd + alpha * ((w - self._w) / dt - self._wd)
            self._have_derivative = True
        self._lone = self._t is None
        self._t, self._w = t, w
        est = estimate_wheel_loads(self.vehicle, accel, w, self._wd, speed, t, lateral_speed)
        return dataclasses.replace(est, derivative_valid=self._have_derivative, filter_reset=reason)
