"""Speed of the memory store: our API vs plain plyvel (bytes only, and by hand) vs sqlite3.

Records are the realistic ones: a taught key view (a 90-bin histogram plus metadata:
instance, 4x4 pose, keypoint count, category model update with 90 word counts;
``PerceptualMemory.teach_view``, which writes the view, the track index entry, the
category record and the counters) and a Working Memory object with a 2,000-point
cloud (``WorkingMemory.put_object``).

What each system does, per record:

* ``graspling``: the public API with all its guarantees: validation at the edge
  (names, finite non-negative histogram, finite model update, storable values),
  the uniqueness read of the view key, the category and counters read-modify-write
  (through the store's write-through cache), msgpack encoding with the schema
  envelope and a CRC-32, the process-wide write lock and closed-store guard, one
  LevelDB write batch (synced when asked). Reads decode and check every record
  (CRC-32, schema, kind) into ``View`` objects / dicts with writeable arrays.
* ``plyvel`` ("bytes only"): the same key/value operations our store wrote,
  captured once (not timed) and replayed as prepared bytes: the storage floor,
  with no encoding or decoding at all; reads return the raw bytes.
* ``plyvel+msgpack`` ("by hand"): the same logical work written directly on plyvel
  and msgpack, without our guarantees (see ``hand_write``): arrays as a msgpack
  extension of dtype, shape and raw bytes; the uniqueness read; the category record
  and counters kept in a dict and re-encoded on every teach; one write batch per
  teach (or one for all). Reads unpack with ``frombuffer`` + copy into dicts.
* ``sqlite3``: the captured operations on ``kv(key BLOB PRIMARY KEY, value BLOB)
  WITHOUT ROWID``, WAL journal, ``synchronous=FULL`` when synced and ``OFF`` when
  not, one transaction per record or one for all.

Write modes: one batch per record or one batch for all; synced or not. Reads: a
point lookup and a prefix scan (views of one category; all objects). Every figure
is the median of ``--repeats`` runs (each write run on a fresh store), timed both
as wall clock (``perf_counter``) and CPU (``process_time``, which counts every
thread of the process, LevelDB's compaction thread included, but not time waiting
for the disk or for other processes). On a busy machine the CPU ratios are the
fairer comparison of work done; synced writes are bound by ``fsync`` and only
their wall time says how long a caller waits. The load average at start and end
is recorded. Output: ``memory.json`` and ``memory.png`` in ``--out``.

Usage: ``.venv/bin/python benchmarks/memory.py --out out/bench``
"""

from __future__ import annotations

import argparse
import os
import shutil
import sqlite3
import statistics
import struct
import sys
import tempfile
import time
from pathlib import Path

import msgpack
import numpy as np
import plyvel
from graspling.evaluation.reporting import prepare_out, pyplot, run_record, write_json
from graspling.memory import MemoryStore
from graspling.memory import keys as K

N_CATEGORIES = 10


def make_views(n: int, seed: int) -> list[dict]:
    rng = np.random.default_rng(seed)
    counts: dict[str, np.ndarray] = {}
    out = []
    for i in range(n):
        cat = f"category_{i % N_CATEGORIES}"
        h = rng.integers(0, 12, 90).astype(np.float64)
        counts[cat] = counts.get(cat, np.zeros(90)) + h
        out.append({"category": cat, "histogram": h, "view_id": f"{cat}_view_{i:06d}",
                    "metadata": {"instance": f"{cat}_{i % 4}", "pose": rng.random((4, 4)),
                                 "n_keypoints": int(rng.integers(40, 200)), "frame": i},
                    "model_update": {"word_counts": counts[cat].copy()}, "track_id": i})
    return out


def make_objects(n: int, seed: int) -> list[tuple[int, dict]]:
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        cloud = rng.random((2000, 3)) * 0.1
        out.append((i, {"label": f"category_{i % N_CATEGORIES}", "cloud": cloud,
                        "center": cloud.mean(0), "main_axis": np.array([0.0, 0.0, 1.0]),
                        "box_extent": np.ptp(cloud, axis=0), "box_rotation": np.eye(3)}))
    return out


class Timing:
    """Wall-clock and CPU seconds of one run (CPU time is less disturbed by a busy machine)."""

    def __init__(self, wall: float, cpu: float) -> None:
        self.wall, self.cpu = wall, cpu

    @classmethod
    def start(cls) -> Timing:
        return cls(time.perf_counter(), time.process_time())

    def stop(self) -> Timing:
        return Timing(time.perf_counter() - self.wall, time.process_time() - self.cpu)


