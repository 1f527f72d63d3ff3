"""Speed of ``graspling acquire`` with the Perceptual Memory on, beside the in-memory run.

In one process, after one object acquired to warm up (numba, Open3D and pybullet
start-up, paid once per process by either run), the same objects with the same seed:

- **in memory**: acquire every object in simulation, quantise, learn online
  (``run_acquisition(memory=None)``);
- **memory on**: the same into a fresh LevelDB store (``--memory``): every object's
  senses and raw signals, the codebooks, every object's histograms with the learner
  state after it, each a synced batch; the seconds spent inside the memory's calls
  are timed apart, with the bytes each kind of record takes;
- **resume of a complete memory**: a run started again on the finished store
  (reads every record back, acquires and learns nothing): the cost of the check a
  restarted run makes before it goes on.

Both runs must give the same histograms and model (checked). Wall and CPU seconds;
the whole-run difference is within the simulator's run-to-run noise on a shared
machine, so the memory's own seconds are the figure to read.

Measured on the 2-core development machine (shared with other jobs): the quick
configuration, 4 objects: 30.9 s in memory, 31.0 s with the memory on, of which
0.065 s inside the memory's calls (0.2 %; 3.9 MB of records); the default one
(4 views, 5 grasps), 3 objects: 47.0 s and 41.2 s (simulator noise), 0.061 s in
the memory; a restart on a complete memory reads it all back in 0.02 s.

    .venv/bin/python benchmarks/acquisition.py --out out/bench
    .venv/bin/python benchmarks/acquisition.py --objects 6 --full --out out/bench
"""

from __future__ import annotations

import argparse
import functools
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
from graspling.evaluation.acquisition import AcquireConfig, acquire_in_new_world, select_specs
from graspling.evaluation.acquisition_memory import MODALITIES, run_acquisition
from graspling.evaluation.reporting import run_record, write_json
from graspling.memory import MemoryStore
from graspling.sim.objects import load_library

QUICK = {"n_views": 1, "n_grasps": 2, "shake_cycles": 2, "visual_words": 10, "haptic_words": 4,
         "audio_words": 8}
MEMORY_CALLS = ("begin_acquisition", "acquired_objects", "store_acquired", "quantisation",
                "store_quantisation", "learned_objects", "load_model", "store_learned")


def timed(fn):
    start, cpu = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - start, time.process_time() - cpu


def instrument(pm) -> dict[str, list[float]]:
    """Time every call of the memory the acquisition makes (wrapping the instance's methods)."""
    seconds: dict[str, list[float]] = {name: [] for name in MEMORY_CALLS}
    for name in MEMORY_CALLS:
        method = getattr(pm, name)

        @functools.wraps(method)
        def wrapper(*args, _method=method, _name=name, **kwargs):
            start = time.perf_counter()
            try:
                return _method(*args, **kwargs)
            finally:
                seconds[_name].append(time.perf_counter() - start)
        setattr(pm, name, wrapper)
    return seconds


def record_bytes(path: Path) -> dict[str, int]:
    with MemoryStore(path) as store:
        out: dict[str, int] = {}
        for key, value in store._db.iterator():
            parts = key.split(b"/")
            kind = (b"acq/" + parts[2] if key.startswith(b"pm/acq/") else parts[1]).decode()
            out[kind] = out.get(kind, 0) + len(key) + len(value)
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--objects", default="ball_1,can_1,mug_1,book_1",
                        help="a count or comma-separated names of the builtin library")
    parser.add_argument("--full", action="store_true",
                        help="the default AcquireConfig (4 views, 5 grasps) instead of the quick one")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    cfg = AcquireConfig() if args.full else AcquireConfig(**QUICK)
    specs = select_specs(load_library("builtin"), args.objects)
    warm = [s for s in load_library("builtin") if s.name not in {x.name for x in specs}][0]
    _, warm_s, _ = timed(lambda: acquire_in_new_world("builtin", warm.name, cfg, 1))

    plain, plain_s, plain_cpu = timed(lambda: run_acquisition("builtin", specs, cfg, args.seed))
    folder = Path(tempfile.mkdtemp(prefix="acq-bench-"))
    try:
        with MemoryStore(folder / "mem") as store:
            calls = instrument(store.perceptual)
            stored, mem_s, mem_cpu = timed(lambda: run_acquisition("builtin", specs, cfg, args.seed,
                                                                   memory=store.perceptual))
        with MemoryStore(folder / "mem") as store:
            resumed, resume_s, resume_cpu = timed(lambda: run_acquisition("builtin", specs, cfg, args.seed,
                                                                          memory=store.perceptual))
        sizes = record_bytes(folder / "mem")
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    for other in (stored, resumed):
        assert all(np.array_equal(plain.histograms[m], other.histograms[m]) for m in MODALITIES)
        assert np.array_equal(plain.learner.n_wk_, other.learner.n_wk_)
        assert np.array_equal(plain.thetas, other.thetas)
    memory_s = {name: {"calls": len(v), "seconds": round(sum(v), 4)} for name, v in calls.items() if v}
    n = len(specs)
    result = {
        "objects": [s.name for s in specs], "config": "full" if args.full else "quick",
        "warm_up_object_s": round(warm_s, 2),
        "in_memory": {"wall_s": round(plain_s, 2), "cpu_s": round(plain_cpu, 2),
                      "per_object_s": round(plain_s / n, 2)},
        "memory_on": {"wall_s": round(mem_s, 2), "cpu_s": round(mem_cpu, 2),
                      "per_object_s": round(mem_s / n, 2),
                      "inside_memory_calls_s": round(sum(sum(v) for v in calls.values()), 4),
                      "calls": memory_s, "bytes_by_record": sizes},
        "resume_of_complete_memory": {"wall_s": round(resume_s, 3), "cpu_s": round(resume_cpu, 3)},
    }
    result["memory_on"]["share_of_run"] = round(result["memory_on"]["inside_memory_calls_s"] / mem_s, 4)
    args.out.mkdir(parents=True, exist_ok=True)
    write_json(args.out / "acquisition.json", {**run_record("benchmarks/acquisition.py", cfg, seed=args.seed),
                                               **result})
    print(f"{n} objects ({result['config']} config), after a {warm_s:.1f} s warm-up object:")
    print(f"  in memory   {plain_s:7.2f} s wall, {plain_cpu:7.2f} s CPU ({plain_s / n:.2f} s per object)")
    print(f"  memory on   {mem_s:7.2f} s wall, {mem_cpu:7.2f} s CPU ({mem_s / n:.2f} s per object); "
          f"{result['memory_on']['inside_memory_calls_s']:.3f} s inside the memory's calls "
          f"({100 * result['memory_on']['share_of_run']:.2f} % of the run), "
          f"{sum(sizes.values()) / 1e6:.1f} MB of records")
    for name, c in memory_s.items():
        print(f"    {name:20s} {c['calls']:3d} calls {c['seconds']:8.4f} s")
    print(f"  resume of the complete memory {resume_s:.3f} s wall (reads everything back, "
          "acquires and learns nothing)")
    print(f"wrote {args.out / 'acquisition.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
