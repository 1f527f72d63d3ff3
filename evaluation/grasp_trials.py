"""Grasp trials of Sect. 8.3 of the Naive Bayes paper, in simulation.

The protocol: 21 household objects, each put on the table in 6 orientations 60
degrees apart (126 trials per planner). In each trial the robot looks at the
table, finds the object (``perception.detect_objects``, robot points removed),
plans (one of :data:`PLANNERS`), checks the ranked grasps for reach in turn (IK of
the whole sequence before the arm moves, :meth:`SimulatedRobot.check_reachable`,
with the hand also rolled half a turn) and executes the first reachable one
(pre-grasp, approach, close, lift, carry to the place pose, release). After a
failure it looks again (over the camera's whole image when the object is no longer
where it stood: a slipped grasp drops it elsewhere) and replans without the grasps
that failed, up to ``max_attempts`` attempts (closed loop); success at the first
attempt and within the attempts are reported separately. An object the planner
refuses before any motion (no feasible grasp: too wide or too flat for the hand;
nothing reachable) is reported as such, with the reason, not as an execution
failure.

A trial succeeds when the object was lifted, carried to the place pose without
falling from the hand and set down there (it rests within ``set_down_tolerance``
of where the hand put it): the paper's "carries the object to the placing pose to
see if the object slips". An object that turns in the hand but stays in it (a
bowl taken by its rim swings) is carried on; the set-down decides
(:class:`graspling.sim.robot.RobotConfig` ``hold_tolerance`` sets a stricter
limit). The hand puts the object down with a guarded move that stops when the
table takes its weight. The centroid-top baseline gets the same perception, the same reach
checks, both rolls of the hand and the same retries; the hand checks' verdict on
its grasp is recorded (``baseline_check`` in each attempt) but it is executed
anyway, so the baseline stays the trivial planner it is. The planners run on the
same objects, orientations and seeds.

Every outcome is written to the Working Memory (``memory.WorkingMemory.record_grasp``)
with the grasp, the object and the reason of any failure.
"""

from __future__ import annotations

import csv
import dataclasses
import logging
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from graspling.config import StageConfig, require_non_negative, require_positive
from graspling.errors import GrasplingError, InvalidConfig, InvalidInput
from graspling.grasping import (AntipodalConfig, GraspConfig, GraspPlan, ObjectModel,
                                check_grasp, centroid_top_grasp, plan_antipodal, plan_grasps)
from graspling.sim.robot import RobotConfig

from .parallel import child_seeds

log = logging.getLogger(__name__)

#: The planners a trial can run: the bounding-box heuristics with the hand checks
#: (``GraspTrialsConfig.grasp``, :meth:`GraspConfig.for_jaco` by default), the same
#: planner with the paper's literal settings (``GraspConfig()``), the centroid-top
#: baseline and the antipodal sampler.
PLANNERS = ("heuristic", "paper", "centroid_top", "antipodal", "lmlda")
BASELINE = "centroid_top"

#: Object groups for the report, by a word of the category (the first that matches).
OBJECT_GROUPS: tuple[tuple[str, str], ...] = (
    ("plate", "flat objects"), ("book", "flat objects"), ("remote", "flat objects"),
    ("mug", "containers"), ("cup", "containers"), ("bowl", "containers"),
    ("pitcher", "containers"),
    ("box", "boxes"), ("soap", "boxes"), ("block", "boxes"),
    ("bottle", "cylinders"), ("can", "cylinders"), ("chips", "cylinders"), ("jar", "cylinders"),
    ("glue", "cylinders"), ("marker", "cylinders"), ("tube", "cylinders"),
    ("fruit", "fruit"), ("apple", "fruit"), ("orange", "fruit"), ("pear", "fruit"),
    ("lemon", "fruit"), ("banana", "fruit"), ("peach", "fruit"), ("plum", "fruit"),
    ("strawberry", "fruit"), ("ball", "fruit"),
    ("clamp", "tools"), ("hammer", "tools"), ("screwdriver", "tools"), ("scissors", "tools"),
    ("spoon", "tools"), ("knife", "tools"), ("fork", "tools"), ("stapler", "tools"),
    ("drill", "tools"),
)


def object_group(category: str) -> str:
    """The report's group of a category (``"other"`` when no word matches)."""
    name = category.lower()
    return next((group for word, group in OBJECT_GROUPS if word in name), "other")

#: 21 objects of ``../shared/data/meshes/ocrtoc`` a JACO hand could hold in life:
#: each has one side under the hand's 12 cm opening, weighs well under the arm's
#: 1.6 kg payload, and stands stably on the table. Left out: the books, book
#: holders, large clear boxes, the dish rack, the pitcher and the power drill
#: (too large or too heavy for a three-finger grasp), cutlery, screwdrivers,
#: scissors and thin markers lying flat (under 2 cm tall: the fingers would hit
#: the table), and duplicates of the chosen kinds.
OCRTOC_SELECTION = (
    "plastic_apple", "plastic_orange", "plastic_pear", "plastic_lemon", "plastic_banana",
    "cleanser", "conditioner", "repellent", "potato_chip_1", "green_bowl", "mug", "blue_cup",
    "blue_tea_box", "orion_pie", "pudding_box", "suger_1", "glue_2", "soap", "large_marker",
    "round_plate_1", "remote_controller_1",
)

#: 21 other OCRTOC objects of the same five groups, none of them in
#: :data:`OCRTOC_SELECTION` (other fruit, bottles, bowls, cups, boxes, a marker, a
#: plate, a remote): the development selection, for choosing settings on objects
#: like the test set's without looking at the test set (``selection="dev"``).
OCRTOC_DEV_SELECTION = (
    "plastic_peach", "plastic_plum", "plastic_strawberry", "bleach_cleanser", "potato_chip_2",
    "glue_1", "suger_2", "black_marker", "bowl", "green_cup", "gelatin_box", "poker_1",
    "remote_controller_2", "round_plate_2", "shampoo", "yellow_bowl", "orange_cup", "lipton_tea",
    "magic_clean", "pink_tea_box", "sugar_box",
)

#: 21 further OCRTOC objects, in neither selection above, of the kinds those leave
#: out and a YCB-like set holds: clamps, hammers, screwdrivers, scissors, a spoon,
#: markers and tubes lying flat, a stapler, a pen holder, a soap dish, a cracker box,
#: with a bowl, a cup, a bottle, a jar and a chips can beside them. Harder than the
#: other two (low, long, uneven objects): a second development set, so that a
#: setting chosen on ``"dev"`` is seen to hold on kinds it was not chosen on
#: (``selection="extra"``). The order is the trials' (each object's seed follows it).
OCRTOC_EXTRA_SELECTION = (
    "blue_marker", "blue_moon", "correction_fluid", "cracker_box", "doraemon_bowl",
    "flat_screwdriver", "medium_clamp", "mini_claw_hammer_1", "pen_container_1",
    "potato_chip_3", "scissors", "soap_dish", "spoon", "stapler_1", "suger_3", "yellow_cup",
    "red_marker", "toothpaste_1", "phillips_screwdriver", "small_clamp", "two_color_hammer",
)

