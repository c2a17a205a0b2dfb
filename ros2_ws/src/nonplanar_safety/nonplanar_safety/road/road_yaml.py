"""The road definition format (the road YAML schema): validation of a definition mapping into a :class:`ParsedRoad`.

A road definition is the mapping of a road YAML file, of a built-in road (:mod:`~nonplanar_safety.road.builtin`)
or of an OpenDRIVE road (:mod:`~nonplanar_safety.road.opendrive`). :func:`parse_road_mapping` checks every field
(numbers, known keys, a continuous plan view, sorted and continuous profile records, the lanes, the limits of
:mod:`~nonplanar_safety.road.bounds`) and returns the parts :class:`~nonplanar_safety.road.road.Road` is built
from; :func:`read_road_yaml` reads and parses a road YAML file first. Every error is a :class:`RoadError` naming
the field. The format and its conventions are documented in ``docs/conventions.md``.
"""

from __future__ import annotations

import functools
import math
import re
from collections.abc import Mapping, Sequence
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
from .friction import MAX_MU, MIN_MU, FrictionProfile
from .planview import ELEMENT_TYPES, PlanElement, PlanView, poly3_parameter_scale, wrap_angle
from .profiles import Poly3Profile, record_extremes

__all__ = [
    'HDG_TOL',
    'FOLD_LIMIT',
    'LANE_WIDTH_TOL',
    'MIN_ELEMENT_LENGTH',
    'POS_TOL',
    'ParsedRoad',
    'parse_plan_view',
    'parse_road_mapping',
    'read_road_yaml',
]

#: [m] plan-view position continuity
POS_TOL = 1e-3
#: [rad] plan-view heading continuity
HDG_TOL = 1e-3
#: [m] position continuity at a ``reference_shift`` joint, where one road of a route starts at its own x, y, hdg:
#: an importer joins roads whose followed lane centres meet within this (opendrive.JOINT_GAP_TOL: CARLA towns
#: leave 1.1-1.8 mm between roads), so the surface check across the joint allows it at the lane centre, plus
#: HDG_TOL over the lever arm to the far edge (:func:`_check_shift_joints`)
JOINT_POS_TOL = 2.5e-3
#: [m] shortest plan-view element (shorter ones, down to denormals, make a spiral's curvature rate overflow; the
#: OpenDRIVE importer merges a shorter geometry record into its neighbour: :mod:`~.opendrive`)
MIN_ELEMENT_LENGTH = 1e-6
#: [m] a reference_shift joint matches an element start within this (both are sums of the element lengths,
#: in different order: rounding only; well below the shortest element)
_JOINT_S_TOL = 1e-7
_PROFILE_TOL = 1e-4  # [m] or [rad] profile value continuity
#: [m] a ``lane_width_profile`` may be this far below zero (a lane opening from or closing to zero width: the
#: re-expanded cubic records round about zero); narrower than this a lane has zero width. Zero width is accepted
#: (the surface does not depend on the lane; where the lane is closed its centre is its border), negative refused.
LANE_WIDTH_TOL = 1e-3
#: Largest curvature x lateral offset, k (y + c), on the surface: at 1 the cross-section passes through the centre
#: of curvature and the surface folds over itself; 0.95 keeps the surface's x_s at least 5 % of the reference's.
FOLD_LIMIT = 0.95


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


