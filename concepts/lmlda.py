"""Labelled multi-cue LDA (LM-LDA): two cues in one topic space, and a class label.

The model of the contextual-modelling paper (Sect. III, Eq. 1-5). Every document
(an object view) has a category label and two bags of symbols: *words* (the
visual words of the view) and *terms* (grasp terms: which grasps succeeded on
it). Both cues draw their topics from the document's one topic proportion
theta, so the correlations between appearance and grasps are carried by the
topics. Training uses both cues where they are known; afterwards a document can
be

* classified from both cues or from one: its theta is inferred with the
  learned topic-word (beta, Eq. 4) and topic-term (eta, Eq. 5) distributions
  fixed, and the label with the highest likelihood of that topic assignment
  under the class's topic proportion theta_c (Eq. 3) wins;
* completed: the missing cue is generated from theta (``predict_terms``: the
  most probable grasp terms of an object seen only).

The collapsed Gibbs updates of Eq. 1-2 are those of multimodal LDA with two
modalities, so the sampling runs on :class:`~graspling.concepts.MLDA`'s
compiled kernels (``topic_model_``); this class adds the label (Eq. 3),
classification and generation. The paper's settings are the defaults:
K = 25, alpha = 0.5, pi = kappa = 0.1.

Examples
--------
>>> import numpy as np
>>> rng = np.random.default_rng(0)
>>> words = np.vstack([rng.multinomial(60, p, 8) for p in
...                    ([.4, .4, .1, .1, 0, 0], [0, 0, .1, .1, .4, .4])])
>>> terms = np.vstack([rng.multinomial(6, p, 8) for p in ([.9, .1, 0], [0, .1, .9])])
>>> model = LMLDA(n_topics=4, n_iter=100, random_state=0).fit(words, ["mug"] * 8 + ["box"] * 8,
...                                                           terms=terms)
>>> model.predict(words[[0, 15]]).tolist()
['mug', 'box']
>>> model.predict_terms(words[[0, 15]]).argmax(axis=1).tolist()
[0, 2]
"""

from __future__ import annotations

import json
from typing import Mapping

import numpy as np
from scipy.special import logsumexp
from sklearn.base import BaseEstimator, ClassifierMixin

from graspling.config import require_positive
from graspling.errors import EmptyView, InvalidConfig, InvalidInput, UnknownCategory, UnknownTerm

from ._validation import check_count, check_fitted, check_histograms, check_labels
from .mlda import MLDA, MissingModality

__all__ = ["LMLDA"]

_STATE_VERSION = 1
_CUES = ("words", "terms")


