"""Object detection (Sect. 5 of the Naive Bayes paper, Eq. 2): preprocess -> table ->
prism -> segmentation -> detection constraints, one call.

The table and the clusters are searched in the voxel-downsampled cloud (fast); each
candidate then gets back every full-resolution point of its voxels (with colours
and image indices for an organised input), which is the "original point cloud" the
spin images are computed on.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib
import logging
import time
from typing import Any, Sequence

import numpy as np

from graspling.config import StageConfig
from graspling.errors import EmptyCloud, InvalidConfig, InvalidInput
from . import _kernels
from .boxes import _box_and_mean
from .clustering import ClusteringConfig, euclidean_clusters
from .constraints import ConstraintConfig, check_edge, check_size
from .preprocess import PreprocessConfig, preprocess
from .prism import PrismConfig, prism_mask, table_hull
from .table import TableConfig, find_table
from .types import ObjectCandidate, OrientedBox, PointCloud, TableScene

log = logging.getLogger(__name__)

OBJECT_RESOLUTIONS = ("full", "voxel")


@dataclasses.dataclass(frozen=True)
class DetectionConfig(StageConfig):
    """The configuration of the whole detection chain, one nested config per stage.

    ``convex`` is the configuration object of :mod:`graspling.perception.convex`, used when
    ``clustering.method == "convex"``. ``object_resolution`` says whether a
    candidate's cloud holds every input point of its voxels (``"full"``) or the
    downsampled points (``"voxel"``).
    """

    preprocess: PreprocessConfig = dataclasses.field(default_factory=PreprocessConfig)
    table: TableConfig = dataclasses.field(default_factory=TableConfig)
    prism: PrismConfig = dataclasses.field(default_factory=PrismConfig)
    clustering: ClusteringConfig = dataclasses.field(default_factory=ClusteringConfig)
    constraints: ConstraintConfig = dataclasses.field(default_factory=ConstraintConfig)
    convex: Any = None
    object_resolution: str = "full"

    def validate(self) -> None:
        for name, kind in (("preprocess", PreprocessConfig), ("table", TableConfig),
                           ("prism", PrismConfig), ("clustering", ClusteringConfig),
                           ("constraints", ConstraintConfig)):
            if not isinstance(getattr(self, name), kind):
                raise InvalidConfig(f"DetectionConfig.{name} must be a {kind.__name__}")
        if self.object_resolution not in OBJECT_RESOLUTIONS:
            raise InvalidConfig(f"DetectionConfig.object_resolution must be one of "
                                f"{OBJECT_RESOLUTIONS}, got {self.object_resolution!r}")

    def to_dict(self) -> dict[str, Any]:
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        for name, value in out.items():
            if isinstance(value, StageConfig):
                out[name] = value.to_dict()
            elif dataclasses.is_dataclass(value) and not isinstance(value, type):
                out[name] = dataclasses.asdict(value)
        return out


def _points_of_voxels(full: PointCloud, voxel_of: np.ndarray, chosen: np.ndarray) -> PointCloud:
    """The points of ``full`` whose voxel is ``chosen``."""
    return full.select(np.flatnonzero(chosen[voxel_of]))


def _join_through_bottoms(down: PointCloud, hull, inliers: np.ndarray, above_idx: np.ndarray,
                          labels: np.ndarray,
                          config: DetectionConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`graspling.perception.bottoms.join_through_bottoms` on the downsampled cloud:
    the clusters around a container's bottom merged, and the bottom's voxels given to
    that object. Returns the new ``(above_idx, labels)`` and the voxels that leave the
    table."""
    from .bottoms import DEFAULT_CELL, join_through_bottoms

    convex = config.clustering.method == "convex"
    if labels.max() < (0 if convex else 1):
        # no cluster (or, to merge, one): nothing to join (the table is not projected)
        return above_idx, labels, np.zeros(0, dtype=np.int64)
    uvh = hull.to_plane_frame(down.points[inliers])
    uv_objects = hull.to_plane_frame(down.points[above_idx])[:, :2]
    voxel = config.preprocess.voxel_size
    # the cloud is in the sensor's frame (as the range filter takes it): the camera
    # stands over the plane at the origin's foot
    viewer = hull.to_plane_frame(np.zeros((1, 3)))[0, :2]
    merged, bottom, bottom_labels = join_through_bottoms(
        uvh, uv_objects, labels, voxel if voxel > 0 else DEFAULT_CELL,
        config.prism.bottom_reach, config.prism.bottom_height, config.prism.bottom_min_cells,
        near=config.clustering.tolerance, viewer=viewer, merge=not convex, single=convex)
    if len(bottom) == 0:
        return above_idx, labels, bottom
    moved = np.asarray(inliers)[bottom]
    log.debug("detect_objects: %d bottom voxels joined their containers", len(moved))
    return np.concatenate([above_idx, moved]), np.concatenate([merged, bottom_labels]), moved


