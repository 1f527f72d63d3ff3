"""The object library: one description of an object over three sources.

An :class:`ObjectSpec` says what an object is (name, category, instance), what it
looks like (visual mesh, colour), how it collides (collision mesh of convex
pieces), how large it is (scale), and its physical properties (mass, friction,
softness, the contents that rattle when it is shaken). Three sources give specs:

1. :func:`builtin_library` - the parametric set of :mod:`graspling.sim.builtin_objects`,
   generated in code (no files needed);
2. :func:`pybullet_library` - the real objects shipped in ``pybullet_data``;
3. :func:`folder_library` - a folder of meshes, either laid out like OCRTOC
   (one folder per object with ``model.urdf`` and meshes, plus a
   ``categories.csv`` naming each object's category and best mesh) or as a
   plain ``category/instance/mesh.obj|stl|ply`` tree.

:func:`load_library` picks the source from a string (``"builtin"``,
``"pybullet"`` or a path). :func:`create_body` puts a spec into a pybullet world.

Object frame: the mesh's coordinates after ``mesh_rpy`` and ``scale`` are applied,
so that the object stands upright with z up, shifted so that its origin is the
bottom centre of the mesh's box (:func:`mesh_frame_offset`). A body's centre of
mass is its solid's (:func:`body_mass_centre`), so pybullet's base pose (that of
the centre of mass) is not the object frame's: :func:`frame_pose` and
:func:`set_frame_pose` read and set the latter.

Examples
--------
>>> library = builtin_library()
>>> len(library.categories) >= 10
True
>>> library["mug_1"].category
'mug'
"""

from __future__ import annotations

import csv
import functools
import hashlib
import logging
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Iterable, Iterator, Sequence

import numpy as np

from graspling.errors import InvalidConfig, ObjectLoadError
from . import builtin_objects

log = logging.getLogger(__name__)

MESH_SUFFIXES = (".obj", ".stl", ".ply")


@dataclass(frozen=True)
class ObjectSpec:
    """Everything needed to put one object into the world.

    Parameters
    ----------
    name : str
        Unique name of the object (the instance name, e.g. ``"mug_2"``).
    category : str
        Its category (``"mug"``).
    visual_mesh : Path
        Mesh drawn by the camera (OBJ, or STL; other formats are converted).
    collision_mesh : Path or None
        OBJ whose ``o`` groups are convex pieces; ``None`` derives the collision
        shape from the visual mesh as ``collision`` says.
    collision : {"hull", "vhacd"}
        Without a ``collision_mesh``: the visual mesh's convex hull, or its
        approximate convex decomposition by pybullet's V-HACD (computed once and
        cached; use it for concave objects such as bowls and mugs).
    scale : float or (3,) tuple
        Scale from mesh units to metres; must be positive.
    mass : float
        kg (> 0).
    friction : float
        Lateral (Coulomb) friction coefficient.
    softness : float
        0 rigid .. 1 very soft; sets the contact stiffness and damping.
    rattle : str or None
        What is inside and rattles when shaken (``"rice"``, ``"liquid"``), for the
        sound sense; ``None`` for nothing. Built-in bottles, cans and boxes with
        contents collide as walls around a cavity, which :func:`graspling.sim.shake.add_contents`
        fills with loose beads.
    color : (4,) tuple or None
        RGBA in [0, 1]; ``None`` keeps the mesh's own material and texture.
    mesh_rpy : (3,) tuple
        Roll, pitch, yaw (rad) turning the mesh upright (z up).
    instance : str
        Instance name within the category (Washington layout folder).
    source : str
        ``"builtin"``, ``"pybullet"`` or ``"folder"``.
    """

    name: str
    category: str
    visual_mesh: Path
    collision_mesh: Path | None = None
    scale: float | tuple[float, float, float] = 1.0
    mass: float = 0.1
    friction: float = 0.8
    rolling_friction: float = 0.0005
    spinning_friction: float = 0.001
    restitution: float = 0.0
    softness: float = 0.0
    rattle: str | None = None
    color: tuple[float, float, float, float] | None = None
    mesh_rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    collision: str = "hull"
    instance: str = ""
    source: str = "folder"
    metadata: dict = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        if not self.name:
            raise InvalidConfig("ObjectSpec.name must not be empty")
        object.__setattr__(self, "visual_mesh", Path(self.visual_mesh))
        if self.collision_mesh is not None:
            object.__setattr__(self, "collision_mesh", Path(self.collision_mesh))
        if not self.instance:
            object.__setattr__(self, "instance", self.name)
        scale = np.broadcast_to(np.asarray(self.scale, dtype=np.float64), (3,))
        if not np.all(np.isfinite(scale)) or np.any(scale <= 0):
            raise InvalidConfig(f"object {self.name!r}: scale must be positive, got {self.scale!r}")
        for label, value in (("mass", self.mass),):
            if not math.isfinite(value) or value <= 0:
                raise InvalidConfig(f"object {self.name!r}: {label} must be positive, got {value!r}")
        for label, value in (("friction", self.friction), ("rolling_friction", self.rolling_friction),
                             ("spinning_friction", self.spinning_friction),
                             ("restitution", self.restitution)):
            if not math.isfinite(value) or value < 0:
                raise InvalidConfig(f"object {self.name!r}: {label} must be >= 0, got {value!r}")
        if self.collision not in ("hull", "vhacd"):
            raise InvalidConfig(f"object {self.name!r}: collision must be 'hull' or 'vhacd', "
                                f"got {self.collision!r}")
        if not 0.0 <= self.softness <= 1.0:
            raise InvalidConfig(f"object {self.name!r}: softness must lie in [0, 1], got {self.softness!r}")
        if self.color is not None:
            color = tuple(float(c) for c in self.color)
            if len(color) == 3:
                color += (1.0,)
            if len(color) != 4 or not all(0.0 <= c <= 1.0 for c in color):
                raise InvalidConfig(f"object {self.name!r}: color must be RGB(A) in [0, 1], got {self.color!r}")
            object.__setattr__(self, "color", color)

    @property
    def scale3(self) -> tuple[float, float, float]:
        s = np.broadcast_to(np.asarray(self.scale, dtype=np.float64), (3,))
        return (float(s[0]), float(s[1]), float(s[2]))

    def contact_parameters(self) -> tuple[float, float] | None:
        """``(contact_stiffness, contact_damping)`` for pybullet, ``None`` when rigid.

        Stiffness falls from 1e5 N/m (hard plastic feel) at softness 0+ to 1e2 N/m
        (a sponge ball) at softness 1, log-linearly; damping is set for a damping
        ratio near 1 at the object's mass, so soft contacts do not bounce.
        """
        if self.softness <= 0.0:
            return None
        stiffness = 10.0 ** (5.0 - 3.0 * self.softness)
        damping = 2.0 * math.sqrt(stiffness * self.mass)
        return stiffness, damping

    def fingerprint(self) -> str:
        """Hash of what makes this object look and behave as it does (for caches)."""
        h = hashlib.sha1()
        for part in (self.name, self.category, str(self.scale3), str(self.mass), str(self.friction),
                     str(self.softness), str(self.color), str(self.mesh_rpy), self.collision):
            h.update(part.encode())
        for path in (self.visual_mesh, self.collision_mesh):
            if path is not None and path.exists():
                stat = path.stat()
                h.update(f"{path}:{stat.st_size}".encode())
        return h.hexdigest()[:16]

    def to_dict(self) -> dict:
        return {"name": self.name, "category": self.category, "instance": self.instance,
                "source": self.source, "visual_mesh": str(self.visual_mesh),
                "collision_mesh": None if self.collision_mesh is None else str(self.collision_mesh),
                "scale": list(self.scale3), "mass": self.mass, "friction": self.friction,
                "softness": self.softness, "rattle": self.rattle,
                "color": None if self.color is None else list(self.color),
                "mesh_rpy": list(self.mesh_rpy), "collision": self.collision}


