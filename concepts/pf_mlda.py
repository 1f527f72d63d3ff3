"""PFoMLDA: online MLDA whose hyperparameters are chosen by a particle filter.

Sect. 4.3 and Algorithm 1 of the online MLDA paper; Sect. II-B of the
long-term learning paper. Each particle is an online MLDA model with its own
alpha and forgetting factor lambda. When an object arrives and the teacher
gave words for it, each particle is first weighted by how well it predicts
those words from the perceptual modalities alone, P(w^w | w^v, w^a, w^h)
(Eq. 14), before it learns the object (see :meth:`PFoMLDA._select` for why
before); then

* the counts of the best-predicting model are copied over the worst ones, as
  their initial values for this object ("the model parameters with high
  accuracy in word prediction are selected and are used to replace the models
  with low accuracy"), and
* the particles' (alpha, lambda) are resampled in proportion to the weights
  (systematic resampling) and jittered, so that new hyperparameters near the
  good ones are tried.

Then every particle learns the object (Eq. 7-12). Recognition and recall use
the particle with the highest weight.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from ._validation import check_count
from .mlda import MissingModality, Tokens, _MultimodalLDABase, infer_theta, tokenize
from .online_mlda import online_update
from graspling.errors import InvalidConfig

log = logging.getLogger(__name__)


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
        Standard deviation of the jitter after resampling (of log alpha, of lambda).
    replace_fraction : float in [0, 1)
        Share of the worst particles whose counts are replaced by the best one's.
    word_modality : int or str
        The modality of the taught words (default: the last one).
    n_iter : int
        Gibbs sweeps per online update of each particle.

    Attributes
    ----------
    alphas_, forgetting_factors_ : ndarray (n_particles,)
    particle_weights_ : ndarray (n_particles,), normalised weights of the last word step
    log_scores_ : ndarray (n_particles,), last log P(words | perception) per particle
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
                 replace_fraction: float = 0.1, pi: float | Sequence[float] = 1.0,
                 weights: Any = None, word_modality: int | str = -1, n_iter: int = 50,
                 transform_iter: int = 50, modality_names: Sequence[str] | None = None,
                 random_state: int | np.random.Generator | None = None):
        self.n_components = n_components
        self.n_particles = n_particles
        self.alpha_range = alpha_range
        self.forgetting_range = forgetting_range
        self.alpha_jitter = alpha_jitter
        self.forgetting_jitter = forgetting_jitter
        self.replace_fraction = replace_fraction
        self.pi = pi
        self.weights = weights
        self.word_modality = word_modality
        self.n_iter = n_iter
        self.transform_iter = transform_iter
        self.modality_names = modality_names
        self.random_state = random_state

    @property
    def alpha(self) -> float:
        """Scalar stand-in used by the shared parameter checks (each particle has its own)."""
        return float(self.alpha_range[0])

    _REQUIRED_STATE = ("particle_n_wk_", "particle_n_mk_", "alphas_", "forgetting_factors_",
                       "particle_weights_", "n_features_", "observed_modalities_")
    _STATE_ARRAYS = ("particle_n_wk_", "particle_n_mk_", "alphas_", "forgetting_factors_",
                     "particle_weights_", "log_scores_", "n_features_", "observed_modalities_")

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
        if not 0.0 <= self.replace_fraction < 1.0:
            raise InvalidConfig(f"replace_fraction must lie in [0, 1), got {self.replace_fraction!r}")
        if self.alpha_jitter < 0 or self.forgetting_jitter < 0:
            raise InvalidConfig("jitters must be non-negative")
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
    def best_(self) -> int:
        return int(np.argmax(self.particle_weights_))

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
        self.particle_weights_ = np.full(p, 1.0 / p)
        self.log_scores_ = np.zeros(p)
        self.observed_modalities_ = np.zeros(len(arrays), dtype=bool)
        self.n_objects_seen_ = 0
        self.n_selections_ = 0

    def partial_fit(self, X: Any, y: Any = None):
        """For each object of ``X`` in turn: select on its words (if any), then learn it (Algorithm 1)."""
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
        if word_hist.sum() > 0 and perceptual.n_tokens > 0 and self.n_objects_seen_ > 0:
            self._select(perceptual, word_hist, rng)
        for i in range(self.n_particles):
            online_update(tokens, self.particle_n_wk_[i], self.particle_n_mk_[i],
                          self._alpha_vector(self.alphas_[i]), self._pi, self._w_pi,
                          float(self.forgetting_factors_[i]), self.n_iter, rng)
        self.n_objects_seen_ += 1

    def _select(self, perceptual: Tokens, word_hist: np.ndarray, rng: np.random.Generator) -> None:
        """Weight, copy best over worst, resample (alpha, lambda) (Sect. 4.3).

        The taught words are scored by the models as they stand before
        learning the object, i.e. as a prediction (the particle filter's
        p(y_t | state_{t-1})). Scoring after the update, as Algorithm 1 is
        drawn, rewards lambda -> 1: a model that forgot everything but the
        object it has just learned predicts that object's words best.
        """
        self.log_scores_ = self._word_log_likelihoods(perceptual, word_hist, rng)
        w = np.exp(self.log_scores_ - self.log_scores_.max())
        self.particle_weights_ = w / w.sum()
        order = np.argsort(-self.particle_weights_, kind="stable")
        best = int(order[0])
        # Sect. 4.3: the best model's counts replace the worst models' as next initial values
        n_replace = int(math.floor(self.replace_fraction * self.n_particles))
        for i in (order[self.n_particles - n_replace:] if n_replace else ()):
            self.particle_n_wk_[i] = self.particle_n_wk_[best]
            self.particle_n_mk_[i] = self.particle_n_mk_[best]
        # new (alpha, lambda) near the well-predicting ones: resample and jitter
        idx = systematic_resample(self.particle_weights_, rng)
        lo, hi = self.alpha_range
        log_alpha = np.log(self.alphas_[idx]) + rng.normal(0.0, self.alpha_jitter, self.n_particles)
        new_alpha = np.exp(np.clip(log_alpha, math.log(lo), math.log(hi)))
        flo, fhi = self.forgetting_range
        new_lambda = np.clip(self.forgetting_factors_[idx]
                             + rng.normal(0.0, self.forgetting_jitter, self.n_particles), flo, fhi)
        # the best model keeps its own hyperparameters
        new_alpha[best] = self.alphas_[best]
        new_lambda[best] = self.forgetting_factors_[best]
        self.alphas_, self.forgetting_factors_ = new_alpha, new_lambda
        self.n_selections_ += 1
        log.debug("PFoMLDA: best particle %d (alpha %.3g, lambda %.3g), log P(words) %.3f",
                  best, self.alphas_[best], self.forgetting_factors_[best], self.log_scores_[best])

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
        return {"n_objects_seen": int(self.n_objects_seen_), "n_selections": int(self.n_selections_)}

    def _restore_meta(self, meta: dict) -> None:
        self.n_objects_seen_ = int(meta.get("n_objects_seen", 0))
        self.n_selections_ = int(meta.get("n_selections", 0))
        self._word_m = self._modality_index(self.word_modality)


__all__ = ["PFoMLDA", "systematic_resample", "MissingModality"]