def segment_above(cloud_above: PointCloud, plane, config: DetectionConfig) -> np.ndarray:
    """Labels (``-1`` dropped) of the points above the table, by the configured method."""
    clustering = config.clustering
    if len(cloud_above) == 0:
        return np.zeros(0, dtype=np.int64)
    if clustering.method == "convex":
        convex = importlib.import_module(".convex", __package__)
        labels = np.asarray(convex.convex_segments(cloud_above, plane, config), dtype=np.int64)
        if labels.shape != (len(cloud_above),):
            raise InvalidConfig(f"convex_segments returned {labels.shape} labels for "
                                f"{len(cloud_above)} points")
        return labels
    return euclidean_clusters(cloud_above.points, clustering.tolerance, clustering.min_size,
                              clustering.max_size, clustering.backend)


def detect_objects(cloud: PointCloud | np.ndarray, config: DetectionConfig | None = None,
                   up=None, robot: Sequence[OrientedBox] | np.ndarray | None = None,
                   timings: dict[str, float] | None = None) -> TableScene:
    """Find the table and the objects on it.

    Parameters
    ----------
    cloud : PointCloud or (N, 3) / (H, W, 3) array
        In the sensor frame (the sensor at the origin).
    config : DetectionConfig, optional
    up : array-like of 3, optional
        The world's up direction in the cloud's frame; then only planes within
        ``config.table.horizontal_tolerance_deg`` of horizontal are tables.
    robot : sequence of OrientedBox or boolean mask, optional
        The robot's body, removed before anything else (``C_robot``).
    timings : dict, optional
        When given, filled with the seconds spent in each stage.

    Returns
    -------
    TableScene
        ``plane``, ``table_cloud`` (full-resolution table points, gathered on first
        access), ``hull``
        vertices, ``candidates`` (kept and rejected, with the reason) ordered by
        decreasing size, and ``cloud`` (the filtered full-resolution cloud). A table
        with nothing on it gives an empty ``candidates``.

    Raises
    ------
    CloudError
        Wrong shape or dtype.
    EmptyCloud
        No finite point within range.
    CloudTooLarge
        More points than ``config.preprocess.max_points``.
    NoTableFound
        No plane satisfying the table constraints.

    Examples
    --------
    >>> from graspling.perception.synthetic import tabletop_scene
    >>> scene = tabletop_scene(seed=1, n_objects=2, image_size=(160, 120))
    >>> found = detect_objects(scene.cloud, up=scene.up)
    >>> len(found.objects)
    2
    """
    config = config or DetectionConfig()
    if not isinstance(config, DetectionConfig):
        raise InvalidInput(f"config must be a DetectionConfig, got {type(config).__name__}")
    clock = time.perf_counter
    t0 = clock()
    cloud = PointCloud.from_any(cloud)
    pre = preprocess(cloud, config.preprocess, robot=robot)
    full, grid = pre.cloud, pre.grid
    down = grid.cloud
    if len(full) == 0:
        raise EmptyCloud(f"no finite point within {config.preprocess.min_range}-"
                         f"{config.preprocess.max_range} m among {len(cloud)} points")
    t1 = clock()
    fit = find_table(down, config.table, up=up)
    plane = fit.plane
    t2 = clock()
    hull = table_hull(plane, down.points[fit.inliers])
    is_table = np.zeros(len(down), dtype=bool)
    is_table[fit.inliers] = True
    above_idx = np.flatnonzero(~is_table)
    above_idx = above_idx[prism_mask(down.points[above_idx], hull, config.prism)]
    t3 = clock()
    labels = segment_above(down.select(above_idx), plane, config)
    prism = config.prism
    if (prism.bottom_height is not None and prism.bottom_height < prism.min_height
            and len(labels)):
        above_idx, labels, moved = _join_through_bottoms(down, hull, fit.inliers, above_idx,
                                                         labels, config)
        is_table[moved] = False
    t4 = clock()

    voxel_label = np.full(len(down), -1, dtype=np.int64)
    voxel_label[above_idx] = labels
    if config.object_resolution == "full":
        source, point_voxel = full, grid.voxel_of
        # the full-resolution table is gathered only if someone asks for it
        table_cloud = functools.partial(_points_of_voxels, full, grid.voxel_of, is_table)
    else:
        source, point_voxel = down, np.arange(len(down))
        table_cloud = down.select(np.flatnonzero(is_table))
    candidates = []
    # the image an organised cloud (or one cut from it) came from: its pixels tell
    # whether the view cuts an object off (C_edge)
    image = cloud.source_shape
    n_clusters = int(labels.max()) + 1 if len(labels) else 0
    if n_clusters:
        order, bounds = _kernels.members_by_label(point_voxel, voxel_label, n_clusters)
        down_order = np.argsort(labels, kind="stable")
        down_bounds = np.searchsorted(labels[down_order], np.arange(n_clusters + 1))
        for k in range(n_clusters):
            members = order[bounds[k]:bounds[k + 1]]
            if len(members) == 0:
                continue
            obj = source.select(members)
            box, centroid = _box_and_mean(obj.points, plane)
            # C_edge on the cluster's voxels: the same answer to within a voxel, on
            # far fewer points than the full-resolution object
            voxels = down.points[above_idx[down_order[down_bounds[k]:down_bounds[k + 1]]]]
            # the image's pixels of an organised cloud tell whether the view cuts it off
            pixels = obj.grid_indices() if image is not None else None
            reason = (check_size(box, config.constraints)
                      or check_edge(voxels, hull, config.constraints, pixels, image))
            candidates.append(ObjectCandidate(obj, centroid, box, cluster_id=k,
                                              kept=reason is None, reject_reason=reason))
    t5 = clock()
    if timings is not None:
        timings.update(preprocess=t1 - t0, table=t2 - t1, prism=t3 - t2, clustering=t4 - t3,
                       constraints=t5 - t4, total=t5 - t0)
    log.info("detect_objects: table %d inliers, %d candidates (%d kept)", plane.inlier_count,
             len(candidates), sum(c.kept for c in candidates))
    return TableScene(plane, table_cloud, hull.vertices, tuple(candidates), cloud=full)


def scene_labels(scene: TableScene, n_points: int) -> np.ndarray:
    """Per input point: ``0`` nothing, ``1`` table, ``2 + i`` the ``i``-th candidate of
    ``scene.candidates``. ``n_points`` is the size of the cloud given to
    :func:`detect_objects` (``H * W`` for an organised one); points are found through
    the image indices the clouds carry."""
    labels = np.zeros(int(n_points), dtype=np.int64)
    labels[scene.table_cloud.grid_indices()] = 1
    for i, candidate in enumerate(scene.candidates):
        labels[candidate.cloud.grid_indices()] = 2 + i
    return labels
