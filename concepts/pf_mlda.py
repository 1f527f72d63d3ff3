"""PFoMLDA: online MLDA whose hyperparameters are chosen by a particle filter.

Sect. 4.3 and Algorithm 1 of the online MLDA paper; Sect. II-B of the
long-term learning paper. A particle is a whole online MLDA model: its counts
N_mwk (and N_mk), its own alpha and forgetting factor lambda, and a weight.
Every particle's log weight grows, object after object, by how well the
particle predicted the object before learning it (see
:meth:`PFoMLDA._reweight` for why before); the weights accumulate (a particle
filter's p(y_1..t | particle)). What is predicted is ``evidence``:

* ``"all"``: every object, given words or not, scores
  log P(all its observed tokens | the particle), its tokens of every
  modality against the particle's counts after the forgetting of Eq. 12,
  the predictive likelihood by which the particle filter for online LDA
  weights its particles (Canini, Shi & Griffiths 2009, "Online inference of
  topics with latent Dirichlet allocation"). The score comes out of the
  particle's own update (:func:`~graspling.concepts.online_mlda.online_update`),
  at no extra cost: with ``init="mixture"`` the evidence of the
  one-category mixture, log mean_k P(object | all its tokens in category
  k), deterministic given the counts; it does not involve alpha, which is
  then judged only by what the counts it shaped predict later. With
  ``init="sequential"``, the left-to-right estimate of the sequential pass
  under the particle's alpha: one random draw;
* ``"words"`` (default): the paper's Eq. 14. Only an object the teacher gave words for
  scores, by how well the particle predicts those words from the perceptual
  modalities alone, log P(w^w | w^v, w^a, w^h).

What ``"all"`` gives: with words on 15 of the 50 objects of the paper's
forgetting experiment (Sect. 5.4, ``graspling mlda-eval``), the 35 objects
that come without words never reweight a particle under ``"words"``, so
particles that forget too much or smooth badly are not told apart: on the
synthetic set (seed 1, the development seed) the filter reached 0.63
against 0.83 for a fixed lambda of 0. Under ``"all"`` every object counts,
and a particle that forgets more predicts from fewer objects' worth of
counts; the filter keeps particles of lambda near 0 and reached 0.80
(``init="mixture"``); on the seeds not used for choosing it ties the best
fixed lambda (README, ``mlda-eval``). The one-sequential-pass estimate of
``init="sequential"`` is too noisy for this (its spread between draws is
1-20 nats per object, largest at small alpha): selection favours the
particles whose draw came out high, small alphas, and the filter reached
0.50.

Where ``"all"`` fails: on objects acquired in simulation (``graspling
acquire``, 30 objects, codebooks of 50 visual words) the objects' likelihood
favours forgetting (best particles of lambda near 1; the filter reached 0.38
against 0.68 for lambda 0 and 0.62 under ``"words"``). The likely cause,
not yet measured: the objects of a category differ more than the
Dirichlet-multinomial of its counts expects,
so the many-object counts of a category predict a new member worse than a
forgetting particle's wider prediction does. The predictive likelihood
selects lambda only as far as the model fits the data; ``"words"`` asks the
question the forgetting factor is for, and stays the default.

Then

* ``selection="resample"`` (default): when the effective sample size
  1 / sum w_i^2 falls below ``ess_threshold`` x n_particles, whole particles
  (counts with their alpha and lambda) are drawn in proportion to their
  weights (systematic resampling), the copies' hyperparameters are jittered
  so that new values near the good ones are tried, and the weights reset to
  uniform;
* ``selection="best_replaces_worst"``: the paper's step as it reads ("the
  model parameters with high accuracy in word prediction are selected and are
  used to replace the models with low accuracy"): after every scored object
  the worst ``replace_fraction`` of the particles become copies of the best
  one (counts, weight and jittered hyperparameters).

Every particle learns every object (Eq. 7-12): under ``"words"`` after the
selection, under ``"all"`` in the same pass that scores it, the selection
following. Recognition and recall use the particle with the highest weight.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from scipy.special import logsumexp

from ._validation import check_count
from .mlda import MissingModality, Tokens, _MultimodalLDABase, infer_theta, tokenize
from .online_mlda import INITS, online_update
from graspling.errors import InvalidConfig

log = logging.getLogger(__name__)


#: the particle-selection schemes (see the module docstring)
SELECTIONS = ("resample", "best_replaces_worst")

#: what reweights the particles (see the module docstring)
EVIDENCES = ("words", "all")


def systematic_resample(weights: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Indices drawn by systematic resampling (one uniform, evenly spaced pointers)."""
    n = weights.shape[0]
    positions = (rng.random() + np.arange(n)) / n
    cumulative = np.cumsum(weights)
    cumulative[-1] = 1.0
    return np.searchsorted(cumulative, positions, side="right").clip(0, n - 1)


