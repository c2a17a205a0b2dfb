"""Simulator-only parameters (tires, suspension, actuators, integration), validated once.

The rigid-body vehicle parameters (mass, inertias, geometry, drag, mu) are
:class:`nonplanar_safety.vehicle.VehicleParams`; this module adds only what the
simulator needs on top of them. All values SI. Per-corner tuples are ordered as
``nonplanar_safety.vehicle.WHEEL_NAMES`` = (fl, fr, rl, rr).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .sensors import MAX_SEED, SensorNoise

__all__ = [
    'SimParamsError',
    'TireParams',
    'SimParams',
    'load_sim_yaml',
    'MU_PROFILE_MAX',
    'MU_PROFILE_MAX_SEGMENTS',
    'TIRE_SCALE_RANGE',
    'MAX_BRAKE_TAU',
    'MAX_BRAKE_RATE',
    'check_number',
    'params_from_mapping',
]

#: Longest brake actuator lag accepted [s] (a slow hydraulic brake: ~0.1-0.2 s; beyond 1 s it is no actuator).
MAX_BRAKE_TAU = 1.0
#: Largest brake torque rate limit accepted [N m/s] (full torque in well under a millisecond).
MAX_BRAKE_RATE = 1e7

#: Largest road adherence a ``mu_profile`` segment may set [1] (the vehicle's mu range).
MU_PROFILE_MAX = 3.0
#: Most segments a ``mu_profile`` may have (each tire looks its station up every step).
MU_PROFILE_MAX_SEGMENTS = 100
#: Accepted range of the :meth:`TireParams.scaled` factors [1].
TIRE_SCALE_RANGE = (0.1, 10.0)


class SimParamsError(ValueError):
    """Invalid or malformed simulator parameters; the message names the field."""


def check_number(owner: str, name: str, value: Any) -> float:
    """``value`` as a float; SimParamsError naming ``owner`` and ``name`` unless a finite number (not a bool)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise SimParamsError(f'{owner} parameter {name!r} must be a number, got {value!r}')
    if not math.isfinite(value):
        raise SimParamsError(f'{owner} parameter {name!r} must be finite, got {value!r}')
    return float(value)


def params_from_mapping(cls, owner: str, data: Mapping[str, Any] | None, overrides: Mapping[str, Any]):
    """Frozen dataclass ``cls`` from ``data`` updated by ``overrides``; SimParamsError for a non-mapping or an
    unknown key (named, with ``owner``); the fields are checked by ``cls`` itself."""
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise SimParamsError(f'{owner} parameters must be a mapping, got {type(data).__name__}')
    merged = {**data, **overrides}
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = set(merged) - names
    if unknown:
        raise SimParamsError(f'unknown {owner} parameter(s): {", ".join(sorted(unknown))}')
    return cls(**merged)


