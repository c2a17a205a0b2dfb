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
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from nonplanar_safety.schema import NON_NEGATIVE, POSITIVE, ParamSchema, field_meta, is_number
from nonplanar_safety.vehicle import WHEEL_NAMES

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
]

#: Longest brake actuator lag accepted [s] (a slow hydraulic brake: ~0.1-0.2 s; beyond 1 s it is no actuator).
MAX_BRAKE_TAU = 1.0
#: Largest brake torque rate limit accepted [N m/s] (full torque in well under a millisecond).
MAX_BRAKE_RATE = 1e7
#: Largest integration step accepted [s] (>= 500 Hz).
_MAX_DT = 0.002

#: Largest road adherence a ``mu_profile`` segment may set [1] (the vehicle's mu range).
MU_PROFILE_MAX = 3.0
#: Most segments a ``mu_profile`` may have (each tire looks its station up every step).
MU_PROFILE_MAX_SEGMENTS = 100
#: Accepted range of the :meth:`TireParams.scaled` factors [1].
TIRE_SCALE_RANGE = (0.1, 10.0)


class SimParamsError(ValueError):
    """Invalid or malformed simulator parameters; the message names the field."""


#: Magic Formula curvature factors: E <= 1.
_CURVATURE = field_meta('', None, 1.0, 'curvature factor E <= 1')


@dataclass(frozen=True)
class TireParams(ParamSchema, error=SimParamsError, owner='tire'):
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

    fz0: float = field(default=4000.0, metadata=POSITIVE)  #: nominal load F_z0 [N]
    pCx1: float = field(default=1.6, metadata=POSITIVE)
    pDx1: float = field(default=1.0, metadata=POSITIVE)
    pDx2: float = -0.05
    pEx1: float = field(default=0.0, metadata=_CURVATURE)
    pEx2: float = 0.0
    pEx3: float = 0.0
    pEx4: float = 0.0
    pKx1: float = field(default=20.0, metadata=POSITIVE)  #: K_xk / Fz at Fz0 [1]
    pKx2: float = 0.0
    pKx3: float = 0.0
    pCy1: float = field(default=1.3, metadata=POSITIVE)
    pDy1: float = field(default=1.0, metadata=POSITIVE)
    pDy2: float = -0.05
    pEy1: float = field(default=-0.5, metadata=_CURVATURE)
    pEy2: float = 0.0
    pKy1: float = field(default=15.0, metadata=POSITIVE)  #: K_ya max / Fz0 [1/rad]
    pKy2: float = field(default=1.7, metadata=POSITIVE)
    rBx1: float = field(default=12.0, metadata=POSITIVE)
    rBx2: float = 10.0
    rCx1: float = field(default=1.0, metadata=POSITIVE)
    rBy1: float = field(default=10.0, metadata=POSITIVE)
    rBy2: float = 8.0
    rBy3: float = 0.0
    rCy1: float = field(default=1.0, metadata=POSITIVE)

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
            if not (is_number(value) and math.isfinite(value) and lo <= value <= hi):
                raise SimParamsError(
                    f'tire scale factor {name!r} must be a finite number in [{lo:g}, {hi:g}], got {value!r}'
                )
        return dataclasses.replace(
            self,
            pKx1=self.pKx1 * stiffness,
            pKy1=self.pKy1 * stiffness,
            rBx1=self.rBx1 * combined,
            rBy1=self.rBy1 * combined,
        )


def _segment_number(k: int, value: Any) -> float:
    """One number of ``mu_profile`` segment ``k`` as a float; SimParamsError unless a finite number."""
    if not is_number(value):
        raise SimParamsError(f"sim parameter 'mu_profile[{k}]' must be a number, got {value!r}")
    if not math.isfinite(value):
        raise SimParamsError(f"sim parameter 'mu_profile[{k}]' must be finite, got {value!r}")
    return float(value)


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
        s0, s1, mu = (_segment_number(k, v) for v in seg)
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


#: A per-corner number > 0 (fl, fr, rl, rr); one number sets all four.
_CORNER = field_meta('', 0.0, None, lo_open=True, labels=WHEEL_NAMES, broadcast=True)


