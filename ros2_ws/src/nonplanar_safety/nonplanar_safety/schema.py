"""Parameter schema carried by frozen dataclasses: one description, range and reason per field.

A parameter class (``VehicleParams``, ``EbdParams``, ``TrackingParams``) declares each field with
``field(default=..., metadata=field_meta(doc, lo, hi, why))`` and inherits :class:`ParamSchema`, which reads
the metadata back: the nodes declare their ROS parameters with these descriptions and ranges, and the classes
check the ranges themselves on construction, so both come from one place.
"""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar

__all__ = ['ParamSchema', 'field_meta']


def field_meta(doc: str = '', lo: float | None = None, hi: float | None = None, why: str = '') -> dict[str, Any]:
    """Field metadata: ``doc`` (description with unit), the inclusive ``range`` (lo, hi) (None: no range, e.g. a
    bool) and ``why`` the range is what it is ('' where it needs no reason)."""
    return {'doc': doc, 'range': None if lo is None else (lo, hi), 'why': why}


class ParamSchema:
    """Mixin for a frozen dataclass whose fields carry :func:`field_meta` metadata.

    Subclasses set ``_SCHEMA_ERROR`` (the ValueError subclass raised for an unknown name) and ``_SCHEMA_OWNER``
    (the word naming the parameters in messages, e.g. 'EBD').
    """

    _SCHEMA_ERROR: ClassVar[type[ValueError]] = ValueError
    _SCHEMA_OWNER: ClassVar[str] = ''

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in dataclasses.fields(cls))

    @classmethod
    def limits(cls) -> dict[str, tuple[float, float]]:
        """Field name -> inclusive (lo, hi) range (of every element of a tuple field); fields without one are left
        out."""
        return {f.name: f.metadata['range'] for f in dataclasses.fields(cls) if f.metadata.get('range') is not None}

    @classmethod
    def range_reasons(cls) -> dict[str, str]:
        """Field name -> why its range is what it is ('' where it is not needed)."""
        return {f.name: f.metadata.get('why', '') for f in dataclasses.fields(cls)}

    @classmethod
    def descriptions(cls) -> dict[str, str]:
        """Field name -> one-line description with unit (for ROS parameter descriptors)."""
        return {f.name: f.metadata.get('doc', '') for f in dataclasses.fields(cls)}

    def replace(self, **overrides: Any):
        """A copy with fields overridden by name; an unknown name raises the class's schema error."""
        unknown = set(overrides) - set(self.field_names())
        if unknown:
            raise self._SCHEMA_ERROR(f'unknown {self._SCHEMA_OWNER} parameter(s): {", ".join(sorted(unknown))}')
        return dataclasses.replace(self, **overrides)
