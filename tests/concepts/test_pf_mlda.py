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


def test_best_model_counts_are_copied_over_the_worst():
    X, _ = two_category_data()
    model = _learn(PFoMLDA(n_components=2, n_particles=10, replace_fraction=0.3, random_state=2),
                   X, [0, 9, 1, 10])
    arrays, _ = model._check_X([x[2:3] for x in X])
    perceptual = tokenize(arrays, model._offsets, model._weights(3), skip=[2])
    model._select(perceptual, arrays[2][0], model._rng)
    order = np.argsort(-model.particle_weights_, kind="stable")
    best = order[0]
    for worst in order[-3:]:
        np.testing.assert_array_equal(model.particle_n_wk_[worst], model.particle_n_wk_[best])
    assert not np.array_equal(model.particle_n_wk_[order[1]], model.particle_n_wk_[best])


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
    with pytest.raises(NotFitted):
        PFoMLDA().predict(X)
