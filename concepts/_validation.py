"""Input checks shared by the category learners, done once at the public edge.

The learners see views as histograms of visual words: a 2-D array of finite,
non-negative numbers, one row per view, and one label per view. Labels are
category names (strings) or integers; anything else (floats, ``None``, NaN,
booleans, nested sequences) is a label in the wrong form. Errors are raised as
subclasses of :class:`graspling.errors.InvalidInput` (hence ``ValueError``), with
messages worded the way scikit-learn words its own, so that its estimator checks
and users' ``except ValueError`` both keep working.
"""

from __future__ import annotations

import numbers
import warnings

import numpy as np

from sklearn.exceptions import NotFittedError

from graspling.errors import InvalidConfig, InvalidInput, NotFitted

#: The answer of a learner that recognises none of its categories (Sect. 6.2).
UNKNOWN = "Unknown"


class HistogramError(InvalidInput):
    """A histogram (or a batch of them) has the wrong shape, length or values."""


class HistogramTypeError(HistogramError, TypeError):
    """Histogram entries that are not numbers at all (e.g. objects that are not numeric)."""


class LabelError(InvalidInput):
    """A category label is in the wrong form (not a string or an integer)."""


class LearnerNotFitted(NotFitted, NotFittedError):
    """A learner was asked to recognise before it was taught anything."""


def check_histograms(X, *, n_features: int | None = None, owner: str = "learner",
                     allow_empty: bool = False) -> np.ndarray:
    """Return ``X`` as a C-contiguous ``(n_views, n_words)`` float64 array.

    Raises :class:`HistogramError` for sparse input, a non-numeric dtype, a wrong
    number of dimensions, no rows, NaN or infinite entries, negative counts, or a
    histogram length different from ``n_features`` (the dictionary size seen in
    the first ``fit``/``partial_fit``).

    Examples
    --------
    >>> check_histograms([[1, 0, 2]]).shape
    (1, 3)
    """
    if hasattr(X, "toarray") or hasattr(X, "tocsr"):
        raise HistogramError(f"{owner} takes dense histograms; a sparse matrix was given "
                             "(convert it with .toarray())")
    try:
        array = np.asarray(X)
    except (TypeError, ValueError) as exc:
        raise HistogramError(f"{owner}: histograms are not a numeric array: {exc}") from exc
    if array.dtype == object:
        try:
            array = array.astype(np.float64)
        except (TypeError, ValueError) as exc:
            raise HistogramTypeError(f"{owner}: histograms must be numeric: {exc}") from exc
    if array.dtype.kind == "c":
        raise HistogramError(f"{owner}: Complex data not supported in histograms")
    if array.dtype.kind not in "biuf":
        raise HistogramError(f"{owner}: histograms must be numeric, got dtype {array.dtype}")
    if array.ndim == 1:
        raise HistogramError(
            f"{owner}: expected a 2D array of histograms (one row per view), got a 1D array "
            f"of length {array.shape[0]}. Reshape your data: a single view with X.reshape(1, -1)")
    if array.ndim != 2:
        raise HistogramError(f"{owner}: expected a 2D array of histograms, got {array.ndim}D "
                             f"shape {array.shape}")
    if array.shape[0] == 0 and not allow_empty:
        raise HistogramError(f"{owner}: 0 sample(s) (shape={array.shape}) while a minimum of 1 "
                             "is required.")
    if array.shape[1] == 0:
        raise HistogramError(f"{owner}: 0 feature(s) (shape={array.shape}) while a minimum of 1 "
                             "is required.")
    array = np.ascontiguousarray(array, dtype=np.float64)
    # fast path (two reductions): min >= 0 fails on NaN and negatives, the sum on inf
    if not (array.min() >= 0.0 and np.isfinite(array.sum())):
        if not np.isfinite(array).all():
            rows = np.flatnonzero(~np.isfinite(array).all(axis=1))
            kind = "NaN" if np.isnan(array).any() else "infinity"
            raise HistogramError(f"{owner}: histograms contain {kind} (Input contains NaN or "
                                 f"inf) in row(s) {rows[:10].tolist()}")
        rows = np.flatnonzero((array < 0).any(axis=1))
        raise HistogramError(f"{owner}: Negative values in data passed as histograms (word "
                             f"counts cannot be negative) in row(s) {rows[:10].tolist()}")
    if n_features is not None and array.shape[1] != n_features:
        raise HistogramError(f"X has {array.shape[1]} features, but {owner} is expecting "
                             f"{n_features} features as input (histogram length must equal the "
                             "dictionary size)")
    return array


