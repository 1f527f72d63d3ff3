"""The tabletop world: table and frames, placing objects, settling, stepping, reset."""

from __future__ import annotations

import numpy as np
import pytest

from graspling.errors import InvalidConfig, ObjectNotSettled, SimulationError
from graspling.sim.objects import builtin_library
from graspling.sim.world import TabletopWorld, WorldConfig


@pytest.fixture(scope="module")
def library():
    return builtin_library()


@pytest.fixture
def world():
    with TabletopWorld() as w:
        yield w


def test_table_top_is_the_plane_z0_in_front_of_the_arm(world):
    import pybullet as p

    assert isinstance(world.client, int) and world.client >= 0
    (x0, x1), (y0, y1) = world.config.table_bounds
    assert x0 == pytest.approx(-0.05) and x1 == pytest.approx(1.15)
    assert (y0, y1) == pytest.approx((-0.5, 0.5))
    # A ray straight down hits the table top at z = 0 anywhere in the objects' area.
    for x, y in ((0.25, -0.35), (0.7, 0.35), (0.0, 0.0)):
        hit = p.rayTest([x, y, 0.5], [x, y, -0.5], physicsClientId=world.client)[0]
        assert hit[0] == world.table_id
        assert hit[3][2] == pytest.approx(0.0, abs=1e-6)


def test_default_camera_looks_down_from_behind_the_arm(world):
    T = world.camera.T_world_camera
    assert T[0, 3] < 0 and T[2, 3] > 0.6        # behind the base, above the table
    assert T[2, 2] < -0.5                        # optical axis pointing down
    centre = np.array([0.45, 0.0, 0.0])
    assert 1.0 < np.linalg.norm(centre - T[:3, 3]) < 1.2


def test_added_object_settles_upright_where_asked(world, library):
    placed = world.add_object(library["can_1"], xy=(0.40, -0.10), yaw=0.7, seed=3)
    T = placed.T_world_object
    np.testing.assert_allclose(T[:2, 3], [0.40, -0.10], atol=0.005)
    assert abs(T[2, 3]) < 0.003                      # its bottom on the table top
    assert T[2, 2] > 0.999                           # upright
    yaw = np.arctan2(T[1, 0], T[0, 0])
    assert yaw == pytest.approx(0.7, abs=0.05)
    assert placed in world.objects and placed.settle_steps > 0
    # Resting means resting: stepping on does not move it.
    world.step(240)
    np.testing.assert_allclose(world.object_pose(placed)[:3, 3], T[:3, 3], atol=5e-4)


def test_placement_is_deterministic_for_a_seed(library):
    poses = []
    for _ in range(2):
        with TabletopWorld() as w:
            poses.append(w.add_object(library["bottle_1"], xy=(0.5, 0.1), yaw=0.2, seed=11).T_world_object)
    np.testing.assert_array_equal(poses[0], poses[1])


def test_several_objects_are_seen_in_the_segmentation(world, library):
    spots = [(0.3, -0.2), (0.45, 0.0), (0.6, 0.2)]
    placed = [world.add_object(library[n], xy=xy, seed=i)
              for i, (n, xy) in enumerate(zip(("mug_1", "box_1", "ball_2"), spots))]
    frame = world.capture(noise=False)
    ids = set(np.unique(frame.segmentation).tolist())
    assert {p.body_id for p in placed} <= ids and world.table_id in ids
    # Each object's ground-truth points, in the world frame, lie around its position.
    world_points = frame.cloud_in_world().points
    for p in placed:
        pts = world_points[frame.mask(p.body_id).reshape(-1)]
        assert len(pts) > 200
        assert np.linalg.norm(np.median(pts[:, :2], axis=0) - p.position[:2]) < 0.05
        assert pts[:, 2].min() > -0.002


