"""LM-LDA from the robot's own grasp trials: grasps inferred from appearance.

The experiment of the contextual-modelling paper (Sect. IV-B, V-B) done where the
paper only proposed it. Two phases:

1. **Experience** (:func:`collect_experience`, simulation): every object of a
   library is put on the table in several orientations; the robot looks (one
   RGB-D frame, the detection chain), keeps the view's spin images, plans with
   the bounding-box heuristic (with its hand and reach checks) and executes the
   first ``grasps_per_view`` reachable candidates, each from the same resting
   pose (the world is reset and the object put down again with the same seed).
   Every execution is a grasp trial written to the Working Memory with its grasp
   term (:class:`graspling.grasping.terms.GraspTerms`) and outcome.
2. **Learning and use** (:func:`evaluate`, no simulation). A document is one
   view: its visual words (a dictionary fitted on the training views only) and,
   for training, its bag of grasp terms: the terms of the grasps that held on it
   and, with ``failure_weight`` > 0, those that failed as terms of their own (a
   second block of the vocabulary; the paper's terms are the possible grasps only,
   Graspling adds the impossible ones so that the chooser can tell a grasp often
   tried and dropped from one that holds). Reported:

   * instance held out (fold f keeps the f-th instance of every category for
     testing, the paper's Sect. V-B): classification in the paper's Table II
     settings (train both / test both, train both / test appearance, train
     appearance / test appearance, train both / test terms), and grasp choice on
     the held-out objects, whose categories the model has learned;
   * category held out (every category in turn): grasp choice on objects of a
     category none of whose grasps the model saw;
   * grasp choice: the heuristic's first reachable grasp against LM-LDA's pick
     among the same view's executed candidates (the planner's candidates that
     passed its width and limit rules and the arm's reach, in its order): the
     term most likely to hold given the view's appearance alone (P(term held) /
     P(term tried) from the generated term cue, :func:`success_scores`), ties to
     the planner's order, and taken over the planner's first only when its
     score is more than ``switch_margin`` (0.4) above the first's: the planner's
     order already holds most of what the view's appearance says. The margin was
     chosen on the development experience, the built-in objects' and the OCRTOC
     development selection's pooled (``--experience`` twice): there the best
     score alone loses 1.9 points to the planner's first on learned categories
     and 2.7 on categories held out, and the 0.4 margin gains 2.0 on both.
     Each choice's outcome is the one the simulator gave
     that very grasp; "any" is the share of views where some executed candidate
     held, the bound of any choice among them. Graspling interprets the issue's
     chooser (top terms turned back into grasps, checked, executed) this way so
     that no grasp outside the experience has to be simulated: a top term no
     checked candidate has is not proposed.

The spread is over ``runs`` seeds of the dictionary and the Gibbs sampler.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from graspling.config import StageConfig, require_non_negative, require_positive
from graspling.errors import GrasplingError, InvalidConfig, InvalidInput

from .grasp_trials import (GraspTrialsConfig, execute_first_reachable, observe_seen, plan_for,
                           set_down_miss)
from .parallel import child_seeds, run_jobs

log = logging.getLogger(__name__)

__all__ = ["GraspChooser", "LMLDAEvalConfig", "ViewExperience", "collect_experience", "evaluate",
           "plot_results", "plot_inferred_grasps", "train_chooser"]


@dataclass(frozen=True)
class LMLDAEvalConfig(StageConfig):
    """Settings of the LM-LDA experiment (the model's from the paper: K = 25,
    alpha = 0.5, pi = kappa = 0.1)."""

    orientations: int = 3
    yaw_step_deg: float = 120.0
    grasps_per_view: int = 3
    n_words: int = 40
    n_topics: int = 25
    alpha: float = 0.5
    pi: float = 0.1
    kappa: float = 0.1
    word_weight: float | None = None
    term_weight: float = 20.0
    failure_weight: float = 1.0
    #: LM-LDA's pick replaces the planner's first grasp only when its score
    #: (:func:`success_scores`) exceeds the first's by more than this (0: the best
    #: score always wins, ties to the planner's order)
    switch_margin: float = 0.4
    n_iter: int = 200
    runs: int = 5
    width_bins: int = 3
    trials: GraspTrialsConfig = field(default_factory=lambda: GraspTrialsConfig(
        planners=("heuristic",), baseline=False, max_attempts=1))

    def validate(self) -> None:
        owner = type(self).__name__
        for name in ("orientations", "grasps_per_view", "n_words", "n_topics", "n_iter", "runs",
                     "width_bins"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise InvalidConfig(f"{owner}.{name} must be a positive integer, got {value!r}")
        require_positive(owner, alpha=self.alpha, pi=self.pi, kappa=self.kappa,
                         term_weight=self.term_weight,
                         **({} if self.word_weight is None else {"word_weight": self.word_weight}))
        if not (isinstance(self.failure_weight, (int, float)) and self.failure_weight >= 0):
            raise InvalidConfig(f"{owner}.failure_weight must be >= 0, got {self.failure_weight!r}")
        require_non_negative(owner, switch_margin=self.switch_margin)
        if not isinstance(self.trials, GraspTrialsConfig):
            raise InvalidConfig(f"{owner}.trials must be a GraspTrialsConfig")


@dataclass(frozen=True, eq=False)
class ViewExperience:
    """One view of one object and the grasps executed on it.

    ``spin_images`` are the view's descriptors (camera frame); ``points`` the
    object's points in its object frame (for pictures); ``grasps`` one record per
    executed candidate in the planner's order: term, success, rank, position in
    the object frame, strategy.
    """

    object: str
    category: str
    orientation: int
    spin_images: np.ndarray
    points: np.ndarray
    grasps: tuple[dict, ...]
    candidates: int
    reason: str | None = None


def _terms(config: LMLDAEvalConfig):
    from graspling.grasping.terms import GraspTerms

    return GraspTerms(max_width=config.trials.grasp.hand.max_opening,
                      width_bins=config.width_bins)


def _place(world, robot, spec, trials: GraspTrialsConfig, yaw_deg: float, seed: int):
    world.reset()
    robot.reset(observe=False, step=False)
    return world.add_object(spec, xy=trials.object_xy, yaw=math.radians(yaw_deg), seed=seed)


def collect_object(spec, config: LMLDAEvalConfig, seed: int) -> list[ViewExperience]:
    """The experience of one object (all its orientations), in a world of its own."""
    from graspling.perception import DescriptorConfig, compute_spin_images
    from graspling.sim.robot import RobotConfig, SimulatedRobot
    from graspling.sim.world import TabletopWorld, WorldConfig

    trials, vocabulary = config.trials, _terms(config)
    out = []
    with TabletopWorld(WorldConfig(seed=seed)) as world:
        robot = SimulatedRobot(world, config=RobotConfig(return_to_park=False))
        try:
            for orientation, view_seed in enumerate(child_seeds(seed, config.orientations)):
                yaw = orientation * config.yaw_step_deg
                view_seed = view_seed % (2 ** 31)
                try:
                    placed = _place(world, robot, spec, trials, yaw, view_seed)
                except GrasplingError as exc:
                    log.info("%s #%d: %s", spec.name, orientation, exc)
                    continue
                seen, plane = observe_seen(robot.observe(), robot.body, trials.object_xy, trials)
                if seen is None:
                    log.info("%s #%d: %s", spec.name, orientation, plane)
                    continue
                spin = compute_spin_images(seen.candidate.cloud, DescriptorConfig()).spin_images
                plan, _ = plan_for("heuristic", seen.points, plane, trials, view_seed)
                frame = plan.object_frame
                local = (np.zeros((0, 3)) if frame is None
                         else (seen.points - frame.origin) @ frame.rotation)
                grasps: list[dict] = []
                for rank, grasp in enumerate(plan.grasps[:trials.max_ranked_grasps]):
                    if len(grasps) >= config.grasps_per_view:
                        break
                    if grasps:   # the same resting pose again for every executed candidate
                        placed = _place(world, robot, spec, trials, yaw, view_seed)
                    robot.go_ready()
                    centre = np.asarray(world.object_pose(placed)[:3, 3])
                    hands = [grasp, grasp.turned()] if trials.turned_hand else [grasp]
                    _, done, place, outcome = execute_first_reachable(
                        robot, hands, trials.place_xy, centre, trials.lift_height,
                        object_id=placed.body_id)
                    if outcome is None:
                        continue
                    success = bool(outcome.success) and set_down_miss(
                        world, placed, trials.place_xy, trials) is None
                    grasps.append({"term": vocabulary.encode(done, frame), "success": success,
                                   "rank": rank, "strategy": done.strategy.value,
                                   "position": ((np.asarray(done.position) - frame.origin)
                                                @ frame.rotation).tolist(),
                                   "width": float(done.width),
                                   "failure": None if outcome.failure is None
                                   else outcome.failure.value})
                out.append(ViewExperience(spec.name, spec.category, orientation, spin, local,
                                          tuple(grasps), len(plan.grasps), plan.reason))
        finally:
            robot.close()
    return out


def select_instances(library, n: int) -> list:
    """The first ``n`` objects (by name) of every category holding at least ``n``.

    Leave-one-instance-out needs several instances of every category: a category
    with one object would be tested only where it was never trained.
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < 2:
        raise InvalidConfig(f"instances per category must be an integer >= 2, got {n!r}")
    by_category: dict[str, list] = {}
    for spec in library:
        by_category.setdefault(spec.category, []).append(spec)
    chosen = [spec for specs in by_category.values() if len(specs) >= n
              for spec in sorted(specs, key=lambda s: s.name)[:n]]
    if len({s.category for s in chosen}) < 2:
        raise InvalidInput(f"the library has fewer than two categories of {n} or more objects")
    return chosen


