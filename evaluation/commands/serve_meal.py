"""``graspling serve-meal``: the serve-a-meal demonstration of Sect. 8.4."""

from __future__ import annotations

import logging

from ._options import add_config_argument, add_library_argument, load_config

log = logging.getLogger(__name__)


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "serve-meal", help="teach the meal's categories, then detect, recognise, pick and place",
        description="Starts with an empty memory in DIR/memory; a simulated user shows the "
                    "objects of a meal with their labels; then the robot detects and "
                    "recognises the objects laid on the table, serves the one nearest its "
                    "base at its category's place, and repeats. Writes DIR/report.json, "
                    "DIR/step_NN.png (what the robot saw and chose at each step) and "
                    "DIR/served.png.")
    add_library_argument(p, legacy_objects=True)
    p.add_argument("--meal", default=None,
                   help="comma-separated categories to serve (default: mug,bowl,cup,bottle)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_config_argument(p, "serve_meal")
    p.add_argument("--out", required=True, help="output folder (must not hold a memory yet)")
    p.set_defaults(handler=run)


def run(args) -> int:
    from graspling.errors import InvalidInput
    from graspling.memory import MemoryStore
    from graspling.sim.objects import load_library

    from ..reporting import prepare_out, run_record, write_json
    from ..serve_meal import ServeMealConfig, run_serve_meal

    config = load_config(args, ServeMealConfig)
    if args.meal:
        config = config.replace(meal=tuple(c.strip() for c in args.meal.split(",") if c.strip()))
    out = prepare_out(args.out)
    if (out / "memory").exists():
        raise InvalidInput(f"{out / 'memory'} already exists: the demonstration starts with an "
                           f"empty memory, choose a new --out")
    library = load_library(args.library)
    with MemoryStore(out / "memory") as store:
        report = run_serve_meal(library, store, config, seed=args.seed, out=out,
                                progress=not args.no_progress)
        report["memory"] = {"views": store.perceptual.counters().get("views"),
                            "grasp_records": len(store.working.grasp_trials())}
    record = run_record("serve-meal", config.to_dict(), seed=args.seed,
                        objects_source=str(args.library))
    record.update(report)
    write_json(out / "report.json", record)
    accuracy = report["recognition_accuracy"]
    accuracy_text = "n/a (no object was seen)" if accuracy is None else f"{accuracy:.0%}"
    print(f"served {report['served']}/{report['objects']} objects in {report['picks']} picks "
          f"({report['successful_picks']} successful); recognition accuracy "
          f"{accuracy_text}; {report['wall_time_s']:.0f} s; wrote {out}")
    return 0
