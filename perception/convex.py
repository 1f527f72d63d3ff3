"""Segmentation by local convexity: split touching and stacked objects.

Euclidean cluster extraction merges objects that touch. This stage, in the spirit of
the Locally Convex Connected Patches (LCCP) of Stein et al. (2014, "Object
Partitioning using Local Convexity", CVPR), groups the points above the table into
small surface patches (supervoxel-like: voxel-seeded clustering by position and
normal), builds the adjacency graph of the patches, cuts the edges where two
patches meet in a concave join (the convexity criterion with its angle threshold
and the sanity criterion for singular configurations), takes the connected
components of what remains, merges small fragments back into their best
neighbour, and finally splits stacked boxes where a table-parallel face separates
them.

Three joins go beyond LCCP, because a model-free view cuts some objects apart: the
two sides of an open container (the inside of its far wall, the outside of its near
wall; the walls of a tray, an open box or a book holder, which meet at concave inner
corners) are joined when their top edges lie on one rim, a circle or the outline of
a rectangle; a container's flat floor joins the walls whose outline encloses it
(``container_floor``); and the two pieces of an object that a nearer one hides in
the middle are joined when every line of sight to the gap between them is blocked
and they are of about one colour. Degenerate clusters (a few points, a line, a flat
sheet, incoherent normals) pass through unsplit.

When the cloud has colours, a fragment is merged only into a neighbour of about its
colour (``color_merge``): small objects pressed against larger ones, the commonest
merge in rendered clutter, are no longer swallowed by the fragment merging.

On the 45 labelled mOSD learn scenes (``graspling eval-segmentation
../shared/data/scenes/mosd/learn --out DIR --method convex|euclidean``, objects as
label decades, IoU >= 0.5, detection constraints applied), with the pipeline's
defaults (1 cm voxels), as first measured (best match per object, before the
one-to-one scoring and before the later changes of the defaults; with the present
defaults and C_edge judged by the image, convex gives 0.974 / 1.000 there):

===========  ==================  ==================
group        euclidean P / R     convex P / R
===========  ==================  ==================
boxes        1.000 / 1.000       1.000 / 1.000
stacked      0.818 / 0.450       1.000 / 1.000
occluded     0.833 / 0.938       1.000 / 1.000
cylindrical  0.775 / 0.816       0.973 / 0.947
all          0.869 / 0.830       0.991 / 0.982
===========  ==================  ==================

Objects split over several segments: 8.9 % (euclidean) against 0.9 %; segments
covering several objects: 9.3 % against 0 %. The two objects convex missed then
were rejected by ``C_edge`` near the table's border; in the image they are seen
whole, and ``ConstraintConfig.image_margin`` now keeps them.

Time (``benchmarks/perception_convex.py``): the stage costs about 13 ms of CPU per
mOSD scene on top of the Euclidean chain (whole chain, cloud in memory to
candidates: 48 ms CPU median, 65 ms at most, against 35 ms with Euclidean
clustering); of the stage, the patches take about half, Open3D's normals a third,
the adjacency, convexity, merges and stacking split the rest.

The entry point :func:`convex_segments` is what :func:`graspling.perception.detect_objects`
calls when ``ClusteringConfig.method == "convex"``: it takes the cloud above the
table and the table plane and returns one integer label per point (``-1`` for
points dropped as noise).

Examples
--------
>>> from graspling.perception import ClusteringConfig, DetectionConfig, detect_objects, tabletop_scene
>>> scene = tabletop_scene(seed=1, n_objects=2, image_size=(160, 120))
>>> config = DetectionConfig(clustering=ClusteringConfig(method="convex"))
>>> len(detect_objects(scene.cloud, config, up=scene.up).objects)
2
"""

from __future__ import annotations

import dataclasses
import heapq
import logging
import time
import math

import numpy as np
from scipy import sparse
from scipy.spatial import cKDTree

from graspling.config import (StageConfig, require_non_negative, require_positive,
                              require_probability)
from graspling.errors import CloudError, InvalidConfig
from . import _kernels
from .color import rgb_to_lab
from .spin_images import hybrid_normals
from .types import PointCloud, TablePlane

log = logging.getLogger(__name__)

__all__ = ["ConvexSegmentationConfig", "ConvexSegmentation", "convex_segments",
           "segment_convex"]