def collect_experience(library, config: LMLDAEvalConfig | None = None, seed: int = 0,
                       jobs: int = 1, scheduler: str | None = None, memory=None,
                       progress: bool = False, categories: Sequence[str] | None = None
                       ) -> list[ViewExperience]:
    """Views and executed grasps of every object of ``library`` (one job per object).

    Every executed grasp is also recorded in ``memory`` (a
    :class:`graspling.memory.WorkingMemory`) as a grasp trial with its term.
    """
    config = config or LMLDAEvalConfig()
    specs = [s for s in library if categories is None or s.category in set(categories)]
    if not specs:
        raise InvalidInput("the library holds no objects for the LM-LDA experiment")
    seeds = child_seeds(seed, len(specs))
    per_object = run_jobs(collect_object, [(s, config, sd) for s, sd in zip(specs, seeds)],
                          jobs=jobs, scheduler=scheduler, progress=progress,
                          desc="grasp experience", unit="object")
    views = [v for chunk in per_object for v in chunk]
    if memory is not None:
        records = [(view, g) for view in views for g in view.grasps]
        for n, (view, g) in enumerate(records, start=1):
            memory.record_grasp({"object": view.object, "category": view.category,
                                 "orientation": view.orientation, "planner": "heuristic",
                                 "success": g["success"], "grasp_term": g["term"],
                                 "grasp_rank": g["rank"], "strategy": g["strategy"],
                                 "width": g["width"], "failure": g["failure"],
                                 "scenario": "lmlda-experience"}, sync=n == len(records))
    return views


