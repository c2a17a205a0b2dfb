"""Road definitions have physical limits (nonplanar_safety.road.bounds) and road files are read bounded: every value
beyond a limit, every unreadable path and every number that cannot be parsed is a RoadError naming the field (or
path, or YAML line) and the limit, never another exception; the CLI's check exits 1 with one line.

Each case here was accepted, or raised something other than a RoadError (MemoryError, ValueError, OverflowError,
RecursionError), or blocked, before these limits existed.
"""

from __future__ import annotations

import copy
import os
import threading

import pytest
import yaml

from nonplanar_safety.cli.road_cli import main as road_cli
from nonplanar_safety.road import RoadError, load_road
from nonplanar_safety.road.bounds import MAX_PLAN_ELEMENTS, MAX_YAML_BYTES

BASE = {
    'name': 'base',
    'planView': [
        {'type': 'line', 'length': 10.0, 'x': 0.0, 'y': 0.0, 'hdg': 0.0},
        {'type': 'arc', 'length': 10.0, 'curvature': 0.02},
        {'type': 'spiral', 'length': 10.0, 'curvStart': 0.02, 'curvEnd': 0.0},
    ],
}
LINE = [{'type': 'line', 'length': 10.0}]
#: A watchdog for the cases that blocked before (opening a FIFO without a writer): generous, the refusal is at once.
BLOCK_TIMEOUT = 10.0


def _write(tmp_path, data, name='road.yaml'):
    p = tmp_path / name
    p.write_text(data if isinstance(data, str) else yaml.safe_dump(data))
    return p


def _mods(changes):
    """Copy of BASE with the items at the given paths (tuples of keys / indices) replaced."""
    d = copy.deepcopy(BASE)
    for path, value in changes.items():
        node = d
        for k in path[:-1]:
            node = node[k]
        node[path[-1]] = value
    return d


LIMITS = [
    ({('planView', 0, 'length'): 1.0e9}, r'planView\[0\]\.length: the road reaches 1e\+09 m, longer than the limit'),
    # 60 km + 60 km: each element is allowed, the road is not
    (
        {('planView',): [{'type': 'line', 'length': 6.0e4}, {'type': 'line', 'length': 6.0e4}]},
        r'planView\[1\]\.length: the road reaches 120000 m',
    ),
    (
        {('planView', 1, 'curvature'): 1.0e9, ('half_width',): 1e-12, ('lane_width',): 1e-12},
        r'planView\[1\]\.curvature: 1e\+09 1/m is beyond \+-1\.0 1/m',
    ),
    (
        {
            ('planView',): [{'type': 'spiral', 'length': 1.0, 'curvStart': 0.0, 'curvEnd': 3.0}],
            ('half_width',): 0.3,
            ('lane_width',): 0.5,
        },
        r'planView\[0\]\.curvEnd: 3 1/m is beyond \+-1\.0 1/m',
    ),
    ({('lane_width',): 25.0, ('half_width',): 40.0}, r'lane_width: 25\.0 m is wider than 20\.0 m'),
    ({('planView',): LINE, ('half_width',): 150.0}, r'half_width: 150\.0 m is wider than 100\.0 m'),
    ({('planView', 0, 'x'): 1.0e300}, r'planView\[0\]\.x: 1e\+300 m is beyond \+-2e\+07 m'),
    ({('planView', 0, 'y'): -3.0e7}, r'planView\[0\]\.y: -3e\+07 m is beyond \+-2e\+07 m'),
    ({('elevationProfile',): [{'s': 0, 'a': 0.0, 'b': 1.0e300}]}, r'elevationProfile\[0\]: elevation \|z\| \[m\]'),
    ({('elevationProfile',): [{'s': 0, 'a': 0.0, 'd': 1.0e300}]}, r'elevationProfile\[0\]: elevation \|z\| \[m\]'),
    ({('elevationProfile',): [{'s': 0, 'a': 2.0e4}]}, r'elevationProfile\[0\]: elevation \|z\| \[m\] reaches 2e\+04'),
    ({('elevationProfile',): [{'s': 0, 'a': 0.0, 'b': 3.0}]}, r'elevationProfile\[0\]: grade \|dz/ds\| reaches 3,'),
    # a grade peak inside the record, between its ends: z' = 0.2 + 0.02 ds (30 - ds) is 0.2 at both ends of the
    # 30 m road and 4.7 at ds = 15
    (
        {('elevationProfile',): [{'s': 0, 'a': 0.0, 'b': 0.2, 'c': 0.3, 'd': -0.02 / 3.0}]},
        r'elevationProfile\[0\]: grade \|dz/ds\| reaches 4\.7,',
    ),
    (
        {('lateralProfile',): {'shape': [{'t': -6.0, 'a': 50.0}]}},
        r'lateralProfile\.shape\[0\]: shape height \|h\| \[m\] reaches 50',
    ),
    (
        {('half_width',): 3.0, ('lateralProfile',): {'shape': [{'t': -3.0, 'a': 0.0}, {'t': 0.0, 'a': 0.0, 'b': 3.0}]}},
        r'lateralProfile\.shape\[1\]: shape slope \|dh/dy\| reaches 3,',
    ),
    (
        {('planView',): [{'type': 'paramPoly3', 'length': 10.0, 'bU': 1.0e300, 'pRange': 'normalized'}]},
        r'planView\[0\]: paramPoly3 plan-view speed \|d\(x, y\)/ds\| reaches 1e\+299, above 2\.0',
    ),
    ({('planView',): [{'type': 'poly3', 'length': 10.0, 'b': 1.0e300}]}, r'planView\[0\]: poly3 slope \|dv/du\|'),
    # a poly3 turning at 2 1/m (v = u^2) is refused as an arc of radius 0.5 m would be
    (
        {('planView',): [{'type': 'poly3', 'length': 1.0, 'c': 1.0}], ('half_width',): 0.3, ('lane_width',): 0.5},
        r'planView\[0\]: poly3 curvature: 2 1/m is beyond \+-1\.0 1/m',  # exact: 2 at u = 0
    ),
]


