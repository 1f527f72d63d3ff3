"""The serve-a-meal demonstration (Sect. 8.4)."""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest

from graspling.evaluation.serve_meal import ServeMealConfig, _project, annotate, run_serve_meal
from graspling.errors import InvalidConfig


def test_default_config_places_every_course():
    config = ServeMealConfig()
    for category in config.meal:
        x, y = config.place_of(category)
        assert y < config.serving_y            # places lie in the serving area
    assert config.place_of("teapot") is None
    assert config.serve_instance not in config.teach_instances


@pytest.mark.parametrize("values", [{"meal": ()}, {"meal": ("mug", "teapot")},
                                    {"serve_instance": 1}, {"teach_views": 0},
                                    {"table_layout": ((0.4, 0.0),)},
                                    {"unknown_threshold": 2.0}])
def test_invalid_meal_config(values):
    with pytest.raises(InvalidConfig):
        ServeMealConfig.from_dict(values)


def _frame(rgb=None):
    from graspling.sim.camera import look_at

    T = look_at((-0.35, 0.0, 0.8), (0.45, 0.0, 0.0))
    K = np.array([[500.0, 0, 320.0], [0, 500.0, 240.0], [0, 0, 1]])
    rgb = np.full((480, 640, 3), 90, np.uint8) if rgb is None else rgb
    return SimpleNamespace(T_world_camera=T, intrinsics=K, rgb=rgb)


def test_projection_puts_the_look_at_target_on_the_principal_point():
    frame = _frame()
    uv = _project(np.array([[0.45, 0.0, 0.0]]), frame)[0]
    np.testing.assert_allclose(uv, [320.0, 240.0], atol=1e-6)
    # a point further left in the world (+y) appears left in the image
    left = _project(np.array([[0.45, 0.2, 0.0]]), frame)[0]
    assert left[0] < 320.0


def test_annotate_draws_labels_without_touching_the_input():
    frame = _frame()
    image = annotate(frame, [(np.array([0.45, 0.0, 0.0]), "mug", (220, 60, 30))], "step 1")
    assert image.shape == frame.rgb.shape
    assert np.all(frame.rgb == 90)
    assert np.any(np.all(image[230:250, 310:330] == (220, 60, 30), axis=-1))
    assert np.all(image[5, 300] == 255) or np.any(image[:26] != 90)


@pytest.mark.slow
def test_small_meal_is_taught_recognised_and_served(tmp_path):
    from graspling.memory import MemoryStore
    from graspling.sim.objects import builtin_library

    config = ServeMealConfig(meal=("bottle", "bowl"), teach_instances=(1,), teach_views=2,
                             exploration=("box", "ball"), exploration_views=1, n_words=20)
    with MemoryStore(tmp_path / "memory") as store:
        report = run_serve_meal(builtin_library(), store, config, seed=0, out=tmp_path)
        views = store.perceptual.counters()["views"]
        grasps = store.working.grasp_trials()
    assert report["categories_known"] == ["bottle", "bowl"]
    assert views == 4 and len(report["taught_views"]) == 4
    first = report["steps"][0]
    assert len(first["seen"]) == 2
    # the robot serves the object nearest its base first
    nearest = min(first["seen"], key=lambda e: e["distance_to_base"])
    assert first["picked"]["track_id"] == nearest["track_id"]
    assert report["picks"] >= 2 and len(grasps) == report["picks"]
    seen = [e for s in report["steps"] for e in s["seen"]]
    assert all(e["correct"] == (e["true_category"] == e["label"]) for e in seen)
    assert report["recognition_accuracy"] == pytest.approx(
        sum(e["correct"] for e in seen) / len(seen))
    assert all((tmp_path / s["image"]).exists() for s in report["steps"])
    assert (tmp_path / report["served_picture"]).exists()
    assert report["served"] == sum(v["served"] for v in report["final"].values())


def test_command_reports_a_run_where_nothing_was_seen(tmp_path, monkeypatch, capsys):
    import graspling.evaluation.serve_meal as scenario
    from graspling.evaluation.cli import main

    def nothing_seen(library, store, config, seed=0, out=None, progress=False):
        return {"served": 0, "objects": 4, "picks": 0, "successful_picks": 0,
                "recognition_accuracy": None, "wall_time_s": 1.0}

    monkeypatch.setattr(scenario, "run_serve_meal", nothing_seen)
    assert main(["serve-meal", "--out", str(tmp_path / "meal")]) == 0
    assert "recognition accuracy n/a (no object was seen)" in capsys.readouterr().out
    report = json.loads((tmp_path / "meal" / "report.json").read_text())
    assert report["recognition_accuracy"] is None and report["served"] == 0
