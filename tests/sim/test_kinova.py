"""Our JACO model carries the real j2n6s300's facts; Kinova's own model loads too."""

from __future__ import annotations

import math

import numpy as np
import pybullet as pb
import pytest

from graspling.sim import jaco_model
from graspling.sim.arm import TOP_DOWN, JacoArm, step_function
from tests.helpers import shared_path

pytest.importorskip("xacro", reason="converting Kinova's description needs the xacro package")


@pytest.fixture(scope="module")
def kinova_urdf(tmp_path_factory):
    folder = shared_path("robots", "kinova")
    return jaco_model.kinova_urdf_from_xacro(folder, out_dir=tmp_path_factory.mktemp("kinova"))


@pytest.fixture
def client():
    c = pb.connect(pb.DIRECT)
    yield c
    pb.disconnect(c)


def _index(body, client, kind):
    column = 1 if kind == "joint" else 12
    return {pb.getJointInfo(body, i, physicsClientId=client)[column].decode().removeprefix("j2n6s300_"): i
            for i in range(pb.getNumJoints(body, physicsClientId=client))}


def test_forward_kinematics_match_kinovas_model(kinova_urdf, client):
    ours = pb.loadURDF(str(jaco_model.jaco_urdf_path()), useFixedBase=True, physicsClientId=client)
    theirs = pb.loadURDF(str(kinova_urdf), useFixedBase=True, physicsClientId=client)
    oj, ol = _index(ours, client, "joint"), _index(ours, client, "link")
    tj, tl = _index(theirs, client, "joint"), _index(theirs, client, "link")
    rng = np.random.default_rng(7)
    frames = ["end_effector", "link_finger_tip_1", "link_finger_tip_2", "link_finger_tip_3", "link_4"]
    for _ in range(10):
        q = rng.uniform(0.9, 5.3, size=6)
        fingers = rng.uniform(0.0, 1.4, size=6)
        for name, value in zip(jaco_model.ARM_JOINT_NAMES + jaco_model.FINGER_JOINT_NAMES
                               + jaco_model.FINGER_TIP_JOINT_NAMES, np.concatenate([q, fingers])):
            pb.resetJointState(ours, oj[name], value, physicsClientId=client)
            pb.resetJointState(theirs, tj[name], value, physicsClientId=client)
        for frame in frames:
            a = pb.getLinkState(ours, ol[frame], computeForwardKinematics=True, physicsClientId=client)
            b = pb.getLinkState(theirs, tl[frame], computeForwardKinematics=True, physicsClientId=client)
            np.testing.assert_allclose(a[4], b[4], atol=1e-6, err_msg=frame)
            assert abs(float(np.dot(a[5], b[5]))) == pytest.approx(1.0, abs=1e-6), frame


def test_joint_limits_and_masses_are_kinovas(kinova_urdf, client):
    ours = pb.loadURDF(str(jaco_model.jaco_urdf_path()), useFixedBase=True, physicsClientId=client)
    theirs = pb.loadURDF(str(kinova_urdf), useFixedBase=True, physicsClientId=client)
    oj, tj = _index(ours, client, "joint"), _index(theirs, client, "joint")
    for name in ("joint_2", "joint_3", "joint_finger_1", "joint_finger_tip_2"):
        a = pb.getJointInfo(ours, oj[name], physicsClientId=client)
        b = pb.getJointInfo(theirs, tj[name], physicsClientId=client)
        assert a[8:12] == pytest.approx(b[8:12]), name        # lower, upper, effort, velocity
    for name in jaco_model.ARM_JOINT_NAMES:
        a = pb.getJointInfo(ours, oj[name], physicsClientId=client)
        b = pb.getJointInfo(theirs, tj[name], physicsClientId=client)
        assert a[10:12] == pytest.approx(b[10:12]), name       # effort and velocity limits
        # the arm links' masses are Kinova's (kinova_inertial.xacro)
        assert pb.getDynamicsInfo(ours, oj[name], physicsClientId=client)[0] == pytest.approx(
            pb.getDynamicsInfo(theirs, tj[name], physicsClientId=client)[0])
    assert math.degrees(pb.getJointInfo(ours, oj["joint_2"], physicsClientId=client)[8]) == pytest.approx(47)


def test_jaco_arm_drives_kinovas_own_model(kinova_urdf, client):
    pb.setGravity(0, 0, -9.81, physicsClientId=client)
    arm = JacoArm(client, urdf_path=kinova_urdf)
    try:
        target = np.array([0.45, 0.10, 0.15])
        record = arm.move_to_pose(target, TOP_DOWN, step_function(client))
        position, _ = arm.grasp_pose()
        assert np.linalg.norm(position - target) < 5e-3
        assert record.aborted is None
    finally:
        arm.close()


def test_the_hand_closes_on_a_box_with_kinovas_fingers(kinova_urdf, client):
    from graspling.sim.hand import JacoHand

    pb.setGravity(0, 0, -9.81, physicsClientId=client)
    pb.createMultiBody(0, pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=client),
                       physicsClientId=client)
    box = pb.createMultiBody(0.2, pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[0.03, 0.03, 0.05],
                                                          physicsClientId=client),
                             -1, [0.45, 0.0, 0.05], physicsClientId=client)
    arm = JacoArm(client, urdf_path=kinova_urdf)
    try:
        arm.reset(arm.inverse_kinematics([0.45, 0.0, 0.06], TOP_DOWN))
        step = step_function(client)
        for _ in range(60):
            step()
        result = JacoHand(arm).close(step)
        assert [f.stopped_by for f in result.fingers] == ["torque"] * 3
        assert box in JacoHand(arm).contact_bodies()
    finally:
        arm.close()


def test_a_folder_without_the_description_is_a_named_error(tmp_path):
    from graspling.errors import ObjectLoadError

    with pytest.raises(ObjectLoadError, match="j2n6s300"):
        jaco_model.kinova_urdf_from_xacro(tmp_path)
