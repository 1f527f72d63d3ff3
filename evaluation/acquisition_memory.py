"""The concept memory of a multimodal acquisition: resumable object by object (``acquire --memory``).

``graspling acquire`` looks at, grasps and shakes each object
(:mod:`graspling.evaluation.acquisition`), quantises every sense over codebooks
fitted on the whole set, and an online MLDA (Sect. 4.2 of the online MLDA paper)
learns the objects one by one. :func:`run_acquisition` does these three stages
with or without a Perceptual Memory; with one, every step that took time is in
the memory before the next begins, so a killed run started again resumes where it
stopped and ends with the results of an uninterrupted run of the same seed:

1. **Acquired** (per object, one synced batch, as soon as the object is done): its
   every modality as the robot sensed it, before any codebook: the spin images of
   each view, the (a, b) fit of every taxel and grasp with the taxel loads they
   came from, the shake's contact impulses and sound, the teacher's words, the
   failures, and the name of the raw-signal file those signals are written to
   (``raw/<name>.npz`` of the output folder). An object stored is never acquired
   again; the others are acquired with their own seed (the ``i``-th child of the
   run's), so the order in which they are done does not matter.
2. **Quantised** (once the set is complete, one synced batch): the three codebooks
   and the lexicon, and every object's histograms. Codebooks need every object's
   features (``quantise``), so they cannot exist while objects are still being
   acquired: this is why the objects are stored raw in step 1 and not as
   histograms, and why the online learner starts only here.
3. **Learned** (per object, in acquisition order, one synced batch each): the
   object's four histograms as the learner took them, its theta (Eq. 11), and the
   online learner's state after learning it. Object ``i`` is learned by a learner
   restored from the state after object ``i - 1`` with the generator seeded by
   ``(seed, i)``; an uninterrupted run goes through the same restore, so a resumed
   run's model is bit for bit the uninterrupted one's.

The memory holds one run: its object names, configuration, seed and library are
recorded first and a memory holding another run is refused
(:class:`~graspling.errors.AcquisitionMismatch`, naming what differs).
:func:`recognise_object` reads the codebooks and the learner back from the memory
to recognise an object the set did not include.
"""

from __future__ import annotations

import logging
from collections import Counter
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
from graspling.errors import CorruptRecord, InvalidInput, MissingRecord

from .acquisition import (
    SAMPLE_RATE,
    Acquired,
    AcquireConfig,
    acquire_in_new_world,
    codebook_histogram,
    quantise,
    sense_features,
)
from .parallel import child_seeds, run_jobs

log = logging.getLogger(__name__)

MODALITIES = ("visual", "audio", "haptic", "words")
#: tokens per object of each modality (the words a fifth of a sense, as in the batch MLDA check)
WEIGHTS = (100, 100, 100, 20)
LEARNER = "acquisition-online-mlda"
LEARNER_SCHEMA = 1
RECORD_VERSION = 1
#: the word threshold A: a recalled word is said when at least this share of the most probable one's
WORD_THRESHOLD = 0.5


# -- one object as a record ---------------------------------------------------------
def object_record(a: Acquired, object_seed: int) -> dict[str, Any]:
    """Everything acquired of one object, before quantisation, as a storable mapping."""
    layout = a.tactile[0].layout if a.tactile else None
    names = layout.names if layout is not None else []
    series = []
    for label, _, _, params in a.series:
        _, grasp, taxel = label.split(" ", 2)
        series.append([int(grasp), names.index(taxel), np.asarray(params, dtype=np.float64)])
    impacts = None if a.impacts is None else {
        "times": a.impacts.times, "impulses": a.impacts.impulses, "kinds": a.impacts.kinds,
        "step_times": a.impacts.step_times, "motor_speed": a.impacts.motor_speed,
        "time_step": float(a.impacts.time_step)}
    return {"version": RECORD_VERSION, "name": a.name, "category": a.category,
            "seed": int(object_seed), "words": list(a.words),
            "spin_images": [np.asarray(s) for s in a.spin_images],
            "haptic_features": a.haptic_features,
            "tactile": [{"times": t.times, "forces": t.forces} for t in a.tactile],
            "taxel_layout": None if layout is None else {
                "finger": layout.finger, "phalanx": list(layout.phalanx), "centres": layout.centres,
                "grid": list(layout.grid), "sizes": layout.sizes},
            "series": series, "sound": a.sound, "sample_rate": SAMPLE_RATE, "impacts": impacts,
            "n_beads": int(a.n_beads), "failures": list(a.failures), "timings": dict(a.timings),
            "raw_file": f"raw/{a.name}.npz"}