class ObjectLibrary(Sequence[ObjectSpec]):
    """An ordered, name-indexed collection of :class:`ObjectSpec`."""

    def __init__(self, specs: Iterable[ObjectSpec], name: str = "library") -> None:
        self.name = name
        self._specs = list(specs)
        self._by_name: dict[str, ObjectSpec] = {}
        for spec in self._specs:
            if spec.name in self._by_name:
                raise InvalidConfig(f"{name}: two objects named {spec.name!r}")
            self._by_name[spec.name] = spec

    def __len__(self) -> int:
        return len(self._specs)

    def __iter__(self) -> Iterator[ObjectSpec]:
        return iter(self._specs)

    def __getitem__(self, key):  # type: ignore[override]
        if isinstance(key, str):
            try:
                return self._by_name[key]
            except KeyError:
                raise ObjectLoadError(f"{self.name}: no object named {key!r}; "
                                      f"known: {sorted(self._by_name)[:20]}") from None
        return self._specs[key]

    def __contains__(self, name: object) -> bool:
        return name in self._by_name

    @property
    def categories(self) -> list[str]:
        return sorted({s.category for s in self._specs})

    def of_category(self, category: str) -> list[ObjectSpec]:
        return [s for s in self._specs if s.category == category]

    def select(self, categories: Iterable[str] | None = None,
               names: Iterable[str] | None = None) -> "ObjectLibrary":
        cats = None if categories is None else set(categories)
        wanted = None if names is None else set(names)
        return ObjectLibrary([s for s in self._specs
                              if (cats is None or s.category in cats)
                              and (wanted is None or s.name in wanted)], self.name)

    def with_friction(self, friction: float) -> "ObjectLibrary":
        """The same objects with every lateral friction coefficient set to
        ``friction`` (a robustness condition: how the grasps hold on slippery or
        grippy objects), recorded as the objects' friction source."""
        if isinstance(friction, bool) or not isinstance(friction, (int, float)) \
                or not np.isfinite(friction) or friction <= 0:
            raise InvalidConfig(f"friction must be a positive number, got {friction!r}")
        specs = []
        for spec in self._specs:
            metadata = dict(spec.metadata)
            metadata["physics"] = {**metadata.get("physics", {}), "friction": float(friction),
                                   "friction_source": "set for every object"}
            specs.append(replace(spec, friction=float(friction), metadata=metadata))
        return ObjectLibrary(specs, self.name)

    def __repr__(self) -> str:
        return f"ObjectLibrary({self.name!r}, {len(self)} objects, {len(self.categories)} categories)"


