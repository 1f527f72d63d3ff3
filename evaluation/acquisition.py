"""Multimodal acquisition in simulation: look at, grasp and shake objects (``graspling acquire``).

Sect. 3 of the online MLDA paper, on the simulated arm:

* visual: the camera looks at the object from several viewpoints around it;
  each view is detected (RANSAC table, clustering) and described by spin
  images, quantised by a k-means visual-word dictionary fitted on all views
  (the project's shape words; DSIFT would need texture the renderer lacks);
* haptic: the hand closes on the object five times at constant velocity until
  the torque stop (``sim.hand``) and holds it for ``hold_time``; the tactile
  array (:mod:`graspling.sim.tactile`: 3 x 2 taxels on each of the six phalanx pads, 36
  in all) records every taxel's normal load at every physics step; each
  touched taxel's series is fitted by Eq. 1 (:func:`graspling.perception.haptic.taxel_features`,
  SciPy curve fitting), (a, b) is its feature, an untouched taxel's is (0, 0),
  and a 15-word k-means codebook turns an object's 5 x 36 features into a
  histogram. Softness comes from the object's contact stiffness and damping
  in pybullet;
* auditory: a container with contents gets loose beads in its cavity
  (:func:`graspling.sim.shake.add_contents`); after the first grasp the arm lifts the
  object and tilts it back and forth about the wrist (ruckig trajectories,
  :func:`graspling.sim.shake.shake`), then puts it back for the other grasps;
  the contact impulses between beads, container and fingers are recorded at
  every physics step and the sound synthesised from them as modal impacts of
  the container's and the beads' materials plus motor noise
  (:func:`graspling.sim.shake.synthesize_sound`); quiet frames are dropped, 13 MFCCs per
  frame (librosa), a 50-word codebook;
* words: the simulated teacher names the category, the colour, hard or soft,
  makes a sound or not. With ``words_from="clean"`` (the default) these words
  are the histogram as written; with ``words_from="speech"`` the teacher says
  sentences with them, the robot hears 1-best phoneme strings with errors,
  segments them with NPYLM and builds the histograms by edit-distance voting
  (:func:`graspling.evaluation.speech.heard_word_histograms`).

Writes ``histograms.npz`` (the four histograms of every object, labels,
names), ``objects.json`` and ``summary.json``, every object's raw signals in
``raw/<name>.npz`` (taxel loads of every grasp, the impulses and the sound of
the shake), a plot of tactile series with their fits and a spectrogram of a
shake, and categorises the acquired set with
batch MLDA as a check. An online MLDA then learns the objects one by one
(``online_mlda.npz``); with ``--memory`` all of it goes through the Perceptual
Memory and a killed run resumes (:mod:`graspling.evaluation.acquisition_memory`).
A modality the robot failed to acquire for an object (no grasp found, object
dropped) is left empty: MLDA treats it as unobserved.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from graspling.config import StageConfig, require_positive
from graspling.errors import GrasplingError, InvalidConfig, InvalidInput
from graspling.perception.sound import mfcc_frames

from .multimodal import save_figure
from .reporting import pyplot, run_record, write_json

log = logging.getLogger(__name__)

SAMPLE_RATE = 16000
FUNCTION_WORDS = ("this", "is", "a")
COLOUR_NAMES = {"red": (0.85, 0.1, 0.1), "green": (0.15, 0.6, 0.3), "blue": (0.2, 0.4, 0.85),
                "yellow": (0.9, 0.8, 0.15), "orange": (0.9, 0.55, 0.2), "white": (0.92, 0.92, 0.92),
                "black": (0.1, 0.1, 0.1), "brown": (0.5, 0.3, 0.15), "purple": (0.5, 0.2, 0.6),
                "gray": (0.5, 0.5, 0.5)}


@dataclass(frozen=True)
class AcquireConfig(StageConfig):
    """How the robot explores each object (paper values where it has them)."""

    n_views: int = 4                 # viewpoints around the object (the paper: 36)
    view_radius: float = 0.45        # m from the object, horizontally
    view_height: float = 0.55        # m above the table
    n_grasps: int = 5                # Sect. 3.1: five grasps
    grasp_jitter: float = 0.01       # m, the grasp point moves a little between grasps
    hold_time: float = 0.5           # s the taxels keep recording after the fingers stop
    shake_cycles: int = 3
    shake_amplitude: float = 0.5     # rad the wrist tilts either way
    lift_height: float = 0.12
    visual_words: int = 50
    haptic_words: int = 15           # Sect. 3.2.3
    audio_words: int = 50            # Sect. 3.2.2
    object_xy: tuple = (0.45, 0.0)
    min_cluster_points: int = 20
    # the words modality: "clean" (the teacher's words as written) or "speech" (sentences heard
    # through the phoneme recogniser, segmented by NPYLM, histograms by edit-distance voting)
    words_from: str = "clean"
    utterances_per_object: int = 4
    speech_error_rate: float = 0.1
    segmentation_sweeps: int = 100
    voting_threshold: float = 0.5
    # the online MLDA that learns the set object by object once it is quantised (Sect. 4.2)
    online_iter: int = 50            # Gibbs sweeps over each arriving object
    forgetting_factor: float = 0.1   # lambda of Eq. 12 (the paper's best fixed value)

    def validate(self) -> None:
        require_positive("AcquireConfig", n_views=self.n_views, view_radius=self.view_radius,
                         view_height=self.view_height, n_grasps=self.n_grasps,
                         shake_cycles=self.shake_cycles, shake_amplitude=self.shake_amplitude,
                         lift_height=self.lift_height, visual_words=self.visual_words,
                         haptic_words=self.haptic_words, audio_words=self.audio_words,
                         utterances_per_object=self.utterances_per_object,
                         segmentation_sweeps=self.segmentation_sweeps, online_iter=self.online_iter)
        if not 0.0 <= self.forgetting_factor <= 1.0:
            raise InvalidConfig(f"AcquireConfig.forgetting_factor must be in [0, 1], got {self.forgetting_factor}")
        if self.words_from not in ("clean", "speech"):
            raise InvalidConfig(f"AcquireConfig.words_from must be 'clean' or 'speech', got {self.words_from!r}")
        if not 0.0 <= self.speech_error_rate <= 0.9 or not 0.0 <= self.voting_threshold < 1.0:
            raise InvalidConfig("AcquireConfig: speech_error_rate in [0, 0.9], voting_threshold in [0, 1)")


@dataclass
class Acquired:
    """Raw senses of one object before quantisation."""

    name: str
    category: str
    spin_images: list = field(default_factory=list)        # one (n, D) array per view
    haptic_features: np.ndarray | None = None              # (n_taxels x grasps, 2): (a, b) of Eq. 1
    series: list = field(default_factory=list)             # (label, times, values, params), touched taxels
    tactile: list = field(default_factory=list)            # one sim.tactile.TactileSeries per grasp
    sound: np.ndarray | None = None
    impacts: object = None                                 # sim.shake.Impacts of the shake
    n_beads: int = 0
    words: tuple = ()
    failures: list = field(default_factory=list)
    timings: dict = field(default_factory=dict)


def teacher_words(spec, rng: np.random.Generator) -> tuple[str, ...]:
    """What the simulated teacher says about an object: its name and attributes, in a few words."""
    words = [spec.category, spec.category]
    if spec.color is not None:
        rgb = np.asarray(spec.color[:3])
        words.append(min(COLOUR_NAMES, key=lambda n: float(np.sum((np.asarray(COLOUR_NAMES[n]) - rgb) ** 2))))
    words.append("soft" if spec.softness > 0.2 else "hard")
    words.append("sound" if spec.rattle else "quiet")
    words.extend(rng.choice(FUNCTION_WORDS, size=rng.integers(0, 3)).tolist())
    return tuple(words)


def _nearest(objects, xy):
    best, dist = None, 0.15
    for o in objects:
        d = float(np.linalg.norm(o.centroid[:2] - np.asarray(xy)))
        if d < dist:
            best, dist = o, d
    return best


def acquire_object(world, robot, spec, cfg: AcquireConfig, seed: int) -> Acquired:
    """Look at, grasp five times and shake one object; never raises for a failed sense."""
    rng = np.random.default_rng(seed)
    out = Acquired(spec.name, spec.category, words=teacher_words(spec, rng))
    world.reset()
    robot.reset()
    placed = world.add_object(spec, xy=cfg.object_xy, yaw=float(rng.uniform(0, 2 * math.pi)), seed=seed)
    beads: list[int] = []
    if spec.rattle:
        try:
            beads = world.add_contents(placed, spec, seed=seed)
            world.step(int(0.3 / world.config.time_step))      # let them settle on the floor
        except GrasplingError as exc:
            out.failures.append(f"contents: {type(exc).__name__}: {exc}")
    out.n_beads = len(beads)
    try:
        _explore(world, robot, spec, placed, beads, cfg, rng, out, seed)
    finally:
        world.remove_bodies(beads)
    return out


def _explore(world, robot, spec, placed, beads, cfg, rng, out: Acquired, seed: int) -> None:
    from graspling.grasping import plan_grasps
    from graspling.perception.haptic import taxel_features
    from graspling.perception.spin_images import DescriptorConfig, compute_spin_images
    from graspling.sim.tactile import TactileConfig

    from .grasp_trials import GraspTrialsConfig, detect_in_world

    x, y = cfg.object_xy
    default_pose = world.camera.T_world_camera.copy()
    start = time.perf_counter()
    descriptor = DescriptorConfig()
    for k in range(cfg.n_views):
        angle = math.pi + 2 * math.pi * k / cfg.n_views    # the first view from the robot's side
        eye = (x + cfg.view_radius * math.cos(angle), y + cfg.view_radius * math.sin(angle), cfg.view_height)
        try:
            world.look_at(eye, (x, y, 0.04))
            objects, _ = detect_in_world(world.capture(), robot.body, cfg.min_cluster_points)
            seen = _nearest(objects, cfg.object_xy)
            if seen is None:
                out.failures.append(f"view {k}: object not detected")
                continue
            out.spin_images.append(compute_spin_images(seen.candidate.cloud, descriptor).spin_images)
        except GrasplingError as exc:
            out.failures.append(f"view {k}: {type(exc).__name__}: {exc}")
    world.set_camera_pose(default_pose)
    out.timings["visual_s"] = time.perf_counter() - start

    start = time.perf_counter()
    try:
        objects, plane = detect_in_world(world.capture(), robot.body, cfg.min_cluster_points)
        seen = _nearest(objects, cfg.object_xy)
        if seen is None:
            raise InvalidInput("object not detected from the default view")
        robot.go_ready()
        plan = plan_grasps(seen.points, plane, arm_base=(0.0, 0.0, 0.0), config=GraspTrialsConfig().grasp)
        grasp = plan.best
        if grasp is None:
            raise InvalidInput(f"no grasp planned: {plan.reason}")
    except GrasplingError as exc:
        out.failures.append(f"grasp planning: {type(exc).__name__}: {exc}")
        return
    tactile_cfg = TactileConfig(hold_time=cfg.hold_time)
    tactile = robot.tactile_array(tactile_cfg)
    features = []
    haptic_s = 0.0
    try:
        for g in range(cfg.n_grasps):
            # the first grasp is the planned one and then lifts and shakes the object
            # (before the later grasps may have nudged it); the others move a little
            jitter = np.zeros(3) if g == 0 else np.r_[0.0, 0.0, rng.uniform(-1, 1) * cfg.grasp_jitter]
            robot.move_to_pose(grasp.pre_grasp_position, grasp.pre_grasp_orientation)
            robot.move_to_pose(np.asarray(grasp.position) + jitter, grasp.orientation, speed=0.3)
            tactile.start()
            try:
                with world.step_hook(lambda _step: tactile.sample()):
                    closing = robot.close_hand()
                    world.step(int(round(cfg.hold_time / world.config.time_step)))    # the hold
            finally:
                series = tactile.stop()
            out.tactile.append(series)
            feats, params, taxels = taxel_features(series.times, series.forces, tactile_cfg.touch_threshold)
            features.append(feats)
            names = series.layout.names
            for i, p in zip(taxels, params):
                if np.all(np.isfinite(p)):
                    out.series.append((f"grasp {g} {names[i]}", series.times, series.forces[:, i], p))
            if g == 0:
                haptic_s += time.perf_counter() - start
                shake_start = time.perf_counter()
                _shake(world, robot, spec, placed, beads, grasp, closing, cfg, out, seed)
                out.timings["audio_s"] = time.perf_counter() - shake_start
                start = time.perf_counter()
            robot.open_hand()
            where = world.object_pose(placed)[:3, 3]
            if g == 0 and (where[2] < -0.02 or np.linalg.norm(where[:2] - np.asarray(cfg.object_xy)) > 0.15):
                out.failures.append(f"grasping: the object fell off the table during the shake; "
                                    f"{g + 1} grasp(s) recorded")
                break
            if g == 0 and cfg.n_grasps > 1:
                # the object was set down again, maybe not where it was: look and plan anew
                robot.move_to_pose(grasp.pre_grasp_position, grasp.pre_grasp_orientation)
                robot.go_ready()
                grasp = _replan(world, robot, cfg, grasp)
        out.haptic_features = np.vstack(features)
    except GrasplingError as exc:
        out.failures.append(f"grasping: {type(exc).__name__}: {exc}")
        if features:  # the grasps done before the failure still count
            out.haptic_features = np.vstack(features)
    out.timings["haptic_s"] = haptic_s + time.perf_counter() - start


def _replan(world, robot, cfg, previous):
    """A new grasp of the object from the default view, or the previous one if none is found."""
    from graspling.grasping import plan_grasps

    from .grasp_trials import GraspTrialsConfig, detect_in_world

    try:
        objects, plane = detect_in_world(world.capture(), robot.body, cfg.min_cluster_points)
        seen = _nearest(objects, cfg.object_xy)
        if seen is None:
            return previous
        plan = plan_grasps(seen.points, plane, arm_base=(0.0, 0.0, 0.0), config=GraspTrialsConfig().grasp)
    except GrasplingError:
        return previous
    return plan.best if plan.best is not None else previous


def _shake(world, robot, spec, placed, beads, grasp, closing, cfg, out: Acquired, seed: int) -> None:
    """Lift the held object, shake it while recording the impulses, synthesise the sound, put it back."""
    from graspling.sim import shake as shaking

    impacts = robot.impact_recorder(placed.body_id, beads)
    try:
        if not closing.holding:
            raise InvalidInput("the hand does not hold the object: nothing to shake")
        top = np.asarray(grasp.position) + np.r_[0.0, 0.0, cfg.lift_height]
        z0 = float(world.object_pose(placed)[2, 3])
        robot.move_to_pose(top, grasp.orientation, speed=0.5)
        rise = float(world.object_pose(placed)[2, 3]) - z0
        if rise < 0.3 * cfg.lift_height:
            raise InvalidInput(f"the object slipped out of the hand while lifting (it rose {rise:.3f} m "
                               f"of {cfg.lift_height:.3f} m): nothing to shake")
        impacts.start()
        try:
            with world.step_hook(lambda _step: impacts.sample()):
                robot.shake(cycles=cfg.shake_cycles, amplitude=cfg.shake_amplitude)
        finally:
            record = impacts.stop()
        contents = shaking.CONTENTS.get(spec.rattle) if beads else None
        out.impacts = record
        out.sound = shaking.synthesize_sound(
            record, shaking.container_material(spec),
            None if contents is None else shaking.MATERIALS[contents.material],
            sample_rate=SAMPLE_RATE, seed=seed, coupling=1.0 if contents is None else contents.coupling)
        robot.move_to_pose(np.asarray(grasp.position) + np.r_[0.0, 0.0, 0.005], grasp.orientation, speed=0.5)
    except GrasplingError as exc:
        out.failures.append(f"shaking: {type(exc).__name__}: {exc}")


def _histograms(features: list, n_words: int, seed: int, *, standardize: bool):
    """One histogram per object over a k-means codebook fitted on every object's features.

    ``features[j]`` is a list of (n, D) arrays of object ``j`` (views, grasps, shakes; empty
    when the sense was not acquired). With fewer distinct features than ``n_words`` the
    codebook has as many words as there are, and the remaining bins stay empty. Returns
    the histograms and the codebook (None when no object has the sense).
    """
    from graspling.perception.dictionary import KMeansCodebook

    pool = [f for parts in features for f in parts if len(f)]
    if not pool:
        return np.zeros((len(features), n_words)), None
    stacked = np.vstack(pool)
    n_fit = min(n_words, len(np.unique(stacked, axis=0)))
    book = KMeansCodebook(n_fit, random_state=seed, standardize=standardize).fit(stacked)
    return np.vstack([codebook_histogram(book, parts, n_words) for parts in features]), book


def codebook_histogram(book, parts: list, n_words: int) -> np.ndarray:
    """The histogram (length ``n_words``) of one object's feature arrays over ``book``
    (zeros without a codebook or features; bins past a smaller codebook stay empty)."""
    hist = np.zeros(n_words)
    if book is None:
        return hist
    for f in parts:
        if len(f):
            hist[:book.n_words] += book.transform(f)
    return hist


def sense_features(a: Acquired) -> dict[str, list]:
    """The feature arrays of each perceptual sense of one object, as the codebooks take them:
    the spin images of every view, the (a, b) fits of every taxel and grasp, the MFCC frames
    of the shake."""
    return {"visual": list(a.spin_images),
            "haptic": [a.haptic_features] if a.haptic_features is not None else [],
            "audio": [mfcc_frames(a.sound, SAMPLE_RATE)] if a.sound is not None else []}


def quantise(acquired: list[Acquired], cfg: AcquireConfig, seed: int) -> dict:
    """Codebooks over all objects, then one histogram per object and sense.

    One codebook class for every sense (:class:`graspling.perception.dictionary.KMeansCodebook`):
    spin images as they are (the visual-word dictionary), the haptic (a, b) fits and the
    MFCC frames standardised per dimension. Returns the histograms of the four senses,
    ``lexicon``, ``codebooks`` (sense -> codebook or None) and, for heard words, ``heard``.
    """
    senses = [sense_features(a) for a in acquired]
    out, books = {}, {}
    for sense, n_words, standardize in (("visual", cfg.visual_words, False),
                                        ("haptic", cfg.haptic_words, True),
                                        ("audio", cfg.audio_words, True)):
        out[sense], books[sense] = _histograms([f[sense] for f in senses], n_words, seed,
                                               standardize=standardize)
    out["codebooks"] = books
    if cfg.words_from == "speech":
        from .speech import heard_word_histograms

        heard = heard_word_histograms([a.words for a in acquired], seed,
                                      utterances_per_object=cfg.utterances_per_object,
                                      error_rate=cfg.speech_error_rate, sweeps=cfg.segmentation_sweeps,
                                      voting_threshold=cfg.voting_threshold)
        out["words"] = heard.histograms
        out["lexicon"] = list(heard.lexicon)
        out["heard"] = heard
        return out
    lexicon = sorted({w for a in acquired for w in a.words})
    words = np.zeros((len(acquired), len(lexicon)))
    for j, a in enumerate(acquired):
        for w in a.words:
            words[j, lexicon.index(w)] += 1
    out["words"] = words
    out["lexicon"] = lexicon
    return out


def select_specs(library, objects: str):
    """``objects`` is a count (spread over the categories) or comma-separated names."""
    if objects.isdigit():
        count = int(objects)
        if count < 1:
            raise InvalidInput("--objects must be at least 1")
        by_category = {c: library.of_category(c) for c in library.categories}
        chosen, i = [], 0
        while len(chosen) < min(count, len(library)):
            for c in library.categories:
                if i < len(by_category[c]) and len(chosen) < count:
                    chosen.append(by_category[c][i])
            i += 1
        return chosen
    names = [n.strip() for n in objects.split(",") if n.strip()]
    missing = [n for n in names if n not in library]
    if missing:
        raise InvalidInput(f"unknown object(s) {missing}; known: {[s.name for s in library]}")
    return [library[n] for n in names]



def acquire_in_new_world(library: str, name: str, cfg: AcquireConfig, seed: int) -> Acquired:
    """Acquire one object of ``library`` in a world of its own (one job of :func:`acquire_objects`).

    The world and the robot are made for this object and closed after it, so objects
    can be acquired in any order, in parallel, and each depends on its seed only.
    """
    from graspling.sim.objects import load_library
    from graspling.sim.robot import RobotConfig, SimulatedRobot
    from graspling.sim.world import TabletopWorld, WorldConfig

    spec = load_library(library)[name]
    with TabletopWorld(WorldConfig(seed=seed)) as world:
        robot = SimulatedRobot(world, config=RobotConfig(return_to_park=False))
        try:
            try:
                a = acquire_object(world, robot, spec, cfg, seed)
            except GrasplingError as exc:   # e.g. the object does not settle on the table
                a = Acquired(spec.name, spec.category, failures=[f"setup: {type(exc).__name__}: {exc}"],
                             words=teacher_words(spec, np.random.default_rng(seed)))
        finally:
            robot.close()
    log.info("%s: %d views, %s haptic, %s sound, failures %s", spec.name, len(a.spin_images),
             "no" if a.haptic_features is None else len(a.haptic_features),
             "no" if a.sound is None else "yes", a.failures)
    return a


def acquire_objects(library: str, specs, cfg: AcquireConfig, seed: int, *, jobs: int = 1,
                    scheduler: str | None = None, progress: bool = False) -> list[Acquired]:
    """Acquire every object of ``specs`` (object ``i`` with the ``i``-th child seed of ``seed``),
    on ``jobs`` local processes or a Dask scheduler (:mod:`graspling.evaluation.parallel`)."""
    from .parallel import child_seeds, run_jobs

    arguments = [(library, spec.name, cfg, object_seed)
                 for spec, object_seed in zip(specs, child_seeds(seed, len(specs)))]
    return run_jobs(acquire_in_new_world, arguments, jobs=jobs, scheduler=scheduler, progress=progress,
                    desc="acquire", unit="object")


def write_acquisition(out: Path, acquired: list[Acquired], specs, cfg: AcquireConfig, seed: int,
                      library: str, wall_time_s: float, *, hist: dict | None = None,
                      extra: dict | None = None) -> dict:
    """Write ``histograms.npz``, ``raw/``, ``objects.json``, the figures and ``summary.json``
    (quantising first unless ``hist``, what :func:`quantise` returned, is given; ``extra``
    goes into the summary); returns the summary."""
    hist = quantise(acquired, cfg, seed) if hist is None else hist
    categories = sorted({a.category for a in acquired})
    labels = np.array([categories.index(a.category) for a in acquired])
    np.savez_compressed(out / "histograms.npz", visual=hist["visual"], audio=hist["audio"],
                        haptic=hist["haptic"], words=hist["words"], labels=labels,
                        names=np.array([a.name for a in acquired]), lexicon=np.array(hist["lexicon"]),
                        categories=np.array(categories))
    figures = [_plot_tactile(out, acquired, specs), _plot_spectrogram(out, acquired, specs)]
    check = _categorise(hist, labels, len(categories), seed)
    _write_raw(out / "raw", acquired)
    objects = [{"name": a.name, "category": a.category, "softness": s.softness, "rattle": s.rattle,
                "material": (s.metadata or {}).get("material"),
                "views": len(a.spin_images), "grasps": len(a.tactile),
                "taxels_touched": len(a.series), "haptic_ab_mean": _touched_ab(a),
                "beads": a.n_beads,
                "impact_energy": None if a.impacts is None else a.impacts.energy(),
                "contents_impact_energy": None if a.impacts is None else a.impacts.energy(0) + a.impacts.energy(1),
                "sound_rms": None if a.sound is None else float(np.sqrt(np.mean(np.square(a.sound, dtype=np.float64)))),
                "impacts": None if a.impacts is None else int(a.impacts.impulses.size),
                "sound_s": None if a.sound is None else len(a.sound) / SAMPLE_RATE,
                "words": a.words, "failures": a.failures, "timings_s": a.timings}
               for a, s in zip(acquired, specs)]
    if "heard" in hist:
        for record, heard, segmented in zip(objects, hist["heard"].heard, hist["heard"].segmented):
            record["heard"] = list(heard)
            record["segmented"] = [list(w) for w in segmented]
    write_json(out / "objects.json", objects)
    summary = {**run_record("acquire", cfg, seed=seed, library=library),
               "n_objects": len(acquired), "categories": categories,
               "acquired": {m: int((hist[m].sum(axis=1) > 0).sum()) for m in ("visual", "haptic", "audio", "words")},
               "lexicon": hist["lexicon"], "mlda_check": check,
               "figures": [f.name for f in figures if f is not None],
               "wall_time_s": wall_time_s, **(extra or {})}
    write_json(out / "summary.json", summary)
    return summary


def _touched_ab(a: Acquired):
    """Mean (a, b) of Eq. 1 over the taxels the object touched (untouched ones are (0, 0))."""
    if a.haptic_features is None:
        return None
    touched = a.haptic_features[a.haptic_features[:, 0] > 0]
    return touched.mean(axis=0) if len(touched) else None


def _write_raw(folder, acquired) -> None:
    """Every object's raw signals: taxel loads per grasp, the shake's impulses and sound."""
    folder.mkdir(parents=True, exist_ok=True)
    for a in acquired:
        arrays = {}
        for g, series in enumerate(a.tactile):
            arrays[f"grasp{g}_times"] = series.times
            arrays[f"grasp{g}_taxel_loads"] = series.forces
        if a.tactile:
            arrays["taxel_names"] = np.array(a.tactile[0].layout.names)
        if a.impacts is not None:
            arrays.update(impact_times=a.impacts.times, impact_impulses=a.impacts.impulses,
                          impact_kinds=a.impacts.kinds, motor_speed=a.impacts.motor_speed)
        if a.sound is not None:
            arrays["sound"] = a.sound
            arrays["sample_rate"] = np.array(SAMPLE_RATE)
        if arrays:
            np.savez_compressed(folder / f"{a.name}.npz", **arrays)


def _categorise(hist: dict, labels: np.ndarray, k: int, seed: int) -> dict | None:
    from graspling.concepts import MLDA, categorization_accuracy

    names = ("visual", "audio", "haptic", "words")
    X = [hist[m] for m in names]
    if k < 2 or not (sum(x.sum(axis=1) for x in X) > 0).all():
        return None
    # a sense acquired for no object is left out (MLDA refuses an empty modality)
    keep = [i for i, x in enumerate(X) if x.any()]
    weights = (100, 100, 100, 20)
    model = MLDA(n_components=k, weights=tuple(weights[i] for i in keep), n_iter=200, random_state=seed,
                 modality_names=tuple(names[i] for i in keep)).fit([X[i] for i in keep])
    result = {"accuracy": categorization_accuracy(labels, model.labels_)}
    perceptual = [i for i in keep if i < 3]
    if perceptual and (sum(X[i].sum(axis=1) for i in perceptual) > 0).all():
        alone = MLDA(n_components=k, weights=tuple(weights[i] for i in perceptual), n_iter=200,
                     random_state=seed).fit([X[i] for i in perceptual])
        result["accuracy_without_words"] = categorization_accuracy(labels, alone.labels_)
    return result


def _plot_tactile(out, acquired, specs):
    """Series and fits of the softest object and of a typical hard one (median b)."""
    from graspling.perception.haptic import arctan_model

    plt = pyplot()
    picks = [(a, s) for a, s in zip(acquired, specs) if a.series and a.haptic_features is not None]
    if not picks:
        return None
    softest = max(picks, key=lambda p: p[1].softness)
    hard = sorted([p for p in picks if p[1].softness == 0.0 and p is not softest],
                  key=lambda p: float(np.median(p[0].haptic_features[:, 1])))
    chosen = [softest[0]] + ([hard[len(hard) // 2][0]] if hard else [])
    fig, axes = plt.subplots(1, len(chosen), figsize=(5.5 * len(chosen), 4), squeeze=False)
    for ax, a in zip(axes[0], chosen):
        first = [item for item in a.series if item[0].startswith("grasp 0 ")]
        for label, t, v, p in sorted(first, key=lambda item: -float(np.max(item[2])))[:6]:
            line, = ax.plot(t, v, lw=1, label=label.split(" ", 2)[2])
            tt = np.linspace(t[0], t[-1], 300)
            ax.plot(tt, arctan_model(tt, *p), "--", color=line.get_color(), lw=1)
        ab = _touched_ab(a)
        ax.set_title(f"{a.name} (softness {dict((x.name, x.softness) for x in specs)[a.name]}): "
                     f"first grasp, the 6 most loaded taxels (solid), Eq. 1 fits (dashed)\n"
                     f"mean over touched taxels of its {len(a.tactile)} grasps: a = {ab[0]:.2f}, "
                     f"b = {ab[1]:.1f} 1/s", fontsize=8)
        ax.set_xlabel("time since closing began (s)")
        ax.set_ylabel("taxel normal load (N)")
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    return save_figure(fig, out / "tactile_fit.png")


def _plot_spectrogram(out, acquired, specs):
    plt = pyplot()
    with_sound = [(a, s) for a, s in zip(acquired, specs) if a.sound is not None]
    if not with_sound:
        return None
    rattling = [p for p in with_sound if p[1].rattle] or with_sound
    quiet = [p for p in with_sound if not p[1].rattle]
    chosen = [rattling[0]] + ([quiet[0]] if quiet else [])
    fig, axes = plt.subplots(1, len(chosen), figsize=(5.5 * len(chosen) + 1, 4), squeeze=False,
                             layout="constrained")
    # one colour scale for both, so a quiet shake looks quiet
    peak = max(float(np.max(np.abs(a.sound))) for a, _ in chosen) or 1.0
    vmax = 20 * np.log10(peak ** 2 / SAMPLE_RATE * 512 + 1e-30)
    for ax, (a, s) in zip(axes[0], chosen):
        *_, image = ax.specgram(a.sound, NFFT=512, Fs=SAMPLE_RATE, noverlap=256, cmap="magma",
                                vmin=vmax - 90, vmax=vmax)
        energy = 0.0 if a.impacts is None else a.impacts.energy(0) + a.impacts.energy(1)
        rms = float(np.sqrt(np.mean(np.square(a.sound, dtype=np.float64))))
        ax.set_title(f"shake of {a.name} (contents: {s.rattle or 'none'}, {a.n_beads} beads)\n"
                     f"bead impact energy {energy:.1e} N$^2$s$^2$, sound rms {rms:.3f}", fontsize=8)
        ax.set_xlabel("time (s)")
        ax.set_ylabel("frequency (Hz)")
    fig.colorbar(image, ax=axes[0].tolist(), label="power (dB)")
    return save_figure(fig, out / "shake_spectrogram.png")
