"""Online MLDA: one object at a time, with a forgetting factor (Sect. 4.2 of the online MLDA paper).

The model is only its counts N_mwk (and N_mk): when an object arrives, the
counts are scaled by (1 - lambda) (Eq. 12), the object's features are sampled
by Eq. 7 against these counts plus its own, and the converged counts become the
model (Eq. 10-11). The object's histograms are not kept: they can be discarded
after the update. lambda = 0 is o-LDA; lambda = 1 forgets everything.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from typing import Any

import numpy as np
from scipy.special import gammaln

from . import _kernels
from .mlda import Tokens, _MultimodalLDABase, tokenize
from graspling.config import require_probability
from graspling.errors import InvalidConfig

log = logging.getLogger(__name__)


#: how an arriving object's tokens get their first categories (see :func:`online_update`)
INITS = ("object", "sequential", "random")


def forget(n_wk: np.ndarray, n_mk: np.ndarray, forgetting_factor: float) -> None:
    """Eq. 12: N_mwk <- (1 - lambda) N_mwk, in place (N_mk follows, Eq. 9)."""
    keep = 1.0 - forgetting_factor
    n_wk *= keep
    n_mk *= keep


def object_log_likelihoods(tokens: Tokens, n_wk: np.ndarray, n_mk: np.ndarray, pi: np.ndarray,
                           w_pi: np.ndarray) -> np.ndarray:
    """log P(all tokens of the object | they all belong to category k), for every k.

    The Dirichlet-multinomial predictive of the object's counts under each
    category's current feature counts, summed over modalities (the collapsed
    likelihood of a one-category move of the whole object).
    """
    words, first, counts = np.unique(tokens.word, return_index=True, return_counts=True)
    mods, mod_counts = np.unique(tokens.mod, return_counts=True)
    word_mod = tokens.mod[first]
    prior_w = pi[word_mod][:, None]
    n_w = n_wk[words]
    ll = (gammaln(n_w + prior_w + counts[:, None]) - gammaln(n_w + prior_w)).sum(axis=0)
    n_m = n_mk[mods]
    wp = w_pi[mods][:, None]
    ll -= (gammaln(n_m + wp + mod_counts[:, None]) - gammaln(n_m + wp)).sum(axis=0)
    return ll


def _draw_object_category(tokens, n_wk, n_mk, pi, w_pi, rng) -> tuple[int, float]:
    ll = object_log_likelihoods(tokens, n_wk, n_mk, pi, w_pi)
    p = np.exp(ll - ll.max())
    log_evidence = float(ll.max() + np.log(p.mean()))
    return int(rng.choice(p.shape[0], p=p / p.sum())), log_evidence


def online_update(tokens: Tokens, n_wk: np.ndarray, n_mk: np.ndarray, alpha: np.ndarray,
                  pi: np.ndarray, w_pi: np.ndarray, forgetting_factor: float, n_iter: int,
                  rng: np.random.Generator, init: str = "sequential") -> np.ndarray:
    """Learn one object (tokens of a single document) into the counts, in place.

    The counts are forgotten (Eq. 12), the object's tokens are given initial
    categories, then ``n_iter`` sweeps of Eq. 7 follow. ``init``:

    * ``"sequential"`` (default): the tokens one after the other in random
      order, each drawn given the model and the tokens placed before it (the
      first pass of o-LDA). This also yields log P(object | model), the
      left-to-right estimate of the object's evidence;
    * ``"object"``: all tokens to one category drawn in proportion to the
      Dirichlet-multinomial likelihood of the whole object under each
      category (a blocked move); the evidence is that of a one-category mixture;
    * ``"random"``: uniformly at random (the evidence is NaN).

    Returns
    -------
    theta : ndarray (K,), theta of the object (Eq. 11)
    log_evidence : float, log P(object's tokens | model before the update)
    """
    forget(n_wk, n_mk, forgetting_factor)
    n_topics = n_wk.shape[1]
    doc = np.zeros(tokens.n_tokens, dtype=np.int64)
    n_dk = np.zeros((1, n_topics))
    if init == "sequential":
        z = np.zeros(tokens.n_tokens, dtype=np.int64)
        order = rng.permutation(tokens.n_tokens).astype(np.int64)
        log_evidence = _kernels.sequential_assign(tokens.word, tokens.mod, doc, order, z, rng.random(tokens.n_tokens),
                                   n_dk, n_wk, n_mk, alpha, pi, w_pi)
    elif init == "object":
        k, log_evidence = _draw_object_category(tokens, n_wk, n_mk, pi, w_pi, rng)
        z = np.full(tokens.n_tokens, k, dtype=np.int64)
        n_dk[0, k] += tokens.n_tokens
        np.add.at(n_wk[:, k], tokens.word, 1.0)
        np.add.at(n_mk[:, k], tokens.mod, 1.0)
    elif init == "random":
        log_evidence = float("nan")
        z = rng.integers(n_topics, size=tokens.n_tokens).astype(np.int64)
        np.add.at(n_dk, (doc, z), 1.0)
        np.add.at(n_wk, (tokens.word, z), 1.0)
        np.add.at(n_mk, (tokens.mod, z), 1.0)
    else:
        raise InvalidConfig(f"init must be 'object', 'sequential' or 'random', got {init!r}")
    if n_iter:
        u = rng.random((n_iter, tokens.n_tokens))
        _kernels.gibbs_sweeps(tokens.word, tokens.mod, doc, z, u, n_dk, n_wk, n_mk, alpha, pi, w_pi)
    # Eq. 11: theta_k = (N_k + alpha) / (sum_k N_k + K alpha), counts of this object
    return (n_dk[0] + alpha) / (n_dk[0].sum() + alpha.sum()), log_evidence


class OnlineMLDA(_MultimodalLDABase):
    """Multimodal LDA learned online, object by object (Eq. 7-12 of the online MLDA paper).

    Parameters
    ----------
    n_components, alpha, pi, weights, transform_iter, modality_names, random_state
        As in :class:`~graspling.concepts.mlda.MLDA`.
    forgetting_factor : float in [0, 1]
        lambda of Eq. 12 (the paper's best fixed value is 0.1).
    n_iter : int
        Gibbs sweeps over the new object's features per update ("until
        convergence" in Algorithm 1).
    init : {"sequential", "object", "random"}
        First categories of an arriving object's tokens (see
        :func:`online_update`). "random" is what Algorithm 1 leaves
        implicit; "sequential" is o-LDA's incremental first pass and is
        measured better (``mlda-eval``).

    Attributes
    ----------
    n_wk_, n_mk_ : ndarray
        The model: the current (forgotten and updated) counts.
    theta_ : ndarray (n_objects_seen, K)
        theta of each object at the time it was learned (Eq. 11).
    n_objects_seen_ : int
    log_evidence_ : float
        Sum over the learned objects of log P(object | model before it): the
        sequential marginal likelihood, for comparing runs.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(1)
    >>> a = np.vstack([rng.multinomial(40, [.45, .45, .05, .05], 8),
    ...                rng.multinomial(40, [.05, .05, .45, .45], 8)])
    >>> order = rng.permutation(16)
    >>> model = OnlineMLDA(n_components=2, random_state=0)
    >>> for j in order:
    ...     _ = model.partial_fit([a[j:j + 1]])
    >>> labels = model.predict([a])
    >>> len(set(labels[:8])), len(set(labels[8:])), bool(labels[0] != labels[8])
    (1, 1, True)
    """

    def __init__(self, n_components: int = 10, *, alpha: float | Sequence[float] = 1.0,
                 pi: float | Sequence[float] = 1.0, weights: Any = None,
                 forgetting_factor: float = 0.1, n_iter: int = 50, transform_iter: int = 50,
                 init: str = "sequential", modality_names: Sequence[str] | None = None,
                 random_state: int | np.random.Generator | None = None):
        self.n_components = n_components
        self.alpha = alpha
        self.pi = pi
        self.weights = weights
        self.forgetting_factor = forgetting_factor
        self.n_iter = n_iter
        self.transform_iter = transform_iter
        self.init = init
        self.modality_names = modality_names
        self.random_state = random_state

    def _check_params(self) -> None:
        super()._check_params()
        if isinstance(self.forgetting_factor, bool):
            raise InvalidConfig("forgetting_factor must be a number in [0, 1], got a bool")
        require_probability(type(self).__name__, forgetting_factor=self.forgetting_factor)
        if self.init not in INITS:
            raise InvalidConfig(f"init must be one of {INITS}, got {self.init!r}")

    def fit(self, X: Any, y: Any = None):
        """Forget everything, then learn the objects of ``X`` one by one in the given order."""
        for name in ("n_wk_", "n_mk_", "n_features_", "theta_"):
            if hasattr(self, name):
                delattr(self, name)
        return self.partial_fit(X)

    def partial_fit(self, X: Any, y: Any = None):
        """Learn each object of ``X`` in turn (one update per object, Eq. 7-12).

        Nothing of ``X`` is kept: after the call the histograms may be discarded.
        """
        self._check_params()
        arrays, names = self._check_X(X, training=True)
        if not hasattr(self, "n_wk_"):
            self._setup_layout(arrays, names)
            self.n_wk_ = np.zeros((int(self._offsets[-1]), self.n_components))
            self.n_mk_ = np.zeros((len(arrays), self.n_components))
            self.observed_modalities_ = np.zeros(len(arrays), dtype=bool)
            self.theta_ = np.zeros((0, self.n_components))
            self.n_objects_seen_ = 0
            self._rng = self._rng_for(0)
        if not hasattr(self, "_rng"):
            self._rng = self._rng_for(0)
        tokens = tokenize(arrays, self._offsets, self._weights(len(arrays)))
        alpha = self._alpha_vector()
        thetas = []
        for j in range(tokens.n_docs):
            theta, log_evidence = online_update(
                tokens.document(j), self.n_wk_, self.n_mk_, alpha, self._pi, self._w_pi,
                float(self.forgetting_factor), self.n_iter, self._rng, init=self.init)
            thetas.append(theta)
            self.log_evidence_ = getattr(self, "log_evidence_", 0.0) + log_evidence
        self.theta_ = np.vstack([self.theta_, np.array(thetas)])
        self.n_objects_seen_ += tokens.n_docs
        self.observed_modalities_ = self.observed_modalities_ | np.array([a.sum() > 0 for a in arrays])
        log.debug("OnlineMLDA: learned %d object(s), %d so far", tokens.n_docs, self.n_objects_seen_)
        return self

    def _extra_meta(self) -> dict:
        return {"n_objects_seen": int(self.n_objects_seen_),
                "log_evidence": float(getattr(self, "log_evidence_", 0.0))}

    def _restore_meta(self, meta: dict) -> None:
        self.n_objects_seen_ = int(meta.get("n_objects_seen", 0))
        self.log_evidence_ = float(meta.get("log_evidence", 0.0))
        if not hasattr(self, "theta_"):
            self.theta_ = np.zeros((0, self.n_components))
