"""Opening and closing the store: locks, format record, closed-store errors."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
import threading
import time

import numpy as np
import plyvel
import pytest

from graspling.errors import (InvalidInput, MemoryStoreError, SchemaMismatch, StoreClosed,
                              StoreLocked)
from graspling.memory import STORE_FORMAT, MemoryStore
from graspling.memory.store import FORMAT_KEY


def test_a_second_handle_in_this_process_is_locked_out(tmp_path):
    with MemoryStore(tmp_path / "m"):
        with pytest.raises(StoreLocked, match=str(tmp_path / "m")):
            MemoryStore(tmp_path / "m")
    with MemoryStore(tmp_path / "m") as again:  # free once closed
        assert again.perceptual.counters()["views"] == 0


def test_another_process_holding_the_store_gives_store_locked(tmp_path):
    path = tmp_path / "m"
    code = textwrap.dedent(f"""
        import sys, time
        from graspling.memory import MemoryStore
        s = MemoryStore({str(path)!r})
        print("held", flush=True)
        sys.stdin.readline()
        s.close()
        print("released", flush=True)
    """)
    proc = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, cwd=tmp_path, text=True)
    try:
        assert proc.stdout.readline().strip() == "held"
        t0 = time.monotonic()
        with pytest.raises(StoreLocked, match=f"{path}.*held by another process"):
            MemoryStore(path, lock_timeout=0.2)
        assert time.monotonic() - t0 >= 0.2  # it did retry for the timeout
        proc.stdin.write("\n")
        proc.stdin.flush()
        assert proc.stdout.readline().strip() == "released"
        with MemoryStore(path, lock_timeout=5) as store:
            assert store.perceptual.categories() == []
    finally:
        proc.kill()
        proc.wait()


def test_a_store_from_a_newer_incompatible_graspling_is_refused(tmp_path):
    path = tmp_path / "m"
    MemoryStore(path).close()
    db = plyvel.DB(str(path))
    db.put(FORMAT_KEY, json.dumps({"format": STORE_FORMAT + 1, "min_reader": STORE_FORMAT + 1,
                                   "graspling": "9.0"}).encode())
    db.close()
    with pytest.raises(SchemaMismatch, match=r"Graspling 9\.0 in store format 2.*reads format 1"):
        MemoryStore(path)
    with plyvel.DB(str(path)) as db:
        # a newer format that declares itself readable by format 1 opens
        db.put(FORMAT_KEY, json.dumps({"format": STORE_FORMAT + 1,
                                       "min_reader": STORE_FORMAT}).encode())
    MemoryStore(path).close()


def test_foreign_or_damaged_databases_are_refused(tmp_path):
    foreign = tmp_path / "foreign"
    db = plyvel.DB(str(foreign), create_if_missing=True)
    db.put(b"someone", b"else")
    db.close()
    with pytest.raises(SchemaMismatch, match="not a Graspling memory store"):
        MemoryStore(foreign)
    bad = tmp_path / "bad"
    db = plyvel.DB(str(bad), create_if_missing=True)
    db.put(FORMAT_KEY, b"{not json")
    db.close()
    with pytest.raises(SchemaMismatch, match="unreadable format record"):
        MemoryStore(bad)
    (tmp_path / "file").write_text("x")
    with pytest.raises(MemoryStoreError, match="is a file"):
        MemoryStore(tmp_path / "file")
    with pytest.raises(MemoryStoreError, match="cannot open"):
        MemoryStore(tmp_path / "absent", create=False)
    for bad in (3, "", "a\x00b", b"bytes"):
        with pytest.raises(InvalidInput, match="store path"):
            MemoryStore(bad)
    for bad in (-1, float("nan"), float("inf"), "1", True):
        with pytest.raises(InvalidInput, match="lock_timeout"):
            MemoryStore(tmp_path / "t", lock_timeout=bad)
    with pytest.raises(InvalidInput, match="cache_mb"):
        MemoryStore(tmp_path / "t", cache_mb=0)


def test_every_use_after_close_is_store_closed(tmp_path):
    store = MemoryStore(tmp_path / "m")
    store.perceptual.teach_view("mug", np.ones(3), "v")
    pm, wm = store.perceptual, store.working
    store.close()
    store.close()  # twice is harmless
    assert store.closed and "closed" in repr(store)
    calls = [lambda: pm.teach_view("mug", np.ones(3), "w"), pm.counters, pm.views,
             pm.categories, lambda: pm.load_model("x"), lambda: pm.save_model("x", {"a": 1}),
             lambda: pm.snapshot().__enter__(), lambda: pm.export_to(tmp_path / "e"),
             lambda: wm.put_object(1, {}), wm.objects, lambda: wm.record_grasp({"success": True}),
             wm.grasp_trials, lambda: pm.bulk().__enter__()]
    for call in calls:
        with pytest.raises(StoreClosed, match="closed"):
            call()


def test_a_snapshot_used_after_close_is_store_closed(tmp_path):
    store = MemoryStore(tmp_path / "m")
    store.perceptual.teach_view("mug", np.ones(3), "v")
    with store.perceptual.snapshot() as snap:
        assert snap.count() == 1
        store.close()
        with pytest.raises(StoreClosed):
            snap.views()


def test_close_waits_for_a_write_in_flight(tmp_path):
    store = MemoryStore(tmp_path / "m")
    entered, done = threading.Event(), []

    def slow_bulk():
        with store.perceptual.bulk(sync=True):
            store.perceptual.teach_view("mug", np.ones(3), "v")
            entered.set()
            time.sleep(0.2)
        done.append(True)

    t = threading.Thread(target=slow_bulk)
    t.start()
    entered.wait(5)
    store.close()  # must not pull the database from under the bulk write
    t.join(5)
    assert done == [True]
    with MemoryStore(tmp_path / "m") as again:
        assert again.perceptual.count() == 1
