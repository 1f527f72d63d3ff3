"""A second planner: antipodal grasps sampled on the cloud.

The sampler follows the idea of GPD-style antipodal samplers (ten Pas et al.) in
its simplest form: estimate the cloud's normals, draw points, pair each with the
points that lie along its normal on the far side of the object within the hand's
opening and whose own normal points the other way (both contacts inside the
friction cone of ``friction`` about the line joining them), and turn each pair
into a grasp: closing along the line between the contacts, approaching from above
as steeply as that line allows (perpendicular to it, in the vertical plane
through it), the grasp point at the pair's midpoint. Every grasp then goes
through the same feasibility check as the heuristic planner's candidates
(:func:`graspling.grasping.feasibility.check_grasp`) and is ranked by the same
quality terms.

>>> import numpy as np
>>> from graspling.perception.synthetic import box_surface
>>> plan = plan_antipodal(box_surface((0.06, 0.06, 0.12), xy=(0.45, 0.0)), [0, 0, 1])
>>> bool(plan), plan.best.strategy.value
(True, 'antipodal')
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from graspling.config import StageConfig, require_positive
from graspling.errors import InvalidConfig, InvalidInput
from .config import GraspConfig
from .feasibility import ObjectModel, check_grasps
from .frame import quaternion_from_matrix
from .types import Grasp, GraspPlan, GraspStrategy


@dataclass(frozen=True)
class AntipodalConfig(StageConfig):
    """Settings of the antipodal sampler.

    ``samples`` first contacts are drawn; ``friction`` is the friction coefficient
    assumed for the friction cones (half-angle ``atan(friction)``); ``normal_k``
    neighbours estimate a normal; ``max_grasps`` feasible grasps are kept;
    ``seed`` makes the draw repeatable. Contacts are drawn from the cloud thinned
    to ``voxel`` cells; each pair's grasp is also tried moved back along its
    approach by ``depth_offsets`` (the fingertips curl forward as they close), and at
    most ``max_checks`` grasps are checked. The hand, the pre-grasp distance, the table
    margin and the quality weights come from ``grasp`` (a :class:`GraspConfig`).
    With ``complete_far_side``, a drawn contact with no observed partner is paired
    with the point where the line along its normal leaves the object's occupancy
    (the camera sees one side of an object; the grid holds what lies below what it
    saw), as if the far side were parallel.
    """

    samples: int = 150
    friction: float = 0.5
    normal_k: int = 12
    max_grasps: int = 30
    max_checks: int = 60
    voxel: float = 0.005
    depth_offsets: tuple[float, ...] = (0.0, 0.015, 0.03)
    seed: int = 0
    complete_far_side: bool = True
    grasp: GraspConfig = field(default_factory=GraspConfig.for_jaco)

    def validate(self) -> None:
        owner = type(self).__name__
        require_positive(owner, friction=self.friction)
        require_positive(owner, voxel=self.voxel)
        if not self.depth_offsets or not all(0 <= float(d) < 0.2 for d in self.depth_offsets):
            raise InvalidConfig(f"{owner}.depth_offsets must be offsets in [0, 0.2) m, "
                                f"got {self.depth_offsets!r}")
        for name in ("samples", "normal_k", "max_grasps", "max_checks"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise InvalidConfig(f"{owner}.{name} must be a positive integer, got {value!r}")
        if self.normal_k < 3:
            raise InvalidConfig(f"{owner}.normal_k must be at least 3, got {self.normal_k}")
        if not isinstance(self.grasp, GraspConfig):
            raise InvalidConfig(f"{owner}.grasp must be a GraspConfig")
        if not isinstance(self.complete_far_side, bool):
            raise InvalidConfig(f"{owner}.complete_far_side must be true or false")


def _normals(local: np.ndarray, tree, k: int) -> np.ndarray:
    """Unit normals (sign arbitrary): least-variance axis of the ``k`` nearest points."""
    k = min(k, len(local))
    _, neighbours = tree.query(local, k=k)
    patches = local[neighbours]
    centred = patches - patches.mean(axis=1, keepdims=True)
    _, vectors = np.linalg.eigh(np.einsum("nki,nkj->nij", centred, centred))
    return vectors[:, :, 0]


def _grasp_from_pair(a: np.ndarray, b: np.ndarray, frame, config: GraspConfig,
                     up: np.ndarray) -> Grasp | None:
    """The grasp closing along ``a -> b`` (object coordinates), approaching from above."""
    line = b - a
    width = float(np.linalg.norm(line))
    closing = line / width
    # the approach: perpendicular to the closing line, as steeply down as it allows
    down = -up - (-up @ closing) * closing
    norm = float(np.linalg.norm(down))
    if norm < 1e-6:
        return None            # a vertical closing line: no approach from above
    approach = down / norm
    centre = (a + b) / 2.0
    rotation = frame.rotation
    approach_w = rotation @ approach
    closing_w = rotation @ closing
    gripper = np.column_stack([np.cross(closing_w, approach_w), closing_w, approach_w])
    q = quaternion_from_matrix(gripper)
    position = rotation @ centre + frame.origin
    return Grasp(strategy=GraspStrategy.ANTIPODAL, position=position, orientation=q, width=width,
                 pre_grasp_position=position - config.pre_grasp_distance * approach_w,
                 pre_grasp_orientation=q.copy(), object_frame=frame, approach=approach_w,
                 closing=closing_w)


def _far_side(model, start: np.ndarray, normal: np.ndarray, opening: float) -> np.ndarray | None:
    """Where a line from the observed contact ``start`` through the object along its
    normal leaves the object's occupancy (the seen surface and what lies below it,
    :class:`ObjectModel`): the far contact of a pair whose far side the camera did
    not see. None when the line never enters the object or leaves it beyond
    ``opening``."""
    step = 0.5 * model.voxel
    offsets = np.arange(step, opening + model.hand.finger_half_thickness, step)
    for direction in (-normal, normal):
        line = start[None, :] + offsets[:, None] * direction[None, :]
        inside = model.occupied(line)
        # the grid is dilated by the finger's half thickness: the line is inside it
        # from the start; it must run a finger's thickness inside to be in the object
        if not inside[:int(np.ceil(2 * model.hand.finger_half_thickness / step))].all():
            continue
        out = np.flatnonzero(~inside)
        if len(out) == 0:
            return None
        # the last point inside less the dilation is the surface
        end = offsets[out[0]] - step - model.hand.finger_half_thickness
        return start + end * direction if end > 0 else None
    return None


def _pair_grasps(pairs, frame, config: GraspConfig, up, antipodal: AntipodalConfig, counts):
    """Grasps of the contact pairs, each at its midpoint and moved back along its approach."""
    for a, b in pairs:
        grasp = _grasp_from_pair(a, b, frame, config, up)
        if grasp is None:
            counts["vertical_closing_line"] = counts.get("vertical_closing_line", 0) + 1
            continue
        for offset in antipodal.depth_offsets:
            if offset == 0:
                yield grasp, 0.0
                continue
            shift = -float(offset) * grasp.approach
            yield replace(grasp, position=grasp.position + shift,
                          pre_grasp_position=grasp.pre_grasp_position + shift), abs(float(offset))


def plan_antipodal(points, table_plane=(0.0, 0.0, 1.0), arm_base=(0.0, 0.0, 0.0),
                   config: AntipodalConfig | None = None) -> GraspPlan:
    """Sample antipodal contact pairs on the cloud and return the feasible grasps, best first.

    Same inputs and outputs as :func:`graspling.grasping.plan_grasps`; the grasps'
    strategy is ``antipodal``. An empty plan carries the reason (too few points,
    a degenerate cloud, no antipodal pair within the opening, or every pair
    infeasible with the reasons counted).
    """
    from scipy.spatial import cKDTree

    from .planner import (_mass_centre, _no_grasp_reason, _prepare, _rims, _table_height,
                          _with_score, friction_demands)

    config = AntipodalConfig() if config is None else config
    if not isinstance(config, AntipodalConfig):
        raise InvalidInput(f"config must be an AntipodalConfig, got {type(config).__name__}")
    grasp_config = config.grasp
    grasp_config, frame, local, reason = _prepare(points, table_plane, arm_base, grasp_config)
    if reason is not None:
        return GraspPlan((), frame, None, reason)
    if len(local) < config.normal_k:
        return GraspPlan((), frame, None, f"too few points for normals: {len(local)} "
                                          f"< normal_k {config.normal_k}")
    # contacts are drawn from the cloud thinned to one point per voxel
    keys = np.floor(local / config.voxel).astype(np.int64)
    _, keep = np.unique(keys, axis=0, return_index=True)
    thin = local[np.sort(keep)]
    if len(thin) < config.normal_k:
        thin = local
    tree = cKDTree(thin)
    normals = _normals(thin, tree, config.normal_k)
    rng = np.random.default_rng(config.seed)
    model = ObjectModel(frame, local, _table_height(frame, local, table_plane), grasp_config.hand,
                        mass_centre=_mass_centre(grasp_config, _rims(frame, local, grasp_config)))
    opening = min(grasp_config.gripper_max_width, grasp_config.hand.max_opening)
    cone = np.cos(np.arctan(config.friction))
    up = np.array([0.0, 0.0, 1.0])
    first = rng.choice(len(thin), size=min(config.samples, len(thin)), replace=False)
    shortest = max(grasp_config.min_width, 2 * grasp_config.hand.finger_half_thickness)
    pairs = []
    for i in first:
        n = normals[i]
        if abs(n[2]) > 0.9:
            continue                       # a top face: no pair below it a hand can close on
        # partners within the hand's opening, the line to them inside both friction
        # cones (normals' signs are arbitrary: their lines must align with it)
        near = np.asarray(tree.query_ball_point(thin[i], opening), dtype=np.int64)
        line = thin[near] - thin[i]
        length = np.linalg.norm(line, axis=1)
        ok = length > shortest
        near, line, length = near[ok], line[ok], length[ok]
        direction = line / np.maximum(length, 1e-12)[:, None]
        inside = ((np.abs(direction @ n) >= cone)
                  & (np.abs(np.einsum("ij,ij->i", normals[near], direction)) >= cone))
        if inside.any():
            j = near[np.flatnonzero(inside)[int(rng.integers(inside.sum()))]]
            pairs.append((thin[i], thin[int(j)]))
        elif config.complete_far_side:
            # the far side unseen (a single view sees half a can): its contact where
            # the normal's line leaves the object
            far = _far_side(model, thin[i], n, opening)
            if far is not None and float(np.linalg.norm(far - thin[i])) > shortest:
                pairs.append((thin[i], far))
    if not pairs:
        return GraspPlan((), frame, None,
                         f"no antipodal pair within the hand's {opening:.3f} m opening among "
                         f"{len(first)} sampled points (friction cone {config.friction})")
    weights = np.asarray(grasp_config.quality_weights, float)
    weights = weights / weights.sum()
    counts: dict[str, int] = {}
    messages: dict[str, str] = {}
    kept: list[tuple[float, Grasp]] = []
    seen: set = set()
    tried: list[tuple[Grasp, float]] = []
    for grasp, moved in _pair_grasps(pairs, frame, grasp_config, up, config, counts):
        key = (tuple(np.round(grasp.position / 0.005).astype(int)),
               tuple(np.round(np.abs(grasp.closing) * 10).astype(int)))
        if key in seen:
            continue
        seen.add(key)
        if len(tried) >= config.max_checks:
            break
        tried.append((grasp, moved))
    verdicts = check_grasps([grasp for grasp, _ in tried], model,
                            table_margin=grasp_config.table_margin,
                            min_contact_alignment=grasp_config.min_contact_alignment)
    feasible = [(grasp, verdict) for (grasp, _), verdict in zip(tried, verdicts) if verdict.ok]
    demands = iter(friction_demands([g for g, _ in feasible], [v for _, v in feasible],
                                    grasp_config.hand).tolist())
    for (grasp, moved), verdict in zip(tried, verdicts):
        if not verdict.ok:
            counts[verdict.reason] = counts.get(verdict.reason, 0) + 1
            messages.setdefault(verdict.reason, f"antipodal: {verdict.message}")
            continue
        quality = float(weights @ [verdict.antipodal, verdict.centred, verdict.clearance])
        # as for the heuristic's depths: the contacts on the pads (the pair's midpoint)
        # first; a grasp moved back, whose fingertips only reach the contacts, when
        # that is infeasible (the clearance term alone would prefer it)
        quality -= grasp_config.depth_penalty * moved
        kept.append((quality, _with_score(grasp, quality, next(demands))))
    rejected = {GraspStrategy.ANTIPODAL.value: counts}
    if not kept:
        return GraspPlan((), frame, GraspStrategy.ANTIPODAL,
                         _no_grasp_reason(grasp_config, rejected, messages), rejected, messages)
    kept.sort(key=lambda item: -item[0])
    grasps = tuple(g for _, g in kept[:config.max_grasps])
    return GraspPlan(grasps, frame, GraspStrategy.ANTIPODAL, None, rejected, messages)
