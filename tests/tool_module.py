"""A script of ``tools/`` imported as a module for its tests (the tools are scripts, not a package)."""

from __future__ import annotations

import importlib.util
import sys
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType

ROOT = Path(__file__).resolve().parents[1]


def tool_module(name: str) -> Iterator[ModuleType]:
    """``tools/<name>.py`` as module ``name``, registered in ``sys.modules`` while the caller uses it (dataclasses
    need their module there) and removed after: a generator for a pytest fixture (``yield from``)."""
    spec = importlib.util.spec_from_file_location(name, ROOT / 'tools' / f'{name}.py')
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    try:
        spec.loader.exec_module(module)
        yield module
    finally:
        sys.modules.pop(spec.name, None)
