"""Small input-checking helpers shared by the parameter dataclasses."""

from __future__ import annotations

import math

import numpy as np

from ..errors import ParameterError


def finite_float(value, what: str) -> float:
    """Return ``value`` as a float, or raise ParameterError naming ``what``."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{what} must be a number, got {value!r}") from None
    if not math.isfinite(v):
        raise ParameterError(f"{what} must be finite, got {v}")
    return v


def positive_float(value, what: str, unit: str) -> float:
    """Return ``value`` as a float > 0, or raise ParameterError."""
    v = finite_float(value, what)
    if not v > 0.0:
        raise ParameterError(f"{what} must be > 0 {unit}, got {v:g} {unit}")
    return v


def vector(value, size: int, what: str) -> np.ndarray:
    """Return ``value`` as a finite float64 array of shape (size,)."""
    try:
        a = np.array(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ParameterError(f"{what} must be {size} numbers, got {value!r}") from None
    if a.shape != (size,):
        raise ParameterError(f"{what} must have {size} entries, got {a.size}")
    if not np.all(np.isfinite(a)):
        raise ParameterError(f"{what} must be finite, got {a.tolist()}")
    return a

