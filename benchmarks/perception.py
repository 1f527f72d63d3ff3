"""Stage timings of the perception pipeline on PCL's two tabletop scenes.

For each scene: the median (over ``--repeats`` runs) of every stage, from the raw
cloud to the visual-word histograms of all objects, next to PCL 1.13's figures on
the milk scene, and in-process baselines: Open3D's own voxel downsampling (with and
without the point trace), Open3D DBSCAN against the KD-tree graph for the clusters,
Open3D's default RANSAC probability against PCL's 0.99, the counting-sort voxel
grouping against the argsort one, the spin images on thread blocks against one
kernel call per object, and the plain NumPy spin images against the numba kernel.

    .venv/bin/python benchmarks/perception.py --out out/bench
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np
from _common import SHARED_DATA
from graspling.perception import (
    DescriptorConfig,
    DetectionConfig,
    VisualWordDictionary,
    _kernels,
    describe_object,
    detect_objects,
    read_cloud,
    spin_image_pool,
)
from graspling.perception.clustering import (
    _components_dbscan,
    _components_kdtree,
    filter_by_size,
)
from graspling.perception.convex import convex_segments
from graspling.perception.preprocess import (
    _voxelize,
    _voxelize_sorted,
    preprocess,
    voxel_grid,
)
from graspling.perception.prism import prism_mask, table_hull
from graspling.perception.spin_images import (
    estimate_normals,
    object_surface,
    spin_images,
    spin_images_reference,
    voxel_keypoints,
)
from graspling.perception.table import TableConfig, find_table

SCENES = ("table_scene_mug_stereo_textured.pcd", "milk_cartoon_all_small_clorox.pcd")
# PCL 1.13 on the milk scene (ms), as quoted in the issue
PCL_MILK_MS = {"voxel_downsampling": 21.0, "plane": 5.0, "hull_and_prism": 5.5,
               "clusters": 16.5, "normals_and_spin_images": 82.0}


def median_ms(fn, repeats: int) -> dict:
    """Median wall-clock and process-CPU milliseconds of ``repeats`` calls. The CPU
    time (all threads of this process) is the steadier figure on a shared machine."""
    wall, cpu = [], []
    for _ in range(repeats):
        start, start_cpu = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - start)
        cpu.append(time.process_time() - start_cpu)
    return {"wall_ms": 1000.0 * statistics.median(wall), "cpu_ms": 1000.0 * statistics.median(cpu)}


def bench_scene(path: Path, repeats: int, dictionary: VisualWordDictionary) -> dict:
    import open3d as o3d

    cloud = read_cloud(path)
    config = DetectionConfig()
    descriptor = DescriptorConfig()
    pre = preprocess(cloud, config.preprocess)
    down = pre.downsampled
    fit = find_table(down, config.table)
    hull = table_hull(fit.plane, down.points[fit.inliers])
    rest = np.setdiff1d(np.arange(len(down)), fit.inliers)
    above = rest[prism_mask(down.points[rest], hull, config.prism)]
    above_pts = down.points[above]
    scene = detect_objects(cloud, config)
    objects = scene.objects
    convex_config = config.replace(clustering=config.clustering.replace(method="convex"))

    stages = {
        "preprocess (NaN, range, 1 cm voxel grid with trace)":
            median_ms(lambda: preprocess(cloud, config.preprocess), repeats),
        "table (RANSAC p=0.99 + least-squares refit)":
            median_ms(lambda: find_table(down, config.table), repeats),
        "hull and prism":
            median_ms(lambda: prism_mask(down.points[rest],
                                         table_hull(fit.plane, down.points[fit.inliers]),
                                         config.prism), repeats),
        "clusters (KD-tree graph components)":
            median_ms(lambda: filter_by_size(_components_kdtree(above_pts, 0.02), 100, 25000), repeats),
        "detect_objects (all of the above + candidates, boxes, constraints)":
            median_ms(lambda: detect_objects(cloud, config), repeats),
        # -- the local-convexity segmentation (perception.convex, the commands' default);
        # benchmarks/perception_convex.py times it in detail on the mOSD scenes
        "convex segments (perception.convex, instead of the clusters)":
            median_ms(lambda: convex_segments(down.select(above), fit.plane), repeats),
        "detect_objects with method='convex'":
            median_ms(lambda: detect_objects(cloud, convex_config), repeats),
    }

    def describe_all():
        return [describe_object(obj, dictionary, descriptor) for obj in objects]

    surfaces = [object_surface(o.cloud, descriptor) for o in objects]
    normals = [estimate_normals(s.points, descriptor) for s in surfaces]
    keys = [voxel_keypoints(s.points, descriptor.voxel_size) for s in surfaces]
    images = [spin_images(s.points[k], n[k], s.points, n) for s, n, k in zip(surfaces, normals, keys)]
    describe = {
        "surface thinning (5 mm)": median_ms(
            lambda: [object_surface(o.cloud, descriptor) for o in objects], repeats),
        "normals (Open3D)": median_ms(
            lambda: [estimate_normals(s.points, descriptor) for s in surfaces], repeats),
        "keypoints (voxel-nearest, VS 1 cm)": median_ms(
            lambda: [voxel_keypoints(s.points, 0.01) for s in surfaces], repeats),
        "spin images (numba)": median_ms(
            lambda: [spin_images(s.points[k], n[k], s.points, n)
                     for s, n, k in zip(surfaces, normals, keys)], repeats),
        "visual-word histograms": median_ms(
            lambda: [dictionary.transform(i) for i in images], repeats),
        "colour histograms": median_ms(
            lambda: [__import__("perception").color_histogram(o.colors) for o in objects], repeats),
        "describe_object, all objects": median_ms(describe_all, repeats),
    }
    whole = median_ms(lambda: [describe_object(o, dictionary, descriptor)
                               for o in detect_objects(cloud, config).objects], repeats)
    # PCL's figure is for the points above the table after the 1 cm voxel grid: the
    # same workload here is a 1 cm object surface (the default thins to 5 mm, 4x denser)
    coarse = descriptor.replace(surface_voxel_size=0.01)
    describe["describe_object, all objects, 1 cm surface (PCL's workload)"] = median_ms(
        lambda: [describe_object(obj, dictionary, coarse) for obj in objects], repeats)
    whole_coarse = median_ms(lambda: [describe_object(o, dictionary, coarse)
                                      for o in detect_objects(cloud, config).objects], repeats)

    # baselines in the same process
    finite = pre.cloud
    legacy = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(finite.points))
    base = {
        "voxel grid with trace, this package (same filtered cloud)": median_ms(
            lambda: voxel_grid(finite, 0.01), repeats),
        "voxel grouping, counting sort (this package's path on a dense grid)": median_ms(
            lambda: _voxelize(finite.points, finite.colors, 0.01), repeats),
        "voxel grouping, stable argsort + run reduction (the sort-based path)": median_ms(
            lambda: _voxelize_sorted(finite.points, finite.colors, 0.01), repeats),
        "Open3D voxel_down_sample (no trace)": median_ms(lambda: legacy.voxel_down_sample(0.01), repeats),
        "Open3D voxel_down_sample_and_trace": median_ms(
            lambda: legacy.voxel_down_sample_and_trace(0.01, legacy.get_min_bound(),
                                                        legacy.get_max_bound()), max(3, repeats // 3)),
        "Open3D DBSCAN min_points=1 clusters": median_ms(
            lambda: filter_by_size(_components_dbscan(above_pts, 0.02), 100, 25000), repeats),
        "RANSAC with Open3D's default probability 0.99999999": median_ms(
            lambda: find_table(down, TableConfig(probability=0.99999999)), repeats),
    }
    spin_args = [(np.ascontiguousarray(s.points[k]), np.ascontiguousarray(n[k]), s.points, n,
                  descriptor.image_width, descriptor.support_length, descriptor.support_angle_cos)
                 for s, n, k in zip(surfaces, normals, keys)]
    base["spin images of all objects, one kernel call each (no thread blocks)"] = median_ms(
        lambda: [_kernels.spin_images(*a) for a in spin_args], repeats)
    if objects:
        s, n, k = surfaces[0], normals[0], keys[0]
        sub = k[:60]
        base["spin images, NumPy reference (60 keypoints of object 0)"] = median_ms(
            lambda: spin_images_reference(s.points[sub], n[sub], s.points, n), 3)
        base["spin images, numba kernel (same 60 keypoints)"] = median_ms(
            lambda: spin_images(s.points[sub], n[sub], s.points, n), repeats)
    return {
        "scene": path.name,
        "points": len(cloud), "finite_in_range": len(pre.cloud), "voxels": len(down),
        "table_inliers": fit.plane.inlier_count, "points_above_table": len(above),
        "objects": len(objects),
        "object_points": [len(o.cloud) for o in objects],
        "surface_points": [len(s) for s in surfaces],
        "keypoints": [len(k) for k in keys],
        "detection_ms": stages, "description_ms": describe, "baselines_ms": base,
        "whole_pipeline_ms": whole,
        "whole_pipeline_1cm_surface_ms": whole_coarse,
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out/bench")
    parser.add_argument("--repeats", type=int, default=15)
    args = parser.parse_args(argv)
    folder = SHARED_DATA / "scenes" / "pcl"
    paths = [folder / name for name in SCENES]
    missing = [p for p in paths if not p.exists()]
    if missing:
        print(f"scenes missing: {missing}; set GRASPLING_SHARED_DATA", file=sys.stderr)
        return 1
    # warm up numba's caches and fit a 90-word dictionary on both scenes' objects
    pool = np.vstack([spin_image_pool(detect_objects(read_cloud(p)).objects) for p in paths])
    dictionary = VisualWordDictionary(n_words=90, seed=0).fit(pool)
    results = [bench_scene(p, args.repeats, dictionary) for p in paths]
    milk = results[1]
    pcl_total = sum(PCL_MILK_MS.values())
    report = {
        "benchmark": "perception", "repeats": args.repeats, "python": platform.python_version(),
        "machine": platform.machine(), "cpus": os.cpu_count(), "load_average": os.getloadavg(),
        "pool_spin_images": len(pool),
        "pcl_milk_reference_ms": {**PCL_MILK_MS, "total": pcl_total},
        "milk_whole_pipeline_ms": milk["whole_pipeline_ms"],
        "milk_ratio_to_pcl_total": {k: v / pcl_total for k, v in milk["whole_pipeline_ms"].items()},
        "milk_1cm_surface_ratio_to_pcl_total": {
            k: v / pcl_total for k, v in milk["whole_pipeline_1cm_surface_ms"].items()},
        "scenes": results,
    }
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "perception.json").write_text(json.dumps(report, indent=2) + "\n")
    for r in results:
        print(f"\n{r['scene']}: {r['points']} points, {r['finite_in_range']} finite in range, "
              f"{r['voxels']} voxels, {r['objects']} objects {r['object_points']}")
        print("      wall       cpu")
        for group in ("detection_ms", "description_ms", "baselines_ms"):
            for name, ms in r[group].items():
                print(f"  {ms['wall_ms']:8.2f}  {ms['cpu_ms']:8.2f} ms  {name}")
        whole = r["whole_pipeline_ms"]
        print(f"  {whole['wall_ms']:8.2f}  {whole['cpu_ms']:8.2f} ms  WHOLE PIPELINE "
              f"(cloud -> histograms of all objects)")
        coarse = r["whole_pipeline_1cm_surface_ms"]
        print(f"  {coarse['wall_ms']:8.2f}  {coarse['cpu_ms']:8.2f} ms  whole pipeline, 1 cm "
              f"object surface (PCL's workload)")
    ratio = report["milk_ratio_to_pcl_total"]
    print(f"\nmilk scene, whole pipeline: {milk['whole_pipeline_ms']['wall_ms']:.1f} ms wall "
          f"({100 * ratio['wall_ms']:.0f}% of PCL's {pcl_total:.0f} ms), "
          f"{milk['whole_pipeline_ms']['cpu_ms']:.1f} ms CPU ({100 * ratio['cpu_ms']:.0f}%); "
          f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")
    print(f"wrote {out / 'perception.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
