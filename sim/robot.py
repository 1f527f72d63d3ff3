"""The robot's narrow interface: what a trial or scenario may ask of the arm.

:class:`SimulatedRobot` puts the JACO-style arm and hand into a world and offers
``reset``, ``observe``, ``move_to_pose``, ``open_hand``, ``close_hand`` and
``execute_grasp`` - nothing else - in the dm_control spirit of keeping physics
apart from the task, so that a real robot could stand behind the same methods.

``execute_grasp`` performs the grasp scenario of Sect. 7 of the Naive Bayes
paper: go to the pre-grasp pose behind the grasp along the approach, approach
the grasp point slowly, close the hand, lift, carry to the place pose and
release. Every motion is a ruckig trajectory; the object is held by friction
only, and from the lift to the release the hand firms its grip when it feels the
object slide (:meth:`graspling.sim.hand.JacoHand.slip_reflex`).

Examples
--------
>>> import numpy as np
>>> from graspling.grasping.types import Grasp, GraspStrategy
>>> from graspling.sim.arm import TOP_DOWN
>>> from graspling.sim.objects import builtin_library
>>> from graspling.sim.world import TabletopWorld
>>> world = TabletopWorld()
>>> can = world.add_object(builtin_library()["can_1"], xy=(0.45, 0.0))
>>> robot = SimulatedRobot(world)
>>> frame = robot.reset()                      # parked out of view; frame.rgb is the table
>>> top = can.position + [0.0, 0.0, 0.10]      # 2.6 cm below the top of the 12.6 cm can
>>> grasp = Grasp(GraspStrategy.TOP, top, np.array(TOP_DOWN), 0.066, top + [0, 0, 0.15],
...               np.array(TOP_DOWN))
>>> result = robot.execute_grasp(grasp, place_position=top + [0.0, -0.2, 0.0])
>>> result.success, result.stage.value
(True, 'done')
>>> robot.arm.close(); world.close()
"""

from __future__ import annotations

import enum
import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pybullet as pb

from graspling.config import StageConfig, require_non_negative, require_positive
from graspling.errors import IKFailure, InvalidConfig, InvalidInput, MotionError, SimulationError
from . import jaco_model
from .arm import ArmConfig, JacoArm, MotionRecord
from .hand import ClosingResult, HandConfig, JacoHand

log = logging.getLogger(__name__)


class GraspStage(str, enum.Enum):
    """The stages of a grasp execution, in order."""

    PLANNING = "planning"
    PRE_GRASP = "pre_grasp"
    APPROACH = "approach"
    CLOSE = "close"
    LIFT = "lift"
    CARRY = "carry"
    RELEASE = "release"
    DONE = "done"


class FailureReason(str, enum.Enum):
    """Why a grasp failed (the stage it failed in is in the result)."""

    UNREACHABLE = "unreachable"                        # IK found no joints for a pose
    COLLISION_ON_APPROACH = "collision_on_approach"    # hit something or pushed the object
    EMPTY_HAND = "empty_hand"                          # fingers closed on nothing
    SLIPPED = "slipped"                                # lost during lift, carry or set-down


