"""``graspling grasp-trials``: the grasp evaluation of Sect. 8.3 (21 objects x 6 orientations)."""

from __future__ import annotations

import logging
import time

from graspling.errors import InvalidInput

from ._options import add_config_argument, add_library_argument, add_parallel_arguments, load_config

#: The names of ``graspling.evaluation.grasp_trials.OCRTOC_SELECTIONS``, written out so
#: that building the parser does not import the simulator (a test checks they agree).
SELECTIONS = ("test", "dev", "extra", "others")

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
    p.add_argument("--selection", choices=SELECTIONS, default=None,
                   help="for the OCRTOC meshes: the test selection (default), the development "
                        "one (21 other objects of the same groups) or the extra development one "
                        "(21 further objects of harder kinds: tools, markers and tubes lying "
                        "flat, a bowl, a cup, bottles), or the 8 others of kinds a YCB-like set "
                        "holds (a pitcher, a drill, two clamps, a marker, a stapler, a knife, a "
                        "fork)")
    p.add_argument("--seed", type=int, default=0)
    add_parallel_arguments(p, "objects")
    p.add_argument("--planner", action="append", default=None, metavar="NAME",
                   help="planner to run (repeat for several): heuristic (the bounding-box "
                        "heuristics with the hand checks), paper (the same with the paper's literal "
                        "settings), centroid_top (the baseline), antipodal (the antipodal sampler), "
                        "lmlda (the heuristic's checked grasps in the order LM-LDA learned from "
                        "--lmlda-experience); default: the first four in the same trials")
    p.add_argument("--lmlda-experience", default=None, metavar="NPZ",
                   help="for the lmlda planner: the experience.npz of a graspling lmlda-eval "
                        "run (the robot's grasps of other objects) to learn the grasp choice from")
    p.add_argument("--attempts", type=int, default=None,
                   help="grasp attempts per trial (closed loop: look again and replan after a "
                        "failure); default 3")
    p.add_argument("--no-baseline", action="store_true", help="skip the centroid-top baseline")
    p.add_argument("--friction", type=float, default=None, metavar="MU",
                   help="set every object's lateral friction coefficient to MU (default: each "
                        "object's own, from its URDF, the library or the folder's defaults)")
    add_config_argument(p, "grasp_trials")
    p.add_argument("--out", required=True, help="output folder")
    p.set_defaults(handler=run)


def run(args) -> int:
    from ..grasp_trials import (BASELINE, GraspTrialsConfig, contact_sheet, object_records,
                                run_grasp_trials, select_objects, success_plot, summarise,
                                to_jsonable_results, write_csv)
    from ..reporting import prepare_out, run_record, write_json
    from graspling.memory import MemoryStore
    from graspling.sim.objects import load_library

    base = load_config(args, GraspTrialsConfig)
    changes = dict(orientations=args.orientations, yaw_step_deg=args.yaw_step,
                   n_objects=args.n_objects, jobs=args.jobs,
                   baseline=base.baseline and not args.no_baseline)
    if args.planner:
        changes["planners"] = tuple(dict.fromkeys(args.planner))
    if args.attempts is not None:
        changes["max_attempts"] = args.attempts
    if args.selection is not None:
        changes["selection"] = args.selection
    if args.lmlda_experience is not None:
        from pathlib import Path

        if not Path(args.lmlda_experience).is_file():
            raise InvalidInput(f"--lmlda-experience {args.lmlda_experience} is not a file")
        changes["lmlda_experience"] = str(Path(args.lmlda_experience).resolve())
    config = base.replace(**changes)
    chooser = None
    if "lmlda" in config.run_planners:
        from ..lmlda_eval import experience_from_npz, train_chooser

        chooser = train_chooser(experience_from_npz(config.lmlda_experience))
    out = prepare_out(args.out)
    library = load_library(args.library)
    if args.friction is not None:
        library = library.with_friction(args.friction)
    objects = select_objects(library, config.n_objects, config.selection)
    start, cpu = time.perf_counter(), time.process_time()
    with MemoryStore(out / "memory") as store:
        results = run_grasp_trials(library, config, seed=args.seed, memory=store.working,
                                   progress=True, partial_path=out / "trials.partial.jsonl",
                                   scheduler=args.scheduler, chooser=chooser)
        recorded = len(store.working.grasp_trials())
    elapsed = time.perf_counter() - start
    planners = config.run_planners
    summaries = {planner: summarise(results, planner) for planner in planners}
    record = run_record("grasp-trials", config.to_dict(), seed=args.seed,
                        objects_source=str(args.library), objects=object_records(objects))
    main = summaries[planners[0]]
    record.update({"trials": main["trials"], "successes": main["successes"],
                   "success_rate": main["success_rate"],
                   "first_attempt_rate": main["first_attempt_rate"],
                   "per_object": main["per_object"], "per_group": main["per_group"],
                   "per_strategy": main["per_strategy"],
                   "per_failure_reason": main["per_failure_reason"],
                   "per_first_attempt_failure_reason": main["per_first_attempt_failure_reason"],
                   "planners": summaries, "wall_time_s": elapsed,
                   "cpu_time_s_main_process": time.process_time() - cpu,
                   "jobs": args.jobs, "scheduler": args.scheduler,
                   "memory_records": recorded})
    if chooser is not None:
        record["lmlda_switch_margin"] = chooser.margin
    write_json(out / "summary.json", record)
    write_json(out / "trials.json", to_jsonable_results(results))
    write_csv(out / "trials.csv", results)
    for planner in planners:
        name = "contact_sheet.png" if planner == planners[0] else f"contact_sheet_{planner}.png"
        if planner == BASELINE and planner != planners[0]:
            name = "contact_sheet_baseline.png"
        contact_sheet(out / name, results, planner)
    success_plot(out / "success_per_object.png", summaries)
    parts = [f"{p} {s['first_attempt_successes']}/{s['trials']} ({s['first_attempt_rate']:.0%}) first, "
             f"{s['successes']}/{s['trials']} ({s['success_rate']:.0%}) within {config.max_attempts}"
             for p, s in summaries.items()]
    print(f"{main['trials']} trials per planner on {len(objects)} objects: " + "; ".join(parts)
          + f"; {elapsed:.0f} s; wrote {out}")
    return 0
