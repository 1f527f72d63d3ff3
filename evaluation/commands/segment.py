"""``graspling segment SCENE --out DIR``: find the table and the objects on it."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

import numpy as np
from graspling.errors import InvalidInput

from ..reporting import prepare_out, run_record, write_json
from ..segmentation_eval import plot_segmentation, scene_summary, write_object_clouds

log = logging.getLogger(__name__)


def add_detection_options(parser: argparse.ArgumentParser) -> None:
    """Options shared by the segmentation commands."""
    parser.add_argument("--method", choices=("euclidean", "convex"), default=None,
                        help="segmentation of the points above the table: convex (local "
                             "convexity, splits touching and stacked objects; the default) "
                             "or euclidean (the paper's Euclidean clustering)")
    parser.add_argument("--config", metavar="TOML",
                        help="detection configuration (DetectionConfig fields; a [detection] "
                             "section if present)")
    parser.add_argument("--up", nargs=3, type=float, metavar=("X", "Y", "Z"),
                        help="up direction in the cloud's frame: only near-horizontal "
                             "planes count as the table")


def detection_config_from_args(args: argparse.Namespace):
    import tomllib
    from graspling.perception.convex import ConvexSegmentationConfig
    from graspling.perception.detection import DetectionConfig

    config = DetectionConfig()
    if getattr(args, "config", None):
        try:
            with open(args.config, "rb") as handle:
                data = tomllib.load(handle)
        except (OSError, tomllib.TOMLDecodeError) as exc:
            raise InvalidInput(f"cannot read configuration {args.config}: {exc}") from exc
        config = DetectionConfig.from_dict(data.get("detection", data))
    method = getattr(args, "method", None)
    if method is None and not _sets_method(data if getattr(args, "config", None) else {}):
        method = "convex"  # the command's default; a --config naming a method keeps it
    if method:
        config = config.replace(clustering=config.clustering.replace(method=method))
    if config.clustering.method == "convex" and not isinstance(
            config.convex, ConvexSegmentationConfig):
        # the stage's own dataclass, so that the run record lists every parameter
        config = config.replace(convex=ConvexSegmentationConfig.from_dict(config.convex or {}))
    return config


def _sets_method(data: dict) -> bool:
    section = data.get("detection", data)
    return isinstance(section.get("clustering"), dict) and "method" in section["clustering"]


def run(args: argparse.Namespace) -> int:
    from graspling.perception.detection import detect_objects
    from graspling.perception.io import read_cloud

    config = detection_config_from_args(args)
    out = prepare_out(args.out)
    cloud = read_cloud(args.scene)
    timings: dict[str, float] = {}
    up = None if args.up is None else np.asarray(args.up)
    scene = detect_objects(cloud, config, up=up, timings=timings)
    files = [] if args.no_ply else write_object_clouds(scene, out)
    png = plot_segmentation(cloud, scene, out / "segmentation.png",
                            title=f"{Path(args.scene).name}: {len(scene.objects)} object(s), "
                                  f"{len(scene.rejected)} rejected")
    record = run_record("segment", config, scene=str(args.scene), up=args.up)
    result = {**record, "input": {"points": len(cloud), "organized": cloud.is_organized,
                                  "grid_shape": cloud.grid_shape},
              **scene_summary(scene, timings), "object_files": files,
              "segmentation_png": png.name}
    write_json(out / "result.json", result)
    print(f"{len(scene.objects)} object(s) kept, {len(scene.rejected)} rejected; "
          f"table normal {np.round(scene.plane.normal, 3).tolist()}")
    for cand in scene.candidates:
        state = "kept" if cand.kept else f"rejected ({cand.reject_reason})"
        print(f"  object {cand.cluster_id}: {len(cand.cloud)} points, centroid "
              f"{np.round(cand.centroid, 3).tolist()}, {state}")
    print(f"wrote {out / 'result.json'} and {png}")
    return 0


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "segment", help="segment a tabletop scene (PCD/PLY) into table and objects",
        description="Find the table by RANSAC, the objects above it by clustering, apply "
                    "the detection constraints; write result.json, one PLY per object "
                    "and segmentation.png to --out.")
    parser.add_argument("scene", help="a .pcd or .ply cloud in the sensor frame")
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--no-ply", action="store_true", help="do not write the object clouds")
    add_detection_options(parser)
    parser.set_defaults(handler=run)
