"""The arm: IK with limits and FK check, IKFailure, and ruckig motions tracked at 240 Hz."""

from __future__ import annotations

import math

import numpy as np
import pybullet as pb
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from graspling.errors import IKFailure, InvalidConfig, InvalidInput
from graspling.sim import jaco_model
from graspling.sim.arm import TOP_DOWN, ArmConfig, JacoArm, chain_urdf, step_function


@pytest.fixture(scope="module")
def scene():
    """The arm at the origin on a ground plane (the table top, z = 0)."""
    client = pb.connect(pb.DIRECT)
    pb.setGravity(0, 0, -9.81, physicsClientId=client)
    pb.setTimeStep(1 / 240, physicsClientId=client)
    plane = pb.createMultiBody(0, pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=client),
                               physicsClientId=client)
    arm = JacoArm(client)
    yield client, arm, plane
    arm.close()
    pb.disconnect(client)


def _table_poses(n, seed):
    """Grasp-like poses over the tabletop: from above with a random yaw, the approach
    tilted up to 15 deg away from the base, heights 4-30 cm. (Steeper tilts close
    to the base leave the arm's workspace: IK rightly fails on some of them.)"""
    rng = np.random.default_rng(seed)
    poses = []
    while len(poses) < n:
        position = np.array([rng.uniform(0.28, 0.60), rng.uniform(-0.30, 0.30), rng.uniform(0.04, 0.30)])
        yaw = rng.uniform(-math.pi / 2, math.pi / 2)
        tilt = rng.uniform(0.0, math.radians(15))
        towards = math.atan2(position[1], position[0])
        rotation = (Rotation.from_euler("z", towards) * Rotation.from_euler("y", -tilt)
                    * Rotation.from_quat(TOP_DOWN) * Rotation.from_euler("z", yaw))
        poses.append((position, rotation.as_quat()))
    return poses


def test_ik_solution_is_within_the_limits_and_verified_by_fk(scene):
    _, arm, _ = scene
    for position, quaternion in _table_poses(8, seed=1):
        q = arm.inverse_kinematics(position, quaternion)
        assert np.all(q >= arm.lower) and np.all(q <= arm.upper)
        reached, orientation = arm.forward_kinematics(q)
        assert np.linalg.norm(reached - position) < arm.config.ik_position_tolerance
        angle = 2 * math.acos(min(1.0, abs(float(np.dot(orientation, quaternion)))))
        assert angle < arm.config.ik_orientation_tolerance


def test_gripper_frame_axes_follow_the_grasp_convention(scene):
    """z of the gripper frame = approach (palm -> object), y = closing direction."""
    _, arm, _ = scene
    q = arm.inverse_kinematics([0.45, 0.0, 0.15], TOP_DOWN)
    _, orientation = arm.forward_kinematics(q)
    R = np.array(pb.getMatrixFromQuaternion(orientation)).reshape(3, 3)
    np.testing.assert_allclose(R[:, 2], [0, 0, -1], atol=1e-2)
    np.testing.assert_allclose(np.abs(R[:, 1]), [0, 1, 0], atol=1e-2)


def test_ik_does_not_disturb_the_world(scene):
    client, arm, _ = scene
    before = arm.joint_positions()
    arm.inverse_kinematics([0.5, 0.2, 0.1], TOP_DOWN)
    arm.forward_kinematics(arm.config.rest_pose)
    np.testing.assert_array_equal(arm.joint_positions(), before)


@pytest.mark.parametrize("position", [[1.5, 0.0, 0.2], [0.0, 0.0, -0.6], [0.2, 0.9, 0.3]])
def test_out_of_reach_raises_ik_failure_naming_the_pose(scene, position):
    _, arm, _ = scene
    with pytest.raises(IKFailure, match=r"position \[" + str(round(position[0], 4))):
        arm.inverse_kinematics(position, TOP_DOWN)


