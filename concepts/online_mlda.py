"""Online MLDA: one object at a time, with a forgetting factor (Sect. 4.2 of the online MLDA paper).

The model is only its counts N_mwk (and N_mk): when an object arrives, the
counts are scaled by (1 - lambda) (Eq. 12), the object's features are sampled
by Eq. 7 against these counts plus its own, and the converged counts become the
model (Eq. 10-11). The object's histograms are not kept: they can be discarded
after the update. lambda = 0 is o-LDA; lambda = 1 forgets everything.

Where Graspling reads the paper (see :func:`online_update`): the "converged
value" N-hat that joins the model is the chain's average over the sweeps after
burn-in, not its last state, and an object whose category the model cannot yet
tell is learned as the mixture of the chains started from each likely category,
in proportion to the object's posterior over them. An online learner never
revisits an object, so what a single draw commits to by chance while the model
is young (an object split across categories feature by feature, the first of a
new kind merged into a look-alike category) stays in the counts; on the
synthetic object set of ``mlda-eval`` those early commitments, not the update
of a mature model, were where the online learner lost its 7-23 points to batch
MLDA (learning the last ten objects online onto a batch model of the first 40
lost under 1.5 points).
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
INITS = ("mixture", "sequential", "object", "random")

#: categories whose share of the object's one-category posterior is below this are not
#: started from by the "mixture" update (together they would move under 0.1 % of its counts)
MIN_MODE_SHARE = 1e-3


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


def _one_category_posterior(ll: np.ndarray) -> tuple[np.ndarray, float]:
    """P(k | object) of a one-category move (the categories are equally likely a priori, as
    alpha is symmetric for the move), and log P(object) of that one-category mixture."""
    p = np.exp(ll - ll.max())
    log_evidence = float(ll.max() + np.log(p.mean()))
    return p / p.sum(), log_evidence


def _draw_object_category(tokens, n_wk, n_mk, pi, w_pi, rng) -> tuple[int, float]:
    p, log_evidence = _one_category_posterior(object_log_likelihoods(tokens, n_wk, n_mk, pi, w_pi))
    return int(rng.choice(p.shape[0], p=p)), log_evidence


def _mean_occupancy(tokens: Tokens, z: np.ndarray, n_dk: np.ndarray, n_wk: np.ndarray,
                    n_mk: np.ndarray, alpha: np.ndarray, pi: np.ndarray, w_pi: np.ndarray,
                    n_iter: int, rng: np.random.Generator) -> np.ndarray:
    """Run ``n_iter`` sweeps of Eq. 7 over the object's tokens (counts updated in place) and
    return how often each token sat in each category over the second half of them, (T, K).

    This is the converged value of Eq. 10-11 as the chain's average after burn-in (the
    object's expected counts given the model), rather than its last state: one draw of a
    mixed-membership object puts every copy of a feature in one category at random, and
    that draw would stay in the model for good. Without sweeps, the current assignment.
    """
    n_tokens, n_topics = tokens.n_tokens, n_dk.shape[1]
    rows = np.arange(n_tokens)
    occupancy = np.zeros((n_tokens, n_topics))
    if n_iter == 0:
        occupancy[rows, z] = 1.0
        return occupancy
    burn_in = n_iter // 2
    doc = np.zeros(n_tokens, dtype=np.int64)
    _kernels.occupancy_sweeps(tokens.word, tokens.mod, doc, z, rng.random((n_iter, n_tokens)), burn_in,
                              n_dk, n_wk, n_mk, alpha, pi, w_pi, occupancy)
    return occupancy / (n_iter - burn_in)


def _place(tokens: Tokens, z: np.ndarray, n_dk: np.ndarray, n_wk: np.ndarray, n_mk: np.ndarray) -> None:
    np.add.at(n_dk, (np.zeros(tokens.n_tokens, dtype=np.int64), z), 1.0)
    np.add.at(n_wk, (tokens.word, z), 1.0)
    np.add.at(n_mk, (tokens.mod, z), 1.0)


def online_update(tokens: Tokens, n_wk: np.ndarray, n_mk: np.ndarray, alpha: np.ndarray,
                  pi: np.ndarray, w_pi: np.ndarray, forgetting_factor: float, n_iter: int,
                  rng: np.random.Generator, init: str = "mixture") -> tuple[np.ndarray, float]:
    """Learn one object (tokens of a single document) into the counts, in place.

    The counts are forgotten (Eq. 12), the object's tokens are given initial
    categories, ``n_iter`` sweeps of Eq. 7 follow, and the object's counts
    that enter the model are its expected counts: how often each token sat in
    each category over the sweeps after burn-in (the converged value
    N-hat of Eq. 10-11 as an average; see :func:`_mean_occupancy`). ``init``:

    * ``"mixture"`` (default): the object's posterior over which category it
      belongs to, P(k | object), from the Dirichlet-multinomial likelihood of
      the whole object under each category (:func:`object_log_likelihoods`);
      a chain is started with all tokens in each category of share at least
      :data:`MIN_MODE_SHARE`, and their expected counts are added in
      proportion to those shares. When the model cannot yet tell which
      category an object belongs to (at the start, or between look-alike
      categories), the object is shared out instead of committed to one
      category by chance: a later object can still settle it, which the
      counts of a single draw never could. At the start every category is
      as likely as any other, so the first objects are shared out evenly and
      the categories part as the evidence grows, as batch MLDA's do from its
      random start (giving the share of identical categories to one of them
      instead cost 2-10 points on the synthetic sets).
      The evidence is that of the one-category mixture, log mean_k P(object | k);
    * ``"sequential"``: the tokens one after the other in random order, each
      drawn given the model and the tokens placed before it (the first pass
      of o-LDA). This also yields log P(object | model), the left-to-right
      estimate of the object's evidence;
    * ``"object"``: all tokens to one category drawn from P(k | object) (a
      blocked move); the evidence is that of the one-category mixture;
    * ``"random"``: uniformly at random (the evidence is NaN).

    Returns
    -------
    theta : ndarray (K,), theta of the object (Eq. 11), from its expected counts
    log_evidence : float, log P(object's tokens | model before the update)
    """
    forget(n_wk, n_mk, forgetting_factor)
    n_topics = n_wk.shape[1]
    if init == "mixture":
        share, log_evidence = _one_category_posterior(object_log_likelihoods(tokens, n_wk, n_mk, pi, w_pi))
        starts = np.flatnonzero(share >= min(MIN_MODE_SHARE, share.max()))
        weights = share[starts] / share[starts].sum()
        occupancy = np.zeros((tokens.n_tokens, n_topics))
        for k, weight in zip(starts, weights):
            z = np.full(tokens.n_tokens, k, dtype=np.int64)
            n_dk, wk, mk = np.zeros((1, n_topics)), n_wk.copy(), n_mk.copy()
            _place(tokens, z, n_dk, wk, mk)
            occupancy += weight * _mean_occupancy(tokens, z, n_dk, wk, mk, alpha, pi, w_pi, n_iter, rng)
    else:
        doc = np.zeros(tokens.n_tokens, dtype=np.int64)
        n_dk, wk, mk = np.zeros((1, n_topics)), n_wk.copy(), n_mk.copy()
        if init == "sequential":
            z = np.zeros(tokens.n_tokens, dtype=np.int64)
            order = rng.permutation(tokens.n_tokens).astype(np.int64)
            log_evidence = _kernels.sequential_assign(tokens.word, tokens.mod, doc, order, z,
                                                      rng.random(tokens.n_tokens), n_dk, wk, mk, alpha, pi, w_pi)
        elif init == "object":
            k, log_evidence = _draw_object_category(tokens, n_wk, n_mk, pi, w_pi, rng)
            z = np.full(tokens.n_tokens, k, dtype=np.int64)
            _place(tokens, z, n_dk, wk, mk)
        elif init == "random":
            log_evidence = float("nan")
            z = rng.integers(n_topics, size=tokens.n_tokens).astype(np.int64)
            _place(tokens, z, n_dk, wk, mk)
        else:
            raise InvalidConfig(f"init must be one of {INITS}, got {init!r}")
        occupancy = _mean_occupancy(tokens, z, n_dk, wk, mk, alpha, pi, w_pi, n_iter, rng)
    # the object's expected counts join the (forgotten) model: N_mwk, N_mk (Eq. 9-10)
    np.add.at(n_wk, tokens.word, occupancy)
    np.add.at(n_mk, tokens.mod, occupancy)
    n_k = occupancy.sum(axis=0)
    # Eq. 11: theta_k = (N_k + alpha) / (sum_k N_k + K alpha), counts of this object
    return (n_k + alpha) / (n_k.sum() + alpha.sum()), log_evidence


class OnlineMLDA(_MultimodalLDABase):
    """Multimodal LDA learned online, object by object (Eq. 7-12 of the online MLDA paper).

    Parameters
    ----------
    n_components, alpha, pi, weights, transform_iter, modality_names, random_state
        As in :class:`~graspling.concepts.mlda.MLDA`.
    forgetting_factor : float in [0, 1]
        lambda of Eq. 12 (the paper's best fixed value is 0.1, on its robot's
        data). The counts settle at about 1 / lambda objects' worth, while the
        feature prior W_m pi_m does not shrink: with K categories and a
        flat prior over a large codebook (pi = 1 over 500 visual words),
        lambda = 0.1 leaves about one object per category against 500 prior
        pseudo-counts, and the large codebook stops counting. ``mlda-eval``
        measures the effect (the forgetting experiment) and uses 0.02.
    n_iter : int
        Gibbs sweeps over the new object's features per update ("until
        convergence" in Algorithm 1).
    init : {"mixture", "sequential", "object", "random"}
        First categories of an arriving object's tokens (see
        :func:`online_update`). "random" is what Algorithm 1 leaves
        implicit; "sequential" is o-LDA's incremental first pass; "mixture"
        (default) starts a chain from each category the object may belong to
        and weighs them by the object's posterior, and is measured best (on
        the synthetic sets of ``mlda-eval``, seeds 0-4, lambda 0.02: 0.79-0.89
        against batch MLDA's 0.79-0.87, where the sequential first pass
        keeping the chain's last draw reached 0.57-0.79).

    Attributes
    ----------
    n_wk_, n_mk_ : ndarray
        The model: the current (forgotten and updated) counts.
    theta_ : ndarray (n_objects_seen, K)
        theta of each object at the time it was learned (Eq. 11, from its
        expected counts). ``transform`` infers theta again with the current
        model (Eq. 13), which is what ``predict`` uses.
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
                 init: str = "mixture", modality_names: Sequence[str] | None = None,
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
