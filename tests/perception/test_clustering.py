"""Euclidean cluster extraction: both backends, size limits, ordering."""

import numpy as np
import pytest
from hypothesis import assume, given, settings, strategies as st
from hypothesis.extra.numpy import arrays

from graspling.errors import InvalidConfig, InvalidInput
from graspling.perception.clustering import ClusteringConfig, euclidean_clusters


def _same_partition(a, b):
    pairs = set(zip(a.tolist(), b.tolist()))
    return len(pairs) == len(set(a.tolist())) == len(set(b.tolist()))


@settings(max_examples=30, deadline=None)
@given(arrays(np.float64, st.tuples(st.integers(1, 120), st.just(3)), elements=st.floats(0, 0.3)),
       st.floats(0.005, 0.08))
def test_kdtree_and_dbscan_give_the_same_clusters(pts, tol):
    # the libraries differ only on pairs at exactly the tolerance (<= against <)
    dist = np.linalg.norm(pts[:, None] - pts[None], axis=2)
    assume(not np.any(np.abs(dist - tol) < 1e-9))
    a = euclidean_clusters(pts, tol, 1, 10**6, backend="kdtree")
    b = euclidean_clusters(pts, tol, 1, 10**6, backend="dbscan")
    assert _same_partition(a, b)


@settings(max_examples=30, deadline=None)
@given(arrays(np.float64, st.tuples(st.integers(2, 80), st.just(3)), elements=st.floats(0, 0.2)))
def test_clusters_are_chains_of_close_points(pts):
    tol = 0.03
    labels = euclidean_clusters(pts, tol, 1, 10**6)
    dist = np.linalg.norm(pts[:, None] - pts[None], axis=2)
    assume(not np.any(np.abs(dist - tol) < 1e-9))
    # points closer than the tolerance always share a cluster ...
    close = dist < tol
    assert np.all((labels[:, None] == labels[None, :]) | ~close)
    # ... and every cluster of two or more points is connected through such pairs
    for k in np.unique(labels):
        members = np.flatnonzero(labels == k)
        reached = {members[0]}
        frontier = [members[0]]
        while frontier:
            i = frontier.pop()
            for j in np.flatnonzero(close[i]):
                if j not in reached:
                    reached.add(j)
                    frontier.append(j)
        assert reached == set(members.tolist())


def test_size_filter_and_order_by_size():
    rng = np.random.default_rng(0)
    big = rng.uniform(0, 0.04, size=(300, 3))
    small = rng.uniform(0, 0.02, size=(60, 3)) + 1.0
    tiny = rng.uniform(0, 0.01, size=(5, 3)) + 2.0
    labels = euclidean_clusters(np.vstack([small, tiny, big]), 0.02, min_size=10, max_size=1000)
    assert np.all(labels[:60] == 1) and np.all(labels[60:65] == -1) and np.all(labels[65:] == 0)
    labels = euclidean_clusters(np.vstack([small, big]), 0.02, min_size=10, max_size=100)
    assert np.all(labels[:60] == 0) and np.all(labels[60:] == -1)


def test_bad_input_and_config():
    assert euclidean_clusters(np.zeros((0, 3))).shape == (0,)
    with pytest.raises(InvalidInput):
        euclidean_clusters(np.zeros((3, 2)))
    with pytest.raises(InvalidInput):
        euclidean_clusters(np.full((3, 3), np.nan))
    with pytest.raises(InvalidConfig):
        ClusteringConfig(method="kmeans")
    with pytest.raises(InvalidConfig):
        ClusteringConfig(min_size=10, max_size=5)


@settings(max_examples=80, deadline=None)
@given(st.integers(1, 300), st.integers(0, 2 ** 32 - 1), st.floats(0.0, 3.0))
def test_union_find_components_are_numbered_as_scipy(n, seed, edges_per_node):
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    from graspling.perception import _kernels

    rng = np.random.default_rng(seed)
    edges = rng.integers(0, n, (int(edges_per_node * n), 2))
    graph = coo_matrix((np.ones(len(edges), dtype=np.int8), (edges[:, 0], edges[:, 1])), shape=(n, n))
    expected = connected_components(graph, directed=False)[1]
    np.testing.assert_array_equal(_kernels.connected_components(n, edges.astype(np.int64)), expected)
