"""The JACO-style 3-finger underactuated hand: constant-velocity closing with a
per-finger torque stop, and the torque/time series of every finger.

The haptic behaviour is that of the multimodal categorisation paper (Sect. 3.1,
haptic information): the fingers close at a constant velocity, and each stops
once its torque reaches a preset threshold. Each finger's motor angle
``theta_m`` advances at ``closing_velocity`` and drives the proximal joint
through a transmission spring, so that the proximal joint torque

    tau_proximal = k_p (theta_m - theta_p) - d_p * dtheta_p

stays near zero while the finger swings freely and rises with the squeeze once
it touches something, the more slowly the softer the object (the cue the paper's
arctan fit of Eq. 1 describes). The distal joint follows ``distal_coupling *
theta_m`` through a linkage that yields at ``distal_torque`` (the underactuation:
a blocked distal phalanx stops, the proximal one keeps closing, and vice versa).
A finger stops when ``tau_proximal`` stays above ``torque_threshold`` for
``contact_grace`` seconds, or at its joint limit, or at the timeout; then it
holds the object (see :meth:`JacoHand._hold_finger`), and once the object starts
to slide out of the hand (fingers 2 and 3 swing on past their stop) the pressing
fingers are firmed (:meth:`JacoHand.slip_reflex`). Objects are held by
friction between the pads and the object only; no constraint ever ties an object
to the hand.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import pybullet as pb

from graspling.config import StageConfig, require_non_negative, require_positive
from graspling.errors import InvalidConfig

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class HandConfig(StageConfig):
    """Closing behaviour of the hand.

    ``closing_velocity`` is below Kinova's finger velocity limit (1 rad/s in
    ``kinova_common.xacro``); ``max_torque`` is the finger joints' effort limit
    there (2 N m). A 0.4 N m stop torque squeezes with roughly 6-8 N at the pads,
    enough to hold a 0.5 kg object by friction (mu about 1) with three fingers.
    """

    closing_velocity: float = 0.8        # rad/s of the motor angle
    opening_velocity: float = 1.0        # rad/s
    torque_threshold: float = 0.4        # N m at the proximal joint: the stop
    max_torque: float = 2.0              # N m, Kinova's finger effort limit
    proximal_stiffness: float = 2.0      # N m / rad, motor -> proximal joint
    proximal_damping: float = 0.01       # N m s / rad
    distal_torque: float = 0.2           # N m the distal linkage yields at (underactuation)
    distal_coupling: float = 0.6         # distal reference = coupling * motor angle
    proximal_limit: float = 1.51         # rad, Kinova's finger joint range
    distal_limit: float = 2.0            # rad
    timeout: float = 3.0                 # s of closing before giving up
    contact_grace: float = 0.05          # s the torque must stay above the threshold
    # Two torque-controlled sides pinching a free object make a neutral equilibrium
    # (the object drifts towards the weaker side). So finger 1, which faces fingers
    # 2 and 3 alone, holds its stop angle stiffly, a wall; fingers 2 and 3 keep
    # pressing with ``squeeze_torque``: the squeeze stays defined and the object stays.
    # Finger 1 balances the two of them, so they press with at most half its effort.
    squeeze_overshoot: float = 0.3       # rad past the stop angle a pressing finger aims at
    squeeze_torque: float = 0.4          # N m fingers 2 and 3 keep pressing with once stopped
    # The grip reflex (:meth:`JacoHand.slip_reflex`): once a pressing finger has swung
    # ``slip_reflex_angle`` past where the closing left it, the object is sliding out
    # of the hand, and fingers 2 and 3 press with ``slip_torque`` from then on. A
    # firmer squeeze from the start folds the nearly straight fingertips back on a
    # wide box; felt slipping, it holds a heavy bottle. At or below squeeze_torque
    # (0, say) the reflex is off. The angle lies above what a soft object's give
    # under the squeeze swings a finger: a paper cup (softness 0.3) swings one by
    # more than 0.03 rad while it is lifted, and firmed, is squeezed out of the hand.
    slip_torque: float = 0.8             # N m
    slip_reflex_angle: float = 0.06      # rad

    def validate(self) -> None:
        require_positive("HandConfig", closing_velocity=self.closing_velocity,
                         opening_velocity=self.opening_velocity,
                         torque_threshold=self.torque_threshold, max_torque=self.max_torque,
                         proximal_stiffness=self.proximal_stiffness,
                         distal_torque=self.distal_torque, timeout=self.timeout,
                         proximal_limit=self.proximal_limit, distal_limit=self.distal_limit,
                         squeeze_overshoot=self.squeeze_overshoot,
                         squeeze_torque=self.squeeze_torque,
                         slip_reflex_angle=self.slip_reflex_angle)
        require_non_negative("HandConfig", slip_torque=self.slip_torque)
        if self.slip_torque > 0.5 * self.max_torque:
            raise InvalidConfig(f"HandConfig.slip_torque ({self.slip_torque}) must be at most half "
                                f"max_torque ({self.max_torque}): finger 1 holds against fingers "
                                "2 and 3 together")
        if self.squeeze_torque > 0.5 * self.max_torque:
            raise InvalidConfig(f"HandConfig.squeeze_torque ({self.squeeze_torque}) must be at most "
                                f"half max_torque ({self.max_torque}): finger 1 holds against "
                                "fingers 2 and 3 together")
        if self.torque_threshold >= self.max_torque:
            raise InvalidConfig(f"HandConfig.torque_threshold ({self.torque_threshold}) must be "
                                f"below max_torque ({self.max_torque})")
        if not 0 <= self.distal_coupling <= 2:
            raise InvalidConfig(f"HandConfig.distal_coupling must lie in [0, 2], got {self.distal_coupling}")


@dataclass
class FingerResult:
    """How one finger closed: why it stopped, where, and its whole series.

    ``stopped_by`` is ``"torque"`` (it met something and squeezed to the threshold),
    ``"limit"`` (it closed fully on nothing) or ``"timeout"``. The series arrays are
    sampled at every physics step of the closing: ``times`` (s since the closing
    began), ``motor_angle``, ``proximal_angle``, ``distal_angle`` (rad),
    ``proximal_torque``, ``distal_torque`` (N m) and ``contact_force`` (N, the sum
    of normal forces between the finger's links and other bodies).
    """

    finger: int
    stopped_by: str
    stop_time: float
    proximal_angle: float
    distal_angle: float
    torque: float
    in_contact: bool
    times: np.ndarray = field(repr=False)
    motor_angle: np.ndarray = field(repr=False)
    proximal_angles: np.ndarray = field(repr=False)
    distal_angles: np.ndarray = field(repr=False)
    proximal_torque: np.ndarray = field(repr=False)
    distal_torque: np.ndarray = field(repr=False)
    contact_force: np.ndarray = field(repr=False)

    def to_dict(self, series: bool = False) -> dict:
        out = {"finger": self.finger, "stopped_by": self.stopped_by, "stop_time": self.stop_time,
               "proximal_angle": self.proximal_angle, "distal_angle": self.distal_angle,
               "torque": self.torque, "in_contact": self.in_contact}
        if series:
            for name in ("times", "motor_angle", "proximal_angles", "distal_angles",
                         "proximal_torque", "distal_torque", "contact_force"):
                out[name] = getattr(self, name).tolist()
        return out


@dataclass
class ClosingResult:
    """The outcome of one ``close``: one :class:`FingerResult` per finger."""

    fingers: tuple[FingerResult, ...]
    duration: float

    @property
    def n_in_contact(self) -> int:
        return sum(f.in_contact for f in self.fingers)

    def swing(self, proximal: np.ndarray) -> np.ndarray:
        """How far (rad) each finger's proximal joint at ``proximal`` lies past the
        angle this closing left it at."""
        return np.asarray(proximal, float) - np.array([f.proximal_angle for f in self.fingers])

    @property
    def holding(self) -> bool:
        """At least two fingers stopped on something (a finger 1 vs 2/3 pinch)."""
        return sum(f.stopped_by == "torque" and f.in_contact for f in self.fingers) >= 2

    def torque_series(self) -> np.ndarray:
        """``(K, 3)`` proximal torques over the closing, one column per finger."""
        return np.column_stack([f.proximal_torque for f in self.fingers])


class JacoHand:
    """The three fingers of a :class:`graspling.sim.arm.JacoArm`.

    Parameters
    ----------
    arm : JacoArm
        The arm whose body carries the finger joints.
    config : HandConfig
    """

    def __init__(self, arm, config: HandConfig | None = None) -> None:
        self.arm = arm
        self.client = arm.client
        self.body = arm.body
        self.config = config if config is not None else HandConfig()
        self.proximal = list(arm.finger_joints)
        self.distal = list(arm.finger_tip_joints)
        link_of_finger = {}
        for i, (p, d) in enumerate(zip(self.proximal, self.distal)):
            link_of_finger[p] = i
            link_of_finger[d] = i
        self._finger_of_link = link_of_finger   # link index == its joint index in pybullet
        self.last_closing: ClosingResult | None = None
        #: the steps of the last :meth:`open` set instead of driven (``clear_steps``)
        self.set_steps = 0
        #: whether :meth:`slip_reflex` has firmed the grip since the last :meth:`close`
        self.firmed = False

    # --- state ---------------------------------------------------------------------
    def joint_angles(self) -> tuple[np.ndarray, np.ndarray]:
        """Proximal and distal angles of the three fingers."""
        states = pb.getJointStates(self.body, self.proximal + self.distal, physicsClientId=self.client)
        angles = np.array([s[0] for s in states])
        return angles[:3], angles[3:]

    def finger_contacts(self, exclude_bodies=()) -> np.ndarray:
        """Sum of normal forces (N) between each finger and other bodies."""
        forces = np.zeros(3)
        for contact in pb.getContactPoints(bodyA=self.body, physicsClientId=self.client):
            link, other = contact[3], contact[2]
            if other == self.body or other in exclude_bodies:
                continue
            finger = self._finger_of_link.get(link)
            if finger is not None:
                forces[finger] += contact[9]
        return forces

    def contact_bodies(self) -> set[int]:
        """Bodies any finger touches now."""
        return {c[2] for c in pb.getContactPoints(bodyA=self.body, physicsClientId=self.client)
                if c[3] in self._finger_of_link and c[2] != self.body}

    def _hold_finger(self, finger: int, proximal: float, distal: float) -> None:
        """Hand a stopped finger to pybullet's persistent motors, so that the grip
        lasts through later arm motions: finger 1 holds its angles stiffly (up to
        ``max_torque``); fingers 2 and 3 keep pressing (:meth:`_press`) with
        ``squeeze_torque``."""
        cfg = self.config
        if finger == 0:
            pb.setJointMotorControlArray(self.body, [self.proximal[0], self.distal[0]],
                                         pb.POSITION_CONTROL, targetPositions=[proximal, distal],
                                         forces=[cfg.max_torque, cfg.max_torque],
                                         positionGains=[0.5, 0.5], physicsClientId=self.client)
        else:
            self._press(finger, proximal, distal, cfg.squeeze_torque, cfg.distal_torque)

    def _press(self, finger: int, proximal: float, distal: float, torque: float,
               distal_torque: float) -> None:
        """Finger ``finger`` aims ``squeeze_overshoot`` past the angles given, its
        joints' force capped at ``torque`` and ``distal_torque``: it keeps pressing."""
        cfg = self.config
        pb.setJointMotorControlArray(
            self.body, [self.proximal[finger], self.distal[finger]], pb.POSITION_CONTROL,
            targetPositions=[min(float(proximal) + cfg.squeeze_overshoot, cfg.proximal_limit),
                             min(float(distal) + cfg.squeeze_overshoot, cfg.distal_limit)],
            forces=[torque, distal_torque], positionGains=[0.5, 0.5], physicsClientId=self.client)

    def slip_reflex(self) -> bool:
        """Firm the grip when the object starts to slide out of it; True when it did.

        Judged, like :meth:`grip_check`, on the joints alone: once a finger that
        stopped on torque and keeps pressing (2 or 3) has swung more than
        ``slip_reflex_angle`` past the angle the closing left it at, the pressing
        fingers aim ``squeeze_overshoot`` past where they are now with
        ``slip_torque``, their distal linkage yielding at ``distal_torque`` raised
        in the same proportion (finger 1 holds its angle, up to ``max_torque``).
        Once per closing; nothing happens when ``slip_torque`` is not above
        ``squeeze_torque``.
        """
        cfg = self.config
        closing = self.last_closing
        if self.firmed or closing is None or not cfg.slip_torque > cfg.squeeze_torque:
            return False
        pressing = [f.finger - 1 for f in closing.fingers[1:] if f.stopped_by == "torque"]
        if not pressing:
            return False
        proximal, distal = self.joint_angles()
        if not (closing.swing(proximal)[pressing] > cfg.slip_reflex_angle).any():
            return False
        # the distal linkage yields at a torque firmed in the same proportion: with
        # only the proximal joint pressing harder, a fingertip folds back and slides off
        distal_torque = cfg.distal_torque * cfg.slip_torque / cfg.squeeze_torque
        for i in pressing:
            self._press(i, proximal[i], distal[i], cfg.slip_torque, distal_torque)
        self.firmed = True
        log.debug("slip felt: fingers %s firmed to %.2f N m", [i + 1 for i in pressing],
                  cfg.slip_torque)
        return True

    def _held_torque(self) -> np.ndarray:
        states = pb.getJointStates(self.body, self.proximal, physicsClientId=self.client)
        return np.array([s[3] for s in states])

    def grip_check(self, closing: "ClosingResult | None" = None, slip_angle: float = 0.22,
                   empty_margin: float = 0.05) -> tuple[bool, str]:
        """Whether the hand still holds something, from its own joints only.

        Judged on the fingers' angles and torques, as a real hand's encoders and
        current sensors would, never on the simulator's contacts: after ``close``, at
        least two fingers must have stopped on torque short of their joint limit
        (``empty_margin`` rad); later, a pressing finger that has swung more than
        ``slip_angle`` rad past the angle it stopped at has lost what it pressed on
        (its motor aims past the stop, so without an object it closes further).
        Returns ``(holding, reason)``.
        """
        closing = closing if closing is not None else self.last_closing
        if closing is None:
            return False, "empty: the hand has not closed"
        cfg = self.config
        stopped = [f for f in closing.fingers
                   if f.stopped_by == "torque" and f.proximal_angle < cfg.proximal_limit - empty_margin]
        if len(stopped) < 2:
            return False, ("empty: fingers stopped by "
                           f"{[f.stopped_by for f in closing.fingers]} at "
                           f"{[round(f.proximal_angle, 2) for f in closing.fingers]} rad")
        proximal, _ = self.joint_angles()
        swing = closing.swing(proximal)
        swung = [f.finger for f in stopped if swing[f.finger - 1] > slip_angle]
        if len(stopped) - len(swung) < 2 or (swung and len(stopped) - len(swung) < 2):
            return False, (f"lost: finger(s) {swung} swung more than {slip_angle} rad past "
                           "their stop, the object left the hand")
        return True, "held"

    # --- motion --------------------------------------------------------------------------
    def _hold_positions(self, proximal, distal, force: float) -> None:
        pb.setJointMotorControlArray(
            self.body, self.proximal + self.distal, pb.POSITION_CONTROL,
            targetPositions=[float(v) for v in (*proximal, *distal)],
            forces=[force] * 6, positionGains=[0.3] * 6, physicsClientId=self.client)

    def hold_open(self) -> None:
        """Command the fingers open (after a teleporting reset); no physics steps."""
        self._hold_positions(np.zeros(3), np.zeros(3), self.config.max_torque)

    def open(self, step: Callable[[], None], max_steps: int | None = None,
             clear_steps: int | None = None) -> float:
        """Open all fingers (position control to 0 at ``opening_velocity``); returns
        the seconds it took. The motors keep the hand open afterwards.

        With ``clear_steps`` the opening is driven through the physics until no finger
        has touched anything for that many steps, and from then on the fingers are
        set on the rest of their path (the contacts found at each sample, no physics
        step), driven again from the last clear sample if they touch something: a
        hand letting go of an object moves nothing once it is clear of it. The steps
        so set, which the physics skipped, are :attr:`set_steps` afterwards (0 when
        every step was driven); the seconds returned count them as if driven."""
        dt = self.arm.time_step
        proximal, distal = self.joint_angles()
        start = np.concatenate([proximal, distal])
        duration = float(np.max(start)) / self.config.opening_velocity
        n = max(1, int(np.ceil(duration / dt))) if max_steps is None else int(max_steps)
        rest = int(0.1 / dt)
        rate = -start / duration if duration > 0 else np.zeros(6)
        setting = False
        clear = 0
        self.set_steps = 0
        previous = start
        for k in range(1, n + 1):
            fraction = min(1.0, k * dt / duration) if duration > 0 else 1.0
            target = start * (1.0 - fraction)
            if setting:
                if self._placed(target, rate):
                    self.set_steps += 1
                    previous = target
                    continue
                self._set_fingers(previous, rate)
                setting, clear = False, 0
            self._hold_positions(target[:3], target[3:], self.config.max_torque)
            step()
            previous = target
            if clear_steps is not None:
                clear = 0 if self.touching() else clear + 1
                setting = clear >= clear_steps
        self._hold_positions(np.zeros(3), np.zeros(3), self.config.max_torque)
        if setting and self._placed(np.zeros(6), np.zeros(6)):
            # set open, at rest at the stops: the wait for them to come to rest is skipped
            self.set_steps += rest
        else:
            if setting:
                self._set_fingers(previous, rate)
                self._hold_positions(np.zeros(3), np.zeros(3), self.config.max_torque)
            for _ in range(rest):          # let them come to rest at the stops
                step()
        return (n + rest) * dt

    def touching(self) -> bool:
        """Whether a finger is in contact with anything, by the contacts last found."""
        return bool(self.contact_bodies())

    def _set_fingers(self, angles: np.ndarray, rates: np.ndarray) -> None:
        pb.resetJointStatesMultiDof(self.body, self.proximal + self.distal,
                                    [[float(v)] for v in angles],
                                    targetVelocities=[[float(v)] for v in rates],
                                    physicsClientId=self.client)

    def _placed(self, angles: np.ndarray, rates: np.ndarray) -> bool:
        """Set the fingers at ``angles`` and find the contacts there: True when no
        finger touches anything (the motors then aim there too)."""
        self._set_fingers(angles, rates)
        pb.performCollisionDetection(physicsClientId=self.client)
        if self.touching():
            return False
        self._hold_positions(angles[:3], angles[3:], self.config.max_torque)
        return True

    def preshape(self, angle: float, step: Callable[[], None]) -> float:
        """Bring the fingers to proximal angle ``angle`` (the distal joints at their
        coupled angle, as while closing freely) at ``opening_velocity`` and hold them
        there: the hand's shape for approaching a fingertip grasp. Returns the
        seconds it took; :meth:`close` then closes from there."""
        cfg = self.config
        if not (math.isfinite(angle) and 0.0 <= angle < cfg.proximal_limit):
            raise InvalidConfig(f"preshape angle must lie in [0, {cfg.proximal_limit}) rad, "
                                f"got {angle!r}")
        dt = self.arm.time_step
        proximal, distal = self.joint_angles()
        start = np.concatenate([proximal, distal])
        goal = np.array([angle] * 3 + [min(cfg.distal_coupling * angle, cfg.distal_limit)] * 3)
        duration = float(np.max(np.abs(goal - start))) / cfg.opening_velocity
        n = max(1, int(np.ceil(duration / dt)))
        for k in range(1, n + 1):
            target = start + (goal - start) * min(1.0, k * dt / duration if duration > 0 else 1.0)
            self._hold_positions(target[:3], target[3:], cfg.max_torque)
            step()
        for _ in range(int(0.1 / dt)):          # let them come to rest there
            step()
        return (n + int(0.1 / dt)) * dt

    def close(self, step: Callable[[], None]) -> ClosingResult:
        """Close at constant velocity; each finger stops when its proximal joint torque
        stays above ``torque_threshold`` for ``contact_grace`` seconds.

        Returns
        -------
        ClosingResult
            Per finger: why and when it stopped, and its torque/angle/contact series.
        """
        cfg = self.config
        dt = self.arm.time_step
        joints = self.proximal + self.distal
        self.firmed = False
        # free the proximal joints from pybullet's built-in motors: their torque is ours
        pb.setJointMotorControlArray(self.body, self.proximal, pb.VELOCITY_CONTROL,
                                     targetVelocities=[0.0] * 3, forces=[0.0] * 3,
                                     physicsClientId=self.client)
        proximal, distal = self.joint_angles()
        motor = proximal.copy()
        active = np.ones(3, bool)
        above = np.zeros(3)
        stopped_by = ["timeout"] * 3
        stop_time = np.full(3, np.nan)
        series = {k: [] for k in ("t", "m", "p", "d", "tp", "td", "f")}
        n_steps = int(np.ceil(cfg.timeout / dt))
        for k in range(1, n_steps + 1):
            states = pb.getJointStates(self.body, joints, physicsClientId=self.client)
            q = np.array([s[0] for s in states])
            qd = np.array([s[1] for s in states])
            tau_d = np.array([s[3] for s in states[3:]])    # the distal motors' last torque
            motor = np.where(active, np.minimum(motor + cfg.closing_velocity * dt,
                                                cfg.proximal_limit + 0.3), motor)
            tau_p = cfg.proximal_stiffness * (motor - q[:3]) - cfg.proximal_damping * qd[:3]
            tau_p = np.clip(tau_p, -cfg.max_torque, cfg.max_torque)
            live = np.flatnonzero(active)
            pb.setJointMotorControlArray(
                self.body, [self.proximal[i] for i in live],
                pb.TORQUE_CONTROL, forces=[float(v) for v in tau_p[live]],
                physicsClientId=self.client)
            pb.setJointMotorControlArray(
                self.body, [self.distal[i] for i in live], pb.POSITION_CONTROL,
                targetPositions=[float(min(cfg.distal_coupling * motor[i], cfg.distal_limit)) for i in live],
                forces=[cfg.distal_torque] * len(live), positionGains=[0.3] * len(live),
                physicsClientId=self.client)
            step()
            # a stopped finger is held by its persistent motors (see _hold_finger):
            # record the torque they apply now
            tau_p = np.where(active, tau_p, self._held_torque())
            forces = self.finger_contacts()
            t = k * dt
            for name, value in zip(series, (t, motor.copy(), q[:3], q[3:], tau_p, tau_d, forces)):
                series[name].append(value)
            for i in np.flatnonzero(active):
                above[i] = above[i] + dt if tau_p[i] >= cfg.torque_threshold else 0.0
                if above[i] >= cfg.contact_grace:
                    stopped_by[i], stop_time[i], active[i] = "torque", t, False
                    self._hold_finger(i, q[i], q[3 + i])
                elif q[i] >= cfg.proximal_limit - 0.02:
                    stopped_by[i], stop_time[i], active[i] = "limit", t, False
                    self._hold_finger(i, q[i], q[3 + i])
            if not active.any():
                break
        stop_time = np.where(np.isnan(stop_time), n_steps * dt, stop_time)
        q = np.array([s[0] for s in pb.getJointStates(self.body, joints, physicsClientId=self.client)])
        for i in np.flatnonzero(active):      # timed out: hold where it is
            self._hold_finger(i, q[i], q[3 + i])
        arrays = {name: np.asarray(values) for name, values in series.items()}
        final_forces = arrays["f"][-1]
        fingers = tuple(
            FingerResult(finger=i + 1, stopped_by=stopped_by[i], stop_time=float(stop_time[i]),
                         proximal_angle=float(arrays["p"][-1, i]), distal_angle=float(arrays["d"][-1, i]),
                         torque=float(arrays["tp"][-1, i]), in_contact=bool(final_forces[i] > 0.0),
                         times=arrays["t"], motor_angle=arrays["m"][:, i],
                         proximal_angles=arrays["p"][:, i], distal_angles=arrays["d"][:, i],
                         proximal_torque=arrays["tp"][:, i], distal_torque=arrays["td"][:, i],
                         contact_force=arrays["f"][:, i])
            for i in range(3))
        result = ClosingResult(fingers, float(arrays["t"][-1]))
        self.last_closing = result
        log.debug("hand closed in %.2f s: %s", result.duration, [f.stopped_by for f in fingers])
        return result
