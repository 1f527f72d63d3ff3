"""Compiled hot loops of the perception pipeline (numba, cached on disk).

Each kernel has a plain NumPy counterpart that the tests compare it to:

- :func:`range_mask` / :func:`voxel_keys` / :func:`voxel_reduce` - the filters and
  the voxel grid of :mod:`graspling.perception.preprocess` (reference: the NumPy code paths
  in ``perception.preprocess._*_numpy``), and :func:`voxel_counting`, the same grid
  by a counting sort (reference: :func:`voxel_reduce` after a stable argsort);
- :func:`column_bounds` - per-column min and max (reference: ``min``/``max`` along
  axis 0), for the boxes of :mod:`graspling.perception.boxes` (from
  :mod:`graspling._kernels`, which the grasp checks share);
- :func:`members_by_label` - each object's points in the input cloud (reference: a
  stable argsort of the points' labels);
- :func:`spin_images` - PCL's ``SpinImageEstimation::computeSiForPoint``
  (reference: :func:`graspling.perception.spin_images.spin_images_reference`);
- :func:`nearest_words` - the nearest visual word of each spin image (reference:
  ``perception.dictionary._nearest_words_numpy``);
- :func:`surface_normals` - Open3D's hybrid-search normals oriented to a viewpoint
  (reference: Open3D itself, to the last bit), with :func:`smallest_eigenvector`
  (reference: ``numpy.linalg.eigh``).

The kernels trust their inputs (finite, contiguous float64); the public functions
that call them validate first.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from graspling._kernels import column_bounds, insert_nearest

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
def plane_spread(points, b0, b1):
    """The points' mean (sequential sums, as NumPy's ``mean(axis=0)``) and the 2 x 2
    scatter matrix of their coordinates along the plane axes ``b0``, ``b1`` about
    their mean (two passes, no temporaries)."""
    n = points.shape[0]
    total = np.zeros(3)
    for i in range(n):
        for j in range(3):
            total[j] += points[i, j]
    mean = total / n
    mu = mean[0] * b0[0] + mean[1] * b0[1] + mean[2] * b0[2]
    mv = mean[0] * b1[0] + mean[1] * b1[1] + mean[2] * b1[2]
    scatter = np.zeros((2, 2))
    for i in range(n):
        u = points[i, 0] * b0[0] + points[i, 1] * b0[1] + points[i, 2] * b0[2] - mu
        v = points[i, 0] * b1[0] + points[i, 1] * b1[1] + points[i, 2] * b1[2] - mv
        scatter[0, 0] += u * u
        scatter[0, 1] += u * v
        scatter[1, 1] += v * v
    scatter[1, 0] = scatter[0, 1]
    return mean, scatter


@njit(cache=True, nogil=True)
def rotated_bounds(points, rotation):
    """Per-axis minimum and maximum of ``points @ rotation`` (one pass, no temporary)."""
    lo = np.full(3, np.inf)
    hi = np.full(3, -np.inf)
    for i in range(points.shape[0]):
        for j in range(3):
            v = points[i, 0] * rotation[0, j] + points[i, 1] * rotation[1, j] \
                + points[i, 2] * rotation[2, j]
            if v < lo[j]:
                lo[j] = v
            if v > hi[j]:
                hi[j] = v
    return lo, hi


@njit(cache=True, nogil=True)
def first_minimum(group, value, n_groups):
    """Per group the index of its smallest value, the first of equals: what a
    lexsort by (group, value, index) puts first in each group."""
    best = np.full(n_groups, np.inf)
    index = np.full(n_groups, -1, dtype=np.int64)
    for i in range(group.shape[0]):
        g = group[i]
        if value[i] < best[g] or index[g] < 0:
            best[g] = value[i]
            index[g] = i
    return index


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
def voxel_counting(points, colors, keys, n_bins, table):
    """:func:`voxel_reduce` of ``argsort(keys, kind="stable")`` without the sort: a
    counting sort over the ``n_bins`` linear keys (the caller checks that this table
    is small). Returns the same ``(order, starts, voxel_of, centroid, mean_color)``;
    every voxel's points are summed in increasing index order, as there, so the
    centroids are equal to the last bit. ``table`` is a zeroed int32 array of at least
    ``(n_bins, 2)``, left zeroed again (so that the caller can keep it for the next
    cloud instead of having fresh memory mapped and zeroed for each)."""
    n = points.shape[0]
    # per bin: [0] its count, then its next free slot in ``order``; [1] its voxel.
    # Side by side, the two a point needs share a cache line.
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
    for i in range(n):
        table[keys[i], 0] = 0
        table[keys[i], 1] = 0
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


# -- surface normals ------------------------------------------------------------------
# Open3D's estimate_normals with a hybrid search (KDTreeSearchParamHybrid) followed by
# orient_normals_towards_camera_location, computed the same way so that the normals
# are the same to the last bit (the tests compare them with Open3D's): the max_nn
# nearest points within the radius, the point itself included, summed in increasing
# distance; the covariance from the raw moments (E[xy] - E[x]E[y]); its smallest
# eigenvector by the closed form of Eberly, "A Robust Eigensolver for 3 x 3 Symmetric
# Matrices" (Open3D's FastEigen3x3, on the matrix scaled by its largest entry);
# (0, 0, 1) for a point with fewer than three neighbours or a zero matrix; flipped to
# face the viewpoint. Open3D's call holds the GIL and runs on one thread; this one
# releases it, so blocks of points run in parallel.
_TWO_THIRDS_PI = 2.09439510239319549


@njit(cache=True, nogil=True)
def _eigenvector_from_rows(a00, a01, a02, a11, a12, a22, value):
    """Unit eigenvector of the symmetric matrix ``a`` for the simple eigenvalue
    ``value``: the longest cross product of two rows of ``a - value I``."""
    r0x, r0y, r0z = a00 - value, a01, a02
    r1x, r1y, r1z = a01, a11 - value, a12
    r2x, r2y, r2z = a02, a12, a22 - value
    c01x, c01y, c01z = r0y * r1z - r0z * r1y, r0z * r1x - r0x * r1z, r0x * r1y - r0y * r1x
    c02x, c02y, c02z = r0y * r2z - r0z * r2y, r0z * r2x - r0x * r2z, r0x * r2y - r0y * r2x
    c12x, c12y, c12z = r1y * r2z - r1z * r2y, r1z * r2x - r1x * r2z, r1x * r2y - r1y * r2x
    d0 = c01x * c01x + c01y * c01y + c01z * c01z
    d1 = c02x * c02x + c02y * c02y + c02z * c02z
    d2 = c12x * c12x + c12y * c12y + c12z * c12z
    longest = 0
    top = d0
    if d1 > top:
        top = d1
        longest = 1
    if d2 > top:
        longest = 2
    if longest == 0:
        s = math.sqrt(d0)
        return c01x / s, c01y / s, c01z / s
    if longest == 1:
        s = math.sqrt(d1)
        return c02x / s, c02y / s, c02z / s
    s = math.sqrt(d2)
    return c12x / s, c12y / s, c12z / s


@njit(cache=True, nogil=True)
def _eigenvector_in_plane(a00, a01, a02, a11, a12, a22, ex, ey, ez, value):
    """Unit eigenvector for ``value`` orthogonal to the known unit eigenvector ``e``:
    the 2 x 2 problem in the plane spanned by ``u`` and ``v = e x u``."""
    if abs(ex) > abs(ey):
        inv = 1 / math.sqrt(ex * ex + ez * ez)
        ux, uy, uz = -ez * inv, 0.0, ex * inv
    else:
        inv = 1 / math.sqrt(ey * ey + ez * ez)
        ux, uy, uz = 0.0, ez * inv, -ey * inv
    vx, vy, vz = ey * uz - ez * uy, ez * ux - ex * uz, ex * uy - ey * ux
    aux = a00 * ux + a01 * uy + a02 * uz
    auy = a01 * ux + a11 * uy + a12 * uz
    auz = a02 * ux + a12 * uy + a22 * uz
    avx = a00 * vx + a01 * vy + a02 * vz
    avy = a01 * vx + a11 * vy + a12 * vz
    avz = a02 * vx + a12 * vy + a22 * vz
    m00 = ux * aux + uy * auy + uz * auz - value
    m01 = ux * avx + uy * avy + uz * avz
    m11 = vx * avx + vy * avy + vz * avz - value
    if abs(m00) >= abs(m11):
        if max(abs(m00), abs(m01)) <= 0:
            return ux, uy, uz
        d, o = _unit_row(m00, m01)
        return o * ux - d * vx, o * uy - d * vy, o * uz - d * vz
    if max(abs(m11), abs(m01)) <= 0:
        return ux, uy, uz
    d, o = _unit_row(m11, m01)
    return d * ux - o * vx, d * uy - o * vy, d * uz - o * vz


@njit(cache=True, nogil=True, inline="always")
def _unit_row(d, o):
    """The row ``(d, o)`` of the 2 x 2 problem scaled to unit length, dividing by the
    larger of the two first (as Eberly's solver does, for the same rounding)."""
    if abs(d) >= abs(o):
        o /= d
        d = 1 / math.sqrt(1 + o * o)
        o *= d
    else:
        d /= o
        o = 1 / math.sqrt(1 + d * d)
        d *= o
    return d, o


@njit(cache=True, nogil=True)
def smallest_eigenvector(c00, c01, c02, c11, c12, c22):
    """Unit eigenvector of the smallest eigenvalue of the symmetric matrix with upper
    triangle ``c`` (zero for the zero matrix; for a diagonal one the axis of a strictly
    smallest entry, else z, as Open3D). Reference: ``numpy.linalg.eigh``."""
    top = max(c00, c01, c02, c11, c12, c22)  # the lower triangle repeats the upper
    if top == 0:
        return 0.0, 0.0, 0.0
    a00, a01, a02 = c00 / top, c01 / top, c02 / top
    a11, a12, a22 = c11 / top, c12 / top, c22 / top
    off = a01 * a01 + a02 * a02 + a12 * a12
    if not off > 0:
        if c00 < c11 and c00 < c22:
            return 1.0, 0.0, 0.0
        if c11 < c00 and c11 < c22:
            return 0.0, 1.0, 0.0
        return 0.0, 0.0, 1.0
    # the eigenvalues q + p * beta_k from the angle of the scaled deviatoric matrix
    q = (a00 + a11 + a22) / 3
    b00, b11, b22 = a00 - q, a11 - q, a22 - q
    p = math.sqrt((b00 * b00 + b11 * b11 + b22 * b22 + off * 2) / 6)
    d00 = b11 * b22 - a12 * a12
    d01 = a01 * b22 - a12 * a02
    d02 = a01 * a12 - b11 * a02
    half_det = (b00 * d00 - a01 * d01 + a02 * d02) / (p * p * p) * 0.5
    half_det = min(max(half_det, -1.0), 1.0)
    angle = math.acos(half_det) / 3.0
    beta2 = math.cos(angle) * 2
    beta0 = math.cos(angle + _TWO_THIRDS_PI) * 2
    beta1 = -(beta0 + beta2)
    e0, e1, e2 = q + p * beta0, q + p * beta1, q + p * beta2
    # start from the eigenvalue farthest from the other two (the better conditioned)
    if half_det >= 0:
        x2, y2, z2 = _eigenvector_from_rows(a00, a01, a02, a11, a12, a22, e2)
        if e2 < e0 and e2 < e1:
            return x2, y2, z2
        x1, y1, z1 = _eigenvector_in_plane(a00, a01, a02, a11, a12, a22, x2, y2, z2, e1)
        if e1 < e0 and e1 < e2:
            return x1, y1, z1
        return y1 * z2 - z1 * y2, z1 * x2 - x1 * z2, x1 * y2 - y1 * x2
    x0, y0, z0 = _eigenvector_from_rows(a00, a01, a02, a11, a12, a22, e0)
    if e0 < e1 and e0 < e2:
        return x0, y0, z0
    x1, y1, z1 = _eigenvector_in_plane(a00, a01, a02, a11, a12, a22, x0, y0, z0, e1)
    if e1 < e0 and e1 < e2:
        return x1, y1, z1
    return y0 * z1 - z0 * y1, z0 * x1 - x0 * z1, x0 * y1 - y0 * x1


@njit(cache=True, nogil=True)
def _oriented_normal(px, py, pz, neighbours, count, qx, qy, qz, viewpoint):
    """The normal at ``q`` from its ``count`` neighbours ``neighbours[:count]`` (indices
    into the coordinate arrays, summed in that order), facing ``viewpoint``."""
    nx, ny, nz = 0.0, 0.0, 1.0
    if count >= 3:
        s0 = s1 = s2 = s00 = s01 = s02 = s11 = s12 = s22 = 0.0
        for t in range(count):
            r = neighbours[t]
            x, y, z = px[r], py[r], pz[r]
            s0 += x
            s1 += y
            s2 += z
            s00 += x * x
            s01 += x * y
            s02 += x * z
            s11 += y * y
            s12 += y * z
            s22 += z * z
        f = float(count)
        s0, s1, s2 = s0 / f, s1 / f, s2 / f
        s00, s01, s02, s11, s12, s22 = s00 / f, s01 / f, s02 / f, s11 / f, s12 / f, s22 / f
        ex, ey, ez = smallest_eigenvector(s00 - s0 * s0, s01 - s0 * s1, s02 - s0 * s2,
                                          s11 - s1 * s1, s12 - s1 * s2, s22 - s2 * s2)
        if math.sqrt(ex * ex + ey * ey + ez * ez) != 0.0:
            nx, ny, nz = ex, ey, ez
    vx, vy, vz = viewpoint[0] - qx, viewpoint[1] - qy, viewpoint[2] - qz
    if nx * vx + ny * vy + nz * vz < 0.0:
        nx, ny, nz = -nx, -ny, -nz
    return nx, ny, nz


@njit(cache=True, nogil=True)
def normals_from_neighbours(points, queries, neighbours, starts, viewpoint):
    """The normal of each ``points[queries[k]]`` from the neighbours
    ``neighbours[starts[k]:starts[k + 1]]``, in that order (those of a KD-tree)."""
    px = points[:, 0].copy()
    py = points[:, 1].copy()
    pz = points[:, 2].copy()
    out = np.empty((queries.shape[0], 3))
    for k in range(queries.shape[0]):
        q = queries[k]
        own = neighbours[starts[k]:starts[k + 1]]
        nx, ny, nz = _oriented_normal(px, py, pz, own, own.shape[0], px[q], py[q], pz[q],
                                      viewpoint)
        out[k, 0] = nx
        out[k, 1] = ny
        out[k, 2] = nz
    return out


@njit(cache=True, nogil=True)
def surface_normals(points, radius, max_nn, viewpoint, queries):
    """Normals of ``points[queries]`` from their neighbourhoods in all of ``points``
    (see the comment above), oriented towards ``viewpoint``, and a flag per
    point whose neighbourhood has two points at the same distance where the order
    matters (a tie for the last place, or among the points summed): there the choice
    or the order of Open3D's KD-tree walk decides, and the caller asks Open3D's tree
    for those points' neighbours (:func:`normals_from_neighbours`)."""
    n = points.shape[0]
    m = queries.shape[0]
    out = np.empty((m, 3))
    tied = np.zeros(m, dtype=np.bool_)
    if n == 0 or m == 0:
        return out, tied
    # cells of half the radius, points sorted by cell (a counting sort): a query's
    # neighbours lie in the 5 x 5 x 5 cells around its own, each column of 5 one run
    lo, hi = column_bounds(points)
    cell = radius / 2
    dims = np.empty(3, dtype=np.int64)
    for j in range(3):
        dims[j] = np.int64(math.floor((hi[j] - lo[j]) / cell)) + 5
    while dims[0] * dims[1] * dims[2] > 8 * n + 65536:  # a large extent: coarser cells
        cell *= 2
        for j in range(3):
            dims[j] = np.int64(math.floor((hi[j] - lo[j]) / cell)) + 5
    reach = np.int64(math.ceil(radius / cell))
    cell_of = np.empty(n, dtype=np.int64)
    for i in range(n):
        c0 = np.int64(math.floor((points[i, 0] - lo[0]) / cell)) + 2
        c1 = np.int64(math.floor((points[i, 1] - lo[1]) / cell)) + 2
        c2 = np.int64(math.floor((points[i, 2] - lo[2]) / cell)) + 2
        cell_of[i] = (c0 * dims[1] + c1) * dims[2] + c2
    n_cells = dims[0] * dims[1] * dims[2]
    starts = np.zeros(n_cells + 1, dtype=np.int64)
    for i in range(n):
        starts[cell_of[i] + 1] += 1
    for c in range(n_cells):
        starts[c + 1] += starts[c]
    fill = starts[:-1].copy()
    px = np.empty(n)
    py = np.empty(n)
    pz = np.empty(n)
    for i in range(n):
        slot = fill[cell_of[i]]
        fill[cell_of[i]] += 1
        px[slot] = points[i, 0]
        py[slot] = points[i, 1]
        pz[slot] = points[i, 2]
    r2 = radius * radius
    best_d = np.empty(max_nn)
    best_i = np.empty(max_nn, dtype=np.int64)
    for k in range(m):
        i = queries[k]
        qx, qy, qz = points[i, 0], points[i, 1], points[i, 2]
        home = cell_of[i]
        # the max_nn nearest within the radius, kept sorted by distance (the squared
        # distance summed x, y, z, as nanoflann does: the same ranking)
        found = 0
        nearest_left_out = np.inf  # of the points within the radius not kept
        for ox in range(-reach, reach + 1):
            for oy in range(-reach, reach + 1):
                column = home + (ox * dims[1] + oy) * dims[2]
                for r in range(starts[column - reach], starts[column + reach + 1]):
                    dx = qx - px[r]
                    dy = qy - py[r]
                    dz = qz - pz[r]
                    d2 = dx * dx + dy * dy + dz * dz
                    if d2 >= r2:
                        continue
                    if found == max_nn:
                        if not d2 < best_d[max_nn - 1]:
                            nearest_left_out = min(nearest_left_out, d2)
                            continue
                        nearest_left_out = min(nearest_left_out, best_d[max_nn - 1])
                        found -= 1
                    insert_nearest(best_d, best_i, found, d2, r)
                    found += 1
        # every point left out is at least as far as the last one kept: a tie for the
        # last place is one left out at exactly its distance
        tied[k] = found == max_nn and nearest_left_out == best_d[max_nn - 1]
        for t in range(1, found):
            if best_d[t] == best_d[t - 1]:
                tied[k] = True
        nx, ny, nz = _oriented_normal(px, py, pz, best_i, found, qx, qy, qz, viewpoint)
        out[k, 0] = nx
        out[k, 1] = ny
        out[k, 2] = nz
    return out, tied


@njit(cache=True, nogil=True)
def members_by_label(point_voxel, voxel_label, n_labels):
    """The points of each label's voxels: ``order`` lists them label by label, each
    label's in increasing point index, and ``order[bounds[k]:bounds[k + 1]]`` are
    label ``k``'s (``voxel_label`` -1: no label). Reference: the stable argsort of
    ``voxel_label[point_voxel]`` over the labelled points."""
    n = point_voxel.shape[0]
    bounds = np.zeros(n_labels + 1, dtype=np.int64)
    for i in range(n):
        label = voxel_label[point_voxel[i]]
        if label >= 0:
            bounds[label + 1] += 1
    for k in range(n_labels):
        bounds[k + 1] += bounds[k]
    fill = bounds[:-1].copy()
    order = np.empty(bounds[n_labels], dtype=np.int64)
    for i in range(n):
        label = voxel_label[point_voxel[i]]
        if label >= 0:
            order[fill[label]] = i
            fill[label] += 1
    return order, bounds


@njit(cache=True, nogil=True)
def connected_components(n, edges):
    """Component label of each of ``n`` nodes of the undirected graph ``edges`` (E, 2),
    numbered in the order of each component's smallest node, as SciPy's
    ``csgraph.connected_components`` numbers them (its reference), by union-find."""
    parent = np.arange(n)
    for e in range(edges.shape[0]):
        a, b = edges[e, 0], edges[e, 1]
        while parent[a] != a:  # path halving
            parent[a] = parent[parent[a]]
            a = parent[a]
        while parent[b] != b:
            parent[b] = parent[parent[b]]
            b = parent[b]
        if a != b:
            if a < b:
                parent[b] = a
            else:
                parent[a] = b
    labels = np.empty(n, dtype=np.int64)
    root_label = np.full(n, -1, dtype=np.int64)
    count = 0
    for v in range(n):
        r = v
        while parent[r] != r:
            r = parent[r]
        if root_label[r] < 0:
            root_label[r] = count
            count += 1
        labels[v] = root_label[r]
    return labels