@dataclass(frozen=True)
class RobotConfig(StageConfig):
    """How carefully the robot moves in a grasp (speeds are fractions of the arm's limits)."""

    transit_speed: float = 1.0
    #: the carry with the object in hand, at the arm's joint speed limits as the empty
    #: transits: an object that slips in the hand does so through the hold's creep
    #: over time, not through the carry's accelerations, so a slower carry only gives
    #: it longer (at 0.7 the development trials held as often, in more physics steps)
    carry_speed: float = 1.0
    #: straight-line speeds of the gripper (m/s): a slow approach; the lift, the
    #: put-down and the retreat (at 0.08 the development trials held as often, in
    #: 5-8% more simulated time)
    approach_speed: float = 0.05
    lift_speed: float = 0.12
    #: the target counts as pushed (a collision) when it moves this far during the approach
    push_tolerance: float = 0.02
    #: after the lift, the object must have risen by this fraction of the lift height
    min_lift_fraction: float = 0.6
    #: the object counts as lost when it drifted this far from where it sat in the
    #: hand after the close (m); None: it is held while the hand touches it and it
    #: rose with the lift, however it turned in the hand (an object taken by its rim
    #: swings), and the set-down decides (the protocol of Sect. 8.3: carried to the
    #: place without falling)
    hold_tolerance: float | None = None
    #: the approach counts as blocked when the hand stops this far from the grasp point
    blocked_tolerance: float = 0.01
    retreat_height: float = 0.10
    #: put the object down with a guarded move: the descent to the place pose stops
    #: where the table (or whatever is under the object) takes its weight, so an
    #: object that slid down in the hand is not pressed into the table and squeezed
    #: out of the fingers before they open; off, the hand goes all the way down
    set_down_on_contact: bool = True
    #: the share of the object's weight the table must carry to end the descent
    set_down_load: float = 0.5
    #: empty-handed transits (to the ready and pre-grasp poses, over a scene at rest)
    #: set the arm along their trajectory with contact checks at every sample instead
    #: of driving it through the physics: the same end state and contact checks,
    #: a fifth of the time (:meth:`graspling.sim.arm.JacoArm.move_kinematic`)
    kinematic_transit: bool = True
    #: the approach is set along its trajectory (contacts found at every sample) up to
    #: the hand's first contact and driven from there, when the target is at rest; the
    #: retreat, the withdrawal after a failed grasp and the park are set along their
    #: trajectories once the hand has touched nothing for ``ArmConfig.clear_steps``
    #: (:meth:`graspling.sim.arm.JacoArm.follow`), as are the fingers opening after a
    #: release or a failure (:meth:`graspling.sim.hand.JacoHand.open`), and the
    #: physics time they skip is given afterwards to objects still moving. Where the
    #: hand touches nothing, nothing it does moves anything: the same contacts at a
    #: fraction of the steps
    kinematic_free_motion: bool = True
    release_settle_time: float = 0.3
    #: grasps narrower than this (m) hold the object without the grip reflex
    #: (:meth:`graspling.sim.hand.JacoHand.slip_reflex`): they pinch a wall (a cup's
    #: rim) or a thin object (a marker) between the fingertips, where the object hangs
    #: from the pinch and the fingers swing far past their stop as it settles without
    #: slipping, and a firmer squeeze twists it or pushes it out of the hand
    reflex_min_width: float = 0.03
    #: where the arm waits, out of the camera's view; reset() and every grasp end there
    park_pose: tuple[float, ...] = jaco_model.PARK_POSE
    return_to_park: bool = True
    #: a grasp starting further than this (rad, any joint) from the ready pose goes through it
    via_ready_threshold: float = 1.0
    #: side grasps reach their pre-grasp from this far above it (m)
    transit_clearance: float = 0.12
    arm: ArmConfig = field(default_factory=ArmConfig)
    hand: HandConfig = field(default_factory=HandConfig)

    def validate(self) -> None:
        require_positive("RobotConfig", transit_speed=self.transit_speed,
                         approach_speed=self.approach_speed, lift_speed=self.lift_speed,
                         carry_speed=self.carry_speed, push_tolerance=self.push_tolerance,
                         min_lift_fraction=self.min_lift_fraction,
                         retreat_height=self.retreat_height, blocked_tolerance=self.blocked_tolerance,
                         release_settle_time=self.release_settle_time,
                         set_down_load=self.set_down_load,
                         via_ready_threshold=self.via_ready_threshold,
                         transit_clearance=self.transit_clearance)
        require_non_negative("RobotConfig", reflex_min_width=self.reflex_min_width)
        if self.hold_tolerance is not None:
            require_positive("RobotConfig", hold_tolerance=self.hold_tolerance)
        if self.approach_speed > 0.3 or self.lift_speed > 0.3:
            raise InvalidConfig("RobotConfig: approach_speed and lift_speed are gripper speeds in m/s; "
                                f"above 0.3 m/s is no careful approach (got {self.approach_speed}, "
                                f"{self.lift_speed})")
        if len(self.park_pose) != 6:
            raise InvalidConfig(f"RobotConfig.park_pose needs 6 joint positions, got {self.park_pose}")
        for name in ("kinematic_transit", "kinematic_free_motion", "set_down_on_contact",
                     "return_to_park"):
            if not isinstance(getattr(self, name), bool):
                raise InvalidConfig(f"RobotConfig.{name} must be true or false, "
                                    f"got {getattr(self, name)!r}")
        for name in ("transit_speed", "carry_speed", "min_lift_fraction"):
            if getattr(self, name) > 1:
                raise InvalidConfig(f"RobotConfig.{name} must be <= 1, got {getattr(self, name)}")