@dataclass(frozen=True)
class TireParams:
    """Magic Formula coefficients (Pacejka, Tire and Vehicle Dynamics, 3rd ed., sec. 4.3.2).

    Camber, turn slip, shifts (S_H, S_V) and the aligning moment are not modelled.
    The peak friction coefficients p_Dx1, p_Dy1 are scaled by the road adherence
    ``VehicleParams.mu`` (so with p_D*1 = 1 the peak is mu at the nominal load).
    Pure slip: F = D sin(C atan(B k - E (B k - atan(B k)))), D = mu (p_D1 + p_D2 dfz) Fz,
    dfz = (Fz - Fz0)/Fz0; K_xk = Fz (p_Kx1 + p_Kx2 dfz) exp(p_Kx3 dfz);
    K_ya = p_Ky1 Fz0 sin(2 atan(Fz / (p_Ky2 Fz0))).
    Combined slip (cosine weighting): G_xa = cos(r_Cx1 atan(B_xa alpha)), B_xa = r_Bx1 cos(atan(r_Bx2 kappa));
    G_yk = cos(r_Cy1 atan(B_yk kappa)), B_yk = r_By1 cos(atan(r_By2 (alpha - r_By3))).
    """

    fz0: float = 4000.0  #: nominal load F_z0 [N]
    pCx1: float = 1.6
    pDx1: float = 1.0
    pDx2: float = -0.05
    pEx1: float = 0.0
    pEx2: float = 0.0
    pEx3: float = 0.0
    pEx4: float = 0.0
    pKx1: float = 20.0  #: K_xk / Fz at Fz0 [1]
    pKx2: float = 0.0
    pKx3: float = 0.0
    pCy1: float = 1.3
    pDy1: float = 1.0
    pDy2: float = -0.05
    pEy1: float = -0.5
    pEy2: float = 0.0
    pKy1: float = 15.0  #: K_ya max / Fz0 [1/rad]
    pKy2: float = 1.7
    rBx1: float = 12.0
    rBx2: float = 10.0
    rCx1: float = 1.0
    rBy1: float = 10.0
    rBy2: float = 8.0
    rBy3: float = 0.0
    rCy1: float = 1.0

    def __post_init__(self):
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, check_number('tire', f.name, getattr(self, f.name)))
        for name in ('fz0', 'pCx1', 'pDx1', 'pKx1', 'pCy1', 'pDy1', 'pKy1', 'pKy2', 'rBx1', 'rCx1', 'rBy1', 'rCy1'):
            if getattr(self, name) <= 0.0:
                raise SimParamsError(f'tire parameter {name!r} must be > 0, got {getattr(self, name)}')
        if self.pEx1 > 1.0 or self.pEy1 > 1.0:
            raise SimParamsError('tire parameters pEx1, pEy1 must be <= 1 (curvature factor E <= 1)')

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any] | None, **overrides: Any) -> TireParams:
        return params_from_mapping(cls, 'tire', data, overrides)

    def scaled(self, stiffness: float = 1.0, combined: float = 1.0) -> TireParams:
        """A tire that differs from this one in its slip stiffnesses and combined-slip behaviour, not in its peak.

        ``stiffness`` multiplies p_Kx1 and p_Ky1, i.e. the longitudinal slip stiffness K_xk and the cornering
        stiffness K_ya at every load; the peak forces mu (p_D1 + p_D2 dfz) Fz stay (p_Dx1, p_Dy1 are kept), so
        the true mu stays the road's mu and only the slip at which the peak is reached moves (B = K/(C D)).
        ``combined`` multiplies r_Bx1 and r_By1, the B factors of the combined-slip weighting functions: > 1
        makes a slip angle take more of the longitudinal force (and a longitudinal slip more of the lateral
        force), < 1 less. E.g. ``scaled(0.9, 0.9)``: a tire 10 % softer than the one the simulator ships.
        Both factors must lie in :data:`TIRE_SCALE_RANGE`; ``scaled()`` equals this tire.
        """
        lo, hi = TIRE_SCALE_RANGE
        for name, value in (('stiffness', stiffness), ('combined', combined)):
            factor = check_number('tire', name, value)
            if not lo <= factor <= hi:
                raise SimParamsError(f'tire scale factor {name!r} must be in [{lo:g}, {hi:g}], got {value!r}')
        return dataclasses.replace(
            self,
            pKx1=self.pKx1 * stiffness,
            pKy1=self.pKy1 * stiffness,
            rBx1=self.rBx1 * combined,
            rBy1=self.rBy1 * combined,
        )


_CORNER_FIELDS = ('suspension_stiffness', 'suspension_damping', 'brake_torque_max')