def test_bad_pose_input_is_rejected(scene):
    _, arm, _ = scene
    with pytest.raises(InvalidInput, match="3 finite"):
        arm.inverse_kinematics([0.4, 0.0], TOP_DOWN)
    with pytest.raises(InvalidInput, match="quaternion"):
        arm.inverse_kinematics([0.4, 0.0, 0.2], [0, 0, 0, 0])
    with pytest.raises(InvalidInput, match="outside the limits"):
        arm.plan_to([0, 0, 0, 0, 0, 0])     # joint 2 and 3 cannot be 0
    with pytest.raises(InvalidConfig):
        ArmConfig(velocity_scale=1.5)
    with pytest.raises(InvalidConfig):
        ArmConfig(acceleration_limits=(1.0, 1.0))


def test_arm_reaches_20_table_poses_within_5_mm_and_the_velocity_limits(scene):
    client, arm, _ = scene
    arm.reset()
    step = step_function(client)
    limits = np.array(arm.limits.velocity)
    errors, peak_ratio, durations = [], 0.0, []
    for position, quaternion in _table_poses(20, seed=2):
        record = arm.move_to_pose(position, quaternion, step)
        reached, orientation = arm.grasp_pose()
        errors.append(float(np.linalg.norm(reached - position)))
        assert 2 * math.acos(min(1.0, abs(float(np.dot(orientation, quaternion))))) < 0.02
        # executed (measured) joint velocities, every 240 Hz step
        peak_ratio = max(peak_ratio, float(np.max(np.abs(record.velocity) / limits)))
        durations.append(record.trajectory.duration)
        assert record.aborted is None
        # the motion followed the ruckig plan closely all the way
        assert np.max(np.abs(record.measured - record.commanded)) < 0.02
    assert max(errors) < 5e-3, errors
    assert peak_ratio <= 1.01, peak_ratio      # within the limits up to 1 % tracking overshoot
    assert peak_ratio > 0.9                    # and the motions are time-optimal, not crawling
    assert min(durations) > 0.3


def test_slower_motion_takes_longer_and_stays_slower(scene):
    client, arm, _ = scene
    arm.reset()
    step = step_function(client)
    q = arm.inverse_kinematics([0.35, -0.2, 0.1], TOP_DOWN)
    fast = arm.move_to_joints(q, step)
    arm.reset()
    slow = arm.move_to_joints(q, step, speed=0.3)
    assert slow.trajectory.duration == pytest.approx(fast.trajectory.duration / 0.3, rel=1e-6)
    assert np.max(np.abs(slow.velocity) / np.array(arm.limits.velocity)) <= 0.3 * 1.01


def test_monitor_aborts_a_motion_and_the_arm_stops_there(scene):
    client, arm, _ = scene
    arm.reset()
    q = arm.inverse_kinematics([0.5, 0.25, 0.1], TOP_DOWN)
    calls = []

    def monitor():
        calls.append(1)
        return "stop" if len(calls) == 100 else None

    record = arm.move_to_joints(q, step_function(client), monitor=monitor)
    assert record.aborted == "stop" and record.steps == 100
    np.testing.assert_allclose(arm.target, record.measured[-1])
    for _ in range(120):
        pb.stepSimulation(physicsClientId=client)
    assert np.max(np.abs(arm.joint_positions() - record.measured[-1])) < 0.01


def test_a_kinematic_motion_ends_where_the_driven_one_does(scene):
    client, arm, plane = scene
    step = step_function(client)
    q = arm.inverse_kinematics([0.45, 0.1, 0.15], TOP_DOWN)
    arm.reset()
    driven = arm.move_to_joints(q, step)
    arm.reset()
    kinematic = arm.move_kinematic(q)
    # the same trajectory: the same simulated time, and the arm at its end, held there
    assert kinematic.steps == len(driven.trajectory.sample(arm.time_step)[0])
    np.testing.assert_allclose(arm.joint_positions(), q, atol=1e-9)
    np.testing.assert_allclose(arm.joint_positions(), driven.measured[-1], atol=driven.final_error + 1e-3)
    for _ in range(120):
        pb.stepSimulation(physicsClientId=client)
    assert np.max(np.abs(arm.joint_positions() - q)) < 0.01


