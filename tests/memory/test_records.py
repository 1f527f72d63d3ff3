"""The record codec: exact round trips, and every damaged value is a CorruptRecord."""

from __future__ import annotations

import struct
import zlib

import msgpack
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from graspling.errors import CorruptRecord, InvalidInput
from graspling.memory.records import MAGIC, RECORD_SCHEMAS, decode, encode

KEY = b"pm/view/mug\x00v1"

dtypes = st.sampled_from(["<f8", ">f8", "<f4", "<i8", "<i4", "|u1", "<u2", "|b1", "<c16",
                          "<U6", "|S4"])
arrays = dtypes.flatmap(lambda dt: hnp.arrays(np.dtype(dt), hnp.array_shapes(
    min_dims=0, max_dims=3, min_side=0, max_side=5)))
scalars = st.one_of(st.none(), st.booleans(), st.integers(-2 ** 63, 2 ** 64 - 1),
                    st.floats(allow_nan=False), st.text(max_size=10), st.binary(max_size=10))
values = st.recursive(st.one_of(scalars, arrays), lambda inner: st.one_of(
    st.lists(inner, max_size=3), st.dictionaries(st.text(max_size=5), inner, max_size=3)),
    max_leaves=8)


def assert_same(a, b):
    if isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray)
        assert a.dtype == b.dtype and a.shape == b.shape
        assert a.tobytes() == b.tobytes()  # bit for bit, NaN payloads and -0.0 included
        assert b.flags.writeable
    elif isinstance(a, dict):
        assert isinstance(b, dict) and list(a) == list(b)
        for k in a:
            assert_same(a[k], b[k])
    elif isinstance(a, (list, tuple)):
        assert isinstance(b, list) and len(a) == len(b)
        for x, y in zip(a, b):
            assert_same(x, y)
    else:
        assert a == b and type(a) is type(b)


@settings(max_examples=150, deadline=None, derandomize=True)
@given(st.dictionaries(st.text(max_size=8), values, max_size=5))
def test_round_trip_is_exact_for_any_payload(payload):
    kind, schema, back = decode(encode("view", payload), KEY, expect="view")
    assert (kind, schema) == ("view", RECORD_SCHEMAS["view"])
    assert_same(payload, back)


def test_arrays_keep_dtype_shape_and_byte_order():
    payload = {"cloud": np.arange(12, dtype=">f4").reshape(4, 3),
               "fortran": np.asfortranarray(np.arange(6.0).reshape(2, 3)),
               "strided": np.arange(10)[::3], "scalar": np.float32(1.5), "flag": np.bool_(True)}
    back = decode(encode("object", payload), KEY)[2]
    assert back["cloud"].dtype == np.dtype(">f4")
    np.testing.assert_array_equal(back["cloud"], payload["cloud"])
    np.testing.assert_array_equal(back["fortran"], [[0, 1, 2], [3, 4, 5]])
    np.testing.assert_array_equal(back["strided"], [0, 3, 6, 9])
    assert back["scalar"] == 1.5 and back["flag"] is True


@settings(max_examples=200, deadline=None, derandomize=True)
@given(st.data())
def test_truncated_values_raise_corrupt_record_naming_the_key(data):
    raw = encode("view", {"histogram": np.arange(90.0), "category": "mug"})
    cut = data.draw(st.integers(0, len(raw) - 1))
    with pytest.raises(CorruptRecord, match=r"pm/view/mug\|v1"):
        decode(raw[:cut], KEY)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(st.data())
def test_any_flipped_byte_raises_corrupt_record(data):
    raw = bytearray(encode("view", {"histogram": np.arange(90.0), "meta": {"a": 1}}))
    pos = data.draw(st.integers(0, len(raw) - 1))
    raw[pos] ^= data.draw(st.integers(1, 255))
    with pytest.raises(CorruptRecord, match="pm/view/mug"):
        decode(bytes(raw), KEY)


@settings(max_examples=300, deadline=None, derandomize=True)
@given(st.binary(max_size=200))
def test_random_bytes_never_escape_as_another_error(raw):
    with pytest.raises(CorruptRecord):
        decode(raw, KEY)


def _forge(kind, schema, payload=None, ext=None):
    body = msgpack.packb([kind, schema, payload or {}], use_bin_type=True)
    if ext is not None:
        body = msgpack.packb([kind, schema, {"a": ext}], use_bin_type=True)
    return struct.pack("<2sBI", MAGIC, 1, zlib.crc32(body)) + body


def test_newer_schema_unknown_kind_and_wrong_kind_are_refused():
    with pytest.raises(CorruptRecord, match=r"schema 2.*up to 1"):
        decode(_forge("view", RECORD_SCHEMAS["view"] + 1), KEY)
    with pytest.raises(CorruptRecord, match="unknown kind 'hologram'"):
        decode(_forge("hologram", 1), KEY)
    with pytest.raises(CorruptRecord, match="grasp record where a view"):
        decode(_forge("grasp", 1), KEY, expect="view")
    with pytest.raises(CorruptRecord, match="codec version 9"):
        raw = bytearray(encode("view", {}))
        raw[2] = 9
        decode(bytes(raw), KEY)
    with pytest.raises(CorruptRecord, match="extension type 7"):
        decode(_forge("view", 1, ext=msgpack.ExtType(7, b"x")), KEY)
    with pytest.raises(CorruptRecord, match="array data has"):
        decode(_forge("view", 1, ext=msgpack.ExtType(1, b"\x03<f8\x01" + struct.pack(
            "<Q", 4) + b"\x00" * 8)), KEY)


@pytest.mark.parametrize("bad, match", [
    ({"a": object()}, "type object"),
    ({"a": np.array([object()], dtype=object)}, "dtype object"),
    ({"a": 1j}, "type complex"),
    ({"a": 2 ** 70}, "does not fit in 64 bits"),
    ({1: "x"}, "field names must be strings"),
    (["not", "a", "mapping"], "must be a mapping"),
])
def test_values_that_cannot_be_stored_are_invalid_input(bad, match):
    with pytest.raises(InvalidInput, match=match):
        encode("view", bad)
