"""Object representation (Sect. 5 of the Naive Bayes paper): keypoints on a voxel
grid, surface normals, and a spin image of the object's surface around every
keypoint, laid out and voted exactly as PCL's ``SpinImageEstimation``.

A spin image of keypoint ``p`` with normal ``n`` is a 2D histogram over the
surface points ``q`` within the support: ``alpha = |(q - p) x n|`` (distance from
the normal line, ``IW + 1`` rows) and ``beta = (q - p) . n`` (signed height along
it, ``2 IW + 1`` columns), bins of ``SL / IW / sqrt(2)``, each point spread over
four bins by bilinear interpolation, the image divided by its sum. PCL takes the
"support length" as the radius of the neighbour search (``setRadiusSearch``), and
so do we; the defaults are the paper's best (Table 1): VS = 0.01 m, IW = 4,
SL = 0.05 m.
"""

from __future__ import annotations

import dataclasses
import math
import os
import threading
from concurrent.futures import ThreadPoolExecutor
from typing import NamedTuple

import numpy as np

from graspling.config import StageConfig, require_non_negative, require_positive
from graspling.errors import InvalidConfig, InvalidInput
from . import _kernels
from .preprocess import voxel_grid, voxel_groups
from .threads import thread_limit
from .types import PointCloud


@dataclasses.dataclass(frozen=True)
class DescriptorConfig(StageConfig):
    """Keypoints, normals and spin images.

    ``voxel_size`` (VS): keypoint grid. ``image_width`` (IW) and ``support_length``
    (SL): the spin image. ``support_angle_cos``: surface points whose normal makes a
    larger angle with the keypoint's are skipped (PCL's default 0 keeps all).
    ``normal_radius``/``normal_max_nn``: Open3D's hybrid neighbourhood for normals,
    which are oriented towards ``viewpoint`` (the sensor). ``surface_voxel_size``:
    the object's cloud is first thinned to this grid for normals and spin images
    (``0`` keeps every point), the paper's "downsampling filter ... to balance
    computational efficiency and robustness".
    """

    voxel_size: float = 0.01
    image_width: int = 4
    support_length: float = 0.05
    support_angle_cos: float = 0.0
    normal_radius: float = 0.02
    normal_max_nn: int = 30
    surface_voxel_size: float = 0.005
    viewpoint: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def validate(self) -> None:
        require_positive("DescriptorConfig", voxel_size=self.voxel_size,
                         support_length=self.support_length, normal_radius=self.normal_radius)
        require_non_negative("DescriptorConfig", surface_voxel_size=self.surface_voxel_size)
        if not isinstance(self.image_width, int) or self.image_width < 1:
            raise InvalidConfig(f"DescriptorConfig.image_width must be a positive int, "
                                f"got {self.image_width!r}")
        if not isinstance(self.normal_max_nn, int) or self.normal_max_nn < 3:
            raise InvalidConfig(f"DescriptorConfig.normal_max_nn must be an int >= 3, "
                                f"got {self.normal_max_nn!r}")
        if not 0.0 <= self.support_angle_cos <= 1.0:
            raise InvalidConfig(f"DescriptorConfig.support_angle_cos must lie in [0, 1], "
                                f"got {self.support_angle_cos!r}")
        if len(tuple(self.viewpoint)) != 3:
            raise InvalidConfig("DescriptorConfig.viewpoint must have 3 coordinates")

    @property
    def n_bins(self) -> int:
        """Length of one spin image: ``(IW + 1) * (2 IW + 1)``."""
        return (self.image_width + 1) * (2 * self.image_width + 1)


class SpinImages(NamedTuple):
    """Keypoint positions ``(M, 3)`` and their spin images ``(M, (IW+1)(2IW+1))``."""

    keypoints: np.ndarray
    spin_images: np.ndarray


def voxel_keypoints(points: np.ndarray, voxel_size: float = 0.01) -> np.ndarray:
    """Indices of the keypoints: in every occupied voxel, the real point nearest the
    voxel's centroid (PCL's ``VoxelGrid`` output snapped back to the cloud, as in
    the paper). Sorted by voxel.

    Examples
    --------
    >>> import numpy as np
    >>> pts = np.array([[0.001, 0, 0], [0.004, 0, 0], [0.009, 0, 0], [0.025, 0, 0]])
    >>> voxel_keypoints(pts, 0.01).tolist()
    [1, 3]
    """
    points = np.asarray(points, dtype=np.float64)
    if len(points) == 0:
        return np.zeros(0, dtype=np.int64)
    _, starts, voxel_of = voxel_groups(points, voxel_size)
    counts = np.diff(starts).astype(np.float64)
    centroid = np.stack([np.bincount(voxel_of, points[:, i], len(counts)) for i in range(3)],
                        axis=1) / counts[:, None]
    offset = points - centroid[voxel_of]
    dist = np.einsum("ij,ij->i", offset, offset)
    # per voxel the nearest point, the first of equals
    return _kernels.first_minimum(voxel_of, dist, len(counts))


