"""The JACO-style arm in a pybullet world: kinematics, IK and trajectory tracking.

:class:`JacoArm` loads Graspling's own JACO2 model (``sim.jaco_model``) into a
pybullet client, solves inverse kinematics with pybullet's null-space solver
(joint limits, a rest pose, iterated refinement and a forward-kinematics check),
and executes every motion as a ruckig trajectory (``sim.motion``) tracked by
position control at the simulation rate.

IK and FK run on a private kinematics-only copy of the arm's chain from its base
to the gripper frame (no fingers) in its own DIRECT client, so that asking "where
would the hand be" never disturbs the simulated world. Where the hand touches
nothing, a motion may be set along its samples instead of driven through the
physics (:meth:`JacoArm.follow`'s ``kinematic``).

Examples
--------
>>> import pybullet
>>> client = pybullet.connect(pybullet.DIRECT)
>>> arm = JacoArm(client)
>>> q = arm.inverse_kinematics([0.45, 0.0, 0.20], TOP_DOWN)
>>> position, _ = arm.forward_kinematics(q)
>>> bool(abs(position[0] - 0.45) < 1e-3)
True
>>> arm.close(); pybullet.disconnect(client)
"""

from __future__ import annotations

import logging
import math
import weakref
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import pybullet as pb

from graspling.config import StageConfig, require_positive
from graspling.errors import IKFailure, InvalidConfig, InvalidInput, MotionError, SimulationError
from . import jaco_model
from .motion import JointTrajectory, MotionLimits, plan_joint_motion, plan_path_motion

log = logging.getLogger(__name__)

#: Gripper frame pointing straight down, fingers closing along world y (x, y, z, w).
TOP_DOWN = (0.0, 1.0, 0.0, 0.0)

#: Seed banks of inverse kinematics, by (model, mounting, seed, size): built once.
_SEED_BANKS: dict[tuple, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

#: A step callback advances the world by one physics step.
StepFn = Callable[[], None]
#: A monitor is called after every step of a motion; a string return aborts the motion.
MonitorFn = Callable[[], "str | None"]


@dataclass(frozen=True)
class ArmConfig(StageConfig):
    """Motion and IK settings of the arm.

    Velocity limits are Kinova's (``j2n6s300.xacro``: 36 deg/s for joints 1-3,
    48 deg/s for joints 4-6). Kinova's description gives no acceleration or jerk
    limits; ours let a joint reach full speed in about 0.6 s (acceleration 1.0 and
    1.3 rad/s^2) with 0.2 s jerk ramps (jerk 5 and 6.5 rad/s^3): a smooth profile
    for a 5 kg arm with 160:1 harmonic drives, and slow enough that an object held
    by friction stays in the hand.
    """

    velocity_scale: float = 1.0
    acceleration_limits: tuple[float, ...] = (1.0, 1.0, 1.0, 1.3, 1.3, 1.3)
    jerk_limits: tuple[float, ...] = (5.0, 5.0, 5.0, 6.5, 6.5, 6.5)
    position_gain: float = 0.6
    velocity_gain: float = 1.0
    ik_iterations: int = 200            # pybullet solver iterations per call
    ik_refinements: int = 12            # calls, each seeded by the previous answer
    ik_restarts: int = 6                # seeds from the seed bank besides the current and rest pose
    ik_seed_bank: int = 10000           # random configurations whose poses pick the seeds
    #: no link frame may end below the base's mounting plane (the table top) plus this
    min_link_height: float = 0.02
    ik_position_tolerance: float = 1e-3     # m
    ik_orientation_tolerance: float = 1e-2  # rad
    settle_tolerance: float = 2e-3      # rad: a motion ends when every joint is this close
    #: physics steps without a contact after which a ``"when_clear"`` motion is set
    #: along its samples instead of driven (:meth:`JacoArm.follow`)
    clear_steps: int = 24
    max_settle_steps: int = 240         # steps of holding the target after the trajectory
    rest_pose: tuple[float, ...] = jaco_model.READY_POSE
    seed: int = 0

    def validate(self) -> None:
        require_positive("ArmConfig", velocity_scale=self.velocity_scale,
                         position_gain=self.position_gain, velocity_gain=self.velocity_gain,
                         ik_position_tolerance=self.ik_position_tolerance,
                         ik_orientation_tolerance=self.ik_orientation_tolerance,
                         settle_tolerance=self.settle_tolerance)
        if self.velocity_scale > 1:
            raise InvalidConfig(f"ArmConfig.velocity_scale must be <= 1 (the real arm's limits), "
                                f"got {self.velocity_scale}")
        for name in ("acceleration_limits", "jerk_limits", "rest_pose"):
            if len(getattr(self, name)) != 6:
                raise InvalidConfig(f"ArmConfig.{name} needs 6 values, got {getattr(self, name)}")
        for name in ("ik_iterations", "ik_refinements", "max_settle_steps", "clear_steps"):
            if int(getattr(self, name)) < 1:
                raise InvalidConfig(f"ArmConfig.{name} must be >= 1, got {getattr(self, name)}")
        if int(self.ik_restarts) < 0:
            raise InvalidConfig(f"ArmConfig.ik_restarts must be >= 0, got {self.ik_restarts}")


@dataclass
class MotionRecord:
    """What one executed motion did, sampled at every physics step.

    ``commanded``/``measured`` are joint positions ``(K, 6)``, ``velocity`` the
    measured joint velocities ``(K, 6)``; ``aborted`` holds the monitor's reason
    when a monitor stopped the motion early.
    """

    trajectory: JointTrajectory
    times: np.ndarray
    commanded: np.ndarray
    measured: np.ndarray
    velocity: np.ndarray
    steps: int
    final_error: float
    aborted: str | None = None
    segments: tuple = ()
    #: the steps driven through the physics (None: all of them)
    driven: int | None = None

    @property
    def set_steps(self) -> int:
        """The samples the arm was set on instead of driven (0 when all were driven)."""
        return 0 if self.driven is None else self.steps - self.driven

    @property
    def planned_duration(self) -> float:
        """Seconds of the planned trajectory (all segments)."""
        return float(sum(t.duration for t in self.segments)) if self.segments else self.trajectory.duration

    @property
    def duration(self) -> float:
        return float(self.times[-1]) if len(self.times) else 0.0


def _quat_angle(q1, q2) -> float:
    """The rotation angle between two quaternions (x, y, z, w), rad: normalised, and
    from the relative rotation's atan2, not the arccosine of their dot product, which
    near 1 turns pybullet's single-precision quaternions (unit to about 1e-7) into
    errors of about 1e-3 rad between two equal poses."""
    a = np.asarray(q1, float)
    b = np.asarray(q2, float)
    relative = _quat_multiply(a / np.linalg.norm(a), _quat_conjugate(b / np.linalg.norm(b)))
    return float(np.linalg.norm(_rotation_vector(relative)))


def _quat_conjugate(q: np.ndarray) -> np.ndarray:
    return np.array([-q[0], -q[1], -q[2], q[3]])


def _quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The Hamilton product ``a b`` of quaternions (x, y, z, w)."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array([aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw,
                     aw * bw - ax * bx - ay * by - az * bz])


