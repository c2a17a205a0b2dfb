"""Reading OpenDRIVE XML: the document, and attributes (numbers and lane ids), with errors that name the element.

Shared by the road importer (:mod:`.opendrive`) and the map model (:mod:`.xodr_map`). ``where`` is the element's
path as the user reads it (e.g. ``road 7 / planView / geometry[3]``); the error names ``where.key``.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

from .errors import RoadError

__all__ = ['number_attr', 'lane_id_attr', 'parse_xml']

#: Characters of a bad attribute value quoted in an error message.
QUOTED_CHARS = 40


def parse_xml(data: bytes, name: str) -> ET.Element:
    """The root element of the XML document ``data``; RoadError naming the file ``name``, the line and column
    and the parser's reason (e.g. ``mismatched tag``)."""
    try:
        return ET.fromstring(data)
    except ET.ParseError as exc:
        line, col = exc.position
        reason = str(exc).rsplit(': line ', 1)[0]
        raise RoadError(f'{name}: bad XML at line {line}, column {col + 1}: {reason}') from None


def number_attr(el: ET.Element, key: str, where: str, default: float | None = None) -> float:
    """The finite number in attribute ``key`` of ``el``; ``default`` when it is missing (None: required)."""
    raw = el.get(key)
    if raw is None:
        if default is None:
            raise RoadError(f'{where}.{key}: missing required attribute')
        return float(default)
    try:
        v = float(raw)
    except ValueError:
        raise RoadError(f'{where}.{key}: expected a number, got {raw[:QUOTED_CHARS]!r}') from None
    if not math.isfinite(v):
        raise RoadError(f'{where}.{key}: expected a finite number, got {raw[:QUOTED_CHARS]!r}')
    return v


def lane_id_attr(el: ET.Element, key: str, where: str) -> int:
    """The integer lane id in attribute ``key`` of ``el`` (required; ``-1`` and ``-1.0`` both read as -1: some
    exporters write floats)."""
    raw = el.get(key)
    if raw is None or not raw.strip():
        raise RoadError(f'{where}.{key}: missing required attribute')
    try:
        f = float(raw)
        if not f.is_integer():
            raise ValueError
    except ValueError:
        raise RoadError(f'{where}.{key}: expected an integer lane id, got {raw[:QUOTED_CHARS]!r}') from None
    return int(f)
