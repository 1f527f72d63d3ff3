"""PFoMLDA: particles over alpha and the forgetting factor, selected by what they predict."""

from __future__ import annotations

import numpy as np
import pytest

from graspling.concepts.clustering_metrics import categorization_accuracy
from graspling.concepts.mlda import tokenize
from graspling.concepts.online_mlda import _one_category_posterior, object_log_likelihoods
from graspling.concepts.pf_mlda import PFoMLDA, systematic_resample
from graspling.errors import InvalidConfig, NotFitted
from tests.concepts.test_mlda import two_category_data


def _learn(model, X, order):
    for j in order:
        model.partial_fit([x[j:j + 1] for x in X])
    return model


def test_systematic_resampling_follows_the_weights():
    rng = np.random.default_rng(0)
    idx = systematic_resample(np.array([0.5, 0.25, 0.25, 0.0]), rng)
    assert sorted(idx.tolist()) == [0, 0, 1, 2]
    counts = np.zeros(5)
    for _ in range(200):
        counts += np.bincount(systematic_resample(np.array([.1, .2, .3, .4, 0.]), rng), minlength=5)
    np.testing.assert_allclose(counts / counts.sum(), [.1, .2, .3, .4, 0.], atol=0.02)


@pytest.mark.parametrize("evidence, init, n_scored", [("all", "mixture", 20), ("words", "sequential", 19)])
def test_pfomlda_learns_and_recalls_words(evidence, init, n_scored):
    X, labels = two_category_data(n_per=10)
    order = np.random.default_rng(3).permutation(20)
    model = _learn(PFoMLDA(n_components=2, n_particles=10, evidence=evidence, init=init, random_state=0), X, order)
    # every object scores under "all"; under "words" every worded one after the first
    assert model.n_objects_seen_ == 20 and model.n_selections_ == n_scored
    assert categorization_accuracy(labels, model.predict([X[0], X[1], None])) == 1.0
    np.testing.assert_allclose(model.particle_weights_.sum(), 1.0)
    p_words = model.recall_words([X[0], X[1], None])
    assert np.array_equal(p_words.argmax(axis=1), labels)


def test_hyperparameters_stay_in_their_ranges_and_diversify():
    X, _ = two_category_data()
    model = _learn(PFoMLDA(n_components=2, n_particles=12, alpha_range=(0.5, 2.0),
                           forgetting_range=(0.0, 0.3), random_state=1), X, range(16))
    assert np.all((model.alphas_ >= 0.5) & (model.alphas_ <= 2.0))
    assert np.all((model.forgetting_factors_ >= 0.0) & (model.forgetting_factors_ <= 0.3))
    assert np.unique(model.alphas_).size > 1


def _worded_step(model, X, j):
    arrays, _ = model._check_X([x[j:j + 1] for x in X])
    perceptual = tokenize(arrays, model._offsets, model._weights(3), skip=[2])
    return perceptual, arrays[2][0]


def test_best_replaces_worst_option_copies_whole_best_particle():
    X, _ = two_category_data()
    model = _learn(PFoMLDA(n_components=2, n_particles=10, selection="best_replaces_worst",
                           replace_fraction=0.3, alpha_jitter=0.0, forgetting_jitter=0.0, evidence="words",
                           random_state=2),
                   X, [0, 9, 1, 10])
    perceptual, words = _worded_step(model, X, 2)
    model._reweight(model._word_log_likelihoods(perceptual, words, model._rng))
    order = np.argsort(-model.log_weights_, kind="stable")
    best, worst = order[0], order[-3:]
    model._select(model._rng)
    for i in worst:
        np.testing.assert_array_equal(model.particle_n_wk_[i], model.particle_n_wk_[best])
        assert model.alphas_[i] == model.alphas_[best]
        assert model.forgetting_factors_[i] == model.forgetting_factors_[best]
    assert not np.array_equal(model.particle_n_wk_[order[1]], model.particle_n_wk_[best])
    np.testing.assert_allclose(model.particle_weights_.sum(), 1.0)


def test_weights_accumulate_over_worded_objects_until_resampling():
    X, _ = two_category_data()
    model = _learn(PFoMLDA(n_components=2, n_particles=8, ess_threshold=1e-9, evidence="words",
                           random_state=3), X, [0, 9])
    before = model.log_weights_.copy()
    perceptual, words = _worded_step(model, X, 1)
    model._reweight(model._word_log_likelihoods(perceptual, words, model._rng))
    # log w_t = log w_{t-1} + log P(words | perception), normalised
    expected = before + model.log_scores_
    expected -= np.logaddexp.reduce(expected)
    np.testing.assert_allclose(model.log_weights_, expected)
    assert model.n_resamples_ == 0


