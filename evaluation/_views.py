"""Resolving a ``--dataset`` argument to labelled view histograms (shared by commands)."""

from __future__ import annotations

from pathlib import Path

from graspling.paths import cache_dir

from .datasets import load_dataset, synthetic_views
from .features import ExtractionReport, RepresentationConfig, compute_features
from .view_features import ViewFeatures

SYNTHETIC = "synthetic"


def default_cache_dir() -> Path:
    """Feature cache: ``features/`` under ``$GRASPLING_CACHE`` or ``~/.cache/graspling``
    (the root the simulator caches its rendered sets in)."""
    return cache_dir("features")


def add_dataset_arguments(parser, representation: bool = True) -> None:
    parser.add_argument("--dataset", required=True,
                        help="a dataset folder (Washington or category/instance/*.pcd|ply "
                             "layout), 'builtin' (the simulator's rendered set), a features "
                             ".npz written by Graspling, or 'synthetic' (seeded synthetic "
                             "histograms, 37 categories)")
    parser.add_argument("--cache-dir", type=Path, default=None,
                        help="feature cache folder (default features/ under $GRASPLING_CACHE "
                             "or ~/.cache/graspling)")
    if representation:
        defaults = RepresentationConfig()
        parser.add_argument("--voxel-size", type=float, default=defaults.voxel_size)
        parser.add_argument("--dictionary-size", type=int, default=defaults.dictionary_size)
        parser.add_argument("--image-width", type=int, default=defaults.image_width)
        parser.add_argument("--support-length", type=float, default=defaults.support_length)
        parser.add_argument("--exploration-fraction", type=float,
                            default=defaults.exploration_fraction,
                            help="share of each object's views set aside to fit the visual-word "
                                 "dictionary; they are never asked (default %(default)s)")


def representation_from_args(args) -> RepresentationConfig:
    return RepresentationConfig(voxel_size=args.voxel_size, dictionary_size=args.dictionary_size,
                                image_width=args.image_width, support_length=args.support_length,
                                dictionary_seed=int(getattr(args, "seed", 0) or 0),
                                exploration_fraction=args.exploration_fraction)


def resolve_views(args, jobs: int = 1, progress: bool = True, scheduler: str | None = None
                  ) -> tuple[ViewFeatures, dict]:
    """The histograms named by ``args.dataset`` and a description for the run record.

    For a folder of clouds the description holds the extraction's figures
    (``extraction``: views computed, cached, skipped with their reasons, seconds) and
    the exploration split the dictionary was fitted on (``exploration_views``).
    """
    dataset = str(args.dataset)
    if dataset == SYNTHETIC:
        return synthetic_views(seed=int(args.seed)), {"dataset": SYNTHETIC, "seed": int(args.seed)}
    if dataset.endswith(".npz"):
        return ViewFeatures.load(dataset), {"dataset": dataset, "kind": "features"}
    config = representation_from_args(args)
    views = load_dataset(dataset)
    cache = args.cache_dir or default_cache_dir()
    report = ExtractionReport()
    features = compute_features(views, config, cache_dir=cache, jobs=jobs, progress=progress,
                                scheduler=scheduler, report=report)
    return features, {"dataset": str(views.root), "layout": views.layout,
                      "representation": config.to_dict(), "cache_dir": str(cache),
                      "extraction": report.to_dict(), "exploration_views": report.exploration}
