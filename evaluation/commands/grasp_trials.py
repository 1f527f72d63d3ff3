"""``graspling grasp-trials``: the grasp evaluation of Sect. 8.3 (21 objects x 6 orientations)."""

from __future__ import annotations

import logging
import time

from ._options import add_config_argument, add_library_argument, load_config

log = logging.getLogger(__name__)


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "grasp-trials", help="grasp success trials in simulation, with the centroid-top baseline",
        description="Puts each object on the table in several orientations, plans a grasp with "
                    "the bounding-box heuristics (and with the centroid-top baseline), executes "
                    "it with the simulated JACO arm and writes DIR/summary.json, DIR/trials.csv, "
                    "DIR/contact_sheet.png (one image per trial at the moment of lifting), "
                    "DIR/contact_sheet_baseline.png and DIR/success_per_object.png. Outcomes "
                    "are also recorded in the Working Memory under DIR/memory.")
    add_library_argument(p, legacy_objects=True)
    p.add_argument("--orientations", type=int, default=6, help="orientations per object")
    p.add_argument("--yaw-step", type=float, default=60.0, help="degrees between orientations")
    p.add_argument("--n-objects", type=int, default=21, help="objects taken from the library")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--jobs", type=int, default=1, help="objects run in parallel (joblib)")
    p.add_argument("--no-baseline", action="store_true", help="skip the centroid-top baseline")
    add_config_argument(p, "grasp_trials")
    p.add_argument("--out", required=True, help="output folder")
    p.set_defaults(handler=run)


def run(args) -> int:
    from graspling.memory import MemoryStore
    from graspling.sim.objects import load_library

    from ..grasp_trials import (
        GraspTrialsConfig,
        contact_sheet,
        run_grasp_trials,
        select_objects,
        success_plot,
        summarise,
        to_jsonable_results,
        write_csv,
    )
    from ..reporting import prepare_out, run_record, write_json

    base = load_config(args, GraspTrialsConfig)
    config = base.replace(orientations=args.orientations, yaw_step_deg=args.yaw_step,
                          n_objects=args.n_objects, jobs=args.jobs,
                          baseline=base.baseline and not args.no_baseline)
    out = prepare_out(args.out)
    library = load_library(args.library)
    objects = select_objects(library, config.n_objects)
    start = time.perf_counter()
    with MemoryStore(out / "memory") as store:
        results = run_grasp_trials(library, config, seed=args.seed, memory=store.working,
                                   progress=True)
        recorded = len(store.working.grasp_trials())
    elapsed = time.perf_counter() - start
    summaries = {"heuristic": summarise(results, "heuristic")}
    if config.baseline:
        summaries["centroid_top"] = summarise(results, "centroid_top")
    record = run_record("grasp-trials", config.to_dict(), seed=args.seed,
                        objects_source=str(args.library),
                        objects=[{"name": s.name, "category": s.category} for s in objects])
    heuristic = summaries["heuristic"]
    record.update({"trials": heuristic["trials"], "successes": heuristic["successes"],
                   "success_rate": heuristic["success_rate"],
                   "per_object": heuristic["per_object"],
                   "per_strategy": heuristic["per_strategy"],
                   "per_failure_reason": heuristic["per_failure_reason"],
                   "planners": summaries, "wall_time_s": elapsed,
                   "memory_records": recorded})
    write_json(out / "summary.json", record)
    write_json(out / "trials.json", to_jsonable_results(results))
    write_csv(out / "trials.csv", results)
    contact_sheet(out / "contact_sheet.png", results, "heuristic")
    if config.baseline:
        contact_sheet(out / "contact_sheet_baseline.png", results, "centroid_top")
    success_plot(out / "success_per_object.png", summaries)
    line = (f"{heuristic['trials']} trials on {len(objects)} objects: heuristic "
            f"{heuristic['successes']}/{heuristic['trials']} ({heuristic['success_rate']:.0%})")
    if config.baseline:
        baseline = summaries["centroid_top"]
        line += (f", centroid-top baseline {baseline['successes']}/{baseline['trials']} "
                 f"({baseline['success_rate']:.0%})")
    print(f"{line}; {elapsed:.0f} s; wrote {out}")
    return 0
