"""The 3-finger hand: constant-velocity closing, per-finger torque stop, torque series,
and holding by friction alone."""

from __future__ import annotations

import numpy as np
import pybullet as pb
import pytest

from graspling.errors import InvalidConfig
from graspling.sim.arm import TOP_DOWN, JacoArm, step_function
from graspling.sim.hand import HandConfig, JacoHand

BOX_CENTRE = np.array([0.45, 0.0])


def _scene(half_extents=None, stiffness=None, mass=0.2, friction=1.0):
    """A plane (z = 0), the arm, optionally a box under the open hand."""
    client = pb.connect(pb.DIRECT)
    pb.setGravity(0, 0, -9.81, physicsClientId=client)
    pb.createMultiBody(0, pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=client),
                       physicsClientId=client)
    arm = JacoArm(client)
    box = None
    grasp_height = 0.10
    if half_extents is not None:
        shape = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half_extents, physicsClientId=client)
        box = pb.createMultiBody(mass, shape, -1, [*BOX_CENTRE, half_extents[2]], physicsClientId=client)
        pb.changeDynamics(box, -1, lateralFriction=friction, physicsClientId=client)
        if stiffness is not None:
            pb.changeDynamics(box, -1, contactStiffness=stiffness, contactDamping=0.05 * stiffness ** 0.5 * 10,
                              physicsClientId=client)
        grasp_height = half_extents[2] + 0.01
    q = arm.inverse_kinematics([*BOX_CENTRE, grasp_height], TOP_DOWN)
    arm.reset(q)                          # teleport: the hand opens around the box
    step = step_function(client)
    for _ in range(60):
        step()
    return client, arm, JacoHand(arm), box, step


def test_closing_on_nothing_runs_at_constant_velocity_to_the_joint_limit():
    client, arm, hand, _, step = _scene()
    try:
        result = hand.close(step)
        cfg = hand.config
        for finger in result.fingers:
            assert finger.stopped_by == "limit"
            assert not finger.in_contact
            assert finger.proximal_angle == pytest.approx(cfg.proximal_limit, abs=0.03)
            # the motor angle advances at exactly the closing velocity
            slope = np.polyfit(finger.times[:100], finger.motor_angle[:100], 1)[0]
            assert slope == pytest.approx(cfg.closing_velocity, rel=1e-6)
            # the free finger follows it closely and needs little torque
            assert np.max(np.abs(finger.proximal_torque[:100])) < 0.5 * cfg.torque_threshold
        # full closure takes about limit / velocity seconds
        assert result.duration == pytest.approx(cfg.proximal_limit / cfg.closing_velocity, rel=0.15)
        assert not result.holding
    finally:
        arm.close()
        pb.disconnect(client)


def test_a_preshaped_hand_holds_its_angle_and_closes_from_there():
    client, arm, hand, _, step = _scene()
    try:
        hand.preshape(0.7, step)
        proximal, distal = hand.joint_angles()
        cfg = hand.config
        np.testing.assert_allclose(proximal, 0.7, atol=0.02)
        np.testing.assert_allclose(distal, cfg.distal_coupling * 0.7, atol=0.03)
        for _ in range(100):                 # the motors keep the shape
            step()
        np.testing.assert_allclose(hand.joint_angles()[0], 0.7, atol=0.02)
        result = hand.close(step)
        for finger in result.fingers:
            assert finger.stopped_by == "limit"
            assert finger.proximal_angles[0] == pytest.approx(0.7, abs=0.03)
        # the remaining range only: faster than a close from open
        assert result.duration < 0.8 * cfg.proximal_limit / cfg.closing_velocity
        with pytest.raises(InvalidConfig, match="preshape"):
            hand.preshape(cfg.proximal_limit + 0.1, step)
    finally:
        arm.close()
        pb.disconnect(client)


def test_fingers_stop_on_an_object_when_the_torque_passes_the_threshold():
    client, arm, hand, box, step = _scene(half_extents=[0.03, 0.03, 0.05])
    try:
        result = hand.close(step)
        cfg = hand.config
        assert result.holding
        for finger in result.fingers:
            assert finger.stopped_by == "torque"
            assert finger.in_contact
            assert finger.stop_time < cfg.timeout
            k = np.searchsorted(finger.times, finger.stop_time)
            # the stop came when the torque had stayed above the threshold for the grace time
            grace = int(round(cfg.contact_grace / arm.time_step))
            assert np.all(finger.proximal_torque[k - grace + 1:k + 1] >= cfg.torque_threshold)
            # and the torque was small before the finger met the object
            first_contact = int(np.argmax(finger.contact_force > 0))
            assert first_contact > 0
            assert np.max(np.abs(finger.proximal_torque[:first_contact - 5])) < 0.5 * cfg.torque_threshold
            assert finger.proximal_angle < cfg.proximal_limit - 0.2
        assert box in hand.contact_bodies()
        # the series arrays line up: one sample per physics step
        n = len(result.fingers[0].times)
        assert result.torque_series().shape == (n, 3)
        np.testing.assert_allclose(np.diff(result.fingers[0].times), arm.time_step)
    finally:
        arm.close()
        pb.disconnect(client)


def test_wider_objects_stop_the_fingers_earlier_and_more_open():
    stops = {}
    for half_width in (0.02, 0.035):
        client, arm, hand, _, step = _scene(half_extents=[half_width, half_width, 0.05])
        try:
            result = hand.close(step)
            assert all(f.stopped_by == "torque" for f in result.fingers)
            stops[half_width] = (np.mean([f.stop_time for f in result.fingers]),
                                 np.mean([f.proximal_angle for f in result.fingers]))
        finally:
            arm.close()
            pb.disconnect(client)
    assert stops[0.035][0] < stops[0.02][0]
    assert stops[0.035][1] < stops[0.02][1]


