"""The synthetic multimodal object set and the ``graspling mlda-eval`` command."""

from __future__ import annotations

import json

import numpy as np
import pytest

from graspling.evaluation.cli import EXIT_ERROR, main
from graspling.evaluation.multimodal import CATEGORIES, MLDAEvalConfig, make_multimodal_objects
from graspling.errors import InvalidConfig, InvalidInput


def test_object_set_is_deterministic_and_shaped_like_the_paper():
    a = make_multimodal_objects(seed=4)
    b = make_multimodal_objects(seed=4)
    c = make_multimodal_objects(seed=5)
    for m in a.histograms:
        np.testing.assert_array_equal(a.histograms[m], b.histograms[m])
    assert not np.array_equal(a.histograms["visual"], c.histograms["visual"])
    assert a.sizes == {"visual": 500, "audio": 50, "haptic": 15, "words": len(a.lexicon)}
    assert np.bincount(a.labels).tolist() == [5] * 6 + [4] * 5
    assert a.histograms["haptic"].sum(axis=1).tolist() == [162 * 5] * 50
    # every object's description is in its word histogram
    for j, said in enumerate(a.descriptions):
        assert a.histograms["words"][j].sum() == len(said)


def _mean_profile(data, modality, category):
    h = data.histograms[modality][data.labels == category]
    return (h / h.sum(axis=1, keepdims=True)).mean(axis=0)


def test_look_alike_categories_differ_in_another_sense():
    data = make_multimodal_objects(seed=0)
    names = [c[0] for c in CATEGORIES]
    plastic, glass, shampoo = (names.index(n) for n in ("plastic bottle", "glass bottle", "shampoo"))

    def nearest(m, c):
        d = [np.abs(_mean_profile(data, m, c) - _mean_profile(data, m, o)).sum() if o != c else np.inf
             for o in range(len(names))]
        return int(np.argmin(d))

    # glass bottles are the category that looks most like plastic bottles, shampoo the one
    # that sounds most like them; and the look-alike does not sound alike (and the reverse)
    assert nearest("visual", plastic) == glass and nearest("audio", plastic) == shampoo
    assert nearest("audio", plastic) != glass and nearest("visual", plastic) != shampoo


def test_as_list_hides_words_of_objects_not_taught():
    data = make_multimodal_objects(seed=0)
    X = data.as_list([0, 3])
    assert X[3][[0, 3]].sum() > 0 and X[3][np.r_[1, 2, 4:50]].sum() == 0
    assert data.as_list(drop=("words",))[3] is None


def test_object_set_with_fewer_categories():
    data = make_multimodal_objects(50, seed=100, n_categories=10)
    assert data.n_categories == 10 and data.category_names[-1] == "rattle"
    assert np.bincount(data.labels).tolist() == [5] * 10
    assert "tea" not in data.lexicon and "rattle" in data.lexicon
    assert data.histograms["words"].shape == (50, len(data.lexicon))
    # all 11 by default, drawn as before
    full = make_multimodal_objects(50, seed=100)
    assert full.n_categories == 11 and "tea" in full.lexicon
    with pytest.raises(InvalidInput, match="n_categories"):
        make_multimodal_objects(50, n_categories=12)


def test_bad_generator_and_config_values():
    with pytest.raises(InvalidInput, match="at least 11"):
        make_multimodal_objects(n_objects=5)
    with pytest.raises(InvalidConfig, match="word_counts"):
        MLDAEvalConfig(word_counts=(5, 80))
    with pytest.raises(InvalidConfig, match="forgetting_factors"):
        MLDAEvalConfig(forgetting_factors=(0.1, 1.2))
    with pytest.raises(InvalidConfig, match="pf_evidence"):
        MLDAEvalConfig(pf_evidence="perception")
    with pytest.raises(InvalidConfig, match="pf_init"):
        MLDAEvalConfig(pf_init="uniform")
    # refused at once, as PFoMLDA would refuse it inside the first trial
    with pytest.raises(InvalidConfig, match="random"):
        MLDAEvalConfig(pf_evidence="all", pf_init="random")
    MLDAEvalConfig(pf_evidence="words", pf_init="random")
    for bad in ((0.2, 0.1), (0.0, 1.5), (0.1,), ("0", "1"), (True, 1.0), 0.5):
        with pytest.raises(InvalidConfig, match="pf_forgetting_range"):
            MLDAEvalConfig(pf_forgetting_range=bad)


def test_the_particle_filter_of_the_experiments_follows_the_config():
    from graspling.evaluation.multimodal import _learners

    model = _learners(MLDAEvalConfig(pf_evidence="all", pf_init="mixture"), 0)["pfomlda"]()
    assert (model.evidence, model.init) == ("all", "mixture")
    default = _learners(MLDAEvalConfig(), 0)["pfomlda"]()
    assert (default.evidence, default.init) == ("words", "sequential")
    assert default.forgetting_range == (0.0, 1.0)
    pinned = MLDAEvalConfig.from_dict({"pf_forgetting_range": [0, 0]})
    assert _learners(pinned, 0)["pfomlda"]().forgetting_range == (0.0, 0.0)


