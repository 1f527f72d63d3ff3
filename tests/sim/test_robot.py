"""The narrow robot interface: execute_grasp end to end on a minimal scene, each
failure reason, and the real tabletop world."""

from __future__ import annotations

import numpy as np
import pybullet as pb
import pytest

from graspling.grasping.types import Grasp, GraspStrategy
from graspling.errors import IKFailure, InvalidConfig, InvalidInput
from graspling.sim.arm import TOP_DOWN
from graspling.sim.hand import HandConfig
from graspling.sim.robot import ExecutionResult, FailureReason, GraspStage, RobotConfig, SimulatedRobot


class PlaneWorld:
    """The least a robot needs of a world: a client, ``step`` and ``capture``
    (here a tiny camera image), with a ground plane as the table top."""

    def __init__(self) -> None:
        self.client = pb.connect(pb.DIRECT)
        pb.setGravity(0, 0, -9.81, physicsClientId=self.client)
        pb.setTimeStep(1 / 240, physicsClientId=self.client)
        self.plane = pb.createMultiBody(0, pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=self.client),
                                        physicsClientId=self.client)
        pb.changeDynamics(self.plane, -1, lateralFriction=0.8, physicsClientId=self.client)
        self.captures = 0
        self.steps = 0

    def step(self, n: int = 1) -> None:
        for _ in range(int(n)):
            pb.stepSimulation(physicsClientId=self.client)
            self.steps += 1

    def capture(self):
        self.captures += 1
        view = pb.computeViewMatrix([0.9, -0.5, 0.6], [0.4, 0.0, 0.1], [0, 0, 1])
        projection = pb.computeProjectionMatrixFOV(55, 4 / 3, 0.05, 4.0)
        _, _, rgb, _, _ = pb.getCameraImage(80, 60, view, projection, renderer=pb.ER_TINY_RENDERER,
                                            physicsClientId=self.client)
        return np.reshape(rgb, (60, 80, 4))[:, :, :3]

    def add_box(self, xy, half_extents, mass=0.2, friction=1.0) -> int:
        shape = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half_extents, physicsClientId=self.client)
        visual = pb.createVisualShape(pb.GEOM_BOX, halfExtents=half_extents, rgbaColor=[0.8, 0.2, 0.2, 1],
                                      physicsClientId=self.client)
        body = pb.createMultiBody(mass, shape, visual, [xy[0], xy[1], half_extents[2]],
                                  physicsClientId=self.client)
        pb.changeDynamics(body, -1, lateralFriction=friction, physicsClientId=self.client)
        self.step(60)
        return body

    def position(self, body) -> np.ndarray:
        return np.array(pb.getBasePositionAndOrientation(body, physicsClientId=self.client)[0])

    def close(self) -> None:
        pb.disconnect(self.client)


def top_grasp(x, y, z, width=0.06, standoff=0.15) -> Grasp:
    """A hand-written grasp from above: approach -z, fingers closing along y."""
    position = np.array([x, y, z])
    return Grasp(strategy=GraspStrategy.TOP, position=position, orientation=np.array(TOP_DOWN),
                 width=width, pre_grasp_position=position + [0.0, 0.0, standoff],
                 pre_grasp_orientation=np.array(TOP_DOWN))


@pytest.fixture
def world():
    w = PlaneWorld()
    yield w
    w.close()


@pytest.fixture
def robot(world):
    r = SimulatedRobot(world)
    r.reset()
    yield r
    r.arm.close()


def test_reset_and_observe_use_the_world(robot, world):
    frame = robot.reset()
    assert frame.shape == (60, 80, 3) and world.captures == 2      # the fixture reset once
    np.testing.assert_allclose(robot.arm.joint_positions(), robot.config.park_pose, atol=1e-3)
    record = robot.move_to_pose([0.40, -0.20, 0.20], TOP_DOWN)
    assert np.linalg.norm(robot.arm.grasp_pose()[0] - [0.40, -0.20, 0.20]) < 5e-3
    assert record.trajectory.duration > 0
    with pytest.raises(IKFailure):
        robot.move_to_pose([2.0, 0.0, 0.2], TOP_DOWN)