class PFoMLDA(_MultimodalLDABase):
    """Particle-filter online MLDA (Algorithm 1 of the online MLDA paper).

    Parameters
    ----------
    n_components, pi, weights, transform_iter, modality_names, random_state
        As in :class:`~graspling.concepts.mlda.MLDA`.
    n_particles : int
        Number of models ("from ten to hundreds").
    alpha_range : (float, float)
        Initial alphas are log-uniform in this range; jittered alphas stay in it.
    forgetting_range : (float, float)
        Initial forgetting factors are uniform in this range (within [0, 1]).
    alpha_jitter, forgetting_jitter : float
        Standard deviation of the jitter of a copied particle (of log alpha, of lambda).
    selection : {"resample", "best_replaces_worst"}
        How particles are selected (module docstring).
    evidence : {"words", "all"}
        What reweights the particles (module docstring): ``"words"``, the
        paper's Eq. 14 on the objects given words only; ``"all"``, every
        object's predictive likelihood of all its observed tokens, before
        the particle learns it.
    ess_threshold : float in (0, 1]
        Resample when the effective sample size falls below this share of
        the particles (``selection="resample"``).
    replace_fraction : float in [0, 1)
        Share of the worst particles replaced by the best one
        (``selection="best_replaces_worst"``).
    word_modality : int or str
        The modality of the taught words (default: the last one).
    n_iter : int
        Gibbs sweeps per online update of each particle.
    init : {"mixture", "sequential", "object", "random"}
        First assignment of an arriving object's tokens in each particle
        (:func:`~graspling.concepts.online_mlda.online_update`); with
        ``evidence="all"`` it also decides how the object is scored (module
        docstring), and "random", which gives no score, is refused.
        "mixture" starts a chain from each category the object may belong
        to: up to K times the cost of "sequential" while the categories are
        still alike (the first few objects), about twice it after.

    Attributes
    ----------
    particle_n_wk_, particle_n_mk_ : ndarray (n_particles, ...), every particle's counts
    alphas_, forgetting_factors_ : ndarray (n_particles,)
    log_weights_ : ndarray (n_particles,), accumulated log weights (normalised: logsumexp 0)
    particle_weights_ : ndarray (n_particles,), exp(log_weights_)
    log_scores_ : ndarray (n_particles,), the last object's score per particle (log P(object)
        under ``evidence="all"``, log P(words | perception) under ``"words"``)
    lineage_scores_ : ndarray (n_particles,), that score summed over every scored object of the
        particle's history (carried through resampling; breaks ties of equal weights)
    n_selections_ : int, objects that reweighted the particles so far
    n_resamples_ : int, resampling (or replacement) steps so far
    best_ : int, the particle used for prediction
    n_wk_, n_mk_ : counts of the best particle

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(2)
    >>> a = np.vstack([rng.multinomial(40, [.45, .45, .05, .05], 8),
    ...                rng.multinomial(40, [.05, .05, .45, .45], 8)])
    >>> words = np.vstack([np.tile([3, 0], (8, 1)), np.tile([0, 3], (8, 1))])
    >>> model = PFoMLDA(n_components=2, n_particles=8, random_state=0)
    >>> for j in rng.permutation(16):
    ...     _ = model.partial_fit([a[j:j + 1], words[j:j + 1]])
    >>> labels = model.predict([a, None])
    >>> len(set(labels[:8])), len(set(labels[8:])), bool(labels[0] != labels[8])
    (1, 1, True)
    """

    def __init__(self, n_components: int = 10, *, n_particles: int = 30,
                 alpha_range: tuple[float, float] = (0.1, 10.0),
                 forgetting_range: tuple[float, float] = (0.0, 1.0),
                 alpha_jitter: float = 0.2, forgetting_jitter: float = 0.05,
                 selection: str = "resample", ess_threshold: float = 0.5,
                 replace_fraction: float = 0.1, evidence: str = "words",
                 pi: float | Sequence[float] = 1.0,
                 weights: Any = None, word_modality: int | str = -1, n_iter: int = 50,
                 transform_iter: int = 50, init: str = "sequential",
                 modality_names: Sequence[str] | None = None,
                 random_state: int | np.random.Generator | None = None):
        self.n_components = n_components
        self.n_particles = n_particles
        self.alpha_range = alpha_range
        self.forgetting_range = forgetting_range
        self.alpha_jitter = alpha_jitter
        self.forgetting_jitter = forgetting_jitter
        self.selection = selection
        self.ess_threshold = ess_threshold
        self.replace_fraction = replace_fraction
        self.evidence = evidence
        self.pi = pi
        self.weights = weights
        self.word_modality = word_modality
        self.n_iter = n_iter
        self.transform_iter = transform_iter
        self.init = init
        self.modality_names = modality_names
        self.random_state = random_state

    @property
    def alpha(self) -> float:
        """Scalar stand-in used by the shared parameter checks (each particle has its own)."""
        return float(self.alpha_range[0])

    _REQUIRED_STATE = ("particle_n_wk_", "particle_n_mk_", "alphas_", "forgetting_factors_",
                       "log_weights_", "n_features_", "observed_modalities_")
    _STATE_ARRAYS = ("particle_n_wk_", "particle_n_mk_", "alphas_", "forgetting_factors_",
                     "log_weights_", "log_scores_", "lineage_scores_", "n_features_", "observed_modalities_")

    # -- parameters ----------------------------------------------------------
    def _check_params(self) -> None:
        check_count("n_particles", self.n_particles)
        lo, hi = self.alpha_range
        if not (0 < lo <= hi and math.isfinite(hi)):
            raise InvalidConfig(f"alpha_range must be 0 < low <= high, got {self.alpha_range!r}")
        lo, hi = self.forgetting_range
        if not (0.0 <= lo <= hi <= 1.0):
            raise InvalidConfig(f"forgetting_range must lie in [0, 1] with low <= high, "
                                f"got {self.forgetting_range!r}")
        if self.selection not in SELECTIONS:
            raise InvalidConfig(f"selection must be one of {SELECTIONS}, got {self.selection!r}")
        if not 0.0 < self.ess_threshold <= 1.0:
            raise InvalidConfig(f"ess_threshold must lie in (0, 1], got {self.ess_threshold!r}")
        if not 0.0 <= self.replace_fraction < 1.0:
            raise InvalidConfig(f"replace_fraction must lie in [0, 1), got {self.replace_fraction!r}")
        if self.evidence not in EVIDENCES:
            raise InvalidConfig(f"evidence must be one of {EVIDENCES}, got {self.evidence!r}")
        if self.evidence == "all" and self.init == "random":
            raise InvalidConfig('evidence="all" needs an init that scores the object before learning it '
                                '("sequential", "mixture" or "object"), got init="random"')
        if self.alpha_jitter < 0 or self.forgetting_jitter < 0:
            raise InvalidConfig("jitters must be non-negative")
        if self.init not in INITS:
            raise InvalidConfig(f"init must be one of {INITS}, got {self.init!r}")
        super()._check_params()

    # -- the model used for prediction ---------------------------------------
    def _model_counts(self):
        b = self.best_
        return self.particle_n_wk_[b], self.particle_n_mk_[b], self._alpha_vector(self.alphas_[b])

    @property
    def n_wk_(self) -> np.ndarray:  # type: ignore[override]
        if not hasattr(self, "particle_n_wk_"):
            raise AttributeError("n_wk_")
        return self.particle_n_wk_[self.best_]

    @property
    def n_mk_(self) -> np.ndarray:  # type: ignore[override]
        if not hasattr(self, "particle_n_mk_"):
            raise AttributeError("n_mk_")
        return self.particle_n_mk_[self.best_]

    @property
    def particle_weights_(self) -> np.ndarray:
        return np.exp(self.log_weights_)

    @property
    def effective_sample_size_(self) -> float:
        """1 / sum w_i^2 of the normalised weights (n_particles when they are equal)."""
        return float(1.0 / np.sum(self.particle_weights_ ** 2))

    @property
    def best_(self) -> int:
        """The particle of highest weight; among equal weights (after resampling), the one whose
        history predicted all the words so far best (``lineage_scores_``), then the first."""
        lineage = getattr(self, "lineage_scores_", np.zeros(self.n_particles))
        top = np.flatnonzero(self.log_weights_ >= self.log_weights_.max() - 1e-12)
        return int(top[np.argmax(lineage[top])])

    # -- learning -------------------------------------------------------------
    def fit(self, X: Any, y: Any = None):
        """Forget everything, then learn the objects of ``X`` one by one in the given order."""
        for name in ("particle_n_wk_", "n_features_"):
            if hasattr(self, name):
                delattr(self, name)
        return self.partial_fit(X)

    def _init_particles(self, arrays: list[np.ndarray], names: list[str]) -> None:
        self._setup_layout(arrays, names)
        self._word_m = self._modality_index(self.word_modality)
        rng = self._rng = self._rng_for(0)
        p, k = self.n_particles, self.n_components
        self.particle_n_wk_ = np.zeros((p, int(self._offsets[-1]), k))
        self.particle_n_mk_ = np.zeros((p, len(arrays), k))
        lo, hi = self.alpha_range
        self.alphas_ = np.exp(rng.uniform(math.log(lo), math.log(hi), p))
        self.forgetting_factors_ = rng.uniform(*self.forgetting_range, p)
        self.log_weights_ = np.full(p, -math.log(p))
        self.log_scores_ = np.zeros(p)
        self.lineage_scores_ = np.zeros(p)
        self.observed_modalities_ = np.zeros(len(arrays), dtype=bool)
        self.n_objects_seen_ = 0
        self.n_selections_ = 0
        self.n_resamples_ = 0

    def partial_fit(self, X: Any, y: Any = None):
        """For each object of ``X`` in turn (Algorithm 1; module docstring): with
        ``evidence="words"`` score a worded object's words, select, then learn; with
        ``"all"`` score every object while learning it, then select."""
        self._check_params()
        arrays, names = self._check_X(X, training=True)
        if not hasattr(self, "particle_n_wk_"):
            self._init_particles(arrays, names)
        if not hasattr(self, "_rng"):
            self._rng = self._rng_for(0)
        weights = self._weights(len(arrays))
        tokens = tokenize(arrays, self._offsets, weights)
        perceptual = tokenize(arrays, self._offsets, weights, skip=[self._word_m])
        words = arrays[self._word_m]
        for j in range(tokens.n_docs):
            self._step(tokens.document(j), perceptual.document(j), words[j])
        self.observed_modalities_ = self.observed_modalities_ | np.array([a.sum() > 0 for a in arrays])
        return self

    def _step(self, tokens: Tokens, perceptual: Tokens, word_hist: np.ndarray) -> None:
        rng = self._rng
        if self.evidence == "words":
            if word_hist.sum() > 0 and perceptual.n_tokens > 0 and self.n_objects_seen_ > 0:
                self._reweight(self._word_log_likelihoods(perceptual, word_hist, rng))
                self._select(rng)
            self._learn(tokens, rng)
        else:
            # the predictive likelihood of the whole object comes out of each particle's update,
            # scored against its forgotten counts before the object joins them
            self._reweight(self._learn(tokens, rng))
            self._select(rng)
        self.n_objects_seen_ += 1

    def _learn(self, tokens: Tokens, rng: np.random.Generator) -> np.ndarray:
        """Every particle learns the object (Eq. 7-12); returns each particle's
        log P(object's tokens | its counts after forgetting), from before the update (its
        alpha enters only under ``init="sequential"``; module docstring)."""
        log_evidence = np.empty(self.n_particles)
        for i in range(self.n_particles):
            log_evidence[i] = online_update(
                tokens, self.particle_n_wk_[i], self.particle_n_mk_[i], self._alpha_vector(self.alphas_[i]),
                self._pi, self._w_pi, float(self.forgetting_factors_[i]), self.n_iter, rng, init=self.init)[1]
        return log_evidence

    def _reweight(self, log_scores: np.ndarray) -> None:
        """log w_i += log_scores[i], then normalise.

        The scores are predictions: the models score the object as they stand
        before learning it (the particle filter's p(y_t | state_{t-1})). With
        ``evidence="words"``, log P(taught words | perception, particle i)
        (Eq. 14); scoring after the update, as Algorithm 1 is drawn, rewards
        lambda -> 1: a model that forgot everything but the object it has just
        learned predicts that object's words best. With ``evidence="all"``,
        log P(every observed token of the object | particle i): the counts
        after the forgetting of Eq. 12 (the state's transition), the object
        not yet among them, so a particle that forgets more predicts from
        fewer objects' worth of counts.
        """
        self.log_scores_ = np.asarray(log_scores, dtype=np.float64)
        self.lineage_scores_ = self.lineage_scores_ + self.log_scores_
        log_w = self.log_weights_ + self.log_scores_
        self.log_weights_ = log_w - logsumexp(log_w)
        self.n_selections_ += 1

    def _select(self, rng: np.random.Generator) -> None:
        if self.selection == "resample":
            if self.effective_sample_size_ < self.ess_threshold * self.n_particles:
                self._resample(rng)
            return
        n_replace = int(math.floor(self.replace_fraction * self.n_particles))
        if n_replace:
            order = np.argsort(-self.log_weights_, kind="stable")
            best, worst = int(order[0]), order[self.n_particles - n_replace:]
            self._copy_particles(np.asarray(worst), np.full(n_replace, best), rng)
            self.log_weights_[worst] = self.log_weights_[best]
            self.log_weights_ -= logsumexp(self.log_weights_)
            self.n_resamples_ += 1

    def _resample(self, rng: np.random.Generator) -> None:
        """Whole particles drawn by weight (systematic), copies' hyperparameters jittered, weights uniform."""
        idx = systematic_resample(self.particle_weights_, rng)
        self.particle_n_wk_ = self.particle_n_wk_[idx]
        self.particle_n_mk_ = self.particle_n_mk_[idx]
        self.alphas_ = self.alphas_[idx]
        self.forgetting_factors_ = self.forgetting_factors_[idx]
        self.log_scores_ = self.log_scores_[idx]
        self.lineage_scores_ = self.lineage_scores_[idx]
        # every copy after the first of a particle tries hyperparameters near its parent's
        first = np.zeros(idx.shape[0], dtype=bool)
        first[np.unique(idx, return_index=True)[1]] = True
        dup = np.flatnonzero(~first)
        self._jitter(dup, rng)
        self.log_weights_ = np.full(self.n_particles, -math.log(self.n_particles))
        self.n_resamples_ += 1
        log.debug("PFoMLDA: resampled, %d distinct particles kept", int(first.sum()))

    def _copy_particles(self, targets: np.ndarray, sources: np.ndarray, rng: np.random.Generator) -> None:
        self.particle_n_wk_[targets] = self.particle_n_wk_[sources]
        self.particle_n_mk_[targets] = self.particle_n_mk_[sources]
        self.alphas_[targets] = self.alphas_[sources]
        self.forgetting_factors_[targets] = self.forgetting_factors_[sources]
        self.lineage_scores_[targets] = self.lineage_scores_[sources]
        self._jitter(targets, rng)

    def _jitter(self, which: np.ndarray, rng: np.random.Generator) -> None:
        if which.size == 0:
            return
        lo, hi = self.alpha_range
        log_alpha = np.log(self.alphas_[which]) + rng.normal(0.0, self.alpha_jitter, which.size)
        self.alphas_[which] = np.exp(np.clip(log_alpha, math.log(lo), math.log(hi)))
        flo, fhi = self.forgetting_range
        self.forgetting_factors_[which] = np.clip(
            self.forgetting_factors_[which] + rng.normal(0.0, self.forgetting_jitter, which.size), flo, fhi)

    def _word_log_likelihoods(self, perceptual: Tokens, word_hist: np.ndarray,
                              rng: np.random.Generator) -> np.ndarray:
        """log P(taught words | perceptual features) of every particle (Eq. 14)."""
        m = self._word_m
        lo, hi = self._offsets[m], self._offsets[m + 1]
        scores = np.empty(self.n_particles)
        for i in range(self.n_particles):
            alpha = self._alpha_vector(self.alphas_[i])
            theta = infer_theta(perceptual, self.particle_n_wk_[i], self.particle_n_mk_[i], alpha,
                                self._pi, self._w_pi, self.transform_iter, rng)[0]
            beta_w = (self.particle_n_wk_[i, lo:hi] + self._pi[m]) / (self.particle_n_mk_[i, m] + self._w_pi[m])
            p_words = beta_w @ theta
            scores[i] = float(word_hist @ np.log(p_words))
        return scores

    def recall_words(self, X: Any) -> np.ndarray:
        """P(word | perceptual modalities) with the best particle (Eq. 14)."""
        self._check_fitted()
        return self.recall(X, self._word_m)

    def _extra_meta(self) -> dict:
        return {"n_objects_seen": int(self.n_objects_seen_), "n_selections": int(self.n_selections_),
                "n_resamples": int(self.n_resamples_)}

    def _restore_meta(self, meta: dict) -> None:
        self.n_objects_seen_ = int(meta.get("n_objects_seen", 0))
        self.n_selections_ = int(meta.get("n_selections", 0))
        self.n_resamples_ = int(meta.get("n_resamples", 0))
        self._word_m = self._modality_index(self.word_modality)


__all__ = ["PFoMLDA", "systematic_resample", "MissingModality"]