@dataclass
class ExecutionResult:
    """The outcome of :meth:`SimulatedRobot.execute_grasp`.

    ``stage`` is the last stage reached (where it failed, or ``done``); ``failure``
    one of :class:`FailureReason` or ``None``. ``object_displacement`` is the target's
    final position minus its initial one (m, world); ``approach_displacement`` how far
    it was pushed before the lift; ``lift_height`` how far it rose with the hand.
    ``timings`` holds the simulated seconds of each stage and ``wall_time`` the
    real seconds of the whole execution.
    """

    success: bool
    stage: GraspStage
    failure: FailureReason | None
    object_id: int | None
    object_displacement: np.ndarray
    approach_displacement: float
    lift_height: float
    timings: dict[str, float]
    wall_time: float
    closing: ClosingResult | None = None
    message: str = ""
    #: what the robot itself felt at the end (:meth:`JacoHand.grip_check`): "held",
    #: "empty: ..." / "lost: ..." or None when the hand never closed
    sensed_grip: str | None = None
    #: whether the grip reflex firmed the grip (:meth:`JacoHand.slip_reflex`)
    grip_firmed: bool = False

    def to_dict(self) -> dict[str, Any]:
        return {"success": self.success, "stage": self.stage.value,
                "failure": self.failure.value if self.failure else None,
                "object_id": self.object_id,
                "object_displacement": np.asarray(self.object_displacement).tolist(),
                "approach_displacement": self.approach_displacement,
                "lift_height": self.lift_height, "timings": dict(self.timings),
                "wall_time": self.wall_time, "message": self.message,
                "sensed_grip": self.sensed_grip,
                "grip_firmed": self.grip_firmed,
                "fingers": [f.to_dict() for f in self.closing.fingers] if self.closing else None}


#: the guarded set-down's word for an object that left the hand before the table took it
DROPPED = "the object left the hand"


class _Abort(Exception):
    def __init__(self, stage: GraspStage, reason: FailureReason, message: str) -> None:
        super().__init__(message)
        self.stage, self.reason, self.message = stage, reason, message


