"""What rosbag2 (Jazzy) writes besides the CDR payloads: message definitions, type hashes, QoS YAML.

Everything here reproduces the format of rosbag2's own MCAP storage plugin so that a bag written
by :mod:`.bag` reads like one recorded with ``ros2 bag record -s mcap``:

* schema data = the ``.msg`` text of the type followed by each dependency, depth first, each
  introduced by a line of 80 ``=`` and ``MSG: pkg/Type`` (rosbag2_cpp
  ``LocalMessageDefinitionSource``: dependencies parsed from the field types of the ``.msg`` file,
  sorted by name, each one written once);
* ``topic_type_hash`` = the RIHS01 hash that rosidl generated next to the ``.msg`` file
  (``share/<pkg>/msg/<Type>.json``, ``type_hashes[0]``), which is what rclcpp reports;
* ``offered_qos_profiles`` = a YAML list of QoS dicts in the metadata-version-9 spelling
  (``history: keep_last``, ``reliability: reliable``, ``durability: transient_local``, ...).

Only the ament index of the running environment is read (``share/<pkg>/msg``); nothing is
downloaded. Type names are the ROS 2 form ``pkg/msg/Type``.
"""

from __future__ import annotations

import functools
import importlib
import json
import os
import re
import sys
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import yaml

__all__ = [
    'DefinitionError',
    'ROS_DISTRO',
    'DELIMITER',
    'type_name_of',
    'message_class',
    'message_definition',
    'type_hash',
    'has_header',
    'qos_dict',
    'qos_yaml',
]

#: Written in the ``rosbag2`` Metadata record and metadata.yaml (the ROS distribution of rclpy here).
ROS_DISTRO = os.environ.get('ROS_DISTRO', 'jazzy') or 'jazzy'
#: Separator line between concatenated definitions (80 '=').
DELIMITER = '=' * 80

_PRIMITIVES = frozenset(
    ('bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8')
    + ('int16', 'uint16', 'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring')
)
# Same expression as rosbag2_cpp's MSG_FIELD_TYPE_REGEX: a field type at the start of a line.
_FIELD_TYPE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
_TYPE_NAME = re.compile(r'^([a-zA-Z][a-zA-Z0-9_]*)/(?:([a-zA-Z][a-zA-Z0-9_]*)/)?([a-zA-Z][a-zA-Z0-9_]*)$')


class DefinitionError(LookupError):
    """A message type whose definition cannot be found or parsed (the message names the type)."""


def _split(type_name: str) -> tuple[str, str, str]:
    m = _TYPE_NAME.match(type_name)
    if not m:
        raise DefinitionError(f'not a ROS message type name: {type_name!r} (expected pkg/msg/Type)')
    return m.group(1), m.group(2) or 'msg', m.group(3)


def type_name_of(msg_class: type) -> str:
    """``sensor_msgs.msg.Imu`` -> ``'sensor_msgs/msg/Imu'``."""
    module = msg_class.__module__.split('.')
    if len(module) < 2:
        raise DefinitionError(f'{msg_class!r} is not a generated ROS message class')
    return f'{module[0]}/{module[1]}/{msg_class.__name__}'


def message_class(type_name: str) -> type:
    """The rclpy message class of ``pkg/msg/Type`` (imported)."""
    pkg, sub, name = _split(type_name)
    try:
        return getattr(importlib.import_module(f'{pkg}.{sub}'), name)
    except (ImportError, AttributeError) as exc:
        raise DefinitionError(f'no Python message class for {type_name!r}: {exc}') from None


def _share_dirs(pkg: str) -> list[Path]:
    dirs = []
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

        try:
            dirs.append(Path(get_package_share_directory(pkg)))
        except PackageNotFoundError:
            pass
    except ImportError:  # pragma: no cover - ament_index_python ships with rclpy
        pass
    dirs.append(Path(sys.prefix) / 'share' / pkg)  # the venv root is an ament prefix (PyPI wheels)
    return dirs


def _interface_file(type_name: str, ext: str) -> Path:
    pkg, sub, name = _split(type_name)
    for share in _share_dirs(pkg):
        path = share / sub / f'{name}{ext}'
        if path.is_file():
            return path
    raise DefinitionError(f'no {sub}/{name}{ext} for {type_name!r} in the ament index (share/{pkg})')