# -- learning and use -------------------------------------------------------------
def instance_folds(views: Sequence[ViewExperience]) -> np.ndarray:
    """Fold of each view: the rank of its object among its category's objects."""
    by_category: dict[str, list[str]] = {}
    for v in views:
        names = by_category.setdefault(v.category, [])
        if v.object not in names:
            names.append(v.object)
    for names in by_category.values():
        names.sort()
    return np.array([by_category[v.category].index(v.object) for v in views])


def category_folds(views: Sequence[ViewExperience]) -> np.ndarray:
    """Fold of each view for the category held out: the index of its category (sorted)."""
    names = sorted({v.category for v in views})
    return np.array([names.index(v.category) for v in views])


def _documents(views, dictionary, vocabulary, failure_weight: float = 0.0
               ) -> tuple[np.ndarray, np.ndarray]:
    """Bags of visual words and of grasp terms of ``views``.

    The term bag holds the terms of the grasps that held on the view; with
    ``failure_weight`` > 0 it has a second block of the same terms for the grasps
    that failed (column ``n_terms + t``), each counted ``failure_weight`` times.
    """
    words = np.vstack([dictionary.transform(v.spin_images) for v in views])
    R = vocabulary.n_terms
    terms = np.zeros((len(views), 2 * R if failure_weight > 0 else R))
    for i, v in enumerate(views):
        for g in v.grasps:
            if g["success"]:
                terms[i, g["term"]] += 1.0
            elif failure_weight > 0:
                terms[i, R + g["term"]] += failure_weight
    return words, terms