def _rotation_vector(q: np.ndarray) -> np.ndarray:
    """Axis times angle (rad, at most pi) of the rotation a unit quaternion (x, y, z, w) makes."""
    if q[3] < 0:
        q = -q
    sine = float(np.linalg.norm(q[:3]))
    if sine < 1e-12:
        return 2.0 * q[:3]
    return q[:3] / sine * (2.0 * math.atan2(sine, float(q[3])))


def _check_pose(position, orientation) -> tuple[np.ndarray, np.ndarray]:
    p = np.asarray(position, dtype=float).reshape(-1)
    q = np.asarray(orientation, dtype=float).reshape(-1)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise InvalidInput(f"pose position must be 3 finite numbers, got {np.asarray(position).tolist()}")
    if q.shape != (4,) or not np.all(np.isfinite(q)) or np.linalg.norm(q) < 1e-9:
        raise InvalidInput(f"pose orientation must be a quaternion (x, y, z, w), got "
                           f"{np.asarray(orientation).tolist()}")
    return p, q / np.linalg.norm(q)


def _named(table: dict[str, int], name: str, urdf) -> int:
    """The index of the one joint or link of ``table`` (name -> index) called ``name``:
    our names, or Kinova's with the model prefix (``"j2n6s300_joint_1"``)."""
    matches = [i for n, i in table.items() if n == name or n.endswith("_" + name)]
    if len(matches) != 1:
        raise SimulationError(f"{urdf} has {len(matches)} joints/links named {name!r}; a JACO "
                              "model needs exactly one")
    return matches[0]


