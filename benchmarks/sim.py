"""Speed of the simulation: rendering a frame, views per second, physics steps per second.

* ``frame``: one 640 x 480 RGB-D frame through pybullet's TinyRenderer, split into
  the raw render (``getCameraImage`` plus the exact depth conversion), the
  back-projection to an organised cloud, and the structured-light noise model;
  the back-projection is compared with Open3D's ``create_from_depth_image`` (the
  peer library doing the same job) in the same process.
* ``views``: views per second of the dataset renderer (render, noise, detection,
  crop selection, PCD and mask written) with the camera noise on: per object on one
  core, and ``render_dataset`` (what ``graspling render-dataset`` runs) over eight
  objects at the command's 18 views each on ``--jobs`` processes (2 cores) by the
  wall clock, the workers started before either is timed, each rendering only the
  object's region of the image (the default) against pybullet's full-frame
  TinyRenderer path, in the same run; ``sim_views.png`` shows them against the
  20 views/s of issue 13.
* ``steps``: physics steps per second of a tabletop world with five objects;
  :func:`bench_steps` takes a ``setup`` callable so the arm can be added to the
  same world and timed the same way.

Prints the figures and writes ``sim.json`` and ``sim_views.png`` to ``--out`` (default out/bench).

    .venv/bin/python benchmarks/sim.py --out out/bench
"""

from __future__ import annotations

import argparse
import logging
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Callable

import numpy as np
from graspling.evaluation.reporting import run_record, write_json
from graspling.sim.camera import back_project, structured_light_noise
from graspling.sim.objects import builtin_library
from graspling.sim.render import RenderConfig, render_object
from graspling.sim.world import TabletopWorld, WorldConfig

logger = logging.getLogger("benchmarks.sim")

FIVE = (("mug_1", (0.35, -0.2)), ("bottle_1", (0.5, 0.0)), ("box_1", (0.6, 0.22)),
        ("bowl_1", (0.35, 0.18)), ("can_2", (0.62, -0.2)))


CPU: dict[str, float] = {}  # the same medians in process CPU time (steadier on a shared machine)


def median_time(fn, repeats: int, label: str | None = None) -> float:
    """Median wall time of ``fn``; with a ``label`` the median CPU time goes into ``CPU``."""
    fn()  # warm up
    samples, cpu = [], []
    for _ in range(repeats):
        start, start_cpu = time.perf_counter(), time.process_time()
        fn()
        samples.append(time.perf_counter() - start)
        cpu.append(time.process_time() - start_cpu)
    if label is not None:
        CPU[label] = statistics.median(cpu)
    return statistics.median(samples)


def five_object_world(config: WorldConfig | None = None) -> TabletopWorld:
    library = builtin_library()
    world = TabletopWorld(config)
    for i, (name, xy) in enumerate(FIVE):
        world.add_object(library[name], xy=xy, yaw=0.3 * i, seed=i)
    return world


def bench_frame(repeats: int) -> dict:
    import open3d as o3d

    world = five_object_world()
    camera = world.camera
    rgb, depth, _ = camera.render(world.client)
    K = camera.intrinsics
    rng = np.random.default_rng(0)
    o3d_depth = o3d.geometry.Image(np.nan_to_num(depth, nan=0.0).astype(np.float32))
    o3d_k = o3d.camera.PinholeCameraIntrinsic(depth.shape[1], depth.shape[0], K[0, 0], K[1, 1],
                                              K[0, 2], K[1, 2])

    def open3d_back_project():
        o3d.geometry.PointCloud.create_from_depth_image(o3d_depth, o3d_k, depth_scale=1.0,
                                                        depth_trunc=10.0, project_valid_depth_only=False)

    figures = {
        "render_s": median_time(lambda: camera.render(world.client), repeats, "render_s"),
        "back_project_s": median_time(lambda: back_project(depth, K), repeats, "back_project_s"),
        "open3d_back_project_s": median_time(open3d_back_project, repeats, "open3d_back_project_s"),
        "noise_s": median_time(lambda: structured_light_noise(depth, K, camera.noise, rng), repeats, "noise_s"),
        "capture_clean_s": median_time(lambda: world.capture(noise=False), repeats, "capture_clean_s"),
        "capture_noisy_s": median_time(lambda: world.capture(noise=True), repeats, "capture_noisy_s"),
    }
    figures["back_project_speedup_vs_open3d"] = figures["open3d_back_project_s"] / figures["back_project_s"]
    figures["render_and_back_project_s"] = figures["capture_clean_s"]
    figures["frames_per_second_clean"] = 1.0 / figures["capture_clean_s"]
    figures["frames_per_second_noisy"] = 1.0 / figures["capture_noisy_s"]
    figures["size"] = [world.config.camera.width, world.config.camera.height]
    figures["cpu"] = dict(CPU)
    world.close()
    return figures


