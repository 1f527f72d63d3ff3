"""Compiled hot loop of the planner: per-slice point counts and bounds in one pass.

The plain NumPy reference is :func:`graspling.grasping.strategies.slice_statistics_reference`;
the tests compare the two on random clouds.
"""

from __future__ import annotations

import numba
import numpy as np

from graspling._kernels import column_bounds, insert_nearest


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


@numba.njit(cache=True, nogil=True)
def _occupied(x, y, z, grid, lo, voxel):
    i = int(np.floor((x - lo[0]) / voxel))
    j = int(np.floor((y - lo[1]) / voxel))
    k = int(np.floor((z - lo[2]) / voxel))
    if i < 0 or j < 0 or k < 0 or i >= grid.shape[0] or j >= grid.shape[1] or k >= grid.shape[2]:
        return False
    return grid[i, j, k]


@numba.njit(cache=True, nogil=True)
def _room(x, y, z, shape, lo, voxel):
    """How far (voxels) the point may move before it can enter an occupied voxel: its
    distance to the grid, which holds every occupied voxel (0 inside it)."""
    u = (x - lo[0]) / voxel
    v = (y - lo[1]) / voxel
    w = (z - lo[2]) / voxel
    du = max(0.0, -u, u - shape[0])
    dv = max(0.0, -v, v - shape[1])
    dw = max(0.0, -w, w - shape[2])
    return np.sqrt(du * du + dv * dv + dw * dw)


@numba.njit(cache=True, nogil=True, inline="always")
def _to_object(R, p, g0, g1, g2, d):
    """Gripper-frame point ``(g0, g1, g2)`` in the object frame, moved ``d`` along the
    approach (the coordinates are passed one by one: a row view per point would cost
    more than the arithmetic)."""
    x = R[0, 0] * g0 + R[0, 1] * g1 + R[0, 2] * g2 + p[0] + d * R[0, 2]
    y = R[1, 0] * g0 + R[1, 1] * g1 + R[1, 2] * g2 + p[1] + d * R[1, 2]
    z = R[2, 0] * g0 + R[2, 1] * g1 + R[2, 2] * g2 + p[2] + d * R[2, 2]
    return x, y, z


@numba.njit(cache=True, nogil=True)
def hand_sweep_many(paths, drops, which, palm, Rs, ps, offsets, n_offsets, starts, grid,
                    travel, lo, voxel, table, margin, chain):
    """The hand checks of :func:`graspling.grasping.feasibility.check_grasps` for ``G``
    grasps in one call (:func:`_sweep` each): ``Rs (G, 3, 3)``, ``ps (G, 3)``;
    ``drops (U, F, T, S)`` the distinct drops, grasp ``g`` taking ``drops[which[g]]``;
    ``offsets (G, O)`` of which the first ``n_offsets[g]`` count; ``starts (G,)`` the
    closing angle index each grasp's hand starts from (its preshape); ``travel`` as
    :func:`_sweep` takes it. Returns the
    per-grasp ``codes, wheres, values (G,), contact_index (G, F), contacts (G, F, 3),
    lowest (G,)``, the contact indices counted from each grasp's start."""
    G, F = Rs.shape[0], paths.shape[0]
    codes = np.zeros(G, np.int64)
    wheres = np.zeros(G, np.int64)
    values = np.zeros(G)
    index = np.full((G, F), -1, np.int64)
    contacts = np.zeros((G, F, 3))
    lowest = np.zeros(G)
    for g in range(G):
        code, where, value, idx, cts, low = _sweep(
            paths, drops[which[g]], palm, Rs[g], ps[g], offsets[g], n_offsets[g], starts[g],
            grid, travel, lo, voxel, table, margin, chain)
        codes[g] = code
        wheres[g] = where
        values[g] = value
        index[g] = idx
        contacts[g] = cts
        lowest[g] = low
    return codes, wheres, values, index, contacts, lowest


