"""Patch sampling and the rebuilt PatchSurface: exact at nodes, stated error between nodes, self-consistent.

Bounds between nodes are those stated in the docstring of nonplanar_safety.road.patch (measured maxima
with a margin of 2-10x, so a regression of the interpolation order or a wrong coefficient fails).
"""

from pathlib import Path

import numpy as np
import pytest

from nonplanar_safety.road import (
    BUILTIN_ROADS,
    DEFAULT_PATCH_DS,
    DEFAULT_PATCH_DY,
    PatchSamples,
    PatchSurface,
    RoadError,
    load_road,
    sample_patch,
)

EXAMPLE = Path(__file__).resolve().parents[2] / 'ros2_ws/src/nonplanar_safety/config/roads/mountain_s_curve.yaml'
FIELDS = ('x', 'xs', 'xy', 'xss', 'xsy', 'xyy')
ROADS = [*sorted(BUILTIN_ROADS), 'example']

# (position, xs, xy, xss, xsy, xyy) bounds from the patch module docstring
SMOOTH = (1e-9, 1e-10, 1e-6, 1e-7, 1e-6, 1e-8)
NEAR_BREAK = (5e-4, 1e-3, 2e-4, 1.5e-2, 5e-4, 1e-6)
NEAR_CURVATURE_STEP = (5e-2, 0.15, 1e-2, 0.5, 3e-2, 1e-6)


def _road(name):
    return load_road(EXAMPLE if name == 'example' else name)


def _full_patch(road):
    return sample_patch(road, road.s_min, road.s_max - road.s_min, DEFAULT_PATCH_DS, road.half_width, DEFAULT_PATCH_DY)


@pytest.mark.parametrize('name', ROADS)
def test_exact_at_nodes(name):
    road = _road(name)
    smp = _full_patch(road)
    surf = PatchSurface(smp)
    S, Y = np.meshgrid(smp.s, smp.y, indexing='ij')
    q = surf.partials(S, Y)
    # x, xs, xss, xy, xsy are interpolation data: reproduced to rounding (1e-12 on O(100) m values);
    # xyy is reproduced because these roads are cubic in y between nodes (rounding of the cubic basis ~1e-11)
    for f in FIELDS:
        tol = 1e-10 if f == 'xyy' else 1e-12
        err = np.abs(getattr(q, f) - getattr(smp, f)).max()
        assert err < tol, f'{name}: {f} at nodes off by {err:.2e}'


@pytest.mark.parametrize('name', ROADS)
def test_error_between_nodes_within_stated_bounds(name):
    road = _road(name)
    smp = _full_patch(road)
    surf = PatchSurface(smp)
    sm = 0.5 * (smp.s[1:] + smp.s[:-1])
    ym = 0.5 * (smp.y[1:] + smp.y[:-1])
    S, Y = np.meshgrid(sm, ym, indexing='ij')
    a, b = surf.partials(S, Y), road.partials(S, Y)
    dist = np.min(np.abs(S[..., None] - road.breakpoints), axis=-1)
    near = dist < 2 * DEFAULT_PATCH_DS + 1e-9
    k = road.curvature(road.breakpoints)
    k_left = road.curvature(road.breakpoints - 1e-9)
    has_step = np.any(np.abs(k - k_left) > 1e-6)
    for f, lim_s, lim_n, lim_k in zip(FIELDS, SMOOTH, NEAR_BREAK, NEAR_CURVATURE_STEP, strict=True):
        e = np.linalg.norm(getattr(a, f) - getattr(b, f), axis=-1)
        assert e[~near].max() < lim_s, f'{name}: {f} error {e[~near].max():.2e} in smooth cells'
        if near.any():
            lim = lim_k if has_step else lim_n
            assert e[near].max() < lim, f'{name}: {f} error {e[near].max():.2e} near breakpoints'


