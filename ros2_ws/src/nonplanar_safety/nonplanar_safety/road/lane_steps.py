"""Steps of the followed lane's centre or width, or of the road's height, in an OpenDRIVE map, and the blend that
smooths one out.

Maps leave the followed lane's centre or width discontinuous where a lane section or a ``width`` /
``laneOffset`` record starts, or where one road joins the next: CARLA by a few cm (Town06 road 810: 2 cm),
LGSVL's exporter, which writes a width record per metre fitted to samples, by up to 36 cm where a sample is
missing (borregasave road 6 lane 2 at s = 40.63 m). The lane does not shape the surface (the localizer and the
patch sample the surface, not the lane), but the patch is cut in the lane's frame and the planner drives its
centre: a step must become a gentle bend, not a kink. LGSVL's roads also meet 1-15 cm apart in height
(borregasave roads 25 and 28: 15.4 cm), where the surface itself must not step: the height at the followed lane's
centre is blended the same way, in the elevation profile, with limits of its own (:data:`HEIGHT_STEP`).

A step ``J`` (the value after minus the value before, at station ``at``) is removed by adding the C1 cubic
correction ``J S(u)`` before ``at`` and ``J (S(u) - 1)`` after it, ``S(u) = 3 u^2 - 2 u^3``,
``u = (s - start) / L`` on the window ``[start, end]`` of length ``L`` that contains ``at``: the corrected profile
is continuous with a continuous slope, equal to the map's outside the window, its slope changes by at most
``1.5 |J| / L`` and its second derivative by at most ``6 |J| / L^2`` (at the window's ends).

A merge or a split moves the followed lane's centre by a lane, not a few cm: where a lane closes to zero width and
continues as its neighbour (a merge), or opens from zero width off the lane before (a split), the followed lane
changes lanes (:class:`LaneChange`, limits :data:`LANE_CHANGE`): on a window in the section where both lanes exist,
before the lane that closes ends or after the lane that opens begins, it follows the lane that runs through the
window plus a C1 cubic that leaves the old lane's centre (a merge) or arrives on the new lane's (a split) with its
value and slope.

The window is :func:`blend_length` long: the limits' ``blend``, longer for a larger step so that
``6 |J| / L^2 <= bend``. It lies after ``at`` where the section (or road) leaves room, and reaches back before
``at`` for what is missing (a step near the end of a road). A step is accepted up to the limits' ``tol`` and when
the window that fits bends the profile by at most their ``max_bend`` (:data:`LANE_STEP`: the lane's centre and
width, :data:`HEIGHT_STEP`: the height).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

#: [m] largest step of the followed lane's centre or width that is smoothed out (larger: refused, naming the
#: record). 0.4 m covers the LGSVL exporter's missing samples (up to 0.36 m in the public maps) and keeps the
#: smoothed centre within 0.4 m of the lane as drawn: inside a lane of 2.5 m or more, on either side of the step.
#: A lane that merges or splits moves its centre by half a lane or more and stays refused (named as such).
LANE_STEP_TOL = 0.4
#: [m] shortest window over which a step is smoothed out: a 5 cm step over 10 m turns the lane by 0.0075 rad and
#: bends it by 0.003 1/m.
LANE_STEP_BLEND = 10.0
#: [1/m] largest bend a step's blend adds when the road leaves room: the window grows to sqrt(6 |J| / LANE_STEP_BEND)
#: (28 m for a 0.4 m step). 0.003 1/m is the bend of a 333 m radius: at 20 m/s, 1.2 m/s^2 of lateral acceleration
#: in the planner's path where the lane as drawn has none, an eighth of the grip of a dry road.
LANE_STEP_BEND = 3e-3
#: [1/m] largest bend a step's blend may add where the road leaves less room than :func:`blend_length` (a short
#: section or road): 0.05 1/m is a 20 m radius, a tight urban turn. A step that would bend the lane more is
#: refused: the planner would brake for a turn the map does not have.
LANE_STEP_MAX_BEND = 0.05


@dataclass(frozen=True)
class StepLimits:
    """What a step of one kind of profile may be and how it is smoothed out (module docstring)."""

    tol: float  #: [m] largest step smoothed out
    blend: float  #: [m] shortest window
    bend: float  #: [1/m] the window grows until the blend bends the profile by at most this
    max_bend: float  #: [1/m] largest bend accepted where the road leaves less room
    what: str  #: what the bend bends, in messages ('the lane', 'the road in height')


#: The followed lane's centre and width.
LANE_STEP = StepLimits(LANE_STEP_TOL, LANE_STEP_BLEND, LANE_STEP_BEND, LANE_STEP_MAX_BEND, 'the lane')
#: A lane change at a merge or a split (:class:`LaneChange`): the centres up to 6 m apart (two lanes of 6 m), over at
#: least 30 m and until the bend is 2e-3 1/m (a 500 m radius; 3.5 m over 102 m: 0.8 m/s^2 of lateral acceleration
#: at 20 m/s, a lane change of 5 s), at most 0.01 1/m where the section leaves less room (a 100 m radius: 4 m/s^2 at
#: 20 m/s, a brisk lane change that the planner sees and brakes for where the road needs it).
LANE_CHANGE = StepLimits(6.0, 30.0, 2e-3, 1e-2, 'the lane')
#: The height of the followed lane's centre where one road joins the next: accepted up to 0.2 m (LGSVL leaves up to
#: 15.4 cm), blended over at least 10 m and until the vertical bend is at most 1e-3 1/m (a 1000 m crest or sag: at
#: 20 m/s it changes the wheel loads by 4 % of the car's weight; 30 m for 15 cm), at most 2e-3 1/m (8 %) where the
#: route leaves less room. A larger step is a road drawn at the wrong height, refused.
HEIGHT_STEP = StepLimits(0.2, 10.0, 1e-3, 2e-3, 'the road in height')


def blend_length(jump: float, limits: StepLimits = LANE_STEP) -> float:
    """[m] The window a step of ``jump`` [m] is smoothed out over when the road leaves room: at least
    ``limits.blend``, long enough that the blend bends the profile by at most ``limits.bend``."""
    return max(limits.blend, math.sqrt(6.0 * abs(jump) / limits.bend))


@dataclass(frozen=True)
class StepBlend:
    """The blend that removes a step of ``jump`` [m] at station ``at`` [m] over ``[start, end]`` (module
    docstring). Stations in the caller's s (a road's or a route's)."""

    #: How a note and a refusal say what is done over the window.
    VERB: ClassVar[str] = 'smoothed out over'

    jump: float
    at: float
    start: float
    end: float
    limits: StepLimits = LANE_STEP

    @property
    def length(self) -> float:
        """[m] The window's length."""
        return self.end - self.start

    @property
    def bend(self) -> float:
        """[1/m] The largest second derivative the blend adds: ``6 |jump| / length^2`` (infinite for no room)."""
        return 6.0 * abs(self.jump) / self.length**2 if self.length > 0.0 else math.inf

    @property
    def refusal(self) -> str | None:
        """Why the step is not smoothed out, as a RoadError says it (the limit it is beyond: the limits' ``tol``,
        then their ``max_bend``); None when it is."""
        lim = self.limits
        if not abs(self.jump) <= lim.tol:
            return f'tolerance {lim.tol} m'
        if not self.bend <= lim.max_bend:
            return (
                f'{self.VERB} the {self.describe()} the road leaves it would bend {lim.what} by '
                f'{self.bend:.2g} 1/m, limit {lim.max_bend} 1/m'
            )
        return None

    @property
    def acceptable(self) -> bool:
        """Whether the step is smoothed out (:attr:`refusal` is None)."""
        return self.refusal is None

    def describe(self) -> str:
        """The window as a note says it: ``s = a..b m (L m)``."""
        return f's = {self.start:.6g}..{self.end:.6g} m ({self.length:.4g} m)'

    def note(self) -> str:
        """How a note says that the step was smoothed out: the window and the bend."""
        return f'{self.VERB} {self.describe()}, bending {self.limits.what} by up to {self.bend:.2g} 1/m'

    def records(self, lo: float) -> list[tuple[float, np.ndarray]]:
        """The correction as cubic records ``(start station, (a, b, c, d) about it)`` from ``lo`` (<= start) on:
        zero before the window, ``J S(u)`` up to ``at``, ``J (S(u) - 1)`` from ``at``, zero after the window."""
        j, w = self.jump, self.length
        u0 = (self.at - self.start) / w
        c3 = -2.0 * j / w**3
        recs: list[tuple[float, np.ndarray]] = []
        if self.start > lo:
            recs.append((lo, np.zeros(4)))
        if self.at > self.start:
            recs.append((self.start, np.array([0.0, 0.0, 3.0 * j / w**2, c3])))
        s0 = 3.0 * u0**2 - 2.0 * u0**3
        recs.append(
            (self.at, np.array([j * (s0 - 1.0), j * 6.0 * u0 * (1.0 - u0) / w, j * (3.0 - 6.0 * u0) / w**2, c3]))
        )
        recs.append((self.end, np.zeros(4)))
        return recs


