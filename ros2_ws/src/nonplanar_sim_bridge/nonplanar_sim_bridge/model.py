"""Nonplanar two-track vehicle simulator (Fork, Tseng, Borrelli 2023 road model).

Model
-----
* Rigid body tangent to the road surface at the surface point (s, y), centre of mass
  at normal offset n = ``VehicleParams.com_height``; heading theta_s relative to x_s.
  Body velocities v1, v2 (CoM, body frame, v3 = 0) and yaw rate w3 are states; the
  roll and pitch rates follow from the road constraint, [-w2, w1] = M [v1, v2] with
  M = ``SurfaceGeometry.rotation_map`` (paper eq. 1b). Pose kinematics: [s_dot, y_dot]
  = (I - n II)^-1 J [v1, v2] (eq. 1a), theta_s_dot = w3 - heading_rate_s s_dot -
  heading_rate_y y_dot (eq. 2 with x_sy in the y term: the print's x_yy is wrong, see
  ``surface.geometry``).
* Newton-Euler (paper eqs. 3-4, exact for v3 = 0): m (v1_dot - w3 v2) = F1,
  m (v2_dot + w3 v1) = F2, I3 w3_dot + (I2 - I1) w1 w2 = K3. The normal force and
  the roll/pitch moments the constraint needs are F3 = m (w1 v2 - w2 v1) and
  K1 = I1 w1_dot + (I3 - I2) w2 w3, K2 = I2 w2_dot + (I1 - I3) w3 w1 with
  [-w2_dot, w1_dot] ~= M [v1_dot, v2_dot] (paper eq. 10).
* Suspension: a heave/roll/pitch perturbation (z, phi, theta) of the sprung body about
  the road-tangent pose, with one spring-damper per corner at (x_i, y_i). Corner
  compression d_i = d0_i - z - y_i phi + x_i theta (d0_i: static compression under the
  static wheel loads), load N_i = max(0, k_i d_i + c_i d_i_dot) (a wheel lifts when its
  spring-damper force reaches zero). The perturbation is driven by the difference
  between what the springs supply and what the constrained motion needs:
  m z_ddot = sum N_i - N_req, I1 phi_ddot = sum y_i N_i - K1N_req,
  I2 theta_ddot = -sum x_i N_i - K2N_req (K1N = K1 - h F2_tire, K2N = K2 + h F1_tire,
  paper eq. 11). With equal corner stiffnesses the steady state reproduces
  ``nonplanar_safety.vehicle.wheel_loads`` exactly (both are the unique load field
  affine in (x_i, y_i) meeting the three balances). The perturbation does not feed
  back into the kinematics (small-displacement assumption); the contact points lie in
  the tangent plane at (s, y) as in the paper's model (road warp under the wheels is
  neglected).
* Tires: combined-slip Magic Formula (:mod:`.tire`) at each corner, contact point
  velocity v + w x r_i with r_i = (x_i, y_i, -h); front wheels steered by delta.
  Slip kappa = (omega r - v_x)/max(|v_x|, v_reg), tan(alpha) = -v_y/max(|v_x|, v_reg):
  below v_reg the tires act as stiff viscous dampers, which makes standstill benign.
  Road adherence: ``VehicleParams.mu``, or per station with ``SimParams.mu_profile`` (a wet
  patch), or, without one, the friction the road states (``Road.friction_profile``): each
  tire takes :meth:`Simulator.mu_at` of its own station s + x_i cos(theta_s)
  (s treated as arc length: exact on a level road, off by the factor |x_s| on a grade).
* Wheel spin: I_w omega_dot = -F_x r - T_brake sign(omega) + T_drive, integrated with an
  implicit (backward) Euler step on the tire term linearised in the slip, since the wheel
  mode (K_xk r^2 / (I_w v)) is stiff at low speed:
  F_x(new) ~ F_x + K (r d_omega - d_vl - kappa d_vden)/v_den, with K the secant slope
  F_x/kappa (positive, also past the peak), d_vl this step's change of the wheel's
  longitudinal contact speed from this step's rigid-body accelerations (computed from the
  tire forces first) and d_vden its change of |v_l| (0 below v_reg). The slip is what the
  force depends on: in steady braking or coasting omega r and v_l change together, the
  slip does not, and the step adds no artificial wheel inertia (a linearisation in omega
  alone, with v_l frozen over the step, would multiply I_w by 1 + dt K r^2/(I_w v_den),
  ~1.3 at 20 m/s and 1 kHz: braking ~1 % weak, ~1.5 % of the coasting energy lost; the
  closed-form tests in tests/sim/test_sim_plant.py hold this scheme to 0.2 %). The wheel's
  own stiff term stays implicit, the body's explicit as in the rigid-body step: a slip
  disturbance decays by (1 - b)/(1 + a) per step, a = dt K r^2/(I_w v_den),
  b = dt sum K/(m v_den) (~ 0.8 at standstill and dt = 2 ms: stable). The brake torque
  acts as Coulomb friction (a wheel whose speed the brake can cancel within the step locks
  at zero).
* Brakes: per-wheel first-order lag + rate limit + torque limits, with a slip
  controller (ABS-like): when |kappa| exceeds ``slip_on`` during braking a PI
  controller caps the torque to track ``slip_target``; it hands back to the demand when
  its cap rises above it. Steering: first-order lag + rate limit + angle limit.
* Aerodynamics: drag c_d |v|^2 opposite to the velocity, downforce c_l |v|^2 along -e3,
  both at the CoM.
* Integration: fixed step (default 1 kHz), semi-implicit Euler (velocities first, then
  positions with the new velocities). Deterministic: no randomness (sensor noise is applied
  to the outputs outside the simulator, :mod:`.sensors`).

Geometry is evaluated once per step at the CoM's surface point with plain-float code
(:func:`point_geometry`), because ``surface.geometry`` costs ~0.2 ms per call in numpy
for a single point, twice the whole step budget; ``tests/sim`` checks it against
``surface.geometry`` to 1e-12.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from nonplanar_safety.road.surface import (
    GRAVITY,
    PointGeometry,
    Surface,
    cross3,
    geometry_from_partials,
    point_geometry,
    surface_partials,
)
from nonplanar_safety.vehicle import WHEEL_NAMES, VehicleParams, wheel_loads

from .loc import LocParams, LossOfControlDetector, LossOfControlEvent, YawRateBand
from .params import SimParams
from .tire import magic_formula

__all__ = [
    'SimError',
    'SimInputError',
    'SimDivergedError',
    'Inputs',
    'State',
    'SimOutputs',
    'PointGeometry',
    'point_geometry',
    'Simulator',
    'rotation_to_quaternion',
]


class SimError(RuntimeError):
    """Base class of simulator errors."""


class SimInputError(SimError, ValueError):
    """Malformed or non-finite simulator input; the message names the field."""


class SimDivergedError(SimError):
    """The state became non-finite (should not happen; reports the step time)."""


@dataclass(frozen=True)
class Inputs:
    """Actuator commands for one step.

    steer: road-wheel steering angle command [rad] (front wheels, CCW positive).
    brake_torque: brake torque command per wheel (fl, fr, rl, rr) [N m], >= 0 (magnitude).
    drive_torque: drive torque per wheel [N m] (positive accelerates forward).
    """

    steer: float = 0.0
    brake_torque: tuple = (0.0, 0.0, 0.0, 0.0)
    drive_torque: tuple = (0.0, 0.0, 0.0, 0.0)


@dataclass
class State:
    """Simulator state (mutable; :meth:`Simulator.step` updates it in place, copy it to keep it).

    t [s]; s, y [m], theta_s [rad]; v1, v2 [m/s] body-frame CoM velocity; w3 [rad/s] yaw rate;
    omega: 4 wheel spin rates [rad/s]; heave [m], roll, pitch [rad] suspension perturbation and
    their rates; steer [rad] actual road-wheel angle; brake_torque: 4 actual torques [N m];
    abs_active, abs_cap: slip-controller state per wheel.
    """

    t: float = 0.0
    s: float = 0.0
    y: float = 0.0
    theta_s: float = 0.0
    v1: float = 0.0
    v2: float = 0.0
    w3: float = 0.0
    omega: list = field(default_factory=lambda: [0.0] * 4)
    heave: float = 0.0
    roll: float = 0.0
    pitch: float = 0.0
    heave_rate: float = 0.0
    roll_rate: float = 0.0
    pitch_rate: float = 0.0
    steer: float = 0.0
    brake_torque: list = field(default_factory=lambda: [0.0] * 4)
    abs_active: list = field(default_factory=lambda: [False] * 4)
    abs_cap: list = field(default_factory=lambda: [0.0] * 4)

    def copy(self) -> State:
        return State(
            **{
                k: (list(v) if isinstance(v, list) else v)
                for k, v in self.__dict__.items()  # plain dataclass: __dict__ holds the fields
            }
        )

    @classmethod
    def rolling(cls, s=0.0, y=0.0, theta_s=0.0, speed=0.0, v2=0.0, w3=0.0, t=0.0, wheel_radius=0.31) -> State:
        """A state moving at ``speed`` [m/s] along body x with free-rolling wheels."""
        return cls(t=t, s=s, y=y, theta_s=theta_s, v1=speed, v2=v2, w3=w3, omega=[speed / wheel_radius] * 4)


@dataclass(frozen=True)
class SimOutputs:
    """What the sensors and ground-truth topics need, at the current state.

    position: CoM in the world frame (3,) [m] (tangent-pose CoM, without the suspension perturbation);
    R_world_body: (3, 3) body axes as columns in world components; quaternion: (4,) (x, y, z, w);
    velocity_body: (3,) [m/s]; angular_rate_body: (3,) [rad/s]; proper_acceleration_body: (3,) [m/s^2]
    = (F_total - F_gravity)/m (what an accelerometer at the CoM reads; from the last step);
    wheel_loads: (4,) [N]; slip_ratio: (4,) [1]; slip_angle: (4,) [rad]; tire_forces_body: (4, 3) [N]
    (x, y in body axes, z = normal load); wheel_speed: (4,) [rad/s]; brake_torque: (4,) [N m] actual;
    steer: [rad] actual; s, y [m], theta_s [rad], n [m]; events: loss-of-control events so far.
    """

    t: float
    position: np.ndarray
    R_world_body: np.ndarray
    quaternion: np.ndarray
    velocity_body: np.ndarray
    angular_rate_body: np.ndarray
    proper_acceleration_body: np.ndarray
    wheel_loads: np.ndarray
    slip_ratio: np.ndarray
    slip_angle: np.ndarray
    tire_forces_body: np.ndarray
    wheel_speed: np.ndarray
    brake_torque: np.ndarray
    steer: float
    s: float
    y: float
    theta_s: float
    n: float
    events: tuple


def taylor_geometry(partials: tuple, ds: float, dy: float) -> PointGeometry:
    """Geometry at (s0 + ds, y0 + dy) from the partials at (s0, y0) (second-order Taylor patch).

    x and the first partials are expanded to second order, the second partials are held:
    exact on planes and quadric patches, error O(d^2 |x_sss|) in x_s, x_y otherwise.
    """
    x, xs, xy, xss, xsy, xyy = partials
    xs_n = [xs[k] + xss[k] * ds + xsy[k] * dy for k in range(3)]
    xy_n = [xy[k] + xsy[k] * ds + xyy[k] * dy for k in range(3)]
    x_n = [
        x[k] + xs[k] * ds + xy[k] * dy + 0.5 * (xss[k] * ds * ds + 2.0 * xsy[k] * ds * dy + xyy[k] * dy * dy)
        for k in range(3)
    ]
    return geometry_from_partials(x_n, xs_n, xy_n, xss, xsy, xyy)


def rotation_to_quaternion(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (x, y, z, w) of a rotation matrix (3, 3), w >= 0 (scipy's conversion).

    ``R`` must be orthonormal (``assume_valid``: scipy skips its orthogonalization, 48 -> 18 us a call): the
    simulator's body frame is built orthonormal (unit road tangents, e2 = n x e1): checked to 1e-12 along
    runs on the built-in roads in tests/sim/test_sim_kinematics.py.
    """
    q = Rotation.from_matrix(np.asarray(R, float), assume_valid=True).as_quat()
    return -q if q[3] < 0.0 else q


