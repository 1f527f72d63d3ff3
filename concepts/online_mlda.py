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

from . import _kernels
from .mlda import Tokens, _MultimodalLDABase, tokenize
from graspling.config import require_probability
from graspling.errors import InvalidConfig

log = logging.getLogger(__name__)


def forget(n_wk: np.ndarray, n_mk: np.ndarray, forgetting_factor: float) -> None:
    """Eq. 12: N_mwk <- (1 - lambda) N_mwk, in place (N_mk follows, Eq. 9)."""
    keep = 1.0 - forgetting_factor
    n_wk *= keep
    n_mk *= keep


def online_update(tokens: Tokens, n_wk: np.ndarray, n_mk: np.ndarray, alpha: np.ndarray,
                  pi: np.ndarray, w_pi: np.ndarray, forgetting_factor: float, n_iter: int,
                  rng: np.random.Generator) -> np.ndarray:
    """Learn one object (tokens of a single document) into the counts, in place.

    Returns theta of the object (Eq. 11) after ``n_iter`` sweeps of Eq. 7.
    """
    forget(n_wk, n_mk, forgetting_factor)
    n_topics = n_wk.shape[1]
    z = rng.integers(n_topics, size=tokens.n_tokens).astype(np.int64)
    doc = np.zeros(tokens.n_tokens, dtype=np.int64)
    n_dk = np.zeros((1, n_topics))
    np.add.at(n_dk, (doc, z), 1.0)
    np.add.at(n_wk, (tokens.word, z), 1.0)
    np.add.at(n_mk, (tokens.mod, z), 1.0)
    u = rng.random((n_iter, tokens.n_tokens))
    _kernels.gibbs_sweeps(tokens.word, tokens.mod, doc, z, u, n_dk, n_wk, n_mk, alpha, pi, w_pi)
    # Eq. 11: theta_k = (N_k + alpha) / (sum_k N_k + K alpha), counts of this object
    return ((n_dk[0] + alpha) / (n_dk[0].sum() + alpha.sum()))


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

    Attributes
    ----------
    n_wk_, n_mk_ : ndarray
        The model: the current (forgotten and updated) counts.
    theta_ : ndarray (n_objects_seen, K)
        theta of each object at the time it was learned (Eq. 11).
    n_objects_seen_ : int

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
                 modality_names: Sequence[str] | None = None,
                 random_state: int | np.random.Generator | None = None):
        self.n_components = n_components
        self.alpha = alpha
        self.pi = pi
        self.weights = weights
        self.forgetting_factor = forgetting_factor
        self.n_iter = n_iter
        self.transform_iter = transform_iter
        self.modality_names = modality_names
        self.random_state = random_state

    def _check_params(self) -> None:
        super()._check_params()
        if isinstance(self.forgetting_factor, bool):
            raise InvalidConfig("forgetting_factor must be a number in [0, 1], got a bool")
        require_probability(type(self).__name__, forgetting_factor=self.forgetting_factor)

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
            thetas.append(online_update(tokens.document(j), self.n_wk_, self.n_mk_, alpha, self._pi, self._w_pi,
                                        float(self.forgetting_factor), self.n_iter, self._rng))
        self.theta_ = np.vstack([self.theta_, np.array(thetas)])
        self.n_objects_seen_ += tokens.n_docs
        self.observed_modalities_ = self.observed_modalities_ | np.array([a.sum() > 0 for a in arrays])
        log.debug("OnlineMLDA: learned %d object(s), %d so far", tokens.n_docs, self.n_objects_seen_)
        return self

    def _extra_meta(self) -> dict:
        return {"n_objects_seen": int(self.n_objects_seen_)}

    def _restore_meta(self, meta: dict) -> None:
        self.n_objects_seen_ = int(meta.get("n_objects_seen", 0))
        if not hasattr(self, "theta_"):
            self.theta_ = np.zeros((0, self.n_components))
