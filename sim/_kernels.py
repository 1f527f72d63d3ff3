"""Compiled hot loops of the camera's noise model (numba, cached on disk).

Each computes, pixel by pixel, the same expression as the NumPy code it replaced, in
the same order of operations (no fast-math), so the results are equal to the last
bit; the tests compare them with ``graspling.sim.camera._incidence_cosine_numpy`` and
``graspling.sim.camera._depth_edges_numpy``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, nogil=True, error_model="numpy")
def incidence_cosine(grid):
    """``|cos|`` of the angle between each pixel's ray and the normal ``d/du x d/dv``
    of central differences of the organised cloud ``grid`` (H, W, 3); NaN on the
    image border, at holes and where the normal or the ray has no length."""
    h, w = grid.shape[0], grid.shape[1]
    out = np.full((h, w), np.nan)
    for i in range(1, h - 1):
        for j in range(1, w - 1):
            ax = grid[i, j + 1, 0] - grid[i, j - 1, 0]
            ay = grid[i, j + 1, 1] - grid[i, j - 1, 1]
            az = grid[i, j + 1, 2] - grid[i, j - 1, 2]
            bx = grid[i + 1, j, 0] - grid[i - 1, j, 0]
            by = grid[i + 1, j, 1] - grid[i - 1, j, 1]
            bz = grid[i + 1, j, 2] - grid[i - 1, j, 2]
            nx = ay * bz - az * by
            ny = az * bx - ax * bz
            nz = ax * by - ay * bx
            x, y, z = grid[i, j, 0], grid[i, j, 1], grid[i, j, 2]
            out[i, j] = abs(nx * x + ny * y + nz * z) / math.sqrt(
                (nx * nx + ny * ny + nz * nz) * (x * x + y * y + z * z))
    return out


@njit(cache=True, nogil=True)
def depth_edges(depth, edge_jump):
    """Valid pixels whose depth differs from one of their four neighbours (a hole
    counts as infinitely far; the image border repeats the edge pixel) by more than
    ``edge_jump`` times their own depth."""
    h, w = depth.shape
    out = np.zeros((h, w), dtype=np.bool_)
    for i in range(h):
        for j in range(w):
            d = depth[i, j]
            if not math.isfinite(d):
                continue
            jump = 0.0
            for di, dj in ((0, 1), (0, -1), (1, 0), (-1, 0)):
                a = min(max(i + di, 0), h - 1)
                b = min(max(j + dj, 0), w - 1)
                other = depth[a, b]
                step = abs(other - d) if math.isfinite(other) else np.inf
                if step > jump:
                    jump = step
            out[i, j] = jump > edge_jump * d
    return out
