"""``graspling render-scenes``: cluttered tabletop scenes with per-point ground truth
in the mOSD layout (see :mod:`graspling.sim.scenes`), for ``eval-segmentation``."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from ._options import add_library_argument, add_parallel_arguments


def render_scenes(source: str, out, scenes: int = 100, seed: int = 0, config=None, jobs: int = 1,
                  scheduler: str | None = None, progress: bool = True) -> dict:
    """Render ``scenes`` cluttered scenes into ``out``; returns the manifest.

    Each scene is one job of :func:`graspling.evaluation.parallel.run_jobs` (``jobs``
    local processes or a Dask ``scheduler``) carrying only the library's name, the
    scene's index and the seed; each worker writes its scene's cloud, and the
    manifest is rewritten every ten scenes as results arrive.
    """
    from graspling.errors import InvalidConfig
    from graspling.sim.scenes import SceneConfig, new_manifest, scene_task, write_manifest

    from ..parallel import run_jobs

    config = config or SceneConfig()
    if isinstance(scenes, bool) or not isinstance(scenes, int) or scenes < 1:
        raise InvalidConfig(f"the number of scenes must be a positive integer, got {scenes!r}")
    out = Path(out)
    manifest = new_manifest(str(source), seed, config)
    out.mkdir(parents=True, exist_ok=True)
    records: dict[int, dict] = {}

    def arrived(_, record):
        records[record["index"]] = record
        if len(records) % 10 == 0:
            write_manifest(out, manifest, records)

    run_jobs(scene_task, [(str(source), str(out), i, int(seed), scenes, config) for i in range(scenes)],
             jobs=jobs, scheduler=scheduler, progress=progress, desc="render-scenes", unit="scene",
             on_result=arrived)
    return write_manifest(out, manifest, records)


def run(args: argparse.Namespace) -> int:
    from graspling.sim.scenes import SceneConfig, preview

    from ..reporting import run_record, write_json

    config = SceneConfig(objects_per_scene=tuple(args.objects_per_scene))
    if args.no_noise:
        config = config.replace(noise=config.noise.replace(enabled=False))
    start = time.perf_counter()
    manifest = render_scenes(args.library, args.out, scenes=args.scenes, seed=args.seed,
                             config=config, jobs=args.jobs, scheduler=args.scheduler,
                             progress=not args.quiet)
    seconds = time.perf_counter() - start
    record = run_record("render-scenes", config, seed=args.seed, library=args.library,
                        scenes=args.scenes)
    manifest = {**record, **manifest, "seconds": seconds}
    write_json(Path(args.out) / "manifest.json", manifest)
    sheet = preview(args.out)
    summary = manifest["summary"]
    groups = ", ".join(f"{g} {n}" for g, n in summary["per_group"].items())
    print(f"{summary['written']} of {args.scenes} scenes ({groups}), {summary['objects']} objects, "
          f"in {args.out} [{seconds:.1f} s; {summary['fell_off']} objects fell off the table, "
          f"{summary['hidden_objects']} nearly hidden]")
    for skipped in manifest["skipped"]:
        print(f"  skipped scene {skipped['index']} ({skipped['group']}): {skipped['reason']}")
    if sheet is not None:
        print(f"wrote {Path(args.out) / 'manifest.json'}, {sheet}")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "render-scenes", help="render cluttered tabletop scenes with ground-truth labels",
        description="Put objects of a library on a table (separated, touching, stacked, leaning, "
                    "occluding each other), settle them, and take one noisy Kinect-like frame per "
                    "scene from a seeded viewpoint. Writes organised PCD files with a per-point "
                    "label field in the mOSD layout (0 invalid, 1 table, one decade per object) "
                    "and manifest.json with each scene's group, so eval-segmentation reads the "
                    "folder unchanged. Several libraries may be joined with commas.")
    add_library_argument(parser)
    parser.add_argument("--scenes", type=int, default=100, help="number of scenes")
    parser.add_argument("--objects-per-scene", type=int, nargs=2, default=(3, 20),
                        metavar=("MIN", "MAX"), help="bounds on the objects of a scene (each "
                        "group keeps to its own range inside them)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-noise", action="store_true", help="render exact depth")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.add_argument("--out", required=True, help="output folder")
    add_parallel_arguments(parser, "scenes")
    parser.set_defaults(handler=run)
