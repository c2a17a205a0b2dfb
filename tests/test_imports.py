"""Import boundaries of the four packages, from their source (``ast``: nothing is imported).

* A node module is a module that defines a subclass of rclpy's ``Node`` or ``LifecycleNode`` (what ``ros2 run`` or
  the launcher's graph starts). Node modules are leaves: no module imports one, at module or function level, so a
  node is changed without touching another node, the replay check or a tool. What they share lives in node support
  modules (``nonplanar_safety.nodes.{parameters, startup, diagnostics, endpoints, runtime, input_monitor, guard,
  plausibility, safety_config, ebd_config}``), in the adapters (``nonplanar_safety.adapters``: contract codecs <->
  core types) or in the core. The launcher starts nodes by the ``module:Class`` name of their
  :class:`~nonplanar_bringup.graph.NodeSpec`, not by an import.
* The packages are layers: ``nonplanar_msgs_py`` (the contract) < ``nonplanar_safety`` (the safety core and its
  nodes) < ``nonplanar_sim_bridge`` (the simulator and its nodes) < ``nonplanar_bringup`` (the wiring); a package
  imports only packages below it, so the safety stack installs and runs without the simulator and the simulator
  without the launchers.
* No import cycle, counting function-level imports too (a cycle hidden in a function is still two modules that
  cannot be understood, tested or moved apart); ``if TYPE_CHECKING:`` imports do not count (never executed).
* No module takes a private name (``_x``) from another module of the packages, by ``from m import _x`` or ``m._x``.
* The numerical core (nonplanar_safety's top-level modules and ``road/``) imports neither rclpy nor message packages
  (``*_msgs``, ``*_interfaces``, ``nonplanar_msgs_py``), directly or through another module of the packages.

Each check is also run on a small synthetic tree (``tmp_path``) that breaks it, so none passes vacuously.
"""

from __future__ import annotations

import graphlib
import textwrap
from pathlib import Path

import import_scan
import pytest
from import_scan import Scan, scan

#: Modules at the top of nonplanar_safety that are not numerical core: the contract<->core conversions (they exist to
#: talk to ROS).
NOT_CORE = frozenset({'nonplanar_safety.adapters'})
CORE_EXCLUDED_SUBPACKAGES = ('nonplanar_safety.nodes', 'nonplanar_safety.cli', 'nonplanar_safety.recording')


def _is_message_package(top: str) -> bool:
    return top == 'nonplanar_msgs_py' or top.endswith(('_msgs', '_interfaces'))


def _is_core(module: str) -> bool:
    if not module.startswith('nonplanar_safety.') or module in NOT_CORE:
        return False
    return not module.startswith(tuple(p + '.' for p in CORE_EXCLUDED_SUBPACKAGES)) and module not in (
        CORE_EXCLUDED_SUBPACKAGES
    )


def node_module_imports(s: Scan) -> list[str]:
    return sorted(
        f'{i.where} imports node module {i.target}'
        for i in s.imports
        if i.importer in s.modules and i.target in s.node_modules and i.importer != i.target
    )


def cycles(s: Scan) -> list[list[str]]:
    """Import cycles among the packages' modules: each one found, then an edge of it dropped, until none is left."""
    graph: dict[str, set[str]] = {m: set() for m in s.modules}
    for i in s.imports:
        if i.importer in s.modules and i.target in s.modules and not i.type_checking and i.importer != i.target:
            graph[i.importer].add(i.target)
    found = []
    while True:
        try:
            graphlib.TopologicalSorter(graph).prepare()
            return found
        except graphlib.CycleError as exc:
            cycle = exc.args[1]
            found.append(cycle)
            graph[cycle[1]].discard(cycle[0])  # graphlib lists the cycle against the edges' direction


def private_imports(s: Scan) -> list[str]:
    def private(name: str) -> bool:
        return name.startswith('_') and not name.startswith('__')

    out = [
        f'{i.where} takes {", ".join(n for n in i.names if private(n))} from {i.target}'
        for i in s.imports
        if i.importer in s.modules and i.target in s.modules and i.target != i.importer and any(map(private, i.names))
    ]
    out += [f'{imp}:{line} uses {mod}.{attr}' for imp, mod, attr, line in s.attribute_uses if private(attr)]
    return sorted(out)


def core_ros_imports(s: Scan) -> list[str]:
    out = []
    for i in s.imports:
        if not _is_core(i.importer) or i.type_checking:
            continue
        top = i.target.split('.')[0]
        if top == 'rclpy' or _is_message_package(top):
            out.append(f'{i.where} imports {i.target}')
        elif i.target in s.modules and not _is_core(i.target) and top == 'nonplanar_safety':
            out.append(f'{i.where} imports {i.target}, which is not core')
    return sorted(out)


#: The packages from the bottom layer up: a package imports only the packages below it.
LAYERS = ('nonplanar_msgs_py', 'nonplanar_safety', 'nonplanar_sim_bridge', 'nonplanar_bringup')


def layer_violations(s: Scan) -> list[str]:
    rank = {pkg: k for k, pkg in enumerate(LAYERS)}
    out = []
    for i in s.imports:
        importer = i.importer.split('/')[0].split('.')[0]  # a module or 'pkg/launch/x.launch.py'
        target = i.target.split('.')[0]
        if importer in rank and target in rank and rank[target] > rank[importer]:
            out.append(f'{i.where} imports {i.target}: {target} is a layer above {importer}')
    return sorted(out)


@pytest.fixture(scope='module')
def tree() -> Scan:
    return scan()


