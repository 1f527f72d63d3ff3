"""Dataset loaders (Washington, its cropped variant, generic, built-in) and the feature cache."""

from __future__ import annotations

import numpy as np
import pytest

from graspling.evaluation.datasets import (WASHINGTON_INTRINSICS, load_dataset, read_depth_crop,
                                 synthetic_views)
from graspling.evaluation.features import (ExtractionReport, RepresentationConfig, ViewFeatures,
                                           compute_features)
from graspling.errors import DatasetError, InvalidConfig


def shape_view(kind: str, size: float, seed: int, n: int = 400) -> np.ndarray:
    """Points on a box or a cylinder surface, seen from a seeded random yaw, 0.8 m away."""
    rng = np.random.default_rng(seed)
    if kind == "box":
        p = rng.uniform(-1, 1, (n, 3))
        axis = rng.integers(0, 3, n)
        p[np.arange(n), axis] = np.sign(p[np.arange(n), axis]) + (p[np.arange(n), axis] == 0)
        p *= size * np.array([1.0, 0.6, 0.8]) / 2
    elif kind == "sphere":
        p = rng.normal(size=(n, 3))
        p *= size / 2 / np.linalg.norm(p, axis=1, keepdims=True)
    else:
        theta = rng.uniform(0, 2 * np.pi, n)
        p = np.c_[size / 3 * np.cos(theta), size / 3 * np.sin(theta), rng.uniform(0, size, n)]
    yaw = rng.uniform(0, 2 * np.pi)
    rot = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
    return p @ rot.T + [0.0, 0.0, 0.8]


def write_washington(root, categories=("box", "can"), instances=2, views=4, suffix=".pcd"):
    from graspling.perception import write_cloud

    for ci, c in enumerate(categories):
        for i in range(1, instances + 1):
            for v in range(1, views + 1):
                kind = {"box": "box", "ball": "sphere"}.get(c, "cylinder")
                points = shape_view(kind, 0.06 + 0.02 * i, seed=100 * ci + 10 * i + v)
                write_cloud(root / c / f"{c}_{i}" / f"{c}_{i}_1_{v}{suffix}", points)
    return root


def test_washington_layout_is_read_as_it_is(tmp_path):
    root = write_washington(tmp_path / "rgbd")
    ds = load_dataset(root)
    assert ds.layout == "washington" and len(ds) == 16
    assert ds.category_counts() == {"box": 8, "can": 8}
    assert ds.instances()[0] == "box/box_1" and ds.records[0].view == "1_1"
    # natural order: view 2 before view 10 would come; here 1..4 in order
    assert [r.view for r in ds.records[:4]] == ["1_1", "1_2", "1_3", "1_4"]
    cloud = ds.read_view(ds.records[0])
    assert cloud.points.shape == (400, 3)


def test_generic_layout_with_ply(tmp_path):
    from graspling.perception import write_cloud

    for c in ("bowl", "cup"):
        for inst in ("small", "large"):
            for v in range(2):
                write_cloud(tmp_path / c / inst / f"view{v}.ply", shape_view("cylinder", 0.1, v))
    ds = load_dataset(tmp_path)
    assert ds.layout == "generic"
    assert ds.category_counts() == {"bowl": 4, "cup": 4}
    assert sorted(set(ds.instances())) == ["bowl/large", "bowl/small", "cup/large", "cup/small"]


def write_depth_crop(folder, stem, depth_mm, mask, loc):
    import cv2

    folder.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(folder / f"{stem}_depthcrop.png"), depth_mm.astype(np.uint16))
    cv2.imwrite(str(folder / f"{stem}_maskcrop.png"), (mask * 255).astype(np.uint8))
    (folder / f"{stem}_loc.txt").write_text(f"{loc[0]},{loc[1]}\n")


