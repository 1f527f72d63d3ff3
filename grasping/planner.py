"""The grasp planner: object cloud in, ranked world-frame grasps out (Sect. 7).

>>> import numpy as np
>>> from graspling.grasping import plan_grasps
>>> rng = np.random.default_rng(0)
>>> can = np.column_stack([0.5 + 0.033 * np.cos(t := rng.uniform(0, 2 * np.pi, 2000)),
...                        0.033 * np.sin(t), rng.uniform(0.0, 0.12, 2000)])
>>> plan = plan_grasps(can, table_plane=[0, 0, 1])
>>> plan.chosen_strategy.value, round(plan.best.width, 3)
('top', 0.066)
"""

from __future__ import annotations

import dataclasses
import logging
import math

import numpy as np

from graspling.errors import CloudError, GraspPlanningError, InvalidInput
from .config import GraspConfig
from .frame import as_table_normal, object_frame, quaternion_from_matrix
from .strategies import (FALLBACK_ORDER, GEOMETRY, palm_fit, rim_candidates, select_strategy,
                         selection_margin, strategy_axes, strategy_candidates)
from .types import Grasp, GraspPlan, GraspStrategy, ObjectFrame

logger = logging.getLogger(__name__)

#: Coordinates beyond this (metres) are not a tabletop: refuse them before they
#: overflow the covariance.
MAX_COORDINATE = 1.0e4

_AXIS_NAMES = "xyz"

#: A fingertip grasp stops this far (m) above the table margin, so that rounding
#: cannot put the fingers' lowest surface into it.
_TOUCH_DOWN = 1e-4


def _as_object_points(points) -> np.ndarray:
    raw = getattr(points, "points", points)
    array = np.asarray(raw)
    if array.dtype == object or not np.issubdtype(array.dtype, np.number):
        raise CloudError(f"object points must be numeric, got dtype {array.dtype}")
    if array.ndim != 2 or array.shape[1] != 3:
        raise CloudError(f"object points must have shape (N, 3), got {array.shape}")
    array = np.asarray(array, dtype=np.float64)
    finite = np.all(np.isfinite(array), axis=1)
    if not finite.all():
        logger.debug("dropping %d non-finite object points", int((~finite).sum()))
        array = array[finite]
    if len(array) and float(np.abs(array).max()) > MAX_COORDINATE:
        raise CloudError(f"object points lie beyond {MAX_COORDINATE:g} m from the origin; "
                         "are they in metres?")
    return array


def _as_base(arm_base) -> np.ndarray:
    base = np.asarray(arm_base, dtype=np.float64).reshape(-1)
    if base.shape != (3,) or not np.all(np.isfinite(base)):
        raise InvalidInput(f"arm_base must be a finite 3-vector, got {arm_base!r}")
    return base


def _prepare(points, table_plane, arm_base, config):
    config = GraspConfig() if config is None else config
    if not isinstance(config, GraspConfig):
        raise InvalidInput(f"config must be a GraspConfig, got {type(config).__name__}")
    array = _as_object_points(points)
    normal, offset = as_table_normal(table_plane)
    base = _as_base(arm_base)
    if len(array) < config.min_points:
        return config, None, None, (f"too few points: {len(array)} finite points, "
                                    f"need at least {config.min_points}")
    frame, local = object_frame(array, normal, offset, base, config.box_to_table, config.box_axis)
    thin = [f"{_AXIS_NAMES[i]} = {frame.extent[i]:.4f} m"
            for i in range(3) if frame.extent[i] < config.min_extent]
    if thin:
        kind = "flat" if len(thin) == 1 and frame.extent[2] < config.min_extent else "line or point"
        return config, frame, None, (f"degenerate cloud ({kind}): box side(s) {', '.join(thin)} "
                                     f"below min_extent {config.min_extent} m")
    return config, frame, local, None


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    # np.cross is general (broadcasting, axis handling) and ten times slower for two 3-vectors
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def _world_grasp(strategy: GraspStrategy, frame: ObjectFrame, local_position: np.ndarray,
                 approach_local, closing_local, width: float, score: float,
                 config: GraspConfig) -> Grasp:
    return _world_grasps(strategy, frame, np.reshape(local_position, (1, 3)), approach_local,
                         closing_local, [width], [score], config)[0]