# -- source 1: built-in -----------------------------------------------------
def builtin_library(cache_dir: str | Path | None = None,
                    categories: Iterable[str] | None = None) -> ObjectLibrary:
    """The parametric set (10 categories x 3 instances), meshes cached as OBJ."""
    cats = None if categories is None else list(categories)
    specs = []
    for shape in builtin_objects.builtin_shapes(cats):
        visual, collision = builtin_objects.write_shape(shape, None if cache_dir is None else Path(cache_dir))
        specs.append(ObjectSpec(
            name=shape.instance, category=shape.category, instance=shape.instance,
            visual_mesh=visual, collision_mesh=collision, mass=shape.mass, friction=shape.friction,
            softness=shape.softness, rolling_friction=shape.rolling_friction, rattle=shape.rattle,
            color=shape.color, source="builtin",
            metadata={"parameters": shape.parameters}))
    return ObjectLibrary(specs, "builtin")


# -- source 2: pybullet_data -----------------------------------------------
# (name, category, visual, collision, target size of the largest side in metres,
#  mesh roll-pitch-yaw to stand it upright, mass, colour or None for its texture)
_PYBULLET_OBJECTS = [
    ("pb_mug", "mug", "objects/mug.obj", "objects/mug_col.obj", None, (0, 0, 0), 0.25, (0.9, 0.9, 0.85, 1)),
    ("pb_duck", "duck", "duck.obj", "duck_vhacd.obj", 0.09, (math.pi / 2, 0, 0), 0.08, None),
    ("pb_teddy", "teddy", "teddy2_VHACD_CHs.obj", "teddy2_VHACD_CHs.obj", 0.11, (math.pi / 2, 0, 0), 0.10,
     (0.60, 0.40, 0.22, 1)),
    ("pb_bunny", "bunny", "bunny.obj", None, 0.09, (0, 0, 0), 0.10, (0.85, 0.80, 0.70, 1)),
    ("pb_lego", "lego", "lego/lego.obj", "lego/lego_vhacd.obj", 0.032, (0, 0, 0), 0.01, (0.85, 0.1, 0.1, 1)),
    ("pb_jenga", "jenga", "jenga/jenga.obj", None, 0.075, (0, 0, 0), 0.02, None),
    ("pb_domino", "domino", "domino/domino.obj", None, 0.05, (0, 0, 0), 0.02, None),
    ("pb_soccerball", "ball", "soccerball.obj", None, 0.08, (0, 0, 0), 0.08, None),
    ("pb_torus", "torus", "torus/torus_textured.obj", None, 0.09, (math.pi / 2, 0, 0), 0.05, None),
    ("pb_tray", "tray", "tray/tray_textured4.obj", "tray/tray_textured4.obj", 0.25, (0, 0, 0), 0.3, None),
]

# jenga's mesh is a unit cube the URDF stretches to a block.
_PYBULLET_SCALE = {"pb_jenga": (0.075, 0.025, 0.015)}


def pybullet_library() -> ObjectLibrary:
    """The objects inside ``pybullet_data``, scaled to real tabletop sizes."""
    import pybullet_data

    root = Path(pybullet_data.getDataPath())
    specs = []
    for name, category, visual, collision, size, rpy, mass, color in _PYBULLET_OBJECTS:
        visual_path = root / visual
        if name in _PYBULLET_SCALE:
            scale: float | tuple = _PYBULLET_SCALE[name]
        elif size is None:
            scale = 1.0
        else:
            scale = size / float(mesh_extent(visual_path, name).max())
        specs.append(ObjectSpec(name=name, category=category, instance=name, visual_mesh=visual_path,
                                collision_mesh=None if collision is None else root / collision,
                                scale=scale, mass=mass, color=color, mesh_rpy=rpy, source="pybullet",
                                softness=0.6 if category == "teddy" else 0.0))
    return ObjectLibrary(specs, "pybullet")


