"""The object library: built-in shapes, pybullet_data objects, mesh folders, bad input."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from graspling.errors import InvalidConfig, ObjectLoadError
from graspling.sim import builtin_objects
from graspling.sim.builtin_objects import builtin_shapes, hull, revolve, write_obj
from graspling.sim.objects import (ObjectSpec, builtin_library, folder_library, load_library,
                         pybullet_library)
from graspling.sim.world import TabletopWorld
from tests.helpers import shared_path

REQUIRED = {"mug", "cup", "bowl", "plate", "bottle", "can", "box", "ball", "book", "marker"}


@pytest.fixture(scope="module")
def world():
    with TabletopWorld() as w:
        yield w


@pytest.fixture(scope="module")
def library(tmp_path_factory):
    return builtin_library(tmp_path_factory.mktemp("cache"))


def test_builtin_set_has_every_category_with_differing_instances(library):
    assert REQUIRED <= set(library.categories)
    for category in REQUIRED:
        shapes = [s for s in builtin_shapes([category])]
        assert len(shapes) >= 3
        extents = np.array([s.visual.extent() for s in shapes])
        # instances differ in size and in proportions (height / width)
        assert np.ptp(extents.max(axis=1)) > 0.005
        if category != "ball":  # a sphere has one proportion
            proportions = np.sort(extents, axis=1) / extents.max(axis=1, keepdims=True)
            assert np.ptp(proportions, axis=0).max() > 0.02
    assert all(0 < s.mass < 1 for s in library)
    assert len({s.name for s in library}) == len(library)


def test_builtin_meshes_are_closed_outward_and_stand_on_the_table():
    for shape in builtin_shapes():
        mesh = shape.visual
        assert mesh.signed_volume() > 0, shape.instance
        assert mesh.vertices[:, 2].min() == pytest.approx(0.0, abs=1e-9)
        # closed: every edge (between vertex positions) is shared by exactly two faces
        _, ids = np.unique(np.round(mesh.vertices, 9), axis=0, return_inverse=True)
        faces = ids.reshape(-1)[mesh.faces]
        edges = np.sort(np.vstack([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
        _, counts = np.unique(edges, axis=0, return_counts=True)
        if shape.category != "mug":  # the handle tube is open where it meets the body
            assert np.all(counts == 2), shape.instance
        for piece in shape.collision:
            assert piece.signed_volume() > 0


def test_containers_have_several_convex_pieces_and_solids_one():
    for shape in builtin_shapes():
        if shape.category in ("mug", "cup", "bowl", "plate"):
            assert len(shape.collision) > 12
        elif shape.rattle is not None and shape.category in ("bottle", "can", "box"):
            assert len(shape.collision) >= 6      # walls around the cavity for the contents
        else:
            assert len(shape.collision) == 1


def test_a_ball_dropped_into_a_bowl_rests_inside_it(library, world):
    # A convex hull would hold the ball at the rim; real pieces let it reach the floor.
    world.reset()
    bowl = world.add_object(library["bowl_1"], xy=(0.45, 0.0))
    ball = dataclasses.replace(library["ball_3"], name="probe", mass=0.05)
    placed = world.add_object(ball, xy=(0.45, 0.0))
    bottom = placed.position[2]
    assert bottom < 0.015  # the bowl's floor is 6 mm thick; its rim is 60 mm high
    assert np.linalg.norm(placed.position[:2] - bowl.position[:2]) < 0.04
    world.reset()


def test_obj_written_once_and_reused(tmp_path):
    shape = builtin_shapes(["can"])[0]
    visual, collision = builtin_objects.write_shape(shape, tmp_path)
    stamp = visual.stat().st_mtime_ns
    again, _ = builtin_objects.write_shape(shape, tmp_path)
    assert again == visual and visual.stat().st_mtime_ns == stamp
    text = collision.read_text()
    assert text.count("\no ") == len(shape.collision)


@settings(max_examples=25, deadline=None)
@given(st.lists(st.tuples(st.floats(0.005, 0.1), st.floats(0.0, 0.2)), min_size=2, max_size=6))
def test_revolved_profiles_are_closed_with_positive_volume(samples):
    samples = sorted(samples, key=lambda rz: rz[1])
    z = np.cumsum([0.01 + s[1] for s in samples])
    profile = [(0.0, 0.0)] + [(r, float(h)) for (r, _), h in zip(samples, z)] + [(0.0, float(z[-1]))]
    mesh = revolve(profile, segments=16)
    assert mesh.signed_volume() > 0
    # Its volume is that of the stacked frusta (Pappus), to within the polygon's shortfall.
    radii = [0.0] + [r for r, _ in samples] + [0.0]
    heights = [0.0] + list(z) + [float(z[-1])]
    exact = sum(np.pi * (h1 - h0) * (r0 * r0 + r0 * r1 + r1 * r1) / 3
                for r0, r1, h0, h1 in zip(radii[:-1], radii[1:], heights[:-1], heights[1:]))
    polygon = 16 / (2 * np.pi) * np.sin(2 * np.pi / 16)  # area ratio of a 16-gon to its circle
    assert mesh.signed_volume() == pytest.approx(exact * polygon, rel=1e-6)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_hull_pieces_are_convex(seed):
    points = np.random.default_rng(seed).normal(size=(30, 3))
    mesh = hull(points)
    a, b, c = (mesh.vertices[mesh.faces[:, k]] for k in range(3))
    normals = np.cross(b - a, c - a)
    # every vertex lies on or behind every face plane
    side = np.einsum("fk,vfk->vf", normals, mesh.vertices[:, None, :] - a[None])
    assert side.max() < 1e-9


def test_pybullet_objects_load_and_settle(world):
    library = pybullet_library()
    expected = {"pb_mug", "pb_duck", "pb_teddy", "pb_bunny", "pb_lego", "pb_jenga", "pb_domino",
                "pb_soccerball", "pb_torus", "pb_tray"}
    assert expected == {s.name for s in library}
    spots = [(x, y) for x in (0.3, 0.5, 0.68) for y in (-0.28, -0.09, 0.1, 0.29)]
    world.reset()
    for spec, xy in zip(library, spots):
        placed = world.add_object(spec, xy=xy, yaw=0.4, seed=1)
        low, high = (np.asarray(v) for v in _aabb(world, placed.body_id))
        assert high[2] < 0.3 and 0.01 < (high - low).max() < 0.4, spec.name   # tabletop size
        gaps = [c[8] for c in _contacts(world, placed.body_id, world.table_id)]
        assert gaps and min(gaps) > -0.005 and max(gaps) < 0.005, spec.name  # resting on the top
    world.reset()


def _contacts(world, a, b):
    import pybullet as p

    return p.getContactPoints(a, b, physicsClientId=world.client)


def _aabb(world, body):
    import pybullet as p

    return p.getAABB(body, -1, physicsClientId=world.client)


def test_ocrtoc_folder_loads_categories_and_meshes(world):
    root = shared_path("meshes", "ocrtoc")
    library = folder_library(root)
    assert len(library) > 80 and len(library.categories) > 20
    assert library["bowl"].category == "bowl"
    assert library["blue_cup"].visual_mesh.name in ("textured.obj", "collision.obj")
    world.reset()
    for name, xy in (("bowl", (0.35, -0.15)), ("blue_cup", (0.55, 0.15))):
        placed = world.add_object(library[name], xy=xy)
        assert placed.T_world_object[2, 2] > 0.95  # upright
    world.reset()


def test_plain_category_instance_layout(tmp_path, world, library):
    bowl = builtin_shapes(["bowl"])[1]
    write_obj(tmp_path / "bowl" / "bowl_a" / "mesh.obj", [bowl.visual])
    import open3d as o3d

    mesh = o3d.geometry.TriangleMesh.create_box(0.05, 0.04, 0.03)
    (tmp_path / "box" / "box_a").mkdir(parents=True)
    o3d.io.write_triangle_mesh(str(tmp_path / "box" / "box_a" / "mesh.ply"), mesh)
    library_here = load_library(tmp_path)
    assert library_here.categories == ["bowl", "box"]
    world.reset()
    placed = world.add_object(library_here["box_a"], xy=(0.45, 0.1))
    low, high = (np.asarray(v) for v in _aabb(world, placed.body_id))
    # pybullet's bounding box adds its collision margin (a few mm) on every side
    np.testing.assert_allclose(np.sort(high - low), [0.03, 0.04, 0.05], atol=0.006)
    # A plain mesh without collision.obj collides as its V-HACD pieces: concave stays concave.
    vessel = world.add_object(library_here["bowl_a"], xy=(0.45, -0.15))
    probe = world.add_object(dataclasses.replace(library["ball_3"], name="probe"), xy=(0.45, -0.15))
    assert probe.position[2] < 0.02 and vessel.position[2] < 0.003
    world.reset()


def test_bad_input_gives_named_errors(tmp_path, world):
    broken = tmp_path / "broken.obj"
    broken.write_text("this is not a mesh\n")
    with pytest.raises(ObjectLoadError, match="'teapot'"):
        world.add_object(ObjectSpec("teapot", "pot", broken), xy=(0.45, 0.0))
    with pytest.raises(ObjectLoadError, match="'ghost'.*does not exist"):
        world.add_object(ObjectSpec("ghost", "pot", tmp_path / "nowhere.obj"), xy=(0.45, 0.0))
    with pytest.raises(InvalidConfig, match="'flat'.*scale"):
        ObjectSpec("flat", "thing", broken, scale=0.0)
    with pytest.raises(InvalidConfig, match="'heavy'.*mass"):
        ObjectSpec("heavy", "thing", broken, mass=-1.0)
    (tmp_path / "loose").mkdir()
    (tmp_path / "loose" / "model.obj").write_text("v 0 0 0\n")
    with pytest.raises(ObjectLoadError, match="no categories"):
        folder_library(tmp_path / "loose")
    with pytest.raises(ObjectLoadError, match="does not exist"):
        folder_library(tmp_path / "missing")
    with pytest.raises(ObjectLoadError, match="no object named 'unicorn'"):
        builtin_library()["unicorn"]
    assert len(world.objects) == 0


def test_softness_sets_contact_stiffness():
    ball = builtin_library()["ball_1"]
    stiffness, damping = ball.contact_parameters()
    assert 1e2 <= stiffness < 1e4 and damping > 0
    assert builtin_library()["can_1"].contact_parameters() is None
    with pytest.raises(InvalidConfig, match="softness"):
        dataclasses.replace(ball, softness=2.0)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(*[st.floats(-10, 10, allow_nan=False)] * 3), min_size=4, max_size=40),
       st.booleans())
def test_obj_vertices_read_back_as_written(tmp_path_factory, vertices, with_colour):
    from graspling.sim.objects import read_mesh_vertices

    path = tmp_path_factory.mktemp("obj") / "m.obj"
    extra = " 0.5 0.5 0.5" if with_colour else ""  # vertex colours some exporters append
    path.write_text("# mesh\nmtllib m.mtl\n" + "".join(f"v {x!r} {y!r}  {z!r}{extra}\nvn 0 0 1\n"
                                                         for x, y, z in vertices) + "f 1 2 3\n")
    np.testing.assert_array_equal(read_mesh_vertices(path, "m"), np.asarray(vertices))


def test_unreadable_obj_vertices_are_named(tmp_path):
    from graspling.sim.objects import read_mesh_vertices

    path = tmp_path / "bad.obj"
    path.write_text("v 0 0 zero\n" * 4)
    with pytest.raises(ObjectLoadError, match="'bad'"):
        read_mesh_vertices(path, "bad")
    path.write_text("v 0 0 0\n")
    with pytest.raises(ObjectLoadError, match="no usable vertices"):
        read_mesh_vertices(path, "bad")


# -- mass and friction --------------------------------------------------------------
def _box_folder(root, category="box", instance="box_a", size=(0.05, 0.04, 0.10)):
    import open3d as o3d

    mesh = o3d.geometry.TriangleMesh.create_box(*size)
    (root / category / instance).mkdir(parents=True)
    o3d.io.write_triangle_mesh(str(root / category / instance / "mesh.ply"), mesh)


def test_plain_folder_mass_is_volume_times_the_categorys_density(tmp_path):
    from graspling.sim.objects import DEFAULT_DENSITY, DEFAULT_FRICTION, category_density

    _box_folder(tmp_path, "box", "box_a")
    _box_folder(tmp_path, "widget", "widget_a", size=(0.02, 0.02, 0.05))
    library = folder_library(tmp_path)
    box, widget = library["box_a"], library["widget_a"]
    density, word = category_density("box")
    assert word == "box"
    # a container of pens is a hollow vessel like a cup, not a solid pen
    assert category_density("pen_container") == (category_density("cup")[0], "container")
    assert category_density("pen")[1] == "pen"
    assert box.mass == pytest.approx(0.05 * 0.04 * 0.10 * density, rel=1e-6)
    assert widget.mass == pytest.approx(0.02 * 0.02 * 0.05 * DEFAULT_DENSITY, rel=1e-6)
    physics = box.metadata["physics"]
    assert physics["mass_source"] == "volume x density" and physics["volume_from"] == "closed surface"
    # friction is the library default, recorded as such
    assert box.friction == DEFAULT_FRICTION and physics["friction_source"] == "library default"
    # the caller overrides both, and a low friction is kept as given (no floor)
    given = folder_library(tmp_path, mass=0.25, friction=0.2)["box_a"]
    assert given.mass == 0.25 and given.friction == 0.2
    assert folder_library(tmp_path, density=1000.0)["box_a"].mass == pytest.approx(0.2, rel=1e-6)


def test_ocrtoc_urdf_friction_is_kept_and_a_template_mass_is_replaced():
    library = folder_library(shared_path("meshes", "ocrtoc"))
    mug = library["mug"]
    physics = mug.metadata["physics"]
    # every OCRTOC URDF says 0.1 kg and lateral friction 0.3: the friction is used as
    # written (no floor), the shared template mass is replaced by volume x density
    assert mug.friction == pytest.approx(0.3) and physics["friction_source"] == "urdf"
    assert physics["mass_source"] == "volume x density" and physics["urdf_mass_ignored"] == 0.1
    assert len({round(spec.mass, 4) for spec in library}) > 50
    assert 0.005 < library["large_marker"].mass < library["cleanser"].mass < 1.0


def test_friction_set_for_every_object_is_applied_and_recorded(library, world):
    import pybullet as pb

    slippery = library.with_friction(0.3)
    assert [s.name for s in slippery] == [s.name for s in library]
    assert all(s.friction == 0.3 for s in slippery)
    assert slippery[0].metadata["physics"]["friction_source"] == "set for every object"
    # the library itself is unchanged, and the world spawns the new coefficient
    assert library[0].friction != 0.3
    placed = world.add_object(slippery[0], xy=(0.45, 0.0))
    assert pb.getDynamicsInfo(placed.body_id, -1, physicsClientId=world.client)[1] == pytest.approx(0.3)
    world.remove_object(placed)
    for bad in (0.0, -1.0, float("nan"), True):
        with pytest.raises(InvalidConfig):
            library.with_friction(bad)


def test_the_centre_of_mass_is_the_solids_and_poses_stay_the_object_frames(tmp_path, world):
    import open3d as o3d
    import pybullet as pb

    from graspling.sim.builtin_objects import Mesh
    from graspling.sim.objects import body_mass_centre, mesh_solid

    # an L of two boxes, 10 x 2 x 2 cm lying and 2 x 2 x 8 cm standing on one end
    # (z from 2 to 10 cm): 40 cm^3 centred at (5, 1, 1) cm, 32 at (1, 1, 6) cm
    solid = (40.0 * np.array([0.05, 0.01, 0.01]) + 32.0 * np.array([0.01, 0.01, 0.06])) / 72.0
    lying = o3d.geometry.TriangleMesh.create_box(0.10, 0.02, 0.02)
    upright = o3d.geometry.TriangleMesh.create_box(0.02, 0.02, 0.08).translate((0.0, 0.0, 0.02))
    # as an OBJ of two convex pieces (a collision mesh): each piece's solid, weighted
    pieces = [Mesh(np.asarray(m.vertices), np.asarray(m.triangles)) for m in (lying, upright)]
    write_obj(tmp_path / "ell.obj", pieces, normals=False)
    volume, centre, how = mesh_solid(tmp_path / "ell.obj", "ell")
    assert how == "convex pieces" and volume == pytest.approx(72e-6)
    assert np.allclose(centre, solid, atol=1e-9)
    # as one closed, non-convex surface (the L extruded): the divergence theorem
    outline = [(0, 0), (0.10, 0), (0.10, 0.02), (0.02, 0.02), (0.02, 0.10), (0, 0.10)]
    ell = o3d.geometry.TriangleMesh()
    bottom = [(x, 0.0, z) for x, z in outline]
    top = [(x, 0.02, z) for x, z in outline]
    ell.vertices = o3d.utility.Vector3dVector(np.array(bottom + top))
    faces = [(0, 1, 2), (0, 2, 3), (0, 3, 4), (0, 4, 5)]
    faces += [(6 + c, 6 + b, 6 + a) for a, b, c in faces]
    for k in range(6):                                  # the sides, two triangles each
        faces += [(k, (k + 1) % 6 + 6, (k + 1) % 6), (k, k + 6, (k + 1) % 6 + 6)]
    ell.triangles = o3d.utility.Vector3iVector(np.array(faces))
    o3d.io.write_triangle_mesh(str(tmp_path / "ell.ply"), ell)
    volume, centre, how = mesh_solid(tmp_path / "ell.ply", "ell")
    assert how == "closed surface" and volume == pytest.approx(72e-6)
    assert np.allclose(centre, [0.0322222, 0.01, 0.0322222], atol=1e-6)
    # the two boxes as one PLY: touching, not one closed surface, so the convex
    # hull's centroid, which fills the corner in
    (tmp_path / "tool" / "ell").mkdir(parents=True)
    path = tmp_path / "tool" / "ell" / "mesh.ply"
    o3d.io.write_triangle_mesh(str(path), lying + upright)
    volume, hull_centre, how = mesh_solid(path, "ell")
    assert how == "convex hull" and volume > 72e-6
    assert hull_centre[0] > solid[0]
    spec = folder_library(tmp_path)["ell"]
    local = body_mass_centre(spec)
    # in the object frame: the bottom centre of the mesh's box is the origin
    assert np.allclose(local, hull_centre - [0.05, 0.01, 0.0], atol=1e-9)
    placed = world.add_object(spec, xy=(0.45, 0.05), yaw=0.5)
    try:
        # pybullet's base is the centre of mass; the object's pose is still its frame:
        # standing on the table at the asked place, its lowest point at the table
        info = pb.getDynamicsInfo(placed.body_id, -1, physicsClientId=world.client)
        assert np.allclose(info[3], local, atol=1e-6)
        pose = world.object_pose(placed)
        assert np.allclose(pose[:2, 3], [0.45, 0.05], atol=0.01) and abs(pose[2, 3]) < 0.005
        low, _ = pb.getAABB(placed.body_id, -1, physicsClientId=world.client)
        assert abs(low[2] - pose[2, 3]) < 0.005
        com = np.asarray(pb.getBasePositionAndOrientation(placed.body_id,
                                                          physicsClientId=world.client)[0])
        assert com[2] == pytest.approx(local[2], abs=0.006)      # above the table by its height
    finally:
        world.remove_object(placed)
