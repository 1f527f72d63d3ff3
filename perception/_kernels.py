"""Compiled hot loops of the perception pipeline (numba, cached on disk).

Each kernel has a plain NumPy counterpart that the tests compare it to:

- :func:`range_mask` / :func:`voxel_keys` / :func:`voxel_reduce` - the filters and
  the voxel grid of :mod:`graspling.perception.preprocess` (reference: the NumPy code paths
  in ``perception.preprocess._*_numpy``), and :func:`voxel_counting`, the same grid
  by a counting sort (reference: :func:`voxel_reduce` after a stable argsort);
- :func:`column_bounds` - per-column min and max (reference: ``min``/``max`` along
  axis 0), for the boxes of :mod:`graspling.perception.boxes`;
- :func:`spin_images` - PCL's ``SpinImageEstimation::computeSiForPoint``
  (reference: :func:`graspling.perception.spin_images.spin_images_reference`);
- :func:`nearest_words` - the nearest visual word of each spin image (reference:
  ``perception.dictionary._nearest_words_numpy``).

The kernels trust their inputs (finite, contiguous float64); the public functions
that call them validate first.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_DBL_EPS = np.finfo(np.float64).eps
_FLT_EPS = float(np.finfo(np.float32).eps)


@njit(cache=True, nogil=True)
def range_mask(points, min_sq, max_sq):
    """True where the point is finite and ``min_sq <= |p|^2 <= max_sq``."""
    n = points.shape[0]
    out = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        x, y, z = points[i, 0], points[i, 1], points[i, 2]
        d = x * x + y * y + z * z
        # NaN fails every comparison; inf fails d <= max_sq for a finite max_sq
        if d >= min_sq and d <= max_sq:
            out[i] = True
    return out


@njit(cache=True, nogil=True)
def voxel_keys(points, voxel_size):
    """Linear index of each point's voxel on the grid of edge ``voxel_size`` anchored
    at the cloud's minimum corner, and the grid's dimensions."""
    n = points.shape[0]
    # floor(x / voxel_size) never decreases with x (a correctly rounded division and
    # floor are both monotonic), so the extreme cells are those of the extreme
    # coordinates: one pass of plain min/max, a single division per point below
    low, high = column_bounds(points)
    lo = np.empty(3, dtype=np.int64)
    hi = np.empty(3, dtype=np.int64)
    for j in range(3):
        lo[j] = np.int64(math.floor(low[j] / voxel_size))
        hi[j] = np.int64(math.floor(high[j] / voxel_size))
    dims = hi - lo + 1
    keys = np.empty(n, dtype=np.int64)
    for i in range(n):
        cx = np.int64(math.floor(points[i, 0] / voxel_size)) - lo[0]
        cy = np.int64(math.floor(points[i, 1] / voxel_size)) - lo[1]
        cz = np.int64(math.floor(points[i, 2] / voxel_size)) - lo[2]
        keys[i] = (cx * dims[1] + cy) * dims[2] + cz
    return keys, dims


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


@njit(cache=True, nogil=True)
def voxel_reduce(points, colors, keys, order):
    """Runs of equal keys in ``order``: their starts, each point's voxel, and the
    mean point (and mean colour, when ``colors`` has rows) of every voxel."""
    n = order.shape[0]
    voxel_of = np.empty(n, dtype=np.int64)
    starts = np.empty(n + 1, dtype=np.int64)
    v = -1
    prev = np.int64(0)
    for r in range(n):
        i = order[r]
        k = keys[i]
        if r == 0 or k != prev:
            v += 1
            starts[v] = r
            prev = k
        voxel_of[i] = v
    n_vox = v + 1
    starts[n_vox] = n
    has_colors = colors.shape[0] == n
    centroid = np.zeros((n_vox, 3))
    mean_color = np.zeros((n_vox if has_colors else 0, 3))
    for vox in range(n_vox):
        a, b = starts[vox], starts[vox + 1]
        for r in range(a, b):
            i = order[r]
            for j in range(3):
                centroid[vox, j] += points[i, j]
                if has_colors:
                    mean_color[vox, j] += colors[i, j]
        inv = 1.0 / (b - a)
        for j in range(3):
            centroid[vox, j] *= inv
            if has_colors:
                mean_color[vox, j] *= inv
    return starts[:n_vox + 1].copy(), voxel_of, centroid, mean_color


@njit(cache=True, nogil=True)
def voxel_counting(points, colors, keys, n_bins):
    """:func:`voxel_reduce` of ``argsort(keys, kind="stable")`` without the sort: a
    counting sort over the ``n_bins`` linear keys (the caller checks that this table
    is small). Returns the same ``(order, starts, voxel_of, centroid, mean_color)``;
    every voxel's points are summed in increasing index order, as there, so the
    centroids are equal to the last bit."""
    n = points.shape[0]
    # per bin: [0] its count, then its next free slot in ``order``; [1] its voxel.
    # Side by side, the two a point needs share a cache line.
    table = np.zeros((n_bins, 2), dtype=np.int32)
    for i in range(n):
        table[keys[i], 0] += 1
    starts = np.empty(n + 1, dtype=np.int64)
    v = 0
    pos = 0
    for b in range(n_bins):
        c = table[b, 0]
        if c > 0:
            starts[v] = pos
            table[b, 0] = pos
            table[b, 1] = v
            pos += c
            v += 1
    n_vox = v
    starts[n_vox] = n
    has_colors = colors.shape[0] == n
    order = np.empty(n, dtype=np.int64)
    voxel_of = np.empty(n, dtype=np.int64)
    centroid = np.zeros((n_vox, 3))
    mean_color = np.zeros((n_vox if has_colors else 0, 3))
    for i in range(n):
        b = keys[i]
        order[table[b, 0]] = i
        table[b, 0] += 1
        vox = table[b, 1]
        voxel_of[i] = vox
        for j in range(3):
            centroid[vox, j] += points[i, j]
            if has_colors:
                mean_color[vox, j] += colors[i, j]
    for vox in range(n_vox):
        inv = 1.0 / (starts[vox + 1] - starts[vox])
        for j in range(3):
            centroid[vox, j] *= inv
            if has_colors:
                mean_color[vox, j] *= inv
    return order, starts[:n_vox + 1].copy(), voxel_of, centroid, mean_color


@njit(cache=True, nogil=True, error_model="numpy")
def spin_images(keypoints, keypoint_normals, surface, surface_normals, image_width,
                search_radius, support_angle_cos):
    """Spin images of ``keypoints`` over ``surface``, exactly as PCL's
    ``SpinImageEstimation::computeSiForPoint`` (non-radial, non-angular images).

    For keypoint p with normal n (the rotation axis) and every surface point q with
    |q - p| < search_radius: beta = (q - p).n, alpha = |(q - p) x n|; q votes into the
    ``(image_width + 1) x (2 image_width + 1)`` grid of bin size
    ``search_radius / image_width / sqrt(2)`` by bilinear interpolation, skipped when
    the normals differ by more than the support angle (``support_angle_cos > 0``)
    or q lies outside the cylinder. Each image is divided by its sum (when it has
    more than one neighbour and a non-zero sum). Returns ``(M, rows * cols)``
    row-major images and the neighbour count of each keypoint.
    """
    m = keypoints.shape[0]
    n = surface.shape[0]
    # Only surface points with |x - p_x| < radius can be neighbours: copy the surface
    # sorted by x (one contiguous array per coordinate) and visit, for each keypoint,
    # the window of x within the radius. The votes are summed in that order.
    by_x = np.argsort(surface[:, 0])
    sx = surface[by_x, 0].copy()
    sy = surface[by_x, 1].copy()
    sz = surface[by_x, 2].copy()
    snx = surface_normals[by_x, 0].copy()
    sny = surface_normals[by_x, 1].copy()
    snz = surface_normals[by_x, 2].copy()
    rows = image_width + 1
    cols = 2 * image_width + 1
    out = np.zeros((m, rows * cols))
    counts = np.zeros(m, dtype=np.int64)
    bin_size = search_radius / image_width / math.sqrt(2.0)
    limit = bin_size * image_width
    r2 = search_radius * search_radius
    # Each keypoint in three passes over scratch arrays: (1) the neighbours in the
    # window and their offsets, compacted without a branch; (2) every neighbour's
    # bin and four bilinear weights, a loop without branches that the compiler
    # vectorises (square roots and divisions four or eight at a time); (3) the votes,
    # added in the same x order as a one-pass loop would. Every value is computed by
    # the same operations in the same order as in the one-pass loop, so the images
    # are the same to the last bit (the tests compare against a scalar twin).
    near = np.empty(n, dtype=np.int64)
    off_x = np.empty(n)
    off_y = np.empty(n)
    off_z = np.empty(n)
    off_sq = np.empty(n)
    base_of = np.empty(n, dtype=np.int64)
    w00 = np.empty(n)
    w10 = np.empty(n)
    w01 = np.empty(n)
    w11 = np.empty(n)
    for k in range(m):
        px, py, pz = keypoints[k, 0], keypoints[k, 1], keypoints[k, 2]
        nx, ny, nz = keypoint_normals[k, 0], keypoint_normals[k, 1], keypoint_normals[k, 2]
        lo = np.searchsorted(sx, px - search_radius)
        hi = np.searchsorted(sx, px + search_radius)
        # (1) neighbours: write every candidate, advance only past those inside
        cnt = 0
        for i in range(lo, hi):
            dx = sx[i] - px
            dy = sy[i] - py
            dz = sz[i] - pz
            d2 = dx * dx + dy * dy + dz * dz
            near[cnt] = i
            off_x[cnt] = dx
            off_y[cnt] = dy
            off_z[cnt] = dz
            off_sq[cnt] = d2
            cnt += d2 < r2
        counts[k] = cnt
        if support_angle_cos > 0.0:  # keep those whose normal is within the support angle
            kept = 0
            for j in range(cnt):
                i = near[j]
                cos_n = nx * snx[i] + ny * sny[i] + nz * snz[i]
                cos_n = max(-1.0, min(1.0, cos_n))
                off_x[kept] = off_x[j]
                off_y[kept] = off_y[j]
                off_z[kept] = off_z[j]
                off_sq[kept] = off_sq[j]
                kept += abs(cos_n) >= support_angle_cos  # counter-directed normals are allowed
            cnt = kept
        # (2) bins and weights; base -1 marks a point that does not vote
        for j in range(cnt):
            norm = math.sqrt(off_sq[j])
            cos_dir = (off_x[j] * nx + off_y[j] * ny + off_z[j] * nz) / norm
            cos_dir = max(-1.0, min(1.0, cos_dir))
            beta = norm * cos_dir
            alpha = norm * math.sqrt(1.0 - cos_dir * cos_dir)
            # the keypoint itself and the points outside the cylinder do not vote
            votes = abs(norm) >= 10 * _DBL_EPS and abs(beta) < limit and alpha < limit
            beta_bin = math.floor(beta / bin_size) + image_width
            alpha_bin = math.floor(alpha / bin_size)
            # on the outer border: into the last bin, as PCL
            alpha_edge = alpha_bin == image_width
            beta_edge = beta_bin == 2 * image_width
            alpha_bin = alpha_bin - 1 if alpha_edge else alpha_bin
            beta_bin = beta_bin - 1 if beta_edge else beta_bin
            alpha = bin_size * (alpha_bin + 1) - _DBL_EPS if alpha_edge else alpha
            beta = bin_size * (beta_bin - image_width + 1) - _DBL_EPS if beta_edge else beta
            a = alpha / bin_size - alpha_bin
            b = beta / bin_size - beta_bin + image_width
            base_of[j] = alpha_bin * cols + beta_bin if votes else -1
            w00[j] = (1 - a) * (1 - b)
            w10[j] = a * (1 - b)
            w01[j] = (1 - a) * b
            w11[j] = a * b
        # (3) the votes
        for j in range(cnt):
            base = base_of[j]
            if base < 0:
                continue
            out[k, base] += w00[j]
            out[k, base + cols] += w10[j]
            out[k, base + 1] += w01[j]
            out[k, base + cols + 1] += w11[j]
        s = 0.0
        for j in range(rows * cols):
            s += out[k, j]
        if counts[k] > 1 and s > 0.0:
            for j in range(rows * cols):
                out[k, j] /= s
    return out, counts


@njit(cache=True, nogil=True, fastmath=True)
def nearest_words(features, words):
    """Index of the nearest word (squared Euclidean distance, first on ties). fastmath
    lets the inner sum vectorise; it may reorder the additions, which can only matter
    for two words at the same distance to within rounding."""
    m, d = features.shape
    k = words.shape[0]
    out = np.empty(m, dtype=np.int64)
    for i in range(m):
        best = np.inf
        arg = 0
        for w in range(k):
            acc = 0.0
            for j in range(d):
                diff = features[i, j] - words[w, j]
                acc += diff * diff
            if acc < best:
                best = acc
                arg = w
        out[i] = arg
    return out