def _world_grasps(strategy: GraspStrategy, frame: ObjectFrame, local_positions: np.ndarray,
                  approach_local, closing_local, widths, scores, config: GraspConfig,
                  preshape: float = 0.0) -> list[Grasp]:
    """World-frame grasps of one strategy at ``local_positions`` ``(K, 3)`` (object
    frame): they share one orientation, computed once."""
    rotation = frame.rotation
    approach = rotation @ np.asarray(approach_local, dtype=np.float64)
    closing = rotation @ np.asarray(closing_local, dtype=np.float64)
    gripper = np.empty((3, 3))
    gripper[:, 0] = _cross(closing, approach)
    gripper[:, 1] = closing
    gripper[:, 2] = approach
    quaternion = quaternion_from_matrix(gripper)
    local_positions = np.asarray(local_positions, dtype=np.float64).reshape(-1, 3)
    # one product per row, as a single grasp's: a (K, 3) @ (3, 3) product sums in
    # another order and moves the poses by an ulp
    turn = frame.T_world_object[:3, :3]
    positions = np.array([turn @ local for local in local_positions]).reshape(-1, 3) + frame.origin
    pre_grasps = positions - config.pre_grasp_distance * approach
    return [Grasp(strategy=strategy, position=position, orientation=quaternion.copy(),
                  width=float(width), pre_grasp_position=pre_grasp,
                  pre_grasp_orientation=quaternion.copy(), score=float(score),
                  object_frame=frame, approach=approach.copy(), closing=closing.copy(),
                  preshape=float(preshape))
            for position, pre_grasp, width, score in zip(positions, pre_grasps, widths, scores,
                                                         strict=True)]


def plan_grasps(points, table_plane=(0.0, 0.0, 1.0), arm_base=(0.0, 0.0, 0.0),
                config: GraspConfig | None = None) -> GraspPlan:
    """Plan ranked grasps for one object with the heuristics of Sect. 7.

    Parameters
    ----------
    points
        The object's points, ``(N, 3)`` in the world frame (or a
        :class:`graspling.perception.PointCloud` / :class:`graspling.perception.ObjectCandidate`).
        Non-finite rows are dropped.
    table_plane
        A :class:`graspling.perception.TablePlane` (its offset lets the box reach down to the
        table) or the table's normal as a 3-vector.
    arm_base
        World position of the arm's base: the object's x axis points away from it.
    config
        :class:`GraspConfig`; the paper's values by default.

    Returns
    -------
    GraspPlan
        Grasps best first, all of one strategy: the one chosen by Algorithm 1, or,
        when it has no valid candidate, the first in :data:`FALLBACK_ORDER` that
        has. Empty, with ``reason`` set, for too few points, a degenerate cloud or
        an object too wide for the gripper in every strategy.

    Raises
    ------
    CloudError
        Points of the wrong shape or type, a zero or non-finite normal.
    InvalidInput
        A bad ``arm_base`` or ``config``.
    """
    config, frame, local, reason = _prepare(points, table_plane, arm_base, config)
    if reason is not None:
        return GraspPlan((), frame, None, reason)
    chosen = select_strategy(frame.extent)
    order = FALLBACK_ORDER[chosen] if config.fallback else (chosen,)
    if config.check_feasibility:
        return _checked_plan(frame, local, chosen, order, _table_height(frame, local, table_plane),
                             config)
    rejected: dict[str, dict[str, int]] = {}
    for strategy in order:
        candidates = strategy_candidates(strategy, local, frame.extent, config)
        rejected[strategy.value] = dict(candidates.rejected)
        if len(candidates.widths) == 0:
            logger.debug("%s: no valid candidate among %d slices (%s)", strategy.value,
                         candidates.slice_count, candidates.rejected)
            continue
        approach, closing = strategy_axes(strategy, config)
        grasps = tuple(_world_grasps(strategy, frame, candidates.positions, approach, closing,
                                     candidates.widths, candidates.scores, config))
        return GraspPlan(grasps, frame, chosen, None, rejected)
    return GraspPlan((), frame, chosen, _no_grasp_reason(config, rejected, {}), rejected)


