"""Lanelet2 (.osm) import: a sequence of lanelets, in driving order, as a :class:`~.road.Road`.

Lanelet2 (the map format of Autoware) stores a lanelet as a left and a right bound, polylines of 3-D points
(latitude, longitude and the ``ele`` tag). The importer turns a lanelet sequence into the road definition
mapping of :meth:`Road.from_mapping <nonplanar_safety.road.road.Road.from_mapping>` (the road YAML format of
``docs/conventions.md``), so every validation of the road library applies; :func:`lanelet2_definition` returns
that mapping. The map is read by the ``lanelet2`` package itself (``lanelet2.io.loadRobust``).

How the road is built:

* **Projection**: ``lanelet2.projection.UtmProjector`` with an origin (``origin='lat,lon'``, default: the
  first ``node`` of the file), as lanelet2's own examples and Autoware's UTM map projector do: ``map`` x, y
  [m] are UTM easting / northing minus the origin's (east / north, ENU), z is the ``ele`` tag [m]. UTM's
  scale factor (0.9996 on the central meridian, up to about 1.001 at a zone's edge) is kept: positions are
  those of Autoware's ``map`` frame, not ground distances.
* **Lanelet sequence**: ``road_id='101,102,103'`` (ids in driving order), or ONE id: that lanelet and its
  successors in lanelet2's routing graph (German traffic rules, vehicle), followed while there is exactly one
  (it stops at a fork, a merge into a lanelet already taken, or the map's end). Consecutive lanelets must
  connect: the end points of both bounds of one equal the start points of the next within
  :data:`JOIN_TOL`. Given ids are driven along their stored direction; a successor that the routing graph gives
  inverted (a two-way lanelet driven against its direction) is taken as the graph gives it.
* **Centreline** (own, not lanelet2's ``centerline``, which is computed in single precision, ~1e-7 m): per
  lanelet, both bounds are parametrised by their normalised arc length; at every vertex parameter of either
  bound, the midpoint of the two bound points is a centreline point (points within :data:`MIN_POINT_SPACING`
  of the previous one dropped; spans longer than :data:`MAX_SPAN` get points on their chord).
* **Plan view**: a C2 cubic spline (``scipy.interpolate.CubicSpline``, not-a-knot ends) through the
  centreline points (x, y), re-parametrised by its own arc length (:data:`ARC_LENGTH_ITERATIONS` fixed-point
  passes, Gauss-Legendre arc length per span), converted span by span into ``paramPoly3`` records with
  ``pRange: arcLength`` (each span rotated into its start heading, so aU = aV = bV = 0). Heading and curvature
  are continuous at every point; s is the arc length of the spline.
* **Cross-section** at every centreline point (knot s_i): the horizontal normal line of the spline meets each
  bound (as a 3-D polyline; its x, y projected) at horizontal offset Y and height z (the first / last segment
  of the sequence's bound extended beyond its end: a lanelet's end line need not be normal to the centreline).
  The banked cross-section through the reference point (``docs/conventions.md``: Y = y cos(phi),
  Z = y sin(phi)) through both bound points gives ``tan(phi) = (z_L - z_R) / (Y_L - Y_R)`` (superelevation,
  left edge up positive), the reference line's elevation ``z = z_L - Y_L tan(phi)`` and the bounds' lateral
  coordinates ``y = Y / cos(phi)``: lane width ``y_L - y_R`` (along the banked section) and lane centre
  ``(y_L + y_R) / 2``. Each of the four is a C2 cubic spline in s, written as cubic records
  (``elevationProfile``, ``lateralProfile/superelevation``, ``lane_center_profile``, ``lane_width_profile``).
* ``half_width`` (the |y| limit of the surface): the largest |y| the lane reaches (the followed lane bounds the
  surface), unless given.

Bad input: not a regular file or larger than :data:`MAX_OSM_BYTES` (refused unread), malformed XML (line and
column), a root other than ``<osm>``, no lanelet relation, an unknown lanelet id (with lanelet2's parse errors, if
any), lanelets that do not connect, a bound that does not reach the normal line, a spline span longer than
:data:`MAX_SPAN_STRETCH` times its chord (bounds too irregular), non-numeric parameters, and every limit of the road
library (its record index, ``planView[3]``, is mapped back to the lanelet of that span): :class:`RoadError` naming
the file and the element (``lanelet 102``, ``lanelet 102 / left bound (way 7)``, ``lanelet 102 (s = 12.000 m)``).
"""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np

