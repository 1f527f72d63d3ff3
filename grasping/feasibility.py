"""Checking a grasp before it is executed: pure geometry on the observed cloud and
the table plane.

The object is represented by an occupancy grid in its own frame (z = table
normal): every voxel holding an observed point, and every voxel below one down to
the table (an object stands on the table; a camera above it sees its top and near
side, and what lies under them is taken as solid). The grid is dilated by the
fingers' half thickness, so a finger's centre line in a dilated voxel touches the
object.

For one grasp, :func:`check_grasp`

1. sweeps the open hand (fingers at the grasp's preshape angle, 0 when fully open,
   and the palm's face) from the pre-grasp pose to the grasp pose along the
   approach: it must not enter the object or come nearer the table than a margin;
2. closes every finger along its path (:meth:`HandGeometry.finger_points`) from that
   angle until it meets the object: every finger must meet it before its joint limit, and no
   point of a finger's surface up to that contact (the phalanx's cross-section
   around its centre line, :meth:`HandGeometry.finger_drops`) may come nearer the
   table than the margin. So a grasp that closes over a low
   object's height with the lower finger below the table top is infeasible, and
   the minimum height of an object for each strategy follows from the finger
   geometry and the grasp pose, not from a constant;
3. scores the feasible grasp: antipodal quality of the contacts (how well the
   cloud's normals at the predicted contacts line up with the closing direction),
   distance of the grasp from the centre of mass's proxy (the box centre, or the
   seen solid's centroid: :attr:`ObjectModel.centre_of_mass`), and clearance from
   the table.

Rejected grasps keep their reason (:attr:`Feasibility.reason`). :func:`check_grasps`
gives the same verdicts for many grasps of one object in one compiled sweep, as
the planner checks its candidates.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import NamedTuple, Sequence

import numpy as np

from graspling.errors import CloudError, InvalidConfig

from ._kernels import bucket_points, column_tops, hand_sweep_many, seen_neighbours
from .hand import HandGeometry
from .types import Grasp, ObjectFrame

#: Reasons a grasp is rejected, as short keys (the message adds the numbers).
APPROACH_COLLISION = "approach_hits_object"
APPROACH_TABLE = "approach_hits_table"
FINGER_MISSES = "finger_misses_object"
FINGER_TABLE = "finger_hits_table"
CONTACT_NOT_SIDE = "contact_not_on_a_side"
FINGER_EDGE = "finger_meets_top_edge"
CONTACT_SLOPE = "contact_on_a_sloped_face"

#: The fingers' clearance from the table scores 1 from this height up (m): about the
#: depth noise of a Kinect's table points (1.7 mm RMS about the plane on the real
#: mOSD scans; the plane's height itself varies by 0.02 mm between fits,
#: ``scripts/table_plane_noise.py``), while a grasp higher up, holding less of a low
#: object, earns nothing more for it. (At 5 mm the top grasps of a 3 cm remote
#: stood 5 mm higher than the checks allow, and 3 of its 6 first attempts slipped.)
CLEARANCE_SCALE = 0.002
#: what the quality's ``centred`` term measures a grasp's distance from
#: (:attr:`graspling.grasping.GraspConfig.mass_centre`)
MASS_CENTRES = ("box", "columns")


@dataclass(frozen=True)
class Feasibility:
    """The verdict on one grasp: ``ok``, or the ``reason`` key and a ``message``;
    for a feasible grasp the predicted ``contacts`` (world, one per finger), the
    finger angles at contact, the three quality terms in [0, 1] and how steeply the
    observed faces under the contacts slope (``incline``)."""

    ok: bool
    reason: str | None = None
    message: str = ""
    contacts: np.ndarray | None = None
    contact_angles: np.ndarray | None = None
    antipodal: float = 0.0
    centred: float = 0.0
    clearance: float = 0.0
    local_contacts: np.ndarray | None = None
    #: the largest ``|n_z|`` of the observed faces under the predicted contacts (0: all
    #: vertical, 1: one is level); NaN when no contact lies on an observed face
    incline: float = float("nan")


class ObjectModel:
    """What the checks need to know of one observed object, computed once and shared
    by all its candidate grasps: the frame, the occupancy grid and the normals.

    Parameters
    ----------
    frame
        The object's frame (:func:`graspling.grasping.frame.object_frame`).
    local
        ``(N, 3)`` object points in that frame (box centred on the origin).
    table_height
        Height of the table in the frame's z (``None``: the lowest point).
    hand
        The hand whose fingers will be checked (sets the grid's dilation).
    voxel
        Edge of the occupancy voxels, m.
    angle_steps
        Closing angles the fingers are checked at, open to the limit (default
        :meth:`HandGeometry.closing_steps` of the voxel: no finger point moves more
        than a voxel from one to the next).
    mass_centre
        Where :attr:`centre_of_mass` lies (:data:`MASS_CENTRES`): ``"box"``, the box
        centre; ``"columns"``, the centroid of the seen columns filled down to the
        table, each weighted by its height (:attr:`GraspConfig.mass_centre`).
    """

    def __init__(self, frame: ObjectFrame, local: np.ndarray, table_height: float | None,
                 hand: HandGeometry, voxel: float | None = None, normals: bool = True,
                 angle_steps: int | None = None, mass_centre: str = "box") -> None:
        points = np.asarray(local)
        if points.ndim != 2 or points.shape[1:] != (3,) or len(points) == 0:
            raise CloudError(f"ObjectModel needs (N, 3) object points, N > 0, got shape "
                             f"{points.shape}")
        if not np.isfinite(points).all():
            raise CloudError("ObjectModel's object points must be finite (drop the NaN rows first, "
                             "as plan_grasps does)")
        self.frame = frame
        self.local = local
        self.hand = hand
        # voxels half the finger's pad offset: a coarser grid puts the object's faces up
        # to a voxel beyond where they are, and the predicted contacts with them
        self.voxel = float(voxel) if voxel is not None else 0.5 * hand.finger_half_thickness
        self.table = float(local[:, 2].min()) if table_height is None else float(table_height)
        # the grid reaches pad beyond the points (and down to the table); each column is
        # filled from the table up to its highest observed voxel
        self._points = np.ascontiguousarray(local, dtype=np.float64)   # for the kernels
        self.lo, shape, top = column_tops(self._points,
                                          hand.finger_half_thickness + 2 * self.voxel,
                                          self.voxel, self.table)
        floor = max(int(np.floor((self.table - self.lo[2]) / self.voxel)), 0)
        if mass_centre not in MASS_CENTRES:
            raise InvalidConfig(f"ObjectModel mass_centre must be one of {MASS_CENTRES}, got "
                                f"{mass_centre!r}")
        #: the proxy of the centre of mass the quality's ``centred`` term measures
        #: from, object frame x, y: the box centre (the origin), or the centroid of the
        #: seen columns filled down to the table (each weighted by its height: the
        #: solid the view shows)
        self.centre_of_mass = np.zeros(2)
        if mass_centre == "columns":
            heights = np.maximum(top - floor + 1, 0).astype(np.float64) * (top >= 0)
            if heights.sum() > 0:
                cells = (np.indices(top.shape) + 0.5) * self.voxel          # (2, X, Y)
                self.centre_of_mass = (self.lo[:2] + (cells * heights).sum(axis=(1, 2))
                                       / heights.sum())
        # dilated by the finger's half thickness (Euclidean, voxel centre to voxel centre)
        grid = dilated_columns(top, floor, int(shape[2]),
                               (hand.finger_half_thickness + 1e-9) / self.voxel)
        self.grid = np.ascontiguousarray(grid)
        self.shape = np.array(self.grid.shape)
        # the hand's closing paths and palm in the gripper frame, shared by every grasp
        # the closing path at angles no more than a voxel of finger travel apart
        if angle_steps is not None and (isinstance(angle_steps, bool)
                                        or not isinstance(angle_steps, (int, np.integer))
                                        or angle_steps < 2):
            raise InvalidConfig(f"ObjectModel angle_steps must be an integer of at least 2 "
                                f"(open and closed), got {angle_steps!r}")
        steps = hand.closing_steps(self.voxel) if angle_steps is None else int(angle_steps)
        paths = _hand_paths(hand, self.voxel, steps)
        self.thetas = paths.thetas
        self.paths = paths.points
        #: points per line of a finger (knuckle to tip)
        self.chain = paths.chain
        #: the most each point of each finger moves from one closing angle to the next
        #: (voxels, ``(F, S)``): little near the knuckle, most at the tip
        self.travel = paths.travel
        self.palm = paths.palm
        self._sections = paths.sections
        self._drops: dict[tuple, np.ndarray] = {}
        self._cells = None
        if normals and len(local) >= 4:
            # the points bucketed for the few hundred nearest-neighbour queries of a plan
            # (the cells half the default radius of normal_alignment: a dense cloud's 12
            # nearest lie within the first shell of cells around a contact); sorting
            # 20,000 points into them takes a tenth of building a k-d tree
            self._cell = 0.5 * (hand.finger_half_thickness + self.voxel)
            self._cells = bucket_points(self._points, self._cell)

    def start_index(self, preshape: float) -> int:
        """The first closing angle of :attr:`thetas` at or below ``preshape`` (rad), where
        a preshaped hand's approach and closing begin."""
        if not preshape > 0.0:
            return 0
        step = float(self.thetas[1] - self.thetas[0])
        return int(min(np.floor(float(preshape) / step + 1e-9), len(self.thetas) - 2))

    def drops(self, up: np.ndarray) -> np.ndarray:
        """How far below each point of :attr:`paths` the fingers' surface reaches
        along ``up`` (gripper frame), ``(F, T, S)``: :meth:`HandGeometry.finger_drops`
        for every finger. The candidates of one strategy share their orientation, so
        the last few answers are kept."""
        key = tuple(np.round(up, 9))
        drops = self._drops.get(key)
        if drops is None:
            drops = np.ascontiguousarray(np.stack(
                [self.hand.section_drops(f, *section, up) for f, section in enumerate(self._sections)]))
            if len(self._drops) >= 64:
                self._drops.clear()
            self._drops[key] = drops
        return drops

    @property
    def has_normals(self) -> bool:
        """Whether the observed normals are available (``normals=True``, 4+ points)."""
        return self._cells is not None

    def occupied(self, points: np.ndarray) -> np.ndarray:
        """Whether each local point (any leading shape, last axis 3) touches the object."""
        index = np.floor((points - self.lo) / self.voxel).astype(np.int64)
        inside = np.all((index >= 0) & (index < self.shape), axis=-1)
        out = np.zeros(points.shape[:-1], dtype=bool)
        hit = index[inside]
        out[inside] = self.grid[hit[:, 0], hit[:, 1], hit[:, 2]]
        return out

    def height(self, points: np.ndarray) -> np.ndarray:
        """Height of local points above the table, m."""
        return points[..., 2] - self.table

    def contact_normals(self, points: np.ndarray, radius: float | None = None) -> np.ndarray:
        """The observed surface's unit normal (sign arbitrary) nearest each local point,
        ``(N, 3)``; NaN where no observed point lies within ``radius`` (an unseen
        side) or no normals were asked for. The default radius is the finger's half
        thickness plus a voxel: a predicted contact lies that close to the surface
        it meets (the grid is dilated by the half thickness), so an observed point
        farther away belongs to another face, not the one under the finger."""
        if radius is None:
            radius = self.hand.finger_half_thickness + self.voxel
        queries = np.ascontiguousarray(np.reshape(points, (-1, 3)), dtype=np.float64)
        # each normal is the first column of its point's eigenvector matrix
        frames = np.full((len(queries), 3, 3), np.nan)
        out = frames[:, :, 0]
        if self._cells is None or len(queries) == 0:
            return out
        # the least-variance axis of the nearest points (only where it is needed,
        # not for the whole cloud)
        k = min(12, len(self.local))
        lo, dims, starts, order = self._cells
        near, neighbours = seen_neighbours(self._points, lo, dims, self._cell, starts, order,
                                           queries, k, float(radius))
        seen = np.flatnonzero(near)
        if len(seen) == 0:
            return out
        patches = self.local[neighbours[seen]]
        centred = patches - patches.mean(axis=1, keepdims=True)
        _, frames[seen] = np.linalg.eigh(np.einsum("nki,nkj->nij", centred, centred))
        return out

    def normal_alignment(self, points: np.ndarray, direction: np.ndarray,
                         radius: float | None = None) -> np.ndarray:
        """``|n . direction|`` of the observed normal nearest each local point
        (:meth:`contact_normals`); 0.5 (unknown) where none is seen. ``direction`` is
        one unit vector or one per point."""
        return _alignment(self.contact_normals(points, radius), direction, len(points))


class _HandPaths(NamedTuple):
    """The hand's closing paths and palm in the gripper frame: the same for every
    object checked with one hand, voxel and number of closing angles."""

    thetas: np.ndarray        # (T,) closing angles, open to the limit
    points: np.ndarray        # (F, T, S, 3) each finger's lines across its width
    chain: int                # points per line of a finger (knuckle to tip)
    travel: np.ndarray        # (F, S) most a point moves between two angles, voxels
    palm: np.ndarray          # (P, 3) the palm's face
    sections: tuple           # per finger, what HandGeometry.section_drops takes


@functools.lru_cache(maxsize=8)
def _hand_paths(hand: HandGeometry, voxel: float, steps: int) -> _HandPaths:
    """The closing path at ``steps`` angles (no more than a voxel of finger travel apart
    by default), each finger sampled across its width (the outer fingers straddle a
    small object: their inner edges meet it, not their centre lines). Kept for the
    next object; the arrays are read-only, as every model shares them."""
    thetas = np.linspace(0.0, hand.proximal_limit, steps)
    lines = [hand.finger_lines(f, thetas) for f in range(len(hand.sides))]
    points = np.ascontiguousarray(np.stack([line for line, *_ in lines]))
    travel = np.ascontiguousarray(np.maximum(
        np.linalg.norm(np.diff(points, axis=1), axis=-1).max(axis=1) / voxel, 1e-12))
    palm = np.ascontiguousarray(hand.palm_points())
    sections = tuple(tuple(rest) for _, *rest in lines)
    for array in (thetas, points, travel, palm, *(a for rest in sections for a in rest
                                                  if isinstance(a, np.ndarray))):
        array.flags.writeable = False
    return _HandPaths(thetas, points, points.shape[2] // len(hand.width_offsets()), travel, palm,
                      sections)


def dilated_columns(top: np.ndarray, floor: int, depth: int, radius: float) -> np.ndarray:
    """The occupancy of columns filled from level ``floor`` up to ``top[i, j]`` (a
    column with ``top < floor`` is empty), dilated by a ball of ``radius`` voxels
    (voxel centre to voxel centre), as a ``(X, Y, depth)`` boolean grid.

    The same grid as thresholding a Euclidean distance transform of the filled
    columns, computed on the height map: every filled column holds level ``floor``,
    so the ball's reach from the columns around ``(i, j)`` is one interval, from
    ``floor`` less the deepest reach to the highest ``top`` plus its reach
    (``tests/grasping/test_feasibility.py`` checks it against scipy's transform).
    """
    X, Y = top.shape
    r = int(np.floor(radius))
    limit = radius * radius
    present = np.pad(top >= floor, r, constant_values=False)
    tops = np.pad(top.astype(np.int64), r, constant_values=-1)
    upper = np.full((X, Y), -1, dtype=np.int64)
    reach = np.full((X, Y), -1, dtype=np.int64)
    for di in range(-r, r + 1):
        for dj in range(-r, r + 1):
            rest = limit - di * di - dj * dj
            if rest < 0:
                continue
            h = int(np.floor(np.sqrt(rest)))            # the ball's half height here
            while (h + 1) ** 2 <= rest:
                h += 1
            while h * h > rest:
                h -= 1
            near = present[r + di:r + di + X, r + dj:r + dj + Y]
            upper = np.where(near, np.maximum(upper, tops[r + di:r + di + X, r + dj:r + dj + Y] + h),
                             upper)
            reach = np.where(near, np.maximum(reach, h), reach)
    lower = np.where(reach >= 0, floor - reach, depth)
    levels = np.arange(depth)
    return (levels >= lower[..., None]) & (levels <= upper[..., None])


def check_grasp(grasp: Grasp, model: ObjectModel, table_margin: float = 0.003,
                approach_step: float = 0.015, antipodal: bool = True,
                min_contact_alignment: float = 0.0) -> Feasibility:
    """The feasibility verdict and quality terms of one grasp (see the module).

    ``antipodal=False`` leaves the antipodal term at 0. With
    ``min_contact_alignment`` > 0 (and normals in ``model``) a finger whose predicted
    contact lies on an observed face turned away from the closing direction by more
    than ``arccos(min_contact_alignment)`` rejects the grasp: a finger that meets
    the top of a low object, not its side, pushes it down or rolls it away."""
    return check_grasps([grasp], model, table_margin, approach_step, antipodal,
                        min_contact_alignment)[0]


def check_grasps(grasps: Sequence[Grasp], model: ObjectModel, table_margin: float = 0.003,
                 approach_step: float = 0.015, antipodal: bool = True,
                 min_contact_alignment: float = 0.0) -> list[Feasibility]:
    """:func:`check_grasp` of many grasps of one object: the same verdicts, from one
    compiled sweep over all of them and one batch of contact normals."""
    grasps = list(grasps)
    if not grasps:
        return []
    R_obj = model.frame.rotation
    origin = model.frame.origin
    G = len(grasps)
    # gripper frame -> object frame, for all grasps at once: the gripper's columns are
    # (closing x approach, closing, approach), as Grasp.rotation_matrix writes them
    approach = np.array([g.approach for g in grasps], dtype=np.float64).reshape(G, 3)
    closing = np.array([g.closing for g in grasps], dtype=np.float64).reshape(G, 3)
    gripper = np.empty((G, 3, 3))
    gripper[:, 0, 0] = closing[:, 1] * approach[:, 2] - closing[:, 2] * approach[:, 1]
    gripper[:, 1, 0] = closing[:, 2] * approach[:, 0] - closing[:, 0] * approach[:, 2]
    gripper[:, 2, 0] = closing[:, 0] * approach[:, 1] - closing[:, 1] * approach[:, 0]
    gripper[:, :, 1] = closing
    gripper[:, :, 2] = approach
    Rs = np.ascontiguousarray(_rotate_rows(gripper.transpose(0, 2, 1), R_obj).transpose(0, 2, 1))
    positions = np.array([g.position for g in grasps], dtype=np.float64).reshape(G, 3)
    ps = np.ascontiguousarray(_rotate_rows(positions - origin, R_obj))
    distances = np.linalg.norm(
        np.array([g.pre_grasp_position for g in grasps], dtype=np.float64).reshape(G, 3)
        - positions, axis=1)
    # a preshaped hand approaches with its fingers at that angle and closes from there
    starts = np.array([model.start_index(g.preshape) for g in grasps], dtype=np.int64)
    # the approach positions behind each grasp (one array per distinct distance)
    steps: dict[float, np.ndarray] = {}
    offsets = [steps.setdefault(float(d), -np.arange(0.0, float(d) + 1e-9, approach_step))
               for d in distances]
    n_offsets = np.array([len(row) for row in offsets], dtype=np.int64)
    # the object's up (z) in the gripper frame sets how far below its centre line
    # each finger point's surface reaches: one set of drops per distinct orientation
    _, first, which = np.unique(np.round(Rs[:, 2, :], 9), axis=0, return_index=True,
                                return_inverse=True)
    which = np.ascontiguousarray(which.reshape(-1), dtype=np.int64)
    drops = [model.drops(Rs[g, 2]) for g in first]
    padded = np.zeros((G, int(n_offsets.max())))
    for g, row in enumerate(offsets):
        padded[g, :len(row)] = row
    codes, wheres, values, indices, contacts, lowests = hand_sweep_many(
        model.paths, np.ascontiguousarray(np.stack(drops)), which, model.palm, Rs, ps, padded,
        n_offsets, starts, model.grid, model.travel, model.lo, model.voxel,
        model.table, table_margin, model.chain)
    # 3. quality: nearer the vertical line through the centre of mass (its proxy,
    # ObjectModel.centre_of_mass) the object turns less in the hand
    half = 0.5 * np.asarray(model.frame.extent, float)
    reach = float(np.hypot(half[0], half[1])) or 1.0
    # the observed faces under the contacts, against the closing direction
    feasible = np.flatnonzero(codes == 0)
    check_faces = min_contact_alignment > 0.0 and model.has_normals
    alignment = np.zeros((G, contacts.shape[1]))
    # and against the vertical: a squeeze on a face that slopes up or down (a lying
    # cylinder above or below its equator) presses the object down out of the hand
    # or up out of it, where friction cannot hold it
    incline = np.full(G, np.nan)
    if len(feasible) and (antipodal or model.has_normals):
        F = contacts.shape[1]
        normals = model.contact_normals(contacts[feasible].reshape(-1, 3))
        alignment[feasible] = _alignment(normals, np.repeat(Rs[feasible, :, 1], F, axis=0),
                                         len(normals)).reshape(len(feasible), F)
        # the largest over the seen contacts (fmax skips NaN; all unseen stays NaN)
        incline[feasible] = np.fmax.reduce(np.abs(normals[:, 2]).reshape(len(feasible), F),
                                           axis=1)
    terms = (_side_mean(alignment, model.hand.sides) if antipodal else np.zeros(G)).tolist()
    # the terms of every grasp at once, element by element as for one grasp alone
    centre = model.centre_of_mass
    centred = (1.0 - np.minimum(1.0, np.hypot(ps[:, 0] - centre[0], ps[:, 1] - centre[1])
                                / reach)).tolist()
    clearance = np.minimum(1.0, (lowests - table_margin) / CLEARANCE_SCALE).tolist()
    world = _rotate_rows(contacts, R_obj.T) + origin
    angles = model.thetas[starts[:, None] + indices]
    worst = alignment.argmin(axis=1)
    aside = (alignment[np.arange(G), worst] < min_contact_alignment).tolist() if check_faces \
        else [False] * G
    verdicts = []
    for g, code in enumerate(codes.tolist()):
        if code:
            verdicts.append(_rejection(code, int(wheres[g]), float(values[g]), offsets[g],
                                       table_margin))
            continue
        if aside[g]:
            finger = int(worst[g])
            verdicts.append(Feasibility(
                False, CONTACT_NOT_SIDE,
                f"finger {finger + 1} would meet a face {_degrees(alignment[g, finger]):.0f} "
                "degrees from the closing direction (the object's top, not its side; needs "
                f"at most {_degrees(min_contact_alignment):.0f})"))
            continue
        verdicts.append(Feasibility(True, None, "", world[g], angles[g], terms[g], centred[g],
                                    clearance[g], contacts[g], float(incline[g])))
    return verdicts


def _rotate_rows(rows: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """``rows @ rotation`` over the last axis, summed term by term: the same bits for a
    row whatever else is in the batch (a matrix product's kernel, chosen by the
    batch's size and memory alignment, may round differently), so a grasp checked
    alone and among others gets the same verdict."""
    return (rows[..., 0:1] * rotation[0] + rows[..., 1:2] * rotation[1]
            + rows[..., 2:3] * rotation[2])


def _rejection(code: int, where: int, value: float, offsets: np.ndarray,
               table_margin: float) -> Feasibility:
    """The verdict of a sweep that failed with ``code`` (see ``_kernels._sweep``)."""
    if code == 1:
        return Feasibility(False, APPROACH_COLLISION,
                           f"the open fingers meet the object {abs(offsets[where]):.3f} m before "
                           "the grasp pose (object wider than the opening there, or in the way)")
    if code == 2:
        return Feasibility(False, APPROACH_COLLISION,
                           "the palm meets the object before the grasp pose (grasp too deep)")
    if code == 3:
        what = ("fingers", "palm")[where]
        return Feasibility(False, APPROACH_TABLE,
                           f"the open hand's {what} would come {value:.3f} m above the table on "
                           f"approach (needs {table_margin:.3f} m)")
    if code == 4:
        return Feasibility(False, FINGER_MISSES,
                           f"finger {where + 1} closes to its limit without meeting the object "
                           "(the object is too thin or too low where this finger passes)")
    return Feasibility(False, FINGER_TABLE,
                       f"finger {where + 1} would reach {value:.3f} m above the table before "
                       f"it meets the object (needs {table_margin:.3f} m): the object is too "
                       "low for this grasp")


def _alignment(normals: np.ndarray, direction, n: int) -> np.ndarray:
    """``|n . direction|`` of each row of ``normals`` (0.5, unknown, for a NaN row).
    The products are summed over the whole array (rows of normals as
    :meth:`ObjectModel.contact_normals` lays them out, directions contiguous): the
    kernel NumPy picks depends on the memory layout and rounds by it, so one
    layout for every call gives a contact the same bits whatever else is checked."""
    out = np.full(n, 0.5)
    seen = np.flatnonzero(~np.isnan(normals[:, 0]))
    if len(seen):
        direction = np.ascontiguousarray(np.broadcast_to(np.asarray(direction, float),
                                                         normals.shape))
        out[seen] = np.abs(np.einsum("ij,ij->i", normals, direction)[seen])
    return out


def _side_mean(alignment: np.ndarray, sides) -> np.ndarray:
    """The mean over the hand's two sides of the per-finger alignments (last axis)."""
    sides = np.asarray(sides)
    return 0.5 * (alignment[..., sides > 0].mean(axis=-1) + alignment[..., sides < 0].mean(axis=-1))


def _degrees(alignment: float) -> float:
    return float(np.degrees(np.arccos(np.clip(alignment, 0.0, 1.0))))


def check_grasp_reference(grasp: Grasp, model: ObjectModel, table_margin: float = 0.003,
                          approach_step: float = 0.015) -> Feasibility:
    """The same checks in plain NumPy, one step at a time: the reference the tests
    compare :func:`check_grasp` (one compiled sweep) with."""
    hand = model.hand
    R_obj = model.frame.rotation
    origin = model.frame.origin
    # gripper frame -> object frame
    R = R_obj.T @ grasp.rotation_matrix()
    p = R_obj.T @ (np.asarray(grasp.position, float) - origin)
    approach = R[:, 2]
    n_fingers = len(hand.sides)
    start = model.start_index(grasp.preshape)
    thetas = model.thetas[start:]
    paths = model.paths[:, start:] @ R.T + p                # (F, T, S, 3), object frame
    # the fingers' surface below each centre-line point, along the object's up
    drops = np.stack([hand.section_drops(f, *hand.finger_lines(f, thetas)[1:], R[2])
                      for f in range(n_fingers)])

    # 1. the open hand's approach from the pre-grasp pose
    distance = float(np.linalg.norm(np.asarray(grasp.pre_grasp_position) - grasp.position))
    offsets = -np.arange(0.0, distance + 1e-9, approach_step)
    open_hand = paths[:, 0].reshape(-1, 3)
    palm = model.palm @ R.T + p
    swept_fingers = open_hand[None] + offsets[:, None, None] * approach
    swept_palm = palm[None] + offsets[:, None, None] * approach
    hits = model.occupied(swept_fingers)
    if hits.any():
        first = int(np.argmax(hits.any(axis=1)))
        return Feasibility(False, APPROACH_COLLISION,
                           f"the open fingers meet the object {abs(offsets[first]):.3f} m before "
                           "the grasp pose (object wider than the opening there, or in the way)")
    if model.occupied(swept_palm).any():
        return Feasibility(False, APPROACH_COLLISION,
                           "the palm meets the object before the grasp pose (grasp too deep)")
    open_drops = drops[:, 0].reshape(-1)
    lowest_fingers = float((model.height(swept_fingers) - open_drops[None]).min())
    lowest_palm = float(model.height(swept_palm).min())
    if lowest_fingers < table_margin or lowest_palm < table_margin:
        what = "fingers" if lowest_fingers < table_margin else "palm"
        return Feasibility(False, APPROACH_TABLE,
                           f"the open hand's {what} would come {min(lowest_fingers, lowest_palm):.3f} m "
                           f"above the table on approach (needs {table_margin:.3f} m)")

    # 2. close every finger until it meets the object
    touching = model.occupied(paths)                       # (F, T, S)
    met = touching.any(axis=2)                             # (F, T)
    angles = np.full(n_fingers, np.nan)
    contacts = np.zeros((n_fingers, 3))
    lowest = np.inf
    for f in range(n_fingers):
        # the first event along the path decides: the table, or the end of the path
        k = int(np.argmax(met[f])) if met[f].any() else len(thetas) - 1
        low = float((model.height(paths[f, :k + 1]) - drops[f, :k + 1]).min())
        if low < table_margin:
            return Feasibility(False, FINGER_TABLE,
                               f"finger {f + 1} would reach {low:.3f} m above the table before "
                               f"it meets the object (needs {table_margin:.3f} m): the object is "
                               "too low for this grasp")
        if not met[f].any():
            return Feasibility(False, FINGER_MISSES,
                               f"finger {f + 1} closes to its limit without meeting the object "
                               "(the object is too thin or too low where this finger passes)")
        lowest = min(lowest, low)
        angles[f] = thetas[k]
        # the hits nearest the tip along the chain: where the pad presses
        along = np.flatnonzero(touching[f, k]) % model.chain
        nearest_tip = np.flatnonzero(touching[f, k])[along == along.max()]
        contacts[f] = paths[f, k][nearest_tip].mean(axis=0)

    # 3. quality
    closing = R[:, 1]
    antipodal = float(_side_mean(model.normal_alignment(contacts, closing), hand.sides))
    # nearer the vertical line through the centre of mass (its proxy,
    # ObjectModel.centre_of_mass) the object turns less in the hand
    half = 0.5 * np.asarray(model.frame.extent, float)
    reach = float(np.hypot(half[0], half[1])) or 1.0
    centred = 1.0 - min(1.0, float(np.hypot(p[0] - model.centre_of_mass[0],
                                            p[1] - model.centre_of_mass[1])) / reach)
    clearance = min(1.0, (lowest - table_margin) / CLEARANCE_SCALE)
    world = contacts @ R_obj.T + origin
    return Feasibility(True, None, "", world, angles, antipodal, centred, clearance)
