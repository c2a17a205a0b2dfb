"""Hypothesis strategies of the fuzz suite: messages for every subscribed topic and parameter sets for every node.

Messages are mostly structurally valid (the contract's layout: the right PointCloud2 fields of a road patch, the
right JointState names) with absurd values in one to three places: huge, tiny, negative, NaN and infinite floats,
extreme or malformed stamps, wrong or empty frame ids, non-unit quaternions, huge grids (within a byte budget),
degenerate or astronomically wide patch coordinates. Some are malformed (wrong names, sizes, field layout, bytes).

Each example is a :class:`FuzzMessage`: a recipe (the valid template of the topic, stamped at the time it is sent,
plus the listed changes) whose text is a reproduction: ``valid_input(key, now)`` with those fields set.
"""

from __future__ import annotations

import copy
import math
import re
from dataclasses import dataclass

import numpy as np
from fuzz_harness import NS, PATCH, valid_input
from hypothesis import strategies as st
from rcl_interfaces.msg import ParameterType
from rclpy.parameter import Parameter
from sensor_msgs.msg import PointField

from nonplanar_msgs_py.codecs import ROAD_PATCH_FIELDS
from nonplanar_safety.road import BUILTIN_ROADS

#: Finite and non-finite floats that break arithmetic: signed zeros, denormals, the float64 extremes, NaN, inf.
SPECIAL_FLOATS = (
    0.0,
    -0.0,
    5e-324,
    -5e-324,
    1e-300,
    1e-9,
    -1.0,
    1e9,
    -1e9,
    1e15,
    -1e15,
    1e200,
    -1e200,
    1.7e308,
    -1.7e308,
    math.nan,
    math.inf,
    -math.inf,
)
absurd_floats = st.one_of(
    st.sampled_from(SPECIAL_FLOATS),
    st.floats(width=64),
    st.floats(min_value=-1e3, max_value=1e3, width=64),
)
#: Text a ROS string can carry (no NUL, no lone surrogates).
ros_text = st.text(st.characters(blacklist_categories=('Cs',), blacklist_characters='\x00'), max_size=20)
frame_ids = st.one_of(st.sampled_from(('', ' ', 'wrong_frame', 'x' * 1000, 'map', 'base_link', 'é中')), ros_text)
#: Stamps: relative to the time of sending ('rel', ns) or absolute ('abs', sec, nanosec), including int32 /
#: uint32 extremes and nanosec >= 1e9 (malformed).
stamps = st.one_of(
    st.tuples(st.just('rel'), st.integers(-10 * NS, 10 * NS)),
    st.tuples(
        st.just('abs'),
        st.sampled_from((0, 1, -1, 2**31 - 1, -(2**31))),
        st.sampled_from((0, 1, 999_999_999, 10**9, 2**32 - 1)),
    ),
)

#: Float fields per message (dotted paths, ``name[i]`` for array elements).
_FLOAT_TYPES = ('double', 'float')
_ARRAY = re.compile(r'^(?:double|float)\[\d+\]$|^sequence<(?:double|float)(?:, \d+)?>$')


def float_paths(msg, prefix: str = '') -> list[str]:
    """Dotted paths of every float field of ``msg`` (every element of its arrays)."""
    paths = []
    for name, typ in msg.get_fields_and_field_types().items():
        value = getattr(msg, name)
        if typ in _FLOAT_TYPES:
            paths.append(prefix + name)
        elif _ARRAY.match(typ):
            paths += [f'{prefix}{name}[{i}]' for i in range(len(value))]
        elif hasattr(value, 'get_fields_and_field_types'):
            paths += float_paths(value, prefix + name + '.')
    return paths


def _set_path(msg, path: str, value) -> None:
    *parents, leaf = path.split('.')
    obj = msg
    for p in parents:
        obj = getattr(obj, p)
    m = re.match(r'^(\w+)\[(\d+)\]$', leaf)
    if m:
        arr = list(getattr(obj, m.group(1)))
        if int(m.group(2)) < len(arr):  # a list a structural change shortened has no such element
            arr[int(m.group(2))] = value
            setattr(obj, m.group(1), arr)
    else:
        setattr(obj, leaf, value)


