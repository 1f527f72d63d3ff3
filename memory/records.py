"""The typed record layer: mappings of numbers, strings and numpy arrays as bytes.

Every value Graspling writes to LevelDB is one *record*: a kind (``"view"``,
``"object"``, ...), the schema version of that kind, and a payload mapping with
string keys. Values may be ``None``, ``bool``, ``int``, ``float``, ``str``,
``bytes``, lists/tuples and mappings of these, numpy scalars (stored as Python
numbers) and numpy arrays of a numeric, boolean, fixed-width string (``U``/``S``)
dtype, stored with their dtype (byte order included) and shape, so a record reads
back identically on any machine.

Byte layout of one stored value::

    b"GL"  codec version (1 byte, = 1)  CRC-32 of the body (4 bytes, little endian)
    body = msgpack array [kind: str, schema: int, payload: map]

A numpy array inside the payload is the msgpack extension type 1 whose data is
``len(dtype) (1 byte) | dtype.str | ndim (1 byte) | ndim x uint64 LE dims | raw C-order bytes``.
The checksum turns a garbled value into :class:`~graspling.errors.CorruptRecord`
instead of silently wrong numbers; msgpack is an open format, so an exported file
can be read without Graspling.

Examples
--------
>>> import numpy as np
>>> raw = encode("view", {"histogram": np.arange(3.0), "category": "mug"})
>>> kind, schema, payload = decode(raw, key=b"pm/view/mug")
>>> kind, schema, payload["category"], payload["histogram"].tolist()
('view', 1, 'mug', [0.0, 1.0, 2.0])
"""

from __future__ import annotations

import dataclasses
import math
import struct
import threading
import zlib
from collections.abc import Mapping
from typing import Any

import msgpack
import numpy as np
from graspling.errors import CorruptRecord, InvalidInput

MAGIC = b"GL"
CODEC_VERSION = 1
_HEADER = struct.Struct("<2sBI")  # magic, codec version, crc32 of the body
_ARRAY_EXT = 1
_DIM = struct.Struct("<Q")

#: Kinds of record this version reads, with the newest schema of each it understands.
RECORD_SCHEMAS: dict[str, int] = {
    "view": 1,          # a key view of an object: histogram + metadata
    "category": 1,      # a category: its name, number of views, category model fields
    "counters": 1,      # the counters of the Perceptual Memory
    "model": 1,         # header of a learner's saved state (schema, fields)
    "model_field": 1,   # one named array or scalar of a learner's state
    "dictionary": 1,    # the visual-word dictionary: centres + parameters
    "object": 1,        # an object of the Working Memory, by track id
    "grasp": 1,         # one grasp trial outcome
    "acquisition": 1,   # an acquisition run: its objects, configuration and seed
    "acquired_object": 1,  # one acquired object: every modality's features and raw signals
    "quantisation": 1,  # the codebooks and lexicon an acquisition's set was quantised with
    "learned_object": 1,   # one object's histograms as the online learner learned them
}

_ALLOWED_KINDS = frozenset("biufcUS")  # bool, ints, floats, complex, fixed strings


_HEADS: dict[tuple[np.dtype, tuple[int, ...]], bytes] = {}  # (dtype, shape) -> ext header
_VIEW_BYTES = 4096  # from this size on, join the array's own buffer rather than tobytes


def _pack_array(array: np.ndarray) -> msgpack.ExtType:
    # Keyed by the dtype object (hashing it is cheaper than building dtype.str); two
    # storable dtypes are equal exactly when their .str is, byte order included.
    spec = (array.dtype, array.shape)
    head = _HEADS.get(spec)
    if head is None:
        if array.dtype.kind not in _ALLOWED_KINDS or array.dtype.fields is not None:
            raise InvalidInput(f"cannot store a numpy array of dtype {array.dtype} "
                               "(only numeric, boolean and fixed-width string arrays)")
        if array.ndim > 32:
            raise InvalidInput(f"cannot store an array of {array.ndim} dimensions")
        dtype = array.dtype.str.encode("ascii")
        head = bytes((len(dtype),)) + dtype + bytes((array.ndim,)) + b"".join(
            _DIM.pack(n) for n in array.shape)
        if len(_HEADS) < 4096:  # the shapes a robot stores repeat; bound it all the same
            _HEADS[spec] = head
    # A large C-contiguous array (a cloud) is joined to its header straight from its
    # own buffer: one copy, not tobytes' extra one. Small ones and other layouts go
    # through tobytes (C order for any layout), cheaper than making a memoryview.
    data = array.data if array.nbytes >= _VIEW_BYTES and array.flags.c_contiguous \
        else array.tobytes()
    # tuple.__new__ skips ExtType's own argument checks (a third of the cost of a
    # small array); code and data are valid here.
    return tuple.__new__(msgpack.ExtType, (_ARRAY_EXT, head + data))


