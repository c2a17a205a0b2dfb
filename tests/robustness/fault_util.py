"""Helpers for the fault-injection tests: enumerate and poke the float fields of a ROS message."""

from __future__ import annotations

import copy
import math
import re

#: Values injected into every float field: NaN, +Inf, -Inf (all must be rejected by the codecs).
NON_FINITE = (math.nan, math.inf, -math.inf)
#: Out-of-range magnitude injected into every float field (finite, physically absurd).
HUGE = 1e12

_FLOAT_TYPES = ('double', 'float')
_ARRAY = re.compile(r'^(?:double|float)\[\d+\]$|^sequence<(?:double|float)(?:, \d+)?>$')


def float_paths(msg, prefix: str = '') -> list[str]:
    """Dotted paths of every float field of ``msg`` (arrays: their first and last element)."""
    paths = []
    for name, typ in msg.get_fields_and_field_types().items():
        value = getattr(msg, name)
        if typ in _FLOAT_TYPES:
            paths.append(prefix + name)
        elif _ARRAY.match(typ):
            n = len(value)
            paths += sorted({f'{prefix}{name}[{i}]' for i in ((0, n - 1) if n else ())})
        elif hasattr(value, 'get_fields_and_field_types'):
            paths += float_paths(value, prefix + name + '.')
    return paths


def poked(msg, path: str, value: float):
    """A deep copy of ``msg`` with the float at ``path`` (as from :func:`float_paths`) set to ``value``."""
    out = copy.deepcopy(msg)
    *parents, leaf = path.split('.')
    obj = out
    for p in parents:
        obj = getattr(obj, p)
    m = re.match(r'^(\w+)\[(\d+)\]$', leaf)
    if m:
        arr = list(getattr(obj, m.group(1)))
        arr[int(m.group(2))] = value
        setattr(obj, m.group(1), arr)
    else:
        setattr(obj, leaf, value)
    return out
