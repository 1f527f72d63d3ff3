"""A Kinect-like RGB-D camera rendered by pybullet.

Frames
------
The camera's pose is ``T_world_camera`` (4 x 4), mapping camera coordinates to the
world. The camera frame is the *optical* frame: x to the right of the image, y
down the image, z forward along the optical axis (the ROS ``*_optical_frame``
convention). Depth is the z coordinate in that frame (not the range along the ray),
as a Kinect reports it. Pixel ``(row v, column u)`` looks along the ray through
its sample point, ``x = (u - cx) z / fx``, ``y = (v - cy) z / fy`` with
``cx = W / 2`` and ``cy = H / 2 - 1``. The projection is symmetric, but pybullet's
TinyRenderer samples pixel ``(u, v)`` at the image-plane point ``(u, H - 1 - v)``
of its bottom-up pixel-corner grid, not at the pixel's centre; the principal point
above is where that puts the optical axis (measured: a box's rendered top face is
centred on its true position to within 0.1 px, see tests/sim/test_camera.py).

Depth
-----
pybullet returns the OpenGL depth buffer ``d`` in [0, 1]; with the projection's
near and far planes the metric depth is exactly ``z = f n / (f - (f - n) d)``.

Noise (structured light)
------------------------
A Kinect measures disparity ``delta = f_x b / z`` against a projected pattern
(baseline ``b`` = 7.5 cm) and reports it in 1/8 pixel steps. The model adds
Gaussian disparity noise (so depth noise grows as ``z^2 sigma_d / (f_x b)``, the
range-squared law of Khoshelham and Elberink 2012), quantises the disparity, and
drops returns at grazing angles (the pattern is not seen on surfaces nearly
parallel to the ray), next to depth discontinuities (the pattern is broken on
edges), and in the projector's shadow (surfaces the camera sees but the projector,
``b`` to the camera's right, cannot light: a band on the left of every nearer
object, as in Kinect images), plus everything out of the sensor's range. ``NoiseConfig(enabled=False)``
turns all of it off except the range limits.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from graspling.config import StageConfig, require_positive, require_probability, require_range
from graspling.errors import CameraError, InvalidConfig
from graspling.perception.types import PointCloud
from . import _kernels

#: OpenGL camera axes (x right, y up, z backward) expressed in the optical frame.
_OPTICAL_FROM_GL = np.diag([1.0, -1.0, -1.0])


@dataclass(frozen=True)
class CameraConfig(StageConfig):
    """Image size and optics. Defaults: Kinect v1 (640 x 480, 57 x 43 deg field of view).

    ``vertical_fov_deg`` sets the focal length (square pixels): 43 deg gives
    ``f = 609`` px and a horizontal field of view of 55.4 deg.
    """

    width: int = 640
    height: int = 480
    vertical_fov_deg: float = 43.0
    near: float = 0.1           # clipping planes of the rendering (metres)
    far: float = 6.0
    min_range: float = 0.4      # the sensor returns nothing nearer or farther (Kinect ~0.4-4.5 m)
    max_range: float = 4.5
    shadows: bool = False       # cast shadows in the colour image (about twice the render time)

    def validate(self) -> None:
        if not (isinstance(self.width, int) and isinstance(self.height, int)) or self.width < 8 or self.height < 8:
            raise InvalidConfig(f"CameraConfig: width/height must be integers >= 8, got {self.width}x{self.height}")
        require_positive("CameraConfig", near=self.near, far=self.far, max_range=self.max_range)
        if not 1.0 <= self.vertical_fov_deg <= 170.0:
            raise InvalidConfig(f"CameraConfig.vertical_fov_deg must lie in [1, 170], got {self.vertical_fov_deg}")
        require_range("CameraConfig", "near/far", self.near, self.far)
        require_range("CameraConfig", "min_range/max_range", self.min_range, self.max_range)

    @property
    def focal_length(self) -> float:
        return (self.height / 2.0) / math.tan(math.radians(self.vertical_fov_deg) / 2.0)

    @property
    def intrinsics(self) -> np.ndarray:
        """``K`` (3 x 3) in pixel units; the principal point is TinyRenderer's (module doc)."""
        f = self.focal_length
        return np.array([[f, 0.0, self.width / 2.0],
                         [0.0, f, self.height / 2.0 - 1.0],
                         [0.0, 0.0, 1.0]])

    @property
    def horizontal_fov_deg(self) -> float:
        return math.degrees(2.0 * math.atan((self.width / 2.0) / self.focal_length))