def parse_plan_view(
    items: list,
    shift: Poly3Profile | None = None,
    *,
    names: Sequence[str] | None = None,
    gap_tol: float = POS_TOL,
    notes: list[str] | None = None,
) -> list[PlanElement]:
    """Validated plan-view elements of a ``planView`` list (RoadError naming the element and field).

    Every element after the first starts where the previous one ends (its end pose, :meth:`PlanElement.end_pose`):
    the plan view is continuous by construction, and its own ``x``, ``y``, ``hdg``, ``s`` (optional) are checked
    against that end, ``s`` within POS_TOL, ``hdg`` within HDG_TOL, the position ``(x, y)`` within ``gap_tol``
    [m] (default POS_TOL; tools/road_survey.py passes inf to measure the gaps). A position more than POS_TOL but at
    most ``gap_tol`` off is accepted, the element still starting at the previous end, and noted in ``notes``
    (when given; one sentence naming the element, the gap and the tolerance).

    With a ``reference_shift`` c(s), an element starting at a shift joint starts at its own ``x``, ``y``
    (required there: the reference line jumps; the surface's continuity across the joint is checked with the
    profiles, by :func:`parse_road_mapping`) and its own ``hdg`` (within HDG_TOL of the previous end heading;
    default that heading).
    Every joint must be at an element start.

    ``names``: the name of each item in errors and notes (default ``planView[i]``; the OpenDRIVE importer
    passes the XML element, ``road 7 / planView / geometry[3]``); a field is named ``<name>.<key>``.
    """
    joints = {} if shift is None else {float(s): i for i, s in enumerate(shift.start) if i > 0}
    matched: set[int] = set()
    if not items:
        raise RoadError('planView: expected at least one element')
    if len(items) > MAX_PLAN_ELEMENTS:
        raise RoadError(f'planView: {len(items)} elements, more than the limit of {MAX_PLAN_ELEMENTS}')
    elements: list[PlanElement] = []
    common = {'type', 'length', 's', 'x', 'y', 'hdg'}
    total = 0.0
    for i, raw in enumerate(items):
        where = f'planView[{i}]' if names is None else names[i]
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
        if not length >= MIN_ELEMENT_LENGTH:
            # Shorter elements (down to denormals) make a spiral's curvature rate overflow to inf/NaN.
            raise RoadError(f'{where}.length: must be >= {MIN_ELEMENT_LENGTH} m, got {length}')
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
            j = next((j for s_j, j in joints.items() if abs(s_j - s0) <= _JOINT_S_TOL), None)
            at_joint = None
            if j is not None:  # a shift joint: the next reference line starts where it says
                matched.add(j)
                x0, y0 = _num(raw, 'x', where), _num(raw, 'y', where)
                at_joint = _num(raw, 'hdg', where, h0)
            if 's' in raw and abs(_num(raw, 's', where) - s0) > POS_TOL:
                raise RoadError(f'{where}.s: discontinuous plan view: {raw["s"]} != end of previous element {s0:.6f}')
            if j is None:
                _check_plan_gap(raw, (x0, y0), where, gap_tol, notes)
            if 'hdg' in raw and abs(wrap_angle(_num(raw, 'hdg', where) - h0)) > HDG_TOL:
                raise RoadError(
                    f'{where}.hdg: discontinuous plan view: {raw["hdg"]} != end heading of previous element {h0:.6f}'
                )
            if at_joint is not None:
                h0 = at_joint
        elem = PlanElement(kind, s0, length, x0, y0, h0, k0, k1, coeffs, p_scale)
        if coeffs:
            pv = PlanView([elem]).evaluate(np.array([s0, s0 + length]))
            elem = PlanElement(kind, s0, length, x0, y0, h0, *map(float, pv.curvature), coeffs, p_scale)
            _check_curvature(elem.max_abs_curvature, f'{where}: {kind} curvature')
        elements.append(elem)
    missing = sorted(set(joints.values()) - matched)
    if missing:
        j = missing[0]
        raise RoadError(
            f'reference_shift[{j}].s: {shift.start[j]} is not at the start of a planView element '  # type: ignore[union-attr]
            '(a shift joins two reference lines: it must be where one element ends and the next starts)'
        )
    return elements


