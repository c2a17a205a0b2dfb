"""Limits of a road definition, each with its reason, and bounded reading of road files.

Every road (built-in, YAML, OpenDRIVE) is checked against these limits when it is built
(:meth:`~nonplanar_safety.road.road.Road.from_mapping`); a value beyond one is a
:class:`~nonplanar_safety.road.errors.RoadError` naming the field and the limit. The limits are
physical (no road is like that) and keep every array the road library builds from a definition bounded
(the longest road at the finest sampling the library uses, 4 samples per metre, is 400 000 samples).
The public maps the importer is tested on (esmini's test maps, CARLA Town01 / Town06) stay well inside
them; the largest values found there are given per limit.

Files are read with :func:`read_bounded`: a regular file only (a FIFO, a device such as ``/dev/zero`` or a
directory is refused without reading), at most the limit of its kind, and every failure to open it
(missing, too long a name, no permission) is a RoadError naming the path.
"""

from __future__ import annotations

import math
import os
import stat
from pathlib import Path

from .errors import RoadError

__all__ = [
    'MAX_YAML_BYTES',
    'MAX_XODR_BYTES',
    'MAX_ROAD_LENGTH',
    'MAX_COORDINATE',
    'MAX_LANE_WIDTH',
    'MAX_HALF_WIDTH',
    'MAX_CURVATURE',
    'MAX_ELEVATION',
    'MAX_SLOPE_ANGLE',
    'MAX_SLOPE',
    'MAX_SHAPE_HEIGHT',
    'MAX_PLAN_ELEMENTS',
    'MAX_PROFILE_RECORDS',
    'MAX_POLY_SPEED',
    'MAX_POLY3_SLOPE',
    'MAX_INT_DIGITS',
    'read_bounded',
    'shown_path',
]

#: Largest road YAML file [bytes]: 1 MiB. A hand-written road is a few kB; 20 000 line / arc elements (the most
#: allowed) take about 0.6 MB. Parsing YAML costs time and memory per scalar: the worst 1 MiB file (500 000 one-digit
#: scalars) took 22 s and 260 MB with both cores of the test machine busy (load 10), 4 MiB four times that.
MAX_YAML_BYTES = 1024 * 1024
#: Largest OpenDRIVE file [bytes]: 32 MiB, ten times the largest public map tested (CARLA Town06,
#: 3.0 MB). Parsing costs memory: 22 MB for Town06, up to 22 bytes per byte of file for a file of
#: tiny elements (measured), so at most about 0.7 GB.
MAX_XODR_BYTES = 32 * 1024 * 1024
#: Longest road (sum of the plan-view element lengths) [m]: 100 km, also the longest extent of a
#: RoadPatch in the message contract (``nonplanar_msgs_py.ROAD_PATCH_MAX_SPAN``). Public maps: 3 km.
MAX_ROAD_LENGTH = 100_000.0
#: Largest |x|, |y| of the plan view [m]: projected map coordinates (UTM northing) stay below 1e7 m.
MAX_COORDINATE = 2.0e7
#: Widest driving lane [m]: traffic lanes are 2.5-5 m wide (public maps: up to 6 m).
MAX_LANE_WIDTH = 20.0
#: Largest half width of the drivable surface [m] (public maps: 31.5 m, a road with 9 lanes a side).
MAX_HALF_WIDTH = 100.0
#: Largest plan-view curvature [1/m], i.e. a radius of at least 1 m: no vehicle turns tighter (a car's
#: turning circle has a radius of about 5 m; public maps: 0.2 1/m).
MAX_CURVATURE = 1.0
#: Largest |z| of the reference line [m]: the highest road is below 6 km, the lowest above -0.5 km.
MAX_ELEVATION = 10_000.0
#: Largest slope angle [rad] (69 deg) of the grade atan(dz/ds), the bank angle (superelevation) and the
#: cross-section shape atan(dh/dy): beyond it the surface is nearer a wall than a road. The steepest
#: public streets have grades of 0.35 (19 deg); test maps reach a grade of 1.5 (56 deg) and a 60 deg bank.
MAX_SLOPE_ANGLE = 1.2
#: tan(MAX_SLOPE_ANGLE) = 2.57, the largest grade |dz/ds| and shape slope |dh/dy| [1].
MAX_SLOPE = math.tan(MAX_SLOPE_ANGLE)
#: Largest |h| of the cross-section shape [m]: crowns and gutters are centimetres to decimetres high.
MAX_SHAPE_HEIGHT = 10.0
#: Most plan-view elements of one road: 100 km in 5 m pieces. Bounds the validation work, which is per element
#: (0.2-0.4 ms each, measured: 20 000 elements take 4-8 s).
MAX_PLAN_ELEMENTS = 20_000
#: Most records of one profile (elevation, superelevation, shape, lane centre, lane width).
MAX_PROFILE_RECORDS = 50_000
#: Largest plan-view speed |d(x, y)/ds| on a poly3 / paramPoly3 element [1]: above 2 the curve is more
#: than twice as long as its s range says (public maps: 0.998-1.006).
MAX_POLY_SPEED = 2.0
#: Largest |dv/du| of a poly3 element over [0, length] [1]: beyond it the cubic runs perpendicular to
#: its element's heading (within 1e-6 rad), and its arc length cannot be computed in float64.
MAX_POLY3_SLOPE = 1.0e6
#: Most digits of an integer in a road YAML file: no road quantity needs more than 30
#: (Python refuses to convert more than 4300, and a float holds less than 309).
MAX_INT_DIGITS = 30

