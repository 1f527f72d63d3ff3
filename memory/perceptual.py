"""The Perceptual Memory: visual-word dictionary, key views, category models, learners.

Sect. 3 of the Naive Bayes paper: "A visual words dictionary, object
representation data and object category knowledge are stored into the
Perceptual Memory." Every write here is one LevelDB write batch; the key layout
is documented in :mod:`graspling.memory`.
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import datetime as _dt
import math
import os
import time
import zlib
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import msgpack
import numpy as np
from graspling import __version__
from graspling.errors import (
    AcquisitionMismatch,
    CorruptRecord,
    InvalidInput,
    MemoryStoreError,
    MissingRecord,
    SchemaMismatch,
    UnknownCategory,
)

from . import keys as K
from .db import STORE_FORMAT, Reader, Transaction
from .records import check_storable, decode, encode, key_text

EXPORT_FORMAT = "graspling-perceptual-memory"
EXPORT_VERSION = 1
COUNTER_NAMES = ("views", "categories", "teaches", "corrections")


@dataclasses.dataclass(frozen=True)
class View:
    """A key view of an object as stored: its bag-of-words histogram and metadata."""

    category: str
    view_id: str
    histogram: np.ndarray
    metadata: dict[str, Any]
    track_id: int | None
    correction: bool
    time_ns: int


@dataclasses.dataclass(frozen=True)
class Category:
    """A category: its number of stored views and its category model fields."""

    name: str
    n_views: int
    model: dict[str, Any]


@dataclasses.dataclass(frozen=True)
class Dictionary:
    """The visual-word dictionary: cluster centres (one word a row) and parameters."""

    centers: np.ndarray
    params: dict[str, Any]
    time_ns: int


# -- validation at the public edge ---------------------------------------------------
def _check_mapping(what: str, value: object, *, finite: bool) -> dict[str, Any]:
    if value is None:
        return {}
    if type(value) is not dict and dataclasses.is_dataclass(value) and \
            not isinstance(value, type):
        value = {f.name: getattr(value, f.name) for f in dataclasses.fields(value)}
    if type(value) is not dict and not isinstance(value, Mapping):
        raise InvalidInput(f"{what} must be a mapping, got {type(value).__name__}")
    out = dict(value)
    for name, item in out.items():
        if type(name) is not str and not isinstance(name, str):
            raise InvalidInput(f"{what} keys must be strings, got {name!r}")
        if finite:
            if type(item) is np.ndarray:  # the common case, without building a message
                if item.dtype.kind in "fc" and not np.isfinite(item).all():
                    raise InvalidInput(f"{what}[{name!r}] contains NaN or infinite values; "
                                       "counts must be finite")
            elif not (type(item) is int or type(item) is str or item is None):
                _check_finite(f"{what}[{name!r}]", item)
    return out


def _check_finite(what: str, value: object) -> None:
    """Counts and statistics: refuse NaN and infinities (also inside arrays and lists)."""
    kind = type(value)
    if kind is np.ndarray:
        if value.dtype.kind in "fc" and not np.isfinite(value).all():
            raise InvalidInput(f"{what} contains NaN or infinite values; counts must be finite")
    elif kind is int or kind is str or kind is bool or value is None:
        return
    elif isinstance(value, (float, np.floating)):
        if not math.isfinite(value):
            raise InvalidInput(f"{what} is {value}; counts must be finite numbers")
    elif isinstance(value, np.ndarray):
        _check_finite(what, np.asarray(value))
    elif isinstance(value, (list, tuple)):
        for i, item in enumerate(value):
            _check_finite(f"{what}[{i}]", item)
    elif isinstance(value, Mapping):
        for name, item in value.items():
            _check_finite(f"{what}[{name!r}]", item)


def _check_histogram(histogram: object) -> np.ndarray:
    if type(histogram) is np.ndarray:
        h = histogram
    else:
        if isinstance(histogram, (str, bytes)) or histogram is None:
            raise InvalidInput(f"histogram must be a 1-D array of counts, got "
                               f"{type(histogram).__name__}")
        try:
            h = np.asarray(histogram)
        except (TypeError, ValueError) as exc:
            raise InvalidInput(f"histogram cannot be read as an array: {exc}") from exc
    kind = h.dtype.kind
    if kind not in "biuf":
        raise InvalidInput(f"histogram must be numeric, got dtype {h.dtype}")
    if h.ndim != 1 or h.size == 0:
        raise InvalidInput(f"histogram must be a non-empty 1-D array, got shape {h.shape}")
    if kind == "b":
        return h
    # Two reductions instead of two elementwise passes: the minimum is NaN when any
    # entry is NaN (and fails ``>= 0``), the maximum is inf when any entry is +inf.
    lo = h.min()
    if not lo >= 0:
        if kind == "f" and not np.isfinite(h).all():
            raise InvalidInput("histogram contains NaN or infinite values; counts must be finite")
        raise InvalidInput("histogram has negative entries; counts must be >= 0")
    if kind == "f" and h.max() == math.inf:
        raise InvalidInput("histogram contains NaN or infinite values; counts must be finite")
    return h


def _differences(stored: Any, asked: Any, where: str = "") -> list[str]:
    """Where two decoded records differ, as ``"field: stored X, asked Y"`` lines."""
    if isinstance(stored, dict) and isinstance(asked, dict):
        out = []
        for name in sorted(set(stored) | set(asked)):
            path = f"{where}.{name}" if where else name
            if name not in stored:
                out.append(f"{path}: not in the stored run, asked {asked[name]!r}")
            elif name not in asked:
                out.append(f"{path}: stored {stored[name]!r}, not in the asked run")
            else:
                out.extend(_differences(stored[name], asked[name], path))
        return out
    if isinstance(stored, np.ndarray) or isinstance(asked, np.ndarray):
        same = isinstance(stored, np.ndarray) and isinstance(asked, np.ndarray) and \
            stored.dtype == asked.dtype and np.array_equal(stored, asked)
    else:
        same = type(stored) is type(asked) and stored == asked
    if same:
        return []
    if isinstance(stored, list) and isinstance(asked, list) and len(stored) == len(asked):
        return [f"{where}[{i}]: stored {a!r}, asked {b!r}"
                for i, (a, b) in enumerate(zip(stored, asked)) if _differences(a, b)] or \
            [f"{where}: stored {stored!r}, asked {asked!r}"]
    return [f"{where}: stored {stored!r}, asked {asked!r}"]


def _field(payload: dict[str, Any], name: str, key: bytes) -> Any:
    try:
        return payload[name]
    except KeyError:
        raise CorruptRecord(f"record {key_text(key)} lacks the field {name!r}") from None


class PerceptualReads:
    """The read side of the Perceptual Memory, on the live store or on a snapshot."""

    def __init__(self, reader_source) -> None:
        self._reader_source = reader_source

    def _r(self) -> Reader:
        return self._reader_source()

    # -- views -------------------------------------------------------------------
    @staticmethod
    def _view(key: bytes, raw: bytes) -> View:
        p = decode(raw, key, expect="view")[2]
        try:
            fields = {"category": p["category"], "view_id": p["view_id"],
                      "histogram": p["histogram"], "metadata": p["metadata"],
                      "track_id": p.get("track_id"),
                      "correction": bool(p.get("correction", False)),
                      "time_ns": int(p.get("time_ns", 0))}
        except KeyError as exc:
            raise CorruptRecord(f"record {key_text(key)} lacks the field {exc.args[0]!r}") from None
        # Filling the instance dict skips the frozen dataclass's per-field
        # object.__setattr__ (views are read by the thousand); View has no __post_init__.
        view = object.__new__(View)
        view.__dict__.update(fields)
        return view

    def views(self, category: str | None = None) -> list[View]:
        """The stored key views, of one category or of all, in key order.

        Raises
        ------
        UnknownCategory
            ``category`` is given and not known.
        """
        r = self._r()
        if category is None:
            return [self._view(k, v) for k, v in r.scan(K.VIEW)]
        cat = K.name_bytes("category", category)
        rows = r.scan(K.view_prefix(cat))
        if not rows and r.get(K.category_key(cat)) is None:
            raise UnknownCategory(f"unknown category {category!r}; known: {self.categories()}")
        return [self._view(k, v) for k, v in rows]

    def view(self, category: str, view_id: str) -> View:
        """One view by category and view id (:class:`MissingRecord` when absent)."""
        key = K.view_key(K.name_bytes("category", category), K.name_bytes("view_id", view_id))
        raw = self._r().get(key)
        if raw is None:
            raise MissingRecord(f"no view {view_id!r} of category {category!r}")
        return self._view(key, raw)

    def views_of_track(self, track_id: int) -> list[View]:
        """Every view taught from one tracked object (any category), in key order."""
        prefix = K.track_prefix(K.check_uint("track_id", track_id))
        r = self._r()
        out = []
        for index_key in r.keys(prefix):
            view_key = K.VIEW + index_key[len(prefix):]
            raw = r.get(view_key)
            if raw is None:
                raise CorruptRecord(f"track index {key_text(index_key)} points to the "
                                    f"missing view {key_text(view_key)}")
            out.append(self._view(view_key, raw))
        return out

    # -- categories and counters ---------------------------------------------------
    def categories(self) -> list[str]:
        """Names of the known categories, sorted by their UTF-8 bytes."""
        n = len(K.CATEGORY)
        return [k[n:].decode("utf-8") for k in self._r().keys(K.CATEGORY)]

    @staticmethod
    def _category(key: bytes, raw: bytes) -> Category:
        p = decode(raw, key, expect="category")[2]
        return Category(name=_field(p, "name", key), n_views=int(_field(p, "n_views", key)),
                        model=_field(p, "model", key))

    def category(self, name: str) -> Category:
        """One category with its model (:class:`UnknownCategory` when not known)."""
        key = K.category_key(K.name_bytes("category", name))
        raw = self._r().get(key)
        if raw is None:
            raise UnknownCategory(f"unknown category {name!r}; known: {self.categories()}")
        return self._category(key, raw)

    def category_models(self) -> dict[str, Category]:
        """Every category by name (one prefix scan)."""
        return {c.name: c for c in (self._category(k, v) for k, v in self._r().scan(K.CATEGORY))}

    def counters(self) -> dict[str, int]:
        """``views`` stored, ``categories`` known, ``teaches`` and ``corrections`` done."""
        raw = self._r().get(K.COUNTERS)
        if raw is None:
            return dict.fromkeys(COUNTER_NAMES, 0)
        p = decode(raw, K.COUNTERS, expect="counters")[2]
        return {name: int(p.get(name, 0)) for name in COUNTER_NAMES}

    def count(self, category: str | None = None) -> int:
        """Number of stored views, of one category or in all."""
        if category is None:
            return self.counters()["views"]
        return self.category(category).n_views

    # -- learners ----------------------------------------------------------------
    def list_models(self) -> dict[str, int]:
        """Saved learner states: name -> the learner's state schema."""
        r = self._r()
        out = {}
        for key, raw in r.scan(K.MODEL):
            if key.endswith(K.SEP):  # only headers end in the separator
                p = decode(raw, key, expect="model")[2]
                out[_field(p, "name", key)] = int(_field(p, "schema", key))
        return out

    def load_model(self, name: str, schema: int | None = None) -> dict[str, Any]:
        """A learner's state as it was saved by :meth:`PerceptualMemory.save_model`.

        Parameters
        ----------
        name : str
            The learner's name.
        schema : int, optional
            The newest state schema the caller understands; a state saved with a
            newer one raises :class:`SchemaMismatch`.

        Raises
        ------
        MissingRecord
            No learner of that name was saved.
        SchemaMismatch
            The state was saved with a schema newer than ``schema``.
        CorruptRecord
            A part of the state is missing or cannot be decoded.
        """
        prefix = K.model_prefix(K.name_bytes("model name", name))
        rows = self._r().scan(prefix)
        if not rows or rows[0][0] != prefix:
            raise MissingRecord(f"no saved learner state named {name!r}; saved: "
                                f"{sorted(self.list_models())}")
        header = decode(rows[0][1], prefix, expect="model")[2]
        stored = int(_field(header, "schema", prefix))
        if schema is not None and stored > schema:
            raise SchemaMismatch(f"learner state {name!r} was saved with schema {stored}; "
                                 f"the caller reads up to schema {schema}")
        values = {}
        n = len(prefix)
        for key, raw in rows[1:]:
            values[key[n:].decode("utf-8")] = _field(decode(raw, key, "model_field")[2],
                                                      "value", key)
        fields = _field(header, "fields", prefix)
        missing = [f for f in fields if f not in values]
        if missing:
            raise CorruptRecord(f"learner state {name!r} lacks the field(s) {missing}")
        return {f: values[f] for f in fields}

    def model_schema(self, name: str) -> int:
        """The state schema a learner was saved with (:class:`MissingRecord` if absent)."""
        models = self.list_models()
        if name not in models:
            raise MissingRecord(f"no saved learner state named {name!r}; saved: {sorted(models)}")
        return models[name]

    # -- dictionary ----------------------------------------------------------------
    def load_dictionary(self) -> Dictionary:
        """The visual-word dictionary (:class:`MissingRecord` when none was saved)."""
        raw = self._r().get(K.DICTIONARY)
        if raw is None:
            raise MissingRecord("no visual-word dictionary is stored in the Perceptual Memory")
        p = decode(raw, K.DICTIONARY, expect="dictionary")[2]
        return Dictionary(centers=_field(p, "centers", K.DICTIONARY),
                          params=_field(p, "params", K.DICTIONARY),
                          time_ns=int(p.get("time_ns", 0)))

    def has_dictionary(self) -> bool:
        return self._r().get(K.DICTIONARY) is not None