@pytest.mark.slow
def test_mlda_eval_command_writes_summary_and_figures(tmp_path):
    config = tmp_path / "small.toml"
    config.write_text(
        "n_objects = 33\ntrials = 1\nbatch_iter = 40\nonline_iter = 15\ntransform_iter = 10\n"
        "n_particles = 4\nword_counts = [5, 33]\nforgetting_factors = [0.1, 1.0]\n"
        "forgetting_every = 11\nthreshold_step = 0.1\nmds_snapshots = [1, 33]\nmds_words = 10\n")
    out = tmp_path / "out"
    assert main(["mlda-eval", "--out", str(out), "--config", str(config), "--seed", "1"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["command"] == "mlda-eval" and summary["seed"] == 1
    assert summary["data"]["synthetic"] is True
    majority = summary["data"]["majority_share"]
    assert majority == pytest.approx(3 / 33)   # a constant predictor under Hungarian matching
    acc = {n: {m: summary["accuracy_vs_words"][n][m]["mean"] for m in
               ("vb_batch", "gibbs_batch", "gibbs_online", "pfomlda")} for n in ("5", "33")}
    # the Gibbs learners are far above a constant predictor (the trends: test_paper_trends)
    for method in ("gibbs_batch", "gibbs_online", "pfomlda"):
        assert acc["33"][method] >= majority + 0.4
    assert acc["33"]["vb_batch"] > majority
    lik = summary["likelihood"]
    assert lik["accuracy_selected"] == lik["accuracy"][lik["best_init"]]
    assert summary["forgetting"]["checkpoints"] == [1, 11, 22, 33]
    assert set(summary["forgetting"]["final_accuracy"]) == {"lambda=0.1", "lambda=1.0", "gibbs_online",
                                                           "pfomlda", "gibbs_batch"}
    assert summary["forgetting"]["online_forgetting_factor"] == pytest.approx(0.02)
    spread = summary["forgetting"]["std_accuracy"]
    assert spread["gibbs_online"] == [0.0] * 4   # one trial
    recall = summary["word_recall"]["at_A_0.5"]
    assert recall["plain"]["n_estimated"] >= recall["tfidf"]["n_estimated"] > 0
    shares = summary["word_recall"]["function_word_share"]
    assert shares["tfidf"]["mean"] < shares["plain"]["mean"]
    for name in summary["figures"]:
        assert (out / name).stat().st_size > 10_000
    assert len(summary["figures"]) == 7 and "likelihood_per_sweep.png" in summary["figures"]
    assert "accuracy_vs_objects_seen.png" in summary["figures"]


def test_mlda_eval_rejects_a_bad_config(tmp_path, capsys):
    config = tmp_path / "bad.toml"
    config.write_text("n_objects = 5\n")
    assert main(["mlda-eval", "--out", str(tmp_path / "o"), "--config", str(config)]) == EXIT_ERROR
    assert "InvalidConfig" in capsys.readouterr().err


def test_acquired_histograms_load_as_an_object_set(tmp_path):
    from graspling.evaluation.multimodal import fit_config_to, load_object_set

    rng = np.random.default_rng(0)
    path = tmp_path / "histograms.npz"
    np.savez(path, visual=rng.integers(0, 5, (6, 8)), audio=rng.integers(0, 5, (6, 4)),
             haptic=rng.integers(0, 5, (6, 3)), words=np.array([[2, 0, 1]] * 3 + [[0, 1, 1]] * 3),
             labels=np.repeat([0, 1], 3), names=np.array([f"o{i}" for i in range(6)]),
             lexicon=np.array(["mug", "can", "hard"]), categories=np.array(["mug", "can"]))
    data = load_object_set(path)
    assert data.n_objects == 6 and data.n_categories == 2
    assert data.descriptions[0] == ("mug", "mug", "hard")
    assert data.sizes == {"visual": 8, "audio": 4, "haptic": 3, "words": 3}
    cfg = fit_config_to(MLDAEvalConfig(), data)
    assert cfg.n_categories == 2 and cfg.word_counts == (5, 6) and cfg.mds_snapshots == (1, 6)
    np.savez(tmp_path / "bad.npz", visual=np.zeros((2, 2)))
    with pytest.raises(InvalidInput, match="lacks"):
        load_object_set(tmp_path / "bad.npz")
    with pytest.raises(InvalidInput, match="cannot read"):
        load_object_set(tmp_path / "absent.npz")


@pytest.mark.slow
def test_paper_trends_on_the_synthetic_set():
    """Sect. 5.3's trends, mean of two trials on the 50-object set: with all words the online
    learner comes within 5 points of batch (the paper's was 8 under, Fig. 12), and words on all
    objects beat words on 5 for the online learners."""
    from graspling.evaluation.multimodal import accuracy_vs_words_trial

    data = make_multimodal_objects(50, seed=0)
    cfg = MLDAEvalConfig(word_counts=(5, 50), batch_iter=100, n_particles=10, transform_iter=20)
    trials = [accuracy_vs_words_trial(data, cfg, seed) for seed in (0, 1)]
    mean = {n: {m: np.mean([t[n][m]["accuracy"] for t in trials]) for m in trials[0][n]} for n in (5, 50)}
    majority = 5 / 50
    assert mean[50]["gibbs_batch"] >= majority + 0.6
    assert mean[50]["gibbs_online"] >= mean[50]["gibbs_batch"] - 0.05
    assert mean[50]["gibbs_online"] > mean[5]["gibbs_online"]
    assert mean[50]["pfomlda"] > mean[5]["pfomlda"]