def _tuples(value):
    """Lists back to tuples (msgpack stores a tuple as a list), arrays left as they are."""
    if isinstance(value, list):
        return tuple(_tuples(v) for v in value)
    if isinstance(value, dict):
        return {k: _tuples(v) for k, v in value.items()}
    return value


def acquired_from_record(record: dict[str, Any], index: int) -> Acquired:
    """The :class:`Acquired` of a stored :func:`object_record` (``index`` names it in errors).

    Raises
    ------
    CorruptRecord
        The record lacks a field, has another version or does not fit together.
    """
    from graspling.sim.shake import Impacts
    from graspling.sim.tactile import TactileSeries, TaxelLayout

    where = f"acquired object record 'pm/acq/obj/{index:016x}'"
    try:
        if record["version"] != RECORD_VERSION:
            raise CorruptRecord(f"{where} has version {record['version']}; this Graspling reads "
                                f"version {RECORD_VERSION}")
        layout = None
        if record["taxel_layout"] is not None:
            lay = record["taxel_layout"]
            layout = TaxelLayout(np.asarray(lay["finger"]), tuple(lay["phalanx"]),
                                 np.asarray(lay["centres"]), tuple(lay["grid"]), _tuples(lay["sizes"]))
        tactile = [TactileSeries(t["times"], t["forces"], layout) for t in record["tactile"]]
        names = layout.names if layout is not None else []
        series = [(f"grasp {g} {names[i]}", tactile[g].times, tactile[g].forces[:, i], params)
                  for g, i, params in record["series"]]
        imp = record["impacts"]
        impacts = None if imp is None else Impacts(imp["times"], imp["impulses"], imp["kinds"],
                                                   imp["step_times"], imp["motor_speed"],
                                                   float(imp["time_step"]))
        return Acquired(record["name"], record["category"], spin_images=list(record["spin_images"]),
                        haptic_features=record["haptic_features"], series=series, tactile=tactile,
                        sound=record["sound"], impacts=impacts, n_beads=int(record["n_beads"]),
                        words=tuple(record["words"]), failures=list(record["failures"]),
                        timings=dict(record["timings"]))
    except KeyError as exc:
        raise CorruptRecord(f"{where} lacks the field {exc.args[0]!r}") from None
    except (IndexError, TypeError, ValueError) as exc:
        raise CorruptRecord(f"{where} does not fit together: {type(exc).__name__}: {exc}") from None


# -- the run --------------------------------------------------------------------------
def run_description(library: str, specs, cfg: AcquireConfig, seed: int) -> dict[str, Any]:
    """What makes two acquisitions the same run: the objects in order, library, config, seed."""
    return {"objects": [s.name for s in specs], "library": str(library), "seed": int(seed),
            "config": cfg.to_dict(), "learner": LEARNER, "learner_schema": LEARNER_SCHEMA}


@dataclass
class AcquisitionResult:
    """An acquisition's objects, histograms and online learner.

    ``histograms`` is what :func:`~graspling.evaluation.acquisition.quantise` returns;
    ``learner`` the online MLDA after the last object, ``thetas`` each object's theta
    when it was learned (Eq. 11); ``from_memory`` how much the memory held at the start
    (objects acquired, quantised or not, objects learned).
    """

    acquired: list[Acquired]
    histograms: dict[str, Any]
    learner: Any
    thetas: np.ndarray
    from_memory: dict[str, Any] = field(default_factory=dict)

    def online_check(self) -> dict[str, Any] | None:
        """Categorisation accuracy of the online learner: of each object's category when it
        was learned, and of the final model over the whole set."""
        from graspling.concepts import categorization_accuracy

        labels = [a.category for a in self.acquired]
        if len(set(labels)) < 2:
            return None
        final = self.learner.predict([self.histograms[m] for m in MODALITIES])
        return {"accuracy_when_learned": categorization_accuracy(labels, np.argmax(self.thetas, axis=1)),
                "accuracy_final": categorization_accuracy(labels, final),
                "objects_learned": int(self.learner.n_objects_seen_),
                "forgetting_factor": float(self.learner.forgetting_factor)}


def write_online_model(path, result: AcquisitionResult) -> None:
    """``online_mlda.npz``: each object's theta when it was learned, the final counts (the
    model) and the object names, in acquisition order."""
    np.savez_compressed(path, theta=result.thetas, n_wk=result.learner.n_wk_,
                        n_mk=result.learner.n_mk_, names=np.array([a.name for a in result.acquired]),
                        modalities=np.array(MODALITIES))


def online_learner(cfg: AcquireConfig, n_categories: int, rng: np.random.Generator):
    """The online MLDA of an acquisition, drawing from ``rng``."""
    from graspling.concepts import OnlineMLDA

    return OnlineMLDA(n_components=n_categories, weights=WEIGHTS, n_iter=cfg.online_iter,
                      forgetting_factor=cfg.forgetting_factor, modality_names=MODALITIES,
                      random_state=rng)


