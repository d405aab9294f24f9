"""The decorator of every compiled kernel in dualarm."""

from __future__ import annotations

from numba import njit

__all__ = ["kernel"]

#: Every kernel: cached to disk; IEEE arithmetic (x / 0 gives inf or nan instead
#: of raising; the kernels test determinants and pivots themselves), which also
#: shortens compilation.
kernel = njit(cache=True, error_model="numpy")
