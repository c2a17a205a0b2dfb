"""The import graph of the four ROS packages, read with ``ast`` (nothing is imported or executed).

Used by tests/test_imports.py (boundaries, cycles, private names) and tests/test_manifests.py (package.xml
against what each package imports). ``scan(src)`` reads ``src/<package>/<package>/**/*.py`` as modules and
``src/<package>/launch/*.py`` as launch files (scanned for their imports, not modules of the graph).
"""

from __future__ import annotations

import ast
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / 'ros2_ws' / 'src'
PACKAGES = ('nonplanar_msgs_py', 'nonplanar_safety', 'nonplanar_sim_bridge', 'nonplanar_bringup')
#: Fully qualified rclpy classes whose subclasses are ROS nodes: a module defining one is a node module.
NODE_BASES = frozenset({'rclpy.node.Node', 'rclpy.lifecycle.LifecycleNode', 'rclpy.lifecycle.node.LifecycleNode'})


@dataclass(frozen=True)
class Import:
    """One imported module (``import a.b``) or one ``from a.b import n`` statement's module ``a.b`` and names."""

    importer: str  #: module name (or 'pkg/launch/x.launch.py' for a launch file)
    target: str  #: absolute dotted name of the imported module (``from pkg import mod``: ``pkg.mod``)
    names: tuple[str, ...]  #: the names a ``from`` import takes from ``target`` (empty for a module import)
    module_level: bool  #: executed at import (not inside a function)
    type_checking: bool  #: inside ``if TYPE_CHECKING:`` (never executed)
    lineno: int

    @property
    def where(self) -> str:
        return f'{self.importer}:{self.lineno}'


@dataclass
class Scan:
    modules: dict[str, Path] = field(default_factory=dict)  #: module name -> file
    package_of: dict[str, str] = field(default_factory=dict)  #: module or launch file -> ROS package
    imports: list[Import] = field(default_factory=list)
    node_modules: set[str] = field(default_factory=set)  #: modules defining a subclass of a NODE_BASES class
    attribute_uses: list[tuple[str, str, str, int]] = field(default_factory=list)  #: (importer, module, attr, line)

    def top_level(self, package: str, *, launch: bool = True) -> set[str]:
        """Top-level names of every module a package's files import (own modules included)."""
        return {
            i.target.split('.')[0]
            for i in self.imports
            if self.package_of[i.importer] == package and (launch or i.importer in self.modules)
        }


def _module_name(package_dir: Path, path: Path) -> str:
    parts = list(path.relative_to(package_dir.parent).with_suffix('').parts)
    if parts[-1] == '__init__':
        parts.pop()
    return '.'.join(parts)


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == 'TYPE_CHECKING') or (
        isinstance(test, ast.Attribute) and test.attr == 'TYPE_CHECKING'
    )


def _absolute(importer: str, is_package: bool, module: str | None, level: int) -> str:
    if level == 0:
        return module or ''
    base = importer.split('.') if is_package else importer.split('.')[:-1]
    base = base[: len(base) - (level - 1)]
    return '.'.join(base + ([module] if module else []))


def _statements(
    body: Iterable[ast.AST], in_function: bool, in_type_checking: bool
) -> Iterator[tuple[ast.AST, bool, bool]]:
    """Every node under ``body`` with (inside a function, inside ``if TYPE_CHECKING:``)."""
    for node in body:
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            yield from _statements(node.body, in_function, True)
            yield from _statements(node.orelse, in_function, in_type_checking)
            continue
        yield node, in_function, in_type_checking
        inner = in_function or isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda)
        yield from _statements(ast.iter_child_nodes(node), inner, in_type_checking)


def _read(scan: Scan, name: str, path: Path, is_package: bool) -> None:
    tree = ast.parse(path.read_text(), filename=str(path))
    bound: dict[str, str] = {}  # local name -> fully qualified name it was imported as
    for node, in_function, in_type_checking in _statements(tree.body, False, False):
        if isinstance(node, ast.Import):
            for alias in node.names:
                scan.imports.append(Import(name, alias.name, (), not in_function, in_type_checking, node.lineno))
                if alias.asname:  # `import a.b as c` binds c to a.b
                    bound[alias.asname] = alias.name
                else:  # `import a.b` binds a
                    bound[alias.name.split('.')[0]] = alias.name.split('.')[0]
        elif isinstance(node, ast.ImportFrom):
            base = _absolute(name, is_package, node.module, node.level)
            if base == '__future__':
                continue
            taken = []
            for alias in node.names:
                bound[alias.asname or alias.name] = f'{base}.{alias.name}'
                sub = f'{base}.{alias.name}'
                if sub in scan.modules:  # `from pkg import module`: an import of that module
                    scan.imports.append(Import(name, sub, (), not in_function, in_type_checking, node.lineno))
                else:
                    taken.append(alias.name)
            if taken or not node.names:
                scan.imports.append(Import(name, base, tuple(taken), not in_function, in_type_checking, node.lineno))
    for node, _, _ in _statements(tree.body, False, False):
        if isinstance(node, ast.ClassDef):
            for b in node.bases:
                if _qualified(b, bound) in NODE_BASES:
                    scan.node_modules.add(name)
        elif isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name):
            target = bound.get(node.value.id)
            if target in scan.modules:
                scan.attribute_uses.append((name, target, node.attr, node.lineno))


def _qualified(expr: ast.expr, bound: dict[str, str]) -> str | None:
    if isinstance(expr, ast.Name):
        return bound.get(expr.id)
    if isinstance(expr, ast.Attribute):
        head = _qualified(expr.value, bound)
        return f'{head}.{expr.attr}' if head else None
    return None


def scan(src: Path = SRC) -> Scan:
    out = Scan()
    files: list[tuple[str, Path, bool]] = []
    for pkg in PACKAGES:
        package_dir = src / pkg / pkg
        for path in sorted(package_dir.rglob('*.py')):
            name = _module_name(package_dir, path)
            out.modules[name] = path
            out.package_of[name] = pkg
            files.append((name, path, path.name == '__init__.py'))
        for path in sorted((src / pkg / 'launch').glob('*.py')):
            name = f'{pkg}/launch/{path.name}'
            out.package_of[name] = pkg
            files.append((name, path, False))
    for name, path, is_package in files:  # after every module is known: `from pkg import module` resolves
        _read(out, name, path, is_package)
    return out


def entry_point_modules(src: Path = SRC) -> dict[str, str]:
    """console_scripts of every package's setup.py: executable name -> module."""
    out = {}
    for pkg in PACKAGES:
        for node in ast.walk(ast.parse((src / pkg / 'setup.py').read_text())):
            if isinstance(node, ast.Constant) and isinstance(node.value, str) and ' = ' in node.value:
                exe, _, target = node.value.partition(' = ')
                out[exe.strip()] = target.split(':')[0].strip()
    return out