@dataclass(frozen=True)
class SimParams:
    """Simulator-only parameters (SI). Per-corner tuples are (fl, fr, rl, rr)."""

    dt: float = 0.001  #: default fixed integration step [s]
    wheel_radius: float = 0.31  #: effective rolling radius [m]
    wheel_inertia: float = 1.2  #: spin inertia of one wheel [kg m^2]
    suspension_stiffness: tuple = (35000.0, 35000.0, 35000.0, 35000.0)  #: [N/m] per corner
    suspension_damping: tuple = (3500.0, 3500.0, 3500.0, 3500.0)  #: [N s/m] per corner
    suspension_max_droop: float = 0.15  #: heave extension from the static position before the stop [m]
    brake_tau: float = 0.04  #: brake actuator first-order lag [s]
    brake_rate: float = 40000.0  #: brake torque rate limit [N m/s]
    brake_torque_max: tuple = (3000.0, 3000.0, 2000.0, 2000.0)  #: [N m] per corner
    slip_control: bool = True  #: per-wheel slip control (ABS-like) on the brake torque
    slip_target: float = 0.10  #: |kappa| the slip controller tracks once active [1]
    slip_on: float = 0.14  #: |kappa| at which the slip controller takes over [1]
    slip_kp: float = 20000.0  #: proportional gain [N m per unit slip]
    slip_ki: float = 400000.0  #: integral gain [N m/s per unit slip]
    steer_tau: float = 0.05  #: steering actuator first-order lag [s]
    steer_rate: float = 1.0  #: road-wheel steering rate limit [rad/s]
    steer_max: float = 0.6  #: road-wheel steering angle limit [rad]
    geometry_refresh_distance: float = 0.25  #: re-evaluate the road partials after moving this far [m]; 0: every step
    v_regularization: float = 0.5  #: speed below which slip denominators are held at this value [m/s]
    tires_enabled: bool = True  #: False: no tire forces at all (frictionless test mode)
    tire: TireParams = dataclasses.field(default_factory=TireParams)
    #: noise and bias of the sensor outputs (:class:`.sensors.SensorNoise`, or a mapping of its fields); 0 = off
    sensor_noise: SensorNoise = dataclasses.field(default_factory=SensorNoise)
    seed: int = 0  #: seed of the sensor noise generator (:class:`.sensors.SensorModel`), 0 .. 2**31 - 1
    #: road adherence by station: ((s_start, s_end, mu), ...) [m, m, 1]; on [s_start, s_end) a tire whose station
    #: is there has this mu instead of the vehicle's (see ``Simulator.mu_at``); () = the vehicle's mu everywhere
    mu_profile: tuple = ()

    _POSITIVE = (
        'dt',
        'wheel_radius',
        'wheel_inertia',
        'suspension_max_droop',
        'brake_tau',
        'brake_rate',
        'slip_target',
        'slip_on',
        'steer_tau',
        'steer_rate',
        'steer_max',
        'v_regularization',
    )

    def __post_init__(self):
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name in ('slip_control', 'tires_enabled'):
                if not isinstance(value, bool):
                    raise SimParamsError(f'sim parameter {f.name!r} must be a bool, got {value!r}')
            elif f.name == 'sensor_noise':
                if not isinstance(value, SensorNoise):
                    try:
                        value = SensorNoise.from_mapping(value)
                    except (TypeError, ValueError) as exc:
                        raise SimParamsError(f'sim parameter sensor_noise: {exc}') from None
                    object.__setattr__(self, 'sensor_noise', value)
            elif f.name == 'seed':
                if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= MAX_SEED:
                    raise SimParamsError(f"sim parameter 'seed' must be an integer in [0, {MAX_SEED}], got {value!r}")
            elif f.name == 'mu_profile':
                object.__setattr__(self, 'mu_profile', _mu_profile(value))
            elif f.name == 'tire':
                if isinstance(value, Mapping):
                    object.__setattr__(self, 'tire', TireParams.from_mapping(value))
                elif not isinstance(value, TireParams):
                    raise SimParamsError(f"sim parameter 'tire' must be TireParams or a mapping, got {value!r}")
            elif f.name in _CORNER_FIELDS:
                if isinstance(value, (int, float)) and not isinstance(value, bool):
                    value = (value,) * 4
                if not isinstance(value, (list, tuple)) or len(value) != 4:
                    raise SimParamsError(f'sim parameter {f.name!r} must be 4 numbers (fl, fr, rl, rr), got {value!r}')
                vals = tuple(check_number('sim', f.name, v) for v in value)
                if any(v <= 0.0 for v in vals):
                    raise SimParamsError(f'sim parameter {f.name!r} must be > 0 at every corner, got {vals}')
                object.__setattr__(self, f.name, vals)
            else:
                object.__setattr__(self, f.name, check_number('sim', f.name, value))
        for name in self._POSITIVE:
            if getattr(self, name) <= 0.0:
                raise SimParamsError(f'sim parameter {name!r} must be > 0, got {getattr(self, name)}')
        if self.brake_tau > MAX_BRAKE_TAU or self.brake_rate > MAX_BRAKE_RATE:
            raise SimParamsError(
                f"sim parameters 'brake_tau', 'brake_rate' must be <= {MAX_BRAKE_TAU:g} s, {MAX_BRAKE_RATE:g} N m/s, "
                f'got {self.brake_tau}, {self.brake_rate}'
            )
        if self.geometry_refresh_distance < 0.0:
            raise SimParamsError("sim parameter 'geometry_refresh_distance' must be >= 0")
        if self.dt > 0.002:
            raise SimParamsError(f"sim parameter 'dt' must be <= 0.002 s (>= 500 Hz), got {self.dt}")
        if self.slip_on <= self.slip_target:
            raise SimParamsError("sim parameter 'slip_on' must exceed 'slip_target'")
        if self.slip_kp < 0.0 or self.slip_ki < 0.0:
            raise SimParamsError("sim parameters 'slip_kp', 'slip_ki' must be >= 0")

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any] | None, **overrides: Any) -> SimParams:
        return params_from_mapping(cls, 'sim', data, overrides)

    def replace(self, **overrides: Any) -> SimParams:
        unknown = set(overrides) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            raise SimParamsError(f'unknown sim parameter(s): {", ".join(sorted(unknown))}')
        return dataclasses.replace(self, **overrides)

    @classmethod
    def from_yaml(cls, path: str | Path, **overrides: Any) -> SimParams:
        """Load the ``sim:`` section (with an optional ``tire:`` section beside it) of a YAML file."""
        data = load_sim_yaml(path)
        sim = dict(data.get('sim') or {})
        if 'tire' in data and 'tire' not in sim:
            sim['tire'] = data['tire']
        return cls.from_mapping(sim, **overrides)


