"""Loss-of-control detection: lane departure, sideslip, spin, wheel lift.

Each kind is reported once, at the first step its condition holds (for wheel lift:
after the load has stayed below the threshold for ``lift_time``). Scalar code: it
runs every simulator step.

Spin by yaw rate: the car has spun when its yaw rate ``w3`` lies more than ``yaw_rate_excess`` outside what the
road asks of it. A car's yaw rate cannot follow a step of the road's curvature: maps join arcs to lines and to
other arcs without transition curves (CARLA Town07 road 39: arcs of 18 and 22 m radius, a 2 m line between them),
and a car driving through turns on at the arc's rate for the 0.1-0.2 s its yaw dynamics take. So the rate the road
asks is a band, ``speed x`` the road's heading rate (per unit s, :class:`YawRateBand`) from its least to its largest
value over the distance the car covers in ``yaw_window_time`` on either side of it; without a band (a road
without a finite station range) it is ``speed x`` the heading rate at the car.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from nonplanar_safety.schema import NON_NEGATIVE, POSITIVE, ParamSchema

from .params import SimParamsError

__all__ = ['LocParams', 'LossOfControlEvent', 'LossOfControlDetector', 'LOC_KINDS', 'YawRateBand']

#: Kinds of event, in the order they are checked.
LOC_KINDS = ('lane_departure', 'sideslip', 'spin', 'wheel_lift')


@dataclass(frozen=True)
class LocParams(ParamSchema, error=SimParamsError, owner='loc'):
    """Thresholds for loss-of-control detection (SI, angles in degrees where named ``_deg``)."""

    #: used when the road does not provide ``lane_width`` [m]
    lane_width: float = field(default=3.5, metadata=POSITIVE)
    vehicle_half_width: float = field(default=0.9, metadata=NON_NEGATIVE)  #: half the body width [m]
    lane_margin: float = field(default=0.0, metadata=NON_NEGATIVE)  #: extra tolerance beyond the lane edge [m]
    #: |beta| at the CoM beyond which control is lost [deg]
    sideslip_max_deg: float = field(default=10.0, metadata=NON_NEGATIVE)
    #: |theta_s| beyond which the car has spun [deg]
    heading_error_max_deg: float = field(default=45.0, metadata=NON_NEGATIVE)
    #: how far w3 may lie outside v kappa_road (the band over yaw_window_time, module docstring) before the car
    #: has spun [rad/s]
    yaw_rate_excess: float = field(default=0.6, metadata=NON_NEGATIVE)
    #: [s] the band of the road's heading rate the spin check takes spans the distance covered in this time on
    #: either side of the car: 0.5 s is a few times a car's yaw response (0.1-0.2 s) and 5 m at 10 m/s, beyond
    #: the short lines between arcs of public maps; a spin's yaw rate grows for longer
    yaw_window_time: float = field(default=0.5, metadata=NON_NEGATIVE)
    min_speed: float = field(default=3.0, metadata=NON_NEGATIVE)  #: sideslip/spin checks only above this speed [m/s]
    lift_load: float = field(default=50.0, metadata=NON_NEGATIVE)  #: a wheel load below this counts as lifted [N]
    lift_time: float = field(default=0.05, metadata=NON_NEGATIVE)  #: a lift must last this long to be reported [s]


@dataclass(frozen=True)
class LossOfControlEvent:
    """One detected loss of control: ``t`` [s], ``kind`` (one of LOC_KINDS), the offending ``value``
    (lateral offset [m], sideslip [rad], heading error [rad] or yaw-rate excess [rad/s], wheel load [N])
    and ``detail`` (e.g. the wheel name)."""

    t: float
    kind: str
    value: float
    detail: str = ''


class YawRateBand:
    """The road's heading rate per unit s along a line of the surface, sampled once, and its band near a station.

    Args:
        s: (N,) increasing stations [m], at most ``step`` apart.
        heading_rate: (N,) the heading rate of x_s per unit s there [1/m] (the lane curvature).
    """

    #: [m] station spacing the simulator samples the band's heading rate at (a quarter of the shortest line between
    #: arcs it has to cover)
    STEP = 0.25

    def __init__(self, s: np.ndarray, heading_rate: np.ndarray):
        self._s = np.asarray(s, float)
        self._rate = np.asarray(heading_rate, float)
        if self._s.ndim != 1 or self._s.shape != self._rate.shape or self._s.size < 2:
            raise ValueError('YawRateBand: s and heading_rate must be 1-D of the same length >= 2')
        self._last: tuple[float, float, tuple[float, float]] | None = None

    def band(self, s: float, half_window: float) -> tuple[float, float]:
        """(least, largest) heading rate [1/m] over the samples within ``half_window`` [m] of ``s`` (the nearest
        sample when none is). The simulator asks every step, a few cm apart: the last answer is given again while
        ``s`` and ``half_window`` stay within half a :attr:`STEP` of the query that computed it (the window's ends
        then move by less than a sample spacing)."""
        last = self._last
        if last is not None and abs(s - last[0]) <= 0.5 * self.STEP and abs(half_window - last[1]) <= 0.5 * self.STEP:
            return last[2]
        out = self._compute(s, half_window)
        self._last = (s, half_window, out)
        return out

    def _compute(self, s: float, half_window: float) -> tuple[float, float]:
        lo = int(np.searchsorted(self._s, s - half_window, side='left'))
        hi = int(np.searchsorted(self._s, s + half_window, side='right'))
        if hi <= lo:
            k = min(max(lo, 0), self._s.size - 1)
            return float(self._rate[k]), float(self._rate[k])
        window = self._rate[lo:hi]
        return float(window.min()), float(window.max())


class LossOfControlDetector:
    """Stateful detector; call :meth:`update` every step with the current state.

    Args:
        params: thresholds.
        lane_width: lane width [m] (defaults to ``params.lane_width``); the lane centre is
            ``lane_center`` [m] in y (0 when the reference line is the lane centre).
    """

    def __init__(self, params: LocParams | None = None, lane_width: float | None = None, lane_center: float = 0.0):
        self.params = params or LocParams()
        width = self.params.lane_width if lane_width is None else float(lane_width)
        self._y_limit = 0.5 * width - self.params.vehicle_half_width + self.params.lane_margin
        self._y_center = float(lane_center)
        self._beta_max = math.radians(self.params.sideslip_max_deg)
        self._theta_max = math.radians(self.params.heading_error_max_deg)
        self._lift_since = [None, None, None, None]
        self.events: list[LossOfControlEvent] = []
        self._seen: set[str] = set()

    @property
    def lost(self) -> bool:
        """True once any loss of control has been reported."""
        return bool(self.events)

    def first(self) -> LossOfControlEvent | None:
        return self.events[0] if self.events else None

    def _report(self, t: float, kind: str, value: float, detail: str = '') -> None:
        if kind not in self._seen:
            self._seen.add(kind)
            self.events.append(LossOfControlEvent(t, kind, value, detail))

    def update(
        self,
        t,
        y,
        theta_s,
        v1,
        v2,
        w3,
        road_curvature,
        loads,
        wheel_names=('fl', 'fr', 'rl', 'rr'),
        lane=None,
        curvature_band=None,
    ):
        """Check one state. ``loads``: four wheel loads [N]; ``road_curvature`` [1/m] of the lane
        (the heading rate of x_s per unit s); ``lane``: (centre y, width) [m] of the lane at this state where it
        varies along the road (an imported route), else None (the constructor's); ``curvature_band``: (least,
        largest) heading rate [1/m] near the car (:class:`YawRateBand`, module docstring), None: the band is
        ``road_curvature`` alone. Returns the list of events so far."""
        p = self.params
        if lane is None:
            dy, y_limit = y - self._y_center, self._y_limit
        else:
            dy, y_limit = y - lane[0], 0.5 * lane[1] - p.vehicle_half_width + p.lane_margin
        if abs(dy) > y_limit:
            self._report(t, 'lane_departure', dy)
        speed = math.hypot(v1, v2)
        if speed > p.min_speed:
            beta = math.atan2(v2, v1)
            if abs(beta) > self._beta_max:
                self._report(t, 'sideslip', beta)
            k_lo, k_hi = (road_curvature, road_curvature) if curvature_band is None else curvature_band
            k_lo, k_hi = min(k_lo, road_curvature), max(k_hi, road_curvature)
            excess = w3 - min(max(w3, speed * k_lo), speed * k_hi)  # 0 inside the band
            if abs(excess) > p.yaw_rate_excess:
                self._report(t, 'spin', excess, 'yaw_rate')
        if abs(theta_s) > self._theta_max:
            self._report(t, 'spin', theta_s, 'heading')
        for i in range(4):
            if loads[i] < p.lift_load:
                since = self._lift_since[i]
                if since is None:
                    self._lift_since[i] = t
                elif t - since >= p.lift_time - 1e-12:
                    self._report(t, 'wheel_lift', loads[i], wheel_names[i])
            else:
                self._lift_since[i] = None
        return self.events