@pytest.mark.parametrize("kinematic_transit", [True, False])
def test_grasp_from_above_picks_carries_and_places_a_box(world, kinematic_transit):
    robot = SimulatedRobot(world, config=RobotConfig(kinematic_transit=kinematic_transit,
                                                     kinematic_free_motion=kinematic_transit))
    robot.reset()
    box = world.add_box((0.45, 0.10), [0.025, 0.03, 0.04])
    start = world.position(box)
    place = np.array([0.40, -0.15, 0.05])
    result = robot.execute_grasp(top_grasp(0.45, 0.10, 0.05), place_position=place)
    assert isinstance(result, ExecutionResult)
    assert result.success, result.message
    assert result.stage is GraspStage.DONE and result.failure is None
    assert result.object_id == box
    assert result.lift_height > 0.6 * 0.15
    assert result.approach_displacement < 0.02           # the slow approach barely pushed it
    end = world.position(box)
    # the box now stands on the table near the place position
    assert abs(end[2] - start[2]) < 0.005
    assert np.linalg.norm(end[:2] - place[:2]) < 0.04
    np.testing.assert_allclose(result.object_displacement, end - start, atol=1e-9)
    assert pb.getNumConstraints(physicsClientId=world.client) == 0      # friction only
    for stage in ("pre_grasp", "approach", "close", "lift", "carry", "place", "release"):
        assert result.timings[stage] > 0
    # the 15 cm approach runs along a straight line at the slow approach speed
    assert result.timings["approach"] >= 0.9 * 0.15 / robot.config.approach_speed
    assert all(f.stopped_by == "torque" for f in result.closing.fingers)
    assert result.to_dict()["failure"] is None
    # the hand's own joints said it held the box all the way
    assert result.sensed_grip == "held"
    robot.arm.close()


def _driven_and_set(run):
    """``run(world, robot)`` with every motion driven, then with the free motions set
    (``kinematic_free_motion``), each in a world of its own: the two outcomes."""
    outcomes = []
    for free in (False, True):
        world = PlaneWorld()
        try:
            robot = SimulatedRobot(world, config=RobotConfig(kinematic_free_motion=free))
            robot.reset()
            outcomes.append(run(world, robot))
            robot.arm.close()
        finally:
            world.close()
    return outcomes


def test_free_motion_set_along_its_path_keeps_the_grasp_and_saves_physics():
    # the same box and grasp as above, the approach and retreat driven or set
    def grasp(world, robot):
        box = world.add_box((0.45, 0.10), [0.025, 0.03, 0.04])
        before = world.steps
        result = robot.execute_grasp(top_grasp(0.45, 0.10, 0.05),
                                     place_position=[0.40, -0.15, 0.05])
        return result, world.steps - before, world.position(box)

    (driven, driven_steps, driven_end), (free, free_steps, free_end) = _driven_and_set(grasp)
    assert driven.success and free.success, (driven.message, free.message)
    # the same simulated time, in far fewer physics steps: the approach and most of
    # the retreat touch nothing
    assert free.timings["approach"] == pytest.approx(driven.timings["approach"], abs=0.1)
    assert free_steps < driven_steps - 0.8 * driven.timings["approach"] / (1 / 240)
    np.testing.assert_allclose(free_end, driven_end, atol=0.01)
    assert free.closing.fingers[0].stopped_by == driven.closing.fingers[0].stopped_by == "torque"


def test_park_is_set_where_clear_and_gives_the_skipped_time_to_a_moving_object():
    # the arm goes from above the table to the park pose while a box slides across
    # the table; driven or set, the arm ends parked and the box where it comes to rest
    def park(world, robot):
        robot.move_to_pose([0.40, 0.20, 0.25], TOP_DOWN)
        box = world.add_box((0.45, -0.20), [0.03, 0.03, 0.03], friction=0.2)
        pb.resetBaseVelocity(box, [0.8, 0.0, 0.0], [0.0, 0.0, 0.0], physicsClientId=world.client)
        before = world.steps
        record = robot.park()
        linear, _ = pb.getBaseVelocity(box, physicsClientId=world.client)
        np.testing.assert_allclose(robot.arm.joint_positions(), robot.config.park_pose, atol=2e-3)
        return record, world.steps - before, world.position(box), np.linalg.norm(linear)

    (driven, driven_steps, driven_end, _), (free, free_steps, free_end, speed) = \
        _driven_and_set(park)
    assert driven.set_steps == 0 and free.set_steps > 0.5 * free.steps
    assert free.steps == pytest.approx(driven.steps, abs=5)
    assert free_steps < 0.5 * driven_steps
    # the box slid ~20 cm (half a second) in either case and is at rest where the driven park left it
    assert speed < 0.01
    assert np.linalg.norm(driven_end[:2] - [0.45, -0.20]) > 0.15
    np.testing.assert_allclose(free_end, driven_end, atol=2e-3)


