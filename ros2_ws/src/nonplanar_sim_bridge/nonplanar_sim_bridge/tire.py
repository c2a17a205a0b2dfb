"""Combined-slip Magic Formula tire (Pacejka, Tire and Vehicle Dynamics, 3rd ed., sec. 4.3.2).

Scalar (plain ``math``) on purpose: the simulator evaluates four tires per step and
numpy's per-call overhead on 4-element arrays is larger than the arithmetic.

Sign conventions (wheel frame, ISO): longitudinal slip kappa = (omega r - v_x)/|v_x|
(positive when driving), slip angle alpha with tan(alpha) = -v_y/|v_x| (so a
positive alpha gives a positive, leftward, lateral force). Both are computed by the
simulator with a low-speed regularised denominator.
"""

from __future__ import annotations

import math

from .params import TireParams

__all__ = ['magic_formula', 'cornering_stiffness', 'slip_stiffness']


def cornering_stiffness(tp: TireParams, fz: float) -> float:
    """Pure-slip cornering stiffness K_ya = dFy/dalpha at alpha = 0 [N/rad] for load ``fz`` [N]."""
    if fz <= 0.0:
        return 0.0
    return tp.pKy1 * tp.fz0 * math.sin(2.0 * math.atan(fz / (tp.pKy2 * tp.fz0)))


def slip_stiffness(tp: TireParams, fz: float) -> float:
    """Pure-slip longitudinal stiffness K_xk = dFx/dkappa at kappa = 0 [N] for load ``fz`` [N]."""
    if fz <= 0.0:
        return 0.0
    dfz = (fz - tp.fz0) / tp.fz0
    return fz * (tp.pKx1 + tp.pKx2 * dfz) * math.exp(tp.pKx3 * dfz)


def magic_formula(tp: TireParams, fz: float, kappa: float, alpha: float, mu: float) -> tuple[float, float, float]:
    """Combined-slip tire forces.

    Args:
        tp: coefficients. fz: normal load [N] (<= 0 gives no force). kappa: longitudinal
        slip [1]. alpha: slip angle [rad]. mu: road adherence scaling the peak [1].

    Returns:
        (Fx, Fy, kx): forces in the wheel frame [N] and the effective longitudinal
        stiffness dFx/dkappa used by the simulator's implicit wheel-spin update [N]
        (the secant Fx/kappa, or the initial slope at kappa = 0).
    """
    if fz <= 0.0:
        return 0.0, 0.0, 0.0
    dfz = (fz - tp.fz0) / tp.fz0
    # pure longitudinal slip
    dx = mu * (tp.pDx1 + tp.pDx2 * dfz) * fz
    kxk = fz * (tp.pKx1 + tp.pKx2 * dfz) * math.exp(tp.pKx3 * dfz)
    bx = kxk / (tp.pCx1 * dx)
    sgn_k = 1.0 if kappa >= 0.0 else -1.0
    ex = min((tp.pEx1 + tp.pEx2 * dfz + tp.pEx3 * dfz * dfz) * (1.0 - tp.pEx4 * sgn_k), 1.0)
    bk = bx * kappa
    fx0 = dx * math.sin(tp.pCx1 * math.atan(bk - ex * (bk - math.atan(bk))))
    # pure lateral slip
    dy = mu * (tp.pDy1 + tp.pDy2 * dfz) * fz
    kya = tp.pKy1 * tp.fz0 * math.sin(2.0 * math.atan(fz / (tp.pKy2 * tp.fz0)))
    by = kya / (tp.pCy1 * dy)
    ey = min(tp.pEy1 + tp.pEy2 * dfz, 1.0)
    ba = by * alpha
    fy0 = dy * math.sin(tp.pCy1 * math.atan(ba - ey * (ba - math.atan(ba))))
    # combined slip: cosine weighting functions (S_Hxa = S_Hyk = 0, so the normalising cosines are 1)
    bxa = tp.rBx1 * math.cos(math.atan(tp.rBx2 * kappa))
    gxa = math.cos(tp.rCx1 * math.atan(bxa * alpha))
    byk = tp.rBy1 * math.cos(math.atan(tp.rBy2 * (alpha - tp.rBy3)))
    gyk = math.cos(tp.rCy1 * math.atan(byk * kappa))
    fx = gxa * fx0
    fy = gyk * fy0
    kx = fx / kappa if abs(kappa) > 1e-6 else kxk * gxa
    return fx, fy, kx
