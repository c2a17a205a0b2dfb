"""Predictive braking on a nonplanar road: the SOCP of the paper (eq. 14), solved with Clarabel.

Decision variables per stage k = 0..N-1: v^2_k and v_dot_k (paper), plus the epigraph
helper t_k >= |F1_k - B_k| of the intervention. Constraints:

* friction cone ||(F1_k, F2_k)|| <= mu F3_k (second-order cone),
* wheel loads N_i,k >= 0 (four per stage),
* speed continuity v^2_{k+1} = v^2_k + (v_dot_k + v_dot_{k+1}) (l_{k+1} - l_k) (into a stage where
  the driver's braking has stopped the car: see "Stopping" below),
* v^2_0 = v0^2, v^2_k >= 0.

Objective: sum_k w_k t_k + (epsilon / 2) sum_k w_k ((F1_k - B_k) / (m g))^2 (see below).

Forces are along body x, in the body frame of :mod:`nonplanar_safety.limits`: F1 > 0
drives forward, braking is F1 < 0; B (the driver's nominal longitudinal tire force,
e.g. the pedal request, negative when braking, 0 when coasting) has the same sign
convention. ``F1 - B < 0`` means "brake harder than the driver by that much".

Deviations from the printed paper, and why:

* Speed continuity (eq. 13): d(v^2)/dl = 2 v v_dot / v = 2 v_dot (dl = v dt), so the
  trapezoid rule gives v^2_{k+1} = v^2_k + (v_dot_k + v_dot_{k+1}) (l_{k+1} - l_k); the printed
  factor 1/2 halves the deceleration (constant deceleration a must give v^2 = v0^2 - 2 a l,
  tested). l is the distance travelled by the centre of mass (dl/dt = v, the speed used
  in the limits), not the reference-line s (see :func:`nonplanar_safety.stages.path_length`).
* Objective: sum_k w_k |F1_k - B_k| with trapezoid weights w_k = (l_{k+1} - l_{k-1}) / (2 dl_mean)
  (1/2 at both end stages, 1 inside for uniform spacing), the consistent discretisation of
  the integral of |F1 - B| dl that the trapezoid continuity implies. With the printed
  unweighted sum, braking at stage 0 changes v^2 half as much as braking at an inner
  stage for the same cost, so the optimum never brakes at stage 0 unless forced: the
  applied command (stage 0) would stay at zero until the last moment and then jump.
* Tie-break (the L1 optimum is not unique: any monotone deceleration profile that
  arrives at the limit costs the same). We add (epsilon / 2) sum_k w_k (F1_k - B_k)^2 / (m g)^2
  with a small epsilon (``PlannerSettings.tie_break_weight``). Among the L1-optimal
  profiles this selects the one with the least integral of squared intervention: the
  braking is spread uniformly (constant deceleration) from now until the constraint that
  requires it. Reasons: (1) the solution is unique (strictly convex in u = F1 - B, and u determines
  v_dot stage by stage), (2) it is time consistent: after following the plan for one
  step, the re-planned constant deceleration is the same, so the receding-horizon
  command does not jitter (tested; this also needs the stages on a fixed road grid, see
  :mod:`nonplanar_safety.stages`), (3) it keeps the peak deceleration, hence the
  friction used for braking, as low as possible, leaving reserve for steering, and it
  is comfortable. Since the quadratic's gradient vanishes at u = 0, stages where the
  driver's command is safe keep a zero correction: the "intervene only when necessary"
  property of the L1 objective is kept. The price is that braking starts as soon as the
  limiting feature enters the horizon (the horizon length sets how early).
* Stopping (an extension of the paper, whose B acts at every stage): a driver who brakes
  hard enough stops inside the horizon, and a stopped car cannot keep decelerating
  (v^2 >= 0). With B at every stage, each stage after the stopping point needs F1 - B > 0
  (the force that holds a car at rest is not B); integral (F1 - B) dl is then fixed by
  v^2 >= 0, and the tie-break spreads that "release" uniformly back to stage 0, so the
  command would release the driver's brake (on the U-turn at s = 80 m, 10 m/s, B = -3000 N:
  +2242 N). The driver's force stops acting once the car is at rest, so the
  planner rolls the driver-only profile out first (:func:`~nonplanar_safety.fallback.rollout`,
  the same continuity) and, from the stage j at which it has stopped, uses as the driver's
  force the holding force (F1 at v = 0, v_dot = 0), at j itself the force of the
  deceleration that stops the car there, v_dot_j = -v^2_{j-1} / (2 (l_j - l_{j-1})); the
  continuity into a stopped stage takes that stage's v_dot only,
  v^2_{k+1} = v^2_k + 2 v_dot_{k+1} (l_{k+1} - l_k) (the trapezoid cannot stop between two
  stages: it would need a deceleration it then cancels, or alternating v_dot at rest). A
  plan that follows the driver to the stop then costs nothing, and stopping never causes a
  correction. At v0 = 0 with the driver braking, every stage is stopped. ``F1_minus_B`` is
  relative to this per-stage force.
* Brake release: a correction F1 - B > 0 at stage 0 brakes less than the driver. It is
  legitimate where friction really binds: a driver braking harder than the friction cone
  allows in a turn (or unloading a wheel) loses lateral grip, and releasing brake to stay
  within the cone is what ABS / ESC do. ``PlannerSettings.brake_release`` decides what the
  command does with a solved plan's release: ``'friction_limit'`` (default) keeps it only
  when the driver's command at stage 0 (v0, v_dot from F1 = B) violates the friction cone
  or a wheel load by more than ``binding_tolerance`` (the cone the plan uses, mu times the
  friction utilisation), or when it keeps the speed above the lowest safe speed of a steep bank ("Lowest safe
  speed" below), else the correction is 0; ``'never'`` clips it to 0; ``'always'``
  applies the plan as solved. :attr:`PlanResult.release` and ``release_binding`` say how
  much and why; the message says so, and names a release that was withheld.
* Lowest safe speed (an extension of the paper): on a bank too steep for mu (mu < tan(bank)) the friction cone
  and the wheel loads hold only in a window v_min <= v <= v_max
  (:func:`~nonplanar_safety.limits.steady_state_window`); below v_min the car slides (or tips) down the bank. The
  stage constraints keep a solved plan inside the window, but the planner is a brake-only safety function: it
  cannot raise the speed, and braking deepens the slide. Hence, with v_min per stage from the steady-state window
  (with the cone the plan uses) and :data:`MIN_SPEED_TOLERANCE`: (1) when v0 is below v_min at stage 0 the
  problem is not solved: the command is a zero correction (the driver's force), the profile is the driver's own
  rollout, and the status is :attr:`PlanStatus.BELOW_MIN_SPEED` with the message naming v0, v_min and its
  constraint; (2) when the problem is infeasible and the best achievable braking (below) would brake the speed
  below v_min at some stage, the command is a zero correction (not harder braking into the slide), status
  BELOW_MIN_SPEED, and the message names the stage; (3) a planned brake release that keeps the speed above
  v_min where the driver's braking would take it below (the driver's rollout) is kept under
  ``brake_release='friction_limit'``, up to the driver's braking (never a driving force),
  ``release_binding`` :data:`RELEASE_MIN_SPEED`. Where v_min = 0 (every road the car can stand still on) none of
  this applies and the behaviour is that of the paper.
* Infeasible start (already faster than the road allows, or too close to a limit to
  brake in time): the hard problem above is solved every cycle; when Clarabel reports it
  (almost) primal infeasible, a second problem, built once with the same data plus
  slacks sigma_k >= 0 on each stage's cone and loads (||(F1, F2)|| <= mu F3 + sigma_k,
  N_i + sigma_k >= 0) and the penalty ``slack_weight`` * sum_k sigma_k (per m g, default 100,
  scaled up for spacings below 1 m), is solved in the same cycle. Its optimum is the
  braking profile of least total constraint violation, i.e. the best achievable braking,
  flagged :attr:`PlanStatus.SOFT_FALLBACK` with the largest violation in ``max_slack``.
  (Solving the soft problem every cycle would also work, as an exact penalty, but the
  slacks cost ~20 % more interior-point iterations in the common feasible case.)

Solver: Clarabel, problem data in CSC matrices whose sparsity depends only on N (3N
variables and 11N rows for the hard problem, 4N and 12N with slacks), built once in
:class:`BrakingPlanner`; each cycle only the data (A values, b, q, P values) are
updated with ``DefaultSolver.update`` (presolve and chordal decomposition are disabled
so that updates are allowed) and re-solved. Scaling: v^2 is in units of (10 m/s)^2,
v_dot in g, forces in m g.

Margins (:class:`~nonplanar_safety.margins.SafetyMargins`, given to :class:`BrakingPlanner`; none by default,
the paper's formulation): with a friction utilisation u < 1 the problem, hard and soft, and the fallback
candidates use the cone ||(F1, F2)|| <= u mu F3 (a reserve for the tire's combined-slip limit, load-estimate and
tracking errors). The reserve is not spent on a plan: when no plan keeps it, the soft problem's least violation of
the reduced cone brakes harder than a plan to the full cone would (measured in closed loop with a 120 ms brake lag:
a hard re-solve with the full cone, which just reaches the road's limit, entered the U-turn 6.5 % over it at mu
0.4 from 20 m/s; the soft problem at the reduced cone 0.4 % under it), and a car that is past its margin needs
the braking more than a gentle plan. With an
actuation delay T > 0, :meth:`BrakingPlanner.plan` plans from the state predicted T ahead at the measured
acceleration (:func:`~nonplanar_safety.margins.predict_state`): stage 0 is where the car will be when the
command takes effect (:attr:`PlanResult.prediction`).

Budget: ``PlannerSettings.time_limit`` is Clarabel's wall-clock limit per solve; with ``time_limit=None``
there is none and ``max_iter`` is the only budget, so the outcome does not depend on the machine's load
(lockstep simulation, offline tools).

Failure handling: Clarabel statuses ``Solved``/``AlmostSolved`` give OPTIMAL (or
SOFT_FALLBACK); ``MaxTime`` gives TIME_LIMIT; anything else (``MaxIterations`` included)
SOLVER_FAILED. In the last two cases ``status`` keeps the cause and the result carries a
graded fallback, named in :attr:`PlanResult.fallback` and the message (candidates rolled out
and checked on this cycle's stages and coefficients by :mod:`nonplanar_safety.fallback`, no solver):

1. ``'shifted'``: the last solved plan (OPTIMAL or SOFT_FALLBACK), its intervention F1 - B read at
   this cycle's stage s and rolled out from the current v0 (the receding-horizon fallback), with the
   least constant extra braking (0 when the shifted plan itself is) that makes its largest constraint
   violation at most ``fallback_tolerance`` m g (a previous soft plan: at most its own max_slack plus
   that); the extra braking covers a state that deviates from the plan (e.g. faster than planned);
2. ``'constant'``: otherwise the gentlest constant extra braking F1 - B = -c that is feasible within the
   same tolerance; c = 0 (zero correction) when the driver's own command is feasible;
3. when no candidate is feasible, the constant braking level of least violation (the analogue of the
   soft problem's best achievable braking): ``'least_violation'``, or, when that is the largest level,
   ``'max_braking'``: the stage-0 target F1 is the largest braking force the friction cone allows at v0
   with v_dot = 0, -sqrt((mu F3)^2 - F2^2), and the profile is the constant deceleration that force
   gives on a flat road (an approximation: only the command is meant to be applied).

The correction of a fallback is never positive (no brake release), and a force that rounds to 0 N is printed
as 0. The planner is stateful: besides the warm solver it
keeps the last solved plan (stations s and F1 - B) for step 1. That plan is dropped by :meth:`reset`,
when the vehicle is beyond its last station, and after ``shift_max_cycles`` cycles without a solve.
"""