# -- source 3: a folder ------------------------------------------------------
def folder_library(path: str | Path, scale: float = 1.0, collision_mode: str = "vhacd", *,
                   mass: float | None = None, density: float | None = None,
                   friction: float | None = None) -> ObjectLibrary:
    """Objects from a folder: OCRTOC layout (``categories.csv``) or ``category/instance/mesh``.

    Physical properties (recorded per object in ``spec.metadata["physics"]``): the
    mass is the mesh's volume times a density, the category's bulk density
    (:data:`CATEGORY_DENSITY`) unless ``density`` is given; ``mass`` fixes it for
    every object of a plain folder. In the OCRTOC layout a ``model.urdf``'s mass is
    used unless every object's URDF gives the same one (a template value), and
    ``categories.csv`` may give ``mass``, ``density`` or ``friction`` columns per
    object. Friction is what the URDF, the csv or ``friction`` says, else
    :data:`DEFAULT_FRICTION`; never raised to a floor.

    A mesh without a ``collision.obj`` beside it collides as its V-HACD convex
    decomposition (``collision_mode="vhacd"``, computed once and cached) or as its
    convex hull (``"hull"``, instant, but it fills concave objects in).

    Raises
    ------
    ObjectLoadError
        The folder does not exist, has neither a ``categories.csv`` nor the plain
        layout, or names a mesh that is not there.
    """
    root = Path(path)
    if not root.is_dir():
        raise ObjectLoadError(f"object folder {root} does not exist")
    if (root / "categories.csv").exists():
        return _ocrtoc_library(root, scale, collision_mode)
    specs = []
    for category_dir in sorted(p for p in root.iterdir() if p.is_dir()):
        for instance_dir in sorted(p for p in category_dir.iterdir() if p.is_dir()):
            meshes = sorted(p for p in instance_dir.iterdir() if p.suffix.lower() in MESH_SUFFIXES)
            if not meshes:
                continue
            preferred = [m for m in meshes if m.stem in ("mesh", "textured", "model")]
            mesh = (preferred or meshes)[0]
            collision = next((m for m in meshes if m.stem == "collision" and m.suffix == ".obj"), None)
            physics = physical_properties(instance_dir.name, category_dir.name, collision or mesh, scale,
                                          mass=mass, density=density, friction=friction,
                                          mass_source="caller", friction_source="caller")
            specs.append(ObjectSpec(name=instance_dir.name, category=category_dir.name,
                                    instance=instance_dir.name, visual_mesh=mesh, collision_mesh=collision,
                                    scale=scale, mass=physics["mass"], friction=physics["friction"],
                                    source="folder", collision=collision_mode,
                                    metadata={"physics": physics}))
    if not specs:
        raise ObjectLoadError(
            f"object folder {root} has no categories: expected a categories.csv (OCRTOC layout) "
            f"or category/instance/mesh.obj|stl|ply folders")
    return ObjectLibrary(specs, root.name)


