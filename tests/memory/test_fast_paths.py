"""The codec's and the store's fast paths give the same results as the plain ways.

Each fast path is checked against a reference written the obvious way: array
packing from the array's own buffer against ``tobytes``, the reused per-thread
packer and cached envelope against a fresh ``msgpack.packb`` of the whole record,
the two-reduction histogram check against elementwise ``isfinite``/``< 0``,
lazily encoded records in a bulk against one batch per teach, and the
instance-dict construction of ``View`` against the dataclass constructor.
"""

from __future__ import annotations

import dataclasses
import threading
import zlib

import msgpack
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from graspling.errors import InvalidInput
from graspling.memory import MemoryStore, View
from graspling.memory import keys as K
from graspling.memory.perceptual import _check_histogram
from graspling.memory.records import (_HEADER, CODEC_VERSION, MAGIC, RECORD_SCHEMAS, _default,
                            check_storable, decode, encode)

KEY = b"pm/view/mug\x00v1"

dtypes = st.sampled_from(["<f8", ">f8", "<f4", "<i8", ">i4", "|u1", "<u2", "|b1", "<c16",
                          "<U3", "|S4"])
arrays = dtypes.flatmap(lambda dt: hnp.arrays(np.dtype(dt), hnp.array_shapes(
    min_dims=0, max_dims=3, min_side=0, max_side=6)))


def layouts(a: np.ndarray) -> list[np.ndarray]:
    """The array in several memory layouts: C, Fortran, transposed, strided, reversed."""
    out = [a, np.asfortranarray(a), a.T]
    if a.ndim:
        out += [a[::2], a[::-1]]
    return out


def reference_encode(kind, payload):
    """The record bytes as the module docstring describes them, packed in one go."""
    body = msgpack.packb([kind, RECORD_SCHEMAS[kind], payload], default=_default,
                         use_bin_type=True)
    return _HEADER.pack(MAGIC, CODEC_VERSION, zlib.crc32(body)) + body


@settings(max_examples=150, deadline=None, derandomize=True)
@given(arrays)
def test_any_layout_packs_like_its_c_order_copy_and_reads_back_exactly(a):
    for view in layouts(a):
        raw = encode("object", {"a": view})
        assert raw == encode("object", {"a": view.copy(order="C")})
        assert raw == reference_encode("object", {"a": view})
        back = decode(raw, KEY)[2]["a"]
        assert back.dtype == view.dtype and back.shape == view.shape
        assert back.tobytes() == view.tobytes()  # bit for bit, NaN payloads included
        assert back.flags.writeable and back.flags.c_contiguous and back.flags.owndata


@settings(max_examples=60, deadline=None, derandomize=True)
@given(dtypes, st.integers(1, 90), st.integers(1, 90), st.integers(0, 2 ** 32 - 1))
def test_large_arrays_around_the_buffer_join_threshold_round_trip(dtype, rows, cols, seed):
    # 4096 bytes and more are joined from the array's own buffer: cover both sides
    raw_bytes = np.random.default_rng(seed).integers(0, 256, rows * cols * np.dtype(
        dtype).itemsize, dtype=np.uint8).tobytes()
    a = np.frombuffer(raw_bytes, dtype=dtype).reshape(rows, cols)
    if a.dtype.kind == "U":  # only valid code points are storable text
        a = np.char.mod("%d", np.arange(rows * cols).reshape(rows, cols) % 997).astype(dtype)
    for view in layouts(a):
        raw = encode("object", {"a": view})
        assert raw == reference_encode("object", {"a": view.copy(order="C")})
        back = decode(raw, KEY)[2]["a"]
        assert back.dtype == view.dtype and back.shape == view.shape
        assert back.tobytes() == view.tobytes()


def test_decoded_arrays_do_not_share_memory_with_each_other_or_the_record():
    raw = encode("object", {"a": np.arange(5.0), "b": np.arange(5.0)})
    p = decode(raw, KEY)[2]
    p["a"][0] = 99.0
    assert p["b"][0] == 0.0 and decode(raw, KEY)[2]["a"][0] == 0.0


def test_a_failed_encode_leaves_the_reused_packer_clean():
    good = {"h": np.arange(3.0), "name": "mug", "n": 3}
    expected = reference_encode("view", good)
    for bad in ({"h": np.arange(3.0), "x": object()}, {"big": 2 ** 70},
                {"nested": [1, {"deep": object()}]}):
        with pytest.raises(InvalidInput):
            encode("view", bad)
        assert encode("view", good) == expected