@dataclass(frozen=True)
class NoiseConfig(StageConfig):
    """Structured-light depth noise; the defaults are a Kinect v1's.

    ``disparity_sigma_px`` = 0.08 px gives about 1.8 mm depth noise at 1 m and
    7 mm at 2 m; ``disparity_step_px`` = 1/8 is the Kinect's sub-pixel step
    (2.7 mm depth steps at 1 m).
    """

    enabled: bool = True
    baseline: float = 0.075
    disparity_sigma_px: float = 0.08
    disparity_step_px: float = 0.125
    grazing_start_deg: float = 72.0   # returns start to go missing beyond this incidence angle
    grazing_end_deg: float = 85.0     # ... and are all gone beyond this one
    edge_jump: float = 0.02           # depth step (m, per metre of range) that marks an edge
    edge_dropout: float = 0.5         # probability of losing a pixel on an edge
    projector_shadow: bool = True     # no return where the projector's light is occluded
    color_sigma: float = 2.0          # colour noise, in 8-bit levels

    def validate(self) -> None:
        require_positive("NoiseConfig", baseline=self.baseline, disparity_step_px=self.disparity_step_px,
                         edge_jump=self.edge_jump)
        if self.disparity_sigma_px < 0 or self.color_sigma < 0:
            raise InvalidConfig("NoiseConfig: noise levels must be >= 0")
        require_range("NoiseConfig", "grazing_start_deg/grazing_end_deg", self.grazing_start_deg,
                      self.grazing_end_deg)
        if not 0 <= self.grazing_start_deg <= 90:
            raise InvalidConfig(f"NoiseConfig.grazing_start_deg must lie in [0, 90], got {self.grazing_start_deg}")
        require_probability("NoiseConfig", edge_dropout=self.edge_dropout)


@dataclass(frozen=True, eq=False)
class RGBDFrame:
    """One capture.

    ``rgb`` (H, W, 3) uint8; ``depth`` (H, W) float64 metres along the optical
    axis, NaN where the sensor returned nothing; ``segmentation`` (H, W) int32
    pybullet body ids (-1 for background), the ground truth of which body each
    pixel sees; ``cloud`` the organised point cloud in the camera (optical) frame,
    with colours and the segmentation as labels; ``T_world_camera`` its pose.
    ``window`` is ``(u0, v0, w, h)`` when only that part of the image was rendered
    (:meth:`Camera.capture` with a window): every array is then ``h x w``, pixel
    ``(r, c)`` is pixel ``(v0 + r, u0 + c)`` of the full image, and ``intrinsics``
    has its principal point shifted by ``(u0, v0)`` accordingly.
    """

    rgb: np.ndarray
    depth: np.ndarray
    segmentation: np.ndarray
    cloud: PointCloud
    T_world_camera: np.ndarray
    intrinsics: np.ndarray
    window: tuple[int, int, int, int] | None = None

    @property
    def shape(self) -> tuple[int, int]:
        return self.depth.shape

    def mask(self, body_id: int) -> np.ndarray:
        """Ground-truth pixel mask (H, W) of one body."""
        return self.segmentation == body_id

    def cloud_in_world(self) -> PointCloud:
        """The same organised cloud with points in the world frame."""
        return transform_cloud(self.cloud, self.T_world_camera)


def transform_cloud(cloud: PointCloud, T: np.ndarray) -> PointCloud:
    """Apply a 4 x 4 transform to a cloud's points (and normals); NaNs stay NaN."""
    T = np.asarray(T, dtype=np.float64)
    points = cloud.points @ T[:3, :3].T + T[:3, 3]
    normals = None if cloud.normals is None else cloud.normals @ T[:3, :3].T
    return dataclasses.replace(cloud, points=points, normals=normals)


