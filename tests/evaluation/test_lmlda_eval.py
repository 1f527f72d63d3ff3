"""lmlda-eval: experience from grasp trials, classification and grasp choice, instance held out."""

from __future__ import annotations

import json

import numpy as np
import pytest

from graspling.errors import InvalidConfig, InvalidInput
from graspling.evaluation.lmlda_eval import (LMLDAEvalConfig, ViewExperience, category_folds,
                                             choose, evaluate, experience_from_npz,
                                             experience_to_npz, instance_folds, pooled_experience,
                                             plot_inferred_grasps, plot_results,
                                             select_instances, success_scores)


def _views(kinds, orientations, seed):
    """Three objects of every kind ``(category, centre, good, bad)``, ``orientations``
    views each: spin images near ``centre``; the grasp with term ``bad`` slips and is
    tried first, the one with term ``good`` holds."""
    rng = np.random.default_rng(seed)
    views = []
    for category, centre, good, bad in kinds:
        for k in range(3):
            for o in range(orientations):
                spin = centre + 0.3 * rng.standard_normal((40, 8))
                grasps = ({"term": bad, "success": False, "rank": 0, "strategy": "top",
                           "position": [0.0, 0.0, 0.05], "width": 0.05, "failure": "slipped"},
                          {"term": good, "success": True, "rank": 1, "strategy": "top",
                           "position": [0.01, 0.0, 0.05], "width": 0.05, "failure": None})
                views.append(ViewExperience(f"{category}_{k}", category, o, spin,
                                            rng.standard_normal((30, 3)) * 0.03, grasps, 4))
    return views


def synthetic_views(seed=0):
    """Two categories of three objects, three views each. Category a's spin images sit
    near +1, b's near -1; on a's views the grasp with term 5 holds and term 9 slips,
    on b's the other way round, and the heuristic always tries the slipping one first."""
    return _views((("a", 1.0, 5, 9), ("b", -1.0, 9, 5)), 3, seed)


def three_kinds(seed=0):
    """Three categories: a and c look alike (spin images near +1, c a little off) and
    hold with term 5, b looks apart (-1) and holds with term 9; the heuristic always
    tries the grasp that slips first (term 9 on a and c, term 5 on b)."""
    return _views((("a", 1.0, 5, 9), ("b", -1.0, 9, 5), ("c", 1.3, 5, 9)), 2, seed)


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
    # scores lie in [0, 1]: a margin of 1 never overrules the heuristic's first
    kept = evaluate(synthetic_views(), config.replace(switch_margin=1.0, runs=1), seed=0)
    assert kept["grasp_success"]["lmlda"]["mean"] == 0.0
    assert result["grasp_success"]["any"]["mean"] == 1.0


def test_a_category_never_grasped_is_grasped_like_the_ones_it_looks_like(tmp_path):
    views = three_kinds()
    assert category_folds(views).tolist() == [0] * 6 + [1] * 6 + [2] * 6
    result = evaluate(views, LMLDAEvalConfig(n_words=6, n_topics=4, n_iter=40, runs=1), seed=0)
    unseen = result["grasp_success_unseen"]
    assert result["runs"][0]["n_views_chosen_unseen"] == 18
    assert result["grasp_success"]["lmlda"]["mean"] >= 0.9     # categories learned
    assert unseen["heuristic"]["mean"] == 0.0 and unseen["any"]["mean"] == 1.0
    # c held out: it looks like a, whose good grasp holds on c too; a held out: like c.
    # b held out looks like neither and its good grasp is a's bad one, so at most
    # two thirds of the unseen views can be right
    assert unseen["lmlda"]["mean"] >= 0.6
    assert result["grasp_gain_unseen"]["mean"] >= 0.6
    assert set(result["timing"]) == {"fit_both_s", "fit_appearance_s", "infer_ms_per_view"}
    assert plot_results(result, tmp_path / "r.png").stat().st_size > 5_000
    picture = plot_inferred_grasps(views, result, tmp_path / "g.png")
    assert picture.stat().st_size > 10_000
    assert plot_inferred_grasps(views, result, tmp_path / "u.png", key="unseen_examples")


