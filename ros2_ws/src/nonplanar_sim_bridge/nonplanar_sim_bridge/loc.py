"""Loss-of-control detection: lane departure, sideslip, spin, wheel lift.

Each kind is reported once, at the first step its condition holds (for wheel lift:
after the load has stayed below the threshold for ``lift_time``). Scalar code: it
runs every simulator step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from nonplanar_safety.schema import NON_NEGATIVE, POSITIVE, ParamSchema

from .params import SimParamsError

__all__ = ['LocParams', 'LossOfControlEvent', 'LossOfControlDetector', 'LOC_KINDS']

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
    #: |w3 - v kappa_road| beyond which the car has spun [rad/s]
    yaw_rate_excess: float = field(default=0.6, metadata=NON_NEGATIVE)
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

    def update(self, t, y, theta_s, v1, v2, w3, road_curvature, loads, wheel_names=('fl', 'fr', 'rl', 'rr'), lane=None):
        """Check one state. ``loads``: four wheel loads [N]; ``road_curvature`` [1/m] of the lane
        (the heading rate of x_s per unit s); ``lane``: (centre y, width) [m] of the lane at this state where it
        varies along the road (an imported route), else None (the constructor's). Returns the list of events so
        far."""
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
