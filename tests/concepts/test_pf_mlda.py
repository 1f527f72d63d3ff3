"""PFoMLDA: particles over alpha and the forgetting factor, selected by word prediction."""

from __future__ import annotations

import numpy as np
import pytest

from graspling.concepts.clustering_metrics import categorization_accuracy
from graspling.concepts.mlda import tokenize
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


def test_pfomlda_learns_and_recalls_words():
    X, labels = two_category_data(n_per=10)
    order = np.random.default_rng(3).permutation(20)
    model = _learn(PFoMLDA(n_components=2, n_particles=10, random_state=0), X, order)
    assert model.n_objects_seen_ == 20 and model.n_selections_ == 19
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
                           replace_fraction=0.3, alpha_jitter=0.0, forgetting_jitter=0.0, random_state=2),
                   X, [0, 9, 1, 10])
    perceptual, words = _worded_step(model, X, 2)
    model._reweight(perceptual, words, model._rng)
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
    model = _learn(PFoMLDA(n_components=2, n_particles=8, ess_threshold=1e-9, random_state=3), X, [0, 9])
    before = model.log_weights_.copy()
    perceptual, words = _worded_step(model, X, 1)
    model._reweight(perceptual, words, model._rng)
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


def test_objects_without_words_do_not_select():
    X, _ = two_category_data()
    X[2] = np.zeros_like(X[2])
    X[2][0] = [3, 0]
    model = _learn(PFoMLDA(n_components=2, n_particles=6, random_state=0), X, range(16))
    assert model.n_selections_ == 0
    np.testing.assert_allclose(model.particle_weights_, 1 / 6)


def test_pfomlda_reproducible_and_state_round_trip():
    X, _ = two_category_data()
    a = _learn(PFoMLDA(n_components=2, n_particles=6, random_state=5), X, range(16))
    b = _learn(PFoMLDA(n_components=2, n_particles=6, random_state=5), X, range(16))
    np.testing.assert_array_equal(a.particle_n_wk_, b.particle_n_wk_)
    restored = PFoMLDA().set_state(a.get_state())
    assert restored.best_ == a.best_
    np.testing.assert_array_equal(restored.transform(X), a.transform(X))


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
    with pytest.raises(NotFitted):
        PFoMLDA().predict(X)
