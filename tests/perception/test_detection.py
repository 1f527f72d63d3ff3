"""The whole detection chain: synthetic scenes, real scenes, bad input, properties."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st
from hypothesis.extra.numpy import arrays

from graspling.errors import CloudError, CloudTooLarge, EmptyCloud, GrasplingError, NoTableFound
from graspling.perception import (ClusteringConfig, DetectionConfig, PreprocessConfig, detect_objects,
                        read_cloud, scene_labels, tabletop_scene)
from graspling.perception.prism import table_hull
from tests.helpers import shared_path


@pytest.fixture(scope="module")
def synthetic():
    return tabletop_scene(seed=7, n_objects=4, image_size=(240, 180))


def _table(rng, n=4000, z=1.0):
    return np.c_[rng.uniform(-0.4, 0.4, (n, 2)), np.full(n, z) + rng.normal(0, 0.001, n)]


def test_every_synthetic_object_is_found_as_one_cluster(synthetic):
    cloud = synthetic.cloud
    scene = detect_objects(cloud, up=synthetic.up)
    assert len(scene.objects) == len(synthetic.objects) == 4
    assert scene.plane.normal @ synthetic.up > 0.999
    for cand in scene.objects:
        truth = cloud.labels[cand.cloud.indices]
        values, counts = np.unique(truth, return_counts=True)
        # one object's label dominates, and the cluster holds most of that object
        assert counts.max() / counts.sum() > 0.97
        label = values[np.argmax(counts)]
        assert label >= 20
        assert counts.max() / np.count_nonzero(cloud.labels == label) > 0.85


def test_candidates_carry_image_indices_colours_and_a_table_aligned_box(synthetic):
    cloud = synthetic.cloud
    scene = detect_objects(cloud, up=synthetic.up)
    for cand in scene.candidates:
        np.testing.assert_allclose(cand.cloud.points, cloud.points[cand.cloud.indices])
        np.testing.assert_allclose(cand.cloud.colors, cloud.colors[cand.cloud.indices])
        assert cand.cloud.source_shape == cloud.grid_shape
        np.testing.assert_allclose(cand.box.rotation[:, 2], scene.plane.normal)
        np.testing.assert_allclose(cand.box.rotation.T @ cand.box.rotation, np.eye(3), atol=1e-12)
        assert cand.box.contains(cand.points, tol=1e-9).all()
    placed = sorted(np.max(o.size) for o in synthetic.objects)
    found = sorted(c.box.extent.max() for c in scene.objects)
    np.testing.assert_allclose(found, placed, atol=0.02)


def test_scene_labels_put_every_point_in_one_class(synthetic):
    cloud = synthetic.cloud
    scene = detect_objects(cloud, up=synthetic.up)
    labels = scene_labels(scene, len(cloud))
    table_truth = cloud.labels == 1
    assert np.mean(labels[table_truth] == 1) > 0.97
    total = len(scene.table_cloud) + sum(len(c.cloud) for c in scene.candidates)
    assert np.count_nonzero(labels) == total  # disjoint: no point counted twice


def test_voxel_resolution_objects_are_downsampled(synthetic):
    full = detect_objects(synthetic.cloud, up=synthetic.up)
    voxel = detect_objects(synthetic.cloud, DetectionConfig(object_resolution="voxel"), up=synthetic.up)
    assert len(full.objects) == len(voxel.objects)
    for a, b in zip(full.objects, voxel.objects):
        assert len(b.cloud) < len(a.cloud)
        np.testing.assert_allclose(a.centroid, b.centroid, atol=0.01)


def test_a_table_with_nothing_on_it_gives_an_empty_valid_scene(rng):
    scene = detect_objects(_table(rng))
    assert scene.candidates == () and scene.objects == ()
    assert scene.plane.inlier_count > 1000


def test_timings_are_reported_per_stage(synthetic):
    timings = {}
    detect_objects(synthetic.cloud, timings=timings)
    assert set(timings) == {"preprocess", "table", "prism", "clustering", "constraints", "total"}
    assert timings["total"] >= max(v for k, v in timings.items() if k != "total")


def test_convex_method_calls_the_convex_hook(monkeypatch, synthetic):
    import graspling.perception.convex as convex

    seen = {}

    def fake(cloud_above, plane, config):
        seen["n"] = len(cloud_above)
        seen["config"] = config
        return np.where(cloud_above.points[:, 0] < np.median(cloud_above.points[:, 0]), 0, 1)

    monkeypatch.setattr(convex, "convex_segments", fake)
    config = DetectionConfig(clustering=ClusteringConfig(method="convex"),
                             constraints=DetectionConfig().constraints.replace(max_size=2.0,
                                                                               edge_margin=0.0))
    scene = detect_objects(synthetic.cloud, config, up=synthetic.up)
    assert seen["config"] is config and seen["n"] > 100
    assert len(scene.candidates) == 2


@pytest.mark.parametrize("bad, error", [
    (np.zeros((0, 3)), EmptyCloud),
    (np.full((100, 3), np.nan), EmptyCloud),
    (np.zeros((10, 2)), CloudError),
    (np.zeros((2, 3, 4)), CloudError),
    (np.array([["x", "y", "z"]]), CloudError),
    (np.array([[0.1, 0.2, 1.0]]), NoTableFound),
])
def test_bad_clouds_raise_named_errors(bad, error):
    with pytest.raises(error):
        detect_objects(bad)


def test_random_blob_has_no_table(rng):
    with pytest.raises(NoTableFound):
        detect_objects(rng.uniform(-0.5, 0.5, (5000, 3)) + [0, 0, 1.0],
                       DetectionConfig(table=DetectionConfig().table.replace(min_inliers=300)))


def test_too_large_cloud_is_refused_before_any_work():
    with pytest.raises(CloudTooLarge, match="max_points"):
        detect_objects(np.zeros((1001, 3)), DetectionConfig(preprocess=PreprocessConfig(max_points=1000)))


@pytest.mark.slow
def test_five_million_points_are_processed_honestly(rng):
    n = 5_000_000
    table = _table(rng, n - 200_000)
    box = rng.uniform(-0.05, 0.05, (200_000, 3)) + [0.0, 0.0, 0.9]
    scene = detect_objects(np.vstack([table, box]))
    assert len(scene.objects) == 1
    np.testing.assert_allclose(scene.objects[0].centroid, [0, 0, 0.9], atol=0.01)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(arrays(np.float64, st.tuples(st.integers(0, 400), st.just(3)),
              elements=st.one_of(st.floats(-2, 2), st.just(np.nan), st.just(np.inf))),
       st.booleans())
def test_random_clouds_never_crash(pts, with_table):
    if with_table:
        rng = np.random.default_rng(len(pts))
        pts = np.vstack([pts, _table(rng, 600)])
    try:
        scene = detect_objects(pts)
    except GrasplingError:
        return
    # a result is consistent: clusters disjoint, inside the prism above the table
    hull = table_hull(scene.plane, scene.table_cloud.points)
    seen = set()
    for cand in scene.candidates:
        idx = set(cand.cloud.indices.tolist())
        assert not (idx & seen)
        seen |= idx
        local = hull.to_plane_frame(cand.points)
        # full-resolution points may stick out of the prism by up to one voxel
        assert np.all(local[:, 2] > 0.01 - 0.02) and np.all(local[:, 2] < 0.5 + 0.02)
        assert np.all(hull.border_distance(local[:, :2]) > -0.02)


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 10_000), st.integers(1, 5))
def test_synthetic_clusters_are_disjoint_and_inside_the_prism(seed, n_objects):
    synthetic = tabletop_scene(seed=seed, n_objects=n_objects, image_size=(120, 90))
    config = DetectionConfig(object_resolution="voxel", clustering=ClusteringConfig(min_size=5))
    scene = detect_objects(synthetic.cloud, config, up=synthetic.up)
    hull = table_hull(scene.plane, scene.table_cloud.points)
    all_idx = np.concatenate([c.cloud.indices for c in scene.candidates] or [np.zeros(0, int)])
    assert len(all_idx) == len(set(all_idx.tolist()))
    for cand in scene.candidates:
        local = hull.to_plane_frame(cand.points)
        assert np.all((local[:, 2] >= 0.01) & (local[:, 2] <= 0.5))
        assert np.all(hull.contains(local[:, :2]))


def test_milk_scene_finds_the_three_bottles():
    cloud = read_cloud(shared_path("scenes", "pcl", "milk_cartoon_all_small_clorox.pcd"))
    scene = detect_objects(cloud)
    assert len(scene.objects) == 3
    heights = sorted(c.box.extent[2] for c in scene.objects)
    np.testing.assert_allclose(heights, [0.20, 0.25, 0.25], atol=0.03)


def test_mug_scene_finds_the_mug_on_the_table():
    cloud = read_cloud(shared_path("scenes", "pcl", "table_scene_mug_stereo_textured.pcd"))
    scene = detect_objects(cloud)
    assert len(scene.objects) == 1
    mug = scene.objects[0]
    assert 0.08 < mug.box.extent[2] < 0.14  # a mug, about 10 cm tall


def test_the_full_resolution_table_is_gathered_on_first_access_only(synthetic, monkeypatch):
    from graspling.perception import detection
    from graspling.perception.preprocess import preprocess

    calls = []
    gather = detection._points_of_voxels
    monkeypatch.setattr(detection, "_points_of_voxels", lambda *a: calls.append(1) or gather(*a))
    scene = detect_objects(synthetic.cloud, up=synthetic.up)
    assert calls == []                     # describing the objects never needs it
    table = scene.table_cloud
    assert scene.table_cloud is table and calls == [1]
    # every input point of the table's voxels, in input order, with its image index
    pre = preprocess(synthetic.cloud)
    voxel_table = np.isin(np.arange(len(pre.downsampled)), np.unique(pre.grid.voxel_of[
        np.searchsorted(pre.cloud.grid_indices(), table.grid_indices())]))
    expected = pre.cloud.select(np.flatnonzero(voxel_table[pre.grid.voxel_of]))
    np.testing.assert_array_equal(table.grid_indices(), expected.grid_indices())
    np.testing.assert_array_equal(table.points, expected.points)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2 ** 32 - 1), st.integers(1, 400), st.integers(1, 40), st.integers(1, 6))
def test_members_by_label_equal_the_stable_argsort(seed, n_points, n_voxels, n_labels):
    from graspling.perception import _kernels

    rng = np.random.default_rng(seed)
    point_voxel = rng.integers(0, n_voxels, n_points)
    voxel_label = rng.integers(-1, n_labels, n_voxels)  # -1: not an object's voxel
    order, bounds = _kernels.members_by_label(point_voxel, voxel_label, n_labels)
    point_label = voxel_label[point_voxel]
    labelled = np.flatnonzero(point_label >= 0)
    expected = labelled[np.argsort(point_label[labelled], kind="stable")]
    np.testing.assert_array_equal(order, expected)
    np.testing.assert_array_equal(bounds, np.searchsorted(point_label[expected], np.arange(n_labels + 1)))