_SPECS: dict[bytes, tuple[np.dtype, tuple[int, ...] | None, int, int]] = {}  # header -> parsed


def _ext_hook(code: int, data: bytes) -> Any:
    """msgpack's hook for extension types: the only one is a numpy array."""
    if code != _ARRAY_EXT:
        raise ValueError(f"unknown msgpack extension type {code}")
    n = data[0]
    head_len = 2 + n + 8 * data[1 + n]
    head = data[:head_len]
    spec = _SPECS.get(head)
    if spec is None:
        if len(head) != head_len:
            raise ValueError("array header is truncated")
        dtype = np.dtype(head[1:1 + n].decode("ascii"))
        ndim = head[1 + n]
        shape = tuple(_DIM.unpack_from(head, 2 + n + 8 * i)[0] for i in range(ndim))
        count = math.prod(shape)
        # reshape is skipped for 1-D arrays (None), the common histogram case
        spec = (dtype, None if ndim == 1 else shape, count, count * dtype.itemsize)
        if len(_SPECS) < 4096:
            _SPECS[head] = spec
    dtype, shape, count, nbytes = spec
    if len(data) - head_len != nbytes:
        raise ValueError(f"array data has {len(data) - head_len} bytes, expected "
                         f"{nbytes} for {dtype} {shape or (count,)}")
    # frombuffer is read-only over msgpack's bytes; the one copy gives the caller a
    # normal, writeable array that owns its memory.
    out = np.frombuffer(data, dtype=dtype, count=count, offset=head_len)
    return out.copy() if shape is None else out.reshape(shape).copy()


def _default(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return _pack_array(value)
    if isinstance(value, np.generic):
        if value.dtype.kind in _ALLOWED_KINDS:
            if value.dtype.kind != "c":
                return value.item()
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: getattr(value, f.name) for f in dataclasses.fields(value)}
    if isinstance(value, (set, frozenset)):
        return sorted(value)
    if isinstance(value, int):
        raise InvalidInput(f"cannot store the integer {value}: it does not fit in 64 bits")
    raise InvalidInput(f"cannot store a value of type {type(value).__name__} in a record "
                       "(real numbers, strings, bytes, lists, mappings and numpy arrays "
                       "only; complex numbers as arrays)")


def check_storable(what: str, value: Any) -> None:
    """Raise :class:`InvalidInput` now if ``value`` could not be stored in a record.

    For callers that encode later (``Transaction.put_record``). Arrays and plain
    scalars are checked by type, anything else by encoding it.
    """
    kind = type(value)
    if kind is np.ndarray:
        if value.dtype.kind in _ALLOWED_KINDS and value.dtype.fields is None and \
                value.ndim <= 32:
            return
    elif kind is float or kind is str or kind is bool or kind is bytes or value is None:
        return
    elif kind is int and -2 ** 63 <= value < 2 ** 64:
        return
    packer = _packer()
    try:
        packer.pack(value)
    except InvalidInput as exc:
        packer.reset()
        raise InvalidInput(f"{what}: {exc}") from exc
    except (TypeError, ValueError, OverflowError) as exc:
        packer.reset()
        raise InvalidInput(f"{what} cannot be encoded: {exc}") from exc


