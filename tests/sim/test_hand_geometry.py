"""The planner's hand geometry (grasping.HandGeometry) is the simulated JACO's:
its closing paths match the model's forward kinematics, and its phalanges the
bounds of Kinova's finger meshes."""

from __future__ import annotations

import numpy as np
import pybullet as pb
import pytest

from graspling.grasping import HandGeometry
from graspling.sim import jaco_model
from graspling.sim.arm import JacoArm
from graspling.sim.objects import read_mesh_vertices
from tests.helpers import shared_path


@pytest.fixture
def arm():
    client = pb.connect(pb.DIRECT)
    arm = JacoArm(client)
    arm.reset(jaco_model.READY_POSE)
    yield arm
    pb.disconnect(client)


def _link_frame(arm, link):
    state = pb.getLinkState(arm.body, link, computeForwardKinematics=True, physicsClientId=arm.client)
    return np.array(pb.getMatrixFromQuaternion(state[5])).reshape(3, 3), np.array(state[4])


def test_closing_paths_match_the_models_forward_kinematics(arm):
    hand = HandGeometry()
    grasp_link = next(j for j in range(pb.getNumJoints(arm.body, physicsClientId=arm.client))
                      if b"grasp_frame" in pb.getJointInfo(arm.body, j, physicsClientId=arm.client)[12])
    coupling = hand.distal_coupling
    for theta in (0.0, 0.4, 0.8, 1.2, 1.5):
        for j in arm.finger_joints:
            pb.resetJointState(arm.body, j, theta, physicsClientId=arm.client)
        for j in arm.finger_tip_joints:
            pb.resetJointState(arm.body, j, coupling * theta, physicsClientId=arm.client)
        Rg, pg = _link_frame(arm, grasp_link)
        for finger, (proximal, distal) in enumerate(zip(arm.finger_joints, arm.finger_tip_joints)):
            Rp, pp = _link_frame(arm, proximal)
            Rd, pd = _link_frame(arm, distal)
            knuckle = Rg.T @ (pp - pg)
            tip = Rg.T @ (pd + Rd @ np.array([jaco_model.DISTAL_SIZE[0], 0.0, 0.0]) - pg)
            ours = hand.fingertip(finger, theta)
            np.testing.assert_allclose(knuckle, hand.knuckles[finger], atol=1e-3)
            # the planar model in each finger's plane: within 3 mm
            np.testing.assert_allclose(ours, tip, atol=3e-3, err_msg=f"{finger} {theta}")
            axis = Rg.T @ Rp[:, 2]
            plane = np.asarray(hand.finger_planes[finger])
            assert abs(float(axis @ plane)) / np.linalg.norm(plane) > 0.999


def test_phalanges_match_kinovas_finger_meshes():
    hand = HandGeometry()
    folder = shared_path("robots", "kinova", "meshes")
    proximal = read_mesh_vertices(folder / "finger_proximal.STL", "finger_proximal")
    distal = read_mesh_vertices(folder / "finger_distal.STL", "finger_distal")
    # joint to joint: Kinova's distal joint sits (0.044, -0.003) from the proximal one
    tip_joint = np.hypot(*jaco_model.FINGER_TIP_JOINTS[0].origin_xyz[:2])
    assert hand.proximal_length == pytest.approx(tip_joint, abs=1e-3)
    # each mesh covers its phalanx's joint-to-end length plus the joint's housing
    # behind the joint axis (1.1-1.4 cm on Kinova's meshes)
    for mesh, length in ((proximal, hand.proximal_length), (distal, hand.distal_length)):
        assert 0.008 <= np.ptp(mesh, axis=0).max() - length < 0.015
    assert jaco_model.DISTAL_SIZE[0] == pytest.approx(hand.distal_length, abs=1e-3)


@pytest.mark.parametrize("up", [(0.0, 0.0, -1.0), (1.0, 0.0, 0.0), (0.0, 0.34, -0.94),
                                (0.6, 0.0, -0.8)])
def test_finger_surfaces_reach_as_low_as_the_models_phalanx_boxes(arm, up):
    """The lowest point of each finger (along a world 'up' seen in the gripper frame:
    a top grasp, a horizontal side grasp, a tilted one) as the table checks see it
    (centre line minus :meth:`HandGeometry.finger_drops`) is that of the model's
    phalanx boxes, within the planar model's 3 mm."""
    hand = HandGeometry()
    up = np.asarray(up) / np.linalg.norm(up)
    grasp_link = next(j for j in range(pb.getNumJoints(arm.body, physicsClientId=arm.client))
                      if b"grasp_frame" in pb.getJointInfo(arm.body, j, physicsClientId=arm.client)[12])
    boxes = ((jaco_model.PROXIMAL_SIZE, jaco_model.PROXIMAL_Y_RANGE),
             (jaco_model.DISTAL_SIZE, jaco_model.DISTAL_Y_RANGE))
    corners = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (-0.5, 0.5)])
    for theta in (0.0, 0.5, 1.0, 1.5):
        for j in arm.finger_joints:
            pb.resetJointState(arm.body, j, theta, physicsClientId=arm.client)
        for j in arm.finger_tip_joints:
            pb.resetJointState(arm.body, j, hand.distal_coupling * theta, physicsClientId=arm.client)
        Rg, pg = _link_frame(arm, grasp_link)
        for finger, links in enumerate(zip(arm.finger_joints, arm.finger_tip_joints)):
            lowest_model = np.inf
            for link, (size, (y0, y1)) in zip(links, boxes):
                R, p = _link_frame(arm, link)
                local = corners * [size[0], y1 - y0, size[2]] + [0.0, y0, 0.0]
                local[:, 1] = np.where(corners[:, 1] > 0, y1, y0)
                gripper = (local @ R.T + p - pg) @ Rg
                lowest_model = min(lowest_model, float((gripper @ up).min()))
            centre = hand.finger_points(finger, [theta])[0]
            drops = hand.finger_drops(finger, [theta], up)[0]
            ours = float((centre @ up - drops).min())
            assert ours == pytest.approx(lowest_model, abs=3e-3), (finger, theta)
            # the finger sampled across its width reaches exactly as low
            points, normals, backs, offsets = hand.finger_lines(finger, [theta])
            lines = float((points[0] @ up - hand.section_drops(finger, normals, backs, offsets, up)[0]).min())
            assert lines == pytest.approx(ours, abs=1e-9)
