"""Result types of the perception pipeline.

Plain frozen dataclasses holding numpy arrays. Conventions: points are ``(N, 3)``
float64 in metres in the frame of the cloud (the sensor's, unless said otherwise);
colours are ``(N, 3)`` float64 in [0, 1] (RGB); a plane is ``n . p + d = 0`` with a
unit normal pointing up, away from the table, towards the sensor side.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np

from graspling.errors import CloudError, EmptyCloud


def _as_points(points: np.ndarray, name: str = "points") -> np.ndarray:
    array = np.asarray(points)
    if array.dtype == object or not np.issubdtype(array.dtype, np.number):
        raise CloudError(f"{name} must be numeric, got dtype {array.dtype}")
    if array.ndim != 2 or array.shape[1] != 3:
        raise CloudError(f"{name} must have shape (N, 3), got {array.shape}")
    return np.ascontiguousarray(array, dtype=np.float64)


@dataclass(frozen=True, eq=False)
class PointCloud:
    """A point cloud with optional per-point colour, normal and label.

    ``grid_shape`` is ``(H, W)`` for an organised cloud: then ``N == H * W``, points
    are in row-major image order and invalid returns are NaN. ``indices`` maps each
    point to its position in the organised grid it came from (after filtering the
    cloud is no longer organised, but ``indices`` still tells where each point was
    in the image); ``None`` means ``arange(N)``.
    """

    points: np.ndarray
    colors: np.ndarray | None = None
    normals: np.ndarray | None = None
    labels: np.ndarray | None = None
    grid_shape: tuple[int, int] | None = None
    indices: np.ndarray | None = None
    source_shape: tuple[int, int] | None = None  # (H, W) of the image ``indices`` refer to

    def __post_init__(self) -> None:
        points = _as_points(self.points)
        object.__setattr__(self, "points", points)
        n = len(points)
        if self.colors is not None:
            colors = np.asarray(self.colors, dtype=np.float64)
            if colors.shape != (n, 3):
                raise CloudError(f"colors must have shape ({n}, 3), got {colors.shape}")
            object.__setattr__(self, "colors", colors)
        if self.normals is not None:
            normals = _as_points(self.normals, "normals")
            if len(normals) != n:
                raise CloudError(f"normals must have shape ({n}, 3), got {normals.shape}")
            object.__setattr__(self, "normals", normals)
        if self.labels is not None:
            labels = np.asarray(self.labels)
            if labels.shape != (n,):
                raise CloudError(f"labels must have shape ({n},), got {labels.shape}")
            object.__setattr__(self, "labels", labels)
        if self.indices is not None:
            indices = np.asarray(self.indices, dtype=np.int64)
            if indices.shape != (n,):
                raise CloudError(f"indices must have shape ({n},), got {indices.shape}")
            object.__setattr__(self, "indices", indices)
        if self.grid_shape is not None:
            h, w = (int(v) for v in self.grid_shape)
            if h * w != n:
                raise CloudError(f"grid_shape {self.grid_shape} does not match {n} points")
            object.__setattr__(self, "grid_shape", (h, w))
            if self.source_shape is None:
                object.__setattr__(self, "source_shape", (h, w))

    # -- construction ------------------------------------------------------
    @classmethod
    def from_any(cls, cloud: "PointCloud | np.ndarray") -> "PointCloud":
        """Accept a :class:`PointCloud` or a plain ``(N, 3)`` array (or ``(H, W, 3)``)."""
        if isinstance(cloud, PointCloud):
            return cloud
        array = np.asarray(cloud)
        if array.ndim == 3 and array.shape[2] == 3:
            h, w = array.shape[:2]
            return cls(array.reshape(-1, 3), grid_shape=(h, w))
        return cls(array)

    # -- queries -----------------------------------------------------------
    def __len__(self) -> int:
        return len(self.points)

    @property
    def is_organized(self) -> bool:
        return self.grid_shape is not None

    @property
    def has_colors(self) -> bool:
        return self.colors is not None

    def grid_indices(self) -> np.ndarray:
        """Position of every point in the source image grid."""
        return self.indices if self.indices is not None else np.arange(len(self.points))

    def select(self, mask_or_index: np.ndarray) -> "PointCloud":
        """A new, unorganised cloud with the chosen points (boolean mask or indices)."""
        sel = np.asarray(mask_or_index)
        if sel.dtype == bool:
            sel = np.flatnonzero(sel)
        # np.take along axis 0 is an order of magnitude faster than a[sel] on (N, 3)
        take = (lambda a: None if a is None else np.take(a, sel, axis=0))
        return PointCloud(
            take(self.points), take(self.colors), take(self.normals), take(self.labels),
            grid_shape=None, indices=np.take(self.grid_indices(), sel),
            source_shape=self.source_shape)

    def with_normals(self, normals: np.ndarray) -> "PointCloud":
        return replace(self, normals=normals)

    def require_points(self, what: str = "cloud", minimum: int = 1) -> None:
        if len(self.points) < minimum:
            raise EmptyCloud(f"{what} has {len(self.points)} points, need at least {minimum}")


@dataclass(frozen=True, eq=False)
class TablePlane:
    """A plane ``normal . p + offset = 0`` with a unit normal pointing up (to the sensor)."""

    normal: np.ndarray
    offset: float
    inlier_count: int = 0

    def __post_init__(self) -> None:
        normal = np.asarray(self.normal, dtype=np.float64).reshape(3)
        length = float(np.linalg.norm(normal))
        if not np.isfinite(length) or length == 0.0:
            raise CloudError(f"plane normal must be a finite non-zero vector, got {normal}")
        object.__setattr__(self, "normal", normal / length)
        object.__setattr__(self, "offset", float(self.offset) / length)

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Signed distance of each point from the plane (positive above the table)."""
        return np.asarray(points, dtype=np.float64) @ self.normal + self.offset

    def project(self, points: np.ndarray) -> np.ndarray:
        """Orthogonal projection of points onto the plane."""
        points = np.asarray(points, dtype=np.float64)
        return points - np.outer(self.distance(points), self.normal)

    def basis(self) -> np.ndarray:
        """A right-handed ``3 x 3`` rotation whose columns are ``(u, v, normal)``:
        ``u, v`` span the plane. Deterministic for a given normal."""
        n = self.normal
        helper = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        u = np.cross(helper, n)
        u /= np.linalg.norm(u)
        v = np.cross(n, u)
        return np.column_stack([u, v, n])

    # Alias matching ARCHITECTURE.md's name for the type.
    @property
    def coefficients(self) -> np.ndarray:
        """``(a, b, c, d)`` of ``a x + b y + c z + d = 0``."""
        return np.append(self.normal, self.offset)


