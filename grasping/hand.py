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
frame); it swings towards the hand's axis as its proximal angle ``theta`` grows
from 0 (open) to ``proximal_limit``, in the plane through the knuckle whose normal
is its joint axis (``finger_planes``: the JACO's fingers lean about 10 degrees from
the y-z plane, so the outer two splay apart as they open). The proximal phalanx
points at angle ``proximal_angle0 + theta`` from the outward closing direction
towards the approach, the distal one ``distal_angle0 + (1 + distal_coupling) *
theta``.

>>> hand = HandGeometry()
>>> tip = hand.fingertip(0, 0.0)      # finger 1, open
>>> bool(tip[1] > 0.09), bool(-0.03 < tip[2] < 0.0)
(True, True)
>>> round(hand.max_opening, 3)
0.12
"""

from __future__ import annotations

import functools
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
    finger_planes
        Each finger's joint axis (the normal of the plane it closes in), gripper
        frame; its y and z coordinates are those of the planar chain below, its x
        follows from the plane.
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
        How far from a phalanx's centre line (its joint line) it meets an object, m:
        the occupancy grid is dilated by this much, a little more than the pad's
        offset so that a contact is predicted before the pad presses in.
    pad_offset, back_offsets
        The phalanx's cross-section across its centre line, m: the pad lies
        ``pad_offset`` towards the closing side, the back ``back_offsets`` (proximal,
        distal) away from it (Kinova's phalanges span -13 .. +5 and -11 .. +5 mm
        around the joint line). With ``finger_half_width`` they give each finger
        point's lowest surface point (:meth:`finger_drops`), which the table checks
        use: a distal phalanx pointing straight down meets the table with its end,
        one lying flat with its pad or back.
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
    finger_planes: tuple[tuple[float, float, float], ...] = (
        (0.9776, -0.1815, 0.1065), (-0.983, 0.1836, 0.0), (-0.983, -0.1836, 0.0))
    proximal_length: float = 0.0438
    distal_length: float = 0.0419
    proximal_angle0: float = 0.5825
    distal_angle0: float = 0.0690
    distal_coupling: float = 0.6
    proximal_limit: float = 1.51
    finger_half_thickness: float = 0.006
    pad_offset: float = 0.005
    back_offsets: tuple[float, float] = (0.013, 0.011)
    finger_half_width: float = 0.011
    palm_radius: float = 0.040
    palm_offset: float = 0.075

    def closing_steps(self, spacing: float) -> int:
        """How many closing angles, open to the limit, keep every finger point within
        ``spacing`` of where it was at the angle before: the fingertip moves fastest,
        at most ``proximal_length + (1 + distal_coupling) * distal_length`` per radian
        of the proximal joint in the finger's plane (lengths projected on y-z, so the
        plane's tilt from x stretches it by ``1 / |plane_x|``). A coarser path lets
        the check put a contact, or a finger's lowest point, a step beyond where the
        finger stops."""
        require_positive(f"{type(self).__name__}.closing_steps", spacing=spacing)
        speed = self.proximal_length + (1.0 + self.distal_coupling) * self.distal_length
        stretch = 1.0 / min(abs(float(self._plane(f)[0])) for f in range(len(self.sides)))
        return int(math.ceil(self.proximal_limit * speed * stretch / spacing)) + 1

    def validate(self) -> None:
        owner = type(self).__name__
        require_positive(owner, proximal_length=self.proximal_length,
                         distal_length=self.distal_length, proximal_limit=self.proximal_limit,
                         finger_half_thickness=self.finger_half_thickness,
                         pad_offset=self.pad_offset,
                         finger_half_width=self.finger_half_width, palm_radius=self.palm_radius)
        if len(self.knuckles) != len(self.sides) or not self.knuckles:
            raise InvalidConfig(f"{owner}: one side per knuckle, got {len(self.knuckles)} knuckles "
                                f"and {len(self.sides)} sides")
        if any(len(k) != 3 or not all(math.isfinite(float(v)) for v in k) for k in self.knuckles):
            raise InvalidConfig(f"{owner}.knuckles must be finite 3-vectors, got {self.knuckles}")
        if (len(self.finger_planes) != len(self.sides)
                or any(len(w) != 3 or not all(math.isfinite(float(v)) for v in w)
                       or abs(float(w[0])) < 0.5 for w in self.finger_planes)):
            raise InvalidConfig(f"{owner}.finger_planes needs one finite 3-vector per finger, "
                                f"mostly along x, got {self.finger_planes!r}")
        if set(self.sides) != {1, -1}:
            raise InvalidConfig(f"{owner}.sides needs fingers on both sides (+1 and -1), got {self.sides}")
        if (len(self.back_offsets) != 2
                or not all(math.isfinite(float(v)) and v > 0 for v in self.back_offsets)):
            raise InvalidConfig(f"{owner}.back_offsets needs two positive numbers (proximal, "
                                f"distal), got {self.back_offsets!r}")
        if not math.isfinite(self.palm_offset) or self.palm_offset < 0:
            raise InvalidConfig(f"{owner}.palm_offset must be >= 0, got {self.palm_offset}")

    # -- the closing path ---------------------------------------------------------------
    def finger_points(self, finger: int, theta, samples: int = 6) -> np.ndarray:
        """Points along finger ``finger``'s two phalanges at proximal angles ``theta``.

        Returns ``(len(theta), 2 * samples, 3)`` gripper-frame points (knuckle to
        distal joint, then distal joint to tip), on the phalanges' centre line.
        """
        kx, ky, kz = (float(v) for v in self.knuckles[finger])
        side = float(self.sides[finger])
        a1, a2 = self._phalanx_angles(theta)                                  # (T,) each
        t = (np.arange(samples) + 1.0) / samples                              # (S,)
        # outward (along side * y) and forward (along z) coordinates from the knuckle
        o1 = self.proximal_length * np.cos(a1)[:, None] * t
        f1 = self.proximal_length * np.sin(a1)[:, None] * t
        o2 = (self.proximal_length * np.cos(a1))[:, None] + self.distal_length * np.cos(a2)[:, None] * t
        f2 = (self.proximal_length * np.sin(a1))[:, None] + self.distal_length * np.sin(a2)[:, None] * t
        outward = np.concatenate([o1, o2], axis=1)
        forward = np.concatenate([f1, f2], axis=1)
        points = np.empty(outward.shape + (3,))
        points[..., 1] = ky + side * outward
        points[..., 2] = kz + forward
        # x from the finger's plane through the knuckle
        w = self._plane(finger)
        points[..., 0] = kx - (w[1] * side * outward + w[2] * forward) / w[0]
        return points

    def _phalanx_angles(self, theta) -> tuple[np.ndarray, np.ndarray]:
        """The proximal and distal phalanges' angles from the outward closing
        direction at proximal joint angles ``theta``."""
        theta = np.atleast_1d(np.asarray(theta, dtype=np.float64))
        a1 = self.proximal_angle0 + theta
        return a1, a1 + self.distal_angle0 + self.distal_coupling * theta

    def _plane(self, finger: int) -> np.ndarray:
        w = np.asarray(self.finger_planes[finger], dtype=np.float64)
        return w / np.linalg.norm(w)

    def finger_normals(self, finger: int, theta, samples: int = 6) -> np.ndarray:
        """Unit normals towards the pad (the closing side) of the phalanges at the
        points of :meth:`finger_points`, gripper frame, ``(len(theta), 2 * samples, 3)``."""
        side = float(self.sides[finger])
        a1, a2 = self._phalanx_angles(theta)
        # a phalanx pointing at angle a (outward -> forward) has its pad towards
        # (-sin a) outward + (cos a) forward
        angles = np.concatenate([np.repeat(a1[:, None], samples, axis=1),
                                 np.repeat(a2[:, None], samples, axis=1)], axis=1)
        normals = np.zeros(angles.shape + (3,))
        normals[..., 1] = -side * np.sin(angles)
        normals[..., 2] = np.cos(angles)
        # within the finger's plane
        w = self._plane(finger)
        normals[..., 0] = -(w[1] * normals[..., 1] + w[2] * normals[..., 2]) / w[0]
        return normals / np.linalg.norm(normals, axis=-1, keepdims=True)

    def finger_backs(self, samples: int = 6) -> np.ndarray:
        """The back offset at each point of :meth:`finger_points` (``(2 * samples,)``)."""
        return np.repeat(np.asarray(self.back_offsets, dtype=np.float64), samples)

    def finger_drops(self, finger: int, theta, up, samples: int = 6) -> np.ndarray:
        """How far below each centre-line point of :meth:`finger_points` the phalanx's
        surface reaches along ``up`` (a unit vector, gripper frame): the lowest corner
        of its cross-section (pad or back across the finger's plane, half its width
        across the plane). ``(len(theta), 2 * samples)``, m."""
        normals = self.finger_normals(finger, theta, samples)
        return self.section_drops(finger, normals, self.finger_backs(samples),
                                  np.zeros(normals.shape[-2]), up)

    def width_offsets(self) -> np.ndarray:
        """Where across its width (along the finger's plane normal, m) a finger is
        sampled: its centre line and, for a finger wider than it is thick, a line
        each side that far in from its edges that the contact dilation
        (``finger_half_thickness``) reaches them."""
        inner = self.finger_half_width - self.finger_half_thickness
        return np.array([0.0]) if inner <= 0 else np.array([-inner, 0.0, inner])

    def finger_lines(self, finger: int, theta, samples: int = 6
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The finger sampled across its width: the points of :meth:`finger_points`
        shifted along the plane normal by each of :meth:`width_offsets`. Returns
        ``points (T, P, 3)``, their pad ``normals (T, P, 3)``, back offsets ``(P,)``
        and width offsets ``(P,)`` (``P = lines * 2 * samples``, line after line)."""
        centre = self.finger_points(finger, theta, samples)
        normals = self.finger_normals(finger, theta, samples)
        offsets = self.width_offsets()
        w = self._plane(finger)
        points = np.concatenate([centre + e * w for e in offsets], axis=1)
        return (points, np.tile(normals, (1, len(offsets), 1)),
                np.tile(self.finger_backs(samples), len(offsets)),
                np.repeat(offsets, centre.shape[1]))

    def section_drops(self, finger: int, normals: np.ndarray, backs: np.ndarray,
                      offsets: np.ndarray, up) -> np.ndarray:
        """How far below finger points the phalanx's surface reaches along ``up``,
        from the points' pad ``normals``, back offsets and width offsets (as
        :meth:`finger_lines` gives them): the lowest corner of the section is the pad
        or back across the plane, plus the rest of the width beyond the point's line."""
        up = np.asarray(up, dtype=np.float64)
        u = normals @ up
        across = np.where(u > 0, backs * u, -self.pad_offset * u)
        tilt = float(self._plane(finger) @ up)
        return across + self.finger_half_width * abs(tilt) + offsets * tilt

    def fingertip(self, finger: int, theta: float) -> np.ndarray:
        """The tip of finger ``finger`` at proximal angle ``theta`` (gripper frame)."""
        return self.finger_points(finger, [theta], samples=1)[0, -1]

    def distal_gap(self, theta) -> np.ndarray:
        """Gap between the two sides' distal phalanges, pad to pad across the closing
        direction, at proximal angles ``theta`` (``(len(theta),)``, m; negative once
        the tips have crossed): the room an object held between the fingertips has."""
        plus, minus = np.inf, -np.inf
        for finger, side in enumerate(self.sides):
            distal = self.finger_points(finger, theta)[:, 6:, 1]
            if side > 0:
                plus = np.minimum(plus, distal.min(axis=1))
            else:
                minus = np.maximum(minus, distal.max(axis=1))
        return plus - minus - 2.0 * self.finger_half_thickness

    @functools.lru_cache(maxsize=64)
    def preshape_angle(self, width: float, clearance: float, steps: int = 152) -> float:
        """The most closed proximal angle whose fingertips still stand ``clearance``
        clear of an object ``width`` wide on either side (:meth:`distal_gap`): the
        hand's shape on approach for a fingertip grasp. 0 (open) when even the open
        hand leaves less room."""
        thetas = np.linspace(0.0, self.proximal_limit, steps)
        room = np.flatnonzero(self.distal_gap(thetas) >= width + 2.0 * clearance)
        # the gap shrinks as the fingers close: the last angle of the first run
        if len(room) == 0 or room[0] != 0:
            return 0.0
        run = np.flatnonzero(np.diff(room) != 1)
        return float(thetas[room[run[0]] if len(run) else room[-1]])

    def pad_tilt(self, theta) -> np.ndarray:
        """How far the distal pads turn from facing the closing line squarely at
        proximal angles ``theta`` (rad, ``(len(theta),)``): positive while they also
        face forward, away from the palm, as the open fingers' pads do; zero where the
        distal phalanx stands square to the closing line; negative once it has turned
        past that. A pad pressing on an object's side at a tilt ``a`` pushes the object
        out of the hand along the approach unless ``tan(a)`` is at most the friction
        coefficient between them (the friction cone)."""
        _, distal = self._phalanx_angles(theta)
        return 0.5 * np.pi - distal

    def friction_demand(self, theta, contacts=None) -> np.ndarray:
        """The friction coefficient each finger's pad needs where it presses, to keep
        the object from being squeezed out of the hand along the approach: the
        pad's forward component (along the approach, away from the palm) over its
        component along the closing line, 0 where it faces back towards the palm.

        ``theta`` are the fingers' proximal angles at contact (``(F,)``, one per
        finger, or ``(G, F)`` for ``G`` grasps). Without ``contacts`` every finger
        presses with its distal pad (``tan`` of :meth:`pad_tilt`). With ``contacts``
        (``theta``'s shape plus 3, gripper frame) each presses with the phalanx whose
        point lies nearest its contact: a proximal phalanx met while the hand is still
        open faces more forward than the distal one and needs more. Returns
        ``theta``'s shape.
        """
        theta = np.asarray(theta, dtype=np.float64)
        if contacts is None:
            return np.tan(np.clip(self.pad_tilt(theta.reshape(-1)), 0.0, 0.5 * np.pi - 1e-6)
                          ).reshape(theta.shape)
        # many grasps at once: theta (G, F), contacts (G, F, 3)
        angles = theta.reshape(-1, len(self.sides))
        contacts = np.asarray(contacts, dtype=np.float64).reshape(angles.shape + (3,))
        demand = np.empty(angles.shape)
        rows = np.arange(len(angles))
        for finger in range(len(self.sides)):
            points = self.finger_points(finger, angles[:, finger])                 # (G, S, 3)
            nearest = np.argmin(np.linalg.norm(points - contacts[:, finger, None], axis=2), axis=1)
            normal = self.finger_normals(finger, angles[:, finger])[rows, nearest]  # (G, 3)
            demand[:, finger] = (np.maximum(normal[:, 2], 0.0)
                                 / np.maximum(np.abs(normal[:, 1]), 1e-6))
        return demand.reshape(theta.shape)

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