def encode(kind: str, payload: Mapping[str, Any], schema: int | None = None) -> bytes:
    """Serialise one record to the bytes stored in LevelDB.

    Parameters
    ----------
    kind : str
        The record kind, one of :data:`RECORD_SCHEMAS`.
    payload : mapping of str to value
        The record's fields (see the module docstring for the value types).
    schema : int, optional
        The schema version to stamp; the current one of ``kind`` by default.

    Returns
    -------
    bytes

    Raises
    ------
    InvalidInput
        A field name is not a string, or a value cannot be stored.
    """
    if type(payload) is not dict and not isinstance(payload, Mapping):
        raise InvalidInput(f"a {kind} record must be a mapping, got {type(payload).__name__}")
    for name in payload:
        if type(name) is not str and not isinstance(name, str):
            raise InvalidInput(f"{kind} record field names must be strings, got {name!r}")
    packer = _packer()
    try:
        body = _envelope(kind, schema) + packer.pack(payload)
    except InvalidInput:
        packer.reset()
        raise
    except (TypeError, ValueError, OverflowError) as exc:
        packer.reset()  # a failed pack can leave part of the value in the buffer
        raise InvalidInput(f"cannot encode the {kind} record: {exc}") from exc
    return _HEADER.pack(MAGIC, CODEC_VERSION, zlib.crc32(body)) + body


_ENVELOPES: dict[tuple[str, int | None], bytes] = {}
_LOCAL = threading.local()


def _envelope(kind: str, schema: int | None) -> bytes:
    """The packed start of the body: array header, kind and schema (the same bytes as
    packing the whole ``[kind, schema, payload]`` list; cached per kind and schema)."""
    head = _ENVELOPES.get((kind, schema))
    if head is None:
        version = RECORD_SCHEMAS[kind] if schema is None else schema
        head = b"\x93" + msgpack.packb(kind, use_bin_type=True) + msgpack.packb(version)
        if len(_ENVELOPES) < 256:
            _ENVELOPES[(kind, schema)] = head
    return head


def _packer() -> msgpack.Packer:
    """This thread's reused packer (a Packer keeps a buffer and is not thread-safe)."""
    try:
        return _LOCAL.packer
    except AttributeError:
        _LOCAL.packer = msgpack.Packer(default=_default, use_bin_type=True, autoreset=True)
        return _LOCAL.packer


def decode(raw: bytes, key: bytes, expect: str | None = None) -> tuple[str, int, dict[str, Any]]:
    """Decode stored bytes back to ``(kind, schema, payload)``.

    Parameters
    ----------
    raw : bytes
        The stored value.
    key : bytes
        The key it was read from (named in the error message).
    expect : str, optional
        The kind the key must hold.

    Raises
    ------
    CorruptRecord
        The value is truncated or garbled (bad magic, checksum or msgpack), holds
        another kind than expected, or was written by a newer or unknown schema.
    """
    if len(raw) < _HEADER.size:
        raise CorruptRecord(f"record {key_text(key)} is truncated ({len(raw)} bytes)")
    magic, version, crc = _HEADER.unpack_from(raw)
    if magic != MAGIC:
        raise CorruptRecord(f"record {key_text(key)} is not a Graspling record (bad magic {magic!r})")
    if version != CODEC_VERSION:
        raise CorruptRecord(f"record {key_text(key)} uses codec version {version}; this Graspling "
                            f"reads version {CODEC_VERSION} (written by a newer release?)")
    body = memoryview(raw)[_HEADER.size:]
    if zlib.crc32(body) != crc:
        raise CorruptRecord(f"record {key_text(key)} is garbled or truncated (checksum mismatch)")
    try:
        kind, schema, payload = msgpack.unpackb(body, ext_hook=_ext_hook, raw=False,
                                                use_list=True, strict_map_key=True)
    except Exception as exc:  # msgpack raises many types for bad input; all mean corrupt
        raise CorruptRecord(f"record {key_text(key)} cannot be decoded: {exc}") from exc
    if not isinstance(kind, str) or not isinstance(schema, int) or not isinstance(payload, dict):
        raise CorruptRecord(f"record {key_text(key)} has a malformed envelope")
    known = RECORD_SCHEMAS.get(kind)
    if known is None:
        raise CorruptRecord(f"record {key_text(key)} is of unknown kind {kind!r}")
    if schema > known or schema < 1:
        raise CorruptRecord(f"record {key_text(key)} ({kind}) has schema {schema}; this Graspling "
                            f"reads {kind} schema up to {known}")
    if expect is not None and kind != expect:
        raise CorruptRecord(f"record {key_text(key)} holds a {kind} record where a {expect} was expected")
    return kind, schema, payload


def key_text(key: bytes) -> str:
    """A printable form of a key for messages (NUL separators shown as ``|``)."""
    return repr(key.replace(b"\x00", b"|").decode("utf-8", errors="backslashreplace"))
