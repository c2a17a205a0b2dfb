"""Brake allocation: a target total brake force and yaw moment distributed over the four wheels as a QP solved with
OSQP (ROS-free).

:class:`BrakeAllocator` solves it for given wheel loads (e.g. ``LoadEstimate.contact_loads``) and returns a
:class:`BrakeAllocation`, whose :class:`AllocationStatus` says whether the forces are the QP optimum or the fallback
split.

Signs and limits
----------------
Sign convention (as the planner's F1): a brake force is *negative* along body x. ``F_x,i <= 0``;
the brake torque reported per wheel is ``T_i = -F_x,i r + I_w a / r >= 0`` (N m; JointState effort
convention: brake torque positive; see "Wheel inertia" below). The yaw moment of the longitudinal forces is
``M_z = sum_i F_x,i (-y_i)`` with ``y = +t`` for left, ``-t`` for right wheels: braking the right
wheels (``F < 0`` at ``y < 0``) gives ``M_z < 0``, i.e. yaws the car to the right (clockwise seen
from above), like a tracked vehicle braking its right track. (The task brief said "braking the
right wheels yaws left"; the cross product says right, and that is what is implemented and
tested.) Only the part of the yaw moment produced by brake forces is controlled here.

Per-wheel limits, with ``N_i`` the (clipped) loads: the measured lateral tire force ``F2`` is
shared in proportion to load, ``F_y,i = F2 N_i / sum(N)``, and the longitudinal force must stay
inside what the friction circle leaves: ``|F_x,i| <= sqrt((mu N_i)^2 - F_y,i^2)`` (zero when the
lateral share alone exceeds ``mu N_i``: ``lateral_saturated``); and within the actuator:
``|F_x,i| <= (torque_limit_i - I_w a_t / r) / r`` (the torque the wheel's spin takes is reserved first).

Wheel inertia
-------------
A wheel's spin obeys ``I_w omega_dot = -F_x r - T`` (tire force ``F_x < 0`` braking, brake torque ``T >= 0``).
Rolling with the car, ``omega_dot = -a / r`` for a deceleration ``a > 0``, so the torque that makes the tire force
``F_x,i`` is ``T_i = |F_x,i| r + I_w a / r`` (``I_w`` = ``EbdParams.wheel_inertia``; 1.2 kg m^2, r = 0.31 m:
3.9 N m per m/s^2 and wheel; the four wheels' spin takes 4 I_w a / r^2, 3.3 % of the force of a 1500 kg car).
``a`` is the deceleration the allocated tire force gives, ``a = -sum(F_x,i) / m`` (``BrakeAllocation.deceleration``),
not the measured one: it is known before the brakes act (no lag behind the brake actuator, no IMU noise in the
command; the accelerometer would not see the grade either), and a replay recomputes it from the recorded target.
Approximations: the grade and the aero drag also decelerate the car (``a`` is ``g sin(grade)`` off on a slope:
0.49 m/s^2 on 5 %, 1.9 N m per wheel; the simulator car's drag at 24 m/s, 0.15 m/s^2, 0.6 N m) and the slip rate
is taken as zero; the tracking feedback
(:mod:`nonplanar_safety.tracking`) removes what remains. Only braking wheels (``F_x,i < 0``) get the term. The
actuator box reserves the term for the target's deceleration ``a_t = max(-force_target, 0) / m`` (``a <= a_t``
up to the solver tolerance), so ``T_i <= torque_limit_i`` still holds; the torques are also clipped there.

EBD rule (UN R13 / 71/320/EEC Annex II: the rear axle's adhesion utilisation curve shall not lie
above the front's): ``-(F_rl + F_rr)/N_r <= -(F_fl + F_fr)/N_f``, imposed in the linear form
``N_f (F_rl + F_rr) - N_r (F_fl + F_fr) >= 0`` (scaled by ``1/(N_f + N_r)``), which stays
defined when an axle is unloaded (then it is vacuous: an unloaded axle has no friction budget
anyway, and the other axle may use its own). Because the lateral force is shared in proportion
to load, the lateral utilisation ``F_y,i/N_i`` is the same on every wheel, so this longitudinal
rule is the same as the rule on combined utilisation.

QP (variables ``f = F_x / (m g)``, moments normalised by ``m g t_ref`` with ``t_ref`` the mean
half track, so that everything is O(1) for OSQP)::

    min  w_F (1'f - f_target)^2 + w_M (a'f - m_target)^2 + w_r |Pi (f - f_prop)|^2
    s.t. -limit_i/(m g) <= f_i <= 0,   rule row >= 0

with ``a_i = -y_i / t_ref``, ``Pi`` the projector onto the complement of ``span{1, a}`` (of
``span{1}`` if ``w_M = 0``) and ``f_prop`` the preferred split of ``min(f_target, 0)``: within
an axle in proportion to load, and the rear axle's utilisation ``(1 - rear_utilisation_margin)``
times the front's (margin 0.05 by default: the ideal, load-proportional EBD split moved slightly
inside the rule, so that a load-estimate error does not put the rear above the front, and so
that the optimum does not sit exactly on the
rule's boundary, where OSQP converged slowly in tests). The regularisation only fixes the two
directions that change neither total force nor yaw moment, so the solution is unique (``P``
positive definite) and, whenever the preferred split itself fits the limits, the target is tracked
exactly (no regularisation bias). When reaching the target needs a split far from the preferred
one (some wheel at its limit), the regularisation costs a little force, of order
``weight_regularisation / weight_force`` times the departure: 0.6 N of 8.8 kN in the
weak-front-actuator test, 1 N or less against an LP of the best achievable force in the low-mu
tests, well inside ``saturation_force_tolerance``. Where the target is unreachable the weighted
least-squares optimum is the best achievable compromise (``saturated=True``, with the achieved and
requested values). ``P`` and the sparsity of ``A`` are fixed at construction; each call updates
``q``, ``l``, ``u`` and the rule row's values, and OSQP warm starts from the previous solution.
Polishing is off by default: in osqp 1.1.3 it prints a line to stdout on every solve with no
active constraint (osqp/osqp#785); tight tolerances (1e-9 in the normalised units, about 1e-5 N)
give the accuracy instead (measured: within 0.02 N of a Clarabel solve of the same QP).

After a solve the forces are clipped to each wheel's box (removing solver-tolerance violations,
so no wheel ever exceeds its limit) and the rule is re-imposed by scaling the rear axle down if
needed. If OSQP does not report ``SOLVED`` (max iterations, time limit, inaccurate, infeasible,
an exception), the documented fallback split is used and ``status`` is ``FALLBACK``: every wheel
at the same utilisation ``F_i = f_target N_i / sum(N)`` (the load-proportional, ideal EBD split),
clipped to each wheel's limit, then the rear axle scaled down if a clipped front axle would leave
it above the front's utilisation; the yaw target is ignored in the fallback. The next solve then
starts cold (zero primal and dual iterates), not from the failed iterate.
"""

