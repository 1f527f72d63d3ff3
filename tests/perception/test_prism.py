"""The polygonal prism: hull in the plane frame, heights, border distances."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from graspling.errors import InvalidConfig, NoTableFound
from graspling.perception.prism import PrismConfig, prism_mask, table_hull
from graspling.perception.types import TablePlane

PLANE = TablePlane([0, 0, 1.0], 0.0)
SQUARE = np.array([[x, y, 0.0] for x in (-0.5, 0.5) for y in (-0.5, 0.5)] + [[0.1, 0.1, 0]])


def test_hull_of_a_square_table():
    hull = table_hull(PLANE, SQUARE)
    assert len(hull.vertices) == 4
    np.testing.assert_allclose(np.abs(hull.vertices[:, :2]), 0.5)
    np.testing.assert_allclose(hull.vertices[:, 2], 0.0)


def test_prism_keeps_points_above_the_hull_within_heights():
    hull = table_hull(PLANE, SQUARE)
    pts = np.array([[0, 0, 0.1], [0, 0, 0.005], [0, 0, 0.6], [0.7, 0, 0.1], [0.49, -0.49, 0.3],
                    [0, 0, -0.1]])
    np.testing.assert_array_equal(prism_mask(pts, hull), [1, 0, 0, 0, 1, 0])
    np.testing.assert_array_equal(prism_mask(pts, hull, PrismConfig(0.0, 1.0)), [1, 1, 1, 0, 1, 0])


@settings(max_examples=50, deadline=None)
@given(st.floats(-0.6, 0.6), st.floats(-0.6, 0.6))
def test_border_distance_of_a_square(u, v):
    hull = table_hull(PLANE, SQUARE)
    uv = (np.array([[u, v, 0.0]]) - hull.origin) @ hull.basis[:, :2]
    expected = 0.5 - max(abs(u), abs(v))
    if expected >= 0:  # inside a convex polygon: distance to the nearest edge line
        assert hull.border_distance(uv)[0] == pytest.approx(expected, abs=1e-12)
    assert hull.contains(uv)[0] == (expected >= -1e-12)


def test_degenerate_tables_raise_no_table_found():
    with pytest.raises(NoTableFound):
        table_hull(PLANE, SQUARE[:2])
    line = np.c_[np.linspace(0, 1, 10), np.zeros(10), np.zeros(10)]
    with pytest.raises(NoTableFound, match="degenerate"):
        table_hull(PLANE, line)


def test_prism_config_is_validated():
    assert PrismConfig() == PrismConfig(0.01, 0.5)
    with pytest.raises(InvalidConfig):
        PrismConfig(min_height=0.5, max_height=0.1)
