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

import plyvel
from graspling import __version__
from graspling.errors import (
    InvalidInput,
    MemoryStoreError,
    SchemaMismatch,
    StoreClosed,
    StoreLocked,
)

from .db import (
    FORMAT_KEY,
    STORE_FORMAT,
    Reader,
    _Guard,
    _plyvel_call,
    _WriteScope,
)
from .perceptual import PerceptualMemory
from .working import WorkingMemory

log = logging.getLogger(__name__)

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
    >>> with tempfile.TemporaryDirectory() as folder, MemoryStore(folder) as store:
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