def learn_object(state: dict | None, x: list, cfg: AcquireConfig, n_categories: int, seed: int,
                 index: int):
    """Object ``index`` learned by the learner of ``state`` (a fresh one for the first), with the
    generator of ``(seed, index)``; returns the learner after it."""
    model = online_learner(cfg, n_categories, np.random.default_rng([int(seed), int(index)]))
    if state is not None:
        model.set_state(state)
    return model.partial_fit(x)


def _quantisation_record(hist: dict) -> dict:
    heard = hist.get("heard")
    return {"version": RECORD_VERSION,
            "histograms": {m: hist[m] for m in MODALITIES}, "lexicon": list(hist["lexicon"]),
            "codebooks": {s: None if b is None else b.get_state() for s, b in hist["codebooks"].items()},
            "heard": None if heard is None else {"heard": heard.heard, "segmented": heard.segmented}}


def _histograms_from(record: dict, n_objects: int) -> dict:
    from graspling.perception.dictionary import KMeansCodebook

    from .speech import HeardWords

    where = "quantisation record 'pm/acq/quant'"
    try:
        hist = {m: record["histograms"][m] for m in MODALITIES}
        hist["lexicon"] = list(record["lexicon"])
        hist["codebooks"] = {s: None if b is None else KMeansCodebook.from_state(b)
                             for s, b in record["codebooks"].items()}
        if record["heard"] is not None:
            hist["heard"] = HeardWords(hist["words"], tuple(hist["lexicon"]),
                                       _tuples(record["heard"]["heard"]),
                                       _tuples(record["heard"]["segmented"]))
    except KeyError as exc:
        raise CorruptRecord(f"{where} lacks the field {exc.args[0]!r}") from None
    if any(hist[m].shape[0] != n_objects for m in MODALITIES):
        raise CorruptRecord(f"{where} holds histograms of another number of objects than the "
                            f"run's {n_objects}")
    return hist


def run_acquisition(library: str, specs, cfg: AcquireConfig, seed: int, *, memory=None, jobs: int = 1,
                    scheduler: str | None = None, progress: bool = False,
                    on_step: Callable[[str, int, str], None] | None = None) -> AcquisitionResult:
    """Acquire, quantise and learn online every object of ``specs``; through ``memory`` (a
    :class:`graspling.memory.PerceptualMemory`) when given, resuming what it holds.

    Object ``i`` is acquired with the ``i``-th child seed of ``seed`` on ``jobs`` local
    processes or a Dask scheduler; ``on_step(stage, index, name)`` is called after each
    object is acquired (``"acquired"``) and learned (``"learned"``), after it is synced
    when there is a memory.

    Raises
    ------
    AcquisitionMismatch
        ``memory`` holds another run (other objects, configuration, seed or library).
    CorruptRecord
        A stored record cannot be read back; the message names its key.
    """
    specs = list(specs)
    if not specs:
        raise InvalidInput("an acquisition needs at least one object")
    names = [s.name for s in specs]
    seeds = child_seeds(seed, len(specs))
    acquired: list[Acquired | None] = [None] * len(specs)
    from_memory: dict[str, Any] = {"acquired": 0, "quantised": False, "learned": 0}
    if memory is not None:
        memory.begin_acquisition(run_description(library, specs, cfg, seed))
        for i, record in sorted(memory.acquired_objects().items()):
            acquired[i] = acquired_from_record(record, i)
        from_memory["acquired"] = sum(a is not None for a in acquired)
        if from_memory["acquired"]:
            log.info("resuming the acquisition: %d of %d objects are in the memory",
                     from_memory["acquired"], len(specs))
    missing = [i for i, a in enumerate(acquired) if a is None]

    def stored(j: int, a: Acquired) -> None:
        i = missing[j]
        acquired[i] = a
        if memory is not None:
            memory.store_acquired(i, object_record(a, seeds[i]))
        if on_step is not None:
            on_step("acquired", i, a.name)

    run_jobs(acquire_in_new_world, [(library, names[i], cfg, seeds[i]) for i in missing], jobs=jobs,
             scheduler=scheduler, progress=progress, desc="acquire", unit="object", on_result=stored)

    record = memory.quantisation() if memory is not None else None
    if record is None:
        hist = quantise(acquired, cfg, seed)
        if memory is not None:
            memory.store_quantisation(_quantisation_record(hist))
    else:
        hist = _histograms_from(record, len(specs))
        from_memory["quantised"] = True

    X = [hist[m] for m in MODALITIES]
    k = len({s.category for s in specs})
    state, thetas = None, []
    if memory is not None:
        learned = memory.learned_objects()
        if sorted(learned) != list(range(len(learned))):
            raise CorruptRecord(f"the memory's learned objects {sorted(learned)} are not 0..{len(learned) - 1}")
        if learned:
            state = memory.load_model(LEARNER, schema=LEARNER_SCHEMA)
            seen = json_params(state).get("n_objects_seen")
            if seen != len(learned):
                raise CorruptRecord(f"learner state {LEARNER!r} has learned {seen} objects, the memory "
                                    f"holds {len(learned)} learned objects")
            thetas = [np.asarray(learned[i]["theta"]) for i in range(len(learned))]
        from_memory["learned"] = len(learned)
    model = None
    for i in range(len(thetas), len(specs)):
        x = [h[i:i + 1] for h in X]
        model = learn_object(state, x, cfg, k, seed, i)
        state = model.get_state()
        theta = model.theta_[-1].copy()
        thetas.append(theta)
        if memory is not None:
            memory.store_learned(i, {"name": names[i], "category": specs[i].category,
                                     **{m: x[j][0] for j, m in enumerate(MODALITIES)}, "theta": theta},
                                 learner=(LEARNER, state, LEARNER_SCHEMA))
        if on_step is not None:
            on_step("learned", i, names[i])
    # the model after the last object, restored as a later recognition restores it
    final = online_learner(cfg, k, np.random.default_rng([int(seed), len(specs)])).set_state(state)
    return AcquisitionResult(acquired=acquired, histograms=hist, learner=final,
                             thetas=np.vstack(thetas), from_memory=from_memory)


