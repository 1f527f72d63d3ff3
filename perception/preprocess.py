"""Preprocessing (Sect. 5 of the Naive Bayes paper): drop invalid returns, keep the
points within a range of the sensor, downsample on a voxel grid, and remove the
points of the robot's own body (``C_robot`` of Eqs. 1-2).

The voxel grid here keeps, next to the centroid of every voxel, the voxel of every
input point, so that a segmentation made on the downsampled cloud can be carried
back to the full-resolution points (and to the image of an organised cloud).
Open3D's ``voxel_down_sample_and_trace`` gives the same trace but takes about
twice as long on a Kinect frame as the sort-based grid below; Open3D's
``voxel_down_sample`` is about twice as fast as ours but keeps no trace
(benchmarks/perception.py).
"""

from __future__ import annotations

import dataclasses
import logging
import threading
from typing import Sequence

import numpy as np

from graspling.config import StageConfig, require_non_negative, require_positive, require_range
from graspling.errors import CloudError, CloudTooLarge, InvalidConfig
from . import _kernels
from .types import OrientedBox, PointCloud

log = logging.getLogger(__name__)

# The counting sort of the voxel grid allocates a table of one int32 per grid cell
# of the cloud's bounding box: it is used while that table has at most this many
# cells per point (plus a floor for small clouds), the argsort otherwise.
_COUNTING_BINS_PER_POINT = 8
_COUNTING_MIN_BINS = 1 << 16


@dataclasses.dataclass(frozen=True)
class PreprocessConfig(StageConfig):
    """Filters applied before the table is searched.

    ``min_range``/``max_range`` bound the distance from the sensor origin (metres;
    1.5 m is the pass-through limit of PCL's tabletop tutorials, beyond which a
    Kinect's depth is too coarse for objects and walls start competing with the
    table; the far end of the mOSD tables lies at 1.5-1.8 m and is cut by it);
    ``voxel_size`` is the edge of the downsampling grid (``0`` turns it off; PCL's
    tabletop pipelines use 1 cm); ``max_points`` refuses clouds larger than that.
    """

    min_range: float = 0.0
    max_range: float = 1.5
    voxel_size: float = 0.01
    max_points: int = 10_000_000

    def validate(self) -> None:
        require_non_negative("PreprocessConfig", min_range=self.min_range,
                             voxel_size=self.voxel_size)
        require_positive("PreprocessConfig", max_range=self.max_range)
        require_range("PreprocessConfig", "range", self.min_range, self.max_range)
        if not isinstance(self.max_points, int) or self.max_points < 1:
            raise InvalidConfig(f"PreprocessConfig.max_points must be a positive int, "
                                f"got {self.max_points!r}")


@dataclasses.dataclass(frozen=True, eq=False)
class VoxelGrid:
    """A voxel-grid downsampling that remembers where every point went.

    ``cloud`` holds one point per occupied voxel (the centroid of its points, their
    mean colour, and as image index the index of its first point); ``voxel_of[i]``
    is the voxel of input point ``i``; ``order``/``starts`` list the points of voxel
    ``k`` as ``order[starts[k]:starts[k + 1]]``.
    """

    cloud: PointCloud
    voxel_of: np.ndarray
    order: np.ndarray
    starts: np.ndarray

    def members(self, voxel: int) -> np.ndarray:
        return self.order[self.starts[voxel]:self.starts[voxel + 1]]

    def expand(self, voxel_mask: np.ndarray) -> np.ndarray:
        """Mask of input points whose voxel is selected by ``voxel_mask``."""
        return np.asarray(voxel_mask, dtype=bool)[self.voxel_of]


@dataclasses.dataclass(frozen=True, eq=False)
class Preprocessed:
    """Output of :func:`preprocess`: the filtered full-resolution cloud, its voxel
    grid (``grid.cloud`` is what the table and clusters are searched in)."""

    cloud: PointCloud
    grid: VoxelGrid
    input_count: int

    @property
    def downsampled(self) -> PointCloud:
        return self.grid.cloud


