"""Working Memory: the world model by track id and grasp trials by time."""

from __future__ import annotations

import numpy as np
import pytest

from graspling.errors import InvalidInput, MissingRecord
from graspling.memory import MemoryStore
from graspling.perception.types import OrientedBox


@pytest.fixture
def store(tmp_path):
    with MemoryStore(tmp_path / "mem") as s:
        yield s


def test_objects_by_track_id_in_numeric_order(store, rng):
    wm = store.working
    clouds = {}
    for tid in (300, 2, 17, 2 ** 40):
        clouds[tid] = rng.random((2000, 3))
        wm.put_object(tid, {"label": None, "cloud": clouds[tid], "center": clouds[tid].mean(0)})
    assert list(wm.objects()) == [2, 17, 300, 2 ** 40] == wm.track_ids()
    assert wm.count_objects() == 4
    got = wm.get_object(17)
    np.testing.assert_array_equal(got["cloud"], clouds[17])
    assert got["track_id"] == 17 and got["label"] is None
    assert wm.update_object(17, {"label": "mug"})["label"] == "mug"
    assert wm.get_object(17)["label"] == "mug"
    np.testing.assert_array_equal(wm.get_object(17)["cloud"], clouds[17])
    wm.remove_object(2)
    assert wm.track_ids() == [17, 300, 2 ** 40]
    assert wm.clear_objects() == 3 and wm.objects() == {}


def test_dataclass_records_are_stored_field_by_field(store):
    box = OrientedBox(center=np.array([0.1, 0.2, 0.3]), rotation=np.eye(3),
                      extent=np.array([0.05, 0.06, 0.1]))
    store.working.put_object(5, {"label": "cup", "box": box})
    back = store.working.get_object(5)["box"]
    np.testing.assert_array_equal(back["extent"], box.extent)
    np.testing.assert_array_equal(back["rotation"], np.eye(3))
    store.working.put_object(6, box)
    assert set(store.working.get_object(6)) == {"center", "rotation", "extent", "track_id"}


def test_missing_objects_and_bad_input(store):
    wm = store.working
    with pytest.raises(MissingRecord, match="track id 4"):
        wm.get_object(4)
    with pytest.raises(MissingRecord):
        wm.update_object(4, {"label": "x"})
    with pytest.raises(MissingRecord):
        wm.remove_object(4)
    for bad_tid in (-1, "3", 2.0, True, float("nan")):
        with pytest.raises(InvalidInput, match="track_id"):
            wm.put_object(bad_tid, {})
    with pytest.raises(InvalidInput, match="mapping or a dataclass"):
        wm.put_object(1, [1, 2])
    with pytest.raises(InvalidInput, match="field names must be strings"):
        wm.put_object(1, {2: "x"})
    assert wm.objects() == {}


def test_grasp_trials_in_time_order_with_ranges(store):
    wm = store.working
    stamps = [wm.record_grasp({"track_id": i, "strategy": "top", "success": i % 2 == 0,
                               "lift_height": 0.1 * i}) for i in range(6)]
    assert stamps == sorted(stamps) and len(set(stamps)) == 6
    trials = wm.grasp_trials()
    assert [t["track_id"] for t in trials] == list(range(6))
    assert [t["success"] for t in trials] == [True, False] * 3
    assert [t["track_id"] for t in wm.grasp_trials(since_ns=stamps[2])] == [2, 3, 4, 5]
    assert [t["track_id"] for t in wm.grasp_trials(stamps[1], stamps[4])] == [1, 2, 3]
    for bad in ({"strategy": "top"}, {"success": 1}, {"success": "yes"}):
        with pytest.raises(InvalidInput, match="success"):
            wm.record_grasp(bad)
    assert len(wm.grasp_trials()) == 6


def test_grasp_keys_keep_increasing_after_reopening(tmp_path):
    with MemoryStore(tmp_path / "m") as store:
        future = 2 ** 62  # as if the clock was far ahead in the last session
        store.working._last_ns = future
        store.working.record_grasp({"success": True, "n": 1})
    with MemoryStore(tmp_path / "m") as store:
        t = store.working.record_grasp({"success": False, "n": 2})
        assert t > future
        assert [g["n"] for g in store.working.grasp_trials()] == [1, 2]


def test_working_snapshot(store):
    wm = store.working
    wm.put_object(1, {"label": "a"})
    with wm.snapshot() as snap:
        wm.put_object(2, {"label": "b"})
        wm.update_object(1, {"label": "z"})
        assert snap.track_ids() == [1] and snap.get_object(1)["label"] == "a"
    assert wm.track_ids() == [1, 2]