def success_scores(term_proba: np.ndarray, n_terms: int) -> np.ndarray:
    """How likely a grasp of each term holds on a view, from its term distribution.

    With successes only (``term_proba`` of ``n_terms`` columns) the score is the
    probability of the term itself: the grasps that held on views that look alike.
    With failures as terms too (``2 * n_terms`` columns) it is the share of the
    term's mass that is a success, P(t held) / (P(t held) + P(t failed)), so that a
    grasp often tried and often dropped is not mistaken for a good one.
    """
    held = term_proba[..., :n_terms]
    if term_proba.shape[-1] == n_terms:
        return held
    tried = held + term_proba[..., n_terms:]
    return np.divide(held, tried, out=np.zeros_like(held), where=tried > 0)


def choose(executed: Sequence[dict], scores: np.ndarray, margin: float = 0.0) -> int:
    """The candidate LM-LDA picks: the planner's first unless another's term scores
    more than ``margin`` above it (:func:`graspling.grasping.terms.overrules`), then the
    best-scored one, ties to the planner's order (margin 0: the best score)."""
    from graspling.grasping.terms import overrules

    values = np.array([scores[g["term"]] for g in executed])
    return int(np.argmax(values)) if overrules(values, margin).any() else 0


@dataclass(frozen=True, eq=False)
class GraspChooser:
    """LM-LDA's grasp choice for robot code: a visual-word dictionary, an
    :class:`graspling.concepts.LMLDA` trained with both cues, and the term vocabulary.
    :meth:`rank` re-orders a plan's checked grasps by how likely each one's term
    holds on a view that looks like this one (:func:`success_scores`)."""

    dictionary: Any
    model: Any
    vocabulary: Any
    #: a grasp moves ahead of the planner's first only when its score is more than
    #: this above the first's (None: every grasp by score; ``LMLDAEvalConfig.switch_margin``)
    margin: float | None = None

    def scores(self, spin_images: np.ndarray) -> np.ndarray:
        """One score per grasp term for the view with these spin images."""
        words = self.dictionary.transform(np.asarray(spin_images, dtype=np.float64))
        proba = self.model.predict_terms(np.asarray(words, dtype=np.float64)[None])
        return success_scores(proba, self.vocabulary.n_terms)[0]

    def rank(self, plan, spin_images: np.ndarray):
        """``plan`` with its grasps in LM-LDA's order (ties: the planner's order; with a
        :attr:`margin`, only the clearly better ones ahead of the planner's first)."""
        return self.vocabulary.rank(plan, self.scores(spin_images), margin=self.margin)


def train_chooser(views: Sequence[ViewExperience], config: LMLDAEvalConfig | None = None,
                  seed: int = 0) -> GraspChooser:
    """A :class:`GraspChooser` learned from all of ``views`` (the robot's experience,
    :func:`collect_experience`), with the experiment's settings."""
    from graspling.concepts import LMLDA

    config = config or LMLDAEvalConfig()
    views = [v for v in views if len(v.spin_images)]
    if not views or not any(g["success"] for v in views for g in v.grasps):
        raise InvalidInput("the experience holds no view with a grasp that held: nothing "
                           "to learn a grasp choice from")
    vocabulary = _terms(config)
    dictionary = _dictionary(config.n_words, seed).fit(np.vstack([v.spin_images for v in views]))
    words, terms = _documents(views, dictionary, vocabulary, config.failure_weight)
    model = LMLDA(**_model_params(config, seed)).fit(words, np.array([v.category for v in views]),
                                                     terms=terms)
    return GraspChooser(dictionary, model, vocabulary, margin=config.switch_margin)


def _dictionary(n_words: int, seed: int):
    from graspling.perception import VisualWordDictionary

    return VisualWordDictionary(n_words=n_words, random_state=int(seed) % (2 ** 31))


def _model_params(config: "LMLDAEvalConfig", run_seed: int) -> dict:
    return dict(n_topics=config.n_topics, alpha=config.alpha, pi=config.pi, kappa=config.kappa,
                word_weight=config.word_weight, term_weight=config.term_weight,
                n_iter=config.n_iter, random_state=int(run_seed) % (2 ** 31))