@numba.njit(cache=True, nogil=True)
def _sweep(paths, drops, palm, R, p, offsets, n_offsets, start, grid, travel, lo, voxel,
           table, margin, chain):
    """The hand checks of :func:`graspling.grasping.feasibility.check_grasp` in one pass,
    the hand starting at closing angle index ``start`` and approaching along the first
    ``n_offsets`` of ``offsets``.

    ``paths (F, T, S, 3)`` are the fingers' centre-line points at the closing angles,
    ``drops (F, T, S)`` how far below each the finger's surface reaches (up being the
    object's z), and ``palm (P, 3)`` the palm's face, gripper frame (a finger's points
    are lines of ``chain`` points each, knuckle to tip); ``R, p`` map the gripper frame
    into the object frame (z up, the table at height ``table``); ``offsets`` the
    approach positions behind the grasp (m, <= 0); ``travel (F, S)`` the most each point of each finger moves
    between two closing angles (voxels). Returns ``(code, where, value,
    contact_index (F,), contacts (F, 3), lowest)``: code 0 feasible, 1 the open fingers
    meet the object on approach (``where`` = offset index), 2 the palm does, 3 the
    open hand's surface comes nearer the table than ``margin`` (``value`` = lowest
    height, ``where`` = 0 fingers / 1 palm), 4 finger ``where`` never meets the
    object, 5 finger ``where``'s surface comes to ``value`` above the table before
    it meets the object. ``lowest`` is the fingers' lowest surface height up to
    their contacts; a finger's contact is the mean of its points in the object at
    the first angle that has any, nearest the tip along the chain (the pad presses
    there; a knuckle grazing an edge on the way does not).
    """
    F, T, S = paths.shape[0], paths.shape[1], paths.shape[2]
    contact_index = np.full(F, -1, np.int64)
    contacts = np.zeros((F, 3))
    lowest_open = 1e9
    lowest_palm = 1e9
    # 1. the open hand (at its starting angle) and the palm swept along the approach
    for o in range(n_offsets):
        d = offsets[o]
        for f in range(F):
            for s in range(S):
                x, y, z = _to_object(R, p, paths[f, start, s, 0], paths[f, start, s, 1],
                                     paths[f, start, s, 2], d)
                if _occupied(x, y, z, grid, lo, voxel):
                    return 1, o, 0.0, contact_index, contacts, 0.0
                if z - drops[f, start, s] - table < lowest_open:
                    lowest_open = z - drops[f, start, s] - table
        for s in range(palm.shape[0]):
            x, y, z = _to_object(R, p, palm[s, 0], palm[s, 1], palm[s, 2], d)
            if _occupied(x, y, z, grid, lo, voxel):
                return 2, o, 0.0, contact_index, contacts, 0.0
            if z - table < lowest_palm:
                lowest_palm = z - table
    if lowest_open < margin:
        return 3, 0, lowest_open, contact_index, contacts, 0.0
    if lowest_palm < margin:
        return 3, 1, lowest_palm, contact_index, contacts, 0.0
    # 2. every finger closes until it meets the object, clear of the table; while its
    # points are outside the grid, the angles they cannot reach it by are only
    # checked against the table
    lowest = 1e9
    for f in range(F):
        low = 1e9
        unchecked = start      # the first angle whose occupancy must be looked at
        for t in range(start, T):
            if t < unchecked:
                for s in range(S):
                    z = _to_object(R, p, paths[f, t, s, 0], paths[f, t, s, 1], paths[f, t, s, 2],
                                   0.0)[2]
                    if z - drops[f, t, s] - table < low:
                        low = z - drops[f, t, s] - table
                if low < margin:
                    return 5, f, low, contact_index, contacts, 0.0
                continue
            hits = 0
            deepest = -1
            cx = 0.0
            cy = 0.0
            cz = 0.0
            ahead = 1e9      # angles every point is sure to stay clear for
            for s in range(S):
                x, y, z = _to_object(R, p, paths[f, t, s, 0], paths[f, t, s, 1], paths[f, t, s, 2],
                                     0.0)
                if z - drops[f, t, s] - table < low:
                    low = z - drops[f, t, s] - table
                if _occupied(x, y, z, grid, lo, voxel):
                    along = s % chain
                    if along > deepest:
                        deepest = along
                        hits = 0
                        cx = 0.0
                        cy = 0.0
                        cz = 0.0
                    if along == deepest:
                        hits += 1
                        cx += x
                        cy += y
                        cz += z
                elif hits == 0:
                    free = _room(x, y, z, grid.shape, lo, voxel) / travel[f, s]
                    if free < ahead:
                        ahead = free
            if low < margin:
                return 5, f, low, contact_index, contacts, 0.0
            if hits:
                contact_index[f] = t - start
                contacts[f, 0] = cx / hits
                contacts[f, 1] = cy / hits
                contacts[f, 2] = cz / hits
                break
            # point s moves at most travel[f, s] voxels per angle: the next angles
            # up to ``ahead`` keep every point short of the nearest occupied voxel
            unchecked = t + 1 + max(int(np.floor(ahead - 1e-9)), 0)
        if contact_index[f] < 0:
            return 4, f, 0.0, contact_index, contacts, 0.0
        if low < lowest:
            lowest = low
    return 0, 0, 0.0, contact_index, contacts, lowest


@numba.njit(cache=True, nogil=True)
def column_tops(local, pad, voxel, table):
    """The occupancy grid's placement and height map for
    :class:`graspling.grasping.feasibility.ObjectModel`, in two passes over the points:
    the grid's corner ``lo (3,)`` (the points' minimum less ``pad``, its z no higher
    than ``table``), its ``shape (3,)`` (to the maximum plus ``pad``, whole voxels of
    edge ``voxel``) and ``top (X, Y)``, the highest voxel level holding a point in
    each column (-1: none)."""
    n = local.shape[0]
    lo, hi = column_bounds(local)
    shape = np.empty(3, np.int64)
    for axis in range(3):
        lo[axis] = lo[axis] - pad
        hi[axis] = hi[axis] + pad
    if table < lo[2]:
        lo[2] = table
    for axis in range(3):
        shape[axis] = max(int(np.ceil((hi[axis] - lo[axis]) / voxel)), 1)
    top = np.full((shape[0], shape[1]), -1, np.int64)
    for i in range(n):
        a = int(np.floor((local[i, 0] - lo[0]) / voxel))
        b = int(np.floor((local[i, 1] - lo[1]) / voxel))
        c = int(np.floor((local[i, 2] - lo[2]) / voxel))
        if c > top[a, b]:
            top[a, b] = c
    return lo, shape, top


