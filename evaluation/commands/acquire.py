"""``graspling acquire --objects N --out DIR [--memory MEM]``: look at, grasp and shake objects in simulation.

The command parses and prints; what the robot does with each sense, and what
the output folder holds, is :mod:`graspling.evaluation.acquisition`; how the
Perceptual Memory makes the run resumable is :mod:`graspling.evaluation.acquisition_memory`.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from graspling.errors import InvalidInput

from ..acquisition import AcquireConfig, select_specs, write_acquisition
from ..parallel import add_parallel_arguments, child_seeds
from ..reporting import prepare_out, write_json
from ._options import add_config_argument, add_library_argument, load_config


def run(args: argparse.Namespace) -> int:
    from graspling.sim.objects import load_library

    from ..acquisition_memory import run_acquisition, write_online_model

    cfg = load_config(args, AcquireConfig)
    if args.views is not None:
        cfg = cfg.replace(n_views=args.views)
    if args.words is not None:
        cfg = cfg.replace(words_from=args.words)
    library = load_library(args.library)
    specs = select_specs(library, args.objects)
    recognise = select_specs(library, args.recognise) if args.recognise else []
    if recognise and args.memory is None:
        raise InvalidInput("--recognise reads the model from the memory: give --memory DIR")
    overlap = sorted({s.name for s in recognise} & {s.name for s in specs})
    if overlap:
        raise InvalidInput(f"--recognise {overlap}: these objects are in the acquired set; "
                           "recognition is of objects the set does not hold")
    out = prepare_out(args.out)
    wall = time.perf_counter()
    if args.memory is None:
        result = run_acquisition(args.library, specs, cfg, args.seed, jobs=args.jobs,
                                 scheduler=args.scheduler, progress=not args.no_progress)
    else:
        from graspling.memory import MemoryStore

        Path(args.memory).parent.mkdir(parents=True, exist_ok=True)
        with MemoryStore(args.memory) as store:
            result = run_acquisition(args.library, specs, cfg, args.seed, memory=store.perceptual,
                                     jobs=args.jobs, scheduler=args.scheduler,
                                     progress=not args.no_progress,
                                     on_step=lambda stage, i, name: print(
                                         f"{stage} {i + 1}/{len(specs)} {name} (synced)", flush=True))
            done = result.from_memory
            if done["acquired"] or done["learned"]:
                print(f"resumed from {args.memory}: {done['acquired']} of {len(specs)} objects were "
                      f"acquired, {done['learned']} learned")
            if recognise:
                _recognise(out, store.perceptual, args, cfg, recognise, len(specs))
    extra = {"online_mlda": result.online_check(), "memory": args.memory,
             "from_memory": result.from_memory}
    summary = write_acquisition(out, result.acquired, specs, cfg, args.seed, args.library,
                                time.perf_counter() - wall, hist=result.histograms, extra=extra)
    write_online_model(out / "online_mlda.npz", result)
    print(f"acquired {len(result.acquired)} objects -> {out / 'histograms.npz'}; senses acquired: "
          f"{summary['acquired']}")
    check = summary["mlda_check"]
    if check:
        print(f"batch MLDA categorisation accuracy on the acquired set: {check['accuracy']:.3f} "
              f"(K = {len(summary['categories'])})")
    online = summary["online_mlda"]
    if online:
        print(f"online MLDA (object by object): accuracy {online['accuracy_when_learned']:.3f} when "
              f"learned, {online['accuracy_final']:.3f} with the final model")
    return 0


def _recognise(out, memory, args, cfg, specs, n_set: int) -> None:
    """Acquire objects outside the set (the seeds after the set's) and recognise each with the
    codebooks and the learner read from the memory."""
    from ..acquisition import acquire_in_new_world
    from ..acquisition_memory import recognise_object

    seeds = child_seeds(args.seed, n_set + len(specs))[n_set:]
    results = []
    for spec, seed in zip(specs, seeds):
        r = recognise_object(memory, acquire_in_new_world(args.library, spec.name, cfg, seed))
        results.append({"name": r.name, "true_category": spec.category, "category": r.category,
                        "component": r.component, "theta": r.theta.tolist(), "words": list(r.words)})
        print(f"recognised {r.name} as {r.category} (component {r.component}, "
              f"p = {r.theta[r.component]:.2f}); recalled words: {' '.join(r.words) or '-'}")
    write_json(out / "recognised.json", results)


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "acquire", help="look at, grasp and shake objects in simulation: multimodal histograms",
        description=__doc__.split("\n\n")[0])
    parser.add_argument("--objects", default="10",
                        help="number of objects (spread over the categories) or comma-separated names")
    parser.add_argument("--out", required=True, help="output folder")
    add_library_argument(parser)
    parser.add_argument("--views", type=int, default=None, help="viewpoints per object")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--words", choices=("clean", "speech"), default=None,
                        help="the words modality: the teacher's words as written (clean, the default) "
                             "or heard as phonemes with errors and segmented (speech)")
    parser.add_argument("--memory", default=None, metavar="DIR",
                        help="acquire and learn through the Perceptual Memory (LevelDB in DIR): every "
                             "object's senses and raw signals, then the online learner's state after "
                             "each object, synced; started again with the same DIR, a killed run "
                             "resumes where it stopped (a DIR of another run is refused)")
    parser.add_argument("--recognise", default=None, metavar="OBJECTS",
                        help="with --memory: afterwards acquire these objects (comma-separated names, none of "
                             "the set) and "
                             "recognise each with the model read from the memory")
    add_config_argument(parser, "acquire")
    add_parallel_arguments(parser, "objects")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(handler=run)
