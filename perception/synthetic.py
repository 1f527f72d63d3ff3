"""A synthetic tabletop scene as a depth camera would see it, for tests and the demo.

A table (a thin box) with a few boxes and cylinders standing on it is ray-cast
with Open3D's ``RaycastingScene`` from a pinhole camera looking down at it. The
result is an organised cloud in the camera frame (x right, y down, z forward, as a
Kinect's), NaN where a ray hits nothing, with colours and mOSD-style labels
(1 = table, 20-29 = first object, 30-39 = second, ...). Everything is drawn from
one seed.

The surface samplers (:func:`box_surface`, :func:`cylinder_surface`,
:func:`plate_surface`) give object clouds of known size in the table frame
(table top at z = 0), for exercising the grasp planner without a renderer.
"""

from __future__ import annotations

import dataclasses
from typing import Sequence

import numpy as np

from graspling.errors import InvalidInput
from .types import PointCloud

TABLE_SIZE = (1.2, 0.8, 0.03)  # length (x), depth (y), thickness (m); table top at z = 0


@dataclasses.dataclass(frozen=True, eq=False)
class SceneObject:
    """One object of a synthetic scene, in the world frame (table top is z = 0)."""

    shape: str               # "box" or "cylinder"
    center: np.ndarray       # centre of the footprint on the table
    size: np.ndarray         # box: (sx, sy, sz); cylinder: (2 r, 2 r, height)
    yaw: float
    color: np.ndarray
    label: int


@dataclasses.dataclass(frozen=True, eq=False)
class SyntheticScene:
    """An organised cloud, the up direction in its frame, the camera pose
    ``T_world_camera`` and the objects placed."""

    cloud: PointCloud
    up: np.ndarray
    T_world_camera: np.ndarray
    objects: tuple[SceneObject, ...]


def _look_at(eye: np.ndarray, target: np.ndarray) -> np.ndarray:
    forward = target - eye
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, np.array([0.0, 0.0, 1.0]))
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    pose = np.eye(4)
    pose[:3, :3] = np.column_stack([right, down, forward])  # camera x, y, z in world
    pose[:3, 3] = eye
    return pose


def _place_objects(rng: np.random.Generator, n_objects: int) -> list[SceneObject]:
    # sizes are kept large enough for PCL's minimum cluster of 100 one-centimetre voxels
    palette = np.array([[0.85, 0.15, 0.1], [0.1, 0.55, 0.2], [0.15, 0.3, 0.85],
                        [0.9, 0.75, 0.1], [0.6, 0.2, 0.7], [0.1, 0.7, 0.75],
                        [0.95, 0.5, 0.1], [0.4, 0.4, 0.4]])
    placed: list[SceneObject] = []
    half_x, half_y = TABLE_SIZE[0] / 2 - 0.12, TABLE_SIZE[1] / 2 - 0.12
    for attempt in range(400):
        if len(placed) == n_objects:
            break
        shape = "box" if rng.random() < 0.5 else "cylinder"
        if shape == "box":
            size = np.array([rng.uniform(0.06, 0.14), rng.uniform(0.05, 0.1), rng.uniform(0.1, 0.22)])
        else:
            d = rng.uniform(0.06, 0.1)
            size = np.array([d, d, rng.uniform(0.12, 0.22)])
        center = np.array([rng.uniform(-half_x, half_x), rng.uniform(-half_y, half_y)])
        radius = np.linalg.norm(size[:2]) / 2
        if any(np.linalg.norm(center - o.center[:2]) < radius + np.linalg.norm(o.size[:2]) / 2 + 0.06
               for o in placed):
            continue
        k = len(placed)
        placed.append(SceneObject(shape, np.array([center[0], center[1], 0.0]), size,
                                  float(rng.uniform(0, np.pi)), palette[k % len(palette)],
                                  label=10 * (k + 2)))
    if len(placed) < n_objects:
        raise InvalidInput(f"cannot place {n_objects} objects apart on the table")
    return placed


