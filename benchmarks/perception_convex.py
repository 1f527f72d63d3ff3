"""Speed of the convex segmentation stage, and of the whole detection chain with it.

On the labelled mOSD learn scenes (and PCL's two tabletop scenes): the median over
``--repeats`` runs of :func:`graspling.perception.detect_objects` from the cloud in memory to
the object candidates, with ``method="convex"`` against the Euclidean clustering of
the same chain in the same process (the baseline), the pipeline's own stage split
(preprocess, table, prism, clustering, constraints), and inside the convex stage the
split of :func:`graspling.perception.convex.segment_convex` (voxels, normals, adjacency,
patches, convexity, segments, stacks, containers, occlusions, labels) on the same
points above the table. The machine is shared: the load average is recorded, and
beside the wall-clock times the process CPU time of each call (what the call costs
on a free core; Open3D's threads add theirs to it).

    .venv/bin/python benchmarks/perception_convex.py --out out/bench
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path

import numpy as np
from _common import SHARED_DATA
from graspling.perception import (
    ClusteringConfig,
    DetectionConfig,
    detect_objects,
    find_table,
    preprocess,
    prism_mask,
    read_cloud,
    table_hull,
)
from graspling.perception.convex import segment_convex

PCL_SCENES = ("table_scene_mug_stereo_textured.pcd", "milk_cartoon_all_small_clorox.pcd")
CHAIN_STAGES = ("preprocess", "table", "prism", "clustering", "constraints", "total")


def points_above(cloud, config: DetectionConfig):
    """The chain up to the segmentation, as :func:`detect_objects` runs it."""
    down = preprocess(cloud, config.preprocess).downsampled
    fit = find_table(down, config.table)
    hull = table_hull(fit.plane, down.points[fit.inliers])
    rest = np.setdiff1d(np.arange(len(down)), fit.inliers)
    rest = rest[prism_mask(down.points[rest], hull, config.prism)]
    return down.select(rest), fit.plane


def bench_cloud(cloud, repeats: int) -> dict:
    out = {}
    for method in ("euclidean", "convex"):
        config = DetectionConfig(clustering=ClusteringConfig(method=method))
        runs = []
        for _ in range(repeats):
            timings: dict[str, float] = {}
            cpu = time.process_time()
            detect_objects(cloud, config, timings=timings)
            timings["cpu"] = time.process_time() - cpu
            runs.append(timings)
        out[method] = {stage: 1000.0 * statistics.median(r[stage] for r in runs)
                       for stage in CHAIN_STAGES + ("cpu",)}
    above, plane = points_above(cloud, DetectionConfig())
    steps = [segment_convex(above, plane).timings for _ in range(repeats)]
    out["convex_steps"] = {k: 1000.0 * statistics.median(s[k] for s in steps) for k in steps[0]}
    out["points_above"] = len(above)
    return out


def summarise(per_scene: dict) -> dict:
    def column(method, stage):
        return [r[method][stage] for r in per_scene.values()]

    summary = {}
    for method in ("euclidean", "convex"):
        summary[method] = {stage: {"median": float(np.median(column(method, stage))),
                                   "p90": float(np.percentile(column(method, stage), 90)),
                                   "max": float(np.max(column(method, stage)))}
                           for stage in CHAIN_STAGES + ("cpu",)}
    steps = list(next(iter(per_scene.values()))["convex_steps"])
    summary["convex_steps_median"] = {k: float(np.median([r["convex_steps"][k]
                                                          for r in per_scene.values()]))
                                      for k in steps}
    summary["convex_over_euclidean_total"] = (summary["convex"]["total"]["median"]
                                              / summary["euclidean"]["total"]["median"])
    return summary


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out/bench")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--scenes", type=int, default=45, help="first N mOSD learn scenes")
    args = parser.parse_args(argv)
    mosd = SHARED_DATA / "scenes" / "mosd" / "learn"
    if not mosd.is_dir():
        print(f"real data not available: {mosd}")
        return 1
    per_scene = {}
    for i in range(args.scenes):
        path = mosd / f"learn{i}.pcd"
        per_scene[path.name] = bench_cloud(read_cloud(path), args.repeats)
    pcl = {}
    for name in PCL_SCENES:
        path = SHARED_DATA / "scenes" / "pcl" / name
        if path.exists():
            pcl[name] = bench_cloud(read_cloud(path), args.repeats)
    summary = summarise(per_scene)
    load = os.getloadavg()
    result = {"benchmark": "perception_convex", "python": platform.python_version(),
              "machine": platform.machine(), "cpus": os.cpu_count(),
              "load_average_1_5_15min": load, "repeats": args.repeats,
              "mosd_learn": summary, "mosd_scenes": per_scene, "pcl_scenes": pcl}
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "perception_convex.json").write_text(json.dumps(result, indent=2) + "\n")

    print(f"detect_objects on {len(per_scene)} mOSD learn scenes, cloud in memory to "
          f"candidates (ms; median / 90th percentile / max over scenes of the median of "
          f"{args.repeats} runs):")
    for method in ("euclidean", "convex"):
        row = summary[method]
        stages = ", ".join(f"{s} {row[s]['median']:.1f}" for s in CHAIN_STAGES[:-1])
        print(f"  {method:9s} total {row['total']['median']:.1f} / {row['total']['p90']:.1f} / "
              f"{row['total']['max']:.1f}   ({stages}); CPU time {row['cpu']['median']:.1f} / "
              f"{row['cpu']['p90']:.1f} / {row['cpu']['max']:.1f}")
    print(f"  convex / euclidean total: {summary['convex_over_euclidean_total']:.2f}x")
    steps = summary["convex_steps_median"]
    print("  inside the convex stage (median ms): "
          + ", ".join(f"{k} {v:.1f}" for k, v in steps.items())
          + f" = {sum(steps.values()):.1f}")
    for name, row in pcl.items():
        print(f"  {name}: euclidean {row['euclidean']['total']:.1f} ms, convex "
              f"{row['convex']['total']:.1f} ms ({row['points_above']} points above the table)")
    print(f"load average during the run (1/5/15 min): {load[0]:.1f} / {load[1]:.1f} / "
          f"{load[2]:.1f} on {os.cpu_count()} cores")
    print(f"wrote {out / 'perception_convex.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
