"""Batch MLDA: learning, recognition of unseen objects, recall, persistence and bad input."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.base import clone

from graspling.concepts.clustering_metrics import categorization_accuracy
from graspling.concepts.mlda import MLDA, MissingModality, ModalityError, check_multimodal, tokenize
from graspling.errors import InvalidConfig, InvalidInput, NotFitted


def two_category_data(seed: int = 0, n_per: int = 8):
    """Two categories told apart by 'visual' bins 0-1 vs 2-3 and by the words 0 vs 1."""
    rng = np.random.default_rng(seed)
    visual = np.vstack([rng.multinomial(40, [.45, .45, .05, .05], n_per),
                        rng.multinomial(40, [.05, .05, .45, .45], n_per)]).astype(float)
    audio = np.vstack([rng.multinomial(30, [.8, .1, .1], n_per),
                       rng.multinomial(30, [.1, .1, .8], n_per)]).astype(float)
    words = np.vstack([np.tile([3, 0], (n_per, 1)), np.tile([0, 3], (n_per, 1))]).astype(float)
    labels = np.repeat([0, 1], n_per)
    return [visual, audio, words], labels


def test_batch_mlda_separates_two_categories():
    X, labels = two_category_data()
    model = MLDA(n_components=2, n_iter=60, random_state=0).fit(X)
    assert categorization_accuracy(labels, model.labels_) == 1.0
    np.testing.assert_allclose(model.theta_.sum(axis=1), 1.0)
    assert model.theta_.max(axis=1).min() > 0.8


def test_same_seed_gives_same_assignments_and_other_seed_differs():
    X, _ = two_category_data()
    a = MLDA(n_components=2, n_iter=10, random_state=3).fit(X)
    b = MLDA(n_components=2, n_iter=10, random_state=3).fit(X)
    c = MLDA(n_components=2, n_iter=10, random_state=4).fit(X)
    assert np.array_equal(a.z_, b.z_)
    assert not np.array_equal(a.z_, c.z_)


def test_beta_follows_eq_5_and_counts_match_tokens():
    X, _ = two_category_data()
    model = MLDA(n_components=2, n_iter=20, pi=0.5, random_state=0).fit(X)
    n_tokens = sum(x.sum() for x in X)
    assert model.n_wk_.sum() == n_tokens == model.n_mk_.sum()
    visual_counts = model.n_wk_[:4]
    expected = ((visual_counts + 0.5) / (model.n_mk_[0] + 4 * 0.5)).T
    np.testing.assert_allclose(model.beta_[0], expected)
    for beta in model.beta_:
        np.testing.assert_allclose(beta.sum(axis=1), 1.0)


def test_feature_counts_are_the_modalitys_block_of_the_counts():
    X, _ = two_category_data()
    model = MLDA(n_components=2, n_iter=20, pi=0.5, random_state=0).fit(X)
    np.testing.assert_array_equal(model.feature_counts(0), model.n_wk_[:4].T)
    np.testing.assert_array_equal(model.feature_counts(1), model.n_wk_[4:7].T)
    words = model.feature_counts(2)
    assert words.shape == (2, 2) and words.sum() == X[2].sum()
    # beta_ smooths exactly these counts (Eq. 5)
    np.testing.assert_allclose(model.beta_[2], (words + 0.5) / (words.sum(axis=1, keepdims=True) + 2 * 0.5))
    with pytest.raises(MissingModality):
        model.feature_counts("smell")
    with pytest.raises(NotFitted):
        MLDA(n_components=2).feature_counts(0)


def test_transform_recognises_unseen_objects_eq_13():
    X, labels = two_category_data(seed=0)
    model = MLDA(n_components=2, n_iter=60, random_state=0).fit(X)
    X_new, labels_new = two_category_data(seed=9, n_per=5)
    theta = model.transform(X_new)
    assert theta.shape == (10, 2)
    np.testing.assert_allclose(theta.sum(axis=1), 1.0)
    mapping = {model.labels_[np.flatnonzero(labels == c)[0]]: c for c in (0, 1)}
    predicted = np.array([mapping[k] for k in model.predict(X_new)])
    assert np.array_equal(predicted, labels_new)
    # the same call twice gives the same answer (seeded inference)
    np.testing.assert_array_equal(theta, model.transform(X_new))


def test_recognition_from_one_modality_only():
    X, labels = two_category_data()
    model = MLDA(n_components=2, n_iter=60, random_state=0).fit(X)
    X_new, labels_new = two_category_data(seed=11, n_per=4)
    only_visual = [X_new[0], None, None]
    assert categorization_accuracy(labels_new, model.predict(only_visual)) == 1.0


def test_recall_words_from_perception_eq_14():
    X, _ = two_category_data()
    model = MLDA(n_components=2, n_iter=60, random_state=0, modality_names=("visual", "audio", "words"))
    model.fit(X)
    X_new, labels_new = two_category_data(seed=5, n_per=3)
    p_words = model.recall([X_new[0], X_new[1], None], "words")
    assert p_words.shape == (6, 2)
    np.testing.assert_allclose(p_words.sum(axis=1), 1.0)
    assert np.array_equal(np.argmax(p_words, axis=1), labels_new)
    # the word histograms given for the target are ignored: same result with them
    np.testing.assert_allclose(model.recall(X_new, "words"), p_words)
    # recall of a perceptual modality from the words alone
    p_visual = model.recall([None, None, np.array([[4.0, 0.0]])], "visual")
    assert p_visual[0, :2].sum() > 0.7


def test_weights_set_tokens_per_object_and_modality():
    X, _ = two_category_data()
    model = MLDA(n_components=2, n_iter=5, weights=(10, 20, 50), random_state=0).fit(X)
    per_modality = model.n_mk_.sum(axis=1)
    np.testing.assert_array_equal(per_modality, [160, 320, 800])
    arrays, _ = check_multimodal([np.array([[1.0, 2.0, 0.0]])])
    tokens = tokenize(arrays, np.array([0, 3]), [7])
    assert tokens.n_tokens == 7
    assert np.bincount(tokens.word, minlength=3).tolist() == [2, 5, 0]


def test_partial_fit_adds_objects_warm_started():
    X, labels = two_category_data()
    first = [x[::2] for x in X]
    model = MLDA(n_components=2, n_iter=40, random_state=1).fit(first)
    model.partial_fit([x[1::2] for x in X])
    assert model.theta_.shape == (16, 2)
    order = np.r_[np.arange(0, 16, 2), np.arange(1, 16, 2)]
    assert categorization_accuracy(labels[order], model.labels_) == 1.0
    assert model.n_iter_ == 80


def test_get_state_set_state_round_trip():
    X, _ = two_category_data()
    model = MLDA(n_components=2, n_iter=30, weights=(20, 20, 10), random_state=2,
                 modality_names=("visual", "audio", "words")).fit(X)
    state = model.get_state()
    assert all(isinstance(v, np.ndarray) for v in state.values())
    restored = MLDA().set_state(state)
    assert restored.get_params() == model.get_params()
    np.testing.assert_array_equal(restored.transform(X), model.transform(X))
    np.testing.assert_array_equal(restored.recall(X, "words"), model.recall(X, "words"))
    restored.partial_fit([x[:2] for x in X])
    assert restored.theta_.shape == (18, 2)


def test_state_of_another_class_is_refused():
    from graspling.concepts.online_mlda import OnlineMLDA

    X, _ = two_category_data()
    state = MLDA(n_components=2, n_iter=5, random_state=0).fit(X).get_state()
    with pytest.raises(InvalidInput, match="MLDA"):
        OnlineMLDA().set_state(state)


def test_sklearn_conventions():
    model = MLDA(n_components=3, alpha=0.5, random_state=0)
    params = model.get_params()
    assert params["n_components"] == 3 and params["alpha"] == 0.5
    twin = clone(model)
    assert twin.get_params() == params and not hasattr(twin, "theta_")


def test_mapping_input_by_modality_name():
    X, labels = two_category_data()
    model = MLDA(n_components=2, n_iter=40, random_state=0).fit({"visual": X[0], "words": X[2]})
    assert model.modality_names_ == ["visual", "words"]
    assert categorization_accuracy(labels, model.predict({"visual": X[0]})) == 1.0


# -- bad input -----------------------------------------------------------------
def test_wrong_histogram_length_is_named():
    X, _ = two_category_data()
    model = MLDA(n_components=2, n_iter=5, random_state=0).fit(X)
    with pytest.raises(ModalityError, match="length 5"):
        model.transform([np.ones((1, 5)), X[1][:1], X[2][:1]])
    with pytest.raises(ModalityError, match="expected 3 modalities"):
        model.transform(X[:2])


@pytest.mark.parametrize("value", [np.nan, np.inf, -1.0])
def test_nan_and_negative_counts_are_refused(value):
    X, _ = two_category_data()
    X[0] = X[0].copy()
    X[0][2, 1] = value
    with pytest.raises(ModalityError, match="NaN|negative"):
        MLDA(n_components=2).fit(X)


def test_object_with_no_modality_is_refused():
    X, _ = two_category_data()
    for x in X:
        x[4] = 0.0
    with pytest.raises(MissingModality, match=r"object\(s\) \[4\]"):
        MLDA(n_components=2).fit(X)


@pytest.mark.parametrize("k", [0, -2, 1.5, True])
def test_bad_number_of_categories(k):
    X, _ = two_category_data()
    with pytest.raises(InvalidConfig, match="n_components"):
        MLDA(n_components=k).fit(X)


def test_other_bad_parameters():
    X, _ = two_category_data()
    with pytest.raises(InvalidConfig, match="alpha"):
        MLDA(n_components=2, alpha=0.0).fit(X)
    with pytest.raises(InvalidConfig, match="pi"):
        MLDA(n_components=2, pi=(1.0, -1.0, 1.0)).fit(X)
    with pytest.raises(InvalidConfig, match="weights"):
        MLDA(n_components=2, weights=(10, 10)).fit(X)


def test_modality_empty_for_every_object_is_refused_by_batch_fit():
    X, _ = two_category_data()
    X[1] = np.zeros_like(X[1])  # never shaken
    with pytest.raises(ModalityError, match=r"\['m1'\] has no count for any object"):
        MLDA(n_components=2, n_iter=5, random_state=0).fit(X)


def test_more_categories_than_objects_is_refused():
    X, _ = two_category_data()
    with pytest.raises(InvalidConfig, match="larger than the number of objects"):
        MLDA(n_components=X[0].shape[0] + 1, n_iter=5, random_state=0).fit(X)


def test_modality_missing_at_training_cannot_be_recalled():
    from graspling.concepts.online_mlda import OnlineMLDA

    X, _ = two_category_data()
    X[1] = np.zeros_like(X[1])  # never shaken: an online learner may still be asked
    model = OnlineMLDA(n_components=2, n_iter=5, random_state=0).fit(X)
    with pytest.raises(MissingModality, match="never observed"):
        model.recall([X[0], None, X[2]], 1)
    with pytest.raises(MissingModality, match="unknown modality"):
        model.recall(X, "smell")


def test_recall_needs_something_else_observed():
    X, _ = two_category_data()
    model = MLDA(n_components=2, n_iter=5, random_state=0).fit(X)
    with pytest.raises(MissingModality, match="nothing observed"):
        model.recall([None, None, X[2]], 2)


def test_not_fitted():
    X, _ = two_category_data()
    with pytest.raises(NotFitted):
        MLDA().transform(X)
    with pytest.raises(NotFitted):
        MLDA().get_state()


def test_none_modality_at_training_is_refused():
    X, _ = two_category_data()
    with pytest.raises(ModalityError, match="None"):
        MLDA(n_components=2).fit([X[0], None, X[2]])


def test_joint_log_likelihood_matches_a_direct_dirichlet_multinomial_sum():
    from scipy.special import gammaln

    from graspling.concepts.mlda import joint_log_likelihood

    rng = np.random.default_rng(3)
    n_dk = rng.integers(0, 5, (4, 3)).astype(float)
    n_wk = rng.integers(0, 4, (7, 3)).astype(float)   # modality 0: rows 0-4, modality 1: rows 5-6
    offsets = np.array([0, 5, 7])
    n_mk = np.vstack([n_wk[:5].sum(0), n_wk[5:].sum(0)])
    alpha, pi = np.array([0.5, 1.0, 2.0]), np.array([0.3, 1.5])

    def dirmult(counts, prior):  # log of the integral of Mult(counts | p) Dir(p | prior), no coefficient
        return gammaln(prior.sum()) - gammaln(counts.sum() + prior.sum()) + (gammaln(counts + prior) - gammaln(prior)).sum()

    expected = sum(dirmult(n_dk[j], alpha) for j in range(4))
    for m in range(2):
        block = n_wk[offsets[m]:offsets[m + 1]]
        expected += sum(dirmult(block[:, k], np.full(block.shape[0], pi[m])) for k in range(3))
    assert joint_log_likelihood(n_dk, n_wk, n_mk, alpha, pi, offsets) == pytest.approx(expected, rel=1e-12)


def test_restarts_keep_the_most_likely_and_report_every_sweep():
    X, labels = two_category_data()
    model = MLDA(n_components=2, n_iter=30, n_init=4, random_state=0).fit(X)
    assert model.log_likelihoods_.shape == (4, 30)
    finals = model.log_likelihoods_[:, -1]
    assert model.best_init_ == int(np.argmax(finals))
    assert model.log_likelihood_ == finals.max()
    # the kept counts are those of the best restart: recomputing the likelihood gives its value
    from graspling.concepts.mlda import joint_log_likelihood
    assert joint_log_likelihood(model._n_dk, model.n_wk_, model.n_mk_, model._alpha_vector(), model._pi,
                                model._offsets) == pytest.approx(finals.max())
    # sampling climbs from the random start: the last sweeps are far above the first
    assert np.all(model.log_likelihoods_[:, -5:].mean(axis=1) > model.log_likelihoods_[:, 0])
    one = MLDA(n_components=2, n_iter=30, n_init=1, random_state=0).fit(X)
    np.testing.assert_array_equal(one.log_likelihoods_[0], model.log_likelihoods_[0])
    with pytest.raises(InvalidConfig, match="n_init"):
        MLDA(n_components=2, n_init=0).fit(X)