from __future__ import annotations

import enum
import math
import time
from dataclasses import dataclass

import numpy as np
import osqp
import scipy.sparse as sp

from nonplanar_safety.ebd_params import EbdParams
from nonplanar_safety.road.surface import GRAVITY
from nonplanar_safety.vehicle import FL, FR, RL, RR, WHEEL_NAMES, VehicleParams

from .inputs import EbdInputError, checked_scalar, checked_vector
from .wheels import REAR, Y, wheel_positions

__all__ = ['AllocationStatus', 'BrakeAllocation', 'BrakeAllocator']


class AllocationStatus(enum.Enum):
    OPTIMAL = 'optimal'  #: OSQP solved; forces are the QP optimum (clipped to the boxes)
    FALLBACK = 'fallback'  #: OSQP failed; forces are the documented load-proportional fallback split


@dataclass(frozen=True)
class BrakeAllocation:
    """Result of one allocation. Arrays have shape (4,), order fl, fr, rl, rr.

    ``forces`` [N] (<= 0, braking negative), ``torques`` [N m] (>= 0), ``limits`` [N] each wheel's
    max brake force magnitude, ``friction_limits`` / ``actuator_limits`` [N] its two parts,
    ``lateral_shares`` [N] the lateral force assigned to each wheel, ``at_limit`` (bool) wheels at
    their limit. Forces [N], moments [N m], times [s].
    """

    forces: np.ndarray
    torques: np.ndarray  #: |forces| r + inertia_torque on the braking wheels, <= the torque limits
    limits: np.ndarray
    friction_limits: np.ndarray
    actuator_limits: np.ndarray
    lateral_shares: np.ndarray
    at_limit: np.ndarray
    force_requested: float
    force_achieved: float
    yaw_moment_requested: float
    yaw_moment_achieved: float
    utilisation_front: float  #: -(F_fl + F_fr) / (mu N_f), 0 if the axle is unloaded
    utilisation_rear: float
    saturated: bool
    lateral_saturated: bool  #: the lateral force alone uses all adherence (|F2| >= mu sum N)
    status: AllocationStatus
    solver_status: str  #: OSQP status text, or the exception text
    solver_status_val: int  #: osqp.SolverStatus value, -1 if the solver raised
    solver_iterations: int
    solve_time: float  #: OSQP run time [s]
    total_time: float  #: wall time of the whole allocate() call [s]
    deceleration: float = 0.0  #: a = max(-force_achieved, 0) / m [m/s^2], for the wheel-inertia term
    inertia_torque: float = 0.0  #: I_w a / r [N m] added to each braking wheel's torque

    def as_dict(self) -> dict[str, object]:
        """Flat, JSON-friendly view (for diagnostics)."""
        out: dict[str, object] = {}
        for name in ('forces', 'torques', 'limits'):
            for k, wheel in enumerate(WHEEL_NAMES):
                out[f'{name}_{wheel}'] = float(getattr(self, name)[k])
        for name in (
            'force_requested',
            'force_achieved',
            'yaw_moment_requested',
            'yaw_moment_achieved',
            'utilisation_front',
            'utilisation_rear',
            'saturated',
            'lateral_saturated',
            'solver_status',
            'solver_iterations',
            'solve_time',
            'total_time',
            'deceleration',
            'inertia_torque',
        ):
            out[name] = getattr(self, name)
        out['status'] = self.status.value
        return out


