"""``graspling teach``: the simulated-teacher evaluation (Sect. 8.2, Table 2, Fig. 4)."""

from __future__ import annotations

import json
import logging
import time

from .._views import add_dataset_arguments, resolve_views
from ._options import add_parallel_arguments

log = logging.getLogger(__name__)


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "teach", help="open-ended evaluation with the simulated teacher (TLC/QCI/AIC/GCA/ACA)",
        description="Runs independent simulated-teacher experiments (different category orders) "
                    "and writes DIR/summary.json, DIR/table.csv (Table 2 layout), DIR/traces/ "
                    "and the Fig. 4 plots as PNG.")
    add_dataset_arguments(p)
    p.add_argument("--learner", choices=("nb", "knn"), default="nb",
                   help="nb: incremental Naive Bayes; knn: instance-based (stored views)")
    p.add_argument("--runs", type=int, default=10)
    p.add_argument("--seed", type=int, default=0)
    add_parallel_arguments(p, what="feature extraction and runs")
    p.add_argument("--threshold", type=float, default=0.67, help="protocol threshold (CT)")
    p.add_argument("--breakpoint", type=int, default=100)
    p.add_argument("--unknown-threshold", type=float, default=0.75,
                   help="nb: Unknown below this normalised posterior (paper's CT = 0.75)")
    p.add_argument("--distance", choices=("euclidean", "manhattan", "chi2", "kl"), default="chi2",
                   help="knn: histogram distance")
    p.add_argument("--neighbors", type=int, default=1, help="knn: voting neighbours")
    p.add_argument("--memory", default=None, metavar="DIR",
                   help="learn through the Perceptual Memory (LevelDB, one store per run under "
                        "DIR); a killed teach started again with the same DIR resumes where it "
                        "stopped")
    p.add_argument("--out", required=True, help="output folder")
    p.set_defaults(handler=run)


def make_learner(args):
    from graspling.concepts import IncrementalNaiveBayes, InstanceBasedLearner

    if args.learner == "nb":
        return IncrementalNaiveBayes(unknown_threshold=args.unknown_threshold)
    return InstanceBasedLearner(n_neighbors=args.neighbors, distance=args.distance)


def run(args) -> int:
    from ..metrics import (confusions, plot_protocol_figures, summarise, write_confusions,
                           write_table, write_trace)
    from ..reporting import prepare_out, run_record, write_json
    from ..teacher import TeacherConfig, run_experiments

    config = TeacherConfig(threshold=args.threshold, breakpoint=args.breakpoint)
    learner = make_learner(args)
    out = prepare_out(args.out)
    start, cpu0 = time.perf_counter(), time.process_time()
    views, dataset_info = resolve_views(args, jobs=args.jobs, scheduler=args.scheduler)
    features_s, features_cpu = time.perf_counter() - start, time.process_time() - cpu0
    exploration = dataset_info.pop("exploration_views", None)
    if exploration:
        (out / "exploration_views.txt").write_text("\n".join(exploration) + "\n")
    skipped = dataset_info.get("extraction", {}).get("skipped", [])
    for item in skipped:
        print(f"skipped view {item['view']}: {item['reason']}")
    start, cpu0 = time.perf_counter(), time.process_time()
    results = run_experiments(views, learner, runs=args.runs, seed=args.seed, jobs=args.jobs,
                              config=config, scheduler=args.scheduler, progress=True,
                              memory=args.memory)
    runs_s, runs_cpu = time.perf_counter() - start, time.process_time() - cpu0
    summary = summarise(results)
    traces = out / "traces"
    traces.mkdir(exist_ok=True)
    for i, result in enumerate(results, start=1):
        write_trace(traces / f"run_{i:02d}.csv", result)
        write_json(traces / f"run_{i:02d}.json", {
            "seed": result.seed, "stop_reason": result.stop_reason, "metrics": result.metrics,
            "category_order": result.category_order, "introductions": result.introductions,
            "crossings": result.crossings,
            "last_phase_confusions": confusions([result], last_phase_only=True)[:10]})
    record = run_record("teach", {"teacher": config.to_dict(), "learner": args.learner,
                                  "learner_params": learner.get_params(), "runs": args.runs,
                                  "jobs": args.jobs, "scheduler": args.scheduler,
                                  "memory": args.memory, **dataset_info},
                        seed=args.seed)
    record.update({"n_views": len(views), "n_categories": len(views.category_counts()),
                   "n_words": views.n_words, "skipped_views": skipped,
                   "exploration_views": len(exploration or []),
                   "seconds": {"features": features_s, "features_cpu_main": features_cpu,
                               "runs": runs_s, "runs_cpu_main": runs_cpu}, **summary})
    write_json(out / "summary.json", record)
    write_table(out / "table.csv", summary)
    write_confusions(out / "confusions.csv", results)
    plots = plot_protocol_figures(results, out, threshold=config.threshold,
                                  title=f"({args.learner})")
    m, s = summary["mean"], summary["std"]
    print(f"{len(results)} runs, {args.learner}: QCI {m['QCI']:.1f}±{s['QCI']:.1f}  "
          f"TLC {m['TLC']:.1f}±{s['TLC']:.1f}  AIC {m['AIC']:.2f}±{s['AIC']:.2f}  "
          f"GCA {100 * m['GCA']:.1f}%  ACA {100 * m['ACA']:.1f}%  Unknown "
          f"{100 * m['unknown_rate']:.1f}%  stops {json.dumps(summary['stop_reasons'])}")
    print(f"{len(views)} views taught/asked, {len(exploration or [])} set aside for the "
          f"dictionary, {len(skipped)} skipped; features {features_s:.1f} s, runs {runs_s:.1f} s")
    print(f"wrote {out / 'summary.json'}, {out / 'table.csv'}, {len(plots)} plots, {traces}/")
    return 0
