"""Keypoints, normals and spin images (PCL's SpinImageEstimation layout and voting)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from hypothesis.extra.numpy import arrays

from graspling.errors import EmptyCloud, InvalidConfig, InvalidInput
from graspling.perception import _kernels
from graspling.perception import PointCloud, detect_objects, read_cloud
from graspling.perception.spin_images import (DescriptorConfig, _spin_image_blocks, compute_spin_images,
                                    estimate_normals, object_surface, spin_images,
                                    spin_images_reference, voxel_keypoints)
from numba import njit
from tests.helpers import shared_path

IW, SL = 4, 0.05
BIN = SL / IW / math.sqrt(2)
Z = np.array([[0.0, 0.0, 1.0]])


def _image(surface, normals=None, **kw):
    surface = np.asarray(surface, float)
    normals = np.tile(Z, (len(surface), 1)) if normals is None else np.asarray(normals, float)
    return spin_images(np.zeros((1, 3)), Z, surface, normals, **kw)[0].reshape(IW + 1, 2 * IW + 1)


def test_layout_is_rows_alpha_columns_beta_with_bilinear_votes():
    # the keypoint itself (skipped) and one point at alpha = 1.5 bins, beta = 0.5 bins
    image = _image([[0, 0, 0], [1.5 * BIN, 0, 0.5 * BIN]])
    expected = np.zeros((IW + 1, 2 * IW + 1))
    expected[1:3, IW:IW + 2] = 0.25
    np.testing.assert_allclose(image, expected, atol=1e-12)


def test_points_below_the_keypoint_vote_into_the_left_columns():
    image = _image([[0, 0, 0], [0.25 * BIN, 0, -2.0 * BIN], [0.25 * BIN, 0, -2.0 * BIN]])
    # beta = -2 bins: column IW - 2 exactly (b = 0), alpha = 0.25: rows 0 and 1
    np.testing.assert_allclose(image[0, IW - 2], 0.75, atol=1e-12)
    np.testing.assert_allclose(image[1, IW - 2], 0.25, atol=1e-12)
    assert image.sum() == pytest.approx(1.0)


def test_points_outside_the_support_cylinder_do_not_vote():
    # inside the search sphere (|q| < SL) but alpha >= SL / sqrt(2)
    image = _image([[0, 0, 0], [0.9 * SL, 0, 0], [BIN, 0, 0]])
    assert image.sum() == pytest.approx(1.0)
    np.testing.assert_allclose(image[1, IW], 1.0, atol=1e-12)
    lonely = _image([[0, 0, 0], [0.9 * SL, 0, 0]])
    assert lonely.sum() == 0.0  # nothing voted: left unnormalised (PCL would give NaN)


def test_support_angle_skips_turned_normals_but_keeps_counter_directed_ones():
    pts = [[0, 0, 0], [BIN, 0, 0], [2 * BIN, 0, 0]]
    normals = [[0, 0, 1.0], [1.0, 0, 0], [0, 0, -1.0]]
    image = _image(pts, normals, support_angle_cos=0.5)
    np.testing.assert_allclose(image[2, IW], 1.0, atol=1e-12)  # only the flipped one
    image = _image(pts, normals)
    np.testing.assert_allclose(image[[1, 2], IW], [0.5, 0.5], atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(arrays(np.float64, st.tuples(st.integers(1, 60), st.just(3)), elements=st.floats(-0.06, 0.06)),
       arrays(np.float64, st.tuples(st.integers(1, 60), st.just(3)), elements=st.floats(-1, 1)),
       st.integers(1, 6), st.floats(0.01, 0.1), st.sampled_from([0.0, 0.3, 0.9]))
def test_kernel_matches_the_numpy_reference(surface, raw_normals, iw, sl, angle_cos):
    n = len(surface)
    normals = np.resize(raw_normals, (n, 3)) + np.array([0, 0, 1e-3])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    keys = surface[: max(1, n // 3)]
    fast = spin_images(keys, normals[: len(keys)], surface, normals, iw, sl, angle_cos)
    ref = spin_images_reference(keys, normals[: len(keys)], surface, normals, iw, sl, angle_cos)
    assert fast.shape == (len(keys), (iw + 1) * (2 * iw + 1))
    # NumPy's dot rounds differently from the kernel's sum; on points 1e-11 m apart
    # (which hypothesis finds) a weight near 1e-9 then differs in its second digit
    np.testing.assert_allclose(fast, ref, atol=1e-9)
    sums = fast.sum(axis=1)
    assert np.all((np.abs(sums - 1) < 1e-9) | (sums == 0))


@settings(max_examples=40, deadline=None)
@given(arrays(np.float64, st.tuples(st.integers(1, 80), st.just(3)), elements=st.floats(-0.1, 0.1)),
       st.sampled_from([0.01, 0.02, 0.05]))
def test_keypoints_are_the_real_points_nearest_each_voxel_centroid(pts, vs):
    keys = voxel_keypoints(pts, vs)
    cells = np.floor(pts / vs).astype(np.int64)
    unique = np.unique(cells, axis=0)
    assert len(keys) == len(unique)
    for k in keys:
        members = np.flatnonzero((cells == cells[k]).all(axis=1))
        centroid = pts[members].mean(axis=0)
        d = np.linalg.norm(pts[members] - centroid, axis=1)
        assert np.linalg.norm(pts[k] - centroid) <= d.min() + 1e-15


def test_normals_of_a_plane_face_the_viewpoint(rng):
    pts = np.c_[rng.uniform(-0.1, 0.1, (500, 2)), np.full(500, 1.0)]
    normals = estimate_normals(pts)
    np.testing.assert_allclose(normals, np.tile([0, 0, -1.0], (500, 1)), atol=1e-6)


def test_spin_images_of_a_plane_lie_on_the_beta_zero_columns(rng):
    pts = np.c_[rng.uniform(-0.08, 0.08, (3000, 2)), np.full(3000, 1.0)]
    keypoints, images = compute_spin_images(pts)
    assert images.shape == (len(keypoints), 45)
    np.testing.assert_allclose(images.sum(axis=1), 1.0)
    grid = images.reshape(-1, IW + 1, 2 * IW + 1)
    assert np.all(grid[:, :, [0, 1, 2, 6, 7, 8]].sum(axis=(1, 2)) < 1e-6)
    # 16 cm square, 1 cm keypoint voxels: one keypoint per voxel
    assert 200 < len(keypoints) <= 17 * 17


def test_descriptor_config_and_inputs_are_checked():
    assert DescriptorConfig().n_bins == 45
    with pytest.raises(InvalidConfig):
        DescriptorConfig(image_width=0)
    with pytest.raises(InvalidConfig):
        DescriptorConfig(support_angle_cos=1.5)
    with pytest.raises(EmptyCloud):
        compute_spin_images(np.full((5, 3), np.nan))
    with pytest.raises(InvalidInput):
        spin_images(np.zeros((1, 3)), np.zeros((2, 3)), np.zeros((3, 3)), np.zeros((3, 3)))
    with pytest.raises(InvalidInput):
        spin_images(np.zeros((1, 2)), np.zeros((1, 2)), np.zeros((3, 3)), np.zeros((3, 3)))


def test_single_point_object_has_one_empty_spin_image():
    keypoints, images = compute_spin_images(np.array([[0.0, 0.0, 1.0]]))
    assert keypoints.shape == (1, 3) and np.all(images == 0)


@settings(max_examples=30, deadline=None)
@given(arrays(np.float64, st.tuples(st.integers(0, 150), st.just(3)),
              elements=st.one_of(st.floats(-0.1, 0.1), st.just(0.0), st.just(np.nan))),
       st.booleans())
def test_random_object_clouds_give_valid_descriptors_or_a_named_error(pts, flatten):
    from graspling.errors import GrasplingError

    if flatten and len(pts):
        pts = pts.copy()
        pts[:, 2] = 0.5  # coplanar; with the zeros above also duplicates and lines
    try:
        keypoints, images = compute_spin_images(pts)
    except GrasplingError:
        assert not np.isfinite(pts).all(axis=1).any()
        return
    assert images.shape == (len(keypoints), 45)
    assert np.all(np.isfinite(images)) and np.all(images >= 0)
    sums = images.sum(axis=1)
    assert np.all((np.abs(sums - 1) < 1e-9) | (sums == 0))


@pytest.mark.parametrize("blocks", [2, 3, 7])
def test_spin_images_in_parallel_blocks_equal_one_kernel_call(rng, blocks):
    # the keypoints cut into blocks run on threads: each image must be the one a
    # single call computes, bit for bit, in the keypoints' order
    surface = np.c_[rng.uniform(-0.04, 0.04, (900, 2)), rng.uniform(0.98, 1.0, 900)]
    normals = estimate_normals(surface)
    keys = voxel_keypoints(surface, 0.01)
    args = (surface[keys], normals[keys], surface, normals, 4, 0.05, 0.3)
    whole, whole_counts = _kernels.spin_images(*args)
    split, split_counts = _spin_image_blocks(*args, blocks=blocks)
    np.testing.assert_array_equal(split, whole)
    np.testing.assert_array_equal(split_counts, whole_counts)


def test_a_thread_limit_gives_the_same_descriptors_and_is_restored(rng, monkeypatch):
    import sys

    import open3d as o3d

    from graspling.perception import limit_threads, set_thread_limit, thread_limit

    # the module (its name is shadowed by the function on the package)
    spin_module = sys.modules["graspling.perception.spin_images"]
    monkeypatch.setattr(spin_module, "_MIN_KEYPOINTS_PER_BLOCK", 4)  # blocks on a small cloud
    monkeypatch.setattr(spin_module, "thread_limit", lambda: 3)      # as on a 3-core machine
    cloud = np.c_[rng.uniform(-0.05, 0.05, (1500, 2)), rng.uniform(0.95, 1.0, 1500)]
    calls = []
    kernel = spin_module._kernels.spin_images

    def counting(*args):
        calls.append(len(args[0]))
        return kernel(*args)

    monkeypatch.setattr(spin_module._kernels, "spin_images", counting)
    free = compute_spin_images(cloud)
    assert len(calls) == 3                                # one kernel call per block
    monkeypatch.undo()
    monkeypatch.setattr(spin_module, "_MIN_KEYPOINTS_PER_BLOCK", 4)
    monkeypatch.setattr(spin_module._kernels, "spin_images", counting)
    calls.clear()
    open3d_before = o3d.utility.get_max_threads()
    with limit_threads(1):
        assert thread_limit() == 1 and o3d.utility.get_max_threads() == 1
        one = compute_spin_images(cloud)
    assert len(calls) == 1                                # one block on one thread
    assert o3d.utility.get_max_threads() == open3d_before  # Open3D's limit lifted again
    np.testing.assert_array_equal(one.spin_images, free.spin_images)
    np.testing.assert_array_equal(one.keypoints, free.keypoints)
    set_thread_limit(np.int64(2))                        # numpy integers are integers
    assert thread_limit() == 2
    set_thread_limit(None)
    for bad in (0, -1, 1.5, True):
        with pytest.raises(InvalidConfig, match="thread limit"):
            set_thread_limit(bad)


# -- the kernel's three passes against the one-pass loop they replaced --------------
@njit(cache=False)
def _one_pass_spin_images(keypoints, keypoint_normals, surface, surface_normals, image_width,
                          search_radius, support_angle_cos):
    """The spin-image kernel as one loop over each keypoint's x window (the code before
    it was split into passes): the images must stay equal to these, bit for bit."""
    eps = np.finfo(np.float64).eps
    m = keypoints.shape[0]
    by_x = np.argsort(surface[:, 0])
    sx, sy, sz = surface[by_x, 0].copy(), surface[by_x, 1].copy(), surface[by_x, 2].copy()
    snx, sny = surface_normals[by_x, 0].copy(), surface_normals[by_x, 1].copy()
    snz = surface_normals[by_x, 2].copy()
    rows, cols = image_width + 1, 2 * image_width + 1
    out = np.zeros((m, rows * cols))
    counts = np.zeros(m, dtype=np.int64)
    bin_size = search_radius / image_width / math.sqrt(2.0)
    limit = bin_size * image_width
    r2 = search_radius * search_radius
    for k in range(m):
        px, py, pz = keypoints[k, 0], keypoints[k, 1], keypoints[k, 2]
        nx, ny, nz = keypoint_normals[k, 0], keypoint_normals[k, 1], keypoint_normals[k, 2]
        lo = np.searchsorted(sx, px - search_radius)
        hi = np.searchsorted(sx, px + search_radius)
        neighbours = 0
        for i in range(lo, hi):
            dx, dy, dz = sx[i] - px, sy[i] - py, sz[i] - pz
            d2 = dx * dx + dy * dy + dz * dz
            if d2 >= r2:
                continue
            neighbours += 1
            if support_angle_cos > 0.0:
                cos_n = max(-1.0, min(1.0, nx * snx[i] + ny * sny[i] + nz * snz[i]))
                if abs(cos_n) < support_angle_cos:
                    continue
            norm = math.sqrt(d2)
            if abs(norm) < 10 * eps:
                continue
            cos_dir = max(-1.0, min(1.0, (dx * nx + dy * ny + dz * nz) / norm))
            beta = norm * cos_dir
            alpha = norm * math.sqrt(1.0 - cos_dir * cos_dir)
            if abs(beta) >= limit or alpha >= limit:
                continue
            beta_bin = math.floor(beta / bin_size) + image_width
            alpha_bin = math.floor(alpha / bin_size)
            if alpha_bin == image_width:
                alpha_bin -= 1
                alpha = bin_size * (alpha_bin + 1) - eps
            if beta_bin == 2 * image_width:
                beta_bin -= 1
                beta = bin_size * (beta_bin - image_width + 1) - eps
            a = alpha / bin_size - alpha_bin
            b = beta / bin_size - beta_bin + image_width
            base = int(alpha_bin) * cols + int(beta_bin)
            out[k, base] += (1 - a) * (1 - b)
            out[k, base + cols] += a * (1 - b)
            out[k, base + 1] += (1 - a) * b
            out[k, base + cols + 1] += a * b
        counts[k] = neighbours
        s = out[k].sum()
        if neighbours > 1 and s > 0.0:
            out[k] /= s
    return out, counts


@settings(max_examples=60, deadline=None)
@given(arrays(np.float64, st.tuples(st.integers(1, 300), st.just(3)), elements=st.floats(-0.08, 0.08)),
       st.integers(1, 8), st.floats(0.01, 0.1), st.sampled_from([0.0, 0.3, 0.5, 0.9]),
       st.integers(0, 2 ** 32 - 1))
def test_kernel_passes_equal_the_one_pass_loop_bit_for_bit(surface, iw, sl, angle_cos, seed):
    rng = np.random.default_rng(seed)
    normals = rng.normal(size=surface.shape) + np.array([0, 0, 1e-3])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    # keypoints on surface points (the keypoint itself), between them and on bin borders
    on_borders = surface[:5] + sl / iw / math.sqrt(2) * rng.integers(-iw, iw, (min(5, len(surface)), 3))
    keys = np.vstack([surface[::3], on_borders])
    args = (np.ascontiguousarray(keys), np.ascontiguousarray(np.resize(normals, keys.shape)),
            surface, normals, iw, sl, angle_cos)
    images, counts = _kernels.spin_images(*args)
    twin_images, twin_counts = _one_pass_spin_images(*args)
    np.testing.assert_array_equal(images, twin_images)
    np.testing.assert_array_equal(counts, twin_counts)


def test_kernel_passes_equal_the_one_pass_loop_on_a_real_object():
    cloud = read_cloud(shared_path("scenes", "pcl", "milk_cartoon_all_small_clorox.pcd"))
    config = DescriptorConfig()
    for obj in detect_objects(cloud).objects:
        surface = object_surface(obj.cloud, config).points
        normals = estimate_normals(surface, config)
        for iw, angle_cos, keys in ((4, 0.0, voxel_keypoints(surface, 0.01)),
                                    (8, 0.5, np.arange(len(surface)))):  # PCL's workload
            args = (np.ascontiguousarray(surface[keys]), np.ascontiguousarray(normals[keys]),
                    surface, normals, iw, 0.05, angle_cos)
            np.testing.assert_array_equal(_kernels.spin_images(*args)[0],
                                          _one_pass_spin_images(*args)[0])


# -- normals: the kernel against Open3D, bit for bit ------------------------------------
def _open3d_normals(points, config):
    import open3d as o3d

    legacy = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    legacy.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(
        radius=config.normal_radius, max_nn=config.normal_max_nn))
    legacy.orient_normals_towards_camera_location(np.asarray(config.viewpoint, dtype=np.float64))
    return np.asarray(legacy.normals)


@settings(max_examples=40, deadline=None)
@given(st.integers(3, 1500), st.integers(0, 2 ** 32 - 1), st.sampled_from([0.01, 0.02, 0.05]),
       st.sampled_from([3, 10, 30]), st.sampled_from(["box", "plane", "line", "sphere"]))
def test_normals_equal_open3d_bit_for_bit(n, seed, radius, max_nn, shape):
    rng = np.random.default_rng(seed)
    if shape == "box":
        pts = rng.uniform(-0.06, 0.06, (n, 3)) + [0, 0, 1]
    elif shape == "plane":
        pts = np.c_[rng.uniform(-0.1, 0.1, (n, 2)), np.full(n, 0.8)] @ _rotation(rng).T
    elif shape == "line":
        pts = np.outer(rng.uniform(-0.1, 0.1, n), rng.normal(size=3)) + [0.1, 0, 1]
    else:
        d = rng.normal(size=(n, 3))
        pts = 0.05 * d / np.linalg.norm(d, axis=1, keepdims=True) + [0, 0.2, 0.9]
    config = DescriptorConfig(normal_radius=radius, normal_max_nn=max_nn,
                              viewpoint=tuple(rng.uniform(-0.5, 0.5, 3)))
    theirs = _open3d_normals(pts, config)
    ours, tied = _kernels.surface_normals(pts, radius, max_nn, np.asarray(config.viewpoint),
                                          np.arange(n))
    np.testing.assert_array_equal(ours[~tied], theirs[~tied])
    np.testing.assert_array_equal(estimate_normals(pts, config), theirs)


def _rotation(rng):
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return q


def test_normals_equal_open3d_on_real_objects_and_in_thread_blocks():
    config = DescriptorConfig()
    for name in ("milk_cartoon_all_small_clorox.pcd", "table_scene_mug_stereo_textured.pcd"):
        cloud = read_cloud(shared_path("scenes", "pcl", name))
        for obj in detect_objects(cloud).objects:
            for resolution in (0.005, 0.0):  # the 5 mm surface and every point
                surface = object_surface(obj.cloud, config.replace(surface_voxel_size=resolution))
                np.testing.assert_array_equal(estimate_normals(surface.points, config),
                                              _open3d_normals(surface.points, config))


def test_normals_of_a_large_extent_use_coarser_cells_and_stay_equal(rng):
    # two far-apart patches: the cell table would be huge at half the radius
    pts = np.vstack([rng.uniform(-0.03, 0.03, (300, 3)) + [0, 0, 1],
                     rng.uniform(-0.03, 0.03, (300, 3)) + [40.0, -30.0, 60.0]])
    config = DescriptorConfig()
    np.testing.assert_array_equal(estimate_normals(pts, config), _open3d_normals(pts, config))


@settings(max_examples=200, deadline=None)
@given(arrays(np.float64, (3, 3), elements=st.floats(-1, 1).filter(lambda x: x == 0 or abs(x) > 1e-6)),
       st.integers(0, 2))
def test_smallest_eigenvector_matches_numpy_eigh(m, zeros):
    # entries of 1e-6 or more: squares of smaller off-diagonal entries underflow, and
    # the matrix then counts as diagonal (as in Open3D)
    a = m @ m.T
    if zeros:  # eigenvalues repeated, or a diagonal matrix
        a = np.diag(np.diag(a)) if zeros == 1 else np.eye(3) * a[0, 0]
    vec = np.array(_kernels.smallest_eigenvector(a[0, 0], a[0, 1], a[0, 2], a[1, 1], a[1, 2], a[2, 2]))
    values, vectors = np.linalg.eigh(a)
    if np.abs(a).max() == 0:
        assert np.all(vec == 0)
        return
    diagonal = np.diag(a)
    if np.all(a == np.diag(diagonal)):
        # as Open3D: the axis of a strictly smallest diagonal entry, else z
        smallest = [i for i in range(3) if all(diagonal[i] < diagonal[j] for j in range(3) if j != i)]
        np.testing.assert_array_equal(vec, np.eye(3)[smallest[0] if smallest else 2])
        return
    assert np.linalg.norm(vec) == pytest.approx(1.0)
    # an eigenvector of the smallest eigenvalue (for repeated ones, any in its space)
    scale = max(np.abs(values).max(), 1e-300)
    assert np.linalg.norm(a @ vec - values[0] * vec) <= 1e-6 * scale


def test_the_caller_does_every_block_when_no_helper_thread_starts(monkeypatch):
    # on a busy machine a pool thread may not run before the caller is done: the
    # caller takes every block itself and the helper that never started is cancelled
    import sys
    from concurrent.futures import Future

    spin_module = sys.modules["graspling.perception.spin_images"]

    class IdlePool:
        def submit(self, fn, *args):
            return Future()  # never runs; cancel() succeeds

    monkeypatch.setattr(spin_module, "_pool", lambda: IdlePool())
    done = []
    assert spin_module._run_blocks(lambda k: done.append(k) or 10 * k, 4) == [0, 10, 20, 30]
    assert done == [0, 1, 2, 3]
    monkeypatch.undo()
    assert spin_module._run_blocks(lambda k: 10 * k, 5) == [0, 10, 20, 30, 40]


def test_normals_at_chosen_points_equal_those_of_all_points(rng):
    pts = np.vstack([np.c_[rng.uniform(-0.05, 0.05, (1500, 2)), rng.uniform(0.98, 1.0, 1500)],
                     np.repeat(rng.uniform(-0.05, 0.05, (20, 3)) + [0, 0, 1], 3, axis=0)])  # ties
    at = rng.choice(len(pts), 300, replace=False)
    config = DescriptorConfig()
    np.testing.assert_array_equal(estimate_normals(pts, config, at=at), estimate_normals(pts, config)[at])
    assert estimate_normals(pts, config, at=np.zeros(0, int)).shape == (0, 3)


@pytest.mark.parametrize("angle_cos", [0.0, 0.5])
def test_descriptors_with_keypoint_normals_only_equal_those_with_every_normal(rng, angle_cos):
    # without a support angle the surface normals are never read: computing only the
    # keypoints' normals gives the same images
    cloud = np.c_[rng.uniform(-0.05, 0.05, (2000, 2)), rng.uniform(0.97, 1.0, 2000)]
    config = DescriptorConfig(support_angle_cos=angle_cos)
    ours = compute_spin_images(cloud, config)
    surface = object_surface(PointCloud(cloud), config).points
    normals = estimate_normals(surface, config)
    keys = voxel_keypoints(surface, config.voxel_size)
    every = spin_images(surface[keys], normals[keys], surface, normals, config.image_width,
                        config.support_length, angle_cos)
    np.testing.assert_array_equal(ours.spin_images, every)


@settings(max_examples=60, deadline=None)
@given(points=arrays(np.float64, st.tuples(st.integers(1, 400), st.just(3)),
                     elements=st.floats(-0.1, 0.1, allow_nan=False).map(lambda v: round(v, 3))),
       voxel=st.sampled_from([0.005, 0.01, 0.02]))
def test_keypoints_are_each_voxels_point_nearest_its_centroid(points, voxel):
    from graspling.perception.preprocess import voxel_groups
    from graspling.perception.spin_images import voxel_keypoints

    # the definition: per voxel, sorted by distance to the voxel's centroid, then index
    _, starts, voxel_of = voxel_groups(points, voxel)
    counts = np.diff(starts).astype(np.float64)
    centroid = np.stack([np.bincount(voxel_of, points[:, i], len(counts)) for i in range(3)],
                        axis=1) / counts[:, None]
    offset = points - centroid[voxel_of]
    dist = np.einsum("ij,ij->i", offset, offset)
    expected = np.lexsort((np.arange(len(points)), dist, voxel_of))[starts[:-1]]
    np.testing.assert_array_equal(voxel_keypoints(points, voxel), expected)
