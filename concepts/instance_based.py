"""Instance-based open-ended learner: the k nearest stored views.

The baseline the open-ended protocol's authors compare model-based learners
against (the RACE system, Oliveira et al. / Kasaei et al., cited as [7, 13] in the
Naive Bayes paper): every taught view is stored; a view is recognised as the
category of its nearest stored views under one of the histogram distances RACE
offers. Unlike Naive Bayes, memory grows with every view taught.

Distances (between L1-normalised histograms ``p`` (query) and ``q`` (stored) when
``normalize=True``, the default, so that views with more keypoints compare fairly):

- ``euclidean``: ``sqrt(sum (p - q)^2)``
- ``manhattan``: ``sum |p - q|``
- ``chi2``: ``1/2 sum (p - q)^2 / (p + q)`` (bins empty in both are skipped)
- ``kl``: Kullback-Leibler divergence ``sum p log(p / q)`` of the query from the stored
  view, both smoothed by ``kl_epsilon`` per bin so that empty bins stay finite.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.distance import cdist
from sklearn.base import BaseEstimator, ClassifierMixin

from ._validation import (UNKNOWN, HistogramError, check_count, check_fitted,
                                  check_histograms, check_labels)
from .naive_bayes import merge_classes
from graspling.errors import InvalidConfig, InvalidInput

_STATE_VERSION = 1

__all__ = ["InstanceBasedLearner", "DISTANCES", "histogram_distances"]

DISTANCES = ("euclidean", "manhattan", "chi2", "kl")


def _normalise(X: np.ndarray) -> np.ndarray:
    totals = X.sum(axis=1, keepdims=True)
    return np.divide(X, totals, out=np.zeros_like(X), where=totals > 0)


def histogram_distances(A: np.ndarray, B: np.ndarray, metric: str,
                        kl_epsilon: float = 1e-6) -> np.ndarray:
    """Pairwise distances ``(len(A), len(B))`` between histograms under ``metric``.

    Examples
    --------
    >>> histogram_distances(np.array([[0.5, 0.5]]), np.array([[1.0, 0.0]]), "manhattan")
    array([[1.]])
    """
    if metric == "euclidean":
        return cdist(A, B, "euclidean")
    if metric == "manhattan":
        return cdist(A, B, "cityblock")
    if metric == "chi2":
        out = np.empty((len(A), len(B)))
        # chunk the (a, b, words) broadcast so memory stays ~32 MB whatever the sizes
        step = max(1, int(4e6 // max(1, B.size)))
        for start in range(0, len(A), step):
            a = A[start:start + step, None, :]
            diff = (a - B[None]) ** 2
            total = a + B[None]
            out[start:start + step] = 0.5 * np.divide(
                diff, total, out=np.zeros_like(diff), where=total > 0).sum(axis=2)
        return out
    if metric == "kl":
        p = A + kl_epsilon
        p /= p.sum(axis=1, keepdims=True)
        q = B + kl_epsilon
        q /= q.sum(axis=1, keepdims=True)
        d = (p * np.log(p)).sum(axis=1)[:, None] - p @ np.log(q).T
        return np.maximum(d, 0.0)  # rounding can leave -1e-16 for identical histograms
    raise InvalidConfig(f"distance must be one of {DISTANCES}, got {metric!r}")


class InstanceBasedLearner(ClassifierMixin, BaseEstimator):
    """k-nearest-stored-views category learner, open-ended (the RACE baseline).

    Parameters
    ----------
    n_neighbors : int, default 1
        Stored views that vote; ties go to the category whose voters are nearest.
    distance : {"euclidean", "manhattan", "chi2", "kl"}, default "chi2"
    normalize : bool, default True
        L1-normalise histograms before measuring distances.
    unknown_distance : float or None, default None
        A view farther than this from every stored view is answered ``unknown_label``.
    kl_epsilon : float, default 1e-6
        Per-bin smoothing of the KL divergence.
    unknown_label : str, default ``"Unknown"``

    Attributes
    ----------
    classes_ : ndarray, sorted known categories
    views_ : ndarray (n_stored, n_words), the stored (normalised when ``normalize``) views
    view_classes_ : ndarray (n_stored,), index into ``classes_`` of each stored view
    n_features_in_ : int
    n_views_seen_ : int

    Examples
    --------
    >>> knn = InstanceBasedLearner(distance="manhattan")
    >>> knn = knn.partial_fit([[5, 0, 1], [0, 6, 1]], ["mug", "plate"])
    >>> knn.predict([[4, 1, 0]]).tolist()
    ['mug']
    """

    def __init__(self, n_neighbors: int = 1, distance: str = "chi2", normalize: bool = True,
                 unknown_distance: float | None = None, kl_epsilon: float = 1e-6,
                 unknown_label: str = UNKNOWN):
        self.n_neighbors = n_neighbors
        self.distance = distance
        self.normalize = normalize
        self.unknown_distance = unknown_distance
        self.kl_epsilon = kl_epsilon
        self.unknown_label = unknown_label

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.input_tags.positive_only = True
        tags.input_tags.sparse = False
        return tags

    def _check_params(self) -> None:
        check_count("n_neighbors", self.n_neighbors)
        if self.distance not in DISTANCES:
            raise InvalidConfig(f"distance must be one of {DISTANCES}, got {self.distance!r}")
        if self.unknown_distance is not None and not (
                np.isfinite(self.unknown_distance) and self.unknown_distance > 0):
            raise InvalidConfig(f"unknown_distance must be positive or None, "
                                f"got {self.unknown_distance!r}")
        if not (np.isfinite(self.kl_epsilon) and self.kl_epsilon > 0):
            raise InvalidConfig(f"kl_epsilon must be positive, got {self.kl_epsilon!r}")

    def fit(self, X, y) -> "InstanceBasedLearner":
        """Forget every stored view, then store ``X`` with categories ``y``."""
        for name in ("classes_", "views_", "view_classes_", "n_features_in_", "n_views_seen_",
                     "_buffer", "_labels_buffer"):
            self.__dict__.pop(name, None)
        return self.partial_fit(X, y)

    def partial_fit(self, X, y, classes=None) -> "InstanceBasedLearner":
        """Store the views ``X`` under categories ``y`` (new categories allowed)."""
        self._check_params()
        fitted = hasattr(self, "classes_")
        X = check_histograms(X, n_features=self.n_features_in_ if fitted else None,
                             owner=type(self).__name__)
        y = check_labels(y, X.shape[0], owner=type(self).__name__)
        labels = y if classes is None else np.concatenate(
            [y, check_labels(np.asarray(classes), len(classes), owner=type(self).__name__)])
        if not fitted:
            self.classes_ = np.unique(labels)
            self.n_features_in_ = X.shape[1]
            self.n_views_seen_ = 0
            self._buffer = np.empty((max(16, X.shape[0]), X.shape[1]))
            self._labels_buffer = np.empty(self._buffer.shape[0], dtype=np.intp)
        else:
            merged, old_rows = merge_classes(self.classes_, labels)
            if len(merged) != len(self.classes_):
                n = self.n_views_seen_
                self._labels_buffer[:n] = old_rows[self._labels_buffer[:n]]
                self.classes_ = merged
        n, m = self.n_views_seen_, X.shape[0]
        if n + m > self._buffer.shape[0]:  # amortised growth: teaching one view is O(words)
            size = max(2 * self._buffer.shape[0], n + m)
            buffer = np.empty((size, X.shape[1]))
            buffer[:n] = self._buffer[:n]
            labels_buffer = np.empty(size, dtype=np.intp)
            labels_buffer[:n] = self._labels_buffer[:n]
            self._buffer, self._labels_buffer = buffer, labels_buffer
        self._buffer[n:n + m] = _normalise(X) if self.normalize else X
        self._labels_buffer[n:n + m] = np.searchsorted(self.classes_, y)
        self.n_views_seen_ = n + m
        self.views_ = self._buffer[:n + m]
        self.view_classes_ = self._labels_buffer[:n + m]
        return self

    def _neighbours(self, X) -> tuple[np.ndarray, np.ndarray]:
        self._check_params()
        check_fitted(self)
        X = check_histograms(X, n_features=self.n_features_in_, owner=type(self).__name__)
        if self.normalize:
            X = _normalise(X)
        d = histogram_distances(X, self.views_, self.distance, self.kl_epsilon)
        k = min(self.n_neighbors, d.shape[1])
        if k < d.shape[1]:
            idx = np.argpartition(d, k - 1, axis=1)[:, :k]
        else:
            idx = np.broadcast_to(np.arange(d.shape[1]), (len(d), k))
        dist = np.take_along_axis(d, idx, axis=1)
        order = np.argsort(dist, axis=1, kind="stable")
        return np.take_along_axis(dist, order, axis=1), np.take_along_axis(idx, order, axis=1)

    def _votes(self, X) -> tuple[np.ndarray, np.ndarray]:
        dist, idx = self._neighbours(X)
        votes = np.zeros((len(dist), len(self.classes_)))
        rows = np.repeat(np.arange(len(dist)), dist.shape[1])
        # one vote per neighbour, plus a tie-break below one vote: nearer voters win ties
        k = dist.shape[1]
        weight = 1.0 + 1e-3 * (k - np.arange(k)) / k
        np.add.at(votes, (rows, self.view_classes_[idx].ravel()), np.tile(weight, len(dist)))
        return votes, dist[:, 0]

    def predict_proba(self, X) -> np.ndarray:
        """Share of the (tie-broken) neighbour votes per category; columns follow ``classes_``."""
        votes, _ = self._votes(X)
        return votes / votes.sum(axis=1, keepdims=True)

    def predict(self, X) -> np.ndarray:
        """Majority category of the nearest views, or ``unknown_label`` when all are too far."""
        votes, nearest = self._votes(X)
        labels = self.classes_[np.argmax(votes, axis=1)]
        if self.unknown_distance is not None:
            far = nearest > self.unknown_distance
            if far.any():
                labels = labels.astype(object)
                labels[far] = self.unknown_label
        return labels

    def kneighbors(self, X) -> tuple[np.ndarray, np.ndarray]:
        """Distances and indices (into ``views_``) of the ``n_neighbors`` nearest views."""
        return self._neighbours(X)

    # -- persistence (the stored views are the model) -------------------------
    def get_state(self) -> dict:
        """Parameters, categories and every stored view, as a flat mapping of arrays."""
        check_fitted(self)
        kind = "str" if self.classes_.dtype.kind == "U" else "int"
        return {"learner": type(self).__name__, "state_version": _STATE_VERSION,
                "params": {k: v for k, v in self.get_params().items()},
                "class_kind": kind,
                "classes": [str(c) for c in self.classes_] if kind == "str"
                else self.classes_.astype(np.int64),
                "views": self.views_.copy(), "view_classes": self.view_classes_.astype(np.int64)}

    @classmethod
    def from_state(cls, state: dict) -> "InstanceBasedLearner":
        """Inverse of :meth:`get_state`."""
        try:
            if state["learner"] != cls.__name__ or int(state["state_version"]) != _STATE_VERSION:
                raise InvalidInput(f"state of {state['learner']!r} cannot be loaded into "
                                   f"{cls.__name__} v{_STATE_VERSION}")
            model = cls(**dict(state["params"]))
            views = np.asarray(state["views"], dtype=np.float64)
            view_classes = np.asarray(state["view_classes"], dtype=np.intp)
            classes = (np.asarray(list(state["classes"]), dtype=str) if state["class_kind"] == "str"
                       else np.asarray(state["classes"], dtype=np.int64))
        except (KeyError, TypeError, ValueError) as exc:
            raise InvalidInput(f"not an {cls.__name__} state: {exc!r}") from exc
        if views.ndim != 2 or view_classes.shape != (len(views),) or (
                len(view_classes) and (view_classes.min() < 0 or view_classes.max() >= len(classes))):
            raise HistogramError(f"inconsistent state: views {views.shape}, view classes "
                                 f"{view_classes.shape}, {len(classes)} classes")
        model.classes_ = classes
        model.n_features_in_ = views.shape[1]
        model.n_views_seen_ = len(views)
        model._buffer = views.copy()
        model._labels_buffer = view_classes.copy()
        model.views_ = model._buffer[:len(views)]
        model.view_classes_ = model._labels_buffer[:len(views)]
        return model

    def save(self, memory, name: str = "instance_based") -> None:
        """Store the learner in a :class:`graspling.memory.PerceptualMemory` (one synced batch)."""
        memory.save_model(name, self.get_state(), schema=_STATE_VERSION)

    @classmethod
    def load(cls, memory, name: str = "instance_based") -> "InstanceBasedLearner":
        """The learner saved under ``name`` in a :class:`graspling.memory.PerceptualMemory`."""
        return cls.from_state(memory.load_model(name, schema=_STATE_VERSION))
