"""The three heuristic grasp strategies and Algorithm 1 (Sect. 7 of the Naive Bayes paper).

Everything here works in object coordinates (the box centred on the origin, axes
of :func:`graspling.grasping.frame.object_frame`):

============================  ==========  =========  ===============  ============
strategy                      approach    closing    slices along     width from
============================  ==========  =========  ===============  ============
top                           -z          y          x                y extent
horizontal side               -y          x          z                x extent
vertical side (flat objects)  -y          z          x                z extent
============================  ==========  =========  ===============  ============

Each slice (an equal interval of the box along the slice axis) is one candidate;
the slices at the two limits of the axis are rejected, as are slices wider than
the gripper (with ``GraspConfig.embrace_width``, up to that width when the whole
box fits between the open fingers); the centred slice comes first, the others
follow ranked by how well their width fits the palm.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._kernels import slice_bounds
from .config import GraspConfig
from .types import GraspStrategy


@dataclass(frozen=True)
class StrategyGeometry:
    """Axes of one strategy in object coordinates (0 = x, 1 = y, 2 = z)."""

    slice_axis: int
    width_axis: int
    approach: tuple[float, float, float]
    closing: tuple[float, float, float]


GEOMETRY: dict[GraspStrategy, StrategyGeometry] = {
    GraspStrategy.TOP: StrategyGeometry(0, 1, (0.0, 0.0, -1.0), (0.0, 1.0, 0.0)),
    GraspStrategy.HORIZONTAL_SIDE: StrategyGeometry(2, 0, (0.0, -1.0, 0.0), (1.0, 0.0, 0.0)),
    GraspStrategy.VERTICAL_SIDE: StrategyGeometry(0, 2, (0.0, -1.0, 0.0), (0.0, 0.0, 1.0)),
}

#: Which strategy to try after the one Algorithm 1 chose has no valid candidate:
#: the top grasp is the most general one, so it comes next; the vertical side grasp
#: (made for flat objects) comes last.
FALLBACK_ORDER: dict[GraspStrategy, tuple[GraspStrategy, ...]] = {
    GraspStrategy.TOP: (GraspStrategy.TOP, GraspStrategy.HORIZONTAL_SIDE,
                        GraspStrategy.VERTICAL_SIDE),
    GraspStrategy.HORIZONTAL_SIDE: (GraspStrategy.HORIZONTAL_SIDE, GraspStrategy.TOP,
                                    GraspStrategy.VERTICAL_SIDE),
    GraspStrategy.VERTICAL_SIDE: (GraspStrategy.VERTICAL_SIDE, GraspStrategy.TOP,
                                  GraspStrategy.HORIZONTAL_SIDE),
}


def strategy_axes(strategy: GraspStrategy, config: GraspConfig
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Approach and closing directions of a strategy in object coordinates.

    The vertical side grasp turns both down by ``config.vertical_side_tilt_deg``
    within the yz-plane: approach ``(0, -cos t, -sin t)``, closing
    ``(0, -sin t, cos t)`` (``t = 0``: the paper's -y and z).
    """
    geometry = GEOMETRY[strategy]
    if strategy is GraspStrategy.VERTICAL_SIDE and config.vertical_side_tilt_deg:
        t = np.deg2rad(config.vertical_side_tilt_deg)
        return (np.array([0.0, -np.cos(t), -np.sin(t)]), np.array([0.0, -np.sin(t), np.cos(t)]))
    return np.array(geometry.approach), np.array(geometry.closing)


def select_strategy(extent: np.ndarray) -> GraspStrategy:
    """Algorithm 1: the strategy from the box's sizes ``|x|, |y|, |z|``.

    >>> select_strategy(np.array([0.07, 0.07, 0.20])).value
    'top'
    >>> select_strategy(np.array([0.25, 0.24, 0.03])).value
    'vertical_side'
    >>> select_strategy(np.array([0.15, 0.05, 0.08])).value
    'horizontal_side'
    """
    sx, sy, sz = (float(v) for v in extent)
    if sz > sx and sz > sy:
        return GraspStrategy.TOP
    if sx > sz and sy > sz:
        return GraspStrategy.VERTICAL_SIDE
    return GraspStrategy.HORIZONTAL_SIDE


def selection_margin(extent: np.ndarray) -> float:
    """How clearly the box's sizes put it in the region of :func:`select_strategy`'s
    choice: the ratio, less one, of the two sizes whose comparison decides it at
    its nearest boundary (0 on a boundary: a mug as tall as it is wide is "flat" or
    "tall" by a millimetre of noise).

    >>> round(selection_margin(np.array([0.07, 0.07, 0.20])), 2)     # clearly tall
    1.86
    >>> round(selection_margin(np.array([0.09, 0.088, 0.086])), 2)   # barely flat
    0.02
    """
    sx, sy, sz = (max(float(v), 1e-9) for v in extent)
    strategy = select_strategy(np.array([sx, sy, sz]))
    if strategy is GraspStrategy.TOP:
        return sz / max(sx, sy) - 1.0
    if strategy is GraspStrategy.VERTICAL_SIDE:
        return min(sx, sy) / sz - 1.0
    # one side longer than the height, one not: the nearer of the two boundaries
    return max(min(max(sx, sy) / sz, sz / min(sx, sy)) - 1.0, 0.0)