def bench_views(objects: tuple[str, ...], views: int, region_only: bool = True) -> dict:
    library = builtin_library()
    config = RenderConfig(views_per_object=views, preview=False, region_only=region_only)
    per_object = {}
    with tempfile.TemporaryDirectory() as tmp:
        render_object(library["can_3"], Path(tmp) / "warm", config.replace(views_per_object=1))
        for name in objects:
            start, start_cpu = time.perf_counter(), time.process_time()
            render_object(library[name], Path(tmp) / name, config)
            seconds, cpu = time.perf_counter() - start, time.process_time() - start_cpu
            per_object[name] = {"seconds": seconds, "cpu_seconds": cpu, "views_per_second": views / seconds,
                                "views_per_cpu_second": views / cpu}
    return {"views_per_object": views, "region_only": region_only, "per_object": per_object,
            "views_per_second_median": statistics.median(v["views_per_second"] for v in per_object.values()),
            "views_per_cpu_second_median": statistics.median(v["views_per_cpu_second"]
                                                             for v in per_object.values())}


def bench_dataset(objects: tuple[str, ...], views: int, jobs: int, region_only: bool) -> dict:
    """``render_dataset`` of ``objects`` on ``jobs`` processes: views per wall second,
    the command's whole work (render, noise, detection, crop choice, PCD and mask
    written, manifest) from the call to its return."""
    from graspling.sim.objects import ObjectLibrary
    from graspling.sim.render import render_dataset

    library = builtin_library()
    subset = ObjectLibrary([library[n] for n in objects], name="bench")
    config = RenderConfig(views_per_object=views, preview=False, region_only=region_only)
    load_before = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        start, start_cpu = time.perf_counter(), time.process_time()
        render_dataset(subset, tmp, config=config, jobs=jobs, progress=False)
        seconds = time.perf_counter() - start
    total = views * len(objects)
    return {"objects": len(objects), "views": total, "jobs": jobs, "region_only": region_only,
            "seconds": seconds, "views_per_second": total / seconds,
            "load_average_before": load_before, "load_average_after": os.getloadavg()[0]}


def warm_workers(jobs: int) -> None:
    """Start the ``jobs`` joblib workers (imports, numba caches) before any timing:
    joblib keeps them for the next calls, so whichever path ran first would otherwise
    pay their start alone."""
    bench_dataset(("can_3", "box_2", "ball_1", "cup_1")[:max(2, 2 * jobs)], 1, jobs, region_only=True)


