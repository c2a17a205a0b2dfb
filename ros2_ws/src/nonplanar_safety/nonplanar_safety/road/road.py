""":class:`Road`: a road surface defined like one ASAM OpenDRIVE road (format: :mod:`.road_yaml`).

Conventions (world ``map`` ENU, z up, SI units): ``s`` is the plan-view arc length of the reference line
(OpenDRIVE's s), ``y`` the lateral coordinate along the banked cross-section, positive to the left; curvature
positive for a left turn; superelevation ``phi`` positive raises the left edge; the built-in ``cross_slope`` is
positive on-camber; the surface is ``x(s, y) = c(s) + y a(s) + h(y) b(s)`` with closed-form partials. A route of
roads joined with lateral offsets has a piecewise constant ``reference_shift`` c(s): every quantity of the
segment is then evaluated at ``y + c(s)`` (y is the route's lateral coordinate). The full
conventions, the partials, the road YAML format, the mapping from OpenDRIVE and the limits are in
``docs/conventions.md``, the one place they are documented.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .errors import RoadError
from .friction import FrictionProfile
from .planview import PlanView
from .profiles import Poly3Profile
from .road_yaml import ParsedRoad, parse_road_mapping, read_road_yaml
from .surface import Surface, SurfacePartials

__all__ = ['Road']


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
            then the MINIMUM width over the road (conservative for scalar consumers; 0 where the lane opens
            from or closes to zero width).
        half_width: |y| limit of the drivable surface [m].
        y_min, y_max: its lateral extent [m], ``-half_width <= y_min < y_max <= half_width`` (the whole
            ``[-half_width, half_width]`` unless the definition narrows it; the fold check and the localizer use
            it).
        plan: the :class:`~nonplanar_safety.road.planview.PlanView`.
        elevation_profile, superelevation_profile, shape_profile: :class:`Poly3Profile`.
        reference_shift: piecewise constant :class:`Poly3Profile` c(s) [m] (``a`` only) or None: the surface
            point at ``(s, y)`` is the cross-section point at ``y + c(s)`` of the reference line (the lane
            profiles are in y).
        friction_profile: the adherence the definition states along s (:class:`~.friction.FrictionProfile`,
            unknown everywhere when it states none); :meth:`friction` reads it, the same at every y.
        definition: the normalised definition mapping (round-trips through :meth:`from_mapping`).
        warnings: what an importer accepted within its tolerances and smoothed or noted (one sentence each,
            naming the element; e.g. a followed lane of zero width), empty for a road read as defined.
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
        reference_shift: Poly3Profile | None = None,
        y_min: float | None = None,
        y_max: float | None = None,
        friction: FrictionProfile | None = None,
    ):
        self.name = name
        self.plan = plan
        self.elevation_profile = elevation
        self.superelevation_profile = superelevation
        self.shape_profile = shape
        self.lane_width = float(lane_width)
        self.lane_offset = float(lane_offset)
        self.half_width = float(half_width)
        self.y_min = -self.half_width if y_min is None else float(y_min)
        self.y_max = self.half_width if y_max is None else float(y_max)
        self.s_min = 0.0
        self.s_max = float(plan.s_end)
        self.definition = dict(definition) if definition is not None else {}
        self.lane_center_profile = lane_center
        self.lane_width_profile = lane_width_profile
        self.reference_shift = None if reference_shift is None or reference_shift.is_zero else reference_shift
        self._zero_elevation = elevation.is_zero
        self._zero_bank = superelevation.is_zero
        self._zero_shape = shape.is_zero
        self._flat = self._zero_elevation and self._zero_bank and self._zero_shape
        self.friction_profile = FrictionProfile.unknown() if friction is None else friction
        self.warnings: tuple[str, ...] = ()

    # ---------------------------------------------------------------- construction
    @classmethod
    def from_mapping(cls, data: Any, default_name: str = 'road') -> Road:
        """Validate an OpenDRIVE-like definition mapping (the YAML document) and build the road
        (:func:`~.road_yaml.parse_road_mapping`).

        Raises:
            RoadError: naming the field, for any malformed content.
        """
        return cls._from_parsed(parse_road_mapping(data, default_name))

    @classmethod
    def from_yaml(cls, path: str | Path) -> Road:
        """Load and validate a road YAML file (at most :data:`~.bounds.MAX_YAML_BYTES`, read with
        :func:`~.bounds.read_bounded`). Raises :class:`RoadError` (also for unreadable / bad YAML)."""
        return cls._from_parsed(read_road_yaml(path))

    @classmethod
    def _from_parsed(cls, p: ParsedRoad) -> Road:
        return cls(
            p.name,
            p.plan,
            p.elevation,
            p.superelevation,
            p.shape,
            p.lane_width,
            p.lane_offset,
            p.half_width,
            p.definition,
            p.lane_center,
            p.lane_width_profile,
            p.reference_shift,
            p.y_min,
            p.y_max,
            p.friction,
        )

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
        """Sorted s [m] where x_ss may jump (plan elements, elevation, superelevation and shift records)."""
        shift = self.reference_shift.start if self.reference_shift is not None else np.zeros(0)
        profiles = [self.elevation_profile.start, self.superelevation_profile.start, shift]
        pts = np.concatenate([self.plan.breakpoints, *profiles, [self.s_max]])
        return np.unique(pts[(pts >= self.s_min) & (pts <= self.s_max)])

    @property
    def lateral_breakpoints(self) -> np.ndarray:
        """y [m] where x_yy may jump (shape record starts, for every value of the reference shift)."""
        if self.shape_profile.is_zero:
            return np.zeros(0)
        if self.reference_shift is None:
            return self.shape_profile.start[1:].copy()
        return np.unique(self.shape_profile.start[1:, None] - self.reference_shift.coeffs[None, :, 0])

    def planar(self) -> Road:
        """Same plan view and lanes on flat ground (z = 0, no bank, no shape): the planar road model."""
        d = dict(self.definition)
        d['name'] = self.name + '_planar'
        d['elevationProfile'] = []
        d['lateralProfile'] = {}
        zero = Poly3Profile.zero()
        return self._rebuilt(d, elevation=zero, superelevation=zero, shape=zero)

    def with_friction(self, friction: FrictionProfile) -> Road:
        """This road with ``friction`` as its stated adherence (replacing the definition's ``friction`` records).

        Raises:
            RoadError: a record outside the road [0, s_max).
        """
        if friction.start.size and not (friction.start[0] >= 0.0 and friction.start[-1] < self.s_max):
            raise RoadError(
                f'friction: records from s = {friction.start[0]:g} to {friction.start[-1]:g} m, outside the road '
                f'[0, {self.s_max:g})'
            )
        d = dict(self.definition)
        d.pop('friction', None)
        if friction.start.size:
            d['friction'] = friction.to_records()
        return self._rebuilt(d, friction=friction)

    def _rebuilt(self, definition: dict, **changes) -> Road:
        """A road of ``definition`` with this road's parts, except the profiles or friction in ``changes``; it keeps
        this road's warnings."""
        parts = {
            'elevation': self.elevation_profile,
            'superelevation': self.superelevation_profile,
            'shape': self.shape_profile,
            'friction': self.friction_profile,
        }
        parts.update(changes)
        out = Road(
            definition.get('name', self.name),
            self.plan,
            lane_width=self.lane_width,
            lane_offset=self.lane_offset,
            half_width=self.half_width,
            definition=definition,
            lane_center=self.lane_center_profile,
            lane_width_profile=self.lane_width_profile,
            reference_shift=self.reference_shift,
            y_min=self.y_min,
            y_max=self.y_max,
            **parts,
        )
        out.warnings = self.warnings
        return out

    # ---------------------------------------------------------------- the surface
    def friction(self, s_lo, s_hi, y) -> np.ndarray:
        """Lowest stated adherence over [s_lo, s_hi] (the ``friction`` records; the same at every y) [1], NaN
        where none is stated."""
        s_lo, s_hi, _ = np.broadcast_arrays(np.asarray(s_lo, float), np.asarray(s_hi, float), np.asarray(y, float))
        return self.friction_profile.lowest(s_lo, s_hi)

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
        if self.reference_shift is not None:  # y of the segment's own reference line (piecewise constant shift)
            y1 = y1 + self.reference_shift.evaluate(s1)[0]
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