def test_the_torque_rises_more_slowly_on_a_soft_object():
    """The haptic cue of the multimodal paper: the time from contact to the stop
    grows with the object's softness."""
    rise = {}
    for label, stiffness in (("hard", None), ("soft", 400.0)):
        client, arm, hand, _, step = _scene(half_extents=[0.03, 0.03, 0.05], stiffness=stiffness)
        try:
            result = hand.close(step)
            times = []
            for finger in result.fingers:
                contact = finger.times[int(np.argmax(finger.contact_force > 0))]
                times.append(finger.stop_time - contact)
            rise[label] = float(np.mean(times))
        finally:
            arm.close()
            pb.disconnect(client)
    assert rise["soft"] > 1.3 * rise["hard"], rise


def test_the_object_is_held_by_friction_only_and_follows_the_hand():
    client, arm, hand, box, step = _scene(half_extents=[0.03, 0.03, 0.05])
    try:
        hand.close(step)
        assert pb.getNumConstraints(physicsClientId=client) == 0
        start = np.array(pb.getBasePositionAndOrientation(box, physicsClientId=client)[0])
        target, orientation = arm.grasp_pose()
        arm.move_to_pose(target + [0.0, 0.0, 0.12], orientation, step, speed=0.5)
        lifted = np.array(pb.getBasePositionAndOrientation(box, physicsClientId=client)[0])
        assert lifted[2] - start[2] > 0.10
        assert pb.getNumConstraints(physicsClientId=client) == 0
        # without friction on the object the same grip cannot hold it
        pb.changeDynamics(box, -1, lateralFriction=0.0, physicsClientId=client)
        for _ in range(240):
            step()
        dropped = np.array(pb.getBasePositionAndOrientation(box, physicsClientId=client)[0])
        assert dropped[2] < lifted[2] - 0.05
        hand.open(step)
        proximal, _ = hand.joint_angles()
        np.testing.assert_allclose(proximal, 0.0, atol=0.05)
    finally:
        arm.close()
        pb.disconnect(client)


def _lifted(mass: float, friction: float, slip_torque: float) -> tuple[float, bool]:
    """How far a box rose when lifted 12 cm by the hand with the grip reflex watching,
    and whether the reflex firmed the grip."""
    client, arm, _, box, step = _scene(half_extents=[0.03, 0.03, 0.05], mass=mass,
                                       friction=friction)
    try:
        hand = JacoHand(arm, HandConfig(slip_torque=slip_torque))
        hand.close(step)
        start = pb.getBasePositionAndOrientation(box, physicsClientId=client)[0][2]
        target, orientation = arm.grasp_pose()

        def reflex() -> None:
            hand.slip_reflex()

        arm.move_to_pose(target + [0.0, 0.0, 0.12], orientation, step, speed=0.5, monitor=reflex)
        end = pb.getBasePositionAndOrientation(box, physicsClientId=client)[0][2]
        return end - start, hand.firmed
    finally:
        arm.close()
        pb.disconnect(client)


def test_the_grip_reflex_holds_a_heavy_slippery_box_the_squeeze_alone_drops():
    # 0.8 kg at a friction of 0.36 between pad and box: the stop's squeeze lets it
    # slide out; firmed once it slides, the grip holds it after a short slip
    dropped, firmed = _lifted(0.8, 0.3, slip_torque=0.0)
    assert dropped < 0.02 and not firmed
    held, firmed = _lifted(0.8, 0.3, slip_torque=0.8)
    assert held > 0.08 and firmed
    # a light box that does not slide leaves the grip as the closing set it
    rose, firmed = _lifted(0.2, 1.0, slip_torque=0.8)
    assert rose > 0.10 and not firmed


def test_bad_hand_config_is_rejected():
    with pytest.raises(InvalidConfig, match="torque_threshold"):
        HandConfig(torque_threshold=3.0)
    with pytest.raises(InvalidConfig):
        HandConfig(closing_velocity=0.0)
    with pytest.raises(InvalidConfig):
        HandConfig(distal_coupling=-1)
    with pytest.raises(InvalidConfig, match="squeeze_torque"):
        HandConfig(squeeze_torque=1.5)          # more than finger 1 can hold against
    with pytest.raises(InvalidConfig, match="slip_torque"):
        HandConfig(slip_torque=1.2)
    with pytest.raises(InvalidConfig, match="slip_reflex_angle"):
        HandConfig(slip_reflex_angle=0.0)


def test_the_fingers_meet_the_object_around_the_grasp_frame():
    """The model's grasp_frame is where the hand holds things: the pads' contacts on
    a box centred at it straddle its origin (the convention of grasping.types.Grasp)."""
    client, arm, hand, box, step = _scene(half_extents=[0.03, 0.03, 0.05])
    try:
        hand.close(step)
        origin, quaternion = arm.grasp_pose()
        R = np.array(pb.getMatrixFromQuaternion(quaternion)).reshape(3, 3)
        touching = pb.getContactPoints(bodyA=arm.body, bodyB=box, physicsClientId=client)
        contacts = np.array([R.T @ (np.array(c[5]) - origin) for c in touching])
        pads = np.array([R.T @ (np.array(c[5]) - origin) for c in touching
                         if c[3] in arm.finger_tip_joints])
        assert len(contacts) >= 3 and len(pads) >= 2
        # closing along y: contacts on both sides of the frame, about the box's half width away
        assert contacts[:, 1].min() < -0.02 and contacts[:, 1].max() > 0.02
        # the distal pads press at the grasp depth (within 2.5 cm along the approach)
        assert np.all(np.abs(pads[:, 2]) < 0.025), pads
    finally:
        arm.close()
        pb.disconnect(client)
