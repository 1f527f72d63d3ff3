"""Labelled view histograms, and computing them once per view and configuration.

:class:`ViewFeatures` is what the simulated teacher and the sweeps consume: one
bag-of-words histogram per object view with its category, object instance and a
stable key (the view's file). :func:`compute_features` turns a
:class:`~graspling.evaluation.datasets.ViewDataset` of cloud files into it through
perception's public API (keypoints, spin images, the visual-word dictionary) and
keeps a cache file keyed by a hash of the representation's configuration and the
files' identities (path, size, modification time), so that repeated runs over the
same data cost only learning.

Cache layout (``cache_dir``): ``spin-<hash>.npz`` holds the spin images of every
view ever seen for one (VS, IW, SL) setting, by view identity (so a new view costs
only itself); ``features-<hash>.npz`` the histograms of one dataset for one full
(VS, DS, IW, SL, dictionary) setting.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterable, Sequence

import numpy as np

from graspling.concepts._validation import check_histograms, check_labels
from graspling.config import StageConfig, require_positive
from graspling.errors import DatasetError, EmptyCloud, InvalidConfig

if TYPE_CHECKING:  # pragma: no cover
    from .datasets import ViewDataset

log = logging.getLogger(__name__)

__all__ = ["ViewFeatures", "RepresentationConfig", "compute_features", "compute_spin_images",
           "validate_for_protocol", "config_hash"]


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


# -- the representation -----------------------------------------------------
@dataclasses.dataclass(frozen=True)
class RepresentationConfig(StageConfig):
    """The four parameters of Table 1 of the Naive Bayes paper, with its defaults.

    ``voxel_size`` (VS, m) picks keypoints; ``image_width`` (IW) and
    ``support_length`` (SL, m) shape the spin images; ``dictionary_size`` (DS) is
    the number of visual words; ``dictionary_seed`` seeds k-means;
    ``dictionary_pool`` caps the spin images k-means sees; ``dictionary_n_init`` is
    its number of restarts.
    """

    voxel_size: float = 0.01
    dictionary_size: int = 90
    image_width: int = 4
    support_length: float = 0.05
    dictionary_seed: int = 0
    dictionary_pool: int = 20000
    dictionary_n_init: int = 3

    def validate(self) -> None:
        require_positive("RepresentationConfig", voxel_size=self.voxel_size,
                         support_length=self.support_length)
        for name in ("dictionary_size", "image_width", "dictionary_pool", "dictionary_n_init"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise InvalidConfig(f"RepresentationConfig.{name} must be a positive integer, "
                                    f"got {value!r}")

    def spin_key(self) -> dict[str, Any]:
        return {"voxel_size": float(self.voxel_size), "image_width": int(self.image_width),
                "support_length": float(self.support_length)}


def config_hash(*parts: Any) -> str:
    """A short stable hash of JSON-able parts (configuration and file identities)."""
    text = json.dumps(parts, sort_keys=True, default=str)
    return hashlib.sha1(text.encode()).hexdigest()[:16]


def _file_identity(paths: Iterable[Path]) -> list[tuple[str, int, int]]:
    out = []
    for p in paths:
        st = Path(p).stat()
        out.append((str(Path(p).resolve()), st.st_size, st.st_mtime_ns))
    return out


_PERCEPTION_MODULES = ("perception", "perception.spin_images", "perception.dictionary",
                       "perception.bag_of_words", "perception.words", "perception.representation")


def _perception_api(name: str):
    """A public name of perception's representation API (the package first, then its modules)."""
    import importlib

    for module_name in _PERCEPTION_MODULES:
        try:
            module = importlib.import_module(module_name)
        except ImportError:
            continue
        if hasattr(module, name):
            return getattr(module, name)
    raise DatasetError(f"perception has no {name!r} in this build: cannot compute view "
                       "histograms from clouds; pass precomputed features (.npz) instead")


def _descriptor_config(config: RepresentationConfig):
    """perception's spin-image configuration (``DescriptorConfig``) for (VS, IW, SL)."""
    cls = _perception_api("DescriptorConfig")
    return cls(voxel_size=float(config.voxel_size), image_width=int(config.image_width),
               support_length=float(config.support_length))


def compute_spin_images(dataset: "ViewDataset", config: RepresentationConfig,
                        cache_dir: str | Path | None = None, jobs: int = 1,
                        progress: bool = False) -> list[np.ndarray]:
    """Spin images of every view of ``dataset`` for (VS, IW, SL), cached per setting.

    One ``(n_keypoints, (IW+1)(2IW+1))`` array per view, computed by
    :func:`graspling.perception.compute_spin_images` (keypoints by voxel grid, spin images on
    the whole object cloud). The cache file of a setting maps each view's identity
    (path, size, modification time) to its spin images, so later calls compute only
    views that are new or changed.
    """
    identities = [json.dumps(i) for i in _file_identity(r.path for r in dataset.records)]
    key = config_hash("spin-images-v2", config.spin_key())
    cache = Path(cache_dir) / f"spin-{key}.npz" if cache_dir is not None else None
    known: dict[str, np.ndarray] = {}
    if cache is not None and cache.exists():
        try:
            with np.load(cache, allow_pickle=False) as data:
                flat, offsets, names = data["images"], data["offsets"], data["views"]
            known = {str(n): flat[offsets[i]:offsets[i + 1]] for i, n in enumerate(names)}
        except (OSError, KeyError, ValueError) as exc:  # a damaged cache is recomputed
            log.warning("ignoring unreadable spin-image cache %s: %s", cache, exc)
    missing = [i for i, ident in enumerate(identities) if ident not in known]
    if missing:
        log.info("spin images: %d of %d views to compute (VS=%s IW=%s SL=%s)", len(missing),
                 len(identities), config.voxel_size, config.image_width, config.support_length)
        computed = _spin_images_of(dataset, [dataset.records[i] for i in missing], config,
                                   jobs, progress)
        known.update({identities[i]: im for i, im in zip(missing, computed)})
        if cache is not None:
            names = list(known)
            images = [known[n] for n in names]
            cache.parent.mkdir(parents=True, exist_ok=True)
            offsets = np.concatenate([[0], np.cumsum([len(im) for im in images])]).astype(np.int64)
            tmp = cache.with_name(cache.name + f".{os.getpid()}.tmp.npz")
            np.savez(tmp, images=np.concatenate(images, axis=0), offsets=offsets,
                     views=np.asarray(names, dtype=str))
            os.replace(tmp, cache)
    return [known[ident] for ident in identities]


