"""The database layer under both memories: transactions, readers, errors.

:class:`Transaction` and :class:`Reader` are what :mod:`.perceptual` and
:mod:`.working` are written against; :class:`~graspling.memory.MemoryStore`
opens the plyvel database and hands them out. Keeping them here, below the
store and both memories, means no module of the package imports one that
imports it back.
"""

from __future__ import annotations

import threading
from pathlib import Path
from typing import TYPE_CHECKING, Any

import plyvel
from graspling.errors import MemoryStoreError, StoreClosed

from .records import decode, encode

if TYPE_CHECKING:  # pragma: no cover
    from .store import MemoryStore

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