def _ocrtoc_library(root: Path, scale: float, collision_mode: str) -> ObjectLibrary:
    with open(root / "categories.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    if not rows or "object" not in rows[0] or "category" not in rows[0]:
        raise ObjectLoadError(f"{root / 'categories.csv'}: needs columns 'object' and 'category'")
    rows_out = []
    for row in rows:
        name, category = row["object"].strip(), row["category"].strip()
        folder = root / name
        if not folder.is_dir():
            raise ObjectLoadError(f"object {name!r}: folder {folder} named in categories.csv is missing")
        best = (row.get("best_mesh") or "").strip() or "textured.obj"
        visual = folder / best
        if not visual.exists():
            visual = folder / "collision.obj"
        urdf = folder / "model.urdf"
        urdf_mass, urdf_friction = _urdf_mass_friction(urdf, name) if urdf.exists() else (None, None)
        collision = folder / "collision.obj"
        rows_out.append((name, category, row, visual, collision, urdf_mass, urdf_friction))
    # a URDF mass shared by every object of the library is the template's value, not a
    # measurement of the object (OCRTOC's URDFs all say 0.1 kg): the mesh's volume
    # times its category's density says more
    masses = {m for *_, m, _ in rows_out}
    template = len(rows_out) > 1 and len(masses) == 1
    specs = []
    for name, category, row, visual, collision, urdf_mass, urdf_friction in rows_out:
        coarse = row.get("coarse_category", category)
        override = row.get("mass") or row.get("density")
        physics = physical_properties(
            name, category, collision if collision.exists() else visual, scale,
            mass=float(row["mass"]) if row.get("mass") else (None if template else urdf_mass),
            density=float(row["density"]) if row.get("density") else None,
            friction=float(row["friction"]) if row.get("friction") else urdf_friction,
            coarse_category=coarse,
            mass_source=("categories.csv" if override else "urdf"),
            friction_source="categories.csv" if row.get("friction") else "urdf")
        if template and urdf_mass is not None and not override:
            physics["urdf_mass_ignored"] = urdf_mass
        specs.append(ObjectSpec(name=name, category=category, instance=name, visual_mesh=visual,
                                collision_mesh=collision if collision.exists() else None,
                                scale=scale, mass=physics["mass"], friction=physics["friction"],
                                source="folder", collision=collision_mode,
                                metadata={"coarse_category": coarse, "physics": physics}))
    return ObjectLibrary(specs, root.name)


def _urdf_mass_friction(urdf: Path, name: str) -> tuple[float | None, float | None]:
    """The URDF's ``inertial/mass`` and ``contact/lateral_friction`` (None where absent)."""
    try:
        tree = ET.parse(urdf)
    except ET.ParseError as exc:
        raise ObjectLoadError(f"object {name!r}: cannot parse {urdf}: {exc}") from exc
    mass_el = tree.find(".//inertial/mass")
    friction_el = tree.find(".//contact/lateral_friction")
    try:
        mass = float(mass_el.get("value")) if mass_el is not None and mass_el.get("value") else None
        friction = (float(friction_el.get("value"))
                    if friction_el is not None and friction_el.get("value") else None)
    except ValueError as exc:
        raise ObjectLoadError(f"object {name!r}: {urdf} has a non-numeric mass or friction: {exc}") from exc
    if mass is not None and not (math.isfinite(mass) and mass > 0):
        raise ObjectLoadError(f"object {name!r}: {urdf} gives mass {mass}, which is not positive")
    if friction is not None and not (math.isfinite(friction) and friction >= 0):
        raise ObjectLoadError(f"object {name!r}: {urdf} gives friction {friction}, which is negative")
    return mass, friction


# -- physical properties of meshes ----------------------------------------------
#: Bulk densities (kg/m^3) of household objects as wholes - packaging, walls and
#: contents over the volume the mesh encloses - by a word of their category. From
#: the published masses and sizes of YCB objects of each kind (e.g. sugar box 514 g in
#: 0.65 l, potted-meat can 370 g in 0.36 l, mug 118 g in 0.4 l of hull, plastic
#: fruit 30-70 g in 0.1-0.2 l). The first word of the table found in the category
#: name wins, so a hollow kind comes before what it holds: a pen container or a
#: holder is a vessel (its scan is closed over the cavity, so most of its volume is
#: air, as a cup's), not a solid pen.
CATEGORY_DENSITY: tuple[tuple[str, float], ...] = (
    ("container", 150.0), ("holder", 150.0),
    ("pitcher", 100.0), ("chips", 170.0), ("cup", 150.0), ("mug", 300.0), ("bowl", 250.0),
    ("plate", 400.0), ("dish", 300.0), ("box", 500.0), ("can", 900.0), ("jar", 700.0),
    ("bottle", 600.0), ("cleanser", 600.0), ("shampoo", 600.0), ("conditioner", 600.0),
    ("repellent", 600.0), ("tube", 600.0), ("glue", 600.0), ("soap", 900.0),
    ("fruit", 300.0), ("apple", 300.0), ("orange", 300.0), ("pear", 300.0), ("lemon", 300.0),
    ("banana", 300.0), ("peach", 300.0), ("plum", 300.0), ("strawberry", 300.0),
    ("marker", 600.0), ("pen", 600.0), ("clamp", 500.0), ("drill", 600.0),
    ("scissors", 600.0), ("screwdriver", 700.0), ("hammer", 1200.0), ("remote", 600.0),
    ("stapler", 900.0), ("book", 600.0), ("block", 600.0), ("wood", 600.0),
)
#: Density for a category none of the words of :data:`CATEGORY_DENSITY` names.
DEFAULT_DENSITY = 400.0
#: Lateral friction when neither the object's files nor its caller give one
#: (plastic or cardboard on the pads' rubber).
DEFAULT_FRICTION = 0.8


def category_density(*names: str) -> tuple[float, str]:
    """The bulk density of an object of these categories and the word that chose it."""
    for word, density in CATEGORY_DENSITY:
        for name in names:
            if name and word in name.lower():
                return density, word
    return DEFAULT_DENSITY, "default"


def mesh_volume(path: Path, name: str, scale=(1.0, 1.0, 1.0)) -> tuple[float, str]:
    """Volume (m^3) the mesh encloses, scaled, and how it was found: the bulk volume
    the category densities (:data:`CATEGORY_DENSITY`) are given for.

    The signed volume of the closed triangle surface (divergence theorem); the convex
    hull's volume when the surface is not closed (the signed sum is then
    meaningless), as for a collision OBJ of convex pieces, whose hull takes in a
    cup's cavity as the bulk density of a cup expects.
    """
    import open3d as o3d

    mesh = o3d.io.read_triangle_mesh(str(path))
    vertices = np.asarray(mesh.vertices, dtype=np.float64) * np.asarray(scale, dtype=np.float64)
    triangles = np.asarray(mesh.triangles)
    hull = float(_convex_hull(vertices, name, path).volume)
    if len(triangles) and mesh.is_watertight():
        a, b, c = (vertices[triangles[:, k]] for k in range(3))
        signed = abs(float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum()) / 6.0)
        if 0.0 < signed <= hull * 1.0001:
            return signed, "closed surface"
    return hull, "convex hull"


@functools.lru_cache(maxsize=512)
def _cached_volume(path: str, mtime: int, name: str, scale: tuple) -> tuple[float, str]:
    return mesh_volume(Path(path), name, scale)


def _tetra_solid(corners: np.ndarray, apex: np.ndarray, signed: bool) -> tuple[float, np.ndarray]:
    """Volume and centroid of the solid the triangles ``corners (T, 3, 3)`` bound, from
    the tetrahedra joining each to ``apex``: their volumes signed by the triangles'
    winding (a closed, consistently wound surface), or all positive (the facets of a
    convex hull seen from a point inside it, whatever their winding)."""
    a, b, c = (corners[:, k] - apex for k in range(3))
    volumes = np.einsum("ij,ij->i", a, np.cross(b, c)) / 6.0
    if not signed:
        volumes = np.abs(volumes)
    total = float(volumes.sum())
    if total == 0.0:
        return 0.0, apex
    return abs(total), apex + (volumes[:, None] * (a + b + c)).sum(axis=0) / (4.0 * total)


def _convex_hull(points: np.ndarray, name: str, path: Path):
    """scipy's convex hull of a mesh's points; :class:`ObjectLoadError` when they bound
    no volume."""
    from scipy.spatial import ConvexHull, QhullError

    if len(points) < 4:
        raise ObjectLoadError(f"object {name!r}: mesh {path} has no volume (fewer than 4 vertices)")
    try:
        return ConvexHull(points)
    except QhullError as exc:
        raise ObjectLoadError(f"object {name!r}: mesh {path} is flat, it has no volume") from exc


