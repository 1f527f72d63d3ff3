"""Oriented bounding boxes of objects standing on a table: z along the table
normal, x along the direction of largest spread of the points projected onto the
table (PCA in the plane, as the grasp selection of the Naive Bayes paper, Sect. 7),
y completing a right-handed frame."""

from __future__ import annotations

import numpy as np

from . import _kernels
from .types import OrientedBox, TablePlane


def table_aligned_box(points: np.ndarray, plane: TablePlane) -> OrientedBox:
    """The box of ``points`` with z along ``plane.normal`` and x the main axis of their
    projection. The sign of x is fixed to have a non-negative component along the
    plane basis' first axis so that the same cloud always gives the same box."""
    return _box_and_mean(points, plane)[0]


def _box_and_mean(points: np.ndarray, plane: TablePlane) -> tuple[OrientedBox, np.ndarray]:
    """:func:`table_aligned_box` and the points' mean, from the same pass."""
    points = np.ascontiguousarray(points, dtype=np.float64)
    basis = np.ascontiguousarray(plane.basis())
    main = np.array([1.0, 0.0])
    mean = np.full(3, np.nan)
    if len(points):
        mean, scatter = _kernels.plane_spread(points, np.ascontiguousarray(basis[:, 0]),
                                              np.ascontiguousarray(basis[:, 1]))
        if len(points) >= 2 and scatter.any():
            _, vecs = np.linalg.eigh(scatter)
            main = vecs[:, -1]
    if main[0] < 0 or (main[0] == 0 and main[1] < 0):
        main = -main
    x_axis = basis[:, :2] @ main
    z_axis = plane.normal
    y_axis = np.cross(z_axis, x_axis)
    rotation = np.column_stack([x_axis, y_axis, z_axis])
    low, high = _kernels.rotated_bounds(points, rotation)
    center = rotation @ ((low + high) / 2)
    return OrientedBox(center, rotation, high - low), mean
