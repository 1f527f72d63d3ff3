"""View histograms from cloud files, in time linear in the number of views.

:func:`compute_features` turns a :class:`~graspling.evaluation.datasets.ViewDataset`
of cloud files into :class:`~graspling.evaluation.view_features.ViewFeatures`
(one bag-of-words histogram per view) through perception's public API
(:func:`~graspling.perception.compute_spin_images`,
:class:`~graspling.perception.VisualWordDictionary`), in three phases:

1. **Spin images** of every view, in batches of view files on ``jobs`` workers (or a
   Dask cluster, through :func:`graspling.evaluation.parallel.run_jobs`). A task
   carries only its batch of paths; each finished batch is written to the cache as
   one chunk as it arrives (by the local worker itself, so only the chunk's index
   travels back; a Dask worker sends the images to this process to write), so a
   killed extraction keeps what it finished and a later call computes only the views
   that are new or changed. Each local worker process keeps perception to one thread
   (:func:`graspling.perception.limit_threads`); in this process (``jobs=1``) a view
   may use every core, and Dask workers keep their own setting. A view file that
   vanished or is damaged between listing and reading is skipped and named in the
   :class:`ExtractionReport`; the run goes on.
2. **The dictionary**, fitted by k-means on a pool of spin images of a separate
   *exploration split* (``exploration_fraction`` of each object's views, drawn with
   ``dictionary_seed``). The paper builds its dictionary from an exploration of
   scenes (Sect. 4); here those views are set aside and never asked later: the
   returned features hold only the other views.
3. **Histograms**, chunk by chunk on the workers (each task reads one chunk and
   gets the small fitted dictionary).

The main process never holds more than the histograms, the dictionary pool and one
chunk of spin images, whatever the number of views.

Cache layout (``cache_dir``): ``spin-<hash>/`` holds the spin images of every view
ever seen for one (VS, IW, SL) setting and one version of the descriptor code, as
chunks ``<id>.images.npy`` (all spin images of the batch in single precision,
memory-mappable; read back as float64) and
``<id>.index.npz`` (the views' identities, path + size + modification time, and
their row offsets; written last, so a chunk without it is incomplete and ignored).
``features-<hash>.npz`` holds the histograms of one dataset for one full setting
(with ``features-<hash>.json`` beside it: the exploration split and skipped views).
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import hashlib
import json
import logging
import os
import time
import uuid
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from graspling.config import StageConfig, require_positive
from graspling.errors import DatasetError, EmptyCloud, GrasplingError, InvalidConfig
from graspling.perception import DescriptorConfig, VisualWordDictionary, limit_threads
from graspling.perception import compute_spin_images as _perception_spin_images

from .datasets import ViewDataset, ViewRecord, read_view_file
from .parallel import check_jobs, run_jobs
from .view_features import ViewFeatures, validate_for_protocol

log = logging.getLogger(__name__)

__all__ = ["ViewFeatures", "RepresentationConfig", "ExtractionReport", "SpinImageCache",
           "write_chunk", "compute_features", "compute_spin_images", "extract_spin_images",
           "exploration_split", "fit_dictionary", "histograms_of", "validate_for_protocol",
           "config_hash", "descriptor_version"]

#: Bumped when the cache layout or the meaning of a cached value changes.
SPIN_CACHE_VERSION = "spin-images-v4"
FEATURES_CACHE_VERSION = "features-v3"
#: Views per extraction task (and per cache chunk).
DEFAULT_BATCH = 64


# -- the representation -----------------------------------------------------
@dataclasses.dataclass(frozen=True)
class RepresentationConfig(StageConfig):
    """The four parameters of Table 1 of the Naive Bayes paper, with its defaults.

    ``voxel_size`` (VS, m) picks keypoints; ``image_width`` (IW) and
    ``support_length`` (SL, m) shape the spin images; ``dictionary_size`` (DS) is
    the number of visual words; ``dictionary_seed`` seeds k-means and the
    exploration split; ``dictionary_pool`` caps the spin images k-means sees;
    ``dictionary_n_init`` is its number of restarts; ``exploration_fraction`` is the
    share of each object's views set aside to fit the dictionary (at least one view
    of every object with two or more), never asked by the teacher.
    """

    voxel_size: float = 0.01
    dictionary_size: int = 90
    image_width: int = 4
    support_length: float = 0.05
    dictionary_seed: int = 0
    dictionary_pool: int = 20000
    dictionary_n_init: int = 3
    exploration_fraction: float = 0.1

    def validate(self) -> None:
        require_positive("RepresentationConfig", voxel_size=self.voxel_size,
                         support_length=self.support_length)
        for name in ("dictionary_size", "image_width", "dictionary_pool", "dictionary_n_init"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise InvalidConfig(f"RepresentationConfig.{name} must be a positive integer, "
                                    f"got {value!r}")
        f = self.exploration_fraction
        if isinstance(f, bool) or not isinstance(f, (int, float)) or not 0.0 < f < 1.0:
            raise InvalidConfig(f"RepresentationConfig.exploration_fraction must be in (0, 1), "
                                f"got {f!r}")

    def spin_key(self) -> dict[str, Any]:
        return {"voxel_size": float(self.voxel_size), "image_width": int(self.image_width),
                "support_length": float(self.support_length)}

    def descriptor(self) -> DescriptorConfig:
        """perception's spin-image configuration for (VS, IW, SL), other fields at defaults."""
        return DescriptorConfig(voxel_size=float(self.voxel_size),
                                image_width=int(self.image_width),
                                support_length=float(self.support_length))


