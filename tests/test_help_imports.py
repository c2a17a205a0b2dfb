"""What a CLI's ``--help`` imports: argparse answers before numpy, scipy, rclpy, the solvers and matplotlib.

Issue 17: those imports took 0.8-1.2 s of CPU for a help text; without them a ``--help`` takes about 0.15-0.2 s
on the project's machine (bench/bench_startup.py measures it). A wall-clock time cannot be asserted in a unit
test on a shared machine, so this checks its cause: each CLI's ``main(['--help'])`` runs in a fresh interpreter,
which then reports the heavy modules it has imported; there must be none. The same for building a road without
spirals or poly3 elements: scipy's special functions, quadrature and root finding are imported only for those.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

#: Modules whose import costs 0.1-0.8 s each (python -X importtime) and that no help text needs.
HEAVY = ('numpy', 'scipy', 'rclpy', 'clarabel', 'osqp', 'matplotlib')

#: (module, function) of every CLI main whose --help is checked (the node executables are not here yet: their
#: modules define rclpy node classes at import).
CLI_MAINS = (
    ('nonplanar_safety.cli.envelope_cli', 'main'),
    ('nonplanar_safety.cli.road_cli', 'main'),
    ('nonplanar_safety.recording.recorder', 'main'),
    ('nonplanar_safety.recording.replay', 'main'),
    ('nonplanar_bringup.demo', 'main'),
    ('nonplanar_bringup.launcher', 'main'),
    ('nonplanar_bringup.launcher', 'container_main'),
)

_PROBE = """
import contextlib, io, json, sys
module, function, heavy = sys.argv[1], sys.argv[2], sys.argv[3].split(',')
main = getattr(__import__(module, fromlist=[function]), function)
out = io.StringIO()
with contextlib.redirect_stdout(out):
    try:
        code = main(['prog', '--help'] if function == 'container_main' else ['--help'])
    except SystemExit as exc:
        code = exc.code
loaded = sorted(m for m in heavy if m in sys.modules)
print(json.dumps({'code': code, 'usage': 'usage:' in out.getvalue(), 'loaded': loaded}))
"""


def _probe(*args: str) -> dict:
    proc = subprocess.run(
        [sys.executable, '-c', _PROBE, *args], capture_output=True, text=True, timeout=120, check=False
    )
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.mark.multiprocess
@pytest.mark.parametrize(('module', 'function'), CLI_MAINS, ids=[f'{m}:{f}' for m, f in CLI_MAINS])
def test_help_prints_usage_without_importing_the_heavy_modules(module, function):
    result = _probe(module, function, ','.join(HEAVY))
    assert result['code'] in (0, None), result
    assert result['usage'], result
    assert result['loaded'] == [], f'{module}:{function} --help imported {result["loaded"]}'


_ROAD_PROBE = """
import json, sys
from nonplanar_safety.road import road_from_args
import numpy as np
road = road_from_args(sys.argv[1], None, None, sys.argv[2:])
road.position(np.linspace(road.s_min, road.s_max, 50), np.zeros(50))
print(json.dumps(sorted(m for m in ('scipy.special', 'scipy.integrate', 'scipy.optimize') if m in sys.modules)))
"""


def _scipy_after_road(name: str, *params: str) -> list[str]:
    proc = subprocess.run(
        [sys.executable, '-c', _ROAD_PROBE, name, *params], capture_output=True, text=True, timeout=120, check=False
    )
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.mark.multiprocess
def test_a_road_of_lines_and_arcs_imports_no_scipy_function_and_a_spiral_imports_fresnel():
    """The uturn is lines and arcs (its spiral_length is 0): no scipy at all. flat_turn has 10 m clothoids:
    scipy.special (Fresnel integrals) is imported for them, and still not the quadrature or the root finder,
    which only poly3 elements use (their values are checked in tests/core/test_road_geometry.py and
    test_road_opendrive.py)."""
    assert _scipy_after_road('uturn') == []
    assert _scipy_after_road('flat_turn') == ['scipy.special']
    assert _scipy_after_road('uturn', 'spiral_length=5') == ['scipy.special']