def test_a_kinematic_motion_checks_contacts_on_the_way(scene):
    client, arm, plane = scene
    arm.reset()
    box = pb.createMultiBody(0, pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[0.05, 0.05, 0.05],
                                                        physicsClientId=client),
                             basePosition=[0.45, 0.1, 0.15], physicsClientId=client)
    try:
        q = arm.inverse_kinematics([0.45, 0.1, 0.15], TOP_DOWN)

        def monitor():
            touching = pb.getContactPoints(bodyA=arm.body, bodyB=box, physicsClientId=client)
            return "hit the box" if touching else None

        record = arm.move_kinematic(q, monitor=monitor)
        assert record.aborted == "hit the box"
        assert record.steps < len(record.trajectory.sample(arm.time_step)[0])
        # it stays at the sample before the touching one: not in the box
        np.testing.assert_allclose(arm.target, record.commanded[-2])
        np.testing.assert_allclose(arm.joint_positions(), record.commanded[-2], atol=1e-9)
        pb.performCollisionDetection(physicsClientId=client)
        touching = pb.getContactPoints(bodyA=arm.body, bodyB=box, physicsClientId=client)
        assert min((c[8] for c in touching), default=1.0) > -0.005
    finally:
        pb.removeBody(box, physicsClientId=client)


def _counting(client):
    steps = [0]

    def step():
        steps[0] += 1
        pb.stepSimulation(physicsClientId=client)
    return step, steps


def test_a_line_set_until_contact_ends_where_the_driven_one_does(scene):
    client, arm, _ = scene
    start, end = np.array([0.45, -0.10, 0.25]), np.array([0.45, -0.10, 0.12])
    q0 = arm.inverse_kinematics(start, TOP_DOWN)
    path = arm.plan_linear(end, TOP_DOWN, 0.05, start=q0)
    samples = len(path[0].sample(arm.time_step)[0])
    arm.reset(q0)
    step, driven_steps = _counting(client)
    driven = arm.follow(path, step)
    arm.reset(q0)
    step, set_steps = _counting(client)
    free = arm.follow(path, step, kinematic="until_contact")
    # nothing in the way: every sample set, no physics step, the same simulated time
    assert set_steps[0] == 0 and free.driven == 0 and free.steps == samples
    assert free.set_steps == samples and driven.set_steps == 0
    assert driven.driven == driven_steps[0] >= samples
    np.testing.assert_allclose(arm.joint_positions(), path[-1].target, atol=1e-9)
    np.testing.assert_allclose(free.measured[-1], driven.measured[-1], atol=driven.final_error + 1e-3)
    for _ in range(120):                       # held there by the motors
        pb.stepSimulation(physicsClientId=client)
    assert np.max(np.abs(arm.joint_positions() - path[-1].target)) < 0.01


def test_a_line_set_until_contact_is_driven_from_the_first_touch(scene):
    client, arm, _ = scene
    # wider than the open hand: its fingers come down onto the box's top on the way
    box = pb.createMultiBody(0.3, pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[0.10, 0.10, 0.03],
                                                          physicsClientId=client),
                             basePosition=[0.45, -0.10, 0.03], physicsClientId=client)
    try:
        for _ in range(60):
            pb.stepSimulation(physicsClientId=client)
        q0 = arm.inverse_kinematics([0.45, -0.10, 0.25], TOP_DOWN)
        path = arm.plan_linear([0.45, -0.10, 0.02], TOP_DOWN, 0.05, start=q0)
        samples = len(path[0].sample(arm.time_step)[0])
        arm.reset(q0)
        step, steps = _counting(client)
        record = arm.follow(path, step, kinematic="until_contact")
        assert 0 < record.driven == steps[0] < record.steps
        first_driven = record.steps - record.driven
        assert first_driven < samples                         # set up to the touch only
        # driven from the last sample before the first contact: not into the box
        arm.reset(record.commanded[first_driven - 1])
        pb.performCollisionDetection(physicsClientId=client)
        depths = [c[8] for c in pb.getContactPoints(bodyA=arm.body, bodyB=box, physicsClientId=client)]
        assert min(depths, default=1.0) > -0.002
    finally:
        pb.removeBody(box, physicsClientId=client)


