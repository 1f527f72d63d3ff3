"""How far a container's walls lie from its visible bottom, as the grasp trials see it.

    python scripts/bottom_gaps.py --library ../shared/data/meshes/ocrtoc \\
        --selection dev --object yellow_bowl [--orientations 6] [--seed 3] --out OUT

Puts the object on the table as ``graspling grasp-trials`` does (the same seeds and
yaws), takes the camera's first view and runs the detection's steps up to the
Euclidean clusters, then finds the bottoms among the table band's voxels
(:func:`graspling.perception.bottoms.bottom_patches`) and prints, per orientation,
how high each bottom stands and each nearby cluster's least distance from it in the
table plane: what ``PrismConfig.bottom_height`` and ``bottom_reach`` must span.
Writes ``bottom_gaps.json`` and ``bottom_gaps.png`` to ``--out``.
"""

from __future__ import annotations

import argparse
import math

import numpy as np


def gaps(spec, orientation: int, config, trial_seed: int, seed: int) -> dict:
    """One orientation of ``spec`` placed as the grasp trials place it: the bottoms the
    camera's first view holds, their heights and each nearby cluster's distance from
    them. The detection's steps up to the Euclidean clusters are those of
    :func:`graspling.perception.detect_objects` with its default configuration."""
    from scipy.spatial import cKDTree

    from graspling.evaluation.grasp_trials import view_window
    from graspling.perception import ClusteringConfig, DetectionConfig, PointCloud
    from graspling.perception.bottoms import DEFAULT_CELL, bottom_patches
    from graspling.perception.detection import segment_above
    from graspling.perception.preprocess import preprocess
    from graspling.perception.prism import prism_mask, table_hull
    from graspling.perception.table import find_table
    from graspling.sim.robot import SimulatedRobot
    from graspling.sim.world import TabletopWorld, WorldConfig

    with TabletopWorld(WorldConfig(seed=seed, deterministic_pairs=True)) as world:
        robot = SimulatedRobot(world, config=config.robot)
        try:
            world.reseed(trial_seed)
            robot.reset(observe=False, step=False)
            world.add_object(spec, xy=config.object_xy,
                             yaw=math.radians(orientation * config.yaw_step_deg), seed=trial_seed)
            frame = robot.observe(view_window(world, config, config.object_xy))
            T = np.asarray(frame.T_world_camera)
            robot_mask = np.asarray(frame.segmentation).reshape(-1) == robot.body
        finally:
            robot.close()
    # the detection's own steps, up to the clusters (the join left out)
    detection = DetectionConfig(clustering=ClusteringConfig(min_size=config.min_cluster_points))
    up = T[:3, :3].T @ np.array([0.0, 0.0, 1.0])
    down = preprocess(PointCloud.from_any(frame.cloud), detection.preprocess,
                      robot=robot_mask).grid.cloud
    fit = find_table(down, detection.table, up=up)
    hull = table_hull(fit.plane, down.points[fit.inliers])
    above = np.setdiff1d(np.arange(len(down)), fit.inliers)
    above = above[prism_mask(down.points[above], hull, detection.prism)]
    labels = segment_above(down.select(above), fit.plane, detection)
    uv_objects = hull.to_plane_frame(down.points[above])[:, :2]
    uvh = hull.to_plane_frame(down.points[fit.inliers])
    prism = detection.prism
    voxel = detection.preprocess.voxel_size
    patches = bottom_patches(uvh, uv_objects, voxel if voxel > 0 else DEFAULT_CELL,
                             prism.bottom_height, prism.bottom_min_cells)
    # the clusters near where the object was put, and each one's least distance (in
    # the plane) from each bottom
    centre = hull.to_plane_frame(np.array([[*config.object_xy, 0.0]]) @ T[:3, :3] - T[:3, 3] @ T[:3, :3])
    clusters = [k for k in range(int(labels.max()) + 1 if len(labels) else 0)
                if np.linalg.norm(uv_objects[labels == k].mean(axis=0) - centre[0, :2]) < 0.15]
    distances = [[float(cKDTree(uv_objects[labels == k]).query(uvh[patch, :2])[0].min())
                  for k in clusters] for patch in patches]
    return {"orientation": orientation, "clusters": len(clusters), "bottoms": len(patches),
            "bottom_heights_m": [float(uvh[patch, 2].mean()) for patch in patches],
            "distances_m": distances}


def main() -> None:
    from graspling.evaluation.grasp_trials import OCRTOC_SELECTIONS, GraspTrialsConfig
    from graspling.evaluation.parallel import child_seeds
    from graspling.evaluation.reporting import prepare_out, pyplot, run_record, write_json
    from graspling.perception.prism import PrismConfig
    from graspling.sim.objects import folder_library

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--library", required=True, help="an OCRTOC-layout mesh folder")
    parser.add_argument("--selection", default="dev", choices=sorted(OCRTOC_SELECTIONS))
    parser.add_argument("--object", required=True)
    parser.add_argument("--orientations", type=int, default=6)
    parser.add_argument("--seed", type=int, default=3)
    parser.add_argument("--out", default="out/bottom_gaps")
    args = parser.parse_args()
    order = list(OCRTOC_SELECTIONS[args.selection])
    if args.object not in order:
        raise SystemExit(f"{args.object!r} is not in the {args.selection} selection: {order}")
    spec = folder_library(args.library)[args.object]
    # the grasp trials' seeds: the run's seed plus the object's place in the selection
    seed = args.seed + order.index(args.object)
    config = GraspTrialsConfig(orientations=args.orientations, selection=args.selection)
    rows = [gaps(spec, o, config, s, seed)
            for o, s in enumerate(child_seeds(seed, args.orientations))]
    for row in rows:
        print(f"orientation {row['orientation']}: {row['clusters']} clusters, {row['bottoms']} "
              f"bottoms {[round(h, 4) for h in row['bottom_heights_m']]} m up; each cluster's "
              f"distance from each bottom "
              f"{[[round(d, 4) for d in bottom] for bottom in row['distances_m']]} m")
    out = prepare_out(args.out)
    write_json(out / "bottom_gaps.json", {**run_record("bottom-gaps", vars(args), args.seed),
                                          "orientations": rows})
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.0, 3.6))
    for row in rows:
        for bottom in row["distances_m"]:
            for k, d in enumerate(sorted(bottom)):
                ax.scatter(row["orientation"], 100 * d, color=f"C{k}")
    ax.axhline(100 * PrismConfig().bottom_reach, color="grey", ls="--", label="bottom_reach")
    ax.legend()
    ax.set_xlabel("orientation")
    ax.set_ylabel("cluster's distance from the bottom (cm)")
    ax.set_title(f"{args.object}: walls around its visible bottom")
    fig.tight_layout()
    fig.savefig(out / "bottom_gaps.png", dpi=100)
    print(f"wrote {out / 'bottom_gaps.json'} and bottom_gaps.png")


if __name__ == "__main__":
    main()
