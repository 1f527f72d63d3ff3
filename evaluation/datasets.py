"""Datasets of labelled object views: the loaders and a synthetic generator.

Layouts read as they are:

- **Washington RGB-D Object Dataset** (and Graspling's rendered sets, written the
  same way): ``ROOT/category/category_instance/category_instance_*.pcd``. Its
  cropped variant (``*_depthcrop.png`` with ``*_maskcrop.png`` and ``*_loc.txt``
  beside it) is read too: the depth crop is back-projected with the Kinect
  intrinsics the dataset was captured with (focal length 570.3 px, principal
  point (320, 240), depth in mm), keeping the pixels of the object mask.
- **Generic**: ``ROOT/category/instance/*.pcd|*.ply``.
- **Built-in**: the simulation's rendered view set (``builtin``), in the Washington
  layout, rendered once and cached by the simulator.

:func:`synthetic_views` makes histograms straight away (no clouds): per category a
multinomial word prototype drawn from a seed, per instance a perturbation of it,
per view a multinomial draw, for tests and benchmarks of the learning side alone.
"""

from __future__ import annotations

import dataclasses
import logging
import re
from pathlib import Path
from typing import Any

import numpy as np

from graspling.errors import CloudFormatError, DatasetError

from .view_features import ViewFeatures

log = logging.getLogger(__name__)

__all__ = ["ViewRecord", "ViewDataset", "load_dataset", "builtin_dataset", "synthetic_views",
           "read_depth_crop", "read_view_file", "WASHINGTON_INTRINSICS"]

CLOUD_SUFFIXES = (".pcd", ".ply")
DEPTH_CROP = "_depthcrop.png"
#: Kinect intrinsics of the Washington RGB-D Object Dataset: fx = fy, cx, cy (pixels).
WASHINGTON_INTRINSICS = (570.3, 320.0, 240.0)


@dataclasses.dataclass(frozen=True, slots=True)
class ViewRecord:
    """One object view on disk: its file, category, object instance and view name.

    Slotted: a Washington-sized dataset lists a quarter of a million of them."""

    path: Path
    category: str
    instance: str
    view: str
    kind: str = "cloud"  # "cloud" (PCD/PLY) or "depthcrop" (Washington cropped PNGs)


@dataclasses.dataclass(frozen=True)
class ViewDataset:
    """The views of a dataset folder, in a stable order (category, instance, view)."""

    root: Path
    layout: str
    records: tuple[ViewRecord, ...]

    def __len__(self) -> int:
        return len(self.records)

    def categories(self) -> np.ndarray:
        return np.asarray([r.category for r in self.records], dtype=str)

    def instances(self) -> np.ndarray:
        return np.asarray([f"{r.category}/{r.instance}" for r in self.records], dtype=str)

    def category_counts(self) -> dict[str, int]:
        counts: dict[str, int] = {}
        for r in self.records:
            counts[r.category] = counts.get(r.category, 0) + 1
        return counts

    def every_nth_view(self, per_instance: int) -> "ViewDataset":
        """At most ``per_instance`` views of each object, evenly spaced in view order.

        Washington-style captures turn the object on a turntable, so evenly spaced
        views keep the spread of viewpoints while cutting the cost.

        Examples
        --------
        >>> ds = ViewDataset(Path("."), "generic", tuple(
        ...     ViewRecord(Path(f"{i}.pcd"), "mug", "mug_1", str(i)) for i in range(10)))
        >>> [r.view for r in ds.every_nth_view(3).records]
        ['0', '4', '9']
        """
        if per_instance < 1:
            raise DatasetError(f"per_instance must be at least 1, got {per_instance}")
        groups: dict[tuple[str, str], list[ViewRecord]] = {}
        for record in self.records:
            groups.setdefault((record.category, record.instance), []).append(record)
        kept = []
        for records in groups.values():
            if len(records) <= per_instance:
                kept.extend(records)
            else:
                index = np.unique(np.round(np.linspace(0, len(records) - 1, per_instance)))
                kept.extend(records[int(i)] for i in index)
        return ViewDataset(self.root, self.layout, tuple(kept))

    def read_view(self, record: ViewRecord):
        """The view's cloud as a :class:`graspling.perception.types.PointCloud`."""
        return read_view_file(record.path, record.kind)