def chain_urdf(urdf: Path, tip: str = "grasp_frame") -> Path:
    """A URDF of the links from the root to the link ``tip`` only (named ``tip``, or
    ``tip`` with a model prefix), written once beside ``urdf``: what inverse kinematics
    of the gripper frame needs. The fingers hang off that chain and do not move the
    frame, so pybullet's solvers give the same joints on it, at less cost than when
    they solve for the fingers' joints too."""
    import os
    import tempfile
    import xml.etree.ElementTree as ET

    urdf = Path(urdf)
    out = urdf.with_name(f"{urdf.stem}.{tip}_chain.urdf")
    if out.exists() and out.stat().st_mtime >= urdf.stat().st_mtime:
        return out
    try:
        tree = ET.parse(urdf)
    except (OSError, ET.ParseError) as exc:
        raise SimulationError(f"cannot read the arm's URDF {urdf}: {exc}") from exc
    root = tree.getroot()
    parent_of = {joint.find("child").get("link"): (joint, joint.find("parent").get("link"))
                 for joint in root.findall("joint")}
    ends = [name for name in parent_of if name == tip or name.endswith("_" + tip)]
    if len(ends) != 1:
        raise SimulationError(f"{urdf} has {len(ends)} links named {tip!r}; a JACO model needs "
                              "exactly one")
    keep, link = set(), ends[0]
    while link in parent_of:
        keep.add(link)
        link = parent_of[link][1]
    keep.add(link)
    for joint in root.findall("joint"):
        if joint.find("child").get("link") not in keep:
            root.remove(joint)
    for element in root.findall("link"):
        if element.get("name") not in keep:
            root.remove(element)
    with tempfile.NamedTemporaryFile("wb", dir=out.parent, suffix=".tmp", delete=False) as tmp:
        tree.write(tmp)
    os.replace(tmp.name, out)     # atomic: parallel workers never read half a file
    return out


class _Kinematics:
    """A kinematics-only copy of the arm's chain from its base to the gripper frame
    (:func:`chain_urdf`) in a private DIRECT client. ``arm_joints`` and
    ``grasp_link`` are its own indices; its movable joints are the arm's six."""

    def __init__(self, urdf: Path, base_position, base_orientation) -> None:
        self.client = pb.connect(pb.DIRECT)
        self._finalizer = weakref.finalize(self, pb.disconnect, self.client)
        self.body = pb.loadURDF(str(chain_urdf(urdf)), base_position, base_orientation,
                                useFixedBase=True, physicsClientId=self.client)
        names, links, movable = {}, {}, []
        for index in range(pb.getNumJoints(self.body, physicsClientId=self.client)):
            info = pb.getJointInfo(self.body, index, physicsClientId=self.client)
            names[info[1].decode()] = index
            links[info[12].decode()] = index
            if info[2] != pb.JOINT_FIXED:
                movable.append(index)

        self.arm_joints = [_named(names, n, urdf) for n in jaco_model.ARM_JOINT_NAMES]
        self.grasp_link = _named(links, "grasp_frame", urdf)
        if movable != self.arm_joints:
            raise SimulationError(f"{urdf}: the chain to the gripper frame moves joints "
                                  f"{movable}, not the arm's six {self.arm_joints}")

    def close(self) -> None:
        self._finalizer()