from .bounds import MAX_HALF_WIDTH, MAX_PLAN_ELEMENTS, MAX_ROAD_LENGTH, read_bounded, shown_path
from .errors import RoadError, short_repr
from .road import Road

__all__ = [
    'LANELET2_PARAMS',
    'arc_length_spline',
    'is_lanelet2',
    'lanelet2_definition',
    'lanelet_sequence',
    'load_lanelet2',
    'parse_lanelet_ids',
    'plan_view_records',
]

#: Parameters accepted by :func:`~nonplanar_safety.road.loading.load_road` for an .osm file.
LANELET2_PARAMS = ('road_id', 'origin', 'half_width')
#: Largest Lanelet2 file read [bytes]: bounds the memory of the XML check before lanelet2 parses the file.
MAX_OSM_BYTES = 64 * 1024 * 1024
#: [m] consecutive lanelets connect when both bounds' end and start points are this close (lanelet2 maps
#: share the points, distance 0; 1 mm is the plan-view continuity tolerance of the road library).
JOIN_TOL = 1e-3
#: [m] centreline points closer than this to the previous one are dropped: where the two bounds have vertices a
#: few cm apart in arc length, the midpoints zigzag by millimetres over centimetres, which an interpolating
#: spline turns into curvature peaks of several 1/m (seen on lanelet2's mapping_example.osm).
MIN_POINT_SPACING = 0.1
#: [m] longest centreline span: longer chords get points on them, so that the spline follows the map's polyline
#: (a straight chord stays straight) instead of swinging out between sparse points next to dense ones.
MAX_SPAN = 10.0
#: A span of the fitted spline longer than this many times its chord is refused (the fit swings out: points
#: too irregular), instead of letting the arc-length re-parametrisation diverge.
MAX_SPAN_STRETCH = 1.5
#: Fixed-point passes of the arc-length re-parametrisation: the first refits the chord-length spline by its arc
#: length, each further pass reduces |parameter - arc length| at the knots by a factor of about (h k)^2.
ARC_LENGTH_ITERATIONS = 4
_GAUSS_NODES, _GAUSS_WEIGHTS = np.polynomial.legendre.leggauss(8)  # exact for polynomials to degree 15
#: [m] a bound must cross the centreline's normal within this distance (wider than any lane: MAX_LANE_WIDTH)
_MAX_BOUND_DISTANCE = 50.0
_HALF_WIDTH_PROBE_PER_M = 8  # probes per metre for the default half_width (road_yaml checks at 4 per metre)
#: [m] added to the lane's reach for the default half_width: the road's s_end (a sum of element lengths) may differ
#: from the last knot by rounding, which moves road_yaml's probes by ~1e-12 m
_HALF_WIDTH_MARGIN = 1e-6


def is_lanelet2(name_or_path: str | Path) -> bool:
    """True if ``name_or_path`` names a Lanelet2 map file (suffix ``.osm``, any case)."""
    return Path(str(name_or_path)).suffix.lower() == '.osm'


def _lanelet2():
    """The lanelet2 modules (imported here: the rest of the road library works without the package)."""
    try:
        import lanelet2  # noqa: F401  (registers the submodules)
        from lanelet2 import io, projection, routing, traffic_rules
    except ImportError as exc:  # pragma: no cover - the package is in requirements/runtime.txt
        raise RoadError(f'Lanelet2 maps need the lanelet2 package (pip install lanelet2): {exc}') from None
    return io, projection, routing, traffic_rules


# --------------------------------------------------------------------------------------------------
# parameters and the file
# --------------------------------------------------------------------------------------------------
_LANELET_ID = re.compile(r'-?\d{1,19}')
_INT64_MAX = 2**63 - 1  # lanelet2 ids are int64


def parse_lanelet_ids(road_id: Any) -> list[int]:
    """Lanelet ids of ``road_id``: an int, ``'101'`` or ``'101,102,103'`` (RoadError naming the entry)."""
    if road_id is None:
        raise RoadError('road_id: give the lanelet id(s) to follow, e.g. road_id=101 or road_id=101,102,103')
    entries = [road_id] if isinstance(road_id, int) and not isinstance(road_id, bool) else str(road_id).split(',')
    ids = []
    for entry in entries:
        text = str(entry).strip()
        if not _LANELET_ID.fullmatch(text) or abs(int(text)) > _INT64_MAX:
            raise RoadError(f'road_id: lanelet id {short_repr(text)} is not an integer')
        ids.append(int(text))
    return ids


