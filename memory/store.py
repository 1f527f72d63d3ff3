"""The LevelDB store both memories live in: opening, locking, transactions, snapshots.

:class:`MemoryStore` owns one plyvel database. It checks the store's format record
on opening, turns plyvel's failures into the ``MemoryStoreError`` family, guards
against use after :meth:`MemoryStore.close` from any thread, and offers the two
primitives the memories are written against:

* a *transaction* (``_write``): reads see the transaction's own pending writes, and
  the whole of it reaches LevelDB as one write batch (all or nothing, optionally
  synced to disk); writers in one process are serialised by one lock, so the
  read-modify-write of counters is safe across threads;
* a *snapshot* (``_reader``): every read of a recognition sees one version.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import plyvel

from graspling import __version__
from .records import decode, encode
from graspling.errors import (InvalidInput, MemoryStoreError, SchemaMismatch, StoreClosed,
                              StoreLocked)

log = logging.getLogger(__name__)

#: Format of the store as a whole (key layout and codec). A newer Graspling that
#: changes the layout compatibly keeps ``min_reader`` at 1 so this version still opens it.
STORE_FORMAT = 1
FORMAT_KEY = b"meta/format"


_ABSENT = object()


class _Pending:
    """Value of a transaction operation: a record put by ``put_record``, not yet encoded."""

    __slots__ = ("kind",)

    def __init__(self, kind: str) -> None:
        self.kind = kind


def _plyvel_call(fn, *args, **kwargs):
    """Call into plyvel, turning its errors into Graspling ones."""
    try:
        return fn(*args, **kwargs)
    except (RuntimeError, plyvel.Error) as exc:
        raise _store_error(exc) from exc


def _store_error(exc: Exception) -> MemoryStoreError:
    if isinstance(exc, RuntimeError):  # plyvel: "Database is closed" / "snapshot is closed"
        return StoreClosed(f"the memory store is closed ({exc})")
    return MemoryStoreError(f"LevelDB failed: {exc}")


class _Guard:
    """Counts operations in flight so that ``close`` waits for them and then refuses more.

    Used as ``with guard:`` around every call into LevelDB (a plain class rather
    than a generator context manager: it runs on every read and write).
    """

    def __init__(self, path: Path) -> None:
        # Enter/exit take the plain lock (a C-level ``with``); only ``shut`` waits on
        # the condition built over it.
        self._lock = threading.Lock()
        self._cond = threading.Condition(self._lock)
        self._active = 0
        self._path = path
        self.closed = False

    def __enter__(self) -> None:
        with self._lock:
            if self.closed:
                raise StoreClosed(f"the memory store {self._path} is closed")
            self._active += 1

    def __exit__(self, *exc_info: object) -> None:
        with self._lock:
            self._active -= 1
            if self._active == 0 and self.closed:
                self._cond.notify_all()

    def shut(self) -> bool:
        """Mark closed and wait for operations in flight; False if it was closed already."""
        with self._cond:
            if self.closed:
                return False
            self.closed = True
            while self._active:
                self._cond.wait()
            return True


class Transaction:
    """Pending writes of one atomic update; reads see them before they are committed.

    ``record``/``put_record`` read and write decoded records through a cache of the
    committed ones (counters, category records) kept by the store: only the
    process holding the LevelDB lock writes, and all its writes pass through a
    transaction, so the cache cannot go stale. Keys written as bytes drop out of it.

    A record put with ``put_record`` is encoded when it is first needed as bytes
    (at commit, or by ``get``): a ``bulk`` block that rewrites the counters and a
    category record on every teach encodes each of them once. Callers check that a
    payload can be encoded before they put it (``records.check_storable``).
    """

    def __init__(self, db: plyvel.DB, sync: bool, cache: dict[bytes, dict]) -> None:
        self._db = db
        self.sync = sync
        self.ops: dict[bytes, bytes | None] = {}  # key -> value, None = delete
        self._cache = cache
        self._decoded: dict[bytes, dict] = {}     # pending records by key, as written

    def get(self, key: bytes) -> bytes | None:
        value = self.ops.get(key, _ABSENT)
        if value is not _ABSENT:
            if type(value) is _Pending:
                value = self.ops[key] = encode(value.kind, self._decoded[key])
            return value
        try:  # _plyvel_call inlined: this runs on every teach
            return self._db.get(key)
        except (RuntimeError, plyvel.Error) as exc:
            raise _store_error(exc) from exc

    def exists(self, key: bytes) -> bool:
        """Whether ``key`` holds a value as this transaction sees it."""
        value = self.ops.get(key, _ABSENT)
        if value is not _ABSENT:
            return value is not None
        return self.get(key) is not None

    def put(self, key: bytes, value: bytes) -> None:
        self.ops[key] = value
        self._decoded.pop(key, None)

    def delete(self, key: bytes) -> None:
        self.ops[key] = None
        self._decoded.pop(key, None)

    def record(self, key: bytes, kind: str) -> dict | None:
        """The decoded record at ``key`` as this transaction sees it (do not mutate it)."""
        if key in self._decoded:
            return self._decoded[key]
        if key not in self.ops and key in self._cache:
            return self._cache[key]
        raw = self.get(key)
        if raw is None:
            return None
        payload = decode(raw, key, expect=kind)[2]
        if key not in self.ops:
            self._cache[key] = payload
        return payload

    def put_record(self, key: bytes, kind: str, payload: dict) -> None:
        """Put a record (encoded lazily; ``payload`` must not be changed afterwards)."""
        self.ops[key] = _Pending(kind)
        self._decoded[key] = payload

    def keys(self, prefix: bytes) -> list[bytes]:
        """Keys under ``prefix`` as they will be after this transaction, in key order."""
        stored = set(_plyvel_call(lambda: list(self._db.iterator(prefix=prefix,
                                                                 include_value=False))))
        for key, value in self.ops.items():
            if key.startswith(prefix):
                if value is None:
                    stored.discard(key)
                else:
                    stored.add(key)
        return sorted(stored)

    def commit(self) -> None:
        ops = self.ops
        if not ops:
            return
        for key, value in ops.items():  # encode pending records (nothing written yet)
            if type(value) is _Pending:
                ops[key] = encode(value.kind, self._decoded[key])
        try:
            if len(ops) == 1:  # one operation is atomic by itself; a batch costs more
                (key, value), = ops.items()
                if value is None:
                    self._db.delete(key, sync=self.sync)
                else:
                    self._db.put(key, value, sync=self.sync)
            else:
                batch = self._db.write_batch(sync=self.sync)
                for key, value in ops.items():
                    if value is None:
                        batch.delete(key)
                    else:
                        batch.put(key, value)
                batch.write()
        except BaseException as exc:
            self._cache.clear()
            if isinstance(exc, (RuntimeError, plyvel.Error)):
                raise _store_error(exc) from exc
            raise
        cache, decoded = self._cache, self._decoded
        for key in ops:
            record = decoded.get(key)
            if record is not None:
                cache[key] = record
            else:
                cache.pop(key, None)


class Reader:
    """Reads from the live database or from one snapshot of it."""

    __slots__ = ("_store", "_source", "_guard")

    def __init__(self, store: MemoryStore, source: Any) -> None:
        self._store = store
        self._source = source
        self._guard = store._guard

    def get(self, key: bytes) -> bytes | None:
        with self._guard:
            try:  # _plyvel_call inlined: point reads are the hot path
                return self._source.get(key)
            except (RuntimeError, plyvel.Error) as exc:
                raise _store_error(exc) from exc

    def scan(self, prefix: bytes, start: bytes | None = None,
             stop: bytes | None = None) -> list[tuple[bytes, bytes]]:
        """Every (key, value) under ``prefix`` (optionally within [start, stop)), in order."""
        kwargs: dict[str, Any] = {"prefix": prefix} if start is None and stop is None else {
            "start": start or prefix, "stop": stop or _prefix_end(prefix)}
        with self._guard:
            return _plyvel_call(lambda: list(self._source.iterator(**kwargs)))

    def keys(self, prefix: bytes) -> list[bytes]:
        with self._guard:
            return _plyvel_call(lambda: list(self._source.iterator(prefix=prefix,
                                                                   include_value=False)))

    def last_key(self, prefix: bytes) -> bytes | None:
        with self._guard:
            return _plyvel_call(lambda: next(self._source.iterator(
                prefix=prefix, reverse=True, include_value=False), None))

    def count(self, prefix: bytes) -> int:
        with self._guard:
            return _plyvel_call(lambda: sum(1 for _ in self._source.iterator(
                prefix=prefix, include_value=False)))


def _prefix_end(prefix: bytes) -> bytes:
    """The smallest key greater than every key starting with ``prefix``."""
    trimmed = prefix.rstrip(b"\xff")
    return trimmed[:-1] + bytes((trimmed[-1] + 1,))


class _WriteScope:
    """``with store._write(sync) as txn``: the write lock, a transaction, its commit.

    Inside a ``bulk`` block of the same thread it joins the bulk's transaction. A
    plain class rather than a generator context manager: it runs on every write.
    """

    __slots__ = ("_store", "_sync", "_txn", "_outer")

    def __init__(self, store: MemoryStore, sync: bool) -> None:
        self._store = store
        self._sync = sync

    def __enter__(self) -> Transaction:
        store = self._store
        current = getattr(store._local, "txn", None)
        self._outer = current is None
        if not self._outer:
            return current
        store._guard.__enter__()
        try:
            store._write_lock.acquire()
        except BaseException:
            store._guard.__exit__(None, None, None)
            raise
        self._txn = store._local.txn = Transaction(store._db, self._sync, store._cache)
        return self._txn

    def __exit__(self, exc_type, exc, tb) -> None:
        if not self._outer:
            return
        store = self._store
        try:
            store._local.txn = None
            if exc_type is None:
                self._txn.commit()
                if store._trace is not None:
                    store._trace.append(list(self._txn.ops.items()))
        finally:
            store._write_lock.release()
            store._guard.__exit__(None, None, None)


class MemoryStore:
    """One LevelDB database holding the Working Memory and the Perceptual Memory.

    Both memories share one database, under the key prefixes ``wm/`` and ``pm/``
    (see :mod:`graspling.memory` for the whole key schema), so one lock file says who owns
    the robot's memory and one format record guards it.

    Parameters
    ----------
    path : str or os.PathLike
        Folder of the LevelDB database (created when missing and ``create`` is true).
    create : bool
        Create the store when it does not exist.
    lock_timeout : float
        Seconds to keep retrying while another process holds the store (0: fail at once).
    cache_mb : int
        Size of LevelDB's block cache in MiB.

    Raises
    ------
    StoreLocked
        Another process (or another open handle in this one) holds the store.
    SchemaMismatch
        The store was written by a Graspling with an incompatible format, or the
        folder is a LevelDB database that is not a Graspling store.
    MemoryStoreError
        LevelDB cannot open the folder (missing with ``create=False``, not a
        database, damaged).

    Examples
    --------
    >>> import tempfile, numpy as np
    >>> with MemoryStore(tempfile.mkdtemp()) as store:
    ...     n = store.perceptual.teach_view("mug", np.ones(90), "mug_1")
    ...     store.perceptual.counters()["views"]
    1
    """

    def __init__(self, path: str | os.PathLike, *, create: bool = True,
                 lock_timeout: float = 0.0, cache_mb: int = 8) -> None:
        if not isinstance(path, (str, os.PathLike)):
            raise InvalidInput(f"store path must be a str or path, got {type(path).__name__}")
        text = os.fspath(path)
        if not isinstance(text, str) or not text or "\x00" in text:
            raise InvalidInput(f"store path must be a non-empty text path without NUL, "
                               f"got {path!r}")
        if isinstance(lock_timeout, bool) or not isinstance(lock_timeout, (int, float)) or \
                not 0 <= lock_timeout < float("inf"):
            raise InvalidInput(f"lock_timeout must be a finite number of seconds >= 0, "
                               f"got {lock_timeout!r}")
        if isinstance(cache_mb, bool) or not isinstance(cache_mb, int) or cache_mb < 1:
            raise InvalidInput(f"cache_mb must be an int >= 1, got {cache_mb!r}")
        self.path = Path(text)
        if self.path.exists() and not self.path.is_dir():
            raise MemoryStoreError(f"memory store {self.path} is a file, not a LevelDB folder")
        self._guard = _Guard(self.path)
        self._write_lock = threading.RLock()
        self._cache: dict[bytes, dict] = {}  # committed hot records, see Transaction
        self._local = threading.local()
        self._trace: list[list[tuple[bytes, bytes | None]]] | None = None
        self._db = self._open(create, lock_timeout, cache_mb)
        self._live = Reader(self, self._db)
        try:
            self._check_format()
        except BaseException:
            self._db.close()
            raise
        from .perceptual import PerceptualMemory
        from .working import WorkingMemory

        self.perceptual = PerceptualMemory(self)
        self.working = WorkingMemory(self)

    # -- opening and closing ------------------------------------------------
    def _open(self, create: bool, lock_timeout: float, cache_mb: int) -> plyvel.DB:
        deadline = time.monotonic() + max(0.0, float(lock_timeout))
        while True:
            try:
                return plyvel.DB(str(self.path), create_if_missing=create,
                                 lru_cache_size=int(cache_mb) << 20, bloom_filter_bits=10)
            except plyvel.IOError as exc:
                text = str(exc)
                if "lock" not in text.lower():
                    raise MemoryStoreError(f"cannot open memory store {self.path}: {text}") from exc
                if time.monotonic() >= deadline:
                    raise StoreLocked(f"memory store {self.path} is held by another process "
                                      "(or already open in this one); close it there first"
                                      ) from exc
                time.sleep(0.02)
            except plyvel.Error as exc:
                raise MemoryStoreError(f"cannot open memory store {self.path}: {exc}") from exc

    def _check_format(self) -> None:
        raw = _plyvel_call(self._db.get, FORMAT_KEY)
        if raw is None:
            has_keys = any(True for _ in self._db.iterator(include_value=False))
            if has_keys:
                raise SchemaMismatch(f"{self.path} is a LevelDB database but not a Graspling "
                                     "memory store (no format record)")
            record = {"format": STORE_FORMAT, "min_reader": STORE_FORMAT,
                      "graspling": __version__}
            _plyvel_call(self._db.put, FORMAT_KEY, json.dumps(record).encode(), sync=True)
            return
        try:
            record = json.loads(raw)
            fmt, min_reader = int(record["format"]), int(record.get("min_reader", record["format"]))
        except (ValueError, KeyError, TypeError) as exc:
            raise SchemaMismatch(f"memory store {self.path} has an unreadable format record "
                                 f"{raw[:80]!r}") from exc
        if min_reader > STORE_FORMAT:
            raise SchemaMismatch(
                f"memory store {self.path} was written by Graspling "
                f"{record.get('graspling', '?')} in store format {fmt}, which needs a reader "
                f"of format {min_reader}; this Graspling {__version__} reads format "
                f"{STORE_FORMAT}. Upgrade Graspling or export/import the memory.")

    @property
    def closed(self) -> bool:
        return self._guard.closed

    def close(self) -> None:
        """Close the store (waits for operations in flight; closing twice is harmless)."""
        if getattr(self._local, "txn", None) is not None:
            raise MemoryStoreError(f"cannot close the memory store {self.path} inside one of "
                                   "its own write blocks (bulk); leave the block first")
        if self._guard.shut():
            self._db.close()  # plyvel releases live snapshots and iterators itself

    def __enter__(self) -> MemoryStore:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"MemoryStore({str(self.path)!r}{', closed' if self.closed else ''})"

    # -- the primitives the memories use ---------------------------------------
    def _write(self, sync: bool) -> _WriteScope:
        """A transaction committed as one write batch; joins an enclosing ``bulk``."""
        return _WriteScope(self, sync)

    @contextlib.contextmanager
    def bulk(self, sync: bool = False) -> Iterator[None]:
        """Group every write of this thread inside the block into one write batch.

        For bulk loads: the operations of the block are applied all together at
        its end (not synced by default: a crash may lose the whole block, never
        part of it). An exception inside the block discards all of it. Other
        threads' writes wait until the block ends.
        """
        with self._write(bool(sync)):
            yield

    def _reader(self) -> Reader:
        return self._live  # stateless over the live database, so one serves every thread

    @contextlib.contextmanager
    def _snapshot(self) -> Iterator[Reader]:
        with self._guard:
            snap = _plyvel_call(self._db.snapshot)
        try:
            yield Reader(self, snap)
        finally:
            if not self._guard.closed:
                with contextlib.suppress(RuntimeError):
                    snap.release()

    def _check_open(self) -> None:
        if self._guard.closed:
            raise StoreClosed(f"the memory store {self.path} is closed")