@dataclass(frozen=True)
class LaneChange(StepBlend):
    """The followed lane's change between two lanes over the window ``[start, end]``: a C1 cubic correction added
    to the centre of the lane that runs through the window (the lane that does not open or close there).

    Leaving (a merge): added to the new lane's centre, of value ``-jump`` and slope ``-slope_jump`` at ``start``
    (``jump``, ``slope_jump``: the new lane's centre [m] and slope [1] minus the old lane's there), 0 and 0 at
    ``end``: the centre leaves the old lane with its value and slope and follows the new one from ``end``.
    Arriving (``arriving``, a split): added to the old lane's centre, 0 and 0 at ``start``, ``jump`` and
    ``slope_jump`` at ``end`` (the new lane's minus the old lane's there): the centre arrives on the new lane with
    its value and slope. Without a slope jump the leaving correction is :class:`StepBlend`'s after ``at``."""

    VERB: ClassVar[str] = 'changing lanes over'

    slope_jump: float = 0.0
    arriving: bool = False
    limits: StepLimits = LANE_CHANGE

    @property
    def bend(self) -> float:
        """[1/m] The largest second derivative the correction adds (at one of the window's ends; infinite for no
        room): ``max(|6 J + 4 K L|, |6 J + 2 K L|) / L^2`` (leaving; arriving: K -> -K)."""
        w = self.length
        if not w > 0.0:
            return math.inf
        j, k = self.jump, -self.slope_jump if self.arriving else self.slope_jump
        return max(abs(6.0 * j + 4.0 * k * w), abs(6.0 * j + 2.0 * k * w)) / w**2

    def records(self, lo: float) -> list[tuple[float, np.ndarray]]:
        """The correction as cubic records from ``lo`` (<= start) on: zero before the window (and after it)."""
        w = self.length
        if self.arriving:  # p(0) = p'(0) = 0, p(w) = J, p'(w) = K
            j, k = self.jump, self.slope_jump
            cubic = np.array([0.0, 0.0, (3.0 * j - k * w) / w**2, (k * w - 2.0 * j) / w**3])
        else:  # p(0) = -J, p'(0) = -K, p(w) = p'(w) = 0
            p, m = -self.jump, -self.slope_jump
            cubic = np.array([p, m, (-3.0 * p - 2.0 * m * w) / w**2, (2.0 * p + m * w) / w**3])
        recs: list[tuple[float, np.ndarray]] = []
        if self.start > lo:
            recs.append((lo, np.zeros(4)))
        recs.append((self.start, cubic))
        recs.append((self.end, np.zeros(4)))
        return recs