# -- geometry ---------------------------------------------------------------
def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """``T_world_camera`` of an optical frame at ``eye`` whose z axis points at ``target``.

    Examples
    --------
    >>> T = look_at([0, 0, 1], [0, 0, 0], up=[1, 0, 0])
    >>> T[:3, 2].round(6).tolist()   # optical axis straight down
    [0.0, 0.0, -1.0]
    """
    eye, target, up = (np.asarray(v, dtype=np.float64) for v in (eye, target, up))
    forward = target - eye
    norm = np.linalg.norm(forward)
    if not np.isfinite(norm) or norm < 1e-9:
        raise CameraError(f"look_at: eye {eye.tolist()} and target {target.tolist()} coincide")
    z = forward / norm
    x = np.cross(z, up)  # image x (right) = forward x up, so image y (down) is opposite up
    if np.linalg.norm(x) < 1e-6 * max(np.linalg.norm(up), 1e-12):
        raise CameraError("look_at: the up vector is parallel to the viewing direction")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, y, z])
    T[:3, 3] = eye
    return T


def check_pose(T_world_camera: np.ndarray) -> np.ndarray:
    T = np.asarray(T_world_camera, dtype=np.float64)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise CameraError(f"T_world_camera must be a finite 4 x 4 matrix, got shape {T.shape}")
    R = T[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        raise CameraError("T_world_camera's rotation is not a proper rotation matrix")
    return T


def view_matrix(T_world_camera: np.ndarray) -> list[float]:
    """pybullet's view matrix (column-major 16 floats) for an optical-frame pose."""
    T_world_gl = np.array(T_world_camera, dtype=np.float64)
    T_world_gl[:3, :3] = T_world_gl[:3, :3] @ _OPTICAL_FROM_GL
    return np.linalg.inv(T_world_gl).T.reshape(-1).tolist()


def projection_matrix(config: CameraConfig) -> list[float]:
    """OpenGL projection (column-major) matching :attr:`CameraConfig.intrinsics`."""
    n, f = config.near, config.far
    t = math.tan(math.radians(config.vertical_fov_deg) / 2.0)
    aspect = config.width / config.height
    P = np.array([[1.0 / (aspect * t), 0, 0, 0],
                  [0, 1.0 / t, 0, 0],
                  [0, 0, -(f + n) / (f - n), -2 * f * n / (f - n)],
                  [0, 0, -1, 0]])
    return P.T.reshape(-1).tolist()


def window_projection_matrix(config: CameraConfig, window: tuple[int, int, int, int]) -> list[float]:
    """Projection rendering only the pixels ``window = (u0, v0, w, h)`` of the full
    image, each exactly where the full-frame projection samples it: the full frustum's
    normalised device coordinates of that window stretched back to [-1, 1]."""
    u0, v0, w, h = (int(v) for v in window)
    W, H = config.width, config.height
    xl, xr = -1.0 + 2.0 * u0 / W, -1.0 + 2.0 * (u0 + w) / W
    yb, yt = -1.0 + 2.0 * (H - v0 - h) / H, -1.0 + 2.0 * (H - v0) / H
    S = np.array([[2.0 / (xr - xl), 0, 0, -(xr + xl) / (xr - xl)],
                  [0, 2.0 / (yt - yb), 0, -(yt + yb) / (yt - yb)],
                  [0, 0, 1, 0],
                  [0, 0, 0, 1]])
    P = np.asarray(projection_matrix(config)).reshape(4, 4).T
    return (S @ P).T.reshape(-1).tolist()


def check_window(config: CameraConfig, window) -> tuple[int, int, int, int]:
    """``(u0, v0, w, h)`` as ints inside the image, or :class:`CameraError`."""
    try:
        u0, v0, w, h = (int(v) for v in window)
    except (TypeError, ValueError) as exc:
        raise CameraError(f"a window is (u0, v0, width, height), got {window!r}") from exc
    if w < 1 or h < 1 or u0 < 0 or v0 < 0 or u0 + w > config.width or v0 + h > config.height:
        raise CameraError(f"window {window!r} is not inside the {config.width} x {config.height} image")
    return u0, v0, w, h


def region_window(config: CameraConfig, T_world_camera: np.ndarray, corners_world: np.ndarray,
                  margin: float = 0.6, min_margin_px: int = 40) -> tuple[int, int, int, int] | None:
    """The image window that holds ``corners_world`` (e.g. an object's box corners)
    with ``margin`` times its size (at least ``min_margin_px``) of border on each
    side, clipped to the image; None when a corner is behind the camera."""
    T = check_pose(T_world_camera)
    corners = np.asarray(corners_world, dtype=np.float64).reshape(-1, 3)
    local = (corners - T[:3, 3]) @ T[:3, :3]
    if np.any(local[:, 2] <= 1e-6):
        return None
    uv = project(local, config.intrinsics)
    low, high = uv.min(axis=0), uv.max(axis=0)
    pad = np.maximum(margin * (high - low), min_margin_px)
    u0, v0 = np.floor(np.maximum(low - pad, 0.0)).astype(int)
    u1 = int(np.ceil(min(high[0] + pad[0], config.width)))
    v1 = int(np.ceil(min(high[1] + pad[1], config.height)))
    if u1 - u0 < 8 or v1 - v0 < 8:
        return None
    return int(u0), int(v0), int(u1 - u0), int(v1 - v0)


def depth_buffer_to_metres(buffer: np.ndarray, near: float, far: float) -> np.ndarray:
    """Exact inversion of the OpenGL depth buffer: ``z = f n / (f - (f - n) d)``.

    Examples
    --------
    >>> float(depth_buffer_to_metres(np.array([0.0]), 0.1, 10.0)[0])
    0.1
    """
    d = np.asarray(buffer, dtype=np.float64)
    return far * near / (far - (far - near) * d)


def back_project(depth: np.ndarray, intrinsics: np.ndarray) -> np.ndarray:
    """Organised ``(H*W, 3)`` points in the optical frame; NaN depth gives NaN points."""
    depth = np.asarray(depth, dtype=np.float64)
    h, w = depth.shape
    fx, fy, cx, cy = intrinsics[0, 0], intrinsics[1, 1], intrinsics[0, 2], intrinsics[1, 2]
    u = (np.arange(w, dtype=np.float64) - cx) / fx
    v = (np.arange(h, dtype=np.float64) - cy) / fy
    points = np.empty((h, w, 3))
    points[..., 0] = depth * u[None, :]
    points[..., 1] = depth * v[:, None]
    points[..., 2] = depth
    return points.reshape(-1, 3)


def project(points: np.ndarray, intrinsics: np.ndarray) -> np.ndarray:
    """Pixel coordinates ``(N, 2)`` as (column u, row v) of optical-frame points."""
    points = np.asarray(points, dtype=np.float64)
    z = points[:, 2]
    u = intrinsics[0, 0] * points[:, 0] / z + intrinsics[0, 2]
    v = intrinsics[1, 1] * points[:, 1] / z + intrinsics[1, 2]
    return np.column_stack([u, v])


def surface_normals(points: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Per-pixel unit normals of an organised cloud from central differences, facing
    the camera (NaN at holes and on the image border)."""
    nx, ny, nz = _normal_components(points.reshape(*shape, 3))
    length = np.sqrt(nx * nx + ny * ny + nz * nz)
    with np.errstate(invalid="ignore", divide="ignore"):
        n = np.stack([nx, ny, nz], axis=-1) / length[..., None]
    grid = points.reshape(*shape, 3)
    flip = np.einsum("...i,...i->...", n, grid) > 0  # orient towards the optical centre
    n[flip] *= -1
    return n.reshape(-1, 3)


def _normal_components(grid: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Components of ``d/du x d/dv`` (central differences), component-wise for speed."""
    h, w, _ = grid.shape
    du = np.full((h, w, 3), np.nan)
    dv = np.full((h, w, 3), np.nan)
    du[:, 1:-1] = grid[:, 2:] - grid[:, :-2]
    dv[1:-1] = grid[2:] - grid[:-2]
    ax, ay, az = du[..., 0], du[..., 1], du[..., 2]
    bx, by, bz = dv[..., 0], dv[..., 1], dv[..., 2]
    return ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx


def incidence_cosine(points: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """``|cos|`` of the angle between each pixel's ray and its surface normal (NaN at
    holes and on the image border); compiled, equal to :func:`_incidence_cosine_numpy`."""
    grid = np.ascontiguousarray(points, dtype=np.float64).reshape(*shape, 3)
    return _kernels.incidence_cosine(grid)


def _incidence_cosine_numpy(points: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """:func:`incidence_cosine` in NumPy (the kernel's reference)."""
    grid = points.reshape(*shape, 3)
    nx, ny, nz = _normal_components(grid)
    x, y, z = grid[..., 0], grid[..., 1], grid[..., 2]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.abs(nx * x + ny * y + nz * z) / np.sqrt(
            (nx * nx + ny * ny + nz * nz) * (x * x + y * y + z * z))


def structured_light_noise(depth: np.ndarray, intrinsics: np.ndarray, config: NoiseConfig,
                           rng: np.random.Generator) -> np.ndarray:
    """Apply the Kinect-like noise model to a clean depth image (NaN = no return).

    1. Missing returns at grazing incidence: the probability of dropping a pixel
       rises linearly from 0 at ``grazing_start_deg`` to 1 at ``grazing_end_deg``.
    2. Missing returns on depth discontinuities: a pixel whose 4-neighbour depth
       differs by more than ``edge_jump * z`` is dropped with ``edge_dropout``.
    3. Projector shadow (:func:`projector_shadow`).
    4. Disparity ``f b / z`` plus Gaussian noise, quantised to
       ``disparity_step_px``, converted back to depth.
    """
    depth = np.array(depth, dtype=np.float64)
    if not config.enabled:
        return depth
    h, w = depth.shape
    valid = np.isfinite(depth)
    cos_incidence = incidence_cosine(back_project(depth, intrinsics), (h, w))
    with np.errstate(invalid="ignore"):
        angle = np.degrees(np.arccos(np.minimum(cos_incidence, 1.0)))
    span = max(config.grazing_end_deg - config.grazing_start_deg, 1e-9)
    p_drop = np.clip((angle - config.grazing_start_deg) / span, 0.0, 1.0)
    p_drop = np.where(np.isfinite(p_drop), p_drop, 0.0)
    drop = rng.random((h, w)) < p_drop

    edge = _kernels.depth_edges(depth, float(config.edge_jump))
    drop |= edge & (rng.random((h, w)) < config.edge_dropout)

    if config.projector_shadow:
        drop |= projector_shadow(depth, intrinsics[0, 0] * config.baseline)
    fb = intrinsics[0, 0] * config.baseline
    with np.errstate(invalid="ignore", divide="ignore"):
        disparity = fb / depth
    disparity = disparity + rng.normal(0.0, config.disparity_sigma_px, size=(h, w))
    disparity = np.round(disparity / config.disparity_step_px) * config.disparity_step_px
    with np.errstate(invalid="ignore", divide="ignore"):
        noisy = fb / disparity
    noisy[~valid | drop | ~(disparity > 0)] = np.nan
    return noisy


def _depth_edges_numpy(depth: np.ndarray, edge_jump: float) -> np.ndarray:
    """Step 2's edges in NumPy (the reference of :func:`graspling.sim._kernels.depth_edges`):
    valid pixels whose 4-neighbour depth (holes infinitely far, the border repeated)
    differs by more than ``edge_jump * z``."""
    h, w = depth.shape
    valid = np.isfinite(depth)
    padded = np.pad(np.where(valid, depth, np.inf), 1, mode="edge")
    jump = np.zeros((h, w))
    centre = padded[1:-1, 1:-1]
    for dy, dx in ((0, 1), (2, 1), (1, 0), (1, 2)):
        neighbour = padded[dy:dy + h, dx:dx + w]
        with np.errstate(invalid="ignore"):
            jump = np.fmax(jump, np.abs(neighbour - centre))
    return valid & (jump > edge_jump * np.where(valid, depth, 1.0))


def projector_shadow(depth: np.ndarray, fb: float, tolerance_px: float = 0.25) -> np.ndarray:
    """Pixels the camera sees but the pattern projector cannot light.

    The projector sits ``b`` to the camera's right (+x), so a point seen at column
    ``u`` with depth ``z`` is lit along the projector column ``u_p = u - f b / z``.
    On one image row, a nearer surface to the right of a pixel that reaches a
    projector column at or left of the pixel's own blocks its light: the pixel is
    shadowed when ``u_p`` exceeds the smallest ``u_p`` found to its right.
    ``fb`` is ``f_x * b`` in pixel-metres.
    """
    depth = np.asarray(depth, dtype=np.float64)
    h, w = depth.shape
    with np.errstate(invalid="ignore", divide="ignore"):
        u_p = np.arange(w, dtype=np.float64)[None, :] - fb / depth
    u_p = np.where(np.isfinite(u_p), u_p, np.inf)  # holes block nothing
    right_min = np.minimum.accumulate(u_p[:, ::-1], axis=1)[:, ::-1]
    blocking = np.full((h, w), np.inf)
    blocking[:, :-1] = right_min[:, 1:]
    return np.isfinite(depth) & (u_p > blocking + tolerance_px)


class Camera:
    """An RGB-D camera at a pose, rendering one pybullet world.

    Parameters
    ----------
    config : CameraConfig
    noise : NoiseConfig
    T_world_camera : (4, 4) array
        Pose of the optical frame in the world.
    """

    def __init__(self, config: CameraConfig | None = None, noise: NoiseConfig | None = None,
                 T_world_camera: np.ndarray | None = None) -> None:
        self.config = config or CameraConfig()
        self.noise = noise or NoiseConfig()
        self._pose = check_pose(np.eye(4) if T_world_camera is None else T_world_camera)
        self._projection = projection_matrix(self.config)

    @property
    def T_world_camera(self) -> np.ndarray:
        return self._pose.copy()

    @T_world_camera.setter
    def T_world_camera(self, T: np.ndarray) -> None:
        self._pose = check_pose(T)

    @property
    def intrinsics(self) -> np.ndarray:
        return self.config.intrinsics

    def render(self, client: int, window: tuple[int, int, int, int] | None = None
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Raw render: rgb (H, W, 3) uint8, clean depth in metres (NaN beyond range),
        segmentation; with a ``window`` ``(u0, v0, w, h)`` only those pixels (h x w)."""
        import pybullet as p

        cfg = self.config
        if window is None:
            width, height, projection = cfg.width, cfg.height, self._projection
        else:
            window = check_window(cfg, window)
            width, height = window[2], window[3]
            projection = window_projection_matrix(cfg, window)
        try:
            _, _, rgba, buffer, seg = p.getCameraImage(
                width, height, viewMatrix=view_matrix(self._pose),
                projectionMatrix=projection, renderer=p.ER_TINY_RENDERER,
                shadow=int(bool(cfg.shadows)), lightDirection=[0.4, -0.3, 1.0], physicsClientId=client)
        except p.error as exc:
            raise CameraError(f"pybullet cannot render: {exc}") from exc
        rgba = np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)
        buffer = np.asarray(buffer, dtype=np.float64).reshape(height, width)
        seg = np.asarray(seg, dtype=np.int32).reshape(height, width)
        depth = depth_buffer_to_metres(buffer, cfg.near, cfg.far)
        depth[(buffer >= 1.0) | (depth < cfg.min_range) | (depth > cfg.max_range)] = np.nan
        return np.ascontiguousarray(rgba[..., :3]), depth, seg

    def capture(self, client: int, rng: np.random.Generator | None = None,
                noise: bool | None = None, window: tuple[int, int, int, int] | None = None
                ) -> RGBDFrame:
        """Render, add sensor noise (unless ``noise`` is False), back-project. With a
        ``window`` only that region of the image is rendered (see :class:`RGBDFrame`)."""
        if window is not None:
            window = check_window(self.config, window)
        rgb, depth, seg = self.render(client, window)
        intrinsics = self.intrinsics
        if window is not None:
            intrinsics = intrinsics.copy()
            intrinsics[0, 2] -= window[0]
            intrinsics[1, 2] -= window[1]
        use_noise = self.noise.enabled if noise is None else bool(noise)
        if use_noise:
            rng = rng if rng is not None else np.random.default_rng(0)
            depth = structured_light_noise(depth, intrinsics, self.noise, rng)
            if self.noise.color_sigma > 0:
                jitter = rng.standard_normal(size=rgb.shape, dtype=np.float32) * np.float32(self.noise.color_sigma)
                rgb = np.clip(rgb + jitter, 0, 255).astype(np.uint8)
        points = back_project(depth, intrinsics)
        colors = rgb.reshape(-1, 3).astype(np.float64) / 255.0
        cloud = PointCloud(points, colors=colors, labels=seg.reshape(-1), grid_shape=depth.shape)
        return RGBDFrame(rgb=rgb, depth=depth, segmentation=seg, cloud=cloud,
                         T_world_camera=self.T_world_camera, intrinsics=intrinsics, window=window)

    def to_dict(self) -> dict:
        return {"config": self.config.to_dict(), "noise": self.noise.to_dict(),
                "T_world_camera": self._pose.tolist(), "intrinsics": self.intrinsics.tolist()}