def slice_count(length: float, config: GraspConfig) -> int:
    """An odd number (>= 3) of equal slices, each at most ``config.slice_width`` long."""
    n = int(np.ceil(length / config.slice_width - 1e-9))
    n = max(n, 3)
    if n % 2 == 0:
        n += 1
    limit = config.max_slices if config.max_slices % 2 else config.max_slices - 1
    return max(3, min(n, limit))


def slice_statistics(local: np.ndarray, axis: int, length: float, n: int
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Point count and per-axis minimum and maximum of every slice.

    ``local`` are object coordinates; slice ``i`` covers
    ``[-length/2 + i * length/n, -length/2 + (i + 1) * length/n)`` along ``axis``
    (the last one closed). Empty slices have count 0 and NaN bounds.

    Returns ``counts (n,)``, ``mins (n, 3)``, ``maxs (n, 3)``.
    """
    index = slice_index(local[:, axis], length, n)
    return slice_bounds(np.ascontiguousarray(local, dtype=np.float64), index, n)


def slice_statistics_reference(local: np.ndarray, axis: int, length: float, n: int
                               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Plain loop over slices with boolean masks: the reference (and the naive
    baseline of ``benchmarks/grasping.py``) for :func:`slice_statistics`."""
    index = slice_index(local[:, axis], length, n)
    counts = np.zeros(n, dtype=np.int64)
    mins = np.full((n, 3), np.nan)
    maxs = np.full((n, 3), np.nan)
    for i in range(n):
        members = local[index == i]
        counts[i] = len(members)
        if len(members):
            mins[i] = members.min(axis=0)
            maxs[i] = members.max(axis=0)
    return counts, mins, maxs


def rim_drops(local: np.ndarray, axis: int, length: float, n: int, mins: np.ndarray,
              maxs: np.ndarray, rim_depth: float) -> np.ndarray:
    """How far the inside of each slice lies below its top (m): the top minus the mean
    height of the slice's points more than ``rim_depth`` in from both of its y ends
    (the rim band at each side); NaN for a slice with no such points seen."""
    index = slice_index(local[:, axis], length, n)
    y = local[:, 1]
    inner = (y < maxs[index, 1] - rim_depth) & (y > mins[index, 1] + rim_depth)
    count = np.bincount(index[inner], minlength=n)
    total = np.bincount(index[inner], weights=local[inner, 2], minlength=n)
    with np.errstate(invalid="ignore", divide="ignore"):
        return maxs[:, 2] - total / count


def rim_candidates(local: np.ndarray, extent: np.ndarray, config: GraspConfig,
                   wall: float, depth: float) -> np.ndarray:
    """Points on the rim of a hollow object, for top grasps across its wall: both y
    ends of every top-strategy slice (not at the box's limits) whose inside lies at
    least ``depth`` (and ``config.min_rim_drop``) below its top (:func:`rim_drops`: a
    bowl's or a cup's cavity seen from above, deep enough for the fingers that go
    into it), nearest the box's centre first, each slice's +y end before its -y end.
    ``(K, 3)`` object coordinates: x the slice's centre, y half ``wall`` in from its
    end, z its top."""
    geometry = GEOMETRY[GraspStrategy.TOP]
    length = float(extent[geometry.slice_axis])
    n = slice_count(length, config)
    counts, mins, maxs = slice_statistics(local, geometry.slice_axis, length, n)
    drop = rim_drops(local, geometry.slice_axis, length, n, mins, maxs, config.rim_depth)
    centres = -length / 2.0 + (np.arange(n) + 0.5) * (length / n)
    with np.errstate(invalid="ignore"):
        hollow = (counts >= config.min_points_per_slice) & (drop >= max(config.min_rim_drop, depth, 1e-9))
    hollow[[0, n - 1]] = False
    index = np.flatnonzero(hollow)
    index = index[np.argsort(np.abs(index - n // 2), kind="stable")]
    positions = [(centres[i], end - side * 0.5 * wall, maxs[i, 2])
                 for i in index for side, end in ((1.0, maxs[i, 1]), (-1.0, mins[i, 1]))]
    return np.array(positions, dtype=np.float64).reshape(-1, 3)


def slice_index(values: np.ndarray, length: float, n: int) -> np.ndarray:
    step = length / n
    index = np.floor((values + length / 2.0) / step).astype(np.int64)
    return np.clip(index, 0, n - 1)


@dataclass(frozen=True)
class Candidates:
    """The valid candidates of one strategy, already ranked, in object coordinates."""

    strategy: GraspStrategy
    positions: np.ndarray      # (K, 3)
    widths: np.ndarray         # (K,)
    scores: np.ndarray         # (K,) decreasing
    centred: np.ndarray        # (K,) bool, the slice around the origin
    slice_count: int
    rejected: dict[str, int]   # reason -> number of slices
    tops: np.ndarray           # (K,) height of each candidate's slice top


def palm_fit(widths: np.ndarray, palm_width: float) -> np.ndarray:
    """How well a width fits the palm, in (0, 1]: 1 at the palm's size (Sect. 7)."""
    return 1.0 / (1.0 + np.abs(widths - palm_width) / palm_width)


def strategy_candidates(strategy: GraspStrategy, local: np.ndarray, extent: np.ndarray,
                        config: GraspConfig) -> Candidates:
    """Candidates of one strategy, ranked: centred slice first, then by palm fit."""
    geometry = GEOMETRY[strategy]
    length = float(extent[geometry.slice_axis])
    n = slice_count(length, config)
    counts, mins, maxs = slice_statistics(local, geometry.slice_axis, length, n)
    step = length / n
    centres = -length / 2.0 + (np.arange(n) + 0.5) * step
    with np.errstate(invalid="ignore"):
        widths = maxs[:, geometry.width_axis] - mins[:, geometry.width_axis]
    mids = (mins + maxs) / 2.0

    # Reasons in the order they are checked; a slice counts once, for its first reason.
    reasons = np.full(n, "", dtype=object)
    at_limit = np.zeros(n, dtype=bool)
    at_limit[[0, n - 1]] = True
    reasons[at_limit] = "at_box_limit"
    sparse = (counts < config.min_points_per_slice) & (reasons == "")
    reasons[sparse] = "too_few_points"
    limit = config.gripper_max_width
    # the box's span along the closing direction (a tilted vertical side grasp closes
    # mostly across y)
    across = float(np.abs(strategy_axes(strategy, config)[1]) @ np.asarray(extent, float))
    if config.embrace_width is not None:
        # within the limit, the open fingers reach around the whole object and close
        # on its outer faces
        if across <= config.embrace_width:
            limit = max(limit, config.embrace_width)
    wide = (reasons == "") & (widths > limit)
    reasons[wide] = "wider_than_gripper"
    thin = (reasons == "") & (widths < config.min_width)
    reasons[thin] = "thinner_than_min_width"
    if strategy is GraspStrategy.VERTICAL_SIDE and config.min_rim_drop > 0:
        # a rim pinch needs a rim: inside it the object must lie lower (a bowl, a plate),
        # else the "rim" is the edge of a solid top and the fingers clamp a corner (a
        # slice whose inside was not seen is left to the hand checks)
        drop = rim_drops(local, geometry.slice_axis, length, n, mins, maxs, config.rim_depth)
        solid = (reasons == "") & (drop < config.min_rim_drop)
        reasons[solid] = "no_rim"
    if strategy is GraspStrategy.HORIZONTAL_SIDE and config.side_grasp_min_height > 0:
        # the height the grasp would be held at above the box's bottom (the table)
        held = centres + length / 2.0
        low = (reasons == "") & (held < config.side_grasp_min_height)
        reasons[low] = "too_close_to_table"
    valid = reasons == ""
    rejected: dict[str, int] = {}
    for reason in reasons[~valid]:
        rejected[reason] = rejected.get(reason, 0) + 1

    index = np.flatnonzero(valid)
    positions = np.empty((len(index), 3))
    positions[:] = mids[index]
    positions[:, geometry.slice_axis] = centres[index]
    if strategy is GraspStrategy.TOP:
        # hold the slice a finger's depth below its top, never below its middle
        positions[:, 2] = np.maximum(maxs[index, 2] - config.finger_depth, mids[index, 2])
    elif strategy is GraspStrategy.VERTICAL_SIDE:
        # pinch the rim of the flat object on the side the hand comes from (+y)
        positions[:, 1] = np.maximum(maxs[index, 1] - config.rim_depth, mids[index, 1])
        if config.tip_guard and config.box_to_table:
            # no higher above the table (the box's bottom) than half the object's span
            # across the closing fingers: pushed higher than that, an object as tall as
            # it is wide tips over its base edge before the fingers hold it (a cup seen
            # with its flanks edge on shows only its rim there, and a grasp at their
            # middle would pinch the rim's top); a flat object's rim lies lower. Never
            # deeper than a finger's depth below the slice's top, which the fingers
            # reach (a tall object's fallback grasp)
            lowest = np.maximum(0.5 * (across - float(extent[2])),
                                maxs[index, 2] - config.finger_depth)
            positions[:, 2] = np.minimum(positions[:, 2], lowest)

    centre_slice = n // 2
    centred = index == centre_slice
    fit = palm_fit(widths[index], config.palm_width)
    # Sect. 7: the centred slice is analysed first; the others are sorted by how
    # much their width fits the palm (ties: nearer the centre first).
    scores = fit + centred.astype(float)
    order = np.lexsort((np.abs(index - centre_slice), -scores))
    return Candidates(strategy, positions[order], widths[index][order], scores[order],
                      centred[order], n, rejected, maxs[index, 2][order])