def read_view_file(path: str | Path, kind: str = "cloud"):
    """One view file as a :class:`~graspling.perception.types.PointCloud`: a PCD/PLY cloud
    (``kind="cloud"``) or a Washington depth crop (``kind="depthcrop"``).

    Raises
    ------
    CloudFormatError
        The file is missing or cannot be parsed.
    """
    if kind == "depthcrop":
        return read_depth_crop(path)
    from graspling.perception import read_cloud

    return read_cloud(path)


def _natural_key(text: str) -> list[Any]:
    return [int(part) if part.isdigit() else part for part in re.split(r"(\d+)", text)]


def _instance_views(folder: Path) -> tuple[list[Path], str]:
    clouds = sorted((p for p in folder.iterdir() if p.is_file()
                     and p.suffix.lower() in CLOUD_SUFFIXES), key=lambda p: _natural_key(p.name))
    if clouds:
        return clouds, "cloud"
    crops = sorted((p for p in folder.iterdir() if p.name.endswith(DEPTH_CROP)),
                   key=lambda p: _natural_key(p.name))
    return crops, "depthcrop"


def load_dataset(path: str | Path, min_views: int = 4) -> ViewDataset:
    """Read a dataset folder (Washington or generic layout; ``"builtin"`` renders the
    simulator's set).

    Parameters
    ----------
    path : path or ``"builtin"``
    min_views : int
        Views every category needs (the protocol's 3 to teach and 1 to ask).

    Raises
    ------
    DatasetError
        Missing folder, no views at all, or a category with fewer than ``min_views``.
    """
    if str(path) == "builtin":
        return builtin_dataset(min_views=min_views)
    root = Path(path)
    if not root.is_dir():
        raise DatasetError(f"dataset folder not found: {root}")
    records: list[ViewRecord] = []
    prefixed = total_instances = 0
    for category_dir in sorted((p for p in root.iterdir() if p.is_dir()
                                and not p.name.startswith(".")), key=lambda p: _natural_key(p.name)):
        category = category_dir.name
        for instance_dir in sorted((p for p in category_dir.iterdir() if p.is_dir()),
                                   key=lambda p: _natural_key(p.name)):
            files, kind = _instance_views(instance_dir)
            if not files:
                continue
            total_instances += 1
            prefixed += instance_dir.name.startswith(f"{category}_")
            for f in files:
                name = f.name[:-len(DEPTH_CROP)] if kind == "depthcrop" else f.stem
                view = name[len(instance_dir.name) + 1:] if name.startswith(
                    instance_dir.name + "_") else name
                records.append(ViewRecord(f, category, instance_dir.name, view, kind))
    if not records:
        raise DatasetError(f"empty dataset: no category/instance/*.pcd|*.ply (or Washington "
                           f"*{DEPTH_CROP}) views under {root}")
    layout = "washington" if prefixed == total_instances else "generic"
    dataset = ViewDataset(root, layout, tuple(records))
    _check_counts(dataset, min_views)
    log.info("%s: %d views, %d categories, %s layout", root, len(records),
             len(dataset.category_counts()), layout)
    return dataset


def _check_counts(dataset: ViewDataset, min_views: int) -> None:
    few = {c: n for c, n in dataset.category_counts().items() if n < min_views}
    if few:
        listing = ", ".join(f"{c} ({n})" for c, n in sorted(few.items()))
        raise DatasetError(f"{dataset.root}: categor{'y' if len(few) == 1 else 'ies'} with fewer "
                           f"than {min_views} views: {listing}")


def builtin_dataset(min_views: int = 4, cache_dir: str | Path | None = None) -> ViewDataset:
    """The simulator's built-in rendered view set (rendered once, then cached by ``sim``)."""
    try:
        import graspling.sim as sim
    except ImportError as exc:  # pragma: no cover - sim ships with Graspling
        raise DatasetError(f"the built-in dataset needs the sim package: {exc}") from exc
    render = None
    for name in ("builtin_dataset", "builtin_view_dataset", "render_builtin_dataset"):
        render = getattr(sim, name, None)
        if render is not None:
            break
    if render is None:
        raise DatasetError("the built-in dataset is not available: this build's sim package has "
                           "no view-dataset renderer (render one with `graspling render-dataset "
                           "--objects builtin --out DIR` and pass --dataset DIR)")
    folder = render(cache_dir=cache_dir) if cache_dir is not None else render()
    return load_dataset(Path(folder), min_views=min_views)


