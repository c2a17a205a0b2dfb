"""Test-only analytic surfaces with closed-form partials (not part of the library)."""

from __future__ import annotations

import numpy as np

from nonplanar_safety.road.surface import Surface, SurfacePartials


class BankedTurnSurface(Surface):
    """Constant-radius left turn (radius R about (0, R, 0)) with a constant cross-section tilt ``bank`` [rad].

    x(s, y) = c(s) + y d(s), d = cos(bank) (cos(skew) n_L + sin(skew) t) + sin(bank) z: positive bank
    raises the left (inner) edge, i.e. off-camber for this left turn. A non-zero ``skew`` [rad] tilts the
    cross-section lines in plan view, so the direction of x_s changes with y (heading_rate_y != 0) and the
    parameterisation is non-orthogonal (theta_p != 0).
    """

    def __init__(self, radius: float, bank: float, skew: float = 0.0):
        self.R = float(radius)
        self.bank = float(bank)
        self.skew = float(skew)

    def partials(self, s, y) -> SurfacePartials:
        s, y = np.broadcast_arrays(np.asarray(s, float), np.asarray(y, float))
        R, cb, sb = self.R, np.cos(self.bank), np.sin(self.bank)
        cg, sg = np.cos(self.skew), np.sin(self.skew)
        psi = s / R
        c, sn = np.cos(psi), np.sin(psi)
        z = np.zeros_like(s)
        one = np.ones_like(s)
        t = np.stack([c, sn, z], -1)  # plan tangent; t' = n_L / R
        nl = np.stack([-sn, c, z], -1)  # plan left normal; n_L' = -t / R
        up = np.stack([z, z, one], -1)
        centre = np.stack([R * sn, R - R * c, z], -1)
        yy = y[..., None]
        d = cb * (cg * nl + sg * t) + sb * up
        dp = cb * (-cg * t + sg * nl) / R  # d'(s)
        dpp = cb * (-cg * nl - sg * t) / R**2  # d''(s)
        x = centre + yy * d
        xs = t + yy * dp
        xss = nl / R + yy * dpp
        return SurfacePartials(x=x, xs=xs, xy=d, xss=xss, xsy=dp, xyy=np.zeros_like(x))


class CrestSurface(Surface):
    """Vertical circular crest of radius R with the apex at s = 0: x = (R sin(s/R), y, R cos(s/R) - R)."""

    def __init__(self, radius: float):
        self.R = float(radius)

    def partials(self, s, y) -> SurfacePartials:
        s, y = np.broadcast_arrays(np.asarray(s, float), np.asarray(y, float))
        R = self.R
        c, sn = np.cos(s / R), np.sin(s / R)
        z = np.zeros_like(s)
        one = np.ones_like(s)
        x = np.stack([R * sn, y, R * c - R], -1)
        xs = np.stack([c, z, -sn], -1)
        xy = np.stack([z, one, z], -1)
        xss = np.stack([-sn / R, z, -c / R], -1)
        zero = np.zeros_like(x)
        return SurfacePartials(x=x, xs=xs, xy=xy, xss=xss, xsy=zero, xyy=zero.copy())