def test_cropped_variant_is_back_projected_with_the_kinect_intrinsics(tmp_path):
    depth = np.full((20, 30), 800, dtype=np.uint16)
    depth[0, 0] = 0  # a missing return
    mask = np.zeros((20, 30), dtype=np.uint8)
    mask[5:15, 10:25] = 1
    write_depth_crop(tmp_path / "mug" / "mug_1", "mug_1_1_1", depth, mask, (300, 200))
    cloud = read_depth_crop(tmp_path / "mug" / "mug_1" / "mug_1_1_1_depthcrop.png")
    assert cloud.points.shape == (10 * 15, 3)
    f, cx, cy = WASHINGTON_INTRINSICS
    # pixel (row 5, col 10) of the crop is (210, 305) in the image
    expected = [(10 + 300 - cx) * 0.8 / f, (5 + 200 - cy) * 0.8 / f, 0.8]
    np.testing.assert_allclose(cloud.points[0], expected)
    for v in range(2, 5):
        write_depth_crop(tmp_path / "mug" / "mug_1", f"mug_1_1_{v}", depth, mask, (300, 200))
    ds = load_dataset(tmp_path)
    assert ds.layout == "washington" and {r.kind for r in ds.records} == {"depthcrop"}
    assert len(ds) == 4 and ds.read_view(ds.records[1]).points.shape == (150, 3)


def test_bad_dataset_folders_are_named_errors(tmp_path):
    with pytest.raises(DatasetError, match="not found"):
        load_dataset(tmp_path / "nowhere")
    (tmp_path / "empty" / "mug" / "mug_1").mkdir(parents=True)
    with pytest.raises(DatasetError, match="empty dataset"):
        load_dataset(tmp_path / "empty")
    root = write_washington(tmp_path / "small", views=1)  # 2 views per category
    with pytest.raises(DatasetError, match=r"fewer than 4 views: box \(2\), can \(2\)"):
        load_dataset(root)


def test_builtin_dataset_comes_from_the_simulator(tmp_path, monkeypatch):
    import graspling.sim as sim

    root = write_washington(tmp_path / "rendered")
    monkeypatch.setattr(sim, "builtin_dataset", lambda **kw: root)
    ds = load_dataset("builtin")
    assert ds.root == root and len(ds) == 16


def test_builtin_without_a_renderer_is_a_clear_error(monkeypatch):
    import graspling.sim as sim

    monkeypatch.delattr(sim, "builtin_dataset", raising=False)
    with pytest.raises(DatasetError, match="render-dataset"):
        load_dataset("builtin")


@pytest.mark.slow
def test_features_are_computed_through_perception_and_cached(tmp_path, monkeypatch):
    import graspling.evaluation.features as features

    ds = load_dataset(write_washington(tmp_path / "rgbd"))
    config = RepresentationConfig(voxel_size=0.02, dictionary_size=8, dictionary_pool=2000)
    report = ExtractionReport()
    first = compute_features(ds, config, cache_dir=tmp_path / "cache", report=report)
    # one view of each of the 4 objects is set aside for the dictionary, never asked
    assert first.histograms.shape == (12, 8) and len(report.exploration) == 4
    assert not set(report.exploration) & set(first.keys.tolist())
    assert sorted({str(p) for p in ds.instances()}) == sorted(set(first.instances.tolist()))
    assert (first.histograms.sum(axis=1) > 0).all()  # every view has keypoints
    by_key = {str(r.path): r.category for r in ds.records}
    assert first.categories.tolist() == [by_key[k] for k in first.keys]
    assert report.computed == 16 and report.cached == 0 and report.skipped == []
    assert sorted(p.name.split("-")[0] for p in (tmp_path / "cache").iterdir()) == [
        "features", "features", "spin"]

    def forbidden(*args, **kwargs):
        raise AssertionError("the cache should have answered")

    monkeypatch.setattr(features, "_perception_spin_images", forbidden)
    monkeypatch.setattr(features, "_fit_pool", forbidden)
    again_report = ExtractionReport()
    again = compute_features(ds, config, cache_dir=tmp_path / "cache", report=again_report)
    np.testing.assert_array_equal(again.histograms, first.histograms)
    assert again_report.exploration == report.exploration
    # another dictionary size reuses the cached spin images (only k-means runs again)
    monkeypatch.undo()
    monkeypatch.setattr(features, "_perception_spin_images", forbidden)
    other = compute_features(ds, config.replace(dictionary_size=5), cache_dir=tmp_path / "cache")
    assert other.histograms.shape == (12, 5)
    np.testing.assert_array_equal(other.histograms.sum(axis=1), first.histograms.sum(axis=1))


