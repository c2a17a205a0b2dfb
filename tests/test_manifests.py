"""Every package.xml declares what its package imports, and nothing else (rosdep installs from them).

For each package, the third-party top-level modules its Python files import (its modules and its launch files,
read with ``ast``: tests/import_scan.py) are mapped to rosdep keys; that set must equal the package.xml's
``exec_depend`` keys (parsed with catkin_pkg, as colcon and rosdep parse them). Libraries without a rosdep key
(:data:`PIP_ONLY`) are not declared there: they come from pip, pinned in requirements/runtime.txt (and
docker/requirements-image.txt for the image), and must be listed in requirements/runtime.txt.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

import import_scan
import pytest
from catkin_pkg.package import parse_package

ROOT = import_scan.ROOT
RUNTIME_REQUIREMENTS = ROOT / 'requirements' / 'runtime.txt'

#: Python modules whose rosdep key is not their own name.
ROSDEP_KEYS = {
    'numpy': 'python3-numpy',
    'scipy': 'python3-scipy',
    'yaml': 'python3-yaml',
    'matplotlib': 'python3-matplotlib',
    'networkx': 'python3-networkx',
}
#: ROS packages imported under their package name (the rosdep key is the name): client library, launch, index.
ROS_PACKAGES = frozenset({'rclpy', 'ament_index_python', 'launch', 'launch_ros'})
#: module -> (pip distribution, what it is for). None has a rosdep key (rosdep could not install them), so they
#: are not in package.xml: pip installs them at the pins of requirements/lock.txt (the image: --no-deps from
#: docker/requirements-image.txt, beside apt's numpy and scipy).
PIP_ONLY = {
    'clarabel': ('clarabel', 'SOCP solver of the planner'),
    'osqp': ('osqp', 'QP solver of the EBD'),
    'mcap': ('mcap', 'MCAP reader/writer of the recorder and the replay'),
    'zstandard': ('zstandard', 'zstd chunks of the MCAP files (recording/bag.py catches its ZstdError)'),
    'foxglove': ('foxglove-sdk', 'Foxglove WebSocket server of foxglove_node'),
    'lanelet2': ('lanelet2', 'Lanelet2 (.osm) map reader of road/lanelet2_map.py'),
}


def rosdep_key(module: str) -> str | None:
    """The rosdep key of top-level module ``module``; None for the standard library and pip-only libraries."""
    if module in sys.stdlib_module_names or module == '__future__' or module in PIP_ONLY:
        return None
    if module in ROSDEP_KEYS:
        return ROSDEP_KEYS[module]
    if module in ROS_PACKAGES or module in import_scan.PACKAGES or module.endswith(('_msgs', '_interfaces')):
        return module
    raise AssertionError(f'import {module!r}: no rosdep key known; add it to ROSDEP_KEYS or PIP_ONLY (with why)')


def exec_depends(package: str) -> set[str]:
    manifest = parse_package(str(import_scan.SRC / package / 'package.xml'))
    return {d.name for d in manifest.exec_depends}


def imported_keys(tree: import_scan.Scan, package: str) -> set[str]:
    keys = {rosdep_key(m) for m in tree.top_level(package) if m != package}
    return keys - {None}


@pytest.fixture(scope='module')
def tree() -> import_scan.Scan:
    return import_scan.scan()


@pytest.mark.parametrize('package', import_scan.PACKAGES)
def test_package_xml_declares_exactly_what_the_package_imports(tree, package):
    imported, declared = imported_keys(tree, package), exec_depends(package)
    assert imported, f'{package}: no imports found (the scan is broken)'
    assert declared == imported, (
        f'{package}/package.xml: declared but not imported {sorted(declared - imported)}, '
        f'imported but not declared {sorted(imported - declared)}'
    )


def _requirement_names(path: Path) -> set[str]:
    names = set()
    for line in path.read_text().splitlines():
        line = line.split('#', 1)[0].strip()
        if line and not line.startswith('-'):
            names.add(re.split(r'[\[<>=!~;\s]', line, maxsplit=1)[0].lower().replace('_', '-'))
    return names


def test_pip_only_libraries_are_imported_and_in_the_runtime_requirements(tree):
    imported = set().union(*(tree.top_level(p) for p in import_scan.PACKAGES))
    stale = sorted(set(PIP_ONLY) - imported)
    assert not stale, f'PIP_ONLY lists modules no package imports: {stale}'
    runtime = _requirement_names(RUNTIME_REQUIREMENTS)
    missing = sorted(dist for dist, _why in PIP_ONLY.values() if dist not in runtime)
    assert not missing, f'{RUNTIME_REQUIREMENTS.name} lacks the pip-only libraries {missing}'
    declared = set().union(*(exec_depends(p) for p in import_scan.PACKAGES))
    both = declared & ({dist for dist, _why in PIP_ONLY.values()} | set(PIP_ONLY))
    assert not both, f'pip-only libraries declared in a package.xml (rosdep cannot resolve them): {sorted(both)}'


def test_the_mapping_refuses_an_unknown_import():
    # an import of a library nobody mapped fails the check instead of being dropped silently
    assert rosdep_key('numpy') == 'python3-numpy' and rosdep_key('std_msgs') == 'std_msgs'
    assert rosdep_key('json') is None and rosdep_key('osqp') is None
    with pytest.raises(AssertionError, match='no rosdep key known'):
        rosdep_key('requests')
