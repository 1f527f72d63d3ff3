"""Configuration of the grasp planner (Sect. 7 of the Naive Bayes paper)."""

from __future__ import annotations

from dataclasses import dataclass, field

from graspling.config import (StageConfig, require_non_negative, require_positive,
                               require_probability)
from graspling.errors import InvalidConfig
from .frame import BOX_AXES
from .hand import HandGeometry

RANKINGS = ("paper", "quality")


@dataclass(frozen=True)
class GraspConfig(StageConfig):
    """Parameters of the bounding-box heuristic planner.

    Parameters
    ----------
    gripper_max_width
        Widest object the open hand can take, metres (JACO: 12 cm, Sect. 7).
        Candidates wider than this are rejected (but see ``embrace_width`` and
        ``centroid_grasp``).
    embrace_width
        With the checks on, a candidate up to this wide (m) is kept though wider than
        ``gripper_max_width`` when the whole box spans no more than this along the
        closing direction. The open JACO fingers' distal phalanges splay outwards,
        from 12 cm apart at their joints (:attr:`HandGeometry.max_opening`) to
        18.6 cm at their tips, so an object lower than the joints at the grasp pose
        meets them further out, and the swept-volume checks decide whether it fits.
        The box condition keeps the fingers around the whole object (a lying book
        as wide as the hand): a wider object held across a narrower slice is held by
        a curved end (a round plate's chord), which the tips slide off. None: off
        (the paper).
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
    min_rim_drop
        Vertical side (rim) grasps are kept only where the inside of the slice lies
        at least this far below its top (:func:`graspling.grasping.strategies.rim_drops`):
        a bowl's or a plate's rim, not the edge of a solid box. 0 (the paper) turns
        the check off.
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
    box_axis
        The box's x axis: ``"pca"``, the largest variance of the points projected on
        the table (Sect. 7), or ``"min_area"``, the long side of the smallest-area
        rectangle around that projection
        (:func:`graspling.grasping.frame.min_area_axis`), which lies along a box's
        faces whichever of them the camera sees, when the points' hull fills 90% of
        it (a box's footprint; a round one keeps PCA's axis); or ``"auto"``, PCA's
        axis unless the projection is nearly square (its smaller variance at least
        half the larger, :data:`graspling.grasping.frame.SQUARE_VARIANCE_RATIO`),
        where PCA's axis is an accident of the view, then ``"min_area"``'s. A 7 cm
        cube seen from a corner gets a box up to 1.41 times too wide from PCA, and
        Algorithm 1 then takes it for a flat object. :meth:`for_jaco` uses
        ``"auto"``: on the development sets ``"min_area"`` everywhere turned the
        markers' and tools' boxes slightly and gained nothing, while
        ``"auto"`` changes only near-square footprints (the built-in cube, a pen
        container) and lost no trial.
    box_to_table
        When the table plane (with its offset) is known, extend the box down to the
        table: a partial view seen from above misses the object's lower part, but
        the object stands on the table.
    tip_guard
        A vertical side grasp holds an object no higher above the table (the box's
        bottom, with :attr:`box_to_table`) than half its span across the closing
        fingers, and no deeper than :attr:`finger_depth` below its slice's top:
        pushed higher, an object as tall as it is wide tips over its base edge before
        the fingers hold it (False: the slice's middle, the paper). Without the
        table's offset the box's bottom is the lowest point seen.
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
    check_feasibility
        Check every candidate of every strategy with
        :func:`graspling.grasping.feasibility.check_grasp` (the hand's swept volume
        against the observed cloud and the table, every finger meeting the object)
        and keep only the feasible ones. Off in the paper's planner.
    ranking
        ``"paper"``: Algorithm 1's strategy first, then the fallbacks; within one, the
        centred slice first, then by palm fit (Sect. 7). ``"quality"``: every feasible
        candidate ranked by ``quality_weights`` . (antipodal, centred, clearance)
        plus ``strategy_bonus`` for the strategy Algorithm 1 chose (needs
        ``check_feasibility``).
    quality_weights
        Weights of the antipodal quality of the predicted contacts, the closeness of
        the grasp to the centre of mass (its proxy: :attr:`mass_centre`) and the
        fingers' clearance from the table.
    strategy_bonus
        Added to the quality of candidates of Algorithm 1's strategy.
    strategy_margin
        With a positive value the bonus grows from 0 to ``strategy_bonus`` as the
        box's sizes lie from 0 to this relative margin inside the region of
        Algorithm 1's choice (:func:`graspling.grasping.strategies.selection_margin`):
        a box as tall as it is wide, whose "choice" a few millimetres of a partial
        view decide, gets little of it. 0: always the whole bonus (the paper's order).
    depth_steps
        Top grasps are also tried this many ``depth_step`` steps shallower and
        deeper than the paper's depth (the checks decide which the hand can do).
    depth_step
        The step between those depths, m.
    depth_penalty
        Taken off the quality per metre away from the paper's depth, so that the
        others are chosen when the paper's is infeasible or clearly worse.
    min_grip_depth
        With the checks on, a top grasp (at any of its depths) holds the object at
        least this far below the top of its slice: a grasp point above the object
        leaves the fingertips only its upper edge (None: no limit, the paper; 0: the
        grasp point within the object's height).
    edge_margin
        With the checks on, a top grasp (not a rim or fingertip grasp) whose
        predicted contact of any finger lies less than this far below its slice's
        top is rejected where another depth of the same slice meets its side: that
        finger would meet the object's top edge, not its side, and press it out of
        the hand. A slice with only such depths (a flat object's) keeps them
        (None: off, the paper).
    min_contact_alignment
        With the checks on, a finger whose predicted contact lies on an observed face
        turned more than ``arccos(min_contact_alignment)`` from the closing direction
        rejects the grasp (it would meet the top of a low object, not its side).
        0 turns the check off.
    max_contact_incline
        With the checks on, a grasp one of whose fingers' predicted contacts lies on
        an observed face whose normal has a vertical component above this
        (:attr:`graspling.grasping.feasibility.Feasibility.incline`; 0.5: sloped more
        than 30 degrees from upright) is rejected wherever another feasible grasp
        of the object has none: a squeeze on such a face, above or below a lying
        cylinder's equator, presses the object down out of the hand or up out of
        it unless friction is high. The last resort otherwise (None: off, the paper).
    table_margin
        The fingers' surface (:meth:`HandGeometry.finger_drops`) and the palm must stay
        this far above the table, m.
    rim_grip
        With the checks on, a hollow object (a slice whose inside lies ``rim_grip``
        and ``min_rim_drop`` or more below its top, seen from above) also gets top grasps
        across its wall at both ends of each such slice: the hand preshaped
        (:meth:`HandGeometry.preshape_angle`: its tips ``preshape_clearance`` clear of
        a wall ``rim_depth`` thick on either side, so the fingers that go into the
        cavity do not sweep through it), lowered until its fingers' lowest surface is
        this far below the rim, and closed across the wall. None: off (the paper).
    rim_pair_outside
        With ``rim_grip``, each rim grasp turns the hand about its approach so that
        its two-finger side presses the wall's outside and the single finger its
        inside (:func:`graspling.grasping.planner._rim_grasps`). False (the
        default, and :meth:`for_jaco`'s): every rim grasp in the top grasps' one
        orientation, the pair inside the cavity at one end of each slice. The pair
        outside holds a 12 cm bowl where the pair inside lets it slip at a low
        friction, but the bowl then hangs tilted from the pinch and is set down
        5 cm or more from its place; the README gives the figures. A grasp tried
        again turned half a turn because it is out of reach
        (``GraspTrialsConfig.turned_hand``) has its pair inside again.
    preshape_clearance
        How far the preshaped fingertips of a rim grasp stand clear of the wall on
        either side on approach, m.
    low_grip
        With the checks on, an object where top grasps' closing fingers meet the
        table (a lying marker: the fingertips reach furthest down half-way through
        their path, below a 2 cm object's middle; some top grasps may still take a
        thicker part, a marker's cap) also gets fingertip grasps, ranked with the
        others, their planned touch-down given full clearance: on each top slice
        that no depth takes without the fingers meeting the table, the hand
        preshaped to clear the slice's width by this much on either side (m) and
        lowered until its fingers' surface, up to where they
        meet the slice, is ``table_margin`` above the table. A slice up to about
        3 cm wide is met past the path's lowest point, so the fingers start on the
        table and rise as they close; a wider one while they still go down, so they
        touch the table at its sides. None: off (the paper).
    centroid_grasp
        With the checks on, a hollow object wider than the open hand (its box
        wider than ``gripper_max_width`` across the top grasp's closing line, and
        a cavity at least ``rim_grip`` deep, as the rim grasps find) also gets the
        baseline's grasp (:func:`graspling.grasping.centroid_top_grasp`: from above
        at the points' centroid, the open fingers closing across the whole cloud),
        and its variants at the top grasps' other depths (``depth_steps`` of
        ``depth_step`` above and below, no higher than ``min_grip_depth`` below
        the top), checked and ranked with the others. The splayed fingertips
        reach round a dish's or a bowl's rim that no slice of the box fits
        between; an object in whose top no cavity is found (a flat plate, a solid
        box) gets none, as its fingers would find no rim to close under. False:
        the paper.
    mass_centre
        With the checks on, where the quality's closeness term (``centred``)
        measures a grasp's distance from: ``"box"``, the box centre (the paper's
        proxy of the centre of mass); ``"columns"``, the centroid of the seen
        footprint's columns filled from the table up to their highest point, each
        weighted by its height (the solid the view shows: a hammer's head weighs
        more than its handle), except for a hollow object (one the rim grasps find
        a cavity in), whose walls put it near the box centre.
    grip_friction
        With the checks on, the friction coefficient between the finger pads and an
        object that the ranking counts on. A feasible grasp at whose predicted
        contacts a pad needs more (:meth:`HandGeometry.friction_demand`: the wider
        the hand stands, the more its pads face forward and squeeze the object out
        along the approach) is ranked after every grasp that needs no more than
        this, whatever its quality; it stays in the plan for when no other is left.
        None: off (the paper).
    """

    gripper_max_width: float = 0.12
    embrace_width: float | None = None
    palm_width: float = 0.05
    slice_width: float = 0.02
    max_slices: int = 63
    min_points_per_slice: int = 3
    min_width: float = 0.004
    finger_depth: float = 0.04
    rim_depth: float = 0.02
    min_rim_drop: float = 0.0
    pre_grasp_distance: float = 0.10
    min_points: int = 10
    min_extent: float = 0.002
    box_axis: str = "pca"
    box_to_table: bool = True
    tip_guard: bool = False
    side_grasp_min_height: float = 0.0
    vertical_side_tilt_deg: float = 0.0
    fallback: bool = True
    check_feasibility: bool = False
    ranking: str = "paper"
    quality_weights: tuple[float, float, float] = (0.5, 0.3, 0.2)
    strategy_bonus: float = 0.3
    strategy_margin: float = 0.0
    depth_steps: int = 0
    depth_step: float = 0.01
    depth_penalty: float = 10.0
    min_contact_alignment: float = 0.0
    max_contact_incline: float | None = None
    min_grip_depth: float | None = None
    edge_margin: float | None = None
    table_margin: float = 0.003
    rim_grip: float | None = None
    rim_pair_outside: bool = False
    preshape_clearance: float = 0.015
    low_grip: float | None = None
    centroid_grasp: bool = False
    mass_centre: str = "box"
    grip_friction: float | None = None
    hand: HandGeometry = field(default_factory=HandGeometry)

    @classmethod
    def for_jaco(cls, **overrides) -> "GraspConfig":
        """The paper's planner with the checks a real hand at a table needs.

        Every candidate of every strategy is checked against the JACO2 hand's
        geometry (:attr:`check_feasibility`). A top grasp holds its slice 6 cm below
        the top (the palm's face, 7.5 cm behind the grasp point, then stands 1.5 cm
        above it) and is tried at 5 mm steps up to 3 cm above and below that depth;
        a depth whose fingers would first meet the slice's top edge is dropped
        where another depth meets its side (a can's rim, not a book's edge, which
        is all a book offers). The feasible ones are ranked by
        quality, the closeness to the centre of mass (below) weighted most (an object
        held off it turns in the hand), Algorithm 1's strategy preferred in
        proportion to how clearly the box's sizes choose it (fully from a 25%
        margin, the size of a partial view's errors on a 5-10 cm object); a finger
        may not meet the object on a face more than 66 degrees from the closing
        line, and a top grasp holds the object no higher than its top (but for the
        fingertip grasps below). The vertical side grasp tilts its
        approach 70 degrees down within the vertical plane, so the palm passes over a
        flat object's rim, and is kept only where there is a rim (the inside 1 cm or
        more below it); it holds an object no higher above the table than half its
        span across the closing fingers (a cup as tall as it is wide, pinched at its
        rim's top, tips over). The fingers' surfaces may come down to the table (no
        margin): the pads then brush it, as they do when a hand takes a low object.
        The horizontal side grasp's minimum height is left to the checks (the palm's
        and fingers' clearance from the table). A hollow object (a bowl, a cup) also
        gets top grasps across its wall, the fingertips 2 cm below the rim, the hand
        preshaped to clear a 2 cm wall by 1.5 cm each side. An object so low that the
        closing fingers of top grasps reach the table (a lying marker) gets
        fingertip grasps too: the hand preshaped, its tips 1 cm clear of the object each
        side, and lowered until the fingers touch down; their grasp point may lie
        above the object's top, since the fingertips meet its sides at the table. A
        cloud of fewer than 50 points is not planned on: its box and normals say too
        little. An object up to 13 cm across, lower than the fingers' distal joints,
        is taken where their splayed distal phalanges stand that far apart
        (:attr:`embrace_width`; chosen on the built-in objects, whose widest book
        is 12 cm, while 15.5 cm round plates stay out). A nearly square footprint
        gets its box along its faces (:attr:`box_axis` ``"auto"``). A hollow object
        wider than the open hand (a dish, a bowl) also gets the baseline's grasp at
        its centroid, at the top grasps' depths, checked like the others
        (:attr:`centroid_grasp`). The closeness to the centre of mass is measured
        from the centroid of the seen solid (:attr:`mass_centre` ``"columns"``; the
        box centre for a hollow object), where a hammer's or a clamp's weight lies.
        """
        values = {"embrace_width": 0.13, "finger_depth": 0.06, "edge_margin": 0.01,
                  "vertical_side_tilt_deg": 70.0, "tip_guard": True, "check_feasibility": True,
                  "min_points": 50, "rim_grip": 0.02, "low_grip": 0.01, "ranking": "quality",
                  "depth_steps": 6, "depth_step": 0.005,
                  "min_contact_alignment": 0.4,
                  "min_grip_depth": 0.0, "min_rim_drop": 0.01, "table_margin": 0.0,
                  "quality_weights": (0.3, 0.5, 0.2), "strategy_margin": 0.25,
                  "box_axis": "auto", "centroid_grasp": True, "mass_centre": "columns",
                  **overrides}
        return cls(**values)

    def validate(self) -> None:
        owner = type(self).__name__
        require_positive(owner, gripper_max_width=self.gripper_max_width,
                         palm_width=self.palm_width, slice_width=self.slice_width,
                         pre_grasp_distance=self.pre_grasp_distance,
                         min_extent=self.min_extent)
        require_non_negative(owner, min_width=self.min_width, finger_depth=self.finger_depth,
                             rim_depth=self.rim_depth, min_rim_drop=self.min_rim_drop,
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
        if self.box_axis not in BOX_AXES:
            raise InvalidConfig(f"{owner}.box_axis must be one of {BOX_AXES}, got {self.box_axis!r}")
        if self.ranking not in RANKINGS:
            raise InvalidConfig(f"{owner}.ranking must be one of {RANKINGS}, got {self.ranking!r}")
        if self.ranking == "quality" and not self.check_feasibility:
            raise InvalidConfig(f"{owner}: ranking 'quality' needs check_feasibility (the quality "
                                "terms come from the checks)")
        weights = tuple(self.quality_weights)
        if (len(weights) != 3 or not all(isinstance(w, (int, float)) and not isinstance(w, bool)
                                         and w >= 0 for w in weights) or sum(weights) <= 0):
            raise InvalidConfig(f"{owner}.quality_weights needs three non-negative numbers "
                                f"with a positive sum, got {self.quality_weights!r}")
        require_non_negative(owner, strategy_bonus=self.strategy_bonus,
                             strategy_margin=self.strategy_margin,
                             depth_penalty=self.depth_penalty,
                             table_margin=self.table_margin)
        require_positive(owner, depth_step=self.depth_step)
        if self.min_grip_depth is not None:
            require_non_negative(owner, min_grip_depth=self.min_grip_depth)
        if self.edge_margin is not None:
            require_non_negative(owner, edge_margin=self.edge_margin)
        if self.max_contact_incline is not None:
            # a vertical component of a unit normal: in (0, 1]
            require_positive(owner, max_contact_incline=self.max_contact_incline)
            require_probability(owner, max_contact_incline=self.max_contact_incline)
        if not (isinstance(self.min_contact_alignment, (int, float))
                and 0.0 <= self.min_contact_alignment < 1.0):
            raise InvalidConfig(f"{owner}.min_contact_alignment must lie in [0, 1), "
                                f"got {self.min_contact_alignment!r}")
        if isinstance(self.depth_steps, bool) or not isinstance(self.depth_steps, int) \
                or not 0 <= self.depth_steps <= 8:
            raise InvalidConfig(f"{owner}.depth_steps must be an integer in [0, 8], got {self.depth_steps!r}")
        if not isinstance(self.hand, HandGeometry):
            raise InvalidConfig(f"{owner}.hand must be a HandGeometry")
        require_non_negative(owner, preshape_clearance=self.preshape_clearance)
        if self.rim_grip is not None:
            require_positive(owner, rim_grip=self.rim_grip)
        if self.rim_grip is not None and not self.check_feasibility:
            raise InvalidConfig(f"{owner}: rim_grip needs check_feasibility (the checks decide "
                                "which rim grasps the hand can do)")
        if self.embrace_width is not None:
            require_positive(owner, embrace_width=self.embrace_width)
            if self.embrace_width < self.gripper_max_width:
                raise InvalidConfig(f"{owner}.embrace_width ({self.embrace_width}) below "
                                    f"gripper_max_width ({self.gripper_max_width}) would do nothing")
            if not self.check_feasibility:
                raise InvalidConfig(f"{owner}: embrace_width needs check_feasibility (the checks "
                                    "decide whether the fingertips reach the object)")
        for name in ("box_to_table", "tip_guard", "fallback", "check_feasibility",
                     "centroid_grasp", "rim_pair_outside"):
            if not isinstance(getattr(self, name), bool):
                raise InvalidConfig(f"{owner}.{name} must be true or false")
        if self.centroid_grasp:
            if not self.check_feasibility:
                raise InvalidConfig(f"{owner}: centroid_grasp needs check_feasibility (the "
                                    "baseline's grasp is only kept where the checks pass it)")
            if self.rim_grip is None:
                raise InvalidConfig(f"{owner}: centroid_grasp needs rim_grip (the cavity depth "
                                    "that makes an object hollow); or set centroid_grasp=False")
        from .feasibility import MASS_CENTRES

        if self.mass_centre not in MASS_CENTRES:
            raise InvalidConfig(f"{owner}.mass_centre must be one of {MASS_CENTRES}, got "
                                f"{self.mass_centre!r}")
        if self.grip_friction is not None:
            require_positive(owner, grip_friction=self.grip_friction)
            if not self.check_feasibility:
                raise InvalidConfig(f"{owner}: grip_friction needs check_feasibility (the checks "
                                    "predict the contacts whose pads' tilt it weighs)")
        if self.low_grip is not None:
            require_positive(owner, low_grip=self.low_grip)
            if not self.check_feasibility:
                raise InvalidConfig(f"{owner}: low_grip needs check_feasibility (the checks decide "
                                    "which fingertip grasps the hand can do)")
