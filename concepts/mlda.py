"""Multimodal latent Dirichlet allocation (MLDA) by collapsed Gibbs sampling.

An object is seen through several modalities (visual, auditory, haptic words
and the words a teacher said), each a histogram over its own codebook. MLDA
explains all of them with one category distribution theta per object and one
feature distribution beta^m per category and modality (Fig. 2 of the online
MLDA paper). This module holds the batch learner (Eq. 2-6 of that paper) and
the machinery the online and particle-filter learners share: input checks,
tokenisation with per-modality weights, inference of theta for unseen objects
with the learned counts fixed (Eq. 8 of the word-learning paper), recognition
(Eq. 13) and recall of any modality from the others (Eq. 14; Eq. 9 of the
word-learning paper).

Input convention: ``X`` is a sequence of ``M`` arrays, one per modality, each
``(n_objects, W_m)`` of non-negative counts, or a mapping from modality name to
such an array. An all-zero row means the object was not observed in that
modality (no words given, not shaken, ...); at recognition time a modality may
also be passed as ``None`` to mean "not observed for any object".
"""

from __future__ import annotations

import json
import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.special import gammaln
from sklearn.base import BaseEstimator

from . import _kernels
from ._validation import check_count
from graspling.errors import InvalidConfig, InvalidInput, NotFitted

log = logging.getLogger(__name__)

#: The four senses of the papers, in the order the learners use when ``X`` is a mapping.
DEFAULT_MODALITIES = ("visual", "audio", "haptic", "words")


class ModalityError(InvalidInput):
    """Multimodal input of the wrong structure: modality count, histogram length or values."""


class MissingModality(ModalityError):
    """A modality needed for the request is absent (not observed, or never learned)."""


# ---------------------------------------------------------------------------
# Input checks and tokenisation
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class Tokens:
    """Flat token list of a batch of objects (see :mod:`graspling.concepts._kernels`)."""

    word: np.ndarray      # (T,) int64 index into the concatenated codebooks
    mod: np.ndarray       # (T,) int64 modality of each token
    doc: np.ndarray       # (T,) int64 object of each token
    doc_ptr: np.ndarray   # (J + 1,) tokens of object j are doc_ptr[j]:doc_ptr[j+1]

    @property
    def n_tokens(self) -> int:
        return int(self.word.shape[0])

    @property
    def n_docs(self) -> int:
        return int(self.doc_ptr.shape[0] - 1)

    def document(self, j: int) -> "Tokens":
        """The tokens of object ``j`` alone, as a one-object batch (for the online updates)."""
        sl = slice(int(self.doc_ptr[j]), int(self.doc_ptr[j + 1]))
        n = sl.stop - sl.start
        return Tokens(self.word[sl], self.mod[sl], np.zeros(n, dtype=np.int64),
                      np.array([0, n], dtype=np.int64))


def _as_modality_list(X: Any, names: Sequence[str] | None) -> tuple[list[Any], list[str] | None]:
    if isinstance(X, Mapping):
        keys = [str(k) for k in X]
        if names is None:
            known = [n for n in DEFAULT_MODALITIES if n in X]
            names = known + [k for k in keys if k not in known]
        unknown = sorted(set(keys) - set(names))
        if unknown:
            raise ModalityError(f"unknown modality name(s) {unknown}; known: {list(names)}")
        return [X.get(n) for n in names], list(names)
    if isinstance(X, np.ndarray) or not isinstance(X, Sequence) or isinstance(X, (str, bytes)):
        raise ModalityError("multimodal input must be a sequence of per-modality arrays "
                            "(n_objects, W_m) or a mapping name -> array; "
                            f"got {type(X).__name__}")
    return list(X), (list(names) if names is not None else None)


