"""Incremental (open-ended) multinomial Naive Bayes over visual-word histograms.

Sect. 6 of the Naive Bayes paper (``shared/seeds/004_*``): each category keeps the
count ``s_ik`` of every visual word ``w_i`` seen in its views; a taught view with
histogram ``h`` adds ``h`` to its category's counts (``s_ik <- s_ik + h_i``); the
word likelihoods are the +1-smoothed frequencies of Eq. 4; the prior of a category
is its share of the views seen; recognition ranks categories by the log-space
object-category similarity of Eq. 6. The views themselves are forgotten: the model
is the counts, which is what makes it cheap to update and to store.

The Unknown answer
------------------
The paper calls a view *Unknown* when "for all categories the OCS is smaller than
a given threshold (e.g. CT = 0.75)". Eq. 6 is a log-likelihood (a large negative
number that scales with the number of keypoints), so a threshold of 0.75 cannot be
read on it directly. Graspling applies the threshold to the *normalised* OCS, the
posterior ``p(C_k | h) = exp(OCS_k) / sum_j exp(OCS_j)`` of Eq. 5 (the ``p(h)``
that Eq. 6 drops), which lies in [0, 1] like CT does: a view is Unknown when the
best posterior is below ``unknown_threshold`` (default 0.75, the paper's CT).
``unknown_threshold=0`` turns Unknown off (a closed-set classifier).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from sklearn.base import BaseEstimator, ClassifierMixin

from ._validation import (UNKNOWN, HistogramError, LabelError, check_fitted,
                                  check_histograms, check_labels)
from graspling.errors import InvalidConfig, InvalidInput

__all__ = ["IncrementalNaiveBayes"]

_STATE_VERSION = 1


def _check_params(alpha, unknown_threshold) -> None:
    if isinstance(alpha, bool) or not isinstance(alpha, (int, float, np.floating)) \
            or not np.isfinite(alpha) or alpha <= 0:
        raise InvalidConfig(f"alpha (the additive smoothing of Eq. 4) must be a positive "
                            f"number, got {alpha!r}")
    if isinstance(unknown_threshold, bool) or not isinstance(
            unknown_threshold, (int, float, np.floating)) or not 0.0 <= unknown_threshold <= 1.0:
        raise InvalidConfig(f"unknown_threshold must lie in [0, 1] (a posterior), "
                            f"got {unknown_threshold!r}")


def merge_classes(classes: np.ndarray | None, new_labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sorted union of known ``classes`` and ``new_labels``, and where each old class went.

    Keeping ``classes_`` sorted (scikit-learn's convention, ``np.unique(y)``) makes the
    columns of ``predict_proba`` line up with any scikit-learn classifier's.
    """
    if classes is None or len(classes) == 0:
        merged = np.unique(new_labels)
        return merged, np.zeros(0, dtype=np.intp)
    if (classes.dtype.kind == "U") != (new_labels.dtype.kind == "U"):
        raise LabelError(f"labels of the wrong kind: the learner knows "
                         f"{'string' if classes.dtype.kind == 'U' else 'integer'} categories, "
                         f"got {new_labels[:3].tolist()}")
    merged = np.union1d(classes, new_labels)
    return merged, np.searchsorted(merged, classes)