def _no_grasp_reason(config: GraspConfig, rejected: dict, messages: dict) -> str:
    summary = "; ".join(
        f"{name}: " + ", ".join(f"{count} {why.replace('_', ' ')}" for why, count in counts.items())
        for name, counts in rejected.items() if counts)
    head = "no feasible grasp" if config.check_feasibility else "no valid grasp candidate"
    text = f"{head} (gripper {config.gripper_max_width} m): {summary or 'no candidates'}"
    if messages:
        # the first message of the most frequent reason says what the hand cannot do
        counts: dict[str, int] = {}
        for per in rejected.values():
            for why, count in per.items():
                counts[why] = counts.get(why, 0) + count
        common = max((why for why in messages), key=lambda why: counts.get(why, 0))
        text += f". E.g. {messages[common]}"
    return text


def _table_height(frame: ObjectFrame, local: np.ndarray, table_plane) -> float | None:
    """The table's height in object coordinates, when the plane's offset is known."""
    normal, offset = as_table_normal(table_plane)
    if offset is None:
        return None
    # world points on the table satisfy n . p = -d; the frame's z is n
    return float(-offset - normal @ frame.origin)


def _depth_variants(strategy: GraspStrategy, candidates, config: GraspConfig):
    """Candidate positions of one strategy, with top grasps also at other depths:
    ``(position, width, score, moved, slice)``, ``slice`` the candidate's number
    (its index into ``candidates``)."""
    top_grasp = strategy is GraspStrategy.TOP
    for slice_, (position, width, score, top) in enumerate(zip(
            candidates.positions, candidates.widths, candidates.scores, candidates.tops)):
        # a top grasp holds the object at least min_grip_depth below its slice's top
        highest = (top - config.min_grip_depth
                   if top_grasp and config.min_grip_depth is not None else np.inf)
        if position[2] <= highest:
            yield position, width, score, 0, slice_
        if not top_grasp or config.depth_steps == 0:
            continue
        for k in range(1, config.depth_steps + 1):
            for sign in (1.0, -1.0):
                moved = position.copy()
                moved[2] = position[2] + sign * k * config.depth_step
                if moved[2] <= highest:
                    yield moved, width, score, k * config.depth_step, slice_