@dataclass(frozen=True)
class SimParams(ParamSchema, error=SimParamsError, owner='sim'):
    """Simulator-only parameters (SI), validated on construction. Per-corner tuples are (fl, fr, rl, rr); one
    number sets all four corners."""

    #: default fixed integration step [s]
    dt: float = field(default=0.001, metadata=field_meta('', 0.0, _MAX_DT, '>= 500 Hz', lo_open=True))
    wheel_radius: float = field(default=0.31, metadata=POSITIVE)  #: effective rolling radius [m]
    wheel_inertia: float = field(default=1.2, metadata=POSITIVE)  #: spin inertia of one wheel [kg m^2]
    #: [N/m] per corner
    suspension_stiffness: tuple = field(default=(35000.0, 35000.0, 35000.0, 35000.0), metadata=_CORNER)
    #: [N s/m] per corner
    suspension_damping: tuple = field(default=(3500.0, 3500.0, 3500.0, 3500.0), metadata=_CORNER)
    #: heave extension from the static position before the stop [m]
    suspension_max_droop: float = field(default=0.15, metadata=POSITIVE)
    #: brake actuator first-order lag [s]
    brake_tau: float = field(default=0.04, metadata=field_meta('', 0.0, MAX_BRAKE_TAU, lo_open=True))
    #: brake torque rate limit [N m/s]
    brake_rate: float = field(default=40000.0, metadata=field_meta('', 0.0, MAX_BRAKE_RATE, lo_open=True))
    #: [N m] per corner
    brake_torque_max: tuple = field(default=(3000.0, 3000.0, 2000.0, 2000.0), metadata=_CORNER)
    slip_control: bool = True  #: per-wheel slip control (ABS-like) on the brake torque
    slip_target: float = field(default=0.10, metadata=POSITIVE)  #: |kappa| the slip controller tracks once active [1]
    slip_on: float = field(default=0.14, metadata=POSITIVE)  #: |kappa| at which the slip controller takes over [1]
    slip_kp: float = field(default=20000.0, metadata=NON_NEGATIVE)  #: proportional gain [N m per unit slip]
    slip_ki: float = field(default=400000.0, metadata=NON_NEGATIVE)  #: integral gain [N m/s per unit slip]
    steer_tau: float = field(default=0.05, metadata=POSITIVE)  #: steering actuator first-order lag [s]
    steer_rate: float = field(default=1.0, metadata=POSITIVE)  #: road-wheel steering rate limit [rad/s]
    steer_max: float = field(default=0.6, metadata=POSITIVE)  #: road-wheel steering angle limit [rad]
    #: re-evaluate the road partials after moving this far [m]; 0: every step
    geometry_refresh_distance: float = field(default=0.25, metadata=NON_NEGATIVE)
    #: speed below which slip denominators are held at this value [m/s]
    v_regularization: float = field(default=0.5, metadata=POSITIVE)
    tires_enabled: bool = True  #: False: no tire forces at all (frictionless test mode)
    #: the Magic Formula tire (:class:`TireParams`, or a mapping of its fields)
    tire: TireParams = field(default_factory=TireParams)
    #: noise and bias of the sensor outputs (:class:`.sensors.SensorNoise`, or a mapping of its fields); 0 = off
    sensor_noise: SensorNoise = field(default_factory=SensorNoise)
    #: seed of the sensor noise generator (:class:`.sensors.SensorModel`), 0 .. 2**31 - 1
    seed: int = field(default=0, metadata=field_meta('', 0, MAX_SEED))
    #: road adherence by station: ((s_start, s_end, mu), ...) [m, m, 1]; on [s_start, s_end) a tire whose station
    #: is there has this mu instead of the vehicle's (see ``Simulator.mu_at``); () = the friction the road states,
    #: else the vehicle's mu
    mu_profile: tuple = field(default=(), metadata=field_meta(convert=_mu_profile))

    def _check_relations(self) -> None:
        """The slip controller takes over beyond the slip it tracks."""
        if self.slip_on <= self.slip_target:
            raise SimParamsError("sim parameter 'slip_on' must exceed 'slip_target'")

    @classmethod
    def from_yaml(cls, path: str | Path, **overrides: Any) -> SimParams:
        """Load the ``sim:`` section (with an optional ``tire:`` section beside it) of a YAML file."""
        data = load_sim_yaml(path)
        sim = dict(data.get('sim') or {})
        if 'tire' in data and 'tire' not in sim:
            sim['tire'] = data['tire']
        return cls.from_mapping(sim, **overrides)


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
