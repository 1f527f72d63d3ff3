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
2. **Learning and use** (:func:`evaluate`, no simulation): instance held out
   (fold f keeps the f-th instance of every category for testing). A document is
   one view: its visual words (a dictionary fitted on the training views only)
   and, for training, the terms of the grasps that succeeded on it. Reported:

   * classification (the paper's Table II settings): train both / test both,
     train both / test appearance, train appearance / test appearance, train
     both / test terms;
   * grasp choice on held-out objects: the heuristic's first reachable grasp
     against the candidate whose term LM-LDA finds most probable given the view
     alone (among the executed candidates, so each choice's outcome is the one
     the simulator gave that very grasp), and the share of views where any
     executed candidate succeeded (the bound of any re-ranking).

The spread is over ``runs`` seeds of the dictionary and the Gibbs sampler.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from graspling.config import StageConfig, require_positive
from graspling.errors import GrasplingError, InvalidConfig, InvalidInput

from .grasp_trials import (GraspTrialsConfig, execute_first_reachable, observe_seen, plan_for,
                           set_down_miss)
from .parallel import child_seeds, run_jobs

log = logging.getLogger(__name__)

__all__ = ["LMLDAEvalConfig", "ViewExperience", "collect_experience", "evaluate",
           "plot_results", "plot_inferred_grasps"]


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
    term_weight: float = 20.0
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
                         term_weight=self.term_weight)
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


def _documents(views, dictionary, vocabulary) -> tuple[np.ndarray, np.ndarray]:
    words = np.vstack([dictionary.transform(v.spin_images) for v in views])
    terms = np.zeros((len(views), vocabulary.n_terms))
    for i, v in enumerate(views):
        for g in v.grasps:
            if g["success"]:
                terms[i, g["term"]] += 1.0
    return words, terms


def _dictionary(n_words: int, seed: int):
    from graspling.perception import VisualWordDictionary

    return VisualWordDictionary(n_words=n_words, random_state=int(seed) % (2 ** 31))


