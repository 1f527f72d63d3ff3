"""Euclidean cluster extraction (PCL's ``EuclideanClusterExtraction``): two points
belong to one cluster when a chain of points, each within ``tolerance`` of the
next, links them; clusters outside ``[min_size, max_size]`` points are dropped.

Two implementations give the same partition: connected components of the
``tolerance``-graph built from a KD-tree (SciPy's ``cKDTree.query_pairs``, then a
union-find numbered as ``csgraph.connected_components``) and Open3D's DBSCAN with ``min_points=1`` (every
point is then a core point, so DBSCAN's clusters are exactly those components).
benchmarks/perception.py times both on the PCL scenes: on the milk scene's ~1600
points above the table the KD-tree graph took about 2/3 of DBSCAN's time, on the
mug scene's few hundred they are on a par, so the KD-tree graph is the default.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from graspling.config import StageConfig, require_positive
from graspling.errors import InvalidConfig, InvalidInput
from . import _kernels

METHODS = ("euclidean", "convex")
BACKENDS = ("kdtree", "dbscan")


@dataclasses.dataclass(frozen=True)
class ClusteringConfig(StageConfig):
    """Segmentation of the points above the table.

    ``method`` is ``"euclidean"`` (this module) or ``"convex"`` (the LCCP
    segmentation of :mod:`graspling.perception.convex`). ``tolerance`` (m) and the size range
    (in points of the downsampled cloud) are PCL's tabletop values. ``backend``
    ``"kdtree"`` holds every pair of points closer than ``tolerance`` in memory,
    which is small on a 1 cm grid (about a dozen per point) but not on a dense
    cloud; without downsampling use ``"dbscan"``.
    """

    method: str = "euclidean"
    tolerance: float = 0.02
    min_size: int = 100
    max_size: int = 25000
    backend: str = "kdtree"

    def validate(self) -> None:
        if self.method not in METHODS:
            raise InvalidConfig(f"ClusteringConfig.method must be one of {METHODS}, got {self.method!r}")
        if self.backend not in BACKENDS:
            raise InvalidConfig(f"ClusteringConfig.backend must be one of {BACKENDS}, got {self.backend!r}")
        require_positive("ClusteringConfig", tolerance=self.tolerance)
        for name in ("min_size", "max_size"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise InvalidConfig(f"ClusteringConfig.{name} must be a positive int, got {value!r}")
        if self.min_size > self.max_size:
            raise InvalidConfig(f"ClusteringConfig: min_size {self.min_size} > max_size {self.max_size}")


def _components_kdtree(points: np.ndarray, tolerance: float) -> np.ndarray:
    from scipy.spatial import cKDTree

    pairs = cKDTree(points).query_pairs(tolerance, output_type="ndarray")
    return _kernels.connected_components(len(points), np.ascontiguousarray(pairs, dtype=np.int64))


def _components_dbscan(points: np.ndarray, tolerance: float) -> np.ndarray:
    import open3d as o3d

    legacy = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    return np.asarray(legacy.cluster_dbscan(eps=tolerance, min_points=1), dtype=np.int64)


def filter_by_size(components: np.ndarray, min_size: int, max_size: int) -> np.ndarray:
    """Relabel components ``0..K-1`` by decreasing size (ties by first point), ``-1``
    for those outside ``[min_size, max_size]``."""
    components = np.asarray(components, dtype=np.int64)
    labels = np.full(len(components), -1, dtype=np.int64)
    if len(components) == 0:
        return labels
    valid = components >= 0
    ids, first, counts = np.unique(components[valid], return_index=True, return_counts=True)
    keep = (counts >= min_size) & (counts <= max_size)
    ids, first, counts = ids[keep], first[keep], counts[keep]
    rank = np.lexsort((first, -counts))
    new_id = np.full(int(components.max()) + 1, -1, dtype=np.int64)
    new_id[ids[rank]] = np.arange(len(rank))
    labels[valid] = new_id[components[valid]]
    return labels


def euclidean_clusters(points: np.ndarray, tolerance: float = 0.02, min_size: int = 100,
                       max_size: int = 25000, backend: str = "kdtree") -> np.ndarray:
    """Euclidean cluster labels per point.

    Parameters
    ----------
    points : (N, 3) array of finite floats
    tolerance : float
        Largest gap (m) between neighbouring points of one cluster.
    min_size, max_size : int
        Clusters with fewer or more points are dropped (label ``-1``).
    backend : {"kdtree", "dbscan"}

    Returns
    -------
    labels : (N,) int64
        ``0..K-1`` numbered by decreasing cluster size, ``-1`` for dropped points.

    Examples
    --------
    >>> import numpy as np
    >>> pts = np.array([[0, 0, 0], [0.01, 0, 0], [1, 0, 0], [1.01, 0, 0], [1.02, 0, 0]])
    >>> euclidean_clusters(pts, tolerance=0.015, min_size=2).tolist()
    [1, 1, 0, 0, 0]
    """
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise InvalidInput(f"points must have shape (N, 3), got {points.shape}")
    if not np.all(np.isfinite(points)):
        raise InvalidInput("euclidean_clusters needs finite points")
    if backend not in BACKENDS:
        raise InvalidInput(f"backend must be one of {BACKENDS}, got {backend!r}")
    if len(points) == 0:
        return np.zeros(0, dtype=np.int64)
    components = (_components_kdtree if backend == "kdtree" else _components_dbscan)(points, tolerance)
    return filter_by_size(components, min_size, max_size)