# -- the systems -----------------------------------------------------------------
# "plyvel+msgpack" is the same logical work written by hand on plain plyvel and
# msgpack, the way one would without the memory package: numpy arrays as a msgpack
# extension (dtype, shape, raw bytes; frombuffer + copy on reading), the uniqueness
# read of the view key, the category record's read-modify-write (kept in a dict, as
# our store caches it), the counters, one write batch per teach. It has none of our
# guarantees: no validation of the inputs, no CRC-32 or schema envelope, no write
# lock or closed-store guard, no CorruptRecord on bad data.
def _np_default(value):
    if isinstance(value, np.ndarray):
        dtype = value.dtype.str.encode()
        head = bytes((len(dtype),)) + dtype + bytes((value.ndim,)) + struct.pack(
            f"<{value.ndim}Q", *value.shape)
        return msgpack.ExtType(1, head + value.tobytes())
    raise TypeError(f"cannot pack {type(value).__name__}")


def _np_ext_hook(code, data):
    n = data[0]
    ndim = data[1 + n]
    shape = struct.unpack_from(f"<{ndim}Q", data, 2 + n)
    dtype = np.dtype(data[1:1 + n].decode())
    return np.frombuffer(data, dtype=dtype, offset=2 + n + 8 * ndim).reshape(shape).copy()


def hand_packb(value) -> bytes:
    return msgpack.packb(value, default=_np_default, use_bin_type=True)


def hand_unpackb(raw: bytes):
    return msgpack.unpackb(raw, ext_hook=_np_ext_hook, raw=False)


def hand_write(path: Path, kind: str, records: list, batched: bool, sync: bool) -> Timing:
    db = plyvel.DB(str(path), create_if_missing=True)
    try:
        cats: dict[bytes, dict] = {}
        counters = {"views": 0, "categories": 0, "teaches": 0, "corrections": 0}
        outer = db.write_batch(sync=sync) if batched else None

        def teach(r):
            cat, vid = r["category"].encode(), r["view_id"].encode()
            vkey = K.view_key(cat, vid)
            if db.get(vkey) is not None:
                raise ValueError("view taught twice")
            view = hand_packb({"category": r["category"], "view_id": r["view_id"],
                               "histogram": r["histogram"], "metadata": r["metadata"],
                               "track_id": r["track_id"], "correction": False,
                               "time_ns": time.time_ns()})
            old = cats.get(cat)
            record = {"name": r["category"], "n_views": 1, "model": dict(r["model_update"])} \
                if old is None else {**old, "n_views": old["n_views"] + 1,
                                     "model": {**old["model"], **r["model_update"]}}
            cats[cat] = record
            counters["views"] += 1
            counters["teaches"] += 1
            counters["categories"] += old is None
            wb = outer if batched else db.write_batch(sync=sync)
            wb.put(vkey, view)
            wb.put(K.track_key(r["track_id"], cat, vid), b"")
            wb.put(K.category_key(cat), hand_packb(record))
            wb.put(K.COUNTERS, hand_packb(counters))
            if not batched:
                wb.write()

        def put(r):
            raw = hand_packb({**r[1], "track_id": r[0]})
            if batched:
                outer.put(K.object_key(r[0]), raw)
            else:
                db.put(K.object_key(r[0]), raw, sync=sync)

        one = teach if kind == "view" else put
        clock = Timing.start()
        for r in records:
            one(r)
        if batched:
            outer.write()
        return clock.stop()
    finally:
        db.close()


def ours_write(path: Path, kind: str, records: list, batched: bool, sync: bool) -> Timing:
    with MemoryStore(path) as store:
        pm, wm = store.perceptual, store.working
        if kind == "view":
            def one(r):
                pm.teach_view(r["category"], r["histogram"], r["view_id"], r["metadata"],
                              r["model_update"], track_id=r["track_id"], sync=sync)
        else:
            def one(r):
                wm.put_object(r[0], r[1], sync=sync)
        clock = Timing.start()
        if batched:
            with store.bulk(sync=sync):
                for r in records:
                    one(r)
        else:
            for r in records:
                one(r)
        return clock.stop()


