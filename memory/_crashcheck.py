"""Kill-and-reopen check: acknowledged teach events survive SIGKILL, whole or not at all.

A child process (``python -m memory._crashcheck child PATH``) performs numbered
teach events, each one synced write batch (the view with a point cloud in its
metadata, the track index entry, the category model, the counters and a learner
state), and prints the event number after the write returns. The parent kills it
with SIGKILL at a random moment, reopens the store and checks that

* every acknowledged event is present, and the present events are exactly
  ``0 .. n-1`` (at most one more than acknowledged: the one in flight);
* every present event is whole: its view, histogram, cloud and track index entry;
* the category models equal the sum of their present events' histograms, and the
  counters and the learner state equal the number of events.

Used by ``tests/memory/test_crash.py`` (20 kills) and ``scripts/soak_memory.py``.
"""

from __future__ import annotations

import dataclasses
import logging
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

N_CATEGORIES = 5
N_BINS = 90
LEARNER = "crash_learner"

log = logging.getLogger(__name__)


def event_histogram(i: int) -> np.ndarray:
    return np.random.default_rng(i).integers(0, 5, N_BINS).astype(np.float64)


def event_cloud(i: int) -> np.ndarray:
    n = 200 + (i % 7) * 300  # 200 .. 2000 points, so writes vary in length
    return np.random.default_rng(10_000_000 + i).random((n, 3))


def event_category(i: int) -> str:
    return f"c{i % N_CATEGORIES}"


def child(path: str) -> None:
    from . import MemoryStore

    store = MemoryStore(path, lock_timeout=10.0)
    pm = store.perceptual
    start = pm.counters()["teaches"]
    models = pm.category_models()
    counts = {c: models[c].model["word_counts"] if c in models else np.zeros(N_BINS)
              for c in (event_category(k) for k in range(N_CATEGORIES))}
    total = pm.load_model(LEARNER)["sum"] if start else np.zeros(N_BINS)
    sys.stdout.write(f"ready {start}\n")
    sys.stdout.flush()
    i = start
    while True:
        h = event_histogram(i)
        cat = event_category(i)
        counts[cat] = counts[cat] + h
        total = total + h
        pm.teach_view(cat, h, f"e{i:07d}", {"event": i, "cloud": event_cloud(i)},
                      model_update={"word_counts": counts[cat], "last_event": i},
                      track_id=i, correction=bool(i % 3 == 0),
                      learner=(LEARNER, {"events": i + 1, "sum": total}), sync=True)
        # The acknowledgement (the batch is on disk): one write call, one pipe write.
        sys.stdout.write(f"{i}\n")
        sys.stdout.flush()
        i += 1


@dataclasses.dataclass
class CrashReport:
    kills: int = 0
    acknowledged: int = 0          # events the children acknowledged, in total
    persisted: int = 0             # events in the store at the end
    in_flight_persisted: int = 0   # kills where the unacknowledged event had landed
    failures: list = dataclasses.field(default_factory=list)
    seconds: float = 0.0
    kill_delays_ms: list = dataclasses.field(default_factory=list)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def verify(path: str | Path, acked_max: int, checked_upto: int) -> tuple[int, list[str]]:
    """Reopen the store and check it; returns (events present, problems found)."""
    from graspling.errors import MemoryStoreError

    problems: list[str] = []
    try:
        return _verify(path, acked_max, checked_upto, problems), problems
    except MemoryStoreError as exc:  # an unreadable record is a failure to report, too
        problems.append(f"{type(exc).__name__}: {exc}")
        return -1, problems