def _apply_stamp(msg, spec, now_ns: int) -> None:
    if spec[0] == 'rel':
        t = max(0, now_ns + spec[1])
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t, NS)
    else:
        msg.header.stamp.sec, msg.header.stamp.nanosec = spec[1], spec[2]


@dataclass(frozen=True)
class FuzzMessage:
    """``valid_input(key, now)`` with ``changes`` applied: (path, value) pairs; 'stamp' takes a stamp spec,
    'frame_id' / 'child_frame_id' a string, 'name' / 'position' / 'velocity' / 'effort' whole lists, a road patch
    its own changes (:func:`road_patches`)."""

    key: str
    changes: tuple

    def build(self, now_ns: int):
        if self.key == 'road_patch':
            return _build_patch(self.changes, now_ns)
        msg = valid_input(self.key, now_ns)
        for path, value in self.changes:
            if path == 'stamp':
                _apply_stamp(msg, value, now_ns)
            elif path == 'frame_id':
                msg.header.frame_id = value
            else:
                _set_path(msg, path, value)
        return msg

    def __str__(self) -> str:
        return f'{self.key}: valid_input({self.key!r}, now) with {list(self.changes)!r}'


_JOINT_KEYS = ('brake_pedal', 'steering', 'brake_correction', 'wheel_brake_command')


@st.composite
def _joint_structure(draw, key):
    """A malformed JointState: wrong names, or a value list of the wrong size."""
    names = list(valid_input(key, 0).name)
    what = draw(st.sampled_from(('name', 'position', 'velocity', 'effort')))
    if what == 'name':
        value = draw(st.sampled_from(([], [''], ['x'], names + ['extra'], names[::-1] if len(names) > 1 else ['X'])))
    else:
        value = draw(st.lists(absurd_floats, max_size=6))
    return what, value


@st.composite
def _quaternion(draw):
    """A whole orientation: a unit quaternion (any heading: also against the lane) or a non-unit one."""
    q = np.array(draw(st.lists(st.floats(-1.0, 1.0, width=64), min_size=4, max_size=4)))
    if draw(st.booleans()) and np.linalg.norm(q) > 1e-3:
        q = q / np.linalg.norm(q)
    return [float(v) for v in q]


@st.composite
def messages(draw, key):
    """One fuzz message for topic ``key`` (see the module docstring)."""
    if key == 'road_patch':
        return draw(road_patches())
    template = valid_input(key, 0)
    paths = float_paths(template)
    kinds = ['float', 'float', 'float', 'stamp', 'frame']
    if key in _JOINT_KEYS:
        kinds.append('structure')
    if key == 'odom':
        kinds += ['quaternion', 'child_frame']
    changes = []
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(kinds))
        if kind == 'float':
            changes.append((draw(st.sampled_from(paths)), draw(absurd_floats)))
        elif kind == 'stamp':
            changes.append(('stamp', draw(stamps)))
        elif kind == 'frame':
            changes.append(('frame_id', draw(frame_ids)))
        elif kind == 'child_frame':
            changes.append(('child_frame_id', draw(frame_ids)))
        elif kind == 'quaternion':
            q = draw(_quaternion())
            changes += [(f'pose.pose.orientation.{c}', v) for c, v in zip('xyzw', q, strict=True)]
        else:
            changes.append(draw(_joint_structure(key)))
    return FuzzMessage(key, tuple(changes))


# ----------------------------------------------------------------------------- road patches

_K = len(ROAD_PATCH_FIELDS)
#: Byte budget of a generated patch: 2 MB of point data (the harness runs in one process; memory stays bounded).
PATCH_BYTES = 2_000_000
GENERATED_MAX_POINTS = PATCH_BYTES // (8 * _K)
_FIELD = {name: i for i, name in enumerate(ROAD_PATCH_FIELDS)}
_REAL = np.frombuffer(bytes(PATCH.data), dtype='<f8').reshape(PATCH.height, PATCH.width, _K)
#: Coordinate ranges (lo, hi) of synthetic patches: astronomically wide, sub-denormal narrow, at the extremes.
_RANGES = (
    (0.0, 1e15),
    (-1.7e308, 1.7e308),
    (1.7e308 * 0.5, 1.7e308),
    (0.0, 1e-300),
    (0.0, 5e-324 * 4),
    (-1e9, 1e9),
    (0.0, 200.0),
    (-3.0, 3.0),
)