def evaluate(views: Sequence[ViewExperience], config: LMLDAEvalConfig | None = None,
             seed: int = 0) -> dict[str, Any]:
    """Classification and grasp choice, instance held out, over ``config.runs`` seeds."""
    from graspling.concepts import LMLDA

    config = config or LMLDAEvalConfig()
    views = [v for v in views if len(v.spin_images)]
    if len({v.category for v in views}) < 2:
        raise InvalidInput("the LM-LDA experiment needs views of at least two categories")
    folds = instance_folds(views)
    labels = np.array([v.category for v in views])
    vocabulary = _terms(config)
    settings = ("both/both", "both/appearance", "appearance/appearance", "both/terms")
    runs = []
    for run_seed in child_seeds(seed, config.runs):
        correct = {s: [] for s in settings}
        choice = {"heuristic": [], "lmlda": [], "any": []}
        examples = []
        for fold in np.unique(folds):
            train = np.flatnonzero(folds != fold)
            test = np.flatnonzero(folds == fold)
            if len(np.unique(labels[train])) < 2 or not len(test):
                continue
            dictionary = _dictionary(config.n_words, run_seed).fit(
                np.vstack([views[i].spin_images for i in train]))
            W, T = _documents([views[i] for i in train], dictionary, vocabulary)
            Wt, Tt = _documents([views[i] for i in test], dictionary, vocabulary)
            params = dict(n_topics=config.n_topics, alpha=config.alpha, pi=config.pi,
                          kappa=config.kappa, term_weight=config.term_weight,
                          n_iter=config.n_iter, random_state=int(run_seed) % (2 ** 31))
            both = LMLDA(**params).fit(W, labels[train], terms=T if T.any() else None)
            appearance = LMLDA(**params).fit(W, labels[train])
            truth = labels[test]
            correct["both/appearance"] += list(both.predict(Wt) == truth)
            correct["appearance/appearance"] += list(appearance.predict(Wt) == truth)
            with_terms = Tt.sum(axis=1) > 0
            if both.has_terms_:
                correct["both/both"] += list(both.predict(Wt, terms=Tt) == truth)
                if with_terms.any():
                    correct["both/terms"] += list(both.predict(None, terms=Tt[with_terms])
                                                  == truth[with_terms])
                term_proba = both.predict_terms(Wt)
                for row, i in enumerate(test):
                    executed = views[i].grasps
                    if not executed:
                        continue
                    scores = np.array([term_proba[row, g["term"]] for g in executed])
                    pick = int(np.argmax(scores))        # ties: the planner's order
                    choice["heuristic"].append(executed[0]["success"])
                    choice["lmlda"].append(executed[pick]["success"])
                    choice["any"].append(any(g["success"] for g in executed))
                    if len(examples) < 6:
                        examples.append({"view": i, "scores": scores.tolist(), "pick": pick})
        runs.append({"accuracy": {s: float(np.mean(v)) if v else None
                                  for s, v in correct.items()},
                     "n_tested": {s: len(v) for s, v in correct.items()},
                     "grasp_success": {k: float(np.mean(v)) if v else None
                                       for k, v in choice.items()},
                     "n_views_chosen": len(choice["lmlda"]), "examples": examples})

    def spread(path: tuple[str, str]) -> dict[str, float | None]:
        values = [r[path[0]][path[1]] for r in runs if r[path[0]][path[1]] is not None]
        return {"mean": float(np.mean(values)) if values else None,
                "std": float(np.std(values)) if values else None}

    executed = [g for v in views for g in v.grasps]
    return {"runs": runs,
            "accuracy": {s: spread(("accuracy", s)) for s in settings},
            "grasp_success": {k: spread(("grasp_success", k)) for k in ("heuristic", "lmlda", "any")},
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
    means = [result["grasp_success"][k]["mean"] or 0.0 for k in keys]
    stds = [result["grasp_success"][k]["std"] or 0.0 for k in keys]
    b.bar(range(len(keys)), means, yerr=stds, color=["#8c8c8c", "#55a868", "#dd8452"], capsize=4)
    b.set_xticks(range(len(keys)), ["heuristic\nfirst reachable", "LM-LDA\nfrom appearance",
                                    "any executed\n(bound)"])
    b.set_ylim(0, 1)
    b.set_ylabel("grasp success on held-out objects")
    b.set_title("grasp choice")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def plot_inferred_grasps(views: Sequence[ViewExperience], result: dict, path: str | Path
                         ) -> Path | None:
    """Held-out objects seen from the side (object frame), the executed grasps coloured
    by the probability LM-LDA gives their terms from appearance; the pick circled."""
    from .reporting import pyplot

    examples = result["runs"][0]["examples"] if result["runs"] else []
    if not examples:
        return None
    plt = pyplot()
    fig, axes = plt.subplots(1, len(examples), figsize=(3.2 * len(examples), 3.4), squeeze=False)
    for ax, example in zip(axes[0], examples):
        view = views[example["view"]]
        if len(view.points):
            ax.scatter(view.points[:, 0], view.points[:, 2], s=1, c="#999999")
        scores = np.asarray(example["scores"])
        top = scores.max() if scores.size and scores.max() > 0 else 1.0
        for j, g in enumerate(view.grasps):
            x, _, z = g["position"]
            colour = plt.cm.viridis(scores[j] / top)
            ax.scatter([x], [z], s=90, color=colour, marker="o" if g["success"] else "x",
                       zorder=3)
            ax.annotate(f"{j + 1}", (x, z), textcoords="offset points", xytext=(5, 4), fontsize=8)
            if j == example["pick"]:
                ax.scatter([x], [z], s=260, facecolors="none", edgecolors="red", zorder=4)
        ax.set_title(f"{view.object} #{view.orientation}", fontsize=9)
        ax.set_aspect("equal")
        ax.set_xlabel("x (m, main axis)")
        ax.set_ylabel("z (m)")
    fig.suptitle("executed grasps (o success, x failure; number = planner rank); "
                 "colour = P(term | appearance); red ring = LM-LDA's pick", fontsize=9)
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


