"""``graspling acquire --objects N --out DIR``: look at, grasp and shake objects in simulation.

The command parses and prints; what the robot does with each sense, and what
the output folder holds, is :mod:`graspling.evaluation.acquisition`.
"""

from __future__ import annotations

import argparse
import time

from ..acquisition import AcquireConfig, acquire_objects, select_specs, write_acquisition
from ..parallel import add_parallel_arguments
from ..reporting import prepare_out
from ._options import add_config_argument, add_library_argument, load_config


def run(args: argparse.Namespace) -> int:
    from graspling.sim.objects import load_library

    cfg = load_config(args, AcquireConfig)
    if args.views is not None:
        cfg = cfg.replace(n_views=args.views)
    if args.words is not None:
        cfg = cfg.replace(words_from=args.words)
    out = prepare_out(args.out)
    specs = select_specs(load_library(args.library), args.objects)
    wall = time.perf_counter()
    acquired = acquire_objects(args.library, specs, cfg, args.seed, jobs=args.jobs, scheduler=args.scheduler,
                               progress=not args.no_progress)
    summary = write_acquisition(out, acquired, specs, cfg, args.seed, args.library, time.perf_counter() - wall)
    print(f"acquired {len(acquired)} objects -> {out / 'histograms.npz'}; senses acquired: {summary['acquired']}")
    check = summary["mlda_check"]
    if check:
        print(f"batch MLDA categorisation accuracy on the acquired set: {check['accuracy']:.3f} "
              f"(K = {len(summary['categories'])})")
    return 0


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
    add_config_argument(parser, "acquire")
    add_parallel_arguments(parser, "objects")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(handler=run)