def test_a_line_set_when_clear_is_driven_until_it_has_been_clear(scene):
    client, arm, _ = scene
    q0 = arm.inverse_kinematics([0.45, -0.10, 0.10], TOP_DOWN)
    arm.reset(q0)
    path = arm.plan_linear([0.45, -0.10, 0.25], TOP_DOWN, 0.05, start=q0)
    step, steps = _counting(client)
    record = arm.follow(path, step, kinematic="when_clear")
    # touching nothing, it is driven for clear_steps steps, then set
    assert record.driven == steps[0] == arm.config.clear_steps
    np.testing.assert_allclose(arm.joint_positions(), path[-1].target, atol=1e-9)
    with pytest.raises(InvalidInput, match="kinematic"):
        arm.follow(path, step, kinematic="sometimes")


def test_the_kinematic_chain_holds_the_arm_joints_only(scene):
    _, arm, _ = scene
    chain = chain_urdf(arm.urdf_path)
    client = pb.connect(pb.DIRECT)
    try:
        body = pb.loadURDF(str(chain), useFixedBase=True, physicsClientId=client)
        infos = [pb.getJointInfo(body, j, physicsClientId=client)
                 for j in range(pb.getNumJoints(body, physicsClientId=client))]
        movable = [info[1].decode() for info in infos if info[2] != pb.JOINT_FIXED]
        assert movable == list(jaco_model.ARM_JOINT_NAMES)
        assert not any("finger" in info[12].decode() for info in infos)
    finally:
        pb.disconnect(client)
    assert chain_urdf(arm.urdf_path) == chain               # written once


@settings(max_examples=25, deadline=None)
@given(st.lists(st.floats(-2.0, 2.0, allow_nan=False), min_size=6, max_size=6))
def test_the_kinematic_chain_puts_the_gripper_frame_where_the_whole_arm_does(scene, offsets):
    """FK on the chain-only copy against the world's arm with its fingers, set to the
    same joints (the world's arm is put back after)."""
    client, arm, _ = scene
    q = np.clip(np.asarray(arm.config.rest_pose) + offsets, arm.lower, arm.upper)
    position, quaternion = arm.forward_kinematics(q)
    saved = arm.joint_positions()
    for j, value in zip(arm.arm_joints, q):
        pb.resetJointState(arm.body, j, float(value), physicsClientId=client)
    try:
        world_position, world_quaternion = arm.grasp_pose()
    finally:
        arm.reset(saved)
    np.testing.assert_allclose(position, world_position, atol=1e-9)
    sign = 1.0 if float(np.dot(quaternion, world_quaternion)) > 0 else -1.0
    np.testing.assert_allclose(quaternion, sign * world_quaternion, atol=1e-9)


def test_a_urdf_without_the_gripper_frame_is_refused(tmp_path):
    from graspling.errors import SimulationError

    broken = tmp_path / "arm.urdf"
    broken.write_text('<robot name="x"><link name="base"/></robot>')
    with pytest.raises(SimulationError, match="grasp_frame"):
        chain_urdf(broken)
    garbled = tmp_path / "garbled.urdf"
    garbled.write_text("<robot")
    with pytest.raises(SimulationError, match="cannot read"):
        chain_urdf(garbled)


def _frame(approach, closing):
    z, y = np.asarray(approach, float), np.asarray(closing, float)
    return Rotation.from_matrix(np.column_stack([np.cross(y, z), y, z])).as_quat()


def test_horizontal_grasp_from_the_front_is_found_and_deterministic(scene):
    """A horizontal approach at 15 cm needs the seed bank (the rest pose is far);
    two arms built alike give the same answer whatever they solved before."""
    client, arm, _ = scene
    pose = ([0.55, 0.10, 0.15], _frame((1, 0, 0), (0, 1, 0)))
    q1 = arm.inverse_kinematics(*pose, seed=arm.config.rest_pose)
    reached, _ = arm.forward_kinematics(q1)
    assert np.linalg.norm(reached - pose[0]) < 1e-3
    other = JacoArm(client)
    try:
        other.inverse_kinematics([0.4, -0.2, 0.1], TOP_DOWN)     # a different history
        q2 = other.inverse_kinematics(*pose, seed=arm.config.rest_pose)
    finally:
        other.close()
        pb.removeBody(other.body, physicsClientId=client)
    np.testing.assert_allclose(q1, q2, atol=1e-9)


