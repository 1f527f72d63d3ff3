"""The table: the dominant plane of the scene (``C_table`` of Eqs. 1-2 of the Naive
Bayes paper), found by RANSAC and refined by least squares on its inliers.

RANSAC is Open3D's ``segment_plane``. Its ``probability`` is the confidence that at
least one sample was all-inlier when it stops early; PCL's ``SACSegmentation``
uses 0.99 and so do we (Open3D's own default, 0.99999999, keeps sampling far past
the point where the answer changes).
"""

from __future__ import annotations

import dataclasses
import logging

import numpy as np

from graspling.config import StageConfig, require_non_negative, require_positive, require_probability
from graspling.errors import InvalidConfig, InvalidInput, NoTableFound
from .types import PointCloud, TablePlane

log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class TableConfig(StageConfig):
    """RANSAC plane search.

    ``distance_threshold``: inlier band (m). ``probability``: RANSAC early-stop
    confidence (PCL's 0.99). ``refit``: least-squares refit on the inliers.
    ``horizontal_tolerance_deg``: with a known ``up``, the largest angle between the
    plane normal and ``up`` for the plane to count as a table; a plane outside it is
    removed and the search repeated, at most ``max_planes`` times.
    ``min_inliers``: fewer inliers than this is no table.
    """

    distance_threshold: float = 0.01
    ransac_n: int = 3
    num_iterations: int = 1000
    probability: float = 0.99
    refit: bool = True
    horizontal_tolerance_deg: float = 15.0
    max_planes: int = 3
    min_inliers: int = 50
    seed: int = 0

    def validate(self) -> None:
        require_positive("TableConfig", distance_threshold=self.distance_threshold)
        require_probability("TableConfig", probability=self.probability)
        require_non_negative("TableConfig", horizontal_tolerance_deg=self.horizontal_tolerance_deg)
        for name in ("ransac_n", "num_iterations", "max_planes", "min_inliers"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise InvalidConfig(f"TableConfig.{name} must be a positive int, got {value!r}")
        if self.ransac_n < 3:
            raise InvalidConfig(f"TableConfig.ransac_n must be >= 3, got {self.ransac_n}")
        if self.horizontal_tolerance_deg > 90:
            raise InvalidConfig("TableConfig.horizontal_tolerance_deg must be <= 90")


@dataclasses.dataclass(frozen=True, eq=False)
class TableFit:
    """The table plane and the indices of its inliers in the searched cloud."""

    plane: TablePlane
    inliers: np.ndarray


def fit_plane_least_squares(points: np.ndarray) -> tuple[np.ndarray, float]:
    """Total least-squares plane through points: the normal is the eigenvector of the
    centred points' 3 x 3 scatter matrix with the smallest eigenvalue (the right
    singular vector of the smallest singular value, without decomposing the N x 3
    matrix). Returns ``(normal, offset)``."""
    points = np.asarray(points, dtype=np.float64)
    centroid = points.mean(axis=0)
    centred = points - centroid
    _, vectors = np.linalg.eigh(centred.T @ centred)
    normal = vectors[:, 0]
    return normal, -float(normal @ centroid)


def _check_up(up) -> np.ndarray | None:
    if up is None:
        return None
    vec = np.asarray(up, dtype=np.float64).reshape(-1)
    if vec.shape != (3,) or not np.all(np.isfinite(vec)) or np.linalg.norm(vec) == 0:
        raise InvalidInput(f"up must be a finite non-zero 3-vector, got {up!r}")
    return vec / np.linalg.norm(vec)


def find_table(cloud: PointCloud | np.ndarray, config: TableConfig | None = None,
               up=None) -> TableFit:
    """Find the table as the dominant (horizontal, when ``up`` is given) plane.

    Parameters
    ----------
    cloud : PointCloud or (N, 3) array
        Finite points (normally the downsampled, preprocessed cloud).
    config : TableConfig, optional
    up : array-like of 3, optional
        The world's up direction in the cloud's frame. Without it the normal is
        oriented towards the sensor (the origin of the cloud's frame).

    Returns
    -------
    TableFit
        The plane (unit normal pointing up / to the sensor, inlier count) and the
        inlier indices into ``cloud``.

    Raises
    ------
    NoTableFound
        Too few points, no plane with ``min_inliers`` inliers, or none horizontal.
    """
    import open3d as o3d

    config = config or TableConfig()
    up_vec = _check_up(up)
    points = PointCloud.from_any(cloud).points
    if not np.all(np.isfinite(points)):
        raise InvalidInput("find_table needs finite points; run preprocess first")
    if len(points) < max(3, config.min_inliers):
        raise NoTableFound(f"{len(points)} points are too few to fit a table "
                           f"(need {max(3, config.min_inliers)})")
    remaining = np.arange(len(points))
    cos_tol = np.cos(np.radians(config.horizontal_tolerance_deg))
    rejected_angles = []
    for attempt in range(config.max_planes):
        if len(remaining) < max(3, config.min_inliers):
            break
        searched = points if len(remaining) == len(points) else points[remaining]
        legacy = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(searched))
        o3d.utility.random.seed(config.seed + attempt)
        model, inl = legacy.segment_plane(distance_threshold=config.distance_threshold,
                                          ransac_n=config.ransac_n,
                                          num_iterations=config.num_iterations,
                                          probability=config.probability)
        inl = np.asarray(inl, dtype=np.int64)
        if len(inl) < config.min_inliers:
            break
        normal, offset = np.asarray(model[:3], dtype=np.float64), float(model[3])
        inliers = remaining[inl]
        if config.refit:
            # Least-squares refit on the inliers, repeated while the inlier set still
            # changes (a local optimisation step, as in LO-RANSAC): the fixed point no
            # longer depends on which minimal sample Open3D's threads happened to draw.
            for _ in range(5):
                if len(inliers) < 3:
                    break
                normal_ls, offset_ls = fit_plane_least_squares(points[inliers])
                if not np.all(np.isfinite(normal_ls)):
                    break
                dist = np.abs(searched @ normal_ls + offset_ls)
                refit_inl = remaining[dist <= config.distance_threshold]
                # keep the refit only when it explains about as many points: a
                # least-squares plane can be dragged by outliers RANSAC accepted
                if len(refit_inl) < len(inliers) * 0.95:
                    break
                changed = not np.array_equal(refit_inl, inliers)
                normal, offset, inliers = normal_ls, offset_ls, refit_inl
                if not changed:
                    break
        length = np.linalg.norm(normal)
        normal, offset = normal / length, offset / length
        if up_vec is not None:
            if normal @ up_vec < 0:
                normal, offset = -normal, -offset
            if normal @ up_vec < cos_tol:
                angle = float(np.degrees(np.arccos(np.clip(normal @ up_vec, -1, 1))))
                rejected_angles.append(round(angle, 1))
                log.debug("plane %d rejected: %.1f deg from up", attempt, angle)
                remaining = np.setdiff1d(remaining, inliers, assume_unique=True)
                continue
        elif offset < 0:  # the sensor (origin) must lie on the positive side
            normal, offset = -normal, -offset
        plane = TablePlane(normal, offset, inlier_count=len(inliers))
        log.debug("table: normal %s offset %.4f, %d inliers", normal, offset, len(inliers))
        return TableFit(plane, np.sort(inliers))
    if rejected_angles:
        raise NoTableFound(f"no horizontal plane within {config.horizontal_tolerance_deg} deg "
                           f"of up; planes found were {rejected_angles} deg off")
    raise NoTableFound(f"no plane with at least {config.min_inliers} inliers within "
                       f"{config.distance_threshold} m among {len(points)} points")
