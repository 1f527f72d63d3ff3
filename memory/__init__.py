r"""Memory: the Working Memory and the Perceptual Memory on LevelDB (plyvel).

Sect. 3 of the Naive Bayes paper keeps two memories in LevelDB: the *Working
Memory* (the live world model every module hands to the next, and the grasp
outcomes the execution manager writes) and the *Perceptual Memory* (the
visual-word dictionary, the key views of objects as histograms, and the category
models). Here both live in **one LevelDB database**, under the prefixes ``wm/``
and ``pm/``::

    from . import MemoryStore
    with MemoryStore("robot_memory") as store:
        store.perceptual.teach_view("mug", histogram, "mug_1_1", {"pose": T})
        store.working.put_object(3, {"label": "mug", "cloud": points})

Why one database rather than two under one folder: one LevelDB ``LOCK`` file
decides which process owns the robot's memory (no half-owned pair), one format
record guards both, and a write batch can touch both memories at once (e.g. a
taught view and the label of the tracked object it came from). The Perceptual
Memory is still a self-contained key range: it is exported, imported and counted
by a prefix scan, and clearing the world model is a range delete of ``wm/obj/``.

Key schema
----------
Names (categories, view ids, learner names, state fields) are UTF-8 without NUL
and end with a NUL (shown ``\0``) where more follows, so ``mug`` never matches the
prefix of ``mug2``; integers are 16-digit lower-case hex, so byte order is numeric
order. Every value is a record (:mod:`graspling.memory.records`) except where noted.

=================================================  ===========  ==================================
key                                                record       read by
=================================================  ===========  ==================================
``meta/format``                                    JSON text    opening (store format, min reader)
``pm/dict``                                        dictionary   ``load_dictionary()``
``pm/counters``                                    counters     ``counters()``
``pm/cat/<category>``                              category     ``category(c)``; scan ``pm/cat/``
``pm/view/<category>\0<view_id>``                  view         ``views(c)``: scan ``pm/view/<c>\0``
``pm/track/<track_id:016x>\0<category>\0<view>``   (empty)      ``views_of_track(t)``: index scan
``pm/model/<name>\0``                              model        a learner state's header
``pm/model/<name>\0<field>``                       model_field  one state field; scan for all
``pm/acq/run``                                     acquisition  ``acquisition()``: objects, config, seed
``pm/acq/obj/<index:016x>``                        acquired_object  ``acquired_objects()``: scan
``pm/acq/quant``                                   quantisation ``quantisation()``: codebooks, lexicon
``pm/acq/learned/<index:016x>``                    learned_object   ``learned_objects()``: scan
``wm/obj/<track_id:016x>``                         object       ``objects()``: scan ``wm/obj/``
``wm/grasp/<time_ns:016x>``                        grasp        ``grasp_trials(since, until)``
=================================================  ===========  ==================================

Atomicity and durability
------------------------
Every write method is one LevelDB write batch: :meth:`PerceptualMemory.teach_view`
stores the view, its track index entry, the category record (``n_views``, model
fields) and the counters together, so a killed process leaves all of it or none.
Teaching, corrections, grasp outcomes and learner saves are synced to disk before
they return (``sync=True``); ``store.bulk()`` groups many writes into one unsynced
batch for bulk loads. Writers in one process are serialised by one lock, readers
are not blocked; ``snapshot()`` gives one consistent version for a recognition.
Using a closed store raises :class:`~graspling.errors.StoreClosed`; a store held by
another process :class:`~graspling.errors.StoreLocked`; a newer incompatible
store :class:`~graspling.errors.SchemaMismatch`; a truncated, garbled or
newer-schema value :class:`~graspling.errors.CorruptRecord` naming its key.

Learner persistence interface
-----------------------------
A learner (``concepts``) persists as a *state*: a mapping of field name to numpy
array, int, float, str, bool, None, list or nested mapping, plus an integer state
schema that the learner bumps when its layout changes. ``concepts``'
``IncrementalNaiveBayes.save(memory)`` / ``IncrementalNaiveBayes.load(memory)`` are
written this way (``tests/memory/test_learner_persistence.py`` restarts the
process between them and gets every prediction back bit for bit)::

    def save(self, memory: PerceptualMemory, name: str = "naive_bayes") -> None:
        memory.save_model(name, self.get_state(), schema=STATE_SCHEMA)

    @classmethod
    def load(cls, memory: PerceptualMemory, name: str = "naive_bayes"):
        return cls.from_state(memory.load_model(name, schema=STATE_SCHEMA))

* ``save_model(name, state, schema=1, sync=True)`` writes the header and one
  record per field in one batch, dropping fields of the previous save;
* ``load_model(name, schema=None) -> dict`` reads them from one snapshot; arrays
  come back with their dtype and shape, so predictions are bit-for-bit the same;
  raises ``MissingRecord`` (never saved) or ``SchemaMismatch`` (saved newer);
* ``list_models() -> {name: schema}``, ``model_schema(name)``, ``delete_model(name)``;
* ``teach_view(..., model_update={...}, learner=(name, state))`` stores the view,
  merges ``model_update`` (finite counts, e.g. the category's Naive Bayes word
  counts of Eq. 4) into the category model and saves the learner state, all in the
  teach's one synced batch; ``category_models()`` reads every category model by
  one prefix scan;
* the visual-word dictionary: ``save_dictionary(centers, params)`` /
  ``load_dictionary() -> Dictionary(centers, params, time_ns)``.

Acquisition
-----------
A multimodal acquisition (``graspling acquire --memory DIR``) keeps its run in the
Perceptual Memory so that a killed run resumes object by object:
``begin_acquisition(run)`` records the run (its ``objects`` in order, configuration,
seed) or checks that the stored one is the same (:class:`~graspling.errors.AcquisitionMismatch`
naming every field that differs); ``store_acquired(index, record)`` stores one object's
features and raw signals in one synced batch; ``store_quantisation(record)`` the
codebooks of the complete set; ``store_learned(index, record, learner=(name, state))``
one object's histograms and the online learner's state after learning it, in one
synced batch, strictly in order; ``acquired_objects()`` / ``learned_objects()`` read
them back by index.

Working Memory
--------------
``store.working``: ``put_object(track_id, record)`` (a mapping or a dataclass such
as ``perception.types.OrientedBox``, stored field by field; not synced by default,
it is the live world model), ``update_object(track_id, fields)`` (e.g. the
recognised label), ``get_object``, ``objects() -> {track_id: record}``,
``remove_object``, ``clear_objects``; ``record_grasp(trial)`` (must hold
``success``; synced; keyed by a strictly increasing time stamp) and
``grasp_trials(since_ns, until_ns)``; ``snapshot()``.

Examples
--------
>>> import tempfile, numpy as np
>>> with tempfile.TemporaryDirectory() as folder, MemoryStore(folder) as store:
...     pm = store.perceptual
...     pm.teach_view("bowl", np.arange(90.0), "bowl_1", {"instance": "bowl_1"},
...                   model_update={"word_counts": np.arange(90.0)}, track_id=4)
...     [v.view_id for v in pm.views("bowl")], pm.counters()["views"]
1
(['bowl_1'], 1)
"""

from .perceptual import Category, Dictionary, PerceptualMemory, PerceptualSnapshot, View
from .records import RECORD_SCHEMAS, decode, encode
from .store import STORE_FORMAT, MemoryStore
from .working import WorkingMemory, WorkingSnapshot

__all__ = [
    "MemoryStore", "PerceptualMemory", "PerceptualSnapshot", "WorkingMemory",
    "WorkingSnapshot", "View", "Category", "Dictionary", "encode", "decode",
    "RECORD_SCHEMAS", "STORE_FORMAT",
]