def test_threads_encoding_at_once_each_get_their_own_bytes():
    payloads = [{"i": i, "h": np.full(90, float(i)), "s": "x" * (i % 7)} for i in range(64)]
    expected = [reference_encode("view", p) for p in payloads]
    errors = []

    def work():
        for _ in range(40):
            for p, e in zip(payloads, expected):
                if encode("view", p) != e:
                    errors.append(p["i"])

    threads = [threading.Thread(target=work) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []


def test_explicit_schema_envelopes_are_cached_apart():
    assert decode(encode("view", {}, schema=1), KEY)[1] == 1
    raw = encode("view", {}, schema=RECORD_SCHEMAS["view"])
    assert raw == reference_encode("view", {})


histograms = st.one_of(
    hnp.arrays(np.float64, st.integers(1, 40),
               elements=st.one_of(st.floats(0, 1e6), st.sampled_from(
                   [np.nan, np.inf, -np.inf, -1.0, -0.0, 1e308]))),
    hnp.arrays(np.int64, st.integers(1, 40), elements=st.integers(-5, 2 ** 40)),
    hnp.arrays(np.float32, st.integers(1, 10)),
    hnp.arrays(np.bool_, st.integers(1, 10)))


@settings(max_examples=300, deadline=None, derandomize=True)
@given(histograms)
def test_histogram_check_agrees_with_the_elementwise_reference(h):
    finite = h.dtype.kind != "f" or bool(np.isfinite(h).all())
    negative = bool((h < 0).any())
    if not finite:
        with pytest.raises(InvalidInput, match="NaN or infinite"):
            _check_histogram(h)
    elif negative:
        with pytest.raises(InvalidInput, match="negative"):
            _check_histogram(h)
    else:
        assert _check_histogram(h) is h
    # lists take the same decisions as arrays
    if h.dtype.kind == "f" and finite and not negative:
        np.testing.assert_array_equal(_check_histogram(h.tolist()), h)


storable = st.one_of(
    st.none(), st.booleans(), st.floats(), st.text(max_size=5), st.binary(max_size=5),
    st.integers(-2 ** 65, 2 ** 65), st.complex_numbers(), st.just(object()),
    st.lists(st.one_of(st.integers(-2 ** 65, 2 ** 65), st.floats()), max_size=3),
    arrays, st.just(np.array([object()], dtype=object)),
    st.just(np.zeros(2, dtype=[("a", "<f8")])))


@settings(max_examples=300, deadline=None, derandomize=True)
@given(storable)
def test_check_storable_refuses_exactly_what_encode_refuses(value):
    try:
        encode("model_field", {"value": value})
        encodable = True
    except InvalidInput:
        encodable = False
    if encodable:
        check_storable("v", value)
    else:
        with pytest.raises(InvalidInput):
            check_storable("v", value)


def _teach_all(pm, views):
    for cat, h, vid, update in views:
        pm.teach_view(cat, h, vid, {"pose": np.eye(4)}, {"word_counts": update},
                      track_id=int(vid[1:]), sync=False)


@settings(max_examples=15, deadline=None, derandomize=True)
@given(st.lists(st.tuples(st.sampled_from(["mug", "bowl", "cup"]),
                          hnp.arrays(np.float64, 5, elements=st.floats(0, 100))),
                min_size=1, max_size=12))
def test_a_bulk_stores_the_same_records_as_one_batch_per_teach(tmp_path_factory, taught):
    counts: dict[str, np.ndarray] = {}
    views = []
    for i, (cat, h) in enumerate(taught):
        counts[cat] = counts.get(cat, np.zeros(5)) + h
        views.append((cat, h, f"v{i}", counts[cat].copy()))
    root = tmp_path_factory.mktemp("bulk")
    with MemoryStore(root / "each") as each, MemoryStore(root / "bulk") as bulk:
        _teach_all(each.perceptual, views)
        with bulk.bulk():
            _teach_all(bulk.perceptual, views)
        for store in (each, bulk):  # the decoded records, not the write-through cache
            store._cache.clear()
        assert bulk.perceptual.counters() == each.perceptual.counters()
        a, b = each.perceptual.category_models(), bulk.perceptual.category_models()
        assert sorted(a) == sorted(b) == sorted(counts)
        for name in a:
            assert a[name].n_views == b[name].n_views
            np.testing.assert_array_equal(a[name].model["word_counts"], counts[name])
            np.testing.assert_array_equal(b[name].model["word_counts"], counts[name])
        assert each._reader().keys(K.PM) == bulk._reader().keys(K.PM)
        # the category and counter records are stored byte for byte alike
        for key in [K.COUNTERS] + [K.category_key(c.encode()) for c in counts]:
            assert each._reader().get(key) == bulk._reader().get(key)


def test_an_unstorable_update_in_a_bulk_fails_at_its_call_not_at_commit(tmp_path):
    with MemoryStore(tmp_path / "m") as store:
        pm = store.perceptual
        with store.bulk():
            pm.teach_view("mug", np.ones(3), "v1", model_update={"w": np.ones(3)})
            with pytest.raises(InvalidInput, match=r"model_update\['w'\]"):
                pm.teach_view("mug", np.ones(3), "v2", model_update={"w": object()})
            pm.teach_view("mug", np.ones(3), "v3", model_update={"w": np.full(3, 2.0)})
        store._cache.clear()
        assert pm.counters()["views"] == 2
        assert [v.view_id for v in pm.views("mug")] == ["v1", "v3"]
        np.testing.assert_array_equal(pm.category("mug").model["w"], [2.0, 2.0, 2.0])


def test_pending_records_are_read_back_inside_their_bulk(tmp_path):
    with MemoryStore(tmp_path / "m") as store:
        pm = store.perceptual
        with store.bulk():
            pm.teach_view("mug", np.ones(3), "v1")
            pm.teach_view("bowl", np.ones(3), "v2")
            assert pm.delete_category("mug") == 1  # reads the pending counters record
        store._cache.clear()
        assert pm.counters() == {"views": 1, "categories": 1, "teaches": 2, "corrections": 0}
        assert pm.categories() == ["bowl"]


def test_single_operation_writes_and_deletes(tmp_path):
    with MemoryStore(tmp_path / "m") as store:
        wm = store.working
        wm.put_object(3, {"label": "mug"}, sync=True)
        assert wm.get_object(3) == {"label": "mug", "track_id": 3}
        wm.remove_object(3, sync=True)
        assert wm.track_ids() == []


def test_views_read_back_are_frozen_dataclasses_like_constructed_ones(tmp_path):
    with MemoryStore(tmp_path / "m") as store:
        store.perceptual.teach_view("mug", np.arange(3.0), "v1", {"a": 1}, track_id=4)
        v = store.perceptual.view("mug", "v1")
    made = View(category="mug", view_id="v1", histogram=np.arange(3.0), metadata={"a": 1},
                track_id=4, correction=False, time_ns=v.time_ns)
    assert type(v) is View and repr(v) == repr(made)
    assert [f.name for f in dataclasses.fields(v)] == list(vars(v))
    with pytest.raises(dataclasses.FrozenInstanceError):
        v.category = "cup"
    assert dataclasses.replace(v, view_id="v2").view_id == "v2"
    assert dataclasses.asdict(v)["metadata"] == {"a": 1}


class _Name(str):
    pass


@settings(max_examples=200, deadline=None, derandomize=True)
@given(st.text(max_size=210))
def test_remembered_names_take_the_same_decisions_as_the_check(name):
    raw = name.encode("utf-8")
    valid = bool(raw) and b"\x00" not in raw and len(raw) <= K.MAX_NAME_BYTES
    for _ in range(2):  # the second call may come from the table
        for what in ("category", "view_id", "model name"):
            if valid:
                assert K.name_bytes(what, name) == raw
                assert K.name_bytes(what, _Name(name)) == raw
            else:
                with pytest.raises(InvalidInput, match=what):
                    K.name_bytes(what, name)


def test_the_name_table_is_bounded_and_keeps_no_view_ids():
    for i in range(5000):
        K.name_bytes("category", f"category number {i}")
        K.name_bytes("view_id", f"view number {i}")
    assert 0 < len(K._NAMES) <= 4096
    assert not any(n.startswith("view number") for n in K._NAMES)
    with pytest.raises(InvalidInput, match="must be a str"):
        K.name_bytes("category", b"mug")