def read_depth_crop(depth_path: str | Path, intrinsics=WASHINGTON_INTRINSICS):
    """Back-project a Washington ``*_depthcrop.png`` (16-bit, mm) to a PointCloud in metres.

    The crop's top-left pixel in the 640 x 480 image is read from ``*_loc.txt``
    (``x,y``); pixels outside ``*_maskcrop.png`` (when present) and zero depths
    are dropped.
    """
    import cv2

    from graspling.perception.types import PointCloud

    depth_path = Path(depth_path)
    stem = depth_path.name[:-len(DEPTH_CROP)]
    depth = cv2.imread(str(depth_path), cv2.IMREAD_UNCHANGED)
    if depth is None or depth.ndim != 2:
        raise CloudFormatError(f"cannot read depth crop {depth_path} (need a 16-bit PNG)")
    loc_path = depth_path.with_name(stem + "_loc.txt")
    x0 = y0 = 0
    if loc_path.exists():
        try:
            x0, y0 = (int(float(v)) for v in re.split(r"[,\s]+", loc_path.read_text().strip())[:2])
        except ValueError as exc:
            raise CloudFormatError(f"{loc_path}: expected 'x,y', got "
                                   f"{loc_path.read_text()[:40]!r}") from exc
    valid = depth > 0
    mask_path = depth_path.with_name(stem + "_maskcrop.png")
    if mask_path.exists():
        mask = cv2.imread(str(mask_path), cv2.IMREAD_GRAYSCALE)
        if mask is not None and mask.shape == depth.shape:
            valid &= mask > 0
    rows, cols = np.nonzero(valid)
    z = depth[rows, cols].astype(np.float64) / 1000.0
    f, cx, cy = intrinsics
    x = (cols + x0 - cx) * z / f
    y = (rows + y0 - cy) * z / f
    return PointCloud(np.column_stack([x, y, z]))


def synthetic_views(n_categories: int = 37, instances_per_category: int = 3,
                    views_per_instance: int = 30, n_words: int = 90,
                    keypoints: tuple[int, int] = (40, 160), concentration: float = 1.0,
                    instance_spread: float = 0.5, seed: int = 0) -> ViewFeatures:
    """Seeded synthetic view histograms with a category/instance structure.

    Category ``k`` has a word prototype ``p_k ~ Dirichlet(concentration)``; each of its
    instances mixes it with a fresh draw, ``(1 - instance_spread) p_k +
    instance_spread q``; each view draws ``m ~ U(keypoints)`` words from its instance.
    Smaller ``concentration`` and ``instance_spread`` make categories easier.

    Examples
    --------
    >>> v = synthetic_views(n_categories=3, instances_per_category=2, views_per_instance=5)
    >>> v.histograms.shape, sorted(v.category_counts().values())
    ((30, 90), [10, 10, 10])
    """
    if n_categories < 1 or instances_per_category < 1 or views_per_instance < 1 or n_words < 1:
        raise DatasetError("synthetic_views: every count must be at least 1")
    rng = np.random.default_rng(seed)
    rows, categories, instances, keys = [], [], [], []
    for k in range(n_categories):
        name = f"category{k:02d}"
        prototype = rng.dirichlet(np.full(n_words, concentration))
        for i in range(instances_per_category):
            mix = (1 - instance_spread) * prototype + instance_spread * rng.dirichlet(
                np.full(n_words, concentration))
            counts = rng.integers(keypoints[0], keypoints[1] + 1, size=views_per_instance)
            for v, m in enumerate(counts):
                rows.append(rng.multinomial(m, mix))
                categories.append(name)
                instances.append(f"{name}/{name}_{i + 1}")
                keys.append(f"{name}/{name}_{i + 1}/{name}_{i + 1}_{v + 1}")
    return ViewFeatures(np.asarray(rows, dtype=np.float64), np.asarray(categories),
                        np.asarray(instances), np.asarray(keys))
