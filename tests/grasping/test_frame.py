"""The object frame's x axis: PCA (Sect. 7) and the smallest-area rectangle."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from graspling.errors import InvalidConfig, InvalidInput
from graspling.grasping import GraspConfig, object_frame
from graspling.grasping.frame import (BOX_FILL, HULL_POINTS, SQUARE_VARIANCE_RATIO, footprint_fill,
                                      horizontal_pca_axis, min_area_axis)

UP = np.array([0.0, 0.0, 1.0])


def _turn(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _seen_book(yaw: float, size=(0.18, 0.12, 0.03), seed: int = 0) -> np.ndarray:
    """A lying book as a camera at one corner sees it: its top and, densely, the two
    side faces towards the camera."""
    rng = np.random.default_rng(seed)
    sx, sy, sz = size
    top = np.column_stack([rng.uniform(-sx / 2, sx / 2, 3000), rng.uniform(-sy / 2, sy / 2, 3000),
                           np.full(3000, sz)])
    long_face = np.column_stack([rng.uniform(-sx / 2, sx / 2, 1500), np.full(1500, sy / 2),
                                 rng.uniform(0.0, sz, 1500)])
    short_face = np.column_stack([np.full(1500, sx / 2), rng.uniform(-sy / 2, sy / 2, 1500),
                                  rng.uniform(0.0, sz, 1500)])
    local = np.concatenate([top, long_face, short_face])
    return local @ _turn(yaw).T + np.array([0.5, 0.1, 0.0])


def test_min_area_box_lies_along_a_partly_seen_book_where_pca_tilts():
    yaw = np.radians(25.0)
    points = _seen_book(yaw)
    pca, _ = object_frame(points, UP, 0.0, np.zeros(3), box_axis="pca")
    tight, _ = object_frame(points, UP, 0.0, np.zeros(3), box_axis="min_area")
    np.testing.assert_allclose(tight.extent, [0.18, 0.12, 0.03], atol=1e-3)
    assert abs(tight.rotation[:, 0] @ [np.cos(yaw), np.sin(yaw), 0.0]) > np.cos(np.radians(0.5))
    # the dense side faces turn PCA's axis by degrees, and the 12 cm book measures
    # more than the hand opens
    assert pca.extent[1] > 0.13
    assert abs(pca.rotation[:, 0] @ [np.cos(yaw), np.sin(yaw), 0.0]) < np.cos(np.radians(3.0))


@settings(max_examples=60, deadline=None)
@given(length=st.floats(0.02, 0.3), ratio=st.floats(0.1, 0.9), yaw=st.floats(-np.pi, np.pi),
       seed=st.integers(0, 2 ** 16))
def test_min_area_axis_finds_the_long_side_of_any_rectangle(length, ratio, yaw, seed):
    rng = np.random.default_rng(seed)
    width = length * ratio
    inside = rng.uniform([-length / 2, -width / 2, 0.0], [length / 2, width / 2, 0.05], (200, 3))
    corners = np.array([[x, y, 0.0] for x in (-length / 2, length / 2) for y in (-width / 2, width / 2)])
    points = np.concatenate([inside, corners]) @ _turn(yaw).T + np.array([0.4, -0.2, 0.0])
    axis = min_area_axis(points, UP)
    assert abs(np.linalg.norm(axis) - 1.0) < 1e-9 and abs(axis[2]) < 1e-9
    assert abs(axis @ [np.cos(yaw), np.sin(yaw), 0.0]) > 1.0 - 1e-9
    frame, _ = object_frame(points, UP, None, np.zeros(3), box_axis="min_area")
    np.testing.assert_allclose(frame.extent[:2], [length, width], atol=1e-9)


def test_min_area_axis_of_points_on_a_line_or_too_few_falls_back_to_pca():
    line = np.column_stack([np.linspace(0.4, 0.6, 30), np.linspace(0.0, 0.1, 30), np.full(30, 0.02)])
    np.testing.assert_allclose(min_area_axis(line, UP), horizontal_pca_axis(line, UP))
    two = line[:2]
    np.testing.assert_allclose(min_area_axis(two, UP), horizontal_pca_axis(two, UP))


def test_unknown_box_axis_is_refused():
    with pytest.raises(InvalidInput, match="box_axis"):
        object_frame(_seen_book(0.0), UP, 0.0, np.zeros(3), box_axis="obb")
    with pytest.raises(InvalidConfig, match="box_axis"):
        GraspConfig(box_axis="obb")


def test_a_dense_cloud_keeps_a_thin_handle_in_its_hull(monkeypatch):
    # 20,000 points of an oval, and a 15 cm handle of 20 points that every k-th point
    # of the array skips: its hull would lose the handle and turn the axis
    rng = np.random.default_rng(3)
    t = rng.uniform(0.0, 2 * np.pi, 20000)
    r = np.sqrt(rng.uniform(0.0, 1.0, 20000))
    points = np.column_stack([0.06 * r * np.cos(t), 0.04 * r * np.sin(t), np.full(20000, 0.02)])
    reach = np.linspace(0.06, 0.21, 20)
    handle = np.column_stack([reach * np.cos(0.8), reach * np.sin(0.8), np.full(20, 0.02)])
    stride = -(-len(points) // HULL_POINTS)
    points[stride * np.arange(100, 120) + 1] = handle
    points = points + np.array([0.45, 0.0, 0.0])
    strided = min_area_axis(points, UP)
    from graspling.grasping import frame as frame_module
    skipped = min_area_axis(points[::stride], UP)
    monkeypatch.setattr(frame_module, "HULL_POINTS", len(points) + 1)
    exact = min_area_axis(points, UP)
    assert abs(strided @ exact) > np.cos(np.radians(0.5))
    assert abs(skipped @ exact) < np.cos(np.radians(10.0))


def test_a_round_footprint_keeps_the_pca_axis_under_min_area():
    from graspling.perception.synthetic import plate_surface
    plate = plate_surface(0.0775, 0.023, xy=(0.45, 0.0)) @ _turn(0.3).T
    frame, _ = object_frame(plate, UP, 0.0, np.zeros(3), box_axis="min_area")
    pca = horizontal_pca_axis(plate, UP)
    assert abs(frame.rotation[:, 0] @ pca) > 1.0 - 1e-12
    # its own smallest rectangle lies elsewhere: the fill rule made the choice
    assert abs(min_area_axis(plate, UP) @ pca) < 1.0 - 1e-6
    # a partly seen book fills its rectangle and keeps it
    book = _seen_book(np.radians(25.0))
    frame, _ = object_frame(book, UP, 0.0, np.zeros(3), box_axis="min_area")
    assert abs(frame.rotation[:, 0] @ min_area_axis(book, UP)) > 1.0 - 1e-12
    assert footprint_fill(plate, UP) < BOX_FILL < footprint_fill(book, UP) <= 1.0 + 1e-12


def _seen_cube(yaw: float, side: float = 0.07, seed: int = 0) -> np.ndarray:
    """A cube on the table seen from one corner: its top and two side faces."""
    rng = np.random.default_rng(seed)
    h = side / 2
    top = np.column_stack([rng.uniform(-h, h, (2000, 2)), np.full(2000, side)])
    face_x = np.column_stack([np.full(800, -h), rng.uniform(-h, h, 800), rng.uniform(0.0, side, 800)])
    face_y = np.column_stack([rng.uniform(-h, h, 800), np.full(800, -h), rng.uniform(0.0, side, 800)])
    return np.concatenate([top, face_x, face_y]) @ _turn(yaw).T + np.array([0.45, 0.0, 0.0])


@settings(max_examples=40, deadline=None)
@given(yaw=st.floats(-np.pi, np.pi), seed=st.integers(0, 2 ** 16))
def test_auto_box_axis_lies_along_a_seen_cubes_faces(yaw, seed):
    # a cube's footprint has equal variances in every direction: PCA's axis is an
    # accident of which faces the camera sees, and its box may come out wider
    points = _seen_cube(yaw, seed=seed)
    frame, _ = object_frame(points, UP, 0.0, np.zeros(3), box_axis="auto")
    np.testing.assert_allclose(frame.extent, [0.07, 0.07, 0.07], atol=2e-3)
    square = frame.rotation[:2, :2].T @ np.array([np.cos(yaw), np.sin(yaw)])
    # x lies along one of the faces (the cube's axes, either one)
    assert np.max(np.abs(square)) > np.cos(np.radians(1.0))


def test_auto_box_axis_keeps_pca_for_long_and_round_footprints():
    book = _seen_book(np.radians(25.0))            # 18 x 12 cm: variance ratio 0.44
    auto, _ = object_frame(book, UP, 0.0, np.zeros(3), box_axis="auto")
    pca, _ = object_frame(book, UP, 0.0, np.zeros(3), box_axis="pca")
    np.testing.assert_allclose(auto.T_world_object, pca.T_world_object)
    from graspling.perception.synthetic import plate_surface
    plate = plate_surface(0.0775, 0.023, xy=(0.45, 0.0)) @ _turn(0.3).T
    auto, _ = object_frame(plate, UP, 0.0, np.zeros(3), box_axis="auto")
    assert abs(auto.rotation[:, 0] @ horizontal_pca_axis(plate, UP)) > 1.0 - 1e-12
    # the cube is where the two differ
    cube = _seen_cube(np.radians(20.0))
    auto, _ = object_frame(cube, UP, 0.0, np.zeros(3), box_axis="auto")
    pca, _ = object_frame(cube, UP, 0.0, np.zeros(3), box_axis="pca")
    assert pca.extent[0] > auto.extent[0] + 0.005


def test_the_square_rule_reads_the_footprints_variances():
    # a 7 x 7 cm footprint turned 20 degrees: PCA's ratio 1, above the rule
    from graspling.grasping.frame import _horizontal_pca
    _, ratio = _horizontal_pca(_seen_cube(np.radians(20.0)), UP)
    assert ratio >= SQUARE_VARIANCE_RATIO
    _, ratio = _horizontal_pca(_seen_book(np.radians(20.0)), UP)
    assert ratio < SQUARE_VARIANCE_RATIO