def _hull_solid(points: np.ndarray, name: str, path: Path) -> tuple[float, np.ndarray]:
    hull = _convex_hull(points, name, path)
    return _tetra_solid(points[hull.simplices], points[hull.vertices].mean(axis=0), signed=False)


def _obj_pieces(path: Path) -> list[np.ndarray]:
    """The vertices each ``o`` group of an OBJ's faces uses (one array per group that
    has faces); [] when the file is not an OBJ or has fewer than two such groups."""
    if Path(path).suffix.lower() != ".obj":
        return []
    vertices, pieces, current = [], [], None
    with open(path, errors="replace") as handle:
        for line in handle:
            if line.startswith("v "):
                vertices.append(line.split()[1:4])
            elif line.startswith("o ") or line.startswith("g "):
                current = set()
                pieces.append(current)
            elif line.startswith("f "):
                if current is None:
                    current = set()
                    pieces.append(current)
                current.update(int(token.split("/")[0]) for token in line.split()[1:])
    pieces = [piece for piece in pieces if piece]
    if len(pieces) < 2:
        return []
    table = np.asarray(vertices, dtype=np.float64)
    # OBJ indices count from 1, or back from the end when negative
    return [table[[i - 1 if i > 0 else len(table) + i for i in sorted(piece)]] for piece in pieces]


def mesh_solid(path: Path, name: str, scale=(1.0, 1.0, 1.0)) -> tuple[float, np.ndarray, str]:
    """Volume (m^3), centre of mass (mesh coordinates, scaled; uniform density) and
    how they were found, for the solid the mesh stands for (its material: a cup's
    walls, while its mass is its bulk volume's, :func:`mesh_volume`):

    - ``"convex pieces"``: an OBJ of several ``o`` groups (a collision mesh of convex
      pieces, what pybullet collides with): each piece's convex hull, their volumes
      summed and their centroids weighted by them;
    - ``"closed surface"``: a closed surface (after merging duplicated vertices, as
      STL files repeat them; consistently wound): the divergence theorem;
    - ``"convex hull"``: otherwise, the hull of every vertex (an open surface
      encloses nothing the signed sum could measure).
    """
    import open3d as o3d

    path = Path(path)
    factor = np.asarray(scale, dtype=np.float64)
    pieces = _obj_pieces(path)
    if pieces:
        solids = []
        for piece in pieces:
            try:
                solids.append(_hull_solid(piece * factor, name, path))
            except ObjectLoadError:
                continue                # a flat piece bounds no volume
        volumes = np.array([volume for volume, _ in solids])
        if len(solids) and volumes.sum() > 0:
            centres = np.array([c for _, c in solids])
            centre = (volumes[:, None] * centres).sum(axis=0) / volumes.sum()
            return float(volumes.sum()), centre, "convex pieces"
    mesh = o3d.io.read_triangle_mesh(str(path))
    mesh.remove_duplicated_vertices()
    vertices = np.asarray(mesh.vertices, dtype=np.float64) * factor
    hull_volume, hull_centre = _hull_solid(vertices, name, path)
    if len(mesh.triangles) and mesh.is_watertight() and mesh.is_orientable():
        mesh.orient_triangles()
        triangles = np.asarray(mesh.triangles)
        volume, centre = _tetra_solid(vertices[triangles], vertices.mean(axis=0), signed=True)
        if 0.0 < volume <= hull_volume * 1.0001 and np.all(np.isfinite(centre)):
            return volume, centre, "closed surface"
    return hull_volume, hull_centre, "convex hull"


@functools.lru_cache(maxsize=512)
def _cached_solid(path: str, mtime: int, name: str, scale: tuple) -> tuple[float, tuple, str]:
    volume, centre, how = mesh_solid(Path(path), name, scale)
    return volume, tuple(float(v) for v in centre), how


def body_mass_centre(spec: ObjectSpec, offset=None) -> list[float]:
    """Where :func:`create_body` puts the body's centre of mass, in the object frame
    (:func:`mesh_frame_offset`: origin at the bottom centre of the upright mesh, or
    ``offset`` when the caller has it): the centre of mass of the shape it collides
    with (:func:`mesh_solid`), turned upright and shifted as the mesh is."""
    from scipy.spatial.transform import Rotation

    mesh = Path(spec.collision_mesh if spec.collision_mesh is not None else spec.visual_mesh)
    _, centre, _ = _cached_solid(str(mesh.resolve()), mesh.stat().st_mtime_ns, spec.name,
                                 tuple(float(s) for s in spec.scale3))
    upright = Rotation.from_euler("xyz", spec.mesh_rpy).as_matrix() @ np.asarray(centre)
    shift = mesh_frame_offset(spec) if offset is None else offset
    return [float(v) for v in upright + np.asarray(shift, dtype=np.float64)]


