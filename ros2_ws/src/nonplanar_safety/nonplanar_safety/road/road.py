"""Road surfaces defined like one ASAM OpenDRIVE road: YAML format, built-in roads, and :class:`Road`.

Conventions (world ``map`` ENU, z up, SI units): ``s`` is the plan-view arc length of the reference line
(OpenDRIVE's s), ``y`` the lateral coordinate along the banked cross-section, positive to the left; curvature
positive for a left turn; superelevation ``phi`` positive raises the left edge; the built-in ``cross_slope`` is
positive on-camber; the surface is ``x(s, y) = c(s) + y a(s) + h(y) b(s)`` with closed-form partials. The full
conventions, the partials, the road YAML format, the mapping from OpenDRIVE and the limits are in
``docs/conventions.md``, the one place they are documented.
"""

from __future__ import annotations

import functools
import math
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .bounds import (
    MAX_COORDINATE,
    MAX_CURVATURE,
    MAX_ELEVATION,
    MAX_HALF_WIDTH,
    MAX_INT_DIGITS,
    MAX_LANE_WIDTH,
    MAX_PLAN_ELEMENTS,
    MAX_POLY3_SLOPE,
    MAX_POLY_SPEED,
    MAX_PROFILE_RECORDS,
    MAX_ROAD_LENGTH,
    MAX_SHAPE_HEIGHT,
    MAX_SLOPE,
    MAX_SLOPE_ANGLE,
    MAX_YAML_BYTES,
    read_bounded,
    shown_path,
)
from .errors import RoadError
from .errors import short_repr as _short
from .planview import ELEMENT_TYPES, PlanElement, PlanView, poly3_parameter_scale
from .surface import Surface, SurfacePartials

__all__ = [
    'Road',
    'Poly3Profile',
    'parse_plan_view',
    'parse_road_params',
    'BUILTIN_ROADS',
    'BUILTIN_LENGTH_PARAMS',
    'builtin_road_defaults',
]

_POS_TOL = 1e-3  # [m] plan-view position continuity
_MIN_ELEMENT_LENGTH = 1e-6  # [m] shortest plan-view element
_HDG_TOL = 1e-3  # [rad] plan-view heading continuity
_PROFILE_TOL = 1e-4  # [m] or [rad] profile value continuity


