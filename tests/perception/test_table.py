"""The table: RANSAC plane, least-squares refit, orientation, horizontal tolerance."""

import numpy as np
import pytest

from graspling.errors import InvalidConfig, InvalidInput, NoTableFound
from graspling.perception.io import read_cloud
from graspling.perception.table import TableConfig, find_table, fit_plane_least_squares
from tests.helpers import shared_path


def _plane_points(rng, normal, offset, n=3000, noise=0.002, size=0.6):
    normal = np.asarray(normal, float) / np.linalg.norm(normal)
    helper = np.array([1.0, 0, 0]) if abs(normal[0]) < 0.9 else np.array([0, 1.0, 0])
    u = np.cross(normal, helper)
    u /= np.linalg.norm(u)
    v = np.cross(normal, u)
    uv = rng.uniform(-size / 2, size / 2, size=(n, 2))
    pts = uv[:, :1] * u + uv[:, 1:] * v - offset * normal
    return pts + rng.normal(scale=noise, size=pts.shape) * normal


def test_plane_is_found_and_normal_points_to_the_sensor(rng):
    normal = np.array([0.0, -0.8, -0.6])  # a table seen from above and behind
    pts = _plane_points(rng, normal, 0.9)
    fit = find_table(pts)
    assert fit.plane.normal @ normal > 0.999
    assert fit.plane.offset == pytest.approx(0.9, abs=0.003)
    assert fit.plane.offset > 0  # the sensor (origin) is above the table
    assert fit.plane.inlier_count == len(fit.inliers) > 0.95 * len(pts)


def test_least_squares_refit_is_exact_on_noise_free_points(rng):
    pts = _plane_points(rng, [0.1, 0.2, 1.0], -0.5, noise=0.0)
    normal, offset = fit_plane_least_squares(pts)
    expected = np.array([0.1, 0.2, 1.0]) / np.linalg.norm([0.1, 0.2, 1.0])
    assert abs(normal @ expected) == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(np.abs(pts @ normal + offset), 0.0, atol=1e-12)


def test_refit_is_at_least_as_accurate_as_ransac_alone(rng):
    truth = np.array([0.05, -0.7, -0.7])
    truth /= np.linalg.norm(truth)
    pts = _plane_points(rng, truth, 1.0, n=4000, noise=0.004)
    err = {}
    for refit in (False, True):
        fit = find_table(pts, TableConfig(refit=refit, seed=3))
        err[refit] = np.degrees(np.arccos(min(1.0, abs(fit.plane.normal @ truth))))
    assert err[True] <= err[False] + 1e-9
    assert err[True] < 0.3


def test_with_up_a_dominant_wall_is_skipped_for_the_horizontal_table(rng):
    up = np.array([0.0, 0.0, 1.0])
    wall = _plane_points(rng, [1.0, 0, 0], -1.0, n=5000)
    table = _plane_points(rng, up, 0.7, n=2000)
    fit = find_table(np.vstack([wall, table]), up=up)
    assert fit.plane.normal @ up > 0.999
    assert np.all(fit.inliers >= 5000 - 50)  # the table's points
    fit_no_up = find_table(np.vstack([wall, table]))
    assert abs(fit_no_up.plane.normal[0]) > 0.99  # without up the wall dominates


def test_no_horizontal_plane_raises_no_table_found(rng):
    wall = _plane_points(rng, [1.0, 0, 0], -1.0, n=3000)
    with pytest.raises(NoTableFound, match="horizontal"):
        find_table(wall, up=[0, 0, 1])


def test_too_few_points_or_scattered_points_raise_no_table_found(rng):
    with pytest.raises(NoTableFound, match="too few"):
        find_table(np.zeros((1, 3)))
    blob = rng.uniform(-1, 1, size=(3000, 3))
    with pytest.raises(NoTableFound):
        find_table(blob, TableConfig(min_inliers=500))


def test_same_seed_gives_the_same_plane(rng):
    pts = _plane_points(rng, [0.0, 0.3, 1.0], 1.0, noise=0.003)
    a, b = find_table(pts), find_table(pts)
    np.testing.assert_array_equal(a.inliers, b.inliers)
    np.testing.assert_allclose(a.plane.normal, b.plane.normal)


def test_bad_arguments_are_named_errors():
    with pytest.raises(InvalidInput, match="up"):
        find_table(np.zeros((10, 3)), up=[0, 0, 0])
    with pytest.raises(InvalidInput, match="finite"):
        find_table(np.full((100, 3), np.nan))
    with pytest.raises(InvalidConfig):
        TableConfig(probability=1.5)
    with pytest.raises(InvalidConfig):
        TableConfig(ransac_n=2)


def test_milk_scene_table_is_the_floor_seen_from_above():
    from graspling.perception.preprocess import preprocess

    cloud = read_cloud(shared_path("scenes", "pcl", "milk_cartoon_all_small_clorox.pcd"))
    fit = find_table(preprocess(cloud).downsampled)
    # the camera looks down at the carpet at about 35 degrees: normal (0, -0.82, -0.57)
    np.testing.assert_allclose(fit.plane.normal, [0.0, -0.82, -0.57], atol=0.03)
    assert 0.4 < fit.plane.offset < 0.55
