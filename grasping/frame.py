"""The object-centric frame of Sect. 7 and small rotation helpers.

z is the table normal; x is the axis of largest variance of the object's points
projected on the table (PCA), its sign chosen to point away from the arm's base;
y = z x x. The box is the bounding box of the points along these axes and its
centre is the frame's origin (the proxy for the centre of mass of a partly seen
object).
"""

from __future__ import annotations

import numpy as np

from graspling.errors import CloudError
from .types import ObjectFrame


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
    return axis / np.linalg.norm(axis)


def _plane_basis(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    helper = np.array([1.0, 0.0, 0.0]) if abs(normal[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(helper, normal)
    u /= np.linalg.norm(u)
    return u, np.cross(normal, u)


def object_frame(points: np.ndarray, normal: np.ndarray, table_offset: float | None,
                 arm_base: np.ndarray, box_to_table: bool = True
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

    Returns
    -------
    frame, local
        :class:`ObjectFrame` (``T_world_object``, box ``extent``) and the ``(N, 3)``
        points in object coordinates (box centred on the origin).
    """
    z = normal
    x = horizontal_pca_axis(points, z)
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
