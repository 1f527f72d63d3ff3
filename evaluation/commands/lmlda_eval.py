"""``graspling lmlda-eval``: LM-LDA learned from the robot's own grasp trials."""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path

from ._options import add_config_argument, add_library_argument, add_parallel_arguments, load_config

log = logging.getLogger(__name__)


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "lmlda-eval", help="LM-LDA: classes and grasps from appearance, learned from grasp trials",
        description="Puts every object of the library on the table in several orientations, "
                    "executes the heuristic planner's first reachable grasps on each view "
                    "(the experience, also in DIR/memory), then, instance held out, reports "
                    "LM-LDA classification (train/test cues as the paper's Table II) and the "
                    "grasp success of LM-LDA's choice from appearance against the heuristic's. "
                    "Also, every category held out in turn, the grasp success of LM-LDA's choice "
                    "on objects of a category whose grasps it never learned. Writes "
                    "DIR/summary.json, DIR/lmlda.png, DIR/inferred_grasps.png and "
                    "DIR/inferred_grasps_unseen.png.")
    add_library_argument(p)
    p.add_argument("--categories", default=None, help="comma-separated categories to use")
    p.add_argument("--instances", type=int, default=None, metavar="N",
                   help="only categories with at least N objects, the first N of each by name "
                        "(e.g. the OCRTOC meshes, whose categories range from 1 to 12 objects)")
    p.add_argument("--selection", choices=("test", "dev"), default=None,
                   help="for the OCRTOC meshes: only the grasp trials' test or development "
                        "selection (experience for the trials' lmlda planner from the objects "
                        "it is not tested on)")
    p.add_argument("--orientations", type=int, default=None, help="views per object")
    p.add_argument("--grasps-per-view", type=int, default=None,
                   help="candidates executed on every view")
    p.add_argument("--runs", type=int, default=None, help="seeds of dictionary and sampler")
    p.add_argument("--experience", default=None, metavar="NPZ", action="append",
                   help="reuse the experience written by an earlier run (DIR/experience.npz); "
                        "given more than once, the runs' views are pooled")
    p.add_argument("--seed", type=int, default=0)
    add_parallel_arguments(p, "objects")
    add_config_argument(p, "lmlda_eval")
    p.add_argument("--out", required=True, help="output folder")
    p.set_defaults(handler=run)


def run(args) -> int:
    from graspling.memory import MemoryStore
    from graspling.sim.objects import load_library

    from ..lmlda_eval import (LMLDAEvalConfig, collect_experience, evaluate, experience_to_npz,
                              plot_inferred_grasps, plot_results, pooled_experience,
                              select_instances)
    from ..reporting import prepare_out, run_record, write_json

    config = load_config(args, LMLDAEvalConfig)
    overrides = {k: v for k, v in (("orientations", args.orientations),
                                   ("grasps_per_view", args.grasps_per_view),
                                   ("runs", args.runs)) if v is not None}
    config = config.replace(**overrides) if overrides else config
    out = prepare_out(args.out)
    start = time.perf_counter()
    if args.experience:
        views = pooled_experience(args.experience)
    else:
        categories = args.categories.split(",") if args.categories else None
        with MemoryStore(out / "memory") as store:
            library = load_library(args.library)
            if args.selection is not None:
                from ..grasp_trials import select_objects

                library = select_objects(library, len(library), args.selection)
            if args.instances is not None:
                library = select_instances(library, args.instances)
            views = collect_experience(library, config, seed=args.seed,
                                       jobs=args.jobs, scheduler=args.scheduler,
                                       memory=store.working, progress=True,
                                       categories=categories)
        experience_to_npz(views, out / "experience.npz")
    collected = time.perf_counter() - start
    result = evaluate(views, config, seed=args.seed)
    pooled = args.experience and [str(Path(p).resolve()) for p in args.experience]
    record = run_record("lmlda-eval", config.to_dict(), seed=args.seed, library=str(args.library),
                        experience=pooled, selection=args.selection)
    record.update({k: v for k, v in result.items() if k != "runs"}, runs=result["runs"],
                  experience_s=collected, total_s=time.perf_counter() - start)
    write_json(out / "summary.json", record)
    plot_results(result, out / "lmlda.png")
    plot_inferred_grasps(views, result, out / "inferred_grasps.png")
    plot_inferred_grasps(views, result, out / "inferred_grasps_unseen.png", key="unseen_examples")
    acc, grasp = result["accuracy"], result["grasp_success"]

    def show(d):
        return "n/a" if d["mean"] is None else f"{100 * d['mean']:.1f}±{100 * d['std']:.1f}%"

    print(f"{result['n_views']} views of {result['n_objects']} objects, "
          f"{result['executed_grasps']} grasps executed ({result['successful_grasps']} held)")
    print("classification (train/test): " + "  ".join(f"{k} {show(v)}" for k, v in acc.items()))
    print("training with both cues, appearance at test, minus appearance-only training: "
          + show(result["gain_both_over_appearance_training"]).replace("%", " points"))
    print("grasp success, instance held out: " + "  ".join(f"{k} {show(v)}"
                                                         for k, v in grasp.items())
          + f"  (LM-LDA - heuristic {show(result['grasp_gain'])})")
    print("grasp success, category held out: "
          + "  ".join(f"{k} {show(v)}" for k, v in result["grasp_success_unseen"].items())
          + f"  (LM-LDA - heuristic {show(result['grasp_gain_unseen'])})")
    print(f"wrote {Path(out) / 'summary.json'} and its PNGs ({json.dumps(record['chance'])} majority)")
    return 0
