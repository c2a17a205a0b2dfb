"""Validated parameter dataclasses: one base that checks every field from its metadata.

A parameter class is a frozen dataclass that inherits :class:`ParamSchema`, names its error class and the word
for its parameters in messages (``class EbdParams(ParamSchema, error=EbdParamsError, owner='EBD')``) and declares
each field with ``field(default=..., metadata=field_meta(doc, lo, hi, why))``. The metadata serves twice: the
nodes declare their ROS parameters with these descriptions and ranges, and the base checks every field against
them on construction, so both come from one place. A field without metadata is checked by its kind alone.

The kind of a field is the type of its default (or of its ``default_factory``):

* bool: a bool;
* int: an integer (an integral number, not a bool), stored as int;
* float: a finite real number (int, float, numpy scalar; not a bool), stored as float;
* tuple: a sequence (list, tuple, 1-D numpy array) of ``len(default)`` finite numbers, stored as a tuple of floats,
  the range applying to every element; with ``broadcast`` a single number sets every element;
* str: a str, one of ``choices`` when given;
* a ParamSchema subclass as ``default_factory``: an instance of it, or a mapping for its :meth:`from_mapping`
  (None: the default), its errors re-raised as this class's error naming the field;
* any field with ``convert``: that function, value -> stored value, does the whole check (raising the class's
  error itself).

A range is inclusive, ``lo_open`` makes the lower bound exclusive (> lo), and either bound may be None (no bound on
that side). Checks that tie fields together belong to the subclass: it overrides :meth:`ParamSchema._check_relations`,
which runs after every field has passed its own check.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from types import MappingProxyType
from typing import Any, ClassVar

import numpy as np

__all__ = ['NON_NEGATIVE', 'POSITIVE', 'ParamSchema', 'field_meta', 'is_number']


def field_meta(
    doc: str = '',
    lo: float | None = None,
    hi: float | None = None,
    why: str = '',
    *,
    lo_open: bool = False,
    labels: tuple[str, ...] = (),
    broadcast: bool = False,
    choices: tuple[str, ...] = (),
    convert: Callable[[Any], Any] | None = None,
) -> Mapping[str, Any]:
    """Field metadata for :class:`ParamSchema` (read-only).

    ``doc``: description with unit; ``lo``, ``hi``: the inclusive range (None: no bound on that side; both None:
    no range, e.g. a bool), ``lo_open``: the lower bound is exclusive; ``why`` the range is what it is ('' where
    it needs no reason). Tuple fields: ``labels`` name the elements in messages (e.g. the wheels), ``broadcast``
    lets one number set every element. String fields: the accepted ``choices`` (empty: any string).
    ``convert``: a function that checks and converts the value itself (for a structure the kinds do not cover).
    """
    return MappingProxyType(
        {
            'doc': doc,
            'range': None if lo is None and hi is None else (lo, hi),
            'lo_open': lo_open,
            'why': why,
            'labels': tuple(labels),
            'broadcast': broadcast,
            'choices': tuple(choices),
            'convert': convert,
        }
    )


#: Metadata of a number with no description that must be > 0, resp. >= 0 (no upper bound).
POSITIVE = field_meta('', 0.0, None, lo_open=True)
NON_NEGATIVE = field_meta('', 0.0, None)


def is_number(value: Any) -> bool:
    """True for a real number (int, float, numpy integer or floating scalar), False for a bool or anything else."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def _fmt(x: float) -> str:
    """A bound for a message: an int exactly, a float in ``g`` format."""
    return str(x) if isinstance(x, numbers.Integral) else f'{x:g}'


def _range_text(lo: float | None, hi: float | None, lo_open: bool) -> str:
    """'in [lo, hi]', 'in (lo, hi]', '>= lo', '> lo' or '<= hi'."""
    if lo is None:
        return f'<= {_fmt(hi)}'
    if hi is None:
        return f'{">" if lo_open else ">="} {_fmt(lo)}'
    return f'in {"(" if lo_open else "["}{_fmt(lo)}, {_fmt(hi)}]'