def _spin_images_of(dataset: "ViewDataset", records, config: RepresentationConfig, jobs: int,
                    progress: bool) -> list[np.ndarray]:
    compute = _perception_api("compute_spin_images")
    descriptor = _descriptor_config(config)
    width = descriptor.n_bins

    def one(record) -> np.ndarray:
        try:
            result = compute(dataset.read_view(record), descriptor)
        except EmptyCloud:
            return np.zeros((0, width))  # an empty crop: an empty histogram, logged later
        images = np.asarray(getattr(result, "spin_images", result), dtype=np.float64)
        return images.reshape(len(images), width)

    from joblib import Parallel, delayed
    from tqdm.auto import tqdm

    results = Parallel(n_jobs=jobs, return_as="generator")(delayed(one)(r) for r in records)
    return list(tqdm(results, total=len(records), desc="spin images", disable=not progress))


def fit_dictionary(spin_images: Sequence[np.ndarray], config: RepresentationConfig):
    """perception's :class:`VisualWordDictionary` fitted by k-means on a pool of spin images."""
    pool = np.concatenate([im for im in spin_images if len(im)], axis=0)
    if len(pool) > config.dictionary_pool:
        rng = np.random.default_rng(config.dictionary_seed)
        pool = pool[rng.choice(len(pool), config.dictionary_pool, replace=False)]
    dictionary = _make_dictionary(config)
    from threadpoolctl import threadpool_limits

    # One BLAS/OpenMP thread: on a shared two-core machine k-means' OpenMP threads
    # spin against each other (measured 20x slower on a 1500-image pool); parallel
    # work goes through joblib over views, folds and runs instead.
    with threadpool_limits(limits=1):
        return dictionary.fit(pool)


def _make_dictionary(config: RepresentationConfig):
    import inspect

    cls = _perception_api("VisualWordDictionary")

    params = inspect.signature(cls).parameters
    kwargs = {}
    for name in ("n_words", "size", "dictionary_size", "n_clusters"):
        if name in params:
            kwargs[name] = config.dictionary_size
            break
    for name in ("seed", "random_state"):
        if name in params:
            kwargs[name] = config.dictionary_seed
            break
    if "n_init" in params:
        kwargs["n_init"] = config.dictionary_n_init
    return cls(**kwargs)


def histograms_of(dictionary, spin_images: Sequence[np.ndarray], n_words: int) -> np.ndarray:
    """Bag-of-words histogram of every view (nearest visual word of each spin image)."""
    out = np.zeros((len(spin_images), n_words))
    for i, images in enumerate(spin_images):
        if len(images):
            out[i] = np.asarray(dictionary.transform(images), dtype=np.float64)
    return out


def compute_features(dataset: "ViewDataset", config: RepresentationConfig | None = None,
                     cache_dir: str | Path | None = None, jobs: int = 1,
                     progress: bool = False) -> ViewFeatures:
    """Histograms of every view of ``dataset``, computed once per configuration and cached.

    The dictionary is fitted (k-means, ``dictionary_seed``) on a pool of spin images
    of the dataset's own views: the paper builds it from a separate exploration of
    scenes (Sect. 4); with one labelled set at hand the pool comes from that set,
    labels unused.
    """
    config = config or RepresentationConfig()
    paths = [record.path for record in dataset.records]
    key = config_hash("features-v1", config.to_dict(), _file_identity(paths))
    cache = Path(cache_dir) / f"features-{key}.npz" if cache_dir is not None else None
    if cache is not None and cache.exists():
        log.info("view features from cache %s", cache)
        return ViewFeatures.load(cache)
    spin = compute_spin_images(dataset, config, cache_dir, jobs=jobs, progress=progress)
    empty = [dataset.records[i].path for i, im in enumerate(spin) if len(im) == 0]
    if len(empty) == len(spin):
        raise DatasetError("no view gave any spin image: the clouds are empty or too sparse")
    if empty:
        log.warning("%d view(s) gave no spin image and get an empty histogram, e.g. %s",
                    len(empty), empty[0])
    dictionary = fit_dictionary(spin, config)
    features = ViewFeatures(histograms_of(dictionary, spin, config.dictionary_size),
                            dataset.categories(), dataset.instances(),
                            np.asarray([str(p) for p in paths]))
    if cache is not None:
        features.save(cache)
    return features