def check_count(name: str, value) -> None:
    """Raise :class:`~graspling.errors.InvalidConfig` unless ``value`` is an integer >= 1.

    Booleans are refused although Python counts them as integers (``True`` is
    not a number of neighbours, sweeps or particles).

    Examples
    --------
    >>> check_count("n_iter", 50)
    """
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) or value < 1:
        raise InvalidConfig(f"{name} must be an integer >= 1, got {value!r}")


def _is_label(value) -> bool:
    if isinstance(value, (bool, np.bool_)):
        return False
    if isinstance(value, str):
        return len(value) > 0
    return isinstance(value, numbers.Integral)


def check_labels(y, n_samples: int, *, owner: str = "learner") -> np.ndarray:
    """Return ``y`` as a 1-D array of category labels of length ``n_samples``.

    A column vector is accepted with a ``DataConversionWarning`` (scikit-learn's
    convention). Labels must all be non-empty strings or all integers, and must not
    be the reserved answer ``"Unknown"``; otherwise :class:`LabelError`.

    Examples
    --------
    >>> check_labels(["mug", "bowl"], 2).tolist()
    ['mug', 'bowl']
    """
    if y is None:
        raise LabelError(f"{owner} requires y to be passed, but the target y is None")
    if isinstance(y, (str, bytes)):
        raise LabelError(f"{owner}: labels must be a sequence with one label per view, got the "
                         f"single string {y!r}")
    array = np.asarray(y, dtype=object) if not isinstance(y, np.ndarray) else y
    if array.ndim == 2 and array.shape[1] == 1:
        from sklearn.exceptions import DataConversionWarning

        warnings.warn("A column-vector y was passed when a 1d array was expected. Please change "
                      "the shape of y to (n_samples, ), for example using ravel().",
                      DataConversionWarning, stacklevel=3)
        array = array.ravel()
    if array.ndim != 1:
        raise LabelError(f"{owner}: labels must be 1D, got shape {array.shape}")
    if len(array) != n_samples:
        raise LabelError(f"{owner}: {n_samples} histograms but {len(array)} labels "
                         "(Found input variables with inconsistent numbers of samples)")
    if array.dtype.kind in "iu":
        return array
    if array.dtype.kind == "U":
        bad = [v for v in array.tolist() if not v]
        if bad:
            raise LabelError(f"{owner}: empty string is not a category label")
        if (array == UNKNOWN).any():
            raise LabelError(f"{owner}: {UNKNOWN!r} is the reserved answer for unrecognised "
                             "views and cannot be taught as a category")
        return array
    if array.dtype.kind == "f" and np.isfinite(array).all() and (array == np.round(array)).all():
        return array.astype(np.int64)  # whole-number floats (1.0) are integer labels
    if array.dtype.kind == "f":
        raise LabelError(f"Unknown label type: {owner} takes category names or integer labels, "
                         f"got floating-point labels (e.g. {array[:3].tolist()})")
    values = array.tolist()
    bad = [v for v in values if not _is_label(v)]
    if bad:
        raise LabelError(f"Unknown label type: {owner} takes category names (non-empty strings) "
                         f"or integers; got {bad[0]!r} of type {type(bad[0]).__name__}")
    kinds = {isinstance(v, str) for v in values}
    if len(kinds) > 1:
        raise LabelError(f"{owner}: labels mix strings and integers; use one kind")
    if UNKNOWN in values:
        raise LabelError(f"{owner}: {UNKNOWN!r} is the reserved answer for unrecognised views "
                         "and cannot be taught as a category")
    if kinds == {True}:
        return np.asarray(values, dtype=str)
    return np.asarray(values, dtype=np.int64)


def check_fitted(estimator, attribute: str = "classes_") -> None:
    """Raise :class:`NotFitted` when ``estimator`` has learned nothing yet."""
    if not hasattr(estimator, attribute):
        raise LearnerNotFitted(f"This {type(estimator).__name__} instance is not fitted yet: teach it "
                        "some views with fit or partial_fit first")