def _checked_plan(frame: ObjectFrame, local: np.ndarray, chosen: GraspStrategy, order,
                  table_height: float | None, config: GraspConfig) -> GraspPlan:
    """Every candidate of every strategy in ``order``, checked; the feasible ones ranked."""
    from .feasibility import FINGER_TABLE, ObjectModel

    quality_ranking = config.ranking == "quality"
    contact_check = config.min_contact_alignment > 0
    # the rim points of a hollow object: its rim grasps, and where its weight lies
    rims = _rims(frame, local, config)
    model = ObjectModel(frame, local, table_height, config.hand,
                        normals=quality_ranking or contact_check,
                        mass_centre=_mass_centre(config, rims))
    rejected: dict[str, dict[str, int]] = {}
    messages: dict[str, str] = {}
    feasible: list[tuple] = []
    for priority, strategy in enumerate(order):
        candidates = strategy_candidates(strategy, local, frame.extent, config)
        counts = dict(candidates.rejected)
        approach, closing = strategy_axes(strategy, config)
        variants = list(_depth_variants(strategy, candidates, config))
        grasps = _world_grasps(strategy, frame, [variant[0] for variant in variants], approach,
                               closing, [variant[1] for variant in variants],
                               [variant[2] for variant in variants], config)
        tried = [(variant[3], variant[2], grasp)
                 for variant, grasp in zip(variants, grasps, strict=True)]
        verdicts = _verdicts([grasp for *_, grasp in tried], model, config, quality_ranking)
        if strategy is GraspStrategy.TOP and config.edge_margin is not None:
            verdicts = _off_the_edge(verdicts, [variant[-1] for variant in variants],
                                     candidates.tops, config.edge_margin)
        if strategy is GraspStrategy.TOP and config.rim_grip is not None:
            hollow = [(0.0, 0.0, grasp) for grasp in _rim_grasps(frame, local, model, approach,
                                                                 closing, config, rims)]
            if (config.centroid_grasp and len(rims)
                    and frame.extent[GEOMETRY[strategy].width_axis] > config.gripper_max_width):
                # a hollow object wider than the open hand: the baseline's grasp, checked,
                # at the depths a top slice is tried at
                hollow += _centroid_variants(strategy, frame, local, approach, closing, config)
            tried += hollow
            verdicts += _verdicts([grasp for *_, grasp in hollow], model, config,
                                  quality_ranking)
        if strategy is GraspStrategy.TOP and config.low_grip is not None:
            # a slice none of whose depths the fingers can close on without meeting
            # the table (a lying marker's body, not its thicker cap) is taken by the
            # fingertips; the rim and centroid grasps appended above are not slices
            taken = np.zeros(len(candidates.widths), bool)
            tabled = np.zeros(len(candidates.widths), bool)
            for variant, verdict in zip(variants, verdicts[:len(variants)], strict=True):
                taken[variant[-1]] |= verdict.ok
                tabled[variant[-1]] |= verdict.reason == FINGER_TABLE
            lows = _low_grasps(frame, candidates, model, approach, closing, config,
                               np.flatnonzero(tabled & ~taken))
            tried += lows
            # a fingertip grasp comes down until its fingers touch the table: the
            # clearance term weighs the risk of an unplanned touch, which it has not
            verdicts += [dataclasses.replace(verdict, clearance=1.0) if verdict.ok else verdict
                         for verdict in _verdicts([grasp for *_, grasp in lows], model, config,
                                                  quality_ranking)]
        for (moved, score, grasp), verdict in zip(tried, verdicts):
            if not verdict.ok:
                counts[verdict.reason] = counts.get(verdict.reason, 0) + 1
                messages.setdefault(verdict.reason, f"{strategy.value}: {verdict.message}")
                continue
            feasible.append((priority, strategy, moved, float(score), grasp, verdict))
        rejected[strategy.value] = counts
    if config.max_contact_incline is not None:
        feasible = _upright_first(feasible, config.max_contact_incline, rejected, messages)
    if not feasible:
        return GraspPlan((), frame, chosen, _no_grasp_reason(config, rejected, messages), rejected,
                         messages)
    # the friction each grasp's pads need at its predicted contacts, kept on the grasp
    demands = friction_demands([entry[4] for entry in feasible],
                               [entry[5] for entry in feasible], config.hand).tolist()
    if quality_ranking:
        weights = np.asarray(config.quality_weights, dtype=np.float64)
        weights = weights / weights.sum()
        bonus = config.strategy_bonus
        if config.strategy_margin > 0:
            bonus *= min(1.0, selection_margin(frame.extent) / config.strategy_margin)
        keyed = []
        for rank, (priority, strategy, moved, score, grasp, verdict) in enumerate(feasible):
            quality = float(weights @ [verdict.antipodal, verdict.centred, verdict.clearance])
            quality += bonus * (strategy is chosen)
            # the paper's depth first; the others are there for when it is infeasible
            quality -= config.depth_penalty * moved
            keyed.append((-quality, rank, _with_score(grasp, quality, demands[rank])))
    else:
        # Algorithm 1's strategy order first, then the paper's ranking within one
        keyed = [(priority * 10.0 - score, rank, _with_score(grasp, score, demands[rank]))
                 for rank, (priority, _, _, score, grasp, _) in enumerate(feasible)]
    # grasps whose pads need more friction than counted on go after all others
    limit = math.inf if config.grip_friction is None else config.grip_friction
    keyed.sort(key=lambda item: (demands[item[1]] > limit, item[0], item[1]))
    return GraspPlan(tuple(g for _, _, g in keyed), frame, chosen, None, rejected, messages)


def _rims(frame: ObjectFrame, local: np.ndarray, config: GraspConfig) -> np.ndarray:
    """The rim points of a hollow object (:func:`rim_candidates` at ``rim_grip``),
    ``(0, 3)`` when ``rim_grip`` is off or no cavity is found."""
    if config.rim_grip is None:
        return np.zeros((0, 3))
    return rim_candidates(local, frame.extent, config, config.rim_depth, config.rim_grip)


