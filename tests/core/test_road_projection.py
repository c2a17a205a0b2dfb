"""The planar road model of a sampled surface (HorizontalProjection) against Road.planar()."""

from __future__ import annotations

import numpy as np

from nonplanar_safety.road import PatchSurface, load_road, sample_patch
from nonplanar_safety.road.surface import HorizontalProjection


def test_projection_equals_the_roads_own_planar_model_on_the_reference_line():
    road = load_road('uturn')
    s = np.linspace(road.s_min, road.s_max, 301)
    y = np.zeros_like(s)
    a = HorizontalProjection(road).geometry(s, y)
    b = road.planar().geometry(s, y)
    # Exact up to rounding: the same plan view on flat ground.
    for name in ('x', 'xs', 'xss'):
        np.testing.assert_allclose(getattr(a.p, name), getattr(b.p, name), atol=1e-9, err_msg=name)
    np.testing.assert_allclose(a.normal, np.tile([0.0, 0.0, 1.0], (s.size, 1)), atol=1e-12)
    np.testing.assert_allclose(a.second_form, 0.0, atol=1e-12)
    np.testing.assert_allclose(a.heading_rate_s, road.curvature(s), atol=1e-9)


def test_projection_of_a_patch_is_flat_and_keeps_the_plan_view_curvature():
    road = load_road('uturn', {'spiral_length': 10})  # clothoids: the patch interpolates to 1e-3
    patch = PatchSurface(sample_patch(road, 0.0, 170.0))
    planar = patch.planar()
    s = np.linspace(1.0, 169.0, 200)
    g = planar.geometry(s, np.zeros_like(s))
    np.testing.assert_allclose(g.p.x[:, 2], 0.0)
    np.testing.assert_allclose(g.normal[:, 2], 1.0, atol=1e-12)
    # Curvature from the carried derivatives: within the patch interpolation error near clothoid ends.
    np.testing.assert_allclose(g.heading_rate_s, road.curvature(s), atol=2e-3)
    assert planar.s_min == patch.s_min and planar.s_max == patch.s_max
