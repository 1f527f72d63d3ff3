"""Configuration of the grasp planner (Sect. 7 of the Naive Bayes paper)."""

from __future__ import annotations

from dataclasses import dataclass

from graspling.config import StageConfig, require_non_negative, require_positive
from graspling.errors import InvalidConfig


@dataclass(frozen=True)
class GraspConfig(StageConfig):
    """Parameters of the bounding-box heuristic planner.

    Parameters
    ----------
    gripper_max_width
        Widest object the open hand can take, metres (JACO: 12 cm, Sect. 7).
        Candidates wider than this are rejected.
    palm_width
        Size of the JACO's palm, metres (5 cm, Sect. 7); candidates other than the
        centred one are ranked by how close their width is to it.
    slice_width
        Largest width of the equal intervals ("clusters") a box axis is cut into.
        The count of slices is odd (so that one slice is centred on the box origin)
        and at least three (so that the centred slice is not at the box's limits).
    max_slices
        Upper bound on the slice count of one axis (keeps a noisy, very large box cheap).
    min_points_per_slice
        A slice with fewer points gives no candidate (its width is not measurable).
    min_width
        Candidates thinner than this (metres) are rejected: nothing to close on.
    finger_depth
        Top grasps hold the object this far below the top of their slice (but never
        below the slice's mid-height), so the palm stays clear of the object.
    rim_depth
        Vertical side grasps hold a flat object this far in from its rim.
    pre_grasp_distance
        Distance of the pre-grasp pose behind the grasp along the approach, metres.
        The paper writes "0.2cm", which cannot be meant: 2 mm leaves the fingers
        touching the object before the approach starts. We read it as a stand-off
        that clears the object: 0.10 m is more than the JACO's finger length (about
        6 cm from palm to fingertip) plus the depth of a top grasp, so the open hand
        reaches the pre-grasp without contact, while staying well inside the arm's
        reach for objects 0.25-0.70 m from its base (0.2 m above a tall object at
        0.7 m is near the JACO's limit).
    min_points
        Fewer points than this and the cloud is not planned on (empty plan, reason).
    min_extent
        A box side shorter than this (metres) makes the cloud degenerate (a line, a
        point, or a flat patch lying on the table): empty plan, reason.
    box_to_table
        When the table plane (with its offset) is known, extend the box down to the
        table: a partial view seen from above misses the object's lower part, but
        the object stands on the table.
    side_grasp_min_height
        Horizontal side-grasp candidates held lower than this above the
        box's bottom (the table) are rejected: the palm, about 4 cm in radius around
        the approach axis on the JACO, would hit the table. 0 (the paper) turns the
        check off.
    vertical_side_tilt_deg
        The vertical side grasp approaches "in the vertical plane along the y-axis"
        (Sect. 7). At 0 the approach is horizontal (-y) and the fingers close along
        z; a tilt turns the approach down by this angle within the object's yz-plane
        (the closing direction turns with it), so the palm passes above a flat
        object's rim instead of through the table.
    fallback
        Try the next strategy when the one chosen by Algorithm 1 has no valid
        candidate (the order is given in :data:`graspling.grasping.planner.FALLBACK_ORDER`).
    """

    gripper_max_width: float = 0.12
    palm_width: float = 0.05
    slice_width: float = 0.02
    max_slices: int = 63
    min_points_per_slice: int = 3
    min_width: float = 0.004
    finger_depth: float = 0.04
    rim_depth: float = 0.02
    pre_grasp_distance: float = 0.10
    min_points: int = 10
    min_extent: float = 0.002
    box_to_table: bool = True
    side_grasp_min_height: float = 0.0
    vertical_side_tilt_deg: float = 0.0
    fallback: bool = True

    @classmethod
    def for_jaco(cls, **overrides) -> "GraspConfig":
        """The paper's values plus two settings for the JACO hand at a table.

        The horizontal side grasp keeps the grasp point at least 5 cm above the
        table (the palm's radius plus a margin), and the vertical side grasp tilts
        its approach 70 degrees down within the vertical plane, so the palm passes
        over a flat object's rim. Found in the simulated grasp trials: with the
        paper's literal poses every side grasp of a low object touches the table.
        """
        values = {"side_grasp_min_height": 0.05, "vertical_side_tilt_deg": 70.0, **overrides}
        return cls(**values)

    def validate(self) -> None:
        owner = type(self).__name__
        require_positive(owner, gripper_max_width=self.gripper_max_width,
                         palm_width=self.palm_width, slice_width=self.slice_width,
                         pre_grasp_distance=self.pre_grasp_distance,
                         min_extent=self.min_extent)
        require_non_negative(owner, min_width=self.min_width, finger_depth=self.finger_depth,
                             rim_depth=self.rim_depth,
                             side_grasp_min_height=self.side_grasp_min_height)
        if not (isinstance(self.vertical_side_tilt_deg, (int, float))
                and 0.0 <= self.vertical_side_tilt_deg <= 80.0):
            raise InvalidConfig(f"{owner}.vertical_side_tilt_deg must lie in [0, 80], "
                                f"got {self.vertical_side_tilt_deg!r}")
        for name in ("max_slices", "min_points_per_slice", "min_points"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise InvalidConfig(f"{owner}.{name} must be a positive integer, got {value!r}")
        if self.max_slices < 3:
            raise InvalidConfig(f"{owner}.max_slices must be at least 3, got {self.max_slices}")
        if self.min_points < 3:
            raise InvalidConfig(f"{owner}.min_points must be at least 3, got {self.min_points}")
        if self.palm_width > self.gripper_max_width:
            raise InvalidConfig(f"{owner}: palm_width {self.palm_width} exceeds "
                                f"gripper_max_width {self.gripper_max_width}")
        if self.min_width >= self.gripper_max_width:
            raise InvalidConfig(f"{owner}: min_width {self.min_width} must be below "
                                f"gripper_max_width {self.gripper_max_width}")
        for name in ("box_to_table", "fallback"):
            if not isinstance(getattr(self, name), bool):
                raise InvalidConfig(f"{owner}.{name} must be true or false")
