"""Key schema of the memory store (written down in full in :mod:`graspling.memory`).

Keys are bytes: ASCII prefixes, names in UTF-8 ended by a NUL byte where more
follows (so ``mug`` never matches the prefix of ``mug2``), and integers as
16-digit lower-case hexadecimal (so LevelDB's byte order is numeric order).
"""

from __future__ import annotations

import math
import numbers

import numpy as np
from graspling.errors import InvalidInput

SEP = b"\x00"
MAX_NAME_BYTES = 200

PM = b"pm/"
DICTIONARY = b"pm/dict"
COUNTERS = b"pm/counters"
CATEGORY = b"pm/cat/"
VIEW = b"pm/view/"
TRACK = b"pm/track/"
MODEL = b"pm/model/"
ACQUISITION = b"pm/acq/run"          # the acquisition run: objects, configuration, seed
ACQUIRED = b"pm/acq/obj/"            # one acquired object (raw features and signals) by index
QUANTISATION = b"pm/acq/quant"       # the codebooks and lexicon of the complete set
LEARNED = b"pm/acq/learned/"         # one object's histograms as the online learner took them

WM = b"wm/"
OBJECT = b"wm/obj/"
GRASP = b"wm/grasp/"


_NAMES: dict[str, bytes] = {}  # names that passed the check -> their key component


def name_bytes(what: str, name: object) -> bytes:
    """Validate a category / model / view name and return its key component.

    Names that passed are remembered (category names repeat on every teach and
    read; the table is bounded, and view ids, unique by design, are not kept),
    keyed by the exact ``str`` type so a subclass is checked afresh.
    """
    if type(name) is str:
        raw = _NAMES.get(name)
        if raw is not None:
            return raw
    raw = _check_name(what, name)
    if type(name) is str and what != "view_id":
        if len(_NAMES) >= 4096:
            _NAMES.clear()
        _NAMES[name] = raw
    return raw


def _check_name(what: str, name: object) -> bytes:
    if not isinstance(name, str):
        raise InvalidInput(f"{what} must be a str, got {type(name).__name__} {name!r}")
    raw = name.encode("utf-8")
    if not raw:
        raise InvalidInput(f"{what} must not be empty")
    if SEP in raw:
        raise InvalidInput(f"{what} {name!r} contains a NUL character")
    if len(raw) > MAX_NAME_BYTES:
        raise InvalidInput(f"{what} is {len(raw)} bytes long; at most {MAX_NAME_BYTES}")
    return raw


def check_uint(what: str, value: object) -> int:
    """A non-negative integer below 2**63 (numpy integers accepted, bool refused)."""
    if type(value) is int and 0 <= value < 2 ** 63:  # the common case, without the ABC check
        return value
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        if isinstance(value, float) and math.isnan(value):
            raise InvalidInput(f"{what} is NaN; expected a non-negative integer")
        raise InvalidInput(f"{what} must be an int, got {type(value).__name__} {value!r}")
    value = int(value)
    if not 0 <= value < 2 ** 63:
        raise InvalidInput(f"{what} must be in [0, 2**63), got {value}")
    return value


def hex16(value: int) -> bytes:
    return b"%016x" % value


def category_key(category: bytes) -> bytes:
    return CATEGORY + category


def view_prefix(category: bytes) -> bytes:
    return VIEW + category + SEP


def view_key(category: bytes, view_id: bytes) -> bytes:
    return VIEW + category + SEP + view_id


def track_prefix(track_id: int) -> bytes:
    return TRACK + hex16(track_id) + SEP


def track_key(track_id: int, category: bytes, view_id: bytes) -> bytes:
    return TRACK + hex16(track_id) + SEP + category + SEP + view_id


def model_prefix(name: bytes) -> bytes:
    return MODEL + name + SEP


def model_field_key(name: bytes, field: bytes) -> bytes:
    # The header is the empty field, so it sorts first and one prefix scan reads all.
    return MODEL + name + SEP + field


def acquired_key(index: int) -> bytes:
    return ACQUIRED + hex16(index)


def learned_key(index: int) -> bytes:
    return LEARNED + hex16(index)


def object_key(track_id: int) -> bytes:
    return OBJECT + hex16(track_id)


def grasp_key(time_ns: int) -> bytes:
    return GRASP + hex16(time_ns)
