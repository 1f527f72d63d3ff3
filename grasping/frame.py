"""The object-centric frame of Sect. 7 and small rotation helpers.

z is the table normal; x is the axis of largest variance of the object's points
projected on the table (PCA, the paper's) or the long side of the smallest-area
rectangle around that projection, its sign chosen to point away from the arm's
base; y = z x x. The box is the bounding box of the points along these axes and its
centre is the frame's origin (the paper's proxy for the centre of mass of a partly
seen object; :attr:`graspling.grasping.GraspConfig.mass_centre` offers the seen
solid's centroid instead).
"""

from __future__ import annotations

import cv2
import numpy as np

from graspling.errors import CloudError, InvalidInput
from .types import ObjectFrame

BOX_AXES = ("pca", "min_area", "auto")
#: :func:`min_area_axis` finds the hull of at most about this many of the points
HULL_POINTS = 4096
#: ``box_axis="min_area"`` keeps the rectangle's axis when the hull fills at least this
#: share of it: a box's footprint fills it (seen books 0.98-0.99, lying remotes and
#: markers 0.90-0.95), a round one does not (a disc pi / 4, plates and bowls seen from
#: above 0.79-0.80, a mug 0.77-0.83, a bottle with rounded corners 0.69-0.86;
#: ``scripts/footprint_fill.py``)
BOX_FILL = 0.9
#: ``box_axis="auto"`` takes the rectangle's axis only where PCA's is undetermined:
#: when the projected points' smaller variance is at least this share of the larger
#: one. A rectangle's variances are in the ratio of its sides squared, so 0.5 is a
#: footprint less than 1.41 times as long as it is wide (a 7 cm cube 1.0, a
#: 9 x 6 cm box 0.44, a lying marker under 0.05); for a square footprint the
#: eigenvector is an accident of the view and the box comes out up to 1.41 times too
#: wide, for a long one it already lies along the sides
SQUARE_VARIANCE_RATIO = 0.5


def as_table_normal(table_plane) -> tuple[np.ndarray, float | None]:
    """The unit table normal and, when known, the plane offset (``n . p + d = 0``).

    Accepts a :class:`graspling.perception.TablePlane` (anything with ``normal`` and
    ``offset``) or a plain 3-vector normal (offset unknown).
    """
    if hasattr(table_plane, "normal"):
        normal = np.asarray(table_plane.normal, dtype=np.float64).reshape(-1)
        offset = getattr(table_plane, "offset", None)
        offset = None if offset is None else float(offset)
    else:
        normal = np.asarray(table_plane, dtype=np.float64).reshape(-1)
        offset = None
    if normal.shape != (3,):
        raise CloudError(f"table normal must be a 3-vector, got shape {normal.shape}")
    length = float(np.linalg.norm(normal))
    if not np.isfinite(length) or length < 1e-12:
        raise CloudError(f"table normal must be finite and non-zero, got {normal}")
    if offset is not None and not np.isfinite(offset):
        raise CloudError(f"table plane offset must be finite, got {offset}")
    return normal / length, None if offset is None else offset / length


