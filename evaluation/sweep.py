"""The offline evaluation of Sect. 8.1: Table 1 by grouped k-fold cross-validation.

The representation (keypoints at voxel size VS, spin images of width IW and
support length SL, a dictionary of DS visual words) and the learner form one
scikit-learn :class:`~sklearn.pipeline.Pipeline`; :class:`~sklearn.model_selection.GridSearchCV`
scores every setting of Table 1 by macro-averaged F1 over folds grouped by object
instance (:class:`~sklearn.model_selection.GroupKFold`), so that views of one object
never sit on both sides of a split. The dictionary is fitted inside the pipeline,
on the training folds' spin images only.

Table 1 varies one parameter at a time around the defaults (VS 0.01, DS 90, IW 4,
SL 0.05): VS in {0.01, 0.02, 0.03}, DS in {50, ..., 90}, IW in {4, 8}, SL in
{0.02, ..., 0.05}. The spin images depend on (VS, IW, SL) only; they are computed
once per view and setting before the search (and cached on disk), so the search
itself costs k-means, histograms and learning.
"""

from __future__ import annotations

import dataclasses
import logging
import threading
from typing import Any, Sequence

import numpy as np
from sklearn.base import BaseEstimator, TransformerMixin
from sklearn.model_selection import GridSearchCV, GroupKFold
from sklearn.pipeline import Pipeline

from graspling.concepts import IncrementalNaiveBayes
from .features import (RepresentationConfig, compute_spin_images, fit_dictionary,
                                 histograms_of)
from graspling.errors import DatasetError, InvalidConfig

log = logging.getLogger(__name__)

__all__ = ["TABLE1_GRID", "SpinImageBank", "BagOfWordsRepresentation", "SweepResult",
           "run_sweep", "table1_param_grid"]

#: The settings of Table 1 of the Naive Bayes paper.
TABLE1_GRID: dict[str, tuple] = {
    "voxel_size": (0.01, 0.02, 0.03),
    "dictionary_size": (50, 60, 70, 80, 90),
    "image_width": (4, 8),
    "support_length": (0.02, 0.03, 0.04, 0.05),
}
SPIN_PARAMETERS = ("voxel_size", "image_width", "support_length")


class SpinImageBank:
    """Spin images of every view of a dataset, per (VS, IW, SL) setting.

    Shared, not copied: scikit-learn clones a pipeline's parameters for every fold
    and setting, and this bank is the dataset's whole descriptor store, so
    ``deepcopy`` returns the bank itself (it is never modified after
    :meth:`prepare`).
    """

    def __init__(self, dataset, cache_dir=None, jobs: int = 1, progress: bool = False,
                 scheduler: str | None = None):
        self.dataset = dataset
        self.cache_dir = cache_dir
        self.jobs = jobs
        self.progress = progress
        self.scheduler = scheduler
        self._images: dict[tuple, list[np.ndarray]] = {}
        self._lock = threading.Lock()

    def __deepcopy__(self, memo):
        return self

    @staticmethod
    def key(voxel_size: float, image_width: int, support_length: float) -> tuple:
        return (round(float(voxel_size), 9), int(image_width), round(float(support_length), 9))

    def prepare(self, settings: Sequence[tuple]) -> None:
        """Compute (or read from the cache) the spin images of each (VS, IW, SL) setting."""
        for vs, iw, sl in settings:
            key = self.key(vs, iw, sl)
            if key not in self._images:
                config = RepresentationConfig(voxel_size=vs, image_width=iw, support_length=sl)
                log.info("spin images for VS=%s IW=%s SL=%s", vs, iw, sl)
                self._images[key] = compute_spin_images(self.dataset, config, self.cache_dir,
                                                        jobs=self.jobs, progress=self.progress,
                                                        scheduler=self.scheduler)

    def get(self, voxel_size: float, image_width: int, support_length: float) -> list[np.ndarray]:
        key = self.key(voxel_size, image_width, support_length)
        with self._lock:
            if key not in self._images:
                self.prepare([key])
            return self._images[key]