def config_hash(*parts: Any) -> str:
    """A short stable hash of JSON-able parts (configuration and file identities)."""
    text = json.dumps(parts, sort_keys=True, default=str)
    return hashlib.sha1(text.encode()).hexdigest()[:16]


def _source_digest(*modules: str) -> str:
    import importlib

    digest = hashlib.sha1()
    for name in modules:
        module = importlib.import_module(name)
        digest.update(name.encode())
        digest.update(Path(module.__file__).read_bytes())
    return digest.hexdigest()[:16]


@functools.lru_cache(maxsize=None)
def descriptor_version() -> str:
    """The code version of the spin-image descriptor: a hash of the source of the
    perception modules that compute it (cloud thinning, normals, keypoints, the
    kernel) and of the cloud reader. Part of every cache key, so changed descriptor
    code never serves stale spin images."""
    return _source_digest("graspling.perception.spin_images", "graspling.perception._kernels",
                          "graspling.perception.preprocess", "graspling.perception.io")


@functools.lru_cache(maxsize=None)
def dictionary_version() -> str:
    """The code version of the visual-word dictionary (k-means and nearest word)."""
    return _source_digest("graspling.perception.dictionary", "graspling.perception._kernels")


def _identity(path: Path) -> str:
    """A view's identity in the cache: resolved path, size and modification time."""
    st = path.stat()
    return json.dumps([str(path.resolve()), st.st_size, st.st_mtime_ns])


# -- the extraction report --------------------------------------------------
@dataclasses.dataclass
class ExtractionReport:
    """What an extraction did: views listed, computed now, found in the cache, skipped
    (file and reason), wall and CPU seconds of the spin-image phase (CPU of this
    process only: the workers' time is not in it), and the files of the exploration
    split the dictionary was fitted on."""

    views: int = 0
    computed: int = 0
    cached: int = 0
    skipped: list[dict[str, str]] = dataclasses.field(default_factory=list)
    seconds: float = 0.0
    cpu_seconds: float = 0.0
    exploration: list[str] = dataclasses.field(default_factory=list)

    def skip(self, path, reason: str) -> None:
        self.skipped.append({"view": str(path), "reason": reason})

    def to_dict(self) -> dict[str, Any]:
        """JSON-able summary (the exploration split as a count)."""
        out = dataclasses.asdict(self)
        out["exploration"] = len(self.exploration)
        return out


