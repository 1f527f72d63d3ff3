"""Invariants of the planner on random clouds (Hypothesis)."""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation

from graspling.grasping import GraspConfig, centroid_top_grasp, plan_grasps, quaternion_from_matrix
from graspling.grasping.strategies import (rim_candidates, slice_statistics,
                                           slice_statistics_reference)
from graspling.perception.types import TablePlane
from graspling.perception.synthetic import box_surface, cylinder_surface

CONFIG = GraspConfig()
JACO = GraspConfig.for_jaco()
PROPERTY = settings(max_examples=60, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])


def check_plan(plan, config=CONFIG, points=None):
    if not plan.grasps:
        assert plan.reason
        return
    frame = plan.object_frame
    rotation = frame.rotation
    np.testing.assert_allclose(rotation.T @ rotation, np.eye(3), atol=1e-9)
    assert np.linalg.det(rotation) > 0
    for grasp in plan.grasps:
        assert grasp.strategy.value in plan.rejected
        for array in (grasp.position, grasp.orientation, grasp.pre_grasp_position):
            assert np.all(np.isfinite(array))
        local = rotation.T @ (grasp.position - frame.origin)
        # top grasps may be tried shallower than the paper's depth, up to above a
        # flat object's top (the fingertips curl down to it), and deeper, down to
        # below a low wide object's bottom: the grasp point is where the closed
        # fingertips would meet, and a wide object stops them early, high above it
        # (the checks decide whether they clear the table); never beside the box
        above = config.depth_steps * config.finger_depth / 2.0
        below = config.depth_steps * config.depth_step
        assert np.all(np.abs(local[:2]) <= frame.extent[:2] / 2 + 1e-9)
        assert (-frame.extent[2] / 2 - below - 1e-9 <= local[2]
                <= frame.extent[2] / 2 + above + 1e-9)
        gripper = grasp.rotation_matrix()
        np.testing.assert_allclose(gripper.T @ gripper, np.eye(3), atol=1e-9)
        assert np.linalg.det(gripper) > 0
        assert abs(np.linalg.norm(grasp.orientation) - 1.0) < 1e-9
        assert config.min_width <= grasp.width
        if grasp.width > config.gripper_max_width and config.centroid_grasp:
            assert points is not None, "check_plan needs the points for the centroid grasp"
            mine = (points - frame.origin) @ rotation
        if (grasp.width > config.gripper_max_width and config.centroid_grasp
                and np.allclose(local[:2], mine.mean(axis=0)[:2], atol=1e-9)):
            # the baseline's grasp, checked, at a top grasp's depth steps: across the whole
            # cloud of a hollow object wider than the hand
            steps = (local[2] - mine[:, 2].mean()) / config.depth_step
            assert abs(steps - round(steps)) < 1e-6 and abs(steps) <= config.depth_steps
            assert grasp.strategy.value == "top" and abs(grasp.width - np.ptp(mine[:, 1])) < 1e-9
            assert frame.extent[1] > config.gripper_max_width
            assert len(rim_candidates(mine, frame.extent, config, config.rim_depth,
                                      config.rim_grip))
        elif grasp.width > config.gripper_max_width:
            # only within the embrace, and only when the whole box fits in it
            assert config.embrace_width is not None and grasp.width <= config.embrace_width
            across = np.abs(rotation.T @ grasp.closing) @ frame.extent
            assert across <= config.embrace_width + 1e-9
        np.testing.assert_allclose(np.linalg.norm(grasp.pre_grasp_position - grasp.position),
                                   config.pre_grasp_distance, atol=1e-9)
    scores = [g.score for g in plan.grasps]
    assert scores == sorted(scores, reverse=True)


@PROPERTY
@given(arrays(np.float64, st.tuples(st.integers(0, 300), st.just(3)),
              elements=st.floats(-0.3, 0.3, allow_nan=False)),
       st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(0.2, 1)))
def test_random_points_give_valid_plan_or_reason(points, normal):
    points = points + np.array([0.5, 0.0, 0.0])
    for plan in (plan_grasps(points, normal), centroid_top_grasp(points, normal)):
        if plan.grasps:
            assert np.all(np.isfinite(plan.best.position))
            assert np.all(np.isfinite(plan.best.orientation))
        else:
            assert plan.reason
    check_plan(plan_grasps(points, normal))


@PROPERTY
@given(st.floats(0.01, 0.35), st.floats(0.01, 0.35), st.floats(0.01, 0.35),
       st.floats(-np.pi, np.pi), st.floats(0.25, 0.7), st.floats(-0.3, 0.3),
       st.integers(30, 2000), st.floats(0.0, 0.004), st.integers(0, 2 ** 16))
def test_random_boxes(sx, sy, sz, yaw, x, y, n, noise, seed):
    rng = np.random.default_rng(seed)
    points = box_surface((sx, sy, sz), n=n, xy=(x, y), yaw=yaw, rng=rng)
    points = points + rng.normal(0.0, noise, points.shape)
    plan = plan_grasps(points, TablePlane([0, 0, 1], 0.0))
    check_plan(plan)
    check_plan(plan_grasps(points, TablePlane([0, 0, 1], 0.0), config=JACO), JACO, points)
    # (no claim that a large cube gets no grasp: PCA of a square footprint is
    # ambiguous, and a slice through a corner of a turned box can be narrow)


@PROPERTY
@given(st.floats(0.005, 0.2), st.floats(0.01, 0.3), st.integers(50, 1500),
       st.integers(0, 2 ** 16))
def test_random_cylinders(radius, height, n, seed):
    points = cylinder_surface(radius, height, n=n, rng=np.random.default_rng(seed))
    plan = plan_grasps(points, TablePlane([0, 0, 1], 0.0))
    check_plan(plan)
    if plan.grasps and plan.best.strategy.value == "top" and n >= 500:
        assert plan.best.width <= 2 * radius + 1e-9


@settings(max_examples=80, deadline=None)
@given(arrays(np.float64, st.tuples(st.integers(1, 200), st.just(3)),
              elements=st.floats(-0.5, 0.5, allow_nan=False)),
       st.integers(0, 2), st.integers(3, 21))
def test_slice_statistics_match_reference(local, axis, n):
    length = float(np.ptp(local[:, axis])) + 1e-6
    local = local - (local.min(axis=0) + local.max(axis=0)) / 2
    fast = slice_statistics(local, axis, length, n)
    slow = slice_statistics_reference(local, axis, length, n)
    np.testing.assert_array_equal(fast[0], slow[0])
    np.testing.assert_array_equal(fast[1], slow[1])
    np.testing.assert_array_equal(fast[2], slow[2])
    assert fast[0].sum() == len(local)


@settings(max_examples=200, deadline=None)
@given(arrays(np.float64, 4, elements=st.floats(-1, 1)).filter(lambda q: np.linalg.norm(q) > 0.1))
def test_quaternion_from_matrix_matches_scipy(q):
    matrix = Rotation.from_quat(q).as_matrix()
    ours = quaternion_from_matrix(matrix)
    theirs = Rotation.from_matrix(matrix).as_quat()
    theirs = -theirs if theirs[3] < 0 else theirs
    np.testing.assert_allclose(ours, theirs, atol=1e-8)
