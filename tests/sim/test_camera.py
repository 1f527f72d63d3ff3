"""The RGB-D camera: exact depth, back-projection, the noise model, poses."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.ndimage import binary_erosion

from graspling.errors import CameraError, InvalidConfig
from graspling.sim.camera import (CameraConfig, NoiseConfig, back_project, depth_buffer_to_metres, look_at,
                        project, structured_light_noise)
from graspling.sim.objects import builtin_library
from graspling.sim.world import TabletopWorld, WorldConfig

CLEAN = WorldConfig(noise=NoiseConfig(enabled=False))


@pytest.fixture(scope="module")
def clean_world():
    with TabletopWorld(CLEAN) as world:
        yield world


def test_depth_of_known_box_matches_true_distance_at_one_metre(clean_world):
    world = clean_world
    world.reset()
    box = world.add_object(builtin_library()["box_2"], xy=(0.45, 0.0), yaw=0.0)  # 7 cm cube
    top = box.T_world_object[2, 3] + 0.07
    world.look_at([0.45, 0.0, top + 1.0], [0.45, 0.0, 0.0], up=(1.0, 0.0, 0.0))
    frame = world.capture()
    face = binary_erosion(frame.mask(box.body_id), iterations=3)
    assert face.sum() > 1000
    assert np.abs(frame.depth[face] - 1.0).max() < 1e-3
    table = binary_erosion(frame.segmentation == world.table_id, iterations=3)
    assert np.abs(frame.depth[table] - (top + 1.0)).max() < 1e-3
    # The face's points, back in the world, lie on the box top and span its 7 cm.
    points = frame.cloud_in_world().points[frame.mask(box.body_id).reshape(-1)
                                          & (np.abs(frame.depth - 1.0) < 1e-3).reshape(-1)]
    assert np.abs(points[:, 2] - top).max() < 1e-3
    span = points.max(axis=0) - points.min(axis=0)
    np.testing.assert_allclose(span[:2], 0.07, atol=2 * 1.0 / CLEAN.camera.focal_length)
    world.reset()


@pytest.mark.parametrize("camera", [CameraConfig(), CameraConfig(width=320, height=240),
                                    CameraConfig(width=501, height=333, vertical_fov_deg=50.0)])
def test_back_projected_table_lies_on_its_plane_seen_obliquely(camera):
    # An oblique view makes every ray error visible as height: a half-pixel error
    # in the principal point puts the table points ~1 mm off z = 0.
    with TabletopWorld(WorldConfig(noise=NoiseConfig(enabled=False), camera=camera)) as world:
        for eye in ([-0.3, 0.0, 0.7], [0.45, 0.6, 0.7]):
            world.look_at(eye, [0.45, 0.1, 0.0])
            frame = world.capture()
            table = (frame.segmentation == world.table_id).reshape(-1)
            points = frame.cloud_in_world().points[table]
            (x0, x1), (y0, y1) = world.config.table_bounds
            inside = ((points[:, 0] > x0 + 0.005) & (points[:, 0] < x1 - 0.005)
                      & (points[:, 1] > y0 + 0.005) & (points[:, 1] < y1 - 0.005))
            top = points[inside & (points[:, 2] > -0.01), 2]  # the top, not its sides and legs
            assert len(top) > 0.3 * camera.width * camera.height
            assert np.abs(top).max() < 1e-4


def test_pixel_centre_convention_would_be_measurably_wrong(clean_world):
    clean_world.look_at([-0.3, 0.0, 0.7], [0.45, 0.1, 0.0])
    frame = clean_world.capture()
    K = frame.intrinsics.copy()
    K[0, 2] -= 0.5
    K[1, 2] += 0.5
    T = frame.T_world_camera
    points = back_project(frame.depth, K) @ T[:3, :3].T + T[:3, 3]
    table = (frame.segmentation == clean_world.table_id).reshape(-1)
    heights = points[table, 2]
    assert np.median(np.abs(heights[np.abs(heights) < 0.01])) > 2e-4


def test_frame_is_organised_with_colour_and_ground_truth(clean_world):
    clean_world.set_camera_pose(look_at(CLEAN.camera_eye, CLEAN.camera_target))
    frame = clean_world.capture()
    h, w = CLEAN.camera.height, CLEAN.camera.width
    assert frame.rgb.shape == (h, w, 3) and frame.rgb.dtype == np.uint8
    assert frame.depth.shape == (h, w) and frame.segmentation.shape == (h, w)
    assert frame.cloud.grid_shape == (h, w) and frame.cloud.colors.shape == (h * w, 3)
    np.testing.assert_array_equal(frame.cloud.labels, frame.segmentation.reshape(-1))
    valid = np.isfinite(frame.depth).reshape(-1)
    np.testing.assert_allclose(frame.cloud.points[valid, 2], frame.depth.reshape(-1)[valid])
    assert np.all(np.isnan(frame.cloud.points[~valid]))
    # The default camera sees the table top from 0.8 to 1.7 m away.
    table = frame.segmentation == clean_world.table_id
    assert table.mean() > 0.5
    assert 0.7 < np.nanmin(frame.depth[table]) and np.nanmax(frame.depth[table]) < 1.7


def test_kinect_optics():
    camera = CameraConfig()
    assert (camera.width, camera.height) == (640, 480)
    assert camera.focal_length == pytest.approx(609.0, abs=1.0)
    assert camera.horizontal_fov_deg == pytest.approx(55.4, abs=0.5)


@settings(max_examples=50, deadline=None)
@given(near=st.floats(0.01, 0.5), far=st.floats(1.0, 50.0), fraction=st.floats(0.0, 1.0))
def test_depth_buffer_conversion_inverts_the_opengl_mapping(near, far, fraction):
    z = near + fraction * (far - near)
    d = (far / (far - near)) * (1.0 - near / z)  # OpenGL window depth of eye distance z
    assert depth_buffer_to_metres(np.array([d]), near, far)[0] == pytest.approx(z, rel=1e-9)


@settings(max_examples=30, deadline=None)
@given(st.lists(st.floats(0.3, 4.0), min_size=80, max_size=80))
def test_project_inverts_back_project(depths):
    K = CameraConfig(width=10, height=8).intrinsics
    depth = np.asarray(depths).reshape(8, 10)
    uv = project(back_project(depth, K), K)
    u, v = np.meshgrid(np.arange(10), np.arange(8))
    np.testing.assert_allclose(uv, np.column_stack([u.ravel(), v.ravel()]), atol=1e-9)


@settings(max_examples=50, deadline=None)
@given(st.tuples(*[st.floats(-2, 2)] * 3), st.tuples(*[st.floats(-2, 2)] * 3))
def test_look_at_gives_an_optical_frame_towards_the_target(eye, target):
    eye, target = np.asarray(eye), np.asarray(target)
    forward = target - eye
    assume(np.linalg.norm(forward) > 1e-3
           and np.linalg.norm(np.cross(forward / np.linalg.norm(forward), [0, 0, 1])) > 1e-3)
    T = look_at(eye, target)
    R = T[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-9)
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(R[:, 2], forward / np.linalg.norm(forward), atol=1e-9)
    assert R[2, 1] <= 1e-9  # image y (down) never points up


def test_look_at_degenerate_poses_are_named():
    with pytest.raises(CameraError, match="coincide"):
        look_at([0.1, 0.2, 0.3], [0.1, 0.2, 0.3])
    with pytest.raises(CameraError, match="parallel"):
        look_at([0.0, 0.0, 1.0], [0.0, 0.0, 0.0])


def test_camera_looking_away_from_the_table_is_refused(clean_world):
    with pytest.raises(CameraError, match="looks away"):
        clean_world.look_at([0.45, 0.0, 1.0], [0.45, 0.0, 2.0], up=(1, 0, 0))
    with pytest.raises(CameraError, match="off the table"):
        clean_world.look_at([0.0, 0.0, 1.0], [3.0, 0.0, 0.0])
    with pytest.raises(CameraError, match="proper rotation"):
        clean_world.set_camera_pose(np.ones((4, 4)))
    with pytest.raises(CameraError, match="4 x 4"):
        clean_world.set_camera_pose(np.eye(3))
    with pytest.raises(CameraError):
        TabletopWorld(WorldConfig(camera_eye=(-0.3, 0.0, 0.8), camera_target=(-0.3, 3.0, 0.8)))


def test_invalid_camera_config_is_named():
    with pytest.raises(InvalidConfig, match="vertical_fov_deg"):
        CameraConfig(vertical_fov_deg=0.0)
    with pytest.raises(InvalidConfig, match="width"):
        CameraConfig(width=2)


# -- the structured-light noise model -----------------------------------------
K = CameraConfig().intrinsics


def _plane(z: float) -> np.ndarray:
    return np.full((120, 160), z)


def test_noise_grows_with_the_square_of_the_range():
    rng = np.random.default_rng(0)
    noise = NoiseConfig()
    std = {z: np.nanstd(structured_light_noise(_plane(z), K, noise, rng) - z) for z in (1.0, 2.0)}
    assert 1.5e-3 < std[1.0] < 3.0e-3   # Kinect at 1 m: about 2 mm (1.75 mm noise, 2.7 mm steps)
    assert 3.2 < std[2.0] / std[1.0] < 4.8


def test_noisy_depth_is_quantised_in_disparity():
    noise = NoiseConfig(disparity_sigma_px=0.0)
    noisy = structured_light_noise(_plane(1.234), K, noise, np.random.default_rng(1))
    disparity = K[0, 0] * noise.baseline / noisy
    np.testing.assert_allclose(disparity / noise.disparity_step_px,
                               np.round(disparity / noise.disparity_step_px), atol=1e-6)
    assert abs(np.nanmean(noisy) - 1.234) < (1.234 ** 2 / (K[0, 0] * noise.baseline)) * noise.disparity_step_px


def test_returns_vanish_at_grazing_angles():
    # A plane tilted by angle a about the image x axis: z = z0 / (1 - tan(a) y/f), per row.
    rows = (np.arange(120) - 59.5) / K[1, 1]
    rng = np.random.default_rng(2)
    missing = {}
    for angle in (0.0, 60.0, 84.0):
        depth = np.repeat((1.0 / (1.0 - np.tan(np.radians(angle)) * rows))[:, None], 160, axis=1)
        noisy = structured_light_noise(depth, K, NoiseConfig(edge_dropout=0.0), rng)
        missing[angle] = np.isnan(noisy[5:-5, 5:-5]).mean()
    assert missing[0.0] == 0.0 and missing[60.0] == 0.0
    assert missing[84.0] > 0.6


def test_returns_vanish_on_depth_edges_only():
    depth = _plane(1.0)
    depth[:, 80:] = 1.3
    noisy = structured_light_noise(depth, K, NoiseConfig(disparity_sigma_px=0.0, edge_dropout=1.0),
                                   np.random.default_rng(3))
    lost = np.isnan(noisy)
    assert lost[:, 79:81].all()
    assert not lost[:, :78].any() and not lost[:, 82:].any()


def test_noise_off_leaves_depth_exact_and_is_seeded():
    depth = _plane(0.9)
    assert np.array_equal(structured_light_noise(depth, K, NoiseConfig(enabled=False),
                                                 np.random.default_rng(0)), depth)
    a = structured_light_noise(depth, K, NoiseConfig(), np.random.default_rng(7))
    b = structured_light_noise(depth, K, NoiseConfig(), np.random.default_rng(7))
    np.testing.assert_array_equal(a, b)


def test_projector_shadow_falls_left_of_a_nearer_object():
    from graspling.sim.camera import projector_shadow

    depth = _plane(1.0)
    depth[40:80, 80:120] = 0.9                      # a box 10 cm nearer than the wall behind it
    fb = K[0, 0] * NoiseConfig().baseline
    shadow = projector_shadow(depth, fb)
    width = fb / 0.9 - fb / 1.0                    # disparity step: about 5 px
    rows = shadow[40:80]
    assert not shadow[:40].any() and not shadow[80:].any()
    assert not rows[:, 80:].any()                   # the box and what is right of it are lit
    band = np.flatnonzero(rows[0])
    assert band.max() == 79 and width - 1.5 <= len(band) <= width + 0.5   # less the 0.25 px tolerance
    # with the model on, the band is lost in the noisy depth as well
    noisy = structured_light_noise(depth, K, NoiseConfig(edge_dropout=0.0), np.random.default_rng(0))
    assert np.isnan(noisy[40:80, 76:79]).all()


def test_a_window_renders_the_pixels_the_full_frame_has_there():
    from graspling.sim.camera import region_window
    from graspling.sim.objects import builtin_library
    from graspling.sim.world import TabletopWorld, WorldConfig

    with TabletopWorld(WorldConfig(camera=CameraConfig(width=320, height=240))) as world:
        placed = world.add_object(builtin_library()["mug_1"], xy=(0.45, 0.05))
        import pybullet as p

        low, high = p.getAABB(placed.body_id, -1, physicsClientId=world.client)
        corners = np.array([[x, y, z] for x in (low[0], high[0]) for y in (low[1], high[1])
                            for z in (low[2], high[2])])
        window = region_window(world.camera.config, world.camera.T_world_camera, corners)
        u0, v0, w, h = window
        assert w < 320 and h < 240 and w * h < 0.5 * 320 * 240
        full = world.camera.capture(world.client, noise=False)
        part = world.camera.capture(world.client, noise=False, window=window)
        assert part.depth.shape == (h, w) and part.window == window
        np.testing.assert_array_equal(part.segmentation, full.segmentation[v0:v0 + h, u0:u0 + w])
        np.testing.assert_allclose(part.depth, full.depth[v0:v0 + h, u0:u0 + w], atol=1e-5)
        np.testing.assert_allclose(part.cloud.points,
                                   full.cloud.points.reshape(240, 320, 3)[v0:v0 + h, u0:u0 + w].reshape(-1, 3),
                                   atol=1e-5)
        assert np.count_nonzero(part.mask(placed.body_id)) == np.count_nonzero(full.mask(placed.body_id))
        with pytest.raises(CameraError, match="not inside"):
            world.camera.capture(world.client, window=(300, 0, 40, 10))


# -- the compiled noise steps against the NumPy they replaced, bit for bit -------------
def _depth_image(seed, h, w, holes):
    rng = np.random.default_rng(seed)
    rows, cols = np.mgrid[0:h, 0:w]
    depth = 1.0 + 0.3 * np.sin(rows / 7.0) * np.cos(cols / 5.0) + rng.normal(0, 0.002, (h, w))
    depth[rng.random((h, w)) < holes] = np.nan
    if h > 4 and w > 4:
        depth[h // 3:h // 2, w // 3:w // 2] -= 0.4   # a nearer box: depth edges
        depth[0, 0] = np.inf
    return depth


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2 ** 32 - 1), st.integers(1, 60), st.integers(1, 60),
       st.sampled_from([0.0, 0.05, 0.5]), st.sampled_from([0.005, 0.02, 0.2]))
def test_compiled_incidence_and_edges_equal_numpy(seed, h, w, holes, edge_jump):
    from graspling.sim import _kernels
    from graspling.sim.camera import _depth_edges_numpy, _incidence_cosine_numpy, incidence_cosine

    depth = _depth_image(seed, h, w, holes)
    K = CameraConfig().intrinsics
    points = back_project(depth, K)
    with np.errstate(invalid="ignore"):
        np.testing.assert_array_equal(incidence_cosine(points, (h, w)),
                                      _incidence_cosine_numpy(points, (h, w)))
    np.testing.assert_array_equal(_kernels.depth_edges(depth, edge_jump),
                                  _depth_edges_numpy(depth, edge_jump))


def test_noise_of_a_rendered_frame_is_unchanged_by_the_kernels(clean_world, monkeypatch):
    # the whole noise model with the NumPy steps swapped back in: the same noisy depth
    import graspling.sim.camera as camera

    _, depth, _ = clean_world.camera.render(clean_world.client)
    K, noise = clean_world.camera.intrinsics, NoiseConfig()
    fast = structured_light_noise(depth, K, noise, np.random.default_rng(5))
    monkeypatch.setattr(camera, "incidence_cosine", camera._incidence_cosine_numpy)
    monkeypatch.setattr(camera._kernels, "depth_edges", camera._depth_edges_numpy)
    slow = structured_light_noise(depth, K, noise, np.random.default_rng(5))
    np.testing.assert_array_equal(fast, slow)