def plot_views(views: dict, views_full: dict, dataset: dict, dataset_full: dict, path: Path,
               target: float = 20.0) -> Path:
    from graspling.evaluation.reporting import pyplot

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4))
    labels = ["one core", f"render_dataset, {dataset['jobs']} processes"]
    region = [views["views_per_second_median"], dataset["views_per_second"]]
    full = [views_full["views_per_second_median"], dataset_full["views_per_second"]]
    x = np.arange(len(labels))
    ax.bar(x - 0.2, region, 0.4, label="object's region (default)")
    ax.bar(x + 0.2, full, 0.4, label="full frame (pybullet TinyRenderer)")
    for i in range(len(labels)):
        ax.text(x[i] - 0.2, region[i], f"{region[i]:.1f}", ha="center", va="bottom")
        ax.text(x[i] + 0.2, full[i], f"{full[i]:.1f}", ha="center", va="bottom")
    ax.axhline(target, color="k", ls="--", lw=1, label=f"{target:.0f} views/s (issue 13)")
    ax.set_xticks(x, labels)
    ax.set_ylabel("object views per wall second, noise on")
    ax.set_title(f"one core: {views['views_per_object']} views x {len(views['per_object'])} objects; "
                 f"render_dataset: {dataset['views']} views of {dataset['objects']} objects\n"
                 f"load average {dataset['load_average_before']:.1f} on {os.cpu_count()} CPUs", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def bench_steps(setup: Callable[[TabletopWorld], None] | None = None, steps: int = 2400,
                repeats: int = 3) -> dict:
    """Steps per second of the five-object world; ``setup(world)`` may add more (the arm)."""
    world = five_object_world()
    if setup is not None:
        setup(world)
    seconds = median_time(lambda: world.step(steps), repeats, "steps")
    world.close()
    return {"bodies": 5, "steps": steps, "steps_per_second": steps / seconds,
            "steps_per_cpu_second": steps / CPU["steps"],
            "real_time_factor": steps * world.config.time_step / seconds}


# -- the arm (sim.arm; the full arm benchmark is benchmarks/sim_arm.py) ---------
def bench_steps_with_arm(steps: int = 2400, repeats: int = 3) -> dict:
    """Steps per second of the five-object world with the JACO-style arm holding its pose."""
    from graspling.sim.arm import JacoArm

    return bench_steps(setup=lambda world: JacoArm(world.client), steps=steps, repeats=repeats)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out/bench")
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--views", type=int, default=6, help="views per object of the one-core figure")
    parser.add_argument("--dataset-views", type=int, default=RenderConfig().views_per_object,
                        help="views per object of the render_dataset figure (the command's default)")
    parser.add_argument("--jobs", type=int, default=2, help="processes of the dataset figure")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)

    frame = bench_frame(args.repeats)
    views = bench_views(("mug_1", "bowl_2", "marker_2"), args.views)
    views_full = bench_views(("mug_1", "bowl_2", "marker_2"), args.views, region_only=False)
    several = ("mug_1", "bowl_2", "marker_2", "box_1", "bottle_2", "can_1", "cup_2", "book_1")
    warm_workers(args.jobs)
    dataset = bench_dataset(several, args.dataset_views, args.jobs, region_only=True)
    dataset_full = bench_dataset(several, args.dataset_views, args.jobs, region_only=False)
    steps = bench_steps()
    steps_arm = bench_steps_with_arm()
    print(f"640x480 frame: render {frame['render_s'] * 1e3:.1f} ms, back-project "
          f"{frame['back_project_s'] * 1e3:.1f} ms (Open3D {frame['open3d_back_project_s'] * 1e3:.1f} ms, "
          f"x{frame['back_project_speedup_vs_open3d']:.2f}), noise {frame['noise_s'] * 1e3:.1f} ms")
    print(f"capture clean {frame['capture_clean_s'] * 1e3:.1f} ms ({frame['frames_per_second_clean']:.1f} fps), "
          f"noisy {frame['capture_noisy_s'] * 1e3:.1f} ms ({frame['frames_per_second_noisy']:.1f} fps)")
    print("CPU time: " + ", ".join(f"{k} {v * 1e3:.1f} ms" for k, v in frame["cpu"].items()))
    for label, v in (("object's region", views), ("full frame (TinyRenderer's whole image)", views_full)):
        print(f"dataset renderer, {label}, noise on: {v['views_per_second_median']:.2f} views/s on one core "
              f"({v['views_per_cpu_second_median']:.2f} per CPU second): "
              + ", ".join(f"{k} {o['views_per_second']:.2f}" for k, o in v["per_object"].items()))
    print(f"render_dataset (the render-dataset command), {dataset['views']} views of {dataset['objects']} "
          f"objects on {args.jobs} processes, noise on, wall clock: {dataset['views_per_second']:.1f} views/s "
          f"rendering the object's region, {dataset_full['views_per_second']:.1f} views/s full frame "
          f"(x{dataset['views_per_second'] / dataset_full['views_per_second']:.1f}); load average "
          f"{dataset['load_average_before']:.1f} before, {dataset_full['load_average_after']:.1f} after, "
          f"on {os.cpu_count()} CPUs")
    print(f"physics, five objects: {steps['steps_per_second']:.0f} steps/s "
          f"({steps['real_time_factor']:.1f}x real time; {steps['steps_per_cpu_second']:.0f} per CPU second)")
    print(f"physics, five objects and the arm: {steps_arm['steps_per_second']:.0f} steps/s "
          f"({steps_arm['real_time_factor']:.1f}x real time; {steps_arm['steps_per_cpu_second']:.0f} per CPU second)")
    path = write_json(Path(args.out) / "sim.json",
                      {**run_record("bench-sim", {"repeats": args.repeats, "views": args.views}),
                       "frame": frame, "views": views, "views_full_frame": views_full,
                       "dataset": dataset, "dataset_full_frame": dataset_full,
                       "load_average": os.getloadavg(),
                       "steps": steps, "steps_with_arm": steps_arm})
    png = plot_views(views, views_full, dataset, dataset_full, Path(args.out) / "sim_views.png")
    print(f"wrote {path} and {png}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