def test_the_release_opening_is_set_once_the_fingers_are_clear():
    # the hand closes on a box and lets go; driven, or set from the moment the
    # fingers have touched nothing for clear_steps: the same open hand and box
    def release(world, robot):
        box = world.add_box((0.45, 0.0), [0.025, 0.03, 0.04])
        robot.move_to_pose([0.45, 0.0, 0.20], TOP_DOWN)
        robot.move_to_pose([0.45, 0.0, 0.05], TOP_DOWN, speed=0.3)
        closing = robot.close_hand()
        assert closing.holding
        before = world.steps
        seconds = robot.hand.open(robot._step, clear_steps=robot._clear_steps())
        assert not robot.hand.touching()
        proximal, distal = robot.hand.joint_angles()
        np.testing.assert_allclose(np.concatenate([proximal, distal]), 0.0, atol=0.02)
        return seconds, robot.hand.set_steps, world.steps - before, world.position(box)

    (driven, driven_set, driven_steps, driven_box), (free, free_set, free_steps, free_box) = \
        _driven_and_set(release)
    assert driven_set == 0 and driven_steps == round(driven / (1 / 240))
    # the same simulated time, but the physics stepped only until the fingers were clear
    assert free == pytest.approx(driven)
    assert free_set > 0 and free_steps + free_set == driven_steps
    assert free_steps < 0.5 * driven_steps
    np.testing.assert_allclose(free_box, driven_box, atol=1e-3)


def test_unreachable_grasp_fails_before_the_arm_moves(robot, world):
    before = robot.arm.joint_positions()
    # the check alone, without moving: the whole sequence is out of reach, and why
    why = robot.check_reachable(top_grasp(1.30, 0.0, 0.05))
    assert why is not None and "1.3" in why
    assert robot.check_reachable(top_grasp(0.45, 0.0, 0.05)) is None
    np.testing.assert_allclose(robot.arm.joint_positions(), before, atol=1e-9)
    result = robot.execute_grasp(top_grasp(1.30, 0.0, 0.05))
    assert not result.success
    assert result.failure is FailureReason.UNREACHABLE and result.stage is GraspStage.PLANNING
    assert "1.3" in result.message
    np.testing.assert_allclose(robot.arm.joint_positions(), before, atol=1e-9)


def test_the_grasp_just_checked_is_executed_without_solving_its_ik_again(robot, world):
    world.add_box((0.45, 0.0), [0.025, 0.03, 0.04])
    grasp = top_grasp(0.45, 0.0, 0.05)
    place = np.array([0.40, -0.15, 0.05])
    assert robot.check_reachable(grasp, place_position=place) is None
    calls = []
    solve = robot.arm.inverse_kinematics

    def counting(*args, **kwargs):
        calls.append(args)
        return solve(*args, **kwargs)

    robot.arm.inverse_kinematics = counting
    result = robot.execute_grasp(grasp, place_position=place)
    assert result.success, result.message
    # the only solves are the retreat's, from where the guarded set-down stopped
    assert all(np.allclose(args[0][:2], place[:2], atol=2e-3) and args[0][2] > place[2]
               for args in calls)
    # another grasp is planned afresh
    before = len(calls)
    assert robot.check_reachable(top_grasp(0.40, 0.05, 0.05), place_position=place) is None
    assert len(calls) > before


def test_closing_on_air_is_an_empty_hand(robot, world):
    world.add_box((0.45, 0.25), [0.025, 0.025, 0.04])
    result = robot.execute_grasp(top_grasp(0.40, -0.20, 0.05))
    assert not result.success
    assert result.failure is FailureReason.EMPTY_HAND and result.stage is GraspStage.CLOSE
    assert all(f.stopped_by == "limit" for f in result.closing.fingers)
    # the hand knows it from its joints alone (no torque stop short of the limit)
    assert result.sensed_grip.startswith("empty")


def test_a_grasp_too_low_collides_on_the_approach(robot, world):
    box = world.add_box((0.45, 0.0), [0.025, 0.03, 0.04])
    # the grasp point 5 cm below the top would put the palm into the box
    result = robot.execute_grasp(top_grasp(0.45, 0.0, 0.0))
    assert not result.success
    assert result.failure is FailureReason.COLLISION_ON_APPROACH
    assert result.stage is GraspStage.APPROACH
    assert result.object_id == box