def physical_properties(name: str, category: str, mesh: Path, scale=1.0, *, mass=None,
                        density=None, friction=None, coarse_category: str = "",
                        mass_source: str = "given", friction_source: str = "given") -> dict:
    """Mass and friction of a mesh object, with where each came from.

    ``mass`` wins when given; otherwise volume of ``mesh`` x ``density`` (or the
    category's density, :func:`category_density`). ``friction`` is used as given
    (no floor); absent, :data:`DEFAULT_FRICTION`.
    """
    scale3 = np.broadcast_to(np.asarray(scale, dtype=np.float64), (3,))
    out: dict[str, Any] = {}
    if mass is not None:
        out.update(mass=float(mass), mass_source=mass_source)
    else:
        if density is None:
            density, word = category_density(category, coarse_category)
            out["density_source"] = f"category word {word!r}"
        else:
            out["density_source"] = mass_source
        volume, how = _cached_volume(str(Path(mesh).resolve()), Path(mesh).stat().st_mtime_ns,
                                     name, tuple(float(s) for s in scale3))
        out.update(mass=max(float(volume * density), 1e-3), mass_source="volume x density",
                   volume_m3=volume, volume_from=how, density=float(density))
    if friction is None:
        out.update(friction=DEFAULT_FRICTION, friction_source="library default")
    else:
        out.update(friction=float(friction), friction_source=friction_source)
    return out


def load_library(source: str | Path | ObjectLibrary, cache_dir: str | Path | None = None) -> ObjectLibrary:
    """``"builtin"``, ``"pybullet"``, a folder path, or a library (returned as is)."""
    if isinstance(source, ObjectLibrary):
        return source
    if str(source) == "builtin":
        return builtin_library(cache_dir)
    if str(source) == "pybullet":
        return pybullet_library()
    return folder_library(source)


# -- meshes --------------------------------------------------------------------
def read_mesh_vertices(path: Path, name: str) -> np.ndarray:
    """The vertices of an OBJ/STL/PLY mesh, ``(V, 3)``; :class:`ObjectLoadError` if unreadable."""
    path = Path(path)
    if not path.exists():
        raise ObjectLoadError(f"object {name!r}: mesh {path} does not exist")
    suffix = path.suffix.lower()
    if suffix == ".obj":
        rows = []
        try:
            with open(path, errors="replace") as handle:
                for line in handle:
                    if line.startswith("v "):
                        rows.append(line.split()[1:4])
            vertices = np.asarray(rows, dtype=np.float64)
        except (ValueError, OSError) as exc:
            raise ObjectLoadError(f"object {name!r}: cannot read mesh {path}: {exc}") from exc
    elif suffix in (".stl", ".ply"):
        import open3d as o3d

        mesh = o3d.io.read_triangle_mesh(str(path))
        vertices = np.asarray(mesh.vertices, dtype=np.float64)
    else:
        raise ObjectLoadError(f"object {name!r}: unsupported mesh format {path.suffix!r} ({path})")
    if vertices.ndim != 2 or len(vertices) < 4 or not np.all(np.isfinite(vertices)):
        raise ObjectLoadError(f"object {name!r}: mesh {path} has no usable vertices")
    return vertices


def mesh_extent(path: Path, name: str) -> np.ndarray:
    v = read_mesh_vertices(path, name)
    return v.max(axis=0) - v.min(axis=0)


def _as_obj(path: Path, name: str, cache_dir: Path | None) -> Path:
    """pybullet reads OBJ and STL; convert PLY (and anything else Open3D reads) to OBJ once."""
    if path.suffix.lower() in (".obj", ".stl"):
        return path
    import open3d as o3d

    digest = hashlib.sha1(f"{path.resolve()}:{path.stat().st_mtime_ns}".encode()).hexdigest()[:12]
    target = Path(cache_dir or builtin_objects.default_cache_dir()) / "meshes" / "converted" / f"{digest}.obj"
    if not target.exists():
        mesh = o3d.io.read_triangle_mesh(str(path))
        if len(mesh.triangles) == 0:
            raise ObjectLoadError(f"object {name!r}: mesh {path} has no triangles")
        target.parent.mkdir(parents=True, exist_ok=True)
        mesh.compute_vertex_normals()
        if not o3d.io.write_triangle_mesh(str(target), mesh, write_triangle_uvs=False):
            raise ObjectLoadError(f"object {name!r}: cannot convert {path} to OBJ")
    return target


def vhacd_pieces(mesh: Path, name: str, client: int, cache_dir: Path | None = None) -> Path:
    """Convex decomposition of a mesh by pybullet's V-HACD, cached by file content."""
    import pybullet as p

    digest = hashlib.sha1(Path(mesh).read_bytes()).hexdigest()[:16]
    target = Path(cache_dir or builtin_objects.default_cache_dir()) / "meshes" / "vhacd" / f"{digest}.obj"
    if not target.exists():
        target.parent.mkdir(parents=True, exist_ok=True)
        partial = target.with_suffix(".partial.obj")
        log.info("object %r: convex decomposition of %s (once)", name, mesh)
        try:
            p.vhacd(str(mesh), str(partial), str(target.with_suffix(".log")), resolution=50000,
                    maxNumVerticesPerCH=32, physicsClientId=client)
        except p.error as exc:
            raise ObjectLoadError(f"object {name!r}: V-HACD failed on {mesh}: {exc}") from exc
        if not partial.exists() or partial.stat().st_size == 0:
            raise ObjectLoadError(f"object {name!r}: V-HACD produced no pieces for {mesh}")
        partial.replace(target)
    return target


