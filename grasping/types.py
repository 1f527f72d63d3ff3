"""Result types of the grasp planner.

Frames: every pose is in the world frame (z up, the table top's normal) unless a
name says otherwise. Quaternions are ``(x, y, z, w)``, pybullet's order.

The *gripper frame* of a :class:`Grasp` is the hand's frame at the grasp:
its z axis is the approach direction (from the palm towards the object), its y axis
the direction in which the fingers close, and x completes a right-handed frame.
``position`` is the point between the fingertips where the object should be held.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np


class GraspStrategy(str, enum.Enum):
    """The three heuristic strategies of Sect. 7 of the Naive Bayes paper."""

    TOP = "top"                          # approach along -z, close along y, slices along x
    HORIZONTAL_SIDE = "horizontal_side"  # approach along y, close along x, slices along z
    VERTICAL_SIDE = "vertical_side"      # approach along y, close along z, slices along x (flat objects)
    CENTROID_TOP = "centroid_top"        # the baseline: from above at the centroid only
    ANTIPODAL = "antipodal"              # the antipodal sampler's grasps (grasping.antipodal)


@dataclass(frozen=True, eq=False)
class ObjectFrame:
    """The object-centric frame of Sect. 7: z along the table normal, x the main
    horizontal axis pointing away from the arm's base, origin at the bounding box centre.

    ``T_world_object`` maps object coordinates to the world; ``extent`` is the box's
    full size along (x, y, z) of this frame.
    """

    T_world_object: np.ndarray
    extent: np.ndarray

    @property
    def origin(self) -> np.ndarray:
        return self.T_world_object[:3, 3]

    @property
    def rotation(self) -> np.ndarray:
        return self.T_world_object[:3, :3]

    def to_dict(self) -> dict:
        return {"T_world_object": np.asarray(self.T_world_object).tolist(),
                "extent": np.asarray(self.extent).tolist()}


@dataclass(frozen=True, eq=False)
class Grasp:
    """One grasp candidate in the world frame, ranked by ``score`` (higher is better)."""

    strategy: GraspStrategy
    position: np.ndarray                 # (3,) world, the point to hold
    orientation: np.ndarray              # (4,) quaternion x, y, z, w of the gripper frame
    width: float                         # object width between the fingers, metres
    pre_grasp_position: np.ndarray       # (3,) behind the grasp along the approach
    pre_grasp_orientation: np.ndarray    # (4,) usually equal to ``orientation``
    score: float = 0.0
    object_frame: ObjectFrame | None = None
    approach: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, -1.0]))
    closing: np.ndarray = field(default_factory=lambda: np.array([0.0, 1.0, 0.0]))
    #: proximal finger angle (rad) the hand takes at the pre-grasp pose and approaches
    #: with (0: fully open): a fingertip grasp of a low object starts half closed, past
    #: the angle where the tips swing lowest, so they close inwards and up from the table
    preshape: float = 0.0
    #: the friction coefficient the finger pads need at the contacts the checks
    #: predict (:func:`graspling.grasping.planner.friction_demands`); NaN when the
    #: grasp was not checked. :meth:`turned` keeps it: the turned hand's own (its
    #: single finger on the other side) is not checked again
    friction_demand: float = float("nan")

    def rotation_matrix(self) -> np.ndarray:
        """The gripper frame's rotation: columns (x, y = closing, z = approach)."""
        z0, z1, z2 = (float(v) for v in self.approach)
        y0, y1, y2 = (float(v) for v in self.closing)
        # x = y cross z, written out (np.cross costs more than the rest of a check here)
        return np.array([[y1 * z2 - y2 * z1, y0, z0],
                         [y2 * z0 - y0 * z2, y1, z1],
                         [y0 * z1 - y1 * z0, y2, z2]])

    def turned(self) -> "Grasp":
        """The same grasp with the hand rolled half a turn about its approach.

        The fingers close along the same line from the other side (the closing
        direction is reversed, the gripper's x and y axes flip), so the object is
        held at the same point with the same width; the JACO's single finger and its
        pair of fingers swap sides. The arm may reach one roll where the other is out
        of its joint limits, notably the tilted vertical side grasp near the base.

        >>> g = Grasp(GraspStrategy.TOP, np.zeros(3), np.array([0.0, 1.0, 0.0, 0.0]), 0.05,
        ...           np.array([0.0, 0.0, 0.1]), np.array([0.0, 1.0, 0.0, 0.0]))
        >>> t = g.turned()
        >>> np.allclose(t.closing, [0, -1, 0]), np.allclose(t.orientation, [1, 0, 0, 0])
        (True, True)
        """
        def roll(q) -> np.ndarray:
            # q * (0, 0, 1, 0): a half turn about the gripper's own z axis (the approach)
            x, y, z, w = (float(v) for v in q)
            return np.array([y, -x, w, -z])

        return Grasp(strategy=self.strategy, position=np.array(self.position, float),
                     orientation=roll(self.orientation), width=self.width,
                     pre_grasp_position=np.array(self.pre_grasp_position, float),
                     pre_grasp_orientation=roll(self.pre_grasp_orientation), score=self.score,
                     object_frame=self.object_frame, approach=np.array(self.approach, float),
                     closing=-np.asarray(self.closing, float), preshape=self.preshape,
                     friction_demand=self.friction_demand)

    def to_dict(self) -> dict:
        return {"strategy": self.strategy.value, "position": np.asarray(self.position).tolist(),
                "orientation_xyzw": np.asarray(self.orientation).tolist(), "width": float(self.width),
                "pre_grasp_position": np.asarray(self.pre_grasp_position).tolist(),
                "pre_grasp_orientation_xyzw": np.asarray(self.pre_grasp_orientation).tolist(),
                "score": float(self.score), "approach": np.asarray(self.approach).tolist(),
                "closing": np.asarray(self.closing).tolist(), "preshape": float(self.preshape),
                "friction_demand": (None if math.isnan(self.friction_demand)
                                    else float(self.friction_demand))}


@dataclass(frozen=True)
class GraspPlan:
    """The planner's answer: ranked grasps (best first), the frame they came from,
    the strategy Algorithm 1 chose, and why the list is empty when it is."""

    grasps: tuple[Grasp, ...]
    object_frame: ObjectFrame | None
    chosen_strategy: GraspStrategy | None
    reason: str | None = None
    rejected: dict = field(default_factory=dict)  # strategy -> {reason: number of candidates}
    #: one message per rejection reason, saying what the hand could not do
    messages: dict = field(default_factory=dict)

    @property
    def best(self) -> Grasp | None:
        return self.grasps[0] if self.grasps else None

    def __bool__(self) -> bool:
        return bool(self.grasps)

    def to_dict(self) -> dict:
        return {"chosen_strategy": None if self.chosen_strategy is None else self.chosen_strategy.value,
                "reason": self.reason, "rejected": dict(self.rejected),
                "messages": dict(self.messages),
                "object_frame": None if self.object_frame is None else self.object_frame.to_dict(),
                "grasps": [g.to_dict() for g in self.grasps]}