def json_params(state: dict) -> dict:
    """The JSON metadata entry of an MLDA state (``params``, with ``n_objects_seen``)."""
    import json

    try:
        return json.loads(bytes(np.asarray(state["params"], dtype=np.uint8)).decode("utf-8"))
    except (KeyError, ValueError, UnicodeDecodeError) as exc:
        raise CorruptRecord(f"learner state {LEARNER!r} has no readable 'params' entry: {exc}") from None


# -- recognising a new object from the memory -------------------------------------------
@dataclass(frozen=True)
class Recognition:
    """What the memory's model makes of a new object.

    ``category`` is the category most of the learned objects of its most probable
    component belonged to (None when no learned object fell there), ``theta`` its
    category proportions (Eq. 13), ``words`` the lexicon words recalled from its senses
    (Eq. 14) at least half as probable as the most probable one.
    """

    name: str
    category: str | None
    component: int
    theta: np.ndarray
    words: tuple[str, ...]


def recognise_object(memory, a: Acquired) -> Recognition:
    """Recognise an object that was not in the set from its senses, with the codebooks and the
    online learner read from ``memory``; its words are left out and recalled.

    Raises
    ------
    MissingRecord
        The memory holds no complete acquisition (run ``acquire --memory`` to the end).
    MissingModality
        The object has none of the three senses.
    """
    run = memory.acquisition()
    record = memory.quantisation()
    learned = memory.learned_objects()
    if run is None or record is None or len(learned) != len(run["objects"]):
        raise MissingRecord(f"the memory holds no complete acquisition "
                            f"({0 if run is None else len(learned)} of "
                            f"{0 if run is None else len(run['objects'])} objects learned); "
                            "run acquire --memory to the end first")
    hist = _histograms_from(record, len(run["objects"]))
    cfg = AcquireConfig.from_dict(run["config"])
    state = memory.load_model(LEARNER, schema=LEARNER_SCHEMA)
    k = int(np.asarray(state["n_wk"]).shape[1])
    model = online_learner(cfg, k, np.random.default_rng([int(run["seed"]), len(learned), 1])).set_state(state)
    senses = sense_features(a)
    x = [codebook_histogram(hist["codebooks"].get(m), senses[m], hist[m].shape[1])[None, :]
         if m != "words" else np.zeros((1, hist["words"].shape[1])) for m in MODALITIES]
    theta = model.transform(x, ignore=["words"])[0]
    component = int(np.argmax(theta))
    members = Counter(learned[i]["category"] for i in learned
                      if int(np.argmax(learned[i]["theta"])) == component)
    category = min(members, key=lambda c: (-members[c], c)) if members else None
    words: tuple[str, ...] = ()
    if model.observed_modalities_[MODALITIES.index("words")] and hist["lexicon"]:
        p = model.recall(x, "words")[0]
        order = np.argsort(-p, kind="stable")
        words = tuple(hist["lexicon"][j] for j in order if p[j] >= WORD_THRESHOLD * p[order[0]])
    return Recognition(a.name, category, component, theta, words)
