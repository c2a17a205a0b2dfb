"""Operating limits of a four-wheeled vehicle on a nonplanar road (paper section 2).

For stages k = 0..N-1 with motion parameters (s, y, theta_s, beta, kappa_s, kappa_beta)
the tire forces F1, F2, F3 (body frame) and the four wheel normal loads are affine in
the decision variables (v^2, v_dot). :func:`stage_coefficients` returns those affine
coefficients for all stages at once (vectorised, no loop over stages); the planner
and the steady-state envelope (:func:`steady_state_limit`, and the window of safe speeds
v_min <= v <= v_max of :func:`steady_state_window`) consume them.

Model (paper eqs 1-12, with the conventions of :mod:`nonplanar_safety.road.surface`):

* v1 = v cos(beta), v2 = v sin(beta), v3 = 0; theta_s_dot = kappa_s v, beta_dot = kappa_beta v.
* [s_dot, y_dot] = (I - h II)^-1 J [v1, v2]  (``geometry.surface_rates`` with n = h, the
  centre-of-mass height: v is the speed of the centre of mass, which on a curved
  surface travels on the offset surface x + h e_n).
* [-w2, w1] = M [v1, v2] with M = ``geometry.rotation_map(theta_s, h)``;
  w3 = theta_s_dot + heading_rate_s s_dot + heading_rate_y y_dot (surface.py sign
  convention; the printed eq. (6) has the x_yy/sign misprints documented in surface.py).
* v1_dot = v_dot cos(beta) - v^2 kappa_beta sin(beta), v2_dot = v_dot sin(beta) + v^2 kappa_beta cos(beta).
* Newton: F^b = m (v_dot + w x v) with v3 = 0 (paper eq. 4).
* Euler: K1 = I1 w1_dot + (I3 - I2) w2 w3, K2 = I2 w2_dot + (I1 - I3) w3 w1 (paper eq. 5) with
  [-w2_dot, w1_dot] ~ M [v1_dot, v2_dot] (paper eq. 10). Every w_i is v times a
  stage constant, so products w_i w_j are proportional to v^2: everything is affine
  in (v^2, v_dot).
* Tire force = body force - gravity - aero. Gravity m (0, 0, -g) in world is rotated to
  the body with ``geometry.body_frame``; aero drag ``c_d v^2`` opposes the velocity
  direction (cos beta, sin beta, 0) and downforce ``c_l v^2`` acts along -e3, both at
  the centre of mass (no aero moment). Hence
  F^t = F^b + m g (e1.z, e2.z, e3.z) + c_d v^2 (cos beta, sin beta, 0) + c_l v^2 (0, 0, 1).
* Moments of the normal loads (paper eq. 11): the tangential tire forces act at the
  contact patches, -h e3 from the centre of mass, so their moment about the centre of
  mass is (-h e3) x (F1, F2, 0) = (h F2, -h F1, 0); the total moment K = K^N + (h F2, -h F1)
  gives K1N = K1 - h F2, K2N = K2 + h F1 (as printed).
* Wheel loads: ``vehicle.wheel_loads`` (the one load-transfer implementation).

Velocities are along the direction of travel, v >= 0 (the planner's v^2 variable cannot
carry a sign; reversing is out of scope), and v_dot = dv/dt is the rate of change of the
speed of the centre of mass (not of the velocity vector, whose turning is the w x v term).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .road.friction import MAX_MU, MIN_MU
from .road.surface import GRAVITY, Surface
from .vehicle import WHEEL_NAMES, VehicleParams, wheel_loads

__all__ = [
    'V2',
    'VDOT',
    'CONST',
    'F1',
    'F2',
    'F3',
    'ROAD_MODELS',
    'BINDING_FRICTION',
    'BINDING_NONE',
    'LimitsError',
    'StageCoefficients',
    'stage_coefficients',
    'evaluate',
    'steady_state_limit',
    'SpeedWindow',
    'steady_state_window',
    'holds_at_standstill',
    'select_surface',
]

#: Column indices of the affine coefficients: value = c[V2] v^2 + c[VDOT] v_dot + c[CONST].
V2, VDOT, CONST = 0, 1, 2
#: Row indices of the tire force components (body frame: 1 forward, 2 left, 3 normal).
F1, F2, F3 = 0, 1, 2
#: Accepted values of the ``road_model`` switch.
ROAD_MODELS = ('nonplanar', 'planar')
#: Names used for the binding constraint (plus the wheel names of :data:`WHEEL_NAMES`).
BINDING_FRICTION = 'friction'
BINDING_NONE = 'none'


class LimitsError(ValueError):
    """Invalid stage parameters for the operating limits (NaN, wrong shape, unknown road model)."""


@dataclass(frozen=True)
class StageCoefficients:
    """Affine coefficients in (v^2 [m^2/s^2], v_dot [m/s^2], 1) for N stages.

    Attributes:
        F: tire forces, shape (N, 3, 3) [rows F1, F2, F3; columns V2, VDOT, CONST] [N s^2/m^2, kg, N].
        K_N: roll and pitch moments of the normal loads (K1N, K2N), shape (N, 2, 3) [N m per unit].
        loads: wheel normal loads in :data:`WHEEL_NAMES` order, shape (N, 4, 3) [N per unit].
        rates: [s_dot, y_dot] per unit speed of the centre of mass, shape (N, 2) [1/1]; the distance
            travelled by the centre of mass per unit s is ``1 / rates[:, 0]`` when following s.
        mu: road adherence of each stage's friction cone, shape (N,) [1].
        weight: m g [N], the normalisation used by the planner.
    """

    F: np.ndarray
    K_N: np.ndarray
    loads: np.ndarray
    rates: np.ndarray
    mu: np.ndarray
    weight: float

    @property
    def n_stages(self) -> int:
        return self.F.shape[0]


def select_surface(road: Surface, road_model: str) -> Surface:
    """The surface used for the limits: ``road`` itself or its planar model ``road.planar()``.

    The planar model (the paper's comparison) keeps the plan view and lays it flat with
    gravity straight down. Raises :class:`LimitsError` for an unknown model name or a
    surface without a ``planar()`` method.
    """
    if road_model not in ROAD_MODELS:
        raise LimitsError(f'road_model must be one of {ROAD_MODELS}, got {road_model!r}')
    if road_model == 'nonplanar':
        return road
    planar = getattr(road, 'planar', None)
    if planar is None:
        raise LimitsError(f'road_model {road_model!r}: surface {type(road).__name__} has no planar() model')
    return planar()


def _as_stage_array(name: str, value, n: int | None) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0 and n is not None:
        arr = np.full(n, float(arr))
    if arr.ndim != 1:
        raise LimitsError(f'stage parameter {name!r} must be a 1-D array, got shape {arr.shape}')
    if n is not None and arr.shape[0] != n:
        raise LimitsError(f'stage parameter {name!r} must have {n} entries, got {arr.shape[0]}')
    if not np.isfinite(arr).all():
        raise LimitsError(f'stage parameter {name!r} contains NaN or inf')
    return arr


def stage_coefficients(
    surface: Surface,
    vehicle: VehicleParams,
    s,
    y,
    theta_s=0.0,
    beta=0.0,
    kappa_s=0.0,
    kappa_beta=0.0,
    mu=None,
) -> StageCoefficients:
    """Affine coefficients of tire forces and wheel loads for all stages (see module docstring).

    Args:
        surface: road surface (use :func:`select_surface` for the planar model).
        vehicle: vehicle parameters (mass, inertias, geometry, aero, mu).
        s, y: stage coordinates, shape (N,) [m].
        theta_s, beta: heading relative to x_s and sideslip, shape (N,) or scalar [rad].
        kappa_s, kappa_beta: d theta_s / dl and d beta / dl, shape (N,) or scalar [rad/m].
        mu: adherence of each stage's friction cone, shape (N,) or scalar [1] (e.g.
            :func:`~nonplanar_safety.adherence.resolve_adherence`); default ``vehicle.mu`` at every stage.

    Raises:
        LimitsError: non-finite or mis-shaped stage parameters, mu outside [MIN_MU, MAX_MU].
    """
    s = _as_stage_array('s', s, None)
    n = s.shape[0]
    y = _as_stage_array('y', y, n)
    theta_s = _as_stage_array('theta_s', theta_s, n)
    beta = _as_stage_array('beta', beta, n)
    kappa_s = _as_stage_array('kappa_s', kappa_s, n)
    kappa_beta = _as_stage_array('kappa_beta', kappa_beta, n)
    mu = _as_stage_array('mu', vehicle.mu if mu is None else mu, n)
    if not np.all((mu >= MIN_MU) & (mu <= MAX_MU)):
        raise LimitsError(f"stage parameter 'mu' must lie in [{MIN_MU}, {MAX_MU}], got {mu.min():g}..{mu.max():g}")

    m, h = vehicle.mass, vehicle.com_height
    geo = surface.geometry(s, y)
    cb, sb = np.cos(beta), np.sin(beta)
    u = np.stack([cb, sb], axis=-1)  # [v1, v2] / v
    rates = geo.surface_rates(theta_s, h, u)  # [s_dot, y_dot] / v
    M = geo.rotation_map(theta_s, h)
    mv = np.einsum('kij,kj->ki', M, u)  # [-w2, w1] / v
    w1, w2 = mv[:, 1], -mv[:, 0]
    w3 = kappa_s + geo.heading_rate_s * rates[:, 0] + geo.heading_rate_y * rates[:, 1]

    zero = np.zeros(n)
    # [v1_dot, v2_dot] as (v^2, v_dot) coefficients, shape (N, 2 components, 2 columns).
    vdot_v2 = np.stack([-sb * kappa_beta, cb * kappa_beta], axis=-1)
    # Body-frame net force F^b = m (v_dot + w x v), columns (V2, VDOT).
    Fb = m * np.stack(
        [
            np.stack([vdot_v2[:, 0] - w3 * sb, cb], -1),
            np.stack([vdot_v2[:, 1] + w3 * cb, sb], -1),
            np.stack([w1 * sb - w2 * cb, zero], -1),
        ],
        axis=1,
    )
    # Angular accelerations (paper eq. 10): [-w2_dot, w1_dot] ~ M [v1_dot, v2_dot].
    md_v2 = np.einsum('kij,kj->ki', M, vdot_v2)
    md_vd = mv  # M [cos beta, sin beta]
    w1dot = np.stack([md_v2[:, 1], md_vd[:, 1]], -1)
    w2dot = -np.stack([md_v2[:, 0], md_vd[:, 0]], -1)
    I1, I2, I3 = vehicle.inertia_roll, vehicle.inertia_pitch, vehicle.inertia_yaw
    K1 = I1 * w1dot + ((I3 - I2) * w2 * w3)[:, None] * np.array([1.0, 0.0])
    K2 = I2 * w2dot + ((I1 - I3) * w3 * w1)[:, None] * np.array([1.0, 0.0])

    F = np.zeros((n, 3, 3))
    F[:, :, :CONST] = Fb
    # Minus gravity: m g times the world z component of each body axis (e1.z, e2.z, e3.z).
    R = geo.body_frame(theta_s)
    F[:, :, CONST] = m * GRAVITY * R[:, 2, :]
    # Minus aero: drag opposes (cos beta, sin beta, 0), downforce along -e3.
    F[:, F1, V2] += vehicle.drag_coefficient * cb
    F[:, F2, V2] += vehicle.drag_coefficient * sb
    F[:, F3, V2] += vehicle.lift_coefficient

    K_N = np.zeros((n, 2, 3))
    K_N[:, 0, :CONST] = K1
    K_N[:, 1, :CONST] = K2
    K_N[:, 0, :] -= h * F[:, F2, :]
    K_N[:, 1, :] += h * F[:, F1, :]

    loads = np.swapaxes(wheel_loads(vehicle, F[:, F3, :], K_N[:, 0, :], K_N[:, 1, :]), 1, 2)
    return StageCoefficients(F=F, K_N=K_N, loads=loads, rates=rates, mu=mu, weight=m * GRAVITY)


def evaluate(coeffs: StageCoefficients, v2, vdot) -> tuple[np.ndarray, np.ndarray]:
    """Tire forces (N, 3) [N] and wheel loads (N, 4) [N] at v^2 (N,) and v_dot (N,) (or scalars)."""
    n = coeffs.n_stages
    basis = np.stack(np.broadcast_arrays(np.asarray(v2, float), np.asarray(vdot, float), np.ones(n)), -1)
    return np.einsum('kij,kj->ki', coeffs.F, basis), np.einsum('kij,kj->ki', coeffs.loads, basis)


def _linear_upper(a: np.ndarray, c: np.ndarray) -> np.ndarray:
    """sup{q >= 0 : a q + c >= 0 on [0, q]}; 0 where c < 0 (violated at standstill)."""
    with np.errstate(divide='ignore', invalid='ignore'):
        bound = np.where(a < 0.0, -c / a, np.inf)
    return np.where(c < 0.0, 0.0, np.maximum(bound, 0.0))


def _cone_quadratic(a: np.ndarray, c: np.ndarray, mu: np.ndarray) -> tuple[np.ndarray, ...]:
    """(A, B, C, tiny, feasible0) of the cone condition f(q) = A q^2 + B q + C <= 0 per row of (a, c) (N, 3):
    A = a1^2 + a2^2 - mu^2 a3^2, B = 2 (a1 c1 + a2 c2 - mu^2 a3 c3), C = c1^2 + c2^2 - mu^2 c3^2; ``tiny`` where A
    is negligible against B and C (f is then linear); ``feasible0`` where the cone holds at q = 0 (standstill)."""
    a1, a2, a3 = a[:, F1], a[:, F2], a[:, F3]
    c1, c2, c3 = c[:, F1], c[:, F2], c[:, F3]
    mu2 = mu * mu
    A = a1 * a1 + a2 * a2 - mu2 * a3 * a3
    B = 2.0 * (a1 * c1 + a2 * c2 - mu2 * a3 * c3)
    C = c1 * c1 + c2 * c2 - mu2 * c3 * c3
    tiny = np.abs(A) <= 1e-12 * (np.abs(B) + np.abs(C) + 1e-300)
    feasible0 = (C <= 1e-12 * (c1 * c1 + c2 * c2 + mu2 * c3 * c3 + 1e-300)) & (c3 >= 0.0)
    return A, B, C, tiny, feasible0


def _cone_upper(a: np.ndarray, c: np.ndarray, mu: np.ndarray) -> np.ndarray:
    """sup{q >= 0 : ||(a1 q + c1, a2 q + c2)|| <= mu (a3 q + c3) on [0, q]} for rows of (a, c) (N, 3).

    The cone holds iff f(q) = A q^2 + B q + C <= 0 and g(q) = a3 q + c3 >= 0 with
    A = a1^2 + a2^2 - mu^2 a3^2, B = 2 (a1 c1 + a2 c2 - mu^2 a3 c3), C = c1^2 + c2^2 - mu^2 c3^2.
    The feasible set is an interval (convex); starting feasible at q = 0 its upper end is
    the first root of f above 0 (A > 0: the larger root; A < 0: the smaller root if it is
    >= 0, else unbounded on this nappe; A = 0: linear), and never beyond the root of g.
    """
    A, B, C, tiny, feasible0 = _cone_quadratic(a, c, mu)
    a3, c3 = a[:, F3], c[:, F3]
    A_safe = np.where(tiny, 1.0, A)
    with np.errstate(divide='ignore', invalid='ignore'):
        disc = np.sqrt(np.maximum(B * B - 4.0 * A * C, 0.0))
        # Numerically stable roots of A q^2 + B q + C: t / A and C / t with t = -(B + sign(B) disc) / 2.
        t = -0.5 * (B + np.copysign(disc, B))
        r_a = t / A_safe
        r_b = np.where(t != 0.0, C / np.where(t != 0.0, t, 1.0), r_a)
        lo, hi = np.minimum(r_a, r_b), np.maximum(r_a, r_b)
        quad = np.where(A > 0.0, hi, np.where(lo >= 0.0, lo, np.where(hi <= 0.0, np.inf, lo)))
        lin = np.where(B > 0.0, -C / np.where(B > 0.0, B, 1.0), np.inf)
        bound_f = np.where(tiny, lin, quad)
        bound_g = np.where(a3 < 0.0, -c3 / np.where(a3 < 0.0, a3, 1.0), np.inf)
    bound = np.fmin(np.maximum(bound_f, 0.0), np.maximum(bound_g, 0.0))
    return np.where(feasible0, bound, 0.0)


def steady_state_limit(coeffs: StageCoefficients, v_cap: float = 100.0) -> tuple[np.ndarray, tuple[str, ...]]:
    """Steady-state maximum safe speed per stage (v_dot = 0), closed form from the coefficients.

    The largest v^2 >= 0 such that the friction cone and all four wheel loads >= 0 hold for
    every speed from standstill up to it. Returns ``(v_max (N,) [m/s], binding)`` where
    ``binding[k]`` is ``'friction'``, the name of the wheel that lifts first, or ``'none'``
    when no constraint binds below ``v_cap`` [m/s] (then ``v_max = v_cap``). Where the stage
    is infeasible even at standstill (slope too steep for mu, or a wheel unloaded),
    ``v_max = 0`` and ``binding`` names the violated constraint; :func:`steady_state_window` gives the speeds that
    are safe there (v_min <= v <= v_max, e.g. on a steep bank).
    """
    a = coeffs.F[:, :, V2]
    c = coeffs.F[:, :, CONST]
    bounds = np.column_stack(
        [_cone_upper(a, c, coeffs.mu)]
        + [_linear_upper(coeffs.loads[:, i, V2], coeffs.loads[:, i, CONST]) for i in range(len(WHEEL_NAMES))]
    )
    names = (BINDING_FRICTION, *WHEEL_NAMES)
    q_cap = v_cap * v_cap
    which = np.argmin(bounds, axis=1)
    q = bounds[np.arange(bounds.shape[0]), which]
    binding = tuple(names[i] if qk < q_cap else BINDING_NONE for i, qk in zip(which, q, strict=True))
    return np.sqrt(np.minimum(q, q_cap)), binding


def _linear_interval(a: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """{q >= 0 : a q + c >= 0} as (lo, hi) per row; an empty set is (inf, -inf)."""
    with np.errstate(divide='ignore', invalid='ignore'):
        root = -c / np.where(a != 0.0, a, 1.0)
    lo = np.where(c >= 0.0, 0.0, np.where(a > 0.0, root, np.inf))
    hi = np.where(c >= 0.0, _linear_upper(a, c), np.where(a > 0.0, np.inf, -np.inf))
    return lo, hi


def _cone_interval(a: np.ndarray, c: np.ndarray, mu: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """{q >= 0 : ||(a1 q + c1, a2 q + c2)|| <= mu (a3 q + c3)} as (lo, hi) per row of (a, c) (N, 3).

    The set is an interval (a line meets the convex cone in an interval). Where it contains q = 0 (the
    standstill test of :func:`_cone_upper`), ``lo = 0`` and ``hi`` is :func:`_cone_upper`'s bound, so the upper
    end is the same number as the standstill limit. Elsewhere, with f(q) = A q^2 + B q + C and g(q) = a3 q + c3
    as in :func:`_cone_upper`: f <= 0 is the segment between the roots (A > 0), the two rays outside them
    (A < 0; the ray on the side where g grows is the nappe g >= 0), or a ray (A = 0); the result is that set
    intersected with g >= 0 and q >= 0. An empty set is (inf, -inf).
    """
    A, B, C, tiny, feasible0 = _cone_quadratic(a, c, mu)
    a3, c3 = a[:, F3], c[:, F3]
    inf = np.full(A.shape, np.inf)
    with np.errstate(divide='ignore', invalid='ignore', over='ignore'):
        disc2 = B * B - 4.0 * A * C
        disc = np.sqrt(np.maximum(disc2, 0.0))
        t = -0.5 * (B + np.copysign(disc, B))
        r_a = t / np.where(tiny, 1.0, A)
        r_b = np.where(t != 0.0, C / np.where(t != 0.0, t, 1.0), r_a)
        r_lo, r_hi = np.minimum(r_a, r_b), np.maximum(r_a, r_b)
        lin_root = -C / np.where(B != 0.0, B, 1.0)
        # f <= 0 as [f_lo, f_hi].
        seg = (A > 0.0) & ~tiny
        rays = (A < 0.0) & ~tiny
        upper_ray = a3 > 0.0  # A < 0: g >= 0 on the ray that goes to +inf iff a3 > 0
        f_lo = np.where(seg, np.where(disc2 >= 0.0, r_lo, inf), np.where(rays, np.where(upper_ray, r_hi, -inf), 0.0))
        f_hi = np.where(seg, np.where(disc2 >= 0.0, r_hi, -inf), np.where(rays, np.where(upper_ray, inf, r_lo), 0.0))
        f_lo = np.where(rays & (disc2 < 0.0), -inf, f_lo)
        f_hi = np.where(rays & (disc2 < 0.0), inf, f_hi)
        lin_lo = np.where(B < 0.0, lin_root, np.where((B == 0.0) & (C <= 0.0), -inf, np.where(B > 0.0, -inf, inf)))
        lin_hi = np.where(B > 0.0, lin_root, np.where((B == 0.0) & (C <= 0.0), inf, np.where(B < 0.0, inf, -inf)))
        f_lo = np.where(tiny, lin_lo, f_lo)
        f_hi = np.where(tiny, lin_hi, f_hi)
        g_root = -c3 / np.where(a3 != 0.0, a3, 1.0)
        g_lo = np.where(a3 > 0.0, g_root, np.where((a3 < 0.0) | (c3 >= 0.0), -inf, inf))
        g_hi = np.where(a3 < 0.0, g_root, np.where((a3 > 0.0) | (c3 >= 0.0), inf, -inf))
    lo = np.maximum(np.maximum(f_lo, g_lo), 0.0)
    hi = np.minimum(f_hi, g_hi)
    empty = lo > hi
    lo, hi = np.where(empty, np.inf, lo), np.where(empty, -np.inf, hi)
    return np.where(feasible0, 0.0, lo), np.where(feasible0, _cone_upper(a, c, mu), hi)


def holds_at_standstill(coeffs: StageCoefficients) -> np.ndarray:
    """(N,) bool: the friction cone and the four wheel loads hold at v = 0, v_dot = 0 (the standstill test of
    :func:`steady_state_limit`), i.e. the stage's window starts at v_min = 0. Cheaper than
    :func:`steady_state_window` (no roots), for callers that need the window only where it does not."""
    c = coeffs.F[:, :, CONST]
    c1, c2, c3 = c[:, F1], c[:, F2], c[:, F3]
    mu2 = coeffs.mu * coeffs.mu
    C = c1 * c1 + c2 * c2 - mu2 * c3 * c3
    cone = (C <= 1e-12 * (c1 * c1 + c2 * c2 + mu2 * c3 * c3 + 1e-300)) & (c3 >= 0.0)
    return cone & np.all(coeffs.loads[:, :, CONST] >= 0.0, axis=1)


@dataclass(frozen=True)
class SpeedWindow:
    """Steady-state safe speeds per stage: the window v_min <= v <= v_max (:func:`steady_state_window`).

    Attributes:
        v_min: lowest safe steady speed, shape (N,) [m/s]; 0 where the stage can be held at standstill, > 0 on a
            bank (or slope) too steep for mu at rest, where the car slides (or tips) below it.
        v_max: highest safe steady speed, shape (N,) [m/s], capped at ``v_cap``; 0 where no speed is safe.
        binding_min: the constraint that sets ``v_min`` ('friction' or a wheel name), 'none' where v_min = 0.
        binding_max: the constraint that sets ``v_max``, 'none' where nothing binds below ``v_cap``; where no
            speed is safe, the constraint whose upper end is lowest (for a cone that holds at no speed:
            'friction').
        v_cap: the cap [m/s].
    """

    v_min: np.ndarray
    v_max: np.ndarray
    binding_min: tuple[str, ...]
    binding_max: tuple[str, ...]
    v_cap: float

    @property
    def safe(self) -> np.ndarray:
        """(N,) bool: some steady speed in [0, v_cap] is safe (v_min <= v_max); where not, v_min > v_max = 0."""
        return self.v_min <= self.v_max


def steady_state_window(coeffs: StageCoefficients, v_cap: float = 100.0) -> SpeedWindow:
    """Steady-state safe-speed window per stage (v_dot = 0), closed form from the coefficients.

    The same conditions as :func:`steady_state_limit` (friction cone, four wheel loads >= 0), without
    requiring them at standstill: each holds on an interval of v^2 >= 0 (the cone: a line through a convex
    cone; a load: a half-line), and the safe speeds are their intersection [v_min^2, v_max^2], limited to
    [0, v_cap^2]. Where the stage holds at standstill, ``v_min = 0`` and ``v_max`` is :func:`steady_state_limit`'s
    value (the same number). Where the intersection is empty or lies above ``v_cap`` (no safe speed),
    ``v_max = 0`` and ``v_min`` is the lowest speed at which the constraints with a lower bound hold (capped
    at ``v_cap``), so ``v_min > v_max`` (:attr:`SpeedWindow.safe`).

    A point mass on a circle of radius R banked at theta has the window
    v^2 = g R (sin(theta) -/+ mu cos(theta)) / (cos(theta) +/- mu sin(theta)) (v_min = 0 for mu >= tan(theta),
    v_max unbounded for mu >= cot(theta)); with the centre-of-mass height h the radius is R - h sin(theta).
    """
    if not (isinstance(v_cap, (int, float)) and math.isfinite(v_cap) and v_cap > 0.0):
        raise LimitsError(f'v_cap must be a finite number > 0 [m/s], got {v_cap!r}')
    intervals = [_cone_interval(coeffs.F[:, :, V2], coeffs.F[:, :, CONST], coeffs.mu)] + [
        _linear_interval(coeffs.loads[:, i, V2], coeffs.loads[:, i, CONST]) for i in range(len(WHEEL_NAMES))
    ]
    lo = np.column_stack([iv[0] for iv in intervals])
    hi = np.column_stack([iv[1] for iv in intervals])
    names = (BINDING_FRICTION, *WHEEL_NAMES)
    rows = np.arange(lo.shape[0])
    i_lo, i_hi = np.argmax(lo, axis=1), np.argmin(hi, axis=1)
    q_lo, q_hi = lo[rows, i_lo], hi[rows, i_hi]
    q_cap = float(v_cap) ** 2
    safe = (q_lo <= q_hi) & (q_lo <= q_cap)
    v_min = np.sqrt(np.minimum(q_lo, q_cap))
    v_max = np.where(safe, np.sqrt(np.clip(q_hi, 0.0, q_cap)), 0.0)
    binding_min = tuple(names[i] if q > 0.0 else BINDING_NONE for i, q in zip(i_lo, q_lo, strict=True))
    binding_max = tuple(
        names[i] if (q < q_cap or not ok) else BINDING_NONE for i, q, ok in zip(i_hi, q_hi, safe, strict=True)
    )
    return SpeedWindow(v_min=v_min, v_max=v_max, binding_min=binding_min, binding_max=binding_max, v_cap=float(v_cap))
