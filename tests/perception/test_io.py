"""Cloud files in and out: PCD/PLY through Open3D, colour, labels, organisation."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from hypothesis.extra.numpy import arrays

from graspling.errors import CloudFormatError
from graspling.perception.io import read_cloud, write_cloud
from graspling.perception.types import PointCloud
from tests.helpers import shared_path


def _organised(rng, h=6, w=8):
    pts = rng.normal(size=(h * w, 3))
    pts[[3, 17]] = np.nan
    colors = rng.integers(0, 256, size=(h * w, 3)) / 255.0
    labels = rng.integers(0, 50, size=h * w)
    return PointCloud(pts, colors, labels=labels, grid_shape=(h, w))


def test_pcd_round_trip_keeps_grid_colours_labels_and_nan(tmp_path, rng):
    cloud = _organised(rng)
    back = read_cloud(write_cloud(tmp_path / "c.pcd", cloud))
    assert back.grid_shape == (6, 8)
    np.testing.assert_allclose(back.points, cloud.points.astype(np.float32), equal_nan=True)
    np.testing.assert_allclose(back.colors, cloud.colors, atol=1e-9)
    np.testing.assert_array_equal(back.labels, cloud.labels)
    assert np.isnan(back.points[3]).all()


def test_ply_round_trip_keeps_colours_and_normals(tmp_path, rng):
    pts = rng.normal(size=(30, 3))
    normals = rng.normal(size=(30, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    cloud = PointCloud(pts, rng.random((30, 3)), normals)
    back = read_cloud(write_cloud(tmp_path / "c.ply", cloud))
    assert back.grid_shape is None
    np.testing.assert_allclose(back.points, pts, atol=1e-6)
    np.testing.assert_allclose(back.normals, normals, atol=1e-6)
    np.testing.assert_allclose(back.colors, np.round(cloud.colors * 255) / 255, atol=1e-9)


def test_plain_array_is_accepted_for_writing(tmp_path):
    back = read_cloud(write_cloud(tmp_path / "a.pcd", np.eye(3)))
    np.testing.assert_allclose(back.points, np.eye(3))
    assert back.colors is None


@settings(max_examples=15, deadline=None)
@given(arrays(np.float32, st.tuples(st.integers(1, 40), st.just(3)),
              elements=st.floats(-100, 100, width=32)))
def test_any_finite_cloud_round_trips_through_pcd(tmp_path_factory, pts):
    path = tmp_path_factory.mktemp("rt") / "c.pcd"
    back = read_cloud(write_cloud(path, pts.astype(np.float64)))
    np.testing.assert_array_equal(back.points, pts.astype(np.float64))


def test_missing_file_unknown_suffix_and_garbage_are_format_errors(tmp_path):
    with pytest.raises(CloudFormatError, match="not found"):
        read_cloud(tmp_path / "absent.pcd")
    (tmp_path / "c.xyz").write_text("0 0 0\n")
    with pytest.raises(CloudFormatError, match="unsupported"):
        read_cloud(tmp_path / "c.xyz")
    (tmp_path / "bad.pcd").write_bytes(b"\x00\x01garbage")
    with pytest.raises(CloudFormatError):
        read_cloud(tmp_path / "bad.pcd")
    with pytest.raises(CloudFormatError):
        write_cloud(tmp_path / "c.obj", np.zeros((2, 3)))


def test_truncated_pcd_is_a_format_error(tmp_path, rng):
    path = write_cloud(tmp_path / "c.pcd", rng.normal(size=(100, 3)))
    data = path.read_bytes()
    path.write_bytes(data[: len(data) - 600])
    with pytest.raises(CloudFormatError):
        read_cloud(path)


def test_mosd_scene_reads_organised_with_labels():
    cloud = read_cloud(shared_path("scenes", "mosd", "learn", "learn0.pcd"))
    assert cloud.grid_shape == (480, 640)
    assert cloud.colors is not None and cloud.colors.max() <= 1.0
    labels = set(np.unique(cloud.labels).tolist())
    assert 0 in labels and {1, 20, 30} <= labels
    invalid = ~np.isfinite(cloud.points).all(axis=1)
    # label 0 is exactly the invalid (NaN) returns, as the mOSD README says
    assert invalid.any() and np.array_equal(invalid, cloud.labels == 0)


@settings(max_examples=60, deadline=None)
@given(st.sampled_from([".pcd", ".ply"]), st.integers(0, 10**6), st.integers(0, 2),
       st.binary(min_size=1, max_size=40))
def test_damaged_files_read_or_raise_a_format_error(tmp_path_factory, suffix, where, how, noise):
    folder = tmp_path_factory.mktemp("fuzz")
    good = write_cloud(folder / f"good{suffix}",
                       PointCloud(np.random.default_rng(0).random((40, 3)),
                                  np.random.default_rng(1).random((40, 3))))
    data = bytearray(good.read_bytes())
    pos = where % len(data)
    if how == 0:
        data[pos:pos + len(noise)] = noise            # overwrite
    elif how == 1:
        data = data[:pos]                              # truncate
    else:
        data = data[:pos] + noise + data[pos:]         # insert
    bad = folder / f"bad{suffix}"
    bad.write_bytes(bytes(data))
    try:
        cloud = read_cloud(bad)
    except CloudFormatError:
        return
    assert cloud.points.ndim == 2 and cloud.points.shape[1] == 3


def test_a_label_field_of_nan_or_fractions_is_a_format_error(tmp_path):
    header = ("# .PCD v0.7\nVERSION 0.7\nFIELDS x y z label\nSIZE 4 4 4 4\nTYPE F F F F\n"
              "COUNT 1 1 1 1\nWIDTH 3\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 3\nDATA ascii\n")
    for labels, match in (("1 nan 2", "not finite"), ("1 2.5 2", "fractional"),
                          ("1 1e30 2", "64-bit")):
        path = tmp_path / "labels.pcd"
        rows = "".join(f"{i} 0 0 {value}\n" for i, value in enumerate(labels.split()))
        path.write_text(header + rows)
        with pytest.raises(CloudFormatError, match=match):
            read_cloud(path)
    # whole numbers stored as floats are labels
    path.write_text(header + "0 0 0 1\n1 0 0 20\n2 0 0 0\n")
    assert read_cloud(path).labels.tolist() == [1, 20, 0]