class SimulatedRobot:
    """The JACO-style arm and hand in a world, behind a narrow interface.

    Parameters
    ----------
    world
        Anything with ``client`` (a pybullet client id), ``step(n)`` and
        ``capture()``: a :class:`graspling.sim.world.TabletopWorld`.
    arm : JacoArm, optional
        An arm already loaded into ``world.client`` (default: a new one at the origin).
    config : RobotConfig, optional
    """

    def __init__(self, world, arm: JacoArm | None = None, config: RobotConfig | None = None) -> None:
        self.world = world
        self.config = config if config is not None else RobotConfig()
        self.arm = arm if arm is not None else JacoArm(world.client, config=self.config.arm)
        if self.arm.client != world.client:
            raise SimulationError("the arm lives in another pybullet client than the world")
        self.hand = JacoHand(self.arm, self.config.hand)
        self.client = world.client
        self._last_planned = None       # (key, IK plan, straight-line paths)

    # --- the interface -----------------------------------------------------------------
    def _step(self) -> None:
        self.world.step(1)

    @property
    def body(self) -> int:
        """The robot's body id (its pixels are removed from what the camera sees)."""
        return self.arm.body

    def reset(self, observe: bool = True, step: bool = True):
        """Arm parked out of the camera's view, hand open (teleported); returns
        :meth:`observe` (None with ``observe=False``)."""
        self.arm.reset(self.config.park_pose)
        self.hand.hold_open()
        if step:
            self.world.step(1)
        return self.observe() if observe else None

    def go_ready(self) -> MotionRecord:
        """Move (by ruckig) to the ready pose, the hand above the table; set along the
        trajectory without physics when ``kinematic_transit`` (the hand must be empty)."""
        monitor = self._approach_monitor(None, None)
        if self.config.kinematic_transit:
            return self.arm.move_kinematic(self.arm.config.rest_pose, monitor=monitor)
        return self.arm.move_to_joints(self.arm.config.rest_pose, self._step, monitor=monitor)

    def close(self) -> None:
        """Remove the arm from the world (the world itself stays)."""
        self.arm.close()

    def check_reachable(self, grasp, place_position=None, lift_height: float = 0.15) -> str | None:
        """Whether the whole grasp sequence is within the arm's reach, without moving:
        IK of every pose (pre-grasp, grasp, lift, carry, place, retreat) and the
        straight-line paths between them. Returns None, or why not."""
        try:
            poses, _, place = self._sequence(grasp, place_position, lift_height)
            self._planned(grasp, poses, place, lift_height)
        except _Abort as abort:
            return abort.message
        return None

    def _sequence(self, grasp, place_position, lift_height: float):
        """The scenario's poses (name, position, orientation), the approach direction
        and the place position."""
        if not np.isfinite(lift_height) or lift_height <= 0:
            raise InvalidInput(f"execute_grasp: lift_height must be positive, got {lift_height}")
        grasp_position = np.asarray(grasp.position, float)
        orientation = np.asarray(grasp.orientation, float)
        pre_position = np.asarray(grasp.pre_grasp_position, float)
        pre_orientation = np.asarray(grasp.pre_grasp_orientation, float)
        for label, value in (("position", grasp_position), ("orientation", orientation),
                             ("pre-grasp position", pre_position),
                             ("pre-grasp orientation", pre_orientation)):
            if not np.all(np.isfinite(value)):
                raise InvalidInput(f"execute_grasp: the grasp's {label} is not finite: {value}")
        place = grasp_position if place_position is None else np.asarray(place_position, float)
        if place.shape != (3,) or not np.all(np.isfinite(place)):
            raise InvalidInput(f"execute_grasp: place_position must be 3 finite numbers, got {place_position}")
        up = np.array([0.0, 0.0, lift_height])
        approach_dir = pre_position - grasp_position
        side = np.linalg.norm(approach_dir) > 0 and approach_dir[2] < 0.7 * np.linalg.norm(approach_dir)
        waypoints = []
        if side:
            # a side grasp's pre-grasp is beside the object: come down to it from above,
            # or the joint-space transit could sweep the hand through the object
            waypoints = [("above_pre_grasp", pre_position + [0.0, 0.0, height], pre_orientation)
                         for height in (self.config.transit_clearance, self.config.transit_clearance / 2)]
        poses = waypoints + [
            ("pre_grasp", pre_position, pre_orientation),
            ("grasp", grasp_position, orientation),
            ("lift", grasp_position + up, orientation),
            ("carry", place + up, orientation),
            ("place", place, orientation),
            ("retreat", place + up * (self.config.retreat_height / lift_height), orientation),
        ]
        return poses, approach_dir, place

    def observe(self, window: tuple[int, int, int, int] | None = None):
        """The world camera's current frame (``world.capture()``), or only the image
        ``window`` ``(u0, v0, w, h)`` of it."""
        return self.world.capture() if window is None else self.world.capture(window=window)

    def move_to_pose(self, position, quaternion, speed: float = 1.0) -> MotionRecord:
        """Move the gripper frame to a world pose (quaternion x, y, z, w) by one ruckig
        motion; raises :class:`graspling.errors.IKFailure` when it is out of reach."""
        return self.arm.move_to_pose(position, quaternion, self._step, speed=speed)

    def park(self) -> MotionRecord:
        """Move (by ruckig) to the park pose, out of the camera's view.

        With ``kinematic_free_motion`` the motion is driven until the arm has touched
        nothing for ``ArmConfig.clear_steps`` and set along its trajectory from there
        (``kinematic="when_clear"``); the physics time so skipped is then given to
        the objects still moving (one knocked over by a failed grasp), so that the
        scene is seen where it comes to rest, as after a driven park."""
        return self._move_clear(self.config.park_pose, self._object_bodies())

    def _move_clear(self, q, bodies, speed: float = 1.0, skipped: int = 0) -> MotionRecord:
        """A joint-space motion of a hand that lets go (the withdrawal after a failed
        grasp, the park): with ``kinematic_free_motion`` set along its trajectory once
        the arm has touched nothing for ``ArmConfig.clear_steps``, and the physics time
        so skipped (with ``skipped`` steps skipped before it, by the hand's opening)
        given afterwards to ``bodies`` while they still move."""
        kinematic = "when_clear" if self.config.kinematic_free_motion else "never"
        record = self.arm.move_to_joints(q, self._step, speed=speed, kinematic=kinematic)
        self._until_at_rest(bodies, skipped + record.set_steps)
        return record

    def _grip_reflex(self) -> None:
        """The monitor of the motions with the object in hand: the hand firms its grip
        when it feels the object slide (:meth:`JacoHand.slip_reflex`); never aborts."""
        self.hand.slip_reflex()

    def _clear_steps(self) -> int | None:
        """How long the hand must have touched nothing before the rest of its opening
        is set instead of driven (None: always driven)."""
        return self.arm.config.clear_steps if self.config.kinematic_free_motion else None

    def open_hand(self) -> float:
        """Open the fingers; returns the seconds it took."""
        return self.hand.open(self._step)

    def close_hand(self) -> ClosingResult:
        """Close at constant velocity with the per-finger torque stop."""
        return self.hand.close(self._step)

    # --- the senses of the hand and wrist ------------------------------------------------
    def tactile_array(self, config=None):
        """The taxels of the hand's pads (:class:`graspling.sim.tactile.TactileArray`);
        record a series by adding its ``sample`` as a step hook of the world."""
        from .tactile import TactileArray

        return TactileArray(self.arm, config)

    def impact_recorder(self, container: int, beads=()):
        """The contact impulses of a held container and its contents, with the wrist's
        motor noise (:class:`graspling.sim.shake.ImpactRecorder`)."""
        from .shake import ImpactRecorder

        return ImpactRecorder(self.client, container, beads, self.arm)

    def shake(self, cycles: int = 3, amplitude: float = 0.5) -> None:
        """Tilt the wrist back and forth ``cycles`` times by ``amplitude`` rad and
        back (:func:`graspling.sim.shake.shake`)."""
        from .shake import shake

        shake(self.arm, self._step, cycles=cycles, amplitude=amplitude)

    # --- grasp execution -----------------------------------------------------------------
    def _object_bodies(self) -> list[int]:
        bodies = []
        for index in range(pb.getNumBodies(physicsClientId=self.client)):
            body = pb.getBodyUniqueId(index, physicsClientId=self.client)
            if body == self.arm.body:
                continue
            if pb.getDynamicsInfo(body, -1, physicsClientId=self.client)[0] > 0:
                bodies.append(body)
        return bodies

    def _nearest_object(self, point: np.ndarray) -> int | None:
        best, best_distance = None, 0.10   # a grasp more than 10 cm from any object has none
        for body in self._object_bodies():
            lo, hi = (np.array(v) for v in pb.getAABB(body, -1, physicsClientId=self.client))
            distance = float(np.linalg.norm(np.maximum(0.0, np.maximum(lo - point, point - hi))))
            if distance < best_distance:
                best, best_distance = body, distance
        return best

    def _fingers_on(self, body: int) -> int:
        """How many fingers press on ``body`` now (not on the table or other bodies)."""
        others = [pb.getBodyUniqueId(i, physicsClientId=self.client)
                  for i in range(pb.getNumBodies(physicsClientId=self.client))]
        forces = self.hand.finger_contacts(exclude_bodies=[b for b in others if b != body])
        return int(np.count_nonzero(forces > 0.0))

    def _world_config(self):
        """The world's settings (its settle thresholds), or the defaults for a world
        without a :class:`graspling.sim.world.WorldConfig`."""
        from .world import WorldConfig

        cfg = getattr(self.world, "config", None)
        return cfg if isinstance(cfg, WorldConfig) else WorldConfig()

    def _until_at_rest(self, body: int | Sequence[int] | None, limit: int) -> int:
        """Step until ``body`` (or every one of several) has been still
        (:meth:`_at_rest`) for the world's ``settle_hold_time``, at most ``limit``
        steps; returns the steps taken."""
        bodies = [body] if body is None or isinstance(body, int) else list(body)
        hold = max(1, int(round(self._world_config().settle_hold_time / self.arm.time_step)))
        calm = steps = 0
        while steps < limit:
            if all(self._at_rest(b) for b in bodies):
                calm += 1
                if calm >= hold:
                    break
            else:
                calm = 0
            self._step()
            steps += 1
        return steps

    def _at_rest(self, body: int | None) -> bool:
        """Whether ``body`` is still, by the world's settle thresholds (None: no target,
        nothing to wait for)."""
        if body is None:
            return True
        linear, angular = pb.getBaseVelocity(body, physicsClientId=self.client)
        cfg = self._world_config()
        return (float(np.linalg.norm(linear)) < cfg.settle_linear_velocity
                and float(np.linalg.norm(angular)) < cfg.settle_angular_velocity)

    def _position(self, body: int) -> np.ndarray:
        return np.array(pb.getBasePositionAndOrientation(body, physicsClientId=self.client)[0])

    def _in_hand(self, body: int, offset0: np.ndarray) -> tuple[bool, float]:
        """Whether the fingers touch ``body`` and how far it drifted from ``offset0``
        (its position in the gripper frame right after closing)."""
        touching = body in self.hand.contact_bodies()
        drift = float(np.linalg.norm(self._offset_in_hand(body) - offset0))
        limit = self.config.hold_tolerance
        return touching and (limit is None or drift <= limit), drift

    def _offset_in_hand(self, body: int) -> np.ndarray:
        position, quaternion = self.arm.grasp_pose()
        R = np.array(pb.getMatrixFromQuaternion(quaternion)).reshape(3, 3)
        return R.T @ (self._position(body) - position)

    def _approach_monitor(self, target: int | None, start: np.ndarray | None):
        finger_links = set(self.arm.finger_links)
        arm_body = self.arm.body

        def monitor() -> str | None:
            for contact in pb.getContactPoints(bodyA=arm_body, physicsClientId=self.client):
                other, link = contact[2], contact[3]
                if other == arm_body or link == -1:
                    continue          # the base sits on the table by design
                if other != target:
                    return f"arm link {link} touched body {other}"
                if link not in finger_links:
                    return f"arm link {link} (not a finger) touched the target"
            if target is not None and start is not None:
                pushed = float(np.linalg.norm(self._position(target) - start))
                if pushed > self.config.push_tolerance:
                    return f"the target was pushed {pushed:.3f} m"
            return None
        return monitor

    def _set_down_monitor(self, target: int | None, reflex=None):
        """Stops the descent once the table (whatever is under ``target`` but the hand)
        carries ``set_down_load`` of the object's weight, as a wrist's force sensor
        feels the load leave the hand: a first touch of one corner does not stop it.
        An object that no longer touches the hand for ten steps has fallen out of it
        on the way down (:data:`DROPPED`). ``reflex`` (the grip reflex, or None) is
        called first at every step."""
        if target is None or not self.config.set_down_on_contact:
            return reflex
        arm_body = self.arm.body
        weight = pb.getDynamicsInfo(target, -1, physicsClientId=self.client)[0] * 9.81
        needed = self.config.set_down_load * weight
        loose = [0]

        def monitor() -> str | None:
            if reflex is not None:
                reflex()
            load, held = 0.0, False
            for contact in pb.getContactPoints(bodyA=target, physicsClientId=self.client):
                if contact[2] == arm_body:
                    held = True
                else:
                    load += contact[9] * contact[7][2]      # what holds it up, not a push
            # a contact may flicker for a step; ten steps (40 ms) without one is a drop
            # (the table carrying an object the hand lost is no set-down)
            loose[0] = 0 if held else loose[0] + 1
            if not held:
                return DROPPED if loose[0] >= 10 else None
            return f"set down: the table carries {load:.2f} N" if load >= needed else None
        return monitor

    def _plan(self, poses: list[tuple[str, np.ndarray, np.ndarray]]) -> dict[str, np.ndarray]:
        """IK for every pose of the scenario up front, each seeded by the previous one,
        so that an unreachable pose fails the grasp before the arm moves."""
        # the first pose is seeded by the ready pose (the elbow-up family over the table),
        # the others by their predecessor, so the scenario stays in one IK branch
        joints, seed = {}, np.asarray(self.arm.config.rest_pose, float)
        for name, position, orientation in poses:
            if name in joints:
                continue            # an optional waypoint already found higher up
            try:
                seed = self.arm.inverse_kinematics(position, orientation, seed=seed)
            except IKFailure as exc:
                if name.startswith("above_"):
                    continue        # an optional waypoint: go without it
                raise _Abort(GraspStage.PLANNING, FailureReason.UNREACHABLE, f"{name}: {exc}") from exc
            joints[name] = seed
        return joints

    def _planned(self, grasp, poses, place, lift_height: float):
        """:meth:`_plan` and :meth:`_paths` of a grasp sequence; the last one planned is
        kept, so executing the grasp just checked by :meth:`check_reachable` does not
        solve its IK again (the plan depends on the poses only: it is seeded by the
        ready pose, not by where the arm is)."""
        key = np.concatenate([np.asarray(value, float).reshape(-1) for value in (
            grasp.position, grasp.orientation, grasp.pre_grasp_position,
            grasp.pre_grasp_orientation, place, [lift_height])]).tobytes()
        cached = self._last_planned
        if cached is not None and cached[0] == key:
            return cached[1], cached[2]
        plan = self._plan(poses)
        paths = self._paths(plan, np.asarray(grasp.position, float), place,
                            np.array([0.0, 0.0, lift_height]), np.asarray(grasp.orientation, float),
                            lift_height)
        self._last_planned = (key, plan, paths)
        return plan, paths

    def _paths(self, plan, grasp_position, place, up, orientation, lift_height) -> dict[str, list]:
        """The straight-line parts of the scenario (approach, lift, put down, retreat),
        each a list of trajectories from :meth:`JacoArm.plan_linear`, planned before
        the arm moves."""
        arm, cfg = self.arm, self.config
        try:
            approach = arm.plan_linear(grasp_position, orientation, cfg.approach_speed, start=plan["pre_grasp"])
            lift = arm.plan_linear(grasp_position + up, orientation, cfg.lift_speed, start=approach[-1].target)
            down = arm.plan_linear(place, orientation, cfg.lift_speed, start=plan["carry"])
            retreat = arm.plan_linear(place + up * (cfg.retreat_height / lift_height), orientation,
                                      cfg.lift_speed, start=down[-1].target)
        except (IKFailure, MotionError) as exc:
            raise _Abort(GraspStage.PLANNING, FailureReason.UNREACHABLE, f"straight line: {exc}") from exc
        return {"approach": approach, "lift": lift, "place": down, "retreat": retreat}

    def execute_grasp(self, grasp, place_position=None, lift_height: float = 0.15,
                      object_id: int | None = None) -> ExecutionResult:
        """Pre-grasp, approach, close, lift, carry to ``place_position`` and release.

        Parameters
        ----------
        grasp : grasping.types.Grasp
            Poses in the world frame; ``orientation`` is the gripper frame's quaternion.
        place_position : array_like (3,), optional
            Where the grasp point is put down (default: back where it was grasped).
        lift_height : float
            How far the object is lifted straight up after the close, m.
        object_id : int, optional
            The target body (default: the dynamic body nearest the grasp point).

        Returns
        -------
        ExecutionResult
            Never raises for a failed grasp: the failure is in the result.
        """
        poses, approach_dir, place = self._sequence(grasp, place_position, lift_height)
        wall = time.perf_counter()
        dt = self.arm.time_step
        grasp_position = np.asarray(grasp.position, float)
        orientation = np.asarray(grasp.orientation, float)
        up = np.array([0.0, 0.0, lift_height])
        target = object_id if object_id is not None else self._nearest_object(grasp_position)
        start = self._position(target) if target is not None else None
        reflex = self._grip_reflex if grasp.width >= self.config.reflex_min_width else None
        timings: dict[str, float] = {}
        stage = GraspStage.PLANNING
        closing = None
        lifted = 0.0
        pushed = 0.0
        sensed = None

        def timed(name: str, steps: int) -> None:
            timings[name] = timings.get(name, 0.0) + steps * dt

        def move(name: str, q, speed: float = 1.0, monitor=None, abort_stage=None,
                 transit: bool = False, kinematic: str = "never") -> MotionRecord:
            if isinstance(q, list):       # a straight-line path (JacoArm.plan_linear)
                if not self.config.kinematic_free_motion:
                    kinematic = "never"
                record = self.arm.follow(q, self._step, monitor=monitor, kinematic=kinematic)
            elif transit and self.config.kinematic_transit:
                record = self.arm.move_kinematic(q, speed, monitor=monitor)
            else:
                record = self.arm.move_to_joints(q, self._step, speed=speed, monitor=monitor)
            timed(name, record.steps)
            if record.aborted:
                raise _Abort(abort_stage, FailureReason.COLLISION_ON_APPROACH, record.aborted)
            return record

        def feel() -> str:
            holding, why = self.hand.grip_check(closing)
            return "held" if holding else why

        try:
            plan, paths = self._planned(grasp, poses, place, lift_height)
            stage = GraspStage.PRE_GRASP
            timed("open", int(round(self.hand.open(self._step) / dt)))
            ready = np.asarray(self.arm.config.rest_pose, float)
            if np.max(np.abs(self.arm.target - ready)) > self.config.via_ready_threshold:
                # from far away (the park pose) go through the ready pose above the table:
                # one joint-space motion from behind the base could sweep through objects
                move("pre_grasp", ready, self.config.transit_speed,
                     self._approach_monitor(None, None), GraspStage.PRE_GRASP, transit=True)
            if "above_pre_grasp" in plan:
                move("pre_grasp", plan["above_pre_grasp"], self.config.transit_speed,
                     self._approach_monitor(None, None), GraspStage.PRE_GRASP, transit=True)
            move("pre_grasp", plan["pre_grasp"], self.config.transit_speed,
                 self._approach_monitor(None, None), GraspStage.PRE_GRASP, transit=True)
            preshape = float(getattr(grasp, "preshape", 0.0))
            if preshape > 0.0:
                # a fingertip grasp approaches with the fingers half closed
                timed("open", int(round(self.hand.preshape(preshape, self._step) / dt)))
            stage = GraspStage.APPROACH
            move("approach", paths["approach"], monitor=self._approach_monitor(target, start),
                 abort_stage=GraspStage.APPROACH,
                 kinematic="until_contact" if self._at_rest(target) else "never")
            short = float(np.linalg.norm(self.arm.grasp_pose()[0] - grasp_position))
            if short > self.config.blocked_tolerance:
                raise _Abort(stage, FailureReason.COLLISION_ON_APPROACH,
                             f"the hand was blocked {short:.3f} m short of the grasp point")
            stage = GraspStage.CLOSE
            closing = self.hand.close(self._step)
            timed("close", int(round(closing.duration / dt)))
            sensed = feel()
            if target is not None:
                pushed = float(np.linalg.norm(self._position(target) - start))
            touching = target is not None and target in self.hand.contact_bodies()
            if not closing.holding or not touching:
                raise _Abort(stage, FailureReason.EMPTY_HAND,
                             "the fingers closed without holding the object "
                             f"({[f.stopped_by for f in closing.fingers]})")
            on_target = self._fingers_on(target)
            offset = self._offset_in_hand(target)
            z_before = self._position(target)[2]
            stage = GraspStage.LIFT
            move("lift", paths["lift"], monitor=reflex)
            sensed = feel()
            lifted = float(self._position(target)[2] - z_before)
            held, drift = self._in_hand(target, offset)
            if not held or lifted < self.config.min_lift_fraction * lift_height:
                message = f"object rose {lifted:.3f} m of {lift_height:.3f} m, drifted {drift:.3f} m"
                if on_target < 2:
                    # fewer than two fingers ever pressed on the object (the others
                    # stopped on the table): it was never held, so nothing slipped
                    raise _Abort(stage, FailureReason.EMPTY_HAND,
                                 f"{message}; only {on_target} finger(s) closed on the object")
                raise _Abort(stage, FailureReason.SLIPPED, message)
            stage = GraspStage.CARRY
            move("carry", plan["carry"], self.config.carry_speed, monitor=reflex)
            sensed = feel()
            held, drift = self._in_hand(target, offset)
            if not held:
                raise _Abort(stage, FailureReason.SLIPPED, f"object drifted {drift:.3f} m in the hand")
            stage = GraspStage.RELEASE
            # a guarded move: a stop on touching down is the set-down, not a failure
            record = self.arm.follow(paths["place"], self._step,
                                     monitor=self._set_down_monitor(target, reflex))
            timed("place", record.steps)
            if record.aborted == DROPPED:
                raise _Abort(stage, FailureReason.SLIPPED, "the object fell from the hand on the way down")
            opening = self.hand.open(self._step, clear_steps=self._clear_steps())
            timed("release", int(round(opening / dt)))
            opened = self.hand.set_steps
            retreat = paths["retreat"]
            if record.aborted:
                # up from where the hand stopped, not from the planned place pose
                try:
                    retreat = self.arm.plan_linear(place + up * (self.config.retreat_height / lift_height),
                                                   orientation, self.config.lift_speed)
                except (IKFailure, MotionError):
                    retreat = np.asarray(paths["retreat"][-1].target)   # a joint-space move
            withdrawn = move("retreat", retreat, kinematic="when_clear")
            settle = int(round(self.config.release_settle_time / dt))
            self.world.step(settle)
            # the physics time the retreat skipped where the hand was clear is given
            # back to an object still moving (tipping over, rolling away), so that it
            # is judged where it comes to rest, as after a driven retreat
            timed("release", settle + self._until_at_rest(target, opened + withdrawn.set_steps))
            if self.config.return_to_park:
                timed("park", self.park().steps)
            stage = GraspStage.DONE
            success, failure, message = True, None, "grasped, carried and released"
        except _Abort as abort:
            success, failure, message = False, abort.reason, abort.message
            stage = abort.stage
            log.info("grasp failed at %s: %s (%s)", stage.value, failure.value, message)
            if stage not in (GraspStage.PLANNING, GraspStage.PRE_GRASP):
                # back off: open the hand and withdraw along the approach
                opening = self.hand.open(self._step, clear_steps=self._clear_steps())
                timed("recover", int(round(opening / dt)))
                opened = self.hand.set_steps
                back = approach_dir / np.linalg.norm(approach_dir) if np.linalg.norm(approach_dir) > 0 \
                    else np.array([0.0, 0.0, 1.0])
                position, quaternion = self.arm.grasp_pose()
                try:
                    q = self.arm.inverse_kinematics(position + 0.08 * back, quaternion)
                    # the skipped physics time goes to an object the failure set moving
                    timed("recover", self._move_clear(q, target, speed=0.5, skipped=opened).steps)
                except IKFailure:
                    log.info("could not withdraw after the failure")
                    self._until_at_rest(target, opened)
            if self.config.return_to_park and stage is not GraspStage.PLANNING:
                timed("park", self.park().steps)
        displacement = self._position(target) - start if target is not None else np.zeros(3)
        return ExecutionResult(success=success, stage=stage, failure=failure, object_id=target,
                               object_displacement=displacement, approach_displacement=pushed,
                               lift_height=lifted, timings=timings,
                               wall_time=time.perf_counter() - wall, closing=closing, message=message,
                               sensed_grip=sensed,
                               grip_firmed=closing is not None and self.hand.firmed)
