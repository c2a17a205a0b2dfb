"""Start-up parameter sources of a node process: the ``--params-file`` and ``-p`` overrides in its ``--ros-args``.

:func:`parameter_overrides` lists them (:class:`Override`: node key, parameter name, source);
:func:`warn_unused_overrides` warns about each one that no node of the process uses, with the closest valid name;
:func:`startup_error` turns an invalid start-up configuration into one line that names the parameter and where it
was set.
"""

from __future__ import annotations

import difflib
import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from rclpy.exceptions import ParameterException

__all__ = [
    'Override',
    'parameter_overrides',
    'node_key_pattern',
    'warn_unused_overrides',
    'startup_error',
    'one_line',
]


@dataclass(frozen=True)
class Override:
    """One parameter value given at start-up: ``name`` for the nodes ``node_key`` selects, from ``source``."""

    node_key: str  #: parameter-file node key (``/**/safety_node``), or the node name of ``-p node:name:=v``; '' = all
    name: str  #: parameter name (nested YAML keys joined with '.')
    source: str  #: ``file.yaml`` or ``-p name:=value``


def one_line(text: str) -> str:
    """``text`` on one line: each run of whitespace (newlines included) one space, none at either end."""
    return ' '.join(text.split())


def _flatten(prefix: str, value: Any, out: dict[str, Any]) -> None:
    if isinstance(value, dict):
        for k, v in value.items():
            _flatten(f'{prefix}.{k}' if prefix else str(k), v, out)
    else:
        out[prefix] = value


def _file_overrides(path: str) -> list[Override]:
    """The parameters of a ROS 2 parameter file, with the node key of each (nested namespace keys joined)."""
    import yaml

    try:
        with open(path, encoding='utf-8') as f:
            data = yaml.safe_load(f)
    except (OSError, yaml.YAMLError):
        return []  # rcl read it already; nothing more to say here
    found: list[Override] = []

    def walk(key: str, section: Any) -> None:
        if not isinstance(section, dict):
            return
        if 'ros__parameters' in section:
            flat: dict[str, Any] = {}
            _flatten('', section['ros__parameters'] or {}, flat)
            found.extend(Override(key, name, path) for name in flat)
        for k, v in section.items():
            if k != 'ros__parameters':
                walk(f'{key.rstrip("/")}/{str(k).lstrip("/")}', v)

    if isinstance(data, dict):
        for k, v in data.items():
            walk('/' + str(k).lstrip('/'), v)
    return found


def parameter_overrides(argv: Sequence[str]) -> list[Override]:
    """The ``--params-file`` and ``-p`` parameters in the ``--ros-args`` sections of ``argv``, in order."""
    found: list[Override] = []
    in_ros, i = False, 0
    while i < len(argv):
        arg = argv[i]
        if arg == '--ros-args':
            in_ros = True
        elif arg == '--':
            in_ros = False
        elif in_ros and arg == '--params-file' and i + 1 < len(argv):
            found.extend(_file_overrides(argv[i + 1]))
            i += 1
        elif in_ros and arg in ('-p', '--param') and i + 1 < len(argv):
            rule = argv[i + 1]
            target = rule.split(':=', 1)[0]
            node, _, name = target.rpartition(':')
            found.append(Override(node, name, f'-p {rule}'))
            i += 1
        i += 1
    return found


def node_key_pattern(node_key: str) -> re.Pattern:
    """rcl's node-key wildcards as a regex on a fully qualified node name: ``/**`` any namespace (or none),
    ``*`` one name token or part of one."""
    parts = []
    for token in node_key.strip('/').split('/'):
        if token == '**':
            parts.append('(?:/[^/]+)*')
        else:
            parts.append('/' + '[^/]*'.join(re.escape(t) for t in token.split('*')))
    return re.compile(''.join(parts))


def _selects(override: Override, node) -> bool:
    if not override.node_key:
        return True
    if override.source.startswith('-p '):
        return override.node_key in (node.get_name(), node.get_fully_qualified_name())
    return node_key_pattern(override.node_key).fullmatch(node.get_fully_qualified_name()) is not None


def warn_unused_overrides(nodes: Sequence[Any], overrides: Sequence[Override]) -> list[str]:
    """Warn (on the first node's logger) about each start-up override no node of the process uses: a
    parameter-file node key that matches none of ``nodes``, or a name none of the nodes it selects declares,
    each with the closest valid name. Returns the warnings."""
    if not nodes:
        return []
    fqns = [n.get_fully_qualified_name() for n in nodes]
    declared = {n.get_fully_qualified_name(): list(n.get_parameters_by_prefix('')) for n in nodes}
    warnings, keys_seen = [], set()
    for o in overrides:
        selected = [n for n in nodes if _selects(o, n)]
        if not selected:
            if (o.node_key, o.source) not in keys_seen:
                keys_seen.add((o.node_key, o.source))
                head, _, last = o.node_key.rpartition('/')
                close = difflib.get_close_matches(last, [n.get_name() for n in nodes], n=1, cutoff=0.5)
                hint = f" (did you mean '{head}/{close[0]}'?)" if close else ''
                warnings.append(
                    f"{o.source}: node key '{o.node_key}' matches no node of this process ({', '.join(fqns)}){hint}: "
                    'its parameters are ignored'
                )
            continue
        if any(n.has_parameter(o.name) for n in selected):
            continue
        names = sorted({p for n in selected for p in declared[n.get_fully_qualified_name()]})
        close = difflib.get_close_matches(o.name, names, n=1, cutoff=0.6)
        hint = f" (did you mean '{close[0]}'?)" if close else ''
        where = ', '.join(n.get_fully_qualified_name() for n in selected)
        warnings.append(f"{o.source}: '{o.name}' is not a parameter of {where}{hint}: ignored")
    for w in warnings:
        nodes[0].get_logger().warn(w)
    return warnings


#: rclpy's exception texts: ``<message>: <parameter name>`` (rclpy.exceptions.ParameterException)
_RCLPY_VALUE = re.compile(r'Invalid parameter value \((?P<value>.*)\) for parameter\. Reason: (?P<reason>.*)')


def startup_error(exc: Exception, overrides: Sequence[Override] = ()) -> str:
    """One line for an invalid start-up configuration: the parameter, why, and where it was set (the last
    parameter file or ``-p`` rule that sets it), e.g. ``stages: 1 is outside [2, 1000] (set in f.yaml)``."""
    text = one_line(str(exc))
    if isinstance(exc, ParameterException) or text.startswith(('Invalid parameter value', 'Trying to set parameter')):
        body, _, name = text.rpartition(': ')
        m = _RCLPY_VALUE.fullmatch(body)
        text = f'{name}: {m["reason"]}' if m else f'{name}: {body}'
    named = []
    for o in overrides:
        short = o.name.rpartition('.')[2]
        if re.search(rf'(?<![\w.]){re.escape(o.name)}(?![\w])', text) or (short != o.name and f"'{short}'" in text):
            named = [x for x in named if x.name != o.name] + [o]  # the last source wins, as in rcl
    if not named:
        return text
    where = '; '.join(
        f'{o.name} set with {o.source}' if o.source.startswith('-p ') else f'{o.name} set in {o.source}' for o in named
    )
    return f'{text} ({where})'