def _parse_origin(origin: Any) -> tuple[float, float] | None:
    if origin is None or (isinstance(origin, str) and not origin.strip()):
        return None
    parts = origin if isinstance(origin, list | tuple) else str(origin).split(',')
    try:
        lat, lon = (float(p) for p in parts)
    except (TypeError, ValueError):
        raise RoadError(f'origin: expected "lat,lon" in degrees, got {short_repr(origin)}') from None
    if not (-80.0 <= lat <= 84.0 and -180.0 <= lon <= 180.0):  # also NaN; UTM covers 80 S to 84 N
        raise RoadError(f'origin: lat {lat}, lon {lon} outside the UTM range (lat -80..84, lon -180..180 deg)')
    return lat, lon


def _first_node_origin(raw: bytes, name: str) -> tuple[float, float] | None:
    """Check that ``raw`` is OSM XML with lanelet relations; the (lat, lon) of its first node."""
    try:
        root = ET.fromstring(raw)
    except ET.ParseError as exc:
        line, col = exc.position
        raise RoadError(f'{name}: malformed XML at line {line}, column {col + 1}') from None
    if root.tag != 'osm':
        raise RoadError(f'{name}: not a Lanelet2 map: root element <{root.tag[:80]}>, expected <osm>')
    if not any(tag.get('k') == 'type' and tag.get('v') == 'lanelet' for tag in root.iterfind('relation/tag')):
        raise RoadError(f'{name}: not a Lanelet2 map: no <relation> with tag type=lanelet')
    node = root.find('node')
    if node is None:
        return None
    try:
        return float(node.get('lat', 'nan')), float(node.get('lon', 'nan'))
    except ValueError:
        raise RoadError(f'{name}: node {short_repr(node.get("id"))}: lat / lon is not a number') from None


def _load_map(path: Path, origin: Any):
    io, projection, routing, traffic_rules = _lanelet2()
    name = shown_path(path)
    raw = read_bounded(path, MAX_OSM_BYTES, 'Lanelet2 map')
    first = _first_node_origin(raw, name)
    lat_lon = _parse_origin(origin)
    if lat_lon is None:
        if first is None:
            raise RoadError(f'{name}: no <node>, and no origin given')
        try:
            lat_lon = _parse_origin(list(first))
        except RoadError as exc:
            raise RoadError(f'{name}: first node as the origin: {exc}') from None
    projector = projection.UtmProjector(io.Origin(*lat_lon))
    try:
        lanelet_map, errors = io.loadRobust(str(path), projector)
    except (RuntimeError, OSError, ValueError) as exc:
        raise RoadError(f'{name}: lanelet2 cannot read the map: {exc}') from None
    return lanelet_map, list(errors), (routing, traffic_rules)


# --------------------------------------------------------------------------------------------------
# the lanelet sequence
# --------------------------------------------------------------------------------------------------
def _xyz(linestring) -> np.ndarray:
    """(n, 3) [m] points of a lanelet2 line string."""
    return np.array([(p.x, p.y, p.z) for p in linestring], float).reshape(-1, 3)


