"""The built-in object set: parametric household objects generated in code.

Every shape is built in its own object frame: z up, the object's lowest point on
the plane z = 0, its axis of symmetry (if any) along z, centred on x = y = 0. A
shape has a visual mesh (one closed triangle surface, smooth vertex normals) and a
collision model made of convex pieces. Open containers (cup, mug, bowl, plate) are
concave, and a convex hull would fill them in (a ball could not lie in a bowl, a
finger could not enter a mug), so their collision model is a base disk plus wedge
pieces of the wall split around the axis and along the height, each piece convex.
pybullet turns every ``o`` group of a collision OBJ into one convex hull, so writing
the pieces as separate groups gives the compound shape directly.

Meshes are written as OBJ into a cache folder once and reused.

Examples
--------
>>> shapes = builtin_shapes()
>>> sorted({s.category for s in shapes})[:3]
['ball', 'book', 'bottle']
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial import ConvexHull

from graspling.paths import cache_dir

log = logging.getLogger(__name__)

#: Bump when a generator changes, so stale cached meshes are not reused.
GENERATOR_VERSION = 3

#: Wall thickness (m) of the closed containers that hold rattling contents.
HOLLOW_WALL = 0.005


@dataclass(frozen=True)
class Mesh:
    """A triangle mesh: ``vertices`` (V, 3) float64 metres, ``faces`` (F, 3) int."""

    vertices: np.ndarray
    faces: np.ndarray

    def extent(self) -> np.ndarray:
        return self.vertices.max(axis=0) - self.vertices.min(axis=0)

    def signed_volume(self) -> float:
        a, b, c = (self.vertices[self.faces[:, k]] for k in range(3))
        return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)

    def vertex_normals(self) -> np.ndarray:
        a, b, c = (self.vertices[self.faces[:, k]] for k in range(3))
        face_normals = np.cross(b - a, c - a)  # area weighted
        normals = np.zeros_like(self.vertices)
        for k in range(3):
            np.add.at(normals, self.faces[:, k], face_normals)
        length = np.linalg.norm(normals, axis=1, keepdims=True)
        return normals / np.where(length > 0, length, 1.0)


@dataclass(frozen=True)
class BuiltinShape:
    """One generated object instance: its meshes and physical defaults."""

    category: str
    instance: str
    visual: Mesh
    collision: tuple[Mesh, ...]
    mass: float
    color: tuple[float, float, float, float]
    friction: float = 0.8
    softness: float = 0.0
    rattle: str | None = None
    parameters: dict = field(default_factory=dict)
    #: rolling resistance, m (pybullet's rollingFriction: the coefficient of rolling
    #: resistance times the radius); a ball's centre of mass is at its centre, so
    #: without it the drop onto the table leaves it rolling
    rolling_friction: float = 0.0005


# -- mesh construction ------------------------------------------------------
def revolve(profile: list[tuple[float, float]], segments: int = 48) -> Mesh:
    """Surface of revolution of an ``(r, z)`` profile about the z axis.

    The profile runs from the axis (r = 0) around the cross-section back to the
    axis, so the surface is closed; points with r = 0 become single pole vertices.
    Faces are oriented outward (positive signed volume).
    """
    theta = np.linspace(0.0, 2 * np.pi, segments, endpoint=False)
    cos, sin = np.cos(theta), np.sin(theta)
    vertices: list[np.ndarray] = []
    rings: list[list[int]] = []
    for r, z in profile:
        if r <= 1e-12:
            rings.append([len(vertices)] * segments)
            vertices.append(np.array([0.0, 0.0, z]))
        else:
            start = len(vertices)
            vertices.extend(np.column_stack([r * cos, r * sin, np.full(segments, z)]))
            rings.append(list(range(start, start + segments)))
    faces = []
    for lower, upper in zip(rings[:-1], rings[1:]):
        for j in range(segments):
            k = (j + 1) % segments
            a, b, c, d = lower[j], lower[k], upper[k], upper[j]
            if a != b:
                faces.append((a, b, c))
            if c != d:
                faces.append((a, c, d))
    mesh = Mesh(np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int64))
    return _outward(mesh)


def cuboid(size: tuple[float, float, float]) -> Mesh:
    """An axis-aligned box of full side lengths ``size`` standing on z = 0.

    Every face has its own four vertices, so smooth normals stay flat per face."""
    sx, sy, sz = (float(s) / 2 for s in size)
    corners = np.array([[x, y, z] for x in (-sx, sx) for y in (-sy, sy) for z in (0, 2 * sz)])
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    vertices, faces = [], []
    for quad in quads:
        base = len(vertices)
        vertices.extend(corners[list(quad)])
        faces += [(base, base + 1, base + 2), (base, base + 2, base + 3)]
    return _outward(Mesh(np.asarray(vertices), np.asarray(faces, dtype=np.int64)))


def hull(points: np.ndarray) -> Mesh:
    """The convex hull of points as an outward-oriented mesh."""
    points = np.asarray(points, dtype=np.float64)
    h = ConvexHull(points)
    used = np.unique(h.simplices)
    remap = -np.ones(len(points), dtype=np.int64)
    remap[used] = np.arange(len(used))
    faces = remap[h.simplices]
    vertices = points[used]
    # Orient each face away from the hull's centre.
    centre = vertices.mean(axis=0)
    a, b, c = (vertices[faces[:, k]] for k in range(3))
    flip = np.einsum("ij,ij->i", np.cross(b - a, c - a), a - centre) < 0
    faces[flip] = faces[flip][:, ::-1]
    return Mesh(vertices, faces)


def merge(*meshes: Mesh) -> Mesh:
    vertices, faces, offset = [], [], 0
    for mesh in meshes:
        vertices.append(mesh.vertices)
        faces.append(mesh.faces + offset)
        offset += len(mesh.vertices)
    return Mesh(np.vstack(vertices), np.vstack(faces))


def _outward(mesh: Mesh) -> Mesh:
    if mesh.signed_volume() < 0:
        return Mesh(mesh.vertices, mesh.faces[:, ::-1].copy())
    return mesh


def _ring(r: float, z: float, angles: np.ndarray) -> np.ndarray:
    return np.column_stack([r * np.cos(angles), r * np.sin(angles), np.full(len(angles), z)])


def wall_pieces(outer: list[tuple[float, float]], inner: list[tuple[float, float]],
                wedges: int = 12, bands: int = 3) -> list[Mesh]:
    """Convex pieces of a thin wall of revolution.

    ``outer`` and ``inner`` are ``(r, z)`` samples of the wall's two faces from the
    bottom to the rim (same length). The wall is split into ``wedges`` around the
    axis and ``bands`` along the profile; each piece is the hull of its corner
    samples, which stays close to the true wall because each piece spans only a
    short arc of the profile and of the circle.
    """
    outer_a, inner_a = np.asarray(outer, float), np.asarray(inner, float)
    cuts = np.linspace(0, len(outer_a) - 1, bands + 1).round().astype(int)
    pieces = []
    for w in range(wedges):
        angles = np.linspace(2 * np.pi * w / wedges, 2 * np.pi * (w + 1) / wedges, 3)
        for lo, hi in zip(cuts[:-1], cuts[1:]):
            samples = [_ring(r, z, angles) for r, z in outer_a[lo:hi + 1]]
            samples += [_ring(r, z, angles) for r, z in inner_a[lo:hi + 1]]
            pieces.append(hull(np.vstack(samples)))
    return pieces


def disk(radius: float, z0: float, z1: float, segments: int = 24) -> Mesh:
    angles = np.linspace(0, 2 * np.pi, segments, endpoint=False)
    return hull(np.vstack([_ring(radius, z0, angles), _ring(radius, z1, angles)]))


def _arc(r0: float, r1: float, z0: float, z1: float, n: int, bulge: float = 0.0) -> list[tuple[float, float]]:
    """Samples from (r0, z0) to (r1, z1); ``bulge`` > 0 bows the line outward like a bowl."""
    t = np.linspace(0.0, 1.0, n)
    if bulge > 0:
        # Quarter-ellipse from the foot to the rim: r grows fast near the foot.
        r = r0 + (r1 - r0) * np.sin(t * np.pi / 2) ** (1.0 / (1.0 + bulge))
    else:
        r = r0 + (r1 - r0) * t
    z = z0 + (z1 - z0) * t
    return list(zip(r.tolist(), z.tolist()))


# -- the categories ---------------------------------------------------------
def container(radius_bottom: float, radius_top: float, height: float, wall: float,
              bottom: float, bulge: float = 0.0, samples: int = 10) -> tuple[Mesh, list[Mesh]]:
    """An open vessel of revolution (cup, bowl, plate): visual mesh and convex pieces."""
    outer = _arc(radius_bottom, radius_top, 0.0, height, samples, bulge)
    inner_bottom = max(radius_bottom - wall, 0.3 * radius_bottom)
    inner = _arc(inner_bottom, radius_top - wall, bottom, height, samples, bulge)
    profile = [(0.0, 0.0)] + outer + [(radius_top - wall / 2, height)] + inner[::-1] + [(0.0, bottom)]
    visual = revolve(profile)
    # The wall's pieces start at the floor's top so they meet the base disk.
    pieces = [disk(radius_bottom, 0.0, bottom)] + wall_pieces(outer, inner)
    return visual, pieces


def handle(radius: float, height: float, span: float, reach: float, thickness: float,
           pieces: int = 6) -> tuple[Mesh, list[Mesh]]:
    """A mug handle: a tube along a half ellipse in the x-z plane on the +x side."""
    centre_z = height / 2
    t = np.linspace(-np.pi / 2, np.pi / 2, 4 * pieces + 1)
    path = np.column_stack([radius - thickness / 2 + reach * np.cos(t), np.zeros_like(t),
                            centre_z + span / 2 * np.sin(t)])
    tangent = np.gradient(path, axis=0)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    side = np.array([0.0, 1.0, 0.0])
    normal = np.cross(tangent, side)
    circle = np.linspace(0, 2 * np.pi, 12, endpoint=False)
    rings = [path[i] + thickness / 2 * (np.cos(circle)[:, None] * normal[i] + np.sin(circle)[:, None] * side)
             for i in range(len(path))]
    vertices = np.vstack(rings)
    m = len(circle)
    faces = []
    for i in range(len(rings) - 1):
        for j in range(m):
            a, b = i * m + j, i * m + (j + 1) % m
            c, d = b + m, a + m
            faces += [(a, b, c), (a, c, d)]
    tube = Mesh(vertices, np.asarray(faces, dtype=np.int64))
    convex = [hull(np.vstack(rings[k:k + 5])) for k in range(0, len(rings) - 1, 4)]
    return tube, convex


def lying(mesh: Mesh) -> Mesh:
    """Turn a z-axis shape onto its side (axis along x), resting on z = 0."""
    rot = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
    v = mesh.vertices @ rot.T
    v[:, 2] -= v[:, 2].min()
    v[:, 0] -= (v[:, 0].max() + v[:, 0].min()) / 2
    return _outward(Mesh(v, mesh.faces))


def _cup(p):
    return container(p["rb"], p["rt"], p["h"], p["t"], p["tb"])


def _mug(p):
    body, pieces = container(p["r"], p["r"], p["h"], p["t"], p["tb"])
    tube, tube_pieces = handle(p["r"], p["h"], 0.6 * p["h"], p["reach"], p["ht"])
    return merge(body, tube), pieces + tube_pieces


def _bowl(p):
    return container(p["rb"], p["rt"], p["h"], p["t"], p["tb"], bulge=1.5)


def _plate(p):
    return container(p["rb"], p["rt"], p["h"], p["t"], p["tb"], bulge=0.5, samples=6)


def _bottle(p):
    r, h, rn = p["r"], p["h"], p["rn"]
    shoulder = 0.65 * h
    neck = shoulder + 0.18 * h
    t = np.linspace(0, 1, 8)
    curve = [(rn + (r - rn) * np.cos(v * np.pi / 2) ** 0.7, shoulder + (neck - shoulder) * v) for v in t]
    profile = [(0.0, 0.0), (r, 0.0), (r, shoulder)] + curve[1:] + [(rn, h - 0.02), (rn * 1.15, h - 0.02),
                                                                  (rn * 1.15, h), (0.0, h)]
    visual = revolve(profile)
    return visual, [hull(visual.vertices)]


def _can(p):
    r, h, bevel = p["r"], p["h"], 0.004
    profile = [(0.0, 0.0), (r - bevel, 0.0), (r, bevel), (r, h - bevel), (r - bevel, h), (0.0, h)]
    visual = revolve(profile)
    return visual, [hull(visual.vertices)]


def _ball(p):
    r = p["r"]
    phi = np.linspace(-np.pi / 2, np.pi / 2, 17)
    profile = [(max(r * np.cos(a), 0.0), r + r * np.sin(a)) for a in phi]
    profile[0], profile[-1] = (0.0, 0.0), (0.0, 2 * r)
    visual = revolve(profile, segments=32)
    return visual, [hull(visual.vertices)]


def _box(p):
    visual = cuboid((p["x"], p["y"], p["z"]))
    return visual, [hull(visual.vertices)]


def _marker(p):
    # A hexagonal bar: long, and it does not roll like a cylinder would.
    r, length = p["r"], p["l"]
    profile = [(0.0, 0.0), (r, 0.0), (r, length), (0.0, length)]
    visual = lying(revolve(profile, segments=6))
    return visual, [hull(visual.vertices)]


def _slab(lo, hi) -> Mesh:
    return hull(np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]))


def hollow_pieces(category: str, p: dict, visual: Mesh, wall: float = HOLLOW_WALL) -> list[Mesh]:
    """Collision pieces of a closed container with a cavity, for loose contents that rattle.

    A bottle is hollow up to its shoulder (the shoulder and neck stay one solid
    hull above the cavity), a can between its lids, a box inside its six walls.
    The outside matches the solid hull's, so grasping is unchanged.
    """
    if category == "box":
        sx, sy, sz = p["x"] / 2, p["y"] / 2, p["z"]
        w = wall
        return [_slab((-sx, -sy, 0.0), (sx, sy, w)), _slab((-sx, -sy, sz - w), (sx, sy, sz)),
                _slab((-sx, -sy, w), (-sx + w, sy, sz - w)), _slab((sx - w, -sy, w), (sx, sy, sz - w)),
                _slab((-sx + w, -sy, w), (sx - w, -sy + w, sz - w)),
                _slab((-sx + w, sy - w, w), (sx - w, sy, sz - w))]
    r = p["r"]
    top = 0.65 * p["h"] if category == "bottle" else p["h"] - wall
    pieces = [disk(r, 0.0, wall)] + wall_pieces([(r, wall), (r, top)], [(r - wall, wall), (r - wall, top)],
                                                 bands=1)
    if category == "bottle":
        angles = np.linspace(0, 2 * np.pi, 24, endpoint=False)
        upper = visual.vertices[visual.vertices[:, 2] >= top - 1e-9]
        pieces.append(hull(np.vstack([upper, _ring(r, top - wall, angles)])))
    else:
        pieces.append(disk(r, top, p["h"]))
    return pieces


#: Categories whose instances with contents get a cavity (see :func:`hollow_pieces`).
HOLLOW_CATEGORIES = ("bottle", "can", "box")


_BUILDERS = {"cup": _cup, "mug": _mug, "bowl": _bowl, "plate": _plate, "bottle": _bottle,
             "can": _can, "ball": _ball, "box": _box, "book": _box, "marker": _marker}

# Three instances per category, differing in size and proportions (metres, kg).
# Sizes are those of real household objects and within the hand's 0.12 m opening
# where the object is meant to be grasped across.
_INSTANCES: list[tuple[str, dict, float, tuple, dict]] = [
    # category, parameters, mass, colour, physical extras
    ("mug", dict(r=0.040, h=0.095, t=0.005, tb=0.008, reach=0.030, ht=0.011), 0.30, (0.85, 0.85, 0.80, 1), {}),
    ("mug", dict(r=0.045, h=0.085, t=0.006, tb=0.008, reach=0.028, ht=0.012), 0.33, (0.20, 0.35, 0.70, 1), {}),
    ("mug", dict(r=0.036, h=0.110, t=0.005, tb=0.008, reach=0.034, ht=0.010), 0.28, (0.75, 0.20, 0.20, 1), {}),
    ("cup", dict(rb=0.026, rt=0.038, h=0.090, t=0.003, tb=0.004), 0.02, (0.95, 0.95, 0.95, 1), {"softness": 0.3}),
    ("cup", dict(rb=0.030, rt=0.042, h=0.075, t=0.004, tb=0.005), 0.04, (0.30, 0.65, 0.35, 1), {}),
    ("cup", dict(rb=0.024, rt=0.034, h=0.110, t=0.003, tb=0.004), 0.03, (0.95, 0.70, 0.20, 1), {"softness": 0.3}),
    ("bowl", dict(rb=0.035, rt=0.075, h=0.060, t=0.005, tb=0.006), 0.25, (0.90, 0.88, 0.82, 1), {}),
    ("bowl", dict(rb=0.030, rt=0.060, h=0.050, t=0.005, tb=0.006), 0.18, (0.55, 0.25, 0.60, 1), {}),
    ("bowl", dict(rb=0.040, rt=0.085, h=0.045, t=0.006, tb=0.006), 0.30, (0.25, 0.55, 0.75, 1), {}),
    ("plate", dict(rb=0.055, rt=0.100, h=0.020, t=0.004, tb=0.005), 0.35, (0.96, 0.96, 0.94, 1), {}),
    ("plate", dict(rb=0.045, rt=0.085, h=0.018, t=0.004, tb=0.005), 0.25, (0.85, 0.40, 0.25, 1), {}),
    ("plate", dict(rb=0.050, rt=0.110, h=0.032, t=0.005, tb=0.005), 0.40, (0.30, 0.45, 0.30, 1), {}),
    ("bottle", dict(r=0.032, h=0.220, rn=0.012), 0.45, (0.20, 0.55, 0.85, 1), {"rattle": "liquid"}),
    ("bottle", dict(r=0.038, h=0.200, rn=0.014), 0.50, (0.15, 0.60, 0.30, 1), {"rattle": "liquid"}),
    ("bottle", dict(r=0.028, h=0.180, rn=0.011), 0.30, (0.90, 0.90, 0.95, 1), {"rattle": "pills"}),
    ("can", dict(r=0.033, h=0.122), 0.35, (0.80, 0.10, 0.10, 1), {"rattle": "liquid"}),
    ("can", dict(r=0.038, h=0.105), 0.40, (0.85, 0.75, 0.15, 1), {"rattle": "beans"}),
    ("can", dict(r=0.027, h=0.090), 0.20, (0.65, 0.68, 0.72, 1), {}),
    ("box", dict(x=0.090, y=0.060, z=0.050), 0.15, (0.85, 0.55, 0.25, 1), {"rattle": "rice"}),
    ("box", dict(x=0.070, y=0.070, z=0.070), 0.12, (0.55, 0.35, 0.20, 1), {}),
    ("box", dict(x=0.110, y=0.050, z=0.080), 0.20, (0.25, 0.30, 0.65, 1), {"rattle": "beads"}),
    # balls: rolling resistance about 0.05 of the radius for rubber, 0.03 for plastic
    ("ball", dict(r=0.035), 0.06, (0.90, 0.20, 0.15, 1), {"softness": 0.7, "friction": 1.0,
                                                          "rolling_friction": 0.002}),
    ("ball", dict(r=0.045), 0.10, (0.95, 0.85, 0.15, 1), {"softness": 0.5, "friction": 1.0,
                                                          "rolling_friction": 0.002}),
    ("ball", dict(r=0.030), 0.16, (0.20, 0.45, 0.85, 1), {"friction": 0.9,
                                                          "rolling_friction": 0.001}),
    ("book", dict(x=0.150, y=0.105, z=0.022), 0.25, (0.30, 0.20, 0.55, 1), {}),
    ("book", dict(x=0.180, y=0.120, z=0.030), 0.40, (0.70, 0.15, 0.20, 1), {}),
    ("book", dict(x=0.120, y=0.085, z=0.012), 0.12, (0.20, 0.55, 0.50, 1), {}),
    ("marker", dict(r=0.012, l=0.140), 0.02, (0.10, 0.10, 0.10, 1), {}),
    ("marker", dict(r=0.010, l=0.170), 0.03, (0.15, 0.35, 0.85, 1), {}),
    ("marker", dict(r=0.020, l=0.200), 0.08, (0.70, 0.50, 0.30, 1), {}),
]


#: What each built-in instance is made of and its wall's thickness (m), for its sound
#: (:func:`graspling.sim.shake.container_material`). Materials cross categories (plastic
#: bottles, cups, bowls, a canister and a box; metal cans, a tin box and an enamel mug;
#: glass bottle, bowl and plate; paper cups and a cardboard box), and instances of one
#: category differ. The simulated walls of hollow containers are 5 mm thick for the
#: physics (HOLLOW_WALL); the acoustic thickness is the real object's.
ACOUSTICS: dict[str, tuple[str, float]] = {
    "mug_1": ("ceramic", 0.005), "mug_2": ("ceramic", 0.006), "mug_3": ("metal", 0.0003),
    "cup_1": ("cardboard", 0.0004), "cup_2": ("plastic", 0.001), "cup_3": ("cardboard", 0.0004),
    "bowl_1": ("ceramic", 0.005), "bowl_2": ("plastic", 0.002), "bowl_3": ("glass", 0.004),
    "plate_1": ("ceramic", 0.005), "plate_2": ("plastic", 0.002), "plate_3": ("glass", 0.005),
    "bottle_1": ("plastic", 0.0004), "bottle_2": ("glass", 0.003), "bottle_3": ("plastic", 0.001),
    "can_1": ("metal", 0.0001), "can_2": ("metal", 0.0002), "can_3": ("plastic", 0.0015),
    "box_1": ("cardboard", 0.001), "box_2": ("metal", 0.0003), "box_3": ("plastic", 0.002),
    "ball_1": ("rubber", 0.005), "ball_2": ("rubber", 0.003), "ball_3": ("plastic", 0.002),
    "book_1": ("cardboard", 0.002), "book_2": ("cardboard", 0.002), "book_3": ("cardboard", 0.0015),
    "marker_1": ("plastic", 0.001), "marker_2": ("plastic", 0.001), "marker_3": ("plastic", 0.0015),
}


def builtin_shapes(categories: list[str] | None = None) -> list[BuiltinShape]:
    """Generate every built-in instance (or those of ``categories``), in a fixed order."""
    counts: dict[str, int] = {}
    shapes = []
    for category, params, mass, color, extras in _INSTANCES:
        counts[category] = counts.get(category, 0) + 1
        if categories is not None and category not in categories:
            continue
        visual, pieces = _BUILDERS[category](params)
        if extras.get("rattle") and category in HOLLOW_CATEGORIES:
            pieces = hollow_pieces(category, params, visual)
        shapes.append(BuiltinShape(category=category, instance=f"{category}_{counts[category]}",
                                   visual=visual, collision=tuple(pieces), mass=mass,
                                   color=tuple(float(c) for c in color),
                                   friction=float(extras.get("friction", 0.8)),
                                   softness=float(extras.get("softness", 0.0)),
                                   rolling_friction=float(extras.get(
                                       "rolling_friction", BuiltinShape.rolling_friction)),
                                   rattle=extras.get("rattle"), parameters=dict(params)))
    return shapes


# -- OBJ output ------------------------------------------------------------
def write_obj(path: Path, meshes: list[Mesh] | tuple[Mesh, ...], normals: bool = True) -> Path:
    """Write meshes as OBJ, one ``o`` group each (atomic: temp file then rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    lines = ["# Graspling built-in object"]
    offset = 0
    for k, mesh in enumerate(meshes):
        lines.append(f"o piece_{k}")
        lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in mesh.vertices]
        if normals:
            lines += [f"vn {x:.5f} {y:.5f} {z:.5f}" for x, y, z in mesh.vertex_normals()]
            lines += [f"f {a}//{a} {b}//{b} {c}//{c}" for a, b, c in mesh.faces + 1 + offset]
        else:
            lines += [f"f {a} {b} {c}" for a, b, c in mesh.faces + 1 + offset]
        offset += len(mesh.vertices)
    tmp = path.with_suffix(f".tmp{os.getpid()}")
    tmp.write_text("\n".join(lines) + "\n")
    os.replace(tmp, path)
    return path


def default_cache_dir() -> Path:
    """``$GRASPLING_CACHE`` or ``~/.cache/graspling`` (:func:`graspling.paths.cache_dir`)."""
    return cache_dir()


def write_shape(shape: BuiltinShape, cache_dir: Path | None = None) -> tuple[Path, Path]:
    """Write (or reuse) a shape's ``visual.obj`` and ``collision.obj``; return both paths."""
    # The folder name carries a hash of the shape's parameters, so that a changed
    # table of instances never picks up stale meshes from an older cache.
    digest = hashlib.sha1(json.dumps([shape.category, shape.parameters], sort_keys=True).encode()).hexdigest()[:8]
    folder = (Path(cache_dir or default_cache_dir()) / "meshes" / f"builtin-v{GENERATOR_VERSION}"
              / f"{shape.instance}-{digest}")
    visual, collision = folder / "visual.obj", folder / "collision.obj"
    if not (visual.exists() and collision.exists()):
        write_obj(visual, [shape.visual], normals=True)
        write_obj(collision, list(shape.collision), normals=False)
        log.debug("wrote %s (%d collision pieces)", folder, len(shape.collision))
    return visual, collision