def _finite4(name: str, values) -> list:
    try:
        vals = [float(v) for v in values]
    except (TypeError, ValueError) as exc:
        raise SimInputError(f'input {name!r} must be 4 numbers, got {values!r}') from exc
    if len(vals) != 4:
        raise SimInputError(f'input {name!r} must have 4 entries (fl, fr, rl, rr), got {len(vals)}')
    for v in vals:
        if not math.isfinite(v):
            raise SimInputError(f'input {name!r} must be finite, got {vals}')
    return vals


def _yaw_rate_band(road, window_time: float) -> YawRateBand | None:
    """The road's heading rate per unit s along the followed lane's centre (``lane_center_y``; else y =
    ``lane_offset`` or 0), sampled every :attr:`YawRateBand.STEP` over its stations, for the spin check's band
    (:mod:`.loc`). None when ``window_time`` is 0 or the road has no finite station range."""
    s_min, s_max = getattr(road, 's_min', None), getattr(road, 's_max', None)
    if window_time <= 0.0 or s_min is None or s_max is None:
        return None
    s_min, s_max = float(s_min), float(s_max)
    if not (math.isfinite(s_min) and math.isfinite(s_max) and s_max > s_min):
        return None
    s = np.linspace(s_min, s_max, max(2, math.ceil((s_max - s_min) / YawRateBand.STEP) + 1))
    lane_y = getattr(road, 'lane_center_y', None)
    if lane_y is not None:
        y = np.asarray(lane_y(s), float) * np.ones_like(s)
    else:
        y = np.full_like(s, float(getattr(road, 'lane_offset', 0.0)))
    return YawRateBand(s, np.asarray(road.geometry(s, y).heading_rate_s, float))