@dataclasses.dataclass(frozen=True)
class ConvexSegmentationConfig(StageConfig):
    """Parameters of the local-convexity segmentation (chosen on the mOSD learn scenes).

    Attributes
    ----------
    voxel_size : float
        Edge (m) of the voxel grid the points are pooled into before anything else
        (LCCP's voxel resolution, 0.0075 m in the paper). It bounds the work on a
        full-resolution cloud; on the pipeline's cloud, already downsampled to
        :class:`~graspling.perception.preprocess.PreprocessConfig`'s 0.01 m grid, it changes
        next to nothing. Smaller keeps thin parts and sharp creases but costs time
        roughly with the voxel count. The sizes below count points of the cloud
        given, as ``ClusteringConfig.min_size`` does (points of the downsampled
        cloud); scale them up for a full-resolution cloud.
    seed_size : float
        Spacing (m) of the patch seeds (LCCP's seed resolution, 0.03 m in the
        paper and here). Larger patches average away sensor noise in their normals but blur
        small objects and narrow faces into their neighbours.
    normal_radius : float
        Radius (m) of the neighbourhood the voxel normals are estimated on. Larger
        is smoother on noisy Kinect depth, smaller keeps creases sharp.
    normal_max_nn : int
        Cap on the neighbours used per normal (bounds the time on dense regions).
    spatial_weight, normal_weight : float
        Weights of the distance to the seed (in seed sizes) and of the normal
        difference ``1 - n . n_seed`` in the patch assignment (LCCP uses 1 and 4).
        A heavier normal weight makes patches stop at creases.
    patch_iterations : int
        Rounds of assignment / seed update of the patches (2-3 converge).
    connect_radius : float
        Two voxels closer than this (m) are adjacent; it is the Euclidean
        clustering tolerance of this stage (objects further apart never merge).
    concavity_angle : float
        Degrees. A concave join whose normals differ by more than this is cut
        (LCCP's beta_thresh, whose 10 degrees is the default). Lower splits more
        (below 6 the mOSD learn split's noisy round objects fall apart: precision
        0.933 at 4), higher keeps shallow creases between objects (a small object
        pressed against a larger one). Precision / recall on the rendered clutter of
        seeds 3 and 5 (``scripts/segmentation_sweep.py --parameter
        convex.concavity_angle``): 0.904 / 0.907 and 0.885 / 0.864 at 10, 0.908 /
        0.908 and 0.883 / 0.862 at 12, 0.900 / 0.898 and 0.878 / 0.859 at 15, 0.908 /
        0.887 and 0.881 / 0.846 at 25 (the earlier default); the learn split 0.974 /
        1.000 from 6 to 25 (measured before ``color_fragment_points`` and
        ``min_segment_points`` took their present values).
    sanity_check : bool
        Apply LCCP's sanity criterion: a join is also cut when the vector between
        the patches is nearly parallel to the intersection line of their planes
        (a singular, step-like configuration that looks convex by the normals alone).
    sanity_max_angle, sanity_offset, sanity_slope : float
        The threshold of the sanity criterion as a function of the normals' angle
        beta: ``theta_thresh(beta) = max_angle / (1 + exp(-slope (beta - offset)))``
        (degrees; LCCP uses 60, 25 and 0.25).
    smoothness_check : bool
        Also cut joins between nearly parallel patches that are offset along their
        normals by more than ``smoothness_threshold`` seed sizes (a step, e.g. a box
        face standing proud of its neighbour), as PCL's LCCP smoothness check does.
    smoothness_threshold : float
        See ``smoothness_check``; lower cuts more steps but also cuts noisy joins.
    min_fragment_points : int
        Segments of fewer points than this are merged into the adjacent segment they
        share the most joins with (LCCP's small-segment merging). Higher removes more
        spurious pieces (noisy rims, handles) but swallows small objects that touch a
        large one. For a cloud without colours (or ``color_merge`` 0).
    color_fragment_points : int
        ``min_fragment_points`` for a cloud with colours, where ``color_merge`` keeps
        a small object of a colour of its own apart, so larger pieces can be merged
        safely. 200, chosen with ``min_segment_points`` on the mOSD learn split
        together with the rendered clutter of seeds 3 and 5
        (``scripts/segmentation_sweep.py``; precision / recall): at 100 and 40 points
        seed 3 0.904 / 0.907, seed 5 0.885 / 0.864; at 100 and 30 0.892 / 0.918 and
        0.875 / 0.875; at 200 and 40 0.927 / 0.902 and 0.902 / 0.852; at 200 and 30
        0.916 / 0.913 and 0.891 / 0.864; at 200 and 20 0.895 / 0.921 and 0.882 /
        0.880; the learn split 0.974 / 1.000 at 30 and 40, 0.966 at 25, 0.957 at 20.
        Without colours 200 swallows a small box touching a large one.
    min_segment_points : int
        Segments still smaller than this after merging (isolated specks) are dropped
        as noise (label -1): the ``min_size`` of Euclidean clustering. 30: most small
        objects standing alone are kept (a toy brick or a lemon 1 m away covers 25-60
        voxels of 1 cm), while below 30 the specks a fragment merge leaves (a noisy
        rim of another colour) begin to count as objects (see
        ``color_fragment_points``).
    stack_split : bool
        Split a segment where a table-parallel face of it lies well below its top
        and the points above that face stand on it (stacked boxes).
    stack_min_height : float
        Metres; a stacked part must rise at least this much above the supporting face,
        and the supporting face must lie at least this high above the table.
    stack_min_face_fraction : float
        The supporting face must hold at least this fraction of the segment's points.
    stack_face_tolerance : float
        Degrees; how close to the table normal a point normal must be for the point to
        count as lying on a table-parallel face.
    container_floor : bool
        Join the floor of an open container (a tray, an open box, a soap dish) to its
        walls: the floor meets them at concave inner corners, so the convexity cuts
        it off. A segment is a floor when it is flat (its heights span at most
        ``container_rim_band``) and lies (at least 80 % of its voxels, along the
        table) inside the outline of one neighbour whose top stands at least
        ``stack_min_height`` above its own: the container (its walls joined by
        ``container_merge``), which it joins. An object standing in the container
        rises from the floor, it is not flat; two objects either side of a flat one
        (a book between two boxes) do not enclose it each alone.
    container_merge : bool
        Join the parts of an open container (bowl, pot, mug) that the view shows
        apart: the inside of its far wall and the outside of its near wall are
        neither adjacent nor convex to each other, but their top edges lie on one
        circle, the rim. Two segments are joined when they come within
        ``container_gap`` (m) of each other, their tops lie within
        ``container_rim_band`` of each other, and the points of both in that band
        below the top fit one circle to ``container_rim_tolerance`` of its radius
        (RMS distance; each side's own points too). On the learn scenes the
        containers' sides fit to at most 0.07, neighbouring objects to 0.16 or worse.
        Box-like containers (trays, open boxes, book holders) have a rectangular rim:
        the two segments are also joined when their top bands lie on the outline of one
        rectangle (the bounding rectangle, aligned with an edge of their convex hull,
        whose outline they lie closest to), to ``container_outline_tolerance`` of its
        smaller half-extent (RMS distance of each side's points, inside points counted
        by their distance to the nearest side), with half-extents between 0.02 and
        0.3 m: the walls of a corner lie on it, the filled top faces of two boxes side
        by side lie inside it (a uniformly filled rectangle gives 0.41 of the
        half-extent for a square, up to 0.58 for a long one), and two collinear pieces
        of one wall span no rectangle.
    container_gap, container_rim_band, container_rim_tolerance : float
        See ``container_merge``. A wider gap or tolerance joins more, including
        neighbouring objects of equal height.
    container_outline_tolerance : float
        See ``container_merge``. 0.25, chosen on rendered clutter (seed 3, 60 scenes)
        with the mOSD learn split: precision / recall on the clutter 0.833 / 0.824
        without the rectangular rim, 0.858 / 0.829 at 0.1, 0.873 / 0.832 at 0.2,
        0.889 / 0.837 at 0.25, 0.888 / 0.829 at 0.3 and 0.881 / 0.818 at 0.35 (past
        0.25 the stacked and complex scenes begin to join neighbours); on seed 5
        0.832 / 0.786 without, 0.850 / 0.788 at 0.25; on the learn split 0.973 /
        0.982 throughout (``scripts/segmentation_sweep.py --parameter
        convex.container_outline_tolerance``). The walls of a tray whose inside faces
        slope fit to about 0.2, so lower tolerances leave trays in pieces.
    occlusion_merge : bool
        Join the pieces of an object that a nearer object cuts in two in the view
        (a box behind a bottle): two segments whose tops and bottoms lie at the same
        heights (to ``occlusion_height_tolerance``, m), not adjacent but within
        ``occlusion_gap`` (m) of each other, and where every line of sight to the
        straight gap between them is blocked by a third segment nearer the sensor.
        Wider gaps or tolerances join more, including distinct objects of the same
        height standing behind one occluder. When the cloud has colours, the two
        pieces must also be of about one hue (``occlusion_chroma``).
    occlusion_gap, occlusion_height_tolerance : float
        See ``occlusion_merge``.
    occlusion_chroma : float
        When the cloud has colours: the largest distance of the two pieces' mean
        colours in the a*, b* plane of CIE L*a*b* (their L* left out) for
        ``occlusion_merge`` to join them; 0 turns the test off. In clutter most
        objects stand on the table at about one height, and two fruits or two boxes
        behind a bottle are not one object; the two pieces of one object differ in
        lightness, where their faces turn differently to the light, far more than in
        a*, b* (which still shrink somewhat with the lightness: one red face in
        shadow at a little over half the brightness lies about 29 away). 30, chosen on the mOSD
        learn split together with the rendered clutter of seed 3: there the pieces of
        one object differ by up to 27 (learn) and 35 (seed 3, one pair of 51), while
        31 of the 46 pairs of distinct objects that the geometry alone joined on seed 3
        differ by more; precision / recall on seed 3 0.895 / 0.869 without the test,
        the learn split's 0.974 / 1.000 unchanged.
    min_split_points : int
        Connected clusters of fewer points than this are returned unsplit (a few
        points have no reliable normals). Clusters that are a line or a flat sheet
        (by the spread of their points) or whose neighbouring normals disagree
        (mean ``|n_i . n_j|`` over the joins below ``min_normal_coherence``) also pass
        through unsplit.
    min_normal_coherence : float
        See ``min_split_points``; real surfaces give 0.8-1, isotropic noise 0.5.
    color_weight, color_scale : float
        When the cloud has colours: weight of the colour difference in the patch
        assignment, ``color_weight (Delta E / color_scale)^2`` beside the distance and
        normal terms (CIE L*a*b*, Delta E of CIE76; VCCS's colour term), so that a
        patch along the contact of two objects of different colours keeps to one of
        them. Off by default (0): with ``color_merge`` at 25 it gains nothing on the
        clutter of seed 3 (weight 3: precision / recall 0.831 / 0.810 against 0.833 /
        0.824 without) nor on the mOSD learn split (0.973 / 0.982 either way), and
        costs a little time in the patches.
    color_cut : float
        Delta E above which a join between two patches is cut whatever its shape (0,
        the default: off). On the mOSD learn split it cuts printed boxes apart
        (precision 0.97 -> 0.62 at 15, 0.82 at 22) for little gain on clutter.
    color_merge : float
        Delta E within which a fragment's colour must lie of a neighbour's for the
        fragment to be merged into it (0: any neighbour, as before). A fragment of a
        colour of its own is a small object touching a larger one (a toy against a
        box), not a noisy rim: it stays apart, and is kept when it reaches
        ``min_segment_points``. 25, chosen on rendered clutter (seed 3, 60 scenes)
        together with the mOSD learn split: precision / recall on the clutter 0.805 /
        0.774 at 0 (scored by eval-segmentation's rule for hidden and cut-off
        objects), 0.801 / 0.807 at 15, 0.833 / 0.824 at 25, 0.834 / 0.815 at 40; on
        the learn split 0.973 / 0.982 at 0, 15, 25 and 40 alike
        (``scripts/segmentation_sweep.py --parameter convex.color_merge``).
        Without colours in the cloud nothing changes.
    viewpoint : tuple of float
        Sensor position in the cloud's frame; normals are turned towards it.
    """

    voxel_size: float = 0.005
    seed_size: float = 0.03
    normal_radius: float = 0.02
    normal_max_nn: int = 30
    spatial_weight: float = 1.0
    normal_weight: float = 4.0
    patch_iterations: int = 3
    connect_radius: float = 0.015
    concavity_angle: float = 10.0
    sanity_check: bool = True
    sanity_max_angle: float = 60.0
    sanity_offset: float = 25.0
    sanity_slope: float = 0.25
    smoothness_check: bool = True
    smoothness_threshold: float = 0.25
    min_fragment_points: int = 100
    color_fragment_points: int = 200
    min_segment_points: int = 30
    stack_split: bool = True
    stack_min_height: float = 0.02
    stack_min_face_fraction: float = 0.1
    stack_face_tolerance: float = 20.0
    container_merge: bool = True
    container_floor: bool = True
    container_gap: float = 0.045
    container_rim_band: float = 0.015
    container_rim_tolerance: float = 0.1
    container_outline_tolerance: float = 0.25
    occlusion_merge: bool = True
    occlusion_gap: float = 0.15
    occlusion_height_tolerance: float = 0.015
    occlusion_chroma: float = 30.0
    min_split_points: int = 50
    min_normal_coherence: float = 0.6
    color_weight: float = 0.0
    color_scale: float = 10.0
    color_cut: float = 0.0
    color_merge: float = 25.0
    viewpoint: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def validate(self) -> None:
        owner = type(self).__name__
        require_positive(owner, voxel_size=self.voxel_size, seed_size=self.seed_size,
                         normal_radius=self.normal_radius, connect_radius=self.connect_radius,
                         sanity_max_angle=self.sanity_max_angle, sanity_slope=self.sanity_slope,
                         stack_min_height=self.stack_min_height,
                         stack_face_tolerance=self.stack_face_tolerance,
                         container_gap=self.container_gap,
                         container_rim_band=self.container_rim_band,
                         container_rim_tolerance=self.container_rim_tolerance,
                         container_outline_tolerance=self.container_outline_tolerance,
                         occlusion_gap=self.occlusion_gap,
                         occlusion_height_tolerance=self.occlusion_height_tolerance,
                         color_scale=self.color_scale)
        require_non_negative(owner, spatial_weight=self.spatial_weight,
                             color_weight=self.color_weight, color_cut=self.color_cut,
                             color_merge=self.color_merge, occlusion_chroma=self.occlusion_chroma,
                             normal_weight=self.normal_weight,
                             smoothness_threshold=self.smoothness_threshold,
                             sanity_offset=self.sanity_offset,
                             stack_min_face_fraction=self.stack_min_face_fraction)
        require_probability(owner, min_normal_coherence=self.min_normal_coherence)
        for name in ("normal_max_nn", "patch_iterations", "min_fragment_points",
                     "color_fragment_points",
                     "min_segment_points", "min_split_points"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise InvalidConfig(f"{owner}.{name} must be a non-negative integer, got {value!r}")
        if self.normal_max_nn < 3:
            raise InvalidConfig(f"{owner}.normal_max_nn must be at least 3, got {self.normal_max_nn}")
        if not 0.0 < self.concavity_angle < 90.0:
            raise InvalidConfig(f"{owner}.concavity_angle must lie in (0, 90) degrees, "
                                f"got {self.concavity_angle!r}")
        if self.seed_size < self.voxel_size:
            raise InvalidConfig(f"{owner}.seed_size ({self.seed_size}) must be at least "
                                f"voxel_size ({self.voxel_size})")
        if self.stack_min_face_fraction > 1.0:
            raise InvalidConfig(f"{owner}.stack_min_face_fraction must lie in [0, 1], "
                                f"got {self.stack_min_face_fraction!r}")
        viewpoint = np.asarray(self.viewpoint, dtype=float)
        if viewpoint.shape != (3,) or not np.isfinite(viewpoint).all():
            raise InvalidConfig(f"{owner}.viewpoint must be three finite numbers, "
                                f"got {self.viewpoint!r}")


@dataclasses.dataclass(frozen=True, eq=False)
class ConvexSegmentation:
    """What the stage computed, for pictures and diagnostics.

    ``labels`` has one entry per input point (``-1`` = dropped); the voxel, patch and
    edge arrays describe the patch graph the decision was made on; ``timings`` holds
    the seconds spent in each step.
    """

    labels: np.ndarray
    voxel_of_point: np.ndarray
    voxel_centers: np.ndarray
    voxel_normals: np.ndarray
    patch_of_voxel: np.ndarray
    patch_centers: np.ndarray
    patch_normals: np.ndarray
    patch_edges: np.ndarray          # (E, 2) patch index pairs, i < j
    edge_convex: np.ndarray          # (E,) True where the join was kept
    segment_of_patch: np.ndarray
    stack_splits: int
    timings: dict

    @property
    def n_segments(self) -> int:
        return int(self.labels.max()) + 1 if len(self.labels) and self.labels.max() >= 0 else 0


# -- voxels, normals, adjacency ------------------------------------------------
def _voxelize(points: np.ndarray, size: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pool points into a voxel grid: (voxel of each point, voxel centroids, counts)."""
    keys = np.floor((points - points.min(axis=0)) / size).astype(np.int64)
    dims = keys.max(axis=0) + 1
    linear = (keys[:, 0] * dims[1] + keys[:, 1]) * dims[2] + keys[:, 2]
    _, voxel_of_point, counts = np.unique(linear, return_inverse=True, return_counts=True)
    voxel_of_point = voxel_of_point.ravel()
    centers = np.empty((len(counts), 3))
    for axis in range(3):
        centers[:, axis] = np.bincount(voxel_of_point, points[:, axis], len(counts)) / counts
    return voxel_of_point, centers, counts


def _voxel_normals(centers: np.ndarray, config: ConvexSegmentationConfig
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Normals of the voxel centroids (Open3D's PCA over a hybrid radius / k-NN
    neighbourhood, by :func:`graspling.perception.spin_images.hybrid_normals`) turned
    towards the sensor, and a mask of the usable ones (finite,
    non-zero). Normals of patches are re-fitted later; these only seed and orient."""
    normals = hybrid_normals(centers, config.normal_radius, config.normal_max_nn, config.viewpoint)
    length = np.linalg.norm(normals, axis=1)
    valid = np.isfinite(length) & (length > 0.5)
    normals[~valid] = 0.0
    normals[valid] /= length[valid, None]
    return normals, valid


def _pairs(centers: np.ndarray, radius: float) -> np.ndarray:
    """All voxel pairs closer than ``radius`` (the adjacency graph), as ``(E, 2)``."""
    if len(centers) < 2:
        return np.empty((0, 2), dtype=np.int64)
    return cKDTree(centers).query_pairs(radius, output_type="ndarray").astype(np.int64)


def _components(n: int, edges: np.ndarray) -> np.ndarray:
    """Connected components of ``n`` nodes, numbered as SciPy's ``connected_components``."""
    edges = np.ascontiguousarray(edges, dtype=np.int64).reshape(-1, 2)
    return _kernels.connected_components(int(n), edges)


def _group_means(groups: np.ndarray, n: int, values: np.ndarray, weights: np.ndarray
                 ) -> np.ndarray:
    total = np.bincount(groups, weights, n)
    out = np.empty((n, values.shape[1]))
    for axis in range(values.shape[1]):
        out[:, axis] = np.bincount(groups, weights * values[:, axis], n)
    return out / np.maximum(total, 1e-12)[:, None]


# -- patches (supervoxel-like) -------------------------------------------------
def _patches(centers: np.ndarray, normals: np.ndarray, counts: np.ndarray,
             voxel_edges: np.ndarray, config: ConvexSegmentationConfig,
             lab: np.ndarray | None = None) -> np.ndarray:
    """Group voxels into small surface patches by position and normal.

    Seeds are one voxel per cell of a grid of ``seed_size`` (the voxel nearest the
    cell's mean); each voxel then joins the nearby seed minimising
    ``w_s (d / seed_size)^2 + w_n (1 - n . n_seed)^2`` (the distance of VCCS
    supervoxels; with ``lab`` and ``config.color_weight`` > 0 also
    ``color_weight (Delta E / color_scale)^2``, VCCS's colour term), and the seeds
    move to the mean position and normal of their voxels, for ``patch_iterations``
    rounds. A patch that is not connected in
    the voxel graph (it jumped a gap) is split into its connected parts, so that a
    patch never bridges two objects that do not touch.
    """
    n = len(centers)
    seed_size = config.seed_size
    cells = np.floor((centers - centers.min(axis=0)) / seed_size).astype(np.int64)
    dims = cells.max(axis=0) + 1
    linear = (cells[:, 0] * dims[1] + cells[:, 1]) * dims[2] + cells[:, 2]
    _, cell_of_voxel = np.unique(linear, return_inverse=True)
    cell_of_voxel = cell_of_voxel.ravel()
    n_cells = int(cell_of_voxel.max()) + 1
    cell_mean = _group_means(cell_of_voxel, n_cells, centers, counts.astype(float))
    gap = np.linalg.norm(centers - cell_mean[cell_of_voxel], axis=1)
    order = np.lexsort((gap, cell_of_voxel))
    first = np.r_[True, cell_of_voxel[order][1:] != cell_of_voxel[order][:-1]]
    seeds = order[first]
    seed_pos, seed_nrm = centers[seeds].copy(), normals[seeds].copy()
    use_color = lab is not None and config.color_weight > 0
    seed_lab = lab[seeds].copy() if use_color else None
    n_seeds = len(seeds)
    # Each voxel chooses among the seeds nearest to it at the start (SLIC's search
    # window), so the tree is queried once; the seeds then move within it.
    k = min(8, n_seeds)
    _, near = cKDTree(seed_pos).query(centers, k=k)
    near = near.reshape(n, k)
    weights = counts.astype(float)
    assignment = cell_of_voxel
    for _ in range(max(config.patch_iterations, 1)):
        dist_sq = np.sum((centers[:, None, :] - seed_pos[near]) ** 2, axis=2)
        cos = np.einsum("nj,nkj->nk", normals, seed_nrm[near])
        cost = (config.spatial_weight * dist_sq / seed_size ** 2
                + config.normal_weight * (1.0 - cos) ** 2)
        if use_color:
            cost += config.color_weight * np.sum(
                (lab[:, None, :] - seed_lab[near]) ** 2, axis=2) / config.color_scale ** 2
        assignment = near[np.arange(n), np.argmin(cost, axis=1)]
        members = np.bincount(assignment, minlength=n_seeds) > 0
        if use_color:
            seed_lab[members] = _group_means(assignment, n_seeds, lab, weights)[members]
        moved = _group_means(assignment, n_seeds, centers, weights)
        summed = _group_means(assignment, n_seeds, normals, weights)
        length = np.linalg.norm(summed, axis=1)
        seed_pos[members] = moved[members]
        update = members & (length > 1e-9)
        seed_nrm[update] = summed[update] / length[update, None]
    # Keep only joins inside a patch and split patches into their connected parts.
    inside = voxel_edges[assignment[voxel_edges[:, 0]] == assignment[voxel_edges[:, 1]]]
    return _components(n, inside)


def _patch_normals(patch_of_voxel: np.ndarray, n_patch: int, centers: np.ndarray,
                   normals: np.ndarray, normal_ok: np.ndarray, weight: np.ndarray,
                   patch_centers: np.ndarray, config: ConvexSegmentationConfig
                   ) -> tuple[np.ndarray, np.ndarray]:
    """A normal per patch, and whether it can be trusted.

    The plane fitted to the patch's own voxels (smallest principal axis of their
    scatter) is sharper than the mean of the voxel normals, which are estimated on a
    wider neighbourhood and so blur a crease into a bevel; the mean voxel normal only
    orients it and stands in where the patch is too small or too thin to fit a plane.
    A patch whose voxel normals disagree (their mean has length below 0.5) has no
    reliable normal.
    """
    mean = _group_means(patch_of_voxel, n_patch, normals, weight * normal_ok)
    length = np.linalg.norm(mean, axis=1)
    ok = length > 0.5
    mean = mean / np.maximum(length, 1e-12)[:, None]
    offset = centers - patch_centers[patch_of_voxel]
    total = np.maximum(np.bincount(patch_of_voxel, weight, n_patch), 1e-12)
    cov = np.empty((n_patch, 3, 3))
    for r in range(3):
        for c in range(r, 3):
            cov[:, r, c] = cov[:, c, r] = np.bincount(
                patch_of_voxel, weight * offset[:, r] * offset[:, c], n_patch) / total
    values, vectors = np.linalg.eigh(cov)
    fitted = vectors[:, :, 0]
    voxels = np.bincount(patch_of_voxel, minlength=n_patch)
    # a plane needs a few voxels spread in two directions
    planar = (voxels >= 4) & (np.sqrt(np.maximum(values[:, 1], 0.0)) > 0.5 * config.voxel_size)
    sign = np.where(np.einsum("ij,ij->i", fitted, mean) < 0.0, -1.0, 1.0)
    out = np.where(planar[:, None], fitted * sign[:, None], mean)
    return out, ok


# -- the convexity of a join (Stein et al. 2014, Sec. 3) -----------------------
def join_is_convex(c1: np.ndarray, n1: np.ndarray, c2: np.ndarray, n2: np.ndarray,
                   config: ConvexSegmentationConfig) -> np.ndarray:
    """Decide for each join between two patches whether it is kept (convex or flat).

    Parameters
    ----------
    c1, n1, c2, n2 : (E, 3) arrays
        Centroids and unit normals of the two patches of each join.
    config : ConvexSegmentationConfig

    Returns
    -------
    (E,) bool
        True where the join is kept.

    Notes
    -----
    With ``d = (c1 - c2) / |c1 - c2|`` a join is convex when ``(n1 - n2) . d > 0``
    (the basic criterion of LCCP: the angle of n1 to d is smaller than that of n2).
    A concave join is still kept when the normals differ by less than
    ``concavity_angle`` (beta_thresh; sensor noise on a flat or slightly curved
    surface). The sanity criterion cuts a join whose connecting vector lies within
    ``theta_thresh(beta)`` of the intersection line ``s = n1 x n2`` of the two
    planes: then the patches do not meet along a crease but sit side by side along
    it, a singular configuration where the criterion above is meaningless.
    ``theta_thresh`` rises as a sigmoid of beta, so that nearly parallel patches,
    whose ``s`` is noise, are never cut by it.

    Examples
    --------
    >>> import numpy as np
    >>> cfg = ConvexSegmentationConfig()
    >>> top, side = np.array([[0, 0, 1.0]]), np.array([[1.0, 0, 0]])
    >>> bool(join_is_convex(np.array([[0, 0, 0.01]]), top, np.array([[0.01, 0, 0]]), side, cfg)[0])
    True
    >>> bool(join_is_convex(np.array([[-0.01, 0, 0]]), top, np.array([[0, 0, 0.01]]), -side, cfg)[0])
    False
    """
    delta = c1 - c2
    length = np.linalg.norm(delta, axis=1)
    d = delta / np.maximum(length, 1e-12)[:, None]
    cos_beta = np.clip(np.einsum("ij,ij->i", n1, n2), -1.0, 1.0)
    beta = np.degrees(np.arccos(cos_beta))
    convex = np.einsum("ij,ij->i", n1 - n2, d) > 0.0
    keep = convex | (beta < config.concavity_angle)
    if config.sanity_check:
        s = np.cross(n1, n2)
        s_len = np.linalg.norm(s, axis=1)
        cos_theta = np.abs(np.einsum("ij,ij->i", s, d)) / np.maximum(s_len, 1e-12)
        theta = np.degrees(np.arccos(np.clip(cos_theta, 0.0, 1.0)))
        theta_thresh = config.sanity_max_angle / (
            1.0 + np.exp(-config.sanity_slope * (beta - config.sanity_offset)))
        keep &= ~((s_len > 1e-9) & (theta < theta_thresh))
    if config.smoothness_check:
        # A step between nearly parallel patches: each centroid lies off the other's
        # plane by more than the threshold (in seed sizes).
        off1 = np.abs(np.einsum("ij,ij->i", delta, n2))
        off2 = np.abs(np.einsum("ij,ij->i", delta, n1))
        step = np.minimum(off1, off2) > config.smoothness_threshold * config.seed_size
        keep &= ~(step & (beta < config.concavity_angle))
    return keep


# -- merging fragments ----------------------------------------------------------
def _merge_fragments(segment: np.ndarray, sizes: np.ndarray, seg_edges: np.ndarray,
                     weights: np.ndarray, min_points: int, colors: np.ndarray | None = None,
                     max_color_difference: float = 0.0) -> np.ndarray:
    """Merge segments smaller than ``min_points`` into the neighbour they share the
    most joins with (smallest first, repeatedly), as LCCP merges small segments. With
    ``colors`` (one L*a*b* mean per segment) and ``max_color_difference`` > 0 only
    neighbours within that Delta E of the fragment's colour qualify, and a fragment
    with none stays apart; a merged segment's colour is the size-weighted mean of its
    parts."""
    n = len(sizes)
    if n < 2 or len(seg_edges) == 0 or min_points <= 0:
        return np.arange(n)
    adjacency = sparse.coo_matrix(
        (np.r_[weights, weights], (np.r_[seg_edges[:, 0], seg_edges[:, 1]],
                                    np.r_[seg_edges[:, 1], seg_edges[:, 0]])),
        shape=(n, n)).tocsr()
    neighbours = [dict(zip(adjacency.indices[adjacency.indptr[i]:adjacency.indptr[i + 1]].tolist(),
                           adjacency.data[adjacency.indptr[i]:adjacency.indptr[i + 1]].tolist()))
                  for i in range(n)]
    parent = np.arange(n)
    size = sizes.astype(np.int64).copy()
    guard = colors is not None and max_color_difference > 0
    if guard:
        colors = np.array(colors, dtype=np.float64)
    pending = sorted((int(size[i]), i) for i in range(n) if size[i] < min_points)
    heapq.heapify(pending)
    while pending:
        s, i = heapq.heappop(pending)
        if parent[i] != i or size[i] != s or size[i] >= min_points or not neighbours[i]:
            continue
        options = neighbours[i].items()
        if guard:
            options = [(k, w) for k, w in options
                       if np.linalg.norm(colors[k] - colors[i]) <= max_color_difference]
            if not options:
                continue  # no neighbour of its colour: a small object, not a fragment
        target = max(options, key=lambda kv: (kv[1], size[kv[0]]))[0]
        if guard:
            colors[target] = (size[target] * colors[target] + size[i] * colors[i]) / (
                size[target] + size[i])
        parent[i] = target
        size[target] += size[i]
        for other, w in neighbours[i].items():
            if other == target:
                continue
            neighbours[other].pop(i, None)
            neighbours[other][target] = neighbours[other].get(target, 0) + w
            neighbours[target][other] = neighbours[target].get(other, 0) + w
        neighbours[target].pop(i, None)
        neighbours[i] = {}
        if size[target] < min_points:
            heapq.heappush(pending, (int(size[target]), target))
    # Resolve chains of merges.
    while True:
        grand = parent[parent]
        if np.array_equal(grand, parent):
            return parent
        parent = grand


# -- stacked boxes ----------------------------------------------------------------
def _stack_split(heights: np.ndarray, up: np.ndarray, uv: np.ndarray,
                 config: ConvexSegmentationConfig) -> np.ndarray | None:
    """Find a table-parallel face that carries the rest of a segment.

    ``heights`` are the voxels' heights above the table, ``up`` the cosine of their
    normals to the table normal, ``uv`` their coordinates in the table plane. Returns
    a boolean mask of the voxels standing on the face (the upper object), or None
    when there is no such face. The face must be a level of upward-facing voxels
    holding at least ``stack_min_face_fraction`` of the segment, at least
    ``stack_min_height`` above the table, with at least as many voxels again rising
    ``stack_min_height`` above it; and it must lie beside what stands on it, not
    inside it (the bottom of a bowl or a mug is a face enclosed by its own walls), and
    the walls of what stands on it must end at the face.
    """
    n = len(heights)
    face = up > math.cos(math.radians(config.stack_face_tolerance))
    if face.sum() < config.stack_min_face_fraction * n:
        return None
    bin_size = 2.0 * config.voxel_size
    face_index = np.flatnonzero(face)
    levels = np.floor(heights[face_index] / bin_size).astype(np.int64)
    values, counts = np.unique(levels, return_counts=True)
    # a face spreads over two bins when its height falls near a bin border
    following = np.r_[counts[1:], 0] * (np.diff(values, append=values[-1] + 2) == 1)
    mass = counts + following
    for k in np.argsort(-mass, kind="stable"):
        if mass[k] < config.stack_min_face_fraction * n:
            break
        on_face = np.zeros(n, dtype=bool)
        on_face[face_index[(levels == values[k]) | (levels == values[k] + 1)]] = True
        level = float(np.median(heights[on_face]))
        if level < config.stack_min_height:
            continue
        upper = heights > level + 0.5 * config.stack_min_height
        if upper.sum() < config.stack_min_face_fraction * n:
            continue
        if heights[upper].max() < level + config.stack_min_height:
            continue
        # A face that slopes (a lying book tilted on what it leans on) goes on up into
        # what looks like an upper part: that part is the same face, not an object on it
        distance = _plane_distance(uv[on_face], heights[on_face], uv[upper], heights[upper],
                                   math.cos(math.radians(config.stack_face_tolerance)))
        if np.mean(distance < 0.5 * config.stack_min_height) > 0.5:
            continue
        # A face seen inside the footprint of what rises above it is enclosed by it
        # (the bottom of a bowl or a mug); a supporting face is seen where the object
        # on it does not cover it, so outside its footprint.
        if np.mean(_inside_hull(uv[upper], uv[on_face], margin=config.voxel_size)) > 0.5:
            continue
        # What stands on the face ends there: the walls of the upper part do not go
        # on down past the face (which is what a taller object standing beside a lower
        # one looks like). Look under the lowest band of the upper part.
        bottom = upper & (heights < level + 0.5 * config.stack_min_height + bin_size)
        below = heights < level - bin_size
        if bottom.any() and below.any():
            gap, _ = cKDTree(uv[below]).query(uv[bottom], distance_upper_bound=config.seed_size / 2)
            if np.mean(np.isfinite(gap)) > 0.5:
                continue
        return upper
    return None


def _plane_distance(face_uv: np.ndarray, face_heights: np.ndarray, uv: np.ndarray,
                    heights: np.ndarray, min_up: float) -> np.ndarray:
    """The distances of the points ``(uv, heights)`` from the least-squares plane of
    the face points ``(face_uv, face_heights)`` (all in the table's frame), or from the
    level plane through the face where that plane's normal is less than ``min_up``
    (a cosine) up: a narrow strip of face does not fix its tilt."""
    face = np.column_stack([face_uv, face_heights])
    centre = face.mean(axis=0)
    normal = np.linalg.svd(face - centre, full_matrices=False)[2][-1]
    if abs(normal[2]) < min_up:
        normal = np.array([0.0, 0.0, 1.0])
    return np.abs((np.column_stack([uv, heights]) - centre) @ normal)


def _inside_hull(polygon_points: np.ndarray, queries: np.ndarray, margin: float = 0.0
                 ) -> np.ndarray:
    """Which ``queries`` lie inside the 2-D convex hull of ``polygon_points`` shrunk by
    ``margin`` (all False when the hull is degenerate)."""
    from scipy.spatial import ConvexHull, QhullError

    inside = np.zeros(len(queries), dtype=bool)
    if len(polygon_points) < 3 or len(queries) == 0:
        return inside
    try:
        hull = ConvexHull(polygon_points)
    except QhullError:
        return inside
    return np.all(queries @ hull.equations[:, :2].T + hull.equations[:, 2] <= -margin, axis=1)


def _rim_fit(uv: np.ndarray) -> tuple[float, float]:
    """Least-squares circle through 2-D points (Kasa's algebraic fit): ``(radius,
    RMS distance of the points from the circle)``; ``(0, inf)`` when ill-posed."""
    if len(uv) < 6:
        return 0.0, math.inf
    design = np.column_stack([2.0 * uv, np.ones(len(uv))])
    target = np.einsum("ij,ij->i", uv, uv)
    (a, b, c), *_ = np.linalg.lstsq(design, target, rcond=None)
    radius_sq = c + a * a + b * b
    if not np.isfinite(radius_sq) or radius_sq <= 0.0:
        return 0.0, math.inf
    radius = math.sqrt(radius_sq)
    residual = np.linalg.norm(uv - [a, b], axis=1) - radius
    return radius, float(np.sqrt(np.mean(residual ** 2)))


def _rim_rectangle(uv: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """The rectangle whose outline 2-D points lie closest to: among the bounding
    rectangles aligned with an edge of the points' convex hull (rotating calipers, as
    for the smallest-area rectangle, which the outline of an L or a U need not give),
    the one of least RMS distance from its outline. Returns ``(centre, axes,
    half_extents)``, ``axes`` its two unit directions as rows and ``half_extents``
    sorted ascending, or None when ill-posed."""
    from scipy.spatial import ConvexHull, QhullError

    if len(uv) < 6:
        return None
    try:
        corners = uv[ConvexHull(uv).vertices]
    except QhullError:
        return None
    edges = np.roll(corners, -1, axis=0) - corners
    angles = np.unique(np.round(np.mod(np.arctan2(edges[:, 1], edges[:, 0]), math.pi / 2), 3))
    # the orientations are scored on an even subsample (bounds the time on long rims),
    # all at once; the extents come from the hull, which holds the extreme points
    sample = uv[::max(1, len(uv) // 128)]
    cos, sin = np.cos(angles), np.sin(angles)
    frames = np.stack([np.stack([cos, sin], axis=1), np.stack([-sin, cos], axis=1)], axis=1)
    extreme = corners @ frames.transpose(0, 2, 1)
    low, high = extreme.min(axis=1), extreme.max(axis=1)
    centres, halves = 0.5 * (low + high), 0.5 * (high - low)
    local = np.abs(sample @ frames.transpose(0, 2, 1) - centres[:, None, :])
    rms = np.sqrt(np.mean(_outline_distance(local, halves[:, None, :]) ** 2, axis=1))
    k = int(np.argmin(rms))
    order = np.argsort(halves[k])
    return centres[k] @ frames[k], frames[k][order], halves[k][order]


def _rectangle_rms(rectangle: tuple[np.ndarray, np.ndarray, np.ndarray], uv: np.ndarray
                   ) -> float:
    """RMS distance of 2-D points from the outline of a rectangle ``(centre, axes,
    half_extents)`` (points inside it: the distance to its nearest side)."""
    centre, axes, half = rectangle
    local = np.abs((uv - centre) @ axes.T)
    return float(np.sqrt(np.mean(_outline_distance(local, half) ** 2)))


def _outline_distance(local: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Distance of points from the outline of a centred rectangle, from their absolute
    coordinates ``local`` along its axes (last axis) and its ``half`` extents: to the
    nearest side for a point inside, to the rectangle for one outside."""
    inside = np.min(half - local, axis=-1)
    outside = np.linalg.norm(np.maximum(local - half, 0.0), axis=-1)
    return np.where(inside >= 0.0, inside, outside)


def _rims_on_one_outline(rim_a: np.ndarray, rim_b: np.ndarray, tolerance: float,
                         outline_tolerance: float,
                         side_rms: tuple[float, float] | None = None) -> bool:
    """Whether the top edges of two segments (2-D points along the table) lie on one
    rim: one circle (a bowl, a pot, a mug) or the outline of one rectangle (a tray, an
    open box, a book holder), to ``tolerance`` of its radius or of its smaller
    half-extent (RMS distance of the points of both and of each side alone).
    ``side_rms``: each side's own circle-fit RMS, when the caller has it (it pairs
    one segment with many)."""
    rim = np.r_[rim_a, rim_b]
    radius, rms = _rim_fit(rim)
    limit = tolerance * radius
    # each side alone must be an arc of a circle too, not a filled top face
    if 0.02 <= radius <= 0.3 and rms <= limit:
        if side_rms is None:
            side_rms = (_rim_fit(rim_a)[1], _rim_fit(rim_b)[1])
        if max(side_rms) <= limit:
            return True
    rectangle = _rim_rectangle(rim)
    if rectangle is None:
        return False
    half = rectangle[2]
    if not (0.02 <= half[0] and half[1] <= 0.3):
        return False
    # each side's points on the outline too: a filled top face lies inside it
    limit = outline_tolerance * half[0]
    return max(_rectangle_rms(rectangle, rim_a), _rectangle_rms(rectangle, rim_b)) <= limit


def _container_pairs(seg_of_voxel: np.ndarray, centers: np.ndarray, heights: np.ndarray,
                     uv: np.ndarray, config: ConvexSegmentationConfig) -> list[tuple[int, int]]:
    """Pairs of segments that are the two sides of one open container (see
    ``ConvexSegmentationConfig.container_merge``)."""
    n_seg = int(seg_of_voxel.max()) + 1 if len(seg_of_voxel) else 0
    members = [np.flatnonzero(seg_of_voxel == s) for s in range(n_seg)]
    tops = [float(np.percentile(heights[m], 98)) if len(m) else -math.inf for m in members]
    rims = [m[heights[m] > top - config.container_rim_band] for m, top in zip(members, tops)]
    low = [centers[m].min(axis=0) if len(m) else None for m in members]
    high = [centers[m].max(axis=0) if len(m) else None for m in members]
    # a segment's k-d tree and its rim's own circle fit, computed the first time a pair
    # needs them (most pairs fail the cheap tests before)
    trees: dict[int, cKDTree] = {}
    fits: dict[int, float] = {}

    def side_rms(s: int) -> float:
        if s not in fits:
            fits[s] = _rim_fit(uv[rims[s]])[1]
        return fits[s]

    pairs = []
    for a in range(n_seg):
        for b in range(a + 1, n_seg):
            if len(rims[a]) < 3 or len(rims[b]) < 3:
                continue
            if abs(tops[a] - tops[b]) > config.container_rim_band:
                continue
            if (np.any(low[a] > high[b] + config.container_gap)
                    or np.any(low[b] > high[a] + config.container_gap)):
                continue
            if a not in trees:
                trees[a] = cKDTree(centers[members[a]])
            gap = trees[a].query(centers[members[b]],
                                 distance_upper_bound=config.container_gap)[0]
            if not np.isfinite(gap).any():
                continue
            if _rims_on_one_outline(uv[rims[a]], uv[rims[b]], config.container_rim_tolerance,
                                    config.container_outline_tolerance,
                                    (side_rms(a), side_rms(b))):
                pairs.append((a, b))
    return pairs


def _floor_pairs(seg_of_voxel: np.ndarray, heights: np.ndarray, uv: np.ndarray,
                 voxel_edges: np.ndarray, config: ConvexSegmentationConfig
                 ) -> list[tuple[int, int]]:
    """Pairs (floor, container) of a container's floor and the segment whose walls
    enclose it (see ``ConvexSegmentationConfig.container_floor``)."""
    n_seg = int(seg_of_voxel.max()) + 1 if len(seg_of_voxel) else 0
    if n_seg < 2 or len(voxel_edges) == 0:
        return []
    members = [np.flatnonzero(seg_of_voxel == s) for s in range(n_seg)]
    tops = np.array([np.percentile(heights[m], 98) if len(m) else -np.inf for m in members])
    spans = np.array([tops[s] - np.percentile(heights[m], 2) if len(m) else np.inf
                      for s, m in enumerate(members)])
    # the distinct pairs of adjacent segments (a scene has thousands of voxel joins)
    seg_edges, _ = _segment_graph(seg_of_voxel, voxel_edges, np.ones(len(voxel_edges)))
    neighbours: dict[int, set[int]] = {}
    for a, b in seg_edges.tolist():
        neighbours.setdefault(a, set()).add(b)
        neighbours.setdefault(b, set()).add(a)
    pairs = []
    for floor in range(n_seg):
        if spans[floor] > config.container_rim_band or len(members[floor]) < 3:
            continue
        walls = sorted((c for c in neighbours.get(floor, ())
                        if tops[c] >= tops[floor] + config.stack_min_height
                        and len(members[c]) >= 3), key=lambda c: -len(members[c]))
        for wall in walls:
            # one container's walls (joined by its rim) enclose the floor on their own;
            # two objects either side of a flat one do not, each alone
            if np.mean(_inside_hull(uv[members[wall]], uv[members[floor]])) >= 0.8:
                pairs.append((floor, wall))
                break
    return pairs


def _occlusion_pairs(seg_of_voxel: np.ndarray, centers: np.ndarray, heights: np.ndarray,
                     config: ConvexSegmentationConfig, samples: int = 9,
                     seg_lab: np.ndarray | None = None) -> list[tuple[int, int]]:
    """Pairs of segments that are the two visible pieces of one occluded object (see
    ``ConvexSegmentationConfig.occlusion_merge``); with ``seg_lab`` (each segment's
    mean L*a*b* colour) the pieces' chroma must differ by at most
    ``occlusion_chroma``."""
    n_seg = int(seg_of_voxel.max()) + 1 if len(seg_of_voxel) else 0
    if n_seg < 3:
        return []
    viewpoint = np.asarray(config.viewpoint, dtype=float)
    rays = centers - viewpoint
    depth = np.linalg.norm(rays, axis=1)
    directions = rays / np.maximum(depth, 1e-12)[:, None]
    sight = cKDTree(directions)
    members = [np.flatnonzero(seg_of_voxel == s) for s in range(n_seg)]
    tol = config.occlusion_height_tolerance
    tops = [np.percentile(heights[m], 98) for m in members]
    bottoms = [np.percentile(heights[m], 2) for m in members]
    trees = [cKDTree(centers[m]) for m in members]
    pairs = []
    for a in range(n_seg):
        for b in range(a + 1, n_seg):
            if abs(tops[a] - tops[b]) > tol or abs(bottoms[a] - bottoms[b]) > tol:
                continue
            if seg_lab is not None and float(np.linalg.norm(seg_lab[a, 1:] - seg_lab[b, 1:])) \
                    > config.occlusion_chroma:
                continue
            gap, nearest = trees[a].query(centers[members[b]],
                                          distance_upper_bound=config.occlusion_gap)
            if not np.isfinite(gap).any():
                continue
            k = int(np.argmin(gap))
            if gap[k] <= 2.0 * config.connect_radius:
                continue  # adjacent: kept apart by the convexity cuts, not by occlusion
            pa, pb = centers[members[a][nearest[k]]], centers[members[b][k]]
            t = np.linspace(0.0, 1.0, samples + 2)[1:-1, None]
            gap_points = pa + t * (pb - pa)
            gap_rays = gap_points - viewpoint
            gap_depth = np.linalg.norm(gap_rays, axis=1)
            hidden = 0
            for q, (ray, d) in enumerate(zip(gap_rays, gap_depth)):
                angle = 1.5 * max(config.voxel_size, config.connect_radius) / max(d, 1e-6)
                seen = np.asarray(sight.query_ball_point(ray / d, angle), dtype=np.int64)
                front = seen[(depth[seen] < d - 2.0 * config.connect_radius)
                             & (seg_of_voxel[seen] != a) & (seg_of_voxel[seen] != b)]
                hidden += bool(len(front))
            if hidden == samples:
                pairs.append((a, b))
    return pairs


def _degenerate(centers: np.ndarray, normals: np.ndarray, normal_ok: np.ndarray,
                edges: np.ndarray, n_points: int, config: ConvexSegmentationConfig
                ) -> str | None:
    """Why a connected cluster must pass through unsplit, or None when it can be split.

    ``centers``/``normals``/``normal_ok`` are the cluster's voxels, ``edges`` its
    voxel joins (indices into them), ``n_points`` its number of input points."""
    if n_points < config.min_split_points or len(centers) < 4:
        return "too few points"
    if normal_ok.mean() < 0.5:
        return "bad normals"
    spread = np.sqrt(np.maximum(np.linalg.eigvalsh(np.cov(centers.T)), 0.0))
    if spread[1] < config.voxel_size:
        return "line"
    if spread[0] < 0.2 * config.voxel_size:
        return "flat sheet"
    both = normal_ok[edges[:, 0]] & normal_ok[edges[:, 1]]
    if both.any():
        e = edges[both]
        coherence = np.abs(np.einsum("ij,ij->i", normals[e[:, 0]], normals[e[:, 1]])).mean()
        if coherence < config.min_normal_coherence:
            return f"incoherent normals (mean |cos| {coherence:.2f})"
    return None


# -- the stage --------------------------------------------------------------------
def _resolve_config(config) -> ConvexSegmentationConfig:
    if config is None:
        return ConvexSegmentationConfig()
    if isinstance(config, ConvexSegmentationConfig):
        return config
    if isinstance(config, dict):
        return ConvexSegmentationConfig.from_dict(config)
    # a DetectionConfig (or any configuration) carrying this stage's as ``.convex``
    if hasattr(config, "convex"):
        return _resolve_config(config.convex)
    raise InvalidConfig(f"convex segmentation needs a ConvexSegmentationConfig, got "
                        f"{type(config).__name__}")


def _empty_result(n_points: int, timings: dict) -> ConvexSegmentation:
    none = np.empty(0, dtype=np.int64)
    return ConvexSegmentation(np.full(n_points, -1, dtype=np.int64),
                              np.zeros(n_points, dtype=np.int64), np.empty((0, 3)),
                              np.empty((0, 3)), none, np.empty((0, 3)), np.empty((0, 3)),
                              np.empty((0, 2), dtype=np.int64), np.empty(0, dtype=bool),
                              none, 0, timings)


def _segment_graph(segment: np.ndarray, patch_edges: np.ndarray, joins: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Joins between segments: unique pairs and the number of voxel joins behind each."""
    sa, sb = segment[patch_edges[:, 0]], segment[patch_edges[:, 1]]
    between = sa != sb
    if not between.any():
        return np.empty((0, 2), dtype=np.int64), np.empty(0)
    n = int(segment.max()) + 1
    low, high = np.minimum(sa[between], sb[between]), np.maximum(sa[between], sb[between])
    keys, inverse = np.unique(low * n + high, return_inverse=True)
    edges = np.column_stack([keys // n, keys % n])
    return edges, np.bincount(inverse.ravel(), joins[between])


def segment_convex(cloud_above: PointCloud | np.ndarray, plane: TablePlane,
                   config: ConvexSegmentationConfig | None = None) -> ConvexSegmentation:
    """Segment the points above the table at concave joins and stacking faces.

    Parameters
    ----------
    cloud_above : PointCloud or (N, 3) array
        The points above the table (the output of the prism), in the sensor frame.
    plane : TablePlane
        The table, normal pointing up.
    config : ConvexSegmentationConfig, optional

    Returns
    -------
    ConvexSegmentation
        Per-point labels and the patch graph behind them.

    Raises
    ------
    CloudError
        When the points are not a finite ``(N, 3)`` array.
    InvalidConfig
        When ``plane`` or ``config`` is not what is expected.
    """
    config = _resolve_config(config)
    cloud = PointCloud.from_any(cloud_above)
    points = cloud.points
    if not np.isfinite(points).all():
        raise CloudError("convex segmentation needs finite points; drop NaN/inf first")
    if not isinstance(plane, TablePlane):
        raise InvalidConfig(f"plane must be a TablePlane, got {type(plane).__name__}")
    timings: dict[str, float] = {}
    clock = time.perf_counter()

    def lap(name: str) -> None:
        nonlocal clock
        now = time.perf_counter()
        timings[name] = now - clock
        clock = now

    if len(points) == 0:
        return _empty_result(0, timings)
    voxel_of_point, centers, counts = _voxelize(points, config.voxel_size)
    n_vox = len(centers)
    lap("voxels")
    if n_vox >= 3:
        normals, normal_ok = _voxel_normals(centers, config)
    else:
        normals, normal_ok = np.zeros((n_vox, 3)), np.zeros(n_vox, dtype=bool)
    lap("normals")
    voxel_edges = _pairs(centers, config.connect_radius)
    cluster_of_voxel = _components(n_vox, voxel_edges)
    lap("adjacency")
    use_color = cloud.colors is not None and (
        config.color_weight > 0 or config.color_cut > 0 or config.color_merge > 0
        or (config.occlusion_merge and config.occlusion_chroma > 0))
    if use_color:
        voxel_lab = rgb_to_lab(_group_means(voxel_of_point, n_vox, cloud.colors,
                                            np.ones(len(points))))
    else:
        voxel_lab = None
    patch_of_voxel = _patches(centers, normals, counts, voxel_edges, config, voxel_lab)
    n_patch = int(patch_of_voxel.max()) + 1
    weight = counts.astype(float)
    patch_centers = _group_means(patch_of_voxel, n_patch, centers, weight)
    patch_normals, patch_ok = _patch_normals(patch_of_voxel, n_patch, centers, normals,
                                             normal_ok, weight, patch_centers, config)
    patch_points = np.bincount(patch_of_voxel, counts, n_patch)
    lap("patches")

    a, b = patch_of_voxel[voxel_edges[:, 0]], patch_of_voxel[voxel_edges[:, 1]]
    cross = a != b
    if cross.any():
        low, high = np.minimum(a[cross], b[cross]), np.maximum(a[cross], b[cross])
        keys, joins = np.unique(low * n_patch + high, return_counts=True)
        patch_edges = np.column_stack([keys // n_patch, keys % n_patch])
    else:
        patch_edges, joins = np.empty((0, 2), dtype=np.int64), np.empty(0, dtype=np.int64)
    i, j = patch_edges[:, 0], patch_edges[:, 1]
    keep = join_is_convex(patch_centers[i], patch_normals[i], patch_centers[j],
                          patch_normals[j], config)
    keep |= ~(patch_ok[i] & patch_ok[j])  # no reliable normal: no evidence to cut
    if use_color and config.color_cut > 0:
        patch_lab = _group_means(patch_of_voxel, n_patch, voxel_lab, weight)
        keep &= np.linalg.norm(patch_lab[i] - patch_lab[j], axis=1) <= config.color_cut
    # Degenerate clusters pass through unsplit: keep every join inside them.
    n_clusters = int(cluster_of_voxel.max()) + 1
    splittable = np.ones(n_clusters, dtype=bool)
    order = np.argsort(cluster_of_voxel, kind="stable")
    bounds = np.searchsorted(cluster_of_voxel[order], np.arange(n_clusters + 1))
    edge_cluster = cluster_of_voxel[voxel_edges[:, 0]]
    edge_order = np.argsort(edge_cluster, kind="stable")
    edge_bounds = np.searchsorted(edge_cluster[edge_order], np.arange(n_clusters + 1))
    local = np.empty(n_vox, dtype=np.int64)
    for c in range(n_clusters):
        members = order[bounds[c]:bounds[c + 1]]
        local[members] = np.arange(len(members))
        edges = local[voxel_edges[edge_order[edge_bounds[c]:edge_bounds[c + 1]]]]
        reason = _degenerate(centers[members], normals[members], normal_ok[members], edges,
                             int(counts[members].sum()), config)
        if reason is not None:
            splittable[c] = False
            log.debug("cluster %d (%d voxels) passes unsplit: %s", c, len(members), reason)
    cluster_of_patch = np.empty(n_patch, dtype=np.int64)
    cluster_of_patch[patch_of_voxel] = cluster_of_voxel
    keep |= ~splittable[cluster_of_patch[i]]
    lap("convexity")

    segment = _components(n_patch, patch_edges[keep])
    seg_points = np.bincount(segment, patch_points)
    seg_edges, seg_weights = _segment_graph(segment, patch_edges, joins)
    seg_lab = None
    if use_color and config.color_merge > 0:
        seg_lab = _group_means(segment[patch_of_voxel], len(seg_points), voxel_lab, weight)
    merged = _merge_fragments(segment, seg_points, seg_edges, seg_weights,
                              config.min_fragment_points if seg_lab is None
                              else config.color_fragment_points, seg_lab, config.color_merge)
    segment = np.unique(merged[segment], return_inverse=True)[1].ravel()
    seg_of_voxel = segment[patch_of_voxel]
    lap("segments")

    # the voxels in the table's frame: heights above it and (u, v) along it, shared by
    # the stack split and the container and occlusion merges
    heights = plane.distance(centers)
    uv = centers @ plane.basis()[:, :2]
    stack_splits = 0
    if config.stack_split:
        up = (normals @ plane.normal) * normal_ok
        next_label = int(seg_of_voxel.max()) + 1
        queue = list(range(next_label))
        depth = dict.fromkeys(queue, 0)
        while queue:
            s = queue.pop()
            members = np.flatnonzero(seg_of_voxel == s)
            if (counts[members].sum() < config.min_split_points or depth[s] >= 3
                    or not splittable[cluster_of_voxel[members[0]]]):
                continue
            upper = _stack_split(heights[members], up[members], uv[members], config)
            if upper is None:
                continue
            seg_of_voxel[members[upper]] = next_label
            depth[s] += 1
            depth[next_label] = depth[s]
            queue += [s, next_label]
            next_label += 1
            stack_splits += 1
    lap("stacks")

    if config.container_merge and n_vox:
        pairs = _container_pairs(seg_of_voxel, centers, heights, uv, config)
        if pairs:
            n_seg = int(seg_of_voxel.max()) + 1
            joined = _components(n_seg, np.asarray(pairs, dtype=np.int64))
            seg_of_voxel = joined[seg_of_voxel]
            log.debug("joined %d container side(s)", len(pairs))
    if config.container_floor and n_vox:
        pairs = _floor_pairs(seg_of_voxel, heights, uv, voxel_edges, config)
        if pairs:
            n_seg = int(seg_of_voxel.max()) + 1
            seg_of_voxel = _components(n_seg, np.asarray(pairs, dtype=np.int64))[seg_of_voxel]
            log.debug("joined %d container floor(s)", len(pairs))
    lap("containers")

    if config.occlusion_merge and n_vox:
        occ_lab = None
        if use_color and config.occlusion_chroma > 0:
            occ_lab = _group_means(seg_of_voxel, int(seg_of_voxel.max()) + 1, voxel_lab, weight)
        pairs = _occlusion_pairs(seg_of_voxel, centers, heights, config, seg_lab=occ_lab)
        if pairs:
            n_seg = int(seg_of_voxel.max()) + 1
            seg_of_voxel = _components(n_seg, np.asarray(pairs, dtype=np.int64))[seg_of_voxel]
            log.debug("joined %d piece(s) of occluded objects", len(pairs))
    lap("occlusions")

    sizes = np.bincount(seg_of_voxel, counts)
    kept = np.flatnonzero(sizes >= config.min_segment_points)
    # deterministic numbering: larger segments first, ties by their first voxel
    first = np.full(len(sizes), n_vox)
    np.minimum.at(first, seg_of_voxel, np.arange(n_vox))
    kept = kept[np.lexsort((first[kept], -sizes[kept]))]
    relabel = np.full(len(sizes), -1, dtype=np.int64)
    relabel[kept] = np.arange(len(kept))
    labels = relabel[seg_of_voxel[voxel_of_point]]
    segment_of_patch = np.empty(n_patch, dtype=np.int64)
    segment_of_patch[patch_of_voxel] = relabel[seg_of_voxel]
    lap("labels")
    log.debug("convex segmentation: %d points, %d voxels, %d patches, %d joins (%d cut), "
              "%d segments, %d stack splits", len(points), n_vox, n_patch, len(patch_edges),
              int((~keep).sum()), len(kept), stack_splits)
    return ConvexSegmentation(labels, voxel_of_point, centers, normals, patch_of_voxel,
                              patch_centers, patch_normals, patch_edges, keep,
                              segment_of_patch, stack_splits, timings)


def convex_segments(cloud_above: PointCloud | np.ndarray, plane: TablePlane,
                    config=None) -> np.ndarray:
    """Labels of the local-convexity segmentation, one per point of ``cloud_above``.

    The hook of :func:`graspling.perception.detect_objects` for ``ClusteringConfig.method ==
    "convex"``. ``config`` is a :class:`ConvexSegmentationConfig`, a mapping of its
    fields, an object carrying one as ``.convex`` (``DetectionConfig``; None there
    means the defaults), or None for the defaults. Labels are ``0..K-1`` (largest
    segment first) and ``-1`` for points dropped as noise.
    """
    return segment_convex(cloud_above, plane, config).labels
