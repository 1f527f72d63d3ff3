"""Key schema properties: exact prefixes for names, numeric order for integers."""

from __future__ import annotations

import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from graspling.errors import InvalidInput
from graspling.memory import keys as K

names = st.text(st.characters(blacklist_characters="\x00", blacklist_categories=("Cs",)),
                min_size=1, max_size=20)
uints = st.integers(0, 2 ** 63 - 1)


@settings(derandomize=True, deadline=None)
@given(names, names, names)
def test_views_of_one_category_never_match_another_categorys_prefix(a, b, vid):
    assume(a != b)
    ka, kb = K.name_bytes("category", a), K.name_bytes("category", b)
    key_b = K.view_key(kb, K.name_bytes("view_id", vid))
    assert not key_b.startswith(K.view_prefix(ka))
    assert K.view_key(ka, K.name_bytes("view_id", vid)).startswith(K.view_prefix(ka))


@settings(derandomize=True, deadline=None)
@given(uints, uints)
def test_integer_keys_sort_in_numeric_order(x, y):
    assert (K.object_key(x) < K.object_key(y)) == (x < y)
    assert (K.grasp_key(x) < K.grasp_key(y)) == (x < y)
    assert int(K.object_key(x)[len(K.OBJECT):], 16) == x


@settings(derandomize=True, deadline=None)
@given(uints, uints, names, names)
def test_track_index_prefix_is_exact(t1, t2, cat, vid):
    assume(t1 != t2)
    key = K.track_key(t2, K.name_bytes("c", cat), K.name_bytes("v", vid))
    assert not key.startswith(K.track_prefix(t1))
    assert key.startswith(K.track_prefix(t2))


@pytest.mark.parametrize("bad", [None, 3, b"bytes", "", "a\x00b", "x" * 201])
def test_bad_names_are_invalid_input(bad):
    with pytest.raises(InvalidInput):
        K.name_bytes("category", bad)


@pytest.mark.parametrize("bad", [-1, 2 ** 63, 1.0, "1", True, None, float("nan")])
def test_bad_integers_are_invalid_input(bad):
    with pytest.raises(InvalidInput):
        K.check_uint("track_id", bad)
