"""Precision and recall of the segmentation over one parameter, on several labelled
scene folders at once (e.g. the mOSD learn split and a development seed of rendered
clutter), so a default is chosen on both together and the trade-off is seen.

    .venv/bin/python scripts/segmentation_sweep.py --folder learn=../shared/data/scenes/mosd/learn \\
        --folder dev=DEV --parameter convex.min_segment_points --values 30 50 100 --out DIR

``--parameter`` is a dotted path (or several, comma-separated, set to the same
value) into :class:`graspling.perception.DetectionConfig`
(``clustering.min_size``, ``prism.min_height``, ``convex.concavity_angle``...);
``--set`` fixes others for every run. Writes ``sweep.json`` and ``sweep.png``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from graspling.evaluation.reporting import pyplot, run_record, write_json
from graspling.evaluation.segmentation_eval import evaluate_directory
from graspling.perception.convex import ConvexSegmentationConfig
from graspling.perception.detection import DetectionConfig


def parse_value(text: str):
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    return {"true": True, "false": False}.get(text.lower(), text)


def with_setting(config: DetectionConfig, dotted: str, value) -> DetectionConfig:
    stage, _, name = dotted.partition(".")
    if not name:
        return config.replace(**{stage: value})
    part = getattr(config, stage)
    if stage == "convex" and part is None:
        part = ConvexSegmentationConfig()
    return config.replace(**{stage: part.replace(**{name: value})})


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--folder", action="append", required=True, metavar="NAME=DIR")
    parser.add_argument("--parameter", required=True)
    parser.add_argument("--values", nargs="+", required=True)
    parser.add_argument("--set", action="append", default=[], metavar="PATH=VALUE")
    parser.add_argument("--method", default="convex", choices=("convex", "euclidean"))
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--out", required=True)
    args = parser.parse_args(argv)
    folders = dict(f.split("=", 1) for f in args.folder)
    base = DetectionConfig()
    base = base.replace(clustering=base.clustering.replace(method=args.method))
    if args.method == "convex":
        base = base.replace(convex=ConvexSegmentationConfig())
    for item in args.set:
        path, _, value = item.partition("=")
        base = with_setting(base, path, parse_value(value))
    values = [parse_value(v) for v in args.values]
    results = {name: [] for name in folders}
    for value in values:
        config = base
        for path in args.parameter.split(","):  # several paths move together
            config = with_setting(config, path, value)
        for name, folder in folders.items():
            _, summary = evaluate_directory(folder, config, jobs=args.jobs, progress=False)
            summary.pop("failed_scenes", None)
            results[name].append({"value": value, **summary})
            print(f"{args.parameter} = {value!r:8}  {name:8s} precision {summary['object_precision']:.3f} "
                  f"recall {summary['object_recall']:.3f}", flush=True)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "sweep.json", {**run_record("segmentation-sweep", base, parameter=args.parameter,
                                                 values=values, folders=folders), "results": results})
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)
    x = values if numeric else list(range(len(values)))
    for k, (name, rows) in enumerate(results.items()):
        ax.plot(x, [r["object_precision"] for r in rows], "o-", color=f"C{k}", label=f"{name} precision")
        ax.plot(x, [r["object_recall"] for r in rows], "s--", color=f"C{k}", label=f"{name} recall")
    if not numeric:
        ax.set_xticks(x, [str(v) for v in values])
    ax.set_xlabel(args.parameter)
    ax.set_ylabel("object precision / recall (IoU >= 0.5, one to one)")
    ax.set_ylim(0, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"{args.method}: {args.parameter}")
    fig.tight_layout()
    fig.savefig(out / "sweep.png", dpi=100)
    plt.close(fig)
    print(f"wrote {out / 'sweep.json'}, {out / 'sweep.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