def test_low_effective_sample_size_resamples_whole_particles():
    X, _ = two_category_data()
    model = _learn(PFoMLDA(n_components=2, n_particles=8, alpha_jitter=0.0, forgetting_jitter=0.0,
                           random_state=4), X, [0, 9, 1])
    # make particle 5 dominate: ESS ~ 1 < 0.5 x 8
    model.log_weights_ = np.log(np.r_[np.full(5, 1e-6), 1.0, np.full(2, 1e-6)])
    model.log_weights_ -= np.logaddexp.reduce(model.log_weights_)
    counts, alpha, lam = model.particle_n_wk_[5].copy(), model.alphas_[5], model.forgetting_factors_[5]
    resamples_before = model.n_resamples_
    model._select(model._rng)
    assert model.n_resamples_ == resamples_before + 1
    for i in range(8):  # the counts travel with their own hyperparameters
        np.testing.assert_array_equal(model.particle_n_wk_[i], counts)
        assert model.alphas_[i] == alpha and model.forgetting_factors_[i] == lam
    np.testing.assert_allclose(model.particle_weights_, 1 / 8)
    assert model.effective_sample_size_ == pytest.approx(8.0)


def test_resampled_copies_try_nearby_hyperparameters():
    X, _ = two_category_data()
    model = _learn(PFoMLDA(n_components=2, n_particles=8, random_state=4), X, [0, 9, 1])
    model.log_weights_ = np.log(np.r_[np.full(5, 1e-6), 1.0, np.full(2, 1e-6)])
    model.log_weights_ -= np.logaddexp.reduce(model.log_weights_)
    alpha = model.alphas_[5]
    model._select(model._rng)
    assert np.sum(model.alphas_ == alpha) == 1          # one copy keeps the parent's value
    assert np.all(np.abs(np.log(model.alphas_ / alpha)) < 1.5)


def test_objects_without_words_do_not_select_under_word_evidence():
    X, _ = two_category_data()
    X[2] = np.zeros_like(X[2])
    X[2][0] = [3, 0]
    model = _learn(PFoMLDA(n_components=2, n_particles=6, evidence="words", random_state=0), X, range(16))
    assert model.n_selections_ == 0
    np.testing.assert_allclose(model.particle_weights_, 1 / 6)


def test_all_evidence_scores_every_object_worded_or_not():
    X, _ = two_category_data()
    X[2] = np.zeros_like(X[2])              # no words for any object
    model = _learn(PFoMLDA(n_components=2, n_particles=6, evidence="all", init="mixture", random_state=0),
                   X, range(16))
    assert model.n_selections_ == 16
    assert np.ptp(model.lineage_scores_) > 0


def test_all_evidence_is_the_predictive_likelihood_before_learning_and_accumulates():
    X, _ = two_category_data()
    model = _learn(PFoMLDA(n_components=2, n_particles=8, ess_threshold=1e-9, evidence="all", init="mixture",
                           random_state=3), X, [0, 9, 1])
    before = model.log_weights_.copy()
    n_wk, n_mk, lam = model.particle_n_wk_.copy(), model.particle_n_mk_.copy(), model.forgetting_factors_.copy()
    j = 10
    arrays, _ = model._check_X([x[j:j + 1] for x in X])
    tokens = tokenize(arrays, model._offsets, model._weights(3)).document(0)
    # the one-category mixture's log P(object) on each particle's forgotten counts (Eq. 12)
    expected_scores = [_one_category_posterior(object_log_likelihoods(
        tokens, n_wk[i] * (1 - lam[i]), n_mk[i] * (1 - lam[i]), model._pi, model._w_pi))[1] for i in range(8)]
    model.partial_fit([x[j:j + 1] for x in X])
    np.testing.assert_allclose(model.log_scores_, expected_scores, rtol=1e-12)
    expected = before + model.log_scores_
    expected -= np.logaddexp.reduce(expected)
    np.testing.assert_allclose(model.log_weights_, expected)
    assert model.n_resamples_ == 0 and model.n_selections_ == 4