def _grid_bytes(grid: np.ndarray) -> bytes:
    return np.ascontiguousarray(grid, dtype='<f8').tobytes()


def _synthetic_grid(ns, ny, s_range, y_range) -> np.ndarray:
    """A flat plane x = (s, y, 0) on the given (s, y) grid (absurd ranges give absurd but consistent samples)."""
    # lo (1 - t) + hi t: exact ends and no overflow for ranges as wide as the float64 extremes
    ts, ty = np.linspace(0.0, 1.0, ns), np.linspace(0.0, 1.0, ny)
    s = s_range[0] * (1.0 - ts) + s_range[1] * ts
    y = y_range[0] * (1.0 - ty) + y_range[1] * ty
    grid = np.zeros((ns, ny, _K))
    S, Y = np.meshgrid(s, y, indexing='ij')
    grid[..., 0], grid[..., 1] = S, Y
    grid[..., _FIELD['coord_s']], grid[..., _FIELD['coord_y']] = S, Y
    grid[..., _FIELD['xs_x']] = 1.0
    grid[..., _FIELD['xy_y']] = 1.0
    grid[..., _FIELD['mu']] = math.nan
    grid[..., _FIELD['schema_version']] = 2.0
    return grid


def _build_patch(changes, now_ns: int):
    msg = copy.deepcopy(PATCH)
    grid = _REAL.copy()
    for what, *args in changes:
        if what == 'synthetic':
            ns, ny, s_range, y_range = args
            grid = _synthetic_grid(ns, ny, s_range, y_range)
            msg.height, msg.width = ns, ny
            msg.row_step = msg.point_step * ny
        elif what == 'cell':
            field_name, i, j, value = args
            grid[i % grid.shape[0], j % grid.shape[1], _FIELD[field_name]] = value
        elif what == 'column':
            field_name, value = args
            grid[..., _FIELD[field_name]] = value
        elif what == 'scale':
            field_name, factor = args
            with np.errstate(all='ignore'):
                grid[..., _FIELD[field_name]] *= factor
        elif what == 'shift':
            field_name, offset = args
            with np.errstate(all='ignore'):
                grid[..., _FIELD[field_name]] += offset
    msg.data = _grid_bytes(grid)
    for what, *args in changes:  # layout changes after the data
        if what == 'stamp':
            _apply_stamp(msg, args[0], now_ns)
        elif what == 'frame_id':
            msg.header.frame_id = args[0]
        elif what == 'layout':
            _break_layout(msg, *args)
    if not any(c[0] == 'stamp' for c in changes):
        _apply_stamp(msg, ('rel', 0), now_ns)
    return msg


def _break_layout(msg, how: str, arg: int) -> None:
    if how == 'drop_field':
        msg.fields = [f for i, f in enumerate(msg.fields) if i != arg % len(msg.fields)]
    elif how == 'rename_field':
        fields = list(msg.fields)
        fields[arg % len(fields)] = PointField(
            name='bogus', offset=fields[arg % len(fields)].offset, datatype=8, count=1
        )
        msg.fields = fields
    elif how == 'swap_fields':
        fields = list(msg.fields)
        i = arg % len(fields)
        fields[i], fields[-1] = fields[-1], fields[i]
        msg.fields = fields
    elif how == 'datatype':
        fields = list(msg.fields)
        f = fields[arg % len(fields)]
        fields[arg % len(fields)] = PointField(name=f.name, offset=f.offset, datatype=PointField.FLOAT32, count=1)
        msg.fields = fields
    elif how == 'count':
        fields = list(msg.fields)
        f = fields[arg % len(fields)]
        fields[arg % len(fields)] = PointField(name=f.name, offset=f.offset, datatype=f.datatype, count=1 + arg % 3)
        msg.fields = fields
    elif how == 'point_step':
        msg.point_step = max(0, msg.point_step + arg)
    elif how == 'row_step':
        msg.row_step = max(0, msg.row_step + arg)
    elif how == 'truncate':
        msg.data = bytes(msg.data)[: max(0, len(msg.data) - 1 - arg)]
    elif how == 'extend':
        msg.data = bytes(msg.data) + bytes(1 + arg)
    elif how == 'height':
        msg.height = arg
    elif how == 'width':
        msg.width = arg
    elif how == 'bigendian':
        msg.is_bigendian = True