def test_a_slippery_heavy_object_slips_on_the_lift(robot, world):
    box = world.add_box((0.45, 0.0), [0.025, 0.03, 0.04], mass=1.5, friction=0.05)
    result = robot.execute_grasp(top_grasp(0.45, 0.0, 0.05))
    assert not result.success
    assert result.failure is FailureReason.SLIPPED and result.stage is GraspStage.LIFT
    assert result.lift_height < 0.6 * 0.15
    assert world.position(box)[2] < 0.06          # it stayed on (or fell back to) the table
    # the pressing fingers swung past their stop as the box left them: a sensed loss
    assert result.sensed_grip.startswith("lost")


@pytest.mark.parametrize("config, held", [
    (RobotConfig(), True),
    (RobotConfig(hand=HandConfig(slip_torque=0.0)), False),
    (RobotConfig(reflex_min_width=0.07), False)])
def test_the_grip_reflex_carries_a_heavy_box_the_squeeze_alone_lets_slip(world, config, held):
    # 0.8 kg at a friction of 0.36 between pads and box
    box = world.add_box((0.45, 0.0), [0.025, 0.03, 0.04], mass=0.8, friction=0.3)
    robot = SimulatedRobot(world, config=config)
    robot.reset()
    result = robot.execute_grasp(top_grasp(0.45, 0.0, 0.05))
    robot.arm.close()
    assert result.success is held, result.message
    assert robot.hand.firmed is held and result.grip_firmed is held
    if not held:
        assert result.failure is FailureReason.SLIPPED
        assert world.position(box)[2] < 0.06


@pytest.mark.parametrize("guarded", [True, False])
def test_the_set_down_stops_where_the_object_touches_the_table(world, guarded):
    # the place pose lies 3 cm lower than the grasp, as when the object slid in the
    # hand: a guarded descent releases it where it meets the table, the blind one
    # goes on down to the pose, pressing the box into the table
    robot = SimulatedRobot(world, config=RobotConfig(set_down_on_contact=guarded))
    robot.reset()
    box = world.add_box((0.45, 0.10), [0.025, 0.03, 0.04])
    released = []
    opening = robot.hand.open

    def record_open(step, **options):
        released.append(float(robot.arm.grasp_pose()[0][2]))
        return opening(step, **options)

    robot.hand.open = record_open
    place = np.array([0.40, -0.15, 0.02])
    result = robot.execute_grasp(top_grasp(0.45, 0.10, 0.05), place_position=place)
    robot.arm.close()
    assert result.success, result.message
    # the hand opens before the approach, then to release
    assert len(released) == 2
    if guarded:
        assert released[-1] > place[2] + 0.02
    else:
        assert released[-1] < place[2] + 0.01
    assert np.linalg.norm(world.position(box)[:2] - place[:2]) < 0.04


def test_the_set_down_monitor_names_an_object_that_left_the_hand(robot, world):
    from graspling.sim.robot import DROPPED

    box = world.add_box((0.45, 0.10), [0.025, 0.03, 0.04])
    monitor = robot._set_down_monitor(box)
    world.step(1)
    # on the table and out of the hand: not a set-down but a drop, after ten steps
    assert [monitor() for _ in range(9)] == [None] * 9
    assert monitor() == DROPPED
    assert SimulatedRobot(world, arm=robot.arm, config=RobotConfig(set_down_on_contact=False)
                          )._set_down_monitor(box) is None


def test_an_object_lost_on_the_way_down_is_a_slip_at_the_release(robot, world):
    box = world.add_box((0.45, 0.10), [0.025, 0.03, 0.04])
    guarded = robot._set_down_monitor

    def losing(target, reflex=None):
        monitor = guarded(target, reflex)
        # the box leaves the hand as the descent begins: it lands on the table aside
        pb.resetBasePositionAndOrientation(box, [0.60, 0.30, 0.04], [0, 0, 0, 1],
                                           physicsClientId=world.client)
        return monitor

    robot._set_down_monitor = losing
    result = robot.execute_grasp(top_grasp(0.45, 0.10, 0.05), place_position=[0.40, -0.15, 0.05])
    assert not result.success
    assert result.failure is FailureReason.SLIPPED and result.stage is GraspStage.RELEASE
    assert "fell from the hand" in result.message


def test_a_released_object_still_moving_is_given_the_time_to_come_to_rest(robot, world):
    box = world.add_box((0.45, 0.10), [0.025, 0.03, 0.04])
    hold = int(round(0.1 * 240))
    # at rest: only the hold time is stepped
    assert robot._until_at_rest(box, 500) == hold - 1
    # pushed: it slides until friction stops it, within the limit
    pb.resetBaseVelocity(box, [0.5, 0.0, 0.0], physicsClientId=world.client)
    steps = robot._until_at_rest(box, 500)
    assert hold < steps < 500
    assert robot._at_rest(box)
    # never more than the limit
    pb.resetBaseVelocity(box, [0.5, 0.0, 0.0], physicsClientId=world.client)
    assert robot._until_at_rest(box, 10) == 10


