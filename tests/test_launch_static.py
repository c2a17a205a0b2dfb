"""Launch files (real ROS only: `launch` is not on PyPI) checked statically, and the shared graph description."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from nonplanar_sim_bridge.graph import GRAPH_NODES, demo_graph

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / 'ros2_ws' / 'src'
LAUNCH_FILES = sorted(SRC.glob('*/launch/*.launch.py'))


def _entry_points(pkg: str) -> set[str]:
    tree = ast.parse((SRC / pkg / 'setup.py').read_text())
    return {
        n.value.split(' = ')[0].strip()
        for n in ast.walk(tree)
        if isinstance(n, ast.Constant) and isinstance(n.value, str) and ' = ' in n.value
    }


def test_every_package_with_nodes_ships_launch_files():
    assert {p.parent.parent.name for p in LAUNCH_FILES} == {'nonplanar_safety', 'nonplanar_sim_bridge'}
    assert (SRC / 'nonplanar_sim_bridge/launch/demo.launch.py') in LAUNCH_FILES


@pytest.mark.parametrize('path', LAUNCH_FILES, ids=lambda p: p.name)
def test_launch_file_parses_and_names_existing_executables_and_parameter_files(path):
    tree = ast.parse(path.read_text())
    assert any(isinstance(n, ast.FunctionDef) and n.name == 'generate_launch_description' for n in tree.body)
    strings = [n.value for n in ast.walk(tree) if isinstance(n, ast.Constant) and isinstance(n.value, str)]
    for call in (n for n in ast.walk(tree) if isinstance(n, ast.Call) and getattr(n.func, 'id', '') == 'Node'):
        kw = {k.arg: k.value for k in call.keywords}
        if isinstance(kw.get('package'), ast.Constant):
            pkg, exe = kw['package'].value, kw['executable'].value
            assert exe in _entry_points(pkg), f'{path.name}: {pkg} has no executable {exe}'
    for s in strings:
        if s.endswith('.yaml'):
            assert (path.parent.parent / 'config' / s).is_file(), f'{path.name}: config/{s} missing'


def test_graph_nodes_point_to_installed_executables_and_shipped_parameter_files():
    for spec in GRAPH_NODES.values():
        assert spec.executable in _entry_points(spec.package)
        assert (SRC / spec.package / 'config' / spec.params_file).is_file()
        module, cls = spec.factory.split(':')
        assert (SRC / spec.package / (module.replace('.', '/') + '.py')).is_file()
    assert not GRAPH_NODES['sim'].use_sim_time  # the time source
    names = [s.name for s in demo_graph(safety=False)]
    assert 'safety_node' not in names and 'sim_node' in names