def capture_ops(path: Path, kind: str, records: list, batched: bool) -> list[list]:
    """The key/value operations our store writes for ``records`` (one list per batch)."""
    with MemoryStore(path) as store:
        store._trace = []
        pm, wm = store.perceptual, store.working
        ctx = store.bulk() if batched else _null()
        with ctx:
            for r in records:
                if kind == "view":
                    pm.teach_view(r["category"], r["histogram"], r["view_id"], r["metadata"],
                                  r["model_update"], track_id=r["track_id"], sync=False)
                else:
                    wm.put_object(r[0], r[1], sync=False)
        return store._trace


class _null:
    def __enter__(self):
        return self

    def __exit__(self, *a):
        return False


def plyvel_write(path: Path, batches: list[list], sync: bool) -> Timing:
    db = plyvel.DB(str(path), create_if_missing=True)
    try:
        clock = Timing.start()
        for ops in batches:
            if len(ops) == 1 and ops[0][1] is not None:
                db.put(ops[0][0], ops[0][1], sync=sync)
            else:
                with db.write_batch(sync=sync) as wb:
                    for key, value in ops:
                        wb.put(key, value) if value is not None else wb.delete(key)
        return clock.stop()
    finally:
        db.close()


def sqlite_open(path: Path, sync: bool) -> sqlite3.Connection:
    con = sqlite3.connect(str(path / "kv.sqlite"), isolation_level=None)
    con.execute("PRAGMA journal_mode=WAL")
    con.execute(f"PRAGMA synchronous={'FULL' if sync else 'OFF'}")
    con.execute("CREATE TABLE IF NOT EXISTS kv (key BLOB PRIMARY KEY, value BLOB) WITHOUT ROWID")
    return con


def sqlite_write(path: Path, batches: list[list], sync: bool) -> Timing:
    path.mkdir(parents=True, exist_ok=True)
    con = sqlite_open(path, sync)
    try:
        clock = Timing.start()
        for ops in batches:
            con.execute("BEGIN")
            for key, value in ops:
                if value is None:
                    con.execute("DELETE FROM kv WHERE key = ?", (key,))
                else:
                    con.execute("INSERT OR REPLACE INTO kv VALUES (?, ?)", (key, value))
            con.execute("COMMIT")
        return clock.stop()
    finally:
        con.close()


# -- reads -----------------------------------------------------------------------
def read_benchmarks(root: Path, views: list[dict], objects: list, repeats: int) -> dict:
    store_path, raw_path, sql_path = root / "r_ours", root / "r_raw", root / "r_sql"
    batches = capture_ops(store_path, "view", views, batched=True)
    batches += capture_ops(root / "r_tmp", "object", objects, batched=True)
    ours_write(store_path, "object", objects, batched=True, sync=False)
    plyvel_write(raw_path, batches, sync=False)
    sqlite_write(sql_path, batches, sync=False)
    hand_path = root / "r_hand"
    hand_write(hand_path, "view", views, batched=True, sync=False)
    hand_write(hand_path, "object", objects, batched=True, sync=False)
    rng = np.random.default_rng(5)
    view_order = rng.permutation(len(views))
    obj_order = rng.permutation(len(objects))
    cats = [f"category_{k}" for k in range(N_CATEGORIES)]
    vkeys = [K.view_key(views[i]["category"].encode(), views[i]["view_id"].encode())
             for i in view_order]
    okeys = [K.object_key(objects[i][0]) for i in obj_order]
    results = {}
    with MemoryStore(store_path) as store:
        pm, wm = store.perceptual, store.working
        db = plyvel.DB(str(raw_path))
        hdb = plyvel.DB(str(hand_path))
        con = sqlite_open(sql_path, sync=False)
        q_get = "SELECT value FROM kv WHERE key = ?"
        q_scan = "SELECT key, value FROM kv WHERE key >= ? AND key < ?"

        def sql_scan(prefix):
            return con.execute(q_scan, (prefix, _end(prefix))).fetchall()

        cases = {
            "view get": (len(vkeys),
                         lambda: [pm.view(views[i]["category"], views[i]["view_id"])
                                  for i in view_order],
                         lambda: [db.get(k) for k in vkeys],
                         lambda: [hand_unpackb(hdb.get(k)) for k in vkeys],
                         lambda: [con.execute(q_get, (k,)).fetchone() for k in vkeys]),
            "views of a category (scan)": (len(views),
                                           lambda: [pm.views(c) for c in cats],
                                           lambda: [list(db.iterator(prefix=K.view_prefix(
                                               c.encode()))) for c in cats],
                                           lambda: [[hand_unpackb(v) for _, v in hdb.iterator(
                                               prefix=K.view_prefix(c.encode()))]
                                               for c in cats],
                                           lambda: [sql_scan(K.view_prefix(c.encode()))
                                                    for c in cats]),
            "object get (2,000 points)": (len(okeys),
                                          lambda: [wm.get_object(objects[i][0])
                                                   for i in obj_order],
                                          lambda: [db.get(k) for k in okeys],
                                          lambda: [hand_unpackb(hdb.get(k)) for k in okeys],
                                          lambda: [con.execute(q_get, (k,)).fetchone()
                                                   for k in okeys]),
            "all objects (scan)": (len(objects), wm.objects,
                                   lambda: list(db.iterator(prefix=K.OBJECT)),
                                   lambda: {int(k[len(K.OBJECT):], 16): hand_unpackb(v)
                                            for k, v in hdb.iterator(prefix=K.OBJECT)},
                                   lambda: sql_scan(K.OBJECT)),
        }
        # The systems must have read the same data, or the timing compares nothing.
        assert len(pm.views()) == len(views) and len(wm.objects()) == len(objects)
        assert db.get(vkeys[0]) == store._reader().get(vkeys[0])
        assert con.execute(q_get, (vkeys[0],)).fetchone()[0] == db.get(vkeys[0])
        hand_view = hand_unpackb(hdb.get(vkeys[0]))
        assert np.array_equal(hand_view["histogram"], pm.view(
            views[view_order[0]]["category"], views[view_order[0]]["view_id"]).histogram)
        for name, (n, ours, raw, hand, sql) in cases.items():
            times = {"graspling": [], "plyvel": [], "plyvel+msgpack": [], "sqlite3": []}
            for _ in range(repeats):
                for label, fn in (("graspling", ours), ("plyvel", raw), ("plyvel+msgpack", hand),
                                  ("sqlite3", sql)):
                    clock = Timing.start()
                    fn()
                    times[label].append(clock.stop())
            results[name] = _summary(n, times)
        db.close()
        hdb.close()
        con.close()
    return results


