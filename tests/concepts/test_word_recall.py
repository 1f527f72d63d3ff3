"""Word recall (Eq. 17-19), TF-IDF weighting (long-term paper Eq. 3-4) and categorisation accuracy."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from graspling.concepts.clustering_metrics import categorization_accuracy, concordance, match_categories
from graspling.concepts.word_recall import (recall_words, tfidf_weights, tfidf_word_probabilities,
                                  word_precision_recall)
from graspling.errors import InvalidInput


def test_threshold_is_a_share_of_the_largest_probability_eq_17():
    p = np.array([[0.4, 0.25, 0.19, 0.16], [0.1, 0.1, 0.7, 0.1]])
    assert recall_words(p, A=0.5).tolist() == [[True, True, False, False], [False, False, True, False]]
    assert recall_words(p, A=0.0).all()
    assert recall_words(p, A=1.0).sum() == 2


def test_precision_and_recall_count_over_all_objects_eq_18_19():
    estimated = np.array([[1, 1, 0, 0], [0, 0, 1, 1]], dtype=bool)
    grounded = np.array([[2, 0, 1, 0], [0, 0, 1, 0]])
    score = word_precision_recall(estimated, grounded)
    assert (score.n_correct, score.n_estimated, score.n_grounded) == (2, 4, 3)
    assert score.precision == 0.5
    assert score.recall == pytest.approx(2 / 3)


def test_tfidf_zeroes_words_present_in_every_category():
    counts = np.array([[5.0, 0.0, 5.0, 0.2], [0.0, 4.0, 4.0, 0.0]])
    w = tfidf_weights(counts)
    assert w[0, 2] == 0.0 and w[1, 2] == 0.0          # "this": in both categories
    assert w[0, 0] == pytest.approx(5 / 10.2 * np.log(2))
    assert w[0, 3] == pytest.approx(0.2 / 10.2 * np.log(2))  # below presence: counted absent
    assert w[1, 1] == pytest.approx(0.5 * np.log(2))


def test_tfidf_weighted_recall_prefers_category_words():
    beta = np.array([[0.5, 0.0, 0.5], [0.0, 0.5, 0.5]])
    counts = beta * 10
    theta = np.array([[0.9, 0.1]])
    plain = theta @ beta
    weighted = tfidf_word_probabilities(theta, beta, counts)
    assert plain.argmax() == 2          # the function word dominates the raw Eq. 14
    assert weighted[0, 2] == 0.0 and weighted[0, 0] == pytest.approx(0.9)
    np.testing.assert_allclose(weighted.sum(), 1.0)


def test_recall_bad_input():
    with pytest.raises(InvalidInput, match="A must lie"):
        recall_words([0.5, 0.5], A=1.5)
    with pytest.raises(InvalidInput, match="non-negative"):
        recall_words([0.5, np.nan])
    with pytest.raises(InvalidInput, match="differ in shape"):
        word_precision_recall([[True]], [[1, 0]])


def test_accuracy_uses_the_best_one_to_one_matching():
    truth = [0, 0, 0, 1, 1, 2, 2, 2]
    predicted = [7, 7, 3, 3, 3, 5, 5, 7]
    # best matching: 7->0, 3->1, 5->2 gives 2 + 2 + 2 = 6 of 8
    assert categorization_accuracy(truth, predicted) == 0.75
    assert match_categories(truth, predicted) == {7: 0, 3: 1, 5: 2}
    assert concordance(truth, predicted, permute=False) == 0.0


def test_more_predicted_categories_than_true_ones():
    assert categorization_accuracy([0, 0, 1, 1], [0, 1, 2, 3]) == 0.5


@settings(max_examples=40, deadline=None)
@given(st.lists(st.integers(0, 4), min_size=1, max_size=30), st.permutations(range(5)))
def test_accuracy_is_invariant_to_renaming_categories(labels, perm):
    labels = np.array(labels)
    renamed = np.array(perm)[labels]
    assert categorization_accuracy(labels, renamed) == 1.0


def test_metric_bad_input():
    with pytest.raises(InvalidInput, match="predictions"):
        categorization_accuracy([0, 1], [0])
    with pytest.raises(InvalidInput, match="empty"):
        categorization_accuracy([], [])