@functools.cache
def _msg_text(type_name: str) -> str:
    return _interface_file(type_name, '.msg').read_text(encoding='utf-8')


def _dependencies(text: str, package: str) -> list[str]:
    deps = set()
    for m in _FIELD_TYPE.finditer(text):
        t = m.group(1)
        if t in _PRIMITIVES:
            continue
        deps.add(t if '/' in t else f'{package}/{t}')
    return sorted(deps)


@functools.cache
def message_definition(type_name: str) -> str:
    """rosbag2's concatenated ``ros2msg`` definition of ``type_name`` with all its dependencies.

    Raises :class:`DefinitionError` when a ``.msg`` file is missing (the message names the type).
    """
    seen: set[str] = set()

    def append(t: str, depth: int) -> str:
        if depth <= 0:
            raise DefinitionError(f'definition of {type_name!r} nests too deep (cycle?) at {t!r}')
        pkg, _, _ = _split(t)
        text = _msg_text(t)
        out = text
        for dep in _dependencies(text, pkg):
            if dep not in seen:
                seen.add(dep)
                out += f'\n{DELIMITER}\nMSG: {dep}\n' + append(dep, depth - 1)
        return out

    pkg, sub, name = _split(type_name)
    return append(f'{pkg}/{sub}/{name}', 50)


@functools.cache
def type_hash(type_name: str) -> str | None:
    """RIHS01 type hash of ``type_name`` from rosidl's ``<Type>.json``, or None if not installed."""
    try:
        data = json.loads(_interface_file(type_name, '.json').read_text(encoding='utf-8'))
    except (DefinitionError, ValueError):
        return None
    for entry in data.get('type_hashes', ()):
        if entry.get('type_name') == type_name:
            return entry.get('hash_string')
    return None


def has_header(msg_class: type) -> bool:
    """True when the first field is ``std_msgs/Header header`` (its stamp is then the first CDR bytes)."""
    fields = list(msg_class.get_fields_and_field_types().items())
    return bool(fields) and fields[0] == ('header', 'std_msgs/Header')


# ----------------------------------------------------------------------------- QoS

_ENUM_NAMES = {
    'history': {0: 'system_default', 1: 'keep_last', 2: 'keep_all', 3: 'unknown'},
    'reliability': {0: 'system_default', 1: 'reliable', 2: 'best_effort', 3: 'unknown', 4: 'best_available'},
    'durability': {0: 'system_default', 1: 'transient_local', 2: 'volatile', 3: 'unknown', 4: 'best_available'},
    'liveliness': {0: 'system_default', 1: 'automatic', 3: 'manual_by_topic', 4: 'unknown', 5: 'best_available'},
}


def _time(value: Any) -> dict[str, int]:
    ns = int(value.nanoseconds) if hasattr(value, 'nanoseconds') else int(value)
    sec, nsec = divmod(max(ns, 0), 1_000_000_000)
    return {'sec': sec, 'nsec': nsec}


def qos_dict(profile: Any) -> dict[str, Any]:
    """An rclpy ``QoSProfile`` as rosbag2 (metadata version 9) serializes it."""
    if isinstance(profile, Mapping):
        return dict(profile)
    return {
        'history': _ENUM_NAMES['history'].get(int(profile.history), 'unknown'),
        'depth': int(profile.depth),
        'reliability': _ENUM_NAMES['reliability'].get(int(profile.reliability), 'unknown'),
        'durability': _ENUM_NAMES['durability'].get(int(profile.durability), 'unknown'),
        'deadline': _time(profile.deadline),
        'lifespan': _time(profile.lifespan),
        'liveliness': _ENUM_NAMES['liveliness'].get(int(profile.liveliness), 'unknown'),
        'liveliness_lease_duration': _time(profile.liveliness_lease_duration),
        'avoid_ros_namespace_conventions': bool(profile.avoid_ros_namespace_conventions),
    }


def qos_yaml(profiles: Iterable[Any]) -> str:
    """The ``offered_qos_profiles`` channel-metadata string (YAML list; '' for no profile)."""
    dicts = [qos_dict(p) for p in profiles]
    if not dicts:
        return ''
    return yaml.safe_dump(dicts, sort_keys=False, default_flow_style=False).rstrip('\n')
