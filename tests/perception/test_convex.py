"""Local-convexity segmentation: the convexity and sanity criteria, touching and
stacked boxes split, degenerate clusters passed through, real mOSD scenes better
than Euclidean clustering."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from graspling.errors import CloudError, InvalidConfig
from graspling.perception.convex import (ConvexSegmentationConfig, _merge_fragments, _stack_split,
                               convex_segments, join_is_convex, segment_convex)
from graspling.perception.types import PointCloud, TablePlane
from tests.helpers import shared_path

# -- a small ray-cast scene of boxes on a table, seen by a Kinect-like camera --------
EYE = np.array([0.25, -0.55, 0.5])


def _camera_pose() -> np.ndarray:
    forward = -EYE / np.linalg.norm(EYE)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    return np.column_stack([right, down, forward])  # camera axes in the world


def render_boxes(boxes, size=(320, 240), noise=0.0005, seed=0, table=True):
    """Ray-cast axis-aligned boxes ``(x0, y0, z0, x1, y1, z1)`` (world, table top z=0).

    Returns the organised camera-frame cloud (NaN where nothing is hit), the label of
    each point (0 nothing, 1 table, 2 + k box k) and the table plane in camera frame.
    """
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    meshes = []
    if table:
        top = o3d.geometry.TriangleMesh.create_box(1.0, 1.0, 0.02)
        top.translate((-0.5, -0.5, -0.02))
        meshes.append(top)
    for x0, y0, z0, x1, y1, z1 in boxes:
        box = o3d.geometry.TriangleMesh.create_box(x1 - x0, y1 - y0, z1 - z0)
        box.translate((x0, y0, z0))
        meshes.append(box)
    for mesh in meshes:
        scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(mesh))
    rot = _camera_pose()
    width, height = size
    focal = 525.0 * width / 640.0
    u, v = np.meshgrid(np.arange(width) + 0.5, np.arange(height) + 0.5)
    dirs = np.stack([(u - width / 2) / focal, (v - height / 2) / focal, np.ones_like(u)], -1)
    dirs = dirs.reshape(-1, 3)
    rays = np.hstack([np.broadcast_to(EYE, dirs.shape), dirs @ rot.T]).astype(np.float32)
    hit = scene.cast_rays(o3d.core.Tensor(rays))
    t = hit["t_hit"].numpy().astype(np.float64)
    geometry = hit["geometry_ids"].numpy().astype(np.int64)
    rng = np.random.default_rng(seed)
    depth = np.where(np.isfinite(t), t, np.nan) * (1.0 + rng.normal(size=t.shape) * noise)
    points = dirs * depth[:, None]
    offset = 1 if table else 2
    labels = np.where(np.isfinite(t), geometry + offset, 0)
    up = rot.T @ np.array([0.0, 0.0, 1.0])
    plane = TablePlane(up, EYE[2])  # world z = 0  <=>  up_cam . p_cam + eye_z = 0
    return points, labels, plane


def objects_above(boxes, **kwargs):
    """The points of the boxes at least 1 cm above the table (as the prism gives)."""
    points, labels, plane = render_boxes(boxes, **kwargs)
    keep = (labels >= 2) & (plane.distance(np.nan_to_num(points)) > 0.01)
    return points[keep], labels[keep], plane


def best_iou(truth: np.ndarray, found: np.ndarray) -> np.ndarray:
    """For each true object, the IoU of the segment that overlaps it best."""
    out = []
    for obj in np.unique(truth):
        t = truth == obj
        out.append(max((np.sum(t & (found == s)) / np.sum(t | (found == s))
                        for s in np.unique(found[found >= 0])), default=0.0))
    return np.array(out)


# -- configuration ----------------------------------------------------------------
def test_config_defaults_are_documented_values_and_round_trip():
    config = ConvexSegmentationConfig()
    assert config.concavity_angle == 10.0 and config.seed_size == 0.03
    assert config.sanity_max_angle == 60.0 and config.sanity_offset == 25.0
    assert config.container_outline_tolerance == 0.25
    assert (config.min_fragment_points, config.color_fragment_points, config.min_segment_points) \
        == (100, 200, 30)
    assert config.occlusion_chroma == 30.0 and config.container_floor
    assert ConvexSegmentationConfig.from_dict(config.to_dict()) == config


@pytest.mark.parametrize("change", [
    {"voxel_size": 0.0}, {"seed_size": 0.001}, {"concavity_angle": 95.0},
    {"concavity_angle": 0.0}, {"min_fragment_points": -1}, {"min_split_points": 2.5},
    {"normal_max_nn": 2}, {"viewpoint": (0.0, np.nan, 0.0)}, {"min_normal_coherence": 1.5},
    {"stack_min_face_fraction": 2.0}, {"connect_radius": -0.01},
    {"container_outline_tolerance": 0.0}, {"color_fragment_points": -5},
    {"occlusion_chroma": -1.0}])
def test_config_rejects_bad_values(change):
    with pytest.raises(InvalidConfig):
        ConvexSegmentationConfig(**change)


def test_config_is_found_on_a_detection_config():
    from graspling.perception.detection import DetectionConfig

    points, _, plane = objects_above([(-0.06, -0.03, 0, 0.0, 0.03, 0.06)])
    custom = ConvexSegmentationConfig(min_segment_points=10 ** 6)  # drops everything
    labels = convex_segments(points, plane, DetectionConfig(convex=custom))
    assert np.all(labels == -1)
    assert np.all(convex_segments(points, plane, DetectionConfig()) == 0)
    with pytest.raises(InvalidConfig):
        convex_segments(points, plane, config=3.0)


# -- the convexity of one join ------------------------------------------------------
CFG = ConvexSegmentationConfig()


def _one(c1, n1, c2, n2, config=CFG):
    as2 = (lambda v: np.asarray([v], dtype=float))
    n1, n2 = as2(n1), as2(n2)
    n1 /= np.linalg.norm(n1)
    n2 /= np.linalg.norm(n2)
    return bool(join_is_convex(as2(c1), n1, as2(c2), n2, config)[0])


def test_box_edge_is_convex_and_table_corner_is_concave():
    # top face and side face of a box meet in a convex edge
    assert _one([0, 0, 0.02], [0, 0, 1], [0.02, 0, 0], [1, 0, 0])
    # a box's side standing on the table: concave, 90 degrees, cut
    assert not _one([-0.02, 0, 0], [0, 0, 1], [0, 0, 0.02], [-1, 0, 0])


def test_shallow_concavity_below_the_threshold_is_kept():
    # a face tilted 6 degrees up towards its flat neighbour: a shallow concave join
    tilt = np.radians(6.0)
    tilted = [-np.sin(tilt), 0.0, np.cos(tilt)]
    flat_patch, tilted_patch = [-0.02, 0, 0], [0.02, 0, 0.0021]
    assert _one(flat_patch, [0, 0, 1], tilted_patch, tilted)           # 6 < 10 degrees
    assert not _one(flat_patch, [0, 0, 1], tilted_patch, tilted,
                    ConvexSegmentationConfig(concavity_angle=4.0))      # 6 > 4 degrees


def test_sanity_criterion_cuts_a_join_along_the_crease_line():
    # Two faces of a 90 degree crease along y; the patches sit side by side *along*
    # the crease (connecting vector parallel to n1 x n2): singular, cut when checked.
    # The centroids are offset a little across the crease, so the basic criterion
    # alone calls the join convex; the sanity criterion sees the singular geometry.
    n1, n2 = [0, 0, 1], [1, 0, 0]
    c1, c2 = [0, 0, 0], [0.002, 0.03, -0.002]
    assert _one(c1, n1, c2, n2, ConvexSegmentationConfig(sanity_check=False))
    assert not _one(c1, n1, c2, n2)
    # the same faces meeting across the crease are a plain convex edge
    assert _one([0, 0, 0.02], n1, [0.02, 0, 0], n2)


def test_smoothness_check_cuts_a_step_between_parallel_faces():
    # two horizontal patches, one 2 cm higher than the other (a step)
    assert not _one([0, 0, 0], [0, 0, 1], [0.03, 0, 0.02], [0, 0, 1])
    assert _one([0, 0, 0], [0, 0, 1], [0.03, 0, 0.02], [0, 0, 1],
                ConvexSegmentationConfig(smoothness_check=False))


unit = st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1)).filter(
    lambda v: 0.1 < np.linalg.norm(v))
point = st.tuples(st.floats(-0.1, 0.1), st.floats(-0.1, 0.1), st.floats(-0.1, 0.1))


@settings(max_examples=150, deadline=None)
@given(c1=point, n1=unit, c2=point, n2=unit, angle=st.floats(0, 2 * np.pi),
       shift=point)
def test_join_decision_is_symmetric_and_rigid_invariant(c1, n1, c2, n2, angle, shift):
    if np.linalg.norm(np.subtract(c1, c2)) < 1e-3:
        return
    base = _one(c1, n1, c2, n2)
    assert _one(c2, n2, c1, n1) == base
    cos, sin = np.cos(angle), np.sin(angle)
    rot = np.array([[cos, -sin, 0], [sin, cos, 0], [0, 0, 1]])
    moved = _one(rot @ c1 + shift, rot @ n1, rot @ c2 + shift, rot @ n2)
    # only decisions sitting exactly on a threshold may flip by rounding
    assert moved == base or _near_threshold(c1, n1, c2, n2)


def _near_threshold(c1, n1, c2, n2) -> bool:
    n1 = np.asarray(n1) / np.linalg.norm(n1)
    n2 = np.asarray(n2) / np.linalg.norm(n2)
    d = np.subtract(c1, c2)
    d = d / np.linalg.norm(d)
    beta = np.degrees(np.arccos(np.clip(n1 @ n2, -1, 1)))
    return abs((n1 - n2) @ d) < 1e-9 or abs(beta - CFG.concavity_angle) < 1e-6


# -- fragments -----------------------------------------------------------------------
def test_small_fragment_merges_into_the_neighbour_it_shares_most_joins_with():
    sizes = np.array([5.0, 200.0, 300.0, 3.0])
    edges = np.array([[0, 1], [0, 2], [1, 2]])
    weights = np.array([1.0, 3.0, 9.0])
    parent = _merge_fragments(np.arange(4), sizes, edges, weights, min_points=50)
    assert parent.tolist() == [2, 1, 2, 3]  # segment 3 has no neighbour: stays alone


def test_fragment_merging_chains_until_big_enough():
    sizes = np.array([10.0, 10.0, 500.0])
    edges = np.array([[0, 1], [1, 2]])
    parent = _merge_fragments(np.arange(3), sizes, edges, np.array([5.0, 1.0]), min_points=50)
    assert parent.tolist() == [2, 2, 2]


# -- synthetic scenes --------------------------------------------------------------------
TOUCHING = [(-0.10, -0.04, 0.0, 0.0, 0.04, 0.12),    # a tall box
            (0.0, -0.02, 0.0, 0.08, 0.05, 0.07)]     # a lower one pressed against it


def test_touching_boxes_are_split_where_euclidean_clustering_merges_them():
    from graspling.perception.clustering import euclidean_clusters

    points, truth, plane = objects_above(TOUCHING)
    euclid = euclidean_clusters(points, tolerance=0.01, min_size=50)
    assert len(np.unique(euclid[euclid >= 0])) == 1
    labels = convex_segments(points, plane)
    assert len(np.unique(labels[labels >= 0])) == 2
    assert best_iou(truth, labels).min() > 0.9


def test_stacked_box_is_split_from_the_box_it_stands_on():
    stack = [(-0.10, -0.07, 0.0, 0.10, 0.07, 0.06), (-0.07, -0.02, 0.06, 0.03, 0.05, 0.14)]
    points, truth, plane = objects_above(stack)
    result = segment_convex(points, plane)
    assert result.n_segments == 2
    assert best_iou(truth, result.labels).min() > 0.9


def test_stack_split_alone_separates_a_stack_when_no_join_is_cut():
    stack = [(-0.10, -0.07, 0.0, 0.10, 0.07, 0.06), (-0.07, -0.02, 0.06, 0.03, 0.05, 0.14)]
    points, truth, plane = objects_above(stack)
    # with every join kept (no concavity cut, no checks) only the stacking face splits
    lenient = dict(concavity_angle=89.9, sanity_check=False, smoothness_check=False)
    merged = segment_convex(points, plane, ConvexSegmentationConfig(stack_split=False, **lenient))
    assert merged.n_segments == 1
    split = segment_convex(points, plane, ConvexSegmentationConfig(**lenient))
    assert split.stack_splits == 1 and split.n_segments == 2
    assert best_iou(truth, split.labels).min() > 0.8


def test_stack_split_leaves_the_bottom_of_a_bowl_alone():
    # a ring wall around an upward-facing bottom: the face is enclosed by what rises above
    angle = np.linspace(0, 2 * np.pi, 120, endpoint=False)
    ring = np.column_stack([np.cos(angle), np.sin(angle)]) * 0.06
    heights_wall = np.repeat(np.linspace(0.03, 0.09, 12), len(angle))
    uv_wall = np.tile(ring, (12, 1))
    rng = np.random.default_rng(0)
    uv_bottom = rng.uniform(-0.04, 0.04, (600, 2))
    heights = np.r_[heights_wall, np.full(600, 0.03)]
    up = np.r_[np.zeros(len(heights_wall)), np.ones(600)]
    uv = np.vstack([uv_wall, uv_bottom])
    assert _stack_split(heights, up, uv, CFG) is None
    # the same face beside the wall instead of inside it is a stacking face
    upper = _stack_split(heights, up, np.vstack([uv_wall, uv_bottom + [0.2, 0.0]]), CFG)
    # what rises above the face (at 0.03 m) goes up; the face stays with what is below
    assert upper is not None
    assert np.array_equal(upper, heights > 0.03 + 0.5 * CFG.stack_min_height)


def test_stack_split_leaves_a_sloping_face_whole():
    # the top of a book lying tilted by 13 degrees: upward-facing voxels rising 6 cm
    # across it, one face, with nothing standing on it
    rng = np.random.default_rng(1)
    uv = rng.uniform([-0.12, -0.08], [0.12, 0.08], (2000, 2))
    slope = math.tan(math.radians(13.0))
    heights = 0.03 + slope * (uv[:, 0] + 0.12)
    up = np.full(len(uv), math.cos(math.radians(13.0)))
    assert _stack_split(heights, up, uv, CFG) is None
    # a box standing on a face tilted by 3 degrees, beside the face's seen part, is
    # still split off: its walls do not lie on the face's plane
    tilt = math.tan(math.radians(3.0))
    face_h = 0.03 + tilt * (uv[:, 0] + 0.12)
    box_uv = rng.uniform([0.13, -0.03], [0.19, 0.03], (800, 2))
    box_h = 0.03 + tilt * 0.25 + rng.uniform(0.0, 0.06, 800)
    upper = _stack_split(np.r_[face_h, box_h], np.r_[np.ones(len(uv)), np.zeros(800)],
                         np.vstack([uv, box_uv]), CFG)
    assert upper is not None and upper[len(uv):].mean() > 0.9


def test_single_box_stays_one_segment_and_labels_are_deterministic():
    points, truth, plane = objects_above([(-0.05, -0.04, 0.0, 0.05, 0.04, 0.15)])
    first = convex_segments(points, plane)
    assert np.all(first == 0)
    assert np.array_equal(first, convex_segments(points.copy(), plane))


@settings(max_examples=5, deadline=None)
@given(seed=st.integers(0, 2 ** 32 - 1))
def test_labels_do_not_depend_on_the_order_of_the_points(seed):
    points, _, plane = objects_above(TOUCHING)
    base = convex_segments(points, plane)
    order = np.random.default_rng(seed).permutation(len(points))
    assert np.array_equal(convex_segments(points[order], plane), base[order])


def test_the_detection_chain_uses_the_convex_method_on_request():
    from graspling.perception.clustering import ClusteringConfig
    from graspling.perception.detection import DetectionConfig, detect_objects

    points, labels, plane = render_boxes(TOUCHING, size=(320, 240))
    cloud = PointCloud(points, grid_shape=(240, 320))
    up = plane.normal
    found = {}
    for method in ("euclidean", "convex"):
        config = DetectionConfig(clustering=ClusteringConfig(method=method))
        found[method] = detect_objects(cloud, config, up=up).objects
    assert len(found["euclidean"]) == 1
    assert len(found["convex"]) == 2
    for obj in found["convex"]:
        truth = labels[obj.cloud.grid_indices()]
        assert np.bincount(truth).max() / len(truth) > 0.9


def test_an_object_seen_whole_near_the_table_s_edge_is_kept_in_an_image():
    from graspling.perception.detection import DetectionConfig, detect_objects

    # a box 1.5 cm from the table's left edge, well inside the image
    points, labels, plane = render_boxes([(-0.485, 0.0, 0.0, -0.40, 0.06, 0.06)], size=(320, 240))
    rows, cols = np.divmod(np.flatnonzero(labels == 2), 320)
    assert min(rows.min(), cols.min(), 239 - rows.max(), 319 - cols.max()) > 10
    image = PointCloud(points, grid_shape=(240, 320))
    for resolution in ("full", "voxel"):
        config = DetectionConfig(object_resolution=resolution)
        assert [c.kept for c in detect_objects(image, config, up=plane.normal).candidates] == [True]
    # the same points without their image: the hull alone judges, and C_edge rejects it
    loose = PointCloud(points[np.isfinite(points).all(axis=1)])
    [candidate] = detect_objects(loose, DetectionConfig(), up=plane.normal).candidates
    assert not candidate.kept and candidate.reject_reason.startswith("C_edge")


# -- degenerate input passes through unsplit ---------------------------------------------
PLANE = TablePlane([0.0, 0.0, 1.0], 0.8)  # table at z = -0.8, sensor at the origin


def test_flat_sheet_line_and_noise_blob_pass_through_unsplit(rng):
    sheet = np.column_stack([rng.uniform(-0.1, 0.1, 3000), rng.uniform(-0.1, 0.1, 3000),
                             np.full(3000, -0.75) + rng.normal(0, 3e-4, 3000)])
    line = np.column_stack([np.linspace(-0.1, 0.1, 400), np.zeros(400), np.full(400, -0.7)])
    blob = rng.uniform(-0.03, 0.03, (3000, 3)) + [0.3, 0.0, -0.7]
    for points in (sheet, line, blob):
        labels = convex_segments(points, PLANE)
        assert np.all(labels == 0), np.unique(labels)


def test_few_points_and_repeated_points_never_fail():
    few = np.array([[0.0, 0.0, -0.7], [0.001, 0.0, -0.7], [0.0, 0.002, -0.7]])
    config = ConvexSegmentationConfig(min_segment_points=1)
    assert convex_segments(few, PLANE, config).tolist() == [0, 0, 0]
    assert convex_segments(few, PLANE).tolist() == [-1, -1, -1]  # below min_segment_points
    same = np.tile([[0.1, 0.1, -0.7]], (500, 1))
    assert np.all(convex_segments(same, PLANE) == 0)
    assert convex_segments(few[:1], PLANE, config).tolist() == [0]
    assert convex_segments(np.empty((0, 3)), PLANE).shape == (0,)


def test_two_degenerate_clusters_side_by_side_keep_their_own_labels(rng):
    line = np.column_stack([np.linspace(-0.1, 0.1, 400), np.zeros(400), np.full(400, -0.7)])
    blob = rng.uniform(-0.03, 0.03, (3000, 3)) + [0.3, 0.0, -0.7]
    labels = convex_segments(np.vstack([line, blob]), PLANE)
    assert len(set(labels[:400])) == 1 and len(set(labels[400:])) == 1
    assert labels[0] != labels[400]


def test_bad_input_gives_named_errors():
    with pytest.raises(CloudError):
        convex_segments(np.array([[0.0, np.nan, 0.0]] * 10), PLANE)
    with pytest.raises(CloudError):
        convex_segments(np.zeros((10, 2)), PLANE)
    with pytest.raises(InvalidConfig):
        convex_segments(np.zeros((10, 3)), plane=(0, 0, 1, 0))


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(0, 400), scale=st.floats(0.001, 0.3))
def test_random_clouds_never_fail_and_labels_are_consistent(seed, n, scale):
    points = np.random.default_rng(seed).normal(size=(n, 3)) * scale + [0, 0, -0.7]
    labels = convex_segments(points, PLANE, ConvexSegmentationConfig(min_segment_points=1))
    assert labels.shape == (n,)
    if n:
        kept = np.unique(labels[labels >= 0])
        assert kept.tolist() == list(range(len(kept)))  # 0..K-1, no gaps


# -- real scenes -------------------------------------------------------------------------
def _mosd_scene(index: int):
    import open3d as o3d

    path = shared_path("scenes", "mosd", "learn", f"learn{index}.pcd")
    cloud = o3d.t.io.read_point_cloud(str(path))
    points = cloud.point["positions"].numpy().astype(np.float64)
    labels = cloud.point["label"].numpy().ravel().astype(np.int64)
    return PointCloud(points, grid_shape=(480, 640)), labels


def _recall_precision(scene, truth_labels):
    from graspling.perception.detection import scene_labels

    found = scene_labels(scene, len(truth_labels)) - 2  # -2 nothing, -1 table
    truth = np.where(truth_labels >= 20, truth_labels // 10, 0)
    objects = [o for o in np.unique(truth) if o > 0]
    segments = [s for s in np.unique(found) if s >= 0]
    iou = np.array([[np.sum((truth == o) & (found == s)) / np.sum((truth == o) | (found == s))
                     for s in segments] for o in objects]).reshape(len(objects), len(segments))
    recall = float(np.mean(iou.max(axis=1) >= 0.5)) if segments else 0.0
    precision = float(np.mean(iou.max(axis=0) >= 0.5)) if segments else 0.0
    return recall, precision


@pytest.mark.slow
@pytest.mark.parametrize("index", [17, 19, 20, 25])
def test_real_stacked_and_touching_scenes_are_better_than_euclidean(index):
    from graspling.perception.clustering import ClusteringConfig
    from graspling.perception.detection import DetectionConfig, detect_objects

    cloud, truth = _mosd_scene(index)
    scores = {}
    for method in ("euclidean", "convex"):
        config = DetectionConfig(clustering=ClusteringConfig(method=method))
        scene = detect_objects(cloud, config)
        scores[method] = _recall_precision(scene, truth)
    euclid, convex = scores["euclidean"], scores["convex"]
    assert convex[0] == 1.0 and convex[1] == 1.0, scores
    assert convex[0] > euclid[0], scores


# -- open containers seen in two parts ----------------------------------------------------
def _wall(angles, radius, heights, centre=(0.0, 0.0)):
    a, h = np.meshgrid(angles, heights)
    uv = np.column_stack([np.cos(a.ravel()), np.sin(a.ravel())]) * radius + centre
    return uv, h.ravel()


def test_the_two_sides_of_a_container_are_joined_by_their_rim():
    from graspling.perception.convex import _container_pairs

    near_uv, near_h = _wall(np.linspace(-2.9, -0.25, 40), 0.08, np.linspace(0.02, 0.10, 9))
    far_uv, far_h = _wall(np.linspace(0.25, 2.9, 40), 0.075, np.linspace(0.05, 0.10, 6))
    uv = np.vstack([near_uv, far_uv])
    heights = np.r_[near_h, far_h]
    centers = np.column_stack([uv, heights])
    seg = np.r_[np.zeros(len(near_h), dtype=np.int64), np.ones(len(far_h), dtype=np.int64)]
    assert _container_pairs(seg, centers, heights, uv, CFG) == [(0, 1)]
    # the far side replaced by a filled lid of another object at the same height
    rng = np.random.default_rng(1)
    lid_uv = rng.uniform(-0.04, 0.04, (300, 2)) + [0.0, 0.13]
    uv2 = np.vstack([near_uv, lid_uv])
    heights2 = np.r_[near_h, np.full(300, 0.1)]
    centers2 = np.column_stack([uv2, heights2])
    seg2 = np.r_[np.zeros(len(near_h), dtype=np.int64), np.ones(300, dtype=np.int64)]
    assert _container_pairs(seg2, centers2, heights2, uv2, CFG) == []
    # the same two sides too far apart in height are not one rim
    heights3 = np.r_[near_h, far_h + 0.05]
    centers3 = np.column_stack([uv, heights3])
    assert _container_pairs(seg, centers3, heights3, uv, CFG) == []


def _open_box(x0, y0, x1, y1, height, wall=0.008):
    """A tray as boxes: a floor too thin to clear the prism and four thin walls."""
    return [(x0, y0, 0.0, x1, y1, 0.005),
            (x0, y0, 0.0, x0 + wall, y1, height), (x1 - wall, y0, 0.0, x1, y1, height),
            (x0 + wall, y0, 0.0, x1 - wall, y0 + wall, height),
            (x0 + wall, y1 - wall, 0.0, x1 - wall, y1, height)]


@pytest.mark.parametrize("box", [(-0.10, -0.08, 0.10, 0.08, 0.06),
                                 (-0.06, -0.05, 0.06, 0.05, 0.05)])
def test_an_open_box_is_one_segment_joined_by_its_rectangular_rim(box):
    points, _, plane = objects_above(_open_box(*box))
    # its walls meet at concave inner corners, which the convexity test cuts
    apart = segment_convex(points, plane, ConvexSegmentationConfig(container_merge=False))
    assert apart.n_segments >= 3
    joined = segment_convex(points, plane)
    assert joined.n_segments == 1
    assert np.all(joined.labels == 0)


def test_a_tray_floor_above_the_prism_joins_its_walls_and_a_box_in_it_stays_apart():
    # a tray with a floor 1.5 cm thick (above the prism), and a box standing in it
    tray = _open_box(-0.10, -0.08, 0.10, 0.08, 0.06)
    tray[0] = (-0.10, -0.08, 0.0, 0.10, 0.08, 0.015)
    points, truth, plane = objects_above(tray)
    apart = segment_convex(points, plane, ConvexSegmentationConfig(container_floor=False))
    assert apart.n_segments == 2          # the walls (joined by the rim) and the floor
    joined = segment_convex(points, plane)
    assert joined.n_segments == 1
    # a box standing in the tray rises from the floor to a height of its own
    points, truth, plane = objects_above(tray + [(-0.03, -0.03, 0.015, 0.03, 0.03, 0.12)])
    labels = segment_convex(points, plane).labels
    objects = np.where(truth == 7, 3, 2)           # the tray's parts are one object
    assert len(np.unique(labels[labels >= 0])) == 2 and best_iou(objects, labels).min() > 0.95


def test_a_flat_object_between_two_boxes_is_no_floor():
    boxes = [(-0.12, -0.05, 0.0, -0.02, 0.05, 0.10), (0.02, -0.05, 0.0, 0.12, 0.05, 0.10),
             (-0.02, -0.04, 0.0, 0.02, 0.04, 0.022)]
    points, truth, plane = objects_above(boxes)
    labels = segment_convex(points, plane).labels
    assert len(np.unique(labels[labels >= 0])) == 3 and best_iou(truth, labels).min() > 0.8
    off = segment_convex(points, plane, ConvexSegmentationConfig(container_floor=False)).labels
    assert np.array_equal(labels, off)


def test_two_touching_boxes_of_about_one_height_stay_two():
    # tops 1 cm apart, within the rim band: only the outline test keeps them apart
    boxes = [(-0.10, -0.04, 0.0, 0.0, 0.04, 0.08), (0.0, -0.02, 0.0, 0.08, 0.05, 0.07)]
    points, truth, plane = objects_above(boxes)
    result = segment_convex(points, plane)
    assert result.n_segments == 2
    assert best_iou(truth, result.labels).min() > 0.9
    # filled top faces lie far inside their common rectangle (RMS about 0.4 to 0.6 of
    # its smaller half-extent): a tolerance that high would join them
    lenient = ConvexSegmentationConfig(container_outline_tolerance=0.6)
    assert segment_convex(points, plane, lenient).n_segments == 1


def test_rim_outline_is_the_rectangle_the_points_lie_on():
    from graspling.perception.convex import _rectangle_rms, _rim_rectangle, _rims_on_one_outline

    rng = np.random.default_rng(3)
    # the two walls of a corner, an L: the bounding rectangle along the walls (not the
    # one along the diagonal, of the same area) carries them on its outline
    leg_a = np.column_stack([rng.uniform(0.0, 0.2, 80), rng.uniform(0.0, 0.006, 80)])
    leg_b = np.column_stack([rng.uniform(0.0, 0.006, 60), rng.uniform(0.0, 0.15, 60)])
    rectangle = _rim_rectangle(np.vstack([leg_a, leg_b]))
    centre, axes, half = rectangle
    assert np.allclose(half, [0.075, 0.1], atol=0.005)
    assert np.allclose(np.abs(axes), [[0.0, 1.0], [1.0, 0.0]], atol=1e-3)
    assert _rectangle_rms(rectangle, leg_a) < 0.005
    assert _rims_on_one_outline(leg_a, leg_b, 0.1, 0.25)
    # two filled top faces side by side do not lie on one outline
    face_a = rng.uniform([0.0, 0.0], [0.1, 0.08], (200, 2))
    face_b = rng.uniform([0.1, 0.0], [0.18, 0.07], (200, 2))
    assert not _rims_on_one_outline(face_a, face_b, 0.1, 0.25)
    # nor do two collinear pieces of one straight wall (no enclosure: a thin strip)
    strip = np.column_stack([rng.uniform(0.2, 0.4, 80), rng.uniform(0.0, 0.006, 80)])
    assert not _rims_on_one_outline(leg_a, strip, 0.1, 0.25)
    assert _rim_rectangle(leg_a[:5]) is None


# -- the over- and under-segmentation figures of eval-segmentation ------------------------
def test_over_and_under_segmentation_counts():
    from graspling.evaluation.segmentation_eval import scene_group, segmentation_errors

    # objects 1 and 2 (ids into gt), detections 1..3 (ids into pred); 0 = background
    gt = np.array([1] * 10 + [2] * 10 + [0] * 5)
    split = np.array([1] * 5 + [2] * 5 + [3] * 10 + [0] * 5)     # object 1 split in two
    assert segmentation_errors(gt, split, 2, 3) == (1, 0)
    merged = np.array([1] * 20 + [0] * 5)                         # one detection, both objects
    assert segmentation_errors(gt, merged, 2, 1) == (0, 1)
    sliver = np.array([1] * 10 + [2] + [1] * 9 + [0] * 5)          # 10 % of object 2: a part
    assert segmentation_errors(gt, sliver, 2, 2) == (1, 1)
    assert segmentation_errors(gt, np.zeros(25, dtype=int), 2, 0) == (0, 0)
    assert [scene_group(n) for n in ("learn0.pcd", "learn17.pcd", "learn32.pcd", "learn44.pcd",
                                     "test50.pcd", "scene.pcd")] == [
        "boxes", "stacked", "occluded", "cylindrical", "mixed", None]


# -- an object cut in two by a nearer one ---------------------------------------------------
OCCLUDER = (0.02, -0.06, 0.0, 0.05, -0.03, 0.25)  # a tall thin box in front


def test_the_pieces_of_an_occluded_box_are_joined():
    points, truth, plane = objects_above([(-0.12, 0.06, 0.0, 0.12, 0.14, 0.08), OCCLUDER])
    apart = convex_segments(points, plane, ConvexSegmentationConfig(occlusion_merge=False))
    assert len(np.unique(apart[truth == 2])) == 2  # the box behind is seen in two pieces
    joined = convex_segments(points, plane)
    assert len(np.unique(joined[joined >= 0])) == 2
    assert best_iou(truth, joined).min() > 0.95


def test_two_different_boxes_behind_one_occluder_stay_apart():
    behind = [(-0.12, 0.06, 0.0, 0.02, 0.14, 0.08), (0.04, 0.06, 0.0, 0.14, 0.14, 0.12)]
    points, truth, plane = objects_above(behind + [OCCLUDER])
    labels = convex_segments(points, plane)
    assert len(np.unique(labels[labels >= 0])) == 3
    assert best_iou(truth, labels).min() > 0.8


def _coloured(points, truth, colours):
    """A cloud of ``points`` with each true object ``k`` in the RGB ``colours[k]``."""
    rgb = np.array([colours[int(k)] for k in truth], dtype=np.float64)
    return PointCloud(points, colors=rgb)


def test_two_pieces_behind_an_occluder_join_only_when_of_one_hue():
    # two boxes of one height behind the occluder: joined by geometry alone
    behind = [(-0.12, 0.06, 0.0, 0.02, 0.14, 0.08), (0.04, 0.06, 0.0, 0.14, 0.14, 0.08)]
    points, truth, plane = objects_above(behind + [OCCLUDER])
    # light and darker red (one colour, lit differently) against red and green
    same = _coloured(points, truth, {2: (0.9, 0.2, 0.2), 3: (0.7, 0.15, 0.15), 4: (0.2, 0.2, 0.9)})
    other = _coloured(points, truth, {2: (0.9, 0.2, 0.2), 3: (0.2, 0.7, 0.2), 4: (0.2, 0.2, 0.9)})
    assert len(np.unique(convex_segments(points, plane)[truth != 4])) == 1
    assert len(np.unique(convex_segments(same, plane)[truth != 4])) == 1
    apart = convex_segments(other, plane)
    assert len(np.unique(apart[truth != 4])) == 2 and best_iou(truth, apart).min() > 0.9
    # the test off: the geometry alone again
    off = convex_segments(other, plane, ConvexSegmentationConfig(occlusion_chroma=0.0))
    assert len(np.unique(off[truth != 4])) == 1


def test_with_colours_larger_fragments_merge_but_only_into_their_colour():
    # a 2.5 x 2.4 cm box (about 150 points) against a large one
    boxes = [(-0.10, -0.07, 0.0, 0.10, 0.07, 0.08), (0.10, -0.012, 0.0, 0.125, 0.012, 0.045)]
    points, truth, plane = objects_above(boxes)
    small = np.count_nonzero(truth == 3)
    config = ConvexSegmentationConfig()
    assert config.min_fragment_points < small < config.color_fragment_points
    # no colours: above min_fragment_points it is a segment of its own
    assert segment_convex(points, plane).n_segments == 2
    # colours: below color_fragment_points it merges into a neighbour of its colour...
    same = _coloured(points, truth, {2: (0.8, 0.2, 0.2), 3: (0.8, 0.2, 0.2)})
    assert segment_convex(same, plane).n_segments == 1
    # ...and stays apart from one of another colour
    other = _coloured(points, truth, {2: (0.8, 0.2, 0.2), 3: (0.2, 0.7, 0.2)})
    assert segment_convex(other, plane).n_segments == 2


# -- colour ------------------------------------------------------------------------------
def test_fragment_merging_keeps_a_fragment_of_another_colour_apart():
    sizes = np.array([5.0, 200.0, 300.0])
    edges = np.array([[0, 1], [0, 2], [1, 2]])
    weights = np.array([1.0, 9.0, 3.0])
    lab = np.array([[50.0, 60.0, 0.0], [52.0, 58.0, 0.0], [50.0, 0.0, 0.0]])
    # without colours the fragment joins segment 2, with whom it shares most joins
    assert _merge_fragments(np.arange(3), sizes, edges, weights, 50).tolist() == [2, 1, 2]
    # with them it joins segment 1, the one of its colour (Delta E 2.8 against 60)
    assert _merge_fragments(np.arange(3), sizes, edges, weights, 50, lab, 25.0).tolist() == [1, 1, 2]
    # and stays alone when no neighbour has its colour
    lab[1] = [90.0, -40.0, 30.0]
    assert _merge_fragments(np.arange(3), sizes, edges, weights, 50, lab, 25.0).tolist() == [0, 1, 2]


SMALL_BESIDE_LARGE = [(-0.10, -0.06, 0.0, 0.0, 0.06, 0.12),   # a large box
                      (0.0, -0.02, 0.0, 0.03, 0.01, 0.03)]    # a 3 cm cube touching it


def test_a_small_object_of_its_own_colour_is_not_merged_into_its_neighbour():
    points, truth, plane = objects_above(SMALL_BESIDE_LARGE)
    # fragments below 300 points are merged: the cube is one, without colours
    config = ConvexSegmentationConfig(min_fragment_points=300)
    grey = np.full((len(points), 3), 0.5)
    assert segment_convex(PointCloud(points, grey), plane, config).n_segments == 1
    assert segment_convex(points, plane, config).n_segments == 1
    red_on_grey = np.where((truth == 2)[:, None], [0.6, 0.6, 0.6], [0.8, 0.1, 0.1])
    result = segment_convex(PointCloud(points, red_on_grey), plane, config)
    assert result.n_segments == 2 and best_iou(truth, result.labels).min() > 0.9
    # the colour guard turned off: merged again
    off = config.replace(color_merge=0.0)
    assert segment_convex(PointCloud(points, red_on_grey), plane, off).n_segments == 1


def test_colour_in_the_patches_follows_a_colour_edge():
    points, truth, plane = objects_above(SMALL_BESIDE_LARGE)
    red_on_grey = PointCloud(points, np.where((truth == 2)[:, None], [0.6, 0.6, 0.6],
                                              [0.8, 0.1, 0.1]))
    config = ConvexSegmentationConfig(min_fragment_points=300, color_merge=25.0)
    shape_only = best_iou(truth, segment_convex(red_on_grey, plane, config).labels)
    with_colour = best_iou(truth, segment_convex(red_on_grey, plane,
                                                 config.replace(color_weight=1.0)).labels)
    # the patches along the contact no longer straddle the two boxes
    assert with_colour.min() > 0.95 and with_colour.min() > shape_only.min() + 0.03


def test_colour_cut_splits_a_two_coloured_box_whatever_its_shape():
    points, _, plane = objects_above([(-0.10, -0.06, 0.0, 0.10, 0.06, 0.12)])
    two_tone = PointCloud(points, np.where((points[:, 0] < 0.0)[:, None], [0.8, 0.1, 0.1],
                                           [0.5, 0.5, 0.5]))
    config = ConvexSegmentationConfig()
    assert segment_convex(two_tone, plane, config).n_segments == 1
    halves = segment_convex(two_tone, plane, config.replace(color_cut=20.0))
    assert halves.n_segments == 2
    # the cut follows the colour edge (to within the patches along it): each segment
    # lies mostly on its own side of x = 0
    red_share = sorted(float(np.mean(points[halves.labels == k, 0] < 0.0)) for k in range(2))
    assert red_share[0] < 0.15 and red_share[1] > 0.85, red_share


@pytest.mark.parametrize("change", [{"color_weight": -1.0}, {"color_cut": -1.0},
                                    {"color_merge": -0.5}, {"color_scale": 0.0}])
def test_colour_parameters_are_validated(change):
    with pytest.raises(InvalidConfig):
        ConvexSegmentationConfig(**change)
