"""The clamped cubic smoothing spline (road/smoothing_spline.py) against an independent formulation and a closed
form.

Independent formulation: the objective written with scipy's CubicSpline itself (the clamped spline through the
knot values, its bending integrated by Gauss-Legendre quadrature on each piece) and minimised as a dense linear
least-squares problem over the interior knot values, the spline being linear in them. Closed form: a smoothing
spline scales a wave of spatial frequency omega by 1 / (1 + (length omega)^4).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from nonplanar_safety.road.smoothing_spline import clamped_smoothing

T0, T1 = np.array([1.0, 0.2]), np.array([0.9, -0.3])


def _knots_and_data(seed: int = 0, n: int = 40) -> tuple[np.ndarray, np.ndarray]:
    """Irregular knots 0.5-5 m apart (a kinked plan view's) and noisy 2-D data along them."""
    rng = np.random.default_rng(seed)
    s = np.concatenate([[0.0], np.cumsum(rng.uniform(0.5, 5.0, n))])
    return s, np.stack([s, np.sin(s / 6.0) + 0.2 * rng.normal(size=s.size)], axis=1)


def _weights(s: np.ndarray) -> np.ndarray:
    h = np.diff(s)
    return np.concatenate([[0.5 * h[0]], 0.5 * (h[:-1] + h[1:]), [0.5 * h[-1]]])


def _dense_optimum(s: np.ndarray, data: np.ndarray, length: float) -> np.ndarray:
    """The same minimum found independently: the second derivative of the clamped spline at 8 Gauss points per
    piece is affine in the interior knot values (columns: CubicSpline of each unit vector), so the objective is a
    linear least-squares problem."""
    nodes, gw = np.polynomial.legendre.leggauss(8)
    lo, hi = s[:-1], s[1:]
    x = (0.5 * (hi + lo))[:, None] + (0.5 * (hi - lo))[:, None] * nodes
    qw = (0.5 * (hi - lo))[:, None] * gw  # quadrature weights: integral of f = sum qw f(x)
    x, qw = x.ravel(), qw.ravel()
    n = len(s)
    w = _weights(s)
    out = data.copy()
    for d in range(data.shape[1]):
        fixed = np.zeros(n)
        fixed[[0, -1]] = data[[0, -1], d]
        offset = CubicSpline(s, fixed, bc_type=((1, T0[d]), (1, T1[d])))(x, 2)
        cols = [
            CubicSpline(s, np.eye(n)[i], bc_type=((1, 0.0), (1, 0.0)))(x, 2) for i in range(1, n - 1)
        ]  # fmt: skip
        bend = np.sqrt(length**4 * qw)[:, None] * np.stack(cols, axis=1)
        a = np.vstack([np.diag(np.sqrt(w[1:-1])), bend])
        b = np.concatenate([np.sqrt(w[1:-1]) * data[1:-1, d], -np.sqrt(length**4 * qw) * offset])
        out[1:-1, d] = np.linalg.lstsq(a, b, rcond=None)[0]
    return out


@pytest.mark.parametrize('length', [0.5, 2.0, 8.0])
def test_the_knot_values_are_the_independent_formulations_minimum(length):
    s, data = _knots_and_data()
    got = clamped_smoothing(s, data, T0, T1, length)
    # 1e-9 m: two exact solutions of the same quadratic problem (the quadrature is exact on a piecewise linear
    # r''^2), apart by the rounding of a sparse LU and a dense QR of systems conditioned ~1e4
    np.testing.assert_allclose(got, _dense_optimum(s, data, length), rtol=0.0, atol=1e-9)


def test_the_ends_and_their_slopes_are_kept():
    s, data = _knots_and_data(1)
    got = clamped_smoothing(s, data, T0, T1, 2.0)
    np.testing.assert_array_equal(got[[0, -1]], data[[0, -1]])
    spline = CubicSpline(s, got, bc_type=((1, T0), (1, T1)))
    np.testing.assert_allclose(spline(s[[0, -1]], 1), [T0, T1], atol=1e-12)  # the clamped spline's own end slopes
    assert np.max(np.abs(got[1:-1] - data[1:-1])) > 0.01  # the interior moved: the noise is smoothed


def test_a_wave_is_scaled_by_the_closed_form():
    # a sine of wavelength 2 pi length on dense knots (0.05 m): scaled by 1 / (1 + (length omega)^4) = 1/2, far
    # from the clamped ends (their influence decays within a few lengths); 1 %: the knots' discretisation of the
    # integrals (h^2 omega^2 ~ 6e-5) and the end effect 40 lengths away
    length = 1.0
    s = np.linspace(0.0, 80.0, 1601)
    data = np.stack([s, np.sin(s / length)], axis=1)
    got = clamped_smoothing(s, data, np.array([1.0, 1.0 / length]), np.array([1.0, np.cos(80.0) / length]), length)
    mid = (s > 20.0) & (s < 60.0)
    amplitude = np.max(np.abs(got[mid, 1]))
    assert amplitude == pytest.approx(0.5, rel=0.01)
    np.testing.assert_allclose(got[mid, 0], s[mid], atol=1e-9)  # a straight line is not moved (no bending)


def test_length_zero_and_two_knots_return_the_data():
    s, data = _knots_and_data(2, n=5)
    np.testing.assert_array_equal(clamped_smoothing(s, data, T0, T1, 0.0), data)
    np.testing.assert_array_equal(clamped_smoothing(s[:2], data[:2], T0, T1, 3.0), data[:2])
