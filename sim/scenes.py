"""Cluttered tabletop scenes with ground truth, rendered for segmentation work.

Each scene puts several objects of a library on the table (separated, touching,
stacked on one another, leaning against one another, hiding one another), lets the
physics settle them, and takes one Kinect-like RGB-D frame with the camera's noise
model from a seeded viewpoint. The frame is written as an organised PCD file
(640 x 480 by default, colour and a per-point ``label`` field) in the layout of the
mOSD dataset (Richtsfeld et al., modified by Alexandrov), so ``graspling
eval-segmentation`` reads it unchanged:

- label 0: no valid return (NaN), and points on anything that is neither the table
  top nor an object (the floor, the table's legs), as the mOSD clouds are cropped;
- label 1: the table top;
- labels 20-29 the first object, 30-39 the second, ... (one decade per object).

Scenes come in groups of rising difficulty, like mOSD's (see :data:`GROUPS`):
``separated`` objects a few cm apart, ``touching`` objects pressed together,
``stacked`` objects dropped onto others, ``occluded`` rows along the line of sight,
and ``complex`` heaps of 10-20 objects that mix all of it and lean objects against
their neighbours. Scene ``i`` belongs to group ``GROUPS[i % 5]``.

Many scenes: ``graspling render-scenes`` (one :func:`scene_task` per scene).

Layout::

    OUT/manifest.json          run record, per scene: file, group, objects, camera
    OUT/scene_0000.pcd ...     organised, x y z rgb label, camera optical frame
    OUT/preview.png            the first scenes' colour images with their labels

Everything follows from the seed: scene ``i`` draws from
``numpy.random.SeedSequence(seed).spawn(N)[i]``, so a scene does not depend on how
many run beside it. An object that falls off the table while settling is removed
and named in the scene's record; a scene left with fewer than
``SceneConfig.min_objects_left`` objects is skipped with its reason.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import os
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from graspling.config import StageConfig, require_positive, require_range
from graspling.errors import (DatasetError, GrasplingError, InvalidConfig, ObjectLoadError,
                              ObjectNotSettled)
from .camera import CameraConfig, NoiseConfig, look_at
from .objects import (ObjectLibrary, ObjectSpec, create_body, frame_pose, load_library,
                      set_frame_pose)
from .world import TabletopWorld, WorldConfig

log = logging.getLogger(__name__)

#: Scene groups in order of difficulty, with the range of object counts of each.
GROUPS: dict[str, tuple[int, int]] = {
    "separated": (3, 6),
    "touching": (3, 7),
    "stacked": (3, 7),
    "occluded": (3, 6),
    "complex": (10, 20),
}
TABLE_LABEL = 1
SCENES_VERSION = 1


def object_label(k: int) -> int:
    """The mOSD label of the ``k``-th object (0-based): 20, 30, 40, ..."""
    return 10 * (k + 2)


@dataclass(frozen=True)
class SceneConfig(StageConfig):
    """How scenes are built and seen.

    ``objects_per_scene`` bounds every group's own range (:data:`GROUPS`);
    ``object_height`` (m, standing upright) and ``max_object_width`` (m, the longer
    side of its footprint) choose the library's objects a scene may hold: the
    graspable, table-standing objects the perception is for. Flat things (plates,
    trays, cutlery and markers lying down: under 3 cm, i.e. within the table's 1 cm
    RANSAC band and the prism's 1 cm floor for most of their surface) and furniture-
    sized ones are left out by default; ``(0, inf)`` and ``inf`` keep everything.
    ``area`` is the side (m) of the square of the table the objects are spread on;
    the camera looks at the scene's centre from ``distance`` (m) and ``elevation_deg``
    above the table (both drawn uniformly from the ranges), at any azimuth within
    ``azimuth_deg`` of the robot's side (-x). ``min_visible_points`` is the fewest
    valid points an object should show: of ``viewpoint_tries`` seeded viewpoints the
    one hiding the fewest objects below it is kept.
    """

    objects_per_scene: tuple[int, int] = (3, 20)
    object_height: tuple[float, float] = (0.03, 0.35)
    max_object_width: float = 0.25
    area: float = 0.55
    distance: tuple[float, float] = (0.8, 1.2)
    elevation_deg: tuple[float, float] = (40.0, 70.0)
    azimuth_deg: float = 75.0
    viewpoint_tries: int = 4
    min_visible_points: int = 150
    min_objects_left: int = 2
    settle_steps: int = 480
    camera: CameraConfig = field(default_factory=CameraConfig)
    noise: NoiseConfig = field(default_factory=NoiseConfig)

    def validate(self) -> None:
        low, high = self.objects_per_scene
        if not (isinstance(low, int) and isinstance(high, int)) or not 1 <= low <= high <= 40:
            raise InvalidConfig(f"SceneConfig.objects_per_scene must be 1 <= MIN <= MAX <= 40, "
                                f"got {self.objects_per_scene!r}")
        require_positive("SceneConfig", area=self.area, azimuth_deg=self.azimuth_deg,
                         max_object_width=self.max_object_width)
        require_range("SceneConfig", "object_height", *self.object_height)
        require_range("SceneConfig", "distance", *self.distance)
        require_range("SceneConfig", "elevation_deg", *self.elevation_deg)
        if not 10.0 <= self.elevation_deg[0] <= self.elevation_deg[1] <= 89.0:
            raise InvalidConfig(f"SceneConfig.elevation_deg must lie in [10, 89], got {self.elevation_deg}")
        if self.distance[0] < self.camera.min_range:
            raise InvalidConfig(f"SceneConfig.distance {self.distance[0]} m is nearer than the "
                                f"camera's min_range {self.camera.min_range} m")
        for name in ("viewpoint_tries", "settle_steps", "min_objects_left"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise InvalidConfig(f"SceneConfig.{name} must be an integer >= 1, got {value!r}")
        if self.min_visible_points < 0:
            raise InvalidConfig("SceneConfig.min_visible_points must be >= 0")

    def to_dict(self) -> dict:
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        for name in ("camera", "noise"):
            out[name] = out[name].to_dict()
        for name in ("objects_per_scene", "object_height", "distance", "elevation_deg"):
            out[name] = list(out[name])
        return out

    def world_config(self) -> WorldConfig:
        return WorldConfig(table_size=(1.4, 1.2), table_near_edge_x=-0.15, camera=self.camera,
                           noise=self.noise, camera_eye=(-0.35, 0.0, 0.8),
                           camera_target=(0.55, 0.0, 0.0))

    def object_count(self, group: str, rng: np.random.Generator) -> int:
        low, high = GROUPS[group]
        lo, hi = max(low, self.objects_per_scene[0]), min(high, self.objects_per_scene[1])
        if lo > hi:  # the group's range lies outside the asked one: keep to the asked one
            lo, hi = self.objects_per_scene
        return int(rng.integers(lo, hi + 1))


# -- libraries ------------------------------------------------------------------
@lru_cache(maxsize=4)
def scene_library(source: str) -> ObjectLibrary:
    """One library from ``source``: a library name or folder, or several joined by
    commas (``"builtin,pybullet,/data/ocrtoc"``). Cached per process, so each
    worker loads it once."""
    parts = [s.strip() for s in str(source).split(",") if s.strip()]
    if not parts:
        raise DatasetError(f"no object library in {source!r}")
    specs: list[ObjectSpec] = []
    names: set[str] = set()
    for part in parts:
        tag = Path(part).name or part
        for spec in load_library(part):
            if spec.name in names:  # the same name in two libraries: say which one
                spec = dataclasses.replace(spec, name=f"{tag}/{spec.name}")
            names.add(spec.name)
            specs.append(spec)
    library = ObjectLibrary(specs, name=str(source))
    if len(library) == 0:
        raise DatasetError(f"object library {source!r} has no objects")
    return library


def upright_extent(spec: ObjectSpec) -> np.ndarray:
    """Extent (m) of the object's axis-aligned box standing as the world drops it
    (the mesh turned by ``mesh_rpy`` and scaled)."""
    from scipy.spatial.transform import Rotation

    from .objects import read_mesh_vertices

    vertices = read_mesh_vertices(spec.visual_mesh, spec.name) * np.asarray(spec.scale3)
    upright = vertices @ Rotation.from_euler("xyz", spec.mesh_rpy).as_matrix().T
    return upright.max(axis=0) - upright.min(axis=0)


def eligible_objects(library: ObjectLibrary, config: SceneConfig) -> list[ObjectSpec]:
    """The objects of ``library`` a scene may hold (``object_height``, ``max_object_width``)."""
    specs = [spec for spec in library
             if _fits(spec, config.object_height, config.max_object_width)]
    if not specs:
        raise DatasetError(f"no object of {library.name!r} is {config.object_height[0]}-"
                           f"{config.object_height[1]} m tall and at most {config.max_object_width} m "
                           "wide; widen SceneConfig.object_height / max_object_width")
    return specs


@lru_cache(maxsize=4096)
def _extent_of(spec: ObjectSpec) -> tuple[float, float, float] | None:
    try:
        return tuple(float(v) for v in upright_extent(spec))
    except ObjectLoadError:
        return None


def _fits(spec: ObjectSpec, height: tuple[float, float], width: float) -> bool:
    extent = _extent_of(spec)
    return extent is not None and height[0] <= extent[2] <= height[1] and max(extent[:2]) <= width


# -- placing objects ------------------------------------------------------------
@dataclass
class _Body:
    spec: ObjectSpec
    body: int
    half: np.ndarray        # half extents of the axis-aligned box when upright (m)
    role: str = "floor"     # floor | stacked | leaning
    fell: str | None = None

    @property
    def radius(self) -> float:
        return float(np.hypot(self.half[0], self.half[1]))


def _make_bodies(specs, client) -> list[_Body]:
    import pybullet as p

    bodies = []
    for i, spec in enumerate(specs):
        body = create_body(spec, client, position=(10.0 + 2 * i, 10.0, 5.0))
        low, high = p.getAABB(body, -1, physicsClientId=client)
        bodies.append(_Body(spec, body, (np.asarray(high) - np.asarray(low)) / 2))
    return bodies


def _free_spot(bodies, placed, me: _Body, centre, area, rng, gap: float, tries: int = 60):
    """A position for ``me`` at least ``gap`` from every placed footprint (circles)."""
    best, best_clear = None, -np.inf
    for _ in range(tries):
        xy = centre + rng.uniform(-area / 2, area / 2, size=2)
        clear = min((np.linalg.norm(xy - q) - me.radius - o.radius for o, q in placed), default=np.inf)
        if clear >= gap:
            return xy
        if clear > best_clear:
            best, best_clear = xy, clear
    return best


def _beside(me: _Body, other: _Body, at, rng, slack=(0.0, 0.01)):
    """A position touching ``other`` (at ``at``) from a random side."""
    angle = rng.uniform(0, 2 * np.pi)
    direction = np.array([math.cos(angle), math.sin(angle)])
    # the boxes' extents along the direction: a footprint touches rather than overlaps
    reach_me = abs(direction[0]) * me.half[0] + abs(direction[1]) * me.half[1]
    reach_other = abs(direction[0]) * other.half[0] + abs(direction[1]) * other.half[1]
    return np.asarray(at) + direction * (reach_me + reach_other + rng.uniform(*slack))


def layout(group: str, bodies: list[_Body], centre, area: float, rng: np.random.Generator,
           towards_camera: np.ndarray) -> list[tuple[_Body, np.ndarray, float, float, tuple]]:
    """Where each body is dropped: ``(body, xy, z_base, yaw, tilt_rpy)``; ``z_base`` is
    the height of what it lands on (0 for the table)."""
    placed: list[tuple[_Body, np.ndarray]] = []
    tops: dict[int, float] = {}
    out = []
    for k, me in enumerate(bodies):
        yaw = float(rng.uniform(0, 2 * np.pi))
        tilt = (0.0, 0.0)
        z_base = 0.0
        if group == "separated" or not placed:
            xy = _free_spot(bodies, placed, me, centre, area * (0.8 if group == "separated" else 0.5),
                            rng, gap=0.04 if group == "separated" else 0.0)
        elif group == "touching":
            other, at = placed[int(rng.integers(len(placed)))]
            xy = _beside(me, other, at, rng)
        elif group == "occluded":
            # a row along the line of sight: each next object behind the last, shifted sideways
            other, at = placed[-1]
            side = np.array([-towards_camera[1], towards_camera[0]])
            step = me.radius + other.radius + rng.uniform(0.0, 0.03)
            xy = np.asarray(at) - towards_camera * step + side * rng.uniform(-0.6, 0.6) * other.radius
            if len(placed) >= 3 and rng.random() < 0.5:  # start a second row
                xy = _free_spot(bodies, placed, me, centre, area, rng, gap=0.02)
        elif group == "stacked":
            bases = [(o, q) for o, q in placed if o.role == "floor" and o.half[2] < 0.08]
            if bases and rng.random() < 0.6:
                other, at = bases[int(rng.integers(len(bases)))]
                me.role = "stacked"
                xy = np.asarray(at) + rng.uniform(-0.3, 0.3, size=2) * other.half[:2]
                z_base = tops.get(other.body, 2 * other.half[2])
            else:
                other, at = placed[int(rng.integers(len(placed)))]
                xy = _beside(me, other, at, rng, slack=(0.0, 0.03))
        else:  # complex: a heap; touching, stacked, leaning
            other, at = placed[int(rng.integers(len(placed)))]
            roll = rng.random()
            if roll < 0.25 and other.role == "floor" and other.half[2] < 0.1:
                me.role = "stacked"
                xy = np.asarray(at) + rng.uniform(-0.3, 0.3, size=2) * other.half[:2]
                z_base = tops.get(other.body, 2 * other.half[2])
            elif roll < 0.4 and me.half[2] > me.half[:2].min():
                me.role = "leaning"
                xy = _beside(me, other, at, rng, slack=(-0.01, 0.0))
                away = np.arctan2(*(xy - np.asarray(at))[::-1])
                lean = math.radians(rng.uniform(15, 35))
                tilt = (-lean * math.sin(away), lean * math.cos(away))
                yaw = 0.0
            else:
                xy = _beside(me, other, at, rng, slack=(0.0, 0.02))
        xy = np.asarray(xy, dtype=float)
        placed.append((me, xy))
        tops[me.body] = z_base + 2 * me.half[2]
        out.append((me, xy, z_base, yaw, tilt))
    return out


def _drop(world: TabletopWorld, item, others: list[_Body] = (), clearance: float = 0.004) -> None:
    """Put the body at its drop pose; on the table, push it sideways out of any body it
    would overlap (so touching objects touch instead of interpenetrating)."""
    import pybullet as p

    me, xy, z_base, yaw, tilt = item
    c = world.client
    orientation = p.getQuaternionFromEuler([tilt[0], tilt[1], yaw])
    xy = np.asarray(xy, dtype=float)

    def place(xy):
        # the object frame (its bottom centre) at xy, not pybullet's base (its centre of mass)
        set_frame_pose(me.body, [xy[0], xy[1], 2.0], orientation, c)
        low, _ = p.getAABB(me.body, -1, physicsClientId=c)
        z = 2.0 - low[2] + z_base + clearance
        set_frame_pose(me.body, [xy[0], xy[1], z], orientation, c)

    place(xy)
    for _ in range(40):
        hits = [o for o in others if o.body != me.body and
                any(pt[8] < -0.001 for pt in p.getClosestPoints(me.body, o.body, 0.0, physicsClientId=c))]
        if not hits:
            break
        away = xy - np.mean([frame_pose(o.body, c)[0][:2] for o in hits], axis=0)
        norm = np.linalg.norm(away)
        away = away / norm if norm > 1e-6 else np.array([1.0, 0.0])
        xy = xy + 0.004 * away
        place(xy)
    p.resetBaseVelocity(me.body, [0, 0, 0], [0, 0, 0], physicsClientId=c)


def _settle(world: TabletopWorld, bodies: list[_Body], steps: int) -> None:
    """Step until every body is slow (or ``steps`` have passed)."""
    import pybullet as p

    c = world.client
    calm = 0
    for step in range(steps):
        p.stepSimulation(physicsClientId=c)
        if step % 12 == 11:
            fast = False
            for b in bodies:
                linear, angular = p.getBaseVelocity(b.body, physicsClientId=c)
                if np.linalg.norm(linear) > 0.01 or np.linalg.norm(angular) > 0.1:
                    fast = True
                    break
            calm = 0 if fast else calm + 1
            if calm >= 3:
                return


def _check_on_table(world: TabletopWorld, bodies: list[_Body]) -> None:
    """Name every body that left the table (below its top or outside its edges)."""
    import pybullet as p

    (x0, x1), (y0, y1) = world.config.table_bounds
    for b in bodies:
        if b.fell:
            continue
        low, high = p.getAABB(b.body, -1, physicsClientId=world.client)
        cx, cy = (low[0] + high[0]) / 2, (low[1] + high[1]) / 2
        if low[2] < -0.1 or not (x0 <= cx <= x1 and y0 <= cy <= y1):
            b.fell = (f"{b.spec.name} fell off the table (rests at "
                      f"{cx:.2f}, {cy:.2f}, {low[2]:.2f} m)")
            p.removeBody(b.body, physicsClientId=world.client)


# -- one scene --------------------------------------------------------------------
def scene_labels(segmentation: np.ndarray, table_top: np.ndarray, valid: np.ndarray,
                 table_id: int, label_of_body: dict[int, int]) -> np.ndarray:
    """Per-pixel mOSD labels from pybullet's segmentation (body ids), which pixels lie
    on the table's top (not its legs) and the validity of each return.

    >>> scene_labels(np.array([0, 0, 5, 7, -1]), np.array([1, 0, 1, 1, 1], bool),
    ...              np.array([1, 1, 1, 0, 1], bool), 0, {5: 20, 7: 30}).tolist()
    [1, 0, 20, 0, 0]
    """
    seg = segmentation.reshape(-1)
    labels = np.zeros(seg.shape, dtype=np.int64)
    labels[(seg == table_id) & table_top.reshape(-1)] = TABLE_LABEL
    for body, label in label_of_body.items():
        labels[seg == body] = label
    labels[~valid.reshape(-1)] = 0
    return labels


def _viewpoint(config: SceneConfig, centre: np.ndarray, rng: np.random.Generator):
    distance = rng.uniform(*config.distance)
    elevation = math.radians(rng.uniform(*config.elevation_deg))
    azimuth = math.pi + math.radians(rng.uniform(-config.azimuth_deg, config.azimuth_deg))
    target = np.r_[centre + rng.uniform(-0.05, 0.05, size=2), 0.0]
    eye = target + distance * np.array([math.cos(elevation) * math.cos(azimuth),
                                        math.cos(elevation) * math.sin(azimuth), math.sin(elevation)])
    return eye, target, {"distance": distance, "elevation_deg": math.degrees(elevation),
                         "azimuth_deg": (math.degrees(azimuth) + 180) % 360 - 180}


def render_scene(library: ObjectLibrary, index: int, seed_sequence: np.random.SeedSequence,
                 config: SceneConfig | None = None) -> tuple[dict, "object | None"]:
    """Build, settle and capture scene ``index``; returns ``(record, cloud)``.

    ``cloud`` is the organised labelled :class:`~graspling.perception.types.PointCloud`
    in the camera's optical frame, or None when the scene is skipped (its record then
    says why under ``skipped``).
    """
    from graspling.perception.types import PointCloud

    config = config or SceneConfig()
    group = list(GROUPS)[index % len(GROUPS)]
    rng = np.random.default_rng(seed_sequence)
    n = config.object_count(group, rng)
    pool = eligible_objects(library, config)
    specs = [pool[int(i)] for i in rng.choice(len(pool), size=n, replace=n > len(pool))]
    record = {"index": index, "group": group, "objects": [], "fell_off": []}
    wconf = config.world_config()
    centre = np.array([0.55, 0.0])
    with TabletopWorld(wconf) as world:
        bodies = _make_bodies(specs, world.client)
        eye, target, view = _viewpoint(config, centre, rng)
        towards = (eye[:2] - target[:2]) / max(np.linalg.norm(eye[:2] - target[:2]), 1e-9)
        plan = layout(group, bodies, centre, config.area, rng, towards)
        floor = [item for item in plan if item[0].role == "floor"]
        upper = [item for item in plan if item[0].role != "floor"]
        for k, item in enumerate(floor):
            _drop(world, item, [b for b, *_ in floor[:k]])
        _settle(world, [b for b, *_ in floor], config.settle_steps)
        if upper:
            for item in upper:  # dropped onto the settled floor layer, at its real tops
                me, xy, _, yaw, tilt = item
                below = _height_under(world, xy, [b for b in bodies if b is not me])
                _drop(world, (me, xy, below, yaw, tilt))
            _settle(world, bodies, config.settle_steps)
        _check_on_table(world, bodies)
        kept = [b for b in bodies if not b.fell]
        record["fell_off"] = [b.fell for b in bodies if b.fell]
        if len(kept) < config.min_objects_left:
            record["skipped"] = (f"only {len(kept)} of {n} objects stayed on the table "
                                 f"(need {config.min_objects_left}): " + "; ".join(record["fell_off"]))
            return record, None
        label_of_body = {b.body: object_label(k) for k, b in enumerate(kept)}
        best = None
        for attempt in range(config.viewpoint_tries):
            if attempt:
                eye, target, view = _viewpoint(config, centre, rng)
            try:
                world.look_at(eye, target)
            except GrasplingError:
                continue
            frame = world.capture(rng=np.random.default_rng(rng.integers(2**63)))
            valid = np.isfinite(frame.depth)
            visible = {b: int(np.count_nonzero((frame.segmentation == b) & valid)) for b in label_of_body}
            hidden = sum(v < config.min_visible_points for v in visible.values())
            if best is None or hidden < best[0]:
                best = (hidden, frame, visible, view)
            if hidden == 0:
                break
        if best is None:
            record["skipped"] = "no viewpoint looked at the table"
            return record, None
        hidden, frame, visible, view = best
        # the table's top, not its legs: table points at or above the top's height
        world_z = frame.cloud_in_world().points[:, 2]
        top = np.nan_to_num(world_z, nan=-1.0) > -0.02
        labels = scene_labels(frame.segmentation, top, np.isfinite(frame.depth), world.table_id,
                              label_of_body)
        points = frame.cloud.points.copy()
        points[labels == 0] = np.nan
        cloud = PointCloud(points, colors=frame.cloud.colors, labels=labels,
                           grid_shape=frame.depth.shape)
        for k, b in enumerate(kept):
            T = world.object_pose(b.body)
            record["objects"].append({"label": object_label(k), "name": b.spec.name,
                                      "category": b.spec.category, "role": b.role,
                                      "visible_points": visible[b.body],
                                      "T_world_object": np.round(T, 6).tolist()})
        record.update(camera={**view, "T_world_camera": frame.T_world_camera.tolist()},
                      hidden_objects=int(hidden), labelled_points=int(np.count_nonzero(labels)))
    return record, cloud


def _height_under(world: TabletopWorld, xy, bodies: list[_Body]) -> float:
    """Height of the highest settled surface under ``xy`` (a ray cast down), 0 the table."""
    import pybullet as p

    hit = p.rayTest([xy[0], xy[1], 2.0], [xy[0], xy[1], -0.01], physicsClientId=world.client)[0]
    return max(0.0, float(hit[3][2])) if hit[0] >= 0 else 0.0


# -- many scenes --------------------------------------------------------------------
def scene_file(index: int) -> str:
    return f"scene_{index:04d}.pcd"


def scene_task(source: str, out: str, index: int, seed: int, n_scenes: int,
               config: SceneConfig) -> dict:
    """Render scene ``index`` of ``n_scenes`` into ``out``; returns its record. One
    parallel job: it carries the library's name, not the library (each worker loads
    it once), and writes its cloud itself."""
    from graspling.perception.io import write_cloud

    logging.getLogger("graspling").setLevel(logging.WARNING)
    sequence = np.random.SeedSequence(int(seed)).spawn(n_scenes)[index]
    try:
        record, cloud = render_scene(scene_library(source), index, sequence, config)
    except (ObjectLoadError, ObjectNotSettled) as exc:
        return {"index": index, "group": list(GROUPS)[index % len(GROUPS)],
                "skipped": f"{type(exc).__name__}: {exc}"}
    if cloud is not None:
        record["file"] = scene_file(index)
        write_cloud(Path(out) / record["file"], cloud)
    return record


def new_manifest(source: str, seed: int, config: SceneConfig) -> dict:
    """The manifest of a scene folder before any scene is in (see :func:`write_manifest`).

    Raises :class:`DatasetError` for a library that cannot be loaded or is empty, so a
    run fails before it starts. ``graspling render-scenes`` runs :func:`scene_task` once
    per scene through :func:`graspling.evaluation.parallel.run_jobs` and writes each
    record with :func:`write_manifest` as it arrives.
    """
    library = scene_library(str(source))
    eligible_objects(library, config)
    return {"kind": "graspling scenes", "version": SCENES_VERSION, "source": str(source),
            "library_objects": len(library), "seed": int(seed), "config": config.to_dict(),
            "groups": {g: list(r) for g, r in GROUPS.items()},
            "labels": {"0": "invalid (NaN) or neither table nor object", "1": "table top",
                       "20-29, 30-39, ...": "one decade per object, in the order of 'objects'"},
            "frame": "camera optical frame: x right, y down, z forward",
            "scenes": [], "skipped": []}


def write_manifest(out: str | Path, manifest: dict, records: dict[int, dict]) -> dict:
    """Write ``OUT/manifest.json`` (atomically) from the scene records so far;
    returns it, with its summary."""
    out = Path(out)
    ordered = [records[i] for i in sorted(records)]
    manifest = dict(manifest,
                    scenes=[r for r in ordered if r.get("file")],
                    skipped=[{"index": r["index"], "group": r["group"], "reason": r["skipped"]}
                             for r in ordered if r.get("skipped")])
    counts: dict[str, int] = {}
    for r in manifest["scenes"]:
        counts[r["group"]] = counts.get(r["group"], 0) + 1
    manifest["summary"] = {"written": len(manifest["scenes"]), "skipped": len(manifest["skipped"]),
                           "per_group": counts,
                           "objects": sum(len(r["objects"]) for r in manifest["scenes"]),
                           "fell_off": sum(len(r.get("fell_off", [])) for r in ordered),
                           "hidden_objects": sum(r.get("hidden_objects", 0) for r in manifest["scenes"])}
    tmp = out / f"manifest.json.tmp{os.getpid()}"
    tmp.write_text(json.dumps(manifest, indent=1) + "\n")
    os.replace(tmp, out / "manifest.json")
    return manifest


def preview(out: str | Path, count: int = 10, columns: int = 5) -> Path | None:
    """``preview.png``: the first scenes' colour images beside their label maps."""
    import cv2
    from graspling.perception.io import read_cloud

    out = Path(out)
    manifest = json.loads((out / "manifest.json").read_text())
    tiles = []
    rng = np.random.default_rng(0)
    palette = rng.integers(40, 255, size=(256, 3)).astype(np.uint8)
    palette[0], palette[1] = 0, 110
    for record in manifest["scenes"][:count]:
        cloud = read_cloud(out / record["file"])
        h, w = cloud.grid_shape
        rgb = (np.nan_to_num(cloud.colors) * 255).astype(np.uint8).reshape(h, w, 3)
        lab = palette[np.clip(cloud.labels, 0, 255)].reshape(h, w, 3)
        tile = np.concatenate([rgb, lab], axis=1)
        tile = cv2.resize(tile, (w, h // 2), interpolation=cv2.INTER_AREA)
        cv2.putText(tile, f"{record['file'][:-4]} {record['group']} ({len(record['objects'])})", (4, 14),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1, cv2.LINE_AA)
        tiles.append(tile)
    if not tiles:
        return None
    h, w = tiles[0].shape[:2]
    rows = math.ceil(len(tiles) / columns)
    sheet = np.zeros((rows * h, min(columns, len(tiles)) * w, 3), dtype=np.uint8)
    for i, tile in enumerate(tiles):
        r, c = divmod(i, columns)
        sheet[r * h:(r + 1) * h, c * w:(c + 1) * w] = tile
    path = out / "preview.png"
    cv2.imwrite(str(path), sheet[..., ::-1])
    return path