# -- the chunked spin-image cache -------------------------------------------
#: Spin images are stored in single precision: a bin's share of its image (0..1, the
#: image summing to 1) keeps seven digits, and the cache takes half the disk (about
#: 13 GB for 250,000 views of 300 keypoints) and half the time to write.
STORED_DTYPE = np.float32


def _flatten(images: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """The views' spin images stacked in one array (:data:`STORED_DTYPE`), and each
    view's row offsets."""
    width = next((im.shape[1] for im in images if im.ndim == 2), 0)
    flat = (np.concatenate([im.reshape(-1, width) for im in images], axis=0,
                           dtype=STORED_DTYPE) if width else np.zeros((0, 0), dtype=STORED_DTYPE))
    return flat, _offsets([len(im) for im in images])


def _offsets(counts: Sequence[int]) -> np.ndarray:
    """Row offsets of views with ``counts`` rows each, stacked: ``(len(counts) + 1,)``."""
    return np.concatenate([[0], np.cumsum(np.asarray(counts, dtype=np.int64))]).astype(np.int64)


def write_chunk(directory: str | Path, identities: Sequence[str], images: Sequence[np.ndarray]
                ) -> tuple[str, np.ndarray]:
    """Write one batch of views' spin images as a chunk of the cache in ``directory``.

    The images go first, the index last, each through a rename, so a chunk is
    complete or absent whoever writes it and whenever the writer is killed; chunk
    names are random, so several processes may write into one folder at once.

    Parameters
    ----------
    directory : the cache folder of one setting (:func:`spin_cache_dir`)
    identities : the views' cache identities (path, size, modification time)
    images : one ``(n_keypoints, n_bins)`` array per view

    Returns
    -------
    The chunk's name and the views' row offsets ``(len(identities) + 1,)``, for
    :meth:`SpinImageCache.register`.
    """
    directory = Path(directory)
    flat, offsets = _flatten(images)
    chunk = uuid.uuid4().hex[:16]
    directory.mkdir(parents=True, exist_ok=True)
    tmp = directory / f".{chunk}.{os.getpid()}.tmp"
    np.save(f"{tmp}.npy", flat)
    os.replace(f"{tmp}.npy", directory / f"{chunk}.images.npy")
    np.savez(f"{tmp}.npz", views=np.asarray(list(identities), dtype=str), offsets=offsets)
    os.replace(f"{tmp}.npz", directory / f"{chunk}.index.npz")
    return chunk, offsets


class SpinImageCache:
    """Spin images of many views in chunk files under one folder (one setting).

    ``directory=None`` keeps the chunks in memory (no files).
    """

    def __init__(self, directory: str | Path | None):
        self.directory = Path(directory) if directory is not None else None
        self._index: dict[str, tuple[str, int, int]] = {}
        self._memory: dict[str, np.ndarray] = {}
        if self.directory is not None and self.directory.is_dir():
            for index_file in sorted(self.directory.glob("*.index.npz")):
                self._read_index(index_file)

    def _read_index(self, index_file: Path) -> None:
        chunk = index_file.name[:-len(".index.npz")]
        try:
            with np.load(index_file, allow_pickle=False) as data:
                views, offsets = data["views"], data["offsets"]
            if not (self.directory / f"{chunk}.images.npy").exists():
                raise ValueError("images file missing")
        except (OSError, KeyError, ValueError) as exc:  # a damaged chunk is recomputed
            log.warning("ignoring unreadable spin-image chunk %s: %s", index_file, exc)
            return
        self.register(chunk, [str(view) for view in views], offsets)

    def __contains__(self, identity: str) -> bool:
        return identity in self._index

    def __len__(self) -> int:
        return len(self._index)

    def add(self, identities: Sequence[str], images: Sequence[np.ndarray]) -> None:
        """Store one batch as a chunk (images first, the index last: atomic per chunk)."""
        if not identities:
            return
        if self.directory is None:
            flat, offsets = _flatten(images)
            chunk = uuid.uuid4().hex[:16]
            self._memory[chunk] = flat
        else:
            chunk, offsets = write_chunk(self.directory, identities, images)
        self.register(chunk, identities, offsets)

    def register(self, chunk: str, identities: Sequence[str], offsets: Sequence[int]) -> None:
        """Index a chunk that :func:`write_chunk` wrote (in this process or a worker):
        view ``i`` holds rows ``offsets[i]:offsets[i + 1]`` of it."""
        for i, identity in enumerate(identities):
            self._index[identity] = (chunk, int(offsets[i]), int(offsets[i + 1]))

    def location(self, identity: str) -> tuple[str, int, int]:
        return self._index[identity]

    def chunk_images(self, chunk: str, mmap: bool = True) -> np.ndarray:
        if self.directory is None:
            return self._memory[chunk]
        return np.load(self.directory / f"{chunk}.images.npy", mmap_mode="r" if mmap else None)

    def chunk_path(self, chunk: str) -> Path | None:
        return None if self.directory is None else self.directory / f"{chunk}.images.npy"

    def counts(self, identities: Sequence[str]) -> np.ndarray:
        """Number of spin images of each view."""
        return np.asarray([self._index[i][2] - self._index[i][1] for i in identities],
                          dtype=np.int64)

    def by_chunk(self, identities: Sequence[str]) -> dict[str, list[tuple[int, int, int]]]:
        """``chunk -> [(position in identities, start, stop), ...]``."""
        groups: dict[str, list[tuple[int, int, int]]] = {}
        for position, identity in enumerate(identities):
            chunk, start, stop = self._index[identity]
            groups.setdefault(chunk, []).append((position, start, stop))
        return groups

    def get(self, identities: Sequence[str]) -> list[np.ndarray]:
        """The spin images of each view (each chunk read once)."""
        out: list[np.ndarray | None] = [None] * len(identities)
        for chunk, items in self.by_chunk(identities).items():
            images = self.chunk_images(chunk)
            for position, start, stop in items:
                out[position] = np.array(images[start:stop], dtype=np.float64)
        return out  # type: ignore[return-value]


# -- phase 1: spin images ----------------------------------------------------
@dataclasses.dataclass
class _Batch:
    """What one extraction task sends back: per view, None or the reason it was
    skipped; then either the kept views' spin images (``images``, for this process
    to write) or the chunk the worker wrote and the kept views' row offsets in it."""

    skipped: list[str | None]
    images: list[np.ndarray] | None = None
    chunk: str | None = None
    offsets: np.ndarray | None = None


def _spin_images_batch(items: Sequence[tuple[str, str]], descriptor: DescriptorConfig,
                       threads: int | None = None, directory: str | None = None,
                       identities: Sequence[str] | None = None) -> _Batch:
    """Spin images of a batch of ``(path, kind)`` view files (runs on a worker).

    ``threads`` limits perception in this task's process
    (:func:`graspling.perception.limit_threads`; None leaves the limit as it stands).
    A view file that vanished or cannot be parsed is skipped with the reason; an empty
    crop gives no spin image (an empty histogram later). With a cache ``directory``
    (and the views' cache ``identities``) the worker writes the batch's chunk itself,
    so only its index travels back to the main process, not the spin images.
    """
    logging.getLogger("graspling.perception").setLevel(logging.WARNING)
    with limit_threads(threads) if threads is not None else contextlib.nullcontext():
        results = _describe_batch(items, descriptor)
    skipped = [value if status == "skipped" else None for status, value in results]
    kept = [value for status, value in results if status == "ok"]
    if directory is None:
        return _Batch(skipped, images=kept)
    ids = [identity for identity, reason in zip(identities, skipped) if reason is None]
    if not ids:
        return _Batch(skipped, images=[])
    chunk, offsets = write_chunk(directory, ids, kept)
    return _Batch(skipped, chunk=chunk, offsets=offsets)


def _describe_batch(items: Sequence[tuple[str, str]], descriptor: DescriptorConfig
                    ) -> list[tuple[str, Any]]:
    width = descriptor.n_bins
    out: list[tuple[str, Any]] = []
    for path, kind in items:
        try:
            cloud = read_view_file(path, kind)
            result = _perception_spin_images(cloud, descriptor)
            images = np.asarray(result.spin_images, dtype=np.float64).reshape(-1, width)
        except EmptyCloud:
            images = np.zeros((0, width))
        except (GrasplingError, OSError, ValueError) as exc:
            out.append(("skipped", f"{type(exc).__name__}: {exc}"))
            continue
        out.append(("ok", images))
    return out


def _batches(items: list, size: int) -> list[list]:
    return [items[i:i + size] for i in range(0, len(items), size)]


def spin_cache_dir(cache_dir: str | Path, config: RepresentationConfig) -> Path:
    """The chunk folder of one (VS, IW, SL) setting and descriptor code version."""
    key = config_hash(SPIN_CACHE_VERSION, config.spin_key(), config.descriptor().to_dict(),
                      descriptor_version())
    return Path(cache_dir) / f"spin-{key}"


def extract_spin_images(records: Sequence[ViewRecord], config: RepresentationConfig,
                        cache_dir: str | Path | None = None, jobs: int = 1,
                        scheduler: str | None = None, progress: bool = False,
                        batch_size: int = DEFAULT_BATCH, report: ExtractionReport | None = None
                        ) -> tuple[SpinImageCache, list[str | None]]:
    """Spin images of every view, streamed into the cache as batches finish.

    Returns the cache and each record's identity (``None`` for a skipped view, named
    in ``report.skipped``).
    """
    jobs = check_jobs(jobs)
    if isinstance(batch_size, bool) or not isinstance(batch_size, (int, np.integer)) \
            or batch_size < 1:
        raise InvalidConfig(f"batch_size must be a positive integer, got {batch_size!r}")
    report = report if report is not None else ExtractionReport()
    start, cpu0 = time.perf_counter(), time.process_time()
    cache = SpinImageCache(spin_cache_dir(cache_dir, config) if cache_dir is not None else None)
    identities: list[str | None] = []
    for record in records:
        try:
            identities.append(_identity(Path(record.path)))
        except OSError as exc:
            identities.append(None)
            report.skip(record.path, f"{type(exc).__name__}: {exc}")
    missing = [i for i, ident in enumerate(identities) if ident is not None and ident not in cache]
    report.views += len(records)
    report.cached += sum(ident is not None for ident in identities) - len(missing)
    if missing:
        log.info("spin images: %d of %d views to compute (VS=%s IW=%s SL=%s)", len(missing),
                 len(records), config.voxel_size, config.image_width, config.support_length)
        descriptor = config.descriptor()
        batches = _batches(missing, int(batch_size))
        # In this process a view may use every core; a local worker process keeps to
        # one thread (two processes' threads on two cores only add hand-overs) and
        # writes its chunk itself. Dask workers run tasks on threads of one process and
        # share out their cores themselves: the limit is theirs to set, and their
        # images come back to be written here (their disk need not be this one).
        local_workers = jobs != 1 and not scheduler
        threads = 1 if local_workers else None
        directory = (str(cache.directory.resolve())
                     if local_workers and cache.directory is not None else None)
        arguments = [([(str(records[i].path), records[i].kind) for i in batch], descriptor,
                      threads, directory, [identities[i] for i in batch] if directory else None)
                     for batch in batches]

        def store(index: int, batch: _Batch) -> None:
            kept_ids = []
            for i, reason in zip(batches[index], batch.skipped):
                if reason is None:
                    kept_ids.append(identities[i])
                else:
                    report.skip(records[i].path, reason)
                    identities[i] = None
            if batch.chunk is not None:  # written by the worker: index its rows
                cache.register(batch.chunk, kept_ids, batch.offsets)
            else:
                cache.add(kept_ids, batch.images)
            report.computed += len(kept_ids)
            # run_jobs also keeps each result; dropping the images here keeps the main
            # process at one batch of spin images, whatever the number of views
            batch.images = None

        run_jobs(_spin_images_batch, arguments, jobs=jobs, scheduler=scheduler,
                 progress=progress, desc=f"spin images ({batch_size} views/batch)",
                 unit="batch", on_result=store)
    for item in report.skipped:
        log.warning("skipped view %s: %s", item["view"], item["reason"])
    report.seconds += time.perf_counter() - start
    report.cpu_seconds += time.process_time() - cpu0
    return cache, identities


def compute_spin_images(dataset: ViewDataset, config: RepresentationConfig,
                        cache_dir: str | Path | None = None, jobs: int = 1,
                        progress: bool = False, scheduler: str | None = None,
                        report: ExtractionReport | None = None) -> list[np.ndarray]:
    """Spin images of every view of ``dataset`` for (VS, IW, SL), cached per setting.

    One ``(n_keypoints, (IW+1)(2IW+1))`` array per view, in record order, held in
    memory: for small sets and the sweeps. A skipped view (vanished or damaged file,
    named in ``report``) gets an empty array.
    """
    cache, identities = extract_spin_images(dataset.records, config, cache_dir, jobs=jobs,
                                            scheduler=scheduler, progress=progress,
                                            report=report)
    width = config.descriptor().n_bins
    present = [ident for ident in identities if ident is not None]
    loaded = iter(cache.get(present))
    return [next(loaded) if ident is not None else np.zeros((0, width)) for ident in identities]


# -- phase 2: the exploration split and the dictionary ------------------------
def exploration_split(dataset_instances: Sequence[str], fraction: float, seed: int
                      ) -> np.ndarray:
    """A boolean mask of the views set aside for the dictionary: ``round(fraction * n)``
    of each object's ``n`` views (at least one when ``n >= 2``, none of an object seen
    once), drawn with ``seed``.

    Examples
    --------
    >>> exploration_split(["a"] * 10 + ["b"] * 3 + ["c"], 0.1, seed=0).reshape(-1).sum()
    2
    """
    instances = np.asarray(dataset_instances).astype(str)
    mask = np.zeros(len(instances), dtype=bool)
    rng = np.random.default_rng(seed)
    names, inverse = np.unique(instances, return_inverse=True)
    for k in range(len(names)):
        members = np.flatnonzero(inverse == k)
        n = len(members)
        take = 0 if n < 2 else max(1, int(round(fraction * n)))
        if take:
            mask[rng.choice(members, take, replace=False)] = True
    return mask


def _make_dictionary(config: RepresentationConfig) -> VisualWordDictionary:
    return VisualWordDictionary(n_words=int(config.dictionary_size),
                                n_init=int(config.dictionary_n_init),
                                random_state=int(config.dictionary_seed))


def _fit_pool(pool: np.ndarray, config: RepresentationConfig) -> VisualWordDictionary:
    from threadpoolctl import threadpool_limits

    # One BLAS/OpenMP thread: on a shared two-core machine k-means' OpenMP threads
    # spin against each other (measured 20x slower on a 1500-image pool); parallel
    # work goes through joblib over views, folds and runs instead.
    with threadpool_limits(limits=1):
        return _make_dictionary(config).fit(pool)


def fit_dictionary(spin_images: Sequence[np.ndarray], config: RepresentationConfig
                   ) -> VisualWordDictionary:
    """perception's :class:`VisualWordDictionary` fitted by k-means on a pool of spin images
    (at most ``config.dictionary_pool`` of them, drawn with ``dictionary_seed``)."""
    counts = np.asarray([len(im) for im in spin_images], dtype=np.int64)
    rows = _pool_rows(counts, config)
    offsets = _offsets(counts)
    views = np.searchsorted(offsets, rows, side="right") - 1
    pool = np.stack([spin_images[v][r - offsets[v]] for v, r in zip(views, rows)]) if len(rows) \
        else np.zeros((0, 0))
    if len(pool) == 0:
        raise DatasetError("no spin image to fit the dictionary on: the clouds are empty or "
                           "too sparse")
    return _fit_pool(pool, config)


def _pool_rows(counts: np.ndarray, config: RepresentationConfig) -> np.ndarray:
    """Global row numbers (over the concatenated spin images) of the dictionary pool."""
    total = int(counts.sum())
    if total <= config.dictionary_pool:
        return np.arange(total)
    rng = np.random.default_rng(config.dictionary_seed)
    return np.sort(rng.choice(total, config.dictionary_pool, replace=False))


def _fit_from_cache(cache: SpinImageCache, identities: Sequence[str],
                    config: RepresentationConfig) -> VisualWordDictionary:
    """The dictionary from a pool of the given views' spin images, reading only the
    chunks that hold pool rows and keeping only those rows."""
    counts = cache.counts(identities)
    rows = _pool_rows(counts, config)
    if len(rows) == 0:
        raise DatasetError("no view of the exploration split gave any spin image: the clouds "
                           "are empty or too sparse")
    offsets = _offsets(counts)
    views = np.searchsorted(offsets, rows, side="right") - 1
    wanted: dict[int, list[int]] = {}
    for v, r in zip(views, rows):
        wanted.setdefault(int(v), []).append(int(r - offsets[v]))
    pieces: dict[int, np.ndarray] = {}
    groups = cache.by_chunk([identities[v] for v in wanted])
    view_list = list(wanted)
    for chunk, items in groups.items():
        images = cache.chunk_images(chunk)
        for position, start, _stop in items:
            v = view_list[position]
            pieces[v] = np.array(images[start + np.asarray(wanted[v])], dtype=np.float64)
    pool = np.concatenate([pieces[v] for v in sorted(pieces)], axis=0)
    return _fit_pool(pool, config)


# -- phase 3: histograms -------------------------------------------------------
def histograms_of(dictionary, spin_images: Sequence[np.ndarray], n_words: int) -> np.ndarray:
    """Bag-of-words histogram of every view (nearest visual word of each spin image)."""
    out = np.zeros((len(spin_images), n_words))
    for i, images in enumerate(spin_images):
        if len(images):
            out[i] = np.asarray(dictionary.transform(images), dtype=np.float64)
    return out


def _chunk_histograms(source, spans: Sequence[tuple[int, int]], dictionary) -> np.ndarray:
    """Histograms of the views ``spans`` (row ranges) of one chunk (runs on a worker).

    ``source`` is the chunk's ``.images.npy`` path, or the array itself."""
    images = np.load(source, mmap_mode="r") if isinstance(source, (str, Path)) else source
    n_words = dictionary.words_.shape[0]
    out = np.zeros((len(spans), n_words))
    lengths = np.asarray([b - a for a, b in spans])
    if lengths.sum() == 0:
        return out
    rows = np.concatenate([np.arange(a, b) for a, b in spans])
    words = dictionary.predict(np.asarray(images[rows], dtype=np.float64))
    owner = np.repeat(np.arange(len(spans)), lengths)
    np.add.at(out, (owner, words), 1.0)
    return out


def _histograms_from_cache(cache: SpinImageCache, identities: Sequence[str], dictionary,
                           jobs: int, scheduler: str | None, progress: bool) -> np.ndarray:
    n_words = dictionary.words_.shape[0]
    out = np.zeros((len(identities), n_words))
    groups = list(cache.by_chunk(identities).items())
    arguments = []
    for chunk, items in groups:
        path = cache.chunk_path(chunk)
        source = str(path) if path is not None else cache.chunk_images(chunk)
        arguments.append((source, [(start, stop) for _, start, stop in items], dictionary))

    def place(index: int, histograms: np.ndarray) -> None:
        positions = [position for position, _, _ in groups[index][1]]
        out[positions] = histograms

    run_jobs(_chunk_histograms, arguments, jobs=jobs if cache.directory is not None else 1,
             scheduler=scheduler if cache.directory is not None else None, progress=progress,
             desc="histograms", unit="chunk", on_result=place)
    return out


# -- the whole chain ------------------------------------------------------------
def _features_cache_path(cache_dir: Path, config: RepresentationConfig,
                         identities: Sequence[str | None]) -> Path:
    key = config_hash(FEATURES_CACHE_VERSION, config.to_dict(), config.descriptor().to_dict(),
                      descriptor_version(), dictionary_version(),
                      hashlib.sha1("\n".join(i or "-" for i in identities).encode()).hexdigest())
    return cache_dir / f"features-{key}.npz"


def compute_features(dataset: ViewDataset, config: RepresentationConfig | None = None,
                     cache_dir: str | Path | None = None, jobs: int = 1,
                     progress: bool = False, scheduler: str | None = None,
                     report: ExtractionReport | None = None,
                     batch_size: int = DEFAULT_BATCH) -> ViewFeatures:
    """Histograms of the views of ``dataset`` outside the exploration split, cached.

    The dictionary is fitted on the exploration split (see the module docstring), so
    the returned features never contain a view the dictionary saw. ``report`` (an
    :class:`ExtractionReport`) receives the extraction's figures, the skipped views
    and, under ``exploration``, the exploration split's view names.

    Raises
    ------
    DatasetError
        Every view skipped, or no exploration view gave a spin image.
    """
    config = config or RepresentationConfig()
    report = report if report is not None else ExtractionReport()
    records = dataset.records
    cache_root = Path(cache_dir) if cache_dir is not None else None
    identities: list[str | None] = []
    for record in records:
        try:
            identities.append(_identity(Path(record.path)))
        except OSError:
            identities.append(None)
    if cache_root is not None and all(identities):
        cached = _features_cache_path(cache_root, config, identities)
        if cached.exists():
            try:
                features = ViewFeatures.load(cached)
                meta = json.loads(cached.with_suffix(".json").read_text())
            except (DatasetError, OSError, ValueError) as exc:
                log.warning("recomputing unreadable feature cache %s: %s", cached, exc)
            else:
                log.info("view features from cache %s", cached)
                report.views, report.cached = len(records), len(records)
                report.exploration = list(meta.get("exploration", []))
                return features
    cache, identities = extract_spin_images(records, config, cache_root, jobs=jobs,
                                            scheduler=scheduler, progress=progress,
                                            batch_size=batch_size, report=report)
    present = np.asarray([ident is not None for ident in identities])
    if not present.any():
        raise DatasetError(f"every one of the {len(records)} view files was skipped; first: "
                           f"{report.skipped[0] if report.skipped else '?'}")
    instances = dataset.instances()
    explore = exploration_split(instances[present], config.exploration_fraction,
                                config.dictionary_seed)
    kept_index = np.flatnonzero(present)
    explore_index, teach_index = kept_index[explore], kept_index[~explore]
    if len(teach_index) == 0:
        raise DatasetError("no view left to teach after the exploration split")
    exploration_ids = [identities[i] for i in explore_index]
    if len(exploration_ids) == 0:
        raise DatasetError("the exploration split is empty: every object has a single view")
    from tqdm.auto import tqdm

    with tqdm(total=1, desc=f"dictionary (k-means, {len(exploration_ids)} exploration views)",
              unit="fit", disable=not progress) as bar:
        dictionary = _fit_from_cache(cache, exploration_ids, config)
        bar.update(1)
    teach_ids = [identities[i] for i in teach_index]
    histograms = _histograms_from_cache(cache, teach_ids, dictionary, jobs, scheduler, progress)
    empty = int((histograms.sum(axis=1) == 0).sum())
    if empty == len(histograms):
        raise DatasetError("no view gave any spin image: the clouds are empty or too sparse")
    if empty:
        log.warning("%d view(s) gave no spin image and get an empty histogram", empty)
    categories, keys = dataset.categories(), np.asarray([str(r.path) for r in records])
    features = ViewFeatures(histograms, categories[teach_index], instances[teach_index],
                            keys[teach_index])
    exploration = [str(records[i].path) for i in explore_index]
    report.exploration = exploration
    if cache_root is not None and all(identities):
        cached = _features_cache_path(cache_root, config, identities)
        features.save(cached)
        cached.with_suffix(".json").write_text(json.dumps({"exploration": exploration}))
    return features