def check_multimodal(X: Any, *, n_features: Sequence[int] | None = None,
                     names: Sequence[str] | None = None,
                     require_all_present: bool = False) -> tuple[list[np.ndarray | None], list[str]]:
    """Validate multimodal histograms and return them as float64 arrays.

    Parameters
    ----------
    X : sequence of array-like or mapping
        One ``(n_objects, W_m)`` array per modality (``None`` for a modality
        observed for no object).
    n_features : sequence of int, optional
        The expected histogram length of every modality (the fitted codebook
        sizes). When given, the number of modalities must match too.
    names : sequence of str, optional
        Modality names, used for mapping input and in messages.
    require_all_present : bool
        Refuse ``None`` entries (at training time a codebook size must be known).

    Returns
    -------
    arrays : list of ndarray or None
    names : list of str

    Raises
    ------
    ModalityError
        Wrong number of modalities, wrong histogram length, rows that differ in
        number between modalities, NaN/inf or negative counts.
    MissingModality
        An object observed in no modality at all.

    Examples
    --------
    >>> arrays, names = check_multimodal([[[1, 0]], [[0, 2, 1]]])
    >>> [a.shape for a in arrays], names
    ([(1, 2), (1, 3)], ['m0', 'm1'])
    """
    items, names_list = _as_modality_list(X, names)
    if not items:
        raise ModalityError("multimodal input has no modality")
    if n_features is not None and len(items) != len(n_features):
        raise ModalityError(f"expected {len(n_features)} modalities, got {len(items)}")
    if names_list is None:
        names_list = [f"m{i}" for i in range(len(items))]
    elif len(names_list) != len(items):
        raise ModalityError(f"{len(names_list)} modality names for {len(items)} modalities")
    arrays: list[np.ndarray | None] = []
    n_objects = None
    for m, item in enumerate(items):
        name = names_list[m]
        if item is None:
            if require_all_present:
                raise ModalityError(f"modality {name!r} is None; at training every modality "
                                    "needs an array (all-zero rows for unobserved objects)")
            arrays.append(None)
            continue
        try:
            a = np.asarray(item, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ModalityError(f"modality {name!r}: histograms are not numeric: {exc}") from exc
        if a.ndim == 1:
            a = a[None, :]
        if a.ndim != 2:
            raise ModalityError(f"modality {name!r}: expected a 2-D (n_objects, W) array, "
                                f"got shape {a.shape}")
        if n_features is not None and a.shape[1] != n_features[m]:
            raise ModalityError(f"modality {name!r}: histogram length {a.shape[1]}, "
                                f"the model was fitted with {n_features[m]} bins")
        if a.shape[1] < 1:
            raise ModalityError(f"modality {name!r}: histograms have no bins")
        if not np.all(np.isfinite(a)):
            raise ModalityError(f"modality {name!r}: histograms contain NaN or infinite counts")
        if np.any(a < 0):
            raise ModalityError(f"modality {name!r}: histograms contain negative counts")
        if n_objects is None:
            n_objects = a.shape[0]
        elif a.shape[0] != n_objects:
            raise ModalityError(f"modality {name!r} has {a.shape[0]} objects, "
                                f"the first observed modality has {n_objects}")
        arrays.append(np.ascontiguousarray(a))
    if n_objects is None:
        raise MissingModality("no modality is observed (every entry is None)")
    if n_objects == 0:
        raise ModalityError("multimodal input has no objects")
    totals = sum(a.sum(axis=1) for a in arrays if a is not None)
    empty = np.flatnonzero(totals <= 0)
    if empty.size:
        raise MissingModality(f"object(s) {empty[:10].tolist()} have no observed modality "
                              "(every histogram is empty)")
    return arrays, names_list


def _integer_counts(h: np.ndarray, weight: float | None) -> np.ndarray:
    """Whole token counts of histograms ``(J, W)``.

    Without a weight the counts are rounded. With a weight, each non-empty row
    is rescaled to ``weight`` tokens with largest-remainder rounding, so every
    object contributes the same number of tokens of this modality whatever its
    raw count: this is how a modality's influence on the shared theta is set.
    """
    if weight is None:
        return np.rint(h).astype(np.int64)
    out = np.zeros(h.shape, dtype=np.int64)
    total = int(round(weight))
    sums = h.sum(axis=1)
    for j in np.flatnonzero(sums > 0):
        scaled = h[j] / sums[j] * total
        base = np.floor(scaled).astype(np.int64)
        missing = total - int(base.sum())
        if missing > 0:
            order = np.argsort(-(scaled - base), kind="stable")[:missing]
            base[order] += 1
        out[j] = base
    return out


def tokenize(arrays: Sequence[np.ndarray | None], offsets: np.ndarray,
             weights: Sequence[float | None], skip: Sequence[int] = ()) -> Tokens:
    """Flatten histograms into the token list the kernels work on.

    Tokens are grouped by object, then by modality, then by feature index.
    Modalities listed in ``skip`` contribute no tokens (recall drops the
    modality it is asked to predict).
    """
    n_objects = next(a.shape[0] for a in arrays if a is not None)
    per_doc_words: list[list[np.ndarray]] = [[] for _ in range(n_objects)]
    per_doc_mods: list[list[np.ndarray]] = [[] for _ in range(n_objects)]
    for m, a in enumerate(arrays):
        if a is None or m in skip:
            continue
        counts = _integer_counts(a, weights[m])
        features = np.arange(a.shape[1], dtype=np.int64) + offsets[m]
        for j in range(n_objects):
            if counts[j].any():
                w = np.repeat(features, counts[j])
                per_doc_words[j].append(w)
                per_doc_mods[j].append(np.full(w.shape[0], m, dtype=np.int64))
    lengths = np.array([sum(x.shape[0] for x in ws) for ws in per_doc_words], dtype=np.int64)
    doc_ptr = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64)
    empty = np.int64
    word = np.concatenate([w for ws in per_doc_words for w in ws]) if doc_ptr[-1] else np.zeros(0, empty)
    mod = np.concatenate([w for ws in per_doc_mods for w in ws]) if doc_ptr[-1] else np.zeros(0, empty)
    doc = np.repeat(np.arange(n_objects, dtype=np.int64), lengths)
    return Tokens(word.astype(np.int64), mod.astype(np.int64), doc, doc_ptr)