from __future__ import annotations

import enum
import math
import time
from dataclasses import dataclass, field, replace

import clarabel
import numpy as np
import scipy.sparse as sp

from .adherence import AdherenceEstimate, AdherencePolicy, StageAdherence, resolve_adherence
from .fallback import (
    FALLBACK_CONSTANT,
    FALLBACK_LEAST_VIOLATION,
    FALLBACK_MAX_BRAKING,
    FALLBACK_NONE,
    FALLBACK_SHIFTED,
    evaluate,
    gentlest_constant,
    max_braking_force,
    rollout,
    shift_plan,
)
from .limits import (
    BINDING_FRICTION,
    BINDING_NONE,
    CONST,
    F1,
    F2,
    F3,
    ROAD_MODELS,
    V2,
    VDOT,
    StageCoefficients,
    holds_at_standstill,
    select_surface,
    steady_state_window,
)
from .limits import stage_coefficients as _stage_coefficients
from .margins import PAPER_MARGINS, PredictedState, SafetyMargins, predict_state
from .road.friction import station_cells
from .road.surface import GRAVITY, Surface
from .stages import StageConfig, Stages, build_stages, path_length
from .vehicle import WHEEL_NAMES, VehicleParams

__all__ = [
    'PlanStatus',
    'PlannerInputError',
    'PlannerSettings',
    'PlanTimings',
    'PlanResult',
    'BrakingPlanner',
    'MAX_SPEED',
    'MAX_TIME_LIMIT_S',
    'MAX_SOLVER_ITER',
    'MAX_SHIFT_CYCLES',
    'MIN_SPEED_TOLERANCE',
    'RELEASE_MIN_SPEED',
    'BRAKE_RELEASE_FRICTION_LIMIT',
    'BRAKE_RELEASE_NEVER',
    'BRAKE_RELEASE_ALWAYS',
    'BRAKE_RELEASE_MODES',
    'min_time_limit',
]

#: Largest speed the planner accepts [m/s] (540 km/h, beyond any road vehicle): a larger one is a sensor or
#: message fault, not a state to plan for (it would also overflow the squared-speed variables).
MAX_SPEED = 150.0

#: Scale of v^2 in the solver [m^2/s^2].
_V2_SCALE = 100.0
#: Variable blocks (each N long): v^2, v_dot, epigraph t >= |F1 - B|, slack sigma (soft problem only).
_Q, _D, _T, _S = range(4)
_N_WHEELS = len(WHEEL_NAMES)
_INFEASIBLE = (clarabel.SolverStatus.PrimalInfeasible, clarabel.SolverStatus.AlmostPrimalInfeasible)


class PlanStatus(enum.Enum):
    """Outcome of one planning cycle."""

    OPTIMAL = 'optimal'  #: solved, all safety constraints hold
    SOFT_FALLBACK = 'soft_fallback'  #: infeasible start: best achievable braking (slacks > 0)
    TIME_LIMIT = 'time_limit'  #: solver time limit hit: graded fallback (:attr:`PlanResult.fallback`)
    SOLVER_FAILED = 'solver_failed'  #: numerical failure or iteration limit: graded fallback
    BELOW_MIN_SPEED = 'below_min_speed'  #: below the lowest safe speed (steep bank): no extra braking


class PlannerInputError(ValueError):
    """Invalid planner input (NaN, wrong shapes, negative speed); the message names the field."""