@numba.njit(cache=True, nogil=True)
def bucket_points(points, cell):
    """The points sorted into cubic cells of edge ``cell`` (a counting sort, stable):
    the grid's corner ``lo (3,)`` and size ``dims (3,)``, ``starts`` (one more than the
    cells; the points of cell ``c`` are ``order[starts[c]:starts[c + 1]]``) and
    ``order``. Cell ``(i, j, k)`` is number ``(i * dims[1] + j) * dims[2] + k``."""
    n = points.shape[0]
    lo, hi = column_bounds(points)
    dims = np.empty(3, np.int64)
    for axis in range(3):
        dims[axis] = int(np.floor((hi[axis] - lo[axis]) / cell)) + 1
    keys = np.empty(n, np.int64)
    starts = np.zeros(dims[0] * dims[1] * dims[2] + 1, np.int64)
    for i in range(n):
        a = min(int((points[i, 0] - lo[0]) / cell), dims[0] - 1)
        b = min(int((points[i, 1] - lo[1]) / cell), dims[1] - 1)
        c = min(int((points[i, 2] - lo[2]) / cell), dims[2] - 1)
        keys[i] = (a * dims[1] + b) * dims[2] + c
        starts[keys[i] + 1] += 1
    for c in range(1, len(starts)):
        starts[c] += starts[c - 1]
    fill = starts[:-1].copy()
    order = np.empty(n, np.int64)
    for i in range(n):
        order[fill[keys[i]]] = i
        fill[keys[i]] += 1
    return lo, dims, starts, order


@numba.njit(cache=True, nogil=True)
def seen_neighbours(points, lo, dims, cell, starts, order, queries, k, radius):
    """For each query whose nearest point lies within ``radius``: its ``k`` nearest
    points, nearest first (exact: the cells are searched in growing shells until
    none outside can hold a nearer one). Returns ``seen (Q,)`` and
    ``neighbours (Q, k)`` (-1 for a query not seen), with the points bucketed by
    :func:`bucket_points`. Needs ``1 <= k <= len(points)`` (the caller's to ensure:
    with fewer points a seen query's row would end in -1 too)."""
    Q = queries.shape[0]
    seen = np.zeros(Q, np.bool_)
    neighbours = np.full((Q, k), -1, np.int64)
    best = np.empty(k)
    which = np.empty(k, np.int64)
    reach = max(dims[0], dims[1], dims[2])
    for q in range(Q):
        x, y, z = queries[q, 0], queries[q, 1], queries[q, 2]
        ci = int(np.floor((x - lo[0]) / cell))
        cj = int(np.floor((y - lo[1]) / cell))
        ck = int(np.floor((z - lo[2]) / cell))
        # shells of cells nearer than this hold none of the grid (a query outside it)
        gap = max(0, -ci, ci - dims[0] + 1, -cj, cj - dims[1] + 1, -ck, ck - dims[2] + 1)
        found = 0
        r = gap
        while True:
            for di in range(-r, r + 1):
                i = ci + di
                if i < 0 or i >= dims[0]:
                    continue
                for dj in range(-r, r + 1):
                    j = cj + dj
                    if j < 0 or j >= dims[1]:
                        continue
                    for dk in range(-r, r + 1):
                        if max(abs(di), abs(dj), abs(dk)) != r:
                            continue
                        m = ck + dk
                        if m < 0 or m >= dims[2]:
                            continue
                        c = (i * dims[1] + j) * dims[2] + m
                        for s in range(starts[c], starts[c + 1]):
                            p = order[s]
                            dx = points[p, 0] - x
                            dy = points[p, 1] - y
                            dz = points[p, 2] - z
                            d = dx * dx + dy * dy + dz * dz
                            if found < k:
                                slot = found
                                found += 1
                            elif d < best[k - 1]:
                                slot = k - 1
                            else:
                                continue
                            # insertion: after every point at the same distance
                            insert_nearest(best, which, slot, d, p)
            # a point in a cell outside the shells searched lies at least this far
            # from the query (more than r cells away along some axis)
            sure = r * cell
            if found == k and best[k - 1] <= sure * sure:
                seen[q] = np.sqrt(best[0]) <= radius
                break
            if (found == 0 or np.sqrt(best[0]) > radius) and sure > radius:
                break                                   # nothing within radius: unseen
            if r > gap + reach:                         # the whole grid searched
                seen[q] = found > 0 and np.sqrt(best[0]) <= radius
                break
            r += 1
        if seen[q]:
            for slot in range(found):
                neighbours[q, slot] = which[slot]
    return seen, neighbours
