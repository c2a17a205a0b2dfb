"""Declared, validated node parameters, and the parameter specs several nodes share.

Every node describes its parameters once as a tuple of :class:`ParamSpec`. They are declared
with a ``ParameterDescriptor`` (description, range, read-only), and one set-parameters
callback validates a whole candidate configuration (range checks plus the node's own
``build`` function, e.g. constructing a frozen ``VehicleParams``). An invalid value is
refused with the reason and the node keeps its previous valid configuration.

Shared specs: :data:`HARDWARE_ID_PARAM` (every node), :data:`PEDAL_TIMEOUT_PARAM` and :data:`ODOM_TIMEOUT_PARAM`
(safety_node and ebd_node), and the vehicle parameters (:func:`vehicle_param_specs`, :func:`vehicle_from_values`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.parameter import Parameter

__all__ = [
    'ParamSpec',
    'ParameterSet',
    'check_delays',
    'type_name',
    'C_INT_MAX',
    'HARDWARE_ID_PARAM',
    'PEDAL_TIMEOUT_PARAM',
    'ODOM_TIMEOUT_PARAM',
    'shipped_config',
    'vehicle_param_specs',
    'vehicle_from_values',
]


@dataclass(frozen=True)
class ParamSpec:
    """One ROS parameter: name, default (fixes the type), description, optional range/choices."""

    name: str
    default: Any
    description: str
    lo: float | None = None
    hi: float | None = None
    choices: tuple[str, ...] | None = None
    read_only: bool = False

    def descriptor(self) -> ParameterDescriptor:
        d = ParameterDescriptor(name=self.name, description=self.description, read_only=self.read_only)
        if self.choices:
            d.additional_constraints = 'one of: ' + ', '.join(self.choices)
        if self.lo is not None or self.hi is not None:
            lo = self.lo if self.lo is not None else -1e300
            hi = self.hi if self.hi is not None else 1e300
            if isinstance(self.default, bool):
                pass
            elif isinstance(self.default, int):
                d.integer_range = [
                    IntegerRange(from_value=int(max(lo, -C_INT_MAX - 1)), to_value=int(min(hi, C_INT_MAX)), step=1)
                ]
            elif isinstance(self.default, float):
                d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]
        return d

    def check(self, value: Any) -> str | None:
        """Reason the value is invalid, or None: a type other than the default's (an int is accepted for a
        float), an integer outside the C int range of the libraries that take it (:data:`C_INT_MAX`), NaN, +-inf,
        outside [lo, hi], or not one of the choices."""
        expected = _kind(self.default)
        if _kind(value) != expected and not (expected is float and _kind(value) is int):
            return f'{self.name}: expected {_KIND_NAMES[expected]}, got {value!r} ({type(value).__name__})'
        if self.choices is not None and value not in self.choices:
            return f'{self.name}: {value!r} is not one of {", ".join(self.choices)}'
        items = value if expected is list else [value]
        for item in items:
            if isinstance(item, (int, float)) and not isinstance(item, bool):
                if isinstance(item, int) and expected is int and not -C_INT_MAX - 1 <= item <= C_INT_MAX:
                    return f'{self.name}: {item} is outside the integer range [{-C_INT_MAX - 1}, {C_INT_MAX}]'
                if not math.isfinite(item):
                    return f'{self.name}: must be a finite number, got {item}'
                if self.lo is not None and item < self.lo:
                    return f'{self.name}: {item} is below the minimum {self.lo:g}'
                if self.hi is not None and item > self.hi:
                    return f'{self.name}: {item} is above the maximum {self.hi:g}'
        return None


#: Largest integer parameter value: the C ``int`` that OSQP, Clarabel and rcl's integer ranges take.
C_INT_MAX = 2**31 - 1
_KIND_NAMES = {bool: 'a bool', int: 'an integer', float: 'a number', str: 'a string', list: 'a list'}


def _kind(value: Any) -> type | None:
    for kind in (bool, int, float, str):  # bool first: it is an int subclass
        if isinstance(value, kind):
            return kind
    if isinstance(value, (list, tuple)) or hasattr(value, 'tolist'):  # rclpy gives array('d') for double arrays
        return list
    return None


def type_name(value: Any) -> str:
    """The parameter type of ``value`` as a help text names it: 'bool', 'integer', 'number', 'string', 'list', or
    'value' for any other type."""
    return _KIND_NAMES.get(_kind(value), 'a value').split(' ', 1)[-1]


class ParameterSet:
    """Declares ``specs`` on ``node`` and keeps ``config = build(values)`` valid.

    ``build(values: dict) -> config`` must raise ``ValueError`` (or a subclass) with a clear
    message for an invalid combination; any other exception it raises also refuses the update, with the
    exception's type in the reason. ``on_change(config)`` runs after an accepted update; if it raises, the
    exception is logged as an ERROR, the parameters are set back to their previous values and ``on_change``
    runs again with the previous configuration, so the node never stays half-configured and the post-set
    callback never raises into rclpy (which would end the node).
    """

    def __init__(
        self,
        node,
        specs: Sequence[ParamSpec],
        build: Callable[[dict[str, Any]], Any],
        on_change: Callable[[Any], None] | None = None,
    ):
        self._node = node
        self._specs = {s.name: s for s in specs}
        self._build = build
        self._on_change = on_change
        for spec in specs:
            node.declare_parameter(spec.name, spec.default, spec.descriptor())
        self.values = {name: node.get_parameter(name).value for name in self._specs}
        problems = [r for name, v in self.values.items() if (r := self._specs[name].check(v))]
        if problems:
            raise ValueError('invalid parameters: ' + '; '.join(problems))
        self.config = build(dict(self.values))
        self._pending = None
        self._restoring = False
        node.add_on_set_parameters_callback(self._on_set)
        node.add_post_set_parameters_callback(self._post_set)

    def _on_set(self, params: list[Parameter]) -> SetParametersResult:
        if self._restoring:
            return SetParametersResult(successful=True)
        candidate = dict(self.values)
        for p in params:
            spec = self._specs.get(p.name)
            if spec is None:
                continue  # e.g. use_sim_time: handled by rclpy
            if p.type_ == Parameter.Type.NOT_SET:
                return SetParametersResult(successful=False, reason=f'{p.name}: cannot be undeclared')
            reason = spec.check(p.value)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
            candidate[p.name] = p.value
        try:
            config = self._build(dict(candidate))
        except (ValueError, TypeError, KeyError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        except Exception as exc:
            return SetParametersResult(successful=False, reason=f'{type(exc).__name__}: {exc}')
        self._pending = (candidate, config)
        return SetParametersResult(successful=True)

    def _post_set(self, params: list[Parameter]) -> None:
        if self._pending is None:
            return
        previous = (self.values, self.config)
        self.values, self.config = self._pending
        self._pending = None
        if self._on_change is None:
            return
        try:
            self._on_change(self.config)
        except Exception as exc:
            self._restore(previous, params, exc)

    def _restore(self, previous, params: list[Parameter], exc: Exception) -> None:
        """``on_change`` failed for an accepted update: back to ``previous`` (values, config), in the node's
        parameters too."""
        names = [p.name for p in params if p.name in self._specs]
        self._node.get_logger().error(
            f'parameter update ({", ".join(names)}) accepted but could not be applied: {type(exc).__name__}: {exc}; '
            'previous configuration restored'
        )
        self.values, self.config = previous
        try:
            self._on_change(self.config)
        except Exception as again:
            self._node.get_logger().error(f'restoring the previous configuration failed: {again!r}')
        # set back the values the node reports (re-enters _on_set, which accepts them as they are)
        self._restoring = True
        try:
            self._node.set_parameters([Parameter(n, value=self.values[n]) for n in names])
        finally:
            self._restoring = False


def check_delays(values: dict[str, Any], inputs: Sequence[str]) -> None:
    """Raise ValueError unless each input's ``<input>_delay`` is shorter than its ``<input>_timeout``: a sample
    that old is already stale, so the input would never be used."""
    for key in inputs:
        delay, timeout = values[f'{key}_delay'], values[f'{key}_timeout']
        if delay >= timeout:
            raise ValueError(
                f'{key}_delay: {delay:g} s must be shorter than {key}_timeout = {timeout:g} s '
                f'(a sample that old is already stale: the {key} would never be used)'
            )


#: The ``hardware_id`` parameter of every node: the ``hardware_id`` of its /diagnostics statuses. Read-only: the
#: identity of the unit a node runs for does not change while it runs.
HARDWARE_ID_PARAM = ParamSpec(
    'hardware_id',
    '',
    "hardware_id of the node's /diagnostics statuses ('' = '<hostname>:<node namespace>', e.g. 'ci-box:/ego')",
    read_only=True,
)


#: Input timeouts that safety_node and ebd_node share, each several periods of what real stacks publish plus the
#: tens of ms a Python publisher jitters. The pedal's is longer: a stale pedal drops the driver's brake (B = 0).
PEDAL_TIMEOUT_PARAM = ParamSpec(
    'pedal_timeout',
    0.5,
    'Brake pedal older than this is stale [s]; 0.5: 25-50 periods of a 50-100 Hz pedal/CAN signal, long '
    "because a stale pedal drops the driver's brake (B = 0)",
    lo=0.001,
    hi=60.0,
)
ODOM_TIMEOUT_PARAM = ParamSpec(
    'odom_timeout',
    0.2,
    'Odometry older than this is stale [s]; 0.2: 10-20 periods of 50-100 Hz odometry plus tens of ms of jitter',
    lo=0.001,
    hi=60.0,
)


# ----------------------------------------------------------------------------- shared vehicle parameters

_VEHICLE_DESCRIPTIONS = {
    'mass': 'Vehicle mass [kg]',
    'inertia_roll': 'Roll inertia I1 about body x [kg m^2]',
    'inertia_pitch': 'Pitch inertia I2 about body y [kg m^2]',
    'inertia_yaw': 'Yaw inertia I3 about body z [kg m^2]',
    'l_front': 'Centre of mass to front axle [m]',
    'l_rear': 'Centre of mass to rear axle [m]',
    'half_track_front': 'Half track width, front [m]',
    'half_track_rear': 'Half track width, rear [m]',
    'com_height': 'Centre-of-mass height above the road [m]',
    'drag_coefficient': 'Aerodynamic drag F = c v^2 [N s^2/m^2]; 0 disables',
    'lift_coefficient': 'Aerodynamic downforce F = c v^2 [N s^2/m^2] (< 0: lift); 0 disables',
    'mu': 'Road adherence (friction coefficient) [1]; safety_node plans with it where neither the road patch nor a '
    'confident friction estimate states one',
}


def shipped_config(package: str, name: str) -> str:
    """Path of ``config/<name>`` installed with ``package``."""
    from ament_index_python.packages import get_package_share_directory

    return f'{get_package_share_directory(package)}/config/{name}'


def vehicle_param_specs(prefix: str = 'vehicle.') -> tuple[ParamSpec, ...]:
    """One ParamSpec per VehicleParams field; defaults from the shipped config/vehicle.yaml, ranges from
    ``VehicleParams.limits()`` (the reason in the description); the limits that depend on the mass (drag, lift,
    downforce as fractions of the weight) are checked when VehicleParams is built.

    ``mu`` is declared without the prefix (it is the road's adherence, set per scenario).
    """
    from ..vehicle import VehicleParams

    defaults = VehicleParams.from_yaml(shipped_config('nonplanar_safety', 'vehicle.yaml'))
    limits, reasons = VehicleParams.limits(), VehicleParams.range_reasons()
    specs = []
    for name in VehicleParams.field_names():
        lo, hi = limits[name]
        full = ('' if name == 'mu' else prefix) + name
        description = f'{_VEHICLE_DESCRIPTIONS[name]}; range {lo:g}..{hi:g}: {reasons[name]}'
        specs.append(ParamSpec(full, getattr(defaults, name), description, lo, hi))
    return tuple(specs)


def vehicle_from_values(values: dict[str, Any], prefix: str = 'vehicle.'):
    """VehicleParams from declared parameter values (raises VehicleParamsError, a ValueError)."""
    from ..vehicle import VehicleParams

    return VehicleParams(
        **{n: values[('' if n == 'mu' else prefix) + n] for n in VehicleParams.field_names()},
    )
