"""The polygonal prism above the table: the 2D convex hull of the table inliers in
the plane's frame, and the points whose projection falls inside it at a height in
``[min_height, max_height]`` above the plane (PCL's ``ExtractPolygonalPrismData``)."""

from __future__ import annotations

import dataclasses

import numpy as np

from graspling.config import StageConfig, require_non_negative, require_positive, require_range
from graspling.errors import InvalidConfig, NoTableFound
from .types import TablePlane


@dataclasses.dataclass(frozen=True)
class PrismConfig(StageConfig):
    """Heights (m) above the table between which points belong to objects.

    ``bottom_height`` and ``bottom_min_cells``: an island of the table band's points
    standing on average at least ``bottom_height`` above the plane, of at least
    ``bottom_min_cells`` voxel cells, is a container's bottom seen through its
    opening, and the Euclidean clusters around it one object
    (:mod:`graspling.perception.bottoms`; the convex segmentation keeps a container
    whole by its own rules, and gives such a bottom to the segment whose walls enclose
    it when no other segment touches it); ``bottom_height=None`` turns this off, and so does a
    ``min_height`` at or below it (the prism then keeps such bottoms itself).
    3 mm is about twice the RMS height of a 1 cm voxel on the real mOSD tables
    (1.7 mm, ``scripts/table_plane_noise.py``): a noisy voxel is raised now and then,
    a patch of them three cells wide is not (the bowls' bottoms here stand 5 mm up);
    9 cells is a bottom 3.4 cm across. ``bottom_reach``: how far from the bottom (in
    the plane) the clusters it joins may lie on the camera's side (the cloud is in
    the sensor's frame); the near wall hides a strip of the bottom, so it is wider
    than the clustering tolerance, which holds on the other sides.
    """

    min_height: float = 0.01
    max_height: float = 0.5
    bottom_height: float | None = 0.003
    bottom_min_cells: int = 9
    bottom_reach: float = 0.04

    def validate(self) -> None:
        require_non_negative("PrismConfig", min_height=self.min_height)
        require_range("PrismConfig", "height", self.min_height, self.max_height)
        if self.bottom_height is not None:
            require_positive("PrismConfig", bottom_height=self.bottom_height,
                             bottom_reach=self.bottom_reach)
        if (isinstance(self.bottom_min_cells, bool) or not isinstance(self.bottom_min_cells, int)
                or self.bottom_min_cells < 1):
            raise InvalidConfig(f"PrismConfig.bottom_min_cells must be a positive int, got "
                                f"{self.bottom_min_cells!r}")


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
    outer = uv[_outside_extreme_octagon(uv)]
    if len(outer) < 3:
        outer = uv
    try:
        hull = ConvexHull(outer)
    except QhullError as exc:
        raise NoTableFound(f"table inliers are degenerate (collinear): {exc}") from exc
    return TableHull(plane, origin, basis, outer[hull.vertices], hull.equations.copy())


#: how far inside the octagon of extreme points (m) a point must lie to be left out
_OCTAGON_MARGIN = 1e-9


def _outside_extreme_octagon(uv: np.ndarray) -> np.ndarray:
    """Indices of the points that may be vertices of the convex hull of ``uv``: all but
    those strictly inside the octagon of the extreme points in eight directions
    (Akl and Toussaint's filter). The octagon's corners are points of ``uv``, so what
    lies inside it is inside the hull, and the hull of the rest is the same polygon;
    qhull then works on a few hundred points instead of the table's ten thousand (the
    tests check that vertices and edge equations come out the same)."""
    if len(uv) < 9:
        return np.arange(len(uv))
    u, v = uv[:, 0], uv[:, 1]
    # the extreme point in the directions 0, 45, ..., 315 degrees: counter-clockwise
    corners = uv[[np.argmax(u), np.argmax(u + v), np.argmax(v), np.argmax(v - u),
                  np.argmin(u), np.argmin(u + v), np.argmin(v), np.argmax(u - v)]]
    inside = np.ones(len(uv), dtype=bool)
    edges = 0
    for a, b in zip(corners, np.roll(corners, -1, axis=0)):
        length = float(np.hypot(*(b - a)))
        if length == 0.0:  # two directions share a corner
            continue
        edges += 1
        inside &= (b[0] - a[0]) * (v - a[1]) - (b[1] - a[1]) * (u - a[0]) > _OCTAGON_MARGIN * length
    if edges < 3:
        return np.arange(len(uv))
    return np.flatnonzero(~inside)


def prism_mask(points: np.ndarray, hull: TableHull, config: PrismConfig | None = None) -> np.ndarray:
    """Points above the table hull at a height in ``[min_height, max_height]``."""
    config = config or PrismConfig()
    local = hull.to_plane_frame(points)
    height = local[:, 2]
    mask = (height >= config.min_height) & (height <= config.max_height)
    idx = np.flatnonzero(mask)
    mask[idx] = hull.contains(local[idx, :2])
    return mask