#: Largest Clarabel time limit [s]: a solve longer than this is of no use to a braking controller.
MAX_TIME_LIMIT_S = 10.0
#: Largest Clarabel iteration limit (it converges in 10-15 iterations at N = 2..2000, measured).
MAX_SOLVER_ITER = 10_000
#: Time limit a node needs (:func:`min_time_limit`): Clarabel solved the U-turn approach in 0.07 ms at N = 2,
#: 2.5 ms at N = 100, 12 ms at N = 500 and 25 ms at N = 1000 (median, both cores busy; about 25 us per stage);
#: the floor and the per-stage allowance are 4x that, so a busy machine does not hit the limit.
TIME_LIMIT_FLOOR_S = 5e-3
TIME_LIMIT_PER_STAGE_S = 1e-4
#: A speed this far [m/s] below a stage's steady-state lowest safe speed v_min counts as below it: well under any
#: speed sensor's resolution, and 1000 x the solver's accuracy on the speed (~1e-6 m/s).
MIN_SPEED_TOLERANCE = 1e-3
#: ``PlanResult.release_binding`` of a brake release that keeps the speed above v_min (module docstring, "Lowest
#: safe speed").
RELEASE_MIN_SPEED = 'min_speed'
#: Largest ``PlannerSettings.shift_max_cycles``.
MAX_SHIFT_CYCLES = 10_000
#: ``PlannerSettings.brake_release``: a positive correction (less braking than the driver asks) only when the
#: driver's command at the current state violates the friction cone or a wheel load (to keep grip, as ABS/ESC do), or
#: where the driver's braking would take the speed below the lowest safe speed of a steep bank;
#: never (the command clipped at <= 0); always (the plan's command as solved). Module docstring, "Brake release".
BRAKE_RELEASE_FRICTION_LIMIT = 'friction_limit'
BRAKE_RELEASE_NEVER = 'never'
BRAKE_RELEASE_ALWAYS = 'always'
BRAKE_RELEASE_MODES = (BRAKE_RELEASE_FRICTION_LIMIT, BRAKE_RELEASE_NEVER, BRAKE_RELEASE_ALWAYS)


def min_time_limit(n_stages: int) -> float:
    """Smallest useful solver time limit [s] at ``n_stages``: below it Clarabel may not finish a normal solve
    and every cycle ends in the maximum-braking fallback."""
    return TIME_LIMIT_FLOOR_S + TIME_LIMIT_PER_STAGE_S * n_stages


@dataclass(frozen=True)
class PlannerSettings:
    """Solver and formulation settings.

    Attributes:
        tie_break_weight: epsilon of the quadratic tie-break (per (m g)^2), > 0 and < 1.
        slack_weight: exact-penalty weight of the constraint slacks (per m g and per stage; multiplied by
            max(1, 1 m / mean stage spacing) because the constraint multipliers grow like 1 / spacing), > 0.
        slack_tolerance: largest slack [m g] still reported as OPTIMAL.
        binding_tolerance: constraint margin [m g] below which a constraint is reported binding.
        time_limit: Clarabel time limit per solve [s], or None: no wall-clock limit (``max_iter`` is the
            budget, deterministic).
        max_iter: Clarabel iteration limit.
        fallback_tolerance: largest constraint violation [m g] of a fallback candidate still taken as feasible
            (module docstring, "Failure handling"); it covers the solver's accuracy on a binding constraint and
            the interpolation of a shifted plan.
        shift_max_cycles: cycles without a solve after which the stored plan is no longer shifted.
        correction_deadband: a solved plan's command |F1 - B| at stage 0 below this [m g] is reported as exactly 0
            (``correction`` 0, ``target_force`` B): the interior-point solution carries a residual of about
            1e-7 m g where no intervention is needed; 1e-4 m g (1.5 N for a 1500 kg car) is below the
            resolution of any brake actuator, so "no intervention" is an exact 0 downstream.
        brake_release: when a solved plan's command may release the driver's brake (a positive correction), one of
            :data:`BRAKE_RELEASE_MODES` (module docstring, "Brake release").

    Each value must be finite and within :attr:`LIMITS` (inclusive, lower bounds exclusive where 0).
    :func:`min_time_limit` is the time limit a node needs at N stages for the solver to finish.
    """

    tie_break_weight: float = 0.05
    slack_weight: float = 100.0
    slack_tolerance: float = 1e-5
    binding_tolerance: float = 2e-3
    time_limit: float | None = 0.05
    max_iter: int = 100
    fallback_tolerance: float = 5e-3
    shift_max_cycles: int = 20
    correction_deadband: float = 1e-4
    brake_release: str = BRAKE_RELEASE_FRICTION_LIMIT

    #: name -> (lo, hi): the floats must be > 0 and <= hi (tie_break_weight < 1), max_iter in [1, hi]
    LIMITS = {
        'tie_break_weight': (0.0, 1.0),
        'slack_weight': (0.0, 1e6),
        'slack_tolerance': (0.0, 1.0),
        'binding_tolerance': (0.0, 1.0),
        'time_limit': (0.0, MAX_TIME_LIMIT_S),
        'max_iter': (1, MAX_SOLVER_ITER),
        'fallback_tolerance': (0.0, 1.0),
        'shift_max_cycles': (1, MAX_SHIFT_CYCLES),
        'correction_deadband': (0.0, 0.01),
    }

    def __post_init__(self):
        for name in (
            'tie_break_weight',
            'slack_weight',
            'slack_tolerance',
            'binding_tolerance',
            'time_limit',
            'fallback_tolerance',
            'correction_deadband',
        ):
            value = getattr(self, name)
            if name == 'time_limit' and value is None:
                continue
            hi = self.LIMITS[name][1]
            if (
                isinstance(value, bool)
                or not isinstance(value, (int, float))
                or not math.isfinite(value)
                or not 0.0 < value <= hi
            ):
                raise PlannerInputError(
                    f'planner setting {name!r} must be a finite number in (0, {hi:g}], got {value!r}'
                )
        if self.tie_break_weight >= 1.0:
            raise PlannerInputError(f"planner setting 'tie_break_weight' must be < 1, got {self.tie_break_weight}")
        if (
            isinstance(self.max_iter, bool)
            or not isinstance(self.max_iter, int)
            or not 1 <= self.max_iter <= MAX_SOLVER_ITER
        ):
            raise PlannerInputError(
                f"planner setting 'max_iter' must be an integer in [1, {MAX_SOLVER_ITER}], got {self.max_iter!r}"
            )
        cycles = self.shift_max_cycles
        if isinstance(cycles, bool) or not isinstance(cycles, int) or not 1 <= cycles <= MAX_SHIFT_CYCLES:
            raise PlannerInputError(
                f"planner setting 'shift_max_cycles' must be an integer in [1, {MAX_SHIFT_CYCLES}], got {cycles!r}"
            )
        if not isinstance(self.brake_release, str) or self.brake_release not in BRAKE_RELEASE_MODES:
            raise PlannerInputError(
                f"planner setting 'brake_release' must be one of {BRAKE_RELEASE_MODES}, got {self.brake_release!r}"
            )


@dataclass(frozen=True)
class PlanTimings:
    """Wall-clock seconds of the parts of one cycle (``build`` is the one-time solver construction,
    ``fallback`` the candidate rollouts and checks of a fallback, 0 when the solve succeeded)."""

    build: float
    stages: float
    coefficients: float
    assembly: float
    solve: float
    fallback: float = 0.0

    @property
    def cycle(self) -> float:
        """stages + coefficients + assembly + solve + fallback [s]."""
        return self.stages + self.coefficients + self.assembly + self.solve + self.fallback