def tabletop_scene(seed: int = 0, n_objects: int = 3, image_size: tuple[int, int] = (320, 240),
                   noise: float = 0.001, camera_height: float = 0.7,
                   camera_distance: float = 0.85,
                   objects: Sequence[SceneObject] | None = None) -> SyntheticScene:
    """Render a table with ``n_objects`` boxes/cylinders into an organised cloud.

    Parameters
    ----------
    seed : int
        Draws the objects' shapes, sizes, poses and the depth noise.
    n_objects : int
        0..8 objects.
    image_size : (width, height)
        Of the virtual camera (focal length scaled from a Kinect's 525 px at 640).
    noise : float
        Standard deviation (m) of the depth noise at 1 m, growing with the square
        of the depth as a structured-light sensor's does.
    camera_height, camera_distance : float
        Camera above the table top and behind the table centre (m).
    objects : sequence of SceneObject, optional
        Render these objects instead of drawing ``n_objects`` new ones (say, those
        of an earlier scene, one of them moved: a second frame of the same table).

    Examples
    --------
    >>> scene = tabletop_scene(seed=3, n_objects=2, image_size=(64, 48))
    >>> scene.cloud.grid_shape, sorted(set(scene.cloud.labels.tolist()) - {0})
    ((48, 64), [1, 20, 30])
    """
    import open3d as o3d

    if not 0 <= n_objects <= 8:
        raise InvalidInput(f"n_objects must lie in 0..8, got {n_objects}")
    width, height = (int(v) for v in image_size)
    if width < 4 or height < 4:
        raise InvalidInput(f"image_size too small: {image_size}")
    rng = np.random.default_rng(seed)
    placed = _place_objects(rng, n_objects) if objects is None else list(objects)
    objects = tuple(placed)

    scene = o3d.t.geometry.RaycastingScene()
    tx, ty, tz = TABLE_SIZE
    table = o3d.geometry.TriangleMesh.create_box(tx, ty, tz)
    table.translate((-tx / 2, -ty / 2, -tz))
    meshes = [(table, 1, np.array([0.55, 0.4, 0.25]))]
    for obj in objects:
        if obj.shape == "box":
            mesh = o3d.geometry.TriangleMesh.create_box(*obj.size)
            mesh.translate(-obj.size / 2 + np.array([0, 0, obj.size[2] / 2]))
        else:
            mesh = o3d.geometry.TriangleMesh.create_cylinder(obj.size[0] / 2, obj.size[2], resolution=40)
            mesh.translate((0, 0, obj.size[2] / 2))
        rot = o3d.geometry.get_rotation_matrix_from_xyz((0.0, 0.0, obj.yaw))
        mesh.rotate(rot, center=(0, 0, 0))
        mesh.translate(obj.center)
        meshes.append((mesh, obj.label, obj.color))
    geometry_label = []
    geometry_color = []
    for mesh, label, color in meshes:
        scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(mesh))
        geometry_label.append(label)
        geometry_color.append(color)

    eye = np.array([0.0, -camera_distance, camera_height])
    pose = _look_at(eye, np.array([0.0, 0.0, 0.0]))
    focal = 525.0 * width / 640.0
    u, v = np.meshgrid(np.arange(width) + 0.5, np.arange(height) + 0.5)
    dirs_cam = np.stack([(u - width / 2) / focal, (v - height / 2) / focal, np.ones_like(u)], -1)
    dirs_cam = dirs_cam.reshape(-1, 3)
    dirs_world = dirs_cam @ pose[:3, :3].T
    rays = np.hstack([np.broadcast_to(eye, dirs_world.shape), dirs_world]).astype(np.float32)
    hit = scene.cast_rays(o3d.core.Tensor(rays))
    t_hit = hit["t_hit"].numpy().astype(np.float64)
    geom = hit["geometry_ids"].numpy().astype(np.int64)
    valid = np.isfinite(t_hit)
    depth = np.where(valid, t_hit, np.nan)            # z in the camera frame, since dirs_cam.z == 1
    depth = depth + rng.normal(size=depth.shape) * noise * depth ** 2
    points = dirs_cam * depth[:, None]
    labels = np.zeros(len(points), dtype=np.int64)
    colors = np.zeros((len(points), 3))
    lab_arr, col_arr = np.array(geometry_label), np.array(geometry_color)
    labels[valid] = lab_arr[geom[valid]]
    shade = rng.uniform(0.9, 1.0, size=(int(valid.sum()), 1))
    colors[valid] = np.clip(col_arr[geom[valid]] * shade, 0, 1)
    up = pose[:3, :3].T @ np.array([0.0, 0.0, 1.0])
    cloud = PointCloud(points, colors, labels=labels, grid_shape=(height, width))
    return SyntheticScene(cloud, up, pose, objects)


def moved(obj: SceneObject, shift=(0.0, 0.0), turn: float = 0.0) -> SceneObject:
    """The same object shifted on the table (m, world x/y) and turned about the
    vertical (radians)."""
    center = obj.center + np.array([shift[0], shift[1], 0.0])
    return dataclasses.replace(obj, center=center, yaw=obj.yaw + float(turn))


# --- object surfaces of known size, standing on the table (z = 0) -----------------
def _place(local: np.ndarray, xy=(0.5, 0.0), yaw=0.0, z0=0.0) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    rotation = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return local @ rotation.T + np.array([xy[0], xy[1], z0])


