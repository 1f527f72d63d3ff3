"""IncrementalNaiveBayes: Eq. 3-6 of the Naive Bayes paper, open-ended, scikit-learn shaped."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from sklearn.naive_bayes import MultinomialNB
from sklearn.utils.estimator_checks import check_estimator

from graspling.concepts import HistogramError, IncrementalNaiveBayes, LabelError
from graspling.errors import InvalidConfig, NotFitted


def prototype_views(n_categories=6, views=20, n_words=30, keypoints=60, seed=0):
    """Views drawn from one multinomial word distribution per category (a seeded prototype)."""
    rng = np.random.default_rng(seed)
    prototypes = rng.dirichlet(np.full(n_words, 0.3), size=n_categories)
    X = np.vstack([rng.multinomial(keypoints, p, size=views) for p in prototypes]).astype(float)
    y = np.repeat([f"cat{k:02d}" for k in range(n_categories)], views)
    order = rng.permutation(len(y))
    return X[order], y[order]


def test_equals_sklearn_multinomial_nb_on_a_closed_set():
    X, y = prototype_views(seed=1)
    ours = IncrementalNaiveBayes(unknown_threshold=0.0).fit(X[:80], y[:80])
    ref = MultinomialNB(alpha=1.0).fit(X[:80], y[:80])
    np.testing.assert_array_equal(ours.classes_, ref.classes_)
    np.testing.assert_allclose(ours.feature_log_prob_, ref.feature_log_prob_, rtol=1e-12)
    np.testing.assert_allclose(ours.class_log_prior_, ref.class_log_prior_, rtol=1e-12)
    np.testing.assert_allclose(ours.predict_proba(X[80:]), ref.predict_proba(X[80:]), atol=1e-12)
    np.testing.assert_allclose(ours.predict_joint_log_proba(X[80:]),
                               ref.predict_joint_log_proba(X[80:]), rtol=1e-12)
    np.testing.assert_array_equal(ours.predict(X[80:]), ref.predict(X[80:]))


def test_view_by_view_teaching_with_new_categories_equals_batch_fit():
    X, y = prototype_views(seed=2)
    incremental = IncrementalNaiveBayes(unknown_threshold=0.0)
    for row, label in zip(X, y):  # categories appear one by one, in arrival order
        incremental.partial_fit(row[None], [label])
    batch = MultinomialNB(alpha=1.0).fit(X, y)
    np.testing.assert_array_equal(incremental.classes_, batch.classes_)
    np.testing.assert_array_equal(incremental.word_counts_, batch.feature_count_)
    np.testing.assert_array_equal(incremental.class_count_, batch.class_count_)
    np.testing.assert_allclose(incremental.predict_proba(X), batch.predict_proba(X), atol=1e-12)
    assert incremental.n_views_seen_ == len(y)


def test_eq4_and_eq6_by_hand():
    nb = IncrementalNaiveBayes(unknown_threshold=0.0)
    nb.partial_fit([[2, 0, 1]], ["mug"]).partial_fit([[0, 3, 0], [1, 1, 0]], ["plate", "plate"])
    # Eq. 4: (s_ik + 1) / sum_j (s_jk + 1); mug counts (2, 0, 1) -> (3, 1, 2) / 6
    np.testing.assert_allclose(np.exp(nb.feature_log_prob_[0]), [3 / 6, 1 / 6, 2 / 6])
    np.testing.assert_allclose(np.exp(nb.feature_log_prob_[1]), [2 / 8, 5 / 8, 1 / 8])
    np.testing.assert_allclose(np.exp(nb.class_log_prior_), [1 / 3, 2 / 3])
    h = np.array([[1.0, 2.0, 0.0]])
    # Eq. 6: log p(C_k) + sum_i h_i log p(w_i|C_k)
    expected = [np.log(1 / 3) + np.log(3 / 6) + 2 * np.log(1 / 6),
                np.log(2 / 3) + np.log(2 / 8) + 2 * np.log(5 / 8)]
    np.testing.assert_allclose(nb.object_category_similarity(h)[0], expected)
    assert nb.predict(h).tolist() == ["plate"]


def test_unknown_below_the_normalised_posterior_threshold():
    nb = IncrementalNaiveBayes(unknown_threshold=0.75)
    nb.partial_fit([[3, 3], [3, 3]], ["a", "b"])  # two identical categories: posterior 0.5 each
    np.testing.assert_allclose(nb.predict_proba([[1, 1]]), [[0.5, 0.5]])
    assert nb.predict([[1, 1]]).tolist() == ["Unknown"]
    nb.set_params(unknown_threshold=0.4)
    assert nb.predict([[1, 1]]).tolist() == ["a"]
    nb.partial_fit([[9, 0]], ["a"])
    nb.set_params(unknown_threshold=0.75)
    assert nb.predict([[5, 0]]).tolist() == ["a"]  # now clearly a: posterior > 0.75
    assert nb.predict_proba([[5, 0]])[0, 0] > 0.75


def test_integer_labels_and_declared_classes():
    X, y = prototype_views(n_categories=3, seed=3)
    codes = np.searchsorted(np.unique(y), y)
    nb = IncrementalNaiveBayes(unknown_threshold=0.0).partial_fit(X[:5], codes[:5], classes=[0, 1, 2, 7])
    assert nb.classes_.tolist() == [0, 1, 2, 7]
    assert nb.predict_proba(X[:3])[:, 3].max() == 0.0  # declared, never taught: zero prior
    with pytest.raises(LabelError, match="integer"):
        nb.partial_fit(X[:1], ["mug"])


@pytest.mark.filterwarnings("ignore::sklearn.exceptions.SkipTestWarning")
def test_scikit_learn_estimator_checks():
    # Closed-set instance (Unknown off): Unknown answers are not among classes_, which
    # the generic checks require of predict. Two checks skip themselves here because
    # their optional dependencies are absent (pandas; the array-API environment variable).
    results = check_estimator(IncrementalNaiveBayes(unknown_threshold=0.0), on_fail=None)
    failed = [r["check_name"] for r in results if r["status"] == "failed"]
    skipped = {r["check_name"] for r in results if r["status"] == "skipped"}
    assert failed == []
    assert skipped <= {"check_array_api_input", "check_classifier_data_not_an_array"}
    assert len(results) > 40


def test_get_params_set_params_and_clone():
    from sklearn.base import clone

    nb = IncrementalNaiveBayes(alpha=0.5, unknown_threshold=0.6)
    assert nb.get_params() == {"alpha": 0.5, "unknown_threshold": 0.6, "fit_prior": True,
                               "unknown_label": "Unknown"}
    assert clone(nb).set_params(alpha=2.0).alpha == 2.0


@pytest.mark.parametrize("X, y, error, match", [
    ([[1.0, np.nan, 2.0]], ["mug"], HistogramError, "NaN"),
    ([[1.0, -1.0, 2.0]], ["mug"], HistogramError, "Negative"),
    ([1.0, 2.0, 3.0], ["mug"], HistogramError, "Reshape"),
    ([[1.0, 2.0, 3.0]], [None], LabelError, "label"),
    ([[1.0, 2.0, 3.0]], [0.5], LabelError, "label"),
    ([[1.0, 2.0, 3.0]], [""], LabelError, "empty"),
    ([[1.0, 2.0, 3.0]], ["Unknown"], LabelError, "reserved"),
    ([[1.0, 2.0, 3.0]], "mug", LabelError, "single string"),
    ([[1.0, 2.0, 3.0]], ["mug", "cup"], LabelError, "inconsistent"),
])
def test_bad_input_is_named(X, y, error, match):
    with pytest.raises(error, match=match):
        IncrementalNaiveBayes().partial_fit(X, y)


def test_wrong_histogram_length_after_learning():
    nb = IncrementalNaiveBayes().partial_fit([[1, 2, 3]], ["mug"])
    with pytest.raises(HistogramError, match="expecting 3 features"):
        nb.partial_fit([[1, 2]], ["mug"])
    with pytest.raises(HistogramError, match="expecting 3 features"):
        nb.predict([[1, 2, 3, 4]])


def test_bad_parameters_and_unfitted():
    with pytest.raises(InvalidConfig, match="alpha"):
        IncrementalNaiveBayes(alpha=0).partial_fit([[1, 2]], ["a"])
    with pytest.raises(InvalidConfig, match="unknown_threshold"):
        IncrementalNaiveBayes(unknown_threshold=1.5).partial_fit([[1, 2]], ["a"])
    with pytest.raises(NotFitted, match="not fitted"):
        IncrementalNaiveBayes().predict([[1, 2]])


def test_state_round_trip_gives_identical_predictions():
    X, y = prototype_views(seed=4)
    nb = IncrementalNaiveBayes(unknown_threshold=0.9).fit(X[:90], y[:90])
    state = nb.get_state()
    assert set(state) >= {"classes", "word_counts", "class_count", "alpha"}
    again = IncrementalNaiveBayes.from_state(state)
    np.testing.assert_array_equal(again.predict(X[90:]), nb.predict(X[90:]))
    np.testing.assert_array_equal(again.predict_log_proba(X[90:]), nb.predict_log_proba(X[90:]))
    # a restored learner keeps learning exactly like the original
    again.partial_fit(X[90:100], y[90:100])
    nb.partial_fit(X[90:100], y[90:100])
    np.testing.assert_array_equal(again.predict_proba(X[100:]), nb.predict_proba(X[100:]))


@settings(max_examples=25, deadline=None)
@given(st.lists(st.integers(1, 7), min_size=1, max_size=8), st.integers(0, 10_000))
def test_any_chunking_of_partial_fit_equals_one_fit(chunks, seed):
    X, y = prototype_views(n_categories=4, views=8, n_words=10, seed=seed)
    nb = IncrementalNaiveBayes(unknown_threshold=0.0)
    start = 0
    for size in chunks * 10:
        if start >= len(y):
            break
        nb.partial_fit(X[start:start + size], y[start:start + size])
        start += size
    if start < len(y):
        nb.partial_fit(X[start:], y[start:])
    ref = IncrementalNaiveBayes(unknown_threshold=0.0).fit(X, y)
    np.testing.assert_array_equal(nb.classes_, ref.classes_)
    np.testing.assert_allclose(nb.word_counts_, ref.word_counts_)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        np.testing.assert_allclose(nb.predict_proba(X), ref.predict_proba(X), atol=1e-12)


def test_save_and_load_through_the_perceptual_memory_predicts_identically(tmp_path):
    from graspling.memory import MemoryStore

    X, y = prototype_views(seed=7)
    nb = IncrementalNaiveBayes(unknown_threshold=0.8).fit(X[:90], y[:90])
    with MemoryStore(tmp_path / "store") as store:
        nb.save(store.perceptual, "naive_bayes")
    # a new store handle stands for a restarted process
    with MemoryStore(tmp_path / "store") as store:
        restored = IncrementalNaiveBayes.load(store.perceptual, "naive_bayes")
    assert restored.get_params() == nb.get_params()
    np.testing.assert_array_equal(restored.word_counts_, nb.word_counts_)
    np.testing.assert_array_equal(restored.predict(X[90:]), nb.predict(X[90:]))
    np.testing.assert_array_equal(restored.predict_proba(X[90:]), nb.predict_proba(X[90:]))
    assert (restored.predict(X[90:]) == "Unknown").sum() == (nb.predict(X[90:]) == "Unknown").sum()


def test_loading_a_learner_never_saved_is_a_named_error(tmp_path):
    from graspling.memory import MemoryStore
    from graspling.errors import MissingRecord

    with MemoryStore(tmp_path / "store") as store, pytest.raises(MissingRecord):
        IncrementalNaiveBayes.load(store.perceptual, "nothing_here")