@dataclass(frozen=True)
class PlanResult:
    """Result of one planning cycle; arrays have shape (N,).

    Attributes:
        status: see :class:`PlanStatus`.
        l: distance of each stage from the vehicle (centre of mass path) [m].
        s: reference-line coordinate of each stage [m].
        v: planned speed [m/s]; v_dot: planned d|v|/dt [m/s^2].
        F1: planned longitudinal tire force [N]; F1_minus_B: intervention F1 - B [N] (< 0: brake more; B per
            stage as the plan sees it, module docstring "Stopping").
        correction: F1_minus_B[0] [N], the command to apply now (exactly 0 within
            ``PlannerSettings.correction_deadband``, and for a brake release that ``brake_release`` withholds).
        target_force: B[0] + correction [N] (F1[0] outside the deadband).
        binding: per stage 'friction', the name of a wheel whose load is ~0, or 'none'.
        max_slack: largest constraint slack [N] (0 when all safety constraints hold; a shifted or constant
            fallback: its largest violation; NaN for maximum braking; below v_min at stage 0: the largest violation
            of the driver's rollout).
        solver_status: Clarabel status name ('not_solved' below v_min at stage 0); iterations: Clarabel
            iterations.
        timings: see :class:`PlanTimings`.
        message: human-readable diagnostic ('' when OPTIMAL).
        prediction: the state stage 0 stands for, predicted at the actuation delay (distance 0 without one).
        fallback: which plan this is when the solve did not finish: 'shifted', 'constant', 'least_violation'
            or 'max_braking' (module docstring), 'none' for the solver's own plan.
        release: the brake release the command contains [N]: ``correction`` when positive, else 0.
        release_binding: what the release keeps: 'friction' or the name of a wheel whose load the driver's command
            would make negative; :data:`RELEASE_MIN_SPEED` for a release that keeps the speed above the lowest
            safe speed; 'driver_command_feasible' for a release that ``brake_release='always'`` lets
            through although the driver's command is feasible; '' without a release.
        adherence: the mu of each stage and its source (map, estimate, default) as :meth:`BrakingPlanner.plan`
            chose them (before the friction utilisation); None from :meth:`BrakingPlanner.solve`, whose caller
            chose them.
    """

    status: PlanStatus
    l: np.ndarray
    s: np.ndarray
    v: np.ndarray
    v_dot: np.ndarray
    F1: np.ndarray
    F1_minus_B: np.ndarray
    correction: float
    target_force: float
    binding: tuple[str, ...]
    max_slack: float
    solver_status: str
    iterations: int
    timings: PlanTimings
    message: str = field(default='')
    prediction: PredictedState = field(default=PredictedState(0.0, 0.0, 0.0))
    fallback: str = FALLBACK_NONE
    release: float = 0.0
    release_binding: str = ''
    adherence: StageAdherence | None = None

    @property
    def ok(self) -> bool:
        """True when the plan satisfies every safety constraint (status OPTIMAL)."""
        return self.status is PlanStatus.OPTIMAL


def _newtons(value: float) -> str:
    """A force [N] for a message, to 1 N: a value that rounds to zero is '0', never '-0'."""
    text = f'{value:.0f}'
    return '0' if text == '-0' else text


def _check_finite_array(name: str, value, n: int) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise PlannerInputError(f'{name} must be a scalar or have shape ({n},), got {arr.shape}')
    if not np.isfinite(arr).all():
        raise PlannerInputError(f'{name} contains NaN or inf')
    return arr


class _Socp:
    """One Clarabel problem of fixed sparsity for N stages: the hard problem, or with slacks (``soft``).

    Variables (blocks of N): v^2 (scaled), v_dot (scaled), t >= |F1 - B| and, when soft, sigma.
    Rows (Clarabel form A x + s = b, s in K): zero cone [v^2_0; continuity (N-1)]; nonnegative cone
    [t - (F1 - B) (N); t + (F1 - B) (N); loads (+ sigma) (4N); v^2 (N); (sigma (N))]; one 3-D
    second-order cone per stage (mu F3 (+ sigma), F1, F2). All in scaled units (module docstring).
    """

    def __init__(self, n: int, soft: bool, weight: float, settings: PlannerSettings):
        self.n, self.soft, self.weight, self.settings = n, soft, weight, settings
        self.n_blocks = 4 if soft else 3
        self._build_structure()

    def _build_structure(self) -> None:
        n, soft = self.n, self.soft
        k = np.arange(n)
        km = np.arange(n - 1)
        self.n_vars = self.n_blocks * n
        self.n_zero = n
        self.n_nonneg = (2 + _N_WHEELS + 1 + int(soft)) * n
        self.nn0 = self.n_zero
        self.soc0 = self.n_zero + self.n_nonneg
        self.n_rows = self.soc0 + 3 * n
        Q, D, T = (b * n + k for b in (_Q, _D, _T))
        S = _S * n + k
        rows, cols, self.slices = [], [], {}
        count = [0]

        def add(name, r, c):
            r, c = np.broadcast_arrays(np.asarray(r), np.asarray(c))
            rows.append(r.ravel())
            cols.append(c.ravel())
            self.slices[name] = slice(count[0], count[0] + r.size)
            count[0] += r.size

        add('q0', 0, Q[0])  # v^2_0 = v0^2
        rc = 1 + km  # continuity
        add('cont_next', rc, Q[km + 1])
        add('cont_prev', rc, Q[km])
        add('cont_d0', rc, D[km])
        add('cont_d1', rc, D[km + 1])
        rp, rm = self.nn0 + k, self.nn0 + n + k  # t - (F1 - B) >= 0, t + (F1 - B) >= 0
        add('epi_p_q', rp, Q)
        add('epi_p_d', rp, D)
        add('epi_p_t', rp, T)
        add('epi_m_q', rm, Q)
        add('epi_m_d', rm, D)
        add('epi_m_t', rm, T)
        rl = self.nn0 + 2 * n + _N_WHEELS * k[:, None] + np.arange(_N_WHEELS)  # loads (+ sigma) >= 0
        add('load_q', rl, Q[:, None])
        add('load_d', rl, D[:, None])
        if soft:
            add('load_s', rl, S[:, None])
        add('q_nonneg', self.nn0 + (2 + _N_WHEELS) * n + k, Q)  # v^2 >= 0
        if soft:
            add('s_nonneg', self.nn0 + (3 + _N_WHEELS) * n + k, S)  # sigma >= 0
        rs = self.soc0 + 3 * k  # (mu F3 (+ sigma), F1, F2) in SOC
        add('soc0_q', rs, Q)
        add('soc0_d', rs, D)
        if soft:
            add('soc0_s', rs, S)
        add('soc1_q', rs + 1, Q)
        add('soc1_d', rs + 1, D)
        add('soc2_q', rs + 2, Q)
        add('soc2_d', rs + 2, D)
        rows, cols = np.concatenate(rows), np.concatenate(cols)
        self.A, self.perm = _csc_with_permutation(rows, cols, (self.n_rows, self.n_vars))
        self.a_vals = np.empty(rows.size)
        sl, a = self.slices, self.a_vals
        for name, value in (
            ('q0', 1.0),
            ('cont_next', 1.0),
            ('cont_prev', -1.0),
            ('epi_p_t', -1.0),
            ('epi_m_t', -1.0),
            ('q_nonneg', -1.0),
            ('load_s', -1.0),
            ('s_nonneg', -1.0),
            ('soc0_s', -1.0),
        ):
            if name in sl:
                a[sl[name]] = value  # constant entries, set once
        # P (upper triangle): the tie-break (eps/2) w (F1 - B)^2 couples v^2_k and v_dot_k of each stage.
        self.P, self.p_perm = _csc_with_permutation(
            np.concatenate([Q, Q, D]), np.concatenate([Q, D, D]), (self.n_vars, self.n_vars)
        )
        self.p_vals = np.empty(3 * n)
        self.cones = [
            clarabel.ZeroConeT(self.n_zero),
            clarabel.NonnegativeConeT(self.n_nonneg),
            *[clarabel.SecondOrderConeT(3) for _ in range(n)],
        ]
        self.b = np.zeros(self.n_rows)
        self.q = np.zeros(self.n_vars)

    def new_solver(self, mass: float, mu: float) -> None:
        """Construct the Clarabel solver once, with neutral data (flat road at rest, ``mu`` at every stage)."""
        n = self.n
        F = np.zeros((n, 3, 3))
        F[:, F1, VDOT] = mass
        F[:, F3, CONST] = self.weight
        loads = np.zeros((n, _N_WHEELS, 3))
        loads[:, :, CONST] = self.weight / _N_WHEELS
        dummy = StageCoefficients(
            F=F, K_N=np.zeros((n, 2, 3)), loads=loads, rates=np.ones((n, 2)), mu=np.full(n, mu), weight=1.0
        )
        self.fill(dummy, np.linspace(0.0, 1.0, n), 0.0, np.zeros(n), np.zeros(n, bool))
        self.A.data[:] = self.a_vals[self.perm]
        self.P.data[:] = self.p_vals[self.p_perm]
        self.solver = clarabel.DefaultSolver(
            self.P, self.q, self.A, self.b, self.cones, _clarabel_settings(self.settings)
        )
        if not self.solver.is_data_update_allowed():  # pragma: no cover - depends on clarabel settings
            raise RuntimeError('clarabel: data updates are not allowed with these settings')

    def fill(self, coeffs: StageCoefficients, l: np.ndarray, v0: float, B: np.ndarray, stopped: np.ndarray) -> None:
        """Write this cycle's A values (structure order), b, q and P values; the continuity into a ``stopped``
        stage takes that stage's v_dot only (module docstring, "Stopping")."""
        n, W = self.n, self.weight
        mu = coeffs.mu
        sl, a = self.slices, self.a_vals
        scale_q = _V2_SCALE / W
        scale_d = GRAVITY / W
        aF = coeffs.F[:, :, V2] * scale_q  # (N, 3) per scaled v^2
        bF = coeffs.F[:, :, VDOT] * scale_d  # (N, 3) per scaled v_dot
        cF = coeffs.F[:, :, CONST] / W
        dl = np.diff(l)
        cont = GRAVITY * dl / _V2_SCALE
        into_stop = stopped[1:]
        a[sl['cont_d0']] = np.where(into_stop, 0.0, -cont)
        a[sl['cont_d1']] = np.where(into_stop, -2.0 * cont, -cont)
        a[sl['epi_p_q']] = aF[:, F1]
        a[sl['epi_p_d']] = bF[:, F1]
        a[sl['epi_m_q']] = -aF[:, F1]
        a[sl['epi_m_d']] = -bF[:, F1]
        a[sl['load_q']] = (coeffs.loads[:, :, V2] * -scale_q).ravel()
        a[sl['load_d']] = (coeffs.loads[:, :, VDOT] * -scale_d).ravel()
        a[sl['soc0_q']] = -mu * aF[:, F3]
        a[sl['soc0_d']] = -mu * bF[:, F3]
        a[sl['soc1_q']] = -aF[:, F1]
        a[sl['soc1_d']] = -bF[:, F1]
        a[sl['soc2_q']] = -aF[:, F2]
        a[sl['soc2_d']] = -bF[:, F2]
        cu = cF[:, F1] - B / W  # F1 - B = aF1 q + bF1 d + cu (scaled)
        b = self.b
        b[0] = v0 * v0 / _V2_SCALE
        nn0 = self.nn0
        b[nn0 : nn0 + n] = -cu
        b[nn0 + n : nn0 + 2 * n] = cu
        b[nn0 + 2 * n : nn0 + (2 + _N_WHEELS) * n] = (coeffs.loads[:, :, CONST] / W).ravel()
        b[self.soc0 :: 3] = mu * cF[:, F3]
        b[self.soc0 + 1 :: 3] = cF[:, F1]
        b[self.soc0 + 2 :: 3] = cF[:, F2]
        mean_dl = l[-1] / (n - 1) if l[-1] > 0.0 else 1.0
        w = np.zeros(n)
        w[:-1] += 0.5 * dl / mean_dl
        w[1:] += 0.5 * dl / mean_dl
        ew = self.settings.tie_break_weight * w
        q = self.q
        q[_Q * n : (_Q + 1) * n] = ew * cu * aF[:, F1]
        q[_D * n : (_D + 1) * n] = ew * cu * bF[:, F1]
        q[_T * n : (_T + 1) * n] = w
        if self.soft:
            q[_S * n : (_S + 1) * n] = self.settings.slack_weight * max(1.0, 1.0 / mean_dl)
        self.p_vals[:] = np.concatenate([ew * aF[:, F1] ** 2, ew * aF[:, F1] * bF[:, F1], ew * bF[:, F1] ** 2])

    def solve(self, coeffs, l, v0, B, stopped):
        """Fill, update and solve; returns (solution, assembly seconds, solve seconds)."""
        t0 = time.perf_counter()
        self.fill(coeffs, l, v0, B, stopped)
        self.solver.update(A=self.a_vals[self.perm], b=self.b, q=self.q, P=self.p_vals[self.p_perm])
        t1 = time.perf_counter()
        sol = self.solver.solve()
        return sol, t1 - t0, time.perf_counter() - t1

    def slack(self, x: np.ndarray) -> np.ndarray:
        n = self.n
        return np.maximum(x[_S * n : (_S + 1) * n], 0.0) if self.soft else np.zeros(n)


