"""InstanceBasedLearner: the k-nearest-stored-views baseline with RACE's distances."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.neighbors import KNeighborsClassifier
from sklearn.utils.estimator_checks import check_estimator

from graspling.concepts import DISTANCES, HistogramError, InstanceBasedLearner, LabelError, histogram_distances
from graspling.errors import InvalidConfig, NotFitted
from tests.concepts.test_naive_bayes import prototype_views


def naive_distance(p, q, metric, eps=1e-6):
    """One pair at a time, straight from the definitions in the module docstring."""
    if metric == "euclidean":
        return np.sqrt(((p - q) ** 2).sum())
    if metric == "manhattan":
        return np.abs(p - q).sum()
    if metric == "chi2":
        return 0.5 * sum((a - b) ** 2 / (a + b) for a, b in zip(p, q) if a + b > 0)
    p = (p + eps) / (p + eps).sum()
    q = (q + eps) / (q + eps).sum()
    return float((p * np.log(p / q)).sum())


@pytest.mark.parametrize("metric", DISTANCES)
def test_distances_match_their_definitions(metric, rng):
    A = rng.dirichlet(np.ones(12), size=5)
    A[0, :4] = 0.0  # empty bins must not give NaN
    B = rng.dirichlet(np.ones(12), size=7)
    D = histogram_distances(A, B, metric)
    expected = np.array([[naive_distance(a, b, metric) for b in B] for a in A])
    np.testing.assert_allclose(D, expected, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(np.diag(histogram_distances(B, B, metric)), 0.0, atol=1e-9)


@pytest.mark.parametrize("metric, sk_metric", [("euclidean", "euclidean"), ("manhattan", "manhattan")])
def test_equals_sklearn_knn_on_normalised_histograms(metric, sk_metric):
    X, y = prototype_views(seed=5)
    Xn = X / X.sum(axis=1, keepdims=True)
    ours = InstanceBasedLearner(n_neighbors=1, distance=metric).fit(X[:80], y[:80])
    ref = KNeighborsClassifier(n_neighbors=1, metric=sk_metric).fit(Xn[:80], y[:80])
    np.testing.assert_array_equal(ours.predict(X[80:]), ref.predict(Xn[80:]))
    dist, idx = ours.kneighbors(X[80:])
    ref_dist, ref_idx = ref.kneighbors(Xn[80:])
    np.testing.assert_allclose(dist, ref_dist, atol=1e-12)


@pytest.mark.parametrize("metric", DISTANCES)
def test_open_ended_teaching_recognises_prototypes(metric):
    X, y = prototype_views(n_categories=5, views=30, n_words=40, keypoints=120, seed=6)
    knn = InstanceBasedLearner(n_neighbors=3, distance=metric)
    for start in range(0, 100, 10):  # categories arrive as they come
        knn.partial_fit(X[start:start + 10], y[start:start + 10])
    assert knn.n_views_seen_ == 100 and knn.views_.shape == (100, 40)
    np.testing.assert_array_equal(knn.classes_, np.unique(y[:100]))
    # stored labels still point at the right categories after new ones were inserted
    np.testing.assert_array_equal(knn.classes_[knn.view_classes_], y[:100])
    accuracy = (knn.predict(X[100:]) == y[100:]).mean()
    assert accuracy > 0.9


def test_votes_tie_break_and_unknown_distance():
    knn = InstanceBasedLearner(n_neighbors=2, distance="manhattan", normalize=False)
    knn.partial_fit([[0.0, 0.0], [3.0, 0.0]], ["b", "a"])
    # one vote each: the nearer voter (b at distance 1) wins the tie
    assert knn.predict([[1.0, 0.0]]).tolist() == ["b"]
    proba = knn.predict_proba([[1.0, 0.0]])
    assert proba[0, 1] > proba[0, 0] and np.isclose(proba.sum(), 1.0)
    knn.set_params(unknown_distance=5.0)
    assert knn.predict([[10.0, 0.0], [2.0, 0.0]]).tolist() == ["Unknown", "a"]


@pytest.mark.filterwarnings("ignore::sklearn.exceptions.SkipTestWarning")
def test_scikit_learn_estimator_checks():
    results = check_estimator(InstanceBasedLearner(), on_fail=None)
    assert [r["check_name"] for r in results if r["status"] == "failed"] == []
    assert {r["check_name"] for r in results if r["status"] == "skipped"} <= {
        "check_array_api_input", "check_classifier_data_not_an_array"}


def test_bad_input_and_parameters():
    knn = InstanceBasedLearner().partial_fit([[1, 2, 3]], ["mug"])
    with pytest.raises(HistogramError, match="expecting 3 features"):
        knn.predict([[1, 2]])
    with pytest.raises(HistogramError, match="NaN"):
        knn.partial_fit([[1, np.inf, 2]], ["mug"])
    with pytest.raises(LabelError):
        knn.partial_fit([[1, 2, 3]], [2])
    with pytest.raises(InvalidConfig, match="distance"):
        InstanceBasedLearner(distance="cosine").fit([[1, 2]], ["a"])
    with pytest.raises(InvalidConfig, match="n_neighbors"):
        InstanceBasedLearner(n_neighbors=0).fit([[1, 2]], ["a"])
    with pytest.raises(NotFitted):
        InstanceBasedLearner().predict([[1, 2]])


# -- the shared input checks never crash with a foreign exception ---------------------
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from hypothesis.extra import numpy as hnp  # noqa: E402

from graspling.concepts import check_histograms, check_labels  # noqa: E402


@settings(max_examples=60, deadline=None)
@given(hnp.arrays(dtype=st.sampled_from([np.float64, np.float32, np.int64, np.int8]),
                  shape=hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=5)))
def test_check_histograms_accepts_or_names_the_problem(array):
    try:
        out = check_histograms(array)
    except HistogramError:
        return
    assert out.ndim == 2 and out.dtype == np.float64 and out.shape[0] >= 1
    assert np.isfinite(out).all() and (out >= 0).all()


@settings(max_examples=60, deadline=None)
@given(st.lists(st.one_of(st.text(max_size=4), st.integers(-5, 5), st.floats(allow_nan=True),
                          st.none(), st.booleans()), min_size=1, max_size=6))
def test_check_labels_accepts_or_names_the_problem(labels):
    try:
        out = check_labels(labels, len(labels))
    except LabelError:
        return
    assert len(out) == len(labels) and out.dtype.kind in "Ui"
    assert "Unknown" not in out.tolist()


def test_save_and_load_through_the_perceptual_memory(tmp_path):
    from graspling.memory import MemoryStore

    X, y = prototype_views(seed=8)
    knn = InstanceBasedLearner(n_neighbors=3, distance="kl").fit(X[:90], y[:90])
    with MemoryStore(tmp_path / "store") as store:
        knn.save(store.perceptual)
    with MemoryStore(tmp_path / "store") as store:
        restored = InstanceBasedLearner.load(store.perceptual)
    assert restored.get_params() == knn.get_params()
    np.testing.assert_array_equal(restored.predict(X[90:]), knn.predict(X[90:]))
    np.testing.assert_array_equal(restored.predict_proba(X[90:]), knn.predict_proba(X[90:]))
    restored.partial_fit(X[90:95], y[90:95])  # keeps learning after a restart
    knn.partial_fit(X[90:95], y[90:95])
    np.testing.assert_array_equal(restored.predict(X[95:]), knn.predict(X[95:]))
