"""Estimating the available adherence from what a car measures: a utilisation lower bound and a drop detector.

Inputs per sample (:class:`EstimatorSample`): the IMU's specific force and yaw rate in the body frame, the
speed over ground, the four wheel speeds. Time is passed in (``t``). No rclpy, no messages.

**Utilisation lower bound** (always valid, needs no tire model and no excitation). Each tire transmits at most mu
times its normal load, so the tires together transmit at most mu times the sum of the loads:
``|sum F_i,horizontal| <= sum |F_i,h| <= mu sum N_i``. The accelerometer measures the non-gravity force per mass,
tires plus aerodynamics, in the body frame (road-aligned: x forward, z along the road normal), so the utilisation

    u = |(f_x + c_d v^2 / m, f_y)| / (f_z + c_l v^2 / m)

(the tires' force, :func:`~nonplanar_safety.ebd.wheels.tire_force`: the drag c_d added back, and the downforce
c_l, which the tires carry but the accelerometer does not see, added to the normal) satisfies u <= mu wherever the
car is, sliding or not.
:class:`FrictionEstimator` publishes the largest ``u_filtered - margin`` of the last ``window`` seconds as
``lower_bound``: the moving average over ``filter_time`` takes the accelerometer's white noise down by
sqrt(filter_time / dt), and ``margin`` covers what is left plus the body's roll and pitch against the road (2 deg
is 0.035 g) and a load-dependent peak (a loaded tire's peak is a few per cent below mu: ``margins.py``). Where it
fails: it proves only what the driver has used (cruising straight, u ~ 0.01: it says "at least 0"); it describes
the road of the last ``window`` seconds, so right after the car enters a wetter patch it can exceed the patch's mu
for up to ``window``; a body tilt or an accelerometer bias beyond ``margin`` makes it optimistic by the excess.

**Drop detector** (wheel slip beyond what the assumed mu allows). A tire of adherence mu at utilisation rho slips
about ``kappa = (3 mu / C) (1 - (1 - rho / mu)^(1/3))`` (the brush model, :func:`brush_slip`; ``C =
slip_stiffness``, K_x / N: 15-30 on asphalt, 20 in the simulator's tire). When a wheel slips more than
``drop_factor`` times that at the car's utilisation and the mu the plan assumes (the map's), plus the wheel
speeds' noise ``slip_noise``, the road gives less than assumed (the factor covers the load transfer: a lightly
loaded wheel runs at a higher utilisation than the car); likewise when the car slides sideways: the sideslip rate
``a_y / v - r`` integrated with a leak of ``sideslip_time`` (a slide grows it, the transient of a curvature step
decays) beyond ``sideslip``. Either held for ``drop_confirm`` seconds is a confirmed drop: the road gives about the
utilisation reached, and the estimate becomes ``max(lower_bound, u_filtered)`` with confidence
``drop_confidence``, applying ``drop_distance`` ahead, for ``drop_hold`` seconds after the last detection. A
detection shorter than ``drop_confirm`` (a wheel-speed spike, a kerb) is reported (``drop``) but confirms nothing:
its confidence stays 0, below any planner threshold, so a false detection does not change the plan. Where it
fails: it needs the tires near their limit, i.e. it sees a drop only once the car uses the grip that is missing (on
an unannounced wet patch: in it, not before it); ``slip_stiffness`` is the tire's, not measured here (a softer tire,
a winter tire, reads as an early drop); wheel slip from a driven axle's wheel spin is read the same way.

Not implemented: the slip-slope estimate of F. Gustafsson ("Slip-based tire-road friction estimation", Automatica
33(6), 1997), which fits the low-slip slope rho / kappa and maps it to a surface class. In the simulator's Magic
Formula tire the low-slip stiffness does not depend on mu (B C D = K_x is fixed, mu scales the peak D only), so the
slope carries no information about mu there; on real tires it does (Gustafsson: asphalt against snow), and a fit
of the nonlinear range needs a tire model this estimator does not assume. So without a confirmed drop the estimate
has confidence 0 and only the lower bound is stated.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, fields

import numpy as np

from .ebd.wheels import tire_force, wheel_positions
from .road.friction import MAX_MU, MIN_MU
from .road.surface import GRAVITY
from .vehicle import VehicleParams

__all__ = [
    'EstimatorError',
    'EstimatorParams',
    'EstimatorSample',
    'FrictionEstimate',
    'FrictionEstimator',
    'brush_slip',
]

#: Below this speed [m/s] slips and sideslip rates are not computed (their denominators vanish).
MIN_SPEED = 2.0


class EstimatorError(ValueError):
    """Invalid estimator parameters or input; the message names the field."""


@dataclass(frozen=True)
class EstimatorParams:
    """Settings of :class:`FrictionEstimator` (module docstring), SI.

    Attributes:
        window: the lower bound is the largest filtered utilisation of the last ``window`` [s].
        filter_time: moving-average length of the specific force [s].
        margin: subtracted from the filtered utilisation [1].
        slip_stiffness: C_kappa, longitudinal slip stiffness per unit load of the tire [1].
        slip_noise: wheel slip within the wheel speeds' noise [1].
        drop_factor: a slip this many times the brush tire's at the assumed mu is a drop [1].
        sideslip: a sideslip angle change beyond this is a sideways slide [rad] (the sideslip rate integrated with
            a leak of ``sideslip_time``).
        sideslip_time: leak time constant of that integral [s] (a slide grows it, a transient decays).
        drop_confirm: a detection held this long is a confirmed drop [s].
        drop_hold: a confirmed drop is reported this long after the last detection [s].
        drop_confidence: the estimate's confidence after a confirmed drop, in (0, 1].
        drop_distance: how far ahead a confirmed drop's estimate applies [m].
        wheel_radius: rolling radius [m].
    """

    window: float = 0.5
    filter_time: float = 0.1
    margin: float = 0.05
    slip_stiffness: float = 20.0
    slip_noise: float = 0.01
    drop_factor: float = 3.0
    sideslip: float = 0.05
    sideslip_time: float = 1.0
    drop_confirm: float = 0.1
    drop_hold: float = 2.0
    drop_confidence: float = 0.8
    drop_distance: float = 30.0
    wheel_radius: float = 0.31

    #: name -> (lo, hi), inclusive; every value must be finite
    LIMITS = {
        'window': (0.01, 60.0),
        'filter_time': (0.0, 5.0),
        'margin': (0.0, 1.0),
        'slip_stiffness': (1.0, 100.0),
        'slip_noise': (0.0, 0.5),
        'drop_factor': (1.0, 100.0),
        'sideslip': (0.001, 1.0),
        'sideslip_time': (0.01, 60.0),
        'drop_confirm': (0.0, 5.0),
        'drop_hold': (0.0, 60.0),
        'drop_confidence': (0.01, 1.0),
        'drop_distance': (0.0, 2000.0),
        'wheel_radius': (0.05, 2.0),
    }

    def __post_init__(self):
        for f in fields(self):
            lo, hi = self.LIMITS[f.name]
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not (lo <= value <= hi):
                raise EstimatorError(
                    f'estimator parameter {f.name!r} must be a number in [{lo:g}, {hi:g}], got {value!r}'
                )


@dataclass(frozen=True)
class EstimatorSample:
    """One measurement.

    Attributes:
        t: time [s] (increasing).
        specific_force: (3,) accelerometer reading in the body frame (x forward, y left, z road normal) [m/s^2].
        yaw_rate: gyro z [rad/s].
        speed: longitudinal speed over ground v1 [m/s] (odometry).
        wheel_speed: (4,) angular speeds of fl, fr, rl, rr [rad/s].
        gravity_body: (3,) gravity in the body frame [m/s^2] (``R_world_body.T @ (0, 0, -g)`` from the odometry's
            attitude): the kinematic acceleration is ``specific_force + gravity_body`` (on a bank f_y alone is not).
    """

    t: float
    specific_force: tuple
    yaw_rate: float
    speed: float
    wheel_speed: tuple
    gravity_body: tuple = (0.0, 0.0, -GRAVITY)


@dataclass(frozen=True)
class FrictionEstimate:
    """What the estimator says after a sample.

    Attributes:
        mu: the estimate [1] (the lower bound, at least MIN_MU, while nothing is confirmed).
        confidence: 0 without a confirmed drop, ``drop_confidence`` while one is held.
        distance: how far ahead it applies [m] (0 without a confirmed drop).
        lower_bound: the utilisation lower bound [1].
        drop: a detection in this sample (confirmed or not).
        confirmed: a confirmed drop is held.
        utilisation: the filtered utilisation of this sample [1].
    """

    mu: float
    confidence: float
    distance: float
    lower_bound: float
    drop: bool
    confirmed: bool
    utilisation: float


class FrictionEstimator:
    """The lower bound and the drop detector of the module docstring, one :meth:`update` per sample."""

    def __init__(self, vehicle: VehicleParams, params: EstimatorParams | None = None):
        self.vehicle = vehicle
        self.params = params if params is not None else EstimatorParams()
        if not isinstance(self.params, EstimatorParams):
            raise EstimatorError(f'params must be EstimatorParams, got {params!r}')
        # lateral offsets y_i of fl, fr, rl, rr (for the yaw-rate part of each wheel's speed)
        self._y = wheel_positions(vehicle)[:, 1]
        self.reset()

    def reset(self) -> None:
        """Forget every sample."""
        self._forces: deque[tuple[float, np.ndarray]] = deque()
        self._sum = np.zeros(3)
        self._utilisation: deque[tuple[float, float]] = deque()  # (t, u - margin), decreasing values kept
        self._detected_since: float | None = None
        self._confirmed_until = -math.inf
        self._drop_mu = 0.0
        self._t: float | None = None
        self._sideslip = 0.0  # leaky integral of the sideslip rate [rad]

    def update(self, sample: EstimatorSample, assumed_mu: float | None = None) -> FrictionEstimate:
        """Take one sample (module docstring); ``assumed_mu`` is the adherence the plan assumes under the car (the
        map's, or the default; None: the vehicle's mu). Raises EstimatorError for non-finite input or time going
        back."""
        p = self.params
        dt = 0.0 if self._t is None else float(sample.t) - self._t
        t, f, w = self._check(sample)
        mu_assumed = self.vehicle.mu if assumed_mu is None else float(assumed_mu)
        if not MIN_MU <= mu_assumed <= MAX_MU:
            raise EstimatorError(f'assumed_mu must be in [{MIN_MU}, {MAX_MU}], got {assumed_mu!r}')
        # moving average of the specific force over filter_time
        self._forces.append((t, f))
        self._sum += f
        while self._forces and self._forces[0][0] < t - p.filter_time - 1e-12:
            self._sum -= self._forces.popleft()[1]
        v = max(sample.speed, 0.0)
        # the tires' force: the specific force times the mass, less the aerodynamic force (drag along -x, downforce
        # along -z), which the accelerometer measures with them
        fx, fy, fz = tire_force(self.vehicle, self._sum / len(self._forces), v)
        u = math.hypot(fx, fy) / fz if fz > 0.0 else 0.0
        # running maximum over the window (a monotone deque)
        bound_value = u - p.margin
        while self._utilisation and self._utilisation[-1][1] <= bound_value:
            self._utilisation.pop()
        self._utilisation.append((t, bound_value))
        while self._utilisation[0][0] < t - p.window - 1e-12:
            self._utilisation.popleft()
        lower = min(max(self._utilisation[0][1], 0.0), MAX_MU)
        drop = self._detect(sample, u, w, v, dt, mu_assumed)
        if drop:
            if self._detected_since is None:
                self._detected_since = t
            if t - self._detected_since >= p.drop_confirm - 1e-12:
                # a new confirmed drop: the utilisation reached now; one held: the highest reached since
                self._drop_mu = u if t >= self._confirmed_until else max(self._drop_mu, u)
                self._confirmed_until = t + p.drop_hold
        else:
            self._detected_since = None
        confirmed = t < self._confirmed_until
        if confirmed:
            mu = min(max(self._drop_mu, lower, MIN_MU), MAX_MU)
            return FrictionEstimate(mu, p.drop_confidence, p.drop_distance, lower, drop, True, u)
        return FrictionEstimate(max(lower, MIN_MU), 0.0, 0.0, lower, drop, False, u)

    def _check(self, sample: EstimatorSample) -> tuple[float, np.ndarray, np.ndarray]:
        t = float(sample.t)
        f = np.asarray(sample.specific_force, dtype=float)
        w = np.asarray(sample.wheel_speed, dtype=float)
        if f.shape != (3,) or w.shape != (4,):
            raise EstimatorError(f'specific_force must be (3,) and wheel_speed (4,), got {f.shape} and {w.shape}')
        g = np.asarray(sample.gravity_body, dtype=float)
        values = (t, sample.yaw_rate, sample.speed)
        finite = np.isfinite(f).all() and np.isfinite(w).all() and g.shape == (3,) and np.isfinite(g).all()
        if not (all(math.isfinite(x) for x in values) and finite):
            raise EstimatorError('estimator sample: non-finite value')
        if self._t is not None and t < self._t:
            raise EstimatorError(f'estimator sample: time went back from {self._t} to {t} s')
        self._t = t
        return t, f, w

    def _detect(self, sample: EstimatorSample, u: float, w: np.ndarray, v: float, dt: float, mu: float) -> bool:
        """A wheel slipping past what a tire of adherence ``mu`` would at utilisation ``u``, or a sideways slide
        (module docstring)."""
        p = self.params
        if v < MIN_SPEED:  # no sideslip below it: the integral starts again from 0
            self._sideslip = 0.0
            return False
        lateral = sample.specific_force[1] + sample.gravity_body[1]  # kinematic, gravity's share on a bank added back
        rate = lateral / v - sample.yaw_rate
        self._sideslip += dt * (rate - self._sideslip / p.sideslip_time)
        ground = v - sample.yaw_rate * self._y  # each wheel's longitudinal ground speed (small steer angles)
        slip = np.abs(w * p.wheel_radius - ground) / np.maximum(ground, MIN_SPEED)
        return (
            bool(slip.max() > p.drop_factor * brush_slip(u, mu, p.slip_stiffness) + p.slip_noise)
            or abs(self._sideslip) > p.sideslip
        )


def brush_slip(utilisation: float, mu: float, slip_stiffness: float) -> float:
    """Slip [1] at which a brush-model tire of adherence ``mu`` and slip stiffness per load ``slip_stiffness`` uses
    ``utilisation`` of its load: F / N = mu (1 - (1 - s)^3), s = C kappa / (3 mu) (H. Pacejka, Tire and Vehicle
    Dynamics, sec. 3.2.3, the parabolic pressure distribution), so kappa = (3 mu / C) (1 - (1 - u / mu)^(1/3));
    at u >= mu the slip at the peak, 3 mu / C."""
    x = min(max(utilisation / mu, 0.0), 1.0)
    return 3.0 * mu / slip_stiffness * (1.0 - (1.0 - x) ** (1.0 / 3.0))
