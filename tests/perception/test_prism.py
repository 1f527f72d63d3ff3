"""The polygonal prism: hull in the plane frame, heights, border distances."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.spatial import QhullError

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


def _qhull_of_all(uv):
    from scipy.spatial import ConvexHull

    hull = ConvexHull(uv)
    return uv[hull.vertices], hull.equations


@settings(max_examples=80, deadline=None)
@given(st.integers(3, 3000), st.integers(0, 2 ** 32 - 1),
       st.sampled_from(["disc", "square", "grid", "thin", "duplicates"]))
def test_hull_from_the_points_outside_the_octagon_equals_qhull_of_all(n, seed, shape):
    # the filter leaves out only points that cannot be hull vertices; qhull on the rest
    # must give the same vertices, in the same order, and the same edge equations
    rng = np.random.default_rng(seed)
    if shape == "disc":
        r, a = np.sqrt(rng.uniform(0, 1, n)), rng.uniform(0, 2 * np.pi, n)
        uv = np.c_[r * np.cos(a), r * np.sin(a)] * 0.6
    elif shape == "square":
        turn = np.array([[np.cos(0.3), -np.sin(0.3)], [np.sin(0.3), np.cos(0.3)]])
        uv = rng.uniform(-0.5, 0.5, (n, 2)) @ turn
    elif shape == "grid":  # a voxel grid: many collinear points on the border
        side = max(2, int(np.sqrt(n)))
        uv = np.stack(np.meshgrid(np.arange(side), np.arange(side)), -1).reshape(-1, 2) * 0.01
    elif shape == "thin":
        uv = np.c_[rng.uniform(-1, 1, n), rng.uniform(-1e-3, 1e-3, n)]
    else:
        uv = np.repeat(rng.uniform(-0.5, 0.5, (max(3, n // 4), 2)), 4, axis=0)
    points = np.c_[uv, np.zeros(len(uv))]
    basis = PLANE.basis()
    origin = PLANE.project(points.mean(axis=0, keepdims=True))[0]
    try:
        vertices, equations = _qhull_of_all((points - origin) @ basis[:, :2])
    except QhullError:
        with pytest.raises(NoTableFound):
            table_hull(PLANE, points)
        return
    hull = table_hull(PLANE, points)
    np.testing.assert_array_equal(hull.vertices_2d, vertices)
    np.testing.assert_array_equal(hull.equations, equations)


def test_hull_of_real_tables_equals_qhull_of_all_inliers():
    from graspling.perception import read_cloud
    from graspling.perception.preprocess import preprocess
    from graspling.perception.table import find_table
    from tests.helpers import shared_path

    for name in ("milk_cartoon_all_small_clorox.pcd", "table_scene_mug_stereo_textured.pcd"):
        down = preprocess(read_cloud(shared_path("scenes", "pcl", name))).downsampled
        fit = find_table(down)
        table = down.points[fit.inliers]
        hull = table_hull(fit.plane, table)
        vertices, equations = _qhull_of_all((table - hull.origin) @ hull.basis[:, :2])
        np.testing.assert_array_equal(hull.vertices_2d, vertices)
        np.testing.assert_array_equal(hull.equations, equations)