#: The 8 OCRTOC objects in none of the selections above of kinds a YCB-like set holds
#: and a three-finger hand may take: a pitcher, a power drill, a large and an
#: extra-large clamp, a small marker, a stapler, a knife and a fork (the rest are
#: books, plates, holders and clear boxes, too flat or too wide). Kept out of every
#: setting's choice: a check, beside the test selection, on kinds the development
#: sets have few of (``selection="others"``).
OCRTOC_OTHER_SELECTION = (
    "pitcher", "power_drill", "large_clamp", "extra_large_clamp", "small_marker", "stapler_2",
    "knife", "fork",
)

#: The named selections of the OCRTOC meshes.
OCRTOC_SELECTIONS = {"test": OCRTOC_SELECTION, "dev": OCRTOC_DEV_SELECTION,
                     "extra": OCRTOC_EXTRA_SELECTION, "others": OCRTOC_OTHER_SELECTION}

#: Trial outcomes that are not one of the robot's execution failures.
NOT_DETECTED = "not_detected"
NO_GRASP = "no_grasp_planned"
NOT_SET_DOWN = "not_set_down"
#: the planners that plan with ``GraspTrialsConfig.grasp`` and its checks
CHECKED_PLANNERS = ("heuristic", "lmlda")


@dataclass(frozen=True)
class GraspTrialsConfig(StageConfig):
    """The protocol of Sect. 8.3 and the scene it runs in.

    ``object_xy`` is where each object is put (m, world; the arm's base at the
    origin facing +x); ``place_xy`` where the robot carries it; the place height is
    the grasp height (Sect. 7: the end-effector's height at the grasp is kept as the
    height for placing). ``set_down_tolerance`` bounds how far from where the hand
    released it the object may come to rest (a set-down without slipping).
    ``min_cluster_points`` lowers perception's minimum cluster size (in 1 cm voxels)
    so that thin and small objects (a marker, a 3 cm toy brick: under 20 voxels
    seen) are detected; the planner still needs ``grasp.min_points`` points. ``grasp`` is the planner's
    configuration, :meth:`graspling.grasping.GraspConfig.for_jaco` by default.
    """

    n_objects: int = 21
    orientations: int = 6
    yaw_step_deg: float = 60.0
    object_xy: tuple[float, float] = (0.45, 0.0)
    place_xy: tuple[float, float] = (0.35, -0.30)
    lift_height: float = 0.15
    set_down_tolerance: float = 0.05
    baseline: bool = True
    min_cluster_points: int = 10
    #: perception's clustering method (:class:`graspling.perception.ClusteringConfig`)
    segmentation: str = "euclidean"
    #: which named selection of the OCRTOC meshes (``"test"``, ``"dev"``, ``"extra"`` or
    #: ``"others"``,
    #: :func:`select_objects`); other libraries ignore it
    selection: str = "test"
    detection_radius: float = 0.15
    #: after an executed grasp failed, an object not seen again within
    #: ``detection_radius`` of ``object_xy`` is looked for in the camera's whole image
    #: (a slipped or dropped object lies where it fell, not where it stood), and the
    #: detected object nearest ``object_xy`` is taken, wherever it is
    search_after_failure: bool = True
    #: the robot looks at the table within this distance (m) of ``object_xy`` only:
    #: the camera renders that window of its image (0: the whole image)
    view_half_size: float = 0.25
    #: the ranked grasps are checked for reach (IK of the whole sequence, before the
    #: arm moves) in turn, up to this many; the first reachable one is executed
    max_ranked_grasps: int = 8
    #: attempts per trial: after a failure the robot looks again and replans
    #: without the grasps that failed (closed loop); success at the first attempt
    #: and within all attempts are reported separately
    max_attempts: int = 3
    #: after a grasp of the heuristic planner slipped, the next attempts count on
    #: at most this share of the friction its pads needed
    #: (:attr:`graspling.grasping.Grasp.friction_demand`, a bound on the coefficient the
    #: slip revealed): ``GraspConfig.grip_friction`` is lowered to it, so grasps that
    #: need as much are tried last. Half: the demand is predicted on the seen points,
    #: and a bowl's rim that the view cuts short makes squeezes of it look easier than
    #: they are. A slip of a grasp whose pads faced the palm (no demand), or of one
    #: the checks did not predict contacts for, changes nothing. The first attempts
    #: are the same whatever its value. 0 or None: replan as before the slip
    slip_friction_factor: float | None = 0.5
    #: planners run in every trial (see :data:`PLANNERS`)
    planners: tuple[str, ...] = ("heuristic", "paper", "centroid_top", "antipodal")
    #: a grasp out of reach is tried again with the hand rolled half a turn about its
    #: approach (:meth:`graspling.grasping.Grasp.turned`: same grasp point, same closing line)
    turned_hand: bool = True
    thumbnail_size: tuple[int, int] = (200, 150)
    jobs: int = 1
    grasp: GraspConfig = field(default_factory=GraspConfig.for_jaco)
    antipodal: AntipodalConfig = field(default_factory=AntipodalConfig)
    #: the simulated robot of every trial (its speeds, hand and arm settings); every
    #: trial starts from a reset, so the robot never parks after a grasp whatever
    #: ``return_to_park`` says
    robot: RobotConfig = field(default_factory=RobotConfig)
    #: the ``lmlda`` planner's experience: an ``experience.npz`` of ``graspling
    #: lmlda-eval`` (the robot's own grasps on other objects), from which it learns its
    #: grasp choice; it ranks the heuristic's checked grasps by it, overruling the
    #: heuristic's first only by more than ``LMLDAEvalConfig.switch_margin``
    lmlda_experience: str = ""

    def validate(self) -> None:
        owner = type(self).__name__
        planners = tuple(self.planners)
        if not planners or any(p not in PLANNERS for p in planners) or len(set(planners)) != len(planners):
            raise InvalidConfig(f"{owner}.planners must be distinct names from {PLANNERS}, "
                                f"got {self.planners!r}")
        if isinstance(self.jobs, bool) or not isinstance(self.jobs, int) or self.jobs == 0:
            raise InvalidConfig(f"{owner}.jobs must be a non-zero integer (-1: all cores), got {self.jobs!r}")
        for name in ("n_objects", "orientations", "min_cluster_points", "max_ranked_grasps",
                     "max_attempts"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise InvalidConfig(f"{owner}.{name} must be a positive integer, got {value!r}")
        from graspling.perception.clustering import METHODS

        if self.selection not in OCRTOC_SELECTIONS:
            raise InvalidConfig(f"{owner}.selection must be one of {tuple(OCRTOC_SELECTIONS)}, "
                                f"got {self.selection!r}")
        if self.segmentation not in METHODS:
            raise InvalidConfig(f"{owner}.segmentation must be one of {METHODS}, got {self.segmentation!r}")
        require_positive(owner, lift_height=self.lift_height,
                         set_down_tolerance=self.set_down_tolerance,
                         detection_radius=self.detection_radius)
        require_non_negative(owner, yaw_step_deg=self.yaw_step_deg,
                             view_half_size=self.view_half_size)
        for name in ("object_xy", "place_xy", "thumbnail_size"):
            value = getattr(self, name)
            if len(value) != 2 or not all(math.isfinite(float(v)) for v in value):
                raise InvalidConfig(f"{owner}.{name} needs two finite numbers, got {value!r}")
        if min(self.thumbnail_size) < 16:
            raise InvalidConfig(f"{owner}.thumbnail_size is too small: {self.thumbnail_size}")
        if self.slip_friction_factor is not None:
            require_non_negative(owner, slip_friction_factor=self.slip_friction_factor)
            if self.slip_friction_factor > 1.0:
                raise InvalidConfig(f"{owner}.slip_friction_factor must be at most 1 (a slip "
                                    f"shows the friction is below the demand), got "
                                    f"{self.slip_friction_factor!r}")
        for name in ("turned_hand", "search_after_failure"):
            if not isinstance(getattr(self, name), bool):
                raise InvalidConfig(f"{owner}.{name} must be true or false")
        if not isinstance(self.grasp, GraspConfig):
            raise InvalidConfig(f"{owner}.grasp must be a GraspConfig")
        if not isinstance(self.antipodal, AntipodalConfig):
            raise InvalidConfig(f"{owner}.antipodal must be an AntipodalConfig")
        if not isinstance(self.robot, RobotConfig):
            raise InvalidConfig(f"{owner}.robot must be a RobotConfig")
        if "lmlda" in planners and not self.lmlda_experience:
            raise InvalidConfig(f"{owner}: the lmlda planner needs lmlda_experience, the "
                                "experience.npz of a graspling lmlda-eval run to learn from")

    @property
    def run_planners(self) -> tuple[str, ...]:
        """The planners to run: ``planners``, without the baseline when ``baseline`` is off."""
        return tuple(p for p in self.planners if self.baseline or p != BASELINE)


@dataclass(frozen=True, eq=False)
class TrialResult:
    """One trial (up to ``max_attempts`` grasp attempts) on one object in one
    orientation by one planner. ``success`` is success within the attempts,
    ``first_success`` at the first one; ``attempts`` lists every attempt's outcome.
    ``cannot_take`` marks a trial the planner refused before any motion (no
    feasible or reachable grasp), with the reason in ``message``."""

    object: str
    category: str
    orientation: int
    yaw_deg: float
    planner: str
    success: bool
    stage: str
    failure: str | None
    message: str
    chosen_strategy: str | None = None
    strategy: str | None = None
    width: float | None = None
    candidates: int = 0
    grasp_rank: int = 0
    points: int = 0
    plan_reason: str | None = None
    planning_ms: float = 0.0
    simulated_s: float = 0.0
    wall_s: float = 0.0
    grasp: dict | None = None
    object_frame: dict | None = None
    group: str = "other"
    first_success: bool = False
    n_attempts: int = 0
    cannot_take: bool = False
    sensed_grip: str | None = None
    attempts: tuple = ()
    image: np.ndarray | None = field(default=None, repr=False)

    CSV_FIELDS = ("object", "category", "group", "orientation", "yaw_deg", "planner", "success",
                  "first_success", "n_attempts", "cannot_take", "stage", "failure",
                  "first_failure", "chosen_strategy", "strategy", "width", "candidates",
                  "grasp_rank", "points", "planning_ms", "simulated_s", "wall_s", "sensed_grip",
                  "plan_reason", "message", "first_message")

    @property
    def first_failure(self) -> str | None:
        """Why the first attempt failed (None when it succeeded): the headline rate is
        the first attempt's, while ``failure`` is the trial's last outcome."""
        if self.first_success:
            return None
        return self.attempts[0].get("failure") if self.attempts else self.failure

    @property
    def first_message(self) -> str:
        """The first attempt's message ("" when it succeeded)."""
        if self.first_success:
            return ""
        return self.attempts[0].get("message", "") if self.attempts else self.message

    def row(self) -> dict[str, Any]:
        return {name: getattr(self, name) for name in self.CSV_FIELDS}

    def memory_record(self) -> dict[str, Any]:
        """The Working Memory's grasp record: the grasp, the object, the outcome."""
        record = {k: v for k, v in self.row().items() if v is not None}
        record["success"] = bool(self.success)
        if self.grasp is not None:
            record["grasp"] = self.grasp
        if self.object_frame is not None:
            record["object_frame"] = self.object_frame
        return record


# -- objects ------------------------------------------------------------------
def select_objects(library, n: int = 21, selection: str = "test") -> list:
    """The trial objects of a library.

    For the OCRTOC meshes, the named ``selection``: ``"test"``
    (:data:`OCRTOC_SELECTION`), ``"dev"`` (:data:`OCRTOC_DEV_SELECTION`) or
    ``"extra"`` (:data:`OCRTOC_EXTRA_SELECTION`) or ``"others"``
    (:data:`OCRTOC_OTHER_SELECTION`, 8 objects);
    otherwise ``n`` objects taken round-robin over the categories (first instances of
    every category, then second instances, ...), so that the set is as varied as the
    library allows. A library with fewer objects gives all of them.
    """
    if selection not in OCRTOC_SELECTIONS:
        raise InvalidConfig(f"selection must be one of {tuple(OCRTOC_SELECTIONS)}, got {selection!r}")
    names = [spec.name for spec in library]
    if all(name in names for name in OCRTOC_SELECTION):
        chosen = OCRTOC_SELECTIONS[selection]
        missing = [name for name in chosen if name not in names]
        if missing:
            raise InvalidInput(f"the OCRTOC library lacks the {selection!r} selection's {missing}")
        return [library[name] for name in chosen[:n]]
    by_category: dict[str, list] = {}
    for spec in library:
        by_category.setdefault(spec.category, []).append(spec)
    chosen = []
    depth = 0
    while len(chosen) < min(n, len(names)):
        for specs in by_category.values():
            if depth < len(specs) and len(chosen) < n:
                chosen.append(specs[depth])
        depth += 1
    return chosen


# -- perception in the world frame ----------------------------------------------
@dataclass(frozen=True, eq=False)
class SeenObject:
    """One detected object: its candidate in the camera frame (what the descriptors
    see, the sensor at the origin) and its points and centroid in the world frame."""

    candidate: Any
    points: np.ndarray
    centroid: np.ndarray


def detect_in_world(frame, robot_body: int, min_cluster_points: int = 20,
                    method: str = "euclidean"):
    """Detected objects and the table plane in the world frame, from one RGB-D frame.

    Runs the detection chain in the camera frame with the robot's own pixels
    removed (``C_robot``). Returns ``(objects, plane)``; raises the perception
    errors (``NoTableFound``, ``EmptyCloud``) when there is no table to be seen.
    """
    from graspling.perception import ClusteringConfig, DetectionConfig, TablePlane, detect_objects

    T = np.asarray(frame.T_world_camera, dtype=np.float64)
    R, t = T[:3, :3], T[:3, 3]
    convex = None
    if method == "convex":
        from graspling.perception.convex import ConvexSegmentationConfig

        # the same smallest object as the Euclidean clusters (a 3 cm brick)
        convex = ConvexSegmentationConfig(min_segment_points=min_cluster_points)
    detection = DetectionConfig(clustering=ClusteringConfig(min_size=min_cluster_points, method=method),
                                convex=convex)
    robot_mask = np.asarray(frame.segmentation).reshape(-1) == robot_body
    scene = detect_objects(frame.cloud, detection, up=R.T @ np.array([0.0, 0.0, 1.0]),
                           robot=robot_mask)
    normal = R @ scene.plane.normal
    plane = TablePlane(normal, scene.plane.offset - float(normal @ t))
    objects = [SeenObject(c, c.points @ R.T + t, R @ c.centroid + t) for c in scene.objects]
    return objects, plane


def observe_seen(frame, robot_body: int, near_xy, config: GraspTrialsConfig,
                 radius: float | None = None):
    """The detected object nearest ``near_xy`` within ``radius`` (default
    ``config.detection_radius``; ``math.inf``: wherever it is) as a
    :class:`SeenObject`, and the table plane: ``(seen, plane)``, or ``(None, reason)``
    when there is none."""
    radius = config.detection_radius if radius is None else float(radius)
    try:
        objects, plane = detect_in_world(frame, robot_body, config.min_cluster_points,
                                         config.segmentation)
    except GrasplingError as exc:
        return None, f"detection failed: {type(exc).__name__}: {exc}"
    best, best_distance = None, radius
    for seen in objects:
        distance = float(np.linalg.norm(seen.centroid[:2] - np.asarray(near_xy, float)))
        if distance < best_distance:
            best, best_distance = seen, distance
    if best is None:
        where = "anywhere in view" if math.isinf(radius) else f"within {radius} m of"
        near = tuple(round(float(v), 3) for v in near_xy)
        return None, f"no object detected {where} {near} ({len(objects)} elsewhere)"
    return best, plane


def set_down_miss(world, placed, target_xy, config: GraspTrialsConfig) -> float | None:
    """How far from ``target_xy`` a released object came to rest (m), or None when it
    rests within ``set_down_tolerance`` of it on the table (a set-down without slipping)."""
    final = np.asarray(world.object_pose(placed)[:3, 3])
    miss = float(np.linalg.norm(final[:2] - np.asarray(target_xy, dtype=np.float64)))
    return None if miss <= config.set_down_tolerance and final[2] >= -0.02 else miss


# -- the moment of lifting --------------------------------------------------------
class LiftWatcher:
    """A step hook on the world that renders a thumbnail the first time the watched
    object has risen ``rise`` above where it rested (the moment of lifting)."""

    def __init__(self, world, rise: float, size, look_at_xy) -> None:
        self.world = world
        self.rise = rise
        self.size = (int(size[0]), int(size[1]))
        self.body: int | None = None
        self.z0 = 0.0
        self.image: np.ndarray | None = None
        x, y = (float(v) for v in look_at_xy)
        self._eye, self._target = (x + 0.35, y - 0.55, 0.45), (x - 0.02, y, 0.10)
        world.add_step_hook(self)

    def watch(self, body: int) -> None:
        """Watch a new target from where it rests now."""
        self.body = body
        self.z0 = self._z()
        self.image = None

    def _z(self) -> float:
        return float(self.world.object_pose(self.body)[2, 3])

    def __call__(self, count: int) -> None:
        if (self.image is None and self.body is not None and count % 8 == 0
                and self._z() - self.z0 >= self.rise):
            self.image = self.render()

    def render(self) -> np.ndarray:
        return self.world.render_view(self._eye, self._target, self.size)


# -- one trial --------------------------------------------------------------------
def plan_for(planner: str, points, plane, config: GraspTrialsConfig, seed: int = 0,
             cpu: list | None = None, cloud=None, chooser=None,
             failed: Sequence = ()) -> tuple[GraspPlan, float]:
    """The plan of ``planner`` for one observed object and the milliseconds it took
    (wall; the CPU milliseconds are appended to ``cpu`` when given). The ``lmlda``
    planner also needs a ``chooser`` (:class:`graspling.evaluation.lmlda_eval.GraspChooser`)
    and the object's ``cloud`` (its look: the spin images it ranks by); it ranks the
    grasps not among ``failed`` (the trial's grasps that failed before), against the
    first of them, and leaves the failed ones last."""
    start, start_cpu = time.perf_counter(), time.process_time()
    if planner == "heuristic":
        plan = plan_grasps(points, plane, arm_base=(0.0, 0.0, 0.0), config=config.grasp)
    elif planner == "lmlda":
        if chooser is None:
            raise InvalidInput("the lmlda planner needs a chooser (lmlda_eval.train_chooser)")
        plan = plan_grasps(points, plane, arm_base=(0.0, 0.0, 0.0), config=config.grasp)
        if plan.grasps and cloud is not None:
            plan = _lmlda_ranked(plan, cloud, chooser, failed)
    elif planner == "paper":
        plan = plan_grasps(points, plane, arm_base=(0.0, 0.0, 0.0), config=GraspConfig())
    elif planner == "antipodal":
        plan = plan_antipodal(points, plane, arm_base=(0.0, 0.0, 0.0),
                              config=config.antipodal.replace(seed=int(seed) % (2 ** 31)))
    elif planner == BASELINE:
        plan = centroid_top_grasp(points, plane, arm_base=(0.0, 0.0, 0.0), config=config.grasp)
    else:
        raise InvalidInput(f"unknown planner {planner!r}; known: {PLANNERS}")
    if cpu is not None:
        cpu.append((time.process_time() - start_cpu) * 1e3)
    return plan, (time.perf_counter() - start) * 1e3


def _lmlda_ranked(plan: GraspPlan, cloud, chooser, failed: Sequence = ()) -> GraspPlan:
    """``plan`` in the order LM-LDA's grasp choice gives it for this look, the grasps
    in ``failed`` left last (the chooser's margin is measured from the first grasp
    not among them, the one the heuristic would try); the heuristic's order when the
    look has no spin image to judge by."""
    from graspling.errors import EmptyCloud, EmptyView
    from graspling.perception import DescriptorConfig, compute_spin_images

    done = [any(_same_grasp(g, f) for f in failed) for g in plan.grasps]
    fresh = [g for g, gone in zip(plan.grasps, done) if not gone]
    if not fresh:
        return plan
    tried = [g for g, gone in zip(plan.grasps, done) if gone]
    try:
        spin = compute_spin_images(cloud, DescriptorConfig()).spin_images
        ranked = chooser.rank(dataclasses.replace(plan, grasps=tuple(fresh)), spin)
    except (EmptyCloud, EmptyView) as exc:
        log.info("lmlda: heuristic order kept (%s)", exc)
        return plan
    return dataclasses.replace(ranked, grasps=ranked.grasps + tuple(tried))


def baseline_verdict(plan: GraspPlan, points, plane, config: GraspConfig) -> str | None:
    """What the hand checks say of the baseline's grasp (None: feasible). The
    baseline executes it anyway; the verdict is recorded to show what the checks
    would have predicted."""
    from graspling.grasping.frame import as_table_normal

    if not plan.grasps or plan.object_frame is None:
        return None
    frame = plan.object_frame
    local = (np.asarray(points, float) - frame.origin) @ frame.rotation
    normal, offset = as_table_normal(plane)
    table = None if offset is None else float(-offset - normal @ frame.origin)
    verdict = check_grasp(plan.grasps[0], ObjectModel(frame, local, table, config.hand, normals=False),
                          table_margin=config.table_margin)
    return None if verdict.ok else f"{verdict.reason}: {verdict.message}"


def execute_first_reachable(robot, grasps: Sequence, target_xy, centre, lift_height: float,
                            object_id: int | None = None, check_reach: bool = True):
    """Execute the first of ``grasps`` whose whole sequence the arm can reach.

    Each grasp is first checked without moving (:meth:`SimulatedRobot.check_reachable`:
    IK of pre-grasp, grasp, lift, carry, place and retreat, and the straight-line
    paths); the first reachable one is executed. The object's centre, not the grasp
    point, goes to ``target_xy``: the hand puts the grasp point down at the target
    plus the grasp's offset from ``centre``. Returns ``(index, grasp, place,
    outcome)``; ``outcome`` is None (and ``index`` -1) when no grasp is reachable,
    with the reasons in ``place``.
    """
    if not grasps:
        raise InvalidInput("no grasp to execute")
    target_xy = np.asarray(target_xy, dtype=np.float64)
    centre = np.asarray(centre, dtype=np.float64)
    reasons = []
    for index, grasp in enumerate(grasps):
        place = np.append(target_xy + (grasp.position[:2] - centre[:2]), grasp.position[2])
        if check_reach:
            why = robot.check_reachable(grasp, place_position=place, lift_height=lift_height)
            if why is not None:
                reasons.append(why)
                continue
        outcome = robot.execute_grasp(grasp, place_position=place, lift_height=lift_height,
                                      object_id=object_id)
        return index, grasp, place, outcome
    return -1, None, reasons, None


def _same_grasp(a, b, tolerance: float = 0.02, in_object: bool = True) -> bool:
    """Whether two grasps hold the same point of the object along the same line
    (either roll). Compared in each grasp's own object frame when both have one
    (``in_object``): a failed grasp moves the object, and the next look sees it
    elsewhere, while the same grasp of it (a bottle's neck from above) would fail
    the same way. The frame is the box's, whose horizontal axes a turned object can
    flip, so a grasp is also the same as its mirror through the box's vertical
    axis. ``in_object=False`` compares the world poses: the same grasp where the
    object lies now."""
    if a.strategy != b.strategy:
        return False
    pa, pb = (np.asarray(g.position, float) for g in (a, b))
    axes = [(np.asarray(g.approach, float), np.asarray(g.closing, float)) for g in (a, b)]
    flips = [np.ones(3)]
    if in_object and a.object_frame is not None and b.object_frame is not None:
        frames = (a.object_frame, b.object_frame)
        pa, pb = (f.rotation.T @ (p - f.origin) for f, p in zip(frames, (pa, pb)))
        axes = [(f.rotation.T @ ap, f.rotation.T @ cl) for f, (ap, cl) in zip(frames, axes)]
        flips.append(np.array([-1.0, -1.0, 1.0]))
    (approach_a, closing_a), (approach_b, closing_b) = axes
    for flip in flips:
        if (float(np.linalg.norm(pa - flip * pb)) < tolerance
                and abs(float(np.dot(closing_a, flip * closing_b))) > 0.9
                and float(np.dot(approach_a, flip * approach_b)) > 0.9):
            return True
    return False


def view_window(world, config: GraspTrialsConfig, near_xy, height: float = 0.35):
    """The camera's image window that sees the table within ``view_half_size`` of
    ``near_xy`` up to ``height`` (None: the whole image)."""
    from graspling.sim.camera import region_window

    if config.view_half_size <= 0:
        return None
    h = config.view_half_size
    x, y = (float(v) for v in near_xy)
    corners = np.array([[x + dx, y + dy, z] for dx in (-h, h) for dy in (-h, h) for z in (0.0, height)])
    return region_window(world.camera.config, world.camera.T_world_camera, corners, margin=0.0,
                         min_margin_px=0)


def _attempt(world, robot, planner: str, config: GraspTrialsConfig, placed, near_xy,
             failed: list, seed: int, chooser=None) -> dict[str, Any]:
    """One look, plan and grasp attempt; the grasps in ``failed`` are left out. After
    a failed grasp (``failed`` not empty) an object no longer near ``near_xy`` is
    looked for in the whole image (``config.search_after_failure``)."""
    frame = robot.observe(view_window(world, config, near_xy))
    seen, plane = observe_seen(frame, robot.body, near_xy, config)
    if seen is None and failed and config.search_after_failure:
        seen, plane = observe_seen(robot.observe(None), robot.body, near_xy, config,
                                   radius=math.inf)
    if seen is None:
        return dict(stage="perception", failure=NOT_DETECTED, message=plane, cannot_take=False)
    points = seen.points
    cpu: list[float] = []
    plan, planning_ms = plan_for(planner, points, plane, config, seed, cpu,
                                 cloud=seen.candidate.cloud, chooser=chooser, failed=failed)
    out: dict[str, Any] = dict(
        chosen_strategy=None if plan.chosen_strategy is None else plan.chosen_strategy.value,
        candidates=len(plan.grasps), points=len(points), plan_reason=plan.reason,
        planning_ms=planning_ms, planning_cpu_ms=cpu[0],
        object_frame=None if plan.object_frame is None else plan.object_frame.to_dict())
    if not plan.grasps:
        return dict(out, stage="planning", failure=NO_GRASP, message=plan.reason or "",
                    cannot_take=True)
    if planner == BASELINE:
        out["baseline_check"] = baseline_verdict(plan, points, plane, config.grasp)
    ranked = [(rank, g) for rank, g in enumerate(plan.grasps)
              if not any(_same_grasp(g, f) for f in failed)][:config.max_ranked_grasps]
    if not ranked:
        # every grasp of the object is one that failed (a small object has few): those
        # not tried where the object lies now, the failure may have been the
        # situation's (the object has moved)
        ranked = [(rank, g) for rank, g in enumerate(plan.grasps)
                  if not any(_same_grasp(g, f, in_object=False) for f in failed)
                  ][:config.max_ranked_grasps]
    if not ranked:
        return dict(out, stage="planning", failure=NO_GRASP, cannot_take=True,
                    message="every planned grasp has failed before")
    attempts = [(rank, hand) for rank, grasp in ranked
                for hand in ((grasp, grasp.turned()) if config.turned_hand else (grasp,))]
    centre = np.asarray(world.object_pose(placed)[:3, 3])
    target = np.asarray(config.place_xy, dtype=np.float64)
    # the arm first moves (only now that there is a grasp to try) to the ready pose
    # above the table: a joint-space motion straight from the park pose to a side
    # pre-grasp could sweep through the object
    robot.go_ready()
    tried, grasp, place, outcome = execute_first_reachable(
        robot, [hand for _, hand in attempts], target, centre, config.lift_height,
        object_id=placed.body_id)
    if outcome is None:
        from graspling.sim.robot import FailureReason

        return dict(out, stage="planning", failure=FailureReason.UNREACHABLE.value, cannot_take=True,
                    message=f"none of {len(attempts)} grasps is within reach: {place[0]}")
    out.update(strategy=grasp.strategy.value, width=float(grasp.width), grasp_rank=attempts[tried][0],
               grasp=grasp.to_dict(), grasp_object=grasp,
               simulated_s=float(sum(outcome.timings.values())), sensed_grip=outcome.sensed_grip,
               grip_firmed=outcome.grip_firmed, cannot_take=False)
    success, failure, stage, message = (outcome.success, outcome.failure and outcome.failure.value,
                                        outcome.stage.value, outcome.message)
    if success:
        # set down where the hand put it, without slipping on the way
        miss = set_down_miss(world, placed, target, config)
        if miss is not None:
            success, failure, stage = False, NOT_SET_DOWN, "release"
            message = f"released, but came to rest {miss:.3f} m from where it was put down"
    return dict(out, success=success, failure=failure, stage=stage, message=message)


def _after_slip(current: GraspTrialsConfig, config: GraspTrialsConfig, planner: str,
                record: dict) -> GraspTrialsConfig:
    """The trial's configuration after an executed attempt ``record``: when its grasp
    slipped and ``config.slip_friction_factor`` is set (not 0), the heuristic counts on no
    more than that share of the friction the grasp needed (the ``lmlda`` planner's
    own order would undo the ranking it changes)."""
    from graspling.sim.robot import FailureReason

    factor = config.slip_friction_factor
    if (not factor or planner != "heuristic"
            or record.get("failure") != FailureReason.SLIPPED.value):
        return current
    bound = factor * float(record["grasp_object"].friction_demand)
    if not (math.isfinite(bound) and bound > 0.0):
        # its pads faced the palm (0), or no checks predicted its contacts (NaN): the
        # slip says nothing of friction
        return current
    counted = current.grasp.grip_friction
    return current.replace(grasp=current.grasp.replace(
        grip_friction=bound if counted is None else min(counted, bound)))


def run_trial(world, robot, watcher: LiftWatcher, spec, orientation: int, planner: str,
              config: GraspTrialsConfig, seed: int, chooser=None) -> TrialResult:
    """Place ``spec`` in its ``orientation``; look, plan with ``planner``, execute; after
    a failure look again and replan without the failed grasps, up to
    ``config.max_attempts`` attempts (closed loop).

    ``robot`` is a :class:`graspling.sim.robot.SimulatedRobot` in ``world``; ``watcher``
    a :class:`LiftWatcher` on it."""
    wall = time.perf_counter()
    yaw_deg = orientation * config.yaw_step_deg
    base = dict(object=spec.name, category=spec.category, group=object_group(spec.category),
                orientation=orientation, yaw_deg=yaw_deg, planner=planner)
    world.reset()
    # the same camera noise for every planner in this orientation, whatever ran before
    world.reseed(seed)
    # the arm waits parked out of the camera's view while the object is put down
    robot.reset(observe=False, step=False)
    placed = world.add_object(spec, xy=config.object_xy, yaw=math.radians(yaw_deg), seed=seed)
    watcher.watch(placed.body_id)
    near = np.asarray(config.object_xy, dtype=np.float64)
    failed: list = []
    records: list[dict[str, Any]] = []
    trial_config = config
    for attempt in range(config.max_attempts):
        if attempt:
            # look again: the arm leaves the camera's view; the object may have moved
            robot.park()
            position = np.asarray(world.object_pose(placed)[:3, 3])
            if position[2] < -0.05:
                break                       # it fell off the table: nothing left to grasp
            watcher.watch(placed.body_id)
        record = _attempt(world, robot, planner, trial_config, placed, near, failed, seed,
                          chooser)
        if planner in CHECKED_PLANNERS:
            record["grip_friction"] = trial_config.grasp.grip_friction
        records.append(record)
        if record.get("success"):
            break
        if record.get("grasp_object") is not None:
            failed.append(record["grasp_object"])
            trial_config = _after_slip(trial_config, config, planner, record)
        if record.get("cannot_take") or record.get("failure") == NOT_DETECTED:
            break                           # nothing new to try
    last = records[-1]
    executed = [r for r in records if r.get("grasp_object") is not None]
    if not last.get("success") and last.get("failure") == NOT_DETECTED and executed:
        # a failed grasp moved the object out of sight: the trial failed as that grasp did
        last = executed[-1]
    keys = ("chosen_strategy", "strategy", "width", "candidates", "grasp_rank", "points",
            "plan_reason", "planning_ms", "grasp", "object_frame", "sensed_grip")
    fields = {k: last[k] for k in keys if k in last}
    summary = tuple({k: v for k, v in r.items() if k not in ("grasp_object", "object_frame")}
                    for r in records)
    image = watcher.image if watcher.image is not None else watcher.render()
    return TrialResult(**base, **fields, success=bool(last.get("success", False)),
                       first_success=bool(records[0].get("success", False)),
                       n_attempts=sum(1 for r in records if r.get("grasp_object") is not None),
                       cannot_take=bool(records[0].get("cannot_take", False)) and len(records) == 1,
                       stage=last["stage"], failure=last.get("failure"), message=last.get("message", ""),
                       simulated_s=float(sum(r.get("simulated_s", 0.0) for r in records)),
                       wall_s=time.perf_counter() - wall, attempts=summary, image=image)


def _fresh_world_trial(spec, orientation: int, planner: str, config: GraspTrialsConfig,
                       seed: int, trial_seed: int, chooser=None) -> TrialResult:
    """One trial in a world and robot made for it: the physics engine keeps state that
    resetting the robot and removing the last trial's object leave behind (after a
    failed grasp of the bowl and the park that followed it, the next trial's motion
    changed), so a trial in a shared world depended on the trials before it."""
    from graspling.sim.robot import SimulatedRobot
    from graspling.sim.world import TabletopWorld, WorldConfig

    # pairs in a fixed order, as every trial figure since they were ordered was measured
    with TabletopWorld(WorldConfig(seed=seed, deterministic_pairs=True)) as world:
        watcher = LiftWatcher(world, 0.5 * config.lift_height, config.thumbnail_size,
                              config.object_xy)
        # every trial starts from a reset, so the robot need not park after a grasp
        robot = SimulatedRobot(world, config=dataclasses.replace(config.robot,
                                                                 return_to_park=False))
        try:
            return run_trial(world, robot, watcher, spec, orientation, planner, config,
                             trial_seed, chooser)
        finally:
            robot.close()


def run_object_trials(spec, config: GraspTrialsConfig, seed: int,
                      planners: Sequence[str], chooser=None) -> list[TrialResult]:
    """All orientations of one object with every planner, each trial in a world of its
    own (``chooser``: the ``lmlda`` planner's grasp choice)."""
    results = []
    for orientation, trial_seed in enumerate(child_seeds(seed, config.orientations)):
        for planner in planners:
            try:
                result = _fresh_world_trial(spec, orientation, planner, config, seed, trial_seed,
                                            chooser)
            except GrasplingError as exc:
                # e.g. the object does not settle: the trial cannot start
                result = TrialResult(object=spec.name, category=spec.category,
                                     group=object_group(spec.category), orientation=orientation,
                                     yaw_deg=orientation * config.yaw_step_deg, planner=planner,
                                     success=False, stage="setup", failure=type(exc).__name__,
                                     message=str(exc))
            log.info("%s #%d %s: %s %s", spec.name, orientation, planner,
                     "success" if result.success else "failure", result.failure or "")
            results.append(result)
    return results


# -- the whole run -------------------------------------------------------------------
def run_grasp_trials(library, config: GraspTrialsConfig | None = None, seed: int = 0,
                     memory=None, progress: bool = False,
                     partial_path: str | Path | None = None,
                     scheduler: str | None = None, chooser=None) -> list[TrialResult]:
    """Run the protocol on the objects of ``library`` (see :func:`select_objects`).

    ``memory`` is a :class:`graspling.memory.WorkingMemory` (or None): every trial outcome is
    recorded there. Objects run in parallel (:func:`graspling.evaluation.parallel.run_jobs`:
    ``config.jobs`` local processes, or the Dask scheduler at ``scheduler``), each in
    its own world, so the result does not depend on the number of jobs.
    ``partial_path``: each object's results are appended there (JSON lines) as they
    arrive, so an interrupted run keeps what it did. ``chooser`` is the ``lmlda``
    planner's grasp choice (:func:`graspling.evaluation.lmlda_eval.train_chooser` of
    ``config.lmlda_experience``), needed when that planner runs.
    """
    from .parallel import run_jobs

    config = config or GraspTrialsConfig()
    specs = select_objects(library, config.n_objects, config.selection)
    if not specs:
        raise InvalidInput("the object library is empty")
    planners = config.run_planners
    if "lmlda" in planners and chooser is None:
        raise InvalidInput("the lmlda planner needs its chooser: "
                           "lmlda_eval.train_chooser(experience_from_npz(config.lmlda_experience))")
    results: list[TrialResult] = []

    def arrived(index: int, object_results: list[TrialResult]) -> None:
        if partial_path is not None:
            import json

            with open(partial_path, "a") as handle:
                for row in to_jsonable_results(object_results):
                    handle.write(json.dumps(row, default=str) + "\n")
        if memory is not None:
            for result in object_results:
                memory.record_grasp(result.memory_record(), sync=False)

    chunks = run_jobs(run_object_trials,
                      [(spec, config, seed + index, planners, chooser)
                       for index, spec in enumerate(specs)],
                      jobs=config.jobs, scheduler=scheduler, progress=progress, desc="grasp trials",
                      unit="object", on_result=arrived)
    for object_results in chunks:
        results.extend(object_results)
    return results


def _rate(items: Iterable[TrialResult]) -> dict[str, Any]:
    items = list(items)
    successes = sum(r.success for r in items)
    first = sum(r.first_success for r in items)
    return {"trials": len(items), "successes": successes,
            "success_rate": successes / len(items) if items else None,
            "first_attempt_successes": first,
            "first_attempt_rate": first / len(items) if items else None}


def summarise(results: Sequence[TrialResult], planner: str = "heuristic") -> dict[str, Any]:
    """``trials``, ``successes``, ``success_rate`` (within all attempts),
    ``first_attempt_rate`` and the breakdowns of one planner: per object, group,
    category, strategy and failure reason (the trials' last outcomes; the first
    attempts' in ``per_first_attempt_failure_reason``); the trials refused before any motion
    (``cannot_take``, with their reasons); how often the hand's own sense of the
    grip agreed with the outcome."""
    mine = [r for r in results if r.planner == planner]
    summary = _rate(mine)
    summary["per_object"] = {name: _rate(r for r in mine if r.object == name)
                             for name in dict.fromkeys(r.object for r in mine)}
    summary["per_group"] = {name: _rate(r for r in mine if r.group == name)
                            for name in sorted({r.group for r in mine})}
    summary["per_category"] = {name: _rate(r for r in mine if r.category == name)
                               for name in sorted({r.category for r in mine})}
    summary["per_strategy"] = {name: _rate(r for r in mine if (r.strategy or "none") == name)
                               for name in sorted({r.strategy or "none" for r in mine})}
    summary["per_chosen_strategy"] = {
        name: _rate(r for r in mine if (r.chosen_strategy or "none") == name)
        for name in sorted({r.chosen_strategy or "none" for r in mine})}
    failures: dict[str, int] = {}
    first_failures: dict[str, int] = {}
    attempt_failures: dict[str, int] = {}
    for r in mine:
        if not r.success:
            failures[r.failure or "unknown"] = failures.get(r.failure or "unknown", 0) + 1
        if not r.first_success:
            first = r.first_failure or "unknown"
            first_failures[first] = first_failures.get(first, 0) + 1
        for a in r.attempts:
            if not a.get("success") and a.get("failure"):
                attempt_failures[a["failure"]] = attempt_failures.get(a["failure"], 0) + 1
    summary["per_failure_reason"] = dict(sorted(failures.items()))
    summary["per_first_attempt_failure_reason"] = dict(sorted(first_failures.items()))
    summary["per_attempt_failure_reason"] = dict(sorted(attempt_failures.items()))
    summary["cannot_take"] = [{"object": r.object, "orientation": r.orientation, "reason": r.message}
                              for r in mine if r.cannot_take]
    summary["attempts_executed"] = sum(r.n_attempts for r in mine)
    sensed = [(a.get("sensed_grip"), a.get("success"), a.get("failure")) for r in mine
              for a in r.attempts if a.get("sensed_grip") is not None]
    agree = sum((s == "held") == bool(ok or failure == NOT_SET_DOWN) for s, ok, failure in sensed)
    summary["sensed_grip_agreement"] = {"attempts": len(sensed), "agree": agree}
    firmed = [a.get("success") for r in mine for a in r.attempts if a.get("grip_firmed")]
    summary["grip_reflex"] = {"attempts": len(firmed), "succeeded": sum(map(bool, firmed))}
    summary["objects_grasped_at_least_once"] = sum(
        v["successes"] > 0 for v in summary["per_object"].values())
    for key in ("planning_ms", "planning_cpu_ms"):
        times = [a.get(key) for r in mine for a in r.attempts if a.get(key) is not None]
        summary[f"{key}_median"] = float(np.median(times)) if times else None
        summary[f"{key}_max"] = float(np.max(times)) if times else None
    return summary


def write_csv(path: str | Path, results: Sequence[TrialResult]) -> Path:
    path = Path(path)
    with open(path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=TrialResult.CSV_FIELDS)
        writer.writeheader()
        for result in results:
            row = result.row()
            for key in ("width", "planning_ms", "simulated_s", "wall_s"):
                if row[key] is not None:
                    row[key] = f"{row[key]:.4f}"
            writer.writerow(row)
    return path


def contact_sheet(path: str | Path, results: Sequence[TrialResult], planner: str,
                  columns: int | None = None) -> Path:
    """One thumbnail per trial (rows: objects, columns: orientations), each framed
    green for a success and red for a failure, labelled with the strategy or the
    failure reason."""
    import cv2

    mine = [r for r in results if r.planner == planner]
    if not mine:
        raise InvalidInput(f"no trials of planner {planner!r} for a contact sheet")
    objects = list(dict.fromkeys(r.object for r in mine))
    columns = columns or max(r.orientation for r in mine) + 1
    sample = next((r.image for r in mine if r.image is not None), None)
    h, w = (150, 200) if sample is None else sample.shape[:2]
    label_w, border = 150, 4
    sheet = np.full((len(objects) * (h + border) + 40, max(label_w + columns * (w + border), 640), 3),
                    255, np.uint8)
    cv2.putText(sheet, f"{planner}: {sum(r.first_success for r in mine)}/{len(mine)} at the first "
                       f"attempt, {sum(r.success for r in mine)}/{len(mine)} within the attempts",
                (8, 26), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 2, cv2.LINE_AA)
    for result in mine:
        row, col = objects.index(result.object), result.orientation
        y0, x0 = 40 + row * (h + border), label_w + col * (w + border)
        image = result.image if result.image is not None else np.full((h, w, 3), 200, np.uint8)
        colour = (40, 170, 40) if result.success else (210, 40, 40)
        tile = image.copy()
        cv2.rectangle(tile, (0, 0), (w - 1, h - 1), colour, 4)
        text = result.strategy or "-"
        if result.success:
            text += " ok" if result.first_success else f" ok at {result.n_attempts}"
        else:
            text += f" {'cannot take' if result.cannot_take else result.failure}"
        cv2.putText(tile, f"{int(result.yaw_deg)} deg", (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.4,
                    (0, 0, 0), 1, cv2.LINE_AA)
        cv2.putText(tile, text[:30], (6, h - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.4, colour, 1, cv2.LINE_AA)
        sheet[y0:y0 + h, x0:x0 + w] = tile
        if col == 0:
            cv2.putText(sheet, result.object[:18], (6, y0 + h // 2), cv2.FONT_HERSHEY_SIMPLEX, 0.45,
                        (0, 0, 0), 1, cv2.LINE_AA)
    path = Path(path)
    cv2.imwrite(str(path), cv2.cvtColor(sheet, cv2.COLOR_RGB2BGR))
    return path


def success_plot(path: str | Path, summaries: dict[str, dict]) -> Path:
    """Bar chart of the success rate per object, one bar per planner: within all
    attempts (the bar) and at the first attempt (the black tick on it)."""
    from .reporting import pyplot

    plt = pyplot()
    names = list(next(iter(summaries.values()))["per_object"])
    fig, ax = plt.subplots(figsize=(max(8, 0.55 * len(names)), 4.8))
    width = 0.8 / len(summaries)
    for k, (planner, summary) in enumerate(summaries.items()):
        per_object = [summary["per_object"].get(n, {}) for n in names]
        rates = [o.get("success_rate") or 0.0 for o in per_object]
        firsts = [o.get("first_attempt_rate") or 0.0 for o in per_object]
        x = np.arange(len(names)) + k * width - 0.4 + width / 2
        ax.bar(x, rates, width, label=f"{planner} ({summary['first_attempt_rate']:.0%} "
                                       f"first, {summary['success_rate']:.0%} within)")
        ax.hlines(firsts, x - width / 2, x + width / 2, colors="k", linewidth=1.2)
    ax.set_xticks(np.arange(len(names)))
    ax.set_xticklabels(names, rotation=60, ha="right", fontsize=8)
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("success rate over orientations\n(black: first attempt)")
    # above the axes: inside, it hides the bars of the last objects
    ax.legend(loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=len(summaries), fontsize=8,
              frameon=False)
    ax.set_title("Grasp trials (Sect. 8.3)", pad=22)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def to_jsonable_results(results: Sequence[TrialResult]) -> list[dict[str, Any]]:
    return [{k: v for k, v in dataclasses.asdict(r).items() if k != "image"} for r in results]


def object_records(specs) -> list[dict[str, Any]]:
    """Name, category, group, mass, centre of mass (object frame, m above the bottom
    centre; :func:`graspling.sim.objects.body_mass_centre`) and friction of each trial
    object, with where the mass and friction came from (``spec.metadata["physics"]``
    for folder objects)."""
    from graspling.sim.objects import body_mass_centre

    out = []
    for spec in specs:
        physics = dict(spec.metadata.get("physics", {})) if spec.metadata else {}
        physics.setdefault("mass_source", spec.source)
        physics.setdefault("friction_source", spec.source)
        out.append({"name": spec.name, "category": spec.category, "group": object_group(spec.category),
                    "mass_kg": float(spec.mass), "centre_of_mass_m": body_mass_centre(spec),
                    "friction": float(spec.friction), **{
                        k: v for k, v in physics.items() if k not in ("mass", "friction")}})
    return out