def test_partials_consistent_with_own_position():
    """The PatchSurface partials are derivatives of its own interpolant (central differences, h = 1e-4:
    truncation ~h^2 |F'''| <= 1e-8 x 1e2 and rounding ~1e-16 x 200 / h; tolerance 1e-5)."""
    road = load_road(EXAMPLE)
    surf = PatchSurface(sample_patch(road, 20.0, 60.0, 1.0, 5.0, 0.5))
    rng = np.random.default_rng(5)
    s, y = rng.uniform(21, 79, 200), rng.uniform(-4.5, 4.5, 200)
    h = 1e-4
    p = surf.partials(s, y)
    sp, sm, yp, ym = surf.partials(s + h, y), surf.partials(s - h, y), surf.partials(s, y + h), surf.partials(s, y - h)
    pairs = {
        'xs': ((sp.x - sm.x) / (2 * h), p.xs),
        'xy': ((yp.x - ym.x) / (2 * h), p.xy),
        'xss': ((sp.xs - sm.xs) / (2 * h), p.xss),
        'xsy': ((yp.xs - ym.xs) / (2 * h), p.xsy),
        'xsy2': ((sp.xy - sm.xy) / (2 * h), p.xsy),
        'xyy': ((yp.xy - ym.xy) / (2 * h), p.xyy),
    }
    for f, (fd, an) in pairs.items():
        assert np.abs(fd - an).max() < 1e-5, f


def test_sample_grid_and_road_end():
    road = load_road('straight', {'length': 50})
    smp = sample_patch(road, 10.0, 100.0, 1.0, 3.0, 0.5)
    np.testing.assert_allclose(smp.s, np.arange(10.0, 50.0 + 1e-9, 1.0))  # shortened at the road end
    np.testing.assert_allclose(smp.y, np.arange(-3.0, 3.0 + 1e-9, 0.5))
    assert smp.x.shape == (41, 13, 3) and smp.x.dtype == np.float64
    surf = PatchSurface(smp)
    assert surf.s_min == 10.0 and surf.s_max == 50.0 and surf.half_width == 3.0
    with pytest.raises(RoadError, match='outside the patch'):
        surf.partials(9.0, 0.0)
    with pytest.raises(RoadError, match='outside the patch'):
        surf.partials(20.0, 3.5)
    with pytest.raises(RoadError, match='fewer than 2 stations'):
        sample_patch(road, 49.5, 10.0, 1.0, 3.0, 0.5)
    with pytest.raises(RoadError, match='s_start'):
        sample_patch(road, -1.0, 10.0)
    with pytest.raises(RoadError, match='ds'):
        sample_patch(road, 0.0, 10.0, ds=0.0)


def test_patch_samples_validation():
    road = load_road('straight')
    smp = sample_patch(road, 0.0, 5.0, 1.0, 1.0, 0.5)
    good = {f: getattr(smp, f) for f in ('s', 'y', *FIELDS)}
    with pytest.raises(RoadError, match=r'PatchSamples\.xss: expected shape'):
        PatchSamples(**{**good, 'xss': good['xss'][:-1]})
    bad = good['x'].copy()
    bad[1, 1, 2] = np.nan
    with pytest.raises(RoadError, match=r'PatchSamples\.x: contains NaN'):
        PatchSamples(**{**good, 'x': bad})
    with pytest.raises(RoadError, match=r'PatchSamples\.s: must be finite and strictly increasing'):
        PatchSamples(**{**good, 's': good['s'][::-1]})


def test_patch_of_a_patch_localizes():
    """A PatchSurface works with the localizer (the planner's view of the road)."""
    from nonplanar_safety.road import Localizer

    road = load_road('uturn')
    surf = PatchSurface(sample_patch(road, 50.0, 60.0))
    g = road.geometry(80.0, 0.7)
    pose = Localizer(surf).update(g.p.x + 0.5 * g.normal, g.body_frame(0.1))
    # the patch reproduces the road to <1e-9 m away from breakpoints, so the pose matches to 1e-6
    assert abs(pose.s - 80.0) < 1e-6 and abs(pose.y - 0.7) < 1e-6 and abs(pose.theta_s - 0.1) < 1e-6


def test_localizer_on_patch_off_the_patch_is_off_road():
    """Beyond a bounded PatchSurface the localizer reports OffRoadError (not a domain RoadError)."""
    from nonplanar_safety.road import Localizer, OffRoadError

    road = load_road('straight')
    surf = PatchSurface(sample_patch(road, 20.0, 30.0, half_width=4.0))
    loc = Localizer(surf)
    loc.update(np.array([30.0, 0.0, 0.5]), np.eye(3))
    for p in ([55.0, 0.0, 0.5], [10.0, 0.0, 0.5], [30.0, 4.5, 0.5]):
        with pytest.raises(OffRoadError):
            loc.update(np.array(p), np.eye(3))
