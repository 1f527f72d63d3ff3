"""Several modules sharing one store from threads: no lost update, readers see whole batches."""

from __future__ import annotations

import threading

import numpy as np

from graspling.memory import MemoryStore

N_WRITERS, N_VIEWS, N_CATS = 4, 60, 3


def test_concurrent_writers_and_snapshot_readers(tmp_path):
    problems: list[str] = []
    stop = threading.Event()
    with MemoryStore(tmp_path / "m") as store:
        pm, wm = store.perceptual, store.working
        lock = threading.Lock()
        sums = {f"c{k}": np.zeros(8) for k in range(N_CATS)}

        def teacher(w: int) -> None:
            rng = np.random.default_rng(w)
            for i in range(N_VIEWS):
                cat = f"c{(w + i) % N_CATS}"
                h = rng.integers(0, 4, 8).astype(float)
                # The category model is read-modify-written: serialise it like a learner would.
                with lock:
                    sums[cat] = sums[cat] + h
                    pm.teach_view(cat, h, f"w{w}_{i}", {"writer": w},
                                  model_update={"word_counts": sums[cat]}, track_id=w,
                                  sync=i % 10 == 0)

        def world(w: int) -> None:
            for i in range(N_VIEWS):
                wm.put_object(100 * w + i, {"cloud": np.full((50, 3), i, float), "i": i})
                if i % 5 == 0:
                    wm.record_grasp({"track_id": 100 * w + i, "success": True}, sync=False)

        def reader() -> None:
            while not stop.is_set():
                with pm.snapshot() as snap:
                    counters = snap.counters()
                    views = snap.views()
                    models = snap.category_models()
                if counters["views"] != len(views) or counters["teaches"] != len(views):
                    problems.append(f"counters {counters} with {len(views)} views")
                if sum(c.n_views for c in models.values()) != len(views):
                    problems.append("category n_views disagree with the views")
                for name, cat in models.items():
                    total = sum((v.histogram for v in views if v.category == name), np.zeros(8))
                    if not np.array_equal(cat.model["word_counts"], total):
                        problems.append(f"model of {name} is not the sum of its views")
                for tid, obj in wm.objects().items():
                    if not (obj["cloud"] == obj["i"]).all():
                        problems.append(f"object {tid} is torn")

        threads = [threading.Thread(target=teacher, args=(w,)) for w in range(N_WRITERS)]
        threads += [threading.Thread(target=world, args=(w,)) for w in range(2)]
        readers = [threading.Thread(target=reader) for _ in range(3)]
        for t in threads + readers:
            t.start()
        for t in threads:
            t.join(60)
        stop.set()
        for t in readers:
            t.join(60)
        assert problems == []
        assert pm.counters() == {"views": N_WRITERS * N_VIEWS, "categories": N_CATS,
                                 "teaches": N_WRITERS * N_VIEWS, "corrections": 0}
        assert wm.count_objects() == 2 * N_VIEWS
        assert len(wm.grasp_trials()) == 2 * N_VIEWS // 5
        assert [len(pm.views_of_track(w)) for w in range(N_WRITERS)] == [N_VIEWS] * N_WRITERS
        for name in sums:
            np.testing.assert_array_equal(pm.category(name).model["word_counts"], sums[name])


def test_counters_are_not_lost_without_a_caller_lock(tmp_path):
    # teach_view's own read-modify-write of the counters and n_views is atomic.
    with MemoryStore(tmp_path / "m") as store:
        pm = store.perceptual

        def teach(w: int) -> None:
            for i in range(100):
                pm.teach_view("mug", np.ones(4), f"{w}_{i}", sync=False)

        threads = [threading.Thread(target=teach, args=(w,)) for w in range(4)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(60)
        assert pm.category("mug").n_views == 400 == pm.counters()["views"] == len(pm.views())