def mesh_frame_offset(spec: ObjectSpec) -> list[float]:
    """Shift putting the object frame's origin at the bottom centre of the upright mesh.

    The mesh is turned by ``mesh_rpy`` and scaled; the offset moves the centre of its
    bounding box in x, y and its lowest point to the origin, so that an object's pose
    is the point it stands on, whatever the mesh file's own origin.
    """
    from scipy.spatial.transform import Rotation

    vertices = read_mesh_vertices(spec.visual_mesh, spec.name) * np.asarray(spec.scale3)
    upright = vertices @ Rotation.from_euler("xyz", spec.mesh_rpy).as_matrix().T
    low, high = upright.min(axis=0), upright.max(axis=0)
    return [float(-(low[0] + high[0]) / 2), float(-(low[1] + high[1]) / 2), float(-low[2])]


def create_body(spec: ObjectSpec, client: int, position=(0.0, 0.0, 0.0),
                orientation=(0.0, 0.0, 0.0, 1.0), cache_dir: Path | None = None) -> int:
    """Create the object's rigid body in a pybullet world; returns its body id.

    ``position`` and ``orientation`` (a quaternion in pybullet's x, y, z, w order)
    are the object frame's; the centre of mass is put at :func:`body_mass_centre`.

    Raises
    ------
    ObjectLoadError
        A mesh is missing or pybullet cannot load it (the message names the object).
    """
    import pybullet as p

    read_mesh_vertices(spec.visual_mesh, spec.name)  # clear error before pybullet's own
    visual = _as_obj(spec.visual_mesh, spec.name, cache_dir)
    collision = spec.collision_mesh
    if collision is not None:
        read_mesh_vertices(collision, spec.name)
        collision = _as_obj(collision, spec.name, cache_dir)
    elif spec.collision == "vhacd":
        collision = vhacd_pieces(visual, spec.name, client, cache_dir)
    else:
        collision = visual
    frame = p.getQuaternionFromEuler(spec.mesh_rpy)
    scale = list(spec.scale3)
    offset = mesh_frame_offset(spec)
    visual_kwargs = dict(shapeType=p.GEOM_MESH, fileName=str(visual), meshScale=scale,
                         visualFramePosition=offset, visualFrameOrientation=frame,
                         physicsClientId=client)
    if spec.color is not None:
        visual_kwargs["rgbaColor"] = list(spec.color)
    try:
        visual_id = p.createVisualShape(**visual_kwargs)
        collision_id = p.createCollisionShape(p.GEOM_MESH, fileName=str(collision), meshScale=scale,
                                              collisionFramePosition=offset,
                                              collisionFrameOrientation=frame, physicsClientId=client)
    except p.error as exc:
        raise ObjectLoadError(f"object {spec.name!r}: pybullet cannot load {spec.visual_mesh}: {exc}") from exc
    if visual_id < 0 or collision_id < 0:
        raise ObjectLoadError(f"object {spec.name!r}: pybullet cannot load mesh {spec.visual_mesh}")
    # the centre of mass where the solid's is, not at the frame's origin (the bottom)
    body = p.createMultiBody(baseMass=spec.mass, baseCollisionShapeIndex=collision_id,
                             baseVisualShapeIndex=visual_id, basePosition=list(position),
                             baseOrientation=list(orientation),
                             baseInertialFramePosition=body_mass_centre(spec, offset),
                             physicsClientId=client)
    if body < 0:
        raise ObjectLoadError(f"object {spec.name!r}: pybullet refused to create the body")
    dynamics = dict(lateralFriction=spec.friction, rollingFriction=spec.rolling_friction,
                    spinningFriction=spec.spinning_friction, restitution=spec.restitution)
    contact = spec.contact_parameters()
    if contact is not None:
        dynamics.update(contactStiffness=contact[0], contactDamping=contact[1])
    p.changeDynamics(body, -1, physicsClientId=client, **dynamics)
    return body


def frame_pose(body: int, client: int) -> tuple[tuple, tuple]:
    """The pose ``(position, quaternion xyzw)`` of a body's object frame (the bottom
    centre, :func:`mesh_frame_offset`). pybullet's base pose is its centre of mass's,
    which :func:`create_body` puts where the solid's is."""
    import pybullet as p

    position, quaternion = p.getBasePositionAndOrientation(body, physicsClientId=client)
    local = p.getDynamicsInfo(body, -1, physicsClientId=client)[3:5]
    inverse = p.invertTransform(local[0], local[1])
    return p.multiplyTransforms(position, quaternion, inverse[0], inverse[1])


def set_frame_pose(body: int, position, orientation, client: int) -> None:
    """Put a body's object frame (see :func:`frame_pose`) at ``position`` and
    ``orientation`` (xyzw)."""
    import pybullet as p

    local = p.getDynamicsInfo(body, -1, physicsClientId=client)[3:5]
    centre = p.multiplyTransforms(list(position), list(orientation), local[0], local[1])
    p.resetBasePositionAndOrientation(body, centre[0], centre[1], physicsClientId=client)


def with_scale(spec: ObjectSpec, factor: float) -> ObjectSpec:
    """A copy of ``spec`` scaled by ``factor`` (validated like any spec)."""
    return replace(spec, scale=tuple(s * factor for s in spec.scale3))