def _check_plan_gap(
    raw: Mapping, end: tuple[float, float], where: str, gap_tol: float, notes: list[str] | None
) -> None:
    """:func:`parse_plan_view`: the element's ``x``, ``y`` (each optional) against the previous element's ``end``
    [m]: refused beyond ``gap_tol`` (naming the field that is off most), noted in ``notes`` beyond POS_TOL."""
    off = {key: _num(raw, key, where) - val for key, val in zip('xy', end, strict=True) if key in raw}
    gap = math.hypot(*off.values()) if off else 0.0
    if gap <= POS_TOL:
        return
    if not gap <= gap_tol:  # also NaN
        key = max(off, key=lambda k: abs(off[k]))
        raise RoadError(
            f'{where}.{key}: discontinuous plan view: {raw[key]} != end of previous element {end["xy".index(key)]:.6f} '
            f'(the element starts {gap:.4g} m from there; tolerance {gap_tol:g} m)'
        )
    if notes is not None:
        notes.append(
            f'{where}: x, y are {gap:.3g} m from the end of the previous element as imported (tolerance '
            f'{gap_tol:g} m): it starts at that end, the plan view kept continuous'
        )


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
    if kind == 'paramPoly3' and (abs(coeffs[0]) > POS_TOL or abs(coeffs[4]) > POS_TOL):
        raise RoadError(
            f'{where}.aU: paramPoly3 must start at its element origin (aU = aV = 0), got {coeffs[0]}, {coeffs[4]}'
        )
    if kind == 'poly3' and abs(coeffs[4]) > POS_TOL:
        raise RoadError(f'{where}.a: poly3 must start at its element origin (a = 0), got {coeffs[4]}')
    return coeffs, p_scale


def _parse_profile(
    items: list, where: str, key: str, lo: float, hi: float, jumps: tuple[float, ...] = ()
) -> Poly3Profile:
    """Parse OpenDRIVE-style cubic records; ``key`` is the start field ('s' or 't'). A record starting at one
    of ``jumps`` (the ``reference_shift`` joints) is not required to continue the previous one: the surface
    continuity across those joints is checked instead (:func:`_check_shift_joints`)."""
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
        at_joint = any(abs(starts[i + 1] - s_j) <= _JOINT_S_TOL for s_j in jumps)
        if not at_joint and abs(end - coeffs[i + 1][0]) > _PROFILE_TOL:
            raise RoadError(
                f'{where}[{i + 1}].a: discontinuous profile: {coeffs[i + 1][0]} != end of previous record {end:.6f}'
            )
    return prof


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
    for values, (limit, what, why) in zip(record_extremes(prof, lo, hi), limits, strict=True):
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
    'reference_shift',
    'y_min',
    'y_max',
    'friction',
}


# --------------------------------------------------------------------------------------------------
# the whole definition
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ParsedRoad:
    """A validated road definition: the arguments of :class:`~nonplanar_safety.road.road.Road` (same names)."""

    name: str
    plan: PlanView
    elevation: Poly3Profile
    superelevation: Poly3Profile
    shape: Poly3Profile
    lane_width: float  #: [m] (with lane profiles: the minimum width over the road, 0 where the lane opens / closes)
    lane_offset: float  #: [m] (with lane profiles: the lane centre at s = 0)
    half_width: float  #: [m]
    definition: dict  #: the normalised definition mapping (round-trips through :func:`parse_road_mapping`)
    lane_center: Poly3Profile | None
    lane_width_profile: Poly3Profile | None
    reference_shift: Poly3Profile | None = None  #: piecewise constant c(s) [m] (``a`` only), None: no shift
    #: the lateral extent of the surface [m]: ``-half_width <= y_min < y_max <= half_width`` (default the whole
    #: ``[-half_width, half_width]``; an importer narrows it to the followed lane's side of the road)
    y_min: float | None = None
    y_max: float | None = None
    #: the adherence the definition states along s (``friction`` records); none stated: every value unknown
    friction: FrictionProfile = FrictionProfile.unknown()


