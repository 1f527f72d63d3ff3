"""Rendered cluttered scenes: mOSD labels, groups, determinism, skipped scenes, CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest

from graspling.errors import DatasetError, InvalidConfig
from graspling.evaluation.cli import main
from graspling.perception import read_cloud
from graspling.sim.camera import CameraConfig
from graspling.sim.scenes import (GROUPS, SceneConfig, _Body, _check_on_table, object_label,
                                  render_scene, scene_labels, scene_library)
from graspling.sim.world import TabletopWorld

SMALL = SceneConfig(camera=CameraConfig(width=240, height=180), objects_per_scene=(3, 4),
                    viewpoint_tries=2, settle_steps=240)


@pytest.fixture(scope="module")
def library():
    return scene_library("builtin")


@pytest.fixture(scope="module")
def scenes(library):
    sequences = np.random.SeedSequence(5).spawn(5)
    return [render_scene(library, i, sequences[i], SMALL) for i in range(5)]


def test_labels_follow_the_mosd_layout(scenes):
    for record, cloud in scenes:
        assert cloud is not None and cloud.grid_shape == (180, 240)
        labels = cloud.labels
        finite = np.isfinite(cloud.points).all(axis=1)
        np.testing.assert_array_equal(labels == 0, ~finite)   # 0 exactly where nothing valid is
        assert set(np.unique(labels)) <= {0, 1} | {object_label(k) for k in range(len(record["objects"]))}
        assert np.count_nonzero(labels == 1) > 0.2 * labels.size          # the table fills the view
        assert [o["label"] for o in record["objects"]] == [20 + 10 * k for k in range(len(record["objects"]))]
        for obj in record["objects"]:
            assert obj["visible_points"] == np.count_nonzero(labels == obj["label"])


def test_scene_i_belongs_to_group_i_mod_5(scenes):
    assert [r["group"] for r, _ in scenes] == list(GROUPS)
    assert all(3 <= len(r["objects"]) + len(r["fell_off"]) <= 4 for r, _ in scenes)


def test_the_table_points_lie_on_the_table_top(scenes):
    import graspling.sim.camera as camera

    record, cloud = scenes[0]
    world = camera.transform_cloud(cloud, np.asarray(record["camera"]["T_world_camera"]))
    z = world.points[cloud.labels == 1, 2]
    assert abs(np.median(z)) < 0.005 and np.percentile(np.abs(z), 99) < 0.03


def test_a_scene_is_the_same_for_the_same_seed(library, scenes):
    record, cloud = render_scene(library, 1, np.random.SeedSequence(5).spawn(5)[1], SMALL)
    assert record["objects"] == scenes[1][0]["objects"]
    np.testing.assert_array_equal(cloud.labels, scenes[1][1].labels)


def test_scene_labels_drop_legs_floor_and_invalid_returns():
    seg = np.array([3, 3, 8, 9, -1, 8])
    top = np.array([1, 0, 1, 1, 1, 1], dtype=bool)
    valid = np.array([1, 1, 1, 1, 1, 0], dtype=bool)
    assert scene_labels(seg, top, valid, 3, {8: 20, 9: 30}).tolist() == [1, 0, 20, 30, 0, 0]


def test_an_object_off_the_table_is_named_and_removed(library):
    import pybullet as p
    from graspling.sim.objects import create_body

    with TabletopWorld(SMALL.world_config()) as world:
        body = create_body(library[0], world.client, position=(3.0, 0.0, -0.7))
        inside = create_body(library[1], world.client, position=(0.5, 0.0, 0.05))
        bodies = [_Body(library[0], body, np.ones(3) * 0.03), _Body(library[1], inside, np.ones(3) * 0.03)]
        _check_on_table(world, bodies)
        assert "fell off the table" in bodies[0].fell and bodies[1].fell is None
        assert p.getNumBodies(physicsClientId=world.client) == 3   # table, floor, the one left


def test_bad_scene_settings_are_refused():
    with pytest.raises(InvalidConfig, match="objects_per_scene"):
        SceneConfig(objects_per_scene=(5, 2))
    with pytest.raises(InvalidConfig, match="elevation"):
        SceneConfig(elevation_deg=(5.0, 30.0))
    with pytest.raises(DatasetError, match="no object library"):
        scene_library("")


@pytest.mark.slow
def test_render_scenes_then_eval_segmentation_reads_them(tmp_path, capsys):
    out = tmp_path / "scenes"
    assert main(["render-scenes", "--library", "builtin", "--scenes", "2", "--objects-per-scene", "3", "4",
                 "--seed", "3", "--out", str(out), "--quiet"]) == 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["command"] == "render-scenes" and manifest["summary"]["written"] == 2
    assert [s["group"] for s in manifest["scenes"]] == ["separated", "touching"]
    cloud = read_cloud(out / manifest["scenes"][0]["file"])
    assert cloud.grid_shape == (480, 640) and cloud.labels.max() >= 40
    assert (out / "preview.png").stat().st_size > 10_000
    assert main(["eval-segmentation", str(out), "--out", str(tmp_path / "eval")]) == 0
    result = json.loads((tmp_path / "eval" / "result.json").read_text())
    assert set(result["groups"]) == {"separated", "touching"}
    assert result["object_recall"] > 0.5 and result["table_iou_mean"] > 0.9


def test_scenes_hold_only_objects_of_the_chosen_size(library):
    from graspling.sim.scenes import eligible_objects, upright_extent

    config = SceneConfig()
    chosen = eligible_objects(library, config)
    assert 0 < len(chosen) < len(library)          # the flat books and plates are left out
    for spec in chosen:
        extent = upright_extent(spec)
        assert 0.03 <= extent[2] <= 0.35 and max(extent[:2]) <= 0.25
    everything = eligible_objects(library, config.replace(object_height=(0.0, 10.0), max_object_width=10.0))
    assert len(everything) == len(library)
    with pytest.raises(DatasetError, match="no object"):
        eligible_objects(library, config.replace(object_height=(5.0, 6.0)))
