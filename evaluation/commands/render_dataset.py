"""``graspling render-dataset``: render an object library from many viewpoints into a
Washington-layout view dataset (see :mod:`graspling.sim.render`)."""

from __future__ import annotations

import argparse
import contextlib
import json
import time
from pathlib import Path

from ._options import add_library_argument, add_parallel_arguments


def run(args: argparse.Namespace) -> int:
    from graspling.sim.render import RenderConfig, render_dataset

    from ..reporting import pyplot, write_json

    config = RenderConfig(views_per_object=args.views_per_object, distance=args.distance)
    if args.no_noise:
        config = config.replace(noise=config.noise.replace(enabled=False))
    if args.full_frame:
        config = config.replace(region_only=False)
    categories = args.categories.split(",") if args.categories else None
    start = time.perf_counter()
    with contextlib.ExitStack() as stack:
        if args.scheduler:  # the same joblib calls, on the Dask cluster's workers
            from joblib import parallel_config

            from ..parallel import dask_client

            stack.enter_context(dask_client(args.scheduler))
            stack.enter_context(parallel_config(backend="dask"))
        jobs = -1 if args.scheduler and args.jobs == 1 else args.jobs
        out = render_dataset(args.library, args.out, seed=args.seed, jobs=jobs, config=config,
                             categories=categories, progress=not args.quiet)
    seconds = time.perf_counter() - start
    manifest = json.loads((Path(out) / "manifest.json").read_text())
    summary = manifest["summary"]
    manifest["seconds"] = seconds
    write_json(Path(out) / "manifest.json", manifest)
    _plot_iou(pyplot(), manifest, Path(out) / "crop_iou.png")
    print(f"{summary['written']} of {summary['views']} views of {summary['objects']} objects "
          f"({summary['categories']} categories) in {out}  "
          f"[{summary['cached_objects']} cached, mean IoU {summary['mean_iou']:.3f}, {seconds:.1f} s]")
    return 0


def _plot_iou(plt, manifest: dict, path: Path) -> None:
    """Crop quality per category: IoU of the detected crop against the true mask."""
    by_category: dict[str, list[float]] = {}
    for obj in manifest["objects"]:
        by_category.setdefault(obj["category"], []).extend(
            v["iou"] for v in obj["views"] if v.get("status") == "ok")
    names = sorted(by_category)
    fig, ax = plt.subplots(figsize=(max(6, 0.5 * len(names) + 2), 4))
    ax.boxplot([by_category[n] or [0.0] for n in names])
    ax.set_xticks(range(1, len(names) + 1), names, rotation=45, ha="right")
    ax.set_ylabel("IoU of crop vs ground-truth mask")
    ax.set_ylim(0, 1)
    ax.set_title(f"render-dataset: {manifest['summary']['written']} views, seed {manifest['seed']}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "render-dataset", help="render objects from many viewpoints into a view dataset",
        description="Render every object of a library from turntable viewpoints (several "
                    "elevations, evenly spaced azimuths), crop each view with the detection "
                    "chain and write category/category_instance/category_instance_E_A.pcd "
                    "plus manifest.json. Re-running with the same settings skips finished objects.")
    add_library_argument(parser, legacy_objects=True)
    parser.add_argument("--views-per-object", type=int, default=18)
    parser.add_argument("--distance", type=float, default=0.8, help="camera distance in metres")
    parser.add_argument("--categories", default=None, help="comma-separated categories to render")
    parser.add_argument("--no-noise", action="store_true", help="render exact depth")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--full-frame", action="store_true",
                        help="render the whole image for every view, not only the object's region")
    add_parallel_arguments(parser, "objects")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.add_argument("--out", default="out/dataset")
    parser.set_defaults(handler=run)
