"""Stage timings of the perception pipeline on PCL's two tabletop scenes, and PCL
itself run side by side in the same benchmark run.

PCL: when ``pkg-config`` finds PCL, ``../shared/peers/pcl_pipeline.cpp`` (the classic
PCL tabletop chain: NaN + z pass-through + 1 cm voxel grid, RANSAC plane, hull +
prism, Euclidean clusters, normals + spin images at every point of each 1 cm
cluster) is compiled into ``OUT/pcl_pipeline`` and run on the milk scene in
``--rounds`` rounds, each followed by Graspling on the same scene: (a) the same five
steps on PCL's exact workload (1 cm object points, spin images of width 8 at every
point, support-angle cosine 0.5, 5 cm support, 2 cm normal radius), and (b) the whole
pipeline, cloud to the visual-word histograms of all objects, with the library's
default Euclidean clustering and (second figure) with the convex segmentation the
commands use. Ratios are Graspling / PCL of medians taken in the same round, so both
see the same load on a shared machine; ``make bench`` installs ``libpcl-dev`` when
root. Without PCL the side-by-side part is skipped and says why; no PCL figure is
ever quoted from elsewhere.

For each scene also: the median (over ``--repeats`` runs) of every stage, and
in-process baselines: Open3D's own voxel downsampling (with and without the point
trace), Open3D DBSCAN against the KD-tree graph for the clusters, Open3D's default
RANSAC probability against PCL's 0.99, the counting-sort voxel grouping against the
argsort one, the spin images on thread blocks against one kernel call per object,
and the plain NumPy spin images against the numba kernel.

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
    color_histogram,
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
PEER_SOURCE = Path(os.environ.get("GRASPLING_PEERS", SHARED_DATA.parent / "peers")) / "pcl_pipeline.cpp"
PCL_MODULES = ("pcl_io", "pcl_filters", "pcl_segmentation", "pcl_features", "pcl_surface",
               "pcl_search", "pcl_kdtree", "pcl_sample_consensus", "pcl_common")
#: PCL's steps, as pcl_pipeline.cpp names them, and what Graspling runs for each
PCL_STEPS = ("1 preprocess+voxel", "2 plane", "3 hull+prism", "4 clusters", "5 normals+spin")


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
        "normals of every surface point (kernel, Open3D's to the last bit)": median_ms(
            lambda: [estimate_normals(s.points, descriptor) for s in surfaces], repeats),
        "normals of the keypoints only (what describe_object computes)": median_ms(
            lambda: [estimate_normals(s.points, descriptor, at=k) for s, k in zip(surfaces, keys)],
            repeats),
        "keypoints (voxel-nearest, VS 1 cm)": median_ms(
            lambda: [voxel_keypoints(s.points, 0.01) for s in surfaces], repeats),
        "spin images (numba)": median_ms(
            lambda: [spin_images(s.points[k], n[k], s.points, n)
                     for s, n, k in zip(surfaces, normals, keys)], repeats),
        "visual-word histograms": median_ms(
            lambda: [dictionary.transform(i) for i in images], repeats),
        "colour histograms": median_ms(
            lambda: [color_histogram(o.colors) for o in objects], repeats),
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
    def open3d_normals(points):
        pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
        pcd.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(
            radius=descriptor.normal_radius, max_nn=descriptor.normal_max_nn))
        pcd.orient_normals_towards_camera_location(np.asarray(descriptor.viewpoint, dtype=float))
        return np.asarray(pcd.normals)

    base["normals of every surface point, Open3D estimate_normals + orient (the same normals)"] = \
        median_ms(lambda: [open3d_normals(s.points) for s in surfaces], repeats)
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


# -- PCL, side by side ------------------------------------------------------------
def build_pcl_peer(out: Path) -> tuple[Path | None, str]:
    """Compile the PCL peer into ``out`` when pkg-config finds PCL; ``(binary, note)``."""
    import shutil
    import subprocess

    if not PEER_SOURCE.is_file():
        return None, f"peer source not found: {PEER_SOURCE}"
    if shutil.which("pkg-config") is None or subprocess.run(
            ["pkg-config", "--exists", *PCL_MODULES]).returncode != 0:
        return None, "pkg-config does not find PCL (Debian/Ubuntu: apt-get install libpcl-dev; make bench does it as root)"
    binary = out / "pcl_pipeline"
    if binary.exists() and binary.stat().st_mtime > PEER_SOURCE.stat().st_mtime:
        return binary, "cached build"
    flags = subprocess.run(["pkg-config", "--cflags", "--libs", *PCL_MODULES], capture_output=True,
                           text=True, check=True).stdout.split()
    print(f"compiling {PEER_SOURCE.name} against PCL "
          f"{subprocess.run(['pkg-config', '--modversion', 'pcl_common'], capture_output=True, text=True).stdout.strip()}"
          " (about a minute)", flush=True)
    built = subprocess.run(["g++", "-O2", "-std=c++17", "-fopenmp", str(PEER_SOURCE), *flags, "-o",
                            str(binary)], capture_output=True, text=True)
    if built.returncode != 0:
        return None, f"g++ failed: {built.stderr[-400:]}"
    return binary, "built"


def run_pcl(binary: Path, scene: Path, repeats: int, threads: int = 2) -> dict:
    """One run of the peer: median ms per step over ``repeats`` (its own JSON line)."""
    import subprocess

    env = dict(os.environ, OMP_NUM_THREADS=str(threads))
    done = subprocess.run([str(binary), str(scene), str(repeats)], capture_output=True, text=True,
                          env=env, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def pcl_workload_steps(cloud, repeats: int) -> dict:
    """Graspling doing PCL's five steps on PCL's workload: 1 cm voxels, Euclidean
    clusters (2 cm, 100-25000), normals (2 cm radius) and spin images of width 8,
    support-angle cosine 0.5 and 5 cm support at every point of each cluster."""
    config = DetectionConfig()
    spin = DescriptorConfig(image_width=8, support_angle_cos=0.5, support_length=0.05,
                            normal_radius=0.02)
    runs: dict[str, list[float]] = {k: [] for k in PCL_STEPS + ("total",)}
    objects = 0
    for _ in range(repeats):
        t0 = time.perf_counter()
        down = preprocess(cloud, config.preprocess).downsampled
        t1 = time.perf_counter()
        fit = find_table(down, config.table)
        t2 = time.perf_counter()
        hull = table_hull(fit.plane, down.points[fit.inliers])
        rest = np.ones(len(down), dtype=bool)  # as detect_objects: all but the table
        rest[fit.inliers] = False
        rest = np.flatnonzero(rest)
        above = down.points[rest[prism_mask(down.points[rest], hull, config.prism)]]
        t3 = time.perf_counter()
        labels = filter_by_size(_components_kdtree(above, 0.02), 100, 25000)
        order = np.argsort(labels, kind="stable")
        starts = np.searchsorted(labels[order], np.arange(labels.max() + 2))
        t4 = time.perf_counter()
        objects = 0
        for k in range(labels.max() + 1):
            pts = np.ascontiguousarray(above[order[starts[k]:starts[k + 1]]])
            normals = estimate_normals(pts, spin)
            spin_images(pts, normals, pts, normals, spin.image_width, spin.support_length,
                        spin.support_angle_cos)
            objects += 1
        t5 = time.perf_counter()
        for key, (a, b) in zip(PCL_STEPS + ("total",),
                               ((t0, t1), (t1, t2), (t2, t3), (t3, t4), (t4, t5), (t0, t5))):
            runs[key].append(1000.0 * (b - a))
    return {"objects": objects, **{k: statistics.median(v) for k, v in runs.items()}}


def whole_pipeline_ms(cloud, dictionary, config: DetectionConfig, repeats: int) -> float:
    descriptor = DescriptorConfig()
    return median_ms(lambda: [describe_object(o, dictionary, descriptor)
                              for o in detect_objects(cloud, config).objects], repeats)["wall_ms"]


#: the whole pipeline's steps, as :func:`pipeline_steps_ms` times them
PIPELINE_STEPS = ("preprocess (NaN, range, 1 cm voxels)", "table (RANSAC + refit)",
                  "hull + prism", "segmentation", "candidates (full-resolution points, boxes, "
                  "constraints)", "surface (5 mm)", "keypoints", "normals (at the keypoints)",
                  "spin images", "visual words", "colour histograms")


def pipeline_steps_ms(cloud, dictionary, config: DetectionConfig, repeats: int) -> dict:
    """Where the whole pipeline's time goes: median ms of each step of ``detect_objects``
    (its own ``timings``) and of each part of ``describe_object`` over all objects
    (the same functions it calls, timed one by one on the same objects)."""
    descriptor = DescriptorConfig()
    runs: dict[str, list[float]] = {k: [] for k in PIPELINE_STEPS}
    for _ in range(repeats):
        stages: dict[str, float] = {}
        objects = detect_objects(cloud, config, timings=stages).objects
        for key, stage in zip(PIPELINE_STEPS[:5], ("preprocess", "table", "prism", "clustering",
                                                    "constraints")):
            runs[key].append(1000.0 * stages[stage])
        clock = time.perf_counter
        t0 = clock()
        surfaces = [object_surface(o.cloud, descriptor) for o in objects]
        t1 = clock()
        keys = [voxel_keypoints(s.points, descriptor.voxel_size) for s in surfaces]
        t2 = clock()
        # as compute_spin_images: without a support angle, the keypoints' normals only
        normals = [estimate_normals(s.points, descriptor, at=k) for s, k in zip(surfaces, keys)]
        t3 = clock()
        images = [spin_images(s.points[k], n, s.points, np.zeros_like(s.points),
                              descriptor.image_width, descriptor.support_length,
                              descriptor.support_angle_cos)
                  for s, n, k in zip(surfaces, normals, keys)]
        t4 = clock()
        [dictionary.transform(i) for i in images]
        t5 = clock()
        [color_histogram(o.colors) for o in objects]
        t6 = clock()
        for key, (a, b) in zip(PIPELINE_STEPS[5:], ((t0, t1), (t1, t2), (t2, t3), (t3, t4),
                                                    (t4, t5), (t5, t6))):
            runs[key].append(1000.0 * (b - a))
    return {k: statistics.median(v) for k, v in runs.items()}


def side_by_side(binary: Path, scene: Path, dictionary, rounds: int, repeats: int) -> dict:
    """``rounds`` of: PCL, Graspling on PCL's workload, Graspling's whole pipeline
    (Euclidean, then convex); ratios of the medians within each round."""
    cloud = read_cloud(scene)
    euclidean = DetectionConfig()
    convex = euclidean.replace(clustering=euclidean.clustering.replace(method="convex"))
    per_round = []
    for _ in range(rounds):
        pcl = run_pcl(binary, scene, repeats)
        ours = pcl_workload_steps(cloud, repeats)
        whole = whole_pipeline_ms(cloud, dictionary, euclidean, repeats)
        whole_convex = whole_pipeline_ms(cloud, dictionary, convex, repeats)
        per_round.append({"pcl_ms": pcl, "graspling_pcl_workload_ms": ours,
                          "graspling_whole_pipeline_ms": whole,
                          "graspling_whole_pipeline_convex_ms": whole_convex,
                          "graspling_whole_pipeline_steps_ms": pipeline_steps_ms(
                              cloud, dictionary, euclidean, repeats),
                          "graspling_whole_pipeline_convex_steps_ms": pipeline_steps_ms(
                              cloud, dictionary, convex, repeats),
                          "load_average": os.getloadavg()[0]})
    def med(get):
        return statistics.median(get(r) for r in per_round)

    steps = {k: {"pcl_ms": med(lambda r: r["pcl_ms"][k]),
                 "graspling_ms": med(lambda r: r["graspling_pcl_workload_ms"][k]),
                 "ratio": med(lambda r: r["graspling_pcl_workload_ms"][k] / r["pcl_ms"][k])}
             for k in PCL_STEPS + ("total",)}
    return {
        "scene": scene.name, "rounds": rounds, "repeats": repeats,
        "pcl_objects": per_round[-1]["pcl_ms"]["objects"],
        "pcl_spin_images": per_round[-1]["pcl_ms"]["spin_images"],
        "graspling_objects": per_round[-1]["graspling_pcl_workload_ms"]["objects"],
        "same_steps": steps,
        "whole_pipeline": {
            "euclidean_ms": med(lambda r: r["graspling_whole_pipeline_ms"]),
            "convex_ms": med(lambda r: r["graspling_whole_pipeline_convex_ms"]),
            "pcl_total_ms": steps["total"]["pcl_ms"],
            "ratio_euclidean": med(lambda r: r["graspling_whole_pipeline_ms"] / r["pcl_ms"]["total"]),
            "ratio_convex": med(lambda r: r["graspling_whole_pipeline_convex_ms"] / r["pcl_ms"]["total"]),
            "steps_ms": {k: med(lambda r: r["graspling_whole_pipeline_steps_ms"][k])
                         for k in PIPELINE_STEPS},
            "convex_steps_ms": {k: med(lambda r: r["graspling_whole_pipeline_convex_steps_ms"][k])
                                for k in PIPELINE_STEPS},
        },
        "per_round": per_round,
    }


def plot_side_by_side(result: dict, path: Path) -> None:
    from graspling.evaluation.reporting import pyplot

    plt = pyplot()
    steps = list(PCL_STEPS)
    pcl = [result["same_steps"][k]["pcl_ms"] for k in steps]
    ours = [result["same_steps"][k]["graspling_ms"] for k in steps]
    fig, axes = plt.subplots(1, 3, figsize=(16, 4.5), gridspec_kw={"width_ratios": [3, 2, 3]})
    x = np.arange(len(steps))
    axes[0].bar(x - 0.2, pcl, 0.4, label="PCL (pcl_pipeline.cpp)")
    axes[0].bar(x + 0.2, ours, 0.4, label="Graspling, PCL's workload")
    axes[0].set_xticks(x, [k.split(" ", 1)[1] for k in steps], rotation=20)
    axes[0].set_ylabel("median wall ms")
    axes[0].legend()
    axes[0].set_title("the same steps, same run")
    whole = result["whole_pipeline"]
    names = ["PCL total", "Graspling\n(Euclidean)", "Graspling\n(convex)"]
    values = [whole["pcl_total_ms"], whole["euclidean_ms"], whole["convex_ms"]]
    axes[1].bar(names, values, color=["C0", "C1", "C2"])
    for i, v in enumerate(values):
        axes[1].text(i, v, f"{v:.0f}", ha="center", va="bottom")
    axes[1].set_title(f"cloud to histograms: ratio {whole['ratio_euclidean']:.2f} / "
                      f"{whole['ratio_convex']:.2f}")
    steps_ms = [whole["steps_ms"], whole["convex_steps_ms"]]
    bottom = np.zeros(2)
    colours = plt.cm.tab20(np.linspace(0, 1, len(PIPELINE_STEPS)))
    for name, colour in zip(PIPELINE_STEPS, colours):
        heights = np.array([s[name] for s in steps_ms])
        axes[2].bar([0, 1], heights, 0.5, bottom=bottom, color=colour, label=name.split(" (")[0])
        bottom += heights
    axes[2].bar([2], [whole["pcl_total_ms"]], 0.5, color="C0")
    axes[2].set_xticks([0, 1, 2], ["Euclidean", "convex", "PCL total"])
    axes[2].set_ylabel("median wall ms per step")
    axes[2].set_title("where the whole pipeline's time goes")
    axes[2].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    fig.suptitle(f"{result['scene']}: {result['rounds']} rounds x {result['repeats']} repeats")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out/bench")
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--rounds", type=int, default=3, help="PCL / Graspling rounds side by side")
    parser.add_argument("--pcl-only", action="store_true",
                        help="only the side-by-side part, not the per-stage breakdown")
    args = parser.parse_args(argv)
    folder = SHARED_DATA / "scenes" / "pcl"
    paths = [folder / name for name in SCENES]
    missing = [p for p in paths if not p.exists()]
    if missing:
        print(f"scenes missing: {missing}; set GRASPLING_SHARED_DATA", file=sys.stderr)
        return 1
    # warm up numba's caches and fit a 90-word dictionary on both scenes' objects
    pool = np.vstack([spin_image_pool(detect_objects(read_cloud(p)).objects) for p in paths])
    dictionary = VisualWordDictionary(n_words=90, random_state=0).fit(pool)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    binary, note = build_pcl_peer(out)
    peer = None
    if binary is not None:
        peer = side_by_side(binary, paths[1], dictionary, args.rounds, args.repeats)
        plot_side_by_side(peer, out / "perception_pcl.png")
    results = [] if args.pcl_only else [bench_scene(p, args.repeats, dictionary) for p in paths]
    report = {
        "benchmark": "perception", "repeats": args.repeats, "python": platform.python_version(),
        "machine": platform.machine(), "cpus": os.cpu_count(), "load_average": os.getloadavg(),
        "pool_spin_images": len(pool),
        "pcl_peer": {"binary": str(binary) if binary else None, "note": note},
        "pcl_side_by_side": peer,
        "scenes": results,
    }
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
    if peer is None:
        print(f"\nPCL side by side: skipped ({note})")
    else:
        print(f"\nPCL 1.13 side by side on {peer['scene']} ({peer['rounds']} rounds x "
              f"{peer['repeats']} repeats, medians; ratio = Graspling / PCL within a round):")
        print("       PCL  Graspling  ratio   step (Graspling on PCL's workload: 1 cm points, "
              "width-8 spin images at every point)")
        for name, step in peer["same_steps"].items():
            print(f"  {step['pcl_ms']:8.1f}  {step['graspling_ms']:8.1f}  {step['ratio']:5.2f}   {name}")
        whole = peer["whole_pipeline"]
        print(f"  whole pipeline, cloud -> histograms of all objects: {whole['euclidean_ms']:.1f} ms "
              f"= {whole['ratio_euclidean']:.2f} x PCL's {whole['pcl_total_ms']:.1f} ms (Euclidean); "
              f"{whole['convex_ms']:.1f} ms = {whole['ratio_convex']:.2f} x with convex segmentation")
        print("  where the whole pipeline's time goes (median ms per step; Euclidean / convex):")
        for name in PIPELINE_STEPS:
            print(f"  {whole['steps_ms'][name]:8.2f}  {whole['convex_steps_ms'][name]:8.2f}   {name}")
        print(f"  {sum(whole['steps_ms'].values()):8.2f}  {sum(whole['convex_steps_ms'].values()):8.2f}"
              f"   sum of the steps")
        print(f"  load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs (per round: "
              + ", ".join(f"{r['load_average']:.1f}" for r in peer["per_round"])
              + f"); wrote {out / 'perception_pcl.png'}")
    print(f"wrote {out / 'perception.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