class IncrementalNaiveBayes(ClassifierMixin, BaseEstimator):
    """Open-ended multinomial Naive Bayes (Eq. 3-6 of the Naive Bayes paper).

    Parameters
    ----------
    alpha : float, default 1.0
        Additive smoothing of the word likelihoods; 1 is the paper's ``+1`` (Eq. 4).
    unknown_threshold : float in [0, 1], default 0.75
        A view whose best normalised posterior ``p(C_k | h)`` is below this value is
        answered ``unknown_label`` (the paper's CT = 0.75 on the normalised OCS, see
        the module notes). 0 disables Unknown.
    fit_prior : bool, default True
        Use ``p(C_k)`` = views of ``C_k`` / all views seen (Sect. 6.1); False gives a
        uniform prior.
    unknown_label : str, default ``"Unknown"``
        The answer for an unrecognised view.

    Attributes
    ----------
    classes_ : ndarray of shape (n_categories,)
        Known categories, sorted.
    word_counts_ : ndarray of shape (n_categories, n_words)
        ``s_ik`` of Eq. 4: how often word ``i`` was seen in views of category ``k``.
    class_count_ : ndarray of shape (n_categories,)
        Number of views taught per category (the prior's numerator).
    feature_log_prob_ : ndarray of shape (n_categories, n_words)
        ``log p(w_i | C_k)`` of Eq. 4.
    class_log_prior_ : ndarray of shape (n_categories,)
        ``log p(C_k)``.
    n_features_in_ : int
        Histogram length (the dictionary size).
    n_views_seen_ : int
        Views taught so far.

    Examples
    --------
    >>> nb = IncrementalNaiveBayes()
    >>> nb = nb.partial_fit([[5, 0, 1], [4, 1, 0]], ["mug", "mug"])
    >>> nb = nb.partial_fit([[0, 6, 1]], ["plate"])          # a category never seen before
    >>> nb.predict([[3, 0, 0], [0, 4, 0]]).tolist()
    ['mug', 'plate']
    >>> nb.classes_.tolist(), nb.class_count_.tolist()
    (['mug', 'plate'], [2.0, 1.0])
    """

    def __init__(self, alpha: float = 1.0, unknown_threshold: float = 0.75,
                 fit_prior: bool = True, unknown_label: str = UNKNOWN):
        self.alpha = alpha
        self.unknown_threshold = unknown_threshold
        self.fit_prior = fit_prior
        self.unknown_label = unknown_label

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.input_tags.positive_only = True  # word counts (Eq. 4) cannot be negative
        tags.input_tags.sparse = False
        # scikit-learn's own MultinomialNB sets this too: its generic blob data is not
        # count data, where a multinomial model cannot reach the 0.83 accuracy asked.
        tags.classifier_tags.poor_score = True
        return tags

    # -- learning ----------------------------------------------------------
    def fit(self, X, y) -> "IncrementalNaiveBayes":
        """Forget everything, then learn the views ``X`` with categories ``y``."""
        for name in ("classes_", "word_counts_", "class_count_", "feature_log_prob_",
                     "class_log_prior_", "n_features_in_", "n_views_seen_"):
            self.__dict__.pop(name, None)
        return self.partial_fit(X, y)

    def partial_fit(self, X, y, classes=None) -> "IncrementalNaiveBayes":
        """Teach views ``X`` (histograms) with categories ``y``; new categories are created.

        ``classes`` (scikit-learn's partial_fit argument) may name categories in
        advance; they get a zero prior until a view of them is taught.

        Raises
        ------
        HistogramError
            Wrong length (not the dictionary size seen first), NaN, negative counts.
        LabelError
            A label that is not a non-empty string or an integer, or ``"Unknown"``.
        """
        _check_params(self.alpha, self.unknown_threshold)
        fitted = hasattr(self, "classes_")
        X = check_histograms(X, n_features=self.n_features_in_ if fitted else None,
                             owner=type(self).__name__)
        y = check_labels(y, X.shape[0], owner=type(self).__name__)
        labels = y
        if classes is not None:
            labels = np.concatenate([y, check_labels(np.asarray(classes), len(classes),
                                                     owner=type(self).__name__)])
        self._add_classes(labels, X.shape[1])
        rows = np.searchsorted(self.classes_, y)
        # Sect. 6.1: s_ik <- s_ik + h_i for every taught view; the prior counts views.
        if len(rows) == 1:  # the teacher's usual step: one view (np.add.at costs more)
            self.word_counts_[rows[0]] += X[0]
            self.class_count_[rows[0]] += 1.0
        else:
            np.add.at(self.word_counts_, rows, X)
            np.add.at(self.class_count_, rows, 1.0)
            rows = np.unique(rows)
        self.n_views_seen_ += X.shape[0]
        self._update_log_probabilities(rows)
        return self

    def _add_classes(self, labels: np.ndarray, n_words: int) -> None:
        if not hasattr(self, "classes_"):
            self.classes_ = np.unique(labels)
            n = len(self.classes_)
            self.n_features_in_ = n_words
            self.word_counts_ = np.zeros((n, n_words))
            self.class_count_ = np.zeros(n)
            self.feature_log_prob_ = np.zeros((n, n_words))
            self.class_log_prior_ = np.zeros(n)
            self.n_views_seen_ = 0
            return
        if (self.classes_.dtype.kind == "U") == (labels.dtype.kind == "U"):
            pos = np.searchsorted(self.classes_, labels)
            if (pos < len(self.classes_)).all() and (self.classes_[np.minimum(
                    pos, len(self.classes_) - 1)] == labels).all():
                return  # every label is a known category: nothing to insert
        merged, old_rows = merge_classes(self.classes_, labels)
        if len(merged) == len(self.classes_):
            return
        n = len(merged)
        counts = np.zeros((n, n_words))
        counts[old_rows] = self.word_counts_
        views = np.zeros(n)
        views[old_rows] = self.class_count_
        log_prob = np.zeros((n, n_words))
        log_prob[old_rows] = self.feature_log_prob_
        self.classes_, self.word_counts_, self.class_count_ = merged, counts, views
        self.feature_log_prob_ = log_prob
        fresh = np.setdiff1d(np.arange(n), old_rows)
        self._update_log_probabilities(fresh)

    def _update_log_probabilities(self, rows: np.ndarray) -> None:
        # Eq. 4: p(w_i|C_k) = (s_ik + 1) / sum_j (s_jk + 1); only the rows that changed.
        smoothed = self.word_counts_[rows] + self.alpha
        self.feature_log_prob_[rows] = (np.log(smoothed)
                                        - np.log(smoothed.sum(axis=1, keepdims=True)))
        if self.fit_prior:
            # p(C_k) = views of C_k / all views; a declared but untaught category has 0.
            with np.errstate(divide="ignore"):
                self.class_log_prior_ = (np.log(self.class_count_)
                                         - np.log(max(self.class_count_.sum(), 1.0)))
        else:
            self.class_log_prior_ = np.full(len(self.classes_), -np.log(len(self.classes_)))

    # -- recognition -------------------------------------------------------
    def _check_X(self, X) -> np.ndarray:
        check_fitted(self)
        return check_histograms(X, n_features=self.n_features_in_, owner=type(self).__name__)

    def object_category_similarity(self, X) -> np.ndarray:
        """OCS of Eq. 6, ``log p(C_k) + sum_i h_i log p(w_i | C_k)``, shape (n_views, n_categories)."""
        X = self._check_X(X)
        return X @ self.feature_log_prob_.T + self.class_log_prior_

    predict_joint_log_proba = object_category_similarity

    def predict_log_proba(self, X) -> np.ndarray:
        """Log of the normalised posterior ``p(C_k | h)`` (Eq. 5 with ``p(h)`` restored)."""
        ocs = self.object_category_similarity(X)
        # log-sum-exp by hand (scipy's costs ~0.4 ms per call on one view)
        top = ocs.max(axis=1, keepdims=True)
        top[~np.isfinite(top)] = 0.0
        return ocs - (top + np.log(np.exp(ocs - top).sum(axis=1, keepdims=True)))

    def predict_proba(self, X) -> np.ndarray:
        """Normalised posterior ``p(C_k | h)``; columns follow ``classes_``."""
        return np.exp(self.predict_log_proba(X))

    def predict(self, X) -> np.ndarray:
        """The category of highest OCS, or ``unknown_label`` below the threshold."""
        _check_params(self.alpha, self.unknown_threshold)
        log_post = self.predict_log_proba(X)
        best = np.argmax(log_post, axis=1)
        labels = self.classes_[best]
        if self.unknown_threshold > 0:
            unknown = log_post[np.arange(len(best)), best] < np.log(self.unknown_threshold)
            if unknown.any():
                labels = labels.astype(object)
                labels[unknown] = self.unknown_label
        return labels

    # -- persistence -------------------------------------------------------
    def get_state(self) -> dict[str, Any]:
        """The learned model as a flat mapping of arrays and scalars.

        This is what the Perceptual Memory stores (``save_model(name, state)``);
        the views are not part of it (Sect. 6.1: they are forgotten).
        """
        check_fitted(self)
        kind = "str" if self.classes_.dtype.kind == "U" else "int"
        return {
            "learner": type(self).__name__,
            "state_version": _STATE_VERSION,
            "alpha": float(self.alpha),
            "unknown_threshold": float(self.unknown_threshold),
            "fit_prior": bool(self.fit_prior),
            "unknown_label": str(self.unknown_label),
            "class_kind": kind,
            "classes": [str(c) for c in self.classes_] if kind == "str"
            else self.classes_.astype(np.int64),
            "word_counts": self.word_counts_.copy(),
            "class_count": self.class_count_.copy(),
            "n_views_seen": int(self.n_views_seen_),
        }

    def save(self, memory, name: str = "naive_bayes") -> None:
        """Store the model in a :class:`graspling.memory.PerceptualMemory` (one synced batch)."""
        memory.save_model(name, self.get_state(), schema=_STATE_VERSION)

    @classmethod
    def load(cls, memory, name: str = "naive_bayes") -> "IncrementalNaiveBayes":
        """The learner saved under ``name`` in a :class:`graspling.memory.PerceptualMemory`.

        Raises ``MissingRecord`` when nothing was saved under ``name`` and
        ``SchemaMismatch`` when a newer Graspling saved it.
        """
        return cls.from_state(memory.load_model(name, schema=_STATE_VERSION))

    @classmethod
    def from_state(cls, state: dict[str, Any]) -> "IncrementalNaiveBayes":
        """Rebuild a learner from :meth:`get_state`'s mapping (inverse of it)."""
        try:
            if state["learner"] != cls.__name__ or int(state["state_version"]) != _STATE_VERSION:
                raise InvalidInput(f"state of {state['learner']!r} v{state['state_version']} "
                                   f"cannot be loaded into {cls.__name__} v{_STATE_VERSION}")
            model = cls(alpha=float(state["alpha"]),
                        unknown_threshold=float(state["unknown_threshold"]),
                        fit_prior=bool(state["fit_prior"]),
                        unknown_label=str(state["unknown_label"]))
            counts = np.asarray(state["word_counts"], dtype=np.float64)
            views = np.asarray(state["class_count"], dtype=np.float64)
            if state["class_kind"] == "str":
                classes = np.asarray(list(state["classes"]), dtype=str)
            else:
                classes = np.asarray(state["classes"], dtype=np.int64)
        except (KeyError, TypeError, ValueError) as exc:
            raise InvalidInput(f"not an {cls.__name__} state: {exc!r}") from exc
        if counts.ndim != 2 or counts.shape[0] != len(classes) or views.shape != (len(classes),):
            raise HistogramError(f"inconsistent state: {len(classes)} classes, word counts "
                                 f"{counts.shape}, view counts {views.shape}")
        if not (np.isfinite(counts).all() and (counts >= 0).all()):
            raise HistogramError("state word counts must be finite and non-negative")
        model.classes_ = classes
        model.n_features_in_ = counts.shape[1]
        model.word_counts_ = counts.copy()
        model.class_count_ = views.copy()
        model.feature_log_prob_ = np.zeros_like(counts)
        model.class_log_prior_ = np.zeros(len(classes))
        model.n_views_seen_ = int(state["n_views_seen"])
        model._update_log_probabilities(np.arange(len(classes)))
        return model
