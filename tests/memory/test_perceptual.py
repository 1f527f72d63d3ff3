"""Perceptual Memory: teaching, counters, categories, learners, dictionary, export/import."""

from __future__ import annotations

import numpy as np
import pytest

from graspling.errors import (CorruptRecord, InvalidInput, MemoryStoreError, MissingRecord,
                              SchemaMismatch, UnknownCategory)
from graspling.memory import MemoryStore
from graspling.memory import keys as K


@pytest.fixture
def store(tmp_path):
    with MemoryStore(tmp_path / "mem") as s:
        yield s


def teach_some(pm, rng, n_per=(3, 2, 4)):
    taught = {}
    for c, n in zip(("mug", "bowl", "plate"), n_per):
        counts = np.zeros(90)
        for j in range(n):
            h = rng.integers(0, 9, 90).astype(float)
            counts += h
            pm.teach_view(c, h, f"{c}_{j}", {"j": j, "pose": np.eye(4)},
                          model_update={"word_counts": counts.copy()}, track_id=10 * j + len(c),
                          correction=j == 2)
            taught[(c, f"{c}_{j}")] = h
    return taught


def test_teach_stores_view_model_and_counters_together(store, rng):
    pm = store.perceptual
    taught = teach_some(pm, rng)
    assert pm.counters() == {"views": 9, "categories": 3, "teaches": 9, "corrections": 2}
    assert pm.categories() == ["bowl", "mug", "plate"]
    assert [v.view_id for v in pm.views("mug")] == ["mug_0", "mug_1", "mug_2"]
    assert len(pm.views()) == 9 and pm.count() == 9 and pm.count("plate") == 4
    for (c, vid), h in taught.items():
        v = pm.view(c, vid)
        np.testing.assert_array_equal(v.histogram, h)
        np.testing.assert_array_equal(v.metadata["pose"], np.eye(4))
    models = pm.category_models()
    np.testing.assert_array_equal(models["bowl"].model["word_counts"],
                                  taught[("bowl", "bowl_0")] + taught[("bowl", "bowl_1")])
    assert models["plate"].n_views == 4
    assert [v.correction for v in pm.views("plate")] == [False, False, True, False]


def test_views_by_track_use_the_index(store, rng):
    pm = store.perceptual
    teach_some(pm, rng)
    # track 10*j + len(c): track 13 is mug_1 and "plate"(5) j=1 -> 15
    assert [(v.category, v.view_id) for v in pm.views_of_track(13)] == [("mug", "mug_1")]
    assert [(v.category, v.view_id) for v in pm.views_of_track(25)] == [("plate", "plate_2")]
    assert pm.views_of_track(999) == []


def test_category_names_are_exact_prefixes(store):
    pm = store.perceptual
    pm.teach_view("mug", np.ones(4), "a")
    pm.teach_view("mug2", np.ones(4), "b")
    pm.teach_view("mug/handle", np.ones(4), "c/with/slash")
    assert [v.view_id for v in pm.views("mug")] == ["a"]
    assert [v.view_id for v in pm.views("mug/handle")] == ["c/with/slash"]


def test_delete_category_removes_views_index_and_model(store, rng):
    pm = store.perceptual
    teach_some(pm, rng)
    assert pm.delete_category("mug") == 3
    assert pm.categories() == ["bowl", "plate"]
    assert pm.counters() == {"views": 6, "categories": 2, "teaches": 9, "corrections": 2}
    assert pm.views_of_track(13) == []
    assert not any(k.startswith(K.view_prefix(b"mug")) for k in store._reader().keys(K.PM))
    with pytest.raises(UnknownCategory, match="unknown category 'mug'"):
        pm.views("mug")
    with pytest.raises(UnknownCategory, match="known: \\['bowl', 'plate'\\]"):
        pm.delete_category("mug")
    pm.teach_view("mug", np.ones(90), "mug_0")  # a view id can be taught again after
    assert pm.category("mug").n_views == 1 and pm.counters()["categories"] == 3


@pytest.mark.parametrize("kwargs, match", [
    ({"histogram": np.array([1.0, np.nan])}, "NaN"),
    ({"histogram": np.array([1.0, -1.0])}, "negative"),
    ({"histogram": np.ones((2, 2))}, "1-D"),
    ({"histogram": "abc"}, "1-D array of counts"),
    ({"histogram": np.array(["a", "b"])}, "numeric"),
    ({"category": 3}, "category must be a str"),
    ({"category": ""}, "must not be empty"),
    ({"category": "a\x00b"}, "NUL"),
    ({"view_id": 7}, "view_id must be a str"),
    ({"metadata": [1, 2]}, "metadata must be a mapping"),
    ({"model_update": {"word_counts": np.array([np.nan])}}, "finite"),
    ({"model_update": {"n_views": float("nan")}}, "finite"),
    ({"track_id": -1}, "track_id"),
    ({"track_id": 1.5}, "track_id must be an int"),
    ({"track_id": float("nan")}, "NaN"),
    ({"correction": "yes"}, "correction must be a bool"),
    ({"learner": ("nb",)}, "learner must be a tuple"),
    ({"metadata": {"x": object()}}, "cannot store"),
])
def test_bad_teach_input_is_named_and_writes_nothing(store, kwargs, match):
    args = {"category": "mug", "histogram": np.ones(3), "view_id": "v"} | kwargs
    with pytest.raises(InvalidInput, match=match):
        store.perceptual.teach_view(**args)
    assert store._reader().keys(K.PM) == []


