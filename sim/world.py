"""The tabletop world: a table, light, an RGB-D camera and objects, in pybullet.

Frames (shared by the arm, the camera and the grasp planner): the world's z points
up; the table top is the plane z = 0 and the table's body lies below it; the arm's
base is mounted at the world origin on the table top at the table's near edge,
facing +x; objects stand in front of it (x in about [0.25, 0.70] m, y in about
[-0.35, 0.35] m). The camera looks down at the table from above and behind the arm
(about 1.1 m from the table centre), like the papers' setups.

The world knows nothing of teachers or trials: they drive it through
``add_object``, ``step``, ``capture`` and ``reset``.

Examples
--------
>>> from graspling.sim.objects import builtin_library
>>> with TabletopWorld() as world:
...     mug = world.add_object(builtin_library()["mug_1"], xy=(0.45, 0.0), yaw=0.3)
...     frame = world.capture()
>>> frame.rgb.shape
(480, 640, 3)
"""

from __future__ import annotations

import contextlib

import logging
import math
from dataclasses import dataclass, field

import numpy as np

from graspling.config import StageConfig, require_positive
from graspling.errors import CameraError, InvalidConfig, InvalidInput, ObjectNotSettled, SimulationError
from .camera import Camera, CameraConfig, NoiseConfig, RGBDFrame, check_pose, look_at
from .objects import ObjectSpec, create_body, frame_pose, set_frame_pose

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class WorldConfig(StageConfig):
    """The table, the physics and the camera of a tabletop world.

    Defaults: a 1.2 x 1.0 m table, its near edge 5 cm behind the arm's base,
    0.75 m high over the floor; physics at 240 Hz; the camera at (-0.35, 0, 0.80)
    looking at (0.45, 0, 0), 1.13 m away, with Kinect optics and noise.
    """

    gui: bool = False
    time_step: float = 1.0 / 240.0
    gravity: float = 9.81
    solver_iterations: int = 50
    #: passes over the joints' motors and limits within each solver iteration; at
    #: pybullet's default of 1, one finger's distal joint of the hand model does not
    #: hold its lower limit (scripts/finger_joint_limits.py): pushed by a held object,
    #: the fingertip folds back through its stop and the object slides out
    joint_solver_passes: int = 4
    #: order the broadphase's overlapping pairs by body (pybullet's
    #: ``deterministicOverlappingPairs``) instead of by when they first overlapped, so
    #: that the contact solver sees them in the same order whatever the world held
    #: before. Off, one grasp trial's outcome depended on the trials run before it in
    #: the same world (a mug set down 5 mm elsewhere). It is not enough on its own: the
    #: engine keeps other state across a removed object (a failed grasp of a bowl still
    #: changed the next trial), so the grasp trials make a world per trial, with it on
    deterministic_pairs: bool = False
    table_size: tuple[float, float] = (1.2, 1.0)
    table_near_edge_x: float = -0.05
    table_thickness: float = 0.04
    table_height: float = 0.75
    table_friction: float = 0.8
    table_color: tuple[float, float, float, float] = (0.62, 0.55, 0.46, 1.0)
    floor: bool = True
    camera_eye: tuple[float, float, float] = (-0.35, 0.0, 0.80)
    camera_target: tuple[float, float, float] = (0.45, 0.0, 0.0)
    camera: CameraConfig = field(default_factory=CameraConfig)
    noise: NoiseConfig = field(default_factory=NoiseConfig)
    drop_clearance: float = 0.005      # gap under an object when it is released (m)
    settle_linear_velocity: float = 0.005   # m/s: below this ...
    settle_angular_velocity: float = 0.05   # rad/s: ... and this ...
    settle_hold_time: float = 0.1           # s: ... for this long, the object is at rest
    settle_timeout: float = 8.0             # s of simulated time before ObjectNotSettled
    seed: int = 0

    def validate(self) -> None:
        require_positive("WorldConfig", time_step=self.time_step, table_thickness=self.table_thickness,
                         table_height=self.table_height, settle_timeout=self.settle_timeout,
                         settle_hold_time=self.settle_hold_time,
                         settle_linear_velocity=self.settle_linear_velocity,
                         settle_angular_velocity=self.settle_angular_velocity)
        if len(self.table_size) != 2 or min(self.table_size) <= 0:
            raise InvalidConfig(f"WorldConfig.table_size must be two positive lengths, got {self.table_size}")
        if self.time_step > 0.05:
            raise InvalidConfig(f"WorldConfig.time_step {self.time_step} s is too coarse for contact (max 0.05)")
        if self.drop_clearance < 0:
            raise InvalidConfig("WorldConfig.drop_clearance must be >= 0")
        for name in ("solver_iterations", "joint_solver_passes"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise InvalidConfig(f"WorldConfig.{name} must be an integer >= 1, got {value!r}")
        for name in ("gui", "floor", "deterministic_pairs"):
            if not isinstance(getattr(self, name), bool):
                raise InvalidConfig(f"WorldConfig.{name} must be true or false, "
                                    f"got {getattr(self, name)!r}")

    @property
    def table_bounds(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """``((x_min, x_max), (y_min, y_max))`` of the table top."""
        x0 = self.table_near_edge_x
        return (x0, x0 + self.table_size[0]), (-self.table_size[1] / 2, self.table_size[1] / 2)


@dataclass(frozen=True, eq=False)
class PlacedObject:
    """An object in the world: its spec, pybullet body id and resting pose.

    ``T_world_object`` is the pose it settled in (4 x 4); ``orientation`` the same
    rotation as a pybullet quaternion (x, y, z, w).
    """

    spec: ObjectSpec
    body_id: int
    T_world_object: np.ndarray
    yaw: float
    settle_steps: int

    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def position(self) -> np.ndarray:
        return self.T_world_object[:3, 3].copy()

    @property
    def orientation(self) -> tuple[float, float, float, float]:
        return _matrix_to_quaternion(self.T_world_object[:3, :3])

    def to_dict(self) -> dict:
        return {"name": self.name, "category": self.spec.category, "body_id": self.body_id,
                "T_world_object": self.T_world_object.tolist(), "yaw": self.yaw,
                "settle_steps": self.settle_steps}


def pose_matrix(position, quaternion_xyzw) -> np.ndarray:
    """4 x 4 transform from a position and a pybullet (x, y, z, w) quaternion."""
    import pybullet as p

    T = np.eye(4)
    T[:3, :3] = np.asarray(p.getMatrixFromQuaternion(list(quaternion_xyzw))).reshape(3, 3)
    T[:3, 3] = position
    return T


def _matrix_to_quaternion(R: np.ndarray) -> tuple[float, float, float, float]:
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(R).as_quat()
    return (float(x), float(y), float(z), float(w))


class TabletopWorld:
    """A pybullet world with a table, a camera and objects dropped onto the table.

    Parameters
    ----------
    config : WorldConfig, optional
        Defaults as documented in :class:`WorldConfig`.

    Attributes
    ----------
    client : int
        The pybullet physics client id (pass as ``physicsClientId``).
    camera : Camera
    table_id, floor_id : int
        Body ids of the table and the floor.
    """

    def __init__(self, config: WorldConfig | None = None) -> None:
        import pybullet as p

        self.config = config or WorldConfig()
        self.client = p.connect(p.GUI if self.config.gui else p.DIRECT)
        if self.client < 0:
            raise SimulationError("pybullet could not start a physics server")
        self._objects: dict[int, PlacedObject] = {}
        self._hooks: list = []
        self._steps = 0
        self._rng = np.random.default_rng(self.config.seed)
        self._build_scene()
        self.camera = Camera(self.config.camera, self.config.noise,
                             look_at(self.config.camera_eye, self.config.camera_target))
        self.check_camera_pose(self.camera.T_world_camera)

    # -- construction ------------------------------------------------------
    def _build_scene(self) -> None:
        import pybullet as p

        cfg, c = self.config, self.client
        p.resetSimulation(physicsClientId=c)
        p.setGravity(0, 0, -cfg.gravity, physicsClientId=c)
        p.setTimeStep(cfg.time_step, physicsClientId=c)
        p.setPhysicsEngineParameter(numSolverIterations=cfg.solver_iterations,
                                    numNonContactInnerIterations=cfg.joint_solver_passes,
                                    deterministicOverlappingPairs=int(cfg.deterministic_pairs),
                                    physicsClientId=c)
        (x0, x1), (y0, y1) = cfg.table_bounds
        half = [(x1 - x0) / 2, (y1 - y0) / 2, cfg.table_thickness / 2]
        centre = [(x0 + x1) / 2, (y0 + y1) / 2, -cfg.table_thickness / 2]
        top_col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=c)
        top_vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=list(cfg.table_color),
                                      physicsClientId=c)
        leg_len = cfg.table_height - cfg.table_thickness
        legs = [[sx * (half[0] - 0.04), sy * (half[1] - 0.04), -cfg.table_thickness / 2 - leg_len / 2]
                for sx in (-1, 1) for sy in (-1, 1)]
        leg_half = [0.025, 0.025, leg_len / 2]
        leg_col = p.createCollisionShape(p.GEOM_BOX, halfExtents=leg_half, physicsClientId=c)
        leg_vis = p.createVisualShape(p.GEOM_BOX, halfExtents=leg_half,
                                      rgbaColor=[0.35, 0.30, 0.25, 1.0], physicsClientId=c)
        self.table_id = p.createMultiBody(
            0, top_col, top_vis, centre, linkMasses=[0] * 4, linkCollisionShapeIndices=[leg_col] * 4,
            linkVisualShapeIndices=[leg_vis] * 4, linkPositions=legs, linkOrientations=[[0, 0, 0, 1]] * 4,
            linkInertialFramePositions=[[0, 0, 0]] * 4, linkInertialFrameOrientations=[[0, 0, 0, 1]] * 4,
            linkParentIndices=[0] * 4, linkJointTypes=[p.JOINT_FIXED] * 4, linkJointAxis=[[0, 0, 1]] * 4,
            physicsClientId=c)
        p.changeDynamics(self.table_id, -1, lateralFriction=cfg.table_friction, physicsClientId=c)
        self.floor_id = -1
        if cfg.floor:
            floor_col = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=c)
            floor_vis = p.createVisualShape(p.GEOM_BOX, halfExtents=[4, 4, 0.001],
                                            rgbaColor=[0.45, 0.45, 0.48, 1.0], physicsClientId=c)
            self.floor_id = p.createMultiBody(0, floor_col, floor_vis, [0, 0, -cfg.table_height],
                                              physicsClientId=c)

    # -- objects -------------------------------------------------------------
    @property
    def objects(self) -> tuple[PlacedObject, ...]:
        return tuple(self._objects.values())

    def add_object(self, spec: ObjectSpec, xy=(0.45, 0.0), yaw: float = 0.0,
                   seed: int | None = None) -> PlacedObject:
        """Drop an object upright at ``xy`` turned by ``yaw`` (rad) and let it settle.

        The object is released ``drop_clearance`` above the table (its lowest point);
        with a ``seed`` it gets a small random tilt (up to 2 deg) so that resting
        poses are not artificially exact. It is at rest when its linear and angular
        speeds stay below the thresholds for ``settle_hold_time``.

        Raises
        ------
        ObjectLoadError
            The object's mesh cannot be loaded.
        ObjectNotSettled
            The object does not come to rest within ``settle_timeout`` or falls off.
        """
        import pybullet as p

        cfg, c = self.config, self.client
        x, y = (float(v) for v in xy)
        (x0, x1), (y0, y1) = cfg.table_bounds
        if not (x0 <= x <= x1 and y0 <= y <= y1):
            raise ObjectNotSettled(f"object {spec.name!r}: position {x:.3f}, {y:.3f} is off the table "
                                   f"({x0:.2f}..{x1:.2f} x {y0:.2f}..{y1:.2f})")
        tilt = (0.0, 0.0)
        if seed is not None:
            tilt = tuple(np.random.default_rng(seed).uniform(-1, 1, size=2) * math.radians(2.0))
        orientation = p.getQuaternionFromEuler([tilt[0], tilt[1], float(yaw)])
        body = create_body(spec, c, (x, y, 1.0), orientation)
        aabb_min, _ = p.getAABB(body, -1, physicsClientId=c)
        lift = 1.0 - aabb_min[2] + cfg.drop_clearance
        set_frame_pose(body, [x, y, lift], orientation, c)
        try:
            steps = self._settle(body, spec.name)
        except ObjectNotSettled:
            p.removeBody(body, physicsClientId=c)
            raise
        position, quaternion = frame_pose(body, c)
        placed = PlacedObject(spec=spec, body_id=body, T_world_object=pose_matrix(position, quaternion),
                              yaw=float(yaw), settle_steps=steps)
        self._objects[body] = placed
        log.debug("placed %s at %s after %d steps", spec.name, np.round(position, 3), steps)
        return placed

    def _settle(self, body: int, name: str) -> int:
        """Step until the body rests; returns the number of steps taken.

        At rest means either its speeds stayed below the thresholds for
        ``settle_hold_time``, or it moved less than 1 mm and 1 deg over the last
        ``4 * settle_hold_time`` (meshes resting on a few contact points keep a
        tiny jitter in velocity that never drops below a threshold for long).
        """
        import pybullet as p

        cfg, c = self.config, self.client
        hold = max(1, int(round(cfg.settle_hold_time / cfg.time_step)))
        window = 4 * hold
        limit = int(round(cfg.settle_timeout / cfg.time_step))
        calm = 0
        anchor = p.getBasePositionAndOrientation(body, physicsClientId=c)
        for step in range(1, limit + 1):
            p.stepSimulation(physicsClientId=c)
            linear, angular = p.getBaseVelocity(body, physicsClientId=c)
            if np.linalg.norm(linear) < cfg.settle_linear_velocity and \
                    np.linalg.norm(angular) < cfg.settle_angular_velocity:
                calm += 1
                if calm >= hold:
                    break
            else:
                calm = 0
            if step % window == 0:
                pose = p.getBasePositionAndOrientation(body, physicsClientId=c)
                if pose[0][2] < -0.05:
                    raise ObjectNotSettled(f"object {name!r} fell off the table")
                moved = np.linalg.norm(np.subtract(pose[0], anchor[0]))
                turned = 2 * np.arccos(min(1.0, abs(float(np.dot(pose[1], anchor[1])))))
                if moved < 1e-3 and turned < np.radians(1.0):
                    break
                anchor = pose
        else:
            linear, angular = p.getBaseVelocity(body, physicsClientId=c)
            raise ObjectNotSettled(
                f"object {name!r} did not come to rest within {cfg.settle_timeout:.1f} s "
                f"(still moving at {np.linalg.norm(linear):.3f} m/s, {np.linalg.norm(angular):.3f} rad/s)")
        z = p.getBasePositionAndOrientation(body, physicsClientId=c)[0][2]
        if z < -0.05:
            raise ObjectNotSettled(f"object {name!r} fell off the table")
        return step

    def remove_object(self, placed: PlacedObject | int) -> None:
        import pybullet as p

        body = placed.body_id if isinstance(placed, PlacedObject) else int(placed)
        if body not in self._objects:
            raise SimulationError(f"body {body} is not an object of this world")
        p.removeBody(body, physicsClientId=self.client)
        del self._objects[body]

    def object_pose(self, placed: PlacedObject | int) -> np.ndarray:
        """Current ``T_world_object`` of a placed object (it may have moved since): its
        object frame's, at the bottom centre, not its centre of mass's."""
        body = placed.body_id if isinstance(placed, PlacedObject) else int(placed)
        return pose_matrix(*frame_pose(body, self.client))

    def reseed(self, seed: int) -> None:
        """Restart the camera's noise from ``seed`` (a trial reproducible on its own)."""
        self._rng = np.random.default_rng(seed)

    def reset(self) -> None:
        """Remove every object; the table, the camera (and bodies others added) stay."""
        for body in list(self._objects):
            self.remove_object(body)

    def add_contents(self, placed: PlacedObject | int, spec: ObjectSpec, seed: int = 0) -> list[int]:
        """Put the spec's contents (beads that rattle, :data:`graspling.sim.shake.CONTENTS`)
        into a placed container; returns the beads' body ids (see
        :func:`graspling.sim.shake.add_contents`)."""
        from .shake import add_contents

        body = placed.body_id if isinstance(placed, PlacedObject) else int(placed)
        return add_contents(self.client, body, spec, seed=seed)

    def remove_bodies(self, bodies) -> None:
        """Remove bodies added outside :meth:`add_object` (a container's beads)."""
        from .shake import remove_contents

        remove_contents(self.client, bodies)

    # -- simulation ----------------------------------------------------------
    def step(self, n: int = 1) -> None:
        """Advance the physics ``n`` steps, calling every step hook after each."""
        import pybullet as p

        for _ in range(int(n)):
            p.stepSimulation(physicsClientId=self.client)
            self._steps += 1
            for hook in self._hooks:
                hook(self._steps)

    def add_step_hook(self, hook) -> None:
        """Call ``hook(step_count)`` after every physics step (e.g. to watch an object)."""
        if not callable(hook):
            raise InvalidInput(f"a step hook must be callable, got {hook!r}")
        self._hooks.append(hook)

    def remove_step_hook(self, hook) -> None:
        """Stop calling ``hook``; a hook that is not registered is ignored."""
        if hook in self._hooks:
            self._hooks.remove(hook)

    @contextlib.contextmanager
    def step_hook(self, hook):
        """:meth:`add_step_hook` for the length of a ``with`` block."""
        self.add_step_hook(hook)
        try:
            yield hook
        finally:
            self.remove_step_hook(hook)

    def render_view(self, eye, target, size=(200, 150), fov_deg: float = 55.0) -> np.ndarray:
        """An RGB picture ``(H, W, 3)`` uint8 from ``eye`` looking at ``target``
        (pybullet's TinyRenderer, no noise): for reports, not for perception."""
        import pybullet as p

        width, height = (int(v) for v in size)
        if width < 1 or height < 1:
            raise InvalidInput(f"render_view: size must be positive, got {size}")
        view = p.computeViewMatrix(list(map(float, eye)), list(map(float, target)), [0, 0, 1])
        projection = p.computeProjectionMatrixFOV(float(fov_deg), width / height, 0.05, 3.0)
        _, _, rgba, _, _ = p.getCameraImage(width, height, view, projection,
                                            renderer=p.ER_TINY_RENDERER, physicsClientId=self.client)
        return np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[:, :, :3].copy()

    # -- sensing --------------------------------------------------------------
    def check_camera_pose(self, T_world_camera: np.ndarray) -> None:
        """:class:`CameraError` unless ``T_world_camera`` is a rigid transform whose
        optical axis meets the table top in range."""
        T = check_pose(T_world_camera)
        origin, axis = T[:3, 3], T[:3, 2]
        if origin[2] <= 0:
            raise CameraError(f"camera at height {origin[2]:.3f} m is not above the table top")
        if axis[2] >= -1e-6:
            raise CameraError(f"camera looks away from the table (optical axis {np.round(axis, 3).tolist()} "
                              f"does not point down)")
        distance = -origin[2] / axis[2]
        hit = origin + distance * axis
        (x0, x1), (y0, y1) = self.config.table_bounds
        if not (x0 <= hit[0] <= x1 and y0 <= hit[1] <= y1):
            raise CameraError(f"camera looks away from the table: its optical axis meets z = 0 at "
                              f"({hit[0]:.2f}, {hit[1]:.2f}), off the table")
        if distance > self.config.camera.max_range:
            raise CameraError(f"table is {distance:.2f} m from the camera, beyond its range "
                              f"{self.config.camera.max_range} m")

    def set_camera_pose(self, T_world_camera: np.ndarray) -> None:
        self.check_camera_pose(T_world_camera)
        self.camera.T_world_camera = T_world_camera

    def look_at(self, eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
        """Point the camera from ``eye`` at ``target``; returns the new ``T_world_camera``."""
        T = look_at(eye, target, up)
        self.set_camera_pose(T)
        return T

    def capture(self, noise: bool | None = None, rng: np.random.Generator | None = None,
                window: tuple[int, int, int, int] | None = None) -> RGBDFrame:
        """One RGB-D frame from the camera (noise as configured unless ``noise`` says);
        with a ``window`` ``(u0, v0, w, h)`` only that part of the image."""
        return self.camera.capture(self.client, rng=rng if rng is not None else self._rng,
                                   noise=noise, window=window)

    # -- lifetime ---------------------------------------------------------------
    def close(self) -> None:
        import pybullet as p

        if self.client is not None and self.client >= 0:
            try:
                p.disconnect(physicsClientId=self.client)
            except p.error:
                pass
            self.client = -1

    def __enter__(self) -> "TabletopWorld":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:  # a forgotten world must not leak a physics server
        try:
            self.close()
        except Exception:
            pass