def _mu_profile(value: Any) -> tuple:
    """Validated ``mu_profile``: a tuple of (s_start, s_end, mu) float triples sorted by s_start."""
    if value is None:
        return ()
    if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple)):
        raise SimParamsError(f"sim parameter 'mu_profile' must be a list of (s_start, s_end, mu), got {value!r}")
    if len(value) > MU_PROFILE_MAX_SEGMENTS:
        raise SimParamsError(f"sim parameter 'mu_profile' has {len(value)} segments, at most {MU_PROFILE_MAX_SEGMENTS}")
    segments = []
    for k, seg in enumerate(value):
        if isinstance(seg, (str, bytes)) or not isinstance(seg, (list, tuple)) or len(seg) != 3:
            raise SimParamsError(f"sim parameter 'mu_profile' segment {k} must be (s_start, s_end, mu), got {seg!r}")
        s0, s1, mu = (check_number('sim', f'mu_profile[{k}]', v) for v in seg)
        if not s0 < s1:
            raise SimParamsError(f"sim parameter 'mu_profile' segment {k}: s_start {s0} must be < s_end {s1}")
        if not 0.0 < mu <= MU_PROFILE_MAX:
            raise SimParamsError(f"sim parameter 'mu_profile' segment {k}: mu {mu} must be in (0, {MU_PROFILE_MAX:g}]")
        segments.append((s0, s1, mu))
    segments.sort()
    for a, b in zip(segments[:-1], segments[1:], strict=True):
        if b[0] < a[1]:
            raise SimParamsError(f"sim parameter 'mu_profile': segments {a[:2]} and {b[:2]} overlap")
    return tuple(segments)


def load_sim_yaml(path: str | Path) -> dict:
    """Parse a simulator YAML file into a dict of sections (vehicle, sim, tire, driver, loc)."""
    import yaml

    try:
        data = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise SimParamsError(f'cannot read simulator file {path}: {exc}') from exc
    if data is None:
        return {}
    if not isinstance(data, Mapping):
        raise SimParamsError(f'simulator file {path} must hold a mapping of sections, got {type(data).__name__}')
    return dict(data)
