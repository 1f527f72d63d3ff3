"""``graspling eval-segmentation SCENES_DIR --out DIR``: score the segmentation on
labelled scenes (mOSD layout)."""

from __future__ import annotations

import argparse

from ..reporting import prepare_out, run_record, write_json
from ..segmentation_eval import (
    IOU_THRESHOLD,
    MIN_VISIBLE_POINTS,
    evaluate_directory,
    plot_evaluation,
    write_rows_csv,
)
from ._options import add_parallel_arguments
from .segment import add_detection_options, detection_config_from_args


def run(args: argparse.Namespace) -> int:
    config = detection_config_from_args(args)
    out = prepare_out(args.out)
    image_dir = out / "scenes" if args.images else None
    rows, summary = evaluate_directory(args.scenes_dir, config, args.include_rejected,
                                       args.jobs, image_dir, scheduler=args.scheduler,
                                       min_visible_points=args.min_visible_points,
                                       count_truncated=args.count_truncated)
    record = run_record("eval-segmentation", config, scenes_dir=str(args.scenes_dir),
                        include_rejected=args.include_rejected, iou_threshold=IOU_THRESHOLD,
                        min_visible_points=args.min_visible_points,
                        count_truncated=args.count_truncated,
                        matching="one to one (Hungarian on the IoU matrix)")
    write_json(out / "result.json", {**record, **summary, "rows": rows})
    write_rows_csv(rows, out / "scenes.csv")
    plot_evaluation(rows, summary, out / "evaluation.png")
    print(f"{summary['scenes']} scenes: table IoU {summary['table_iou_mean']:.3f}, "
          f"object precision {summary['object_precision']:.3f}, "
          f"recall {summary['object_recall']:.3f} "
          f"({summary['detected_objects']} detected, {summary['gt_objects']} labelled); "
          f"over-segmented {summary['over_segmentation_rate']:.3f} of objects, "
          f"under-segmented {summary['under_segmentation_rate']:.3f} of detections; "
          f"left out: {summary['excluded_objects']} object(s) (fewer than "
          f"{args.min_visible_points} visible points"
          f"{'' if args.count_truncated else ' or cut off by the image border'}) and "
          f"{summary['excluded_detections']} detection(s) of them")
    for name, group in summary.get("groups", {}).items():
        print(f"  {name:12s} {group['scenes']:3d} scenes: precision {group['object_precision']:.3f}, "
              f"recall {group['object_recall']:.3f}, over {group['over_segmentation_rate']:.3f}, "
              f"under {group['under_segmentation_rate']:.3f}")
    for failed in summary["failed_scenes"]:
        print(f"  no segmentation of {failed['scene']} (counted as a miss): {failed['reason']}")
    print(f"wrote {out / 'result.json'}, {out / 'scenes.csv'}, {out / 'evaluation.png'}")
    return 0


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "eval-segmentation", help="score table and object segmentation on labelled scenes",
        description="For every labelled scene (mOSD layout: label 0 invalid, 1-9 table, one "
                    "decade per object) measure the table IoU, match detections to objects one "
                    "to one (Hungarian on the IoU matrix) and count precision and recall at "
                    "IoU >= 0.5, over- and under-segmentation rates; per scene group for mOSD "
                    "file names or a render-scenes manifest.json.")
    parser.add_argument("scenes_dir", help="folder of labelled .pcd scenes")
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--include-rejected", action="store_true",
                        help="count clusters rejected by C_size/C_edge as detections too")
    parser.add_argument("--min-visible-points", type=int, default=MIN_VISIBLE_POINTS, metavar="N",
                        help="labelled objects with fewer valid points are almost hidden and "
                             "left out of the counts, with the detection matched to them "
                             f"(default {MIN_VISIBLE_POINTS}, render-scenes' own minimum)")
    parser.add_argument("--count-truncated", action="store_true",
                        help="count objects cut off by the image border too (by default an "
                             "organised scene's objects touching its border are left out "
                             "like the almost hidden ones: only part of them is in view)")
    add_parallel_arguments(parser, "scenes")
    parser.add_argument("--images", action="store_true",
                        help="also write each scene's segmentation.png into DIR/scenes/")
    add_detection_options(parser)
    parser.set_defaults(handler=run)