def test_bad_arguments_are_rejected(robot, world):
    with pytest.raises(InvalidInput, match="lift_height"):
        robot.execute_grasp(top_grasp(0.45, 0.0, 0.05), lift_height=0.0)
    with pytest.raises(InvalidInput, match="place_position"):
        robot.execute_grasp(top_grasp(0.45, 0.0, 0.05), place_position=[0.4, 0.1])
    with pytest.raises(InvalidConfig):
        RobotConfig(carry_speed=2.0)
    with pytest.raises(InvalidConfig):
        RobotConfig(approach_speed=0.0)
    with pytest.raises(InvalidConfig, match="hold_tolerance"):
        RobotConfig(hold_tolerance=0.0)
    assert RobotConfig(hold_tolerance=0.03).hold_tolerance == 0.03
    with pytest.raises(InvalidConfig, match="kinematic_free_motion"):
        RobotConfig(kinematic_free_motion="no")
    with pytest.raises(InvalidConfig, match="reflex_min_width"):
        RobotConfig(reflex_min_width=float("nan"))


@pytest.mark.slow
def test_grasp_in_the_tabletop_world(tmp_path):
    """The arm in the real world of sim.world: pick a built-in box from above."""
    from graspling.sim.objects import builtin_library
    from graspling.sim.world import TabletopWorld

    with TabletopWorld() as world:
        library = builtin_library(cache_dir=tmp_path)
        spec = next(s for s in library if s.category == "box" and s.scale3 is not None)
        placed = world.add_object(spec, xy=(0.45, 0.05), yaw=0.0)
        lo, hi = (np.array(v) for v in pb.getAABB(placed.body_id, -1, physicsClientId=world.client))
        robot = SimulatedRobot(world)
        try:
            robot.reset()
            size = hi - lo
            axis = 0 if size[0] < size[1] else 1      # close across the narrower side
            yaw_quat = pb.getQuaternionFromEuler([0.0, 0.0, np.pi / 2 if axis == 0 else 0.0])
            orientation = np.array(pb.multiplyTransforms([0, 0, 0], yaw_quat, [0, 0, 0], TOP_DOWN)[1])
            centre = (lo + hi) / 2
            position = np.array([centre[0], centre[1], hi[2] - min(0.03, size[2] / 2)])
            grasp = Grasp(GraspStrategy.TOP, position, orientation, float(size[axis]),
                          position + [0, 0, 0.15], orientation)
            result = robot.execute_grasp(grasp, place_position=[0.40, -0.15, position[2]])
            assert result.success, result.message
            assert result.object_id == placed.body_id
            end = world.object_pose(placed)[:3, 3]
            assert np.linalg.norm(end[:2] - [0.40, -0.15]) < 0.05
            # back in the park pose the camera sees the object again, the arm hardly
            assert "park" in result.timings
            frame = robot.observe()
            assert frame.mask(placed.body_id).sum() > 300
            assert frame.mask(robot.arm.body).mean() < 0.08
        finally:
            robot.arm.close()


@pytest.mark.slow
def test_horizontal_side_grasp_from_the_front_lifts_a_tall_box(robot, world):
    from scipy.spatial.transform import Rotation

    box = world.add_box((0.55, 0.10), [0.025, 0.025, 0.10], mass=0.3)
    approach, closing = np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
    orientation = Rotation.from_matrix(np.column_stack([np.cross(closing, approach), closing,
                                                        approach])).as_quat()
    position = np.array([0.55, 0.10, 0.15])
    grasp = Grasp(GraspStrategy.HORIZONTAL_SIDE, position, orientation, 0.05,
                  position - 0.15 * approach, orientation)
    result = robot.execute_grasp(grasp, place_position=position + [-0.10, 0.0, 0.0])
    assert result.success, result.message
    assert result.object_id == box and result.lift_height > 0.6 * 0.15
    assert all(f.stopped_by == "torque" for f in result.closing.fingers)


def test_an_arm_from_another_client_is_refused(world):
    from graspling.errors import SimulationError
    from graspling.sim.arm import JacoArm

    other = pb.connect(pb.DIRECT)
    arm = JacoArm(other)
    try:
        with pytest.raises(SimulationError, match="another pybullet client"):
            SimulatedRobot(world, arm)
    finally:
        arm.close()
        pb.disconnect(other)
