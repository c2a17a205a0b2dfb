"""Planning stages from the vehicle state and the lane geometry.

Stages are spaced in the reference-line coordinate s, spacing ``horizon / (N - 1)``.
Stage 0 is at the vehicle's s0. With ``world_grid=True`` (default) stages 1..N-1 lie on
the fixed road grid s = j * spacing (the first between 0.5 and 1.5 spacings ahead of
the vehicle), so that a road feature (e.g. the start of a turn) is sampled at the same
s in every cycle: the receding-horizon command is then time consistent (without it
the feature falls at a different fraction of the first spacing each cycle and the
stage-0 command shows a sawtooth of relative amplitude ~ spacing / distance to the
feature, measured ~1e-2 g on the U-turn approach). With ``world_grid=False`` the stages
are s0 + k * spacing. When the road ends inside the horizon the N stages are spread
uniformly from s0 to the road's end. The intended motion is lane following:

* ``follow='lane'``: y_k = lane centre (``road.lane_center_y``; 0 for surfaces without it);
  ``follow='offset'``: y_k = y0, the current lateral offset, kept constant.
* beta = 0 and kappa_beta = 0 (no sideslip is planned).
* theta_s: with ``heading_relaxation = 0`` (default) theta_s = 0 at every stage and
  kappa_s = d theta_s / dl = 0: the body follows x_s and its yaw rate about e_n comes from
  the road (w3 = heading_rate_s s_dot + heading_rate_y y_dot, = v * curvature on a flat
  turn). With ``heading_relaxation = L > 0`` the current heading error decays as
  theta_s(l) = theta_s0 exp(-l / L) and kappa_s = -theta_s0 / L exp(-l / L).

The distance l travelled by the centre of mass (the reference point of v, dl/dt = v)
differs from s: on a curved or offset path ds/dl = s_dot / v, which
:func:`nonplanar_safety.limits.stage_coefficients` returns as ``rates[:, 0]``;
:func:`path_length` integrates it (trapezoid rule in s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .road.surface import Surface

__all__ = [
    'FOLLOW_MODES',
    'MAX_STAGES',
    'REALTIME_MAX_STAGES',
    'MAX_HORIZON',
    'StageError',
    'StageConfig',
    'Stages',
    'build_stages',
    'path_length',
]

#: Lateral placement of the stages.
FOLLOW_MODES = ('lane', 'offset')
#: Largest number of stages of a stage layout: an offline profile (``nonplanar-envelope``) at 5000 stages solves in
#: about 0.6 s and keeps the problem at some 55 000 rows.
MAX_STAGES = 5000
#: Largest number of stages of a real-time planner (safety_node): the solve grows about 25 us per stage (25 ms at
#: N = 1000, see ``planner.min_time_limit``), so more stages leave no useful planning rate.
REALTIME_MAX_STAGES = 1000
#: Longest horizon [m]: the stopping distance from the planner's top speed at 0.6 g is about 1.9 km.
MAX_HORIZON = 2000.0
#: Longest heading-relaxation distance [m] (beyond the horizon it is the same as a constant heading error).
MAX_HEADING_RELAXATION = 10_000.0


class StageError(ValueError):
    """Invalid stage configuration or vehicle state; the message names the field."""


@dataclass(frozen=True)
class StageConfig:
    """Stage layout.

    Attributes:
        horizon: reference-line distance from stage 0 to stage N-1 [m] (0 < horizon <= MAX_HORIZON);
            shortened to the end of the road when the road ends earlier.
        n_stages: number of stages N (2 <= N <= MAX_STAGES).
        follow: 'lane' (lane centre) or 'offset' (keep the current lateral offset).
        heading_relaxation: decay distance of the current heading error [m]; 0 = plan
            theta_s = 0 at every stage.
        world_grid: place stages 1..N-1 on the fixed grid s = j * spacing (see module docstring).
    """

    horizon: float = 120.0
    n_stages: int = 100
    follow: str = 'lane'
    heading_relaxation: float = 0.0
    world_grid: bool = True

    def __post_init__(self):
        if isinstance(self.n_stages, bool) or not isinstance(self.n_stages, (int, np.integer)):
            raise StageError(f'n_stages must be an integer, got {self.n_stages!r}')
        if not 2 <= self.n_stages <= MAX_STAGES:
            raise StageError(f'n_stages must be in [2, {MAX_STAGES}], got {self.n_stages}')
        object.__setattr__(self, 'n_stages', int(self.n_stages))
        h = self.horizon
        if isinstance(h, bool) or not isinstance(h, (int, float)) or not math.isfinite(h) or not 0.0 < h <= MAX_HORIZON:
            raise StageError(f'horizon must be a finite number in (0, {MAX_HORIZON:g}] [m], got {h!r}')
        if self.follow not in FOLLOW_MODES:
            raise StageError(f'follow must be one of {FOLLOW_MODES}, got {self.follow!r}')
        if not isinstance(self.world_grid, bool):
            raise StageError(f'world_grid must be a bool, got {self.world_grid!r}')
        hr = self.heading_relaxation
        if (
            isinstance(hr, bool)
            or not isinstance(hr, (int, float))
            or not math.isfinite(hr)
            or not 0.0 <= hr <= MAX_HEADING_RELAXATION
        ):
            raise StageError(
                f'heading_relaxation must be a finite number in [0, {MAX_HEADING_RELAXATION:g}] [m], got {hr!r}'
            )


@dataclass(frozen=True)
class Stages:
    """Stage parameters, each shape (N,): s, y [m]; theta_s, beta [rad]; kappa_s, kappa_beta [rad/m]."""

    s: np.ndarray
    y: np.ndarray
    theta_s: np.ndarray
    beta: np.ndarray
    kappa_s: np.ndarray
    kappa_beta: np.ndarray

    @property
    def n_stages(self) -> int:
        return self.s.shape[0]


def _finite(name: str, value) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError) as exc:
        raise StageError(f'{name} must be a number, got {value!r}') from exc
    if not math.isfinite(value):
        raise StageError(f'{name} must be finite, got {value!r}')
    return value


def build_stages(road: Surface, s0: float, y0: float, theta_s0: float, config: StageConfig) -> Stages:
    """Stages from the vehicle state (s0, y0 [m], theta_s0 [rad]) along the lane.

    Raises:
        StageError: non-finite state, or s0 outside [road.s_min, road.s_max).
    """
    s0 = _finite('s0', s0)
    y0 = _finite('y0', y0)
    theta_s0 = _finite('theta_s', theta_s0)
    s_min, s_max = float(road.s_min), float(road.s_max)
    if not s_min <= s0 < s_max:
        raise StageError(f's0 = {s0} is outside the road [{s_min}, {s_max})')
    n = config.n_stages
    spacing = config.horizon / (n - 1)
    if config.world_grid:
        # Stages 1..N-1 on the fixed grid s = j * spacing, the first one between 0.5 and 1.5 spacings ahead.
        first = math.ceil((s0 + 0.5 * spacing) / spacing) * spacing
        s = np.concatenate([[s0], first + spacing * np.arange(n - 1)])
    else:
        s = s0 + spacing * np.arange(n)
    if s[-1] > s_max:
        # The road ends inside the horizon: spread the stages uniformly up to its end.
        s = s0 + np.linspace(0.0, s_max - s0, n)
    if config.follow == 'lane':
        lane_center = getattr(road, 'lane_center_y', None)
        y = np.asarray(lane_center(s), float) * np.ones(n) if lane_center is not None else np.zeros(n)
    else:
        y = np.full(n, y0)
    zero = np.zeros(n)
    if config.heading_relaxation > 0.0:
        # Approximate l by s here (the heading decay is a smooth intention, not a constraint).
        decay = np.exp(-(s - s0) / config.heading_relaxation)
        theta_s = theta_s0 * decay
        kappa_s = -theta_s0 / config.heading_relaxation * decay
    else:
        theta_s, kappa_s = zero.copy(), zero.copy()
    return Stages(s=s, y=y, theta_s=theta_s, beta=zero.copy(), kappa_s=kappa_s, kappa_beta=zero.copy())


def path_length(s: np.ndarray, s_rate: np.ndarray) -> np.ndarray:
    """Distance l (N,) [m] travelled by the centre of mass from stage 0, with l[0] = 0.

    ``s_rate`` (N,) is ds/dl = s_dot / v at each stage (``StageCoefficients.rates[:, 0]``);
    dl = ds / s_rate is integrated with the trapezoid rule.
    """
    dl_ds = 1.0 / np.asarray(s_rate, float)
    ds = np.diff(np.asarray(s, float))
    return np.concatenate([[0.0], np.cumsum(0.5 * (dl_ds[1:] + dl_ds[:-1]) * ds)])