def test_the_chooser_prefers_the_grasp_that_holds_over_the_one_often_tried():
    R = 4
    proba = np.zeros(2 * R)
    proba[[0, R + 0]] = [0.30, 0.40]    # term 0: tried often, held less than half the time
    proba[[1, R + 1]] = [0.10, 0.01]    # term 1: tried less, nearly always held
    proba[[2, R + 2]] = [0.05, 0.15]    # term 2: held a quarter of the time
    scores = success_scores(proba, R)
    assert scores[1] > scores[0] > scores[2]
    executed = [{"term": 0}, {"term": 1}, {"term": 2}]
    assert choose(executed, scores) == 1
    assert choose(executed, success_scores(proba[:R] / proba[:R].sum(), R)) == 0
    assert choose([{"term": 3}, {"term": 3}], scores) == 0       # ties: the planner's order


def test_the_chooser_overrules_the_planners_first_only_by_more_than_the_margin():
    scores = np.array([0.50, 0.85, 0.95, 0.0])
    # the best (term 2) scores 0.45 above the planner's first (term 0)
    assert choose([{"term": 0}, {"term": 1}, {"term": 2}], scores, 0.4) == 2
    assert choose([{"term": 0}, {"term": 1}, {"term": 2}], scores, 0.45) == 0
    assert choose([{"term": 0}, {"term": 1}], scores, 0.4) == 0    # 0.35 above: kept
    # a margin of 0 is the best score, ties to the planner's order
    assert choose([{"term": 0}, {"term": 1}], scores, 0.0) == 1
    assert choose([{"term": 0}, {"term": 0}], scores, 0.0) == 0
    assert LMLDAEvalConfig().switch_margin == 0.4
    for bad in (-0.1, float("nan"), True, "0.4"):
        with pytest.raises(InvalidConfig, match="switch_margin"):
            LMLDAEvalConfig(switch_margin=bad).validate()


def test_instances_select_categories_with_enough_objects():
    from types import SimpleNamespace as Spec

    library = [Spec(name=n, category=c) for n, c in
               (("m2", "mug"), ("m1", "mug"), ("m3", "mug"), ("p1", "plate"), ("b1", "box"),
                ("b2", "box"))]
    assert [s.name for s in select_instances(library, 2)] == ["m1", "m2", "b1", "b2"]
    with pytest.raises(InvalidInput, match="fewer than two categories"):
        select_instances(library, 3)
    with pytest.raises(InvalidConfig):
        select_instances(library, 1)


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


def test_the_command_pools_the_experiences_it_is_given(tmp_path, capsys):
    from graspling.evaluation.cli import main

    views = synthetic_views()
    first = experience_to_npz(views[:9], tmp_path / "a.npz")
    second = experience_to_npz(views[9:], tmp_path / "b.npz")
    config = tmp_path / "c.toml"
    config.write_text("[lmlda_eval]\nn_topics = 3\nn_words = 6\nn_iter = 40\n")
    out = tmp_path / "o"
    assert main(["lmlda-eval", "--experience", str(first), "--experience", str(second),
                 "--runs", "1", "--config", str(config), "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["n_views"] == 18 and summary["n_categories"] == 2
    assert summary["experience"] == [str(first), str(second)]
    assert summary["config"]["switch_margin"] == 0.4
    assert "18 views" in capsys.readouterr().out
    with pytest.raises(InvalidInput, match="more than once"):
        pooled_experience([first, tmp_path / "." / "a.npz"])
    both = experience_to_npz(views[6:12], tmp_path / "overlap.npz")
    with pytest.raises(InvalidInput, match="has views in both"):
        pooled_experience([first, both])


@pytest.mark.slow
def test_the_command_collects_experience_in_simulation(tmp_path, capsys):
    from graspling.evaluation.cli import main

    out = tmp_path / "o"
    config = tmp_path / "c.toml"
    config.write_text("[lmlda_eval]\nn_topics = 3\nn_words = 10\nn_iter = 50\n")
    # --selection names an OCRTOC selection; another library keeps all its objects
    code = main(["lmlda-eval", "--categories", "box,can", "--orientations", "1",
                 "--grasps-per-view", "2", "--runs", "1", "--config", str(config),
                 "--selection", "dev", "--out", str(out)])
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["n_objects"] == 6 and summary["executed_grasps"] >= 6
    assert summary["selection"] == "dev"
    assert (out / "lmlda.png").stat().st_size > 5_000
    assert (out / "inferred_grasps.png").stat().st_size > 5_000
    assert "grasp_success_unseen" in summary and "gain_both_over_appearance_training" in summary
    assert (out / "experience.npz").exists()
    from graspling.memory import MemoryStore

    with MemoryStore(out / "memory") as store:
        trials = store.working.grasp_trials()
    assert len(trials) == summary["executed_grasps"]
    assert all(t["scenario"] == "lmlda-experience" for t in trials)