def _mass_centre(config: GraspConfig, rims: np.ndarray) -> str:
    """:attr:`GraspConfig.mass_centre`, but the box centre for a hollow object (one
    with ``rims``, :func:`_rims`): its seen columns are walls filled to the rim
    beside a cavity filled to its seen floor, and the near wall's inside is hidden,
    so their centroid leans towards the walls the camera sees, while the walls
    standing all round put the centre of mass near the box's centre."""
    return "box" if len(rims) else config.mass_centre


def friction_demands(grasps, verdicts, hand) -> np.ndarray:
    """The most friction any finger's pad needs at each grasp's predicted contacts
    (:meth:`HandGeometry.friction_demand`, its feasible verdict's contacts brought
    into the gripper frame): ``(len(grasps),)``."""
    if not len(grasps):
        return np.zeros(0)
    rotations = np.stack([grasp.rotation_matrix() for grasp in grasps])           # (G, 3, 3)
    offsets = np.stack([np.asarray(v.contacts) - g.position for g, v in zip(grasps, verdicts)])
    contacts = np.einsum("gfi,gij->gfj", offsets, rotations)
    angles = np.stack([v.contact_angles for v in verdicts])
    return hand.friction_demand(angles, contacts).max(axis=1)


def _rim_grasps(frame: ObjectFrame, local: np.ndarray, model, approach, closing,
                config: GraspConfig, rims: np.ndarray) -> list[Grasp]:
    """Top grasps across the wall of a hollow object (``GraspConfig.rim_grip``): at
    each of its rim points ``rims`` (from :func:`graspling.grasping.strategies.rim_candidates`,
    a cavity at least ``rim_grip`` deep), the hand
    preshaped to clear a wall ``rim_depth`` thick by ``preshape_clearance`` on either
    side, lowered until its fingers' lowest surface is ``rim_grip`` below the rim's
    top, one side's fingers inside the cavity and the other's outside.

    With ``GraspConfig.rim_pair_outside`` the hand is turned about its approach at
    each rim point so that its two-finger side (fingers 2 and 3, the single finger
    facing them) lies outside the wall and the single finger inside: the pair, a
    knuckle spacing apart along the rim, then presses the convex outside, where a
    bowl hanging from the pinch pushes it, and the single finger its middle from
    inside. Otherwise every rim grasp keeps the top grasps' one orientation, which
    puts the pair inside the cavity at one end of each slice."""
    wall = config.rim_depth
    if len(rims) == 0:
        return []
    theta = config.hand.preshape_angle(wall, config.preshape_clearance)
    if theta <= 0.0:
        return []
    # turning the hand about the approach leaves the object's up in the gripper frame,
    # and so the fingers' lowest surface over the grasp point, as it was
    profile = _top_grasp_profile(frame, model, approach, closing, config)
    lowest = float(profile[model.start_index(theta):].min())
    lowered = rims.copy()
    lowered[:, 2] = lowered[:, 2] - config.rim_grip - lowest
    grasps = _world_grasps(GraspStrategy.TOP, frame, lowered, approach, closing,
                           [wall] * len(lowered), [0.0] * len(lowered), config, preshape=theta)
    if not config.rim_pair_outside:
        return grasps
    # the single finger lies on the closing direction's positive side, outside the wall
    # at each slice's +y end (rim_candidates gives it first of the slice's two ends):
    # there the hand is turned half a turn about its approach
    return [grasp.turned() if i % 2 == 0 else grasp for i, grasp in enumerate(grasps)]


def _top_grasp_profile(frame: ObjectFrame, model, approach, closing,
                       config: GraspConfig) -> np.ndarray:
    """The height of the fingers' lowest surface over the grasp point (along the
    object's up; negative below it) at each closing angle of ``model.thetas``, lowest
    over the fingers and their points, for a top grasp: every top grasp has one
    orientation, so the object's up in the gripper frame, and with it this profile,
    is the same for all of them."""
    up = (frame.rotation.T @ _world_grasp(GraspStrategy.TOP, frame, np.zeros(3), approach,
                                          closing, 0.0, 0.0, config).rotation_matrix())[2]
    return (model.paths @ up - model.drops(up)).min(axis=(0, 2))