@pytest.mark.parametrize(('changes', 'message'), LIMITS)
def test_values_beyond_the_physical_limits_are_named(tmp_path, changes, message):
    with pytest.raises(RoadError, match=message):
        load_road(_write(tmp_path, _mods(changes)))


def test_python_mapping_with_an_integer_too_large_for_a_float_is_named():
    with pytest.raises(RoadError, match=r'planView\[0\]\.length: expected a finite number, got an integer of 401'):
        from nonplanar_safety.road import Road

        Road.from_mapping({'planView': [{'type': 'line', 'length': 10**400}]})


YAML_TEXT = [
    # Python's int() refuses > 4300 digits (ValueError), float() of > 308 digits overflows (OverflowError)
    (f'planView:\n  - {{type: line, length: {"1" * 5000}}}\n', r'bad YAML at line 2, column \d+: an integer of 5000'),
    (f'planView:\n  - {{type: line, length: {"1" * 400}}}\n', r'bad YAML at line 2, column \d+: an integer of 400'),
    ('planView: ' + '[' * 5000 + ']' * 5000 + '\n', r'bad YAML'),  # RecursionError before
    # YAML 1.1 reads 1e9 (no dot) as a string: the message says how to write it
    ('planView:\n  - {type: line, length: 1e9}\n', r"got str '1e9' \(YAML reads an exponent without a dot as text"),
    # aliases make a long list from a short file: the element count is bounded before any element is validated
    (
        'planView: [&e {type: line, length: 1.0}' + ', *e' * MAX_PLAN_ELEMENTS + ']\n',
        rf'planView: {MAX_PLAN_ELEMENTS + 1} entries, more than the limit of {MAX_PLAN_ELEMENTS}',
    ),
]


@pytest.mark.parametrize(('text', 'message'), YAML_TEXT, ids=['int5000', 'int400', 'nesting', 'exponent', 'aliases'])
def test_unparseable_numbers_and_structures_are_named(tmp_path, text, message):
    with pytest.raises(RoadError, match=message):
        load_road(_write(tmp_path, text))