def _csc_with_permutation(rows, cols, shape) -> tuple[sp.csc_matrix, np.ndarray]:
    """CSC matrix of the structure and the permutation taking values in (rows, cols) order to CSC order."""
    nnz = rows.size
    ids = sp.csc_matrix((np.arange(1, nnz + 1, dtype=float), (rows, cols)), shape=shape)
    ids.sort_indices()
    if ids.nnz != nnz:  # pragma: no cover - structural bug guard
        raise RuntimeError('planner: duplicate entries in the problem structure')
    return ids, (ids.data - 1.0).astype(np.intp)


def _clarabel_settings(settings: PlannerSettings) -> clarabel.DefaultSettings:
    st = clarabel.DefaultSettings()
    st.verbose = False
    st.presolve_enable = False  # data updates need presolve, chordal decomposition and dropzeros off
    st.chordal_decomposition_enable = False
    st.input_sparse_dropzeros = False
    # Measured on this problem (N = 100, U-turn): Ruiz equilibration doubles the iteration count
    # (the problem is already scaled: v^2 in (10 m/s)^2, v_dot in g, forces in m g) and iterative
    # refinement doubles the time per iteration without changing the solution beyond 1e-7.
    st.equilibrate_enable = False
    st.iterative_refinement_enable = False
    st.direct_solve_method = 'qdldl'
    st.time_limit = math.inf if settings.time_limit is None else float(settings.time_limit)
    st.max_iter = int(settings.max_iter)
    return st


