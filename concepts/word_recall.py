"""Recalling words for an object: threshold, precision/recall and TF-IDF weighting.

The learner gives P(w | observed modalities) for every word of the lexicon
(Eq. 14 of the online MLDA paper). The words said are those above
A x (the largest probability) (Eq. 17); against the words a person actually
used for the object they score recall (Eq. 18) and precision (Eq. 19).
Function words ("this", "is") occur with every category and so dominate the
raw probabilities; the long-term learning paper weights each category's word
probabilities by TF-IDF (Eq. 3-4) so that category-specific words come first.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from graspling.errors import InvalidInput


def _probabilities(p) -> np.ndarray:
    array = np.asarray(p, dtype=np.float64)
    if array.ndim == 1:
        array = array[None, :]
    if array.ndim != 2 or array.shape[1] == 0:
        raise InvalidInput(f"word probabilities must be (n_objects, n_words), got shape {array.shape}")
    if not np.all(np.isfinite(array)) or np.any(array < 0):
        raise InvalidInput("word probabilities must be finite and non-negative")
    return array


def recall_words(word_probabilities, A: float = 0.5) -> np.ndarray:
    """Boolean mask of the words whose probability is at least A x max (Eq. 17).

    Parameters
    ----------
    word_probabilities : (n_objects, n_words) or (n_words,)
    A : float in [0, 1], the threshold coefficient (the paper settles on 0.5)

    Examples
    --------
    >>> recall_words([0.5, 0.3, 0.2], A=0.5).tolist()
    [[True, True, False]]
    """
    if not 0.0 <= A <= 1.0:
        raise InvalidInput(f"threshold coefficient A must lie in [0, 1], got {A!r}")
    p = _probabilities(word_probabilities)
    threshold = A * p.max(axis=1, keepdims=True)
    return p >= threshold


@dataclass(frozen=True)
class WordRecallScore:
    """Totals over objects, as the paper counts them (Fig. 15)."""

    precision: float     # Eq. 19
    recall: float        # Eq. 18
    n_estimated: int     # words above the threshold, all objects
    n_correct: int
    n_grounded: int      # words the people used, all objects


def word_precision_recall(estimated, grounded) -> WordRecallScore:
    """Precision and recall of recalled words against the words people used (Eq. 18-19).

    ``estimated`` and ``grounded`` are boolean (n_objects, n_words) masks (a
    grounded mask may be a word histogram: any positive count counts).

    Examples
    --------
    >>> s = word_precision_recall([[True, True, False]], [[1, 0, 1]])
    >>> s.precision, s.recall
    (0.5, 0.5)
    """
    e = np.asarray(estimated)
    g = np.asarray(grounded)
    if e.ndim == 1:
        e = e[None, :]
    if g.ndim == 1:
        g = g[None, :]
    if e.shape != g.shape:
        raise InvalidInput(f"estimated words {e.shape} and grounded words {g.shape} differ in shape")
    e = e.astype(bool)
    g = g > 0
    n_correct = int(np.sum(e & g))
    n_est = int(e.sum())
    n_ground = int(g.sum())
    return WordRecallScore(precision=n_correct / n_est if n_est else 0.0,
                           recall=n_correct / n_ground if n_ground else 0.0,
                           n_estimated=n_est, n_correct=n_correct, n_grounded=n_ground)


def tfidf_weights(word_category_counts, presence: float = 0.5) -> np.ndarray:
    """TF-IDF of every (category, word) pair, (K, n_words) (Eq. 3-4 of the long-term paper).

    TF_wk = N_wk / sum_w N_wk; IDF_w = log(K / |{k : category k contains w}|),
    where a category contains a word when N_wk >= ``presence`` (Gibbs counts are
    fractional after forgetting, so "contains" needs a floor).

    Parameters
    ----------
    word_category_counts : (K, n_words) counts N_wk of the word modality

    Examples
    --------
    >>> w = tfidf_weights([[2, 2, 0], [0, 2, 2]])
    >>> bool(w[0, 1] == 0.0), bool(w[0, 0] > 0)
    (True, True)
    """
    n = np.asarray(word_category_counts, dtype=np.float64)
    if n.ndim != 2 or not np.all(np.isfinite(n)) or np.any(n < 0):
        raise InvalidInput("word-category counts must be a finite non-negative (K, n_words) array")
    k = n.shape[0]
    totals = n.sum(axis=1, keepdims=True)
    tf = np.divide(n, totals, out=np.zeros_like(n), where=totals > 0)
    n_containing = (n >= presence).sum(axis=0)
    idf = np.log(k / np.maximum(n_containing, 1))
    return tf * idf[None, :]


def tfidf_word_probabilities(theta, beta_words, word_category_counts, presence: float = 0.5) -> np.ndarray:
    """P(w | obs) with each category's word distribution weighted by TF-IDF, renormalised.

    sum_k theta_k beta_wk TFIDF_wk / normaliser (Eq. 2 weighted as in Sect. II-D
    of the long-term paper). Rows whose weighted mass is zero (every word in
    every category) fall back to the unweighted Eq. 14.
    """
    theta = _probabilities(theta)
    beta = np.asarray(beta_words, dtype=np.float64)
    if beta.ndim != 2 or beta.shape[0] != theta.shape[1]:
        raise InvalidInput(f"beta of the words must be (K={theta.shape[1]}, n_words), got {beta.shape}")
    weights = tfidf_weights(word_category_counts, presence)
    if weights.shape != beta.shape:
        raise InvalidInput(f"counts {weights.shape} do not match beta {beta.shape}")
    weighted = theta @ (beta * weights)
    plain = theta @ beta
    sums = weighted.sum(axis=1, keepdims=True)
    out = np.where(sums > 0, weighted / np.where(sums > 0, sums, 1.0), plain)
    return out