def _end(prefix: bytes) -> bytes:
    return prefix[:-1] + bytes((prefix[-1] + 1,))


def _summary(n: int, times: dict[str, list[Timing]]) -> dict:
    med = {k: statistics.median(t.wall for t in v) for k, v in times.items()}
    cpu = {k: statistics.median(t.cpu for t in v) for k, v in times.items()}
    return {"records": n,
            "ops_per_s": {k: n / t for k, t in med.items()},
            "median_wall_s": med,
            "median_cpu_s": cpu,
            # against prepared bytes: the storage floor (no encoding at all)
            "overhead_vs_plyvel": med["graspling"] / med["plyvel"],
            "cpu_overhead_vs_plyvel": cpu["graspling"] / max(cpu["plyvel"], 1e-9),
            # against the same logical work by hand (encoding, read-modify-write)
            "overhead_vs_plyvel_msgpack": med["graspling"] / med["plyvel+msgpack"],
            "cpu_overhead_vs_plyvel_msgpack": cpu["graspling"] / max(cpu["plyvel+msgpack"],
                                                                     1e-9),
            "speed_vs_sqlite3": med["sqlite3"] / med["graspling"]}


def _print(name: str, r: dict) -> None:
    ops = r["ops_per_s"]
    print(f"{name:50s} ours {ops['graspling']:8.0f}/s | bytes only {ops['plyvel']:8.0f}/s "
          f"x{r['overhead_vs_plyvel']:5.2f} (cpu x{r['cpu_overhead_vs_plyvel']:5.2f}) | "
          f"plyvel+msgpack {ops['plyvel+msgpack']:8.0f}/s x{r['overhead_vs_plyvel_msgpack']:5.2f} "
          f"(cpu x{r['cpu_overhead_vs_plyvel_msgpack']:5.2f}) | sqlite3 {ops['sqlite3']:8.0f}/s",
          flush=True)