def test_solutions_with_the_elbow_under_the_table_are_refused(scene):
    """Close to the base a low horizontal approach is reachable only with the elbow
    below the table top: IK must say it is out of reach."""
    _, arm, _ = scene
    with pytest.raises(IKFailure):
        arm.inverse_kinematics([0.30, 0.0, 0.12], _frame((1, 0, 0), (0, 1, 0)))
    relaxed = JacoArm(arm.client, config=ArmConfig(min_link_height=-1.0))
    try:
        q = relaxed.inverse_kinematics([0.30, 0.0, 0.12], _frame((1, 0, 0), (0, 1, 0)))
        relaxed.forward_kinematics(q)
        heights = [pb.getLinkState(relaxed._kin.body, j, physicsClientId=relaxed._kin.client)[4][2]
                   for j in relaxed.arm_joints[1:]]
        assert min(heights) < 0.02
    finally:
        relaxed.close()
        pb.removeBody(relaxed.body, physicsClientId=arm.client)


def test_straight_line_motion_stays_on_the_line_within_the_limits(scene):
    client, arm, _ = scene
    arm.reset()
    step = step_function(client)
    start = np.array([0.45, 0.10, 0.20])
    end = np.array([0.45, 0.10, 0.05])
    arm.move_to_pose(start, TOP_DOWN, step)
    record = arm.move_linear(end, TOP_DOWN, step, speed=0.05)
    assert len(record.segments) == 1                       # one spline, one timing profile
    # the planned duration is that of 15 cm at 5 cm/s (plus the ramps at the ends)
    assert 2.8 <= record.planned_duration < 4.0
    direction = (end - start) / np.linalg.norm(end - start)
    lateral = []
    for q in record.measured[::4]:
        position, _ = arm.forward_kinematics(q)
        offset = position - start
        lateral.append(np.linalg.norm(offset - offset.dot(direction) * direction))
    assert max(lateral) < 3e-3
    assert np.linalg.norm(arm.grasp_pose()[0] - end) < 2e-3
    assert np.max(np.abs(record.velocity) / np.array(arm.limits.velocity)) <= 1.01


def _angle(q1, q2) -> float:
    """The rotation between two quaternions (x, y, z, w), rad, as scipy computes it."""
    return float((Rotation.from_quat(q1) * Rotation.from_quat(q2).inv()).magnitude())


@settings(max_examples=25, deadline=None)
@given(st.lists(st.floats(-0.5, 0.5, allow_nan=False), min_size=6, max_size=6))
def test_ik_recovers_every_pose_the_arm_can_take(scene, offsets):
    """FK of a configuration near the ready pose, then IK from the rest pose: the
    gripper pose is reached again (maybe by other joints) to within tolerance."""
    _, arm, _ = scene
    q = np.clip(np.asarray(arm.config.rest_pose) + offsets, arm.lower, arm.upper)
    position, orientation = arm.forward_kinematics(q)
    assume(position[2] > 0.05)
    solution = arm.inverse_kinematics(position, orientation, seed=arm.config.rest_pose)
    reached, quaternion = arm.forward_kinematics(solution)
    assert np.linalg.norm(reached - position) < arm.config.ik_position_tolerance
    assert _angle(quaternion, orientation) < arm.config.ik_orientation_tolerance


@given(st.lists(st.floats(-1.0, 1.0, allow_nan=False), min_size=4, max_size=4),
       st.floats(0.0, 3.0), st.lists(st.floats(-1.0, 1.0, allow_nan=False), min_size=3, max_size=3))
def test_the_angle_between_two_quaternions_is_exact_near_zero(components, angle, axis):
    """The rotation between two poses, as scipy's rotation gives it, also for two
    equal poses read in single precision (the arccosine of their dot product made
    about 1e-3 rad of those, a tenth of the IK's orientation tolerance)."""
    from graspling.sim.arm import _quat_angle

    assume(np.linalg.norm(components) > 0.1 and np.linalg.norm(axis) > 0.1)
    first = Rotation.from_quat(components)
    turned = Rotation.from_rotvec(np.asarray(axis) / np.linalg.norm(axis) * angle) * first
    expected = _angle(turned.as_quat(), first.as_quat())
    assert _quat_angle(turned.as_quat(), first.as_quat()) == pytest.approx(expected, abs=1e-9)
    single = first.as_quat().astype(np.float32).astype(np.float64)
    assert _quat_angle(single, first.as_quat()) < 1e-6