BUILTIN = [
    ('uturn', ['straight_before=1e9'], r'road parameter straight_before: 1e\+09 m is longer than the longest road'),
    ('straight', ['length=1e9'], r'road parameter length: 1e\+09 m is longer'),
    ('flat_turn', ['lead_out=2e5'], r'road parameter lead_out: 200000 m is longer'),
    # 60 km + 60 km of straights: each allowed, the road not
    ('flat_turn', ['lead_in=6e4', 'lead_out=6e4'], r"road 'flat_turn': planView\[4\]\.length: the road reaches"),
    (
        'flat_turn',
        ['radius=0.5', 'spiral_length=0', 'half_width=0.4', 'lane_width=0.5'],
        r"road 'flat_turn': planView\[1\]\.curvature: 2 1/m is beyond",
    ),
    ('crest', ['radius=0.5'], r"road 'crest': elevationProfile\[0\]: grade \|dz/ds\| reaches 80,"),
]


@pytest.mark.parametrize(('name', 'params', 'message'), BUILTIN)
def test_builtin_parameters_beyond_the_limits_are_named(name, params, message):
    with pytest.raises(RoadError, match=message):
        load_road(name, params)


def _link(tmp_path, target):
    link = tmp_path / 'zero.yaml'
    link.symlink_to(target)
    return link


def _fifo(tmp_path):
    p = tmp_path / 'fifo.yaml'
    os.mkfifo(p)
    return p


def _large(tmp_path):
    p = tmp_path / 'large.yaml'
    p.write_bytes(b' ' * (MAX_YAML_BYTES + 1))  # valid YAML (empty) that a reader without the limit reads whole
    return p


PATHS = [
    ('fifo', _fifo, r'fifo\.yaml: cannot read road file \(not a regular file'),  # blocked in open() before
    (
        'device',
        lambda tmp_path: _link(tmp_path, '/dev/zero'),
        r'zero\.yaml: cannot read road file \(not a regular file',
    ),
    # a path without a road file suffix is refused unopened (a road set at run time must not read and echo, e.g.,
    # /etc/shadow in its refusal)
    ('not_a_road_file', lambda tmp_path: '/etc/passwd', r"unknown road '/etc/passwd': .*not a road file"),
    ('too_large', _large, rf'large\.yaml: road file of {MAX_YAML_BYTES + 1} bytes is larger than the limit'),
    (
        'name_too_long',
        lambda tmp_path: 'x' * 300 + '.yaml',
        r'x{60}\.\.\.x{25}\.yaml \(305 characters\): cannot read road',
    ),
    ('nul_in_name', lambda tmp_path: 'road\0.yaml', r'road\\x00\.yaml: cannot read road file'),
]


def _load_with_watchdog(path):
    """load_road(path) in a thread; (finished, exception)."""
    out = {}

    def run():
        try:
            load_road(path)
        except BaseException as exc:  # reported to the test
            out['exc'] = exc

    t = threading.Thread(target=run, daemon=True)
    t.start()
    t.join(BLOCK_TIMEOUT)
    return not t.is_alive(), out.get('exc')


@pytest.mark.parametrize(('label', 'make', 'message'), PATHS, ids=[p[0] for p in PATHS])
def test_paths_that_cannot_be_read_are_named(tmp_path, label, make, message):
    import re

    finished, exc = _load_with_watchdog(make(tmp_path))
    assert finished, f'{label}: load_road blocked for {BLOCK_TIMEOUT} s'
    assert isinstance(exc, RoadError), repr(exc)
    assert re.search(message, str(exc)), str(exc)


@pytest.mark.parametrize(
    'content',
    [YAML_TEXT[0][0], yaml.safe_dump(_mods({('planView',): [{'type': 'poly3', 'length': 10.0, 'b': 1.0e300}]}))],
    ids=['int5000', 'poly3_overflow'],
)
def test_cli_check_exits_1_with_one_line(tmp_path, capsys, content):
    path = _write(tmp_path, content)
    assert road_cli(['check', str(path)]) == 1
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('nonplanar-road: error: ') and 'Traceback' not in captured.err
    assert captured.out == ''