class BagOfWordsRepresentation(TransformerMixin, BaseEstimator):
    """View indices -> bag-of-words histograms, with the dictionary fitted on the training views.

    ``X`` is a column of indices into the bank's dataset (``(n_views, 1)``), so that
    scikit-learn's splitters and pipelines handle views like any other samples.
    """

    def __init__(self, bank: SpinImageBank | None = None, voxel_size: float = 0.01,
                 dictionary_size: int = 90, image_width: int = 4, support_length: float = 0.05,
                 dictionary_seed: int = 0, dictionary_pool: int = 5000,
                 dictionary_n_init: int = 1):
        self.bank = bank
        self.voxel_size = voxel_size
        self.dictionary_size = dictionary_size
        self.image_width = image_width
        self.support_length = support_length
        self.dictionary_seed = dictionary_seed
        self.dictionary_pool = dictionary_pool
        self.dictionary_n_init = dictionary_n_init

    def _config(self) -> RepresentationConfig:
        return RepresentationConfig(voxel_size=self.voxel_size,
                                    dictionary_size=int(self.dictionary_size),
                                    image_width=int(self.image_width),
                                    support_length=self.support_length,
                                    dictionary_seed=int(self.dictionary_seed),
                                    dictionary_pool=int(self.dictionary_pool),
                                    dictionary_n_init=int(self.dictionary_n_init))

    def _views(self, X) -> list[np.ndarray]:
        if self.bank is None:
            raise InvalidConfig("BagOfWordsRepresentation needs a SpinImageBank (bank=...)")
        index = np.asarray(X).reshape(-1).astype(np.int64)
        images = self.bank.get(self.voxel_size, self.image_width, self.support_length)
        return [images[i] for i in index]

    def fit(self, X, y=None) -> "BagOfWordsRepresentation":
        self.dictionary_ = fit_dictionary(self._views(X), self._config())
        self.n_features_in_ = 1
        return self

    def transform(self, X) -> np.ndarray:
        return histograms_of(self.dictionary_, self._views(X), int(self.dictionary_size))


def table1_param_grid(grid: dict[str, Sequence] | None = None,
                      prefix: str = "representation__") -> list[dict[str, list]]:
    """One sub-grid per parameter (the others at their defaults), as Table 1 varies them."""
    grid = grid or TABLE1_GRID
    return [{prefix + name: list(values)} for name, values in grid.items()]


@dataclasses.dataclass
class SweepResult:
    """Average F1 per setting (``rows``) and the winning setting."""

    rows: list[dict[str, Any]]
    best: dict[str, Any]
    best_per_parameter: dict[str, Any]
    folds: int
    n_views: int
    n_instances: int


