"""Table-aligned oriented boxes."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from hypothesis.extra.numpy import arrays

from graspling.perception._kernels import column_bounds
from graspling.perception.boxes import table_aligned_box
from graspling.perception.types import TablePlane

PLANE = TablePlane([0.0, -0.8, -0.6], 0.9)


@settings(max_examples=40, deadline=None)
@given(arrays(np.float64, st.tuples(st.integers(1, 60), st.integers(1, 4)), elements=st.floats(-5, 5)))
def test_column_bounds_kernel_matches_numpy(values):
    lo, hi = column_bounds(values)
    np.testing.assert_array_equal(lo, values.min(axis=0))
    np.testing.assert_array_equal(hi, values.max(axis=0))


@settings(max_examples=40, deadline=None)
@given(arrays(np.float64, st.tuples(st.integers(1, 60), st.just(3)), elements=st.floats(-0.3, 0.3)))
def test_box_is_table_aligned_and_holds_every_point(pts):
    box = table_aligned_box(pts, PLANE)
    np.testing.assert_allclose(box.rotation[:, 2], PLANE.normal)
    np.testing.assert_allclose(box.rotation.T @ box.rotation, np.eye(3), atol=1e-12)
    assert np.linalg.det(box.rotation) == pytest.approx(1.0)
    assert box.contains(pts, tol=1e-9).all()
    assert np.all(box.extent >= 0)


def test_box_of_a_rotated_block_finds_its_sides():
    rng = np.random.default_rng(0)
    basis = PLANE.basis()
    local = rng.uniform([-0.1, -0.03, 0.0], [0.1, 0.03, 0.15], size=(4000, 3))
    yaw = 0.7
    rot = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
    pts = (local @ rot.T) @ basis.T + [0.1, 0.2, 1.0]
    box = table_aligned_box(pts, PLANE)
    np.testing.assert_allclose(box.extent, [0.2, 0.06, 0.15], atol=0.005)
    # x is the long side: along the block's rotated first axis (up to sign)
    assert abs(box.rotation[:, 0] @ (basis @ rot[:, 0])) > 0.999
