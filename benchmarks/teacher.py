"""Speed of the simulated teacher and of the Naive Bayes learner's per-view work.

Figures (median of repeats, in one process):

- one simulated-teacher run over 37 categories on cached features (the view
  histograms are in memory, as after the first run over a dataset): seconds per
  run and per ask, for the Naive Bayes and the instance-based learner;
- the same Naive Bayes run learning through the Perceptual Memory (``teach
  --memory``: a synced batch per taught view), as a ratio to the in-memory run;
- the Naive Bayes learner's ``predict`` + ``partial_fit`` of one view at a time
  (what the teacher does on every ask and correction) against scikit-learn's
  ``MultinomialNB`` doing the same work (told every category up front, as it must
  be), as a ratio.

Features: ``--features FILE.npz`` (written by ``graspling teach`` users with
``ViewFeatures.save``, e.g. rendered real meshes); otherwise seeded synthetic
histograms with 37 categories, 3 instances each, 30 views per instance, 90 words.

Feature extraction (``--extraction-views 1000,10000,20000``): spin images of a
synthetic set of cloud files of that size (seeded boxes, cylinders and spheres in
20 categories x 5 instances, the visible half of each seen from a random viewpoint
0.8 m away, ~2,400 points per view with 1 mm noise, like a rendered crop), four
ways in the same run: the plain single-process loop a user would write
(``read_cloud`` + ``perception.compute_spin_images`` per file, results dropped),
which lets one view's normals and spin images use every core; the same loop kept
to one thread (``perception.limit_threads(1)``), the serial cost of the work;
Graspling's extraction into a fresh chunked cache in this process (``jobs=1``) and
on two workers (``jobs=2``, one thread each). Views per second, CPU seconds (this
process and its workers), the main process's peak resident memory, and the ratios
to both loops: a super-linear cost would show as a ratio falling with the size.
``--extraction-serial 1000,20000`` picks the sizes that also run ``jobs=1``.

    .venv/bin/python benchmarks/teacher.py --out out/bench
    .venv/bin/python benchmarks/teacher.py --extraction-views 1000,10000,20000 --out out/bench
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
from graspling.concepts import IncrementalNaiveBayes, InstanceBasedLearner
from graspling.evaluation.datasets import synthetic_views
from graspling.evaluation.features import ViewFeatures
from graspling.evaluation.reporting import run_record, write_json
from graspling.evaluation.teacher import SimulatedTeacher


def median_time(fn, repeats: int) -> tuple[float, object]:
    times, result = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times), result


def per_view_loop(learner_factory, X, y, classes=None) -> float:
    """Predict each view, then teach it (the ask + correct step), one view at a time."""
    learner = learner_factory()
    start = time.perf_counter()
    for i in range(len(y)):
        row = X[i:i + 1]
        if i:
            learner.predict(row)
        if classes is not None:
            learner.partial_fit(row, y[i:i + 1], classes=classes)
        else:
            learner.partial_fit(row, y[i:i + 1])
    return (time.perf_counter() - start) / len(y)


# -- feature extraction -------------------------------------------------------
SHAPES = ("box", "cylinder", "sphere")


def _surface(kind: str, dims: np.ndarray, n: int, rng) -> np.ndarray:
    """``n`` points on a closed shape centred at the origin."""
    if kind == "box":
        p = rng.uniform(-1, 1, (n, 3))
        axis = rng.integers(0, 3, n)
        p[np.arange(n), axis] = np.where(rng.random(n) < 0.5, -1.0, 1.0)
        return p * dims / 2
    if kind == "cylinder":
        r, h = dims[0] / 2, dims[2]
        t = rng.uniform(0, 2 * np.pi, n)
        on_cap = rng.random(n) < (r / (r + h))
        radial = np.where(on_cap, r * np.sqrt(rng.random(n)), r)
        z = np.where(on_cap, np.where(rng.random(n) < 0.5, -h / 2, h / 2), rng.uniform(-h / 2, h / 2, n))
        return np.column_stack([radial * np.cos(t), radial * np.sin(t), z])
    p = rng.normal(size=(n, 3))
    return p / np.linalg.norm(p, axis=1, keepdims=True) * dims / 2


def synthetic_view(kind: str, dims: np.ndarray, rng, points: int = 2400) -> np.ndarray:
    """The visible half of a shape seen from a random viewpoint 0.8 m away, in the camera
    frame (z forward), with 1 mm noise."""
    surface = _surface(kind, dims, 2 * points, rng)
    elevation, azimuth = np.radians(rng.uniform(30, 60)), rng.uniform(0, 2 * np.pi)
    towards = np.array([np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth),
                        np.sin(elevation)])  # from the object to the camera
    visible = surface[surface @ towards > 0]
    forward = -towards
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    camera = visible @ np.column_stack([right, down, forward]) + [0.0, 0.0, 0.8]
    return camera + rng.normal(0, 0.001, camera.shape)


def write_synthetic_cloud_set(root: Path, n_views: int, categories: int = 20, instances: int = 5,
                              seed: int = 0) -> Path:
    """A Washington-layout folder of ``n_views`` synthetic view clouds (made once)."""
    from graspling.perception import write_cloud

    per_instance = max(1, n_views // (categories * instances))
    done = root / ".complete"
    if done.exists():
        return root
    rng = np.random.default_rng(seed)
    for c in range(categories):
        kind = SHAPES[c % len(SHAPES)]
        base = rng.uniform(0.05, 0.16, 3)
        for i in range(1, instances + 1):
            dims = base * rng.uniform(0.85, 1.15)
            folder = root / f"shape{c:02d}" / f"shape{c:02d}_{i}"
            folder.mkdir(parents=True, exist_ok=True)
            for v in range(per_instance):
                write_cloud(folder / f"shape{c:02d}_{i}_1_{v + 1}.pcd", synthetic_view(kind, dims, rng))
    done.write_text(str(n_views))
    return root


class Meter:
    """Wall and CPU seconds (this process and its child processes) and this process's
    peak resident memory over a block."""

    def __enter__(self):
        import psutil

        self._me = psutil.Process()
        self._children0 = self._child_times()
        self._cpu0 = time.process_time()
        self._start = time.perf_counter()
        self.peak_rss = self._me.memory_info().rss
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._sample, daemon=True)
        self._thread.start()
        return self

    def _child_times(self) -> dict[int, float]:
        out = {}
        for child in self._me.children(recursive=True):
            try:
                t = child.cpu_times()
                out[child.pid] = t.user + t.system
            except Exception:  # a child that just ended
                continue
        return out

    def _sample(self) -> None:
        while not self._stop.wait(0.2):
            self.peak_rss = max(self.peak_rss, self._me.memory_info().rss)

    def __exit__(self, *exc):
        self.seconds = time.perf_counter() - self._start
        own = time.process_time() - self._cpu0
        after = self._child_times()
        children = sum(t - self._children0.get(pid, 0.0) for pid, t in after.items())
        self._stop.set()
        self._thread.join()
        self.cpu_seconds = own + children
        return False


def plain_loop(paths, descriptor, threads: int | None = None) -> None:
    """``read_cloud`` + ``compute_spin_images`` per file; ``threads=1`` keeps perception on
    one thread (by default a view's normals and spin images use every core)."""
    from graspling.perception import compute_spin_images, limit_threads, read_cloud

    with limit_threads(threads):
        for path in paths:
            compute_spin_images(read_cloud(path), descriptor)


def extraction_benchmark(sizes, serial_sizes, data_dir: Path) -> dict:
    from graspling.evaluation.datasets import load_dataset
    from graspling.evaluation.features import (ExtractionReport, RepresentationConfig,
                                               extract_spin_images)

    config = RepresentationConfig()
    descriptor = config.descriptor()
    rows = []
    for n in sizes:
        root = write_synthetic_cloud_set(data_dir / f"synthetic-{n}", n)
        dataset = load_dataset(root)
        paths = [r.path for r in dataset.records]
        row = {"views": len(paths), "load_average_start": os.getloadavg()[0]}
        with Meter() as m:
            plain_loop(paths, descriptor)
        row["plain_loop"] = {"seconds": m.seconds, "cpu_seconds": m.cpu_seconds,
                             "views_per_s": len(paths) / m.seconds}
        with Meter() as m:
            plain_loop(paths, descriptor, threads=1)
        row["plain_loop_one_thread"] = {"seconds": m.seconds, "cpu_seconds": m.cpu_seconds,
                                        "views_per_s": len(paths) / m.seconds}
        for jobs in ((1, 2) if n in serial_sizes else (2,)):
            cache = Path(tempfile.mkdtemp(prefix="graspling-bench-cache-", dir=data_dir))
            try:
                report = ExtractionReport()
                with Meter() as m:
                    extract_spin_images(dataset.records, config, cache, jobs=jobs, report=report)
            finally:
                shutil.rmtree(cache, ignore_errors=True)
            row[f"jobs_{jobs}"] = {"seconds": m.seconds, "cpu_seconds": m.cpu_seconds,
                                   "views_per_s": len(paths) / m.seconds,
                                   "main_peak_rss_mb": m.peak_rss / 2**20,
                                   "ratio_to_plain_loop": row["plain_loop"]["seconds"] / m.seconds,
                                   "ratio_to_one_thread_loop":
                                       row["plain_loop_one_thread"]["seconds"] / m.seconds,
                                   "skipped": len(report.skipped)}
        if "jobs_1" in row:
            row["jobs_2_over_jobs_1"] = row["jobs_1"]["seconds"] / row["jobs_2"]["seconds"]
        row["load_average_end"] = os.getloadavg()[0]
        rows.append(row)
        parts = [f"{n} views: plain loop {row['plain_loop']['views_per_s']:.1f} views/s "
                 f"({row['plain_loop']['cpu_seconds']:.0f} CPU s), on one thread "
                 f"{row['plain_loop_one_thread']['views_per_s']:.1f} views/s"]
        for jobs in (1, 2):
            if f"jobs_{jobs}" in row:
                r = row[f"jobs_{jobs}"]
                parts.append(f"jobs={jobs} {r['views_per_s']:.1f} views/s ({r['cpu_seconds']:.0f} "
                             f"CPU s, x{r['ratio_to_plain_loop']:.2f} the loop, "
                             f"x{r['ratio_to_one_thread_loop']:.2f} on one thread, main "
                             f"{r['main_peak_rss_mb']:.0f} MB)")
        print("; ".join(parts) + f"  [load {row['load_average_start']:.1f}-{row['load_average_end']:.1f}]")
    return {"sets": "synthetic clouds (benchmarks/teacher.py write_synthetic_cloud_set)",
            "rows": rows}


def bookkeeping_memory(n_views: int, n_words: int = 90) -> dict:
    """Resident memory of what the main process keeps per view during ``teach``, built for
    ``n_views`` views without files: the dataset's records, the views' cache identities,
    the chunked cache's index and the histograms (float64). The spin images themselves
    stay in the chunk files; one batch at a time passes through the main process."""
    import json

    import psutil
    from graspling.evaluation.datasets import ViewDataset, ViewRecord
    from graspling.evaluation.features import SpinImageCache

    me = psutil.Process()
    before = me.memory_info().rss
    root = Path("/data/washington")
    records = tuple(ViewRecord(root / f"cat{i % 51:02d}" / f"cat{i % 51:02d}_{i % 300}" /
                               f"cat{i % 51:02d}_{i % 300}_1_{i}_crop.pcd", f"cat{i % 51:02d}",
                               f"cat{i % 51:02d}_{i % 300}", f"1_{i}") for i in range(n_views))
    dataset = ViewDataset(root, "washington", records)
    identities = [json.dumps([str(r.path), 123456, 1700000000000000000 + i])
                  for i, r in enumerate(dataset.records)]
    cache = SpinImageCache(None)
    for start in range(0, n_views, 64):  # the index of one chunk per 64 views (no images)
        chunk = f"{start:016x}"
        for j, identity in enumerate(identities[start:start + 64]):
            cache._index[identity] = (chunk, 150 * j, 150 * (j + 1))
    histograms = np.zeros((n_views, n_words))
    histograms += 1.0  # touch the pages
    after = me.memory_info().rss
    del dataset, identities, cache, histograms
    return {"views": n_views, "bookkeeping_mb": (after - before) / 2**20,
            "process_rss_before_mb": before / 2**20, "process_rss_mb": after / 2**20}


def plot_extraction(result: dict, path: Path) -> None:
    from graspling.evaluation.reporting import pyplot

    plt = pyplot()
    rows = result["rows"]
    fig, axes = plt.subplots(1, 3, figsize=(14, 3.8), dpi=110)
    series = [("plain_loop", "plain loop", "tab:blue"),
              ("plain_loop_one_thread", "plain loop, one thread", "tab:purple"),
              ("jobs_1", "graspling jobs=1", "tab:orange"),
              ("jobs_2", "graspling jobs=2", "tab:green")]
    for key, label, colour in series:
        pts = [(r["views"], r[key]) for r in rows if key in r]
        n = [p[0] for p in pts]
        axes[0].plot(n, [p[1]["views_per_s"] for p in pts], "o-", color=colour, label=label)
        axes[2].plot(n, [1e3 * p[1]["cpu_seconds"] / p[0] for p in pts], "o-", color=colour,
                     label=label)
        if key.startswith("jobs"):
            axes[1].plot(n, [p[1]["ratio_to_plain_loop"] for p in pts], "s-", color=colour,
                         label=f"{label} / plain loop")
            axes[1].plot(n, [p[1]["ratio_to_one_thread_loop"] for p in pts], "^--",
                         color=colour, label=f"{label} / loop on one thread")
    axes[0].set_ylabel("views per second (wall)")
    axes[1].set_ylabel("wall speed / plain loop")
    axes[1].axhline(1.0, color="0.6", lw=0.8)
    axes[2].set_ylabel("CPU ms per view (process + workers)")
    for ax in axes:
        ax.set_xscale("log")
        ax.set_xlabel("views in the set")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        ax.set_ylim(bottom=0)
    loads = ", ".join(f"{r['views']}: {r['load_average_start']:.0f}-{r['load_average_end']:.0f}"
                      for r in rows)
    fig.suptitle(f"Spin-image extraction, synthetic cloud sets, one run (load average {loads} "
                 "on 2 cores)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--features", type=Path, default=None)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--extraction-views", default="",
                        help="comma-separated sizes of synthetic cloud sets to time extraction on")
    parser.add_argument("--extraction-serial", default="1000,20000",
                        help="sizes that also time the in-process jobs=1 extraction")
    parser.add_argument("--data-dir", type=Path, default=None,
                        help="where the synthetic cloud sets are written (default OUT/extraction-sets)")
    parser.add_argument("--memory-views", type=int, default=0,
                        help="report the main process's per-view bookkeeping for this many views")
    parser.add_argument("--out", type=Path, default=Path("out/bench"))
    args = parser.parse_args(argv)

    if args.memory_views:
        import graspling.evaluation.features  # noqa: F401 - the imports a teach run holds

        result = bookkeeping_memory(args.memory_views)
        print(f"{result['views']} views: bookkeeping {result['bookkeeping_mb']:.0f} MB; main "
              f"process {result['process_rss_before_mb']:.0f} -> {result['process_rss_mb']:.0f} MB")
        record = run_record("benchmarks/teacher.py memory", {"views": args.memory_views})
        record.update(result)
        write_json(args.out / "teacher_memory.json", record)
        return 0

    if args.extraction_views:
        sizes = [int(v) for v in args.extraction_views.split(",") if v]
        serial = {int(v) for v in args.extraction_serial.split(",") if v}
        data_dir = args.data_dir or args.out / "extraction-sets"
        data_dir.mkdir(parents=True, exist_ok=True)
        result = extraction_benchmark(sizes, serial, data_dir)
        record = run_record("benchmarks/teacher.py extraction", {"sizes": sizes,
                                                                  "serial_sizes": sorted(serial)})
        record.update(result)
        path = write_json(args.out / "teacher_extraction.json", record)
        plot_extraction(result, args.out / "teacher_extraction.png")
        print(f"wrote {path} and {args.out / 'teacher_extraction.png'}")
        return 0

    from sklearn.naive_bayes import MultinomialNB

    if args.features:
        views, source = ViewFeatures.load(args.features), str(args.features)
    else:
        views, source = synthetic_views(n_categories=37, seed=0), "synthetic (37 categories)"
    teacher = SimulatedTeacher(views)
    results: dict[str, object] = {"features": source, "n_views": len(views),
                                  "n_categories": len(views.category_counts()),
                                  "n_words": views.n_words}
    for name, learner in (("nb", IncrementalNaiveBayes()), ("knn", InstanceBasedLearner())):
        seeds = iter(range(1000))
        seconds, run = median_time(lambda: teacher.run(learner, seed=next(seeds)), args.repeats)
        asks = run.metrics["QCI"]
        results[f"teacher_run_{name}"] = {
            "seconds_median": seconds, "asks_last_run": asks,
            "ms_per_ask": 1e3 * seconds / max(asks, 1), "TLC": run.metrics["TLC"],
            "stop_reason": run.stop_reason}
        print(f"teacher run ({name}): {seconds:.3f} s median of {args.repeats}, "
              f"{asks} asks -> {1e3 * seconds / max(asks, 1):.3f} ms/ask, "
              f"TLC {run.metrics['TLC']}, {run.stop_reason}")

    # the protocol learning through the Perceptual Memory (teach --memory): every
    # taught view, the learner's state and the trace in one synced batch per step
    from graspling.memory import MemoryStore

    with tempfile.TemporaryDirectory() as tmp:
        seeds, stores = iter(range(1000)), iter(range(1000))

        def remembered():
            with MemoryStore(Path(tmp) / f"run-{next(stores)}") as store:
                return teacher.run(IncrementalNaiveBayes(), seed=next(seeds),
                                   memory=store.perceptual)

        seconds, run = median_time(remembered, args.repeats)
    in_memory = results["teacher_run_nb"]["seconds_median"]
    results["teacher_run_nb_memory"] = {
        "seconds_median": seconds, "asks_last_run": run.metrics["QCI"],
        "ratio_over_in_memory": seconds / in_memory}
    print(f"teacher run (nb) through the Perceptual Memory: {seconds:.3f} s median of "
          f"{args.repeats} = {seconds / in_memory:.2f} x the in-memory run")

    rng = np.random.default_rng(0)
    order = rng.permutation(len(views))[:2000]
    X, y = views.histograms[order], views.categories[order]
    classes = np.unique(views.categories)
    ours = statistics.median(per_view_loop(IncrementalNaiveBayes, X, y) for _ in range(args.repeats))
    theirs = statistics.median(per_view_loop(lambda: MultinomialNB(alpha=1.0), X, y, classes)
                               for _ in range(args.repeats))
    results["per_view_predict_partial_fit"] = {
        "views": len(y), "ours_us": 1e6 * ours, "sklearn_multinomialnb_us": 1e6 * theirs,
        "ratio_ours_over_sklearn": ours / theirs}
    print(f"predict + partial_fit per view: ours {1e6 * ours:.1f} us, sklearn MultinomialNB "
          f"{1e6 * theirs:.1f} us, ratio {ours / theirs:.2f}")
    record = run_record("benchmarks/teacher.py", {"repeats": args.repeats, "features": source})
    record.update(results)
    path = write_json(args.out / "teacher.json", record)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
