"""The polygonal prism above the table: the 2D convex hull of the table inliers in
the plane's frame, and the points whose projection falls inside it at a height in
``[min_height, max_height]`` above the plane (PCL's ``ExtractPolygonalPrismData``)."""

from __future__ import annotations

import dataclasses

import numpy as np

from graspling.config import StageConfig, require_non_negative, require_range
from graspling.errors import NoTableFound
from .types import TablePlane


@dataclasses.dataclass(frozen=True)
class PrismConfig(StageConfig):
    """Heights (m) above the table between which points belong to objects."""

    min_height: float = 0.01
    max_height: float = 0.5

    def validate(self) -> None:
        require_non_negative("PrismConfig", min_height=self.min_height)
        require_range("PrismConfig", "height", self.min_height, self.max_height)


@dataclasses.dataclass(frozen=True, eq=False)
class TableHull:
    """The table's convex hull in the plane frame.

    ``origin`` is a point on the plane, ``basis`` the plane's ``(u, v, normal)``
    rotation; ``vertices_2d`` the hull corners (counter-clockwise) in ``(u, v)``;
    ``equations`` rows ``(a, b, c)`` with ``a u + b v + c <= 0`` inside and ``(a, b)``
    unit length, so ``-(a u + b v + c)`` is the distance to that edge's line.
    """

    plane: TablePlane
    origin: np.ndarray
    basis: np.ndarray
    vertices_2d: np.ndarray
    equations: np.ndarray

    def to_plane_frame(self, points: np.ndarray) -> np.ndarray:
        """``(u, v, height)`` of each point in the plane frame."""
        return (np.asarray(points, dtype=np.float64) - self.origin) @ self.basis

    @property
    def vertices(self) -> np.ndarray:
        """Hull corners in the cloud frame (on the plane), in order."""
        return self.origin + self.vertices_2d @ self.basis[:, :2].T

    def border_distance(self, uv: np.ndarray) -> np.ndarray:
        """Signed distance from each 2D point to the hull border (positive inside).

        For a convex polygon the distance of an inside point to the border is the
        smallest distance to the lines of its edges."""
        uv = np.asarray(uv, dtype=np.float64)
        return -(uv @ self.equations[:, :2].T + self.equations[:, 2]).max(axis=1)

    def contains(self, uv: np.ndarray) -> np.ndarray:
        return self.border_distance(uv) >= 0.0


def table_hull(plane: TablePlane, table_points: np.ndarray) -> TableHull:
    """Convex hull of the table inliers projected onto the plane.

    Raises
    ------
    NoTableFound
        Fewer than three inliers, or all of them on a line.
    """
    from scipy.spatial import ConvexHull, QhullError

    table_points = np.asarray(table_points, dtype=np.float64)
    if len(table_points) < 3:
        raise NoTableFound(f"table has {len(table_points)} inliers; a hull needs 3")
    basis = plane.basis()
    origin = plane.project(table_points.mean(axis=0, keepdims=True))[0]
    uv = (table_points - origin) @ basis[:, :2]
    try:
        hull = ConvexHull(uv)
    except QhullError as exc:
        raise NoTableFound(f"table inliers are degenerate (collinear): {exc}") from exc
    return TableHull(plane, origin, basis, uv[hull.vertices], hull.equations.copy())


def prism_mask(points: np.ndarray, hull: TableHull, config: PrismConfig | None = None) -> np.ndarray:
    """Points above the table hull at a height in ``[min_height, max_height]``."""
    config = config or PrismConfig()
    local = hull.to_plane_frame(points)
    height = local[:, 2]
    mask = (height >= config.min_height) & (height <= config.max_height)
    idx = np.flatnonzero(mask)
    mask[idx] = hull.contains(local[idx, :2])
    return mask