def _low_grasps(frame: ObjectFrame, candidates, model, approach, closing,
                config: GraspConfig, slices) -> list[tuple[float, float, Grasp]]:
    """Fingertip grasps of a low object (``GraspConfig.low_grip``), for the top
    candidates (their indices ``slices``) whose closing fingers reach the table at
    every depth: at each of them, the
    hand preshaped so that its tips stand ``low_grip`` clear of the slice's width on
    either side, and lowered until the fingers' lowest surface, from that angle to the
    one where their tips close to the slice's width (where they meet it), is
    ``table_margin`` above the table. A slice 3 cm wide or less is met past the
    lowest point of the fingers' path: they start there, on the table, and rise as
    they close. A wider one is met while they still go down: they touch the table as
    they reach its sides. Returns ``(moved, score, grasp)`` as the other candidates:
    ``moved`` is the height change from the paper's grasp point. ``min_grip_depth``
    does not apply: the fingertips meet the object at the table whatever the grasp
    point's height."""
    if len(slices) == 0:
        return []
    profile = _top_grasp_profile(frame, model, approach, closing, config)
    gaps = config.hand.distal_gap(model.thetas)
    out = []
    for position, width, score in zip(candidates.positions[slices], candidates.widths[slices],
                                      candidates.scores[slices]):
        theta = config.hand.preshape_angle(float(width), config.low_grip)
        if theta <= 0.0:
            continue
        start = model.start_index(theta)
        # the first angle at which the tips are no wider apart than the slice
        closed = np.flatnonzero(gaps[start:] <= width)
        meet = start + (int(closed[0]) if len(closed) else len(gaps) - 1 - start)
        lowest = float(profile[start:meet + 1].min())
        lowered = position.copy()
        lowered[2] = model.table + config.table_margin + _TOUCH_DOWN - lowest
        out.append((abs(float(lowered[2] - position[2])), float(score), dataclasses.replace(
            _world_grasp(GraspStrategy.TOP, frame, lowered, approach, closing, width, score,
                         config), preshape=theta)))
    return out


def _off_the_edge(verdicts: list, slices: list, tops: np.ndarray, margin: float) -> list:
    """The verdicts on a slice's depths, with those whose fingers meet the slice's top
    edge (a predicted contact less than ``margin`` below its top) rejected wherever
    another depth of the same slice meets its side: the edge is the last resort (a
    flat object's edges are all there is; a can's rim is not). ``slices`` gives each
    verdict's candidate, ``tops`` the candidates' slice tops."""
    from .feasibility import FINGER_EDGE, Feasibility

    depths = []                  # (slice, how far below its top the highest contact is)
    for verdict, slice_ in zip(verdicts, slices, strict=True):
        below = (float(tops[slice_]) - max(verdict.local_contacts[:, 2].tolist())
                 if verdict.ok and verdict.local_contacts is not None else None)
        depths.append((slice_, below))
    sided = {slice_ for slice_, below in depths if below is not None and below >= margin}
    out = []
    for verdict, (slice_, below) in zip(verdicts, depths, strict=True):
        if below is not None and below < margin and slice_ in sided:
            verdict = Feasibility(False, FINGER_EDGE,
                                  f"a finger would meet the object {max(below, 0.0):.3f} m below its "
                                  f"slice's top, its edge, where another depth meets its side "
                                  f"(needs {margin:.3f} m)")
        out.append(verdict)
    return out


def _upright_first(feasible: list, limit: float, rejected: dict, messages: dict) -> list:
    """The feasible candidates ``(priority, strategy, moved, score, grasp, verdict)``
    without those whose contacts lie on a face sloped beyond ``limit``
    (:attr:`GraspConfig.max_contact_incline`), when any other is left; the counts and
    a message of the rejected ones go into ``rejected`` and ``messages``. A
    candidate none of whose contacts lies on an observed face is kept."""
    from .feasibility import CONTACT_SLOPE

    sloped = [entry[5].incline > limit for entry in feasible]     # NaN (unseen) is not
    if not any(sloped) or all(sloped):
        return feasible
    for entry, bad in zip(feasible, sloped, strict=True):
        if bad:
            strategy, incline = entry[1], entry[5].incline
            counts = rejected.setdefault(strategy.value, {})
            counts[CONTACT_SLOPE] = counts.get(CONTACT_SLOPE, 0) + 1
            messages.setdefault(CONTACT_SLOPE, (
                f"{strategy.value}: a finger would press on a face sloped "
                f"{np.degrees(np.arcsin(min(incline, 1.0))):.0f} degrees from upright (at most "
                f"{np.degrees(np.arcsin(limit)):.0f}), where another grasp meets upright faces"))
    return [entry for entry, bad in zip(feasible, sloped, strict=True) if not bad]


