"""Online MLDA: the forgetting factor (Eq. 12), one-object updates and persistence."""

from __future__ import annotations

import numpy as np
import pytest

from graspling.concepts.clustering_metrics import categorization_accuracy
from graspling.concepts.online_mlda import OnlineMLDA
from graspling.errors import InvalidConfig
from tests.concepts.test_mlda import two_category_data


def _one(X, j):
    return [x[j:j + 1] for x in X]


def test_online_mlda_learns_objects_one_at_a_time():
    X, labels = two_category_data(n_per=10)
    order = np.random.default_rng(0).permutation(20)
    model = OnlineMLDA(n_components=2, forgetting_factor=0.1, random_state=0)
    for j in order:
        model.partial_fit(_one(X, j))
    assert model.n_objects_seen_ == 20
    assert model.theta_.shape == (20, 2)
    assert categorization_accuracy(labels, model.predict(X)) == 1.0


def test_forgetting_factor_scales_the_counts_eq_12():
    X, _ = two_category_data()
    model = OnlineMLDA(n_components=2, forgetting_factor=0.25, random_state=0).partial_fit(_one(X, 0))
    total_before = model.n_wk_.sum()
    per_modality_before = model.n_mk_.sum(axis=1)
    model.partial_fit(_one(X, 9))
    new_tokens = sum(x[9].sum() for x in X)
    assert model.n_wk_.sum() == pytest.approx(0.75 * total_before + new_tokens)
    new_per_modality = np.array([x[9].sum() for x in X])
    np.testing.assert_allclose(model.n_mk_.sum(axis=1), 0.75 * per_modality_before + new_per_modality)
    # N_mk stays the sum of N_mwk over the modality's features (Eq. 9)
    np.testing.assert_allclose(model.n_mk_[0], model.n_wk_[:4].sum(axis=0))


def test_forgetting_factor_one_keeps_only_the_last_object():
    X, _ = two_category_data()
    model = OnlineMLDA(n_components=2, forgetting_factor=1.0, random_state=0)
    for j in (0, 3, 12):
        model.partial_fit(_one(X, j))
    expected = np.concatenate([x[12] for x in X])
    np.testing.assert_allclose(model.n_wk_.sum(axis=1), expected)


def test_zero_forgetting_accumulates_everything():
    X, _ = two_category_data()
    model = OnlineMLDA(n_components=2, forgetting_factor=0.0, random_state=0).fit(X)
    np.testing.assert_allclose(model.n_wk_.sum(axis=1), np.concatenate([x.sum(axis=0) for x in X]))


def test_data_is_not_kept_after_the_update():
    X, _ = two_category_data()
    model = OnlineMLDA(n_components=2, random_state=0).fit(X)
    kept = [v for v in vars(model).values() if isinstance(v, np.ndarray)]
    assert all(v.size <= model.n_wk_.size or v is model.theta_ for v in kept)
    assert not hasattr(model, "z_")


def test_online_is_reproducible_from_the_seed():
    X, _ = two_category_data()
    a = OnlineMLDA(n_components=2, random_state=7).fit(X)
    b = OnlineMLDA(n_components=2, random_state=7).fit(X)
    np.testing.assert_array_equal(a.n_wk_, b.n_wk_)


def test_recall_words_after_online_learning():
    X, labels = two_category_data(n_per=10)
    model = OnlineMLDA(n_components=2, random_state=0).fit([x[np.random.default_rng(1).permutation(20)]
                                                            for x in X])
    p = model.recall([X[0], X[1], None], 2)
    assert np.array_equal(p.argmax(axis=1), labels)


@pytest.mark.parametrize("value", [-0.1, 1.5, True])
def test_forgetting_factor_out_of_range(value):
    X, _ = two_category_data()
    with pytest.raises(InvalidConfig, match="forgetting_factor"):
        OnlineMLDA(n_components=2, forgetting_factor=value).fit(X)


def test_state_round_trip_and_continue_learning():
    X, _ = two_category_data()
    model = OnlineMLDA(n_components=2, random_state=0).fit([x[:10] for x in X])
    restored = OnlineMLDA().set_state(model.get_state())
    assert restored.n_objects_seen_ == 10
    np.testing.assert_array_equal(restored.transform(X), model.transform(X))
    restored.partial_fit([x[10:] for x in X])
    assert restored.n_objects_seen_ == 16