def _grasp_choice(views, test, model, words, vocabulary, choice, examples, margin=0.0,
                  n_examples=6):
    """Add the choices of ``model`` on the ``test`` views to ``choice`` (outcomes)."""
    proba = model.predict_terms(words)
    scores = success_scores(proba, vocabulary.n_terms)
    for row, i in enumerate(test):
        executed = views[i].grasps
        if not executed:
            continue
        pick = choose(executed, scores[row], margin)
        choice["heuristic"].append(executed[0]["success"])
        choice["lmlda"].append(executed[pick]["success"])
        choice["any"].append(any(g["success"] for g in executed))
        if len(examples) < n_examples and views[i].category not in {
                views[e["view"]].category for e in examples}:
            held = proba[row, :vocabulary.n_terms]
            ranked = np.argsort(-held, kind="stable")[:5]
            examples.append({"view": int(i), "pick": pick,
                             "scores": [float(scores[row, g["term"]]) for g in executed],
                             "top_terms": [[int(t), float(held[t])] for t in ranked]})


def evaluate(views: Sequence[ViewExperience], config: LMLDAEvalConfig | None = None,
             seed: int = 0) -> dict[str, Any]:
    """Classification and grasp choice over ``config.runs`` seeds.

    Instance held out (leave-one-instance-out): classification in the four
    settings and grasp choice on objects of categories the model has learned.
    Category held out (every category in turn): grasp choice on objects of a
    category whose grasps the model never saw.
    """
    from graspling.concepts import LMLDA

    config = config or LMLDAEvalConfig()
    views = [v for v in views if len(v.spin_images)]
    if len({v.category for v in views}) < 2:
        raise InvalidInput("the LM-LDA experiment needs views of at least two categories")
    folds = instance_folds(views)
    held_category = category_folds(views)
    labels = np.array([v.category for v in views])
    vocabulary = _terms(config)
    settings = ("both/both", "both/appearance", "appearance/appearance", "both/terms")
    choosers = ("heuristic", "lmlda", "any")
    runs = []
    timing = {"fit_both_s": [], "fit_appearance_s": [], "infer_ms_per_view": []}
    for run_seed in child_seeds(seed, config.runs):
        correct = {s: [] for s in settings}
        choice = {k: [] for k in choosers}
        unseen = {k: [] for k in choosers}
        examples: list[dict] = []
        unseen_examples: list[dict] = []
        params = _model_params(config, run_seed)
        for fold in np.unique(folds):
            train = np.flatnonzero(folds != fold)
            test = np.flatnonzero(folds == fold)
            if len(np.unique(labels[train])) < 2 or not len(test):
                continue
            dictionary = _dictionary(config.n_words, run_seed).fit(
                np.vstack([views[i].spin_images for i in train]))
            W, T = _documents([views[i] for i in train], dictionary, vocabulary,
                              config.failure_weight)
            Wt, Tt = _documents([views[i] for i in test], dictionary, vocabulary,
                                config.failure_weight)
            tick = time.perf_counter()
            both = LMLDA(**params).fit(W, labels[train], terms=T if T.any() else None)
            timing["fit_both_s"].append(time.perf_counter() - tick)
            tick = time.perf_counter()
            appearance = LMLDA(**params).fit(W, labels[train])
            timing["fit_appearance_s"].append(time.perf_counter() - tick)
            truth = labels[test]
            tick = time.perf_counter()
            correct["both/appearance"] += list(both.predict(Wt) == truth)
            timing["infer_ms_per_view"].append(1e3 * (time.perf_counter() - tick) / len(test))
            correct["appearance/appearance"] += list(appearance.predict(Wt) == truth)
            with_terms = Tt.sum(axis=1) > 0
            if both.has_terms_:
                correct["both/both"] += list(both.predict(Wt, terms=Tt) == truth)
                if with_terms.any():
                    correct["both/terms"] += list(both.predict(None, terms=Tt[with_terms])
                                                  == truth[with_terms])
                _grasp_choice(views, test, both, Wt, vocabulary, choice, examples,
                              config.switch_margin)
        for category in np.unique(held_category):
            train = np.flatnonzero(held_category != category)
            test = np.flatnonzero(held_category == category)
            if not any(views[i].grasps for i in test):
                continue
            dictionary = _dictionary(config.n_words, run_seed).fit(
                np.vstack([views[i].spin_images for i in train]))
            W, T = _documents([views[i] for i in train], dictionary, vocabulary,
                              config.failure_weight)
            if not T.any():
                continue
            Wt, _ = _documents([views[i] for i in test], dictionary, vocabulary)
            model = LMLDA(**params).fit(W, labels[train], terms=T)
            _grasp_choice(views, test, model, Wt, vocabulary, unseen, unseen_examples,
                          config.switch_margin)
        runs.append({"accuracy": {s: float(np.mean(v)) if v else None
                                  for s, v in correct.items()},
                     "n_tested": {s: len(v) for s, v in correct.items()},
                     "grasp_success": {k: float(np.mean(v)) if v else None
                                       for k, v in choice.items()},
                     "grasp_success_unseen": {k: float(np.mean(v)) if v else None
                                              for k, v in unseen.items()},
                     "n_views_chosen": len(choice["lmlda"]),
                     "n_views_chosen_unseen": len(unseen["lmlda"]),
                     "examples": examples, "unseen_examples": unseen_examples})

    def spread(section: str, key: str) -> dict[str, float | None]:
        values = [r[section][key] for r in runs if r[section][key] is not None]
        return {"mean": float(np.mean(values)) if values else None,
                "std": float(np.std(values)) if values else None}

    def gain(section: str, a: str, b: str) -> dict[str, float | None]:
        values = [r[section][a] - r[section][b] for r in runs
                  if r[section][a] is not None and r[section][b] is not None]
        return {"mean": float(np.mean(values)) if values else None,
                "std": float(np.std(values)) if values else None}

    executed = [g for v in views for g in v.grasps]
    return {"runs": runs,
            "accuracy": {s: spread("accuracy", s) for s in settings},
            "gain_both_over_appearance_training": gain("accuracy", "both/appearance",
                                                       "appearance/appearance"),
            "grasp_success": {k: spread("grasp_success", k) for k in choosers},
            "grasp_success_unseen": {k: spread("grasp_success_unseen", k) for k in choosers},
            "grasp_gain": gain("grasp_success", "lmlda", "heuristic"),
            "grasp_gain_unseen": gain("grasp_success_unseen", "lmlda", "heuristic"),
            "timing": {k: float(np.median(v)) if v else None for k, v in timing.items()},
            "term_vocabulary": {"max_width": vocabulary.max_width,
                                "width_bins": vocabulary.width_bins},
            "n_views": len(views), "n_objects": len({v.object for v in views}),
            "n_categories": len(set(labels)), "n_folds": int(len(np.unique(folds))),
            "executed_grasps": len(executed),
            "successful_grasps": int(sum(g["success"] for g in executed)),
            "distinct_terms": len({g["term"] for g in executed}),
            "chance": float(max(np.mean(labels == c) for c in set(labels)))}