class PerceptualSnapshot(PerceptualReads):
    """A read-only, consistent view of the Perceptual Memory at one moment."""


class PerceptualMemory(PerceptualReads):
    """The Perceptual Memory of one :class:`~graspling.memory.store.MemoryStore`.

    Obtain it as ``store.perceptual``. Reads go to the live database; use
    :meth:`snapshot` when several reads must see one version. Every write method
    is one atomic LevelDB write batch, synced to disk before it returns when
    ``sync`` is true (the default for teaching and corrections).
    """

    def __init__(self, store) -> None:
        super().__init__(store._reader)
        self._store = store

    # -- teaching ------------------------------------------------------------------
    def teach_view(self, category: str, histogram: np.ndarray, view_id: str,
                   metadata: Mapping[str, Any] | None = None,
                   model_update: Mapping[str, Any] | None = None, *,
                   track_id: int | None = None, correction: bool = False,
                   learner: tuple | None = None, sync: bool = True) -> int:
        """Store a taught view, update its category model and the counters, atomically.

        One write batch holds the view, the track index entry, the category record
        (created on the first view; ``n_views`` + 1; ``model_update`` merged into
        its model) and the counters (``views`` + 1, ``teaches`` + 1, ``corrections``
        + 1 when ``correction``, ``categories`` + 1 for a new category), and the
        learner state when ``learner`` is given. A crash leaves all or none of it.

        Parameters
        ----------
        category : str
            The teacher's label.
        histogram : array_like, shape (N,)
            The view's bag-of-words histogram (finite, non-negative counts).
        view_id : str
            Unique within the category (a view is taught once).
        metadata : mapping, optional
            Anything else of the view (numbers, strings, arrays).
        model_update : mapping, optional
            Category-model fields to set (e.g. the Naive Bayes word counts of the
            category after this view, Eq. 4); finite numbers only.
        track_id : int, optional
            The tracked object the view came from (indexed for ``views_of_track``).
        correction : bool
            The view corrects a wrong answer (counted in ``corrections``).
        learner : tuple (name, state) or (name, state, schema), optional
            A learner state saved in the same batch, as :meth:`save_model` does.
        sync : bool
            Wait until the batch is on disk before returning.

        Returns
        -------
        int
            The category's number of views after this one.

        Raises
        ------
        InvalidInput
            Wrong types, NaN or negative counts, or a view id already stored.

        Examples
        --------
        >>> import tempfile, numpy as np
        >>> from graspling.memory import MemoryStore
        >>> with tempfile.TemporaryDirectory() as folder, MemoryStore(folder) as store:
        ...     pm = store.perceptual
        ...     pm.teach_view("mug", np.eye(4)[0], "v1", model_update={"counts": np.eye(4)[0]})
        ...     pm.teach_view("mug", np.eye(4)[1], "v2", model_update={"counts": np.ones(2)})
        ...     pm.category("mug").n_views, pm.counters()["teaches"]
        1
        2
        (2, 2)
        """
        cat = K.name_bytes("category", category)
        vid = K.name_bytes("view_id", view_id)
        h = _check_histogram(histogram)
        meta = _check_mapping("metadata", metadata, finite=False)
        update = _check_mapping("model_update", model_update, finite=True)
        for name, value in update.items():
            # Own copies: the category record is cached, and a caller may later change
            # its arrays in place (``word_counts += h``). It is encoded at commit, so
            # what cannot be stored is refused here.
            if type(value) is not np.ndarray or value.dtype.kind not in "biuf" or \
                    value.ndim > 32:  # numeric arrays are storable; the rest is checked
                check_storable(f"model_update[{name!r}]", value)
            update[name] = value.copy() if type(value) is np.ndarray else copy.deepcopy(value)
        if track_id is not None:
            track_id = K.check_uint("track_id", track_id)
        if not isinstance(correction, (bool, np.bool_)):
            raise InvalidInput(f"correction must be a bool, got {type(correction).__name__}")
        learner_ops = self._learner_args(learner)
        view_key = K.view_key(cat, vid)
        view_raw = encode("view", {"category": category, "view_id": view_id, "histogram": h,
                                   "metadata": meta, "track_id": track_id,
                                   "correction": bool(correction), "time_ns": time.time_ns()})
        with self._store._write(sync) as txn:
            if txn.exists(view_key):
                raise InvalidInput(f"view {view_id!r} of category {category!r} is already "
                                   "stored; a view is taught once")
            cat_key = K.category_key(cat)
            old = txn.record(cat_key, "category")
            if old is None:
                record = {"name": category, "n_views": 1, "model": update}
            else:
                record = {**old, "n_views": int(old["n_views"]) + 1,
                          "model": {**old["model"], **update}}
            counts = self._counts(txn)
            counts["views"] += 1
            counts["teaches"] += 1
            counts["corrections"] += bool(correction)
            counts["categories"] += old is None
            if learner_ops is not None:
                self._model_ops(txn, *learner_ops)
            txn.put(view_key, view_raw)
            if track_id is not None:
                txn.put(K.track_key(track_id, cat, vid), b"")
            txn.put_record(cat_key, "category", record)
            txn.put_record(K.COUNTERS, "counters", counts)
        return record["n_views"]

    def correct_view(self, category: str, histogram: np.ndarray, view_id: str,
                     metadata: Mapping[str, Any] | None = None,
                     model_update: Mapping[str, Any] | None = None, **kwargs: Any) -> int:
        """:meth:`teach_view` of a view the learner got wrong, counted as a correction."""
        return self.teach_view(category, histogram, view_id, metadata, model_update,
                               correction=True, **kwargs)

    @staticmethod
    def _counts(txn: Transaction) -> dict[str, int]:
        """A fresh copy of the counters as the transaction sees them."""
        p = txn.record(K.COUNTERS, "counters") or {}
        return {name: int(p.get(name, 0)) for name in COUNTER_NAMES}

    def delete_category(self, category: str, *, sync: bool = True) -> int:
        """Forget a category: its views, their track index entries and its model.

        Returns the number of views removed; the ``views`` and ``categories``
        counters drop accordingly (``teaches``/``corrections`` count events and stay).

        Raises
        ------
        UnknownCategory
            The category is not known.
        """
        cat = K.name_bytes("category", category)
        with self._store._write(sync) as txn:
            cat_key = K.category_key(cat)
            if txn.get(cat_key) is None:
                raise UnknownCategory(f"unknown category {category!r}; known: "
                                      f"{self._known(txn)}")
            view_keys = txn.keys(K.view_prefix(cat))
            for key in view_keys:
                track = decode(txn.get(key), key, expect="view")[2].get("track_id")
                if track is not None:
                    txn.delete(K.track_key(int(track), cat, key[len(K.view_prefix(cat)):]))
                txn.delete(key)
            txn.delete(cat_key)
            counts = self._counts(txn)
            counts["views"] -= len(view_keys)
            counts["categories"] -= 1
            txn.put_record(K.COUNTERS, "counters", counts)
        return len(view_keys)

    @staticmethod
    def _known(txn: Transaction) -> list[str]:
        return [k[len(K.CATEGORY):].decode("utf-8") for k in txn.keys(K.CATEGORY)]

    # -- learners ------------------------------------------------------------------
    @staticmethod
    def _learner_args(learner: tuple | None) -> tuple | None:
        if learner is None:
            return None
        if not isinstance(learner, tuple) or len(learner) not in (2, 3):
            raise InvalidInput("learner must be a tuple (name, state) or (name, state, schema)")
        return PerceptualMemory._encode_model(*learner)

    @staticmethod
    def _encode_model(name: str, state: Mapping[str, Any], schema: int = 1) -> tuple:
        nb = K.name_bytes("model name", name)
        state = _check_mapping("learner state", state, finite=False)
        if not state:
            raise InvalidInput(f"learner state {name!r} is empty")
        if isinstance(schema, bool) or not isinstance(schema, int) or schema < 1:
            raise InvalidInput(f"learner state schema must be an int >= 1, got {schema!r}")
        fields = {K.name_bytes("state field", f): encode("model_field", {"value": v})
                  for f, v in state.items()}
        header = encode("model", {"name": name, "schema": schema, "fields": list(state),
                                  "time_ns": time.time_ns()})
        return nb, header, fields

    @staticmethod
    def _model_ops(txn: Transaction, nb: bytes, header: bytes, fields: dict) -> None:
        prefix = K.model_prefix(nb)
        for key in txn.keys(prefix):
            if key[len(prefix):] not in fields:
                txn.delete(key)
        txn.put(prefix, header)
        for field, raw in fields.items():
            txn.put(K.model_field_key(nb, field), raw)

    def save_model(self, name: str, state: Mapping[str, Any], schema: int = 1, *,
                   sync: bool = True) -> None:
        """Save a learner's state: named arrays and scalars, replacing any earlier one.

        Parameters
        ----------
        name : str
            The learner's name (e.g. ``"naive_bayes"``).
        state : mapping of str to ndarray, int, float, str, bool, None, list or mapping
            Everything the learner needs to answer as before; arrays keep dtype and shape.
        schema : int
            The version of the learner's state layout (checked by ``load_model``).
        sync : bool
            Wait until the batch is on disk.

        Examples
        --------
        >>> import tempfile, numpy as np
        >>> from graspling.memory import MemoryStore
        >>> with tempfile.TemporaryDirectory() as folder, MemoryStore(folder) as store:
        ...     store.perceptual.save_model("nb", {"counts": np.ones((2, 3)), "classes": ["a", "b"]})
        ...     store.perceptual.load_model("nb")["classes"]
        ['a', 'b']
        """
        encoded = self._encode_model(name, state, schema)
        with self._store._write(sync) as txn:
            self._model_ops(txn, *encoded)

    def delete_model(self, name: str, *, sync: bool = True) -> None:
        """Delete a saved learner state (:class:`MissingRecord` when absent)."""
        prefix = K.model_prefix(K.name_bytes("model name", name))
        with self._store._write(sync) as txn:
            existing = txn.keys(prefix)
            if not existing or existing[0] != prefix:
                raise MissingRecord(f"no saved learner state named {name!r}")
            for key in existing:
                txn.delete(key)

    # -- dictionary ----------------------------------------------------------------
    def save_dictionary(self, centers: np.ndarray, params: Mapping[str, Any] | None = None,
                        *, sync: bool = True) -> None:
        """Store the visual-word dictionary (one centre a row) and how it was built."""
        try:
            c = np.asarray(centers)
        except (TypeError, ValueError) as exc:
            raise InvalidInput(f"dictionary centres cannot be read as an array: {exc}") from exc
        if c.dtype.kind not in "iuf" or c.ndim != 2 or 0 in c.shape:
            raise InvalidInput(f"dictionary centres must be a non-empty numeric 2-D array, "
                               f"got dtype {c.dtype} shape {c.shape}")
        if not np.isfinite(c).all():
            raise InvalidInput("dictionary centres contain NaN or infinite values")
        p = _check_mapping("dictionary params", params, finite=False)
        raw = encode("dictionary", {"centers": c, "params": p, "time_ns": time.time_ns()})
        with self._store._write(sync) as txn:
            txn.put(K.DICTIONARY, raw)

    # -- acquisition ---------------------------------------------------------------
    def begin_acquisition(self, run: Mapping[str, Any], *, sync: bool = True) -> bool:
        """Record an acquisition run, or check that the stored one is the same run.

        ``run`` must hold ``objects``, the names of the objects in acquisition order;
        the rest (configuration, seed, library, ...) is compared field by field with
        a stored run. Returns True when the memory already held this run (a resume).

        Raises
        ------
        AcquisitionMismatch
            The memory holds another run; the message names every field that differs.
        InvalidInput
            ``run`` is not a storable mapping, or has no list of object names.
        """
        payload = _check_mapping("acquisition run", run, finite=False)
        objects = payload.get("objects")
        if not isinstance(objects, (list, tuple)) or not objects or \
                not all(isinstance(n, str) for n in objects):
            raise InvalidInput("an acquisition run needs 'objects', a non-empty list of names")
        if len(set(objects)) != len(objects):
            raise InvalidInput("an acquisition run names an object twice")
        raw = encode("acquisition", payload)
        # compare in the stored form (tuples become lists, numpy scalars numbers)
        asked = decode(raw, K.ACQUISITION, expect="acquisition")[2]
        with self._store._write(sync) as txn:
            stored_raw = txn.get(K.ACQUISITION)
            if stored_raw is None:
                txn.put(K.ACQUISITION, raw)
                return False
        stored = decode(stored_raw, K.ACQUISITION, expect="acquisition")[2]
        differences = _differences(stored, asked)
        if differences:
            raise AcquisitionMismatch(
                f"the memory {self._store.path} holds another acquisition run: "
                + "; ".join(differences)
                + ". Use another memory folder, or the stored run's objects, configuration and seed")
        return True

    def acquisition(self) -> dict[str, Any] | None:
        """The stored acquisition run (see :meth:`begin_acquisition`), or None."""
        raw = self._r().get(K.ACQUISITION)
        return None if raw is None else decode(raw, K.ACQUISITION, expect="acquisition")[2]

    def _run_objects(self, txn: Transaction) -> list[str]:
        raw = txn.get(K.ACQUISITION)
        if raw is None:
            raise MissingRecord("no acquisition run is stored; call begin_acquisition first")
        return list(_field(decode(raw, K.ACQUISITION, expect="acquisition")[2], "objects",
                           K.ACQUISITION))

    def store_acquired(self, index: int, payload: Mapping[str, Any], *,
                       sync: bool = True) -> None:
        """Store acquired object ``index`` of the run (its ``name`` must be the run's
        ``index``-th): its features and raw signals, in one batch, synced by default.

        Raises
        ------
        InvalidInput
            The index is out of the run's range, the name is not the run's, the object
            is already stored, or the payload cannot be stored.
        MissingRecord
            No acquisition run is stored.
        """
        index = K.check_uint("index", index)
        record = _check_mapping("acquired object", payload, finite=False)
        raw = encode("acquired_object", {**record, "index": index, "time_ns": time.time_ns()})
        key = K.acquired_key(index)
        with self._store._write(sync) as txn:
            self._check_run_slot(txn, index, record.get("name"))
            if txn.exists(key):
                raise InvalidInput(f"acquired object {index} ({record.get('name')!r}) is "
                                   "already stored; an object is acquired once")
            txn.put(key, raw)

    def _check_run_slot(self, txn: Transaction, index: int, name: object) -> None:
        objects = self._run_objects(txn)
        if index >= len(objects):
            raise InvalidInput(f"object index {index} is out of the run's {len(objects)} objects")
        if name != objects[index]:
            raise InvalidInput(f"object {index} of the run is {objects[index]!r}, not {name!r}")

    def acquired_objects(self) -> dict[int, dict[str, Any]]:
        """Every stored acquired object by index (one prefix scan)."""
        return {int(_field(p, "index", k)): p for k, p in
                ((k, decode(v, k, expect="acquired_object")[2])
                 for k, v in self._r().scan(K.ACQUIRED))}

    def store_quantisation(self, payload: Mapping[str, Any], *, sync: bool = True) -> None:
        """Store how the complete set was quantised (codebooks, lexicon), replacing none:
        a set is quantised once.

        Raises
        ------
        InvalidInput
            A quantisation is already stored, or the payload cannot be stored.
        MissingRecord
            No acquisition run is stored.
        """
        raw = encode("quantisation", {**_check_mapping("quantisation", payload, finite=False),
                                      "time_ns": time.time_ns()})
        with self._store._write(sync) as txn:
            self._run_objects(txn)
            if txn.exists(K.QUANTISATION):
                raise InvalidInput("the acquisition's quantisation is already stored")
            txn.put(K.QUANTISATION, raw)

    def quantisation(self) -> dict[str, Any] | None:
        """The stored quantisation (see :meth:`store_quantisation`), or None."""
        raw = self._r().get(K.QUANTISATION)
        return None if raw is None else decode(raw, K.QUANTISATION, expect="quantisation")[2]

    def store_learned(self, index: int, payload: Mapping[str, Any], learner: tuple, *,
                      sync: bool = True) -> None:
        """Store object ``index``'s histograms as the online learner learned them and the
        learner's state after it (``learner`` = (name, state[, schema])), in one batch.

        Raises
        ------
        InvalidInput
            Out of range, another name than the run's, already stored, or objects
            learned out of order (object ``index - 1`` is not stored as learned).
        MissingRecord
            No acquisition run is stored.
        """
        index = K.check_uint("index", index)
        record = _check_mapping("learned object", payload, finite=True)
        raw = encode("learned_object", {**record, "index": index, "time_ns": time.time_ns()})
        learner_ops = self._learner_args(learner)
        if learner_ops is None:
            raise InvalidInput("store_learned needs the learner state after the object")
        key = K.learned_key(index)
        with self._store._write(sync) as txn:
            self._check_run_slot(txn, index, record.get("name"))
            if txn.exists(key):
                raise InvalidInput(f"object {index} ({record.get('name')!r}) is already learned")
            if index and not txn.exists(K.learned_key(index - 1)):
                raise InvalidInput(f"object {index} cannot be learned before object {index - 1}")
            self._model_ops(txn, *learner_ops)
            txn.put(key, raw)

    def learned_objects(self) -> dict[int, dict[str, Any]]:
        """Every object stored as learned, by index (one prefix scan)."""
        return {int(_field(p, "index", k)): p for k, p in
                ((k, decode(v, k, expect="learned_object")[2])
                 for k, v in self._r().scan(K.LEARNED))}

    # -- consistency, bulk ---------------------------------------------------------
    @contextlib.contextmanager
    def snapshot(self) -> Iterator[PerceptualSnapshot]:
        """A consistent read-only view for the block (e.g. one recognition).

        Examples
        --------
        >>> import tempfile, numpy as np
        >>> from graspling.memory import MemoryStore
        >>> with tempfile.TemporaryDirectory() as folder, MemoryStore(folder) as store:
        ...     with store.perceptual.snapshot() as snap:
        ...         store.perceptual.teach_view("cup", np.ones(3), "v1")
        ...         snap.categories(), store.perceptual.categories()
        1
        ([], ['cup'])
        """
        with self._store._snapshot() as reader:
            yield PerceptualSnapshot(lambda: reader)

    def bulk(self, sync: bool = False):
        """All writes of the block in one batch (see :meth:`MemoryStore.bulk`)."""
        return self._store.bulk(sync)

    # -- export / import -----------------------------------------------------------
    def export_to(self, path: str | os.PathLike) -> int:
        """Write the whole Perceptual Memory to one portable file; returns the records.

        The file is a msgpack stream: a header map (``format``, ``version``,
        ``records``, ...), then one ``[key, value]`` pair per record (values in the
        record format of :mod:`graspling.memory.records`), then a trailer map with the record
        count and a CRC-32 of every key and value. It is written to a temporary
        file and renamed, so a crash never leaves half a file.
        """
        path = Path(path)
        with self._store._snapshot() as reader:
            rows = reader.scan(K.PM)
        crc = 0
        tmp = path.with_name(path.name + ".tmp")
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            with open(tmp, "wb") as fh:
                packer = msgpack.Packer(use_bin_type=True)
                fh.write(packer.pack({"format": EXPORT_FORMAT, "version": EXPORT_VERSION,
                                      "store_format": STORE_FORMAT, "graspling": __version__,
                                      "records": len(rows), "created": _dt.datetime.now(
                                          _dt.timezone.utc).isoformat(timespec="seconds")}))
                for key, value in rows:
                    crc = zlib.crc32(value, zlib.crc32(key, crc))
                    fh.write(packer.pack([key, value]))
                fh.write(packer.pack({"end": True, "records": len(rows), "crc32": crc}))
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, path)
        except OSError as exc:
            raise MemoryStoreError(f"cannot write the export file {path}: {exc}") from exc
        return len(rows)

    @staticmethod
    def _read_export(path: Path) -> list[tuple[bytes, bytes]]:
        try:
            data = path.read_bytes()
        except OSError as exc:
            raise InvalidInput(f"cannot read the export file {path}: {exc}") from exc
        unpacker = msgpack.Unpacker(raw=False, max_buffer_size=max(len(data), 1 << 20))
        unpacker.feed(data)
        try:
            items = list(unpacker)
        except Exception as exc:  # any msgpack failure means the file is damaged
            raise CorruptRecord(f"export file {path} is damaged: {exc}") from exc
        if len(items) < 2 or not isinstance(items[0], dict) or \
                items[0].get("format") != EXPORT_FORMAT:
            raise CorruptRecord(f"{path} is not a Graspling Perceptual Memory export")
        if not isinstance(items[0].get("version"), int) or items[0]["version"] > EXPORT_VERSION:
            raise SchemaMismatch(f"export file {path} has version {items[0].get('version')}; "
                                 f"this Graspling reads up to {EXPORT_VERSION}")
        trailer = items[-1]
        rows = items[1:-1]
        if not isinstance(trailer, dict) or not trailer.get("end"):
            raise CorruptRecord(f"export file {path} is truncated (no trailer)")
        if trailer.get("records") != len(rows) or items[0].get("records") != len(rows):
            raise CorruptRecord(f"export file {path} holds {len(rows)} records, its header "
                                f"and trailer say {items[0].get('records')}/"
                                f"{trailer.get('records')}")
        crc = 0
        out = []
        for row in rows:
            if not (isinstance(row, list) and len(row) == 2 and isinstance(row[0], bytes)
                    and isinstance(row[1], bytes) and row[0].startswith(K.PM)):
                raise CorruptRecord(f"export file {path} has a malformed record {row!r:.80}")
            crc = zlib.crc32(row[1], zlib.crc32(row[0], crc))
            out.append((row[0], row[1]))
        if crc != trailer.get("crc32"):
            raise CorruptRecord(f"export file {path} is garbled (checksum mismatch)")
        for key, value in out:
            if value or not key.startswith(K.TRACK):  # index entries are empty by design
                decode(value, key)
        return out

    def import_from(self, path: str | os.PathLike, *, replace: bool = False,
                    sync: bool = True) -> int:
        """Load an export file written by :meth:`export_to`; returns the records.

        The file is checked whole (trailer, checksum, every record) before anything
        is written, and then written as one batch.

        Parameters
        ----------
        replace : bool
            Drop the current Perceptual Memory first; without it, importing into a
            non-empty Perceptual Memory raises :class:`MemoryStoreError`.
        """
        rows = self._read_export(Path(path))
        with self._store._write(sync) as txn:
            existing = txn.keys(K.PM)
            if existing and not replace:
                raise MemoryStoreError(f"the Perceptual Memory of {self._store.path} is not "
                                       f"empty ({len(existing)} records); pass replace=True")
            for key in existing:
                txn.delete(key)
            for key, value in rows:
                txn.put(key, value)
        return len(rows)