def test_state_saved_in_the_perceptual_memory(tmp_path):
    memory = pytest.importorskip("memory")
    X, _ = two_category_data()
    model = OnlineMLDA(n_components=2, weights=(20, 20, 5), random_state=0,
                       modality_names=("visual", "audio", "words")).fit(X)
    with memory.MemoryStore(tmp_path / "mem") as store:
        store.perceptual.save_model("online_mlda", model.get_state())
    with memory.MemoryStore(tmp_path / "mem") as store:
        state = store.perceptual.load_model("online_mlda")
    restored = OnlineMLDA().set_state(state)
    assert restored.modality_names_ == ["visual", "audio", "words"]
    np.testing.assert_array_equal(restored.recall(X, "words"), model.recall(X, "words"))


def test_first_assignment_options_and_the_sequential_evidence():
    from graspling.concepts.mlda import check_multimodal, tokenize
    from graspling.concepts.online_mlda import object_log_likelihoods, online_update

    X, _ = two_category_data()
    model = OnlineMLDA(n_components=2, n_iter=20, random_state=0).fit([x[:6] for x in X])
    arrays, _ = check_multimodal([x[8:9] for x in X])
    tokens = tokenize(arrays, model._offsets, model._weights(3))
    alpha = model._alpha_vector()
    results = {}
    for init in ("mixture", "sequential", "object", "random"):
        n_wk, n_mk = model.n_wk_.copy(), model.n_mk_.copy()
        theta, evidence = online_update(tokens, n_wk, n_mk, alpha, model._pi, model._w_pi, 0.0, 0,
                                        np.random.default_rng(1), init=init)
        # every token of the object is added once, whatever the first assignment
        assert n_wk.sum() == pytest.approx(model.n_wk_.sum() + tokens.n_tokens)
        results[init] = (theta, evidence)
    # "object" puts all tokens in one category before any sweep
    assert np.sort(results["object"][0])[-2] == pytest.approx(alpha[0] / (tokens.n_tokens + alpha.sum()))
    # its evidence is the one-category mixture's: log mean_k exp(ll_k)
    ll = object_log_likelihoods(tokens, model.n_wk_, model.n_mk_, model._pi, model._w_pi)
    assert results["object"][1] == pytest.approx(np.logaddexp.reduce(ll) - np.log(2))
    assert results["mixture"][1] == pytest.approx(results["object"][1])
    assert np.isfinite(results["sequential"][1]) and results["sequential"][1] < 0
    assert np.isnan(results["random"][1])
    with pytest.raises(InvalidConfig, match="init"):
        OnlineMLDA(n_components=2, init="greedy").fit(X)


def test_log_evidence_accumulates_over_learned_objects():
    X, _ = two_category_data()
    model = OnlineMLDA(n_components=2, n_iter=5, random_state=0)
    model.partial_fit([x[:1] for x in X])
    first = model.log_evidence_
    model.partial_fit([x[1:2] for x in X])
    assert model.log_evidence_ < first < 0


def _update_inputs(model, X, j):
    from graspling.concepts.mlda import check_multimodal, tokenize

    arrays, _ = check_multimodal([x[j:j + 1] for x in X])
    return tokenize(arrays, model._offsets, model._weights(len(X))), model._alpha_vector()


def test_mixture_update_shares_an_object_the_model_cannot_place():
    from graspling.concepts.online_mlda import online_update

    X, _ = two_category_data()
    model = OnlineMLDA(n_components=2, n_iter=20, random_state=0).fit([x[:12] for x in X])
    home = int(model.predict([x[2:3] for x in X])[0])
    other = 1 - home
    tokens, alpha = _update_inputs(model, X, 2)
    alpha = np.full(3, alpha[0])
    # three categories: the other one, and the object's own split into two identical halves,
    # between which the object's posterior cannot choose
    n_wk = np.stack([model.n_wk_[:, other], model.n_wk_[:, home] / 2, model.n_wk_[:, home] / 2], axis=1)
    n_mk = np.stack([model.n_mk_[:, other], model.n_mk_[:, home] / 2, model.n_mk_[:, home] / 2], axis=1)
    before_wk, before_mk = n_wk.copy(), n_mk.copy()
    theta, _ = online_update(tokens, n_wk, n_mk, alpha, model._pi, model._w_pi, 0.0, 20,
                             np.random.default_rng(3), init="mixture")
    added = n_wk - before_wk
    assert added.sum() == pytest.approx(tokens.n_tokens)
    # shared between the two look-alikes, not committed to one of them by chance
    share = added.sum(axis=0) / tokens.n_tokens
    assert share[1] + share[2] > 0.85
    assert min(share[1], share[2]) > 0.25
    np.testing.assert_allclose(theta, (added.sum(axis=0) + alpha) / (tokens.n_tokens + alpha.sum()))
    # N_mk stays the sum of N_mwk over each modality's features (Eq. 9)
    for m in range(3):
        np.testing.assert_allclose((n_mk - before_mk)[m],
                                   added[model._offsets[m]:model._offsets[m + 1]].sum(axis=0))
    # a single draw ("object") commits the whole object to one of the two
    n_wk, n_mk = before_wk.copy(), before_mk.copy()
    online_update(tokens, n_wk, n_mk, alpha, model._pi, model._w_pi, 0.0, 0, np.random.default_rng(3),
                  init="object")
    assert max((n_wk - before_wk).sum(axis=0)[1:]) == pytest.approx(tokens.n_tokens)


