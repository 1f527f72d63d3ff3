"""The Working Memory: the live world model and the grasp outcomes.

Sect. 3 of the Naive Bayes paper: the Working Memory "is used for temporarily
storing and manipulating information and communications of all modules"; the
Execution Manager "records success or failure information into the Working
Memory". Objects are keyed by track id, grasp trials by time.
"""

from __future__ import annotations

import contextlib
import dataclasses
import threading
import time
from collections.abc import Iterator, Mapping
from typing import Any

import numpy as np
from graspling.errors import InvalidInput, MissingRecord

from . import keys as K
from .db import Reader
from .records import decode, encode


def _as_record(what: str, record: object) -> dict[str, Any]:
    if dataclasses.is_dataclass(record) and not isinstance(record, type):
        record = {f.name: getattr(record, f.name) for f in dataclasses.fields(record)}
    if not isinstance(record, Mapping):
        raise InvalidInput(f"{what} must be a mapping or a dataclass, got "
                           f"{type(record).__name__}")
    out = dict(record)
    for name in out:
        if not isinstance(name, str):
            raise InvalidInput(f"{what} field names must be strings, got {name!r}")
    return out


class WorkingReads:
    """The read side of the Working Memory, on the live store or on a snapshot."""

    def __init__(self, reader_source) -> None:
        self._reader_source = reader_source

    def _r(self) -> Reader:
        return self._reader_source()

    def get_object(self, track_id: int) -> dict[str, Any]:
        """The record of one object (:class:`MissingRecord` when not in the world)."""
        key = K.object_key(K.check_uint("track_id", track_id))
        raw = self._r().get(key)
        if raw is None:
            raise MissingRecord(f"no object with track id {track_id} in the Working Memory")
        return decode(raw, key, expect="object")[2]

    def objects(self) -> dict[int, dict[str, Any]]:
        """Every object in the world, by track id (ascending)."""
        n = len(K.OBJECT)
        return {int(k[n:], 16): decode(v, k, expect="object")[2]
                for k, v in self._r().scan(K.OBJECT)}

    def track_ids(self) -> list[int]:
        n = len(K.OBJECT)
        return [int(k[n:], 16) for k in self._r().keys(K.OBJECT)]

    def grasp_trials(self, since_ns: int | None = None,
                     until_ns: int | None = None) -> list[dict[str, Any]]:
        """Grasp trial records in time order, optionally within [since_ns, until_ns)."""
        start = None if since_ns is None else K.grasp_key(K.check_uint("since_ns", since_ns))
        stop = None if until_ns is None else K.grasp_key(K.check_uint("until_ns", until_ns))
        return [decode(v, k, expect="grasp")[2]
                for k, v in self._r().scan(K.GRASP, start=start, stop=stop)]

    def count_objects(self) -> int:
        return self._r().count(K.OBJECT)


class WorkingSnapshot(WorkingReads):
    """A read-only, consistent view of the Working Memory at one moment."""


class WorkingMemory(WorkingReads):
    """The Working Memory of one :class:`~graspling.memory.store.MemoryStore` (``store.working``).

    Object records are mappings (or dataclasses, stored field by field) of numbers,
    strings and arrays: e.g. ``label``, ``cloud`` (N x 3), ``center``, ``main_axis``,
    ``box``. They are the live world model and are not synced by default; grasp
    outcomes are (they are results).

    Examples
    --------
    >>> import tempfile, numpy as np
    >>> from graspling.memory import MemoryStore
    >>> with tempfile.TemporaryDirectory() as folder, MemoryStore(folder) as store:
    ...     wm = store.working
    ...     wm.put_object(7, {"label": "mug", "center": np.zeros(3)})
    ...     _ = wm.update_object(7, {"label": "cup"})
    ...     t = wm.record_grasp({"track_id": 7, "strategy": "top", "success": True})
    ...     wm.get_object(7)["label"], [g["success"] for g in wm.grasp_trials()]
    ('cup', [True])
    """

    def __init__(self, store) -> None:
        super().__init__(store._reader)
        self._store = store
        self._clock_lock = threading.Lock()
        # Keys stay increasing across restarts even if the clock went back meanwhile.
        last = store._reader().last_key(K.GRASP)
        self._last_ns = 0 if last is None else int(last[len(K.GRASP):], 16)

    def put_object(self, track_id: int, record: Mapping[str, Any], *,
                   sync: bool = False) -> None:
        """Store (or replace) the object of a track."""
        tid = K.check_uint("track_id", track_id)
        fields = _as_record("object record", record)
        fields["track_id"] = tid
        raw = encode("object", fields)
        with self._store._write(sync) as txn:
            txn.put(K.object_key(tid), raw)

    def update_object(self, track_id: int, fields: Mapping[str, Any], *,
                      sync: bool = False) -> dict[str, Any]:
        """Change some fields of an object already there (e.g. its recognised label)."""
        tid = K.check_uint("track_id", track_id)
        changes = _as_record("object fields", fields)
        key = K.object_key(tid)
        with self._store._write(sync) as txn:
            raw = txn.get(key)
            if raw is None:
                raise MissingRecord(f"no object with track id {track_id} in the Working Memory")
            record = decode(raw, key, expect="object")[2]
            record.update(changes)
            record["track_id"] = tid
            txn.put(key, encode("object", record))
        return record

    def remove_object(self, track_id: int, *, sync: bool = False) -> None:
        """Remove an object that left the world (:class:`MissingRecord` when absent)."""
        key = K.object_key(K.check_uint("track_id", track_id))
        with self._store._write(sync) as txn:
            if txn.get(key) is None:
                raise MissingRecord(f"no object with track id {track_id} in the Working Memory")
            txn.delete(key)

    def clear_objects(self, *, sync: bool = False) -> int:
        """Empty the world model (grasp trials stay); returns how many objects went."""
        with self._store._write(sync) as txn:
            found = txn.keys(K.OBJECT)
            for key in found:
                txn.delete(key)
        return len(found)

    def _next_time_ns(self) -> int:
        # Strictly increasing keys even when two trials land in one clock tick.
        with self._clock_lock:
            self._last_ns = max(time.time_ns(), self._last_ns + 1)
            return self._last_ns

    def record_grasp(self, trial: Mapping[str, Any], *, sync: bool = True) -> int:
        """Append a grasp trial outcome (must hold ``success``: bool); returns its time key.

        Raises
        ------
        InvalidInput
            ``trial`` is not a mapping, or ``success`` is missing or not a bool.
        """
        record = _as_record("grasp trial", trial)
        if not isinstance(record.get("success"), (bool, np.bool_)):
            raise InvalidInput("a grasp trial needs 'success' as a bool, got "
                               f"{record.get('success')!r}")
        record["success"] = bool(record["success"])
        with self._store._write(sync) as txn:
            stamp = self._next_time_ns()
            record["time_ns"] = stamp
            txn.put(K.grasp_key(stamp), encode("grasp", record))
        return stamp

    @contextlib.contextmanager
    def snapshot(self) -> Iterator[WorkingSnapshot]:
        """A consistent read-only view for the block."""
        with self._store._snapshot() as reader:
            yield WorkingSnapshot(lambda: reader)