def voxel_groups(points: np.ndarray, voxel_size: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Group points by the voxel of edge ``voxel_size`` they fall in.

    Returns ``(order, starts, voxel_of)``: ``order`` sorts the points by voxel,
    ``starts`` (length ``V + 1``) delimits each voxel's run in ``order``, and
    ``voxel_of`` gives each point's voxel number in ``[0, V)``. Voxels are numbered
    in the lexicographic order of their integer grid coordinates.
    """
    order, starts, voxel_of, _, _ = _voxelize(np.asarray(points, dtype=np.float64), None, voxel_size)
    return order, starts, voxel_of


# The counting sort's table (a pair of int32 per grid cell: 7 MB for a Kinect frame at
# 1 cm) is kept per thread between calls and left zeroed by the kernel: a fresh one
# would be mapped and zeroed by the system page by page on every frame, which took
# longer than the sort itself. Tables larger than this many cells (32 MB) are not
# kept: a thread holds at most that much between calls.
_KEPT_TABLE_CELLS = 1 << 22
_SCRATCH = threading.local()


def _zeroed_table(n_bins: int) -> np.ndarray:
    """A zeroed int32 table of at least ``(n_bins, 2)`` for :func:`_kernels.voxel_counting`."""
    if n_bins > _KEPT_TABLE_CELLS:
        return np.zeros((n_bins, 2), dtype=np.int32)
    table = getattr(_SCRATCH, "table", None)
    if table is None or len(table) < n_bins:
        table = np.zeros((n_bins, 2), dtype=np.int32)
        _SCRATCH.table = table
    return table


def _voxelize(points: np.ndarray, colors: np.ndarray | None, voxel_size: float):
    n = len(points)
    if n == 0:
        return (np.zeros(0, np.int64), np.zeros(1, np.int64), np.zeros(0, np.int64),
                np.zeros((0, 3)), None if colors is None else np.zeros((0, 3)))
    points = np.ascontiguousarray(points, dtype=np.float64)
    keys, dims = _kernels.voxel_keys(points, float(voxel_size))
    if float(np.prod(dims.astype(np.float64))) >= 2.0 ** 62:  # the linear keys overflowed
        raise CloudError(f"cloud extent {np.ptp(points, axis=0)} m is too large for a "
                         f"{voxel_size} m voxel grid")
    col = np.zeros((0, 3)) if colors is None else np.ascontiguousarray(colors, dtype=np.float64)
    n_bins = int(np.prod(dims))
    if n_bins <= _COUNTING_BINS_PER_POINT * n + _COUNTING_MIN_BINS and n < 2 ** 31:
        # a dense enough grid: a counting sort (one pass, no comparison sort) gives the
        # same order as the stable argsort below, and the same voxels
        order, starts, voxel_of, centroid, mean_color = _kernels.voxel_counting(
            points, col, keys, n_bins, _zeroed_table(n_bins))
    else:
        order = np.argsort(keys, kind="stable")
        starts, voxel_of, centroid, mean_color = _kernels.voxel_reduce(points, col, keys, order)
    return order, starts, voxel_of, centroid, (None if colors is None else mean_color)


def _voxelize_sorted(points: np.ndarray, colors: np.ndarray | None, voxel_size: float):
    """:func:`_voxelize` by the stable argsort always (reference for the counting sort)."""
    points = np.ascontiguousarray(points, dtype=np.float64)
    keys, _ = _kernels.voxel_keys(points, float(voxel_size))
    order = np.argsort(keys, kind="stable")
    col = np.zeros((0, 3)) if colors is None else np.ascontiguousarray(colors, dtype=np.float64)
    starts, voxel_of, centroid, mean_color = _kernels.voxel_reduce(points, col, keys, order)
    return order, starts, voxel_of, centroid, (None if colors is None else mean_color)


def _voxelize_numpy(points: np.ndarray, voxel_size: float):
    """Plain NumPy voxel grid (reference for the kernels): ``(voxel_of, centroid)``."""
    cells = np.floor(points / voxel_size).astype(np.int64)
    _, voxel_of = np.unique(cells, axis=0, return_inverse=True)
    voxel_of = voxel_of.reshape(-1)
    counts = np.bincount(voxel_of).astype(np.float64)
    centroid = np.stack([np.bincount(voxel_of, points[:, i]) for i in range(3)], axis=1)
    return voxel_of, centroid / counts[:, None]


def voxel_grid(cloud: PointCloud, voxel_size: float) -> VoxelGrid:
    """Downsample to the centroid of every occupied voxel (PCL's ``VoxelGrid``),
    keeping the trace back to the input points; ``voxel_size == 0`` is the identity."""
    n = len(cloud)
    if voxel_size == 0 or n == 0:
        order = np.arange(n)
        return VoxelGrid(cloud.select(order), order.copy(), order, np.arange(n + 1))
    order, starts, voxel_of, centroid, mean_color = _voxelize(cloud.points, cloud.colors, voxel_size)
    first = order[starts[:-1]]
    down = PointCloud(centroid, mean_color, None,
                      None if cloud.labels is None else cloud.labels[first],
                      indices=cloud.grid_indices()[first],
                      source_shape=cloud.source_shape)
    return VoxelGrid(down, voxel_of, order, starts)


def _select_kept(cloud: PointCloud, kept: np.ndarray) -> PointCloud:
    """``cloud.select(kept)`` for a fresh index array ``kept``: when the cloud carries
    no image indices its points' indices are ``kept`` itself, which saves gathering
    them from an ``arange`` of the whole input."""
    if cloud.indices is not None:
        return cloud.select(kept)
    take = (lambda a: None if a is None else np.take(a, kept, axis=0))
    return PointCloud(take(cloud.points), take(cloud.colors), take(cloud.normals),
                      take(cloud.labels), indices=kept, source_shape=cloud.source_shape)


def robot_mask(points: np.ndarray, boxes: Sequence[OrientedBox]) -> np.ndarray:
    """True for points inside any of the robot's body boxes (``C_robot``)."""
    inside = np.zeros(len(points), dtype=bool)
    for box in boxes:
        if not isinstance(box, OrientedBox):
            raise CloudError(f"robot boxes must be OrientedBox, got {type(box).__name__}")
        inside |= box.contains(points)
    return inside


def preprocess(cloud: PointCloud | np.ndarray, config: PreprocessConfig | None = None,
               robot: Sequence[OrientedBox] | np.ndarray | None = None) -> Preprocessed:
    """Drop NaN/inf points, apply the range filter, remove the robot, downsample.

    Parameters
    ----------
    cloud : PointCloud or (N, 3) array
    config : PreprocessConfig, optional
    robot : sequence of OrientedBox, or boolean mask of length N, optional
        The robot's body: boxes (in the cloud's frame) or a mask of its points.

    Returns
    -------
    Preprocessed
        The filtered cloud (still carrying each point's image index) and its voxel grid.

    Raises
    ------
    CloudError
        Wrong shape or dtype, or a robot mask of the wrong length.
    CloudTooLarge
        More than ``config.max_points`` points.

    Examples
    --------
    >>> import numpy as np
    >>> pts = np.array([[0, 0, 1.0], [np.nan, 0, 1], [0, 0, 9.0], [0.001, 0, 1.0]])
    >>> out = preprocess(pts)
    >>> len(out.cloud), len(out.downsampled)
    (2, 1)
    """
    config = config or PreprocessConfig()
    cloud = PointCloud.from_any(cloud)
    n = len(cloud)
    if n > config.max_points:
        raise CloudTooLarge(f"cloud has {n} points, more than max_points={config.max_points}")
    # one pass: finite and within [min_range, max_range] of the sensor origin
    keep = _kernels.range_mask(cloud.points, config.min_range ** 2, config.max_range ** 2)
    if robot is not None:
        if isinstance(robot, np.ndarray) and robot.dtype == bool:
            if robot.shape != (n,):
                raise CloudError(f"robot mask must have shape ({n},), got {robot.shape}")
            keep &= ~robot
        else:
            finite_pts = np.where(keep[:, None], cloud.points, 0.0)
            keep &= ~robot_mask(finite_pts, list(robot))
    filtered = _select_kept(cloud, np.flatnonzero(keep))
    grid = voxel_grid(filtered, config.voxel_size)
    log.debug("preprocess: %d -> %d finite in range -> %d voxels", n, len(filtered), len(grid.cloud))
    return Preprocessed(filtered, grid, n)
