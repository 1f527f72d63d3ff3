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

Metrics (:func:`graspling.evaluation.metrics.protocol_metrics`): QCI, TLC, AIC, GCA, ACA,
the stop reason and the Unknown rate (the share of asks the learner answered
``Unknown``: Naive Bayes below its ``unknown_threshold``); the trace keeps every ask
with an ``unknown`` column.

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
import json
import logging
from pathlib import Path
from typing import Any

import numpy as np
from graspling.config import StageConfig, require_probability
from graspling.errors import InvalidConfig
from sklearn.base import clone

from .metrics import protocol_metrics
from .parallel import child_seeds, run_jobs
from .results import AskTrace, ExperimentResult
from .view_features import ViewFeatures, validate_for_protocol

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

    def run(self, learner, seed: int, memory=None, name: str | None = None) -> ExperimentResult:
        """One experiment with a fresh clone of ``learner`` and the category order of ``seed``.

        ``memory`` (a :class:`graspling.memory.PerceptualMemory`) makes the run
        resumable: after every teach and every ask, the learner's state and the
        protocol's (views used, the trace, counters) go into the memory in one synced
        batch under ``name`` (default ``teacher-run-<seed>``). A run started again
        with the same memory, views and seed continues where the last one stopped
        (nothing is learned twice) and ends with the result of an uninterrupted run.
        """
        cfg = self.config
        X, labels, keys = self.views.histograms, self.views.categories, self.views.keys
        rng = np.random.default_rng(seed)
        categories = np.unique(labels)
        order = list(categories[rng.permutation(len(categories))])
        # step 1: each category's views in a seeded order; a pointer walks each list once
        pools = {c: np.flatnonzero(labels == c)[rng.permutation(int((labels == c).sum()))]
                 for c in categories}
        name = name or f"teacher-run-{int(seed)}"
        learner = clone(learner)
        st = _RunState(used=[0] * len(categories))
        if memory is not None and name in memory.list_models():
            saved = memory.load_model(name)
            st = _RunState.from_json(str(saved["protocol"]))
            if saved.get("learner") is not None:
                learner = type(learner).from_state(saved["learner"])
            log.info("resuming run seed=%s after %d asks", seed, len(st.trace))
        slot = {c: i for i, c in enumerate(categories)}
        trace = st.trace
        unknown_label = getattr(learner, "unknown_label", None)  # None: a closed-set learner

        def checkpoint() -> None:
            if memory is not None:
                fitted = len(st.introductions) > 0
                memory.save_model(name, {"protocol": st.to_json(),
                                         "learner": learner.get_state() if fitted else None})

        def unseen(category, count):
            start = st.used[slot[category]]
            if start + count > len(pools[category]):
                return None
            st.used[slot[category]] = start + count
            return pools[category][start:start + count]

        def introduce(category) -> None:
            index = unseen(category, cfg.teach_views)  # never None: validate_for_protocol
            learner.partial_fit(X[index], np.repeat(labels[index[:1]], len(index)))
            st.stored += len(index)
            st.introductions.append({"iteration": len(trace), "category": _plain(category),
                                     "n_known": len(st.introductions) + 1, "stored": st.stored,
                                     "views": [str(keys[i]) for i in index]})

        while st.stop_reason is None:
            if not st.in_phase:
                if st.position >= len(order):
                    st.stop_reason = "all_learned"
                    break
                introduce(order[st.position])
                if st.position == 0:  # the first category is only taught
                    st.position = 1
                else:
                    st.in_phase, st.k, st.recent = True, 0, []
                checkpoint()
                continue
            known = order[:st.position + 1]
            n = len(known)
            window = cfg.window_factor * n
            category = known[st.k % n]
            index = unseen(category, 1)
            if index is None:
                st.stop_reason = "lack_of_data"
                break
            row = X[index]
            predicted = learner.predict(row)[0]
            correct = bool(predicted == category)  # "Unknown" is never a category
            unknown = bool(unknown_label is not None and predicted == unknown_label)
            st.unknown_total += unknown
            if not correct:  # correction: the view is taught to its true category
                learner.partial_fit(row, labels[index])
                st.stored += 1
            st.k += 1
            st.recent = (st.recent + [correct])[-window:]
            st.correct_total += correct
            # success over the last 3n asks (all since the introduction while k < 3n)
            success = sum(st.recent) / len(st.recent)
            trace.iteration.append(len(trace) + 1)
            trace.k.append(st.k)
            trace.true.append(_plain(category))
            trace.predicted.append(_plain(predicted))
            trace.correct.append(correct)
            trace.n_known.append(n)
            trace.success.append(success)
            trace.view.append(str(keys[index[0]]))
            trace.unknown.append(unknown)
            if success > cfg.threshold and st.k >= n:
                st.crossings.append({"iteration": len(trace), "n_known": n, "success": success})
                st.aca_values.append(success)
                st.in_phase = False
                st.position += 1
            elif st.k >= window + cfg.breakpoint:
                st.stop_reason = "breakpoint"
                st.aca_values.append(success)
            checkpoint()
        checkpoint()

        metrics = protocol_metrics(n_asks=len(trace), n_correct=st.correct_total,
                                   n_taught=len(st.introductions), stored_views=st.stored,
                                   aca_values=st.aca_values, n_learned=len(st.crossings) + 1,
                                   n_unknown=st.unknown_total)
        log.info("run seed=%s: %s after %d asks, %d categories", seed, st.stop_reason,
                 len(trace), len(st.introductions))
        return ExperimentResult(seed=int(seed), stop_reason=st.stop_reason, metrics=metrics,
                                category_order=[_plain(c) for c in order],
                                introductions=st.introductions, crossings=st.crossings,
                                trace=trace)