@given(st.lists(st.floats(-0.5, 0.5, allow_nan=False), min_size=6, max_size=6),
       st.lists(st.floats(-0.02, 0.02, allow_nan=False), min_size=6, max_size=6))
def test_a_waypoint_a_step_from_its_seed_is_solved_by_newton_steps(scene, offsets, step):
    """The straight lines' waypoints: from the joints of a nearby pose, the Newton
    steps reach the pose of joints up to 0.02 rad away to 1e-4 m, and find those
    joints (a 6-joint arm's answer near the seed is unique); a pose out of reach
    gives None, for the general solver to report."""
    _, arm, _ = scene
    seed = np.clip(np.asarray(arm.config.rest_pose) + offsets, arm.lower + 0.05, arm.upper - 0.05)
    q = seed + step
    position, orientation = arm.forward_kinematics(q)
    assume(position[2] > 0.05)
    assume(arm._clear_of_table(q) and arm._clear_of_table(seed))
    # away from the wrist singularity, where the step's joints are not the only answer
    linear, angular = pb.calculateJacobian(arm._kin.body, arm._kin.grasp_link, [0.0, 0.0, 0.0],
                                           [float(v) for v in q], [0.0] * 6, [0.0] * 6,
                                           physicsClientId=arm._kin.client)
    assume(np.linalg.svd(np.vstack([linear, angular]), compute_uv=False)[-1] > 0.05)
    solution = arm._newton(seed, position, orientation)
    assert solution is not None
    reached, quaternion = arm.forward_kinematics(solution)
    assert np.linalg.norm(reached - position) < 1e-4
    assert _angle(quaternion, orientation) < 1e-3
    np.testing.assert_allclose(solution, q, atol=1e-3)
    assert arm._newton(seed, position + [2.0, 0.0, 0.0], orientation) is None


def test_a_straight_line_past_the_wrist_singularity_never_turns_back(scene):
    """The descent to the place pose of a tilted side grasp (a mug's, from a trial):
    the wrist turns fast near its singularity. Chained point-to-point segments had
    to pass every waypoint at the line's joint rates there and looped back and
    forth (the hand rose and fell, and took 6.7 s for 15 cm at 8 cm/s)."""
    _, arm, _ = scene
    arm.reset()
    carry = np.array([3.53, 3.69, 1.22, 0.38, 0.76, 2.78])
    start, orientation = arm.forward_kinematics(carry)
    end = start - np.array([0.0, 0.0, 0.15])
    segments = arm.plan_linear(end, orientation, 0.08, start=carry)
    q = np.vstack([segment.sample(0.01)[1] for segment in segments])
    heights = np.array([arm.forward_kinematics(joints)[0][2] for joints in q])
    assert np.all(np.diff(heights) <= 1e-4)
    assert np.linalg.norm(arm.forward_kinematics(q[-1])[0] - end) < 2e-3
    assert sum(segment.duration for segment in segments) < 0.15 / 0.08 + 1.5


def test_a_straight_line_keeps_the_joint_limits_but_for_the_jerk_of_its_bends(scene):
    """The same descent, sampled finely: velocity and acceleration within the arm's
    limits; the jerk over them only by the curvature terms that plan_path_motion's
    bound leaves out (its docstring: up to about a third near a wrist singularity)."""
    _, arm, _ = scene
    arm.reset()
    carry = np.array([3.53, 3.69, 1.22, 0.38, 0.76, 2.78])
    start, orientation = arm.forward_kinematics(carry)
    (path,) = arm.plan_linear(start - np.array([0.0, 0.0, 0.15]), orientation, 0.08, start=carry)
    dt = 1e-4
    _, _, qd, qdd = path.sample(dt)
    limits = arm.limits
    assert np.max(np.abs(qd) / np.asarray(limits.velocity)) <= 1.0 + 1e-6
    assert np.max(np.abs(qdd) / np.asarray(limits.acceleration)) <= 1.0 + 1e-6
    jerk = np.max(np.abs(np.diff(qdd, axis=0)) / dt / np.asarray(limits.jerk))
    assert 1.0 < jerk <= 1.4