def lanelet_sequence(lanelet_map, ids: list[int], lanelet2_modules=None, errors: list[str] | None = None) -> list:
    """The lanelets of ``ids`` (one id: it and its unique successors); RoadError for unknown / unconnected ones."""
    layer = lanelet_map.laneletLayer
    if len(layer) == 0:
        raise RoadError('not a Lanelet2 map: no lanelet')
    lanelets = []
    for lid in ids:
        if lid not in layer:
            hint = f' (lanelet2 parse errors: {"; ".join(e.strip() for e in errors[1:3])})' if errors else ''
            raise RoadError(f'lanelet {lid}: not in the map ({len(layer)} lanelets){hint}')
        lanelets.append(layer[lid])
    if len(ids) == 1 and lanelet2_modules is not None:
        routing, traffic_rules = lanelet2_modules
        rules = traffic_rules.create(traffic_rules.Locations.Germany, traffic_rules.Participants.Vehicle)
        graph = routing.RoutingGraph(lanelet_map, rules)
        seen = {lanelets[0].id}
        length = 0.0
        while length < MAX_ROAD_LENGTH:
            nxt = graph.following(lanelets[-1], False)  # successors, lane changes excluded
            if len(nxt) != 1 or nxt[0].id in seen:
                break
            lanelets.append(nxt[0])  # as the graph gives it: inverted where it drives a two-way lanelet backwards
            seen.add(nxt[0].id)
            length += float(np.sum(np.linalg.norm(np.diff(_xyz(nxt[0].leftBound)[:, :2], axis=0), axis=1)))
    for prev, cur in zip(lanelets, lanelets[1:], strict=False):
        for side in ('left', 'right'):
            end = _xyz(getattr(prev, f'{side}Bound'))[-1]
            start = _xyz(getattr(cur, f'{side}Bound'))[0]
            gap = float(np.linalg.norm(end - start))
            if not gap <= JOIN_TOL:
                raise RoadError(
                    f'lanelet {cur.id}: does not continue lanelet {prev.id}: its {side} bound starts {gap:.4g} m '
                    f'from the end of the previous one (tolerance {JOIN_TOL} m)'
                )
    return lanelets


def _bound_points(lanelet, side: str) -> np.ndarray:
    bound = getattr(lanelet, f'{side}Bound')
    pts = _xyz(bound)
    where = f'lanelet {lanelet.id} / {side} bound (way {bound.id})'
    if len(pts) < 2:
        raise RoadError(f'{where}: {len(pts)} point(s), need at least 2')
    if not np.all(np.isfinite(pts)):
        raise RoadError(f'{where}: a point is not finite')
    return pts


def _normalised_arc(pts: np.ndarray, where: str) -> np.ndarray:
    d = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(pts[:, :2], axis=0), axis=1))]
    if not d[-1] > MIN_POINT_SPACING:
        raise RoadError(f'{where}: the bound is {d[-1]:.3g} m long (a lanelet must have a length)')
    return d / d[-1]


def _interp_rows(u: np.ndarray, grid: np.ndarray, pts: np.ndarray) -> np.ndarray:
    return np.column_stack([np.interp(u, grid, pts[:, k]) for k in range(pts.shape[1])])


def _centreline(lanelets: list) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(centre (n, 2), left bound (m, 3), right bound (k, 3)) [m] of the sequence (module docstring), and the id
    of the lanelet each centre point comes from (n,)."""
    centre, left, right, owner = [], [], [], []
    for ll in lanelets:
        lp, rp = _bound_points(ll, 'left'), _bound_points(ll, 'right')
        ul = _normalised_arc(lp, f'lanelet {ll.id} / left bound (way {ll.leftBound.id})')
        ur = _normalised_arc(rp, f'lanelet {ll.id} / right bound (way {ll.rightBound.id})')
        u = np.unique(np.r_[ul, ur])
        centre.append(0.5 * (_interp_rows(u, ul, lp[:, :2]) + _interp_rows(u, ur, rp[:, :2])))
        owner.append(np.full(len(u), ll.id, dtype=np.int64))
        left.append(lp)
        right.append(rp)
    pts = np.vstack(centre)
    keep = [0]
    for i in range(1, len(pts)):
        if np.linalg.norm(pts[i] - pts[keep[-1]]) >= MIN_POINT_SPACING:
            keep.append(i)
    if len(keep) < 2:
        raise RoadError(f'lanelet {lanelets[0].id}: the lanelet sequence is shorter than {MIN_POINT_SPACING} m')
    keep[-1] = len(pts) - 1  # the sequence ends at its last point
    dense, ids = _densify(pts[keep], np.concatenate(owner)[keep], MAX_SPAN)
    return dense, np.vstack(left), np.vstack(right), ids


def _densify(pts: np.ndarray, owner: np.ndarray, max_span: float) -> tuple[np.ndarray, np.ndarray]:
    """``pts`` (n, 2) with points added on the chords so that no span is longer than ``max_span`` [m], and their
    ``owner`` ids (an added point: the owner of its span's start)."""
    out, ids = [pts[:1]], [owner[:1]]
    for i, (a, b) in enumerate(zip(pts[:-1], pts[1:], strict=True)):
        n = max(1, math.ceil(float(np.linalg.norm(b - a)) / max_span))
        out.append(a + (b - a) * (np.arange(1, n + 1) / n)[:, None])
        ids.append(np.r_[np.full(n - 1, owner[i]), owner[i + 1 : i + 2]])
    return np.vstack(out), np.concatenate(ids)


# --------------------------------------------------------------------------------------------------
# the plan view: arc-length C2 spline -> paramPoly3 records
# --------------------------------------------------------------------------------------------------
def _span_lengths(spline, knots: np.ndarray) -> np.ndarray:
    """Arc length [m] of each span of the (x, y) spline (8-point Gauss-Legendre per span)."""
    h = np.diff(knots)
    p = knots[:-1, None] + 0.5 * h[:, None] * (_GAUSS_NODES[None, :] + 1.0)
    speed = np.linalg.norm(spline(p.reshape(-1), 1), axis=1).reshape(p.shape)
    return 0.5 * h * (speed @ _GAUSS_WEIGHTS)


def arc_length_spline(points: np.ndarray):
    """C2 cubic spline ``(x, y)(s)`` [m] through ``points`` (n, 2) whose parameter s is its arc length at the
    knots (to ~1e-9 relative); returns ``(spline, knots (n,))`` (scipy CubicSpline, not-a-knot ends)."""
    from scipy.interpolate import CubicSpline

    knots = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))]
    spline = CubicSpline(knots, points, axis=0)
    for _ in range(ARC_LENGTH_ITERATIONS):
        knots = np.r_[0.0, np.cumsum(_span_lengths(spline, knots))]
        spline = CubicSpline(knots, points, axis=0)
    return spline, knots