def step_blend(jump: float, at: float, lo: float, hi: float, limits: StepLimits = LANE_STEP) -> StepBlend:
    """The blend of a step of ``jump`` [m] at ``at`` in a profile defined on ``[lo, hi]`` [m]: the window of
    :func:`blend_length` after ``at`` as far as ``hi`` allows, the rest before ``at`` as far as ``lo`` allows."""
    want = blend_length(jump, limits)
    after = min(want, hi - at)
    before = min(want - after, at - lo)
    return StepBlend(jump=jump, at=at, start=at - before, end=at + after, limits=limits)


def lane_change(jump: float, slope_jump: float, start: float, end: float, arriving: bool = False) -> LaneChange:
    """The :class:`LaneChange` over ``[start, end]`` (the caller's window, :func:`blend_length` of
    :data:`LANE_CHANGE` where the section leaves room)."""
    return LaneChange(jump=jump, at=start, start=start, end=end, slope_jump=slope_jump, arriving=arriving)


#: [rad] smallest turn of the followed lane's centre at a record joint that is rounded (:class:`CornerBlend`): below
#: it the patch's lane frame turns by less than 1e-4 rad over one station, a bend of 2e-4 1/m on a 0.5 m grid.
CORNER_MIN_TURN = 1e-4


@dataclass(frozen=True)
class CornerBlend:
    """The rounding of a corner of the followed lane's centre: where a ``width`` / ``laneOffset`` record joins the
    one before at an angle, its slope dy_c/ds steps by ``turn`` [1] at station ``at`` [m]. The patch is cut in the
    lane's frame and the planner drives its centre, so a corner would be a bend of turn / (grid step) in one station
    (Scenic's Issue189 map, 0.069 rad: a 9.4 m/s limit on a straight road). The correction
    ``-(turn / 2) w phi((s - at) / w)``, ``phi(x) = |x| (1 - |x|)^2``, on ``[at - w, at + w]`` removes the slope
    step and keeps the value at ``at`` and, with its slope, at both ends: the centre is C1. Its bend is at most
    ``2 |turn| / w`` (at ``at``); the half window ``w`` is long enough for ``limits.bend`` where the route leaves
    room and the centre moves by at most ``(2 / 27) |turn| w <= limits.tol`` (:func:`corner_blend`)."""

    turn: float
    at: float
    half: float
    limits: StepLimits = LANE_STEP

    @property
    def bend(self) -> float:
        """[1/m] The largest second derivative the rounding adds: ``2 |turn| / half``."""
        return 2.0 * abs(self.turn) / self.half if self.half > 0.0 else math.inf

    def note(self) -> str:
        """How a note says that the corner was rounded: the window and the bend."""
        lo, hi = self.at - self.half, self.at + self.half
        return f'rounded over s = {lo:.6g}..{hi:.6g} m, bending {self.limits.what} by up to {self.bend:.2g} 1/m'

    def records(self, lo: float) -> list[tuple[float, np.ndarray]]:
        """The correction as cubic records ``(start, (a, b, c, d) about it)`` from ``lo`` (<= the window's start)
        on: zero before and after the window."""
        k, w = self.turn, self.half
        left = np.array([0.0, 0.5 * k, k / w, 0.5 * k / w**2])  # about ``at``, for s in [at - w, at]
        # the left piece about its own start at - w: p(t - w) expanded in t
        a = ((left[3] * -w + left[2]) * -w + left[1]) * -w
        b = (3.0 * left[3] * -w + 2.0 * left[2]) * -w + left[1]
        c = 3.0 * left[3] * -w + left[2]
        head = [(lo, np.zeros(4))] if self.at - w > lo else []
        return [
            *head,
            (self.at - w, np.array([a, b, c, left[3]])),
            (self.at, np.array([0.0, -0.5 * k, k / w, -0.5 * k / w**2])),
            (self.at + w, np.zeros(4)),
        ]


def corner_blend(turn: float, at: float, lo: float, hi: float, limits: StepLimits = LANE_STEP) -> CornerBlend:
    """The rounding of a corner of ``turn`` [1] at ``at`` in a profile on ``[lo, hi]``: half window
    ``max(limits.blend / 2, 2 |turn| / limits.bend)``, as far as the room on the nearer side allows and short enough
    that the centre moves by at most ``limits.tol`` (``w <= 13.5 tol / |turn|``: it stays in its lane)."""
    want = max(0.5 * limits.blend, 2.0 * abs(turn) / limits.bend)
    return CornerBlend(turn=turn, at=at, half=min(want, at - lo, hi - at, 13.5 * limits.tol / abs(turn)), limits=limits)