def joint_log_likelihood(n_dk: np.ndarray, n_wk: np.ndarray, n_mk: np.ndarray, alpha: np.ndarray,
                         pi: np.ndarray, offsets: np.ndarray) -> float:
    """log P(w, z | alpha, pi) of an assignment, theta and beta integrated out (Eq. 2's joint).

    sum_m sum_k [log G(W_m pi_m) - log G(N_mk + W_m pi_m) + sum_w (log G(N_mwk + pi_m) - log G(pi_m))]
    + sum_j [log G(sum alpha) - log G(N_j + sum alpha) + sum_k (log G(N_kj + alpha_k) - log G(alpha_k))].
    The Gibbs sampler climbs it on average; restarts are compared on it.
    """
    n_topics = n_wk.shape[1]
    ll = 0.0
    for m in range(n_mk.shape[0]):
        block = n_wk[offsets[m]:offsets[m + 1]]
        w = block.shape[0]
        ll += n_topics * (gammaln(w * pi[m]) - w * gammaln(pi[m]))
        ll += float(gammaln(block + pi[m]).sum() - gammaln(n_mk[m] + w * pi[m]).sum())
    a_sum = float(alpha.sum())
    n_docs = n_dk.shape[0]
    ll += n_docs * (gammaln(a_sum) - float(gammaln(alpha).sum()))
    ll += float(gammaln(n_dk + alpha).sum() - gammaln(n_dk.sum(axis=1) + a_sum).sum())
    return float(ll)


def _per_modality(value: Any, n_mod: int, what: str, *, allow_none: bool = False) -> list:
    if value is None and allow_none:
        return [None] * n_mod
    if np.isscalar(value) or value is None:
        return [value] * n_mod
    values = list(value)
    if len(values) != n_mod:
        raise InvalidConfig(f"{what}: {len(values)} values for {n_mod} modalities")
    return values


