"""Central finite differences of a road's analytic partials: the check the road tests share.

Step ``H`` = 1e-4 m. The central-difference truncation error is h^2/6 |x'''| <= 1e-8 * 6 = 6e-8 for the test roads
(third derivatives below ~6 1/m^2 including the y-lever on banked curves) and the rounding error is
~1e-16 * |x| / h <= 1e-16 * 200 / 1e-4 = 2e-10, so ``TOL`` = 1e-6 is a factor >10 above the expected error while
any wrong sign or missing term (>= 1e-3 on these roads) fails. Samples closer than 2 h to a breakpoint (where x_ss
is one-sided) are skipped.
"""

from __future__ import annotations

import numpy as np

from nonplanar_safety.road import Road

H = 1e-4
TOL = 1e-6


def fd_samples(road: Road, n: int = 400, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """``n`` seeded random (s, y) on the road, minus those within 2 H of a breakpoint in s or y."""
    rng = np.random.default_rng(seed)
    s = rng.uniform(road.s_min, road.s_max, n)
    y = rng.uniform(-road.half_width, road.half_width, n)
    ok = np.min(np.abs(s[:, None] - road.breakpoints[None, :]), axis=1) > 2 * H
    if road.lateral_breakpoints.size:
        ok &= np.min(np.abs(y[:, None] - road.lateral_breakpoints[None, :]), axis=1) > 2 * H
    return s[ok], y[ok]


def assert_partials_match_fd(road: Road, s: np.ndarray, y: np.ndarray) -> None:
    """Every analytic partial of ``road`` at (s, y) equals the central difference of the one below it to TOL."""
    p = road.partials(s, y)
    sp, sm = road.partials(s + H, y), road.partials(s - H, y)
    yp, ym = road.partials(s, y + H), road.partials(s, y - H)
    checks = {
        'xs': ((sp.x - sm.x) / (2 * H), p.xs),
        'xy': ((yp.x - ym.x) / (2 * H), p.xy),
        'xss': ((sp.xs - sm.xs) / (2 * H), p.xss),
        'xsy (d/dy xs)': ((yp.xs - ym.xs) / (2 * H), p.xsy),
        'xsy (d/ds xy)': ((sp.xy - sm.xy) / (2 * H), p.xsy),
        'xyy': ((yp.xy - ym.xy) / (2 * H), p.xyy),
    }
    for name, (fd, an) in checks.items():
        err = np.abs(fd - an).max()
        assert err < TOL, f'{road.name}: {name} differs from central differences by {err:.3e}'
