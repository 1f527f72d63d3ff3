"""The simulated teacher: the open-ended evaluation protocol of Sect. 8.2.

It follows, step by step, the protocol written down in ``ARCHITECTURE.md`` (from
the reference implementation, so that the figures compare):

1. The run's seed shuffles the category order and each category's views.
2. Category 1 is taught with three unseen views.
3. Each further category is taught with three unseen views; with ``n`` categories
   known and ``k = 0``, question/correction iterations follow: the next unseen view
   of category ``c`` is asked, cycling ``c`` over the known categories; a wrong
   answer (``Unknown`` included) is corrected by teaching that view to its true
   category; the protocol success ``s`` is the accuracy over the last ``3n``
   iterations (all of them since the introduction while ``k < 3n``); when
   ``s > 0.67`` and ``k >= n`` the next category is introduced; when 100
   iterations pass after the first ``3n`` without that, the run stops
   (*breakpoint*).
4. A run also stops when the category to ask has no unseen view left (*lack of
   data*) or when the last category crossed the threshold (*all learned*).

Metrics (:func:`graspling.evaluation.metrics.protocol_metrics`): QCI, TLC, AIC, GCA, ACA and
the stop reason; the trace keeps every ask.

Where Graspling pins down what the protocol leaves open
--------------------------------------------------------
- *Round robin.* "Cycling c = 1..n" is read as ``c = k mod n`` in introduction
  order: every new category's phase starts again at category 1.
- *One view per iteration.* Each iteration asks exactly one view; views are drawn
  from a category's shuffled list front to back, so no view is used twice.
- *Teaching three views* is one ``partial_fit`` call with three rows, which for both
  learners equals three single-view calls.
- *TLC* counts the categories taught, including one still below the threshold when
  the run stops (ARCHITECTURE.md's definition); the categories that crossed it are
  reported as ``learned`` beside it.
- *GCA* is the share of correct answers over all asks (ARCHITECTURE.md), not the
  F-measure the paper names in Sect. 8.2.
- *ACA* averages the success at every crossing and at a breakpoint; a run stopped by
  lack of data before its first crossing has no ACA (NaN, ``null`` in JSON).
"""

from __future__ import annotations

import dataclasses
import logging
from collections import deque
from typing import Any

import numpy as np
from graspling.config import StageConfig, require_probability
from graspling.errors import InvalidConfig
from sklearn.base import clone

from .features import ViewFeatures, validate_for_protocol
from .parallel import child_seeds, run_jobs

log = logging.getLogger(__name__)

__all__ = ["TeacherConfig", "AskTrace", "ExperimentResult", "SimulatedTeacher", "run_teacher",
           "run_experiments", "run_seeds",
           "STOP_REASONS"]

STOP_REASONS = ("all_learned", "breakpoint", "lack_of_data")


