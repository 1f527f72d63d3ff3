"""The hand's geometry as the planner needs it: palm, knuckles, phalanges and the
path the fingertips sweep while the hand closes.

Everything is in the *gripper frame* of :class:`graspling.grasping.types.Grasp`:
origin at the grasp point (where the object is held), z the approach (palm towards
the object), y the closing direction. The defaults are those of the JACO2 three-
finger hand as modelled in :mod:`graspling.sim.jaco_model` (Kinova's ``j2n6s300``
finger placement; phalanx sizes from the bounds of Kinova's finger meshes):
``tests/sim/test_hand_geometry.py`` checks the closing path here against the
model's forward kinematics, so the two cannot drift apart.

A finger is a planar two-link chain. Its knuckle sits at ``knuckle`` (gripper
frame); it swings in the plane through the knuckle spanned by y and z, towards the
hand's axis as its proximal angle ``theta`` grows from 0 (open) to
``proximal_limit``. The proximal phalanx points at angle ``proximal_angle0 +
theta`` from the outward closing direction towards the approach, the distal one
``distal_angle0 + (1 + distal_coupling) * theta``.

>>> hand = HandGeometry()
>>> tip = hand.fingertip(0, 0.0)      # finger 1, open
>>> bool(tip[1] > 0.09), bool(-0.03 < tip[2] < 0.0)
(True, True)
>>> round(hand.max_opening, 3)
0.12
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from graspling.config import StageConfig, require_positive
from graspling.errors import InvalidConfig


@dataclass(frozen=True)
class HandGeometry(StageConfig):
    """Palm and finger geometry of a three-finger hand (JACO2 by default).

    Parameters
    ----------
    knuckles
        Knuckle (proximal joint) position of each finger in the gripper frame, m.
        Finger 1 faces fingers 2 and 3 across y.
    sides
        +1 for a finger on the +y side (it closes towards -y), -1 for the others.
    proximal_length, distal_length
        Lengths of the phalanges projected on the finger's plane, m.
    proximal_angle0, distal_angle0
        Angles (rad) of the open proximal phalanx from the outward closing direction
        towards the approach, and of the distal one relative to the proximal one.
    distal_coupling
        The distal joint turns this many radians per radian of the proximal joint
        while the finger closes freely (the hand's linkage, ``HandConfig.distal_coupling``).
    proximal_limit
        Proximal joint range, rad (Kinova: 0 .. 1.51).
    finger_half_thickness
        Distance from a phalanx's centre line to its pad, m (Kinova's phalanges span
        -13 .. +5 mm around the joint line, the pad on the closing side; a curled
        finger meets the table with its tip's end, which the centre line ends at).
    finger_half_width
        Half the phalanx's width along the gripper's x, m.
    palm_radius
        Radius of the palm and wrist around the approach axis, m.
    palm_offset
        Distance of the palm's face behind the grasp point along the approach, m.
    """

    knuckles: tuple[tuple[float, float, float], ...] = (
        (-0.0028, 0.0313, -0.0653), (-0.0223, -0.0271, -0.0652), (0.0223, -0.0271, -0.0652))
    sides: tuple[int, ...] = (1, -1, -1)
    proximal_length: float = 0.0438
    distal_length: float = 0.0419
    proximal_angle0: float = 0.5825
    distal_angle0: float = 0.0690
    distal_coupling: float = 0.6
    proximal_limit: float = 1.51
    finger_half_thickness: float = 0.006
    finger_half_width: float = 0.011
    palm_radius: float = 0.040
    palm_offset: float = 0.075

    def validate(self) -> None:
        owner = type(self).__name__
        require_positive(owner, proximal_length=self.proximal_length,
                         distal_length=self.distal_length, proximal_limit=self.proximal_limit,
                         finger_half_thickness=self.finger_half_thickness,
                         finger_half_width=self.finger_half_width, palm_radius=self.palm_radius)
        if len(self.knuckles) != len(self.sides) or not self.knuckles:
            raise InvalidConfig(f"{owner}: one side per knuckle, got {len(self.knuckles)} knuckles "
                                f"and {len(self.sides)} sides")
        if any(len(k) != 3 or not all(math.isfinite(float(v)) for v in k) for k in self.knuckles):
            raise InvalidConfig(f"{owner}.knuckles must be finite 3-vectors, got {self.knuckles}")
        if set(self.sides) != {1, -1}:
            raise InvalidConfig(f"{owner}.sides needs fingers on both sides (+1 and -1), got {self.sides}")
        if not math.isfinite(self.palm_offset) or self.palm_offset < 0:
            raise InvalidConfig(f"{owner}.palm_offset must be >= 0, got {self.palm_offset}")

    # -- the closing path ---------------------------------------------------------------
    def finger_points(self, finger: int, theta, samples: int = 6) -> np.ndarray:
        """Points along finger ``finger``'s two phalanges at proximal angles ``theta``.

        Returns ``(len(theta), 2 * samples, 3)`` gripper-frame points (knuckle to
        distal joint, then distal joint to tip), on the phalanges' centre line.
        """
        theta = np.atleast_1d(np.asarray(theta, dtype=np.float64))
        kx, ky, kz = (float(v) for v in self.knuckles[finger])
        side = float(self.sides[finger])
        a1 = self.proximal_angle0 + theta                                     # (T,)
        a2 = a1 + self.distal_angle0 + self.distal_coupling * theta
        t = (np.arange(samples) + 1.0) / samples                              # (S,)
        # outward (along side * y) and forward (along z) coordinates from the knuckle
        o1 = self.proximal_length * np.cos(a1)[:, None] * t
        f1 = self.proximal_length * np.sin(a1)[:, None] * t
        o2 = (self.proximal_length * np.cos(a1))[:, None] + self.distal_length * np.cos(a2)[:, None] * t
        f2 = (self.proximal_length * np.sin(a1))[:, None] + self.distal_length * np.sin(a2)[:, None] * t
        outward = np.concatenate([o1, o2], axis=1)
        forward = np.concatenate([f1, f2], axis=1)
        points = np.empty(outward.shape + (3,))
        points[..., 0] = kx
        points[..., 1] = ky + side * outward
        points[..., 2] = kz + forward
        return points

    def fingertip(self, finger: int, theta: float) -> np.ndarray:
        """The tip of finger ``finger`` at proximal angle ``theta`` (gripper frame)."""
        return self.finger_points(finger, [theta], samples=1)[0, -1]

    @property
    def max_opening(self) -> float:
        """Gap between the open fingers' pads across the closing direction, m: the
        widest object the hand can close on."""
        # the distal joints: inside them the open fingers' distal pads face the object
        joints = [self.finger_points(i, [0.0], samples=1)[0, 0] for i in range(len(self.sides))]
        plus = min(float(p[1]) for p, s in zip(joints, self.sides) if s > 0)
        minus = max(float(p[1]) for p, s in zip(joints, self.sides) if s < 0)
        return plus - minus - 2.0 * self.finger_half_thickness

    def palm_points(self, rings: int = 2, per_ring: int = 8) -> np.ndarray:
        """Points on the palm's face (a disc of ``palm_radius``), gripper frame."""
        radii = self.palm_radius * (np.arange(rings) + 1.0) / rings
        angles = np.linspace(0.0, 2 * np.pi, per_ring, endpoint=False)
        ring = np.column_stack([np.cos(angles), np.sin(angles)])
        disc = np.concatenate([[[0.0, 0.0]], (radii[:, None, None] * ring[None]).reshape(-1, 2)])
        return np.column_stack([disc, np.full(len(disc), -self.palm_offset)])
