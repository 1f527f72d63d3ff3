"""Planning time of the grasp planner per object (target: under 5 ms).

For synthetic objects of realistic size and point count (a can, a bottle, a
mug-sized box, a lying box, a plate, a long box that needs the fallback) this
times ``plan_grasps`` (median of repeats), against two baselines in the same
process: the same planner with the per-slice statistics computed by the plain
per-slice loop (``slice_statistics_reference``), and the centroid-top baseline
grasp. Prints a table and writes ``grasping.json`` to ``--out``.

    .venv/bin/python benchmarks/grasping.py --out out/bench
"""

from __future__ import annotations

import argparse
import logging
import statistics
import sys
import time
from pathlib import Path
from unittest import mock

import graspling.grasping.strategies as strategies
import numpy as np
from graspling.evaluation.reporting import run_record, write_json
from graspling.grasping import GraspConfig, centroid_top_grasp, plan_grasps
from graspling.perception.synthetic import box_surface, cylinder_surface, plate_surface
from graspling.perception.types import TablePlane

logger = logging.getLogger("benchmarks.grasping")


def objects(n_points: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
    return {
        "can": cylinder_surface(0.033, 0.12, n=n_points, rng=rng),
        "bottle": cylinder_surface(0.035, 0.25, n=n_points, rng=rng, xy=(0.6, 0.1)),
        "cereal_box": box_surface((0.19, 0.07, 0.28), n=n_points, rng=rng, yaw=0.4),
        "lying_box": box_surface((0.10, 0.05, 0.07), n=n_points, rng=rng, yaw=-0.3),
        "plate": plate_surface(0.12, 0.025, n=n_points, rng=rng, xy=(0.45, -0.1)),
        "long_box_fallback": box_surface((0.20, 0.04, 0.08), n=n_points, rng=rng),
    }


def median_time(fn, repeats: int) -> float:
    fn()  # warm caches
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - start)
    return statistics.median(samples)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out/bench")
    parser.add_argument("--repeats", type=int, default=50)
    parser.add_argument("--points", type=int, nargs="+", default=[1000, 5000, 20000])
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    table = TablePlane([0.0, 0.0, 1.0], 0.0)
    config = GraspConfig()
    rows = []
    print(f"{'object':<20}{'points':>8}{'strategy':>17}{'plan ms':>10}"
          f"{'naive ms':>10}{'speed-up':>10}{'centroid ms':>13}")
    for n_points in args.points:
        rng = np.random.default_rng(args.seed)
        for name, points in objects(n_points, rng).items():
            plan = plan_grasps(points, table, config=config)
            fast = median_time(lambda: plan_grasps(points, table, config=config), args.repeats)
            with mock.patch.object(strategies, "slice_statistics",
                                   strategies.slice_statistics_reference):
                naive_plan = plan_grasps(points, table, config=config)
                naive = median_time(lambda: plan_grasps(points, table, config=config),
                                    args.repeats)
            assert np.allclose(naive_plan.best.position, plan.best.position)
            baseline = median_time(lambda: centroid_top_grasp(points, table, config=config),
                                   args.repeats)
            row = {"object": name, "points": n_points,
                   "chosen_strategy": plan.chosen_strategy.value,
                   "strategy": plan.best.strategy.value, "candidates": len(plan.grasps),
                   "plan_ms": fast * 1e3, "naive_loop_ms": naive * 1e3,
                   "speedup_vs_naive": naive / fast, "centroid_baseline_ms": baseline * 1e3}
            rows.append(row)
            print(f"{name:<20}{n_points:>8}{row['strategy']:>17}{row['plan_ms']:>10.3f}"
                  f"{row['naive_loop_ms']:>10.3f}{row['speedup_vs_naive']:>10.2f}"
                  f"{row['centroid_baseline_ms']:>13.3f}")
    worst = max(r["plan_ms"] for r in rows)
    typical = [r["plan_ms"] for r in rows if r["points"] <= 5000]
    summary = {"max_plan_ms": worst,
               "max_plan_ms_up_to_5000_points": max(typical) if typical else None,
               "target_ms": 5.0, "meets_target": worst < 5.0}
    print(f"worst planning time {worst:.3f} ms (target < 5 ms): "
          f"{'met' if summary['meets_target'] else 'NOT met'}")
    out = Path(args.out)
    write_json(out / "grasping.json", {
        **run_record("benchmarks/grasping.py", config.to_dict(), seed=args.seed,
                     repeats=args.repeats),
        "summary": summary, "rows": rows})
    print(f"wrote {out / 'grasping.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