@pytest.mark.slow
def test_dictionary_sees_only_the_exploration_split_and_histograms_match_transform(tmp_path,
                                                                                 monkeypatch):
    import graspling.evaluation.features as features
    from graspling.evaluation.features import compute_spin_images, histograms_of

    ds = load_dataset(write_washington(tmp_path / "rgbd"))
    config = RepresentationConfig(voxel_size=0.02, dictionary_size=8, dictionary_pool=10**6)
    seen = {}
    original = features._fit_pool

    def spy(pool, cfg):
        seen["pool"] = pool
        seen["dictionary"] = original(pool, cfg)
        return seen["dictionary"]

    monkeypatch.setattr(features, "_fit_pool", spy)
    report = ExtractionReport()
    views = compute_features(ds, config, cache_dir=tmp_path / "cache", report=report)
    images = dict(zip((str(r.path) for r in ds.records),
                      compute_spin_images(ds, config, tmp_path / "cache")))
    # the pool is exactly the exploration views' spin images (the cap is not reached)
    explored = [str(r.path) for r in ds.records if str(r.path) in set(report.exploration)]
    np.testing.assert_array_equal(seen["pool"], np.concatenate([images[k] for k in explored]))
    # chunk-wise histograms on the workers equal the dictionary's own transform per view
    expected = histograms_of(seen["dictionary"], [images[k] for k in views.keys], 8)
    np.testing.assert_array_equal(views.histograms, expected)


def test_exploration_split_takes_a_share_of_every_object():
    from graspling.evaluation.features import exploration_split

    instances = ["a"] * 20 + ["b"] * 5 + ["c"]
    mask = exploration_split(instances, 0.1, seed=3)
    assert mask[:20].sum() == 2 and mask[20:25].sum() == 1 and not mask[25]
    np.testing.assert_array_equal(mask, exploration_split(instances, 0.1, seed=3))
    assert not np.array_equal(mask, exploration_split(instances, 0.1, seed=4))
    with pytest.raises(Exception, match="exploration_fraction"):
        RepresentationConfig(exploration_fraction=0.0)


def test_features_file_round_trip(tmp_path):
    views = synthetic_views(n_categories=3, instances_per_category=2, views_per_instance=4)
    loaded = ViewFeatures.load(views.save(tmp_path / "v.npz"))
    np.testing.assert_array_equal(loaded.histograms, views.histograms)
    assert loaded.categories.tolist() == views.categories.tolist()
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    with pytest.raises(DatasetError, match="cannot read"):
        ViewFeatures.load(tmp_path / "bad.npz")


@pytest.mark.slow
def test_spin_image_cache_computes_only_new_views(tmp_path, monkeypatch):
    import graspling.evaluation.features as features
    from graspling.evaluation.features import compute_spin_images

    root = write_washington(tmp_path / "rgbd")
    config = RepresentationConfig(voxel_size=0.02)
    before = load_dataset(root)
    first = compute_spin_images(before, config, tmp_path / "cache")
    # one more view of each category: only those two are computed
    from graspling.perception import write_cloud

    write_cloud(root / "box" / "box_1" / "box_1_1_9.pcd", shape_view("box", 0.08, 99))
    write_cloud(root / "can" / "can_1" / "can_1_1_9.pcd", shape_view("cylinder", 0.08, 98))
    computed = []
    original = features._spin_images_batch
    monkeypatch.setattr(features, "_spin_images_batch",
                        lambda items, *rest: computed.extend(items) or original(items, *rest))
    grown = load_dataset(root)
    second = compute_spin_images(grown, config, tmp_path / "cache")
    assert sorted(path.rsplit("_", 1)[1] for path, _ in computed) == ["9.pcd", "9.pcd"]
    old = {r.path: im for r, im in zip(before.records, first)}
    for record, images in zip(grown.records, second):
        if record.view != "1_9":
            np.testing.assert_array_equal(images, old[record.path])
    assert len(second) == len(first) + 2