class ParamSchema:
    """Base of a frozen parameter dataclass whose fields carry :func:`field_meta` metadata (module docstring).

    A subclass passes ``error`` (the ValueError subclass it raises) and ``owner`` (the word naming its parameters
    in messages, e.g. 'EBD') as class keywords. Construction checks and converts every field; :meth:`from_mapping`
    and :meth:`replace` refuse unknown names.
    """

    _SCHEMA_ERROR: ClassVar[type[ValueError]] = ValueError
    _SCHEMA_OWNER: ClassVar[str] = ''

    def __init_subclass__(cls, error: type[ValueError] | None = None, owner: str | None = None, **kwargs: Any):
        super().__init_subclass__(**kwargs)
        if error is not None:
            cls._SCHEMA_ERROR = error
        if owner is not None:
            cls._SCHEMA_OWNER = owner

    # ------------------------------------------------------------------ schema read back

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in dataclasses.fields(cls))

    @classmethod
    def limits(cls) -> dict[str, tuple[float | None, float | None]]:
        """Field name -> (lo, hi) range (of every element of a tuple field; None: no bound on that side; inclusive,
        but for the lower bound of a field whose metadata has ``lo_open``); fields without one are left out."""
        return {f.name: f.metadata['range'] for f in dataclasses.fields(cls) if f.metadata.get('range') is not None}

    @classmethod
    def range_reasons(cls) -> dict[str, str]:
        """Field name -> why its range is what it is ('' where it is not needed)."""
        return {f.name: f.metadata.get('why', '') for f in dataclasses.fields(cls)}

    @classmethod
    def descriptions(cls) -> dict[str, str]:
        """Field name -> one-line description with unit (for ROS parameter descriptors)."""
        return {f.name: f.metadata.get('doc', '') for f in dataclasses.fields(cls)}

    # ------------------------------------------------------------------ construction

    def __post_init__(self):
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, self._checked(f, getattr(self, f.name)))
        self._check_relations()

    def _check_relations(self) -> None:
        """Checks that tie fields together (after each field passed its own); none here."""

    def _fail(self, message: str) -> ValueError:
        return self._SCHEMA_ERROR(f'{self._SCHEMA_OWNER} parameter {message}')

    def _checked(self, f: dataclasses.Field, value: Any) -> Any:
        """``value`` of field ``f`` checked and converted by the field's kind (module docstring)."""
        meta = f.metadata
        if meta.get('convert') is not None:
            return meta['convert'](value)
        factory = f.default_factory
        if isinstance(factory, type) and issubclass(factory, ParamSchema):
            return self._nested(f.name, factory, value)
        if f.default is not dataclasses.MISSING:
            default = f.default
        elif factory is not dataclasses.MISSING:
            default = factory()
        else:
            raise TypeError(f'{type(self).__name__}.{f.name} has no default: give it a convert function')
        name = repr(f.name)
        if isinstance(default, bool):
            if not isinstance(value, bool):
                raise self._fail(f'{name} must be a bool, got {value!r}')
            return value
        if isinstance(default, str):
            if not isinstance(value, str):
                raise self._fail(f'{name} must be a string, got {value!r}')
            choices = meta.get('choices', ())
            if choices and value not in choices:
                raise self._fail(f'{name} must be one of {choices}, got {value!r}')
            return value
        if isinstance(default, tuple):
            return self._sequence(f, len(default), value)
        integer = isinstance(default, int)
        return self._number(f.name, value, meta, integer=integer)

    def _number(self, name: str, value: Any, meta: Mapping[str, Any], integer: bool = False, label: str = ''):
        """One number, checked against the field's range; ``name`` with the element ``label`` names it."""
        where = repr(name) + label
        if not is_number(value):
            raise self._fail(f'{where} must be {"an integer" if integer else "a number"}, got {value!r}')
        if not math.isfinite(value):
            raise self._fail(f'{where} must be finite, got {value!r}')
        if integer:
            if not (isinstance(value, numbers.Integral) or float(value).is_integer()):
                raise self._fail(f'{where} must be an integer, got {value!r}')
            x = int(value)
        else:
            x = float(value)
        span = meta.get('range')
        if span is not None:
            lo, hi = span
            lo_open = meta.get('lo_open', False)
            if (lo is not None and (x <= lo if lo_open else x < lo)) or (hi is not None and x > hi):
                why = meta.get('why', '')
                raise self._fail(
                    f'{where} must be {_range_text(lo, hi, lo_open)}' + (f' ({why})' if why else '') + f', got {x!r}'
                )
        return x

    def _sequence(self, f: dataclasses.Field, size: int, value: Any) -> tuple:
        """A tuple field: ``size`` numbers, each checked against the field's range."""
        meta = f.metadata
        labels = meta.get('labels', ())
        if meta.get('broadcast') and is_number(value):
            value = (value,) * size
        if (
            isinstance(value, (str, bytes))
            or not isinstance(value, (Sequence, np.ndarray))
            or (isinstance(value, np.ndarray) and value.ndim != 1)
            or len(value) != size
        ):
            what = f'a sequence of {size} numbers' + (f' ({", ".join(labels)})' if labels else '')
            raise self._fail(f'{f.name!r} must be {what}, got {value!r}')
        return tuple(
            self._number(f.name, item, meta, label=f'[{k}]' + (f' ({labels[k]})' if labels else ''))
            for k, item in enumerate(value)
        )

    def _nested(self, name: str, cls: type[ParamSchema], value: Any) -> ParamSchema:
        """A nested parameter set: an instance of ``cls``, or a mapping (None: empty) for ``cls.from_mapping``."""
        if isinstance(value, cls):
            return value
        if value is not None and not isinstance(value, Mapping):
            raise self._fail(f'{name!r} must be a {cls.__name__} or a mapping, got {value!r}')
        try:
            return cls.from_mapping(value)
        except ValueError as exc:
            raise self._fail(f'{name!r}: {exc}') from None

    # ------------------------------------------------------------------ other ways to build one

    @classmethod
    def _reject_unknown(cls, names: Any) -> None:
        unknown = set(names) - set(cls.field_names())
        if unknown:
            raise cls._SCHEMA_ERROR(f'unknown {cls._SCHEMA_OWNER} parameter(s): {", ".join(sorted(map(str, unknown)))}')

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any] | None, **overrides: Any):
        """Build from a mapping of field names (e.g. parsed YAML; None: empty) updated by ``overrides``; missing
        fields take their defaults; a non-mapping or an unknown name raises the class's error."""
        if data is None:
            data = {}
        if not isinstance(data, Mapping):
            raise cls._SCHEMA_ERROR(f'{cls._SCHEMA_OWNER} parameters must be a mapping, got {type(data).__name__}')
        merged = {**data, **overrides}
        cls._reject_unknown(merged)
        return cls(**merged)

    def replace(self, **overrides: Any):
        """A copy with fields overridden by name (checked again); an unknown name raises the class's error."""
        self._reject_unknown(overrides)
        return dataclasses.replace(self, **overrides)

    @classmethod
    def read_yaml(cls, path: str | Path) -> Any:
        """The parsed YAML document in ``path`` (None for an empty file); the class's error if it cannot be read."""
        import yaml

        try:
            return yaml.safe_load(Path(path).read_text())
        except (OSError, yaml.YAMLError) as exc:
            raise cls._SCHEMA_ERROR(f'cannot read {cls._SCHEMA_OWNER} parameter file {path}: {exc}') from exc
