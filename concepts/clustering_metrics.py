"""Categorisation accuracy of unsupervised learners, with the best category matching.

An unsupervised learner's category 3 means nothing by itself: its categories
are matched one-to-one to the true ones so that the agreement is largest (the
Hungarian algorithm, :func:`scipy.optimize.linear_sum_assignment`), and the
accuracy is the share of objects whose matched category is right: Eq. 16 of the
online MLDA paper, the concordance with exchanged category indices of Eq. 6 of
the long-term learning paper. Eq. 15 (two labellings compared index by index)
is :func:`concordance` with ``permute=False``.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

from graspling.errors import InvalidInput


def _labels(values, name: str) -> np.ndarray:
    array = np.asarray(values)
    if array.ndim != 1:
        raise InvalidInput(f"{name} must be a 1-D sequence of category labels, got shape {array.shape}")
    if array.size == 0:
        raise InvalidInput(f"{name} is empty")
    return array


def contingency(true_labels, predicted) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Counts of (true, predicted) pairs and the label values of both axes."""
    t = _labels(true_labels, "true_labels")
    p = _labels(predicted, "predicted")
    if t.shape != p.shape:
        raise InvalidInput(f"{t.shape[0]} true labels but {p.shape[0]} predictions")
    t_values, t_index = np.unique(t, return_inverse=True)
    p_values, p_index = np.unique(p, return_inverse=True)
    table = np.zeros((t_values.size, p_values.size), dtype=np.int64)
    np.add.at(table, (t_index, p_index), 1)
    return table, t_values, p_values


def match_categories(true_labels, predicted) -> dict:
    """The one-to-one map predicted category -> true category maximising agreement.

    With more predicted than true categories, the unmatched predicted ones are
    absent from the map (their objects count as wrong).

    Examples
    --------
    >>> match_categories([0, 0, 1, 1], [5, 5, 3, 3]) == {5: 0, 3: 1}
    True
    """
    table, t_values, p_values = contingency(true_labels, predicted)
    rows, cols = linear_sum_assignment(table, maximize=True)
    return {p_values[c].item(): t_values[r].item() for r, c in zip(rows, cols)}


def concordance(c1, c2, *, permute: bool = True) -> float:
    """Share of objects on which two categorisations agree (Eq. 15; Eq. 6 when permuted).

    Examples
    --------
    >>> concordance([0, 0, 1, 1], [1, 1, 0, 0])
    1.0
    >>> concordance([0, 0, 1, 1], [1, 1, 0, 0], permute=False)
    0.0
    """
    a = _labels(c1, "c1")
    b = _labels(c2, "c2")
    if a.shape != b.shape:
        raise InvalidInput(f"{a.shape[0]} labels against {b.shape[0]} predictions")
    if not permute:
        return float(np.mean(a == b))
    table, _, _ = contingency(a, b)
    rows, cols = linear_sum_assignment(table, maximize=True)
    return float(table[rows, cols].sum() / a.shape[0])


def categorization_accuracy(true_labels, predicted) -> float:
    """Acc of Eq. 16: objects categorised correctly over all objects, after the best matching.

    Examples
    --------
    >>> categorization_accuracy(["cup", "cup", "can", "can", "can"], [2, 2, 0, 0, 2])
    0.8
    """
    return concordance(true_labels, predicted, permute=True)