@pytest.mark.slow
def test_a_killed_extraction_keeps_the_batches_it_finished(tmp_path, monkeypatch):
    import graspling.evaluation.features as features
    from graspling.evaluation.features import extract_spin_images

    ds = load_dataset(write_washington(tmp_path / "rgbd"))
    config = RepresentationConfig(voxel_size=0.02)
    original = features._spin_images_batch
    calls = []

    def dies_on_the_third(items, *rest):
        calls.append(len(items))
        if len(calls) == 3:
            raise KeyboardInterrupt  # the user's Ctrl-C, or a kill, mid-extraction
        return original(items, *rest)

    monkeypatch.setattr(features, "_spin_images_batch", dies_on_the_third)
    with pytest.raises(KeyboardInterrupt):
        extract_spin_images(ds.records, config, tmp_path / "cache", batch_size=4)
    calls.clear()
    monkeypatch.setattr(features, "_spin_images_batch",
                        lambda items, *rest: calls.append(len(items)) or original(items, *rest))
    report = ExtractionReport()
    cache, identities = extract_spin_images(ds.records, config, tmp_path / "cache",
                                            batch_size=4, report=report)
    assert report.cached == 8 and report.computed == 8 and calls == [4, 4]
    assert len(cache) == 16 and None not in identities


@pytest.mark.slow
def test_vanished_or_damaged_view_files_are_skipped_and_named(tmp_path):
    root = write_washington(tmp_path / "rgbd", views=5)
    ds = load_dataset(root)
    gone, damaged = ds.records[0].path, ds.records[7].path
    gone.unlink()  # between listing and reading
    damaged.write_bytes(b"# .PCD v0.7\nFIELDS x y z\nPOINTS 12\nDATA ascii\n1 2\n")
    report = ExtractionReport()
    views = compute_features(ds, RepresentationConfig(voxel_size=0.02, dictionary_size=8),
                             cache_dir=tmp_path / "cache", report=report)
    assert sorted(item["view"] for item in report.skipped) == sorted([str(gone), str(damaged)])
    assert all(item["reason"] for item in report.skipped)
    assert len(views) + len(report.exploration) == 18
    assert str(gone) not in views.keys and str(damaged) not in views.keys


@pytest.mark.slow
def test_descriptor_code_version_is_part_of_the_cache_key(tmp_path, monkeypatch):
    import graspling.evaluation.features as features
    from graspling.evaluation.features import compute_spin_images

    ds = load_dataset(write_washington(tmp_path / "rgbd", views=2))
    config = RepresentationConfig(voxel_size=0.02)
    compute_spin_images(ds, config, tmp_path / "cache")
    monkeypatch.setattr(features, "descriptor_version", lambda: "changed-code")
    report = ExtractionReport()
    compute_spin_images(ds, config, tmp_path / "cache", report=report)
    assert report.computed == len(ds) and report.cached == 0
    assert len(list((tmp_path / "cache").glob("spin-*"))) == 2


