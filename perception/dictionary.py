"""The visual-word dictionary (Sect. 4 of the Naive Bayes paper): k-means over a pool
of spin images; the ``N`` cluster centres (N = 90) are the visual words ``w_t``, and
an object view is the histogram ``h`` of its spin images' nearest words."""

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


class VisualWordDictionary:
    """k-means visual words over spin images (scikit-learn ``KMeans``).

    Parameters
    ----------
    n_words : int
        Dictionary size N (the paper's best: 90).
    seed : int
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
    >>> vocab = VisualWordDictionary(n_words=5, seed=0).fit(pool)
    >>> h = vocab.transform(pool[:10])
    >>> h.shape, float(h.sum())
    ((5,), 10.0)
    """

    def __init__(self, n_words: int = 90, seed: int = 0, n_init: int = 3, max_iter: int = 300):
        self.n_words = n_words
        self.seed = seed
        self.n_init = n_init
        self.max_iter = max_iter

    # -- scikit-learn style parameters -------------------------------------
    def get_params(self, deep: bool = True) -> dict:
        return {"n_words": self.n_words, "seed": self.seed, "n_init": self.n_init,
                "max_iter": self.max_iter}

    def set_params(self, **params) -> "VisualWordDictionary":
        for key, value in params.items():
            if key not in self.get_params():
                raise InvalidInput(f"VisualWordDictionary has no parameter {key!r}")
            setattr(self, key, value)
        return self

    def _check_params(self) -> None:
        for name in ("n_words", "n_init", "max_iter"):
            value = getattr(self, name)
            if not isinstance(value, (int, np.integer)) or value < 1:
                raise InvalidInput(f"VisualWordDictionary.{name} must be a positive int, got {value!r}")

    @property
    def is_fitted(self) -> bool:
        return hasattr(self, "words_")

    def _require_fitted(self) -> None:
        if not self.is_fitted:
            raise NotFitted("VisualWordDictionary is not fitted; call fit(pool) or load(path)")

    # -- learning ----------------------------------------------------------
    def fit(self, pool) -> "VisualWordDictionary":
        """Cluster a pool of spin images ``(M, D)`` into ``n_words`` visual words.

        Raises
        ------
        DictionaryError
            Fewer distinct spin images than words.
        """
        from sklearn.cluster import KMeans

        self._check_params()
        pool = _check_features(pool, name="spin-image pool")
        distinct = len(np.unique(pool, axis=0))
        if distinct < self.n_words:
            raise DictionaryError(f"pool has {distinct} distinct spin images, fewer than "
                                  f"n_words={self.n_words}")
        kmeans = KMeans(n_clusters=int(self.n_words), random_state=self.seed,
                        n_init=int(self.n_init), max_iter=int(self.max_iter))
        kmeans.fit(pool)
        self.words_ = kmeans.cluster_centers_.astype(np.float64)
        self.inertia_ = float(kmeans.inertia_)
        self.n_features_in_ = pool.shape[1]
        self.pool_size_ = len(pool)
        log.info("dictionary: %d words from %d spin images (inertia %.4g)", self.n_words,
                 len(pool), self.inertia_)
        return self

    # -- use ---------------------------------------------------------------
    def predict(self, spin_images) -> np.ndarray:
        """Index of the nearest visual word (Euclidean) of each spin image."""
        self._require_fitted()
        features = _check_features(spin_images, self.n_features_in_)
        if len(features) == 0:
            return np.zeros(0, dtype=np.int64)
        return _kernels.nearest_words(features, np.ascontiguousarray(self.words_))

    def transform(self, spin_images) -> np.ndarray:
        """The view's histogram ``h = [h_1 .. h_N]``: how many of its spin images have
        each word as their nearest (Sect. 5). Float counts, length ``n_words``."""
        words = self.predict(spin_images)
        return np.bincount(words, minlength=self.words_.shape[0]).astype(np.float64)

    # -- persistence -------------------------------------------------------
    def save(self, path: str | Path) -> Path:
        """Write the words and parameters to one ``.npz`` file."""
        self._require_fitted()
        path = Path(path)
        if path.suffix != ".npz":
            path = path.with_suffix(".npz")
        path.parent.mkdir(parents=True, exist_ok=True)
        meta = {"format_version": FORMAT_VERSION, "params": self.get_params(),
                "inertia": self.inertia_, "pool_size": self.pool_size_,
                "n_features": self.n_features_in_}
        np.savez(path, words=self.words_, meta=np.array(json.dumps(meta)))
        return path

    @classmethod
    def load(cls, path: str | Path) -> "VisualWordDictionary":
        """Read a dictionary written by :meth:`save`.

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
        except (OSError, KeyError, ValueError) as exc:
            raise DictionaryError(f"cannot read dictionary {path}: {exc}") from exc
        if meta.get("format_version") != FORMAT_VERSION:
            raise DictionaryError(f"{path}: unknown dictionary format {meta.get('format_version')!r}")
        params = meta["params"]
        if words.ndim != 2 or words.shape[0] != params["n_words"] or words.shape[1] != meta["n_features"]:
            raise DictionaryError(f"{path}: words of shape {words.shape} do not match "
                                  f"n_words={params['n_words']}, n_features={meta['n_features']}")
        vocab = cls(**params)
        vocab.words_ = words
        vocab.inertia_ = float(meta["inertia"])
        vocab.pool_size_ = int(meta["pool_size"])
        vocab.n_features_in_ = int(meta["n_features"])
        return vocab

    def __repr__(self) -> str:
        state = "fitted" if self.is_fitted else "unfitted"
        return f"VisualWordDictionary(n_words={self.n_words}, seed={self.seed}, {state})"