def test_remove_and_reset(world, library):
    a = world.add_object(library["cup_1"], xy=(0.35, 0.0))
    b = world.add_object(library["cup_2"], xy=(0.55, 0.0))
    world.remove_object(a)
    assert [o.name for o in world.objects] == ["cup_2"]
    with pytest.raises(SimulationError):
        world.remove_object(a)
    world.reset()
    assert world.objects == ()
    frame = world.capture(noise=False)
    assert b.body_id not in np.unique(frame.segmentation)


def test_object_that_will_not_settle_is_named(library):
    with TabletopWorld(WorldConfig(settle_timeout=0.02)) as w:
        with pytest.raises(ObjectNotSettled, match="'ball_1'"):
            w.add_object(library["ball_1"], xy=(0.45, 0.0))
        assert w.objects == ()
    with TabletopWorld() as w:
        with pytest.raises(ObjectNotSettled, match="'can_1'.*off the table"):
            w.add_object(library["can_1"], xy=(2.0, 0.0))


def test_invalid_world_config_is_named():
    with pytest.raises(InvalidConfig, match="time_step"):
        WorldConfig(time_step=0.5)
    with pytest.raises(InvalidConfig, match="table_size"):
        WorldConfig(table_size=(0.0, 1.0))


def test_noise_is_seeded_by_the_world(library):
    frames = []
    for _ in range(2):
        with TabletopWorld(WorldConfig(seed=5)) as w:
            w.add_object(library["box_1"], xy=(0.45, 0.0))
            frames.append(w.capture())
    np.testing.assert_array_equal(frames[0].depth, frames[1].depth)
    np.testing.assert_array_equal(frames[0].rgb, frames[1].rgb)
    assert np.isnan(frames[0].depth).any()  # noise drops some returns


def test_a_step_hook_runs_only_inside_its_block(world):
    seen = []
    with pytest.raises(RuntimeError):
        with world.step_hook(seen.append):
            world.step(3)
            raise RuntimeError("the block fails")
    world.step(2)
    assert len(seen) == 3 and seen == sorted(seen)


def test_the_hand_model_holds_its_finger_joint_limits_in_the_worlds_physics(world):
    """Every finger joint pushed towards its lower limit (0.5 N m, one second) stops
    there: a distal phalanx that folds back through its stop lets a held object slide
    out (with one pass over the joint constraints per solver iteration, pybullet lets
    one of the three distal joints through by more than a radian)."""
    import pybullet as p

    from graspling.sim import jaco_model

    c = world.client
    body = p.loadURDF(str(jaco_model.jaco_urdf_path()), [0.0, 0.0, 0.5], useFixedBase=True,
                      flags=p.URDF_USE_INERTIA_FROM_FILE, physicsClientId=c)
    joints = range(p.getNumJoints(body, physicsClientId=c))
    fingers = [j for j in joints
               if p.getJointInfo(body, j, physicsClientId=c)[1].decode().startswith("joint_finger")]
    assert len(fingers) == 6
    for j in joints:
        p.setJointMotorControl2(body, j, p.POSITION_CONTROL, targetPosition=0.0, force=5.0,
                                physicsClientId=c)
    for j in fingers:
        p.setJointMotorControl2(body, j, p.VELOCITY_CONTROL, targetVelocity=-5.0, force=0.5,
                                physicsClientId=c)
    world.step(int(round(1.0 / world.config.time_step)))
    lower = np.array([p.getJointInfo(body, j, physicsClientId=c)[8] for j in fingers])
    angles = np.array([p.getJointState(body, j, physicsClientId=c)[0] for j in fingers])
    assert np.all(lower - angles < 0.01), (lower - angles).round(3)


@pytest.mark.parametrize("field", ["solver_iterations", "joint_solver_passes"])
@pytest.mark.parametrize("value", [0, 2.5, True])
def test_solver_settings_must_be_positive_integers(field, value):
    with pytest.raises(InvalidConfig, match=field):
        WorldConfig(**{field: value})