def box_surface(size, n=3000, xy=(0.5, 0.0), yaw=0.0, rng=None, bottom=False) -> np.ndarray:
    """Points on the faces of a box of ``size`` (x, y, z) standing on z = 0.

    The bottom face is left out (the table hides it) unless ``bottom``.
    """
    rng = np.random.default_rng(0) if rng is None else rng
    sx, sy, sz = size
    faces = [(0, -1), (0, 1), (1, -1), (1, 1), (2, 1)] + ([(2, -1)] if bottom else [])
    areas = np.array([{0: sy * sz, 1: sx * sz, 2: sx * sy}[axis] for axis, _ in faces])
    counts = rng.multinomial(n, areas / areas.sum())
    half = np.array(size) / 2.0
    chunks = []
    for (axis, sign), count in zip(faces, counts):
        p = rng.uniform(-half, half, size=(count, 3))
        p[:, axis] = sign * half[axis]
        chunks.append(p)
    local = np.concatenate(chunks)
    local[:, 2] += half[2]
    return _place(local, xy, yaw)


def cylinder_surface(radius, height, n=3000, xy=(0.5, 0.0), rng=None, top=True) -> np.ndarray:
    """Points on the side (and top) of an upright cylinder standing on z = 0."""
    rng = np.random.default_rng(0) if rng is None else rng
    side_area = 2 * np.pi * radius * height
    top_area = np.pi * radius ** 2 if top else 0.0
    n_top = int(round(n * top_area / (side_area + top_area)))
    t = rng.uniform(0, 2 * np.pi, n - n_top)
    side = np.column_stack([radius * np.cos(t), radius * np.sin(t),
                            rng.uniform(0, height, n - n_top)])
    r = radius * np.sqrt(rng.uniform(0, 1, n_top))
    t = rng.uniform(0, 2 * np.pi, n_top)
    cap = np.column_stack([r * np.cos(t), r * np.sin(t), np.full(n_top, height)])
    return _place(np.concatenate([side, cap]), xy)


def lying_cylinder_surface(radius, length, n=3000, xy=(0.5, 0.0), yaw=0.0, rng=None
                           ) -> np.ndarray:
    """Points on the round side of a cylinder lying on z = 0 along x (turned by
    ``yaw``): a marker or a pen on the table."""
    rng = np.random.default_rng(0) if rng is None else rng
    t = rng.uniform(0, 2 * np.pi, n)
    local = np.column_stack([rng.uniform(-length / 2, length / 2, n), radius * np.cos(t),
                             radius + radius * np.sin(t)])
    return _place(local, xy, yaw)


def plate_surface(radius, height, n=3000, xy=(0.5, 0.0), rng=None) -> np.ndarray:
    """A plate: a shallow disc of ``radius`` whose rim rises to ``height``."""
    rng = np.random.default_rng(0) if rng is None else rng
    r = radius * np.sqrt(rng.uniform(0, 1, n))
    t = rng.uniform(0, 2 * np.pi, n)
    # flat well in the inner 70 %, rim rising linearly to the full height
    z = np.where(r < 0.7 * radius, 0.2 * height,
                 0.2 * height + 0.8 * height * (r - 0.7 * radius) / (0.3 * radius))
    return _place(np.column_stack([r * np.cos(t), r * np.sin(t), z]), xy)


def bowl_surface(radius, height, bottom_radius=None, wall=0.004, n=4000, xy=(0.5, 0.0),
                 rng=None) -> np.ndarray:
    """An open bowl standing on z = 0: a wall of ``wall`` thickness flaring from
    ``bottom_radius`` (default half the rim's) at the foot to ``radius`` at the rim
    ``height`` up, its outer face and its inside (wall and floor, ``wall`` above the
    table) as a camera above would see them."""
    rng = np.random.default_rng(0) if rng is None else rng
    bottom = 0.5 * radius if bottom_radius is None else float(bottom_radius)
    n_floor = n // 6
    n_wall = (n - n_floor) // 2
    t = rng.uniform(0, 2 * np.pi, 2 * n_wall)
    h = rng.uniform(0.0, 1.0, 2 * n_wall)
    r = bottom + (radius - bottom) * h
    # the outer face, then the inner one a wall's thickness in (and up, at the floor)
    r = np.where(np.arange(2 * n_wall) < n_wall, r, r - wall)
    z = np.where(np.arange(2 * n_wall) < n_wall, h * height, wall + h * (height - wall))
    walls = np.column_stack([r * np.cos(t), r * np.sin(t), z])
    rf = (bottom - wall) * np.sqrt(rng.uniform(0, 1, n_floor))
    tf = rng.uniform(0, 2 * np.pi, n_floor)
    floor = np.column_stack([rf * np.cos(tf), rf * np.sin(tf), np.full(n_floor, wall)])
    return _place(np.concatenate([walls, floor]), xy)