def run_sweep(dataset, folds: int = 10, grid: dict[str, Sequence] | None = None,
              learner=None, cache_dir=None, jobs: int = 1, seed: int = 0,
              dictionary_pool: int = 5000, dictionary_n_init: int = 1,
              progress: bool = False, scheduler: str | None = None) -> SweepResult:
    """Grouped ``folds``-fold cross-validation of every Table 1 setting.

    The spin images are extracted like the teacher's (batches of view files on
    ``jobs`` workers, or on the Dask cluster at ``scheduler``, streamed into the
    chunked cache); the folds and settings then run on ``jobs`` local threads that
    share the in-memory spin images of the (sub-sampled) views.

    Raises
    ------
    DatasetError
        Fewer object instances than folds (folds are grouped by instance).
    """
    grid = dict(TABLE1_GRID if grid is None else grid)
    defaults = RepresentationConfig()
    for name in grid:
        if name not in TABLE1_GRID:
            raise InvalidConfig(f"unknown sweep parameter {name!r}; known: {sorted(TABLE1_GRID)}")
    groups = dataset.instances()
    n_instances = len(np.unique(groups))
    if n_instances < folds:
        raise DatasetError(f"{folds}-fold cross-validation grouped by object instance needs at "
                           f"least {folds} instances; the dataset has {n_instances}")
    y = dataset.categories()
    X = np.arange(len(y)).reshape(-1, 1)
    bank = SpinImageBank(dataset, cache_dir, jobs=jobs, progress=progress, scheduler=scheduler)
    spin_settings = set()
    for name, values in grid.items():
        for value in values:
            setting = {p: getattr(defaults, p) for p in SPIN_PARAMETERS}
            if name in setting:
                setting[name] = value
            spin_settings.add(tuple(setting[p] for p in SPIN_PARAMETERS))
    bank.prepare(sorted(spin_settings))
    pipeline = Pipeline([
        ("representation", BagOfWordsRepresentation(bank=bank, dictionary_seed=seed,
                                                    dictionary_pool=dictionary_pool,
                                                    dictionary_n_init=dictionary_n_init)),
        # offline, closed-set evaluation: every test view belongs to a known category
        ("learner", learner if learner is not None else IncrementalNaiveBayes(unknown_threshold=0.0)),
    ])
    from joblib import parallel_config

    search = GridSearchCV(pipeline, table1_param_grid(grid), scoring="f1_macro",
                          cv=GroupKFold(n_splits=folds), refit=False, n_jobs=jobs,
                          error_score="raise", verbose=1 if progress else 0)
    # threads share the spin-image bank; k-means and the numpy work release the GIL
    with parallel_config(backend="threading"):
        search.fit(X, y, groups=groups)
    results = search.cv_results_
    rows = []
    for i, params in enumerate(results["params"]):
        (key, value), = params.items()
        name = key.split("__", 1)[1]
        fold_scores = [float(results[f"split{k}_test_score"][i]) for k in range(folds)]
        rows.append({"parameter": name, "value": value,
                     "mean_f1": float(results["mean_test_score"][i]),
                     "std_f1": float(results["std_test_score"][i]), "fold_f1": fold_scores})
    best_row = max(rows, key=lambda r: r["mean_f1"])
    best = {p: getattr(defaults, p) for p in TABLE1_GRID}
    best[best_row["parameter"]] = best_row["value"]
    best_per_parameter = {}
    for name in grid:
        candidates = [r for r in rows if r["parameter"] == name]
        winner = max(candidates, key=lambda r: r["mean_f1"])
        best_per_parameter[name] = {"value": winner["value"], "mean_f1": winner["mean_f1"]}
    return SweepResult(rows=rows, best={"setting": best, "mean_f1": best_row["mean_f1"],
                                        "changed": {best_row["parameter"]: best_row["value"]}},
                       best_per_parameter=best_per_parameter, folds=folds, n_views=len(y),
                       n_instances=n_instances)


def plot_sweep(result: SweepResult, path, title: str = "") -> None:
    """Average F1 per setting, one panel per parameter as in Table 1."""
    from .reporting import pyplot

    plt = pyplot()
    names = list(dict.fromkeys(r["parameter"] for r in result.rows))
    labels = {"voxel_size": "VS (m)", "dictionary_size": "DS", "image_width": "IW",
              "support_length": "SL (m)"}
    fig, axes = plt.subplots(1, len(names), figsize=(3.0 * len(names), 3.4), dpi=120,
                             sharey=True, squeeze=False)
    for ax, name in zip(axes[0], names):
        rows = [r for r in result.rows if r["parameter"] == name]
        x = np.arange(len(rows))
        means = [r["mean_f1"] for r in rows]
        bars = ax.bar(x, means, yerr=[r["std_f1"] for r in rows], capsize=3,
                      color="tab:blue", alpha=0.8)
        best = int(np.argmax(means))
        bars[best].set_color("tab:orange")
        ax.set_xticks(x, [str(r["value"]) for r in rows])
        ax.set_xlabel(labels.get(name, name))
        ax.set_ylim(0, 1)
        ax.grid(axis="y", alpha=0.3)
        for xi, m, r in zip(x, means, rows):  # above the error bar, not on it
            ax.text(xi, m + r["std_f1"] + 0.02, f"{m:.2f}", ha="center", fontsize=7)
    axes[0][0].set_ylabel(f"average F1 ({result.folds}-fold, grouped by instance)")
    fig.suptitle(f"Table 1: offline evaluation {title}".strip(), fontsize=10)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