def infer_theta(tokens: Tokens, n_wk: np.ndarray, n_mk: np.ndarray, alpha: np.ndarray,
                pi: np.ndarray, w_pi: np.ndarray, n_iter: int, rng: np.random.Generator,
                n_burn_in: int | None = None) -> np.ndarray:
    """theta of each object of ``tokens`` with the counts ``n_wk``/``n_mk`` fixed (Eq. 8)."""
    n_topics = n_wk.shape[1]
    theta = np.empty((tokens.n_docs, n_topics))
    if tokens.n_tokens == 0:
        theta[:] = alpha / alpha.sum()
        return theta
    z = rng.integers(n_topics, size=tokens.n_tokens).astype(np.int64)
    u = rng.random((n_iter, tokens.n_tokens))
    burn = n_iter // 2 if n_burn_in is None else n_burn_in
    _kernels.infer_theta(tokens.word, tokens.mod, tokens.doc_ptr, z, u, n_wk, n_mk,
                         alpha, pi, w_pi, burn, theta)
    return theta


# ---------------------------------------------------------------------------
# Shared estimator logic
# ---------------------------------------------------------------------------
class _MultimodalLDABase(BaseEstimator):
    """Inference, recall and persistence common to the MLDA learners.

    A subclass defines ``fit``/``partial_fit`` and leaves, after learning,
    ``n_wk_`` (total features x K counts), ``n_mk_`` (M x K), ``n_features_``,
    ``modality_names_``, ``observed_modalities_`` and ``_offsets``.
    """

    # -- parameters --------------------------------------------------------
    def _check_params(self) -> None:
        check_count("n_components (K)", self.n_components)
        alpha = np.atleast_1d(np.asarray(self.alpha, dtype=np.float64))
        if alpha.size not in (1, self.n_components) or not np.all(np.isfinite(alpha)) or np.any(alpha <= 0):
            raise InvalidConfig(f"alpha must be a positive number (or K of them), got {self.alpha!r}")
        check_count("n_iter", self.n_iter)
        check_count("transform_iter", self.transform_iter)

    def _alpha_vector(self, alpha: Any = None) -> np.ndarray:
        a = np.atleast_1d(np.asarray(self.alpha if alpha is None else alpha, dtype=np.float64))
        return np.ascontiguousarray(np.broadcast_to(a, (self.n_components,)), dtype=np.float64)

    def _prior_vectors(self, n_features: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
        pi = np.asarray(_per_modality(self.pi, len(n_features), "pi"), dtype=np.float64)
        if not np.all(np.isfinite(pi)) or np.any(pi <= 0):
            raise InvalidConfig(f"pi (the feature prior of each modality) must be positive, got {self.pi!r}")
        return pi, pi * np.asarray(n_features, dtype=np.float64)

    def _weights(self, n_mod: int) -> list[float | None]:
        weights = _per_modality(self.weights, n_mod, "weights", allow_none=True)
        for w in weights:
            if w is not None and (not np.isfinite(w) or w < 1):
                raise InvalidConfig(f"weights must be None or >= 1 token per object, got {self.weights!r}")
        return weights

    # -- fitted layout -----------------------------------------------------
    def _check_fitted(self) -> None:
        if not hasattr(self, "n_wk_"):
            raise NotFitted(f"{type(self).__name__} has not been fitted yet: call fit or partial_fit first")

    def _setup_layout(self, arrays: list[np.ndarray], names: list[str]) -> None:
        self._set_layout([a.shape[1] for a in arrays], names)

    def _set_layout(self, n_features: Any, names: Sequence[str]) -> None:
        """Codebook sizes, modality names, and what follows from them (offsets, priors)."""
        self.n_features_ = np.asarray(n_features).astype(np.int64)
        self.modality_names_ = list(names)
        self._offsets = np.concatenate([[0], np.cumsum(self.n_features_)]).astype(np.int64)
        self._pi, self._w_pi = self._prior_vectors(self.n_features_)

    def _check_X(self, X: Any, *, training: bool = False):
        if hasattr(self, "n_features_"):
            return check_multimodal(X, n_features=self.n_features_, names=self.modality_names_,
                                    require_all_present=training)
        return check_multimodal(X, names=self.modality_names, require_all_present=training)

    def _modality_index(self, modality: int | str) -> int:
        names = self.modality_names_
        if isinstance(modality, str):
            if modality not in names:
                raise MissingModality(f"unknown modality {modality!r}; the model has {names}")
            return names.index(modality)
        index = int(modality)
        if not -len(names) <= index < len(names):
            raise MissingModality(f"modality index {modality} out of range for {len(names)} modalities")
        return index % len(names)

    def _rng_for(self, purpose: int) -> np.random.Generator:
        if self.random_state is None:
            return np.random.default_rng()
        if isinstance(self.random_state, np.random.Generator):
            return self.random_state
        return np.random.default_rng([int(self.random_state), purpose])

    def _model_counts(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(n_wk, n_mk, alpha vector) used for inference; PFoMLDA picks its best particle."""
        return self.n_wk_, self.n_mk_, self._alpha_vector()

    # -- learned distributions ---------------------------------------------
    @property
    def beta_(self) -> list[np.ndarray]:
        """beta^m of every modality, each (K, W_m): P(feature | category) (Eq. 5 / Eq. 10)."""
        self._check_fitted()
        return [self._beta(m) for m in range(len(self.n_features_))]

    def feature_counts(self, modality: int | str) -> np.ndarray:
        """How often each feature of ``modality`` is assigned to each category,
        ``(K, W_m)``: the counts that :attr:`beta_` smooths (of the best particle for a
        particle filter)."""
        self._check_fitted()
        m = self._modality_index(modality)
        n_wk, _, _ = self._model_counts()
        return np.asarray(n_wk[self._offsets[m]:self._offsets[m + 1]]).T.copy()

    def _beta(self, m: int) -> np.ndarray:
        n_wk, n_mk, _ = self._model_counts()
        block = n_wk[self._offsets[m]:self._offsets[m + 1]]
        return ((block + self._pi[m]) / (n_mk[m] + self._w_pi[m])).T.copy()

    # -- inference -----------------------------------------------------------
    def transform(self, X: Any, *, ignore: Sequence[int | str] = ()) -> np.ndarray:
        """Category proportions theta of (unseen) objects, with the learned model fixed.

        theta is sampled by Gibbs sweeps over the object's own features only,
        the training counts held fixed (Eq. 8 of the word-learning paper), and
        averaged over the sweeps after burn-in: the integral of Eq. 13.

        Parameters
        ----------
        X : multimodal histograms (see module docstring)
        ignore : modalities (names or indices) whose histograms are not used

        Returns
        -------
        theta : ndarray (n_objects, K), rows sum to 1
        """
        self._check_fitted()
        arrays, _ = self._check_X(X)
        skip = [self._modality_index(m) for m in ignore]
        tokens = tokenize(arrays, self._offsets, self._weights(len(arrays)), skip=skip)
        if skip:
            counts = np.diff(tokens.doc_ptr)
            empty = np.flatnonzero(counts == 0)
            if empty.size:
                raise MissingModality(f"object(s) {empty[:10].tolist()} have nothing observed "
                                      f"once {[self.modality_names_[m] for m in skip]} is left out")
        n_wk, n_mk, alpha = self._model_counts()
        return infer_theta(tokens, n_wk, n_mk, alpha, self._pi, self._w_pi,
                           self.transform_iter, self._rng_for(1))

    def predict_proba(self, X: Any) -> np.ndarray:
        """P(z | w_obs) for every category (Eq. 13 before the argmax)."""
        return self.transform(X)

    def predict(self, X: Any) -> np.ndarray:
        """The most probable category of each object (Eq. 13)."""
        return np.argmax(self.transform(X), axis=1)

    def recall(self, X: Any, modality: int | str = -1) -> np.ndarray:
        """P(feature of ``modality`` | the other, observed modalities) (Eq. 14).

        The histograms of ``modality`` in ``X`` (if any) are ignored, theta is
        inferred from the rest, and the result is sum_k theta_k beta^m_{wk}.

        Raises
        ------
        MissingModality
            The modality was never observed during training (nothing was
            learned about it), or an object has nothing else observed.
        """
        self._check_fitted()
        m = self._modality_index(modality)
        if not self.observed_modalities_[m]:
            raise MissingModality(f"modality {self.modality_names_[m]!r} was never observed "
                                  "during training; it cannot be recalled")
        theta = self.transform(X, ignore=[m])
        return theta @ self._beta(m)

    # -- persistence ---------------------------------------------------------
    _REQUIRED_STATE: tuple[str, ...] = ("n_wk_", "n_mk_", "n_features_", "observed_modalities_")
    _STATE_ARRAYS: tuple[str, ...] = ("n_wk_", "n_mk_", "n_features_", "observed_modalities_", "theta_")

    def get_state(self) -> dict[str, np.ndarray]:
        """The learned model as a mapping of named arrays (for the Perceptual Memory).

        ``params`` holds the constructor parameters and modality names as UTF-8
        JSON bytes; every other entry is a learned array.
        """
        self._check_fitted()
        params = {k: v for k, v in self.get_params(deep=False).items()
                  if not isinstance(v, np.random.Generator)}
        meta = {"class": type(self).__name__, "params": _jsonable(params),
                "modality_names": self.modality_names_}
        meta.update(self._extra_meta())
        state = {"params": np.frombuffer(json.dumps(meta).encode("utf-8"), dtype=np.uint8).copy()}
        for name in self._STATE_ARRAYS:
            if hasattr(self, name):
                state[name.rstrip("_")] = np.asarray(getattr(self, name)).copy()
        return state

    def set_state(self, state: Mapping[str, np.ndarray]):
        """Restore a model written by :meth:`get_state`; returns ``self``."""
        if "params" not in state:
            raise InvalidInput("model state has no 'params' entry")
        try:
            meta = json.loads(bytes(np.asarray(state["params"], dtype=np.uint8)).decode("utf-8"))
        except (ValueError, UnicodeDecodeError) as exc:
            raise InvalidInput(f"model state 'params' is not valid JSON: {exc}") from exc
        if meta.get("class") != type(self).__name__:
            raise InvalidInput(f"model state is of a {meta.get('class')}, not a {type(self).__name__}")
        params = meta["params"]
        for key in ("weights", "pi", "alpha", "modality_names"):
            if isinstance(params.get(key), list):
                params[key] = tuple(params[key])
        self.set_params(**params)
        for name in self._STATE_ARRAYS:
            key = name.rstrip("_")
            if key in state:
                setattr(self, name, np.array(state[key]))
        missing = [n for n in self._REQUIRED_STATE if not hasattr(self, n)]
        if missing:
            raise InvalidInput(f"model state lacks {missing}")
        self.observed_modalities_ = self.observed_modalities_.astype(bool)
        self._set_layout(self.n_features_, meta["modality_names"])
        self._restore_meta(meta)
        return self

    def _extra_meta(self) -> dict:
        return {}

    def _restore_meta(self, meta: dict) -> None:
        pass


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


# ---------------------------------------------------------------------------
# Batch MLDA
# ---------------------------------------------------------------------------
class MLDA(_MultimodalLDABase):
    """Batch multimodal LDA by collapsed Gibbs sampling (Eq. 2-6 of the online MLDA paper).

    Parameters
    ----------
    n_components : int
        K, the number of categories (11 in the paper's experiments).
    alpha : float or sequence of K floats
        Dirichlet prior of theta.
    pi : float or sequence of M floats
        Dirichlet prior of each modality's beta^m (pi^m in the paper).
    weights : None, float or sequence of M (float or None)
        Per-modality weight: the number of tokens every object contributes in
        that modality (its histogram is rescaled to this sum). ``None`` uses
        the counts as they are (rounded to whole tokens).
    n_iter : int
        Gibbs sweeps of ``fit`` (and of each ``partial_fit``).
    transform_iter : int
        Gibbs sweeps when inferring theta of unseen objects; the second half
        is averaged.
    n_init : int
        Independent restarts of ``fit`` from different random assignments; the
        one with the highest final joint log-likelihood (:func:`joint_log_likelihood`)
        is kept, as the lab's MLDA program and scikit-learn's k-means do.
    modality_names : sequence of str, optional
        Names of the modalities, for mapping input and messages.
    random_state : int, Generator or None
        Seed; the same seed and data give the same assignments.

    Attributes
    ----------
    log_likelihoods_ : ndarray (n_init, n_iter)
        Joint log-likelihood after every sweep of every restart of ``fit``.
    log_likelihood_ : float
        The kept restart's final joint log-likelihood.
    best_init_ : int
        Index of the kept restart.
    theta_ : ndarray (n_objects, K)
        Category proportions of the training objects (Eq. 6).
    labels_ : ndarray (n_objects,)
        argmax of ``theta_``.
    beta_ : list of ndarray (K, W_m)
        Feature distributions per modality (Eq. 5).
    n_wk_, n_mk_ : ndarray
        The converged counts N_mwk (all modalities stacked) and N_mk.
    z_ : ndarray (n_tokens,)
        Final category of every training token.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> a = np.vstack([rng.multinomial(40, [.45, .45, .05, .05], 6),
    ...                rng.multinomial(40, [.05, .05, .45, .45], 6)])
    >>> model = MLDA(n_components=2, n_iter=50, random_state=0).fit([a, a[:, ::-1]])
    >>> len(set(model.labels_[:6])), len(set(model.labels_[6:])), bool(model.labels_[0] != model.labels_[6])
    (1, 1, True)
    """

    def __init__(self, n_components: int = 10, *, alpha: float | Sequence[float] = 1.0,
                 pi: float | Sequence[float] = 1.0, weights: Any = None, n_iter: int = 100,
                 transform_iter: int = 50, n_init: int = 1,
                 modality_names: Sequence[str] | None = None,
                 random_state: int | np.random.Generator | None = None):
        self.n_components = n_components
        self.alpha = alpha
        self.pi = pi
        self.weights = weights
        self.n_iter = n_iter
        self.transform_iter = transform_iter
        self.n_init = n_init
        self.modality_names = modality_names
        self.random_state = random_state

    _STATE_ARRAYS = ("n_wk_", "n_mk_", "n_features_", "observed_modalities_", "theta_",
                     "z_", "_word", "_mod", "_doc", "_n_dk")

    def fit(self, X: Any, y: Any = None):
        """Learn the categories of all objects in ``X`` at once (y is ignored).

        Runs ``n_init`` restarts of ``n_iter`` sweeps and keeps the one with
        the highest joint log-likelihood.

        Raises
        ------
        ModalityError
            A modality has no count for any object (nothing could be learned
            about it: leave it out), or the input is malformed.
        InvalidConfig
            K larger than the number of objects.
        """
        self._check_params()
        check_count("n_init", self.n_init)
        for name in ("n_wk_", "n_mk_", "n_features_", "n_iter_"):
            if hasattr(self, name):
                delattr(self, name)
        arrays, names = self._check_X(X, training=True)
        empty = [names[m] for m, a in enumerate(arrays) if not a.any()]
        if empty:
            raise ModalityError(f"modality {empty} has no count for any object; nothing can be "
                                "learned about it: leave it out of X")
        n_objects = arrays[0].shape[0]
        if self.n_components > n_objects:
            raise InvalidConfig(f"n_components (K) = {self.n_components} is larger than the number "
                                f"of objects ({n_objects}): some categories could hold no object")
        self._setup_layout(arrays, names)
        self._rng = self._rng_for(0)
        tokens = tokenize(arrays, self._offsets, self._weights(len(arrays)))
        self.observed_modalities_ = np.array([a.sum() > 0 for a in arrays])
        self._word, self._mod, self._doc = tokens.word, tokens.mod, tokens.doc
        best = None
        curves = []
        for restart in range(self.n_init):
            z = self._rng.integers(self.n_components, size=tokens.n_tokens).astype(np.int64)
            n_dk, n_wk, n_mk = _kernels.count_assignments(
                tokens.word, tokens.mod, tokens.doc, z, tokens.n_docs, int(self._offsets[-1]),
                len(arrays), self.n_components)
            self.z_, self._n_dk, self.n_wk_, self.n_mk_ = z, n_dk, n_wk, n_mk
            self.n_iter_ = 0
            curves.append(self._run_sweeps(self.n_iter))
            if best is None or curves[-1][-1] > best[0]:
                best = (curves[-1][-1], restart, self.z_, self._n_dk, self.n_wk_, self.n_mk_)
        self.log_likelihood_, self.best_init_, self.z_, self._n_dk, self.n_wk_, self.n_mk_ = best
        self.log_likelihoods_ = np.array(curves)
        self.n_iter_ = self.n_iter
        self._update_theta()
        return self

    def partial_fit(self, X: Any, y: Any = None):
        """Add objects and resample all of them, warm-started from the current assignment.

        This is the batch learner's way of taking new data (Sect. 4.2: every
        object is sampled again each time), kept for comparison with
        :class:`~graspling.concepts.online_mlda.OnlineMLDA`, which does not keep the data.
        """
        if not hasattr(self, "n_wk_"):
            return self.fit(X)
        self._check_params()
        arrays, _ = self._check_X(X, training=True)
        if not hasattr(self, "_rng"):
            self._rng = self._rng_for(0)
        tokens = tokenize(arrays, self._offsets, self._weights(len(arrays)))
        n_old = self._n_dk.shape[0]
        z = self._rng.integers(self.n_components, size=tokens.n_tokens).astype(np.int64)
        doc = tokens.doc + n_old
        new_dk = np.zeros((tokens.n_docs, self.n_components))
        np.add.at(new_dk, (tokens.doc, z), 1.0)
        np.add.at(self.n_wk_, (tokens.word, z), 1.0)
        np.add.at(self.n_mk_, (tokens.mod, z), 1.0)
        self._word = np.concatenate([self._word, tokens.word])
        self._mod = np.concatenate([self._mod, tokens.mod])
        self._doc = np.concatenate([self._doc, doc])
        self.z_ = np.concatenate([self.z_, z])
        self._n_dk = np.vstack([self._n_dk, new_dk])
        self.observed_modalities_ = self.observed_modalities_ | np.array([a.sum() > 0 for a in arrays])
        curve = self._run_sweeps(self.n_iter)
        self.log_likelihood_ = float(curve[-1])
        return self

    def _run_sweeps(self, n_sweeps: int, chunk: int = 20) -> np.ndarray:
        """``n_sweeps`` sweeps over all tokens; returns the joint log-likelihood after each."""
        alpha = self._alpha_vector()
        done = 0
        n_tokens = self._word.shape[0]
        curve = np.empty(n_sweeps)
        while done < n_sweeps:
            step = min(chunk, n_sweeps - done)
            # single-precision uniforms: half the cost of drawing them, and 2^-24 is far
            # below any category probability that matters when choosing among K
            u = self._rng.random((step, n_tokens), dtype=np.float32)
            for s in range(step):
                _kernels.gibbs_sweeps(self._word, self._mod, self._doc, self.z_, u[s:s + 1], self._n_dk,
                                      self.n_wk_, self.n_mk_, alpha, self._pi, self._w_pi)
                curve[done + s] = _kernels.joint_log_likelihood(self._n_dk, self.n_wk_, self.n_mk_, alpha,
                                                                self._pi, self._offsets)
            done += step
        self.n_iter_ = getattr(self, "n_iter_", 0) + n_sweeps
        self._update_theta()
        log.debug("MLDA: %d sweeps over %d tokens of %d objects", n_sweeps, n_tokens, self._n_dk.shape[0])
        return curve

    def _update_theta(self) -> None:
        alpha = self._alpha_vector()
        # Eq. 6: theta_kj = (N_kj + alpha) / (N_j + K alpha)
        self.theta_ = (self._n_dk + alpha) / (self._n_dk.sum(axis=1, keepdims=True) + alpha.sum())
        self.labels_ = np.argmax(self.theta_, axis=1)

    def _restore_meta(self, meta: dict) -> None:
        if hasattr(self, "_n_dk"):
            for name in ("_word", "_mod", "_doc", "z_"):
                setattr(self, name, getattr(self, name).astype(np.int64))
            self._n_dk = self._n_dk.astype(np.float64)
            self._update_theta()