class BrakeAllocator:
    """Distributes a brake force and yaw moment over the four wheels (QP with OSQP, fixed sparsity)."""

    def __init__(self, vehicle: VehicleParams, params: EbdParams | None = None):
        self.vehicle = vehicle
        self.params = p = params if params is not None else EbdParams()
        self._force_scale = vehicle.mass * GRAVITY  # [N]
        t_ref = 0.5 * (vehicle.half_track_front + vehicle.half_track_rear)
        self._moment_scale = self._force_scale * t_ref  # [N m]
        pos = wheel_positions(vehicle)
        self._moment_arm = -pos[:, Y]  # [m]: M_z = arm @ F
        a = self._moment_arm / t_ref
        ones = np.ones(4)
        # Regularise only the directions the tracking terms leave free (yaw too if it is not tracked).
        proj = np.eye(4) - np.outer(ones, ones) / 4.0
        if p.weight_yaw_moment > 0.0:
            proj -= np.outer(a, a) / (a @ a)
        self._a = a
        self._proj = proj
        H = p.weight_force * np.outer(ones, ones) + p.weight_yaw_moment * np.outer(a, a)
        H = H + p.weight_regularisation * proj
        self._P = sp.triu(sp.csc_matrix(2.0 * H), format='csc')
        self._torque_limits = np.asarray(p.torque_limits, float)
        self._actuator_limits = self._torque_limits / p.rolling_radius
        # A: 4 identity rows (boxes) + optionally the rule row; CSC with explicit entries in every column.
        self._rule = p.rear_not_above_front
        nrows = 5 if self._rule else 4
        if self._rule:
            indptr = np.arange(0, 9, 2)
            indices = np.array([0, 4, 1, 4, 2, 4, 3, 4])  # column j: box row j, rule row 4
            data = np.tile([1.0, 0.0], 4)
        else:
            indptr, indices, data = np.arange(5), np.arange(4), np.ones(4)
        self._A = sp.csc_matrix((data, indices, indptr), shape=(nrows, 4))
        self._A_data = self._A.data.copy()
        self._rule_idx = np.arange(1, 8, 2)
        self._l = np.zeros(nrows)
        self._u = np.zeros(nrows)
        if self._rule:
            self._u[4] = np.inf
        self._solver = osqp.OSQP()
        self._solver.setup(
            self._P,
            np.zeros(4),
            self._A,
            np.full(nrows, -1.0),
            self._u.copy(),
            verbose=False,
            eps_abs=p.osqp_eps_abs,
            eps_rel=p.osqp_eps_rel,
            max_iter=p.osqp_max_iter,
            time_limit=p.osqp_time_limit if p.osqp_time_limit > 0.0 else 1e10,  # OSQP's own 'no limit'
            polishing=p.osqp_polishing,
            warm_starting=p.osqp_warm_starting,
        )

    # -- pieces usable on their own (diagnostics, tests)

    def inertia_torque(self, force: float) -> float:
        """``I_w a / r`` [N m] with ``a = max(-force, 0) / m``: the torque each braking wheel needs, on top of
        ``|F_x,i| r``, to decelerate its spin with the car when the total tire force is ``force`` [N]."""
        decel = max(-checked_scalar('force', force), 0.0) / self.vehicle.mass
        return self.params.wheel_inertia * decel / self.params.rolling_radius

    def brake_torques(self, forces) -> np.ndarray:
        """Brake torques (4,) [N m] for wheel forces (4,) [N] (<= 0): ``|F_i| r`` plus
        :meth:`inertia_torque` of their sum on the braking wheels, clipped to the torque limits."""
        F = checked_vector('forces', forces, 4)
        braking = F < 0.0
        torques = np.abs(F) * self.params.rolling_radius + np.where(braking, self.inertia_torque(F.sum()), 0.0)
        return np.minimum(torques, self._torque_limits)

    def force_of_torques(self, torques) -> float:
        """Total tire force [N] (braking < 0) that brake torques (4,) [N m] from :meth:`brake_torques` stand for: the
        inverse of ``T_i = |F_i| r + I_w a / r`` summed over the n wheels with ``T_i > 0``,
        ``-sum(T) / (r + n I_w / (m r))`` (exact unless a torque was clipped at its limit)."""
        T = checked_vector('torques', torques, 4)
        r, n = self.params.rolling_radius, int(np.count_nonzero(T > 0.0))
        return -float(T.sum()) / (r + n * self.params.wheel_inertia / (self.vehicle.mass * r))

    def actuator_limits(self, force_target: float = 0.0) -> np.ndarray:
        """Per-wheel actuator force limits (4,) [N]: ``(torque_limit_i - inertia_torque(force_target)) / r``, >= 0."""
        reserve = self.inertia_torque(min(checked_scalar('force_target', force_target), 0.0))
        return np.maximum(self._torque_limits - reserve, 0.0) / self.params.rolling_radius

    def wheel_limits(self, loads, lateral_force: float = 0.0, mu: float | None = None, force_target: float = 0.0):
        """Per-wheel limits for (validated) loads (4,) [N] and lateral force F2 [N]; the actuator part keeps the
        wheel-inertia torque of ``force_target`` [N] (braking < 0) in reserve (:meth:`actuator_limits`).

        Returns ``(limits, friction_limits, lateral_shares, lateral_saturated)``: arrays (4,) [N]
        and a bool. See the module docstring for the load-proportional lateral share.
        """
        N = self._check_loads(loads)
        F2 = checked_scalar('lateral_force', lateral_force)
        mu = self._check_mu(mu)
        total = float(N.sum())
        if total > 0.0:
            shares = F2 * N / total
            ratio = F2 / total
        else:
            shares, ratio = np.zeros(4), 0.0
        lateral_saturated = total <= 0.0 or abs(ratio) >= mu
        friction = N * math.sqrt(max(mu * mu - ratio * ratio, 0.0))
        return np.minimum(friction, self.actuator_limits(force_target)), friction, shares, lateral_saturated

    def yaw_moment(self, forces) -> float:
        """Yaw moment [N m] of longitudinal wheel forces (4,) [N]: sum F_i (-y_i)."""
        return float(self._moment_arm @ np.asarray(forces, float))

    def allocate(
        self,
        force_target: float,
        loads,
        lateral_force: float = 0.0,
        yaw_moment_target: float = 0.0,
        mu: float | None = None,
    ) -> BrakeAllocation:
        """Distribute ``force_target`` [N] (braking negative) and ``yaw_moment_target`` [N m].

        ``loads`` (4,) [N] normal loads fl, fr, rl, rr (>= 0, e.g. ``LoadEstimate.contact_loads``),
        ``lateral_force`` [N] the measured F2, ``mu`` the adherence (default ``vehicle.mu``).
        A positive ``force_target`` cannot be produced by brakes: the result is zero force, flagged
        saturated. Raises :class:`EbdInputError` on bad input.
        """
        wall0 = time.perf_counter()
        F_t = checked_scalar('force_target', force_target)
        M_t = checked_scalar('yaw_moment_target', yaw_moment_target)
        N = self._check_loads(loads)
        limits, friction, shares, lat_sat = self.wheel_limits(N, lateral_force, mu, F_t)
        mu_v = self._check_mu(mu)
        S, SM = self._force_scale, self._moment_scale
        f_t, m_t = F_t / S, M_t / SM
        f_prop = self._preferred_split(min(f_t, 0.0), N)
        p = self.params
        q = -2.0 * (p.weight_force * f_t * np.ones(4) + p.weight_yaw_moment * m_t * self._a)
        q -= 2.0 * p.weight_regularisation * (self._proj @ f_prop)
        self._l[:4] = -limits / S
        if self._rule:
            Nf, Nr = N[FL] + N[FR], N[RL] + N[RR]
            row = np.array([-Nr, -Nr, Nf, Nf]) / (Nf + Nr) if Nf + Nr > 0.0 else np.zeros(4)
            self._A_data[self._rule_idx] = row
        status, status_text, status_val, iters, solve_time = AllocationStatus.FALLBACK, '', -1, 0, 0.0
        x = None
        try:
            kwargs = {'q': q, 'l': self._l, 'u': self._u}
            if self._rule:
                kwargs['Ax'] = self._A_data
            self._solver.update(**kwargs)
            res = self._solver.solve(raise_error=False)
            info = res.info
            status_text, status_val, iters = str(info.status), int(info.status_val), int(info.iter)
            solve_time = float(info.run_time)
            if status_val == osqp.SolverStatus.OSQP_SOLVED and res.x is not None and np.isfinite(res.x).all():
                x = np.asarray(res.x, float) * S
                status = AllocationStatus.OPTIMAL
        except (osqp.OSQPException, ValueError) as exc:  # solver raised: treat as failed solve
            status_text = f'exception: {exc!r}'
        if x is None:
            forces = self._fallback(F_t, N, limits)
            self._reset_warm_start()
        else:
            forces = self._enforce_rule(np.clip(x, -limits, 0.0), N)
        F_a = float(forces.sum())
        M_a = self.yaw_moment(forces)
        saturated = abs(F_a - F_t) > p.saturation_force_tolerance or abs(M_a - M_t) > p.saturation_moment_tolerance
        Nf, Nr = N[FL] + N[FR], N[RL] + N[RR]
        u_f = -(forces[FL] + forces[FR]) / (mu_v * Nf) if Nf > 0.0 else 0.0
        u_r = -(forces[RL] + forces[RR]) / (mu_v * Nr) if Nr > 0.0 else 0.0
        tol = 1e-6 * S
        return BrakeAllocation(
            forces=forces,
            torques=self.brake_torques(forces),
            limits=limits,
            friction_limits=friction,
            actuator_limits=self.actuator_limits(F_t),
            lateral_shares=shares,
            at_limit=forces <= -limits + tol,
            force_requested=F_t,
            force_achieved=F_a,
            yaw_moment_requested=M_t,
            yaw_moment_achieved=M_a,
            utilisation_front=float(u_f),
            utilisation_rear=float(u_r),
            saturated=bool(saturated),
            lateral_saturated=bool(lat_sat),
            status=status,
            solver_status=status_text,
            solver_status_val=status_val,
            solver_iterations=iters,
            solve_time=solve_time,
            total_time=time.perf_counter() - wall0,
            deceleration=max(-F_a, 0.0) / self.vehicle.mass,
            inertia_torque=self.inertia_torque(F_a),
        )

    def fallback_split(self, force_target: float, loads, lateral_force: float = 0.0, mu: float | None = None):
        """The documented fallback forces (4,) [N] (also used when OSQP fails)."""
        F_t = checked_scalar('force_target', force_target)
        limits = self.wheel_limits(loads, lateral_force, mu, F_t)[0]
        return self._fallback(F_t, self._check_loads(loads), limits)

    # -- internals

    def _reset_warm_start(self) -> None:
        """After a failed solve, do not warm start the next one from the failed iterate."""
        try:
            self._solver.warm_start(x=np.zeros(4), y=np.zeros(self._A.shape[0]))
        except (osqp.OSQPException, ValueError):  # pragma: no cover - the next solve reports any problem
            pass

    def _preferred_split(self, f: float, N: np.ndarray) -> np.ndarray:
        """Regularisation target: ``f`` split with each axle's wheels in proportion to load and the rear
        axle's utilisation ``(1 - rear_utilisation_margin)`` times the front's (load-proportional if 0)."""
        k = 1.0 - self.params.rear_utilisation_margin
        weights = N.copy()
        weights[list(REAR)] *= k
        total = float(weights.sum())
        return f * weights / total if total > 0.0 else np.zeros(4)

    def _fallback(self, F_t: float, N: np.ndarray, limits: np.ndarray) -> np.ndarray:
        total = float(N.sum())
        if F_t >= 0.0 or total <= 0.0:
            return np.zeros(4)
        forces = np.maximum(F_t * N / total, -limits)
        return self._enforce_rule(forces, N)

    def _enforce_rule(self, forces: np.ndarray, N: np.ndarray) -> np.ndarray:
        """Scale the rear axle down so that its utilisation does not exceed the front's (if the rule is on)."""
        if not self._rule:
            return forces
        Nf, Nr = N[FL] + N[FR], N[RL] + N[RR]
        rear = -(forces[RL] + forces[RR])
        if rear <= 0.0 or Nr <= 0.0 or Nf <= 0.0:  # unloaded axle: the rule's linear form is vacuous
            return forces
        u_f = -(forces[FL] + forces[FR]) / Nf
        u_r = rear / Nr
        if u_r <= u_f * (1.0 + 1e-9):
            return forces
        out = forces.copy()
        out[list(REAR)] *= u_f / u_r
        return out

    def _check_loads(self, loads) -> np.ndarray:
        N = checked_vector('loads', loads, 4)
        if np.any(N < 0.0):
            bad = ', '.join(f'{WHEEL_NAMES[k]}={N[k]:.6g}' for k in np.flatnonzero(N < 0.0))
            raise EbdInputError(f'loads must be >= 0 (clip estimates first, see LoadEstimate.contact_loads): {bad}')
        return N

    def _check_mu(self, mu) -> float:
        if mu is None:
            return self.vehicle.mu
        mu = checked_scalar('mu', mu)
        if not 0.0 < mu <= 3.0:
            raise EbdInputError(f'mu must be in (0, 3], got {mu}')
        return mu
