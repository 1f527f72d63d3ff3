"""``acquire --memory``: the acquisition through the Perceptual Memory, killed and resumed.

Most tests store acquired objects built here (every sense with numbers of the shape
the robot records: spin images, taxel loads with their Eq. 1 fits, a shake's
impulses and sound) into a memory, so that what follows acquisition (the records,
quantisation, online learning, resuming and recognition) runs without the
simulator; the slow test kills a real ``graspling acquire`` in simulation.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from graspling.errors import AcquisitionMismatch, CorruptRecord, InvalidInput, MissingRecord
from graspling.evaluation import acquisition_memory as am
from graspling.evaluation.acquisition import Acquired, AcquireConfig, select_specs
from graspling.evaluation.cli import main
from graspling.evaluation.parallel import child_seeds
from graspling.memory import MemoryStore

SET = "mug_1,ball_1,book_1,mug_2,ball_2,book_2,mug_3,ball_3"
PROTOTYPE = {"mug": 0, "ball": 1, "book": 2}
SR = 16000
QUICK = ("n_views = 1\nn_grasps = 2\nshake_cycles = 2\nvisual_words = 10\nhaptic_words = 4\n"
         "audio_words = 8\n")


def made_object(name: str, category: str, seed: int) -> Acquired:
    """An acquired object with every sense; objects of one category are alike."""
    from graspling.sim.shake import Impacts
    from graspling.sim.tactile import TactileSeries, TaxelLayout

    rng = np.random.default_rng(seed)
    p = PROTOTYPE[category]
    layout = TaxelLayout.default()
    times = np.linspace(0.0, 1.2, 150)
    tactile, series = [], []
    for g in range(2):
        forces = np.zeros((times.size, layout.n_taxels))
        forces[:, 6 * p:6 * p + 6] = (0.5 + p) * np.clip(times - 0.3, 0, None)[:, None] * \
            (1 + 0.1 * rng.random(6))
        tactile.append(TactileSeries(times, forces, layout))
        for i in range(6 * p, 6 * p + 3):
            series.append((f"grasp {g} {layout.names[i]}", times, forces[:, i],
                           np.array([0.3 + p, 8.0, -1.0, 0.2])))
    haptic = np.vstack([rng.normal([1.0 + p, 4.0 + 6 * p], 0.05, (36, 2)) for _ in range(2)])
    t = np.arange(SR) / SR
    sound = 0.002 * rng.standard_normal(SR)
    for start in (0.1, 0.4, 0.7):
        ring = t[:800]
        i = int(start * SR)
        sound[i:i + 800] += 0.5 * np.exp(-ring / 0.01) * np.sin(2 * np.pi * (900 + 2500 * p) * ring)
    n_hits = 40 + 10 * p
    impacts = Impacts(np.sort(rng.random(n_hits)), rng.random(n_hits) * 1e-3,
                      rng.integers(0, 3, n_hits), np.linspace(0, 1, 240), rng.random(240), 1 / 240)
    views = [rng.normal(p, 0.2, (50 + 5 * k, 45)) for k in range(2)]
    words = (category, category, ["red", "blue", "green"][p], "soft" if p == 1 else "hard", "quiet")
    return Acquired(name, category, spin_images=views, haptic_features=haptic, series=series,
                    tactile=tactile, sound=sound.astype(np.float32), impacts=impacts, n_beads=0,
                    words=words, timings={"visual_s": 0.5, "haptic_s": 1.0})


def quick_config(tmp_path, extra: str = ""):
    path = tmp_path / "quick.toml"
    path.write_text(QUICK + extra)
    return path, AcquireConfig.from_dict({**_toml(path)})


def _toml(path):
    import tomllib

    return tomllib.loads(path.read_text())


def stored_set(path, cfg: AcquireConfig, seed: int = 0, objects: str = SET):
    """A memory holding the run of ``objects`` with every object acquired (made here)."""
    from graspling.sim.objects import builtin_library

    specs = select_specs(builtin_library(), objects)
    seeds = child_seeds(seed, len(specs))
    with MemoryStore(path) as store:
        pm = store.perceptual
        pm.begin_acquisition(am.run_description("builtin", specs, cfg, seed))
        for i, (spec, s) in enumerate(zip(specs, seeds)):
            pm.store_acquired(i, am.object_record(made_object(spec.name, spec.category, s), s))
    return specs


def assert_same_acquired(a: Acquired, b: Acquired) -> None:
    assert (a.name, a.category, a.words, a.failures, a.n_beads, a.timings) == \
        (b.name, b.category, b.words, b.failures, b.n_beads, b.timings)
    for x, y in zip(a.spin_images, b.spin_images, strict=True):
        np.testing.assert_array_equal(x, y)
    np.testing.assert_array_equal(a.haptic_features, b.haptic_features)
    assert a.sound.dtype == b.sound.dtype == np.float32
    np.testing.assert_array_equal(a.sound, b.sound)
    for s, t in zip(a.tactile, b.tactile, strict=True):
        np.testing.assert_array_equal(s.forces, t.forces)
        np.testing.assert_array_equal(s.times, t.times)
        assert s.layout.names == t.layout.names
    assert [x[0] for x in a.series] == [y[0] for y in b.series]
    for x, y in zip(a.series, b.series, strict=True):
        np.testing.assert_array_equal(x[2], y[2])
        np.testing.assert_array_equal(x[3], y[3])
    assert a.impacts.energy() == b.impacts.energy() and a.impacts.time_step == b.impacts.time_step


def test_an_acquired_object_reads_back_whole_from_the_memory(tmp_path):
    a = made_object("mug_1", "mug", 3)
    with MemoryStore(tmp_path / "m") as store:
        pm = store.perceptual
        pm.begin_acquisition({"objects": ["mug_1"], "seed": 0})
        pm.store_acquired(0, am.object_record(a, 11))
        with pytest.raises(InvalidInput, match="already stored"):
            pm.store_acquired(0, am.object_record(a, 11))
        with pytest.raises(InvalidInput, match="is 'mug_1', not 'cup_1'"):
            pm.store_acquired(0, am.object_record(made_object("cup_1", "mug", 3), 11))
    with MemoryStore(tmp_path / "m") as store:
        record = store.perceptual.acquired_objects()[0]
    assert record["raw_file"] == "raw/mug_1.npz" and record["seed"] == 11
    assert_same_acquired(am.acquired_from_record(record, 0), a)
    del record["sound"]
    with pytest.raises(CorruptRecord, match="'pm/acq/obj/0000000000000000' lacks the field 'sound'"):
        am.acquired_from_record(record, 0)


def test_a_memory_holding_another_run_is_refused_naming_the_difference(tmp_path):
    from graspling.sim.objects import builtin_library

    _, cfg = quick_config(tmp_path)
    stored_set(tmp_path / "m", cfg, seed=0, objects="mug_1,ball_1")
    specs = select_specs(builtin_library(), "mug_1,ball_1")
    with MemoryStore(tmp_path / "m") as store:
        with pytest.raises(AcquisitionMismatch, match=r"seed: stored 0, asked 5"):
            am.run_acquisition("builtin", specs, cfg, 5, memory=store.perceptual)
        with pytest.raises(AcquisitionMismatch, match=r"config\.n_views: stored 1, asked 2"):
            am.run_acquisition("builtin", specs, cfg.replace(n_views=2), 0, memory=store.perceptual)
        with pytest.raises(AcquisitionMismatch, match=r"objects\[1\]: stored 'ball_1', asked 'book_1'"):
            am.run_acquisition("builtin", select_specs(builtin_library(), "mug_1,book_1"), cfg, 0,
                               memory=store.perceptual)
        # nothing of the refused runs was written
        assert sorted(store.perceptual.acquired_objects()) == [0, 1]
        assert store.perceptual.quantisation() is None


def test_a_garbled_record_is_named_by_its_key(tmp_path):
    from graspling.sim.objects import builtin_library

    _, cfg = quick_config(tmp_path)
    stored_set(tmp_path / "m", cfg, objects="mug_1,ball_1")
    with MemoryStore(tmp_path / "m") as store:
        key = b"pm/acq/obj/%016x" % 1
        raw = bytearray(store._db.get(key))
        raw[len(raw) // 2] ^= 0xFF
        store._db.put(key, bytes(raw))
        with pytest.raises(CorruptRecord, match=r"'pm/acq/obj/0000000000000001' is garbled"):
            am.run_acquisition("builtin", select_specs(builtin_library(), "mug_1,ball_1"), cfg, 0,
                               memory=store.perceptual)


def test_the_memory_refuses_objects_learned_out_of_order(tmp_path):
    with MemoryStore(tmp_path / "m") as store:
        pm = store.perceptual
        with pytest.raises(MissingRecord, match="no acquisition run"):
            pm.store_acquired(0, {"name": "a"})
        pm.begin_acquisition({"objects": ["a", "b"], "seed": 0})
        with pytest.raises(InvalidInput, match="before object 0"):
            pm.store_learned(1, {"name": "b", "theta": np.ones(2)}, learner=("l", {"x": 1}))
        with pytest.raises(InvalidInput, match="out of the run's 2 objects"):
            pm.store_learned(2, {"name": "c"}, learner=("l", {"x": 1}))
        pm.store_learned(0, {"name": "a", "theta": np.ones(2)}, learner=("l", {"x": 1}))
        assert pm.load_model("l") == {"x": 1} and list(pm.learned_objects()) == [0]
        with pytest.raises(InvalidInput, match="an object twice"):
            pm.begin_acquisition({"objects": ["a", "a"]})


def _learned_state(path):
    with MemoryStore(path) as store:
        pm = store.perceptual
        return pm.load_model(am.LEARNER), pm.learned_objects(), pm.quantisation()


def test_learning_interrupted_resumes_to_the_uninterrupted_model(tmp_path, monkeypatch):
    from graspling.sim.objects import builtin_library

    _, cfg = quick_config(tmp_path)
    specs = stored_set(tmp_path / "whole", cfg)
    shutil.copytree(tmp_path / "whole", tmp_path / "cut")
    with MemoryStore(tmp_path / "whole") as store:
        whole = am.run_acquisition("builtin", specs, cfg, 0, memory=store.perceptual)
    assert whole.from_memory == {"acquired": len(specs), "quantised": False, "learned": 0}

    real, calls = am.learn_object, []

    def failing(*args):
        calls.append(args[-1])
        if len(calls) == 4:
            raise RuntimeError("killed while learning the fourth object")
        return real(*args)

    monkeypatch.setattr(am, "learn_object", failing)
    with MemoryStore(tmp_path / "cut") as store, pytest.raises(RuntimeError):
        am.run_acquisition("builtin", specs, cfg, 0, memory=store.perceptual)
    monkeypatch.setattr(am, "learn_object", real)
    with MemoryStore(tmp_path / "cut") as store:
        assert len(store.perceptual.learned_objects()) == 3
        resumed = am.run_acquisition("builtin", select_specs(builtin_library(), SET), cfg, 0,
                                     memory=store.perceptual)
    assert resumed.from_memory == {"acquired": len(specs), "quantised": True, "learned": 3}
    np.testing.assert_array_equal(resumed.thetas, whole.thetas)
    np.testing.assert_array_equal(resumed.learner.n_wk_, whole.learner.n_wk_)
    for m in am.MODALITIES:
        np.testing.assert_array_equal(resumed.histograms[m], whole.histograms[m])
    a, b = _learned_state(tmp_path / "whole"), _learned_state(tmp_path / "cut")
    assert a[0].keys() == b[0].keys()
    for name in a[0]:
        np.testing.assert_array_equal(a[0][name], b[0][name])
    # the objects' categories are learned: one online pass separates the three
    assert whole.online_check()["accuracy_final"] == 1.0


def test_recognition_of_a_new_object_reads_the_model_from_the_memory(tmp_path):
    _, cfg = quick_config(tmp_path)
    specs = stored_set(tmp_path / "m", cfg)
    new = made_object("ball_9", "ball", 12345)
    with MemoryStore(tmp_path / "m") as store:
        with pytest.raises(MissingRecord, match="no complete acquisition"):
            am.recognise_object(store.perceptual, new)
        am.run_acquisition("builtin", specs, cfg, 0, memory=store.perceptual)
    with MemoryStore(tmp_path / "m") as store:  # a new process would open it the same way
        seen = am.recognise_object(store.perceptual, new)
        again = am.recognise_object(store.perceptual, new)
        book = am.recognise_object(store.perceptual, made_object("book_9", "book", 999))
    assert seen.category == "ball" and book.category == "book"
    assert "ball" in seen.words and "ball" not in book.words and "book" in book.words
    np.testing.assert_array_equal(seen.theta, again.theta)
    assert seen.theta.shape == (3,) and abs(seen.theta.sum() - 1) < 1e-9


def test_recognise_needs_the_memory_and_objects_outside_the_set(tmp_path, capsys):
    args = ["acquire", "--objects", "ball_1,mug_1", "--out", str(tmp_path / "o")]
    assert main([*args, "--recognise", "ball_2"]) == 3
    assert "--recognise reads the model from the memory" in capsys.readouterr().err
    assert main([*args, "--memory", str(tmp_path / "m"), "--recognise", "mug_1,cup_1"]) == 3
    assert "['mug_1']: these objects are in the acquired set" in capsys.readouterr().err
    assert not (tmp_path / "m").exists()


def _child(args, env=None):
    return subprocess.Popen([sys.executable, "-m", "graspling.evaluation.cli", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, bufsize=0,
                            env=dict(os.environ, PYTHONUNBUFFERED="1"))


def _kill_after(proc, prefix: bytes, timeout: float = 120.0) -> list[bytes]:
    """Read the child's lines until one starts with ``prefix``, then SIGKILL it."""
    lines, deadline = [], time.monotonic() + timeout
    try:
        while time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                raise AssertionError(f"the child ended before {prefix!r}: {lines} "
                                     f"{proc.stderr.read().decode(errors='replace')[-2000:]}")
            lines.append(line)
            if line.startswith(prefix):
                proc.send_signal(signal.SIGKILL)
                break
        proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == -signal.SIGKILL
    return lines


