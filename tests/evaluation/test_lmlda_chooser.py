"""LM-LDA's grasp choice as robot code and as a planner of the grasp trials."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from graspling.errors import InvalidConfig, InvalidInput
from graspling.evaluation.grasp_trials import GraspTrialsConfig, plan_for, run_grasp_trials
from graspling.evaluation.lmlda_eval import experience_from_npz
from graspling.evaluation.lmlda_eval import (LMLDAEvalConfig, ViewExperience, experience_to_npz,
                                             success_scores, train_chooser)
from graspling.grasping import GraspConfig
from graspling.perception import DescriptorConfig, compute_spin_images
from graspling.perception.synthetic import box_surface, cylinder_surface
from graspling.perception.types import TablePlane

from .test_lmlda_eval import synthetic_views

TABLE = TablePlane([0.0, 0.0, 1.0], 0.0)


def test_the_chooser_prefers_the_grasp_that_held_on_views_that_look_alike():
    chooser = train_chooser(synthetic_views(), LMLDAEvalConfig(n_topics=4, n_words=10))
    rng = np.random.default_rng(7)
    like_a = chooser.scores(1.0 + 0.3 * rng.standard_normal((40, 8)))
    like_b = chooser.scores(-1.0 + 0.3 * rng.standard_normal((40, 8)))
    assert like_a.shape == (chooser.vocabulary.n_terms,)
    # on a's views term 5 held and 9 slipped; on b's the other way round
    assert like_a[5] > like_a[9] and like_b[9] > like_b[5]
    # the experiment's switch margin goes with the chooser into the trials' ranking
    assert chooser.margin == 0.4
    assert train_chooser(synthetic_views(), LMLDAEvalConfig(n_topics=4, n_words=10,
                                                            switch_margin=0.1)).margin == 0.1


def test_a_chooser_needs_a_grasp_that_held():
    views = [ViewExperience(v.object, v.category, v.orientation, v.spin_images, v.points,
                            tuple(dict(g, success=False) for g in v.grasps), v.candidates)
             for v in synthetic_views()]
    with pytest.raises(InvalidInput, match="held"):
        train_chooser(views)


def _experience(tmp_path):
    """Views of synthetic boxes and cans with real spin images; the executed grasps'
    terms are the heuristic's own, so that the plans below share them."""
    from graspling.evaluation.lmlda_eval import _terms
    from graspling.grasping import plan_grasps

    vocabulary = _terms(LMLDAEvalConfig())
    rng = np.random.default_rng(0)
    views = []
    for k in range(13):      # 26 views: at least the model's 25 topics
        for category, cloud in (("box", box_surface((0.06, 0.05, 0.12), n=1500, rng=rng)),
                                ("can", cylinder_surface(0.03, 0.11, n=1500, rng=rng))):
            plan = plan_grasps(cloud, TABLE, config=GraspConfig.for_jaco())
            # the last grasps of each plan held, the first ones slipped
            grasps = tuple({"term": vocabulary.encode(g), "success": i >= 2, "rank": i,
                            "strategy": g.strategy.value, "position": [0.0, 0.0, 0.0],
                            "width": float(g.width), "failure": None if i >= 2 else "slipped"}
                           for i, g in enumerate(plan.grasps[:4]))
            spin = compute_spin_images(cloud, DescriptorConfig()).spin_images
            views.append(ViewExperience(f"{category}_{k}", category, 0, spin, cloud[:50],
                                        grasps, len(plan.grasps)))
    return experience_to_npz(views, tmp_path / "experience.npz")


def test_the_lmlda_planner_ranks_the_heuristics_checked_grasps(tmp_path):
    path = str(_experience(tmp_path))
    config = GraspTrialsConfig(planners=("heuristic", "lmlda"), lmlda_experience=path)
    cloud = box_surface((0.06, 0.05, 0.12), n=1500, rng=np.random.default_rng(9))
    chooser = train_chooser(experience_from_npz(path))
    heuristic, _ = plan_for("heuristic", cloud, TABLE, config)
    ranked, _ = plan_for("lmlda", cloud, TABLE, config, cloud=cloud, chooser=chooser)
    assert len(ranked.grasps) == len(heuristic.grasps) > 1
    assert {g.position.tobytes() for g in ranked.grasps} == \
        {g.position.tobytes() for g in heuristic.grasps}
    scores = chooser.scores(compute_spin_images(cloud, DescriptorConfig()).spin_images)
    values = [scores[chooser.vocabulary.encode(g)] for g in ranked.grasps]
    assert values == sorted(values, reverse=True)
    assert values[0] > values[-1]          # the order is not the heuristic's by accident
    # after a failed grasp, the others are ranked against the first of them (the one
    # the heuristic would try next), and the failed one and its like come last
    from graspling.evaluation.grasp_trials import _same_grasp

    failed = [ranked.grasps[0]]
    again, _ = plan_for("lmlda", cloud, TABLE, config, cloud=cloud, chooser=chooser,
                        failed=failed)
    tried = [g for g in heuristic.grasps if _same_grasp(g, failed[0])]
    fresh = dataclasses.replace(heuristic, grasps=tuple(g for g in heuristic.grasps
                                                        if g not in tried))
    spin = compute_spin_images(cloud, DescriptorConfig()).spin_images
    expected = chooser.rank(fresh, spin).grasps + tuple(tried)
    assert [g.position.tobytes() for g in again.grasps] == [g.position.tobytes() for g in expected]
    assert tried and len(tried) < len(heuristic.grasps)
    # without the look it keeps the heuristic's order
    unranked, _ = plan_for("lmlda", cloud, TABLE, config, chooser=chooser)
    assert [g.position.tobytes() for g in unranked.grasps] == \
        [g.position.tobytes() for g in heuristic.grasps]
    with pytest.raises(InvalidInput, match="chooser"):
        plan_for("lmlda", cloud, TABLE, config, cloud=cloud)


def test_the_lmlda_planner_needs_its_experience_and_chooser():
    with pytest.raises(InvalidConfig, match="lmlda_experience"):
        GraspTrialsConfig(planners=("lmlda",))
    from graspling.sim.objects import load_library

    config = GraspTrialsConfig(planners=("lmlda",), lmlda_experience="experience.npz")
    with pytest.raises(InvalidInput, match="chooser"):
        run_grasp_trials(load_library("builtin"), config)


def test_success_scores_of_held_and_failed_terms():
    proba = np.array([[0.2, 0.1, 0.1, 0.3, 0.3, 0.0]])   # 3 terms held, 3 failed
    np.testing.assert_allclose(success_scores(proba, 3), [[0.4, 0.25, 1.0]])