def _plain(value):
    """A label as a plain Python str or int (JSON-able, equal to the numpy one)."""
    return value.item() if isinstance(value, np.generic) else value


@dataclasses.dataclass
class _RunState:
    """Where a run of the protocol is: what a resumed run needs besides the learner."""

    used: list[int]
    trace: AskTrace = dataclasses.field(default_factory=AskTrace)
    introductions: list[dict[str, Any]] = dataclasses.field(default_factory=list)
    crossings: list[dict[str, Any]] = dataclasses.field(default_factory=list)
    aca_values: list[float] = dataclasses.field(default_factory=list)
    stored: int = 0
    correct_total: int = 0
    unknown_total: int = 0
    position: int = 0          # index in the category order of the next/current category
    in_phase: bool = False     # asking (True) or about to introduce order[position]
    k: int = 0
    recent: list[bool] = dataclasses.field(default_factory=list)
    stop_reason: str | None = None

    def to_json(self) -> str:
        data = dataclasses.asdict(self)
        return json.dumps(data)

    @classmethod
    def from_json(cls, text: str) -> "_RunState":
        data = json.loads(text)
        data["trace"] = AskTrace(**data["trace"])
        return cls(**data)


def run_teacher(views: ViewFeatures, learner, seed: int,
                config: TeacherConfig | None = None) -> ExperimentResult:
    """Shorthand for ``SimulatedTeacher(views, config).run(learner, seed)``."""
    return SimulatedTeacher(views, config).run(learner, seed)


# -- many runs, in parallel -------------------------------------------------
def run_seeds(seed: int, runs: int) -> list[int]:
    """Independent per-run seeds derived from one seed (``SeedSequence.spawn``)."""
    return child_seeds(seed, runs)


def _one_run(views: ViewFeatures, learner, seed: int, config: TeacherConfig,
             memory_dir: str | None = None) -> ExperimentResult:
    if memory_dir is None:
        return SimulatedTeacher(views, config).run(learner, seed)
    from graspling.memory import MemoryStore

    # one store per run: parallel runs never contend for one database's lock
    Path(memory_dir).parent.mkdir(parents=True, exist_ok=True)
    with MemoryStore(memory_dir) as store:
        return SimulatedTeacher(views, config).run(learner, seed, memory=store.perceptual)


def run_experiments(views: ViewFeatures, learner, runs: int = 10, seed: int = 0, jobs: int = 1,
                    config: TeacherConfig | None = None, scheduler: str | None = None,
                    progress: bool = False, scheduler_timeout: float = 30.0,
                    memory: str | None = None) -> list[ExperimentResult]:
    """``runs`` independent experiments (different category orders) through joblib.

    ``scheduler`` is the address of a Dask distributed scheduler: the same joblib
    calls then run on its workers through joblib's ``dask`` backend (needs the
    optional ``dask[distributed]``; install ``graspling[dask]``). Results come back
    in run order whatever finishes first. joblib sizes its batches by the cluster's
    worker threads; a cluster of one thread makes it run the batch in the caller.

    ``memory`` is a folder: run ``i`` learns through the Perceptual Memory in
    ``memory/run-<i>`` (LevelDB) and, started again after a kill, resumes where it
    stopped (see :meth:`SimulatedTeacher.run`).

    Raises
    ------
    DatasetError
        Before any run, when the views cannot serve the protocol.
    """
    config = config or TeacherConfig()
    if isinstance(runs, bool) or not isinstance(runs, (int, np.integer)) or runs < 1:
        raise InvalidConfig(f"runs must be a positive integer, got {runs!r}")
    validate_for_protocol(views, config.teach_views)  # fail before the first run starts
    seeds = run_seeds(seed, runs)
    stores = ([str(Path(memory) / f"run-{i:02d}") for i in range(1, runs + 1)] if memory
              else [None] * runs)
    return run_jobs(_one_run, [(views, learner, s, config, m) for s, m in zip(seeds, stores)],
                    jobs=jobs, scheduler=scheduler, progress=progress, desc="teacher runs",
                    unit="run", scheduler_timeout=scheduler_timeout)