def test_node_modules_are_found_and_are_the_node_executables(tree):
    # the definition must find the nodes, else every check below passes vacuously: the console scripts in a
    # `nodes` subpackage are exactly the node modules
    node_exes = {m for m in import_scan.entry_point_modules().values() if '.nodes.' in m}
    assert tree.node_modules == node_exes, (sorted(tree.node_modules), sorted(node_exes))
    assert len(tree.node_modules) == 6


def test_no_node_module_imports_another_node_module(tree):
    bad = [line for line in node_module_imports(tree) if line.split(':')[0] in tree.node_modules]
    assert not bad, 'node modules import each other (move the shared code to the adapters or a support module):\n' + (
        '\n'.join(bad)
    )


def test_no_module_imports_a_node_module(tree):
    bad = node_module_imports(tree)
    assert not bad, 'node modules are leaves of the import graph:\n' + '\n'.join(bad)


def test_each_package_imports_only_the_packages_below_it(tree):
    assert set(LAYERS) == set(import_scan.PACKAGES)
    bad = layer_violations(tree)
    assert not bad, 'imports against the package layers:\n' + '\n'.join(bad)


def test_the_import_graph_has_no_cycle(tree):
    found = cycles(tree)
    assert not found, 'import cycles:\n' + '\n'.join(' <- '.join(c) for c in found)


def test_no_module_takes_a_private_name_from_another(tree):
    bad = private_imports(tree)
    assert not bad, 'private names used across modules (make them public, in __all__):\n' + '\n'.join(bad)


def test_the_numerical_core_imports_no_ros(tree):
    core = [m for m in tree.modules if _is_core(m)]
    assert 'nonplanar_safety.planner' in core and 'nonplanar_safety.road.road' in core  # the definition holds
    bad = core_ros_imports(tree)
    assert not bad, 'the core imports ROS (move the conversion to nonplanar_safety.adapters):\n' + '\n'.join(bad)


# ----------------------------------------------------------------------------------------- the checks can fail
def _write_tree(root: Path, files: dict[str, str]) -> Path:
    for rel, text in files.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(textwrap.dedent(text))
    for pkg in import_scan.PACKAGES:
        for rel in (f'{pkg}/{pkg}/__init__.py', f'{pkg}/{pkg}/nodes/__init__.py'):
            (root / rel).parent.mkdir(parents=True, exist_ok=True)
            (root / rel).touch()
    return root


def test_each_check_catches_a_synthetic_violation(tmp_path):
    s = scan(
        _write_tree(
            tmp_path,
            {
                'nonplanar_safety/nonplanar_safety/nodes/a_node.py': """
                    from rclpy.node import Node
                    from . import b_node

                    class A(Node):
                        pass
                """,
                'nonplanar_safety/nonplanar_safety/nodes/b_node.py': """
                    import rclpy.lifecycle

                    class B(rclpy.lifecycle.LifecycleNode):
                        pass
                """,
                'nonplanar_safety/nonplanar_safety/tool.py': """
                    def f():
                        from .nodes.a_node import A
                """,
                'nonplanar_safety/nonplanar_safety/x.py': """
                    from typing import TYPE_CHECKING
                    from .y import _hidden
                    if TYPE_CHECKING:
                        from .z import Z
                """,
                'nonplanar_safety/nonplanar_safety/y.py': """
                    from . import x

                    def g():
                        return x._secret
                """,
                'nonplanar_safety/nonplanar_safety/z.py': """
                    from .x import _hidden
                """,
                'nonplanar_safety/nonplanar_safety/road/core.py': """
                    from nav_msgs.msg import Odometry
                    from ..nodes import runtime
                """,
                'nonplanar_safety/nonplanar_safety/nodes/runtime.py': '',
            },
        )
    )
    assert s.node_modules == {'nonplanar_safety.nodes.a_node', 'nonplanar_safety.nodes.b_node'}
    assert node_module_imports(s) == [
        'nonplanar_safety.nodes.a_node:3 imports node module nonplanar_safety.nodes.b_node',
        'nonplanar_safety.tool:3 imports node module nonplanar_safety.nodes.a_node',
    ]
    # x <-> y is a cycle; z -> x and x -> z (TYPE_CHECKING only) is not
    assert [sorted(set(c)) for c in cycles(s)] == [['nonplanar_safety.x', 'nonplanar_safety.y']]
    assert private_imports(s) == [
        'nonplanar_safety.x:3 takes _hidden from nonplanar_safety.y',
        'nonplanar_safety.y:5 uses nonplanar_safety.x._secret',
        'nonplanar_safety.z:2 takes _hidden from nonplanar_safety.x',
    ]
    assert core_ros_imports(s) == [
        'nonplanar_safety.road.core:2 imports nav_msgs.msg',
        'nonplanar_safety.road.core:3 imports nonplanar_safety.nodes.runtime, which is not core',
        'nonplanar_safety.tool:3 imports nonplanar_safety.nodes.a_node, which is not core',
    ]


def test_the_layer_check_catches_an_import_upwards(tmp_path):
    s = scan(
        _write_tree(
            tmp_path,
            {
                'nonplanar_msgs_py/nonplanar_msgs_py/codec.py': 'from nonplanar_safety.road import Road\n',
                'nonplanar_safety/nonplanar_safety/tool.py': 'def f():\n    from nonplanar_bringup import graph\n',
                'nonplanar_sim_bridge/nonplanar_sim_bridge/model.py': 'import nonplanar_safety.planner\n',
                'nonplanar_bringup/nonplanar_bringup/graph.py': 'from nonplanar_sim_bridge import model\n',
            },
        )
    )
    assert layer_violations(s) == [
        'nonplanar_msgs_py.codec:1 imports nonplanar_safety.road: nonplanar_safety is a layer above nonplanar_msgs_py',
        'nonplanar_safety.tool:2 imports nonplanar_bringup.graph: nonplanar_bringup is a layer above nonplanar_safety',
    ]
