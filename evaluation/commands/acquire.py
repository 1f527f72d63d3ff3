"""``graspling acquire --objects N --out DIR``: look at, grasp and shake objects in simulation.

Sect. 3 of the online MLDA paper, on the simulated arm:

* visual: the camera looks at the object from several viewpoints around it;
  each view is detected (RANSAC table, clustering) and described by spin
  images, quantised by a k-means visual-word dictionary fitted on all views
  (the project's shape words; DSIFT would need texture the renderer lacks);
* haptic: the hand closes on the object five times at constant velocity until
  the torque stop (``sim.hand``) and holds it for ``hold_time``; the tactile
  array (:mod:`graspling.sim.tactile`: 3 x 2 taxels on each of the six phalanx pads, 36
  in all) records every taxel's normal load at every physics step; each
  touched taxel's series is fitted by Eq. 1 (:func:`graspling.perception.haptic.taxel_features`,
  SciPy curve fitting), (a, b) is its feature, an untouched taxel's is (0, 0),
  and a 15-word k-means codebook turns an object's 5 x 36 features into a
  histogram. Softness comes from the object's contact stiffness and damping
  in pybullet;
* auditory: a container with contents gets loose beads in its cavity
  (:func:`graspling.sim.shake.add_contents`); after the first grasp the arm lifts the
  object and tilts it back and forth about the wrist (ruckig trajectories,
  :func:`graspling.sim.shake.shake`), then puts it back for the other grasps;
  the contact impulses between beads, container and fingers are recorded at
  every physics step and the sound synthesised from them as modal impacts of
  the container's and the beads' materials plus motor noise
  (:func:`graspling.sim.shake.synthesize_sound`); quiet frames are dropped, 13 MFCCs per
  frame (librosa), a 50-word codebook;
* words: the simulated teacher names the category, the colour, hard or soft,
  makes a sound or not.

Writes ``histograms.npz`` (the four histograms of every object, labels,
names), ``objects.json`` and ``summary.json``, every object's raw signals in
``raw/<name>.npz`` (taxel loads of every grasp, the impulses and the sound of
the shake), a plot of tactile series with their fits and a spectrogram of a
shake, and categorises the acquired set with
batch MLDA as a check. A modality the robot failed to acquire for an object
(no grasp found, object dropped) is left empty: MLDA treats it as unobserved.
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
    add_config_argument(parser, "acquire")
    add_parallel_arguments(parser, "objects")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(handler=run)