def _rotate(v: np.ndarray, angle: float) -> tuple[float, float]:
    """The 2-vector ``v`` rotated counter-clockwise by ``angle`` [rad]."""
    c, s = math.cos(angle), math.sin(angle)
    return float(c * v[0] - s * v[1]), float(s * v[0] + c * v[1])


def plan_view_records(spline, knots: np.ndarray) -> list[dict[str, Any]]:
    """``paramPoly3`` records (``pRange: arcLength``) of the spline's spans, each in its start frame."""
    records = []
    c = spline.c  # (4, n - 1, 2): c[0] dp^3 + c[1] dp^2 + c[2] dp + c[3]
    for i in range(len(knots) - 1):
        d3, d2, d1, x0 = (c[k, i] for k in range(4))
        hdg = math.atan2(d1[1], d1[0])
        (bu, bv), (cu, cv), (du, dv) = (_rotate(v, -hdg) for v in (d1, d2, d3))
        records.append(
            {
                'type': 'paramPoly3',
                's': float(knots[i]),
                'x': float(x0[0]),
                'y': float(x0[1]),
                'hdg': hdg,
                'length': float(knots[i + 1] - knots[i]),
                'aU': 0.0,
                'bU': bu,
                'cU': cu,
                'dU': du,
                'aV': 0.0,
                'bV': bv,
                'cV': cv,
                'dV': dv,
                'pRange': 'arcLength',
            }
        )
    return records


# --------------------------------------------------------------------------------------------------
# the cross-section: bounds met by the normal lines
# --------------------------------------------------------------------------------------------------
def _meet(bound: np.ndarray, origin: np.ndarray, normal: np.ndarray, sign: float) -> tuple[np.ndarray, np.ndarray]:
    """Where the lines ``origin + lam normal`` (n, 2) first meet the polyline ``bound`` (m, 3) on the side
    ``sign * lam > 0``: (lam (n,), z (n,)); NaN where they do not within :data:`_MAX_BOUND_DISTANCE`.
    The first / last segment is extended beyond the bound's ends (the end points need not lie on the normal)."""
    p, q = bound[:-1, :2], bound[1:, :2]
    e = q - p  # (m, 2)
    lam = np.full(len(origin), np.nan)
    z = np.full(len(origin), np.nan)
    for k in range(0, len(origin), 256):  # blocks bound the (block, m) work arrays
        o, n = origin[k : k + 256, None, :], normal[k : k + 256, None, :]
        det = n[..., 0] * (-e[None, :, 1]) - n[..., 1] * (-e[None, :, 0])  # solve o + lam n = p + mu e
        r = p[None] - o
        with np.errstate(divide='ignore', invalid='ignore'):
            la = (r[..., 0] * (-e[None, :, 1]) - r[..., 1] * (-e[None, :, 0])) / det
            mu = (n[..., 0] * r[..., 1] - n[..., 1] * r[..., 0]) / det
        lo = np.zeros(len(e))
        hi = np.ones(len(e))
        lo[0], hi[-1] = -np.inf, np.inf
        ok = (mu >= lo - 1e-9) & (mu <= hi + 1e-9) & (sign * la > 0.0) & (np.abs(la) <= _MAX_BOUND_DISTANCE)
        score = np.where(ok, np.abs(la), np.inf)
        j = np.argmin(score, axis=1)
        rows = np.arange(len(j))
        found = np.isfinite(score[rows, j])
        lam[k : k + 256][found] = la[rows, j][found]
        m = mu[rows, j][found]
        z[k : k + 256][found] = bound[j[found], 2] + m * (bound[j[found] + 1, 2] - bound[j[found], 2])
    return lam, z


