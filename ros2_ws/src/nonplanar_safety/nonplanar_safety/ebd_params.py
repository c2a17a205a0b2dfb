"""Parameters of the electronic brakeforce distribution (EBD): one frozen, validated dataclass.

Field names are the parameter names everywhere (YAML keys, ROS parameters under the ``ebd.``
prefix, overrides by name), and every field carries a description with its unit in
``dataclasses.fields(EbdParams)[i].metadata['doc']`` (see :meth:`EbdParams.descriptions`) so that
a node can declare its parameters with descriptors from one schema.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from nonplanar_safety.vehicle import WHEEL_NAMES

__all__ = ['EbdParams', 'EbdParamsError']


class EbdParamsError(ValueError):
    """Raised for an invalid or malformed EBD parameter set; the message names the field."""


def _doc(text: str) -> dict[str, str]:
    return {'doc': text}


@dataclass(frozen=True)
class EbdParams:
    """EBD tuning and actuator data (SI units), validated on construction.

    Vehicle geometry, mass, inertia, aero coefficients and mu are *not* here: they come from
    :class:`nonplanar_safety.vehicle.VehicleParams`, shared with the safety constraints.
    """

    rolling_radius: float = field(default=0.31, metadata=_doc('effective rolling radius r [m]; brake torque = |F_x| r'))
    torque_limits: tuple[float, float, float, float] = field(
        default=(3000.0, 3000.0, 1500.0, 1500.0),
        metadata=_doc('per-wheel brake actuator torque limit (fl, fr, rl, rr) [N m], >= 0'),
    )
    gyro_derivative_time_constant: float = field(
        default=0.04,
        metadata=_doc('time constant of the low-pass on the finite-difference gyro derivative [s]; 0 = unfiltered'),
    )
    max_sample_gap: float = field(
        default=0.25, metadata=_doc('IMU samples further apart than this reset the derivative filter [s]')
    )
    rear_not_above_front: bool = field(
        default=True,
        metadata=_doc('EBD rule (UN R13 / 71/320/EEC Annex II): rear axle adhesion utilisation <= front'),
    )
    rear_utilisation_margin: float = field(
        default=0.05,
        metadata=_doc('preferred split: rear utilisation = (1 - margin) x front; keeps it inside the rule [1], [0, 1)'),
    )
    weight_force: float = field(default=1.0, metadata=_doc('QP weight on the total force error (normalised) [1]'))
    weight_yaw_moment: float = field(
        default=1.0, metadata=_doc('QP weight on the yaw moment error (normalised) [1], >= 0')
    )
    weight_regularisation: float = field(
        default=1e-3,
        metadata=_doc('QP weight pulling the split towards load-proportional, in the free directions [1], > 0'),
    )
    saturation_force_tolerance: float = field(
        default=10.0, metadata=_doc('|achieved - requested| force above this flags saturation [N]')
    )
    saturation_moment_tolerance: float = field(
        default=10.0, metadata=_doc('|achieved - requested| yaw moment above this flags saturation [N m]')
    )
    osqp_eps_abs: float = field(default=1e-9, metadata=_doc('OSQP absolute tolerance (normalised units) [1]'))
    osqp_eps_rel: float = field(default=1e-9, metadata=_doc('OSQP relative tolerance [1]'))
    osqp_max_iter: int = field(default=10000, metadata=_doc('OSQP iteration limit [1]; reaching it -> fallback'))
    osqp_time_limit: float = field(default=0.0, metadata=_doc('OSQP time limit [s]; 0 disables'))
    osqp_polishing: bool = field(
        default=False, metadata=_doc('OSQP polishing (off: prints on every solve in osqp 1.1.3, osqp/osqp#785)')
    )
    osqp_warm_starting: bool = field(default=True, metadata=_doc('OSQP warm start from the previous solution'))

    def __post_init__(self):
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            default = f.default
            if isinstance(default, bool):
                if not isinstance(value, bool):
                    raise EbdParamsError(f'EBD parameter {f.name!r} must be a bool, got {value!r}')
            elif isinstance(default, int):
                if (
                    isinstance(value, bool)
                    or not isinstance(value, int)
                    and not (isinstance(value, float) and value.is_integer())
                ):
                    raise EbdParamsError(f'EBD parameter {f.name!r} must be an integer, got {value!r}')
                object.__setattr__(self, f.name, int(value))
            elif isinstance(default, tuple):
                if isinstance(value, (str, bytes)) or not hasattr(value, '__len__') or len(value) != len(default):
                    raise EbdParamsError(
                        f'EBD parameter {f.name!r} must be a sequence of {len(default)} numbers '
                        f'({", ".join(WHEEL_NAMES)}), got {value!r}'
                    )
                items = []
                for k, item in enumerate(value):
                    if isinstance(item, bool) or not isinstance(item, (int, float)) or not math.isfinite(item):
                        raise EbdParamsError(f'EBD parameter {f.name!r}[{k}] must be a finite number, got {item!r}')
                    items.append(float(item))
                object.__setattr__(self, f.name, tuple(items))
            else:
                if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                    raise EbdParamsError(f'EBD parameter {f.name!r} must be a finite number, got {value!r}')
                object.__setattr__(self, f.name, float(value))
        positive = (
            'rolling_radius',
            'max_sample_gap',
            'weight_force',
            'weight_regularisation',
            'saturation_force_tolerance',
            'saturation_moment_tolerance',
            'osqp_eps_abs',
        )
        for name in positive:
            if getattr(self, name) <= 0.0:
                raise EbdParamsError(f'EBD parameter {name!r} must be > 0, got {getattr(self, name)}')
        for name in ('gyro_derivative_time_constant', 'weight_yaw_moment', 'osqp_eps_rel', 'osqp_time_limit'):
            if getattr(self, name) < 0.0:
                raise EbdParamsError(f'EBD parameter {name!r} must be >= 0, got {getattr(self, name)}')
        if not 0.0 <= self.rear_utilisation_margin < 1.0:
            raise EbdParamsError(
                f"EBD parameter 'rear_utilisation_margin' must be in [0, 1), got {self.rear_utilisation_margin}"
            )
        if self.osqp_max_iter < 1:
            raise EbdParamsError(f"EBD parameter 'osqp_max_iter' must be >= 1, got {self.osqp_max_iter}")
        for k, limit in enumerate(self.torque_limits):
            if limit < 0.0:
                raise EbdParamsError(f"EBD parameter 'torque_limits'[{k}] ({WHEEL_NAMES[k]}) must be >= 0, got {limit}")

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in dataclasses.fields(cls))

    @classmethod
    def descriptions(cls) -> dict[str, str]:
        """Field name -> one-line description with unit (for ROS parameter descriptors)."""
        return {f.name: f.metadata['doc'] for f in dataclasses.fields(cls)}

    def replace(self, **overrides: Any) -> EbdParams:
        """A copy with fields overridden by name; unknown names raise :class:`EbdParamsError`."""
        unknown = set(overrides) - set(self.field_names())
        if unknown:
            raise EbdParamsError(f'unknown EBD parameter(s): {", ".join(sorted(unknown))}')
        return dataclasses.replace(self, **overrides)

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], **overrides: Any) -> EbdParams:
        """Build from a mapping (e.g. parsed YAML); missing fields take the defaults."""
        if not isinstance(data, Mapping):
            raise EbdParamsError(f'EBD parameters must be a mapping, got {type(data).__name__}')
        merged = dict(data)
        merged.update(overrides)
        return cls().replace(**merged)

    @classmethod
    def from_yaml(cls, path: str | Path, **overrides: Any) -> EbdParams:
        """Load from YAML.

        Accepted layouts: the fields at top level; under an ``ebd:`` key; or a ROS 2 parameter
        file ``<node>: {ros__parameters: {ebd: {...}}}`` (the shipped ``config/ebd.yaml``), where
        the node's other parameters sit beside ``ebd`` and are ignored here.
        """
        import yaml

        try:
            data = yaml.safe_load(Path(path).read_text())
        except (OSError, yaml.YAMLError) as exc:
            raise EbdParamsError(f'cannot read EBD parameter file {path}: {exc}') from exc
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