class BrakingPlanner:
    """The predictive-braking SOCP for a fixed number of stages, built once and re-solved each cycle.

    Args:
        vehicle: vehicle parameters (mu included).
        stage_config: stage layout (horizon, N, lane following mode).
        settings: solver settings.
        road_model: 'nonplanar' (the road's surface) or 'planar' (``road.planar()``, the
            paper's comparison) for :meth:`plan`.
        margins: friction utilisation and actuation delay (module docstring); default none (the paper's
            formulation).
        adherence: how each stage's mu is chosen from the road's stated friction, a live estimate and a default
            (:mod:`~nonplanar_safety.adherence`); default ``vehicle.mu`` wherever the road states none.

    Typical use per cycle: ``result = planner.plan(road, s0, y0, theta_s, v0, driver_force)``.

    Stateful: the solvers are warm, and the last solved plan is kept for the shifted fallback (module
    docstring); call :meth:`reset` when the cycles stop following each other (a new drive, a pause).
    """

    def __init__(
        self,
        vehicle: VehicleParams,
        stage_config: StageConfig | None = None,
        settings: PlannerSettings | None = None,
        road_model: str = 'nonplanar',
        margins: SafetyMargins | None = None,
        adherence: AdherencePolicy | None = None,
    ):
        t0 = time.perf_counter()
        self.vehicle = vehicle
        self.adherence = adherence if adherence is not None else AdherencePolicy(vehicle.mu)
        if not isinstance(self.adherence, AdherencePolicy):
            raise PlannerInputError(f'adherence must be AdherencePolicy, got {adherence!r}')
        self.margins = margins if margins is not None else PAPER_MARGINS
        if not isinstance(self.margins, SafetyMargins):
            raise PlannerInputError(f'margins must be SafetyMargins, got {margins!r}')
        self.stage_config = stage_config if stage_config is not None else StageConfig()
        self.settings = settings if settings is not None else PlannerSettings()
        if road_model not in ROAD_MODELS:
            raise PlannerInputError(f'road_model must be one of {ROAD_MODELS}, got {road_model!r}')
        self.road_model = road_model
        self._surface_cache: tuple[int, Surface] | None = None
        self.n = n = self.stage_config.n_stages
        self._weight = vehicle.mass * GRAVITY
        # The hard problem is solved every cycle; the soft one (same data, plus slacks) only when the
        # hard one is infeasible. Both are built once here.
        self._hard = _Socp(n, False, self._weight, self.settings)
        self._soft = _Socp(n, True, self._weight, self.settings)
        self._hard.new_solver(vehicle.mass, vehicle.mu)
        self._soft.new_solver(vehicle.mass, vehicle.mu)
        self.build_time = time.perf_counter() - t0
        self._stored: _StoredPlan | None = None

    def reset(self) -> None:
        """Forget the stored plan: the next fallback cannot shift it."""
        self._stored = None

    # ----------------------------------------------------------------- API
    def _surface(self, road: Surface) -> Surface:
        if self.road_model == 'nonplanar':
            return road
        if self._surface_cache is None or self._surface_cache[0] != id(road):
            self._surface_cache = (id(road), select_surface(road, self.road_model))
        return self._surface_cache[1]

    def plan(
        self,
        road: Surface,
        s0: float,
        y0: float,
        theta_s: float,
        v0: float,
        driver_force=0.0,
        accel: float = 0.0,
        estimate: AdherenceEstimate | None = None,
    ) -> PlanResult:
        """One full cycle: stages from the state, coefficients, assembly and solve.

        Args:
            road: the road surface (the planar model is derived from it when
                ``road_model='planar'``).
            s0, y0 [m], theta_s [rad]: vehicle pose on the road; v0 [m/s] >= 0: speed.
            driver_force: B, the driver's nominal F1 [N] (scalar or (N,)); 0 = coasting.
            accel: the measured longitudinal acceleration [m/s^2] (e.g.
                :func:`~nonplanar_safety.margins.longitudinal_acceleration`), used only with an actuation delay:
                the plan starts at the state predicted that far ahead, the reference-line s advanced by the
                predicted distance (lane following: ds/dl = 1 on a straight lane centre, within |kappa y| on a
                curve, a few mm for the 2-3 m of a prediction).
            estimate: a live adherence estimate (:class:`~nonplanar_safety.adherence.AdherenceEstimate`) or None;
                each stage's mu is :func:`~nonplanar_safety.adherence.resolve_adherence` of the road's stated
                friction over the stage's cell, this estimate (its distance counted along s from ``s0``) and the
                planner's default; :attr:`PlanResult.adherence` keeps them.

        Raises:
            PlannerInputError, StageError, LimitsError, MarginsError: invalid input.
        """
        self._check_v0(v0)
        s_vehicle = s0
        prediction = PredictedState(0.0, float(v0), 0.0)
        if self.margins.actuation_delay > 0.0:
            prediction = predict_state(float(v0), float(accel), self.margins.actuation_delay)
            s0, v0 = s0 + prediction.distance, prediction.speed
        t0 = time.perf_counter()
        stages = build_stages(road, s0, y0, theta_s, self.stage_config)
        lo, hi = station_cells(stages.s)
        adherence = resolve_adherence(road.friction(lo, hi, stages.y), stages.s - s_vehicle, self.adherence, estimate)
        t1 = time.perf_counter()
        coeffs = _stage_coefficients(
            self._surface(road),
            self.vehicle,
            stages.s,
            stages.y,
            stages.theta_s,
            stages.beta,
            stages.kappa_s,
            stages.kappa_beta,
            adherence.mu,
        )
        t2 = time.perf_counter()
        result = self.solve(stages, coeffs, v0, driver_force, _stage_time=t1 - t0, _coeff_time=t2 - t1)
        return replace(result, prediction=prediction, adherence=adherence)

    @staticmethod
    def _check_v0(v0) -> float:
        try:
            v0 = float(v0)
        except (TypeError, ValueError) as exc:
            raise PlannerInputError(f'v0 must be a number, got {v0!r}') from exc
        if not math.isfinite(v0) or v0 < 0.0:
            raise PlannerInputError(f'v0 must be finite and >= 0 [m/s], got {v0!r}')
        if v0 > MAX_SPEED:
            raise PlannerInputError(f'v0 = {v0:.3g} m/s is above the plausible maximum of {MAX_SPEED} m/s')
        return v0

    def solve(
        self,
        stages: Stages,
        coeffs: StageCoefficients,
        v0: float,
        driver_force=0.0,
        *,
        _stage_time: float = 0.0,
        _coeff_time: float = 0.0,
    ) -> PlanResult:
        """Update the problem data for these stages and coefficients and solve (see module docstring).

        Raises:
            PlannerInputError: v0 < 0 or non-finite, driver force non-finite or mis-shaped,
                or stages/coefficients not of length N, or a non-finite coefficient.
        """
        n = self.n
        v0 = self._check_v0(v0)
        if coeffs.n_stages != n or stages.n_stages != n:
            raise PlannerInputError(
                f'stages/coefficients must have N = {n} stages, got {stages.n_stages} and {coeffs.n_stages}'
            )
        B = _check_finite_array('driver_force', driver_force, n)
        for name in ('F', 'loads', 'rates'):
            if not np.isfinite(getattr(coeffs, name)).all():
                raise PlannerInputError(f'coefficients.{name} contains NaN or inf')
        if np.any(coeffs.rates[:, 0] <= 0.0):
            raise PlannerInputError('coefficients.rates: the stages must advance along s (s_dot / v > 0)')
        s = np.asarray(stages.s, float)
        if np.any(np.diff(s) < 0.0):
            raise PlannerInputError('stages.s must be non-decreasing')
        t0 = time.perf_counter()
        l = path_length(s, coeffs.rates[:, 0])
        t_path = time.perf_counter() - t0
        if self.margins.friction_utilisation < 1.0:
            coeffs = replace(coeffs, mu=coeffs.mu * self.margins.friction_utilisation)
        B_plan, stopped = self._driver_until_stop(coeffs, l, v0, B)
        # Lowest safe speed: the window's roots only where some stage cannot be held at rest (v_min > 0).
        window = None if holds_at_standstill(coeffs).all() else steady_state_window(coeffs, v_cap=MAX_SPEED)
        v_min = np.zeros(n) if window is None else window.v_min
        if window is not None and v0 < v_min[0] - MIN_SPEED_TOLERANCE:
            timings = PlanTimings(self.build_time, _stage_time, _coeff_time, t_path, 0.0)
            return self._below_min_speed(coeffs, s, l, v0, B, B_plan, window, timings)
        problem = self._hard
        sol, t_asm, t_solve = problem.solve(coeffs, l, v0, B_plan, stopped)
        iterations = int(sol.iterations)
        if sol.status in _INFEASIBLE:
            problem = self._soft
            sol, t_asm2, t_solve2 = problem.solve(coeffs, l, v0, B_plan, stopped)
            t_asm, t_solve, iterations = t_asm + t_asm2, t_solve + t_solve2, iterations + int(sol.iterations)
        timings = PlanTimings(
            build=self.build_time,
            stages=_stage_time,
            coefficients=_coeff_time,
            assembly=t_path + t_asm,
            solve=t_solve,
        )
        status_name = str(sol.status).split('.')[-1]
        if sol.status in (clarabel.SolverStatus.Solved, clarabel.SolverStatus.AlmostSolved):
            result = self._result(problem, sol, coeffs, s, l, v0, B, B_plan, timings, status_name, iterations, v_min)
            self._stored = _StoredPlan(s=result.s, u=result.F1_minus_B, max_slack=result.max_slack)
            return result
        status = PlanStatus.TIME_LIMIT if sol.status == clarabel.SolverStatus.MaxTime else PlanStatus.SOLVER_FAILED
        return self._fallback(status, coeffs, s, l, v0, B, timings, status_name, iterations)

    @staticmethod
    def _driver_until_stop(coeffs, l, v0, B) -> tuple[np.ndarray, np.ndarray]:
        """The driver's force per stage as the plan sees it, and the stages at which the driver's braking alone has
        stopped the car (module docstring, "Stopping"): B until the driver-only rollout stops; at the first stopped
        stage j the force of the deceleration that stops it there, v_dot_j = -v^2_{j-1} / (2 (l_j - l_{j-1}));
        after it the holding force (F1 at v = 0, v_dot = 0). At v0 = 0 stage 0 counts as stopped when the driver's
        braking keeps the car at rest."""
        driver = rollout(coeffs, l, v0, B, np.zeros_like(B))
        stopped = driver.stopped[0].copy()
        if not np.isfinite(driver.violation[0]) or not stopped.any():  # no stop (or no rollout): B throughout
            return B, np.zeros(B.shape, bool)
        if v0 == 0.0 and stopped.size > 1 and stopped[1]:
            stopped[0] = True
        hold = coeffs.F[:, F1, CONST]
        B_plan = np.where(stopped, hold, B)
        j = int(np.argmax(stopped))
        if j > 0:
            stop_decel = -driver.q[0, j - 1] / (2.0 * (l[j] - l[j - 1]))
            B_plan[j] = hold[j] + coeffs.F[j, F1, VDOT] * stop_decel
        return B_plan, stopped

    # ----------------------------------------------------------------- results
    def _result(self, problem, sol, coeffs, s, l, v0, B, B_plan, timings, status_name, iterations, v_min) -> PlanResult:
        n, W = self.n, self._weight
        x = np.asarray(sol.x)
        q = np.maximum(x[_Q * n : (_Q + 1) * n] * _V2_SCALE, 0.0)
        q[0] = v0 * v0
        d = x[_D * n : (_D + 1) * n] * GRAVITY
        slack = problem.slack(x)
        basis = np.stack([q, d, np.ones(n)], -1)
        forces = np.einsum('kij,kj->ki', coeffs.F, basis)
        loads = np.einsum('kij,kj->ki', coeffs.loads, basis)
        binding = self._binding(coeffs.mu, forces, loads)
        max_slack = float(slack.max()) if n else 0.0
        soft = max_slack > self.settings.slack_tolerance
        status = PlanStatus.SOFT_FALLBACK if soft else PlanStatus.OPTIMAL
        message = ''
        if soft:
            worst = int(np.argmax(slack))
            message = (
                f'infeasible start: safety constraints violated by up to {max_slack * W:.0f} N '
                f'(stage {worst}, l = {l[worst]:.1f} m); best achievable braking returned'
            )
        elif problem.soft:
            message = 'hard problem reported infeasible; the soft solution violates no constraint beyond tolerance'
        elif status_name != 'Solved':
            message = f'clarabel status {status_name} (reduced accuracy)'
        F1v = forces[:, F1]
        correction = float(F1v[0] - B_plan[0])
        if abs(correction) < self.settings.correction_deadband * W:
            correction = 0.0
        release_binding = ''
        v_plan = np.sqrt(q)
        under = np.flatnonzero(v_plan < v_min - MIN_SPEED_TOLERANCE)
        if soft and correction < 0.0 and under.size:
            # Lowest safe speed (2): the best achievable braking would brake the car into the slide.
            k = int(under[0])
            status = PlanStatus.BELOW_MIN_SPEED
            message = (
                f'below the lowest safe speed ahead: the best achievable braking ({_newtons(correction)} N now) '
                f'would take the speed to {v_plan[k]:.2f} m/s at stage {k} (s = {s[k]:.1f} m), below its lowest '
                f'safe speed v_min = {v_min[k]:.2f} m/s, where the car slides down the slope; the constraints are '
                f'violated by up to {max_slack * W:.0f} N either way; no extra braking (zero correction)'
            )
            correction = 0.0
        elif correction > 0.0:
            slide = self._driver_slide(coeffs, l, v0, B_plan, v_min)
            correction, release_binding, note = self._limit_release(correction, coeffs, v0, float(B_plan[0]), slide)
            message = f'{message}; {note}' if message else note
        return PlanResult(
            status=status,
            l=l,
            s=s.copy(),
            v=v_plan,
            v_dot=d,
            F1=F1v,
            F1_minus_B=F1v - B_plan,
            correction=correction,
            target_force=float(B_plan[0] + correction),
            binding=binding,
            max_slack=max_slack * W,
            solver_status=status_name,
            iterations=iterations,
            timings=timings,
            message=message,
            release=max(correction, 0.0),
            release_binding=release_binding if correction > 0.0 else '',
        )

    def _driver_limit(self, coeffs: StageCoefficients, v0: float, b0: float) -> str:
        """The constraint the driver's command F1 = ``b0`` violates at stage 0 (v = v0, v_dot from the F1 row)
        by more than ``binding_tolerance``: 'friction', a wheel name, or '' when it is feasible."""
        row = coeffs.F[0, F1]
        q0 = v0 * v0
        d0 = (b0 - row[V2] * q0 - row[CONST]) / row[VDOT]
        forces, loads = (x[0, 0] for x in evaluate(coeffs, np.array([[q0]]), np.array([[d0]])))
        tol = self.settings.binding_tolerance * self._weight
        if math.hypot(forces[F1], forces[F2]) - float(coeffs.mu[0]) * forces[F3] > tol:
            return BINDING_FRICTION
        wheel = int(np.argmin(loads))
        return WHEEL_NAMES[wheel] if loads[wheel] < -tol else ''

    def _limit_release(
        self, correction: float, coeffs, v0: float, b0: float, slide: str = ''
    ) -> tuple[float, str, str]:
        """Apply ``brake_release`` to a positive correction: (correction, what it keeps, diagnostic note).
        ``slide`` (:meth:`_driver_slide`) says where the driver's braking would take the speed below v_min."""
        mode = self.settings.brake_release
        limit = self._driver_limit(coeffs, v0, b0)
        amount = _newtons(correction)
        if limit and mode != BRAKE_RELEASE_NEVER:
            what = 'the friction cone' if limit == BINDING_FRICTION else f'wheel load {limit} >= 0'
            note = (
                f"brake release of {amount} N: the driver's braking violates {what} at the current state; "
                f'released to keep grip (brake_release={mode})'
            )
            return correction, limit, note
        if mode == BRAKE_RELEASE_ALWAYS:
            note = (
                f"brake release of {amount} N although the driver's command is within the limits (brake_release={mode})"
            )
            return correction, 'driver_command_feasible', note
        driver_braking = max(-b0, 0.0)
        if slide and mode == BRAKE_RELEASE_FRICTION_LIMIT and driver_braking > 0.0:
            # Lowest safe speed (3): release the driver's braking, never more (no driving force).
            kept = min(correction, driver_braking)
            note = (
                f"brake release of {_newtons(kept)} N: the driver's braking would take the speed below the lowest "
                f'safe speed ({slide}); released to keep the speed in the safe window (brake_release={mode})'
            )
            return kept, RELEASE_MIN_SPEED, note
        why = 'brake_release=never' if limit else "the driver's command is within the limits"
        return 0.0, '', f'planned brake release of {amount} N withheld ({why}): zero correction'

    @staticmethod
    def _driver_slide(coeffs, l, v0: float, B_plan, v_min) -> str:
        """Where the driver's own rollout (no correction) falls below the lowest safe speed ``v_min`` (N,) [m/s]:
        a short description of the first such stage, or '' when it never does."""
        if not np.any(v_min > MIN_SPEED_TOLERANCE):
            return ''
        driver = rollout(coeffs, l, v0, B_plan, np.zeros_like(B_plan))
        if not np.isfinite(driver.violation[0]):
            return ''
        v = np.sqrt(driver.q[0])
        under = np.flatnonzero(v < v_min - MIN_SPEED_TOLERANCE)
        if not under.size:
            return ''
        k = int(under[0])
        return f'{v[k]:.2f} m/s at l = {l[k]:.1f} m, v_min = {v_min[k]:.2f} m/s'

    def _below_min_speed(self, coeffs, s, l, v0, B, B_plan, window, timings) -> PlanResult:
        """Lowest safe speed (1) of the module docstring: v0 below v_min at stage 0; zero correction, the driver's
        rollout as the profile, no solve."""
        driver = rollout(coeffs, l, v0, B_plan, np.zeros_like(B_plan))
        q, d = driver.q[0], driver.d[0]
        forces, loads = (x[0] for x in evaluate(coeffs, q[None], d[None]))
        v_min, which = float(window.v_min[0]), window.binding_min[0]
        what = 'the friction cone' if which == BINDING_FRICTION else f'wheel load {which} >= 0'
        message = (
            f'below the lowest safe speed: v = {v0:.2f} m/s < v_min = {v_min:.2f} m/s ({what} holds only above it: '
            'the slope is too steep for mu at this speed and the car slides down it); a brake-only function cannot '
            'raise the speed and more braking deepens the slide: no extra braking (zero correction)'
        )
        F1v = forces[:, F1]
        return PlanResult(
            status=PlanStatus.BELOW_MIN_SPEED,
            l=l,
            s=s.copy(),
            v=np.sqrt(q),
            v_dot=d,
            F1=F1v,
            F1_minus_B=F1v - B_plan,
            correction=0.0,
            target_force=float(B[0]),
            binding=self._binding(coeffs.mu, forces, loads),
            max_slack=float(driver.violation[0]),
            solver_status='not_solved',
            iterations=0,
            timings=timings,
            message=message,
        )

    def _binding(self, mu: np.ndarray, forces: np.ndarray, loads: np.ndarray) -> tuple[str, ...]:
        tol = self.settings.binding_tolerance * self._weight
        friction_margin = mu * forces[:, F3] - np.hypot(forces[:, F1], forces[:, F2])
        wheel = np.argmin(loads, axis=1)
        min_load = loads[np.arange(loads.shape[0]), wheel]
        return tuple(
            BINDING_FRICTION if fm <= tol else (WHEEL_NAMES[w] if ml <= tol else BINDING_NONE)
            for fm, w, ml in zip(friction_margin, wheel, min_load, strict=True)
        )

    def _fallback(self, status, coeffs, s, l, v0, B, timings, status_name, iterations) -> PlanResult:
        """The graded fallback of the module docstring: shifted plan, gentlest feasible constant braking, least
        violating constant braking, maximum braking."""
        t0 = time.perf_counter()
        W = self._weight
        tol = self.settings.fallback_tolerance * W
        stored = self._stored
        if stored is not None:
            stored = replace(stored, age=stored.age + 1)
            if stored.age > self.settings.shift_max_cycles or s[0] > stored.s[-1]:
                stored = None
            self._stored = stored
        head = f'clarabel status {status_name}'
        if stored is not None:
            base = shift_plan(stored.s, stored.u, s, W)
            allowed = tol + (stored.max_slack if math.isfinite(stored.max_slack) else 0.0)
            shifted = gentlest_constant(coeffs, l, v0, B, allowed, base)
            if shifted.feasible:
                u = base - shifted.braking
                return self._fallback_result(
                    status, FALLBACK_SHIFTED, shifted.plan, u, coeffs, s, l, B, timings, time.perf_counter() - t0,
                    status_name, iterations,
                    f'{head}: shifted-plan fallback (the last solved plan, {stored.age} cycle(s) old, from the '
                    f'current state, with {_newtons(shifted.braking)} N of extra braking; largest violation '
                    f'{_newtons(shifted.plan.violation[0])} N)',
                )  # fmt: skip
        choice = gentlest_constant(coeffs, l, v0, B, tol)
        if not choice.maximum:
            u = np.zeros(self.n) - choice.braking  # 0 - 0 = +0.0: a zero correction is exactly 0
            if choice.feasible:
                kind, what = FALLBACK_CONSTANT, 'constant-braking fallback (the least feasible'
            else:
                kind, what = FALLBACK_LEAST_VIOLATION, 'least-violation fallback (none is feasible; the least violating'
            return self._fallback_result(
                status, kind, choice.plan, u, coeffs, s, l, B, timings, time.perf_counter() - t0,
                status_name, iterations,
                f'{head}: {what} of {choice.candidates} constant extra braking levels checked, '
                f'{_newtons(choice.braking)} N; largest violation {_newtons(choice.plan.violation[0])} N)',
            )  # fmt: skip
        n, m = self.n, self.vehicle.mass
        f1_max = -max_braking_force(coeffs, v0)
        no_grip = ': the lateral force takes the whole friction cone, none is left for braking' if f1_max == 0 else ''
        decel = -f1_max / m
        q = np.maximum(v0 * v0 - 2.0 * decel * l, 0.0)
        F1v = np.minimum(f1_max, B)  # never less braking than the driver asks
        return PlanResult(
            status=status,
            l=l,
            s=s.copy(),
            v=np.sqrt(q),
            v_dot=np.where(q > 0.0, -decel, 0.0),
            F1=F1v,
            F1_minus_B=F1v - B,
            correction=float(F1v[0] - B[0]),
            target_force=float(F1v[0]),
            binding=(BINDING_NONE,) * n,
            max_slack=float('nan'),
            solver_status=status_name,
            iterations=iterations,
            timings=replace(timings, fallback=time.perf_counter() - t0),
            message=f'{head}: maximum-braking fallback (F1 = {_newtons(f1_max)} N{no_grip}; no shifted or '
            'constant-braking plan is feasible, the largest braking violates least)',
            fallback=FALLBACK_MAX_BRAKING,
        )

    def _fallback_result(
        self, status, kind, plan, u, coeffs, s, l, B, timings, t_fallback, status_name, iterations, message
    ) -> PlanResult:
        """PlanResult of a rolled-out candidate (M = 1): F1 - B is the candidate's u where the car moves."""
        forces, loads = (x[0] for x in evaluate(coeffs, plan.q, plan.d))
        F1v = forces[:, F1]
        F1_minus_B = np.where(plan.stopped[0], F1v - B, u)
        F1_minus_B[0] = u[0]  # the command: exactly the candidate's (an exact 0 stays 0)
        return PlanResult(
            status=status,
            l=l,
            s=s.copy(),
            v=np.sqrt(plan.q[0]),
            v_dot=plan.d[0],
            F1=F1_minus_B + B,
            F1_minus_B=F1_minus_B,
            correction=float(u[0]),
            target_force=float(B[0] + u[0]),
            binding=self._binding(coeffs.mu, forces, loads),
            max_slack=float(plan.violation[0]),
            solver_status=status_name,
            iterations=iterations,
            timings=replace(timings, fallback=t_fallback),
            message=message,
            fallback=kind,
        )


@dataclass(frozen=True)
class _StoredPlan:
    """The last solved plan, for the shifted fallback: stations s [m], F1 - B [N], its max_slack [N] and the
    number of cycles since it was solved."""

    s: np.ndarray
    u: np.ndarray
    max_slack: float
    age: int = 0