# The spin-image and normal kernels release the GIL, and every keypoint's image (every
# point's normal) depends on that keypoint alone, so large sets are cut into one block
# per core and the blocks run on a small thread pool: the same results, bit for bit,
# in less wall time.
# Plain threads rather than numba's parallel loops: those busy-wait for their team
# and slow to a crawl when other processes hold the cores.
_MIN_KEYPOINTS_PER_BLOCK = 96
_MIN_POINTS_PER_NORMAL_BLOCK = 512
_POOL: ThreadPoolExecutor | None = None
_POOL_LOCK = threading.Lock()


def _pool() -> ThreadPoolExecutor:
    global _POOL
    with _POOL_LOCK:
        if _POOL is None:
            _POOL = ThreadPoolExecutor(max_workers=max(1, os.cpu_count() or 1),
                                       thread_name_prefix="spin-images")
        return _POOL


def _run_blocks(run, blocks: int) -> list:
    """``[run(0), ..., run(blocks - 1)]``, computed by the calling thread and
    ``blocks - 1`` pool threads, each taking the next block not yet taken. On a busy
    machine a pool thread may start late or not at all: the caller then does its
    blocks too (a helper that has not started is cancelled), so the wall time is
    never much worse than one thread's."""
    if blocks <= 1:
        return [run(0)]
    results = [None] * blocks
    taken = [0]
    lock = threading.Lock()

    def work() -> None:
        while True:
            with lock:
                k = taken[0]
                taken[0] += 1
            if k >= blocks:
                return
            results[k] = run(k)

    helpers = [_pool().submit(work) for _ in range(blocks - 1)]
    work()
    for helper in helpers:
        if not helper.cancel():
            helper.result()
    return results


def _normals_of_tied_points(points: np.ndarray, queries: np.ndarray, radius: float, max_nn: int,
                            viewpoint: np.ndarray) -> np.ndarray:
    """Normals of the points ``queries`` whose neighbours tie in distance: the
    neighbours and their order from Open3D's KD-tree, as its ``estimate_normals``."""
    import open3d as o3d

    tree = o3d.geometry.KDTreeFlann(o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points)))
    found = [np.asarray(tree.search_hybrid_vector_3d(points[q], radius, max_nn)[1], dtype=np.int64)
             for q in queries]
    starts = np.concatenate([[0], np.cumsum([len(f) for f in found])]).astype(np.int64)
    return _kernels.normals_from_neighbours(points, np.asarray(queries, dtype=np.int64),
                                            np.concatenate(found), starts, viewpoint)