def _verdicts(grasps: list, model, config: GraspConfig, quality_ranking: bool) -> list:
    """The checks' verdicts on grasps of one strategy, all in one sweep."""
    from .feasibility import check_grasps

    return check_grasps(grasps, model, table_margin=config.table_margin,
                        antipodal=quality_ranking,
                        min_contact_alignment=config.min_contact_alignment)


def _with_score(grasp: Grasp, score: float, friction_demand: float) -> Grasp:
    return dataclasses.replace(grasp, score=float(score), friction_demand=float(friction_demand))


def centroid_top_grasp(points, table_plane=(0.0, 0.0, 1.0), arm_base=(0.0, 0.0, 0.0),
                       config: GraspConfig | None = None) -> GraspPlan:
    """The baseline: one grasp from above at the centroid of the points.

    No strategy selection and no candidate search: the hand comes down along -z
    to the points' centroid, closing along the object's y axis. The width (the y
    extent of the whole cloud) is reported but not checked against the gripper,
    so the comparison with :func:`plan_grasps` shows what the heuristics add.
    Degenerate input gives an empty plan with a reason, as for :func:`plan_grasps`.
    """
    config, frame, local, reason = _prepare(points, table_plane, arm_base, config)
    if reason is not None:
        return GraspPlan((), frame, None, reason)
    geometry = GEOMETRY[GraspStrategy.TOP]
    [grasp] = _centroid_grasps(GraspStrategy.CENTROID_TOP, frame, local, geometry.approach,
                               geometry.closing, config)
    return GraspPlan((grasp,), frame, GraspStrategy.CENTROID_TOP, None)


def _centroid_grasps(strategy: GraspStrategy, frame: ObjectFrame, local: np.ndarray,
                     approach, closing, config: GraspConfig, heights=(0.0,)) -> list[Grasp]:
    """At the centroid of the object points ``local``, ``heights`` above it (m, one
    grasp each), along the top grasp's ``approach`` and ``closing`` (object frame);
    the width is the cloud's whole extent across (y), the score its palm fit."""
    width = float(np.ptp(local[:, 1]))
    score = float(palm_fit(np.array([width]), config.palm_width)[0])
    positions = np.repeat(local.mean(axis=0)[None, :], len(heights), axis=0)
    positions[:, 2] += np.asarray(heights, dtype=np.float64)
    return _world_grasps(strategy, frame, positions, approach, closing, [width] * len(heights),
                         [score] * len(heights), config)


def _centroid_variants(strategy: GraspStrategy, frame: ObjectFrame, local: np.ndarray,
                       approach, closing, config: GraspConfig) -> list[tuple[float, float, Grasp]]:
    """The centroid grasp (:attr:`GraspConfig.centroid_grasp`) and its variants at the
    top grasps' other depths (``depth_steps`` of ``depth_step`` above and below), as
    ``(moved, score, grasp)``; none held higher than ``min_grip_depth`` below the
    cloud's top."""
    highest = (float(local[:, 2].max()) - config.min_grip_depth
               if config.min_grip_depth is not None else np.inf)
    centre = float(local[:, 2].mean())
    moves = [(k * config.depth_step, sign) for k in range(config.depth_steps + 1)
             for sign in ((1.0,) if k == 0 else (1.0, -1.0))
             if centre + sign * k * config.depth_step <= highest]
    grasps = _centroid_grasps(strategy, frame, local, approach, closing, config,
                              [sign * moved for moved, sign in moves])
    return [(moved, grasp.score, grasp) for (moved, _), grasp in zip(moves, grasps, strict=True)]


def require_grasp(plan: GraspPlan) -> Grasp:
    """The plan's best grasp, or :class:`GraspPlanningError` with the plan's reason."""
    if not plan.grasps:
        raise GraspPlanningError(plan.reason or "no grasp planned")
    return plan.grasps[0]
