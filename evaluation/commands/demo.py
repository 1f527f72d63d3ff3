"""``graspling demo --out DIR``: Graspling's main job on its built-in data.

Two parts, each in its own sub-folder of ``DIR``:

1. ``perception/``: the perception pipeline end to end on a synthetic tabletop
   scene: segment it, describe every object as a bag of visual words, and track the
   objects into a second frame where one of them was pushed.
2. ``teach/``: the simulated-teacher evaluation (Sect. 8.2 of the Naive Bayes paper)
   with incremental Naive Bayes on the built-in view dataset, which the simulator
   renders once into its cache (a few minutes on 2 cores; later demos reuse it).

``DIR/report.json`` says where each part's results are.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from ..reporting import prepare_out, run_record, write_json
from ..segmentation_eval import (
    evaluate_scene,
    plot_segmentation,
    scene_summary,
    write_object_clouds,
)


def run_perception(args: argparse.Namespace, out) -> int:
    from graspling.perception.describe import describe_object, spin_image_pool
    from graspling.perception.detection import DetectionConfig, detect_objects
    from graspling.perception.dictionary import VisualWordDictionary
    from graspling.perception.io import write_cloud
    from graspling.perception.spin_images import DescriptorConfig
    from graspling.perception.synthetic import moved, tabletop_scene
    from graspling.perception.tracking import ObjectTracker

    out = prepare_out(out)
    synthetic = tabletop_scene(seed=args.seed, n_objects=args.objects,
                               image_size=(args.width, args.height))
    cloud = synthetic.cloud
    write_cloud(out / "scene.pcd", cloud)
    config = DetectionConfig()
    timings: dict[str, float] = {}
    scene = detect_objects(cloud, config, up=synthetic.up, timings=timings)
    descriptor = DescriptorConfig()
    start = time.perf_counter()
    pool = spin_image_pool(scene.objects, descriptor)
    n_words = min(args.words, len(np.unique(pool, axis=0))) if len(pool) else 0
    views = []
    if n_words:
        dictionary = VisualWordDictionary(n_words=n_words, random_state=args.seed).fit(pool)
        dictionary.save(out / "dictionary.npz")
        views = [describe_object(obj, dictionary, descriptor) for obj in scene.objects]
    timings["describe"] = time.perf_counter() - start
    # a second frame of the same table with one object pushed and turned: the tracker
    # keeps every id, and only the moved object gives a new key view (C_track)
    tracker = ObjectTracker()
    first = tracker.update(scene.objects)
    first_updates = tracker.last_updates
    tracking = [{"frame": 0, "objects": [_track_row(c, u) for c, u in zip(first, first_updates)]}]
    if synthetic.objects:
        pushed = list(synthetic.objects)
        pushed[0] = moved(pushed[0], shift=(0.04, 0.02), turn=0.5)
        second_frame = tabletop_scene(seed=args.seed + 1, image_size=(args.width, args.height),
                                      objects=pushed)
        second = tracker.update(detect_objects(second_frame.cloud, config, up=second_frame.up).objects)
        tracking.append({"frame": 1, "moved_object_label": pushed[0].label,
                         "objects": [_track_row(c, u) for c, u in zip(second, tracker.last_updates)]})
    score = evaluate_scene(cloud.labels, scene, len(cloud))
    files = write_object_clouds(scene, out)
    png = plot_segmentation(cloud, scene, out / "segmentation.png",
                            title=f"synthetic scene (seed {args.seed}): {len(scene.objects)} of "
                                  f"{len(synthetic.objects)} objects found")
    record = run_record("demo", {"detection": config, "descriptor": descriptor,
                                 "n_words": n_words}, seed=args.seed)
    result = {**record,
              "scene": {"objects_placed": [{"shape": o.shape, "size": o.size.tolist(),
                                            "center": o.center.tolist(), "label": o.label}
                                           for o in synthetic.objects],
                        "image_size": [args.width, args.height]},
              **scene_summary(scene, timings),
              "segmentation_score": score,
              "tracking": tracking,
              "views": [{"id": v.candidate.cluster_id, "keypoints": len(v.keypoints),
                         "histogram": v.histogram.tolist(),
                         "color_histogram": v.color_histogram.tolist()
                         if v.color_histogram is not None else None} for v in views],
              "object_files": files, "segmentation_png": png.name}
    write_json(out / "result.json", result)
    print(f"synthetic scene: {len(synthetic.objects)} objects placed, {len(scene.objects)} found "
          f"(table IoU {score['table_iou']:.3f}, {score['gt_found']}/{score['n_gt_objects']} "
          f"objects at IoU >= 0.5)")
    for view in views:
        print(f"  object {view.candidate.cluster_id}: {len(view.keypoints)} spin images -> "
              f"{int(np.count_nonzero(view.histogram))} distinct visual words")
    if len(tracking) > 1:
        keys = [row["track_id"] for row in tracking[1]["objects"] if row["key_view"]]
        print(f"second frame, one object pushed: tracks {[r['track_id'] for r in tracking[1]['objects']]}, "
              f"new key view for track(s) {keys}")
    print(f"perception report: {out / 'result.json'} (picture: {png})")
    return 0


def run_teacher(args: argparse.Namespace, out) -> dict:
    """The simulated teacher on the built-in rendered set, through ``graspling teach``."""
    from . import teach

    parser = argparse.ArgumentParser()
    teach.register(parser.add_subparsers())
    teach_args = parser.parse_args(["teach", "--dataset", "builtin", "--learner", "nb",
                                    "--runs", str(args.runs), "--seed", str(args.seed),
                                    "--jobs", str(args.jobs), "--out", str(out)])
    teach_args.handler(teach_args)
    return {"summary": str(out / "summary.json"), "table": str(out / "table.csv"),
            "plots": sorted(str(p) for p in out.glob("*.png"))}


def run(args: argparse.Namespace) -> int:
    out = prepare_out(args.out)
    print("== 1/2 perception: segment a synthetic tabletop scene and describe its objects")
    run_perception(args, out / "perception")
    report = {**run_record("demo", {"runs": args.runs, "jobs": args.jobs,
                                    "skip_teach": args.skip_teach}, seed=args.seed),
              "perception": str(out / "perception" / "result.json")}
    if not args.skip_teach:
        print("== 2/2 open-ended learning: the simulated teacher on the built-in view dataset")
        report["teach"] = run_teacher(args, out / "teach")
    write_json(out / "report.json", report)
    print(f"report: {out / 'report.json'}")
    if "teach" in report:
        print(f"  teacher summary: {report['teach']['summary']}")
    return 0


def _track_row(candidate, update) -> dict:
    return {"track_id": update.track_id, "key_view": update.is_key_view, "new": update.is_new,
            "moved_m": round(update.moved, 4), "turned_deg": round(update.turned_deg, 2),
            "centroid": candidate.centroid.tolist(), "points": len(candidate.cloud)}


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "demo", help="the main job on built-in data: perception walk-through, then the "
                     "simulated teacher",
        description="Part 1: render a synthetic tabletop scene, segment it, build a "
                    "visual-word dictionary from its objects and describe each of them "
                    "(--out/perception). Part 2: run the simulated teacher with incremental "
                    "Naive Bayes on the built-in rendered view dataset (--out/teach; the "
                    "dataset is rendered once and cached). --out/report.json lists the results.")
    parser.add_argument("--out", default="out/demo", help="output folder (default out/demo)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--objects", type=int, default=4, help="objects on the table (0-8)")
    parser.add_argument("--words", type=int, default=90, help="dictionary size N (paper: 90)")
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    parser.add_argument("--runs", type=int, default=10, help="teacher experiments (default 10)")
    parser.add_argument("--jobs", type=int, default=2, help="parallel teacher runs / renders")
    parser.add_argument("--skip-teach", action="store_true",
                        help="only the perception part (no rendering, no teacher)")
    parser.set_defaults(handler=run)
