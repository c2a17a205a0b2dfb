"""Input checks of the EBD core: :class:`EbdInputError` and the finite scalar / vector checks every entry point
applies to its arguments before any state changes."""

from __future__ import annotations

import math

import numpy as np

__all__ = ['EbdInputError', 'checked_scalar', 'checked_vector']


class EbdInputError(ValueError):
    """Raised for invalid EBD input (NaN/Inf, wrong shape, negative load, mu out of range); names the field."""


def checked_vector(name: str, value, size: int) -> np.ndarray:
    """``value`` as a finite float array of shape ``(size,)``; raises :class:`EbdInputError` naming ``name``."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise EbdInputError(f'{name} must be numeric, got {value!r}') from exc
    if arr.shape != (size,):
        raise EbdInputError(f'{name} must have shape ({size},), got {arr.shape}')
    if not np.isfinite(arr).all():
        raise EbdInputError(f'{name} must be finite, got {arr.tolist()}')
    return arr


def checked_scalar(name: str, value) -> float:
    """``value`` as a finite float (a bool is refused); raises :class:`EbdInputError` naming ``name``."""
    if isinstance(value, bool):
        raise EbdInputError(f'{name} must be a number, got {value!r}')
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise EbdInputError(f'{name} must be a number, got {value!r}') from exc
    if arr.shape != ():
        raise EbdInputError(f'{name} must be a scalar, got shape {arr.shape}')
    x = float(arr)
    if not math.isfinite(x):
        raise EbdInputError(f'{name} must be finite, got {x}')
    return x
