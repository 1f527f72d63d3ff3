"""``graspling sweep``: Table 1, the offline evaluation of Sect. 8.1."""

from __future__ import annotations

import csv

from graspling.errors import InvalidConfig

from .._views import add_dataset_arguments, default_cache_dir
from ._options import add_parallel_arguments


def _values(kind):
    def parse(text: str):
        try:
            return tuple(kind(v) for v in text.split(",") if v.strip())
        except ValueError as exc:
            raise InvalidConfig(f"expected comma-separated numbers, got {text!r}") from exc
    return parse


def register(subparsers) -> None:
    from ..sweep import TABLE1_GRID

    p = subparsers.add_parser(
        "sweep", help="Table 1: grouped k-fold F1 over voxel size, dictionary size, "
                      "image width and support length",
        description="Cross-validates (folds grouped by object instance) the representation "
                    "and Naive Bayes learner for each setting of Table 1 and writes "
                    "DIR/sweep.json, DIR/table.csv and DIR/sweep.png.")
    add_dataset_arguments(p, representation=False)
    p.add_argument("--folds", type=int, default=10)
    p.add_argument("--seed", type=int, default=0, help="seeds the dictionaries' k-means")
    add_parallel_arguments(p, what="spin-image extraction (and local threads for the folds)")
    p.add_argument("--dictionary-pool", type=int, default=5000,
                   help="spin images k-means sees per fit (sampled from the training views)")
    p.add_argument("--dictionary-n-init", type=int, default=1, help="k-means restarts per fit")
    p.add_argument("--views-per-instance", type=int, default=None,
                   help="use at most this many evenly spaced views of each object (default all)")
    for name, values in TABLE1_GRID.items():
        kind = int if isinstance(values[0], int) else float
        p.add_argument(f"--{name.replace('_', '-')}s", dest=name, type=_values(kind),
                       default=values, help=f"values of {name} (default {','.join(map(str, values))})")
    p.add_argument("--out", required=True)
    p.set_defaults(handler=run)


def run(args) -> int:
    from ..datasets import load_dataset
    from ..reporting import prepare_out, run_record, to_jsonable, write_json
    from ..sweep import TABLE1_GRID, plot_sweep, run_sweep

    grid = {name: getattr(args, name) for name in TABLE1_GRID}
    out = prepare_out(args.out)
    dataset = load_dataset(args.dataset)
    if args.views_per_instance:
        dataset = dataset.every_nth_view(args.views_per_instance)
    cache = args.cache_dir or default_cache_dir()
    result = run_sweep(dataset, folds=args.folds, grid=grid, cache_dir=cache, jobs=args.jobs,
                       seed=args.seed, dictionary_pool=args.dictionary_pool,
                       dictionary_n_init=args.dictionary_n_init, progress=True,
                       scheduler=args.scheduler)
    record = run_record("sweep", {"folds": args.folds, "grid": grid, "jobs": args.jobs,
                                  "scheduler": args.scheduler,
                                  "dictionary_pool": args.dictionary_pool,
                                  "dictionary_n_init": args.dictionary_n_init,
                                  "dataset": str(dataset.root), "layout": dataset.layout,
                                  "views_per_instance": args.views_per_instance,
                                  "cache_dir": str(cache), "learner": "nb",
                                  "scoring": "f1_macro", "cv": "GroupKFold by object instance"},
                        seed=args.seed)
    record.update(to_jsonable(result.__dict__))
    write_json(out / "sweep.json", record)
    with (out / "table.csv").open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["parameter", "value", "average_f1", "std_f1"])
        for row in result.rows:
            writer.writerow([row["parameter"], row["value"], f"{row['mean_f1']:.4f}",
                             f"{row['std_f1']:.4f}"])
    plot_sweep(result, out / "sweep.png", title=f"({dataset.root.name})")
    print("parameter        value   average F1")
    for row in result.rows:
        print(f"{row['parameter']:<16} {row['value']!s:<7} {row['mean_f1']:.3f} ± {row['std_f1']:.3f}")
    changed = ", ".join(f"{k}={v}" for k, v in result.best["changed"].items())
    print(f"winner: {changed} (average F1 {result.best['mean_f1']:.3f}); full setting "
          f"{result.best['setting']}")
    print(f"wrote {out / 'sweep.json'}, {out / 'table.csv'}, {out / 'sweep.png'}")
    return 0