def test_mixture_update_commits_an_object_the_model_can_place():
    from graspling.concepts.online_mlda import online_update

    X, labels = two_category_data()
    model = OnlineMLDA(n_components=2, n_iter=20, random_state=0).fit([x[:12] for x in X])
    home = model.predict(X)[0]
    tokens, alpha = _update_inputs(model, X, 1)
    n_wk, n_mk = model.n_wk_.copy(), model.n_mk_.copy()
    online_update(tokens, n_wk, n_mk, alpha, model._pi, model._w_pi, 0.0, 20, np.random.default_rng(3))
    added = (n_wk - model.n_wk_).sum(axis=0)
    assert labels[1] == labels[0]
    assert added[home] / tokens.n_tokens > 0.8


def test_expected_counts_are_the_average_over_the_sweeps_after_burn_in():
    from graspling.concepts.online_mlda import _mean_occupancy, _place

    X, _ = two_category_data()
    model = OnlineMLDA(n_components=2, n_iter=10, random_state=0).fit([x[:6] for x in X])
    tokens, alpha = _update_inputs(model, X, 7)
    z = np.zeros(tokens.n_tokens, dtype=np.int64)
    n_dk, n_wk, n_mk = np.zeros((1, 2)), model.n_wk_.copy(), model.n_mk_.copy()
    _place(tokens, z, n_dk, n_wk, n_mk)
    occupancy = _mean_occupancy(tokens, z, n_dk, n_wk, n_mk, alpha, model._pi, model._w_pi, 8,
                                np.random.default_rng(0))
    np.testing.assert_allclose(occupancy.sum(axis=1), 1.0)
    assert set(np.unique(occupancy * 4)) <= set(range(5))   # 4 kept sweeps of 8: quarters
    # replaying the same draws sweep by sweep gives the same average
    from graspling.concepts import _kernels

    rng = np.random.default_rng(0)
    z2 = np.zeros(tokens.n_tokens, dtype=np.int64)
    n_dk2, n_wk2, n_mk2 = np.zeros((1, 2)), model.n_wk_.copy(), model.n_mk_.copy()
    _place(tokens, z2, n_dk2, n_wk2, n_mk2)
    expected = np.zeros_like(occupancy)
    for sweep in range(8):
        _kernels.gibbs_sweeps_reference(tokens.word, tokens.mod, np.zeros(tokens.n_tokens, dtype=np.int64), z2,
                                        rng.random((1, tokens.n_tokens)), n_dk2, n_wk2, n_mk2, alpha,
                                        model._pi, model._w_pi)
        if sweep >= 4:
            expected[np.arange(tokens.n_tokens), z2] += 0.25
    np.testing.assert_allclose(occupancy, expected)


def test_online_learner_is_close_to_batch_on_a_seeded_synthetic_set():
    """One pass, one object at a time, no histogram kept, against batch MLDA on all objects at
    once, six seeds (order and sampler): within 5 points on the 50-object set (seed 0), and far
    above a constant predictor (0.10). The update that kept a chain's last draw from the
    sequential first pass reached 0.77 here against batch's 0.90."""
    from graspling.concepts.mlda import MLDA
    from graspling.evaluation.multimodal import majority_share, make_multimodal_objects

    data = make_multimodal_objects(50, seed=0)
    X = data.as_list()
    common = dict(n_components=data.n_categories, alpha=1.0, pi=1.0, weights=(200, 200, 200, 50),
                  transform_iter=30)
    batch, online = [], []
    for seed in range(6):
        batch.append(categorization_accuracy(data.labels, MLDA(n_iter=200, random_state=seed, **common)
                                             .fit(X).labels_))
        model = OnlineMLDA(forgetting_factor=0.02, n_iter=50, random_state=seed, **common)
        for j in np.random.default_rng(seed).permutation(data.n_objects):
            model.partial_fit([x[j:j + 1] for x in X])
        online.append(categorization_accuracy(data.labels, model.predict(X)))
    assert np.mean(online) >= np.mean(batch) - 0.05
    assert np.mean(online) >= majority_share(data.labels) + 0.6