# -- pictures -----------------------------------------------------------------------
def plot_results(result: dict, path: str | Path) -> Path:
    """Bars: classification per setting and grasp success per chooser (mean +- std)."""
    from .reporting import pyplot

    plt = pyplot()
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4))
    names = list(result["accuracy"])
    means = [result["accuracy"][n]["mean"] or 0.0 for n in names]
    stds = [result["accuracy"][n]["std"] or 0.0 for n in names]
    a.bar(range(len(names)), means, yerr=stds, color="#4c72b0", capsize=4)
    a.axhline(result["chance"], color="grey", ls="--", lw=1, label="majority class")
    a.set_xticks(range(len(names)), [n.replace("/", "\n") for n in names])
    a.set_ylim(0, 1)
    a.set_ylabel("accuracy (instance held out)")
    a.set_title("classification: train / test cues")
    a.legend(loc="lower right")
    keys = list(result["grasp_success"])
    colours = ["#8c8c8c", "#55a868", "#dd8452"]
    for offset, (section, hatch) in enumerate((("grasp_success", None),
                                               ("grasp_success_unseen", "//"))):
        if section not in result:
            continue
        means = [result[section][k]["mean"] or 0.0 for k in keys]
        stds = [result[section][k]["std"] or 0.0 for k in keys]
        x = np.arange(len(keys)) * 2.4 + offset
        b.bar(x, means, yerr=stds, color=colours, hatch=hatch, edgecolor="white", capsize=4)
        for xi, m in zip(x, means):
            b.text(xi, m + 0.02, f"{100 * m:.0f}", ha="center", fontsize=7)
    ticks = np.arange(len(keys)) * 2.4 + 0.5
    b.set_xticks(ticks, ["heuristic\nfirst reachable", "LM-LDA\nfrom appearance",
                         "any executed\n(bound)"])
    from matplotlib.patches import Patch

    b.legend(handles=[Patch(facecolor="#bbbbbb", label="instance held out (category learned)"),
                      Patch(facecolor="#bbbbbb", hatch="//", edgecolor="white",
                            label="category held out (grasps never learned)")],
             loc="lower right", fontsize=7)
    b.set_ylim(0, 1)
    b.set_ylabel("first-attempt grasp success")
    b.set_title("grasp choice on held-out objects, same views")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def _term_glyph(ax, meaning: dict, lo: np.ndarray, hi: np.ndarray, max_width: float,
                width_bins: int, plane: str, colour, shift: float = 0.0) -> None:
    """One grasp term drawn as a two-finger gripper on a projection of the object box.

    The term says where the hand holds (thirds along x and in height), where it comes
    from (an axis of the object frame) and how wide it is (a bin): the gripper sits
    at the centre of that cell, its fingers the bin's middle width apart, its wrist
    set back along the approach; an approach across the drawing plane is a ring.
    """
    thirds = ("low", "middle", "high")
    centre = lo + (hi - lo) * np.array([(thirds.index(meaning["along_x"]) + 0.5) / 3, 0.5,
                                        (thirds.index(meaning["height"]) + 0.5) / 3])
    axes = {"-z": np.array([0, 0, -1.0]), "+x": np.array([1.0, 0, 0]),
            "-x": np.array([-1.0, 0, 0]), "+y": np.array([0, 1.0, 0]),
            "-y": np.array([0, -1.0, 0])}
    approach = axes[meaning["approach"]]
    u, v = (0, 2) if plane == "xz" else (0, 1)
    width = max_width * (meaning["width_bin"] + 0.5) / width_bins
    a = np.array([approach[u], approach[v]])
    # grippers of the same cell drawn a little apart, across their approach
    c = np.array([centre[u], centre[v]]) + shift * (np.array([-a[1], a[0]]) if a.any()
                                                    else np.array([1.0, 0.0]))
    if np.linalg.norm(a) < 0.5:      # comes along the axis the drawing looks along
        ax.scatter([c[0]], [c[1]], s=160, facecolors="none", edgecolors=[colour], lw=2, zorder=5)
        ax.scatter([c[0]], [c[1]], s=12, color=[colour], zorder=5)
    else:
        side = np.array([-a[1], a[0]])
        finger = 0.35 * width
        for sign in (-1, 1):
            base = c + sign * side * width / 2
            ax.plot(*np.c_[base - a * finger, base].tolist(), color=colour, lw=2.5, zorder=5)
        palm = c - a * finger
        ax.plot(*np.c_[palm - side * width / 2, palm + side * width / 2].tolist(), color=colour,
                lw=2.5, zorder=5)
        ax.annotate("", xy=palm, xytext=palm - a * 0.5 * width,
                    arrowprops={"arrowstyle": "->", "color": colour, "lw": 1.5}, zorder=5)