def _outputs(folder):
    hist = np.load(folder / "histograms.npz")
    online = np.load(folder / "online_mlda.npz")
    summary = json.loads((folder / "summary.json").read_text())
    return ({k: hist[k] for k in hist.files}, {k: online[k] for k in online.files},
            {k: summary[k] for k in ("mlda_check", "online_mlda", "acquired", "lexicon")})


def assert_same_outputs(a, b):
    for x, y in zip(_outputs(a)[:2], _outputs(b)[:2]):
        assert x.keys() == y.keys()
        for k in x:
            np.testing.assert_array_equal(x[k], y[k])
    assert _outputs(a)[2] == _outputs(b)[2]


def test_a_run_killed_while_learning_resumes_to_the_uninterrupted_result(tmp_path):
    # many Gibbs sweeps per object, so that the kill lands between two learned objects
    config, cfg = quick_config(tmp_path, "online_iter = 3000\n")
    stored_set(tmp_path / "mem", cfg)
    shutil.copytree(tmp_path / "mem", tmp_path / "whole")
    args = ["acquire", "--objects", SET, "--config", str(config), "--no-progress"]
    lines = _kill_after(_child([*args, "--memory", str(tmp_path / "mem"), "--out", str(tmp_path / "a")]),
                        b"learned 1/")
    assert lines[-1].startswith(b"learned 1/8 mug_1")
    with MemoryStore(tmp_path / "mem") as store:
        learned = len(store.perceptual.learned_objects())
        assert store.perceptual.quantisation() is not None
    assert 1 <= learned < 8, "the kill came after the run had ended: nothing to resume"
    assert main([*args, "--memory", str(tmp_path / "mem"), "--out", str(tmp_path / "resumed")]) == 0
    assert main([*args, "--memory", str(tmp_path / "whole"), "--out", str(tmp_path / "whole_out")]) == 0
    summary = json.loads((tmp_path / "resumed" / "summary.json").read_text())
    assert summary["from_memory"] == {"acquired": 8, "quantised": True, "learned": learned}
    assert_same_outputs(tmp_path / "resumed", tmp_path / "whole_out")