def horizontal_pca_axis(points: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """Unit axis of largest variance of ``points`` projected on the plane of ``normal``.

    Deterministic for isotropic clouds: the eigen solver's first vector is used,
    which for a (near) zero or round covariance is a fixed in-plane direction.
    """
    return _horizontal_pca(points, normal)[0]


def _horizontal_pca(points: np.ndarray, normal: np.ndarray) -> tuple[np.ndarray, float]:
    """:func:`horizontal_pca_axis` and the ratio of the smaller variance to the
    larger (1 for a square or round footprint, 0 for points on a line)."""
    u, v = _plane_basis(normal)
    # the 3 x 3 covariance projected on the plane equals the covariance of the
    # projected points, and costs one pass over the cloud
    columns = np.ascontiguousarray(points.T)
    centred = columns - columns.mean(axis=1, keepdims=True)
    basis = np.column_stack([u, v])
    cov = basis.T @ (centred @ centred.T) @ basis / max(len(points), 1)
    eigenvalues, eigenvectors = np.linalg.eigh(cov)  # ascending
    major = eigenvectors[:, int(np.argmax(eigenvalues))]
    axis = major[0] * u + major[1] * v
    ratio = float(eigenvalues[0] / eigenvalues[1]) if eigenvalues[1] > 0.0 else 1.0
    return axis / np.linalg.norm(axis), ratio


def min_area_axis(points: np.ndarray, normal: np.ndarray, min_fill: float = 0.0) -> np.ndarray:
    """Unit direction of the long side of the smallest-area rectangle that holds
    ``points`` projected on the plane of ``normal``.

    PCA's axis turns towards the sides a camera sees of a box: two faces of a
    lying book seen at 60 degrees tilt it by a few degrees, and a 12 cm book then
    measures 12.4 cm across. The smallest rectangle around the convex hull has a
    side on one hull edge (Freeman and Shapira, 1975); OpenCV's rotating calipers
    (``cv2.minAreaRect``) find it, and a box's faces are found whichever of them
    the camera sees. The hull of a cloud of more than :data:`HULL_POINTS` points
    comes from every k-th point and the extreme points in 16 directions: the exact
    hull when its vertices are among those, else one that misses only what the
    stride skipped between them. Falls back to :func:`horizontal_pca_axis` for
    fewer than three points or points on a line, and when the hull fills less
    than ``min_fill`` of the rectangle: only a box's footprint has faces along the
    rectangle's sides, while a round one (a plate fills pi / 4 of it) has none and
    its rectangle turns with a few points of a partial view.

    Examples
    --------
    >>> import numpy as np
    >>> angle = np.radians(30.0)
    >>> corners = np.array([[x, y, 0.0] for x in (-0.09, 0.09) for y in (-0.06, 0.06)])
    >>> turn = np.array([[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]])
    >>> axis = min_area_axis(corners @ turn.T, np.array([0.0, 0.0, 1.0]))
    >>> bool(abs(abs(axis @ [np.cos(angle), np.sin(angle), 0.0]) - 1.0) < 1e-9)
    True
    """
    rectangle = _min_area_rectangle(points, normal)
    if rectangle is None or rectangle[1] < min_fill:
        return horizontal_pca_axis(points, normal)
    return rectangle[0]


def footprint_fill(points: np.ndarray, normal: np.ndarray) -> float:
    """Share of its smallest-area rectangle that the hull of ``points``, projected on
    the plane of ``normal``, fills: 1 for a box's footprint, pi / 4 for a disc's
    (:data:`BOX_FILL` is the threshold of ``box_axis="min_area"``); 0 for points
    that span no area.

    >>> import numpy as np
    >>> angles = np.linspace(0.0, 2 * np.pi, 400, endpoint=False)
    >>> disc = np.column_stack([np.cos(angles), np.sin(angles), np.zeros(400)]) * 0.05
    >>> round(footprint_fill(disc, np.array([0.0, 0.0, 1.0])), 3)
    0.785
    """
    rectangle = _min_area_rectangle(points, normal)
    return 0.0 if rectangle is None else float(rectangle[1])


def _min_area_rectangle(points: np.ndarray, normal: np.ndarray) -> tuple[np.ndarray, float] | None:
    """The long side's unit direction of the smallest-area rectangle around the
    projected points and the share of it their hull fills, or None when they span
    no area (see :func:`min_area_axis`)."""
    u, v = _plane_basis(normal)
    # (2, N) rows: numpy reduces and takes the maximum along contiguous rows fastest;
    # the products are written out term by term: as matrix products of a few rows by
    # a long cloud they go to BLAS, whose threads then spin on the other core
    rows = np.ascontiguousarray(points.T)
    columns = np.stack([u[0] * rows[0] + u[1] * rows[1] + u[2] * rows[2],
                        v[0] * rows[0] + v[1] * rows[1] + v[2] * rows[2]])
    if columns.shape[1]:
        columns -= columns.mean(axis=1, keepdims=True)
    if columns.shape[1] > HULL_POINTS:
        # a dense cloud's hull from every k-th point and the extreme points in 16
        # directions: a thin part (a handle) keeps its tip, and the hull costs a fraction
        angles = np.arange(16) * (np.pi / 8)
        extremes = np.array([np.argmax(np.cos(angle) * columns[0] + np.sin(angle) * columns[1])
                             for angle in angles])
        stride = -(-columns.shape[1] // HULL_POINTS)
        columns = np.concatenate([columns[:, ::stride], columns[:, extremes]], axis=1)
    flat = columns.T
    hull, area = _hull(flat)
    if hull is None:
        return None
    # OpenCV's rotating calipers find the rectangle in O(H log H); its float32 side is
    # then snapped to the hull edges it lies along, whose float64 spans decide
    corners = cv2.boxPoints(cv2.minAreaRect(hull.astype(np.float32))).astype(np.float64)
    guess = corners[1] - corners[0]
    if not np.linalg.norm(guess) > 0:
        guess = corners[2] - corners[1]
    guess /= np.linalg.norm(guess)
    edges = np.roll(hull, -1, axis=0) - hull
    lengths = np.linalg.norm(edges, axis=1)
    keep = lengths > 0
    sides = edges[keep] / lengths[keep, None]                       # (E, 2) unit edge directions
    # an edge along either side of the rectangle: |sin| or |cos| of its angle to the guess near 0
    off = np.minimum(np.abs(sides @ guess), np.abs(sides @ [-guess[1], guess[0]]))
    sides = sides[np.argsort(off)[:8]]
    along = hull @ sides.T                                          # (H, 8)
    across = hull @ np.column_stack([-sides[:, 1], sides[:, 0]]).T
    span_along = np.ptp(along, axis=0)
    span_across = np.ptp(across, axis=0)
    best = int(np.argmin(span_along * span_across))
    major = sides[best] if span_along[best] >= span_across[best] else \
        np.array([-sides[best, 1], sides[best, 0]])
    axis = major[0] * u + major[1] * v
    return axis / np.linalg.norm(axis), area / (span_along[best] * span_across[best])


def _hull(flat: np.ndarray) -> tuple[np.ndarray | None, float]:
    """Vertices of the convex hull of 2-D points (float64, in order) and its area, or
    None when the points span no area (fewer than three, all on a line)."""
    if len(flat) < 3:
        return None, 0.0
    index = cv2.convexHull(flat.astype(np.float32), returnPoints=False).reshape(-1)
    hull = flat[index]
    if len(hull) < 3:
        return None, 0.0
    area = 0.5 * abs(float(np.sum(hull[:, 0] * np.roll(hull[:, 1], -1)
                                  - np.roll(hull[:, 0], -1) * hull[:, 1])))
    scale = float(np.ptp(flat, axis=0).max())
    return (hull, area) if area > 1e-9 * scale * scale else (None, 0.0)


def _plane_basis(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    helper = np.array([1.0, 0.0, 0.0]) if abs(normal[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(helper, normal)
    u /= np.linalg.norm(u)
    return u, np.cross(normal, u)


def object_frame(points: np.ndarray, normal: np.ndarray, table_offset: float | None,
                 arm_base: np.ndarray, box_to_table: bool = True, box_axis: str = "pca"
                 ) -> tuple[ObjectFrame, np.ndarray]:
    """The object frame and the points expressed in it.

    Parameters
    ----------
    points
        ``(N, 3)`` finite world points of one object.
    normal
        Unit table normal (the frame's z).
    table_offset
        ``d`` of the table plane ``n . p + d = 0``, or None when unknown.
    arm_base
        World position of the arm's base; x points away from it (Sect. 7).
    box_to_table
        Extend the box down to the table when its offset is known.
    box_axis
        ``"pca"`` (Sect. 7): x along the largest variance of the projected points;
        ``"min_area"``: along the long side of their smallest-area rectangle
        (:func:`min_area_axis`) when their hull fills :data:`BOX_FILL` of it, else
        PCA's; ``"auto"``: PCA's, unless the footprint is nearly square (variance
        ratio at least :data:`SQUARE_VARIANCE_RATIO`), where PCA's axis is
        undetermined, then ``"min_area"``'s.

    Returns
    -------
    frame, local
        :class:`ObjectFrame` (``T_world_object``, box ``extent``) and the ``(N, 3)``
        points in object coordinates (box centred on the origin).
    """
    z = normal
    if box_axis not in BOX_AXES:
        raise InvalidInput(f"box_axis must be one of {BOX_AXES}, got {box_axis!r}")
    if box_axis == "min_area":
        x = min_area_axis(points, z, min_fill=BOX_FILL)
    else:
        x, ratio = _horizontal_pca(points, z)
        if box_axis == "auto" and ratio >= SQUARE_VARIANCE_RATIO:
            # min_area_axis's rule, without its fallback computing PCA's axis again
            rectangle = _min_area_rectangle(points, z)
            if rectangle is not None and rectangle[1] >= BOX_FILL:
                x = rectangle[0]
    # Sect. 7: the sign of x is ambiguous after PCA; it is set to point away from
    # the arm base. The radial direction is measured in the table plane.
    radial = np.ascontiguousarray(points.T).mean(axis=1) - arm_base
    radial = radial - (radial @ z) * z
    side = float(radial @ x)
    if side < 0.0 or (side == 0.0 and float(np.sum(x)) < 0.0):
        x = -x
    y = np.cross(z, x)
    rotation = np.column_stack([x, y, z])
    q_columns = rotation.T @ points.T       # (3, N): coordinates along x, y, z
    lo = q_columns.min(axis=1)              # reducing rows of a (3, N) array is the fast way
    hi = q_columns.max(axis=1)
    if box_to_table and table_offset is not None:
        # the table lies at n . p = -d; the object stands on it
        lo[2] = min(lo[2], -table_offset)
    centre_q = (lo + hi) / 2.0
    transform = np.eye(4)
    transform[:3, :3] = rotation
    transform[:3, 3] = rotation @ centre_q
    frame = ObjectFrame(T_world_object=transform, extent=hi - lo)
    return frame, (q_columns - centre_q[:, None]).T


def quaternion_from_matrix(rotation: np.ndarray) -> np.ndarray:
    """Unit quaternion ``(x, y, z, w)`` (pybullet's order) of a rotation matrix.

    Shepperd's method: branch on the largest of the trace and diagonal so the
    square root never takes a small argument. ``w >= 0`` for a unique answer.
    """
    m = np.asarray(rotation, dtype=np.float64)
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    if trace > max(m[0, 0], m[1, 1], m[2, 2]):
        s = 2.0 * np.sqrt(1.0 + trace)
        q = np.array([(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s,
                      (m[1, 0] - m[0, 1]) / s, 0.25 * s])
    elif m[0, 0] >= m[1, 1] and m[0, 0] >= m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = np.array([0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s,
                      (m[2, 1] - m[1, 2]) / s])
    elif m[1, 1] >= m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = np.array([(m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s,
                      (m[0, 2] - m[2, 0]) / s])
    else:
        s = 2.0 * np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = np.array([(m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s,
                      (m[1, 0] - m[0, 1]) / s])
    q /= np.linalg.norm(q)
    return -q if q[3] < 0 else q


def matrix_from_quaternion(quaternion: np.ndarray) -> np.ndarray:
    """Rotation matrix of a quaternion ``(x, y, z, w)``."""
    x, y, z, w = np.asarray(quaternion, dtype=np.float64) / np.linalg.norm(quaternion)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
