"""The *serve a meal* demonstration of Sect. 8.4 of the Naive Bayes paper.

The robot starts knowing no category (an empty memory). A simulated user shows
it the objects of a meal one by one and names them; each view is detected,
described as a bag of visual words (``perception.describe_object``) and taught
to the incremental Naive Bayes learner (``concepts.IncrementalNaiveBayes``),
the view kept in the Perceptual Memory. Then the user lays the table with other
instances of those categories and asks for the meal: the robot detects the
objects, recognises each, writes the world model (label, centre, bounding box)
to the Working Memory, picks the object nearest its base, carries it to the
place assigned to its category, and repeats until the meal is served (or an
object cannot be grasped twice).

The visual-word dictionary is learned beforehand from views of objects that are
not part of the meal (the paper's unsupervised object exploration, Sect. 4).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from graspling.config import StageConfig, require_positive
from graspling.errors import InvalidConfig
from graspling.grasping import GraspConfig, plan_grasps

log = logging.getLogger(__name__)

#: Where each category of the meal is served: in front of the user, on the arm's
#: right (world frame, metres; the arm's base at the origin facing +x).
#: Places at least 15 cm apart, so that a served object is not knocked by the next.
DEFAULT_PLACES: tuple[tuple[str, float, float], ...] = (
    ("plate", 0.45, -0.37),
    ("bowl", 0.45, -0.37),
    ("mug", 0.62, -0.24),
    ("cup", 0.30, -0.42),
    ("bottle", 0.28, -0.26),
    ("can", 0.28, -0.26),
)


@dataclass(frozen=True)
class ServeMealConfig(StageConfig):
    """The demonstration's objects, places and learning settings.

    ``meal`` are the categories served; the user teaches ``teach_views`` views of
    the instances in ``teach_instances`` (numbers within a category, e.g. 1 and 3),
    in orientations ``yaw_step_deg`` apart, and lays the table with instance
    ``serve_instance`` of each category (never shown before) at ``table_layout``.
    Objects whose centre lies in the serving area (``y < serving_y``) count as served
    and are not picked again.
    """

    meal: tuple[str, ...] = ("mug", "bowl", "cup", "bottle")
    teach_instances: tuple[int, ...] = (1, 3)
    teach_views: int = 3
    yaw_step_deg: float = 60.0
    serve_instance: int = 2
    table_layout: tuple[tuple[float, float], ...] = ((0.40, 0.04), (0.52, 0.20), (0.55, -0.04),
                                                     (0.33, 0.24), (0.45, 0.33))
    teach_xy: tuple[float, float] = (0.45, 0.0)
    places: tuple[tuple[str, float, float], ...] = DEFAULT_PLACES
    serving_y: float = -0.18
    exploration: tuple[str, ...] = ("box", "ball", "book", "marker", "can", "plate")
    exploration_views: int = 2
    n_words: int = 90
    unknown_threshold: float = 0.0
    max_attempts: int = 2
    max_ranked_grasps: int = 3
    lift_height: float = 0.12
    min_cluster_points: int = 20
    grasp: GraspConfig = field(default_factory=GraspConfig.for_jaco)

    def validate(self) -> None:
        owner = type(self).__name__
        if not self.meal:
            raise InvalidConfig(f"{owner}.meal needs at least one category")
        if len(self.table_layout) < len(self.meal):
            raise InvalidConfig(f"{owner}.table_layout has {len(self.table_layout)} places for "
                                f"{len(self.meal)} objects")
        placed = {name for name, _, _ in self.places}
        missing = [c for c in self.meal if c not in placed]
        if missing:
            raise InvalidConfig(f"{owner}: no place assigned to {missing}")
        for name in ("teach_views", "serve_instance", "exploration_views", "n_words",
                     "max_attempts", "min_cluster_points", "max_ranked_grasps"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise InvalidConfig(f"{owner}.{name} must be a positive integer, got {value!r}")
        if self.serve_instance in self.teach_instances:
            raise InvalidConfig(f"{owner}: the served instance {self.serve_instance} must not be "
                                f"one of the taught instances {self.teach_instances}")
        require_positive(owner, lift_height=self.lift_height)
        if not 0.0 <= self.unknown_threshold <= 1.0:
            raise InvalidConfig(f"{owner}.unknown_threshold must lie in [0, 1]")

    def place_of(self, category: str) -> tuple[float, float] | None:
        for name, x, y in self.places:
            if name == category:
                return (x, y)
        return None


@dataclass
class MealStep:
    """One pick of the serving phase."""

    step: int
    seen: list[dict[str, Any]]
    picked: dict[str, Any] | None
    grasp: dict[str, Any] | None
    outcome: dict[str, Any] | None
    image: str | None = None


def _project(points: np.ndarray, frame) -> np.ndarray:
    T = np.asarray(frame.T_world_camera, float)
    local = (np.asarray(points, float) - T[:3, 3]) @ T[:3, :3]
    K = np.asarray(frame.intrinsics, float)
    uv = local[:, :2] / local[:, 2:3]
    return np.column_stack([K[0, 0] * uv[:, 0] + K[0, 2], K[1, 1] * uv[:, 1] + K[1, 2]])


def annotate(frame, labelled: list[tuple[np.ndarray, str, tuple[int, int, int]]], title: str) -> np.ndarray:
    """The camera image with a label at each object's centre (``(centre_world, text, rgb)``)."""
    import cv2

    image = np.ascontiguousarray(frame.rgb[:, :, :3]).copy()
    for centre, text, colour in labelled:
        u, v = _project(np.asarray(centre)[None, :], frame)[0]
        if not (np.isfinite(u) and np.isfinite(v)):
            continue
        u, v = int(round(u)), int(round(v))
        cv2.circle(image, (u, v), 6, colour, 2, cv2.LINE_AA)
        cv2.putText(image, text, (u + 8, v - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 3,
                    cv2.LINE_AA)
        cv2.putText(image, text, (u + 8, v - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.5, colour, 1,
                    cv2.LINE_AA)
    cv2.rectangle(image, (0, 0), (image.shape[1], 26), (255, 255, 255), -1)
    cv2.putText(image, title, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (0, 0, 0), 1, cv2.LINE_AA)
    return image


def _save(path: Path, image: np.ndarray) -> str:
    import cv2

    cv2.imwrite(str(path), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    return path.name


class MealScenario:
    """The world, the robot, the memory and the learner of one demonstration."""

    def __init__(self, library, store, config: ServeMealConfig, seed: int, out: Path,
                 on_look=None) -> None:
        from graspling.sim.robot import RobotConfig, SimulatedRobot
        from graspling.sim.world import TabletopWorld, WorldConfig

        self.library = library
        self.store = store
        self.config = config
        self.seed = seed
        self.out = out
        self.world = TabletopWorld(WorldConfig(seed=seed))
        self.robot = SimulatedRobot(self.world, config=RobotConfig(return_to_park=False))
        self.rng = np.random.default_rng(seed)
        self.dictionary = None
        self.learner = None
        #: called after every look (a progress bar's update)
        self.on_look = on_look

    @property
    def looks(self) -> int:
        """How many looks the demonstration takes at most: the exploration and
        teaching views and up to three per meal object while serving."""
        cfg = self.config
        return (len(cfg.exploration) * cfg.exploration_views
                + len(cfg.meal) * len(cfg.teach_instances) * cfg.teach_views + 3 * len(cfg.meal))

    def close(self) -> None:
        self.robot.close()
        self.world.close()

    # -- seeing --------------------------------------------------------------------------
    def _look(self):
        from .grasp_trials import detect_in_world

        frame = self.robot.reset()
        objects, plane = detect_in_world(frame, self.robot.body, self.config.min_cluster_points)
        if self.on_look is not None:
            self.on_look()
        return frame, objects, plane

    def _show(self, spec, yaw: float, seed: int):
        """Put one object in front of the robot and return what it sees of it."""
        self.world.reset()
        self.world.add_object(spec, xy=self.config.teach_xy, yaw=yaw, seed=seed)
        frame, objects, _ = self._look()
        if not objects:
            return frame, None
        near = min(objects, key=lambda o: float(np.linalg.norm(o.centroid[:2] - self.config.teach_xy)))
        return frame, near

    def _instance(self, category: str, number: int):
        name = f"{category}_{number}"
        if name in self.library:
            return self.library[name]
        specs = self.library.of_category(category)
        if not specs:
            raise InvalidConfig(f"the object library has no {category!r}")
        return specs[(number - 1) % len(specs)]

    # -- phase 0: the dictionary ------------------------------------------------------------
    def explore(self) -> dict[str, Any]:
        """Visual words from views of objects outside the meal (Sect. 4)."""
        from graspling.perception.describe import spin_image_pool
        from graspling.perception.dictionary import VisualWordDictionary

        views = []
        for category in self.config.exploration:
            for spec in self.library.of_category(category)[:1]:
                for k in range(self.config.exploration_views):
                    _, seen = self._show(spec, math.radians(45.0 * k), self.seed + 7 * k)
                    if seen is not None:
                        views.append(seen.candidate)
        pool = spin_image_pool(views)
        self.dictionary = VisualWordDictionary(n_words=self.config.n_words, random_state=self.seed).fit(pool)
        self.store.perceptual.save_dictionary(self.dictionary.words_,
                                              self.dictionary.get_params())
        return {"views": len(views), "spin_images": int(len(pool)), "n_words": self.config.n_words}

    # -- phase 1: the user teaches ------------------------------------------------------------
    def teach(self) -> list[dict[str, Any]]:
        from graspling.concepts import IncrementalNaiveBayes
        from graspling.perception.describe import describe_object

        self.learner = IncrementalNaiveBayes(unknown_threshold=self.config.unknown_threshold)
        taught = []
        for category in self.config.meal:
            for number in self.config.teach_instances:
                spec = self._instance(category, number)
                for k in range(self.config.teach_views):
                    yaw = math.radians(k * self.config.yaw_step_deg)
                    frame, seen = self._show(spec, yaw, self.seed + 100 + k)
                    entry = {"category": category, "object": spec.name, "yaw_deg": math.degrees(yaw),
                             "detected": seen is not None}
                    if seen is not None:
                        view = describe_object(seen.candidate, self.dictionary)
                        self.learner.partial_fit(view.histogram[None, :], [category])
                        view_id = f"{spec.name}_{k}"
                        self.store.perceptual.teach_view(
                            category, view.histogram, view_id,
                            {"object": spec.name, "yaw_deg": math.degrees(yaw)},
                            learner=("naive_bayes", self.learner.get_state()))
                        entry["view_id"] = view_id
                        entry["keypoints"] = int(len(view.keypoints))
                    taught.append(entry)
                    log.info("taught %s with a view of %s", category, spec.name)
        return taught

    # -- phase 2: serve ---------------------------------------------------------------------------
    def lay_table(self) -> list[dict[str, Any]]:
        self.world.reset()
        laid = []
        for index, category in enumerate(self.config.meal):
            spec = self._instance(category, self.config.serve_instance)
            xy = self.config.table_layout[index]
            yaw = float(self.rng.uniform(0, 2 * math.pi))
            placed = self.world.add_object(spec, xy=xy, yaw=yaw, seed=self.seed + 200 + index)
            laid.append({"object": spec.name, "category": category, "body_id": placed.body_id,
                         "xy": list(xy), "yaw_deg": math.degrees(yaw)})
        return laid

    def _true_object(self, centroid: np.ndarray, laid: list[dict[str, Any]]) -> dict[str, Any] | None:
        best, best_distance = None, 0.08
        for item in laid:
            position = self.world.object_pose(item["body_id"])[:3, 3]
            distance = float(np.linalg.norm(position[:2] - centroid[:2]))
            if distance < best_distance:
                best, best_distance = item, distance
        return best

    def serve(self, laid: list[dict[str, Any]]) -> list[MealStep]:
        from .grasp_trials import execute_first_reachable
        from graspling.perception.describe import describe_object

        steps: list[MealStep] = []
        attempts: dict[str, int] = {}
        wm = self.store.working
        for step in range(1, 3 * len(self.config.meal) + 1):
            frame, objects, plane = self._look()
            active = [o for o in objects if o.centroid[1] > self.config.serving_y]
            seen = []
            wm.clear_objects()
            for track, obj in enumerate(active, start=1):
                view = describe_object(obj.candidate, self.dictionary)
                label = str(self.learner.predict(view.histogram[None, :])[0])
                truth = self._true_object(obj.centroid, laid)
                entry = {"track_id": track, "label": label,
                         "true_object": truth["object"] if truth else None,
                         "true_category": truth["category"] if truth else None,
                         "correct": bool(truth is not None and truth["category"] == label),
                         "centroid": obj.centroid.tolist(),
                         "distance_to_base": float(np.linalg.norm(obj.centroid[:2])),
                         "points": int(len(obj.points))}
                wm.put_object(track, {"label": label, "center": obj.centroid,
                                      "bounding_box_extent": obj.candidate.box.extent,
                                      "main_axis": obj.candidate.box.rotation[:, 0]})
                seen.append((obj, entry))
            candidates = [(o, e) for o, e in seen
                          if attempts.get(e["true_object"] or str(e["track_id"]), 0) < self.config.max_attempts
                          and self.config.place_of(e["label"]) is not None]
            labels = [(o.centroid, f"{e['label']}", (30, 110, 220)) for o, e in seen]
            if not candidates:
                image = annotate(frame, labels, f"step {step}: nothing left to serve")
                steps.append(MealStep(step, [e for _, e in seen], None, None, None,
                                      _save(self.out / f"step_{step:02d}.png", image)))
                break
            # Sect. 8.4: the object nearest to the arm's base is served first
            obj, entry = min(candidates, key=lambda c: c[1]["distance_to_base"])
            key = entry["true_object"] or str(entry["track_id"])
            attempts[key] = attempts.get(key, 0) + 1
            labels = [(o.centroid, e["label"] + (" <- next" if e is entry else ""),
                       (220, 60, 30) if e is entry else (30, 110, 220)) for o, e in seen]
            image = annotate(frame, labels, f"step {step}: serving the {entry['label']} "
                                            f"nearest the base")
            picture = _save(self.out / f"step_{step:02d}.png", image)
            plan = plan_grasps(obj.points, plane, config=self.config.grasp)
            if not plan:
                steps.append(MealStep(step, [e for _, e in seen], entry, None,
                                      {"success": False, "failure": "no_grasp_planned",
                                       "message": plan.reason}, picture))
                wm.record_grasp({"track_id": entry["track_id"], "label": entry["label"],
                                 "success": False, "failure": "no_grasp_planned"})
                continue
            # from the park pose to the ready pose above the table (an empty-handed transit)
            self.robot.go_ready()
            # a second attempt on the same object starts further down the ranking
            first = min(attempts[key] - 1, len(plan.grasps) - 1)
            _, grasp, place, result = execute_first_reachable(
                self.robot, plan.grasps[first:first + self.config.max_ranked_grasps],
                self.config.place_of(entry["label"]), obj.centroid, self.config.lift_height)
            if result is None:
                steps.append(MealStep(step, [e for _, e in seen], entry, None,
                                      {"success": False, "failure": "unreachable",
                                       "message": "; ".join(place)}, picture))
                wm.record_grasp({"track_id": entry["track_id"], "label": entry["label"],
                                 "success": False, "failure": "unreachable"})
                continue
            outcome = result.to_dict()
            outcome.pop("fingers", None)
            wm.record_grasp({"track_id": entry["track_id"], "label": entry["label"],
                             "object": entry["true_object"] or "", "strategy": grasp.strategy.value,
                             "success": bool(result.success),
                             "failure": result.failure.value if result.failure else "",
                             "place": place})
            steps.append(MealStep(step, [e for _, e in seen], entry, grasp.to_dict(), outcome, picture))
            log.info("step %d: %s -> %s", step, entry["label"],
                     "served" if result.success else result.failure)
        return steps

    def final_picture(self, laid) -> str:
        frame, objects, _ = self._look()
        labels = []
        for obj in objects:
            truth = self._true_object(obj.centroid, laid)
            labels.append((obj.centroid, truth["category"] if truth else "?", (40, 160, 40)))
        return _save(self.out / "served.png", annotate(frame, labels, "the table after serving (true categories)"))


def run_serve_meal(library, store, config: ServeMealConfig | None = None, seed: int = 0,
                   out: str | Path = ".", progress: bool = False) -> dict[str, Any]:
    """Run the whole demonstration; pictures go to ``out``; ``progress`` shows a bar
    over the robot's looks. Returns the report."""
    from tqdm.auto import tqdm

    config = config or ServeMealConfig()
    out = Path(out)
    start = time.perf_counter()
    bar = tqdm(desc="serve meal", unit="look", disable=not progress)
    scenario = MealScenario(library, store, config, seed, out, on_look=bar.update)
    bar.total = scenario.looks
    try:
        exploration = scenario.explore()
        taught = scenario.teach()
        laid = scenario.lay_table()
        steps = scenario.serve(laid)
        served_picture = scenario.final_picture(laid)
        final = {}
        for item in laid:
            position = scenario.world.object_pose(item["body_id"])[:3, 3]
            place = config.place_of(item["category"])
            distance = float(np.linalg.norm(position[:2] - np.asarray(place)))
            final[item["object"]] = {"category": item["category"], "final_position": position.tolist(),
                                     "place": list(place), "distance_to_place": distance,
                                     "served": distance < 0.08}
    finally:
        scenario.close()
        bar.total = bar.n
        bar.close()
    picks = [s for s in steps if s.picked is not None]
    recognitions = [e for s in steps for e in s.seen]
    report = {
        "exploration": exploration,
        "taught_views": taught,
        "categories_known": sorted({t["category"] for t in taught if t["detected"]}),
        "table": laid,
        "steps": [{"step": s.step, "seen": s.seen, "picked": s.picked, "grasp": s.grasp,
                   "outcome": s.outcome, "image": s.image} for s in steps],
        "final": final,
        "served": sum(v["served"] for v in final.values()),
        "objects": len(final),
        "picks": len(picks),
        "successful_picks": sum(bool(s.outcome and s.outcome.get("success")) for s in picks),
        "recognition_accuracy": (sum(e["correct"] for e in recognitions) / len(recognitions)
                                 if recognitions else None),
        "first_look_accuracy": (sum(e["correct"] for e in steps[0].seen) / len(steps[0].seen)
                                if steps and steps[0].seen else None),
        "served_picture": served_picture,
        "wall_time_s": time.perf_counter() - start,
    }
    return report
