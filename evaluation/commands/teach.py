"""``graspling teach``: the simulated-teacher evaluation (Sect. 8.2, Table 2, Fig. 4)."""

from __future__ import annotations

import json
import logging

from .._views import add_dataset_arguments, resolve_views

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
    p.add_argument("--jobs", type=int, default=1, help="parallel runs (joblib; -1: all cores)")
    p.add_argument("--scheduler", default=None,
                   help="address of a Dask distributed scheduler to run on (needs dask[distributed])")
    p.add_argument("--threshold", type=float, default=0.67, help="protocol threshold (CT)")
    p.add_argument("--breakpoint", type=int, default=100)
    p.add_argument("--unknown-threshold", type=float, default=0.75,
                   help="nb: Unknown below this normalised posterior (paper's CT = 0.75)")
    p.add_argument("--distance", choices=("euclidean", "manhattan", "chi2", "kl"), default="chi2",
                   help="knn: histogram distance")
    p.add_argument("--neighbors", type=int, default=1, help="knn: voting neighbours")
    p.add_argument("--out", required=True, help="output folder")
    p.set_defaults(handler=run)


def make_learner(args):
    from graspling.concepts import IncrementalNaiveBayes, InstanceBasedLearner

    if args.learner == "nb":
        return IncrementalNaiveBayes(unknown_threshold=args.unknown_threshold)
    return InstanceBasedLearner(n_neighbors=args.neighbors, distance=args.distance)


def run(args) -> int:
    from ..metrics import plot_protocol_figures, summarise, write_table, write_trace
    from ..reporting import prepare_out, run_record, write_json
    from ..teacher import TeacherConfig, run_experiments

    config = TeacherConfig(threshold=args.threshold, breakpoint=args.breakpoint)
    learner = make_learner(args)
    out = prepare_out(args.out)
    views, dataset_info = resolve_views(args, jobs=args.jobs)
    results = run_experiments(views, learner, runs=args.runs, seed=args.seed, jobs=args.jobs,
                              config=config, scheduler=args.scheduler, progress=True)
    summary = summarise(results)
    traces = out / "traces"
    traces.mkdir(exist_ok=True)
    for i, result in enumerate(results, start=1):
        write_trace(traces / f"run_{i:02d}.csv", result)
        write_json(traces / f"run_{i:02d}.json", {
            "seed": result.seed, "stop_reason": result.stop_reason, "metrics": result.metrics,
            "category_order": result.category_order, "introductions": result.introductions,
            "crossings": result.crossings})
    record = run_record("teach", {"teacher": config.to_dict(), "learner": args.learner,
                                  "learner_params": learner.get_params(), "runs": args.runs,
                                  "jobs": args.jobs, "scheduler": args.scheduler, **dataset_info},
                        seed=args.seed)
    record.update({"n_views": len(views), "n_categories": len(views.category_counts()),
                   "n_words": views.n_words, **summary})
    write_json(out / "summary.json", record)
    write_table(out / "table.csv", summary)
    plots = plot_protocol_figures(results, out, threshold=config.threshold,
                                  title=f"({args.learner})")
    m, s = summary["mean"], summary["std"]
    print(f"{len(results)} runs, {args.learner}: QCI {m['QCI']:.1f}±{s['QCI']:.1f}  "
          f"TLC {m['TLC']:.1f}±{s['TLC']:.1f}  AIC {m['AIC']:.2f}±{s['AIC']:.2f}  "
          f"GCA {100 * m['GCA']:.1f}%  ACA {100 * m['ACA']:.1f}%  stops "
          f"{json.dumps(summary['stop_reasons'])}")
    print(f"wrote {out / 'summary.json'}, {out / 'table.csv'}, {len(plots)} plots, {traces}/")
    return 0