def parse_road_mapping(data: Any, default_name: str = 'road') -> ParsedRoad:
    """Validate an OpenDRIVE-like definition mapping (the YAML document); ``default_name`` if it has no name.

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
    y_min, y_max = _lateral_extent(data, half_width)
    plan_items = _list(data, 'planView', '', required=True)
    shift = _parse_shift(_list(data, 'reference_shift', '', False))
    elements = parse_plan_view(plan_items, shift)
    s_plan = elements[-1].s0 + elements[-1].length
    if shift is not None:  # each joint exactly at its element's start (both are sums of lengths: rounding)
        s0s = np.array([e.s0 for e in elements])
        snapped = np.array([s0s[np.argmin(np.abs(s0s - s))] for s in shift.start])
        shift = Poly3Profile(snapped, shift.coeffs)
    if shift is not None and not shift.start[-1] < s_plan:
        raise RoadError(f'reference_shift[{len(shift.start) - 1}].s: {shift.start[-1]} outside the road [0, {s_plan})')
    center_items = _list(data, 'lane_center_profile', '', False)
    width_items = _list(data, 'lane_width_profile', '', False)
    center = width = None
    if not (center_items or width_items):
        if abs(lane_offset) + 0.5 * lane_width > half_width + 1e-9:
            raise RoadError(f'lane_offset: the lane (offset {lane_offset}, width {lane_width}) exceeds half_width')
        if not y_min - 1e-9 <= lane_offset - 0.5 * lane_width and lane_offset + 0.5 * lane_width <= y_max + 1e-9:
            raise RoadError(
                f'lane_offset: the lane (offset {lane_offset}, width {lane_width}) is not inside y_min / y_max '
                f'[{y_min}, {y_max}]'
            )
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
        if not wv.min() >= -LANE_WIDTH_TOL:  # also NaN
            i = int(np.nanargmin(wv)) if not np.isnan(wv).all() else 0
            raise RoadError(
                f'lane_width_profile: lane width {wv[i]:.4g} m < 0 at s = {probe[i]:.3f} '
                f'(tolerance {LANE_WIDTH_TOL} m: a lane may open from or close to zero width, not below)'
            )
        if not wv.max() > LANE_WIDTH_TOL:
            raise RoadError(f'lane_width_profile: the lane has zero width (below {LANE_WIDTH_TOL} m) everywhere')
        if not wv.max() <= MAX_LANE_WIDTH:
            i = int(np.argmax(wv))
            raise RoadError(
                f'lane_width_profile: lane width {wv[i]:.4g} m at s = {probe[i]:.3f} is wider than '
                f'{MAX_LANE_WIDTH} m (lanes are 2.5-5 m wide)'
            )
        reach = float(np.max(np.abs(cv) + 0.5 * wv))
        if not reach <= half_width + 1e-9:
            raise RoadError(f'lane_center_profile: the lane reaches |y| = {reach:.4g} m > half_width {half_width}')
        lo, hi = float(np.min(cv - 0.5 * wv)), float(np.max(cv + 0.5 * wv))
        if not (y_min - 1e-9 <= lo and hi <= y_max + 1e-9):
            raise RoadError(
                f'lane_center_profile: the lane spans y in [{lo:.4g}, {hi:.4g}] m, not inside y_min / y_max '
                f'[{y_min}, {y_max}]'
            )
        lane_width, lane_offset = max(float(wv.min()), 0.0), float(cv[0])
    jumps = tuple(float(s) for s in shift.start[1:]) if shift is not None else ()
    for i, e in enumerate(elements):
        # the surface spans y_k = y + c in [y_min + c, y_max + c] about the reference line of its segment
        # (c: reference_shift); it folds where k y_k reaches 1. max over y_k of k y_k = max(k (y_min + c),
        # k (y_max + c)), which is convex in k: its largest value is at the ends of the curvature's range (its end
        # values along a line / arc / spiral, its sampled min and max along a polynomial element)
        c = 0.0 if shift is None else float(shift.evaluate(np.array([e.s0]))[0][0])
        reach = max(k * (y + c) for k in e.curvature_range for y in (y_min, y_max))
        if reach >= FOLD_LIMIT:
            kmax = e.max_abs_curvature
            at = '' if c == 0.0 else f' (planView[{i}], reference shift {c:g} m)'
            extent = (
                f'half_width{at}: {half_width} m'
                if (y_min, y_max) == (-half_width, half_width)
                else f'y_min / y_max{at}: [{y_min:.6g}, {y_max:.6g}] m'
            )
            raise RoadError(
                f'{extent} is too wide for the tightest curvature {kmax:.4g} 1/m '
                f'(the surface would fold over itself; need curvature * (y + shift) < {FOLD_LIMIT} across the surface) '
                f'at planView[{i}], s = {e.s0:.6g}..{e.s0 + e.length:.6g} m'
            )
    plan = PlanView(elements)
    s_end = plan.s_end
    elev = _parse_profile(_list(data, 'elevationProfile', '', False), 'elevationProfile', 's', 0.0, s_end, jumps)
    lateral = data.get('lateralProfile') or {}
    lateral = _check_keys(lateral, {'superelevation', 'shape'}, 'lateralProfile')
    sup = _parse_profile(
        _list(lateral, 'superelevation', 'lateralProfile.', False),
        'lateralProfile.superelevation',
        's',
        0.0,
        s_end,
        jumps,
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
    if shift is not None:
        _check_shift_joints(elements, elev, sup, shape, shift, y_min, y_max)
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
    if shift is not None:
        definition['reference_shift'] = [dict(r) for r in data['reference_shift']]
    if 'y_min' in data:
        definition['y_min'], definition['y_max'] = y_min, y_max
    friction = _parse_friction(_list(data, 'friction', '', False), s_end)
    if friction.start.size:
        definition['friction'] = friction.to_records()
    return ParsedRoad(
        name, plan, elev, sup, shape, lane_width, lane_offset, half_width, definition, center, width, shift,
        y_min, y_max, friction,
    )  # fmt: skip


def _parse_friction(items: list, s_end: float) -> FrictionProfile:
    """The ``friction`` records ``{s, mu}``: strictly increasing s in [0, s_end), mu a number in
    [MIN_MU, MAX_MU] or null (unknown from that station on); each holds to the next record, the last to the end."""
    starts, values = [], []
    for i, raw in enumerate(items):
        w = f'friction[{i}]'
        _check_keys(raw, {'s', 'mu'}, w)
        st = _num(raw, 's', w)
        if starts and st <= starts[-1]:
            raise RoadError(f'{w}.s: records must be sorted by strictly increasing s ({st} <= {starts[-1]})')
        if not 0.0 <= st < s_end:
            raise RoadError(f'{w}.s: {st} outside the road [0, {s_end})')
        if 'mu' not in raw:
            raise RoadError(f'{w}.mu: missing (a number, or null where the adherence is unknown)')
        mu = math.nan if raw['mu'] is None else _num(raw, 'mu', w)
        if not (math.isnan(mu) or MIN_MU <= mu <= MAX_MU):
            raise RoadError(f'{w}.mu: {mu} outside [{MIN_MU}, {MAX_MU}] (ice to racing slicks; null: unknown)')
        starts.append(st)
        values.append(mu)
    return FrictionProfile(np.array(starts, dtype=float), np.array(values, dtype=float))


def _lateral_extent(data: Mapping, half_width: float) -> tuple[float, float]:
    """``(y_min, y_max)`` of the definition (both or neither; default ``(-half_width, half_width)``)."""
    if ('y_min' in data) != ('y_max' in data):
        raise RoadError('y_min: y_min and y_max go together (the lateral extent of the surface)')
    if 'y_min' not in data:
        return -half_width, half_width
    y_min, y_max = _num(data, 'y_min', 'road'), _num(data, 'y_max', 'road')
    if not -half_width - 1e-9 <= y_min < y_max <= half_width + 1e-9:
        raise RoadError(
            f'y_min / y_max: expected -half_width <= y_min < y_max <= half_width, got [{y_min}, {y_max}] with '
            f'half_width {half_width}'
        )
    return y_min, y_max


def _parse_shift(items: list) -> Poly3Profile | None:
    """The ``reference_shift`` records ``{s, c}``: a piecewise constant shift c(s) [m] of the lateral coordinate
    (the surface point of route coordinates (s, y) is the cross-section point at ``y + c(s)`` of the reference
    line), as a :class:`Poly3Profile` with only ``a``; None without records."""
    if not items:
        return None
    starts: list[float] = []
    values: list[float] = []
    for i, raw in enumerate(items):
        w = f'reference_shift[{i}]'
        _check_keys(raw, {'s', 'c'}, w)
        st, c = _num(raw, 's', w), _num(raw, 'c', w)
        if i == 0 and st != 0.0:
            raise RoadError(f'{w}.s: the first record must start at s = 0, got {st}')
        if starts and st <= starts[-1]:
            raise RoadError(f'{w}.s: records must be sorted by strictly increasing s ({st} <= {starts[-1]})')
        if not abs(c) <= MAX_HALF_WIDTH:
            raise RoadError(
                f'{w}.c: |c| = {abs(c):.6g} m is beyond {MAX_HALF_WIDTH} m (the shift moves y = 0 to another point '
                'of the same cross-section, which is at most that wide)'
            )
        starts.append(st)
        values.append(c)
    coeffs = np.zeros((len(values), 4))
    coeffs[:, 0] = values
    return Poly3Profile(np.array(starts), coeffs)


#: Points across the surface where the continuity at a reference-shift joint is checked.
_SHIFT_CHECK_POINTS = 9


def _check_shift_joints(
    elements: list[PlanElement],
    elev: Poly3Profile,
    sup: Poly3Profile,
    shape: Poly3Profile,
    shift: Poly3Profile,
    y_min: float,
    y_max: float,
) -> None:
    """RoadError naming the ``reference_shift`` record if the surface jumps at its joint.

    The surface point at ``(s, y)`` is evaluated from both sides of each joint ``s_j`` (the left side with the
    plan elements and profile records that start before ``s_j``, continued to ``s_j``) at
    :data:`_SHIFT_CHECK_POINTS` y in ``[y_min, y_max]``. Tolerance: ``JOINT_POS_TOL + HDG_TOL * (y_max - y_min)``,
    the joint's position tolerance plus the heading tolerance over the largest lever arm across the surface
    (a joint matched at one lateral point within JOINT_POS_TOL, within HDG_TOL in heading, opens by that much at
    the far edge).
    """
    y = np.linspace(y_min, y_max, _SHIFT_CHECK_POINTS)
    tol = JOINT_POS_TOL + HDG_TOL * (y_max - y_min)
    for j in range(1, len(shift.start)):
        s_j = float(shift.start[j])
        at = np.full_like(y, s_j)
        n_el = sum(1 for e in elements if e.s0 < s_j - _JOINT_S_TOL)  # the elements before the joint
        sides = []
        for left in (True, False):
            pv = PlanView(elements[:n_el] if left else elements[n_el:]).evaluate(at)
            vals = []
            for prof in (elev, sup, shift):
                # the records before the joint (continued to it), or from it on
                m = int(np.sum(prof.start < s_j - _JOINT_S_TOL))
                keep = slice(0, max(m, 1)) if left else slice(m if m < len(prof.start) else m - 1, None)
                part = Poly3Profile(prof.start[keep], prof.coeffs[keep])
                vals.append(part.evaluate(at)[0])
            z, phi, c = vals
            yk = y + c
            h = shape.evaluate(yk)[0]
            big_y = yk * np.cos(phi) - h * np.sin(phi)
            big_z = yk * np.sin(phi) + h * np.cos(phi)
            sides.append(
                np.stack([pv.x - big_y * np.sin(pv.heading), pv.y + big_y * np.cos(pv.heading), z + big_z], -1)
            )
        jump = np.linalg.norm(sides[1] - sides[0], axis=-1)
        i = int(np.argmax(jump))
        if not jump[i] <= tol:
            dc = shift.coeffs[j, 0] - shift.coeffs[j - 1, 0]
            raise RoadError(
                f'reference_shift[{j}]: the surface jumps by {jump[i]:.4g} m at s = {s_j:.6g}, y = {y[i]:.4g} '
                f'(tolerance {tol:.3g} m): with the shift c changing by {dc:.6g} m '
                'the next reference line must start (old c - new c) along the left normal of the previous one, '
                'with the same heading'
            )


def read_road_yaml(path: str | Path) -> ParsedRoad:
    """Read and validate a road YAML file (at most :data:`~.bounds.MAX_YAML_BYTES`, read with
    :func:`~.bounds.read_bounded`); the road is named after the file unless it names itself.

    Raises:
        RoadError: also for an unreadable file or bad YAML; the message names the path.
    """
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
        return parse_road_mapping(data, default_name=p.stem)
    except RoadError as exc:
        raise RoadError(f'{name}: {exc}') from None
