"""lmlda-eval: experience from grasp trials, classification and grasp choice, instance held out."""

from __future__ import annotations

import json

import numpy as np
import pytest

from graspling.errors import InvalidInput
from graspling.evaluation.lmlda_eval import (LMLDAEvalConfig, ViewExperience, evaluate,
                                             experience_from_npz, experience_to_npz,
                                             instance_folds)


def synthetic_views(seed=0):
    """Two categories of three objects, three views each. Category a's spin images sit
    near +1, b's near -1; on a's views the grasp with term 5 holds and term 9 slips,
    on b's the other way round, and the heuristic always tries the slipping one first."""
    rng = np.random.default_rng(seed)
    views = []
    for category, centre, good, bad in (("a", 1.0, 5, 9), ("b", -1.0, 9, 5)):
        for k in range(3):
            for o in range(3):
                spin = centre + 0.3 * rng.standard_normal((40, 8))
                grasps = ({"term": bad, "success": False, "rank": 0, "strategy": "top",
                           "position": [0.0, 0.0, 0.05], "width": 0.05, "failure": "slipped"},
                          {"term": good, "success": True, "rank": 1, "strategy": "top",
                           "position": [0.01, 0.0, 0.05], "width": 0.05, "failure": None})
                views.append(ViewExperience(f"{category}_{k}", category, o, spin,
                                            rng.standard_normal((30, 3)) * 0.03, grasps, 4))
    return views


def test_folds_hold_out_one_instance_of_every_category():
    folds = instance_folds(synthetic_views())
    assert sorted(set(folds)) == [0, 1, 2]
    assert all(np.sum(folds == f) == 6 for f in range(3))


def test_evaluate_learns_which_grasp_goes_with_which_look():
    config = LMLDAEvalConfig(n_words=6, n_topics=4, n_iter=60, runs=2)
    result = evaluate(synthetic_views(), config, seed=0)
    assert result["n_views"] == 18 and result["n_folds"] == 3 and result["chance"] == 0.5
    assert result["accuracy"]["both/both"]["mean"] >= 0.9
    assert result["accuracy"]["both/appearance"]["mean"] >= 0.9
    assert result["accuracy"]["appearance/appearance"]["mean"] >= 0.9
    # the heuristic's first grasp always slips; LM-LDA picks the one that held on the
    # training objects that look alike
    assert result["grasp_success"]["heuristic"]["mean"] == 0.0
    assert result["grasp_success"]["lmlda"]["mean"] >= 0.9
    assert result["grasp_success"]["any"]["mean"] == 1.0


def test_experience_round_trips_through_its_file(tmp_path):
    views = synthetic_views()[:4]
    path = experience_to_npz(views, tmp_path / "e.npz")
    back = experience_from_npz(path)
    assert [v.object for v in back] == [v.object for v in views]
    assert np.array_equal(back[2].spin_images, views[2].spin_images)
    assert back[1].grasps == views[1].grasps
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    with pytest.raises(InvalidInput, match="not an LM-LDA experience"):
        experience_from_npz(tmp_path / "bad.npz")


def test_one_category_is_refused():
    views = [v for v in synthetic_views() if v.category == "a"]
    with pytest.raises(InvalidInput, match="two categories"):
        evaluate(views, LMLDAEvalConfig(runs=1))


@pytest.mark.slow
def test_the_command_collects_experience_in_simulation(tmp_path, capsys):
    from graspling.evaluation.cli import main

    out = tmp_path / "o"
    code = main(["lmlda-eval", "--categories", "box,can", "--orientations", "1",
                 "--grasps-per-view", "2", "--runs", "1", "--out", str(out)])
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["n_objects"] == 6 and summary["executed_grasps"] >= 6
    assert (out / "lmlda.png").stat().st_size > 5_000
    assert (out / "experience.npz").exists()
    from graspling.memory import MemoryStore

    with MemoryStore(out / "memory") as store:
        trials = store.working.grasp_trials()
    assert len(trials) == summary["executed_grasps"]
    assert all(t["scenario"] == "lmlda-experience" for t in trials)
