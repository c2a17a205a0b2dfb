"""Vehicle parameters and the load-transfer model shared by the safety constraints and the EBD.

One implementation of the wheel-load model (paper eq. 12, after Rucco et al. 2014) lives
here; the operating limits, the EBD estimator and the simulator's checks all call it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .road.surface import GRAVITY
from .schema import ParamSchema, field_meta

__all__ = [
    'VehicleParams',
    'VehicleParamsError',
    'SPEED_CAP',
    'MAX_DRAG_FRACTION',
    'MAX_LIFT_FRACTION',
    'MAX_DOWNFORCE_FRACTION',
    'WHEEL_NAMES',
    'FL',
    'FR',
    'RL',
    'RR',
    'load_transfer_matrix',
    'wheel_loads',
]

#: Wheel order used everywhere (arrays of four loads, JointState names).
WHEEL_NAMES = ('fl', 'fr', 'rl', 'rr')
FL, FR, RL, RR = range(4)


class VehicleParamsError(ValueError):
    """Raised for an invalid or malformed vehicle parameter set; the message names the field."""


#: Highest speed the aerodynamic coefficients are checked at [m/s]: the planner's largest accepted speed
#: (``nonplanar_safety.planner.MAX_SPEED``, 540 km/h).
SPEED_CAP = 150.0
#: Aerodynamic forces at SPEED_CAP allowed, as fractions of the weight m g: drag up to twice the weight, net lift
#: (lift_coefficient < 0) up to 0.9 of it (the wheels keep a tenth of the weight: no lift-off), downforce up to ten
#: times it (racing cars reach about 3 m g at 300 km/h, which is 10 m g at SPEED_CAP).
MAX_DRAG_FRACTION = 2.0
MAX_LIFT_FRACTION = 0.9
MAX_DOWNFORCE_FRACTION = 10.0
_MASS_MAX = 50_000.0
#: c [N s^2/m^2] for which c SPEED_CAP^2 is the weight of the heaviest vehicle allowed
_AERO_HI = _MASS_MAX * GRAVITY / SPEED_CAP**2
_DRAG_WHY = f'drag at {SPEED_CAP:g} m/s <= {MAX_DRAG_FRACTION:g} x the weight m g'
_LIFT_WHY = (
    f'at {SPEED_CAP:g} m/s: lift (< 0) <= {MAX_LIFT_FRACTION:g} x the weight m g, downforce <= '
    f'{MAX_DOWNFORCE_FRACTION:g} x it'
)


@dataclass(frozen=True)
class VehicleParams(ParamSchema, error=VehicleParamsError, owner='vehicle'):
    """Rigid-body vehicle parameters (SI units), validated on construction.

    Defaults are a mid-size passenger car. Every field must be finite and within its physical range
    (:meth:`limits`, reason in :meth:`range_reasons`); drag, lift and downforce at :data:`SPEED_CAP` are bounded
    by fractions of the weight.
    """

    mass: float = field(
        default=1500.0, metadata=field_meta('', 100.0, _MASS_MAX, 'a small car to a loaded truck')
    )  #: [kg]
    #: I1 about body x [kg m^2]
    inertia_roll: float = field(default=500.0, metadata=field_meta('', 10.0, 1e6, 'a small car to a loaded truck'))
    #: I2 about body y [kg m^2]
    inertia_pitch: float = field(default=2000.0, metadata=field_meta('', 10.0, 1e6, 'a small car to a loaded truck'))
    #: I3 about body z [kg m^2]
    inertia_yaw: float = field(default=2200.0, metadata=field_meta('', 10.0, 1e6, 'a small car to a loaded truck'))
    l_front: float = field(
        default=1.2, metadata=field_meta('', 0.1, 10.0, 'wheelbases up to 20 m')
    )  #: CoM to front axle [m]
    l_rear: float = field(
        default=1.5, metadata=field_meta('', 0.1, 10.0, 'wheelbases up to 20 m')
    )  #: CoM to rear axle [m]
    half_track_front: float = field(default=0.8, metadata=field_meta('', 0.2, 1.5, 'vehicles up to 3 m wide'))  #: [m]
    half_track_rear: float = field(default=0.8, metadata=field_meta('', 0.2, 1.5, 'vehicles up to 3 m wide'))  #: [m]
    #: CoM height above the road [m]
    com_height: float = field(default=0.55, metadata=field_meta('', 0.0, 5.0, 'up to a high-loaded truck'))
    #: F_drag = c v^2 [N s^2/m^2]; 0 disables
    drag_coefficient: float = field(default=0.0, metadata=field_meta('', 0.0, _AERO_HI * MAX_DRAG_FRACTION, _DRAG_WHY))
    #: downforce = c v^2 [N s^2/m^2] (< 0: lift); 0 disables
    lift_coefficient: float = field(
        default=0.0,
        metadata=field_meta('', -_AERO_HI * MAX_LIFT_FRACTION, _AERO_HI * MAX_DOWNFORCE_FRACTION, _LIFT_WHY),
    )
    mu: float = field(default=1.0, metadata=field_meta('', 0.01, 3.0, 'ice to racing slicks'))  #: road adherence [1]

    def _check_relations(self) -> None:
        """Drag, lift and downforce at SPEED_CAP within their fractions of the weight."""
        weight = self.mass * GRAVITY
        cap2 = SPEED_CAP**2
        if self.drag_coefficient * cap2 > MAX_DRAG_FRACTION * weight:
            raise VehicleParamsError(
                f"vehicle parameter 'drag_coefficient' {self.drag_coefficient:g} N s^2/m^2 gives "
                f'{self.drag_coefficient * cap2:.4g} N of drag at {SPEED_CAP:g} m/s: more than '
                f'{MAX_DRAG_FRACTION:g} x the weight {weight:.4g} N (mass {self.mass:g} kg)'
            )
        if -self.lift_coefficient * cap2 > MAX_LIFT_FRACTION * weight:
            raise VehicleParamsError(
                f"vehicle parameter 'lift_coefficient' {self.lift_coefficient:g} N s^2/m^2 gives "
                f'{-self.lift_coefficient * cap2:.4g} N of lift at {SPEED_CAP:g} m/s: more than '
                f'{MAX_LIFT_FRACTION:g} x the weight {weight:.4g} N (mass {self.mass:g} kg)'
            )
        if self.lift_coefficient * cap2 > MAX_DOWNFORCE_FRACTION * weight:
            raise VehicleParamsError(
                f"vehicle parameter 'lift_coefficient' {self.lift_coefficient:g} N s^2/m^2 gives "
                f'{self.lift_coefficient * cap2:.4g} N of downforce at {SPEED_CAP:g} m/s: more than '
                f'{MAX_DOWNFORCE_FRACTION:g} x the weight {weight:.4g} N (mass {self.mass:g} kg)'
            )

    @property
    def wheelbase(self) -> float:
        """l_front + l_rear [m]."""
        return self.l_front + self.l_rear

    @classmethod
    def from_yaml(cls, path: str | Path, **overrides: Any) -> VehicleParams:
        """Load from a YAML file holding the fields at top level or under a ``vehicle:`` key."""
        data = cls.read_yaml(path)
        if isinstance(data, Mapping) and 'vehicle' in data:
            data = data['vehicle']
        return cls.from_mapping(data, **overrides)

    def to_dict(self) -> dict[str, float]:
        return dataclasses.asdict(self)


def load_transfer_matrix(params: VehicleParams) -> np.ndarray:
    """Matrix A (4x3) with [N_fl, N_fr, N_rl, N_rr] = A @ [F3, K1N, K2N].

    F3 [N] is the net tire normal force, K1N, K2N [N m] the roll and pitch moments
    about the centre of mass produced by the tire normal forces alone (ISO axes:
    roll positive right-side down, pitch positive nose down), i.e. paper eq. (11)
    ``K1N = K1 - F2 h``, ``K2N = K2 + F1 h``.

    Deviation from the printed paper (eq. 12): it writes N_fl = N_f + delta t_f
    with N_f = (F3 l_r - K2N) / (l_f + l_r) the *axle* load, which makes the four
    loads sum to 2 F3. Each wheel takes half its axle load: N_fl = N_f / 2 + delta t_f.
    With that, sum(N) = F3, roll moment sum(N_i y_i) = K1N and pitch moment
    -sum(N_i x_i) = K2N hold exactly, and the rollover threshold on flat ground is
    the classical a_y = g t / h.
    """
    L = params.wheelbase
    tf, tr = params.half_track_front, params.half_track_rear
    roll = 1.0 / (2.0 * (tf**2 + tr**2))
    front = np.array([params.l_rear / L, 0.0, -1.0 / L])
    rear = np.array([params.l_front / L, 0.0, 1.0 / L])
    delta = np.array([0.0, roll, 0.0])
    return np.stack(
        [
            0.5 * front + tf * delta,  # fl
            0.5 * front - tf * delta,  # fr
            0.5 * rear + tr * delta,  # rl
            0.5 * rear - tr * delta,  # rr
        ]
    )


def wheel_loads(params: VehicleParams, F3, K1N, K2N) -> np.ndarray:
    """Four wheel normal loads [N], shape ``broadcast(F3, K1N, K2N).shape + (4,)``.

    Linear in its inputs, so passing the coefficient arrays of an affine expression
    (e.g. the v^2 coefficients of F3, K1N, K2N) returns the coefficients of the loads.
    """
    r = np.stack(np.broadcast_arrays(np.asarray(F3, float), np.asarray(K1N, float), np.asarray(K2N, float)), -1)
    return r @ load_transfer_matrix(params).T
