"""The simulator's scalar geometry path agrees with surface.geometry (the one reference implementation)."""

from __future__ import annotations

import numpy as np
import pytest
from simtest_surfaces import BankedTurnSurface, CrestSurface

from nonplanar_safety.road.surface import PlaneSurface, geometry
from nonplanar_sim_bridge.model import point_geometry, rotation_to_quaternion, surface_partials, taylor_geometry

SURFACES = [
    PlaneSurface(u=(1.0, 0.2, 0.1), w=(0.3, 1.0, 0.2)),  # skewed, inclined
    BankedTurnSurface(30.0, 0.25),
    BankedTurnSurface(30.0, 0.25, skew=0.3),
    CrestSurface(60.0),
]


@pytest.mark.parametrize('surf', SURFACES, ids=['plane', 'banked_turn', 'skewed_banked_turn', 'crest'])
def test_point_geometry_matches_surface_geometry(surf):
    # Same formulas in plain floats: agreement to rounding (1e-12).
    for s, y in [(3.0, 0.4), (-7.0, -1.1)]:
        ref = geometry(surf.partials(np.array(s), np.array(y)))
        g = point_geometry(surf, s, y)
        np.testing.assert_allclose(g.normal, ref.normal, atol=1e-12)
        np.testing.assert_allclose(g.es, ref.es, atol=1e-12)
        np.testing.assert_allclose(g.ep, ref.ep, atol=1e-12)
        np.testing.assert_allclose([[g.E, g.F], [g.F, g.G]], ref.first_form, atol=1e-12)
        np.testing.assert_allclose([[g.L, g.M], [g.M, g.N]], ref.second_form, atol=1e-12)
        np.testing.assert_allclose([[g.qa, 0.0], [g.qb, g.qc]], ref.Q, atol=1e-12)
        assert g.heading_rate_s == pytest.approx(float(ref.heading_rate_s), abs=1e-12)
        assert g.heading_rate_y == pytest.approx(float(ref.heading_rate_y), abs=1e-12)


@pytest.mark.parametrize('surf', SURFACES, ids=['plane', 'banked_turn', 'skewed_banked_turn', 'crest'])
def test_test_surfaces_partials_match_finite_differences(surf):
    # The analytic test surfaces are checked once against central differences (h = 1e-5: error ~1e-9).
    s, y, h = np.array(2.0), np.array(0.3), 1e-5
    p = surf.partials(s, y)
    ps, ms = surf.partials(s + h, y), surf.partials(s - h, y)
    py, my = surf.partials(s, y + h), surf.partials(s, y - h)
    np.testing.assert_allclose(p.xs, (ps.x - ms.x) / (2 * h), atol=1e-8)
    np.testing.assert_allclose(p.xy, (py.x - my.x) / (2 * h), atol=1e-8)
    np.testing.assert_allclose(p.xss, (ps.xs - ms.xs) / (2 * h), atol=1e-8)
    np.testing.assert_allclose(p.xsy, (py.xs - my.xs) / (2 * h), atol=1e-8)
    np.testing.assert_allclose(p.xyy, (py.xy - my.xy) / (2 * h), atol=1e-8)


def test_simulator_constraint_matches_rotation_map_and_rates():
    from nonplanar_safety.vehicle import VehicleParams
    from nonplanar_sim_bridge.model import Simulator

    surf = BankedTurnSurface(30.0, 0.25)
    veh = VehicleParams()
    sim = Simulator(surf, veh)
    s, y, th = 5.0, 0.7, 0.3
    ref = geometry(surf.partials(np.array(s), np.array(y)))
    J, M, Ainv = sim._constraint(point_geometry(surf, s, y), th)
    np.testing.assert_allclose(np.reshape(J, (2, 2)), ref.J(th), atol=1e-12)
    np.testing.assert_allclose(np.reshape(M, (2, 2)), ref.rotation_map(th, veh.com_height), atol=1e-12)
    A = np.array([[Ainv[0], Ainv[1]], [Ainv[1], Ainv[2]]])
    np.testing.assert_allclose(A, np.linalg.inv(ref.metric(veh.com_height)), atol=1e-12)


def test_taylor_patch_error_is_second_order():
    # Between road evaluations the step uses a 2nd-order Taylor patch: exact on a plane,
    # error O(d^2 / R^2) on the banked turn; at d = 0.25 m, R = 30 m the normal error is < 1e-4.
    plane = SURFACES[0]
    parts = surface_partials(plane, 1.0, 0.2)
    g = taylor_geometry(parts, 0.25, -0.2)
    ref = point_geometry(plane, 1.25, 0.0)
    np.testing.assert_allclose(g.x, ref.x, atol=1e-12)
    np.testing.assert_allclose(g.normal, ref.normal, atol=1e-12)
    surf = SURFACES[2]
    parts = surface_partials(surf, 2.0, 0.5)
    errs = []
    for d in (0.25, 0.125):
        g = taylor_geometry(parts, d, d)
        ref = point_geometry(surf, 2.0 + d, 0.5 + d)
        errs.append(np.abs(np.subtract(g.normal, ref.normal)).max())
        # heading rates use the held second partials: first order, |err| <= 2 d |x_sss| ~ 2 d / R^2
        assert abs(g.heading_rate_s - ref.heading_rate_s) < 2.0 * d / 30.0**2
    assert errs[0] < 1e-4
    assert errs[1] < errs[0] / 3.0  # halving d cuts the error by ~4 (second order)


def test_quaternion_of_rotation():
    from scipy.spatial.transform import Rotation

    for rv in ([0.1, -0.2, 0.3], [3.0, 0.1, 0.0], [0.0, 3.1, 0.2], [0.1, 0.0, -3.1]):
        R = Rotation.from_rotvec(rv)
        q = rotation_to_quaternion(R.as_matrix())
        qr = R.as_quat()
        assert min(np.abs(q - qr).max(), np.abs(q + qr).max()) < 1e-12