def _verify(path, acked_max: int, checked_upto: int, problems: list[str]) -> int:
    from . import MemoryStore

    with MemoryStore(path, lock_timeout=10.0) as store, store.perceptual.snapshot() as pm:
        counters = pm.counters()
        views = pm.views()
        events = sorted(int(v.view_id[1:]) for v in views)
        n = len(events)
        if events != list(range(n)):
            problems.append(f"events present are not 0..{n - 1}: gaps or extras")
        if acked_max >= n:
            problems.append(f"acknowledged event {acked_max} is missing ({n} present)")
        if n > acked_max + 2:
            problems.append(f"{n} events present but only up to {acked_max} acknowledged")
        expect = {"views": n, "teaches": n, "categories": min(n, N_CATEGORIES),
                  "corrections": len(range(0, n, 3))}
        if counters != expect:
            problems.append(f"counters {counters} != {expect}")
        sums = {event_category(k): np.zeros(N_BINS) for k in range(min(n, N_CATEGORIES))}
        for v in views:
            i = int(v.view_id[1:])
            h = event_histogram(i)
            sums[v.category] += h
            if v.category != event_category(i) or not np.array_equal(v.histogram, h):
                problems.append(f"event {i}: wrong histogram or category")
            if v.track_id != i or v.metadata.get("event") != i:
                problems.append(f"event {i}: wrong track id or metadata")
            if i >= checked_upto and not np.array_equal(v.metadata["cloud"], event_cloud(i)):
                problems.append(f"event {i}: cloud differs")
        for i in range(checked_upto, n):
            if [v.view_id for v in pm.views_of_track(i)] != [f"e{i:07d}"]:
                problems.append(f"event {i}: track index entry missing")
        for cat, model in pm.category_models().items():
            if not np.array_equal(model.model["word_counts"], sums.get(cat)):
                problems.append(f"category {cat}: model != sum of its views")
            if model.n_views != sum(1 for v in views if v.category == cat):
                problems.append(f"category {cat}: n_views {model.n_views} is wrong")
        if n:
            state = pm.load_model(LEARNER)
            if state["events"] != n or not np.array_equal(state["sum"], sum(sums.values())):
                problems.append(f"learner state says {state['events']} events, {n} present")
    return n


def run(path: str | Path, kills: int, seed: int = 0, max_delay: float = 0.12,
        timeout: float = 30.0) -> CrashReport:
    """Kill a teaching child ``kills`` times at random moments, verifying after each."""
    rng = np.random.default_rng(seed)
    report = CrashReport()
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    t0 = time.perf_counter()
    checked_upto = 0
    acked_max = -1
    for _ in range(kills):
        # Unbuffered pipes: readline must not read ahead into a buffer that
        # communicate() (which reads the file descriptors directly) would never see.
        proc = subprocess.Popen([sys.executable, "-m", "graspling.memory._crashcheck", "child", str(path)],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env,
                                bufsize=0)
        try:
            first = proc.stdout.readline()
            if not first.startswith(b"ready"):
                raise RuntimeError(f"child did not start: {first!r} "
                                   f"{proc.stderr.read().decode(errors='replace')[-2000:]}")
            if int(first.split()[1]) != acked_max + 1:
                report.failures.append(f"kill {report.kills + 1}: child resumed at "
                                       f"{first.split()[1]!r}, store had {acked_max + 1}")
            acked = [int(proc.stdout.readline())]  # wait for the first acknowledged event
            delay = float(rng.uniform(0.0, max_delay))
            time.sleep(delay)
            proc.send_signal(signal.SIGKILL)
            out, err = proc.communicate(timeout=timeout)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        report.kills += 1
        report.kill_delays_ms.append(round(delay * 1000, 2))
        # A line without its newline was cut by the kill: not an acknowledgement.
        acked += [int(x) for x in out.split(b"\n")[:-1] if x.strip().isdigit()]
        report.acknowledged += len(acked)
        acked_max = max(acked)
        n, problems = verify(path, acked_max, checked_upto)
        if n == acked_max + 2:
            report.in_flight_persisted += 1
        acked_max = n - 1  # the next child continues from what is stored
        checked_upto = n
        report.failures.extend(f"kill {report.kills}: {p}" for p in problems)
        report.persisted = n
        if problems:
            log.error("kill %d: %s", report.kills, problems)
    report.seconds = round(time.perf_counter() - t0, 3)
    return report


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "child":
        child(sys.argv[2])
    else:
        sys.exit("usage: python -m memory._crashcheck child STORE_PATH")
