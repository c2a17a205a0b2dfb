"""A clamped cubic smoothing spline: knot values that trade closeness to data for bending.

:func:`clamped_smoothing` returns the knot values ``P`` (n + 1, d) of the cubic spline through knots ``s`` that
minimises

    sum_i w_i |P_i - D_i|^2 + lam * integral |r''(s)|^2 ds,     lam = length^4,

over the interior knots, with the end values held at the data (``P_0 = D_0``, ``P_n = D_n``) and the end
slopes clamped to ``t0`` / ``t1``: the curve interpolating ``P`` with those end slopes
(``scipy.interpolate.CubicSpline(s, P, bc_type=((1, t0), (1, t1)))``) is the smoothing spline. The weights are
each knot's share of the parameter, ``w_i = (s_{i+1} - s_{i-1}) / 2``, so that the data term approximates
``integral |r - D|^2 ds`` and ``length`` [units of s] is the scale of the smoothing independently of the knot
spacing: a wave of wavelength ``2 pi length`` is halved, a shorter one flattened, a longer one kept (a component
of spatial frequency ``omega`` is scaled by ``1 / (1 + (length omega)^4)``).

scipy's own smoothing spline (``make_smoothing_spline``) has natural end conditions (``r'' = 0``, free slope);
here a piece of a line must keep its end points and headings to join the pieces before and after it, so the
problem is solved as its sparse KKT system (Reinsch's formulation with the clamped spline's equations):

* the second derivatives ``M`` at the knots of the clamped spline through ``P`` solve ``T M = Q P + b``
  (``T`` tridiagonal, ``T_00 = 2 h_0``, ``T_ii = 2 (h_{i-1} + h_i)``, ``T_{i,i+1} = h_i``; ``Q P`` six times the
  slope differences, ``b`` the end slopes' part);
* ``r''`` is linear between knots, so ``integral |r''|^2 = M^T H M`` with ``H_ii = (h_{i-1} + h_i) / 3``,
  ``H_{i,i+1} = h_i / 6``;
* stationarity with ``mu = T^-1 H M``: ``W (P - D) + lam Q^T mu = 0`` over the interior knots.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu


def clamped_smoothing(s: np.ndarray, data: np.ndarray, t0: np.ndarray, t1: np.ndarray, length: float) -> np.ndarray:
    """Knot values (n + 1, d) of the clamped cubic smoothing spline (module docstring).

    Args:
        s: (n + 1,) increasing knots.
        data: (n + 1, d) data at the knots; the first and last rows are kept.
        t0, t1: (d,) the slopes dr/ds at ``s[0]`` and ``s[-1]``.
        length: smoothing length [units of s], > 0; 0 returns ``data`` unchanged.
    """
    data = np.asarray(data, dtype=float)
    n = len(s) - 1
    if length <= 0.0 or n < 2:
        return data.copy()
    h = np.diff(np.asarray(s, dtype=float))
    inv = 6.0 / h
    # T M = Q P + b over rows 0..n
    t_diag = np.zeros(n + 1)
    t_diag[:-1] += 2.0 * h
    t_diag[1:] += 2.0 * h
    t_mat = sp.diags([h, t_diag, h], [-1, 0, 1], format='csc')
    q_diag = np.zeros(n + 1)
    q_diag[:-1] -= inv
    q_diag[1:] -= inv
    q_mat = sp.diags([inv, q_diag, inv], [-1, 0, 1], format='csc')
    b = np.zeros((n + 1, data.shape[1]))
    b[0] = -6.0 * np.asarray(t0, dtype=float)
    b[-1] = 6.0 * np.asarray(t1, dtype=float)
    h_diag = np.zeros(n + 1)
    h_diag[:-1] += h / 3.0
    h_diag[1:] += h / 3.0
    h_mat = sp.diags([h / 6.0, h_diag, h / 6.0], [-1, 0, 1], format='csc')
    w = np.zeros(n + 1)
    w[:-1] += 0.5 * h
    w[1:] += 0.5 * h
    lam = float(length) ** 4
    inner, ends = np.arange(1, n), np.array([0, n])
    q_in, q_end = q_mat[:, inner], q_mat[:, ends]
    m = n - 1  # unknowns: P (interior, m), M (n + 1), mu (n + 1)
    kkt = sp.bmat(
        [
            [sp.diags(w[inner]), None, lam * q_in.T],
            [-q_in, t_mat, None],
            [None, h_mat, -t_mat],
        ],
        format='csc',
    )
    rhs = np.concatenate([w[inner, None] * data[inner], q_end @ data[ends] + b, np.zeros_like(b)])
    x = splu(kkt).solve(rhs)
    out = data.copy()
    out[inner] = x[:m]
    return out
