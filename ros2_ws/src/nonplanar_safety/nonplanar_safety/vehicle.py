"""Vehicle parameters and the load-transfer model shared by the safety constraints and the EBD.

One implementation of the wheel-load model (paper eq. 12, after Rucco et al. 2014) lives
here; the operating limits, the EBD estimator and the simulator's checks all call it.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    'VehicleParams',
    'VehicleParamsError',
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


@dataclass(frozen=True)
class VehicleParams:
    """Rigid-body vehicle parameters (SI units), validated on construction.

    Defaults are a mid-size passenger car.
    """

    mass: float = 1500.0  #: [kg]
    inertia_roll: float = 500.0  #: I1 about body x [kg m^2]
    inertia_pitch: float = 2000.0  #: I2 about body y [kg m^2]
    inertia_yaw: float = 2200.0  #: I3 about body z [kg m^2]
    l_front: float = 1.2  #: CoM to front axle [m]
    l_rear: float = 1.5  #: CoM to rear axle [m]
    half_track_front: float = 0.8  #: [m]
    half_track_rear: float = 0.8  #: [m]
    com_height: float = 0.55  #: CoM height above the road [m]
    drag_coefficient: float = 0.0  #: F_drag = c v^2 [N s^2/m^2]; 0 disables
    lift_coefficient: float = 0.0  #: downforce = c v^2 [N s^2/m^2]; 0 disables
    mu: float = 1.0  #: road adherence [1]

    _POSITIVE = (
        'mass',
        'inertia_roll',
        'inertia_pitch',
        'inertia_yaw',
        'l_front',
        'l_rear',
        'half_track_front',
        'half_track_rear',
    )

    def __post_init__(self):
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise VehicleParamsError(f'vehicle parameter {f.name!r} must be a number, got {value!r}')
            if not math.isfinite(value):
                raise VehicleParamsError(f'vehicle parameter {f.name!r} must be finite, got {value!r}')
            object.__setattr__(self, f.name, float(value))
        for name in self._POSITIVE:
            if getattr(self, name) <= 0.0:
                raise VehicleParamsError(f'vehicle parameter {name!r} must be > 0, got {getattr(self, name)}')
        for name in ('com_height', 'drag_coefficient'):
            if getattr(self, name) < 0.0:
                raise VehicleParamsError(f'vehicle parameter {name!r} must be >= 0, got {getattr(self, name)}')
        if not 0.0 < self.mu <= 3.0:
            raise VehicleParamsError(f"vehicle parameter 'mu' must be in (0, 3], got {self.mu}")

    @property
    def wheelbase(self) -> float:
        """l_front + l_rear [m]."""
        return self.l_front + self.l_rear

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in dataclasses.fields(cls))

    def replace(self, **overrides: Any) -> VehicleParams:
        """A copy with fields overridden by name; unknown names raise :class:`VehicleParamsError`."""
        unknown = set(overrides) - set(self.field_names())
        if unknown:
            raise VehicleParamsError(f'unknown vehicle parameter(s): {", ".join(sorted(unknown))}')
        return dataclasses.replace(self, **overrides)

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], **overrides: Any) -> VehicleParams:
        """Build from a mapping (e.g. parsed YAML); missing fields take the defaults."""
        if not isinstance(data, Mapping):
            raise VehicleParamsError(f'vehicle parameters must be a mapping, got {type(data).__name__}')
        merged = dict(data)
        merged.update(overrides)
        return cls().replace(**merged)

    @classmethod
    def from_yaml(cls, path: str | Path, **overrides: Any) -> VehicleParams:
        """Load from a YAML file holding the fields at top level or under a ``vehicle:`` key."""
        import yaml

        try:
            data = yaml.safe_load(Path(path).read_text())
        except (OSError, yaml.YAMLError) as exc:
            raise VehicleParamsError(f'cannot read vehicle file {path}: {exc}') from exc
        if isinstance(data, Mapping) and 'vehicle' in data:
            data = data['vehicle']
        return cls.from_mapping(data if data is not None else {}, **overrides)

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