@dataclasses.dataclass(frozen=True)
class TeacherConfig(StageConfig):
    """Parameters of the protocol (ARCHITECTURE.md defaults)."""

    threshold: float = 0.67     # CT of Sect. 8.2: success needed to introduce a category
    breakpoint: int = 100       # iterations past the first window without crossing
    teach_views: int = 3        # unseen views per taught category
    window_factor: int = 3      # the success window is window_factor * n iterations

    def validate(self) -> None:
        require_probability("TeacherConfig", threshold=self.threshold)
        for name in ("breakpoint", "teach_views", "window_factor"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise InvalidConfig(f"TeacherConfig.{name} must be a positive integer, got {value!r}")


@dataclasses.dataclass
class AskTrace:
    """Every ask of a run, column by column (``iteration`` counts from 1)."""

    iteration: list[int] = dataclasses.field(default_factory=list)
    k: list[int] = dataclasses.field(default_factory=list)
    true: list[Any] = dataclasses.field(default_factory=list)
    predicted: list[Any] = dataclasses.field(default_factory=list)
    correct: list[bool] = dataclasses.field(default_factory=list)
    n_known: list[int] = dataclasses.field(default_factory=list)
    success: list[float] = dataclasses.field(default_factory=list)
    view: list[str] = dataclasses.field(default_factory=list)

    def rows(self) -> list[dict[str, Any]]:
        names = [f.name for f in dataclasses.fields(self)]
        return [dict(zip(names, values)) for values in zip(*(getattr(self, n) for n in names))]

    def __len__(self) -> int:
        return len(self.iteration)


@dataclasses.dataclass
class ExperimentResult:
    """One run of the protocol: metrics, stop reason, introductions and the trace."""

    seed: int
    stop_reason: str
    metrics: dict[str, float]
    category_order: list[Any]
    introductions: list[dict[str, Any]]   # iteration (asks so far), category, n_known,
                                          # views stored so far, the taught views' keys
    crossings: list[dict[str, Any]]       # iteration, n_known, success
    trace: AskTrace

    def summary(self) -> dict[str, Any]:
        return {"seed": int(self.seed), **self.metrics, "stop_reason": self.stop_reason}


class SimulatedTeacher:
    """Runs the protocol against one learner on one set of labelled view histograms.

    Parameters
    ----------
    views : ViewFeatures
        Checked once here (:func:`~graspling.evaluation.features.validate_for_protocol`), so
        that a bad dataset fails before the run starts.
    config : TeacherConfig, optional

    Examples
    --------
    >>> from graspling.concepts import IncrementalNaiveBayes
    >>> from graspling.evaluation.datasets import synthetic_views
    >>> views = synthetic_views(n_categories=4, views_per_instance=10, seed=0)
    >>> result = SimulatedTeacher(views).run(IncrementalNaiveBayes(), seed=1)
    >>> result.stop_reason, result.metrics["TLC"]
    ('all_learned', 4)
    """

    def __init__(self, views: ViewFeatures, config: TeacherConfig | None = None):
        self.config = config or TeacherConfig()
        validate_for_protocol(views, self.config.teach_views)
        self.views = views

    def run(self, learner, seed: int) -> ExperimentResult:
        """One experiment with a fresh clone of ``learner`` and the category order of ``seed``."""
        cfg = self.config
        learner = clone(learner)
        X, labels, keys = self.views.histograms, self.views.categories, self.views.keys
        rng = np.random.default_rng(seed)
        categories = np.unique(labels)
        order = list(categories[rng.permutation(len(categories))])
        # step 1: each category's views in a seeded order; a pointer walks each list once
        pools = {c: np.flatnonzero(labels == c)[rng.permutation(int((labels == c).sum()))]
                 for c in categories}
        used = {c: 0 for c in categories}

        def unseen(category, count):
            start = used[category]
            if start + count > len(pools[category]):
                return None
            used[category] = start + count
            return pools[category][start:start + count]

        trace = AskTrace()
        introductions: list[dict[str, Any]] = []
        crossings: list[dict[str, Any]] = []
        stored = 0
        correct_total = 0

        def introduce(category) -> None:
            nonlocal stored
            index = unseen(category, cfg.teach_views)  # never None: validate_for_protocol
            learner.partial_fit(X[index], np.repeat(labels[index[:1]], len(index)))
            stored += len(index)
            introductions.append({"iteration": len(trace), "category": category,
                                  "n_known": len(introductions) + 1, "stored": stored,
                                  "views": [str(keys[i]) for i in index]})

        introduce(order[0])
        stop_reason = "all_learned"
        aca_values: list[float] = []
        for position in range(1, len(order)):
            introduce(order[position])
            known = order[:position + 1]
            n = len(known)
            window = cfg.window_factor * n
            recent: deque[bool] = deque(maxlen=window)
            k = 0
            crossed = False
            while True:
                category = known[k % n]
                index = unseen(category, 1)
                if index is None:
                    stop_reason = "lack_of_data"
                    break
                row = X[index]
                predicted = learner.predict(row)[0]
                correct = bool(predicted == category)  # "Unknown" is never a category
                if not correct:  # correction: the view is taught to its true category
                    learner.partial_fit(row, labels[index])
                    stored += 1
                k += 1
                recent.append(correct)
                correct_total += correct
                # success over the last 3n asks (all since the introduction while k < 3n)
                success = sum(recent) / len(recent)
                trace.iteration.append(len(trace) + 1)
                trace.k.append(k)
                trace.true.append(category)
                trace.predicted.append(predicted)
                trace.correct.append(correct)
                trace.n_known.append(n)
                trace.success.append(success)
                trace.view.append(keys[index[0]])
                if success > cfg.threshold and k >= n:
                    crossings.append({"iteration": len(trace), "n_known": n, "success": success})
                    aca_values.append(success)
                    crossed = True
                    break
                if k >= window + cfg.breakpoint:
                    stop_reason = "breakpoint"
                    aca_values.append(success)
                    break
            if not crossed:
                break

        from .metrics import protocol_metrics

        metrics = protocol_metrics(n_asks=len(trace), n_correct=correct_total,
                                   n_taught=len(introductions), stored_views=stored,
                                   aca_values=aca_values, n_learned=len(crossings) + 1)
        log.info("run seed=%s: %s after %d asks, %d categories", seed, stop_reason,
                 len(trace), len(introductions))
        return ExperimentResult(seed=int(seed), stop_reason=stop_reason, metrics=metrics,
                                category_order=order, introductions=introductions,
                                crossings=crossings, trace=trace)


def run_teacher(views: ViewFeatures, learner, seed: int,
                config: TeacherConfig | None = None) -> ExperimentResult:
    """Shorthand for ``SimulatedTeacher(views, config).run(learner, seed)``."""
    return SimulatedTeacher(views, config).run(learner, seed)


# -- many runs, in parallel -------------------------------------------------
def run_seeds(seed: int, runs: int) -> list[int]:
    """Independent per-run seeds derived from one seed (``SeedSequence.spawn``)."""
    return child_seeds(seed, runs)


def _one_run(views: ViewFeatures, learner, seed: int, config: TeacherConfig) -> ExperimentResult:
    return SimulatedTeacher(views, config).run(learner, seed)


def run_experiments(views: ViewFeatures, learner, runs: int = 10, seed: int = 0, jobs: int = 1,
                    config: TeacherConfig | None = None, scheduler: str | None = None,
                    progress: bool = False, scheduler_timeout: float = 30.0
                    ) -> list[ExperimentResult]:
    """``runs`` independent experiments (different category orders) through joblib.

    ``scheduler`` is the address of a Dask distributed scheduler: the same joblib
    calls then run on its workers through joblib's ``dask`` backend (needs the
    optional ``dask[distributed]``; install ``graspling[dask]``). Results come back
    in run order whatever finishes first. joblib sizes its batches by the cluster's
    worker threads; a cluster of one thread makes it run the batch in the caller.

    Raises
    ------
    DatasetError
        Before any run, when the views cannot serve the protocol.
    """
    config = config or TeacherConfig()
    if isinstance(runs, bool) or not isinstance(runs, (int, np.integer)) or runs < 1:
        raise InvalidConfig(f"runs must be a positive integer, got {runs!r}")
    validate_for_protocol(views, config.teach_views)  # fail before the first run starts
    return run_jobs(_one_run, [(views, learner, s, config) for s in run_seeds(seed, runs)],
                    jobs=jobs, scheduler=scheduler, progress=progress, desc="teacher runs",
                    unit="run", scheduler_timeout=scheduler_timeout)
