"""Labelled view histograms: what the simulated teacher and the sweeps consume.

:class:`ViewFeatures` holds one bag-of-words histogram per object view with its
category, object instance and a stable key (the view's file);
:func:`validate_for_protocol` checks, before any run, that they can serve the
teaching protocol. This module depends on nothing else of ``evaluation``, so the
dataset loaders, the feature extraction and the teacher all import it without a
circle.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any

import numpy as np

from graspling.errors import DatasetError

__all__ = ["ViewFeatures", "validate_for_protocol"]


@dataclasses.dataclass(frozen=True, eq=False)
class ViewFeatures:
    """Histograms of labelled object views.

    Attributes
    ----------
    histograms : ndarray (n_views, n_words), float64, finite, non-negative
    categories : ndarray (n_views,), category label of each view
    instances : ndarray (n_views,) of str, object instance of each view (CV groups)
    keys : ndarray (n_views,) of str, a stable name of each view (its file)
    """

    histograms: np.ndarray
    categories: np.ndarray
    instances: np.ndarray
    keys: np.ndarray

    def __post_init__(self) -> None:
        if isinstance(self.histograms, (list, tuple)) and self.histograms:
            lengths = {np.asarray(h).shape for h in self.histograms}
            if len(lengths) > 1:
                first = np.asarray(self.histograms[0]).shape
                bad = next(i for i, h in enumerate(self.histograms) if np.asarray(h).shape != first)
                raise DatasetError(f"histogram of the wrong length: view {bad} has shape "
                                   f"{np.asarray(self.histograms[bad]).shape}, the first has {first}")
        if len(self.histograms) == 0:
            raise DatasetError("empty dataset: no views")
        # imported here: the extraction workers import this module and need no scikit-learn
        from graspling.concepts._validation import check_histograms, check_labels

        histograms = check_histograms(self.histograms, owner="dataset")
        n = histograms.shape[0]
        categories = check_labels(self.categories, n, owner="dataset")
        instances = np.asarray(self.instances).astype(str)
        keys = np.asarray(self.keys).astype(str)
        if instances.shape != (n,) or keys.shape != (n,):
            raise DatasetError(f"dataset: {n} histograms but {instances.shape} instances and "
                               f"{keys.shape} keys")
        object.__setattr__(self, "histograms", histograms)
        object.__setattr__(self, "categories", categories)
        object.__setattr__(self, "instances", instances)
        object.__setattr__(self, "keys", keys)

    def __len__(self) -> int:
        return self.histograms.shape[0]

    @property
    def n_words(self) -> int:
        return self.histograms.shape[1]

    def category_counts(self) -> dict[Any, int]:
        names, counts = np.unique(self.categories, return_counts=True)
        return {name.item() if hasattr(name, "item") else name: int(c)
                for name, c in zip(names, counts)}

    def select(self, index) -> "ViewFeatures":
        return ViewFeatures(self.histograms[index], self.categories[index],
                            self.instances[index], self.keys[index])

    # -- files ---------------------------------------------------------------
    def save(self, path: str | Path) -> Path:
        """Write an ``.npz`` that :meth:`load` (and ``graspling teach --dataset``) reads."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".tmp.npz")
        np.savez_compressed(tmp, histograms=self.histograms, categories=self.categories,
                            instances=self.instances, keys=self.keys)
        os.replace(tmp, path)
        return path

    @classmethod
    def load(cls, path: str | Path) -> "ViewFeatures":
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as data:
                return cls(data["histograms"], data["categories"], data["instances"], data["keys"])
        except (OSError, KeyError, ValueError) as exc:
            if isinstance(exc, DatasetError):
                raise
            raise DatasetError(f"cannot read view features {path}: {exc}") from exc


def validate_for_protocol(views: ViewFeatures, teach_views: int = 3,
                          n_words: int | None = None) -> None:
    """Check, before any run starts, that ``views`` can serve the teaching protocol.

    The protocol teaches each category with ``teach_views`` unseen views and then
    asks at least one more, so every category needs ``teach_views + 1`` views, and
    it needs two categories to ask anything at all.

    Raises
    ------
    DatasetError
        Empty dataset, a single category, a category with too few views, or
        histograms whose length is not ``n_words`` (the dictionary size).
    """
    if len(views) == 0:
        raise DatasetError("empty dataset: no views")
    if n_words is not None and views.n_words != n_words:
        raise DatasetError(f"histogram of the wrong length: {views.n_words} bins, the dictionary "
                           f"has {n_words} words")
    counts = views.category_counts()
    if len(counts) < 2:
        raise DatasetError(f"the protocol needs at least 2 categories, the dataset has "
                           f"{len(counts)} ({sorted(map(str, counts))})")
    need = teach_views + 1
    few = {c: n for c, n in counts.items() if n < need}
    if few:
        listing = ", ".join(f"{c!s} ({n})" for c, n in sorted(few.items(), key=lambda kv: str(kv[0])))
        raise DatasetError(f"categor{'y' if len(few) == 1 else 'ies'} with fewer than {need} "
                           f"views ({teach_views} to teach, 1 to ask): {listing}")