@pytest.mark.slow
def test_acquire_killed_in_simulation_resumes_to_the_uninterrupted_run(tmp_path):
    config, _ = quick_config(tmp_path)
    args = ["acquire", "--objects", "ball_1,ball_2", "--config", str(config), "--no-progress", "--seed", "3"]
    lines = _kill_after(_child([*args, "--memory", str(tmp_path / "mem"), "--out", str(tmp_path / "a")]),
                        b"acquired 1/")
    assert lines[-1].startswith(b"acquired 1/2 ball_1")
    with MemoryStore(tmp_path / "mem") as store:
        assert sorted(store.perceptual.acquired_objects()) == [0]
    assert main([*args, "--memory", str(tmp_path / "mem"), "--out", str(tmp_path / "resumed")]) == 0
    assert main([*args, "--out", str(tmp_path / "plain")]) == 0        # no memory, never killed
    summary = json.loads((tmp_path / "resumed" / "summary.json").read_text())
    assert summary["from_memory"] == {"acquired": 1, "quantised": False, "learned": 0}
    assert_same_outputs(tmp_path / "resumed", tmp_path / "plain")
    for name in ("ball_1", "ball_2"):       # the raw-signal files, the first one from the memory
        a, b = (np.load(tmp_path / d / "raw" / f"{name}.npz") for d in ("resumed", "plain"))
        assert a.files == b.files and all(np.array_equal(a[k], b[k]) for k in a.files)
    objects = [json.loads((tmp_path / d / "objects.json").read_text()) for d in ("resumed", "plain")]
    assert [{k: v for k, v in o.items() if k != "timings_s"} for o in objects[0]] == \
        [{k: v for k, v in o.items() if k != "timings_s"} for o in objects[1]]
    # a new object recognised with the model read from the finished memory
    assert main([*args, "--memory", str(tmp_path / "mem"), "--out", str(tmp_path / "rec"),
                 "--recognise", "ball_3"]) == 0
    recognised = json.loads((tmp_path / "rec" / "recognised.json").read_text())
    assert [r["name"] for r in recognised] == ["ball_3"] and recognised[0]["category"] == "ball"
    assert "ball" in recognised[0]["words"] and abs(sum(recognised[0]["theta"]) - 1) < 1e-9
