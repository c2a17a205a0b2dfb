"""Parameters of the electronic brakeforce distribution (EBD): one frozen, validated dataclass.

Field names are the parameter names everywhere (YAML keys, ROS parameters under the ``ebd.``
prefix, overrides by name), and every field carries a description with its unit in
``dataclasses.fields(EbdParams)[i].metadata['doc']`` (see :meth:`EbdParams.descriptions`) and, for the
numbers, its inclusive physical range in ``metadata['range']`` with the reason in ``metadata['why']`` (see
:meth:`EbdParams.limits`), checked on construction, so that a node can declare its parameters with
descriptors and ranges from one schema.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from nonplanar_safety.schema import ParamSchema, field_meta
from nonplanar_safety.vehicle import WHEEL_NAMES

__all__ = ['EbdParams', 'EbdParamsError']


class EbdParamsError(ValueError):
    """Raised for an invalid or malformed EBD parameter set; the message names the field."""


_WEIGHT_WHY = 'normalised weights; ratios beyond about 1e12 leave the QP ill-conditioned'
#: OSQP on the 4-variable allocation QP: 0.26-0.8 us per iteration (osqp 1.1.3, this machine), so the iteration
#: limit keeps a solve that runs to it below about 0.1 s (ten 100 Hz IMU periods).
OSQP_MAX_ITER = 100_000


@dataclass(frozen=True)
class EbdParams(ParamSchema, error=EbdParamsError, owner='EBD'):
    """EBD tuning and actuator data (SI units), validated on construction.

    Vehicle geometry, mass, inertia, aero coefficients and mu are *not* here: they come from
    :class:`nonplanar_safety.vehicle.VehicleParams`, shared with the safety constraints.
    """

    rolling_radius: float = field(
        default=0.31,
        metadata=field_meta(
            'effective rolling radius r [m]; brake torque = |F_x| r (+ the wheel_inertia term)',
            0.1,
            1.0,
            'a small car tyre to a truck tyre',
        ),
    )
    wheel_inertia: float = field(
        default=1.2,
        metadata=field_meta(
            'spin inertia I_w of one wheel with its brake disc [kg m^2]: a braking wheel gets I_w a / r more '
            'torque to decelerate its spin with the car (a = the deceleration the allocated force gives); 0 = off',
            0.0,
            50.0,
            'up to a truck wheel (about 20 kg m^2) with margin',
        ),
    )
    torque_limits: tuple[float, float, float, float] = field(
        default=(3000.0, 3000.0, 1500.0, 1500.0),
        metadata=field_meta(
            'per-wheel brake actuator torque limit (fl, fr, rl, rr) [N m], >= 0',
            0.0,
            50_000.0,
            'up to a truck wheel brake',
            labels=WHEEL_NAMES,
        ),
    )
    gyro_derivative_time_constant: float = field(
        default=0.04,
        metadata=field_meta(
            'time constant of the low-pass on the finite-difference gyro derivative [s]; 0 = unfiltered',
            0.0,
            1.0,
            'a longer one lags the load estimate behind the manoeuvre',
        ),
    )
    max_sample_gap: float = field(
        default=0.25,
        metadata=field_meta('IMU samples further apart than this reset the derivative filter [s]', 1e-3, 10.0),
    )
    rear_not_above_front: bool = field(
        default=True,
        metadata=field_meta('EBD rule (UN R13 / 71/320/EEC Annex II): rear axle adhesion utilisation <= front'),
    )
    rear_utilisation_margin: float = field(
        default=0.05,
        metadata=field_meta(
            'preferred split: rear utilisation = (1 - margin) x front; keeps it inside the rule [1]',
            0.0,
            0.5,
            'a larger margin gives up most of the rear brakes',
        ),
    )
    weight_force: float = field(
        default=1.0, metadata=field_meta('QP weight on the total force error (normalised) [1]', 1e-6, 1e6, _WEIGHT_WHY)
    )
    weight_yaw_moment: float = field(
        default=1.0,
        metadata=field_meta('QP weight on the yaw moment error (normalised) [1], >= 0', 0.0, 1e6, _WEIGHT_WHY),
    )
    weight_regularisation: float = field(
        default=1e-3,
        metadata=field_meta(
            'QP weight pulling the split towards load-proportional, in the free directions [1], > 0',
            1e-9,
            1e3,
            _WEIGHT_WHY,
        ),
    )
    saturation_force_tolerance: float = field(
        default=10.0, metadata=field_meta('|achieved - requested| force above this flags saturation [N]', 1e-3, 1e5)
    )
    saturation_moment_tolerance: float = field(
        default=10.0,
        metadata=field_meta('|achieved - requested| yaw moment above this flags saturation [N m]', 1e-3, 1e5),
    )
    osqp_eps_abs: float = field(
        default=1e-9, metadata=field_meta('OSQP absolute tolerance (normalised units) [1]', 1e-12, 1e-2)
    )
    osqp_eps_rel: float = field(default=1e-9, metadata=field_meta('OSQP relative tolerance [1]', 0.0, 1e-2))
    osqp_max_iter: int = field(
        default=10000,
        metadata=field_meta(
            'OSQP iteration limit [1]; reaching it -> fallback',
            1,
            OSQP_MAX_ITER,
            'a solve that runs to the limit stays below about 0.1 s',
        ),
    )
    osqp_time_limit: float = field(default=0.0, metadata=field_meta('OSQP time limit [s]; 0 disables', 0.0, 1.0))
    osqp_polishing: bool = field(
        default=False,
        metadata=field_meta('OSQP polishing (off: prints on every solve in osqp 1.1.3, osqp/osqp#785)'),
    )
    osqp_warm_starting: bool = field(default=True, metadata=field_meta('OSQP warm start from the previous solution'))

    @classmethod
    def from_yaml(cls, path: str | Path, **overrides: Any) -> EbdParams:
        """Load from YAML.

        Accepted layouts: the fields at top level; under an ``ebd:`` key; or a ROS 2 parameter
        file ``<node>: {ros__parameters: {ebd: {...}}}`` (the shipped ``config/ebd.yaml``), where
        the node's other parameters sit beside ``ebd`` and are ignored here.
        """
        data = cls.read_yaml(path)
        if data is None:
            data = {}
        if isinstance(data, Mapping):
            ros = [v['ros__parameters'] for v in data.values() if isinstance(v, Mapping) and 'ros__parameters' in v]
            if len(ros) > 1:
                raise EbdParamsError(f'{path}: more than one node section with ros__parameters')
            if ros:
                data = ros[0] if isinstance(ros[0], Mapping) else {}
                if 'ebd' not in data:
                    raise EbdParamsError(f'{path}: ros__parameters has no "ebd" section')
            if 'ebd' in data:
                data = data['ebd'] if data['ebd'] is not None else {}
        return cls.from_mapping(data, **overrides)

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d['torque_limits'] = list(self.torque_limits)
        return d
