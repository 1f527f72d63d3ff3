"""Preprocessing: invalid returns, range, voxel grid with trace, robot removal."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from hypothesis.extra.numpy import arrays

from graspling.errors import CloudError, CloudTooLarge, InvalidConfig
from graspling.perception import _kernels
from graspling.perception.preprocess import (PreprocessConfig, _select_kept, _voxelize, _voxelize_numpy,
                                   _voxelize_sorted, preprocess, voxel_grid, voxel_groups)
from graspling.perception.types import OrientedBox, PointCloud


def test_nan_inf_and_out_of_range_points_are_dropped():
    pts = np.array([[0, 0, 1.0], [np.nan, 0, 1], [np.inf, 0, 0], [0, 0, 2.0], [0, 0, 0.1]])
    out = preprocess(pts, PreprocessConfig(min_range=0.2, max_range=1.5, voxel_size=0))
    np.testing.assert_array_equal(out.cloud.points, [[0, 0, 1.0]])
    np.testing.assert_array_equal(out.cloud.indices, [0])


def test_voxel_grid_centroids_and_trace_back_to_points():
    pts = np.array([[0.001, 0.001, 0.001], [0.009, 0.009, 0.009], [0.015, 0.0, 0.0]])
    colors = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, 1.0, 0]])
    grid = voxel_grid(PointCloud(pts, colors), 0.01)
    np.testing.assert_allclose(grid.cloud.points, [[0.005, 0.005, 0.005], [0.015, 0, 0]])
    np.testing.assert_allclose(grid.cloud.colors, [[0.5, 0, 0.5], [0, 1, 0]])
    np.testing.assert_array_equal(grid.voxel_of, [0, 0, 1])
    np.testing.assert_array_equal(grid.cloud.indices, [0, 2])
    np.testing.assert_array_equal(grid.expand([False, True]), [False, False, True])


@settings(max_examples=40, deadline=None)
@given(arrays(np.float64, st.tuples(st.integers(1, 300), st.just(3)),
              elements=st.floats(-2, 2)),
       st.sampled_from([0.005, 0.01, 0.05, 0.3]))
def test_voxel_kernel_matches_numpy_reference(pts, size):
    order, starts, voxel_of = voxel_groups(pts, size)
    ref_of, ref_centroid = _voxelize_numpy(pts, size)
    np.testing.assert_array_equal(voxel_of, ref_of)
    grid = voxel_grid(PointCloud(pts), size)
    np.testing.assert_allclose(grid.cloud.points, ref_centroid, atol=1e-12)
    # every voxel's run in `order` holds exactly its points
    for v in range(len(starts) - 1):
        assert set(voxel_of[order[starts[v]:starts[v + 1]]].tolist()) == {v}


@settings(max_examples=40, deadline=None)
@given(arrays(np.float64, st.tuples(st.integers(1, 400), st.just(3)),
              elements=st.floats(-1, 1)),
       st.sampled_from([0.002, 0.01, 0.05, 0.3]), st.booleans())
def test_counting_sort_voxel_grid_equals_the_sorted_one(pts, size, with_colors):
    # the counting sort must give the argsort path's order, runs, trace and means,
    # bit for bit (0.002 m on a 2 m cube exceeds the bin budget: the argsort path)
    colors = np.abs(np.sin(pts * 7.0)) if with_colors else None
    fast = _voxelize(pts, colors, size)
    slow = _voxelize_sorted(pts, colors, size)
    for a, b in zip(fast[:4], slow[:4]):
        np.testing.assert_array_equal(a, b)
    if with_colors:
        np.testing.assert_array_equal(fast[4], slow[4])
    else:
        assert fast[4] is None and slow[4] is None


def test_counting_sort_on_a_dense_kinect_like_grid():
    rng = np.random.default_rng(3)
    pts = rng.uniform(0, 0.5, (20000, 3))
    pts[::7] = pts[::7].round(2)  # points exactly on voxel borders
    colors = rng.uniform(0, 1, (20000, 3))
    fast = _voxelize(pts, colors, 0.01)
    slow = _voxelize_sorted(pts, colors, 0.01)
    for a, b in zip(fast, slow):
        np.testing.assert_array_equal(a, b)


def test_robot_boxes_and_mask_remove_points():
    pts = np.array([[0, 0, 1.0], [0.5, 0, 1.0], [0, 0.5, 1.0]])
    box = OrientedBox([0.5, 0, 1.0], np.eye(3), [0.1, 0.1, 0.1])
    out = preprocess(pts, PreprocessConfig(voxel_size=0), robot=[box])
    np.testing.assert_array_equal(out.cloud.indices, [0, 2])
    out = preprocess(pts, PreprocessConfig(voxel_size=0), robot=np.array([True, False, False]))
    np.testing.assert_array_equal(out.cloud.indices, [1, 2])
    with pytest.raises(CloudError, match="robot mask"):
        preprocess(pts, robot=np.array([True, False]))


def test_bad_input_and_config_raise_named_errors():
    with pytest.raises(CloudError, match=r"shape \(N, 3\)"):
        preprocess(np.zeros((4, 2)))
    with pytest.raises(CloudError, match="numeric"):
        preprocess(np.array([["a", "b", "c"]]))
    with pytest.raises(CloudTooLarge):
        preprocess(np.zeros((11, 3)), PreprocessConfig(max_points=10))
    with pytest.raises(InvalidConfig):
        PreprocessConfig(min_range=2.0, max_range=1.0)
    with pytest.raises(InvalidConfig):
        PreprocessConfig(voxel_size=-0.01)


def test_all_nan_cloud_preprocesses_to_empty():
    out = preprocess(np.full((50, 3), np.nan))
    assert len(out.cloud) == 0 and len(out.downsampled) == 0


@pytest.mark.parametrize("with_indices", [False, True])
def test_selecting_the_kept_points_equals_cloud_select(rng, with_indices):
    n = 60
    cloud = PointCloud(rng.normal(size=(n, 3)), rng.uniform(0, 1, (n, 3)), rng.normal(size=(n, 3)),
                       rng.integers(0, 5, n), grid_shape=None if with_indices else (6, 10),
                       indices=rng.permutation(200)[:n] if with_indices else None)
    kept = np.flatnonzero(rng.uniform(size=n) < 0.5)
    fast, slow = _select_kept(cloud, kept), cloud.select(kept)
    for name in ("points", "colors", "normals", "labels", "indices"):
        np.testing.assert_array_equal(getattr(fast, name), getattr(slow, name))
    assert fast.source_shape == slow.source_shape and fast.grid_shape is None


@settings(max_examples=60, deadline=None)
@given(arrays(np.float64, st.tuples(st.integers(1, 300), st.just(3)),
              elements=st.floats(-3, 3)),
       st.sampled_from([0.001, 0.005, 0.01, 0.07, 0.3]))
def test_voxel_keys_equal_the_floor_of_every_point(pts, size):
    # the grid is anchored at the minimum cell of the points, found from the extreme
    # coordinates: it must be the minimum over the points' own cells
    cells = np.floor(pts / size).astype(np.int64)
    lo, dims = cells.min(axis=0), cells.max(axis=0) - cells.min(axis=0) + 1
    rel = cells - lo
    keys, got_dims = _kernels.voxel_keys(np.ascontiguousarray(pts), size)
    np.testing.assert_array_equal(got_dims, dims)
    np.testing.assert_array_equal(keys, (rel[:, 0] * dims[1] + rel[:, 1]) * dims[2] + rel[:, 2])


def test_the_kept_counting_table_is_left_zeroed_between_clouds(rng):
    import sys

    pre_module = sys.modules["graspling.perception.preprocess"]  # the function shadows it

    clouds = [rng.uniform(-0.3, 0.3, (n, 3)) + [0, 0, 1] for n in (5000, 300, 5000)]
    for pts in clouds:  # a large grid, a small one inside it, the large one again
        fast = _voxelize(pts, None, 0.01)
        slow = _voxelize_sorted(pts, None, 0.01)
        for a, b in zip(fast[:4], slow[:4]):
            np.testing.assert_array_equal(a, b)
        assert not pre_module._SCRATCH.table.any()
