"""What the planner keeps in reserve against the real car: a friction utilisation and the actuation delay.

The SOCP of :mod:`nonplanar_safety.planner` is exact for its model, and its guarantee is open loop: it
assumes that the car achieves the planned longitudinal force at once, and that the road gives the whole
friction cone. A car does neither:

* **Friction utilisation.** A tire's combined-slip limit is not the circle ||(F1, F2)|| <= mu F3 (the heavily
  loaded outer wheels of a braked turn give less, see below), the wheel loads are estimated, and a brake-force
  split that puts every wheel exactly at its limit does not exist at the edges of the cone. The planner
  therefore plans with ``friction_utilisation * mu``; when no plan keeps that reserve, its soft problem brakes
  for the least violation of the reduced cone (:mod:`nonplanar_safety.planner`). On a flat turn the speed limit
  scales like sqrt(mu), so 0.95 plans 2.5 % below the true limit; on a road banked against the turn the
  cross slope takes its share of the friction first and the same 0.95 costs more (10 % of the limit on the
  30 % off-camber U-turn at mu 0.4, 3.6 % at mu 0.8).
* **Actuation delay.** A brake actuator is a lag (about 100-150 ms, first order), and the planning cycle, the
  EBD and the sampling add their periods. A command computed from the state at t takes effect at about
  t + ``actuation_delay``; the planner plans from the state predicted for that instant
  (:func:`predict_state`), so the braking it asks for starts where the car will be, not where it was.

Both are properties of the vehicle and its actuators (:class:`SafetyMargins`), not of the solver. The defaults
are the shipped values (safety_node's parameters): a utilisation of 0.95 and a delay of 0.15 s. The simulator's
Magic Formula tire, measured: its peak falls with load (0.975 mu at 1.5 times the nominal load, 0.962 at 1.75),
and under combined slip a heavily loaded outer wheel's resultant reaches only 0.91-0.94 mu at half its lateral
capacity, while lightly loaded wheels lie above the circle (1.02-1.06 mu); the 5 % covers the loaded side of a
braked turn and the load estimate's error. The delay is 0.15 s: a first-order brake of 0.12 s (the middle of
the 0.1-0.15 s of hydraulic brakes) plus half a 20 Hz planning period. :data:`PAPER_MARGINS` is the paper's
formulation, without either.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .road.surface import GRAVITY

__all__ = [
    'MarginsError',
    'SafetyMargins',
    'PredictedState',
    'PAPER_MARGINS',
    'longitudinal_acceleration',
    'predict_state',
    'MAX_ACTUATION_DELAY_S',
    'MIN_FRICTION_UTILISATION',
]

#: Largest actuation delay [s]: beyond one second a prediction at constant acceleration is no longer a model
#: of a brake system, and the plan would start from a guess.
MAX_ACTUATION_DELAY_S = 1.0
#: Smallest friction utilisation: below half of the cone the planner would brake for roads that need none.
MIN_FRICTION_UTILISATION = 0.5
#: Largest |longitudinal acceleration| [m/s^2] a prediction takes: 3 g, beyond any tire (a larger value is a
#: sensor fault and is clipped, so a spike cannot move the predicted state by more than 3 g delay^2 / 2).
MAX_PREDICTION_ACCEL = 3.0 * GRAVITY


class MarginsError(ValueError):
    """Invalid margin or prediction input; the message names the field."""


@dataclass(frozen=True)
class SafetyMargins:
    """Reserve of the plan against the real car.

    Attributes:
        friction_utilisation: fraction of the road's mu the planner's friction cone uses, in
            [:data:`MIN_FRICTION_UTILISATION`, 1] (1: the full cone, the paper's formulation).
        actuation_delay: time [s] from the state a command is computed from to the instant it takes effect, in
            [0, :data:`MAX_ACTUATION_DELAY_S`] (0: no prediction, the paper's formulation).
    """

    friction_utilisation: float = 0.95
    actuation_delay: float = 0.15

    def __post_init__(self):
        for name, lo, hi in (
            ('friction_utilisation', MIN_FRICTION_UTILISATION, 1.0),
            ('actuation_delay', 0.0, MAX_ACTUATION_DELAY_S),
        ):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise MarginsError(f'{name} must be a finite number, got {value!r}')
            if not lo <= value <= hi:
                raise MarginsError(f'{name} must be in [{lo:g}, {hi:g}], got {value!r}')


@dataclass(frozen=True)
class PredictedState:
    """The vehicle state predicted ``delay`` seconds ahead along its path.

    Attributes:
        distance: distance travelled by the centre of mass [m] (>= 0).
        speed: predicted speed [m/s] (>= 0).
        delay: the prediction horizon [s].
    """

    distance: float
    speed: float
    delay: float


#: The paper's formulation: the full friction cone, no actuation delay.
PAPER_MARGINS = SafetyMargins(friction_utilisation=1.0, actuation_delay=0.0)


def longitudinal_acceleration(specific_force_body, R_world_body) -> float:
    """d v1 / dt [m/s^2] along body x from an accelerometer sample: the specific force plus gravity's component.

    Args:
        specific_force_body: (3,) accelerometer reading (proper acceleration) in the body frame [m/s^2].
        R_world_body: (3, 3) rotation whose columns are the body axes in the world frame (z up).

    The accelerometer measures a - g_vec, so a_x = f_x + g_vec . e1 = f_x - g e1_z. The centripetal term
    w3 v2 of body-frame kinematics is left out: the planner's speed is |v| and v2 is small in lane following.

    Raises:
        MarginsError: a non-finite or mis-shaped input.
    """
    f = np.asarray(specific_force_body, dtype=float)
    R = np.asarray(R_world_body, dtype=float)
    if f.shape != (3,) or R.shape != (3, 3):
        raise MarginsError(f'specific force must be (3,) and rotation (3, 3), got {f.shape} and {R.shape}')
    if not (np.isfinite(f).all() and np.isfinite(R).all()):
        raise MarginsError('specific force or rotation contains NaN or inf')
    return float(f[0] - GRAVITY * R[2, 0])


def predict_state(speed: float, accel: float, delay: float) -> PredictedState:
    """Distance and speed after ``delay`` [s] at constant acceleration ``accel`` [m/s^2] from ``speed`` [m/s].

    The car does not reverse: when it would stop within the delay, the prediction is the stopping point at
    zero speed. ``accel`` is clipped to +-:data:`MAX_PREDICTION_ACCEL`.

    Raises:
        MarginsError: a non-finite input, a negative speed or delay.
    """
    for name, value in (('speed', speed), ('accel', accel), ('delay', delay)):
        if not math.isfinite(value):
            raise MarginsError(f'{name} must be finite, got {value!r}')
    if speed < 0.0 or delay < 0.0:
        raise MarginsError(f'speed and delay must be >= 0, got {speed!r} and {delay!r}')
    a = min(max(accel, -MAX_PREDICTION_ACCEL), MAX_PREDICTION_ACCEL)
    v = speed + a * delay
    if v >= 0.0:
        return PredictedState(distance=(speed + v) * 0.5 * delay, speed=v, delay=delay)
    return PredictedState(distance=speed * speed / (-2.0 * a), speed=0.0, delay=delay)
