"""Compiled hot loop of the planner: per-slice point counts and bounds in one pass.

The plain NumPy reference is :func:`graspling.grasping.strategies.slice_statistics_reference`;
the tests compare the two on random clouds.
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def slice_bounds(local: np.ndarray, index: np.ndarray, n: int):
    """Counts ``(n,)`` and per-axis minimum and maximum ``(n, 3)`` of the points of
    each slice (``index[i]`` is the slice of point ``i``); NaN bounds when empty."""
    counts = np.zeros(n, dtype=np.int64)
    mins = np.full((n, 3), np.inf)
    maxs = np.full((n, 3), -np.inf)
    for i in range(local.shape[0]):
        k = index[i]
        counts[k] += 1
        for axis in range(3):
            value = local[i, axis]
            if value < mins[k, axis]:
                mins[k, axis] = value
            if value > maxs[k, axis]:
                maxs[k, axis] = value
    for k in range(n):
        if counts[k] == 0:
            for axis in range(3):
                mins[k, axis] = np.nan
                maxs[k, axis] = np.nan
    return counts, mins, maxs
