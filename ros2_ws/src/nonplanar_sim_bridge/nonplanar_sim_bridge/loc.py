"""Loss-of-control detection: lane departure, sideslip, spin, wheel lift.

Each kind is reported once, at the first step its condition holds (for wheel lift:
after the load has stayed below the threshold for ``lift_time``). Scalar code: it
runs every simulator step.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from .params import SimParamsError, check_number, params_from_mapping

__all__ = ['LocParams', 'LossOfControlEvent', 'LossOfControlDetector', 'LOC_KINDS']

#: Kinds of event, in the order they are checked.
LOC_KINDS = ('lane_departure', 'sideslip', 'spin', 'wheel_lift')


@dataclass(frozen=True)
class LocParams:
    """Thresholds for loss-of-control detection (SI, angles in degrees where named ``_deg``)."""

    lane_width: float = 3.5  #: used when the road does not provide ``lane_width`` [m]
    vehicle_half_width: float = 0.9  #: half the body width [m]
    lane_margin: float = 0.0  #: extra tolerance beyond the lane edge [m]
    sideslip_max_deg: float = 10.0  #: |beta| at the CoM beyond which control is lost [deg]
    heading_error_max_deg: float = 45.0  #: |theta_s| beyond which the car has spun [deg]
    yaw_rate_excess: float = 0.6  #: |w3 - v kappa_road| beyond which the car has spun [rad/s]
    min_speed: float = 3.0  #: sideslip/spin checks only above this speed [m/s]
    lift_load: float = 50.0  #: a wheel load below this counts as lifted [N]
    lift_time: float = 0.05  #: a lift must last this long to be reported [s]

    def __post_init__(self):
        for f in dataclasses.fields(self):
            value = check_number('loc', f.name, getattr(self, f.name))
            if value < 0.0:
                raise SimParamsError(f'loc parameter {f.name!r} must be >= 0, got {value}')
            object.__setattr__(self, f.name, value)
        if self.lane_width <= 0.0:
            raise SimParamsError("loc parameter 'lane_width' must be > 0")

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any] | None, **overrides: Any) -> LocParams:
        return params_from_mapping(cls, 'loc', data, overrides)


@dataclass(frozen=True)
class LossOfControlEvent:
    """One detected loss of control: ``t`` [s], ``kind`` (one of LOC_KINDS), the offending ``value``
    (lateral offset [m], sideslip [rad], heading error [rad] or yaw-rate excess [rad/s], wheel load [N])
    and ``detail`` (e.g. the wheel name)."""

    t: float
    kind: str
    value: float
    detail: str = ''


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

    def update(self, t, y, theta_s, v1, v2, w3, road_curvature, loads, wheel_names=('fl', 'fr', 'rl', 'rr')):
        """Check one state. ``loads``: four wheel loads [N]; ``road_curvature`` [1/m] of the lane
        (the heading rate of x_s per unit s). Returns the list of events so far."""
        p = self.params
        dy = y - self._y_center
        if abs(dy) > self._y_limit:
            self._report(t, 'lane_departure', dy)
        speed = math.hypot(v1, v2)
        if speed > p.min_speed:
            beta = math.atan2(v2, v1)
            if abs(beta) > self._beta_max:
                self._report(t, 'sideslip', beta)
            excess = w3 - speed * road_curvature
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