class LMLDA(ClassifierMixin, BaseEstimator):
    """Labelled multi-cue LDA (scikit-learn conventions).

    Parameters
    ----------
    n_topics : int
        K, the size of the topic space both cues share (25 in the paper).
    alpha : float
        Dirichlet prior of a document's topic proportion theta (0.5).
    pi, kappa : float
        Dirichlet priors of the topic-word (beta) and topic-term (eta)
        distributions (0.1 each).
    word_weight, term_weight : float or None
        Tokens per document of each cue: a document's histogram is rescaled to
        this many tokens (``None``: its counts as they are, rounded). Balancing
        the cues keeps a few grasp terms from being drowned by hundreds of
        visual words.
    n_iter : int
        Gibbs sweeps of training.
    transform_iter : int
        Gibbs sweeps when inferring theta of a new document (second half averaged).
    random_state : int or None
        Seed: the same seed and data give the same model and answers.

    Attributes
    ----------
    classes_ : ndarray (C,)
        The labels, sorted.
    class_prior_ : ndarray (C,)
        nu, the share of training documents of each class.
    class_topics_ : ndarray (C, K)
        theta_c of Eq. 3: the topic proportion of each class, from the topic
        assignments of its documents' words and terms.
    topic_model_ : MLDA
        The two-cue topic model (beta and eta as ``topic_model_.beta_``).
    n_features_in_, n_terms_ : int
        V (visual-word vocabulary) and R (grasp-term vocabulary).
    """

    def __init__(self, n_topics: int = 25, *, alpha: float = 0.5, pi: float = 0.1,
                 kappa: float = 0.1, word_weight: float | None = None,
                 term_weight: float | None = None, n_iter: int = 200, transform_iter: int = 50,
                 random_state: int | None = None):
        self.n_topics = n_topics
        self.alpha = alpha
        self.pi = pi
        self.kappa = kappa
        self.word_weight = word_weight
        self.term_weight = term_weight
        self.n_iter = n_iter
        self.transform_iter = transform_iter
        self.random_state = random_state

    # -- training --------------------------------------------------------------
    def _check_params(self) -> None:
        check_count("n_topics", self.n_topics)
        check_count("n_iter", self.n_iter)
        check_count("transform_iter", self.transform_iter)
        require_positive("LMLDA", alpha=self.alpha, pi=self.pi, kappa=self.kappa,
                         **{name: getattr(self, name) for name in ("word_weight", "term_weight")
                            if getattr(self, name) is not None})
        if isinstance(self.random_state, np.random.Generator):
            raise InvalidConfig("LMLDA takes an integer random_state (its answers must be "
                                "reproducible from the saved model), not a Generator")

    def _topic_model(self, with_terms: bool) -> MLDA:
        n = 2 if with_terms else 1
        return MLDA(n_components=self.n_topics, alpha=self.alpha, pi=(self.pi, self.kappa)[:n],
                    weights=(self.word_weight, self.term_weight)[:n], n_iter=self.n_iter,
                    transform_iter=self.transform_iter, modality_names=_CUES[:n],
                    random_state=self.random_state)

    @property
    def has_terms_(self) -> bool:
        """Whether the model was trained with grasp terms (else: appearance only)."""
        check_fitted(self, "topic_model_")
        return len(self.topic_model_.n_features_) == 2

    def fit(self, X, y, terms=None):
        """Learn topics from both cues and the classes' topic proportions.

        Parameters
        ----------
        X : array (n_docs, V)
            Visual-word counts of each document.
        y : array (n_docs,)
            Class label of each document.
        terms : array (n_docs, R) or None
            Grasp-term counts of each document; a row of zeros (or ``None`` for
            all) is a document whose grasps are not known. Without any terms the
            model is the appearance-only baseline.
        """
        self._check_params()
        X = check_histograms(X, owner="LMLDA")
        labels = check_labels(y, X.shape[0], owner="LMLDA")
        T = None if terms is None else self._check_terms(terms, X.shape[0], n_terms=None)
        if T is not None and not T.any():
            raise InvalidInput("LMLDA: every row of terms is zero; pass terms=None to train "
                               "on appearance only")
        observed = X.sum(axis=1) + (0.0 if T is None else T.sum(axis=1))
        empty = np.flatnonzero(observed == 0)
        if empty.size:
            raise InvalidInput(f"LMLDA: document(s) {empty[:10].tolist()} have neither words "
                               "nor terms")
        if self.n_topics > X.shape[0]:
            raise InvalidConfig(f"LMLDA: n_topics = {self.n_topics} is larger than the number of "
                                f"training documents ({X.shape[0]}); use at most that many topics")
        self.classes_, index = np.unique(labels, return_inverse=True)
        self.n_features_in_ = X.shape[1]
        self.n_terms_ = 0 if T is None else T.shape[1]
        self.topic_model_ = self._topic_model(T is not None).fit([X] if T is None else [X, T])
        theta = self.topic_model_.theta_
        counts = np.bincount(index, minlength=len(self.classes_)).astype(np.float64)
        self.class_prior_ = counts / counts.sum()
        profile = np.zeros((len(self.classes_), self.n_topics))
        np.add.at(profile, index, theta)
        self.class_topics_ = profile / counts[:, None]
        return self

    def _check_terms(self, terms, n_docs: int, n_terms: int | None) -> np.ndarray:
        if terms is None:
            return np.zeros((n_docs, n_terms))
        T = check_histograms(terms, owner="LMLDA (terms)")
        if n_terms is not None and T.shape[1] != n_terms:
            # a bag over another vocabulary: its columns are not this model's terms
            raise UnknownTerm(f"LMLDA: bags of {T.shape[1]} grasp terms, but the model's term "
                              f"vocabulary has {n_terms}")
        if T.shape[0] != n_docs:
            raise InvalidInput(f"LMLDA: {T.shape[0]} rows of terms for {n_docs} documents")
        return T

    # -- inference -------------------------------------------------------------
    def transform(self, X, terms=None) -> np.ndarray:
        """theta of new documents from their words, their terms, or both.

        ``X`` may be ``None`` (terms only) and ``terms`` may be ``None``
        (appearance only); a document needs something observed in what is given.

        Raises
        ------
        EmptyView
            A view with nothing observed in the cues given (no visual words when
            classifying from appearance).
        UnknownTerm
            Bags of terms over another vocabulary than the model's.
        MissingModality
            Terms only, to a model trained on appearance alone.
        """
        check_fitted(self, "topic_model_")
        if X is None and terms is None:
            raise InvalidInput("LMLDA: give words, terms or both")
        n_docs = (np.shape(X)[0] if X is not None else np.shape(terms)[0])
        if X is None:
            W = np.zeros((n_docs, self.n_features_in_))
        else:
            W = check_histograms(X, n_features=self.n_features_in_, owner="LMLDA")
        if not self.has_terms_:
            if X is None:
                raise MissingModality("LMLDA was trained on appearance only: it needs words")
            self._check_observed(W.sum(axis=1), words=True, terms=False)
            return self.topic_model_.transform([W])
        T = self._check_terms(terms, W.shape[0], self.n_terms_)
        self._check_observed(W.sum(axis=1) + T.sum(axis=1), words=X is not None,
                             terms=terms is not None)
        ignore = [c for c, given in zip(_CUES, (X is not None, terms is not None)) if not given]
        return self.topic_model_.transform([W, T], ignore=ignore)

    @staticmethod
    def _check_observed(n_observed: np.ndarray, *, words: bool, terms: bool) -> None:
        # theta of a view with nothing observed is the prior: a class and grasps
        # "inferred" from it would be the training set's averages, not an answer
        empty = np.flatnonzero(n_observed == 0)
        if empty.size:
            what = " and ".join(n for n, given in (("visual words", words), ("grasp terms", terms))
                                if given)
            raise EmptyView(f"LMLDA: view(s) {empty[:10].tolist()} have no {what}")

    def _log_likelihood(self, theta: np.ndarray, n_tokens: np.ndarray) -> np.ndarray:
        # log p(c) + sum_k n_dk log theta_ck with n_dk = theta_dk * N_d (the expected
        # topic counts of the document's observed tokens)
        log_profile = np.log(self.class_topics_)
        return np.log(self.class_prior_)[None, :] + n_tokens[:, None] * (theta @ log_profile.T)

    def _tokens(self, X, terms) -> np.ndarray:
        n = np.zeros(np.shape(X)[0] if X is not None else np.shape(terms)[0])
        for data, weight in ((X, self.word_weight), (terms, self.term_weight)):
            if data is not None:
                sums = np.asarray(data, dtype=np.float64).sum(axis=1)
                n += np.where(sums > 0, weight, 0.0) if weight is not None else np.rint(sums)
        return np.maximum(n, 1.0)

    def predict_log_proba(self, X, terms=None) -> np.ndarray:
        """log P(c | observed cues), columns in the order of ``classes_``."""
        theta = self.transform(X, terms)
        scores = self._log_likelihood(theta, self._tokens(X, terms))
        return scores - logsumexp(scores, axis=1, keepdims=True)

    def predict_proba(self, X, terms=None) -> np.ndarray:
        """P(c | observed cues), columns in the order of ``classes_``."""
        return np.exp(self.predict_log_proba(X, terms))

    def predict(self, X, terms=None) -> np.ndarray:
        """The most probable class of each document from the cues given."""
        return self.classes_[np.argmax(self.predict_log_proba(X, terms), axis=1)]

    def predict_terms(self, X) -> np.ndarray:
        """The missing cue: P(term | words) = sum_k theta_k eta_k, one row per document."""
        if not self.has_terms_:
            raise MissingModality("LMLDA was trained without terms: it cannot generate them")
        theta = self.transform(X, None)
        return theta @ self.topic_model_.beta_[1]

    def class_terms(self, category) -> np.ndarray:
        """P(term | class) = sum_k theta_ck eta_k: the grasps of a class (Sect. IV-B: the
        category inferred first, its most probable grasps then predicted).

        Raises
        ------
        UnknownCategory
            ``category`` was not among the training labels.
        """
        if not self.has_terms_:
            raise MissingModality("LMLDA was trained without terms: it cannot generate them")
        match = np.flatnonzero(self.classes_ == np.asarray(category, dtype=self.classes_.dtype))
        if not match.size or str(self.classes_[match[0]]) != str(category):
            raise UnknownCategory(f"LMLDA: class {category!r} was never seen in training "
                                  f"(known: {self.classes_.tolist()})")
        return self.class_topics_[match[0]] @ self.topic_model_.beta_[1]

    def top_terms(self, X, n: int = 5) -> list[list[tuple[int, float]]]:
        """The ``n`` most probable terms of each document, as (term index, probability)."""
        check_count("n", n)
        proba = self.predict_terms(X)
        order = np.argsort(-proba, axis=1, kind="stable")[:, :n]
        return [[(int(t), float(p[t])) for t in row] for row, p in zip(order, proba)]

    # -- persistence -----------------------------------------------------------
    def get_state(self) -> dict[str, np.ndarray]:
        """The learned model as named arrays (for the Perceptual Memory)."""
        check_fitted(self, "topic_model_")
        meta = {"class": type(self).__name__, "state_version": _STATE_VERSION,
                "params": {k: v for k, v in self.get_params().items()},
                "classes": self.classes_.tolist(),
                "label_kind": "str" if self.classes_.dtype.kind in "US" else "int"}
        state = {"meta": np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8).copy(),
                 "class_prior": self.class_prior_.copy(),
                 "class_topics": self.class_topics_.copy()}
        state.update({f"topic_{k}": v for k, v in self.topic_model_.get_state().items()})
        return state

    @classmethod
    def from_state(cls, state: Mapping[str, np.ndarray]) -> "LMLDA":
        """Rebuild a model from :meth:`get_state`'s mapping."""
        try:
            meta = json.loads(bytes(np.asarray(state["meta"], dtype=np.uint8)).decode())
            if meta["class"] != cls.__name__ or int(meta["state_version"]) != _STATE_VERSION:
                raise InvalidInput(f"model state is a {meta['class']} v{meta['state_version']}, "
                                   f"not an {cls.__name__} v{_STATE_VERSION}")
            model = cls(**meta["params"])
            kind = str if meta["label_kind"] == "str" else int
            model.classes_ = np.array([kind(c) for c in meta["classes"]])
            model.class_prior_ = np.asarray(state["class_prior"], dtype=np.float64)
            model.class_topics_ = np.asarray(state["class_topics"], dtype=np.float64)
            topic_state = {k[len("topic_"):]: v for k, v in state.items() if k.startswith("topic_")}
            model.topic_model_ = MLDA().set_state(topic_state)
        except (KeyError, ValueError, TypeError, UnicodeDecodeError) as exc:
            raise InvalidInput(f"not an LMLDA model state: {exc}") from exc
        model.n_features_in_ = int(model.topic_model_.n_features_[0])
        features = model.topic_model_.n_features_
        model.n_terms_ = int(features[1]) if len(features) == 2 else 0
        return model

    def save(self, memory, name: str = "lmlda") -> None:
        """Store the model in a :class:`graspling.memory.PerceptualMemory` (one synced batch)."""
        memory.save_model(name, self.get_state(), schema=_STATE_VERSION)

    @classmethod
    def load(cls, memory, name: str = "lmlda") -> "LMLDA":
        """The model saved under ``name`` in a :class:`graspling.memory.PerceptualMemory`."""
        return cls.from_state(memory.load_model(name, schema=_STATE_VERSION))