def _records(knots: np.ndarray, values: np.ndarray) -> list[dict[str, float]]:
    """Cubic records ``{s, a, b, c, d}`` of the C2 spline through (knots, values)."""
    from scipy.interpolate import CubicSpline

    c = CubicSpline(knots, values).c
    return [
        {'s': float(knots[i]), 'a': float(c[3, i]), 'b': float(c[2, i]), 'c': float(c[1, i]), 'd': float(c[0, i])}
        for i in range(len(knots) - 1)
    ]


def _profile_values(records: list[dict[str, float]], s: np.ndarray) -> np.ndarray:
    starts = np.array([r['s'] for r in records])
    i = np.clip(np.searchsorted(starts, s, side='right') - 1, 0, len(starts) - 1)
    ds = s - starts[i]
    a, b, c, d = (np.array([r[k] for r in records])[i] for k in 'abcd')
    return a + ds * (b + ds * (c + ds * d))


# --------------------------------------------------------------------------------------------------
# public API
# --------------------------------------------------------------------------------------------------
def lanelet2_definition(
    path: str | Path, road_id: Any = None, origin: Any = None, half_width: float | None = None
) -> dict[str, Any]:
    """The road definition mapping of a lanelet sequence of a Lanelet2 map (module docstring for the method).

    Args:
        path: the ``.osm`` file.
        road_id: lanelet ids in driving order (``'101,102'``), or one id (it and its unique successors).
        origin: ``'lat,lon'`` [deg] of the projection origin (``map`` x = y = 0); None: the file's first node.
        half_width: |y| limit of the surface [m]; None: the largest |y| the lane reaches.

    Raises:
        RoadError: naming the file and the element (see the module docstring).
    """
    return _build(path, road_id, origin, half_width)[0]


def _build(path, road_id, origin, half_width) -> tuple[dict[str, Any], np.ndarray]:
    """(definition, id of the lanelet of each plan-view element / profile record (n,))."""
    p = Path(path)
    ids = parse_lanelet_ids(road_id)
    lanelet_map, errors, modules = _load_map(p, origin)
    try:
        return _definition(p, lanelet_map, ids, modules, errors, half_width)
    except RoadError as exc:
        raise RoadError(f'{shown_path(path)}: {exc}') from None


