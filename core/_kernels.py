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


@njit(cache=True, nogil=True, inline="always")
def insert_nearest(best, which, slot, d, index):
    """Put distance ``d`` of point ``index`` into the ascending ``best`` (and ``which``,
    the points' indices) at ``slot`` or before it: after every entry at the same
    distance, the entries from there to ``slot - 1`` moving one place on (``slot``'s
    own entry is overwritten: the caller's free or dropped place)."""
    while slot > 0 and best[slot - 1] > d:
        best[slot] = best[slot - 1]
        which[slot] = which[slot - 1]
        slot -= 1
    best[slot] = d
    which[slot] = index