def hybrid_normals(points: np.ndarray, radius: float, max_nn: int, viewpoint,
                   at: np.ndarray | None = None) -> np.ndarray:
    """Normals by PCA of the ``max_nn`` nearest points within ``radius``, turned towards
    ``viewpoint``: Open3D's ``estimate_normals`` with ``KDTreeSearchParamHybrid`` and
    ``orient_normals_towards_camera_location``, to the last bit, computed by
    :func:`graspling.perception._kernels.surface_normals` on thread blocks (Open3D's
    call runs on one thread), with the neighbours from Open3D's KD-tree where they tie
    in distance. Points are finite ``(N, 3)``; a point with fewer than three
    neighbours gets ``(0, 0, 1)`` (turned), as in Open3D. With ``at`` (indices), only
    the normals of those points (each from its neighbours among all the points)."""
    points = np.ascontiguousarray(points, dtype=np.float64)
    viewpoint = np.asarray(viewpoint, dtype=np.float64)
    queries = (np.arange(len(points), dtype=np.int64) if at is None
               else np.ascontiguousarray(at, dtype=np.int64))
    if len(queries) == 0:
        return np.zeros((0, 3))
    args = (points, float(radius), int(max_nn), viewpoint)
    blocks = max(1, min(thread_limit(), len(queries) // _MIN_POINTS_PER_NORMAL_BLOCK))
    cuts = np.linspace(0, len(queries), blocks + 1).astype(np.int64)
    parts = _run_blocks(lambda k: _kernels.surface_normals(*args, queries[cuts[k]:cuts[k + 1]]),
                        blocks)
    normals = np.concatenate([p[0] for p in parts])
    tied = np.concatenate([p[1] for p in parts])
    if tied.any():
        # equidistant neighbours (duplicates, or the pixel grid of a dense cloud): which
        # of them count, and in which order, is what Open3D's KD-tree walk gives
        normals[tied] = _normals_of_tied_points(points, queries[tied], radius, max_nn, viewpoint)
    return normals


def estimate_normals(points: np.ndarray, config: DescriptorConfig | None = None,
                     at: np.ndarray | None = None) -> np.ndarray:
    """Unit normals of an object's points (:func:`hybrid_normals` with the config's
    ``normal_radius``, ``normal_max_nn`` and ``viewpoint``), or of the points ``at``
    only. A point without enough neighbours gets the unit vector towards the viewpoint."""
    config = config or DescriptorConfig()
    points = np.ascontiguousarray(points, dtype=np.float64)
    where = np.arange(len(points)) if at is None else np.asarray(at, dtype=np.int64)
    if len(points) == 0 or len(where) == 0:
        return np.zeros((0, 3))
    viewpoint = np.asarray(config.viewpoint, dtype=np.float64)
    normals = hybrid_normals(points, config.normal_radius, config.normal_max_nn, viewpoint, at)
    length = np.linalg.norm(normals, axis=1)
    bad = ~np.isfinite(length) | (length < 0.5)
    if bad.any():
        towards = viewpoint - points[where[bad]]
        towards_len = np.linalg.norm(towards, axis=1, keepdims=True)
        towards = np.where(towards_len > 0, towards / np.maximum(towards_len, 1e-300),
                           np.array([0.0, 0.0, 1.0]))
        normals[bad] = towards
    return normals


def _check_spin_inputs(keypoints, keypoint_normals, surface, surface_normals):
    arrays = []
    for name, value in (("keypoints", keypoints), ("keypoint_normals", keypoint_normals),
                        ("surface", surface), ("surface_normals", surface_normals)):
        array = np.ascontiguousarray(value, dtype=np.float64)
        if array.ndim != 2 or array.shape[1] != 3:
            raise InvalidInput(f"{name} must have shape (N, 3), got {array.shape}")
        if not np.all(np.isfinite(array)):
            raise InvalidInput(f"{name} must be finite")
        arrays.append(array)
    if len(arrays[0]) != len(arrays[1]) or len(arrays[2]) != len(arrays[3]):
        raise InvalidInput("points and normals must have the same length")
    return arrays


def spin_images_reference(keypoints, keypoint_normals, surface, surface_normals,
                          image_width: int = 4, support_length: float = 0.05,
                          support_angle_cos: float = 0.0) -> np.ndarray:
    """Plain NumPy spin images, line by line PCL's ``computeSiForPoint`` (the
    reference the numba kernel :func:`graspling.perception._kernels.spin_images` is tested
    against)."""
    keypoints, keypoint_normals, surface, surface_normals = _check_spin_inputs(
        keypoints, keypoint_normals, surface, surface_normals)
    iw = int(image_width)
    rows, cols = iw + 1, 2 * iw + 1
    bin_size = support_length / iw / math.sqrt(2.0)
    eps = np.finfo(np.float64).eps
    out = np.zeros((len(keypoints), rows * cols))
    for k, (origin, axis) in enumerate(zip(keypoints, keypoint_normals)):
        direction = surface - origin
        sq = np.einsum("ij,ij->i", direction, direction)
        neighbours = np.flatnonzero(sq < support_length ** 2)
        image = np.zeros((rows, cols))
        for i in neighbours:
            if support_angle_cos > 0.0:
                cos_n = float(np.clip(axis @ surface_normals[i], -1.0, 1.0))
                if abs(cos_n) < support_angle_cos:
                    continue
            norm = math.sqrt(sq[i])
            if norm < 10 * eps:
                continue
            cos_dir = float(np.clip(direction[i] @ axis / norm, -1.0, 1.0))
            beta = norm * cos_dir
            alpha = norm * math.sqrt(1.0 - cos_dir * cos_dir)
            if abs(beta) >= bin_size * iw or alpha >= bin_size * iw:
                continue
            beta_bin = math.floor(beta / bin_size) + iw
            alpha_bin = math.floor(alpha / bin_size)
            if alpha_bin == iw:
                alpha_bin -= 1
                alpha = bin_size * (alpha_bin + 1) - eps
            if beta_bin == 2 * iw:
                beta_bin -= 1
                beta = bin_size * (beta_bin - iw + 1) - eps
            a = alpha / bin_size - alpha_bin
            b = beta / bin_size - beta_bin + iw
            image[alpha_bin, beta_bin] += (1 - a) * (1 - b)
            image[alpha_bin + 1, beta_bin] += a * (1 - b)
            image[alpha_bin, beta_bin + 1] += (1 - a) * b
            image[alpha_bin + 1, beta_bin + 1] += a * b
        if len(neighbours) > 1 and image.sum() > 0:
            image /= image.sum()
        out[k] = image.reshape(-1)
    return out


def _spin_image_blocks(keypoints, keypoint_normals, surface, surface_normals, image_width,
                       support_length, support_angle_cos, blocks: int | None = None):
    """:func:`graspling.perception._kernels.spin_images` over ``blocks`` slices of the keypoints
    in parallel (default: one per thread that :func:`graspling.perception.thread_limit`
    allows, each of at least ``_MIN_KEYPOINTS_PER_BLOCK`` keypoints; see
    :func:`_run_blocks`), concatenated in order. Inputs are contiguous float64 arrays."""
    m = len(keypoints)
    if blocks is None:
        blocks = min(thread_limit(), m // _MIN_KEYPOINTS_PER_BLOCK)
    args = (int(image_width), float(support_length), float(support_angle_cos))
    if blocks <= 1:
        return _kernels.spin_images(keypoints, keypoint_normals, surface, surface_normals, *args)
    cuts = np.linspace(0, m, blocks + 1).astype(np.int64)
    parts = _run_blocks(lambda k: _kernels.spin_images(
        keypoints[cuts[k]:cuts[k + 1]], keypoint_normals[cuts[k]:cuts[k + 1]], surface,
        surface_normals, *args), blocks)
    return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])


def spin_images(keypoints, keypoint_normals, surface, surface_normals,
                image_width: int = 4, support_length: float = 0.05,
                support_angle_cos: float = 0.0) -> np.ndarray:
    """Spin images of ``keypoints`` over ``surface`` (numba kernel; see
    :func:`spin_images_reference` for the definition). Returns ``(M, (IW+1)(2IW+1))``."""
    keypoints, keypoint_normals, surface, surface_normals = _check_spin_inputs(
        keypoints, keypoint_normals, surface, surface_normals)
    images, _ = _spin_image_blocks(keypoints, keypoint_normals, surface, surface_normals,
                                   image_width, support_length, support_angle_cos)
    return images


def object_surface(cloud: PointCloud, config: DescriptorConfig) -> PointCloud:
    """The object's cloud thinned to ``config.surface_voxel_size`` (finite points only)."""
    if not np.isfinite(cloud.points).all():
        cloud = cloud.select(np.flatnonzero(np.isfinite(cloud.points).all(axis=1)))
    if config.surface_voxel_size > 0 and len(cloud):
        cloud = voxel_grid(cloud, config.surface_voxel_size).cloud
    return cloud


def compute_spin_images(cloud: PointCloud | np.ndarray,
                        config: DescriptorConfig | None = None) -> SpinImages:
    """Keypoints and spin images of one object's cloud.

    Parameters
    ----------
    cloud : PointCloud or (N, 3) array
        The object's points (NaN rows are dropped).
    config : DescriptorConfig, optional

    Returns
    -------
    SpinImages
        ``keypoints (M, 3)``: the voxel-nearest real points (VS grid);
        ``spin_images (M, (IW+1)(2IW+1))``: each normalised to sum 1.

    Raises
    ------
    EmptyCloud
        No finite point.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> plane = np.c_[rng.uniform(-0.05, 0.05, (400, 2)), np.full(400, 1.0)]
    >>> kp, si = compute_spin_images(plane)
    >>> si.shape[1], bool(np.allclose(si.sum(axis=1), 1.0))
    (45, True)
    """
    config = config or DescriptorConfig()
    cloud = PointCloud.from_any(cloud)
    surface = object_surface(cloud, config)
    surface.require_points("object cloud")
    key_idx = voxel_keypoints(surface.points, config.voxel_size)
    if config.support_angle_cos > 0:
        normals = estimate_normals(surface.points, config)
        key_normals = normals[key_idx]
    else:
        # without a support angle the images use only the keypoints' normals (the
        # spin axes): the other points' normals would be computed for nothing
        key_normals = estimate_normals(surface.points, config, at=key_idx)
        normals = np.zeros_like(surface.points)
    images, _ = _spin_image_blocks(surface.points[key_idx], key_normals, surface.points,
                                   normals, config.image_width, config.support_length,
                                   config.support_angle_cos)
    return SpinImages(surface.points[key_idx], images)