@pytest.mark.slow
def test_extraction_on_two_workers_equals_the_serial_one(tmp_path, monkeypatch):
    ds = load_dataset(write_washington(tmp_path / "rgbd"))
    config = RepresentationConfig(voxel_size=0.02, dictionary_size=8)
    serial = compute_features(ds, config, cache_dir=tmp_path / "a")
    parallel = compute_features(ds, config, cache_dir=tmp_path / "b", jobs=2, batch_size=3)
    np.testing.assert_array_equal(serial.histograms, parallel.histograms)
    assert serial.keys.tolist() == parallel.keys.tolist()
    # the workers wrote their chunks themselves (no image came back to be written
    # here), and a later call finds every view on disk
    import graspling.evaluation.features as features
    from graspling.evaluation.features import extract_spin_images

    written_here = []
    original_add = features.SpinImageCache.add

    def add(cache, identities, images):
        written_here.extend(identities)
        return original_add(cache, identities, images)

    monkeypatch.setattr(features.SpinImageCache, "add", add)
    report = ExtractionReport()
    extract_spin_images(ds.records, config, tmp_path / "c", jobs=2, batch_size=3, report=report)
    assert report.computed == len(ds) and written_here == []
    report = ExtractionReport()
    extract_spin_images(ds.records, config, tmp_path / "c", report=report)
    assert report.cached == len(ds) and report.computed == 0
    for bad in (0, -2, 2.5):
        with pytest.raises(InvalidConfig, match="batch_size"):
            extract_spin_images(ds.records, config, None, batch_size=bad)
    with pytest.raises(InvalidConfig, match="jobs"):
        extract_spin_images(ds.records, config, None, jobs=0)


@pytest.mark.slow
def test_teach_command_on_a_cloud_folder_computes_caches_and_teaches(tmp_path):
    import json

    from graspling.evaluation.cli import main

    root = write_washington(tmp_path / "rgbd", categories=("ball", "box", "can"), views=3)
    args = ["teach", "--dataset", str(root), "--dictionary-size", "8", "--runs", "2",
            "--seed", "1", "--cache-dir", str(tmp_path / "cache")]
    assert main(args + ["--out", str(tmp_path / "a")]) == 0
    assert main(args + ["--out", str(tmp_path / "b"), "--learner", "knn"]) == 0
    a = json.loads((tmp_path / "a" / "summary.json").read_text())
    b = json.loads((tmp_path / "b" / "summary.json").read_text())
    # one view of each of the 6 objects fits the dictionary; the other 12 are taught/asked
    assert a["n_views"] == 12 and a["exploration_views"] == 6 and a["skipped_views"] == []
    assert a["n_words"] == 8 and a["n_categories"] == 3
    assert (tmp_path / "a" / "exploration_views.txt").read_text().count(".pcd") == 6
    assert a["config"]["layout"] == "washington"
    assert a["config"]["representation"]["dictionary_size"] == 8
    assert all(run["TLC"] >= 2 for run in a["runs"] + b["runs"])
    # one feature file for the configuration, shared by both runs
    assert len(list((tmp_path / "cache").glob("features-*.npz"))) == 1


def test_extraction_workers_keep_to_one_thread_and_this_process_to_its_limit(tmp_path,
                                                                              monkeypatch):
    import graspling.evaluation.features as features
    from graspling.evaluation.features import extract_spin_images

    ds = load_dataset(write_washington(tmp_path / "rgbd", views=2))
    seen = []

    def in_process(function, arguments, jobs=1, on_result=None, **_):
        results = []
        for index, args in enumerate(arguments):
            seen.append((jobs, args[2]))
            results.append(function(*args))
            on_result(index, results[-1])
        return results

    monkeypatch.setattr(features, "run_jobs", in_process)
    config = RepresentationConfig(voxel_size=0.02)
    _, two = extract_spin_images(ds.records, config, None, jobs=2, batch_size=2)
    _, one = extract_spin_images(ds.records, config, None, jobs=1, batch_size=2)
    assert {threads for jobs, threads in seen if jobs == 2} == {1}
    assert {threads for jobs, threads in seen if jobs == 1} == {None}
    assert None not in two and None not in one
