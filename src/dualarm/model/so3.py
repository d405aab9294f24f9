"""Small 3-vector helpers of the spatial model, on plain numpy: the cross-product
matrix and the cross product (without `numpy.cross`'s general-axis machinery,
which costs ~15 us a call against ~2 us here: it was the spatial right-hand side's
largest single cost)."""

from __future__ import annotations

import numpy as np

__all__ = ["skew", "cross"]


def skew(a) -> np.ndarray:
    """``[a]x`` (3, 3): ``skew(a) @ b = a x b``."""
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def cross(a, b) -> np.ndarray:
    """``a x b`` (3,) of two 3-vectors (the same arithmetic as `numpy.cross`)."""
    a0, a1, a2 = a
    b0, b1, b2 = b
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])
