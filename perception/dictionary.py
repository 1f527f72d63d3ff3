"""k-means codebooks: the visual-word dictionary (Sect. 4 of the Naive Bayes paper) and
the codebooks of the other senses.

:class:`KMeansCodebook` clusters a pool of feature vectors with scikit-learn's
``KMeans``; the ``N`` cluster centres are the words, and a set of features
(one view's spin images, one shake's MFCC frames, one grasp's taxel fits) is
the histogram of its features' nearest words. :class:`VisualWordDictionary`
is that codebook over spin images (N = 90 in the paper); the auditory (50
words) and haptic (15 words) codebooks of the multimodal learners are the same
class with ``standardize=True``, because their feature dimensions have
different units."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np

from graspling.errors import DictionaryError, InvalidInput, NotFitted
from . import _kernels

log = logging.getLogger(__name__)

FORMAT_VERSION = 1


def _check_features(features, n_features: int | None = None, name: str = "spin images") -> np.ndarray:
    array = np.asarray(features)
    if array.dtype == object or not np.issubdtype(array.dtype, np.number):
        raise InvalidInput(f"{name} must be numeric, got dtype {array.dtype}")
    array = np.asarray(array, dtype=np.float64)
    if array.ndim != 2:
        raise InvalidInput(f"{name} must be a 2D array (M, D), got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise InvalidInput(f"{name} contain NaN or inf")
    if n_features is not None and array.shape[1] != n_features:
        raise DictionaryError(f"{name} have {array.shape[1]} bins, the dictionary's words "
                              f"{n_features}")
    return array


def _nearest_words_numpy(features: np.ndarray, words: np.ndarray) -> np.ndarray:
    """Plain NumPy nearest word (the reference of ``_kernels.nearest_words``)."""
    dist = ((features[:, None, :] - words[None, :, :]) ** 2).sum(axis=2)
    return np.argmin(dist, axis=1).astype(np.int64)


class KMeansCodebook:
    """A k-means codebook of feature vectors (scikit-learn ``KMeans``).

    Parameters
    ----------
    n_words : int
        Number of words (cluster centres).
    random_state : int
        Seeds k-means++ initialisation, so that one pool always gives one codebook.
    n_init : int
        k-means restarts; the best inertia is kept.
    max_iter : int
    standardize : bool
        Scale every feature dimension to zero mean and unit variance over the
        pool before clustering (and every feature the same way afterwards):
        for features whose dimensions have different units (MFCCs, the
        arctan fit's a and b). Spin images are used as they are.

    Attributes
    ----------
    words_ : (n_words, D) array
        The words (cluster centres, in the standardised space when ``standardize``).
    mean_, scale_ : (D,) arrays
        The standardisation (0 and 1 when ``standardize`` is False).
    inertia_ : float

    Examples
    --------
    >>> import numpy as np
    >>> pool = np.random.default_rng(0).normal(size=(60, 13)) * np.arange(1, 14)
    >>> book = KMeansCodebook(n_words=4, random_state=0, standardize=True).fit(pool)
    >>> h = book.transform(pool[:7])
    >>> h.shape, float(h.sum())
    ((4,), 7.0)
    """

    _kind = "codebook"
    _feature_name = "features"

    def __init__(self, n_words: int = 50, *, random_state: int = 0, n_init: int = 4,
                 max_iter: int = 300, standardize: bool = False):
        self.n_words = n_words
        self.random_state = random_state
        self.n_init = n_init
        self.max_iter = max_iter
        self.standardize = standardize

    # -- scikit-learn style parameters -------------------------------------
    def get_params(self, deep: bool = True) -> dict:
        return {"n_words": self.n_words, "random_state": self.random_state, "n_init": self.n_init,
                "max_iter": self.max_iter, "standardize": self.standardize}

    def set_params(self, **params):
        for key, value in params.items():
            if key not in self.get_params():
                raise InvalidInput(f"{type(self).__name__} has no parameter {key!r}")
            setattr(self, key, value)
        return self

    def _seed(self) -> int:
        return int(self.random_state)

    def _check_params(self) -> None:
        for name in ("n_words", "n_init", "max_iter"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise InvalidInput(f"{type(self).__name__}.{name} must be a positive int, got {value!r}")

    @property
    def is_fitted(self) -> bool:
        return hasattr(self, "words_")

    def _require_fitted(self) -> None:
        if not self.is_fitted:
            raise NotFitted(f"{type(self).__name__} is not fitted; call fit(pool) or load(path)")

    # -- learning ----------------------------------------------------------
    def fit(self, pool):
        """Cluster a pool of feature vectors ``(M, D)`` into ``n_words`` words.

        Raises
        ------
        DictionaryError
            Fewer distinct feature vectors than words.
        InvalidInput
            Not a finite numeric 2-D array.
        """
        from sklearn.cluster import KMeans

        self._check_params()
        pool = _check_features(pool, name=f"{self._feature_name} pool")
        distinct = len(np.unique(pool, axis=0))
        if distinct < self.n_words:
            raise DictionaryError(f"pool has {distinct} distinct {self._feature_name}, fewer than "
                                  f"n_words={self.n_words}")
        if self.standardize:
            mean, scale = pool.mean(axis=0), pool.std(axis=0)
            scale[scale == 0] = 1.0
        else:
            mean, scale = np.zeros(pool.shape[1]), np.ones(pool.shape[1])
        kmeans = KMeans(n_clusters=int(self.n_words), random_state=self._seed(),
                        n_init=int(self.n_init), max_iter=int(self.max_iter))
        kmeans.fit((pool - mean) / scale)
        self.words_ = kmeans.cluster_centers_.astype(np.float64)
        self.mean_, self.scale_ = mean, scale
        self.inertia_ = float(kmeans.inertia_)
        self.n_features_in_ = pool.shape[1]
        self.pool_size_ = len(pool)
        log.info("%s: %d words from %d %s (inertia %.4g)", self._kind, self.n_words,
                 len(pool), self._feature_name, self.inertia_)
        return self

    # -- use ---------------------------------------------------------------
    def predict(self, features) -> np.ndarray:
        """Index of the nearest word (Euclidean, after the standardisation) of each feature."""
        self._require_fitted()
        features = _check_features(features, self.n_features_in_, name=self._feature_name)
        if len(features) == 0:
            return np.zeros(0, dtype=np.int64)
        if self.standardize:
            features = (features - self.mean_) / self.scale_
        return _kernels.nearest_words(np.ascontiguousarray(features), np.ascontiguousarray(self.words_))

    def transform(self, features) -> np.ndarray:
        """The histogram ``h = [h_1 .. h_N]``: how many of the features have each word as
        their nearest (Sect. 5). Float counts, length ``n_words``; zeros for no features."""
        words = self.predict(features)
        return np.bincount(words, minlength=self.words_.shape[0]).astype(np.float64)

    # -- persistence -------------------------------------------------------
    def get_state(self) -> dict:
        """The fitted codebook as named arrays and numbers (for the Perceptual Memory)."""
        self._require_fitted()
        return {"class": type(self).__name__, "params": self.get_params(), "words": self.words_,
                "mean": self.mean_, "scale": self.scale_, "inertia": self.inertia_,
                "pool_size": self.pool_size_, "n_features": self.n_features_in_}

    @classmethod
    def from_state(cls, state) -> "KMeansCodebook":
        """The codebook of a :meth:`get_state` mapping.

        Raises
        ------
        DictionaryError
            The state is of another class, lacks a field or does not fit together.
        """
        try:
            if state["class"] != cls.__name__:
                raise DictionaryError(f"codebook state is of a {state['class']}, not a {cls.__name__}")
            book = cls(**state["params"])
            book.words_ = np.asarray(state["words"], dtype=np.float64)
            book.mean_ = np.asarray(state["mean"], dtype=np.float64)
            book.scale_ = np.asarray(state["scale"], dtype=np.float64)
            book.inertia_ = float(state["inertia"])
            book.pool_size_ = int(state["pool_size"])
            book.n_features_in_ = int(state["n_features"])
        except (KeyError, TypeError) as exc:
            raise DictionaryError(f"codebook state lacks or mistypes {exc}") from exc
        d = book.n_features_in_
        if book.words_.ndim != 2 or book.words_.shape != (book.n_words, d) or \
                book.mean_.shape != (d,) or book.scale_.shape != (d,):
            raise DictionaryError(f"codebook state: words {book.words_.shape}, standardisation "
                                  f"{book.mean_.shape} do not fit n_words={book.n_words}, {d} dims")
        return book

    def save(self, path: str | Path) -> Path:
        """Write the words, standardisation and parameters to one ``.npz`` file."""
        self._require_fitted()
        path = Path(path)
        if path.suffix != ".npz":
            path = path.with_suffix(".npz")
        path.parent.mkdir(parents=True, exist_ok=True)
        meta = {"format_version": FORMAT_VERSION, "class": type(self).__name__,
                "params": self.get_params(), "inertia": self.inertia_, "pool_size": self.pool_size_,
                "n_features": self.n_features_in_}
        np.savez(path, words=self.words_, mean=self.mean_, scale=self.scale_,
                 meta=np.array(json.dumps(meta)))
        return path

    @classmethod
    def load(cls, path: str | Path):
        """Read a codebook written by :meth:`save`.

        Raises
        ------
        DictionaryError
            Missing, unreadable or inconsistent file.
        """
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as data:
                words = np.asarray(data["words"], dtype=np.float64)
                meta = json.loads(str(data["meta"]))
                mean = np.asarray(data["mean"], dtype=np.float64) if "mean" in data.files else None
                scale = np.asarray(data["scale"], dtype=np.float64) if "scale" in data.files else None
        except (OSError, KeyError, ValueError) as exc:
            raise DictionaryError(f"cannot read {cls._kind} {path}: {exc}") from exc
        if meta.get("format_version") != FORMAT_VERSION:
            raise DictionaryError(f"{path}: unknown {cls._kind} format {meta.get('format_version')!r}")
        params = meta["params"]
        if words.ndim != 2 or words.shape[0] != params["n_words"] or words.shape[1] != meta["n_features"]:
            raise DictionaryError(f"{path}: words of shape {words.shape} do not match "
                                  f"n_words={params['n_words']}, n_features={meta['n_features']}")
        book = cls(**params)
        book.words_ = words
        d = words.shape[1]
        book.mean_ = np.zeros(d) if mean is None else mean
        book.scale_ = np.ones(d) if scale is None else scale
        if book.mean_.shape != (d,) or book.scale_.shape != (d,):
            raise DictionaryError(f"{path}: standardisation does not match {d} feature dimensions")
        book.inertia_ = float(meta["inertia"])
        book.pool_size_ = int(meta["pool_size"])
        book.n_features_in_ = int(meta["n_features"])
        return book

    def __repr__(self) -> str:
        state = "fitted" if self.is_fitted else "unfitted"
        return f"{type(self).__name__}(n_words={self.n_words}, {state})"


class VisualWordDictionary(KMeansCodebook):
    """k-means visual words over spin images: a :class:`KMeansCodebook` without standardisation.

    Parameters
    ----------
    n_words : int
        Dictionary size N (the paper's best: 90).
    random_state : int
        Seeds k-means++ initialisation, so that one pool always gives one dictionary.
    n_init : int
        k-means restarts; the best inertia is kept.
    max_iter : int

    Attributes
    ----------
    words_ : (n_words, D) array
        The visual words (cluster centres), after :meth:`fit`.
    inertia_ : float

    Examples
    --------
    >>> import numpy as np
    >>> pool = np.random.default_rng(0).random((200, 45))
    >>> vocab = VisualWordDictionary(n_words=5, random_state=0).fit(pool)
    >>> h = vocab.transform(pool[:10])
    >>> h.shape, float(h.sum())
    ((5,), 10.0)
    """

    _kind = "dictionary"
    _feature_name = "spin images"

    def __init__(self, n_words: int = 90, random_state: int = 0, n_init: int = 3,
                 max_iter: int = 300):
        super().__init__(n_words, random_state=random_state, n_init=n_init, max_iter=max_iter,
                         standardize=False)

    def get_params(self, deep: bool = True) -> dict:
        return {"n_words": self.n_words, "random_state": self.random_state, "n_init": self.n_init,
                "max_iter": self.max_iter}

    def predict(self, spin_images) -> np.ndarray:
        """Index of the nearest visual word (Euclidean) of each spin image."""
        return super().predict(spin_images)

    def transform(self, spin_images) -> np.ndarray:
        """The view's histogram ``h = [h_1 .. h_N]``: how many of its spin images have
        each word as their nearest (Sect. 5). Float counts, length ``n_words``."""
        return super().transform(spin_images)

    def __repr__(self) -> str:
        state = "fitted" if self.is_fitted else "unfitted"
        return f"VisualWordDictionary(n_words={self.n_words}, random_state={self.random_state}, {state})"