class JacoArm:
    """The JACO-style arm loaded into a pybullet client.

    Parameters
    ----------
    client : int
        The pybullet client id of the world (``TabletopWorld.client``).
    base_position, base_orientation : sequence of float
        Where the base's mounting plate sits in the world (default: the origin,
        on the table top, no rotation; the ready pose faces +x).
    config : ArmConfig
        Limits, gains and IK settings.
    urdf_path : path, optional
        Another URDF with the same joint and link names (default: our own model).
    """

    def __init__(self, client: int, base_position=(0.0, 0.0, 0.0),
                 base_orientation=(0.0, 0.0, 0.0, 1.0), config: ArmConfig | None = None,
                 urdf_path: str | Path | None = None,
                 finger_friction: float = jaco_model.FINGER_FRICTION) -> None:
        self.client = int(client)
        self.config = config if config is not None else ArmConfig()
        self.urdf_path = Path(urdf_path) if urdf_path is not None else jaco_model.jaco_urdf_path(
            finger_friction=finger_friction)
        try:
            self.body = pb.loadURDF(str(self.urdf_path), list(base_position), list(base_orientation),
                                    useFixedBase=True, flags=pb.URDF_USE_INERTIA_FROM_FILE,
                                    physicsClientId=self.client)
        except pb.error as exc:
            raise SimulationError(f"cannot load the arm from {self.urdf_path}: {exc}") from exc
        self._kin = _Kinematics(self.urdf_path, list(base_position), list(base_orientation))
        joints = {}
        links = {}
        for index in range(pb.getNumJoints(self.body, physicsClientId=self.client)):
            info = pb.getJointInfo(self.body, index, physicsClientId=self.client)
            joints[info[1].decode()] = index
            links[info[12].decode()] = index
        self.joint_index = joints
        self.link_index = links

        def find(table: dict[str, int], name: str) -> int:
            return _named(table, name, self.urdf_path)

        self.arm_joints = [find(joints, n) for n in jaco_model.ARM_JOINT_NAMES]
        self.finger_joints = [find(joints, n) for n in jaco_model.FINGER_JOINT_NAMES]
        self.finger_tip_joints = [find(joints, n) for n in jaco_model.FINGER_TIP_JOINT_NAMES]
        self.grasp_link = find(links, "grasp_frame")
        self.finger_links = sorted(self.finger_joints + self.finger_tip_joints)
        self.movable_joints = [i for i in range(len(joints))
                               if pb.getJointInfo(self.body, i, physicsClientId=self.client)[2]
                               != pb.JOINT_FIXED]
        # limits from our specs (Kinova's continuous joints carry none in the URDF)
        self.lower = np.array([s.lower for s in jaco_model.ARM_JOINTS])
        self.upper = np.array([s.upper for s in jaco_model.ARM_JOINTS])
        self.effort = np.array([s.effort for s in jaco_model.ARM_JOINTS])
        self.limits = MotionLimits(
            velocity=tuple(s.velocity * self.config.velocity_scale for s in jaco_model.ARM_JOINTS),
            acceleration=tuple(self.config.acceleration_limits),
            jerk=tuple(self.config.jerk_limits))
        self.time_step = float(pb.getPhysicsEngineParameters(
            physicsClientId=self.client)["fixedTimeStep"])
        # one seed bank per model, mounting and seed, shared by the arms of a process
        self._bank_key = (str(self.urdf_path), tuple(map(float, base_position)),
                          tuple(map(float, base_orientation)), int(self.config.seed),
                          int(self.config.ik_seed_bank))
        self._base_height = float(base_position[2])
        self._target = np.asarray(self.config.rest_pose, float)
        # pybullet's default joint damping would slow the fingers; arm joints keep none.
        for j in self.movable_joints:
            pb.changeDynamics(self.body, j, linearDamping=0.0, angularDamping=0.0,
                              jointDamping=0.0, physicsClientId=self.client)
        for link in self.finger_links:
            pb.changeDynamics(self.body, link, lateralFriction=finger_friction,
                              physicsClientId=self.client)
        self.reset()

    # --- state ------------------------------------------------------------------
    def close(self) -> None:
        """Release the private kinematics client (the world's body stays)."""
        self._kin.close()

    def joint_positions(self) -> np.ndarray:
        states = pb.getJointStates(self.body, self.arm_joints, physicsClientId=self.client)
        return np.array([s[0] for s in states])

    def joint_velocities(self) -> np.ndarray:
        states = pb.getJointStates(self.body, self.arm_joints, physicsClientId=self.client)
        return np.array([s[1] for s in states])

    def grasp_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """The gripper frame's current world pose: position and quaternion (x, y, z, w)."""
        state = pb.getLinkState(self.body, self.grasp_link, computeForwardKinematics=True,
                                physicsClientId=self.client)
        return np.array(state[4]), np.array(state[5])

    def reset(self, joint_positions=None) -> None:
        """Teleport the arm to ``joint_positions`` (default: the rest pose) at rest,
        with the fingers open, and hold it there. For set-up only: it skips physics."""
        q = np.asarray(self.config.rest_pose if joint_positions is None else joint_positions, float)
        if q.shape != (6,):
            raise InvalidInput(f"JacoArm.reset needs 6 joint positions, got {q.shape}")
        for j, value in zip(self.arm_joints, q):
            pb.resetJointState(self.body, j, float(value), 0.0, physicsClientId=self.client)
        for j in self.finger_joints + self.finger_tip_joints:
            pb.resetJointState(self.body, j, 0.0, 0.0, physicsClientId=self.client)
        self._target = q.copy()
        self._command(q, np.zeros(6))

    def _command(self, q, qd) -> None:
        pb.setJointMotorControlArray(
            self.body, self.arm_joints, pb.POSITION_CONTROL, targetPositions=list(map(float, q)),
            targetVelocities=list(map(float, qd)), forces=self.effort.tolist(),
            positionGains=[self.config.position_gain] * 6,
            velocityGains=[self.config.velocity_gain] * 6, physicsClientId=self.client)

    # --- kinematics ---------------------------------------------------------------
    def forward_kinematics(self, joint_positions) -> tuple[np.ndarray, np.ndarray]:
        """World pose of the gripper frame for the arm's joint positions (no physics)."""
        q = np.asarray(joint_positions, float).reshape(-1)
        if q.shape != (6,):
            raise InvalidInput(f"forward_kinematics needs 6 joint positions, got {q.shape}")
        kin = self._kin
        for j, value in zip(kin.arm_joints, q):
            pb.resetJointState(kin.body, j, float(value), physicsClientId=kin.client)
        state = pb.getLinkState(kin.body, kin.grasp_link, computeForwardKinematics=True,
                                physicsClientId=kin.client)
        return np.array(state[4]), np.array(state[5])

    def _wrap_near(self, q: np.ndarray, reference: np.ndarray) -> np.ndarray:
        """Shift each joint by whole turns to lie nearest ``reference`` inside the limits
        (joints 1, 4, 5, 6 span +-2 pi, so a solution has two or three equivalents)."""
        out = q.copy()
        for i in range(6):
            candidates = out[i] + 2 * math.pi * np.arange(-2, 3)
            candidates = candidates[(candidates >= self.lower[i] - 1e-9) & (candidates <= self.upper[i] + 1e-9)]
            if len(candidates):
                out[i] = candidates[np.argmin(np.abs(candidates - reference[i]))]
        return np.clip(out, self.lower, self.upper)

    def _solve_from(self, seed: np.ndarray, position, orientation) -> tuple[np.ndarray, float, float]:
        """One IK attempt: a null-space solve (limits, rest pose) from ``seed``, then
        plain damped-least-squares refinements from that answer, each checked by FK.
        Returns the best joints found and their position and orientation errors."""
        kin = self._kin
        rest = [float(value) for value in self.config.rest_pose]
        lower, upper = self.lower.tolist(), self.upper.tolist()
        ranges = [u - l for l, u in zip(lower, upper)]
        q = seed.copy()
        best = (q, math.inf, math.inf)
        for attempt in range(int(self.config.ik_refinements)):
            for j, value in zip(kin.arm_joints, q):
                pb.resetJointState(kin.body, j, float(value), physicsClientId=kin.client)
            if attempt == 0:
                # the null-space solve pulls towards the rest pose inside the limits ...
                solution = pb.calculateInverseKinematics(
                    kin.body, kin.grasp_link, list(position), list(orientation),
                    lowerLimits=lower, upperLimits=upper, jointRanges=ranges, restPoses=rest,
                    maxNumIterations=int(self.config.ik_iterations), residualThreshold=1e-6,
                    physicsClientId=kin.client)
            else:
                # ... but converges loosely; plain DLS from its answer polishes it
                solution = pb.calculateInverseKinematics(
                    kin.body, kin.grasp_link, list(position), list(orientation),
                    maxNumIterations=int(self.config.ik_iterations), residualThreshold=1e-7,
                    physicsClientId=kin.client)
            q = self._wrap_near(np.asarray(solution[:6], dtype=np.float64), seed)
            reached, quat = self.forward_kinematics(q)
            position_error = float(np.linalg.norm(reached - position))
            angle_error = _quat_angle(quat, orientation)
            if position_error + 0.1 * angle_error < best[1] + 0.1 * best[2]:
                best = (q, position_error, angle_error)
            if (position_error <= 0.1 * self.config.ik_position_tolerance
                    and angle_error <= 0.1 * self.config.ik_orientation_tolerance):
                break
        return best

    def _newton(self, seed: np.ndarray, position: np.ndarray, orientation: np.ndarray,
                iterations: int = 8) -> np.ndarray | None:
        """Joints for a pose close to the one ``seed`` reaches (the next waypoint of a
        straight line): Newton steps on the gripper frame's pose error through the
        chain's geometric Jacobian, to 1e-7 m and 1e-6 rad (a 6-joint arm has no null
        space, so near the seed the answer is the one any converged solver finds).
        None when it ends farther than a tenth of the IK tolerances, outside the joint
        limits, or with a link below the table; the caller then solves by
        :meth:`inverse_kinematics`."""
        q = np.asarray(seed, float).copy()
        target = orientation / np.linalg.norm(orientation)
        for _ in range(iterations):
            reached, quat = self.forward_kinematics(q)
            # the rotation from where the frame is to the target, as a world rotation vector
            rotation = _rotation_vector(_quat_multiply(target, _quat_conjugate(quat)))
            angle = float(np.linalg.norm(rotation))
            error = np.concatenate([position - reached, rotation])
            if np.linalg.norm(error[:3]) <= 1e-7 and angle <= 1e-6:
                break
            try:
                q = q + np.linalg.solve(self.jacobian(q), error)
            except np.linalg.LinAlgError:
                return None                 # singular: leave it to the general solver
        else:
            reached, quat = self.forward_kinematics(q)
        if (np.linalg.norm(position - reached) > 0.1 * self.config.ik_position_tolerance
                or _quat_angle(quat, target) > 0.1 * self.config.ik_orientation_tolerance
                or np.any(q < self.lower) or np.any(q > self.upper) or not self._clear_of_table(q)):
            return None
        return q

    def _clear_of_table(self, q: np.ndarray) -> bool:
        """No link frame below the mounting plane: an elbow under the table is no answer."""
        self.forward_kinematics(q)
        kin = self._kin
        floor = self._base_height + self.config.min_link_height
        return all(pb.getLinkState(kin.body, link, physicsClientId=kin.client)[4][2] >= floor
                   for link in kin.arm_joints[1:])

    def _bank_seeds(self, position: np.ndarray, orientation: np.ndarray, k: int) -> np.ndarray:
        """The ``k`` configurations of the seed bank whose gripper poses lie nearest the
        query (position error plus 5 cm per radian of rotation). The bank is drawn once,
        from ``config.seed``, so IK answers do not depend on earlier calls; it lets a
        local solver start near the sparse solutions of, e.g., low side grasps."""
        if k <= 0:
            return np.empty((0, 6))
        if self._bank_key not in _SEED_BANKS:
            rng = np.random.default_rng(self.config.seed)
            low, high = np.maximum(self.lower, -math.pi), np.minimum(self.upper, 2 * math.pi)
            joints = rng.uniform(low, high, size=(int(self.config.ik_seed_bank), 6))
            poses = [self.forward_kinematics(q) for q in joints]
            _SEED_BANKS[self._bank_key] = (joints, np.array([p for p, _ in poses]),
                                           np.array([o for _, o in poses]))
        joints, positions, quaternions = _SEED_BANKS[self._bank_key]
        angle = 2.0 * np.arccos(np.clip(np.abs(quaternions @ orientation), 0.0, 1.0))
        score = np.linalg.norm(positions - position, axis=1) + 0.05 * angle
        return joints[np.argsort(score)[:k]]

    def inverse_kinematics(self, position, orientation, seed=None, search: bool = True) -> np.ndarray:
        """Joint positions that put the gripper frame at the world pose.

        Tries the given ``seed`` (default: the arm's current joints), the rest pose and
        ``ik_restarts`` configurations of a seed bank whose poses lie near the query;
        each is refined by repeated calls of pybullet's IK (null-space with the joint
        limits and rest pose, then plain) and checked by forward kinematics, and must
        keep every link above the table. Among the solutions within tolerance, the one
        closest to the seed is returned (the shortest motion). With ``search=False``
        only the seed is refined (for waypoints close to a known solution).

        Raises
        ------
        IKFailure
            No joint configuration within the limits reaches the pose to within
            ``ik_position_tolerance`` and ``ik_orientation_tolerance``.
        """
        position, orientation = _check_pose(position, orientation)
        start = self.joint_positions() if seed is None else np.asarray(seed, float)
        found = []
        closest = (math.inf, math.inf)

        def seeds():
            yield start
            if not search:
                return
            yield np.asarray(self.config.rest_pose, float)
            if not found:      # the seed bank only when the nearby seeds fail
                yield from self._bank_seeds(position, orientation, int(self.config.ik_restarts))

        for candidate_seed in seeds():
            q, position_error, angle_error = self._solve_from(candidate_seed, position, orientation)
            if position_error < closest[0]:
                closest = (position_error, angle_error)
            if (position_error <= self.config.ik_position_tolerance
                    and angle_error <= self.config.ik_orientation_tolerance
                    and self._clear_of_table(q)):
                found.append(self._wrap_near(q, start))
                if len(found) >= 2:
                    break
        if not found:
            raise IKFailure(f"no joint configuration reaches position {np.round(position, 4).tolist()} "
                            f"orientation {np.round(orientation, 4).tolist()} (xyzw): best position "
                            f"error {closest[0]:.4f} m, orientation error {closest[1]:.3f} rad")
        return min(found, key=lambda q: float(np.abs(q - start).sum()))

    # --- motion -------------------------------------------------------------------------
    def plan_to(self, joint_positions, speed: float = 1.0) -> JointTrajectory:
        """A ruckig trajectory from the last commanded target to ``joint_positions``."""
        q = np.asarray(joint_positions, float).reshape(-1)
        if q.shape != (6,) or np.any(q < self.lower - 1e-9) or np.any(q > self.upper + 1e-9):
            raise InvalidInput(f"joint target {np.round(q, 4).tolist()} outside the limits "
                               f"[{self.lower.round(3).tolist()}, {self.upper.round(3).tolist()}]")
        limits = self.limits if speed == 1.0 else self.limits.scaled(speed)
        return plan_joint_motion(self._target, q, limits)

    def follow(self, trajectory: "JointTrajectory | list[JointTrajectory]", step: StepFn,
               monitor: MonitorFn | None = None, kinematic: str = "never") -> MotionRecord:
        """Track a trajectory (or consecutive segments of one path) by position control,
        one target per physics step, then hold the end until every joint is within
        ``settle_tolerance`` (or ``max_settle_steps`` pass). ``monitor`` may abort
        after any physics step.

        ``kinematic`` lets the arm skip the physics where nothing touches it:

        - ``"never"``: every sample is driven through the physics;
        - ``"until_contact"``: the arm is set on each sample (positions and the
          trajectory's velocities, no physics step) while no link but the base is in
          contact with anything (:meth:`touching`, after the contacts of that sample
          are found); from the last sample before the first contact the rest is
          driven. For a hand that approaches an object at rest: up to the first
          contact nothing else moves, so the driven motion starts where it would have
          been, with the velocity it would have had;
        - ``"when_clear"``: driven, but once the arm has touched nothing for
          ``clear_steps`` steps, set on the samples as above, and driven again from
          the last clear sample when it touches something (a hand leaving an object
          it has released).

        The record's ``steps`` and ``times`` count every sample, set or driven
        (simulated time as if driven); ``driven`` counts the physics steps; step hooks
        run on driven steps only.
        """
        if kinematic not in ("never", "until_contact", "when_clear"):
            raise InvalidInput(f"JacoArm.follow: kinematic must be 'never', 'until_contact' or "
                               f"'when_clear', got {kinematic!r}")
        segments = [trajectory] if isinstance(trajectory, JointTrajectory) else list(trajectory)
        if not segments:
            raise InvalidInput("JacoArm.follow needs at least one trajectory")
        commanded, measured, velocity = [], [], []
        aborted = None
        steps = driven = 0
        setting = kinematic == "until_contact"
        clear = 0
        previous = (self._target.copy(), np.zeros(6))

        def one(q, qd) -> str | None:
            nonlocal steps, driven
            self._command(q, qd)
            step()
            steps += 1
            driven += 1
            states = pb.getJointStates(self.body, self.arm_joints, physicsClientId=self.client)
            commanded.append(q)
            measured.append([s[0] for s in states])
            velocity.append([s[1] for s in states])
            return monitor() if monitor is not None else None

        def placed(q, qd) -> bool:
            """Set the arm on a sample; False (and back on the last one) if it touches."""
            nonlocal steps
            self._set_joints(q, qd)
            pb.performCollisionDetection(physicsClientId=self.client)
            if self.touching():
                self._set_joints(*previous)
                return False
            steps += 1
            commanded.append(q)
            measured.append(list(q))
            velocity.append(list(qd))
            return True

        for segment in segments:
            _, q_ref, qd_ref, _ = segment.sample(self.time_step)
            for q, qd in zip(q_ref, qd_ref):
                if setting:
                    if placed(q, qd):
                        previous = (q, qd)
                        continue
                    setting, clear = False, 0
                aborted = one(q, qd)
                if aborted:
                    break
                previous = (q, qd)
                if kinematic == "when_clear":
                    clear = 0 if self.touching() else clear + 1
                    setting = clear >= self.config.clear_steps
            if aborted:
                break
        end = np.asarray(segments[-1].target)
        if aborted:
            # stop where the arm is: the new target is the measured position
            self._target = np.asarray(measured[-1])
            self._command(self._target, np.zeros(6))
        elif setting:
            # set on the last sample: at rest on the target
            self._target = end
            self._set_joints(end)
            self._command(end, np.zeros(6))
        else:
            self._target = end
            for _ in range(int(self.config.max_settle_steps)):
                if np.max(np.abs(np.asarray(measured[-1]) - self._target)) <= self.config.settle_tolerance:
                    break
                aborted = one(self._target, np.zeros(6))
                if aborted:
                    break
        measured_arr = np.asarray(measured)
        final_error = float(np.max(np.abs(measured_arr[-1] - end)))
        log.debug("motion: %d segment(s), %d steps (%d driven), final joint error %.4f rad%s",
                  len(segments), steps, driven, final_error,
                  f", aborted: {aborted}" if aborted else "")
        return MotionRecord(segments[0], np.arange(1, steps + 1) * self.time_step, np.asarray(commanded),
                            measured_arr, np.asarray(velocity), steps, final_error, aborted,
                            tuple(segments), driven)

    def touching(self) -> bool:
        """Whether a link of the arm but its base (which sits on the table) is in
        contact with anything, by the contacts last found."""
        return any(contact[3] != -1 and contact[2] != self.body
                   for contact in pb.getContactPoints(bodyA=self.body, physicsClientId=self.client))

    def jacobian(self, joint_positions) -> np.ndarray:
        """The gripper frame's ``(6, 6)`` geometric Jacobian (linear rows, then angular)
        at ``joint_positions`` (pybullet computes it from the positions given, whatever
        the chain's state); the Newton steps of the straight lines' waypoints use it."""
        q = np.asarray(joint_positions, float)
        kin = self._kin
        zeros = [0.0] * 6
        linear, angular = pb.calculateJacobian(kin.body, kin.grasp_link, [0.0, 0.0, 0.0],
                                               [float(v) for v in q], zeros, zeros,
                                               physicsClientId=kin.client)
        return np.vstack([np.asarray(linear), np.asarray(angular)])

    def plan_linear(self, position, orientation, speed: float, start=None,
                    waypoint_spacing: float = 0.02) -> list[JointTrajectory]:
        """A straight-line path of the gripper frame from joints ``start`` (default:
        where the arm is commanded to be) to ``position`` (keeping ``orientation``),
        at up to ``speed`` m/s: IK waypoints every ``waypoint_spacing`` metres, which
        the joints pass along one spline timed by one ruckig profile from rest to
        rest (:func:`graspling.sim.motion.plan_path_motion`), slower where a joint's
        limits demand it. Returned as a list of one trajectory.

        Raises
        ------
        IKFailure
            A waypoint is out of reach.
        MotionError
            The path would need a jump between IK branches (no continuous straight line).
        """
        position, orientation = _check_pose(position, orientation)
        if not speed > 0:
            raise InvalidInput(f"plan_linear: speed must be positive, got {speed}")
        q_start = self._target if start is None else np.asarray(start, float)
        start, _ = self.forward_kinematics(q_start)
        offset = position - start
        length = float(np.linalg.norm(offset))
        if length < 1e-6:
            q = self.inverse_kinematics(position, orientation, seed=q_start)
            return [plan_joint_motion(q_start, q, self.limits)]
        n = max(1, int(math.ceil(length / waypoint_spacing)))
        joints = [q_start]
        for k in range(1, n + 1):
            waypoint = start + offset * k / n
            q = self._newton(joints[-1], waypoint, orientation)
            if q is None:
                try:
                    q = self.inverse_kinematics(waypoint, orientation, seed=joints[-1], search=False)
                except IKFailure:
                    q = self.inverse_kinematics(waypoint, orientation, seed=joints[-1])
            if np.max(np.abs(q - joints[-1])) > 0.6:
                raise MotionError(f"no continuous straight line to {np.round(position, 4).tolist()}: "
                                  f"the IK branch changes at waypoint {k} of {n}")
            joints.append(q)
        return [plan_path_motion(joints, length * np.arange(n + 1) / n, self.limits, speed)]

    def move_linear(self, position, orientation, step: StepFn, speed: float = 0.05,
                    monitor: MonitorFn | None = None) -> MotionRecord:
        """Move the gripper frame along a straight line (see :meth:`plan_linear`)."""
        return self.follow(self.plan_linear(position, orientation, speed), step, monitor)

    def move_to_joints(self, joint_positions, step: StepFn, speed: float = 1.0,
                       monitor: MonitorFn | None = None, kinematic: str = "never") -> MotionRecord:
        """Plan with ruckig and execute a joint-space motion to ``joint_positions``
        (``kinematic`` as in :meth:`follow`)."""
        return self.follow(self.plan_to(joint_positions, speed), step, monitor, kinematic=kinematic)

    def move_kinematic(self, joint_positions, speed: float = 1.0,
                       monitor: MonitorFn | None = None) -> MotionRecord:
        """The motion of :meth:`move_to_joints` without stepping the physics: the arm
        is set to each sample of the same ruckig trajectory and the contacts are
        found there (``performCollisionDetection``) for ``monitor``, which may abort:
        the arm then stays at the last sample before the one that touched.

        For a hand that carries nothing over a scene at rest (a transit to the
        ready or pre-grasp pose): nothing else moves in that time, so the end state
        is the driven motion's, at a fifth of the cost. The record's steps and times
        are the trajectory's (simulated time as if driven); the world's step hooks
        are not called.
        """
        trajectory = self.plan_to(joint_positions, speed)
        times, q_ref, qd_ref, _ = trajectory.sample(self.time_step)
        start = self._target.copy()
        aborted = None
        k = 0
        for k, q in enumerate(q_ref):
            self._set_joints(q)
            if monitor is not None:
                pb.performCollisionDetection(physicsClientId=self.client)
                aborted = monitor()
                if aborted:
                    break
        steps = k + 1
        # an aborted motion stops at the last sample before the contact, not inside it
        stop = q_ref[k - 1] if k > 0 else start
        self._target = np.asarray(stop if aborted else trajectory.target, float)
        self._set_joints(self._target)
        self._command(self._target, np.zeros(6))
        log.debug("kinematic motion: %d steps%s", steps, f", aborted: {aborted}" if aborted else "")
        return MotionRecord(trajectory, times[:steps], q_ref[:steps], q_ref[:steps],
                            np.zeros_like(qd_ref[:steps]), steps, 0.0, aborted, (trajectory,), 0)

    def _set_joints(self, q, qd=None) -> None:
        velocities = [[0.0]] * len(self.arm_joints) if qd is None else [[float(v)] for v in qd]
        pb.resetJointStatesMultiDof(self.body, self.arm_joints, [[float(v)] for v in q],
                                    targetVelocities=velocities, physicsClientId=self.client)

    def move_to_pose(self, position, orientation, step: StepFn, speed: float = 1.0,
                     monitor: MonitorFn | None = None) -> MotionRecord:
        """IK to the world pose (raises :class:`IKFailure`), then a joint-space motion."""
        q = self.inverse_kinematics(position, orientation, seed=self._target)
        return self.move_to_joints(q, step, speed, monitor)

    def hold(self) -> None:
        """Keep the last target (after an external disturbance of the motors)."""
        self._command(self._target, np.zeros(6))

    @property
    def target(self) -> np.ndarray:
        """The joint positions the arm is holding or moving towards."""
        return self._target.copy()


def step_function(client: int) -> StepFn:
    """A plain ``stepSimulation`` for a client without a world object around it."""
    return lambda: pb.stepSimulation(physicsClientId=client)