def plot_inferred_grasps(views: Sequence[ViewExperience], result: dict, path: str | Path,
                         key: str = "examples") -> Path | None:
    """The most probable grasps LM-LDA infers from appearance alone for held-out objects
    (one per category; the paper's Fig. 6-7), drawn on each object's cloud in its frame.

    Top row: side view (x along the main axis, z up); bottom row: seen from above.
    The three most probable terms are grippers (rank and P(term | appearance));
    the candidates the robot executed on that view are marks (o held, x failed),
    LM-LDA's pick among them ringed in red.
    """
    from .reporting import pyplot

    examples = result["runs"][0].get(key, []) if result["runs"] else []
    if not examples:
        return None
    vocabulary = result.get("term_vocabulary", {"max_width": 0.12, "width_bins": 3})
    from graspling.grasping.terms import GraspTerms

    terms = GraspTerms(**vocabulary)
    plt = pyplot()
    colours = ("#d62728", "#1f77b4", "#2ca02c")
    fig, axes = plt.subplots(2, len(examples), figsize=(3.1 * len(examples), 6.2),
                             squeeze=False)
    for col, example in enumerate(examples):
        view = views[example["view"]]
        pts = view.points if len(view.points) else np.zeros((1, 3))
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        for row, (plane, (u, v)) in enumerate((("xz", (0, 2)), ("xy", (0, 1)))):
            ax = axes[row, col]
            step = max(1, len(pts) // 1500)
            ax.scatter(pts[::step, u], pts[::step, v], s=1, c="#b0b0b0", zorder=1)
            lines = []
            for rank, (term, p) in enumerate(example["top_terms"][:3]):
                meaning = terms.decode(int(term))
                _term_glyph(ax, meaning, lo, hi, terms.max_width, terms.width_bins, plane,
                            colours[rank], shift=0.004 * (rank - 1))
                lines.append((f"{rank + 1} {meaning['strategy']} {meaning['approach']} "
                              f"x:{meaning['along_x'][:3]} z:{meaning['height'][:3]} "
                              f"w{meaning['width_bin']}  {p:.3f}", colours[rank]))
            if row == 0:
                for k, (text, colour) in enumerate(lines):
                    ax.text(0.02, 0.98 - 0.075 * k, text, transform=ax.transAxes, fontsize=6.5,
                            color=colour, va="top", weight="bold",
                            bbox={"facecolor": "white", "alpha": 0.7, "lw": 0, "pad": 0.5})
            for j, g in enumerate(view.grasps):
                q = np.asarray(g["position"])
                ax.scatter([q[u]], [q[v]], s=28, color="k", marker="o" if g["success"] else "x",
                           zorder=4, lw=1)
                if j == example["pick"]:
                    ax.scatter([q[u]], [q[v]], s=150, facecolors="none", edgecolors="red",
                               lw=1.5, zorder=4)
            ax.set_aspect("equal")
            pad = 0.3 * terms.max_width
            ax.set_xlim(lo[u] - pad, hi[u] + pad)
            ax.set_ylim(lo[v] - pad, hi[v] + (2.2 if row == 0 else 1.0) * pad)
            ax.tick_params(labelsize=7)
            ax.set_xlabel("x (m)", fontsize=8)
            ax.set_ylabel("z (m)" if plane == "xz" else "y (m)", fontsize=8)
            if row == 0:
                ax.set_title(f"{view.object} ({view.category}) #{view.orientation}", fontsize=9)
    fig.suptitle("top 3 grasp terms inferred from appearance (object held out): rank, strategy, "
                 "approach, cell, width bin, P(term | view)\no / x: executed candidates that "
                 "held / failed; red ring: LM-LDA's pick", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def experience_to_npz(views: Sequence[ViewExperience], path: str | Path) -> Path:
    """Write the views (spin images, points, executed grasps) to one NPZ file."""
    import json

    arrays: dict[str, np.ndarray] = {}
    meta = []
    for i, v in enumerate(views):
        arrays[f"spin_{i}"] = v.spin_images
        arrays[f"points_{i}"] = v.points
        meta.append({k: getattr(v, k) for k in ("object", "category", "orientation",
                                                 "candidates", "reason")}
                    | {"grasps": list(v.grasps)})
    arrays["meta"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    np.savez_compressed(path, **arrays)
    return Path(path)


def experience_from_npz(path: str | Path) -> list[ViewExperience]:
    """Read views written by :func:`experience_to_npz`."""
    import json

    try:
        with np.load(path) as data:
            meta = json.loads(bytes(data["meta"]).decode())
            return [ViewExperience(spin_images=data[f"spin_{i}"], points=data[f"points_{i}"],
                                   grasps=tuple(m.pop("grasps")), **m)
                    for i, m in enumerate(meta)]
    except (OSError, KeyError, ValueError, TypeError) as exc:
        raise InvalidInput(f"{path} is not an LM-LDA experience file: {exc}") from exc


def pooled_experience(paths: Sequence[str | Path]) -> list[ViewExperience]:
    """The views of several experience files (:func:`experience_from_npz`), in turn.
    The same file twice, or an object whose views lie in two files (its instance
    would then be held out in two folds at once), is an :class:`InvalidInput`."""
    resolved = [Path(p).resolve() for p in paths]
    if len(set(resolved)) < len(resolved):
        raise InvalidInput(f"an experience file is given more than once: {[str(p) for p in paths]}")
    views: list[ViewExperience] = []
    owner: dict[str, Path] = {}
    for path in resolved:
        these = experience_from_npz(path)
        for name in dict.fromkeys(v.object for v in these):
            if name in owner:
                raise InvalidInput(f"object {name!r} has views in both {owner[name]} and {path}: "
                                   "pool experiences of different objects")
            owner[name] = path
        views.extend(these)
    return views