def _stationary_data(seed: int = 0, n_per: int = 12):
    """Three categories of fixed feature distributions in two perceptual modalities, shuffled, and
    no words: nothing changes over time, so forgetting only throws counts away."""
    rng = np.random.default_rng(seed)
    visual_p = rng.dirichlet(np.full(20, 0.3), 3)
    audio_p = rng.dirichlet(np.full(8, 0.3), 3)
    labels = np.repeat(np.arange(3), n_per)
    visual = np.vstack([rng.multinomial(60, visual_p[c]) for c in labels]).astype(float)
    audio = np.vstack([rng.multinomial(30, audio_p[c]) for c in labels]).astype(float)
    order = rng.permutation(labels.size)
    return [visual, audio, np.zeros((labels.size, 3))], labels, order


@pytest.mark.parametrize("seed", [0, 1])
def test_on_a_stationary_set_all_evidence_keeps_the_particles_that_forget_little(seed):
    X, _, order = _stationary_data(seed)
    prior_mean = 0.5                        # forgetting_range (0, 1), uniform
    model = _learn(PFoMLDA(n_components=3, n_particles=20, n_iter=20, evidence="all", init="mixture",
                           random_state=seed), X, order)
    weighted_mean = float(model.particle_weights_ @ model.forgetting_factors_)
    assert model.forgetting_factors_[model.best_] < 0.2
    assert weighted_mean < prior_mean - 0.25
    # with no words, the paper's word evidence has nothing to tell the particles apart by
    words_only = _learn(PFoMLDA(n_components=3, n_particles=20, n_iter=20, random_state=seed), X, order)
    assert (words_only.evidence, words_only.init) == ("words", "sequential")      # the defaults
    assert words_only.n_selections_ == 0
    assert abs(float(words_only.particle_weights_ @ words_only.forgetting_factors_) - prior_mean) < 0.2


def test_pfomlda_reproducible_and_state_round_trip():
    X, _ = two_category_data()
    a = _learn(PFoMLDA(n_components=2, n_particles=6, random_state=5), X, range(16))
    b = _learn(PFoMLDA(n_components=2, n_particles=6, random_state=5), X, range(16))
    np.testing.assert_array_equal(a.particle_n_wk_, b.particle_n_wk_)
    restored = PFoMLDA().set_state(a.get_state())
    assert restored.best_ == a.best_
    np.testing.assert_array_equal(restored.transform(X), a.transform(X))


@pytest.mark.parametrize("evidence, init", [("words", "sequential"), ("all", "sequential"), ("all", "object")])
def test_state_round_trip_keeps_the_evidence_setting_and_continues_alike(evidence, init):
    X, _ = two_category_data()
    a = _learn(PFoMLDA(n_components=2, n_particles=5, evidence=evidence, init=init, random_state=6), X, range(8))
    restored = PFoMLDA().set_state(a.get_state())
    assert restored.evidence == evidence and restored.init == init
    # both go on from the same state with generators seeded alike: the same weights after
    restored._rng = np.random.default_rng(9)
    a._rng = np.random.default_rng(9)
    _learn(a, X, range(8, 16))
    _learn(restored, X, range(8, 16))
    np.testing.assert_array_equal(restored.log_weights_, a.log_weights_)
    assert restored.n_selections_ == a.n_selections_


def test_bad_pf_parameters():
    X, _ = two_category_data()
    with pytest.raises(InvalidConfig, match="n_particles"):
        PFoMLDA(n_components=2, n_particles=0).fit(X)
    with pytest.raises(InvalidConfig, match="n_particles"):
        PFoMLDA(n_components=2, n_particles=True).fit(X)
    with pytest.raises(InvalidConfig, match="forgetting_range"):
        PFoMLDA(n_components=2, forgetting_range=(0.2, 1.5)).fit(X)
    with pytest.raises(InvalidConfig, match="alpha_range"):
        PFoMLDA(n_components=2, alpha_range=(0.0, 1.0)).fit(X)
    with pytest.raises(InvalidConfig, match="selection"):
        PFoMLDA(n_components=2, selection="best").fit(X)
    with pytest.raises(InvalidConfig, match="ess_threshold"):
        PFoMLDA(n_components=2, ess_threshold=0.0).fit(X)
    with pytest.raises(InvalidConfig, match="evidence"):
        PFoMLDA(n_components=2, evidence="perception").fit(X)
    with pytest.raises(InvalidConfig, match="init=\"random\""):
        PFoMLDA(n_components=2, evidence="all", init="random").fit(X)
    PFoMLDA(n_components=2, n_particles=2, n_iter=2, evidence="words", init="random").fit(X)
    with pytest.raises(NotFitted):
        PFoMLDA().predict(X)