def _definition(p: Path, lanelet_map, ids, modules, errors, half_width) -> tuple[dict[str, Any], np.ndarray]:
    lanelets = lanelet_sequence(lanelet_map, ids, modules, errors)
    centre, left, right, owner = _centreline(lanelets)
    if len(centre) - 1 > MAX_PLAN_ELEMENTS:
        raise RoadError(
            f'lanelet {lanelets[0].id}: {len(centre) - 1} centreline spans, more than the limit of '
            f'{MAX_PLAN_ELEMENTS} plan-view elements (see road.bounds)'
        )
    spline, knots = arc_length_spline(centre)
    stretch = np.diff(knots) / np.linalg.norm(np.diff(centre, axis=0), axis=1)
    if not np.max(stretch) <= MAX_SPAN_STRETCH:  # also NaN
        i = int(np.nanargmax(np.where(np.isfinite(stretch), stretch, np.inf)))
        raise RoadError(
            f'lanelet {owner[i]}: the centreline spline swings out between the points '
            f'({centre[i, 0]:.3f}, {centre[i, 1]:.3f}) and ({centre[i + 1, 0]:.3f}, {centre[i + 1, 1]:.3f}): '
            f'{stretch[i]:.3g} times the chord (the bounds are too irregular there)'
        )
    if knots[-1] > MAX_ROAD_LENGTH:
        raise RoadError(f'lanelet {lanelets[-1].id}: the sequence is {knots[-1]:.6g} m long, above {MAX_ROAD_LENGTH} m')
    tangent = spline(knots, 1)
    tangent /= np.linalg.norm(tangent, axis=1)[:, None]
    normal = np.column_stack([-tangent[:, 1], tangent[:, 0]])  # horizontal left normal
    lam_l, z_l = _meet(left, centre, normal, +1.0)
    lam_r, z_r = _meet(right, centre, normal, -1.0)
    for lam, side in ((lam_l, 'left'), (lam_r, 'right')):
        bad = np.flatnonzero(~np.isfinite(lam))
        if bad.size:
            i = int(bad[0])
            raise RoadError(
                f'lanelet {owner[i]} / {side} bound: does not cross the centreline normal at s = {knots[i]:.3f} m '
                f'(x {centre[i, 0]:.3f}, y {centre[i, 1]:.3f}) on its {side} within {_MAX_BOUND_DISTANCE} m'
            )
    tan_phi = (z_l - z_r) / (lam_l - lam_r)
    phi = np.arctan(tan_phi)
    z_ref = z_l - lam_l * tan_phi
    y_l, y_r = lam_l / np.cos(phi), lam_r / np.cos(phi)
    center_records = _records(knots, 0.5 * (y_l + y_r))
    width_records = _records(knots, y_l - y_r)
    if half_width is None:
        end = knots[-1]
        probe = np.union1d(  # a superset of the probes road_yaml checks the lane against (4 per metre)
            np.linspace(0.0, end, int(_HALF_WIDTH_PROBE_PER_M * end) + 2),
            np.r_[knots, np.linspace(0.0, end, max(2, int(4 * end) + 1))],
        )
        reach = np.abs(_profile_values(center_records, probe)) + 0.5 * _profile_values(width_records, probe)
        half_width = float(reach.max()) + _HALF_WIDTH_MARGIN
        if not half_width <= MAX_HALF_WIDTH:
            raise RoadError(
                f'lanelet {lanelets[0].id}: the lane reaches |y| = {half_width:.4g} m, beyond {MAX_HALF_WIDTH} m'
            )
    label = ','.join(str(ll.id) for ll in lanelets)
    definition = {
        'name': f'{p.stem}:lanelets {label}' if len(label) <= 60 else f'{p.stem}:lanelets {label[:60]}...',
        'half_width': float(half_width),
        'planView': plan_view_records(spline, knots),
        'elevationProfile': _records(knots, z_ref),
        'lateralProfile': {'superelevation': _records(knots, phi)},
        'lane_center_profile': center_records,
        'lane_width_profile': width_records,
    }
    return definition, owner[:-1]


#: An element of the road definition named by an index in a road library error (``planView[3].length: ...``).
_INDEXED_FIELD = re.compile(
    r'(planView|elevationProfile|lateralProfile\.superelevation|superelevation|lane_center_profile'
    r'|lane_width_profile)\[(\d+)\]'
)


def load_lanelet2(path: str | Path, road_id: Any = None, origin: Any = None, half_width: float | None = None) -> Road:
    """:class:`Road` of a lanelet sequence (:func:`lanelet2_definition`); RoadError naming file and element."""
    definition, owner = _build(path, road_id, origin, half_width)
    try:
        return Road.from_mapping(definition, default_name=Path(path).stem)
    except RoadError as exc:
        # the road library names the record (planView[3]); each record is one centreline span of one lanelet
        text = str(exc)
        found = _INDEXED_FIELD.search(text)
        if found and int(found.group(2)) < len(owner):
            i = int(found.group(2))
            where = f'lanelet {owner[i]} (s = {definition["planView"][i]["s"]:.3f} m)'
        else:
            last = owner[-1]
            where = f'lanelets {owner[0]}..{last}' if owner[0] != last else f'lanelet {last}'
        raise RoadError(f'{shown_path(path)}: {where}: {text}') from None
