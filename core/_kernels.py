"""Compiled helpers shared by more than one stage (perception and grasping)."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def column_bounds(values):
    """Per-column minimum and maximum of an ``(N, D)`` array (one pass)."""
    n, d = values.shape
    lo = np.empty(d)
    hi = np.empty(d)
    for j in range(d):
        lo[j] = np.inf
        hi[j] = -np.inf
    for i in range(n):
        for j in range(d):
            v = values[i, j]
            if v < lo[j]:
                lo[j] = v
            if v > hi[j]:
                hi[j] = v
    return lo, hi