class Simulator:
    """Fixed-step vehicle simulator on a :class:`Surface`.

    Args:
        road: the surface (a ``Road`` from ``load_road`` or any ``Surface``). If it has ``lane_width`` /
            ``lane_offset`` (or lane profiles along s), loss-of-control detection measures the lane departure
            from that lane.
        vehicle: rigid-body parameters. sim_params: simulator parameters (defaults if None).
        initial_state: start state (a copy is taken); default at rest at (0, 0, 0).
        loc_params: loss-of-control thresholds (defaults if None).
        settle_suspension: start the suspension at the quasi-static equilibrium of the
            initial state (loads from ``vehicle.wheel_loads``), so runs start without a transient.
    """

    def __init__(
        self,
        road: Surface,
        vehicle: VehicleParams,
        sim_params: SimParams | None = None,
        initial_state: State | None = None,
        loc_params: LocParams | None = None,
        settle_suspension: bool = True,
    ):
        if not isinstance(vehicle, VehicleParams):
            raise TypeError(f'vehicle must be VehicleParams, got {type(vehicle).__name__}')
        self.road = road
        self.vehicle = vehicle
        self.params = sim_params if sim_params is not None else SimParams()
        if not isinstance(self.params, SimParams):
            raise TypeError(f'sim_params must be SimParams, got {type(self.params).__name__}')
        self._mu_steps = self._true_adherence(road)
        self.state = (initial_state or State()).copy()
        for name in ('t', 's', 'y', 'theta_s', 'v1', 'v2', 'w3'):
            if not math.isfinite(getattr(self.state, name)):
                raise SimInputError(f'initial state {name!r} must be finite, got {getattr(self.state, name)}')
        v = vehicle
        self._xw = (v.l_front, v.l_front, -v.l_rear, -v.l_rear)
        self._yw = (v.half_track_front, -v.half_track_front, v.half_track_rear, -v.half_track_rear)
        self._k = self.params.suspension_stiffness
        self._c = self.params.suspension_damping
        static = wheel_loads(v, v.mass * GRAVITY, 0.0, 0.0)
        self._d0 = tuple(float(static[i]) / self._k[i] for i in range(4))
        lane_width = getattr(road, 'lane_width', None)
        self.detector = LossOfControlDetector(
            loc_params, lane_width=lane_width, lane_center=float(getattr(road, 'lane_offset', 0.0))
        )
        self._yaw_band = _yaw_rate_band(road, self.detector.params.yaw_window_time)
        # a lane whose centre or width varies along s (an imported route): the detector gets them each step
        self._lane_profiles = (
            (road.lane_center_profile, road.lane_width_profile)
            if getattr(road, 'lane_center_profile', None) is not None
            else None
        )
        # last-step quantities for outputs()
        self._loads = [float(x) for x in static]
        self._kappa = [0.0] * 4
        self._alpha = [0.0] * 4
        self._fx = [0.0] * 4
        self._fy = [0.0] * 4
        self._acc = (0.0, 0.0, GRAVITY)
        self._w12 = (0.0, 0.0)
        self._geo_cache = None
        self._curv = 0.0
        self._rates = (0.0, 0.0)
        if settle_suspension:
            self.settle_suspension()

    # ------------------------------------------------------------------ helpers
    def _constraint(self, g: PointGeometry, theta_s: float):
        """Return (J, M, Ainv) as nested tuples for heading ``theta_s`` at CoM offset h."""
        h = self.vehicle.com_height
        ct, st = math.cos(theta_s), math.sin(theta_s)
        j00, j01 = g.qa * ct, -g.qa * st
        j10, j11 = g.qb * ct + g.qc * st, -g.qb * st + g.qc * ct
        a00, a01, a11 = g.E - h * g.L, g.F - h * g.M, g.G - h * g.N
        ia = 1.0 / (a00 * a11 - a01 * a01)
        i00, i01, i11 = a11 * ia, -a01 * ia, a00 * ia
        # P = II Ainv
        p00 = g.L * i00 + g.M * i01
        p01 = g.L * i01 + g.M * i11
        p10 = g.M * i00 + g.N * i01
        p11 = g.M * i01 + g.N * i11
        # P J
        q00 = p00 * j00 + p01 * j10
        q01 = p00 * j01 + p01 * j11
        q10 = p10 * j00 + p11 * j10
        q11 = p10 * j01 + p11 * j11
        ij = 1.0 / (j00 * j11 - j01 * j10)
        m00 = (j11 * q00 - j01 * q10) * ij
        m01 = (j11 * q01 - j01 * q11) * ij
        m10 = (-j10 * q00 + j00 * q10) * ij
        m11 = (-j10 * q01 + j00 * q11) * ij
        return (j00, j01, j10, j11), (m00, m01, m10, m11), (i00, i01, i11)

    def required_normal(self, g: PointGeometry, theta_s, v1, v2, w3, v1d=0.0, v2d=0.0, f1t=0.0, f2t=0.0):
        """Net tire normal force N_req [N] and moments K1N, K2N [N m] the constrained motion needs."""
        veh = self.vehicle
        m = veh.mass
        _, (m00, m01, m10, m11), _ = self._constraint(g, theta_s)
        w2 = -(m00 * v1 + m01 * v2)
        w1 = m10 * v1 + m11 * v2
        w2d = -(m00 * v1d + m01 * v2d)
        w1d = m10 * v1d + m11 * v2d
        nrm = g.normal
        g3 = -GRAVITY * nrm[2]
        lift = veh.lift_coefficient * (v1 * v1 + v2 * v2)
        n_req = m * (w1 * v2 - w2 * v1) - m * g3 + lift
        k1 = veh.inertia_roll * w1d + (veh.inertia_yaw - veh.inertia_pitch) * w2 * w3
        k2 = veh.inertia_pitch * w2d + (veh.inertia_roll - veh.inertia_yaw) * w3 * w1
        h = veh.com_height
        return n_req, k1 - h * f2t, k2 + h * f1t

    def settle_suspension(self) -> None:
        """Set (heave, roll, pitch) so the corner springs carry the quasi-static loads of the current state."""
        st = self.state
        g = point_geometry(self.road, st.s, st.y)
        n_req, k1n, k2n = self.required_normal(g, st.theta_s, st.v1, st.v2, st.w3)
        target = wheel_loads(self.vehicle, n_req, k1n, k2n)
        # least squares for (z, phi, theta) in d_i = d0_i - z - y_i phi + x_i theta = N_i / k_i
        A = np.array([[-1.0, -self._yw[i], self._xw[i]] for i in range(4)])
        b = np.array([max(float(target[i]), 0.0) / self._k[i] - self._d0[i] for i in range(4)])
        z, phi, theta = np.linalg.lstsq(A, b, rcond=None)[0]
        st.heave = min(float(z), self.params.suspension_max_droop)
        st.roll, st.pitch = float(phi), float(theta)
        st.heave_rate = st.roll_rate = st.pitch_rate = 0.0
        self._loads = self._spring_loads()

    def _spring_loads(self) -> list:
        st = self.state
        out = []
        for i in range(4):
            d = self._d0[i] - st.heave - self._yw[i] * st.roll + self._xw[i] * st.pitch
            dd = -st.heave_rate - self._yw[i] * st.roll_rate + self._xw[i] * st.pitch_rate
            f = self._k[i] * d + self._c[i] * dd
            out.append(f if f > 0.0 else 0.0)
        return out

    def _step_geometry(self, s: float, y: float) -> PointGeometry:
        """Geometry for the step: second-order Taylor patch about a point where the exact partials were
        evaluated; a new point is taken when (s, y) is more than ``geometry_refresh_distance`` d from it.

        The new point is placed d ahead along the current direction of motion in (s, y), so the car
        crosses each patch from -d to +d about its centre and the first-order error of the held
        second partials averages out (d = 0 evaluates the road every step).
        """
        d = self.params.geometry_refresh_distance
        c = self._geo_cache
        if c is not None and d > 0.0:
            ds, dy = s - c[0], y - c[1]
            if abs(ds) <= d and abs(dy) <= d:
                return taylor_geometry(c[2], ds, dy)
        if d > 0.0:
            sd, yd = self._rates
            big = max(abs(sd), abs(yd))
            s0, y0 = (s + d * sd / big, y + d * yd / big) if big > 1e-9 else (s, y)
            lo, hi = getattr(self.road, 's_min', -math.inf), getattr(self.road, 's_max', math.inf)
            s0 = min(max(s0, lo), hi)
            parts = surface_partials(self.road, s0, y0)
            self._geo_cache = (s0, y0, parts)
            return taylor_geometry(parts, s - s0, y - y0)
        return geometry_from_partials(*surface_partials(self.road, s, y))

    # ------------------------------------------------------------------ step
    def step(self, dt: float, inputs: Inputs) -> State:
        """Advance by ``dt`` [s] (0 < dt <= 0.002) with ``inputs``; returns the (updated in place) state."""
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and 0.0 < dt <= 0.002):
            raise SimInputError(f'dt must be in (0, 0.002] s, got {dt!r}')
        steer_cmd = float(inputs.steer)
        if not math.isfinite(steer_cmd):
            raise SimInputError(f"input 'steer' must be finite, got {inputs.steer!r}")
        t_brake_cmd = _finite4('brake_torque', inputs.brake_torque)
        t_drive = _finite4('drive_torque', inputs.drive_torque)

        sp = self.params
        tp = sp.tire
        veh = self.vehicle
        st = self.state
        m = veh.mass
        h = veh.com_height
        i1, i2, i3 = veh.inertia_roll, veh.inertia_pitch, veh.inertia_yaw
        mu = veh.mu
        profile = self._mu_steps is not None
        r_w = sp.wheel_radius
        i_w = sp.wheel_inertia
        v_reg = sp.v_regularization
        xw, yw = self._xw, self._yw

        # --- geometry and constraint at the current pose
        try:
            g = self._step_geometry(st.s, st.y)
        except (ZeroDivisionError, ValueError) as exc:
            raise SimDivergedError(
                f'degenerate road surface at s = {st.s:.3f}, y = {st.y:.3f} (t = {st.t:.4f} s)'
            ) from exc
        (j00, j01, j10, j11), (m00, m01, m10, m11), (i00, i01, i11) = self._constraint(g, st.theta_s)
        v1, v2, w3 = st.v1, st.v2, st.w3
        w2 = -(m00 * v1 + m01 * v2)
        w1 = m10 * v1 + m11 * v2
        ct, stt = math.cos(st.theta_s), math.sin(st.theta_s)
        nrm, es, ep = g.normal, g.es, g.ep
        e1z = ct * es[2] + stt * ep[2]
        # e2 = n x e1: z component
        e1x, e1y = ct * es[0] + stt * ep[0], ct * es[1] + stt * ep[1]
        e2z = nrm[0] * e1y - nrm[1] * e1x
        gb1, gb2, gb3 = -GRAVITY * e1z, -GRAVITY * e2z, -GRAVITY * nrm[2]

        # --- steering actuator: first-order lag, rate and angle limits
        smax = sp.steer_max
        cmd = smax if steer_cmd > smax else (-smax if steer_cmd < -smax else steer_cmd)
        rate = (cmd - st.steer) / sp.steer_tau
        lim = sp.steer_rate
        rate = lim if rate > lim else (-lim if rate < -lim else rate)
        delta = st.steer + rate * dt
        st.steer = delta
        cd, sd = math.cos(delta), math.sin(delta)

        # --- brake actuators with slip control
        speed = math.hypot(v1, v2)
        tb = st.brake_torque
        for i in range(4):
            tmax = sp.brake_torque_max[i]
            dem = t_brake_cmd[i]
            dem = 0.0 if dem < 0.0 else (tmax if dem > tmax else dem)
            target = dem
            if sp.slip_control:
                slip = -self._kappa[i]  # braking slip, positive when the wheel is slower than the road
                if not st.abs_active[i] and dem > 0.0 and slip > sp.slip_on and speed > 2.0:
                    st.abs_active[i] = True
                    st.abs_cap[i] = tb[i]
                if st.abs_active[i]:
                    err = sp.slip_target - slip
                    cap = st.abs_cap[i] + sp.slip_ki * err * dt
                    cap = 0.0 if cap < 0.0 else (tmax if cap > tmax else cap)
                    st.abs_cap[i] = cap
                    lim_t = cap + sp.slip_kp * err
                    if lim_t < target:
                        target = lim_t if lim_t > 0.0 else 0.0
                    if cap >= dem or speed <= 2.0:
                        st.abs_active[i] = False
            rate = (target - tb[i]) / sp.brake_tau
            lim = sp.brake_rate
            rate = lim if rate > lim else (-lim if rate < -lim else rate)
            val = tb[i] + rate * dt
            tb[i] = 0.0 if val < 0.0 else (tmax if val > tmax else val)

        # --- corner loads from the suspension
        loads = self._spring_loads()

        # --- tires
        f1t = f2t = k3 = 0.0
        fxb = self._fx
        fyb = self._fy
        kap = self._kappa
        alp = self._alpha
        omega = st.omega
        vls = [0.0] * 4
        kws = [0.0] * 4
        fxw = [0.0] * 4
        for i in range(4):
            vcx = v1 - h * w2 - w3 * yw[i]
            vcy = v2 + h * w1 + w3 * xw[i]
            if i < 2:
                vl = cd * vcx + sd * vcy
                vt = -sd * vcx + cd * vcy
            else:
                vl, vt = vcx, vcy
            vden = abs(vl)
            if vden < v_reg:
                vden = v_reg
            kappa = (omega[i] * r_w - vl) / vden
            alpha = math.atan(-vt / vden)
            if sp.tires_enabled:
                mu_i = self.mu_at(st.s + xw[i] * ct) if profile else mu
                fx, fy, kx = magic_formula(tp, loads[i], kappa, alpha, mu_i)
            else:
                fx = fy = kx = 0.0
            kap[i], alp[i] = kappa, alpha
            if i < 2:
                bx = cd * fx - sd * fy
                by = sd * fx + cd * fy
            else:
                bx, by = fx, fy
            fxb[i], fyb[i] = bx, by
            f1t += bx
            f2t += by
            k3 += xw[i] * by - yw[i] * bx
            vls[i], fxw[i], kws[i] = vl, fx, kx * r_w * r_w / vden

        # --- aerodynamics
        fa1 = -veh.drag_coefficient * speed * v1
        fa2 = -veh.drag_coefficient * speed * v2
        fa3 = -veh.lift_coefficient * speed * speed

        # --- rigid body (paper eqs. 3-4)
        v1d = (f1t + fa1) / m + gb1 + w3 * v2
        v2d = (f2t + fa2) / m + gb2 - w3 * v1
        w3d = (k3 - (i2 - i1) * w1 * w2) / i3
        w2d = -(m00 * v1d + m01 * v2d)
        w1d = m10 * v1d + m11 * v2d
        n_req = m * (w1 * v2 - w2 * v1) - m * gb3 - fa3
        k1n = i1 * w1d + (i3 - i2) * w2 * w3 - h * f2t
        k2n = i2 * w2d + (i1 - i3) * w3 * w1 + h * f1t

        # --- wheel spin: implicit Euler on the tire torque linearised in the slip, Coulomb brake
        # (see the module docstring). d_vl: this step's change of each contact point's longitudinal speed.
        new_omega = [0.0] * 4
        for i in range(4):
            dvx = dt * (v1d - h * w2d - w3d * yw[i])
            if i < 2:
                dvy = dt * (v2d + h * w1d + w3d * xw[i])
                dvl = cd * dvx + sd * dvy
            else:
                dvl = dvx
            dvden = (dvl if vls[i] > 0.0 else -dvl) if vls[i] >= v_reg or vls[i] <= -v_reg else 0.0
            kw = kws[i]
            den = i_w + dt * kw
            om_free = omega[i] + dt * (t_drive[i] - fxw[i] * r_w + kw * (dvl + kap[i] * dvden) / r_w) / den
            dob = dt * tb[i] / den
            if abs(om_free) <= dob:
                new_omega[i] = 0.0
            else:
                new_omega[i] = om_free - math.copysign(dob, om_free)

        # --- suspension perturbation
        sum_n = loads[0] + loads[1] + loads[2] + loads[3]
        roll_m = sum(yw[i] * loads[i] for i in range(4))
        pitch_m = -sum(xw[i] * loads[i] for i in range(4))
        st.heave_rate += dt * (sum_n - n_req) / m
        st.roll_rate += dt * (roll_m - k1n) / i1
        st.pitch_rate += dt * (pitch_m - k2n) / i2
        st.heave += dt * st.heave_rate
        st.roll += dt * st.roll_rate
        st.pitch += dt * st.pitch_rate
        if st.heave > sp.suspension_max_droop:
            st.heave = sp.suspension_max_droop
            if st.heave_rate > 0.0:
                st.heave_rate = 0.0

        # --- velocities (semi-implicit Euler: positions below use the new velocities)
        v1 += dt * v1d
        v2 += dt * v2d
        w3 += dt * w3d
        st.v1, st.v2, st.w3 = v1, v2, w3
        st.omega = new_omega

        # --- pose kinematics (paper eq. 1a, eq. 2 with x_sy)
        jv0 = j00 * v1 + j01 * v2
        jv1 = j10 * v1 + j11 * v2
        sd_ = i00 * jv0 + i01 * jv1
        yd_ = i01 * jv0 + i11 * jv1
        thd = w3 - g.heading_rate_s * sd_ - g.heading_rate_y * yd_
        st.s += dt * sd_
        st.y += dt * yd_
        self._rates = (sd_, yd_)
        st.theta_s += dt * thd
        st.t += dt

        self._loads = loads
        self._acc = ((f1t + fa1) / m, (f2t + fa2) / m, (sum_n + fa3) / m)
        self._w12 = (w1, w2)
        self._curv = g.heading_rate_s
        if not (math.isfinite(st.s) and math.isfinite(st.y) and math.isfinite(v1) and math.isfinite(st.heave)):
            raise SimDivergedError(f'simulator state became non-finite at t = {st.t:.4f} s')
        lane = None
        if self._lane_profiles is not None:
            at = np.array([st.s])
            lane = tuple(float(prof.evaluate(at)[0][0]) for prof in self._lane_profiles)
        band = None
        if self._yaw_band is not None:
            band = self._yaw_band.band(st.s, math.hypot(v1, v2) * self.detector.params.yaw_window_time)
        self.detector.update(st.t, st.y, st.theta_s, v1, v2, w3, g.heading_rate_s, loads, WHEEL_NAMES, lane, band)
        return st

    # ------------------------------------------------------------------ outputs
    def _true_adherence(self, road: Surface) -> tuple[list[float], list[float]] | None:
        """(starts, mu) of the true adherence as steps along s, or None for ``VehicleParams.mu`` everywhere.

        ``SimParams.mu_profile`` when it has segments (``VehicleParams.mu`` between them), else the friction the road
        states (``Road.friction_profile``, ``VehicleParams.mu`` where it states none): a road map is right about its
        own road unless a scenario says otherwise."""
        base = self.vehicle.mu
        starts, values = [-math.inf], [base]
        if self.params.mu_profile:
            for s0, s1, mu in self.params.mu_profile:
                starts += [s0, s1]
                values += [mu, base]
            return starts, values
        profile = getattr(road, 'friction_profile', None)
        if profile is None or not profile.is_known:
            return None
        for s0, mu in zip(profile.start, profile.mu, strict=True):
            starts.append(float(s0))
            values.append(base if math.isnan(mu) else float(mu))
        return starts, values

    def mu_at(self, s: float) -> float:
        """True road adherence at station ``s`` [m] (:meth:`_true_adherence`): the ``SimParams.mu_profile`` segment
        with s_start <= s < s_end, else the road's stated friction, else ``VehicleParams.mu``."""
        if self._mu_steps is None:
            return self.vehicle.mu
        starts, values = self._mu_steps
        return values[bisect.bisect_right(starts, s) - 1]

    @property
    def road_curvature(self) -> float:
        """Heading rate of x_s per unit s at the last step's pose [1/m] (the lane curvature there)."""
        return self._curv

    @property
    def events(self) -> list[LossOfControlEvent]:
        return self.detector.events

    def outputs(self) -> SimOutputs:
        """Sensor/ground-truth view of the current state (forces/loads/accelerations from the last step)."""
        st = self.state
        veh = self.vehicle
        g = point_geometry(self.road, st.s, st.y)
        _, (m00, m01, m10, m11), _ = self._constraint(g, st.theta_s)
        w2 = -(m00 * st.v1 + m01 * st.v2)
        w1 = m10 * st.v1 + m11 * st.v2
        ct, stt = math.cos(st.theta_s), math.sin(st.theta_s)
        es, ep, nrm = g.es, g.ep, g.normal
        e1 = tuple(ct * es[k] + stt * ep[k] for k in range(3))
        e2 = cross3(nrm, e1)
        R = np.array([e1, e2, nrm]).T  # columns: body axes in the world frame
        pos = np.array(g.x) + veh.com_height * np.array(nrm)
        forces = np.array([self._fx, self._fy, self._loads]).T
        return SimOutputs(
            t=st.t,
            position=pos,
            R_world_body=R,
            quaternion=rotation_to_quaternion(R),
            velocity_body=np.array([st.v1, st.v2, 0.0]),
            angular_rate_body=np.array([w1, w2, st.w3]),
            proper_acceleration_body=np.array(self._acc),
            wheel_loads=np.array(self._loads),
            slip_ratio=np.array(self._kappa),
            slip_angle=np.array(self._alpha),
            tire_forces_body=forces,
            wheel_speed=np.array(st.omega),
            brake_torque=np.array(st.brake_torque),
            steer=st.steer,
            s=st.s,
            y=st.y,
            theta_s=st.theta_s,
            n=veh.com_height,
            events=tuple(self.detector.events),
        )