def test_changing_an_update_array_afterwards_changes_nothing_stored(store):
    pm = store.perceptual
    counts, prior = np.ones(3), np.ones(2)
    pm.teach_view("mug", np.ones(3), "v0", model_update={"counts": counts, "prior": prior})
    counts += 5  # the learner keeps updating its own arrays in place
    prior += 7
    pm.teach_view("mug", np.ones(3), "v1", model_update={"counts": counts.copy()})
    model = pm.category("mug").model
    np.testing.assert_array_equal(model["counts"], np.full(3, 6.0))
    np.testing.assert_array_equal(model["prior"], np.ones(2))


def test_a_view_is_taught_once(store):
    pm = store.perceptual
    pm.teach_view("mug", np.ones(3), "v")
    with pytest.raises(InvalidInput, match="already stored"):
        pm.teach_view("mug", np.ones(3), "v")
    assert pm.counters()["views"] == 1


def test_missing_and_unknown_reads(store):
    pm = store.perceptual
    with pytest.raises(UnknownCategory, match="'cup'"):
        pm.category("cup")
    with pytest.raises(UnknownCategory):
        pm.count("cup")
    with pytest.raises(MissingRecord, match="no view 'x'"):
        pm.view("cup", "x")
    with pytest.raises(MissingRecord, match="dictionary"):
        pm.load_dictionary()
    with pytest.raises(MissingRecord, match="'nb'"):
        pm.load_model("nb")
    assert pm.counters() == {"views": 0, "categories": 0, "teaches": 0, "corrections": 0}


def test_garbled_stored_value_names_its_key(store):
    pm = store.perceptual
    pm.teach_view("mug", np.ones(90), "v1")
    key = K.view_key(b"mug", b"v1")
    raw = store._db.get(key)
    store._db.put(key, raw[:-5])
    with pytest.raises(CorruptRecord, match=r"pm/view/mug\|v1"):
        pm.views("mug")
    store._db.put(K.COUNTERS, b"GL\x01garbage")
    with pytest.raises(CorruptRecord, match="pm/counters"):
        pm.counters()


def test_learner_state_round_trip_replace_and_delete(store):
    pm = store.perceptual
    state = {"word_counts": np.arange(12, dtype=np.int64).reshape(3, 4), "classes": ["a", "b"],
             "prior": np.array([0.25, 0.75]), "alpha": 1.0, "n": 3, "name": "nb",
             "nested": {"k": [1, 2]}, "none": None}
    pm.save_model("naive_bayes", state, schema=2)
    back = pm.load_model("naive_bayes", schema=2)
    assert list(back) == list(state)
    np.testing.assert_array_equal(back["word_counts"], state["word_counts"])
    assert back["word_counts"].dtype == np.int64
    assert back["classes"] == ["a", "b"] and back["nested"] == {"k": [1, 2]}
    assert pm.list_models() == {"naive_bayes": 2} and pm.model_schema("naive_bayes") == 2
    with pytest.raises(SchemaMismatch, match="schema 2"):
        pm.load_model("naive_bayes", schema=1)
    pm.save_model("naive_bayes", {"alpha": 0.5})  # fewer fields: the old ones go
    assert pm.load_model("naive_bayes") == {"alpha": 0.5}
    assert len(store._reader().keys(K.model_prefix(b"naive_bayes"))) == 2
    pm.save_model("naive_bayes_2", {"x": 1})  # a name that extends another one
    pm.delete_model("naive_bayes")
    assert pm.list_models() == {"naive_bayes_2": 1}
    with pytest.raises(MissingRecord):
        pm.delete_model("naive_bayes")
    for bad, match in [({}, "empty"), ([1], "mapping"), ({"": 1}, "must not be empty")]:
        with pytest.raises(InvalidInput, match=match):
            pm.save_model("m", bad)
    with pytest.raises(InvalidInput, match="schema"):
        pm.save_model("m", {"a": 1}, schema=0)