def write_benchmarks(root: Path, views: list[dict], objects: list, repeats: int,
                     sync_n: int) -> dict:
    results = {}
    modes = [(False, False), (True, False), (False, True), (True, True)]  # (batched, sync)
    for kind, records in (("view", views), ("object", objects)):
        for batched, sync in modes:
            recs = records if batched or not sync else records[:sync_n]
            name = (f"{'teach view' if kind == 'view' else 'put object (2,000 points)'}, "
                    f"{'one batch for all' if batched else 'one batch each'}, "
                    f"{'sync' if sync else 'no sync'}")
            batches = capture_ops(root / f"cap_{kind}_{batched}_{sync}", kind, recs, batched)
            times = {"graspling": [], "plyvel": [], "plyvel+msgpack": [], "sqlite3": []}
            for rep in range(repeats):
                for label, fn in (("graspling", lambda p: ours_write(p, kind, recs, batched, sync)),
                                  ("plyvel", lambda p: plyvel_write(p, batches, sync)),
                                  ("plyvel+msgpack",
                                   lambda p: hand_write(p, kind, recs, batched, sync)),
                                  ("sqlite3", lambda p: sqlite_write(p, batches, sync))):
                    path = root / f"w_{label}_{kind}_{batched}_{sync}_{rep}"
                    times[label].append(fn(path))
                    shutil.rmtree(path, ignore_errors=True)
            results[name] = _summary(len(recs), times) | {
                "kind": kind, "batched": batched, "sync": sync,
                "bytes_per_record": sum(len(k) + len(v or b"") for ops in batches
                                        for k, v in ops) / len(recs)}
            _print(name, results[name])
    return results


def plot(results: dict, path: Path) -> None:
    plt = pyplot()
    names = list(results)
    fig, ax = plt.subplots(figsize=(12, 0.6 * len(names) + 1.5))
    y = np.arange(len(names))
    systems = {"graspling": ("#1f77b4", "graspling"),
               "plyvel": ("#7f7f7f", "plyvel, bytes only (same bytes, no encoding)"),
               "plyvel+msgpack": ("#2ca02c", "plyvel+msgpack by hand (same logical work)"),
               "sqlite3": ("#ff7f0e", "sqlite3 (same bytes)")}
    h = 0.2
    for j, (system, (color, label)) in enumerate(systems.items()):
        vals = [results[n]["ops_per_s"][system] for n in names]
        ax.barh(y + (j - 1.5) * h, vals, height=h, color=color, label=label)
    for i, n in enumerate(names):
        r = results[n]
        ax.text(r["ops_per_s"]["graspling"] * 1.1, i - 1.5 * h,
                f"cpu x{r['cpu_overhead_vs_plyvel']:.2f} of bytes only, "
                f"x{r['cpu_overhead_vs_plyvel_msgpack']:.2f} of by hand", va="center",
                fontsize=7)
    ax.set_xscale("log")
    ax.set_yticks(y)
    ax.set_yticklabels(names, fontsize=8)
    ax.invert_yaxis()
    ax.set_xlabel("records per second, wall clock (log scale; higher is better)")
    ax.set_title("Graspling memory store vs plain plyvel and sqlite3 (median of repeats; "
                 "labels: CPU-time ratios)")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.07), ncol=2, fontsize=8)
    ax.grid(axis="x", which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--views", type=int, default=2000)
    parser.add_argument("--objects", type=int, default=300)
    parser.add_argument("--sync-records", type=int, default=150,
                        help="records of the synced one-batch-each runs (each waits for disk)")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="out/bench")
    args = parser.parse_args(argv)
    out = prepare_out(args.out)
    load_start = os.getloadavg()
    views = make_views(args.views, args.seed)
    objects = make_objects(args.objects, args.seed + 1)
    root = Path(tempfile.mkdtemp(prefix="graspling_bench_memory_"))
    t0 = time.perf_counter()
    try:
        writes = write_benchmarks(root, views, objects, args.repeats, args.sync_records)
        reads = read_benchmarks(root, views, objects, args.repeats)
    finally:
        shutil.rmtree(root, ignore_errors=True)
    for name, r in reads.items():
        _print(name, r)
    results = {f"write: {k}": v for k, v in writes.items()} | {
        f"read: {k}": v for k, v in reads.items()}
    write_json(out / "memory.json", {**run_record("benchmarks/memory.py", vars(args),
                                                  seed=args.seed),
                                     "seconds": time.perf_counter() - t0,
                                     "load_average_1_5_15": os.getloadavg(),
                                     "load_average_at_start": load_start,
                                     "cpus": os.cpu_count(), "results": results})
    plot(results, out / "memory.png")
    print(f"wrote {out / 'memory.json'} and {out / 'memory.png'} "
          f"({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