_SHOWN_PATH_CHARS = 120


def shown_path(path: str | os.PathLike) -> str:
    """``path`` for an error message: as given, shortened to 120 characters (with its length) if longer."""
    text = os.fspath(path) if isinstance(path, os.PathLike) else str(path)
    text = text.replace('\0', '\\x00')
    if len(text) <= _SHOWN_PATH_CHARS:
        return text
    return f'{text[: _SHOWN_PATH_CHARS // 2]}...{text[-_SHOWN_PATH_CHARS // 4 :]} ({len(text)} characters)'


def read_bounded(path: str | os.PathLike, max_bytes: int, what: str) -> bytes:
    """The bytes of the regular file ``path``, at most ``max_bytes`` (``what`` names the kind of file in errors).

    The file is opened without blocking (a FIFO without a writer does not hang), its type and size are
    checked before a byte is read, and at most ``max_bytes + 1`` bytes are read (a file growing meanwhile
    is still refused).

    Raises:
        RoadError: naming the path: cannot be opened (missing, name too long, no permission, NUL in
            the name), not a regular file (directory, FIFO, device), or larger than ``max_bytes``.
    """
    name = shown_path(path)
    try:
        fd = os.open(Path(path), os.O_RDONLY | os.O_NONBLOCK | getattr(os, 'O_CLOEXEC', 0))
    except OSError as exc:
        raise RoadError(f'{name}: cannot read {what} ({exc.strerror or exc})') from None
    except ValueError as exc:  # embedded NUL character
        raise RoadError(f'{name}: cannot read {what} ({exc})') from None
    try:
        st = os.fstat(fd)
    except OSError:
        os.close(fd)
        raise
    if not stat.S_ISREG(st.st_mode):
        os.close(fd)
        kind = 'a directory' if stat.S_ISDIR(st.st_mode) else 'not a regular file (a FIFO, socket or device)'
        raise RoadError(f'{name}: cannot read {what} ({kind})')
    if st.st_size > max_bytes:
        os.close(fd)
        raise RoadError(f'{name}: {what} of {st.st_size} bytes is larger than the limit of {max_bytes} bytes')
    with os.fdopen(fd, 'rb') as f:
        try:
            data = f.read(max_bytes + 1)
        except OSError as exc:
            raise RoadError(f'{name}: cannot read {what} ({exc.strerror or exc})') from None
    if len(data) > max_bytes:
        raise RoadError(f'{name}: {what} is larger than the limit of {max_bytes} bytes')
    return data
