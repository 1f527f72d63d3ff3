"""The view-dataset renderer: viewpoints, layout, crops, determinism, cache, CLI."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from graspling.errors import DatasetError, InvalidConfig
from graspling.sim.objects import ObjectLibrary, ObjectSpec, builtin_library
from graspling.sim.render import RenderConfig, render_dataset, viewpoints

CATEGORIES = ["can", "mug"]


@settings(max_examples=50, deadline=None)
@given(st.integers(1, 60), st.lists(st.sampled_from([30.0, 45.0, 60.0, 75.0]), min_size=1, max_size=4,
                                    unique=True))
def test_viewpoints_cover_the_turntable(views, elevations):
    points = viewpoints(views, elevations)
    assert len(points) == views
    assert len({p.tag for p in points}) == views           # unique file names
    assert {p.elevation for p in points} <= set(elevations)
    counts = [sum(p.elevation == e for p in points) for e in elevations[:min(views, len(elevations))]]
    assert max(counts) - min(counts) <= 1                   # split evenly
    assert all(0 <= p.azimuth < 360 for p in points)


@pytest.fixture(scope="module")
def small_library():
    return builtin_library().select(names=["can_1", "mug_2"])


@pytest.fixture(scope="module")
def rendered(tmp_path_factory, small_library):
    out = tmp_path_factory.mktemp("views")
    render_dataset(small_library, out, views_per_object=3, seed=4, jobs=1, progress=False)
    return out


def test_dataset_is_written_in_the_washington_layout(rendered):
    manifest = json.loads((rendered / "manifest.json").read_text())
    assert manifest["seed"] == 4 and manifest["config"]["views_per_object"] == 3
    assert manifest["summary"]["objects"] == 2 and manifest["summary"]["views"] == 6
    for obj in manifest["objects"]:
        assert obj["instance"] in ("can_1", "mug_2")
        for view in obj["views"]:
            assert view["status"] == "ok"
            e, a = int(view["elevation"]), int(view["azimuth"])
            assert view["file"] == f"{obj['category']}/{obj['instance']}/{obj['instance']}_{e}_{a:03d}.pcd"
            assert (rendered / view["file"]).exists() and (rendered / view["mask"]).exists()
            assert np.asarray(view["T_world_camera"]).shape == (4, 4)
    assert (rendered / "contact_sheet.png").exists()


def test_crops_come_from_detection_and_match_the_truth(rendered):
    from graspling.perception import read_cloud

    manifest = json.loads((rendered / "manifest.json").read_text())
    for obj in manifest["objects"]:
        extent = np.asarray(obj["extent"])
        for view in obj["views"]:
            cloud = read_cloud(rendered / view["file"])
            assert len(cloud) == view["points"] > 300
            assert cloud.colors is not None
            # The crop is the object seen from the camera: in range and of its size.
            depth = cloud.points[:, 2]
            assert 0.6 < depth.min() and depth.max() < 1.0
            size = np.ptp(cloud.points, axis=0).max()
            assert 0.5 * extent.max() < size < 1.3 * np.linalg.norm(extent)
            assert view["iou"] > 0.6 and view["precision"] > 0.9
            truth = cv2.imread(str(rendered / view["mask"]), cv2.IMREAD_GRAYSCALE) > 0
            assert truth.sum() == view["truth_pixels"]


def test_rendering_is_deterministic_for_a_seed(tmp_path, rendered, small_library):
    render_dataset(small_library.select(names=["can_1"]), tmp_path, views_per_object=3, seed=4,
                   progress=False)
    for path in sorted((tmp_path / "can").rglob("*.pcd")):
        assert path.read_bytes() == (rendered / path.relative_to(tmp_path)).read_bytes()
    other = tmp_path / "other"
    render_dataset(small_library.select(names=["can_1"]), other, views_per_object=3, seed=5,
                   progress=False)
    first = sorted((other / "can").rglob("*.pcd"))[0]
    assert first.read_bytes() != (rendered / first.relative_to(other)).read_bytes()


def test_second_run_with_the_same_config_is_cached(rendered, small_library):
    stamps = {p: p.stat().st_mtime_ns for p in rendered.rglob("*.pcd")}
    render_dataset(small_library, rendered, views_per_object=3, seed=4, progress=False)
    manifest = json.loads((rendered / "manifest.json").read_text())
    assert manifest["summary"]["cached_objects"] == 2
    assert all(p.stat().st_mtime_ns == t for p, t in stamps.items())


@pytest.mark.slow
def test_parallel_run_gives_the_same_files(tmp_path, rendered, small_library):
    render_dataset(small_library, tmp_path, views_per_object=3, seed=4, jobs=2, progress=False)
    ours = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*.pcd"))
    assert ours == sorted(p.relative_to(rendered) for p in rendered.rglob("*.pcd"))
    for rel in ours:
        assert (tmp_path / rel).read_bytes() == (rendered / rel).read_bytes()


def test_an_object_that_fails_is_listed_and_the_rest_rendered(tmp_path, small_library):
    broken = tmp_path / "broken.obj"
    broken.write_text("not a mesh\n")
    library = ObjectLibrary([small_library["can_1"], ObjectSpec("teapot", "pot", broken)], "mixed")
    render_dataset(library, tmp_path / "out", views_per_object=1, seed=0, progress=False)
    manifest = json.loads((tmp_path / "out" / "manifest.json").read_text())
    assert list(manifest["summary"]["failed_objects"]) == ["teapot"]
    assert "ObjectLoadError" in manifest["summary"]["failed_objects"]["teapot"]
    assert manifest["summary"]["written"] == 1


def test_bad_render_requests_are_named(tmp_path):
    with pytest.raises(InvalidConfig, match="views_per_object"):
        RenderConfig(views_per_object=0)
    with pytest.raises(InvalidConfig, match="elevations"):
        RenderConfig(elevations_deg=(95.0,))
    with pytest.raises(DatasetError, match="no objects"):
        render_dataset("builtin", tmp_path, categories=["unicorn"], progress=False)


@pytest.mark.slow
def test_cli_renders_and_reports(tmp_path, capsys):
    from graspling.evaluation.cli import main

    code = main(["render-dataset", "--objects", "builtin", "--categories", "ball",
                 "--views-per-object", "2", "--seed", "1", "--quiet", "--out", str(tmp_path)])
    assert code == 0
    assert "6 of 6 views of 3 objects" in capsys.readouterr().out
    assert (tmp_path / "crop_iou.png").exists()
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert manifest["command"] == "render-dataset" and manifest["seed"] == 1


@pytest.mark.slow
def test_builtin_dataset_renders_once_into_its_cache(tmp_path):
    from graspling.sim.render import builtin_dataset

    root = builtin_dataset(cache_dir=tmp_path, views_per_object=1, jobs=1, progress=False)
    manifest_path = root / "manifest.json"
    manifest = json.loads(manifest_path.read_text())
    assert root.parent == tmp_path / "datasets"
    assert manifest["summary"]["objects"] == 30 and manifest["summary"]["categories"] == 10
    assert manifest["summary"]["written"] >= 28
    stamp = manifest_path.stat().st_mtime_ns
    assert builtin_dataset(cache_dir=tmp_path, views_per_object=1, jobs=1, progress=False) == root
    assert manifest_path.stat().st_mtime_ns == stamp
