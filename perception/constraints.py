"""Detection constraints of Eq. 2 of the Naive Bayes paper,

    psi_detection = C_table & C_track & C_size & ~(C_instructor | C_robot | C_edge).

``C_table`` is the prism (points above the table), ``C_robot`` the robot-body
filter of preprocessing, ``C_track`` the tracker's key-view rule
(:mod:`graspling.perception.tracking`). This module holds the two geometric ones a cluster
can fail on its own: ``C_size`` (the object is of a size the arm can handle) and
``C_edge`` (the object is too close to the table's border, so probably cut off or
hanging over it). Every rejected cluster records which constraint failed and by how
much. The scene has no instructor model, so ``C_instructor`` is not evaluated.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from graspling.config import StageConfig, require_non_negative, require_range
from graspling.errors import InvalidConfig
from .prism import TableHull
from .types import OrientedBox


@dataclasses.dataclass(frozen=True)
class ConstraintConfig(StageConfig):
    """``C_size``: the largest side of the object's box must lie in
    ``[min_size, max_size]`` metres; ``C_edge``: every point's projection must be at
    least ``edge_margin`` metres inside the table hull. ``edge_margin = 0`` turns
    ``C_edge`` off.

    ``image_margin``: in an organised cloud the image tells what the hull cannot,
    whether an object near the hull's border is cut off. An object within
    ``edge_margin`` of the border is then rejected only when one of its pixels lies
    within ``image_margin`` pixels of the image's border (the view cuts it off) or one
    of its points lies beyond the hull (it hangs over the table's edge); an object
    seen whole, inside the table, is kept however near the border it stands. None
    judges by the hull alone, also in an organised cloud."""

    min_size: float = 0.02
    max_size: float = 0.5
    edge_margin: float = 0.02
    image_margin: int | None = 2

    def validate(self) -> None:
        require_non_negative("ConstraintConfig", min_size=self.min_size,
                             edge_margin=self.edge_margin)
        require_range("ConstraintConfig", "size", self.min_size, self.max_size)
        if self.image_margin is not None and (
                isinstance(self.image_margin, bool) or not isinstance(self.image_margin, int)
                or self.image_margin < 0):
            raise InvalidConfig(f"ConstraintConfig.image_margin must be None or a non-negative "
                                f"number of pixels, got {self.image_margin!r}")


def check_size(box: OrientedBox, config: ConstraintConfig) -> str | None:
    """``None`` when ``C_size`` holds, else why it does not."""
    largest = float(box.extent.max())
    if largest < config.min_size:
        return f"C_size: largest side {largest:.3f} m < min_size {config.min_size} m"
    if largest > config.max_size:
        return f"C_size: largest side {largest:.3f} m > max_size {config.max_size} m"
    return None


def check_edge(points: np.ndarray, hull: TableHull, config: ConstraintConfig,
               pixels: np.ndarray | None = None,
               grid_shape: tuple[int, int] | None = None) -> str | None:
    """``None`` when the object keeps ``edge_margin`` from the hull border (so
    ``C_edge`` is false), else why it is rejected. ``pixels`` (flat indices into an
    image of ``grid_shape``) are the object's pixels in an organised cloud: there an
    object near the border is judged by ``image_margin`` (see
    :class:`ConstraintConfig`)."""
    if config.edge_margin <= 0 or len(points) == 0:
        return None
    closest = float(hull.border_distance(hull.to_plane_frame(points)[:, :2]).min())
    if closest >= config.edge_margin:
        return None
    if config.image_margin is not None and pixels is not None and grid_shape is not None \
            and len(pixels) and closest >= 0.0:
        h, w = grid_shape
        rows, cols = np.divmod(np.asarray(pixels, dtype=np.int64), w)
        border = int(min(rows.min(), cols.min(), h - 1 - rows.max(), w - 1 - cols.max()))
        if border >= config.image_margin:
            return None             # seen whole, inside the table
        return (f"C_edge: {closest:.3f} m from the table edge < edge_margin "
                f"{config.edge_margin} m, and {border} px from the image border < "
                f"image_margin {config.image_margin} px")
    return f"C_edge: {closest:.3f} m from the table edge < edge_margin {config.edge_margin} m"