def test_a_missing_state_field_is_corrupt(store):
    pm = store.perceptual
    pm.save_model("nb", {"a": np.ones(2), "b": 1})
    store._db.delete(K.model_field_key(b"nb", b"b"))
    with pytest.raises(CorruptRecord, match="lacks the field"):
        pm.load_model("nb")


def test_teach_saves_the_learner_in_the_same_batch(store):
    pm = store.perceptual
    pm.teach_view("mug", np.ones(3), "v", learner=("nb", {"counts": np.ones(3)}, 3))
    assert pm.list_models() == {"nb": 3}
    np.testing.assert_array_equal(pm.load_model("nb")["counts"], np.ones(3))


def test_dictionary_round_trip_and_validation(store, rng):
    pm = store.perceptual
    centers = rng.random((90, 45))
    pm.save_dictionary(centers, {"size": 90, "seed": 3, "image_width": 4})
    d = pm.load_dictionary()
    np.testing.assert_array_equal(d.centers, centers)
    assert d.params == {"size": 90, "seed": 3, "image_width": 4} and pm.has_dictionary()
    for bad in (np.ones(3), np.full((2, 2), np.nan), np.zeros((0, 3)), [["a"]]):
        with pytest.raises(InvalidInput, match="dictionary centres"):
            pm.save_dictionary(bad)


def test_snapshot_sees_one_version(store):
    pm = store.perceptual
    pm.teach_view("mug", np.ones(3), "v0", model_update={"c": np.ones(3)})
    with pm.snapshot() as snap:
        pm.teach_view("mug", np.ones(3), "v1", model_update={"c": 2 * np.ones(3)})
        pm.save_model("nb", {"a": 1})
        assert snap.count() == 1 and [v.view_id for v in snap.views("mug")] == ["v0"]
        np.testing.assert_array_equal(snap.category("mug").model["c"], np.ones(3))
        assert snap.list_models() == {}
    assert pm.count() == 2


def test_bulk_is_one_batch_all_or_nothing(store):
    pm = store.perceptual
    with pm.bulk():
        for i in range(5):
            pm.teach_view("mug", np.ones(3), f"v{i}")
        assert pm.count() == 0  # not written until the block ends
    assert pm.count() == 5 and pm.category("mug").n_views == 5
    with pytest.raises(ValueError, match="boom"):
        with pm.bulk():
            pm.teach_view("bowl", np.ones(3), "b0")
            pm.delete_category("mug")
            raise ValueError("boom")
    assert pm.categories() == ["mug"] and pm.count() == 5
    with pm.bulk():  # deleting inside a bulk sees the bulk's own views
        pm.teach_view("cup", np.ones(3), "c0", track_id=1)
        assert pm.delete_category("cup") == 1
    assert pm.categories() == ["mug"] and pm.views_of_track(1) == []


def test_export_import_round_trip(tmp_path, rng):
    with MemoryStore(tmp_path / "a") as a:
        taught = teach_some(a.perceptual, rng)
        a.perceptual.save_dictionary(rng.random((5, 3)), {"size": 5})
        a.perceptual.save_model("nb", {"w": rng.random((3, 90))})
        a.working.put_object(1, {"label": "mug"})
        n = a.perceptual.export_to(tmp_path / "pm.gpm")
        before = a._reader().scan(K.PM)
    with MemoryStore(tmp_path / "b") as b:
        assert b.perceptual.import_from(tmp_path / "pm.gpm") == n == len(before)
        assert b._reader().scan(K.PM) == before
        assert b.working.objects() == {}  # the Working Memory is not exported
        assert b.perceptual.counters()["views"] == len(taught)
        with pytest.raises(MemoryStoreError, match="not empty"):
            b.perceptual.import_from(tmp_path / "pm.gpm")
        b.perceptual.teach_view("extra", np.ones(3), "x")
        b.perceptual.import_from(tmp_path / "pm.gpm", replace=True)
        assert b._reader().scan(K.PM) == before


def test_damaged_export_files_are_refused_before_writing(tmp_path, rng):
    with MemoryStore(tmp_path / "a") as a:
        teach_some(a.perceptual, rng)
        a.perceptual.export_to(tmp_path / "pm.gpm")
        data = (tmp_path / "pm.gpm").read_bytes()
        cases = {"truncated": data[: len(data) // 2], "flipped": bytearray(data),
                 "foreign": b"\x81\xa1a\x01" * 3}
        cases["flipped"][len(data) // 2] ^= 0x55
        for name, raw in cases.items():
            path = tmp_path / f"{name}.gpm"
            path.write_bytes(bytes(raw))
            with MemoryStore(tmp_path / f"s_{name}") as b:
                with pytest.raises(CorruptRecord):
                    b.perceptual.import_from(path)
                assert b._reader().keys(K.PM) == []
        with pytest.raises(InvalidInput, match="cannot read"):
            a.perceptual.import_from(tmp_path / "absent.gpm")
