"""Candidate braking plans without a solver: rollout and feasibility check on one cycle's stages.

A candidate is the intervention u_k = F1_k - B_k per stage (B the driver's force). With the affine
coefficients of :mod:`nonplanar_safety.limits` (F = coeffs.F[k] @ [q, d, 1], q = v^2, d = v_dot), the F1 row
gives d_k = alpha_k + beta_k q_k with alpha_k = (u_k + B_k - c_k) / b_k and beta_k = -a_k / b_k (a, b, c its
V2, VDOT, CONST columns), and the planner's speed continuity q_{k+1} = q_k + (d_k + d_{k+1}) (l_{k+1} - l_k)
becomes the scalar linear recurrence q_{k+1} = g_k q_k + r_k with g_k = (1 + beta_k h_k) / (1 - beta_{k+1} h_k)
and r_k = (alpha_k + alpha_{k+1}) h_k / (1 - beta_{k+1} h_k), h_k = l_{k+1} - l_k. Its closed form
q_k = P_k (q_0 + sum_{j<k} r_j / P_{j+1}), P_k = prod_{j<k} g_j, is evaluated with cumulative sums for many
candidates at once (:func:`rollout`). Once q would go negative the car has stopped: q = d = 0 from there on.
The check (:func:`violation`) evaluates the planner's constraints, friction cone ||(F1, F2)|| <= mu F3 and
wheel loads >= 0, at the rolled-out (q, d) and returns the largest violation per candidate [N].

Used by :class:`nonplanar_safety.planner.BrakingPlanner` when a solve does not finish (its graded fallback):
:func:`shift_plan` (the previous solved plan moved to this cycle's stages), :func:`gentlest_constant` (the
least constant extra braking that is feasible, or the least violating one), :func:`max_braking_force` (the
last resort). No rclpy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .limits import CONST, F1, F2, F3, V2, VDOT, StageCoefficients

__all__ = [
    'FALLBACK_NONE',
    'FALLBACK_SHIFTED',
    'FALLBACK_CONSTANT',
    'FALLBACK_LEAST_VIOLATION',
    'FALLBACK_MAX_BRAKING',
    'FALLBACK_KINDS',
    'ZERO_INTERVENTION_G',
    'COARSE_GRID',
    'FINE_GRID',
    'Rollout',
    'ConstantChoice',
    'rollout',
    'evaluate',
    'violation',
    'shift_plan',
    'gentlest_constant',
    'max_braking_force',
]

#: Which plan a result carries: the solver's own, the previous plan shifted, constant extra braking, maximum braking.
FALLBACK_NONE = 'none'
FALLBACK_SHIFTED = 'shifted'
FALLBACK_CONSTANT = 'constant'
FALLBACK_LEAST_VIOLATION = 'least_violation'
FALLBACK_MAX_BRAKING = 'max_braking'
FALLBACK_KINDS = (FALLBACK_NONE, FALLBACK_SHIFTED, FALLBACK_CONSTANT, FALLBACK_LEAST_VIOLATION, FALLBACK_MAX_BRAKING)
#: Interventions of a stored plan smaller than this [m g] are solver rounding (measured: < 1e-10 m g where the
#: driver's command is safe) and are shifted as exactly 0: a plan that needed no braking gives none.
ZERO_INTERVENTION_G = 1e-6
#: Constant-braking search: COARSE_GRID levels from 0 to the largest braking, then FINE_GRID levels between the
#: last infeasible and the first feasible one (resolution (max braking) / ((COARSE_GRID - 1) * FINE_GRID)).
COARSE_GRID = 33
FINE_GRID = 16


@dataclass(frozen=True)
class Rollout:
    """Candidate plans rolled out on one cycle's stages; arrays have shape (M, N) for M candidates.

    Attributes:
        q: v^2 [m^2/s^2]; d: v_dot [m/s^2] (both 0 where stopped).
        stopped: True from the first stage the car would reach standstill on.
        violation: largest constraint violation per candidate (M,) [N] (0 when feasible, inf when the
            coefficients admit no rollout).
    """

    q: np.ndarray
    d: np.ndarray
    stopped: np.ndarray
    violation: np.ndarray


@dataclass(frozen=True)
class ConstantChoice:
    """A constant extra braking u_k = -braking at every stage and its rollout (M = 1): the gentlest feasible one,
    or the least violating one when none is feasible (:func:`gentlest_constant`)."""

    braking: float  #: [N], >= 0
    plan: Rollout
    candidates: int  #: how many candidates were rolled out and checked
    feasible: bool  #: its violation is within the tolerance
    maximum: bool  #: infeasible, and the largest braking level is the least violating one


def _affine(coeff: np.ndarray, q: np.ndarray, d: np.ndarray) -> np.ndarray:
    """coeff (N, 3) [V2, VDOT, CONST] at q, d (M, N): (M, N)."""
    return coeff[:, V2] * q + coeff[:, VDOT] * d + coeff[:, CONST]


def evaluate(coeffs: StageCoefficients, q: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tire forces (M, N, 3) [N] and wheel loads (M, N, 4) [N] at q, d (M, N)."""
    forces = np.stack([_affine(coeffs.F[:, r], q, d) for r in range(3)], -1)
    loads = np.stack([_affine(coeffs.loads[:, w], q, d) for w in range(coeffs.loads.shape[1])], -1)
    return forces, loads