_PATCH_FIELDS = st.sampled_from(ROAD_PATCH_FIELDS)
_LAYOUT = st.tuples(
    st.just('layout'),
    st.sampled_from(
        (
            'drop_field',
            'rename_field',
            'swap_fields',
            'datatype',
            'count',
            'point_step',
            'row_step',
            'truncate',
            'extend',
            'height',
            'width',
            'bigendian',
        )
    ),
    st.integers(0, 200),
)


@st.composite
def road_patches(draw):
    """A road/patch: the real patch over the vehicle with absurd values in places, a synthetic flat grid on absurd
    coordinates (up to :data:`PATCH_BYTES`), or a malformed PointCloud2."""
    kind = draw(st.sampled_from(('real', 'real', 'synthetic', 'synthetic', 'malformed')))
    changes = []
    if kind == 'synthetic':
        ns = draw(st.integers(2, 2000))
        ny = draw(st.integers(2, max(2, min(200, GENERATED_MAX_POINTS // ns))))
        changes.append(('synthetic', ns, ny, draw(st.sampled_from(_RANGES)), draw(st.sampled_from(_RANGES[-3:]))))
    n = draw(st.integers(0 if kind == 'synthetic' else 1, 3))
    for _ in range(n):
        what = draw(st.sampled_from(('cell', 'column', 'scale', 'shift', 'stamp', 'frame_id')))
        if what == 'cell':
            changes.append(
                (
                    'cell',
                    draw(_PATCH_FIELDS),
                    draw(st.integers(0, 2000)),
                    draw(st.integers(0, 200)),
                    draw(absurd_floats),
                )
            )
        elif what == 'column':
            changes.append(('column', draw(_PATCH_FIELDS), draw(absurd_floats)))
        elif what in ('scale', 'shift'):
            changes.append((what, draw(st.sampled_from(('coord_s', 'coord_y', 'x', 'y', 'z'))), draw(absurd_floats)))
        elif what == 'stamp':
            changes.append(('stamp', draw(stamps)))
        else:
            changes.append(('frame_id', draw(frame_ids)))
    if kind == 'malformed':
        changes.append(draw(_LAYOUT))
    return PatchMessage('road_patch', tuple(changes))


class PatchMessage(FuzzMessage):
    def __str__(self) -> str:
        return f'road_patch: the valid patch (uturn, s 0..160 m, ds 1, dy 1, half width 3) with {list(self.changes)!r}'


# ----------------------------------------------------------------------------- parameters

#: Strings for string parameters: empty, long, paths that are not roads, every built-in name and choice.
SPECIAL_STRINGS = (
    '',
    ' ',
    'x' * 300,
    'x' * 5000,
    '/nonexistent/road.yaml',
    '/etc/passwd',
    '/tmp',
    'road.xodr',
    '-1',
    '1,2,3',
    *BUILTIN_ROADS,
    'nonplanar',
    'planar',
    'lane',
    'offset',
    'none',
    'impulsive',
    'constant',
    'realtime',
    'lockstep',
)
_ROAD_KEYS = sorted({k for defaults, _ in BUILTIN_ROADS.values() for k in defaults}) + ['bogus']


@st.composite
def road_params_strings(draw):
    """'key=value ...' road overrides with absurd values (and some junk)."""
    items = []
    for _ in range(draw(st.integers(1, 3))):
        key = draw(st.sampled_from(_ROAD_KEYS))
        value = draw(st.one_of(absurd_floats.map(repr), st.sampled_from(('abc', '', '1e9', '-1', '=', '1=2'))))
        items.append(f'{key}={value}')
    return ' '.join(items)


def _choices(descriptor) -> tuple[str, ...]:
    text = descriptor.additional_constraints
    return tuple(c.strip() for c in text.split(':', 1)[1].split(',')) if text.startswith('one of:') else ()


def _edge_floats(descriptor) -> list[float]:
    out = []
    for r in descriptor.floating_point_range:
        for v in (r.from_value, r.to_value):
            out += [v, math.nextafter(v, -math.inf), math.nextafter(v, math.inf)]
    return out


def _edge_ints(descriptor) -> list[int]:
    out = []
    for r in descriptor.integer_range:
        out += [r.from_value, r.from_value - 1, r.to_value, r.to_value + 1]
    return [v for v in out if -(2**63) <= v < 2**63]


_INT_SPECIAL = (0, -1, 1, 2, 2**31, 2**62, 2**63 - 1, -(2**63))


def values_for(descriptor, default) -> st.SearchStrategy:
    """(Parameter.Type, value) of the declared type with absurd magnitudes, or (about a fifth) of another type."""
    t = descriptor.type
    right: st.SearchStrategy
    if t == ParameterType.PARAMETER_DOUBLE:
        edges = _edge_floats(descriptor)
        scaled = [default * f for f in (1e-9, -1.0, 10.0, 1e6)] if isinstance(default, float) else []
        right = st.one_of(absurd_floats, st.sampled_from(edges + scaled or [0.0])).map(
            lambda v: (Parameter.Type.DOUBLE, v)
        )
    elif t == ParameterType.PARAMETER_INTEGER:
        right = st.one_of(st.sampled_from(_INT_SPECIAL + tuple(_edge_ints(descriptor))), st.integers(-10, 10_000)).map(
            lambda v: (Parameter.Type.INTEGER, v)
        )
    elif t == ParameterType.PARAMETER_STRING:
        strings = SPECIAL_STRINGS + _choices(descriptor)
        right = st.one_of(st.sampled_from(strings), ros_text, road_params_strings()).map(
            lambda v: (Parameter.Type.STRING, v)
        )
    elif t == ParameterType.PARAMETER_BOOL:
        right = st.booleans().map(lambda v: (Parameter.Type.BOOL, v))
    elif t == ParameterType.PARAMETER_DOUBLE_ARRAY:
        right = st.lists(absurd_floats, max_size=6).map(lambda v: (Parameter.Type.DOUBLE_ARRAY, v))
    else:
        right = wrong_types
    return st.one_of(right, right, right, right, wrong_types)


wrong_types = st.one_of(
    absurd_floats.map(lambda v: (Parameter.Type.DOUBLE, v)),
    st.sampled_from(_INT_SPECIAL).map(lambda v: (Parameter.Type.INTEGER, v)),
    st.sampled_from(SPECIAL_STRINGS[:5]).map(lambda v: (Parameter.Type.STRING, v)),
    st.booleans().map(lambda v: (Parameter.Type.BOOL, v)),
    st.lists(absurd_floats, max_size=3).map(lambda v: (Parameter.Type.DOUBLE_ARRAY, v)),
    st.lists(st.sampled_from(_INT_SPECIAL), max_size=3).map(lambda v: (Parameter.Type.INTEGER_ARRAY, v)),
    st.lists(ros_text, max_size=3).map(lambda v: (Parameter.Type.STRING_ARRAY, v)),
)


@dataclass(frozen=True)
class ParameterSetExample:
    """One SetParameters request: (name, Parameter.Type, value) triples."""

    items: tuple

    def messages(self):
        return [Parameter(name, t, v).to_parameter_msg() for name, t, v in self.items]

    def __str__(self) -> str:
        return 'set_parameters(' + ', '.join(f'{n}={v!r} ({t.name})' for n, t, v in self.items) + ')'


@st.composite
def parameter_sets(draw, descriptors: dict, defaults: dict):
    """One to three parameters of a node (names from its declared ones) with values from :func:`values_for`."""
    names = sorted(descriptors)
    items = []
    for _ in range(draw(st.integers(1, 3))):
        name = draw(st.sampled_from(names))
        t, v = draw(values_for(descriptors[name], defaults[name]))
        items.append((name, t, v))
    return ParameterSetExample(tuple(items))