# --------------------------------------------------------------------------------------------------
# piecewise cubic profiles
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Poly3Profile:
    """Piecewise cubic ``f(u) = a + b du + c du^2 + d du^3``, ``du = u - start``, records sorted by start.

    ``start`` ``(n,)``; ``coeffs`` ``(n, 4)`` = (a, b, c, d). Below the first start the first record
    extends, above the last start the last record continues. An empty profile is identically zero.
    """

    start: np.ndarray
    coeffs: np.ndarray

    @staticmethod
    def zero() -> Poly3Profile:
        return Poly3Profile(np.zeros(1), np.zeros((1, 4)))

    @property
    def is_zero(self) -> bool:
        return not np.any(self.coeffs)

    def evaluate(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(f, f', f'') at 1-D ``u``."""
        if len(self.start) == 1:
            a, b, c, d = self.coeffs[0]
            du = u - self.start[0]
        else:
            # searchsorted - 1 <= n - 1 always; only the lower end needs clamping
            i = np.maximum(np.searchsorted(self.start, u, side='right') - 1, 0)
            co = self.coeffs[i]
            a, b, c, d = co[:, 0], co[:, 1], co[:, 2], co[:, 3]
            du = u - self.start[i]
        f = a + du * (b + du * (c + du * d))
        f1 = b + du * (2.0 * c + 3.0 * d * du)
        f2 = 2.0 * c + 6.0 * d * du
        return f, f1, f2

    def end_value(self, i: int) -> float:
        """Value of record ``i`` at the start of record ``i + 1``."""
        du = self.start[i + 1] - self.start[i]
        a, b, c, d = self.coeffs[i]
        return float(a + du * (b + du * (c + du * d)))


# --------------------------------------------------------------------------------------------------
# validation helpers (every error names the field)
# --------------------------------------------------------------------------------------------------
def _num(rec: Mapping, key: str, where: str, default: float | None = None) -> float:
    if key not in rec or rec[key] is None:
        if default is None:
            raise RoadError(f'{where}.{key}: missing required field')
        return float(default)
    v = rec[key]
    if isinstance(v, bool) or not isinstance(v, int | float):
        hint = ''
        if isinstance(v, str) and _looks_numeric(v):
            hint = ' (YAML reads an exponent without a dot as text: write 1.0e+9, not 1e9)'
        raise RoadError(f'{where}.{key}: expected a number, got {type(v).__name__} {_short(v)}{hint}')
    try:
        v = float(v)
    except OverflowError:
        digits = int(v.bit_length() * math.log10(2.0)) + 1
        raise RoadError(f'{where}.{key}: expected a finite number, got an integer of {digits} digits') from None
    if not math.isfinite(v):
        raise RoadError(f'{where}.{key}: expected a finite number, got {v}')
    return v


#: A number in exponent notation that YAML 1.1 (PyYAML) reads as a string: no dot, or no sign in the exponent.
_YAML_TEXT_EXPONENT = re.compile(r'[-+]?(\d+\.?\d*|\.\d+)[eE][-+]?\d+')


def _looks_numeric(text: str) -> bool:
    return _YAML_TEXT_EXPONENT.fullmatch(text.strip()) is not None


def _check_keys(rec: Any, allowed: set[str], where: str) -> Mapping:
    if not isinstance(rec, Mapping):
        raise RoadError(f'{where}: expected a mapping, got {type(rec).__name__}')
    unknown = sorted(str(k) for k in rec if k not in allowed)
    if unknown:
        raise RoadError(f'{where}.{unknown[0][:80]}: unknown field (allowed: {", ".join(sorted(allowed))})')
    return rec


def _list(rec: Mapping, key: str, where: str, required: bool) -> list:
    if key not in rec or rec[key] is None:
        if required:
            raise RoadError(f'{where}{key}: missing required field')
        return []
    v = rec[key]
    if not isinstance(v, list):
        raise RoadError(f'{where}{key}: expected a list, got {type(v).__name__}')
    limit = MAX_PLAN_ELEMENTS if key == 'planView' else MAX_PROFILE_RECORDS
    if len(v) > limit:
        raise RoadError(f'{where}{key}: {len(v)} entries, more than the limit of {limit} (see road.bounds)')
    return v


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def parse_plan_view(items: list) -> list[PlanElement]:
    """Validated plan-view elements of a ``planView`` list (RoadError naming the element and field)."""
    if not items:
        raise RoadError('planView: expected at least one element')
    if len(items) > MAX_PLAN_ELEMENTS:
        raise RoadError(f'planView: {len(items)} elements, more than the limit of {MAX_PLAN_ELEMENTS}')
    elements: list[PlanElement] = []
    common = {'type', 'length', 's', 'x', 'y', 'hdg'}
    total = 0.0
    for i, raw in enumerate(items):
        where = f'planView[{i}]'
        if not isinstance(raw, Mapping):
            raise RoadError(f'{where}: expected a mapping, got {type(raw).__name__}')
        if 'type' not in raw:
            raise RoadError(f'{where}.type: missing required field (one of {", ".join(ELEMENT_TYPES)})')
        kind = raw['type']
        if kind not in ELEMENT_TYPES:
            raise RoadError(
                f'{where}.type: unknown element type {_short(kind)} (expected one of {", ".join(ELEMENT_TYPES)})'
            )
        extra = {
            'line': set(),
            'arc': {'curvature'},
            'spiral': {'curvStart', 'curvEnd'},
            'poly3': {'a', 'b', 'c', 'd'},
            'paramPoly3': {'aU', 'bU', 'cU', 'dU', 'aV', 'bV', 'cV', 'dV', 'pRange'},
        }[kind]
        _check_keys(raw, common | extra, where)
        length = _num(raw, 'length', where)
        if not length >= _MIN_ELEMENT_LENGTH:
            # Shorter elements (down to denormals) make a spiral's curvature rate overflow to inf/NaN.
            raise RoadError(f'{where}.length: must be >= {_MIN_ELEMENT_LENGTH} m, got {length}')
        total += length
        if total > MAX_ROAD_LENGTH:
            # checked before anything is sized by the length (samples, tables, patches)
            raise RoadError(
                f'{where}.length: the road reaches {total:.6g} m, longer than the limit of {MAX_ROAD_LENGTH:.0f} m '
                '(the longest road the library and the RoadPatch contract handle)'
            )
        coeffs: tuple[float, ...] = ()
        p_scale = 1.0
        if kind == 'line':
            k0 = k1 = 0.0
        elif kind in ('arc', 'spiral'):
            keys = ('curvature',) if kind == 'arc' else ('curvStart', 'curvEnd')
            for key in keys:
                _check_curvature(_num(raw, key, where), f'{where}.{key}')
            k0, k1 = _num(raw, keys[0], where), _num(raw, keys[-1], where)
        else:
            coeffs, p_scale = _poly_coeffs(raw, kind, length, where)
            k0 = k1 = 0.0
        if i == 0:
            s0 = _num(raw, 's', where, 0.0)
            if s0 != 0.0:
                raise RoadError(f'{where}.s: the first element must start at s = 0, got {s0}')
            x0, y0, h0 = _num(raw, 'x', where, 0.0), _num(raw, 'y', where, 0.0), _num(raw, 'hdg', where, 0.0)
            for key, val in (('x', x0), ('y', y0)):
                if abs(val) > MAX_COORDINATE:
                    raise RoadError(
                        f'{where}.{key}: {val:.6g} m is beyond +-{MAX_COORDINATE:.0e} m '
                        '(projected map coordinates such as UTM stay below 1e7 m)'
                    )
        else:
            prev = elements[-1]
            s0 = prev.s0 + prev.length
            x0, y0, h0 = prev.end_pose()
            if 's' in raw and abs(_num(raw, 's', where) - s0) > _POS_TOL:
                raise RoadError(f'{where}.s: discontinuous plan view: {raw["s"]} != end of previous element {s0:.6f}')
            for key, val in (('x', x0), ('y', y0)):
                if key in raw and abs(_num(raw, key, where) - val) > _POS_TOL:
                    raise RoadError(
                        f'{where}.{key}: discontinuous plan view: {raw[key]} != end of previous element {val:.6f}'
                    )
            if 'hdg' in raw and abs(_wrap(_num(raw, 'hdg', where) - h0)) > _HDG_TOL:
                raise RoadError(
                    f'{where}.hdg: discontinuous plan view: {raw["hdg"]} != end heading of previous element {h0:.6f}'
                )
        elem = PlanElement(kind, s0, length, x0, y0, h0, k0, k1, coeffs, p_scale)
        if coeffs:
            pv = PlanView([elem]).evaluate(np.array([s0, s0 + length]))
            elem = PlanElement(kind, s0, length, x0, y0, h0, *map(float, pv.curvature), coeffs, p_scale)
            _check_curvature(elem.max_abs_curvature, f'{where}: {kind} curvature')
        elements.append(elem)
    return elements


def _check_curvature(k: float, where: str) -> None:
    if not abs(k) <= MAX_CURVATURE:
        raise RoadError(
            f'{where}: {k:.6g} 1/m is beyond +-{MAX_CURVATURE} 1/m (a radius below '
            f'{1.0 / MAX_CURVATURE:g} m: no vehicle turns that tight)'
        )


def _poly_coeffs(raw: Mapping, kind: str, length: float, where: str) -> tuple[tuple[float, ...], float]:
    """(aU..dV, p_scale) of a poly3 / paramPoly3 record (planview module docstring), validated."""
    if kind == 'poly3':
        a, b, c, d = (_num(raw, k, where, 0.0) for k in 'abcd')
        coeffs = (0.0, 1.0, 0.0, 0.0, a, b, c, d)
        u = np.linspace(0.0, length, 257)
        with np.errstate(over='ignore', invalid='ignore'):
            slope = float(np.max(np.abs(b + u * (2.0 * c + 3.0 * d * u))))
        if not slope <= MAX_POLY3_SLOPE:  # also NaN
            raise RoadError(
                f'{where}: poly3 slope |dv/du| reaches {slope:.3g} on [0, length], above {MAX_POLY3_SLOPE:.0e} '
                '(the cubic runs perpendicular to the element heading)'
            )
        p_scale = poly3_parameter_scale(b, c, d, length)
        p_end = p_scale * length
    else:
        coeffs = tuple(_num(raw, k, where, 0.0) for k in ('aU', 'bU', 'cU', 'dU', 'aV', 'bV', 'cV', 'dV'))
        p_range = raw.get('pRange', 'normalized')  # OpenDRIVE default
        if p_range not in ('arcLength', 'normalized'):
            raise RoadError(f"{where}.pRange: expected 'arcLength' or 'normalized', got {p_range!r}")
        p_scale = 1.0 if p_range == 'arcLength' else 1.0 / length
        p_end = 1.0 if p_range == 'normalized' else length
    # r'(p) must not vanish on [0, p_end] (heading undefined there): check densely
    p = np.linspace(0.0, p_end, 257)
    _, bu, cu, du, _, bv, cv, dv = coeffs
    with np.errstate(over='ignore', invalid='ignore'):
        speed = np.hypot(bu + p * (2.0 * cu + 3.0 * du * p), bv + p * (2.0 * cv + 3.0 * dv * p)) * p_scale
    if speed.min() < 1e-3:
        raise RoadError(f'{where}: degenerate {kind}: |d(x, y)/ds| = {speed.min():.3g} (curve has a cusp or stops)')
    if not speed.max() <= MAX_POLY_SPEED:  # also NaN
        raise RoadError(
            f'{where}: {kind} plan-view speed |d(x, y)/ds| reaches {speed.max():.3g}, above {MAX_POLY_SPEED}: '
            'the curve is much longer than its length says'
        )
    if kind == 'paramPoly3' and (abs(coeffs[0]) > _POS_TOL or abs(coeffs[4]) > _POS_TOL):
        raise RoadError(
            f'{where}.aU: paramPoly3 must start at its element origin (aU = aV = 0), got {coeffs[0]}, {coeffs[4]}'
        )
    if kind == 'poly3' and abs(coeffs[4]) > _POS_TOL:
        raise RoadError(f'{where}.a: poly3 must start at its element origin (a = 0), got {coeffs[4]}')
    return coeffs, p_scale


def _parse_profile(items: list, where: str, key: str, lo: float, hi: float) -> Poly3Profile:
    """Parse OpenDRIVE-style cubic records; ``key`` is the start field ('s' or 't')."""
    if not items:
        return Poly3Profile.zero()
    starts, coeffs = [], []
    for i, raw in enumerate(items):
        w = f'{where}[{i}]'
        _check_keys(raw, {key, 'a', 'b', 'c', 'd'}, w)
        st = _num(raw, key, w)
        if i == 0 and key == 's' and st != 0.0:
            raise RoadError(f'{w}.s: the first record must start at s = 0, got {st}')
        if starts and st <= starts[-1]:
            raise RoadError(f'{w}.{key}: records must be sorted by strictly increasing {key} ({st} <= {starts[-1]})')
        if not lo - 1e-9 <= st < hi:
            raise RoadError(f'{w}.{key}: {st} outside the road [{lo}, {hi})')
        starts.append(st)
        coeffs.append([_num(raw, 'a', w), _num(raw, 'b', w, 0.0), _num(raw, 'c', w, 0.0), _num(raw, 'd', w, 0.0)])
    prof = Poly3Profile(np.array(starts), np.array(coeffs))
    for i in range(len(starts) - 1):
        end = prof.end_value(i)
        if abs(end - coeffs[i + 1][0]) > _PROFILE_TOL:
            raise RoadError(
                f'{where}[{i + 1}].a: discontinuous profile: {coeffs[i + 1][0]} != end of previous record {end:.6f}'
            )
    return prof


def _record_extremes(prof: Poly3Profile, lo: float, hi: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact (max |f|, max |f'|) of each record of ``prof`` over the part of ``[lo, hi]`` where it applies.

    A cubic's extremes over an interval lie at its ends or where f' = 0 (for |f|) or f'' = 0 (for |f'|),
    so these candidates give the exact maxima. Records outside ``[lo, hi]`` give 0. Overflow gives inf.
    """
    n = len(prof.start)
    begin = np.maximum(np.concatenate([[-np.inf], prof.start[1:]]), lo)
    end = np.minimum(np.concatenate([prof.start[1:], [np.inf]]), hi)
    a, b, c, d = prof.coeffs.T
    u0, u1 = begin - prof.start, end - prof.start
    with np.errstate(over='ignore', invalid='ignore', divide='ignore'):
        disc = np.sqrt(np.maximum(4.0 * c * c - 12.0 * b * d, 0.0))
        cubic = d != 0.0
        r1 = np.where(cubic, (-2.0 * c + disc) / (6.0 * d), np.where(c != 0.0, -b / (2.0 * c), 0.0))
        r2 = np.where(cubic, (-2.0 * c - disc) / (6.0 * d), 0.0)
        r3 = np.where(cubic, -c / (3.0 * d), 0.0)
        cand = np.stack([u0, u1, r1, r2, r3], axis=-1)
        cand = np.clip(np.nan_to_num(cand, nan=0.0), u0[:, None], u1[:, None])
        A, B, C, D = (v[:, None] for v in (a, b, c, d))
        f = A + cand * (B + cand * (C + cand * D))
        f1 = B + cand * (2.0 * C + 3.0 * D * cand)
        fmax = np.nan_to_num(np.max(np.abs(f), axis=-1), nan=np.inf, posinf=np.inf)
        f1max = np.nan_to_num(np.max(np.abs(f1), axis=-1), nan=np.inf, posinf=np.inf)
    empty = ~(u1 >= u0)
    fmax[empty] = 0.0
    f1max[empty] = 0.0
    return fmax.reshape(n), f1max.reshape(n)


#: (limit, quantity, reason) of a profile's |value| and of its |slope|
_Limit = tuple[float, str, str]
_STEEP = f'{math.degrees(MAX_SLOPE_ANGLE):.0f} deg: steeper is nearer a wall than a road'
_ELEVATION_LIMITS: tuple[_Limit, _Limit] = (
    (MAX_ELEVATION, 'elevation |z| [m]', 'no road is 10 km above or below sea level'),
    (MAX_SLOPE, 'grade |dz/ds|', _STEEP),
)
_BANK_LIMITS: tuple[_Limit, _Limit] = (
    (MAX_SLOPE_ANGLE, 'bank angle |phi| [rad]', _STEEP),
    (math.inf, 'bank rate', ''),
)
_SHAPE_LIMITS: tuple[_Limit, _Limit] = (
    (MAX_SHAPE_HEIGHT, 'shape height |h| [m]', 'crowns and gutters are centimetres to decimetres high'),
    (MAX_SLOPE, 'shape slope |dh/dy|', _STEEP),
)


def _check_profile_bounds(prof: Poly3Profile, where: str, lo: float, hi: float, limits: tuple[_Limit, _Limit]) -> None:
    """RoadError naming the first record of ``prof`` whose exact |value| or |slope| over [lo, hi] is beyond
    ``limits`` (for the value, for the slope)."""
    if prof.is_zero:
        return
    for values, (limit, what, why) in zip(_record_extremes(prof, lo, hi), limits, strict=True):
        bad = np.flatnonzero(~(values <= limit))
        if bad.size:
            i = int(bad[0])
            raise RoadError(f'{where}[{i}]: {what} reaches {values[i]:.4g}, above the limit {limit:.4g} ({why})')


@functools.cache
def _road_yaml_loader():
    """yaml's SafeLoader (the C one if built) whose integers have at most MAX_INT_DIGITS digits: a longer one
    is a YAML error at its line (Python's int() refuses more than 4300 digits with a bare ValueError)."""
    import yaml

    base = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)

    class RoadYamlLoader(base):  # type: ignore[misc, valid-type]
        pass

    def construct_int(loader, node):
        text = loader.construct_scalar(node)
        digits = sum(ch.isdigit() for ch in text)
        if digits > MAX_INT_DIGITS:
            raise yaml.constructor.ConstructorError(
                None,
                None,
                f'an integer of {digits} digits (at most {MAX_INT_DIGITS}: no road quantity needs more)',
                node.start_mark,
            )
        return yaml.constructor.SafeConstructor.construct_yaml_int(loader, node)

    RoadYamlLoader.add_constructor('tag:yaml.org,2002:int', construct_int)
    return RoadYamlLoader


_TOP_KEYS = {
    'name',
    'lane_width',
    'lane_offset',
    'half_width',
    'planView',
    'elevationProfile',
    'lateralProfile',
    'lane_center_profile',
    'lane_width_profile',
}


# --------------------------------------------------------------------------------------------------
# the road
# --------------------------------------------------------------------------------------------------
class Road(Surface):
    """One road built from an OpenDRIVE-like definition (see the module docstring for all conventions).

    Construct with :meth:`from_mapping`, :meth:`from_yaml` or :func:`~nonplanar_safety.road.loading.load_road`.

    Attributes:
        name: road name.
        s_min, s_max: valid range of s [m] (``s_min = 0``).
        lane_width: driving lane width [m].
        lane_offset: y of the driving lane centre [m] (0 for the built-ins); with a ``lane_center_profile``
            its value at s = 0.
        lane_center_profile, lane_width_profile: :class:`Poly3Profile` of the lane centre y(s) [m] and
            lane width w(s) [m] when they vary along s (OpenDRIVE import), else None; ``lane_width`` is
            then the MINIMUM width over the road (conservative for scalar consumers).
        half_width: |y| limit of the drivable surface [m].
        plan: the :class:`~nonplanar_safety.road.planview.PlanView`.
        elevation_profile, superelevation_profile, shape_profile: :class:`Poly3Profile`.
        definition: the normalised definition mapping (round-trips through :meth:`from_mapping`).
    """

    def __init__(
        self,
        name: str,
        plan: PlanView,
        elevation: Poly3Profile,
        superelevation: Poly3Profile,
        shape: Poly3Profile,
        lane_width: float,
        lane_offset: float,
        half_width: float,
        definition: Mapping | None = None,
        lane_center: Poly3Profile | None = None,
        lane_width_profile: Poly3Profile | None = None,
    ):
        self.name = name
        self.plan = plan
        self.elevation_profile = elevation
        self.superelevation_profile = superelevation
        self.shape_profile = shape
        self.lane_width = float(lane_width)
        self.lane_offset = float(lane_offset)
        self.half_width = float(half_width)
        self.s_min = 0.0
        self.s_max = float(plan.s_end)
        self.definition = dict(definition) if definition is not None else {}
        self.lane_center_profile = lane_center
        self.lane_width_profile = lane_width_profile
        self._zero_elevation = elevation.is_zero
        self._zero_bank = superelevation.is_zero
        self._zero_shape = shape.is_zero
        self._flat = self._zero_elevation and self._zero_bank and self._zero_shape

    # ---------------------------------------------------------------- construction
    @classmethod
    def from_mapping(cls, data: Any, default_name: str = 'road') -> Road:
        """Validate an OpenDRIVE-like definition mapping (the YAML document) and build the road.

        Raises:
            RoadError: naming the field, for any malformed content.
        """
        data = _check_keys(data, _TOP_KEYS, 'road')
        name = data.get('name', default_name)
        if not isinstance(name, str) or not name:
            raise RoadError(f'name: expected a non-empty string, got {name!r}')
        lane_width = _num(data, 'lane_width', 'road', 3.5)
        lane_offset = _num(data, 'lane_offset', 'road', 0.0)
        half_width = _num(data, 'half_width', 'road', 6.0)
        if lane_width <= 0.0:
            raise RoadError(f'lane_width: must be > 0, got {lane_width}')
        if lane_width > MAX_LANE_WIDTH:
            raise RoadError(f'lane_width: {lane_width} m is wider than {MAX_LANE_WIDTH} m (lanes are 2.5-5 m wide)')
        if half_width <= 0.0:
            raise RoadError(f'half_width: must be > 0, got {half_width}')
        if half_width > MAX_HALF_WIDTH:
            raise RoadError(
                f'half_width: {half_width} m is wider than {MAX_HALF_WIDTH} m (more than 25 lanes on each side)'
            )
        elements = parse_plan_view(_list(data, 'planView', '', required=True))
        s_plan = elements[-1].s0 + elements[-1].length
        center_items = _list(data, 'lane_center_profile', '', False)
        width_items = _list(data, 'lane_width_profile', '', False)
        center = width = None
        if not (center_items or width_items):
            if abs(lane_offset) + 0.5 * lane_width > half_width + 1e-9:
                raise RoadError(f'lane_offset: the lane (offset {lane_offset}, width {lane_width}) exceeds half_width')
        else:
            if 'lane_offset' in data or 'lane_width' in data:
                key = 'lane_offset' if 'lane_offset' in data else 'lane_width'
                raise RoadError(f'{key}: give either lane_offset/lane_width or lane_center_profile/lane_width_profile')
            if not (center_items and width_items):
                raise RoadError('lane_center_profile: lane_center_profile and lane_width_profile go together')
            center = _parse_profile(center_items, 'lane_center_profile', 's', 0.0, s_plan)
            width = _parse_profile(width_items, 'lane_width_profile', 's', 0.0, s_plan)
            probe = np.linspace(0.0, s_plan, max(2, int(4 * s_plan) + 1))
            with np.errstate(over='ignore', invalid='ignore'):  # huge coefficients: inf, refused below
                wv = width.evaluate(probe)[0]
                cv = center.evaluate(probe)[0]
            if wv.min() <= 0.0:
                i = int(np.argmin(wv))
                raise RoadError(f'lane_width_profile: lane width {wv[i]:.4g} m <= 0 at s = {probe[i]:.3f}')
            if not wv.max() <= MAX_LANE_WIDTH:
                i = int(np.argmax(wv))
                raise RoadError(
                    f'lane_width_profile: lane width {wv[i]:.4g} m at s = {probe[i]:.3f} is wider than '
                    f'{MAX_LANE_WIDTH} m (lanes are 2.5-5 m wide)'
                )
            reach = float(np.max(np.abs(cv) + 0.5 * wv))
            if not reach <= half_width + 1e-9:
                raise RoadError(f'lane_center_profile: the lane reaches |y| = {reach:.4g} m > half_width {half_width}')
            lane_width, lane_offset = float(wv.min()), float(cv[0])
        kmax = max(e.max_abs_curvature for e in elements)
        if kmax * half_width >= 0.95:
            raise RoadError(
                f'half_width: {half_width} m is too wide for the tightest curvature {kmax:.4g} 1/m '
                '(the surface would fold over itself; need half_width * |curvature| < 0.95)'
            )
        plan = PlanView(elements)
        s_end = plan.s_end
        elev = _parse_profile(_list(data, 'elevationProfile', '', False), 'elevationProfile', 's', 0.0, s_end)
        lateral = data.get('lateralProfile') or {}
        lateral = _check_keys(lateral, {'superelevation', 'shape'}, 'lateralProfile')
        sup = _parse_profile(
            _list(lateral, 'superelevation', 'lateralProfile.', False),
            'lateralProfile.superelevation',
            's',
            0.0,
            s_end,
        )
        shape = _parse_profile(
            _list(lateral, 'shape', 'lateralProfile.', False), 'lateralProfile.shape', 't', -np.inf, half_width
        )
        # bank must stay well below vertical
        probe = np.linspace(0.0, s_end, max(2, int(s_end) + 1))
        with np.errstate(over='ignore', invalid='ignore'):  # huge coefficients: refused below
            phi_max = float(np.max(np.abs(sup.evaluate(probe)[0])))
        if phi_max >= 1.2:
            raise RoadError(f'lateralProfile.superelevation: bank angle reaches {phi_max:.3f} rad (limit 1.2 rad)')
        # exact extremes per record (also between the samples above)
        _check_profile_bounds(elev, 'elevationProfile', 0.0, s_end, _ELEVATION_LIMITS)
        _check_profile_bounds(sup, 'lateralProfile.superelevation', 0.0, s_end, _BANK_LIMITS)
        _check_profile_bounds(shape, 'lateralProfile.shape', -half_width, half_width, _SHAPE_LIMITS)
        definition = {
            'name': name,
            'lane_width': lane_width,
            'lane_offset': lane_offset,
            'half_width': half_width,
            'planView': [dict(r) for r in data['planView']],
            'elevationProfile': [dict(r) for r in data.get('elevationProfile') or []],
            'lateralProfile': {k: [dict(r) for r in v or []] for k, v in lateral.items()},
        }
        if center is not None:
            del definition['lane_width'], definition['lane_offset']
            definition['lane_center_profile'] = [dict(r) for r in center_items]
            definition['lane_width_profile'] = [dict(r) for r in width_items]
        return cls(name, plan, elev, sup, shape, lane_width, lane_offset, half_width, definition, center, width)

    @classmethod
    def from_yaml(cls, path: str | Path) -> Road:
        """Load and validate a road YAML file (at most :data:`~.bounds.MAX_YAML_BYTES`, read with
        :func:`~.bounds.read_bounded`). Raises :class:`RoadError` (also for unreadable / bad YAML)."""
        import yaml

        p = Path(path)
        name = shown_path(path)
        raw = read_bounded(path, MAX_YAML_BYTES, 'road file')
        try:
            data = yaml.load(raw, Loader=_road_yaml_loader())  # a SafeLoader subclass
        except yaml.YAMLError as exc:
            mark = getattr(exc, 'problem_mark', None)
            at = f' at line {mark.line + 1}, column {mark.column + 1}' if mark is not None else ''
            raise RoadError(f'{name}: bad YAML{at}: {getattr(exc, "problem", None) or exc}') from None
        except RecursionError:
            raise RoadError(f'{name}: bad YAML: nested too deeply') from None
        if data is None:
            raise RoadError(f'{name}: empty road file')
        try:
            return cls.from_mapping(data, default_name=p.stem)
        except RoadError as exc:
            raise RoadError(f'{name}: {exc}') from None

    # ---------------------------------------------------------------- 1-D road quantities
    def heading(self, s) -> np.ndarray:
        """Plan-view heading [rad] at ``s``."""
        s = np.asarray(s, float)
        return self.plan.evaluate(s.reshape(-1)).heading.reshape(s.shape)

    def curvature(self, s) -> np.ndarray:
        """Plan-view curvature of the reference line [1/m], left positive."""
        s = np.asarray(s, float)
        return self.plan.evaluate(s.reshape(-1)).curvature.reshape(s.shape)

    def elevation(self, s) -> np.ndarray:
        """Elevation z of the reference line [m]."""
        s = np.asarray(s, float)
        return self.elevation_profile.evaluate(s.reshape(-1))[0].reshape(s.shape)

    def superelevation(self, s) -> np.ndarray:
        """Bank angle phi [rad], OpenDRIVE sign (positive: left edge rises looking along s)."""
        s = np.asarray(s, float)
        return self.superelevation_profile.evaluate(s.reshape(-1))[0].reshape(s.shape)

    def lane_center_y(self, s) -> np.ndarray:
        """y of the driving lane centre [m] at ``s`` (same shape as ``s``)."""
        if self.lane_center_profile is None:
            return np.full(np.shape(s), self.lane_offset)
        s = np.asarray(s, float)
        return self.lane_center_profile.evaluate(s.reshape(-1))[0].reshape(s.shape)

    def lane_width_at(self, s) -> np.ndarray:
        """Width of the driving lane [m] at ``s`` (same shape as ``s``)."""
        if self.lane_width_profile is None:
            return np.full(np.shape(s), self.lane_width)
        s = np.asarray(s, float)
        return self.lane_width_profile.evaluate(s.reshape(-1))[0].reshape(s.shape)

    def lane_edges(self, s) -> tuple[np.ndarray, np.ndarray]:
        """(y_right, y_left) [m] of the driving lane at ``s``."""
        c = self.lane_center_y(s)
        w = self.lane_width_at(s)
        return c - 0.5 * w, c + 0.5 * w

    @property
    def breakpoints(self) -> np.ndarray:
        """Sorted s [m] where x_ss may jump (plan elements, elevation and superelevation records)."""
        pts = np.concatenate(
            [self.plan.breakpoints, self.elevation_profile.start, self.superelevation_profile.start, [self.s_max]]
        )
        return np.unique(pts[(pts >= self.s_min) & (pts <= self.s_max)])

    @property
    def lateral_breakpoints(self) -> np.ndarray:
        """y [m] where x_yy may jump (shape record starts)."""
        return self.shape_profile.start[1:].copy() if not self.shape_profile.is_zero else np.zeros(0)

    def planar(self) -> Road:
        """Same plan view and lanes on flat ground (z = 0, no bank, no shape): the planar road model."""
        d = dict(self.definition)
        d['name'] = self.name + '_planar'
        d['elevationProfile'] = []
        d['lateralProfile'] = {}
        zero = Poly3Profile.zero()
        return Road(
            d['name'],
            self.plan,
            zero,
            zero,
            zero,
            self.lane_width,
            self.lane_offset,
            self.half_width,
            definition=d,
            lane_center=self.lane_center_profile,
            lane_width_profile=self.lane_width_profile,
        )

    # ---------------------------------------------------------------- the surface
    def partials(self, s, y) -> SurfacePartials:
        """x(s, y) and its analytic partials (formulas in the module docstring), arrays ``S + (3,)``.

        Raises:
            RoadError: if ``s`` or ``y`` contain NaN or infinity.
        """
        s = np.asarray(s, float)
        y = np.asarray(y, float)
        if s.shape != y.shape:
            s, y = np.broadcast_arrays(s, y)
        shape = s.shape
        s1 = s.reshape(-1)
        y1 = y.reshape(-1)
        if not (np.isfinite(s1).all() and np.isfinite(y1).all()):
            raise RoadError(f'{self.name}: partials(s, y) got non-finite coordinates')
        pv = self.plan.evaluate(s1)
        cp, sp = np.cos(pv.heading), np.sin(pv.heading)
        k, kp = pv.curvature, pv.curvature_rate
        sig, sig1 = pv.speed, pv.speed_rate  # plan-view speed |c'(s)| (1 except on poly3 / paramPoly3)
        # x = c(s) + Y l + Z z_hat with Y = y cos(phi) - h sin(phi), Z = y sin(phi) + h cos(phi);
        # every partial is alpha t + beta l + gamma z_hat (see the module docstring)
        if self._flat:
            z = z1 = z2 = f1 = f2 = h2 = 0.0
            cf, sf = 1.0, 0.0
            Y, Z, Yy, Zy = y1, 0.0, 1.0, 0.0
        else:
            z, z1, z2 = (0.0, 0.0, 0.0) if self._zero_elevation else self.elevation_profile.evaluate(s1)
            h, h1, h2 = (0.0, 0.0, 0.0) if self._zero_shape else self.shape_profile.evaluate(y1)
            if self._zero_bank:
                f1 = f2 = 0.0
                cf, sf = 1.0, 0.0
            else:
                phi, f1, f2 = self.superelevation_profile.evaluate(s1)
                cf, sf = np.cos(phi), np.sin(phi)
            Y, Z = y1 * cf - h * sf, y1 * sf + h * cf
            Yy, Zy = cf - h1 * sf, sf + h1 * cf
        n = s1.shape[0]
        # rows: xs, xy, xss, xsy, xyy in the (t, l, z_hat) basis
        al = np.empty((5, n))
        be = np.empty((5, n))
        ga = np.empty((5, n))
        al[0], be[0], ga[0] = sig - k * Y, -f1 * Z, z1 + f1 * Y
        al[1], be[1], ga[1] = 0.0, Yy, Zy
        al[2] = sig1 + 2.0 * k * f1 * Z - kp * Y
        be[2] = sig * k - f2 * Z - (f1 * f1 + k * k) * Y
        ga[2] = z2 + f2 * Y - f1 * f1 * Z
        al[3], be[3], ga[3] = -k * Yy, -f1 * Zy, f1 * Yy
        al[4], be[4], ga[4] = 0.0, -h2 * sf, h2 * cf
        v = np.empty((6, n, 3))
        v[0, :, 0] = pv.x - Y * sp
        v[0, :, 1] = pv.y + Y * cp
        v[0, :, 2] = z + Z
        v[1:, :, 0] = al * cp - be * sp
        v[1:, :, 1] = al * sp + be * cp
        v[1:, :, 2] = ga
        out = shape + (3,)
        v = v.reshape((6,) + out)
        return SurfacePartials(x=v[0], xs=v[1], xy=v[2], xss=v[3], xsy=v[4], xyy=v[5])

    def __repr__(self) -> str:
        return f'Road({self.name!r}, s_max={self.s_max:.3f} m, {len(self.plan.elements)} plan elements)'


# --------------------------------------------------------------------------------------------------
# built-in parametric roads
# --------------------------------------------------------------------------------------------------
_COMMON_DEFAULTS = {'lane_width': 3.5, 'half_width': 6.0}


def _turn_plan(radius: float, angle_deg: float, spiral_length: float, lead_in: float, lead_out: float) -> list[dict]:
    """Line, clothoid entry, arc, clothoid exit, line. ``angle_deg`` is the TOTAL heading change."""
    if radius <= 0.0:
        raise RoadError(f'radius: must be > 0, got {radius}')
    if angle_deg == 0.0:
        raise RoadError('angle_deg: must be nonzero (positive = left turn)')
    if spiral_length < 0.0:
        raise RoadError(f'spiral_length: must be >= 0, got {spiral_length}')
    for key, v in (('lead_in', lead_in), ('lead_out', lead_out)):
        if v <= 0.0:
            raise RoadError(f'{key}: must be > 0, got {v}')
    sign = 1.0 if angle_deg > 0 else -1.0
    k = sign / radius
    total = math.radians(abs(angle_deg))
    arc_angle = total - spiral_length / radius  # each clothoid turns by L / (2R)
    if arc_angle < -1e-12:
        raise RoadError(
            f'spiral_length: {spiral_length} m of clothoids turn by {math.degrees(spiral_length / radius):.2f} deg, '
            f'more than angle_deg = {angle_deg}'
        )
    plan: list[dict] = [{'type': 'line', 'length': lead_in, 'x': 0.0, 'y': 0.0, 'hdg': 0.0}]
    if spiral_length > 0.0:
        plan.append({'type': 'spiral', 'length': spiral_length, 'curvStart': 0.0, 'curvEnd': k})
    if arc_angle > 1e-12:
        plan.append({'type': 'arc', 'length': radius * arc_angle, 'curvature': k})
    if spiral_length > 0.0:
        plan.append({'type': 'spiral', 'length': spiral_length, 'curvStart': k, 'curvEnd': 0.0})
    plan.append({'type': 'line', 'length': lead_out})
    return plan


def _bank_records(phi: float, lead_in: float, turn_length: float, blend: float, s_end: float) -> list[dict]:
    """Superelevation: 0, C1 cubic blend 0 -> phi over the last ``blend`` m of the lead-in straight, phi on
    the whole turn, cubic blend phi -> 0 over the first ``blend`` m of the lead-out straight."""
    if phi == 0.0:
        return []
    c, d = 3.0 * phi / blend**2, -2.0 * phi / blend**3  # smoothstep: phi (3u^2 - 2u^3), u = ds / blend
    s1 = lead_in - blend
    s2 = lead_in + turn_length
    recs = [{'s': 0.0, 'a': 0.0}] if s1 > 0.0 else []
    recs += [
        {'s': max(s1, 0.0), 'a': 0.0, 'b': 0.0, 'c': c, 'd': d},
        {'s': lead_in, 'a': phi},
        {'s': s2, 'a': phi, 'b': 0.0, 'c': -c, 'd': -d},
    ]
    if s2 + blend < s_end - 1e-9:
        recs.append({'s': s2 + blend, 'a': 0.0})
    return recs


def _turn_road(name, p, cross_slope: float) -> dict:
    plan = _turn_plan(p['radius'], p['angle_deg'], p['spiral_length'], p['lead_in'], p['lead_out'])
    mapping: dict = {'name': name, 'lane_width': p['lane_width'], 'half_width': p['half_width'], 'planView': plan}
    if cross_slope != 0.0:
        blend = p['bank_blend']
        if not 0.0 < blend <= min(p['lead_in'], p['lead_out']):
            raise RoadError(f'bank_blend: must be in (0, min(lead_in, lead_out)], got {blend}')
        phi = -math.copysign(1.0, p['angle_deg']) * math.atan(cross_slope)
        turn_length = sum(e['length'] for e in plan[1:-1])
        s_end = sum(e['length'] for e in plan)
        mapping['lateralProfile'] = {'superelevation': _bank_records(phi, p['lead_in'], turn_length, blend, s_end)}
    return mapping


def _straight(p) -> dict:
    if p['length'] <= 0.0:
        raise RoadError(f'length: must be > 0, got {p["length"]}')
    return {
        'name': 'straight',
        'lane_width': p['lane_width'],
        'half_width': p['half_width'],
        'planView': [{'type': 'line', 'length': p['length']}],
    }


def _crest(p) -> dict:
    R, L = p['radius'], p['length']
    if R <= 0.0:
        raise RoadError(f'radius: must be > 0, got {R}')
    if L <= 0.0:
        raise RoadError(f'length: must be > 0, got {L}')
    # parabolic vertical curve (road-design standard) z = (L/2)/R s - s^2/(2R): apex at L/2, z'' = -1/R
    return {
        'name': 'crest',
        'lane_width': p['lane_width'],
        'half_width': p['half_width'],
        'planView': [{'type': 'line', 'length': L}],
        'elevationProfile': [{'s': 0.0, 'a': 0.0, 'b': 0.5 * L / R, 'c': -0.5 / R, 'd': 0.0}],
    }


def _uturn(p) -> dict:
    q = dict(p, lead_in=p['straight_before'], lead_out=p['straight_after'])
    m = _turn_road('uturn', q, p['cross_slope'])
    return m


#: Built-in road parameters that are lengths [m] (bounded by MAX_ROAD_LENGTH before any road is built).
BUILTIN_LENGTH_PARAMS = frozenset(
    {'length', 'radius', 'spiral_length', 'lead_in', 'lead_out', 'straight_before', 'straight_after', 'bank_blend'}
)

_TURN = {'radius': 50.0, 'angle_deg': 90.0, 'spiral_length': 10.0, 'lead_in': 30.0, 'lead_out': 30.0}

#: name -> (defaults, builder(params) -> definition mapping). Documented parameters:
#:   straight: length [m]
#:   flat_turn: radius [m] of the arc, angle_deg = total heading change (+ left), spiral_length [m] of each
#:       clothoid (entry and exit; 0 = plain arc), lead_in / lead_out [m] straights
#:   banked_turn: as flat_turn + cross_slope = tan(bank) (+ on-camber), bank_blend [m] (C1 cubic ramp of the
#:       bank on the straights; full bank on the whole turn incl. clothoids)
#:   crest: radius [m] vertical radius at the apex (parabolic vertical curve), length [m]; apex at length/2
#:   uturn: radius 25 m, angle_deg 180, cross_slope -0.30 (off-camber), straight_before 60 m, straight_after
#:       40 m, bank_blend 20 m, spiral_length 0 (plain arc: the circular part is exactly radius x 180 deg and the
#:       straights are antiparallel, the paper's U-turn; set spiral_length > 0 for clothoid entry/exit, which
#:       then shortens the circular part since angle_deg is the total heading change)
#: all: lane_width [m] (3.5), half_width [m] (6). The reference line is the lane centre (lane_offset 0).
BUILTIN_ROADS: dict[str, tuple[dict[str, float], Callable[[dict], dict]]] = {
    'straight': ({'length': 100.0, **_COMMON_DEFAULTS}, _straight),
    'flat_turn': ({**_TURN, **_COMMON_DEFAULTS}, lambda p: _turn_road('flat_turn', p, 0.0)),
    'banked_turn': (
        {**_TURN, 'lead_in': 40.0, 'lead_out': 40.0, 'cross_slope': 0.10, 'bank_blend': 20.0, **_COMMON_DEFAULTS},
        lambda p: _turn_road('banked_turn', p, p['cross_slope']),
    ),
    'crest': ({'radius': 150.0, 'length': 80.0, **_COMMON_DEFAULTS}, _crest),
    'uturn': (
        {
            'radius': 25.0,
            'angle_deg': 180.0,
            'cross_slope': -0.30,
            'straight_before': 60.0,
            'straight_after': 40.0,
            'bank_blend': 20.0,
            'spiral_length': 0.0,
            **_COMMON_DEFAULTS,
        },
        _uturn,
    ),
}


def builtin_road_defaults(name: str) -> dict[str, float]:
    """Default parameters of built-in road ``name``."""
    if name not in BUILTIN_ROADS:
        raise RoadError(f'unknown built-in road {name!r} (known: {", ".join(BUILTIN_ROADS)})')
    return dict(BUILTIN_ROADS[name][0])


def parse_road_params(params: Mapping[str, Any] | list[str] | None) -> dict[str, float]:
    """Parse road parameters: a mapping key -> number / numeric string, or a list of ``'key=value'`` strings."""
    if params is None:
        return {}
    items: list[tuple[str, Any]]
    if isinstance(params, Mapping):
        items = list(params.items())
    else:
        items = []
        for entry in params:
            if not isinstance(entry, str) or '=' not in entry:
                raise RoadError(f'road parameter {_short(entry)}: expected key=value')
            k, v = entry.split('=', 1)
            items.append((k.strip(), v.strip()))
    out: dict[str, float] = {}
    for k, v in items:
        try:
            if isinstance(v, bool):
                raise ValueError
            f = float(v)
        except (TypeError, ValueError):
            raise RoadError(f'road parameter {str(k)[:80]}: expected a number, got {_short(v)}') from None
        if not math.isfinite(f):
            raise RoadError(f'road parameter {str(k)[:80]}: expected a finite number, got {_short(v)}')
        out[str(k)] = f
    return out