def violation(coeffs: StageCoefficients, q: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Largest violation [N] of the friction cone and the wheel loads >= 0 per candidate at q, d (M, N);
    0 when every constraint holds. Evaluated row by row of the coefficients (a tenth of the time of the
    full force tensor)."""
    F = coeffs.F
    worst = np.hypot(_affine(F[:, F1], q, d), _affine(F[:, F2], q, d)) - coeffs.mu * _affine(F[:, F3], q, d)
    for w in range(coeffs.loads.shape[1]):
        np.maximum(worst, -_affine(coeffs.loads[:, w], q, d), out=worst)
    return np.maximum(worst.max(axis=-1), 0.0)


def rollout(coeffs: StageCoefficients, l: np.ndarray, v0: float, B: np.ndarray, u: np.ndarray) -> Rollout:
    """Roll the interventions ``u`` ((N,) or (M, N) [N]) out from v0 [m/s] with the driver's force B (N,) [N]
    on stages at distances l (N,) [m] and check them (module docstring)."""
    u = np.atleast_2d(np.asarray(u, float))
    a, b, c = coeffs.F[:, F1, V2], coeffs.F[:, F1, VDOT], coeffs.F[:, F1, CONST]
    alpha = (u + B - c) / b  # (M, N)
    beta = -a / b  # (N,)
    h = np.diff(l)
    den = 1.0 - beta[1:] * h
    g = (1.0 + beta[:-1] * h) / den
    valid = bool(np.all(den > 0.0) and np.all(g > 0.0))
    if not valid:  # not a physical vehicle (|a| h >= m): no rollout, every candidate rejected
        g = np.ones_like(h)
    r = (alpha[:, :-1] + alpha[:, 1:]) * h / den  # (M, N-1)
    log_p = np.concatenate([[0.0], np.cumsum(np.log(g))])
    p = np.exp(log_p)  # P_k, (N,)
    acc = np.concatenate([np.zeros((u.shape[0], 1)), np.cumsum(r / p[1:], axis=1)], axis=1)
    q = p * (v0 * v0 + acc)
    stopped = np.logical_or.accumulate(q < 0.0, axis=1)
    q = np.where(stopped, 0.0, q)
    q[:, 0] = v0 * v0
    d = np.where(stopped, 0.0, alpha + beta * q)
    viol = violation(coeffs, q, d) if valid else np.full(u.shape[0], np.inf)
    return Rollout(q=q, d=d, stopped=stopped, violation=viol)


def shift_plan(prev_s: np.ndarray, prev_u: np.ndarray, s: np.ndarray, weight: float) -> np.ndarray:
    """The stored plan's interventions ``prev_u`` at its stations ``prev_s`` [m], read at this cycle's ``s``:
    linear interpolation, its first / last value outside it; never positive (no less braking than the driver
    asks) and exactly 0 where smaller than :data:`ZERO_INTERVENTION_G` m g (``weight`` = m g [N])."""
    u = np.minimum(np.interp(s, prev_s, prev_u), 0.0)
    u[u > -ZERO_INTERVENTION_G * weight] = 0.0
    return u


def max_braking_force(coeffs: StageCoefficients, v0: float) -> float:
    """Largest braking force [N] the friction cone allows at stage 0 at v0 with v_dot = 0:
    sqrt((mu F3)^2 - F2^2) (>= 0)."""
    f0 = coeffs.F[0, :, V2] * v0 * v0 + coeffs.F[0, :, CONST]
    return math.sqrt(max((float(coeffs.mu[0]) * f0[F3]) ** 2 - f0[F2] ** 2, 0.0))


def _take(plan: Rollout, i: int) -> Rollout:
    rows = slice(i, i + 1)
    return Rollout(q=plan.q[rows], d=plan.d[rows], stopped=plan.stopped[rows], violation=plan.violation[rows])


def gentlest_constant(
    coeffs: StageCoefficients,
    l: np.ndarray,
    v0: float,
    B: np.ndarray,
    tolerance: float,
    base: np.ndarray | None = None,
) -> ConstantChoice:
    """The least constant extra braking c in [0, c_max] on top of the interventions ``base`` (N,) [N] (default
    0: the driver's command; a shifted plan, :func:`shift_plan`) whose rollout, u = base - c, violates no
    constraint by more than ``tolerance`` [N]; c = 0 exactly when ``base`` itself is feasible (``feasible``
    True). c_max = max braking + B_0 + base_0: stage 0's F1 at most the cone's largest braking
    (:func:`max_braking_force`). When no level is feasible: the level of least violation (``feasible`` False;
    ``maximum`` True when that is c_max, i.e. maximum braking is the best achievable).

    Searched on a grid of :data:`COARSE_GRID` levels, refined with :data:`FINE_GRID` levels below the first
    feasible one (feasibility need not be monotone in c: more braking uses more friction)."""
    n = coeffs.n_stages
    base = np.zeros(n) if base is None else np.asarray(base, float)
    driver = rollout(coeffs, l, v0, B, base)  # the common case first: the base command is safe
    if driver.violation[0] <= tolerance:
        return ConstantChoice(braking=0.0, plan=driver, candidates=1, feasible=True, maximum=False)
    c_max = max(max_braking_force(coeffs, v0) + float(B[0]) + float(base[0]), 0.0)
    if c_max == 0.0:  # the command already brakes at least as hard as the cone allows
        return ConstantChoice(braking=0.0, plan=driver, candidates=1, feasible=False, maximum=True)
    levels = np.linspace(0.0, c_max, COARSE_GRID)[1:]
    plans = rollout(coeffs, l, v0, B, base - levels[:, None])
    ok = np.flatnonzero(plans.violation <= tolerance)
    count = 1 + levels.size
    if ok.size == 0:
        best = int(np.argmin(plans.violation))
        if driver.violation[0] <= plans.violation[best]:
            return ConstantChoice(braking=0.0, plan=driver, candidates=count, feasible=False, maximum=False)
        return ConstantChoice(
            braking=float(levels[best]),
            plan=_take(plans, best),
            candidates=count,
            feasible=False,
            maximum=best == levels.size - 1,
        )
    i = int(ok[0])
    lower = levels[i - 1] if i > 0 else 0.0  # the largest level below the first feasible one (infeasible)
    fine = np.linspace(lower, levels[i], FINE_GRID + 1)[1:]
    fine_plans = rollout(coeffs, l, v0, B, base - fine[:, None])
    count += fine.size
    ok = np.flatnonzero(fine_plans.violation <= tolerance)
    if ok.size == 0:  # pragma: no cover - fine[-1] is levels[i] (np.linspace ends exactly at it), feasible
        return ConstantChoice(braking=float(levels[i]), plan=_take(plans, i), candidates=count, feasible=True,
                              maximum=False)  # fmt: skip
    j = int(ok[0])
    return ConstantChoice(braking=float(fine[j]), plan=_take(fine_plans, j), candidates=count, feasible=True,
                          maximum=False)  # fmt: skip