Plane = TablePlane


@dataclass(frozen=True, eq=False)
class OrientedBox:
    """An oriented bounding box: ``rotation`` columns are the box axes (x, y, z) in the
    cloud frame, ``extent`` the full side lengths along them, ``center`` its centre."""

    center: np.ndarray
    rotation: np.ndarray
    extent: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", np.asarray(self.center, dtype=np.float64).reshape(3))
        object.__setattr__(self, "rotation", np.asarray(self.rotation, dtype=np.float64).reshape(3, 3))
        object.__setattr__(self, "extent", np.asarray(self.extent, dtype=np.float64).reshape(3))

    @property
    def transform(self) -> np.ndarray:
        """``T_cloud_box``: 4 x 4 homogeneous transform from box to cloud coordinates."""
        t = np.eye(4)
        t[:3, :3] = self.rotation
        t[:3, 3] = self.center
        return t

    def corners(self) -> np.ndarray:
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
        return self.center + (signs * (self.extent / 2)) @ self.rotation.T

    def contains(self, points: np.ndarray, tol: float = 1e-9) -> np.ndarray:
        local = (np.asarray(points, dtype=np.float64) - self.center) @ self.rotation
        return np.all(np.abs(local) <= self.extent / 2 + tol, axis=1)

    def to_dict(self) -> dict:
        return {"center": self.center.tolist(), "rotation": self.rotation.tolist(),
                "extent": self.extent.tolist()}


@dataclass(frozen=True, eq=False)
class ObjectCandidate:
    """One cluster found above the table.

    ``cloud`` holds the object's points (with colours and image indices when the scene
    had them); ``box`` is oriented with its z along the table normal; ``kept`` is False
    when a detection constraint rejected it, with the reason in ``reject_reason``.
    """

    cloud: PointCloud
    centroid: np.ndarray
    box: OrientedBox
    cluster_id: int
    track_id: int | None = None
    kept: bool = True
    reject_reason: str | None = None

    @property
    def points(self) -> np.ndarray:
        return self.cloud.points

    @property
    def colors(self) -> np.ndarray | None:
        return self.cloud.colors

    @property
    def main_axis(self) -> np.ndarray:
        return self.box.rotation[:, 0]

    def to_dict(self) -> dict:
        return {"id": self.cluster_id, "track_id": self.track_id,
                "point_count": len(self.cloud), "centroid": self.centroid.tolist(),
                "bounding_box": self.box.to_dict(), "kept": self.kept,
                "reject_reason": self.reject_reason}


@dataclass(frozen=True, eq=False)
class TableScene:
    """What the detection stage found: the table, its hull, the objects on it.

    ``table_cloud`` may be given as a function of no arguments returning the cloud:
    it is then called on first access, once. :func:`graspling.perception.detect_objects`
    does so for the table's full-resolution points (a hundred thousand or more in a
    Kinect frame, which describing the objects never looks at).
    """

    plane: TablePlane
    _table_cloud: PointCloud | Callable[[], PointCloud]  # the table's inlier points
    hull: np.ndarray                 # (M, 3) hull vertices on the plane, in order
    candidates: tuple[ObjectCandidate, ...] = field(default_factory=tuple)
    cloud: PointCloud | None = None  # the preprocessed cloud the scene was found in

    @property
    def table_cloud(self) -> PointCloud:
        """The table's inlier points."""
        if not isinstance(self._table_cloud, PointCloud):
            object.__setattr__(self, "_table_cloud", self._table_cloud())
        return self._table_cloud

    @property
    def objects(self) -> tuple[ObjectCandidate, ...]:
        """The candidates that passed every detection constraint."""
        return tuple(c for c in self.candidates if c.kept)

    @property
    def rejected(self) -> tuple[ObjectCandidate, ...]:
        return tuple(c for c in self.candidates if not c.kept)


@dataclass(frozen=True, eq=False)
class ObjectView:
    """An object's description: its visual-word histogram (length N of the dictionary),
    optionally its spin images and colour histogram, and where it came from."""

    histogram: np.ndarray
    candidate: ObjectCandidate | None = None
    spin_images: np.ndarray | None = None
    keypoints: np.ndarray | None = None
    color_histogram: np.ndarray | None = None
    track_id: int | None = None
    is_key_view: bool = True
