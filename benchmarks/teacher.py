"""Speed of the simulated teacher and of the Naive Bayes learner's per-view work.

Figures (median of repeats, in one process):

- one simulated-teacher run over 37 categories on cached features (the view
  histograms are in memory, as after the first run over a dataset): seconds per
  run and per ask, for the Naive Bayes and the instance-based learner;
- the Naive Bayes learner's ``predict`` + ``partial_fit`` of one view at a time
  (what the teacher does on every ask and correction) against scikit-learn's
  ``MultinomialNB`` doing the same work (told every category up front, as it must
  be), as a ratio.

Features: ``--features FILE.npz`` (written by ``graspling teach`` users with
``ViewFeatures.save``, e.g. rendered real meshes); otherwise seeded synthetic
histograms with 37 categories, 3 instances each, 30 views per instance, 90 words.

    .venv/bin/python benchmarks/teacher.py --out out/bench
"""

from __future__ import annotations

import argparse
import statistics
import sys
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


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--features", type=Path, default=None)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--out", type=Path, default=Path("out/bench"))
    args = parser.parse_args(argv)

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
